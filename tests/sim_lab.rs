//! The lab's simulated worlds: determinism, sizes, sensor geometry, dead-reckoning drift, and the convergence
//! facts each world is built to teach (seed 1, the lab's rule: Gauss-Newton from the initial estimate, stop
//! when the largest state change is below 1e-4, at most 20 iterations).

use graphslam::eval::{self, PoseErrors};
use graphslam::factors::{Factor, FactorKind, Information, range_bearing};
use graphslam::geometry::{Pose2, normalize_angle};
use graphslam::graph::LabNoise;
use graphslam::sim::{self, SimOptions, World};
use graphslam::solve::{self, Algorithm, Options, Solution, StopReason};
use graphslam::{Problem, Values};

const TOL: f64 = 1e-4;

fn sim_seed(world: World, seed: u64) -> Problem {
    sim::simulate(
        world,
        &SimOptions {
            seed,
            ..SimOptions::default()
        },
    )
}

fn tuned(world: World, seed: u64) -> Problem {
    let opts = SimOptions {
        seed,
        assumed_noise: Some(sim::tuned_noise(world)),
        ..SimOptions::default()
    };
    sim::simulate(world, &opts)
}

fn gauss_newton(p: &Problem, max_iterations: usize) -> Solution {
    gauss_newton_recorded(p, max_iterations, false)
}

fn gauss_newton_recorded(p: &Problem, max_iterations: usize, record_estimates: bool) -> Solution {
    let options = Options {
        algorithm: Algorithm::GaussNewton,
        max_iterations,
        state_tolerance: Some(TOL),
        record_estimates,
        ..Options::default()
    };
    solve::solve(p, &options).expect("a simulated problem is well posed")
}

fn errors(p: &Problem, v: &Values) -> PoseErrors {
    eval::pose_errors(&v.poses, &p.truth.as_ref().unwrap().poses).unwrap()
}

/// The lab's position MAE: mean of the x and y mean absolute errors.
fn pos_mae(p: &Problem, v: &Values) -> f64 {
    let e = errors(p, v);
    0.5 * (e.mae[0] + e.mae[1])
}

fn same_problem(a: &Problem, b: &Problem) -> bool {
    a.name == b.name
        && a.initial == b.initial
        && a.factors == b.factors
        && a.truth == b.truth
        && a.pose_ids == b.pose_ids
        && a.landmark_ids == b.landmark_ids
        && a.fixed == b.fixed
        && a.lab_noise == b.lab_noise
}

#[test]
fn same_seed_same_problem_bit_for_bit() {
    for w in World::ALL {
        let a = sim_seed(w, 7);
        let b = sim_seed(w, 7);
        assert!(same_problem(&a, &b), "{w}");
        // Bit for bit, not merely equal: compare the bits of every measured number.
        let bits = |p: &Problem| -> Vec<u64> {
            p.factors
                .iter()
                .flat_map(|f| match f {
                    Factor::Odometry(o) => vec![o.control.ds.to_bits(), o.control.dtheta.to_bits()],
                    Factor::RangeBearing(r) => vec![r.range.to_bits(), r.bearing.to_bits()],
                    _ => vec![],
                })
                .collect()
        };
        assert_eq!(bits(&a), bits(&b));
        let c = sim_seed(w, 8);
        assert!(
            !same_problem(&a, &c),
            "{w}: seeds 7 and 8 gave the same problem"
        );
        assert_ne!(a.initial.poses, c.initial.poses);
    }
}

#[test]
fn world_names_parse_back() {
    for w in World::ALL {
        assert_eq!(World::parse(w.name()), Some(w));
        assert_eq!(sim_seed(w, 1).name, w.name());
    }
    assert_eq!(World::parse(" LAB3 "), Some(World::Lab3));
    assert_eq!(World::parse("lab4"), None);
}

#[test]
fn world_sizes() {
    let (l1, l2, l3) = (
        sim_seed(World::Lab1, 1),
        sim_seed(World::Lab2, 1),
        sim_seed(World::Lab3, 1),
    );
    assert_eq!(l1.num_landmarks(), 10);
    assert_eq!(l1.num_poses(), 159);
    assert_eq!(l2.num_poses(), 159);
    assert_eq!(l2.num_landmarks(), 46);
    assert!(l2.num_landmarks() >= 45 && l2.num_landmarks() > 4 * l1.num_landmarks());
    assert_eq!(l3.num_landmarks(), 10);
    assert_eq!(l3.num_poses(), 767);
    // Every landmark of each world is sighted, for any seed (the robot follows its track).
    for seed in 1..=5 {
        for w in World::ALL {
            let p = sim_seed(w, seed);
            assert_eq!(
                p.num_landmarks(),
                sim::spec(w).landmarks.len(),
                "{w} seed {seed}"
            );
        }
    }
    // Sightings: lab2 sees about ten landmarks per pose, lab1 two, lab3 fewer than one.
    let sightings = |p: &Problem| {
        p.factors
            .iter()
            .filter(|f| f.kind() == FactorKind::RangeBearing)
            .count()
    };
    let per_pose = |p: &Problem| sightings(p) as f64 / p.num_poses() as f64;
    assert!(
        per_pose(&l2) > 9.0 && per_pose(&l2) > 4.0 * per_pose(&l1),
        "{}",
        per_pose(&l2)
    );
    assert!(
        per_pose(&l1) > 2.0 && per_pose(&l1) < 2.5,
        "{}",
        per_pose(&l1)
    );
    assert!(per_pose(&l3) < 1.0, "{}", per_pose(&l3));
}

#[test]
fn problem_structure_and_ids() {
    for w in World::ALL {
        let p = sim_seed(w, 3);
        p.validate().unwrap();
        let n = p.num_poses();
        assert_eq!(p.pose_ids, (0..n as i64).collect::<Vec<_>>());
        let mut ids = p.landmark_ids.clone();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), p.num_landmarks());
        assert!(
            ids.iter()
                .all(|&id| (1000..1000 + sim::spec(w).landmarks.len() as i64).contains(&id))
        );
        let truth = p.truth.as_ref().unwrap();
        assert_eq!(truth.poses.len(), n);
        assert_eq!(truth.landmarks.len(), p.num_landmarks());
        // Each landmark's truth is the world landmark its id names.
        for (j, id) in p.landmark_ids.iter().enumerate() {
            assert_eq!(
                truth.landmarks[j],
                Some(sim::spec(w).landmarks[(id - 1000) as usize])
            );
        }
        let noise = sim::spec(w).assumed_noise;
        assert_eq!(p.lab_noise, Some(noise));
        let r = Information::from_sigmas(&noise.motion).unwrap();
        let q = Information::from_sigmas(&noise.measurement).unwrap();
        let mut priors = 0;
        let mut odometry = 0;
        for f in &p.factors {
            match f {
                Factor::PosePrior(pp) => {
                    priors += 1;
                    assert_eq!(pp.pose, 0);
                    assert_eq!(Some(pp.measurement), truth.poses[0]);
                    assert_eq!(pp.information.m[0][0], 1e6);
                }
                Factor::Odometry(o) => {
                    assert_eq!((o.i + 1, o.j), (odometry + 1, odometry + 1));
                    assert_eq!(o.information, r);
                    odometry += 1;
                }
                Factor::RangeBearing(rb) => assert_eq!(rb.information, q),
                other => panic!("unexpected factor {:?}", other.kind()),
            }
        }
        assert_eq!((priors, odometry), (1, n - 1));
    }
}

#[test]
fn sightings_are_within_range_and_field_of_view_of_the_true_pose() {
    for w in World::ALL {
        let p = sim_seed(w, 2);
        let sensor = sim::spec(w).sensor;
        let truth = p.truth.as_ref().unwrap();
        let noise = sim::spec(w).true_noise.measurement;
        let mut count = 0;
        for f in &p.factors {
            if let Factor::RangeBearing(rb) = f {
                let x = truth.poses[rb.pose].unwrap();
                let m = truth.landmarks[rb.landmark].unwrap();
                let (r, b) = range_bearing::predict(&x, &m);
                assert!(
                    sensor.sees(r, b),
                    "{w}: pose {} sights landmark {} at ({r}, {b})",
                    rb.pose,
                    rb.landmark
                );
                assert!(r <= sensor.max_range && b.abs() <= 0.5 * sensor.fov + 1e-12);
                // The measurement is the truth plus noise of the stated size (5σ bound).
                assert!((rb.range - r).abs() < 5.0 * noise[0]);
                assert!(normalize_angle(rb.bearing - b).abs() < 5.0 * noise[1]);
                count += 1;
            }
        }
        assert!(count > p.num_poses() / 2, "{w}: {count} sightings");
    }
}

#[test]
fn initial_estimate_is_dead_reckoning_and_first_sightings() {
    for w in World::ALL {
        let p = sim_seed(w, 4);
        let truth = p.truth.as_ref().unwrap();
        let start = truth.poses[0].unwrap();
        assert_eq!(p.initial.poses, sim::dead_reckoning(&p, &start));
        let mut placed = vec![false; p.num_landmarks()];
        for f in &p.factors {
            if let Factor::RangeBearing(rb) = f
                && !placed[rb.landmark]
            {
                placed[rb.landmark] = true;
                let m = range_bearing::invert(&p.initial.poses[rb.pose], rb.range, rb.bearing);
                assert_eq!(p.initial.landmarks[rb.landmark], m);
            }
        }
        assert!(placed.iter().all(|&b| b));
    }
}

#[test]
fn dead_reckoning_drifts_from_truth() {
    // Position MAE of dead reckoning (seed 1) and its drift at the end of the path.
    for (w, mae, drift) in [(World::Lab1, 0.59, 0.5), (World::Lab3, 1.86, 2.0)] {
        let p = sim_seed(w, 1);
        let e = errors(&p, &p.initial);
        let m = 0.5 * (e.mae[0] + e.mae[1]);
        assert!((m - mae).abs() < 0.01, "{w}: dead-reckoning MAE {m}");
        assert!(e.final_drift > drift, "{w}: final drift {}", e.final_drift);
        assert!(e.mae[2] > 0.01, "{w}: heading MAE {}", e.mae[2]);
    }
    // Drift grows with the path: over 20 seeds lab3's (766 steps) is larger than lab1's (158 steps).
    let mean_drift = |w| {
        (1..=20)
            .map(|s| errors(&sim_seed(w, s), &sim_seed(w, s).initial).final_drift)
            .sum::<f64>()
    };
    assert!(mean_drift(World::Lab3) > 1.5 * mean_drift(World::Lab1));
}

#[test]
fn start_guess_moves_only_the_initial_estimate() {
    let near = sim_seed(World::Lab1, 1);
    let guess = Pose2::new(10.0, 10.0, 0.0);
    let far = sim::simulate(
        World::Lab1,
        &SimOptions {
            seed: 1,
            start_guess: Some(guess),
            ..SimOptions::default()
        },
    );
    assert_eq!(far.initial.poses[0], guess);
    assert_eq!(far.factors, near.factors);
    assert_eq!(far.truth, near.truth);
    // The true start is the origin, heading 0: the guess shifts the whole initial estimate by (10, 10).
    for (a, b) in far.initial.poses.iter().zip(&near.initial.poses) {
        assert!(
            (a.x - b.x - 10.0).abs() < 1e-9
                && (a.y - b.y - 10.0).abs() < 1e-9
                && a.theta == b.theta
        );
    }
}

#[test]
fn noise_options() {
    let base = sim_seed(World::Lab1, 1);
    let scaled = sim::simulate(
        World::Lab1,
        &SimOptions {
            seed: 1,
            noise_scale: 3.0,
            ..SimOptions::default()
        },
    );
    let n = sim::spec(World::Lab1).assumed_noise;
    assert_eq!(scaled.lab_noise.unwrap().motion, n.motion.map(|s| 3.0 * s));
    assert!(
        errors(&scaled, &scaled.initial).rmse_position
            > 2.0 * errors(&base, &base.initial).rmse_position
    );
    let own = LabNoise {
        motion: [0.2, 0.3, 0.04],
        measurement: [0.5, 0.1],
    };
    let p = sim::simulate(
        World::Lab1,
        &SimOptions {
            seed: 1,
            assumed_noise: Some(own),
            ..SimOptions::default()
        },
    );
    assert_eq!(p.lab_noise, Some(own));
    assert_eq!(p.truth, base.truth);
    for f in &p.factors {
        match f {
            Factor::Odometry(o) => assert_eq!(
                o.information,
                Information::from_sigmas(&own.motion).unwrap()
            ),
            Factor::RangeBearing(r) => {
                assert_eq!(
                    r.information,
                    Information::from_sigmas(&own.measurement).unwrap()
                )
            }
            _ => {}
        }
    }
}

#[test]
fn lab1_converges_in_a_handful_of_iterations() {
    let p = sim_seed(World::Lab1, 1);
    let s = gauss_newton(&p, 20);
    assert!(s.summary.converged && s.summary.stop_reason == StopReason::StateChange);
    assert_eq!(s.summary.iterations, 6);
    let mae = pos_mae(&p, &s.values);
    assert!((mae - 0.224).abs() < 0.002, "lab1 MAE {mae}");
    assert!(mae < 0.4 * pos_mae(&p, &p.initial));

    // Started 14 m off, the anchor pulls the map back and the solution is the same.
    let far = sim::simulate(
        World::Lab1,
        &SimOptions {
            seed: 1,
            start_guess: Some(Pose2::new(10.0, 10.0, 0.0)),
            ..SimOptions::default()
        },
    );
    assert!(pos_mae(&far, &far.initial) > 9.0);
    let f = gauss_newton(&far, 20);
    assert!(
        f.summary.converged && f.summary.iterations <= 7,
        "{:?}",
        f.summary
    );
    assert!(f.values.max_change(&s.values) < 1e-3);

    // Three times the noise (robot and model alike): still converges, in about ten iterations.
    let noisy = sim::simulate(
        World::Lab1,
        &SimOptions {
            seed: 1,
            noise_scale: 3.0,
            ..SimOptions::default()
        },
    );
    let n = gauss_newton(&noisy, 20);
    assert!(
        n.summary.converged && n.summary.iterations <= 12,
        "{:?}",
        n.summary
    );
    assert!(pos_mae(&noisy, &n.values) < 0.5 * pos_mae(&noisy, &noisy.initial));
}

#[test]
fn lab2_dense_map_beats_lab1() {
    let (p1, p2) = (sim_seed(World::Lab1, 1), sim_seed(World::Lab2, 1));
    let (s1, s2) = (gauss_newton(&p1, 20), gauss_newton(&p2, 20));
    assert!(
        s2.summary.converged && s2.summary.iterations <= 6,
        "{:?}",
        s2.summary
    );
    let (m1, m2) = (pos_mae(&p1, &s1.values), pos_mae(&p2, &s2.values));
    assert!((m2 - 0.104).abs() < 0.002, "lab2 MAE {m2}");
    assert!(m2 < 0.5 * m1, "lab2 {m2} vs lab1 {m1}");
    // Same robot, same noise draws on the path: identical dead reckoning.
    assert_eq!(p1.initial.poses, p2.initial.poses);
    // Over several seeds too.
    let mean = |w| {
        (2..=6)
            .map(|s| pos_mae(&sim_seed(w, s), &gauss_newton(&sim_seed(w, s), 20).values))
            .sum::<f64>()
    };
    assert!(mean(World::Lab2) < 0.7 * mean(World::Lab1));
}

#[test]
fn lab3_fails_with_default_noise_and_converges_when_tuned() {
    let p = sim_seed(World::Lab3, 1);
    let dr = pos_mae(&p, &p.initial);
    let d = gauss_newton(&p, 20);
    let t = gauss_newton_recorded(
        &tuned(World::Lab3, 1),
        sim::recommended_iterations(World::Lab3),
        true,
    );
    let (md, mt) = (pos_mae(&p, &d.values), pos_mae(&p, &t.values));
    eprintln!(
        "lab3: dead reckoning {dr:.3}; default {} it, {:?}, MAE {md:.3}; tuned {} it, {:?}, MAE {mt:.3}",
        d.summary.iterations, d.summary.stop_reason, t.summary.iterations, t.summary.stop_reason
    );
    // Default: no convergence in 20 iterations, the state still moving by metres, a map as bad as dead reckoning.
    assert!(!d.summary.converged && d.summary.iterations == 20);
    let last_step = d.trace.iterations.last().unwrap().step_max;
    assert!(last_step > 1.0, "last step {last_step}");
    assert!(md > 1.0);
    // Tuned: converges, well within the recommended limit, ten times better than the default run.
    assert!(
        t.summary.converged && t.summary.iterations <= 20,
        "{:?}",
        t.summary
    );
    assert!((mt - 0.120).abs() < 0.005, "tuned MAE {mt}");
    assert!(md >= 5.0 * mt);
    assert!(mt < 0.1 * dr);
    // The error rises before it falls (the first steps move whole laps).
    let path: Vec<f64> = t.trace.estimates.iter().map(|v| pos_mae(&p, v)).collect();
    let peak = path.iter().copied().fold(0.0, f64::max);
    assert!(peak > dr, "peak {peak} vs start {dr}");
}

#[test]
fn lab3_default_noise_fails_even_from_the_truth() {
    // Not a bad start: Gauss-Newton with the loose default R, started at the true path and map, wanders off.
    let mut p = sim_seed(World::Lab3, 1);
    let truth = p.truth.clone().unwrap();
    p.initial.poses = truth.poses.iter().map(|x| x.unwrap()).collect();
    p.initial.landmarks = truth.landmarks.iter().map(|m| m.unwrap()).collect();
    let d = gauss_newton_recorded(&p, 20, true);
    assert!(!d.summary.converged);
    let chi2: Vec<f64> = d.trace.iterations.iter().map(|i| i.chi2).collect();
    // χ² first drops to the nearby minimum, then climbs away from it.
    assert!(chi2[1] < chi2[0] && chi2[20] > 3.0 * chi2[1], "{chi2:?}");
    assert!(pos_mae(&p, &d.values) > 0.5);
    // With the tuned noise the same start converges at once to the tuned solution.
    let mut t = tuned(World::Lab3, 1);
    t.initial = p.initial.clone();
    let s = gauss_newton(&t, sim::recommended_iterations(World::Lab3));
    assert!(
        s.summary.converged && s.summary.iterations <= 12,
        "{:?}",
        s.summary
    );
    assert!((pos_mae(&t, &s.values) - 0.120).abs() < 0.005);
}

#[test]
fn invalid_options_are_refused() {
    let bad = |o: SimOptions| sim::try_simulate(World::Lab1, &o).unwrap_err();
    assert_eq!(
        bad(SimOptions {
            noise_scale: 0.0,
            ..SimOptions::default()
        }),
        sim::SimError::NoiseScale(0.0)
    );
    assert!(matches!(
        bad(SimOptions {
            noise_scale: f64::NAN,
            ..SimOptions::default()
        }),
        sim::SimError::NoiseScale(_)
    ));
    let noise = LabNoise {
        motion: [0.1, -0.1, 0.01],
        measurement: [0.1, 0.01],
    };
    assert_eq!(
        bad(SimOptions {
            assumed_noise: Some(noise),
            ..SimOptions::default()
        }),
        sim::SimError::AssumedNoise(-0.1)
    );
    let guess = Pose2 {
        x: f64::INFINITY,
        y: 0.0,
        theta: 0.0,
    };
    assert_eq!(
        bad(SimOptions {
            start_guess: Some(guess),
            ..SimOptions::default()
        }),
        sim::SimError::StartGuess
    );
    assert!(sim::try_simulate(World::Lab2, &SimOptions::default()).is_ok());
}

#[test]
fn graphslam_takes_the_same_steps_on_lab3() {
    // The lab runs Thrun's GraphSLAM (reduce, solve, recover): the same Gauss-Newton step, computed otherwise.
    let t = tuned(World::Lab3, 1);
    let options = Options {
        algorithm: Algorithm::Graphslam,
        max_iterations: sim::recommended_iterations(World::Lab3),
        state_tolerance: Some(TOL),
        ..Options::default()
    };
    let g = solve::solve(&t, &options).unwrap();
    let n = gauss_newton(&t, sim::recommended_iterations(World::Lab3));
    assert_eq!(g.summary.iterations, n.summary.iterations);
    assert!(g.summary.converged);
    assert!(g.values.max_change(&n.values) < 1e-6);
}
