//! The figures of one run, the same for `graphslam solve --figures` and `graphslam demo`: the map (estimate
//! over the initial estimate, and the truth when known), χ² (and the pose error, with ground truth) per
//! iteration, and the block pattern of Ω.

use super::*;
use crate::eval;
use crate::factors::Var;
use crate::geometry::Point2;
use crate::graph::{Problem, Values};
use crate::solve::Solution;
use crate::solve::covariance::Marginals;

/// At most this many pose ellipses are drawn (at least half as many when there are that many poses).
pub const MAX_POSE_ELLIPSES: usize = 60;

/// The ellipses of the map: every landmark's and every k-th pose's (`k = ⌈poses / 60⌉`, so 30 to 60 of them
/// on any path of 30 poses or more, the first pose included), from the `marginals` at `values`. Held poses
/// (zero covariance) and variables without a marginal are left out.
pub fn ellipses(values: &Values, marginals: &Marginals) -> Vec<Ellipse> {
    let stride = values.poses.len().div_ceil(MAX_POSE_ELLIPSES).max(1);
    let poses = values.poses.iter().enumerate().step_by(stride);
    let poses = poses.filter_map(|(i, p)| {
        let m = marginals.get(Var::Pose(i)).filter(|m| !m.held)?;
        Some(Ellipse {
            centre: p.translation(),
            covariance: m.position(),
            pose: true,
        })
    });
    let landmarks = values.landmarks.iter().enumerate().filter_map(|(j, p)| {
        Some(Ellipse {
            centre: *p,
            covariance: marginals.landmark(j)?,
            pose: false,
        })
    });
    poses.chain(landmarks).collect()
}

/// The factors whose final robust weight is below [`crate::report::REJECTED`], as segments between their
/// first two ends (poses and landmarks) at `values`; factors on a single variable (GPS, compass) have none.
pub fn rejected_segments(
    problem: &Problem,
    values: &Values,
    weights: &[f64],
) -> Vec<(Point2, Point2)> {
    let at = |v: &Var| match *v {
        Var::Pose(i) => values.poses.get(i).map(|p| p.translation()),
        Var::Landmark(j) => values.landmarks.get(j).copied(),
        Var::Bias(_) => None,
    };
    problem
        .factors
        .iter()
        .zip(weights)
        .filter(|(_, w)| **w < crate::report::REJECTED)
        .filter_map(|(f, _)| {
            let mut ends = f
                .vars()
                .iter()
                .filter_map(at)
                .collect::<Vec<_>>()
                .into_iter();
            Some((ends.next()?, ends.next()?))
        })
        .collect()
}

/// Write the figures of `solution` to `dir` as `NAME-map`, `NAME-error` and `NAME-omega`, PNG and, with `svg`,
/// SVG too; with `marginals` (at the solution), the map has the 95 % ellipses of [`ellipses`]. Returns the
/// paths written.
pub fn run_figures(
    problem: &Problem,
    solution: &Solution,
    name: &str,
    dir: &Path,
    svg: bool,
    marginals: Option<&Marginals>,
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
    let ellipses = marginals.map(|m| ellipses(&solution.values, m));
    let rejected = solution
        .weights
        .as_ref()
        .map(|w| rejected_segments(problem, &solution.values, w));
    let layers = MapLayers {
        title: &map_title,
        truth_poses: (!truth_poses.is_empty()).then_some(&truth_poses[..]),
        truth_landmarks: (!truth_landmarks.is_empty()).then_some(&truth_landmarks[..]),
        dead_reckoning: Some(&problem.initial.poses),
        estimate_poses: &solution.values.poses,
        estimate_landmarks: &solution.values.landmarks,
        sightings: None,
        ellipses: ellipses.as_deref(),
        rejected: rejected.as_deref(),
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
