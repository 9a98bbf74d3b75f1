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
//! ```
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

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;

use super::{
    Format, ReadError, ReadOptions, ReadReport, Record, SkippedTag, first_token, read_text,
};
use crate::factors::{BetweenFactor, Factor, Information, PointFactor, RangeBearingFactor};
use crate::geometry::{Point2, Pose2};
use crate::graph::{Problem, Values};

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
pub const TAGS: &[&str] = &["VERTEX2", "EDGE2", "EQUIV", "ODOMETRY", "LANDMARK", "BR"];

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
    parse_str(&read_text(path)?, path, opts)
}

/// A factor as read, with file ids.
enum Raw {
    Between(i64, i64, Pose2),
    Point(i64, i64, Point2),
    RangeBearing(i64, i64, f64, f64),
}

/// Parse GTSAM text; `file` names it in errors and gives [`Problem::name`] (its stem).
pub fn parse_str(
    text: &str,
    file: &Path,
    opts: &ReadOptions,
) -> Result<(Problem, ReadReport), ReadError> {
    let mut report = ReadReport {
        format: Format::Gtsam,
        ..Default::default()
    };
    // id → (line, pose) of its VERTEX2 line.
    let mut vertices: BTreeMap<i64, (usize, Pose2)> = BTreeMap::new();
    // Poses some edge links, and the first line naming each pose or landmark.
    let mut linked: BTreeSet<i64> = BTreeSet::new();
    let mut pose_first: BTreeMap<i64, (usize, &'static str)> = BTreeMap::new();
    let mut landmarks: BTreeSet<i64> = BTreeSet::new();
    let mut raw: Vec<(usize, Raw, Information)> = Vec::new();

    for (n, line) in text.lines().enumerate() {
        let ln = n + 1;
        let Some(tag) = first_token(line) else {
            continue;
        };
        match tag {
            "VERTEX2" => {
                let r = Record::fixed(file, ln, line, VERTEX2)?;
                let id = r.id(0)?;
                let [x, y, t] = r.nums(1)?;
                if let Some((first, _)) = vertices.insert(id, (ln, Pose2::new(x, y, t))) {
                    return Err(r.err(
                        "id",
                        format!("duplicate pose id {id}: already declared on line {first}"),
                    ));
                }
                pose_first.entry(id).or_insert((ln, "id"));
            }
            "EDGE2" | "ODOMETRY" => {
                let toro = tag == "EDGE2";
                let r = Record::fixed(file, ln, line, if toro { EDGE2 } else { ODOMETRY })?;
                let (i, j) = (r.id(0)?, r.id(1)?);
                if i == j {
                    return Err(r.err("j", format!("edge from pose {i} to itself")));
                }
                let [dx, dy, dt] = r.nums(2)?;
                let c: [f64; 6] = r.nums(5)?;
                // Our upper-triangle order is C11 C12 C13 C22 C23 C33.
                let (upper, order) = if toro {
                    (
                        [c[0], c[1], c[4], c[2], c[5], c[3]],
                        "C11 C12 C22 C33 C13 C23 (TORO's order) of a covariance",
                    )
                } else {
                    (c, "C11 C12 C13 C22 C23 C33 (row by row) of a covariance")
                };
                let info = covariance3(&r, upper, order)?;
                linked.insert(i);
                linked.insert(j);
                pose_first.entry(i).or_insert((ln, "i"));
                pose_first.entry(j).or_insert((ln, "j"));
                raw.push((ln, Raw::Between(i, j, Pose2::new(dx, dy, dt)), info));
            }
            "EQUIV" => {
                // As in TORO files: read and ignored (GTSAM's load2D skips them too).
                let r = Record::fixed(file, ln, line, EQUIV)?;
                r.id(0)?;
                r.id(1)?;
                report.ignored_equiv += 1;
            }
            "LANDMARK" => {
                let r = Record::fixed(file, ln, line, LANDMARK)?;
                let (p, l) = (r.id(0)?, r.id(1)?);
                let [x, y] = r.nums(2)?;
                let [cxx, cxy, cyy] = r.nums(4)?;
                let cov = [[cxx, cxy, 0.0], [cxy, cyy, 0.0], [0.0; 3]];
                let info = Information::from_covariance(2, cov)
                    .map_err(|e| r.err("covariance", super::covariance_error(e, "Cxx Cxy Cyy")))?;
                pose_first.entry(p).or_insert((ln, "pose"));
                landmarks.insert(l);
                raw.push((ln, Raw::Point(p, l, Point2::new(x, y)), info));
            }
            "BR" => {
                let r = Record::fixed(file, ln, line, BR)?;
                let (p, l) = (r.id(0)?, r.id(1)?);
                let [bearing, range, sb, sr] = r.nums(2)?;
                if range < 0.0 {
                    return Err(r.err("range", format!("range {range} is negative")));
                }
                for (k, s) in [(4, sb), (5, sr)] {
                    if s <= 0.0 {
                        return Err(r.err(BR[k], format!("standard deviation {s} is not positive")));
                    }
                }
                let info = Information::from_sigmas(&[sr, sb])
                    .map_err(|e| r.err("sigma_range", e.to_string()))?;
                pose_first.entry(p).or_insert((ln, "pose"));
                landmarks.insert(l);
                raw.push((ln, Raw::RangeBearing(p, l, range, bearing), info));
            }
            _ => {
                if !opts.skip_unknown {
                    let hint = if super::g2o::is_known_tag(tag) {
                        " (a g2o tag: read the file with --format g2o)"
                    } else {
                        ""
                    };
                    return Err(ReadError::new(
                        file,
                        ln,
                        "tag",
                        format!(
                            "unknown tag '{tag}'{hint}; use --skip-unknown to skip tags we do not model (the \
                             GTSAM reader knows {})",
                            TAGS.join(", ")
                        ),
                    ));
                }
                match report.skipped.iter_mut().find(|s| s.tag == tag) {
                    Some(s) => s.count += 1,
                    None => report.skipped.push(SkippedTag {
                        tag: tag.to_string(),
                        count: 1,
                        first_line: ln,
                    }),
                }
            }
        }
    }
    if raw.is_empty() && vertices.is_empty() {
        return Err(ReadError::new(
            file,
            0,
            "",
            "file is empty: no vertices and no edges",
        ));
    }
    // A pose only sightings name cannot be placed: say where it first appears.
    for (&id, &(line, field)) in &pose_first {
        if !vertices.contains_key(&id) && !linked.contains(&id) {
            return Err(ReadError::new(
                file,
                line,
                field,
                format!(
                    "pose {id} has no VERTEX2 line and no ODOMETRY or EDGE2 line links it to another pose, so it \
                     cannot be placed"
                ),
            ));
        }
    }

    let pose_ids: Vec<i64> = pose_first.keys().copied().collect();
    let landmark_ids: Vec<i64> = landmarks.iter().copied().collect();
    let pi: HashMap<i64, usize> = pose_ids
        .iter()
        .enumerate()
        .map(|(k, &id)| (id, k))
        .collect();
    let li: HashMap<i64, usize> = landmark_ids
        .iter()
        .enumerate()
        .map(|(k, &id)| (id, k))
        .collect();
    let factors: Vec<Factor> = raw
        .into_iter()
        .map(|(_, m, information)| match m {
            Raw::Between(i, j, z) => Factor::Between(BetweenFactor {
                i: pi[&i],
                j: pi[&j],
                measurement: z,
                information,
            }),
            Raw::Point(p, l, z) => Factor::Point(PointFactor {
                pose: pi[&p],
                landmark: li[&l],
                measurement: z,
                information,
            }),
            Raw::RangeBearing(p, l, range, bearing) => Factor::RangeBearing(RangeBearingFactor {
                pose: pi[&p],
                landmark: li[&l],
                range,
                bearing,
                information,
            }),
        })
        .collect();

    let known: Vec<bool> = pose_ids
        .iter()
        .map(|id| vertices.contains_key(id))
        .collect();
    let mut problem = Problem {
        name: super::file_stem(file),
        initial: Values {
            poses: pose_ids
                .iter()
                .map(|id| vertices.get(id).map_or(Pose2::identity(), |v| v.1))
                .collect(),
            landmarks: vec![Point2::default(); landmark_ids.len()],
            biases: Vec::new(),
        },
        fixed: vec![false; pose_ids.len()],
        pose_ids,
        landmark_ids,
        bias_names: Vec::new(),
        factors,
        truth: None,
    };
    let missing = known.iter().filter(|k| !**k).count();
    if missing > 0 {
        report.implied_vertices = vertices.is_empty();
        if !vertices.is_empty() {
            report.notes.push(format!(
                "{missing} pose(s) have no VERTEX2 line: initialised by composing the edges from the others"
            ));
        }
    }
    let known_lm = vec![false; problem.num_landmarks()];
    super::initialize(&mut problem, &known, &known_lm, file)?;
    Ok((problem, report))
}

/// Information from a 3×3 covariance given as its upper triangle (our order).
fn covariance3(r: &Record, c: [f64; 6], order: &str) -> Result<Information, ReadError> {
    let cov = [[c[0], c[1], c[2]], [c[1], c[3], c[4]], [c[2], c[4], c[5]]];
    Information::from_covariance(3, cov)
        .map_err(|e| r.err("covariance", super::covariance_error(e, order)))
}
