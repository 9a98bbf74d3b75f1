//! Forward and back substitution with faer's supernodal Cholesky factor: `L y = b`, then `Lᵀ x = y`, for one
//! right-hand side.
//!
//! Supernode `s` holds the columns `c₀..c₀ + w` of `L` as one column-major block of `h = w + p` rows: the
//! dense lower triangle `L_ss` of the supernode's own columns, then the `p` rows of its pattern `R`, the
//! block `L_Rs`. The substitutions are, supernode by supernode,
//!
//! ```text
//! forward, s = 0, 1, …:   y_s = L_ss⁻¹ b_s,          b_R −= L_Rs y_s
//! back,    s = …, 1, 0:   x_s = L_ssᵀ⁻¹ (y_s − L_Rsᵀ x_R)
//! ```
//!
//! faer's own solve does the same with a dense triangular solve and a matrix product per supernode. On a
//! pose graph most supernodes are a few columns wide, and the two calls' set-up then costs more than their
//! arithmetic: on city10000 (about 1.5·10⁶ entries of `L`) faer's solve took a quarter of a numeric
//! factorization's time. Written out, the loops run along `L`'s columns at memory speed. `L_Rs y_s` is
//! gathered in a buffer of `p` entries first and scattered once, so that `b_R`'s scattered rows are touched
//! once per supernode, not once per column.

use super::cholesky::Precision;
use faer::sparse::linalg::cholesky::supernodal::SymbolicSupernodalCholesky;

/// Solves `L Lᵀ x = b` in place (`x` holds `b` on entry), `L` the supernodal factor `symbolic` with values
/// `l`, both in the factor's own order. `work`: a buffer, grown to the tallest pattern.
pub fn solve<T: Precision>(
    symbolic: &SymbolicSupernodalCholesky<u32>,
    l: &[T],
    x: &mut [f64],
    work: &mut Vec<f64>,
) {
    let ns = symbolic.n_supernodes();
    let val = symbolic.col_ptr_for_val();
    let end = symbolic.supernode_end();
    let supernode = |s: usize| {
        let sn = symbolic.supernode(s);
        Supernode {
            block: &l[val[s] as usize..val[s + 1] as usize],
            w: end[s] as usize - sn.start(),
            rows: sn.pattern(),
            c0: sn.start(),
        }
    };
    for s in 0..ns {
        supernode(s).forward(x, work);
    }
    for s in (0..ns).rev() {
        supernode(s).back(x, work);
    }
}

/// One supernode of `L`: its values `block` (`h = w + p` rows by `w` columns, column-major), its `w`
/// columns from `c0` on, and the `p` rows of its pattern below them.
#[derive(Clone, Copy)]
struct Supernode<'a, T> {
    block: &'a [T],
    w: usize,
    rows: &'a [u32],
    c0: usize,
}

impl<T: Precision> Supernode<'_, T> {
    /// The forward step: `y_s = L_ss⁻¹ b_s`, then `b_R −= L_Rs y_s`.
    #[inline]
    fn forward(&self, x: &mut [f64], work: &mut Vec<f64>) {
        let Supernode { block, w, rows, c0 } = *self;
        let h = w + rows.len();
        let xs = &mut x[c0..c0 + w];
        for c in 0..w {
            let col = &block[c * h..(c + 1) * h];
            let v = xs[c] / col[c].widen();
            xs[c] = v;
            for r in c + 1..w {
                xs[r] -= col[r].widen() * v;
            }
        }
        if rows.is_empty() {
            return;
        }
        work.clear();
        work.resize(rows.len(), 0.0);
        for c in 0..w {
            let v = x[c0 + c];
            let below = &block[c * h + w..(c + 1) * h];
            for (t, &lv) in work.iter_mut().zip(below) {
                *t += lv.widen() * v;
            }
        }
        for (&r, &t) in rows.iter().zip(work.iter()) {
            x[r as usize] -= t;
        }
    }

    /// The back step: `x_s = L_ssᵀ⁻¹ (y_s − L_Rsᵀ x_R)`.
    #[inline]
    fn back(&self, x: &mut [f64], work: &mut Vec<f64>) {
        let Supernode { block, w, rows, c0 } = *self;
        let h = w + rows.len();
        if !rows.is_empty() {
            work.clear();
            work.extend(rows.iter().map(|&r| x[r as usize]));
            for c in 0..w {
                let below = &block[c * h + w..(c + 1) * h];
                x[c0 + c] -= dot(below, work);
            }
        }
        let xs = &mut x[c0..c0 + w];
        for c in (0..w).rev() {
            let col = &block[c * h..(c + 1) * h];
            let mut v = xs[c];
            for r in c + 1..w {
                v -= col[r].widen() * xs[r];
            }
            xs[c] = v / col[c].widen();
        }
    }
}

/// `Σ aᵢ bᵢ` in four interleaved sums, so that the additions do not wait on one another.
#[inline]
fn dot<T: Precision>(a: &[T], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (a4, b4) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ar, br) = (a4.remainder(), b4.remainder());
    for (x, y) in a4.zip(b4) {
        for k in 0..4 {
            acc[k] += x[k].widen() * y[k];
        }
    }
    let tail: f64 = ar.iter().zip(br).map(|(&x, &y)| x.widen() * y).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

#[cfg(test)]
mod tests {
    use crate::solve::block_matrix::BlockMatrix;
    use crate::solve::cholesky::{Cholesky, Cholesky32};

    /// 80 poses: the first 64 all linked to one another (wide supernodes), the rest a chain hanging off
    /// them with a few long links (narrow ones), each block diagonally dominant with off-diagonal entries
    /// from a fixed pseudo-random sequence.
    fn matrix(ordered: bool) -> (BlockMatrix, usize) {
        let nb = 80;
        let dims = vec![3; nb];
        let offs: Vec<usize> = (0..nb).map(|b| 3 * b).collect();
        let mut pairs = Vec::new();
        for i in 0..64 {
            pairs.extend((i + 1..64).map(|j| (i, j)));
        }
        pairs.extend((63..nb - 1).map(|i| (i, i + 1)));
        pairs.extend([(5, 68), (12, 74), (66, 79)]);
        let mut m = if ordered {
            BlockMatrix::try_new_ordered(&dims, &offs, pairs.iter().copied()).unwrap()
        } else {
            BlockMatrix::new(&dims, &offs, pairs.iter().copied())
        };
        let mut seed = 12345u64;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for &(i, j) in &pairs {
            let b: [[f64; 3]; 3] = std::array::from_fn(|_| std::array::from_fn(|_| 0.1 * next()));
            m.add_block(m.pair(i, j).unwrap(), &b);
        }
        for i in 0..nb {
            let mut d = [[0.0; 3]; 3];
            for (r, row) in d.iter_mut().enumerate() {
                row[r] = 60.0 + next();
            }
            d[0][1] = 0.3;
            d[1][0] = 0.3;
            m.add_block(m.pair(i, i).unwrap(), &d);
        }
        (m, 3 * nb)
    }

    /// Both the stored order's path and faer's own permutation, in both precisions, on a factor faer makes
    /// supernodal: `Ω x = b` solved back to the `x` that gave `b`.
    #[test]
    fn supernodal_substitution_solves_the_system() {
        for ordered in [false, true] {
            let (m, n) = matrix(ordered);
            let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin() + 0.1).collect();
            let mut b = vec![0.0; n];
            m.multiply(&x, &mut b);

            let mut chol = Cholesky::new(&m).unwrap();
            assert!(
                chol.is_supernodal(),
                "the test's factor should be supernodal"
            );
            chol.factorize(&m).unwrap();
            let mut got = b.clone();
            chol.solve_in_place(&mut got);
            let err = max_difference(&got, &x);
            assert!(err < 1e-12, "ordered {ordered}: error {err}");

            let mut chol32 = Cholesky32::new(&m).unwrap();
            chol32.factorize(&m).unwrap();
            let mut got = b.clone();
            chol32.solve_in_place(&mut got);
            let err = max_difference(&got, &x);
            assert!(
                err < 1e-5,
                "single precision, ordered {ordered}: error {err}"
            );
        }
    }

    fn max_difference(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }
}
