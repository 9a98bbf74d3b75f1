//! Spy plot of the information matrix Ω at block level: one cell per nonzero block (row, col), pose blocks
//! (3×3) first, then landmark blocks (2×2), row 0 at the top as in a matrix. Cells are coloured by kind
//! (pose–pose, pose–landmark, landmark–landmark) and a dashed line marks the pose/landmark boundary, where
//! GraphSLAM's reduction step cuts the matrix.
//!
//! When there are more block rows than half the pixels, blocks are binned so that one drawn cell, at least 2 px
//! wide, covers `bin × bin` blocks (a cell is drawn when any block in it is nonzero; the pose and landmark parts
//! are binned separately so no cell straddles the boundary), and runs of cells in a row are merged into one
//! rectangle: the element count stays bounded by the pixel grid whatever the problem size.

use super::*;
use crate::factors::{Factor, Var, VarKind};
use crate::graph::{Problem, Values};
use crate::solve::RobustConfig;
use crate::solve::graphslam::{Reduction, graphslam_reduce};
use crate::solve::linear_system::{Layout, LinearSystem};
use plotters::coord::types::RangedCoordf64;

mod fill;
mod sequence;

pub use fill::*;
pub use sequence::*;

/// Draw the block pattern to `path` (`.png` or `.svg`). `blocks` lists the nonzero blocks as given (pass both
/// triangles for the full symmetric pattern); duplicates are fine. A block outside the
/// `(n_poses + n_landmarks)²` matrix is an [`PlotError::InvalidInput`]; an empty matrix gives a note.
pub fn omega_figure(
    title: &str,
    n_poses: usize,
    n_landmarks: usize,
    blocks: &[(usize, usize)],
    path: &Path,
) -> Result<(), PlotError> {
    let n = n_poses + n_landmarks;
    if let Some(&(r, c)) = blocks.iter().find(|&&(r, c)| r >= n || c >= n) {
        return Err(PlotError::InvalidInput(format!(
            "Ω block ({r}, {c}) is outside the {n}×{n} block matrix ({n_poses} poses, {n_landmarks} landmarks)"
        )));
    }
    render(
        &OmegaFigure {
            title,
            n_poses,
            n_landmarks,
            blocks,
        },
        path,
    )
}

struct OmegaFigure<'a> {
    title: &'a str,
    n_poses: usize,
    n_landmarks: usize,
    blocks: &'a [(usize, usize)],
}

const SIDE_W: u32 = 250;
/// Colours by block kind: pose–pose, pose–landmark, landmark–landmark.
const KIND_COLORS: [RGBColor; 3] = [BLUE_OI, ORANGE_OI, PURPLE_OI];
/// Cells at least this many pixels wide are drawn one by one with a 1 px gap, so single blocks stay visible.
const SEPARATE_CELL_PX: f64 = 6.0;

impl OmegaFigure<'_> {
    fn kind(&self, r: usize, c: usize) -> u8 {
        match (r < self.n_poses, c < self.n_poses) {
            (true, true) => 0,
            (false, false) => 2,
            _ => 1,
        }
    }
}

impl Figure for OmegaFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let n = self.n_poses + self.n_landmarks;
        let body = titled_body(root, self.title)?;
        let (bw, _) = body.dim_in_pixel();
        let (plot_area, side) = body.split_horizontally(bw.saturating_sub(SIDE_W));

        let (mut builder, side_px) = square_matrix_builder(&plot_area)?;
        // Row r spans y ∈ [−(r+1), −r]: row 0 on top with ordinary (increasing) ranges, labels negated.
        let nf = n.max(1) as f64;
        let mut chart = builder.build_cartesian_2d(0.0..nf, -nf..0.0)?;
        draw_matrix_axes(&mut chart, "column block", "row block")?;

        let area = chart.plotting_area();
        let (grid, bin) = self.draw_cells(area, side_px)?;
        self.draw_frame(area)?;
        if n == 0 {
            centred_note(&area.strip_coord_spec(), "empty matrix")?;
        }
        self.draw_side(&side, &grid, bin)
    }
}

type OmegaArea<DB> = DrawingArea<DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

impl OmegaFigure<'_> {
    /// Draw the nonzero cells; returns the grid of cell kinds (0: empty, else kind + 1) and the bin size.
    fn draw_cells<DB: DrawingBackend>(
        &self,
        area: &OmegaArea<DB>,
        side_px: u32,
    ) -> Result<(Vec<u8>, usize), DrawingAreaErrorKind<DB::ErrorType>> {
        let n = self.n_poses + self.n_landmarks;
        let nf = n.max(1) as f64;
        // Bin blocks onto a grid of cells at least 2 px wide, so a lone block (a loop closure) stays visible.
        let bins = Bins::new(
            self.n_poses,
            self.n_landmarks,
            (2 * n).div_ceil(side_px as usize).max(1),
        );
        let (bin, nb) = (bins.bin, bins.count());
        let mut grid = vec![0u8; nb * nb];
        for &(r, c) in self.blocks {
            let g = &mut grid[bins.cell(r) * nb + bins.cell(c)];
            *g = (*g).max(self.kind(r, c) + 1);
        }
        let cell_px = side_px as f64 * bin as f64 / nf;
        let separate = cell_px >= SEPARATE_CELL_PX;
        let rect = |r: usize, c0: usize, c1: usize, kind: u8| {
            let (x0, x1) = (bins.span(c0).0 as f64, bins.span(c1 - 1).1 as f64);
            let (r0, r1) = bins.span(r);
            let (y0, y1) = (-(r0 as f64), -(r1 as f64));
            let mut e = Rectangle::new(
                [(x0, y0), (x1, y1)],
                KIND_COLORS[kind as usize - 1].filled(),
            );
            if separate {
                e.set_margin(1, 1, 1, 1);
            }
            e
        };
        for r in 0..nb {
            for (c, end, kind) in cell_runs(&grid[r * nb..(r + 1) * nb], separate) {
                area.draw(&rect(r, c, end, kind))?;
            }
        }
        Ok((grid, bin))
    }

    /// The dashed pose/landmark boundary and the frame (the mesh is off).
    fn draw_frame<DB: DrawingBackend>(&self, area: &OmegaArea<DB>) -> DrawResult<DB> {
        let nf = (self.n_poses + self.n_landmarks).max(1) as f64;
        if self.n_poses > 0 && self.n_landmarks > 0 {
            let b = self.n_poses as f64;
            let style = VERMILLION.stroke_width(1);
            area.draw(&DashedPathElement::new(
                vec![(b, 0.0), (b, -nf)],
                8,
                5,
                style,
            ))?;
            area.draw(&DashedPathElement::new(
                vec![(0.0, -b), (nf, -b)],
                8,
                5,
                style,
            ))?;
        }
        area.draw(&Rectangle::new(
            [(0.0, 0.0), (nf, -nf)],
            RGBColor(120, 120, 120).stroke_width(1),
        ))?;
        Ok(())
    }

    /// Legend and counts in the side strip.
    fn draw_side<DB: DrawingBackend>(
        &self,
        side: &DrawingArea<DB, Shift>,
        grid: &[u8],
        bin: usize,
    ) -> DrawResult<DB> {
        let nf = (self.n_poses + self.n_landmarks).max(1) as f64;
        // Legend and counts.
        let mut legend = vec![];
        for (kind, label) in ["pose–pose", "pose–landmark", "landmark–landmark"]
            .iter()
            .enumerate()
        {
            if grid.iter().any(|&g| g == kind as u8 + 1) {
                legend.push((
                    Swatch::Square(KIND_COLORS[kind].to_rgba()),
                    label.to_string(),
                ));
            }
        }
        if self.n_poses > 0 && self.n_landmarks > 0 {
            legend.push((
                Swatch::Dashed(VERMILLION.to_rgba(), 1),
                "poses | landmarks".to_string(),
            ));
        }
        let bottom = if legend.is_empty() {
            12
        } else {
            vertical_legend(side, (4, 12), SIDE_W as i32 - 16, &legend)?
        };
        let mut distinct = self.blocks.to_vec();
        distinct.sort_unstable();
        distinct.dedup();
        let fill = 100.0 * distinct.len() as f64 / (nf * nf);
        let mut lines = vec![
            format!("{} pose blocks (3×3)", self.n_poses),
            format!("{} landmark blocks (2×2)", self.n_landmarks),
            format!("{} nonzero blocks", distinct.len()),
            format!("{} of all blocks", fmt_percent(fill)),
        ];
        if bin > 1 {
            lines.push(format!("1 cell = {bin}×{bin} blocks"));
        }
        let style = font(NOTE_SIZE).color(&GREY_TEXT);
        for (i, line) in lines.iter().enumerate() {
            side.draw_text(line, &style, (8, bottom + 14 + 24 * i as i32))?;
        }
        Ok(())
    }
}

/// Cells of `bin` blocks, counted separately in the pose part and the landmark part, so that no cell straddles
/// the pose/landmark boundary (the last cell of each part may be narrower).
struct Bins {
    n_poses: usize,
    n: usize,
    bin: usize,
    pose_cells: usize,
}

impl Bins {
    fn new(n_poses: usize, n_landmarks: usize, bin: usize) -> Bins {
        Bins {
            n_poses,
            n: n_poses + n_landmarks,
            bin,
            pose_cells: n_poses.div_ceil(bin),
        }
    }
    fn count(&self) -> usize {
        self.pose_cells + (self.n - self.n_poses).div_ceil(self.bin)
    }
    /// The cell holding block index `i`.
    fn cell(&self, i: usize) -> usize {
        if i < self.n_poses {
            i / self.bin
        } else {
            self.pose_cells + (i - self.n_poses) / self.bin
        }
    }
    /// Block range `[start, end)` of cell `k`.
    fn span(&self, k: usize) -> (usize, usize) {
        if k < self.pose_cells {
            (k * self.bin, ((k + 1) * self.bin).min(self.n_poses))
        } else {
            let j = k - self.pose_cells;
            (
                self.n_poses + j * self.bin,
                (self.n_poses + (j + 1) * self.bin).min(self.n),
            )
        }
    }
}

/// "12 %", "0.35 %", "0.0012 %": two significant digits for small fractions.
fn fmt_percent(p: f64) -> String {
    if p >= 10.0 {
        format!("{p:.0} %")
    } else if p > 0.0 {
        let digits = (1.0 - p.log10().floor()).max(0.0) as usize;
        format!("{p:.digits$} %")
    } else {
        "0 %".to_string()
    }
}

/// The drawn cells of one grid row as runs `(start, end, code)` of equal nonzero codes (0: an empty
/// cell), so that a run is one rectangle; one cell a run where the cells are drawn `separate`.
fn cell_runs(row: &[u8], separate: bool) -> impl Iterator<Item = (usize, usize, u8)> + '_ {
    let mut c = 0;
    std::iter::from_fn(move || {
        while c < row.len() && row[c] == 0 {
            c += 1;
        }
        let code = *row.get(c)?;
        let start = c;
        c += 1;
        while !separate && c < row.len() && row[c] == code {
            c += 1;
        }
        Some((start, c, code))
    })
}

/// A chart builder on `area` for a matrix: column labels on top, rows on the left, and the plot made square
/// (the builder probed, then the longer side's surplus moved into its margin). Returns the builder and the
/// plot's side in pixels.
fn square_matrix_builder<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
) -> Result<(ChartBuilder<'a, 'b, DB>, u32), DrawingAreaErrorKind<DB::ErrorType>> {
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(12)
        .margin_right(16)
        .top_x_label_area_size(62)
        .x_label_area_size(0)
        .y_label_area_size(80);
    let (pw, ph) = plot_dims(&mut builder)?;
    if ph > pw {
        builder.margin_bottom(12 + ph - pw);
    } else {
        builder.margin_right(16 + pw - ph);
    }
    Ok((builder, pw.min(ph).max(1)))
}

/// The axes of a matrix drawn with row `r` at `y ∈ [−(r+1), −r]`: indices are integers, so fractional and
/// negative ticks (tiny matrices; a ruler strip left of or above the matrix) get no label.
fn draw_matrix_axes<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    x_desc: &str,
    y_desc: &str,
) -> DrawResult<DB> {
    let index = |v: f64| {
        if v >= 0.0 && (v - v.round()).abs() < 1e-9 {
            fmt_linear(v)
        } else {
            String::new()
        }
    };
    let x_fmt = |v: &f64| index(*v);
    let y_fmt = |v: &f64| index(-*v);
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(font(LABEL_SIZE))
        .axis_desc_style(font(DESC_SIZE))
        .x_labels(8)
        .y_labels(8)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .draw()
}

#[cfg(test)]
mod tests;
