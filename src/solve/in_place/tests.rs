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
    let uniform = [
        (11, 12, 10, 1),
        (12, 40, 60, 1),
        (13, 7, 0, 1),
        (14, 150, 220, 1),
    ];
    // The widest supernode met: the grouped updates must have run.
    let mut widest = 0;
    for (seed, nb, extra, u) in cases.into_iter().chain(uniform) {
        let dims: &[usize] = if u == 1 { &[3] } else { &[3, 2, 1] };
        let (mut m, dense) = random_spd_of(seed, nb, extra, dims);
        let (first, last) = m.columns().unwrap().supernodes();
        widest = (0..first.len())
            .map(|c| (last[c] - first[c] + 1) as usize)
            .fold(widest, usize::max);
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
    assert!(widest >= 8, "widest supernode {widest}");
}

#[test]
fn supernodes_are_the_runs_of_columns_with_one_pattern_below() {
    // A path 0–1–2–3 in its own order: each column has one row below, the next; only the last two columns
    // have the same pattern below the run (none), so they are one supernode.
    let dims = [3, 3, 3, 3];
    let offs = [0, 3, 6, 9];
    let path = [(0, 1), (1, 2), (2, 3)];
    let m =
        BlockMatrix::try_new_in_place_in_order(&dims, &offs, path, Some(&[0, 1, 2, 3])).unwrap();
    assert_eq!(
        m.columns().unwrap().supernodes(),
        (vec![0, 1, 2, 2], vec![0, 1, 3, 3])
    );
    // Every block coupled to every other: one supernode of all the columns ...
    let all: Vec<(usize, usize)> = (0..4)
        .flat_map(|a| (a + 1..4).map(move |b| (a, b)))
        .collect();
    let m = BlockMatrix::try_new_in_place(&dims, &offs, all.iter().copied()).unwrap();
    assert_eq!(m.columns().unwrap().supernodes(), (vec![0; 4], vec![3; 4]));
    // ... but not across block sizes.
    let mixed = [3, 2, 3, 3];
    let m = BlockMatrix::try_new_in_place_in_order(&mixed, &[0, 3, 5, 8], all, Some(&[0, 1, 2, 3]))
        .unwrap();
    assert_eq!(
        m.columns().unwrap().supernodes(),
        (vec![0, 1, 2, 2], vec![0, 1, 3, 3])
    );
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
