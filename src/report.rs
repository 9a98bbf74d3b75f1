//! The machine-readable summary of a run (`graphslam solve --json`), with error metrics when the problem
//! carries ground truth.

use crate::eval;
use crate::graph::{Problem, Values};
use crate::solve::{Iteration, Solution};
use serde::Serialize;

/// One solve, as printed by `graphslam solve --json`.
#[derive(Debug, Clone, Serialize)]
pub struct SolveReport {
    pub dataset: String,
    pub algorithm: String,
    pub poses: usize,
    pub landmarks: usize,
    pub factors: usize,
    pub chi2_initial: f64,
    pub chi2_final: f64,
    pub iterations: usize,
    pub converged: bool,
    pub stop_reason: String,
    /// The stop reason in words.
    pub stop_description: String,
    /// Optimizer time only (linearize, factorize, solve, update), excluding reading and writing.
    pub seconds_optimize: f64,
    /// Of which the one-time symbolic analysis.
    pub seconds_symbolic: f64,
    pub seconds_linearize: f64,
    pub seconds_factorize: f64,
    /// Wall time of the whole command: reading, solving, writing.
    pub seconds_total: f64,
    /// Mean signed error of `[x, y, θ]` over the poses with ground truth (m, m, rad).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_error: Option<[f64; 3]>,
    /// Mean absolute error of `[x, y, θ]`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mae: Option<[f64; 3]>,
    /// Absolute trajectory error: position RMSE after the best rigid alignment (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ate: Option<f64>,
    /// Position RMSE without alignment (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rmse_position: Option<f64>,
    /// ATE of the initial estimate (dead reckoning, where the initial estimate is odometry).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dead_reckoning_ate: Option<f64>,
    /// MAE of the initial estimate.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dead_reckoning_mae: Option<[f64; 3]>,
    /// Mean landmark position error (m), when true landmark positions are known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub landmark_error: Option<f64>,
    pub trace: Vec<Iteration>,
}

impl SolveReport {
    pub fn new(problem: &Problem, solution: &Solution, seconds_total: f64) -> Self {
        let s = &solution.summary;
        let errors = pose_errors(problem, &solution.values);
        let initial_errors = pose_errors(problem, &problem.initial);
        let landmark = problem
            .truth
            .as_ref()
            .and_then(|t| eval::landmark_error(&solution.values.landmarks, &t.landmarks));
        Self {
            dataset: problem.name.clone(),
            algorithm: s.algorithm.name().to_string(),
            poses: problem.num_poses(),
            landmarks: problem.num_landmarks(),
            factors: problem.factors.len(),
            chi2_initial: s.chi2_initial,
            chi2_final: s.chi2_final,
            iterations: s.iterations,
            converged: s.converged,
            stop_reason: s.stop_reason.to_string(),
            stop_description: s.stop_reason.describe().to_string(),
            seconds_optimize: s.seconds_optimize,
            seconds_symbolic: s.seconds_symbolic,
            seconds_linearize: s.seconds_linearize,
            seconds_factorize: s.seconds_factorize,
            seconds_total,
            mean_error: errors.as_ref().map(|e| e.mean_error),
            mae: errors.as_ref().map(|e| e.mae),
            ate: errors.as_ref().map(|e| e.ate),
            rmse_position: errors.as_ref().map(|e| e.rmse_position),
            dead_reckoning_ate: initial_errors.as_ref().map(|e| e.ate),
            dead_reckoning_mae: initial_errors.as_ref().map(|e| e.mae),
            landmark_error: landmark.map(|l| l.mean),
            trace: solution.trace.iterations.clone(),
        }
    }
}

/// Pose errors of an estimate against the problem's ground truth, if it has any.
pub fn pose_errors(problem: &Problem, values: &Values) -> Option<eval::PoseErrors> {
    let truth = problem.truth.as_ref()?;
    eval::pose_errors(&values.poses, &truth.poses)
}

/// The figures of a solve, in `dir`: the map (estimate over the initial estimate, and the truth when known),
/// χ² (and pose error when there is ground truth) per iteration, and the block pattern of Ω.
pub fn write_figures(
    problem: &Problem,
    solution: &Solution,
    dir: &std::path::Path,
) -> Result<Vec<std::path::PathBuf>, crate::plot::PlotError> {
    use crate::plot::{self, MapLayers, TrendSeries};
    let name = if problem.name.is_empty() {
        "graph"
    } else {
        problem.name.as_str()
    };
    let truth = problem.truth.clone().unwrap_or_default();
    let truth_poses: Vec<_> = truth.poses.iter().flatten().copied().collect();
    let truth_landmarks: Vec<_> = truth.landmarks.iter().flatten().copied().collect();
    let s = &solution.summary;
    let title = format!(
        "{name}: {} after {} iterations ({})",
        s.algorithm.name(),
        s.iterations,
        if s.converged {
            "converged"
        } else {
            "not converged"
        }
    );
    let map = dir.join(format!("{name}-map.png"));
    plot::map_figure(
        &MapLayers {
            title: &title,
            truth_poses: (!truth_poses.is_empty()).then_some(&truth_poses[..]),
            truth_landmarks: (!truth_landmarks.is_empty()).then_some(&truth_landmarks[..]),
            dead_reckoning: Some(&problem.initial.poses),
            estimate_poses: &solution.values.poses,
            estimate_landmarks: &solution.values.landmarks,
            sightings: None,
        },
        &map,
    )?;
    let chi2: Vec<f64> = solution.trace.iterations.iter().map(|i| i.chi2).collect();
    let (mut pos, mut head) = (Vec::new(), Vec::new());
    for est in &solution.trace.estimates {
        if let Some(e) = pose_errors(problem, est) {
            pos.push(e.mean_position_error);
            head.push(e.mae[2]);
        }
    }
    let trend_title = format!("{name}: chi2 per iteration");
    let trend = dir.join(format!("{name}-error.png"));
    plot::error_trend_figure(
        &TrendSeries {
            title: &trend_title,
            chi2: &chi2,
            position_error: (!pos.is_empty()).then_some(&pos[..]),
            heading_error: (!head.is_empty()).then_some(&head[..]),
        },
        &trend,
    )?;
    let (np, nl, blocks) = crate::solve::linear_system::information_pattern(problem);
    let omega = dir.join(format!("{name}-omega.png"));
    let omega_title = format!("{name}: nonzero blocks of the information matrix");
    plot::omega_figure(&omega_title, np, nl, &blocks, &omega)?;
    Ok(vec![map, trend, omega])
}
