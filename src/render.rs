//! PNG rendering of a line map over its points, and the small raster toolkit (bitmap
//! font, anti-aliased lines) the comparison plots share.
//!
//! Parameters ([`RenderConfig`]): scale `metres_per_pixel` (default 0.05),
//! `margin_px` (default 20), `line_width_px` (default 2, accepted 0.5-8), `max_pixels` (default 50 M),
//! `scale_bar` [true].
//!
//! Algorithm:
//!
//! 1. Extent: `region` when given, else the bounding box of the finite points and all
//!    segment end points; the image
//!    is that box at `metres_per_pixel` plus `margin_px` on every side (and a strip for
//!    the scale bar). Images above `max_pixels` are refused with [`Error::Limit`] before
//!    anything is allocated.
//! 2. Points: every point increments a counter in one flat `u32` buffer (no per-point
//!    allocation; 1.7 M points take milliseconds); hit pixels are light grey, a little
//!    darker where many points fall.
//! 3. Segments: drawn in a fixed 8-colour palette cycling by segment index (the map is
//!    sorted by start x, so index neighbours are mostly spatial neighbours and differ in
//!    colour). Each segment is an anti-aliased capsule: along the major axis, every
//!    pixel near the segment gets coverage `clamp(w/2 + 0.5 - d, 0, 1)` from the
//!    distance `d` of its centre to the segment (a box-filtered line, as Xiaolin Wu's
//!    for width 1, but for any width), blended over what is below.
//! 4. Scale bar: the length among 1-2-5 steps closest (in log) to a fifth of the image
//!    width, with end and middle ticks and a label in a hand-coded 5x7 bitmap font.
//!
//! World y points up in the image: [`Frame::pixel_from_world`] flips y.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::geom::Point2;
use crate::point_map::PointMap;
use crate::segment::Segment;

/// Parameters of the PNG rendering.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderConfig {
    /// Image scale, metres per pixel. Default 0.05.
    pub metres_per_pixel: f64,
    /// Blank border around the map's extent, pixels. Default 20.
    pub margin_px: u32,
    /// Width of the segment lines, pixels (0.5 to 8). Default 2.
    pub line_width_px: f64,
    /// Largest image accepted, pixels (width times height). Default 50,000,000.
    pub max_pixels: u64,
    /// Draw a scale bar below the map. Default true.
    pub scale_bar: bool,
    /// Render only this world box `[x0, y0, x1, y1]`, metres (points and segments outside
    /// are cut off). Default none: the whole map.
    pub region: Option<[f64; 4]>,
}

impl Default for RenderConfig {
    fn default() -> Self {
        RenderConfig {
            metres_per_pixel: 0.05,
            margin_px: 20,
            line_width_px: 2.0,
            max_pixels: 50_000_000,
            scale_bar: true,
            region: None,
        }
    }
}

impl RenderConfig {
    /// Checks every field: a positive scale, a line width from 0.5 to 8 px, a pixel
    /// budget of at least one, a region with `x0 < x1` and `y0 < y1`.
    pub(crate) fn validate(&self) -> Result<()> {
        let bad = |key: &str, want: &str, v: &dyn std::fmt::Display| {
            Err(Error::Config(format!(
                "render.{key} must be {want}, got {v}"
            )))
        };
        let mpp = self.metres_per_pixel;
        if !(mpp.is_finite() && mpp > 0.0) {
            return bad("metres_per_pixel", "> 0 (m per pixel)", &mpp);
        }
        let w = self.line_width_px;
        if !(0.5..=8.0).contains(&w) {
            return bad("line_width_px", "from 0.5 to 8 (pixels)", &w);
        }
        if self.max_pixels == 0 {
            return bad("max_pixels", "at least 1 (pixels)", &self.max_pixels);
        }
        if let Some([x0, y0, x1, y1]) = self.region {
            let finite = [x0, y0, x1, y1].iter().all(|v| v.is_finite());
            if !(finite && x0 < x1 && y0 < y1) {
                return bad(
                    "region",
                    "finite [x0, y0, x1, y1] with x0 < x1 and y0 < y1 (m)",
                    &format!("[{x0}, {y0}, {x1}, {y1}]"),
                );
            }
        }
        Ok(())
    }
}

/// The colour of a segment whose normal points at `alpha_rad`: the direction modulo 180
/// degrees, doubled, as the hue of a saturated, fairly dark colour (value 0.8).
pub fn orientation_colour(alpha_rad: f64) -> [u8; 3] {
    let d = alpha_rad.rem_euclid(std::f64::consts::PI) / std::f64::consts::PI; // 0..1
    let h = 6.0 * d;
    let (sat, val) = (0.9, 0.8);
    let c = val * sat;
    let x = c * (1.0 - ((h % 2.0) - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = val - c;
    [r, g, b].map(|v| ((v + m) * 255.0).round() as u8)
}

/// The segment palette (Tableau-like, dark enough on white), cycled by segment index.
pub const PALETTE: [[u8; 3]; 8] = [
    [31, 119, 180],
    [214, 39, 40],
    [44, 160, 44],
    [148, 103, 189],
    [255, 127, 14],
    [23, 170, 190],
    [227, 119, 194],
    [140, 86, 75],
];

/// Height of the strip below the map that holds the scale bar, pixels.
const SCALE_STRIP_PX: u32 = 24;

/// The mapping from world metres to image pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// World x at the left edge of the extent, metres.
    pub x0_m: f64,
    /// World y at the top edge of the extent, metres.
    pub y1_m: f64,
    /// Metres per pixel.
    pub metres_per_pixel: f64,
    /// Margin, pixels.
    pub margin_px: f64,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

impl Frame {
    /// The frame of the world box `lo`-`hi` at `cfg`'s scale, with `extra_bottom_px`
    /// below the bottom margin. [`Error::Limit`] above `cfg.max_pixels`.
    pub fn fit(lo: Point2, hi: Point2, extra_bottom_px: u32, cfg: &RenderConfig) -> Result<Frame> {
        if !(cfg.metres_per_pixel.is_finite() && cfg.metres_per_pixel > 0.0) {
            return Err(Error::Config(format!(
                "render.metres_per_pixel must be positive, got {}",
                cfg.metres_per_pixel
            )));
        }
        let margin = f64::from(cfg.margin_px);
        let w = ((hi.x - lo.x) / cfg.metres_per_pixel).ceil() + 2.0 * margin + 1.0;
        let h = ((hi.y - lo.y) / cfg.metres_per_pixel).ceil()
            + 2.0 * margin
            + 1.0
            + f64::from(extra_bottom_px);
        let pixels = w * h;
        if !(pixels.is_finite() && pixels <= cfg.max_pixels as f64) || w > 1e9 || h > 1e9 {
            return Err(Error::Limit {
                what: "rendered image pixels",
                got: if pixels.is_finite() {
                    pixels as u64
                } else {
                    u64::MAX
                },
                limit: cfg.max_pixels,
                setting: "render.max_pixels or render.metres_per_pixel",
            });
        }
        Ok(Frame {
            x0_m: lo.x,
            y1_m: hi.y,
            metres_per_pixel: cfg.metres_per_pixel,
            margin_px: margin,
            width: w as u32,
            height: h as u32,
        })
    }

    /// Continuous pixel coordinates `(column, row)` of a world point; pixel `(i, j)`
    /// covers `[i, i+1) x [j, j+1)`. World y up is image up.
    pub fn pixel_from_world(&self, p: &Point2) -> (f64, f64) {
        (
            self.margin_px + (p.x - self.x0_m) / self.metres_per_pixel,
            self.margin_px + (self.y1_m - p.y) / self.metres_per_pixel,
        )
    }
}

/// Bounding box of the finite points and segment end points; `None` when there are none.
pub fn extent(map: &PointMap, segments: &[Segment]) -> Option<(Point2, Point2)> {
    let mut lo = Point2::new(f64::INFINITY, f64::INFINITY);
    let mut hi = Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
    let ends = segments.iter().flat_map(|s| [&s.start, &s.end]);
    for p in map.points.iter().chain(ends) {
        if p.x.is_finite() && p.y.is_finite() {
            lo.x = lo.x.min(p.x);
            lo.y = lo.y.min(p.y);
            hi.x = hi.x.max(p.x);
            hi.y = hi.y.max(p.y);
        }
    }
    (lo.x <= hi.x).then_some((lo, hi))
}

/// Renders points in light grey and segments in colour, with a scale bar.
pub fn render(map: &PointMap, segments: &[Segment], cfg: &RenderConfig) -> Result<image::RgbImage> {
    if !(cfg.line_width_px >= 0.5 && cfg.line_width_px <= 8.0) {
        return Err(Error::Config(format!(
            "render.line_width_px must be within 0.5..=8, got {}",
            cfg.line_width_px
        )));
    }
    let (lo, hi) = match cfg.region {
        Some([x0, y0, x1, y1]) => {
            if !([x0, y0, x1, y1].iter().all(|v| v.is_finite()) && x1 > x0 && y1 > y0) {
                return Err(Error::Config(format!(
                    "render.region must be finite [x0, y0, x1, y1] with x1 > x0 and y1 > y0, \
                     got [{x0}, {y0}, {x1}, {y1}]"
                )));
            }
            (Point2::new(x0, y0), Point2::new(x1, y1))
        }
        None => extent(map, segments).unwrap_or((Point2::origin(), Point2::origin())),
    };
    let strip = if cfg.scale_bar { SCALE_STRIP_PX } else { 0 };
    let frame = Frame::fit(lo, hi, strip, cfg)?;
    let (w, h) = (frame.width as usize, frame.height as usize);

    // Points: hit counts in one flat buffer, then shaded.
    let mut counts = vec![0u32; w * h];
    for p in &map.points {
        let (px, py) = frame.pixel_from_world(p);
        if px >= 0.0 && py >= 0.0 && px < w as f64 && py < h as f64 {
            let k = py as usize * w + px as usize;
            counts[k] = counts[k].saturating_add(1);
        }
    }
    let mut buf = vec![255u8; w * h * 3];
    for (k, &c) in counts.iter().enumerate() {
        if c > 0 {
            // 1 hit: 150; darker by 15 per doubling, down to 60: dark enough beside the
            // segments to judge the fit.
            let g = (150.0 - 15.0 * f64::from(c).log2()).max(60.0) as u8;
            buf[3 * k..3 * k + 3].copy_from_slice(&[g, g, g]);
        }
    }
    drop(counts);
    let mut img = image::RgbImage::from_raw(frame.width, frame.height, buf)
        .expect("buffer sized width * height * 3");

    // Segments, coloured by orientation: parallel walls share a colour, walls at right
    // angles get opposite ones, so a skewed duplicate or a kink stands out.
    for s in segments {
        let a = frame.pixel_from_world(&s.start);
        let b = frame.pixel_from_world(&s.end);
        draw_line(
            &mut img,
            a,
            b,
            cfg.line_width_px,
            orientation_colour(s.line.alpha_rad),
        );
    }

    if cfg.scale_bar {
        draw_scale_bar(&mut img, &frame);
    }
    Ok(img)
}

/// The scale-bar length: among 1-2-5 steps, the one closest in log to `target_m`.
pub fn scale_bar_length(target_m: f64) -> f64 {
    let target = target_m.max(1e-6);
    let mut best = 1.0;
    let mut best_err = f64::INFINITY;
    for e in -3..=5 {
        for m in [1.0, 2.0, 5.0] {
            let v = m * 10f64.powi(e);
            let err = (v / target).ln().abs();
            if err < best_err {
                best_err = err;
                best = v;
            }
        }
    }
    best
}

/// Formats a length for the scale-bar label: `"5 m"`, `"0.5 m"`, `"20 m"`.
fn length_label(m: f64) -> String {
    if m >= 1.0 {
        format!("{} m", m.round() as u64)
    } else {
        let s = format!("{m:.3}");
        format!("{} m", s.trim_end_matches('0'))
    }
}

fn draw_scale_bar(img: &mut image::RgbImage, frame: &Frame) {
    let width_m = f64::from(frame.width) * frame.metres_per_pixel;
    let len_m = scale_bar_length(width_m / 5.0);
    let len_px = (len_m / frame.metres_per_pixel).round();
    let x0 = frame.margin_px.max(4.0);
    let y = f64::from(frame.height) - 8.0;
    let black = [0, 0, 0];
    fill_rect(img, x0, y - 1.0, len_px + 1.0, 2.0, black);
    for k in 0..=2 {
        let tx = x0 + len_px * f64::from(k) / 2.0;
        let th = if k == 1 { 4.0 } else { 7.0 };
        fill_rect(img, tx, y - th, 1.0, th, black);
    }
    draw_text(
        img,
        (x0 + len_px + 6.0) as i64,
        (y - 7.0) as i64,
        &length_label(len_m),
        1,
        black,
    );
}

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

/// Glyph width plus spacing of the bitmap font at scale 1, pixels.
pub const GLYPH_ADVANCE: i64 = 6;
/// Glyph height of the bitmap font at scale 1, pixels.
pub const GLYPH_HEIGHT: i64 = 7;

/// The 5x7 bitmap glyph of `ch`: seven rows, bit 4 the leftmost pixel. Digits, upper
/// case, lower-case `m`, `s`, `c` (for units), and `. - : / % ( ) _ , + = ' '`; other
/// lower-case letters use their upper-case glyph, anything else is `?`.
pub fn glyph(ch: char) -> [u8; 7] {
    match ch {
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        'm' => [0x00, 0x00, 0x1A, 0x15, 0x15, 0x11, 0x11],
        's' => [0x00, 0x00, 0x0E, 0x10, 0x0E, 0x01, 0x1E],
        'c' => [0x00, 0x00, 0x0E, 0x10, 0x10, 0x11, 0x0E],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        ':' => [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00],
        '/' => [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00],
        '%' => [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        '_' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F],
        ',' => [0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08],
        '+' => [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00],
        '=' => [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00],
        ' ' => [0; 7],
        c if c.is_ascii_lowercase() => glyph(c.to_ascii_uppercase()),
        _ => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x00, 0x04],
    }
}

/// Width of `text` in the bitmap font at `scale`, pixels.
pub fn text_width(text: &str, scale: u32) -> i64 {
    let n = text.chars().count() as i64;
    (n * GLYPH_ADVANCE - 1).max(0) * i64::from(scale)
}

/// Draws `text` with its top-left corner at `(x, y)` in the 5x7 bitmap font, each font
/// pixel a `scale` x `scale` block (clipped at the image border).
pub fn draw_text(img: &mut image::RgbImage, x: i64, y: i64, text: &str, scale: u32, c: [u8; 3]) {
    let s = i64::from(scale.max(1));
    for (k, ch) in text.chars().enumerate() {
        let gx = x + k as i64 * GLYPH_ADVANCE * s;
        for (row, bits) in glyph(ch).iter().enumerate() {
            for col in 0..5 {
                if bits & (0x10 >> col) != 0 {
                    let px = gx + col * s;
                    let py = y + row as i64 * s;
                    fill_rect(img, px as f64, py as f64, s as f64, s as f64, c);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::segment_between;

    fn is_white(p: &image::Rgb<u8>) -> bool {
        p.0 == [255, 255, 255]
    }

    #[test]
    fn size_follows_extent_and_scale() {
        let map = PointMap {
            points: vec![Point2::new(0.0, 0.0), Point2::new(10.0, 5.0)],
            scans: vec![],
        };
        let cfg = RenderConfig {
            metres_per_pixel: 0.1,
            margin_px: 10,
            scale_bar: false,
            ..RenderConfig::default()
        };
        let img = render(&map, &[], &cfg).unwrap();
        assert_eq!(img.width(), 100 + 20 + 1);
        assert_eq!(img.height(), 50 + 20 + 1);
        // The point at (0, 0) is bottom-left, (10, 5) top-right: y up is image up.
        assert!(!is_white(img.get_pixel(10, 60)));
        assert!(!is_white(img.get_pixel(110, 10)));
        assert!(is_white(img.get_pixel(10, 10)));
    }

    #[test]
    fn segments_are_coloured_and_antialiased() {
        let map = PointMap::default();
        let segs = vec![segment_between(
            Point2::new(0.0, 0.0),
            Point2::new(10.0, 3.0),
        )];
        let cfg = RenderConfig {
            line_width_px: 2.0,
            scale_bar: false,
            ..RenderConfig::default()
        };
        let img = render(&map, &segs, &cfg).unwrap();
        let mut full = 0;
        let mut partial = 0;
        for p in img.pixels() {
            if p.0 == orientation_colour(segs[0].line.alpha_rad) {
                full += 1;
            } else if !is_white(p) {
                partial += 1;
            }
        }
        assert!(full > 20, "{full}");
        assert!(
            partial > 100,
            "anti-aliasing leaves partly covered pixels: {partial}"
        );
    }

    #[test]
    fn oversized_image_is_a_limit_error() {
        let map = PointMap {
            points: vec![Point2::new(0.0, 0.0), Point2::new(10_000.0, 10_000.0)],
            scans: vec![],
        };
        let err = render(&map, &[], &RenderConfig::default()).unwrap_err();
        assert!(matches!(err, Error::Limit { .. }), "{err}");
    }

    #[test]
    fn scale_bar_lengths_are_round() {
        assert_eq!(scale_bar_length(4.4), 5.0);
        assert_eq!(scale_bar_length(1.3), 1.0);
        assert_eq!(scale_bar_length(17.0), 20.0);
        assert_eq!(length_label(0.5), "0.5 m");
        assert_eq!(length_label(20.0), "20 m");
    }

    #[test]
    fn text_draws_pixels() {
        let mut img = image::RgbImage::from_pixel(40, 10, image::Rgb([255, 255, 255]));
        draw_text(&mut img, 1, 1, "10 m", 1, [0, 0, 0]);
        let dark = img.pixels().filter(|p| p.0 == [0, 0, 0]).count();
        // '1' has 10 pixels, '0' 19, 'm' 13.
        assert_eq!(dark, 10 + 19 + 13);
        assert_eq!(text_width("10 m", 1), 23);
    }
}
