//! The offline method (Sack & Burgard s2.2, Fig. 1): a global iterative Hough transform over all
//! (filtered) points.
//!
//! Parameters ([`HoughConfig`], defaults in parentheses):
//! - `r_resolution_m` (0.01), `angle_resolution_deg` (0.5): accumulator bins. Nguyen et al. used
//!   1 cm and 0.9°; 0.5° matches the beam spacing of the 360-beam logs and puts the end of
//!   a 10 m wall at most 4.4 cm off a cell's line, which the refit below removes.
//! - `vote_half_width_m` (0.01): each point votes into the r-bins within this distance of
//!   its own r (3 bins at 1 cm): the accumulator is box-filtered along r, so sensor noise
//!   (σ ≈ 1 cm, Nguyen et al.'s SICK) and registration blur do not split a wall's votes over
//!   neighbouring cells. The 3-bin window (±1.5 cm) holds ~87 % of a wall's points at
//!   σ = 1 cm; a wider window was measured (docs/design/offline.md).
//! - `accu_min` (9): Sack & Burgard's ACCU_MIN, the smallest peak examined. A segment needs
//!   `min_points` points and nearly all of a wall's points vote in its cell, so a lower
//!   peak could not yield a segment; a higher one would lose short, sparsely seen walls.
//! - `inlier_distance_m` (0.05): the band around a peak's line whose points the segment
//!   takes. 3σ of the combined noise: σ_sensor = 1 cm (Nguyen et al.) and ~1.5 cm of registration
//!   blur in the SLAM-corrected logs give σ ≈ 1.8 cm, 3σ ≈ 5 cm. It is also the truth
//!   tolerance of the evaluation.
//! - `gap_m` (0.30): the points on a line are split into segments at gaps larger than
//!   this. Larger than the spacing of neighbouring beams on a wall seen from up to ~30 m
//!   (0.5° × 30 m = 26 cm at normal incidence; a global map is much denser), smaller than
//!   a door (≥ 0.7 m), so doors stay open. The same value as the incremental method's
//!   cluster gap.
//! - `min_points` (9), `min_length_m` (0.4): Nguyen et al.'s MinNumPoints and MinLength.
//! - `refine_iterations` (3): TLS refits of the band (step 4c).
//! - `use_normals` (true), `normal_neighbours` (5), `normal_max_spacing_m` (0.30),
//!   `normal_max_rms_m` (0.02), `normal_window_deg` (3.0): the local-normal restriction
//!   (step 1), see below.
//! - `reject_neighbours` (2): a rejected peak zeroes its cell and the cells within this
//!   many r-bins of it in its row that hold no more votes (see step 5).
//! - `index_cell_m` (0.10): cell of the point grid used for band queries (twice the band
//!   width: a query visits ~2 cells a row).
//! - `group_cell_m` (0.03), `group_sector_deg` (20): point groups (step 1b).
//! - `sigma_floor_m` (0.01): noise floor of the (r, α) covariance (Nguyen et al.'s σ_sensor).
//! - `max_accumulator_cells` (200 M): largest `(α, r)` range, cells. Only the blocks of
//!   64 r-bins that votes reach are stored (4 bytes a cell); the range itself costs 9
//!   bytes a block (directory and maxima), so the limit bounds those.
//!
//! Algorithm (Sack & Burgard Fig. 1):
//! 1. *Normals (optional).* With `use_normals` and per-scan beam order, each point's
//!    normal is the TLS line of its ±`normal_neighbours` beams in the same scan that lie
//!    within `normal_max_spacing_m` of it. A point with fewer than 3 such beams or an rms
//!    residual above `normal_max_rms_m` (a corner, clutter, a person's legs) has no
//!    reliable normal and casts no vote, though it can still join segments in step 4.
//!    Points with a normal vote only in the rows within `normal_window_deg` of it (the TLS
//!    normal of 11 beams spread over ~0.5 m with 1 cm noise has σ ≈ 1°, so ±3° keeps
//!    nearly every vote of a wall in its own row). Plain point files have no beam
//!    order: every point votes in every row.
//!
//!    The restriction casts far fewer votes and gives fewer, longer segments: clutter
//!    without a consistent normal no longer raises peaks (measurements:
//!    docs/design/offline.md).
//!
//!    *1b. Point groups* (the `groups` module of `extract`). A global map holds each wall many times
//!    over, and the search's costs (band queries, sorting a band, removing votes) grow
//!    with the points. Points in one `group_cell_m` square whose normals lie in one
//!    `group_sector_deg` sector (or that have none) become one point at their centroid,
//!    weighted by their count, voting in the rows of their mean normal. Weights make
//!    the accumulator, the largest run and `min_points` count points as before; the
//!    refit, the covariance and the end points use the members themselves, so a
//!    segment's moments and support are exactly its points'. What changes: a group
//!    joins a band or not as a whole (by its centroid, at most 2.1 cm from a member), and
//!    its members vote at the centroid's r and in the rows of their mean normal (a
//!    member's own normal is at most 20° off, against the ±3° window). This is not the
//!    subsampling Sack & Burgard's offline method does without: every point keeps its
//!    weight in the votes and its exact moments in the fit; only its position within a
//!    3 cm square is lost to the band and run tests.
//!
//!    Wider sectors put the members of corners in one group and give more, shorter
//!    segments; larger cells gain little more time (measurements of the cell and sector
//!    sizes: docs/design/offline.md).
//! 2. *Accumulator.* All votes are cast in `(α, r)`, `α ∈ [0°, 180°)`, signed `r` about the
//!    centre of the map's bounding box (the `accumulator` submodule). Counts are stored
//!    only in the blocks of r-bins that votes reach, so the memory follows the points,
//!    not the box (a campus's box is mostly empty); the counts and peaks are the dense
//!    array's.
//! 3. *Maximum.* The next maximum comes from per-row maxima: only the rows whose counts
//!    changed since the last round (the rows the removed points voted in, the row of a
//!    zeroed cell) are rescanned. Stop when the maximum is below `accu_min`.
//! 4. *Segment.* a) Collect the live points within `inlier_distance_m` of the peak cell's
//!    line through the point grid (only cells the band crosses are visited). b) Order
//!    them along the line, split at gaps larger than `gap_m`, take the run with the most
//!    points. c) Refit its line by total least squares (Sack & Burgard eq. 1-2) and collect again
//!    around the refitted line, within the run's extent grown by `gap_m`; repeat b-c up
//!    to `refine_iterations` times or until the run no longer changes. The refit is
//!    what makes the result independent of the accumulator's quantisation.
//! 5. *Reject or keep.* With fewer than `min_points` points or shorter than
//!    `min_length_m`, the peak cell is set to zero (Sack & Burgard: "we simply set the corresponding
//!    accumulator cell to zero"), and with it its r-neighbours within
//!    `reject_neighbours` bins that hold no more votes: their lines lie within 2 cm of
//!    the rejected one, so their 5 cm bands hold nearly the same points and would be
//!    rejected in turn (it cuts the rejected peaks to about a third for the same map:
//!    docs/design/offline.md). Otherwise the segment is the TLS fit of the run with its
//!    covariance, end points the extreme projections of its points; its groups are marked
//!    used and their votes subtracted (cost: the groups × their rows). Go to 3.
//! 6. Merging and extending (Sack & Burgard: "as in the incremental approach but without
//!    sub-sampling") is the shared [`crate::merge`] stage: segments carry their points'
//!    exact moments, so no subsampling is needed.
//!
//! Every loop terminates: each iteration zeroes a cell or uses up at least `min_points`
//! points.
//!
//! *Looking ahead.* With more than one thread the search examines (steps 4-5) the peak
//! and the next three peaks that would follow if each were rejected, in parallel. An
//! examination depends only on the peak's line and the live points, and live points only
//! go, so an examination whose band queries returned no point used since is exactly what
//! a fresh one would give; it is used when its peak comes up, else dropped. The
//! accumulator is only changed in the sequential order, and voting adds integers, so the
//! output is identical for any number of threads (tested on fr079 and 17 other logs: the
//! same maps bit for bit). Four examinations at once paid more than two, three, eight or
//! sixteen (measurements: docs/design/offline.md).
//!
//! Choices where Sack & Burgard is vague: the accumulator is box-filtered along r (above); the
//! "points close to the line" are a fixed band, not a vote-cell membership, so a point
//! whose own votes fell in a neighbouring cell still joins its wall; the segment is
//! refitted around its own TLS line before it is kept (step 4c).

mod accumulator;
mod index;

use std::collections::HashMap;
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::groups::Groups;
use super::{LineExtractor, MethodStats};
use crate::error::{Error, Result};
use crate::geom::{Line, Moments, Point2};
use crate::point_map::PointMap;
use crate::segment::Segment;
use accumulator::{Accumulator, Window};
use index::PointGrid;

/// Parameters of the offline Hough method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HoughConfig {
    /// Accumulator r bin, metres (Nguyen et al.: 1 cm). Default 0.01.
    pub r_resolution_m: f64,
    /// Accumulator angle bin, degrees (Nguyen et al.: 0.9). Default 0.5.
    pub angle_resolution_deg: f64,
    /// Each vote covers the r-bins within this distance of the point's r, metres.
    /// Default 0.01.
    pub vote_half_width_m: f64,
    /// Sack & Burgard's ACCU_MIN: stop when the accumulator maximum is below this. Default 9.
    pub accu_min: u32,
    /// Half-width of the band of points a peak's segment takes, metres (3σ). Default 0.05.
    pub inlier_distance_m: f64,
    /// Points along a line split into segments at gaps larger than this, metres.
    /// Default 0.30.
    pub gap_m: f64,
    /// Minimum points per segment (Nguyen et al.'s MinNumPoints). Default 9.
    pub min_points: usize,
    /// Minimum segment length, metres (Nguyen et al.'s MinLength). Default 0.4.
    pub min_length_m: f64,
    /// TLS refits of a peak's band before its segment is kept. Default 3.
    pub refine_iterations: usize,
    /// Restrict each point's votes to angles near its local normal. Default true.
    pub use_normals: bool,
    /// Beams on each side of a point in its scan used for its normal. Default 5.
    pub normal_neighbours: usize,
    /// Neighbouring beams farther than this from the point are not used, metres.
    /// Default 0.30.
    pub normal_max_spacing_m: f64,
    /// A normal fit with a larger rms residual is unreliable (no vote), metres.
    /// Default 0.02.
    pub normal_max_rms_m: f64,
    /// Points with a normal vote within this angle of it, degrees. Default 3.
    pub normal_window_deg: f64,
    /// A rejected peak also zeroes the cells within this many r-bins of it in its row
    /// that hold no more votes. Default 2.
    pub reject_neighbours: usize,
    /// Cell of the point grid for band queries, metres. Default 0.10.
    pub index_cell_m: f64,
    /// Points in one square of this size whose normals lie in the same
    /// `group_sector_deg` sector are voted, banded and ordered as one weighted point at
    /// their centroid, metres; 0: every point alone; at most `inlier_distance_m`.
    /// Default 0.03.
    pub group_cell_m: f64,
    /// Sector of normal angles within which points of one square group, degrees.
    /// Default 20.
    pub group_sector_deg: f64,
    /// Noise floor of the (r, α) covariance, metres (Nguyen et al.'s σ_sensor). Default 0.01.
    pub sigma_floor_m: f64,
    /// Largest accumulator range, cells: only the cells votes reach are stored (4 bytes
    /// each), the range costs 9 bytes per 64 cells. Default 200,000,000.
    pub max_accumulator_cells: u64,
}

impl Default for HoughConfig {
    fn default() -> Self {
        HoughConfig {
            r_resolution_m: 0.01,
            angle_resolution_deg: 0.5,
            vote_half_width_m: 0.01,
            accu_min: 9,
            inlier_distance_m: 0.05,
            gap_m: 0.30,
            min_points: 9,
            min_length_m: 0.4,
            refine_iterations: 3,
            use_normals: true,
            normal_neighbours: 5,
            normal_max_spacing_m: 0.30,
            normal_max_rms_m: 0.02,
            normal_window_deg: 3.0,
            reject_neighbours: 2,
            index_cell_m: 0.10,
            group_cell_m: 0.03,
            group_sector_deg: 20.0,
            sigma_floor_m: 0.01,
            max_accumulator_cells: 200_000_000,
        }
    }
}

/// Counters of one run, reported in the method stats.
#[derive(Debug, Default)]
struct Counters {
    peaks_taken: u64,
    peaks_rejected: u64,
    band_queries: u64,
    band_points: u64,
    grid_rebuilds: u64,
    early_rejects: u64,
    first_band_points: u64,
}

impl Counters {
    /// Adds the band and reject counts of one examined peak.
    fn add(&mut self, o: &Counters) {
        self.band_queries += o.band_queries;
        self.band_points += o.band_points;
        self.early_rejects += o.early_rejects;
        self.first_band_points += o.first_band_points;
    }
}

/// One peak examined (steps 4-5): the kept segment and its groups, or `None`; the live
/// groups its band queries returned; its counters. The outcome depends on nothing but
/// the peak's line and the live groups, and the live groups only shrink, so it stays
/// the outcome as long as every group in `seen` is live.
struct Examined {
    outcome: Option<(Segment, Vec<usize>)>,
    seen: Vec<u32>,
    counters: Counters,
}

impl HoughConfig {
    pub(crate) fn validate(&self) -> Result<()> {
        let positive = [
            ("extract.offline.r_resolution_m", self.r_resolution_m),
            (
                "extract.offline.angle_resolution_deg",
                self.angle_resolution_deg,
            ),
            ("extract.offline.inlier_distance_m", self.inlier_distance_m),
            ("extract.offline.gap_m", self.gap_m),
            ("extract.offline.index_cell_m", self.index_cell_m),
            ("extract.offline.group_sector_deg", self.group_sector_deg),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::Config(format!("{name} must be > 0, got {v}")));
            }
        }
        let non_negative = [
            ("extract.offline.vote_half_width_m", self.vote_half_width_m),
            ("extract.offline.min_length_m", self.min_length_m),
            (
                "extract.offline.normal_max_spacing_m",
                self.normal_max_spacing_m,
            ),
            ("extract.offline.normal_max_rms_m", self.normal_max_rms_m),
            ("extract.offline.normal_window_deg", self.normal_window_deg),
            ("extract.offline.sigma_floor_m", self.sigma_floor_m),
            ("extract.offline.group_cell_m", self.group_cell_m),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Config(format!("{name} must be >= 0, got {v}")));
            }
        }
        if self.group_cell_m > self.inlier_distance_m {
            return Err(Error::Config(format!(
                "extract.offline.group_cell_m ({} m) must be at most \
                 extract.offline.inlier_distance_m ({} m): a group joins a band as a whole",
                self.group_cell_m, self.inlier_distance_m
            )));
        }
        if self.max_accumulator_cells == 0 {
            return Err(Error::Config(
                "extract.offline.max_accumulator_cells must be >= 1".into(),
            ));
        }
        if self.normal_neighbours == 0 || self.normal_neighbours > 1000 {
            return Err(Error::Config(format!(
                "extract.offline.normal_neighbours must be from 1 to 1000 beams, got {}",
                self.normal_neighbours
            )));
        }
        if self.accu_min == 0 {
            return Err(Error::Config(
                "extract.offline.accu_min must be >= 1".into(),
            ));
        }
        if self.min_points < 2 {
            return Err(Error::Config(format!(
                "extract.offline.min_points must be >= 2, got {}",
                self.min_points
            )));
        }
        if self.angle_resolution_deg > 90.0 {
            return Err(Error::Config(format!(
                "extract.offline.angle_resolution_deg must be <= 90, got {}",
                self.angle_resolution_deg
            )));
        }
        Ok(())
    }

    /// Step 1: the normal angle of each point from its neighbouring beams, `None` when
    /// unreliable. In point order.
    fn normals(&self, map: &PointMap) -> Vec<Option<f64>> {
        let k = self.normal_neighbours;
        let max_sq = self.normal_max_spacing_m * self.normal_max_spacing_m;
        let per_scan: Vec<Vec<Option<f64>>> = map
            .scans
            .par_iter()
            .map(|span| {
                let pts = &map.points[span.range()];
                (0..pts.len())
                    .map(|i| {
                        let p = pts[i];
                        let lo = i.saturating_sub(k);
                        let hi = (i + k + 1).min(pts.len());
                        let mut m = Moments::default();
                        for q in &pts[lo..hi] {
                            if (q - p).norm_squared() <= max_sq {
                                m.push(q, 1.0);
                            }
                        }
                        if m.weight < 3.0 {
                            return None;
                        }
                        let fit = m.fit(0.0)?;
                        (fit.rms_residual_m <= self.normal_max_rms_m).then_some(fit.line.alpha_rad)
                    })
                    .collect()
            })
            .collect();
        let mut out: Vec<Option<f64>> = vec![None; map.points.len()];
        for (span, normals) in map.scans.iter().zip(per_scan) {
            out[span.range()].copy_from_slice(&normals);
        }
        out
    }

    /// Live points within the band of `line`, inside the box `[lo, hi]` and (when given)
    /// the interval `t` along the line, as [`sort_key`]s in ascending order (by `t` to
    /// 10 µm, then index).
    #[allow(clippy::too_many_arguments)]
    fn band(
        &self,
        grid: &PointGrid,
        line: &Line,
        lo: Point2,
        hi: Point2,
        t: Option<(f64, f64)>,
        counters: &mut Counters,
        seen: &mut Vec<u32>,
    ) -> Vec<u64> {
        let h = self.inlier_distance_m;
        let (c, s) = (line.alpha_rad.cos(), line.alpha_rad.sin());
        let mut out = Vec::new();
        grid.for_each_near_line(line, h, lo, hi, |i, [x, y]| {
            if (x * c + y * s - line.r_m).abs() > h {
                return;
            }
            let ti = c * y - s * x;
            if let Some((t0, t1)) = t
                && (ti < t0 || ti > t1)
            {
                return;
            }
            out.push(sort_key(ti, i));
        });
        out.sort_unstable();
        seen.extend(out.iter().map(|&k| k as u32));
        counters.band_queries += 1;
        counters.band_points += out.len() as u64;
        out
    }

    /// Step 4b: the run (between gaps larger than `gap_m`) with the most points (the
    /// largest weight of groups); ties go to the first along the line. Returns the run's
    /// groups and their weight.
    fn largest_run(&self, sorted: &[u64], weights: &[u32]) -> (Vec<usize>, u64) {
        let mut best = (0usize, 0usize, 0u64);
        let (mut start, mut weight) = (0, 0u64);
        for i in 0..sorted.len() {
            weight += u64::from(weights[(sorted[i] & 0xFFFF_FFFF) as usize]);
            if i + 1 == sorted.len() || key_t(sorted[i + 1]) - key_t(sorted[i]) > self.gap_m {
                if weight > best.2 {
                    best = (start, i + 1, weight);
                }
                (start, weight) = (i + 1, 0);
            }
        }
        let run = sorted[best.0..best.1]
            .iter()
            .map(|&k| (k & 0xFFFF_FFFF) as usize)
            .collect();
        (run, best.2)
    }

    /// Steps 4-5 for the peak line `line`.
    fn examine(
        &self,
        points: &[Point2],
        groups: &Groups,
        grid: &PointGrid,
        bounds: (Point2, Point2),
        line: Line,
    ) -> Examined {
        let mut counters = Counters::default();
        let mut seen = Vec::new();
        let outcome = self.segment_at(points, groups, grid, bounds, line, &mut counters, &mut seen);
        Examined {
            outcome,
            seen,
            counters,
        }
    }

    /// Steps 4-5 for the peak line `line`: the kept segment and its groups, or `None`.
    /// `points` are the map's points, `grid` holds the live groups.
    #[allow(clippy::too_many_arguments)]
    fn segment_at(
        &self,
        points: &[Point2],
        groups: &Groups,
        grid: &PointGrid,
        bounds: (Point2, Point2),
        line: Line,
        counters: &mut Counters,
        seen: &mut Vec<u32>,
    ) -> Option<(Segment, Vec<usize>)> {
        let band = self.band(grid, &line, bounds.0, bounds.1, None, counters, seen);
        counters.first_band_points += band.len() as u64;
        let (mut run, mut weight) = self.largest_run(&band, &groups.weights);
        let centroids = &groups.points;
        let mut query_line = line;
        for _ in 0..self.refine_iterations {
            // A run this short or sparse cannot make a segment: refitting tilts the line
            // by about an angle bin, which does not double a run's extent.
            if weight < self.min_points as u64
                || self.extent(centroids, &run, &query_line) < self.min_length_m
            {
                counters.early_rejects += 1;
                return None;
            }
            let m = member_moments(points, groups, &run);
            let fitted = m.fit_line()?;
            let (mut t0, mut t1) = (f64::INFINITY, f64::NEG_INFINITY);
            let (mut lo, mut hi) = (centroids[run[0]], centroids[run[0]]);
            for &i in &run {
                let p = &centroids[i];
                let t = fitted.along(p);
                t0 = t0.min(t);
                t1 = t1.max(t);
                lo = lo.inf(p);
                hi = hi.sup(p);
            }
            // Converged: the refitted line is within a few millimetres of the line the
            // run was collected around, over the run's whole extent.
            let moved = query_line
                .distance(&fitted.point_at(t0))
                .max(query_line.distance(&fitted.point_at(t1)));
            if moved < CONVERGED_M {
                break;
            }
            let grow = self.gap_m + self.inlier_distance_m;
            let lo = Point2::new(lo.x - grow, lo.y - grow);
            let hi = Point2::new(hi.x + grow, hi.y + grow);
            let band = self.band(
                grid,
                &fitted,
                lo,
                hi,
                Some((t0 - self.gap_m, t1 + self.gap_m)),
                counters,
                seen,
            );
            let (next, next_weight) = self.largest_run(&band, &groups.weights);
            query_line = fitted;
            if next == run {
                break;
            }
            (run, weight) = (next, next_weight);
        }
        if weight < self.min_points as u64 {
            return None;
        }
        let m = member_moments(points, groups, &run);
        let members = run.iter().flat_map(|&g| groups.members(g));
        let seg = Segment::fit(m, members.map(|&i| &points[i as usize]), self.sigma_floor_m)?;
        if seg.length() < self.min_length_m {
            return None;
        }
        Some((seg, run))
    }

    /// Extent of the points `run` along `line`, metres.
    fn extent(&self, points: &[Point2], run: &[usize], line: &Line) -> f64 {
        let (mut t0, mut t1) = (f64::INFINITY, f64::NEG_INFINITY);
        for &i in run {
            let t = line.along(&points[i]);
            t0 = t0.min(t);
            t1 = t1.max(t);
        }
        t1 - t0
    }
}

/// The exact moments of the points of groups `run`.
fn member_moments(points: &[Point2], groups: &Groups, run: &[usize]) -> Moments {
    Moments::of_points(
        run.iter()
            .flat_map(|&g| groups.members(g))
            .map(|&i| &points[i as usize]),
    )
}

/// Resolution of the along-line coordinate in band sort keys, metres.
const KEY_T_M: f64 = 1e-5;

/// Sort key of point `i` at coordinate `t` along a line: `t` quantised to [`KEY_T_M`]
/// (±21 km) in the high 32 bits, the index in the low 32, so one integer sort orders a
/// band by position with ties broken by index.
fn sort_key(t: f64, i: usize) -> u64 {
    let q = (t / KEY_T_M)
        .round()
        .clamp(i32::MIN as f64, i32::MAX as f64) as i64;
    (((q - i32::MIN as i64) as u64) << 32) | i as u64
}

/// The coordinate along the line of a [`sort_key`], metres.
fn key_t(k: u64) -> f64 {
    ((k >> 32) as i64 + i32::MIN as i64) as f64 * KEY_T_M
}

/// Peaks examined at once with more than one thread: the current one and those that
/// would follow it if each were rejected.
const LOOKAHEAD: usize = 4;

/// The peak `first` and the peaks [`Accumulator::max`] would return after it if each
/// were rejected in turn, `n` cells in all; the accumulator is left as it was.
fn rejection_chain(
    acc: &mut Accumulator,
    first: (u32, usize),
    n: usize,
    cfg: &HoughConfig,
) -> Vec<usize> {
    let mut cells = vec![first.1];
    let mut undo = vec![acc.zero_around_saved(first.1, cfg.reject_neighbours, first.0)];
    while cells.len() < n {
        let Some((count, cell)) = acc.max(cfg.accu_min) else {
            break;
        };
        cells.push(cell);
        undo.push(acc.zero_around_saved(cell, cfg.reject_neighbours, count));
    }
    for saved in undo.into_iter().rev() {
        acc.restore(saved);
    }
    cells
}

/// A refit that moves the line by less than this over its extent has converged, metres.
const CONVERGED_M: f64 = 0.002;

impl LineExtractor for HoughConfig {
    fn name(&self) -> &'static str {
        "offline"
    }

    fn extract(&self, map: &PointMap, stats: &mut MethodStats) -> Result<Vec<Segment>> {
        self.validate()?;
        let points = &map.points;
        let Some((lo, hi)) = map.bounds() else {
            return Ok(Vec::new());
        };
        if !(lo.x.is_finite() && lo.y.is_finite() && hi.x.is_finite() && hi.y.is_finite()) {
            return Err(Error::Method {
                method: "offline",
                reason: "the point map holds non-finite coordinates".into(),
            });
        }
        if points.len() > u32::MAX as usize {
            return Err(Error::Limit {
                what: "offline points",
                got: points.len() as u64,
                limit: u32::MAX as u64,
                setting: "(none: split the input)",
            });
        }
        let t_start = Instant::now();

        // Step 1: normals and vote windows.
        let n_a = ((180.0 / self.angle_resolution_deg).round() as usize).max(1);
        let k = (self.vote_half_width_m / self.r_resolution_m).round() as usize;
        let w = (self.normal_window_deg / self.angle_resolution_deg).round() as usize;
        let centre = Point2::from((lo.coords + hi.coords) * 0.5);
        let radius = 0.5 * (hi - lo).norm();
        let needed = Accumulator::cells_needed(radius, self.r_resolution_m, n_a, k);
        if needed > self.max_accumulator_cells {
            return Err(Error::Limit {
                what: "offline accumulator cells",
                got: needed,
                limit: self.max_accumulator_cells,
                setting: "extract.offline.max_accumulator_cells",
            });
        }
        let mut acc = Accumulator::new(centre, radius, self.r_resolution_m, n_a, k, w);
        let normals_used = self.use_normals && map.has_scans();
        let normals = if normals_used {
            self.normals(map)
        } else {
            vec![None; points.len()]
        };
        let voting = if normals_used {
            normals.iter().filter(|a| a.is_some()).count()
        } else {
            points.len()
        };
        let t_normals = t_start.elapsed().as_secs_f64();
        let t = Instant::now();
        let sector = self.group_sector_deg.to_radians();
        let groups = Groups::new(
            points,
            &normals,
            (lo, hi),
            self.group_cell_m,
            sector,
            "extract.offline.group_cell_m",
        )?;
        drop(normals);
        let windows: Vec<Window> = if normals_used {
            let window =
                |a: &Option<f64>| a.map_or(Window::None, |a| Window::Around(acc.row_of(a)));
            groups.normals.iter().map(window).collect()
        } else {
            vec![Window::All; groups.len()]
        };
        let t_groups = t.elapsed().as_secs_f64();

        // Step 2: vote.
        let t = Instant::now();
        let centroids = &groups.points;
        let votes = acc.vote_all(centroids, &groups.weights, &windows);
        let cells_held = acc.allocated_cells();
        let mut grid = PointGrid::with_filter(centroids, lo, hi, self.index_cell_m, |_| true);
        let t_vote = t.elapsed().as_secs_f64();

        // Steps 3-5: the iterative search, over the groups.
        let t = Instant::now();
        let mut used = vec![false; groups.len()];
        let mut live = groups.len();
        let mut segments = Vec::new();
        let mut counters = Counters::default();
        crate::progress::start("Hough peaks examined", None);
        // With more than one thread, the peaks that would follow if this one were
        // rejected are examined in parallel with it; an examination is used when its
        // peak comes up and it is still valid, so the result is the sequential one.
        let lookahead = if rayon::current_num_threads() > 1 {
            LOOKAHEAD
        } else {
            1
        };
        let mut ahead: HashMap<usize, Examined> = HashMap::new();
        while let Some((count, cell)) = acc.max(self.accu_min) {
            if (counters.peaks_taken + counters.peaks_rejected) % 64 == 63 {
                crate::progress::advance(64);
            }
            let valid = |e: &Examined| e.seen.iter().all(|&i| !used[i as usize]);
            let examined = match ahead.remove(&cell).filter(valid) {
                Some(e) => e,
                None => {
                    ahead.clear();
                    let cells = rejection_chain(&mut acc, (count, cell), lookahead, self);
                    let mut batch: Vec<(usize, Examined)> = cells
                        .par_iter()
                        .map(|&c| {
                            let line = acc.line_of(c);
                            (c, self.examine(points, &groups, &grid, (lo, hi), line))
                        })
                        .collect();
                    let first = batch.remove(0).1;
                    ahead.extend(batch);
                    first
                }
            };
            counters.add(&examined.counters);
            match examined.outcome {
                Some((seg, run)) => {
                    for &g in &run {
                        used[g] = true;
                        grid.remove(g);
                        acc.unvote(&centroids[g], windows[g], groups.weights[g]);
                    }
                    live -= run.len();
                    // The run's points may not have voted in this cell; never examine
                    // the same count twice.
                    if acc.get(cell) == count {
                        acc.zero(cell);
                    }
                    segments.push(seg);
                    counters.peaks_taken += 1;
                    // Drop used points from the grid once they are half of it, so band
                    // queries do not wade through them (O(N) each time, O(N log N) in all).
                    if 2 * live < grid.len() {
                        grid.compact();
                        counters.grid_rebuilds += 1;
                    }
                }
                None => {
                    acc.zero_around(cell, self.reject_neighbours, count);
                    counters.peaks_rejected += 1;
                }
            }
        }
        let t_search = t.elapsed().as_secs_f64();
        crate::progress::advance((counters.peaks_taken + counters.peaks_rejected) % 64);

        let used_points: u64 = (0..groups.len())
            .filter(|&g| used[g])
            .map(|g| u64::from(groups.weights[g]))
            .sum();
        let entries = [
            ("points", points.len() as u64),
            ("point_groups", groups.len() as u64),
            ("voting_points", voting as u64),
            ("votes", votes),
            ("accumulator_angle_bins", acc.n_a as u64),
            ("accumulator_r_bins", acc.n_r as u64),
            ("accumulator_cells_held", cells_held as u64),
            ("peaks_taken", counters.peaks_taken),
            ("peaks_rejected", counters.peaks_rejected),
            ("band_queries", counters.band_queries),
            ("band_points", counters.band_points),
            ("grid_rebuilds", counters.grid_rebuilds),
            ("early_rejects", counters.early_rejects),
            ("first_band_points", counters.first_band_points),
            ("points_in_segments", used_points),
        ];
        for (key, v) in entries {
            stats.insert(key.into(), v.into());
        }
        stats.insert("normals_used".into(), normals_used.into());
        let mut timings = serde_json::Map::new();
        timings.insert("normals".into(), t_normals.into());
        timings.insert("groups".into(), t_groups.into());
        timings.insert("vote".into(), t_vote.into());
        timings.insert("search".into(), t_search.into());
        stats.insert("timings_secs".into(), timings.into());
        Ok(segments)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall(a: (f64, f64), b: (f64, f64), n: usize, noise: f64) -> Vec<Point2> {
        let pa = Point2::new(a.0, a.1);
        let pb = Point2::new(b.0, b.1);
        let d = (pb - pa).normalize();
        let nrm = crate::geom::Vector2::new(-d.y, d.x);
        (0..n)
            .map(|i| {
                let f = i as f64 / (n - 1) as f64;
                // Deterministic zig-zag noise.
                let e = noise * ((i * 7919 % 13) as f64 / 6.0 - 1.0);
                pa + (pb - pa) * f + nrm * e
            })
            .collect()
    }

    fn run(points: Vec<Point2>, cfg: &HoughConfig) -> Vec<Segment> {
        let map = PointMap {
            points,
            scans: Vec::new(),
        };
        cfg.extract(&map, &mut MethodStats::new()).unwrap()
    }

    #[test]
    fn finds_a_single_wall_with_tls_endpoints() {
        let pts = wall((0.0, 1.0), (4.0, 1.5), 200, 0.01);
        let segs = run(pts, &HoughConfig::default());
        assert_eq!(segs.len(), 1, "{segs:?}");
        let s = &segs[0];
        assert_eq!(s.support, 200);
        let (a, b) = if s.start.x < s.end.x {
            (s.start, s.end)
        } else {
            (s.end, s.start)
        };
        assert!((a - Point2::new(0.0, 1.0)).norm() < 0.02, "{s:?}");
        assert!((b - Point2::new(4.0, 1.5)).norm() < 0.02, "{s:?}");
    }

    #[test]
    fn splits_a_line_at_a_door_gap() {
        let mut pts = wall((0.0, 0.0), (3.0, 0.0), 150, 0.005);
        pts.extend(wall((3.8, 0.0), (6.0, 0.0), 110, 0.005));
        let segs = run(pts, &HoughConfig::default());
        assert_eq!(segs.len(), 2, "{segs:?}");
        let mut supports: Vec<u32> = segs.iter().map(|s| s.support).collect();
        supports.sort_unstable();
        assert_eq!(supports, vec![110, 150]);
    }

    #[test]
    fn grouped_points_keep_their_count_and_moments() {
        // Five passes over one wall: most 3 cm squares hold several points.
        let mut pts = Vec::new();
        for pass in 0..5 {
            let shift = pass as f64 * 0.0037;
            pts.extend(wall((shift, 0.0), (3.0 + shift, 0.3), 150, 0.008));
        }
        let grouped = run(pts.clone(), &HoughConfig::default());
        let alone = HoughConfig {
            group_cell_m: 0.0,
            ..HoughConfig::default()
        };
        let single = run(pts.clone(), &alone);
        assert_eq!(grouped.len(), 1, "{grouped:?}");
        assert_eq!(single.len(), 1, "{single:?}");
        let (g, s) = (&grouped[0], &single[0]);
        assert_eq!(g.support, 750);
        let exact = Moments::of_points(&pts);
        assert!((g.moments.mean_x - exact.mean_x).abs() < 1e-12);
        assert!((g.moments.mean_y - exact.mean_y).abs() < 1e-12);
        assert!((g.line.r_m - s.line.r_m).abs() < 1e-9);
        assert!((g.length() - s.length()).abs() < 1e-9, "{g:?} {s:?}");
    }

    #[test]
    fn groups_wider_than_the_band_are_a_config_error() {
        let cfg = HoughConfig {
            group_cell_m: 0.06,
            ..HoughConfig::default()
        };
        let err = cfg.validate().unwrap_err().to_string();
        assert!(
            err.contains("group_cell_m") && err.contains("inlier_distance_m"),
            "{err}"
        );
    }

    #[test]
    fn too_few_points_give_nothing() {
        let pts = wall((0.0, 0.0), (1.0, 0.0), 8, 0.0);
        assert!(run(pts, &HoughConfig::default()).is_empty());
    }

    #[test]
    fn bad_config_is_an_error() {
        let cfg = HoughConfig {
            r_resolution_m: 0.0,
            ..HoughConfig::default()
        };
        let map = PointMap {
            points: vec![Point2::new(0.0, 0.0); 3],
            scans: Vec::new(),
        };
        assert!(matches!(
            cfg.extract(&map, &mut MethodStats::new()),
            Err(Error::Config(_))
        ));
    }
}
