use super::*;
use crate::geometry::Point2;
use crate::sim::manhattan::{ManhattanOptions, manhattan};
use crate::solve::{self, Options};

pub(super) fn rms_position_error(a: &[Pose2], b: &[Pose2]) -> f64 {
    let s: f64 = a
        .iter()
        .zip(b)
        .map(|(p, q)| (p.x - q.x).powi(2) + (p.y - q.y).powi(2))
        .sum();
    (s / a.len() as f64).sqrt()
}

#[test]
fn noise_free_graphs_are_recovered_exactly_from_any_start() {
    let mut p = manhattan(&ManhattanOptions {
        poses: 3000,
        sigmas: [1e-9; 3],
        ..ManhattanOptions::default()
    })
    .unwrap();
    let truth: Vec<Pose2> = p
        .truth
        .as_ref()
        .unwrap()
        .poses
        .iter()
        .map(|t| t.unwrap())
        .collect();
    // A start with every free pose at the origin and random headings: nothing of it survives.
    for (i, q) in p.initial.poses.iter_mut().enumerate().skip(1) {
        *q = Pose2::new(0.0, 0.0, (i as f64 * 0.7).sin() * 3.0);
    }
    let v = chordal(&p, &p.initial).unwrap();
    let err = rms_position_error(&v.poses, &truth);
    assert!(err < 1e-4, "rms position error {err}");
    for (a, b) in v.poses.iter().zip(&truth) {
        assert!(normalize_angle(a.theta - b.theta).abs() < 1e-6);
    }
}

#[test]
fn a_long_walk_starts_inside_the_basin_where_odometry_does_not() {
    let p = manhattan(&ManhattanOptions {
        poses: 20_000,
        seed: 2,
        ..ManhattanOptions::default()
    })
    .unwrap();
    let truth: Vec<Pose2> = p
        .truth
        .as_ref()
        .unwrap()
        .poses
        .iter()
        .map(|t| t.unwrap())
        .collect();
    let odometry_error = rms_position_error(&p.initial.poses, &truth);
    let v = chordal(&p, &p.initial).unwrap();
    let chordal_error = rms_position_error(&v.poses, &truth);
    assert!(chordal_error < 0.5, "chordal rms {chordal_error} m");
    assert!(
        odometry_error > 10.0 * chordal_error,
        "odometry rms {odometry_error} m"
    );
    // From the chordal start, LM reaches the optimum: χ² near its degrees of freedom.
    let started = Problem {
        initial: v,
        ..p.clone()
    };
    let s = solve::solve(&started, &Options::default()).unwrap();
    let dof = 3.0 * (p.factors.len() as f64 - (p.num_poses() - 1) as f64);
    let ratio = s.summary.chi2_final / dof;
    assert!(
        (0.8..1.2).contains(&ratio),
        "chi2 {} for {dof} dof",
        s.summary.chi2_final
    );
}

#[test]
fn gps_fixes_pull_the_path_and_the_landmarks_follow() {
    let opts = crate::sim::SimOptions {
        gps: Some(crate::sim::Gps {
            sigma: 0.5,
            every: 10,
        }),
        ..crate::sim::SimOptions::default()
    };
    let p = crate::sim::simulate(crate::sim::World::Lab1, &opts).unwrap();
    let v = chordal(&p, &p.initial).unwrap();
    let truth = p.truth.as_ref().unwrap();
    let landmark_error = |ls: &[Point2]| {
        let s: f64 = ls
            .iter()
            .zip(&truth.landmarks)
            .map(|(l, t)| (l.x - t.unwrap().x).hypot(l.y - t.unwrap().y))
            .sum();
        s / ls.len() as f64
    };
    let true_poses: Vec<Pose2> = truth.poses.iter().map(|t| t.unwrap()).collect();
    let (dr, ch) = (
        rms_position_error(&p.initial.poses, &true_poses),
        rms_position_error(&v.poses, &true_poses),
    );
    let (before, after) = (
        landmark_error(&p.initial.landmarks),
        landmark_error(&v.landmarks),
    );
    assert!(ch < 0.7 * dr, "poses {ch} m, dead reckoning {dr} m");
    assert!(
        after < before,
        "landmarks {after} m, first sightings {before} m"
    );
    // Landmarks are placed from their first sighting, so they keep their count and order.
    assert_eq!(v.landmarks.len(), p.num_landmarks());
}

/// `--init odometry` composes the consecutive links only: on a Manhattan world (whose file start is the
/// composed odometry) it gives the file's start back, where the spanning tree, free to take loop
/// closures, does not.
#[test]
fn odometry_start_is_the_composed_chain() {
    let p = manhattan(&ManhattanOptions {
        poses: 800,
        ..ManhattanOptions::default()
    })
    .unwrap();
    let odo = initial_estimate(&p, InitMethod::Odometry).unwrap();
    let tree = initial_estimate(&p, InitMethod::SpanningTree).unwrap();
    let d = rms_position_error(&odo.poses, &p.initial.poses);
    assert!(
        d < 1e-9,
        "odometry start differs from the composed chain by {d}"
    );
    assert!(rms_position_error(&tree.poses, &p.initial.poses) > 1e-3);
    // Auto takes the chordal start here (loop closures, lower χ²), and the file's under a robust kernel.
    let (m, v) = auto_estimate(&p, false).unwrap();
    assert_eq!(m, InitMethod::Chordal);
    assert!(p.chi2(&v) < p.chi2(&p.initial));
    assert_eq!(auto_estimate(&p, true).unwrap().0, InitMethod::File);
}
