//! `Ω`'s storage: a symmetric block matrix with a fixed pattern, in the caller's order, in a fill-reducing
//! order with faer's symbolic analysis, or by block columns in its factor's pattern to be factorized in
//! place ([`super::in_place`]). Every method speaks the caller's block and scalar numbering.

use super::SolveError;
use faer::Side;
use faer::sparse::SymbolicSparseColMatRef;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use std::sync::Arc;

mod scatter;
pub use scatter::Scatter;

/// A symmetric block matrix with a fixed pattern, stored as one triangle of a scalar CSC matrix.
///
/// Indices are `u32` (faer's sparse Cholesky is generic over the index type): half the memory of `usize` for
/// the pattern and for everything the symbolic factorization derives from it.
///
/// A matrix built with [`BlockMatrix::try_new_ordered`] stores its blocks in a fill-reducing order (AMD on the
/// block pattern) and the triangle faer's numeric factorization reads (upper for the simplicial kernel, lower
/// for the supernodal one), with that order's symbolic Cholesky: [`super::cholesky::Cholesky`] then factorizes the stored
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

/// What [`BlockMatrix::stored_order`] gives: faer's analysis of the storage order (if any) and the caller's
/// scalar of each stored one.
pub(super) type StoredOrder<'a> = (Option<&'a Arc<SymbolicCholesky<u32>>>, &'a Arc<[u32]>);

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
pub(super) fn index32(v: usize) -> Result<u32, SolveError> {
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
    let at = |p: usize| block_at.map_or(p, |b| b[p] as usize);
    let dim = |p: usize| block_dim[at(p)];
    let (pair_blocks, col_pairs) = block_columns(block_dim.len(), off, pos, upper)?;
    let nnz: usize = pair_blocks
        .iter()
        .map(|&(r, c)| {
            let (dr, dc) = (dim(r as usize), dim(c as usize));
            if r == c { dc * (dc + 1) / 2 } else { dr * dc }
        })
        .sum();
    index32(nnz)?;
    let mut soff = Vec::with_capacity(block_dim.len());
    let mut n = 0;
    for p in 0..block_dim.len() {
        soff.push(n);
        n += dim(p);
    }
    index32(n)?;
    let blocks = Blocks {
        pair_blocks: &pair_blocks,
        col_pairs: &col_pairs,
        soff: &soff,
        dim: &dim,
        upper,
    };
    let (col_ptr, row_idx, pair_rel) = blocks.scalar_pattern(n, nnz);
    Ok(Arrays {
        col_ptr,
        row_idx,
        pair_blocks,
        col_pairs,
        pair_rel,
        soff,
    })
}

/// Each stored pair `(row, col)`, column by column, and where each column's pairs start.
type BlockColumns = (Vec<(u32, u32)>, Vec<u32>);

/// The stored pairs `(row, col)` in storage positions, column by column with the diagonal first (last
/// when `upper`), and where each column's pairs start.
fn block_columns(
    nb: usize,
    off: &[(u32, u32)],
    pos: Option<&[u32]>,
    upper: bool,
) -> Result<BlockColumns, SolveError> {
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
    Ok((pair_blocks, col_pairs))
}

/// The block columns of [`arrays`], read to lay out the scalar pattern.
struct Blocks<'a, D: Fn(usize) -> usize> {
    pair_blocks: &'a [(u32, u32)],
    col_pairs: &'a [u32],
    soff: &'a [usize],
    dim: &'a D,
    upper: bool,
}

impl<D: Fn(usize) -> usize> Blocks<'_, D> {
    /// The scalar CSC pattern (`n` columns, `nnz` entries: column pointers and row indices) and each
    /// off-diagonal pair's first row within its block column's stack of rows.
    fn scalar_pattern(&self, n: usize, nnz: usize) -> (Vec<u32>, Vec<u32>, Vec<u32>) {
        let (dim, upper) = (self.dim, self.upper);
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::with_capacity(nnz);
        let mut pair_rel = vec![0u32; self.pair_blocks.len()];
        col_ptr.push(0);
        for c in 0..self.col_pairs.len() - 1 {
            let pairs = self.col_pairs[c] as usize..self.col_pairs[c + 1] as usize;
            let dc = dim(c);
            // Each column of the block holds the off-diagonal pairs' rows in the same places.
            let mut rel = 0;
            for p in pairs.clone() {
                let r = self.pair_blocks[p].0 as usize;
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
                    let r = self.pair_blocks[p].0 as usize;
                    let (first, last) = if r != c {
                        (self.soff[r], self.soff[r] + dim(r))
                    } else if upper {
                        (self.soff[c], self.soff[c] + j + 1)
                    } else {
                        (self.soff[c] + j, self.soff[c] + dc)
                    };
                    row_idx.extend(first as u32..last as u32);
                }
                col_ptr.push(row_idx.len() as u32);
            }
        }
        (col_ptr, row_idx, pair_rel)
    }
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

/// The lower triangle of the pattern of `off` with the blocks at positions `pos`, by column position: each
/// column's first entry in `rows` (`start`, `nb + 1` of them) and the row position of each entry.
fn lower_pattern(nb: usize, off: &[(u32, u32)], pos: &[u32]) -> (Vec<usize>, Vec<u32>) {
    let mut start = vec![0usize; nb + 1];
    for &(a, b) in off {
        start[pos[a as usize].min(pos[b as usize]) as usize + 1] += 1;
    }
    for c in 0..nb {
        start[c + 1] += start[c];
    }
    let mut rows = vec![0u32; off.len()];
    let mut fill_at = start.clone();
    for &(a, b) in off {
        let (pa, pb) = (pos[a as usize], pos[b as usize]);
        let c = pa.min(pb) as usize;
        rows[fill_at[c]] = pa.max(pb);
        fill_at[c] += 1;
    }
    (start, rows)
}

/// The position of each block in `order`, when `order` is a permutation of `nb` blocks.
fn positions(order: &[u32], nb: usize) -> Option<Vec<u32>> {
    if order.len() != nb {
        return None;
    }
    let mut pos = vec![u32::MAX; nb];
    for (k, &b) in order.iter().enumerate() {
        let slot = pos.get_mut(b as usize)?;
        if *slot != u32::MAX {
            return None;
        }
        *slot = k as u32;
    }
    Some(pos)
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
    /// of that order (done here once: [`super::cholesky::Cholesky::new`] takes it).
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
        Self::try_new_in_place_in_order(block_dim, offset, pairs, None)
    }

    /// [`BlockMatrix::try_new_in_place`] in a given elimination order of the blocks (`order[k]`: the
    /// block eliminated `k`-th); `None`, or one that is not a permutation of the blocks: its own.
    pub fn try_new_in_place_in_order(
        block_dim: &[usize],
        offset: &[usize],
        pairs: impl IntoIterator<Item = (usize, usize)>,
        order: Option<&[u32]>,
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

    /// The id of block `b`'s diagonal pair, without [`BlockMatrix::pair`]'s search: a column's pairs are
    /// sorted by row, so its diagonal block is the first of them in the lower triangle and the last in the
    /// upper one.
    pub fn diagonal_pair(&self, b: usize) -> Option<(usize, bool)> {
        let c = self.position(b)?;
        let (first, end) = (
            *self.col_pairs.get(c)? as usize,
            *self.col_pairs.get(c + 1)? as usize,
        );
        let p = if self.upper() {
            end.checked_sub(1)?
        } else {
            first
        };
        (p >= first && p < end && self.pair_blocks[p] == (c as u32, c as u32)).then_some((p, false))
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

    /// Block `b`'s own diagonal block of the matrix the values hold, as a dense 3×3 (`None` without one). A
    /// matrix factorized in place reads its packed triangle directly (the singularity check reads every
    /// block each iteration).
    pub fn diagonal_block(&self, b: usize) -> Option<[[f64; 3]; 3]> {
        if let (Some(cols), Some(blocked)) = (self.columns(), &self.blocked)
            && blocked.state == Held::Matrix
        {
            let c = self.position(b)?;
            let d = self.block_dim[c] as usize;
            let mut m = [[0.0; 3]; 3];
            for j in 0..d {
                for i in j..d {
                    let v = self.values[cols.diagonal_index(c, i, j)];
                    (m[i][j], m[j][i]) = (v, v);
                }
            }
            return Some(m);
        }
        self.diagonal_pair(b).map(|p| self.get_block(p))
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

    /// For a matrix stored in its own fill-reducing order: faer's symbolic analysis of that order (none
    /// for one factorized in place) and the caller's scalar of each stored scalar ([`super::cholesky`]).
    pub(super) fn stored_order(&self) -> Option<StoredOrder<'_>> {
        self.order
            .as_ref()
            .map(|o| (o.symbolic.as_ref(), &o.scalar))
    }

    /// The stored triangle's pattern, in the storage order.
    pub(super) fn symbolic(&self) -> SymbolicSparseColMatRef<'_, u32> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::cholesky::Cholesky;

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
        assert!(b.stored_order().is_some());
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
    fn the_diagonal_pair_is_found_without_a_search_in_every_storage() {
        // A path with a chord (so that the fill-reducing order and the factor's fill differ from the
        // caller's), in the caller's order, in a fill-reducing order (upper triangle for the simplicial
        // kernel) and in place.
        let dims = [3, 2, 3, 1, 3, 2];
        let offs = [0, 3, 5, 8, 9, 12];
        let pairs = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 0), (1, 4)];
        let built = [
            BlockMatrix::try_new(&dims, &offs, pairs).unwrap(),
            BlockMatrix::try_new_ordered(&dims, &offs, pairs).unwrap(),
            BlockMatrix::try_new_in_place(&dims, &offs, pairs).unwrap(),
        ];
        assert!(built[2].factorizes_in_place());
        for m in &built {
            for b in 0..dims.len() {
                assert_eq!(m.diagonal_pair(b), m.pair(b, b), "block {b}");
                assert!(m.diagonal_pair(b).is_some());
            }
            assert_eq!(m.diagonal_pair(dims.len()), None);
        }
    }
}
