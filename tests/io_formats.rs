//! Readers and writers: malformed input, write → read round trips, and the reference data sets.

mod common;

use std::path::{Path, PathBuf};

use graphslam::factors::odometry::Control;
use graphslam::factors::{
    BearingFactor, BetweenFactor, CompassFactor, Factor, FactorKind, GpsFactor, GyroFactor,
    Information, LandmarkPriorFactor, OdometryFactor, PointFactor, PosePriorFactor,
    RangeBearingFactor, RangeFactor,
};
use graphslam::graph::GroundTruth;
use graphslam::io::{self, Format, ReadError, ReadOptions, ReadReport};
use graphslam::sim::LabNoise;
use graphslam::{Point2, Pose2, Problem, Values};

const STRICT: ReadOptions = ReadOptions {
    skip_unknown: false,
    ..ReadOptions::DEFAULT
};
const SKIP: ReadOptions = ReadOptions {
    skip_unknown: true,
    ..ReadOptions::DEFAULT
};

/// Write `text` to `<tempdir>/<name>` and read it with format detection.
fn read_text(
    name: &str,
    text: &str,
    opts: &ReadOptions,
) -> Result<(Problem, ReadReport), ReadError> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    io::read_path_with_report(&path, Format::Auto, opts)
}

/// The error reading `text` as a g2o file; asserts its line, field and a phrase of its message.
fn g2o_error(text: &str, line: usize, field: &str, phrase: &str) -> ReadError {
    expect_error("case.g2o", text, &STRICT, line, field, phrase)
}

fn expect_error(
    name: &str,
    text: &str,
    opts: &ReadOptions,
    line: usize,
    field: &str,
    phrase: &str,
) -> ReadError {
    let e = match read_text(name, text, opts) {
        Ok(_) => panic!("expected an error ({phrase}) reading:\n{text}"),
        Err(e) => e,
    };
    assert_eq!(e.line, line, "line of: {e}");
    assert_eq!(e.field, field, "field of: {e}");
    assert!(
        e.message.contains(phrase),
        "message of '{e}' lacks '{phrase}'"
    );
    assert!(e.file.ends_with(name), "file of: {e}");
    assert!(
        e.to_string().contains(&format!("{name}:{line}")) || line == 0,
        "display of: {e}"
    );
    e
}

const V01: &str = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\n";
const INFO6: &str = "1 0 0 1 0 1";

// ---------------------------------------------------------------------------------------------------------
// (a) malformed input

#[test]
fn truncated_line_names_the_missing_field() {
    g2o_error(
        "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0\n",
        2,
        "theta",
        "truncated line",
    );
    g2o_error(
        &format!("{V01}EDGE_SE2 0 1 1 0 0 1 0 0 1\n"),
        3,
        "I23",
        "field 'I23' is missing",
    );
    g2o_error("FIX\n", 1, "id", "truncated line");
}

#[test]
fn extra_fields_are_refused() {
    g2o_error(
        &format!("{V01}EDGE_SE2 0 1 1 0 0 {INFO6} 7\n"),
        3,
        "extra",
        "extra field 12 ('7')",
    );
    g2o_error("VERTEX_XY 4 1 2 3\n", 1, "extra", "VERTEX_XY has 3 fields");
}

#[test]
fn non_numeric_fields_are_refused() {
    g2o_error("VERTEX_SE2 0 0 abc 0\n", 1, "y", "'abc' is not a number");
    g2o_error(
        "VERTEX_SE2 1.5 0 0 0\n",
        1,
        "id",
        "not an integer vertex id",
    );
    g2o_error(
        &format!("{V01}EDGE_SE2 0 x 1 0 0 {INFO6}\n"),
        3,
        "j",
        "not an integer vertex id",
    );
    g2o_error(
        "VERTEX_SE2 0 0 0 0\nFIX 0 zero\n",
        2,
        "id",
        "'zero' is not an integer vertex id",
    );
}

#[test]
fn nan_and_infinity_are_refused() {
    g2o_error("VERTEX_SE2 0 nan 0 0\n", 1, "x", "not a finite number");
    g2o_error(
        &format!("{V01}EDGE_SE2 0 1 1 0 0 1 0 0 inf 0 1\n"),
        3,
        "I22",
        "not a finite number",
    );
    g2o_error("VERTEX_XY 0 1 -infinity\n", 1, "y", "not a finite number");
}

#[test]
fn unknown_tags_are_errors_unless_skipped() {
    let text = format!("{V01}EDGE_SE3:QUAT 0 1\nEDGE_SE2 0 1 1 0 0 {INFO6}\nEDGE_SE3:QUAT 1 0\n");
    let e = g2o_error(&text, 3, "tag", "unknown tag 'EDGE_SE3:QUAT'");
    assert!(
        e.message
            .contains("use --skip-unknown to skip tags we do not model"),
        "{e}"
    );
    let (p, report) = read_text("case.g2o", &text, &SKIP).unwrap();
    assert_eq!((p.num_poses(), p.factors.len()), (2, 1));
    assert_eq!(report.skipped_lines(), 2);
    assert_eq!(report.skipped[0].tag, "EDGE_SE3:QUAT");
    assert_eq!(report.skipped[0].first_line, 3);
    assert!(report.warnings()[0].contains("skipped 2 lines with tag 'EDGE_SE3:QUAT'"));
    // A TORO tag in a g2o file says which reader to use.
    g2o_error("VERTEX2 0 0 0 0\n", 1, "tag", "--format toro");
}

#[test]
fn edge_to_undeclared_vertex() {
    let e = g2o_error(
        &format!("{V01}EDGE_SE2 0 17 1 0 0 {INFO6}\n"),
        3,
        "j",
        "refers to vertex 17",
    );
    assert!(
        e.message
            .contains("which no VERTEX_SE2 or VERTEX_XY line declares"),
        "{e}"
    );
    // A pose where a landmark is needed, and a FIX / truth line naming nothing.
    g2o_error(
        &format!("{V01}EDGE_SE2_XY 0 1 1 0 1 0 1\n"),
        3,
        "landmark",
        "vertex 1 is a pose",
    );
    g2o_error(&format!("{V01}FIX 9\n"), 3, "id", "refers to vertex 9");
    g2o_error(
        &format!("{V01}GRAPHSLAM_TRUTH_XY 5 1 1\n"),
        3,
        "id",
        "refers to vertex 5",
    );
}

#[test]
fn duplicate_ids_are_refused() {
    g2o_error(
        "VERTEX_SE2 3 0 0 0\nVERTEX_SE2 3 1 0 0\n",
        2,
        "id",
        "duplicate id 3: already declared as a pose",
    );
    g2o_error(
        "VERTEX_SE2 3 0 0 0\nVERTEX_XY 3 1 0\n",
        2,
        "id",
        "poses and landmarks share one id space",
    );
    // Without vertex lines, one id used as a pose and as a landmark.
    g2o_error(
        &format!("EDGE_SE2 0 1 1 0 0 {INFO6}\nEDGE_SE2_XY 0 1 1 0 1 0 1\n"),
        2,
        "landmark",
        "share one id space",
    );
    g2o_error(
        "VERTEX_SE2 0 0 0 0\nGRAPHSLAM_TRUTH_SE2 0 0 0 0\nGRAPHSLAM_TRUTH_SE2 0 1 1 1\n",
        3,
        "id",
        "second truth line",
    );
}

#[test]
fn information_must_be_positive_definite() {
    let e = g2o_error(
        &format!("{V01}EDGE_SE2 0 1 1 0 0 1 0 0 1 0 -1\n"),
        3,
        "information",
        "positive definite",
    );
    assert!(e.message.contains("I11 I12 I13 I22 I23 I33"), "{e}");
    g2o_error(
        "VERTEX_SE2 0 0 0 0\nVERTEX_XY 1 0 0\nEDGE_SE2_XY 0 1 1 0 1 2 1\n",
        3,
        "information",
        "leading minor 2",
    );
    // TORO order: I11 I12 I22 I33 I13 I23; a zero I33 (4th entry) is not positive definite.
    let e = expect_error(
        "case.graph",
        "VERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\nEDGE2 0 1 1 0 0 1 0 1 0 0 0\n",
        &STRICT,
        3,
        "information",
        "leading minor 3",
    );
    assert!(e.message.contains("TORO's order"), "{e}");
}

#[test]
fn empty_files_are_refused() {
    g2o_error("", 0, "", "empty");
    g2o_error(
        "# only comments\n\n   \n",
        0,
        "",
        "no vertices and no edges",
    );
    g2o_error(
        "GRAPHSLAM_LAB_NOISE 1 1 1 1 1\n",
        0,
        "",
        "no vertices and no edges",
    );
}

#[test]
fn edge_from_a_vertex_to_itself() {
    g2o_error(
        &format!("{V01}EDGE_SE2 1 1 0 0 0 {INFO6}\n"),
        3,
        "j",
        "edge from vertex 1 to itself",
    );
    expect_error(
        "case.graph",
        "VERTEX2 4 0 0 0\nEDGE2 4 4 0 0 0 1 0 1 1 0 0\n",
        &STRICT,
        2,
        "j",
        "to itself",
    );
}

#[test]
fn other_semantic_errors() {
    g2o_error(
        "VERTEX_SE2 0 0 0 0\nGRAPHSLAM_LAB_NOISE 1 1 -1 1 1\n",
        2,
        "sigma_theta",
        "negative",
    );
    g2o_error(
        "VERTEX_SE2 0 0 0 0\nGRAPHSLAM_LAB_NOISE 1 1 1 1 1\nGRAPHSLAM_LAB_NOISE 1 1 1 1 1\n",
        3,
        "tag",
        "first is on line 2",
    );
    g2o_error(
        "VERTEX_SE2 0 0 0 0\nVERTEX_XY 1 0 0\nGRAPHSLAM_RANGE_BEARING 0 1 -2 0 1 0 1\n",
        3,
        "range",
        "negative",
    );
    // Not UTF-8 on line 2.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bin.g2o");
    std::fs::write(&path, b"VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 \xff 0 0\n").unwrap();
    let e = io::read_path(&path, Format::Auto, &STRICT).unwrap_err();
    assert_eq!(
        (e.line, e.message.as_str()),
        (2, "line is not valid UTF-8 text")
    );
    // A missing file is an error at line 0.
    let e = io::read_path(&dir.path().join("missing.g2o"), Format::Auto, &STRICT).unwrap_err();
    assert!(e.line == 0 && e.message.contains("cannot read file"), "{e}");
}

#[test]
fn other_sensor_tags() {
    let base = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nVERTEX_XY 5 3 4\n";
    g2o_error(
        &format!("{base}GRAPHSLAM_GYRO 0 1 0.1 0 100\n"),
        4,
        "dt",
        "not positive",
    );
    g2o_error(
        &format!("{base}EDGE_BEARING_SE2_XY 0 5 0.3 0\n"),
        4,
        "information",
        "leading minor 1",
    );
    g2o_error(
        &format!("{base}GRAPHSLAM_COMPASS 0 0.3\n"),
        4,
        "I11",
        "truncated",
    );
    g2o_error(
        &format!("{base}GRAPHSLAM_BIAS 0\n"),
        4,
        "value",
        "truncated",
    );
    g2o_error(
        &format!("{base}GRAPHSLAM_BIAS 0 nan\n"),
        4,
        "value",
        "not a finite number",
    );
    g2o_error(
        &format!("{base}GRAPHSLAM_BIAS 0 1\nGRAPHSLAM_BIAS 0 2\n"),
        5,
        "id",
        "duplicate bias id 0",
    );
    g2o_error(
        &format!("{base}GRAPHSLAM_BIAS 0 1\nGRAPHSLAM_RANGE_BIASED 0 5 7 2.5 1\n"),
        5,
        "bias",
        "refers to bias 7, which no GRAPHSLAM_BIAS line declares",
    );
    // No GRAPHSLAM_BIAS line: the ranges imply their biases, at 0.
    let text = format!("{base}GRAPHSLAM_RANGE_BIASED 0 5 7 2.5 1\nGRAPHSLAM_RANGE 1 5 4 1\n");
    let (p, _) = read_text("b.g2o", &text, &STRICT).unwrap();
    assert_eq!(
        (p.initial.biases.clone(), p.bias_names.clone()),
        (vec![0.0], vec![String::new()])
    );
    assert!(matches!(&p.factors[0], Factor::Range(f) if f.bias == Some(0) && f.range == 2.5));
    assert!(matches!(&p.factors[1], Factor::Range(f) if f.bias.is_none()));
    // A bias name is the rest of the line, its words joined by single spaces.
    let (p, _) = read_text(
        "b.g2o",
        &format!("{base}GRAPHSLAM_BIAS 3 0.5   range  offset\n"),
        &STRICT,
    )
    .unwrap();
    assert_eq!(
        (p.initial.biases.clone(), p.bias_names.clone()),
        (vec![0.5], vec!["range offset".to_string()])
    );
    // g2o's own GPS (EDGE_PRIOR_SE2_XY) and bearing (EDGE_BEARING_SE2_XY) tags: e = t − z, and the bearing
    // error atan2(4, 3) − 0.5 from the origin.
    let text = format!("{base}EDGE_PRIOR_SE2_XY 1 1 2 1 0 1\nEDGE_BEARING_SE2_XY 0 5 0.5 4\n");
    let (p, _) = read_text("b.g2o", &text, &STRICT).unwrap();
    let expected = 4.0 + 4.0 * (4f64.atan2(3.0) - 0.5).powi(2);
    assert!(
        (p.chi2(&p.initial) - expected).abs() < 1e-12,
        "{}",
        p.chi2(&p.initial)
    );
}

#[test]
fn implied_vertices_that_cannot_be_initialised() {
    // No vertex lines and two unconnected pairs: pose 2 cannot be placed relative to pose 0.
    let text = format!("EDGE_SE2 0 1 1 0 0 {INFO6}\nEDGE_SE2 2 3 1 0 0 {INFO6}\n");
    // The error cites the line that first names the pose.
    let e = g2o_error(&text, 2, "i", "cannot initialise pose 2 (id 2)");
    assert!(e.message.contains("no vertex lines"), "{e}");
}

#[test]
fn toro_br_lines_and_equiv() {
    let text = "VERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\nEDGE2 0 1 1 0 0 1 0 1 1 0 0\nBR 0 7 0.1 2.0 0.03 0.1\n\
                EQUIV 1 0\nBR 1 7 0.2 2.0 0.03 0.1\n";
    // Read as TORO, BR lines are GTSAM's extension: an error, or skipped.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("case.graph");
    std::fs::write(&path, text).unwrap();
    let e = io::read_path_with_report(&path, Format::Toro, &STRICT).unwrap_err();
    assert_eq!((e.line, e.field.as_str()), (4, "tag"), "{e}");
    assert!(
        e.message.contains("'BR'") && e.message.contains("--format gtsam"),
        "{e}"
    );
    let (p, report) = io::read_path_with_report(&path, Format::Toro, &SKIP).unwrap();
    assert_eq!(
        (p.num_poses(), p.num_landmarks(), p.factors.len()),
        (2, 0, 1)
    );
    assert_eq!(
        (report.skipped_lines(), report.ignored_equiv, report.format),
        (2, 1, Format::Toro)
    );
    // Auto-detection reads a .graph file with BR lines as GTSAM's.
    let (p, report) = read_text("case.graph", text, &STRICT).unwrap();
    assert_eq!(
        (p.num_poses(), p.num_landmarks(), p.factors.len()),
        (2, 1, 3)
    );
    assert_eq!((report.ignored_equiv, report.format), (1, Format::Gtsam));
    expect_error(
        "case.graph",
        "VERTEX2 0 0 0 0\nEQUIV 0\n",
        &STRICT,
        2,
        "j",
        "truncated",
    );
    expect_error(
        "case.graph",
        "VERTEX2 0 0 0 0\nVERTEX_SE2 1 0 0 0\n",
        &STRICT,
        2,
        "tag",
        "--format g2o",
    );
}

#[test]
fn auto_detects_by_first_tag_without_extension() {
    let toro = "# a TORO file\nVERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\nEDGE2 0 1 1 0 0 2 0 3 4 0 0\n";
    let (p, report) = read_text("plain.txt", toro, &STRICT).unwrap();
    assert_eq!(report.format, Format::Toro);
    assert_eq!(p.name, "plain");
    // TORO order I11 I12 I22 I33 → our diagonal (2, 3, 4).
    let m = p.factors[0].information().m();
    assert_eq!([m[0][0], m[1][1], m[2][2]], [2.0, 3.0, 4.0]);
    let (_, report) = read_text("plain.txt", V01, &STRICT).unwrap();
    assert_eq!(report.format, Format::G2o);
    expect_error(
        "plain.txt",
        "\nHELLO 1 2\n",
        &STRICT,
        2,
        "tag",
        "cannot tell the format",
    );
}

#[test]
fn vertices_are_indexed_in_ascending_id_order() {
    let text = format!(
        "VERTEX_XY 9 5 5\nVERTEX_SE2 7 1 0 0\nVERTEX_SE2 2 0 0 0\nVERTEX_XY 4 3 3\nFIX 7\n\
         EDGE_SE2 2 7 1 0 0 {INFO6}\nEDGE_SE2_XY 7 4 2 3 1 0 1\n"
    );
    let (p, report) = read_text("order.g2o", &text, &STRICT).unwrap();
    assert_eq!(p.pose_ids, vec![2, 7]);
    assert_eq!(p.landmark_ids, vec![4, 9]);
    assert_eq!(p.fixed, vec![false, true]);
    assert_eq!(p.initial.poses[1], Pose2::new(1.0, 0.0, 0.0));
    assert_eq!(p.initial.landmarks[1], Point2::new(5.0, 5.0));
    match &p.factors[1] {
        Factor::Point(f) => assert_eq!((f.pose, f.landmark), (1, 0)),
        f => panic!("{f:?}"),
    }
    assert!(p.truth.is_none() && report.lab_noise.is_none());
}

// ---------------------------------------------------------------------------------------------------------
// (b) write → read round trips

fn info3(v: [f64; 6]) -> Information {
    Information::from_upper3(v).unwrap()
}
fn info2(v: [f64; 3]) -> Information {
    Information::from_upper2(v).unwrap()
}
fn info1(v: f64) -> Information {
    Information::new(1, [[v, 0.0, 0.0], [0.0; 3], [0.0; 3]]).unwrap()
}

/// A problem with every factor kind, awkward floats, non-contiguous ids, a fixed pose, truth and noise.
fn every_kind() -> Problem {
    let third = 1.0 / 3.0;
    let poses = vec![
        Pose2::new(0.0, -0.0, 0.1),
        // Awkward floats within the readers' physical bound (docs/FORMAT.md): tiny, long, irrational.
        Pose2::new(1e-300, 123456789.12345679, std::f64::consts::PI),
        Pose2::new(-2.5e8 - third, third, -3.0),
    ];
    let landmarks = vec![Point2::new(0.1 + 0.2, -7.0), Point2::new(5e-324, -1e9)];
    let a = info3([3.0 + third, 0.1, -0.2, 2.0, 0.05, 7.0]);
    let factors = vec![
        Factor::Between(BetweenFactor::new(0, 1, Pose2::new(1.1, -0.3, 2.9), a)),
        Factor::Between(BetweenFactor::new(2, 0, Pose2::new(-0.0, third, -1.0), a)),
        Factor::Point(PointFactor {
            pose: 1,
            landmark: 0,
            measurement: Point2::new(0.7, third),
            information: info2([4.0, 0.3, 2.0 + third]),
        }),
        Factor::PosePrior(PosePriorFactor {
            pose: 2,
            measurement: Pose2::new(9.0, 8.0, -0.5),
            information: a,
        }),
        Factor::LandmarkPrior(LandmarkPriorFactor {
            landmark: 1,
            measurement: Point2::new(1.0, 2.0),
            information: info2([1e6, 0.0, 1e-6]),
        }),
        Factor::Odometry(OdometryFactor {
            i: 1,
            j: 2,
            control: Control {
                ds: 0.25,
                dtheta: -7.5,
            },
            information: a,
        }),
        Factor::RangeBearing(RangeBearingFactor {
            pose: 0,
            landmark: 1,
            range: 12.5,
            bearing: -3.1,
            information: info2([100.0, -1.0, 400.0]),
        }),
        Factor::Gps(GpsFactor {
            pose: 1,
            measurement: Point2::new(-4.25, third),
            information: info2([2.0, 0.5, 3.0]),
        }),
        Factor::Compass(CompassFactor {
            pose: 2,
            measurement: 1.25,
            information: info1(1.0 / 0.03),
        }),
        Factor::Gyro(GyroFactor {
            i: 0,
            j: 2,
            rate: -0.125,
            dt: 0.1,
            information: info1(1e4),
        }),
        Factor::Range(RangeFactor {
            pose: 2,
            landmark: 0,
            bias: None,
            scale: None,
            range: 3.5,
            information: info1(4.0),
        }),
        Factor::Range(RangeFactor {
            pose: 0,
            landmark: 0,
            bias: Some(1),
            scale: None,
            range: third,
            information: info1(0.25),
        }),
        Factor::Range(RangeFactor {
            pose: 1,
            landmark: 1,
            bias: None,
            scale: Some(0),
            range: 2.25,
            information: info1(0.5),
        }),
        Factor::Range(RangeFactor {
            pose: 2,
            landmark: 1,
            bias: Some(1),
            scale: Some(0),
            range: 4.75,
            information: info1(0.5),
        }),
        Factor::Bearing(BearingFactor {
            pose: 1,
            landmark: 1,
            bearing: -2.75,
            information: info1(900.0),
        }),
    ];
    Problem {
        pose_times: Vec::new(),
        name: "every_kind".into(),
        origin: Default::default(),
        initial: Values {
            poses: poses.clone(),
            landmarks: landmarks.clone(),
            biases: vec![0.0, 2.85 + third],
        },
        pose_ids: vec![3, 10, 11],
        landmark_ids: vec![4, 100],
        bias_names: vec![String::new(), "range offset of beacon 4".into()],
        fixed: vec![false, true, false],
        factors,
        truth: Some(GroundTruth {
            poses: vec![Some(poses[2]), None, Some(poses[0])],
            landmarks: vec![None, Some(landmarks[0])],
        }),
    }
}

/// The lab noise line written with [`every_kind`].
const EVERY_KIND_NOISE: LabNoise = LabNoise {
    motion: [0.1, 0.2, 1.0 / 3.0],
    measurement: [0.5, 0.0],
};

#[test]
fn g2o_round_trip_is_bit_exact() {
    let p = every_kind();
    assert_eq!(
        p.factor_counts().len(),
        FactorKind::ALL.len(),
        "the fixture has every factor kind"
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("every_kind.g2o");
    io::write_path_with_noise(&path, &p, &p.initial, Some(&EVERY_KIND_NOISE)).unwrap();
    let (q, report) = io::read_path_with_report(&path, Format::Auto, &STRICT).unwrap();
    assert!(report.warnings().is_empty(), "{:?}", report.warnings());
    common::assert_same_problem(&p, &q);
    assert_eq!(report.lab_noise, Some(EVERY_KIND_NOISE));
    // And once more through the in-memory writer: the same text.
    let mut text = Vec::new();
    io::g2o::write_with_noise(&mut text, &q, &q.initial, report.lab_noise.as_ref()).unwrap();
    assert_eq!(
        String::from_utf8(text).unwrap(),
        std::fs::read_to_string(&path).unwrap()
    );
}

#[test]
fn toro_round_trip_is_bit_exact() {
    let mut p = every_kind();
    p.factors.retain(|f| matches!(f, Factor::Between(_)));
    p.initial.landmarks.clear();
    p.initial.biases.clear();
    p.bias_names.clear();
    p.landmark_ids.clear();
    p.fixed = vec![false; 3];
    p.truth = None;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("every_kind.graph");
    io::write_path(&path, &p, &p.initial).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    // TORO's information order: I11 I12 I22 I33 I13 I23.
    assert!(
        text.contains("EDGE2 3 10 1.1 -0.3 2.9 3.3333333333333335 0.1 2 7 -0.2 0.05\n"),
        "{text}"
    );
    let q = io::read_path(&path, Format::Auto, &STRICT).unwrap();
    common::assert_same_problem(&p, &q);
    // TORO cannot hold landmarks or other factor kinds.
    let e = io::toro::write(Vec::new(), &every_kind(), &every_kind().initial).unwrap_err();
    assert!(e.to_string().contains("landmarks"), "{e}");
}

#[test]
fn writer_renumbers_colliding_ids() {
    let mut p = every_kind();
    p.landmark_ids = vec![3, 4]; // 3 is also a pose id
    let mut out = Vec::new();
    io::g2o::write(&mut out, &p, &p.initial).unwrap();
    let text = String::from_utf8(out).unwrap();
    assert!(text.starts_with("VERTEX_SE2 0 "), "{text}");
    assert!(
        text.contains("\nVERTEX_XY 3 ") && text.contains("\nVERTEX_XY 4 "),
        "{text}"
    );
    let q = io::g2o::parse_str(&text, Path::new("x.g2o"), &STRICT)
        .unwrap()
        .0;
    assert_eq!(q.pose_ids, vec![0, 1, 2]);
    assert_eq!(format!("{:?}", q.factors), format!("{:?}", p.factors));
}

// ---------------------------------------------------------------------------------------------------------
// (c) the reference data sets

fn rel_diff(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Reads a data set and checks its counts and initial χ² against the reference figures.
fn check_dataset(
    rel: &str,
    counts: Option<(usize, usize, usize)>,
    chi2: f64,
) -> Option<(Problem, ReadReport)> {
    let path = common::dataset(rel)?;
    let (p, report) =
        io::read_path_with_report(&path, Format::Auto, &STRICT).unwrap_or_else(|e| panic!("{e}"));
    if let Some((n, m, f)) = counts {
        assert_eq!(
            (p.num_poses(), p.num_landmarks(), p.factors.len()),
            (n, m, f),
            "{rel}: counts"
        );
    }
    let c = p.chi2(&p.initial);
    println!(
        "{rel}: {} poses, {} landmarks, {} factors, initial chi2 {c}",
        p.num_poses(),
        p.num_landmarks(),
        p.factors.len()
    );
    assert!(
        rel_diff(c, chi2) <= 1e-4,
        "{rel}: initial chi2 {c}, reference {chi2}"
    );
    p.validate().unwrap();
    Some((p, report))
}

#[test]
fn simulation_pose_landmark() {
    if let Some((p, _)) = check_dataset(
        "g2o/simulation-pose-landmark.g2o",
        Some((41, 36, 297)),
        3030.31,
    ) {
        assert_eq!(p.name, "simulation-pose-landmark");
        let counts = p.factor_counts();
        assert_eq!(
            counts,
            vec![(FactorKind::Between, 40), (FactorKind::Point, 257)]
        );
    }
}

#[test]
fn simulation_pose_pose() {
    check_dataset(
        "g2o/simulation-pose-pose.g2o",
        Some((400, 0, 1773)),
        138862238.0,
    );
}

#[test]
fn dlr() {
    check_dataset("g2o/dlr.g2o", Some((3297, 576, 17605)), 369655329.0);
}

#[test]
fn intel() {
    check_dataset("g2o/intel.g2o", Some((1728, 0, 4830)), 1795139.0);
}

#[test]
fn m3500() {
    check_dataset("g2o/M3500.g2o", Some((3500, 0, 5453)), 2566668.0);
}

#[test]
fn toro_w100_ignores_equiv_as_g2o_does() {
    if let Some((p, report)) = check_dataset("toro/w100.graph", Some((100, 0, 300)), 76.953) {
        assert_eq!(report.ignored_equiv, 40);
        assert_eq!(report.format, Format::Toro);
        assert!(report.warnings()[0].contains("ignored 40 EQUIV lines"));
        assert_eq!(p.name, "w100");
    }
}

#[test]
fn toro_example_br_lines() {
    let Some(path) = common::dataset("toro/example.graph") else {
        return;
    };
    // Auto-detection reads it as GTSAM's (tests/real_data.rs checks that); as TORO the BR lines are refused.
    assert_eq!(io::detect_format(&path).unwrap(), Format::Gtsam);
    let e = io::read_path(&path, Format::Toro, &STRICT).unwrap_err();
    assert_eq!((e.line, e.field.as_str()), (190, "tag"));
    assert!(e.message.contains("GTSAM's bearing-range extension"), "{e}");
    let (p, report) = io::read_path_with_report(&path, Format::Toro, &SKIP).unwrap();
    assert_eq!(
        (p.num_poses(), p.num_landmarks(), p.factors.len()),
        (95, 0, 94)
    );
    assert_eq!(report.skipped_lines(), 422);
    assert_eq!(report.skipped[0].tag, "BR");
}

// ---------------------------------------------------------------------------------------------------------
// (d) files without vertex lines

/// Copies a data set without its vertex lines into a temporary file and reads it.
fn read_stripped(rel: &str) -> Option<(Problem, Problem, ReadReport)> {
    let path = common::dataset(rel)?;
    let full = io::read_path(&path, Format::Auto, &STRICT).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let stripped: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("VERTEX"))
        .flat_map(|l| [l, "\n"])
        .collect();
    assert!(!stripped.contains("VERTEX"));
    let dir = tempfile::tempdir().unwrap();
    let out: PathBuf = dir.path().join(path.file_name().unwrap());
    std::fs::write(&out, stripped).unwrap();
    let (p, report) =
        io::read_path_with_report(&out, Format::Auto, &STRICT).unwrap_or_else(|e| panic!("{e}"));
    Some((full, p, report))
}

fn assert_all_finite(p: &Problem) {
    for (i, x) in p.initial.poses.iter().enumerate() {
        assert!(x.is_finite(), "pose {i}: {x:?}");
    }
    for (j, l) in p.initial.landmarks.iter().enumerate() {
        assert!(l.is_finite(), "landmark {j}: {l:?}");
    }
    assert!(p.chi2(&p.initial).is_finite());
}

#[test]
fn m3500_without_vertices() {
    let Some((full, p, report)) = read_stripped("g2o/M3500.g2o") else {
        return;
    };
    assert!(report.implied_vertices);
    assert_eq!(p.pose_ids, full.pose_ids);
    assert_eq!(p.factors.len(), full.factors.len());
    assert_all_finite(&p);
    // The root is the identity and its first odometry edge is reproduced exactly.
    assert_eq!(p.initial.poses[0], Pose2::identity());
    assert!(p.factors[0].chi2(&p.initial) < 1e-20);
}

#[test]
fn simulation_pose_landmark_without_vertices() {
    let Some((full, p, report)) = read_stripped("g2o/simulation-pose-landmark.g2o") else {
        return;
    };
    assert!(report.implied_vertices);
    assert_eq!(
        (p.pose_ids.clone(), p.landmark_ids.clone()),
        (full.pose_ids.clone(), full.landmark_ids.clone())
    );
    assert_eq!(p.factors, full.factors);
    assert_all_finite(&p);
}

#[test]
fn lines_are_capped_and_quoted_fields_clipped() {
    // A line over 1 MiB is an error naming it, whatever follows.
    let long = format!("{V01}VERTEX_SE2 2 {} 0 0\n", "1".repeat(2 << 20));
    g2o_error(&long, 3, "", "longer than 1 MiB");
    // A 100 kB token is quoted by its first 80 characters only.
    let token = "x".repeat(100_000);
    let e = g2o_error(
        &format!("{V01}VERTEX_SE2 2 {token} 0 0\n"),
        3,
        "x",
        "is not a number",
    );
    assert!(e.to_string().len() < 300, "{} bytes", e.to_string().len());
    assert!(
        e.message
            .contains(&format!("{}… (100000 bytes)", "x".repeat(80))),
        "{e}"
    );
    let e = g2o_error(&format!("{token}\n"), 1, "tag", "unknown tag");
    assert!(e.message.len() < 2000, "{} bytes", e.message.len());
}

#[test]
fn dev_zero_is_refused_at_its_first_line() {
    let zero = Path::new("/dev/zero");
    if !zero.exists() {
        return;
    }
    let t = std::time::Instant::now();
    let e = io::read_path(zero, Format::Auto, &STRICT).unwrap_err();
    assert_eq!(e.line, 1, "{e}");
    assert!(e.message.contains("1 MiB"), "{e}");
    assert!(t.elapsed().as_secs_f64() < 5.0, "{:?}", t.elapsed());
}

#[test]
fn cr_only_line_endings_break_lines() {
    let lf = format!("{V01}EDGE_SE2 0 1 1.5 0 0.1 {INFO6}\n");
    let (a, _) = read_text("lf.g2o", &lf, &STRICT).unwrap();
    for ending in ["\r", "\r\n"] {
        let (b, _) = read_text("cr.g2o", &lf.replace('\n', ending), &STRICT).unwrap();
        assert_eq!((b.num_poses(), b.factors.len()), (2, 1));
        assert_eq!(a.chi2(&a.initial), b.chi2(&b.initial));
        assert_eq!(b.origin.factors[0].line, 3, "{ending:?}");
    }
    // An error after CR-only lines names the right line.
    g2o_error(
        &format!("{V01}VERTEX_SE2 2 nan 0 0\n").replace('\n', "\r"),
        3,
        "x",
        "finite",
    );
}

#[test]
fn magnitudes_beyond_the_physical_bounds_are_errors() {
    g2o_error(
        "VERTEX_SE2 0 1e160 0 0\n",
        1,
        "x",
        "beyond the physical bound",
    );
    g2o_error(
        &format!("{V01}EDGE_SE2 0 1 1e308 0 0 {INFO6}\n"),
        3,
        "dx",
        "beyond",
    );
    g2o_error(
        &format!("{V01}EDGE_SE2 0 1 1 0 0 1e200 0 0 1 0 1\n"),
        3,
        "I11",
        "beyond",
    );
    expect_error(
        "t.graph",
        "VERTEX2 0 0 0 0\nVERTEX2 1 2e9 0 0\n",
        &STRICT,
        2,
        "x",
        "beyond",
    );
    // A GTSAM covariance whose inverse is beyond the information bound.
    let tiny = "ODOMETRY 0 1 1 0 0 1e-13 0 0 1e-4 0 1e-4\n";
    let e = expect_error(
        "v.txt",
        tiny,
        &STRICT,
        1,
        "covariance",
        "beyond the physical bound",
    );
    assert!(e.message.contains("1e13"), "{e}");
    // The bounds themselves are accepted.
    read_text("ok.g2o", "VERTEX_SE2 0 1e9 -1e9 0\n", &STRICT).unwrap();
}

#[test]
fn factors_keep_their_file_and_line() {
    let text = format!(
        "# c\n{V01}\nEDGE_SE2 0 1 1 0 0 {INFO6}\nVERTEX_XY 5 1 1\nEDGE_SE2_XY 1 5 0 1 1 0 1\n"
    );
    let (p, _) = read_text("src.g2o", &text, &STRICT).unwrap();
    let lines: Vec<u32> = p.origin.factors.iter().map(|s| s.line).collect();
    assert_eq!(lines, [5, 7]);
    assert_eq!(
        p.origin.poses.iter().map(|s| s.line).collect::<Vec<_>>(),
        [2, 3]
    );
    let d = p.describe_factor(1);
    assert!(
        d.starts_with("factor 1 (point: pose 1 (id 1) → landmark 0 (id 5), ")
            && d.ends_with("src.g2o:7)"),
        "{d}"
    );
    // Separate id spaces (GTSAM): landmark 0 and pose 0 are different variables, each with its line.
    let (g, _) = read_text(
        "g.txt",
        "ODOMETRY 0 1 1 0 0 0.01 0 0 0.01 0 0.01\nBR 1 0 0.5 3 0.03 0.1\n",
        &STRICT,
    )
    .unwrap();
    assert_eq!((g.num_poses(), g.num_landmarks()), (2, 1));
    assert!(
        g.describe_factor(1).ends_with("g.txt:2)"),
        "{}",
        g.describe_factor(1)
    );
    // A variable that cannot be initialised is cited at the line that first names it.
    let text = format!(
        "EDGE_SE2 0 1 1 0 0 {INFO6}\nEDGE_SE2_XY 1 9 1 0 1 0 1\nEDGE_BEARING_SE2_XY 0 8 0.1 1\n"
    );
    let e = g2o_error(&text, 3, "landmark", "cannot initialise landmark 0 (id 8)");
    assert!(e.message.contains("1 bearing(s)"), "{e}");
}

#[test]
fn a_multi_file_set_cites_file_and_row() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("sensor_data.dat"),
        "ODOMETRY 0.1 1 0\nSENSOR 1 2 0.1\nODOMETRY 0 1 0\nSENSOR 2 3 -0.2\nSENSOR 1 1 0.5\n",
    )
    .unwrap();
    std::fs::write(dir.path().join("world.dat"), "1 3 0\n2 4 1\n").unwrap();
    let p = io::read_path(dir.path(), Format::Auto, &STRICT).unwrap();
    assert_eq!(
        (p.num_poses(), p.num_landmarks(), p.factors.len()),
        (3, 2, 5)
    );
    let d: Vec<String> = (0..5).map(|k| p.describe_factor(k)).collect();
    assert!(
        d[1].contains("between") && d[1].ends_with("sensor_data.dat:3)"),
        "{d:?}"
    );
    assert!(
        d[3].contains("range-bearing") && d[3].ends_with("sensor_data.dat:4)"),
        "{d:?}"
    );
    let truth = p.truth.as_ref().unwrap();
    assert_eq!(
        truth.landmarks,
        [Some(Point2::new(3.0, 0.0)), Some(Point2::new(4.0, 1.0))]
    );
    assert_eq!(p.origin.files.len(), 2);
}

#[test]
fn per_factor_memory_stays_small() {
    // What a pose-graph edge costs while read: the factor, where it came from, and (per pose) a slot in the
    // builder; docs/FORMAT.md states the measured bytes per factor. The largest kind (a relative pose, which
    // keeps its measurement's sine and cosine) sets the size; the information is stored as its upper
    // triangle (48 bytes).
    assert_eq!(std::mem::size_of::<graphslam::factors::Information>(), 56);
    assert_eq!(std::mem::size_of::<Factor>(), 120);
    assert_eq!(std::mem::size_of::<graphslam::graph::Source>(), 8);
}

/// `--noise-format`: GTSAM's `w20000.txt` edges (`3.16228 0 0 3.16228 0 5`) are refused in TORO's order (not
/// positive definite), read under `auto` as GTSAM reads them (a row-by-row covariance: information
/// `diag(1/3.16228, 1/3.16228, 1/5)`), each explicit layout puts the numbers where it says, and a line that
/// fits neither of GTSAM's patterns is an error under `auto` that names the rule, with its line.
#[test]
fn noise_formats_read_edge2_as_gtsam_does() {
    use graphslam::factors::Factor;
    use graphslam::io::noise_format::NoiseFormat;
    let text = "EDGE2 0 1 1 0 0 3.16228 0 0 3.16228 0 5\nEDGE2 1 2 1 0 0 3.16228 0 0 3.16228 0 5\n";
    expect_error("w.graph", text, &STRICT, 1, "information", "TORO's order");
    let info = |format: NoiseFormat, text: &str| {
        let opts = ReadOptions {
            noise_format: Some(format),
            ..ReadOptions::DEFAULT
        };
        let (p, _) = read_text("w.graph", text, &opts).unwrap();
        match &p.factors[0] {
            Factor::Between(b) => b.information.m(),
            f => panic!("{f:?}"),
        }
    };
    let m = info(NoiseFormat::Auto, text);
    let want = [1.0 / 3.16228, 1.0 / 3.16228, 1.0 / 5.0];
    for k in 0..3 {
        assert!((m[k][k] - want[k]).abs() < 1e-12, "{m:?}");
    }
    assert_eq!(info(NoiseFormat::Cov, text), m);
    // The four layouts of one asymmetric set of numbers: (row, column) of v₂ and v₅.
    let v = "EDGE2 0 1 1 0 0 4 0.1 5 6 0.2 0.3\n";
    let toro = info(NoiseFormat::Toro, v);
    assert_eq!(
        (toro[0][0], toro[1][1], toro[2][2], toro[0][1], toro[0][2]),
        (4.0, 5.0, 6.0, 0.1, 0.2)
    );
    let g2o = info(NoiseFormat::G2o, "EDGE2 0 1 1 0 0 4 0.1 0.2 5 0.3 6\n");
    assert_eq!(g2o, toro);
    let graph = info(NoiseFormat::Graph, v);
    let cov = info(NoiseFormat::Cov, "EDGE2 0 1 1 0 0 4 0.1 0.2 5 0.3 6\n");
    for r in 0..3 {
        for c in 0..3 {
            assert!((graph[r][c] - cov[r][c]).abs() < 1e-12);
        }
    }
    // A graph-pattern line reads as a TORO-order covariance under auto: diag(1/4, 1/5, 1/6).
    let auto = info(NoiseFormat::Auto, "EDGE2 0 1 1 0 0 4 0 5 6 0 0\n");
    assert!((auto[0][0] - 0.25).abs() < 1e-12 && (auto[2][2] - 1.0 / 6.0).abs() < 1e-12);
    let opts = ReadOptions {
        noise_format: Some(NoiseFormat::Auto),
        ..ReadOptions::DEFAULT
    };
    let ambiguous = "EDGE2 0 1 1 0 0 3.16228 0 0 3.16228 0 5\nEDGE2 1 2 1 0 0 1 0.1 1 1 0 0\n";
    expect_error(
        "w.graph",
        ambiguous,
        &opts,
        2,
        "information",
        "GTSAM's rule",
    );
}
