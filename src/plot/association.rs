//! The association figure: every sighting as a ray from the estimated pose it was taken from to where it
//! places its landmark, coloured by the landmark it was assigned to, a dot at its end and, when the end is
//! away from that landmark, a thin line on to it; the estimated path, the estimated landmarks (black
//! crosses) and, where known, the true ones (hollow circles). Rays show the association at any scale (the
//! ends of correct sightings lie within centimetres of their landmark, under its cross): each landmark is
//! the hub of a fan of its colour. A wrong assignment shows as a ray of one colour in another landmark's
//! fan, with a long line across to its own; a split as two crosses with their own colours on one hub.

use super::*;
use crate::geometry::{Point2, Pose2};

/// Okabe–Ito's eight colours (black left out: the landmarks' crosses are black), cycled over the landmarks.
const PALETTE: [RGBColor; 7] = [
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 158, 115),
    RGBColor(240, 228, 66),
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(204, 121, 167),
];
const SIDE_W: u32 = 250;

/// What the association figure shows.
#[derive(Debug, Clone, Copy)]
pub struct AssociationLayers<'a> {
    /// The figure's title line.
    pub title: &'a str,
    /// The estimated trajectory, in pose order (m, rad).
    pub poses: &'a [Pose2],
    /// The estimated landmarks; a sighting's landmark index points into this (m).
    pub landmarks: &'a [Point2],
    /// The true landmark positions, where known, drawn for comparison (m).
    pub truth_landmarks: Option<&'a [Point2]>,
    /// Each sighting: the position of the pose it was taken from, where it places its landmark, and the
    /// landmark it was given.
    pub sightings: &'a [(Point2, Point2, usize)],
}

/// Draw the association figure to `path` (`.png` or `.svg`).
pub fn association_figure(layers: &AssociationLayers, path: &Path) -> Result<(), PlotError> {
    render(&Fig { l: layers }, path)
}

struct Fig<'a, 'b> {
    l: &'b AssociationLayers<'a>,
}

fn finite(p: &Point2) -> Option<(f64, f64)> {
    (p.x.abs() <= 1e12 && p.y.abs() <= 1e12).then_some((p.x, p.y))
}

impl Fig<'_, '_> {
    /// Equal-aspect axis ranges around every finite point, padded by 4 %.
    fn ranges(&self, pw: u32, ph: u32) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
        let l = self.l;
        let pts = l
            .poses
            .iter()
            .map(|p| Point2::new(p.x, p.y))
            .chain(l.landmarks.iter().copied())
            .chain(l.truth_landmarks.unwrap_or(&[]).iter().copied())
            .chain(l.sightings.iter().map(|s| s.1));
        let mut b = [
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for (x, y) in pts.filter_map(|p| finite(&p)) {
            b = [b[0].min(x), b[1].max(x), b[2].min(y), b[3].max(y)];
        }
        if !b[0].is_finite() {
            b = [-1.0, 1.0, -1.0, 1.0];
        }
        let span = (b[1] - b[0]).max(b[3] - b[2]).max(2.0);
        let (cx, cy) = ((b[0] + b[1]) / 2.0, (b[2] + b[3]) / 2.0);
        let m = ((b[1] - b[0] + 0.08 * span) / pw.max(1) as f64)
            .max((b[3] - b[2] + 0.08 * span) / ph.max(1) as f64);
        let (hx, hy) = (m * pw as f64 / 2.0, m * ph as f64 / 2.0);
        (cx - hx..cx + hx, cy - hy..cy + hy)
    }

    /// The legend beside the plot, and how to read the rays.
    fn legend<DB: DrawingBackend>(&self, side: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let l = self.l;
        let mut entries = vec![
            (
                Swatch::Line(RGBColor(150, 150, 150).to_rgba(), 1),
                "estimated path".to_string(),
            ),
            (
                Swatch::Cross(BLACK.to_rgba()),
                format!("landmarks ({})", l.landmarks.len()),
            ),
        ];
        if let Some(t) = l.truth_landmarks {
            entries.push((
                Swatch::Hollow(BLACK.to_rgba()),
                format!("true ({})", t.len()),
            ));
        }
        entries.push((
            Swatch::Line(PALETTE[0].to_rgba(), 2),
            format!("sightings ({})", l.sightings.len()),
        ));
        let (sw, _) = side.dim_in_pixel();
        let bottom = vertical_legend(side, (8, 40), sw as i32 - 16, &entries)?;
        let note = font(NOTE_SIZE).color(&GREY_TEXT);
        for (k, line) in [
            "colour: the landmark",
            "a sighting was given;",
            "ray: from its pose to",
            "where it puts it (dot)",
        ]
        .iter()
        .enumerate()
        {
            side.draw_text(line, &note, (14, bottom + 14 + 22 * k as i32))?;
        }
        Ok(())
    }
}

impl Figure for Fig<'_, '_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let l = self.l;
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
        let (xr, yr) = self.ranges(pw, ph);
        let mut chart = builder.build_cartesian_2d(xr, yr)?;
        let fmt = |v: &f64| fmt_linear(*v);
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc("y [m]")
            .label_style(font(LABEL_SIZE))
            .axis_desc_style(font(DESC_SIZE))
            .x_label_formatter(&fmt)
            .y_label_formatter(&fmt)
            .bold_line_style(GRID_BOLD)
            .max_light_lines(0)
            .draw()?;
        let area = chart.plotting_area();
        let path: Vec<(f64, f64)> = l
            .poses
            .iter()
            .filter_map(|p| finite(&Point2::new(p.x, p.y)))
            .collect();
        area.draw(&PathElement::new(
            path,
            RGBColor(150, 150, 150).stroke_width(1),
        ))?;
        // Rays first, then the lines on to the landmark, then the dots; many sightings are drawn fainter.
        let alpha = (0.6 * (2000.0 / l.sightings.len().max(1) as f64).sqrt()).clamp(0.15, 0.8);
        for (from, at, j) in l.sightings {
            if let (Some(f), Some(a)) = (finite(from), finite(at)) {
                let c = PALETTE[j % PALETTE.len()];
                area.draw(&PathElement::new(
                    vec![f, a],
                    c.mix(alpha * 0.45).stroke_width(1),
                ))?;
            }
        }
        for (_, at, j) in l.sightings {
            let (Some(a), Some(m)) = (finite(at), l.landmarks.get(*j).and_then(finite)) else {
                continue;
            };
            let c = PALETTE[j % PALETTE.len()];
            area.draw(&PathElement::new(vec![a, m], c.mix(alpha).stroke_width(1)))?;
        }
        for (_, at, j) in l.sightings {
            if let Some(a) = finite(at) {
                let c = PALETTE[j % PALETTE.len()];
                area.draw(&Circle::new(a, 2, c.mix(alpha).filled()))?;
            }
        }
        for t in l.truth_landmarks.unwrap_or(&[]).iter().filter_map(finite) {
            area.draw(&Circle::new(t, 6, BLACK.stroke_width(1)))?;
        }
        for m in l.landmarks.iter().filter_map(finite) {
            // Thinner where there are many, so the sightings' colours stay visible.
            let w = if l.landmarks.len() > 100 { 1 } else { 2 };
            area.draw(&Cross::new(m, 5, BLACK.stroke_width(w)))?;
        }
        self.legend(&side)
    }
}
