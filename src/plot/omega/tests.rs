use super::super::test_util::*;
use super::*;

/// The pattern of a small landmark SLAM problem: a chain of poses (odometry: diagonal and first
/// off-diagonals), each pose seeing 2–3 landmarks, one loop closure; both triangles.
fn pattern(n_poses: usize, n_lm: usize) -> Vec<(usize, usize)> {
    let mut b = vec![];
    let mut sym = |r: usize, c: usize| {
        b.push((r, c));
        b.push((c, r));
    };
    for i in 0..n_poses {
        sym(i, i);
        if i + 1 < n_poses {
            sym(i, i + 1);
        }
        for k in 0..3 {
            if (i + k) % 2 == 0 {
                sym(i, n_poses + (i * n_lm / n_poses + k) % n_lm);
            }
        }
    }
    sym(0, n_poses - 1);
    for j in 0..n_lm {
        sym(n_poses + j, n_poses + j);
    }
    b
}

#[test]
fn renders_png_and_svg() {
    let dir = temp_dir("omega");
    let blocks = pattern(40, 12);
    let title = "Circle world: information matrix";
    for ext in ["png", "svg"] {
        let path = dir.join(format!("omega.{ext}"));
        omega_figure(title, 40, 12, &blocks, &path).unwrap();
        if ext == "png" {
            assert_png(&path, 10_000);
        } else {
            assert_svg(
                &path,
                &[title, "column block", "pose–landmark", "40 pose blocks"],
            );
        }
    }
    cleanup(&dir);
}

#[test]
fn large_pattern_is_binned() {
    let dir = temp_dir("omega-large");
    let blocks = pattern(7000, 2000);
    let path = dir.join("large.svg");
    let t = std::time::Instant::now();
    omega_figure("large", 7000, 2000, &blocks, &path).unwrap();
    eprintln!(
        "large omega: {} blocks, {:.3} s",
        blocks.len(),
        t.elapsed().as_secs_f64()
    );
    let svg = std::fs::read_to_string(&path).unwrap();
    assert!(
        svg.contains("1 cell = 29×29 blocks"),
        "9000 rows binned into 2 px cells of a ~620 px plot"
    );
    // Bounded by the grid, not the block count.
    let rects = svg.matches("<rect").count();
    assert!(
        rects < 20_000 && rects < blocks.len() / 3,
        "{rects} rects for {} blocks",
        blocks.len()
    );
    let png = dir.join("large.png");
    omega_figure("large", 7000, 2000, &blocks, &png).unwrap();
    assert_png(&png, 10_000);
    cleanup(&dir);
}

#[test]
fn bad_and_empty_inputs() {
    let dir = temp_dir("omega-edge");
    let err = omega_figure("x", 2, 1, &[(0, 3)], &dir.join("a.png")).unwrap_err();
    assert!(matches!(err, PlotError::InvalidInput(_)), "{err}");
    omega_figure("empty", 0, 0, &[], &dir.join("e.png")).unwrap();
    assert_png(&dir.join("e.png"), 5_000);
    omega_figure(
        "poses only",
        3,
        0,
        &[(0, 0), (1, 1), (2, 2), (0, 1)],
        &dir.join("p.svg"),
    )
    .unwrap();
    assert_svg(
        &dir.join("p.svg"),
        &["4 nonzero blocks", "44 % of all blocks"],
    );
    cleanup(&dir);
}

#[test]
fn bins_do_not_straddle_the_boundary() {
    let b = Bins::new(10, 5, 4);
    assert_eq!(b.count(), 3 + 2);
    assert_eq!((b.cell(9), b.cell(10), b.cell(14)), (2, 3, 4));
    assert_eq!(
        (b.span(2), b.span(3), b.span(4)),
        ((8, 10), (10, 14), (14, 15))
    );
    // Every block lies in the span of its cell.
    for i in 0..15 {
        let (s, e) = b.span(b.cell(i));
        assert!(s <= i && i < e);
    }
    let empty = Bins::new(0, 0, 1);
    assert_eq!(empty.count(), 0);
}

#[test]
fn percent_format() {
    assert_eq!(fmt_percent(44.4), "44 %");
    assert_eq!(fmt_percent(3.456), "3.5 %");
    assert_eq!(fmt_percent(0.0123), "0.012 %");
    assert_eq!(fmt_percent(0.0), "0 %");
}

#[test]
fn fill_pictures_render() {
    let p = crate::sim::simulate(crate::sim::World::Lab1, &Default::default()).unwrap();
    let seq = omega_sequence(&p, &p.initial, DEFAULT_LOOP_GAP).unwrap();
    assert_eq!(seq.pictures.len(), 4);
    let dir = temp_dir("omega-fill");
    for pic in &seq.pictures {
        let svg = dir.join(format!("{}.svg", pic.name));
        omega_fill_figure("lab1 Ω", pic, &svg).unwrap();
        let blocks = format!("{} nonzero blocks", pic.blocks.len());
        assert_svg(&svg, &["lab1 Ω", &blocks, "log10"]);
        let png = dir.join(format!("{}.png", pic.name));
        omega_fill_figure("lab1 Ω", pic, &png).unwrap();
        assert_png(&png, 10_000);
    }
    // (b) rings its two new blocks; (a) has nothing to compare with.
    let b = std::fs::read_to_string(dir.join("b-after-loop.svg")).unwrap();
    assert!(b.contains("ringed: new") && b.contains("2 new blocks"));
    cleanup(&dir);
}

#[test]
fn a_row_of_cells_is_drawn_as_runs_of_equal_codes() {
    let row = [0, 1, 1, 0, 2, 2, 3, 0, 0];
    let runs: Vec<_> = cell_runs(&row, false).collect();
    assert_eq!(runs, vec![(1, 3, 1), (4, 6, 2), (6, 7, 3)]);
    let cells: Vec<_> = cell_runs(&row, true).collect();
    assert_eq!(
        cells,
        vec![(1, 2, 1), (2, 3, 1), (4, 5, 2), (5, 6, 2), (6, 7, 3)]
    );
    assert_eq!(cell_runs(&[0, 0], false).count(), 0);
    assert_eq!(cell_runs(&[], false).count(), 0);
}
