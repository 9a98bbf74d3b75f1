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
//! GRAPHSLAM_SIGHTING pose range bearing I11 I12 I22    range-bearing, no landmark id → ReadReport::sightings
//! GRAPHSLAM_SIGHTING_XY pose x y I11 I12 I22           point in the pose frame, no landmark id
//! GRAPHSLAM_TRUTH_SIGHTING k landmark                  true landmark id of anonymous sighting k (scoring only)
//! GRAPHSLAM_TRUTH_LANDMARK id x y                      true position of a landmark named only by the above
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
    At, Builder, Format, Lines, ReadError, ReadOptions, ReadReport, Record, first_token, invalid,
    write_ids, write_line,
};
use crate::factors::noise::LabNoise;
use crate::factors::{Factor, FactorKind, G2oLayout, Information, MAX_VARS, Var, VarKind};
use crate::graph::{Problem, Source, Values};

const VERTEX_SE2: &[&str] = &["id", "x", "y", "theta"];
const VERTEX_XY: &[&str] = &["id", "x", "y"];
const LAB_NOISE: &[&str] = &[
    "sigma_x",
    "sigma_y",
    "sigma_theta",
    "sigma_range",
    "sigma_bearing",
];

/// The tags that are not a factor kind's (those come from [`FactorKind::g2o_layouts`]).
const OTHER_TAGS: &[&str] = &[
    "VERTEX_SE2",
    "VERTEX_XY",
    "FIX",
    "GRAPHSLAM_BIAS",
    "GRAPHSLAM_TRUTH_SE2",
    "GRAPHSLAM_TRUTH_XY",
    "GRAPHSLAM_LAB_NOISE",
    "GRAPHSLAM_SIGHTING",
    "GRAPHSLAM_SIGHTING_XY",
    "GRAPHSLAM_TRUTH_SIGHTING",
    "GRAPHSLAM_TRUTH_LANDMARK",
];

const SIGHTING: &[&str] = &["pose", "range", "bearing", "I11", "I12", "I22"];
const SIGHTING_XY: &[&str] = &["pose", "x", "y", "I11", "I12", "I22"];
const TRUTH_SIGHTING: &[&str] = &["sighting", "landmark"];

/// The factor kind and layout a tag is read as.
fn factor_layout(tag: &str) -> Option<(FactorKind, usize)> {
    FactorKind::ALL.into_iter().find_map(|kind| {
        let k = kind.g2o_layouts().iter().position(|l| l.tag == tag)?;
        Some((kind, k))
    })
}

/// Every tag this reader understands.
pub fn tags() -> Vec<&'static str> {
    let mut t: Vec<&'static str> = OTHER_TAGS.to_vec();
    for kind in FactorKind::ALL {
        t.extend(kind.g2o_layouts().iter().map(|l| l.tag));
    }
    t
}

/// Whether `tag` is one this reader understands.
pub fn is_known_tag(tag: &str) -> bool {
    OTHER_TAGS.contains(&tag) || factor_layout(tag).is_some()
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
    parse(&mut Lines::new(super::open(path)?, path), path, opts)
}

/// Parse g2o text; `file` names it in errors and gives [`Problem::name`](field@Problem::name) (its stem).
pub fn parse_str(
    text: &str,
    file: &Path,
    opts: &ReadOptions,
) -> Result<(Problem, ReadReport), ReadError> {
    parse(&mut Lines::new(text.as_bytes(), file), file, opts)
}

/// Parse g2o lines, one small function per tag.
pub(crate) fn parse<R: std::io::BufRead>(
    lines: &mut Lines<R>,
    file: &Path,
    opts: &ReadOptions,
) -> Result<(Problem, ReadReport), ReadError> {
    let mut b = Builder::new(file, Format::G2o, "VERTEX_SE2 or VERTEX_XY");
    while let Some((n, line)) = lines.next_line()? {
        let Some(tag) = first_token(line) else {
            continue;
        };
        parse_line(
            &mut b,
            opts,
            &Line {
                file,
                n,
                text: line,
            },
            tag,
        )?;
    }
    b.finish()
}

/// One line of a file.
pub(crate) struct Line<'a> {
    pub file: &'a Path,
    pub n: usize,
    pub text: &'a str,
}

impl<'a> Line<'a> {
    pub fn record(&self, names: &'static [&'static str]) -> Result<Record<'a>, ReadError> {
        Record::fixed(self.file, self.n, self.text, names)
    }
}

fn parse_line(b: &mut Builder, opts: &ReadOptions, l: &Line, tag: &str) -> Result<(), ReadError> {
    use VarKind::{Landmark, Pose};
    match tag {
        "VERTEX_SE2" => vertex(b, &l.record(VERTEX_SE2)?, Pose, "VERTEX_SE2"),
        "VERTEX_XY" => vertex(b, &l.record(VERTEX_XY)?, Landmark, "VERTEX_XY"),
        "FIX" => fix(b, l.file, l.n, l.text),
        "GRAPHSLAM_BIAS" => bias(b, l.file, l.n, l.text),
        "GRAPHSLAM_TRUTH_SE2" => truth(b, &l.record(VERTEX_SE2)?, Pose, "GRAPHSLAM_TRUTH_SE2"),
        "GRAPHSLAM_TRUTH_XY" => truth(b, &l.record(VERTEX_XY)?, Landmark, "GRAPHSLAM_TRUTH_XY"),
        "GRAPHSLAM_LAB_NOISE" => lab_noise(b, &l.record(LAB_NOISE)?),
        "GRAPHSLAM_SIGHTING" => anonymous(
            b,
            &l.record(SIGHTING)?,
            FactorKind::RangeBearing,
            "GRAPHSLAM_SIGHTING",
        ),
        "GRAPHSLAM_SIGHTING_XY" => anonymous(
            b,
            &l.record(SIGHTING_XY)?,
            FactorKind::Point,
            "GRAPHSLAM_SIGHTING_XY",
        ),
        "GRAPHSLAM_TRUTH_SIGHTING" => truth_sighting(b, &l.record(TRUTH_SIGHTING)?),
        "GRAPHSLAM_TRUTH_LANDMARK" => {
            let r = l.record(VERTEX_XY)?;
            let (id, [x, y]) = (r.id(0)?, r.coordinates(1)?);
            b.true_landmark(
                id,
                crate::geometry::Point2::new(x, y),
                at(&r, "id", "GRAPHSLAM_TRUTH_LANDMARK"),
            )
        }
        _ => match factor_layout(tag) {
            Some((kind, k)) => {
                let layout = &kind.g2o_layouts()[k];
                factor(b, &l.record(layout.fields)?, kind, k, layout)
            }
            None => unknown(b, opts, l.n, tag),
        },
    }
}

fn at(r: &Record, field: &'static str, tag: &'static str) -> At {
    At {
        src: Source {
            file: 0,
            line: r.line as u32,
        },
        field,
        tag,
    }
}

/// `VERTEX_SE2 id x y θ` or `VERTEX_XY id x y`.
fn vertex(b: &mut Builder, r: &Record, kind: VarKind, tag: &'static str) -> Result<(), ReadError> {
    let id = r.id(0)?;
    let mut v = [0.0; 3];
    for (k, x) in v.iter_mut().enumerate().take(r.names.len() - 1) {
        *x = r.coordinate(k + 1)?;
    }
    b.vertex(kind, id, v, at(r, "id", tag)).map(|_| ())
}

/// `GRAPHSLAM_TRUTH_SE2 id x y θ` or `GRAPHSLAM_TRUTH_XY id x y`.
fn truth(b: &mut Builder, r: &Record, kind: VarKind, tag: &'static str) -> Result<(), ReadError> {
    let id = r.id(0)?;
    let mut v = [0.0; 3];
    for (k, x) in v.iter_mut().enumerate().take(r.names.len() - 1) {
        *x = r.coordinate(k + 1)?;
    }
    b.truth(kind, id, v, at(r, "id", tag));
    Ok(())
}

/// An anonymous sighting: the pose id, two measurement numbers, a 2×2 information; read as the factor of
/// `kind` (range-bearing or point) it becomes once its landmark is known.
fn anonymous(
    b: &mut Builder,
    r: &Record,
    kind: FactorKind,
    tag: &'static str,
) -> Result<(), ReadError> {
    let pose = b.slot(VarKind::Pose, r.id(0)?, at(r, "pose", tag));
    let nums: [f64; 2] = r.coordinates(1)?;
    let info = information(r, 3, 2)?;
    let f = kind
        .from_g2o(0, &[pose, 0], &nums, info)
        .map_err(|(field, msg)| r.err(field, msg))?;
    b.anonymous(f, at(r, "", tag).src);
    Ok(())
}

/// `GRAPHSLAM_TRUTH_SIGHTING k landmark`.
fn truth_sighting(b: &mut Builder, r: &Record) -> Result<(), ReadError> {
    let k = r.id(0)?;
    let Ok(k) = usize::try_from(k) else {
        return Err(r.err("sighting", format!("sighting index {k} is negative")));
    };
    let landmark = r.id(1)?;
    b.sighting_truth(k, landmark, at(r, "sighting", "GRAPHSLAM_TRUTH_SIGHTING"));
    Ok(())
}

/// A factor line: ids (slots of the kinds the layout names), measurement, information.
fn factor(
    b: &mut Builder,
    r: &Record,
    kind: FactorKind,
    k: usize,
    layout: &'static G2oLayout,
) -> Result<(), ReadError> {
    let n_ids = layout.ids.len();
    let mut ids = [0i64; MAX_VARS];
    for (i, id) in ids.iter_mut().enumerate().take(n_ids) {
        *id = r.id(i)?;
    }
    // Two poses, or a pose and a landmark, named by one id: an edge from a vertex to itself.
    if n_ids >= 2 && layout.ids[1] != VarKind::Bias && ids[0] == ids[1] {
        let msg = format!("edge from vertex {} to itself", ids[0]);
        return Err(r.err(layout.fields[1], msg));
    }
    let mut vars = [0usize; MAX_VARS];
    for i in 0..n_ids {
        vars[i] = b.slot(layout.ids[i], ids[i], at(r, layout.fields[i], layout.tag));
    }
    let m = layout.measurement_len();
    let mut nums = [0.0; 3];
    for (i, x) in nums.iter_mut().enumerate().take(m) {
        *x = r.coordinate(n_ids + i)?;
    }
    let info = information(r, n_ids + m, layout.info_dim)?;
    let f = kind
        .from_g2o(k, &vars[..n_ids], &nums[..m], info)
        .map_err(|(field, msg)| r.err(field, msg))?;
    b.factor(f, at(r, "", layout.tag).src);
    Ok(())
}

/// The information's upper triangle from field `first` on.
fn information(r: &Record, first: usize, dim: usize) -> Result<Information, ReadError> {
    let mut v = [0.0; 6];
    for (i, x) in v.iter_mut().enumerate().take(dim * (dim + 1) / 2) {
        *x = r.information_entry(first + i)?;
    }
    let order = match dim {
        1 => "I11",
        2 => "I11 I12 I22",
        _ => "I11 I12 I13 I22 I23 I33, the upper triangle row by row",
    };
    r.info(Information::from_upper(dim, &v), order)
}

/// `FIX id [id …]`: any number of ids.
fn fix(b: &mut Builder, file: &Path, ln: usize, line: &str) -> Result<(), ReadError> {
    let fields: Vec<&str> = line.split_whitespace().skip(1).collect();
    let r = Record {
        file,
        line: ln,
        fields: fields.clone(),
        names: &[],
    };
    if fields.is_empty() {
        return Err(r.err("id", "truncated line: FIX names at least one vertex id"));
    }
    for s in fields {
        let id = s.parse::<i64>().map_err(|_| {
            let s = super::clip(s);
            r.err("id", format!("'{s}' is not an integer vertex id"))
        })?;
        b.fix(id, at(&r, "id", "FIX"));
    }
    Ok(())
}

/// `GRAPHSLAM_BIAS id value [name …]`: the name is the rest of the line, its words joined by single spaces.
fn bias(b: &mut Builder, file: &Path, ln: usize, line: &str) -> Result<(), ReadError> {
    let words: Vec<&str> = line.split_whitespace().skip(1).collect();
    let n = words.len().min(2);
    let r = Record {
        file,
        line: ln,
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
    let id = r.id(0)?;
    let value = r.coordinate(1)?;
    b.bias(
        id,
        value,
        words[2..].join(" "),
        at(&r, "id", "GRAPHSLAM_BIAS"),
    )
}

/// `GRAPHSLAM_LAB_NOISE σx σy σθ σrange σbearing`.
fn lab_noise(b: &mut Builder, r: &Record) -> Result<(), ReadError> {
    let s: [f64; 5] = r.nums(0)?;
    if let Some(k) = s.iter().position(|&v| v < 0.0) {
        return Err(r.err(
            LAB_NOISE[k],
            format!("standard deviation {} is negative", s[k]),
        ));
    }
    let noise = LabNoise {
        motion: [s[0], s[1], s[2]],
        measurement: [s[3], s[4]],
    };
    b.lab_noise(noise, at(r, "tag", "GRAPHSLAM_LAB_NOISE"))
}

fn unknown(b: &mut Builder, opts: &ReadOptions, ln: usize, tag: &str) -> Result<(), ReadError> {
    let hint = if super::toro::is_known_tag(tag) {
        " (a TORO tag: read the file with --format toro)"
    } else {
        ""
    };
    let msg = format!(
        "unknown tag '{}'{hint}; use --skip-unknown to skip tags we do not model (the g2o reader knows {})",
        super::clip(tag),
        tags().join(", ")
    );
    b.unknown(opts, ln, tag, msg)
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
    write_vertices(&mut w, problem, values, &pid, &lid)?;
    let mut nums = Vec::with_capacity(12);
    let mut ids = Vec::with_capacity(MAX_VARS);
    for f in &problem.factors {
        nums.clear();
        let layout = &f.kind().g2o_layouts()[f.to_g2o(&mut nums)];
        nums.extend(upper(f, layout.info_dim)?);
        ids.clear();
        ids.extend(f.vars().into_iter().map(|v| match v {
            Var::Pose(i) => pid[i],
            Var::Landmark(j) => lid[j],
            Var::Bias(k) => k as i64,
        }));
        write_line(&mut w, layout.tag, &ids, &nums)?;
    }
    write_truth(&mut w, problem, &pid, &lid, lab_noise)
}

/// [`write_with_noise`], then the anonymous sightings (`GRAPHSLAM_SIGHTING`, `GRAPHSLAM_SIGHTING_XY`) and
/// what is known of their truth (`GRAPHSLAM_TRUTH_SIGHTING`, `GRAPHSLAM_TRUTH_LANDMARK`).
pub fn write_anonymous<W: Write>(
    mut w: W,
    problem: &Problem,
    values: &Values,
    lab_noise: Option<&LabNoise>,
    sightings: &crate::sighting::Sightings,
) -> std::io::Result<()> {
    write_with_noise(&mut w, problem, values, lab_noise)?;
    let (pid, _) = write_ids(problem);
    let mut nums = Vec::with_capacity(5);
    for s in &sightings.list {
        let pose = s.pose();
        if pose >= pid.len() {
            return Err(invalid(format!(
                "a sighting from pose {pose}, which the problem does not have"
            )));
        }
        nums.clear();
        let tag = match &s.factor {
            Factor::RangeBearing(f) => {
                nums.extend([f.range, f.bearing]);
                "GRAPHSLAM_SIGHTING"
            }
            Factor::Point(f) => {
                nums.extend([f.measurement.x, f.measurement.y]);
                "GRAPHSLAM_SIGHTING_XY"
            }
            f => {
                return Err(invalid(format!(
                    "a {} factor is not a sighting",
                    f.kind().name()
                )));
            }
        };
        nums.extend(upper(&s.factor, 2)?);
        write_line(&mut w, tag, &[pid[pose]], &nums)?;
    }
    for (k, s) in sightings.list.iter().enumerate() {
        if let Some(id) = s.truth {
            write_line(&mut w, "GRAPHSLAM_TRUTH_SIGHTING", &[k as i64, id], &[])?;
        }
    }
    for (id, p) in &sightings.true_landmarks {
        write_line(&mut w, "GRAPHSLAM_TRUTH_LANDMARK", &[*id], &[p.x, p.y])?;
    }
    Ok(())
}

/// Vertices, biases and the `FIX` line.
fn write_vertices<W: Write>(
    w: &mut W,
    problem: &Problem,
    values: &Values,
    pid: &[i64],
    lid: &[i64],
) -> std::io::Result<()> {
    for (i, p) in values.poses.iter().enumerate() {
        write_line(w, "VERTEX_SE2", &[pid[i]], &[p.x, p.y, p.theta])?;
    }
    for (j, l) in values.landmarks.iter().enumerate() {
        write_line(w, "VERTEX_XY", &[lid[j]], &[l.x, l.y])?;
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
        write_line(w, "FIX", &fixed, &[])?;
    }
    Ok(())
}

/// Ground truth and lab noise.
fn write_truth<W: Write>(
    mut w: W,
    problem: &Problem,
    pid: &[i64],
    lid: &[i64],
    lab_noise: Option<&LabNoise>,
) -> std::io::Result<()> {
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
