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
//! with `Σ_RR` gathered from the supernodes already done. faer's simplicial factor (its choice for small or
//! very sparse systems) is read as supernodes of one column, so one routine serves both.
//!
//! - K. Takahashi, J. Fagan, M.-S. Chen, "Formation of a sparse bus impedance matrix and its application to
//!   short circuit study", Proc. 8th PICA Conference, 1973.
//! - G. H. Golub, R. J. Plemmons, "Large-scale geodetic least-squares adjustment by dissection and orthogonal
//!   decomposition", Linear Algebra and its Applications 34 (1980) 3–28.
//! - M. Kaess, F. Dellaert, "Covariance recovery from a square root information matrix for data
//!   association", Robotics and Autonomous Systems 57 (2009) 1198–1210.

use super::checks;
use super::linear_system::{Cholesky, Layout, LinearSystem, WEIGHT_OUT};
use super::robust::FactorWeights;
use super::{RobustConfig, SolveError};
use crate::factors::Var;
use crate::graph::{Problem, Values};
use faer::linalg::matmul::matmul;
use faer::linalg::triangular_inverse::invert_lower_triangular;
use faer::sparse::linalg::cholesky::{SymbolicCholesky, SymbolicCholeskyRaw};
use faer::{Accum, Mat, MatRef, Par};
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
    let (sys, chol) = factorize_at(problem, values, weights)?;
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
    let (sys, chol) = factorize_at(problem, values, weights)?;
    let (symbolic, l) = chol.factor().expect("factorized");
    let factor = Supernodes::new(symbolic, l)?;
    Ok((0..sys.layout.n)
        .map(|c| 2.0 * factor.at(l, c, c).ln())
        .sum())
}

/// `Ω` at `values` (each factor's information scaled by its weight in `weights`) over the free variables, with
/// the checks [`marginals`] documents, and its Cholesky factor.
fn factorize_at(
    problem: &Problem,
    values: &Values,
    weights: Option<&[f64]>,
) -> Result<(LinearSystem, Cholesky), SolveError> {
    let gauge = problem.gauge();
    let layout = Layout::new(problem, &gauge, true);
    if layout.n == 0 {
        return Err(SolveError::Empty);
    }
    // Factors that weigh next to nothing leave the pattern, as in the robust solve itself: rejected
    // false loop closures would fill the factor many times over (city10000 with 50 % false closures:
    // 6.9·10⁷ entries against 1.5·10⁶).
    let active: Vec<bool> = match weights {
        Some(w) if w.iter().any(|&w| w < f64::from(WEIGHT_OUT)) => {
            w.iter().map(|&w| w >= f64::from(WEIGHT_OUT)).collect()
        }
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
/// estimation ([`super::vce`]) and the standardized residuals of `graphslam diagnose` read it. With
/// `weights`, factors weighing less than [`WEIGHT_OUT`] are left out of `Ω` as in the robust solve; the
/// `H` of such a factor lacks the cross-covariance of variables that only it joins. Errors as
/// [`marginals`].
pub fn predicted_covariances(
    problem: &Problem,
    values: &Values,
    weights: Option<&[f64]>,
) -> Result<Vec<[[f64; 3]; 3]>, SolveError> {
    problem.validate_values(values)?;
    let (sys, chol) = factorize_at(problem, values, weights)?;
    let (symbolic, l) = chol.factor().expect("factorized");
    let factor = Supernodes::new(symbolic, l)?;
    let sigma = factor.selected_inverse()?;
    let inv = chol.factor_positions();
    let layout = &sys.layout;
    let mut out = Vec::with_capacity(problem.factors.len());
    for (k, f) in problem.factors.iter().enumerate() {
        let lin = f.linearize(values);
        // Σ of the factor's free variables, one block pair at a time: H += J_a Σ_ab J_bᵀ.
        let mut h = [[0.0; 3]; 3];
        for a in 0..lin.nvars {
            let Some(ba) = layout.block(lin.vars[a]) else {
                continue;
            };
            for b in 0..lin.nvars {
                let Some(bb) = layout.block(lin.vars[b]) else {
                    continue;
                };
                let (oa, ob) = (layout.offset[ba], layout.offset[bb]);
                let (da, db) = (lin.vars[a].dim(), lin.vars[b].dim());
                let mut s = [[0.0; 3]; 3];
                for i in 0..da {
                    for j in 0..db {
                        let (p, q) = (inv[oa + i], inv[ob + j]);
                        s[i][j] = factor.at(&sigma, p.max(q), p.min(q));
                    }
                }
                let (ja, jb) = (&lin.jac[a], &lin.jac[b]);
                for r in 0..lin.dim {
                    for c in 0..lin.dim {
                        let mut v = 0.0;
                        for i in 0..da {
                            for j in 0..db {
                                v += ja[r][i] * s[i][j] * jb[c][j];
                            }
                        }
                        h[r][c] += v;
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
        out.push(h);
    }
    Ok(out)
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
        for i in 0..var.dim() {
            for j in 0..=i {
                let (p, q) = (inv[o + i], inv[o + j]);
                let v = f.at(sigma, p.max(q), p.min(q));
                covariance[i][j] = v;
                covariance[j][i] = v;
            }
        }
    }
    Marginal {
        var,
        held: block.is_none(),
        covariance,
    }
}

/// `L` as supernodes: supernode `s` holds columns `begin[s]..begin[s + 1]` with the rows of its diagonal
/// block, then the rows `rows[s]` below it; its values, column-major, are `l[val[s]..val[s + 1]]`. faer's
/// simplicial factor (diagonal first in each column) is read as supernodes of one column.
struct Supernodes<'a> {
    begin: Vec<usize>,
    rows: Vec<&'a [u32]>,
    val: Vec<usize>,
    l: &'a [f64],
    /// The supernode of each column.
    of_column: Vec<usize>,
}

fn broken(what: &str) -> SolveError {
    SolveError::LinearAlgebra(format!(
        "the Cholesky factor does not have the expected layout: {what}"
    ))
}

impl<'a> Supernodes<'a> {
    fn new(symbolic: &'a SymbolicCholesky<u32>, l: &'a [f64]) -> Result<Self, SolveError> {
        let (begin, rows, val) = match symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => {
                let (cp, ri) = (s.col_ptr(), s.row_idx());
                let mut rows = Vec::with_capacity(s.ncols());
                for j in 0..s.ncols() {
                    let col = &ri[cp[j] as usize..cp[j + 1] as usize];
                    if col.first() != Some(&(j as u32)) {
                        return Err(broken("a simplicial column does not start at its diagonal"));
                    }
                    rows.push(&col[1..]);
                }
                let val = cp.iter().map(|&p| p as usize).collect();
                ((0..=s.ncols()).collect(), rows, val)
            }
            SymbolicCholeskyRaw::Supernodal(s) => {
                let ns = s.n_supernodes();
                let mut begin: Vec<usize> =
                    s.supernode_begin().iter().map(|&b| b as usize).collect();
                begin.push(s.ncols());
                let rows = (0..ns).map(|k| s.supernode(k).pattern()).collect();
                let val = s.col_ptr_for_val().iter().map(|&p| p as usize).collect();
                (begin, rows, val)
            }
        };
        let f = Supernodes {
            of_column: (0..begin.len() - 1)
                .flat_map(|s| std::iter::repeat_n(s, begin[s + 1] - begin[s]))
                .collect(),
            begin,
            rows,
            val,
            l,
        };
        f.check()?;
        Ok(f)
    }

    /// The layout the recurrence relies on: rows strictly increasing below each diagonal block, and every
    /// supernode's value block of the size its rows and columns say.
    fn check(&self) -> Result<(), SolveError> {
        let n = self.of_column.len();
        for s in 0..self.rows.len() {
            let (end, rows) = (self.begin[s + 1], self.rows[s]);
            let sorted = rows.windows(2).all(|w| w[0] < w[1]);
            if !sorted
                || rows.first().is_some_and(|&r| (r as usize) < end)
                || rows.last().is_some_and(|&r| r as usize >= n)
            {
                return Err(broken("rows out of order"));
            }
            if self.val[s + 1] - self.val[s] != self.height(s) * self.width(s)
                || self.val[s + 1] > self.l.len()
            {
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
        let pos = if r < end {
            r - start
        } else {
            self.width(s) + self.rows[s].binary_search(&(r as u32)).ok()?
        };
        Some(self.val[s] + (c - start) * self.height(s) + pos)
    }

    /// `Σ(r, c)`, `r ≥ c`, from the selected inverse (0 off the pattern, where it was not computed).
    fn at(&self, sigma: &[f64], r: usize, c: usize) -> f64 {
        self.position(r, c).map_or(0.0, |p| sigma[p])
    }

    /// `Σ = (LLᵀ)⁻¹` on `L`'s pattern, in `L`'s value layout: Takahashi's recurrence by supernodes, last first.
    fn selected_inverse(&self) -> Result<Vec<f64>, SolveError> {
        let mut sigma = vec![0.0; self.l.len()];
        for s in (0..self.rows.len()).rev() {
            self.invert_supernode(s, &mut sigma)?;
        }
        Ok(sigma)
    }

    /// `Σ_JJ` and `Σ_RJ` of supernode `s`, from its `L` block and the `Σ_RR` of the supernodes after it.
    fn invert_supernode(&self, s: usize, sigma: &mut [f64]) -> Result<(), SolveError> {
        let (nc, nr) = (self.width(s), self.rows[s].len());
        let block =
            MatRef::from_column_major_slice(&self.l[self.val[s]..self.val[s + 1]], nc + nr, nc);
        let (l_jj, l_rj) = (
            block.submatrix(0, 0, nc, nc),
            block.submatrix(nc, 0, nr, nc),
        );
        // Only the lower triangle of the diagonal block is read; the inverse's upper triangle stays zero.
        let mut l_inv = Mat::<f64>::zeros(nc, nc);
        invert_lower_triangular(l_inv.as_mut(), l_jj, Par::Seq);
        let mut y = Mat::<f64>::zeros(nr, nc);
        matmul(&mut y, Accum::Replace, l_rj, &l_inv, 1.0, Par::Seq);
        let s_rr = self.gather(s, sigma)?;
        let mut s_rj = Mat::<f64>::zeros(nr, nc);
        matmul(&mut s_rj, Accum::Replace, &s_rr, &y, -1.0, Par::Seq);
        let mut s_jj = Mat::<f64>::zeros(nc, nc);
        matmul(
            &mut s_jj,
            Accum::Replace,
            l_inv.transpose(),
            &l_inv,
            1.0,
            Par::Seq,
        );
        matmul(&mut s_jj, Accum::Add, s_rj.transpose(), &y, -1.0, Par::Seq);
        let out = &mut sigma[self.val[s]..self.val[s + 1]];
        for j in 0..nc {
            let col = &mut out[j * (nc + nr)..(j + 1) * (nc + nr)];
            for i in 0..nc {
                col[i] = s_jj[(i, j)];
            }
            for i in 0..nr {
                col[nc + i] = s_rj[(i, j)];
            }
        }
        Ok(())
    }

    /// `Σ_RR` for the rows `R` below supernode `s`, dense and symmetric, from the supernodes that hold them
    /// (those after `s`). Column `R[b]`'s supernode holds every row of `R` below it, in order, so one merge
    /// walk per column finds them.
    fn gather(&self, s: usize, sigma: &[f64]) -> Result<Mat<f64>, SolveError> {
        let rows = self.rows[s];
        let nr = rows.len();
        let mut m = Mat::<f64>::zeros(nr, nr);
        for b in 0..nr {
            let c = rows[b] as usize;
            let t = self.of_column[c];
            let (start, end, below) = (self.begin[t], self.begin[t + 1], self.rows[t]);
            let base = self.val[t] + (c - start) * self.height(t);
            let mut k = None;
            for a in b..nr {
                let r = rows[a] as usize;
                let pos = if r < end {
                    r - start
                } else {
                    let mut q = k.unwrap_or_else(|| below.partition_point(|&x| (x as usize) < r));
                    while q < below.len() && (below[q] as usize) < r {
                        q += 1;
                    }
                    if below.get(q) != Some(&(r as u32)) {
                        return Err(broken("a row of the filled graph is missing"));
                    }
                    k = Some(q);
                    self.width(t) + q
                };
                let v = sigma[base + pos];
                m[(a, b)] = v;
                m[(b, a)] = v;
            }
        }
        Ok(m)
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
    use faer::{Side, prelude::Solve};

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
        let mut triplets = Vec::new();
        for j in 0..n {
            for i in j..n {
                if dense[(i, j)] != 0.0 {
                    triplets.push(Triplet::new(i as u32, j as u32, dense[(i, j)]));
                }
            }
        }
        let sparse = SparseColMat::try_new_from_triplets(n, n, &triplets).unwrap();
        (sparse, dense)
    }

    /// The selected inverse through faer's factor with `threshold`; checks every entry on `L`'s pattern against
    /// the dense inverse and returns whether the factor was supernodal.
    fn check_against_dense(threshold: SupernodalThreshold) -> bool {
        let n = 80;
        let (a, dense) = spd(n);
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
        let mut on_pattern = 0;
        for p in 0..n {
            for q in 0..=p {
                let (r, c) = (inv[p].max(inv[q]), inv[p].min(inv[q]));
                if let Some(k) = f.position(r, c) {
                    let err = (sigma[k] - want[(p, q)]).abs();
                    assert!(err < 1e-12 * want[(p, p)].abs().max(1.0), "({p},{q})");
                    on_pattern += 1;
                }
            }
            // Every diagonal entry is on the pattern.
            assert!(f.position(inv[p], inv[p]).is_some());
        }
        assert!(on_pattern > 2 * n, "{on_pattern}");
        let supernodal = matches!(symbolic.raw(), SymbolicCholeskyRaw::Supernodal(_));
        if supernodal {
            assert!(f.rows.len() < n, "some supernode has several columns");
        }
        supernodal
    }

    #[test]
    fn takahashi_matches_dense_inverse_on_the_supernodal_factor() {
        assert!(check_against_dense(SupernodalThreshold::FORCE_SUPERNODAL));
    }

    #[test]
    fn takahashi_matches_dense_inverse_on_the_simplicial_factor() {
        assert!(!check_against_dense(SupernodalThreshold::FORCE_SIMPLICIAL));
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
