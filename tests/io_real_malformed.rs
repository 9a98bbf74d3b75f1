//! Malformed input for the GTSAM, Plaza, UTIAS and Freiburg readers: every error names the file, the line and
//! the field, and nothing panics. Each test builds a small valid set, checks it reads, then breaks one thing.

use std::path::{Path, PathBuf};

use graphslam::io::{self, Format, RangeBias, ReadError, ReadOptions};
use graphslam::{Point2, Pose2, Problem};

/// Files written into a fresh temporary folder.
struct Set {
    dir: tempfile::TempDir,
}

impl Set {
    fn new(files: &[(&str, &str)]) -> Self {
        let dir = tempfile::tempdir().unwrap();
        for (name, text) in files {
            std::fs::write(dir.path().join(name), text).unwrap();
        }
        Set { dir }
    }
    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
    fn root(&self) -> &Path {
        self.dir.path()
    }
}

fn read(path: &Path, format: Format) -> Result<Problem, ReadError> {
    io::read_path(path, format, &ReadOptions::default())
}

/// Asserts `r` failed on `file` at `line`, field `field`, with `phrase` in its message.
fn expect(r: Result<Problem, ReadError>, file: &Path, line: usize, field: &str, phrase: &str) {
    let e = match r {
        Ok(_) => panic!("expected an error ({phrase}) in {}", file.display()),
        Err(e) => e,
    };
    assert_eq!(e.file, file, "{e}");
    assert_eq!((e.line, e.field.as_str()), (line, field), "{e}");
    assert!(e.message.contains(phrase), "'{phrase}' not in: {e}");
    // The display names all three.
    let shown = e.to_string();
    assert!(shown.contains(&file.display().to_string()), "{shown}");
    if line > 0 {
        assert!(shown.contains(&format!(":{line}")), "{shown}");
    }
    if !field.is_empty() {
        assert!(shown.contains(&format!("'{field}'")), "{shown}");
    }
}

// ---------------------------------------------------------------------------------------------------------
// GTSAM

const GTSAM_OK: &str = "ODOMETRY 0 1 1 0 0 0.01 0 0 0.01 0 0.001\n\
                        ODOMETRY 1 2 1 0 0.1 0.01 0 0 0.01 0 0.001\n\
                        LANDMARK 1 0 2 1 0.4 0 0.4\n\
                        BR 2 7 0.5 3 0.03 0.1\n";

fn gtsam_case(text: &str) -> (Set, PathBuf) {
    let set = Set::new(&[("case.txt", text)]);
    let p = set.path("case.txt");
    (set, p)
}

#[test]
fn gtsam_valid_file_reads_with_separate_key_spaces() {
    let (_s, path) = gtsam_case(GTSAM_OK);
    let p = read(&path, Format::Auto).unwrap();
    // Landmark 0 is not pose 0.
    assert_eq!(p.pose_ids, [0, 1, 2]);
    assert_eq!(p.landmark_ids, [0, 7]);
    assert_eq!(p.initial.poses[1], Pose2::new(1.0, 0.0, 0.0));
    // Landmarks from their first sighting: LANDMARK's point in pose 1's frame; BR's bearing 0.5 at 3 m.
    assert_eq!(p.initial.landmarks[0], Point2::new(3.0, 1.0));
    let x2 = p.initial.poses[2];
    let want = x2.transform_point(&Point2::new(3.0 * 0.5f64.cos(), 3.0 * 0.5f64.sin()));
    assert!(p.initial.landmarks[1].sub(&want).norm() < 1e-12);
    // Information = covariance⁻¹; BR's residual is [range, bearing].
    let m = p.factors[0].information().m();
    assert!((m[0][0] - 100.0).abs() < 1e-9 && (m[2][2] - 1000.0).abs() < 1e-9);
    let m = p.factors[3].information().m();
    assert!((m[0][0] - 100.0).abs() < 1e-9 && (m[1][1] - 1.0 / 0.0009).abs() < 1e-6);
}

#[test]
fn gtsam_errors_name_line_and_field() {
    let cases: &[(&str, usize, &str, &str)] = &[
        (
            "ODOMETRY 0 1 1 0 0 0.01 0 0 0.01 0\n",
            1,
            "C33",
            "truncated",
        ),
        (
            "ODOMETRY 0 1 1 0 0 0.01 0 0 0.01 0 0.001 9\n",
            1,
            "extra",
            "extra field",
        ),
        (
            "ODOMETRY 0 1 x 0 0 0.01 0 0 0.01 0 0.001\n",
            1,
            "dx",
            "not a number",
        ),
        (
            "ODOMETRY 0 1.5 1 0 0 0.01 0 0 0.01 0 0.001\n",
            1,
            "j",
            "integer",
        ),
        (
            "ODOMETRY 0 1 1 0 NaN 0.01 0 0 0.01 0 0.001\n",
            1,
            "dtheta",
            "finite",
        ),
        (
            "ODOMETRY 0 1 1 0 0 -0.01 0 0 0.01 0 0.001\n",
            1,
            "covariance",
            "covariance is not symmetric positive definite",
        ),
        (
            "ODOMETRY 3 3 1 0 0 0.01 0 0 0.01 0 0.001\n",
            1,
            "j",
            "itself",
        ),
        (
            "# header\nODOMETRY 0 1 1 0 0 0.01 0 0 0.01 0 0.001\nLANDMARK 1 0 inf 1 0.4 0 0.4\n",
            3,
            "x",
            "finite",
        ),
        (
            "ODOMETRY 0 1 1 0 0 0.01 0 0 0.01 0 0.001\nLANDMARK 1 0 2 1 0.4 0.5 0.4\n",
            2,
            "covariance",
            "Cxx Cxy Cyy",
        ),
        (
            "ODOMETRY 0 1 1 0 0 0.01 0 0 0.01 0 0.001\nBR 1 7 0.5 3 0 0.1\n",
            2,
            "sigma_bearing",
            "not positive",
        ),
        (
            "ODOMETRY 0 1 1 0 0 0.01 0 0 0.01 0 0.001\nBR 1 7 0.5 -3 0.03 0.1\n",
            2,
            "range",
            "negative",
        ),
        // Pose 9 is named by a sighting only: nothing places it.
        (
            "ODOMETRY 0 1 1 0 0 0.01 0 0 0.01 0 0.001\nBR 9 7 0.5 3 0.03 0.1\n",
            2,
            "pose",
            "pose 9 has no VERTEX2 line",
        ),
        (
            "VERTEX2 0 0 0 0\nVERTEX2 0 1 0 0\nBR 0 7 0.5 3 0.03 0.1\n",
            2,
            "id",
            "duplicate pose id 0",
        ),
        (
            "ODOMETRY 0 1 1 0 0 0.01 0 0 0.01 0 0.001\nPOINT 1 2 3\n",
            2,
            "tag",
            "unknown tag 'POINT'",
        ),
    ];
    for (text, line, field, phrase) in cases {
        let (_s, path) = gtsam_case(text);
        expect(read(&path, Format::Gtsam), &path, *line, field, phrase);
    }
    // An unknown tag can be skipped.
    let (_s, path) = gtsam_case("ODOMETRY 0 1 1 0 0 0.01 0 0 0.01 0 0.001\nPOINT 1 2 3\n");
    let opts = ReadOptions {
        skip_unknown: true,
        ..ReadOptions::default()
    };
    let (p, report) = io::read_path_with_report(&path, Format::Gtsam, &opts).unwrap();
    assert_eq!((p.num_poses(), report.skipped_lines()), (2, 1));
}

#[test]
fn gtsam_empty_files() {
    for text in ["", "# only a comment\n\n"] {
        let (_s, path) = gtsam_case(text);
        expect(read(&path, Format::Gtsam), &path, 0, "", "empty");
        expect(read(&path, Format::Auto), &path, 0, "", "empty");
    }
}

#[test]
fn detection_by_content() {
    let odo3 = "ODOMETRY 0.1 1 0\nSENSOR 1 2 0.1\n";
    let set = Set::new(&[
        ("a.txt", GTSAM_OK),
        ("b.txt", odo3),
        (
            "c.graph",
            "VERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\nEDGE2 0 1 1 0 0 1 0 1 1 0 0\n",
        ),
        ("d.graph", "VERTEX2 0 0 0 0\nBR 0 7 0.5 3 0.03 0.1\n"),
        ("e.txt", "BR 0 7 0.5 3 0.03 0.1\n"),
        ("f.txt", "12 13 14\n"),
    ]);
    let f = |n: &str| io::detect_format(&set.path(n));
    assert_eq!(f("a.txt").unwrap(), Format::Gtsam);
    assert_eq!(f("b.txt").unwrap(), Format::Freiburg);
    assert_eq!(f("c.graph").unwrap(), Format::Toro);
    assert_eq!(f("d.graph").unwrap(), Format::Gtsam);
    assert_eq!(f("e.txt").unwrap(), Format::Gtsam);
    let e = f("f.txt").unwrap_err();
    assert_eq!((e.line, e.field.as_str()), (1, "tag"), "{e}");
    assert!(e.message.contains("--format"), "{e}");
    // A folder of nothing known.
    let e = io::detect_format(set.root()).unwrap_err();
    assert!(e.message.contains("not a data set"), "{e}");
    // Parse names.
    for name in ["gtsam", "plaza", "utias", "freiburg"] {
        assert_eq!(Format::parse(name).unwrap().name(), name);
    }
    assert_eq!(RangeBias::parse("per-beacon"), Some(RangeBias::PerBeacon));
    assert_eq!(RangeBias::parse("x"), None);
}

// ---------------------------------------------------------------------------------------------------------
// Plaza

const DR: &str = "10.0 0 0\r\n10.2 1 0\r\n10.4 1 0.5\r\n10.6 1 0\r\n10.8 1 0.5\r\n11.0 1 0\r\n";
const TD: &str = "10.21 2 5 5.1\n10.41 2.0000e+000 5.0000e+000 4.4\n10.62 2 5 3.8\n10.79 2 5 3.9\n\
                  10.2 2 6 7.0\n10.6 2 6 6.1\n10.99 2 6 5.2\n";
const GT: &str = "time,x,y,theta\n9.8,0,0,0\n10.0,0,0,0\n10.2,1,0,0\n10.4,2,0,0.5\n10.6,2.9,0.5,0.5\n\
                  10.8,3.7,1.0,1.0\n11.0,4.3,1.8,1.0\n";
const TL: &str = "id,x,y\n5,4,-3\n6,-2,5\n";

/// Found by the fuzzer (plaza target): a beacon id of i64::MAX overflowed the next calibration id.
#[test]
fn plaza_beacon_id_at_the_top_of_i64_is_an_error_not_an_overflow() {
    let td = "10.21 2 9223372036854775807 5.1\n10.41 2 5 4.4\n10.62 2 5 3.8\n";
    // Without a TL file (as in the fuzzer's input), so the id is not refused as unlisted first.
    let set = Set::new(&[("P_DR.txt", DR), ("P_TD.txt", td), ("P_GT.csv", GT)]);
    let opts = ReadOptions {
        range_bias: RangeBias::PerBeacon,
        estimate_range_scale: true,
        ..ReadOptions::default()
    };
    let e = io::read_path(set.root(), Format::Plaza, &opts).unwrap_err();
    assert_eq!((e.line, e.field.as_str()), (1, "beacon_id"), "{e}");
    assert!(
        e.file.ends_with("P_TD.txt") && e.message.contains("too large"),
        "{e}"
    );
}

fn plaza(files: &[(&str, &str)]) -> Set {
    let mut all = vec![
        ("P_DR.txt", DR),
        ("P_TD.txt", TD),
        ("P_GT.csv", GT),
        ("P_TL.csv", TL),
    ];
    for (n, t) in files {
        match all.iter_mut().find(|(m, _)| m == n) {
            Some(f) => f.1 = t,
            None => all.push((n, t)),
        }
    }
    Set::new(&all)
}

#[test]
fn plaza_small_set_reads() {
    let set = plaza(&[]);
    let opts = ReadOptions {
        range_bias: RangeBias::Shared,
        ..ReadOptions::default()
    };
    let (p, report) = io::read_path_with_report(set.root(), Format::Auto, &opts).unwrap();
    assert_eq!(report.format, Format::Plaza);
    assert_eq!(p.name, "P");
    assert_eq!((p.num_poses(), p.num_landmarks()), (7, 2));
    assert_eq!(p.initial.biases, [0.0]);
    // The start is GT's first row; pose 1 is one metre along the heading.
    assert_eq!(p.initial.poses[0], Pose2::identity());
    assert_eq!(p.initial.poses[2], Pose2::new(1.0, 0.0, 0.0));
    let t = p.truth.unwrap();
    assert_eq!(t.poses[1], Some(Pose2::identity()));
    assert_eq!(
        t.landmarks,
        [Some(Point2::new(4.0, -3.0)), Some(Point2::new(-2.0, 5.0))]
    );
    // The range at 10.21 s is on pose 2 (time 10.2), the one at 10.62 s on pose 4 (10.6).
    let poses: Vec<usize> = p
        .factors
        .iter()
        .filter_map(|f| match f {
            graphslam::factors::Factor::Range(r) => Some(r.pose),
            _ => None,
        })
        .collect();
    assert_eq!(poses, [2, 3, 4, 5, 2, 4, 6]);
}

#[test]
fn plaza_errors_name_file_line_and_field() {
    let cases: &[(&str, &str, usize, &str, &str)] = &[
        (
            "P_DR.txt",
            "10.0 0 0\n10.2 1\n",
            2,
            "heading_change",
            "truncated",
        ),
        (
            "P_DR.txt",
            "10.0 0 0\n10.2 1 0 4\n",
            2,
            "extra",
            "extra field",
        ),
        (
            "P_DR.txt",
            "10.0 0 0\n10.2 one 0\n",
            2,
            "distance",
            "not a number",
        ),
        (
            "P_DR.txt",
            "10.0 0 0\n10.2 NaN 0\n",
            2,
            "distance",
            "finite",
        ),
        ("P_DR.txt", "10.0 0 0\n9.2 1 0\n", 2, "time", "time order"),
        ("P_TD.txt", "10.21 2 5 abc\n", 1, "range", "not a number"),
        ("P_TD.txt", "10.21 2 5 -1\n", 1, "range", "negative"),
        ("P_TD.txt", "10.21 2 5.5 3\n", 1, "beacon_id", "integer"),
        (
            "P_TD.txt",
            "10.21 2 5 3\n10.4 2 9 3\n",
            2,
            "beacon_id",
            "beacon 9 is not listed in P_TL.csv",
        ),
        (
            "P_GT.csv",
            "time,x,y,theta\n9.8,0,nan,0\n",
            2,
            "y",
            "finite",
        ),
        (
            "P_GT.csv",
            "t,x,y\n9.8,0,0\n",
            1,
            "header",
            "expected the header 'time,x,y,theta'",
        ),
        (
            "P_GT.csv",
            "time,x,y,theta\n9.8,0,0\n",
            2,
            "theta",
            "truncated",
        ),
        (
            "P_TL.csv",
            "id,x,y\n5,4,-3\n5,1,1\n",
            3,
            "id",
            "listed twice",
        ),
        ("P_DR.txt", "# nothing\n", 0, "", "empty"),
        ("P_TD.txt", "\n", 0, "", "empty"),
        ("P_GT.csv", "", 0, "", "empty"),
    ];
    for (name, text, line, field, phrase) in cases {
        let set = plaza(&[(name, text)]);
        let path = set.path(name);
        // Read through the folder, and through the DR file.
        expect(read(set.root(), Format::Plaza), &path, *line, field, phrase);
        expect(
            read(&set.path("P_DR.txt"), Format::Auto),
            &path,
            *line,
            field,
            phrase,
        );
    }
}

#[test]
fn plaza_companion_files() {
    // TD is required.
    let set = Set::new(&[("P_DR.txt", DR), ("P_GT.csv", GT)]);
    expect(
        read(set.root(), Format::Plaza),
        &set.path("P_TD.txt"),
        0,
        "",
        "missing",
    );
    // GT and TL are optional: noted, no truth.
    let set = Set::new(&[("P_DR.txt", DR), ("P_TD.txt", TD)]);
    let (p, report) =
        io::read_path_with_report(&set.path("P_DR.txt"), Format::Auto, &ReadOptions::default())
            .unwrap();
    assert!(p.truth.is_none());
    assert_eq!(report.notes.len(), 2, "{:?}", report.notes);
    assert!(report.warnings().iter().any(|w| w.contains("P_GT.csv")));
    // Two sets in one folder: name one.
    let set = Set::new(&[("P_DR.txt", DR), ("Q_DR.txt", DR), ("P_TD.txt", TD)]);
    let e = read(set.root(), Format::Plaza).unwrap_err();
    assert!(
        e.message.contains("several") && e.message.contains("Q_DR.txt"),
        "{e}"
    );
    assert!(read(&set.path("P_DR.txt"), Format::Auto).is_ok());
    // Not a Plaza name.
    let set = Set::new(&[("odometry.txt", DR)]);
    expect(
        read(&set.path("odometry.txt"), Format::Plaza),
        &set.path("odometry.txt"),
        0,
        "",
        "PREFIX_DR.txt",
    );
    // A bad scale.
    let set = plaza(&[]);
    let opts = ReadOptions {
        range_scale: Some(0.0),
        ..ReadOptions::default()
    };
    let e = io::read_path(set.root(), Format::Plaza, &opts).unwrap_err();
    assert!(e.message.contains("range scale"), "{e}");
}

// ---------------------------------------------------------------------------------------------------------
// UTIAS

const ODO: &str = "time,forward_velocity,angular_velocity\n100.0,0.0,0.0\n100.5,1.0,0.0\n101.5,0.0,0.5\n\
                   102.5,1.0,0.0\n104.0,0.0,0.0\n";
const MEAS: &str = "time,subject_nb,range,bearing\n100.7,72,2.0,0.3\n101.0,72,1.9,0.4\n101.0,9,3.0,-0.2\n\
                    101.2,5,1.0,0.0\n102.0,9,2.5,-0.5\n103.0,72,2.2,1.0\n103.5,9,1.0,-1.0\n";
const BAR: &str = "subject_nb,barcode_nb\n1,5\n8,72\n9,9\n";
const VICON: &str = "time,x,y,orientation\n99.5,0,0,0\n100.1,0,0,0\n101.0,0.5,0,0\n102.0,1.0,0,0.25\n\
                     103.0,1.5,0.3,0.4\n103.6,1.8,0.5,0.5\n105.0,2.0,1.0,0.5\n";
const LMS: &str = "subject_nb,x,y,x_std_dev,y_std_dev\n8,3,1,0.001,0.001\n9,1,-3,0.001,0.001\n";

fn utias(replace: &[(&str, &str)], drop: &[&str]) -> Set {
    let mut files = vec![
        ("Odometry.csv", ODO),
        ("Measurement.csv", MEAS),
        ("Barcodes.csv", BAR),
        ("Groundtruth.csv", VICON),
        ("Landmark_Groundtruth.csv", LMS),
    ];
    for (n, t) in replace {
        if let Some(f) = files.iter_mut().find(|(m, _)| m == n) {
            f.1 = t;
        }
    }
    files.retain(|(n, _)| !drop.contains(n));
    Set::new(&files)
}

#[test]
fn utias_small_set_reads() {
    let set = utias(&[], &[]);
    let (p, report) =
        io::read_path_with_report(set.root(), Format::Auto, &ReadOptions::default()).unwrap();
    assert_eq!(report.format, Format::Utias);
    assert_eq!(report.notes.len(), 1, "{:?}", report.notes);
    // Poses: the start (100.0, the first command), the landmark sightings at 100.7, 101.0 (two sightings),
    // 102.0, 103.0 and 103.5 (not the robot sighting at 101.2), and the end of the odometry at 104.0.
    assert_eq!(p.num_poses(), 7);
    assert_eq!(p.landmark_ids, [8, 9]);
    // Standing still until 100.5, then 0.2 s at 1 m/s.
    let x1 = p.initial.poses[1];
    assert!((x1.x - 0.2).abs() < 1e-12 && x1.y.abs() < 1e-12, "{x1:?}");
    let t = p.truth.unwrap();
    assert!(t.poses.iter().take(6).all(Option::is_some));
    // At 104.0 the Vicon samples around it are 1.4 s apart: no truth.
    assert_eq!(t.poses[6], None);
    assert_eq!(
        t.landmarks,
        [Some(Point2::new(3.0, 1.0)), Some(Point2::new(1.0, -3.0))]
    );
}

#[test]
fn utias_errors_name_file_line_and_field() {
    let cases: &[(&str, &str, usize, &str, &str)] = &[
        // A velocity of -1e308 integrates to a non-finite pose: refused at its row, by the physical bound.
        (
            "Odometry.csv",
            "time,forward_velocity,angular_velocity\n100.0,0.0,0.0\n100.5,-1e308,0.0\n101.5,0.0,0.5\n",
            3,
            "forward_velocity",
            "physical bound",
        ),
        (
            "Measurement.csv",
            "time,subject_nb,range,bearing\n100.7,72,2e9,0.3\n",
            2,
            "range",
            "physical bound",
        ),
        (
            "Odometry.csv",
            "time,forward_velocity,angular_velocity\n100.0,0.0\n",
            2,
            "angular_velocity",
            "truncated",
        ),
        (
            "Odometry.csv",
            "time,forward_velocity,angular_velocity\n100.0,0.0,0,1\n",
            2,
            "extra",
            "extra field",
        ),
        (
            "Odometry.csv",
            "time,forward_velocity,angular_velocity\n100.0,0.0,0\n99,1,1\n",
            3,
            "time",
            "time order",
        ),
        (
            "Odometry.csv",
            "time,v,w\n100.0,0.0,0\n",
            1,
            "header",
            "expected the header",
        ),
        ("Odometry.csv", "", 0, "", "empty"),
        (
            "Odometry.csv",
            "time,forward_velocity,angular_velocity\n",
            0,
            "",
            "no rows",
        ),
        (
            "Measurement.csv",
            "time,subject_nb,range,bearing\n100.7,72,far,0.3\n",
            2,
            "range",
            "not a number",
        ),
        (
            "Measurement.csv",
            "time,subject_nb,range,bearing\n100.7,72,2,NaN\n",
            2,
            "bearing",
            "finite",
        ),
        (
            "Measurement.csv",
            "time,subject_nb,range,bearing\n100.7,72,2,0\n100.8,41,2,0\n",
            3,
            "subject_nb",
            "barcode 41 is not listed in Barcodes.csv",
        ),
        (
            "Barcodes.csv",
            "subject_nb,barcode_nb\n8,72\n9,72\n",
            3,
            "barcode_nb",
            "listed twice",
        ),
        (
            "Groundtruth.csv",
            "time,x,y,orientation\n99,0,0,inf\n",
            2,
            "orientation",
            "finite",
        ),
        (
            "Landmark_Groundtruth.csv",
            "subject_nb,x,y,x_std_dev,y_std_dev\n8,3,1,-1,0\n",
            2,
            "x_std_dev",
            "negative",
        ),
    ];
    for (name, text, line, field, phrase) in cases {
        let set = utias(&[(name, text)], &[]);
        let path = set.path(name);
        expect(read(set.root(), Format::Utias), &path, *line, field, phrase);
        // Any file of the set names it.
        expect(
            read(&set.path("Barcodes.csv"), Format::Auto),
            &path,
            *line,
            field,
            phrase,
        );
    }
}

#[test]
fn utias_companion_files() {
    for name in ["Odometry.csv", "Measurement.csv", "Barcodes.csv"] {
        let set = utias(&[], &[name]);
        expect(
            read(set.root(), Format::Utias),
            &set.path(name),
            0,
            "",
            "missing",
        );
    }
    // Ground truth is optional.
    let set = utias(&[], &["Groundtruth.csv", "Landmark_Groundtruth.csv"]);
    let (p, report) =
        io::read_path_with_report(set.root(), Format::Utias, &ReadOptions::default()).unwrap();
    assert!(p.truth.is_none());
    assert_eq!(p.initial.poses[0], Pose2::identity());
    assert_eq!(report.notes.len(), 3, "{:?}", report.notes);
    // A file that is not one of the set.
    let set = utias(&[], &[]);
    std::fs::write(set.path("other.csv"), "a,b\n").unwrap();
    expect(
        read(&set.path("other.csv"), Format::Utias),
        &set.path("other.csv"),
        0,
        "",
        "UTIAS",
    );
}

// ---------------------------------------------------------------------------------------------------------
// Freiburg

const SENSOR: &str = "ODOMETRY 0 1 0\nSENSOR 1 1.5 0.7\nSENSOR 2 2.2 -0.5\nODOMETRY 0.1 1 0\n\
                      SENSOR 1 1.0 1.2\nSENSOR 2 1.5 -1.1\nODOMETRY 0.1 1 0\nSENSOR 1 1.2 2.0\nSENSOR 2 0.6 -2.2\n";
const WORLD: &str = "1 2 1\n2 2 -1\n";

#[test]
fn freiburg_small_set_reads() {
    let set = Set::new(&[("sensor_data.dat", SENSOR), ("world.dat", WORLD)]);
    let p = read(set.root(), Format::Auto).unwrap();
    assert_eq!((p.num_poses(), p.num_landmarks()), (4, 2));
    assert!(p.fixed[0] && !p.fixed[1]);
    assert_eq!(p.initial.poses[1], Pose2::new(1.0, 0.0, 0.0));
    let z = Pose2::new(0.1f64.cos(), 0.1f64.sin(), 0.1);
    let x2 = p.initial.poses[1].compose(&z);
    assert!((p.initial.poses[2].x - x2.x).abs() < 1e-12);
    assert_eq!(
        p.truth.unwrap().landmarks,
        [Some(Point2::new(2.0, 1.0)), Some(Point2::new(2.0, -1.0))]
    );
}

#[test]
fn freiburg_errors_name_file_line_and_field() {
    let cases: &[(&str, &str, usize, &str, &str)] = &[
        ("sensor_data.dat", "ODOMETRY 0 1\n", 1, "r2", "truncated"),
        (
            "sensor_data.dat",
            "ODOMETRY 0 1 0 0\n",
            1,
            "extra",
            "extra field",
        ),
        (
            "sensor_data.dat",
            "ODOMETRY 0 1 0\nSENSOR 1 x 0.7\n",
            2,
            "range",
            "not a number",
        ),
        (
            "sensor_data.dat",
            "ODOMETRY 0 1 0\nSENSOR 1 1 nan\n",
            2,
            "bearing",
            "finite",
        ),
        (
            "sensor_data.dat",
            "ODOMETRY 0 1 0\nSENSOR 1.5 1 0\n",
            2,
            "id",
            "integer",
        ),
        (
            "sensor_data.dat",
            "ODOMETRY 0 1 0\nSENSOR 3 1 0\n",
            2,
            "id",
            "landmark 3 is not listed in world.dat",
        ),
        (
            "sensor_data.dat",
            "ODOMETRY 0 1 0\nLASER 1 2 3\n",
            2,
            "tag",
            "unknown tag 'LASER'",
        ),
        ("sensor_data.dat", "\n# nothing\n", 0, "", "empty"),
        ("world.dat", "1 2\n", 1, "y", "truncated"),
        ("world.dat", "1 2 1\n1 3 3\n", 2, "id", "listed twice"),
        ("world.dat", "", 0, "", "empty"),
    ];
    for (name, text, line, field, phrase) in cases {
        let mut files = vec![("sensor_data.dat", SENSOR), ("world.dat", WORLD)];
        if let Some(f) = files.iter_mut().find(|(m, _)| m == name) {
            f.1 = text;
        }
        let set = Set::new(&files);
        let path = set.path(name);
        expect(
            read(set.root(), Format::Freiburg),
            &path,
            *line,
            field,
            phrase,
        );
    }
}

#[test]
fn freiburg_companion_files() {
    // Without world.dat: no truth, noted.
    let set = Set::new(&[("sensor_data.dat", SENSOR)]);
    let (p, report) = io::read_path_with_report(
        &set.path("sensor_data.dat"),
        Format::Auto,
        &ReadOptions::default(),
    )
    .unwrap();
    assert!(p.truth.is_none());
    assert_eq!(report.notes.len(), 1);
    // A folder without sensor_data.dat.
    let set = Set::new(&[("world.dat", WORLD)]);
    expect(
        read(set.root(), Format::Freiburg),
        &set.path("sensor_data.dat"),
        0,
        "",
        "cannot read",
    );
}

#[test]
fn missing_files_are_errors_not_panics() {
    let set = Set::new(&[]);
    for f in [
        Format::Auto,
        Format::Gtsam,
        Format::Plaza,
        Format::Utias,
        Format::Freiburg,
    ] {
        let path = set.path("none.txt");
        let e = read(&path, f).unwrap_err();
        assert_eq!(e.line, 0, "{f}: {e}");
    }
}
