//! The line search beyond an accepted step (decision 38): where a step did more than its model promised,
//! χ² is tried further along it, at the parabola's least, before the next linearization.

use super::Linearization;
use crate::graph::Values;

/// The multiple of an accepted step at which the parabola through χ² along it is least, when that is
/// well beyond the step: `α* = g / (2g − A)` from the slope `−2g` (`g = ξᵀδ`) and the actual decrease `A`
/// at `α = 1`, taken when `α* ≥` [`MIN_EXTRAPOLATION`] and held to [`MAX_EXTRAPOLATION`] (where χ² is not
/// convex along the step, `2g ≤ A`, the longest). For a Gauss-Newton step `α* = 1 / (2 − ϱ)`: the gain
/// ratio `ϱ` goes above 1 where `JᵀΩJ` overstates the curvature, as it does where residuals stay large
/// at the minimum (their second derivatives, which Gauss-Newton drops, lower it). There each step covers a
/// fixed share of the way: Victoria Park from odometry ends with 30 iterations at `ϱ ≈ 1.8`, each taking
/// 24 % of what is left of χ²'s excess, where `α* ≈ 5` takes nearly all of it.
pub fn extrapolation(xi_delta: f64, decrease: f64) -> Option<f64> {
    if !(xi_delta > 0.0 && decrease > 0.0) {
        return None;
    }
    let curvature = 2.0 * xi_delta - decrease;
    let alpha = if curvature > 0.0 {
        xi_delta / curvature
    } else {
        MAX_EXTRAPOLATION
    };
    (alpha >= MIN_EXTRAPOLATION).then_some(alpha.min(MAX_EXTRAPOLATION))
}

/// The shortest extrapolation worth a χ² evaluation ([`extrapolation`]): a Gauss-Newton step at `ϱ ≥ 4/3`.
pub const MIN_EXTRAPOLATION: f64 = 1.5;

/// The longest extrapolation tried ([`extrapolation`]).
pub const MAX_EXTRAPOLATION: f64 = 8.0;

/// The line search beyond an accepted step `delta` (χ² `phi0` before it, `phi1` after it), first at the
/// extrapolation `alpha` ([`extrapolation`]); where χ² is not lower there, at the least of the parabola
/// through the three values when that is still [`MIN_EXTRAPOLATION`] or more. Returns the multiple kept,
/// its estimate and χ², or `None` where neither trial lowers χ² below `phi1` (the step stands). At most
/// two evaluations of χ², no linearization.
pub(super) fn search_along(
    lin: &Linearization,
    values: &Values,
    delta: &[f64],
    (phi0, phi1): (f64, f64),
    alpha: f64,
) -> Option<(f64, Values, f64)> {
    let at = |a: f64| {
        let longer: Vec<f64> = delta.iter().map(|d| a * d).collect();
        let mut far = values.clone();
        lin.sys.layout.apply(&mut far, &longer);
        let chi2 = lin.cost(&far);
        (far, chi2)
    };
    let (far, chi2_far) = at(alpha);
    if chi2_far < phi1 {
        return Some((alpha, far, chi2_far));
    }
    if !chi2_far.is_finite() {
        return None;
    }
    // φ(a) = φ0 + b·a + c·a² through (1, φ1) and (alpha, φ(alpha)); c > 0 as φ(alpha) ≥ φ1 < φ0.
    let c = ((chi2_far - phi0) - alpha * (phi1 - phi0)) / (alpha * (alpha - 1.0));
    let b = (phi1 - phi0) - c;
    let least = -b / (2.0 * c);
    if !(c > 0.0 && least >= MIN_EXTRAPOLATION && least < alpha) {
        return None;
    }
    let (far, chi2_far) = at(least);
    (chi2_far < phi1).then_some((least, far, chi2_far))
}
