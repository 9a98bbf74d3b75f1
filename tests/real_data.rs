//! The real-data readers against the reference figures of the data sets (shared/datasets/README.md): GTSAM's
//! example.graph and Victoria Park, CMU Plaza (range-only), UTIAS MRCLAM1 and the Freiburg course data.
//!
//! Solves that take more than a second in release mode (tens of seconds unoptimised) are ignored in debug
//! builds; `cargo test --release` runs them all.

mod common;

use std::path::PathBuf;

use graphslam::eval;
use graphslam::factors::Factor;
use graphslam::graph::GroundTruth;
use graphslam::io::{self, Format, RangeBias, ReadOptions, ReadReport};
use graphslam::solve::{self, Options, RobustConfig, Solution};
use graphslam::{Pose2, Problem, Values};

/// A data set's folder (or file), or `None` to skip (see `common::dataset`).
fn data(rel: &str) -> Option<PathBuf> {
    let path = common::data_root().join(rel);
    if path.exists() {
        return Some(path);
    }
    // Defer to the shared helper for the message and the CI rule.
    common::dataset(rel)
}

fn read(path: &std::path::Path, opts: &ReadOptions) -> (Problem, ReadReport) {
    io::read_path_with_report(path, Format::Auto, opts).unwrap()
}

fn solve_with(p: &Problem, robust: &[&str]) -> Solution {
    let mut o = Options::default();
    for r in robust {
        o.robust.rules.push(RobustConfig::parse_rule(r).unwrap());
    }
    solve::solve(p, &o).unwrap()
}

fn rel_diff(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

// ---------------------------------------------------------------------------------------------------------
// Errors against ground truth: graphslam::eval (ATE = position RMSE after the best rigid alignment).

/// (raw position RMSE, ATE, final drift).
fn pose_errors(v: &Values, t: &GroundTruth) -> (f64, f64, f64) {
    let e = eval::pose_errors(&v.poses, &t.poses).unwrap();
    (e.rmse_position, e.ate, e.final_drift)
}

/// (mean landmark error, RMSE after the map's best rigid alignment).
fn landmark_errors(v: &Values, t: &GroundTruth) -> (f64, f64) {
    let e = eval::landmark_error(&v.landmarks, &t.landmarks).unwrap();
    (e.mean, e.aligned_rmse)
}

// ---------------------------------------------------------------------------------------------------------
// GTSAM text

#[test]
fn gtsam_example_graph_reaches_gtsam_chi2() {
    let Some(path) = data("toro/example.graph") else {
        return;
    };
    let (p, report) = read(&path, &ReadOptions::default());
    assert_eq!(report.format, Format::Gtsam);
    assert_eq!((p.num_poses(), p.num_landmarks()), (95, 24));
    let counts: Vec<(&str, usize)> = p
        .factor_counts()
        .iter()
        .map(|(k, n)| (k.name(), *n))
        .collect();
    assert_eq!(counts, [("between", 94), ("range-bearing", 422)]);
    // GTSAM: 4478.1 → 559.05 with LM; load2D adds no prior, and the first VERTEX2 is not at the identity, so
    // the initial χ² shows no prior on the first pose was used (we hold it fixed instead).
    let chi0 = p.chi2(&p.initial);
    assert!(rel_diff(chi0, 4478.1) < 1e-4, "initial χ² {chi0}");
    assert!(p.factors.iter().all(|f| !matches!(f, Factor::PosePrior(_))));
    let s = solve_with(&p, &[]);
    assert!(s.summary.converged, "{:?}", s.summary.stop_reason);
    assert!(
        rel_diff(s.summary.chi2_final, 559.05) <= 1e-3,
        "final χ² {}",
        s.summary.chi2_final
    );
}

#[test]
fn victoria_park_reads_as_gtsam_odometry_and_landmarks() {
    let Some(path) = data("victoria_park/victoria_park.txt") else {
        return;
    };
    let (p, report) = read(&path, &ReadOptions::default());
    assert_eq!(report.format, Format::Gtsam);
    assert!(report.implied_vertices);
    assert_eq!((p.num_poses(), p.num_landmarks()), (6969, 151));
    let counts: Vec<(&str, usize)> = p
        .factor_counts()
        .iter()
        .map(|(k, n)| (k.name(), *n))
        .collect();
    assert_eq!(counts, [("between", 6968), ("point", 3640)]);
    // The odometry chain from pose 0 at the identity gives g2o's initial χ² (1.33e8).
    assert_eq!(p.initial.poses[0], Pose2::identity());
    let chi0 = p.chi2(&p.initial);
    assert!(rel_diff(chi0, 1.33018e8) < 1e-4, "initial χ² {chi0}");
}

/// LM from odometry stops in a local minimum (as g2o's does, at 5.03e5); a Cauchy kernel on every factor
/// first, then plain LM from its estimate, reaches χ² 6184.12, 80 times lower.
#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "heavy solve: run with cargo test --release"
)]
fn victoria_park_converges() {
    let Some(path) = data("victoria_park/victoria_park.txt") else {
        return;
    };
    let (p, _) = read(&path, &ReadOptions::default());
    let plain = solve::solve(
        &p,
        &Options {
            max_iterations: 400,
            ..Options::default()
        },
    )
    .unwrap();
    // Gauss-Newton's model creeps in this local minimum, whose residuals stay large (χ² 72 times its
    // degrees of freedom): gain ratios of 1.5–1.8, then 0.2–0.8, each step removing a quarter of what is
    // left. Before Newton's steps (DESIGN 39) LM took 65–72 iterations to g2o's level (503457.985 after 59
    // of g2o's), and before DESIGN 36 it stopped at 503566.7 on a small, mispredicted decrease. Now it
    // switches to Newton's system and converges in about 35 (measured 503457.90).
    assert!(plain.summary.converged, "{:?}", plain.summary.stop_reason);
    assert!(plain.trace.iterations.iter().any(|i| i.newton));
    assert!(
        plain.summary.iterations < 50,
        "{}",
        plain.summary.iterations
    );
    assert!(
        plain.summary.chi2_final < 503459.0 && plain.summary.chi2_final > 503457.0,
        "plain LM χ² {}",
        plain.summary.chi2_final
    );

    // The Cauchy descent from odometry is long and its path chaotic: about 100 iterations, to a χ² of
    // 1530–1580 depending on the damping's last digits, so it is given room beyond the default 100.
    let mut o = Options {
        max_iterations: 200,
        ..Options::default()
    };
    o.robust
        .rules
        .push(RobustConfig::parse_rule("all:cauchy:1").unwrap());
    let robust = solve::solve(&p, &o).unwrap();
    assert!(robust.summary.converged, "{:?}", robust.summary.stop_reason);
    let mut q = p.clone();
    q.initial = robust.values;
    let refined = solve_with(&q, &[]);
    assert!(
        refined.summary.converged,
        "{:?}",
        refined.summary.stop_reason
    );
    let chi = refined.summary.chi2_final;
    assert!(rel_diff(chi, 6184.12) < 1e-4, "refined χ² {chi}");
    assert!(chi < plain.summary.chi2_final / 50.0);
}

// ---------------------------------------------------------------------------------------------------------
// Plaza

#[test]
fn plaza_structure_truth_and_dead_reckoning() {
    let Some(dir) = data("plaza") else {
        return;
    };
    let opts = ReadOptions {
        range_bias: RangeBias::PerBeacon,
        ..ReadOptions::default()
    };
    let (p, report) = read(&dir, &opts);
    assert_eq!(report.format, Format::Plaza);
    assert!(report.notes.is_empty(), "{:?}", report.notes);
    assert_eq!(p.name, "Plaza1");
    // A pose per odometry row plus the start; beacons 0, 1, 5, 6.
    assert_eq!((p.num_poses(), p.num_landmarks()), (9658, 4));
    assert_eq!(p.landmark_ids, [0, 1, 5, 6]);
    assert_eq!(p.initial.biases, [0.0; 4]);
    assert_eq!(p.bias_names[2], "range bias of beacon 5");
    let counts: Vec<(&str, usize)> = p
        .factor_counts()
        .iter()
        .map(|(k, n)| (k.name(), *n))
        .collect();
    assert_eq!(
        counts,
        [("between", 9657), ("pose-prior", 1), ("range", 3529)]
    );
    let t = p.truth.as_ref().unwrap();
    assert!(t.poses.iter().all(Option::is_some) && t.landmarks.iter().all(Option::is_some));
    // The prior is at the true start, GT's first row.
    assert_eq!(p.initial.poses[0], Pose2::new(0.0, 0.0, 4.222432));
    // Each range on the pose nearest in time reproduces the README's bias: median(measured − true) ≈ 2.85 m.
    let mut d: Vec<f64> = p
        .factors
        .iter()
        .filter_map(|f| match f {
            Factor::Range(r) => {
                let x = t.poses[r.pose]?;
                let m = t.landmarks[r.landmark]?;
                assert_eq!(r.bias, Some(r.landmark));
                Some(r.range - x.translation().sub(&m).norm())
            }
            _ => None,
        })
        .collect();
    d.sort_by(f64::total_cmp);
    let median = d[d.len() / 2];
    assert!((median - 2.85).abs() < 0.01, "median offset {median}");
    // Dead reckoning from the true start: ATE 1.51 m (README: 1.517 m).
    let (_, ate, _) = pose_errors(&p.initial, t);
    assert!((ate - 1.517).abs() < 0.015, "dead-reckoning ATE {ate}");
    // Every file can name the set.
    for f in [
        "Plaza1_DR.txt",
        "Plaza1_TD.txt",
        "Plaza1_GT.csv",
        "Plaza1_TL.csv",
    ] {
        let (q, r) = io::read_path_with_report(&dir.join(f), Format::Plaza, &opts).unwrap();
        assert_eq!((q.num_poses(), r.format), (9658, Format::Plaza), "{f}");
    }
    assert_eq!(
        io::detect_format(&dir.join("Plaza1_DR.txt")).unwrap(),
        Format::Plaza
    );
}

/// With a shared range bias and a Cauchy kernel on the ranges the path beats dead reckoning (1.517 m) and
/// GTSAM's batch LM (1.96 m). The bias is not +2.85 m: the ranges carry a 7 % scale error, which a constant
/// offset cannot model; with the scale known the ATE drops to 0.2 m.
#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "heavy solve: run with cargo test --release"
)]
fn plaza_beats_dead_reckoning_and_gtsam() {
    let Some(dir) = data("plaza") else {
        return;
    };
    let opts = ReadOptions {
        range_bias: RangeBias::Shared,
        ..ReadOptions::default()
    };
    let (p, _) = read(&dir, &opts);
    let t = p.truth.clone().unwrap();
    let (_, ate_dr, _) = pose_errors(&p.initial, &t);
    let s = solve_with(&p, &["range:cauchy:1"]);
    assert!(s.summary.converged, "{:?}", s.summary.stop_reason);
    let (raw, ate, _) = pose_errors(&s.values, &t);
    assert!(
        ate < 1.2 && ate < ate_dr && ate < 1.96,
        "ATE {ate} (dead reckoning {ate_dr})"
    );
    // The raw error, in the anchor's frame, is what a user without ground truth gets (measured 2.08 m).
    assert!(raw < 2.5, "raw position RMSE {raw}");
    let bias = s.values.biases[0];
    assert!((-1.0..-0.4).contains(&bias), "shared bias {bias}");

    let scaled = ReadOptions {
        range_scale: Some(1.0694),
        ..opts
    };
    let (p, _) = read(&dir, &scaled);
    let s = solve_with(&p, &["range:cauchy:1"]);
    let (_, ate, _) = pose_errors(&s.values, &t);
    let (_, lm_aligned) = landmark_errors(&s.values, &t);
    assert!(ate < 0.25, "ATE with the range scale {ate}");
    assert!(
        lm_aligned < 0.15,
        "beacon error after alignment {lm_aligned}"
    );
    assert!(
        s.values.biases[0].abs() < 0.2,
        "bias {}",
        s.values.biases[0]
    );
}

/// The ranges' error is a scale: estimated as a variable beside the offset, it comes out near the robust
/// line fit's 1.069, the offset near 0, and the path within a quarter metre.
#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "about 30 s in a debug build; run with --release"
)]
fn plaza_estimates_the_range_scale() {
    let Some(dir) = data("plaza") else {
        return;
    };
    let opts = ReadOptions {
        range_bias: RangeBias::Shared,
        estimate_range_scale: true,
        ..ReadOptions::default()
    };
    let (p, _) = read(&dir, &opts);
    assert_eq!(p.bias_names.len(), 2);
    let t = p.truth.clone().unwrap();
    let (_, ate_dr, _) = pose_errors(&p.initial, &t);
    let s = solve_with(&p, &["range:cauchy:1"]);
    assert!(s.summary.converged, "{:?}", s.summary.stop_reason);
    let (offset, scale) = (s.values.biases[0], s.values.biases[1]);
    assert!((1.05..1.08).contains(&scale), "range scale {scale}");
    assert!(offset.abs() < 0.2, "range offset {offset}");
    let (raw, ate, _) = pose_errors(&s.values, &t);
    assert!(
        ate < 0.25 && ate < ate_dr / 5.0,
        "ATE {ate} (dead reckoning {ate_dr})"
    );
    // Raw (unaligned) error: the map is not turned against its truth (measured 0.357 m).
    assert!(raw < 0.5, "raw position RMSE {raw}");
}

// ---------------------------------------------------------------------------------------------------------
// UTIAS MRCLAM1

#[test]
fn utias_structure_and_dead_reckoning() {
    let Some(dir) = data("utias_mrclam1") else {
        return;
    };
    let (p, report) = read(&dir, &ReadOptions::default());
    assert_eq!(report.format, Format::Utias);
    assert_eq!(
        report.notes,
        ["1277 sighting(s) of robots (subjects 1-5) were left out; only landmarks 6-20 are mapped"]
    );
    assert_eq!((p.num_poses(), p.num_landmarks()), (4738, 15));
    assert_eq!(p.landmark_ids, (6..=20).collect::<Vec<i64>>());
    let counts: Vec<(&str, usize)> = p
        .factor_counts()
        .iter()
        .map(|(k, n)| (k.name(), *n))
        .collect();
    assert_eq!(
        counts,
        [
            ("between", 4737),
            ("pose-prior", 1),
            ("range-bearing", 6443)
        ]
    );
    let t = p.truth.as_ref().unwrap();
    assert!(t.poses.iter().all(Option::is_some) && t.landmarks.iter().all(Option::is_some));
    // Dead reckoning from the true start drifts 6.35 m over the run (README), which validates the integration.
    let (raw, _, last) = pose_errors(&p.initial, t);
    assert!((last - 6.35).abs() < 0.02, "final drift {last}");
    // README: raw RMSE 4.73 m, sampled at every odometry time (4.722 m so); at the pose times it is 4.62 m.
    assert!((raw - 4.62).abs() < 0.02, "dead-reckoning RMSE {raw}");
    assert_eq!(
        io::detect_format(&dir.join("Measurement.csv")).unwrap(),
        Format::Utias
    );
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "heavy solve: run with cargo test --release"
)]
fn utias_slam_beats_dead_reckoning() {
    let Some(dir) = data("utias_mrclam1") else {
        return;
    };
    let (p, _) = read(&dir, &ReadOptions::default());
    let t = p.truth.clone().unwrap();
    let (_, ate_dr, _) = pose_errors(&p.initial, &t);
    let (_, lm_dr) = landmark_errors(&p.initial, &t);
    let s = solve_with(&p, &["all:huber:1"]);
    assert!(s.summary.converged, "{:?}", s.summary.stop_reason);
    let (raw, ate, _) = pose_errors(&s.values, &t);
    let (lm, lm_aligned) = landmark_errors(&s.values, &t);
    assert!(
        ate < 0.08 && ate < ate_dr / 20.0,
        "ATE {ate} (dead reckoning {ate_dr})"
    );
    assert!(raw < 0.3, "raw RMSE {raw}");
    assert!(
        lm < 0.5 && lm_aligned < 0.07 && lm_aligned < lm_dr / 3.0,
        "landmarks {lm} / {lm_aligned} (dead reckoning {lm_dr})"
    );
}

// ---------------------------------------------------------------------------------------------------------
// Freiburg course

#[test]
fn freiburg_course_maps_the_world() {
    let Some(dir) = data("freiburg_course") else {
        return;
    };
    let (p, report) = read(&dir, &ReadOptions::default());
    assert_eq!(report.format, Format::Freiburg);
    assert_eq!((p.num_poses(), p.num_landmarks()), (332, 9));
    assert_eq!(p.fixed.iter().filter(|f| **f).count(), 1);
    assert!(p.fixed[0] && p.initial.poses[0] == Pose2::identity());
    let counts: Vec<(&str, usize)> = p
        .factor_counts()
        .iter()
        .map(|(k, n)| (k.name(), *n))
        .collect();
    assert_eq!(counts, [("between", 331), ("range-bearing", 1212)]);
    let t = p.truth.clone().unwrap();
    let (_, lm0_aligned) = landmark_errors(&p.initial, &t);
    let s = solve_with(&p, &[]);
    assert!(s.summary.converged, "{:?}", s.summary.stop_reason);
    let (lm, lm_aligned) = landmark_errors(&s.values, &t);
    // The map's shape is right to 2 cm; the whole map sits 0.15 m / 2° off the world frame, fixed by pose 0.
    assert!(
        lm < 0.25 && lm_aligned < 0.025 && lm_aligned < lm0_aligned / 5.0,
        "landmark error {lm}, aligned {lm_aligned} (initial {lm0_aligned})"
    );
    // The file alone names the set too.
    let (q, _) = read(&dir.join("sensor_data.dat"), &ReadOptions::default());
    assert_eq!(q.num_poses(), 332);
}

/// From odometry, plain LM stops in Victoria Park's local minimum near 5.03e5 (where g2o also ends); a Cauchy
/// pass followed by a plain one (`--robust all:cauchy:1 --refine`) reaches a least-squares minimum ~80× lower.
/// The joint chordal relaxation (headings, positions and trees at once, DESIGN 41) starts Victoria Park in
/// the lower basin: `--init auto` takes it (χ² 6611 against the file's 1.3e8) and LM converges to 6184.12 in
/// a few iterations, where the odometry start stops at 503458 (the test above). Four: `Ω` is so
/// ill-conditioned there that λ = 1e-10 still holds steps back, and λ falling by Nielsen's 1/3 took
/// seven (DESIGN 52).
#[test]
fn victoria_park_from_the_joint_relaxation_reaches_the_lower_minimum() {
    let Some(path) = data("victoria_park/victoria_park.txt") else {
        return;
    };
    let (p, _) = read(&path, &ReadOptions::default());
    let (method, start) = solve::chordal::auto_estimate(&p, false).unwrap();
    assert_eq!(method, solve::chordal::InitMethod::Chordal);
    let chi_start = p.chi2(&start);
    assert!(chi_start < 7000.0, "start χ² {chi_start}");
    let q = Problem {
        initial: start,
        ..p.clone()
    };
    let s = solve::solve(&q, &Options::default()).unwrap();
    assert!(s.summary.converged, "{:?}", s.summary.stop_reason);
    assert!(s.summary.iterations <= 4, "{}", s.summary.iterations);
    let chi = s.summary.chi2_final;
    assert!(rel_diff(chi, 6184.12) < 1e-4, "χ² {chi}");
}

/// `diagnose` names Victoria Park's odometry start as the cause of its high χ²: from the chordal start (the
/// joint relaxation) the same solve converges 81 times lower (about 11 s: diagnose's robust and noise checks
/// run too).
#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "about two minutes in a debug build; run with --release"
)]
fn victoria_park_diagnose_names_the_poor_start() {
    let Some(path) = data("victoria_park/victoria_park.txt") else {
        return;
    };
    let (p, _) = read(&path, &ReadOptions::default());
    let d = graphslam::diagnose::diagnose(&p, &Options::default());
    let f = d
        .findings
        .iter()
        .find(|f| f.code == "cause-poor-start")
        .unwrap_or_else(|| {
            panic!(
                "{:?}",
                d.findings.iter().map(|f| f.code).collect::<Vec<_>>()
            )
        });
    assert_eq!(f.fix.as_deref(), Some("--init chordal"));
    assert!(f.message.contains("6.1841e3"), "{}", f.message);
}

/// UTIAS MRCLAM1 likewise: from dead reckoning LM stops at χ² 316 887; from the joint relaxation it reaches
/// 7982.55, 40 times lower, with a better path.
#[test]
fn utias_from_the_joint_relaxation_reaches_the_lower_minimum() {
    let Some(dir) = data("utias_mrclam1") else {
        return;
    };
    let (p, _) = read(&dir, &ReadOptions::default());
    let t = p.truth.clone().unwrap();
    let from_file = solve::solve(&p, &Options::default()).unwrap();
    let (method, start) = solve::chordal::auto_estimate(&p, false).unwrap();
    assert_eq!(method, solve::chordal::InitMethod::Chordal);
    let q = Problem {
        initial: start,
        ..p.clone()
    };
    let s = solve::solve(&q, &Options::default()).unwrap();
    assert!(s.summary.converged, "{:?}", s.summary.stop_reason);
    let (a, b) = (from_file.summary.chi2_final, s.summary.chi2_final);
    assert!(rel_diff(b, 7982.55) < 1e-4, "χ² {b}");
    assert!(a > 30.0 * b, "from the file: χ² {a}");
    let (_, ate_file, _) = pose_errors(&from_file.values, &t);
    let (_, ate, _) = pose_errors(&s.values, &t);
    assert!(
        ate < ate_file && ate < 0.065,
        "ATE {ate} (from the file {ate_file})"
    );
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "about 30 s in a debug build; run with --release"
)]
fn victoria_park_robust_then_plain_finds_the_lower_minimum() {
    let Some(path) = data("victoria_park/victoria_park.txt") else {
        return;
    };
    let (p, _) = read(&path, &ReadOptions::default());
    let mut o = graphslam::solve::Options {
        refine: true,
        ..Default::default()
    };
    o.robust
        .rules
        .push(graphslam::solve::RobustConfig::parse_rule("all:cauchy:1").unwrap());
    let s = graphslam::solve::solve(&p, &o).unwrap();
    assert!(s.summary.converged, "{:?}", s.summary.stop_reason);
    assert!(
        rel_diff(s.summary.chi2_final, 6184.12) < 1e-3,
        "chi2 {}",
        s.summary.chi2_final
    );
    assert!(s.trace.iterations.iter().any(|i| i.pass == 2));
    // The plain χ² of the answer is what is reported.
    assert!(rel_diff(p.chi2(&s.values), s.summary.chi2_final) < 1e-9);
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "about a minute in a debug build; run with --release"
)]
fn victoria_park_survives_robust_auto_and_its_second_chance_for_sightings() {
    // TLS once rejected every sighting of a landmark here, leaving it singular ("landmark 91 … is not
    // constrained"); the landmark now keeps HOLD_WEIGHT on its least-bad sighting.
    let Some(path) = data("victoria_park/victoria_park.txt") else {
        return;
    };
    let (p, _) = read(&path, &ReadOptions::default());
    let o = Options {
        robust: RobustConfig::parse("auto").unwrap(),
        ..Options::default()
    };
    let s = solve::solve(&p, &o).unwrap();
    assert!(s.summary.converged, "{:?}", s.summary.stop_reason);
    let w = s.weights.as_ref().unwrap();
    let rejected = w.iter().filter(|&&w| w < 0.1).count();
    // Measured: 668 of the 10 609 factors (all sightings: odometry is a known inlier). Victoria Park's
    // sightings have heavy tails (the Cauchy solve's plain χ² is 6 184 for about 7 000 degrees of freedom).
    let sightings = p.factors.iter().filter(|f| f.is_sighting()).count();
    assert!(
        10 * rejected < 2 * sightings,
        "{rejected} of {sightings} rejected"
    );
    let again = graphslam::assoc::reassociate::reassociate(&p, &s, &o, &Default::default())
        .unwrap()
        .expect("some rejected sightings are explained by one landmark");
    assert!(again.solution.summary.converged);
    assert!(again.moves.iter().any(|m| m.restored && m.kept));
    // The second chance never makes the TLS objective worse: it only adds sightings the rest explains.
    let tls = |prob: &Problem, s: &Solution, inliers: &[usize]| {
        graphslam::solve::gnc::tls_objective(prob, &Default::default(), inliers, &s.values)
    };
    let restored: Vec<usize> = again
        .moves
        .iter()
        .filter(|m| m.restored)
        .map(|m| m.factor)
        .collect();
    assert!(tls(&again.problem, &again.solution, &restored) <= tls(&p, &s, &[]) * (1.0 + 1e-9));
}

/// `--robust auto` where the start is left to it (`--init auto`: `RobustConfig::relaxed_start`) also
/// starts a landmark graph from its joint relaxation and keeps the answer with the lower TLS objective
/// (`solve::auto::solve_from_starts`). From the file's odometry alone it rejected 743 of Victoria Park's
/// sightings (TLS objective 16 405) and 289 of UTIAS's (ATE 0.074 m against the ground truth); from the
/// relaxation 3 (5 376) and 43 (0.061 m).
#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "about a minute in a debug build; run with --release"
)]
fn robust_auto_keeps_the_joint_relaxations_answer_where_its_objective_is_lower() {
    let robust = RobustConfig {
        relaxed_start: true,
        ..RobustConfig::parse("auto").unwrap()
    };
    let o = Options {
        robust,
        ..Options::default()
    };
    let rejected = |s: &Solution| {
        s.weights
            .as_ref()
            .unwrap()
            .iter()
            .filter(|&&w| w < 0.1)
            .count()
    };
    if let Some(path) = data("victoria_park/victoria_park.txt") {
        let (p, _) = read(&path, &ReadOptions::default());
        let s = solve::solve(&p, &o).unwrap();
        assert!(s.summary.converged, "{:?}", s.summary.stop_reason);
        let c = s
            .compared_starts
            .expect("a landmark graph compares its two starts");
        assert_eq!(c.kept, "relaxation");
        assert!(c.relaxation < 0.5 * c.file, "{c:?}");
        let n = rejected(&s);
        assert!(n <= 20, "{n} sightings rejected");
    }
    let Some(dir) = data("utias_mrclam1") else {
        return;
    };
    let (p, _) = read(&dir, &ReadOptions::default());
    let t = p.truth.clone().unwrap();
    let s = solve::solve(&p, &o).unwrap();
    let c = s
        .compared_starts
        .expect("a landmark graph compares its two starts");
    assert_eq!(c.kept, "relaxation");
    let n = rejected(&s);
    let (_, ate, _) = pose_errors(&s.values, &t);
    assert!(n <= 100 && ate < 0.065, "{n} rejected, ATE {ate}");
}
