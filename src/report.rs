//! The run report and Sack & Burgard's per-point approximation error.
//!
//! The error figure of Sack & Burgard (Fig. 3, right): "the average distance of a data
//! point from a line segment ... we only considered points that were at most 1m away from
//! a line segment". Each point's nearest segment comes from a
//! [`SegmentGrid`]: a uniform grid whose cells list the segments within the cut-off, so
//! each query looks at a handful of segments. Queries run in parallel; distances are
//! collected in point order and reduced sequentially, so the figure does not depend on
//! the number of threads. (Why a grid and not an R*-tree: docs/design/evaluation.md.)

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::geom::Point2;
use crate::segment::Segment;
use crate::segment_index::SegmentGrid;

/// Parameters of the evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReportConfig {
    /// Points farther than this from every segment are left out of the error, metres
    /// (Sack & Burgard: 1 m). Default 1.0.
    pub max_distance_m: f64,
}

impl Default for ReportConfig {
    fn default() -> Self {
        ReportConfig {
            max_distance_m: 1.0,
        }
    }
}

/// Sack & Burgard's per-point approximation error.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ErrorStats {
    /// Points evaluated.
    pub points: u64,
    /// Points within `max_distance_m` of a segment.
    pub points_within: u64,
    /// `points_within / points`.
    pub fraction_within: f64,
    /// Mean distance of the points within `max_distance_m` (Sack & Burgard's figure), metres.
    pub mean_m: f64,
    /// Median of the same distances, metres.
    pub median_m: f64,
    /// 95th percentile of the same distances, metres.
    pub p95_m: f64,
    /// The cut-off, metres.
    pub max_distance_m: f64,
}

/// `fraction` (0 to 1) as a percentage that rounds honestly: one decimal, or as many
/// more (up to four) as it takes not to show 100.0 % for a fraction below one or 0.0 %
/// for one above zero ("99.97 %", not "100.0 %").
pub fn percent(fraction: f64) -> String {
    let p = 100.0 * fraction;
    let mut decimals = 1;
    while decimals < 4 {
        let shown = format!("{p:.decimals$}");
        let v: f64 = shown.parse().unwrap_or(p);
        let honest = (v != 100.0 || p >= 100.0) && (v != 0.0 || p <= 0.0);
        if honest {
            break;
        }
        decimals += 1;
    }
    format!("{p:.decimals$} %")
}

/// Distance from each point to its nearest segment when that is within
/// `max_distance_m`, `f64::INFINITY` otherwise. In point order.
pub fn nearest_segment_distances(
    points: &[Point2],
    segments: &[Segment],
    max_distance_m: f64,
) -> Vec<f64> {
    let grid = SegmentGrid::new(segments, max_distance_m);
    points
        .par_iter()
        .with_min_len(4096)
        .map(|p| grid.nearest(p).map_or(f64::INFINITY, |(_, d)| d))
        .collect()
}

/// Sack & Burgard's error of `segments` against `points`.
pub fn evaluate(points: &[Point2], segments: &[Segment], cfg: &ReportConfig) -> ErrorStats {
    let d = nearest_segment_distances(points, segments, cfg.max_distance_m);
    error_stats(d, cfg.max_distance_m)
}

/// Summarises point distances into [`ErrorStats`] (reordering them in place).
pub fn error_stats(mut distances: Vec<f64>, max_distance_m: f64) -> ErrorStats {
    let all = distances.len();
    distances.retain(|d| *d <= max_distance_m);
    let mut within = distances;
    let n = within.len();
    let mean = if n > 0 {
        within.iter().sum::<f64>() / n as f64
    } else {
        0.0
    };
    let mut quantile = |q: f64| {
        if n == 0 {
            return 0.0;
        }
        let k = ((n - 1) as f64 * q).round() as usize;
        *within.select_nth_unstable_by(k, f64::total_cmp).1
    };
    let median = quantile(0.5);
    let p95 = quantile(0.95);
    ErrorStats {
        points: all as u64,
        points_within: n as u64,
        fraction_within: if all == 0 { 0.0 } else { n as f64 / all as f64 },
        mean_m: mean,
        median_m: median,
        p95_m: p95,
        max_distance_m,
    }
}

/// Segment count and length.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SegmentStats {
    /// Number of segments.
    pub count: usize,
    /// Total length, metres.
    pub total_length_m: f64,
    /// Mean length, metres.
    pub mean_length_m: f64,
}

impl SegmentStats {
    /// Statistics of `segments`.
    pub fn of(segments: &[Segment]) -> SegmentStats {
        let total = crate::segment::total_length(segments);
        SegmentStats {
            count: segments.len(),
            total_length_m: total,
            mean_length_m: if segments.is_empty() {
                0.0
            } else {
                total / segments.len() as f64
            },
        }
    }
}

/// Wall-clock time of each stage, seconds.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct StageTimings {
    /// Loading and parsing the input.
    pub load: f64,
    /// Occupancy grid and dynamic-beam filter.
    pub filter: f64,
    /// Line extraction.
    pub extract: f64,
    /// Merging and extending.
    pub merge: f64,
    /// Error evaluation.
    pub evaluate: f64,
    /// PNG rendering.
    pub render: f64,
    /// Everything.
    pub total: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentages_round_honestly() {
        assert_eq!(percent(0.97), "97.0 %");
        assert_eq!(percent(1.0), "100.0 %");
        assert_eq!(percent(0.0), "0.0 %");
        assert_eq!(percent(0.99967), "99.97 %");
        assert_eq!(percent(0.999_996), "99.9996 %");
        assert_eq!(percent(0.000_3), "0.03 %");
        assert_eq!(percent(0.5), "50.0 %");
    }
    use crate::geom::Moments;

    /// The grid's answer equals a brute-force scan over all segments.
    #[test]
    fn grid_matches_brute_force() {
        let mut state = 12345u64;
        let mut rnd = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let segs: Vec<Segment> = (0..200)
            .map(|_| {
                let a = Point2::new(rnd() * 30.0, rnd() * 20.0);
                let b = a + crate::geom::Vector2::new(rnd() * 4.0 - 2.0, rnd() * 4.0 - 2.0);
                crate::segment::segment_between(a, b)
            })
            .collect();
        let pts: Vec<Point2> = (0..5000)
            .map(|_| Point2::new(rnd() * 34.0 - 2.0, rnd() * 24.0 - 2.0))
            .collect();
        let got = nearest_segment_distances(&pts, &segs, 1.0);
        for (p, g) in pts.iter().zip(&got) {
            let best = segs
                .iter()
                .map(|s| s.distance(p))
                .fold(f64::INFINITY, f64::min);
            let want = if best <= 1.0 { best } else { f64::INFINITY };
            assert!(
                (want.is_infinite() && g.is_infinite()) || (want - g).abs() < 1e-12,
                "{p:?}: grid {g}, brute force {want}"
            );
        }
    }

    #[test]
    fn error_of_points_near_a_wall() {
        let wall: Vec<Point2> = (0..11).map(|i| Point2::new(i as f64 * 0.1, 0.0)).collect();
        let seg = Segment::fit(Moments::of_points(&wall), &wall, 0.01).unwrap();
        let pts = vec![
            Point2::new(0.5, 0.02),
            Point2::new(0.5, -0.04),
            Point2::new(1.3, 0.0), // 0.3 m past the end
            Point2::new(0.5, 5.0), // outside 1 m: left out
        ];
        let e = evaluate(&pts, &[seg], &ReportConfig::default());
        assert_eq!(e.points, 4);
        assert_eq!(e.points_within, 3);
        assert!((e.mean_m - (0.02 + 0.04 + 0.3) / 3.0).abs() < 1e-9, "{e:?}");
        assert!((e.median_m - 0.04).abs() < 1e-9);
        assert!((e.fraction_within - 0.75).abs() < 1e-12);
    }
}
