//! Data association: lab1 with its ids hidden against the known-id run, the anonymous formats, bad input.

mod common;

use graphslam::assoc::{AssocOptions, Method, associate};
use graphslam::factors::{Factor, FactorKind, Information, RangeBearingFactor};
use graphslam::graph::Source;
use graphslam::io::{self, ReadOptions};
use graphslam::lab::solve_options;
use graphslam::sighting::{Sighting, hide_ids};
use graphslam::sim::{self, SimOptions, World};
use graphslam::solve::{self, Algorithm};
use std::path::Path;
use std::process::Command;

fn position_mae(mae: [f64; 3]) -> f64 {
    0.5 * (mae[0] + mae[1])
}

/// lab1, seeds 1–3: every sighting to its true landmark, no false merge, the known-id run's error.
/// (bench/assoc.sh measures seeds 1–20 of lab1, lab2 and lab3 tuned.)
#[test]
fn lab1_with_hidden_ids_matches_the_known_id_run() {
    let options = solve_options(Algorithm::Graphslam, None, None);
    for seed in 1..=3 {
        let p = sim::simulate(
            World::Lab1,
            &SimOptions {
                seed,
                ..SimOptions::default()
            },
        )
        .unwrap();
        let known = solve::solve(&p, &options).unwrap();
        let truth = p.truth.clone().unwrap();
        let known_mae = graphslam::eval::pose_errors(&known.values.poses, &truth.poses)
            .unwrap()
            .mae;
        let (base, sightings) = hide_ids(&p).unwrap();
        for method in [Method::Jcbb, Method::Nn] {
            let opts = AssocOptions {
                method,
                ..AssocOptions::default()
            };
            let a = associate(&base, &sightings, &opts, &options).unwrap();
            let score = a.report.truth.clone().unwrap();
            assert!(
                score.correct_fraction >= 0.99,
                "seed {seed} {method:?}: {score:?}"
            );
            assert_eq!(score.false_merges, 0, "seed {seed}");
            assert_eq!(score.mixed_landmarks, 0, "seed {seed}");
            assert_eq!(a.problem.num_landmarks(), p.num_landmarks(), "seed {seed}");
            let mae = graphslam::eval::pose_errors(&a.solution.values.poses, &truth.poses)
                .unwrap()
                .mae;
            let (k, h) = (position_mae(known_mae), position_mae(mae));
            assert!(h <= 1.1 * k, "seed {seed} {method:?}: MAE {h} against {k}");
            // The landmarks' truth follows their sightings.
            let le = graphslam::eval::landmark_error(
                &a.solution.values.landmarks,
                &a.problem.truth.as_ref().unwrap().landmarks,
            )
            .unwrap();
            assert!(le.mean < 1.0, "seed {seed}: landmark error {}", le.mean);
        }
    }
}

/// A sighting that no landmark explains and no gate admits becomes a landmark of its own.
#[test]
fn an_unexplained_sighting_is_a_new_landmark() {
    let p = sim::simulate(World::Lab1, &SimOptions::default()).unwrap();
    let (base, mut sightings) = hide_ids(&p).unwrap();
    // From pose 80, 9.9 m away to the left of the track, where lab1 has no landmark.
    let mut extra = Sighting {
        factor: Factor::RangeBearing(RangeBearingFactor {
            pose: 80,
            landmark: 0,
            range: 9.9,
            bearing: 1.2,
            information: Information::from_sigmas(&[0.1, 0.02]).unwrap(),
        }),
        source: Source::default(),
        truth: Some(4242),
    };
    let at = match &extra.factor {
        Factor::RangeBearing(f) => graphslam::factors::range_bearing::invert(
            &p.truth.as_ref().unwrap().poses[80].unwrap(),
            f.range,
            f.bearing,
        ),
        _ => unreachable!(),
    };
    for l in p.truth.as_ref().unwrap().landmarks.iter().flatten() {
        assert!(
            l.sub(&at).norm() > 3.0,
            "the planted sighting must be far from lab1's landmarks"
        );
    }
    sightings.true_landmarks.push((4242, at));
    extra.truth = Some(4242);
    sightings.list.push(extra);
    let options = solve_options(Algorithm::Graphslam, None, None);
    let a = associate(&base, &sightings, &AssocOptions::default(), &options).unwrap();
    assert_eq!(a.problem.num_landmarks(), p.num_landmarks() + 1);
    let j = *a.assignment.last().unwrap();
    assert_eq!(
        a.assignment.iter().filter(|&&x| x == j).count(),
        1,
        "the planted sighting has its landmark to itself"
    );
    assert!(a.report.truth.unwrap().correct_fraction >= 0.99);
}

#[test]
fn no_sightings_is_an_error_that_says_so() {
    let p = sim::simulate(World::Lab1, &SimOptions::default()).unwrap();
    let (base, _) = hide_ids(&p).unwrap();
    let err = associate(
        &base,
        &Default::default(),
        &AssocOptions::default(),
        &solve::Options::default(),
    )
    .unwrap_err();
    assert!(err.to_string().contains("has none"), "{err}");
}

fn graphslam(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_graphslam"))
        .args(args)
        .output()
        .expect("run graphslam")
}

fn temp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("graphslam-assoc-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// `simulate --hide-ids` writes anonymous sightings with their truth apart; `solve` associates them by default
/// and reports it in the JSON; `--associate` on a file without sightings, or `none` on anonymous ones, is an
/// error that says why.
#[test]
fn cli_hidden_ids_round_trip_and_errors() {
    let hidden = temp("lab1-hidden.g2o");
    let h = hidden.to_str().unwrap();
    let out = graphslam(&["simulate", "lab1", "--seed", "2", "--hide-ids", "--out", h]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (p, report) =
        io::read_path_with_report(Path::new(h), io::Format::Auto, &ReadOptions::default()).unwrap();
    assert_eq!(p.num_landmarks(), 0);
    assert!(report.sightings.has_truth());
    let full = sim::simulate(
        World::Lab1,
        &SimOptions {
            seed: 2,
            ..SimOptions::default()
        },
    )
    .unwrap();
    let (_, want) = hide_ids(&full).unwrap();
    assert_eq!(report.sightings.list.len(), want.list.len());
    for (a, b) in report.sightings.list.iter().zip(&want.list) {
        assert_eq!(a.factor, b.factor);
        assert_eq!(a.truth, b.truth);
    }
    let out = graphslam(&["solve", h, "--algorithm", "graphslam", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let a = &v["association"];
    assert_eq!(a["method"], "jcbb");
    assert_eq!(a["landmarks"], 10);
    assert!(a["truth"]["correct_fraction"].as_f64().unwrap() >= 0.99);
    assert_eq!(a["truth"]["false_merges"], 0);
    // none: the sightings have no ids to go by.
    let out = graphslam(&["solve", h, "--associate", "none"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no landmark id"));
    // A pose graph has no sightings at all.
    let graph = temp("manhattan.g2o");
    let g = graph.to_str().unwrap();
    assert!(
        graphslam(&["simulate", "manhattan", "--poses", "50", "--out", g])
            .status
            .success()
    );
    let out = graphslam(&["solve", g, "--associate", "jcbb"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("needs sightings") && err.contains("has none"),
        "{err}"
    );
}

#[test]
fn gtsam_anonymous_lines_are_read_as_sightings() {
    let text = "ODOMETRY 0 1 1 0 0 0.01 0 0 0.01 0 0.001\n\
                BR_ANON 1 0.5 4.0 0.02 0.1\n\
                LANDMARK_ANON 0 3.0 1.0 0.4 0 0.4\n\
                LANDMARK 1 7 2.0 -1.0 0.4 0 0.4\n";
    let (p, r) =
        io::gtsam::parse_str(text, Path::new("anon.graph"), &ReadOptions::default()).unwrap();
    assert_eq!(p.num_landmarks(), 1);
    assert_eq!(r.sightings.list.len(), 2);
    assert_eq!(r.sightings.list[0].factor.kind(), FactorKind::RangeBearing);
    assert_eq!(r.sightings.list[0].pose(), 1);
    assert_eq!(r.sightings.list[1].factor.kind(), FactorKind::Point);
    assert_eq!(r.sightings.list[1].pose(), 0);
    // A bad field names its line and field.
    let bad = "ODOMETRY 0 1 1 0 0 0.01 0 0 0.01 0 0.001\nBR_ANON 1 0.5 -4.0 0.02 0.1\n";
    let e =
        io::gtsam::parse_str(bad, Path::new("anon.graph"), &ReadOptions::default()).unwrap_err();
    assert_eq!((e.line, e.field.as_str()), (2, "range"));
}

/// Anonymous g2o lines: a bad field, a truth line for a sighting that does not exist and an undeclared pose
/// each name their line and field; one sighting alone is one landmark.
#[test]
fn anonymous_g2o_lines_bad_input() {
    let head =
        "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nGRAPHSLAM_CONTROL 0 1 1 0 100 0 0 100 0 100\n";
    let read = |tail: &str| {
        io::g2o::parse_str(
            &format!("{head}{tail}"),
            Path::new("a.g2o"),
            &ReadOptions::default(),
        )
    };
    let e = read("GRAPHSLAM_SIGHTING 1 -2 0.1 100 0 2500\n").unwrap_err();
    assert_eq!((e.line, e.field.as_str()), (4, "range"));
    let e =
        read("GRAPHSLAM_SIGHTING 1 2 0.1 100 0 2500\nGRAPHSLAM_TRUTH_SIGHTING 3 7\n").unwrap_err();
    assert_eq!((e.line, e.field.as_str()), (5, "sighting"));
    assert!(e.message.contains("does not exist"), "{}", e.message);
    let e = read("GRAPHSLAM_SIGHTING 5 2 0.1 100 0 2500\n").unwrap_err();
    assert_eq!((e.line, e.field.as_str()), (4, "pose"));
    let e = read("GRAPHSLAM_SIGHTING 1 2 nan 100 0 2500\n").unwrap_err();
    assert_eq!(e.line, 4);
    let (p, r) = read("GRAPHSLAM_SIGHTING 1 2 0.1 100 0 2500\nGRAPHSLAM_TRUTH_SIGHTING 0 7\nGRAPHSLAM_TRUTH_LANDMARK 7 2.99 0.2\n").unwrap();
    assert_eq!(r.sightings.list[0].truth, Some(7));
    let options = solve_options(Algorithm::Graphslam, None, None);
    let a = associate(&p, &r.sightings, &AssocOptions::default(), &options).unwrap();
    assert_eq!(a.problem.num_landmarks(), 1);
    let le = graphslam::eval::landmark_error(
        &a.solution.values.landmarks,
        &a.problem.truth.as_ref().unwrap().landmarks,
    )
    .unwrap();
    assert!(le.mean < 0.05, "{}", le.mean);
}
