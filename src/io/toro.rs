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
//! them. We ignore them too (counted in [`ReadReport::ignored_equiv`]): on `w100.graph` ignoring them gives
//! the initial χ² 76.9527 that g2o reports (76.953), whereas merging the vertices gives 18.34 and adding a
//! zero-motion identity-information edge per line gives 94.45.
//!
//! `BR pose landmark bearing range σ_b σ_r` lines (GTSAM's bearing-range extension of this format) are read by
//! [`super::gtsam`] (auto-detection picks it for a `.graph` file with `BR` lines); read as TORO they are an
//! error unless [`ReadOptions::skip_unknown`] is set, and then are counted in the report.

use std::io::Write;
use std::path::Path;

use super::{
    Builder, Format, Measurement, ReadError, ReadOptions, ReadReport, Record, first_token, invalid,
    read_text, write_ids, write_line,
};
use crate::factors::{Factor, Information};
use crate::geometry::Pose2;
use crate::graph::{Problem, Values};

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
    parse_str(&read_text(path)?, path, opts)
}

/// Parse TORO text; `file` names it in errors and gives [`Problem::name`] (its stem).
pub fn parse_str(
    text: &str,
    file: &Path,
    opts: &ReadOptions,
) -> Result<(Problem, ReadReport), ReadError> {
    let mut b = Builder::new(file, Format::Toro, "VERTEX2");
    for (n, line) in text.lines().enumerate() {
        let ln = n + 1;
        let Some(tag) = first_token(line) else {
            continue;
        };
        match tag {
            "VERTEX2" => {
                let r = Record::fixed(file, ln, line, VERTEX2)?;
                let [x, y, t] = r.nums(1)?;
                b.pose_vertex(&r, 0, Pose2::new(x, y, t))?;
            }
            "EDGE2" => {
                let r = Record::fixed(file, ln, line, EDGE2)?;
                let (i, j) = (r.end(0)?, r.end(1)?);
                let [dx, dy, dt] = r.nums(2)?;
                let [i11, i12, i22, i33, i13, i23] = r.nums(5)?;
                let info = r.info(
                    Information::from_upper3([i11, i12, i13, i22, i23, i33]),
                    "I11 I12 I22 I33 I13 I23, TORO's order",
                )?;
                b.edge(
                    &r,
                    i,
                    Some(j),
                    Measurement::Between(Pose2::new(dx, dy, dt)),
                    info,
                )?;
            }
            "EQUIV" => {
                let r = Record::fixed(file, ln, line, EQUIV)?;
                r.id(0)?;
                r.id(1)?;
                b.report.ignored_equiv += 1;
            }
            _ => {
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
                        "unknown tag '{tag}'{hint}; use --skip-unknown to skip tags we do not model (the TORO \
                         reader knows {})",
                        TAGS.join(", ")
                    )
                };
                b.unknown(opts, ln, tag, msg)?;
            }
        }
    }
    b.finish()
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
            let m = &e.information.m;
            if e.information.dim != 3 {
                return Err(invalid(
                    "a between factor without a 3×3 information matrix".into(),
                ));
            }
            let z = &e.measurement;
            let nums = [
                z.x, z.y, z.theta, m[0][0], m[0][1], m[1][1], m[2][2], m[0][2], m[1][2],
            ];
            write_line(&mut w, "EDGE2", &[pid[e.i], pid[e.j]], &nums)?;
        }
    }
    Ok(())
}
