//! Selected inversion of a Cholesky factor by supernodes: Takahashi's recurrence on faer's supernodal or
//! simplicial `L`, the entries of `Σ` on `L`'s pattern.

use crate::solve::SolveError;
use faer::linalg::matmul::matmul;
use faer::linalg::triangular_inverse::invert_lower_triangular;
use faer::sparse::linalg::cholesky::{SymbolicCholesky, SymbolicCholeskyRaw};
use faer::{Accum, MatMut, MatRef, Par};

/// `L` as supernodes: supernode `s` holds columns `begin[s]..begin[s + 1]` with the rows of its diagonal
/// block, then the rows `rows[s]` below it. Column `c` of supernode `s` holds the entry of the `i`-th of
/// those rows (counted from the supernode's first column, `i ≥ c − begin[s]`) at `l[base[c] + i]`: faer's
/// supernodal factor stores each supernode as one column-major block, its simplicial factor each column
/// from its diagonal down, and a run of simplicial columns each of which has the next one's rows (one
/// pose's three unknowns, typically) is read as one supernode, so one blocked routine serves both.
pub(super) struct Supernodes<'a> {
    pub(super) begin: Vec<usize>,
    pub(super) rows: Vec<&'a [u32]>,
    pub(super) base: Vec<usize>,
    pub(super) l: &'a [f64],
    /// The supernode of each column.
    pub(super) of_column: Vec<usize>,
}

pub(super) fn broken(what: &str) -> SolveError {
    SolveError::LinearAlgebra(format!(
        "the Cholesky factor does not have the expected layout: {what}"
    ))
}

/// Supernodes at least this wide take `Σ_RR · Y` as a dense product (faer's matmul on a gathered `Σ_RR`);
/// narrower ones walk `Σ_RR`'s lower triangle in place, which for one to a few columns costs less than
/// gathering it.
pub(super) const DENSE_WIDTH: usize = 8;

/// Buffers of the recurrence, sized by the largest supernode and reused by all. Narrow supernodes keep
/// `Y` and `Σ_RJ` row-major (a row of `nc` together), wide ones column-major (faer's dense kernels).
#[derive(Default)]
pub(super) struct Work {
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
    pub(super) fn new(
        symbolic: &'a SymbolicCholesky<u32>,
        l: &'a [f64],
    ) -> Result<Self, SolveError> {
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
    pub(super) fn check(&self) -> Result<(), SolveError> {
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

    pub(super) fn width(&self, s: usize) -> usize {
        self.begin[s + 1] - self.begin[s]
    }

    pub(super) fn height(&self, s: usize) -> usize {
        self.width(s) + self.rows[s].len()
    }

    /// Where entry `(r, c)`, `r ≥ c`, of the factor's pattern is stored; `None` when it is not on it.
    pub(super) fn position(&self, r: usize, c: usize) -> Option<usize> {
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
    pub(super) fn at(&self, sigma: &[f64], r: usize, c: usize) -> f64 {
        self.position(r, c).map_or(0.0, |p| sigma[p])
    }

    /// `Σ(p_i, q_j)` for the unknowns `p` and `q` (at most 3 each, factor numbering), from the selected
    /// inverse (0 off the pattern). The columns of one variable mostly share a supernode, whose columns have
    /// the same rows, so each row is searched for once per supernode.
    pub(super) fn block(&self, sigma: &[f64], p: &[usize], q: &[usize]) -> [[f64; 3]; 3] {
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
    pub(super) fn selected_inverse(&self) -> Result<Vec<f64>, SolveError> {
        let mut sigma = vec![0.0; self.l.len()];
        let mut work = Work::default();
        for s in (0..self.rows.len()).rev() {
            self.invert_supernode(s, &mut sigma, &mut work)?;
        }
        Ok(sigma)
    }

    /// `Σ_JJ` and `Σ_RJ` of supernode `s`, from its `L` block and the `Σ_RR` of the supernodes after it.
    pub(super) fn invert_supernode(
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
    pub(super) fn invert_width(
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
    pub(super) fn invert_dense(
        &self,
        s: usize,
        sigma: &mut [f64],
        w: &mut Work,
    ) -> Result<(), SolveError> {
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
    pub(super) fn for_groups(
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
    pub(super) fn walk(
        &self,
        s: usize,
        nc: usize,
        sigma: &[f64],
        w: &mut Work,
    ) -> Result<(), SolveError> {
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
    pub(super) fn gather(&self, s: usize, sigma: &[f64], w: &mut Work) -> Result<(), SolveError> {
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
