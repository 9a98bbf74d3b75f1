//! Solver tests on small synthetic problems with known answers: the methods against each other here;
//! the singular and degenerate cases in `singular`, switchable constraints and GNC in `outliers`, and the
//! step machinery (reuse, in-place, single precision, stops, line search, Newton) in `steps`.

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
    let problem = Problem {
        pose_times: Vec::new(),
        name: "ring".into(),
        origin: Default::default(),
        initial: ring_start(&truth, &landmarks, offset),
        pose_ids: (0..n as i64).collect(),
        landmark_ids: (100..108).collect(),
        bias_names: vec![],
        fixed: vec![false; n],
        factors: ring_factors(&truth, &landmarks, u, noise),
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

/// [`ring_world`]'s factors: the prior, the odometry by `u` with its measurements perturbed by `noise`,
/// every third sighting, and one loop closure.
fn ring_factors(truth: &[Pose2], landmarks: &[Point2], u: Control, noise: f64) -> Vec<Factor> {
    let n = truth.len();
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
    factors.push(Factor::Between(BetweenFactor::new(
        0,
        n - 1,
        truth[0].between(&truth[n - 1]),
        Information::from_sigmas(&[0.1, 0.1, 0.05]).unwrap(),
    )));
    factors
}

/// [`ring_world`]'s initial estimate: the truth moved by `offset`.
fn ring_start(truth: &[Pose2], landmarks: &[Point2], offset: f64) -> Values {
    Values {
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
    }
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
    problem.factors.push(Factor::Between(BetweenFactor::new(
        n,
        n + 1,
        Pose2::new(1.0, 0.0, 0.0),
        Information::from_sigmas(&[0.1, 0.1, 0.1]).unwrap(),
    )));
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

mod outliers;
mod singular;
mod steps;
