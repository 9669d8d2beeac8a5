//! The legend box of the pictures: rows of text, rows with a colour swatch (the grid and
//! filter pictures' key) and the key of the segments' colours (a short stroke for each of
//! four wall directions, in the colour a wall of that direction gets), drawn in a white
//! box with a grey border at the bottom right of the strip below the picture.
//!
//! A map's legend ([`Legend`]) gives the method, the segments' count and length, the
//! per-point error when known and the scale bar's length. For a `region` crop the figures
//! are the region's ([`Legend::in_region`]): the segments with a part inside the box, the
//! length of those parts, the error of the points inside it.

use super::raster::{draw_line, draw_text_px, fill_rect, text_size};
use super::{length_label, orientation_colour};
use crate::geom::{Point2, segment_in_box};
use crate::report::{ErrorStats, ReportConfig};
use crate::segment::Segment;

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

    /// This legend for what the world box `[x0, y0, x1, y1]` shows: the segments with a
    /// part inside it (what the crop draws) and the length of those parts; when the
    /// error is known, the error of the points inside the box against every segment
    /// (a point's nearest wall may lie outside), under the same cut-off.
    pub fn in_region(&self, bx: [f64; 4], points: &[Point2], segments: &[Segment]) -> Legend {
        let parts: Vec<f64> = segments
            .iter()
            .filter_map(|s| {
                let (t0, t1) = segment_in_box(s.start, s.end, &bx).filter(|(a, b)| a < b)?;
                Some((t1 - t0) * (s.end - s.start).norm())
            })
            .collect();
        let error = self.error.as_ref().map(|e| {
            let inside: Vec<Point2> = points
                .iter()
                .filter(|p| p.x >= bx[0] && p.x <= bx[2] && p.y >= bx[1] && p.y <= bx[3])
                .copied()
                .collect();
            let cfg = ReportConfig {
                max_distance_m: e.max_distance_m,
            };
            crate::report::evaluate(&inside, segments, &cfg)
        });
        Legend {
            method: self.method.clone(),
            segments: parts.len(),
            total_length_m: parts.iter().sum::<f64>().abs(),
            error,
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

/// One row of a legend box.
#[derive(Debug, Clone, PartialEq)]
pub enum Row {
    /// A line of text.
    Text(String),
    /// A square of a colour, then its meaning.
    Swatch([u8; 3], String),
    /// The key of the segments' colours: "colour: wall direction" and a stroke for each
    /// of four directions in the colour of a wall running that way.
    Directions,
}

/// The text of the [`Row::Directions`] row, before its strokes.
const DIRECTIONS_TEXT: &str = "colour: wall direction";
/// The directions of the key's strokes, degrees from the image's x axis.
const KEY_DIRECTIONS_DEG: [f64; 4] = [0.0, 45.0, 90.0, 135.0];

/// The colour of a wall running at `deg` degrees: the colour of its normal.
pub fn direction_colour(deg: f64) -> [u8; 3] {
    orientation_colour((deg + 90.0).to_radians())
}

/// Padding inside the legend box, in units of the text size.
pub(super) const LEGEND_PAD: f64 = 0.5;
/// Line spacing of the legend, in units of the text size.
pub(super) const LEGEND_LEADING: f64 = 1.2;

/// Height of the legend box of `n` rows at `px` pixels, pixels.
pub(super) fn legend_height(n: usize, px: f64) -> f64 {
    (2.0 * LEGEND_PAD + LEGEND_LEADING * n as f64) * px
}

/// The width of a row at `px` pixels, pixels.
fn row_width(row: &Row, px: f64) -> f64 {
    match row {
        Row::Text(t) => text_size(t, px).0,
        Row::Swatch(_, t) => 1.5 * px + text_size(t, px).0,
        Row::Directions => {
            text_size(DIRECTIONS_TEXT, px).0 + 0.5 * px + 1.5 * px * KEY_DIRECTIONS_DEG.len() as f64
        }
    }
}

/// The legend box `(x, y, width, height)` of `rows` in the bottom-right corner of a
/// `width` x `height` image, pixels (in the strip below the picture).
pub(crate) fn legend_box(width: u32, height: u32, rows: &[Row], px: f64) -> [f64; 4] {
    let text_w = rows.iter().map(|r| row_width(r, px)).fold(0.0, f64::max);
    let (w, h) = (
        (text_w + 2.0 * LEGEND_PAD * px).ceil(),
        legend_height(rows.len(), px).ceil(),
    );
    let gap = 4.0;
    [
        (f64::from(width) - w - gap).max(0.0),
        (f64::from(height) - h - gap).max(0.0),
        w,
        h,
    ]
}

/// Draws the legend box: a white box with a grey border and the rows in black.
pub(super) fn draw_legend(img: &mut image::RgbImage, rect: [f64; 4], rows: &[Row], px: f64) {
    let [x, y, w, h] = rect;
    let grey = [120, 120, 120];
    fill_rect(img, x, y, w, h, grey);
    fill_rect(img, x + 1.0, y + 1.0, w - 2.0, h - 2.0, [255, 255, 255]);
    let black = [0, 0, 0];
    let tx = (x + LEGEND_PAD * px).round();
    for (k, row) in rows.iter().enumerate() {
        let ty = (y + LEGEND_PAD * px + LEGEND_LEADING * px * k as f64 + 0.1 * px).round();
        match row {
            Row::Text(t) => draw_text_px(img, tx, ty, t, px, black),
            Row::Swatch(c, t) => {
                fill_rect(img, tx, ty, px, px, grey);
                fill_rect(img, tx + 1.0, ty + 1.0, px - 2.0, px - 2.0, *c);
                draw_text_px(img, tx + 1.5 * px, ty, t, px, black);
            }
            Row::Directions => {
                draw_text_px(img, tx, ty, DIRECTIONS_TEXT, px, black);
                let x0 = tx + text_size(DIRECTIONS_TEXT, px).0 + 0.5 * px;
                let (cy, r) = (ty + 0.5 * px, 0.5 * px);
                for (k, deg) in KEY_DIRECTIONS_DEG.iter().enumerate() {
                    let cx = x0 + 1.5 * px * k as f64 + 0.75 * px;
                    let (s, c) = deg.to_radians().sin_cos();
                    // Image y points down: a stroke rising to the right has -s.
                    let (a, b) = ((cx - r * c, cy + r * s), (cx + r * c, cy - r * s));
                    draw_line(img, a, b, (px / 7.0).max(2.0), direction_colour(*deg));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segment::segment_between;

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

    /// A region's legend counts the segments with a part inside the box and the length
    /// of those parts; its error is that of the points inside.
    #[test]
    fn a_region_legend_gives_the_region_figures() {
        let segs = vec![
            segment_between(Point2::new(0.0, 0.0), Point2::new(10.0, 0.0)),
            segment_between(Point2::new(0.0, 5.0), Point2::new(10.0, 5.0)),
            segment_between(Point2::new(20.0, 0.0), Point2::new(20.0, 5.0)),
        ];
        let points: Vec<Point2> = (0..100)
            .map(|k| Point2::new(f64::from(k) / 10.0, 0.01))
            .chain((0..100).map(|k| Point2::new(20.02, 0.05 * f64::from(k))))
            .collect();
        let whole = Legend::measured(Some("em"), &segs, &points, &ReportConfig::default());
        let region = whole.in_region([2.0, -1.0, 6.0, 1.0], &points, &segs);
        assert_eq!(region.segments, 1);
        assert!((region.total_length_m - 4.0).abs() < 1e-9, "{region:?}");
        let e = region.error.unwrap();
        assert_eq!(e.points, 41, "the points from x = 2 to 6");
        assert!((e.mean_m - 0.01).abs() < 1e-9, "{e:?}");
        assert_eq!(whole.error.unwrap().points, 200);
    }

    /// The direction key's strokes have the colours of walls running those ways, and a
    /// wall and its reverse share a colour.
    #[test]
    fn the_direction_key_matches_the_segments_colours() {
        for deg in KEY_DIRECTIONS_DEG {
            let (s, c) = deg.to_radians().sin_cos();
            let seg = segment_between(Point2::new(0.0, 0.0), Point2::new(c, s));
            assert_eq!(
                orientation_colour(seg.line.alpha_rad),
                direction_colour(deg)
            );
            let back = segment_between(Point2::new(c, s), Point2::new(0.0, 0.0));
            assert_eq!(
                orientation_colour(back.line.alpha_rad),
                direction_colour(deg)
            );
        }
        let mut img = image::RgbImage::from_pixel(300, 40, image::Rgb([255; 3]));
        let rows = [Row::Directions];
        let rect = legend_box(300, 40, &rows, 14.0);
        draw_legend(&mut img, rect, &rows, 14.0);
        for deg in KEY_DIRECTIONS_DEG {
            let c = direction_colour(deg);
            assert!(img.pixels().any(|p| p.0 == c), "no stroke of {deg} degrees");
        }
    }
}
