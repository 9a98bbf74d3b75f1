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

    // The reader checks the anchor against the truth's own direction of travel and turns it back.
    let (p, report) = io::read_path_with_report(dir.path(), Format::Plaza, &PLAZA_OPTS).unwrap();
    let note = report
        .warnings()
        .into_iter()
        .find(|w| w.contains("disagrees by -2.9"));
    assert!(note.is_some(), "{:?}", report.warnings());
    let c = anchor::check(&p, DEFAULT_METRES).unwrap();
    assert!(!c.disagrees(DEFAULT_TOLERANCE), "after re-anchoring: {c:?}");
    let (raw, ate) = errors(&p);
    eprintln!(
        "turned truth heading, re-anchored by the reader: raw RMSE {raw:.3} m, ATE {ate:.3} m"
    );
    assert!(
        raw < 3.0 && ate < 0.3,
        "re-anchored: raw RMSE {raw}, ATE {ate}"
    );
    // Without the reader's check (the same problem turned back by the 3 rad), the raw error is tens of
    // metres while the aligned one is as small: only the frame is wrong.
    let mut turned = p.clone();
    anchor::reanchor(&mut turned, -3.0);
    let (raw_turned, ate_turned) = errors(&turned);
    assert!(
        raw_turned > 20.0 && ate_turned < 0.3,
        "turned: raw RMSE {raw_turned}, ATE {ate_turned}"
    );
}
