//! Gaps in a line's support: a segment of a scan must be backed by returns on its line
//! along its whole length (issue 31: doorways stay open).
//!
//! **The rule.** Walking the scan's returns in beam order, take those within
//! [`Common::gap_band_m`] of the line and inside its extent (its support). Two
//! consecutive ones more than `max_gap_beams + 1` beam steps apart in bearing leave a gap
//! of more than [`Common::max_gap_beams`] beams in which the line was not seen: a door
//! (the beams went through it), an object in front of the wall (they stopped short), or
//! beams without a return (open space beyond the range limit). The segment is cut there.
//! A gap is counted in beams, not metres, because that is what the scan can tell apart:
//! one beam step is 2.6 cm on a wall 3 m ahead at 0.5 degree beams but 20 cm on a wall
//! seen at 15 m obliquely, and a door 0.8 m wide is 30 beams at 3 m and still 4 at 10 m
//! under 45 degrees. Three missing beams are allowed: a dark patch or a single
//! lost return must not cut a wall, and at 1 cm noise and a 4 cm band the chance that
//! four returns in a row of one wall fall outside it is below 1e-12. The global merge
//! asks the same of two map segments (`merge.max_gap_m`), in metres, because its points
//! come from many scans.
//!
//! **The beam step** is not passed in (the extractors see points only): it is the lower
//! quartile of the bearing steps of up to 32 pairs of consecutive returns spread over
//! the scan (beams are evenly spaced in bearing; a pair across a missing return has a
//! multiple of the step, so the quartile is the step while fewer than three quarters of
//! the sampled pairs straddle a loss).
//!
//! **Cost.** A segment whose support count already fills its bearing span up to
//! `max_gap_beams` missing beams cannot have such a gap (counting), which settles almost
//! every segment of the sequential extractors in O(1); only the others are walked, O(n).

use super::{Common, fit_indices};
use crate::geom::{Line, Point2};
use crate::segment::Segment;

/// Bearing difference of two sensor-frame points, radians, in [0, pi].
fn bearing_step(a: &Point2, b: &Point2) -> f64 {
    (a.x * b.y - a.y * b.x).atan2(a.x * b.x + a.y * b.y).abs()
}

/// One scan's returns and its beam step, for the gap rule.
pub struct ScanGaps<'a> {
    pts: &'a [Point2],
    step_rad: f64,
    /// The scan closes on itself (a 360 degree scan: last and first returns adjacent),
    /// found when first needed.
    closed: std::cell::OnceCell<bool>,
}

impl<'a> ScanGaps<'a> {
    /// The gap rule over `pts` (sensor frame, beam order).
    pub fn new(pts: &'a [Point2]) -> ScanGaps<'a> {
        let n = pts.len();
        let mut steps: Vec<f64> = Vec::with_capacity(64);
        if n >= 2 {
            let pairs = n - 1;
            let k = pairs.min(32);
            for j in 0..k {
                let i = j * pairs / k;
                let s = bearing_step(&pts[i], &pts[i + 1]);
                if s > 1e-9 {
                    steps.push(s);
                }
            }
        }
        steps.sort_by(f64::total_cmp);
        let step_rad = steps.get(steps.len() / 4).copied().unwrap_or(0.0);
        ScanGaps {
            pts,
            step_rad,
            closed: std::cell::OnceCell::new(),
        }
    }

    /// Whether the returns go round: last and first adjacent, and the bearing steps add
    /// up to more than half a turn.
    fn closed(&self, max: f64) -> bool {
        *self.closed.get_or_init(|| {
            let n = self.pts.len();
            n > 2
                && bearing_step(&self.pts[n - 1], &self.pts[0]) <= max
                && self
                    .pts
                    .windows(2)
                    .map(|w| bearing_step(&w[0], &w[1]))
                    .sum::<f64>()
                    > std::f64::consts::PI
        })
    }

    fn max_step(step_rad: f64, common: &Common) -> f64 {
        (common.max_gap_beams as f64 + 1.0) * step_rad * 1.05
    }

    /// True when a segment from `a` to `b` with `support` returns certainly has no gap:
    /// its bearing span holds at most `support + max_gap_beams` beams.
    fn surely_backed(&self, a: &Point2, b: &Point2, support: usize, common: &Common) -> bool {
        if self.step_rad <= 0.0 {
            return true;
        }
        let beams = bearing_step(a, b) / self.step_rad + 1.0;
        (support + common.max_gap_beams) as f64 + 0.5 >= beams
    }

    /// The support of `line` over `[lo, hi]` along it, cut at gaps: runs of indices into
    /// the points, in beam order (a run across the seam of a closed scan is one run).
    fn runs(&self, line: &Line, lo: f64, hi: f64, common: &Common) -> Vec<Vec<usize>> {
        let band = common.gap_band_m;
        let max = Self::max_step(self.step_rad, common);
        // Within `max` of each other in bearing, without an atan2 per point.
        let tan_max = max.min(1.5).tan();
        let close = |a: &Point2, b: &Point2| {
            let dot = a.x * b.x + a.y * b.y;
            dot > 0.0 && (a.x * b.y - a.y * b.x).abs() <= tan_max * dot
        };
        let mut runs: Vec<Vec<usize>> = Vec::new();
        let mut last: Option<usize> = None;
        for (i, p) in self.pts.iter().enumerate() {
            let t = line.along(p);
            if line.signed_distance(p).abs() > band || t < lo - band || t > hi + band {
                continue;
            }
            match last {
                Some(j) if close(&self.pts[j], p) => {
                    if let Some(r) = runs.last_mut() {
                        r.push(i);
                    }
                }
                _ => runs.push(vec![i]),
            }
            last = Some(i);
        }
        if runs.len() > 1 && self.closed(max) {
            let (first, end) = (runs[0][0], *runs[runs.len() - 1].last().unwrap_or(&0));
            if close(&self.pts[end], &self.pts[first]) {
                let head = runs.remove(0);
                if let Some(r) = runs.last_mut() {
                    r.extend(head);
                }
            }
        }
        runs
    }

    /// True when `seg` (of `support` returns) is backed along its whole extent.
    pub fn backed(&self, seg: &Segment, support: usize, common: &Common) -> bool {
        if self.surely_backed(&seg.start, &seg.end, support, common) {
            return true;
        }
        let (lo, hi) = seg.interval();
        self.runs(&seg.line, lo, hi, common).len() <= 1
    }

    /// `seg` cut at the gaps of its support: itself when backed, otherwise the TLS fit of
    /// each run of at least MinNumPoints returns.
    pub fn cut(&self, seg: Segment, common: &Common, out: &mut Vec<Segment>) {
        if self.surely_backed(&seg.start, &seg.end, seg.support as usize, common) {
            out.push(seg);
            return;
        }
        let (lo, hi) = seg.interval();
        let runs = self.runs(&seg.line, lo, hi, common);
        if runs.len() <= 1 {
            out.push(seg);
            return;
        }
        for run in runs {
            if run.len() >= common.min_points
                && let Some(s) = fit_indices(self.pts, &run, common)
            {
                out.push(s);
            }
        }
    }
}
