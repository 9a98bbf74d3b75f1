//! The selected inverse of a matrix factorized in place: `Σ = Ω⁻¹` on the pattern of `L`.

use super::Columns;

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
