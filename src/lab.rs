//! The classic GraphSLAM lab as runnable cases: simulate a world, solve it the lab's way, judge it against
//! ground truth, draw it. `graphslam demo` runs [`demo_cases`].
//!
//! Besides the three lessons of the worlds (see [`crate::sim`]), the demo adds one sensor at a time to lab1,
//! lab2 and lab3 and compares each run with the plain run of the same world and seed ([`baseline`],
//! [`sensor_effects`]); docs/LAB.md says what each sensor does, and why, with the measured figures.

use crate::eval::{self, LandmarkErrors, PoseErrors};
use crate::factors::noise::NoiseError;
use crate::factors::{FactorKind, Information};
use crate::graph::Problem;
use crate::plot::{self, PlotError};
use crate::report::SolveReport;
use crate::sim::{self, SimOptions, World};
use crate::solve::covariance::Marginals;
use crate::solve::vce::{self, NoiseEstimate, NoiseReport, VceOptions};
use crate::solve::{self, Algorithm, Options, Solution, SolveError};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

pub use crate::report::BiasEstimate;
pub use crate::sim::LabNoise;

/// Why a lab run could not be made.
#[derive(Debug, thiserror::Error)]
pub enum LabError {
    /// The simulation options were refused.
    #[error("cannot simulate: {0}")]
    Sim(#[from] sim::SimError),
    /// The solve failed.
    #[error(transparent)]
    Solve(#[from] SolveError),
    /// A figure could not be drawn or written.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// The lab's default convergence threshold: the largest change of any coordinate (m or rad) between two
/// iterations.
pub const DEFAULT_TOLERANCE: f64 = Options::LAB_STATE_TOLERANCE;
/// The lab's default iteration limit.
pub const DEFAULT_MAX_ITERATIONS: usize = Options::LAB_MAX_ITERATIONS;

/// Solver options for `algorithm` with the given limits, defaults where `None`: for Thrun's GraphSLAM the lab's
/// rule ([`DEFAULT_MAX_ITERATIONS`], the state-change test at [`DEFAULT_TOLERANCE`]), for the other methods
/// the solver's own defaults ([`Options::default`]).
pub fn solve_options(
    algorithm: Algorithm,
    max_iterations: Option<usize>,
    tolerance: Option<f64>,
) -> Options {
    let base = Options::for_algorithm(algorithm);
    Options {
        max_iterations: max_iterations.unwrap_or(base.max_iterations),
        state_tolerance: tolerance.or(base.state_tolerance),
        ..base
    }
}

/// New noise for the lab's two models, each applied to every factor of its kind: `R` (σx, σy, σθ) of the
/// odometry factors and `Q` (σ_range, σ_bearing) of the range-bearing sightings. This is how a user tunes
/// GraphSLAM (`graphslam solve --motion-noise/--measurement-noise`); a model left `None` keeps its factors'
/// information.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NoiseOverride {
    /// New `R`: σx, σy (m) and σθ (rad) per step, for every odometry factor.
    pub motion: Option<[f64; 3]>,
    /// New `Q`: σ_range (m) and σ_bearing (rad), for every range-bearing factor.
    pub measurement: Option<[f64; 2]>,
}

impl NoiseOverride {
    /// Whether neither model is overridden.
    pub fn is_empty(&self) -> bool {
        self.motion.is_none() && self.measurement.is_none()
    }
    /// Put the new information on the factors of `problem`. Returns the lab noise the problem now has, given
    /// the one it had (`noise`, e.g. from a file's `GRAPHSLAM_LAB_NOISE` line): `None` when it had none and
    /// only one model is overridden.
    pub fn apply(
        &self,
        problem: &mut Problem,
        noise: Option<LabNoise>,
    ) -> Result<Option<LabNoise>, NoiseError> {
        // Both informations first, so a refused σ leaves the problem unchanged.
        let r = self
            .motion
            .map(|s| Information::from_sigmas(&s))
            .transpose()?;
        let q = self
            .measurement
            .map(|s| Information::from_sigmas(&s))
            .transpose()?;
        if let Some(r) = r {
            problem.set_information(FactorKind::Odometry, r);
        }
        if let Some(q) = q {
            problem.set_information(FactorKind::RangeBearing, q);
        }
        Ok(match (noise, self.motion, self.measurement) {
            (Some(n), m, q) => Some(LabNoise {
                motion: m.unwrap_or(n.motion),
                measurement: q.unwrap_or(n.measurement),
            }),
            (None, Some(motion), Some(measurement)) => Some(LabNoise {
                motion,
                measurement,
            }),
            (None, _, _) => None,
        })
    }
}

/// One run of the lab.
#[derive(Debug, Clone)]
pub struct LabCase {
    /// Name in tables and file names, e.g. `lab3-tuned`.
    pub label: String,
    /// The simulated world.
    pub world: World,
    /// Seed, noise and extra sensors of the simulation.
    pub sim: SimOptions,
    /// The solver.
    pub algorithm: Algorithm,
    /// The iteration limit.
    pub max_iterations: usize,
    /// The state-change convergence threshold (m or rad), as [`DEFAULT_TOLERANCE`].
    pub tolerance: f64,
    /// Estimate the noise from the residuals ([`vce::estimate_noise`], by component) instead of trusting
    /// the assumed noise.
    pub estimate_noise: bool,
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
            estimate_noise: false,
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
            && a.estimate_noise == b.estimate_noise
    }
    /// The same world with noise parameters and iteration limit tuned as the lab asks.
    pub fn tuned(world: World, seed: u64) -> Self {
        let mut c = Self::new(world, seed);
        c.label = format!("{}-tuned", world.name());
        c.sim.assumed_noise = Some(sim::tuned_noise(world));
        c.max_iterations = sim::recommended_iterations(world);
        c
    }
    /// The world with its default (for lab3: wrong) noise and limits, the noise estimated from the
    /// residuals instead of typed in (`solve --estimate-noise`).
    pub fn estimated(world: World, seed: u64) -> Self {
        let mut c = Self::new(world, seed);
        c.label = format!("{}-estimated-noise", world.name());
        c.estimate_noise = true;
        c
    }
}

/// The lab noise after a noise estimate: each standard deviation of `noise` times the `σ scale` found for
/// its component (odometry `x, y, θ`; range-bearing range, bearing), unchanged where none was estimated.
pub fn estimated_lab_noise(noise: LabNoise, estimate: &NoiseEstimate) -> LabNoise {
    let scaled =
        |kind: FactorKind, c: usize, s: f64| estimate.scale(kind, c).map_or(s, |k| s * k.sqrt());
    LabNoise {
        motion: [0, 1, 2].map(|c| scaled(FactorKind::Odometry, c, noise.motion[c])),
        measurement: [0, 1].map(|c| scaled(FactorKind::RangeBearing, c, noise.measurement[c])),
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

/// The demo: lab1 (also from a start guessed far off), lab2, and lab3 with default and tuned parameters and
/// with its noise estimated (`lab3-estimated-noise`);
/// then one extra sensor at a time ([`demo_sensors`]), each to be read against the plain run of its world
/// ([`baseline`]): `lab1+gps`, `lab1+compass`, `lab1+gyro`, `lab2+ranges-bias` (offset estimated),
/// `lab2+ranges-unmodelled` (offset left out of the model), `lab3+gps`, `lab3+compass`, `lab3+gyro`.
/// docs/LAB.md says what each run shows, with its figures.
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
        LabCase::estimated(World::Lab3, seed),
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
    /// The case that was run.
    pub case: LabCase,
    /// The simulated problem, with its ground truth.
    pub problem: Problem,
    /// The noise the problem's factors assume ([`sim::assumed_noise`]; with
    /// [`LabCase::estimate_noise`], the estimated noise: [`estimated_lab_noise`]).
    pub noise: LabNoise,
    /// With [`LabCase::estimate_noise`]: the scales found and the rounds.
    pub noise_estimate: Option<NoiseReport>,
    /// The solve, with every iterate recorded.
    pub solution: Solution,
    /// Path errors of the final estimate against the truth.
    pub errors: Option<PoseErrors>,
    /// Errors of the initial estimate (dead reckoning from the start guess).
    pub dead_reckoning: Option<PoseErrors>,
    /// Map errors of the final estimate against the truth.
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
    let problem = sim::simulate(case.world, &case.sim)?;
    let options = Options {
        record_estimates: true,
        ..solve_options(
            case.algorithm,
            Some(case.max_iterations),
            Some(case.tolerance),
        )
    };
    let mut noise = sim::assumed_noise(case.world, &case.sim);
    let (problem, solution, noise_estimate) = if case.estimate_noise {
        let vce_options = VceOptions::default();
        let est = vce::estimate_noise(&problem, &options, &vce_options)?;
        noise = estimated_lab_noise(noise, &est);
        let report = est.report(vce_options.grouping);
        (est.problem, est.solution, Some(report))
    } else {
        let solution = solve::solve(&problem, &options)?;
        (problem, solution, None)
    };
    let seconds = t0.elapsed().as_secs_f64();
    let truth = problem.truth.clone().unwrap_or_default();
    let (position_error, heading_error) =
        eval::iterate_errors(&solution.trace.estimates, &truth.poses);
    Ok(LabRun {
        case: case.clone(),
        noise,
        noise_estimate,
        errors: eval::pose_errors(&solution.values.poses, &truth.poses),
        dead_reckoning: eval::pose_errors(&problem.initial.poses, &truth.poses),
        landmarks: eval::landmark_error(&solution.values.landmarks, &truth.landmarks),
        problem,
        solution,
        position_error,
        heading_error,
        seconds,
    })
}

/// One row of the demo's table and JSON: the run's [`SolveReport`] (named by the case's label) and what the
/// lab adds: its noise, sensors and baseline.
#[derive(Debug, Clone, Serialize)]
pub struct LabReport {
    /// The run's report; its fields are this row's in JSON (flattened).
    #[serde(flatten)]
    pub run: SolveReport,
    /// The assumed motion noise σx, σy (m), σθ (rad) per step.
    pub motion_noise: [f64; 3],
    /// The assumed measurement noise σ_range (m), σ_bearing (rad).
    pub measurement_noise: [f64; 2],
    /// The extra sensors ([`SimOptions::sensor_labels`]), empty for a plain run.
    pub sensors: Vec<String>,
    /// The `dataset` of the plain run this one is compared with ([`baseline`]).
    pub baseline: Option<String>,
    /// Simulation plus solve, seconds.
    pub seconds: f64,
}

impl LabReport {
    /// The row of `run`; `baseline` names the plain run it is compared with.
    pub fn new(run: &LabRun, baseline: Option<String>) -> Self {
        let mut report = SolveReport::new(&run.problem, &run.solution, run.seconds);
        report.dataset = run.case.label.clone();
        report.noise_estimate = run.noise_estimate.clone();
        Self {
            run: report,
            motion_noise: run.noise.motion,
            measurement_noise: run.noise.measurement,
            sensors: run.case.sim.sensor_labels(),
            baseline,
            seconds: run.seconds,
        }
    }
    /// Position MAE: the mean of the x and y MAE (m); NaN without ground truth.
    pub fn position_mae(&self) -> f64 {
        self.run.mae.map_or(f64::NAN, |m| 0.5 * (m[0] + m[1]))
    }
}

/// The figures of a run ([`plot::run_figures`], named by the case's label), PNG and, with `svg`, SVG, in `dir`.
/// The map has the 95 % ellipses of the marginals at the solution; when those cannot be had (a run that
/// ended somewhere singular) it is drawn without them.
pub fn write_figures(
    run: &LabRun,
    dir: &Path,
    svg: bool,
) -> Result<Vec<std::path::PathBuf>, PlotError> {
    let marginals = Marginals::all(
        &run.problem,
        &run.solution.values,
        run.solution.weights.as_deref(),
    )
    .ok();
    plot::run_figures(
        &run.problem,
        &run.solution,
        &run.case.label,
        dir,
        svg,
        marginals.as_ref(),
    )
}

/// Run every case of [`demo_cases`] for `seed`, writing each run's figures to `dir` (which must exist).
pub fn run_demo(seed: u64, dir: &Path, svg: bool) -> Result<Vec<LabReport>, LabError> {
    let cases = demo_cases(seed);
    let baselines = baseline(&cases);
    let mut rows = Vec::new();
    for (case, base) in cases.iter().zip(&baselines) {
        let run = run_case(case)?;
        let mut row = LabReport::new(&run, base.map(|b| cases[b].label.clone()));
        row.run.figures = write_figures(&run, dir, svg)?;
        rows.push(row);
    }
    Ok(rows)
}

/// What an extra sensor did: a run with it against the plain run of the same world and seed.
#[derive(Debug, Clone, Serialize)]
pub struct SensorEffect {
    /// The label of the run with the sensor.
    pub dataset: String,
    /// The label of the plain run it is compared with.
    pub baseline: String,
    /// Position MAE (m) without and with the sensor ([`LabReport::position_mae`]).
    pub position_mae: [f64; 2],
    /// With over without.
    pub position_mae_ratio: f64,
    /// Heading MAE (rad) without and with.
    pub heading_mae: [f64; 2],
    /// ATE (m) without and with.
    pub ate: [f64; 2],
    /// Whether each run converged.
    pub converged: [bool; 2],
    /// The sensor run's estimated biases.
    pub biases: Vec<BiasEstimate>,
}

/// The effect of each row's sensors against its baseline row (rows without a baseline in `rows` are left out).
pub fn sensor_effects(rows: &[LabReport]) -> Vec<SensorEffect> {
    let nan3 = [f64::NAN; 3];
    rows.iter()
        .filter_map(|r| {
            let b = r.baseline.as_ref()?;
            let p = rows.iter().find(|p| &p.run.dataset == b)?;
            let (pm, rm) = (p.position_mae(), r.position_mae());
            Some(SensorEffect {
                dataset: r.run.dataset.clone(),
                baseline: b.clone(),
                position_mae: [pm, rm],
                position_mae_ratio: rm / pm,
                heading_mae: [p.run.mae.unwrap_or(nan3)[2], r.run.mae.unwrap_or(nan3)[2]],
                ate: [p.run.ate.unwrap_or(f64::NAN), r.run.ate.unwrap_or(f64::NAN)],
                converged: [p.run.converged, r.run.converged],
                biases: r.run.biases.clone(),
            })
        })
        .collect()
}
