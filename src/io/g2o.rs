//! g2o's text format, 2D types, plus the lab's `GRAPHSLAM_*` extension tags (docs/FORMAT.md has every field).
//!
//! ```text
//! VERTEX_SE2 id x y θ                                   a pose
//! VERTEX_XY id x y                                      a landmark
//! EDGE_SE2 i j dx dy dθ I11 I12 I13 I22 I23 I33         Xⱼ seen from Xᵢ            → Factor::Between
//! EDGE_SE2_XY pose landmark x y I11 I12 I22             landmark in the pose frame → Factor::Point
//! EDGE_PRIOR_SE2 pose x y θ I11 I12 I13 I22 I23 I33     absolute pose              → Factor::PosePrior
//! EDGE_PRIOR_XY landmark x y I11 I12 I22                absolute landmark          → Factor::LandmarkPrior
//! EDGE_PRIOR_SE2_XY pose x y I11 I12 I22                absolute position (GPS)    → Factor::Gps
//! EDGE_BEARING_SE2_XY pose landmark bearing I11         bearing only               → Factor::Bearing
//! FIX id [id …]                                         poses held fixed
//! GRAPHSLAM_CONTROL i j ds dθ I11 I12 I13 I22 I23 I33   control u, info R⁻¹        → Factor::Odometry
//! GRAPHSLAM_RANGE_BEARING pose landmark range bearing I11 I12 I22   info Q⁻¹       → Factor::RangeBearing
//! GRAPHSLAM_COMPASS pose θ I11                          absolute heading           → Factor::Compass
//! GRAPHSLAM_GYRO i j rate dt I11                        heading change rate·dt     → Factor::Gyro
//! GRAPHSLAM_RANGE pose landmark range I11               range only                 → Factor::Range
//! GRAPHSLAM_RANGE_BIASED pose landmark bias range I11   range plus a bias variable → Factor::Range
//! GRAPHSLAM_RANGE_SCALED pose landmark scale range I11  range times a scale variable → Factor::Range
//! GRAPHSLAM_RANGE_AFFINE pose landmark bias scale range I11   scale·range + bias   → Factor::Range
//! GRAPHSLAM_BIAS id value [name …]                      a bias variable (own id space)
//! GRAPHSLAM_TRUTH_SE2 id x y θ  /  GRAPHSLAM_TRUTH_XY id x y                      → Problem::truth
//! GRAPHSLAM_LAB_NOISE σx σy σθ σrange σbearing                                     → ReadReport::lab_noise
//! ```
//!
//! Information matrices are given as their upper triangle, row by row (g2o's order). `EDGE_PRIOR_SE2`,
//! `EDGE_PRIOR_XY`, `EDGE_PRIOR_SE2_XY` and `EDGE_BEARING_SE2_XY` are the names g2o's `types_slam2d`
//! registers for `EdgeSE2Prior`, `EdgeXYPrior`, `EdgeSE2XYPrior` and `EdgeSE2PointXYBearing`;
//! `EDGE_SE2_PRIOR` is accepted as an alias on reading. The writer emits every factor kind, the biases, the
//! truth and the noise, so writing and reading back gives the same [`Problem`] bit for bit (floats are written
//! with `{}`, the shortest text that parses back to the same value). g2o itself skips the `GRAPHSLAM_*` lines
//! with a warning, so a written file still loads there.

use std::io::Write;
use std::path::Path;

use super::{
    Builder, Format, Measurement, ReadError, ReadOptions, ReadReport, Record, first_token, invalid,
    read_text, write_ids, write_line,
};
use crate::factors::odometry::Control;
use crate::factors::{Factor, Information};
use crate::geometry::{Point2, Pose2};
use crate::graph::{Problem, Values};
use crate::sim::LabNoise;

const VERTEX_SE2: &[&str] = &["id", "x", "y", "theta"];
const VERTEX_XY: &[&str] = &["id", "x", "y"];
const EDGE_SE2: &[&str] = &[
    "i", "j", "dx", "dy", "dtheta", "I11", "I12", "I13", "I22", "I23", "I33",
];
const EDGE_SE2_XY: &[&str] = &["pose", "landmark", "x", "y", "I11", "I12", "I22"];
const EDGE_PRIOR_SE2: &[&str] = &[
    "pose", "x", "y", "theta", "I11", "I12", "I13", "I22", "I23", "I33",
];
const EDGE_PRIOR_XY: &[&str] = &["landmark", "x", "y", "I11", "I12", "I22"];
const CONTROL: &[&str] = &[
    "i", "j", "ds", "dtheta", "I11", "I12", "I13", "I22", "I23", "I33",
];
const RANGE_BEARING: &[&str] = &["pose", "landmark", "range", "bearing", "I11", "I12", "I22"];
const TRUTH_SE2: &[&str] = &["id", "x", "y", "theta"];
const TRUTH_XY: &[&str] = &["id", "x", "y"];
const LAB_NOISE: &[&str] = &[
    "sigma_x",
    "sigma_y",
    "sigma_theta",
    "sigma_range",
    "sigma_bearing",
];

const GPS: &[&str] = &["pose", "x", "y", "I11", "I12", "I22"];
const BEARING: &[&str] = &["pose", "landmark", "bearing", "I11"];
const COMPASS: &[&str] = &["pose", "theta", "I11"];
const GYRO: &[&str] = &["i", "j", "rate", "dt", "I11"];
const RANGE: &[&str] = &["pose", "landmark", "range", "I11"];
const RANGE_BIASED: &[&str] = &["pose", "landmark", "bias", "range", "I11"];
const RANGE_SCALED: &[&str] = &["pose", "landmark", "scale", "range", "I11"];
const RANGE_AFFINE: &[&str] = &["pose", "landmark", "bias", "scale", "range", "I11"];

const INFO3: &str = "I11 I12 I13 I22 I23 I33, the upper triangle row by row";
const INFO2: &str = "I11 I12 I22";
const INFO1: &str = "I11";

/// A 1×1 information matrix.
fn info1(v: f64) -> Result<Information, crate::factors::noise::NoiseError> {
    Information::new(1, [[v, 0.0, 0.0], [0.0; 3], [0.0; 3]])
}

/// Every tag this reader understands.
pub const TAGS: &[&str] = &[
    "VERTEX_SE2",
    "VERTEX_XY",
    "EDGE_SE2",
    "EDGE_SE2_XY",
    "EDGE_PRIOR_SE2",
    "EDGE_SE2_PRIOR",
    "EDGE_PRIOR_XY",
    "FIX",
    "EDGE_PRIOR_SE2_XY",
    "EDGE_BEARING_SE2_XY",
    "GRAPHSLAM_CONTROL",
    "GRAPHSLAM_RANGE_BEARING",
    "GRAPHSLAM_COMPASS",
    "GRAPHSLAM_GYRO",
    "GRAPHSLAM_RANGE",
    "GRAPHSLAM_RANGE_BIASED",
    "GRAPHSLAM_RANGE_SCALED",
    "GRAPHSLAM_RANGE_AFFINE",
    "GRAPHSLAM_BIAS",
    "GRAPHSLAM_TRUTH_SE2",
    "GRAPHSLAM_TRUTH_XY",
    "GRAPHSLAM_LAB_NOISE",
];

/// Whether `tag` is one this reader understands.
pub fn is_known_tag(tag: &str) -> bool {
    TAGS.contains(&tag)
}

/// Read a g2o file.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<Problem, ReadError> {
    read_with_report(path, opts).map(|(p, _)| p)
}

/// Read a g2o file, also reporting skipped lines and implied vertices.
pub fn read_with_report(
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Problem, ReadReport), ReadError> {
    parse_str(&read_text(path)?, path, opts)
}

/// Parse g2o text; `file` names it in errors and gives [`Problem::name`] (its stem).
pub fn parse_str(
    text: &str,
    file: &Path,
    opts: &ReadOptions,
) -> Result<(Problem, ReadReport), ReadError> {
    let mut b = Builder::new(file, Format::G2o, "VERTEX_SE2 or VERTEX_XY");
    for (n, line) in text.lines().enumerate() {
        let ln = n + 1;
        let Some(tag) = first_token(line) else {
            continue;
        };
        match tag {
            "VERTEX_SE2" => {
                let r = Record::fixed(file, ln, line, VERTEX_SE2)?;
                let [x, y, t] = r.nums(1)?;
                b.pose_vertex(&r, 0, Pose2::new(x, y, t))?;
            }
            "VERTEX_XY" => {
                let r = Record::fixed(file, ln, line, VERTEX_XY)?;
                let [x, y] = r.nums(1)?;
                b.landmark_vertex(&r, 0, Point2::new(x, y))?;
            }
            "EDGE_SE2" => {
                let r = Record::fixed(file, ln, line, EDGE_SE2)?;
                let (i, j) = (r.end(0)?, r.end(1)?);
                let [dx, dy, dt] = r.nums(2)?;
                let info = r.info(Information::from_upper3(r.nums(5)?), INFO3)?;
                b.edge(
                    &r,
                    i,
                    Some(j),
                    Measurement::Between(Pose2::new(dx, dy, dt)),
                    info,
                )?;
            }
            "EDGE_SE2_XY" => {
                let r = Record::fixed(file, ln, line, EDGE_SE2_XY)?;
                let (p, l) = (r.end(0)?, r.end(1)?);
                let [x, y] = r.nums(2)?;
                let info = r.info(Information::from_upper2(r.nums(4)?), INFO2)?;
                b.edge(&r, p, Some(l), Measurement::Point(Point2::new(x, y)), info)?;
            }
            "EDGE_PRIOR_SE2" | "EDGE_SE2_PRIOR" => {
                let r = Record::fixed(file, ln, line, EDGE_PRIOR_SE2)?;
                let p = r.end(0)?;
                let [x, y, t] = r.nums(1)?;
                let info = r.info(Information::from_upper3(r.nums(4)?), INFO3)?;
                b.edge(
                    &r,
                    p,
                    None,
                    Measurement::PosePrior(Pose2::new(x, y, t)),
                    info,
                )?;
            }
            "EDGE_PRIOR_XY" => {
                let r = Record::fixed(file, ln, line, EDGE_PRIOR_XY)?;
                let l = r.end(0)?;
                let [x, y] = r.nums(1)?;
                let info = r.info(Information::from_upper2(r.nums(3)?), INFO2)?;
                b.edge(
                    &r,
                    l,
                    None,
                    Measurement::LandmarkPrior(Point2::new(x, y)),
                    info,
                )?;
            }
            "FIX" => {
                // Any number of ids: checked here rather than against a fixed field list.
                let fields: Vec<&str> = line.split_whitespace().skip(1).collect();
                let r = Record {
                    file,
                    line: ln,
                    tag,
                    fields: fields.clone(),
                    names: &[],
                };
                if fields.is_empty() {
                    return Err(r.err("id", "truncated line: FIX names at least one vertex id"));
                }
                for s in fields {
                    let id = s
                        .parse::<i64>()
                        .map_err(|_| r.err("id", format!("'{s}' is not an integer vertex id")))?;
                    b.fix(&r, super::EndRef { id, field: "id" });
                }
            }
            "GRAPHSLAM_CONTROL" => {
                let r = Record::fixed(file, ln, line, CONTROL)?;
                let (i, j) = (r.end(0)?, r.end(1)?);
                let [ds, dtheta] = r.nums(2)?;
                let info = r.info(Information::from_upper3(r.nums(4)?), INFO3)?;
                b.edge(
                    &r,
                    i,
                    Some(j),
                    Measurement::Odometry(Control { ds, dtheta }),
                    info,
                )?;
            }
            "GRAPHSLAM_RANGE_BEARING" => {
                let r = Record::fixed(file, ln, line, RANGE_BEARING)?;
                let (p, l) = (r.end(0)?, r.end(1)?);
                let [range, bearing] = r.nums(2)?;
                if range < 0.0 {
                    return Err(r.err("range", format!("range {range} is negative")));
                }
                let info = r.info(Information::from_upper2(r.nums(4)?), INFO2)?;
                b.edge(
                    &r,
                    p,
                    Some(l),
                    Measurement::RangeBearing { range, bearing },
                    info,
                )?;
            }
            "GRAPHSLAM_TRUTH_SE2" => {
                let r = Record::fixed(file, ln, line, TRUTH_SE2)?;
                let e = r.end(0)?;
                let [x, y, t] = r.nums(1)?;
                b.truth_pose(&r, e, Pose2::new(x, y, t));
            }
            "GRAPHSLAM_TRUTH_XY" => {
                let r = Record::fixed(file, ln, line, TRUTH_XY)?;
                let e = r.end(0)?;
                let [x, y] = r.nums(1)?;
                b.truth_landmark(&r, e, Point2::new(x, y));
            }
            "GRAPHSLAM_LAB_NOISE" => {
                let r = Record::fixed(file, ln, line, LAB_NOISE)?;
                let s: [f64; 5] = r.nums(0)?;
                if let Some(k) = s.iter().position(|&v| v < 0.0) {
                    return Err(r.err(
                        LAB_NOISE[k],
                        format!("standard deviation {} is negative", s[k]),
                    ));
                }
                b.lab_noise(
                    &r,
                    LabNoise {
                        motion: [s[0], s[1], s[2]],
                        measurement: [s[3], s[4]],
                    },
                )?;
            }
            "EDGE_PRIOR_SE2_XY" => {
                let r = Record::fixed(file, ln, line, GPS)?;
                let p = r.end(0)?;
                let [x, y] = r.nums(1)?;
                let info = r.info(Information::from_upper2(r.nums(3)?), INFO2)?;
                b.edge(&r, p, None, Measurement::Gps(Point2::new(x, y)), info)?;
            }
            "EDGE_BEARING_SE2_XY" => {
                let r = Record::fixed(file, ln, line, BEARING)?;
                let (p, l) = (r.end(0)?, r.end(1)?);
                let z = r.num(2)?;
                let info = r.info(info1(r.num(3)?), INFO1)?;
                b.edge(&r, p, Some(l), Measurement::Bearing(z), info)?;
            }
            "GRAPHSLAM_COMPASS" => {
                let r = Record::fixed(file, ln, line, COMPASS)?;
                let p = r.end(0)?;
                let z = r.num(1)?;
                let info = r.info(info1(r.num(2)?), INFO1)?;
                b.edge(&r, p, None, Measurement::Compass(z), info)?;
            }
            "GRAPHSLAM_GYRO" => {
                let r = Record::fixed(file, ln, line, GYRO)?;
                let (i, j) = (r.end(0)?, r.end(1)?);
                let [rate, dt] = r.nums(2)?;
                if dt <= 0.0 {
                    return Err(r.err("dt", format!("time step {dt} is not positive")));
                }
                let info = r.info(info1(r.num(4)?), INFO1)?;
                b.edge(&r, i, Some(j), Measurement::Gyro { rate, dt }, info)?;
            }
            "GRAPHSLAM_RANGE"
            | "GRAPHSLAM_RANGE_BIASED"
            | "GRAPHSLAM_RANGE_SCALED"
            | "GRAPHSLAM_RANGE_AFFINE" => {
                // Which calibration variables the tag names, in field order after pose and landmark.
                let (names, has_bias, has_scale) = match tag {
                    "GRAPHSLAM_RANGE" => (RANGE, false, false),
                    "GRAPHSLAM_RANGE_BIASED" => (RANGE_BIASED, true, false),
                    "GRAPHSLAM_RANGE_SCALED" => (RANGE_SCALED, false, true),
                    _ => (RANGE_AFFINE, true, true),
                };
                let r = Record::fixed(file, ln, line, names)?;
                let (p, l) = (r.end(0)?, r.end(1)?);
                let mut k = 2;
                let mut next = |present: bool| -> Result<Option<super::EndRef>, ReadError> {
                    if !present {
                        return Ok(None);
                    }
                    k += 1;
                    r.end(k - 1).map(Some)
                };
                let bias = next(has_bias)?;
                let scale = next(has_scale)?;
                let range = r.num(k)?;
                let info = r.info(info1(r.num(k + 1)?), INFO1)?;
                b.edge(
                    &r,
                    p,
                    Some(l),
                    Measurement::Range { range, bias, scale },
                    info,
                )?;
            }
            "GRAPHSLAM_BIAS" => {
                // id value [name …]: the name is the rest of the line, its words joined by single spaces.
                let words: Vec<&str> = line.split_whitespace().skip(1).collect();
                let n = words.len().min(2);
                let r = Record {
                    file,
                    line: ln,
                    tag,
                    fields: words[..n].to_vec(),
                    names: &["id", "value"],
                };
                if n < 2 {
                    let missing = r.names[n];
                    return Err(r.err(
                        missing,
                        format!("truncated line: field '{missing}' is missing (GRAPHSLAM_BIAS has fields id value [name …])"),
                    ));
                }
                let e = r.end(0)?;
                let value = r.num(1)?;
                b.bias(&r, e, value, words[2..].join(" "))?;
            }
            _ => {
                let hint = if super::toro::is_known_tag(tag) {
                    " (a TORO tag: read the file with --format toro)"
                } else {
                    ""
                };
                let msg = format!(
                    "unknown tag '{tag}'{hint}; use --skip-unknown to skip tags we do not model (the g2o reader \
                     knows {})",
                    TAGS.join(", ")
                );
                b.unknown(opts, ln, tag, msg)?;
            }
        }
    }
    b.finish()
}

/// The upper triangle of a factor's information, checked to have the dimension its tag needs.
fn upper(f: &Factor, dim: usize) -> std::io::Result<Vec<f64>> {
    let info = f.information();
    if info.dim != dim {
        return Err(invalid(format!(
            "a {} factor has a {}×{} information matrix, expected {dim}×{dim}",
            f.kind().name(),
            info.dim,
            info.dim
        )));
    }
    Ok(info.upper())
}

/// Checks that every factor refers to existing variables and every written number is finite, so the file
/// reads back.
pub(crate) fn check_writable(problem: &Problem, values: &Values) -> std::io::Result<()> {
    problem
        .validate_values(values)
        .map_err(|e| invalid(e.to_string()))
}

/// Write `problem` in g2o format with `values` as the vertex estimates: vertices, `FIX`, factors in order,
/// then truth and lab noise.
pub fn write<W: Write>(w: W, problem: &Problem, values: &Values) -> std::io::Result<()> {
    write_with_noise(w, problem, values, None)
}

/// [`write()`], with a `GRAPHSLAM_LAB_NOISE` line for `lab_noise` (the lab's files).
pub fn write_with_noise<W: Write>(
    mut w: W,
    problem: &Problem,
    values: &Values,
    lab_noise: Option<&LabNoise>,
) -> std::io::Result<()> {
    check_writable(problem, values)?;
    let (pid, lid) = write_ids(problem);
    for (i, p) in values.poses.iter().enumerate() {
        write_line(&mut w, "VERTEX_SE2", &[pid[i]], &[p.x, p.y, p.theta])?;
    }
    for (j, l) in values.landmarks.iter().enumerate() {
        write_line(&mut w, "VERTEX_XY", &[lid[j]], &[l.x, l.y])?;
    }
    for (k, b) in values.biases.iter().enumerate() {
        // The name goes last, its words joined by single spaces (a line break would end the line).
        let name = problem.bias_names.get(k).map(String::as_str).unwrap_or("");
        let name: Vec<&str> = name.split_whitespace().collect();
        write!(w, "GRAPHSLAM_BIAS {k} {b}")?;
        if !name.is_empty() {
            write!(w, " {}", name.join(" "))?;
        }
        writeln!(w)?;
    }
    let fixed: Vec<i64> = problem
        .fixed
        .iter()
        .take(pid.len())
        .enumerate()
        .filter(|(_, f)| **f)
        .map(|(i, _)| pid[i])
        .collect();
    if !fixed.is_empty() {
        write_line(&mut w, "FIX", &fixed, &[])?;
    }
    for f in &problem.factors {
        match f {
            Factor::Between(e) => {
                let z = &e.measurement;
                let nums = [&[z.x, z.y, z.theta][..], &upper(f, 3)?].concat();
                write_line(&mut w, "EDGE_SE2", &[pid[e.i], pid[e.j]], &nums)?;
            }
            Factor::Point(e) => {
                let z = &e.measurement;
                let nums = [&[z.x, z.y][..], &upper(f, 2)?].concat();
                write_line(
                    &mut w,
                    "EDGE_SE2_XY",
                    &[pid[e.pose], lid[e.landmark]],
                    &nums,
                )?;
            }
            Factor::PosePrior(e) => {
                let z = &e.measurement;
                let nums = [&[z.x, z.y, z.theta][..], &upper(f, 3)?].concat();
                write_line(&mut w, "EDGE_PRIOR_SE2", &[pid[e.pose]], &nums)?;
            }
            Factor::LandmarkPrior(e) => {
                let z = &e.measurement;
                let nums = [&[z.x, z.y][..], &upper(f, 2)?].concat();
                write_line(&mut w, "EDGE_PRIOR_XY", &[lid[e.landmark]], &nums)?;
            }
            Factor::Odometry(e) => {
                let nums = [&[e.control.ds, e.control.dtheta][..], &upper(f, 3)?].concat();
                write_line(&mut w, "GRAPHSLAM_CONTROL", &[pid[e.i], pid[e.j]], &nums)?;
            }
            Factor::RangeBearing(e) => {
                let nums = [&[e.range, e.bearing][..], &upper(f, 2)?].concat();
                write_line(
                    &mut w,
                    "GRAPHSLAM_RANGE_BEARING",
                    &[pid[e.pose], lid[e.landmark]],
                    &nums,
                )?;
            }
            Factor::Gps(e) => {
                let z = &e.measurement;
                let nums = [&[z.x, z.y][..], &upper(f, 2)?].concat();
                write_line(&mut w, "EDGE_PRIOR_SE2_XY", &[pid[e.pose]], &nums)?;
            }
            Factor::Compass(e) => {
                let nums = [&[e.measurement][..], &upper(f, 1)?].concat();
                write_line(&mut w, "GRAPHSLAM_COMPASS", &[pid[e.pose]], &nums)?;
            }
            Factor::Gyro(e) => {
                let nums = [&[e.rate, e.dt][..], &upper(f, 1)?].concat();
                write_line(&mut w, "GRAPHSLAM_GYRO", &[pid[e.i], pid[e.j]], &nums)?;
            }
            Factor::Range(e) => {
                let nums = [&[e.range][..], &upper(f, 1)?].concat();
                let (p, l) = (pid[e.pose], lid[e.landmark]);
                match (e.bias, e.scale) {
                    (None, None) => write_line(&mut w, "GRAPHSLAM_RANGE", &[p, l], &nums)?,
                    (Some(k), None) => {
                        write_line(&mut w, "GRAPHSLAM_RANGE_BIASED", &[p, l, k as i64], &nums)?
                    }
                    (None, Some(s)) => {
                        write_line(&mut w, "GRAPHSLAM_RANGE_SCALED", &[p, l, s as i64], &nums)?
                    }
                    (Some(k), Some(s)) => write_line(
                        &mut w,
                        "GRAPHSLAM_RANGE_AFFINE",
                        &[p, l, k as i64, s as i64],
                        &nums,
                    )?,
                }
            }
            Factor::Bearing(e) => {
                let nums = [&[e.bearing][..], &upper(f, 1)?].concat();
                write_line(
                    &mut w,
                    "EDGE_BEARING_SE2_XY",
                    &[pid[e.pose], lid[e.landmark]],
                    &nums,
                )?;
            }
        }
    }
    if let Some(t) = &problem.truth {
        for (i, p) in t.poses.iter().take(pid.len()).enumerate() {
            if let Some(p) = p {
                write_line(
                    &mut w,
                    "GRAPHSLAM_TRUTH_SE2",
                    &[pid[i]],
                    &[p.x, p.y, p.theta],
                )?;
            }
        }
        for (j, l) in t.landmarks.iter().take(lid.len()).enumerate() {
            if let Some(l) = l {
                write_line(&mut w, "GRAPHSLAM_TRUTH_XY", &[lid[j]], &[l.x, l.y])?;
            }
        }
    }
    if let Some(n) = lab_noise {
        let [sx, sy, st] = n.motion;
        let [sr, sb] = n.measurement;
        write_line(&mut w, "GRAPHSLAM_LAB_NOISE", &[], &[sx, sy, st, sr, sb])?;
    }
    Ok(())
}
