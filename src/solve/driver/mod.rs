//! The one optimizer loop: linearize, propose a step, accept or reject it, record, test for a stop.
//!
//! What differs between methods is a [`StepPolicy`]: how a step is proposed from the linearized system, and
//! whether a trial is accepted. Gauss-Newton, Levenberg-Marquardt and dogleg are one file each; a new method
//! (a line search, a GNC outer schedule of kernels) is one more implementation of the trait.

use super::linear_solver::{Deferred, SparseSolver, analyse, system};
use super::linear_system::LinearSystem;
use super::robust::{self, FactorWeights};
use super::{Damping, Options, Solution, SolveError, StopReason, checks};
use crate::graph::{Problem, Values};
use std::time::Instant;

mod line_search;
mod record;
mod settle;

use line_search::search_along;
pub use line_search::{MAX_EXTRAPOLATION, MIN_EXTRAPOLATION, extrapolation};
use record::Recorder;
pub use record::{MAX_POSTPONED_ROBUST, MAX_POSTPONED_STOPS, SETTLED_LAST_DECREASE, SHRUNK_STEP};

/// The linearized problem at the current estimate, with its linear solver and `ξ`.
pub struct Linearization<'a> {
    /// The problem being solved.
    pub problem: &'a Problem,
    /// The solve's options.
    pub options: &'a Options,
    /// `Ω` and `b` at the current estimate (a policy may damp `Ω`'s diagonal).
    pub sys: LinearSystem,
    /// The linear solver, holding its symbolic analysis across iterations.
    pub solver: Box<dyn SparseSolver>,
    /// `ξ = −b` at the current estimate.
    pub xi: Vec<f64>,
    /// The held poses (the gauge), for the structural rank proof at the end.
    pub fixed: Vec<bool>,
    /// The robust state beside the estimate: switch values and GNC weights.
    pub weights: FactorWeights,
    /// Whether the solver holds a factorization of an earlier `Ω` of this pattern that
    /// [`Linearization::solve_reusing`] may precondition with ([`super::reuse`]).
    pub reusable: bool,
    /// In a robust solve, each factor's χ² at the estimate the iteration started from, before its step
    /// (empty otherwise): one residual pass read by the race's marks, GNC's weights and the pattern.
    pub chi2: Vec<f64>,
    /// In a robust solve, each factor's χ² at the last trial whose cost was evaluated
    /// ([`Linearization::cost_recording`]): once that trial is accepted it is the next iteration's
    /// [`Linearization::chi2`], so the residual pass is not made twice.
    next_chi2: Vec<f64>,
    /// Whether [`Linearization::next_chi2`] is of the estimate the run now stands at (an accepted trial,
    /// not taken further by the line search).
    next_chi2_current: bool,
}

impl Linearization<'_> {
    /// The robust cost at `values` under the current weights.
    pub fn cost(&self, values: &Values) -> f64 {
        robust::total_cost(self.problem, &self.options.robust, &self.weights, values)
    }

    /// [`Linearization::cost`], keeping each factor's χ² at `values` in a robust solve
    /// ([`Linearization::next_chi2`]): the same sum, term by term in the same order.
    fn cost_recording(&mut self, values: &Values) -> f64 {
        self.next_chi2_current = false;
        let robust = &self.options.robust;
        if robust.is_plain() {
            return self.cost(values);
        }
        let factors = &self.problem.factors;
        self.next_chi2.resize(factors.len(), 0.0);
        let (weights, next) = (&self.weights, &mut self.next_chi2);
        (0..factors.len())
            .map(|k| {
                let f = &factors[k];
                let s = f.chi2(values);
                next[k] = s;
                robust::term(robust, weights, k, f, s).cost
            })
            .sum()
    }

    /// [`Linearization::cost`] at the estimate the iteration started from, from its factors' χ² where
    /// they are kept ([`Linearization::chi2`]): after a reweighting, no residual pass.
    fn cost_at_start(&self, values: &Values) -> f64 {
        let factors = &self.problem.factors;
        if self.chi2.len() != factors.len() {
            return self.cost(values);
        }
        let robust = &self.options.robust;
        (0..factors.len())
            .map(|k| robust::term(robust, &self.weights, k, &factors[k], self.chi2[k]).cost)
            .sum()
    }

    /// Each factor's χ² at `values`, the estimate the iteration starts from, into
    /// [`Linearization::chi2`]: taken over from the accepted trial's cost where it is that estimate's.
    fn chi2_at_start(&mut self, values: &Values) {
        if std::mem::take(&mut self.next_chi2_current) {
            std::mem::swap(&mut self.chi2, &mut self.next_chi2);
            return;
        }
        self.chi2.clear();
        self.chi2
            .extend(self.problem.factors.iter().map(|f| f.chi2(values)));
    }

    /// Factorize `Ω` as it stands and solve `Ω δ = ξ` (the Gauss-Newton step, when `Ω` is undamped).
    pub fn factorize_and_solve(&mut self) -> Result<Vec<f64>, SolveError> {
        self.solver.factorize(&mut self.sys, self.problem)?;
        Ok(self.solver.solve(&self.sys, &self.xi))
    }

    /// [`Linearization::factorize_and_solve`] with the step computed in `ξ`'s place, which it takes (for a
    /// system factorized in place, whose next use linearizes again anyway): one vector fewer. Returns the
    /// step and `ξᵀδ`.
    pub fn factorize_and_solve_taking_xi(&mut self) -> Result<(Vec<f64>, f64), SolveError> {
        self.solver.factorize(&mut self.sys, self.problem)?;
        let mut x = std::mem::take(&mut self.xi);
        let xi_delta = self.solver.solve_in_place(&self.sys, &mut x);
        Ok((x, xi_delta))
    }

    /// [`Linearization::factorize_and_solve`], or for a large plain least-squares system with the full
    /// Cholesky, the same step by conjugate gradients preconditioned with the previous factorization
    /// ([`super::reuse`]), factorizing only when they do not converge.
    pub fn solve_reusing(&mut self) -> Result<Vec<f64>, SolveError> {
        if self.reusable
            && let Some((x, _)) = super::reuse::solve(&self.sys, &mut *self.solver, &self.xi)
        {
            return Ok(x);
        }
        let x = self.factorize_and_solve()?;
        // The in-place factorization overwrites the Ω that conjugate gradients would multiply by: there
        // the factor costs no more than a few products anyway (faer would not go supernodal).
        self.reusable = self.options.robust.is_plain()
            && self.solver.keeps_omega()
            && self.options.effective_linear_solver() == super::LinearSolver::Cholesky
            && self.solver.factor_len() >= super::reuse::MIN_FACTOR_LEN;
        Ok(x)
    }
}

/// What a policy offers the loop.
pub enum Proposal {
    /// A trial step `δ`, one entry per scalar unknown of the layout.
    Step(Vec<f64>),
    /// No step this time (a damped factorization failed): counts as a rejection, ask again.
    Retry,
    /// No step lowers χ² any more.
    GiveUp,
}

/// The policy's verdict on a trial step.
pub enum Verdict {
    /// Keep the step: the estimate moves and the problem is linearized again.
    Accept,
    /// Discard the step and ask for another (a policy adapts its damping first).
    Reject,
    /// Discard the step and stop: no step lowers χ² any more.
    GiveUp,
}

/// One method's step rule.
pub trait StepPolicy {
    /// Once after each linearization, before the first proposal (factorize, reset per-iteration counters).
    fn prepare(&mut self, lin: &mut Linearization, iteration: usize) -> Result<(), SolveError>;
    /// A step from the current linearization.
    fn propose(&mut self, lin: &mut Linearization) -> Result<Proposal, SolveError>;
    /// Accept or reject the trial `delta`, which takes χ² from `chi2` to `chi2_new` (maybe not finite),
    /// updating the policy's own state (damping, radius).
    fn judge(&mut self, lin: &Linearization, delta: &[f64], chi2: f64, chi2_new: f64) -> Verdict;
    /// The damping or radius to record beside an accepted step (after [`StepPolicy::judge`]).
    fn damping(&self) -> Option<Damping>;
    /// Whether, after a successful iteration, the linear solver holds the factorization of the undamped `Ω`
    /// of the current linearization (Gauss-Newton, dogleg): the rank check then costs one solve.
    fn holds_undamped_factorization(&self) -> bool {
        false
    }
    /// Whether [`StepPolicy::propose`] reads `Ω` (to damp and factorize it). Where the factorization is
    /// in place, the loop then linearizes again at the same estimate before a second proposal, so that `Ω`
    /// is there (the same numbers). Dogleg's proposals reuse the steps it prepared.
    fn proposes_from_omega(&self) -> bool {
        true
    }
    /// Before each linearization: update per-factor weights at `values` (graduated non-convexity). Returns
    /// whether they changed, so that the cost is re-evaluated.
    fn reweight(&mut self, _lin: &mut Linearization, _values: &Values) -> bool {
        false
    }
    /// A stopping test fired at `values`: whether the run may end now (a GNC schedule must finish first;
    /// it may move to its next phase instead).
    fn may_stop(&mut self, _lin: &mut Linearization, _values: &Values) -> bool {
        true
    }
    /// Before each iteration: whether to give the run up (a `--robust auto` start that another start has
    /// already beaten). The run then ends as if at its iteration limit.
    fn abandon(&mut self, _lin: &Linearization, _values: &Values, _iteration: usize) -> bool {
        false
    }
    /// After the linearization, before the factorization (the pattern's analysis known): whether the
    /// factorization would cost too much to be worth it (a parked `--robust auto` start). The run then
    /// ends as if at its iteration limit.
    fn too_costly(&mut self, _lin: &Linearization, _values: &Values) -> bool {
        false
    }
    /// A looser relative-decrease test for the present phase (a GNC warm start needs only to get close).
    fn relative_decrease(&self) -> Option<f64> {
        None
    }
    /// Whether a robust run's factor weights stay as they are for the next iteration unless the run stops
    /// (GNC's TLS phase once its schedule is done): from here it is least squares with fixed weights, so
    /// the stop predicted from the last factorization (`settle::settled_by_chord`) applies.
    fn weights_final(&self) -> bool {
        false
    }
    /// The decrease of χ² the accepted step's quadratic model predicted (`None`: the policy keeps none). The
    /// relative-decrease test then trusts a small decrease only where the model too expected little, or
    /// where the step did at least [`MIN_TRUSTED_GAIN`] of what the model promised.
    fn predicted_decrease(&self) -> Option<f64> {
        None
    }
    /// After an accepted step from `chi2` to `chi2_new`: a longer multiple `α > 1` of it worth one more
    /// evaluation of χ² ([`extrapolation`]; `None`: take the step as it is).
    fn extrapolation(&self, _chi2: f64, _chi2_new: f64) -> Option<f64> {
        None
    }
    /// Whether the next linearization is to be Newton's: the residuals' curvature added to `JᵀΩJ`
    /// ([`LinearSystem::curvature`]). Read before each linearization; a policy that turns it off (its
    /// Newton system would not factorize) gets the estimate linearized again before its next proposal.
    fn newton(&self) -> bool {
        false
    }
}

/// The gain ratio (actual over predicted decrease) from which a step's small decrease is taken to mean
/// that χ² has stopped falling. A step below it did not do what its model promised, so its decrease says
/// little of what the next would do: on Victoria Park from odometry, Levenberg-Marquardt's step at
/// iteration 59 lowered χ² by 0.16 (3·10⁻⁷ of it) at a gain ratio of 0.15, and the next ten steps by 60.
pub const MIN_TRUSTED_GAIN: f64 = 0.25;

/// Run `policy` on `problem` from its initial estimate.
pub fn run(
    problem: &Problem,
    options: &Options,
    policy: &mut dyn StepPolicy,
) -> Result<Solution, SolveError> {
    run_keeping(problem, options, policy).map(|(solution, _)| solution)
}

/// [`run`], handing back the linear system of the last iteration too (its pattern and analysis, for
/// the audit's marginals: [`super::covariance::predicted_covariances_in`]).
pub fn run_keeping(
    problem: &Problem,
    options: &Options,
    policy: &mut dyn StepPolicy,
) -> Result<(Solution, LinearSystem), SolveError> {
    let start = Instant::now();
    let mut rec = Recorder::new(options, start);
    let mut lin = setup(problem, options, &mut rec)?;
    let mut values = problem.initial.clone();
    let mut chi2 = lin.cost_recording(&values);
    lin.next_chi2_current = true;
    let robust = (&options.robust, &lin.weights);
    checks::finite_chi2(problem, &values, robust, chi2, "at the initial estimate")?;
    rec.initial(chi2, &values);
    let mut stop = StopReason::MaxIterations;
    let mut linearized = false;
    let mut strict = false;
    for iteration in 1..=options.max_iterations {
        if !options.robust.is_plain() {
            lin.chi2_at_start(&values);
        }
        if policy.abandon(&lin, &values, iteration) {
            break;
        }
        linearized = true;
        if policy.reweight(&mut lin, &values) {
            chi2 = lin.cost_at_start(&values);
        }
        weigh_at_start(&mut lin, &values, &mut rec);
        refresh_pattern(&mut lin, &mut rec, std::mem::take(&mut strict))?;
        lin.sys.curvature = policy.newton();
        linearize(&mut lin, &values, &mut rec)?;
        if policy.too_costly(&lin, &values) {
            break;
        }
        let t = Instant::now();
        if let Err(e) = policy.prepare(&mut lin, iteration) {
            return Err(diagnosed(&mut lin, &values, &mut rec, e));
        }
        lap(&mut rec.seconds_factorize, t);
        let state = (&mut values, &mut chi2);
        if let Some(reason) = iterate(&mut lin, policy, &mut rec, state, iteration)? {
            if reason.converged() && !policy.may_stop(&mut lin, &values) {
                chi2 = lin.cost(&values);
                continue;
            }
            // Factors that came back lightly were left waiting ([`LinearSystem::next_pattern`]): the
            // run stops only at the optimum of a pattern that holds them all.
            if reason.converged() {
                weigh(&mut lin, &values, &mut rec);
                if lin.sys.lacks_weighing_factor() {
                    strict = true;
                    continue;
                }
            }
            stop = reason;
            break;
        }
    }
    final_rank(&mut lin, &values, &mut rec, &*policy, linearized)?;
    let weights = robust::final_weights(problem, &options.robust, &lin.weights, &values);
    let converged = stop.converged();
    let mut solution = rec.finish(values, stop);
    if !options.robust.is_plain() {
        // The cost under the weights the run ended with: a run that stopped before its first step (an
        // answer it started from) would otherwise report its initial cost, under the weights it had
        // before its first reweighting (every false closure at full weight).
        solution.summary.chi2_final = chi2;
    }
    solution.summary.factor_precision = lin.solver.precision();
    solution.weights = weights;
    solution.pruned = lin.sys.pruned_count();
    keep_factor_at_answer(&mut lin, &*policy, converged);
    Ok((solution, lin.sys))
}

/// A converged robust run ends on the factor of its final weights (a change of weights would have
/// linearized again), unless the rank test or the damping changed it: mark it for the audit's marginals
/// ([`LinearSystem::factor_at_answer`] in place; faer's Cholesky handed over as
/// [`LinearSystem::answer_factor`] otherwise).
fn keep_factor_at_answer(lin: &mut Linearization, policy: &dyn StepPolicy, converged: bool) {
    let lambda = policy.damping().map_or(0.0, |d| d.lambda().unwrap_or(0.0));
    let at_answer = converged
        && !lin.options.robust.is_plain()
        && !lin.sys.curvature_added
        && lambda <= ANSWER_FACTOR_DAMPING;
    if !at_answer {
        return;
    }
    let omega = &lin.sys.omega;
    if omega.factorizes_in_place() {
        lin.sys.factor_at_answer = !omega.holds_matrix() && omega.represents_matrix();
    } else {
        let solver = std::mem::replace(
            &mut lin.solver,
            Box::new(Deferred::new(super::LinearSolver::Cholesky, 0)),
        );
        lin.sys.answer_factor = solver.into_cholesky();
    }
}

/// The largest Levenberg-Marquardt λ (relative to `Ω`'s diagonal, Marquardt's scaling) at which the
/// factor a run ends on stands for the answer's `Ω` in the audit's marginals
/// ([`LinearSystem::factor_at_answer`]): the marginals then move by about that fraction, far inside the
/// audit's factor-of-three gaps. Converged runs end at 10⁻¹⁰–10⁻⁴.
pub const ANSWER_FACTOR_DAMPING: f64 = 1e-3;

/// In a robust solve: factorize only the factors that weigh ([`LinearSystem::next_pattern`]). Rejected
/// outliers leave the pattern, so the factorizations cost about what the clean problem's do (random false
/// loop closures fill a Cholesky factor many times over); a factor whose weight comes back re-enters. Each
/// change costs one symbolic analysis. Returns whether the pattern changed.
fn refresh_pattern(
    lin: &mut Linearization,
    rec: &mut Recorder,
    strict: bool,
) -> Result<bool, SolveError> {
    let Some(active) = lin.sys.next_pattern(lin.problem, strict) else {
        return Ok(false);
    };
    let t = Instant::now();
    let layout = lin.sys.layout.clone();
    let seen = lin.sys.take_weights_seen();
    let kind = lin.options.effective_linear_solver();
    // The old Ω's buffer holds the new one's values: its pages are already resident.
    let recycled = lin.sys.omega.take_values();
    lin.sys = system(kind, lin.problem, layout, active)?;
    lin.sys.omega.adopt_values(recycled);
    lin.sys.put_weights_seen(seen);
    lin.solver = analyse(kind, &lin.sys, lin.options.single_precision_from)?;
    lin.reusable = false;
    rec.reanalyses += 1;
    lap(&mut rec.seconds_symbolic, t);
    Ok(true)
}

/// Damping (and a lucky rounding in Gauss-Newton) can hide a free direction: test the undamped system,
/// unless the structure proves its rank at the final estimate ([`checks::rank_proven`]: anchored pose graphs
/// and point-landmark maps, with any kernel, gyro or GPS, cost one pass over the factors). The test uses the last linearization, the one the final step came
/// from, and the factorization the policy already holds when it is undamped (one solve); otherwise it
/// costs one factorization of that `Ω`, and a linearization too when no iteration ran.
fn final_rank(
    lin: &mut Linearization,
    values: &Values,
    rec: &mut Recorder,
    policy: &dyn StepPolicy,
    linearized: bool,
) -> Result<(), SolveError> {
    let robust = &lin.options.robust;
    if checks::rank_proven(lin.problem, &lin.fixed, values, robust, &lin.weights) {
        return Ok(());
    }
    // The rank is Gauss-Newton's `JᵀΩJ`'s: a last Newton linearization is made again without the curvature.
    let newton = std::mem::take(&mut lin.sys.curvature);
    let from_factor = linearized && !newton && policy.holds_undamped_factorization();
    if !linearized {
        // A robust solve that ran no iteration still holds the empty pattern it started with.
        weigh(lin, values, rec);
        refresh_pattern(lin, rec, false)?;
    }
    // Where the factorization was in place, Ω is not kept: it is linearized again, at the final estimate.
    if !linearized || newton || (!from_factor && !lin.sys.omega.holds_matrix()) {
        linearize(lin, values, rec)?;
    }
    let t = Instant::now();
    let result = if from_factor {
        checks::rank_of_factorization(lin)
    } else {
        checks::undamped_rank(lin)
    };
    lap(&mut rec.seconds_factorize, t);
    result.map_err(|e| diagnosed(lin, values, rec, e))
}

/// A failed factorization's error, diagnosed on `Ω` ([`checks::diagnose`]: singular or badly scaled):
/// where an in-place factorization broke `Ω` off part way, it is linearized again at `values` first.
fn diagnosed(
    lin: &mut Linearization,
    values: &Values,
    rec: &mut Recorder,
    e: SolveError,
) -> SolveError {
    if matches!(e, SolveError::Singular { .. })
        && !lin.sys.omega.represents_matrix()
        && let Err(other) = linearize(lin, values, rec)
    {
        return other;
    }
    checks::diagnose(&lin.sys, lin.problem, e)
}

/// The full system over the free variables, its structural checks, and the linear solver's analysis.
fn setup<'a>(
    problem: &'a Problem,
    options: &'a Options,
    rec: &mut Recorder,
) -> Result<Linearization<'a>, SolveError> {
    let gauge = problem.gauge();
    checks::check_anchored(problem, &gauge)?;
    checks::check_rotation_freedom(problem, &gauge)?;
    let layout = super::linear_system::Layout::new(problem, &gauge, true);
    if layout.n == 0 {
        return Err(SolveError::Empty);
    }
    // The pattern counts as symbolic analysis: for the full Cholesky it includes the ordering.
    let t = Instant::now();
    let kind = options.effective_linear_solver();
    let (sys, solver): (_, Box<dyn SparseSolver>) = if options.robust.is_plain() {
        let sys = system(kind, problem, layout, Vec::new())?;
        let solver = analyse(kind, &sys, options.single_precision_from)?;
        (sys, solver)
    } else {
        // A robust solve learns which factors weigh before it analyses a pattern: until then the system
        // holds none ([`LinearSystem::next_pattern`] always replaces it), so that random false edges are
        // never ordered or laid out.
        let none = vec![false; problem.factors.len()];
        (
            system(kind, problem, layout, none)?,
            Box::new(Deferred::new(kind, options.single_precision_from)),
        )
    };
    lap(&mut rec.seconds_symbolic, t);
    let xi = vec![0.0; sys.layout.n];
    Ok(Linearization {
        problem,
        options,
        sys,
        solver,
        xi,
        fixed: gauge,
        weights: FactorWeights::new(problem, &options.robust),
        reusable: false,
        chi2: Vec::new(),
        next_chi2: Vec::new(),
        next_chi2_current: false,
    })
}

/// A robust solve's factor weights at `values`, which decide the next pattern (counted as linearization).
fn weigh(lin: &mut Linearization, values: &Values, rec: &mut Recorder) {
    let t = Instant::now();
    let robust = &lin.options.robust;
    lin.sys
        .weigh(lin.problem, values, robust, &lin.weights, None);
    lap(&mut rec.seconds_linearize, t);
}

/// [`weigh`] at the estimate the iteration started from, whose χ² per factor `lin.chi2` holds.
fn weigh_at_start(lin: &mut Linearization, values: &Values, rec: &mut Recorder) {
    let t = Instant::now();
    let robust = &lin.options.robust;
    let chi2 = (lin.chi2.len() == lin.problem.factors.len()).then_some(&lin.chi2[..]);
    lin.sys
        .weigh(lin.problem, values, robust, &lin.weights, chi2);
    lap(&mut rec.seconds_linearize, t);
}

/// Linearize at `values`, check what came out, and set `ξ`.
fn linearize(
    lin: &mut Linearization,
    values: &Values,
    rec: &mut Recorder,
) -> Result<(), SolveError> {
    let t = Instant::now();
    // `b` is built in the last `ξ`'s buffer and becomes the next `ξ`: the two are never held at once.
    lin.sys.b = std::mem::take(&mut lin.xi);
    lin.sys
        .linearize(lin.problem, values, &lin.options.robust, &lin.weights);
    checks::finite_linearization(lin, values)?;
    // Newton's curvature may leave a diagonal block indefinite away from the minimum; the structure it
    // checks is that of the Gauss-Newton linearizations before, which passed.
    if !lin.sys.curvature {
        lin.sys
            .check_diagonal_blocks(lin.problem)
            .map_err(|e| checks::degenerate_sighting(lin.problem, values, e))
            .map_err(|e| checks::diagnose(&lin.sys, lin.problem, e))?;
    }
    lin.xi = std::mem::take(&mut lin.sys.b);
    lin.xi.iter_mut().for_each(|v| *v = -*v);
    lap(&mut rec.seconds_linearize, t);
    Ok(())
}

/// Propose and judge steps until one is accepted (then record it and run the stop tests) or the policy
/// gives up.
fn iterate(
    lin: &mut Linearization,
    policy: &mut dyn StepPolicy,
    rec: &mut Recorder,
    (values, chi2): (&mut Values, &mut f64),
    iteration: usize,
) -> Result<Option<StopReason>, SolveError> {
    let mut rejected = 0;
    loop {
        if policy.proposes_from_omega()
            && (!lin.sys.omega.holds_matrix() || lin.sys.curvature != policy.newton())
        {
            // An in-place factorization took Ω, or the policy gave Newton's system up: the same estimate
            // gives Ω back.
            lin.sys.curvature = policy.newton();
            linearize(lin, values, rec)?;
        }
        let t = Instant::now();
        let proposal = match policy.propose(lin) {
            Ok(p) => p,
            Err(e) => return Err(diagnosed(lin, values, rec, e)),
        };
        lap(&mut rec.seconds_factorize, t);
        let delta = match proposal {
            Proposal::Step(delta) => delta,
            Proposal::Retry => {
                rejected += 1;
                continue;
            }
            Proposal::GiveUp => return Ok(Some(StopReason::NoImprovement)),
        };
        checks::finite_step(lin, &delta, iteration)?;
        let mut trial = values.clone();
        lin.sys.layout.apply(&mut trial, &delta);
        let switches = trial_switches(lin, values, &delta);
        let before = switches.map(|s| std::mem::replace(&mut lin.weights.switches, s));
        let chi2_new = lin.cost_recording(&trial);
        match policy.judge(lin, &delta, *chi2, chi2_new) {
            Verdict::Accept => {
                let step = (delta, trial, chi2_new, before.is_none());
                return accepted(
                    lin,
                    policy,
                    rec,
                    (values, chi2),
                    step,
                    (iteration, rejected),
                );
            }
            Verdict::Reject => rejected += 1,
            Verdict::GiveUp => {
                restore_switches(lin, before);
                return Ok(Some(StopReason::NoImprovement));
            }
        }
        restore_switches(lin, before);
    }
}

/// An accepted step `delta` to `trial` (χ² `chi2_new`): taken further where the line search finds a lower
/// χ² along it (`searchable`: no switch variables move with it), checked, recorded, and put to the stop tests.
fn accepted(
    lin: &mut Linearization,
    policy: &dyn StepPolicy,
    rec: &mut Recorder,
    (values, chi2): (&mut Values, &mut f64),
    (mut delta, mut trial, mut chi2_new, searchable): (Vec<f64>, Values, f64, bool),
    (iteration, rejected): (usize, usize),
) -> Result<Option<StopReason>, SolveError> {
    if searchable
        && let Some(alpha) = policy.extrapolation(*chi2, chi2_new)
        && let Some((alpha, far, chi2_far)) =
            search_along(lin, values, &delta, (*chi2, chi2_new), alpha)
    {
        delta.iter_mut().for_each(|d| *d *= alpha);
        (trial, chi2_new) = (far, chi2_far);
        rec.extrapolated(alpha);
    } else {
        // The factors' χ² recorded with the trial's cost are the new estimate's.
        lin.next_chi2_current = true;
    }
    let when = format!("after iteration {iteration}");
    let robust = (&lin.options.robust, &lin.weights);
    checks::finite_chi2(lin.problem, &trial, robust, chi2_new, &when)?;
    *values = trial;
    rec.newton = lin.sys.curvature && lin.sys.curvature_added;
    rec.push(
        iteration,
        chi2_new,
        &delta,
        policy.damping(),
        rejected,
        values,
    );
    let looser = policy.relative_decrease();
    let predicted = policy.predicted_decrease();
    let mut test = rec.stop_test(*chi2, chi2_new, &delta, looser, predicted);
    if test.is_none() && settle::settled(lin, policy, rec, values, (*chi2, chi2_new)) {
        test = Some(StopReason::Settled);
    }
    // A fixed objective (plain least squares, or a robust run whose weights are final) is at its minimum
    // only when the estimate has stopped moving too.
    let fixed = looser.is_none() && (lin.options.robust.is_plain() || policy.weights_final());
    rec.objective_fixed(fixed, !lin.options.robust.is_plain());
    if fixed && let Some(reason @ (StopReason::RelativeDecrease | StopReason::Settled)) = test {
        test = (!rec.still_travelling()).then(|| rec.chi2_stop(reason));
    }
    *chi2 = chi2_new;
    Ok(test)
}

/// The switches after the step `delta` from `values` (none when no factor has a switch).
fn trial_switches(lin: &Linearization, values: &Values, delta: &[f64]) -> Option<Vec<f64>> {
    if lin.weights.switches.is_empty() {
        return None;
    }
    let (problem, robust) = (lin.problem, &lin.options.robust);
    let layout = &lin.sys.layout;
    Some(robust::switch_step(
        problem,
        robust,
        &lin.weights,
        layout,
        values,
        delta,
    ))
}

/// Put back the switches of a rejected trial.
fn restore_switches(lin: &mut Linearization, before: Option<Vec<f64>>) {
    if let Some(s) = before {
        lin.weights.switches = s;
    }
}

/// Seconds since `t`, added to `acc`.
fn lap(acc: &mut f64, t: Instant) {
    *acc += t.elapsed().as_secs_f64();
}
