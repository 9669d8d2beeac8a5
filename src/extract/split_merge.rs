//! Per-scan line extraction: clustering at range jumps, then split-and-merge.
//!
//! Parameters ([`SplitMergeConfig`], defaults in parentheses):
//! - `cluster_gap_m` (default 0.30) + `cluster_gap_per_m` (default 0.03) × range: a gap between
//!   consecutive points larger than this breaks the scan into clusters (Nguyen et al.'s clustering,
//!   "successive edge following"). A door in a wall (0.8 m) is larger than the gap at
//!   any range below 16 m, so walls are not bridged across doors.
//! - `split_threshold_m` (default 0.05): the split distance of Algorithm 1.
//! - `min_points` (default 9), `min_length_m` (default 0.4): Nguyen et al.'s MinNumPoints and MinLength.
//! - `sigma_floor_m` (default 0.01): the point noise floor of the (r, α) covariance (Nguyen et al.'s
//!   σ_sensor = 1 cm).
//!
//! Algorithm (Nguyen et al. Algorithm 1, per cluster):
//! 1. Put the cluster on a stack.
//! 2. Take a set; take the line through its first and last points (the iterative
//!    end-point fit: a total-least-squares line through an L-shaped set lies diagonally
//!    and its farthest points are the set's ends, not the corner, so it would split at the
//!    wrong place).
//! 3. Look for the split position with Nguyen et al.'s rule: two adjacent points on the same side
//!    of the line, both farther than `split_threshold_m`; a single far point is noise and
//!    ignored. Of all such pairs take the farthest point.
//! 4. If found, split there (the split point belongs to both halves: it is the corner)
//!    and push both halves; otherwise the set is final.
//! 5. Merge: adjacent final sets whose joint total-least-squares line keeps every point
//!    within `split_threshold_m` are joined (the "merge collinear segments" step).
//! 6. Fit each set by total least squares (Lu & Milios) from its moments; keep it when it
//!    has at least `min_points` points and is at least `min_length_m` long. End points
//!    are the projections of the first and last points onto the line.
//!
//! Moments of any index range come from prefix sums in the scan's own frame (points
//! relative to the sensor origin), so each fit is O(1) and a scan costs O(n log n).

use serde::{Deserialize, Serialize};

use crate::geom::{Line, Moments, Point2};
use crate::segment::Segment;

/// Parameters of per-scan split-and-merge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SplitMergeConfig {
    /// Fixed part of the cluster-break gap, metres. Default 0.30.
    pub cluster_gap_m: f64,
    /// Range-proportional part of the cluster-break gap, metres per metre. Default 0.03.
    pub cluster_gap_per_m: f64,
    /// Split distance, metres (Nguyen et al. Algorithm 1). Default 0.05.
    pub split_threshold_m: f64,
    /// Minimum points per segment (Nguyen et al.'s MinNumPoints). Default 9.
    pub min_points: usize,
    /// Minimum segment length, metres (Nguyen et al.'s MinLength). Default 0.4.
    pub min_length_m: f64,
    /// Noise floor of the (r, α) covariance, metres (Nguyen et al.'s σ_sensor). Default 0.01.
    pub sigma_floor_m: f64,
}

impl Default for SplitMergeConfig {
    fn default() -> Self {
        SplitMergeConfig {
            cluster_gap_m: 0.30,
            cluster_gap_per_m: 0.03,
            split_threshold_m: 0.05,
            min_points: 9,
            min_length_m: 0.4,
            sigma_floor_m: 0.01,
        }
    }
}

/// Prefix sums of raw moments `[Σx, Σy, Σxx, Σxy, Σyy]` of points relative to a local
/// origin.
#[derive(Default)]
struct Prefix {
    sums: Vec<[f64; 5]>,
}

impl Prefix {
    fn fill(&mut self, local: &[Point2]) {
        self.sums.clear();
        self.sums.reserve(local.len() + 1);
        let mut acc = [0.0; 5];
        self.sums.push(acc);
        for q in local {
            acc[0] += q.x;
            acc[1] += q.y;
            acc[2] += q.x * q.x;
            acc[3] += q.x * q.y;
            acc[4] += q.y * q.y;
            self.sums.push(acc);
        }
    }

    /// Centred moments of local points `a..b`, shifted back by `origin`.
    fn moments(&self, a: usize, b: usize, origin: &Point2) -> Moments {
        let (pa, pb) = (&self.sums[a], &self.sums[b]);
        let n = (b - a) as f64;
        let sx = pb[0] - pa[0];
        let sy = pb[1] - pa[1];
        let mx = sx / n;
        let my = sy / n;
        Moments {
            weight: n,
            mean_x: mx + origin.x,
            mean_y: my + origin.y,
            sxx: (pb[2] - pa[2] - sx * mx).max(0.0),
            sxy: pb[3] - pa[3] - sx * my,
            syy: (pb[4] - pa[4] - sy * my).max(0.0),
        }
    }
}

/// Reusable buffers, so extracting many scans allocates once.
#[derive(Default)]
pub struct Scratch {
    local: Vec<Point2>,
    prefix: Prefix,
    stack: Vec<(usize, usize)>,
    done: Vec<(usize, usize)>,
}

/// Extracts the segments of one scan. `points` are the scan's world-frame points in beam
/// order; `origin` is the sensor position. Appends to `out`.
pub fn extract_scan(
    points: &[Point2],
    origin: &Point2,
    cfg: &SplitMergeConfig,
    scratch: &mut Scratch,
    out: &mut Vec<Segment>,
) {
    extract_scan_with(points, origin, cfg, scratch, &mut |s, _| out.push(s));
}

/// [`extract_scan`], handing each segment to `sink` with the index range of its points
/// within `points`.
pub fn extract_scan_with(
    points: &[Point2],
    origin: &Point2,
    cfg: &SplitMergeConfig,
    scratch: &mut Scratch,
    sink: &mut dyn FnMut(Segment, std::ops::Range<usize>),
) {
    if points.len() < cfg.min_points.max(2) {
        return;
    }
    let mut local = std::mem::take(&mut scratch.local);
    local.clear();
    local.extend(points.iter().map(|p| Point2::from(p - origin)));
    let mut prefix = std::mem::take(&mut scratch.prefix);
    prefix.fill(&local);

    // Clustering at range jumps (Nguyen et al. s IV).
    let mut start = 0;
    for i in 1..=local.len() {
        let boundary = i == local.len() || {
            let gap = (local[i] - local[i - 1]).norm();
            let range = local[i - 1].coords.norm().min(local[i].coords.norm());
            gap > cfg.cluster_gap_m + cfg.cluster_gap_per_m * range
        };
        if boundary {
            if i - start >= cfg.min_points.max(2) {
                split_and_merge(&local, &prefix, start, i, origin, cfg, scratch, sink);
            }
            start = i;
        }
    }
    scratch.local = local;
    scratch.prefix = prefix;
}

/// Nguyen et al. Algorithm 1 on local points `a..b`.
#[allow(clippy::too_many_arguments)]
fn split_and_merge(
    local: &[Point2],
    prefix: &Prefix,
    a: usize,
    b: usize,
    origin: &Point2,
    cfg: &SplitMergeConfig,
    scratch: &mut Scratch,
    sink: &mut dyn FnMut(Segment, std::ops::Range<usize>),
) {
    let thr = cfg.split_threshold_m;
    scratch.stack.clear();
    scratch.done.clear();
    scratch.stack.push((a, b));
    while let Some((s, e)) = scratch.stack.pop() {
        if e - s < 3 {
            scratch.done.push((s, e));
            continue;
        }
        // Step 2: the line through the set's end points.
        let p0 = local[s];
        let p1 = local[e - 1];
        let d = p1 - p0;
        let len = d.norm();
        let split = if len < 1e-9 {
            None
        } else {
            let n = Point2::new(-d.y / len, d.x / len);
            let dist = |q: &Point2| (q - p0).dot(&n.coords);
            // Step 3: two adjacent same-side points beyond the threshold.
            let mut best: Option<(usize, f64)> = None;
            let mut prev = dist(&local[s]);
            for (i, q) in local.iter().enumerate().take(e).skip(s + 1) {
                let cur = dist(q);
                if prev.abs() > thr && cur.abs() > thr && prev.signum() == cur.signum() {
                    let (idx, v) = if cur.abs() >= prev.abs() {
                        (i, cur.abs())
                    } else {
                        (i - 1, prev.abs())
                    };
                    if best.is_none_or(|(_, bv)| v > bv) {
                        best = Some((idx, v));
                    }
                }
                prev = cur;
            }
            best.map(|(i, _)| i)
        };
        match split {
            // Step 4: split; the corner point belongs to both halves.
            Some(p) if p > s && p < e - 1 => {
                scratch.stack.push((p, e));
                scratch.stack.push((s, p + 1));
            }
            _ => scratch.done.push((s, e)),
        }
    }
    // The stack pops left halves first, so `done` is in beam order already.
    // Step 5: merge adjacent collinear sets.
    let mut merged: Vec<(usize, usize)> = Vec::with_capacity(scratch.done.len());
    for &(s, e) in &scratch.done {
        if let Some(last) = merged.last_mut() {
            let (ls, _) = *last;
            if last.1 >= s && fits_within(local, prefix, ls, e, thr) {
                last.1 = e;
                continue;
            }
        }
        merged.push((s, e));
    }
    // Step 6: fit and filter.
    for (s, e) in merged {
        if e - s < cfg.min_points {
            continue;
        }
        let m = prefix.moments(s, e, origin);
        let first = Point2::from(local[s].coords + origin.coords);
        let last = Point2::from(local[e - 1].coords + origin.coords);
        if let Some(seg) = Segment::fit(m, [&first, &last], cfg.sigma_floor_m)
            && seg.length() >= cfg.min_length_m
        {
            sink(seg, s..e);
        }
    }
}

/// True when the TLS line of local points `a..b` keeps every point within `thr`.
fn fits_within(local: &[Point2], prefix: &Prefix, a: usize, b: usize, thr: f64) -> bool {
    let zero = Point2::origin();
    let Some(line) = prefix.moments(a, b, &zero).fit_line() else {
        return false;
    };
    local[a..b].iter().all(|q| Line::distance(&line, q) <= thr)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(points: &[Point2]) -> Vec<Segment> {
        let mut out = Vec::new();
        extract_scan(
            points,
            &Point2::origin(),
            &SplitMergeConfig::default(),
            &mut Scratch::default(),
            &mut out,
        );
        out
    }

    #[test]
    fn straight_wall_gives_one_segment() {
        let pts: Vec<Point2> = (0..100)
            .map(|i| Point2::new(-2.0 + i as f64 * 0.04, 3.0))
            .collect();
        let segs = run(&pts);
        assert_eq!(segs.len(), 1);
        assert!((segs[0].line.r_m - 3.0).abs() < 1e-9);
        assert!((segs[0].length() - 3.96).abs() < 1e-9);
        assert_eq!(segs[0].support, 100);
    }

    #[test]
    fn corner_splits_at_the_corner() {
        let mut pts: Vec<Point2> = (0..50)
            .map(|i| Point2::new(2.0, -2.0 + i as f64 * 0.04))
            .collect();
        pts.extend((0..50).map(|i| Point2::new(2.0 - i as f64 * 0.04, 0.0)));
        let segs = run(&pts);
        assert_eq!(segs.len(), 2, "{segs:?}");
        let corner = Point2::new(2.0, 0.0);
        for s in &segs {
            let d = (s.start - corner).norm().min((s.end - corner).norm());
            assert!(d < 0.05, "segment end {d} m from the corner");
        }
    }

    #[test]
    fn single_outlier_does_not_split() {
        let mut pts: Vec<Point2> = (0..60)
            .map(|i| Point2::new(-1.0 + i as f64 * 0.04, 2.0))
            .collect();
        pts[30].y = 2.3;
        assert_eq!(run(&pts).len(), 1);
    }

    #[test]
    fn range_jump_breaks_clusters_and_short_pieces_are_dropped() {
        let mut pts: Vec<Point2> = (0..40)
            .map(|i| Point2::new(-1.0 + i as f64 * 0.04, 2.0))
            .collect();
        // A 5-point blob 1 m behind: too few points to be a segment.
        pts.extend((0..5).map(|i| Point2::new(0.6 + i as f64 * 0.04, 3.0)));
        pts.extend((0..40).map(|i| Point2::new(0.8 + i as f64 * 0.04, 2.0)));
        let segs = run(&pts);
        assert_eq!(segs.len(), 2, "{segs:?}");
        assert!(segs.iter().all(|s| (s.line.r_m - 2.0).abs() < 1e-9));
    }
}
