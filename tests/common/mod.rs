//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

use graphslam::Problem;

/// The data-set folder: `$GRAPHSLAM_DATA`, else `<crate>/../shared/datasets`.
pub fn data_root() -> PathBuf {
    match std::env::var_os("GRAPHSLAM_DATA") {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/datasets"),
    }
}

/// A data file by its path relative to the data-set folder. When it is missing the test should return: under
/// `CI=true` this fails the test instead, so CI never passes by skipping.
pub fn dataset(rel: &str) -> Option<PathBuf> {
    let path = data_root().join(rel);
    if path.is_file() {
        return Some(path);
    }
    let ci = std::env::var("CI").map(|v| v == "true").unwrap_or(false);
    if ci {
        panic!(
            "data set {} not found (set GRAPHSLAM_DATA to the data-set folder)",
            path.display()
        );
    }
    eprintln!(
        "skipping: data set {} not found (set GRAPHSLAM_DATA to the data-set folder)",
        path.display()
    );
    None
}

/// Asserts two problems are identical, floats bit for bit (`{:?}` prints the shortest text that tells two
/// distinct `f64`s apart, including `-0.0`).
pub fn assert_same_problem(a: &Problem, b: &Problem) {
    assert_eq!(a.name, b.name, "name");
    assert_eq!(a.pose_ids, b.pose_ids, "pose ids");
    assert_eq!(a.landmark_ids, b.landmark_ids, "landmark ids");
    assert_eq!(a.bias_names, b.bias_names, "bias names");
    assert_eq!(a.fixed, b.fixed, "fixed");
    assert_eq!(a.initial, b.initial, "initial values");
    assert_eq!(a.factors.len(), b.factors.len(), "number of factors");
    for (k, (fa, fb)) in a.factors.iter().zip(&b.factors).enumerate() {
        assert_eq!(format!("{fa:?}"), format!("{fb:?}"), "factor {k}");
    }
    assert_eq!(a.truth, b.truth, "truth");
    // Where a problem was read is not part of its content.
    let (a, b) = (&without_origin(a), &without_origin(b));
    assert_eq!(
        format!("{a:?}"),
        format!("{b:?}"),
        "problems differ in some bit"
    );
}

fn without_origin(p: &graphslam::Problem) -> graphslam::Problem {
    graphslam::Problem {
        origin: Default::default(),
        ..p.clone()
    }
}
