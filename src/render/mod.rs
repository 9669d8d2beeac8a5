//! PNG rendering of a line map over its points, with a legend and a scale bar; the
//! grid's and the filter's pictures with their key ([`grid`]); the legend box
//! ([`legend`]) and the small raster toolkit they draw with ([`raster`]: font text,
//! anti-aliased lines, rectangles).
//!
//! Parameters ([`RenderConfig`]): scale `metres_per_pixel` (default 0.05),
//! `margin_px` (default 20), `line_width_px` (default 2, accepted 0.5-8), `max_pixels`
//! (default 50 M), `scale_bar` (default true), `legend` (default true), `text_px`
//! (default 14, accepted 6-64), `region` (default none).
//!
//! Algorithm:
//!
//! 1. Extent: `region` when given, else the map's [`robust_extent`]: the bounding box
//!    of the points and segment ends in the map's core, so that a few stray points far
//!    away do not shrink the building (what it leaves out is counted in the legend). The
//!    image is that box at `metres_per_pixel` plus `margin_px` on every side, and a
//!    strip below for the scale bar and the legend (sized in image pixels from
//!    `text_px`). Images above `max_pixels` are refused with [`Error::Limit`] before
//!    anything is allocated. Only what lies inside the box is drawn.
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
//! 5. Legend (bottom right, [`Legend`]): for a region, the box; method, segment count
//!    and total length, the key of the colours (a stroke per wall direction), the
//!    per-point error (mean, share within the cut-off) when known, the scale bar's
//!    length, and what lies outside the picture. A region's figures are the region's
//!    ([`Legend::in_region`]).
//!
//! Text is DejaVu Sans (bundled by the `dejavu` crate, so no system font is needed),
//! rasterised by `ab_glyph` at `text_px` image pixels whatever the map's scale.
//!
//! World y points up in the image: [`Frame::pixel_from_world`] flips y.

pub mod grid;
pub mod legend;
pub mod raster;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::geom::{Point2, segment_in_box};
use crate::point_map::PointMap;
use crate::segment::Segment;
pub use legend::{Legend, Row, direction_colour};
use legend::{draw_legend, legend_box, legend_height};
pub use raster::{draw_line, draw_text_px, fill_rect, text_size};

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

/// What the picture of a whole map leaves out ([`robust_extent`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Cut {
    /// Points outside the picture.
    pub points: u64,
    /// Segments with an end outside the picture (drawn cut at its edge, or not at all).
    pub segments: usize,
}

/// Below this many points every point counts: too few to tell strays from the map.
const ROBUST_MIN_POINTS: usize = 1000;
/// The share of points at each side of each axis that may lie beyond the core box.
const ROBUST_TAIL: f64 = 0.001;
/// Bins of the histograms the core box is read from.
const ROBUST_BINS: usize = 4096;

/// The box a picture of the whole map shows: [`extent`] of what lies in the map's core,
/// so that a few stray points far away (a reflection, a beam through a window) do not
/// shrink the building to a corner of a mostly empty image. The core: per axis, the
/// range holding all but 0.1 % of the points at each end (`ROBUST_TAIL`, read from a
/// histogram of 4,096 bins, so no copy of the points is made), widened on every
/// side by a tenth of its larger side plus 1 m. Points and segment ends inside the core
/// give the box; what lies outside is counted in the [`Cut`] (and named in the legend).
/// With fewer than 1,000 points (`ROBUST_MIN_POINTS`), or nothing outside, this is
/// [`extent`].
pub fn robust_extent(map: &PointMap, segments: &[Segment]) -> Option<(Point2, Point2, Cut)> {
    let (lo, hi) = extent(map, segments)?;
    let finite = || {
        map.points
            .iter()
            .filter(|p| p.x.is_finite() && p.y.is_finite())
    };
    let n = finite().count();
    if n < ROBUST_MIN_POINTS {
        return Some((lo, hi, Cut::default()));
    }
    let core_axis = |coord: fn(&Point2) -> f64, lo: f64, hi: f64| -> (f64, f64) {
        let w = (hi - lo) / ROBUST_BINS as f64;
        if !(w > 0.0 && w.is_finite()) {
            return (lo, hi);
        }
        let mut bins = vec![0u64; ROBUST_BINS];
        for p in finite() {
            let k = ((coord(p) - lo) / w) as usize;
            bins[k.min(ROBUST_BINS - 1)] += 1;
        }
        let tail = (ROBUST_TAIL * n as f64) as u64;
        let first = edge_bin(bins.iter(), tail);
        let last = ROBUST_BINS - 1 - edge_bin(bins.iter().rev(), tail);
        (lo + first as f64 * w, lo + (last + 1) as f64 * w)
    };
    let (x0, x1) = core_axis(|p| p.x, lo.x, hi.x);
    let (y0, y1) = core_axis(|p| p.y, lo.y, hi.y);
    let pad = 0.1 * (x1 - x0).max(y1 - y0) + 1.0;
    let core = [x0 - pad, y0 - pad, x1 + pad, y1 + pad];
    let inside = |p: &Point2| p.x >= core[0] && p.x <= core[2] && p.y >= core[1] && p.y <= core[3];
    // The bounding box of the points and whole segments inside the core.
    let mut bx: Option<(Point2, Point2)> = None;
    let mut grow = |p: Point2| {
        let (l, h) = bx.get_or_insert((p, p));
        *l = Point2::new(l.x.min(p.x), l.y.min(p.y));
        *h = Point2::new(h.x.max(p.x), h.y.max(p.y));
    };
    let (mut kept, mut whole) = (0usize, 0usize);
    for p in finite().filter(|p| inside(p)) {
        kept += 1;
        grow(*p);
    }
    for s in segments
        .iter()
        .filter(|s| inside(&s.start) && inside(&s.end))
    {
        whole += 1;
        grow(s.start);
        grow(s.end);
    }
    let (klo, khi) = bx.unwrap_or((lo, hi));
    let cut = Cut {
        points: (n - kept) as u64,
        segments: segments.len() - whole,
    };
    Some((klo, khi, cut))
}

/// The first bin (in the order of `bins`) where the count passes `tail`.
fn edge_bin<'a>(bins: impl Iterator<Item = &'a u64>, tail: u64) -> usize {
    let mut sum = 0;
    for (k, &c) in bins.enumerate() {
        sum += c;
        if sum > tail {
            return k;
        }
    }
    0
}

/// Renders points in light grey and segments in colour, with a scale bar and a legend
/// of the segments' count and length ([`Legend::of`]).
pub fn render(map: &PointMap, segments: &[Segment], cfg: &RenderConfig) -> Result<image::RgbImage> {
    render_with_legend(map, segments, cfg, &Legend::of(segments))
}

/// The rows of a map's legend box: the region when the picture is a crop, the legend's
/// lines with the key of the segments' colours after the segment count (when there are
/// segments), and what the picture leaves out.
pub(crate) fn map_rows(
    legend: &Legend,
    region: Option<[f64; 4]>,
    cut: Cut,
    scale_bar_m: Option<f64>,
) -> Vec<Row> {
    let mut rows = Vec::new();
    if let Some([x0, y0, x1, y1]) = region {
        rows.push(Row::Text(format!("region: {x0}, {y0} to {x1}, {y1} m")));
    }
    for line in legend.lines(scale_bar_m) {
        let segments_line = line.starts_with("segments:");
        rows.push(Row::Text(line));
        if segments_line && legend.segments > 0 {
            rows.push(Row::Directions);
        }
    }
    if cut != Cut::default() {
        rows.push(Row::Text(format!(
            "not drawn, far outside: {} points, {} segments",
            cut.points, cut.segments
        )));
    }
    rows
}

/// [`render`] with the given legend (drawn when `cfg.legend`). With `cfg.region` the
/// picture shows that box and the legend gives the box's figures
/// ([`Legend::in_region`]); without, the map's [`robust_extent`]. Points and segments are
/// drawn only inside the box shown (segments cut at its edge).
pub fn render_with_legend(
    map: &PointMap,
    segments: &[Segment],
    cfg: &RenderConfig,
    legend: &Legend,
) -> Result<image::RgbImage> {
    cfg.validate()?;
    let (view, cut) = match cfg.region {
        Some(r) => (r, Cut::default()),
        None => {
            let (lo, hi, cut) = robust_extent(map, segments).unwrap_or((
                Point2::origin(),
                Point2::origin(),
                Cut::default(),
            ));
            ([lo.x, lo.y, hi.x, hi.y], cut)
        }
    };
    let legend = match cfg.region {
        Some(r) => legend.in_region(r, &map.points, segments),
        None => legend.clone(),
    };
    // The strip below the map holds the scale bar (bottom left) and the legend (bottom
    // right); both are sized in image pixels, whatever the map's scale.
    let text_px = cfg.text_px;
    let bar_strip = SCALE_STRIP_PX.max(text_px.ceil() as u32 + 10);
    let rows = map_rows(&legend, cfg.region, cut, cfg.scale_bar.then_some(1.0)).len();
    let strip = match (cfg.legend, cfg.scale_bar) {
        (true, _) => bar_strip.max(legend_height(rows, text_px).ceil() as u32 + 8),
        (false, true) => bar_strip,
        (false, false) => 0,
    };
    let (lo, hi) = (Point2::new(view[0], view[1]), Point2::new(view[2], view[3]));
    let frame = Frame::fit(lo, hi, strip, cfg)?;
    let mut img = draw_points(&map.points, &frame, &view);

    // Segments, coloured by orientation: parallel walls share a colour, walls at right
    // angles get opposite ones, so a skewed duplicate or a kink stands out.
    for s in segments {
        let Some((t0, t1)) = segment_in_box(s.start, s.end, &view).filter(|(a, b)| a < b) else {
            continue;
        };
        let d = s.end - s.start;
        let a = frame.pixel_from_world(&(s.start + d * t0));
        let b = frame.pixel_from_world(&(s.start + d * t1));
        draw_line(
            &mut img,
            a,
            b,
            cfg.line_width_px,
            orientation_colour(s.line.alpha_rad),
        );
    }

    // The strip is cleared of what ran into it (a segment's round cap).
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
        let rows = map_rows(&legend, cfg.region, cut, cfg.scale_bar.then_some(bar_m));
        let rect = legend_box(frame.width, frame.height, &rows, text_px);
        draw_legend(&mut img, rect, &rows, text_px);
    }
    Ok(img)
}

/// The points inside the world box `view`, light grey on white in `frame`, a little
/// darker where many fall: hit counts in one flat buffer, then shaded.
fn draw_points(points: &[Point2], frame: &Frame, view: &[f64; 4]) -> image::RgbImage {
    let (w, h) = (frame.width as usize, frame.height as usize);
    let mut counts = vec![0u32; w * h];
    for p in points {
        if !(p.x >= view[0] && p.x <= view[2] && p.y >= view[1] && p.y <= view[3]) {
            continue;
        }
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
    image::RgbImage::from_raw(frame.width, frame.height, buf)
        .expect("buffer sized width * height * 3")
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
pub(crate) fn length_label(m: f64) -> String {
    if m >= 1.0 {
        format!("{} m", m.round() as u64)
    } else {
        let s = format!("{m:.3}");
        format!("{} m", s.trim_end_matches('0'))
    }
}

/// Draws a scale bar of `len_m` metres at the bottom left, labelled at `px` pixels.
pub(crate) fn draw_scale_bar(img: &mut image::RgbImage, frame: &Frame, len_m: f64, px: f64) {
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

#[cfg(test)]
mod tests {
    use super::legend::{LEGEND_LEADING, LEGEND_PAD};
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
            let bar = scale_bar_length(f64::from(img.width()) * cfg.metres_per_pixel / 5.0);
            let rows = map_rows(&legend, None, Cut::default(), Some(bar));
            let rect = legend_box(img.width(), img.height(), &rows, cfg.text_px);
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
        let rows = map_rows(&Legend::of(&[]), None, Cut::default(), None);
        let rect = legend_box(img.width(), img.height(), &rows, on.text_px);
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

    /// Three points 500 m away from a 10 m x 6 m building of 10,400 points: the picture shows the
    /// building and the legend counts the three; without them the picture is as wide.
    #[test]
    fn stray_far_points_do_not_shrink_the_building() {
        let mut map = box_map(10.0, 6.0);
        for _ in 0..12 {
            map.points.extend(box_map(10.0, 6.0).points);
        }
        let cfg = RenderConfig::default();
        let plain = render(&map, &[], &cfg).unwrap();
        let (_, _, cut) = robust_extent(&map, &[]).unwrap();
        assert_eq!(cut, Cut::default());
        map.points.extend([Point2::new(500.0, 500.0); 3]);
        let img = render(&map, &[], &cfg).unwrap();
        // As wide; taller by at most the legend's extra row.
        assert_eq!(img.width(), plain.width());
        let row = (LEGEND_LEADING * cfg.text_px).ceil() as u32 + 1;
        assert!(
            img.height() <= plain.height() + row,
            "{:?}",
            img.dimensions()
        );
        let (lo, hi, cut) = robust_extent(&map, &[]).unwrap();
        assert_eq!((cut.points, cut.segments), (3, 0), "{lo:?} {hi:?}");
        let rows = map_rows(&Legend::of(&[]), None, cut, None);
        assert_eq!(
            rows.last(),
            Some(&Row::Text(
                "not drawn, far outside: 3 points, 0 segments".into()
            ))
        );
        // Under a thousand points every point counts.
        let few = PointMap {
            points: vec![Point2::new(0.0, 0.0), Point2::new(500.0, 500.0)],
            scans: vec![],
        };
        assert_eq!(robust_extent(&few, &[]).unwrap().2, Cut::default());
    }

    /// A region crop draws the segments with a part inside the box, cut at its edge, and
    /// its legend counts exactly those.
    #[test]
    fn a_region_legend_counts_the_segments_drawn() {
        let segs = vec![
            segment_between(Point2::new(0.0, 0.0), Point2::new(10.0, 0.0)),
            segment_between(Point2::new(2.0, -3.0), Point2::new(2.0, 3.0)),
            segment_between(Point2::new(20.0, 0.0), Point2::new(23.0, 3.0)),
        ];
        let cfg = RenderConfig {
            region: Some([0.0, -2.0, 8.0, 2.0]),
            ..RenderConfig::default()
        };
        let img = render(&PointMap::default(), &segs, &cfg).unwrap();
        let shown = Legend::of(&segs).in_region([0.0, -2.0, 8.0, 2.0], &[], &segs);
        // The map part of the image, above the strip.
        let (lo, hi) = (Point2::new(0.0, -2.0), Point2::new(8.0, 2.0));
        let frame = Frame::fit(lo, hi, 0, &cfg).unwrap();
        let has = |c: [u8; 3], rows: std::ops::Range<u32>| {
            rows.into_iter()
                .any(|j| (0..img.width()).any(|i| img.get_pixel(i, j).0 == c))
        };
        let drawn = segs
            .iter()
            .filter(|s| has(orientation_colour(s.line.alpha_rad), 0..frame.height))
            .count();
        assert_eq!(shown.segments, 2);
        assert_eq!(drawn, shown.segments);
        assert!((shown.total_length_m - 12.0).abs() < 1e-9, "{shown:?}");
        // The vertical wall is cut at the box: nothing of it in the margin above y = 2 m.
        let top = frame.pixel_from_world(&Point2::new(2.0, 2.0)).1 as u32;
        assert!(!has(orientation_colour(segs[1].line.alpha_rad), 0..top - 2));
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
