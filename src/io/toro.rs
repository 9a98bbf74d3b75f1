//! TORO's 2D graph format (Grisetti, Stachniss, Burgard: Tree-based Network Optimizer), `.graph` files.
//!
//! ```text
//! VERTEX2 id x y θ
//! EDGE2 i j dx dy dθ I11 I12 I22 I33 I13 I23      Xⱼ seen from Xᵢ → Factor::Between
//! EQUIV i j                                        read and ignored (see below)
//! ```
//!
//! `EDGE2` has the same measurement and residual as g2o's `EDGE_SE2`, but its information entries come in
//! TORO's order `I11 I12 I22 I33 I13 I23` (TORO's loader reads them into `m[0][0] m[0][1] m[1][1] m[2][2]
//! m[0][2] m[1][2]`); we convert them to our [`Information`].
//!
//! `EQUIV i j` says vertices `i` and `j` are the same place. TORO reads these lines only in a separate, optional
//! pass that collapses the edge between the two vertices, merging them; its ordinary loader, like g2o's, skips
//! them. We ignore them too (counted in [`ReadReport::ignored_equiv`]): only that reproduces the initial χ²
//! g2o reports on `w100.graph` (docs/FORMAT.md compares the alternatives).
//!
//! `BR pose landmark bearing range σ_b σ_r` lines (GTSAM's bearing-range extension of this format) are read by
//! [`super::gtsam`] (auto-detection picks it for a `.graph` file with `BR` lines); read as TORO they are an
//! error unless [`ReadOptions::skip_unknown`] is set, and then are counted in the report.

use std::io::Write;
use std::path::Path;

use super::{
    At, Builder, Format, Lines, ReadError, ReadOptions, ReadReport, Record, first_token, invalid,
    write_ids, write_line,
};
use crate::factors::{BetweenFactor, Factor, Information, VarKind};
use crate::geometry::Pose2;
use crate::graph::{Problem, Source, Values};

const VERTEX2: &[&str] = &["id", "x", "y", "theta"];
const EDGE2: &[&str] = &[
    "i", "j", "dx", "dy", "dtheta", "I11", "I12", "I22", "I33", "I13", "I23",
];
const EQUIV: &[&str] = &["i", "j"];

/// Every tag this reader understands.
pub const TAGS: &[&str] = &["VERTEX2", "EDGE2", "EQUIV"];

/// Whether `tag` is one this reader understands.
pub fn is_known_tag(tag: &str) -> bool {
    TAGS.contains(&tag)
}

/// Read a TORO file.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<Problem, ReadError> {
    read_with_report(path, opts).map(|(p, _)| p)
}

/// Read a TORO file, also reporting skipped and ignored lines.
pub fn read_with_report(
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Problem, ReadReport), ReadError> {
    parse(&mut Lines::new(super::open(path)?, path), path, opts)
}

/// Parse TORO text; `file` names it in errors and gives [`Problem::name`](field@Problem::name) (its stem).
pub fn parse_str(
    text: &str,
    file: &Path,
    opts: &ReadOptions,
) -> Result<(Problem, ReadReport), ReadError> {
    parse(&mut Lines::new(text.as_bytes(), file), file, opts)
}

/// Parse lines, one small function per tag.
pub(crate) fn parse<R: std::io::BufRead>(
    lines: &mut Lines<R>,
    file: &Path,
    opts: &ReadOptions,
) -> Result<(Problem, ReadReport), ReadError> {
    let mut b = Builder::new(file, Format::Toro, "VERTEX2");
    while let Some((ln, line)) = lines.next_line()? {
        let Some(tag) = first_token(line) else {
            continue;
        };
        match tag {
            "VERTEX2" => vertex2(&mut b, &Record::fixed(file, ln, line, VERTEX2)?, "VERTEX2")?,
            "EDGE2" => edge2(&mut b, &Record::fixed(file, ln, line, EDGE2)?, opts)?,
            "EQUIV" => {
                let r = Record::fixed(file, ln, line, EQUIV)?;
                r.id(0)?;
                r.id(1)?;
                b.report.ignored_equiv += 1;
            }
            _ => unknown(&mut b, opts, ln, tag)?,
        }
    }
    b.finish()
}

pub(crate) fn at(r: &Record, field: &'static str, tag: &'static str) -> At {
    At {
        src: Source {
            file: 0,
            line: r.line as u32,
        },
        field,
        tag,
    }
}

/// `VERTEX2 id x y θ` (also GTSAM's).
pub(crate) fn vertex2(b: &mut Builder, r: &Record, tag: &'static str) -> Result<(), ReadError> {
    let id = r.id(0)?;
    let [x, y, t] = r.coordinates(1)?;
    b.vertex(VarKind::Pose, id, [x, y, t], at(r, "id", tag))
        .map(|_| ())
}

/// A relative pose edge between the poses of fields 0 and 1 (also GTSAM's): slots, checked not to be one pose.
pub(crate) fn pose_pair(
    b: &mut Builder,
    r: &Record,
    tag: &'static str,
) -> Result<(usize, usize), ReadError> {
    let (i, j) = (r.id(0)?, r.id(1)?);
    if i == j {
        let what = if tag == "EDGE2" && b.is_shared() {
            "vertex"
        } else {
            "pose"
        };
        return Err(r.err("j", format!("edge from {what} {i} to itself")));
    }
    let a = b.slot(VarKind::Pose, i, at(r, "i", tag));
    Ok((a, b.slot(VarKind::Pose, j, at(r, "j", tag))))
}

/// `EDGE2 i j dx dy dθ I11 I12 I22 I33 I13 I23` (or another layout, [`ReadOptions::noise_format`]).
fn edge2(b: &mut Builder, r: &Record, opts: &ReadOptions) -> Result<(), ReadError> {
    let (i, j) = pose_pair(b, r, "EDGE2")?;
    let [dx, dy, dt] = r.coordinates(2)?;
    let mut v = [0.0; 6];
    for (k, x) in v.iter_mut().enumerate() {
        *x = r.information_entry(5 + k)?;
    }
    let [i11, i12, i22, i33, i13, i23] = v;
    let information = match opts.noise_format {
        Some(format) => super::noise_format::information(r, v, format, "information")?,
        None => r.info(
            Information::from_upper3([i11, i12, i13, i22, i23, i33]),
            "I11 I12 I22 I33 I13 I23, TORO's order",
        )?,
    };
    let f = Factor::Between(BetweenFactor::new(
        i,
        j,
        Pose2::new(dx, dy, dt),
        information,
    ));
    b.factor(f, at(r, "", "EDGE2").src);
    Ok(())
}

fn unknown(b: &mut Builder, opts: &ReadOptions, ln: usize, tag: &str) -> Result<(), ReadError> {
    let msg = if tag == "BR" {
        "tag 'BR' is GTSAM's bearing-range extension of the TORO format: read the file with \
         --format gtsam, or use --skip-unknown to skip these lines"
            .to_string()
    } else {
        let hint = if super::g2o::is_known_tag(tag) {
            " (a g2o tag: read the file with --format g2o)"
        } else {
            ""
        };
        format!(
            "unknown tag '{}'{hint}; use --skip-unknown to skip tags we do not model (the TORO \
             reader knows {})",
            super::clip(tag),
            TAGS.join(", ")
        )
    };
    b.unknown(opts, ln, tag, msg)
}

/// Write `problem` in TORO format with `values` as the vertex estimates. TORO has only poses and relative
/// pose edges: a landmark, a factor other than [`Factor::Between`], or a fixed pose other than the first
/// (which every TORO reader holds anyway) is an error. Ground truth and lab noise are not written.
pub fn write<W: Write>(mut w: W, problem: &Problem, values: &Values) -> std::io::Result<()> {
    super::g2o::check_writable(problem, values)?;
    if problem.num_landmarks() > 0 {
        return Err(invalid(format!(
            "TORO files hold only poses; this problem has {} landmarks (write it as .g2o)",
            problem.num_landmarks()
        )));
    }
    if let Some(f) = problem
        .factors
        .iter()
        .find(|f| !matches!(f, Factor::Between(_)))
    {
        return Err(invalid(format!(
            "TORO files hold only relative pose edges (EDGE2); this problem has {} factors (write it as .g2o)",
            f.kind().name()
        )));
    }
    if !values.biases.is_empty() {
        return Err(invalid(format!(
            "TORO files hold only poses; this problem has {} bias variables (write it as .g2o)",
            values.biases.len()
        )));
    }
    if problem.fixed.iter().skip(1).any(|&f| f) {
        return Err(invalid(
            "TORO files cannot mark fixed poses other than the first (write it as .g2o)".into(),
        ));
    }
    let (pid, _) = write_ids(problem);
    for (i, p) in values.poses.iter().enumerate() {
        write_line(&mut w, "VERTEX2", &[pid[i]], &[p.x, p.y, p.theta])?;
    }
    for f in &problem.factors {
        if let Factor::Between(e) = f {
            let m = &e.information.m();
            if e.information.dim != 3 {
                return Err(invalid(
                    "a between factor without a 3×3 information matrix".into(),
                ));
            }
            let z = e.measurement();
            let nums = [
                z.x, z.y, z.theta, m[0][0], m[0][1], m[1][1], m[2][2], m[0][2], m[1][2],
            ];
            write_line(&mut w, "EDGE2", &[pid[e.i], pid[e.j]], &nums)?;
        }
    }
    Ok(())
}
