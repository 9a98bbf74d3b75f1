//! How a pattern becomes [`BlockMatrix`] storage: in the caller's order, in a fill-reducing order with
//! faer's symbolic analysis (decision 29), or by block columns in its factor's pattern, fill included,
//! to be factorized in place (decisions 31 and 50).

use super::layout::{Arrays, arrays, block_order, lower_pattern, off_diagonal_pairs, positions};
use super::{BlockMatrix, Blocked, Held, Order, index32};
use crate::solve::SolveError;
use faer::Side;
use faer::sparse::SymbolicSparseColMatRef;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, SymbolicCholeskyRaw, SymmetricOrdering, factorize_symbolic_cholesky,
};
use std::sync::Arc;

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
    /// of that order (done here once: [`crate::solve::cholesky::Cholesky::new`] takes it).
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
    /// ([`BlockMatrix::factorize_in_place`], [`crate::solve::in_place`]): one array for `Ω` and `L`. Where faer
    /// would choose its supernodal factorization (many operations per entry of `L`: large fill), the matrix
    /// of [`BlockMatrix::try_new_ordered`] instead, which faer factorizes into a separate `L`.
    pub fn try_new_in_place(
        block_dim: &[usize],
        offset: &[usize],
        pairs: impl IntoIterator<Item = (usize, usize)>,
    ) -> Result<Self, SolveError> {
        Self::try_new_in_place_in_order(block_dim, offset, pairs, None)
    }

    /// [`BlockMatrix::try_new_in_place`] in place whatever faer would choose: for measuring the two
    /// kernels side by side (`examples/factor_timing.rs`).
    pub fn try_new_in_place_forced(
        block_dim: &[usize],
        offset: &[usize],
        pairs: impl IntoIterator<Item = (usize, usize)>,
    ) -> Result<Self, SolveError> {
        Self::in_place_or_ordered(block_dim, offset, pairs, None, true)
    }

    /// [`BlockMatrix::try_new_in_place`] in a given elimination order of the blocks (`order[k]`: the
    /// block eliminated `k`-th); `None`, or one that is not a permutation of the blocks: its own.
    pub fn try_new_in_place_in_order(
        block_dim: &[usize],
        offset: &[usize],
        pairs: impl IntoIterator<Item = (usize, usize)>,
        order: Option<&[u32]>,
    ) -> Result<Self, SolveError> {
        Self::in_place_or_ordered(block_dim, offset, pairs, order, false)
    }

    fn in_place_or_ordered(
        block_dim: &[usize],
        offset: &[usize],
        pairs: impl IntoIterator<Item = (usize, usize)>,
        order: Option<&[u32]>,
        force: bool,
    ) -> Result<Self, SolveError> {
        let nb = block_dim.len();
        let off = off_diagonal_pairs(nb, pairs)?;
        let (pos, block_at) = match order.and_then(|o| positions(o, nb)) {
            Some(pos) => (pos, order.map_or_else(Vec::new, <[u32]>::to_vec)),
            None => block_order(block_dim, &off),
        };
        // The lower pattern by column position, then L's with the fill.
        let (start, rows) = lower_pattern(nb, &off, &pos);
        let dim: Vec<u8> = block_at
            .iter()
            .map(|&b| block_dim[b as usize] as u8)
            .collect();
        let (col_pairs, pair_blocks) = crate::solve::in_place::fill(nb, &start, &rows);
        drop((start, rows));
        if !force && crate::solve::in_place::prefers_supernodal(&dim, &col_pairs, &pair_blocks) {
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
}
