//! The stop predicted from the last factorization (decisions 30 and 49): whether the step just accepted
//! was the last one worth taking, so that the iteration that would only confirm the stop is not run. Its
//! own file because it is the one place where the stop tests reach into the linear system (a gradient
//! pass and a pair of triangular solves), beside the trace-only tests of `record.rs`.

use super::{Linearization, Recorder, StepPolicy};
use crate::graph::Values;
use crate::solve::{Damping, LinearSolver, LmDamping};

/// After a step from χ² `chi2` to `chi2_new` that the relative-decrease test did not stop: whether the
/// run has settled. The step must first look like a last one, by the rule of the phase the run is in
/// (plain least squares: [`Recorder::may_have_settled`]; a robust run with final weights:
/// [`fixed_weights_may_have_settled`]; a phase with its own looser test: [`loose_phase_may_have_settled`]),
/// then [`settled_by_chord`] predicts the next decrease against that phase's threshold.
pub(super) fn settled(
    lin: &mut Linearization,
    policy: &dyn StepPolicy,
    rec: &Recorder,
    values: &Values,
    (chi2, chi2_new): (f64, f64),
) -> bool {
    let looser = policy.relative_decrease();
    let may_have_settled = match looser {
        None if lin.options.robust.is_plain() => rec.may_have_settled(chi2 - chi2_new),
        None => policy.weights_final() && fixed_weights_may_have_settled(chi2, chi2_new),
        Some(relative) => {
            loose_phase_may_have_settled(chi2, chi2_new, rec.previous_decrease(), relative)
        }
    };
    let relative = looser.map_or(lin.options.relative_decrease, |l| {
        l.max(lin.options.relative_decrease)
    });
    may_have_settled && settled_by_chord(lin, policy, values, chi2_new, relative)
}

/// [`Recorder::may_have_settled`] for a robust run whose weights have just become final
/// ([`StepPolicy::weights_final`]): the trace's earlier decreases were of other weights and say nothing,
/// so the step alone must have been small, a decrease of at most 10⁻³ of χ² (near the minimum, where `Ω`
/// hardly changes in a step), before [`settled_by_chord`] predicts the next. On M3500 with half its
/// closures false (seed 1), TLS's first step with its final weights took χ² from 137.913476 to
/// 137.912951 and the chord predicted 1.8·10⁻⁸: the iteration that only confirmed it is not run.
fn fixed_weights_may_have_settled(chi2: f64, chi2_new: f64) -> bool {
    let decrease = chi2 - chi2_new;
    decrease >= 0.0 && decrease <= 1e-3 * chi2_new
}

/// [`Recorder::may_have_settled`] for a phase with its own looser test `relative` (a GNC warm phase,
/// [`StepPolicy::relative_decrease`], which needs only to get close): its kernel's weights move with the
/// residuals, so the prediction is of the next reweighted step; a step within ten times the phase's
/// threshold and at most a tenth of the step before it (`previous`) may be its last. On M3500 with a
/// tenth of its closures false (seed 3), DCS's warm phase went 797.509 → 726.553 → 725.811 (1.02·10⁻³ of
/// its cost, just above its test) and then took a step to 725.8106 only to meet it. A warm phase that
/// creeps (city10000: steps of 0.2–0.8 %, each most of the one before) is not asked: each prediction
/// costs a pass over the factors and a pair of triangular solves.
fn loose_phase_may_have_settled(
    chi2: f64,
    chi2_new: f64,
    previous: Option<f64>,
    relative: f64,
) -> bool {
    let decrease = chi2 - chi2_new;
    decrease >= 0.0
        && decrease <= 10.0 * relative * chi2_new
        && previous.is_some_and(|p| decrease <= 0.1 * p)
}

/// Whether the Gauss-Newton step from the estimate just accepted would lower χ² by less than a tenth of the
/// relative-decrease test's threshold (`relative` of χ²: the options' or the phase's looser one), predicted without a new factorization: `ξᵀM⁻¹ξ`, with `ξ` the
/// gradient at the new estimate (one pass over the factors, no `Ω`) and `M` the factorization the accepted
/// step came from, of `Ω` one step back (undamped, or damped by Marquardt's λ ≤ 10⁻³, which scales the
/// prediction by at most `1 + λ`). Near the minimum `Ω` hardly changes in a step, so this is the next step's
/// predicted decrease; the iteration that would only confirm the stop (M3500: 137.912952 → 137.912951,
/// one factorization of six) is not run. Plain least squares (or a robust run's fixed final weights, the
/// gradient weighted as the linearization weighs it) with the full Cholesky and the default tests only, and
/// only once [`Recorder::may_have_settled`] (or [`fixed_weights_may_have_settled`]) says the step was small.
fn settled_by_chord(
    lin: &mut Linearization,
    policy: &dyn StepPolicy,
    values: &Values,
    chi2: f64,
    relative: f64,
) -> bool {
    let options = lin.options;
    let small_damping = match policy.damping() {
        None | Some(Damping::Radius(_)) => true,
        Some(Damping::Lambda(l)) => options.lm.damping == LmDamping::Marquardt && l <= 1e-3,
    };
    // A factorization made in place must still be there (not yet overwritten by a linearization).
    let factored = lin.solver.keeps_omega() || !lin.sys.omega.holds_matrix();
    // The lab's state-change rule is the only test when it is asked for.
    if !small_damping
        || options.state_tolerance.is_some()
        || !factored
        || options.effective_linear_solver() != LinearSolver::Cholesky
    {
        return false;
    }
    let xi = lin
        .sys
        .gradient(lin.problem, values, &options.robust, &lin.weights);
    // The factor as it is where it is of the last Ω. Where steps may come from an older factor by
    // conjugate gradients (decision 30), it can be two linearizations old and predicts poorly (10⁶ poses,
    // seed 2: under a tenth of the threshold where the next step took half of it): there the solve refined
    // against the last Ω.
    let x = if lin.reusable {
        lin.solver.solve(&lin.sys, &xi)
    } else {
        lin.solver.precondition(&lin.sys, &xi)
    };
    let predicted: f64 = xi.iter().zip(&x).map(|(a, b)| a * b).sum();
    predicted.is_finite() && predicted <= 0.1 * relative * chi2
}
