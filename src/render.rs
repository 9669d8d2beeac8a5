//! PNG rendering of a line map over its points. Placeholder.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::point_map::PointMap;
use crate::segment::Segment;

/// Parameters of the PNG rendering.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderConfig {
    /// Image scale, metres per pixel. Default 0.05.
    pub metres_per_pixel: f64,
}

impl Default for RenderConfig {
    fn default() -> Self {
        RenderConfig {
            metres_per_pixel: 0.05,
        }
    }
}

/// Renders points in grey and segments in colour.
pub fn render(
    _map: &PointMap,
    _segments: &[Segment],
    _cfg: &RenderConfig,
) -> Result<image::RgbImage> {
    Ok(image::RgbImage::new(1, 1))
}
