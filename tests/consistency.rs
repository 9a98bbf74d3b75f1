//! NEES against ground truth and `graphslam consistency` (src/consistency.rs).

use graphslam::consistency::{self, NoiseChoice, Verdict};
use graphslam::lab::LabCase;
use graphslam::sim::{self, LabNoise, World};
use std::process::Command;

fn verdicts(r: &consistency::ConsistencyReport) -> Vec<Verdict> {
    r.kinds.iter().map(|k| k.verdict).collect()
}

/// lab1 assumes the true noise: its average NEES is its dimension, within the χ² bounds.
#[test]
fn lab1_is_consistent() {
    let r = consistency::monte_carlo(World::Lab1, NoiseChoice::Default, 20, 1).unwrap();
    assert_eq!(r.converged, 20);
    assert_eq!(verdicts(&r), [Verdict::Consistent, Verdict::Consistent]);
    let pose = &r.kinds[0];
    assert_eq!((pose.kind, pose.dim, pose.variables), ("pose", 3, 159));
    assert!((pose.mean_nees - 3.0).abs() < 0.5, "{}", pose.mean_nees);
    assert!(pose.within > 0.85);
}

/// Noise assumed three times the true one (σ): the covariance is nine times too large, NEES ≈ d / 9.
#[test]
fn noise_assumed_too_loose_is_under_confident() {
    let t = sim::tuned_noise(World::Lab1);
    let loose = LabNoise {
        motion: t.motion.map(|s| 3.0 * s),
        measurement: t.measurement.map(|s| 3.0 * s),
    };
    let r = consistency::monte_carlo_with("lab1", "3x", 10, 1, |seed| {
        let mut c = LabCase::new(World::Lab1, seed);
        c.sim.assumed_noise = Some(loose);
        c
    })
    .unwrap();
    assert_eq!(verdicts(&r), [Verdict::UnderConfident; 2]);
    assert!(r.kinds[0].mean_nees < 1.0, "{}", r.kinds[0].mean_nees);
}

/// lab3's default noise: Gauss-Newton wanders, its errors are metres against covariances of decimetres.
#[test]
fn lab3_defaults_are_over_confident() {
    let r = consistency::monte_carlo(World::Lab3, NoiseChoice::Default, 5, 1).unwrap();
    assert_eq!(r.converged, 0);
    assert_eq!(verdicts(&r), [Verdict::OverConfident; 2]);
    let t = consistency::monte_carlo(World::Lab3, NoiseChoice::Tuned, 5, 1).unwrap();
    assert_eq!(t.kinds[0].verdict, Verdict::Consistent);
}

#[test]
fn cli_prints_bounds_and_verdicts() {
    let bin = env!("CARGO_BIN_EXE_graphslam");
    let out = Command::new(bin)
        .args([
            "consistency",
            "lab1",
            "--runs",
            "4",
            "--seed",
            "3",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["world"], "lab1");
    assert_eq!(v["noise"], "default");
    assert_eq!(v["runs"], 4);
    let k = &v["kinds"][0];
    let [lo, hi] = consistency::nees_bounds(4, 3);
    assert!((k["bounds"][0].as_f64().unwrap() - lo).abs() < 1e-12);
    assert!((k["bounds"][1].as_f64().unwrap() - hi).abs() < 1e-12);
    assert_eq!(k["verdict"], "consistent");
    let table = Command::new(bin)
        .args(["consistency", "lab2", "--runs", "2"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&table.stdout);
    assert!(
        text.contains("95 % bounds") && text.contains("landmark"),
        "{text}"
    );
    let bad = Command::new(bin)
        .args(["consistency", "lab4", "--runs", "2"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    let bad = Command::new(bin)
        .args(["consistency", "lab1", "--runs", "0"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
}
