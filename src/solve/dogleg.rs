//! Powell's dogleg: a trust-region method that mixes the Gauss-Newton step with steepest descent.
//!
//! The local model of χ² around the estimate is `m(δ) = χ² − 2ξᵀδ + δᵀΩδ`. Its minimiser is the Gauss-Newton
//! step `δ_gn = Ω⁻¹ξ`; its minimiser along the steepest-descent direction `ξ` is the Cauchy point
//! `δ_sd = (ξᵀξ / ξᵀΩξ) ξ`. Within a trust radius Δ the step is
//!
//! - `δ_gn` when `‖δ_gn‖ ≤ Δ`;
//! - `Δ ξ/‖ξ‖` when even `‖δ_sd‖ ≥ Δ`;
//! - otherwise the point where the segment from `δ_sd` to `δ_gn` leaves the ball.
//!
//! The gain ratio `ϱ = (χ² − χ²_new) / (m(0) − m(δ))` grows Δ (×3 when ϱ > 0.75) or shrinks it (½ when
//! ϱ < 0.25); a step with ϱ ≤ 0 is rejected and retried with half the radius, which costs no factorization
//! (Nocedal & Wright, *Numerical Optimization*, §4.1; GTSAM's `DoglegOptimizer` uses the same rules).

use super::linear_system::robust_chi2;
use super::{Options, Solution, SolveError, StopReason, lap};
use crate::graph::Problem;
use std::time::Instant;

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The dogleg step within radius `radius`.
fn dogleg_step(gn: &[f64], sd: &[f64], xi: &[f64], radius: f64) -> Vec<f64> {
    let gn_norm = dot(gn, gn).sqrt();
    if gn_norm <= radius {
        return gn.to_vec();
    }
    let sd_norm = dot(sd, sd).sqrt();
    if sd_norm >= radius {
        let xi_norm = dot(xi, xi).sqrt();
        return xi.iter().map(|v| radius * v / xi_norm).collect();
    }
    // ‖sd + β(gn − sd)‖ = radius, β ∈ [0, 1].
    let d: Vec<f64> = gn.iter().zip(sd).map(|(g, s)| g - s).collect();
    let (a, b, c) = (
        dot(&d, &d),
        2.0 * dot(sd, &d),
        dot(sd, sd) - radius * radius,
    );
    let beta = (-b + (b * b - 4.0 * a * c).max(0.0).sqrt()) / (2.0 * a);
    sd.iter().zip(&d).map(|(s, d)| s + beta * d).collect()
}

pub fn solve(problem: &Problem, options: &Options) -> Result<Solution, SolveError> {
    let (mut rec, mut sys, mut chol) = super::setup_full(problem, options)?;

    let mut values = problem.initial.clone();
    let mut chi2 = robust_chi2(problem, &values, &options.robust);
    rec.initial(chi2, &values);
    let mut radius = options.dogleg_initial_radius;
    let mut stop = StopReason::MaxIterations;
    let mut omega_xi = vec![0.0; sys.layout.n];
    'outer: for iteration in 1..=options.max_iterations {
        let t = Instant::now();
        sys.linearize(problem, &values, &options.robust);
        sys.check_diagonal_blocks(problem)?;
        let xi = sys.xi();
        lap(&mut rec.seconds_linearize, t);
        let t = Instant::now();
        chol.factorize(&sys.omega)
            .map_err(|s| sys.singular(problem, s))?;
        let mut gn = xi.clone();
        chol.solve_in_place(&mut gn);
        sys.omega.multiply(&xi, &mut omega_xi);
        let curvature = dot(&xi, &omega_xi);
        let alpha = if curvature > 0.0 {
            dot(&xi, &xi) / curvature
        } else {
            0.0
        };
        let sd: Vec<f64> = xi.iter().map(|v| alpha * v).collect();
        lap(&mut rec.seconds_factorize, t);
        let mut rejected = 0;
        loop {
            let delta = dogleg_step(&gn, &sd, &xi, radius);
            let mut trial = values.clone();
            sys.layout.apply(&mut trial, &delta);
            let chi2_new = robust_chi2(problem, &trial, &options.robust);
            // m(0) − m(δ) = 2ξᵀδ − δᵀΩδ
            let mut od = vec![0.0; delta.len()];
            sys.omega.multiply(&delta, &mut od);
            let predicted = 2.0 * dot(&xi, &delta) - dot(&delta, &od);
            let rho = (chi2 - chi2_new) / predicted.max(1e-300);
            let step_norm = dot(&delta, &delta).sqrt();
            if chi2_new.is_finite() && rho > 0.0 {
                if rho > 0.75 {
                    radius = radius.max(3.0 * step_norm);
                } else if rho < 0.25 {
                    radius *= 0.5;
                }
                values = trial;
                rec.push(iteration, chi2_new, &delta, Some(radius), rejected, &values);
                let test = rec.stop_test(chi2, chi2_new, &delta);
                chi2 = chi2_new;
                if let Some(reason) = test {
                    stop = reason;
                    break 'outer;
                }
                break;
            }
            radius = 0.5 * step_norm.min(radius);
            rejected += 1;
            if rejected >= options.lm_max_trials.max(20) || radius < 1e-12 {
                stop = StopReason::NoImprovement;
                break 'outer;
            }
        }
    }
    Ok(rec.finish(values, stop))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_is_gauss_newton_inside_and_on_the_boundary_outside() {
        let gn = [3.0, 4.0];
        let sd = [1.0, 0.0];
        let xi = [2.0, 0.0];
        assert_eq!(dogleg_step(&gn, &sd, &xi, 10.0), gn.to_vec());
        let s = dogleg_step(&gn, &sd, &xi, 0.5);
        assert!((s[0] - 0.5).abs() < 1e-12 && s[1].abs() < 1e-12);
        let s = dogleg_step(&gn, &sd, &xi, 2.0);
        assert!((dot(&s, &s).sqrt() - 2.0).abs() < 1e-12);
    }
}
