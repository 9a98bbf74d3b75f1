//! GTSAM's 2D text format, as its `load2D` reads it: Victoria Park (`victoria_park.txt`) and `.graph` files
//! with bearing-range lines (`example.graph`).
//!
//! ```text
//! VERTEX2 id x y θ                                   a pose (initial estimate)
//! EDGE2 i j dx dy dθ C11 C12 C22 C33 C13 C23         Xⱼ seen from Xᵢ, covariance in TORO's order  → Between
//! ODOMETRY i j dx dy dθ C11 C12 C13 C22 C23 C33      Xⱼ seen from Xᵢ, covariance row by row       → Between
//! LANDMARK pose landmark x y Cxx Cxy Cyy             landmark in the pose frame, its covariance   → Point
//! BR pose landmark bearing range σ_bearing σ_range   bearing (rad) and range (m) to a landmark    → RangeBearing
//! EQUIV i j                                          read and ignored, as in TORO files
//! BR_ANON pose bearing range σ_bearing σ_range      a BR line without a landmark id → ReadReport::sightings
//! LANDMARK_ANON pose x y Cxx Cxy Cyy                 a LANDMARK line without a landmark id
//! ```
//!
//! The two `_ANON` tags are graphslam's variant for data without landmark ids (data association,
//! [`crate::assoc`]); GTSAM does not read them.
//!
//! Every relative-pose edge becomes a [`Factor::Between`] with information `C⁻¹`. GTSAM reads the six numbers
//! of `EDGE2` and `ODOMETRY` alike and guesses their layout from where the zeros are: `v1 0 v3 v4 0 0` is
//! TORO's order `C11 C12 C22 C33 C13 C23` of a covariance ("GRAPH"), `v1 0 0 v4 0 v6` the upper triangle
//! row by row ("COV"). We fix the layout per tag instead (EDGE2: TORO's order; ODOMETRY: row by row), which
//! agrees with GTSAM's guess on both files above (example.graph's edges are `1 0 1 1 0 0`, Victoria Park's
//! odometry `1e-4 0 0 4e-6 0 4e-6`) and does not depend on the values. Note that unlike TORO's own files the
//! numbers are a covariance, not an information matrix.
//!
//! `LANDMARK` becomes a [`Factor::Point`] (`e = Rᵀ(l − t) − z`, g2o's `EDGE_SE2_XY`) with information
//! `C⁻¹`. GTSAM itself converts it to a bearing-range factor with `σ_r = √Cxx`, `σ_b = √(Cxx/10)`; we keep the
//! file's point measurement and its covariance as they are. `BR` becomes a [`Factor::RangeBearing`]; our
//! residual is ordered `[range, bearing]`, so the information is `diag(1/σ_r², 1/σ_b²)`.
//!
//! Pose ids and landmark ids are separate key spaces (GTSAM keys landmarks as `L(id)`): pose 5 and landmark 5
//! are different variables. Poses and landmarks get indices in ascending id order. A pose without a `VERTEX2`
//! line is initialised by composing the relative-pose edges from the known poses (from the pose with the
//! smallest id, at the identity, when the file has no `VERTEX2` at all: GTSAM's odometry chain from pose 0);
//! a landmark from its first sighting in file order, as GTSAM does. Every pose a sighting names must have a
//! `VERTEX2` line or an edge.
//!
//! Gauge: `load2D` adds no prior, and neither do we; the solver holds the first pose
//! ([`Problem::gauge`]). A prior on one pose can always be met exactly by moving the whole graph, so the
//! minimum χ² is the same either way.

use std::path::Path;

use super::toro::{at, pose_pair, vertex2};
use super::{Builder, Format, Lines, ReadError, ReadOptions, ReadReport, Record, first_token};
use crate::factors::{
    BetweenFactor, Factor, Information, PointFactor, RangeBearingFactor, VarKind,
};
use crate::geometry::{Point2, Pose2};
use crate::graph::Problem;

const VERTEX2: &[&str] = &["id", "x", "y", "theta"];
const EDGE2: &[&str] = &[
    "i", "j", "dx", "dy", "dtheta", "C11", "C12", "C22", "C33", "C13", "C23",
];
const ODOMETRY: &[&str] = &[
    "i", "j", "dx", "dy", "dtheta", "C11", "C12", "C13", "C22", "C23", "C33",
];
const EQUIV: &[&str] = &["i", "j"];
const LANDMARK: &[&str] = &["pose", "landmark", "x", "y", "Cxx", "Cxy", "Cyy"];
const BR: &[&str] = &[
    "pose",
    "landmark",
    "bearing",
    "range",
    "sigma_bearing",
    "sigma_range",
];

/// Every tag this reader understands.
pub const TAGS: &[&str] = &[
    "VERTEX2",
    "EDGE2",
    "EQUIV",
    "ODOMETRY",
    "LANDMARK",
    "BR",
    "BR_ANON",
    "LANDMARK_ANON",
];
const BR_ANON: &[&str] = &["pose", "bearing", "range", "sigma_bearing", "sigma_range"];
const LANDMARK_ANON: &[&str] = &["pose", "x", "y", "Cxx", "Cxy", "Cyy"];

/// Whether `tag` is one this reader understands.
pub fn is_known_tag(tag: &str) -> bool {
    TAGS.contains(&tag)
}

/// Read a GTSAM text file.
pub fn read(path: &Path, opts: &ReadOptions) -> Result<Problem, ReadError> {
    read_with_report(path, opts).map(|(p, _)| p)
}

/// Read a GTSAM text file, also reporting skipped lines.
pub fn read_with_report(
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Problem, ReadReport), ReadError> {
    parse(&mut Lines::new(super::open(path)?, path), path, opts)
}

/// Parse GTSAM text; `file` names it in errors and gives [`Problem::name`](field@Problem::name) (its stem).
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
    let mut b = Builder::new(file, Format::Gtsam, "VERTEX2").separate();
    while let Some((ln, line)) = lines.next_line()? {
        let Some(tag) = first_token(line) else {
            continue;
        };
        let r = |names| Record::fixed(file, ln, line, names);
        match tag {
            "VERTEX2" => vertex2(&mut b, &r(VERTEX2)?, "VERTEX2")?,
            "EDGE2" => edge(&mut b, &r(EDGE2)?, "EDGE2", opts)?,
            "ODOMETRY" => edge(&mut b, &r(ODOMETRY)?, "ODOMETRY", opts)?,
            "EQUIV" => {
                // As in TORO files: read and ignored (GTSAM's load2D skips them too).
                let r = r(EQUIV)?;
                r.id(0)?;
                r.id(1)?;
                b.report.ignored_equiv += 1;
            }
            "LANDMARK" => landmark(&mut b, &r(LANDMARK)?)?,
            "BR" => bearing_range(&mut b, &r(BR)?)?,
            "BR_ANON" => bearing_range(&mut b, &r(BR_ANON)?)?,
            "LANDMARK_ANON" => landmark(&mut b, &r(LANDMARK_ANON)?)?,
            _ => unknown(&mut b, opts, ln, tag)?,
        }
    }
    b.finish()
}

/// `EDGE2` (covariance in TORO's order) or `ODOMETRY` (row by row): a relative pose, information `C⁻¹`.
fn edge(
    b: &mut Builder,
    r: &Record,
    tag: &'static str,
    opts: &ReadOptions,
) -> Result<(), ReadError> {
    let (i, j) = pose_pair(b, r, tag)?;
    let [dx, dy, dt] = r.coordinates(2)?;
    let c: [f64; 6] = r.coordinates(5)?;
    let information = match opts.noise_format {
        Some(format) => super::noise_format::information(r, c, format, "covariance")?,
        // Our upper-triangle order is C11 C12 C13 C22 C23 C33.
        None if tag == "EDGE2" => covariance3(
            r,
            [c[0], c[1], c[4], c[2], c[5], c[3]],
            "C11 C12 C22 C33 C13 C23 (TORO's order) of a covariance",
        )?,
        None => covariance3(r, c, "C11 C12 C13 C22 C23 C33 (row by row) of a covariance")?,
    };
    let f = Factor::Between(BetweenFactor::new(
        i,
        j,
        Pose2::new(dx, dy, dt),
        information,
    ));
    b.factor(f, at(r, "", tag).src);
    Ok(())
}

/// The pose and landmark slots of fields 0 and 1.
fn sighting(b: &mut Builder, r: &Record, tag: &'static str) -> Result<(usize, usize), ReadError> {
    let (p, l) = (r.id(0)?, r.id(1)?);
    let pose = b.slot(VarKind::Pose, p, at(r, "pose", tag));
    Ok((pose, b.slot(VarKind::Landmark, l, at(r, "landmark", tag))))
}

/// `LANDMARK pose landmark x y Cxx Cxy Cyy`: a point in the pose frame.
fn landmark(b: &mut Builder, r: &Record) -> Result<(), ReadError> {
    // `LANDMARK_ANON` lacks the landmark field: its numbers start one field earlier.
    let anon = r.names.len() == LANDMARK_ANON.len();
    let first = if anon { 1 } else { 2 };
    let [x, y] = r.coordinates(first)?;
    let [cxx, cxy, cyy] = r.coordinates(first + 2)?;
    let cov = [[cxx, cxy, 0.0], [cxy, cyy, 0.0], [0.0; 3]];
    let information = Information::from_covariance(2, cov)
        .map_err(|e| r.err("covariance", super::covariance_error(e, "Cxx Cxy Cyy")))?;
    let information = r.bounded_info(information, "covariance")?;
    let (pose, landmark) = if anon {
        (
            b.slot(VarKind::Pose, r.id(0)?, at(r, "pose", "LANDMARK_ANON")),
            0,
        )
    } else {
        sighting(b, r, "LANDMARK")?
    };
    let f = Factor::Point(PointFactor {
        pose,
        landmark,
        measurement: Point2::new(x, y),
        information,
    });
    if anon {
        b.anonymous(f, at(r, "", "LANDMARK_ANON").src);
    } else {
        b.factor(f, at(r, "", "LANDMARK").src);
    }
    Ok(())
}

/// `BR pose landmark bearing range σ_bearing σ_range`.
fn bearing_range(b: &mut Builder, r: &Record) -> Result<(), ReadError> {
    let anon = r.names.len() == BR_ANON.len();
    let first = if anon { 1 } else { 2 };
    let [bearing, range, sb, sr] = r.coordinates(first)?;
    if range < 0.0 {
        return Err(r.err("range", format!("range {range} is negative")));
    }
    for (k, s) in [(4, sb), (5, sr)] {
        if s <= 0.0 {
            let field = BR[k];
            return Err(r.err(field, format!("standard deviation {s} is not positive")));
        }
    }
    let information =
        Information::from_sigmas(&[sr, sb]).map_err(|e| r.err("sigma_range", e.to_string()))?;
    let information = r.bounded_info(information, "sigma_range")?;
    let (pose, landmark) = if anon {
        (b.slot(VarKind::Pose, r.id(0)?, at(r, "pose", "BR_ANON")), 0)
    } else {
        sighting(b, r, "BR")?
    };
    let f = Factor::RangeBearing(RangeBearingFactor {
        pose,
        landmark,
        range,
        bearing,
        information,
    });
    if anon {
        b.anonymous(f, at(r, "", "BR_ANON").src);
    } else {
        b.factor(f, at(r, "", "BR").src);
    }
    Ok(())
}

fn unknown(b: &mut Builder, opts: &ReadOptions, ln: usize, tag: &str) -> Result<(), ReadError> {
    let hint = if super::g2o::is_known_tag(tag) {
        " (a g2o tag: read the file with --format g2o)"
    } else {
        ""
    };
    let msg = format!(
        "unknown tag '{}'{hint}; use --skip-unknown to skip tags we do not model (the GTSAM reader knows {})",
        super::clip(tag),
        TAGS.join(", ")
    );
    b.unknown(opts, ln, tag, msg)
}

/// Information from a 3×3 covariance given as its upper triangle (our order).
fn covariance3(r: &Record, c: [f64; 6], order: &str) -> Result<Information, ReadError> {
    let cov = [[c[0], c[1], c[2]], [c[1], c[3], c[4]], [c[2], c[4], c[5]]];
    let info = Information::from_covariance(3, cov)
        .map_err(|e| r.err("covariance", super::covariance_error(e, order)))?;
    r.bounded_info(info, "covariance")
}
