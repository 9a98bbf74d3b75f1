//! Singular and degenerate problems: what is not constrained is named, numerical breakdown is told apart.

use super::*;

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
        factors.push(Factor::Between(BetweenFactor::new(
            k,
            k + 1,
            poses[k].between(&poses[k + 1]),
            info3,
        )));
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
        let z = *f.measurement();
        f.set_measurement(Pose2::new(1e308, z.y, z.theta));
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
            Factor::Between(BetweenFactor::new(
                k,
                k + 1,
                poses[k].between(&poses[k + 1]),
                info3,
            ))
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
        Factor::Between(BetweenFactor::new(
            k - 1,
            k,
            Pose2::new(1.0, 0.0, 0.0),
            info,
        ))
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
        f.set_measurement(Pose2::new(50.0, 0.0, 0.0));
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
