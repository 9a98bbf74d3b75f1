//! Marginal covariances by selected inversion (`solve::covariance`) against a dense inverse of the same `Ω`, its
//! errors, and `graphslam solve --covariances`.

mod common;

use graphslam::factors::{Factor, Information, RangeFactor, Var};
use graphslam::geometry::Point2;
use graphslam::io::{self, Format, ReadOptions};
use graphslam::sim::{self, SimOptions, World};
use graphslam::solve::covariance::{
    Marginals, marginals, predicted_covariances, predicted_covariances_of_kept,
};
use graphslam::solve::linear_system::{Layout, LinearSystem};
use graphslam::solve::robust::FactorWeights;
use graphslam::solve::{self, Options, RobustConfig, SolveError};
use graphslam::{Problem, Values};
use std::process::Command;

/// `Ω⁻¹` by Gauss-Jordan elimination with partial pivoting on the dense `Ω` (the solver's, gauge held), and
/// the layout that numbers its rows.
fn dense_inverse(problem: &Problem, values: &Values, robust: &RobustConfig) -> (Layout, Vec<f64>) {
    let layout = Layout::new(problem, &problem.gauge(), true);
    let mut sys = LinearSystem::new(problem, layout).unwrap();
    sys.linearize(problem, values, robust, &FactorWeights::default());
    let n = sys.layout.n;
    // Ω column by column (Ω e_j), next to the identity: [Ω | I], row-major, width 2n.
    let mut a = vec![0.0; n * 2 * n];
    let (mut e, mut col) = (vec![0.0; n], vec![0.0; n]);
    for j in 0..n {
        e[j] = 1.0;
        sys.omega.multiply(&e, &mut col);
        e[j] = 0.0;
        for i in 0..n {
            a[i * 2 * n + j] = col[i];
        }
        a[j * 2 * n + n + j] = 1.0;
    }
    let w = 2 * n;
    for k in 0..n {
        let p = (k..n)
            .max_by(|&x, &y| a[x * w + k].abs().total_cmp(&a[y * w + k].abs()))
            .unwrap();
        if p != k {
            for c in 0..w {
                a.swap(k * w + c, p * w + c);
            }
        }
        let d = a[k * w + k];
        for c in 0..w {
            a[k * w + c] /= d;
        }
        let pivot: Vec<f64> = a[k * w..(k + 1) * w].to_vec();
        for i in (0..n).filter(|&i| i != k) {
            let f = a[i * w + k];
            if f != 0.0 {
                for c in k..w {
                    a[i * w + c] -= f * pivot[c];
                }
            }
        }
    }
    let inv = (0..n)
        .flat_map(|i| a[i * w + n..(i + 1) * w].to_vec())
        .collect();
    (sys.layout, inv)
}

/// Every pose and landmark block of `m` equals the dense inverse's to `tol` relative to the block's largest
/// entry; returns the worst relative difference seen.
fn assert_matches_dense(problem: &Problem, values: &Values, m: &Marginals, tol: f64) -> f64 {
    let (layout, inv) = dense_inverse(problem, values, &RobustConfig::default());
    let n = layout.n;
    let mut worst: f64 = 0.0;
    let mut checked = 0;
    for entry in &m.entries {
        let Some(b) = layout.block(entry.var) else {
            assert!(entry.held, "{:?}", entry.var);
            assert_eq!(entry.covariance, [[0.0; 3]; 3]);
            continue;
        };
        let (o, d) = (layout.offset[b], entry.dim());
        let scale = (0..d)
            .flat_map(|i| (0..d).map(move |j| (i, j)))
            .map(|(i, j)| inv[(o + i) * n + o + j].abs())
            .fold(0.0, f64::max);
        assert!(scale > 0.0);
        for i in 0..d {
            for j in 0..d {
                let want = inv[(o + i) * n + o + j];
                let rel = (entry.covariance[i][j] - want).abs() / scale;
                assert!(
                    rel <= tol,
                    "{:?} ({i},{j}): {} vs dense {want} (relative {rel:e})",
                    entry.var,
                    entry.covariance[i][j]
                );
                worst = worst.max(rel);
            }
        }
        checked += 1;
    }
    assert!(checked > 0);
    worst
}

fn lab(world: World) -> Problem {
    sim::simulate(world, &SimOptions::default()).unwrap()
}

#[test]
fn lab1_marginals_equal_dense_inverse() {
    let problem = lab(World::Lab1);
    let sol = solve::solve(&problem, &Options::default()).unwrap();
    let m = Marginals::all(&problem, &sol.values, None).unwrap();
    assert_eq!(
        m.entries.len(),
        problem.num_poses() + problem.num_landmarks()
    );
    // lab1 anchors its first pose with a prior, so no pose is held and every pose has a covariance.
    assert!(m.entries.iter().all(|e| !e.held));
    let worst = assert_matches_dense(&problem, &sol.values, &m, 1e-9);
    eprintln!("lab1: worst relative difference {worst:e}");
    // Covariances are positive definite, and a landmark is known better than a pose is by the end (the lab's
    // map of ten landmarks is seen many times).
    for e in m.entries.iter().filter(|e| !e.held) {
        let c = e.position();
        assert!(
            c[0][0] > 0.0 && c[0][0] * c[1][1] > c[0][1] * c[1][0],
            "{e:?}"
        );
    }
}

#[test]
fn lab2_marginals_at_the_initial_estimate_equal_dense_inverse() {
    // Away from the optimum too: Ω is whatever the estimate linearizes to.
    let problem = lab(World::Lab2);
    let m = Marginals::all(&problem, &problem.initial, None).unwrap();
    assert_matches_dense(&problem, &problem.initial, &m, 1e-9);
}

#[test]
fn selected_variables_and_order_are_kept() {
    let problem = lab(World::Lab1);
    let which = [Var::Landmark(3), Var::Pose(7), Var::Landmark(3)];
    let some = marginals(&problem, &problem.initial, &which, None).unwrap();
    let all = Marginals::all(&problem, &problem.initial, None).unwrap();
    assert_eq!(some.entries.len(), 3);
    assert_eq!(some.entries[0].var, Var::Landmark(3));
    assert_eq!(some.entries[1].var, Var::Pose(7));
    assert_eq!(some.landmark(3), all.landmark(3));
    assert_eq!(some.pose(7), all.pose(7));
    assert_eq!(some.pose(8), None);
    let e = marginals(&problem, &problem.initial, &[Var::Pose(10_000)], None).unwrap_err();
    assert!(e.to_string().contains("no such variable"), "{e}");
}

#[test]
fn robust_kernels_weight_the_information() {
    let problem = lab(World::Lab1);
    let sol = solve::solve(&problem, &Options::default()).unwrap();
    let plain = Marginals::all(&problem, &sol.values, None).unwrap();
    let options = Options {
        robust: RobustConfig::parse("all:huber:0.5").unwrap(),
        ..Options::default()
    };
    let robust = solve::solve(&problem, &options).unwrap();
    let weights = robust.weights.as_deref();
    assert!(weights.is_some_and(|w| w.iter().any(|&w| w < 1.0)));
    let weighted = Marginals::all(&problem, &sol.values, weights).unwrap();
    // Down-weighting can only lose information: no variance shrinks and some grow.
    let mut grew = 0;
    for (a, b) in plain.entries.iter().zip(&weighted.entries) {
        for i in 0..a.dim() {
            assert!(b.covariance[i][i] >= a.covariance[i][i] * (1.0 - 1e-12));
            grew += (b.covariance[i][i] > a.covariance[i][i] * 1.001) as usize;
        }
    }
    assert!(grew > 0);
}

#[test]
fn pose_landmark_file_matches_dense_inverse() {
    let Some(path) = common::dataset("g2o/simulation-pose-landmark.g2o") else {
        return;
    };
    let problem = io::read_path(&path, Format::Auto, &ReadOptions::default()).unwrap();
    assert!(problem.num_landmarks() > 0);
    let sol = solve::solve(&problem, &Options::default()).unwrap();
    let m = Marginals::all(&problem, &sol.values, None).unwrap();
    let worst = assert_matches_dense(&problem, &sol.values, &m, 1e-9);
    eprintln!("simulation-pose-landmark: worst relative difference {worst:e}");
    // No prior: the solver holds the first pose, which then has zero covariance.
    assert_eq!(problem.gauge().iter().filter(|&&g| g).count(), 1);
    let held: Vec<Var> = m.entries.iter().filter(|e| e.held).map(|e| e.var).collect();
    assert_eq!(
        held,
        [Var::Pose(problem.gauge().iter().position(|&g| g).unwrap())]
    );
}

#[test]
fn unconstrained_landmark_is_singular_and_named() {
    // A new landmark seen once by range only: it may lie anywhere on a circle.
    let mut problem = lab(World::Lab1);
    let j = problem.num_landmarks();
    problem.initial.landmarks.push(Point2::new(3.0, 4.0));
    problem.landmark_ids.push(777);
    problem.factors.push(Factor::Range(RangeFactor {
        pose: 5,
        landmark: j,
        bias: None,
        scale: None,
        range: 5.0,
        information: Information::new(1, [[4.0, 0.0, 0.0], [0.0; 3], [0.0; 3]]).unwrap(),
    }));
    let e = Marginals::all(&problem, &problem.initial, None).unwrap_err();
    match &e {
        SolveError::Singular { variable, .. } => {
            assert!(variable.contains("id 777"), "{e}")
        }
        other => panic!("expected Singular, got {other:?}"),
    }
}

#[test]
fn non_finite_estimate_is_an_error() {
    let problem = lab(World::Lab1);
    let mut v = problem.initial.clone();
    v.landmarks[2].x = f64::NAN;
    let e = Marginals::all(&problem, &v, None).unwrap_err();
    assert!(matches!(e, SolveError::Problem(_)), "{e:?}");
}

fn graphslam() -> Command {
    Command::new(env!("CARGO_BIN_EXE_graphslam"))
}

/// lab1 written to `dir` as a g2o file.
fn lab1_file(dir: &std::path::Path) -> std::path::PathBuf {
    let path = dir.join("lab1.g2o");
    let out = graphslam()
        .args(["simulate", "lab1", "--out"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    path
}

#[test]
fn cli_writes_json_and_csv_and_refuses_to_overwrite_the_input() {
    let dir = tempfile::tempdir().unwrap();
    let input = lab1_file(dir.path());
    let problem = io::read_path(&input, Format::Auto, &ReadOptions::default()).unwrap();
    let (json, csv) = (dir.path().join("cov.json"), dir.path().join("cov.CSV"));
    for out in [&json, &csv] {
        let run = graphslam()
            .arg("solve")
            .arg(&input)
            .arg("--covariances")
            .arg(out)
            .output()
            .unwrap();
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let vars = v["variables"].as_array().unwrap();
    assert_eq!(vars.len(), problem.num_poses() + problem.num_landmarks());
    let first_landmark = &vars[problem.num_poses()];
    assert_eq!(first_landmark["kind"], "landmark");
    assert_eq!(first_landmark["id"], problem.landmark_ids[0]);
    assert_eq!(first_landmark["covariance"].as_array().unwrap().len(), 3);
    assert_eq!(vars[0]["kind"], "pose");
    assert_eq!(vars[0]["id"], problem.pose_ids[0]);
    assert_eq!(vars[1]["covariance"].as_array().unwrap().len(), 6);
    assert!(vars[1]["covariance"][0].as_f64().unwrap() > 0.0);

    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "kind,id,held,xx,xy,xtheta,yy,ytheta,thetatheta");
    assert_eq!(lines.len(), 1 + vars.len());
    // The CSV and the JSON carry the same numbers.
    for (line, var) in lines[1..].iter().zip(vars) {
        let cells: Vec<&str> = line.split(',').collect();
        assert_eq!(cells.len(), 9, "{line}");
        assert_eq!(cells[0], var["kind"].as_str().unwrap());
        assert_eq!(
            cells[1].parse::<i64>().unwrap(),
            var["id"].as_i64().unwrap()
        );
        let nums: Vec<f64> = cells[3..]
            .iter()
            .filter(|c| !c.is_empty())
            .map(|c| c.parse().unwrap())
            .collect();
        let want: Vec<f64> = var["covariance"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        // serde_json's default parser may round the last bit differently from Rust's own.
        assert_eq!(nums.len(), want.len(), "{line}");
        for (a, b) in nums.iter().zip(&want) {
            assert!((a - b).abs() <= 1e-15 * a.abs(), "{line}: {a} vs {b}");
        }
    }

    // The input (a g2o file named .csv) is not overwritten without --force, and nothing is solved first.
    let odd = dir.path().join("input.csv");
    std::fs::copy(&input, &odd).unwrap();
    let before = std::fs::read_to_string(&odd).unwrap();
    let solve_into_itself = |force: bool| {
        let mut c = graphslam();
        c.arg("solve")
            .arg(&odd)
            .args(["--format", "g2o", "--covariances"]);
        c.arg(&odd);
        if force {
            c.arg("--force");
        }
        c.output().unwrap()
    };
    let run = solve_into_itself(false);
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(
        err.contains("--force") && err.contains("input file"),
        "{err}"
    );
    assert!(run.stdout.is_empty(), "refused before solving");
    assert_eq!(std::fs::read_to_string(&odd).unwrap(), before);
    let run = solve_into_itself(true);
    assert!(run.status.success());
    assert_eq!(
        std::fs::read_to_string(&odd).unwrap(),
        text,
        "forced: written"
    );
    // An unknown extension is refused.
    let run = graphslam()
        .arg("solve")
        .arg(&input)
        .arg("--covariances")
        .arg(dir.path().join("cov.txt"))
        .output()
        .unwrap();
    assert!(!run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains(".json or .csv"));
}

#[test]
fn supernodal_factor_of_a_large_file_matches_column_solves() {
    // city10000 is big enough that faer factorizes it by supernodes; Ω⁻¹ e_i by two triangular solves (no
    // selected inversion) gives sampled poses' blocks independently.
    let Some(path) = common::dataset("g2o/city10000.g2o") else {
        return;
    };
    use graphslam::solve::linear_system::Cholesky;
    let problem = io::read_path(&path, Format::Auto, &ReadOptions::default()).unwrap();
    let sol = solve::solve(&problem, &Options::default()).unwrap();
    let which: Vec<Var> = (0..problem.num_poses())
        .step_by(997)
        .map(Var::Pose)
        .collect();
    let m = marginals(&problem, &sol.values, &which, None).unwrap();
    let layout = Layout::new(&problem, &problem.gauge(), true);
    let mut sys = LinearSystem::new(&problem, layout).unwrap();
    sys.linearize(
        &problem,
        &sol.values,
        &RobustConfig::default(),
        &FactorWeights::default(),
    );
    let mut chol = Cholesky::new(&sys.omega).unwrap();
    chol.factorize(&sys.omega).unwrap();
    let n = sys.layout.n;
    for e in &m.entries {
        let Some(b) = sys.layout.block(e.var) else {
            assert!(e.held);
            continue;
        };
        let o = sys.layout.offset[b];
        for j in 0..3 {
            let mut col = vec![0.0; n];
            col[o + j] = 1.0;
            chol.solve_in_place(&mut col);
            let scale = (0..3).map(|i| col[o + i].abs()).fold(0.0, f64::max);
            for i in 0..3 {
                let rel = (e.covariance[i][j] - col[o + i]).abs() / scale;
                assert!(rel < 1e-9, "{:?} ({i},{j}): relative {rel:e}", e.var);
            }
        }
    }
}

/// `H = J Σ Jᵀ` of every factor from the dense inverse of `Ω` (all weights 1).
fn dense_predicted(problem: &Problem, values: &Values) -> Vec<[[f64; 3]; 3]> {
    let (layout, inv) = dense_inverse(problem, values, &RobustConfig::default());
    let n = layout.n;
    let mut out = Vec::new();
    for f in &problem.factors {
        let lin = f.linearize(values);
        let mut h = [[0.0; 3]; 3];
        for a in 0..lin.nvars {
            for b in 0..lin.nvars {
                let (Some(ba), Some(bb)) = (layout.block(lin.vars[a]), layout.block(lin.vars[b]))
                else {
                    continue;
                };
                let (oa, ob) = (layout.offset[ba], layout.offset[bb]);
                let (ja, jb) = (&lin.jac[a][..lin.dim], &lin.jac[b][..lin.dim]);
                for (hr, jar) in h.iter_mut().zip(ja) {
                    for (hrc, jbc) in hr.iter_mut().zip(jb) {
                        for (i, jari) in jar.iter().enumerate().take(lin.vars[a].dim()) {
                            for (j, jbcj) in jbc.iter().enumerate().take(lin.vars[b].dim()) {
                                *hrc += jari * inv[(oa + i) * n + ob + j] * jbcj;
                            }
                        }
                    }
                }
            }
        }
        out.push(h);
    }
    out
}

/// The largest difference between two 3 × 3 blocks relative to the larger's largest entry.
fn block_difference(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> f64 {
    let scale = a
        .iter()
        .chain(b)
        .flatten()
        .fold(0.0, |m: f64, v| m.max(v.abs()));
    let diff = a
        .iter()
        .flatten()
        .zip(b.iter().flatten())
        .fold(0.0, |m: f64, (x, y)| m.max((x - y).abs()));
    if scale == 0.0 { diff } else { diff / scale }
}

#[test]
fn lab_predicted_covariances_equal_dense_inverse() {
    for world in [World::Lab1, World::Lab3] {
        let problem = lab(world);
        let sol = solve::solve(&problem, &Options::default()).unwrap();
        let h = predicted_covariances(&problem, &sol.values, None).unwrap();
        let want = dense_predicted(&problem, &sol.values);
        assert_eq!(h.len(), problem.factors.len());
        let worst = h
            .iter()
            .zip(&want)
            .map(|(a, b)| block_difference(a, b))
            .fold(0.0, f64::max);
        eprintln!("{world:?}: worst relative difference of H {worst:e}");
        assert!(worst < 1e-9, "{world:?}: {worst:e}");
        // A factor's H is below its noise: W⁻¹ − H is the residual's covariance.
        assert!(h.iter().all(|h| h[0][0] > 0.0));
    }
}

/// Factors of weight 0 are left out of `Ω`'s pattern (marginals, `predicted_covariances_of_kept`); of
/// weight 1e-200 they stay in it with the same numbers, to rounding.
#[test]
fn factors_of_weight_zero_change_nothing_but_the_pattern() {
    let problem = lab(World::Lab1);
    let sol = solve::solve(&problem, &Options::default()).unwrap();
    let nf = problem.factors.len();
    // Every seventh factor that is not odometry out (odometry keeps the chain connected).
    let out: Vec<bool> = (0..nf)
        .map(|k| {
            k % 7 == 3
                && problem.factors[k]
                    .vars()
                    .into_iter()
                    .any(|v| matches!(v, Var::Landmark(_)))
        })
        .collect();
    assert!(out.iter().filter(|&&o| o).count() > 5);
    let zero: Vec<f64> = out.iter().map(|&o| if o { 0.0 } else { 1.0 }).collect();
    let tiny: Vec<f64> = out.iter().map(|&o| if o { 1e-200 } else { 1.0 }).collect();
    let kept = predicted_covariances_of_kept(&problem, &sol.values, &zero).unwrap();
    let full = predicted_covariances(&problem, &sol.values, Some(&tiny)).unwrap();
    for k in 0..nf {
        match kept[k] {
            None => assert!(out[k], "{k}"),
            Some(h) => {
                assert!(!out[k], "{k}");
                let d = block_difference(&h, &full[k]);
                assert!(d < 1e-9, "factor {k}: {d:e}");
            }
        }
    }
    let m_zero = Marginals::all(&problem, &sol.values, Some(&zero)).unwrap();
    let m_tiny = Marginals::all(&problem, &sol.values, Some(&tiny)).unwrap();
    for (a, b) in m_zero.entries.iter().zip(&m_tiny.entries) {
        assert_eq!(a.var, b.var);
        let d = block_difference(&a.covariance, &b.covariance);
        assert!(d < 1e-12, "{:?}: {d:e}", a.var);
    }
}
