//! The information form `(Ω, ξ)` of the linearized problem, block-sparse, with a fill-reducing ordering and
//! symbolic Cholesky computed once per problem.
//!
//! Free variables are numbered into *blocks* (3 scalars for a pose, 1 for a sensor bias, 2 for a landmark;
//! poses first, then biases, then landmarks); held poses (the gauge) are not unknowns. `Ω` is stored as the lower triangle of a scalar CSC
//! matrix whose pattern is fixed by the factors: each factor adds `JᵀWJ` to the blocks of the variables it
//! touches and `JᵀWe` to `b`, where `W = ρ'(eᵀΩe)·Ω` is its (robustly reweighted) information. `ξ = −b`.
//!
//! Every block pair's position in the value array is precomputed, so refilling `Ω` is a scatter with no
//! search; faer's supernodal or simplicial Cholesky then refactors the numbers only. The solver's own
//! system ([`LinearSystem::in_place`]) is stored in its factor's block pattern instead and, where faer would
//! pick its simplicial kernel, factorized in place ([`super::in_place`]): `Ω` and `L` are one array.

use super::SolveError;
use super::robust::{self, FactorWeights, RobustConfig, Term};
use crate::factors::{Factor, Linearized, MAX_VARS, Var};
use crate::graph::{Problem, Values};
use dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltError as DenseLltError;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky, simplicial, supernodal,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};
use std::sync::Arc;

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
        let free =
            fixed.iter().filter(|&&f| !f).count() + problem.num_poses().saturating_sub(fixed.len());
        let mut block_var = Vec::with_capacity(
            free + problem.initial.biases.len()
                + if with_landmarks {
                    problem.num_landmarks()
                } else {
                    0
                },
        );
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

/// A symmetric block matrix with a fixed pattern, stored as one triangle of a scalar CSC matrix.
///
/// Indices are `u32` (faer's sparse Cholesky is generic over the index type): half the memory of `usize` for
/// the pattern and for everything the symbolic factorization derives from it.
///
/// A matrix built with [`BlockMatrix::try_new_ordered`] stores its blocks in a fill-reducing order (AMD on the
/// block pattern) and the triangle faer's numeric factorization reads (upper for the simplicial kernel, lower
/// for the supernodal one), with that order's symbolic Cholesky: [`Cholesky`] then factorizes the stored
/// values as they are, without the permuted copy of `Ω` (12 bytes per stored entry) that faer makes of a
/// matrix in any other order. Every method speaks the caller's block and scalar numbering either way.
#[derive(Debug, Clone)]
pub struct BlockMatrix {
    /// Dimension: the number of scalar unknowns (rows and columns).
    pub n: usize,
    col_ptr: Vec<u32>,
    row_idx: Vec<u32>,
    /// The stored entries of the stored triangle, in CSC order of the fixed pattern (in the storage order).
    pub values: Vec<f64>,
    /// Block pairs `(row, col)` by storage position: `row ≥ col` (lower) or `row ≤ col` (upper), by column
    /// block, rows ascending: a pair's id is its index here.
    pair_blocks: Vec<(u32, u32)>,
    /// Id of the first pair of each column block (one more entry at the end).
    col_pairs: Vec<u32>,
    /// For each pair, where its rows start within each column of its column block, counted from the
    /// column's first entry past the diagonal block's part in the lower triangle ([`BlockMatrix::starts`]).
    pair_rel: Vec<u32>,
    /// Scalar offset of each storage position.
    block_offset: Vec<u32>,
    /// Dimension of the block at each storage position.
    block_dim: Vec<u8>,
    /// The storage order, when it is not the caller's.
    order: Option<Order>,
    /// For a matrix stored by block columns in its factor's pattern and factorized in place
    /// ([`BlockMatrix::try_new_in_place`]): where each column's values start, and whether they hold the
    /// matrix or its factor.
    blocked: Option<Blocked>,
}

/// A matrix stored by block columns ([`super::in_place`]): no scalar pattern, `L`'s block pattern.
#[derive(Debug, Clone)]
struct Blocked {
    /// First value of each column block (one more entry at the end).
    val_ptr: Vec<usize>,
    /// The caller's scalar offset of the block at each storage position.
    scalar: Vec<u32>,
    /// What the values hold now.
    state: Held,
}

/// What a matrix factorized in place holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Held {
    /// The matrix (after [`BlockMatrix::zero`] and the scatter of a linearization).
    Matrix,
    /// Its Cholesky factor `L` (after a successful [`BlockMatrix::factorize_in_place`]).
    Factor,
    /// Neither: a factorization failed part way.
    Broken,
}

/// Where an ordered [`BlockMatrix`] puts its blocks, and the symbolic Cholesky of that order.
#[derive(Debug, Clone)]
struct Order {
    /// Storage position of each block.
    pos: Vec<u32>,
    /// The block at each storage position.
    block_at: Vec<u32>,
    /// The caller's scalar index of each stored scalar (shared with the [`Cholesky`] that solves in it).
    scalar: Arc<[u32]>,
    /// Whether the upper triangle is stored.
    upper: bool,
    /// faer's symbolic Cholesky of the order (none for a matrix factorized in place).
    symbolic: Option<Arc<SymbolicCholesky<u32>>>,
}

/// An index or count in the matrix's `u32` numbering, or the error that the system is too large for it.
fn index32(v: usize) -> Result<u32, SolveError> {
    u32::try_from(v).map_err(|_| {
        SolveError::LinearAlgebra(format!(
            "the linear system is too large: {v} entries exceed the 2³² that its indices hold"
        ))
    })
}

/// The distinct off-diagonal block pairs `(min, max)` of `pairs`, sorted.
fn off_diagonal_pairs(
    nb: usize,
    pairs: impl IntoIterator<Item = (usize, usize)>,
) -> Result<Vec<(u32, u32)>, SolveError> {
    index32(nb)?;
    let mut off: Vec<(u32, u32)> = Vec::new();
    for (a, b) in pairs {
        if a != b {
            off.push((a.min(b) as u32, a.max(b) as u32));
        }
    }
    off.sort_unstable();
    off.dedup();
    off.shrink_to_fit();
    Ok(off)
}

/// The stored arrays of a block pattern in one storage order and triangle.
struct Arrays {
    col_ptr: Vec<u32>,
    row_idx: Vec<u32>,
    pair_blocks: Vec<(u32, u32)>,
    col_pairs: Vec<u32>,
    pair_rel: Vec<u32>,
    /// Scalar offset of each storage position.
    soff: Vec<usize>,
}

/// Lay out the pattern with the off-diagonal pairs `off` (`(min, max)` in the caller's numbering), block
/// `block_at[p]` at storage position `p`, storing the upper triangle if `upper`.
fn arrays(
    block_dim: &[usize],
    off: &[(u32, u32)],
    pos: Option<&[u32]>,
    block_at: Option<&[u32]>,
    upper: bool,
) -> Result<Arrays, SolveError> {
    let nb = block_dim.len();
    let at = |p: usize| block_at.map_or(p, |b| b[p] as usize);
    let dim = |p: usize| block_dim[at(p)];
    // Stored off-diagonal pairs as (col, row) in storage positions, sorted.
    let mut stored: Vec<(u32, u32)> = off
        .iter()
        .map(|&(a, b)| {
            let (pa, pb) = match pos {
                Some(pos) => (pos[a as usize], pos[b as usize]),
                None => (a, b),
            };
            let (lo, hi) = (pa.min(pb), pa.max(pb));
            if upper { (hi, lo) } else { (lo, hi) }
        })
        .collect();
    if pos.is_some() || upper {
        stored.sort_unstable();
    }
    let mut pair_blocks = Vec::with_capacity(nb + stored.len());
    let mut col_pairs = Vec::with_capacity(nb + 1);
    let mut k = 0;
    for c in 0..nb as u32 {
        col_pairs.push(index32(pair_blocks.len())?);
        if !upper {
            pair_blocks.push((c, c));
        }
        while k < stored.len() && stored[k].0 == c {
            pair_blocks.push((stored[k].1, c));
            k += 1;
        }
        if upper {
            pair_blocks.push((c, c));
        }
    }
    col_pairs.push(index32(pair_blocks.len())?);
    drop(stored);
    let nnz: usize = pair_blocks
        .iter()
        .map(|&(r, c)| {
            let (dr, dc) = (dim(r as usize), dim(c as usize));
            if r == c { dc * (dc + 1) / 2 } else { dr * dc }
        })
        .sum();
    index32(nnz)?;
    let mut soff = Vec::with_capacity(nb);
    let mut n = 0;
    for p in 0..nb {
        soff.push(n);
        n += dim(p);
    }
    index32(n)?;
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::with_capacity(nnz);
    let mut pair_rel = vec![0u32; pair_blocks.len()];
    col_ptr.push(0);
    for c in 0..nb {
        let pairs = col_pairs[c] as usize..col_pairs[c + 1] as usize;
        let dc = dim(c);
        // Each column of the block holds the off-diagonal pairs' rows in the same places.
        let mut rel = 0;
        for p in pairs.clone() {
            let r = pair_blocks[p].0 as usize;
            if r == c {
                if upper {
                    pair_rel[p] = rel;
                }
            } else {
                pair_rel[p] = rel;
                rel += dim(r) as u32;
            }
        }
        for j in 0..dc {
            for p in pairs.clone() {
                let r = pair_blocks[p].0 as usize;
                let (first, last) = if r != c {
                    (soff[r], soff[r] + dim(r))
                } else if upper {
                    (soff[c], soff[c] + j + 1)
                } else {
                    (soff[c] + j, soff[c] + dc)
                };
                row_idx.extend(first as u32..last as u32);
            }
            col_ptr.push(row_idx.len() as u32);
        }
    }
    Ok(Arrays {
        col_ptr,
        row_idx,
        pair_blocks,
        col_pairs,
        pair_rel,
        soff,
    })
}

/// The elimination order of the blocks (AMD, or nested dissection for large graphs) as positions: the
/// position of each block and the block at each position.
fn block_order(block_dim: &[usize], off: &[(u32, u32)]) -> (Vec<u32>, Vec<u32>) {
    let nb = block_dim.len();
    let graph =
        super::ordering::BlockGraph::new(nb, || off.iter().map(|&(a, b)| (a as usize, b as usize)));
    let dims: Vec<u8> = block_dim.iter().map(|&d| d as u8).collect();
    let mut pos = vec![0u32; nb];
    for (k, &b) in super::ordering::block_order_of(graph, &dims)
        .iter()
        .enumerate()
    {
        pos[b as usize] = k as u32;
    }
    let mut block_at = vec![0u32; nb];
    for (b, &p) in pos.iter().enumerate() {
        block_at[p as usize] = b as u32;
    }
    (pos, block_at)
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
        // The scalar offsets are the prefix sums of the dimensions: blocks are stored in the given order.
        debug_assert!(
            offset
                .iter()
                .zip(block_dim)
                .zip(offset.iter().skip(1))
                .all(|((o, d), n)| o + d == *n)
        );
        let off = off_diagonal_pairs(block_dim.len(), pairs)?;
        let a = arrays(block_dim, &off, None, None, false)?;
        Ok(Self::from_arrays(block_dim, a, None))
    }

    /// The pattern of [`BlockMatrix::try_new`] stored in a fill-reducing order, with the symbolic Cholesky
    /// of that order (done here once: [`Cholesky::new`] takes it).
    pub fn try_new_ordered(
        block_dim: &[usize],
        offset: &[usize],
        pairs: impl IntoIterator<Item = (usize, usize)>,
    ) -> Result<Self, SolveError> {
        let off = off_diagonal_pairs(block_dim.len(), pairs)?;
        let (pos, block_at) = block_order(block_dim, &off);
        Self::ordered_from(block_dim, offset, off, pos, block_at)
    }

    /// The pattern of [`BlockMatrix::try_new`] in the same fill-reducing order, stored by block columns in
    /// its Cholesky factor's block pattern (fill included) and factorized in place
    /// ([`BlockMatrix::factorize_in_place`], [`super::in_place`]): one array for `Ω` and `L`. Where faer
    /// would choose its supernodal factorization (many operations per entry of `L`: large fill), the matrix
    /// of [`BlockMatrix::try_new_ordered`] instead, which faer factorizes into a separate `L`.
    pub fn try_new_in_place(
        block_dim: &[usize],
        offset: &[usize],
        pairs: impl IntoIterator<Item = (usize, usize)>,
    ) -> Result<Self, SolveError> {
        let nb = block_dim.len();
        let off = off_diagonal_pairs(nb, pairs)?;
        let (pos, block_at) = block_order(block_dim, &off);
        // The lower pattern by column position, then L's with the fill.
        let mut start = vec![0usize; nb + 1];
        for &(a, b) in &off {
            start[pos[a as usize].min(pos[b as usize]) as usize + 1] += 1;
        }
        for c in 0..nb {
            start[c + 1] += start[c];
        }
        let mut rows = vec![0u32; off.len()];
        let mut fill_at = start.clone();
        for &(a, b) in &off {
            let (pa, pb) = (pos[a as usize], pos[b as usize]);
            let c = pa.min(pb) as usize;
            rows[fill_at[c]] = pa.max(pb);
            fill_at[c] += 1;
        }
        drop(fill_at);
        let dim: Vec<u8> = block_at
            .iter()
            .map(|&b| block_dim[b as usize] as u8)
            .collect();
        let (col_pairs, pair_blocks) = super::in_place::fill(nb, &start, &rows);
        drop((start, rows));
        if super::in_place::prefers_supernodal(&dim, &col_pairs, &pair_blocks) {
            drop((col_pairs, pair_blocks));
            return Self::ordered_from(block_dim, offset, off, pos, block_at);
        }
        drop(off);
        index32(pair_blocks.len())?;
        let mut pair_rel = vec![0u32; pair_blocks.len()];
        let mut val_ptr = Vec::with_capacity(nb + 1);
        let mut len = 0usize;
        for c in 0..nb {
            val_ptr.push(len);
            let d = dim[c] as usize;
            let mut h = 0usize;
            for p in col_pairs[c] as usize + 1..col_pairs[c + 1] as usize {
                pair_rel[p] = index32(h)?;
                h += dim[pair_blocks[p].0 as usize] as usize;
            }
            len += d * (d + 1) / 2 + h * d;
        }
        val_ptr.push(len);
        let n: usize = block_dim.iter().sum();
        index32(n)?;
        let scalar = block_at
            .iter()
            .map(|&b| offset[b as usize] as u32)
            .collect();
        Ok(Self {
            n,
            col_ptr: Vec::new(),
            row_idx: Vec::new(),
            values: vec![0.0; len],
            pair_blocks,
            col_pairs,
            pair_rel,
            block_offset: Vec::new(),
            block_dim: dim,
            order: Some(Order {
                pos,
                block_at,
                scalar: Arc::from([]),
                upper: false,
                symbolic: None,
            }),
            blocked: Some(Blocked {
                val_ptr,
                scalar,
                state: Held::Matrix,
            }),
        })
    }

    /// The ordered matrix for faer's numeric factorization, blocks at the positions `pos`.
    fn ordered_from(
        block_dim: &[usize],
        offset: &[usize],
        off: Vec<(u32, u32)>,
        pos: Vec<u32>,
        block_at: Vec<u32>,
    ) -> Result<Self, SolveError> {
        // faer's symbolic analysis reads the upper triangle; its simplicial kernel factorizes from the
        // upper one too, its supernodal kernel from the lower one.
        let a = arrays(block_dim, &off, Some(&pos), Some(&block_at), true)?;
        let n: usize = block_dim.iter().sum();
        let pattern = SymbolicSparseColMatRef::new_checked(n, n, &a.col_ptr, None, &a.row_idx);
        let symbolic = factorize_symbolic_cholesky(
            pattern,
            Side::Upper,
            SymmetricOrdering::Identity,
            CholeskySymbolicParams::default(),
        )
        .map_err(|e| SolveError::LinearAlgebra(format!("{e:?}")))?;
        let upper = matches!(symbolic.raw(), SymbolicCholeskyRaw::Simplicial(_));
        let a = if upper {
            a
        } else {
            drop(a);
            arrays(block_dim, &off, Some(&pos), Some(&block_at), false)?
        };
        drop(off);
        let mut scalar = vec![0u32; n];
        for (p, &b) in block_at.iter().enumerate() {
            let b = b as usize;
            for j in 0..block_dim[b] {
                scalar[a.soff[p] + j] = (offset[b] + j) as u32;
            }
        }
        let order = Order {
            pos,
            block_at,
            scalar: scalar.into(),
            upper,
            symbolic: Some(Arc::new(symbolic)),
        };
        Ok(Self::from_arrays(block_dim, a, Some(order)))
    }

    fn from_arrays(block_dim: &[usize], a: Arrays, order: Option<Order>) -> Self {
        let n = a.col_ptr.len() - 1;
        let at = |p: usize| order.as_ref().map_or(p, |o| o.block_at[p] as usize);
        let block_dim = (0..block_dim.len())
            .map(|p| block_dim[at(p)] as u8)
            .collect();
        Self {
            n,
            values: vec![0.0; a.row_idx.len()],
            col_ptr: a.col_ptr,
            row_idx: a.row_idx,
            pair_blocks: a.pair_blocks,
            col_pairs: a.col_pairs,
            pair_rel: a.pair_rel,
            block_offset: a.soff.iter().map(|&o| o as u32).collect(),
            block_dim,
            order,
            blocked: None,
        }
    }

    /// The storage position of block `b`.
    #[inline]
    fn position(&self, b: usize) -> Option<usize> {
        match &self.order {
            Some(o) => o.pos.get(b).map(|&p| p as usize),
            None => (b < self.block_dim.len()).then_some(b),
        }
    }

    /// The block at storage position `p`.
    #[inline]
    fn block_at(&self, p: usize) -> usize {
        self.order.as_ref().map_or(p, |o| o.block_at[p] as usize)
    }

    /// The blocks in the order they are eliminated (the storage order): what another solver needs to
    /// factorize the same `L` (`examples/export_omega.rs`).
    pub fn elimination_order(&self) -> Vec<usize> {
        (0..self.num_blocks()).map(|p| self.block_at(p)).collect()
    }

    fn upper(&self) -> bool {
        self.order.as_ref().is_some_and(|o| o.upper)
    }

    /// The id of block pair `(a, b)` (either order) and whether the stored block is the transpose of `(a, b)`.
    pub fn pair(&self, a: usize, b: usize) -> Option<(usize, bool)> {
        let (pa, pb) = (self.position(a)?, self.position(b)?);
        // The stored block is (row, col) = (max, min) in the lower triangle, (min, max) in the upper one.
        let (r, c) = if self.upper() {
            (pa.min(pb), pa.max(pb))
        } else {
            (pa.max(pb), pa.min(pb))
        };
        let transposed = r != pa;
        let first = *self.col_pairs.get(c)? as usize;
        let last = *self.col_pairs.get(c + 1)? as usize;
        let rows = &self.pair_blocks[first..last];
        let k = rows.binary_search_by_key(&r, |&(r, _)| r as usize).ok()?;
        Some((first + k, transposed))
    }

    /// All stored block pairs `(row, col)` with `row ≥ col`, by column block (for a matrix factorized in
    /// place, the factor's fill too, whose blocks are zero in the matrix).
    pub fn block_pairs(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.pair_blocks.iter().map(|&(r, c)| {
            let (a, b) = (self.block_at(r as usize), self.block_at(c as usize));
            (a.max(b), a.min(b))
        })
    }

    /// The number of blocks (variables).
    pub fn num_blocks(&self) -> usize {
        self.block_dim.len()
    }

    /// The scalar dimension of each block, in the caller's block numbering.
    pub fn block_dims(&self) -> Vec<u8> {
        match &self.order {
            Some(o) => o.pos.iter().map(|&p| self.block_dim[p as usize]).collect(),
            None => self.block_dim.clone(),
        }
    }

    /// The number of stored block pairs.
    pub fn num_block_pairs(&self) -> usize {
        self.pair_blocks.len()
    }

    /// Set every stored entry to zero, keeping the pattern (before refilling).
    pub fn zero(&mut self) {
        self.values.iter_mut().for_each(|v| *v = 0.0);
        if let Some(b) = &mut self.blocked {
            b.state = Held::Matrix;
        }
    }

    /// The block-column view of a matrix factorized in place.
    fn columns(&self) -> Option<super::in_place::Columns<'_>> {
        let b = self.blocked.as_ref()?;
        Some(super::in_place::Columns {
            dim: &self.block_dim,
            col_pairs: &self.col_pairs,
            pairs: &self.pair_blocks,
            rel: &self.pair_rel,
            val_ptr: &b.val_ptr,
            scalar: &b.scalar,
        })
    }

    /// Entries of the Cholesky factor of a matrix stored in faer's fill-reducing order, from its symbolic
    /// analysis (`None` for one not stored so: its factorization orders it first).
    pub fn factor_len(&self) -> Option<usize> {
        self.order
            .as_ref()
            .and_then(|o| o.symbolic.as_ref())
            .map(|s| s.len_val())
    }

    /// Whether this matrix is factorized in place ([`BlockMatrix::try_new_in_place`]).
    pub fn factorizes_in_place(&self) -> bool {
        self.blocked.is_some()
    }

    /// Whether the values hold the matrix (always, unless it was factorized in place since the last
    /// [`BlockMatrix::zero`]): what scattering, damping and reading blocks need.
    pub fn holds_matrix(&self) -> bool {
        self.blocked
            .as_ref()
            .is_none_or(|b| b.state == Held::Matrix)
    }

    /// Whether the values stand for the matrix, as itself or as its factor `LLᵀ` (not after a failed
    /// factorization in place): what [`BlockMatrix::diagonal`] and [`BlockMatrix::multiply`] need.
    pub fn represents_matrix(&self) -> bool {
        self.blocked
            .as_ref()
            .is_none_or(|b| b.state != Held::Broken)
    }

    /// Factorize a matrix stored by block columns in place ([`super::in_place`]): its values become `L`. On
    /// failure returns the caller's scalar index of the pivot that was not positive.
    pub fn factorize_in_place(&mut self) -> Result<(), usize> {
        let Some(blocked) = self.blocked.take() else {
            return Err(0);
        };
        debug_assert_eq!(blocked.state, Held::Matrix);
        let cols = super::in_place::Columns {
            dim: &self.block_dim,
            col_pairs: &self.col_pairs,
            pairs: &self.pair_blocks,
            rel: &self.pair_rel,
            val_ptr: &blocked.val_ptr,
            scalar: &blocked.scalar,
        };
        let result = cols.factorize(&mut self.values);
        self.blocked = Some(Blocked {
            state: if result.is_ok() {
                Held::Factor
            } else {
                Held::Broken
            },
            ..blocked
        });
        result
    }

    /// Solve `A x = rhs` in place with the factor a successful [`BlockMatrix::factorize_in_place`] left.
    /// Returns `rhsᵀx` (as `‖L⁻¹rhs‖²`, from the forward substitution).
    pub fn solve_with_factor(&self, rhs: &mut [f64]) -> f64 {
        match self.columns() {
            Some(cols) if !self.holds_matrix() && self.represents_matrix() => {
                cols.solve(&self.values, rhs)
            }
            _ => {
                rhs.iter_mut().for_each(|v| *v = f64::NAN);
                f64::NAN
            }
        }
    }

    /// The row and column dimensions of pair `p` and whether it is a diagonal block.
    #[inline]
    fn pair_dims(&self, p: usize) -> (usize, usize, bool) {
        let (r, c) = self.pair_blocks[p];
        let dr = self.block_dim[r as usize] as usize;
        let dc = self.block_dim[c as usize] as usize;
        (dr, dc, r == c)
    }

    /// For each column `j` of pair `p`'s column block: the value index of the pair's first stored row there
    /// (for a lower diagonal block, of the row on the diagonal).
    #[inline]
    fn starts(&self, p: usize) -> [usize; 3] {
        let c = self.pair_blocks[p].1 as usize;
        let diagonal = self.pair_blocks[p].0 as usize == c;
        if let Some(cols) = self.columns() {
            if !diagonal {
                return cols.off_starts(p);
            }
            let mut starts = [0; 3];
            for (j, s) in starts
                .iter_mut()
                .enumerate()
                .take(self.block_dim[c] as usize)
            {
                *s = cols.diagonal_index(c, j, j);
            }
            return starts;
        }
        let dc = self.block_dim[c] as u32;
        let o = self.block_offset[c] as usize;
        let rel = self.pair_rel[p];
        // In the lower triangle, column j's part of the diagonal block (rows j..dc) comes first.
        let skip = !self.upper() && !diagonal;
        let mut starts = [0; 3];
        for (j, s) in starts.iter_mut().enumerate().take(dc as usize) {
            *s = (self.col_ptr[o + j] + rel + if skip { dc - j as u32 } else { 0 }) as usize;
        }
        starts
    }

    /// Value index of local entry `(i, j)`, `i ≥ j` (lower) or `i ≤ j` (upper), of a diagonal block.
    #[inline]
    fn diagonal_index(&self, starts: &[usize; 3], i: usize, j: usize) -> usize {
        if self.upper() {
            starts[j] + i
        } else {
            starts[j] + i - j
        }
    }

    /// Add `m` (rows of block `a`, columns of block `b`) to block `(a, b)` of the symmetric matrix.
    #[inline]
    pub fn add_block(&mut self, pair: (usize, bool), m: &[[f64; 3]; 3]) {
        let (p, transposed) = pair;
        let (dr, dc, diagonal) = self.pair_dims(p);
        let starts = self.starts(p);
        if diagonal {
            let upper = self.upper();
            for j in 0..dc {
                let rows = if upper { 0..j + 1 } else { j..dr };
                for i in rows {
                    let k = self.diagonal_index(&starts, i, j);
                    self.values[k] += m[i][j];
                }
            }
        } else {
            for j in 0..dc {
                let s = starts[j];
                for i in 0..dr {
                    self.values[s + i] += if transposed { m[j][i] } else { m[i][j] };
                }
            }
        }
    }

    /// Block `(a, b)` as a dense 3×3 (rows of `a`).
    pub fn get_block(&self, pair: (usize, bool)) -> [[f64; 3]; 3] {
        self.block_in(&self.values, pair)
    }

    /// For a matrix factorized in place, the selected inverse `(LLᵀ)⁻¹` on `L`'s pattern
    /// ([`super::in_place::Columns::selected_inverse`]): values in this matrix's layout, read with
    /// [`BlockMatrix::block_in`]. `None` unless the values hold the factor.
    pub fn selected_inverse(&self) -> Option<Vec<f64>> {
        let cols = self.columns()?;
        (!self.holds_matrix() && self.represents_matrix())
            .then(|| cols.selected_inverse(&self.values))
    }

    /// Block `(a, b)` of `values`, values in this matrix's layout (its own, or a selected inverse's), as a
    /// dense 3×3 (rows of `a`).
    pub fn block_in(&self, values: &[f64], pair: (usize, bool)) -> [[f64; 3]; 3] {
        let (p, transposed) = pair;
        let (dr, dc, diagonal) = self.pair_dims(p);
        let starts = self.starts(p);
        let upper = self.upper();
        let mut m = [[0.0; 3]; 3];
        for j in 0..dc {
            for i in 0..dr {
                let v = if diagonal {
                    let (ii, jj) = if (i >= j) != upper { (i, j) } else { (j, i) };
                    values[self.diagonal_index(&starts, ii, jj)]
                } else {
                    values[starts[j] + i]
                };
                if transposed { m[j][i] = v } else { m[i][j] = v }
            }
        }
        m
    }

    /// The caller's scalar of stored scalar `s`.
    #[inline]
    fn caller_scalar(&self, s: usize) -> usize {
        self.order.as_ref().map_or(s, |o| o.scalar[s] as usize)
    }

    /// Value index of stored scalar `s`'s diagonal entry: a column's first stored entry in the lower
    /// triangle, its last in the upper one (rows ascending).
    #[inline]
    fn diagonal_entry(&self, s: usize) -> usize {
        if self.upper() {
            self.col_ptr[s + 1] as usize - 1
        } else {
            self.col_ptr[s] as usize
        }
    }

    /// The scalar diagonal (after a factorization in place, `LLᵀ`'s).
    pub fn diagonal(&self) -> Vec<f64> {
        let mut d = vec![0.0; self.n];
        if let (Some(cols), Some(b)) = (self.columns(), &self.blocked) {
            match b.state {
                Held::Matrix => {
                    for (c, &o) in b.scalar.iter().enumerate() {
                        for j in 0..self.block_dim[c] as usize {
                            d[o as usize + j] = self.values[cols.diagonal_index(c, j, j)];
                        }
                    }
                }
                Held::Factor => cols.factor_diagonal(&self.values, &mut d),
                Held::Broken => d.iter_mut().for_each(|v| *v = f64::NAN),
            }
            return d;
        }
        for s in 0..self.n {
            d[self.caller_scalar(s)] = self.values[self.diagonal_entry(s)];
        }
        d
    }

    /// Set the scalar diagonal to `base[i] + lambda·scale(base[i])` (Levenberg-Marquardt damping; a `scale`
    /// of 1 is g2o's `λI`, the diagonal itself is Marquardt's scaling).
    pub fn set_damped_diagonal(&mut self, base: &[f64], lambda: f64, scale: impl Fn(f64) -> f64) {
        debug_assert!(self.holds_matrix());
        if let Some(b) = &self.blocked {
            for (c, &o) in b.scalar.iter().enumerate() {
                let d = self.block_dim[c] as usize;
                for j in 0..d {
                    let v = base[o as usize + j];
                    self.values[b.val_ptr[c] + super::in_place::packed(d, j)] =
                        v + lambda * scale(v);
                }
            }
            return;
        }
        for s in 0..self.n {
            let b = base[self.caller_scalar(s)];
            let k = self.diagonal_entry(s);
            self.values[k] = b + lambda * scale(b);
        }
    }

    /// The largest scalar diagonal entry (0 for an empty matrix): the scale of Levenberg-Marquardt's first `λ`.
    pub fn max_diagonal(&self) -> f64 {
        if let Some(cols) = self.columns() {
            return (0..self.block_dim.len())
                .flat_map(|c| (0..self.block_dim[c] as usize).map(move |j| (c, j)))
                .map(|(c, j)| self.values[cols.diagonal_index(c, j, j)])
                .fold(0.0, f64::max);
        }
        (0..self.n)
            .map(|s| self.values[self.diagonal_entry(s)])
            .fold(0.0, f64::max)
    }

    /// `y = A x` for the full symmetric matrix (after a factorization in place, `A = LLᵀ`: the matrix the
    /// factor stands for).
    pub fn multiply(&self, x: &[f64], y: &mut [f64]) {
        if let (Some(cols), Some(b)) = (self.columns(), &self.blocked) {
            match b.state {
                Held::Broken => y.iter_mut().for_each(|v| *v = f64::NAN),
                state => cols.multiply(&self.values, state == Held::Factor, x, y),
            }
            return;
        }
        y.iter_mut().for_each(|v| *v = 0.0);
        let scalar = self.order.as_ref().map(|o| &o.scalar[..]);
        let at = |s: usize| scalar.map_or(s, |m| m[s] as usize);
        for j in 0..self.n {
            let jj = at(j);
            for k in self.col_ptr[j] as usize..self.col_ptr[j + 1] as usize {
                let i = self.row_idx[k] as usize;
                let ii = at(i);
                let v = self.values[k];
                y[ii] += v * x[jj];
                if i != j {
                    y[jj] += v * x[ii];
                }
            }
        }
    }

    /// The stored triangle's pattern, in the storage order.
    fn symbolic(&self) -> SymbolicSparseColMatRef<'_, u32> {
        SymbolicSparseColMatRef::new_checked(self.n, self.n, &self.col_ptr, None, &self.row_idx)
    }

    /// Bytes held by the matrix's arrays (their capacities), the shared symbolic analysis excluded.
    pub fn heap_bytes(&self) -> usize {
        use std::mem::size_of;
        let order = self.order.as_ref().map_or(0, |o| {
            (o.pos.capacity() + o.block_at.capacity() + o.scalar.len()) * size_of::<u32>()
        });
        let blocked = self.blocked.as_ref().map_or(0, |b| {
            b.val_ptr.capacity() * size_of::<usize>() + b.scalar.capacity() * size_of::<u32>()
        });
        (self.col_ptr.capacity() + self.row_idx.capacity() + self.col_pairs.capacity())
            * size_of::<u32>()
            + self.values.capacity() * size_of::<f64>()
            + self.pair_blocks.capacity() * size_of::<(u32, u32)>()
            + (self.pair_rel.capacity() + self.block_offset.capacity()) * size_of::<u32>()
            + self.block_dim.capacity()
            + order
            + blocked
    }
}

/// Sparse Cholesky `Ω = LLᵀ` with the symbolic part (ordering, elimination tree, supernodes) computed once
/// and reused for every numeric factorization of the same pattern.
///
/// Of a matrix stored in a fill-reducing order ([`BlockMatrix::try_new_ordered`]) it takes the symbolic
/// analysis and factorizes the stored values directly with faer's simplicial or supernodal kernel; of any
/// other it computes an AMD ordering of the scalar pattern, and faer permutes a copy of the values into it at
/// each factorization.
///
/// `L` is held in the precision `T`: [`Cholesky`] (`f64`) for exact solves, [`Cholesky32`] (`f32`) for a
/// preconditioner of half the memory and bandwidth ([`super::mixed`]), whose solves take and give `f64`.
pub struct CholeskyOf<T: Precision> {
    symbolic: Arc<SymbolicCholesky<u32>>,
    l_values: Vec<T>,
    buffer: MemBuffer,
    factored: bool,
    /// For a matrix stored in the factor's order: the caller's scalar of each of the factor's unknowns.
    scalar: Option<Arc<[u32]>>,
    /// The size of `buffer`.
    buffer_bytes: usize,
    /// Threads of the numeric factorization ([`super::ordering::parallelism`]).
    par: Par,
    /// A right-hand side in the factor's order and precision: permuting in place follows the permutation's
    /// cycles, one cache miss after another (0.4 s each way for 3·10⁶ unknowns, where a gather into a
    /// second vector takes 0.02 s).
    permuted: Vec<T>,
}

/// The sparse Cholesky factorization in double precision: every exact solve.
pub type Cholesky = CholeskyOf<f64>;

/// The same in single precision: half the memory, a preconditioner only ([`super::mixed`]).
pub type Cholesky32 = CholeskyOf<f32>;

/// The scalar `L` is stored in: `f64`, or `f32` for a preconditioner.
pub trait Precision: faer::traits::RealField + Copy {
    /// `v` rounded to this precision.
    fn narrow(v: f64) -> Self;
    /// `self` as `f64`.
    fn widen(self) -> f64;
    /// `Ω`'s values in this precision (borrowed where they already are).
    fn values(v: &[f64]) -> std::borrow::Cow<'_, [Self]>;
}

impl Precision for f64 {
    fn narrow(v: f64) -> Self {
        v
    }
    fn widen(self) -> f64 {
        self
    }
    fn values(v: &[f64]) -> std::borrow::Cow<'_, [Self]> {
        std::borrow::Cow::Borrowed(v)
    }
}

impl Precision for f32 {
    fn narrow(v: f64) -> Self {
        v as f32
    }
    fn widen(self) -> f64 {
        f64::from(self)
    }
    fn values(v: &[f64]) -> std::borrow::Cow<'_, [Self]> {
        std::borrow::Cow::Owned(v.iter().map(|&x| x as f32).collect())
    }
}

impl<T: Precision> CholeskyOf<T> {
    /// Entries of the factor `L` (its fill included): the memory, and a measure of the work, of one
    /// numeric factorization.
    pub fn factor_len(&self) -> usize {
        self.l_values.len()
    }

    /// Bytes the factorization holds: `L`'s values, its symbolic structure's index arrays (the row indices
    /// and column or supernode pointers, and the permutation of an unordered matrix) and the work space.
    pub fn heap_bytes(&self) -> usize {
        let index = std::mem::size_of::<u32>();
        let symbolic = match self.symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => (s.col_ptr().len() + s.row_idx().len()) * index,
            SymbolicCholeskyRaw::Supernodal(s) => {
                (s.supernode_begin().len()
                    + s.col_ptr_for_row_idx().len()
                    + s.col_ptr_for_val().len()
                    + s.row_idx().len())
                    * index
            }
        };
        // An ordered matrix's scalar map is shared with it and counted there.
        let perm = self.symbolic.perm().map_or(0, |p| 2 * p.len() * index);
        (self.l_values.capacity() + self.permuted.capacity()) * std::mem::size_of::<T>()
            + symbolic
            + perm
            + self.buffer_bytes
    }

    /// The symbolic factorization of `matrix`'s pattern; the numbers are factored later. A matrix stored in
    /// its fill-reducing order brings its own analysis; any other is ordered on its blocks
    /// ([`super::ordering::fill_reducing`]: AMD, or nested dissection for large graphs).
    pub fn new(matrix: &BlockMatrix) -> Result<Self, SolveError> {
        match &matrix.order {
            Some(_) => Self::with_ordering(matrix, None),
            None => Self::with_ordering(matrix, Some(&super::ordering::fill_reducing(matrix))),
        }
    }

    /// The symbolic factorization of an unordered `matrix` with a given fill-reducing permutation of its
    /// scalars (`None`, or one that is not a permutation of them: faer's AMD on the scalar pattern). A
    /// matrix stored in its own order keeps that order's analysis.
    pub fn with_ordering(
        matrix: &BlockMatrix,
        perm: Option<&super::ordering::Permutation>,
    ) -> Result<Self, SolveError> {
        if let Some(o) = &matrix.order {
            let Some(symbolic) = &o.symbolic else {
                return Err(SolveError::LinearAlgebra(
                    "this matrix is factorized in place, not by faer".into(),
                ));
            };
            return Self::build(matrix, symbolic.clone(), Some(o.scalar.clone()));
        }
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
        Self::build(matrix, Arc::new(symbolic), None)
    }

    /// The factorization's storage for `symbolic`; `scalar`: the matrix is stored in the factor's order.
    fn build(
        matrix: &BlockMatrix,
        symbolic: Arc<SymbolicCholesky<u32>>,
        scalar: Option<Arc<[u32]>>,
    ) -> Result<Self, SolveError> {
        let par = super::ordering::parallelism(symbolic.len_val());
        let factor_req = match (&scalar, symbolic.raw()) {
            (None, _) => symbolic.factorize_numeric_llt_scratch::<T>(par, Default::default()),
            (Some(_), SymbolicCholeskyRaw::Simplicial(_)) => {
                simplicial::factorize_simplicial_numeric_llt_scratch::<u32, T>(matrix.n)
            }
            (Some(_), SymbolicCholeskyRaw::Supernodal(s)) => {
                supernodal::factorize_supernodal_numeric_llt_scratch::<u32, T>(
                    s,
                    par,
                    Default::default(),
                )
            }
        };
        let req = factor_req.or(symbolic.solve_in_place_scratch::<T>(1, par));
        let l_values = vec![T::narrow(0.0); symbolic.len_val()];
        Ok(Self {
            buffer_bytes: req.size_bytes(),
            symbolic,
            l_values,
            buffer: MemBuffer::try_new(req).map_err(|_| {
                SolveError::LinearAlgebra("out of memory for the factorization".into())
            })?,
            factored: false,
            scalar,
            par,
            permuted: Vec::new(),
        })
    }

    /// Numeric factorization. On failure returns the scalar index (in the matrix's own numbering) of the
    /// pivot that was not positive: an unknown the system does not constrain.
    pub fn factorize(&mut self, matrix: &BlockMatrix) -> Result<(), usize> {
        self.factored = false;
        let values = T::values(&matrix.values);
        let a = SparseColMatRef::new(matrix.symbolic(), &values[..]);
        let stack = MemStack::new(&mut self.buffer);
        let res = match (&self.scalar, self.symbolic.raw()) {
            (None, _) => self
                .symbolic
                .factorize_numeric_llt::<T>(
                    &mut self.l_values,
                    a,
                    Side::Lower,
                    Default::default(),
                    self.par,
                    stack,
                    Default::default(),
                )
                .map(|_| ()),
            (Some(_), SymbolicCholeskyRaw::Simplicial(s)) => {
                simplicial::factorize_simplicial_numeric_llt::<u32, T>(
                    &mut self.l_values,
                    a,
                    Default::default(),
                    s,
                    stack,
                )
                .map(|_| ())
            }
            (Some(_), SymbolicCholeskyRaw::Supernodal(s)) => {
                supernodal::factorize_supernodal_numeric_llt::<u32, T>(
                    &mut self.l_values,
                    a,
                    Default::default(),
                    s,
                    self.par,
                    stack,
                    Default::default(),
                )
                .map(|_| ())
            }
        };
        match res {
            Ok(()) => {
                self.factored = true;
                Ok(())
            }
            Err(DenseLltError::NonPositivePivot { index }) => {
                let index = index.min(matrix.n.saturating_sub(1));
                Err(match (&self.scalar, self.symbolic.perm()) {
                    (Some(s), _) => s[index] as usize,
                    (None, Some(p)) => p.arrays().0[index] as usize,
                    (None, None) => index,
                })
            }
        }
    }

    /// The symbolic factorization (ordering, simplicial or supernodal structure) and the values of `L` from
    /// the last successful [`Cholesky::factorize`]: what selected inversion ([`super::covariance`]) reads.
    pub fn factor(&self) -> Option<(&SymbolicCholesky<u32>, &[T])> {
        self.factored
            .then_some((&*self.symbolic, &self.l_values[..]))
    }

    /// For each unknown in the matrix's numbering, its index in the factor's numbering.
    pub fn factor_positions(&self) -> Vec<usize> {
        let n = self.symbolic.nrows();
        match (&self.scalar, self.symbolic.perm()) {
            (Some(s), _) => {
                let mut inv = vec![0; n];
                for (p, &i) in s.iter().enumerate() {
                    inv[i as usize] = p;
                }
                inv
            }
            (None, Some(p)) => p.arrays().1.iter().map(|&i| i as usize).collect(),
            (None, None) => (0..n).collect(),
        }
    }

    /// Solve `Ω x = rhs` in place with the last factorization (in `T`'s precision).
    pub fn solve_in_place(&mut self, rhs: &mut [f64]) {
        debug_assert!(self.factored);
        let n = rhs.len();
        let llt = faer::sparse::linalg::cholesky::LltRef::<'_, u32, T>::new(
            &self.symbolic,
            &self.l_values,
        );
        // Into the factor's order and precision, and back. (faer permutes an unordered matrix's
        // right-hand side itself.)
        let x = &mut self.permuted;
        x.clear();
        match &self.scalar {
            Some(s) => x.extend(s.iter().map(|&i| T::narrow(rhs[i as usize]))),
            None => x.extend(rhs.iter().map(|&v| T::narrow(v))),
        }
        let mat = MatMut::from_column_major_slice_mut(x, n, 1);
        llt.solve_in_place_with_conj(Conj::No, mat, Par::Seq, MemStack::new(&mut self.buffer));
        match &self.scalar {
            Some(s) => {
                for (&i, &v) in s.iter().zip(x.iter()) {
                    rhs[i as usize] = v.widen();
                }
            }
            None => {
                for (r, &v) in rhs.iter_mut().zip(x.iter()) {
                    *r = v.widen();
                }
            }
        }
    }
}

/// The linearized problem: `Ω` and `b = Σ JᵀWe` (so `ξ = −b`) over one layout.
pub struct LinearSystem {
    /// Which block each variable occupies.
    pub layout: Layout,
    /// `Ω = Σ JᵀWJ`, the lower triangle (for a system factorized in place, its factor `L` after a
    /// factorization, until the next linearization).
    pub omega: BlockMatrix,
    /// The gradient `b = Σ JᵀWe` (`ξ = −b`), one entry per scalar unknown (the solver's driver moves it
    /// out as `ξ` after each linearization, leaving it empty).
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
        Self::build(problem, layout, active, Storage::Plain)
    }

    /// [`LinearSystem::with_factors`] with `Ω` stored in its fill-reducing order and its symbolic Cholesky
    /// done ([`BlockMatrix::try_new_ordered`]): for a solver that factorizes the full system.
    pub fn for_cholesky(
        problem: &Problem,
        layout: Layout,
        active: Vec<bool>,
    ) -> Result<Self, SolveError> {
        Self::build(problem, layout, active, Storage::Ordered)
    }

    /// [`LinearSystem::for_cholesky`] with `Ω` stored in its factor's block pattern, to be factorized in
    /// place ([`BlockMatrix::try_new_in_place`]; faer's layout where its supernodal kernel would be used):
    /// for the solver's own full Cholesky, where `Ω` is rebuilt from the factors whenever it is needed
    /// again after a factorization.
    pub fn in_place(
        problem: &Problem,
        layout: Layout,
        active: Vec<bool>,
    ) -> Result<Self, SolveError> {
        Self::build(problem, layout, active, Storage::InPlace)
    }

    fn build(
        problem: &Problem,
        layout: Layout,
        active: Vec<bool>,
        storage: Storage,
    ) -> Result<Self, SolveError> {
        let omega = pattern(problem, &layout, &active, storage)?;
        let mut count = 0;
        for (_, f) in active_factors(problem, &active) {
            let free = free_blocks(f, &layout)
                .iter()
                .filter(|&&b| b != NONE)
                .count();
            count += free * (free + 1) / 2;
        }
        let mut slots = Vec::with_capacity(count);
        for (_, f) in active_factors(problem, &active) {
            let block = free_blocks(f, &layout);
            for v in 0..MAX_VARS {
                for u in v..MAX_VARS {
                    if block[v] != NONE && block[u] != NONE {
                        let (p, t) = omega.pair(block[v], block[u]).expect("pair registered");
                        slots.push(slot(p, t)?);
                    }
                }
            }
        }
        Ok(Self {
            layout,
            omega,
            // Sized by the first linearization.
            b: Vec::new(),
            slots,
            active,
            weight_seen: Vec::new(),
        })
    }

    /// Bytes held by the system's own arrays (capacities): `Ω`, `b`, the slots, the layout, the masks. What
    /// a solve holds beside the problem, the factor and the step policy's vectors.
    pub fn heap_bytes(&self) -> usize {
        use std::mem::size_of;
        let l = &self.layout;
        self.omega.heap_bytes()
            + self.b.capacity() * size_of::<f64>()
            + self.slots.capacity() * size_of::<u32>()
            + self.active.capacity()
            + self.weight_seen.capacity() * size_of::<f32>()
            + (l.pose_block.capacity() + l.landmark_block.capacity() + l.bias_block.capacity())
                * size_of::<usize>()
            + l.block_var.capacity() * size_of::<Var>()
            + l.offset.capacity() * size_of::<usize>()
    }

    /// The factors a robust solve should factorize next: every factor whose weight at the last linearization
    /// is at least [`WEIGHT_IN`], or that is in the system and still weighs [`WEIGHT_OUT`] or more, and for
    /// each variable at least its heaviest factor (so that no variable loses all its factors). `None` when
    /// the present pattern will do: no left-out factor came back, and fewer than 1 % of the factors could
    /// leave. Factors below [`WEIGHT_IN`] change a step by about that fraction; the accept test still
    /// counts their cost.
    ///
    /// While the run goes on (`strict` false), factors that come back weighing less than [`WEIGHT_SOON`]
    /// wait until one heavier comes back or the run would stop: in a warm start a few dozen such factors
    /// come back per iteration, each time for the price of a re-analysis (city10000 with 50 % false
    /// closures: ten of its 22), and they change the step by less than 1e-3 of their own pull. Before the
    /// run may stop, the pattern is checked with `strict` true, so the optimum holds every factor from
    /// [`WEIGHT_IN`] up.
    pub fn next_pattern(&self, problem: &Problem, strict: bool) -> Option<Vec<bool>> {
        let w = &self.weight_seen;
        if w.is_empty() {
            return None;
        }
        // The empty pattern a robust solve starts with is always replaced, as if it held every factor.
        let empty = !self.active.is_empty() && self.active.iter().all(|a| !a);
        let soon = if strict { WEIGHT_IN } else { WEIGHT_SOON };
        let returning = (0..w.len()).any(|k| !self.is_active(k) && w[k] >= soon);
        let leaving = (0..w.len())
            .filter(|&k| self.is_active(k) && w[k] < WEIGHT_OUT)
            .count();
        if !empty && !returning && (leaving == 0 || leaving * 100 < w.len()) {
            return None;
        }
        // The empty pattern stands for all factors: they leave as they would leave a full one.
        let mut mask: Vec<bool> = (0..w.len())
            .map(|k| w[k] >= WEIGHT_IN || ((empty || self.is_active(k)) && w[k] >= WEIGHT_OUT))
            .collect();
        keep_every_variable(problem, &self.layout, w, &mut mask);
        Some(mask)
    }

    /// Whether a factor left out of the system weighs [`WEIGHT_IN`] or more at the last [`Self::weigh`]:
    /// then the present pattern's optimum is not the problem's.
    pub fn lacks_weighing_factor(&self) -> bool {
        let w = &self.weight_seen;
        (0..w.len()).any(|k| !self.is_active(k) && w[k] >= WEIGHT_IN)
    }

    /// The weights seen at the last [`Self::weigh`], to carry over to a rebuilt system.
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

    /// In a robust solve, every factor's weight at `values` (from its residual alone), for
    /// [`LinearSystem::next_pattern`] to decide the pattern before the linearization fills it.
    /// `chi2`, when given, holds each factor's χ² at `values` (one residual pass saved).
    pub fn weigh(
        &mut self,
        problem: &Problem,
        values: &Values,
        robust: &RobustConfig,
        weights: &FactorWeights,
        chi2: Option<&[f64]>,
    ) {
        if robust.is_plain() {
            return;
        }
        self.weight_seen.resize(problem.factors.len(), 0.0);
        for (k, (f, w)) in problem
            .factors
            .iter()
            .zip(&mut self.weight_seen)
            .enumerate()
        {
            let s = chi2.map_or_else(|| f.chi2(values), |c| c[k]);
            *w = robust::term(robust, weights, k, f, s).w_h as f32;
        }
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
        self.b.clear();
        self.b.resize(self.layout.n, 0.0);
        let mut chi2 = 0.0;
        let mut slot = 0;
        for (k, f) in active_factors(problem, &self.active) {
            let lin = f.linearize(values);
            let s = f.information().mahalanobis2(&lin.e);
            let t = robust::term(robust, weights, k, f, s);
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

    /// `ξ = −Σ JᵀΩe` at `values` for plain least squares, `Ω` left as it is (the factorization it may hold
    /// stays): one pass over the active factors.
    pub fn gradient(&self, problem: &Problem, values: &Values) -> Vec<f64> {
        let mut xi = vec![0.0; self.layout.n];
        for (_, f) in active_factors(problem, &self.active) {
            let lin = f.linearize(values);
            let info = f.information().m();
            for (v, var) in lin.vars[..lin.nvars].iter().enumerate() {
                let Some(block) = self.layout.block(*var) else {
                    continue;
                };
                let o = self.layout.offset[block];
                let (_, g) = jt_omega(&lin.jac[v], &info, &lin.e);
                for c in 0..var.dim() {
                    xi[o + c] -= g[c];
                }
            }
        }
        xi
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
    let omega =
        pattern(problem, &layout, &[], Storage::Plain).expect("fewer than 2³² stored entries");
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
/// How a [`LinearSystem`] stores `Ω`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Storage {
    /// In the layout's order.
    Plain,
    /// In a fill-reducing order, for faer's factorization ([`BlockMatrix::try_new_ordered`]).
    Ordered,
    /// In a fill-reducing order by block columns, factorized in place where faer would not go supernodal
    /// ([`BlockMatrix::try_new_in_place`]).
    InPlace,
}

fn pattern(
    problem: &Problem,
    layout: &Layout,
    active: &[bool],
    storage: Storage,
) -> Result<BlockMatrix, SolveError> {
    let pairs = active_factors(problem, active).flat_map(|(_, f)| {
        let block = free_blocks(f, layout);
        (0..MAX_VARS).flat_map(move |v| {
            (v + 1..MAX_VARS)
                .filter(move |&u| block[v] != NONE && block[u] != NONE)
                .map(move |u| (block[v], block[u]))
        })
    });
    let dims: Vec<usize> = (0..layout.block_var.len()).map(|b| layout.dim(b)).collect();
    match storage {
        Storage::Plain => BlockMatrix::try_new(&dims, &layout.offset, pairs),
        Storage::Ordered => BlockMatrix::try_new_ordered(&dims, &layout.offset, pairs),
        Storage::InPlace => BlockMatrix::try_new_in_place(&dims, &layout.offset, pairs),
    }
}

/// A factor outside the system comes back when its weight reaches this.
pub const WEIGHT_IN: f32 = 1e-5;
/// A factor coming back with at least this weight is let in at once ([`LinearSystem::next_pattern`]).
pub const WEIGHT_SOON: f32 = 1e-3;
/// A factor in the system may leave when its weight falls below this.
pub const WEIGHT_OUT: f32 = 1e-6;

/// The bit of a slot that says its stored block is the transpose of the factor's `(v, u)` block.
const TRANSPOSED: u32 = 1 << 31;

/// A slot: pair id `p`, and whether the stored block is transposed.
fn slot(p: usize, transposed: bool) -> Result<u32, SolveError> {
    let p = index32(p)?;
    if p & TRANSPOSED != 0 {
        return Err(SolveError::LinearAlgebra(format!(
            "the linear system is too large: {p} block pairs exceed the 2³¹ that its slots hold"
        )));
    }
    Ok(if transposed { p | TRANSPOSED } else { p })
}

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

/// One variable's `JᵀΩ` (rows: the variable's coordinates) and `JᵀΩe`. The products run over all three rows
/// and columns: `Ω`'s entries outside its `d × d` block are zero and a Jacobian's columns past its variable's
/// dimension are never read back, so the extra terms add exact zeros (the same sums bit for bit) while every
/// loop has a constant trip count and unrolls.
#[inline]
fn jt_omega(jac: &[[f64; 3]; 3], info: &[[f64; 3]; 3], e: &[f64; 3]) -> ([[f64; 3]; 3], [f64; 3]) {
    let mut jo = [[0.0; 3]; 3];
    let mut g = [0.0; 3];
    for c in 0..3 {
        for k in 0..3 {
            let mut s = 0.0;
            for r in 0..3 {
                s += jac[r][c] * info[r][k];
            }
            jo[c][k] = s;
            g[c] += s * e[k];
        }
    }
    (jo, g)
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
    let info = f.information().m();
    let mut block = [NONE; MAX_VARS];
    for (b, v) in block.iter_mut().zip(&lin.vars[..lin.nvars]) {
        *b = layout.block(*v).unwrap_or(NONE);
    }
    let w = t.w_h;
    // JᵀW for each variable: (var dim × d), and g_v = (JᵀΩe)_v for the switch's rank-one term.
    let mut jtw = [[[0.0; 3]; 3]; MAX_VARS];
    let mut g = [[0.0; 3]; MAX_VARS];
    for v in 0..lin.nvars {
        if block[v] == NONE {
            continue;
        }
        // (JᵀΩ)_v once: JᵀW = w_h·JᵀΩ and g_v = JᵀΩe both come from it.
        let jo;
        (jo, g[v]) = jt_omega(&lin.jac[v], &info, &lin.e);
        for c in 0..3 {
            for k in 0..3 {
                jtw[v][c][k] = w * jo[c][k];
            }
        }
        // b_v += w_b · JᵀΩe
        let o = layout.offset[block[v]];
        for c in 0..lin.vars[v].dim() {
            b[o + c] += t.w_b * g[v][c];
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
            let mut h = [[0.0; 3]; 3];
            let t_rank1 = t.rank1;
            for i in 0..3 {
                for j in 0..3 {
                    let mut t = 0.0;
                    for k in 0..3 {
                        t += jtw[v][i][k] * lin.jac[u][k][j];
                    }
                    h[i][j] = t - t_rank1 * g[v][i] * g[u][j];
                }
            }
            // The stored block is (max, min): transposed when v's block comes first.
            let s = slot[used];
            omega.add_block(((s & !TRANSPOSED) as usize, s & TRANSPOSED != 0), &h);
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
    fn ordered_matrix_matches_the_unordered_one() {
        // A cycle of five blocks of mixed size, one chord: every method agrees in the caller's numbering.
        let dims = [3, 2, 3, 1, 3];
        let offs = [0, 3, 5, 8, 9];
        let pairs = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 0), (1, 4)];
        let mut a = BlockMatrix::new(&dims, &offs, pairs);
        let mut b = BlockMatrix::try_new_ordered(&dims, &offs, pairs).unwrap();
        assert!(b.order.is_some());
        let mut k = 0.5;
        for (r, c) in pairs.iter().copied().chain((0..5).map(|i| (i, i))) {
            let mut m = [[0.0; 3]; 3];
            for (i, row) in m.iter_mut().enumerate().take(dims[r]) {
                for (j, v) in row.iter_mut().enumerate().take(dims[c]) {
                    *v = if r == c {
                        if i == j {
                            10.0 + k
                        } else {
                            0.1 * (i + j) as f64
                        }
                    } else {
                        k * (1.0 + i as f64 - 0.5 * j as f64) * 0.1
                    };
                }
            }
            k += 0.25;
            a.add_block(a.pair(r, c).unwrap(), &m);
            b.add_block(b.pair(r, c).unwrap(), &m);
            assert_eq!(
                a.get_block(a.pair(c, r).unwrap()),
                b.get_block(b.pair(c, r).unwrap())
            );
        }
        assert_eq!(a.diagonal(), b.diagonal());
        let mut pa: Vec<_> = a.block_pairs().collect();
        let mut pb: Vec<_> = b.block_pairs().collect();
        pa.sort_unstable();
        pb.sort_unstable();
        assert_eq!(pa, pb);
        let x: Vec<f64> = (0..12).map(|i| (i as f64).cos()).collect();
        let (mut ya, mut yb) = (vec![0.0; 12], vec![0.0; 12]);
        a.multiply(&x, &mut ya);
        b.multiply(&x, &mut yb);
        for i in 0..12 {
            assert!((ya[i] - yb[i]).abs() < 1e-12);
        }
        let (mut ca, mut cb) = (Cholesky::new(&a).unwrap(), Cholesky::new(&b).unwrap());
        ca.factorize(&a).unwrap();
        cb.factorize(&b).unwrap();
        let (mut xa, mut xb) = (ya.clone(), ya.clone());
        ca.solve_in_place(&mut xa);
        cb.solve_in_place(&mut xb);
        for i in 0..12 {
            assert!((xa[i] - x[i]).abs() < 1e-9 && (xb[i] - x[i]).abs() < 1e-9);
        }
        // A failed pivot is named in the caller's numbering: block 4 (scalars 9–11) made indefinite.
        let mut d = b.diagonal();
        d[9..].iter_mut().for_each(|v| *v = -1.0);
        b.set_damped_diagonal(&d, 0.0, |_| 1.0);
        let e = cb.factorize(&b).unwrap_err();
        assert!((9..12).contains(&e), "{e}");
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
