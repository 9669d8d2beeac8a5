//! Merge and extend (Sack & Burgard s2.2, last two steps), shared by every method.
//!
//! Parameters ([`MergeConfig`], defaults in parentheses):
//! - `band` (2.5 σ, 2 cm to 15 cm, 5 cm across sides): two segments are one wall when the
//!   line refitted on the union of their points keeps all four end points within the
//!   band the pair's own spread allows, see [`crate::segment_index`]. Both end points of
//!   the shorter must also lie within the band of the longer one's line.
//! - `max_angle_deg` (default 10): their directions differ by at most this much.
//! - `max_gap_m` (default 0.05): they must overlap along the longer one's line, or leave a gap of
//!   at most this much (a door, 0.8 m, stays open).
//! - `extend_m` (default 0.30): an end point moves to the intersection with a neighbouring
//!   segment's line when that corner is this close to the end point and to the
//!   neighbour's extent.
//! - `min_corner_deg` (default 30): only lines meeting at this angle or more form a corner
//!   (nearly parallel lines intersect far away).
//! - `max_trim_m` (default 0.03): an end point moves inwards (a trim) by at most this
//!   much, or by 2.5 times the spread of the neighbour's points about its line when
//!   that is more. A segment's end points are the extremes of its own points, so a
//!   longer trim would cut off a stretch of wall its points show: a wall that runs on
//!   past a jamb, a cupboard side or a pilaster. A wall's points do overshoot a true
//!   corner, by the noise of the neighbour's surface: by millimetres in a sharp map, by
//!   the width of the neighbour's band where registration blurs it; that much is
//!   trimmed.
//! - `view_distance_m` (default 0.10): for methods whose segments do not come from one scan
//!   (offline, EM), each point this close to a segment tells from where it was seen
//!   ([`observe`]).
//! - `heading_sigma_deg` (default 0.3), `position_sigma_m` (default 0.02): the blur of the
//!   logged poses of SLAM-corrected logs. Each point near a segment is weighted by its
//!   expected precision `1 / (σ_r² + σ_p² + (ρ σ_θ)²)` (`σ_r` = `sigma_floor_m`, `ρ` its
//!   range), unions are fitted on the weighted points, and each segment's expected error
//!   `σ_θ` × the median range of its points widens the band (up to
//!   `band.expected_max_m`, 0.30 m), so a far view, rotated by the heading error as a
//!   whole, joins the near views of its wall instead of staying beside it ([`observe`],
//!   [`crate::segment_index`]). 0 turns the weights off.
//! - `support_bin_m` (default 0.25), `min_supported_share` (default 0.5): after merge and
//!   extend, a segment with fewer than half of its bins holding a point is refused as a
//!   phantom ([`refuse_unsupported`]).
//!
//! Merge: segments are taken by support, largest first. Each absorbs every neighbour
//! (found in an R*-tree) with which it is one wall, refitting its line exactly from the
//! points' combined moments; this repeats until a full pass merges nothing, so the result
//! is a fixed point (running merge again changes nothing). Under registration blur a wall
//! seen from many poses comes out of every method as two or three nearly parallel
//! segments a few centimetres apart; these are fused because the band grows with their
//! spread, while the two faces of a thick wall, seen from opposite sides, are capped at
//! 5 cm and stay two, and chords of a curve, whose union is no longer one line, stay
//! apart.
//!
//! Extend: every end point's move is computed against the merged segments as they are,
//! then all moves are applied at once, so the result does not depend on order. An end
//! point only moves along its own line, so lines (and the error figure's fits) are
//! unchanged; segments grow into corners, and ends past a corner are trimmed only by
//! the noise of their points (`max_trim_m`), never below what their points show.

use serde::{Deserialize, Serialize};

use crate::geom::{Vector2, line_angle_between};
use crate::point_map::PointMap;
use crate::segment::{Segment, sort_segments};
use crate::segment_index::{BandConfig, SegmentIndex, overlap_along};

/// Parameters of merging and extending.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MergeConfig {
    /// Whether to merge collinear segments. Default true.
    pub merge: bool,
    /// The band within which two segments are one wall.
    pub band: BandConfig,
    /// Largest direction difference of two segments that merge, degrees. Default 10.
    pub max_angle_deg: f64,
    /// Largest gap bridged between collinear segments, metres. Default 0.05.
    pub max_gap_m: f64,
    /// Whether to extend segments into corners. Default true.
    pub extend: bool,
    /// Largest end-point move when extending, metres. Default 0.30.
    pub extend_m: f64,
    /// Smallest angle between lines that meet in a corner, degrees. Default 30.
    pub min_corner_deg: f64,
    /// Largest inward move of an end point (a trim at a corner), metres, unless 2.5
    /// spreads of the neighbour's points about its line are more. Default 0.03.
    pub max_trim_m: f64,
    /// Noise floor of the refitted covariance, metres. Default 0.01.
    pub sigma_floor_m: f64,
    /// Points this close to a segment tell from where it was seen (offline and EM,
    /// whose segments do not come from one scan), metres. Default 0.10.
    pub view_distance_m: f64,
    /// Standard deviation of the logged poses' heading error, degrees: each point near a
    /// segment is weighted by its expected precision `σ_r² / (σ_r² + (ρ σ_θ)²)` (`ρ` its
    /// range, `σ_r` = `sigma_floor_m`) where segments are refitted and where the band
    /// decides one wall or two ([`observe`]). Default 0.3 (SLAM-corrected logs); 0: every
    /// point weighs the same, as before.
    pub heading_sigma_deg: f64,
    /// Standard deviation of the logged poses' position error, metres, which every point
    /// has whatever its range (`σ_p` of [`Segment::wmoments`]). Default 0.02
    /// (SLAM-corrected logs).
    pub position_sigma_m: f64,
    /// Length of the bins along a segment for its support, metres ([`refuse_unsupported`]).
    /// Default 0.25.
    pub support_bin_m: f64,
    /// Share of a segment's bins that must hold a point of the map, or the segment is
    /// refused as a phantom through open floor ([`refuse_unsupported`]). Default 0.5; 0
    /// keeps every segment.
    pub min_supported_share: f64,
}

impl Default for MergeConfig {
    fn default() -> Self {
        MergeConfig {
            merge: true,
            band: BandConfig {
                max_m: 0.15,
                ..BandConfig::default()
            },
            max_angle_deg: 10.0,
            max_gap_m: 0.05,
            extend: true,
            extend_m: 0.30,
            min_corner_deg: 30.0,
            max_trim_m: 0.03,
            sigma_floor_m: 0.01,
            view_distance_m: 0.10,
            heading_sigma_deg: 0.3,
            position_sigma_m: 0.02,
            support_bin_m: 0.25,
            min_supported_share: 0.5,
        }
    }
}

/// A trim at a corner may reach this many spreads of the neighbour's surface
/// ([`MergeConfig::max_trim_m`]).
const TRIM_SPREADS: f64 = 2.5;

/// Width of a bin of the band-spread histogram, metres.
const BAND_BIN_M: f64 = 0.005;
/// Points looked at for the band spreads, at most about.
const BAND_SAMPLE: usize = 250_000;

/// Measures what merging needs to know of each segment from the points of `map`:
///
/// - [`Segment::view`], for segments that have none (offline, EM) and maps with scans:
///   each point within `view_distance_m` of a segment adds the unit vector towards its
///   scan's sensor to its nearest segment;
/// - [`Segment::band_m`]: `1.4826 ×` the median distance from the segment's line of the
///   points within `band_max_m` of it, inside its extent and seen from its side (a robust
///   standard deviation; the median comes from a histogram of 5 mm bins, over every
///   k-th point so that about 250,000 are looked at). Only segments with a possible merge
///   partner (a neighbour of nearly the same direction within the band) get one.
///
/// The per-point look-ups run in parallel; views are summed in point order and the
/// histograms hold integer counts, so the result does not depend on the number of
/// threads.
pub fn observe(segments: &mut [Segment], map: &PointMap, cfg: &MergeConfig) {
    use rayon::prelude::*;
    if segments.is_empty() || map.points.is_empty() {
        return;
    }
    let view_distance_m = cfg.view_distance_m;
    let need_views = map.has_scans() && segments.iter().any(|s| s.view.norm() == 0.0);
    let weigh = map.has_scans() && cfg.heading_sigma_deg > 0.0;
    // The weights need no million points: every `stride`-th (about BAND_SAMPLE), as the
    // band spreads below.
    let stride = map.points.len().div_ceil(BAND_SAMPLE).max(1);
    if need_views || weigh {
        let grid = crate::segment_index::SegmentGrid::new(segments, view_distance_m);
        let near = |p: &crate::geom::Point2| grid.nearest(p).map_or(u32::MAX, |(i, _)| i as u32);
        let sampled: Vec<u32> = if need_views {
            let nearest: Vec<u32> = map.points.par_iter().with_min_len(4096).map(near).collect();
            add_views(segments, map, &nearest);
            nearest.into_iter().step_by(stride).collect()
        } else {
            let idx: Vec<usize> = (0..map.points.len()).step_by(stride).collect();
            idx.par_iter()
                .with_min_len(4096)
                .map(|&k| near(&map.points[k]))
                .collect()
        };
        if weigh {
            refit_weighted(segments, map, &sampled, stride, cfg);
        }
    }
    band_spreads(segments, map, cfg);
}

/// Points within this many range-noise sigmas of a segment's line count for its
/// median range ([`Segment::expected_m`]).
const OWN_LINE_SIGMAS: f64 = 3.0;

/// Points whose precision-weighted moments refit a segment: at least this many.
const MIN_WEIGHTED_POINTS: f64 = 3.0;

impl MergeConfig {
    /// The error every point has whatever its range: `sqrt(σ_r² + σ_p²)`, metres.
    fn sigma0_m(&self) -> f64 {
        self.sigma_floor_m.hypot(self.position_sigma_m)
    }

    /// The precision weight `u² / σ²` of a point at range `range_m` ([`Segment::wmoments`]).
    fn precision_weight(&self, range_m: f64) -> f64 {
        let u = crate::segment::WEIGHT_UNIT_M;
        let s0 = self.sigma0_m();
        let h = range_m * self.heading_sigma_deg.to_radians();
        u * u / (s0 * s0 + h * h)
    }
}

/// Sets each segment's [`Segment::wmoments`] and [`Segment::expected_m`] from every
/// `stride`-th point nearest to it (`nearest[k / stride]` for point `k`, `u32::MAX` for
/// none), each weighted by its expected
/// precision. The expected error is `σ_θ` × the median range: a harmonic mean of the
/// points' variances was tried and is ruled by the few near points of the neighbouring
/// wall that lie nearer to a far view's line (docs/design/merge.md). The segment's own
/// line stays (refitting every line on the weighted points tilted walls seen closely
/// from few poses); unions are fitted on them ([`crate::segment_index`]). Summed in point
/// order, so the result does not depend on the number of threads.
fn refit_weighted(
    segments: &mut [Segment],
    map: &PointMap,
    nearest: &[u32],
    stride: usize,
    cfg: &MergeConfig,
) {
    let mut wm = vec![crate::geom::Moments::default(); segments.len()];
    let mut ranges: Vec<Vec<f32>> = vec![Vec::new(); segments.len()];
    let mut count = vec![0.0f64; segments.len()];
    for span in &map.scans {
        for k in span.range() {
            if !k.is_multiple_of(stride) {
                continue;
            }
            let i = nearest[k / stride];
            if i == u32::MAX {
                continue;
            }
            let p = &map.points[k];
            let range = (p - span.origin).norm();
            wm[i as usize].push(p, cfg.precision_weight(range));
            count[i as usize] += 1.0;
            // The median range counts only points on the segment's own line, so the few
            // near points of a neighbouring wall that lie nearer to a far view do not
            // make it look near.
            if segments[i as usize].line.distance(p) <= OWN_LINE_SIGMAS * cfg.sigma_floor_m {
                ranges[i as usize].push(range as f32);
            }
        }
    }
    let heading = cfg.heading_sigma_deg.to_radians();
    for (((s, m), mut r), n) in segments.iter_mut().zip(wm).zip(ranges).zip(count) {
        if n < MIN_WEIGHTED_POINTS || m.weight <= 0.0 {
            continue;
        }
        s.wmoments = m;
        s.wpoints = n;
        if !r.is_empty() {
            let mid = r.len() / 2;
            let (_, median, _) = r.select_nth_unstable_by(mid, f32::total_cmp);
            s.expected_m = f64::from(*median) * heading;
        }
    }
}

/// Adds to each segment without a view the unit vectors from its nearest points towards
/// their scans' sensors.
fn add_views(segments: &mut [Segment], map: &PointMap, nearest: &[u32]) {
    {
        let mut views = vec![Vector2::zeros(); segments.len()];
        for span in &map.scans {
            for k in span.range() {
                let i = nearest[k];
                if i == u32::MAX {
                    continue;
                }
                let d = span.origin - map.points[k];
                let n = d.norm();
                if n > 0.0 {
                    views[i as usize] += d / n;
                }
            }
        }
        for (s, v) in segments.iter_mut().zip(views) {
            if s.view.norm() == 0.0 {
                s.view = v;
            }
        }
    }
}

/// Sets [`Segment::band_m`] of the segments with a possible merge partner (see
/// [`observe`]).
fn band_spreads(segments: &mut [Segment], map: &PointMap, cfg: &MergeConfig) {
    use rayon::prelude::*;
    let band_max_m = cfg.band.max_m;
    // The sensor of each point, for the side test (none for point files).
    let mut origin_of: Vec<u32> = Vec::new();
    if map.has_scans() {
        origin_of = vec![u32::MAX; map.points.len()];
        for (si, span) in map.scans.iter().enumerate() {
            origin_of[span.range()].fill(si as u32);
        }
    }
    // Only segments that have a possible merge partner need their band: the grid holds
    // just those, so most points find an empty cell.
    let mut index = SegmentIndex::new();
    for s in segments.iter() {
        index.insert(s.clone());
    }
    let max_angle = cfg.max_angle_deg.to_radians();
    let partnered: Vec<usize> = (0..segments.len())
        .filter(|&i| {
            let s = &segments[i];
            index
                .candidates(s, band_max_m + cfg.max_gap_m)
                .into_iter()
                .any(|j| {
                    let o = &segments[j];
                    j != i
                        && line_angle_between(s.line.alpha_rad, o.line.alpha_rad) <= max_angle
                        && overlap_along(s, o) >= -cfg.max_gap_m
                })
        })
        .collect();
    if partnered.is_empty() {
        return;
    }
    let subset: Vec<Segment> = partnered.iter().map(|&i| segments[i].clone()).collect();
    let bins = ((band_max_m / BAND_BIN_M).ceil() as usize).max(1);
    let grid = crate::segment_index::SegmentGrid::new(&subset, band_max_m);
    let segs = &subset[..];
    let sides: Vec<f64> = segs.iter().map(|s| s.side_of(&s.line)).collect();
    const CHUNK: usize = 1 << 16;
    // A median needs no million points: every `stride`-th point, so the pass costs the
    // same on any map (at most about BAND_SAMPLE points).
    let stride = map.points.len().div_ceil(BAND_SAMPLE).max(1);
    let hist = map
        .points
        .par_chunks(CHUNK)
        .enumerate()
        .map(|(ci, chunk)| {
            let mut h = vec![0u32; segs.len() * bins];
            for (k, p) in chunk.iter().enumerate() {
                if !(ci * CHUNK + k).is_multiple_of(stride) {
                    continue;
                }
                let origin = origin_of
                    .get(ci * CHUNK + k)
                    .and_then(|&si| map.scans.get(si as usize))
                    .map(|span| span.origin);
                grid.for_each_near(p, |i| {
                    let s = &segs[i];
                    let d = s.line.distance(p);
                    if d >= band_max_m {
                        return;
                    }
                    let (lo, hi) = s.interval();
                    let t = s.line.along(p);
                    if t < lo || t > hi {
                        return;
                    }
                    if let Some(o) = origin
                        && sides[i].abs() >= 0.2
                        && s.line.signed_distance(&o).signum() != sides[i].signum()
                    {
                        return;
                    }
                    h[i * bins + ((d / BAND_BIN_M) as usize).min(bins - 1)] += 1;
                });
            }
            h
        })
        .reduce(
            || vec![0u32; segs.len() * bins],
            |mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    *x += y;
                }
                a
            },
        );
    for (i, &si) in partnered.iter().enumerate() {
        let s = &mut segments[si];
        let h = &hist[i * bins..(i + 1) * bins];
        let total: u64 = h.iter().map(|&c| u64::from(c)).sum();
        if total == 0 {
            continue;
        }
        let mut acc = 0u64;
        for (b, &c) in h.iter().enumerate() {
            acc += u64::from(c);
            if 2 * acc >= total {
                // The bin's centre as the median distance.
                s.band_m = 1.4826 * (b as f64 + 0.5) * BAND_BIN_M;
                break;
            }
        }
    }
}

/// What merging and extending did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MergeStats {
    /// Segments before merging.
    pub segments_in: usize,
    /// Segments absorbed into others.
    pub merged: usize,
    /// End points moved into corners.
    pub extended_ends: usize,
    /// Segments after merging.
    pub segments_out: usize,
    /// Segments refused as phantoms: most of their length holds no point
    /// ([`refuse_unsupported`]).
    pub refused_unsupported: usize,
}

/// Extensions at most (each followed by a merge pass).
const MAX_ROUNDS: usize = 4;

/// Merges collinear overlapping segments, then extends end points into corners, and
/// merges again after every extension until a merge pass finds nothing (at most 4
/// extensions). The output is sorted.
pub fn merge_and_extend(segments: Vec<Segment>, cfg: &MergeConfig) -> (Vec<Segment>, MergeStats) {
    let mut stats = MergeStats {
        segments_in: segments.len(),
        ..MergeStats::default()
    };
    let mut out = segments;
    // Extending can close a gap between two pieces of one wall, which then merge, so
    // every extension is followed by a merge pass; the loop ends when that pass finds
    // nothing (or nothing was extended), which is the state in which running the step
    // again changes nothing.
    for round in 0..=MAX_ROUNDS {
        let mut merged = 0;
        if cfg.merge {
            let (m, n) = merge_collinear(out, cfg);
            out = m;
            merged = n;
            stats.merged += n;
        }
        if (round > 0 && merged == 0) || round == MAX_ROUNDS || !cfg.extend {
            break;
        }
        let moved = extend_to_corners(&mut out, cfg);
        stats.extended_ends += moved;
        if moved == 0 {
            break;
        }
    }
    sort_segments(&mut out);
    stats.segments_out = out.len();
    (out, stats)
}

/// Points looked at in one piece of the support pass.
const SUPPORT_CHUNK: usize = 1 << 16;

/// Refuses phantom segments, lines through open floor: each segment's length is cut into
/// bins of `support_bin_m` (at least one), a bin is supported when a point of `map` lies
/// within `view_distance_m` of the segment's line inside it, and a segment with less
/// than `min_supported_share` of its bins supported is dropped. A wall seen at all is
/// seen along its length (its points are at most a beam spacing apart, and merging
/// bridges at most `max_gap_m`), so it keeps nearly every bin; a line fitted through
/// scattered clutter or across a room from the ends of two walls keeps few. Returns the
/// kept segments, in their order, and how many were refused. The bins are marked from
/// every point (no sampling: a wall seen once from afar has few points a bin), per chunk
/// of points in parallel; a mark is a set, so the result does not depend on the number
/// of threads.
pub fn refuse_unsupported(
    segments: Vec<Segment>,
    map: &PointMap,
    cfg: &MergeConfig,
) -> (Vec<Segment>, usize) {
    if cfg.min_supported_share <= 0.0 || segments.is_empty() || map.points.is_empty() {
        return (segments, 0);
    }
    let bin = cfg.support_bin_m;
    let mut offsets = Vec::with_capacity(segments.len() + 1);
    offsets.push(0usize);
    for s in &segments {
        let n = ((s.length() / bin).ceil() as usize).max(1);
        offsets.push(offsets[offsets.len() - 1] + n);
    }
    // First every `stride`-th point for all segments; then every point, for the segments
    // that came out short of support (few: a grid of them alone, so most points find an
    // empty cell).
    let stride = map.points.len().div_ceil(BAND_SAMPLE).max(1);
    let mut supported = vec![false; offsets[segments.len()]];
    let all: Vec<usize> = (0..segments.len()).collect();
    mark_support(&segments, &all, &offsets, map, stride, cfg, &mut supported);
    let short = |supported: &[bool], i: usize| {
        let bins = &supported[offsets[i]..offsets[i + 1]];
        let held = bins.iter().filter(|&&b| b).count();
        (held as f64) < cfg.min_supported_share * bins.len() as f64
    };
    let doubtful: Vec<usize> = all
        .iter()
        .copied()
        .filter(|&i| short(&supported, i))
        .collect();
    if stride > 1 && !doubtful.is_empty() {
        mark_support(&segments, &doubtful, &offsets, map, 1, cfg, &mut supported);
    }
    let before = segments.len();
    let kept: Vec<Segment> = segments
        .into_iter()
        .enumerate()
        .filter(|(i, _)| !short(&supported, *i))
        .map(|(_, s)| s)
        .collect();
    let refused = before - kept.len();
    (kept, refused)
}

/// Marks in `supported` the bins (`offsets`, see [`refuse_unsupported`]) of the segments
/// `which` that hold one of every `stride`-th point of `map`.
#[allow(clippy::too_many_arguments)]
fn mark_support(
    segments: &[Segment],
    which: &[usize],
    offsets: &[usize],
    map: &PointMap,
    stride: usize,
    cfg: &MergeConfig,
    supported: &mut [bool],
) {
    use rayon::prelude::*;
    let bin = cfg.support_bin_m;
    let reach = cfg.view_distance_m;
    let subset: Vec<Segment> = which.iter().map(|&i| segments[i].clone()).collect();
    let grid = crate::segment_index::SegmentGrid::new(&subset, reach);
    let pieces: Vec<Vec<u32>> = map
        .points
        .par_chunks(SUPPORT_CHUNK)
        .enumerate()
        .map(|(ci, chunk)| {
            let mut hit = Vec::new();
            for (k, p) in chunk.iter().enumerate() {
                if !(ci * SUPPORT_CHUNK + k).is_multiple_of(stride) {
                    continue;
                }
                grid.for_each_near(p, |j| {
                    let i = which[j];
                    let s = &segments[i];
                    if s.line.distance(p) > reach {
                        return;
                    }
                    let (lo, hi) = s.interval();
                    let t = s.line.along(p);
                    if t < lo || t > hi {
                        return;
                    }
                    let n = offsets[i + 1] - offsets[i];
                    let b = (((t - lo) / bin) as usize).min(n - 1);
                    hit.push((offsets[i] + b) as u32);
                });
            }
            hit.sort_unstable();
            hit.dedup();
            hit
        })
        .collect();
    for b in pieces.into_iter().flatten() {
        supported[b as usize] = true;
    }
}

/// The union of `a` and `b` when they are one wall.
fn fuse(a: &Segment, b: &Segment, cfg: &MergeConfig) -> Option<Segment> {
    let (long, short) = if b.length() > a.length() {
        (b, a)
    } else {
        (a, b)
    };
    if overlap_along(long, short) < -cfg.max_gap_m
        || line_angle_between(long.line.alpha_rad, short.line.alpha_rad)
            > cfg.max_angle_deg.to_radians()
    {
        return None;
    }
    let expected = cfg.heading_sigma_deg > 0.0;
    let w = cfg
        .band
        .width_with(long, short, cfg.sigma_floor_m, expected);
    if long.line.distance(&short.start) > w || long.line.distance(&short.end) > w {
        return None;
    }
    cfg.band.fuse_with(long, short, cfg.sigma_floor_m, expected)
}

fn merge_collinear(mut segments: Vec<Segment>, cfg: &MergeConfig) -> (Vec<Segment>, usize) {
    // Largest support first, ties by position, so the order is canonical.
    sort_segments(&mut segments);
    segments.sort_by_key(|s| std::cmp::Reverse(s.support));
    let mut index = SegmentIndex::new();
    for s in segments {
        index.insert(s);
    }
    let margin = cfg.band.max_m + cfg.max_gap_m;
    let mut merged = 0;
    loop {
        let mut changed = false;
        for slot in 0..index.slots.len() {
            while let Some(me) = index.slots[slot].clone() {
                let partner = index.candidates(&me, margin).into_iter().find_map(|o| {
                    if o == slot {
                        return None;
                    }
                    let other = index.slots[o].as_ref()?;
                    fuse(&me, other, cfg).map(|u| (o, u))
                });
                let Some((o, union)) = partner else { break };
                index.remove(o);
                index.replace(slot, union);
                merged += 1;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    (index.into_segments(), merged)
}

fn extend_to_corners(segments: &mut [Segment], cfg: &MergeConfig) -> usize {
    let mut index = SegmentIndex::new();
    for s in segments.iter() {
        index.insert(s.clone());
    }
    let min_angle = cfg.min_corner_deg.to_radians();
    // How far each segment's surface spreads about its line: its points' rms residual,
    // or the band measured around it when wider.
    let spread: Vec<f64> = segments
        .iter()
        .map(|s| {
            let rms = s.moments.fit(0.0).map_or(0.0, |f| f.rms_residual_m);
            rms.max(s.band_m)
        })
        .collect();
    let mut moves: Vec<(usize, bool, crate::geom::Point2)> = Vec::new();
    for (i, s) in segments.iter().enumerate() {
        for at_start in [true, false] {
            let e = if at_start { s.start } else { s.end };
            let mut best: Option<(f64, crate::geom::Point2)> = None;
            let probe = Segment {
                start: e,
                end: e,
                ..s.clone()
            };
            for j in index.candidates(&probe, cfg.extend_m) {
                if j == i {
                    continue;
                }
                let o = &segments[j];
                if line_angle_between(s.line.alpha_rad, o.line.alpha_rad) < min_angle {
                    continue;
                }
                let Some(x) = s.line.intersection(&o.line) else {
                    continue;
                };
                let d = (x - e).norm();
                if d > cfg.extend_m || o.distance(&x) > cfg.extend_m {
                    continue;
                }
                // The move must not flip the segment or eat most of it, nor cut off more
                // than the noise of its own points.
                let other_end = if at_start { s.end } else { s.start };
                if (x - other_end).norm() < 0.5 * s.length() {
                    continue;
                }
                let outward = (e - other_end).normalize();
                let max_trim = cfg.max_trim_m.max(TRIM_SPREADS * spread[j]);
                if (x - e).dot(&outward) < -max_trim {
                    continue;
                }
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, x));
                }
            }
            if let Some((d, x)) = best
                && d > 1e-9
            {
                moves.push((i, at_start, x));
            }
        }
    }
    for &(i, at_start, x) in &moves {
        if at_start {
            segments[i].start = x;
        } else {
            segments[i].end = x;
        }
    }
    moves.len()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{Moments, Point2};

    fn seg(a: (f64, f64), b: (f64, f64), n: usize) -> Segment {
        let pa = Point2::new(a.0, a.1);
        let pb = Point2::new(b.0, b.1);
        let pts: Vec<Point2> = (0..n)
            .map(|i| pa + (pb - pa) * (i as f64 / (n - 1) as f64))
            .collect();
        Segment::fit(Moments::of_points(&pts), &pts, 0.01).unwrap()
    }

    #[test]
    fn overlapping_collinear_pieces_merge_and_gaps_stay() {
        let segs = vec![
            seg((0.0, 0.0), (2.0, 0.0), 50),
            seg((1.5, 0.02), (4.0, 0.02), 60),
            // A door gap of 0.8 m: stays separate.
            seg((4.8, 0.0), (6.0, 0.0), 30),
        ];
        let cfg = MergeConfig {
            extend: false,
            ..MergeConfig::default()
        };
        let (out, stats) = merge_and_extend(segs, &cfg);
        assert_eq!(out.len(), 2, "{out:?}");
        assert_eq!(stats.merged, 1);
        assert_eq!(out[0].support, 110);
        assert!(
            out[0].start.x.abs() < 0.01 && (out[0].end.x - 4.0).abs() < 0.01,
            "{out:?}"
        );
    }

    #[test]
    fn merge_is_idempotent() {
        let segs = vec![
            seg((0.0, 0.0), (2.0, 0.0), 50),
            seg((1.9, 0.03), (3.0, 0.03), 30),
            seg((2.9, -0.02), (5.0, 0.0), 40),
            seg((0.0, 0.0), (0.0, 3.0), 40),
        ];
        let cfg = MergeConfig::default();
        let (once, _) = merge_and_extend(segs, &cfg);
        let (twice, stats) = merge_and_extend(once.clone(), &cfg);
        assert_eq!(stats.merged, 0);
        assert_eq!(once.len(), twice.len());
        for (a, b) in once.iter().zip(&twice) {
            assert!((a.start - b.start).norm() < 1e-9 && (a.end - b.end).norm() < 1e-9);
        }
    }

    /// A wall running 0.2 m past a perpendicular face (a jamb): the face grows down to
    /// the wall, and the wall keeps the 0.2 m its points show (it used to be cut at the
    /// face).
    #[test]
    fn a_wall_past_a_jamb_is_not_cut_at_it() {
        let segs = vec![
            seg((0.0, 0.0), (5.0, 0.0), 500),
            seg((4.8, 0.1), (4.8, 0.6), 50),
        ];
        let (out, _) = merge_and_extend(segs, &MergeConfig::default());
        let wall = out.iter().find(|s| s.length() > 4.0).expect("the wall");
        let far = wall.start.x.max(wall.end.x);
        assert!((far - 5.0).abs() < 1e-9, "{wall:?}");
        let face = out.iter().find(|s| s.length() < 1.0).expect("the face");
        let low = face.start.y.min(face.end.y);
        assert!(low.abs() < 1e-6, "the face meets the wall: {face:?}");
        // A corner overshot by less than the trim bound is still closed.
        let segs = vec![
            seg((0.0, 0.0), (3.02, 0.0), 60),
            seg((3.0, 0.1), (3.0, 2.0), 60),
        ];
        let (out, _) = merge_and_extend(segs, &MergeConfig::default());
        let wall = out
            .iter()
            .find(|s| s.start.y.abs() < 1e-3 && s.end.y.abs() < 1e-3);
        let wall = wall.expect("the wall");
        assert!(
            (wall.start.x.max(wall.end.x) - 3.0).abs() < 1e-6,
            "{wall:?}"
        );
    }

    /// A wall whose points run 8 cm past a blurred neighbour's line (the neighbour's
    /// points spread +-6 cm about it) is trimmed to the corner: 2.5 spreads allow it.
    /// Past a sharp neighbour the same 8 cm stay (more than `max_trim_m`).
    #[test]
    fn a_trim_may_reach_the_neighbours_blur() {
        let wall = seg((0.0, 0.0), (3.08, 0.0), 80);
        for (offset, trimmed) in [(0.06, true), (0.0, false)] {
            let pts: Vec<Point2> = (0..100)
                .map(|i| {
                    let side = if i % 2 == 0 { offset } else { -offset };
                    Point2::new(3.0 + side, 0.1 + i as f64 * 0.02)
                })
                .collect();
            let face = Segment::fit(Moments::of_points(&pts), &pts, 0.01).unwrap();
            let (out, _) = merge_and_extend(vec![wall.clone(), face], &MergeConfig::default());
            let w = out.iter().find(|s| s.length() > 2.0).expect("the wall");
            let far = w.start.x.max(w.end.x);
            // Trimmed: at the face's fitted line (within a centimetre of x = 3).
            let (want, tol) = if trimmed { (3.0, 0.01) } else { (3.08, 1e-6) };
            assert!((far - want).abs() < tol, "offset {offset}: {w:?}");
        }
    }

    #[test]
    fn extend_closes_a_corner() {
        let segs = vec![
            seg((0.2, 0.0), (3.0, 0.0), 60),
            seg((0.0, 0.15), (0.0, 3.0), 60),
        ];
        let (out, stats) = merge_and_extend(segs, &MergeConfig::default());
        assert_eq!(stats.extended_ends, 2);
        let corner = Point2::new(0.0, 0.0);
        for s in &out {
            assert!(
                (s.start - corner).norm() < 1e-6 || (s.end - corner).norm() < 1e-6,
                "{s:?}"
            );
        }
    }
}
