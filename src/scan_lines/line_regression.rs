//! Line regression (Nguyen et al. Algorithm 2, after Arras & Siegwart).
//!
//! 1. Fit a TLS line with its covariance to every window of `window` (N_f) consecutive
//!    points.
//! 2. The fidelity of window i is the sum of the Mahalanobis (chi-square) distances of
//!    its line to the lines of windows i-1 and i+1: low on a straight wall, high where
//!    the windows straddle a corner.
//! 3. Agglomerative clustering along the scan: a run of consecutive windows with
//!    fidelity below `fidelity_max` grows while the next window's line stays within the
//!    chi-square gate of the run's own fit; the run's points (the union of its windows)
//!    make one segment.
//!    The run's ends are trimmed of points farther than InlierThreshold from its fit
//!    (its last windows reach round a corner).
//! 4. Overlapping runs (neighbours share up to N_f - 1 points) are merged when their
//!    joint line keeps every point within `line_m` and its rms within the rms limit ("merge overlapped line segments and
//!    recompute line parameters"), then the shared chi-square merge runs.
//!
//! Nguyen et al. list N_f = 9 among their parameters (7 in the text); 9 is used. Their
//! thresholds are not published; both here are 99 % chi-square quantiles (the fidelity
//! sums two 2-degree distances): at the merge's 75 % gate one window in four would
//! break a straight wall.

use super::split_merge::Prefix;
use super::{Common, Rng, ScanExtractor, chi2};
use crate::geom::Point2;
use crate::segment::Segment;

/// Line regression.
#[derive(Debug, Clone)]
pub struct LineRegression {
    /// Sliding window size N_f. Default 9.
    pub window: usize,
    /// Largest fidelity of a window inside a segment. Default 13.28 (chi-square, 4
    /// degrees of freedom, 99 %).
    pub fidelity_max: f64,
    /// Chi-square gate of a window joining a run. Default 9.21 (2 degrees of freedom,
    /// 99 %).
    pub join_gate: f64,
    /// Overlapping runs merge when their joint line keeps every point within this,
    /// metres (split-and-merge's threshold). Default 0.05.
    pub line_m: f64,
}

impl Default for LineRegression {
    fn default() -> Self {
        LineRegression {
            window: 9,
            fidelity_max: 13.28,
            join_gate: 9.21,
            line_m: 0.05,
        }
    }
}

impl LineRegression {
    /// Points `a..b` without the end points farther than `d` from their fit: a run's
    /// last windows reach up to N_f - 1 points past its last good window, round a corner.
    fn trim(
        &self,
        pts: &[Point2],
        prefix: &Prefix,
        mut a: usize,
        mut b: usize,
        d: f64,
    ) -> (usize, usize) {
        while b - a > 2 {
            let Some(l) = prefix.moments(a, b).fit_line() else {
                break;
            };
            let (da, db) = (l.distance(&pts[a]), l.distance(&pts[b - 1]));
            if db > d && db >= da {
                b -= 1;
            } else if da > d {
                a += 1;
            } else {
                break;
            }
        }
        (a, b)
    }
}

impl ScanExtractor for LineRegression {
    fn name(&self) -> &'static str {
        "line-regression"
    }

    fn extract(&self, pts: &[Point2], common: &Common, _: &mut Rng, out: &mut Vec<Segment>) {
        let nf = self.window.max(3);
        if pts.len() < nf + 2 {
            return;
        }
        let prefix = Prefix::new(pts);
        let fit = |a: usize, b: usize| {
            Segment::fit(prefix.moments(a, b), [&pts[a], &pts[b - 1]], common.sigma_m)
        };
        let windows: Vec<Option<Segment>> = (0..=pts.len() - nf).map(|i| fit(i, i + nf)).collect();
        let nw = windows.len();
        let dist = |a: usize, b: usize| match (&windows[a], &windows[b]) {
            (Some(x), Some(y)) => chi2(x, y),
            _ => f64::INFINITY,
        };
        let fidelity: Vec<f64> = (0..nw)
            .map(|i| {
                if i == 0 || i + 1 == nw {
                    f64::INFINITY
                } else {
                    dist(i - 1, i) + dist(i, i + 1)
                }
            })
            .collect();
        // Runs of windows, as point ranges.
        let mut runs: Vec<(usize, usize)> = Vec::new();
        let mut i = 0;
        while i < nw {
            if fidelity[i] >= self.fidelity_max {
                i += 1;
                continue;
            }
            // Grow the run while windows stay good and agree with the run's fit.
            let start = i;
            let mut end = i + 1; // windows start..end
            while end < nw && fidelity[end] < self.fidelity_max {
                let grown = fit(start, end + nf);
                let agrees = match (&grown, &windows[end]) {
                    (Some(g), Some(w)) => chi2(g, w) < self.join_gate,
                    _ => false,
                };
                if !agrees {
                    break;
                }
                end += 1;
            }
            runs.push(self.trim(pts, &prefix, start, end - 1 + nf, common.inlier_m));
            i = end;
        }
        // Step 5: overlapping or adjacent runs (within a window of each other) whose joint fit keeps
        // every point within `line_m` are one segment.
        let mut merged: Vec<(usize, usize)> = Vec::with_capacity(runs.len());
        for (a, b) in runs {
            if let Some(last) = merged.last_mut()
                && a <= last.1 + nf
                && let Some(f) = prefix.moments(last.0, b).fit(0.0)
                && f.rms_residual_m <= common.max_rms_m
                && pts[last.0..b]
                    .iter()
                    .all(|q| f.line.distance(q) <= self.line_m)
            {
                last.1 = b;
                continue;
            }
            merged.push((a, b));
        }
        for (a, b) in merged {
            if let Some(seg) = fit(a, b) {
                out.push(seg);
            }
        }
    }
}
