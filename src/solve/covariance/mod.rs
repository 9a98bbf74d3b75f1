//! Marginal covariances of poses and landmarks by selected inversion of the Cholesky factor of `Ω`.
//!
//! At an estimate (normally the solution), the Gauss-Newton information matrix `Ω = Σ JᵀWJ` is the inverse
//! of the Laplace approximation's covariance, `Σ = Ω⁻¹`. The gauge poses are held exactly as the solver holds
//! them, so `Ω` is over the free variables only and a held pose has zero covariance. After a robust solve each
//! factor's information is scaled by its final weight (`ρ'` of its kernel, a switch's `σ²`, a GNC weight:
//! [`super::Solution::weights`], a parameter), so rejected outliers count for nothing: the covariance of the reweighted least-squares problem the robust solver ended in, the usual
//! (IRLS) approximation. Coordinates are those of the solver's update: `x, y, θ` of a pose and `x, y` of a
//! landmark in the world frame (poses are updated additively).
//!
//! **Never a dense inverse.** `Ω` is factorized as `P Ω Pᵀ = L Lᵀ` (AMD ordering `P`, faer's sparse Cholesky,
//! the same as the solver's). From `Σ L = L⁻ᵀ`, whose right side is upper triangular with diagonal `1/l_jj`,
//! the entries of `Σ` (in the permuted numbering) satisfy, for `i ≥ j`,
//!
//! ```text
//! Σ_ij = δ_ij / l_jj² − (1 / l_jj) · Σ_{k > j, l_kj ≠ 0} Σ_ik · l_kj
//! ```
//!
//! (Takahashi, Fagan & Chen 1973; Golub & Plemmons 1980 for least squares; Kaess & Dellaert 2009 use it for
//! SLAM covariances). The rows `k` of column `j` form a clique of the filled graph, so every `Σ_ik` the sum
//! needs lies on `L`'s own pattern: the entries of `Σ` on that pattern — which include every variable's
//! diagonal block, since each is dense in `Ω` — follow from each other going backwards over the columns,
//! at about the cost of the factorization itself. Done by supernodes (a block of columns `J` with the
//! common rows `R` below it, `L_JJ` lower triangular), the recurrence reads
//!
//! ```text
//! Y    = L_RJ · L_JJ⁻¹
//! Σ_RJ = −Σ_RR · Y
//! Σ_JJ = (L_JJ L_JJᵀ)⁻¹ − Σ_RJᵀ · Y
//! ```
//!
//! with `Σ_RR` read from the supernodes already done (walked in place for narrow supernodes, gathered for
//! faer's dense kernels in wide ones). faer's simplicial factor (its choice for small or very sparse systems)
//! is read as supernodes too (runs of columns with nested rows), so one routine serves both. Factors of
//! weight 0 are left out of `Ω`'s pattern where the caller does not ask for their own `H`: they add
//! nothing to `Ω`, only fill to `L`.
//!
//! - K. Takahashi, J. Fagan, M.-S. Chen, "Formation of a sparse bus impedance matrix and its application to
//!   short circuit study", Proc. 8th PICA Conference, 1973.
//! - G. H. Golub, R. J. Plemmons, "Large-scale geodetic least-squares adjustment by dissection and orthogonal
//!   decomposition", Linear Algebra and its Applications 34 (1980) 3–28.
//! - M. Kaess, F. Dellaert, "Covariance recovery from a square root information matrix for data
//!   association", Robotics and Autonomous Systems 57 (2009) 1198–1210.

use super::checks;
use super::linear_system::{Cholesky, Layout, LinearSystem};
use super::robust::FactorWeights;
use super::{RobustConfig, SolveError};
use crate::factors::{Factor, Var};
use crate::graph::{Problem, Values};
use std::collections::HashMap;
use std::time::Instant;

#[cfg(test)]
use faer::sparse::linalg::cholesky::SymbolicCholesky;

mod joint;
mod supernodes;
mod table;

pub use joint::JointCovariance;

use supernodes::Supernodes;
pub use table::{TableFormat, write_marginals};

/// The χ² quantile with 2 degrees of freedom at 0.95: a 2-D Gaussian's 95 % region is
/// `(x − μ)ᵀ Σ⁻¹ (x − μ) ≤ 5.991`.
pub const CHI2_2DOF_95: f64 = 5.991;

/// The marginal covariance of one variable.
#[derive(Debug, Clone, PartialEq)]
pub struct Marginal {
    /// The variable this covariance belongs to.
    pub var: Var,
    /// A gauge pose, held by the solver: its covariance is zero by definition.
    pub held: bool,
    /// The `dim × dim` top-left part is the covariance (pose `x, y, θ`; landmark `x, y`; bias), the rest 0.
    pub covariance: [[f64; 3]; 3],
}

impl Marginal {
    /// Dimension of the variable: 3 for a pose, 2 for a landmark, 1 for a bias.
    pub fn dim(&self) -> usize {
        self.var.dim()
    }
    /// The upper triangle row by row: pose `xx, xy, xθ, yy, yθ, θθ`, landmark `xx, xy, yy`, bias `bb`.
    pub fn upper_triangle(&self) -> Vec<f64> {
        let d = self.dim();
        (0..d)
            .flat_map(|i| (i..d).map(move |j| self.covariance[i][j]))
            .collect()
    }
    /// The covariance of the position `x, y` (of a pose or a landmark).
    pub fn position(&self) -> [[f64; 2]; 2] {
        let c = &self.covariance;
        [[c[0][0], c[0][1]], [c[1][0], c[1][1]]]
    }
}

/// Marginal covariances of selected variables ([`marginals`]).
#[derive(Debug, Clone, Default)]
pub struct Marginals {
    /// In the order asked for.
    pub entries: Vec<Marginal>,
    index: HashMap<Var, usize>,
    /// Time taken: linearization, factorization and selected inversion (s).
    pub seconds: f64,
}

impl Marginals {
    /// Every pose's and every landmark's marginal at `values`.
    pub fn all(
        problem: &Problem,
        values: &Values,
        weights: Option<&[f64]>,
    ) -> Result<Self, SolveError> {
        let which: Vec<Var> = (0..problem.num_poses())
            .map(Var::Pose)
            .chain((0..problem.num_landmarks()).map(Var::Landmark))
            .collect();
        marginals(problem, values, &which, weights)
    }
    /// The marginal of `var`, when it was asked for.
    pub fn get(&self, var: Var) -> Option<&Marginal> {
        self.index.get(&var).map(|&k| &self.entries[k])
    }
    /// The covariance of pose `i` (`x, y, θ`), when it was asked for.
    pub fn pose(&self, i: usize) -> Option<[[f64; 3]; 3]> {
        self.get(Var::Pose(i)).map(|m| m.covariance)
    }
    /// The covariance of landmark `j` (`x, y`), when it was asked for.
    pub fn landmark(&self, j: usize) -> Option<[[f64; 2]; 2]> {
        self.get(Var::Landmark(j)).map(Marginal::position)
    }
}

/// The marginal covariance of each variable in `which` at `values`, each factor's information scaled by its
/// robust weight in `weights` (a solve's final weights, [`super::Solution::weights`]; `None`: all 1). Errors: an invalid problem or estimate, a part of the map not
/// tied to the gauge ([`SolveError::Unanchored`], [`SolveError::FreeRotation`]), an unconstrained variable
/// ([`SolveError::Singular`], naming it), a non-finite information matrix or covariance
/// ([`SolveError::NonFinite`]), a variable the problem does not have ([`SolveError::LinearAlgebra`]).
pub fn marginals(
    problem: &Problem,
    values: &Values,
    which: &[Var],
    weights: Option<&[f64]>,
) -> Result<Marginals, SolveError> {
    let t0 = Instant::now();
    let (mut out, _, _) = marginals_keeping(problem, values, which, weights)?;
    out.seconds = t0.elapsed().as_secs_f64();
    Ok(out)
}

/// [`marginals`] without its timing, with the system and the factorization they came from.
pub(super) fn marginals_keeping(
    problem: &Problem,
    values: &Values,
    which: &[Var],
    weights: Option<&[f64]>,
) -> Result<(Marginals, LinearSystem, Cholesky), SolveError> {
    problem.validate_values(values)?;
    let exists = |v: &Var| match *v {
        Var::Pose(i) => i < problem.num_poses(),
        Var::Landmark(j) => j < problem.num_landmarks(),
        Var::Bias(k) => k < values.biases.len(),
    };
    if let Some(v) = which.iter().find(|v| !exists(v)) {
        return Err(SolveError::LinearAlgebra(format!(
            "no covariance for {v:?}: the problem has no such variable"
        )));
    }
    let (sys, chol) = factorize_at(problem, values, weights, true)?;
    let (symbolic, l) = chol.factor().expect("factorized");
    let factor = Supernodes::new(symbolic, l)?;
    let sigma = factor.selected_inverse()?;
    let inv = chol.factor_positions();
    let mut out = Marginals::default();
    for &var in which {
        let m = extract(&factor, &sigma, &inv, &sys.layout, var);
        if let Some(s) = m.covariance.iter().flatten().position(|c| !c.is_finite()) {
            let o = sys.layout.block(var).map_or(0, |b| sys.layout.offset[b]);
            return Err(non_finite("covariance", problem, &sys, o + s / 3));
        }
        out.index.entry(var).or_insert(out.entries.len());
        out.entries.push(m);
    }
    Ok((out, sys, chol))
}

/// `ln det Ω` at `values` over the free variables (`2 Σ ln Lᵢᵢ` of its Cholesky factor; weights as
/// [`marginals`]): the volume term of a restricted likelihood ([`super::vce`] compares noise estimates by
/// it). Errors as [`marginals`].
pub fn log_det_information(
    problem: &Problem,
    values: &Values,
    weights: Option<&[f64]>,
) -> Result<f64, SolveError> {
    problem.validate_values(values)?;
    let (sys, chol) = factorize_at(problem, values, weights, true)?;
    let (symbolic, l) = chol.factor().expect("factorized");
    let factor = Supernodes::new(symbolic, l)?;
    Ok((0..sys.layout.n)
        .map(|c| 2.0 * factor.at(l, c, c).ln())
        .sum())
}

/// `Ω` at `values` (each factor's information scaled by its weight in `weights`) over the free variables, with
/// the checks [`marginals`] documents, and its Cholesky factor. With `prune`, the factors of weight 0 are left
/// out of `Ω`'s pattern: they add nothing to its numbers, but a robust solve's rejected outliers are mostly
/// long false loop closures whose fill would multiply `L`'s size (M3500 with 976 of them: 3.6·10⁶ entries
/// instead of 1.9·10⁵).
fn factorize_at(
    problem: &Problem,
    values: &Values,
    weights: Option<&[f64]>,
    prune: bool,
) -> Result<(LinearSystem, Cholesky), SolveError> {
    let gauge = problem.gauge();
    let layout = Layout::new(problem, &gauge, true);
    if layout.n == 0 {
        return Err(SolveError::Empty);
    }
    let active = match weights {
        Some(w) if prune && w.contains(&0.0) => (0..problem.factors.len())
            .map(|k| w.get(k).is_none_or(|&x| x != 0.0))
            .collect(),
        _ => Vec::new(),
    };
    let mut sys = LinearSystem::for_cholesky(problem, layout, active)?;
    let scale = FactorWeights {
        gnc: weights.map(<[f64]>::to_vec).unwrap_or_default(),
        ..FactorWeights::default()
    };
    sys.linearize(problem, values, &RobustConfig::default(), &scale);
    if let Some(s) = sys.omega.diagonal().iter().position(|d| !d.is_finite()) {
        return Err(non_finite("information", problem, &sys, s));
    }
    // A variable with a singular diagonal block is named as such, before the connectivity checks.
    sys.check_diagonal_blocks(problem)
        .map_err(|e| checks::degenerate_sighting(problem, values, e))?;
    checks::check_anchored(problem, &gauge)?;
    checks::check_rotation_freedom(problem, &gauge)?;
    let mut chol = Cholesky::new(&sys.omega)?;
    chol.factorize(&sys.omega)
        .map_err(|s| sys.singular(problem, s))?;
    Ok((sys, chol))
}

/// For each factor, `H = J Σ Jᵀ` at `values`: the covariance of its predicted measurement, from the joint
/// marginal covariance `Σ` of the variables it touches (a held pose counts as known exactly). The blocks of
/// two variables that share a factor lie on `L`'s pattern, so the selected inverse has them all.
///
/// With the factor's information `W` (its noise `W⁻¹`), the least-squares residual has covariance
/// `W⁻¹ − H`, and `r = dim − tr(W H)` is the factor's *redundancy*: its share of the problem's degrees of
/// freedom (the `r` of all factors sum to `m − n`, observations minus unknowns). Variance component
/// estimation ([`super::vce`]) and the standardized residuals of `graphslam diagnose` read it. Errors as
/// [`marginals`].
pub fn predicted_covariances(
    problem: &Problem,
    values: &Values,
    weights: Option<&[f64]>,
) -> Result<Vec<[[f64; 3]; 3]>, SolveError> {
    let h = predicted(problem, values, weights, false)?;
    Ok(h.into_iter()
        .map(|h| h.expect("every factor kept"))
        .collect())
}

/// [`predicted_covariances`] of the factors of nonzero weight in `weights` (a robust solve's
/// [`super::Solution::weights`]), `None` for the others. The factors of weight 0 are left out of `Ω`'s
/// pattern: they add nothing to its numbers, so the `H` of the others is the same, but the fill of a robust
/// solve's rejected false loop closures is not paid (M3500 with half its loop closures false: 14 ms instead
/// of 0.36 s). Errors as [`marginals`].
pub fn predicted_covariances_of_kept(
    problem: &Problem,
    values: &Values,
    weights: &[f64],
) -> Result<Vec<Option<[[f64; 3]; 3]>>, SolveError> {
    predicted(problem, values, Some(weights), true)
}

/// `H` of each factor; with `prune`, `None` for those of weight 0, left out of `Ω`.
fn predicted(
    problem: &Problem,
    values: &Values,
    weights: Option<&[f64]>,
    prune: bool,
) -> Result<Vec<Option<[[f64; 3]; 3]>>, SolveError> {
    problem.validate_values(values)?;
    let (sys, chol) = factorize_at(problem, values, weights, prune)?;
    predicted_from(problem, values, &sys, &chol)
}

/// [`predicted_covariances_of_kept`] of the factors in `sys`'s pattern from a solve's own factor: the
/// Cholesky the run ended on ([`LinearSystem::answer_factor`], which this takes), where there is one;
/// `None` otherwise. No analysis, linearization or factorization is made.
pub fn predicted_covariances_from_answer(
    sys: &mut LinearSystem,
    problem: &Problem,
    values: &Values,
) -> Option<Result<Predicted, SolveError>> {
    let chol = sys.answer_factor.take()?;
    chol.factor()?;
    let checked = problem.validate_values(values).map_err(SolveError::from);
    Some(checked.and_then(|()| predicted_from(problem, values, sys, &chol)))
}

/// `H` of each factor in `sys`'s pattern from `chol`, its factorization.
fn predicted_from(
    problem: &Problem,
    values: &Values,
    sys: &LinearSystem,
    chol: &Cholesky,
) -> Result<Vec<Option<[[f64; 3]; 3]>>, SolveError> {
    let (symbolic, l) = chol.factor().expect("factorized");
    let factor = Supernodes::new(symbolic, l)?;
    let sigma = factor.selected_inverse()?;
    let inv = chol.factor_positions();
    let layout = &sys.layout;
    let mut out = vec![None; problem.factors.len()];
    // Factors in the order of their first variable's column in `L`: the blocks of Σ they read then lie
    // close together (on a large factor, reading them in file order costs a cache miss per block).
    let first_column = |f: &Factor| {
        f.vars()
            .into_iter()
            .filter_map(|v| layout.block(v).map(|b| inv[layout.offset[b]]))
            .min()
            .unwrap_or(0)
    };
    let mut order: Vec<(usize, usize)> = problem
        .factors
        .iter()
        .enumerate()
        .map(|(k, f)| (first_column(f), k))
        .collect();
    order.sort_unstable();
    for (_, k) in order {
        if !sys.is_active(k) {
            continue;
        }
        let sigma_block = |ba: usize, bb: usize, da: usize, db: usize| {
            let (oa, ob) = (layout.offset[ba], layout.offset[bb]);
            factor.block(&sigma, &inv[oa..oa + da], &inv[ob..ob + db])
        };
        let h = factor_h(problem, values, layout, k, sigma_block)?;
        out[k] = Some(h);
    }
    Ok(out)
}

/// `H = J Σ Jᵀ` of factor `k` at `values`, from `sigma(a, b, d_a, d_b)`: the block of `Σ` between the
/// layout's blocks `a` and `b` (rows of `a`). Errors: `H` is not finite.
fn factor_h(
    problem: &Problem,
    values: &Values,
    layout: &Layout,
    k: usize,
    sigma: impl Fn(usize, usize, usize, usize) -> [[f64; 3]; 3],
) -> Result<[[f64; 3]; 3], SolveError> {
    let lin = problem.factors[k].linearize(values);
    // Σ of the factor's free variables, one block pair a ≤ b at a time: H += J_a Σ_ab J_bᵀ (+ its transpose).
    let mut h = [[0.0; 3]; 3];
    for a in 0..lin.nvars {
        let Some(ba) = layout.block(lin.vars[a]) else {
            continue;
        };
        for b in a..lin.nvars {
            let Some(bb) = layout.block(lin.vars[b]) else {
                continue;
            };
            let (da, db) = (lin.vars[a].dim(), lin.vars[b].dim());
            let s = sigma(ba, bb, da, db);
            let (ja, jb) = (&lin.jac[a], &lin.jac[b]);
            // J_a Σ_ab J_bᵀ, and for b ≠ a its transpose J_b Σ_ba J_aᵀ.
            for r in 0..lin.dim {
                for c in 0..lin.dim {
                    let mut v = 0.0;
                    for i in 0..da {
                        for j in 0..db {
                            v += ja[r][i] * s[i][j] * jb[c][j];
                        }
                    }
                    h[r][c] += v;
                    if b != a {
                        h[c][r] += v;
                    }
                }
            }
        }
    }
    if h.iter().flatten().any(|v| !v.is_finite()) {
        return Err(SolveError::NonFinite {
            quantity: "predicted covariance".into(),
            place: problem.describe_factor(k),
            when: "at the estimate".into(),
        });
    }
    Ok(h)
}

/// Each factor's `H`, where computed.
pub type Predicted = Vec<Option<[[f64; 3]; 3]>>;

/// [`predicted_covariances_of_kept`] for the factors in `which`, in a solve's own system `sys`, factorized
/// in place ([`super::in_place`]): linearized again at `values` with `weights` and factorized in its
/// pattern, so that no new analysis is made, or, where the run ended on the factor of its final weights
/// ([`LinearSystem::factor_at_answer`], which this takes), that factor as it is; the selected inverse is
/// taken in the same storage. The
/// pattern holds the factors the solve last kept (pruned ones weigh next to nothing): a factor outside it
/// gets `None`. `None` in all when `sys` is not stored for the in-place factorization, or `Ω` is not
/// positive definite there (the caller then takes [`predicted_covariances_of_kept`], whose errors name the
/// cause). `sys` holds the factor afterwards.
pub fn predicted_covariances_in(
    sys: &mut LinearSystem,
    problem: &Problem,
    values: &Values,
    weights: &[f64],
    which: &[usize],
) -> Option<Result<Predicted, SolveError>> {
    if !sys.omega.factorizes_in_place() || problem.validate_values(values).is_err() {
        return None;
    }
    let scale = FactorWeights {
        gnc: weights.to_vec(),
        ..FactorWeights::default()
    };
    if !std::mem::take(&mut sys.factor_at_answer) {
        sys.linearize(problem, values, &RobustConfig::default(), &scale);
        if sys.omega.diagonal().iter().any(|d| !d.is_finite()) {
            return None;
        }
        sys.omega.factorize_in_place().ok()?;
    }
    let sigma = sys.omega.selected_inverse()?;
    let (omega, layout) = (&sys.omega, &sys.layout);
    let sigma_block = |ba: usize, bb: usize, _: usize, _: usize| {
        omega.block_in(
            &sigma,
            omega
                .pair(ba, bb)
                .expect("a factor's blocks are a pair of L"),
        )
    };
    let mut out = vec![None; problem.factors.len()];
    for &k in which {
        if !sys.is_active(k) {
            continue;
        }
        match factor_h(problem, values, layout, k, sigma_block) {
            Ok(h) => out[k] = Some(h),
            Err(e) => return Some(Err(e)),
        }
    }
    Some(Ok(out))
}

pub(super) fn non_finite(
    quantity: &str,
    problem: &Problem,
    sys: &LinearSystem,
    scalar: usize,
) -> SolveError {
    SolveError::NonFinite {
        quantity: quantity.into(),
        place: problem.describe(sys.layout.variable_of_scalar(scalar).0),
        when: "at the estimate".into(),
    }
}

/// For each unknown in the layout's numbering, its index in the factor's (permuted) numbering.
#[cfg(test)]
fn permutation_inverse(symbolic: &SymbolicCholesky<u32>, n: usize) -> Vec<usize> {
    match symbolic.perm() {
        Some(p) => p.arrays().1.iter().map(|&i| i as usize).collect(),
        None => (0..n).collect(),
    }
}

/// `var`'s block of `Σ`, read from the selected inverse (zero for a held pose).
fn extract(f: &Supernodes, sigma: &[f64], inv: &[usize], layout: &Layout, var: Var) -> Marginal {
    let mut covariance = [[0.0; 3]; 3];
    let block = layout.block(var);
    if let Some(b) = block {
        let o = layout.offset[b];
        let p = &inv[o..o + var.dim()];
        covariance = f.block(sigma, p, p);
    }
    Marginal {
        var,
        held: block.is_none(),
        covariance,
    }
}

#[cfg(test)]
mod tests {
    use super::supernodes::DENSE_WIDTH;
    use super::*;
    use dyn_stack::{MemBuffer, MemStack};
    use faer::Par;
    use faer::sparse::linalg::SupernodalThreshold;
    use faer::sparse::linalg::cholesky::SymbolicCholeskyRaw;
    use faer::sparse::linalg::cholesky::{
        CholeskySymbolicParams, SymmetricOrdering, factorize_symbolic_cholesky,
    };
    use faer::sparse::{SparseColMat, Triplet};
    use faer::{Mat, Side, prelude::Solve};
    use std::path::Path;

    /// A sparse SPD matrix with a chain, a few long-range links and dense clumps (so AMD makes supernodes of
    /// several columns), as its lower triangle and as a dense copy.
    fn spd(n: usize) -> (SparseColMat<u32, f64>, Mat<f64>) {
        let mut dense = Mat::<f64>::zeros(n, n);
        let mut link = |i: usize, j: usize, v: f64| {
            dense[(i, j)] += v;
            dense[(j, i)] += v;
        };
        for i in 1..n {
            link(i, i - 1, -1.0 + 0.01 * i as f64);
            if i % 7 == 0 {
                link(i, (i * 5) % i.max(1), 0.3);
            }
            if i % 11 < 3 && i >= 3 {
                link(i, i - 2, 0.2);
                link(i, i - 3, -0.15);
            }
        }
        for i in 0..n {
            let off: f64 = (0..n)
                .filter(|&j| j != i)
                .map(|j| dense[(i, j)].abs())
                .sum();
            dense[(i, i)] = off + 0.5 + (i % 5) as f64;
        }
        (lower_triangle(&dense), dense)
    }

    /// A pose-graph-like SPD matrix of `poses` 3 × 3 blocks: a chain, `links` random loop closures and one
    /// dense clique of six poses (a wide supernode), with random couplings (seeded).
    fn pose_spd(poses: usize, links: usize, seed: u64) -> (SparseColMat<u32, f64>, Mat<f64>) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let n = 3 * poses;
        let mut dense = Mat::<f64>::zeros(n, n);
        let couple =
            |dense: &mut Mat<f64>, rng: &mut rand_chacha::ChaCha8Rng, a: usize, b: usize| {
                for i in 0..3 {
                    for j in 0..3 {
                        let v: f64 = rng.random_range(-1.0..1.0);
                        dense[(3 * a + i, 3 * b + j)] += v;
                        dense[(3 * b + j, 3 * a + i)] += v;
                    }
                }
            };
        for a in 1..poses {
            couple(&mut dense, &mut rng, a, a - 1);
        }
        for _ in 0..links {
            let (a, b) = (rng.random_range(0..poses), rng.random_range(0..poses));
            if a != b {
                couple(&mut dense, &mut rng, a, b);
            }
        }
        let clique: Vec<usize> = (0..6).map(|k| (k * 7 + 3) % poses).collect();
        for (x, &a) in clique.iter().enumerate() {
            for &b in &clique[..x] {
                couple(&mut dense, &mut rng, a, b);
            }
        }
        for i in 0..n {
            let off: f64 = (0..n)
                .filter(|&j| j != i)
                .map(|j| dense[(i, j)].abs())
                .sum();
            dense[(i, i)] = off + rng.random_range(0.1..2.0);
        }
        (lower_triangle(&dense), dense)
    }

    fn lower_triangle(dense: &Mat<f64>) -> SparseColMat<u32, f64> {
        let n = dense.nrows();
        let mut triplets = Vec::new();
        for j in 0..n {
            for i in j..n {
                if dense[(i, j)] != 0.0 {
                    triplets.push(Triplet::new(i as u32, j as u32, dense[(i, j)]));
                }
            }
        }
        SparseColMat::try_new_from_triplets(n, n, &triplets).unwrap()
    }

    /// The selected inverse of `a` through faer's factor with `threshold`; checks every entry on `L`'s
    /// pattern, read one by one and by 3 × 3 blocks, against the dense inverse of `dense` (within 1e-12 of
    /// the larger diagonal) and returns whether the factor was supernodal and its supernodes' widths.
    fn check_against_dense(
        a: &SparseColMat<u32, f64>,
        dense: &Mat<f64>,
        threshold: SupernodalThreshold,
    ) -> (bool, Vec<usize>) {
        let n = dense.nrows();
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: threshold,
            ..Default::default()
        };
        let symbolic =
            factorize_symbolic_cholesky(a.symbolic(), Side::Lower, SymmetricOrdering::Amd, params)
                .unwrap();
        let mut l = vec![0.0; symbolic.len_val()];
        let req = symbolic.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default());
        let mut buf = MemBuffer::new(req);
        symbolic
            .factorize_numeric_llt::<f64>(
                &mut l,
                a.as_ref(),
                Side::Lower,
                Default::default(),
                Par::Seq,
                MemStack::new(&mut buf),
                Default::default(),
            )
            .unwrap();
        let f = Supernodes::new(&symbolic, &l).unwrap();
        let sigma = f.selected_inverse().unwrap();
        let want = dense
            .llt(Side::Lower)
            .unwrap()
            .solve(Mat::<f64>::identity(n, n));
        let inv = permutation_inverse(&symbolic, n);
        let tol = |p: usize, q: usize| 1e-12 * want[(p, p)].abs().max(want[(q, q)].abs());
        let mut on_pattern = 0;
        for p in 0..n {
            for q in 0..=p {
                let (r, c) = (inv[p].max(inv[q]), inv[p].min(inv[q]));
                if let Some(k) = f.position(r, c) {
                    let err = (sigma[k] - want[(p, q)]).abs();
                    assert!(err <= tol(p, q), "({p},{q}) {} {}", sigma[k], want[(p, q)]);
                    on_pattern += 1;
                }
            }
            // Every diagonal entry is on the pattern.
            assert!(f.position(inv[p], inv[p]).is_some());
        }
        assert!(on_pattern > 2 * n, "{on_pattern}");
        // Blocks of three consecutive unknowns read as `predicted_covariances` and `marginals` read them.
        for a in 0..n / 3 {
            for b in 0..n / 3 {
                let (pa, pb) = (&inv[3 * a..3 * a + 3], &inv[3 * b..3 * b + 3]);
                let got = f.block(&sigma, pa, pb);
                for i in 0..3 {
                    for j in 0..3 {
                        let (r, c) = (pa[i].max(pb[j]), pa[i].min(pb[j]));
                        assert_eq!(got[i][j], f.at(&sigma, r, c), "block ({a},{b})");
                    }
                }
            }
        }
        let supernodal = matches!(symbolic.raw(), SymbolicCholeskyRaw::Supernodal(_));
        let widths = (0..f.rows.len()).map(|s| f.width(s)).collect();
        (supernodal, widths)
    }

    #[test]
    fn takahashi_matches_dense_inverse_on_the_supernodal_factor() {
        let (a, dense) = spd(80);
        let (supernodal, widths) =
            check_against_dense(&a, &dense, SupernodalThreshold::FORCE_SUPERNODAL);
        assert!(supernodal);
        assert!(widths.len() < 80, "some supernode has several columns");
    }

    #[test]
    fn takahashi_matches_dense_inverse_on_the_simplicial_factor() {
        let (a, dense) = spd(80);
        assert!(!check_against_dense(&a, &dense, SupernodalThreshold::FORCE_SIMPLICIAL).0);
    }

    /// Pose-graph-like systems: narrow supernodes (the loops) and wide ones (faer's dense kernels) in
    /// faer's supernodal factor, runs of simplicial columns read as supernodes in its simplicial one.
    #[test]
    fn takahashi_matches_dense_inverse_on_pose_graphs() {
        let (mut narrow, mut wide, mut runs) = (false, false, false);
        for seed in 0..4 {
            let (a, dense) = pose_spd(40 + 10 * seed as usize, 12, seed);
            let (supernodal, widths) =
                check_against_dense(&a, &dense, SupernodalThreshold::FORCE_SUPERNODAL);
            assert!(supernodal);
            narrow |= widths.iter().any(|&w| (2..DENSE_WIDTH).contains(&w));
            wide |= widths.iter().any(|&w| w >= DENSE_WIDTH);
            let (supernodal, widths) =
                check_against_dense(&a, &dense, SupernodalThreshold::FORCE_SIMPLICIAL);
            assert!(!supernodal);
            runs |= widths.iter().any(|&w| w >= 3);
        }
        assert!(narrow && wide && runs, "{narrow} {wide} {runs}");
    }

    #[test]
    fn table_format_by_extension() {
        assert_eq!(
            TableFormat::from_path(Path::new("a/b.JSON")),
            Some(TableFormat::Json)
        );
        assert_eq!(
            TableFormat::from_path(Path::new("b.csv")),
            Some(TableFormat::Csv)
        );
        assert_eq!(TableFormat::from_path(Path::new("b.txt")), None);
        assert_eq!(TableFormat::from_path(Path::new("b")), None);
    }
}
