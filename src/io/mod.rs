//! Input: CARMEN logs (plain or gzipped) and plain point files.
//!
//! [`load`] picks the format from the file's content (a CARMEN log has message keywords
//! such as `FLASER` or `ROBOTLASER1` at line starts; a point file has two numbers per
//! line) after transparently gunzipping `.gz` files.

pub mod carmen;
pub mod points;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::point_map::PointMap;
use crate::scan::Scan;

/// Parameters of loading.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IoConfig {
    /// Skip broken lines (counting them in the report) instead of failing. Default false.
    pub lenient: bool,
    /// A reading within this distance below a detected no-return sentinel (the file's
    /// largest value, see `sentinel_min_count`) is a no-return, metres. Default 1.0
    /// (the datasets' SOURCE.md: readings "at or near the file's largest value").
    pub sentinel_margin_m: f64,
    /// The file's largest reading is a no-return sentinel when at least this many
    /// readings equal it exactly. Default 10.
    pub sentinel_min_count: u64,
    /// Readings at or above this range are no-returns, metres; `None` = only the file's
    /// own max range (ROBOTLASER1) and the sentinel. Default none.
    pub max_range_m: Option<f64>,
    /// Largest beam count accepted in one message (bounds memory whatever the file
    /// claims). Default 100,000.
    pub max_beams_per_scan: usize,
}

impl Default for IoConfig {
    fn default() -> Self {
        IoConfig {
            lenient: false,
            sentinel_margin_m: 1.0,
            sentinel_min_count: 10,
            max_range_m: None,
            max_beams_per_scan: 100_000,
        }
    }
}

/// Readings dropped while loading, by reason.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct DroppedReadings {
    /// At or above the max range, or at the file's no-return sentinel.
    pub max_range: u64,
    /// Zero or negative.
    pub non_positive: u64,
    /// NaN or infinite.
    pub non_finite: u64,
}

/// What loading found.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LoadStats {
    /// The input file.
    pub path: PathBuf,
    /// `"carmen"` or `"points"`.
    pub format: String,
    /// Whether the file was gzipped.
    pub gzip: bool,
    /// Lines read.
    pub lines: u64,
    /// Scans loaded.
    pub scans: u64,
    /// Beams in all scans.
    pub beams: u64,
    /// Valid returns (points).
    pub valid_points: u64,
    /// Readings dropped, by reason.
    pub dropped: DroppedReadings,
    /// The detected no-return sentinel, metres, if any.
    pub sentinel_m: Option<f64>,
    /// Lines skipped by kind (`ODOM`, `PARAM`, `NEFF`, `comment`, `empty`, ...).
    pub skipped_messages: BTreeMap<String, u64>,
    /// Broken lines skipped under `lenient` (0 otherwise: a broken line is an error).
    pub skipped_broken_lines: u64,
    /// The first few broken lines skipped under `lenient`, as error messages.
    pub broken_line_examples: Vec<String>,
}

/// A loaded input.
#[derive(Debug, Clone)]
pub enum Input {
    /// Registered scans from a log.
    Scans(Vec<Scan>),
    /// World-frame points without scan structure.
    Points(PointMap),
}

/// Loads `path`, detecting the format.
pub fn load(path: &Path, cfg: &IoConfig) -> Result<(Input, LoadStats)> {
    let _ = (path, cfg);
    Err(crate::error::Error::Unsupported {
        reason: "loader not written yet".into(),
        path: path.to_path_buf(),
    })
}
