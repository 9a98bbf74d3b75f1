//! CMU "Plaza" range-only data (Djugash, Singh, Kantor, Zhang), as GTSAM distributes it, with its ground truth.
//!
//! A set is four files with a common prefix (`Plaza1`), found beside each other:
//!
//! ```text
//! Plaza1_DR.txt   time  Δs  Δθ                  odometry: distance travelled (m), heading change (rad) per step
//! Plaza1_TD.txt   time  robot_id  beacon_id  r  a range (m) from the robot to a UWB beacon
//! Plaza1_GT.csv   time,x,y,theta                ground-truth poses (RTK GPS), one row per odometry step
//! Plaza1_TL.csv   id,x,y                        true beacon positions
//! ```
//!
//! What we build:
//!
//! - pose 0 at the time of GT's first row (the first DR time when there is no GT file), then one pose per DR
//!   row at its time: `Xₖ = Xₖ₋₁ · (Δs, 0, Δθ)` (drive along the heading, then turn, as GTSAM's own example
//!   reads it), each a [`Factor::Between`] with information `diag(σx, σy, σθ)⁻²`, by default
//!   `σ = (0.02 m, 0.02 m, 0.002 rad)` per step ([`ReadOptions::odometry_sigmas`]; see below);
//! - a [`Factor::PosePrior`] on pose 0 at the true start (GT's first row), `σ = (0.01 m, 0.01 m, 0.01 rad)`;
//!   without GT the start is the identity;
//! - each range as a [`Factor::Range`] on the pose nearest in time (the odometry runs at 5 Hz, so at most 0.1 s
//!   away), information `1/σ²`, by default `σ = 0.5 m` ([`ReadOptions::range_sigma`]), each divided by
//!   [`ReadOptions::range_scale`] when one is given; ranges more than a second outside the odometry's time
//!   span are left out (counted in the report's notes);
//! - with [`ReadOptions::range_bias`] `Shared` one bias variable for all ranges, `PerBeacon` one per beacon,
//!   each starting at 0: `z = ‖m − t‖ + b + η`; with [`ReadOptions::estimate_range_scale`] one scale variable
//!   too, starting at 1: `z = s·‖m − t‖ + b + η`;
//! - beacons (landmarks, ids from TD) placed by trilateration from the dead-reckoned poses
//!   ([`crate::init`]);
//! - truth: each pose's GT interpolated at its time (GT rows share the DR times), beacons from TL.
//!
//! The GT and TL files are optional (GTSAM ships only DR and TD); DR and TD are required. A beacon that TD
//! ranges but TL (when present) does not list is an error. TD is not in time order everywhere (Plaza1 jumps
//! back 64 s at line 1989); each range is attached by its own time.
//!
//! Noise (measured on Plaza1 against its ground truth; figures in docs/FORMAT.md): the odometry's heading
//! changes match GT's, hence the small default `σθ`; the ranges carry a scale error, not a constant offset, so
//! a bias variable ([`RangeBias`]) alone cannot absorb it, while estimating the scale
//! ([`ReadOptions::estimate_range_scale`]) or giving a known one ([`ReadOptions::range_scale`]) removes it.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use super::{
    At, Builder, Format, RangeBias, ReadError, ReadOptions, ReadReport, Record, Track,
    check_time_order, csv_rows, file_stem, read_pose_track, read_text, sibling,
};
use crate::factors::{BetweenFactor, Factor, Information, PosePriorFactor, RangeFactor, VarKind};
use crate::geometry::{Point2, Pose2};
use crate::graph::Problem;

/// Default odometry standard deviations per step.
pub const ODOMETRY_SIGMAS: [f64; 3] = [0.02, 0.02, 0.002];
/// Default range standard deviation (m).
pub const RANGE_SIGMA: f64 = 0.5;
/// Standard deviations of the prior on the start pose.
pub const START_SIGMAS: [f64; 3] = [0.01, 0.01, 0.01];
const START_INFORMATION: Information = Information::from_sigmas3_const(START_SIGMAS);

const DR: &[&str] = &["time", "distance", "heading_change"];
const TD: &[&str] = &["time", "robot_id", "beacon_id", "range"];
const GT: &[&str] = &["time", "x", "y", "theta"];
const TL: &[&str] = &["id", "x", "y"];

/// Suffixes of the four files.
const SUFFIXES: [&str; 4] = ["_DR.txt", "_TD.txt", "_GT.csv", "_TL.csv"];

/// Whether a file name is a Plaza odometry file (`*_DR.txt`).
pub fn is_dr_name(name: &str) -> bool {
    name.len() > SUFFIXES[0].len() && name.ends_with(SUFFIXES[0])
}

/// The `*_DR.txt` files in a folder, sorted.
pub fn dr_files(dir: &Path) -> Result<Vec<PathBuf>, ReadError> {
    let entries = std::fs::read_dir(dir)
        .map_err(|e| ReadError::new(dir, 0, "", format!("cannot list folder: {e}")))?;
    let mut out = Vec::new();
    for e in entries.flatten() {
        let p = e.path();
        if p.is_file()
            && p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(is_dr_name)
        {
            out.push(p);
        }
    }
    out.sort();
    Ok(out)
}

/// The four paths of the set `path` names: a folder holding one `*_DR.txt`, or any of the set's files.
pub fn files(path: &Path) -> Result<[PathBuf; 4], ReadError> {
    let dr = if path.is_dir() {
        let found = dr_files(path)?;
        match found.len() {
            1 => found[0].clone(),
            0 => {
                return Err(ReadError::new(
                    path,
                    0,
                    "",
                    "no Plaza odometry file '*_DR.txt' in this folder",
                ));
            }
            _ => {
                let names: Vec<String> = found
                    .iter()
                    .filter_map(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
                    .collect();
                return Err(ReadError::new(
                    path,
                    0,
                    "",
                    format!(
                        "several Plaza odometry files in this folder ({}): name one of them",
                        names.join(", ")
                    ),
                ));
            }
        }
    } else {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let Some(prefix) = SUFFIXES.iter().find_map(|s| name.strip_suffix(s)) else {
            return Err(ReadError::new(
                path,
                0,
                "",
                "expected a Plaza file named PREFIX_DR.txt (or _TD.txt, _GT.csv, _TL.csv), or its folder",
            ));
        };
        sibling(path, &format!("{prefix}{}", SUFFIXES[0]))
    };
    let name = dr.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let prefix = name.strip_suffix(SUFFIXES[0]).unwrap_or(name).to_string();
    let f = |k: usize| sibling(&dr, &format!("{prefix}{}", SUFFIXES[k]));
    Ok([f(0), f(1), f(2), f(3)])
}

/// Read a Plaza set from its folder or any of its files.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<Problem, ReadError> {
    read_with_report(path, opts).map(|(p, _)| p)
}

/// The files of a set, read.
struct Set {
    odometry: Vec<(usize, f64, f64, f64)>,
    ranges: Vec<RangeRow>,
    gt: Option<Track>,
    tl: Option<BTreeMap<i64, Point2>>,
}

/// Read the four files (GT and TL optional, noted when missing); the builder learns which files it has.
fn read_set(paths: &[PathBuf; 4], b: &mut Builder) -> Result<Set, ReadError> {
    let [dr_path, td_path, gt_path, tl_path] = paths;
    let missing = |p: &Path, what: &str| {
        ReadError::new(
            p,
            0,
            "",
            format!("the Plaza {what} file is missing (it belongs beside the odometry file)"),
        )
    };
    if !dr_path.is_file() {
        return Err(missing(dr_path, "odometry (_DR.txt)"));
    }
    if !td_path.is_file() {
        return Err(missing(td_path, "range (_TD.txt)"));
    }
    let odometry = read_dr(dr_path)?;
    let ranges = read_td(td_path)?;
    b.add_file(td_path);
    let gt = if gt_path.is_file() {
        b.add_file(gt_path);
        Some(read_pose_track(gt_path, GT)?)
    } else {
        b.report.notes.push(format!(
            "no ground-truth file {}: the start pose is the identity and poses have no truth",
            gt_path.display()
        ));
        None
    };
    let tl = if tl_path.is_file() {
        b.add_file(tl_path);
        Some(read_tl(tl_path)?)
    } else {
        b.report.notes.push(format!(
            "no beacon file {}: beacons have no truth",
            tl_path.display()
        ));
        None
    };
    if gt.is_some() || tl.is_some() {
        b.expect_truth();
    }
    if let Some(tl) = &tl
        && let Some(r) = ranges.iter().find(|r| !tl.contains_key(&r.beacon))
    {
        return Err(ReadError::new(
            td_path,
            r.line,
            "beacon_id",
            format!(
                "beacon {} is not listed in {}",
                r.beacon,
                tl_path.file_name().unwrap_or_default().to_string_lossy()
            ),
        ));
    }
    Ok(Set {
        odometry,
        ranges,
        gt,
        tl,
    })
}

/// The information of a step and of a range, and the range scale, from the options or the defaults.
fn noise(
    opts: &ReadOptions,
    paths: &[PathBuf; 4],
) -> Result<(Information, Information, f64), ReadError> {
    let sig = opts.odometry_sigmas.unwrap_or(ODOMETRY_SIGMAS);
    let odo_info = Information::from_sigmas(&sig).map_err(|e| {
        ReadError::new(
            &paths[0],
            0,
            "",
            format!("odometry standard deviations: {e}"),
        )
    })?;
    let range_sigma = opts.range_sigma.unwrap_or(RANGE_SIGMA);
    let range_info = Information::scalar(range_sigma)
        .map_err(|e| ReadError::new(&paths[1], 0, "", format!("range standard deviation: {e}")))?;
    let scale = opts.range_scale.unwrap_or(1.0);
    if !(scale.is_finite() && scale > 0.0) {
        return Err(ReadError::new(
            &paths[1],
            0,
            "",
            format!("range scale {scale} is not positive and finite"),
        ));
    }
    Ok((odo_info, range_info, scale))
}

/// Read a Plaza set, also reporting what was left out or missing.
pub fn read_with_report(
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Problem, ReadReport), ReadError> {
    let paths = files(path)?;
    let stem = file_stem(&paths[0]);
    let name = stem.strip_suffix("_DR").map(str::to_string).unwrap_or(stem);
    let mut b = Builder::new(&paths[0], Format::Plaza, "_DR.txt row")
        .separate()
        .named(name);
    b.report.format = Format::Plaza;
    let set = read_set(&paths, &mut b)?;
    let (odo_info, range_info, scale) = noise(opts, &paths)?;
    let times = poses(&mut b, &set, odo_info)?;
    let calibration = calibration(&mut b, &set, opts, &paths[1])?;
    let mut outside = 0;
    let (t0, last) = (times[0], times[times.len() - 1]);
    for r in &set.ranges {
        if r.time < t0 - 1.0 || r.time > last + 1.0 {
            outside += 1;
            continue;
        }
        let at = |field| At::new(1, r.line, field, "_TD.txt row");
        let landmark = b.slot(VarKind::Landmark, r.beacon, at("beacon_id"));
        let bias = match opts.range_bias {
            RangeBias::None => None,
            RangeBias::Shared => Some(0),
            RangeBias::PerBeacon => Some(r.beacon),
        };
        let f = Factor::Range(RangeFactor {
            pose: nearest(&times, r.time),
            landmark,
            bias: bias.map(|id| b.slot(VarKind::Bias, id, at("beacon_id"))),
            scale: calibration.map(|id| b.slot(VarKind::Bias, id, at("range"))),
            range: r.range / scale,
            information: range_info,
        });
        b.factor(f, at("").src);
    }
    if outside > 0 {
        b.report.notes.push(format!(
            "{outside} range(s) more than 1 s outside the odometry's time span were left out"
        ));
    }
    truth(&mut b, &set, &times);
    let (mut problem, mut report) = b.finish()?;
    // Pose ids are 0, 1, … in time order, so the dense indices follow `times`.
    problem.pose_times = times;
    // The anchor takes the ground truth's first heading; a log whose heading convention disagrees with its
    // own direction of travel would turn the whole map (see io::anchor).
    if let Some(note) = super::anchor::reanchor_if_turned(
        &mut problem,
        super::anchor::DEFAULT_METRES,
        super::anchor::DEFAULT_TOLERANCE,
    ) {
        report.notes.push(note);
    }
    Ok((problem, report))
}

/// Pose 0 at the true start (or the identity) with its prior, then a pose per odometry row; their times.
fn poses(b: &mut Builder, set: &Set, odo_info: Information) -> Result<Vec<f64>, ReadError> {
    let start = set.gt.as_ref().and_then(|g| g.poses.first().copied());
    let (t0, start_at) = match &set.gt {
        Some(g) => (g.times[0], At::new(2, g.lines[0], "", "_GT.csv row")),
        None => (set.odometry[0].1, At::new(0, 0, "", "start")),
    };
    let mut times = Vec::with_capacity(set.odometry.len() + 1);
    times.push(t0);
    let mut pose = start.unwrap_or_else(Pose2::identity);
    b.pose(0, pose, start_at)?;
    let prior = Factor::PosePrior(PosePriorFactor {
        pose: 0,
        measurement: pose,
        information: START_INFORMATION,
    });
    b.factor(prior, start_at.src);
    for (k, &(ln, t, ds, dth)) in set.odometry.iter().enumerate() {
        let z = Pose2::new(ds, 0.0, dth);
        pose = pose.compose(&z);
        times.push(t);
        let at = At::new(0, ln, "", "_DR.txt row");
        let j = b.pose(k as i64 + 1, pose, at)?;
        let f = Factor::Between(BetweenFactor::new(k, j, z, odo_info));
        b.factor(f, at.src);
    }
    Ok(times)
}

/// The range offsets (ids: 0 shared, or the beacon ids) and the scale's id, declared in ascending id order.
fn calibration(
    b: &mut Builder,
    set: &Set,
    opts: &ReadOptions,
    td_path: &Path,
) -> Result<Option<i64>, ReadError> {
    let at = At::new(1, 0, "", "_TD.txt");
    let beacons: BTreeSet<i64> = set.ranges.iter().map(|r| r.beacon).collect();
    let mut next = 0;
    match opts.range_bias {
        RangeBias::None => {}
        RangeBias::Shared => {
            b.bias(0, 0.0, "range bias (all beacons)".to_string(), at)?;
            next = 1;
        }
        RangeBias::PerBeacon => {
            for &id in &beacons {
                b.bias(id, 0.0, format!("range bias of beacon {id}"), at)?;
                // The scale's id follows the largest beacon id; an id at the top of i64 leaves no room.
                next = id.checked_add(1).ok_or_else(|| {
                    let row = set
                        .ranges
                        .iter()
                        .find(|r| r.beacon == id)
                        .map_or(0, |r| r.line);
                    ReadError::new(
                        td_path,
                        row,
                        "beacon_id",
                        format!("beacon id {id} is too large (at most {})", i64::MAX - 1),
                    )
                })?;
            }
        }
    }
    // One scale shared by every range (the ranging hardware's clock or speed-of-light calibration), after the
    // offsets, starting at 1.
    if !opts.estimate_range_scale {
        return Ok(None);
    }
    b.bias(next, 1.0, "range scale (all beacons)".to_string(), at)?;
    Ok(Some(next))
}

/// Each pose's GT interpolated at its time (GT rows share the DR times; allow for a missing row or two), and
/// the beacons from TL.
fn truth(b: &mut Builder, set: &Set, times: &[f64]) {
    let names = ["_GT.csv", "id", "_TL.csv"];
    super::dataset::declare_truth(b, set.gt.as_ref(), times, names, set.tl.as_ref());
}

/// The index of the time nearest `t` in the sorted `times`.
fn nearest(times: &[f64], t: f64) -> usize {
    let k = times.partition_point(|&s| s < t);
    if k == 0 {
        0
    } else if k == times.len() || t - times[k - 1] <= times[k] - t {
        k - 1
    } else {
        k
    }
}

/// Whitespace-separated number rows (DR, TD): line number and fields.
fn number_rows(text: &str) -> impl Iterator<Item = (usize, Vec<&str>)> {
    super::lines(text).filter_map(|(n, l)| {
        let f: Vec<&str> = l.split_whitespace().collect();
        (!f.is_empty() && !f[0].starts_with('#')).then_some((n, f))
    })
}

/// DR rows: (line, time, Δs, Δθ).
fn read_dr(path: &Path) -> Result<Vec<(usize, f64, f64, f64)>, ReadError> {
    let text = read_text(path)?;
    let mut out = Vec::new();
    let mut prev = None;
    for (ln, fields) in number_rows(&text) {
        let r = Record::with_fields(path, ln, "an odometry row", fields, DR)?;
        let t = r.num(0)?;
        let (ds, dth) = (r.coordinate(1)?, r.coordinate(2)?);
        check_time_order(&r, "time", t, prev)?;
        prev = Some(t);
        out.push((ln, t, ds, dth));
    }
    if out.is_empty() {
        return Err(ReadError::new(
            path,
            0,
            "",
            "file is empty: no odometry rows (time distance heading_change)",
        ));
    }
    Ok(out)
}

struct RangeRow {
    line: usize,
    time: f64,
    beacon: i64,
    range: f64,
}

fn read_td(path: &Path) -> Result<Vec<RangeRow>, ReadError> {
    let text = read_text(path)?;
    let mut out = Vec::new();
    // Plaza1_TD.txt is not in time order everywhere (it jumps back 64 s at line 1989); each range is attached
    // by its own time, so order does not matter here.
    for (ln, fields) in number_rows(&text) {
        let r = Record::with_fields(path, ln, "a range row", fields, TD)?;
        let time = r.num(0)?;
        r.int_id(1)?;
        let beacon = r.int_id(2)?;
        let range = r.coordinate(3)?;
        if range < 0.0 {
            return Err(r.err("range", format!("range {range} is negative")));
        }
        out.push(RangeRow {
            line: ln,
            time,
            beacon,
            range,
        });
    }
    if out.is_empty() {
        return Err(ReadError::new(
            path,
            0,
            "",
            "file is empty: no range rows (time robot_id beacon_id range)",
        ));
    }
    Ok(out)
}

fn read_tl(path: &Path) -> Result<BTreeMap<i64, Point2>, ReadError> {
    let text = read_text(path)?;
    let mut out = BTreeMap::new();
    let mut lines = HashMap::new();
    for (ln, fields) in csv_rows(&text, path, TL)? {
        let r = Record::with_fields(path, ln, "a beacon row", fields, TL)?;
        let id = r.int_id(0)?;
        let [x, y] = [r.coordinate(1)?, r.coordinate(2)?];
        if let Some(first) = lines.insert(id, ln) {
            return Err(r.err(
                "id",
                format!("beacon {id} is listed twice (first on line {first})"),
            ));
        }
        out.insert(id, Point2::new(x, y));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_picks_the_closest_time() {
        let t = [0.0, 1.0, 2.0];
        assert_eq!(nearest(&t, -5.0), 0);
        assert_eq!(nearest(&t, 0.4), 0);
        assert_eq!(nearest(&t, 0.6), 1);
        assert_eq!(nearest(&t, 1.5), 1);
        assert_eq!(nearest(&t, 9.0), 2);
    }

    #[test]
    fn names() {
        assert!(is_dr_name("Plaza1_DR.txt"));
        assert!(!is_dr_name("_DR.txt"));
        assert!(!is_dr_name("Plaza1_TD.txt"));
    }
}
