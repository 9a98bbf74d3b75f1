//! The lab's simulated worlds: determinism, sizes, sensor geometry, dead-reckoning drift, and the convergence
//! facts each world is built to teach (seed 1, the lab's rule: Gauss-Newton from the initial estimate, stop
//! when the largest state change is below 1e-4, at most 20 iterations).

use graphslam::eval::{self, PoseErrors};
use graphslam::factors::{Factor, FactorKind, Information, range_bearing};
use graphslam::geometry::{Pose2, normalize_angle};
use graphslam::sim::LabNoise;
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
    .unwrap()
}

fn tuned(world: World, seed: u64) -> Problem {
    let opts = SimOptions {
        seed,
        assumed_noise: Some(sim::tuned_noise(world)),
        ..SimOptions::default()
    };
    sim::simulate(world, &opts).unwrap()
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
        assert_eq!(sim::assumed_noise(w, &SimOptions::default()), noise);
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
                    assert_eq!(pp.information.get(0, 0), 1e6);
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
    )
    .unwrap();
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
    let scaled_opts = SimOptions {
        seed: 1,
        noise_scale: 3.0,
        ..SimOptions::default()
    };
    let scaled = sim::simulate(World::Lab1, &scaled_opts).unwrap();
    let n = sim::spec(World::Lab1).assumed_noise;
    assert_eq!(
        sim::assumed_noise(World::Lab1, &scaled_opts).motion,
        n.motion.map(|s| 3.0 * s)
    );
    assert!(
        errors(&scaled, &scaled.initial).rmse_position
            > 2.0 * errors(&base, &base.initial).rmse_position
    );
    let own = LabNoise {
        motion: [0.2, 0.3, 0.04],
        measurement: [0.5, 0.1],
    };
    let own_opts = SimOptions {
        seed: 1,
        assumed_noise: Some(own),
        ..SimOptions::default()
    };
    let p = sim::simulate(World::Lab1, &own_opts).unwrap();
    assert_eq!(sim::assumed_noise(World::Lab1, &own_opts), own);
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
    )
    .unwrap();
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
    )
    .unwrap();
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
    let bad = |o: SimOptions| sim::simulate(World::Lab1, &o).unwrap_err();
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
    assert!(sim::simulate(World::Lab2, &SimOptions::default()).is_ok());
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

// ---------------------------------------------------------------------------------------------------------
// Extra sensors: GPS, compass, gyro, range-only (src/sim/sensors.rs).

use graphslam::lab::{self, LabCase, demo_sensors};
use graphslam::sim::{Compass, Gps, Gyro, Ranges};

/// A sensor added to a case's options.
type AddSensor = fn(&mut SimOptions);

fn all_sensors(seed: u64) -> SimOptions {
    SimOptions {
        seed,
        gps: Some(Gps {
            sigma: 0.5,
            every: 10,
        }),
        compass: Some(Compass {
            sigma: 0.02,
            every: 3,
        }),
        gyro: Some(Gyro {
            sigma: 0.004,
            dt: 0.5,
        }),
        ranges: Some(Ranges {
            sigma: 0.1,
            bias: 0.3,
            estimate_bias: true,
        }),
        ..SimOptions::default()
    }
}

#[test]
fn sensors_leave_the_plain_problem_unchanged() {
    for w in World::ALL {
        let plain = sim_seed(w, 2);
        let p = sim::simulate(w, &all_sensors(2)).unwrap();
        // The plain factors come first, bit for bit; the initial estimate and truth are the same.
        assert_eq!(p.factors[..plain.factors.len()], plain.factors[..], "{w}");
        assert_eq!(p.initial.poses, plain.initial.poses);
        assert_eq!(p.initial.landmarks, plain.initial.landmarks);
        assert_eq!(
            (p.truth.as_ref(), sim::assumed_noise(w, &all_sensors(2))),
            (
                plain.truth.as_ref(),
                sim::assumed_noise(w, &SimOptions::default())
            )
        );
        assert!(plain.initial.biases.is_empty() && plain.bias_names.is_empty());
        assert_eq!(p.initial.biases, vec![0.0]);
        assert_eq!(
            p.bias_names,
            vec![sim::sensors::RANGE_BIAS_NAME.to_string()]
        );
        p.validate().unwrap();
        // Each sensor has its own stream: GPS alone gives the same fixes as GPS with everything else.
        let gps_only = sim::simulate(
            w,
            &SimOptions {
                gps: all_sensors(2).gps,
                ..sim_opts(2)
            },
        )
        .unwrap();
        let fixes = |p: &Problem| -> Vec<Factor> {
            p.factors
                .iter()
                .filter(|f| f.kind() == FactorKind::Gps)
                .cloned()
                .collect()
        };
        assert_eq!(fixes(&gps_only), fixes(&p));
        // Same seed, same readings; another seed, other readings.
        assert_eq!(
            sim::simulate(w, &all_sensors(2)).unwrap().factors,
            p.factors
        );
        assert_ne!(
            fixes(&sim::simulate(w, &all_sensors(3)).unwrap()),
            fixes(&p)
        );
    }
}

fn sim_opts(seed: u64) -> SimOptions {
    SimOptions {
        seed,
        ..SimOptions::default()
    }
}

/// Mean and standard deviation.
fn stats(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (
        m,
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt(),
    )
}

#[test]
fn sensor_readings_follow_their_noise_models() {
    // lab3 (767 poses) with every sensor at every pose: enough readings to check each noise's mean and σ.
    let (gps, compass, gyro, ranges) = (
        Gps {
            sigma: 0.5,
            every: 1,
        },
        Compass {
            sigma: 0.02,
            every: 1,
        },
        Gyro {
            sigma: 0.004,
            dt: 0.5,
        },
        Ranges {
            sigma: 0.1,
            bias: 0.3,
            estimate_bias: false,
        },
    );
    let p = sim::simulate(
        World::Lab3,
        &SimOptions {
            gps: Some(gps),
            compass: Some(compass),
            gyro: Some(gyro),
            ranges: Some(ranges),
            ..sim_opts(1)
        },
    )
    .unwrap();
    let truth = p.truth.as_ref().unwrap();
    let x = |t: usize| truth.poses[t].unwrap();
    let (mut eg, mut ec, mut ey, mut er) = (vec![], vec![], vec![], vec![]);
    let mut range_poses = std::collections::BTreeSet::new();
    for f in &p.factors {
        match f {
            Factor::Gps(g) => {
                eg.push(g.measurement.x - x(g.pose).x);
                eg.push(g.measurement.y - x(g.pose).y);
                assert_eq!(
                    g.information,
                    Information::from_sigmas(&[0.5, 0.5]).unwrap()
                );
            }
            Factor::Compass(c) => {
                ec.push(normalize_angle(c.measurement - x(c.pose).theta));
                assert_eq!(c.information, Information::scalar(0.02).unwrap());
            }
            Factor::Gyro(g) => {
                assert_eq!((g.j, g.dt), (g.i + 1, 0.5));
                let turn = normalize_angle(x(g.j).theta - x(g.i).theta);
                ey.push(g.rate - turn / g.dt);
                // The information is that of the heading change: σ_ω·Δt = 0.002 rad.
                assert_eq!(g.information, Information::scalar(0.004 * 0.5).unwrap());
            }
            Factor::Range(r) => {
                assert_eq!(r.bias, None, "unmodelled offset: no bias variable");
                let d = x(r.pose)
                    .translation()
                    .sub(&truth.landmarks[r.landmark].unwrap())
                    .norm();
                // Within the world's sensor range, all around (no field of view).
                assert!((0.5..=8.0).contains(&d), "range {d}");
                er.push(r.range - d);
                range_poses.insert(r.pose);
            }
            _ => {}
        }
    }
    let n = p.num_poses();
    assert_eq!((eg.len(), ec.len(), ey.len()), (2 * n, n, n - 1));
    assert!(p.initial.biases.is_empty());
    for (name, e, mean, sigma) in [
        ("gps", &eg, 0.0, 0.5),
        ("compass", &ec, 0.0, 0.02),
        ("gyro", &ey, 0.0, 0.004),
        ("ranges", &er, 0.3, 0.1),
    ] {
        let (m, s) = stats(e);
        // Mean within 4 standard errors, σ within 10 % (n ≥ 700 readings).
        assert!(e.len() >= 700, "{name}: {} readings", e.len());
        assert!(
            (m - mean).abs() < 4.0 * sigma / (e.len() as f64).sqrt(),
            "{name}: mean {m}"
        );
        assert!((s / sigma - 1.0).abs() < 0.1, "{name}: σ {s}");
    }
    // The range-only sensor sees all around: it reads from many poses where the 120° range-bearing sensor
    // sees nothing.
    let sighting_poses: std::collections::BTreeSet<usize> = p
        .factors
        .iter()
        .filter_map(|f| match f {
            Factor::RangeBearing(rb) => Some(rb.pose),
            _ => None,
        })
        .collect();
    assert!(range_poses.len() > sighting_poses.len() + n / 10);

    // Rates: one fix every k poses, at poses 0, k, 2k, …
    let q = sim::simulate(
        World::Lab1,
        &SimOptions {
            gps: Some(Gps {
                sigma: 1.0,
                every: 10,
            }),
            compass: Some(Compass {
                sigma: 0.1,
                every: 7,
            }),
            ..sim_opts(1)
        },
    )
    .unwrap();
    let at = |kind| -> Vec<usize> {
        q.factors
            .iter()
            .filter_map(|f| match f {
                Factor::Gps(g) if kind == FactorKind::Gps => Some(g.pose),
                Factor::Compass(c) if kind == FactorKind::Compass => Some(c.pose),
                _ => None,
            })
            .collect()
    };
    assert_eq!(
        at(FactorKind::Gps),
        (0..159).step_by(10).collect::<Vec<_>>()
    );
    assert_eq!(
        at(FactorKind::Compass),
        (0..159).step_by(7).collect::<Vec<_>>()
    );
}

#[test]
fn sensor_problems_round_trip_through_g2o() {
    use graphslam::io::{self, ReadOptions};
    for w in [World::Lab1, World::Lab3] {
        let p = sim::simulate(w, &all_sensors(4)).unwrap();
        let mut text = Vec::new();
        io::g2o::write(&mut text, &p, &p.initial).unwrap();
        let text = String::from_utf8(text).unwrap();
        for tag in [
            "EDGE_PRIOR_SE2_XY ",
            "GRAPHSLAM_COMPASS ",
            "GRAPHSLAM_GYRO ",
            "GRAPHSLAM_RANGE_BIASED ",
            "GRAPHSLAM_BIAS 0 0 range offset (m)\n",
        ] {
            assert!(text.contains(tag), "{w}: no {tag}");
        }
        let (q, _) = io::g2o::parse_str(
            &text,
            std::path::Path::new("lab.g2o"),
            &ReadOptions::default(),
        )
        .unwrap();
        // The reader orders landmarks by id; map them back through the ids to compare.
        let to_p: Vec<usize> = q
            .landmark_ids
            .iter()
            .map(|id| p.landmark_ids.iter().position(|x| x == id).unwrap())
            .collect();
        let mut factors = q.factors.clone();
        for f in &mut factors {
            match f {
                Factor::RangeBearing(r) => r.landmark = to_p[r.landmark],
                Factor::Range(r) => r.landmark = to_p[r.landmark],
                _ => {}
            }
        }
        assert_eq!(factors, p.factors, "{w}");
        assert_eq!(q.initial.poses, p.initial.poses);
        assert_eq!(q.initial.biases, p.initial.biases);
        assert_eq!(q.bias_names, p.bias_names);
        for (k, &j) in to_p.iter().enumerate() {
            assert_eq!(q.initial.landmarks[k], p.initial.landmarks[j]);
        }
        // Same problem, same χ².
        assert_eq!(q.chi2(&q.initial), p.chi2(&p.initial));
    }
}

#[test]
fn invalid_sensor_options_are_refused() {
    let bad = |o: SimOptions| sim::simulate(World::Lab1, &o).unwrap_err();
    let gps = |sigma, every| SimOptions {
        gps: Some(Gps { sigma, every }),
        ..SimOptions::default()
    };
    assert!(matches!(
        bad(gps(0.0, 1)),
        sim::SimError::SensorSigma { sensor: "gps", .. }
    ));
    assert!(matches!(
        bad(gps(f64::NAN, 1)),
        sim::SimError::SensorSigma { .. }
    ));
    assert_eq!(
        bad(gps(1.0, 0)),
        sim::SimError::SensorEvery { sensor: "gps" }
    );
    let compass = SimOptions {
        compass: Some(Compass {
            sigma: -0.1,
            every: 1,
        }),
        ..SimOptions::default()
    };
    assert!(matches!(
        bad(compass),
        sim::SimError::SensorSigma {
            sensor: "compass",
            ..
        }
    ));
    let gyro = SimOptions {
        gyro: Some(Gyro {
            sigma: 0.01,
            dt: 0.0,
        }),
        ..SimOptions::default()
    };
    assert_eq!(bad(gyro), sim::SimError::GyroDt(0.0));
    let ranges = SimOptions {
        ranges: Some(Ranges {
            sigma: 0.1,
            bias: f64::INFINITY,
            estimate_bias: true,
        }),
        ..SimOptions::default()
    };
    assert_eq!(bad(ranges), sim::SimError::RangeBias(f64::INFINITY));
}

/// Position MAE (mean of x and y), heading MAE, ATE, converged, iterations of a lab case solved the lab's way.
fn lab_run(case: &LabCase) -> (f64, f64, f64, bool, usize, Vec<f64>) {
    let r = lab::run_case(case).unwrap();
    let e = r.errors.unwrap();
    let s = r.solution.summary;
    (
        0.5 * (e.mae[0] + e.mae[1]),
        e.mae[2],
        e.ate,
        s.converged,
        s.iterations,
        r.solution.values.biases,
    )
}

#[test]
fn absolute_sensors_remove_lab1s_rigid_error() {
    use demo_sensors::{COMPASS, GPS, GYRO};
    let plain = LabCase::new(World::Lab1, 1);
    let (m0, h0, a0, ..) = lab_run(&plain);
    assert!(
        (m0 - 0.224).abs() < 0.002 && (h0 - 0.0222).abs() < 0.0005 && (a0 - 0.099).abs() < 0.002
    );
    // Most of it is a rigid motion: the ATE (after alignment) is well under half the MAE.
    assert!(a0 < 0.5 * m0);
    // (sensor, position MAE, factor against plain, heading MAE)
    let cases: [(&str, AddSensor, f64, f64, f64); 3] = [
        ("gps", |o| o.gps = Some(GPS), 0.068, 0.35, 0.0073),
        ("compass", |o| o.compass = Some(COMPASS), 0.055, 0.3, 0.0062),
        ("gyro", |o| o.gyro = Some(GYRO), 0.089, 0.45, 0.0082),
    ];
    for (name, f, mae, factor, heading) in cases {
        let (m, h, a, conv, it, _) = lab_run(&plain.with_sensors(name, f));
        eprintln!("lab1+{name}: MAE {m:.3} heading {h:.4} ATE {a:.3} {it} it");
        assert!(conv && it <= 6, "{name}: {it} iterations");
        assert!((m - mae).abs() < 0.002, "{name}: MAE {m}");
        assert!(m < factor * m0, "{name}: {m} vs plain {m0}");
        assert!(
            (h - heading).abs() < 0.0005 && h < 0.4 * h0,
            "{name}: heading {h}"
        );
        // The shape was right already: the ATE changes far less than the MAE.
        assert!(a < a0 && a > 0.65 * a0, "{name}: ATE {a}");
    }
    // Over seeds 1–10 too: each sensor at least halves the mean position MAE.
    let mean = |f: &dyn Fn(&mut SimOptions)| {
        (1..=10)
            .map(|s| lab_run(&LabCase::new(World::Lab1, s).with_sensors("x", f)).0)
            .sum::<f64>()
            / 10.0
    };
    let base = mean(&|_| {});
    for (name, f, ..) in cases {
        let m = mean(&f);
        assert!(m < 0.6 * base, "{name}: mean MAE {m} vs {base}");
    }
}

#[test]
fn range_offset_must_be_estimated() {
    use demo_sensors::{RANGES_BIASED, RANGES_UNMODELLED};
    let plain = LabCase::new(World::Lab2, 1);
    let (m0, _, a0, ..) = lab_run(&plain);
    let (m, _, a, conv, _, biases) =
        lab_run(&plain.with_sensors("est", |o| o.ranges = Some(RANGES_BIASED)));
    assert!(conv);
    assert_eq!(biases.len(), 1);
    assert!(
        (biases[0] - 0.3).abs() < 0.01,
        "estimated offset {}",
        biases[0]
    );
    assert!((m - 0.077).abs() < 0.002 && m < 0.8 * m0, "MAE {m} vs {m0}");
    assert!(a < a0);
    let (u, _, ua, conv, _, biases) =
        lab_run(&plain.with_sensors("unmod", |o| o.ranges = Some(RANGES_UNMODELLED)));
    assert!(conv && biases.is_empty());
    assert!(
        (u - 0.216).abs() < 0.003 && u > 1.8 * m0,
        "unmodelled MAE {u} vs {m0}"
    );
    assert!(ua > 4.0 * a0, "unmodelled ATE {ua} vs {a0}");
    // Ranges without offset on lab1 hardly change anything: they add no absolute information.
    let l1 = LabCase::new(World::Lab1, 1);
    let r = Ranges {
        sigma: 0.1,
        bias: 0.0,
        estimate_bias: false,
    };
    let (p1, ..) = lab_run(&l1);
    let (q1, ..) = lab_run(&l1.with_sensors("r", |o| o.ranges = Some(r)));
    assert!((q1 - p1).abs() < 0.01, "{q1} vs {p1}");
}

#[test]
fn any_of_the_three_sensors_makes_lab3_converge() {
    use demo_sensors::{COMPASS, GPS, GYRO};
    let plain = LabCase::new(World::Lab3, 1);
    let (m0, _, _, conv0, ..) = lab_run(&plain);
    assert!(!conv0 && (m0 - 2.288).abs() < 0.01, "plain MAE {m0}");
    let cases: [(&str, AddSensor, f64, usize); 3] = [
        ("gps", |o| o.gps = Some(GPS), 0.193, 12),
        ("compass", |o| o.compass = Some(COMPASS), 0.159, 9),
        ("gyro", |o| o.gyro = Some(GYRO), 0.150, 9),
    ];
    for (name, f, mae, iterations) in cases {
        let (m, _, _, conv, it, _) = lab_run(&plain.with_sensors(name, f));
        eprintln!("lab3+{name}: MAE {m:.3}, {it} iterations");
        assert!(
            conv && it == iterations,
            "{name}: {it} iterations, converged {conv}"
        );
        assert!((m - mae).abs() < 0.003, "{name}: MAE {m}");
        assert!(m < 0.1 * m0, "{name}: {m} vs {m0}");
    }
    // The relative gyro does it even when it is as noisy as the odometry's true turn (another seed too).
    let noisy = Gyro {
        sigma: 0.01,
        dt: 1.0,
    };
    let c = LabCase::new(World::Lab3, 2).with_sensors("g", |o| o.gyro = Some(noisy));
    let (m, _, _, conv, it, _) = lab_run(&c);
    eprintln!("lab3 seed 2 + gyro 0.01 rad/s: MAE {m:.3}, {it} iterations");
    assert!(conv && it <= 12 && m < 0.5, "{it} it, MAE {m}");
}

#[test]
fn simulate_refuses_out_of_range_values_instead_of_panicking() {
    use graphslam::sim::{Compass, Gps, Gyro, Ranges, SimError};
    let run = |o: SimOptions| sim::simulate(World::Lab1, &o).unwrap_err();
    for k in [1e300, 1e-320, 0.0, -1.0, f64::NAN] {
        let e = run(SimOptions {
            noise_scale: k,
            ..SimOptions::default()
        });
        assert!(matches!(e, SimError::NoiseScale(_)), "{k}: {e}");
    }
    let gps = Gps {
        sigma: 1e300,
        every: 1,
    };
    let e = run(SimOptions {
        gps: Some(gps),
        ..SimOptions::default()
    });
    assert!(e.to_string().contains("[1e-9, 1e6]"), "{e}");
    let compass = Compass {
        sigma: 1e300,
        every: 1,
    };
    assert!(matches!(
        run(SimOptions {
            compass: Some(compass),
            ..SimOptions::default()
        }),
        SimError::SensorSigma { .. }
    ));
    let gyro = Gyro {
        sigma: 1.0,
        dt: 1e-300,
    };
    assert_eq!(
        run(SimOptions {
            gyro: Some(gyro),
            ..SimOptions::default()
        }),
        SimError::GyroDt(1e-300)
    );
    // σ and Δt each in range, but their product (the factor's σ) is not.
    let tiny = Gyro {
        sigma: 1e-9,
        dt: 1e-6,
    };
    assert!(matches!(
        run(SimOptions {
            gyro: Some(tiny),
            ..SimOptions::default()
        }),
        SimError::SensorSigma { .. }
    ));
    let ranges = Ranges {
        sigma: 1e300,
        bias: 0.0,
        estimate_bias: false,
    };
    assert!(matches!(
        run(SimOptions {
            ranges: Some(ranges),
            ..SimOptions::default()
        }),
        SimError::SensorSigma { .. }
    ));
    // The extremes of the ranges still simulate.
    for k in [*sim::NOISE_SCALE_RANGE.start(), 1e3] {
        let p = sim::simulate(
            World::Lab1,
            &SimOptions {
                noise_scale: k,
                ..SimOptions::default()
            },
        )
        .unwrap();
        p.validate().unwrap();
    }
}
