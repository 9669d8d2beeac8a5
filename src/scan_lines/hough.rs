//! The Hough transform per scan (Nguyen et al. Algorithm 5).
//!
//! Every point votes, in each of the `angle_res_deg` rows over [0, 180) degrees, for
//! the `r_res_m` bin of its signed `r = x cos a + y sin a`. The cell with the most votes
//! gives a line; below MinNumPoints votes the search ends. The remaining points within
//! InlierThreshold of the cell's line are its inliers: with at least MinNumPoints of
//! them their TLS line (Nguyen et al. fit it "to overcome" Hough's quantisation) is
//! stored and the points within `remove_factor` InlierThresholds of it (default 1: its
//! inliers) are removed, their
//! votes subtracted; with fewer, the cell is zeroed.
//! Bins as in Nguyen et al.: 1 cm and 0.9 degrees.

use super::{Common, Rng, ScanExtractor, fit_indices};
use crate::geom::{Line, Point2};
use crate::segment::Segment;

/// Per-scan Hough transform.
#[derive(Debug, Clone)]
pub struct Hough {
    /// r bin, metres. Default 0.01.
    pub r_res_m: f64,
    /// Angle bin, degrees. Default 0.9.
    pub angle_res_deg: f64,
}

impl Default for Hough {
    fn default() -> Self {
        Hough {
            r_res_m: 0.01,
            angle_res_deg: 0.9,
        }
    }
}

impl ScanExtractor for Hough {
    fn name(&self) -> &'static str {
        "hough"
    }

    fn extract(&self, pts: &[Point2], common: &Common, _: &mut Rng, out: &mut Vec<Segment>) {
        if pts.is_empty() {
            return;
        }
        let n_a = (180.0 / self.angle_res_deg).round().max(1.0) as usize;
        let r_max = pts.iter().map(|p| p.coords.norm()).fold(0.0, f64::max);
        let n_r = (2.0 * r_max / self.r_res_m).ceil() as usize + 2;
        let trig: Vec<(f64, f64)> = (0..n_a)
            .map(|a| (a as f64 * self.angle_res_deg).to_radians().sin_cos())
            .map(|(s, c)| (c, s))
            .collect();
        let bin = |p: &Point2, a: usize| {
            let (c, s) = trig[a];
            (((p.x * c + p.y * s + r_max) / self.r_res_m) as usize).min(n_r - 1)
        };
        let mut acc = vec![0u32; n_a * n_r];
        for p in pts {
            for a in 0..n_a {
                acc[a * n_r + bin(p, a)] += 1;
            }
        }
        let mut live: Vec<usize> = (0..pts.len()).collect();
        loop {
            let (cell, &votes) = acc
                .iter()
                .enumerate()
                .max_by_key(|&(i, v)| (*v, std::cmp::Reverse(i)))
                .unwrap_or((0, &0));
            if (votes as usize) < common.min_points {
                return;
            }
            let (a, b) = (cell / n_r, cell % n_r);
            let alpha = (a as f64 * self.angle_res_deg).to_radians();
            let r = (b as f64 + 0.5) * self.r_res_m - r_max;
            let line = Line::new(r, alpha);
            let (c, s) = (line.alpha_rad.cos(), line.alpha_rad.sin());
            let inliers: Vec<usize> = live
                .iter()
                .copied()
                .filter(|&i| (pts[i].x * c + pts[i].y * s - line.r_m).abs() <= common.inlier_m)
                .collect();
            let seg = (inliers.len() >= common.min_points)
                .then(|| fit_indices(pts, &inliers, common))
                .flatten();
            let Some(seg) = seg else {
                acc[cell] = 0;
                continue;
            };
            let gone = super::ransac::within(
                pts,
                &live,
                &seg.line,
                common.remove_factor * common.inlier_m,
            );
            out.push(seg);
            for &i in &gone {
                for a in 0..n_a {
                    let k = a * n_r + bin(&pts[i], a);
                    acc[k] = acc[k].saturating_sub(1);
                }
            }
            super::ransac::remove(&mut live, &gone);
        }
    }
}
