//! PNG rendering of a line map over its points, with a legend and a scale bar, and the
//! small raster toolkit it draws with (font text, anti-aliased lines, rectangles).
//!
//! Parameters ([`RenderConfig`]): scale `metres_per_pixel` (default 0.05),
//! `margin_px` (default 20), `line_width_px` (default 2, accepted 0.5-8), `max_pixels`
//! (default 50 M), `scale_bar` (default true), `legend` (default true), `text_px`
//! (default 14, accepted 6-64), `region` (default none).
//!
//! Algorithm:
//!
//! 1. Extent: `region` when given, else the bounding box of the finite points and all
//!    segment end points; the image is that box at `metres_per_pixel` plus `margin_px`
//!    on every side, and a strip below for the scale bar and the legend (sized in image
//!    pixels from `text_px`). Images above `max_pixels` are refused with
//!    [`Error::Limit`] before anything is allocated.
//! 2. Points: every point increments a counter in one flat `u32` buffer (no per-point
//!    allocation; 1.7 M points take milliseconds); hit pixels are light grey, a little
//!    darker where many points fall.
//! 3. Segments: coloured by orientation ([`orientation_colour`]: parallel walls share a
//!    colour). Each segment is an anti-aliased capsule: along the major axis, every
//!    pixel near the segment gets coverage `clamp(w/2 + 0.5 - d, 0, 1)` from the
//!    distance `d` of its centre to the segment (a box-filtered line, as Xiaolin Wu's
//!    for width 1, but for any width), blended over what is below.
//! 4. Scale bar (bottom left): the length among 1-2-5 steps closest (in log) to a fifth
//!    of the image width, with end and middle ticks and its length as a label.
//! 5. Legend (bottom right, [`Legend`]): method, segment count and total length, the
//!    per-point error (mean, share within the cut-off) when known, the scale bar's
//!    length.
//!
//! Text is DejaVu Sans (bundled by the `dejavu` crate, so no system font is needed),
//! rasterised by `ab_glyph` at `text_px` image pixels whatever the map's scale; each
//! glyph's antialiased coverage is blended over the image.
//!
//! World y points up in the image: [`Frame::pixel_from_world`] flips y.

use std::sync::OnceLock;

use ab_glyph::{Font, FontRef, Glyph, GlyphId, PxScale, ScaleFont, point};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::geom::Point2;
use crate::point_map::PointMap;
use crate::report::{ErrorStats, ReportConfig};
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
    /// Size of the legend's and the scale bar's text, image pixels (ascent minus
    /// descent; 6 to 64), the same on any map. Default 14.
    pub text_px: f64,
    /// Draw the legend box (method, segments, length, error, scale) below the map, at
    /// the bottom right. Default true.
    pub legend: bool,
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
            text_px: 14.0,
            legend: true,
        }
    }
}

impl RenderConfig {
    /// Checks every field: a positive scale, a line width from 0.5 to 8 px, a text size
    /// from 6 to 64 px, a pixel budget of at least one, a region with `x0 < x1` and `y0 < y1`.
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
        let t = self.text_px;
        if !(6.0..=64.0).contains(&t) {
            return bad("text_px", "from 6 to 64 (pixels)", &t);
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

/// Renders points in light grey and segments in colour, with a scale bar and a legend
/// of the segments' count and length ([`Legend::of`]).
pub fn render(map: &PointMap, segments: &[Segment], cfg: &RenderConfig) -> Result<image::RgbImage> {
    render_with_legend(map, segments, cfg, &Legend::of(segments))
}

/// [`render`] with the given legend (drawn when `cfg.legend`).
pub fn render_with_legend(
    map: &PointMap,
    segments: &[Segment],
    cfg: &RenderConfig,
    legend: &Legend,
) -> Result<image::RgbImage> {
    cfg.validate()?;
    let (lo, hi) = match cfg.region {
        Some([x0, y0, x1, y1]) => (Point2::new(x0, y0), Point2::new(x1, y1)),
        None => extent(map, segments).unwrap_or((Point2::origin(), Point2::origin())),
    };
    // The strip below the map holds the scale bar (bottom left) and the legend (bottom
    // right); both are sized in image pixels, whatever the map's scale.
    let text_px = cfg.text_px;
    let bar_strip = SCALE_STRIP_PX.max(text_px.ceil() as u32 + 10);
    let legend_lines = legend.lines(cfg.scale_bar.then_some(1.0)).len();
    let strip = match (cfg.legend, cfg.scale_bar) {
        (true, _) => bar_strip.max(legend_height(legend_lines, text_px).ceil() as u32 + 8),
        (false, true) => bar_strip,
        (false, false) => 0,
    };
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

    // The strip is cleared of what a region left outside itself (segments running on).
    let strip_top = f64::from(frame.height - strip);
    fill_rect(
        &mut img,
        0.0,
        strip_top,
        f64::from(frame.width),
        f64::from(strip),
        [255; 3],
    );
    let bar_m = scale_bar_length(f64::from(frame.width) * frame.metres_per_pixel / 5.0);
    if cfg.scale_bar {
        draw_scale_bar(&mut img, &frame, bar_m, text_px);
    }
    if cfg.legend {
        let lines = legend.lines(cfg.scale_bar.then_some(bar_m));
        let rect = legend_box(frame.width, frame.height, &lines, text_px);
        draw_legend(&mut img, rect, &lines, text_px);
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

/// Draws a scale bar of `len_m` metres at the bottom left, labelled at `px` pixels.
fn draw_scale_bar(img: &mut image::RgbImage, frame: &Frame, len_m: f64, px: f64) {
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
    // The label's baseline (about 0.8 of the line below its top) at the bar's bottom.
    let top = (y + 1.0 - 0.8 * px).round();
    draw_text_px(img, x0 + len_px + 6.0, top, &length_label(len_m), px, black);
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

/// What the legend box of a map PNG says (its scale-bar line is added by the renderer).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Legend {
    /// The extraction method that made the map, when known.
    pub method: Option<String>,
    /// Number of segments.
    pub segments: usize,
    /// Total segment length, metres.
    pub total_length_m: f64,
    /// Sack & Burgard's per-point error of the map against the drawn points, when
    /// known.
    pub error: Option<ErrorStats>,
}

impl Legend {
    /// The legend of `segments` alone: count and length, no method or error.
    pub fn of(segments: &[Segment]) -> Legend {
        Legend {
            method: None,
            segments: segments.len(),
            // `abs`: the sum of no lengths is -0.0, shown as "-0.0 m".
            total_length_m: crate::segment::total_length(segments).abs(),
            error: None,
        }
    }

    /// The legend of `segments` made by `method`, with the per-point error measured
    /// against `points` under `report` (as `linemap build` measures it).
    pub fn measured(
        method: Option<&str>,
        segments: &[Segment],
        points: &[Point2],
        report: &ReportConfig,
    ) -> Legend {
        Legend {
            method: method.map(str::to_string),
            error: Some(crate::report::evaluate(points, segments, report)),
            ..Legend::of(segments)
        }
    }

    /// The legend's lines, the scale bar's length last when there is one.
    pub fn lines(&self, scale_bar_m: Option<f64>) -> Vec<String> {
        let mut lines = Vec::new();
        if let Some(m) = &self.method {
            lines.push(format!("method: {m}"));
        }
        lines.push(format!(
            "segments: {} ({:.1} m)",
            self.segments, self.total_length_m
        ));
        if let Some(e) = self.error.as_ref().filter(|e| e.points > 0) {
            // In centimetres, as the summary line says it.
            lines.push(format!(
                "error: mean {:.2} cm, {} within {}",
                e.mean_m * 100.0,
                crate::report::percent(e.fraction_within),
                length_label(e.max_distance_m)
            ));
        }
        if let Some(m) = scale_bar_m {
            lines.push(format!("scale bar: {}", length_label(m)));
        }
        lines
    }
}

/// Padding inside the legend box, in units of the text size.
const LEGEND_PAD: f64 = 0.5;
/// Line spacing of the legend, in units of the text size.
const LEGEND_LEADING: f64 = 1.2;

/// Height of the legend box of `n` lines at `px` pixels, pixels.
fn legend_height(n: usize, px: f64) -> f64 {
    (2.0 * LEGEND_PAD + LEGEND_LEADING * n as f64) * px
}

/// The legend box `(x, y, width, height)` of `lines` in the bottom-right corner of a
/// `width` x `height` image, pixels (in the strip below the map, see [`render`]).
pub(crate) fn legend_box(width: u32, height: u32, lines: &[String], px: f64) -> [f64; 4] {
    let text_w = lines.iter().map(|l| text_size(l, px).0).fold(0.0, f64::max);
    let (w, h) = (
        (text_w + 2.0 * LEGEND_PAD * px).ceil(),
        legend_height(lines.len(), px).ceil(),
    );
    let gap = 4.0;
    [
        (f64::from(width) - w - gap).max(0.0),
        (f64::from(height) - h - gap).max(0.0),
        w,
        h,
    ]
}

/// Draws the legend box: a white box with a grey border and the lines in black.
fn draw_legend(img: &mut image::RgbImage, rect: [f64; 4], lines: &[String], px: f64) {
    let [x, y, w, h] = rect;
    let grey = [120, 120, 120];
    fill_rect(img, x, y, w, h, grey);
    fill_rect(img, x + 1.0, y + 1.0, w - 2.0, h - 2.0, [255, 255, 255]);
    for (k, l) in lines.iter().enumerate() {
        let ty = y + LEGEND_PAD * px + LEGEND_LEADING * px * k as f64 + 0.1 * px;
        draw_text_px(
            img,
            (x + LEGEND_PAD * px).round(),
            ty.round(),
            l,
            px,
            [0, 0, 0],
        );
    }
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::segment::segment_between;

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
            legend: false,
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
            legend: false,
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

    /// Pixels darker than any point shade (60) in all channels: text and the scale bar.
    fn is_dark(p: &image::Rgb<u8>) -> bool {
        p.0.iter().all(|&v| v < 50)
    }

    /// Rows `(first, last)` holding dark pixels inside `rect`, if any.
    fn dark_rows(img: &image::RgbImage, rect: [f64; 4]) -> Option<(u32, u32)> {
        let [x, y, w, h] = rect.map(|v| v as u32);
        let rows: Vec<u32> = (y..y + h)
            .filter(|&j| (x..x + w).any(|i| is_dark(img.get_pixel(i, j))))
            .collect();
        Some((*rows.first()?, *rows.last()?))
    }

    /// A map of points along the border of a `w` x `h` metre box.
    fn box_map(w: f64, h: f64) -> PointMap {
        let n = 400;
        let points = (0..n)
            .flat_map(|k| {
                let t = k as f64 / n as f64;
                [Point2::new(t * w, 0.0), Point2::new(t * w, h)]
            })
            .collect();
        PointMap {
            points,
            scans: vec![],
        }
    }

    /// The legend's first line is as tall on a 10 m map as on a 240 m one (5,000 px).
    #[test]
    fn text_height_is_fixed_in_pixels() {
        let cfg = RenderConfig::default();
        let legend = Legend {
            method: Some("offline".into()),
            segments: 12,
            total_length_m: 345.6,
            error: None,
        };
        let mut heights = Vec::new();
        for w in [10.0, 240.0] {
            let img = render_with_legend(&box_map(w, 6.0), &[], &cfg, &legend).unwrap();
            let lines = legend.lines(Some(scale_bar_length(
                f64::from(img.width()) * cfg.metres_per_pixel / 5.0,
            )));
            let rect = legend_box(img.width(), img.height(), &lines, cfg.text_px);
            // The first line only: the box's top padding plus one line.
            let first = [
                rect[0],
                rect[1],
                rect[2],
                (LEGEND_PAD + LEGEND_LEADING) * cfg.text_px,
            ];
            let (a, b) = dark_rows(&img, first).expect("the legend's first line is drawn");
            heights.push(b - a + 1);
        }
        assert_eq!(heights[0], heights[1], "{heights:?}");
        // "method: offline" spans an ascender's height, about 0.65 of the line height.
        let h = f64::from(heights[0]);
        assert!(
            h >= 0.6 * cfg.text_px && h <= cfg.text_px,
            "{heights:?} for {} px text",
            cfg.text_px
        );
    }

    #[test]
    fn legend_text_is_drawn_only_when_on() {
        let map = box_map(10.0, 6.0);
        let on = RenderConfig {
            scale_bar: false,
            ..RenderConfig::default()
        };
        let img = render(&map, &[], &on).unwrap();
        let lines = Legend::of(&[]).lines(None);
        let rect = legend_box(img.width(), img.height(), &lines, on.text_px);
        let [x, y, w, h] = rect.map(|v| v as u32);
        let inside = (y..y + h)
            .flat_map(|j| (x..x + w).map(move |i| (i, j)))
            .filter(|&(i, j)| is_dark(img.get_pixel(i, j)))
            .count();
        assert!(inside > 50, "dark pixels in the legend box: {inside}");
        let off = RenderConfig {
            legend: false,
            ..on
        };
        let img = render(&map, &[], &off).unwrap();
        assert_eq!(img.pixels().filter(|p| is_dark(p)).count(), 0);
    }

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

    #[test]
    fn legend_lines_say_what_is_known() {
        let e = ErrorStats {
            points: 100,
            points_within: 97,
            fraction_within: 0.97,
            mean_m: 0.0123,
            max_distance_m: 1.0,
            ..ErrorStats::default()
        };
        let l = Legend {
            method: Some("em".into()),
            segments: 3,
            total_length_m: 12.34,
            error: Some(e),
        };
        assert_eq!(
            l.lines(Some(5.0)),
            [
                "method: em",
                "segments: 3 (12.3 m)",
                "error: mean 1.23 cm, 97.0 % within 1 m",
                "scale bar: 5 m",
            ]
        );
        assert_eq!(Legend::of(&[]).lines(None), ["segments: 0 (0.0 m)"]);
    }

    #[test]
    fn bad_text_size_is_a_config_error() {
        let cfg = RenderConfig {
            text_px: 2.0,
            ..RenderConfig::default()
        };
        let err = render(&PointMap::default(), &[], &cfg).unwrap_err();
        assert!(err.to_string().contains("render.text_px"), "{err}");
    }
}
