//! Levenberg-Marquardt: solve `(Ω + λD) δ = ξ`; accept the step only if χ² drops.
//!
//! The damping schedule is Nielsen's (H. B. Nielsen, *Damping parameter in Marquardt's method*, 1999; also in
//! Madsen, Nielsen & Tingleff, *Methods for non-linear least squares problems*, 2004), as g2o and Ceres use
//! it: the gain ratio `ϱ = (χ²_old − χ²_new) / (δᵀ(λDδ + ξ))` compares the actual to the predicted decrease;
//! on `ϱ > 0` the step is accepted and `λ ← λ·max(1/3, 1 − (2ϱ − 1)³)` (Nielsen's and Ceres' factor, up to
//! 2 for a step that did little of what it promised; g2o caps it at 2/3), otherwise it is rejected and
//! `λ ← λ·ν, ν ← 2ν`. Where the step did what its model said to within a few per cent, the factor
//! goes below Nielsen's 1/3 ([`lambda_factor`]): on an ill-conditioned `Ω` even λ = 1e-10 holds the
//! weakest directions' steps back, and a model that exact has earned a nearly undamped next step.
//! After [`LmOptions::max_trials`] rejections in one iteration the optimizer stops: no step lowers χ²
//! any more. The predicted decrease also tells the
//! relative-decrease test whether a small decrease can be trusted ([`super::driver::MIN_TRUSTED_GAIN`]).
//!
//! `D` is Marquardt's scaling, the diagonal of `Ω` (clamped to [1e-6, 1e32], as Ceres does): the damping is
//! invariant to the units of each variable, which matters when positions in metres and headings in radians
//! carry information of very different sizes. λ₀ defaults to 1e-8, far below Ceres' 1e-4: from
//! the good initial estimates that files usually give, the first steps are then nearly Gauss-Newton steps
//! and the minimum is reached in fewer iterations (docs/DESIGN.md, decision 3, has the counts), while a bad first step costs only
//! a few rejections, since ν doubles each time. [`LmDamping::Identity`] gives g2o's `λI` with
//! λ₀ = τ·max diag(Ω), τ = 1e-5.
//!
//! **Newton's steps where Gauss-Newton creeps** ([`LmOptions::newton`]). Gauss-Newton's `JᵀΩJ` drops the
//! residuals' curvature `Σ_k (Ωe)_k ∇²e_k`. Where residuals stay large at the minimum that term is not
//! small: the model mispredicts every step by about the same share and the iteration converges only
//! linearly (Victoria Park from odometry: gain ratios of 1.5–1.8, then 0.2–0.8, over 40 iterations, each
//! removing a quarter of χ²'s excess). After [`NEWTON_AFTER`] accepted steps in a row that are small
//! (below [`NEWTON_LOCAL`] of χ²), nearly undamped (λ ≤ [`NEWTON_MAX_LAMBDA`]) and mispredicted (the gain
//! ratio off 1 by more than [`NEWTON_GAIN_BAND`]), the next linearizations add the curvature of the
//! models that give it ([`crate::factors::Model::curvature`]); the damping, the gain ratio and the
//! prediction `δᵀ(λDδ + ξ)` hold for Newton's model unchanged. Near a minimum where Gauss-Newton
//! converges at all, `JᵀΩJ + S` is positive definite (the iteration's rate is the spectral radius of
//! `(JᵀΩJ)⁻¹S`, below 1), so the switch is made only there; where the Newton system does not factorize
//! anyway, the run goes back to Gauss-Newton's for good. Near an optimum with small residuals the gain
//! ratio is near 1 and the switch never fires (docs/DESIGN.md, decision 39, has the measurements).
//!
//! The damping goes on the full `Ω`'s diagonal before the linear solver sees it, so with
//! [`LinearSolver::Schur`](super::LinearSolver) the landmark blocks are damped before they are eliminated:
//! the step is the same as with the full Cholesky.

use super::driver::{Linearization, Proposal, StepPolicy, Verdict};
use super::{Damping, LmDamping, LmOptions, SolveError};

/// Mispredicted small steps in a row after which Newton's system is taken.
pub const NEWTON_AFTER: usize = 2;
/// A step is small, for the switch to Newton's system, below this share of χ².
pub const NEWTON_LOCAL: f64 = 1e-2;
/// A step is nearly undamped, for the switch, at Marquardt's λ up to this.
pub const NEWTON_MAX_LAMBDA: f64 = 1e-3;
/// A step is mispredicted, for the switch, where its gain ratio is off 1 by more than this.
pub const NEWTON_GAIN_BAND: f64 = 0.25;

/// A rejected step whose predicted decrease is at most this share of χ² ends the run ([`Verdict::GiveUp`],
/// no improvement): a sum of many terms in `f64` does not resolve less.
pub const ROUNDING_DECREASE: f64 = 1e-12;

/// The least factor on λ after an accepted step ([`lambda_factor`]): λ stays positive, so that a
/// rejection can raise it again.
pub const MIN_LAMBDA_FACTOR: f64 = 1e-3;

/// Nielsen's factor on λ after an accepted step of gain ratio `rho > 0`, `max(1/3, 1 − (2ϱ − 1)³)`, in
/// [1/3, 2): where the model is refit between steps (a robust kernel's weights follow the residuals),
/// a gain ratio near 1 says nothing of the next step's model.
pub fn nielsen_factor(rho: f64) -> f64 {
    (1.0 - (2.0 * rho - 1.0).powi(3)).max(1.0 / 3.0)
}

/// The factor on λ after an accepted step of gain ratio `rho > 0`: Nielsen's `1 − (2ϱ − 1)³`, taken
/// symmetrically about `ϱ = 1` (with `2 − ϱ` for `ϱ` above 1), at most 1/3 above 1 and at least
/// [`MIN_LAMBDA_FACTOR`]. Below `ϱ ≈ 0.94` and above `1.06` this is Nielsen's `max(1/3, 1 − (2ϱ − 1)³)`;
/// between them, where the step did what its model said to within 6 %, λ falls faster, about
/// `6·|1 − ϱ|`, instead of by Nielsen's bound of 1/3. The bound comes from a well-conditioned `Ω`,
/// where λ = 1e-8·diag Ω is already a Gauss-Newton step; on Victoria Park from graphslam's relaxed start
/// `Ω`'s weakest directions are some 10⁻¹⁰ of its diagonal, the gain ratios were 0.998–1.0008 while
/// λ's share of the predicted decrease was 2–37 %, and λ falling by 1/3 took six iterations where a
/// Gauss-Newton step takes three (docs/DESIGN.md, decision 52). Plain least squares only
/// ([`Marquardt::reweighted`]): under a kernel's reweighting a gain ratio near 1 is a coincidence of one
/// step (Victoria Park under `all:cauchy:1`: 73 → 105 iterations with it).
pub fn lambda_factor(rho: f64) -> f64 {
    let t = 1.0 - 2.0 * (1.0 - rho).abs();
    let nielsen = 1.0 - t.powi(3);
    let factor = if rho <= 1.0 {
        nielsen
    } else {
        nielsen.min(1.0 / 3.0)
    };
    factor.max(MIN_LAMBDA_FACTOR)
}

/// Nielsen's schedule over λ and ν.
pub struct Marquardt<'a> {
    options: &'a LmOptions,
    lambda: f64,
    nu: f64,
    /// The decrease of χ² the last proposal predicts, `δᵀ(λDδ + ξ)`.
    predicted: f64,
    /// `ξᵀδ` of the last proposal: half the slope of χ² along `δ`, for the line search.
    xi_delta: f64,
    /// `δᵀDδ` of the last proposal.
    d_norm: f64,
    rejected: usize,
    /// Mispredicted small steps in a row ([`NEWTON_AFTER`]).
    mispredicted: usize,
    /// Whether the linearizations are Newton's.
    newton: bool,
    /// Whether a Newton system failed to factorize (Gauss-Newton's for the rest of the run).
    newton_failed: bool,
    /// Whether the model is refit between steps (robust weights): Nielsen's factor, not
    /// [`lambda_factor`].
    reweighted: bool,
}

impl<'a> Marquardt<'a> {
    /// A fresh schedule, `ν = 2`; `λ` is set at the first iteration (`τ · max diag Ω` for [`LmDamping::Identity`],
    /// the given initial `λ` for Marquardt's scaling).
    pub fn new(options: &'a LmOptions) -> Self {
        Self {
            options,
            lambda: f64::NAN,
            nu: 2.0,
            predicted: f64::NAN,
            xi_delta: f64::NAN,
            d_norm: f64::NAN,
            rejected: 0,
            mispredicted: 0,
            newton: false,
            newton_failed: false,
            reweighted: false,
        }
    }

    /// The schedule for a robust solve, whose weights follow the residuals: λ falls by Nielsen's factor
    /// ([`nielsen_factor`]) only.
    pub fn reweighted(mut self) -> Self {
        self.reweighted = true;
        self
    }

    /// `D`'s entry for an undamped diagonal entry `d` (computed, not stored: a vector less per unknown).
    fn scale(damping: LmDamping, d: f64) -> f64 {
        match damping {
            LmDamping::Identity => 1.0,
            LmDamping::Marquardt => d.clamp(1e-6, 1e32),
        }
    }

    /// After an accepted step at gain ratio `rho` that lowered χ² from `chi2` by `decrease`: count it
    /// towards the switch to Newton's system, and switch after [`NEWTON_AFTER`] in a row.
    fn watch_model(&mut self, chi2: f64, decrease: f64, rho: f64) {
        if !self.options.newton
            || self.options.damping != LmDamping::Marquardt
            || self.newton
            || self.newton_failed
        {
            return;
        }
        let mispredicted = decrease < NEWTON_LOCAL * chi2
            && self.lambda <= NEWTON_MAX_LAMBDA
            && (rho - 1.0).abs() > NEWTON_GAIN_BAND;
        self.mispredicted = if mispredicted {
            self.mispredicted + 1
        } else {
            0
        };
        self.newton = self.mispredicted >= NEWTON_AFTER;
    }

    /// A Newton system that did not factorize: back to Gauss-Newton's for good, without counting a
    /// rejection (the loop linearizes again before the next proposal).
    fn give_newton_up(&mut self) -> Proposal {
        self.newton = false;
        self.newton_failed = true;
        Proposal::Retry
    }

    /// A rejection: `λ ← λν`, `ν ← 2ν`.
    fn raise(&mut self) {
        self.lambda *= self.nu;
        self.nu *= 2.0;
        self.rejected += 1;
    }
}

impl StepPolicy for Marquardt<'_> {
    fn prepare(&mut self, lin: &mut Linearization, iteration: usize) -> Result<(), SolveError> {
        if iteration == 1 {
            self.lambda = match self.options.damping {
                LmDamping::Identity => self.options.tau * lin.sys.omega.max_diagonal(),
                LmDamping::Marquardt => self.options.initial_lambda,
            };
        }
        self.rejected = 0;
        Ok(())
    }

    fn propose(&mut self, lin: &mut Linearization) -> Result<Proposal, SolveError> {
        let damping = self.options.damping;
        let scale = |d| Self::scale(damping, d);
        // The undamped diagonal, for the damping scale D and the predicted decrease.
        let base = lin.sys.omega.diagonal();
        lin.sys.omega.set_damped_diagonal(&base, self.lambda, scale);
        if lin.sys.omega.factorizes_in_place() {
            // Ω becomes its factor, and a rejection linearizes again (ξ too): the step is solved in ξ's
            // place, and the decrease δᵀ(λDδ + ξ) is taken with ξᵀδ from the solve.
            return match lin.factorize_and_solve_taking_xi() {
                Ok((delta, xi_delta)) => {
                    let d_norm: f64 = delta
                        .iter()
                        .zip(&base)
                        .map(|(d, &b)| Self::scale(damping, b) * d * d)
                        .sum();
                    self.predicted = self.lambda * d_norm + xi_delta;
                    self.xi_delta = xi_delta;
                    self.d_norm = d_norm;
                    Ok(Proposal::Step(delta))
                }
                Err(_) if self.newton => Ok(self.give_newton_up()),
                Err(_) if self.lambda > 0.0 && self.rejected < self.options.max_trials => {
                    self.raise();
                    Ok(Proposal::Retry)
                }
                Err(e) => Err(e),
            };
        }
        let step = lin.solve_reusing();
        if lin.sys.omega.holds_matrix() {
            lin.sys.omega.set_damped_diagonal(&base, 0.0, scale);
        }
        match step {
            Ok(delta) => {
                let (d_norm, xi_delta) = delta.iter().zip(&lin.xi).zip(&base).fold(
                    (0.0, 0.0),
                    |(d_norm, xi_delta), ((d, x), &b)| {
                        (d_norm + Self::scale(damping, b) * d * d, xi_delta + d * x)
                    },
                );
                self.predicted = self.lambda * d_norm + xi_delta;
                self.xi_delta = xi_delta;
                self.d_norm = d_norm;
                Ok(Proposal::Step(delta))
            }
            Err(_) if self.newton => Ok(self.give_newton_up()),
            // With damping the system is positive definite unless a variable is entirely unconstrained.
            Err(_) if self.lambda > 0.0 && self.rejected < self.options.max_trials => {
                self.raise();
                Ok(Proposal::Retry)
            }
            Err(e) => Err(e),
        }
    }

    fn judge(&mut self, _: &Linearization, _: &[f64], chi2: f64, chi2_new: f64) -> Verdict {
        let rho = (chi2 - chi2_new) / self.predicted.max(1e-300);
        if chi2_new.is_finite() && rho > 0.0 {
            self.watch_model(chi2, chi2 - chi2_new, rho);
            // A step that did much less than its model promised raises λ even though it is taken. g2o
            // caps the factor at 2/3, so every accepted step lowers λ; on Victoria Park's creeping tail
            // that drove λ to 1e-17 and took 269 iterations where this takes 72 (DESIGN 37).
            self.lambda *= if self.reweighted {
                nielsen_factor(rho)
            } else {
                lambda_factor(rho)
            };
            self.nu = 2.0;
            return Verdict::Accept;
        }
        // A rejected step whose model promised less than rounding can resolve in χ² says that the
        // optimum is reached: each further trial is a factorization that cannot do better (a
        // 10⁶-pose world: ten of them, 11 s each, after its last useful step). Under a kernel's
        // reweighting the next weights may still change the objective.
        if !self.reweighted && self.predicted <= ROUNDING_DECREASE * chi2.abs() {
            return Verdict::GiveUp;
        }
        self.raise();
        if self.rejected >= self.options.max_trials || !self.lambda.is_finite() {
            return Verdict::GiveUp;
        }
        Verdict::Reject
    }

    fn damping(&self) -> Option<Damping> {
        Some(Damping::Lambda(self.lambda))
    }

    fn predicted_decrease(&self) -> Option<f64> {
        Some(self.predicted)
    }

    fn newton(&self) -> bool {
        self.newton
    }

    fn extrapolation(&self, chi2: f64, chi2_new: f64) -> Option<f64> {
        super::driver::extrapolation(self.xi_delta, chi2 - chi2_new)
    }
}
