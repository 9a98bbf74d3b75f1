//! The classic GraphSLAM lab as runnable cases: simulate a world, solve it the lab's way, judge it against
//! ground truth, draw it. `graphslam demo` runs [`demo_cases`].
//!
//! Besides the three lessons of the worlds (see [`crate::sim`]), the demo adds one sensor at a time to lab1,
//! lab2 and lab3 and compares each run with the plain run of the same world and seed ([`baseline`]); what
//! each sensor does, and why, is in [`demo_cases`].

use crate::eval::{self, LandmarkErrors, PoseErrors};
use crate::graph::{LabNoise, Problem};
use crate::plot::{self, MapLayers, PlotError, TrendSeries};
use crate::sim::{self, SimOptions, World};
use crate::solve::{self, Algorithm, Options, Solution, SolveError};

/// Why a lab run could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LabError {
    #[error("cannot simulate: {0}")]
    Sim(#[from] sim::SimError),
    #[error(transparent)]
    Solve(#[from] SolveError),
}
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
    /// The same case with extra sensors set by `f`, labelled `label`.
    pub fn with_sensors(&self, label: &str, f: impl FnOnce(&mut SimOptions)) -> Self {
        let mut c = self.clone();
        c.label = label.to_owned();
        f(&mut c.sim);
        c
    }
    /// Whether this case has any extra sensor ([`SimOptions::gps`] … [`SimOptions::ranges`]).
    pub fn has_sensors(&self) -> bool {
        !self.sim.sensor_labels().is_empty()
    }
    /// The same case without its extra sensors (its label unchanged).
    pub fn without_sensors(&self) -> Self {
        let mut c = self.clone();
        c.sim.gps = None;
        c.sim.compass = None;
        c.sim.gyro = None;
        c.sim.ranges = None;
        c
    }
    /// Whether `other` is this case's run with the same world, options, solver and seed but with no extra
    /// sensors: the run a sensor's effect is measured against.
    pub fn is_plain_run_of(&self, other: &LabCase) -> bool {
        let (a, b) = (self.without_sensors(), other);
        !b.has_sensors()
            && a.world == b.world
            && a.sim == b.sim
            && a.algorithm == b.algorithm
            && a.max_iterations == b.max_iterations
            && a.tolerance == b.tolerance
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

/// The extra sensors of the demo (the same GPS, compass and gyro wherever they are used).
pub mod demo_sensors {
    use crate::sim::{Compass, Gps, Gyro, Ranges};
    /// σ = 0.5 m, one fix every 10 poses (7.5 m of lab1's track, 5 m of lab3's).
    pub const GPS: Gps = Gps {
        sigma: 0.5,
        every: 10,
    };
    /// σ = 0.02 rad (1.1°) at every pose.
    pub const COMPASS: Compass = Compass {
        sigma: 0.02,
        every: 1,
    };
    /// σ = 0.002 rad/s over steps of 1 s: 0.002 rad per step, a fifth of the odometry's turn error.
    pub const GYRO: Gyro = Gyro {
        sigma: 0.002,
        dt: 1.0,
    };
    /// Ranges as precise as the range-bearing sensor's (σ = 0.1 m), reading 0.3 m long, offset estimated.
    pub const RANGES_BIASED: Ranges = Ranges {
        sigma: 0.1,
        bias: 0.3,
        estimate_bias: true,
    };
    /// The same readings, offset not modelled.
    pub const RANGES_UNMODELLED: Ranges = Ranges {
        estimate_bias: false,
        ..RANGES_BIASED
    };
}

/// The demo: lab1 (also from a start guessed far off), lab2, and lab3 with default and tuned parameters;
/// then one extra sensor at a time ([`demo_sensors`]), each to be read against the plain run of its world:
///
/// - `lab1+gps`, `lab1+compass`, `lab1+gyro`: lab1's error is mostly one rigid rotation and shift of the
///   whole map about the anchored start (seed 1: mean error (0.19, −0.21) m, ATE after alignment 0.10 m
///   against a position MAE of 0.22 m), which relative measurements cannot see. GPS observes the offset
///   directly, the compass the rotation, and the gyro ties every heading more tightly to the anchored first
///   one: the MAE drops three- to fourfold while the ATE (the shape) hardly changes.
/// - `lab2+ranges-bias`: range-only readings 0.3 m too long, with the offset estimated: the offset is
///   recovered (0.30 m) and the extra ranges lower the error by a quarter; `lab2+ranges-unmodelled`: the
///   same readings with the offset left out of the model: they contradict the range-bearing sightings, the
///   map comes out stretched (its far sides about half a metre out), and the error doubles (ATE fivefold).
/// - `lab3+gps`, `lab3+compass`, `lab3+gyro`: with lab3's loose default motion noise Gauss-Newton does not
///   converge, because some directions are held by the odometry alone. Each sensor gives those directions
///   curvature and Gauss-Newton converges, in 9–12 iterations, to an error about ten times smaller. The
///   gyro does it although it is *relative*: what was missing was stiffness, not absolute information.
pub fn demo_cases(seed: u64) -> Vec<LabCase> {
    use demo_sensors::*;
    let mut far = LabCase::new(World::Lab1, seed);
    far.label = "lab1-far-start".into();
    far.sim.start_guess = Some(crate::geometry::Pose2::new(10.0, 10.0, 0.0));
    let (lab1, lab2, lab3) = (
        LabCase::new(World::Lab1, seed),
        LabCase::new(World::Lab2, seed),
        LabCase::new(World::Lab3, seed),
    );
    vec![
        lab1.clone(),
        far,
        lab2.clone(),
        lab3.clone(),
        LabCase::tuned(World::Lab3, seed),
        lab1.with_sensors("lab1+gps", |o| o.gps = Some(GPS)),
        lab1.with_sensors("lab1+compass", |o| o.compass = Some(COMPASS)),
        lab1.with_sensors("lab1+gyro", |o| o.gyro = Some(GYRO)),
        lab2.with_sensors("lab2+ranges-bias", |o| o.ranges = Some(RANGES_BIASED)),
        lab2.with_sensors("lab2+ranges-unmodelled", |o| {
            o.ranges = Some(RANGES_UNMODELLED)
        }),
        lab3.with_sensors("lab3+gps", |o| o.gps = Some(GPS)),
        lab3.with_sensors("lab3+compass", |o| o.compass = Some(COMPASS)),
        lab3.with_sensors("lab3+gyro", |o| o.gyro = Some(GYRO)),
    ]
}

/// For each case with extra sensors, the index of its plain run in `cases` ([`LabCase::is_plain_run_of`]),
/// if there is one; `None` for the others.
pub fn baseline(cases: &[LabCase]) -> Vec<Option<usize>> {
    cases
        .iter()
        .map(|c| {
            if !c.has_sensors() {
                return None;
            }
            cases.iter().position(|b| c.is_plain_run_of(b))
        })
        .collect()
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
pub fn run_case(case: &LabCase) -> Result<LabRun, LabError> {
    let t0 = Instant::now();
    let problem = sim::try_simulate(case.world, &case.sim)?;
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

pub use crate::report::BiasEstimate;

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
    /// The extra sensors ([`SimOptions::sensor_labels`]), empty for a plain run.
    pub sensors: Vec<String>,
    /// The `dataset` of the plain run this one is compared with ([`baseline`]).
    pub baseline: Option<String>,
    /// The estimated sensor biases (e.g. the range offset, m).
    pub biases: Vec<BiasEstimate>,
    pub seconds: f64,
    pub figures: Vec<PathBuf>,
}

impl DemoRow {
    /// The row of `run`; `baseline` names the plain run it is compared with.
    pub fn new(run: &LabRun, figures: Vec<PathBuf>, baseline: Option<String>) -> Self {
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
            sensors: run.case.sim.sensor_labels(),
            baseline,
            biases: BiasEstimate::all(&run.problem, &run.solution.values),
            seconds: run.seconds,
            figures,
        }
    }
}
