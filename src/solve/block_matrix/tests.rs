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

proptest::proptest! {
    /// The counting sort gives the distinct `(min, max)` pairs in the order a comparison sort gives,
    /// diagonal pairs dropped, whatever the order and repetition of the input.
    #[test]
    fn off_diagonal_pairs_are_the_sorted_distinct_pairs(
        nb in 1usize..40,
        raw in proptest::collection::vec((0usize..40, 0usize..40), 0..300),
    ) {
        let pairs: Vec<(usize, usize)> = raw.iter().map(|&(a, b)| (a % nb, b % nb)).collect();
        let mut expected: Vec<(u32, u32)> = pairs
            .iter()
            .filter(|(a, b)| a != b)
            .map(|&(a, b)| (a.min(b) as u32, a.max(b) as u32))
            .collect();
        expected.sort_unstable();
        expected.dedup();
        let got = layout::off_diagonal_pairs(nb, pairs.iter().copied()).unwrap();
        proptest::prop_assert_eq!(got, expected);
    }
}
