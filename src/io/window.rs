//! `--start` / `--end` (`io.start`, `io.end`): a time window on the scans of any input
//! kind. A bound is seconds from the recording's start (`30`, `-5` is before it) or, with
//! `@`, an absolute stamp in seconds (`@1103000000.5`, what `linemap info` prints as
//! Start and End). The recording's start is a bag's earliest log time (what `ros2 bag
//! info` calls the bag's start), else the earliest scan stamp (a CARMEN log's
//! timestamps). A scan is kept when its stamp (a bag's header stamp, the one its pose is
//! looked up at) lies in `[start, end]`; the others are counted in the report
//! (`skipped_messages["scans outside --start/--end"]`), and a window that keeps no scan
//! is an error giving the window and the scans' range. Point files have no time: a
//! window on one is an error.

use std::path::Path;

use super::{Input, LoadStats};
use crate::error::{Error, Result};

/// The key of [`LoadStats::skipped_messages`] counting the scans outside the window.
pub const OUTSIDE: &str = "scans outside --start/--end";

/// One bound of the window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimeMark {
    /// Seconds from the recording's start.
    FromStart(f64),
    /// An absolute stamp, seconds.
    Stamp(f64),
}

impl TimeMark {
    /// Parses `30`, `-1.5` or `@1103000000.5`; the text of an error names what was
    /// expected.
    pub fn parse(text: &str) -> std::result::Result<TimeMark, String> {
        let (abs, num) = match text.trim().strip_prefix('@') {
            Some(rest) => (true, rest),
            None => (false, text.trim()),
        };
        let v: f64 = num.parse().map_err(|_| {
            format!("expected seconds from the recording's start (30) or @STAMP (@1103000000.5), got '{text}'")
        })?;
        if !v.is_finite() {
            return Err(format!("expected a finite number of seconds, got '{text}'"));
        }
        Ok(if abs {
            TimeMark::Stamp(v)
        } else {
            TimeMark::FromStart(v)
        })
    }

    fn at(self, origin_s: f64) -> f64 {
        match self {
            TimeMark::FromStart(v) => origin_s + v,
            TimeMark::Stamp(v) => v,
        }
    }
}

/// Keeps the scans inside the window `start`..`end` (texts as [`TimeMark::parse`]
/// reads them; checked by the config's validation).
pub fn apply(
    input: Input,
    stats: &mut LoadStats,
    start: Option<&str>,
    end: Option<&str>,
    path: &Path,
) -> Result<Input> {
    if start.is_none() && end.is_none() {
        return Ok(input);
    }
    let parse = |key: &str, t: Option<&str>| -> Result<Option<TimeMark>> {
        t.map(|t| TimeMark::parse(t).map_err(|e| Error::Config(format!("{key}: {e}"))))
            .transpose()
    };
    let (lo, hi) = (parse("io.start", start)?, parse("io.end", end)?);
    let Input::Scans(scans) = input else {
        return Err(Error::Unsupported {
            reason: "--start/--end select scans by time, and a point file has none".into(),
            path: path.to_path_buf(),
        });
    };
    let first = scans
        .iter()
        .map(|s| s.stamp_s)
        .fold(f64::INFINITY, f64::min);
    let last = scans
        .iter()
        .map(|s| s.stamp_s)
        .fold(f64::NEG_INFINITY, f64::max);
    let origin = match stats.log_range_ns {
        Some((a, _)) => a as f64 * 1e-9,
        None => first,
    };
    let (lo_s, hi_s) = (
        lo.map_or(f64::NEG_INFINITY, |m| m.at(origin)),
        hi.map_or(f64::INFINITY, |m| m.at(origin)),
    );
    let before = scans.len();
    let kept: Vec<_> = scans
        .into_iter()
        .filter(|s| s.stamp_s >= lo_s && s.stamp_s <= hi_s)
        .collect();
    let dropped = (before - kept.len()) as u64;
    if kept.is_empty() {
        return Err(Error::EmptyInput {
            reason: format!(
                "no scan lies in --start/--end, {lo_s:.9} to {hi_s:.9} s (the recording \
                 starts at {origin:.9} s; its {before} scans are stamped {first:.9} to \
                 {last:.9} s)"
            ),
            path: path.to_path_buf(),
        });
    }
    if dropped > 0 {
        stats.skipped_messages.insert(OUTSIDE.into(), dropped);
    }
    // Scans, beams and valid points are those kept; the dropped readings by reason
    // stay the file's.
    stats.scans = kept.len() as u64;
    stats.beams = kept.iter().map(|s| s.ranges_m.len() as u64).sum();
    stats.valid_points = kept
        .iter()
        .map(|s| {
            s.ranges_m
                .iter()
                .filter(|r| r.is_finite() && **r > 0.0)
                .count() as u64
        })
        .sum();
    Ok(Input::Scans(kept))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marks_parse_and_refuse() {
        assert_eq!(TimeMark::parse("30"), Ok(TimeMark::FromStart(30.0)));
        assert_eq!(TimeMark::parse("@12.5"), Ok(TimeMark::Stamp(12.5)));
        assert!(TimeMark::parse("NaN").is_err());
        assert!(TimeMark::parse("@inf").is_err());
        assert!(TimeMark::parse("ten").unwrap_err().contains("'ten'"));
    }
}
