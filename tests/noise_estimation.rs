//! `--estimate-noise`: variance component estimation iterated with the solve (src/solve/vce.rs).

#![allow(clippy::needless_range_loop)]

use graphslam::eval;
use graphslam::factors::{FactorKind, Information};
use graphslam::lab::{self, LabCase};
use graphslam::sim::{self, LabNoise, SimOptions, World};
use graphslam::solve::covariance::predicted_covariances;
use graphslam::solve::vce::{Grouping, VceOptions, estimate_noise};
use std::process::Command;

fn position_mae(run: &lab::LabRun) -> f64 {
    let m = run.errors.as_ref().unwrap().mae;
    0.5 * (m[0] + m[1])
}

/// Σ_i tr(W_i J_i Σ J_iᵀ) = tr(Σ Ω) = n: the redundancies of all factors add up to observations minus
/// unknowns, at any estimate.
#[test]
fn redundancies_sum_to_observations_minus_unknowns() {
    let p = sim::simulate(World::Lab1, &SimOptions::default()).unwrap();
    let solve = lab::solve_options(graphslam::solve::Algorithm::Graphslam, None, None);
    let solution = graphslam::solve::solve(&p, &solve).unwrap();
    for values in [&p.initial, &solution.values] {
        let h = predicted_covariances(&p, values, None).unwrap();
        let (mut m, mut trace) = (0usize, 0.0);
        for (f, h) in p.factors.iter().zip(&h) {
            let w = f.information();
            m += w.dim;
            for r in 0..w.dim {
                for c in 0..w.dim {
                    trace += w.get(r, c) * h[c][r];
                }
            }
        }
        // Every pose (none held: the anchor is a prior) and every landmark is unknown.
        let n = 3 * p.num_poses() + 2 * p.num_landmarks();
        let redundancy = m as f64 - trace;
        assert!(
            (redundancy - (m - n) as f64).abs() < 1e-6,
            "{redundancy} vs {}",
            m - n
        );
    }
}

/// lab1 with every assumed σ 10× too large (covariance 100×): the scales found are 1/100 within the
/// spread of a χ² with the groups' redundancy, and the solve is as good as the one with the true noise (within 20 %).
#[test]
fn lab1_noise_ten_times_too_loose_is_found() {
    let true_noise = sim::tuned_noise(World::Lab1);
    let loose = LabNoise {
        motion: true_noise.motion.map(|s| 10.0 * s),
        measurement: true_noise.measurement.map(|s| 10.0 * s),
    };
    let opts = SimOptions {
        assumed_noise: Some(loose),
        ..SimOptions::default()
    };
    let p = sim::simulate(World::Lab1, &opts).unwrap();
    let solve = lab::solve_options(graphslam::solve::Algorithm::Graphslam, Some(50), None);
    let est = estimate_noise(&p, &solve, &VceOptions::default()).unwrap();
    assert!(est.settled && est.solution.summary.converged);
    for g in est.groups.iter().filter(|g| g.estimated) {
        // χ²_g / r_g scatters by √(2/r_g) relatively (lab1's odometry y: r = 38, 23 %); within 3 of those.
        assert!(g.redundancy > 30.0, "{g:?}");
        let spread = (2.0 / g.redundancy).sqrt();
        assert!((g.scale / 0.01 - 1.0).abs() < 3.0 * spread, "{g:?}");
        assert!((g.chi2 / g.redundancy - 1.0).abs() < 0.02, "{g:?}");
    }
    // The anchor prior is decided by nothing else: kept.
    assert!(
        est.groups
            .iter()
            .filter(|g| g.kind == "pose-prior")
            .all(|g| !g.estimated && g.scale == 1.0)
    );
    let tuned = lab::run_case(&LabCase::tuned(World::Lab1, 1)).unwrap();
    let t = p.truth.as_ref().unwrap();
    let e = eval::pose_errors(&est.solution.values.poses, &t.poses).unwrap();
    let mae = 0.5 * (e.mae[0] + e.mae[1]);
    assert!(
        mae < 1.2 * position_mae(&tuned),
        "{mae} vs {}",
        position_mae(&tuned)
    );
}

/// One scale per kind keeps the information's shape: the scaled information is the assumed one times a
/// number; a kind with a full (non-diagonal) information gets one group even by component.
#[test]
fn grouping_by_kind_scales_the_whole_information() {
    let mut p = sim::simulate(World::Lab1, &SimOptions::default()).unwrap();
    let full = Information::from_upper3([400.0, 10.0, 0.0, 400.0, 0.0, 10000.0]).unwrap();
    p.set_information(FactorKind::Odometry, full);
    let solve = lab::solve_options(graphslam::solve::Algorithm::Graphslam, None, None);
    let est = estimate_noise(&p, &solve, &VceOptions::default()).unwrap();
    let odo: Vec<_> = est.groups.iter().filter(|g| g.kind == "odometry").collect();
    assert_eq!(odo.len(), 1);
    assert_eq!(odo[0].component, None);
    let rb: Vec<_> = est
        .groups
        .iter()
        .filter(|g| g.kind == "range-bearing")
        .collect();
    assert_eq!(rb.len(), 2, "diagonal Q: range and bearing apart");
    let by_kind = VceOptions {
        grouping: Grouping::Kind,
        ..VceOptions::default()
    };
    let est = estimate_noise(&p, &solve, &by_kind).unwrap();
    let s = est.scale(FactorKind::Odometry, 0).unwrap();
    let f = est
        .problem
        .factors
        .iter()
        .find(|f| f.kind() == FactorKind::Odometry)
        .unwrap();
    for (a, b) in f
        .information()
        .m()
        .iter()
        .flatten()
        .zip(full.m().iter().flatten())
    {
        assert!((a - b / s).abs() <= 1e-12 * b.abs().max(1.0));
    }
}

/// The lesson of lab3: its default motion noise is far too loose (σ 10× in position, 20× in heading); the
/// estimate finds it (covariance scales 0.01, 0.01, 0.0025) and the solve reaches the hand-tuned error.
#[test]
fn lab3_default_noise_estimated_reaches_the_tuned_error() {
    let est = lab::run_case(&LabCase::estimated(World::Lab3, 1)).unwrap();
    let tuned = lab::run_case(&LabCase::tuned(World::Lab3, 1)).unwrap();
    assert!(est.solution.summary.converged);
    let report = est.noise_estimate.as_ref().unwrap();
    assert!(report.settled);
    let (a, b) = (position_mae(&est), position_mae(&tuned));
    assert!(a < 1.2 * b, "{a} vs tuned {b}");
    let scale = |c: usize| {
        report
            .groups
            .iter()
            .find(|g| g.kind == "odometry" && g.component == Some(c))
            .unwrap()
            .scale
    };
    for (c, truth) in [(0, 0.01), (1, 0.01), (2, 0.0025)] {
        assert!((scale(c) / truth - 1.0).abs() < 0.4, "{c}: {}", scale(c));
    }
    // The lab noise reported is the estimated one.
    assert!(
        (est.noise.motion[2] - 0.01).abs() < 0.004,
        "{:?}",
        est.noise
    );
}

#[test]
fn cli_reports_the_scales() {
    let dir = std::env::temp_dir().join(format!("graphslam-vce-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("lab3.g2o");
    let bin = env!("CARGO_BIN_EXE_graphslam");
    let sim = Command::new(bin)
        .args(["simulate", "lab3", "--out", file.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(sim.status.success());
    let out = Command::new(bin)
        .args(["solve", file.to_str().unwrap(), "--algorithm", "graphslam"])
        .args(["--estimate-noise", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["converged"], true);
    let n = &v["noise_estimate"];
    assert_eq!(n["grouping"], "component");
    assert_eq!(n["settled"], true);
    let groups = n["groups"].as_array().unwrap();
    let theta = groups
        .iter()
        .find(|g| g["kind"] == "odometry" && g["component_name"] == "θ")
        .unwrap();
    assert!((theta["scale"].as_f64().unwrap() / 0.0025 - 1.0).abs() < 0.4);
    let table = Command::new(bin)
        .args(["solve", file.to_str().unwrap(), "--algorithm", "graphslam"])
        .args(["--estimate-noise=kind"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&table.stdout);
    assert!(
        text.contains("noise estimated (variance components by kind)"),
        "{text}"
    );
    assert!(text.contains("odometry "), "{text}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `ln det Ω` of the restricted likelihood: scaling every information by `k` adds `n ln k` (n unknowns).
#[test]
fn log_det_of_the_information_scales_with_the_information() {
    use graphslam::solve::covariance::log_det_information;
    let p = sim::simulate(World::Lab1, &SimOptions::default()).unwrap();
    let base = log_det_information(&p, &p.initial, None).unwrap();
    let mut q = p.clone();
    for f in &mut q.factors {
        f.information_mut().divide(None, 0.25);
    }
    let scaled = log_det_information(&q, &q.initial, None).unwrap();
    let n = (3 * p.num_poses() + 2 * p.num_landmarks()) as f64;
    assert!(base.is_finite());
    assert!(
        (scaled - base - n * 4f64.ln()).abs() < 1e-6 * base.abs().max(1.0),
        "{scaled} - {base} vs {}",
        n * 4f64.ln()
    );
}

/// lab3 seed 56 with its default noise: from the file's noise the iteration settles at a twisted map whose
/// residuals it explains with a θ noise 115× the true one (position MAE 0.54 m, 3.4× the tuned run's). The
/// start with odometry 10× tighter in σ settles near the truth, and the restricted likelihood keeps it.
#[test]
fn the_restricted_likelihood_picks_the_fixed_point_near_the_truth() {
    let run = lab::run_case(&LabCase::estimated(World::Lab3, 56)).unwrap();
    let tuned = lab::run_case(&LabCase::tuned(World::Lab3, 56)).unwrap();
    let report = run.noise_estimate.as_ref().unwrap();
    assert_eq!(report.starts.len(), 2, "{:?}", report.starts);
    let kept: Vec<_> = report.starts.iter().filter(|s| s.kept).collect();
    assert_eq!(kept.len(), 1);
    assert_eq!(kept[0].start, "tight-odometry");
    assert!(
        report
            .starts
            .iter()
            .all(|s| s.kept || s.score > kept[0].score)
    );
    let theta = report
        .groups
        .iter()
        .find(|g| g.kind == "odometry" && g.component == Some(2))
        .unwrap();
    // True θ scale (0.01 / 0.2)² = 0.0025.
    assert!((theta.scale / 0.0025 - 1.0).abs() < 0.5, "{theta:?}");
    assert!(
        position_mae(&run) < 1.2 * position_mae(&tuned),
        "{} vs {}",
        position_mae(&run),
        position_mae(&tuned)
    );
}
