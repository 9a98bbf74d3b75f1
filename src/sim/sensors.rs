//! Extra sensors for the lab's worlds: absolute position (GPS), absolute heading (compass), heading rate (gyro)
//! and range-only to the landmarks, optionally with a constant range offset estimated with the map.
//!
//! Each sensor reads the *true* path and adds Gaussian noise of its own σ; its factors carry the information
//! `1/σ²` of that same noise (the model knows its sensor). [`SimOptions::noise_scale`](super::SimOptions)
//! does not scale these σ: they are absolute.
//!
//! ```text
//! GPS      at poses t = 0, k, 2k, …      z = tₜ + η,  η ~ N(0, σ² I₂)                → Factor::Gps
//! compass  at poses t = 0, k, 2k, …      z = norm(θₜ + η),  η ~ N(0, σ²)              → Factor::Compass
//! gyro     every step t → t+1            ω = norm(θₜ₊₁ − θₜ)/Δt + η,  η ~ N(0, σ_ω²)  → Factor::Gyro
//!          (σ_ω is the error of the step's mean rate, so the heading change has σ_ω·Δt)
//! ranges   every pose, every landmark    z = ‖m − tₜ‖ + b + η,  η ~ N(0, σ²)          → Factor::Range
//!          with min_range ≤ ‖m − tₜ‖ ≤ max_range of the world's sensor, all around
//!          (a radio beacon has no field of view); b is a constant offset (0 by default). When it is
//!          estimated, the problem has one bias variable (initial value 0): Values::biases[0],
//!          Factor::Range { bias: Some(0) }; otherwise the factors model no offset (e = ‖m − t‖ − z)
//! ```
//!
//! Only landmarks that the range-bearing sensor sighted are variables of the problem (their initial estimate
//! comes from that first sighting), so ranges to a landmark it never sighted are drawn but left out.
//!
//! # What they do to the lab's error
//!
//! docs/LAB.md gives each sensor's effect on the lab's worlds, measured (checked by `tests/sim_lab.rs`).
//!
//! **Determinism.** Each sensor draws from its own ChaCha8 stream of the simulation's seed (stream
//! [`GPS_STREAM`], [`COMPASS_STREAM`], …; the robot and the range-bearing sensor use stream 0), pose by pose
//! (and landmark by landmark for ranges). So adding a sensor leaves every other number of the problem
//! unchanged bit for bit, and the same seed always gives the same readings.

use super::SimError;
use crate::factors::{
    CompassFactor, Factor, GpsFactor, GyroFactor, Information, RangeFactor, range_bearing,
};
use crate::geometry::{Point2, Pose2, normalize_angle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// An absolute position fix: σ (m) of each coordinate, one fix every `every` poses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gps {
    /// Standard deviation of each coordinate of a fix, metres.
    pub sigma: f64,
    /// One fix every this many poses (at least 1), starting at pose 0.
    pub every: usize,
}

/// An absolute heading: σ (rad), one reading every `every` poses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Compass {
    /// Standard deviation of a heading reading, radians.
    pub sigma: f64,
    /// One reading every this many poses (at least 1), starting at pose 0.
    pub every: usize,
}

/// A rate gyro read once per step: σ (rad/s) of the step's mean rate, `dt` seconds per step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gyro {
    /// Standard deviation of the step's mean angular rate, rad/s (the heading change gets `sigma · dt`).
    pub sigma: f64,
    /// Duration of one step, seconds.
    pub dt: f64,
}

/// Range-only to the landmarks: σ (m) and a constant offset `bias` (m) added to every true range; with
/// `estimate_bias` the problem gets one bias variable for it (initial value 0), without it the offset is
/// unmodelled (an uncalibrated sensor).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ranges {
    /// Standard deviation of a range, metres.
    pub sigma: f64,
    /// Constant offset added to every true range, metres (either sign).
    pub bias: f64,
    /// Whether the problem estimates the offset as a bias variable (otherwise it is left unmodelled).
    pub estimate_bias: bool,
}

/// ChaCha8 stream of each sensor's noise (stream 0 is the robot's motion and range-bearing sightings).
pub const GPS_STREAM: u64 = 1;
/// ChaCha8 stream of the compass's noise.
pub const COMPASS_STREAM: u64 = 2;
/// ChaCha8 stream of the gyro's noise.
pub const GYRO_STREAM: u64 = 3;
/// ChaCha8 stream of the range sensor's noise.
pub const RANGES_STREAM: u64 = 4;

/// The name of the range bias variable in [`Problem::bias_names`](crate::graph::Problem).
pub const RANGE_BIAS_NAME: &str = "range offset (m)";

/// Gyro time steps [`Gyro::validate`] accepts (s).
pub const GYRO_DT_RANGE: std::ops::RangeInclusive<f64> = 1e-6..=1e6;

/// The largest range offset [`Ranges::validate`] accepts (m, either sign).
pub const MAX_RANGE_BIAS: f64 = 1e6;

fn check_sigma(sensor: &'static str, value: f64) -> Result<(), SimError> {
    if super::valid_sigma(value) {
        Ok(())
    } else {
        Err(SimError::SensorSigma { sensor, value })
    }
}

fn check_every(sensor: &'static str, every: usize) -> Result<(), SimError> {
    if every >= 1 {
        Ok(())
    } else {
        Err(SimError::SensorEvery { sensor })
    }
}

impl Gps {
    /// Checks σ (in [`SIGMA_RANGE`](super::SIGMA_RANGE)) and `every ≥ 1`.
    pub fn validate(&self) -> Result<(), SimError> {
        check_sigma("gps", self.sigma)?;
        check_every("gps", self.every)
    }
    /// Short description for tables: `gps 0.5m/10` (σ, one fix every 10 poses).
    pub fn label(&self) -> String {
        format!("gps {}m/{}", self.sigma, self.every)
    }
}

impl Compass {
    /// Checks σ (in [`SIGMA_RANGE`](super::SIGMA_RANGE)) and `every ≥ 1`.
    pub fn validate(&self) -> Result<(), SimError> {
        check_sigma("compass", self.sigma)?;
        check_every("compass", self.every)
    }
    /// `compass 0.02rad/5`.
    pub fn label(&self) -> String {
        format!("compass {}rad/{}", self.sigma, self.every)
    }
}

impl Gyro {
    /// Checks σ, `dt` (in [`GYRO_DT_RANGE`]) and the heading σ·dt (all σ in [`SIGMA_RANGE`](super::SIGMA_RANGE)).
    pub fn validate(&self) -> Result<(), SimError> {
        check_sigma("gyro", self.sigma)?;
        if !GYRO_DT_RANGE.contains(&self.dt) {
            return Err(SimError::GyroDt(self.dt));
        }
        // The factor's heading change has σ·Δt: that too must be a usable standard deviation.
        check_sigma("gyro (sigma times dt)", self.sigma * self.dt)
    }
    /// `gyro 0.002rad/s*1s`.
    pub fn label(&self) -> String {
        format!("gyro {}rad/s*{}s", self.sigma, self.dt)
    }
}

impl Ranges {
    /// Checks σ (in [`SIGMA_RANGE`](super::SIGMA_RANGE)) and `|bias| ≤` [`MAX_RANGE_BIAS`].
    pub fn validate(&self) -> Result<(), SimError> {
        check_sigma("ranges", self.sigma)?;
        if self.bias.abs() <= MAX_RANGE_BIAS {
            Ok(())
        } else {
            Err(SimError::RangeBias(self.bias))
        }
    }
    /// `ranges 0.1m`, `ranges 0.1m+bias 0.3m est` (estimated) or `ranges 0.1m+bias 0.3m unmodelled`.
    pub fn label(&self) -> String {
        match (self.bias != 0.0, self.estimate_bias) {
            (false, false) => format!("ranges {}m", self.sigma),
            (_, true) => format!("ranges {}m+bias {}m est", self.sigma, self.bias),
            (true, false) => format!("ranges {}m+bias {}m unmodelled", self.sigma, self.bias),
        }
    }
}

fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

fn info(sigmas: &[f64]) -> Result<Information, SimError> {
    Information::from_sigmas(sigmas).map_err(SimError::Noise)
}

/// GPS factors on the true poses `truth`.
pub(super) fn gps(g: &Gps, seed: u64, truth: &[Pose2]) -> Result<Vec<Factor>, SimError> {
    let mut r = rng(seed, GPS_STREAM);
    let information = info(&[g.sigma, g.sigma])?;
    Ok((0..truth.len())
        .step_by(g.every)
        .map(|t| {
            let x = truth[t].x + super::normal(&mut r, g.sigma);
            let y = truth[t].y + super::normal(&mut r, g.sigma);
            Factor::Gps(GpsFactor {
                pose: t,
                measurement: Point2::new(x, y),
                information,
            })
        })
        .collect())
}

/// Compass factors on the true poses.
pub(super) fn compass(c: &Compass, seed: u64, truth: &[Pose2]) -> Result<Vec<Factor>, SimError> {
    let mut r = rng(seed, COMPASS_STREAM);
    let information = info(&[c.sigma])?;
    Ok((0..truth.len())
        .step_by(c.every)
        .map(|t| {
            Factor::Compass(CompassFactor {
                pose: t,
                measurement: normalize_angle(truth[t].theta + super::normal(&mut r, c.sigma)),
                information,
            })
        })
        .collect())
}

/// Gyro factors between consecutive true poses.
pub(super) fn gyro(g: &Gyro, seed: u64, truth: &[Pose2]) -> Result<Vec<Factor>, SimError> {
    let mut r = rng(seed, GYRO_STREAM);
    let information = info(&[g.sigma * g.dt])?;
    Ok(truth
        .windows(2)
        .enumerate()
        .map(|(t, w)| {
            let turn = normalize_angle(w[1].theta - w[0].theta);
            Factor::Gyro(GyroFactor {
                i: t,
                j: t + 1,
                rate: turn / g.dt + super::normal(&mut r, g.sigma),
                dt: g.dt,
                information,
            })
        })
        .collect())
}

/// Range factors from the true poses to the world's landmarks within `[min_range, max_range]`, for the
/// landmarks that are variables (`index[m]` is the variable of world landmark `m`, `usize::MAX` if none).
/// With a bias, the factors refer to bias variable 0.
pub(super) fn ranges(
    s: &Ranges,
    seed: u64,
    truth: &[Pose2],
    landmarks: &[Point2],
    index: &[usize],
    min_range: f64,
    max_range: f64,
) -> Result<Vec<Factor>, SimError> {
    let mut r = rng(seed, RANGES_STREAM);
    let information = info(&[s.sigma])?;
    let b = s.bias;
    let bias = s.estimate_bias.then_some(0);
    let mut out = Vec::new();
    for (t, p) in truth.iter().enumerate() {
        for (m, l) in landmarks.iter().enumerate() {
            let (d, _) = range_bearing::predict(p, l);
            if !(min_range..=max_range).contains(&d) {
                continue;
            }
            // Draw before filtering, so the readings do not depend on which landmarks were sighted.
            let z = d + b + super::normal(&mut r, s.sigma);
            if index[m] != usize::MAX {
                out.push(Factor::Range(RangeFactor {
                    pose: t,
                    landmark: index[m],
                    bias,
                    scale: None,
                    range: z,
                    information,
                }));
            }
        }
    }
    Ok(out)
}
