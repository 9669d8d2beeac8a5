//! Split-and-merge (Nguyen et al. Algorithm 1) and its iterative-end-point-fit variant.
//!
//! A set's line is its total-least-squares fit (`split-merge`) or the line through its
//! first and last points (`iepf`). When the TLS line's split position is at the set's
//! ends (an L-shaped set: its TLS line runs diagonally, its farthest points are the
//! ends, not the corner), `split-merge` splits by the end-point line instead. The split point is found with Nguyen et al.'s rule: two
//! adjacent points on the same side of the line, both farther than `split_m`; a single
//! far point is noise. Of all such pairs the farthest point splits, and belongs to both
//! halves (it is the corner). Sets are final when no such pair exists and their TLS
//! line's rms residual is within the rms limit ([`super::Common::max_rms_m`], 2 cm); a
//! set within `split_m` whose rms is above it (two walls meeting at a shallow bend: at
//! 12.9 degrees two 0.9 m walls stay within 2.5 cm of their joint line) is split again by
//! the same rule at the rms limit, or at its farthest point, instead of being dropped by
//! the rms filter afterwards (issue 31), when both halves are lines: each half's rms
//! within the limit or below 0.7 of the set's. A blurred or rough wall whose rms is above
//! the limit from noise alone is not cut into fragments (its halves are as rough). Then adjacent final sets whose joint fit keeps
//! every point within `split_m` and its rms within the limit are merged (line 6 of the
//! algorithm), and each set becomes the TLS fit of its points. The moments of any
//! index range come from prefix sums, so a fit costs O(1) and a scan O(n log n).
//!
//! `split_m` defaults to 5 cm (about 5 sigma of the 1 cm range noise: a real corner of
//! a wall is seen well beyond it, noise almost never is; Nguyen et al. do not give
//! theirs).

use super::{Common, Rng, ScanExtractor};
use crate::geom::{Line, Moments, Point2};
use crate::segment::Segment;

/// Split-and-merge.
#[derive(Debug, Clone)]
pub struct SplitMerge {
    /// Split distance, metres. Default 0.05.
    pub split_m: f64,
    /// Use the end-point line instead of the TLS line (iterative end-point fit).
    pub end_point_line: bool,
}

impl Default for SplitMerge {
    fn default() -> Self {
        SplitMerge {
            split_m: 0.05,
            end_point_line: false,
        }
    }
}

impl SplitMerge {
    /// The iterative-end-point-fit variant.
    pub fn iepf() -> SplitMerge {
        SplitMerge {
            end_point_line: true,
            ..SplitMerge::default()
        }
    }
}

/// Prefix sums `[x, y, xx, xy, yy]` for O(1) moments of index ranges.
pub(crate) struct Prefix(Vec<[f64; 5]>);

impl Prefix {
    pub(crate) fn new(pts: &[Point2]) -> Prefix {
        let mut acc = [0.0; 5];
        let mut v = Vec::with_capacity(pts.len() + 1);
        v.push(acc);
        for p in pts {
            acc[0] += p.x;
            acc[1] += p.y;
            acc[2] += p.x * p.x;
            acc[3] += p.x * p.y;
            acc[4] += p.y * p.y;
            v.push(acc);
        }
        Prefix(v)
    }

    /// Moments of points `a..b`.
    pub(crate) fn moments(&self, a: usize, b: usize) -> Moments {
        let (pa, pb) = (&self.0[a], &self.0[b]);
        let n = (b - a) as f64;
        let (sx, sy) = (pb[0] - pa[0], pb[1] - pa[1]);
        let (mx, my) = (sx / n, sy / n);
        Moments {
            weight: n,
            mean_x: mx,
            mean_y: my,
            sxx: (pb[2] - pa[2] - sx * mx).max(0.0),
            sxy: pb[3] - pa[3] - sx * my,
            syy: (pb[4] - pa[4] - sy * my).max(0.0),
        }
    }
}

/// Nguyen et al.'s split position in points `s..e` against `line`: of the pairs of
/// adjacent points on the same side, both farther than `thr`, the farthest point.
fn split_point(pts: &[Point2], s: usize, e: usize, l: &Line, thr: f64) -> Option<usize> {
    let (c, sn, r) = (l.alpha_rad.cos(), l.alpha_rad.sin(), l.r_m);
    let dist = |q: &Point2| q.x * c + q.y * sn - r;
    let mut best: Option<(usize, f64)> = None;
    let mut prev = dist(&pts[s]);
    for (i, q) in pts.iter().enumerate().take(e).skip(s + 1) {
        let cur = dist(q);
        if prev.abs() > thr && cur.abs() > thr && prev.signum() == cur.signum() {
            let (idx, v) = if cur.abs() >= prev.abs() {
                (i, cur.abs())
            } else {
                (i - 1, prev.abs())
            };
            if best.is_none_or(|(_, b)| v > b) {
                best = Some((idx, v));
            }
        }
        prev = cur;
    }
    best.map(|(i, _)| i)
}

/// An rms split is taken when both halves' rms residuals are at most this share of the
/// set's (or within the rms limit).
const RMS_SPLIT_GAIN: f64 = 0.7;

/// The point of `s..e`, ends excluded, farthest from `l`.
fn farthest(pts: &[Point2], s: usize, e: usize, l: &Line) -> Option<usize> {
    (s + 1..e - 1).max_by(|&a, &b| l.distance(&pts[a]).total_cmp(&l.distance(&pts[b])))
}

impl ScanExtractor for SplitMerge {
    fn name(&self) -> &'static str {
        if self.end_point_line {
            "iepf"
        } else {
            "split-merge"
        }
    }

    fn extract(&self, pts: &[Point2], common: &Common, _: &mut Rng, out: &mut Vec<Segment>) {
        if pts.len() < 2 {
            return;
        }
        let prefix = Prefix::new(pts);
        let thr = self.split_m;
        let mut stack = vec![(0usize, pts.len())];
        let mut done = Vec::new();
        while let Some((s, e)) = stack.pop() {
            if e - s < 3 {
                done.push((s, e));
                continue;
            }
            let end_line = || {
                let d = pts[e - 1] - pts[s];
                (d.norm() > 1e-9).then(|| Line::through(pts[s], d.y.atan2(d.x)))
            };
            let mut split = if self.end_point_line {
                end_line().and_then(|l| split_point(pts, s, e, &l, thr))
            } else {
                prefix
                    .moments(s, e)
                    .fit_line()
                    .and_then(|l| split_point(pts, s, e, &l, thr))
            };
            // An L-shaped set's TLS line runs diagonally and its farthest points are the
            // set's ends: split with the end-point line there instead.
            if !self.end_point_line && split.is_some_and(|p| p <= s + 1 || p + 2 >= e) {
                split = end_line().and_then(|l| split_point(pts, s, e, &l, thr));
            }
            // A set that keeps every point within `split_m` but is no line within the rms
            // limit (two walls at a shallow bend) is split again, not left to the filter.
            if split.is_none()
                && let Some(f) = prefix.moments(s, e).fit(0.0)
                && f.rms_residual_m > common.max_rms_m
            {
                split = split_point(pts, s, e, &f.line, common.max_rms_m)
                    .filter(|&p| p > s && p < e - 1)
                    .or_else(|| farthest(pts, s, e, &f.line))
                    .filter(|&p| {
                        // Only where two lines explain the set: noise (a blurred wall)
                        // split at its farthest point stays as far from its halves' lines.
                        let rms = |a, b| prefix.moments(a, b).fit(0.0).map(|f| f.rms_residual_m);
                        let limit = common.max_rms_m.max(RMS_SPLIT_GAIN * f.rms_residual_m);
                        p >= s + 2
                            && p + 3 <= e
                            && rms(s, p + 1).is_some_and(|r| r <= limit)
                            && rms(p, e).is_some_and(|r| r <= limit)
                    });
            }
            match split {
                Some(p) if p > s && p < e - 1 => {
                    stack.push((p, e));
                    stack.push((s, p + 1));
                }
                _ => done.push((s, e)),
            }
        }
        // Merge adjacent final sets whose joint fit keeps every point within the threshold
        // and its rms residual within the rms limit.
        let mut merged: Vec<(usize, usize)> = Vec::with_capacity(done.len());
        for (s, e) in done {
            if let Some(last) = merged.last_mut()
                && let Some(f) = prefix.moments(last.0, e).fit(0.0)
                && f.rms_residual_m <= common.max_rms_m
                && pts[last.0..e].iter().all(|q| f.line.distance(q) <= thr)
            {
                last.1 = e;
                continue;
            }
            merged.push((s, e));
        }
        // A split point belongs to both halves while splitting; in the end it goes to the
        // half whose line it lies nearer (else the other half reaches one beam past the
        // corner: 5-7 cm at grazing incidence).
        for k in 1..merged.len() {
            let ((a, b), (c, d)) = (merged[k - 1], merged[k]);
            if b != c + 1 || b - a < 3 || d - c < 3 {
                continue;
            }
            let dist = |x, y| {
                prefix
                    .moments(x, y)
                    .fit_line()
                    .map_or(f64::INFINITY, |l| l.distance(&pts[c]))
            };
            if dist(a, b) <= dist(c, d) {
                merged[k].0 += 1;
            } else {
                merged[k - 1].1 -= 1;
            }
        }
        for (s, e) in merged {
            if e - s >= common.min_points
                && let Some(seg) =
                    Segment::fit(prefix.moments(s, e), [&pts[s], &pts[e - 1]], common.sigma_m)
            {
                out.push(seg);
            }
        }
    }
}
