//! Map export for CAD and the web: SVG and DXF, both in metres; for robotics tools
//! (GeoJSON, a ROS map_server map, an MCAP file for Foxglove and RViz) see [`robotics`].
//!
//! - **SVG**: one `<line>` per segment inside a `<g>` that carries the stroke. SVG's y
//!   axis points down, so every y is written negated (`y_svg = -y_world`); the `viewBox`
//!   is the map's extent in metres, grown by [`SVG_MARGIN_M`] (0.5 m) on every side. The
//!   stroke is [`SVG_STROKE_M`] (0.05 m) wide, in metres like everything else; the
//!   default display size is [`SVG_PIXELS_PER_M`] (20) pixels per metre.
//! - **DXF**: AutoCAD R12 ASCII (`$ACADVER AC1009`, the version every CAD program
//!   reads): a header, a `LTYPE` table with `CONTINUOUS`, a `LAYER` table with the layer
//!   `WALLS`, and one `LINE` entity per segment on `WALLS`, with world coordinates in
//!   metres and z = 0. R12 has no unit header (`$INSUNITS` came with R2000); a `999`
//!   comment says the unit is metres.
//!
//! Numbers are written with 6 decimals (1 µm), enough for any floor plan.

pub mod robotics;

use std::fmt::Write as _;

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

/// The map as an SVG document (metres, y flipped).
pub fn to_svg(segments: &[Segment]) -> String {
    let (x0, y0, x1, y1) = bounds(segments);
    let m = SVG_MARGIN_M;
    let (vx, vy, vw, vh) = (x0 - m, -y1 - m, x1 - x0 + 2.0 * m, y1 - y0 + 2.0 * m);
    let mut s = String::new();
    let _ = writeln!(s, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{:.0}" height="{:.0}" viewBox="{vx:.6} {vy:.6} {vw:.6} {vh:.6}">"#,
        (vw * SVG_PIXELS_PER_M).ceil(),
        (vh * SVG_PIXELS_PER_M).ceil()
    );
    let _ = writeln!(
        s,
        "<!-- linemap: {} wall segments, world frame, metres; y_svg = -y_world -->",
        segments.len()
    );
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
    let _ = writeln!(s, "</g>\n</svg>");
    s
}

/// Appends one DXF group (code line, value line).
fn group(s: &mut String, code: u16, value: impl std::fmt::Display) {
    let _ = write!(s, "{code:>3}\n{value}\n");
}

/// The map as an AutoCAD R12 ASCII DXF: `LINE` entities on layer `WALLS`, metres.
pub fn to_dxf(segments: &[Segment]) -> String {
    let (x0, y0, x1, y1) = bounds(segments);
    let mut s = String::new();
    group(&mut s, 999, "linemap wall map; units: metres; world frame");
    // Header.
    group(&mut s, 0, "SECTION");
    group(&mut s, 2, "HEADER");
    group(&mut s, 9, "$ACADVER");
    group(&mut s, 1, "AC1009");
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
        let svg = to_svg(&[]);
        assert!(svg.contains("<svg") && svg.trim_end().ends_with("</svg>"));
        let dxf = to_dxf(&[]);
        assert!(dxf.trim_end().ends_with("EOF"));
        assert!(!dxf.contains("LINE\n"));
    }

    #[test]
    fn svg_viewbox_covers_the_map_with_y_flipped() {
        let segs = vec![segment_between(
            Point2::new(1.0, 2.0),
            Point2::new(4.0, 6.0),
        )];
        let svg = to_svg(&segs);
        assert!(
            svg.contains(r#"viewBox="0.500000 -6.500000 4.000000 5.000000""#),
            "{svg}"
        );
        assert!(svg.contains(r#"y1="-2.000000""#));
    }
}
