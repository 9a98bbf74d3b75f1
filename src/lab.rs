//! The classic GraphSLAM lab as runnable cases: simulate a world, solve it the lab's way, judge it against
//! ground truth, draw it. `graphslam demo` runs [`demo_cases`].

use crate::eval::{self, LandmarkErrors, PoseErrors};
use crate::graph::{LabNoise, Problem};
use crate::plot::{self, MapLayers, PlotError, TrendSeries};
use crate::sim::{self, SimOptions, World};
use crate::solve::{self, Algorithm, Options, Solution, SolveError};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The lab's default convergence threshold: the largest change of any coordinate (m or rad) between two
/// iterations.
pub const DEFAULT_TOLERANCE: f64 = 1e-4;
/// The lab's default iteration limit.
pub const DEFAULT_MAX_ITERATIONS: usize = 20;

/// One run of the lab.
#[derive(Debug, Clone)]
pub struct LabCase {
    /// Name in tables and file names, e.g. `lab3-tuned`.
    pub label: String,
    pub world: World,
    pub sim: SimOptions,
    pub algorithm: Algorithm,
    pub max_iterations: usize,
    pub tolerance: f64,
}

impl LabCase {
    /// A world with the lab's defaults.
    pub fn new(world: World, seed: u64) -> Self {
        Self {
            label: world.name().to_string(),
            world,
            sim: SimOptions {
                seed,
                ..SimOptions::default()
            },
            algorithm: Algorithm::Graphslam,
            max_iterations: DEFAULT_MAX_ITERATIONS,
            tolerance: DEFAULT_TOLERANCE,
        }
    }
    /// The same world with noise parameters and iteration limit tuned as the lab asks.
    pub fn tuned(world: World, seed: u64) -> Self {
        let mut c = Self::new(world, seed);
        c.label = format!("{}-tuned", world.name());
        c.sim.assumed_noise = Some(sim::tuned_noise(world));
        c.max_iterations = sim::recommended_iterations(world);
        c
    }
}

/// The demo: lab1 (also from a start guessed far off), lab2, and lab3 with default and tuned parameters.
pub fn demo_cases(seed: u64) -> Vec<LabCase> {
    let mut far = LabCase::new(World::Lab1, seed);
    far.label = "lab1-far-start".into();
    far.sim.start_guess = Some(crate::geometry::Pose2::new(10.0, 10.0, 0.0));
    vec![
        LabCase::new(World::Lab1, seed),
        far,
        LabCase::new(World::Lab2, seed),
        LabCase::new(World::Lab3, seed),
        LabCase::tuned(World::Lab3, seed),
    ]
}

/// What a lab run produced.
#[derive(Debug, Clone)]
pub struct LabRun {
    pub case: LabCase,
    pub problem: Problem,
    pub solution: Solution,
    pub errors: Option<PoseErrors>,
    /// Errors of the initial estimate (dead reckoning from the start guess).
    pub dead_reckoning: Option<PoseErrors>,
    pub landmarks: Option<LandmarkErrors>,
    /// Mean position error (m) of every iterate, index 0 = initial estimate.
    pub position_error: Vec<f64>,
    /// Mean absolute heading error (rad) of every iterate.
    pub heading_error: Vec<f64>,
    /// Simulation plus solve, seconds.
    pub seconds: f64,
}

/// Simulate and solve one case.
pub fn run_case(case: &LabCase) -> Result<LabRun, SolveError> {
    let t0 = Instant::now();
    let problem = sim::simulate(case.world, &case.sim);
    let options = Options {
        algorithm: case.algorithm,
        max_iterations: case.max_iterations,
        state_tolerance: Some(case.tolerance),
        record_estimates: true,
        ..Options::default()
    };
    let solution = solve::solve(&problem, &options)?;
    let seconds = t0.elapsed().as_secs_f64();
    let truth = problem.truth.clone().unwrap_or_default();
    let errors = eval::pose_errors(&solution.values.poses, &truth.poses);
    let dead_reckoning = eval::pose_errors(&problem.initial.poses, &truth.poses);
    let landmarks = eval::landmark_error(&solution.values.landmarks, &truth.landmarks);
    let (mut position_error, mut heading_error) = (Vec::new(), Vec::new());
    for est in &solution.trace.estimates {
        if let Some(e) = eval::pose_errors(&est.poses, &truth.poses) {
            position_error.push(e.mean_position_error);
            heading_error.push(e.mae[2]);
        }
    }
    Ok(LabRun {
        case: case.clone(),
        problem,
        solution,
        errors,
        dead_reckoning,
        landmarks,
        position_error,
        heading_error,
        seconds,
    })
}

/// The map and the error trend of a run, as PNG (and SVG when `svg`), in `dir`.
pub fn write_figures(run: &LabRun, dir: &Path, svg: bool) -> Result<Vec<PathBuf>, PlotError> {
    let truth = run.problem.truth.clone().unwrap_or_default();
    let truth_poses: Vec<_> = truth.poses.iter().flatten().copied().collect();
    let truth_landmarks: Vec<_> = truth.landmarks.iter().flatten().copied().collect();
    let title_map = format!(
        "{}: {} after {} iterations ({})",
        run.case.label,
        run.case.algorithm.name(),
        run.solution.summary.iterations,
        if run.solution.summary.converged {
            "converged"
        } else {
            "not converged"
        }
    );
    let layers = MapLayers {
        title: &title_map,
        truth_poses: Some(&truth_poses),
        truth_landmarks: Some(&truth_landmarks),
        dead_reckoning: Some(&run.problem.initial.poses),
        estimate_poses: &run.solution.values.poses,
        estimate_landmarks: &run.solution.values.landmarks,
        sightings: None,
    };
    let chi2: Vec<f64> = run
        .solution
        .trace
        .iterations
        .iter()
        .map(|i| i.chi2)
        .collect();
    let title_trend = format!("{}: chi2 and pose error per iteration", run.case.label);
    let trend = TrendSeries {
        title: &title_trend,
        chi2: &chi2,
        position_error: Some(&run.position_error),
        heading_error: Some(&run.heading_error),
    };
    let mut paths = Vec::new();
    let exts: &[&str] = if svg { &["png", "svg"] } else { &["png"] };
    for ext in exts {
        let map = dir.join(format!("{}-map.{ext}", run.case.label));
        plot::map_figure(&layers, &map)?;
        let err = dir.join(format!("{}-error.{ext}", run.case.label));
        plot::error_trend_figure(&trend, &err)?;
        paths.push(map);
        paths.push(err);
    }
    Ok(paths)
}

/// One row of the demo's table and JSON.
#[derive(Debug, Clone, Serialize)]
pub struct DemoRow {
    pub dataset: String,
    pub algorithm: String,
    pub iterations: usize,
    pub converged: bool,
    pub stop_reason: String,
    pub mean_error: [f64; 3],
    pub mae: [f64; 3],
    pub ate: f64,
    pub dead_reckoning_mae: [f64; 3],
    pub dead_reckoning_ate: f64,
    pub landmark_error: Option<f64>,
    pub chi2_final: f64,
    pub motion_noise: [f64; 3],
    pub measurement_noise: [f64; 2],
    pub seconds: f64,
    pub figures: Vec<PathBuf>,
}

impl DemoRow {
    pub fn new(run: &LabRun, figures: Vec<PathBuf>) -> Self {
        let e = run.errors;
        let d = run.dead_reckoning;
        let noise = run.problem.lab_noise.unwrap_or(LabNoise {
            motion: [f64::NAN; 3],
            measurement: [f64::NAN; 2],
        });
        Self {
            dataset: run.case.label.clone(),
            algorithm: run.case.algorithm.name().into(),
            iterations: run.solution.summary.iterations,
            converged: run.solution.summary.converged,
            stop_reason: run.solution.summary.stop_reason.to_string(),
            mean_error: e.as_ref().map(|e| e.mean_error).unwrap_or([f64::NAN; 3]),
            mae: e.as_ref().map(|e| e.mae).unwrap_or([f64::NAN; 3]),
            ate: e.as_ref().map(|e| e.ate).unwrap_or(f64::NAN),
            dead_reckoning_mae: d.as_ref().map(|e| e.mae).unwrap_or([f64::NAN; 3]),
            dead_reckoning_ate: d.as_ref().map(|e| e.ate).unwrap_or(f64::NAN),
            landmark_error: run.landmarks.as_ref().map(|l| l.mean),
            chi2_final: run.solution.summary.chi2_final,
            motion_noise: noise.motion,
            measurement_noise: noise.measurement,
            seconds: run.seconds,
            figures,
        }
    }
}
