//! The figures of one run, the same for `graphslam solve --figures` and `graphslam demo`: the map (estimate
//! over the initial estimate, and the truth when known), χ² (and the pose error, with ground truth) per
//! iteration, and the block pattern of Ω.

use super::*;
use crate::eval;
use crate::graph::Problem;
use crate::solve::Solution;

/// Write the figures of `solution` to `dir` as `NAME-map`, `NAME-error` and `NAME-omega`, PNG and, with `svg`,
/// SVG too. Returns the paths written.
pub fn run_figures(
    problem: &Problem,
    solution: &Solution,
    name: &str,
    dir: &Path,
    svg: bool,
) -> Result<Vec<PathBuf>, PlotError> {
    let truth = problem.truth.clone().unwrap_or_default();
    let truth_poses: Vec<_> = truth.poses.iter().flatten().copied().collect();
    let truth_landmarks: Vec<_> = truth.landmarks.iter().flatten().copied().collect();
    let s = &solution.summary;
    let state = if s.converged {
        "converged"
    } else {
        "not converged"
    };
    let map_title = format!(
        "{name}: {} after {} iterations ({state})",
        s.algorithm.name(),
        s.iterations
    );
    let layers = MapLayers {
        title: &map_title,
        truth_poses: (!truth_poses.is_empty()).then_some(&truth_poses[..]),
        truth_landmarks: (!truth_landmarks.is_empty()).then_some(&truth_landmarks[..]),
        dead_reckoning: Some(&problem.initial.poses),
        estimate_poses: &solution.values.poses,
        estimate_landmarks: &solution.values.landmarks,
        sightings: None,
    };
    let chi2: Vec<f64> = solution.trace.iterations.iter().map(|i| i.chi2).collect();
    let (pos, head) = eval::iterate_errors(&solution.trace.estimates, &truth.poses);
    let trend_title = if pos.is_empty() {
        format!("{name}: chi2 per iteration")
    } else {
        format!("{name}: chi2 and pose error per iteration")
    };
    let trend = TrendSeries {
        title: &trend_title,
        chi2: &chi2,
        position_error: (!pos.is_empty()).then_some(&pos[..]),
        heading_error: (!head.is_empty()).then_some(&head[..]),
    };
    let pattern = problem.block_pattern();
    let omega_title = format!("{name}: nonzero blocks of the information matrix");
    let mut paths = Vec::new();
    let exts: &[&str] = if svg { &["png", "svg"] } else { &["png"] };
    for ext in exts {
        let map = dir.join(format!("{name}-map.{ext}"));
        map_figure(&layers, &map)?;
        let err = dir.join(format!("{name}-error.{ext}"));
        error_trend_figure(&trend, &err)?;
        let omega = dir.join(format!("{name}-omega.{ext}"));
        omega_figure(
            &omega_title,
            pattern.pose_blocks,
            pattern.landmark_blocks,
            &pattern.blocks,
            &omega,
        )?;
        paths.extend([map, err, omega]);
    }
    Ok(paths)
}
