//! The map: robot paths and landmarks in the world frame, metres on both axes at equal scale.
//!
//! Layers, bottom to top: sightings (faint segments robot → landmark), dead reckoning (dashed vermillion),
//! the factors a robust solve rejected (thin red segments between their ends), the estimated path (blue), the
//! true path (thin dark grey), true landmarks (hollow black circles), estimated
//! landmarks (green crosses), then the optional 95 % uncertainty ellipses (thin wine outlines). The legend
//! sits in a strip right of the plot, so it never covers data.

use super::*;
use crate::geometry::{Point2, Pose2};
use crate::solve::covariance::CHI2_2DOF_95;
use plotters::coord::types::RangedCoordf64;
use plotters::element::{Drawable, PointCollection};
use std::ops::Range;

/// What to draw on a map. Every layer but the estimate is optional; `..Default::default()` fills the rest.
#[derive(Debug, Clone, Copy, Default)]
pub struct MapLayers<'a> {
    /// The figure's title.
    pub title: &'a str,
    /// The true path, world frame (m).
    pub truth_poses: Option<&'a [Pose2]>,
    /// The true landmark positions, world frame (m).
    pub truth_landmarks: Option<&'a [Point2]>,
    /// The path integrated from odometry alone.
    pub dead_reckoning: Option<&'a [Pose2]>,
    /// The estimated path (always drawn).
    pub estimate_poses: &'a [Pose2],
    /// The estimated landmark positions (always drawn).
    pub estimate_landmarks: &'a [Point2],
    /// (robot position, sighted landmark position) segments, drawn faintly when given.
    pub sightings: Option<&'a [(Point2, Point2)]>,
    /// 95 % uncertainty ellipses (from the marginal covariances), drawn thin when given.
    pub ellipses: Option<&'a [Ellipse]>,
    /// The factors a robust solve rejected, as segments between their ends at the estimate (pose–pose for a
    /// loop closure, pose–landmark for a sighting): thin red lines under the estimate, counted in the legend.
    pub rejected: Option<&'a [(Point2, Point2)]>,
}

/// A 95 % uncertainty ellipse: the positions `p` with `(p − c)ᵀ Σ⁻¹ (p − c) ≤ 5.991` (the χ² quantile with 2
/// degrees of freedom), for a position `c` with covariance `Σ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipse {
    /// The estimated position `c`, world frame (m).
    pub centre: Point2,
    /// The position's 2×2 marginal covariance `Σ` (m²).
    pub covariance: [[f64; 2]; 2],
    /// Of a pose (else of a landmark): only counted apart in the legend.
    pub pose: bool,
}

impl Ellipse {
    /// The outline, `n` points: `c + √5.991 · L (cos t, sin t)` with `L Lᵀ = Σ` (Cholesky); `None` when `Σ`
    /// is not finite and positive definite.
    pub fn outline(&self, n: usize) -> Option<Vec<(f64, f64)>> {
        let [[a, b], [b2, c]] = self.covariance;
        let b = 0.5 * (b + b2);
        let l11 = a.sqrt();
        let l21 = b / l11;
        let l22 = (c - l21 * l21).sqrt();
        if !(l11 > 0.0 && l22 > 0.0 && l11.is_finite() && l21.is_finite() && l22.is_finite()) {
            return None;
        }
        let k = CHI2_2DOF_95.sqrt();
        let (cx, cy) = (self.centre.x, self.centre.y);
        Some(
            (0..=n)
                .map(|i| {
                    let t = std::f64::consts::TAU * i as f64 / n as f64;
                    let (u, v) = (t.cos(), t.sin());
                    (cx + k * l11 * u, cy + k * (l21 * u + l22 * v))
                })
                .collect(),
        )
    }
}

/// Draw the map to `path` (`.png` or `.svg`). Non-finite coordinates, and those beyond 1e12 m, are
/// left out; an empty map is drawn with a "no data" note.
pub fn map_figure(layers: &MapLayers, path: &Path) -> Result<(), PlotError> {
    render(&MapFigure { layers }, path)
}

/// At most this many sighting segments are drawn (an evenly spaced subset beyond), to keep large runs fast and
/// SVG files small; the legend says when a subset is shown.
const MAX_SIGHTINGS: usize = 20_000;
/// Width of the legend strip right of the plot.
const SIDE_W: u32 = 250;

const TRUTH_PATH: RGBColor = RGBColor(60, 60, 60);
const SIGHTING: RGBColor = RGBColor(110, 110, 140);
/// Wine, apart from every other layer's colour.
const ELLIPSE: RGBColor = RGBColor(170, 51, 119);
/// Rejected factors: a red apart from the vermillion of dead reckoning.
const REJECTED: RGBColor = RGBColor(220, 20, 60);
/// Points on each ellipse's outline.
const ELLIPSE_POINTS: usize = 72;

struct MapFigure<'a, 'b> {
    layers: &'b MapLayers<'a>,
}

/// Coordinates beyond this (m) are left out like non-finite ones: the axis arithmetic (span, padding, ticks)
/// must stay finite, and no map of a robot's world is that large.
pub const MAX_COORDINATE: f64 = 1e12;

fn drawable(x: f64, y: f64) -> Option<(f64, f64)> {
    (x.abs() <= MAX_COORDINATE && y.abs() <= MAX_COORDINATE).then_some((x, y))
}

fn xy(p: &Pose2) -> Option<(f64, f64)> {
    drawable(p.x, p.y)
}

fn pxy(p: &Point2) -> Option<(f64, f64)> {
    drawable(p.x, p.y)
}

/// Split a path into its runs of finite points (a non-finite pose breaks the line).
fn finite_runs(poses: &[Pose2]) -> Vec<Vec<(f64, f64)>> {
    let mut runs = vec![];
    let mut cur = vec![];
    for p in poses {
        match xy(p) {
            Some(q) => cur.push(q),
            None if !cur.is_empty() => runs.push(std::mem::take(&mut cur)),
            None => {}
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs
}

/// Bounding box `[xmin, xmax, ymin, ymax]` of every finite point in every layer; `None` when there is none.
fn bounds(l: &MapLayers) -> Option<[f64; 4]> {
    let mut b = [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    let mut add = |q: Option<(f64, f64)>| {
        if let Some((x, y)) = q {
            b = [b[0].min(x), b[1].max(x), b[2].min(y), b[3].max(y)];
        }
    };
    for poses in [l.truth_poses, l.dead_reckoning, Some(l.estimate_poses)]
        .into_iter()
        .flatten()
    {
        poses.iter().for_each(|p| add(xy(p)));
    }
    for pts in [l.truth_landmarks, Some(l.estimate_landmarks)]
        .into_iter()
        .flatten()
    {
        pts.iter().for_each(|p| add(pxy(p)));
    }
    for (a, c) in l.sightings.unwrap_or(&[]) {
        add(pxy(a));
        add(pxy(c));
    }
    b[0].is_finite().then_some(b)
}

/// Axis ranges that show `b` (padded by 4 %) with the same metres per pixel on both axes of a `pw`×`ph` px
/// plot: the tighter direction is widened about its centre.
fn equal_aspect(b: [f64; 4], pw: u32, ph: u32) -> (Range<f64>, Range<f64>) {
    let (cx, cy) = ((b[0] + b[1]) / 2.0, (b[2] + b[3]) / 2.0);
    let (mut dx, mut dy) = (b[1] - b[0], b[3] - b[2]);
    let span = dx.max(dy);
    if span < 1e-9 * (1.0 + cx.abs().max(cy.abs())) {
        // A single point: show 2 m around it.
        dx = 2.0;
        dy = 2.0;
    } else {
        dx += 0.08 * span;
        dy += 0.08 * span;
    }
    let (pw, ph) = (pw.max(1) as f64, ph.max(1) as f64);
    let m_per_px = (dx / pw).max(dy / ph);
    let (hx, hy) = (m_per_px * pw / 2.0, m_per_px * ph / 2.0);
    (cx - hx..cx + hx, cy - hy..cy + hy)
}

fn plural(n: usize, what: &str) -> String {
    if n == 1 {
        format!("1 {what}")
    } else {
        format!("{n} {what}s")
    }
}

type MapArea<DB> = DrawingArea<DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

fn dot<DB: DrawingBackend>(area: &MapArea<DB>, p: (f64, f64), color: RGBAColor) -> DrawResult<DB> {
    area.draw(&Circle::new(p, 3, color.filled()))
}

/// Draw a path's finite runs with `line`; a run of one point (which no line shows) becomes a dot.
fn draw_path<DB: DrawingBackend, E>(
    area: &MapArea<DB>,
    poses: &[Pose2],
    color: RGBAColor,
    line: impl Fn(Vec<(f64, f64)>) -> E,
) -> DrawResult<DB>
where
    E: Drawable<DB>,
    for<'b> &'b E: PointCollection<'b, (f64, f64)>,
{
    for run in finite_runs(poses) {
        if run.len() == 1 {
            dot(area, run[0], color)?;
        } else {
            area.draw(&line(run))?;
        }
    }
    Ok(())
}

impl Figure for MapFigure<'_, '_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let l = self.layers;
        let body = titled_body(root, l.title)?;
        let (bw, _) = body.dim_in_pixel();
        let (plot_area, side) = body.split_horizontally(bw.saturating_sub(SIDE_W));

        let mut builder = ChartBuilder::on(&plot_area);
        builder
            .margin(12)
            .margin_right(16)
            .x_label_area_size(60)
            .y_label_area_size(80);
        let (pw, ph) = plot_dims(&mut builder)?;
        let b = bounds(l);
        let (xr, yr) = equal_aspect(b.unwrap_or([-1.0, 1.0, -1.0, 1.0]), pw, ph);
        let mut chart = builder.build_cartesian_2d(xr.clone(), yr.clone())?;
        // Label counts proportional to the axis lengths, so both axes get the same tick step.
        let longest = pw.max(ph).max(1) as f64;
        let fmt = |v: &f64| fmt_linear(*v);
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc("y [m]")
            .label_style(font(LABEL_SIZE))
            .axis_desc_style(font(DESC_SIZE))
            .x_labels((10.0 * pw as f64 / longest).round().max(2.0) as usize)
            .y_labels((10.0 * ph as f64 / longest).round().max(2.0) as usize)
            .x_label_formatter(&fmt)
            .y_label_formatter(&fmt)
            .bold_line_style(GRID_BOLD)
            .max_light_lines(0)
            .draw()?;

        // (rank in the legend, swatch, text): the legend lists truth, then estimates, then sightings.
        let mut legend: Vec<(u8, Swatch, String)> = vec![];
        let area = chart.plotting_area();
        self.draw_paths(area, &mut legend)?;
        self.draw_landmarks(area, &mut legend)?;
        // Thin outlines over the markers: a landmark's ellipse is often smaller than its cross.
        self.draw_ellipses(area, (&xr, &yr), &mut legend)?;
        if b.is_none() {
            centred_note(&area.strip_coord_spec(), "no data")?;
        }
        self.draw_side(&side, legend)
    }
}

type Legend = Vec<(u8, Swatch, String)>;

impl MapFigure<'_, '_> {
    /// The rejected factors' segments, thin, with their count in the legend.
    fn draw_rejected<DB: DrawingBackend>(
        &self,
        area: &MapArea<DB>,
        legend: &mut Legend,
    ) -> DrawResult<DB> {
        let Some(r) = self.layers.rejected.filter(|r| !r.is_empty()) else {
            return Ok(());
        };
        let style = REJECTED.mix(0.7).stroke_width(1);
        for (a, c) in r {
            if let (Some(a), Some(c)) = (pxy(a), pxy(c)) {
                area.draw(&PathElement::new(vec![a, c], style))?;
            }
        }
        let label = format!("rejected ({})", r.len());
        legend.push((5, Swatch::Line(REJECTED.mix(0.7), 1), label));
        Ok(())
    }

    /// Sightings, dead reckoning, the rejected factors, the estimated and the true path, bottom to top.
    fn draw_paths<DB: DrawingBackend>(
        &self,
        area: &MapArea<DB>,
        legend: &mut Legend,
    ) -> DrawResult<DB> {
        let l = self.layers;
        if let Some(s) = l.sightings.filter(|s| !s.is_empty()) {
            let stride = s.len().div_ceil(MAX_SIGHTINGS);
            // Fainter as they get denser, so thousands of rays stay a haze rather than a solid fill.
            let drawn = s.len().div_ceil(stride) as f64;
            let style = SIGHTING
                .mix((0.25 * (1500.0 / drawn).sqrt()).clamp(0.05, 0.25))
                .stroke_width(1);
            for (a, c) in s.iter().step_by(stride) {
                if let (Some(a), Some(c)) = (pxy(a), pxy(c)) {
                    area.draw(&PathElement::new(vec![a, c], style))?;
                }
            }
            let label = if stride > 1 {
                format!("sightings (1 in {stride})")
            } else {
                "sightings".to_string()
            };
            legend.push((5, Swatch::Line(SIGHTING.mix(0.5), 1), label));
        }
        if let Some(d) = l.dead_reckoning.filter(|d| !d.is_empty()) {
            let style = VERMILLION.mix(0.75).stroke_width(2);
            draw_path(area, d, style.color, |run| {
                DashedPathElement::new(run, 8, 5, style)
            })?;
            legend.push((
                1,
                Swatch::Dashed(VERMILLION.mix(0.75), 2),
                "dead reckoning".into(),
            ));
        }
        self.draw_rejected(area, legend)?;
        if !l.estimate_poses.is_empty() {
            let style = BLUE_OI.stroke_width(2);
            draw_path(area, l.estimate_poses, BLUE_OI.to_rgba(), |run| {
                PathElement::new(run, style)
            })?;
            legend.push((
                2,
                Swatch::Line(BLUE_OI.to_rgba(), 2),
                "estimated path".into(),
            ));
        }
        // The thin true path on top of the thicker estimate, so both stay visible where they agree.
        if let Some(t) = l.truth_poses.filter(|t| !t.is_empty()) {
            let style = TRUTH_PATH.stroke_width(1);
            draw_path(area, t, TRUTH_PATH.to_rgba(), |run| {
                PathElement::new(run, style)
            })?;
            legend.push((0, Swatch::Line(TRUTH_PATH.to_rgba(), 1), "true path".into()));
        }
        Ok(())
    }

    /// The 95 % ellipses, thin, cut where they leave the plot (plotters does not clip).
    fn draw_ellipses<DB: DrawingBackend>(
        &self,
        area: &MapArea<DB>,
        (xr, yr): (&Range<f64>, &Range<f64>),
        legend: &mut Legend,
    ) -> DrawResult<DB> {
        let Some(ellipses) = self.layers.ellipses.filter(|e| !e.is_empty()) else {
            return Ok(());
        };
        let style = ELLIPSE.stroke_width(1);
        let inside = |&(x, y): &(f64, f64)| xr.contains(&x) && yr.contains(&y);
        for outline in ellipses.iter().filter_map(|e| e.outline(ELLIPSE_POINTS)) {
            for run in outline.split(|p| !inside(p)).filter(|r| r.len() > 1) {
                area.draw(&PathElement::new(run.to_vec(), style))?;
            }
        }
        legend.push((
            6,
            Swatch::Line(ELLIPSE.to_rgba(), 1),
            "95 % ellipses".into(),
        ));
        Ok(())
    }

    /// True landmarks (hollow circles) under the estimated ones (crosses).
    fn draw_landmarks<DB: DrawingBackend>(
        &self,
        area: &MapArea<DB>,
        legend: &mut Legend,
    ) -> DrawResult<DB> {
        let l = self.layers;
        // Smaller markers when there are many, so dense maps stay legible.
        let n_marks = l
            .truth_landmarks
            .map_or(0, <[_]>::len)
            .max(l.estimate_landmarks.len());
        let (r, w) = match n_marks {
            0..=200 => (5, 2),
            201..=1000 => (4, 1),
            _ => (3, 1),
        };
        if let Some(t) = l.truth_landmarks.filter(|t| !t.is_empty()) {
            let style = BLACK.stroke_width(1);
            for q in t.iter().filter_map(pxy) {
                area.draw(&Circle::new(q, r, style))?;
            }
            legend.push((3, Swatch::Hollow(BLACK.to_rgba()), "true landmarks".into()));
        }
        if !l.estimate_landmarks.is_empty() {
            let style = GREEN_OI.stroke_width(w);
            for q in l.estimate_landmarks.iter().filter_map(pxy) {
                area.draw(&Cross::new(q, r, style))?;
            }
            legend.push((
                4,
                Swatch::Cross(GREEN_OI.to_rgba()),
                "est. landmarks".into(),
            ));
        }

        Ok(())
    }

    /// The legend and the counts in the side strip.
    fn draw_side<DB: DrawingBackend>(
        &self,
        side: &DrawingArea<DB, Shift>,
        mut legend: Legend,
    ) -> DrawResult<DB> {
        let l = self.layers;
        if !legend.is_empty() {
            legend.sort_by_key(|e| e.0);
            let legend: Vec<(Swatch, String)> =
                legend.into_iter().map(|(_, s, t)| (s, t)).collect();
            let bottom = vertical_legend(side, (4, 12), SIDE_W as i32 - 16, &legend)?;
            // Counts under the legend: what a reader checks first on a large map.
            let mut lines = vec![plural(l.estimate_poses.len(), "pose")];
            let landmarks = plural(l.estimate_landmarks.len(), "landmark");
            lines.push(match l.truth_landmarks {
                Some(t) => format!("{landmarks} ({} true)", t.len()),
                None => landmarks,
            });
            if let Some(e) = l.ellipses.filter(|e| !e.is_empty()) {
                let poses = e.iter().filter(|e| e.pose).count();
                lines.push(format!(
                    "ellipses: {}, {}",
                    plural(e.len() - poses, "landmark"),
                    plural(poses, "pose")
                ));
            }
            lines.push("equal scale on x and y".to_string());
            let style = font(NOTE_SIZE).color(&GREY_TEXT);
            for (i, line) in lines.iter().enumerate() {
                side.draw_text(line, &style, (8, bottom + 14 + 24 * i as i32))?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::*;
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use std::f64::consts::TAU;

    /// A robot driving a circle of radius 10 m with landmarks around it: truth, a drifting dead-reckoning path,
    /// a noisy estimate.
    struct World {
        truth: Vec<Pose2>,
        dr: Vec<Pose2>,
        est: Vec<Pose2>,
        lm_true: Vec<Point2>,
        lm_est: Vec<Point2>,
        sightings: Vec<(Point2, Point2)>,
    }

    fn world(n: usize, n_lm: usize, seed: u64) -> World {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut noise = |s: f64| s * (rng.random::<f64>() - 0.5);
        let truth: Vec<Pose2> = (0..n)
            .map(|i| {
                let a = TAU * i as f64 / n as f64;
                Pose2::new(10.0 * a.cos(), 10.0 * a.sin(), a + TAU / 4.0)
            })
            .collect();
        let dr = truth
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let f = 1.0 + 0.15 * i as f64 / n as f64;
                Pose2::new(p.x * f + 0.3 * i as f64 / n as f64, p.y * f, p.theta)
            })
            .collect();
        let est = truth
            .iter()
            .map(|p| Pose2::new(p.x + noise(0.3), p.y + noise(0.3), p.theta))
            .collect();
        let lm_true: Vec<Point2> = (0..n_lm)
            .map(|j| {
                let a = TAU * j as f64 / n_lm as f64;
                let r = if j % 2 == 0 { 6.0 } else { 14.0 };
                Point2::new(r * a.cos(), r * a.sin())
            })
            .collect();
        let lm_est = lm_true
            .iter()
            .map(|p| Point2::new(p.x + noise(0.4), p.y + noise(0.4)))
            .collect();
        let mut sightings = vec![];
        for (i, p) in truth.iter().enumerate() {
            for l in &lm_true {
                if (i % 3 == 0) && p.translation().sub(l).norm() < 6.0 {
                    sightings.push((p.translation(), *l));
                }
            }
        }
        World {
            truth,
            dr,
            est,
            lm_true,
            lm_est,
            sightings,
        }
    }

    fn layers<'a>(w: &'a World, title: &'a str) -> MapLayers<'a> {
        MapLayers {
            title,
            truth_poses: Some(&w.truth),
            truth_landmarks: Some(&w.lm_true),
            dead_reckoning: Some(&w.dr),
            estimate_poses: &w.est,
            estimate_landmarks: &w.lm_est,
            sightings: Some(&w.sightings),
            ellipses: None,
            rejected: None,
        }
    }

    #[test]
    fn rejected_layer_draws_red_segments_with_a_count() {
        let dir = temp_dir("map-rejected");
        let w = world(200, 24, 4);
        // Ten false loop closures across the circle and two wrong sightings.
        let mut r: Vec<(Point2, Point2)> = (0..10)
            .map(|k| (w.est[k * 7].translation(), w.est[100 + k * 9].translation()))
            .collect();
        r.push((w.est[3].translation(), w.lm_est[12]));
        r.push((w.est[150].translation(), w.lm_est[1]));
        let with = MapLayers {
            rejected: Some(&r),
            ..layers(&w, "rejected")
        };
        let (a, b) = (dir.join("with.png"), dir.join("without.png"));
        map_figure(&with, &a).unwrap();
        map_figure(&layers(&w, "rejected"), &b).unwrap();
        assert_png(&a, 20_000);
        assert_ne!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        let svg = dir.join("with.svg");
        map_figure(&with, &svg).unwrap();
        assert_svg(&svg, &["rejected (12)"]);
        let text = std::fs::read_to_string(&svg).unwrap();
        // One segment per factor plus the legend's swatch; none without the layer.
        assert_eq!(text.matches("stroke=\"#DC143C\"").count(), 13);
        map_figure(&layers(&w, "rejected"), &svg).unwrap();
        let plain = std::fs::read_to_string(&svg).unwrap();
        assert!(!plain.contains("#DC143C") && !plain.contains("rejected ("));
        cleanup(&dir);
    }

    /// Ellipses for every landmark and every 10th pose: round ones around landmarks, long thin ones along
    /// the path (one of them reaching out of the plot, to be cut).
    fn ellipses_of(w: &World) -> Vec<Ellipse> {
        let mut out: Vec<Ellipse> = w
            .lm_est
            .iter()
            .map(|p| Ellipse {
                centre: *p,
                covariance: [[0.04, 0.01], [0.01, 0.09]],
                pose: false,
            })
            .collect();
        out.extend(w.est.iter().step_by(10).map(|p| Ellipse {
            centre: p.translation(),
            covariance: [[0.2, -0.15], [-0.15, 0.2]],
            pose: true,
        }));
        out[0].covariance = [[400.0, 0.0], [0.0, 1.0]];
        // Not positive definite: left out, not drawn as garbage.
        out.push(Ellipse {
            centre: Point2::new(0.0, 0.0),
            covariance: [[1.0, 2.0], [2.0, 1.0]],
            pose: false,
        });
        out
    }

    #[test]
    fn ellipses_layer_draws_thin_outlines_with_a_legend_entry() {
        let dir = temp_dir("map-ellipses");
        let w = world(200, 24, 3);
        let e = ellipses_of(&w);
        let with = MapLayers {
            ellipses: Some(&e),
            ..layers(&w, "ellipses")
        };
        let (a, b) = (dir.join("with.png"), dir.join("without.png"));
        map_figure(&with, &a).unwrap();
        map_figure(&layers(&w, "ellipses"), &b).unwrap();
        assert_png(&a, 20_000);
        assert_ne!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
        let svg = dir.join("with.svg");
        map_figure(&with, &svg).unwrap();
        assert_svg(&svg, &["95 % ellipses", "ellipses: 25 landmarks, 20 poses"]);
        let text = std::fs::read_to_string(&svg).unwrap();
        let strokes = text.matches("stroke=\"#AA3377\"").count();
        // 24 + 20 outlines, the wide one in two or more pieces, plus the legend's swatch; none for the
        // indefinite one.
        assert!((46..60).contains(&strokes), "{strokes}");
        cleanup(&dir);
    }

    #[test]
    fn ellipse_outline_is_the_95_percent_contour() {
        let e = Ellipse {
            centre: Point2::new(1.0, -2.0),
            covariance: [[4.0, 1.2], [1.2, 1.0]],
            pose: false,
        };
        let pts = e.outline(36).unwrap();
        assert_eq!(pts.len(), 37);
        assert!((pts[0].0 - pts[36].0).abs() < 1e-12 && (pts[0].1 - pts[36].1).abs() < 1e-12);
        let det = 4.0 * 1.0 - 1.2 * 1.2;
        for (x, y) in pts {
            let (dx, dy) = (x - 1.0, y + 2.0);
            // (d)ᵀ Σ⁻¹ d with Σ⁻¹ = [[1, −1.2], [−1.2, 4]] / det.
            let m = (dx * dx * 1.0 - 2.0 * 1.2 * dx * dy + 4.0 * dy * dy) / det;
            assert!((m - CHI2_2DOF_95).abs() < 1e-9, "{m}");
        }
        let flat = Ellipse {
            covariance: [[1.0, 1.0], [1.0, 1.0]],
            ..e
        };
        assert!(flat.outline(36).is_none());
        let nan = Ellipse {
            covariance: [[f64::NAN, 0.0], [0.0, 1.0]],
            ..e
        };
        assert!(nan.outline(36).is_none());
    }

    #[test]
    fn renders_png_and_svg() {
        let dir = temp_dir("map");
        let w = world(200, 24, 1);
        let title = "Circle world: map after 5 iterations";
        for ext in ["png", "svg"] {
            let path = dir.join(format!("map.{ext}"));
            map_figure(&layers(&w, title), &path).unwrap();
            if ext == "png" {
                assert_png(&path, 20_000);
            } else {
                assert_svg(
                    &path,
                    &[title, "x [m]", "y [m]", "estimated path", "dead reckoning"],
                );
            }
        }
        cleanup(&dir);
    }

    #[test]
    fn equal_aspect_gives_same_scale_on_both_axes() {
        // A wide box in a near-square plot: y is widened, metres per pixel match.
        let (xr, yr) = equal_aspect([0.0, 100.0, 0.0, 10.0], 600, 500);
        let sx = (xr.end - xr.start) / 600.0;
        let sy = (yr.end - yr.start) / 500.0;
        assert!((sx - sy).abs() < 1e-12 * sx, "{sx} {sy}");
        assert!(xr.start < 0.0 && xr.end > 100.0);
        assert!((yr.start + yr.end - 10.0).abs() < 1e-9, "centred");
        // A single point gets a 2 m window.
        let (xr, yr) = equal_aspect([5.0, 5.0, -3.0, -3.0], 400, 400);
        assert!((xr.end - xr.start - 2.0).abs() < 1e-12 && (yr.end - yr.start - 2.0).abs() < 1e-12);
    }

    #[test]
    fn plot_dims_match_builder_plotting_area() {
        // The probe must report what the real chart gets, or the aspect would be off.
        let dir = temp_dir("map-dims");
        let path = dir.join("probe.svg");
        let root = SVGBackend::new(&path, FIGURE_SIZE).into_drawing_area();
        let mut builder = ChartBuilder::on(&root);
        builder
            .margin(12)
            .margin_right(16)
            .x_label_area_size(60)
            .y_label_area_size(80);
        let dims = plot_dims(&mut builder).unwrap();
        let chart = builder.build_cartesian_2d(-5.0..5.0, -1.0..1.0).unwrap();
        assert_eq!(chart.plotting_area().dim_in_pixel(), dims);
        assert_eq!(dims, (1000 - 12 - 16 - 80, 800 - 24 - 60));
        drop(chart);
        drop(root);
        cleanup(&dir);
    }

    #[test]
    fn empty_and_degenerate_inputs_do_not_panic() {
        let dir = temp_dir("map-empty");
        let nan = [Pose2 {
            x: f64::NAN,
            y: 0.0,
            theta: 0.0,
        }];
        let one = [Pose2::new(3.0, 4.0, 0.0)];
        let cases: [MapLayers; 3] = [
            MapLayers {
                title: "empty",
                ..Default::default()
            },
            MapLayers {
                title: "only NaN",
                estimate_poses: &nan,
                ..Default::default()
            },
            MapLayers {
                title: "one pose",
                estimate_poses: &one,
                sightings: Some(&[]),
                ..Default::default()
            },
        ];
        for (i, l) in cases.iter().enumerate() {
            let path = dir.join(format!("m{i}.png"));
            map_figure(l, &path).unwrap();
            assert_png(&path, 5_000);
        }
        let err = map_figure(&cases[0], &dir.join("m.jpg")).unwrap_err();
        assert!(matches!(err, PlotError::UnsupportedFormat { .. }));
        let err = map_figure(&cases[0], &dir.join("no/such/dir/m.png")).unwrap_err();
        assert!(matches!(err, PlotError::Drawing { .. }), "{err}");
        cleanup(&dir);
    }

    #[test]
    fn finite_runs_break_at_nan() {
        let p = |x: f64| Pose2 {
            x,
            y: 0.0,
            theta: 0.0,
        };
        let runs = finite_runs(&[p(0.0), p(1.0), p(f64::NAN), p(f64::NAN), p(2.0)]);
        assert_eq!(runs, vec![vec![(0.0, 0.0), (1.0, 0.0)], vec![(2.0, 0.0)]]);
        assert!(finite_runs(&[]).is_empty());
    }

    #[test]
    fn large_map_renders_quickly() {
        // 7000 poses, 3000 landmarks, > 20 000 sightings (so the subset path runs too).
        let dir = temp_dir("map-large");
        let mut w = world(7000, 3000, 2);
        while w.sightings.len() <= MAX_SIGHTINGS {
            let extra = w.sightings.clone();
            w.sightings.extend(extra);
        }
        let path = dir.join("large.png");
        let t = std::time::Instant::now();
        map_figure(&layers(&w, "large"), &path).unwrap();
        let secs = t.elapsed().as_secs_f64();
        eprintln!("large map: {} sightings, {secs:.3} s", w.sightings.len());
        // A loose bound (debug build, shared machine): catches a pathological slowdown, not a regression of %.
        assert!(secs < 10.0, "{secs} s");
        assert_png(&path, 20_000);
        cleanup(&dir);
    }
}
