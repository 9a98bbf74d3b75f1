//! `Ω`'s storage: a symmetric block matrix with a fixed pattern, in the caller's order, in a fill-reducing
//! order with faer's symbolic analysis, or by block columns in its factor's pattern to be factorized in
//! place ([`super::in_place`]). Every method speaks the caller's block and scalar numbering.

use super::SolveError;
use faer::sparse::SymbolicSparseColMatRef;
use faer::sparse::linalg::cholesky::SymbolicCholesky;
use std::sync::Arc;

mod build;
mod layout;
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
    /// The caller's scalar index of each stored scalar (shared with the [`crate::solve::cholesky::Cholesky`] that solves in it).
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

impl BlockMatrix {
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

    /// The values' buffer, taken out (the matrix is left without values): for the next pattern's matrix to
    /// store its values in ([`BlockMatrix::adopt_values`]).
    pub fn take_values(&mut self) -> Vec<f64> {
        std::mem::take(&mut self.values)
    }

    /// Store the values in `buffer` (an earlier matrix's, [`BlockMatrix::take_values`]), zeroed and sized to
    /// this pattern, instead of the fresh allocation: its pages are resident, where a fresh block above the
    /// CLI's mmap threshold is mapped anew and faulted in page by page at its first use (city10000's `L`,
    /// 11.6 MB: 2 800 faults, some 8 ms, at each of a robust solve's re-analyses).
    pub fn adopt_values(&mut self, mut buffer: Vec<f64>) {
        buffer.clear();
        buffer.resize(self.values.len(), 0.0);
        self.values = buffer;
    }

    /// Set every stored entry to zero, keeping the pattern (before refilling).
    pub fn zero(&mut self) {
        self.values.iter_mut().for_each(|v| *v = 0.0);
        if let Some(b) = &mut self.blocked {
            b.state = Held::Matrix;
        }
    }

    /// The block-column view of a matrix factorized in place.
    pub(crate) fn columns(&self) -> Option<super::in_place::Columns<'_>> {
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
            return Some(self.packed_triangle(&cols, self.position(b)?));
        }
        self.diagonal_pair(b).map(|p| self.get_block(p))
    }

    /// The packed diagonal block at the head of in-place column `c`, as a dense symmetric 3×3.
    #[inline]
    fn packed_triangle(&self, cols: &super::in_place::Columns<'_>, c: usize) -> [[f64; 3]; 3] {
        let d = self.block_dim[c] as usize;
        let mut m = [[0.0; 3]; 3];
        let mut k = cols.val_ptr[c];
        for j in 0..d {
            for i in j..d {
                (m[i][j], m[j][i]) = (self.values[k], self.values[k]);
                k += 1;
            }
        }
        m
    }

    /// Every diagonal block as [`BlockMatrix::diagonal_block`] gives it, in storage order (the order the
    /// values lie in memory, so that a pass over all of them reads them in turn): `(block, values)`.
    pub fn diagonal_blocks(&self) -> impl Iterator<Item = (usize, [[f64; 3]; 3])> + '_ {
        // In place, each column starts with its packed triangle: read where it lies, without looking the
        // block's position up again (the check of every linearization reads them all).
        let packed = self.columns().filter(|_| self.holds_matrix());
        (0..self.block_dim.len()).filter_map(move |p| {
            let b = self.block_at(p);
            match &packed {
                Some(cols) => Some((b, self.packed_triangle(cols, p))),
                None => self.diagonal_block(b).map(|m| (b, m)),
            }
        })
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
mod tests;
