//! Plain point files: `x y` per line, metres, world frame.
//!
//! Blank lines and lines whose first field starts with `#` are skipped; fields are
//! split on ASCII whitespace (spaces, tabs, CR). Every other line must hold exactly two
//! finite numbers. A third column is an error, not ignored: it is most likely a `z`, an
//! intensity or a different format altogether, and silently dropping it would hide a
//! wrong input. Under [`IoConfig::lenient`] such lines are skipped and counted instead.
//! The result is a [`PointMap`] without scan spans.

use std::path::Path;

use super::{IoConfig, LineError, LoadStats, Parsed, parse_f64, parse_lines, show};
use crate::error::{Error, Result};
use crate::geom::Point2;
use crate::point_map::PointMap;

fn coord(toks: &[&[u8]], i: usize, name: &str) -> std::result::Result<f64, LineError> {
    let v = parse_f64(toks[i]).ok_or_else(|| {
        LineError::new(
            format!("{name} (field {})", i + 1),
            format!("expected a number, got {}", show(toks[i])),
        )
    })?;
    if !v.is_finite() {
        return Err(LineError::new(
            format!("{name} (field {})", i + 1),
            format!("expected a finite number, got {}", show(toks[i])),
        ));
    }
    Ok(v)
}

/// Parses one data line (its fields).
fn parse_point(toks: &[&[u8]]) -> std::result::Result<Parsed<Point2>, LineError> {
    if toks.len() != 2 {
        let field = if toks.len() < 2 {
            "y (field 2)"
        } else {
            "field 3"
        };
        return Err(LineError::new(
            field,
            format!("expected 2 columns `x y`, got {}", toks.len()),
        ));
    }
    let x = coord(toks, 0, "x")?;
    let y = coord(toks, 1, "y")?;
    Ok(Parsed::Record(Point2::new(x, y)))
}

/// Reads a point file from its bytes; `path` names it in messages.
pub fn read(buf: &[u8], path: &Path, cfg: &IoConfig) -> Result<(PointMap, LoadStats)> {
    finish(parse_lines(buf, path, cfg.lenient, parse_point)?, path)
}

/// Reads a point file as a stream of line batches ([`crate::io::stream`]); the same map
/// and stats as [`read`] of the whole text.
pub fn read_stream(
    batches: crate::io::stream::Batches<'_>,
    path: &Path,
    cfg: &IoConfig,
) -> Result<(PointMap, LoadStats)> {
    finish(
        crate::io::parse_stream(batches, path, cfg.lenient, parse_point)?,
        path,
    )
}

/// The map and stats of a parsed point file.
fn finish(parsed: crate::io::ParsedLines<Point2>, path: &Path) -> Result<(PointMap, LoadStats)> {
    let n = parsed.records.len() as u64;
    let stats = LoadStats {
        path: path.to_path_buf(),
        format: "points".into(),
        lines: parsed.lines,
        beams: n,
        valid_points: n,
        skipped_messages: parsed.skipped,
        skipped_broken_lines: parsed.broken,
        broken_line_examples: parsed.broken_examples,
        ..LoadStats::default()
    };
    if n == 0 {
        return Err(Error::EmptyInput {
            reason: format!(
                "no valid points in {} lines ({} broken lines skipped)",
                stats.lines, stats.skipped_broken_lines
            ),
            path: path.to_path_buf(),
        });
    }
    Ok((
        PointMap {
            points: parsed.records,
            scans: Vec::new(),
        },
        stats,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(lenient: bool) -> IoConfig {
        IoConfig {
            lenient,
            ..IoConfig::default()
        }
    }

    #[test]
    fn reads_points_comments_crlf_tabs() {
        let buf = b"# header\r\n1.5\t-2\r\n\r\n  3 4e1 \n#x\n-0.25 0\n";
        let (map, stats) = read(buf, Path::new("p.txt"), &cfg(false)).unwrap();
        assert_eq!(
            map.points,
            vec![
                Point2::new(1.5, -2.0),
                Point2::new(3.0, 40.0),
                Point2::new(-0.25, 0.0)
            ]
        );
        assert!(map.scans.is_empty());
        assert_eq!(stats.lines, 6);
        assert_eq!(stats.valid_points, 3);
        assert_eq!(stats.skipped_messages.get("comment"), Some(&2));
        assert_eq!(stats.skipped_messages.get("empty"), Some(&1));
    }

    #[test]
    fn extra_column_is_an_error_naming_line_and_field() {
        let e = read(b"1 2\n3 4 5\n", Path::new("p.txt"), &cfg(false)).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, Error::Parse { line: 2, .. }), "{msg}");
        assert!(msg.contains("field 3") && msg.contains("got 3") && msg.contains("p.txt"));
    }

    #[test]
    fn non_numeric_and_non_finite_are_errors() {
        let e = read(b"1 2\n3 abc\n", Path::new("p"), &cfg(false)).unwrap_err();
        assert!(e.to_string().contains("line 2, field y (field 2)"), "{e}");
        let e = read(b"1 2\ninf 1\n", Path::new("p"), &cfg(false)).unwrap_err();
        assert!(e.to_string().contains("finite"), "{e}");
    }

    #[test]
    fn lenient_skips_and_counts() {
        let (map, stats) = read(b"1 2\n3 4 5\nx y\n6 7\n", Path::new("p"), &cfg(true)).unwrap();
        assert_eq!(map.points.len(), 2);
        assert_eq!(stats.skipped_broken_lines, 2);
        assert_eq!(stats.broken_line_examples.len(), 2);
        assert!(stats.broken_line_examples[0].starts_with("line 2,"));
        assert!(stats.broken_line_examples[1].starts_with("line 3,"));
    }

    #[test]
    fn no_points_is_empty_input() {
        let e = read(b"1 2 3\n", Path::new("p"), &cfg(true)).unwrap_err();
        assert!(matches!(e, Error::EmptyInput { .. }), "{e}");
    }
}
