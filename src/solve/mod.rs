//! Optimizers over one linear system.
//!
//! Every iteration *linearizes* all factors at the current estimate into the information form — `Ω` (the
//! Gauss-Newton approximation of the Hessian, block-sparse) and `ξ = −b` (the negative gradient) — and takes a
//! step `δ` from it. One loop ([`driver`]) does the linearizing, the accepting or rejecting, the recording and
//! the stopping tests for every method; the methods differ only in their step policy, one file each:
//!
//! - Gauss-Newton ([`gauss_newton`]): `Ω δ = ξ`.
//! - Levenberg-Marquardt ([`levenberg_marquardt`]): `(Ω + λD) δ = ξ` with `D = diag Ω` by default
//!   (Marquardt's scaling; `D = I` as g2o with [`LmDamping::Identity`]), step rejection and Nielsen's
//!   damping schedule.
//! - Dogleg ([`dogleg`]): a trust-region blend of the Gauss-Newton and steepest-descent steps.
//! - GraphSLAM (Thrun): Gauss-Newton with the landmarks *reduced* away, the pose system *solved* and the
//!   landmarks *recovered* ([`graphslam`]), and the lab's state-change test.
//!
//! How `Ω δ = ξ` is solved is a separate choice ([`LinearSolver`], [`linear_solver`]): a sparse Cholesky of
//! the full system, or Thrun's reduction (a Schur complement of the landmark blocks), under any method. The
//! sparsity pattern is fixed for a problem, so the fill-reducing ordering and symbolic factorization are
//! computed once and only the numbers are refilled each iteration ([`linear_system`]). [`checks`] keeps the
//! results honest: a non-finite χ², step or estimate, a part of the map free to move or turn, and a
//! numerically rank-deficient system at the end are errors, never "converged".

pub mod audit;
pub mod auto;
pub mod block_matrix;
pub mod checks;
pub mod cholesky;
pub mod chordal;
pub mod covariance;
pub mod dogleg;
pub mod driver;
pub mod gauss_newton;
pub mod gnc;
pub mod graphslam;
pub mod in_place;
pub mod levenberg_marquardt;
pub mod linear_solver;
pub mod linear_system;
pub mod mixed;
mod options;
pub mod ordering;
mod relaxed;
pub mod reuse;
pub mod robust;
pub mod substitution;
pub mod vce;
mod windowed;

pub use options::{
    Algorithm, DoglegOptions, LinearSolver, LmDamping, LmOptions, Options, Progress, RobustConfig,
};

use crate::graph::{Problem, Values};
use linear_system::LinearSystem;
use serde::Serialize;
use std::fmt;

/// What a method records beside an accepted step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Damping {
    /// Levenberg-Marquardt's λ.
    Lambda(f64),
    /// Dogleg's trust-region radius Δ.
    Radius(f64),
}

impl Damping {
    /// Levenberg-Marquardt's λ; `None` for a dogleg radius.
    pub fn lambda(self) -> Option<f64> {
        match self {
            Damping::Lambda(l) => Some(l),
            Damping::Radius(_) => None,
        }
    }
    /// Dogleg's trust-region radius Δ; `None` for a Levenberg-Marquardt λ.
    pub fn radius(self) -> Option<f64> {
        match self {
            Damping::Radius(r) => Some(r),
            Damping::Lambda(_) => None,
        }
    }
}

/// One row of the per-iteration trace. Iteration 0 is the initial estimate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Iteration {
    /// The iteration's number: 0 for the initial estimate, then 1, 2, … for each accepted step.
    pub iteration: usize,
    /// χ² after the iteration (with robust kernels applied, ρ summed, as g2o reports it).
    pub chi2: f64,
    /// Largest coordinate of the accepted step (0 for iteration 0).
    pub step_max: f64,
    /// Euclidean norm of the accepted step.
    pub step_norm: f64,
    /// Levenberg-Marquardt: the damping λ after the accepted step (the next iteration's). JSON: omitted for
    /// other methods.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lambda: Option<f64>,
    /// Dogleg: the trust-region radius Δ after the accepted step (the next iteration's). JSON: omitted for
    /// other methods.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// Steps rejected before this one was accepted.
    pub rejected: usize,
    /// Where the line search took a longer step than proposed: its multiple α of the proposal (the step
    /// columns are then of the longer step; [`driver::extrapolation`]). JSON: omitted otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub extrapolated: Option<f64>,
    /// Whether the step came from Newton's system (Levenberg-Marquardt after it switched,
    /// [`levenberg_marquardt`]). JSON: omitted when not.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub newton: bool,
    /// Seconds since the optimizer started.
    pub seconds: f64,
    /// 1, or 2 for the plain pass of [`Options::refine`].
    pub pass: u8,
}

/// Everything the optimizer did, iteration by iteration.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// One row per iteration, index 0 the initial estimate.
    pub iterations: Vec<Iteration>,
    /// Estimate after each iteration (index 0: initial), when [`Options::record_estimates`] is set.
    pub estimates: Vec<Values>,
}

/// Why the optimizer stopped.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StopReason {
    /// χ² decreased by less than `relative_decrease`.
    RelativeDecrease,
    /// The step was below `step_tolerance`.
    StepSize,
    /// The state changed by less than `state_tolerance` (the lab's test).
    StateChange,
    /// The iteration limit was reached before any test was met.
    MaxIterations,
    /// Levenberg-Marquardt or dogleg found no step that lowers χ² (the estimate is at a minimum to machine
    /// precision; the undamped system is then checked for full rank).
    NoImprovement,
    /// χ² has settled: its decreases shrink fast (the last two each at most a tenth of the one before), the
    /// last is small, and all further ones at that rate would add up to less than `relative_decrease`
    /// (decision 30).
    Settled,
    /// χ² stopped falling (by the relative-decrease or the settled test) while the estimate still moved:
    /// the steps had not shrunk after [`driver::MAX_POSTPONED_STOPS`] stops put off (decision 55). χ² is at
    /// its minimum to the tolerance, but along a flat valley the estimate may be far from the minimum's.
    FlatValley,
}

impl StopReason {
    /// Whether this stop means the estimate converged.
    pub fn converged(&self) -> bool {
        matches!(
            self,
            StopReason::RelativeDecrease
                | StopReason::StepSize
                | StopReason::StateChange
                | StopReason::NoImprovement
                | StopReason::Settled
                | StopReason::FlatValley
        )
    }
    /// One line for people: whether it converged, and why it stopped.
    pub fn describe(&self) -> &'static str {
        match self {
            StopReason::RelativeDecrease => "converged: relative decrease of chi2 below tolerance",
            StopReason::StepSize => "converged: step below tolerance",
            StopReason::StateChange => "converged: largest state change below tolerance",
            StopReason::MaxIterations => "not converged: iteration limit reached",
            StopReason::NoImprovement => "converged: no step lowers chi2 further",
            StopReason::Settled => {
                "converged: chi2 settled (the remaining decrease, extrapolated, is below tolerance)"
            }
            StopReason::FlatValley => {
                "converged in chi2 only: chi2 stopped falling while the estimate still moved (a flat valley: \
                 the estimate may lie far from the minimum along it; try --algorithm gauss-newton or dogleg, \
                 or a better start)"
            }
        }
    }
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = serde_json::to_value(self)
            .ok()
            .and_then(|v| v.as_str().map(str::to_owned));
        write!(f, "{}", s.unwrap_or_default())
    }
}

/// The run in numbers (Ceres-style summary).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The method that ran.
    pub algorithm: Algorithm,
    /// How its linear systems were solved.
    pub linear_solver: LinearSolver,
    /// χ² of the initial estimate (robust cost where kernels apply; plain χ² after [`Options::refine`]).
    pub chi2_initial: f64,
    /// χ² of the final estimate, as [`Iteration::chi2`].
    pub chi2_final: f64,
    /// The number of the trace's last iteration (0 when no step was accepted).
    pub iterations: usize,
    /// Whether a convergence test stopped the run ([`StopReason::converged`]).
    pub converged: bool,
    /// Why the optimizer stopped.
    pub stop_reason: StopReason,
    /// Optimizer time, from the first linearization to the last update.
    pub seconds_optimize: f64,
    /// Of which: symbolic analysis (ordering, elimination tree), done once.
    pub seconds_symbolic: f64,
    /// Of which: linearizing the factors and filling `Ω` and `b`.
    pub seconds_linearize: f64,
    /// Of which: numeric factorizations and solves of the linear systems.
    pub seconds_factorize: f64,
    /// Symbolic analyses after the first: robust solves re-analyse when outliers leave the pattern.
    pub reanalyses: usize,
    /// The precision the Cholesky factor was held in ([`mixed`]).
    pub factor_precision: linear_solver::FactorPrecision,
}

/// The solved estimate with its trace and summary.
#[derive(Debug, Clone)]
pub struct Solution {
    /// The final estimate: every pose, landmark and bias.
    pub values: Values,
    /// What each iteration did (and the iterates, with [`Options::record_estimates`]).
    pub trace: Trace,
    /// The run in numbers.
    pub summary: Summary,
    /// Each factor's final robust weight (`ρ'`, a switch's `σ²`, a GNC weight); `None` without robust
    /// estimation. What the outlier report reads.
    pub weights: Option<Vec<f64>>,
    /// Factors pruned from the system as outliers (their weight stayed zero).
    pub pruned: usize,
    /// `--robust auto`'s starts, the kept one first; empty otherwise.
    pub starts: Vec<RobustStart>,
    /// Accepted loop closures that `--robust auto`'s audit held out and solved again without
    /// ([`audit`]); empty when none stood out.
    pub audited: Vec<audit::Suspect>,
    /// The scale `--robust auto` put on the loop closures' threshold where they showed a heavy tail
    /// ([`gnc::tail_scale`]); `None` where it kept `χ²_d(0.999)`.
    pub loop_threshold_scale: Option<f64>,
    /// Where `--robust auto` also started from the joint relaxation: both answers' TLS objectives and
    /// which was kept ([`auto::solve_from_starts`]).
    pub compared_starts: Option<auto::StartsCompared>,
}

/// One of `--robust auto`'s starts ([`gnc::WARM_KERNELS`]) and how it ended.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RobustStart {
    /// Its warm kernel, as `--robust` writes it (`gm:1`, `dcs:1`), or `relaxation`: the one start of a
    /// run that went on from the robust chordal relaxation (`relaxed::solve_relaxed`).
    pub kernel: String,
    /// The TLS objective at its final estimate ([`gnc::tls_objective`]); lower is better.
    pub tls_objective: f64,
    /// Accepted steps of this start.
    pub iterations: usize,
    /// Wall time of this start, seconds.
    pub seconds: f64,
    /// Its work as the race counts it ([`gnc::Race`]): entries of the Cholesky factor, summed over the
    /// iterations (the same on any machine, unlike `seconds`).
    pub work: f64,
    /// Given up for the other start's answer ([`driver::StepPolicy::abandon`]).
    pub abandoned: bool,
    /// Why ([`gnc::GiveUp`]); a start given up is reported as it stood where the verdict fell.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub given_up: Option<gnc::GiveUp>,
    /// The start whose estimate is the answer.
    pub kept: bool,
}

/// Why a solve could not be carried out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// The problem refers to variables it does not have, or has non-finite values ([`Problem::validate`]).
    #[error("the problem is invalid: {0}")]
    Problem(#[from] crate::graph::ProblemError),
    /// A zero pivot: a variable's coordinate no factor constrains.
    #[error(
        "the linear system is singular: {variable} is not constrained (coordinate {coordinate}); \
         add a measurement or prior that fixes it"
    )]
    Singular {
        /// The variable, as [`Problem::describe`] names it.
        variable: String,
        /// Which of its coordinates (0-based: x, y, θ for a pose).
        coordinate: usize,
    },
    /// The undamped system is full rank only to within rounding: a direction is free or nearly so.
    #[error(
        "the linear system is numerically singular: {variable} is not constrained, or constrained too weakly \
         for double precision (coordinate {coordinate}, amplification {amplification:.1e}); add a \
         measurement or prior that fixes it"
    )]
    WeaklyConstrained {
        /// The variable with the largest entry of the test solution, as [`Problem::describe`] names it.
        variable: String,
        /// Which of its coordinates (0-based).
        coordinate: usize,
        /// `‖D^½ Ω⁻¹ D^½ r‖∞ / ‖r‖∞` of the Jacobi-scaled system: huge for a free direction.
        amplification: f64,
    },
    /// A part of the graph with no path of factors to a held pose or a prior: free to move as a whole.
    #[error(
        "{variable} (and {others} other variable(s) linked to it) is not connected to any fixed pose or prior: \
         nothing ties it to the rest of the map; add a measurement that links it, or a prior"
    )]
    Unanchored {
        /// One variable of the free part, as [`Problem::describe`] names it.
        variable: String,
        /// How many other variables move with it.
        others: usize,
    },
    /// A part of the map joined to the rest by a single landmark only: free to turn about it.
    #[error(
        "the linear system is singular: {variable} (and {others} other pose(s) linked to it) can turn about \
         {pivot}, the only landmark joining it to the rest of the map; add a measurement that links it to \
         another pose or landmark, or a prior on its heading"
    )]
    FreeRotation {
        /// One pose of the free part, as [`Problem::describe`] names it.
        variable: String,
        /// How many other poses turn with it.
        others: usize,
        /// The landmark it turns about (or a description of the shared landmarks).
        pivot: String,
    },
    /// A χ², step, estimate or linear system that is NaN or infinite.
    #[error(
        "numerical breakdown: the {quantity} of {place} is not finite {when}; a coordinate or an information \
         is too large for double precision"
    )]
    NonFinite {
        /// What is not finite (`chi2`, the step, `Ω`, …).
        quantity: String,
        /// Where: the first factor or variable concerned, or the sum over all factors.
        place: String,
        /// When it happened (e.g. at the initial estimate, after an iteration).
        when: String,
    },
    /// A variable's block is singular because the estimate put a landmark on top of a pose that sights it:
    /// there a range or bearing has no direction. A bad estimate (often from a wrong landmark id), not a
    /// missing measurement.
    #[error(
        "the estimate is degenerate at {factor}: its landmark is {distance:.1e} m from the pose that sights \
         it (measured range {range:.3} m), where the sighting has no direction and {variable} loses rank \
         (coordinate {coordinate}); start nearer the answer (--init, --algorithm dogleg), put a robust \
         kernel on the sightings (--robust auto), or check the landmark ids"
    )]
    Degenerate {
        /// The sighting, as [`Problem::describe_factor`] names it.
        factor: String,
        /// The variable whose block lost rank, as [`Problem::describe`] names it.
        variable: String,
        /// Which of its coordinates.
        coordinate: usize,
        /// The estimated distance from the pose to the landmark (m).
        distance: f64,
        /// The sighting's measured range (m; NaN for a bearing).
        range: f64,
    },
    /// A singular factorization whose cause is the diagonal's range of magnitudes, not a free direction.
    #[error(
        "numerical breakdown at {variable} (coordinate {coordinate}), not a missing constraint: the diagonal \
         of the information matrix spans {orders} orders of magnitude (largest at {largest}; heaviest \
         {heaviest}), too many to factorize in double precision; check the units and sizes of the \
         information and of the coordinates"
    )]
    BadlyScaled {
        /// The variable where the factorization broke down, as [`Problem::describe`] names it.
        variable: String,
        /// Which of its coordinates (0-based).
        coordinate: usize,
        /// Orders of magnitude between the largest and the smallest diagonal entry of `Ω`.
        orders: u32,
        /// The variable with the largest diagonal entry.
        largest: String,
        /// The factor with the largest information entry, and that entry.
        heaviest: String,
    },
    /// No free unknowns: the problem has no variables, or every one is held.
    #[error("the problem has no free variables")]
    Empty,
    /// A linear-algebra failure not covered above (e.g. in an initialisation), with its message.
    #[error("linear algebra failed: {0}")]
    LinearAlgebra(String),
}

/// Solve `problem` from its initial estimate.
///
/// With [`Options::refine`] and robust kernels, a second pass without kernels starts from the robust
/// estimate (see [`Options::refine`]); the trace continues across both passes.
pub fn solve(problem: &Problem, options: &Options) -> Result<Solution, SolveError> {
    problem.validate()?;
    let first = solve_pass(problem, options)?;
    if !options.refine || options.robust.is_plain() {
        return Ok(first);
    }
    let refined_problem = Problem {
        initial: first.values.clone(),
        ..problem.clone()
    };
    let plain = Options {
        robust: RobustConfig::default(),
        refine: false,
        ..options.clone()
    };
    let second = solve_pass(&refined_problem, &plain)?;
    let mut joined = join_passes(first, second);
    // Both ends of a refined run are plain least-squares χ², comparable with other tools'.
    joined.summary.chi2_initial = problem.chi2(&problem.initial);
    Ok(joined)
}

fn solve_pass(problem: &Problem, options: &Options) -> Result<Solution, SolveError> {
    let robust = &options.robust;
    if robust.auto {
        return auto::solve_from_starts(problem, options);
    }
    let mut policy: Box<dyn driver::StepPolicy + '_> = match robust.gnc {
        Some(gnc) => {
            let inner = gnc_inner_method(options);
            Box::new(gnc::Gnc::new(problem, gnc, &robust.inliers, None, inner))
        }
        None => inner_method(options),
    };
    driver::run(problem, options, policy.as_mut())
}

/// Dogleg's first trust radius under graduated non-convexity (`--robust gnc` and `auto`, whose weights
/// follow the estimate): no limit on a first step in practice (coordinates are bounded by 10⁹,
/// docs/DESIGN.md decisions 15 and 44).
pub const GNC_DOGLEG_FIRST_RADIUS: f64 = 1e9;

/// The optimizer `options` name, as the step policy inside graduated non-convexity: as
/// [`inner_method`], but dogleg's first step is not held to its first trust radius
/// ([`GNC_DOGLEG_FIRST_RADIUS`]). GNC weighs the factors again at every iteration from the estimate, and a
/// first step held to Δ₀ = 1 (GTSAM's default, and a fine one for a plain solve) leaves the warm phase
/// reweighting around the file's start: `--robust auto --algorithm dogleg` on intel with half its loop
/// closures false ended at χ² 5 698–16 466 on all six seeds (the clean optimum is 359.996), and
/// city10000's corrupted files ran for minutes; from a first Gauss-Newton step 34 of the 36 files of
/// seeds 1–6 end at the clean optimum, as with LM (docs/DESIGN.md decision 44).
fn gnc_inner_method(options: &Options) -> Box<dyn driver::StepPolicy + '_> {
    match options.algorithm {
        Algorithm::Dogleg => {
            let first = options.dogleg.initial_radius.max(GNC_DOGLEG_FIRST_RADIUS);
            Box::new(dogleg::Dogleg::new(&options.dogleg).with_radius(first))
        }
        _ => inner_method(options),
    }
}

/// The optimizer `options` name, as a step policy.
fn inner_method(options: &Options) -> Box<dyn driver::StepPolicy + '_> {
    match options.algorithm {
        Algorithm::GaussNewton | Algorithm::Graphslam => Box::new(gauss_newton::GaussNewton),
        Algorithm::LevenbergMarquardt if options.robust.is_plain() => {
            Box::new(levenberg_marquardt::Marquardt::new(&options.lm))
        }
        Algorithm::LevenbergMarquardt => {
            Box::new(levenberg_marquardt::Marquardt::new(&options.lm).reweighted())
        }
        Algorithm::Dogleg => Box::new(dogleg::Dogleg::new(&options.dogleg)),
    }
}

/// The robust pass followed by the plain one ([`continued`], the plain pass's rows marked pass 2). The
/// robust pass judged the outliers, so its weights, pruning and starts are kept: the plain pass weighs
/// everything 1.
fn join_passes(mut first: Solution, second: Solution) -> Solution {
    let weights = first.weights.take();
    let starts = std::mem::take(&mut first.starts);
    let audited = std::mem::take(&mut first.audited);
    let (pruned, n) = (first.pruned, first.trace.iterations.len());
    let mut joined = continued(first, second);
    for it in &mut joined.trace.iterations[n..] {
        it.pass = 2;
    }
    joined.weights = weights;
    joined.pruned = pruned;
    joined.starts = starts;
    joined.audited = audited;
    joined
}

/// `second`, solved from `first`'s estimate, as its continuation: one trace (the second's rows renumbered
/// after the first's, its iteration 0 kept as the boundary), iterations, times and re-analyses added,
/// `chi2_initial` the first's; the estimate, final χ², stop reason and weights the second's.
pub fn continued(first: Solution, second: Solution) -> Solution {
    let (n, t) = (first.summary.iterations, first.summary.seconds_optimize);
    let mut trace = first.trace;
    for mut it in second.trace.iterations {
        it.iteration += n;
        it.seconds += t;
        trace.iterations.push(it);
    }
    trace.estimates.extend(second.trace.estimates);
    let (a, b) = (first.summary, second.summary);
    let summary = Summary {
        iterations: a.iterations + b.iterations,
        seconds_optimize: a.seconds_optimize + b.seconds_optimize,
        seconds_symbolic: a.seconds_symbolic + b.seconds_symbolic,
        seconds_linearize: a.seconds_linearize + b.seconds_linearize,
        seconds_factorize: a.seconds_factorize + b.seconds_factorize,
        reanalyses: a.reanalyses + b.reanalyses,
        chi2_initial: a.chi2_initial,
        ..b
    };
    // What `--robust auto` decided once for the run (the first's start, a widened threshold) holds for
    // a second run that went on from its answer.
    Solution {
        trace,
        summary,
        loop_threshold_scale: second.loop_threshold_scale.or(first.loop_threshold_scale),
        compared_starts: second.compared_starts.or(first.compared_starts),
        ..second
    }
}

#[cfg(test)]
mod tests;
