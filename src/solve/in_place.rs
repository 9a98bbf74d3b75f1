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
//! `J`'s panel is read from a map filled once per column. Besides the values the pattern costs one row id
//! and one offset per stored block, where a scalar CSC factor has one row index per stored scalar; the
//! work space is four `u32` per block. Triangular solves run in the caller's numbering (each block's scalar
//! offset is kept), so no permuted copy of a right-hand side is made.
//!
//! The pattern (`L`'s rows by column, with the fill) comes from the block elimination tree: the rows of `J`
//! are `J`'s own rows in the matrix and the rows of its children below `J`.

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
    fn factorize_dims<const U: usize>(&self, values: &mut [f64]) -> Result<(), usize> {
        let nb = self.num_blocks();
        // Columns waiting to update a column, linked by their next row; where each is in its rows.
        let mut head = vec![NONE; nb];
        let mut next = vec![NONE; nb];
        let mut cursor = vec![0u32; nb];
        // A row's offset in the present column's panel.
        let mut map = vec![0u32; nb];
        for c in 0..nb {
            let (d, v, h) = self.column_of::<U>(c);
            let tri = d * (d + 1) / 2;
            for p in self.below(c) {
                map[self.pairs[p].0 as usize] = self.rel[p];
            }
            let mut k = head[c];
            while k != NONE {
                let kk = k as usize;
                let k_next = next[kk];
                let pk = cursor[kk] as usize;
                let dk = self.dim_of::<U>(kk);
                // The block sizes as constants, so that each product below is unrolled: a pose graph's
                // and the chordal start's by `U`, a landmark map's (poses 3, landmarks 2) by dispatch.
                match (d, dk) {
                    (3, 3) => self.update_by::<U, 3, 3>(values, &map, (v, h), kk, pk),
                    (3, 2) => self.update_by::<U, 3, 2>(values, &map, (v, h), kk, pk),
                    (2, 3) => self.update_by::<U, 2, 3>(values, &map, (v, h), kk, pk),
                    (2, 2) => self.update_by::<U, 2, 2>(values, &map, (v, h), kk, pk),
                    (1, 1) => self.update_by::<U, 1, 1>(values, &map, (v, h), kk, pk),
                    _ => self.update_by::<U, 0, 0>(values, &map, (v, h), kk, pk),
                }
                let below_k = self.below(kk);
                if pk + 1 < below_k.end {
                    cursor[kk] = (pk + 1) as u32;
                    let r = self.pairs[pk + 1].0 as usize;
                    next[kk] = head[r];
                    head[r] = k;
                }
                k = k_next;
            }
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
            let below = self.below(c);
            if !below.is_empty() {
                cursor[c] = below.start as u32;
                let r = self.pairs[below.start].0 as usize;
                next[c] = head[r];
                head[r] = c as u32;
            }
        }
        Ok(())
    }

    /// Column `c`'s update by column `kk`, from `kk`'s pair `pk` (the first row of `c` in `kk`'s panel) on:
    /// `A_JJ −= L_JK L_JKᵀ` and `A_RJ −= L_RK L_JKᵀ` for the rows `R` of `kk` below `J`. `c`'s values start
    /// at `v`, its panel is `h` high, and `map` holds its rows' offsets in the panel. `D` and `DK` are the
    /// two columns' block sizes (0: read them).
    #[inline(always)]
    fn update_by<const U: usize, const D: usize, const DK: usize>(
        &self,
        values: &mut [f64],
        map: &[u32],
        (v, h): (usize, usize),
        kk: usize,
        pk: usize,
    ) {
        let c = self.pairs[pk].0 as usize;
        let d = if D > 0 { D } else { self.dim_of::<U>(c) };
        let (dk, vk, hk) = self.column_of::<U>(kk);
        let dk = if DK > 0 { DK } else { dk };
        let tri = d * (d + 1) / 2;
        let off_k = vk + dk * (dk + 1) / 2;
        // L_JK: rows of J (d) × columns of K (dk), at rel[pk] in K's panel.
        let mut ljk = [[0.0; 3]; 3];
        let rj = self.rel[pk] as usize;
        for (t, col) in (0..dk).map(|t| (t, off_k + t * hk + rj)) {
            for (i, row) in ljk.iter_mut().enumerate().take(d) {
                row[t] = values[col + i];
            }
        }
        for j in 0..d {
            for i in j..d {
                let mut s = 0.0;
                for t in 0..dk {
                    s += ljk[i][t] * ljk[j][t];
                }
                values[v + packed(d, j) + i - j] -= s;
            }
        }
        // `K`'s rows below `J` are contiguous in `K`'s panel, and mostly in runs in `J`'s too: each run
        // of rows that is contiguous in both is one update of long columns, which the compiler vectorizes
        // (runs average 3–4 blocks on intel and M3500). `K`'s values lie before `J`'s (`kk < c`).
        let (src, dst) = values.split_at_mut(v);
        let end = self.below(kk).end;
        let mut q = pk + 1;
        while q < end {
            let r = self.pairs[q].0 as usize;
            let (from, to) = (off_k + self.rel[q] as usize, tri + map[r] as usize);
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
            run_update::<D, DK>(src, dst, &ljk, (from, hk, to, h), (d, dk, len));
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
            let (d, v, h) = self.column(c);
            let o = self.scalar[c] as usize;
            let tri = d * (d + 1) / 2;
            for j in 0..d {
                let mut s = 0.0;
                for i in j..d {
                    s += values[v + packed(d, j) + i - j] * x[o + i];
                }
                for p in self.below(c) {
                    let r = self.pairs[p].0 as usize;
                    let (dr, or) = (self.dim[r] as usize, self.scalar[r] as usize);
                    let col = v + tri + j * h + self.rel[p] as usize;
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
            let (d, v, h) = self.column(c);
            let o = self.scalar[c] as usize;
            let tri = d * (d + 1) / 2;
            for j in 0..d {
                for i in j..d {
                    let a = values[v + packed(d, j) + i - j];
                    y[o + i] += a * x[o + j];
                    if symmetric && i != j {
                        y[o + j] += a * x[o + i];
                    }
                }
                for p in self.below(c) {
                    let r = self.pairs[p].0 as usize;
                    let (dr, or) = (self.dim[r] as usize, self.scalar[r] as usize);
                    let col = v + tri + j * h + self.rel[p] as usize;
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
            let (d, v, h) = self.column(c);
            let o = self.scalar[c] as usize;
            let tri = d * (d + 1) / 2;
            for j in 0..d {
                for i in j..d {
                    out[o + i] += values[v + packed(d, j) + i - j].powi(2);
                }
                for p in self.below(c) {
                    let r = self.pairs[p].0 as usize;
                    let (dr, or) = (self.dim[r] as usize, self.scalar[r] as usize);
                    let col = v + tri + j * h + self.rel[p] as usize;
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

/// `A_RJ −= L_RK L_JKᵀ` for a run `R` of `len` rows, contiguous in both panels: `L_RK`'s column `t` at
/// `src[from + t·hk..]`, `A_RJ`'s column `j` at `dst[to + j·h..]`. `D` and `DK` are `J`'s and `K`'s block
/// sizes (0: `d` and `dk`, read at run time). Each entry sums its `dk` products in order from zero, as a
/// row block at a time did, so the factor is the same to the bit.
#[inline(always)]
fn run_update<const D: usize, const DK: usize>(
    src: &[f64],
    dst: &mut [f64],
    ljk: &[[f64; 3]; 3],
    (from, hk, to, h): (usize, usize, usize, usize),
    (d, dk, len): (usize, usize, usize),
) {
    let (d, dk) = (if D > 0 { D } else { d }, if DK > 0 { DK } else { dk });
    let cols: [&[f64]; 3] = std::array::from_fn(|t| {
        if t < dk {
            &src[from + t * hk..][..len]
        } else {
            &[]
        }
    });
    for (j, lj) in ljk.iter().enumerate().take(d) {
        let out = &mut dst[to + j * h..][..len];
        match dk {
            3 => {
                let (a, b, c) = (cols[0], cols[1], cols[2]);
                for i in 0..len {
                    let mut s = 0.0;
                    s += a[i] * lj[0];
                    s += b[i] * lj[1];
                    s += c[i] * lj[2];
                    out[i] -= s;
                }
            }
            2 => {
                let (a, b) = (cols[0], cols[1]);
                for i in 0..len {
                    let mut s = 0.0;
                    s += a[i] * lj[0];
                    s += b[i] * lj[1];
                    out[i] -= s;
                }
            }
            _ => {
                for (i, o) in out.iter_mut().enumerate() {
                    let mut s = 0.0;
                    for (col, l) in cols.iter().zip(lj).take(dk) {
                        s += col[i] * l;
                    }
                    *o -= s;
                }
            }
        }
    }
}

/// `L_JJ⁻¹` of a lower triangular block of order `d ≤ 3` (`l[i][j]`, `i ≥ j`), by forward substitution.
fn lower_inverse(l: &[[f64; 3]; 3], d: usize) -> [[f64; 3]; 3] {
    let mut inv = [[0.0; 3]; 3];
    for j in 0..d {
        inv[j][j] = 1.0 / l[j][j];
        for i in j + 1..d {
            let acc: f64 = (j..i).map(|k| l[i][k] * inv[k][j]).sum();
            inv[i][j] = -acc / l[i][i];
        }
    }
    inv
}

impl Columns<'_> {
    /// Pair id of the stored block at rows of block `r` in column `c` (`r > c`), by binary search.
    fn find(&self, r: u32, c: usize) -> usize {
        let below = self.below(c);
        let rows = &self.pairs[below.clone()];
        below.start
            + rows
                .binary_search_by_key(&r, |&(r, _)| r)
                .expect("the filled pattern holds every pair of rows of a column")
    }

    /// Block `(a, b)` of a symmetric matrix held in this layout (`s`: its lower triangle on the pattern),
    /// as a dense 3×3 (rows of `a`).
    fn symmetric_block(&self, s: &[f64], a: u32, b: u32) -> [[f64; 3]; 3] {
        let (da, db) = (self.dim[a as usize] as usize, self.dim[b as usize] as usize);
        let mut m = [[0.0; 3]; 3];
        if a == b {
            for (i, row) in m.iter_mut().enumerate().take(da) {
                for (j, v) in row.iter_mut().enumerate().take(da) {
                    *v = s[self.diagonal_index(a as usize, i.max(j), i.min(j))];
                }
            }
        } else if a > b {
            let starts = self.off_starts(self.find(a, b as usize));
            for (i, row) in m.iter_mut().enumerate().take(da) {
                for (j, v) in row.iter_mut().enumerate().take(db) {
                    *v = s[starts[j] + i];
                }
            }
        } else {
            let starts = self.off_starts(self.find(b, a as usize));
            for (i, row) in m.iter_mut().enumerate().take(da) {
                for (j, v) in row.iter_mut().enumerate().take(db) {
                    *v = s[starts[i] + j];
                }
            }
        }
        m
    }

    /// The selected inverse `Σ = (LLᵀ)⁻¹` on `L`'s block pattern, from the factor in `l`: a values array
    /// of this layout holding `Σ`'s lower triangle there. Column by column from the last (Takahashi, Fagan
    /// & Chen 1973), with `R` the rows of column `J` and `U = L_RJ L_JJ⁻¹`:
    ///
    /// ```text
    /// Σ_RJ = −Σ_RR U,    Σ_JJ = L_JJ⁻ᵀ L_JJ⁻¹ − Uᵀ Σ_RJ
    /// ```
    ///
    /// `Σ_RR` lies on the pattern (the rows of a column form a clique of the filled graph) and is known by
    /// then, as every row of `R` comes later in the order. The work is that of the factorization.
    pub fn selected_inverse(&self, l: &[f64]) -> Vec<f64> {
        // As in the factorization: a pose graph's block size known at compile time unrolls the products.
        if self.dim.iter().all(|&d| d == 3) {
            self.selected_inverse_dims::<3>(l)
        } else {
            self.selected_inverse_dims::<0>(l)
        }
    }

    /// [`Columns::selected_inverse`] with every block of dimension `U` (0: the stored dimensions).
    fn selected_inverse_dims<const U: usize>(&self, l: &[f64]) -> Vec<f64> {
        let mut sigma = vec![0.0; l.len()];
        let (mut u, mut srj) = (Vec::new(), Vec::new());
        for c in (0..self.num_blocks()).rev() {
            let (d, v, h) = self.column_of::<U>(c);
            let mut ljj = [[0.0; 3]; 3];
            for j in 0..d {
                for i in j..d {
                    ljj[i][j] = l[self.diagonal_index(c, i, j)];
                }
            }
            let inv = lower_inverse(&ljj, d);
            let panel = v + d * (d + 1) / 2;
            // U = L_RJ L_JJ⁻¹.
            u.clear();
            u.resize(h * d, 0.0);
            for j in 0..d {
                for i in 0..h {
                    u[j * h + i] = (j..d).map(|k| l[panel + k * h + i] * inv[k][j]).sum();
                }
            }
            srj.clear();
            srj.resize(h * d, 0.0);
            self.subtract_sigma_rr_times::<U>(&sigma, c, &u, &mut srj);
            for j in 0..d {
                for i in j..d {
                    let direct: f64 = (i..d).map(|k| inv[k][i] * inv[k][j]).sum();
                    let update: f64 = (0..h).map(|r| u[i * h + r] * srj[j * h + r]).sum();
                    sigma[self.diagonal_index(c, i, j)] = direct - update;
                }
            }
            sigma[panel..panel + h * d].copy_from_slice(&srj);
        }
        sigma
    }

    /// `Σ_RJ −= Σ_RR U` for column `c` (`R` its rows below the diagonal, `U` and `Σ_RJ` as `h × d` panels
    /// like its own), reading each stored block of `Σ_RR` once: the diagonal block of each row `b`, and
    /// the blocks `(a, b)`, `a > b`, found by walking column `b`'s rows (`R`'s rows after `b` are among
    /// them, in the same ascending order).
    fn subtract_sigma_rr_times<const U: usize>(
        &self,
        sigma: &[f64],
        c: usize,
        u: &[f64],
        srj: &mut [f64],
    ) {
        let (d, _, h) = self.column_of::<U>(c);
        let rows = self.below(c);
        for (ib, pb) in rows.clone().enumerate() {
            let (b, rb) = (self.pairs[pb].0, self.rel[pb] as usize);
            // Column b's layout once: its blocks (a, b) are read at `off_b + rel + y·hb`.
            let (db, vb, hb) = self.column_of::<U>(b as usize);
            let off_b = vb + db * (db + 1) / 2;
            let diag = self.symmetric_block(sigma, b, b);
            for j in 0..d {
                for (x, row) in diag.iter().enumerate().take(db) {
                    let acc: f64 = (0..db).map(|y| row[y] * u[j * h + rb + y]).sum();
                    srj[j * h + rb + x] -= acc;
                }
            }
            let mut p = self.below(b as usize).start;
            for pa in rows.start + ib + 1..rows.end {
                let (a, ra) = (self.pairs[pa].0, self.rel[pa] as usize);
                let da = self.dim_of::<U>(a as usize);
                while self.pairs[p].0 < a {
                    p += 1;
                }
                debug_assert_eq!(self.pairs[p], (a, b));
                let first = off_b + self.rel[p] as usize;
                // Σ_ab (rows of a), padded with zeros to 3×3 so that the products unroll.
                let mut blk = [[0.0; 3]; 3];
                for y in 0..db {
                    for (x, row) in blk.iter_mut().enumerate().take(da) {
                        row[y] = sigma[first + y * hb + x];
                    }
                }
                for j in 0..d {
                    let sj = &mut srj[j * h..(j + 1) * h];
                    subtract_pair(&blk, (da, db), &u[j * h..(j + 1) * h], sj, (ra, rb));
                }
            }
        }
    }
}

/// One column `j` of `Σ_RJ −= Σ_RR U` through the symmetric pair `(a, b)` of `Σ_RR`: `s_a −= Σ_ab u_b`
/// and `s_b −= Σ_abᵀ u_a`, with `a`'s rows at `ra` and `b`'s at `rb` in the columns `u` and `s`, and
/// `blk` = `Σ_ab` (`da × db`, padded with zeros to 3 × 3).
#[inline(always)]
fn subtract_pair(
    blk: &[[f64; 3]; 3],
    (da, db): (usize, usize),
    u: &[f64],
    s: &mut [f64],
    (ra, rb): (usize, usize),
) {
    let (mut ua, mut ub) = ([0.0; 3], [0.0; 3]);
    ua[..da].copy_from_slice(&u[ra..ra + da]);
    ub[..db].copy_from_slice(&u[rb..rb + db]);
    let (mut to_a, mut to_b) = ([0.0; 3], [0.0; 3]);
    for x in 0..3 {
        for y in 0..3 {
            to_a[x] += blk[x][y] * ub[y];
            to_b[y] += blk[x][y] * ua[x];
        }
    }
    for x in 0..da {
        s[ra + x] -= to_a[x];
    }
    for y in 0..db {
        s[rb + y] -= to_b[y];
    }
}

/// `L`'s pattern by block columns: for the lower pattern of the matrix (`lower[c]`: its rows below the
/// diagonal in column `c`, any order, given as a CSC `start`/`rows` by position), the rows of each column
/// of `L`, fill included, sorted, as `(col_pairs, pairs)` with each column's diagonal pair first.
pub fn fill(nb: usize, start: &[usize], rows: &[u32]) -> (Vec<u32>, Vec<(u32, u32)>) {
    // Children in the elimination tree, linked.
    let mut child = vec![NONE; nb];
    let mut sibling = vec![NONE; nb];
    let mut mark = vec![NONE; nb];
    let mut col_pairs = Vec::with_capacity(nb + 1);
    let mut pairs: Vec<(u32, u32)> = Vec::with_capacity(nb + rows.len());
    let mut list = Vec::new();
    for c in 0..nb {
        let cu = c as u32;
        mark[c] = cu;
        list.clear();
        for &r in &rows[start[c]..start[c + 1]] {
            if mark[r as usize] != cu {
                mark[r as usize] = cu;
                list.push(r);
            }
        }
        let mut k = child[c];
        while k != NONE {
            let ks = col_pairs[k as usize] as usize + 1;
            let ke = if (k as usize) + 1 < c {
                col_pairs[k as usize + 1] as usize
            } else {
                pairs.len()
            };
            for q in ks..ke {
                let r = pairs[q].0;
                if mark[r as usize] != cu {
                    mark[r as usize] = cu;
                    list.push(r);
                }
            }
            k = sibling[k as usize];
        }
        list.sort_unstable();
        col_pairs.push(pairs.len() as u32);
        pairs.push((cu, cu));
        pairs.extend(list.iter().map(|&r| (r, cu)));
        if let Some(&parent) = list.first() {
            sibling[c] = child[parent as usize];
            child[parent as usize] = cu;
        }
    }
    col_pairs.push(pairs.len() as u32);
    pairs.shrink_to_fit();
    (col_pairs, pairs)
}

/// faer's rule for its supernodal factorization, on the scalar column counts the block pattern implies:
/// floating-point operations per entry of `L` above 40 (its `SupernodalThreshold::AUTO` times its ratio
/// factor). Below it faer would pick its simplicial kernel, which this one replaces.
pub fn prefers_supernodal(dim: &[u8], col_pairs: &[u32], pairs: &[(u32, u32)]) -> bool {
    let (mut flops, mut nnz) = (0.0f64, 0.0f64);
    for c in 0..dim.len() {
        let d = dim[c] as usize;
        let h: usize = (col_pairs[c] as usize + 1..col_pairs[c + 1] as usize)
            .map(|p| dim[pairs[p].0 as usize] as usize)
            .sum();
        for j in 0..d {
            let count = (d - j + h) as f64;
            flops += count + count * (count + 1.0) / 2.0;
            nnz += count;
        }
    }
    flops / nnz.max(1.0) > 40.0
}

#[cfg(test)]
mod tests {
    use crate::solve::linear_system::BlockMatrix;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A random symmetric positive definite block matrix with block dimensions drawn from `dims` (`[3]`: a
    /// pose graph's, whose kernels are unrolled; `[3, 2, 1]`: the general path) and `extra` random block
    /// pairs beside a path through every block (so that elimination fills): the in-place matrix and the
    /// same matrix dense.
    fn random_spd_of(
        seed: u64,
        nb: usize,
        extra: usize,
        dims: &[usize],
    ) -> (BlockMatrix, Vec<Vec<f64>>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let dims: Vec<usize> = (0..nb)
            .map(|_| dims[rng.random_range(0..dims.len())])
            .collect();
        let mut offs = Vec::with_capacity(nb);
        let mut n = 0;
        for &d in &dims {
            offs.push(n);
            n += d;
        }
        let mut pairs: Vec<(usize, usize)> = (1..nb).map(|b| (b - 1, b)).collect();
        for _ in 0..extra {
            let (a, b) = (rng.random_range(0..nb), rng.random_range(0..nb));
            if a != b {
                pairs.push((a, b));
            }
        }
        let mut m = BlockMatrix::try_new_in_place(&dims, &offs, pairs.iter().copied()).unwrap();
        assert!(m.factorizes_in_place());
        let mut dense = vec![vec![0.0; n]; n];
        pairs.sort_unstable_by_key(|&(a, b)| (a.min(b), a.max(b)));
        pairs.dedup_by_key(|&mut (a, b)| (a.min(b), a.max(b)));
        // Elimination fills: L has more blocks than the matrix.
        assert!(
            extra == 0 || m.num_block_pairs() > nb + pairs.len(),
            "seed {seed}: no fill"
        );
        for &(a, b) in &pairs {
            let mut blk = [[0.0; 3]; 3];
            for row in blk.iter_mut().take(dims[a]) {
                for v in row.iter_mut().take(dims[b]) {
                    *v = rng.random_range(-1.0..1.0);
                }
            }
            m.add_block(m.pair(a, b).unwrap(), &blk);
            for i in 0..dims[a] {
                for j in 0..dims[b] {
                    dense[offs[a] + i][offs[b] + j] += blk[i][j];
                    dense[offs[b] + j][offs[a] + i] += blk[i][j];
                }
            }
        }
        // Diagonal blocks: symmetric, dominant enough to be positive definite.
        for b in 0..nb {
            let mut blk = [[0.0; 3]; 3];
            for i in 0..dims[b] {
                for j in 0..=i {
                    let v: f64 = rng.random_range(-0.5..0.5);
                    blk[i][j] = v;
                    blk[j][i] = v;
                }
                blk[i][i] = 4.0 * n as f64 + rng.random_range(0.0..1.0);
            }
            m.add_block(m.pair(b, b).unwrap(), &blk);
            for i in 0..dims[b] {
                for j in 0..dims[b] {
                    dense[offs[b] + i][offs[b] + j] += blk[i][j];
                }
            }
        }
        (m, dense)
    }

    /// Dense Cholesky `A = LLᵀ` (lower `L`), `None` on a pivot that is not positive.
    fn dense_cholesky(a: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
        let n = a.len();
        let mut l = vec![vec![0.0; n]; n];
        for j in 0..n {
            let d = a[j][j] - (0..j).map(|k| l[j][k] * l[j][k]).sum::<f64>();
            if d <= 0.0 {
                return None;
            }
            l[j][j] = d.sqrt();
            for i in j + 1..n {
                l[i][j] = (a[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>()) / l[j][j];
            }
        }
        Some(l)
    }

    fn dense_solve(l: &[Vec<f64>], b: &[f64]) -> Vec<f64> {
        let n = b.len();
        let mut y = b.to_vec();
        for i in 0..n {
            for k in 0..i {
                y[i] -= l[i][k] * y[k];
            }
            y[i] /= l[i][i];
        }
        for i in (0..n).rev() {
            for k in i + 1..n {
                y[i] -= l[k][i] * y[k];
            }
            y[i] /= l[i][i];
        }
        y
    }

    #[test]
    fn the_in_place_factor_is_the_dense_cholesky_on_random_block_matrices() {
        let cases = [(1, 12, 10, 0), (2, 40, 60, 0), (3, 80, 40, 0), (4, 7, 0, 0)];
        // The same with every block 3 × 3 (the pose graphs' unrolled kernels).
        let uniform = [(11, 12, 10, 1), (12, 40, 60, 1), (13, 7, 0, 1)];
        for (seed, nb, extra, u) in cases.into_iter().chain(uniform) {
            let dims: &[usize] = if u == 1 { &[3] } else { &[3, 2, 1] };
            let (mut m, dense) = random_spd_of(seed, nb, extra, dims);
            let n = dense.len();
            let (pairs_before, l_len) = (m.num_block_pairs(), m.values.len());
            let x: Vec<f64> = (0..n).map(|i| (0.37 * i as f64).sin()).collect();
            let mut ax = vec![0.0; n];
            m.multiply(&x, &mut ax);
            let want: Vec<f64> = (0..n)
                .map(|i| (0..n).map(|j| dense[i][j] * x[j]).sum())
                .collect();
            let scale = dense.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
            for i in 0..n {
                assert!((ax[i] - want[i]).abs() < 1e-12 * scale * n as f64);
            }
            let diagonal = m.diagonal();
            m.factorize_in_place().unwrap();
            assert!(!m.holds_matrix() && m.represents_matrix());
            assert_eq!((m.num_block_pairs(), m.values.len()), (pairs_before, l_len));
            // LLᵀ is the matrix (so L is its Cholesky factor in the storage order: it is unique) ...
            let mut llt_x = vec![0.0; n];
            m.multiply(&x, &mut llt_x);
            for i in 0..n {
                assert!(
                    (llt_x[i] - want[i]).abs() < 1e-10 * scale,
                    "seed {seed}: {} against {}",
                    llt_x[i],
                    want[i]
                );
            }
            for (a, b) in m.diagonal().iter().zip(&diagonal) {
                assert!((a - b).abs() < 1e-12 * b.abs());
            }
            // ... and solves as the dense Cholesky does.
            let l = dense_cholesky(&dense).unwrap();
            let mut got = want.clone();
            m.solve_with_factor(&mut got);
            let exact = dense_solve(&l, &want);
            for i in 0..n {
                assert!((got[i] - exact[i]).abs() < 1e-10, "seed {seed}");
                assert!((got[i] - x[i]).abs() < 1e-9, "seed {seed}");
            }
        }
    }

    /// The dense inverse of a symmetric positive definite matrix, column by column from its Cholesky.
    fn dense_inverse(a: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let n = a.len();
        let l = dense_cholesky(a).unwrap();
        let cols: Vec<Vec<f64>> = (0..n)
            .map(|j| dense_solve(&l, &(0..n).map(|i| f64::from(i == j)).collect::<Vec<_>>()))
            .collect();
        (0..n)
            .map(|i| (0..n).map(|j| cols[j][i]).collect())
            .collect()
    }

    #[test]
    fn the_selected_inverse_is_the_dense_inverse_on_the_pattern() {
        // Mixed block sizes, and a pose graph's 3 × 3 blocks only (the unrolled path).
        let cases = [(5, 12, 10), (6, 40, 60), (7, 9, 0), (8, 60, 120)];
        for (dims, (seed, nb, extra)) in [&[3, 2, 1][..], &[3][..]]
            .into_iter()
            .flat_map(|d| cases.map(|c| (d, c)))
        {
            let (mut m, dense) = random_spd_of(seed, nb, extra, dims);
            let want = dense_inverse(&dense);
            m.factorize_in_place().unwrap();
            let sigma = m.selected_inverse().unwrap();
            let scale = want.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
            let dims = m.block_dims();
            let offs: Vec<usize> = (0..nb)
                .map(|b| dims[..b].iter().map(|&d| d as usize).sum())
                .collect();
            let mut checked = 0;
            for (a, b) in m.block_pairs().collect::<Vec<_>>() {
                let got = m.block_in(&sigma, m.pair(a, b).unwrap());
                let (da, db) = (dims[a] as usize, dims[b] as usize);
                for i in 0..da {
                    for j in 0..db {
                        let w = want[offs[a] + i][offs[b] + j];
                        assert!(
                            (got[i][j] - w).abs() < 1e-10 * scale,
                            "seed {seed} block ({a}, {b}) [{i}][{j}]: {} against {w}",
                            got[i][j]
                        );
                        checked += 1;
                    }
                }
            }
            assert!(
                checked > dense.len(),
                "seed {seed}: only {checked} entries checked"
            );
        }
    }

    #[test]
    fn elimination_fills_the_stored_pattern() {
        // Block 0 tied to blocks 1 and 2 only: eliminating it first (AMD would, it has the lowest degree
        // after the leaves) couples 1 and 2. A star: the centre is ordered last, no fill; a cycle fills.
        let dims = [3, 2, 1, 3, 2];
        let offs = [0, 3, 5, 6, 9];
        let cycle = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 0)];
        let m = BlockMatrix::try_new_in_place(&dims, &offs, cycle).unwrap();
        // Five diagonal blocks, five of the matrix, and the fill that closes the cycle's triangles.
        assert_eq!(m.num_block_pairs(), 5 + 5 + 2);
        let star = [(0, 1), (0, 2), (0, 3), (0, 4)];
        let m = BlockMatrix::try_new_in_place(&dims, &offs, star).unwrap();
        assert_eq!(m.num_block_pairs(), 5 + 4);
    }

    #[test]
    fn an_unconstrained_coordinate_is_named_in_the_callers_numbering() {
        // Block 1's third coordinate has nothing: its pivot is scalar 5, whatever the storage order.
        let dims = [3, 3, 2];
        let offs = [0, 3, 6];
        let mut m = BlockMatrix::try_new_in_place(&dims, &offs, [(0, 1), (1, 2)]).unwrap();
        let id = [[4.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 2.0]];
        m.add_block(m.pair(0, 0).unwrap(), &id);
        m.add_block(
            m.pair(1, 1).unwrap(),
            &[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]],
        );
        m.add_block(m.pair(2, 2).unwrap(), &id);
        m.add_block(
            m.pair(0, 1).unwrap(),
            &[[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.0]],
        );
        assert_eq!(m.factorize_in_place(), Err(5));
        assert!(!m.represents_matrix());
        // Zeroing (a new linearization) makes it a matrix again.
        m.zero();
        assert!(m.holds_matrix());
    }
}
