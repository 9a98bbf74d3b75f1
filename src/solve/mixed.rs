//! A large system's Cholesky factor in single precision, its steps refined to double by conjugate gradients.
//!
//! At 10⁶ poses the factor `L` is most of the memory (2.46·10⁸ entries, 1.88 GiB in `f64`) and of the time
//! (its numeric factorization and triangular solves are bound by memory bandwidth). Held in `f32`, `L̃L̃ᵀ`
//! is `Ω` up to a backward error of about `c·ε₃₂·‖Ω‖` (ε₃₂ = 6·10⁻⁸), so the preconditioned matrix
//! `(L̃L̃ᵀ)⁻¹Ω` has its eigenvalues within `1 ± c·ε₃₂·κ` of 1 and conjugate gradients in `f64` (each
//! iteration one product with the exact `Ω` and one pair of `f32` triangular solves) reach the `f64` step
//! in a few iterations (iterative refinement's argument: Moler 1967; with CG as the outer iteration,
//! Arioli & Duff 2009). The step is the one a double factorization would give, to [`TOLERANCE`], so the
//! iterations and the final χ² are the same.
//!
//! Where `Ω` is too ill-conditioned for single precision — the `f32` factorization meets a pivot that is
//! not positive, or CG does not converge within [`MAX_ITERATIONS`] — the solver factorizes in `f64` from
//! then on (the memory it had saved is spent, the answer is the same). Used for the full Cholesky from
//! [`MIN_FACTOR_LEN`] entries of `L` on ([`super::linear_solver::analyse`]); below, `L` is not what fills
//! the memory, and the refinement's extra solves would cost more than the factorization saves.
//!
//! - C. B. Moler, "Iterative refinement in floating point", J. ACM 14 (1967) 316–321.
//! - M. Arioli, I. S. Duff, "Using FGMRES to obtain backward stability in mixed precision", ETNA 33
//!   (2009) 31–44.

use super::SolveError;
use super::linear_solver::{FactorPrecision, SparseSolver};
use super::linear_system::{Cholesky, Cholesky32, LinearSystem};
use super::reuse::conjugate_gradients;
use crate::graph::Problem;

/// From this many entries of `L` on (400 MB in `f64`), the full Cholesky is held in single precision.
pub const MIN_FACTOR_LEN: usize = 50_000_000;

/// CG stops when `rᵀM⁻¹r ≤ TOLERANCE · bᵀM⁻¹b`: the step's error in `Ω`'s norm is then 10⁻⁷ of the step,
/// and its predicted χ² decrease exact to 10⁻¹⁴ relative, below a double factorization's own rounding on
/// these systems.
pub const TOLERANCE: f64 = 1e-14;

/// Largest diagonal of `Ω` factorized in `f32` (whose range ends at 3.4·10³⁸; an off-diagonal entry of a
/// positive definite matrix is below the larger of its two diagonals).
const MAX_SINGLE: f64 = 1e30;

/// CG iterations before the solver gives up single precision.
pub const MAX_ITERATIONS: usize = 20;

/// The full Cholesky with `L` in `f32` and steps refined against `Ω` in `f64`; in `f64` once single
/// precision has not sufficed.
pub struct Mixed {
    single: Option<Cholesky32>,
    double: Option<Cholesky>,
    /// Entries of `L`.
    len: usize,
    /// CG iterations over all refined solves (for the tests and the benchmark's profile).
    pub refinements: usize,
    /// CG iterations a solve may take before single precision is given up ([`MAX_ITERATIONS`]).
    pub max_iterations: usize,
}

impl Mixed {
    /// The single-precision factorization of `sys.omega`'s pattern (its symbolic analysis is the matrix's).
    pub fn new(sys: &LinearSystem) -> Result<Self, SolveError> {
        let single = Cholesky32::new(&sys.omega)?;
        Ok(Self {
            len: single.factor_len(),
            single: Some(single),
            double: None,
            refinements: 0,
            max_iterations: MAX_ITERATIONS,
        })
    }

    /// Whether single precision has been given up.
    pub fn is_double(&self) -> bool {
        self.double.is_some()
    }

    /// Give up single precision: free its factor, then factorize `sys.omega` in `f64`.
    fn give_up_single(&mut self, sys: &LinearSystem, problem: &Problem) -> Result<(), SolveError> {
        self.factorize_double(sys)?
            .map_err(|s| sys.singular(problem, s))
    }

    /// Free the `f32` factor and factorize `sys.omega` in `f64`: the outer error is the analysis's, the
    /// inner one the pivot that was not positive.
    fn factorize_double(&mut self, sys: &LinearSystem) -> Result<Result<(), usize>, SolveError> {
        self.single = None;
        let double = match &mut self.double {
            Some(d) => d,
            None => self.double.insert(Cholesky::new(&sys.omega)?),
        };
        Ok(double.factorize(&sys.omega))
    }
}

impl SparseSolver for Mixed {
    fn factorize(&mut self, sys: &mut LinearSystem, problem: &Problem) -> Result<(), SolveError> {
        // Beyond f32's range a factorization would not fail but give infinities and zeros.
        let in_range = sys.omega.max_diagonal() < MAX_SINGLE;
        if let Some(single) = self.single.as_mut().filter(|_| in_range) {
            // A pivot that is not positive in f32 may be rounding (Ω ill-conditioned), not a free
            // variable: f64 decides.
            if single.factorize(&sys.omega).is_ok() {
                return Ok(());
            }
        }
        self.give_up_single(sys, problem)
    }

    fn solve(&mut self, sys: &LinearSystem, rhs: &[f64]) -> Vec<f64> {
        if let Some(single) = &mut self.single {
            let refined = conjugate_gradients(
                &sys.omega,
                |r| {
                    let mut z = r.to_vec();
                    single.solve_in_place(&mut z);
                    z
                },
                rhs,
                TOLERANCE,
                self.max_iterations,
            );
            if let Some((x, iterations)) = refined {
                self.refinements += iterations;
                return x;
            }
            // `sys.omega` is still the matrix factorized: the same factorization in f64. There is no
            // problem to name a singular variable by here; a failure gives a step that is not finite,
            // which the step policy rejects.
            if !matches!(self.factorize_double(sys), Ok(Ok(()))) {
                return vec![f64::NAN; rhs.len()];
            }
        }
        let mut x = rhs.to_vec();
        if let Some(double) = &mut self.double {
            double.solve_in_place(&mut x);
        }
        x
    }

    fn precondition(&mut self, sys: &LinearSystem, rhs: &[f64]) -> Vec<f64> {
        let mut z = rhs.to_vec();
        match (&mut self.single, &mut self.double) {
            (Some(single), _) => single.solve_in_place(&mut z),
            (None, Some(double)) => double.solve_in_place(&mut z),
            (None, None) => return self.solve(sys, rhs),
        }
        z
    }

    fn factor_len(&self) -> usize {
        self.len
    }

    fn precision(&self) -> FactorPrecision {
        if self.is_double() {
            FactorPrecision::SingleThenDouble
        } else {
            FactorPrecision::Single
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::factors::{Factor, Information};
    use crate::sim::manhattan::{ManhattanOptions, manhattan};
    use crate::solve::linear_system::Layout;
    use crate::solve::robust::{FactorWeights, RobustConfig};

    fn dot(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(u, v)| u * v).sum()
    }

    /// `problem`'s system at its initial estimate, stored in faer's order, with the double-precision step.
    fn system(problem: &Problem) -> (LinearSystem, Vec<f64>, Vec<f64>) {
        let layout = Layout::new(problem, &problem.gauge(), true);
        let mut sys = LinearSystem::for_cholesky(problem, layout, Vec::new()).unwrap();
        let (robust, weights) = (RobustConfig::default(), FactorWeights::default());
        sys.linearize(problem, &problem.initial, &robust, &weights);
        let xi = sys.xi();
        let mut exact = xi.clone();
        let mut double = Cholesky::new(&sys.omega).unwrap();
        double.factorize(&sys.omega).unwrap();
        double.solve_in_place(&mut exact);
        (sys, xi, exact)
    }

    /// `x` is the double step `exact` to rounding.
    fn assert_exact(x: &[f64], exact: &[f64]) {
        let scale = exact.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (a, b) in x.iter().zip(exact) {
            assert!((a - b).abs() <= 1e-12 * scale, "{a} against {b}");
        }
    }

    fn world(poses: usize) -> Problem {
        manhattan(&ManhattanOptions {
            poses,
            ..Default::default()
        })
        .unwrap()
    }

    /// The refined step is the double factorization's to the tolerance, in a few CG iterations, with half
    /// of `L`'s memory.
    #[test]
    fn single_precision_refined_gives_the_double_step() {
        let p = world(3000);
        let (mut sys, xi, exact) = system(&p);
        let mut mixed = Mixed::new(&sys).unwrap();
        mixed.factorize(&mut sys, &p).unwrap();
        let x = mixed.solve(&sys, &xi);
        assert!(!mixed.is_double());
        assert!(
            (1..=4).contains(&mixed.refinements),
            "{} CG iterations",
            mixed.refinements
        );
        // The error in Ω's norm against the step's own.
        let e: Vec<f64> = x.iter().zip(&exact).map(|(a, b)| a - b).collect();
        let mut oe = vec![0.0; e.len()];
        sys.omega.multiply(&e, &mut oe);
        let rel = (dot(&e, &oe) / dot(&xi, &exact)).sqrt();
        assert!(rel < 1e-6, "relative error {rel:e}");
        // Unrefined, the f32 factor's step is off by far more: the refinement did the work.
        let raw = mixed.precondition(&sys, &xi);
        let e_raw: Vec<f64> = raw.iter().zip(&exact).map(|(a, b)| a - b).collect();
        sys.omega.multiply(&e_raw, &mut oe);
        let rel_raw = (dot(&e_raw, &oe) / dot(&xi, &exact)).sqrt();
        assert!(rel_raw > 10.0 * rel, "{rel_raw:e} against {rel:e}");
        let (single, double) = (
            mixed.single.as_ref().unwrap().heap_bytes(),
            Cholesky::new(&sys.omega).unwrap().heap_bytes(),
        );
        assert!(
            (single as f64) < 0.6 * double as f64,
            "{single} against {double} bytes"
        );
    }

    /// Information beyond `f32`'s range: the single factorization fails, the solver goes to `f64` and
    /// gives the exact step, and stays there.
    #[test]
    fn a_system_beyond_single_precision_is_factorized_in_double() {
        let mut p = world(300);
        let huge = Information::from_sigmas(&[1e-21, 1e-21, 1e-21]).unwrap();
        let Some(Factor::Between(b)) = p
            .factors
            .iter_mut()
            .find(|f| matches!(f, Factor::Between(_)))
        else {
            panic!("no between factor");
        };
        b.information = huge;
        let (mut sys, xi, exact) = system(&p);
        let mut mixed = Mixed::new(&sys).unwrap();
        mixed.factorize(&mut sys, &p).unwrap();
        assert!(mixed.is_double());
        let x = mixed.solve(&sys, &xi);
        assert_exact(&x, &exact);
        mixed.factorize(&mut sys, &p).unwrap();
        assert!(mixed.is_double());
    }

    /// Ω with information 10¹⁰ on every seventh edge against about 10² on the others: the single
    /// factorization meets a pivot that is not positive, and the solver factorizes in `f64`.
    #[test]
    fn an_ill_conditioned_system_falls_back_to_double() {
        let mut p = world(300);
        for f in p.factors.iter_mut().step_by(7) {
            if let Factor::Between(b) = f {
                b.information = Information::from_sigmas(&[1e-5, 1e-5, 1e-5]).unwrap();
            }
        }
        let (mut sys, xi, exact) = system(&p);
        let mut mixed = Mixed::new(&sys).unwrap();
        mixed.factorize(&mut sys, &p).unwrap();
        let x = mixed.solve(&sys, &xi);
        assert!(mixed.is_double());
        assert_exact(&x, &exact);
    }

    /// Where refinement does not converge in its iterations (here: none allowed), the same matrix is
    /// factorized in `f64` and the step is exact.
    #[test]
    fn an_unconverged_refinement_falls_back_to_double() {
        let p = world(300);
        let (mut sys, xi, exact) = system(&p);
        let mut mixed = Mixed::new(&sys).unwrap();
        mixed.max_iterations = 0;
        mixed.factorize(&mut sys, &p).unwrap();
        assert!(!mixed.is_double());
        let x = mixed.solve(&sys, &xi);
        assert!(mixed.is_double());
        assert_exact(&x, &exact);
    }

    /// A free variable is still named: f64 confirms what f32's failed pivot suggested.
    #[test]
    fn a_singular_system_names_its_free_variable() {
        let p = world(50);
        // No pose held: the whole graph may move.
        let layout = Layout::new(&p, &vec![false; p.initial.poses.len()], true);
        let mut sys = LinearSystem::for_cholesky(&p, layout, Vec::new()).unwrap();
        let (robust, weights) = (RobustConfig::default(), FactorWeights::default());
        sys.linearize(&p, &p.initial, &robust, &weights);
        let mut mixed = Mixed::new(&sys).unwrap();
        let err = mixed.factorize(&mut sys, &p).unwrap_err();
        assert!(matches!(err, SolveError::Singular { .. }), "{err}");
    }
}
