//! Solver tests on small synthetic problems with known answers.

use super::robust::FactorWeights;
use super::*;
use crate::factors::{
    BetweenFactor, Factor, Information, OdometryFactor, PosePriorFactor, RangeBearingFactor,
    odometry::Control, range_bearing,
};
use crate::geometry::{Point2, Pose2};
use crate::graph::{Problem, Values};

/// A robot on a circle, odometry by controls, range-bearing sightings of a ring of landmarks, a prior on
/// pose 0. `noise` perturbs the measurements deterministically; `offset` perturbs the initial estimate.
fn ring_world(noise: f64, offset: f64) -> (Problem, Values) {
    let n = 24;
    let u = Control {
        ds: 1.3,
        dtheta: std::f64::consts::TAU / n as f64,
    };
    let mut truth = vec![Pose2::new(5.0, 0.0, std::f64::consts::FRAC_PI_2)];
    for k in 1..n {
        truth.push(u.apply(&truth[k - 1]));
    }
    let landmarks: Vec<Point2> = (0..8)
        .map(|k| (k as f64 * 0.785 + 0.3, 8.0 + k as f64 * 0.3))
        .map(|(a, r)| Point2::new(r * a.cos(), r * a.sin()))
        .collect();
    let wobble = |k: usize, c: usize| noise * ((k * 7 + c * 13) as f64).sin();
    let mut factors = vec![Factor::PosePrior(PosePriorFactor {
        pose: 0,
        measurement: truth[0],
        information: Information::from_sigmas(&[1e-3, 1e-3, 1e-3]).unwrap(),
    })];
    for k in 0..n - 1 {
        factors.push(Factor::Odometry(OdometryFactor {
            i: k,
            j: k + 1,
            control: Control {
                ds: u.ds + wobble(k, 0),
                dtheta: u.dtheta + wobble(k, 1),
            },
            information: Information::from_sigmas(&[0.1, 0.1, 0.05]).unwrap(),
        }));
    }
    let mut rb = 0;
    for (k, x) in truth.iter().enumerate() {
        for (j, m) in landmarks.iter().enumerate() {
            if (k + j) % 3 == 0 {
                let (r, b) = range_bearing::predict(x, m);
                rb += 1;
                factors.push(Factor::RangeBearing(RangeBearingFactor {
                    pose: k,
                    landmark: j,
                    range: r + wobble(rb, 2),
                    bearing: b + 0.1 * wobble(rb, 3),
                    information: Information::from_sigmas(&[0.2, 0.05]).unwrap(),
                }));
            }
        }
    }
    // A loop closure, so the pose-pose pattern is not only a chain.
    factors.push(Factor::Between(BetweenFactor {
        i: 0,
        j: n - 1,
        measurement: truth[0].between(&truth[n - 1]),
        information: Information::from_sigmas(&[0.1, 0.1, 0.05]).unwrap(),
    }));
    let initial = Values {
        poses: truth
            .iter()
            .enumerate()
            .map(|(k, p)| {
                Pose2::new(
                    p.x + offset * (k as f64).cos(),
                    p.y + offset,
                    p.theta + 0.1 * offset,
                )
            })
            .collect(),
        landmarks: landmarks
            .iter()
            .map(|m| Point2::new(m.x + offset, m.y - offset))
            .collect(),
        biases: vec![],
    };
    let problem = Problem {
        pose_times: Vec::new(),
        name: "ring".into(),
        origin: Default::default(),
        initial,
        pose_ids: (0..n as i64).collect(),
        landmark_ids: (100..108).collect(),
        bias_names: vec![],
        fixed: vec![false; n],
        factors,
        truth: None,
    };
    (
        problem,
        Values {
            poses: truth,
            landmarks,
            biases: vec![],
        },
    )
}

fn opts(algorithm: Algorithm) -> Options {
    Options {
        algorithm,
        record_estimates: true,
        ..Options::default()
    }
}

#[test]
fn noise_free_data_is_solved_exactly_by_every_algorithm() {
    let (problem, truth) = ring_world(0.0, 0.5);
    for algorithm in [
        Algorithm::GaussNewton,
        Algorithm::LevenbergMarquardt,
        Algorithm::Dogleg,
        Algorithm::Graphslam,
    ] {
        let s = solve(&problem, &opts(algorithm)).unwrap();
        assert!(
            s.summary.converged,
            "{algorithm:?}: {:?}",
            s.summary.stop_reason
        );
        assert!(
            s.summary.chi2_final < 1e-10,
            "{algorithm:?}: chi2 {}",
            s.summary.chi2_final
        );
        assert!(
            s.values.max_change(&truth) < 1e-6,
            "{algorithm:?}: off by {}",
            s.values.max_change(&truth)
        );
        assert!(s.summary.chi2_initial > 1.0);
    }
}

#[test]
fn graphslam_reduction_gives_the_gauss_newton_iterates() {
    let (problem, _) = ring_world(0.05, 0.8);
    let o = |a| Options {
        max_iterations: 8,
        state_tolerance: Some(0.0),
        ..opts(a)
    };
    let gn = solve(&problem, &o(Algorithm::GaussNewton)).unwrap();
    let gs = solve(&problem, &o(Algorithm::Graphslam)).unwrap();
    assert_eq!(gn.trace.estimates.len(), gs.trace.estimates.len());
    assert_eq!(gn.trace.estimates.len(), 9);
    for (k, (a, b)) in gn
        .trace
        .estimates
        .iter()
        .zip(&gs.trace.estimates)
        .enumerate()
    {
        let d = a.max_change(b);
        assert!(
            d <= 1e-9,
            "iteration {k}: GraphSLAM and Gauss-Newton differ by {d}"
        );
    }
    // And they did move: the test is not comparing two unchanged estimates.
    assert!(gn.trace.estimates[0].max_change(&gn.trace.estimates[8]) > 0.5);
}

#[test]
fn levenberg_marquardt_reaches_the_gauss_newton_minimum() {
    let (problem, _) = ring_world(0.05, 0.8);
    let gn = solve(&problem, &opts(Algorithm::GaussNewton)).unwrap();
    let lm = solve(&problem, &opts(Algorithm::LevenbergMarquardt)).unwrap();
    let rel = (gn.summary.chi2_final - lm.summary.chi2_final).abs() / gn.summary.chi2_final;
    assert!(
        rel < 1e-6,
        "GN {} vs LM {}",
        gn.summary.chi2_final,
        lm.summary.chi2_final
    );
    assert!(
        lm.trace
            .iterations
            .iter()
            .skip(1)
            .all(|i| i.lambda.is_some())
    );
    // LM never accepts a step that raises chi2.
    for w in lm.trace.iterations.windows(2) {
        assert!(w[1].chi2 <= w[0].chi2);
    }
}

#[test]
fn lab_stopping_rule_reports_state_change_or_iteration_limit() {
    let (problem, _) = ring_world(0.05, 0.8);
    let s = solve(
        &problem,
        &Options {
            state_tolerance: Some(1e-4),
            max_iterations: 20,
            ..opts(Algorithm::Graphslam)
        },
    )
    .unwrap();
    assert_eq!(s.summary.stop_reason, StopReason::StateChange);
    let s = solve(
        &problem,
        &Options {
            state_tolerance: Some(1e-4),
            max_iterations: 1,
            ..opts(Algorithm::Graphslam)
        },
    )
    .unwrap();
    assert_eq!(s.summary.stop_reason, StopReason::MaxIterations);
    assert!(!s.summary.converged);
}

#[test]
fn landmark_seen_by_one_bearing_only_is_named() {
    // Linked to the map, but one bearing leaves its range free: the system is singular along that direction.
    let (mut problem, _) = ring_world(0.0, 0.0);
    let m = problem.num_landmarks();
    problem.initial.landmarks.push(Point2::new(1.0, 1.0));
    problem.landmark_ids.push(4242);
    problem
        .factors
        .push(Factor::Bearing(crate::factors::BearingFactor {
            pose: 0,
            landmark: m,
            bearing: 0.3,
            information: Information::scalar(0.01).unwrap(),
        }));
    for algorithm in [
        Algorithm::GaussNewton,
        Algorithm::LevenbergMarquardt,
        Algorithm::Dogleg,
        Algorithm::Graphslam,
    ] {
        let err = solve(&problem, &opts(algorithm)).unwrap_err();
        match err {
            SolveError::Singular { ref variable, .. } => {
                assert!(variable.contains("4242"), "{algorithm:?}: {err}")
            }
            other => panic!("{algorithm:?}: expected a singular system, got {other}"),
        }
    }
}

#[test]
fn a_part_of_the_graph_tied_to_nothing_is_named_by_every_optimizer() {
    let (mut problem, _) = ring_world(0.0, 0.0);
    // Two extra poses linked to each other but to nothing else.
    let n = problem.num_poses();
    problem.initial.poses.push(Pose2::new(50.0, 0.0, 0.0));
    problem.initial.poses.push(Pose2::new(51.0, 0.0, 0.0));
    problem.pose_ids.extend([900, 901]);
    problem.fixed.extend([false, false]);
    problem.factors.push(Factor::Between(BetweenFactor {
        i: n,
        j: n + 1,
        measurement: Pose2::new(1.0, 0.0, 0.0),
        information: Information::from_sigmas(&[0.1, 0.1, 0.1]).unwrap(),
    }));
    for algorithm in [
        Algorithm::GaussNewton,
        Algorithm::LevenbergMarquardt,
        Algorithm::Dogleg,
        Algorithm::Graphslam,
    ] {
        let err = solve(&problem, &opts(algorithm)).unwrap_err();
        match &err {
            SolveError::Unanchored { variable, others } => {
                assert!(variable.contains("id 900"), "{algorithm:?}: {err}");
                assert_eq!(*others, 1);
            }
            other => panic!("{algorithm:?}: expected an unanchored part, got {other}"),
        }
    }
}

#[test]
fn robust_kernel_downweights_an_outlier() {
    let (mut problem, truth) = ring_world(0.0, 0.3);
    // Corrupt one sighting badly.
    if let Some(Factor::RangeBearing(f)) = problem
        .factors
        .iter_mut()
        .find(|f| matches!(f, Factor::RangeBearing(_)))
    {
        f.range += 5.0;
    }
    let plain = solve(&problem, &opts(Algorithm::LevenbergMarquardt)).unwrap();
    let mut o = opts(Algorithm::LevenbergMarquardt);
    o.robust
        .rules
        .push(RobustConfig::parse_rule("range-bearing:cauchy:1").unwrap());
    let robust = solve(&problem, &o).unwrap();
    let err = |v: &Values| v.max_change(&truth);
    assert!(
        err(&robust.values) < 0.5 * err(&plain.values),
        "robust {} plain {}",
        err(&robust.values),
        err(&plain.values)
    );
}

#[test]
fn range_only_with_a_range_bias_recovers_the_bias() {
    use crate::factors::{GpsFactor, RangeFactor};
    let (ring, truth) = ring_world(0.0, 0.0);
    let beacons = [
        Point2::new(0.0, 0.0),
        Point2::new(9.0, 1.0),
        Point2::new(-7.0, 4.0),
        Point2::new(2.0, -8.0),
    ];
    let mut factors: Vec<Factor> = ring
        .factors
        .iter()
        .filter(|f| matches!(f, Factor::Odometry(_) | Factor::PosePrior(_)))
        .cloned()
        .collect();
    // GPS on a few poses only, so the range factors carry the beacons.
    for k in [6, 12, 18] {
        factors.push(Factor::Gps(GpsFactor {
            pose: k,
            measurement: truth.poses[k].translation(),
            information: Information::from_sigmas(&[0.1, 0.1]).unwrap(),
        }));
    }
    for (k, x) in truth.poses.iter().enumerate() {
        for (j, b) in beacons.iter().enumerate() {
            factors.push(Factor::Range(RangeFactor {
                pose: k,
                landmark: j,
                bias: Some(0),
                scale: None,
                range: b.sub(&x.translation()).norm() + 2.0,
                information: Information::scalar(0.1).unwrap(),
            }));
        }
    }
    let problem = Problem {
        initial: Values {
            poses: truth.poses.clone(),
            landmarks: beacons
                .iter()
                .map(|b| Point2::new(b.x + 1.0, b.y - 1.0))
                .collect(),
            biases: vec![0.0],
        },
        landmark_ids: (0..4).collect(),
        bias_names: vec!["range offset".into()],
        factors,
        ..ring
    };
    let s = solve(&problem, &opts(Algorithm::LevenbergMarquardt)).unwrap();
    assert!(s.summary.chi2_final < 1e-8, "{}", s.summary.chi2_final);
    assert!(
        (s.values.biases[0] - 2.0).abs() < 1e-5,
        "bias {}",
        s.values.biases[0]
    );
    for (e, t) in s.values.landmarks.iter().zip(&beacons) {
        assert!(e.sub(t).norm() < 1e-5);
    }
    // GraphSLAM keeps the bias with the poses and eliminates the beacons: same answer.
    let g = solve(
        &problem,
        &Options {
            max_iterations: 50,
            ..opts(Algorithm::Graphslam)
        },
    )
    .unwrap();
    assert!(
        (g.values.biases[0] - 2.0).abs() < 1e-5,
        "graphslam bias {}",
        g.values.biases[0]
    );
}

#[test]
fn refine_runs_a_plain_pass_after_the_robust_one() {
    let (mut problem, _) = ring_world(0.02, 0.3);
    if let Some(Factor::RangeBearing(f)) = problem
        .factors
        .iter_mut()
        .find(|f| matches!(f, Factor::RangeBearing(_)))
    {
        f.range += 5.0;
    }
    let mut o = opts(Algorithm::LevenbergMarquardt);
    o.robust
        .rules
        .push(RobustConfig::parse_rule("all:cauchy:1").unwrap());
    let robust = solve(&problem, &o).unwrap();
    let refined = solve(
        &problem,
        &Options {
            refine: true,
            ..o.clone()
        },
    )
    .unwrap();
    // The second pass is plain LM from the robust estimate.
    let from_robust = Problem {
        initial: robust.values.clone(),
        ..problem.clone()
    };
    let plain = solve(&from_robust, &opts(Algorithm::LevenbergMarquardt)).unwrap();
    assert_eq!(refined.values, plain.values);
    assert_eq!(refined.summary.chi2_final, plain.summary.chi2_final);
    assert_eq!(refined.summary.chi2_initial, problem.chi2(&problem.initial));
    assert_eq!(
        refined.summary.iterations,
        robust.summary.iterations + plain.summary.iterations
    );
    assert!(
        refined
            .trace
            .iterations
            .iter()
            .filter(|i| i.pass == 2)
            .count()
            == plain.trace.iterations.len()
    );
}

#[test]
fn schur_gives_the_cholesky_answer_under_every_method() {
    let (problem, _) = ring_world(0.05, 0.8);
    for algorithm in [
        Algorithm::GaussNewton,
        Algorithm::LevenbergMarquardt,
        Algorithm::Dogleg,
    ] {
        let with = |linear_solver| Options {
            linear_solver,
            ..opts(algorithm)
        };
        let chol = solve(&problem, &with(LinearSolver::Cholesky)).unwrap();
        let schur = solve(&problem, &with(LinearSolver::Schur)).unwrap();
        assert_eq!(schur.summary.linear_solver, LinearSolver::Schur);
        let rel =
            (chol.summary.chi2_final - schur.summary.chi2_final).abs() / chol.summary.chi2_final;
        assert!(
            rel < 1e-9,
            "{algorithm:?}: {} vs {}",
            chol.summary.chi2_final,
            schur.summary.chi2_final
        );
        assert_eq!(
            chol.summary.iterations, schur.summary.iterations,
            "{algorithm:?}"
        );
        assert!(
            chol.values.max_change(&schur.values) < 1e-8,
            "{algorithm:?}"
        );
        assert!(chol.summary.chi2_final < 0.1 * chol.summary.chi2_initial);
    }
}

#[test]
fn trace_rows_say_lambda_for_lm_and_radius_for_dogleg() {
    let (problem, _) = ring_world(0.05, 0.8);
    let lm = solve(&problem, &opts(Algorithm::LevenbergMarquardt)).unwrap();
    let dl = solve(&problem, &opts(Algorithm::Dogleg)).unwrap();
    let rows = |s: &Solution| s.trace.iterations[1..].to_vec();
    assert!(
        rows(&lm)
            .iter()
            .all(|i| i.lambda.is_some() && i.radius.is_none())
    );
    assert!(
        rows(&dl)
            .iter()
            .all(|i| i.radius.is_some() && i.lambda.is_none())
    );
    let json = serde_json::to_string(&dl.trace.iterations[1]).unwrap();
    assert!(
        json.contains("\"radius\"") && !json.contains("lambda"),
        "{json}"
    );
}

/// Chain A (poses 0–4, prior on 0) and chain B (poses 5–9) joined only by landmark 0, which pose 4 and pose 5
/// sight by point factors; chain B also sights landmark 1 alone. B can turn about landmark 0.
fn two_chains_through_one_landmark() -> Problem {
    use crate::factors::PointFactor;
    let info3 = Information::from_sigmas(&[0.1, 0.1, 0.05]).unwrap();
    let info2 = Information::from_sigmas(&[0.1, 0.1]).unwrap();
    let poses: Vec<Pose2> = (0..10)
        .map(|k| Pose2::new(k as f64, 0.1 * k as f64, 0.05))
        .collect();
    let landmarks = vec![Point2::new(4.5, 2.0), Point2::new(8.0, -2.0)];
    let mut factors = vec![Factor::PosePrior(PosePriorFactor {
        pose: 0,
        measurement: poses[0],
        information: info3,
    })];
    for k in (0..4).chain(5..9) {
        factors.push(Factor::Between(BetweenFactor {
            i: k,
            j: k + 1,
            measurement: poses[k].between(&poses[k + 1]),
            information: info3,
        }));
    }
    for (pose, landmark) in [(4, 0), (5, 0), (7, 1), (9, 1)] {
        let local = poses[pose].inverse_transform_point(&landmarks[landmark]);
        factors.push(Factor::Point(PointFactor {
            pose,
            landmark,
            measurement: Point2::new(local.x + 0.01, local.y - 0.02),
            information: info2,
        }));
    }
    let offset = |k: usize| 0.05 * (k as f64).sin();
    Problem {
        pose_times: Vec::new(),
        name: "two chains".into(),
        origin: Default::default(),
        initial: Values {
            poses: poses
                .iter()
                .enumerate()
                .map(|(k, p)| Pose2::new(p.x + offset(k), p.y, p.theta))
                .collect(),
            landmarks,
            biases: vec![],
        },
        pose_ids: (0..10).collect(),
        landmark_ids: vec![100, 101],
        bias_names: vec![],
        fixed: vec![false; 10],
        factors,
        truth: None,
    }
}

fn singular_configurations() -> Vec<(&'static str, Options)> {
    let robust = RobustConfig::parse("all:huber:1").unwrap();
    vec![
        ("LM", opts(Algorithm::LevenbergMarquardt)),
        (
            "LM robust",
            Options {
                robust,
                ..opts(Algorithm::LevenbergMarquardt)
            },
        ),
        (
            "LM identity",
            Options {
                lm: LmOptions {
                    damping: LmDamping::Identity,
                    ..LmOptions::default()
                },
                ..opts(Algorithm::LevenbergMarquardt)
            },
        ),
        ("GN", opts(Algorithm::GaussNewton)),
        ("dogleg", opts(Algorithm::Dogleg)),
        (
            "dogleg schur",
            Options {
                linear_solver: LinearSolver::Schur,
                ..opts(Algorithm::Dogleg)
            },
        ),
        ("graphslam", Options::for_algorithm(Algorithm::Graphslam)),
    ]
}

#[test]
fn a_chain_that_can_turn_about_one_landmark_is_singular_for_every_method() {
    let problem = two_chains_through_one_landmark();
    for (name, o) in singular_configurations() {
        let err = solve(&problem, &o).unwrap_err();
        match &err {
            SolveError::FreeRotation {
                variable,
                others,
                pivot,
            } => {
                assert!(variable.starts_with("pose 5"), "{name}: {err}");
                assert_eq!(*others, 4, "{name}");
                assert!(pivot.contains("id 100"), "{name}: {err}");
            }
            other => panic!("{name}: expected a free rotation, got {other}"),
        }
        let msg = err.to_string();
        assert!(
            msg.contains("singular") && msg.contains("can turn about landmark 0 (id 100)"),
            "{msg}"
        );
    }
    // A second shared landmark fixes the rotation: the same problem then solves.
    let mut fixed = problem.clone();
    fixed
        .factors
        .push(Factor::Point(crate::factors::PointFactor {
            pose: 4,
            landmark: 1,
            measurement: problem.initial.poses[4]
                .inverse_transform_point(&problem.initial.landmarks[1]),
            information: Information::from_sigmas(&[0.1, 0.1]).unwrap(),
        }));
    for (name, o) in singular_configurations() {
        let s = solve(&fixed, &o).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(s.summary.converged, "{name}");
    }
}

#[test]
fn the_undamped_rank_check_finds_what_the_structural_test_cannot_read() {
    // A gyro factor is outside the structural test's kinds; it ties two headings of chain B to each other,
    // which leaves the turn about landmark 0 free. Only the numerical check at the end can see it.
    let mut problem = two_chains_through_one_landmark();
    problem
        .factors
        .push(Factor::Gyro(crate::factors::GyroFactor {
            i: 6,
            j: 7,
            rate: 0.0,
            dt: 1.0,
            information: Information::scalar(100.0).unwrap(),
        }));
    for (name, o) in singular_configurations() {
        let err = solve(&problem, &o).unwrap_err();
        match &err {
            SolveError::Singular { variable, .. }
            | SolveError::WeaklyConstrained { variable, .. } => {
                let pose: usize = variable[5..].split(' ').next().unwrap().parse().unwrap();
                assert!(
                    (5..10).contains(&pose) || variable.contains("id 101"),
                    "{name}: {err}"
                );
            }
            other => panic!("{name}: expected a singular system, got {other}"),
        }
    }
}

#[test]
fn an_overflowing_coordinate_is_an_error_naming_the_factor_never_converged() {
    let (mut problem, _) = ring_world(0.0, 0.0);
    problem.initial.poses[3].x = 1e308;
    let robust = RobustConfig::parse("all:cauchy:1").unwrap();
    for o in [
        opts(Algorithm::LevenbergMarquardt),
        opts(Algorithm::Dogleg),
        opts(Algorithm::GaussNewton),
        Options {
            robust,
            ..opts(Algorithm::LevenbergMarquardt)
        },
    ] {
        let err = solve(&problem, &o).unwrap_err();
        match &err {
            SolveError::NonFinite {
                quantity,
                place,
                when,
            } => {
                assert_eq!(quantity, "chi2");
                assert!(
                    place.starts_with("factor ") && place.contains("pose 3 (id 3)"),
                    "{err}"
                );
                assert_eq!(when, "at the initial estimate");
            }
            other => panic!(
                "{:?}: expected a non-finite error, got {other}",
                o.algorithm
            ),
        }
        assert!(
            err.to_string()
                .starts_with("numerical breakdown: the chi2 of factor "),
            "{err}"
        );
    }
    // A measurement of 1e308 likewise.
    let (mut problem, _) = ring_world(0.0, 0.0);
    let k = problem
        .factors
        .iter()
        .position(|f| matches!(f, Factor::Between(_)))
        .unwrap();
    if let Factor::Between(f) = &mut problem.factors[k] {
        f.measurement.x = 1e308;
    }
    let err = solve(&problem, &opts(Algorithm::LevenbergMarquardt)).unwrap_err();
    assert!(
        err.to_string().contains(&format!(
            "the chi2 of factor {k} (between: pose 0 (id 0) → pose 23 (id 23))"
        )),
        "{err}"
    );
}

#[test]
fn a_huge_information_is_numerical_breakdown_not_a_missing_constraint() {
    let (mut problem, _) = ring_world(0.02, 0.1);
    let k = problem
        .factors
        .iter()
        .position(|f| matches!(f, Factor::Odometry(_)))
        .unwrap();
    *problem.factors[k].information_mut() =
        Information::from_sigmas(&[1e-100, 1e-100, 1e-100]).unwrap();
    for algorithm in [
        Algorithm::LevenbergMarquardt,
        Algorithm::GaussNewton,
        Algorithm::Dogleg,
    ] {
        let err = solve(&problem, &opts(algorithm)).unwrap_err();
        assert!(
            matches!(
                err,
                SolveError::BadlyScaled { .. } | SolveError::NonFinite { .. }
            ),
            "{algorithm:?}: {err}"
        );
        let msg = err.to_string();
        assert!(msg.starts_with("numerical breakdown"), "{msg}");
        assert!(!msg.contains("is not constrained"), "{msg}");
        if let SolveError::BadlyScaled { heaviest, .. } = &err {
            assert!(
                heaviest.starts_with(&format!("factor {k} (odometry")),
                "{msg}"
            );
        }
    }
}

#[test]
fn a_vertex_far_out_is_numerical_breakdown_not_a_missing_constraint() {
    for x in [1e160, 1e200, 1e308] {
        let (mut problem, _) = ring_world(0.0, 0.0);
        problem.initial.poses[5].x = x;
        for algorithm in [
            Algorithm::LevenbergMarquardt,
            Algorithm::Dogleg,
            Algorithm::GaussNewton,
        ] {
            let err = solve(&problem, &opts(algorithm)).unwrap_err();
            let msg = err.to_string();
            assert!(
                msg.starts_with("numerical breakdown") && msg.contains("pose 5 (id 5)"),
                "{x} {algorithm:?}: {msg}"
            );
        }
    }
}

#[test]
fn a_landmark_on_top_of_its_sensor_is_a_degenerate_estimate_not_a_missing_constraint() {
    // A wrong start (as a wrong landmark id can drive LM to) puts a landmark 1e-7 m from a pose that sights it
    // from metres away: the bearing's Jacobian 1/q swamps the pose's odometry, and its block loses rank.
    let (mut problem, _) = ring_world(0.0, 0.0);
    let k = problem
        .factors
        .iter()
        .position(|f| matches!(f, Factor::RangeBearing(g) if g.pose > 0))
        .unwrap();
    let Factor::RangeBearing(f) = problem.factors[k].clone() else {
        unreachable!()
    };
    let x = problem.initial.poses[f.pose];
    problem.initial.landmarks[f.landmark] = Point2::new(x.x + 1e-7, x.y);
    for algorithm in [
        Algorithm::LevenbergMarquardt,
        Algorithm::Dogleg,
        Algorithm::GaussNewton,
    ] {
        let err = solve(&problem, &opts(algorithm)).unwrap_err();
        let SolveError::Degenerate {
            factor, distance, ..
        } = &err
        else {
            panic!("{algorithm:?}: {err}")
        };
        assert!(factor.starts_with(&format!("factor {k} ")), "{factor}");
        assert!((distance - 1e-7).abs() < 1e-9, "{distance}");
        assert!(!err.to_string().contains("add a measurement"), "{err}");
    }
    // Away from the pose, the same problem solves.
    problem.initial.landmarks[f.landmark] = Point2::new(x.x + 1.0, x.y);
    solve(&problem, &opts(Algorithm::LevenbergMarquardt)).unwrap();
}

#[test]
fn a_variable_whose_factors_all_weigh_zero_keeps_the_hold_weight_on_its_least_bad_one() {
    // TLS can judge every sighting of a landmark an outlier (Victoria Park under --robust auto did): the
    // landmark would have no information left. Its factor of smallest ratio keeps HOLD_WEIGHT.
    let (problem, _) = ring_world(0.0, 0.0);
    let of_0: Vec<usize> = (0..problem.factors.len())
        .filter(|&k| matches!(&problem.factors[k], Factor::RangeBearing(g) if g.landmark == 0))
        .collect();
    assert!(of_0.len() >= 2);
    let mut r: Vec<f64> = problem
        .factors
        .iter()
        .map(|f| {
            if robust::outlier_prone(f) {
                0.5
            } else {
                f64::NAN
            }
        })
        .collect();
    let mut w: Vec<f64> = r.iter().map(|_| 1.0).collect();
    for (n, &k) in of_0.iter().enumerate() {
        (r[k], w[k]) = (10.0 + n as f64, 0.0);
    }
    r[of_0[1]] = 3.0;
    let before = w.clone();
    gnc::hold_every_variable(&problem, &r, &mut w);
    for k in 0..w.len() {
        let expected = if k == of_0[1] {
            gnc::HOLD_WEIGHT
        } else {
            before[k]
        };
        assert_eq!(w[k], expected, "factor {k}");
    }
    // Held variables are left alone.
    let mut w2 = before.clone();
    w2[of_0[2 % of_0.len()]] = 1.0;
    let snapshot = w2.clone();
    gnc::hold_every_variable(&problem, &r, &mut w2);
    assert_eq!(w2, snapshot);
}

#[test]
fn the_structure_proves_the_rank_of_anchored_pose_graphs_and_landmark_maps() {
    use checks::rank_proven;
    let plain = RobustConfig::default();
    // Odometry, range-bearing sightings and a pose prior: proven, given the ranges are not zero.
    let (problem, _) = ring_world(0.0, 0.0);
    let gauge = problem.gauge();
    assert!(rank_proven(
        &problem,
        &gauge,
        &problem.initial,
        &plain,
        &FactorWeights::default()
    ));
    // A landmark on top of the pose that sights it by range-bearing has no bearing: the proof fails there.
    let k = problem
        .factors
        .iter()
        .position(|f| matches!(f, Factor::RangeBearing(_)))
        .unwrap();
    let Factor::RangeBearing(f) = &problem.factors[k] else {
        unreachable!()
    };
    let mut on_top = problem.initial.clone();
    let x = on_top.poses[f.pose];
    on_top.landmarks[f.landmark] = Point2::new(x.x, x.y);
    let only_sighting = problem
        .factors
        .iter()
        .filter(|g| matches!(g, Factor::RangeBearing(r) if r.landmark == f.landmark))
        .count()
        == 1;
    assert_eq!(
        rank_proven(&problem, &gauge, &on_top, &plain, &FactorWeights::default()),
        !only_sighting
    );
    // A kernel keeps the proof while every weight is above zero; a gyro only adds rank.
    let huber = RobustConfig::parse("all:huber:1").unwrap();
    assert!(rank_proven(
        &problem,
        &gauge,
        &problem.initial,
        &huber,
        &FactorWeights::default()
    ));
    let mut gyro = problem.clone();
    gyro.factors.push(Factor::Gyro(crate::factors::GyroFactor {
        i: 1,
        j: 2,
        rate: 0.0,
        dt: 1.0,
        information: Information::scalar(1.0).unwrap(),
    }));
    assert!(rank_proven(
        &gyro,
        &gauge,
        &gyro.initial,
        &huber,
        &FactorWeights::default()
    ));
}

/// Poses 0–2 (a chain) with no pose prior, sighting landmarks 0 and 1, which have priors at `a` and `b`.
fn chain_held_by_two_landmark_priors(a: Point2, b: Point2) -> Problem {
    use crate::factors::{LandmarkPriorFactor, PointFactor};
    let info3 = Information::from_sigmas(&[0.1, 0.1, 0.05]).unwrap();
    let info2 = Information::from_sigmas(&[0.1, 0.1]).unwrap();
    let poses: Vec<Pose2> = (0..3).map(|k| Pose2::new(k as f64, 0.0, 0.1)).collect();
    let landmarks = vec![a, b];
    let mut factors: Vec<Factor> = (0..2)
        .map(|k| {
            Factor::Between(BetweenFactor {
                i: k,
                j: k + 1,
                measurement: poses[k].between(&poses[k + 1]),
                information: info3,
            })
        })
        .collect();
    for (landmark, &m) in landmarks.iter().enumerate() {
        factors.push(Factor::LandmarkPrior(LandmarkPriorFactor {
            landmark,
            measurement: m,
            information: info2,
        }));
        factors.push(Factor::Point(PointFactor {
            pose: landmark,
            landmark,
            measurement: poses[landmark].inverse_transform_point(&m),
            information: info2,
        }));
    }
    Problem {
        pose_times: Vec::new(),
        name: "chain held by two landmark priors".into(),
        origin: Default::default(),
        initial: Values {
            poses,
            landmarks,
            biases: vec![],
        },
        pose_ids: (0..3).collect(),
        landmark_ids: vec![100, 101],
        bias_names: vec![],
        fixed: vec![false; 3],
        factors,
        truth: None,
    }
}

#[test]
fn a_part_held_only_by_two_landmarks_is_checked_numerically() {
    // Two distinct landmarks fix the chain: the structure accepts it without a proof, the solve converges.
    let apart = chain_held_by_two_landmark_priors(Point2::new(0.5, 2.0), Point2::new(1.5, -2.0));
    checks::check_rotation_freedom(&apart, &apart.gauge()).unwrap();
    let plain = RobustConfig::default();
    assert!(!checks::rank_proven(
        &apart,
        &apart.gauge(),
        &apart.initial,
        &plain,
        &FactorWeights::default()
    ));
    for (name, o) in singular_configurations() {
        let s = solve(&apart, &o).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(s.summary.converged, "{name}");
    }
    // Two landmarks at one place leave the chain free to turn about it: only the numerical check sees it,
    // under every method (LM pays a factorization, Gauss-Newton and dogleg reuse theirs).
    let together = chain_held_by_two_landmark_priors(Point2::new(0.5, 2.0), Point2::new(0.5, 2.0));
    for (name, o) in singular_configurations() {
        match solve(&together, &o) {
            Err(SolveError::Singular { .. } | SolveError::WeaklyConstrained { .. }) => {}
            other => panic!("{name}: expected a singular system, got {other:?}"),
        }
    }
}

/// An odometry chain of `n` poses along x with unit information, held at pose 0 by a pose prior.
fn long_chain(n: usize) -> Problem {
    let info = Information::from_sigmas(&[1.0, 1.0, 1.0]).unwrap();
    let poses: Vec<Pose2> = (0..n).map(|k| Pose2::new(k as f64, 0.0, 0.0)).collect();
    let mut factors = vec![Factor::PosePrior(PosePriorFactor {
        pose: 0,
        measurement: poses[0],
        information: info,
    })];
    factors.extend((1..n).map(|k| {
        Factor::Between(BetweenFactor {
            i: k - 1,
            j: k,
            measurement: Pose2::new(1.0, 0.0, 0.0),
            information: info,
        })
    }));
    Problem {
        pose_times: Vec::new(),
        name: "long chain".into(),
        origin: Default::default(),
        initial: Values {
            poses,
            landmarks: vec![],
            biases: vec![],
        },
        pose_ids: (0..n as i64).collect(),
        landmark_ids: vec![],
        bias_names: vec![],
        fixed: vec![false; n],
        factors,
        truth: None,
    }
}

#[test]
fn a_long_chain_under_a_kernel_or_with_a_gyro_is_not_called_singular() {
    // The bending mode of a 20 000-pose chain amplifies by about 4e12: the structure proves the rank, so no
    // numerical threshold has to tell it from a free direction.
    let mut problem = long_chain(20_000);
    let huber = RobustConfig::parse("all:huber:100").unwrap();
    for algorithm in [
        Algorithm::LevenbergMarquardt,
        Algorithm::GaussNewton,
        Algorithm::Dogleg,
    ] {
        let o = Options {
            robust: huber.clone(),
            record_estimates: false,
            ..opts(algorithm)
        };
        let s = solve(&problem, &o).unwrap_or_else(|e| panic!("{algorithm:?}: {e}"));
        assert!(s.summary.converged, "{algorithm:?}");
    }
    problem
        .factors
        .push(Factor::Gyro(crate::factors::GyroFactor {
            i: 19_997,
            j: 19_998,
            rate: 0.0,
            dt: 1.0,
            information: Information::scalar(1.0).unwrap(),
        }));
    let plain = RobustConfig::default();
    assert!(checks::rank_proven(
        &problem,
        &problem.gauge(),
        &problem.initial,
        &plain,
        &FactorWeights::default()
    ));
    let o = Options {
        record_estimates: false,
        ..opts(Algorithm::LevenbergMarquardt)
    };
    let s = solve(&problem, &o).unwrap();
    assert!(s.summary.converged);
}

#[test]
fn a_factor_weighed_to_zero_by_tukey_leaves_its_part_free_and_is_caught() {
    // Link 4 → 5 claims a 50 m jump: beyond Tukey's threshold its weight is 0, and poses 5–9 hang free.
    let mut problem = long_chain(10);
    if let Factor::Between(f) = &mut problem.factors[5] {
        assert_eq!((f.i, f.j), (4, 5));
        f.measurement = Pose2::new(50.0, 0.0, 0.0);
    }
    let rule = |r: &str| RobustConfig::parse(r).unwrap();
    let (tukey, huber) = (rule("all:tukey:3"), rule("all:huber:3"));
    let gauge = problem.gauge();
    assert!(!checks::rank_proven(
        &problem,
        &gauge,
        &problem.initial,
        &tukey,
        &FactorWeights::default()
    ));
    assert!(checks::rank_proven(
        &problem,
        &gauge,
        &problem.initial,
        &huber,
        &FactorWeights::default()
    ));
    for (name, o) in singular_configurations() {
        let o = Options {
            robust: tukey.clone(),
            ..o
        };
        match solve(&problem, &o) {
            Err(SolveError::Singular { variable, .. })
            | Err(SolveError::WeaklyConstrained { variable, .. }) => {
                let pose: usize = variable[5..].split(' ').next().unwrap().parse().unwrap();
                assert!((5..10).contains(&pose), "{name}: {variable}");
            }
            other => panic!("{name}: expected a singular system, got {other:?}"),
        }
    }
    // Under Huber the outlier still weighs: the same problem solves.
    let s = solve(
        &problem,
        &Options {
            robust: huber,
            ..opts(Algorithm::LevenbergMarquardt)
        },
    )
    .unwrap();
    assert!(s.summary.converged);
}

// ---- Robust estimation: switchable constraints and graduated non-convexity. ----

/// Six poses held at pose 0, odometry between neighbours, a true loop closure 0 → 5 and a false one 1 → 4
/// (off by (0.7, −0.5, 0.2); the true one is off by (0.25, −0.2, 0.08), so both switches move); the loop closures carry a switch (`loops:switchable:1`).
fn switched_loops() -> Problem {
    let n = 6;
    let step = Pose2::new(1.0, 0.2, 0.35);
    let mut truth = vec![Pose2::new(0.0, 0.0, 0.0)];
    for k in 1..n {
        truth.push(truth[k - 1].compose(&step));
    }
    let odo = Information::from_sigmas(&[0.1, 0.1, 0.05]).unwrap();
    let loop_info = Information::from_sigmas(&[0.5, 0.5, 0.2]).unwrap();
    let wobble = |k: usize| 0.03 * ((k * 5 + 1) as f64).sin();
    let mut factors: Vec<Factor> = (0..n - 1)
        .map(|k| {
            let z = step;
            Factor::Between(BetweenFactor {
                i: k,
                j: k + 1,
                measurement: Pose2::new(
                    z.x + wobble(k),
                    z.y - wobble(k + 7),
                    z.theta + wobble(k + 3),
                ),
                information: odo,
            })
        })
        .collect();
    factors.push(Factor::Between(BetweenFactor {
        i: 0,
        j: 5,
        measurement: {
            let z = truth[0].between(&truth[5]);
            Pose2::new(z.x + 0.25, z.y - 0.2, z.theta + 0.08)
        },
        information: loop_info,
    }));
    let z = truth[1].between(&truth[4]);
    factors.push(Factor::Between(BetweenFactor {
        i: 1,
        j: 4,
        measurement: Pose2::new(z.x + 0.7, z.y - 0.5, z.theta + 0.2),
        information: loop_info,
    }));
    let initial = Values {
        poses: truth
            .iter()
            .enumerate()
            .map(|(k, p)| Pose2::new(p.x + 0.05 * k as f64, p.y - 0.04 * k as f64, p.theta + 0.02))
            .collect(),
        landmarks: vec![],
        biases: vec![],
    };
    let mut fixed = vec![false; n];
    fixed[0] = true;
    Problem {
        pose_times: Vec::new(),
        name: "switched loops".into(),
        origin: Default::default(),
        initial,
        pose_ids: (0..n as i64).collect(),
        landmark_ids: vec![],
        bias_names: vec![],
        fixed,
        factors,
        truth: None,
    }
}

/// The whitened residual of the augmented problem over (x, σ): `L e` for plain factors, `σ L e` and
/// `√Φ (1 − σ)` for switched ones (`Ω = diag` here, so `L = √Ω`).
fn augmented_residual(
    problem: &Problem,
    values: &Values,
    switched: &[(usize, f64)],
    phi: f64,
) -> Vec<f64> {
    let mut r = vec![];
    for (k, f) in problem.factors.iter().enumerate() {
        let e = f.residual(values);
        let info = f.information();
        let sigma = switched.iter().find(|(i, _)| *i == k).map(|(_, s)| *s);
        for (d, e) in e.iter().enumerate().take(info.dim) {
            r.push(sigma.unwrap_or(1.0) * info.get(d, d).sqrt() * e);
        }
        if let Some(s) = sigma {
            r.push(phi.sqrt() * (1.0 - s));
        }
    }
    r
}

/// `A x = b` by Gaussian elimination with partial pivoting (a small dense system).
fn dense_solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..n {
            let m = a[r][c] / a[c][c];
            for k in c..n {
                a[r][k] -= m * a[c][k];
            }
            b[r] -= m * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|k| a[r][k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    x
}

/// Switchable constraints are exact joint Gauss-Newton over the map and the switches: eliminating each
/// switch inside the linear system and recovering it after the step (`robust::switch_step`) gives the same
/// step as Gauss-Newton on the dense augmented least-squares problem (Jacobian by central differences).
#[test]
fn switchable_constraints_take_the_joint_gauss_newton_step() {
    let problem = switched_loops();
    let phi = 1.0;
    let x0 = problem.initial.clone();
    let switched = [(5usize, 1.0), (6usize, 1.0)];
    let nx = 3 * (problem.num_poses() - 1);
    let n = nx + switched.len();
    // The residual after moving the free poses by `d[..nx]` and the switches by `d[nx..]`.
    let res = |d: &[f64]| {
        let mut v = x0.clone();
        for i in 1..problem.num_poses() {
            v.apply(crate::factors::Var::Pose(i), &d[3 * (i - 1)..3 * i]);
        }
        let s: Vec<(usize, f64)> = switched
            .iter()
            .enumerate()
            .map(|(q, (k, s))| (*k, s + d[nx + q]))
            .collect();
        augmented_residual(&problem, &v, &s, phi)
    };
    let r0 = res(&vec![0.0; n]);
    let h = 1e-6;
    let jac: Vec<Vec<f64>> = (0..n)
        .map(|c| {
            let (mut p, mut m) = (vec![0.0; n], vec![0.0; n]);
            p[c] = h;
            m[c] = -h;
            res(&p)
                .iter()
                .zip(res(&m))
                .map(|(a, b)| (a - b) / (2.0 * h))
                .collect()
        })
        .collect();
    let jtj: Vec<Vec<f64>> = (0..n)
        .map(|a| {
            (0..n)
                .map(|b| (0..r0.len()).map(|i| jac[a][i] * jac[b][i]).sum())
                .collect()
        })
        .collect();
    let jtr: Vec<f64> = (0..n)
        .map(|a| -(0..r0.len()).map(|i| jac[a][i] * r0[i]).sum::<f64>())
        .collect();
    let delta = dense_solve(jtj, jtr);
    let sigma: Vec<f64> = (0..switched.len()).map(|q| 1.0 + delta[nx + q]).collect();
    // A case where neither switch is clamped: the step is the unconstrained Gauss-Newton step.
    for s in &sigma {
        assert!(*s > 0.05 && *s < 0.999, "switch would clamp: {sigma:?}");
    }
    let options = Options {
        algorithm: Algorithm::GaussNewton,
        max_iterations: 1,
        robust: RobustConfig::parse("loops:switchable:1").unwrap(),
        ..Options::default()
    };
    let s = solve(&problem, &options).unwrap();
    assert_eq!(s.summary.iterations, 1);
    let mut expected = x0.clone();
    for i in 1..problem.num_poses() {
        expected.apply(crate::factors::Var::Pose(i), &delta[3 * (i - 1)..3 * i]);
    }
    for (a, b) in s.values.poses.iter().zip(&expected.poses) {
        let d = (a.x - b.x)
            .abs()
            .max((a.y - b.y).abs())
            .max((a.theta - b.theta).abs());
        assert!(d < 1e-8, "pose {a:?} vs joint Gauss-Newton {b:?}");
    }
    let w = s.weights.unwrap();
    for (q, (k, _)) in switched.iter().enumerate() {
        // `Solution::weights` holds σ².
        assert!(
            (w[*k].sqrt() - sigma[q]).abs() < 1e-8,
            "switch {k}: {} vs {}",
            w[*k].sqrt(),
            sigma[q]
        );
    }
    // The false loop closure is switched off further than the true one.
    assert!(sigma[1] < sigma[0], "{sigma:?}");
}

/// A GNC policy that records, at each reweighting, the ratios `r = s / c̄²` it was given and the weights it
/// set (and whether they changed).
struct WatchGnc<'a> {
    inner: gnc::Gnc<'a>,
    seen: Vec<(Vec<f64>, Vec<f64>, bool)>,
}

impl driver::StepPolicy for WatchGnc<'_> {
    fn prepare(&mut self, lin: &mut driver::Linearization, it: usize) -> Result<(), SolveError> {
        self.inner.prepare(lin, it)
    }
    fn propose(&mut self, lin: &mut driver::Linearization) -> Result<driver::Proposal, SolveError> {
        self.inner.propose(lin)
    }
    fn judge(&mut self, lin: &driver::Linearization, d: &[f64], a: f64, b: f64) -> driver::Verdict {
        self.inner.judge(lin, d, a, b)
    }
    fn damping(&self) -> Option<Damping> {
        self.inner.damping()
    }
    fn holds_undamped_factorization(&self) -> bool {
        self.inner.holds_undamped_factorization()
    }
    fn relative_decrease(&self) -> Option<f64> {
        self.inner.relative_decrease()
    }
    fn may_stop(&mut self, lin: &mut driver::Linearization, values: &Values) -> bool {
        self.inner.may_stop(lin, values)
    }
    fn reweight(&mut self, lin: &mut driver::Linearization, values: &Values) -> bool {
        // The documented thresholds: c̄² = χ²_d(0.999), d = 3 for every loop closure here.
        let r = lin
            .problem
            .factors
            .iter()
            .map(|f| {
                if robust::outlier_prone(f) {
                    f.chi2(values) / 16.266
                } else {
                    f64::NAN
                }
            })
            .collect();
        let changed = self.inner.reweight(lin, values);
        self.seen.push((r, lin.weights.gnc.clone(), changed));
        changed
    }
}

/// TLS's weight as the GNC module documents it.
fn tls(r: f64, mu: f64) -> f64 {
    if r <= mu / (mu + 1.0) {
        1.0
    } else if r >= (mu + 1.0) / mu {
        0.0
    } else {
        (mu * (mu + 1.0) / r).sqrt() - mu
    }
}

/// GNC-TLS from the convex end on a Manhattan world with 20 % planted false loop closures: every weight it
/// sets is the documented TLS weight at `μ_k = 1.4^k / (2 r_max − 1)` (so μ grows by 1.4 per step from the
/// convex start), intermediate weights occur on the way, the final weights are binary, the known inliers
/// (odometry) weigh 1 throughout, and the rejected set is exactly the planted one.
#[test]
fn gnc_tls_follows_its_schedule_and_rejects_exactly_the_planted_loops() {
    use crate::corrupt::{CorruptOptions, OutlierKind, corrupt};
    use crate::sim::manhattan::{ManhattanOptions, manhattan};
    let clean = manhattan(&ManhattanOptions {
        poses: 300,
        ..ManhattanOptions::default()
    })
    .unwrap();
    let c = corrupt(
        &clean,
        &CorruptOptions {
            fraction: 0.2,
            kind: OutlierKind::Loops,
            seed: 1,
        },
    )
    .unwrap();
    let problem = &c.problem;
    let options = Options {
        robust: RobustConfig::parse("gnc").unwrap(),
        ..Options::default()
    };
    let gnc_options = options.robust.gnc.unwrap();
    let inner = Box::new(levenberg_marquardt::Marquardt::new(&options.lm));
    let mut watch = WatchGnc {
        inner: gnc::Gnc::new(problem, gnc_options, &[], None, inner),
        seen: vec![],
    };
    let s = driver::run(problem, &options, &mut watch).unwrap();
    let r_max = watch.seen[0]
        .0
        .iter()
        .copied()
        .filter(|r| !r.is_nan())
        .fold(0.0, f64::max);
    let mu0 = 1.0 / (2.0 * r_max - 1.0);
    let (mut graded, mut checked) = (0, 0);
    for (k, (r, w, changed)) in watch.seen.iter().enumerate() {
        if !changed {
            continue;
        }
        checked += 1;
        let mu = mu0 * 1.4f64.powi(k as i32);
        for (i, (&r, &w)) in r.iter().zip(w).enumerate() {
            let expected = if r.is_nan() { 1.0 } else { tls(r, mu) };
            assert!(
                (w - expected).abs() < 1e-12,
                "step {k}, factor {i}: {w} vs {expected} (μ {mu})"
            );
        }
        graded += w.iter().any(|&w| w > 0.0 && w < 1.0) as usize;
    }
    assert!(
        checked >= 3 && graded >= 2,
        "{checked} reweightings, {graded} with graded weights"
    );
    let w = s.weights.unwrap();
    assert!(w.iter().all(|&w| w == 0.0 || w == 1.0));
    for (f, w) in problem.factors.iter().zip(&w) {
        if !robust::outlier_prone(f) {
            assert_eq!(*w, 1.0);
        }
    }
    let rejected: Vec<usize> = (0..w.len()).filter(|&k| w[k] == 0.0).collect();
    assert_eq!(rejected, c.false_factors);
}

/// The settled rule stops one factorization earlier than the relative-decrease test would, at the same χ²:
/// on a Manhattan world from the chordal start, against a run that iterates until χ² stops moving at all.
#[test]
fn settled_stop_saves_an_iteration_at_the_same_chi2() {
    let mut p = crate::sim::manhattan::manhattan(&crate::sim::manhattan::ManhattanOptions {
        poses: 3000,
        ..Default::default()
    })
    .unwrap();
    p.initial = chordal::chordal(&p, &p.initial).unwrap();
    let s = solve(&p, &Options::default()).unwrap();
    let tight = solve(
        &p,
        &Options {
            relative_decrease: 1e-14,
            ..Options::default()
        },
    )
    .unwrap();
    assert_eq!(s.summary.stop_reason, StopReason::Settled);
    assert!(s.summary.converged);
    assert!(
        s.summary.iterations < tight.summary.iterations,
        "{} against {} iterations",
        s.summary.iterations,
        tight.summary.iterations
    );
    let (a, b) = (s.summary.chi2_final, tight.summary.chi2_final);
    assert!((a - b).abs() <= 1e-6 * b, "chi2 {a} against {b}");
    // The lab's exclusive rule is untouched by it.
    let lab = solve(
        &p,
        &Options {
            state_tolerance: Some(1e-3),
            ..Options::default()
        },
    )
    .unwrap();
    assert_ne!(lab.summary.stop_reason, StopReason::Settled);
}

/// Conjugate gradients preconditioned by the previous iteration's factorization give the new system's step
/// (the one a fresh factorization gives) to the tolerance, in a few iterations.
#[test]
fn a_step_from_the_previous_factorization_matches_a_fresh_one() {
    use super::linear_solver::analyse;
    use super::linear_system::{Layout, LinearSystem};
    let p = crate::sim::manhattan::manhattan(&crate::sim::manhattan::ManhattanOptions {
        poses: 2000,
        ..Default::default()
    })
    .unwrap();
    let start = chordal::chordal(&p, &p.initial).unwrap();
    let layout = Layout::new(&p, &p.gauge(), true);
    let mut sys = LinearSystem::new(&p, layout).unwrap();
    let (robust, weights) = (RobustConfig::default(), FactorWeights::default());
    sys.linearize(&p, &start, &robust, &weights);
    let mut old = analyse(LinearSolver::Cholesky, &sys, usize::MAX).unwrap();
    old.factorize(&mut sys, &p).unwrap();
    // One Gauss-Newton step later: Ω has changed a little.
    let step = old.solve(&sys, &sys.xi());
    let mut next = start.clone();
    sys.layout.apply(&mut next, &step);
    sys.linearize(&p, &next, &robust, &weights);
    let xi = sys.xi();
    let (x, iterations) = reuse::solve(&sys, &mut *old, &xi).expect("converges");
    assert!(iterations <= 3, "{iterations} CG iterations");
    let mut fresh = analyse(LinearSolver::Cholesky, &sys, usize::MAX).unwrap();
    fresh.factorize(&mut sys, &p).unwrap();
    let exact = fresh.solve(&sys, &xi);
    // The decrease each step predicts, ξᵀδ, agrees to the tolerance.
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(u, v)| u * v).sum::<f64>();
    let (d, d_exact) = (dot(&xi, &x), dot(&xi, &exact));
    assert!(
        (d - d_exact).abs() <= reuse::TOLERANCE * d_exact,
        "{d} against {d_exact}"
    );
}

#[test]
fn a_rejected_step_redamped_after_an_in_place_factorization_is_the_step_of_the_kept_omega() {
    use super::linear_system::{Cholesky, Layout, LinearSystem};
    let (p, _) = ring_world(0.05, 0.8);
    let layout = Layout::new(&p, &p.gauge(), true);
    let mut in_place = LinearSystem::in_place(&p, layout.clone(), Vec::new()).unwrap();
    assert!(in_place.omega.factorizes_in_place());
    let mut kept = LinearSystem::for_cholesky(&p, layout, Vec::new()).unwrap();
    let (robust, weights) = (RobustConfig::default(), FactorWeights::default());
    in_place.linearize(&p, &p.initial, &robust, &weights);
    kept.linearize(&p, &p.initial, &robust, &weights);
    let (base, xi) = (in_place.omega.diagonal(), in_place.xi());
    assert_eq!(base, kept.omega.diagonal());
    let scale = |d: f64| d.clamp(1e-6, 1e32);
    let mut chol = Cholesky::new(&kept.omega).unwrap();
    let mut steps = Vec::new();
    for (trial, lambda) in [1e-3, 2e-3, 8e-3].into_iter().enumerate() {
        if trial > 0 {
            // The step was rejected: the factor has taken Ω's place, and the same estimate gives Ω and ξ
            // back bit for bit.
            assert!(!in_place.omega.holds_matrix());
            in_place.linearize(&p, &p.initial, &robust, &weights);
            assert_eq!(in_place.omega.diagonal(), base);
            assert_eq!(in_place.xi(), xi);
        }
        in_place.omega.set_damped_diagonal(&base, lambda, scale);
        in_place.omega.factorize_in_place().unwrap();
        let mut step = xi.clone();
        in_place.omega.solve_with_factor(&mut step);
        // faer keeps Ω apart from its factor: damped, factorized, undamped again.
        kept.omega.set_damped_diagonal(&base, lambda, scale);
        chol.factorize(&kept.omega).unwrap();
        kept.omega.set_damped_diagonal(&base, 0.0, scale);
        let mut want = xi.clone();
        chol.solve_in_place(&mut want);
        let norm = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (a, b) in step.iter().zip(&want) {
            assert!(
                (a - b).abs() <= 1e-12 * norm,
                "λ = {lambda}: {a} against {b}"
            );
        }
        steps.push(step);
    }
    // The damping did change the step.
    assert!(
        steps[0]
            .iter()
            .zip(&steps[2])
            .any(|(a, b)| (a - b).abs() > 1e-6)
    );
}

#[test]
fn levenberg_marquardt_with_rejections_is_the_same_in_place_as_with_omega_kept() {
    // A noisy Manhattan world from its odometry: five steps are rejected and re-damped in the second
    // iteration. The Schur solver keeps Ω (it reduces it; with no landmarks the reduced system is Ω), the
    // full Cholesky factorizes in place and linearizes again after each rejection.
    let problem = crate::sim::manhattan::manhattan(&crate::sim::manhattan::ManhattanOptions {
        poses: 300,
        seed: 3,
        sigmas: [0.2, 0.2, 0.1],
        ..Default::default()
    })
    .unwrap();
    let layout = super::linear_system::Layout::new(&problem, &problem.gauge(), true);
    let sys = super::linear_system::LinearSystem::in_place(&problem, layout, Vec::new()).unwrap();
    assert!(sys.omega.factorizes_in_place());
    let o = opts(Algorithm::LevenbergMarquardt);
    let chol = solve(&problem, &o).unwrap();
    let schur = solve(
        &problem,
        &Options {
            linear_solver: LinearSolver::Schur,
            ..o.clone()
        },
    )
    .unwrap();
    let rejected: usize = chol.trace.iterations.iter().map(|i| i.rejected).sum();
    assert!(rejected > 0, "no step was rejected");
    assert_eq!(
        rejected,
        schur
            .trace
            .iterations
            .iter()
            .map(|i| i.rejected)
            .sum::<usize>()
    );
    assert_eq!(chol.summary.iterations, schur.summary.iterations);
    let rel = (chol.summary.chi2_final - schur.summary.chi2_final).abs() / schur.summary.chi2_final;
    assert!(rel < 1e-9, "{rel}");
    assert!(chol.values.max_change(&schur.values) < 1e-8);
}

#[test]
fn a_light_returning_factor_waits_for_a_heavier_one_or_the_stop() {
    use super::linear_system::{Layout, LinearSystem, WEIGHT_IN, WEIGHT_SOON};
    let (problem, _) = ring_world(0.0, 0.0);
    let n = problem.factors.len();
    // Factor 5 left out of the pattern, every other factor in and weighing 1.
    let out = 5;
    let mut active = vec![true; n];
    active[out] = false;
    let layout = Layout::new(&problem, &problem.gauge(), true);
    let mut sys = LinearSystem::with_factors(&problem, layout, active).unwrap();
    let weighed = |w: f32| {
        let mut ws = vec![1.0f32; n];
        ws[out] = w;
        ws
    };
    // Coming back lightly: the run goes on with the present pattern, but may not stop with it.
    sys.put_weights_seen(weighed(10.0 * WEIGHT_IN));
    assert!(sys.next_pattern(&problem, false).is_none());
    assert!(sys.lacks_weighing_factor());
    let strict = sys
        .next_pattern(&problem, true)
        .expect("the stop check lets it in");
    assert!(strict[out] && strict.iter().all(|&a| a));
    // Coming back heavily: in at once.
    sys.put_weights_seen(weighed(WEIGHT_SOON));
    assert!(sys.next_pattern(&problem, false).is_some());
    // Below the entry weight: it stays out, and the run may stop.
    sys.put_weights_seen(weighed(WEIGHT_IN / 10.0));
    assert!(sys.next_pattern(&problem, true).is_none());
    assert!(!sys.lacks_weighing_factor());
}

/// A world solved with its factor in single precision ([`super::mixed`], forced here from the first entry)
/// takes the iterations and reaches the χ² of the double solve.
#[test]
fn a_single_precision_factor_gives_the_double_solve() {
    let p = crate::sim::manhattan::manhattan(&crate::sim::manhattan::ManhattanOptions {
        poses: 5000,
        ..Default::default()
    })
    .unwrap();
    let double = solve(&p, &Options::default()).unwrap();
    let single = solve(
        &p,
        &Options {
            single_precision_from: 0,
            ..Options::default()
        },
    )
    .unwrap();
    use super::linear_solver::FactorPrecision;
    assert_eq!(double.summary.factor_precision, FactorPrecision::Double);
    assert_eq!(single.summary.factor_precision, FactorPrecision::Single);
    assert_eq!(single.summary.iterations, double.summary.iterations);
    let (a, b) = (single.summary.chi2_final, double.summary.chi2_final);
    assert!((a - b).abs() <= 1e-9 * b, "{a} against {b}");
}

/// The stop predicted from the last factorization ([`super::driver`]'s `settled_by_chord`) ends within the
/// relative-decrease tolerance of the optimum, one factorization earlier than the relative-decrease test.
#[test]
fn the_chord_predicted_stop_is_within_tolerance_of_the_optimum() {
    // lab1 by Levenberg-Marquardt: 18593, 988, 640.580, 640.08308, and the fourth step would take 6e-5.
    let sim = crate::sim::SimOptions {
        seed: 1,
        ..Default::default()
    };
    let p = crate::sim::simulate(crate::sim::World::Lab1, &sim).unwrap();
    let default = solve(&p, &Options::default()).unwrap();
    let tight = solve(
        &p,
        &Options {
            relative_decrease: 1e-15,
            step_tolerance: 1e-15,
            max_iterations: 50,
            ..Options::default()
        },
    )
    .unwrap();
    assert_eq!(default.summary.stop_reason, StopReason::Settled);
    assert!(default.summary.iterations < tight.summary.iterations);
    let (a, b) = (default.summary.chi2_final, tight.summary.chi2_final);
    assert!(
        a >= b && a - b <= Options::default().relative_decrease * b,
        "{a} against the optimum {b}"
    );
}

/// Levenberg-Marquardt with the line search turned off, to compare against.
struct NoLineSearch<'a>(levenberg_marquardt::Marquardt<'a>);

impl driver::StepPolicy for NoLineSearch<'_> {
    fn prepare(&mut self, lin: &mut driver::Linearization, it: usize) -> Result<(), SolveError> {
        self.0.prepare(lin, it)
    }
    fn propose(&mut self, lin: &mut driver::Linearization) -> Result<driver::Proposal, SolveError> {
        self.0.propose(lin)
    }
    fn judge(&mut self, lin: &driver::Linearization, d: &[f64], a: f64, b: f64) -> driver::Verdict {
        self.0.judge(lin, d, a, b)
    }
    fn damping(&self) -> Option<Damping> {
        self.0.damping()
    }
    fn predicted_decrease(&self) -> Option<f64> {
        self.0.predicted_decrease()
    }
}

#[test]
fn the_parabola_along_a_step_is_least_at_one_over_two_minus_the_gain() {
    // An undamped step's ξᵀδ is its predicted decrease: α* = 1 / (2 − ϱ).
    let alpha = driver::extrapolation(10.0, 18.0).unwrap();
    assert!((alpha - 5.0).abs() < 1e-12, "{alpha}");
    // Where the model was right, or the step too long, the step stands.
    assert_eq!(driver::extrapolation(10.0, 10.0), None);
    assert_eq!(driver::extrapolation(10.0, 4.0), None);
    // Not convex along the step: the longest trial.
    assert_eq!(
        driver::extrapolation(10.0, 25.0),
        Some(driver::MAX_EXTRAPOLATION)
    );
    // No decrease, or a step uphill: nothing to extrapolate.
    assert_eq!(driver::extrapolation(10.0, -1.0), None);
    assert_eq!(driver::extrapolation(-1.0, 1.0), None);
}

#[test]
fn the_line_search_lowers_chi2_on_a_reweighted_kernel_and_ends_at_the_same_minimum() {
    // Cauchy on every factor with gross sightings: iteratively reweighted steps do more than their model
    // promises (the weights majorize the kernel), which is where the line search goes further.
    let (mut problem, _) = ring_world(0.01, 0.5);
    let mut k = 0;
    for f in problem.factors.iter_mut() {
        if let Factor::RangeBearing(f) = f {
            k += 1;
            if k % 4 == 0 {
                f.range += 3.0 * if k % 8 == 0 { 1.0 } else { -1.0 };
            }
        }
    }
    let mut o = opts(Algorithm::LevenbergMarquardt);
    o.robust = RobustConfig::parse("all:cauchy:1").unwrap();
    o.relative_decrease = 1e-12;
    o.max_iterations = 500;
    o.lm.newton = false;
    let searched = solve(&problem, &o).unwrap();
    let mut plain_policy = NoLineSearch(levenberg_marquardt::Marquardt::new(&o.lm));
    let plain = driver::run(&problem, &o, &mut plain_policy).unwrap();
    let rows = &searched.trace.iterations;
    println!(
        "line search: {} iterations to {}, without: {} to {}",
        searched.summary.iterations,
        searched.summary.chi2_final,
        plain.summary.iterations,
        plain.summary.chi2_final
    );
    let longer: Vec<f64> = rows.iter().filter_map(|r| r.extrapolated).collect();
    assert!(!longer.is_empty(), "the line search never went further");
    assert!(
        longer
            .iter()
            .all(|&a| (driver::MIN_EXTRAPOLATION..=driver::MAX_EXTRAPOLATION).contains(&a)),
        "{longer:?}"
    );
    assert!(
        plain
            .trace
            .iterations
            .iter()
            .all(|r| r.extrapolated.is_none())
    );
    // Never worse than the step: χ² falls at every row.
    assert!(rows.windows(2).all(|w| w[1].chi2 <= w[0].chi2));
    let (a, b) = (searched.summary.chi2_final, plain.summary.chi2_final);
    assert!((a - b).abs() <= 1e-8 * b, "{a} against {b}");
    assert!(
        searched.summary.iterations < plain.summary.iterations,
        "{} against {} iterations",
        searched.summary.iterations,
        plain.summary.iterations
    );
}

#[test]
fn newtons_steps_take_over_where_gauss_newton_creeps_and_end_at_its_minimum() {
    // Sightings and odometry far off what the map allows: residuals stay large at the minimum, so
    // Gauss-Newton's model, without their curvature, mispredicts every step and converges linearly.
    let (mut problem, _) = ring_world(0.0, 0.5);
    let mut k = 0;
    for f in problem.factors.iter_mut() {
        k += 1;
        match f {
            Factor::RangeBearing(f) => {
                f.range *= 1.0 + 0.6 * ((k * 5) as f64).sin();
                f.bearing += 0.8 * ((k * 3) as f64).cos();
            }
            Factor::Odometry(f) => f.control.dtheta += 0.3 * ((k * 7) as f64).sin(),
            _ => {}
        }
    }
    let run = |newton: bool| {
        let mut o = opts(Algorithm::LevenbergMarquardt);
        o.relative_decrease = 1e-12;
        o.max_iterations = 1000;
        o.lm.newton = newton;
        solve(&problem, &o).unwrap()
    };
    let (newton, gauss) = (run(true), run(false));
    println!(
        "Newton: {} iterations to {}, Gauss-Newton: {} to {}",
        newton.summary.iterations,
        newton.summary.chi2_final,
        gauss.summary.iterations,
        gauss.summary.chi2_final
    );
    let rows = &newton.trace.iterations;
    let first = rows
        .iter()
        .position(|r| r.newton)
        .expect("Newton's steps were taken");
    // Once switched, every later step is Newton's, and χ² still falls at every row.
    assert!(rows[first..].iter().all(|r| r.newton));
    assert!(rows.windows(2).all(|w| w[1].chi2 <= w[0].chi2));
    assert!(gauss.trace.iterations.iter().all(|r| !r.newton));
    let (a, b) = (newton.summary.chi2_final, gauss.summary.chi2_final);
    assert!((a - b).abs() <= 1e-9 * b, "{a} against {b}");
    let moved = newton.values.max_change(&gauss.values);
    assert!(moved < 1e-3, "{moved}");
    assert!(
        newton.summary.iterations < gauss.summary.iterations,
        "{} against {} iterations",
        newton.summary.iterations,
        gauss.summary.iterations
    );
}
