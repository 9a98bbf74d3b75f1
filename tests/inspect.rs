//! `graphslam omega` and `graphslam graph`: the loop closure, the new blocks, the reduced pattern against a
//! dense Schur complement, DOT counts per representation, and usage errors.

use graphslam::factors::{FactorKind, Var};
use graphslam::io::{self, Format, ReadOptions};
use graphslam::plot::{self, OmegaPicture, Representation};
use graphslam::solve::linear_system::{Layout, LinearSystem};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

fn graphslam(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_graphslam"))
        .args(args)
        .output()
        .unwrap()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("graphslam-inspect-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Nine poses on a line (x0 … x8, odometry), landmark A seen from x0, x1, x2, then again from x7 and x8;
/// landmark B seen from x3 and x4. With a gap of 3, the sighting of A from x7 closes the loop.
fn resighting_graph(dir: &Path) -> PathBuf {
    let mut s = String::new();
    for i in 0..9 {
        s += &format!("VERTEX_SE2 {i} {}.1 0.05 0.01\n", i);
    }
    s += "VERTEX_XY 100 1.0 2.0\nVERTEX_XY 101 3.5 -2.0\nFIX 0\n";
    for i in 0..8 {
        s += &format!("EDGE_SE2 {i} {} 1 0 0 100 0 0 100 0 400\n", i + 1);
    }
    for (p, l, dx, dy) in [
        (0, 100, 1.0, 2.0),
        (1, 100, 0.0, 2.0),
        (2, 100, -1.0, 2.0),
        (3, 101, 0.5, -2.0),
    ] {
        s += &format!("EDGE_SE2_XY {p} {l} {dx} {dy} 50 0 50\n");
    }
    for (p, l, dx, dy) in [
        (4, 101, -0.5, -2.0),
        (7, 100, -6.0, 2.0),
        (8, 100, -7.0, 2.0),
    ] {
        s += &format!("EDGE_SE2_XY {p} {l} {dx} {dy} 50 0 50\n");
    }
    let path = dir.join("resight.g2o");
    std::fs::write(&path, s).unwrap();
    path
}

fn read(path: &Path) -> graphslam::Problem {
    io::read_path(path, Format::G2o, &ReadOptions::default()).unwrap()
}

fn block_set(p: &OmegaPicture) -> BTreeSet<(usize, usize)> {
    p.blocks.iter().map(|b| (b.row, b.col)).collect()
}

#[test]
fn loop_closure_is_found_where_it_is() {
    let dir = temp_dir("loop");
    let problem = read(&resighting_graph(&dir));
    let order = plot::TimeOrder::new(&problem);
    // The time order: A right after x0, B right after x3.
    assert_eq!(
        &order.vars[..3],
        &[Var::Pose(0), Var::Landmark(0), Var::Pose(1)]
    );
    assert_eq!(order.position(Var::Landmark(1)), 5);
    let k = plot::first_loop_closure(&problem, &order, 3).expect("a closure");
    // Before it: 7 odometry factors up to x7 and the 5 sightings from x0..x4.
    assert_eq!(k, 12);
    let f = order.factors[k];
    assert_eq!(
        &*problem.factors[f].vars(),
        &[Var::Pose(7), Var::Landmark(0)]
    );
    // A gap of 5 poses (x2 to x7) is not more than 5: no closure.
    assert_eq!(plot::first_loop_closure(&problem, &order, 5), None);
    // A between factor of non-consecutive poses closes a loop at once.
    let mut text = std::fs::read_to_string(dir.join("resight.g2o")).unwrap();
    text += "EDGE_SE2 5 1 -4 0 0 100 0 0 100 0 400\n";
    std::fs::write(dir.join("loop.g2o"), text).unwrap();
    let p2 = read(&dir.join("loop.g2o"));
    let o2 = plot::TimeOrder::new(&p2);
    let k2 = plot::first_loop_closure(&p2, &o2, 100).unwrap();
    assert_eq!(
        &*p2.factors[o2.factors[k2]].vars(),
        &[Var::Pose(5), Var::Pose(1)]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn new_blocks_are_counted_per_picture() {
    let dir = temp_dir("new");
    let problem = read(&resighting_graph(&dir));
    let seq = plot::omega_sequence(&problem, &problem.initial, 3).unwrap();
    let names: Vec<&str> = seq.pictures.iter().map(|p| p.name).collect();
    assert_eq!(
        names,
        ["a-before-loop", "b-after-loop", "c-end", "d-reduced"]
    );
    let [a, b, c, d] = &seq.pictures[..] else {
        unreachable!()
    };
    // (a): x0..x7 and both landmarks (10 variables): 10 diagonal, 7 odometry and 5 sighting pairs.
    assert_eq!(
        (a.present, a.blocks.len(), a.new_blocks()),
        (10, 10 + 2 * 12, 0)
    );
    // (b) adds the pair (x7, A) in both triangles.
    assert_eq!((b.present, b.new_blocks()), (10, 2));
    let fresh: BTreeSet<_> = block_set(b).difference(&block_set(a)).copied().collect();
    let (x7, la) = (10 - 1, 1);
    assert_eq!(fresh, BTreeSet::from([(la, x7), (x7, la)]));
    // (c) adds x8: its diagonal, (x7, x8) and (x8, A).
    assert_eq!((c.present, c.new_blocks()), (11, 5));
    assert_eq!(block_set(c).difference(&block_set(b)).count(), 5);
    // (d) over the 9 poses: A links its observers {0, 1, 2, 7, 8} pairwise; 7 of those 10 pairs are not
    // odometry pairs, so 14 new blocks; B's observers x3, x4 are consecutive already.
    assert_eq!((d.present, d.new_blocks()), (9, 14));
    assert_eq!(d.blocks.len(), 9 + 2 * 8 + 14);
    assert!(d.blocks.iter().all(|b| b.log10_norm.is_finite()));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The dense Schur complement `Ω_pp − Ω_pl Ω_ll⁻¹ Ω_lp` of the full Ω at the file's estimate.
fn dense_schur(problem: &graphslam::Problem) -> (Vec<Vec<f64>>, usize) {
    let layout = Layout::new(problem, &[], true);
    let np = 3 * problem.num_poses();
    let mut sys = LinearSystem::new(problem, layout).unwrap();
    sys.linearize(
        problem,
        &problem.initial,
        &Default::default(),
        &Default::default(),
    );
    let n = sys.layout.n;
    let mut m = vec![vec![0.0; n]; n];
    for (r, c) in sys.omega.block_pairs() {
        let blk = sys.omega.get_block(sys.omega.pair(r, c).unwrap());
        let (or, oc) = (sys.layout.offset[r], sys.layout.offset[c]);
        for i in 0..sys.layout.dim(r) {
            for j in 0..sys.layout.dim(c) {
                m[or + i][oc + j] = blk[i][j];
                m[oc + j][or + i] = blk[i][j];
            }
        }
    }
    // Eliminate the landmark unknowns one by one (Gaussian elimination of the trailing block).
    for k in (np..n).rev() {
        let piv = m[k][k];
        let pivot_row = m[k].clone();
        for row in m.iter_mut().take(k) {
            let f = row[k] / piv;
            for (v, p) in row.iter_mut().zip(&pivot_row).take(k) {
                *v -= f * p;
            }
        }
    }
    (m, np)
}

#[test]
fn reduced_pattern_is_the_schur_complement_pattern() {
    let dir = temp_dir("schur");
    let problem = read(&resighting_graph(&dir));
    let seq = plot::omega_sequence(&problem, &problem.initial, 3).unwrap();
    let d = seq.pictures.last().unwrap();
    let (s, np) = dense_schur(&problem);
    let scale = (0..np).map(|i| s[i][i].abs()).fold(0.0, f64::max);
    let mut dense = BTreeSet::new();
    for a in 0..np / 3 {
        for b in 0..np / 3 {
            let norm: f64 = (0..3)
                .flat_map(|i| (0..3).map(move |j| (i, j)))
                .map(|(i, j)| s[3 * a + i][3 * b + j].powi(2))
                .sum::<f64>()
                .sqrt();
            if norm > 1e-12 * scale {
                dense.insert((a, b));
                // The magnitudes agree too.
                let ours = d
                    .blocks
                    .iter()
                    .find(|x| (x.row, x.col) == (a, b))
                    .expect("block in (d)");
                assert!((ours.log10_norm - norm.log10()).abs() < 1e-9, "{a},{b}");
            }
        }
    }
    assert_eq!(block_set(d), dense);
    let _ = std::fs::remove_dir_all(&dir);
}

fn lab1(dir: &Path) -> PathBuf {
    let file = dir.join("lab1.g2o");
    let out = graphslam(&["simulate", "lab1", "--out", file.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    file
}

/// (nodes, edges) of a DOT file: one line per node (`id [`) and per edge (`a -- b` or `a -> b`).
fn dot_counts(path: &Path) -> (usize, usize) {
    let text = std::fs::read_to_string(path).unwrap();
    let edges = text
        .lines()
        .filter(|l| l.contains(" -- ") || l.contains(" -> "))
        .count();
    let nodes = text
        .lines()
        .filter(|l| !l.contains(" -- ") && !l.contains(" -> "))
        .filter(|l| {
            l.trim_start()
                .split(' ')
                .next()
                .is_some_and(|w| w.len() > 1 && w[1..].bytes().all(|c| c.is_ascii_digit()))
        })
        .filter(|l| l.contains(" ["))
        .count();
    (nodes, edges)
}

#[test]
fn dot_counts_per_representation_for_lab1() {
    let dir = temp_dir("dot");
    let file = lab1(&dir);
    let problem = read(&file);
    let vars = problem.num_poses() + problem.num_landmarks() + problem.initial.biases.len();
    let nf = problem.factors.len();
    let arity: usize = problem.factors.iter().map(|f| f.vars().len()).sum();
    let mut pairs = BTreeSet::new();
    for f in &problem.factors {
        let v = f.vars();
        for a in 0..v.len() {
            for b in a + 1..v.len() {
                pairs.insert((v[a].min(v[b]), v[a].max(v[b])));
            }
        }
    }
    // Bayes net: a motion factor is one arrow (no node); a prior a root node and one arrow; any other factor a
    // node z with an arrow from each of its variables.
    let mut chained = BTreeSet::new();
    let (mut bn_nodes, mut bn_edges) = (vars, 0);
    for f in &problem.factors {
        let motion = matches!(f.kind(), FactorKind::Odometry | FactorKind::Between)
            && matches!(*f.vars(), [Var::Pose(a), Var::Pose(b)] if a.abs_diff(b) == 1 && chained.insert((a.min(b), a.max(b))));
        if motion {
            bn_edges += 1;
        } else {
            bn_nodes += 1;
            bn_edges += f.vars().len();
        }
    }
    let run = |r: &str| {
        let out = dir.join(format!("{r}.dot"));
        let o = graphslam(&[
            "graph",
            file.to_str().unwrap(),
            "--as",
            r,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        dot_counts(&out)
    };
    assert_eq!(run("factor-graph"), (vars + nf, arity));
    assert_eq!(run("mrf"), (vars, pairs.len()));
    assert_eq!(run("bayes-net"), (bn_nodes, bn_edges));
    // lab1 (seed 1): 159 poses, 10 landmarks; 1 prior, 158 controls, 339 sightings.
    assert_eq!((vars, nf, arity, pairs.len()), (169, 498, 995, 497));
    assert_eq!((bn_nodes, bn_edges), (169 + 1 + 339, 1 + 158 + 2 * 339));
    // The library's drawing agrees with the DOT file.
    let d =
        plot::graph_drawing(&problem, &problem.initial, Representation::BayesNet, None).unwrap();
    assert_eq!(
        (d.nodes.len(), d.edges.len(), d.directed),
        (bn_nodes, bn_edges, true)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn windows_and_pictures_through_the_binary() {
    let dir = temp_dir("window");
    let file = lab1(&dir);
    let f = file.to_str().unwrap();
    let png = dir.join("w.png");
    let o = graphslam(&[
        "graph",
        f,
        "--as",
        "bayes-net",
        "--poses",
        "0..=20",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("poses 0–20"));
    let bytes = std::fs::read(&png).unwrap();
    assert!(bytes.len() > 20_000 && bytes.starts_with(b"\x89PNG"));
    let svg = dir.join("w.svg");
    let o = graphslam(&[
        "graph",
        f,
        "--as",
        "mrf",
        "--poses",
        "10..30",
        "--out",
        svg.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("<svg") && text.contains("x10") && !text.contains(">x30<"));
    // Usage errors: exit 2, naming the flag and the file's extent.
    for (args, needle) in [
        (vec!["--poses", "5..900"], "159 poses"),
        (vec!["--poses", "9..3"], "empty"),
        (vec!["--poses", "a..b"], "not a pose window"),
        (vec!["--as", "tree"], "factor-graph"),
    ] {
        let mut all = vec!["graph", f, "--out", png.to_str().unwrap()];
        all.extend(args);
        let o = graphslam(&all);
        assert_eq!(o.status.code(), Some(2), "{all:?}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(needle),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let bad_ext = graphslam(&["graph", f, "--out", dir.join("x.pdf").to_str().unwrap()]);
    assert_eq!(bad_ext.status.code(), Some(2));
    // A missing file is an error (exit 1) naming it.
    let missing = graphslam(&[
        "graph",
        dir.join("none.g2o").to_str().unwrap(),
        "--out",
        png.to_str().unwrap(),
    ]);
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("none.g2o"));
    let over = graphslam(&[
        "omega",
        f,
        "--out",
        dir.to_str().unwrap(),
        "--input-format",
        "g2o",
    ]);
    assert!(over.status.success());
    let text = String::from_utf8_lossy(&over.stdout);
    assert!(
        text.contains("first loop closure") && text.contains("(d) the reduced pose system"),
        "{text}"
    );
    for name in ["a-before-loop", "b-after-loop", "c-end", "d-reduced"] {
        assert!(
            dir.join(format!("lab1-omega-{name}.png")).is_file(),
            "{name}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
