//! Offline global iterative Hough transform (001 s2.2). Not implemented yet.

use serde::{Deserialize, Serialize};

use super::{LineExtractor, MethodStats};
use crate::error::{Error, Result};
use crate::point_map::PointMap;
use crate::segment::Segment;

/// Parameters of the offline Hough method.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HoughConfig {}

impl LineExtractor for HoughConfig {
    fn name(&self) -> &'static str {
        "offline"
    }
    fn extract(&self, _map: &PointMap, _stats: &mut MethodStats) -> Result<Vec<Segment>> {
        Err(Error::Method {
            method: "offline",
            reason: "not implemented yet".into(),
        })
    }
}
