//! Incremental line tracking (Nguyen et al. Algorithm 3).
//!
//! A line starts from two points and grows by `step` points at a time (Nguyen et al.
//! add 5); after each addition the TLS line is refitted and the line condition checked:
//! every point of the line within `line_m` of it and its rms residual within the rms
//! limit ([`super::Common::max_rms_m`]): a line that would fail the rms filter ends
//! where it stops being one, and the next starts there, instead of growing over a
//! shallow bend and being dropped afterwards (issue 31). When a step of 5 fails, the line falls
//! back to adding one point at a time; when a single point fails, the line ends before
//! it and the next line starts there. Nguyen et al. do not give their line condition;
//! `line_m` is split-and-merge's threshold (5 cm), so the two compare on equal terms.
//! The check looks at every point of the line, so a line of L points costs O(L^2 / 5).

use super::split_merge::Prefix;
use super::{Common, Rng, ScanExtractor};
use crate::geom::Point2;
use crate::segment::Segment;

/// Incremental line tracking.
#[derive(Debug, Clone)]
pub struct Incremental {
    /// Points added per step before falling back to one. Default 5.
    pub step: usize,
    /// The line condition: every point within this distance, metres. Default 0.05.
    pub line_m: f64,
}

impl Default for Incremental {
    fn default() -> Self {
        Incremental {
            step: 5,
            line_m: 0.05,
        }
    }
}

impl ScanExtractor for Incremental {
    fn name(&self) -> &'static str {
        "incremental"
    }

    fn extract(&self, pts: &[Point2], common: &Common, _: &mut Rng, out: &mut Vec<Segment>) {
        let n = pts.len();
        let prefix = Prefix::new(pts);
        let fits = |s: usize, e: usize| {
            prefix.moments(s, e).fit(0.0).is_some_and(|f| {
                let l = f.line;
                let (c, sn) = (l.alpha_rad.cos(), l.alpha_rad.sin());
                f.rms_residual_m <= common.max_rms_m
                    && pts[s..e]
                        .iter()
                        .all(|q| (q.x * c + q.y * sn - l.r_m).abs() <= self.line_m)
            })
        };
        let mut s = 0;
        while s + 2 <= n {
            let mut e = s + 2;
            let mut step = self.step.max(1);
            while e < n {
                let next = (e + step).min(n);
                if fits(s, next) {
                    e = next;
                } else if step > 1 {
                    step = 1;
                } else {
                    break;
                }
            }
            if e - s >= common.min_points
                && let Some(seg) =
                    Segment::fit(prefix.moments(s, e), [&pts[s], &pts[e - 1]], common.sigma_m)
            {
                out.push(seg);
            }
            // The next line starts at the point that broke this one (the corner's other
            // side), or after a two-point start that never grew.
            s = if e - s > 2 { e } else { s + 1 };
        }
    }
}
