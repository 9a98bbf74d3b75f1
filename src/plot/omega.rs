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

        // Square plot: probe the builder, then move the surplus of the longer side into its margin.
        let mut builder = ChartBuilder::on(&plot_area);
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
        let side_px = pw.min(ph).max(1);

        // Row r spans y ∈ [−(r+1), −r]: row 0 on top with ordinary (increasing) ranges, labels negated.
        let nf = n.max(1) as f64;
        let mut chart = builder.build_cartesian_2d(0.0..nf, -nf..0.0)?;
        // Block indices are integers: fractional ticks (on tiny matrices) get no label.
        let index = |v: f64| {
            if (v - v.round()).abs() < 1e-9 {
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
            .x_desc("column block")
            .y_desc("row block")
            .label_style(font(LABEL_SIZE))
            .axis_desc_style(font(DESC_SIZE))
            .x_labels(8)
            .y_labels(8)
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt)
            .draw()?;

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
            let row = &grid[r * nb..(r + 1) * nb];
            let mut c = 0;
            while c < nb {
                let kind = row[c];
                if kind == 0 {
                    c += 1;
                    continue;
                }
                let mut end = c + 1;
                while !separate && end < nb && row[end] == kind {
                    end += 1;
                }
                area.draw(&rect(r, c, end, kind))?;
                c = end;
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

/// Draw one [`OmegaPicture`] to `path` (`.png` or `.svg`): a cell per nonzero block shaded by `log10` of its
/// Frobenius norm, blue for blocks already in the previous picture and vermillion for new ones; a ruler along
/// the top and the left edge marks pose and landmark rows; variables not yet met are greyed. Large matrices are
/// binned as in [`omega_figure`] (a cell takes its largest block norm and is new when any block in it is).
pub fn omega_fill_figure(
    title: &str,
    picture: &OmegaPicture,
    path: &Path,
) -> Result<(), PlotError> {
    let n = picture.size();
    if let Some(b) = picture.blocks.iter().find(|b| b.row >= n || b.col >= n) {
        return Err(PlotError::InvalidInput(format!(
            "Ω block ({}, {}) is outside the {n}×{n} block matrix",
            b.row, b.col
        )));
    }
    render(&FillFigure { title, picture }, path)
}

struct FillFigure<'a> {
    title: &'a str,
    picture: &'a OmegaPicture,
}

/// Shade ramps (light: small norm, dark: large): blocks from before, and new blocks.
const OLD_RAMP: [RGBColor; 2] = [RGBColor(189, 215, 238), RGBColor(8, 48, 107)];
const NEW_RAMP: [RGBColor; 2] = [RGBColor(253, 190, 133), RGBColor(166, 54, 3)];
/// Shades are quantised to this many levels, so runs of equal cells merge into one rectangle.
const SHADES: u8 = 10;
/// New blocks are ringed when there are at most this many.
const MAX_RINGS: usize = 40;

/// The letter of the picture before this one (`b-after-loop` → `a`).
fn previous_letter(name: &str) -> char {
    match name.as_bytes().first() {
        Some(&c) if c > b'a' => (c - 1) as char,
        _ => '?',
    }
}

fn ramp(r: &[RGBColor; 2], level: u8) -> RGBColor {
    let t = level as f64 / (SHADES - 1) as f64;
    let mix = |a: u8, b: u8| (a as f64 + t * (b as f64 - a as f64)).round() as u8;
    RGBColor(
        mix(r[0].0, r[1].0),
        mix(r[0].1, r[1].1),
        mix(r[0].2, r[1].2),
    )
}

/// The finite range of the block norms' logarithms, at least one decade wide and at most twelve.
fn log_range(blocks: &[OmegaBlock]) -> (f64, f64) {
    let finite = blocks
        .iter()
        .map(|b| b.log10_norm)
        .filter(|v| v.is_finite());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !hi.is_finite() {
        return (0.0, 1.0);
    }
    let hi = hi.ceil();
    let lo = lo.floor().max(hi - 12.0).min(hi - 1.0);
    (lo, hi)
}

impl Figure for FillFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let p = self.picture;
        let n = p.size();
        let body = titled_body(root, self.title)?;
        let (bw, _) = body.dim_in_pixel();
        let (plot_area, side) = body.split_horizontally(bw.saturating_sub(SIDE_W));
        let mut builder = ChartBuilder::on(&plot_area);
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
        let side_px = pw.min(ph).max(1);
        // The ruler: a strip 1/40 of the matrix wide left of column 0 and above row 0.
        let nf = n.max(1) as f64;
        let s = nf / 40.0;
        let mut chart = builder.build_cartesian_2d(-s..nf, -nf..s)?;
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
            .x_desc("column (variables in time order)")
            .y_desc("row")
            .label_style(font(LABEL_SIZE))
            .axis_desc_style(font(DESC_SIZE))
            .x_labels(8)
            .y_labels(8)
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt)
            .draw()?;
        let area = chart.plotting_area();
        let (lo, hi) = log_range(&p.blocks);
        let bin = (2 * n).div_ceil(side_px as usize).max(1);
        self.draw_ruler(area, s, bin)?;
        self.draw_cells(area, (lo, hi), bin, side_px)?;
        self.ring_new_blocks(area, side_px)?;
        area.draw(&Rectangle::new(
            [(0.0, 0.0), (nf, -nf)],
            RGBColor(120, 120, 120).stroke_width(1),
        ))?;
        if n == 0 {
            centred_note(&area.strip_coord_spec(), "empty matrix")?;
        }
        self.draw_fill_side(&side, (lo, hi), bin)
    }
}

impl FillFigure<'_> {
    /// Pose and landmark rows on the ruler (binned as the cells), and the grey of the variables not yet met.
    fn draw_ruler<DB: DrawingBackend>(
        &self,
        area: &OmegaArea<DB>,
        s: f64,
        bin: usize,
    ) -> DrawResult<DB> {
        let p = self.picture;
        let (n, nf) = (p.size(), p.size().max(1) as f64);
        let present = p.present as f64;
        if p.present < n {
            let grey = GRID_LIGHT.filled();
            area.draw(&Rectangle::new([(present, 0.0), (nf, -nf)], grey))?;
            area.draw(&Rectangle::new([(0.0, -present), (present, -nf)], grey))?;
        }
        let mut start = 0;
        while start < n {
            let end = (start + bin).min(n);
            let landmark = p.kinds[start..end].contains(&VarKind::Landmark);
            let color = if landmark { PURPLE_OI } else { BLUE_OI };
            let (a, b) = (start as f64, end as f64);
            area.draw(&Rectangle::new([(-s, -a), (-s * 0.15, -b)], color.filled()))?;
            area.draw(&Rectangle::new([(a, s), (b, s * 0.15)], color.filled()))?;
            start = end;
        }
        Ok(())
    }

    /// The nonzero cells, quantised shades merged along rows.
    fn draw_cells<DB: DrawingBackend>(
        &self,
        area: &OmegaArea<DB>,
        (lo, hi): (f64, f64),
        bin: usize,
        side_px: u32,
    ) -> DrawResult<DB> {
        let p = self.picture;
        let n = p.size();
        let nb = n.div_ceil(bin);
        // 0: empty; else 1 + level (old) or 1 + SHADES + level (new).
        let mut grid = vec![0u8; nb * nb];
        for b in &p.blocks {
            let t = if b.log10_norm.is_finite() {
                ((b.log10_norm - lo) / (hi - lo)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let level = (t * (SHADES - 1) as f64).round() as u8;
            let code = 1 + level + if b.new { SHADES } else { 0 };
            let g = &mut grid[(b.row / bin) * nb + b.col / bin];
            // A new block wins over old ones in its cell; otherwise the darkest shade.
            let rank = |c: u8| {
                if c == 0 {
                    0
                } else if c > SHADES {
                    100 + c
                } else {
                    c
                }
            };
            if rank(code) > rank(*g) {
                *g = code;
            }
        }
        let separate = side_px as f64 * bin as f64 / n.max(1) as f64 >= SEPARATE_CELL_PX;
        for r in 0..nb {
            let row = &grid[r * nb..(r + 1) * nb];
            let mut c = 0;
            while c < nb {
                let code = row[c];
                if code == 0 {
                    c += 1;
                    continue;
                }
                let mut end = c + 1;
                while !separate && end < nb && row[end] == code {
                    end += 1;
                }
                let color = if code > SHADES {
                    ramp(&NEW_RAMP, code - 1 - SHADES)
                } else {
                    ramp(&OLD_RAMP, code - 1)
                };
                let x = |k: usize| ((k * bin).min(n)) as f64;
                let mut e = Rectangle::new([(x(c), -x(r)), (x(end), -x(r + 1))], color.filled());
                if separate {
                    e.set_margin(1, 1, 1, 1);
                }
                area.draw(&e)?;
                c = end;
            }
        }
        Ok(())
    }

    /// A few new blocks (a loop closure) would be a pixel or two: ring each, at least 16 px across.
    fn ring_new_blocks<DB: DrawingBackend>(
        &self,
        area: &OmegaArea<DB>,
        side_px: u32,
    ) -> DrawResult<DB> {
        let p = self.picture;
        if p.new_blocks() > MAX_RINGS {
            return Ok(());
        }
        let pad = 8.0 * p.size().max(1) as f64 / side_px as f64;
        for b in p.blocks.iter().filter(|b| b.new) {
            let (x, y) = (b.col as f64 + 0.5, -(b.row as f64) - 0.5);
            let ring = [(x - pad, y + pad), (x + pad, y - pad)];
            area.draw(&Rectangle::new(ring, VERMILLION.stroke_width(2)))?;
        }
        Ok(())
    }

    /// Shade bars (log10 of the block's Frobenius norm) below `top`; returns the y of their scale labels.
    fn draw_shade_bars<DB: DrawingBackend>(
        &self,
        side: &DrawingArea<DB, Shift>,
        (lo, hi): (f64, f64),
        top: i32,
    ) -> Result<i32, DrawingAreaErrorKind<DB::ErrorType>> {
        let p = self.picture;
        // Shade bars: log10 of the block's Frobenius norm.
        let style = font(NOTE_SIZE).color(&GREY_TEXT);
        let y = top + 16;
        side.draw_text("log10 ‖block‖ (Frobenius)", &style, (8, y))?;
        let ramps: &[&[RGBColor; 2]] = if p.has_previous {
            &[&OLD_RAMP, &NEW_RAMP]
        } else {
            &[&OLD_RAMP]
        };
        for (i, r) in ramps.iter().enumerate() {
            let yy = y + 26 + 18 * i as i32;
            for l in 0..SHADES {
                let x0 = 10 + 20 * l as i32;
                side.draw(&Rectangle::new(
                    [(x0, yy), (x0 + 20, yy + 14)],
                    ramp(r, l).filled(),
                ))?;
            }
        }
        let yy = y + 26 + 18 * ramps.len() as i32 + 4;
        side.draw_text(&fmt_linear(lo), &style, (8, yy))?;
        let hi_text = fmt_linear(hi);
        let (w, _) = side.estimate_text_size(&hi_text, &style)?;
        side.draw_text(&hi_text, &style, (210 - w as i32, yy))?;
        Ok(yy)
    }

    /// Legend, shade bars and counts in the side strip.
    fn draw_fill_side<DB: DrawingBackend>(
        &self,
        side: &DrawingArea<DB, Shift>,
        (lo, hi): (f64, f64),
        bin: usize,
    ) -> DrawResult<DB> {
        let p = self.picture;
        let mut legend = vec![(
            Swatch::Square(ramp(&OLD_RAMP, 6).to_rgba()),
            if p.has_previous {
                format!("in picture ({})", previous_letter(p.name))
            } else {
                "nonzero block".to_string()
            },
        )];
        if p.has_previous {
            legend.push((
                Swatch::Square(ramp(&NEW_RAMP, 6).to_rgba()),
                "new since then".to_string(),
            ));
            if p.new_blocks() <= MAX_RINGS {
                legend.push((
                    Swatch::Hollow(VERMILLION.to_rgba()),
                    "ringed: new".to_string(),
                ));
            }
        }
        legend.push((Swatch::Square(BLUE_OI.to_rgba()), "ruler: pose".to_string()));
        if p.kinds.contains(&VarKind::Landmark) {
            legend.push((
                Swatch::Square(PURPLE_OI.to_rgba()),
                "ruler: landmark".to_string(),
            ));
        }
        if p.present < p.size() {
            legend.push((
                Swatch::Square(GRID_LIGHT.to_rgba()),
                "not yet met".to_string(),
            ));
        }
        let bottom = vertical_legend(side, (4, 12), SIDE_W as i32 - 16, &legend)?;
        let yy = self.draw_shade_bars(side, (lo, hi), bottom)?;
        let style = font(NOTE_SIZE).color(&GREY_TEXT);
        let mut lines = vec![
            format!("{}×{} blocks", p.present, p.present),
            format!("{} nonzero blocks", p.blocks.len()),
            format!("fill {}", fmt_percent(p.fill_percent())),
        ];
        if p.has_previous {
            lines.push(format!("{} new blocks", p.new_blocks()));
        }
        if p.present < p.size() {
            lines.push(format!("({} variables in all)", p.size()));
        }
        if bin > 1 {
            lines.push(format!("1 cell = {bin}×{bin} blocks"));
        }
        for (i, line) in lines.iter().enumerate() {
            side.draw_text(line, &style, (8, yy + 36 + 24 * i as i32))?;
        }
        if let Some(note) = &p.note {
            side.draw_text(note, &style, (8, yy + 36 + 24 * lines.len() as i32))?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------------------
// Ω as it fills (`graphslam omega`): the pattern and magnitude of Ω at chosen moments, in time order.

/// Variables and factors in time order, the order in which the robot meets them.
///
/// Poses come by index. A landmark (or sensor bias) comes right after the first pose that observes it: its
/// first-sighting pose is the smallest, over the factors that touch it and a pose, of the largest pose index of
/// that factor; a variable that no factor links to a pose comes last. Ties go pose, bias, landmark, then by
/// index. With this order, Ω after the first `m` factors is a leading block of the final Ω: the matrix grows at
/// its bottom-right corner, and a loop closure shows as an entry far from the diagonal.
///
/// Factors enter when their last variable exists: sorted (stably, so file order breaks ties) by the largest
/// position of their variables.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeOrder {
    /// Every variable, in picture order.
    pub vars: Vec<Var>,
    /// Factor indices in the order they enter Ω.
    pub factors: Vec<usize>,
    /// Position in [`TimeOrder::vars`] of each pose, landmark and bias.
    pose_pos: Vec<usize>,
    landmark_pos: Vec<usize>,
    bias_pos: Vec<usize>,
}

impl TimeOrder {
    /// The time order of `problem`'s variables and factors (see [`TimeOrder`]).
    pub fn new(problem: &Problem) -> TimeOrder {
        let np = problem.num_poses();
        let mut first_l = vec![np; problem.num_landmarks()];
        let mut first_b = vec![np; problem.initial.biases.len()];
        for f in &problem.factors {
            let Some(t) = max_pose(f) else { continue };
            for v in f.vars() {
                match v {
                    Var::Landmark(j) => first_l[j] = first_l[j].min(t),
                    Var::Bias(k) => first_b[k] = first_b[k].min(t),
                    Var::Pose(_) => {}
                }
            }
        }
        let mut keyed: Vec<((usize, u8, usize), Var)> =
            (0..np).map(|i| ((i, 0, i), Var::Pose(i))).collect();
        keyed.extend(
            first_b
                .iter()
                .enumerate()
                .map(|(k, &t)| ((t, 1, k), Var::Bias(k))),
        );
        keyed.extend(
            first_l
                .iter()
                .enumerate()
                .map(|(j, &t)| ((t, 2, j), Var::Landmark(j))),
        );
        keyed.sort_unstable_by_key(|k| k.0);
        let vars: Vec<Var> = keyed.into_iter().map(|(_, v)| v).collect();
        let mut order = TimeOrder {
            pose_pos: vec![0; np],
            landmark_pos: vec![0; first_l.len()],
            bias_pos: vec![0; first_b.len()],
            factors: Vec::new(),
            vars,
        };
        for (p, &v) in order.vars.clone().iter().enumerate() {
            match v {
                Var::Pose(i) => order.pose_pos[i] = p,
                Var::Landmark(j) => order.landmark_pos[j] = p,
                Var::Bias(k) => order.bias_pos[k] = p,
            }
        }
        let mut factors: Vec<(usize, usize)> = problem
            .factors
            .iter()
            .enumerate()
            .map(|(k, f)| {
                (
                    f.vars()
                        .iter()
                        .map(|&v| order.position(v))
                        .max()
                        .unwrap_or(0),
                    k,
                )
            })
            .collect();
        factors.sort_by_key(|&(t, _)| t);
        order.factors = factors.into_iter().map(|(_, k)| k).collect();
        order
    }

    /// A variable's position in the picture order.
    pub fn position(&self, v: Var) -> usize {
        match v {
            Var::Pose(i) => self.pose_pos[i],
            Var::Landmark(j) => self.landmark_pos[j],
            Var::Bias(k) => self.bias_pos[k],
        }
    }
}

/// The largest pose index a factor touches.
fn max_pose(f: &Factor) -> Option<usize> {
    f.vars()
        .iter()
        .filter_map(|v| match v {
            Var::Pose(i) => Some(*i),
            _ => None,
        })
        .max()
}

/// The poses a landmark may go unseen before seeing it again counts as closing a loop (`--gap`).
pub const DEFAULT_LOOP_GAP: usize = 10;

/// The first loop closure: the position in [`TimeOrder::factors`] of the first factor that links a variable to
/// one the robot met much earlier. That is a factor that either
/// - links two poses that are not consecutive (`|i − j| > 1`: a loop-closing between factor), or
/// - sights a landmark from pose `t` when the latest earlier sighting of it was from a pose `s < t − gap` (the
///   robot left the landmark for more than `gap` poses and came back).
///
/// Sightings are taken in time order, so "earlier" is the order Ω fills in.
pub fn first_loop_closure(problem: &Problem, order: &TimeOrder, gap: usize) -> Option<usize> {
    let mut last_seen: Vec<Option<usize>> = vec![None; problem.num_landmarks()];
    for (step, &k) in order.factors.iter().enumerate() {
        let f = &problem.factors[k];
        let poses = f.vars().into_iter().filter_map(|v| match v {
            Var::Pose(i) => Some(i),
            _ => None,
        });
        let (lo, hi) = poses.fold((usize::MAX, 0), |(lo, hi), i| (lo.min(i), hi.max(i)));
        if lo != usize::MAX && hi - lo > 1 {
            return Some(step);
        }
        if lo == usize::MAX {
            continue;
        }
        for v in f.vars() {
            if let Var::Landmark(j) = v {
                if last_seen[j].is_some_and(|s| s + gap < hi) {
                    return Some(step);
                }
                last_seen[j] = Some(last_seen[j].map_or(hi, |s| s.max(hi)));
            }
        }
    }
    None
}

/// One block of a picture: its place (positions in the picture's variable order), `log10` of its Frobenius
/// norm (−∞ for a block that is structurally nonzero but numerically zero), and whether it is new since the
/// previous picture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OmegaBlock {
    /// Block row: a position in the picture's variable order.
    pub row: usize,
    /// Block column: a position in the picture's variable order.
    pub col: usize,
    /// `log10` of the block's Frobenius norm; −∞ for a structural nonzero that is numerically zero.
    pub log10_norm: f64,
    /// Whether the block is nonzero here but was zero (or absent) in the previous picture.
    pub new: bool,
}

/// One picture of `graphslam omega`.
#[derive(Debug, Clone, PartialEq)]
pub struct OmegaPicture {
    /// Short name for file names: `a-before-loop`, `b-after-loop`, `c-end`, `d-reduced`.
    pub name: &'static str,
    /// What the picture shows, for the title and the summary.
    pub caption: String,
    /// The kind of the variable at each position (the matrix is `kinds.len()` blocks square).
    pub kinds: Vec<VarKind>,
    /// How many leading variables exist at this moment (the rest are not yet in Ω).
    pub present: usize,
    /// Every nonzero block, both triangles, sorted by (row, col).
    pub blocks: Vec<OmegaBlock>,
    /// Whether there is a previous picture to compare with (otherwise no block is new).
    pub has_previous: bool,
    /// A remark drawn on the figure (e.g. why magnitudes are missing).
    pub note: Option<String>,
}

impl OmegaPicture {
    /// The matrix's size in blocks (one per variable of the order).
    pub fn size(&self) -> usize {
        self.kinds.len()
    }
    /// How many blocks are new since the previous picture.
    pub fn new_blocks(&self) -> usize {
        self.blocks.iter().filter(|b| b.new).count()
    }
    /// Nonzero blocks as a percentage of all `present²` blocks of the matrix that exists.
    pub fn fill_percent(&self) -> f64 {
        let n = self.present.max(1) as f64;
        100.0 * self.blocks.len() as f64 / (n * n)
    }
    /// One line for the terminal.
    pub fn summary(&self) -> String {
        let new = if self.has_previous {
            format!("{} new", self.new_blocks())
        } else {
            "first picture".to_string()
        };
        format!(
            "{}: {}×{} blocks ({} of {} variables present), {} nonzero blocks, fill {}, {new}",
            self.caption,
            self.present,
            self.present,
            self.present,
            self.size(),
            self.blocks.len(),
            fmt_percent(self.fill_percent()),
        )
    }
}

/// The pictures of `graphslam omega` and where the first loop closure is.
#[derive(Debug, Clone, PartialEq)]
pub struct OmegaSequence {
    /// The order shared by every picture.
    pub order: TimeOrder,
    /// Position in [`TimeOrder::factors`] of the first loop closure, if any.
    pub loop_closure: Option<usize>,
    /// The pictures, in the order they are written (`a-…` to `d-…`).
    pub pictures: Vec<OmegaPicture>,
}

/// Ω at `values` (the magnitudes need a linearization point: `graphslam omega` uses the file's estimate) (a)
/// just before and (b) just after the first loop closure ([`first_loop_closure`]), (c) with every factor, and
/// (d) the reduced pose system after the landmarks are eliminated (the Schur complement: two poses are linked
/// when they share a factor or see a common landmark). Variables are in [`TimeOrder`]; each picture marks the
/// blocks that are new since the one before ((d) against the pose part of (c): the fill-in of the reduction).
pub fn omega_sequence(
    problem: &Problem,
    values: &Values,
    gap: usize,
) -> Result<OmegaSequence, crate::solve::SolveError> {
    let order = TimeOrder::new(problem);
    let loop_closure = first_loop_closure(problem, &order, gap);
    let kinds: Vec<VarKind> = order.vars.iter().map(|v| v.kind()).collect();
    let nf = order.factors.len();
    let mut moments = vec![];
    if let Some(k) = loop_closure {
        let f = problem.describe_factor(order.factors[k]);
        moments.push((
            "a-before-loop",
            format!("(a) before the first loop closure, {k} of {nf} factors"),
            k,
        ));
        moments.push((
            "b-after-loop",
            format!("(b) with the first loop closure, {f}"),
            k + 1,
        ));
    }
    moments.push(("c-end", format!("(c) all {nf} factors"), nf));
    let mut pictures: Vec<OmegaPicture> = Vec::new();
    for (name, caption, m) in moments {
        let (blocks, present) = prefix_blocks(problem, &order, m, values)?;
        pictures.push(picture(
            name,
            caption,
            kinds.clone(),
            present,
            blocks,
            pictures.last(),
            None,
        ));
    }
    // (d): positions among the variables that stay (poses and biases).
    let kept: Vec<usize> = (0..kinds.len())
        .filter(|&p| kinds[p] != VarKind::Landmark)
        .collect();
    let mut reduced_pos = vec![usize::MAX; kinds.len()];
    for (r, &p) in kept.iter().enumerate() {
        reduced_pos[p] = r;
    }
    let end = pictures.last().expect("the end picture");
    let previous = OmegaPicture {
        kinds: kept.iter().map(|&p| kinds[p]).collect(),
        present: kept.len(),
        blocks: end
            .blocks
            .iter()
            .filter(|b| reduced_pos[b.row] != usize::MAX && reduced_pos[b.col] != usize::MAX)
            .map(|b| OmegaBlock {
                row: reduced_pos[b.row],
                col: reduced_pos[b.col],
                ..*b
            })
            .collect(),
        ..end.clone()
    };
    let (blocks, note) = reduced_blocks(problem, &order, &reduced_pos, values)?;
    pictures.push(picture(
        "d-reduced",
        "(d) the reduced pose system, landmarks eliminated".to_string(),
        previous.kinds.clone(),
        previous.present,
        blocks,
        Some(&previous),
        note,
    ));
    Ok(OmegaSequence {
        order,
        loop_closure,
        pictures,
    })
}

/// A picture from its blocks `(row, col, log10 norm)`, both triangles, marking those not in `previous`.
fn picture(
    name: &'static str,
    caption: String,
    kinds: Vec<VarKind>,
    present: usize,
    mut blocks: Vec<(usize, usize, f64)>,
    previous: Option<&OmegaPicture>,
    note: Option<String>,
) -> OmegaPicture {
    blocks.sort_unstable_by_key(|b| (b.0, b.1));
    blocks.dedup_by_key(|b| (b.0, b.1));
    let old: std::collections::HashSet<(usize, usize)> = previous
        .map(|p| p.blocks.iter().map(|b| (b.row, b.col)).collect())
        .unwrap_or_default();
    OmegaPicture {
        name,
        caption,
        kinds,
        present,
        blocks: blocks
            .into_iter()
            .map(|(row, col, log10_norm)| OmegaBlock {
                row,
                col,
                log10_norm,
                new: previous.is_some() && !old.contains(&(row, col)),
            })
            .collect(),
        has_previous: previous.is_some(),
        note,
    }
}

/// A block `(row, col, log10 ‖block‖)` before it is marked new or old.
type RawBlock = (usize, usize, f64);

fn frobenius(m: &[[f64; 3]; 3]) -> f64 {
    m.iter().flatten().map(|v| v * v).sum::<f64>().sqrt()
}

/// Ω after the first `m` factors of `order`, linearized at `values`: its blocks `(row, col, log10 ‖block‖)`
/// (both triangles, in picture positions) and how many variables exist by then.
fn prefix_blocks(
    problem: &Problem,
    order: &TimeOrder,
    m: usize,
    values: &Values,
) -> Result<(Vec<RawBlock>, usize), crate::solve::SolveError> {
    let mut sub = problem.clone();
    sub.factors = order.factors[..m]
        .iter()
        .map(|&k| problem.factors[k].clone())
        .collect();
    let sys = linearized(&sub, values)?;
    let mut present = vec![false; order.vars.len()];
    for f in &sub.factors {
        for &v in f.vars().iter() {
            present[order.position(v)] = true;
        }
    }
    let mut blocks = vec![];
    for (r, c) in sys.omega.block_pairs() {
        let (pr, pc) = (
            order.position(sys.layout.block_var[r]),
            order.position(sys.layout.block_var[c]),
        );
        if r == c && !present[pr] {
            continue;
        }
        let pair = sys.omega.pair(r, c).expect("a stored pair");
        let norm = frobenius(&sys.omega.get_block(pair)).log10();
        blocks.push((pr, pc, norm));
        if r != c {
            blocks.push((pc, pr, norm));
        }
    }
    // Time order makes the variables that exist a leading block.
    Ok((blocks, present.iter().filter(|&&p| p).count()))
}

/// The full system over every variable (none held), linearized at `values` without robust kernels.
fn linearized(
    problem: &Problem,
    values: &Values,
) -> Result<LinearSystem, crate::solve::SolveError> {
    let layout = Layout::new(problem, &[], true);
    let mut sys = LinearSystem::new(problem, layout)?;
    sys.linearize(
        problem,
        values,
        &RobustConfig::default(),
        &crate::solve::robust::FactorWeights::default(),
    );
    Ok(sys)
}

/// The reduced system's blocks in reduced positions (`reduced_pos` maps a picture position to its place among
/// the kept variables), with the solver's own reduction ([`graphslam_reduce`]). When a landmark's block is
/// singular there (e.g. seen once by bearing only), the pattern is still drawn, without magnitudes, and the
/// note says why.
fn reduced_blocks(
    problem: &Problem,
    order: &TimeOrder,
    reduced_pos: &[usize],
    values: &Values,
) -> Result<(Vec<RawBlock>, Option<String>), crate::solve::SolveError> {
    let full = linearized(problem, values)?;
    let mut red = Reduction::new(&full);
    let note = graphslam_reduce(&full, &mut red, problem)
        .err()
        .map(|e| format!("no magnitudes: {e}"));
    let mut blocks = vec![];
    for (r, c) in red.reduced.block_pairs() {
        let pos = |b: usize| reduced_pos[order.position(full.layout.block_var[b])];
        let (pr, pc) = (pos(r), pos(c));
        let norm = if note.is_some() {
            f64::NEG_INFINITY
        } else {
            frobenius(
                &red.reduced
                    .get_block(red.reduced.pair(r, c).expect("a stored pair")),
            )
            .log10()
        };
        blocks.push((pr, pc, norm));
        if r != c {
            blocks.push((pc, pr, norm));
        }
    }
    Ok((blocks, note))
}

#[cfg(test)]
mod tests {
    use super::super::test_util::*;
    use super::*;

    /// The pattern of a small landmark SLAM problem: a chain of poses (odometry: diagonal and first
    /// off-diagonals), each pose seeing 2–3 landmarks, one loop closure; both triangles.
    fn pattern(n_poses: usize, n_lm: usize) -> Vec<(usize, usize)> {
        let mut b = vec![];
        let mut sym = |r: usize, c: usize| {
            b.push((r, c));
            b.push((c, r));
        };
        for i in 0..n_poses {
            sym(i, i);
            if i + 1 < n_poses {
                sym(i, i + 1);
            }
            for k in 0..3 {
                if (i + k) % 2 == 0 {
                    sym(i, n_poses + (i * n_lm / n_poses + k) % n_lm);
                }
            }
        }
        sym(0, n_poses - 1);
        for j in 0..n_lm {
            sym(n_poses + j, n_poses + j);
        }
        b
    }

    #[test]
    fn renders_png_and_svg() {
        let dir = temp_dir("omega");
        let blocks = pattern(40, 12);
        let title = "Circle world: information matrix";
        for ext in ["png", "svg"] {
            let path = dir.join(format!("omega.{ext}"));
            omega_figure(title, 40, 12, &blocks, &path).unwrap();
            if ext == "png" {
                assert_png(&path, 10_000);
            } else {
                assert_svg(
                    &path,
                    &[title, "column block", "pose–landmark", "40 pose blocks"],
                );
            }
        }
        cleanup(&dir);
    }

    #[test]
    fn large_pattern_is_binned() {
        let dir = temp_dir("omega-large");
        let blocks = pattern(7000, 2000);
        let path = dir.join("large.svg");
        let t = std::time::Instant::now();
        omega_figure("large", 7000, 2000, &blocks, &path).unwrap();
        eprintln!(
            "large omega: {} blocks, {:.3} s",
            blocks.len(),
            t.elapsed().as_secs_f64()
        );
        let svg = std::fs::read_to_string(&path).unwrap();
        assert!(
            svg.contains("1 cell = 29×29 blocks"),
            "9000 rows binned into 2 px cells of a ~620 px plot"
        );
        // Bounded by the grid, not the block count.
        let rects = svg.matches("<rect").count();
        assert!(
            rects < 20_000 && rects < blocks.len() / 3,
            "{rects} rects for {} blocks",
            blocks.len()
        );
        let png = dir.join("large.png");
        omega_figure("large", 7000, 2000, &blocks, &png).unwrap();
        assert_png(&png, 10_000);
        cleanup(&dir);
    }

    #[test]
    fn bad_and_empty_inputs() {
        let dir = temp_dir("omega-edge");
        let err = omega_figure("x", 2, 1, &[(0, 3)], &dir.join("a.png")).unwrap_err();
        assert!(matches!(err, PlotError::InvalidInput(_)), "{err}");
        omega_figure("empty", 0, 0, &[], &dir.join("e.png")).unwrap();
        assert_png(&dir.join("e.png"), 5_000);
        omega_figure(
            "poses only",
            3,
            0,
            &[(0, 0), (1, 1), (2, 2), (0, 1)],
            &dir.join("p.svg"),
        )
        .unwrap();
        assert_svg(
            &dir.join("p.svg"),
            &["4 nonzero blocks", "44 % of all blocks"],
        );
        cleanup(&dir);
    }

    #[test]
    fn bins_do_not_straddle_the_boundary() {
        let b = Bins::new(10, 5, 4);
        assert_eq!(b.count(), 3 + 2);
        assert_eq!((b.cell(9), b.cell(10), b.cell(14)), (2, 3, 4));
        assert_eq!(
            (b.span(2), b.span(3), b.span(4)),
            ((8, 10), (10, 14), (14, 15))
        );
        // Every block lies in the span of its cell.
        for i in 0..15 {
            let (s, e) = b.span(b.cell(i));
            assert!(s <= i && i < e);
        }
        let empty = Bins::new(0, 0, 1);
        assert_eq!(empty.count(), 0);
    }

    #[test]
    fn percent_format() {
        assert_eq!(fmt_percent(44.4), "44 %");
        assert_eq!(fmt_percent(3.456), "3.5 %");
        assert_eq!(fmt_percent(0.0123), "0.012 %");
        assert_eq!(fmt_percent(0.0), "0 %");
    }

    #[test]
    fn fill_pictures_render() {
        let p = crate::sim::simulate(crate::sim::World::Lab1, &Default::default()).unwrap();
        let seq = omega_sequence(&p, &p.initial, DEFAULT_LOOP_GAP).unwrap();
        assert_eq!(seq.pictures.len(), 4);
        let dir = temp_dir("omega-fill");
        for pic in &seq.pictures {
            let svg = dir.join(format!("{}.svg", pic.name));
            omega_fill_figure("lab1 Ω", pic, &svg).unwrap();
            let blocks = format!("{} nonzero blocks", pic.blocks.len());
            assert_svg(&svg, &["lab1 Ω", &blocks, "log10"]);
            let png = dir.join(format!("{}.png", pic.name));
            omega_fill_figure("lab1 Ω", pic, &png).unwrap();
            assert_png(&png, 10_000);
        }
        // (b) rings its two new blocks; (a) has nothing to compare with.
        let b = std::fs::read_to_string(dir.join("b-after-loop.svg")).unwrap();
        assert!(b.contains("ringed: new") && b.contains("2 new blocks"));
        cleanup(&dir);
    }
}
