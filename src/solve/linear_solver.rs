//! The linear solver as a choice: analyse the pattern once, then factorize and solve many times.
//!
//! The step policies put whatever damping they need on `Ω`'s diagonal, call [`SparseSolver::factorize`], and
//! solve for as many right-hand sides as they like; [`analyse`] picks the implementation from
//! [`LinearSolver`]. A new solver (an iterative one, a different elimination order) implements the trait.

use super::graphslam::Schur;
use super::linear_system::{Cholesky, Layout, LinearSystem};
use super::{LinearSolver, SolveError};
use crate::graph::Problem;

/// "Analyse once, factorize and solve many times" over one [`LinearSystem`]'s pattern.
pub trait SparseSolver {
    /// Factorize `sys.omega` as it is now (damping included). A solver that factorizes in place leaves
    /// `sys.omega` holding its factor ([`SparseSolver::keeps_omega`]).
    fn factorize(&mut self, sys: &mut LinearSystem, problem: &Problem) -> Result<(), SolveError>;
    /// Solve `Ω δ = rhs` with the last factorization; `sys.omega` must still be the matrix factorized.
    fn solve(&mut self, sys: &LinearSystem, rhs: &[f64]) -> Vec<f64>;
    /// Entries of the Cholesky factor one factorization fills (0 where not known): a deterministic measure
    /// of its work, by which `--robust auto`'s starts are compared ([`super::gnc::Race`]).
    fn factor_len(&self) -> usize {
        0
    }
    /// Whether `sys.omega` still holds `Ω` after a factorization (not for the in-place Cholesky, whose
    /// factor overwrites it: a caller that needs `Ω` again linearizes again).
    fn keeps_omega(&self) -> bool {
        true
    }
    /// The precision the factor is held in.
    fn precision(&self) -> FactorPrecision {
        FactorPrecision::Double
    }
    /// Apply the last factorization's inverse to `rhs` as it is, without the refinement [`SparseSolver::solve`]
    /// may add: a preconditioner for conjugate gradients on a later `Ω` ([`super::reuse`]).
    fn precondition(&mut self, sys: &LinearSystem, rhs: &[f64]) -> Vec<f64> {
        self.solve(sys, rhs)
    }
    /// Solve `Ω δ = x` with the last factorization, `δ` in `x`'s place; returns `xᵀδ`.
    fn solve_in_place(&mut self, sys: &LinearSystem, x: &mut [f64]) -> f64 {
        let d = self.solve(sys, x);
        let dot = x.iter().zip(&d).map(|(a, b)| a * b).sum();
        x.copy_from_slice(&d);
        dot
    }
    /// The double-precision Cholesky of the full system, holding its last factorization, where that is
    /// what this solver is: what the audit's marginals may read at the end of a run
    /// ([`LinearSystem::answer_factor`]).
    fn into_cholesky(self: Box<Self>) -> Option<Cholesky> {
        None
    }
}

/// The linear system of `problem` over `layout` (factors marked in `active`; empty: all) stored as `kind`
/// reads it: for the full Cholesky in the fill-reducing order, its symbolic analysis done
/// ([`LinearSystem::for_cholesky`]); for the Schur solver in the layout's order (it factorizes the reduced
/// system).
pub fn system(
    kind: LinearSolver,
    problem: &Problem,
    layout: Layout,
    active: Vec<bool>,
) -> Result<LinearSystem, SolveError> {
    match kind {
        LinearSolver::Cholesky => LinearSystem::in_place(problem, layout, active),
        LinearSolver::Schur => LinearSystem::with_factors(problem, layout, active),
    }
}

/// The precision a solve's Cholesky factor was held in ([`super::mixed`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FactorPrecision {
    /// `f64` throughout.
    #[default]
    Double,
    /// `f32`, every step refined to `f64` by conjugate gradients.
    Single,
    /// `f32` at first, then `f64` where single precision did not suffice.
    SingleThenDouble,
}

/// The symbolic analysis for `kind` over `sys`'s pattern; a full Cholesky whose factor has
/// `single_precision_from` entries or more holds it in single precision ([`super::mixed`]).
pub fn analyse(
    kind: LinearSolver,
    sys: &LinearSystem,
    single_precision_from: usize,
) -> Result<Box<dyn SparseSolver>, SolveError> {
    Ok(match kind {
        LinearSolver::Cholesky if sys.omega.factorizes_in_place() => Box::new(InPlace {
            len: sys.omega.values.len(),
        }),
        LinearSolver::Cholesky
            if sys
                .omega
                .factor_len()
                .is_some_and(|len| len >= single_precision_from) =>
        {
            Box::new(super::mixed::Mixed::new(sys)?)
        }
        LinearSolver::Cholesky => Box::new(FullCholesky(Cholesky::new(&sys.omega)?)),
        LinearSolver::Schur => Box::new(Schur::new(sys)?),
    })
}

/// A solver whose symbolic analysis waits for the first factorization: a robust solve first learns which
/// factors weigh, and analyses only their pattern ([`super::driver`]).
pub struct Deferred {
    kind: LinearSolver,
    single_precision_from: usize,
    inner: Option<Box<dyn SparseSolver>>,
}

impl Deferred {
    /// A solver of kind `kind`, not yet analysed (the first factorization does it).
    pub fn new(kind: LinearSolver, single_precision_from: usize) -> Self {
        Self {
            kind,
            single_precision_from,
            inner: None,
        }
    }
}

impl SparseSolver for Deferred {
    fn factorize(&mut self, sys: &mut LinearSystem, problem: &Problem) -> Result<(), SolveError> {
        let inner = match &mut self.inner {
            Some(inner) => inner,
            None => self
                .inner
                .insert(analyse(self.kind, sys, self.single_precision_from)?),
        };
        inner.factorize(sys, problem)
    }

    fn factor_len(&self) -> usize {
        self.inner.as_ref().map_or(0, |s| s.factor_len())
    }

    fn keeps_omega(&self) -> bool {
        self.inner.as_ref().is_none_or(|s| s.keeps_omega())
    }

    fn precision(&self) -> FactorPrecision {
        self.inner
            .as_ref()
            .map_or(FactorPrecision::Double, |s| s.precision())
    }

    fn precondition(&mut self, sys: &LinearSystem, rhs: &[f64]) -> Vec<f64> {
        match &mut self.inner {
            Some(inner) => inner.precondition(sys, rhs),
            None => vec![f64::NAN; rhs.len()],
        }
    }

    fn solve_in_place(&mut self, sys: &LinearSystem, x: &mut [f64]) -> f64 {
        match &mut self.inner {
            Some(inner) => inner.solve_in_place(sys, x),
            None => {
                x.iter_mut().for_each(|v| *v = f64::NAN);
                f64::NAN
            }
        }
    }

    fn solve(&mut self, sys: &LinearSystem, rhs: &[f64]) -> Vec<f64> {
        match &mut self.inner {
            Some(inner) => inner.solve(sys, rhs),
            // Only reachable by solving before any factorization: there is no step to give.
            None => vec![f64::NAN; rhs.len()],
        }
    }

    fn into_cholesky(self: Box<Self>) -> Option<Cholesky> {
        self.inner.and_then(|inner| inner.into_cholesky())
    }
}

/// Sparse Cholesky of the full system.
struct FullCholesky(Cholesky);

impl SparseSolver for FullCholesky {
    fn factorize(&mut self, sys: &mut LinearSystem, problem: &Problem) -> Result<(), SolveError> {
        self.0
            .factorize(&sys.omega)
            .map_err(|s| sys.singular(problem, s))
    }

    fn solve(&mut self, _sys: &LinearSystem, rhs: &[f64]) -> Vec<f64> {
        let mut x = rhs.to_vec();
        self.0.solve_in_place(&mut x);
        x
    }

    fn factor_len(&self) -> usize {
        self.0.factor_len()
    }

    fn into_cholesky(self: Box<Self>) -> Option<Cholesky> {
        Some(self.0)
    }
}

/// The full system's Cholesky factorized in place, in `Ω`'s own storage ([`super::in_place`]).
struct InPlace {
    /// Entries of `L`.
    len: usize,
}

impl SparseSolver for InPlace {
    fn factorize(&mut self, sys: &mut LinearSystem, problem: &Problem) -> Result<(), SolveError> {
        sys.omega
            .factorize_in_place()
            .map_err(|s| sys.singular(problem, s))
    }

    fn solve(&mut self, sys: &LinearSystem, rhs: &[f64]) -> Vec<f64> {
        let mut x = rhs.to_vec();
        sys.omega.solve_with_factor(&mut x);
        x
    }

    fn solve_in_place(&mut self, sys: &LinearSystem, x: &mut [f64]) -> f64 {
        sys.omega.solve_with_factor(x)
    }

    fn factor_len(&self) -> usize {
        self.len
    }

    fn keeps_omega(&self) -> bool {
        false
    }
}
