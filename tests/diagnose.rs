//! `graphslam diagnose`: each finding on a purpose-made bad input (src/diagnose/).

use graphslam::corrupt::{CorruptOptions, OutlierKind, corrupt};
use graphslam::diagnose::{self, Diagnosis};
use graphslam::factors::{Factor, Information, PosePriorFactor, RangeFactor};
use graphslam::geometry::{Point2, Pose2};
use graphslam::graph::{Problem, Values};
use graphslam::lab::{self, NoiseOverride};
use graphslam::sim::{self, SimOptions, World, manhattan};
use graphslam::solve::{Algorithm, Options};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::process::Command;

fn lab_options(max_iterations: Option<usize>) -> Options {
    lab::solve_options(Algorithm::Graphslam, max_iterations, None)
}

fn lab1() -> Problem {
    sim::simulate(World::Lab1, &SimOptions::default()).unwrap()
}

fn codes(d: &Diagnosis) -> Vec<&'static str> {
    d.findings.iter().map(|f| f.code).collect()
}

/// lab1 with every σ times `k` (the true noise is the assumed one).
fn lab1_noise_times(k: f64) -> Problem {
    let mut p = lab1();
    let t = sim::tuned_noise(World::Lab1);
    NoiseOverride {
        motion: Some(t.motion.map(|s| s * k)),
        measurement: Some(t.measurement.map(|s| s * k)),
    }
    .apply(&mut p, None)
    .unwrap();
    p
}

fn manhattan_graph() -> Problem {
    manhattan::manhattan(&manhattan::ManhattanOptions {
        poses: 400,
        ..Default::default()
    })
    .unwrap()
}

#[test]
fn a_clean_run_has_no_findings() {
    let d = diagnose::diagnose(&lab1(), &lab_options(None));
    assert!(d.converged);
    assert!(d.findings.is_empty(), "{:?}", codes(&d));
    // The degrees of freedom are observations minus unknowns: 3·158 + 2·339 + 3 − (3·159 + 2·10).
    assert!((d.dof - 658.0).abs() < 1e-6, "{}", d.dof);
    assert!((d.chi2 / d.dof - 1.0).abs() < 0.15);
}

#[test]
fn noise_a_hundred_times_too_small() {
    let d = diagnose::diagnose(&lab1_noise_times(0.01), &lab_options(Some(100)));
    let f: Vec<_> = d
        .findings
        .iter()
        .filter(|f| f.code == "noise-too-small")
        .collect();
    assert_eq!(f.len(), 2, "{:?}", codes(&d));
    for k in d.kinds.iter().filter(|k| k.kind != "pose-prior") {
        let s = k.sigma_scale.unwrap();
        assert!((70.0..140.0).contains(&s), "{}: {s}", k.kind);
        assert!(k.ratio > 5e3, "{}", k.ratio);
    }
}

#[test]
fn noise_a_hundred_times_too_large() {
    let d = diagnose::diagnose(&lab1_noise_times(100.0), &lab_options(None));
    assert!(d.converged);
    assert_eq!(
        d.findings
            .iter()
            .filter(|f| f.code == "noise-too-large")
            .count(),
        2,
        "{:?}",
        codes(&d)
    );
    for k in d.kinds.iter().filter(|k| k.kind != "pose-prior") {
        let s = k.sigma_scale.unwrap();
        assert!((0.007..0.014).contains(&s), "{}: {s}", k.kind);
    }
}

#[test]
fn twenty_percent_false_loop_closures() {
    let c = corrupt(
        &manhattan_graph(),
        &CorruptOptions {
            fraction: 0.2,
            kind: OutlierKind::Loops,
            seed: 1,
        },
    )
    .unwrap();
    let d = diagnose::diagnose(&c.problem, &Options::default());
    assert!(
        d.has("outliers") && d.has("cause-outliers"),
        "{:?}",
        codes(&d)
    );
    assert!(!d.has("noise-too-small"), "outliers are not wrong noise");
    let flagged: Vec<usize> = d.suspects.iter().map(|s| s.factor).collect();
    let found = c
        .false_factors
        .iter()
        .filter(|k| flagged.contains(k))
        .count();
    assert!(
        found * 10 >= 9 * c.false_factors.len(),
        "{found} of {}",
        c.false_factors.len()
    );
    assert!(
        flagged.len() * 10 <= 12 * c.false_factors.len(),
        "{}",
        flagged.len()
    );
}

/// Wrong landmark ids (5 % of lab2's sightings): suspect associations, found at a robust estimate.
#[test]
fn wrong_associations() {
    let p = sim::simulate(World::Lab2, &SimOptions::default()).unwrap();
    let c = corrupt(
        &p,
        &CorruptOptions {
            fraction: 0.05,
            kind: OutlierKind::Sightings,
            seed: 1,
        },
    )
    .unwrap();
    let d = diagnose::diagnose(&c.problem, &lab_options(None));
    assert!(
        d.has("outliers") && d.has("cause-outliers"),
        "{:?}",
        codes(&d)
    );
    let flagged: Vec<usize> = d.suspects.iter().map(|s| s.factor).collect();
    let found = c
        .false_factors
        .iter()
        .filter(|k| flagged.contains(k))
        .count();
    assert!(
        found * 10 >= 9 * c.false_factors.len(),
        "{found} of {}",
        c.false_factors.len()
    );
    assert!(
        flagged.len() * 10 <= 12 * c.false_factors.len(),
        "{}",
        flagged.len()
    );
}

#[test]
fn a_landmark_seen_once_by_range_only() {
    let mut p = lab1();
    let j = p.num_landmarks();
    p.initial.landmarks.push(Point2::new(20.0, -6.0));
    p.landmark_ids.push(1099);
    if let Some(t) = p.truth.as_mut() {
        t.landmarks.push(None);
    }
    p.factors.push(Factor::Range(RangeFactor {
        pose: 10,
        landmark: j,
        bias: None,
        scale: None,
        range: 6.5,
        information: Information::scalar(0.1).unwrap(),
    }));
    let d = diagnose::diagnose(&p, &lab_options(None));
    assert!(d.error.is_some());
    let f = d
        .findings
        .iter()
        .find(|f| f.code == "unconstrained")
        .expect("named");
    assert!(
        f.message.contains("id 1099") && f.message.contains("range only"),
        "{}",
        f.message
    );
}

#[test]
fn a_start_far_off() {
    let mut p = manhattan_graph();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for x in p.initial.poses.iter_mut().skip(1) {
        *x = Pose2::new(
            x.x + rng.random_range(-8.0..8.0),
            x.y + rng.random_range(-8.0..8.0),
            x.theta + rng.random_range(-3.0..3.0),
        );
    }
    let gn = Options::for_algorithm(Algorithm::GaussNewton);
    let d = diagnose::diagnose(&p, &gn);
    assert!(d.has("cause-poor-start"), "{:?}", codes(&d));
    assert!(
        !d.has("outliers") && !d.has("noise-too-small"),
        "{:?}",
        codes(&d)
    );
    let f = d
        .findings
        .iter()
        .find(|f| f.code == "cause-poor-start")
        .unwrap();
    assert_eq!(f.fix.as_deref(), Some("--init chordal"));
}

#[test]
fn an_iteration_limit_too_low() {
    let d = diagnose::diagnose(&lab1(), &lab_options(Some(2)));
    assert!(!d.converged);
    assert!(
        d.has("not-converged") && d.has("cause-iterations"),
        "{:?}",
        codes(&d)
    );
    let f = d
        .findings
        .iter()
        .find(|f| f.code == "cause-iterations")
        .unwrap();
    assert!(f.fix.as_deref().unwrap().starts_with("--max-iterations "));
}

/// lab3's default: Gauss-Newton wanders (χ² rises and falls), and the noise is the cause.
#[test]
fn lab3_defaults_oscillate_because_of_the_noise() {
    let p = sim::simulate(World::Lab3, &SimOptions::default()).unwrap();
    let d = diagnose::diagnose(&p, &lab_options(None));
    assert!(
        d.has("oscillation") && d.has("noise-too-large") && d.has("cause-noise"),
        "{:?}",
        codes(&d)
    );
}

/// A pose held by a prior of information diag(1, 100, 10⁴): Ω is that diagonal, condition 10⁴.
#[test]
fn condition_of_a_diagonal_system() {
    let info = Information::new(3, [[1.0, 0.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 1e4]]).unwrap();
    let p = Problem {
        name: "one".into(),
        initial: Values {
            poses: vec![Pose2::new(0.3, -0.2, 0.1)],
            ..Values::default()
        },
        pose_ids: vec![0],
        fixed: vec![false],
        factors: vec![Factor::PosePrior(PosePriorFactor {
            pose: 0,
            measurement: Pose2::identity(),
            information: info,
        })],
        ..Problem::default()
    };
    let c = diagnose::condition(&p, &p.initial).unwrap();
    assert!((c / 1e4 - 1.0).abs() < 0.05, "{c}");
}

#[test]
fn cli_diagnose_and_solve_diagnose() {
    let dir = std::env::temp_dir().join(format!("graphslam-diagnose-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("lab1.g2o");
    let bin = env!("CARGO_BIN_EXE_graphslam");
    assert!(
        Command::new(bin)
            .args(["simulate", "lab1", "--out", file.to_str().unwrap()])
            .output()
            .unwrap()
            .status
            .success()
    );
    let out = Command::new(bin)
        .args([
            "diagnose",
            file.to_str().unwrap(),
            "--algorithm",
            "graphslam",
        ])
        .args(["--max-iterations", "2", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let codes: Vec<&str> = v["findings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["code"].as_str().unwrap())
        .collect();
    assert!(codes.contains(&"cause-iterations"), "{codes:?}");
    // The worst factors are ranked by χ² over their kind's median, and cite their file lines.
    let relative: Vec<f64> = v["worst"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w["relative"].as_f64().unwrap())
        .collect();
    assert!(relative.len() >= 2, "{relative:?}");
    assert!(relative.windows(2).all(|w| w[0] >= w[1]), "{relative:?}");
    let place = v["worst"][0]["place"].as_str().unwrap();
    assert!(
        place.starts_with(file.to_str().unwrap()) && place.contains(':'),
        "{place}"
    );
    let out = Command::new(bin)
        .args(["solve", file.to_str().unwrap(), "--algorithm", "graphslam"])
        .args(["--motion-noise", "5,5,1", "--diagnose"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("diagnosis of lab1") && text.contains("[noise-too-large] odometry"),
        "{text}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// lab3 with its default noise from its odometry, stopped on a loose χ² test while the estimate still moved:
/// the run says so (a flat valley) and the diagnosis names it.
#[test]
fn a_run_stopped_in_a_flat_valley_is_named() {
    let p = sim::simulate(
        World::Lab3,
        &SimOptions {
            seed: 1,
            ..Default::default()
        },
    )
    .unwrap();
    let options = Options {
        relative_decrease: 1e-3,
        ..Options::default()
    };
    let d = diagnose::diagnose(&p, &options);
    assert!(d.has("flat-valley"), "{:?}", codes(&d));
    let f = d.findings.iter().find(|f| f.code == "flat-valley").unwrap();
    assert!(f.fix.as_deref().unwrap().contains("gauss-newton"));
    // The default tests on the same run end at the minimum: nothing to name.
    let d = diagnose::diagnose(&p, &Options::default());
    assert!(!d.has("flat-valley"), "{:?}", codes(&d));
}
