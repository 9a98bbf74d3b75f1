//! A bitmap-backend wrapper that fixes two things plotters 0.3.7 draws badly, forwarding everything else.
//!
//! - Text. Its ab_glyph path places each glyph's bitmap at the pen position without the glyph's left side
//!   bearing (`px_bounds().min.x`) and rounds the pen per glyph, so letters sit unevenly ("p oses"). Here text
//!   is laid out and rasterised with `ab_glyph` directly (`draw_text`, `estimate_text_size`).
//! - Thick lines. A path wider than 1 px becomes one polygon of offset vertices, and on a jagged path (noisy
//!   poses a few pixels apart) the inner offsets of sharp turns land far away: spikes. Here each segment is
//!   drawn as its own short polygon, with no joins to go wrong.
//!
//! Text layout: the pen advances by `h_advance` plus kerning; the text box is `advance sum × size` px with
//! the baseline at the font's ascent (ab_glyph scales a font so that ascent − descent = size px). The anchor and
//! the quarter-turn rotations follow plotters' default `draw_text`: anchor on the unrotated box, then rotate
//! about the anchor point.

use ab_glyph::{Font, FontRef, GlyphId, PxScale, ScaleFont, point};
use plotters::style::FontStyle;
use plotters::style::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingBackend, DrawingErrorKind,
};
use std::sync::OnceLock;

/// Noto Sans regular and bold, parsed once.
fn faces() -> Option<&'static (FontRef<'static>, FontRef<'static>)> {
    static FACES: OnceLock<Option<(FontRef<'static>, FontRef<'static>)>> = OnceLock::new();
    FACES
        .get_or_init(|| {
            let regular = FontRef::try_from_slice(notosans::REGULAR_TTF).ok()?;
            let bold = FontRef::try_from_slice(notosans::BOLD_TTF).ok()?;
            Some((regular, bold))
        })
        .as_ref()
}

/// Faces can be parsed (checked before drawing, so `draw_text` never meets a missing font).
pub(super) fn faces_ok() -> bool {
    faces().is_some()
}

fn face(style: FontStyle) -> Option<&'static FontRef<'static>> {
    let (regular, bold) = faces()?;
    Some(if matches!(style, FontStyle::Bold) {
        bold
    } else {
        regular
    })
}

/// Glyphs of `text` with their pen x positions, and the total advance.
fn layout(font: &FontRef<'static>, size: f32, text: &str) -> (Vec<(GlyphId, f32)>, f32) {
    let scaled = font.as_scaled(PxScale::from(size));
    let mut pen = 0.0f32;
    let mut prev: Option<GlyphId> = None;
    let mut glyphs = Vec::with_capacity(text.len());
    for c in text.chars() {
        let id = scaled.glyph_id(c);
        if let Some(p) = prev {
            pen += scaled.kern(p, id);
        }
        glyphs.push((id, pen));
        pen += scaled.h_advance(id);
        prev = Some(id);
    }
    (glyphs, pen)
}

/// A backend whose text and thick paths are drawn as described in the module doc; all other drawing is the
/// wrapped backend's.
pub(super) struct Raster<B> {
    pub inner: B,
}

impl<B: DrawingBackend> DrawingBackend for Raster<B> {
    type ErrorType = B::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }
    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.ensure_prepared()
    }
    fn present(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.present()
    }
    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        self.inner.draw_pixel(point, color)
    }
    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_line(from, to, style)
    }
    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_rect(upper_left, bottom_right, style, fill)
    }
    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        if style.stroke_width() <= 1 {
            return self.inner.draw_path(path, style);
        }
        let mut prev: Option<BackendCoord> = None;
        for p in path {
            match prev {
                Some(q) if q == p => continue,
                Some(q) => self.inner.draw_path([q, p], style)?,
                None => {}
            }
            prev = Some(p);
        }
        Ok(())
    }
    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_circle(center, radius, style, fill)
    }
    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.fill_polygon(vert, style)
    }
    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.blit_bitmap(pos, size, src)
    }

    fn estimate_text_size<TStyle: BackendTextStyle>(
        &self,
        text: &str,
        style: &TStyle,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        let size = style.size() as f32;
        match face(style.style()) {
            Some(font) => Ok((layout(font, size, text).1.ceil() as u32, size.ceil() as u32)),
            None => self.inner.estimate_text_size(text, style),
        }
    }

    fn draw_text<TStyle: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &TStyle,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        let color = style.color();
        let Some(font) = face(style.style()) else {
            return self.inner.draw_text(text, style, pos);
        };
        if color.alpha == 0.0 || text.is_empty() {
            return Ok(());
        }
        let size = style.size() as f32;
        let scale = PxScale::from(size);
        let ascent = font.as_scaled(scale).ascent();
        let (glyphs, width) = layout(font, size, text);
        let anchor = style.anchor();
        let dx = match anchor.h_pos {
            HPos::Left => 0.0,
            HPos::Center => -width / 2.0,
            HPos::Right => -width,
        };
        let dy = match anchor.v_pos {
            VPos::Top => 0.0,
            VPos::Center => -size / 2.0,
            VPos::Bottom => -size,
        };
        let trans = style.transform();
        let (w, h) = self.get_size();
        for (id, x) in glyphs {
            let glyph = id.with_scale_and_position(scale, point(x + dx, ascent + dy));
            let Some(outline) = font.outline_glyph(glyph) else {
                continue; // e.g. a space
            };
            let b = outline.px_bounds();
            let mut pixels = Vec::new();
            outline.draw(|gx, gy, coverage| {
                if coverage > 0.0 {
                    pixels.push((
                        b.min.x as i32 + gx as i32,
                        b.min.y as i32 + gy as i32,
                        coverage,
                    ));
                }
            });
            for (px, py, coverage) in pixels {
                let (rx, ry) = trans.transform(px, py);
                let (x, y) = (pos.0 + rx, pos.1 + ry);
                if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h {
                    let c = BackendColor {
                        alpha: color.alpha * f64::from(coverage.min(1.0)),
                        rgb: color.rgb,
                    };
                    self.inner.draw_pixel((x, y), c)?;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_advances_and_kerns() {
        let (regular, _) = faces().unwrap();
        let (g, w) = layout(regular, 20.0, "poses");
        assert_eq!(g.len(), 5);
        // Pen positions strictly increase and the width is the sum of advances (≈ 0.5 em per letter here).
        assert!(g.windows(2).all(|p| p[1].1 > p[0].1));
        assert!(w > 5.0 * 7.0 && w < 5.0 * 14.0, "{w}");
        assert_eq!(layout(regular, 20.0, "").1, 0.0);
    }
}
