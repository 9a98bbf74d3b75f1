//! UTIAS Multi-Robot Cooperative Localization and Mapping data (Leung, Halpern, Barfoot, Liu, IJRR 2011), one
//! robot of data set 1 (MRCLAM1), as CSV files in one folder:
//!
//! ```text
//! Odometry.csv               time,forward_velocity,angular_velocity     commands, ~67 Hz (m/s, rad/s)
//! Measurement.csv            time,subject_nb,range,bearing              sightings: barcode, m, rad
//! Barcodes.csv               subject_nb,barcode_nb                      which subject wears which barcode
//! Groundtruth.csv            time,x,y,orientation                       Vicon poses of the robot
//! Landmark_Groundtruth.csv   subject_nb,x,y,x_std_dev,y_std_dev         surveyed landmark positions
//! ```
//!
//! Measurement.csv's `subject_nb` column holds the *barcode* read by the camera, as in the original
//! `Robot1_Measurement.dat`; Barcodes.csv maps it to the subject. Subjects 1–5 are robots, 6–20 landmarks; only
//! landmark sightings are kept (the others are counted in the report's notes).
//!
//! What we build:
//!
//! - pose 0 at the start, `t₀` = the later of the first odometry and first ground-truth time, with a
//!   [`Factor::PosePrior`] at the true start (ground truth interpolated at `t₀`; the identity without ground
//!   truth), `σ = (0.01 m, 0.01 m, 0.01 rad)`;
//! - a pose at each distinct time of a kept sighting (sightings at the same time share it), and a last pose at
//!   the last odometry time;
//! - between consecutive poses a [`Factor::Between`] with the odometry integrated over the interval: each
//!   command `(v, ω)` holds from its time to the next command's, and each piece is driven along its arc
//!   exactly (`Δx = v/ω sin ωτ`, `Δy = v/ω (1 − cos ωτ)`, `Δθ = ωτ`; straight when `ωτ ≈ 0`). Its covariance
//!   grows linearly with the interval `Δt` (white noise on the velocities, a random walk on the pose):
//!   `Σ = max(Δt, 0.01 s) · diag(σx², σy², σθ²)` with per-second `σ = (0.01 m, 0.01 m, 0.05 rad)` by default
//!   ([`ReadOptions::odometry_sigmas`]);
//! - each sighting a [`Factor::RangeBearing`] with `σ_r = 0.15 m`, `σ_b = 0.02 rad` by default
//!   ([`ReadOptions::range_sigma`], [`ReadOptions::bearing_sigma`]);
//!
//! The default sigmas are the RMS residuals of MRCLAM1 at its ground truth, rounded up (figures in
//! docs/FORMAT.md); a few per cent of the ranges are outliers, so a robust kernel helps (`all:huber:1`).
//! - landmarks (ids: subject numbers) from their first sighting;
//! - truth: the Vicon pose interpolated at each pose time (`None` where the Vicon samples around it are more
//!   than 1 s apart), landmarks from Landmark_Groundtruth.csv.
//!
//! Groundtruth.csv and Landmark_Groundtruth.csv are optional; the other three are required. A barcode that
//! Barcodes.csv does not list is an error.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use super::{
    At, Builder, Format, ReadError, ReadOptions, ReadReport, Record, Track, check_time_order,
    csv_rows, read_pose_track, read_text, sibling,
};
use crate::factors::{
    BetweenFactor, Factor, Information, PosePriorFactor, RangeBearingFactor, VarKind,
};
use crate::geometry::{Point2, Pose2};
use crate::graph::Problem;

/// The robot's velocity commands: `time,forward_velocity,angular_velocity`.
pub const ODOMETRY_FILE: &str = "Odometry.csv";
/// The robot's sightings: `time,subject_nb,range,bearing` (the subject is a barcode).
pub const MEASUREMENT_FILE: &str = "Measurement.csv";
/// Which subject wears which barcode: `subject_nb,barcode_nb`.
pub const BARCODES_FILE: &str = "Barcodes.csv";
/// The robot's Vicon poses: `time,x,y,orientation`.
pub const GROUNDTRUTH_FILE: &str = "Groundtruth.csv";
/// The surveyed landmark positions: `subject_nb,x,y,x_std_dev,y_std_dev`.
pub const LANDMARK_FILE: &str = "Landmark_Groundtruth.csv";
/// The set's file names.
pub const FILES: &[&str] = &[
    ODOMETRY_FILE,
    MEASUREMENT_FILE,
    BARCODES_FILE,
    GROUNDTRUTH_FILE,
    LANDMARK_FILE,
];

/// Default odometry standard deviations per second of driving.
pub const ODOMETRY_SIGMAS: [f64; 3] = [0.01, 0.01, 0.05];
/// Default sighting standard deviations.
pub const RANGE_SIGMA: f64 = 0.15;
/// Default bearing standard deviation of a sighting, radians (the range's is [`RANGE_SIGMA`], metres).
pub const BEARING_SIGMA: f64 = 0.02;
/// Standard deviations of the prior on the start pose.
pub const START_SIGMAS: [f64; 3] = [0.01, 0.01, 0.01];
const START_INFORMATION: Information = Information::from_sigmas3_const(START_SIGMAS);
/// The shortest interval the odometry covariance is scaled with (s), so it stays invertible.
const MIN_INTERVAL: f64 = 0.01;
/// Subjects that are landmarks.
const LANDMARK_SUBJECTS: std::ops::RangeInclusive<i64> = 6..=20;

const ODOMETRY: &[&str] = &["time", "forward_velocity", "angular_velocity"];
const MEASUREMENT: &[&str] = &["time", "subject_nb", "range", "bearing"];
const BARCODES: &[&str] = &["subject_nb", "barcode_nb"];
const GROUNDTRUTH: &[&str] = &["time", "x", "y", "orientation"];
const LANDMARKS: &[&str] = &["subject_nb", "x", "y", "x_std_dev", "y_std_dev"];

/// The folder of the set `path` names (the folder itself or one of its files).
fn folder(path: &Path) -> Result<PathBuf, ReadError> {
    if path.is_dir() {
        return Ok(path.to_path_buf());
    }
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
    if FILES.contains(&name) {
        return Ok(sibling(path, ""));
    }
    Err(ReadError::new(
        path,
        0,
        "",
        format!(
            "expected the UTIAS folder or one of its files ({})",
            FILES.join(", ")
        ),
    ))
}

/// Read a UTIAS MRCLAM robot from its folder or any of its files.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<Problem, ReadError> {
    read_with_report(path, opts).map(|(p, _)| p)
}

/// One odometry command: from `time` on, drive at `v` and turn at `w`.
#[derive(Debug, Clone, Copy)]
struct Command {
    time: f64,
    v: f64,
    w: f64,
    line: usize,
}

struct Sighting {
    time: f64,
    subject: i64,
    range: f64,
    bearing: f64,
    line: usize,
}

/// The files of a robot, read.
struct Set {
    commands: Vec<Command>,
    sightings: Vec<Sighting>,
    gt: Option<Track>,
    lm_truth: Option<BTreeMap<i64, Point2>>,
}

/// Read the files (ground truth optional, noted when missing); the builder learns which files it has.
fn read_set(dir: &Path, b: &mut Builder) -> Result<Set, ReadError> {
    let file = |name: &str| dir.join(name);
    for name in [ODOMETRY_FILE, MEASUREMENT_FILE, BARCODES_FILE] {
        if !file(name).is_file() {
            return Err(ReadError::new(
                &file(name),
                0,
                "",
                format!(
                    "the UTIAS file {name} is missing (the set needs {ODOMETRY_FILE}, {MEASUREMENT_FILE} and {BARCODES_FILE})"
                ),
            ));
        }
    }
    let commands = read_odometry(&file(ODOMETRY_FILE))?;
    let barcodes = read_barcodes(&file(BARCODES_FILE))?;
    let (sightings, others) = read_measurements(&file(MEASUREMENT_FILE), &barcodes)?;
    b.add_file(&file(MEASUREMENT_FILE));
    if others > 0 {
        b.report.notes.push(format!(
            "{others} sighting(s) of robots (subjects 1-5) were left out; only landmarks 6-20 are mapped"
        ));
    }
    let gt = if file(GROUNDTRUTH_FILE).is_file() {
        b.add_file(&file(GROUNDTRUTH_FILE));
        Some(read_pose_track(&file(GROUNDTRUTH_FILE), GROUNDTRUTH)?)
    } else {
        b.report.notes.push(format!(
            "no {GROUNDTRUTH_FILE}: the start pose is the identity and poses have no truth"
        ));
        None
    };
    let lm_truth = if file(LANDMARK_FILE).is_file() {
        b.add_file(&file(LANDMARK_FILE));
        Some(read_landmarks(&file(LANDMARK_FILE))?)
    } else {
        b.report
            .notes
            .push(format!("no {LANDMARK_FILE}: landmarks have no truth"));
        None
    };
    if gt.is_some() || lm_truth.is_some() {
        b.expect_truth();
    }
    Ok(Set {
        commands,
        sightings,
        gt,
        lm_truth,
    })
}

/// Read a UTIAS MRCLAM robot, also reporting what was left out or missing.
pub fn read_with_report(
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Problem, ReadReport), ReadError> {
    let dir = folder(path)?;
    let name = dir
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "utias".into());
    let mut b = Builder::new(&dir.join(ODOMETRY_FILE), Format::Utias, "pose")
        .separate()
        .named(name);
    let set = read_set(&dir, &mut b)?;
    let sig = opts.odometry_sigmas.unwrap_or(ODOMETRY_SIGMAS);
    let sig_err = |e: crate::factors::noise::NoiseError, what: &str| {
        ReadError::new(&dir, 0, "", format!("{what} standard deviations: {e}"))
    };
    Information::from_sigmas(&sig).map_err(|e| sig_err(e, "odometry"))?;
    let rb_info = Information::from_sigmas(&[
        opts.range_sigma.unwrap_or(RANGE_SIGMA),
        opts.bearing_sigma.unwrap_or(BEARING_SIGMA),
    ])
    .map_err(|e| sig_err(e, "range and bearing"))?;
    let times = pose_times(&set);
    poses(&mut b, &set, &times, sig).map_err(|e| sig_err(e, "odometry"))?;
    for s in &set.sightings {
        let at = |field| At::new(1, s.line, field, "Measurement.csv row");
        let pose = times.partition_point(|&t| t < s.time).min(times.len() - 1);
        let f = Factor::RangeBearing(RangeBearingFactor {
            pose,
            landmark: b.slot(VarKind::Landmark, s.subject, at("subject_nb")),
            range: s.range,
            bearing: s.bearing,
            information: rb_info,
        });
        b.factor(f, at("").src);
    }
    truth(&mut b, &set, &times);
    let (mut problem, report) = b.finish()?;
    // Pose ids are 0, 1, … in time order, so the dense indices follow `times`.
    problem.pose_times = times;
    Ok((problem, report))
}

/// Pose times: the start, each sighting time after it, the end of the odometry.
fn pose_times(set: &Set) -> Vec<f64> {
    let commands = &set.commands;
    let t0 = match &set.gt {
        Some(g) => commands[0].time.max(g.times[0]),
        None => commands[0].time,
    };
    let mut times = vec![t0];
    for s in &set.sightings {
        if s.time > times[times.len() - 1] {
            times.push(s.time);
        }
    }
    let t_end = commands[commands.len() - 1].time;
    if t_end > times[times.len() - 1] {
        times.push(t_end);
    }
    times
}

/// The start pose with its prior, then a pose per time, each from the odometry integrated since the last.
fn poses(
    b: &mut Builder,
    set: &Set,
    times: &[f64],
    sig: [f64; 3],
) -> Result<(), crate::factors::noise::NoiseError> {
    let start = set.gt.as_ref().and_then(|g| g.at(times[0], 1.0));
    if set.gt.is_some() && start.is_none() {
        b.report.notes.push(
            "the ground truth has no pose at the start time: the start pose is the identity".into(),
        );
    }
    let start_at = At::new(0, set.commands[0].line, "", "Odometry.csv row");
    let mut pose = start.unwrap_or_else(Pose2::identity);
    // Every pose is new, so no id is declared twice.
    let _ = b.pose(0, pose, start_at);
    let prior = Factor::PosePrior(PosePriorFactor {
        pose: 0,
        measurement: pose,
        information: START_INFORMATION,
    });
    b.factor(prior, start_at.src);
    for k in 1..times.len() {
        let (ta, tb) = (times[k - 1], times[k]);
        let z = integrate(&set.commands, ta, tb);
        let dt = (tb - ta).max(MIN_INTERVAL);
        let information = Information::from_sigmas(&sig.map(|s| s * dt.sqrt()))?;
        // The command in force at the interval's end.
        let c = set.commands.partition_point(|c| c.time <= tb).max(1) - 1;
        let at = At::new(0, set.commands[c].line, "", "Odometry.csv row");
        pose = pose.compose(&z);
        let _ = b.pose(k as i64, pose, at);
        let f = Factor::Between(BetweenFactor::new(k - 1, k, z, information));
        b.factor(f, at.src);
    }
    Ok(())
}

/// The Vicon pose interpolated at each pose time, and the landmarks' true positions.
fn truth(b: &mut Builder, set: &Set, times: &[f64]) {
    let names = ["Groundtruth.csv", "subject_nb", "Landmark_Groundtruth.csv"];
    super::dataset::declare_truth(b, set.gt.as_ref(), times, names, set.lm_truth.as_ref());
}

/// The motion from `ta` to `tb` (`ta ≤ tb`): each command holds until the next one's time; before the first
/// command the robot stands still, after the last it keeps the last command.
fn integrate(commands: &[Command], ta: f64, tb: f64) -> Pose2 {
    let mut x = Pose2::identity();
    // The command in force at ta.
    let mut k = commands.partition_point(|c| c.time <= ta);
    let mut t = ta;
    while t < tb {
        let next = commands.get(k).map_or(tb, |c| c.time.min(tb));
        if k > 0 {
            let c = &commands[k - 1];
            x = x.compose(&arc(c.v, c.w, next - t));
        }
        t = next;
        k += 1;
    }
    x
}

/// Driving at `v` while turning at `w` for `tau` seconds, from the identity.
fn arc(v: f64, w: f64, tau: f64) -> Pose2 {
    let dth = w * tau;
    if dth.abs() < 1e-9 {
        return Pose2::new(v * tau, 0.0, dth);
    }
    let r = v / w;
    Pose2::new(r * dth.sin(), r * (1.0 - dth.cos()), dth)
}

fn read_odometry(path: &Path) -> Result<Vec<Command>, ReadError> {
    let text = read_text(path)?;
    let mut out: Vec<Command> = Vec::new();
    for (ln, fields) in csv_rows(&text, path, ODOMETRY)? {
        let r = Record::with_fields(path, ln, "an odometry row", fields, ODOMETRY)?;
        let time = r.num(0)?;
        let (v, w) = (r.coordinate(1)?, r.coordinate(2)?);
        check_time_order(&r, "time", time, out.last().map(|c| c.time))?;
        out.push(Command {
            time,
            v,
            w,
            line: ln,
        });
    }
    if out.is_empty() {
        return Err(ReadError::new(path, 0, "", "file has a header but no rows"));
    }
    Ok(out)
}

/// Barcode → subject.
fn read_barcodes(path: &Path) -> Result<HashMap<i64, i64>, ReadError> {
    let text = read_text(path)?;
    let mut out = HashMap::new();
    let mut lines: HashMap<i64, usize> = HashMap::new();
    for (ln, fields) in csv_rows(&text, path, BARCODES)? {
        let r = Record::with_fields(path, ln, "a barcode row", fields, BARCODES)?;
        let subject = r.int_id(0)?;
        let barcode = r.int_id(1)?;
        if let Some(first) = lines.insert(barcode, ln) {
            return Err(r.err(
                "barcode_nb",
                format!("barcode {barcode} is listed twice (first on line {first})"),
            ));
        }
        out.insert(barcode, subject);
    }
    Ok(out)
}

/// Landmark sightings, and how many sightings of robots were dropped.
fn read_measurements(
    path: &Path,
    barcodes: &HashMap<i64, i64>,
) -> Result<(Vec<Sighting>, usize), ReadError> {
    let text = read_text(path)?;
    let mut out = Vec::new();
    let mut others = 0;
    let mut prev = None;
    for (ln, fields) in csv_rows(&text, path, MEASUREMENT)? {
        let r = Record::with_fields(path, ln, "a measurement row", fields, MEASUREMENT)?;
        let time = r.num(0)?;
        check_time_order(&r, "time", time, prev)?;
        prev = Some(time);
        let barcode = r.int_id(1)?;
        let (range, bearing) = (r.coordinate(2)?, r.coordinate(3)?);
        if range < 0.0 {
            return Err(r.err("range", format!("range {range} is negative")));
        }
        let Some(&subject) = barcodes.get(&barcode) else {
            return Err(r.err(
                "subject_nb",
                format!("barcode {barcode} is not listed in {BARCODES_FILE}"),
            ));
        };
        if !LANDMARK_SUBJECTS.contains(&subject) {
            others += 1;
            continue;
        }
        out.push(Sighting {
            time,
            subject,
            range,
            bearing,
            line: ln,
        });
    }
    Ok((out, others))
}

fn read_landmarks(path: &Path) -> Result<BTreeMap<i64, Point2>, ReadError> {
    let text = read_text(path)?;
    let mut out = BTreeMap::new();
    let mut lines: HashMap<i64, usize> = HashMap::new();
    for (ln, fields) in csv_rows(&text, path, LANDMARKS)? {
        let r = Record::with_fields(path, ln, "a landmark row", fields, LANDMARKS)?;
        let subject = r.int_id(0)?;
        let [x, y, sx, sy] = [
            r.coordinate(1)?,
            r.coordinate(2)?,
            r.coordinate(3)?,
            r.coordinate(4)?,
        ];
        for (k, s) in [(3, sx), (4, sy)] {
            if s < 0.0 {
                return Err(r.err(LANDMARKS[k], format!("standard deviation {s} is negative")));
            }
        }
        if let Some(first) = lines.insert(subject, ln) {
            return Err(r.err(
                "subject_nb",
                format!("subject {subject} is listed twice (first on line {first})"),
            ));
        }
        out.insert(subject, Point2::new(x, y));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Pose2, b: Pose2) {
        assert!(
            (a.x - b.x).abs() < 1e-12
                && (a.y - b.y).abs() < 1e-12
                && (a.theta - b.theta).abs() < 1e-12,
            "{a:?} != {b:?}"
        );
    }

    #[test]
    fn arc_is_exact_on_a_circle() {
        // A quarter circle of radius 2.
        let w = 0.5;
        let tau = std::f64::consts::FRAC_PI_2 / w;
        close(
            arc(2.0 * w, w, tau),
            Pose2::new(2.0, 2.0, std::f64::consts::FRAC_PI_2),
        );
        close(arc(1.0, 0.0, 3.0), Pose2::new(3.0, 0.0, 0.0));
    }

    #[test]
    fn integration_splits_commands_at_the_interval_ends() {
        let c = |time, v, w| Command {
            time,
            v,
            w,
            line: 0,
        };
        let cmds = [c(1.0, 1.0, 0.0), c(2.0, 0.0, 1.0), c(3.0, 2.0, 0.0)];
        // Before the first command: standing still.
        close(integrate(&cmds, 0.0, 1.0), Pose2::identity());
        // Half of the first command.
        close(integrate(&cmds, 1.25, 1.75), Pose2::new(0.5, 0.0, 0.0));
        // Drive 1 m, turn 1 rad in place, drive 2 m for 1 s along the new heading.
        let want = Pose2::new(1.0, 0.0, 0.0)
            .compose(&Pose2::new(0.0, 0.0, 1.0))
            .compose(&Pose2::new(2.0, 0.0, 0.0));
        close(integrate(&cmds, 1.0, 4.0), want);
        // Splitting an interval composes to the whole.
        let whole = integrate(&cmds, 0.5, 3.7);
        let parts = integrate(&cmds, 0.5, 2.2).compose(&integrate(&cmds, 2.2, 3.7));
        close(whole, parts);
    }
}
