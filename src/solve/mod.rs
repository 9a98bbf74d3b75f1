//! Optimizers over one linear system.
//!
//! Every iteration *linearizes* all factors at the current estimate into the information form — `Ω` (the
//! Gauss-Newton approximation of the Hessian, block-sparse) and `ξ = −b` (the negative gradient) — and takes a
//! step `δ` from it. The optimizers differ only in the step:
//!
//! - Gauss-Newton: `Ω δ = ξ`.
//! - Levenberg-Marquardt: `(Ω + λI) δ = ξ`, with step rejection and g2o's damping schedule.
//! - Dogleg: a trust-region blend of the Gauss-Newton and steepest-descent steps ([`dogleg`]).
//! - GraphSLAM (Thrun): the Gauss-Newton step computed by *reducing* the landmarks away, *solving* the pose
//!   system and *recovering* the landmarks ([`graphslam`]).
//!
//! The sparsity pattern is fixed for a problem, so the fill-reducing ordering and symbolic Cholesky are
//! computed once ([`linear_system`]) and only the numbers are refilled each iteration.

pub mod dogleg;
pub mod gauss_newton;
pub mod graphslam;
pub mod levenberg_marquardt;
pub mod linear_system;

use crate::factors::{FactorKind, RobustKernel};
use crate::graph::{Problem, Values};
use serde::Serialize;
use std::fmt;

/// Which step the optimizer takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Algorithm {
    GaussNewton,
    LevenbergMarquardt,
    /// Powell's dogleg trust region.
    Dogleg,
    /// Thrun's GraphSLAM: linearize, reduce, solve, recover.
    Graphslam,
}

impl Algorithm {
    pub fn name(&self) -> &'static str {
        match self {
            Algorithm::GaussNewton => "gauss-newton",
            Algorithm::LevenbergMarquardt => "levenberg-marquardt",
            Algorithm::Dogleg => "dogleg",
            Algorithm::Graphslam => "graphslam",
        }
    }
}

/// Levenberg-Marquardt's damping matrix `D` in `(Ω + λD) δ = ξ`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum LmDamping {
    /// `D = diag(Ω)` (Marquardt; Ceres' default): invariant to the units of each unknown.
    Marquardt,
    /// `D = I` (g2o's `OptimizationAlgorithmLevenberg`).
    Identity,
}

/// Robust kernels chosen per factor kind; a `None` kind applies to every kind not named otherwise.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RobustConfig {
    pub rules: Vec<(Option<FactorKind>, RobustKernel)>,
}

impl RobustConfig {
    /// The kernel for a kind: its own rule if any, else the `all` rule, else none.
    pub fn kernel(&self, kind: FactorKind) -> RobustKernel {
        let own = self.rules.iter().rev().find(|(k, _)| *k == Some(kind));
        let all = self.rules.iter().rev().find(|(k, _)| k.is_none());
        own.or(all).map(|(_, r)| *r).unwrap_or(RobustKernel::None)
    }
    /// Parse `KIND:KERNEL[:PARAM]`, e.g. `all:huber:1.345` or `point:cauchy:1`.
    pub fn parse_rule(s: &str) -> Result<(Option<FactorKind>, RobustKernel), String> {
        let (kind, kernel) = s
            .split_once(':')
            .ok_or_else(|| format!("expected KIND:KERNEL[:PARAM], got '{s}'"))?;
        let kind = if kind == "all" {
            None
        } else {
            Some(FactorKind::parse(kind).ok_or_else(|| {
                let names: Vec<_> = FactorKind::ALL.iter().map(|k| k.name()).collect();
                format!(
                    "unknown factor kind '{kind}' (expected all, {})",
                    names.join(", ")
                )
            })?)
        };
        Ok((kind, RobustKernel::parse(kernel)?))
    }
}

/// Solver settings. `Default` gives g2o-like behaviour for files (LM, 100 iterations).
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    pub algorithm: Algorithm,
    pub max_iterations: usize,
    /// Stop when χ² decreases by less than this fraction in an (accepted) iteration.
    pub relative_decrease: f64,
    /// Stop when the step's largest coordinate is below this.
    pub step_tolerance: f64,
    /// The lab's test: stop when the largest change of the state is below this (`None`: not used).
    pub state_tolerance: Option<f64>,
    pub robust: RobustConfig,
    /// Keep every iterate in the trace (for per-iteration error against ground truth).
    pub record_estimates: bool,
    /// With robust kernels: after the robust solve, solve again without kernels from its estimate. The kernels
    /// get the estimate past measurements that a bad start puts far off (Victoria Park from odometry); the
    /// plain pass then finds the least-squares minimum, whose χ² compares with other tools'.
    pub refine: bool,
    /// Levenberg-Marquardt: how the damping scales with each unknown.
    pub lm_damping: LmDamping,
    /// Levenberg-Marquardt with [`LmDamping::Marquardt`]: initial λ (relative to the diagonal).
    pub lm_initial_lambda: f64,
    /// Levenberg-Marquardt with [`LmDamping::Identity`]: initial λ = `lm_tau` × largest diagonal entry of Ω
    /// (g2o's τ = 1e-5).
    pub lm_tau: f64,
    /// Dogleg: initial trust-region radius (in the units of the state; GTSAM's default 1).
    pub dogleg_initial_radius: f64,
    /// Levenberg-Marquardt: rejected steps tried per iteration before giving up (g2o: 10).
    pub lm_max_trials: usize,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            algorithm: Algorithm::LevenbergMarquardt,
            max_iterations: 100,
            relative_decrease: 1e-6,
            step_tolerance: 1e-10,
            state_tolerance: None,
            robust: RobustConfig::default(),
            record_estimates: false,
            refine: false,
            lm_damping: LmDamping::Marquardt,
            lm_initial_lambda: 1e-8,
            lm_tau: 1e-5,
            lm_max_trials: 10,
            dogleg_initial_radius: 1.0,
        }
    }
}

/// One row of the per-iteration trace. Iteration 0 is the initial estimate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Iteration {
    pub iteration: usize,
    /// χ² after the iteration (with robust kernels applied, ρ summed, as g2o reports it).
    pub chi2: f64,
    /// Largest coordinate of the accepted step (0 for iteration 0).
    pub step_max: f64,
    /// Euclidean norm of the accepted step.
    pub step_norm: f64,
    /// Levenberg-Marquardt damping used for the accepted step.
    pub lambda: Option<f64>,
    /// Steps rejected before this one was accepted.
    pub rejected: usize,
    /// Seconds since the optimizer started.
    pub seconds: f64,
    /// 1, or 2 for the plain pass of [`Options::refine`].
    pub pass: u8,
}

/// Everything the optimizer did, iteration by iteration.
#[derive(Debug, Clone, Default)]
pub struct Trace {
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
    /// Levenberg-Marquardt found no step that lowers χ² (the estimate is at a minimum to machine precision,
    /// or the problem is badly conditioned).
    NoImprovement,
    /// χ² became non-finite or grew by orders of magnitude.
    Diverged,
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
        )
    }
    pub fn describe(&self) -> &'static str {
        match self {
            StopReason::RelativeDecrease => "converged: relative decrease of chi2 below tolerance",
            StopReason::StepSize => "converged: step below tolerance",
            StopReason::StateChange => "converged: largest state change below tolerance",
            StopReason::MaxIterations => "not converged: iteration limit reached",
            StopReason::NoImprovement => "converged: no step lowers chi2 further",
            StopReason::Diverged => "diverged: chi2 not finite or exploding",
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
    pub algorithm: Algorithm,
    pub chi2_initial: f64,
    pub chi2_final: f64,
    pub iterations: usize,
    pub converged: bool,
    pub stop_reason: StopReason,
    /// Optimizer time, from the first linearization to the last update.
    pub seconds_optimize: f64,
    /// Of which: symbolic analysis (ordering, elimination tree), done once.
    pub seconds_symbolic: f64,
    pub seconds_linearize: f64,
    pub seconds_factorize: f64,
}

/// The solved estimate with its trace and summary.
#[derive(Debug, Clone)]
pub struct Solution {
    pub values: Values,
    pub trace: Trace,
    pub summary: Summary,
}

/// Why a solve could not be carried out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    #[error("the problem is invalid: {0}")]
    Problem(#[from] crate::graph::ProblemError),
    #[error(
        "the linear system is singular: {variable} is not constrained (coordinate {coordinate}); \
         add a measurement or prior that fixes it"
    )]
    Singular { variable: String, coordinate: usize },
    #[error(
        "{variable} (and {others} other variable(s) linked to it) is not connected to any fixed pose or prior: \
         nothing ties it to the rest of the map; add a measurement that links it, or a prior"
    )]
    Unanchored { variable: String, others: usize },
    #[error("the problem has no free variables")]
    Empty,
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
    if !options.refine || options.robust.rules.is_empty() {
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
    match options.algorithm {
        Algorithm::GaussNewton => gauss_newton::solve(problem, options),
        Algorithm::LevenbergMarquardt => levenberg_marquardt::solve(problem, options),
        Algorithm::Dogleg => dogleg::solve(problem, options),
        Algorithm::Graphslam => graphslam::solve(problem, options),
    }
}

/// The robust pass followed by the plain one: one trace (the plain pass's rows renumbered after the robust
/// pass's, its iteration 0 — the plain χ² of the robust estimate — kept as the boundary), times added, the
/// final χ² and stop reason the plain pass's.
fn join_passes(first: Solution, second: Solution) -> Solution {
    let (n, t) = (first.summary.iterations, first.summary.seconds_optimize);
    let mut trace = first.trace;
    for mut it in second.trace.iterations {
        it.iteration += n;
        it.seconds += t;
        it.pass = 2;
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
        chi2_initial: a.chi2_initial,
        ..b
    };
    Solution {
        values: second.values,
        trace,
        summary,
    }
}

/// Bookkeeping shared by the optimizers: the trace, the clock, and the stopping tests.
pub(crate) struct Recorder<'a> {
    options: &'a Options,
    start: std::time::Instant,
    pub trace: Trace,
    pub chi2_initial: f64,
    pub seconds_symbolic: f64,
    pub seconds_linearize: f64,
    pub seconds_factorize: f64,
}

impl<'a> Recorder<'a> {
    pub fn new(options: &'a Options, start: std::time::Instant) -> Self {
        Self {
            options,
            start,
            trace: Trace::default(),
            chi2_initial: f64::NAN,
            seconds_symbolic: 0.0,
            seconds_linearize: 0.0,
            seconds_factorize: 0.0,
        }
    }

    pub fn initial(&mut self, chi2: f64, values: &Values) {
        self.chi2_initial = chi2;
        self.push(0, chi2, &[], None, 0, values);
    }

    /// Record an accepted iteration.
    pub fn push(
        &mut self,
        iteration: usize,
        chi2: f64,
        step: &[f64],
        lambda: Option<f64>,
        rejected: usize,
        values: &Values,
    ) {
        let step_max = step.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let step_norm = step.iter().fold(0.0, |s, v| s + v * v).sqrt();
        self.trace.iterations.push(Iteration {
            iteration,
            chi2,
            step_max,
            step_norm,
            lambda,
            rejected,
            seconds: self.start.elapsed().as_secs_f64(),
            pass: 1,
        });
        if self.options.record_estimates {
            self.trace.estimates.push(values.clone());
        }
    }

    /// The stopping tests after an accepted step from `chi2_before` to `chi2_after`.
    pub fn stop_test(&self, chi2_before: f64, chi2_after: f64, step: &[f64]) -> Option<StopReason> {
        if !chi2_after.is_finite() || step.iter().any(|v| !v.is_finite()) {
            return Some(StopReason::Diverged);
        }
        let step_max = step.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if let Some(tol) = self.options.state_tolerance {
            // The lab's rule is the only convergence test when it is asked for.
            return (step_max < tol).then_some(StopReason::StateChange);
        }
        if step_max < self.options.step_tolerance {
            return Some(StopReason::StepSize);
        }
        let decrease = chi2_before - chi2_after;
        if decrease >= 0.0
            && decrease <= self.options.relative_decrease * chi2_before.max(f64::MIN_POSITIVE)
        {
            return Some(StopReason::RelativeDecrease);
        }
        None
    }

    pub fn finish(self, values: Values, stop_reason: StopReason) -> Solution {
        let last = self
            .trace
            .iterations
            .last()
            .map(|i| (i.iteration, i.chi2))
            .unwrap_or((0, self.chi2_initial));
        let summary = Summary {
            algorithm: self.options.algorithm,
            chi2_initial: self.chi2_initial,
            chi2_final: last.1,
            iterations: last.0,
            converged: stop_reason.converged(),
            stop_reason,
            seconds_optimize: self.start.elapsed().as_secs_f64(),
            seconds_symbolic: self.seconds_symbolic,
            seconds_linearize: self.seconds_linearize,
            seconds_factorize: self.seconds_factorize,
        };
        Solution {
            values,
            trace: self.trace,
            summary,
        }
    }
}

/// The full system over the free variables, and a recorder whose clock starts now.
pub(crate) fn setup<'a>(
    problem: &Problem,
    options: &'a Options,
) -> Result<(Recorder<'a>, linear_system::LinearSystem), SolveError> {
    let rec = Recorder::new(options, std::time::Instant::now());
    let gauge = problem.gauge();
    check_anchored(problem, &gauge)?;
    let layout = linear_system::Layout::new(problem, &gauge, true);
    if layout.n == 0 {
        return Err(SolveError::Empty);
    }
    Ok((rec, linear_system::LinearSystem::new(problem, layout)))
}

/// [`setup`] plus the symbolic Cholesky of the full system (ordering and elimination tree, timed as symbolic).
pub(crate) fn setup_full<'a>(
    problem: &Problem,
    options: &'a Options,
) -> Result<
    (
        Recorder<'a>,
        linear_system::LinearSystem,
        linear_system::Cholesky,
    ),
    SolveError,
> {
    let (mut rec, sys) = setup(problem, options)?;
    let t = std::time::Instant::now();
    let chol = linear_system::Cholesky::new(&sys.omega)?;
    lap(&mut rec.seconds_symbolic, t);
    Ok((rec, sys, chol))
}

/// Every variable must be linked, through factors, to a held pose or to a factor on one variable (a prior, a
/// GPS fix, …): otherwise its part of the graph can move freely and the system is singular. Levenberg-Marquardt
/// would hide that behind its damping, so it is checked here, for every optimizer, by a union-find over factors.
fn check_anchored(problem: &Problem, fixed: &[bool]) -> Result<(), SolveError> {
    use crate::factors::Var;
    let (np, nl) = (problem.num_poses(), problem.num_landmarks());
    let n = np + nl + problem.initial.biases.len();
    let index = |v: Var| match v {
        Var::Pose(i) => i,
        Var::Landmark(j) => np + j,
        Var::Bias(k) => np + nl + k,
    };
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    let mut anchored = vec![false; n];
    for (i, &f) in fixed.iter().enumerate() {
        anchored[i] |= f;
    }
    for f in &problem.factors {
        let vars = f.vars();
        if vars.len() == 1 {
            anchored[index(vars[0])] = true;
        }
        for w in vars.windows(2) {
            let (a, b) = (
                find(&mut parent, index(w[0])),
                find(&mut parent, index(w[1])),
            );
            parent[a] = b;
        }
    }
    let mut root_anchored = vec![false; n];
    for x in 0..n {
        if anchored[x] {
            let r = find(&mut parent, x);
            root_anchored[r] = true;
        }
    }
    // Biases are offsets of sensors, anchored by the measurements they enter; only poses and landmarks count.
    let mut first_free: Option<usize> = None;
    let mut count = 0;
    for x in 0..np + nl {
        let r = find(&mut parent, x);
        if !root_anchored[r] {
            let first = *first_free.get_or_insert(x);
            if find(&mut parent, first) == r {
                count += 1;
            }
        }
    }
    match first_free {
        None => Ok(()),
        Some(x) => {
            let var = if x < np {
                Var::Pose(x)
            } else {
                Var::Landmark(x - np)
            };
            Err(SolveError::Unanchored {
                variable: problem.describe(var),
                others: count - 1,
            })
        }
    }
}

/// The loop shared by Gauss-Newton and GraphSLAM, which take every step they compute: linearize at the
/// estimate, `step(Ω, ξ)`, apply, test. They differ only in how `step` solves `Ω δ = ξ`.
pub(crate) fn undamped_iterations(
    problem: &Problem,
    options: &Options,
    mut rec: Recorder<'_>,
    mut sys: linear_system::LinearSystem,
    mut step: impl FnMut(&linear_system::LinearSystem, &[f64]) -> Result<Vec<f64>, SolveError>,
) -> Result<Solution, SolveError> {
    let mut values = problem.initial.clone();
    let mut chi2 = linear_system::robust_chi2(problem, &values, &options.robust);
    rec.initial(chi2, &values);
    let mut stop = StopReason::MaxIterations;
    for iteration in 1..=options.max_iterations {
        let t = std::time::Instant::now();
        sys.linearize(problem, &values, &options.robust);
        sys.check_diagonal_blocks(problem)?;
        let xi = sys.xi();
        lap(&mut rec.seconds_linearize, t);
        let t = std::time::Instant::now();
        let delta = step(&sys, &xi)?;
        lap(&mut rec.seconds_factorize, t);
        sys.layout.apply(&mut values, &delta);
        let chi2_new = linear_system::robust_chi2(problem, &values, &options.robust);
        rec.push(iteration, chi2_new, &delta, None, 0, &values);
        let test = rec.stop_test(chi2, chi2_new, &delta);
        chi2 = chi2_new;
        if let Some(reason) = test {
            stop = reason;
            break;
        }
    }
    Ok(rec.finish(values, stop))
}

/// Seconds since `t`, added to `acc`.
pub(crate) fn lap(acc: &mut f64, t: std::time::Instant) {
    *acc += t.elapsed().as_secs_f64();
}

#[cfg(test)]
mod tests;
