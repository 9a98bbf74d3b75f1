//! The error trend: χ² per iteration (top panel) and, when ground truth is known, the mean position error (m)
//! and mean |heading error| (rad) per iteration (bottom panel, one log axis each: left and right). Iteration 0
//! is the initial estimate; all y axes are logarithmic and span whole decades.

use super::*;
use plotters::coord::types::RangedCoordi32;

/// Per-iteration series for [`error_trend_figure`]; index 0 is the initial estimate.
#[derive(Debug, Clone, Copy, Default)]
pub struct TrendSeries<'a> {
    /// The figure's title.
    pub title: &'a str,
    /// χ² per iteration, index 0 = initial.
    pub chi2: &'a [f64],
    /// Mean position error per iteration (m).
    pub position_error: Option<&'a [f64]>,
    /// Mean |heading error| per iteration (rad).
    pub heading_error: Option<&'a [f64]>,
}

/// Draw the trend to `path` (`.png` or `.svg`). Values ≤ 0 are drawn at the axis floor (with a note), NaN and
/// ∞ leave a gap; empty series give a figure with a note. Without error series the χ² panel fills the figure.
pub fn error_trend_figure(s: &TrendSeries, path: &Path) -> Result<(), PlotError> {
    render(&TrendFigure { s }, path)
}

struct TrendFigure<'a, 'b> {
    s: &'b TrendSeries<'a>,
}

/// One curve: its legend text, axis description, values and look.
struct Curve<'a> {
    legend: &'a str,
    axis: &'a str,
    values: &'a [f64],
    color: RGBColor,
    /// Dashed line with square markers (else solid with circles): tells curves apart without colour.
    dashed: bool,
}

/// Markers at every iteration only while they stay apart.
const MAX_MARKED: usize = 60;
/// Height of the caption / legend row above each panel.
const HEADER: u32 = 36;

type IterLog = Cartesian2d<RangedCoordi32, LogCoord<f64>>;

impl Figure for TrendFigure<'_, '_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let s = self.s;
        let body = titled_body(root, s.title)?;
        let pos = s.position_error.filter(|v| !v.is_empty());
        let head = s.heading_error.filter(|v| !v.is_empty());
        let n = [Some(s.chi2), pos, head]
            .into_iter()
            .flatten()
            .map(<[f64]>::len)
            .max()
            .unwrap_or(0);
        // x from 0 to the last iteration; at least 0..1 so the axis is never degenerate.
        let last = n.saturating_sub(1).max(1) as i32;

        let chi2 = Curve {
            legend: "χ²",
            axis: "χ² (log scale)",
            values: s.chi2,
            color: RGBColor(30, 30, 30),
            dashed: false,
        };
        let pos_c = pos.map(|values| Curve {
            legend: "mean position error [m]",
            axis: "position error [m]",
            values,
            color: BLUE_OI,
            dashed: false,
        });
        let head_c = head.map(|values| Curve {
            legend: "mean |heading error| [rad]",
            axis: "|heading error| [rad]",
            values,
            color: VERMILLION,
            dashed: true,
        });

        // With a right axis below, the χ² panel keeps the same right margin so the iteration axes line up.
        let two_axes = pos_c.is_some() && head_c.is_some();
        let errors = match (pos_c, head_c) {
            (Some(p), h) => Some((p, h)),
            (None, Some(h)) => Some((h, None)),
            (None, None) => None,
        };
        let (_, h) = body.dim_in_pixel();
        let chi2_area = match errors {
            Some((left, right)) => {
                let (top, bottom) = body.split_vertically(h / 2);
                log_panel(&bottom, None, last, &left, right.as_ref(), two_axes)?;
                top
            }
            None => body,
        };
        log_panel(
            &chi2_area,
            Some("χ² per iteration (0 = initial estimate)"),
            last,
            &chi2,
            None,
            two_axes,
        )?;
        if s.chi2.is_empty() {
            centred_note(&chi2_area, "no iterations recorded")?;
        }
        Ok(())
    }
}

/// A panel's header row: its caption, or a legend of its curves; and a note when values were clamped.
fn panel_header<DB: DrawingBackend>(
    header: &DrawingArea<DB, Shift>,
    w: u32,
    caption: Option<&str>,
    left: &Curve,
    right: Option<&Curve>,
    clamped: bool,
) -> DrawResult<DB> {
    let row_y = HEADER as i32 / 2;
    match caption {
        Some(text) => {
            let style = font(CAPTION_SIZE).pos(Pos::new(HPos::Left, VPos::Center));
            header.draw_text(text, &style, (100, row_y))?;
        }
        None => {
            let mut entries = vec![(swatch(left), left.legend.to_string())];
            if let Some(r) = right {
                entries.push((swatch(r), r.legend.to_string()));
            }
            horizontal_legend(header, (100, row_y), &entries)?;
        }
    }
    if clamped {
        let note = "values ≤ 0 drawn at the lower edge";
        let style = font(NOTE_SIZE)
            .color(&GREY_TEXT)
            .pos(Pos::new(HPos::Right, VPos::Center));
        header.draw_text(note, &style, (w as i32 - 12, row_y))?;
    }
    Ok(())
}

/// One panel: a header row (caption or legend, and a note when values were clamped) over a chart with the
/// iteration on x and `left` on a log y axis; `right`, when given, on a second log axis at the right, for which
/// `right_margin` reserves room (also in a panel without one, to align it with one that has).
fn log_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    caption: Option<&str>,
    last: i32,
    left: &Curve,
    right: Option<&Curve>,
    right_margin: bool,
) -> DrawResult<DB> {
    let (w, _) = area.dim_in_pixel();
    let (header, rest) = area.split_vertically(HEADER);
    let left_axis = LogAxis::from_values([left.values]);
    let right_axis = right.map(|c| LogAxis::from_values([c.values]));

    let clamped = left_axis.clamped || right_axis.is_some_and(|a| a.clamped);
    panel_header(&header, w, caption, left, right, clamped)?;

    let mut builder = ChartBuilder::on(&rest);
    builder
        .margin(8)
        .margin_right(16)
        .x_label_area_size(52)
        .y_label_area_size(92);
    if right.is_some() {
        builder.right_y_label_area_size(92);
    } else if right_margin {
        // Blank room, not a label area: the primary mesh would mirror its labels into one.
        builder.margin_right(16 + 92);
    }
    let chart = builder.build_cartesian_2d(0..last, left_axis.range())?;
    let x_fmt = |v: &i32| v.to_string();
    let y_fmt = |v: &f64| fmt_log(*v);
    let mesh = |chart: &mut ChartContext<'_, DB, IterLog>| {
        chart
            .configure_mesh()
            .x_desc("iteration")
            .y_desc(left.axis)
            .label_style(font(LABEL_SIZE))
            .y_label_style(font(LABEL_SIZE).color(&left.color))
            .axis_desc_style(font(DESC_SIZE))
            .x_labels((last as usize + 1).min(12))
            .y_labels(left_axis.label_hint())
            .y_max_light_lines(left_axis.light_lines())
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt)
            .bold_line_style(GRID_BOLD)
            .light_line_style(GRID_LIGHT)
            .draw()
    };
    match (right, right_axis) {
        (Some(r), Some(axis)) => {
            // The secondary coordinate takes the right label area away from the primary mesh, so set it first.
            let mut chart = chart.set_secondary_coord(0..last, axis.range());
            mesh(&mut chart)?;
            chart
                .configure_secondary_axes()
                .y_desc(r.axis)
                .label_style(font(LABEL_SIZE).color(&r.color))
                .axis_desc_style(font(DESC_SIZE))
                .y_labels(axis.label_hint())
                .y_label_formatter(&y_fmt)
                .draw()?;
            draw_curve(chart.plotting_area(), left, &left_axis)?;
            draw_curve(chart.secondary_plotting_area(), r, &axis)
        }
        _ => {
            let mut chart = chart;
            mesh(&mut chart)?;
            draw_curve(chart.plotting_area(), left, &left_axis)
        }
    }
}

fn swatch(c: &Curve) -> Swatch {
    if c.dashed {
        Swatch::LineSquare(c.color.to_rgba())
    } else {
        Swatch::LineCircle(c.color.to_rgba())
    }
}

fn draw_curve<DB: DrawingBackend>(
    area: &DrawingArea<DB, IterLog>,
    c: &Curve,
    axis: &LogAxis,
) -> DrawResult<DB> {
    let style = c.color.stroke_width(2);
    let points: Vec<Option<(i32, f64)>> = c
        .values
        .iter()
        .enumerate()
        .map(|(i, &v)| axis.place(v).map(|y| (i as i32, y)))
        .collect();
    let marked = c.values.len() <= MAX_MARKED;
    // Runs of drawable points; NaN/∞ breaks the line.
    for run in points.split(Option::is_none) {
        let run: Vec<(i32, f64)> = run.iter().flatten().copied().collect();
        if run.len() >= 2 {
            if c.dashed {
                area.draw(&DashedPathElement::new(run.clone(), 8, 5, style))?;
            } else {
                area.draw(&PathElement::new(run.clone(), style))?;
            }
        }
        // Markers at each iteration while they stay apart; always for an isolated point, which no line shows.
        if marked || run.len() == 1 {
            for &(x, y) in &run {
                if c.dashed {
                    let square = Rectangle::new([(-4, -4), (4, 4)], c.color.filled());
                    area.draw(&(EmptyElement::at((x, y)) + square))?;
                } else {
                    area.draw(&Circle::new((x, y), 4, c.color.filled()))?;
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::test_util::*;
    use super::*;

    /// A converging run: χ² falls by ~×30 per iteration and levels off; errors fall to a floor.
    fn series() -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let chi2 = (0..8).map(|i| 2.0e5 * 0.03f64.powi(i) + 150.0).collect();
        let pos = (0..8).map(|i| 3.0 * 0.2f64.powi(i) + 0.05).collect();
        let head = (0..8).map(|i| 0.4 * 0.15f64.powi(i) + 0.004).collect();
        (chi2, pos, head)
    }

    #[test]
    fn renders_png_and_svg() {
        let dir = temp_dir("trend");
        let (chi2, pos, head) = series();
        let title = "Circle world: Gauss-Newton convergence";
        let s = TrendSeries {
            title,
            chi2: &chi2,
            position_error: Some(&pos),
            heading_error: Some(&head),
        };
        for ext in ["png", "svg"] {
            let path = dir.join(format!("trend.{ext}"));
            error_trend_figure(&s, &path).unwrap();
            if ext == "png" {
                assert_png(&path, 20_000);
            } else {
                assert_svg(
                    &path,
                    &[
                        title,
                        "iteration",
                        "position error [m]",
                        "heading error| [rad]",
                    ],
                );
            }
        }
        cleanup(&dir);
    }

    #[test]
    fn zeros_nan_empty_and_single_series_do_not_panic() {
        let dir = temp_dir("trend-edge");
        let chi2 = [1e4, 10.0, 0.0, 0.0];
        let pos = [1.0, f64::NAN, 0.0, -1.0];
        let cases = [
            TrendSeries {
                title: "zeros and NaN",
                chi2: &chi2,
                position_error: Some(&pos),
                heading_error: None,
            },
            TrendSeries {
                title: "only heading",
                chi2: &chi2,
                position_error: None,
                heading_error: Some(&pos),
            },
            TrendSeries {
                title: "empty",
                chi2: &[],
                position_error: Some(&[]),
                heading_error: None,
            },
            TrendSeries {
                title: "one value",
                chi2: &[42.0],
                ..Default::default()
            },
            TrendSeries {
                title: "all zero",
                chi2: &[0.0, 0.0],
                ..Default::default()
            },
        ];
        for (i, s) in cases.iter().enumerate() {
            let path = dir.join(format!("t{i}.svg"));
            error_trend_figure(s, &path).unwrap();
            assert_svg(&path, &[s.title]);
            let path = dir.join(format!("t{i}.png"));
            error_trend_figure(s, &path).unwrap();
            assert_png(&path, 10_000);
        }
        // Clamping is reported in the figure.
        let text = std::fs::read_to_string(dir.join("t0.svg")).unwrap();
        assert!(text.contains("drawn at the lower edge"));
        let text = std::fs::read_to_string(dir.join("t2.svg")).unwrap();
        assert!(text.contains("no iterations recorded"));
        cleanup(&dir);
    }
}
