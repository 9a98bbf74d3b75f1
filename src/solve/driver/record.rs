//! The run's bookkeeping: its trace and clock, and the tests that stop it (the relative decrease, the
//! settled stop, the lab's state change).

use super::MIN_TRUSTED_GAIN;
use crate::graph::Values;
use crate::solve::{Damping, Iteration, Options, Solution, StopReason, Summary, Trace};
use std::time::Instant;

/// Bookkeeping of a run: the trace, the clock, and the stopping tests.
pub(super) struct Recorder<'a> {
    options: &'a Options,
    start: Instant,
    trace: Trace,
    chi2_initial: f64,
    pub(super) seconds_symbolic: f64,
    pub(super) seconds_linearize: f64,
    pub(super) seconds_factorize: f64,
    pub(super) reanalyses: usize,
    /// The line search's multiple of the step about to be recorded.
    extrapolated: Option<f64>,
    /// Whether the step about to be recorded came from Newton's system.
    pub(super) newton: bool,
    /// How many χ² stops [`Recorder::still_travelling`] has put off on the present fixed objective.
    postponed: usize,
    /// The trace index of the first step of the present fixed objective ([`Recorder::objective_fixed`]).
    fixed_from: Option<usize>,
    /// How many stops that objective may put off.
    postpone_limit: usize,
}

impl<'a> Recorder<'a> {
    pub(super) fn new(options: &'a Options, start: Instant) -> Self {
        Self {
            options,
            start,
            trace: Trace::default(),
            chi2_initial: f64::NAN,
            seconds_symbolic: 0.0,
            seconds_linearize: 0.0,
            seconds_factorize: 0.0,
            reanalyses: 0,
            extrapolated: None,
            newton: false,
            postponed: 0,
            fixed_from: None,
            postpone_limit: MAX_POSTPONED_STOPS,
        }
    }

    /// The step to be recorded next is `alpha` times the one proposed.
    pub(super) fn extrapolated(&mut self, alpha: f64) {
        self.extrapolated = Some(alpha);
    }

    pub(super) fn initial(&mut self, chi2: f64, values: &Values) {
        self.chi2_initial = chi2;
        self.push(0, chi2, &[], None, 0, values);
    }

    /// Record an accepted iteration.
    pub(super) fn push(
        &mut self,
        iteration: usize,
        chi2: f64,
        step: &[f64],
        damping: Option<Damping>,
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
            lambda: damping.and_then(Damping::lambda),
            radius: damping.and_then(Damping::radius),
            rejected,
            extrapolated: self.extrapolated.take(),
            newton: std::mem::take(&mut self.newton),
            seconds: self.start.elapsed().as_secs_f64(),
            pass: 1,
        });
        if self.options.record_estimates {
            self.trace.estimates.push(values.clone());
        }
        if let Some(row) = self.trace.iterations.last() {
            self.options.progress.report(row);
        }
    }

    /// The stopping tests after an accepted step from `chi2_before` to `chi2_after` (both finite).
    pub(super) fn stop_test(
        &self,
        chi2_before: f64,
        chi2_after: f64,
        step: &[f64],
        looser: Option<f64>,
        predicted: Option<f64>,
    ) -> Option<StopReason> {
        let relative = looser.map_or(self.options.relative_decrease, |l| {
            l.max(self.options.relative_decrease)
        });
        let step_max = step.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        if let Some(tol) = self.options.state_tolerance {
            // The lab's rule is the only convergence test when it is asked for.
            return (step_max < tol).then_some(StopReason::StateChange);
        }
        if step_max < self.options.step_tolerance {
            return Some(StopReason::StepSize);
        }
        let decrease = chi2_before - chi2_after;
        let threshold = relative * chi2_before.max(f64::MIN_POSITIVE);
        // Both tests read a small decrease as the end of the descent, which it is only where the step did
        // what its model promised (decision 36).
        if !model_agrees(decrease, predicted, threshold) {
            return None;
        }
        if decrease >= 0.0 && decrease <= threshold {
            return Some(StopReason::RelativeDecrease);
        }
        if looser.is_none() && self.options.robust.is_plain() && self.settled(decrease, relative) {
            return Some(StopReason::Settled);
        }
        None
    }

    /// Whether χ² has settled after a step that lowered it by `decrease` (a step whose model agreed). Near a minimum Gauss-Newton's
    /// decreases shrink superlinearly: when this one is at most a tenth (`r`) of the one before, and that one
    /// too was at most a tenth of its predecessor (where there is one), the rest is extrapolated as
    /// `r·decrease / (1 − r)`; below the relative test's threshold the next iteration would only confirm the
    /// stop, at the price of one more factorization (on a 10⁶-pose Manhattan world, a third of the run).
    /// The extrapolation can be wrong where a problem with large residuals turns from superlinear to linear
    /// convergence (Victoria Park refined from its Cauchy estimate: 77229, 13.7, then 3.9, 0.7, 0.1), so the
    /// step must also have been small, at most [`SETTLED_LAST_DECREASE`] times the threshold: a tail that
    /// shrinks linearly by 0.9 or faster then adds at most 9 times it (9e-5 of χ² by default). Two ratios
    /// where there are two: a slow descent along a flat valley (Victoria Park from odometry, ratios 0.5–1)
    /// can drop tenfold once and go on. Plain least squares only: robust weights change χ² between
    /// iterations.
    fn settled(&self, decrease: f64, relative: f64) -> bool {
        let threshold = relative * self.trace.iterations.last().map_or(0.0, |i| i.chi2);
        if decrease > SETTLED_LAST_DECREASE * threshold {
            return false;
        }
        let Some(previous) = self.shrinking_tenfold(decrease) else {
            return false;
        };
        let r = decrease / previous;
        r * decrease / (1.0 - r) <= threshold
    }

    /// The decrease before the step just taken (which lowered χ² by `decrease`), when the decreases shrink
    /// tenfold or faster: `decrease` at most a tenth of it, and it at most a tenth of its own predecessor
    /// (where there is one).
    fn shrinking_tenfold(&self, decrease: f64) -> Option<f64> {
        let it = &self.trace.iterations;
        let n = it.len();
        // it[n - 1] is the step just taken; the one before took it[n - 3] to it[n - 2].
        if n < 3 || decrease.is_nan() || decrease <= 0.0 {
            return None;
        }
        let previous = it[n - 3].chi2 - it[n - 2].chi2;
        if previous.is_nan() || previous <= 0.0 || decrease > 0.1 * previous {
            return None;
        }
        if n >= 4 {
            let before = it[n - 4].chi2 - it[n - 3].chi2;
            if before.is_nan() || before <= 0.0 || previous > 0.1 * before {
                return None;
            }
        }
        Some(previous)
    }

    /// Whether a stop on a small χ² decrease is to be put off because the estimate is still travelling:
    /// the step just recorded is longer than [`SHRUNK_STEP`] times the one before, or that one was longer
    /// than [`SHRUNK_STEP`] times its own predecessor (the steps of the present fixed objective only).
    /// Near a minimum Gauss-Newton's steps shrink with its decreases (the last two step ratios of every
    /// standard data set's run are at most 0.27 and 0.46); along a flat valley χ² falls by 10⁻⁶ of itself
    /// per step while the steps keep their length or zigzag (lab3 with its default noise: last steps
    /// 1.1–4.8 times the one before, the estimate 5–17 % of its position MAE away from the minimum that a
    /// few more steps reach). Each fixed objective puts off at most [`MAX_POSTPONED_STOPS`] stops
    /// ([`MAX_POSTPONED_ROBUST`] with final robust weights), so a descent that only converges linearly
    /// still ends, and none once the steps are a millionth of the first.
    pub(super) fn still_travelling(&mut self) -> bool {
        self.travelling(true)
    }

    /// Whether the run is still travelling by [`Recorder::still_travelling`]'s test, without counting a
    /// stop put off (`count` false) or with it; once [`MAX_POSTPONED_STOPS`] are spent, not travelling.
    fn travelling(&mut self, count: bool) -> bool {
        let Some(first) = self.fixed_from else {
            return false;
        };
        if count && self.postponed >= self.postpone_limit {
            return false;
        }
        // The steps of this objective only: a robust run's steps before its weights were final descended
        // another function (intel with false closures: TLS's first step with final weights is longer than
        // the reweighted one before it).
        let it = &self.trace.iterations[first..];
        let n = it.len();
        if n < 2 {
            return false;
        }
        let (last, before) = (it[n - 1].step_norm, it[n - 2].step_norm);
        let shrunk = last <= SHRUNK_STEP * before;
        let before_shrunk = n < 3 || before <= SHRUNK_STEP * it[n - 3].step_norm;
        // Steps a millionth of the first are rounding, not travel (a run asked for 10⁻¹² of χ²); so
        // are steps that change χ² by less than a thousandth of the stop's own threshold, whatever
        // their length (a 10⁶-pose world's steps from a single-precision factor refined by conjugate
        // gradients: 0.1 long at 10⁻¹¹ of χ², the optimum reached).
        let decrease = it[n - 2].chi2 - it[n - 1].chi2;
        let negligible = last <= 1e-6 * it[0].step_norm
            || decrease <= NEGLIGIBLE_DECREASE * self.options.relative_decrease * it[n - 1].chi2;
        let travelling = before > 0.0 && !negligible && !(shrunk && before_shrunk);
        self.postponed += usize::from(travelling && count);
        travelling
    }

    /// The stop to report for a χ² stop `reason` on a fixed objective: [`StopReason::FlatValley`] where the
    /// stops put off are spent and the estimate still travels, `reason` otherwise.
    pub(super) fn chi2_stop(&mut self, reason: StopReason) -> StopReason {
        if self.postponed >= self.postpone_limit && self.travelling(false) {
            StopReason::FlatValley
        } else {
            reason
        }
    }

    /// Whether the step just recorded was taken on a fixed objective (plain least squares, or a robust
    /// run's final weights): the objective's steps are counted from the first such step.
    /// `robust`: a robust run's phase with final weights, which may put off [`MAX_POSTPONED_ROBUST`] stops.
    pub(super) fn objective_fixed(&mut self, fixed: bool, robust: bool) {
        if !fixed {
            self.fixed_from = None;
        } else if self.fixed_from.is_none() {
            // Each fixed objective may put off its own stops: a robust run's later phases would otherwise
            // find them spent by an earlier one.
            self.fixed_from = Some(self.trace.iterations.len().saturating_sub(1).max(1));
            self.postponed = 0;
            self.postpone_limit = if robust {
                MAX_POSTPONED_ROBUST
            } else {
                MAX_POSTPONED_STOPS
            };
        }
    }

    /// The decrease of the step before the one just recorded (`None` before the second step).
    pub(super) fn previous_decrease(&self) -> Option<f64> {
        let it = &self.trace.iterations;
        let n = it.len();
        (n >= 3).then(|| it[n - 3].chi2 - it[n - 2].chi2)
    }

    /// Whether the step just taken, which lowered χ² by `decrease`, may have been the last one worth
    /// taking: at most 10⁻³ of χ², at most a tenth of the decrease before it, and that one at most a tenth
    /// of its predecessor (where there is one). Then [`super::settle`]'s chord predicts the next decrease.
    pub(super) fn may_have_settled(&self, decrease: f64) -> bool {
        let chi2 = self.trace.iterations.last().map_or(0.0, |i| i.chi2);
        decrease <= 1e-3 * chi2 && self.shrinking_tenfold(decrease).is_some()
    }

    pub(super) fn finish(self, values: Values, stop_reason: StopReason) -> Solution {
        let last = self
            .trace
            .iterations
            .last()
            .map(|i| (i.iteration, i.chi2))
            .unwrap_or((0, self.chi2_initial));
        let summary = Summary {
            algorithm: self.options.algorithm,
            linear_solver: self.options.effective_linear_solver(),
            chi2_initial: self.chi2_initial,
            chi2_final: last.1,
            iterations: last.0,
            converged: stop_reason.converged(),
            stop_reason,
            seconds_optimize: self.start.elapsed().as_secs_f64(),
            seconds_symbolic: self.seconds_symbolic,
            reanalyses: self.reanalyses,
            seconds_linearize: self.seconds_linearize,
            seconds_factorize: self.seconds_factorize,
            factor_precision: Default::default(),
        };
        Solution {
            values,
            trace: self.trace,
            summary,
            weights: None,
            pruned: 0,
            starts: Vec::new(),
            audited: Vec::new(),
            loop_threshold_scale: None,
            compared_starts: None,
        }
    }
}

/// A χ² stop is trusted after a step at most this share of the one before ([`Recorder::still_travelling`]).
pub const SHRUNK_STEP: f64 = 0.5;

/// A step whose χ² decrease is at most this share of the relative-decrease threshold (of χ²) is not
/// travel ([`Recorder::still_travelling`]): along lab3's flat valley the steps lower χ² by 10⁻⁸–10⁻⁶ of
/// itself, at an optimum reached they change it by rounding.
pub const NEGLIGIBLE_DECREASE: f64 = 1e-3;

/// At most this many χ² stops are put off in one run while the estimate travels.
pub const MAX_POSTPONED_STOPS: usize = 8;

/// At most this many in a robust run's phase with final weights: it begins where the reweighted phases
/// left the estimate, anywhere along the valley, with no steps of its own to judge by (lab3 with its
/// default noise and 5 % wrong ids, seeds 1–30: 6 of 30 runs beyond 10 % of the clean MAE with 8, 2 with
/// 20; the 108 corrupted pose graphs of seeds 1–18 put off none).
pub const MAX_POSTPONED_ROBUST: usize = 20;

/// The settled stop needs the last decrease to be at most this many times the relative-decrease threshold.
pub const SETTLED_LAST_DECREASE: f64 = 10.0;

/// Whether a step that lowered χ² by `decrease` did what its quadratic model promised (`predicted`): at
/// least [`MIN_TRUSTED_GAIN`] of it, or the model too expected at most `threshold`, or no model is kept.
/// A step below it says little of what the next would do (Victoria Park from odometry, decision 36; lab3
/// from its file's estimate with its default noise, seed 9: a decrease of 3.8·10⁻⁴ where the model
/// promised 0.083, followed by 32 steps that lowered χ² by 0.27, 2·10⁻³ of it).
pub(super) fn model_agrees(decrease: f64, predicted: Option<f64>, threshold: f64) -> bool {
    predicted.is_none_or(|p| !p.is_finite() || p <= threshold || decrease >= MIN_TRUSTED_GAIN * p)
}
