//! The machine-readable summary of a run, with error metrics when the problem carries ground truth: what
//! `graphslam solve --json` prints, and the core of each `graphslam demo --json` row
//! ([`crate::lab::LabReport`]).

use crate::eval;
use crate::graph::{Problem, Values};
use crate::solve::{Iteration, Solution};
use serde::Serialize;

/// An estimated sensor bias: its name ([`Problem::bias_names`]) and value.
#[derive(Debug, Clone, Serialize)]
pub struct BiasEstimate {
    /// The bias's name, e.g. `range offset (m)`; `bias K` when the problem gives none.
    pub name: String,
    /// Its estimated value, in the sensor's units.
    pub value: f64,
}

impl BiasEstimate {
    /// Every bias of `values`, named as `problem` names them.
    pub fn all(problem: &Problem, values: &Values) -> Vec<BiasEstimate> {
        let name = |k: usize| {
            problem
                .bias_names
                .get(k)
                .cloned()
                .unwrap_or_else(|| format!("bias {k}"))
        };
        values
            .biases
            .iter()
            .enumerate()
            .map(|(k, b)| BiasEstimate {
                name: name(k),
                value: *b,
            })
            .collect()
    }
}

/// One solve, as printed by `graphslam solve --json`.
#[derive(Debug, Clone, Serialize)]
pub struct SolveReport {
    /// The problem's name ([`Problem::name`](field@Problem::name)), or the lab case's label.
    pub dataset: String,
    /// The method, as [`crate::solve::Algorithm::name`] names it.
    pub algorithm: String,
    /// Number of poses.
    pub poses: usize,
    /// Number of landmarks.
    pub landmarks: usize,
    /// Number of factors.
    pub factors: usize,
    /// χ² of the initial estimate ([`crate::solve::Summary::chi2_initial`]).
    pub chi2_initial: f64,
    /// χ² of the final estimate.
    pub chi2_final: f64,
    /// The number of the last iteration.
    pub iterations: usize,
    /// Whether a convergence test stopped the run.
    pub converged: bool,
    /// Why it stopped, in kebab case (`relative-decrease`, `max-iterations`, …).
    pub stop_reason: String,
    /// The stop reason in words.
    pub stop_description: String,
    /// Optimizer time only (linearize, factorize, solve, update), excluding reading and writing.
    pub seconds_optimize: f64,
    /// Of which the one-time symbolic analysis.
    pub seconds_symbolic: f64,
    /// Of which linearizing the factors and filling the system.
    pub seconds_linearize: f64,
    /// Of which numeric factorizations and solves.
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
    /// Estimated sensor biases (empty when the problem has none).
    pub biases: Vec<BiasEstimate>,
    /// The figures written for this run ([`crate::plot::run_figures`]).
    pub figures: Vec<std::path::PathBuf>,
    /// Symbolic analyses after the first (a robust solve re-analyses as outliers leave the pattern).
    pub reanalyses: usize,
    /// The precision the Cholesky factor was held in: `double`, or for 10⁶-pose worlds `single` (steps
    /// refined to double; `single-then-double` where that did not suffice).
    pub factor_precision: crate::solve::linear_solver::FactorPrecision,
    /// Where the solve started (`--init`; `auto` resolves to the one it chose).
    pub init: &'static str,
    /// Seconds spent computing that start (the chordal relaxation, a spanning tree), before the optimizer:
    /// counted in `seconds_total`, not in `seconds_optimize`.
    pub seconds_init: f64,
    /// The robust solve's verdict on each factor it down-weighted; absent in plain least squares.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub outliers: Option<OutlierReport>,
    /// Every iteration, index 0 the initial estimate.
    pub trace: Vec<Iteration>,
    /// `--estimate-noise`: the covariance scale estimated for each factor kind (or component) and the
    /// rounds that found it; absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub noise_estimate: Option<crate::solve::vce::NoiseReport>,
    /// `--diagnose`: what the diagnosis found ([`crate::diagnose`]); absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub diagnosis: Option<crate::diagnose::Diagnosis>,
    /// Seconds spent reading the file (counted in `seconds_total`).
    pub seconds_read: f64,
    /// Seconds spent writing `--output` (counted in `seconds_total`; 0 without it).
    pub seconds_write: f64,
}

pub use crate::solve::robust::{DOWNWEIGHTED, REJECTED};

/// What a robust solve made of its factors.
#[derive(Debug, Clone, Serialize)]
pub struct OutlierReport {
    /// Factors whose final weight is below [`REJECTED`].
    pub rejected: usize,
    /// Factors whose final weight is below [`DOWNWEIGHTED`] (rejected ones included).
    pub downweighted: usize,
    /// Factors left out of the last factorizations (their weight had fallen to about zero).
    pub pruned: usize,
    /// `--robust auto`'s two starts (the kept one first): warm kernel, TLS objective, whether abandoned.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub starts: Vec<crate::solve::RobustStart>,
    /// Accepted loop closures the audit of `--robust auto` held out by their deleted residuals
    /// ([`crate::solve::audit`]), worst first in each round.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub audited: Vec<crate::solve::audit::Suspect>,
    /// The scale `--robust auto` put on the loop closures' threshold `χ²_d(0.999)`, where the closures
    /// beyond it showed a heavy tail ([`crate::solve::gnc::tail_scale`]); absent where it kept it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loop_threshold_scale: Option<f64>,
    /// Where `--robust auto` started from the file's estimate and from the joint relaxation: both
    /// answers' TLS objectives and which was kept ([`crate::solve::auto::StartsCompared`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub compared_starts: Option<crate::solve::auto::StartsCompared>,
    /// Each down-weighted factor, in file order.
    pub factors: Vec<OutlierEntry>,
    /// Rejected sightings tried against the other landmarks after the robust solve
    /// ([`crate::assoc::reassociate`]); `kept`: the solve after the move accepted it.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub reassociated: Vec<crate::assoc::reassociate::Reassignment>,
}

/// One down-weighted factor.
#[derive(Debug, Clone, Serialize)]
pub struct OutlierEntry {
    /// Index among the problem's factors.
    pub factor: usize,
    /// Its kind's name ([`crate::factors::FactorKind::name`]).
    pub kind: &'static str,
    /// File and line it was read from, where known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub place: Option<String>,
    /// The file ids of its variables (poses, then landmarks), as the file names them.
    pub ids: Vec<i64>,
    /// Final weight: 1 is a full inlier, 0 is rejected.
    pub weight: f64,
    /// Its `eᵀΩe` at the final estimate.
    pub chi2: f64,
    /// Whether its weight is below [`REJECTED`].
    pub rejected: bool,
}

impl OutlierReport {
    /// The report of `weights` (one per factor) at `values`.
    pub fn new(problem: &Problem, values: &Values, weights: &[f64], pruned: usize) -> Self {
        let factors: Vec<OutlierEntry> = weights
            .iter()
            .enumerate()
            .filter(|(_, w)| **w < DOWNWEIGHTED)
            .map(|(k, &weight)| {
                let f = &problem.factors[k];
                OutlierEntry {
                    factor: k,
                    kind: f.kind().name(),
                    place: problem.factor_place(k),
                    ids: f.vars().iter().map(|&v| problem.file_id(v)).collect(),
                    weight,
                    chi2: f.chi2(values),
                    rejected: weight < REJECTED,
                }
            })
            .collect();
        Self {
            rejected: factors.iter().filter(|e| e.rejected).count(),
            downweighted: factors.len(),
            pruned,
            starts: Vec::new(),
            audited: Vec::new(),
            loop_threshold_scale: None,
            compared_starts: None,
            factors,
            reassociated: Vec::new(),
        }
    }
}

impl SolveReport {
    /// The report of `solution`; `seconds_total` is the wall time of the whole run.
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
            biases: BiasEstimate::all(problem, &solution.values),
            figures: Vec::new(),
            reanalyses: s.reanalyses,
            factor_precision: s.factor_precision,
            init: "file",
            seconds_init: 0.0,
            outliers: solution.weights.as_ref().map(|w| OutlierReport {
                starts: solution.starts.clone(),
                audited: solution.audited.clone(),
                loop_threshold_scale: solution.loop_threshold_scale,
                compared_starts: solution.compared_starts,
                ..OutlierReport::new(problem, &solution.values, w, solution.pruned)
            }),
            trace: solution.trace.iterations.clone(),
            noise_estimate: None,
            diagnosis: None,
            seconds_read: 0.0,
            seconds_write: 0.0,
        }
    }
}

/// Pose errors of an estimate against the problem's ground truth, if it has any.
pub fn pose_errors(problem: &Problem, values: &Values) -> Option<eval::PoseErrors> {
    let truth = problem.truth.as_ref()?;
    eval::pose_errors(&values.poses, &truth.poses)
}
