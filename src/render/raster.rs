//! The small raster toolkit the pictures are drawn with: filled rectangles, anti-aliased
//! lines of any width, and text in the bundled DejaVu Sans (rasterised by `ab_glyph` at a
//! size fixed in image pixels; each glyph's antialiased coverage is blended over the
//! image).

use std::sync::OnceLock;

use ab_glyph::{Font, FontRef, Glyph, GlyphId, PxScale, ScaleFont, point};

/// Fills the axis-aligned pixel rectangle at `(x, y)` of size `w` x `h` (clipped).
pub fn fill_rect(img: &mut image::RgbImage, x: f64, y: f64, w: f64, h: f64, c: [u8; 3]) {
    let (iw, ih) = (i64::from(img.width()), i64::from(img.height()));
    let x0 = (x.floor() as i64).clamp(0, iw);
    let y0 = (y.floor() as i64).clamp(0, ih);
    let x1 = ((x + w).ceil() as i64).clamp(0, iw);
    let y1 = ((y + h).ceil() as i64).clamp(0, ih);
    for j in y0..y1 {
        for i in x0..x1 {
            img.put_pixel(i as u32, j as u32, image::Rgb(c));
        }
    }
}

/// Blends colour `c` with coverage `a` in `[0, 1]` over pixel `(i, j)`, when inside.
#[inline]
fn blend(img: &mut image::RgbImage, i: i64, j: i64, c: [u8; 3], a: f64) {
    if i < 0 || j < 0 || i >= i64::from(img.width()) || j >= i64::from(img.height()) || a <= 0.0 {
        return;
    }
    let p = img.get_pixel_mut(i as u32, j as u32);
    for (v, &ck) in p.0.iter_mut().zip(&c) {
        let b = f64::from(*v) * (1.0 - a) + f64::from(ck) * a;
        *v = b.round().clamp(0.0, 255.0) as u8;
    }
}

/// Draws an anti-aliased line of `width` pixels from `a` to `b` (continuous pixel
/// coordinates) with round caps. Each pixel near the line is visited once; its coverage
/// is `clamp(width/2 + 0.5 - d, 0, 1)` for the distance `d` of its centre to the
/// segment. Non-finite coordinates draw nothing.
pub fn draw_line(img: &mut image::RgbImage, a: (f64, f64), b: (f64, f64), width: f64, c: [u8; 3]) {
    if !(a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite()) {
        return;
    }
    let hw = width / 2.0;
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    // Iterate the major axis; `steep` swaps x and y.
    let steep = dy.abs() > dx.abs();
    let (a, b) = if steep {
        ((a.1, a.0), (b.1, b.0))
    } else {
        (a, b)
    };
    let (a, b) = if a.0 <= b.0 { (a, b) } else { (b, a) };
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    let slope = if dx > 0.0 { dy / dx } else { 0.0 };
    // Half the vertical extent of the capsule in a column, plus a pixel.
    let ext = hw * (1.0 + slope * slope).sqrt() + hw + 1.5;
    let (w, h) = (f64::from(img.width()), f64::from(img.height()));
    let (lim_major, lim_minor) = if steep { (h, w) } else { (w, h) };
    let i0 = (a.0 - hw - 1.0).floor().max(0.0) as i64;
    let i1 = (b.0 + hw + 1.0).ceil().min(lim_major) as i64;
    for i in i0..i1 {
        let xc = i as f64 + 0.5;
        let yl = a.1 + (xc.clamp(a.0, b.0) - a.0) * slope;
        let j0 = (yl - ext).floor().max(0.0) as i64;
        let j1 = (yl + ext).ceil().min(lim_minor) as i64;
        for j in j0..j1 {
            let yc = j as f64 + 0.5;
            let t = if len2 > 0.0 {
                (((xc - a.0) * dx + (yc - a.1) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let (qx, qy) = (a.0 + t * dx - xc, a.1 + t * dy - yc);
            let d = (qx * qx + qy * qy).sqrt();
            let cov = (hw + 0.5 - d).clamp(0.0, 1.0);
            if steep {
                blend(img, j, i, c, cov);
            } else {
                blend(img, i, j, c, cov);
            }
        }
    }
}

/// The bundled font: DejaVu Sans (from the `dejavu` crate, DejaVu font licence), parsed
/// once. `None` only if the bundled bytes failed to parse (then text draws nothing).
fn font() -> Option<&'static FontRef<'static>> {
    static FONT: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    FONT.get_or_init(|| FontRef::try_from_slice(dejavu::sans::regular()).ok())
        .as_ref()
}

/// Lays out `text` on one line at `px` pixels (ascent minus descent), its top-left
/// corner at `(x, y)`: the positioned glyphs and the pen's end x.
fn layout(f: &FontRef<'static>, x: f64, y: f64, text: &str, px: f64) -> (Vec<Glyph>, f64) {
    let scale = PxScale::from(px as f32);
    let sf = f.as_scaled(scale);
    let (mut pen, base) = (x as f32, y as f32 + sf.ascent());
    let mut prev: Option<GlyphId> = None;
    let mut glyphs = Vec::with_capacity(text.len());
    for ch in text.chars() {
        let id = sf.glyph_id(ch);
        if let Some(p) = prev {
            pen += sf.kern(p, id);
        }
        glyphs.push(id.with_scale_and_position(scale, point(pen, base)));
        pen += sf.h_advance(id);
        prev = Some(id);
    }
    (glyphs, f64::from(pen))
}

/// Width and height of `text` drawn at `px` pixels: the advance width and the line
/// height (ascent minus descent, which is `px`), pixels.
pub fn text_size(text: &str, px: f64) -> (f64, f64) {
    match font() {
        Some(f) => (layout(f, 0.0, 0.0, text, px).1, px),
        None => (0.0, px),
    }
}

/// Draws `text` in DejaVu Sans at `px` pixels (ascent minus descent, fixed in image
/// pixels whatever the map's scale) with its line's top-left corner at `(x, y)`; each
/// glyph's antialiased coverage is blended over the image (clipped at the border).
pub fn draw_text_px(img: &mut image::RgbImage, x: f64, y: f64, text: &str, px: f64, c: [u8; 3]) {
    let Some(f) = font() else { return };
    if !(x.is_finite() && y.is_finite() && px.is_finite() && px > 0.0) {
        return;
    }
    for g in layout(f, x, y, text, px).0 {
        if let Some(o) = f.outline_glyph(g) {
            let b = o.px_bounds();
            let (bx, by) = (b.min.x as i64, b.min.y as i64);
            o.draw(|gx, gy, cov| {
                let a = f64::from(cov).min(1.0);
                blend(img, bx + i64::from(gx), by + i64::from(gy), c, a);
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lowercase_letters_and_digits_render() {
        let blank = |ch: char| {
            let mut img = image::RgbImage::from_pixel(30, 30, image::Rgb([255, 255, 255]));
            draw_text_px(&mut img, 4.0, 4.0, &ch.to_string(), 20.0, [0, 0, 0]);
            img
        };
        for ch in ('a'..='z').chain('0'..='9') {
            let img = blank(ch);
            let dark = img.pixels().filter(|p| p.0[0] < 128).count();
            assert!(dark >= 4, "{ch:?} draws {dark} dark pixels");
            // Antialiased: some pixels only partly covered.
            assert!(img.pixels().any(|p| p.0[0] > 0 && p.0[0] < 255), "{ch:?}");
            if ch.is_ascii_lowercase() {
                assert_ne!(img, blank(ch.to_ascii_uppercase()), "{ch:?} is its capital");
            }
        }
        // Wider text is wider; the height is the size asked for.
        let (w1, h1) = text_size("10 m", 14.0);
        let (w2, h2) = text_size("100 m", 14.0);
        assert!(w2 > w1 && w1 > 14.0, "{w1} {w2}");
        assert_eq!((h1, h2), (14.0, 14.0));
    }
}
