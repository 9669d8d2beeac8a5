//! Occupancy grid and dynamic-beam filter (001 s2.2). Placeholder: keeps every beam.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::point_map::PointMap;
use crate::scan::Scan;

/// Parameters of the occupancy grid and the dynamic-beam filter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridConfig {
    /// Run the filter. Default true.
    pub enabled: bool,
}

impl Default for GridConfig {
    fn default() -> Self {
        GridConfig { enabled: true }
    }
}

/// What the filter did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FilterStats {
    /// Beams classified dynamic and removed.
    pub dynamic_beams: u64,
}

/// The filtered point map.
#[derive(Debug, Clone)]
pub struct Filtered {
    /// Points of the static beams.
    pub map: PointMap,
    /// What the filter did.
    pub stats: FilterStats,
}

/// Removes beams that end in free space.
pub fn filter_dynamic(scans: &[Scan], _cfg: &GridConfig) -> Result<Filtered> {
    Ok(Filtered {
        map: PointMap::from_scans(scans, |_, _| true),
        stats: FilterStats::default(),
    })
}
