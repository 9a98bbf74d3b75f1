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
//! types) and the initial estimate comes from [`crate::init::initialize_missing`]. GTSAM files and the
//! data sets keep poses and landmarks in separate id spaces (landmark 5 and pose 5 are different variables).
//!
//! The data-set readers turn logs into a graph: a pose per odometry step or sighting time, relative-pose
//! factors from the odometry, sightings as factors, ground truth attached by time. Their noise models are
//! documented per reader and can be overridden with [`ReadOptions`].

pub mod anchor;
pub mod freiburg;
pub mod g2o;
pub mod gtsam;
pub mod noise_format;
pub mod plaza;
pub mod toro;
pub mod trajectory;
pub mod utias;

mod builder;
mod dataset;
mod record;
mod write;

pub(crate) use builder::*;
pub(crate) use dataset::*;
pub(crate) use record::*;
pub(crate) use write::*;

use std::collections::HashMap;
use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::factors::noise::LabNoise;
use crate::factors::noise::NoiseError;
use crate::factors::{Factor, Information};
use crate::geometry::{Point2, Pose2};
use crate::graph::{GroundTruth, Problem, Values};

/// What went wrong, and where.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadError {
    /// The file the error is in.
    pub file: PathBuf,
    /// 1-based line number, 0 when the error is about the file as a whole.
    pub line: usize,
    /// The field at fault (e.g. `"x"`, `"information[3]"`, `"tag"`), empty when not one field.
    pub field: String,
    /// What is wrong with it, in words.
    pub message: String,
}

impl ReadError {
    /// An error at `line` of `file`, about `field` (empty: not one field).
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
    /// g2o's text format, 2D types, with the lab's `GRAPHSLAM_*` tags.
    G2o,
    /// TORO's `VERTEX2` / `EDGE2` graph files.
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
    /// The name [`Format::parse`] reads (`graph` is read too, as TORO).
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
    /// The name `parse` reads: `none`, `shared` or `per-beacon`.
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
    /// How the six noise numbers of `EDGE2` (TORO, GTSAM) and `ODOMETRY` lines are laid out
    /// ([`noise_format`]); `None`: each reader's own (TORO information, GTSAM covariance).
    pub noise_format: Option<noise_format::NoiseFormat>,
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
        noise_format: None,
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
    /// The skipped tag, as the file spells it.
    pub tag: String,
    /// How many lines had it.
    pub count: usize,
    /// The first line with this tag (1-based).
    pub first_line: usize,
}

/// What a reader did besides building the problem, for the caller to report.
#[derive(Debug, Clone, Default, PartialEq)]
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
    /// The lab's noise from a `GRAPHSLAM_LAB_NOISE` line, when the file has one.
    pub lab_noise: Option<LabNoise>,
    /// Sightings without a landmark id (`GRAPHSLAM_SIGHTING`, `BR_ANON`, …), for data association.
    pub sightings: crate::sighting::Sightings,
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

/// Bytes of lines every reader of this process has read so far (a line break counts one byte): a progress
/// display samples it before and during a read and compares the growth with the file's size.
pub fn bytes_read() -> u64 {
    BYTES_READ.load(std::sync::atomic::Ordering::Relaxed)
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
    let (format, replay) = match format {
        Format::Auto => detect(path)?,
        f => (f, None),
    };
    match (format, replay) {
        (Format::Plaza, _) => plaza::read_with_report(path, opts),
        (Format::Utias, _) => utias::read_with_report(path, opts),
        (Format::Freiburg, _) => freiburg::read_with_report(path, opts),
        (f, Some(r)) => {
            let reader = std::io::Read::chain(std::io::Cursor::new(r.head.into_bytes()), r.rest);
            parse_graph(
                f,
                &mut Lines::new(std::io::BufReader::new(reader), path),
                path,
                opts,
            )
        }
        (f, None) => parse_graph(f, &mut Lines::new(open(path)?, path), path, opts),
    }
}

/// A line-based graph format from streamed lines.
fn parse_graph<R: std::io::BufRead>(
    format: Format,
    lines: &mut Lines<R>,
    path: &Path,
    opts: &ReadOptions,
) -> Result<(Problem, ReadReport), ReadError> {
    match format {
        Format::Toro => toro::parse(lines, path, opts),
        Format::Gtsam => gtsam::parse(lines, path, opts),
        _ => g2o::parse(lines, path, opts),
    }
}

/// What detection read from a stream (a pipe cannot be read twice): its lines, and the reader after them.
struct Replay {
    head: String,
    rest: std::io::BufReader<std::fs::File>,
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

/// [`detect_format`], also returning what it read when `path` is a stream rather than a file.
fn detect(path: &Path) -> Result<(Format, Option<Replay>), ReadError> {
    if path.is_dir() {
        return detect_folder(path).map(|f| (f, None));
    }
    if let Some(f) = detect_by_name(path) {
        return Ok((f, None));
    }
    if Format::from_extension(path) == Some(Format::G2o) {
        return Ok((Format::G2o, None));
    }
    let toro_ext = Format::from_extension(path) == Some(Format::Toro);
    let mut lines = Lines::new(open(path)?, path);
    let mut head = (!path.is_file()).then(String::new);
    let scan = scan(&mut lines, toro_ext, head.as_mut())?;
    let f = decide(scan, toro_ext, path)?;
    let replay = head.map(|head| Replay {
        head,
        rest: lines.into_inner(),
    });
    Ok((f, replay))
}

/// What [`scan`] found: the first tag (its line, the tag, its number of fields) and whether a `BR` line was
/// seen.
type Scan = (Option<(usize, String, usize)>, bool);

/// The first tag and whether a `BR` line was seen. Reads only as far
/// as needed: to the first tag, or on through the file while TORO and GTSAM are both possible. `keep` collects
/// the lines read.
fn scan<R: std::io::BufRead>(
    lines: &mut Lines<R>,
    toro_ext: bool,
    mut keep: Option<&mut String>,
) -> Result<Scan, ReadError> {
    let (mut first, mut br) = (None, false);
    while let Some((n, line)) = lines.next_line()? {
        if let Some(k) = keep.as_deref_mut() {
            k.push_str(line);
            k.push('\n');
        }
        let Some(tag) = first_token(line) else {
            continue;
        };
        br |= tag == "BR";
        let f =
            first.get_or_insert_with(|| (n, tag.to_string(), line.split_whitespace().count() - 1));
        if br || !(toro_ext || toro::is_known_tag(&f.1)) {
            break;
        }
    }
    Ok((first, br))
}

/// The format from what [`scan`] found.
fn decide((first, br): Scan, toro_ext: bool, file: &Path) -> Result<Format, ReadError> {
    if toro_ext {
        return Ok(if br { Format::Gtsam } else { Format::Toro });
    }
    let Some((n, tag, fields)) = first else {
        return Err(ReadError::new(
            file,
            0,
            "",
            "file is empty: no vertices and no edges",
        ));
    };
    if g2o::is_known_tag(&tag) {
        return Ok(Format::G2o);
    }
    if toro::is_known_tag(&tag) {
        return Ok(if br { Format::Gtsam } else { Format::Toro });
    }
    // GTSAM's ODOMETRY has 11 fields, the Freiburg course's 3.
    match tag.as_str() {
        "ODOMETRY" if fields == 3 => Ok(Format::Freiburg),
        "SENSOR" => Ok(Format::Freiburg),
        "ODOMETRY" | "LANDMARK" | "BR" => Ok(Format::Gtsam),
        _ => Err(ReadError::new(
            file,
            n,
            "tag",
            format!(
                "cannot tell the format from the first tag '{}' (not a g2o, TORO, GTSAM or Freiburg tag); \
                 name it with --format ({})",
                clip(&tag),
                Format::NAMES[1..].join(", ")
            ),
        )),
    }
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

#[cfg(test)]
fn detect_from_text(text: &str, file: &Path) -> Result<Format, ReadError> {
    let found = scan(&mut Lines::new(text.as_bytes(), file), false, None)?;
    decide(found, false, file)
}

/// Write `problem` with `values` as the vertex estimates: TORO for a `.graph` extension, else g2o. The file is
/// replaced atomically ([`crate::output::write_file`]): on any error the old one stays as it was.
pub fn write_path(path: &Path, problem: &Problem, values: &Values) -> Result<(), std::io::Error> {
    write_path_with_noise(path, problem, values, None)
}

/// [`write_path`], with the lab's noise line in a g2o file (TORO has no place for it).
pub fn write_path_with_noise(
    path: &Path,
    problem: &Problem,
    values: &Values,
    lab_noise: Option<&LabNoise>,
) -> Result<(), std::io::Error> {
    crate::output::write_file(path, |w| match Format::from_extension(path) {
        Some(Format::Toro) => toro::write(w, problem, values),
        _ => g2o::write_with_noise(w, problem, values, lab_noise),
    })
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
            assert_eq!(
                s.parse::<f64>().ok().map(f64::to_bits),
                Some(x.to_bits()),
                "{s}"
            );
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
