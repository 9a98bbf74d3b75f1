//! Graduated non-convexity (Yang, Antonante, Tzoumas & Carlone, RA-L 2020) as a wrapper around any step
//! policy, and `--robust auto` built on it.
//!
//! GNC minimises `Σ w_k s_k` over the estimate with the weights `w_k ∈ [0, 1]` of the *outlier-prone*
//! factors ([`super::robust::outlier_prone`]: loop closures, sightings, GPS, compass) held fixed during a step
//! and set in closed form between steps from a surrogate loss `ρ_μ` whose non-convexity grows with the
//! schedule of μ. Known inliers (odometry, controls, priors, gyro) weigh 1 throughout. With `r = s / c̄²`
//! (`c̄²` per factor: `χ²_d(0.999)` for a `d`-dimensional residual, or the user's threshold squared):
//!
//! - **TLS** (truncated least squares): `w = 1` for `r ≤ μ/(μ+1)`, `0` for `r ≥ (μ+1)/μ`, else
//!   `√(μ(μ+1)/r) − μ`. μ starts at `1 / (2 r_max − 1)` (convex: every weight near 1) and grows by the
//!   factor `mu_step` (1.4) per step. The schedule ends when every weight is 0 or 1 and the set of inliers
//!   did not change in the last step, at once when the weights are already 0 or 1 at its first μ, or when
//!   the factors near their threshold have stopped moving (`settled`: the weights are then TLS's limit,
//!   `r ≤ 1`); the weights are then frozen, so the last phase is plain least
//!   squares over the inliers, and the outliers leave the factorized pattern.
//! - **GM** (Geman-McClure): `w = (μ / (μ + r))²`, μ from `2 r_max` down by `mu_step` to 1, after which the
//!   weights follow the residuals (iteratively reweighted Geman-McClure with `c̄`).
//!
//! One step of the inner method (Gauss-Newton, Levenberg-Marquardt or dogleg) is taken per μ, as in Yang
//! et al.'s pose-graph experiments; the run may stop only after the schedule has ended. Once the run has
//! converged with frozen TLS weights, the inliers are classified again at the final estimate (`r ≤ 1`) and, if
//! that changes the set, the last phase is repeated (at most [`MAX_RECLASSIFY`] times).
//!
//! **`--robust auto`** starts TLS from a robust estimate instead of from the convex end, and from two of
//! them at once. A warm phase with a strongly down-weighting kernel on the outlier-prone factors moves the
//! map towards the consistent loop closures while the outliers weigh next to nothing and leave the
//! factorized pattern, until χ² falls by less than 0.1 % in a step; then the TLS schedule from μ = 1, where
//! the residuals are already separated. The two warm kernels ([`WARM_KERNELS`]: Geman-McClure with `c = 1`
//! on √s, weight `(1 + s)⁻²`; DCS with Φ = 1, weight `min(1, 4/(1 + s)²)`) run on two threads, and the
//! answer with the lower TLS objective ([`tls_objective`]) is kept. Each alone settles in a wrong basin on
//! some graphs (docs/BENCHMARKS.md: GM on city10000 with 50 % false closures, seed 2; DCS on M3500, 50 %,
//! seed 2), and there the objective tells the basins apart: every true loop closure wrongly rejected costs
//! its threshold. A start still above the other's final objective after twice the other's work is given
//! up ([`Race`]). When a warm estimate leaves more than half of the outlier-prone factors beyond their
//! threshold, the start was too far for the warm kernel (a long path with tight motion noise, where every
//! sighting is far off at first): GNC-GM from the convex end runs next, then the TLS schedule; such a
//! start first waits for the other (`Race::park`), and goes on only if the fallback fits in its budget.
//! When both park on a pose graph with loop closures ([`Gnc::relaxing_when_far`]), both stop there, and
//! `--robust auto` goes on from the robust chordal relaxation instead (`solve::relaxed`).

use super::audit::Suspect;
use super::driver::{Linearization, Proposal, StepPolicy, Verdict};
use super::robust::{GncLoss, GncOptions, outlier_prone};
use super::{Damping, SolveError};
use crate::factors::{RobustKernel, Var};
use crate::graph::{Problem, Values};
use std::hash::{DefaultHasher, Hash, Hasher};

mod creep;
mod race;
mod tail;

pub use creep::{CREEP_DECREASE, CREEP_ITERATIONS, TLS_CREEP_ITERATIONS};
pub use race::{AGREEING_START, GiveUp, Mark, Race, RaceEntry, STALL_STEPS, agreement, verdict};
pub use tail::{TAIL_GAP, TAIL_MAX_SCALE, TAIL_MIN, TAIL_SHARE, TAIL_WINDOW, tail_scale};

/// `--robust auto`'s two warm starts, run side by side: Geman-McClure with `c = 1` on √s, and dynamic
/// covariance scaling with Φ = 1 on s, each on the outlier-prone factors until χ² falls by less than 0.1 %
/// in a step. The answer with the lower TLS objective ([`tls_objective`]) is kept.
pub const WARM_KERNELS: [RobustKernel; 2] =
    [RobustKernel::GemanMcClure(1.0), RobustKernel::Dcs(1.0)];
const WARM_RELATIVE_DECREASE: f64 = 1e-3;

/// A start still behind the other's final TLS objective once it has done this many times the other's work
/// is given up ([`Race`]).
pub const RACE_WORK_LIMIT: f64 = 2.0;

/// What GNC from the convex end is charged before it starts, in factorizations of its first pattern: GM's
/// weight `(μ/(μ + r))²` keeps a factor of ratio `r` above the pruning level 1e-6 until `μ < r/1000`, and
/// μ falls by 1.4 per step from `2 r_max`, so the worst false edges stay in the pattern for about twenty
/// steps; five is a lower bound.
pub const FALLBACK_STEPS: f64 = 5.0;

/// How many times the final classification may send the run back to its last phase.
pub const MAX_RECLASSIFY: usize = 3;

/// `χ²_d(0.999)` for d = 1, 2, 3: the default inlier threshold `c̄²` per residual dimension.
const CHI2_999: [f64; 3] = [10.828, 13.816, 16.266];

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// `--robust auto`'s reweighted Geman-McClure start.
    Warm,
    /// The μ schedule.
    Schedule,
    /// Schedule ended: TLS weights frozen, GM weights following the residuals at μ = 1.
    Done,
}

/// GNC around an inner step policy.
pub struct Gnc<'a> {
    inner: Box<dyn StepPolicy + 'a>,
    /// `--robust auto`: this start's place in the race, to give up a run that has already lost.
    race: Option<(&'a Race, usize)>,
    /// Work done so far, in factor entries ([`Race`]).
    work: f64,
    options: GncOptions,
    /// `c̄²` of each outlier-prone factor; NaN for the known inliers.
    c2: Vec<f64>,
    /// `--robust auto`'s warm kernel.
    warm_kernel: RobustKernel,
    mu: f64,
    phase: Phase,
    /// The loss of the schedule being run (auto's fallback runs GM, then TLS).
    loss: GncLoss,
    /// After the GM schedule, run TLS's (auto's fallback).
    then_tls: bool,
    reclassified: usize,
    /// [`StepPolicy::abandon`] gave the run up.
    abandoned: bool,
    /// Where a racing start stood at each iteration ([`verdict`]).
    marks: Vec<Mark>,
    /// Why the run was given up, and where.
    given_up: Option<(Mark, GiveUp)>,
    /// The inliers of the frozen TLS weights the run stopped with, hashed.
    final_inliers: Option<u64>,
    /// The warm phase ended too far for TLS: before GNC from the convex end, wait for the other start
    /// ([`Race::park`]).
    park: bool,
    /// What the parked start learnt: the other's final objective and work ([`Self::too_costly`]).
    other_final: Option<(f64, f64)>,
    /// The ratios at the schedule's last reweighting ([`settled`]).
    last_ratios: Vec<f64>,
    /// Linearizations of the warm phase so far.
    warm_iterations: usize,
    /// The warm cost before the [`CREEP_ITERATIONS`]-th step, to tell whether that step crept.
    creep_from: f64,
    /// `--robust auto`'s audit round, when a creeping warm phase is to be audited ([`CREEP_ITERATIONS`]).
    audit_round: Option<usize>,
    /// The closures that audit dropped: they weigh 0 for the rest of the run.
    dropped: Vec<Suspect>,
    /// Linearizations since the warm phase ended ([`TLS_CREEP_ITERATIONS`]).
    tls_iterations: usize,
    /// Linearizations before the current phase began, for the iteration a suspect is reported at.
    earlier_iterations: usize,
    /// When both starts' warm phases end too far, stop instead of GNC from the convex end, for the
    /// robust relaxation ([`Self::relaxing_when_far`]).
    relax_when_far: bool,
    /// Stopped so: both warm phases ended too far.
    far: bool,
}

impl<'a> Gnc<'a> {
    /// GNC as `options` say, from the convex end, or (`warm: Some(kernel)`) after `--robust auto`'s warm
    /// phase with that kernel.
    pub fn new(
        problem: &Problem,
        options: GncOptions,
        inliers: &[usize],
        warm: Option<RobustKernel>,
        inner: Box<dyn StepPolicy + 'a>,
    ) -> Self {
        Self {
            inner,
            race: None,
            work: 0.0,
            options,
            c2: thresholds(problem, &options, inliers),
            warm_kernel: warm.unwrap_or(WARM_KERNELS[0]),
            mu: f64::NAN,
            phase: if warm.is_some() {
                Phase::Warm
            } else {
                Phase::Schedule
            },
            loss: options.loss,
            then_tls: false,
            reclassified: 0,
            abandoned: false,
            marks: Vec::new(),
            given_up: None,
            final_inliers: None,
            park: false,
            other_final: None,
            last_ratios: Vec::new(),
            warm_iterations: 0,
            creep_from: f64::NAN,
            audit_round: None,
            dropped: Vec::new(),
            tls_iterations: 0,
            earlier_iterations: 0,
            relax_when_far: false,
            far: false,
        }
    }

    /// Audit the warm phase if it creeps ([`CREEP_ITERATIONS`]), as round `round` of `--robust auto`'s
    /// audit.
    pub fn auditing(mut self, round: Option<usize>) -> Self {
        self.audit_round = round;
        self
    }

    /// When both racing starts' warm phases end too far (each parks, `Race::park`), stop there, so that
    /// `--robust auto` starts again from the robust chordal relaxation instead of running GNC-GM from the
    /// convex end ([`Self::far`]).
    pub fn relaxing_when_far(mut self, relax: bool) -> Self {
        self.relax_when_far = relax;
        self
    }

    /// Whether the run stopped because both starts' warm phases ended too far
    /// ([`Self::relaxing_when_far`]).
    pub fn far(&self) -> bool {
        self.far
    }

    /// Whether the run was given up for the other start's ([`StepPolicy::abandon`]).
    pub fn abandoned(&self) -> bool {
        self.abandoned
    }

    /// Why the run was given up, and the mark at which it was ([`verdict`]; for [`GiveUp::Lost`], where
    /// it stopped).
    pub fn given_up(&self) -> Option<(Mark, GiveUp)> {
        self.given_up
    }

    /// The inliers (weight ≥ ½) of the frozen TLS weights, hashed, when the run stopped with them.
    pub fn final_inliers(&self) -> Option<u64> {
        self.final_inliers
    }

    /// At the end of a racing run not given up: give it up where its marks agreed with the other
    /// start's ([`Race::agreed_at_end`]). Whether it was.
    pub fn agreed_at_end(&mut self) -> bool {
        let Some((race, start)) = self.race else {
            return false;
        };
        if self.abandoned {
            return false;
        }
        let Some(i) = race.agreed_at_end(start, self.work) else {
            return false;
        };
        (self.abandoned, self.given_up) = (true, Some((self.marks[i], GiveUp::Agreed)));
        true
    }

    /// Where the run stood at each iteration, when racing.
    pub fn take_marks(&mut self) -> Vec<Mark> {
        std::mem::take(&mut self.marks)
    }

    /// The race's measure of work done: entries of the Cholesky factor, summed over the iterations.
    pub fn work(&self) -> f64 {
        self.work
    }

    /// Run as start `start` (0 or 1) of `race`, beside the other start of `--robust auto`.
    pub fn racing(mut self, race: &'a Race, start: usize) -> Self {
        self.race = Some((race, start));
        self
    }

    /// `r = s / c̄²` of every factor at `values` (NaN for known inliers).
    fn ratios(&self, problem: &Problem, values: &Values) -> Vec<f64> {
        problem
            .factors
            .iter()
            .zip(&self.c2)
            .map(|(f, c2)| {
                if c2.is_nan() {
                    f64::NAN
                } else {
                    f.chi2(values) / c2
                }
            })
            .collect()
    }

    /// [`Gnc::ratios`] at the estimate the iteration started from (`lin.chi2`, where the driver kept it).
    fn ratios_at_start(&self, lin: &Linearization, values: &Values) -> Vec<f64> {
        if lin.chi2.len() != self.c2.len() {
            return self.ratios(lin.problem, values);
        }
        lin.chi2
            .iter()
            .zip(&self.c2)
            .map(|(s, c2)| if c2.is_nan() { f64::NAN } else { s / c2 })
            .collect()
    }

    /// Where the run stands at `values`: the TLS objective ([`tls_objective`]) and the factors within
    /// their threshold (`r ≤ 1`, known inliers too: TLS's inliers as μ → ∞), hashed; one pass.
    fn mark(&self, lin: &Linearization, values: &Values, iterations: usize) -> Mark {
        let mut hasher = DefaultHasher::new();
        let mut objective = 0.0;
        let cached = lin.chi2.len() == self.c2.len();
        for (k, (f, &c2)) in lin.problem.factors.iter().zip(&self.c2).enumerate() {
            let s = if cached { lin.chi2[k] } else { f.chi2(values) };
            objective += if c2.is_nan() { s } else { s.min(c2) };
            (c2.is_nan() || s <= c2).hash(&mut hasher);
        }
        Mark {
            iterations,
            work: self.work,
            objective,
            inliers: hasher.finish(),
            scheduling: self.phase == Phase::Schedule && self.loss == GncLoss::Tls,
        }
    }

    /// Whether the run is given up at one of its marks ([`verdict`]), now that `other` has ended.
    fn judged(&mut self, other: Option<(f64, f64, Option<u64>)>) -> bool {
        self.given_up = other.and_then(|o| verdict(&self.marks, o));
        self.abandoned = self.given_up.is_some();
        self.abandoned
    }

    /// The weight of a factor at ratio `r` in the current phase.
    fn weight(&self, r: f64) -> f64 {
        if r.is_nan() {
            return 1.0;
        }
        match (self.phase, self.loss) {
            (Phase::Warm, _) => 1.0,
            (_, GncLoss::Tls) => tls_weight(r, self.mu),
            (_, GncLoss::GemanMcClure) => (self.mu / (self.mu + r)).powi(2),
        }
    }

    /// Start μ from the largest ratio.
    fn start_mu(&mut self, r: &[f64]) {
        let r_max = r
            .iter()
            .copied()
            .filter(|v| !v.is_nan())
            .fold(0.0, f64::max);
        self.mu = match (self.loss, self.phase, self.options.from_convex) {
            (GncLoss::Tls, Phase::Warm, _) | (GncLoss::Tls, _, false) => 1.0,
            (GncLoss::Tls, _, true) => 1.0 / (2.0 * r_max - 1.0).max(1e-12),
            (GncLoss::GemanMcClure, _, _) => (2.0 * r_max).max(1.0),
        };
        if self.mu <= 0.0 || !self.mu.is_finite() {
            self.mu = 1.0;
        }
    }
}

/// The weight left on the least-bad factor of a variable all of whose factors weigh 0 (a landmark whose every
/// sighting TLS rejects): enough to keep the system solvable there (the variable follows that factor), too
/// little to move anything else. It stays in the factorization's pattern (weights ≥ 1e-5 come in).
pub const HOLD_WEIGHT: f64 = 1e-5;

/// Give each variable that no weighing factor holds [`HOLD_WEIGHT`] on its factor of smallest ratio `r`.
pub(crate) fn hold_every_variable(problem: &Problem, r: &[f64], w: &mut [f64]) {
    let (np, nl) = (problem.num_poses(), problem.num_landmarks());
    let slot = |v: Var| match v {
        Var::Pose(i) => i,
        Var::Landmark(j) => np + j,
        Var::Bias(b) => np + nl + b,
    };
    let n = np + nl + problem.initial.biases.len();
    let mut held = vec![false; n];
    let mut best: Vec<Option<usize>> = vec![None; n];
    for (k, f) in problem.factors.iter().enumerate() {
        for &v in f.vars().iter() {
            let s = slot(v);
            if s >= n {
                continue;
            }
            held[s] |= w[k] > 0.0;
            if best[s].is_none_or(|b| r[k] < r[b]) {
                best[s] = Some(k);
            }
        }
    }
    for (s, b) in best.into_iter().enumerate() {
        if let (false, Some(k)) = (held[s], b) {
            w[k] = w[k].max(HOLD_WEIGHT);
        }
    }
}

/// `c̄²` of each outlier-prone factor of `problem` (`χ²_d(0.999)` or the user's threshold squared); NaN
/// for the known inliers (by kind, or declared: `inliers`, ascending).
pub(crate) fn thresholds(problem: &Problem, options: &GncOptions, inliers: &[usize]) -> Vec<f64> {
    problem
        .factors
        .iter()
        .enumerate()
        .map(|(k, f)| {
            if !outlier_prone(f) || inliers.binary_search(&k).is_ok() {
                return f64::NAN;
            }
            let c2 = match options.threshold {
                Some(c) => c * c,
                None => CHI2_999[f.information().dim.clamp(1, 3) - 1],
            };
            if f.is_loop_closure() {
                c2 * options.loop_scale
            } else {
                c2
            }
        })
        .collect()
}

/// The objective GNC-TLS minimises, at `values`: `Σ s` over the known inliers plus `Σ min(s, c̄²)` over the
/// outlier-prone factors (an outlier costs its threshold). What `--robust auto` compares its starts by.
pub fn tls_objective(
    problem: &Problem,
    options: &GncOptions,
    inliers: &[usize],
    values: &Values,
) -> f64 {
    tls_objective_c2(problem, &thresholds(problem, options, inliers), values)
}

fn tls_objective_c2(problem: &Problem, c2: &[f64], values: &Values) -> f64 {
    problem
        .factors
        .iter()
        .zip(c2.iter().copied())
        .map(|(f, c2)| {
            let s = f.chi2(values);
            if c2.is_nan() { s } else { s.min(c2) }
        })
        .sum()
}

/// The TLS weight as μ → ∞: inliers are the factors within their threshold (`r ≤ 1`); known inliers
/// (`r` NaN) weigh 1.
fn tls_limit_weight(r: f64) -> f64 {
    if r.is_nan() || r <= 1.0 { 1.0 } else { 0.0 }
}

/// How much a ratio may move between two steps of the TLS schedule for [`settled`].
const SETTLED_RATIO_CHANGE: f64 = 1e-3;

/// Whether the TLS schedule has nothing left to graduate: some factors are still in the band where μ
/// changes their weight (`weights` at the new μ strictly between 0 and 1), but every factor near its
/// threshold (`r ≤ 2`, the band's width at μ = 1) kept its ratio within [`SETTLED_RATIO_CHANGE`] over
/// the last step. Yang et al.'s schedule takes one step per μ; over an estimate that no longer moves,
/// those steps only walk μ up to where a ratio such as 0.97 falls out of the band (μ ≈ 33, eleven steps
/// of 1.4), each a linearization and a factorization that change nothing.
fn settled(last: &[f64], ratios: &[f64], weights: &[f64]) -> bool {
    last.len() == ratios.len()
        && weights.iter().any(|&w| w > 0.0 && w < 1.0)
        && last.iter().zip(ratios).all(|(&a, &b)| {
            a.is_nan() || b.is_nan() || a.min(b) > 2.0 || (a - b).abs() <= SETTLED_RATIO_CHANGE
        })
}

/// The TLS weight at ratio `r` and μ.
pub(crate) fn tls_weight(r: f64, mu: f64) -> f64 {
    if r <= mu / (mu + 1.0) {
        1.0
    } else if r >= (mu + 1.0) / mu {
        0.0
    } else {
        ((mu * (mu + 1.0) / r).sqrt() - mu).clamp(0.0, 1.0)
    }
}

impl StepPolicy for Gnc<'_> {
    fn prepare(&mut self, lin: &mut Linearization, iteration: usize) -> Result<(), SolveError> {
        self.inner.prepare(lin, iteration)
    }
    fn propose(&mut self, lin: &mut Linearization) -> Result<Proposal, SolveError> {
        self.inner.propose(lin)
    }
    fn judge(&mut self, lin: &Linearization, delta: &[f64], chi2: f64, chi2_new: f64) -> Verdict {
        self.inner.judge(lin, delta, chi2, chi2_new)
    }
    fn damping(&self) -> Option<Damping> {
        self.inner.damping()
    }
    fn holds_undamped_factorization(&self) -> bool {
        self.inner.holds_undamped_factorization()
    }
    fn proposes_from_omega(&self) -> bool {
        self.inner.proposes_from_omega()
    }
    fn weights_final(&self) -> bool {
        self.phase == Phase::Done && self.loss == GncLoss::Tls
    }

    /// A start is given up once the other has finished with less than half its work and a lower TLS
    /// objective than this one's now ([`Race`]): measured, a start that has not caught up by then sits in
    /// a worse basin (creeping for tens of iterations) or keeps many false edges in its pattern.
    fn abandon(&mut self, lin: &Linearization, values: &Values, iteration: usize) -> bool {
        let Some((race, start)) = self.race else {
            return false;
        };
        // The factorization of the iteration just done (one unit where the solver does not say).
        self.work += lin.solver.factor_len().max(1) as f64;
        if std::mem::take(&mut self.park) {
            // Judged before its first factorization from the convex end ([`Self::too_costly`]).
            self.other_final = race.park(start, self.work);
            if self.other_final.is_none() && self.relax_when_far {
                // Both parked: neither warm kernel saw the closures from this start.
                (self.far, self.abandoned) = (true, true);
            }
            return self.far;
        }
        let mark = self.mark(lin, values, iteration - 1);
        self.marks.push(mark);
        if let Some(i) = race.agreed(start, mark) {
            (self.abandoned, self.given_up) = (true, Some((self.marks[i], GiveUp::Agreed)));
            return true;
        }
        if self.judged(race.other_end(start)) {
            return true;
        }
        let Some(other) = race.beaten_by(start, self.work) else {
            return false;
        };
        if self.judged(race.other_end(start)) {
            return true;
        }
        if mark.objective > other {
            (self.abandoned, self.given_up) = (true, Some((mark, GiveUp::Lost)));
        }
        self.abandoned
    }

    /// A parked start whose other start has finished goes on from the convex end only if its first
    /// factorization there fits in its remaining work ([`RACE_WORK_LIMIT`] times the other's): its warm
    /// objective says nothing about where the fallback ends (a 300-pose Manhattan world: 1 853 at the
    /// warm end, 643 after the fallback, against the other start's 692), but factorizations of every
    /// false edge at once are beyond any budget on a large graph. The fallback is charged
    /// [`FALLBACK_STEPS`] factorizations of the pattern it starts with.
    fn too_costly(&mut self, lin: &Linearization, values: &Values) -> bool {
        let Some((other, other_work)) = self.other_final.take() else {
            return false;
        };
        let upcoming = self.work + FALLBACK_STEPS * lin.solver.factor_len() as f64;
        let objective = tls_objective_c2(lin.problem, &self.c2, values);
        if upcoming > RACE_WORK_LIMIT * other_work && objective > other {
            let mark = self.mark(lin, values, self.marks.last().map_or(0, |m| m.iterations));
            (self.abandoned, self.given_up) = (true, Some((mark, GiveUp::Lost)));
        }
        self.abandoned
    }

    fn relative_decrease(&self) -> Option<f64> {
        (self.phase == Phase::Warm).then_some(WARM_RELATIVE_DECREASE)
    }

    fn reweight(&mut self, lin: &mut Linearization, values: &Values) -> bool {
        // GM's schedule from the convex end (the fallback) takes its twenty steps by design.
        if self.phase != Phase::Warm
            && self.loss == GncLoss::Tls
            && self.audit_creeping_tls(lin, values)
        {
            return true;
        }
        if self.phase == Phase::Done && self.loss == GncLoss::Tls {
            return false;
        }
        if self.phase == Phase::Warm {
            self.warm_iterations += 1;
            let first = lin.weights.warm.is_none();
            lin.weights.warm = Some(self.warm_kernel);
            return self.audit_creeping(lin, values) || first;
        }
        lin.weights.warm = None;
        let r = self.ratios_at_start(lin, values);
        let first = self.mu.is_nan() && self.phase == Phase::Schedule;
        if first {
            self.start_mu(&r);
        }
        let before = std::mem::take(&mut lin.weights.gnc);
        let mut w: Vec<f64> = r.iter().map(|&r| self.weight(r)).collect();
        self.drop_into(&mut w);
        if self.phase == Phase::Schedule
            && self.loss == GncLoss::Tls
            && settled(&self.last_ratios, &r, &w)
        {
            // The factors in the band have stopped moving: the weights the schedule would reach by
            // growing μ over an estimate that stays put are TLS's limit, so it ends here.
            w = r.iter().map(|&r| tls_limit_weight(r)).collect();
            self.drop_into(&mut w);
            self.phase = Phase::Done;
        }
        if self.phase == Phase::Schedule {
            self.last_ratios.clone_from(&r);
        }
        if self.phase == Phase::Schedule {
            let binary = w.iter().all(|&w| w == 0.0 || w == 1.0);
            let same = before.len() == w.len()
                && before
                    .iter()
                    .zip(&w)
                    .all(|(a, b)| (*a >= 0.5) == (*b >= 0.5));
            match self.loss {
                // Binary at the schedule's first μ: no factor is in the band where a larger μ would
                // still change its weight, so the schedule has nothing left to graduate.
                GncLoss::Tls if binary && (same || first) => self.phase = Phase::Done,
                GncLoss::Tls => self.mu *= self.options.mu_step,
                GncLoss::GemanMcClure if self.mu <= 1.0 && self.then_tls => {
                    (self.loss, self.mu) = (GncLoss::Tls, 1.0);
                }
                GncLoss::GemanMcClure if self.mu <= 1.0 => self.phase = Phase::Done,
                GncLoss::GemanMcClure => self.mu = (self.mu / self.options.mu_step).max(1.0),
            }
        }
        hold_every_variable(lin.problem, &r, &mut w);
        let changed = before != w;
        lin.weights.gnc = w;
        changed
    }

    fn may_stop(&mut self, lin: &mut Linearization, values: &Values) -> bool {
        match self.phase {
            Phase::Warm => {
                self.phase = Phase::Schedule;
                // The warm start is kept when it explains most measurements; when it leaves more than
                // half of the outlier-prone factors beyond their threshold, the start was too far for
                // GM(1): run GNC-GM from the convex end first, then TLS.
                let r = self.ratios(lin.problem, values);
                let prone = r.iter().filter(|r| !r.is_nan()).count();
                let beyond = r.iter().filter(|&&r| r > 1.0).count();
                if 2 * beyond > prone {
                    (self.loss, self.then_tls, self.mu) = (GncLoss::GemanMcClure, true, f64::NAN);
                    self.park = self.race.is_some();
                }
                false
            }
            Phase::Schedule => false,
            Phase::Done => {
                if self.loss != GncLoss::Tls || self.reclassified >= MAX_RECLASSIFY {
                    return true;
                }
                // TLS at μ → ∞: inliers are the factors within their threshold at the final estimate.
                let r = self.ratios(lin.problem, values);
                let mut w: Vec<f64> = r.iter().map(|&r| tls_limit_weight(r)).collect();
                self.drop_into(&mut w);
                hold_every_variable(lin.problem, &r, &mut w);
                if w == lin.weights.gnc {
                    let mut hasher = DefaultHasher::new();
                    w.iter().for_each(|&w| (w >= 0.5).hash(&mut hasher));
                    self.final_inliers = Some(hasher.finish());
                    return true;
                }
                self.reclassified += 1;
                lin.weights.gnc = w;
                false
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schedule_settles_once_the_factors_near_their_threshold_stop_moving() {
        let nan = f64::NAN;
        // A known inlier, an outlier far out, one factor in the band at ratio 0.97.
        let last = [nan, 40.0, 0.9700];
        let weights = [1.0, 0.0, 0.3];
        assert!(settled(&last, &[nan, 45.0, 0.9705], &weights));
        // The band factor still moving, or another near its threshold moving: not settled.
        assert!(!settled(&last, &[nan, 45.0, 0.99], &weights));
        assert!(!settled(&[nan, 1.5, 0.97], &[nan, 1.7, 0.97], &weights));
        // Nothing in the band: the usual end of the schedule applies instead.
        assert!(!settled(&last, &last, &[1.0, 0.0, 1.0]));
        // No earlier step to compare with.
        assert!(!settled(&[], &last, &weights));
        assert_eq!(
            [0.5, 1.0, 1.01, nan].map(tls_limit_weight),
            [1.0, 1.0, 0.0, 1.0]
        );
    }
}
