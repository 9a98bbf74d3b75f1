//! Figures: the map ([`map_figure`]), the error trend over iterations ([`error_trend_figure`]) and the block
//! pattern of the information matrix Ω ([`omega_figure`]); [`run_figures`] draws all three for a solved
//! problem.
//!
//! The format follows the file extension: `.png` (bitmap, 1000×800 px) or `.svg` (vector; text is kept as
//! `<text>` in font-family `sans-serif`, so the viewer's sans font draws it).
//!
//! Text: plotters' default text path links fontconfig and freetype at build time. We use its pure-Rust
//! `ab_glyph` path instead, with Noto Sans (SIL Open Font License 1.1) embedded from the `notosans` crate, so
//! `cargo install` needs no system library and a PNG looks the same on every machine. The font is registered
//! with plotters once, on first use, as family `sans-serif` (regular and bold); plotters measures SVG text with
//! it. PNG text itself (and wide lines) is drawn by the small backend wrapper in `raster.rs`, which works around
//! two plotters 0.3.7 rendering faults.
//!
//! Inputs are drawn as given; non-finite coordinates or values are left out (a path is broken there), and values
//! ≤ 0 on a log axis are drawn at the axis floor with a note. Empty inputs give a figure with a note, not an
//! error.

mod association;
mod graph;
mod map;
mod omega;
mod raster;
mod run;
mod trend;

pub use association::{AssociationLayers, association_figure};
pub use graph::{
    GraphDrawing, GraphEdge, GraphNode, NodeKind, Representation, graph_drawing, graph_figure,
    write_dot,
};
pub use map::{Ellipse, MapLayers, map_figure};
pub use omega::{
    DEFAULT_LOOP_GAP, OmegaBlock, OmegaPicture, OmegaSequence, TimeOrder, first_loop_closure,
    omega_figure, omega_fill_figure, omega_sequence,
};
pub use run::{ellipses, run_figures};
pub use trend::{TrendSeries, error_trend_figure};

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Why a figure could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The output's extension is neither `.png` nor `.svg`.
    #[error("{path}: unsupported figure format (use a .png or .svg file name)")]
    UnsupportedFormat {
        /// The refused output path.
        path: PathBuf,
    },
    /// The embedded font failed to load, with the loader's message.
    #[error("embedded font could not be loaded: {0}")]
    Font(String),
    /// The drawing backend failed.
    #[error("{path}: {message}")]
    Drawing {
        /// The figure being drawn.
        path: PathBuf,
        /// The backend's message.
        message: String,
    },
    /// The data to draw do not fit together (a block outside the matrix, a pose window outside the problem).
    #[error("invalid figure input: {0}")]
    InvalidInput(String),
    /// Writing the file failed.
    #[error("cannot write figure: {0}")]
    Io(#[from] std::io::Error),
}

/// Size of every figure in pixels (PNG) or user units (SVG).
pub const FIGURE_SIZE: (u32, u32) = (1000, 800);

/// Output format, from the file extension (case-insensitive).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// A bitmap of [`FIGURE_SIZE`] pixels.
    Png,
    /// A vector figure of [`FIGURE_SIZE`] user units.
    Svg,
}

impl Format {
    /// By extension: `.png` or `.svg` (any case); other names are [`PlotError::UnsupportedFormat`].
    pub fn from_path(path: &Path) -> Result<Format, PlotError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("png") => Ok(Format::Png),
            Some("svg") => Ok(Format::Svg),
            _ => Err(PlotError::UnsupportedFormat {
                path: path.to_path_buf(),
            }),
        }
    }
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// A figure that can draw itself on any plotters backend (so PNG and SVG share one drawing routine).
trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

/// Register Noto Sans with plotters' ab_glyph text path, once per process.
fn ensure_fonts() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FAMILY, FontStyle::Normal, notosans::REGULAR_TTF)
                .map_err(|_| "Noto Sans Regular".to_string())?;
            plotters::style::register_font(FAMILY, FontStyle::Bold, notosans::BOLD_TTF)
                .map_err(|_| "Noto Sans Bold".to_string())?;
            if raster::faces_ok() {
                Ok(())
            } else {
                Err("Noto Sans (ab_glyph)".to_string())
            }
        })
        .clone()
        .map_err(PlotError::Font)
}

/// Draw `fig` to `path`, atomically: drawn to a temporary file beside it and renamed over it when complete.
fn render(fig: &impl Figure, path: &Path) -> Result<(), PlotError> {
    let format = Format::from_path(path)?;
    ensure_fonts()?;
    crate::output::write_via(path, |tmp| render_to(fig, format, tmp)).map_err(|e| match e {
        PlotError::Drawing { message, .. } => PlotError::Drawing {
            path: path.to_path_buf(),
            message,
        },
        e => e,
    })
}

fn render_to(fig: &impl Figure, format: Format, path: &Path) -> Result<(), PlotError> {
    let err = |e: &dyn std::fmt::Display| PlotError::Drawing {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    match format {
        Format::Png => {
            let backend = raster::Raster {
                inner: BitMapBackend::new(path, FIGURE_SIZE),
            };
            let root = backend.into_drawing_area();
            fig.draw(&root).map_err(|e| err(&e))?;
            root.present().map_err(|e| err(&e))
        }
        Format::Svg => {
            let root = SVGBackend::new(path, FIGURE_SIZE).into_drawing_area();
            fig.draw(&root).map_err(|e| err(&e))?;
            root.present().map_err(|e| err(&e))
        }
    }
}

// ---------------------------------------------------------------------------------------------------------
// Shared style: fonts, colours (Okabe–Ito, distinguishable with the common colour-vision deficiencies).

const FAMILY: &str = "sans-serif";
const TITLE_SIZE: u32 = 28;
const CAPTION_SIZE: u32 = 22;
const DESC_SIZE: u32 = 21;
const LABEL_SIZE: u32 = 18;
const LEGEND_SIZE: u32 = 18;
const NOTE_SIZE: u32 = 17;
/// Height of the title strip at the top of every figure.
const TITLE_STRIP: u32 = 56;

const BLUE_OI: RGBColor = RGBColor(0, 114, 178);
const VERMILLION: RGBColor = RGBColor(213, 94, 0);
const GREEN_OI: RGBColor = RGBColor(0, 158, 115);
const ORANGE_OI: RGBColor = RGBColor(230, 159, 0);
const PURPLE_OI: RGBColor = RGBColor(204, 121, 167);
const GREY_TEXT: RGBColor = RGBColor(90, 90, 90);
const GRID_BOLD: RGBColor = RGBColor(215, 215, 215);
const GRID_LIGHT: RGBColor = RGBColor(238, 238, 238);

fn font(size: u32) -> TextStyle<'static> {
    TextStyle::from((FAMILY, size).into_font())
}

fn bold_font(size: u32) -> TextStyle<'static> {
    TextStyle::from((FAMILY, size, FontStyle::Bold).into_font())
}

/// Fill the figure white and draw the title centred in the top strip; returns the area below it.
fn titled_body<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<DrawingArea<DB, Shift>, DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let (top, body) = root.split_vertically(TITLE_STRIP);
    let (w, h) = top.dim_in_pixel();
    let style = bold_font(TITLE_SIZE).pos(Pos::new(HPos::Center, VPos::Center));
    top.draw_text(title, &style, (w as i32 / 2, h as i32 / 2 + 2))?;
    Ok(body)
}

/// A note in the middle of an area (e.g. "no data").
fn centred_note<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, text: &str) -> DrawResult<DB> {
    let (w, h) = area.dim_in_pixel();
    let style = font(CAPTION_SIZE)
        .color(&GREY_TEXT)
        .pos(Pos::new(HPos::Center, VPos::Center));
    area.draw_text(text, &style, (w as i32 / 2, h as i32 / 2))
}

/// Pixel size of the plotting area a `ChartBuilder` configuration gives, found by building it on a dummy range.
/// Building without a caption draws nothing, so this is free of side effects; it lets the map pick an
/// equal-aspect range for the exact pixel size plotters will use.
fn plot_dims<DB: DrawingBackend>(
    builder: &mut ChartBuilder<'_, '_, DB>,
) -> Result<(u32, u32), DrawingAreaErrorKind<DB::ErrorType>> {
    let probe = builder.build_cartesian_2d(0f64..1f64, 0f64..1f64)?;
    Ok(probe.plotting_area().dim_in_pixel())
}

/// Linear tick label: at most three decimals, trailing zeros dropped ("20", "2.5", "0.125"), no "-0".
fn fmt_linear(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

// ---------------------------------------------------------------------------------------------------------
// Log axes.

/// A log-axis range spanning whole decades `[lo, hi]`, chosen from the positive finite values of the data.
/// Values ≤ 0 (or more than 12 decades below the maximum) cannot be shown on a log axis: they are drawn at `lo`
/// and `clamped` says that happened.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LogAxis {
    lo: f64,
    hi: f64,
    clamped: bool,
}

impl LogAxis {
    fn from_values<'a>(series: impl IntoIterator<Item = &'a [f64]>) -> LogAxis {
        let (mut min_pos, mut max, mut clamped) = (f64::INFINITY, f64::NEG_INFINITY, false);
        for &v in series.into_iter().flatten() {
            if !v.is_finite() {
                continue;
            }
            if v <= 0.0 {
                clamped = true;
            } else {
                min_pos = min_pos.min(v);
                max = max.max(v);
            }
        }
        if !max.is_finite() {
            return LogAxis {
                lo: 0.1,
                hi: 1.0,
                clamped,
            };
        }
        let floor = max * 1e-12;
        if min_pos < floor {
            min_pos = floor;
            clamped = true;
        }
        // 5 % head-room so a curve never sits exactly on the frame.
        let lo = 10f64.powf((min_pos / 1.05).log10().floor());
        let mut hi = 10f64.powf((max * 1.05).log10().ceil());
        if hi <= lo {
            hi = lo * 10.0;
        }
        LogAxis { lo, hi, clamped }
    }

    /// The value as drawn: clamped up to the floor; `None` for non-finite values (a gap).
    fn place(&self, v: f64) -> Option<f64> {
        if v.is_nan() || v == f64::INFINITY {
            None
        } else {
            Some(v.max(self.lo))
        }
    }

    fn decades(&self) -> u32 {
        (self.hi / self.lo).log10().round().max(1.0) as u32
    }

    /// Label count to ask plotters for. Its log key points are the decades plus, when the hint is large enough,
    /// the in-between multiples 2…9; we want those (labelled at 1-2-5) only on short axes. See
    /// `plotters::coord::ranged1d::combinators::logarithmic::LogCoord::key_points`.
    fn label_hint(&self) -> usize {
        let d = self.decades() as usize;
        if d <= 2 { 20 } else { d.min(10) }
    }

    /// Light grid lines between labelled ticks: on short axes the 2…9 multiples are ticks already.
    fn light_lines(&self) -> usize {
        if self.decades() <= 2 { 0 } else { 8 }
    }

    /// The coordinate, a hair wider than `[lo, hi]` so plotters' float key points include both end decades.
    fn range(&self) -> LogCoord<f64> {
        (self.lo * (1.0 - 1e-9)..self.hi * (1.0 + 1e-9))
            .log_scale()
            .into()
    }
}

/// Log tick label: decades and their 2× and 5× multiples are labelled, other light ticks get no text.
/// Plain decimals from 0.01 to 1000, `2e-5` style outside.
fn fmt_log(v: f64) -> String {
    if !(v.is_finite() && v > 0.0) {
        return String::new();
    }
    let k = (v.log10() + 1e-9).floor() as i32;
    let m = v / 10f64.powi(k);
    let mr = m.round();
    if (m - mr).abs() > 1e-6 || !(mr == 1.0 || mr == 2.0 || mr == 5.0) {
        return String::new();
    }
    if (-2..=3).contains(&k) {
        let decimals = (-k).max(0) as usize;
        format!("{:.*}", decimals, mr * 10f64.powi(k))
    } else if mr == 1.0 {
        format!("1e{k}")
    } else {
        format!("{mr}e{k}")
    }
}

// ---------------------------------------------------------------------------------------------------------
// Legends, drawn in pixel coordinates outside the data.

/// What a legend entry shows before its text.
#[derive(Debug, Clone, Copy)]
enum Swatch {
    Line(RGBAColor, u32),
    Dashed(RGBAColor, u32),
    /// A line with a marker in the middle (trend series).
    LineCircle(RGBAColor),
    LineSquare(RGBAColor),
    Hollow(RGBAColor),
    Cross(RGBAColor),
    Square(RGBAColor),
}

const SWATCH_W: i32 = 34;

fn draw_swatch<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    swatch: Swatch,
    (x, y): (i32, i32),
) -> DrawResult<DB> {
    let mid = (x + SWATCH_W / 2, y);
    let line =
        |c: RGBAColor, w: u32| PathElement::new(vec![(x, y), (x + SWATCH_W, y)], c.stroke_width(w));
    match swatch {
        Swatch::Line(c, w) => area.draw(&line(c, w)),
        Swatch::Dashed(c, w) => area.draw(&DashedPathElement::new(
            vec![(x, y), (x + SWATCH_W, y)],
            7,
            4,
            c.stroke_width(w),
        )),
        Swatch::LineCircle(c) => {
            area.draw(&line(c, 2))?;
            area.draw(&Circle::new(mid, 4, c.filled()))
        }
        Swatch::LineSquare(c) => {
            area.draw(&DashedPathElement::new(
                vec![(x, y), (x + SWATCH_W, y)],
                7,
                4,
                c.stroke_width(2),
            ))?;
            area.draw(&Rectangle::new(
                [(mid.0 - 4, y - 4), (mid.0 + 4, y + 4)],
                c.filled(),
            ))
        }
        Swatch::Hollow(c) => area.draw(&Circle::new(mid, 5, c.stroke_width(1))),
        Swatch::Cross(c) => area.draw(&Cross::new(mid, 5, c.stroke_width(2))),
        Swatch::Square(c) => area.draw(&Rectangle::new(
            [(mid.0 - 6, y - 6), (mid.0 + 6, y + 6)],
            c.filled(),
        )),
    }
}

/// A vertical legend in a box whose top-left corner is `origin`; returns the box's bottom edge.
fn vertical_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    origin: (i32, i32),
    width: i32,
    entries: &[(Swatch, String)],
) -> Result<i32, DrawingAreaErrorKind<DB::ErrorType>> {
    const ROW: i32 = 30;
    let (x0, y0) = origin;
    let bottom = y0 + 10 + ROW * entries.len() as i32;
    area.draw(&Rectangle::new(
        [(x0, y0), (x0 + width, bottom)],
        WHITE.mix(0.85).filled(),
    ))?;
    area.draw(&Rectangle::new(
        [(x0, y0), (x0 + width, bottom)],
        RGBColor(170, 170, 170).stroke_width(1),
    ))?;
    let text = font(LEGEND_SIZE).pos(Pos::new(HPos::Left, VPos::Center));
    for (i, (swatch, label)) in entries.iter().enumerate() {
        let y = y0 + 5 + ROW / 2 + ROW * i as i32;
        draw_swatch(area, *swatch, (x0 + 10, y))?;
        area.draw_text(label, &text, (x0 + 10 + SWATCH_W + 10, y))?;
    }
    Ok(bottom)
}

/// A one-row legend starting at `origin` (left end, vertical centre).
fn horizontal_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    origin: (i32, i32),
    entries: &[(Swatch, String)],
) -> DrawResult<DB> {
    let text = font(LEGEND_SIZE).pos(Pos::new(HPos::Left, VPos::Center));
    let (mut x, y) = origin;
    for (swatch, label) in entries {
        draw_swatch(area, *swatch, (x, y))?;
        x += SWATCH_W + 8;
        area.draw_text(label, &text, (x, y))?;
        let (w, _) = area.estimate_text_size(label, &text)?;
        x += w as i32 + 28;
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod test_util {
    use std::path::PathBuf;

    /// Where tests write figures: a fresh directory under the system temp dir, or, when env
    /// `GRAPHSLAM_PLOT_DIR` is set, a sub-directory there that is kept (to look at the figures).
    pub fn temp_dir(name: &str) -> PathBuf {
        let dir = match std::env::var_os("GRAPHSLAM_PLOT_DIR") {
            Some(base) => PathBuf::from(base).join(name),
            None => {
                std::env::temp_dir().join(format!("graphslam-plot-{}-{name}", std::process::id()))
            }
        };
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        dir
    }

    /// Remove a test's directory unless `GRAPHSLAM_PLOT_DIR` asks to keep it.
    pub fn cleanup(dir: &std::path::Path) {
        if std::env::var_os("GRAPHSLAM_PLOT_DIR").is_none() {
            let _ = std::fs::remove_dir_all(dir);
        }
    }

    /// The file is a PNG of at least `min_bytes` with the figure's pixel size in its header.
    pub fn assert_png(path: &std::path::Path, min_bytes: usize) {
        let bytes = std::fs::read(path).expect("read png");
        assert!(
            bytes.len() >= min_bytes,
            "{}: only {} bytes",
            path.display(),
            bytes.len()
        );
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
        // IHDR: width and height, big-endian, at bytes 16..24.
        let w = u32::from_be_bytes([bytes[16], bytes[17], bytes[18], bytes[19]]);
        let h = u32::from_be_bytes([bytes[20], bytes[21], bytes[22], bytes[23]]);
        assert_eq!((w, h), super::FIGURE_SIZE);
    }

    /// The file is an SVG that contains each of `needles` (e.g. the title).
    pub fn assert_svg(path: &std::path::Path, needles: &[&str]) {
        let text = std::fs::read_to_string(path).expect("read svg");
        assert!(text.contains("<svg"), "{}: not an SVG", path.display());
        for n in needles {
            assert!(text.contains(n), "{}: missing {n:?}", path.display());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn format_follows_extension() {
        assert_eq!(
            Format::from_path(Path::new("a/b.png")).unwrap(),
            Format::Png
        );
        assert_eq!(Format::from_path(Path::new("B.SVG")).unwrap(), Format::Svg);
        assert!(matches!(
            Format::from_path(Path::new("x.pdf")),
            Err(PlotError::UnsupportedFormat { .. })
        ));
        assert!(matches!(
            Format::from_path(Path::new("noext")),
            Err(PlotError::UnsupportedFormat { .. })
        ));
    }

    #[test]
    fn embedded_font_has_every_glyph_we_draw() {
        use ab_glyph::{Font, FontRef};
        ensure_fonts().unwrap();
        for bytes in [notosans::REGULAR_TTF, notosans::BOLD_TTF] {
            let f = FontRef::try_from_slice(bytes).unwrap();
            for c in "χ²|Ωθ×–·≤ abcxyz[m] [rad] 0123456789.-e()".chars() {
                assert_ne!(f.glyph_id(c).0, 0, "glyph for {c:?} missing");
            }
        }
    }

    #[test]
    fn log_axis_spans_whole_decades_and_clamps() {
        let a = LogAxis::from_values([&[3.0, 250.0, 1200.0][..]]);
        assert_eq!((a.lo, a.hi, a.clamped), (1.0, 1e4, false));
        assert_eq!(a.decades(), 4);
        // Zeros and negatives clamp to the floor; NaN is a gap.
        let b = LogAxis::from_values([&[0.0, -1.0, 0.5, f64::NAN][..], &[2.0][..]]);
        assert!(b.clamped);
        assert_eq!((b.lo, b.hi), (0.1, 10.0));
        assert_eq!(b.place(0.0), Some(0.1));
        assert_eq!(b.place(f64::NAN), None);
        assert_eq!(b.place(3.0), Some(3.0));
        // Nothing positive: a default decade, no panic.
        let c = LogAxis::from_values([&[0.0, 0.0][..]]);
        assert_eq!((c.lo, c.hi, c.clamped), (0.1, 1.0, true));
        let d = LogAxis::from_values(std::iter::empty());
        assert!(!d.clamped && d.lo < d.hi);
        // A constant series still gets a decade; a value 1e-30 below the maximum is clamped to 12 decades.
        let e = LogAxis::from_values([&[5.0, 5.0][..]]);
        assert_eq!((e.lo, e.hi), (1.0, 10.0));
        let f = LogAxis::from_values([&[1.0, 1e-30][..]]);
        assert!(f.clamped && (f.lo - 1e-13).abs() < 1e-25, "{f:?}");
    }

    #[test]
    fn tick_labels() {
        assert_eq!(fmt_log(1000.0), "1000");
        assert_eq!(fmt_log(0.01), "0.01");
        assert_eq!(fmt_log(0.05), "0.05");
        assert_eq!(fmt_log(1e-5), "1e-5");
        assert_eq!(fmt_log(2e6), "2e6");
        assert_eq!(fmt_log(3e6), "");
        assert_eq!(fmt_log(0.0), "");
        assert_eq!(fmt_linear(20.0), "20");
        assert_eq!(fmt_linear(-0.0001), "0");
        assert_eq!(fmt_linear(2.5), "2.5");
    }
}
