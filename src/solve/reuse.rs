//! A large system's step from the previous iteration's factorization, by preconditioned conjugate gradients.
//!
//! Near the optimum `Ω` hardly changes from one iteration to the next, so the Cholesky factor of the last
//! one, `M = LLᵀ`, is an almost exact inverse of the present one: conjugate gradients on `Ω δ = ξ`
//! preconditioned by `M` (started from `M⁻¹ξ`, the chord step) converge in a few iterations, each one
//! product with `Ω` and one pair of triangular solves, where a new numeric factorization of a 10⁶-pose world
//! costs as much as ten or more of them. The step is the one the factorization would give, to the tolerance
//! below, so the iteration count and the final χ² stay the same (Manhattan worlds: one CG iteration at 10⁵ poses,
//! two at 10⁶, final χ² within 1e-9 relative of the factorizing run's); when CG has not converged within
//! [`MAX_ITERATIONS`] (a large step changed `Ω` too much) the caller factorizes as before. Used by
//! Levenberg-Marquardt's plain least squares with the full Cholesky from [`MIN_FACTOR_LEN`] entries of `L`
//! on: below, a factorization is cheap, and Gauss-Newton's and dogleg's end-of-run rank check reads the
//! factorization of the last `Ω`. Only with faer's factorization, which keeps `Ω` apart from `L`: one made
//! in place ([`super::in_place`]) has become the next `Ω` by the time CG would precondition with it.

use super::linear_solver::SparseSolver;
use super::linear_system::{BlockMatrix, LinearSystem};

/// From this many entries of the Cholesky factor on, a step may come from the previous factorization.
pub const MIN_FACTOR_LEN: usize = 10_000_000;

/// Conjugate-gradient iterations tried before giving up for a new factorization.
pub const MAX_ITERATIONS: usize = 5;

/// CG stops when `rᵀM⁻¹r` is below this fraction of `ξᵀM⁻¹ξ`. The second is about the step's predicted
/// decrease of χ², the first about what an inexact step falls short of it (`‖δ − δ*‖²` in the norm of
/// `Ω`, with `M ≈ Ω`), so each step achieves its decrease to this fraction: far below what any stopping
/// test can see, while on a 10⁵-pose world it is reached after one or two CG iterations.
pub const TOLERANCE: f64 = 1e-4;

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Solve `sys.omega · δ = rhs` (the matrix as it is now, damping included) by conjugate gradients
/// preconditioned by the factorization `solver` holds; `None` when not converged in [`MAX_ITERATIONS`].
/// Returns the step and the CG iterations it took.
pub fn solve(
    sys: &LinearSystem,
    solver: &mut dyn SparseSolver,
    rhs: &[f64],
) -> Option<(Vec<f64>, usize)> {
    conjugate_gradients(
        &sys.omega,
        |r| solver.precondition(sys, r),
        rhs,
        TOLERANCE,
        MAX_ITERATIONS,
    )
}

/// Preconditioned conjugate gradients on `omega · x = rhs`, started from `M⁻¹ rhs` and stopped when
/// `rᵀM⁻¹r ≤ tolerance · rhsᵀM⁻¹rhs`; `None` when not within `max_iterations` (or a product is not
/// positive: `M` or `omega` is not positive definite in the direction met). `precondition(r)` applies
/// `M⁻¹`. `β` is Polak-Ribière's, `zᵀ(r − r_old) / rᵀ_old z_old`: the same as Fletcher-Reeves' for an
/// exact `M`, and robust to one applied with rounding that varies between calls (a factor held in single
/// precision, [`super::mixed`]; Golub & Ye 1999, "Inexact preconditioned conjugate gradient method with
/// inner-outer iteration"). Returns the solution and the iterations it took.
pub fn conjugate_gradients(
    omega: &BlockMatrix,
    mut precondition: impl FnMut(&[f64]) -> Vec<f64>,
    rhs: &[f64],
    tolerance: f64,
    max_iterations: usize,
) -> Option<(Vec<f64>, usize)> {
    let n = rhs.len();
    let mut x = precondition(rhs);
    let scale = dot(rhs, &x);
    if !scale.is_finite() || scale <= 0.0 {
        return None;
    }
    let mut ax = vec![0.0; n];
    omega.multiply(&x, &mut ax);
    let mut r: Vec<f64> = rhs.iter().zip(&ax).map(|(b, a)| b - a).collect();
    let mut z = precondition(&r);
    let mut rz = dot(&r, &z);
    let mut p = z.clone();
    let mut q = ax;
    for k in 0..=max_iterations {
        if !rz.is_finite() {
            return None;
        }
        if rz <= tolerance * scale {
            return Some((x, k));
        }
        if k == max_iterations {
            break;
        }
        omega.multiply(&p, &mut q);
        let pq = dot(&p, &q);
        if !pq.is_finite() || pq <= 0.0 {
            return None;
        }
        let alpha = rz / pq;
        // `q` becomes `r − r_old` (= −α q) for β.
        for i in 0..n {
            x[i] += alpha * p[i];
            q[i] *= -alpha;
            r[i] += q[i];
        }
        // The old `z` is not read again (`q` holds `r − r_old`): freed first, so that a 10⁶-pose world's
        // peak holds one `z`, not two.
        drop(std::mem::take(&mut z));
        z = precondition(&r);
        let rz_new = dot(&r, &z);
        let beta = (dot(&z, &q) / rz).max(0.0);
        for i in 0..n {
            p[i] = z[i] + beta * p[i];
        }
        rz = rz_new;
    }
    None
}
