//! RANSAC (Nguyen et al. Algorithm 4) and the IST Lisbon landmark paper's variant.
//!
//! `ransac`: for each line, `per_line` samples of two distinct remaining points are
//! drawn, the points within InlierThreshold of a sample's line are its consensus, and
//! the largest consensus wins (Fischler & Bolles; Nguyen et al.'s pseudocode does not say
//! whether the first large enough consensus or the largest is taken: the first makes
//! random lines through 9 points of different walls); with at least MinNumPoints of
//! them the TLS line of the inliers is fitted, its inliers collected again, stored as a
//! segment, and the points within `remove_factor` InlierThresholds of it (default 1: its
//! inliers) are removed ([`super::Common::remove_factor`]). Stops when the trials are used up or fewer than MinNumPoints
//! points remain, or a line's best consensus is too small. Nguyen et al. use 1,000
//! trials.
//!
//! `ransac-ist` (the IST paper's Algorithm 1): each of `iterations` (N) draws `samples`
//! (S) points that span at most `max_span_deg` (D) of the scan, fits their TLS line,
//! takes the remaining points within `inlier_m` (X) of it; with more than `consensus`
//! (C) of them the TLS line of those is fitted and kept when its coefficient of
//! determination r^2 (the share of the scatter along the line) is at least 0.9, and the
//! points within `remove_factor` X of it are removed (the paper's 3X took the ends of
//! neighbouring walls at shallow bends; default 1, issue 31). Defaults S = 6, D = 10 degrees, X = InlierThreshold, C =
//! MinNumPoints, N = 1,000. One addition: before the r^2 test the consensus is collected
//! again around its own fit, up to `refits` times (3): a 6-point sample spread over 10
//! degrees is too short to aim a 2 cm band along a whole wall, and the paper's single
//! fit splits a wall into pieces.
//!
//! Neither uses the order of the points, so both can join collinear points of different
//! walls into one segment across a gap: Nguyen et al.'s explanation of RANSAC's false
//! positives, which clustering reduces; the shared gap rule ([`super::gaps`]) then cuts
//! such a segment where more than a few beams miss its line.

use super::{Common, Rng, ScanExtractor, fit_indices};
use crate::geom::{Line, Point2};
use crate::segment::Segment;

/// Nguyen et al.'s RANSAC.
#[derive(Debug, Clone)]
pub struct Ransac {
    /// Number of trials in all (N.Trials). Default 1,000.
    pub trials: usize,
    /// Samples drawn for each line, the largest consensus kept. Default 100.
    pub per_line: usize,
}

impl Default for Ransac {
    fn default() -> Self {
        Ransac {
            trials: 1000,
            per_line: 100,
        }
    }
}

pub(crate) fn within(pts: &[Point2], live: &[usize], line: &Line, d: f64) -> Vec<usize> {
    let (c, s) = (line.alpha_rad.cos(), line.alpha_rad.sin());
    live.iter()
        .copied()
        .filter(|&i| (pts[i].x * c + pts[i].y * s - line.r_m).abs() <= d)
        .collect()
}

pub(crate) fn remove(live: &mut Vec<usize>, gone: &[usize]) {
    // Both sorted ascending.
    let mut k = 0;
    live.retain(|i| {
        while k < gone.len() && gone[k] < *i {
            k += 1;
        }
        !(k < gone.len() && gone[k] == *i)
    });
}

impl ScanExtractor for Ransac {
    fn name(&self) -> &'static str {
        "ransac"
    }

    fn randomised(&self) -> bool {
        true
    }

    fn extract(&self, pts: &[Point2], common: &Common, rng: &mut Rng, out: &mut Vec<Segment>) {
        let mut live: Vec<usize> = (0..pts.len()).collect();
        let mut left = self.trials;
        while left > 0 && live.len() >= common.min_points.max(2) {
            // One line: the largest consensus of up to `per_line` samples.
            let mut best: Option<Vec<usize>> = None;
            for _ in 0..self.per_line.min(left) {
                left -= 1;
                let a = live[rng.below(live.len())];
                let b = live[rng.below(live.len())];
                let d = pts[b] - pts[a];
                if a == b || d.norm() < 1e-9 {
                    continue;
                }
                let line = Line::through(pts[a], d.y.atan2(d.x));
                let inliers = within(pts, &live, &line, common.inlier_m);
                if inliers.len() > best.as_ref().map_or(0, Vec::len) {
                    best = Some(inliers);
                }
            }
            let Some(inliers) = best.filter(|b| b.len() >= common.min_points) else {
                break;
            };
            let Some(first) = fit_indices(pts, &inliers, common) else {
                break;
            };
            let inliers = within(pts, &live, &first.line, common.inlier_m);
            if inliers.len() < common.min_points {
                break;
            }
            if let Some(seg) = fit_indices(pts, &inliers, common) {
                let gone = within(
                    pts,
                    &live,
                    &seg.line,
                    common.remove_factor * common.inlier_m,
                );
                out.push(seg);
                remove(&mut live, &gone);
            }
        }
    }
}

/// The RANSAC of the IST Lisbon landmark paper (*Discussion of the application of
/// several landmark extraction and matching algorithms*).
#[derive(Debug, Clone)]
pub struct RansacIst {
    /// Iterations N. Default 1,000.
    pub iterations: usize,
    /// Sample size S. Default 6.
    pub samples: usize,
    /// Largest angular span of a sample D, degrees. Default 10.
    pub max_span_deg: f64,
    /// Inlier distance X, metres; `None` = InlierThreshold. Default none.
    pub inlier_m: Option<f64>,
    /// Consensus C (more inliers than this); `None` = MinNumPoints. Default none.
    pub consensus: Option<usize>,
    /// Smallest coefficient of determination of a kept line. Default 0.9.
    pub min_r2: f64,
    /// Times the consensus is collected again around its own fit. Default 3.
    pub refits: usize,
}

impl Default for RansacIst {
    fn default() -> Self {
        RansacIst {
            iterations: 1000,
            samples: 6,
            max_span_deg: 10.0,
            inlier_m: None,
            consensus: None,
            min_r2: 0.9,
            refits: 3,
        }
    }
}

impl ScanExtractor for RansacIst {
    fn name(&self) -> &'static str {
        "ransac-ist"
    }

    fn randomised(&self) -> bool {
        true
    }

    fn extract(&self, pts: &[Point2], common: &Common, rng: &mut Rng, out: &mut Vec<Segment>) {
        let x = self.inlier_m.unwrap_or(common.inlier_m);
        let c = self.consensus.unwrap_or(common.min_points);
        let span = self.max_span_deg.to_radians();
        let bearing: Vec<f64> = pts.iter().map(|p| p.y.atan2(p.x)).collect();
        let mut live: Vec<usize> = (0..pts.len()).collect();
        let mut sample = Vec::with_capacity(self.samples);
        for _ in 0..self.iterations {
            if live.len() < self.samples.max(2) {
                break;
            }
            // RndSelect: a random centre point and others within D of it.
            let centre = bearing[live[rng.below(live.len())]];
            let near: Vec<usize> = live
                .iter()
                .copied()
                .filter(|&i| crate::geom::wrap_angle(bearing[i] - centre).abs() <= 0.5 * span)
                .collect();
            if near.len() < self.samples.max(2) {
                continue;
            }
            sample.clear();
            while sample.len() < self.samples {
                let i = near[rng.below(near.len())];
                if !sample.contains(&i) {
                    sample.push(i);
                }
            }
            sample.sort_unstable();
            let Some(first) = fit_indices(pts, &sample, common) else {
                continue;
            };
            let inliers = within(pts, &live, &first.line, x);
            if inliers.len() <= c {
                continue;
            }
            let Some(mut seg) = fit_indices(pts, &inliers, common) else {
                continue;
            };
            let mut inliers = inliers;
            for _ in 0..self.refits {
                let again = within(pts, &live, &seg.line, x);
                if again == inliers || again.len() <= c {
                    break;
                }
                match fit_indices(pts, &again, common) {
                    Some(s) => seg = s,
                    None => break,
                }
                inliers = again;
            }
            let (l1, l2) = seg.moments.eigenvalues();
            let r2 = if l1 + l2 > 0.0 {
                1.0 - l2 / (l1 + l2)
            } else {
                0.0
            };
            if r2 >= self.min_r2 {
                let gone = within(pts, &live, &seg.line, common.remove_factor * x);
                out.push(seg);
                remove(&mut live, &gone);
            }
        }
    }
}
