//! Fuzzy-k-means EM over lines (001 s2.3). Not implemented yet.

use serde::{Deserialize, Serialize};

use super::{LineExtractor, MethodStats};
use crate::error::{Error, Result};
use crate::point_map::PointMap;
use crate::segment::Segment;

/// Parameters of the EM method.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EmConfig {}

impl LineExtractor for EmConfig {
    fn name(&self) -> &'static str {
        "em"
    }
    fn extract(&self, _map: &PointMap, _stats: &mut MethodStats) -> Result<Vec<Segment>> {
        Err(Error::Method {
            method: "em",
            reason: "not implemented yet".into(),
        })
    }
}
