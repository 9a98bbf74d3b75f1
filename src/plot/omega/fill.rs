//! The fill figure: Ω's blocks shaded by magnitude, the blocks a step added drawn apart from the old ones.

use super::*;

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
        let (mut builder, side_px) = square_matrix_builder(&plot_area)?;
        // The ruler: a strip 1/40 of the matrix wide left of column 0 and above row 0.
        let nf = n.max(1) as f64;
        let s = nf / 40.0;
        let mut chart = builder.build_cartesian_2d(-s..nf, -nf..s)?;
        draw_matrix_axes(&mut chart, "column (variables in time order)", "row")?;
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
            for (c, end, code) in cell_runs(&grid[r * nb..(r + 1) * nb], separate) {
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
