//! The registered point map: world-frame beam end points, kept in per-scan beam order so
//! per-scan methods (split-and-merge) and global methods (Hough, EM) read the same data.

use crate::geom::Point2;
use crate::scan::Scan;

/// The points of one scan inside [`PointMap::points`].
#[derive(Debug, Clone, PartialEq)]
pub struct ScanSpan {
    /// First point index.
    pub start: usize,
    /// One past the last point index.
    pub end: usize,
    /// Sensor origin of the scan, world frame.
    pub origin: Point2,
}

impl ScanSpan {
    /// The index range of this scan's points.
    pub fn range(&self) -> std::ops::Range<usize> {
        self.start..self.end
    }
}

/// World-frame points, metres; per-scan spans when the input had scan structure.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointMap {
    /// All points, world frame, metres; scan after scan, beam order within a scan.
    pub points: Vec<Point2>,
    /// One span per scan, in log order; empty for plain point files.
    pub scans: Vec<ScanSpan>,
}

impl PointMap {
    /// Builds the map of all returns of `scans` for which `keep(scan, beam)` is true.
    pub fn from_scans(scans: &[Scan], keep: impl Fn(usize, usize) -> bool) -> PointMap {
        let total: usize = scans.iter().map(|s| s.ranges_m.len()).sum();
        let mut points = Vec::with_capacity(total);
        let mut spans = Vec::with_capacity(scans.len());
        for (si, scan) in scans.iter().enumerate() {
            let start = points.len();
            for bi in 0..scan.ranges_m.len() {
                if !keep(si, bi) {
                    continue;
                }
                if let Some(p) = scan.endpoint_in_world(bi) {
                    points.push(p);
                }
            }
            spans.push(ScanSpan {
                start,
                end: points.len(),
                origin: scan.world_from_sensor.origin(),
            });
        }
        PointMap {
            points,
            scans: spans,
        }
    }

    /// True when the map keeps per-scan structure.
    pub fn has_scans(&self) -> bool {
        !self.scans.is_empty()
    }

    /// Axis-aligned bounds `(min, max)` of the points, `None` when empty.
    pub fn bounds(&self) -> Option<(Point2, Point2)> {
        crate::geom::bounds(&self.points)
    }
}
