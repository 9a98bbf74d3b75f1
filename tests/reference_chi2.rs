//! The engine against g2o 2.3's Levenberg-Marquardt on the shared data sets (reference figures in
//! `../shared/datasets/README.md`): initial and final χ² agree to a relative 1e-4.

mod common;

use graphslam::io::{self, Format, ReadOptions};
use graphslam::solve::{self, Algorithm, Options};

fn check(rel: &str, chi2_initial: f64, chi2_final: f64) {
    let Some(path) = common::dataset(rel) else {
        return;
    };
    let problem = io::read_path(&path, Format::Auto, &ReadOptions::default()).unwrap();
    let s = solve::solve(
        &problem,
        &Options {
            algorithm: Algorithm::LevenbergMarquardt,
            ..Options::default()
        },
    )
    .unwrap();
    let rel0 = (s.summary.chi2_initial - chi2_initial).abs() / chi2_initial;
    let rel1 = (s.summary.chi2_final - chi2_final).abs() / chi2_final;
    assert!(
        rel0 <= 1e-4,
        "{rel}: initial chi2 {} vs reference {chi2_initial}",
        s.summary.chi2_initial
    );
    assert!(
        rel1 <= 1e-4,
        "{rel}: final chi2 {} vs reference {chi2_final} ({:?})",
        s.summary.chi2_final,
        s.summary.stop_reason
    );
    assert!(s.summary.converged, "{rel}: {:?}", s.summary.stop_reason);
}

#[test]
fn simulation_pose_landmark() {
    check("g2o/simulation-pose-landmark.g2o", 3030.31, 474.0995);
}

#[test]
fn simulation_pose_pose() {
    check("g2o/simulation-pose-pose.g2o", 138862238.0, 8269.42);
}

#[test]
fn dlr() {
    check("g2o/dlr.g2o", 369655329.0, 56860.35);
}

#[test]
fn intel() {
    check("g2o/intel.g2o", 1795139.0, 359.996);
}

#[test]
fn m3500() {
    check("g2o/M3500.g2o", 2566668.0, 137.913);
}

#[test]
fn toro_w100() {
    check("toro/w100.graph", 76.953, 1.13783);
}

/// GraphSLAM (reduce/solve/recover) reaches the same minimum as LM on a file with landmarks.
#[test]
fn graphslam_on_simulation_pose_landmark() {
    let Some(path) = common::dataset("g2o/simulation-pose-landmark.g2o") else {
        return;
    };
    let problem = io::read_path(&path, Format::Auto, &ReadOptions::default()).unwrap();
    let o = Options {
        algorithm: Algorithm::Graphslam,
        max_iterations: 50,
        ..Options::default()
    };
    let s = solve::solve(&problem, &o).unwrap();
    assert!(
        (s.summary.chi2_final - 474.0995).abs() / 474.0995 <= 1e-4,
        "{}",
        s.summary.chi2_final
    );
}

/// With every vertex line deleted, the graph is initialised along a spanning tree (landmarks from their first
/// observation) and still reaches the reference minimum.
fn check_stripped(rel: &str, chi2_final: f64) {
    let Some(path) = common::dataset(rel) else {
        return;
    };
    let text = std::fs::read_to_string(&path).unwrap();
    let stripped: String = text
        .lines()
        .filter(|l| !l.starts_with("VERTEX"))
        .map(|l| format!("{l}\n"))
        .collect();
    let out = std::env::temp_dir().join(format!(
        "graphslam-stripped-{}-{}",
        std::process::id(),
        path.file_name().unwrap().to_string_lossy()
    ));
    std::fs::write(&out, stripped).unwrap();
    let problem = io::read_path(&out, Format::Auto, &ReadOptions::default()).unwrap();
    let s = solve::solve(&problem, &Options::default()).unwrap();
    let rel1 = (s.summary.chi2_final - chi2_final).abs() / chi2_final;
    assert!(
        rel1 <= 1e-4,
        "{rel} without vertices: chi2 {} vs {chi2_final}",
        s.summary.chi2_final
    );
    let _ = std::fs::remove_file(out);
}

#[test]
fn m3500_without_vertex_lines() {
    check_stripped("g2o/M3500.g2o", 137.913);
}

#[test]
fn simulation_pose_landmark_without_vertex_lines() {
    check_stripped("g2o/simulation-pose-landmark.g2o", 474.0995);
}

/// Dogleg and Gauss-Newton reach g2o's minimum too.
#[test]
fn every_optimizer_reaches_the_reference_on_intel_and_dlr() {
    for (rel, chi2) in [("g2o/intel.g2o", 359.996), ("g2o/dlr.g2o", 56860.35)] {
        let Some(path) = common::dataset(rel) else {
            return;
        };
        let problem = io::read_path(&path, Format::Auto, &ReadOptions::default()).unwrap();
        for algorithm in [Algorithm::GaussNewton, Algorithm::Dogleg] {
            let s = solve::solve(
                &problem,
                &Options {
                    algorithm,
                    ..Options::default()
                },
            )
            .unwrap();
            let r = (s.summary.chi2_final - chi2).abs() / chi2;
            assert!(
                r <= 1e-4,
                "{rel} {algorithm:?}: {} vs {chi2}",
                s.summary.chi2_final
            );
        }
    }
}

/// The Schur solver (landmarks eliminated, poses solved, landmarks recovered) under Levenberg-Marquardt and
/// dogleg reaches g2o's minimum on a file with landmarks, as the full Cholesky does. (dlr takes 1.6 s and
/// 2.4 s this way, so it is measured from the CLI rather than tested here.)
#[test]
fn schur_under_lm_and_dogleg_on_simulation_pose_landmark() {
    let Some(path) = common::dataset("g2o/simulation-pose-landmark.g2o") else {
        return;
    };
    let problem = io::read_path(&path, Format::Auto, &ReadOptions::default()).unwrap();
    for algorithm in [Algorithm::LevenbergMarquardt, Algorithm::Dogleg] {
        let s = solve::solve(
            &problem,
            &Options {
                algorithm,
                linear_solver: solve::LinearSolver::Schur,
                ..Options::default()
            },
        )
        .unwrap();
        assert!(
            s.summary.converged,
            "{algorithm:?}: {:?}",
            s.summary.stop_reason
        );
        assert!(
            (s.summary.chi2_final - 474.0995).abs() / 474.0995 <= 1e-4,
            "{algorithm:?}: {}",
            s.summary.chi2_final
        );
    }
}

/// Driven to a relative decrease of 10⁻¹⁵ from the chordal start, intel's run reaches χ²'s rounding: a step whose model
/// promises less than 10⁻¹² of χ² and fails ends the run at once (no improvement), where each further
/// trial would be a factorization that cannot do better (six of them before, in the last iteration).
#[test]
fn a_failed_step_below_rounding_ends_the_run_at_once() {
    let Some(path) = common::dataset("g2o/intel.g2o") else {
        return;
    };
    let mut problem = io::read_path(&path, Format::Auto, &ReadOptions::default()).unwrap();
    // From the chordal start, as `graphslam solve` takes it.
    problem.initial = solve::chordal::chordal(&problem, &problem.initial).unwrap();
    let s = solve::solve(
        &problem,
        &Options {
            relative_decrease: 1e-15,
            ..Options::default()
        },
    )
    .unwrap();
    assert_eq!(s.summary.stop_reason, solve::StopReason::NoImprovement);
    let most = s.trace.iterations.iter().map(|i| i.rejected).max();
    assert!(most <= Some(1), "{:?}", s.trace.iterations);
    assert!((s.summary.chi2_final - 359.9961).abs() < 1e-3);
}
