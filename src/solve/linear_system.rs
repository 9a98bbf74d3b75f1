//! The information form `(Ω, ξ)` of the linearized problem, block-sparse, with a fill-reducing ordering and
//! symbolic Cholesky computed once per problem.
//!
//! Free variables are numbered into *blocks* (3 scalars for a pose, 1 for a sensor bias, 2 for a landmark;
//! poses first, then biases, then landmarks); held poses (the gauge) are not unknowns. `Ω` is stored as the lower triangle of a scalar CSC
//! matrix whose pattern is fixed by the factors: each factor adds `JᵀWJ` to the blocks of the variables it
//! touches and `JᵀWe` to `b`, where `W = ρ'(eᵀΩe)·Ω` is its (robustly reweighted) information. `ξ = −b`.
//!
//! Every block pair's position in the value array is precomputed, so refilling `Ω` is a scatter with no
//! search; faer's supernodal or simplicial Cholesky then refactors the numbers only.

use super::SolveError;
use super::robust::{self, FactorWeights, RobustConfig, Term};
use crate::factors::{Factor, Linearized, MAX_VARS, Var};
use crate::graph::{Problem, Values};
use dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltError as DenseLltError;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, SymbolicCholesky, SymmetricOrdering, factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};

const NONE: usize = usize::MAX;

/// Which scalar unknowns belong to which variable.
#[derive(Debug, Clone)]
pub struct Layout {
    pose_block: Vec<usize>,
    landmark_block: Vec<usize>,
    bias_block: Vec<usize>,
    /// The variable of each block.
    pub block_var: Vec<Var>,
    /// Scalar offset of each block.
    pub offset: Vec<usize>,
    /// Number of scalar unknowns.
    pub n: usize,
    /// Number of pose and bias blocks: everything but the landmarks, which come last (GraphSLAM's
    /// reduced system is over these).
    pub num_pose_blocks: usize,
}

impl Layout {
    /// Blocks for every free pose, every bias, then (if `with_landmarks`) every landmark.
    pub fn new(problem: &Problem, fixed: &[bool], with_landmarks: bool) -> Self {
        let mut block_var = Vec::new();
        let mut pose_block = vec![NONE; problem.num_poses()];
        for (i, b) in pose_block.iter_mut().enumerate() {
            if !fixed.get(i).copied().unwrap_or(false) {
                *b = block_var.len();
                block_var.push(Var::Pose(i));
            }
        }
        let mut bias_block = vec![NONE; problem.initial.biases.len()];
        for (k, b) in bias_block.iter_mut().enumerate() {
            *b = block_var.len();
            block_var.push(Var::Bias(k));
        }
        let num_pose_blocks = block_var.len();
        let mut landmark_block = vec![NONE; problem.num_landmarks()];
        if with_landmarks {
            for (j, b) in landmark_block.iter_mut().enumerate() {
                *b = block_var.len();
                block_var.push(Var::Landmark(j));
            }
        }
        let mut offset = Vec::with_capacity(block_var.len());
        let mut n = 0;
        for v in &block_var {
            offset.push(n);
            n += v.dim();
        }
        Self {
            pose_block,
            landmark_block,
            bias_block,
            block_var,
            offset,
            n,
            num_pose_blocks,
        }
    }

    /// The block of a variable, `None` when it is held fixed or not in this system.
    #[inline]
    pub fn block(&self, v: Var) -> Option<usize> {
        let b = match v {
            Var::Pose(i) => self.pose_block[i],
            Var::Landmark(j) => self.landmark_block[j],
            Var::Bias(k) => self.bias_block[k],
        };
        (b != NONE).then_some(b)
    }

    /// Number of scalar unknowns of block `block`: 3 for a pose, 2 for a landmark, 1 for a bias.
    pub fn dim(&self, block: usize) -> usize {
        self.block_var[block].dim()
    }

    /// Apply a scalar step `delta` (in this layout) to `values`.
    pub fn apply(&self, values: &mut Values, delta: &[f64]) {
        for (b, v) in self.block_var.iter().enumerate() {
            let o = self.offset[b];
            values.apply(*v, &delta[o..o + v.dim()]);
        }
    }

    /// The variable a scalar unknown belongs to, and which coordinate.
    pub fn variable_of_scalar(&self, s: usize) -> (Var, usize) {
        let b = self.offset.partition_point(|&o| o <= s) - 1;
        (self.block_var[b], s - self.offset[b])
    }
}

/// A symmetric block matrix with a fixed pattern, stored as the lower triangle of a scalar CSC matrix.
///
/// Indices are `u32` (faer's sparse Cholesky is generic over the index type): half the memory of `usize` for
/// the pattern and for everything the symbolic factorization derives from it.
#[derive(Debug, Clone)]
pub struct BlockMatrix {
    /// Dimension: the number of scalar unknowns (rows and columns).
    pub n: usize,
    col_ptr: Vec<u32>,
    row_idx: Vec<u32>,
    /// The stored entries of the lower triangle, in CSC order of the fixed pattern.
    pub values: Vec<f64>,
    /// Block pairs `(row, col)`, `row ≥ col`, by column block, rows ascending (the diagonal first): a pair's
    /// id is its index here.
    pair_blocks: Vec<(u32, u32)>,
    /// Id of the first pair of each column block (one more entry at the end).
    col_pairs: Vec<u32>,
    /// For each pair and each column of its column block: value index of the pair's first row there.
    pair_start: Vec<[u32; 3]>,
    /// Value index of each scalar diagonal entry.
    diag: Vec<u32>,
    block_dim: Vec<u8>,
}

/// An index or count in the matrix's `u32` numbering, or the error that the system is too large for it.
fn index32(v: usize) -> Result<u32, SolveError> {
    u32::try_from(v).map_err(|_| {
        SolveError::LinearAlgebra(format!(
            "the linear system is too large: {v} entries exceed the 2³² that its indices hold"
        ))
    })
}

impl BlockMatrix {
    /// The pattern holding every diagonal block and the given off-diagonal block pairs (any order).
    ///
    /// Panics when the matrix has more than 2³² stored entries; [`BlockMatrix::try_new`] returns an error.
    pub fn new(
        block_dim: &[usize],
        offset: &[usize],
        pairs: impl IntoIterator<Item = (usize, usize)>,
    ) -> Self {
        Self::try_new(block_dim, offset, pairs).expect("fewer than 2³² stored entries")
    }

    /// [`BlockMatrix::new`], or an error when the indices do not fit in `u32`.
    pub fn try_new(
        block_dim: &[usize],
        offset: &[usize],
        pairs: impl IntoIterator<Item = (usize, usize)>,
    ) -> Result<Self, SolveError> {
        let nb = block_dim.len();
        index32(nb)?;
        // Off-diagonal pairs as (col, row), sorted: column-major order, rows ascending.
        let mut off: Vec<(u32, u32)> = Vec::new();
        for (a, b) in pairs {
            let (r, c) = if a >= b { (a, b) } else { (b, a) };
            if r != c {
                off.push((c as u32, r as u32));
            }
        }
        off.sort_unstable();
        off.dedup();
        let mut pair_blocks = Vec::with_capacity(nb + off.len());
        let mut col_pairs = Vec::with_capacity(nb + 1);
        let mut k = 0;
        for c in 0..nb as u32 {
            col_pairs.push(index32(pair_blocks.len())?);
            pair_blocks.push((c, c));
            while k < off.len() && off[k].0 == c {
                pair_blocks.push((off[k].1, c));
                k += 1;
            }
        }
        col_pairs.push(index32(pair_blocks.len())?);
        drop(off);
        let nnz: usize = pair_blocks
            .iter()
            .map(|&(r, c)| {
                let (dr, dc) = (block_dim[r as usize], block_dim[c as usize]);
                if r == c { dc * (dc + 1) / 2 } else { dr * dc }
            })
            .sum();
        index32(nnz)?;
        let n: usize = block_dim.iter().sum();
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::with_capacity(nnz);
        let mut pair_start = vec![[u32::MAX; 3]; pair_blocks.len()];
        let mut diag = vec![0; n];
        col_ptr.push(0);
        for c in 0..nb {
            let pairs = col_pairs[c] as usize..col_pairs[c + 1] as usize;
            for j in 0..block_dim[c] {
                for p in pairs.clone() {
                    let r = pair_blocks[p].0 as usize;
                    pair_start[p][j] = row_idx.len() as u32;
                    let start = if r == c { offset[c] + j } else { offset[r] };
                    if r == c {
                        diag[offset[c] + j] = row_idx.len() as u32;
                    }
                    row_idx.extend(start as u32..(offset[r] + block_dim[r]) as u32);
                }
                col_ptr.push(row_idx.len() as u32);
            }
        }
        let values = vec![0.0; nnz];
        Ok(Self {
            n,
            col_ptr,
            row_idx,
            values,
            pair_blocks,
            col_pairs,
            pair_start,
            diag,
            block_dim: block_dim.iter().map(|&d| d as u8).collect(),
        })
    }

    /// The id of block pair `(a, b)` (either order) and whether the stored block is the transpose of `(a, b)`.
    pub fn pair(&self, a: usize, b: usize) -> Option<(usize, bool)> {
        let (r, c, transposed) = if a >= b { (a, b, false) } else { (b, a, true) };
        let first = *self.col_pairs.get(c)? as usize;
        let last = *self.col_pairs.get(c + 1)? as usize;
        let rows = &self.pair_blocks[first..last];
        let k = rows.binary_search_by_key(&r, |&(r, _)| r as usize).ok()?;
        Some((first + k, transposed))
    }

    /// All stored block pairs `(row, col)` with `row ≥ col`, by column block.
    pub fn block_pairs(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.pair_blocks
            .iter()
            .map(|&(r, c)| (r as usize, c as usize))
    }

    /// The scalar dimension of each block.
    pub fn block_dims(&self) -> &[u8] {
        &self.block_dim
    }

    /// The number of stored block pairs.
    pub fn num_block_pairs(&self) -> usize {
        self.pair_blocks.len()
    }

    /// Set every stored entry to zero, keeping the pattern (before refilling).
    pub fn zero(&mut self) {
        self.values.iter_mut().for_each(|v| *v = 0.0);
    }

    /// The row and column dimensions of pair `p` and whether it is a diagonal block.
    #[inline]
    fn pair_dims(&self, p: usize) -> (usize, usize, bool) {
        let (r, c) = self.pair_blocks[p];
        let dr = self.block_dim[r as usize] as usize;
        let dc = self.block_dim[c as usize] as usize;
        (dr, dc, r == c)
    }

    /// Add `m` (rows of block `a`, columns of block `b`) to block `(a, b)` of the symmetric matrix.
    #[inline]
    pub fn add_block(&mut self, pair: (usize, bool), m: &[[f64; 3]; 3]) {
        let (p, transposed) = pair;
        let (dr, dc, diagonal) = self.pair_dims(p);
        let starts = self.pair_start[p];
        if diagonal {
            for j in 0..dc {
                for i in j..dr {
                    self.values[starts[j] as usize + i - j] += m[i][j];
                }
            }
        } else {
            for j in 0..dc {
                let s = starts[j] as usize;
                for i in 0..dr {
                    self.values[s + i] += if transposed { m[j][i] } else { m[i][j] };
                }
            }
        }
    }

    /// Block `(a, b)` as a dense 3×3 (rows of `a`).
    pub fn get_block(&self, pair: (usize, bool)) -> [[f64; 3]; 3] {
        let (p, transposed) = pair;
        let (dr, dc, diagonal) = self.pair_dims(p);
        let starts = self.pair_start[p];
        let mut m = [[0.0; 3]; 3];
        for j in 0..dc {
            for i in 0..dr {
                let v = if diagonal {
                    let (ii, jj) = if i >= j { (i, j) } else { (j, i) };
                    self.values[starts[jj] as usize + ii - jj]
                } else {
                    self.values[starts[j] as usize + i]
                };
                if transposed { m[j][i] = v } else { m[i][j] = v }
            }
        }
        m
    }

    /// The scalar diagonal.
    pub fn diagonal(&self) -> Vec<f64> {
        self.diag.iter().map(|&d| self.values[d as usize]).collect()
    }

    /// Set the scalar diagonal to `base[i] + lambda·scale[i]` (Levenberg-Marquardt damping; `scale` all ones
    /// is g2o's `λI`, the diagonal itself is Marquardt's scaling).
    pub fn set_damped_diagonal(&mut self, base: &[f64], lambda: f64, scale: &[f64]) {
        for ((&d, b), s) in self.diag.iter().zip(base).zip(scale) {
            self.values[d as usize] = b + lambda * s;
        }
    }

    /// The largest scalar diagonal entry (0 for an empty matrix): the scale of Levenberg-Marquardt's first `λ`.
    pub fn max_diagonal(&self) -> f64 {
        self.diag
            .iter()
            .map(|&d| self.values[d as usize])
            .fold(0.0, f64::max)
    }

    /// `y = A x` for the full symmetric matrix.
    pub fn multiply(&self, x: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        for j in 0..self.n {
            for k in self.col_ptr[j] as usize..self.col_ptr[j + 1] as usize {
                let i = self.row_idx[k] as usize;
                let v = self.values[k];
                y[i] += v * x[j];
                if i != j {
                    y[j] += v * x[i];
                }
            }
        }
    }

    fn symbolic(&self) -> SymbolicSparseColMatRef<'_, u32> {
        SymbolicSparseColMatRef::new_checked(self.n, self.n, &self.col_ptr, None, &self.row_idx)
    }

    fn as_faer(&self) -> SparseColMatRef<'_, u32, f64> {
        SparseColMatRef::new(self.symbolic(), &self.values)
    }
}

/// Sparse Cholesky `Ω = LLᵀ` with the symbolic part (AMD ordering, elimination tree, supernodes) computed
/// once and reused for every numeric factorization of the same pattern.
pub struct Cholesky {
    symbolic: SymbolicCholesky<u32>,
    l_values: Vec<f64>,
    buffer: MemBuffer,
    factored: bool,
    /// Threads of the numeric factorization ([`super::ordering::parallelism`]).
    par: Par,
}

impl Cholesky {
    /// Entries of the factor `L` (its fill included): the memory, and a measure of the work, of one
    /// numeric factorization.
    pub fn factor_len(&self) -> usize {
        self.l_values.len()
    }

    /// The symbolic factorization of `matrix`'s pattern, ordered on its blocks
    /// ([`super::ordering::fill_reducing`]); the numbers are factored later.
    pub fn new(matrix: &BlockMatrix) -> Result<Self, SolveError> {
        Self::with_ordering(matrix, Some(&super::ordering::fill_reducing(matrix)))
    }

    /// The symbolic factorization with a given fill-reducing permutation of the scalars (`None`, or one that
    /// is not a permutation of them: faer's AMD on the scalar pattern).
    pub fn with_ordering(
        matrix: &BlockMatrix,
        perm: Option<&super::ordering::Permutation>,
    ) -> Result<Self, SolveError> {
        let ordering = match perm {
            Some(p) if p.fwd.len() == matrix.n && super::ordering::is_valid(&p.fwd, &p.inv) => {
                SymmetricOrdering::Custom(faer::perm::PermRef::new_checked(
                    &p.fwd, &p.inv, matrix.n,
                ))
            }
            _ => SymmetricOrdering::Amd,
        };
        let symbolic = factorize_symbolic_cholesky(
            matrix.symbolic(),
            Side::Lower,
            ordering,
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| SolveError::LinearAlgebra(format!("{e:?}")))?;
        let par = super::ordering::parallelism(symbolic.len_val());
        let req = symbolic
            .factorize_numeric_llt_scratch::<f64>(par, Default::default())
            .or(symbolic.solve_in_place_scratch::<f64>(1, par));
        let l_values = vec![0.0; symbolic.len_val()];
        Ok(Self {
            symbolic,
            l_values,
            buffer: MemBuffer::new(req),
            factored: false,
            par,
        })
    }

    /// Numeric factorization. On failure returns the scalar index (in the matrix's own numbering) of the
    /// pivot that was not positive: an unknown the system does not constrain.
    pub fn factorize(&mut self, matrix: &BlockMatrix) -> Result<(), usize> {
        self.factored = false;
        let res = self.symbolic.factorize_numeric_llt::<f64>(
            &mut self.l_values,
            matrix.as_faer(),
            Side::Lower,
            Default::default(),
            self.par,
            MemStack::new(&mut self.buffer),
            Default::default(),
        );
        match res {
            Ok(_) => {
                self.factored = true;
                Ok(())
            }
            Err(DenseLltError::NonPositivePivot { index }) => {
                let original = match self.symbolic.perm() {
                    Some(p) => p.arrays().0[index.min(matrix.n - 1)] as usize,
                    None => index,
                };
                Err(original)
            }
        }
    }

    /// The symbolic factorization (ordering, simplicial or supernodal structure) and the values of `L` from
    /// the last successful [`Cholesky::factorize`]: what selected inversion ([`super::covariance`]) reads.
    pub fn factor(&self) -> Option<(&SymbolicCholesky<u32>, &[f64])> {
        self.factored
            .then_some((&self.symbolic, &self.l_values[..]))
    }

    /// Solve `Ω x = rhs` in place with the last factorization.
    pub fn solve_in_place(&mut self, rhs: &mut [f64]) {
        debug_assert!(self.factored);
        let n = rhs.len();
        let llt = faer::sparse::linalg::cholesky::LltRef::<'_, u32, f64>::new(
            &self.symbolic,
            &self.l_values,
        );
        let mat = MatMut::from_column_major_slice_mut(rhs, n, 1);
        llt.solve_in_place_with_conj(Conj::No, mat, Par::Seq, MemStack::new(&mut self.buffer));
    }
}

/// The linearized problem: `Ω` and `b = Σ JᵀWe` (so `ξ = −b`) over one layout.
pub struct LinearSystem {
    /// Which block each variable occupies.
    pub layout: Layout,
    /// `Ω = Σ JᵀWJ`, the lower triangle.
    pub omega: BlockMatrix,
    /// The gradient `b = Σ JᵀWe` (`ξ = −b`), one entry per scalar unknown.
    pub b: Vec<f64>,
    /// For each active factor in turn, the pair id of each `(v, u)`, `v ≤ u`, of its free variables (in the
    /// order [`accumulate`] visits them): where its `JᵀWJ` blocks go.
    slots: Vec<u32>,
    /// The factors in the system; empty: all. A pruned factor (a rejected outlier) is left out of the
    /// pattern, so it costs nothing in the factorization.
    active: Vec<bool>,
    /// Per factor, its robust weight `w_h` at the last linearization (for the factors outside the system
    /// too); empty in plain least squares.
    weight_seen: Vec<f32>,
}

impl LinearSystem {
    /// The pattern for `problem` over `layout`: one block pair per pair of free variables sharing a factor.
    pub fn new(problem: &Problem, layout: Layout) -> Result<Self, SolveError> {
        Self::with_factors(problem, layout, Vec::new())
    }

    /// The pattern of the factors marked in `active` only (empty: all).
    pub fn with_factors(
        problem: &Problem,
        layout: Layout,
        active: Vec<bool>,
    ) -> Result<Self, SolveError> {
        let omega = pattern(problem, &layout, &active)?;
        let mut slots = Vec::with_capacity(problem.factors.len() * 3);
        for (_, f) in active_factors(problem, &active) {
            let block = free_blocks(f, &layout);
            for v in 0..MAX_VARS {
                for u in v..MAX_VARS {
                    if block[v] != NONE && block[u] != NONE {
                        let (p, _) = omega.pair(block[v], block[u]).expect("pair registered");
                        slots.push(p as u32);
                    }
                }
            }
        }
        slots.shrink_to_fit();
        let b = vec![0.0; layout.n];
        Ok(Self {
            layout,
            omega,
            b,
            slots,
            active,
            weight_seen: Vec::new(),
        })
    }

    /// The factors a robust solve should factorize next: every factor whose weight at the last linearization
    /// is at least [`WEIGHT_IN`], or that is in the system and still weighs [`WEIGHT_OUT`] or more, and for
    /// each variable at least its heaviest factor (so that no variable loses all its factors). `None` when
    /// the present pattern will do: no left-out factor came back, and fewer than 1 % of the factors could
    /// leave. Factors below [`WEIGHT_IN`] change a step by about that fraction; the accept test still
    /// counts their cost.
    pub fn next_pattern(&self, problem: &Problem) -> Option<Vec<bool>> {
        let w = &self.weight_seen;
        if w.is_empty() {
            return None;
        }
        let returning = (0..w.len()).any(|k| !self.is_active(k) && w[k] >= WEIGHT_IN);
        let leaving = (0..w.len())
            .filter(|&k| self.is_active(k) && w[k] < WEIGHT_OUT)
            .count();
        if !returning && (leaving == 0 || leaving * 100 < w.len()) {
            return None;
        }
        let mut mask: Vec<bool> = (0..w.len())
            .map(|k| w[k] >= WEIGHT_IN || (self.is_active(k) && w[k] >= WEIGHT_OUT))
            .collect();
        keep_every_variable(problem, &self.layout, w, &mut mask);
        Some(mask)
    }

    /// The weights seen at the last linearization, to carry over to a rebuilt system.
    pub fn take_weights_seen(&mut self) -> Vec<f32> {
        std::mem::take(&mut self.weight_seen)
    }
    /// Restore weights taken with [`LinearSystem::take_weights_seen`] (from a system with the same factors).
    pub fn put_weights_seen(&mut self, w: Vec<f32>) {
        self.weight_seen = w;
    }

    /// How many factors are left out of the system.
    pub fn pruned_count(&self) -> usize {
        self.active.iter().filter(|a| !**a).count()
    }

    /// Whether factor `k` is in the system.
    pub fn is_active(&self, k: usize) -> bool {
        self.active.get(k).copied().unwrap_or(true)
    }

    /// Linearize every active factor at `values` into `Ω` and `b`. Returns the robust cost at `values`.
    pub fn linearize(
        &mut self,
        problem: &Problem,
        values: &Values,
        robust: &RobustConfig,
        weights: &FactorWeights,
    ) -> f64 {
        self.omega.zero();
        self.b.iter_mut().for_each(|v| *v = 0.0);
        let mut chi2 = 0.0;
        let mut slot = 0;
        if !robust.is_plain() {
            self.weight_seen.resize(problem.factors.len(), 0.0);
            for (k, f) in problem.factors.iter().enumerate() {
                if !self.is_active(k) {
                    let t = robust::term(robust, weights, k, f, f.chi2(values));
                    self.weight_seen[k] = t.w_h as f32;
                }
            }
        }
        for (k, f) in active_factors(problem, &self.active) {
            let lin = f.linearize(values);
            let s = f.information().mahalanobis2(&lin.e);
            let t = robust::term(robust, weights, k, f, s);
            if let Some(w) = self.weight_seen.get_mut(k) {
                *w = t.w_h as f32;
            }
            let (rho, used) = accumulate(
                f,
                &lin,
                t,
                &self.slots[slot..],
                &self.layout,
                &mut self.omega,
                &mut self.b,
            );
            chi2 += rho;
            slot += used;
        }
        chi2
    }

    /// `ξ = −b`.
    pub fn xi(&self) -> Vec<f64> {
        self.b.iter().map(|v| -v).collect()
    }

    /// A variable whose own diagonal block is singular can move along the block's null vector without changing
    /// any residual, so the whole system is singular there, whatever the factorization's rounding says (one
    /// bearing to a landmark is the common case). Checked block by block with a pivot tolerance relative to the
    /// block's largest diagonal entry; Levenberg-Marquardt's damping would otherwise hide it.
    pub fn check_diagonal_blocks(&self, problem: &Problem) -> Result<(), SolveError> {
        for (b, var) in self.layout.block_var.iter().enumerate() {
            let n = var.dim();
            let m = self
                .omega
                .get_block(self.omega.pair(b, b).expect("diagonal block"));
            let scale = (0..n).map(|i| m[i][i].abs()).fold(0.0, f64::max);
            let mut l = [[0.0; 3]; 3];
            for j in 0..n {
                let d = m[j][j] - (0..j).map(|k| l[j][k] * l[j][k]).sum::<f64>();
                if d.is_nan() || d <= 1e-10 * scale || scale == 0.0 {
                    return Err(SolveError::Singular {
                        variable: problem.describe(*var),
                        coordinate: j,
                    });
                }
                l[j][j] = d.sqrt();
                for i in j + 1..n {
                    l[i][j] = (m[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>()) / l[j][j];
                }
            }
        }
        Ok(())
    }

    /// Turn a failed pivot into an error that names the unconstrained variable.
    pub fn singular(&self, problem: &Problem, scalar: usize) -> SolveError {
        let (var, coordinate) = self
            .layout
            .variable_of_scalar(scalar.min(self.layout.n.saturating_sub(1)));
        SolveError::Singular {
            variable: problem.describe(var),
            coordinate,
        }
    }
}

/// The block pattern of the full information matrix of `problem` (every variable, none held): the number of
/// pose-and-bias blocks, the number of landmark blocks, and every nonzero block `(row, col)`, both triangles.
/// What the Ω figure draws.
pub fn information_pattern(problem: &Problem) -> (usize, usize, Vec<(usize, usize)>) {
    let layout = Layout::new(problem, &[], true);
    let np = layout.num_pose_blocks;
    let nl = layout.block_var.len() - np;
    let omega = pattern(problem, &layout, &[]).expect("fewer than 2³² stored entries");
    let mut blocks = Vec::with_capacity(2 * omega.num_block_pairs());
    for (r, c) in omega.block_pairs() {
        blocks.push((r, c));
        if r != c {
            blocks.push((c, r));
        }
    }
    (np, nl, blocks)
}

/// `Ω`'s pattern over `layout`: every diagonal block and one block pair per pair of free variables sharing
/// a factor (streamed from the factors, never collected).
fn pattern(problem: &Problem, layout: &Layout, active: &[bool]) -> Result<BlockMatrix, SolveError> {
    let pairs = active_factors(problem, active).flat_map(|(_, f)| {
        let block = free_blocks(f, layout);
        (0..MAX_VARS).flat_map(move |v| {
            (v + 1..MAX_VARS)
                .filter(move |&u| block[v] != NONE && block[u] != NONE)
                .map(move |u| (block[v], block[u]))
        })
    });
    let dims: Vec<usize> = (0..layout.block_var.len()).map(|b| layout.dim(b)).collect();
    BlockMatrix::try_new(&dims, &layout.offset, pairs)
}

/// A factor outside the system comes back when its weight reaches this.
pub const WEIGHT_IN: f32 = 1e-5;
/// A factor in the system may leave when its weight falls below this.
pub const WEIGHT_OUT: f32 = 1e-6;

/// Mark in `mask` the heaviest factor of every free variable that has none marked.
fn keep_every_variable(problem: &Problem, layout: &Layout, w: &[f32], mask: &mut [bool]) {
    let nb = layout.block_var.len();
    let mut has = vec![false; nb];
    let mut best: Vec<Option<(f32, usize)>> = vec![None; nb];
    for (k, f) in problem.factors.iter().enumerate() {
        for v in f.vars() {
            let Some(b) = layout.block(v) else { continue };
            has[b] |= mask[k];
            if best[b].is_none_or(|(bw, _)| w[k] > bw) {
                best[b] = Some((w[k], k));
            }
        }
    }
    for b in 0..nb {
        if let (false, Some((_, k))) = (has[b], best[b]) {
            mask[k] = true;
        }
    }
}

/// The factors of `problem` marked in `active` (empty: all), with their indices.
fn active_factors<'a>(
    problem: &'a Problem,
    active: &'a [bool],
) -> impl Iterator<Item = (usize, &'a Factor)> + 'a {
    problem
        .factors
        .iter()
        .enumerate()
        .filter(move |(k, _)| active.get(*k).copied().unwrap_or(true))
}

/// The block of each of `f`'s variables in `layout` (`NONE` when held fixed, absent, or past its last).
#[inline]
fn free_blocks(f: &Factor, layout: &Layout) -> [usize; MAX_VARS] {
    let mut block = [NONE; MAX_VARS];
    for (b, v) in block.iter_mut().zip(f.vars()) {
        *b = layout.block(v).unwrap_or(NONE);
    }
    block
}

/// Add one linearized factor's `w_h·JᵀΩJ − rank1·g gᵀ` and `w_b·g` (`g = JᵀΩe`; the weights from its robust
/// [`Term`]), its blocks going to the pairs at the head of `slot`. Returns its cost and how many of `slot`'s
/// pairs it used.
#[inline]
fn accumulate(
    f: &Factor,
    lin: &Linearized,
    t: Term,
    slot: &[u32],
    layout: &Layout,
    omega: &mut BlockMatrix,
    b: &mut [f64],
) -> (f64, usize) {
    let info = f.information();
    let mut block = [NONE; MAX_VARS];
    for (b, v) in block.iter_mut().zip(&lin.vars[..lin.nvars]) {
        *b = layout.block(*v).unwrap_or(NONE);
    }
    let d = lin.dim;
    let w = t.w_h;
    // JᵀW for each variable: (var dim × d), and g_v = (JᵀΩe)_v for the switch's rank-one term.
    let mut jtw = [[[0.0; 3]; 3]; MAX_VARS];
    let mut g = [[0.0; 3]; MAX_VARS];
    for v in 0..lin.nvars {
        if block[v] == NONE {
            continue;
        }
        let dv = lin.vars[v].dim();
        // (JᵀΩ)_v once: JᵀW = w_h·JᵀΩ and g_v = JᵀΩe both come from it.
        let o = layout.offset[block[v]];
        for c in 0..dv {
            let mut gc = 0.0;
            for k in 0..d {
                let mut jo = 0.0;
                for r in 0..d {
                    jo += lin.jac[v][r][c] * info.m[r][k];
                }
                jtw[v][c][k] = w * jo;
                gc += jo * lin.e[k];
            }
            g[v][c] = gc;
            // b_v += w_b · JᵀΩe
            b[o + c] += t.w_b * gc;
        }
    }
    let mut used = 0;
    for v in 0..lin.nvars {
        if block[v] == NONE {
            continue;
        }
        for u in v..lin.nvars {
            if block[u] == NONE {
                continue;
            }
            // H_vu = (JᵀW)_v J_u
            let (dv, du) = (lin.vars[v].dim(), lin.vars[u].dim());
            let mut h = [[0.0; 3]; 3];
            let t_rank1 = t.rank1;
            for i in 0..dv {
                for j in 0..du {
                    let mut t = 0.0;
                    for k in 0..d {
                        t += jtw[v][i][k] * lin.jac[u][k][j];
                    }
                    h[i][j] = t - t_rank1 * g[v][i] * g[u][j];
                }
            }
            // The stored block is (max, min): transposed when v's block comes first.
            omega.add_block((slot[used] as usize, block[v] < block[u]), &h);
            used += 1;
        }
    }
    (t.cost, used)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_matrix_scatter_and_multiply_match_dense() {
        // blocks: 3, 2, 3
        let dims = [3, 2, 3];
        let offs = [0, 3, 5];
        let mut m = BlockMatrix::new(&dims, &offs, [(0, 2), (1, 0)]);
        let mut dense = [[0.0; 8]; 8];
        let mut k = 1.0;
        for (a, b) in [(0, 0), (1, 1), (2, 2), (2, 0), (0, 1)] {
            let mut blk = [[0.0; 3]; 3];
            for i in 0..dims[a] {
                for j in 0..dims[b] {
                    blk[i][j] = if a == b {
                        (i + j) as f64 + k
                    } else {
                        k * (i as f64 - j as f64 + 0.5)
                    };
                }
            }
            k += 1.0;
            m.add_block(m.pair(a, b).unwrap(), &blk);
            for i in 0..dims[a] {
                for j in 0..dims[b] {
                    dense[offs[a] + i][offs[b] + j] = blk[i][j];
                    dense[offs[b] + j][offs[a] + i] = blk[i][j];
                }
            }
            assert_eq!(
                m.get_block(m.pair(a, b).unwrap())[..dims[a]]
                    .iter()
                    .map(|r| r[..dims[b]].to_vec())
                    .collect::<Vec<_>>(),
                blk[..dims[a]]
                    .iter()
                    .map(|r| r[..dims[b]].to_vec())
                    .collect::<Vec<_>>()
            );
        }
        let x: Vec<f64> = (0..8).map(|i| (i as f64).sin()).collect();
        let mut y = vec![0.0; 8];
        m.multiply(&x, &mut y);
        for i in 0..8 {
            let want: f64 = (0..8).map(|j| dense[i][j] * x[j]).sum();
            assert!((want - y[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn pattern_dedups_pairs_and_finds_them_in_either_order() {
        let dims = [3, 2, 3, 1];
        let offs = [0, 3, 5, 8];
        // Duplicates, both orientations, and a diagonal pair, which adds nothing.
        let m = BlockMatrix::new(
            &dims,
            &offs,
            [(2, 0), (0, 2), (3, 1), (1, 3), (2, 2), (3, 0)],
        );
        let pairs: Vec<_> = m.block_pairs().collect();
        assert_eq!(
            pairs,
            [(0, 0), (2, 0), (3, 0), (1, 1), (3, 1), (2, 2), (3, 3)]
        );
        assert_eq!(m.pair(0, 2), Some((1, true)));
        assert_eq!(m.pair(2, 0), Some((1, false)));
        assert_eq!(m.pair(3, 1), Some((4, false)));
        assert_eq!(m.pair(1, 2), None);
        assert_eq!(m.pair(4, 4), None);
        // Lower triangle: 6 + 3 + 6 + 1 diagonal entries, 9 + 3 + 2 off the diagonal.
        assert_eq!(m.values.len(), 16 + 14);
    }

    #[test]
    fn cholesky_solves_and_names_singular_unknown() {
        let dims = [3, 3];
        let offs = [0, 3];
        let mut m = BlockMatrix::new(&dims, &offs, [(0, 1)]);
        let id = [[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]];
        m.add_block(m.pair(0, 0).unwrap(), &id);
        m.add_block(m.pair(1, 1).unwrap(), &id);
        m.add_block(
            m.pair(0, 1).unwrap(),
            &[[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.5]],
        );
        let mut chol = Cholesky::new(&m).unwrap();
        chol.factorize(&m).unwrap();
        let x: Vec<f64> = (0..6).map(|i| i as f64 - 2.0).collect();
        let mut rhs = vec![0.0; 6];
        m.multiply(&x, &mut rhs);
        chol.solve_in_place(&mut rhs);
        for i in 0..6 {
            assert!((rhs[i] - x[i]).abs() < 1e-12);
        }
        // Make block 1's third coordinate unconstrained.
        let mut m2 = BlockMatrix::new(&dims, &offs, [(0, 1)]);
        m2.add_block(m2.pair(0, 0).unwrap(), &id);
        m2.add_block(
            m2.pair(1, 1).unwrap(),
            &[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]],
        );
        let mut chol2 = Cholesky::new(&m2).unwrap();
        assert_eq!(chol2.factorize(&m2), Err(5));
    }
}
