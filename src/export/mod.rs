//! Map export for CAD and the web: SVG and DXF, both in metres; for robotics tools
//! (GeoJSON, a ROS map_server map, an MCAP file for Foxglove and RViz) see [`robotics`].
//!
//! - **SVG**: one `<line>` per segment inside a `<g id="walls">` that carries the stroke,
//!   optionally the map's points as small squares in a `<g id="points">` below them
//!   (`build --svg-points`; a million points make a 40 MB file), and a scale bar
//!   (`<g id="scale">`) below the map: a bar of a round length (1, 2 or 5 times a power
//!   of ten metres, the largest not over a fifth of the map's width) with its length
//!   written under it. SVG's y axis points down, so every y is written negated
//!   (`y_svg = -y_map`); the `viewBox` is the map's extent in metres, grown by
//!   [`SVG_MARGIN_M`] (0.5 m) on every side and by the scale bar's height at the
//!   bottom. The stroke is [`SVG_STROKE_M`] (0.05 m) wide, in metres like everything
//!   else; the default display size is [`SVG_PIXELS_PER_M`] (20) pixels per metre. The
//!   root element carries the map's frame and unit as `data-frame` and `data-units`.
//! - **DXF**: AutoCAD R12 ASCII (`$ACADVER AC1009`, the version every CAD program
//!   reads): a header, a `LTYPE` table with `CONTINUOUS`, a `LAYER` table with the layer
//!   `WALLS`, and one `LINE` entity per segment on `WALLS`, with the map's coordinates in
//!   metres and z = 0. The header declares metres the way later versions do:
//!   `$INSUNITS` 6 (metres) and `$MEASUREMENT` 1 (metric); readers of R12 that do not
//!   know them skip them (ezdxf, LibreCAD and AutoCAD read them). A `999` comment names
//!   the frame and the unit.
//!
//! Every export names the map's frame ([`crate::io::LoadStats::frame`]): `world` for
//! CARMEN logs and point files, the bag's fixed frame (or odometry frame) for bags.
//! Numbers are written with 6 decimals (1 µm), enough for any floor plan.

pub mod geo;
pub mod robotics;

use std::fmt::Write as _;

use crate::geom::Point2;
use crate::segment::Segment;

/// SVG margin around the map's extent, metres.
pub const SVG_MARGIN_M: f64 = 0.5;
/// SVG stroke width, metres.
pub const SVG_STROKE_M: f64 = 0.05;
/// Default display size of the SVG, pixels per metre (CSS has no metre unit; the
/// `viewBox`, and so every coordinate, stays in metres).
pub const SVG_PIXELS_PER_M: f64 = 20.0;
/// The DXF layer of the walls.
pub const DXF_LAYER: &str = "WALLS";
/// DXF `$INSUNITS` code of metres.
pub const DXF_INSUNITS_METRES: u8 = 6;
/// Side of a point's square in the SVG, metres.
pub const SVG_POINT_M: f64 = 0.03;

/// The round length (1, 2 or 5 times a power of ten metres) of a scale bar for a map
/// `width_m` wide: the largest not over a fifth of the width (0.1 m for an empty map).
pub fn scale_bar_m(width_m: f64) -> f64 {
    let target = width_m / 5.0;
    if !(target.is_finite() && target > 0.1) {
        return 0.1;
    }
    let decade = 10f64.powi(target.log10().floor() as i32);
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|k| k * decade)
        .find(|&l| l <= target)
        .unwrap_or(decade)
}

/// A length for a scale bar's label: "50 m", "2 m", "0.5 m".
fn length_label(m: f64) -> String {
    if m >= 1.0 {
        format!("{m:.0} m")
    } else {
        format!("{} m", (m * 1000.0).round() / 1000.0)
    }
}

/// Bounding box `(min x, min y, max x, max y)` of the segments' end points.
fn bounds(segments: &[Segment]) -> (f64, f64, f64, f64) {
    let mut b = (
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    );
    for p in segments.iter().flat_map(|s| [&s.start, &s.end]) {
        if p.x.is_finite() && p.y.is_finite() {
            b = (b.0.min(p.x), b.1.min(p.y), b.2.max(p.x), b.3.max(p.y));
        }
    }
    if b.0 > b.2 { (0.0, 0.0, 0.0, 0.0) } else { b }
}

/// The map as an SVG document (metres, y flipped) in `frame`, with `points` drawn
/// below the segments when not empty, and a scale bar.
pub fn to_svg(segments: &[Segment], points: &[Point2], frame: &str) -> String {
    let (x0, y0, x1, y1) = bounds(segments);
    let m = SVG_MARGIN_M;
    let bar = scale_bar_m(x1 - x0);
    let (bar_h, text_h) = (bar / 40.0, bar / 8.0);
    // The scale bar's band below the map: a gap, the bar, its label.
    let band = bar_h + 1.5 * text_h + m;
    let (vx, vy, vw, vh) = (x0 - m, -y1 - m, x1 - x0 + 2.0 * m, y1 - y0 + 2.0 * m + band);
    let mut s = String::new();
    let _ = writeln!(s, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{:.0}" height="{:.0}" viewBox="{vx:.6} {vy:.6} {vw:.6} {vh:.6}" data-frame="{}" data-units="m">"#,
        (vw * SVG_PIXELS_PER_M).ceil(),
        (vh * SVG_PIXELS_PER_M).ceil(),
        xml_escape(frame)
    );
    let _ = writeln!(
        s,
        "<!-- linemap: {} wall segments, frame {}, metres; y_svg = -y_map -->",
        segments.len(),
        xml_escape(frame).replace("--", "- -")
    );
    if !points.is_empty() {
        let h = SVG_POINT_M / 2.0;
        let _ = writeln!(s, r##"<g id="points" fill="#888888" stroke="none">"##);
        for p in points.iter().filter(|p| p.x.is_finite() && p.y.is_finite()) {
            let _ = writeln!(
                s,
                r#"<rect x="{:.3}" y="{:.3}" width="{SVG_POINT_M}" height="{SVG_POINT_M}"/>"#,
                p.x - h,
                -p.y - h
            );
        }
        let _ = writeln!(s, "</g>");
    }
    let _ = writeln!(
        s,
        r#"<g id="walls" stroke="black" stroke-width="{SVG_STROKE_M}" stroke-linecap="round" fill="none">"#
    );
    for seg in segments {
        let _ = writeln!(
            s,
            r#"<line x1="{:.6}" y1="{:.6}" x2="{:.6}" y2="{:.6}"/>"#,
            seg.start.x, -seg.start.y, seg.end.x, -seg.end.y
        );
    }
    let _ = writeln!(s, "</g>");
    let top = -y0 + m;
    let _ = writeln!(
        s,
        r#"<g id="scale" data-length-m="{bar}"><rect x="{x0:.6}" y="{top:.6}" width="{bar}" height="{bar_h:.6}" fill="black"/><text x="{x0:.6}" y="{:.6}" font-family="sans-serif" font-size="{text_h:.6}">{}</text></g>"#,
        top + bar_h + text_h * 1.2,
        length_label(bar)
    );
    let _ = writeln!(s, "</svg>");
    s
}

/// `text` with XML's five special characters escaped.
fn xml_escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
        .replace('\'', "&apos;")
}

/// Appends one DXF group (code line, value line).
fn group(s: &mut String, code: u16, value: impl std::fmt::Display) {
    let _ = write!(s, "{code:>3}\n{value}\n");
}

/// The map as an AutoCAD R12 ASCII DXF: `LINE` entities on layer `WALLS`, metres, in
/// `frame` (named in a comment).
pub fn to_dxf(segments: &[Segment], frame: &str) -> String {
    let (x0, y0, x1, y1) = bounds(segments);
    let mut s = String::new();
    // A comment is one line: a frame name with a line break would end it.
    let frame_text: String = frame.chars().filter(|c| !c.is_control()).collect();
    group(
        &mut s,
        999,
        format!("linemap wall map; units: metres; frame: {frame_text}"),
    );
    // Header.
    group(&mut s, 0, "SECTION");
    group(&mut s, 2, "HEADER");
    group(&mut s, 9, "$ACADVER");
    group(&mut s, 1, "AC1009");
    group(&mut s, 9, "$INSUNITS");
    group(&mut s, 70, DXF_INSUNITS_METRES);
    group(&mut s, 9, "$MEASUREMENT");
    group(&mut s, 70, 1);
    group(&mut s, 9, "$EXTMIN");
    group(&mut s, 10, format!("{x0:.6}"));
    group(&mut s, 20, format!("{y0:.6}"));
    group(&mut s, 9, "$EXTMAX");
    group(&mut s, 10, format!("{x1:.6}"));
    group(&mut s, 20, format!("{y1:.6}"));
    group(&mut s, 0, "ENDSEC");
    // Tables: the line type and the layer.
    group(&mut s, 0, "SECTION");
    group(&mut s, 2, "TABLES");
    group(&mut s, 0, "TABLE");
    group(&mut s, 2, "LTYPE");
    group(&mut s, 70, 1);
    group(&mut s, 0, "LTYPE");
    group(&mut s, 2, "CONTINUOUS");
    group(&mut s, 70, 0);
    group(&mut s, 3, "Solid line");
    group(&mut s, 72, 65);
    group(&mut s, 73, 0);
    group(&mut s, 40, "0.0");
    group(&mut s, 0, "ENDTAB");
    group(&mut s, 0, "TABLE");
    group(&mut s, 2, "LAYER");
    group(&mut s, 70, 1);
    group(&mut s, 0, "LAYER");
    group(&mut s, 2, DXF_LAYER);
    group(&mut s, 70, 0);
    group(&mut s, 62, 7);
    group(&mut s, 6, "CONTINUOUS");
    group(&mut s, 0, "ENDTAB");
    group(&mut s, 0, "ENDSEC");
    // Entities.
    group(&mut s, 0, "SECTION");
    group(&mut s, 2, "ENTITIES");
    for seg in segments {
        group(&mut s, 0, "LINE");
        group(&mut s, 8, DXF_LAYER);
        group(&mut s, 10, format!("{:.6}", seg.start.x));
        group(&mut s, 20, format!("{:.6}", seg.start.y));
        group(&mut s, 30, "0.0");
        group(&mut s, 11, format!("{:.6}", seg.end.x));
        group(&mut s, 21, format!("{:.6}", seg.end.y));
        group(&mut s, 31, "0.0");
    }
    group(&mut s, 0, "ENDSEC");
    group(&mut s, 0, "EOF");
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Point2;
    use crate::segment::segment_between;

    #[test]
    fn empty_map_exports_valid_documents() {
        let svg = to_svg(&[], &[], "world");
        assert!(svg.contains("<svg") && svg.trim_end().ends_with("</svg>"));
        let dxf = to_dxf(&[], "world");
        assert!(dxf.trim_end().ends_with("EOF"));
        assert!(!dxf.contains("LINE\n"));
    }

    #[test]
    fn svg_viewbox_covers_the_map_with_y_flipped() {
        let segs = vec![segment_between(
            Point2::new(1.0, 2.0),
            Point2::new(4.0, 6.0),
        )];
        let svg = to_svg(&segs, &[], "map");
        // x from 0.5 to 4.5, y from -6.5 down by the map, its margins and the scale
        // bar's band (a 0.5 m bar for a 3 m wide map: 0.0125 + 0.09375 + 0.5).
        assert!(
            svg.contains(r#"viewBox="0.500000 -6.500000 4.000000 5.606250""#),
            "{svg}"
        );
        assert!(svg.contains(r#"y1="-2.000000""#));
        assert!(svg.contains(r#"data-frame="map""#));
        assert!(svg.contains(r#"data-length-m="0.5""#) && svg.contains(">0.5 m</text>"));
        assert!(!svg.contains(r#"id="points""#));
        let with_points = to_svg(&segs, &[Point2::new(2.0, 3.0)], "map");
        assert!(
            with_points.contains(r#"<rect x="1.985" y="-3.015""#),
            "{with_points}"
        );
    }

    #[test]
    fn scale_bars_are_round_and_at_most_a_fifth() {
        for (width, bar) in [
            (3.0, 0.5),
            (10.0, 2.0),
            (24.9, 2.0),
            (25.0, 5.0),
            (700.0, 100.0),
        ] {
            assert_eq!(scale_bar_m(width), bar, "{width}");
        }
        assert_eq!(scale_bar_m(0.0), 0.1);
        assert_eq!(scale_bar_m(f64::NAN), 0.1);
        assert_eq!(length_label(0.5), "0.5 m");
        assert_eq!(length_label(100.0), "100 m");
    }

    #[test]
    fn dxf_declares_metres_and_names_the_frame() {
        let dxf = to_dxf(&[], "odom\nx");
        assert!(dxf.contains("$INSUNITS\n 70\n6\n"), "{dxf}");
        assert!(dxf.contains("$MEASUREMENT\n 70\n1\n"), "{dxf}");
        assert!(dxf.contains("frame: odomx\n"), "{dxf}");
    }
}
