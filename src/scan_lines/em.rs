//! EM line fitting per scan (Nguyen et al. Algorithm 6).
//!
//! Up to `trials` (N1) times a random line is drawn (through two random remaining
//! points) and refined by EM: the E-step weights each point by the posterior of the
//! line against a uniform outlier class, `w = g / (g + g_out)` with `g =
//! exp(-d^2 / 2 sigma^2)` and `g_out = exp(-outlier_sigmas^2 / 2)`; the M-step refits
//! the weighted TLS line. Up to `steps` (N2) iterations, until the line moves by less
//! than 1e-6. A line is found when at least MinNumPoints remaining points lie within
//! InlierThreshold of it: their TLS line is stored and the points within
//! `remove_factor` InlierThresholds of it (default 1: its inliers) are removed; when no trial
//! finds one, the search ends. N1 = 50 and N2 = 200 as in Nguyen et al.; sigma is
//! sigma_sensor, the outlier level 3 sigma.

use super::{Common, Rng, ScanExtractor, fit_indices};
use crate::geom::{Line, Moments, Point2, wrap_angle};
use crate::segment::Segment;

/// Per-scan EM.
#[derive(Debug, Clone)]
pub struct Em {
    /// Random starts per line (N1). Default 50.
    pub trials: usize,
    /// EM iterations per start (N2). Default 200.
    pub steps: usize,
    /// Distance, in sigmas, at which a point is as likely an outlier as on the line.
    /// Default 3.
    pub outlier_sigmas: f64,
}

impl Default for Em {
    fn default() -> Self {
        Em {
            trials: 50,
            steps: 200,
            outlier_sigmas: 3.0,
        }
    }
}

impl ScanExtractor for Em {
    fn name(&self) -> &'static str {
        "em"
    }

    fn randomised(&self) -> bool {
        true
    }

    fn extract(&self, pts: &[Point2], common: &Common, rng: &mut Rng, out: &mut Vec<Segment>) {
        let sigma = common.sigma_m.max(1e-6);
        let g_out = (-0.5 * self.outlier_sigmas * self.outlier_sigmas).exp();
        let mut live: Vec<usize> = (0..pts.len()).collect();
        'lines: while live.len() >= common.min_points {
            for _ in 0..self.trials {
                let a = live[rng.below(live.len())];
                let b = live[rng.below(live.len())];
                let d = pts[b] - pts[a];
                if a == b || d.norm() < 1e-9 {
                    continue;
                }
                let mut line = Line::through(pts[a], d.y.atan2(d.x));
                for _ in 0..self.steps {
                    let (c, s) = (line.alpha_rad.cos(), line.alpha_rad.sin());
                    let mut m = Moments::default();
                    for &i in &live {
                        let dist = pts[i].x * c + pts[i].y * s - line.r_m;
                        let g = (-0.5 * (dist / sigma).powi(2)).exp();
                        let w = g / (g + g_out);
                        if w > 1e-9 {
                            m.push(&pts[i], w);
                        }
                    }
                    let Some(next) = m.fit_line() else { break };
                    let moved = (next.r_m - line.r_m).abs()
                        + wrap_angle(next.alpha_rad - line.alpha_rad).abs();
                    line = next;
                    if moved < 1e-6 {
                        break;
                    }
                }
                let (c, s) = (line.alpha_rad.cos(), line.alpha_rad.sin());
                let inliers: Vec<usize> = live
                    .iter()
                    .copied()
                    .filter(|&i| (pts[i].x * c + pts[i].y * s - line.r_m).abs() <= common.inlier_m)
                    .collect();
                if inliers.len() >= common.min_points
                    && let Some(seg) = fit_indices(pts, &inliers, common)
                {
                    let gone = super::ransac::within(
                        pts,
                        &live,
                        &seg.line,
                        common.remove_factor * common.inlier_m,
                    );
                    out.push(seg);
                    super::ransac::remove(&mut live, &gone);
                    continue 'lines;
                }
            }
            break;
        }
    }
}
