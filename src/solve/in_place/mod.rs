//! Sparse Cholesky by block columns, in place: the matrix's storage becomes its factor `L`.
//!
//! The blocks are the variables (3 scalars for a pose, 2 for a landmark, 1 for a bias), stored in their
//! elimination order. Column block `J` of the lower triangle holds its diagonal block packed (the lower
//! triangle column by column, `d(d+1)/2` values) and then its rows below the diagonal, every block of `L`'s
//! pattern `rows(J)` (the matrix's own blocks and the fill), as a dense `h × d` column-major panel of height
//! `h = Σ_{I ∈ rows(J)} d_I`. The linearization adds `JᵀWJ` straight into these places (fill stays zero), and
//! the left-looking factorization overwrites them with `L`:
//!
//! ```text
//! for J in order:   A_RJ −= L_RK · L_JKᵀ   for every K < J with L_JK ≠ 0, R = {J} ∪ rows(J) ∩ rows(K)
//!                   L_JJ = chol(A_JJ),     L_IJ = A_IJ · L_JJ⁻ᵀ  (I ∈ rows(J))
//! ```
//!
//! The columns `K` waiting to update `J` are kept in linked lists by their next row (Davis, *Direct Methods
//! for Sparse Linear Systems*, SIAM 2006, §4.8, there by scalar columns): each `K` visits the columns of its
//! rows in turn, and a row of `K` below `J` is always a row of `J` (the filled graph's cliques), so its place in
//! `J`'s panel is read from a map filled once per column.
//!
//! Columns are grouped into supernodes ([`Columns::supernodes`]): runs of consecutive columns of one block
//! size whose patterns below the run are the same, as in supernodal Cholesky (Ng & Peyton 1993; Davis §4.9),
//! but kept in this storage. A supernode updates the columns inside it as one group and waits in the lists
//! as one entry, its last column; each run of rows then takes the products of all its columns summed in
//! registers, four rows at a time, and is written once: fewer loads and stores of `A_RJ` and fewer list
//! visits (with AVX2, below, city10000's factorization 17.6 → 10.3 ms and intel's 1.9 → 1.2 ms,
//! `examples/factor_timing.rs`). On x86-64 with AVX2 the same code is compiled four lanes wide instead of
//! two: the same operations in the same order, so the factor is the same to the bit. Besides the values the pattern costs one row id
//! and one offset per stored block, where a scalar CSC factor has one row index per stored scalar; the
//! work space is four `u32` per block. Triangular solves run in the caller's numbering (each block's scalar
//! offset is kept), so no permuted copy of a right-hand side is made.
//!
//! The pattern (`L`'s rows by column, with the fill) comes from the block elimination tree: the rows of `J`
//! are `J`'s own rows in the matrix and the rows of its children below `J`.

mod pattern;
mod selected_inverse;

pub use pattern::{fill, prefers_supernodal};

/// No block.
const NONE: u32 = u32::MAX;

/// The block structure of a lower triangle stored by block columns (positions are elimination order).
#[derive(Clone, Copy)]
pub struct Columns<'a> {
    /// Dimension of the block at each position.
    pub dim: &'a [u8],
    /// First pair of each column (its diagonal pair; one more entry at the end).
    pub col_pairs: &'a [u32],
    /// `(row, col)` positions of each stored block pair: per column the diagonal, then rows ascending.
    pub pairs: &'a [(u32, u32)],
    /// Per pair below the diagonal, the offset of its rows in the column's panel.
    pub rel: &'a [u32],
    /// Offset of each column's values (one more entry at the end).
    pub val_ptr: &'a [usize],
    /// The caller's scalar offset of the block at each position.
    pub scalar: &'a [u32],
}

/// Values in a packed lower triangle of order `d` before column `j`.
#[inline]
pub fn packed(d: usize, j: usize) -> usize {
    j * d - j * j.saturating_sub(1) / 2
}

impl Columns<'_> {
    fn num_blocks(&self) -> usize {
        self.dim.len()
    }

    /// The column's dimension, first value, and panel height.
    #[inline]
    fn column(&self, c: usize) -> (usize, usize, usize) {
        let d = self.dim[c] as usize;
        let v = self.val_ptr[c];
        let tri = d * (d + 1) / 2;
        (d, v, (self.val_ptr[c + 1] - v - tri) / d.max(1))
    }

    /// Value index of the diagonal block's `(i, j)`, `i ≥ j`, of column `c`.
    #[inline]
    pub fn diagonal_index(&self, c: usize, i: usize, j: usize) -> usize {
        let d = self.dim[c] as usize;
        self.val_ptr[c] + packed(d, j) + i - j
    }

    /// For pair `p` (below the diagonal), the value index of its first row in each column of its column.
    #[inline]
    pub fn off_starts(&self, p: usize) -> [usize; 3] {
        let c = self.pairs[p].1 as usize;
        let (d, v, h) = self.column(c);
        let first = v + d * (d + 1) / 2 + self.rel[p] as usize;
        let mut s = [0; 3];
        for (j, s) in s.iter_mut().enumerate().take(d) {
            *s = first + j * h;
        }
        s
    }

    /// The stored rows below the diagonal of column `c`: pair ids.
    #[inline]
    fn below(&self, c: usize) -> std::ops::Range<usize> {
        self.col_pairs[c] as usize + 1..self.col_pairs[c + 1] as usize
    }

    /// Factorize in place: `values` holds the lower triangle of a symmetric matrix in this layout and
    /// becomes `L`. On a pivot that is not positive returns the caller's scalar index of it (`values` is
    /// then neither the matrix nor its factor).
    pub fn factorize(&self, values: &mut [f64]) -> Result<(), usize> {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2.
            return unsafe { self.factorize_avx2(values) };
        }
        self.factorize_any(values)
    }

    /// [`Columns::factorize`] compiled for AVX2: the same operations in the same order, four lanes wide
    /// instead of two (no fused multiply-adds: the factor is the same to the bit).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn factorize_avx2(&self, values: &mut [f64]) -> Result<(), usize> {
        self.factorize_any(values)
    }

    #[inline(always)]
    fn factorize_any(&self, values: &mut [f64]) -> Result<(), usize> {
        // A pose graph's blocks are all 3 × 3, the chordal start's all 2 × 2: with the dimension known at
        // compile time every block product below is unrolled.
        if self.dim.iter().all(|&d| d == 3) {
            self.factorize_dims::<3>(values)
        } else if self.dim.iter().all(|&d| d == 2) {
            self.factorize_dims::<2>(values)
        } else {
            self.factorize_dims::<0>(values)
        }
    }

    /// The supernodes: runs of consecutive columns of one block size each of which has the next as its first
    /// row and, below it, the next one's rows (the fundamental supernodes of the block pattern). Returns each
    /// column's run's first and last column.
    pub fn supernodes(&self) -> (Vec<u32>, Vec<u32>) {
        let nb = self.num_blocks();
        let mut first = vec![0u32; nb];
        for c in 1..nb {
            let a = self.below(c - 1);
            let joins = self.dim[c - 1] == self.dim[c]
                && !a.is_empty()
                && self.pairs[a.start].0 as usize == c
                && a.len() == 1 + self.below(c).len();
            first[c] = if joins { first[c - 1] } else { c as u32 };
        }
        let mut last = vec![0u32; nb];
        for c in (0..nb).rev() {
            last[c] = if c + 1 < nb && first[c + 1] == first[c] {
                last[c + 1]
            } else {
                c as u32
            };
        }
        (first, last)
    }

    /// The dimension of the block at position `b`: `U`, or where `U` is 0 the stored one.
    #[inline(always)]
    fn dim_of<const U: usize>(&self, b: usize) -> usize {
        if U > 0 { U } else { self.dim[b] as usize }
    }

    /// [`Columns::column`] with every block of dimension `U` (0: as stored).
    #[inline(always)]
    fn column_of<const U: usize>(&self, c: usize) -> (usize, usize, usize) {
        let d = self.dim_of::<U>(c);
        let v = self.val_ptr[c];
        let tri = d * (d + 1) / 2;
        (d, v, (self.val_ptr[c + 1] - v - tri) / d.max(1))
    }

    /// [`Columns::factorize`] with every block of dimension `U` (0: the stored dimensions).
    #[inline(always)]
    fn factorize_dims<const U: usize>(&self, values: &mut [f64]) -> Result<(), usize> {
        let nb = self.num_blocks();
        // Columns waiting to update a column, linked by their next row; where each is in its rows.
        let mut head = vec![NONE; nb];
        let mut next = vec![NONE; nb];
        let mut cursor = vec![0u32; nb];
        // A row's offset in the present column's panel.
        let mut map = vec![0u32; nb];
        // A supernode's columns update the columns inside it one at a time, and those below it together,
        // listed as its last column.
        // Supernodes (runs of columns with one pattern below them): their columns update each column inside
        // as one group, and wait to update the columns below as one, listed by their last column.
        let (first, last) = self.supernodes();
        let mut members = Vec::new();
        for c in 0..nb {
            let (d, v, h) = self.column_of::<U>(c);
            for p in self.below(c) {
                map[self.pairs[p].0 as usize] = self.rel[p];
            }
            let s0 = first[c] as usize;
            if s0 < c {
                // The columns before `c` in its supernode, from their row `c` on (the next column's first).
                let pk = self.col_pairs[c - 1] as usize + 1;
                self.update_dispatch::<U>(
                    (d, d),
                    values,
                    &map,
                    (v, h),
                    (s0, c - 1),
                    pk,
                    &mut members,
                );
            }
            let mut k = head[c];
            while k != NONE {
                let kk = k as usize;
                let k_next = next[kk];
                let pk = cursor[kk] as usize;
                let dk = self.dim_of::<U>(kk);
                let group = (first[kk] as usize, kk);
                self.update_dispatch::<U>((d, dk), values, &map, (v, h), group, pk, &mut members);
                if pk + 1 < self.below(kk).end {
                    cursor[kk] = (pk + 1) as u32;
                    let r = self.pairs[pk + 1].0 as usize;
                    next[kk] = head[r];
                    head[r] = k;
                }
                k = k_next;
            }
            self.finish_column::<U>(c, values)?;
            let below = self.below(c);
            if last[c] as usize == c && !below.is_empty() {
                cursor[c] = below.start as u32;
                let r = self.pairs[below.start].0 as usize;
                next[c] = head[r];
                head[r] = c as u32;
            }
        }
        Ok(())
    }

    /// Column `c` once its updates are in: `L_JJ = chol(A_JJ)` (packed lower) and `L_RJ = A_RJ · L_JJ⁻ᵀ`,
    /// row by row of the panel. On a pivot that is not positive returns its caller's scalar index.
    #[inline(always)]
    fn finish_column<const U: usize>(&self, c: usize, values: &mut [f64]) -> Result<(), usize> {
        let (d, v, h) = self.column_of::<U>(c);
        let tri = d * (d + 1) / 2;
        // L_JJ = chol(A_JJ), packed lower.
        let mut l = [[0.0; 3]; 3];
        for j in 0..d {
            let mut s = values[v + packed(d, j)];
            for t in 0..j {
                s -= l[j][t] * l[j][t];
            }
            if s.is_nan() || s <= 0.0 {
                return Err(self.scalar[c] as usize + j);
            }
            l[j][j] = s.sqrt();
            values[v + packed(d, j)] = l[j][j];
            for i in j + 1..d {
                let mut s = values[v + packed(d, j) + i - j];
                for t in 0..j {
                    s -= l[i][t] * l[j][t];
                }
                l[i][j] = s / l[j][j];
                values[v + packed(d, j) + i - j] = l[i][j];
            }
        }
        // L_RJ = A_RJ · L_JJ⁻ᵀ, row by row of the panel.
        for r in 0..h {
            for j in 0..d {
                let mut s = values[v + tri + j * h + r];
                for t in 0..j {
                    s -= values[v + tri + t * h + r] * l[j][t];
                }
                values[v + tri + j * h + r] = s / l[j][j];
            }
        }
        Ok(())
    }

    /// [`Columns::update_by`] with the two block sizes `(d, dk)` as constants where they are common, so that
    /// each product is unrolled: a pose graph's and the chordal start's by `U`, a landmark map's (poses 3,
    /// landmarks 2) by this dispatch.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn update_dispatch<const U: usize>(
        &self,
        (d, dk): (usize, usize),
        values: &mut [f64],
        map: &[u32],
        at: (usize, usize),
        group: (usize, usize),
        pk: usize,
        members: &mut Vec<(usize, usize, [[f64; 3]; 3])>,
    ) {
        match (d, dk) {
            (3, 3) => self.update_by::<U, 3, 3>(values, map, at, group, pk, members),
            (3, 2) => self.update_by::<U, 3, 2>(values, map, at, group, pk, members),
            (2, 3) => self.update_by::<U, 2, 3>(values, map, at, group, pk, members),
            (2, 2) => self.update_by::<U, 2, 2>(values, map, at, group, pk, members),
            (1, 1) => self.update_by::<U, 1, 1>(values, map, at, group, pk, members),
            _ => self.update_by::<U, 0, 0>(values, map, at, group, pk, members),
        }
    }

    /// Column `c`'s update by the supernode of columns `s0..=s1` (all of one block size), from `s1`'s pair
    /// `pk` (row `c`) on: `A_JJ −= Σ_K L_JK L_JKᵀ` and `A_RJ −= Σ_K L_RK L_JKᵀ` over its columns `K`. Their
    /// rows below `s1` are `s1`'s, at the same place in each panel but for a shift, so the runs found on
    /// `s1`'s rows serve every column, and each run's products are summed over the whole supernode before
    /// they are subtracted from `A_RJ` (four rows at a time, in registers).
    #[inline(always)]
    fn update_by<const U: usize, const D: usize, const DK: usize>(
        &self,
        values: &mut [f64],
        map: &[u32],
        (v, h): (usize, usize),
        (s0, s1): (usize, usize),
        pk: usize,
        members: &mut Vec<(usize, usize, [[f64; 3]; 3])>,
    ) {
        let c = self.pairs[pk].0 as usize;
        let d = if D > 0 { D } else { self.dim_of::<U>(c) };
        let dk = if DK > 0 { DK } else { self.dim_of::<U>(s1) };
        let after = pk - self.col_pairs[s1] as usize;
        let rel_c = self.rel[pk] as usize;
        members.clear();
        let mut diag = [[0.0; 3]; 3];
        for t in s0..=s1 {
            let (_, vk, hk) = self.column_of::<U>(t);
            // Row `c` in `t`'s pairs: past its rows up to `s1`, then as in `s1`'s.
            let pt = self.col_pairs[t] as usize + (s1 - t) + after;
            debug_assert_eq!(self.pairs[pt].0 as usize, c);
            let off = vk + dk * (dk + 1) / 2;
            let rj = self.rel[pt] as usize;
            let mut ljk = [[0.0; 3]; 3];
            for tt in 0..dk {
                for (i, row) in ljk.iter_mut().enumerate().take(d) {
                    row[tt] = values[off + tt * hk + rj + i];
                }
            }
            for j in 0..d {
                for i in j..d {
                    for tt in 0..dk {
                        diag[i][j] += ljk[i][tt] * ljk[j][tt];
                    }
                }
            }
            // Where `t`'s panel has a row of `s1`'s panel at offset 0 (`t`'s rows are `s1`'s, shifted).
            members.push((off + rj - rel_c, hk, ljk));
        }
        for j in 0..d {
            for i in j..d {
                values[v + packed(d, j) + i - j] -= diag[i][j];
            }
        }
        let tri = d * (d + 1) / 2;
        let (src, dst) = values.split_at_mut(v);
        let end = self.below(s1).end;
        let mut q = pk + 1;
        while q < end {
            let r = self.pairs[q].0 as usize;
            let (from, to) = (self.rel[q] as usize, tri + map[r] as usize);
            let mut len = self.dim_of::<U>(r);
            q += 1;
            while q < end {
                let r = self.pairs[q].0 as usize;
                if tri + map[r] as usize != to + len {
                    break;
                }
                len += self.dim_of::<U>(r);
                q += 1;
            }
            supernode_run_update::<D, DK>(src, dst, members, (from, to, h), (d, dk, len));
        }
    }

    /// `x ← L⁻ᵀ L⁻¹ x`, `x` in the caller's scalar numbering. Returns `‖L⁻¹x‖²`, which is `xᵀ(LLᵀ)⁻¹x`:
    /// the right-hand side's product with the solution, without keeping both.
    pub fn solve(&self, values: &[f64], x: &mut [f64]) -> f64 {
        if self.dim.iter().all(|&d| d == 3) {
            self.solve_dims::<3>(values, x)
        } else if self.dim.iter().all(|&d| d == 2) {
            self.solve_dims::<2>(values, x)
        } else {
            self.solve_dims::<0>(values, x)
        }
    }

    /// [`Columns::solve`] with every block of dimension `U` (0: the stored dimensions).
    fn solve_dims<const U: usize>(&self, values: &[f64], x: &mut [f64]) -> f64 {
        let nb = self.num_blocks();
        let mut norm2 = 0.0;
        for c in 0..nb {
            let (d, v, h) = self.column_of::<U>(c);
            let o = self.scalar[c] as usize;
            let mut y = [0.0; 3];
            for j in 0..d {
                let mut s = x[o + j];
                for (t, yt) in y.iter().enumerate().take(j) {
                    s -= values[v + packed(d, t) + j - t] * yt;
                }
                y[j] = s / values[v + packed(d, j)];
                x[o + j] = y[j];
                norm2 += y[j] * y[j];
            }
            let tri = d * (d + 1) / 2;
            for p in self.below(c) {
                let r = self.pairs[p].0 as usize;
                let (dr, or, rel) = (self.dim_of::<U>(r), self.scalar[r] as usize, self.rel[p]);
                let at = (v + tri + rel as usize, h, or, (d, dr));
                match (d, dr) {
                    (3, 3) => forward_rows::<3, 3>(values, at, &y, x),
                    (3, 2) => forward_rows::<3, 2>(values, at, &y, x),
                    (2, 3) => forward_rows::<2, 3>(values, at, &y, x),
                    (2, 2) => forward_rows::<2, 2>(values, at, &y, x),
                    _ => forward_rows::<0, 0>(values, at, &y, x),
                }
            }
        }
        for c in (0..nb).rev() {
            let (d, v, h) = self.column_of::<U>(c);
            let o = self.scalar[c] as usize;
            let tri = d * (d + 1) / 2;
            let mut y = [0.0; 3];
            y[..d].copy_from_slice(&x[o..o + d]);
            for p in self.below(c) {
                let r = self.pairs[p].0 as usize;
                let (dr, or, rel) = (self.dim_of::<U>(r), self.scalar[r] as usize, self.rel[p]);
                let at = (v + tri + rel as usize, h, or, (d, dr));
                match (d, dr) {
                    (3, 3) => backward_rows::<3, 3>(values, at, &mut y, x),
                    (3, 2) => backward_rows::<3, 2>(values, at, &mut y, x),
                    (2, 3) => backward_rows::<2, 3>(values, at, &mut y, x),
                    (2, 2) => backward_rows::<2, 2>(values, at, &mut y, x),
                    _ => backward_rows::<0, 0>(values, at, &mut y, x),
                }
            }
            for j in (0..d).rev() {
                let mut s = y[j];
                for i in j + 1..d {
                    s -= values[v + packed(d, j) + i - j] * y[i];
                }
                y[j] = s / values[v + packed(d, j)];
            }
            x[o..o + d].copy_from_slice(&y[..d]);
        }
        norm2
    }

    /// Column `c`'s panel at its scalar column `j`, one row block at a time: where the block's column
    /// starts in the values, its dimension and its first scalar in the caller's numbering.
    fn panel_column(&self, c: usize, j: usize) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
        let (d, v, h) = self.column(c);
        let start = v + d * (d + 1) / 2 + j * h;
        self.below(c).map(move |p| {
            let r = self.pairs[p].0 as usize;
            (
                start + self.rel[p] as usize,
                self.dim[r] as usize,
                self.scalar[r] as usize,
            )
        })
    }

    /// `y = A x` with `A` the symmetric matrix whose lower triangle `values` holds (`factor`: whose factor
    /// `L` they hold, `A = LLᵀ`); caller's numbering.
    pub fn multiply(&self, values: &[f64], factor: bool, x: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        if !factor {
            self.lower_times(values, x, y, true);
            return;
        }
        // t = Lᵀx, then y = L t.
        let mut t = vec![0.0; x.len()];
        let nb = self.num_blocks();
        for c in 0..nb {
            let (d, v, _) = self.column(c);
            let o = self.scalar[c] as usize;
            for j in 0..d {
                let mut s = 0.0;
                for i in j..d {
                    s += values[v + packed(d, j) + i - j] * x[o + i];
                }
                for (col, dr, or) in self.panel_column(c, j) {
                    for i in 0..dr {
                        s += values[col + i] * x[or + i];
                    }
                }
                t[o + j] = s;
            }
        }
        self.lower_times(values, &t, y, false);
    }

    /// `y += A x` for the lower triangle `A` stored here, and its strict upper part too when `symmetric`.
    fn lower_times(&self, values: &[f64], x: &[f64], y: &mut [f64], symmetric: bool) {
        for c in 0..self.num_blocks() {
            let (d, v, _) = self.column(c);
            let o = self.scalar[c] as usize;
            for j in 0..d {
                for i in j..d {
                    let a = values[v + packed(d, j) + i - j];
                    y[o + i] += a * x[o + j];
                    if symmetric && i != j {
                        y[o + j] += a * x[o + i];
                    }
                }
                for (col, dr, or) in self.panel_column(c, j) {
                    let mut s = 0.0;
                    for i in 0..dr {
                        y[or + i] += values[col + i] * x[o + j];
                        s += values[col + i] * x[or + i];
                    }
                    if symmetric {
                        y[o + j] += s;
                    }
                }
            }
        }
    }

    /// The diagonal of `LLᵀ` (each row's sum of squares of `L`), caller's numbering.
    pub fn factor_diagonal(&self, values: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..self.num_blocks() {
            let (d, v, _) = self.column(c);
            let o = self.scalar[c] as usize;
            for j in 0..d {
                for i in j..d {
                    out[o + i] += values[v + packed(d, j) + i - j].powi(2);
                }
                for (col, dr, or) in self.panel_column(c, j) {
                    for i in 0..dr {
                        out[or + i] += values[col + i].powi(2);
                    }
                }
            }
        }
    }
}

/// The forward solve's `x_R −= L_RJ y_J` for a column block of `D` and a row block of `DR` (0: `d`, `dr`, read
/// at run time): `L_RJ`'s column `j` at `col + j·h`, `x_R` at `or`.
#[inline(always)]
fn forward_rows<const D: usize, const DR: usize>(
    values: &[f64],
    (col, h, or, (d, dr)): (usize, usize, usize, (usize, usize)),
    y: &[f64; 3],
    x: &mut [f64],
) {
    let (d, dr) = (if D > 0 { D } else { d }, if DR > 0 { DR } else { dr });
    for (j, yj) in y.iter().enumerate().take(d) {
        for i in 0..dr {
            x[or + i] -= values[col + j * h + i] * yj;
        }
    }
}

/// The backward solve's `y_J −= L_RJᵀ x_R`, laid out as in [`forward_rows`].
#[inline(always)]
fn backward_rows<const D: usize, const DR: usize>(
    values: &[f64],
    (col, h, or, (d, dr)): (usize, usize, usize, (usize, usize)),
    y: &mut [f64; 3],
    x: &[f64],
) {
    let (d, dr) = (if D > 0 { D } else { d }, if DR > 0 { DR } else { dr });
    for (j, yj) in y.iter_mut().enumerate().take(d) {
        for i in 0..dr {
            *yj -= values[col + j * h + i] * x[or + i];
        }
    }
}

/// `A_RJ −= Σ_K L_RK L_JKᵀ` over a supernode's columns `K` for a run `R` of `len` rows: `members` holds per
/// column where its panel's column 0 has the run's rows less `from`, its panel height, and `L_JK`;
/// `A_RJ`'s column `j` is at `dst[to + j·h..]`. Four rows at a time (then two, then one) are summed over
/// every column in registers and subtracted once.
#[inline(always)]
fn supernode_run_update<const D: usize, const DK: usize>(
    src: &[f64],
    dst: &mut [f64],
    members: &[(usize, usize, [[f64; 3]; 3])],
    (from, to, h): (usize, usize, usize),
    (d, dk, len): (usize, usize, usize),
) {
    let mut i = 0;
    while i + 4 <= len {
        rows_update::<D, DK, 4>(src, dst, members, (from + i, to + i, h), (d, dk));
        i += 4;
    }
    if i + 2 <= len {
        rows_update::<D, DK, 2>(src, dst, members, (from + i, to + i, h), (d, dk));
        i += 2;
    }
    if i < len {
        rows_update::<D, DK, 1>(src, dst, members, (from + i, to + i, h), (d, dk));
    }
}

/// [`supernode_run_update`] for `N` rows.
#[inline(always)]
fn rows_update<const D: usize, const DK: usize, const N: usize>(
    src: &[f64],
    dst: &mut [f64],
    members: &[(usize, usize, [[f64; 3]; 3])],
    (from, to, h): (usize, usize, usize),
    (d, dk): (usize, usize),
) {
    let (d, dk) = (if D > 0 { D } else { d }, if DK > 0 { DK } else { dk });
    let mut acc = [[0.0f64; N]; 3];
    for &(base, hk, ref ljk) in members {
        for t in 0..dk {
            let col: &[f64; N] = src[base + from + t * hk..][..N].try_into().unwrap();
            for (a, lj) in acc.iter_mut().zip(ljk).take(d) {
                let l = lj[t];
                for x in 0..N {
                    a[x] += col[x] * l;
                }
            }
        }
    }
    for (j, a) in acc.iter().enumerate().take(d) {
        let out: &mut [f64; N] = (&mut dst[to + j * h..][..N]).try_into().unwrap();
        for x in 0..N {
            out[x] -= a[x];
        }
    }
}

#[cfg(test)]
mod tests;
