//! The Freiburg robot-mapping course's simulated data (Stachniss, Grisetti): `sensor_data.dat` with the true
//! landmark positions in `world.dat` beside it.
//!
//! ```text
//! sensor_data.dat   ODOMETRY r1 t r2          one step: rotate r1 (rad), translate t (m), rotate r2 (rad)
//!                   SENSOR id range bearing   a landmark seen after that step (m, rad from the heading)
//! world.dat         id x y                    true landmark positions (no tag)
//! ```
//!
//! What we build:
//!
//! - pose 0 at the identity, held fixed ([`Problem::fixed`]), as the course's robot starts at the origin;
//! - one pose per `ODOMETRY` line, `Xₖ = Xₖ₋₁ · (t cos r1, t sin r1, r1 + r2)`, as a [`Factor::Between`] with
//!   information `diag(σx, σy, σθ)⁻²`, by default `σ = (0.05 m, 0.05 m, 0.02 rad)` per step
//!   ([`ReadOptions::odometry_sigmas`]);
//! - each `SENSOR` line a [`Factor::RangeBearing`] on the pose of the step it follows (pose 0 before the first
//!   step), `σ_r = 0.1 m`, `σ_b = 0.035 rad` by default ([`ReadOptions::range_sigma`],
//!   [`ReadOptions::bearing_sigma`]);
//! - landmarks (the file's ids) from their first sighting; truth from `world.dat` (no pose truth).
//!
//! `world.dat` is optional; when present, a sighting of an id it does not list is an error. Ranges may be
//! slightly negative (the simulator adds unclipped Gaussian noise) and are kept as they are.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use super::{
    At, Builder, Format, ReadError, ReadOptions, ReadReport, Record, first_token, read_text,
    sibling,
};
use crate::factors::{BetweenFactor, Factor, Information, RangeBearingFactor, VarKind};
use crate::geometry::{Point2, Pose2};
use crate::graph::Problem;

/// The sightings and odometry file: `ODOMETRY` and `SENSOR` lines.
pub const SENSOR_FILE: &str = "sensor_data.dat";
/// The true landmark positions, read from beside the sensor file.
pub const WORLD_FILE: &str = "world.dat";

/// Default odometry standard deviations per step.
pub const ODOMETRY_SIGMAS: [f64; 3] = [0.05, 0.05, 0.02];
/// Default sighting standard deviations.
pub const RANGE_SIGMA: f64 = 0.1;
/// Default bearing standard deviation of a sighting, radians (the range's is [`RANGE_SIGMA`], metres).
pub const BEARING_SIGMA: f64 = 0.035;

const ODOMETRY: &[&str] = &["r1", "t", "r2"];
const SENSOR: &[&str] = &["id", "range", "bearing"];
const WORLD: &[&str] = &["id", "x", "y"];

/// Read the course data from `sensor_data.dat` (or any file of that format) or its folder.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<Problem, ReadError> {
    read_with_report(path, opts).map(|(p, _)| p)
}

/// The information of a step and of a sighting, from the options or the defaults.
fn noise(opts: &ReadOptions, sensor: &Path) -> Result<(Information, Information), ReadError> {
    let sig = opts.odometry_sigmas.unwrap_or(ODOMETRY_SIGMAS);
    let sig_err = |e: crate::factors::noise::NoiseError, what: &str| {
        ReadError::new(sensor, 0, "", format!("{what} standard deviations: {e}"))
    };
    let odo = Information::from_sigmas(&sig).map_err(|e| sig_err(e, "odometry"))?;
    let rb = Information::from_sigmas(&[
        opts.range_sigma.unwrap_or(RANGE_SIGMA),
        opts.bearing_sigma.unwrap_or(BEARING_SIGMA),
    ])
    .map_err(|e| sig_err(e, "range and bearing"))?;
    Ok((odo, rb))
}

/// Read the course data, also reporting a missing `world.dat`.
pub fn read_with_report(
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Problem, ReadReport), ReadError> {
    let sensor: PathBuf = if path.is_dir() {
        path.join(SENSOR_FILE)
    } else {
        path.to_path_buf()
    };
    let world_path = sibling(&sensor, WORLD_FILE);
    let mut b = Builder::new(&sensor, Format::Freiburg, "ODOMETRY").separate();
    let world = if world_path.is_file() {
        b.add_file(&world_path);
        b.expect_truth();
        Some(read_world(&world_path)?)
    } else {
        b.report.notes.push(format!(
            "no {WORLD_FILE} beside {}: landmarks have no truth",
            sensor.display()
        ));
        None
    };
    let text = read_text(&sensor)?;
    let (odo_info, rb_info) = noise(opts, &sensor)?;
    let sightings = steps(&mut b, &sensor, &text, odo_info, world.as_ref())?;
    for (ln, pose, id, range, bearing) in sightings {
        let landmark = b.slot(VarKind::Landmark, id, At::new(0, ln, "id", "SENSOR"));
        let f = Factor::RangeBearing(RangeBearingFactor {
            pose,
            landmark,
            range,
            bearing,
            information: rb_info,
        });
        b.factor(f, At::new(0, ln, "", "SENSOR").src);
    }
    for (id, p) in world.iter().flatten() {
        if b.has(VarKind::Landmark, *id) {
            b.truth(
                VarKind::Landmark,
                *id,
                [p.x, p.y, 0.0],
                At::new(1, 0, "id", WORLD_FILE),
            );
        }
    }
    b.finish()
}

/// A `SENSOR` line as read: (line, pose, landmark id, range, bearing).
type Sighting = (usize, usize, i64, f64, f64);

/// Pose 0 at the origin, held fixed, and a pose per `ODOMETRY` step; the sightings, to be added after the
/// steps in file order.
fn steps(
    b: &mut Builder,
    sensor: &Path,
    text: &str,
    odo_info: Information,
    world: Option<&BTreeMap<i64, Point2>>,
) -> Result<Vec<Sighting>, ReadError> {
    let mut pose = Pose2::identity();
    let mut k = b.pose(0, pose, At::new(0, 0, "", "start"))?;
    b.fix(0, At::new(0, 0, "", "start"));
    let mut sightings = Vec::new();
    let mut any = false;
    for (ln, line) in super::lines(text) {
        let Some(tag) = first_token(line) else {
            continue;
        };
        any = true;
        match tag {
            "ODOMETRY" => {
                let r = Record::fixed(sensor, ln, line, ODOMETRY)?;
                let [r1, t, r2] = r.coordinates(0)?;
                let z = Pose2::new(t * r1.cos(), t * r1.sin(), r1 + r2);
                pose = pose.compose(&z);
                let at = At::new(0, ln, "", "ODOMETRY");
                let j = b.pose(k as i64 + 1, pose, at)?;
                let f = Factor::Between(BetweenFactor::new(k, j, z, odo_info));
                b.factor(f, at.src);
                k = j;
            }
            "SENSOR" => sightings.push(sighting(
                &Record::fixed(sensor, ln, line, SENSOR)?,
                k,
                world,
            )?),
            _ => {
                let msg = format!(
                    "unknown tag '{}': the course's sensor data has only ODOMETRY r1 t r2 and SENSOR id range \
                     bearing lines",
                    super::clip(tag)
                );
                return Err(ReadError::new(sensor, ln, "tag", msg));
            }
        }
    }
    if !any {
        let msg = "file is empty: no ODOMETRY and no SENSOR lines";
        return Err(ReadError::new(sensor, 0, "", msg));
    }
    Ok(sightings)
}

/// A `SENSOR id range bearing` line after pose `pose`: (line, pose, id, range, bearing).
fn sighting(
    r: &Record,
    pose: usize,
    world: Option<&BTreeMap<i64, Point2>>,
) -> Result<Sighting, ReadError> {
    let id = r.id(0)?;
    // The simulator adds Gaussian noise to the true range without clipping: where the robot passes over a
    // landmark the range can be slightly negative (line 1541: −0.035 m). The residual ‖m − t‖ − z treats it as
    // the noisy measurement it is.
    let [range, bearing] = r.coordinates(1)?;
    if let Some(w) = world
        && !w.contains_key(&id)
    {
        return Err(r.err("id", format!("landmark {id} is not listed in {WORLD_FILE}")));
    }
    Ok((r.line, pose, id, range, bearing))
}

fn read_world(path: &Path) -> Result<BTreeMap<i64, Point2>, ReadError> {
    let text = read_text(path)?;
    let mut out = BTreeMap::new();
    let mut lines: HashMap<i64, usize> = HashMap::new();
    for (n, line) in super::lines(&text) {
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.is_empty() || fields[0].starts_with('#') {
            continue;
        }
        let r = Record::with_fields(path, n, "a landmark row", fields, WORLD)?;
        let id = r.id(0)?;
        let [x, y] = r.coordinates(1)?;
        if let Some(first) = lines.insert(id, n) {
            return Err(r.err(
                "id",
                format!("landmark {id} is listed twice (first on line {first})"),
            ));
        }
        out.insert(id, Point2::new(x, y));
    }
    if out.is_empty() {
        return Err(ReadError::new(
            path,
            0,
            "",
            "file is empty: no landmark rows (id x y)",
        ));
    }
    Ok(out)
}
