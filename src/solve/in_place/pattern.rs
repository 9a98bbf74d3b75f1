//! `L`'s pattern from the block elimination tree, and whether faer's supernodal factorization should take it.

use super::NONE;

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

/// Floating-point operations per entry of `L` (counted as faer counts them, on the scalar column counts) above
/// which faer's supernodal factorization is faster than this module's. Measured with
/// `examples/factor_timing.rs` and whole solves (DESIGN 50): Manhattan worlds of 5 000 and 8 500 poses (70
/// and 88 per entry) and city10000 (42) solve faster in place, one of 10⁴ poses (109) alike, one of 2·10⁴
/// (154) a fifth slower. faer's own rule, 40 (its `SupernodalThreshold::AUTO` times its ratio factor),
/// was the threshold before the supernodes here ([`super::Columns::supernodes`]).
pub const SUPERNODAL_FLOPS_PER_ENTRY: f64 = 100.0;

/// Whether faer's supernodal factorization should take the pattern: more than
/// `SUPERNODAL_FLOPS_PER_ENTRY` operations per entry of `L`.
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
    flops / nnz.max(1.0) > SUPERNODAL_FLOPS_PER_ENTRY
}
