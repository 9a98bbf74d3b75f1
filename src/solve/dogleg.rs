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
//! (Nocedal & Wright, *Numerical Optimization*, §4.1; GTSAM's `DoglegOptimizer` uses the same rules). After
//! [`DoglegOptions::max_trials`] rejections in one iteration, or when Δ falls below
//! [`DoglegOptions::min_radius`], no step lowers χ² any more.

use super::driver::{Linearization, Proposal, StepPolicy, Verdict};
use super::{Damping, DoglegOptions, SolveError};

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

/// Powell's rules over the trust radius Δ.
pub struct Dogleg<'a> {
    options: &'a DoglegOptions,
    radius: f64,
    /// This iteration's Gauss-Newton step and Cauchy point.
    gn: Vec<f64>,
    sd: Vec<f64>,
    rejected: usize,
    /// The decrease the last judged step's model predicted, `2ξᵀδ − δᵀΩδ`.
    predicted: f64,
}

impl<'a> Dogleg<'a> {
    /// A fresh trust region of radius [`DoglegOptions::initial_radius`].
    pub fn new(options: &'a DoglegOptions) -> Self {
        Self {
            options,
            radius: options.initial_radius,
            gn: Vec::new(),
            sd: Vec::new(),
            rejected: 0,
            predicted: f64::NAN,
        }
    }

    /// The same with a first trust radius of `radius` instead.
    pub fn with_radius(mut self, radius: f64) -> Self {
        self.radius = radius;
        self
    }
}

impl StepPolicy for Dogleg<'_> {
    /// The Gauss-Newton step from the linear solver (with Schur: reduced, solved, recovered), and the Cauchy
    /// point from the full `ξ` and `Ω ξ`.
    fn prepare(&mut self, lin: &mut Linearization, _iteration: usize) -> Result<(), SolveError> {
        self.gn = lin.factorize_and_solve()?;
        let xi = &lin.xi;
        let mut omega_xi = vec![0.0; xi.len()];
        lin.sys.omega.multiply(xi, &mut omega_xi);
        let curvature = dot(xi, &omega_xi);
        let alpha = if curvature > 0.0 {
            dot(xi, xi) / curvature
        } else {
            0.0
        };
        self.sd = xi.iter().map(|v| alpha * v).collect();
        self.rejected = 0;
        Ok(())
    }

    fn propose(&mut self, lin: &mut Linearization) -> Result<Proposal, SolveError> {
        Ok(Proposal::Step(dogleg_step(
            &self.gn,
            &self.sd,
            &lin.xi,
            self.radius,
        )))
    }

    fn judge(&mut self, lin: &Linearization, delta: &[f64], chi2: f64, chi2_new: f64) -> Verdict {
        // m(0) − m(δ) = 2ξᵀδ − δᵀΩδ
        let mut od = vec![0.0; delta.len()];
        lin.sys.omega.multiply(delta, &mut od);
        let predicted = 2.0 * dot(&lin.xi, delta) - dot(delta, &od);
        self.predicted = predicted;
        let rho = (chi2 - chi2_new) / predicted.max(1e-300);
        let step_norm = dot(delta, delta).sqrt();
        if chi2_new.is_finite() && rho > 0.0 {
            if rho > 0.75 {
                self.radius = self.radius.max(3.0 * step_norm);
            } else if rho < 0.25 {
                self.radius *= 0.5;
            }
            return Verdict::Accept;
        }
        self.radius = 0.5 * step_norm.min(self.radius);
        self.rejected += 1;
        if self.rejected >= self.options.max_trials || self.radius < self.options.min_radius {
            return Verdict::GiveUp;
        }
        Verdict::Reject
    }

    fn damping(&self) -> Option<Damping> {
        Some(Damping::Radius(self.radius))
    }

    fn predicted_decrease(&self) -> Option<f64> {
        Some(self.predicted)
    }

    fn holds_undamped_factorization(&self) -> bool {
        true
    }

    /// The proposals after a rejection shrink the radius over the prepared steps; `Ω`'s products come from
    /// the factor where the factorization was in place ([`super::linear_system::BlockMatrix::multiply`]).
    fn proposes_from_omega(&self) -> bool {
        false
    }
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
