//! Issue 8 item 10, the anchor holds the frame: on the shared sets the ground truth's heading agrees with its
//! direction of travel (no re-anchoring), and a Plaza log whose ground-truth heading is turned by 3 rad (as on
//! the log the issue names, where the map came out turned by ~170°) is detected and re-anchored, bringing the
//! raw error from tens of metres back to the aligned one's order.

mod common;

use graphslam::Problem;
use graphslam::eval::pose_errors;
use graphslam::io::anchor::{self, DEFAULT_METRES, DEFAULT_TOLERANCE};
use graphslam::io::{self, Format, RangeBias, ReadOptions};
use graphslam::solve::{self, Options};

const PLAZA_OPTS: ReadOptions = ReadOptions {
    range_bias: RangeBias::Shared,
    estimate_range_scale: true,
    ..ReadOptions::DEFAULT
};

/// (raw position RMSE, ATE) of the default solve.
fn errors(p: &Problem) -> (f64, f64) {
    let sol = solve::solve(p, &Options::default()).unwrap();
    let e = pose_errors(&sol.values.poses, &p.truth.as_ref().unwrap().poses).unwrap();
    (e.rmse_position, e.ate)
}

#[test]
fn shared_sets_truth_heading_agrees_with_travel() {
    let Some(dr) = common::dataset("plaza/Plaza1_DR.txt") else {
        return;
    };
    let plaza = io::read_path(&dr, Format::Plaza, &PLAZA_OPTS).unwrap();
    let c = anchor::check(&plaza, f64::INFINITY).unwrap();
    assert!(c.disagreement.abs() < 0.03 && c.spread < 0.1, "{c:?}");
    let c = anchor::check(&plaza, DEFAULT_METRES).unwrap();
    assert!(!c.disagrees(DEFAULT_TOLERANCE), "{c:?}");
    let Some(odo) = common::dataset("utias_mrclam1/Odometry.csv") else {
        return;
    };
    let utias = io::read_path(&odo, Format::Utias, &ReadOptions::default()).unwrap();
    let c = anchor::check(&utias, f64::INFINITY).unwrap();
    assert!(c.disagreement.abs() < 0.03 && c.spread < 0.1, "{c:?}");
    assert!(
        !anchor::check(&utias, DEFAULT_METRES)
            .unwrap()
            .disagrees(DEFAULT_TOLERANCE)
    );
}

#[test]
fn plaza_with_a_turned_truth_heading_is_reanchored() {
    let Some(dr) = common::dataset("plaza/Plaza1_DR.txt") else {
        return;
    };
    let src = dr.parent().unwrap();
    let dir = tempfile::tempdir().unwrap();
    for suffix in ["_DR.txt", "_TD.txt", "_TL.csv"] {
        let name = format!("Plaza1{suffix}");
        std::fs::copy(src.join(&name), dir.path().join(&name)).unwrap();
    }
    // The same log, its ground-truth headings 3 rad off the direction the robot drives in.
    let gt = std::fs::read_to_string(src.join("Plaza1_GT.csv")).unwrap();
    let turned: Vec<String> = gt
        .lines()
        .enumerate()
        .map(|(k, line)| {
            let f: Vec<&str> = line.split(',').collect();
            if k == 0 || f.len() != 4 {
                return line.to_string();
            }
            let th: f64 = f[3].trim().parse().unwrap();
            format!("{},{},{},{}", f[0], f[1], f[2], th + 3.0)
        })
        .collect();
    std::fs::write(dir.path().join("Plaza1_GT.csv"), turned.join("\n")).unwrap();

    let mut p = io::read_path(dir.path(), Format::Plaza, &PLAZA_OPTS).unwrap();
    let c = anchor::check(&p, DEFAULT_METRES).unwrap();
    assert!((c.disagreement + 3.0).abs() < 0.1, "{c:?}");
    let (raw, ate) = errors(&p);
    assert!(
        raw > 20.0 && ate < 0.3,
        "as read: raw RMSE {raw}, ATE {ate}"
    );
    let note = anchor::reanchor_if_turned(&mut p, DEFAULT_METRES, DEFAULT_TOLERANCE).unwrap();
    assert!(note.contains("disagrees by -2.9"), "{note}");
    let (raw2, ate2) = errors(&p);
    eprintln!(
        "turned truth heading: as read raw RMSE {raw:.3} m, ATE {ate:.3} m; re-anchored raw RMSE {raw2:.3} m, ATE {ate2:.3} m"
    );
    assert!(
        raw2 < 3.0 && ate2 < 0.3,
        "re-anchored: raw RMSE {raw2}, ATE {ate2}"
    );
}
