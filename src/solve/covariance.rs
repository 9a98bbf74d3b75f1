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
use faer::linalg::matmul::matmul;
use faer::linalg::triangular_inverse::invert_lower_triangular;
use faer::sparse::linalg::cholesky::{SymbolicCholesky, SymbolicCholeskyRaw};
use faer::{Accum, MatMut, MatRef, Par};
use serde::Serialize;
use std::collections::HashMap;
use std::io::{self, Write};
use std::path::Path;
use std::time::Instant;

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
    out.seconds = t0.elapsed().as_secs_f64();
    Ok(out)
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
/// pattern, so that no new analysis is made; the selected inverse is taken in the same storage. The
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
    sys.linearize(problem, values, &RobustConfig::default(), &scale);
    if sys.omega.diagonal().iter().any(|d| !d.is_finite()) {
        return None;
    }
    sys.omega.factorize_in_place().ok()?;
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

fn non_finite(quantity: &str, problem: &Problem, sys: &LinearSystem, scalar: usize) -> SolveError {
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

/// `L` as supernodes: supernode `s` holds columns `begin[s]..begin[s + 1]` with the rows of its diagonal
/// block, then the rows `rows[s]` below it. Column `c` of supernode `s` holds the entry of the `i`-th of
/// those rows (counted from the supernode's first column, `i ≥ c − begin[s]`) at `l[base[c] + i]`: faer's
/// supernodal factor stores each supernode as one column-major block, its simplicial factor each column
/// from its diagonal down, and a run of simplicial columns each of which has the next one's rows (one
/// pose's three unknowns, typically) is read as one supernode, so one blocked routine serves both.
struct Supernodes<'a> {
    begin: Vec<usize>,
    rows: Vec<&'a [u32]>,
    base: Vec<usize>,
    l: &'a [f64],
    /// The supernode of each column.
    of_column: Vec<usize>,
}

fn broken(what: &str) -> SolveError {
    SolveError::LinearAlgebra(format!(
        "the Cholesky factor does not have the expected layout: {what}"
    ))
}

/// Supernodes at least this wide take `Σ_RR · Y` as a dense product (faer's matmul on a gathered `Σ_RR`);
/// narrower ones walk `Σ_RR`'s lower triangle in place, which for one to a few columns costs less than
/// gathering it.
const DENSE_WIDTH: usize = 8;

/// Buffers of the recurrence, sized by the largest supernode and reused by all. Narrow supernodes keep
/// `Y` and `Σ_RJ` row-major (a row of `nc` together), wide ones column-major (faer's dense kernels).
#[derive(Default)]
struct Work {
    /// `Y = L_RJ L_JJ⁻¹`, row-major `nr × nc`.
    y: Vec<f64>,
    /// `Σ_RJ`, row-major `nr × nc`.
    s_rj: Vec<f64>,
    /// `L_JJ⁻¹`, row-major `nc × nc` (lower triangle).
    l_inv: Vec<f64>,
    /// Where each row of `R` lies in the columns of the supernode that holds `Σ_RR`'s current column.
    rel: Vec<usize>,
    /// `Σ_RR`, column-major `nr × nr`, for wide supernodes.
    s_rr: Vec<f64>,
    /// A wide supernode's `L` block, column-major `(nc + nr) × nc`.
    block: Vec<f64>,
    /// A wide supernode's `Σ_JJ`, column-major.
    s_jj: Vec<f64>,
}

impl<'a> Supernodes<'a> {
    fn new(symbolic: &'a SymbolicCholesky<u32>, l: &'a [f64]) -> Result<Self, SolveError> {
        let (begin, rows, base) = match symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => {
                let (cp, ri) = (s.col_ptr(), s.row_idx());
                let n = s.ncols();
                let col = |j: usize| &ri[cp[j] as usize..cp[j + 1] as usize];
                for j in 0..n {
                    if col(j).first() != Some(&(j as u32)) {
                        return Err(broken("a simplicial column does not start at its diagonal"));
                    }
                }
                // Column j + 1 joins column j's supernode when column j's rows are j and column j + 1's.
                let joins = |j: usize| col(j)[1..] == *col(j + 1);
                let (mut begin, mut rows, mut base) = (vec![0], Vec::new(), Vec::with_capacity(n));
                for j in 0..n {
                    let start = *begin.last().expect("a first supernode");
                    base.push(cp[j] as usize - (j - start));
                    if j + 1 == n || !joins(j) {
                        rows.push(&col(j)[1..]);
                        begin.push(j + 1);
                    }
                }
                (begin, rows, base)
            }
            SymbolicCholeskyRaw::Supernodal(s) => {
                let ns = s.n_supernodes();
                let mut begin: Vec<usize> =
                    s.supernode_begin().iter().map(|&b| b as usize).collect();
                begin.push(s.ncols());
                let rows: Vec<&[u32]> = (0..ns).map(|k| s.supernode(k).pattern()).collect();
                let val = s.col_ptr_for_val();
                let mut base = Vec::with_capacity(s.ncols());
                for k in 0..ns {
                    let (w, h) = (
                        begin[k + 1] - begin[k],
                        begin[k + 1] - begin[k] + rows[k].len(),
                    );
                    if val[k + 1] as usize - val[k] as usize != w * h {
                        return Err(broken("value block size"));
                    }
                    base.extend((0..w).map(|c| val[k] as usize + c * h));
                }
                (begin, rows, base)
            }
        };
        let f = Supernodes {
            of_column: (0..begin.len() - 1)
                .flat_map(|s| std::iter::repeat_n(s, begin[s + 1] - begin[s]))
                .collect(),
            begin,
            rows,
            base,
            l,
        };
        f.check()?;
        Ok(f)
    }

    /// The layout the recurrence relies on: rows strictly increasing below each diagonal block, and every
    /// column's values inside `L`'s.
    fn check(&self) -> Result<(), SolveError> {
        let n = self.of_column.len();
        if self.base.len() != n {
            return Err(broken("column count"));
        }
        for s in 0..self.rows.len() {
            let (end, rows) = (self.begin[s + 1], self.rows[s]);
            let sorted = rows.windows(2).all(|w| w[0] < w[1]);
            if !sorted
                || rows.first().is_some_and(|&r| (r as usize) < end)
                || rows.last().is_some_and(|&r| r as usize >= n)
            {
                return Err(broken("rows out of order"));
            }
            if self.base[end - 1] + self.height(s) > self.l.len() {
                return Err(broken("value block size"));
            }
        }
        Ok(())
    }

    fn width(&self, s: usize) -> usize {
        self.begin[s + 1] - self.begin[s]
    }

    fn height(&self, s: usize) -> usize {
        self.width(s) + self.rows[s].len()
    }

    /// Where entry `(r, c)`, `r ≥ c`, of the factor's pattern is stored; `None` when it is not on it.
    fn position(&self, r: usize, c: usize) -> Option<usize> {
        let s = self.of_column[c];
        let (start, end) = (self.begin[s], self.begin[s + 1]);
        let i = if r < end {
            r - start
        } else {
            self.width(s) + self.rows[s].binary_search(&(r as u32)).ok()?
        };
        Some(self.base[c] + i)
    }

    /// `Σ(r, c)`, `r ≥ c`, from the selected inverse (0 off the pattern, where it was not computed).
    fn at(&self, sigma: &[f64], r: usize, c: usize) -> f64 {
        self.position(r, c).map_or(0.0, |p| sigma[p])
    }

    /// `Σ(p_i, q_j)` for the unknowns `p` and `q` (at most 3 each, factor numbering), from the selected
    /// inverse (0 off the pattern). The columns of one variable mostly share a supernode, whose columns have
    /// the same rows, so each row is searched for once per supernode.
    fn block(&self, sigma: &[f64], p: &[usize], q: &[usize]) -> [[f64; 3]; 3] {
        let mut out = [[0.0; 3]; 3];
        // (supernode, row, index in the supernode's rows or NONE) of the rows found so far.
        let mut found = [(usize::MAX, 0u32, 0usize); 9];
        let mut n_found = 0;
        for (i, &pi) in p.iter().enumerate() {
            for (j, &qj) in q.iter().enumerate() {
                let (r, c) = (pi.max(qj), pi.min(qj));
                let s = self.of_column[c];
                let (start, end) = (self.begin[s], self.begin[s + 1]);
                let k = if r < end {
                    r - start
                } else {
                    let r32 = r as u32;
                    let k = match found[..n_found]
                        .iter()
                        .find(|&&(fs, fr, _)| fs == s && fr == r32)
                    {
                        Some(&(_, _, k)) => k,
                        None => {
                            let k = self.rows[s]
                                .binary_search(&r32)
                                .map_or(usize::MAX, |k| self.width(s) + k);
                            found[n_found] = (s, r32, k);
                            n_found += 1;
                            k
                        }
                    };
                    if k == usize::MAX {
                        continue;
                    }
                    k
                };
                out[i][j] = sigma[self.base[c] + k];
            }
        }
        out
    }

    /// `Σ = (LLᵀ)⁻¹` on `L`'s pattern, in `L`'s value layout: Takahashi's recurrence by supernodes, last first.
    fn selected_inverse(&self) -> Result<Vec<f64>, SolveError> {
        let mut sigma = vec![0.0; self.l.len()];
        let mut work = Work::default();
        for s in (0..self.rows.len()).rev() {
            self.invert_supernode(s, &mut sigma, &mut work)?;
        }
        Ok(sigma)
    }

    /// `Σ_JJ` and `Σ_RJ` of supernode `s`, from its `L` block and the `Σ_RR` of the supernodes after it.
    fn invert_supernode(
        &self,
        s: usize,
        sigma: &mut [f64],
        w: &mut Work,
    ) -> Result<(), SolveError> {
        // Constant widths get their own copy of the loops (`inline(always)`), so their short inner loops
        // are unrolled.
        match self.width(s) {
            nc if nc >= DENSE_WIDTH => self.invert_dense(s, sigma, w),
            1 => self.invert_width(s, 1, sigma, w),
            2 => self.invert_width(s, 2, sigma, w),
            3 => self.invert_width(s, 3, sigma, w),
            nc => self.invert_width(s, nc, sigma, w),
        }
    }

    #[inline(always)]
    fn invert_width(
        &self,
        s: usize,
        nc: usize,
        sigma: &mut [f64],
        w: &mut Work,
    ) -> Result<(), SolveError> {
        let start = self.begin[s];
        let nr = self.rows[s].len();
        let l = self.l;
        let base = &self.base[start..start + nc];
        // L(i, k) for rows i ≥ k of the supernode (diagonal block first).
        let lv = |i: usize, k: usize| l[base[k] + i];
        // L_JJ⁻¹ (lower triangular), row by row: X L = I, X[i][k] = (δ_ik − Σ_{k<m≤i} X[i][m] L(m, k)) / L(k, k).
        w.l_inv.clear();
        w.l_inv.resize(nc * nc, 0.0);
        for i in 0..nc {
            let row = &mut w.l_inv[i * nc..(i + 1) * nc];
            for k in (0..=i).rev() {
                let mut v = if i == k { 1.0 } else { 0.0 };
                for m in k + 1..=i {
                    v -= row[m] * lv(m, k);
                }
                row[k] = v / lv(k, k);
            }
        }
        // Y = L_RJ L_JJ⁻¹, row by row: Y L_JJ = L_RJ solved from the last column.
        w.y.clear();
        w.y.resize(nr * nc, 0.0);
        for a in 0..nr {
            let row = &mut w.y[a * nc..(a + 1) * nc];
            for k in (0..nc).rev() {
                let mut v = lv(nc + a, k);
                for m in k + 1..nc {
                    v -= row[m] * lv(m, k);
                }
                row[k] = v / lv(k, k);
            }
        }
        // Σ_RJ = −Σ_RR Y.
        w.s_rj.clear();
        w.s_rj.resize(nr * nc, 0.0);
        self.walk(s, nc, sigma, w)?;
        // Σ_JJ = L_JJ⁻ᵀ L_JJ⁻¹ − Σ_RJᵀ Y, its lower triangle, and Σ_RJ into the supernode's columns.
        for k in 0..nc {
            let col = &mut sigma[base[k]..base[k] + nc + nr];
            for i in k..nc {
                let mut v = 0.0;
                for m in i..nc {
                    v += w.l_inv[m * nc + i] * w.l_inv[m * nc + k];
                }
                for a in 0..nr {
                    v -= w.s_rj[a * nc + i] * w.y[a * nc + k];
                }
                col[i] = v;
            }
            for a in 0..nr {
                col[nc + a] = w.s_rj[a * nc + k];
            }
        }
        Ok(())
    }

    /// [`Supernodes::invert_width`] for a wide supernode, by faer's dense kernels on copies of its blocks.
    fn invert_dense(&self, s: usize, sigma: &mut [f64], w: &mut Work) -> Result<(), SolveError> {
        let (start, nc, nr) = (self.begin[s], self.width(s), self.rows[s].len());
        let h = nc + nr;
        let base = &self.base[start..start + nc];
        // The supernode's lower part, column-major `h × nc` (a simplicial run's columns are not evenly spaced).
        w.block.clear();
        w.block.resize(h * nc, 0.0);
        for k in 0..nc {
            w.block[k * h + k..(k + 1) * h].copy_from_slice(&self.l[base[k] + k..base[k] + h]);
        }
        let block = MatRef::from_column_major_slice(&w.block, h, nc);
        let (l_jj, l_rj) = (
            block.submatrix(0, 0, nc, nc),
            block.submatrix(nc, 0, nr, nc),
        );
        w.l_inv.clear();
        w.l_inv.resize(nc * nc, 0.0);
        let mut l_inv = MatMut::from_column_major_slice_mut(&mut w.l_inv, nc, nc);
        invert_lower_triangular(l_inv.as_mut(), l_jj, Par::Seq);
        w.y.clear();
        w.y.resize(nr * nc, 0.0);
        let mut y = MatMut::from_column_major_slice_mut(&mut w.y, nr, nc);
        matmul(
            y.as_mut(),
            Accum::Replace,
            l_rj,
            l_inv.as_ref(),
            1.0,
            Par::Seq,
        );
        self.gather(s, sigma, w)?;
        let s_rr = MatRef::from_column_major_slice(&w.s_rr, nr, nr);
        let y = MatRef::from_column_major_slice(&w.y, nr, nc);
        w.s_rj.clear();
        w.s_rj.resize(nr * nc, 0.0);
        let mut s_rj = MatMut::from_column_major_slice_mut(&mut w.s_rj, nr, nc);
        matmul(s_rj.as_mut(), Accum::Replace, s_rr, y, -1.0, Par::Seq);
        w.s_jj.clear();
        w.s_jj.resize(nc * nc, 0.0);
        let l_inv = MatRef::from_column_major_slice(&w.l_inv, nc, nc);
        let mut s_jj = MatMut::from_column_major_slice_mut(&mut w.s_jj, nc, nc);
        matmul(
            s_jj.as_mut(),
            Accum::Replace,
            l_inv.transpose(),
            l_inv,
            1.0,
            Par::Seq,
        );
        matmul(
            s_jj.as_mut(),
            Accum::Add,
            s_rj.as_ref().transpose(),
            y,
            -1.0,
            Par::Seq,
        );
        for k in 0..nc {
            let col = &mut sigma[base[k]..base[k] + h];
            col[k..nc].copy_from_slice(&w.s_jj[k * nc + k..(k + 1) * nc]);
            col[nc..].copy_from_slice(&w.s_rj[k * nr..(k + 1) * nr]);
        }
        Ok(())
    }

    /// For each group of rows of `R` (the rows below supernode `s`) that are columns of one supernode
    /// `t`: `f(t, b0, b1)` with `R[b0..b1]` those columns, after `w.rel[a]` for `a ≥ b0` is set to where
    /// row `R[a]` lies in `t`'s columns. `t` holds every row of `R` below `R[b0]`, in order (they form a
    /// clique of the filled graph), so one merge walk per group finds them.
    #[inline(always)]
    fn for_groups(
        &self,
        s: usize,
        w: &mut Work,
        mut f: impl FnMut(usize, usize, usize, &[usize]),
    ) -> Result<(), SolveError> {
        let rows = self.rows[s];
        let nr = rows.len();
        w.rel.clear();
        w.rel.resize(nr, 0);
        let mut b0 = 0;
        while b0 < nr {
            let t = self.of_column[rows[b0] as usize];
            let (start, end, below) = (self.begin[t], self.begin[t + 1], self.rows[t]);
            let b1 = b0 + rows[b0..].partition_point(|&r| (r as usize) < end);
            for a in b0..b1 {
                w.rel[a] = rows[a] as usize - start;
            }
            if b1 < nr {
                let mut q = below.partition_point(|&x| x < rows[b1]);
                for a in b1..nr {
                    while q < below.len() && below[q] < rows[a] {
                        q += 1;
                    }
                    if below.get(q) != Some(&rows[a]) {
                        return Err(broken("a row of the filled graph is missing"));
                    }
                    w.rel[a] = self.width(t) + q;
                }
            }
            f(t, b0, b1, &w.rel);
            b0 = b1;
        }
        Ok(())
    }

    /// `Σ_RJ −= Σ_RR Y` reading `Σ_RR`'s lower triangle where it is stored: entry `(a, b)`, `a ≥ b`, is used
    /// for row `a` and, mirrored, for row `b`.
    #[inline(always)]
    fn walk(&self, s: usize, nc: usize, sigma: &[f64], w: &mut Work) -> Result<(), SolveError> {
        let rows = self.rows[s];
        let nr = rows.len();
        let (y, mut s_rj) = (std::mem::take(&mut w.y), std::mem::take(&mut w.s_rj));
        let res = self.for_groups(s, w, |_, b0, b1, rel| {
            for b in b0..b1 {
                let col = &sigma[self.base[rows[b] as usize]..];
                let yb: &[f64] = &y[b * nc..(b + 1) * nc];
                let mut acc = [0.0; DENSE_WIDTH];
                let v = col[rel[b]];
                for k in 0..nc {
                    acc[k] = v * yb[k];
                }
                for a in b + 1..nr {
                    let v = col[rel[a]];
                    let (ya, sa) = (&y[a * nc..(a + 1) * nc], &mut s_rj[a * nc..(a + 1) * nc]);
                    for k in 0..nc {
                        sa[k] -= v * yb[k];
                        acc[k] += v * ya[k];
                    }
                }
                for k in 0..nc {
                    s_rj[b * nc + k] -= acc[k];
                }
            }
        });
        (w.y, w.s_rj) = (y, s_rj);
        res
    }

    /// `Σ_RR`, dense and symmetric, into `w.s_rr`, from the supernodes that hold it (those after `s`).
    fn gather(&self, s: usize, sigma: &[f64], w: &mut Work) -> Result<(), SolveError> {
        let rows = self.rows[s];
        let nr = rows.len();
        let mut m = std::mem::take(&mut w.s_rr);
        m.clear();
        m.resize(nr * nr, 0.0);
        let res = self.for_groups(s, w, |_, b0, b1, rel| {
            for b in b0..b1 {
                let col = &sigma[self.base[rows[b] as usize]..];
                for a in b..nr {
                    let v = col[rel[a]];
                    m[b * nr + a] = v;
                    m[a * nr + b] = v;
                }
            }
        });
        w.s_rr = m;
        res
    }
}

/// The file formats of [`write_marginals`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TableFormat {
    /// One JSON object: the data set's name, the order of the upper-triangle terms, and one entry per variable.
    Json,
    /// One row per variable: `kind,id,held` then the upper triangle `xx,xy,xtheta,yy,ytheta,thetatheta` (blank past the dimension).
    Csv,
}

impl TableFormat {
    /// By extension: `.json` or `.csv` (any case); `None` otherwise.
    pub fn from_path(path: &Path) -> Option<Self> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "json" => Some(Self::Json),
            "csv" => Some(Self::Csv),
            _ => None,
        }
    }
}

#[derive(Serialize)]
struct JsonEntry<'a> {
    kind: &'a str,
    id: i64,
    held: bool,
    covariance: Vec<f64>,
}

#[derive(Serialize)]
struct Terms {
    pose: [&'static str; 6],
    landmark: [&'static str; 3],
}

#[derive(Serialize)]
struct JsonTable<'a> {
    dataset: &'a str,
    /// The order of each kind's upper triangle.
    upper_triangle: Terms,
    variables: Vec<JsonEntry<'a>>,
}

const POSE_TERMS: [&str; 6] = ["xx", "xy", "xtheta", "yy", "ytheta", "thetatheta"];
const LANDMARK_TERMS: [&str; 3] = ["xx", "xy", "yy"];

/// Kind name and file id of a pose or landmark (biases are not written).
fn kind_and_id(problem: &Problem, var: Var) -> Option<(&'static str, i64)> {
    match var {
        Var::Pose(i) => Some(("pose", problem.pose_ids.get(i).copied().unwrap_or(i as i64))),
        Var::Landmark(j) => Some((
            "landmark",
            problem.landmark_ids.get(j).copied().unwrap_or(j as i64),
        )),
        Var::Bias(_) => None,
    }
}

/// Write each pose's and landmark's file id, kind, whether it is held, and the upper triangle of its
/// covariance to `w`: JSON (one object, `variables` in order) or CSV (`kind,id,held,xx,xy,xtheta,yy,ytheta,
/// thetatheta`; a landmark's row leaves the θ columns empty).
pub fn write_marginals(
    w: &mut impl Write,
    problem: &Problem,
    marginals: &Marginals,
    format: TableFormat,
) -> io::Result<()> {
    let rows = marginals
        .entries
        .iter()
        .filter_map(|m| kind_and_id(problem, m.var).map(|(k, id)| (k, id, m)));
    match format {
        TableFormat::Json => {
            let table = JsonTable {
                dataset: &problem.name,
                upper_triangle: Terms {
                    pose: POSE_TERMS,
                    landmark: LANDMARK_TERMS,
                },
                variables: rows
                    .map(|(kind, id, m)| JsonEntry {
                        kind,
                        id,
                        held: m.held,
                        covariance: m.upper_triangle(),
                    })
                    .collect(),
            };
            serde_json::to_writer(&mut *w, &table)?;
            writeln!(w)
        }
        TableFormat::Csv => {
            writeln!(w, "kind,id,held,{}", POSE_TERMS.join(","))?;
            for (kind, id, m) in rows {
                let c = &m.covariance;
                let cell = |i: usize, j: usize| {
                    if i < m.dim() && j < m.dim() {
                        format!("{:e}", c[i][j])
                    } else {
                        String::new()
                    }
                };
                let cells: Vec<String> = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
                    .iter()
                    .map(|&(i, j)| cell(i, j))
                    .collect();
                writeln!(w, "{kind},{id},{},{}", m.held, cells.join(","))?;
            }
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dyn_stack::{MemBuffer, MemStack};
    use faer::sparse::linalg::SupernodalThreshold;
    use faer::sparse::linalg::cholesky::{
        CholeskySymbolicParams, SymmetricOrdering, factorize_symbolic_cholesky,
    };
    use faer::sparse::{SparseColMat, Triplet};
    use faer::{Mat, Side, prelude::Solve};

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
