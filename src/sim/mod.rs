//! The lab's simulated worlds (Thrun, *Probabilistic Robotics*, ch. 11).
//!
//! A world is a fixed landmark layout, a scripted track, a range-and-bearing sensor, the robot's *true* noise
//! and the noise GraphSLAM *assumes* by default. [`simulate`] drives the track and returns a [`Problem`]:
//!
//! - **Motion.** The robot follows the track: at step `t` it compares its true pose with the track's pose
//!   `rₜ` (along-track, cross-track and heading error) and commands the scripted control plus a small
//!   correction `uₜ`. It really moves by a noisy version of the command: distance `Δs + εₛ`, a sideways slip
//!   `ε_l` and turn `Δθ + ε_θ`. The odometry reports the command `uₜ`, so the factor `xₜ₊₁ − g(uₜ, xₜ)` has
//!   error `(R(θₜ)(εₛ, ε_l), ε_θ)`: with `σₛ = σ_l` exactly the diagonal world-frame `R` of
//!   [`OdometryFactor`]. Following the track keeps the true path on the
//!   designed loops, so landmarks are revisited as planned, while dead reckoning still drifts freely.
//! - **Sensing.** From every true pose, each landmark with `min_range ≤ r ≤ max_range` and `|b| ≤ fov/2` is
//!   sighted with range and bearing noise. Landmarks never sighted are left out of the problem.
//! - **The problem.** Poses `0..=T` (ids `0..=T`), sighted landmarks in order of first sighting (ids
//!   [`LANDMARK_ID_BASE`]` + k` for world landmark `k`); one odometry factor per step with `R⁻¹` from the
//!   *assumed* motion noise, one range-bearing factor per sighting with `Q⁻¹` from the assumed measurement
//!   noise, and a pose prior holding pose 0 at the true start with σ = [`ANCHOR_SIGMA`] (the lab's
//!   `Ω₀₀ += ∞`). The initial estimate is dead reckoning from the start guess (the true start unless
//!   [`SimOptions::start_guess`] says otherwise) and each landmark placed by its first sighting from that
//!   path (Thrun's `GraphSLAM_initialize`). `truth` holds the true poses and landmarks ([`assumed_noise`]
//!   gives the assumed noise).
//! - **Determinism.** One `ChaCha8Rng` seeded with [`SimOptions::seed`] draws, step by step, the three motion
//!   errors and then, pose by pose and landmark by landmark, the two measurement errors: the same seed gives
//!   the same problem bit for bit on every platform.
//! - **Extra sensors.** [`SimOptions::gps`], [`compass`](SimOptions::compass), [`gyro`](SimOptions::gyro)
//!   and [`ranges`](SimOptions::ranges) add absolute position, absolute heading, heading-rate and range-only
//!   factors after the ones above ([`sensors`] has their noise models and what each does to the lab's
//!   error). Each draws from its own random stream, so with none of them (the default) the problem is the
//!   one described here, and adding one leaves the rest of the problem unchanged.
//!
//! Noise is given as standard deviations per step (motion) and per sighting (measurement). All three worlds
//! share the robot: σ = 0.05 m along and across, 0.01 rad turn per step; σ = 0.1 m range, 0.02 rad bearing.
//!
//! # The worlds
//!
//! - **lab1: the basics.** Ten landmarks around a 30 m × 20 m rounded rectangle, one lap plus the first side
//!   again, a sensor that sees all around (range 10 m): every direction of the state is pinned by measurements.
//! - **lab2: more landmarks, less error.** The same robot and track with 46 landmarks lining both sides: the
//!   map, not the odometry, carries the estimate.
//! - **lab3: when the default parameters fail.** A figure-eight driven four times past a sparse map with a
//!   narrow sensor, and an assumed motion noise far looser than the robot's: plain Gauss-Newton does not
//!   converge until the noise is tuned ([`tuned_noise`], [`recommended_iterations`]).
//!
//! docs/LAB.md gives what each world teaches with the figures measured on it (checked by `tests/sim_lab.rs`).

pub mod manhattan;
pub mod path;
pub mod sensors;

use crate::factors::odometry::Control;
use crate::factors::{
    Factor, Information, OdometryFactor, PosePriorFactor, RangeBearingFactor, range_bearing,
};
use crate::geometry::{Point2, Pose2, normalize_angle};
use crate::graph::{GroundTruth, Problem, Values};
use path::Segment;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
pub use sensors::{Compass, Gps, Gyro, Ranges};
use std::f64::consts::{FRAC_PI_2, PI};

/// The lab's worlds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum World {
    /// Ten landmarks around a rounded rectangle, all-round sensor: the basics.
    Lab1,
    /// The same robot and track with 46 landmarks: the map carries the estimate.
    Lab2,
    /// A figure-eight past a sparse map with a narrow sensor and a loose assumed motion noise: the default fails.
    Lab3,
}

impl World {
    /// Every world, in order.
    pub const ALL: [World; 3] = [World::Lab1, World::Lab2, World::Lab3];

    /// The world's name on the command line and in reports: `lab1`, `lab2`, `lab3`.
    pub fn name(&self) -> &'static str {
        match self {
            World::Lab1 => "lab1",
            World::Lab2 => "lab2",
            World::Lab3 => "lab3",
        }
    }

    /// `lab1`, `lab2`, `lab3` (case-insensitive).
    pub fn parse(s: &str) -> Option<World> {
        let s = s.trim().to_ascii_lowercase();
        Self::ALL.into_iter().find(|w| w.name() == s)
    }
}

impl std::fmt::Display for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The range-and-bearing sensor: it sees a landmark when `min_range ≤ r ≤ max_range` and `|b| ≤ fov/2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensor {
    /// Nearest range at which a landmark is seen, metres.
    pub min_range: f64,
    /// Farthest range at which a landmark is seen, metres.
    pub max_range: f64,
    /// Full field of view, radians, centred on the heading.
    pub fov: f64,
}

impl Sensor {
    /// Whether a landmark at `(range, bearing)` is seen.
    pub fn sees(&self, range: f64, bearing: f64) -> bool {
        range >= self.min_range && range <= self.max_range && bearing.abs() <= 0.5 * self.fov
    }
}

pub use crate::factors::noise::LabNoise;

/// The standard deviations the simulator and the CLI accept (m, rad or m/s, rad/s): small enough that σ² and
/// 1/σ² stay normal floating-point numbers with room for sums of many factors.
pub const SIGMA_RANGE: std::ops::RangeInclusive<f64> = 1e-9..=1e6;

/// The noise scales [`SimOptions::noise_scale`] accepts: every scaled σ of the worlds stays in [`SIGMA_RANGE`].
pub const NOISE_SCALE_RANGE: std::ops::RangeInclusive<f64> = 1e-6..=1e6;

/// Whether `s` is a standard deviation in [`SIGMA_RANGE`] (false for NaN).
pub fn valid_sigma(s: f64) -> bool {
    SIGMA_RANGE.contains(&s)
}

/// How the real robot and sensor err (standard deviations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrueNoise {
    /// Per step: error of the distance driven, sideways slip (both metres) and error of the turn (radians).
    pub motion: [f64; 3],
    /// Range (m) and bearing (rad) error of a sighting.
    pub measurement: [f64; 2],
}

/// Everything that defines a world.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldSpec {
    /// The world's landmarks, world frame (metres); landmark `k` gets id [`LANDMARK_ID_BASE`]` + k`.
    pub landmarks: Vec<Point2>,
    /// The robot's true start pose, where the pose prior holds pose 0.
    pub start: Pose2,
    /// The track, as controls from `start`. The robot follows it (see the module docs).
    pub script: Vec<Control>,
    /// The range-and-bearing sensor.
    pub sensor: Sensor,
    /// How the real robot and sensor err (the noise drawn).
    pub true_noise: TrueNoise,
    /// The noise GraphSLAM assumes by default (the information of the factors).
    pub assumed_noise: LabNoise,
}

/// Options of [`simulate`].
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    /// Seed of the noise; the same seed gives the same problem bit for bit.
    pub seed: u64,
    /// The initial estimate starts here instead of at the true start (the pose prior stays at the true start).
    pub start_guess: Option<Pose2>,
    /// Multiplies the world's true noise *and* its assumed noise (a noisier robot whose model knows it).
    pub noise_scale: f64,
    /// Replaces the assumed noise written into the factors (applied after `noise_scale`).
    pub assumed_noise: Option<LabNoise>,
    /// Absolute position fixes ([`sensors`] has every sensor's noise model).
    pub gps: Option<Gps>,
    /// Absolute heading readings.
    pub compass: Option<Compass>,
    /// A rate gyro between consecutive poses.
    pub gyro: Option<Gyro>,
    /// Range-only readings to the landmarks, optionally with an estimated constant offset.
    pub ranges: Option<Ranges>,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            seed: 1,
            start_guess: None,
            noise_scale: 1.0,
            assumed_noise: None,
            gps: None,
            compass: None,
            gyro: None,
            ranges: None,
        }
    }
}

impl SimOptions {
    /// Checks that the options describe a simulation: a noise scale in [`NOISE_SCALE_RANGE`], assumed
    /// standard deviations in [`SIGMA_RANGE`], a finite start guess, and sensors with σ in [`SIGMA_RANGE`],
    /// rates of at least one pose, a gyro time step in [`sensors::GYRO_DT_RANGE`] and a range bias of at most
    /// [`sensors::MAX_RANGE_BIAS`] m.
    pub fn validate(&self) -> Result<(), SimError> {
        if !NOISE_SCALE_RANGE.contains(&self.noise_scale) {
            return Err(SimError::NoiseScale(self.noise_scale));
        }
        if let Some(n) = &self.assumed_noise {
            let sigmas = n.motion.iter().chain(&n.measurement);
            if let Some(&s) = sigmas.into_iter().find(|s| !valid_sigma(**s)) {
                return Err(SimError::AssumedNoise(s));
            }
        }
        if let Some(g) = &self.start_guess
            && !g.is_finite()
        {
            return Err(SimError::StartGuess);
        }
        if let Some(g) = &self.gps {
            g.validate()?;
        }
        if let Some(c) = &self.compass {
            c.validate()?;
        }
        if let Some(g) = &self.gyro {
            g.validate()?;
        }
        if let Some(r) = &self.ranges {
            r.validate()?;
        }
        Ok(())
    }

    /// A short label for each extra sensor, in the order GPS, compass, gyro, ranges (empty when none): the
    /// demo's `sensors` column.
    pub fn sensor_labels(&self) -> Vec<String> {
        let mut v = Vec::new();
        v.extend(self.gps.map(|s| s.label()));
        v.extend(self.compass.map(|s| s.label()));
        v.extend(self.gyro.map(|s| s.label()));
        v.extend(self.ranges.map(|s| s.label()));
        v
    }
}

/// Options that [`simulate`] refuses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// [`SimOptions::noise_scale`] outside [`NOISE_SCALE_RANGE`] (or NaN).
    #[error("noise scale must be positive, in [1e-6, 1e6], got {0:?}")]
    NoiseScale(f64),
    /// An assumed standard deviation outside [`SIGMA_RANGE`] (or NaN).
    #[error("assumed noise: every standard deviation must be positive, in [1e-9, 1e6], got {0:?}")]
    AssumedNoise(f64),
    /// [`SimOptions::start_guess`] has a NaN or infinite component.
    #[error("start guess must be finite")]
    StartGuess,
    /// An extra sensor's σ outside [`SIGMA_RANGE`] (or NaN).
    #[error("{sensor}: standard deviation must be positive, in [1e-9, 1e6], got {value:?}")]
    SensorSigma {
        /// The sensor (`gps`, `compass`, `gyro`, `ranges`, or the gyro's σ·dt).
        sensor: &'static str,
        /// The refused standard deviation.
        value: f64,
    },
    /// An extra sensor's `every` is 0.
    #[error("{sensor}: must read at least every pose (every ≥ 1)")]
    SensorEvery {
        /// The sensor (`gps` or `compass`).
        sensor: &'static str,
    },
    /// A gyro time step outside [`sensors::GYRO_DT_RANGE`].
    #[error("gyro: time step must be in [1e-6, 1e6] s, got {0:?}")]
    GyroDt(f64),
    /// A range offset larger than [`sensors::MAX_RANGE_BIAS`] in magnitude (or NaN).
    #[error("ranges: bias must be at most 1e6 m either way, got {0:?}")]
    RangeBias(f64),
    /// The assumed noise gave an information matrix that [`Information`] refuses.
    #[error("noise: {0}")]
    Noise(crate::factors::noise::NoiseError),
}

/// Standard deviation of the pose prior that anchors pose 0 at the true start (the lab's `Ω₀₀ += ∞`).
pub const ANCHOR_SIGMA: f64 = 1e-3;

/// The id of landmark `k` in files and reports (poses keep ids `0..=T`, so the two never collide).
pub const LANDMARK_ID_BASE: i64 = 1000;

/// The world's definition.
pub fn spec(world: World) -> WorldSpec {
    match world {
        World::Lab1 => lab1(),
        World::Lab2 => lab2(),
        World::Lab3 => lab3(),
    }
}

/// The assumed noise with which the lab's Gauss-Newton handles the world: the robot's true noise (lab1 and
/// lab2 assume it by default already; lab3 does not, see the module docs). For [`SimOptions::noise_scale`]
/// `k`, multiply it by `k`.
pub fn tuned_noise(world: World) -> LabNoise {
    let t = spec(world).true_noise;
    // The true motion error is isotropic in position (σ along = σ sideways), so it is the diagonal world
    // frame R of the odometry factor.
    LabNoise {
        motion: t.motion,
        measurement: t.measurement,
    }
}

/// The iteration limit to use with [`tuned_noise`].
pub fn recommended_iterations(world: World) -> usize {
    match world {
        World::Lab1 | World::Lab2 => 20,
        World::Lab3 => 50,
    }
}

/// Dead reckoning: chain the odometry factors of `problem` (in order, each `i → j`) from `start`.
/// The initial estimate of a simulated problem is exactly this path from its start guess.
pub fn dead_reckoning(problem: &Problem, start: &Pose2) -> Vec<Pose2> {
    let mut poses = problem.initial.poses.clone();
    if poses.is_empty() {
        return poses;
    }
    poses[0] = *start;
    for f in &problem.factors {
        if let Factor::Odometry(o) = f {
            poses[o.j] = o.control.apply(&poses[o.i]);
        }
    }
    poses
}

fn normal(rng: &mut ChaCha8Rng, sigma: f64) -> f64 {
    let z: f64 = StandardNormal.sample(rng);
    sigma * z
}

/// The noise the factors of `simulate(world, opts)` assume: [`SimOptions::assumed_noise`], or the world's
/// default times [`SimOptions::noise_scale`].
pub fn assumed_noise(world: World, opts: &SimOptions) -> LabNoise {
    let spec = spec(world);
    let k = opts.noise_scale;
    opts.assumed_noise.unwrap_or(LabNoise {
        motion: spec.assumed_noise.motion.map(|s| s * k),
        measurement: spec.assumed_noise.measurement.map(|s| s * k),
    })
}

/// Simulate `world`: drive the track with noisy motion, sight landmarks, and build the GraphSLAM problem.
/// Options that fail [`SimOptions::validate`] are refused with the error.
pub fn simulate(world: World, opts: &SimOptions) -> Result<Problem, SimError> {
    opts.validate()?;
    let spec = spec(world);
    let k = opts.noise_scale;
    let tn = TrueNoise {
        motion: spec.true_noise.motion.map(|s| s * k),
        measurement: spec.true_noise.measurement.map(|s| s * k),
    };
    let assumed = assumed_noise(world, opts);
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);

    let (truth, commands) = drive(&spec, &tn, &mut rng);
    let sightings = sense(&spec, &tn, &truth, &mut rng);

    // Only landmarks that were sighted become variables, numbered in order of first sighting.
    let start_guess = opts.start_guess.unwrap_or(spec.start);
    let initial_poses = path::integrate(&start_guess, &commands);
    let mut index = vec![usize::MAX; spec.landmarks.len()];
    let mut landmark_ids = Vec::new();
    let mut initial_landmarks = Vec::new();
    let mut truth_landmarks = Vec::new();
    for &(t, m, r, b) in &sightings {
        if index[m] == usize::MAX {
            index[m] = initial_landmarks.len();
            landmark_ids.push(LANDMARK_ID_BASE + m as i64);
            initial_landmarks.push(range_bearing::invert(&initial_poses[t], r, b));
            truth_landmarks.push(Some(spec.landmarks[m]));
        }
    }

    let mut factors = lab_factors(&spec, &assumed, &commands, &sightings, &index)?;
    let (biases, bias_names) = add_sensors(opts, &spec, &truth, &index, &mut factors)?;

    let n = truth.len();
    Ok(Problem {
        pose_times: Vec::new(),
        name: world.name().to_owned(),
        origin: Default::default(),
        initial: Values {
            poses: initial_poses,
            landmarks: initial_landmarks,
            biases,
        },
        pose_ids: (0..n as i64).collect(),
        landmark_ids,
        bias_names,
        fixed: vec![false; n],
        factors,
        truth: Some(GroundTruth {
            poses: truth.into_iter().map(Some).collect(),
            landmarks: truth_landmarks,
        }),
    })
}

/// The lab's own factors: the prior that anchors pose 0, one odometry factor per command, and one
/// range-bearing factor per sighting (`index` maps a world landmark to its variable), with the assumed noise.
fn lab_factors(
    spec: &WorldSpec,
    assumed: &LabNoise,
    commands: &[Control],
    sightings: &[(usize, usize, f64, f64)],
    index: &[usize],
) -> Result<Vec<Factor>, SimError> {
    // In range: validated by `simulate`, or the world's own constants times a validated scale.
    let info = |s: &[f64]| Information::from_sigmas(s).map_err(SimError::Noise);
    let r_info = info(&assumed.motion)?;
    let q_info = info(&assumed.measurement)?;
    let mut factors = Vec::with_capacity(1 + commands.len() + sightings.len());
    factors.push(Factor::PosePrior(PosePriorFactor {
        pose: 0,
        measurement: spec.start,
        information: info(&[ANCHOR_SIGMA; 3])?,
    }));
    for (t, u) in commands.iter().enumerate() {
        factors.push(Factor::Odometry(OdometryFactor {
            i: t,
            j: t + 1,
            control: *u,
            information: r_info,
        }));
    }
    for &(t, m, r, b) in sightings {
        factors.push(Factor::RangeBearing(RangeBearingFactor {
            pose: t,
            landmark: index[m],
            range: r,
            bearing: b,
            information: q_info,
        }));
    }

    Ok(factors)
}

/// The extra sensors' factors, each from its own random stream (see [`sensors`]), appended to `factors`;
/// returns the bias variables they need (initial values and names).
fn add_sensors(
    opts: &SimOptions,
    spec: &WorldSpec,
    truth: &[Pose2],
    index: &[usize],
    factors: &mut Vec<Factor>,
) -> Result<(Vec<f64>, Vec<String>), SimError> {
    if let Some(g) = &opts.gps {
        factors.extend(sensors::gps(g, opts.seed, truth)?);
    }
    if let Some(c) = &opts.compass {
        factors.extend(sensors::compass(c, opts.seed, truth)?);
    }
    if let Some(g) = &opts.gyro {
        factors.extend(sensors::gyro(g, opts.seed, truth)?);
    }
    let (mut biases, mut bias_names) = (Vec::new(), Vec::new());
    if let Some(r) = &opts.ranges {
        let s = &spec.sensor;
        let f = sensors::ranges(
            r,
            opts.seed,
            truth,
            &spec.landmarks,
            index,
            s.min_range,
            s.max_range,
        )?;
        factors.extend(f);
        if r.estimate_bias {
            biases.push(0.0);
            bias_names.push(sensors::RANGE_BIAS_NAME.to_owned());
        }
    }
    Ok((biases, bias_names))
}

/// Drive: the robot tracks the reference path, commanding corrections from its true deviation; it moves by the
/// commanded control plus noise, and its odometry reports the command. Returns the true poses and the commands.
fn drive(spec: &WorldSpec, tn: &TrueNoise, rng: &mut ChaCha8Rng) -> (Vec<Pose2>, Vec<Control>) {
    let reference = path::integrate(&spec.start, &spec.script);
    let mut truth = Vec::with_capacity(reference.len());
    let mut commands = Vec::with_capacity(spec.script.len());
    let mut x = spec.start;
    truth.push(x);
    for (t, u) in spec.script.iter().enumerate() {
        let e = reference[t].between(&x); // along-track, cross-track, heading error
        let cmd = Control {
            ds: u.ds - GAIN_ALONG * e.x,
            dtheta: u.dtheta - GAIN_CROSS * e.y / u.ds - GAIN_HEADING * e.theta,
        };
        let ds = cmd.ds + normal(rng, tn.motion[0]);
        let slip = normal(rng, tn.motion[1]);
        let dth = cmd.dtheta + normal(rng, tn.motion[2]);
        let (s, c) = x.theta.sin_cos();
        x = Pose2::new(
            x.x + ds * c - slip * s,
            x.y + ds * s + slip * c,
            x.theta + dth,
        );
        truth.push(x);
        commands.push(cmd);
    }
    (truth, commands)
}

/// Sense: every landmark in range and field of view of each true pose, with noisy range and bearing:
/// `(pose, world landmark index, range, bearing)`.
fn sense(
    spec: &WorldSpec,
    tn: &TrueNoise,
    truth: &[Pose2],
    rng: &mut ChaCha8Rng,
) -> Vec<(usize, usize, f64, f64)> {
    let mut sightings = Vec::new(); // (pose, world landmark index, range, bearing)
    for (t, p) in truth.iter().enumerate() {
        for (m, l) in spec.landmarks.iter().enumerate() {
            let (r, b) = range_bearing::predict(p, l);
            if spec.sensor.sees(r, b) {
                let zr = r + normal(rng, tn.measurement[0]);
                let zb = normalize_angle(b + normal(rng, tn.measurement[1]));
                sightings.push((t, m, zr, zb));
            }
        }
    }
    sightings
}

// Track-following gains per step: along-track error, cross-track error (divided by the step length, so the loop
// behaves alike for any step) and heading error. The linearised closed loop of (cross-track, heading) has
// eigenvalues 0.7 ± 0.1i (modulus 0.71) per step, so the robot stays close to the track.
const GAIN_ALONG: f64 = 0.5;
const GAIN_CROSS: f64 = 0.1;
const GAIN_HEADING: f64 = 0.5;

/// The rounded rectangle of lab1 and lab2: 30 m × 20 m (corner radius 4 m), starting at the origin heading +x.
fn rounded_rectangle_lap() -> Vec<Segment> {
    let arc = Segment::Arc {
        radius: 4.0,
        angle: FRAC_PI_2,
    };
    vec![
        Segment::Straight(22.0),
        arc,
        Segment::Straight(12.0),
        arc,
        Segment::Straight(22.0),
        arc,
        Segment::Straight(12.0),
        arc,
    ]
}

fn lab1() -> WorldSpec {
    let mut segs = rounded_rectangle_lap();
    segs.push(Segment::Straight(22.0)); // drive the first side again: the loop closes on known landmarks
    WorldSpec {
        landmarks: [
            (5.0, -5.0),
            (16.0, 5.0),
            (31.0, 3.0),
            (21.0, 11.0),
            (30.0, 18.0),
            (12.0, 25.0),
            (5.0, 14.0),
            (-9.0, 12.0),
            (-1.0, 5.0),
            (13.0, -4.0),
        ]
        .map(|(x, y)| Point2::new(x, y))
        .to_vec(),
        start: Pose2::identity(),
        script: path::script(&segs, 0.75),
        sensor: Sensor {
            min_range: 0.5,
            max_range: 10.0,
            fov: 2.0 * PI,
        },
        true_noise: TrueNoise {
            motion: [0.05, 0.05, 0.01],
            measurement: [0.1, 0.02],
        },
        assumed_noise: LabNoise {
            motion: [0.05, 0.05, 0.01],
            measurement: [0.1, 0.02],
        },
    }
}

fn lab2() -> WorldSpec {
    let base = lab1();
    // Landmarks 3.5 m either side of the track every 3.5 m along it, skipping any closer than 2.5 m to one
    // already placed (the inner side of the corners): a dense, regular map.
    let reference = path::integrate(&base.start, &path::script(&rounded_rectangle_lap(), 0.25));
    let mut landmarks: Vec<Point2> = Vec::new();
    let mut travelled = 0.0;
    let mut next = 0.0;
    for w in reference.windows(2) {
        travelled += w[0].translation().sub(&w[1].translation()).norm();
        if travelled >= next {
            for side in [3.5, -3.5] {
                let p = w[1].transform_point(&Point2::new(0.0, side));
                if landmarks.iter().all(|q| q.sub(&p).norm() >= 2.5) {
                    landmarks.push(p);
                }
            }
            next += 3.5;
        }
    }
    WorldSpec { landmarks, ..base }
}

fn lab3() -> WorldSpec {
    // A figure-eight of two 270° lobes (radius ρ) joined by straights crossing at the origin, driven 4 times.
    let rho = 7.0;
    let mut segs = vec![Segment::Straight(rho)];
    for _ in 0..4 {
        segs.push(Segment::Arc {
            radius: rho,
            angle: -1.5 * PI,
        });
        segs.push(Segment::Straight(2.0 * rho));
        segs.push(Segment::Arc {
            radius: rho,
            angle: 1.5 * PI,
        });
        segs.push(Segment::Straight(2.0 * rho));
    }
    let c = std::f64::consts::SQRT_2 * rho; // lobe centres at (±c, 0)
    WorldSpec {
        landmarks: [
            (c + 2.0, 5.0),
            (c - 3.0, -4.0),
            (-c - 2.0, -5.0),
            (-c + 3.0, 4.0),
            (0.0, 4.5),
            (0.0, -4.5),
            (c + 9.0, 0.0),
            (-c - 9.0, 0.0),
            (c, 9.5),
            (-c, -9.5),
        ]
        .map(|(x, y)| Point2::new(x, y))
        .to_vec(),
        start: Pose2::new(0.0, 0.0, PI / 4.0),
        script: path::script(&segs, 0.5),
        sensor: Sensor {
            min_range: 0.5,
            max_range: 8.0,
            fov: 2.0 * PI / 3.0,
        },
        true_noise: TrueNoise {
            motion: [0.05, 0.05, 0.01],
            measurement: [0.1, 0.02],
        },
        assumed_noise: LabNoise {
            motion: [0.5, 0.5, 0.2],
            measurement: [0.1, 0.02],
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensor_limits() {
        let s = Sensor {
            min_range: 0.5,
            max_range: 8.0,
            fov: 2.0 * PI / 3.0,
        };
        assert!(s.sees(4.0, 0.0) && s.sees(8.0, 1.0) && s.sees(0.5, -1.0));
        assert!(!s.sees(8.01, 0.0) && !s.sees(0.4, 0.0) && !s.sees(4.0, 1.1) && !s.sees(4.0, -1.1));
    }

    #[test]
    fn robot_follows_its_track() {
        for world in World::ALL {
            let spec = spec(world);
            let reference = path::integrate(&spec.start, &spec.script);
            let p = simulate(
                world,
                &SimOptions {
                    seed: 5,
                    ..SimOptions::default()
                },
            )
            .unwrap();
            let truth = &p.truth.as_ref().unwrap().poses;
            let mut worst: f64 = 0.0;
            for (r, t) in reference.iter().zip(truth) {
                worst = worst.max(r.translation().sub(&t.unwrap().translation()).norm());
            }
            assert!(worst < 0.5, "{world}: {worst} m off the track");
            // ... while the odometry alone drifts much further.
            let dr = p.initial.poses.last().unwrap().translation();
            assert!(
                dr.sub(&truth.last().unwrap().unwrap().translation()).norm() > worst,
                "{world}"
            );
        }
    }

    #[test]
    fn tracks_close() {
        for world in World::ALL {
            let spec = spec(world);
            let end = *path::integrate(&spec.start, &spec.script).last().unwrap();
            // lab1 and lab2 end after one lap plus the first side; lab3 after four eights, one lobe radius past
            // the crossing. Arcs are driven as polygons (drive, then turn), which shifts the end by centimetres.
            let s = 7.0 / std::f64::consts::SQRT_2;
            let expected = match world {
                World::Lab3 => Pose2::new(s, s, PI / 4.0),
                _ => Pose2::new(22.0, 0.0, 0.0),
            };
            assert!(
                end.translation().sub(&expected.translation()).norm() < 0.05,
                "{world}: {end:?}"
            );
            assert!(normalize_angle(end.theta - expected.theta).abs() < 1e-9);
        }
    }
}
