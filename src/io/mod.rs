//! Readers and writers, one file per format: [`g2o`] (with the lab's `GRAPHSLAM_*` extension tags), [`toro`],
//! [`gtsam`] (GTSAM's text files: Victoria Park, `.graph` files with `BR` lines), and the real data sets
//! [`plaza`] (CMU range-only), [`utias`] (UTIAS MRCLAM) and [`freiburg`] (the Freiburg robot-mapping course's
//! `sensor_data.dat`). docs/FORMAT.md describes every tag and column field by field.
//!
//! The graph formats are line-based text: a tag, then whitespace-separated fields. Blank lines and lines whose
//! first non-blank character is `#` are comments. Every reader returns a [`ReadError`] naming the file, the line
//! and the field at fault; nothing is skipped silently: a tag we do not model is an error unless
//! [`ReadOptions::skip_unknown`] is set, and then the skipped lines are counted in the [`ReadReport`] for the
//! caller to show.
//!
//! Variables (g2o, TORO): poses and landmarks share one id space (an id is declared once, as one kind). Poses
//! get indices in ascending id order, landmarks likewise, so the same file always gives the same [`Problem`];
//! `pose_ids`/`landmark_ids` keep the file's ids. When a file declares at least one vertex, every edge must name
//! declared vertices. When it declares none, the edges imply the vertices (their kinds follow from the edge
//! types) and the initial estimate comes from [`crate::solve::init::initialize_missing`]. GTSAM files and the
//! data sets keep poses and landmarks in separate id spaces (landmark 5 and pose 5 are different variables).
//!
//! The data-set readers turn logs into a graph: a pose per odometry step or sighting time, relative-pose
//! factors from the odometry, sightings as factors, ground truth attached by time. Their noise models are
//! documented per reader and can be overridden with [`ReadOptions`].

pub mod freiburg;
pub mod g2o;
pub mod gtsam;
pub mod plaza;
pub mod toro;
pub mod utias;

use std::collections::HashMap;
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::factors::noise::NoiseError;
use crate::factors::odometry::Control;
use crate::factors::{
    BearingFactor, BetweenFactor, CompassFactor, Factor, GpsFactor, GyroFactor, Information,
    LandmarkPriorFactor, OdometryFactor, PointFactor, PosePriorFactor, RangeBearingFactor,
    RangeFactor,
};
use crate::geometry::{Point2, Pose2};
use crate::graph::{GroundTruth, LabNoise, Problem, Values};

/// What went wrong, and where.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadError {
    pub file: PathBuf,
    /// 1-based line number, 0 when the error is about the file as a whole.
    pub line: usize,
    /// The field at fault (e.g. `"x"`, `"information[3]"`, `"tag"`), empty when not one field.
    pub field: String,
    pub message: String,
}

impl ReadError {
    pub fn new(
        file: &Path,
        line: usize,
        field: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Self {
            file: file.to_path_buf(),
            line,
            field: field.into(),
            message: message.into(),
        }
    }
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if self.line > 0 {
            write!(f, ":{}", self.line)?;
        }
        if !self.field.is_empty() {
            write!(f, ": field '{}'", self.field)?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for ReadError {}

/// Which reader to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Format {
    /// By extension and content (see [`detect_format`]).
    #[default]
    Auto,
    G2o,
    Toro,
    /// GTSAM's text format (`ODOMETRY`, `LANDMARK`, `BR`, `VERTEX2`, `EDGE2`).
    Gtsam,
    /// CMU Plaza range-only data (`*_DR.txt`, `*_TD.txt`, `*_GT.csv`, `*_TL.csv`).
    Plaza,
    /// UTIAS MRCLAM, one robot (`Odometry.csv`, `Measurement.csv`, `Barcodes.csv`, …).
    Utias,
    /// The Freiburg robot-mapping course's `sensor_data.dat` (with `world.dat`).
    Freiburg,
}

impl Format {
    /// Parse a `--format` value: `auto`, `g2o`, `toro`, `gtsam`, `plaza`, `utias` or `freiburg`
    /// (case-insensitive; `graph` means TORO).
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "auto" => Some(Format::Auto),
            "g2o" => Some(Format::G2o),
            "toro" | "graph" => Some(Format::Toro),
            "gtsam" => Some(Format::Gtsam),
            "plaza" => Some(Format::Plaza),
            "utias" => Some(Format::Utias),
            "freiburg" => Some(Format::Freiburg),
            _ => None,
        }
    }
    pub fn name(&self) -> &'static str {
        match self {
            Format::Auto => "auto",
            Format::G2o => "g2o",
            Format::Toro => "toro",
            Format::Gtsam => "gtsam",
            Format::Plaza => "plaza",
            Format::Utias => "utias",
            Format::Freiburg => "freiburg",
        }
    }
    /// Every name [`Format::parse`] accepts (its canonical ones).
    pub const NAMES: &'static [&'static str] =
        &["auto", "g2o", "toro", "gtsam", "plaza", "utias", "freiburg"];
    /// The format an extension names: `.g2o` or `.graph` (case-insensitive). A `.graph` file may still turn
    /// out to be GTSAM's (it has `BR` lines): [`detect_format`] looks inside.
    pub fn from_extension(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "g2o" => Some(Format::G2o),
            "graph" => Some(Format::Toro),
            _ => None,
        }
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Bias variables for range measurements (Plaza): a constant offset `b` in `z = ‖m − t‖ + b + η`, estimated
/// with the map (initial value 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RangeBias {
    /// No bias variable: ranges are taken as unbiased.
    #[default]
    None,
    /// One bias shared by every beacon (one sensor offset).
    Shared,
    /// One bias per beacon.
    PerBeacon,
}

impl RangeBias {
    /// Parse `none`, `shared` or `per-beacon` (also `per_beacon`, `perbeacon`), case-insensitive.
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "none" => Some(RangeBias::None),
            "shared" => Some(RangeBias::Shared),
            "per-beacon" | "per_beacon" | "perbeacon" => Some(RangeBias::PerBeacon),
            _ => None,
        }
    }
    pub fn name(&self) -> &'static str {
        match self {
            RangeBias::None => "none",
            RangeBias::Shared => "shared",
            RangeBias::PerBeacon => "per-beacon",
        }
    }
}

/// Reader options. The noise fields apply to the data-set readers (Plaza, UTIAS, Freiburg), which build their
/// factors' information from a sensor model; `None` keeps each reader's default (docs/FORMAT.md lists them).
/// Graph files (g2o, TORO, GTSAM) carry their own information and ignore them.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadOptions {
    /// Skip lines whose tag graphslam does not model (counted in [`ReadReport::skipped`]) instead of failing.
    pub skip_unknown: bool,
    /// Plaza: estimate a range bias (none, one shared, or one per beacon).
    pub range_bias: RangeBias,
    /// Odometry standard deviations `σx σy σθ` (m, m, rad) of one step (Plaza, Freiburg) or, for UTIAS, of one
    /// second of driving (the covariance grows linearly with the interval).
    pub odometry_sigmas: Option<[f64; 3]>,
    /// Range standard deviation (m): Plaza ranges, UTIAS and Freiburg sightings.
    pub range_sigma: Option<f64>,
    /// Bearing standard deviation (rad): UTIAS and Freiburg sightings.
    pub bearing_sigma: Option<f64>,
    /// Plaza: a known range scale `s` (calibration): each range `z` is used as `z / s`. `None` means 1.
    pub range_scale: Option<f64>,
    /// Plaza: estimate one range scale `s` as a variable (`z = s·r + b`), beside any offset of `range_bias`.
    pub estimate_range_scale: bool,
}

impl ReadOptions {
    /// The defaults, usable in `const` items (`ReadOptions { skip_unknown: true, ..ReadOptions::DEFAULT }`).
    pub const DEFAULT: ReadOptions = ReadOptions {
        skip_unknown: false,
        range_bias: RangeBias::None,
        odometry_sigmas: None,
        range_sigma: None,
        bearing_sigma: None,
        range_scale: None,
        estimate_range_scale: false,
    };
}

impl Default for ReadOptions {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Lines of one tag that a reader skipped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SkippedTag {
    pub tag: String,
    pub count: usize,
    /// The first line with this tag (1-based).
    pub first_line: usize,
}

/// What a reader did besides building the problem, for the caller to report.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReadReport {
    /// The format actually read (never `Auto`).
    pub format: Format,
    /// Tags skipped because of [`ReadOptions::skip_unknown`], in order of first appearance.
    pub skipped: Vec<SkippedTag>,
    /// TORO `EQUIV` lines read and ignored (g2o ignores them too; see docs/FORMAT.md).
    pub ignored_equiv: usize,
    /// The file had no vertex lines: vertices were implied by the edges and initialised from them.
    pub implied_vertices: bool,
    /// What a data-set reader built or could not find (e.g. a missing ground-truth file), one line each.
    pub notes: Vec<String>,
}

impl ReadReport {
    /// Total number of skipped lines.
    pub fn skipped_lines(&self) -> usize {
        self.skipped.iter().map(|s| s.count).sum()
    }
    /// One human-readable warning per thing the user should know about (empty when nothing happened).
    pub fn warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        for s in &self.skipped {
            w.push(format!(
                "skipped {} line{} with tag '{}' (first on line {}), which graphslam does not read",
                s.count,
                if s.count == 1 { "" } else { "s" },
                s.tag,
                s.first_line
            ));
        }
        if self.ignored_equiv > 0 {
            w.push(format!(
                "ignored {} EQUIV line{} (vertex equivalences; g2o ignores them too)",
                self.ignored_equiv,
                if self.ignored_equiv == 1 { "" } else { "s" }
            ));
        }
        if self.implied_vertices {
            w.push("the file has no vertex lines: vertices were implied by the edges and initialised by composing them".into());
        }
        w.extend(self.notes.iter().cloned());
        w
    }
}

/// Read a problem, choosing the reader by `format` ([`Format::Auto`]: by extension, then by the first tag).
pub fn read_path(path: &Path, format: Format, opts: &ReadOptions) -> Result<Problem, ReadError> {
    read_path_with_report(path, format, opts).map(|(p, _)| p)
}

/// [`read_path`], also returning what was skipped or implied (the CLI prints [`ReadReport::warnings`]).
/// `path` is a file, or for the data sets (Plaza, UTIAS, Freiburg) a file of the set or its folder.
pub fn read_path_with_report(
    path: &Path,
    format: Format,
    opts: &ReadOptions,
) -> Result<(Problem, ReadReport), ReadError> {
    let (format, text) = match format {
        Format::Auto => detect(path)?,
        f => (f, None),
    };
    let text_or_read = |text: Option<String>| match text {
        Some(t) => Ok(t),
        None => read_text(path),
    };
    match format {
        Format::Toro => toro::parse_str(&text_or_read(text)?, path, opts),
        Format::Gtsam => gtsam::parse_str(&text_or_read(text)?, path, opts),
        Format::Plaza => plaza::read_with_report(path, opts),
        Format::Utias => utias::read_with_report(path, opts),
        Format::Freiburg => freiburg::read_with_report(path, opts),
        Format::G2o | Format::Auto => g2o::parse_str(&text_or_read(text)?, path, opts),
    }
}

/// The format of a path:
///
/// - a folder: Plaza if it holds one `*_DR.txt`, UTIAS if it holds `Odometry.csv` and `Measurement.csv`,
///   Freiburg if it holds `sensor_data.dat`;
/// - a file named `*_DR.txt` (Plaza), one of UTIAS's five CSV names, or `sensor_data.dat` (Freiburg);
/// - `.g2o`: g2o; `.graph`: TORO, or GTSAM when the file has `BR` lines;
/// - else by the first tag: a g2o tag, a TORO tag (GTSAM when `BR` lines follow), `ODOMETRY` with more than
///   three fields, `LANDMARK` or `BR` (GTSAM), `ODOMETRY` with three fields or `SENSOR` (Freiburg).
pub fn detect_format(path: &Path) -> Result<Format, ReadError> {
    detect(path).map(|(f, _)| f)
}

/// [`detect_format`], also returning the file's text when it had to read it.
fn detect(path: &Path) -> Result<(Format, Option<String>), ReadError> {
    if path.is_dir() {
        return detect_folder(path).map(|f| (f, None));
    }
    if let Some(f) = detect_by_name(path) {
        return Ok((f, None));
    }
    if Format::from_extension(path) == Some(Format::G2o) {
        return Ok((Format::G2o, None));
    }
    let text = read_text(path)?;
    let f = if Format::from_extension(path) == Some(Format::Toro) {
        if has_tag(&text, "BR") {
            Format::Gtsam
        } else {
            Format::Toro
        }
    } else {
        detect_from_text(&text, path)?
    };
    Ok((f, Some(text)))
}

/// A data-set file recognised by its name.
fn detect_by_name(path: &Path) -> Option<Format> {
    let name = path.file_name()?.to_str()?;
    if plaza::is_dr_name(name) {
        return Some(Format::Plaza);
    }
    if utias::FILES.contains(&name) {
        return Some(Format::Utias);
    }
    if name == freiburg::SENSOR_FILE {
        return Some(Format::Freiburg);
    }
    None
}

fn detect_folder(dir: &Path) -> Result<Format, ReadError> {
    if !plaza::dr_files(dir)?.is_empty() {
        return Ok(Format::Plaza);
    }
    if dir.join(utias::ODOMETRY_FILE).is_file() && dir.join(utias::MEASUREMENT_FILE).is_file() {
        return Ok(Format::Utias);
    }
    if dir.join(freiburg::SENSOR_FILE).is_file() {
        return Ok(Format::Freiburg);
    }
    Err(ReadError::new(
        dir,
        0,
        "",
        format!(
            "this folder is not a data set graphslam knows: it expects a Plaza '*_DR.txt', UTIAS '{}' and '{}', \
             or Freiburg '{}'",
            utias::ODOMETRY_FILE,
            utias::MEASUREMENT_FILE,
            freiburg::SENSOR_FILE
        ),
    ))
}

/// Whether some line of `text` has tag `tag`.
fn has_tag(text: &str, tag: &str) -> bool {
    text.lines().any(|l| first_token(l) == Some(tag))
}

fn detect_from_text(text: &str, file: &Path) -> Result<Format, ReadError> {
    for (n, line) in text.lines().enumerate() {
        let Some(tag) = first_token(line) else {
            continue;
        };
        if g2o::is_known_tag(tag) {
            return Ok(Format::G2o);
        }
        if toro::is_known_tag(tag) {
            return Ok(if has_tag(text, "BR") {
                Format::Gtsam
            } else {
                Format::Toro
            });
        }
        // GTSAM's ODOMETRY has 11 fields, the Freiburg course's 3.
        let fields = line.split_whitespace().count() - 1;
        match tag {
            "ODOMETRY" if fields == 3 => return Ok(Format::Freiburg),
            "SENSOR" => return Ok(Format::Freiburg),
            "ODOMETRY" | "LANDMARK" | "BR" => return Ok(Format::Gtsam),
            _ => {}
        }
        return Err(ReadError::new(
            file,
            n + 1,
            "tag",
            format!(
                "cannot tell the format from the first tag '{tag}' (not a g2o, TORO, GTSAM or Freiburg tag); \
                 name it with --format ({})",
                Format::NAMES[1..].join(", ")
            ),
        ));
    }
    Err(ReadError::new(
        file,
        0,
        "",
        "file is empty: no vertices and no edges",
    ))
}

/// Write `problem` with `values` as the vertex estimates: TORO for a `.graph` extension, else g2o.
pub fn write_path(path: &Path, problem: &Problem, values: &Values) -> Result<(), std::io::Error> {
    let file = std::fs::File::create(path)?;
    let mut w = std::io::BufWriter::new(file);
    match Format::from_extension(path) {
        Some(Format::Toro) => toro::write(&mut w, problem, values)?,
        _ => g2o::write(&mut w, problem, values)?,
    }
    w.flush()
}

// ---------------------------------------------------------------------------------------------------------
// Shared reading machinery.

/// The whole file as text; a non-UTF-8 byte is an error naming its line.
pub(crate) fn read_text(path: &Path) -> Result<String, ReadError> {
    let bytes = std::fs::read(path)
        .map_err(|e| ReadError::new(path, 0, "", format!("cannot read file: {e}")))?;
    String::from_utf8(bytes).map_err(|e| {
        let upto = e.utf8_error().valid_up_to();
        let line = e.as_bytes()[..upto].iter().filter(|&&b| b == b'\n').count() + 1;
        ReadError::new(path, line, "", "line is not valid UTF-8 text")
    })
}

/// The tag of a line, `None` for blank and comment lines.
pub(crate) fn first_token(line: &str) -> Option<&str> {
    let t = line.split_whitespace().next()?;
    if t.starts_with('#') { None } else { Some(t) }
}

/// One data line: its tag and fields, with the field names its tag defines.
pub(crate) struct Record<'a> {
    pub file: &'a Path,
    pub line: usize,
    pub tag: &'a str,
    pub fields: Vec<&'a str>,
    pub names: &'static [&'static str],
}

impl<'a> Record<'a> {
    /// Split a line whose tag has a fixed list of fields; a missing or extra field is an error.
    pub fn fixed(
        file: &'a Path,
        line: usize,
        text: &'a str,
        names: &'static [&'static str],
    ) -> Result<Self, ReadError> {
        let mut it = text.split_whitespace();
        let tag = it.next().unwrap_or("");
        Self::with_fields(file, line, tag, it.collect(), names)
    }

    /// A record from fields already split (CSV rows, tagless number columns); `tag` names the kind of line in
    /// messages. A missing or extra field is an error.
    pub fn with_fields(
        file: &'a Path,
        line: usize,
        tag: &'a str,
        fields: Vec<&'a str>,
        names: &'static [&'static str],
    ) -> Result<Self, ReadError> {
        let rec = Record {
            file,
            line,
            tag,
            fields,
            names,
        };
        if rec.fields.len() < names.len() {
            let missing = names[rec.fields.len()];
            return Err(rec.err(
                missing,
                format!(
                    "truncated line: field '{missing}' is missing ({tag} has {} fields: {}; found {})",
                    names.len(),
                    names.join(" "),
                    rec.fields.len()
                ),
            ));
        }
        if rec.fields.len() > names.len() {
            let k = names.len();
            return Err(rec.err(
                "extra",
                format!(
                    "extra field {} ('{}'): {tag} has {} fields ({}), this line has {}",
                    k + 1,
                    rec.fields[k],
                    names.len(),
                    names.join(" "),
                    rec.fields.len()
                ),
            ));
        }
        Ok(rec)
    }

    pub fn err(&self, field: impl Into<String>, message: impl Into<String>) -> ReadError {
        ReadError::new(self.file, self.line, field, message)
    }

    fn name(&self, k: usize) -> String {
        match self.names.get(k) {
            Some(n) => (*n).to_string(),
            None => format!("field {}", k + 1),
        }
    }

    /// Field `k` as a finite number.
    pub fn num(&self, k: usize) -> Result<f64, ReadError> {
        let s = self.fields[k];
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(self.err(
                self.name(k),
                format!("'{s}' is not a finite number (NaN and infinity are refused)"),
            )),
            Err(_) => Err(self.err(self.name(k), format!("'{s}' is not a number"))),
        }
    }

    /// `N` numbers starting at field `k`.
    pub fn nums<const N: usize>(&self, k: usize) -> Result<[f64; N], ReadError> {
        let mut out = [0.0; N];
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.num(k + i)?;
        }
        Ok(out)
    }

    /// Field `k` as an integer vertex id.
    pub fn id(&self, k: usize) -> Result<i64, ReadError> {
        let s = self.fields[k];
        s.parse::<i64>()
            .map_err(|_| self.err(self.name(k), format!("'{s}' is not an integer vertex id")))
    }

    /// Field `k` as an integer id that the file may write as a float (`5.0000000000000000e+000`).
    pub fn int_id(&self, k: usize) -> Result<i64, ReadError> {
        let s = self.fields[k];
        if let Ok(i) = s.parse::<i64>() {
            return Ok(i);
        }
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() && v.fract() == 0.0 && v.abs() < 9.0e15 => Ok(v as i64),
            Ok(_) => Err(self.err(self.name(k), format!("'{s}' is not an integer id"))),
            Err(_) => Err(self.err(self.name(k), format!("'{s}' is not an integer id"))),
        }
    }

    /// An endpoint reference: the id in field `k`, remembered with its field name for later errors.
    pub fn end(&self, k: usize) -> Result<EndRef, ReadError> {
        Ok(EndRef {
            id: self.id(k)?,
            field: self.names.get(k).copied().unwrap_or("id"),
        })
    }

    /// Wrap an information-matrix error; `order` says which entries the file gave, in which order.
    pub fn info(
        &self,
        r: Result<Information, NoiseError>,
        order: &str,
    ) -> Result<Information, ReadError> {
        r.map_err(|e| self.err("information", format!("{e}; entries are {order}")))
    }
}

/// The kind of a vertex.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum VertexKind {
    Pose,
    Landmark,
}

impl VertexKind {
    fn name(self) -> &'static str {
        match self {
            VertexKind::Pose => "pose",
            VertexKind::Landmark => "landmark",
        }
    }
}

/// A vertex id named by an edge, with the field that named it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct EndRef {
    pub id: i64,
    pub field: &'static str,
}

/// A measurement as read, before ids are mapped to indices.
#[derive(Debug, Clone)]
pub(crate) enum Measurement {
    Between(Pose2),
    Point(Point2),
    PosePrior(Pose2),
    LandmarkPrior(Point2),
    Odometry(Control),
    RangeBearing {
        range: f64,
        bearing: f64,
    },
    Gps(Point2),
    Compass(f64),
    Gyro {
        rate: f64,
        dt: f64,
    },
    /// A range, with the offset and scale variables it includes if any.
    Range {
        range: f64,
        bias: Option<EndRef>,
        scale: Option<EndRef>,
    },
    Bearing(f64),
}

impl Measurement {
    /// The kinds of the first and (for binary factors) second vertex.
    fn kinds(&self) -> (VertexKind, Option<VertexKind>) {
        use VertexKind::*;
        match self {
            Measurement::Between(_) | Measurement::Odometry(_) | Measurement::Gyro { .. } => {
                (Pose, Some(Pose))
            }
            Measurement::Point(_)
            | Measurement::RangeBearing { .. }
            | Measurement::Range { .. }
            | Measurement::Bearing(_) => (Pose, Some(Landmark)),
            Measurement::PosePrior(_) | Measurement::Gps(_) | Measurement::Compass(_) => {
                (Pose, None)
            }
            Measurement::LandmarkPrior(_) => (Landmark, None),
        }
    }
}

struct RawEdge {
    line: usize,
    tag: String,
    a: EndRef,
    b: Option<EndRef>,
    m: Measurement,
    info: Information,
}

struct Decl {
    kind: VertexKind,
    line: usize,
    tag: String,
}

/// Collects what a reader parsed and turns it into a [`Problem`], checking ids and kinds.
pub(crate) struct Builder<'a> {
    file: &'a Path,
    /// How error messages name this format's vertex lines, e.g. "VERTEX_SE2 or VERTEX_XY".
    vertex_tags: &'static str,
    decls: HashMap<i64, Decl>,
    poses: Vec<(i64, Pose2)>,
    landmarks: Vec<(i64, Point2)>,
    edges: Vec<RawEdge>,
    fix: Vec<(usize, EndRef)>,
    truth_poses: Vec<(usize, EndRef, Pose2)>,
    truth_landmarks: Vec<(usize, EndRef, Point2)>,
    lab_noise: Option<LabNoise>,
    lab_noise_line: usize,
    /// Sensor biases: their own id space, declared by `GRAPHSLAM_BIAS` (id → line).
    bias_decls: HashMap<i64, usize>,
    biases: Vec<(i64, f64, String)>,
    pub report: ReadReport,
}

impl<'a> Builder<'a> {
    pub fn new(file: &'a Path, format: Format, vertex_tags: &'static str) -> Self {
        Self {
            file,
            vertex_tags,
            decls: HashMap::new(),
            poses: Vec::new(),
            landmarks: Vec::new(),
            edges: Vec::new(),
            fix: Vec::new(),
            truth_poses: Vec::new(),
            truth_landmarks: Vec::new(),
            lab_noise: None,
            lab_noise_line: 0,
            bias_decls: HashMap::new(),
            biases: Vec::new(),
            report: ReadReport {
                format,
                ..Default::default()
            },
        }
    }

    fn declare(
        &mut self,
        rec: &Record,
        field: &str,
        id: i64,
        kind: VertexKind,
    ) -> Result<(), ReadError> {
        if let Some(d) = self.decls.get(&id) {
            let msg = if d.kind == kind {
                format!(
                    "duplicate id {id}: already declared as a {} by {} on line {}",
                    d.kind.name(),
                    d.tag,
                    d.line
                )
            } else {
                format!(
                    "id {id} is already a {} ({} on line {}): poses and landmarks share one id space",
                    d.kind.name(),
                    d.tag,
                    d.line
                )
            };
            return Err(rec.err(field, msg));
        }
        self.decls.insert(
            id,
            Decl {
                kind,
                line: rec.line,
                tag: rec.tag.to_string(),
            },
        );
        Ok(())
    }

    pub fn pose_vertex(
        &mut self,
        rec: &Record,
        id_field: usize,
        pose: Pose2,
    ) -> Result<(), ReadError> {
        let id = rec.id(id_field)?;
        self.declare(rec, rec.names[id_field], id, VertexKind::Pose)?;
        self.poses.push((id, pose));
        Ok(())
    }

    pub fn landmark_vertex(
        &mut self,
        rec: &Record,
        id_field: usize,
        p: Point2,
    ) -> Result<(), ReadError> {
        let id = rec.id(id_field)?;
        self.declare(rec, rec.names[id_field], id, VertexKind::Landmark)?;
        self.landmarks.push((id, p));
        Ok(())
    }

    pub fn edge(
        &mut self,
        rec: &Record,
        a: EndRef,
        b: Option<EndRef>,
        m: Measurement,
        info: Information,
    ) -> Result<(), ReadError> {
        if let Some(b) = b
            && b.id == a.id
        {
            return Err(rec.err(b.field, format!("edge from vertex {} to itself", a.id)));
        }
        self.edges.push(RawEdge {
            line: rec.line,
            tag: rec.tag.to_string(),
            a,
            b,
            m,
            info,
        });
        Ok(())
    }

    /// A sensor bias variable: its id (own id space), initial value and name.
    pub fn bias(
        &mut self,
        rec: &Record,
        e: EndRef,
        value: f64,
        name: String,
    ) -> Result<(), ReadError> {
        if let Some(line) = self.bias_decls.insert(e.id, rec.line) {
            return Err(rec.err(
                e.field,
                format!(
                    "duplicate bias id {}: already declared on line {line}",
                    e.id
                ),
            ));
        }
        self.biases.push((e.id, value, name));
        Ok(())
    }

    pub fn fix(&mut self, rec: &Record, e: EndRef) {
        self.fix.push((rec.line, e));
    }

    pub fn truth_pose(&mut self, rec: &Record, e: EndRef, p: Pose2) {
        self.truth_poses.push((rec.line, e, p));
    }

    pub fn truth_landmark(&mut self, rec: &Record, e: EndRef, p: Point2) {
        self.truth_landmarks.push((rec.line, e, p));
    }

    pub fn lab_noise(&mut self, rec: &Record, noise: LabNoise) -> Result<(), ReadError> {
        if self.lab_noise.is_some() {
            return Err(rec.err(
                "tag",
                format!(
                    "a second {} line (the first is on line {})",
                    rec.tag, self.lab_noise_line
                ),
            ));
        }
        self.lab_noise = Some(noise);
        self.lab_noise_line = rec.line;
        Ok(())
    }

    /// Handle a tag the reader does not model: skip and count it, or fail with `message`.
    pub fn unknown(
        &mut self,
        opts: &ReadOptions,
        line: usize,
        tag: &str,
        message: String,
    ) -> Result<(), ReadError> {
        if !opts.skip_unknown {
            return Err(ReadError::new(self.file, line, "tag", message));
        }
        match self.report.skipped.iter_mut().find(|s| s.tag == tag) {
            Some(s) => s.count += 1,
            None => self.report.skipped.push(SkippedTag {
                tag: tag.to_string(),
                count: 1,
                first_line: line,
            }),
        }
        Ok(())
    }

    /// Map ids to indices, check every reference, and build the problem (initialising implied vertices).
    pub fn finish(mut self) -> Result<(Problem, ReadReport), ReadError> {
        let file = self.file;
        if self.decls.is_empty() && self.edges.is_empty() {
            return Err(ReadError::new(
                file,
                0,
                "",
                "file is empty: no vertices and no edges",
            ));
        }
        let implied = self.decls.is_empty();
        if implied {
            self.imply_vertices()?;
        }
        let implied_biases = self.bias_decls.is_empty();
        if implied_biases {
            for e in &self.edges {
                if let Measurement::Range { bias, scale, .. } = &e.m {
                    // An implied offset starts at 0, an implied scale at 1.
                    for (r, start) in [(bias, 0.0), (scale, 1.0)] {
                        if let Some(r) = r
                            && self.bias_decls.insert(r.id, e.line).is_none()
                        {
                            self.biases.push((r.id, start, String::new()));
                        }
                    }
                }
            }
        }
        self.poses.sort_by_key(|(id, _)| *id);
        self.landmarks.sort_by_key(|(id, _)| *id);
        self.biases.sort_by_key(|(id, _, _)| *id);
        let bias_index: HashMap<i64, usize> = self
            .biases
            .iter()
            .enumerate()
            .map(|(k, (id, _, _))| (*id, k))
            .collect();
        let pose_index: HashMap<i64, usize> = self
            .poses
            .iter()
            .enumerate()
            .map(|(i, (id, _))| (*id, i))
            .collect();
        let lm_index: HashMap<i64, usize> = self
            .landmarks
            .iter()
            .enumerate()
            .map(|(i, (id, _))| (*id, i))
            .collect();

        // Resolve one reference to an index of the wanted kind, or say precisely what is wrong with it.
        let resolve =
            |line: usize, tag: &str, e: EndRef, want: VertexKind| -> Result<usize, ReadError> {
                let (own, other) = match want {
                    VertexKind::Pose => (&pose_index, &lm_index),
                    VertexKind::Landmark => (&lm_index, &pose_index),
                };
                if let Some(&i) = own.get(&e.id) {
                    return Ok(i);
                }
                let msg = if other.contains_key(&e.id) {
                    let d = &self.decls[&e.id];
                    format!(
                        "vertex {} is a {} ({} on line {}), but field '{}' of {tag} needs a {}",
                        e.id,
                        d.kind.name(),
                        d.tag,
                        d.line,
                        e.field,
                        want.name()
                    )
                } else if implied {
                    format!(
                        "{tag} refers to vertex {}, which no edge of the file implies",
                        e.id
                    )
                } else {
                    format!(
                        "{tag} refers to vertex {}, which no {} line declares",
                        e.id, self.vertex_tags
                    )
                };
                Err(ReadError::new(file, line, e.field, msg))
            };

        let mut factors = Vec::with_capacity(self.edges.len());
        for e in &self.edges {
            let (ka, kb) = e.m.kinds();
            let a = resolve(e.line, &e.tag, e.a, ka)?;
            let b = match (e.b, kb) {
                (Some(r), Some(k)) => resolve(e.line, &e.tag, r, k)?,
                _ => a,
            };
            let information = e.info;
            factors.push(match &e.m {
                Measurement::Between(z) => Factor::Between(BetweenFactor {
                    i: a,
                    j: b,
                    measurement: *z,
                    information,
                }),
                Measurement::Point(z) => Factor::Point(PointFactor {
                    pose: a,
                    landmark: b,
                    measurement: *z,
                    information,
                }),
                Measurement::PosePrior(z) => Factor::PosePrior(PosePriorFactor {
                    pose: a,
                    measurement: *z,
                    information,
                }),
                Measurement::LandmarkPrior(z) => Factor::LandmarkPrior(LandmarkPriorFactor {
                    landmark: a,
                    measurement: *z,
                    information,
                }),
                Measurement::Odometry(u) => Factor::Odometry(OdometryFactor {
                    i: a,
                    j: b,
                    control: *u,
                    information,
                }),
                Measurement::RangeBearing { range, bearing } => {
                    Factor::RangeBearing(RangeBearingFactor {
                        pose: a,
                        landmark: b,
                        range: *range,
                        bearing: *bearing,
                        information,
                    })
                }
                Measurement::Gps(z) => Factor::Gps(GpsFactor {
                    pose: a,
                    measurement: *z,
                    information,
                }),
                Measurement::Compass(z) => Factor::Compass(CompassFactor {
                    pose: a,
                    measurement: *z,
                    information,
                }),
                Measurement::Gyro { rate, dt } => Factor::Gyro(GyroFactor {
                    i: a,
                    j: b,
                    rate: *rate,
                    dt: *dt,
                    information,
                }),
                Measurement::Range { range, bias, scale } => {
                    let resolve = |r: &Option<EndRef>| -> Result<Option<usize>, ReadError> {
                        let Some(r) = r else { return Ok(None) };
                        match bias_index.get(&r.id) {
                            Some(&k) => Ok(Some(k)),
                            None => Err(ReadError::new(
                                file,
                                e.line,
                                r.field,
                                format!(
                                    "{} refers to bias {}, which no GRAPHSLAM_BIAS line declares",
                                    e.tag, r.id
                                ),
                            )),
                        }
                    };
                    Factor::Range(RangeFactor {
                        pose: a,
                        landmark: b,
                        bias: resolve(bias)?,
                        scale: resolve(scale)?,
                        range: *range,
                        information,
                    })
                }
                Measurement::Bearing(z) => Factor::Bearing(BearingFactor {
                    pose: a,
                    landmark: b,
                    bearing: *z,
                    information,
                }),
            });
        }

        let mut fixed = vec![false; self.poses.len()];
        for (line, e) in &self.fix {
            fixed[resolve(*line, "FIX", *e, VertexKind::Pose)?] = true;
        }

        let truth = if self.truth_poses.is_empty() && self.truth_landmarks.is_empty() {
            None
        } else {
            let mut t = GroundTruth {
                poses: vec![None; self.poses.len()],
                landmarks: vec![None; self.landmarks.len()],
            };
            for (line, e, p) in &self.truth_poses {
                let i = resolve(*line, "GRAPHSLAM_TRUTH_SE2", *e, VertexKind::Pose)?;
                if t.poses[i].replace(*p).is_some() {
                    return Err(ReadError::new(
                        file,
                        *line,
                        e.field,
                        format!("second truth line for pose {}", e.id),
                    ));
                }
            }
            for (line, e, p) in &self.truth_landmarks {
                let j = resolve(*line, "GRAPHSLAM_TRUTH_XY", *e, VertexKind::Landmark)?;
                if t.landmarks[j].replace(*p).is_some() {
                    return Err(ReadError::new(
                        file,
                        *line,
                        e.field,
                        format!("second truth line for landmark {}", e.id),
                    ));
                }
            }
            Some(t)
        };

        let name = file
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut problem = Problem {
            name,
            initial: Values {
                poses: self.poses.iter().map(|(_, p)| *p).collect(),
                landmarks: self.landmarks.iter().map(|(_, p)| *p).collect(),
                biases: self.biases.iter().map(|(_, b, _)| *b).collect(),
            },
            pose_ids: self.poses.iter().map(|(id, _)| *id).collect(),
            landmark_ids: self.landmarks.iter().map(|(id, _)| *id).collect(),
            bias_names: self.biases.iter().map(|(_, _, n)| n.clone()).collect(),
            fixed,
            factors,
            truth,
            lab_noise: self.lab_noise,
        };
        if implied {
            let known_poses = vec![false; problem.num_poses()];
            let known_landmarks = vec![false; problem.num_landmarks()];
            crate::solve::init::initialize_missing(&mut problem, &known_poses, &known_landmarks).map_err(|e| {
                ReadError::new(
                    file,
                    0,
                    "",
                    format!("the file has no vertex lines, so initial values come from its edges, but {e}"),
                )
            })?;
            self.report.implied_vertices = true;
        }
        Ok((problem, self.report))
    }

    /// No vertex lines: every id an edge names becomes a vertex of the kind that edge needs.
    fn imply_vertices(&mut self) -> Result<(), ReadError> {
        for e in &self.edges {
            let (ka, kb) = e.m.kinds();
            let ends = [(Some(e.a), Some(ka)), (e.b, kb)];
            for (r, k) in ends {
                let (Some(r), Some(k)) = (r, k) else { continue };
                match self.decls.get(&r.id) {
                    Some(d) if d.kind != k => {
                        return Err(ReadError::new(
                            self.file,
                            e.line,
                            r.field,
                            format!(
                                "vertex {} is used as a {} on line {} ({}) and as a {} here: poses and landmarks \
                                 share one id space",
                                r.id,
                                d.kind.name(),
                                d.line,
                                d.tag,
                                k.name()
                            ),
                        ));
                    }
                    Some(_) => {}
                    None => {
                        self.decls.insert(
                            r.id,
                            Decl {
                                kind: k,
                                line: e.line,
                                tag: e.tag.clone(),
                            },
                        );
                        // Placeholders: initialize_missing overwrites every one of them.
                        match k {
                            VertexKind::Pose => self.poses.push((r.id, Pose2::identity())),
                            VertexKind::Landmark => self.landmarks.push((r.id, Point2::default())),
                        }
                    }
                }
            }
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------------------
// Shared machinery of the GTSAM and data-set readers.

/// [`Problem::name`] for a file: its stem.
pub(crate) fn file_stem(file: &Path) -> String {
    file.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// A covariance the noise model refused, worded for a covariance (NoiseError speaks of information).
pub(crate) fn covariance_error(e: NoiseError, order: &str) -> String {
    let what = match e {
        NoiseError::NotFinite => {
            "covariance has a non-finite entry or is too small to invert".to_string()
        }
        NoiseError::NotPositiveDefinite(k) => format!(
            "covariance is not symmetric positive definite (leading minor {k} is not positive)"
        ),
        NoiseError::BadSigma(s) => format!("standard deviation {s} is not positive and finite"),
    };
    format!("{what}; entries are {order}")
}

/// [`crate::solve::init::initialize_missing`], its failure as a [`ReadError`] about `file`.
pub(crate) fn initialize(
    problem: &mut Problem,
    known_poses: &[bool],
    known_landmarks: &[bool],
    file: &Path,
) -> Result<(), ReadError> {
    crate::solve::init::initialize_missing(problem, known_poses, known_landmarks)
        .map_err(|e| ReadError::new(file, 0, "", format!("initial values: {e}")))
}

/// A file beside `path` (in the same folder).
pub(crate) fn sibling(path: &Path, name: &str) -> PathBuf {
    match path.parent() {
        Some(d) => d.join(name),
        None => PathBuf::from(name),
    }
}

/// The data rows of a CSV file with a header line: each row's 1-based line number and its fields. The header
/// must name `columns` (case-insensitive, spaces ignored), so a file of another kind is refused at line 1.
pub(crate) fn csv_rows<'t>(
    text: &'t str,
    file: &Path,
    columns: &[&str],
) -> Result<Vec<(usize, Vec<&'t str>)>, ReadError> {
    let mut rows = Vec::new();
    let mut header_seen = false;
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if !header_seen {
            let got: Vec<String> = fields.iter().map(|f| f.to_ascii_lowercase()).collect();
            if got.len() != columns.len() || got.iter().zip(columns).any(|(g, c)| g != c) {
                return Err(ReadError::new(
                    file,
                    n + 1,
                    "header",
                    format!(
                        "expected the header '{}', found '{line}'",
                        columns.join(",")
                    ),
                ));
            }
            header_seen = true;
            continue;
        }
        rows.push((n + 1, fields));
    }
    if !header_seen {
        return Err(ReadError::new(
            file,
            0,
            "",
            format!(
                "file is empty (expected the header '{}')",
                columns.join(",")
            ),
        ));
    }
    Ok(rows)
}

/// Times must not go backwards: `t` on `line` after `prev`.
pub(crate) fn check_time_order(
    rec: &Record,
    field: &str,
    t: f64,
    prev: Option<f64>,
) -> Result<(), ReadError> {
    match prev {
        Some(p) if t < p => Err(rec.err(
            field,
            format!("time {t} is earlier than the previous row's {p}: rows must be in time order"),
        )),
        _ => Ok(()),
    }
}

/// Ground-truth poses by time, for attaching truth to poses made at other times.
#[derive(Debug, Clone, Default)]
pub(crate) struct Track {
    pub times: Vec<f64>,
    pub poses: Vec<Pose2>,
}

impl Track {
    /// The pose at `t`, interpolated linearly between the two samples around it (the heading along the
    /// shorter arc); `None` outside the track or where those samples are more than `max_gap` seconds apart.
    pub fn at(&self, t: f64, max_gap: f64) -> Option<Pose2> {
        let n = self.times.len();
        if n == 0 || t < self.times[0] || t > self.times[n - 1] {
            return None;
        }
        let k = self.times.partition_point(|&s| s < t);
        if k < n && self.times[k] == t {
            return Some(self.poses[k]);
        }
        let (a, b) = (k - 1, k);
        let (ta, tb) = (self.times[a], self.times[b]);
        if tb - ta > max_gap {
            return None;
        }
        let s = (t - ta) / (tb - ta);
        let (pa, pb) = (&self.poses[a], &self.poses[b]);
        let dth = crate::geometry::normalize_angle(pb.theta - pa.theta);
        Some(Pose2::new(
            pa.x + s * (pb.x - pa.x),
            pa.y + s * (pb.y - pa.y),
            pa.theta + s * dth,
        ))
    }
}

// ---------------------------------------------------------------------------------------------------------
// Shared writing machinery.

/// The ids to write: the problem's own when complete and unique across both kinds (always so for a problem
/// read from a file), else poses `0..n` and landmarks `n..n+m`.
pub(crate) fn write_ids(problem: &Problem) -> (Vec<i64>, Vec<i64>) {
    let (n, m) = (problem.num_poses(), problem.num_landmarks());
    if problem.pose_ids.len() == n && problem.landmark_ids.len() == m {
        let mut all: Vec<i64> = problem
            .pose_ids
            .iter()
            .chain(&problem.landmark_ids)
            .copied()
            .collect();
        all.sort_unstable();
        if all.windows(2).all(|w| w[0] != w[1]) {
            return (problem.pose_ids.clone(), problem.landmark_ids.clone());
        }
    }
    (
        (0..n as i64).collect(),
        (n as i64..(n + m) as i64).collect(),
    )
}

/// Checks that `values` fits `problem`.
pub(crate) fn check_values(problem: &Problem, values: &Values) -> std::io::Result<()> {
    if values.poses.len() != problem.num_poses()
        || values.landmarks.len() != problem.num_landmarks()
        || values.biases.len() != problem.initial.biases.len()
    {
        return Err(invalid(format!(
            "values have {} poses, {} landmarks and {} biases, the problem {}, {} and {}",
            values.poses.len(),
            values.landmarks.len(),
            values.biases.len(),
            problem.num_poses(),
            problem.num_landmarks(),
            problem.initial.biases.len()
        )));
    }
    if let Some(k) = values.biases.iter().position(|b| !b.is_finite()) {
        let name = problem.describe(crate::factors::Var::Bias(k));
        return Err(invalid(format!("{name} is not finite")));
    }
    Ok(())
}

pub(crate) fn invalid(msg: String) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidInput, msg)
}

/// `tag` then each field with Rust's `{}` (the shortest text that parses back to the same bits).
pub(crate) fn write_line<W: Write>(
    w: &mut W,
    tag: &str,
    ints: &[i64],
    nums: &[f64],
) -> std::io::Result<()> {
    if let Some(x) = nums.iter().find(|x| !x.is_finite()) {
        // The readers refuse NaN and infinity, so such a file would not read back.
        return Err(invalid(format!("cannot write {x} in a {tag} line")));
    }
    w.write_all(tag.as_bytes())?;
    for i in ints {
        write!(w, " {i}")?;
    }
    for x in nums {
        write!(w, " {x}")?;
    }
    w.write_all(b"\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_parse_and_extension() {
        assert_eq!(Format::parse("AUTO"), Some(Format::Auto));
        assert_eq!(Format::parse("g2o"), Some(Format::G2o));
        assert_eq!(Format::parse("toro"), Some(Format::Toro));
        assert_eq!(Format::parse("csv"), None);
        assert_eq!(
            Format::from_extension(Path::new("a/b.G2O")),
            Some(Format::G2o)
        );
        assert_eq!(
            Format::from_extension(Path::new("w100.graph")),
            Some(Format::Toro)
        );
        assert_eq!(Format::from_extension(Path::new("w100.txt")), None);
    }

    #[test]
    fn detects_by_first_tag() {
        let f = Path::new("x");
        assert_eq!(
            detect_from_text("# c\n\nVERTEX2 0 0 0 0\n", f),
            Ok(Format::Toro)
        );
        assert_eq!(
            detect_from_text("EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n", f),
            Ok(Format::G2o)
        );
        let e = detect_from_text("\nFOO 1\n", f).unwrap_err();
        assert_eq!((e.line, e.field.as_str()), (2, "tag"));
        assert_eq!(
            detect_from_text("# only a comment\n", f).unwrap_err().line,
            0
        );
    }

    #[test]
    fn display_is_shortest_round_trip() {
        for x in [
            0.1,
            -0.0,
            1e-300,
            123456789.123,
            std::f64::consts::PI,
            -2.5e17,
        ] {
            let s = format!("{x}");
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{s}");
        }
    }

    #[test]
    fn write_ids_fall_back_on_collisions() {
        let mut p = Problem::default();
        p.initial.poses = vec![Pose2::identity(); 2];
        p.initial.landmarks = vec![Point2::default(); 1];
        p.pose_ids = vec![0, 1];
        p.landmark_ids = vec![1];
        assert_eq!(write_ids(&p), (vec![0, 1], vec![2]));
        p.landmark_ids = vec![7];
        assert_eq!(write_ids(&p), (vec![0, 1], vec![7]));
    }
}
