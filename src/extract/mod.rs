//! Line extraction: the three methods of Sack & Burgard behind one trait.
//!
//! - [`incremental`]: per-scan split-and-merge, each scan's segments integrated into a
//!   growing global map (Sack & Burgard s2.1).
//! - [`hough`]: the offline global iterative Hough transform over all points (Sack & Burgard s2.2).
//! - [`em`]: fuzzy-k-means EM over lines (Sack & Burgard s2.3).
//!
//! Every method returns unsorted raw segments; [`crate::merge`] then merges and extends
//! them the same way for all.

pub mod em;
pub(crate) mod groups;
pub mod hough;
pub mod incremental;
pub mod split_merge;

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::point_map::PointMap;
use crate::segment::Segment;

/// The line-extraction method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Per-scan split-and-merge integrated into a global map (Sack & Burgard 2004, s2.1).
    Incremental,
    /// Global iterative Hough transform over all points (Sack & Burgard 2004, s2.2).
    Offline,
    /// Fuzzy-k-means EM over lines (Sack & Burgard 2004, s2.3).
    Em,
}

impl Method {
    /// Stable lower_snake_case name, as on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Method::Incremental => "incremental",
            Method::Offline => "offline",
            Method::Em => "em",
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What a method did, for the report: free-form numbers per method.
pub type MethodStats = serde_json::Map<String, serde_json::Value>;

/// A line-extraction method. Each method's config struct implements it, so the
/// parameters are the extractor.
pub trait LineExtractor {
    /// Stable lower_snake_case name.
    fn name(&self) -> &'static str;
    /// Fits wall segments to a world-frame point map. Deterministic for equal inputs,
    /// whatever the number of threads.
    fn extract(&self, map: &PointMap, stats: &mut MethodStats) -> Result<Vec<Segment>>;
}

/// Configuration of the extraction stage: the method and each method's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExtractConfig {
    /// The method to run. Default `incremental`.
    pub method: Method,
    /// Parameters of the incremental method.
    pub incremental: incremental::IncrementalConfig,
    /// Parameters of the offline Hough method.
    pub offline: hough::HoughConfig,
    /// Parameters of the EM method.
    pub em: em::EmConfig,
}

impl Default for ExtractConfig {
    fn default() -> Self {
        ExtractConfig {
            method: Method::Incremental,
            incremental: incremental::IncrementalConfig::default(),
            offline: hough::HoughConfig::default(),
            em: em::EmConfig::default(),
        }
    }
}

impl ExtractConfig {
    /// The configured extractor; EM builds its initial map with this config's
    /// incremental settings and `merge`.
    pub fn extractor<'a>(
        &'a self,
        merge: &'a crate::merge::MergeConfig,
    ) -> Box<dyn LineExtractor + 'a> {
        match self.method {
            Method::Incremental => Box::new(&self.incremental),
            Method::Offline => Box::new(&self.offline),
            Method::Em => Box::new(em::EmExtractor {
                em: &self.em,
                incremental: &self.incremental,
                merge,
            }),
        }
    }
}

impl<T: LineExtractor + ?Sized> LineExtractor for &T {
    fn name(&self) -> &'static str {
        (**self).name()
    }
    fn extract(&self, map: &PointMap, stats: &mut MethodStats) -> Result<Vec<Segment>> {
        (**self).extract(map, stats)
    }
}
