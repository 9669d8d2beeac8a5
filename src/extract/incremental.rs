//! The incremental method (Sack & Burgard s2.1): split-and-merge on each scan, each scan's segments
//! integrated into a global map as they come.
//!
//! Parameters ([`IncrementalConfig`], defaults in parentheses):
//! - `split_merge`: the per-scan extractor, see [`super::split_merge`].
//! - `combine_distance_m` (default 0.10): both end points of a scan segment must lie this close to
//!   the line of the map segment it joins (Sack & Burgard: "10cm in our current system").
//! - `combine_overlap_m` (default 0.0): the two must overlap along the map segment's line by at
//!   least this much (Sack & Burgard: "if s_l partly overlaps with s*"); negative values allow a gap.
//! - `band` (default 2.5 σ, 2 cm to 10 cm, 5 cm across sides): the union of the two must
//!   still be one line, see [`crate::segment_index`].
//! - `reconcile_angle_deg` (default 20): a scan segment that cannot combine gives up the
//!   part of it that overlaps map segments of a direction this close, seen from its side.
//!
//! Algorithm, for each scan in log order:
//! 1. Extract the scan's segments (in parallel over scans: extraction of one scan does
//!    not depend on the map). Each remembers its points and its sensor position.
//! 2. For each scan segment `s_l`, take the map segments `s*` whose line is close, the
//!    distance being the sum of the distances of `s_l`'s end points from the line of
//!    `s*`, closest first; candidates come from an R*-tree over the map segments'
//!    bounding boxes grown by `combine_distance_m`, so a look-up is O(log S).
//! 3. If both distances are within `combine_distance_m`, the two overlap, and the line
//!    fitted to the union of both point sets (Sack & Burgard eq. 1-2) is still one line, replace
//!    `s*` by the union. Still one line means split-and-merge would not split it again:
//!    `s*`'s end points and `s_l`'s points (no two adjacent ones on one side) lie within
//!    the pair's band (see [`crate::segment_index`]; here at most `split_threshold_m`).
//!    Checking `s_l`'s points, not only its end points, is what stops chords of a curve
//!    from growing: a short piece at the end of a long chord has its end points near the
//!    chord's line even when its points already bend away. The paper keeps the points and subsamples them to 20,000; we keep
//!    the points' moments instead, which refit the union exactly in O(1) with no
//!    subsampling. The new end points are the extreme projections of the four old end
//!    points onto the new line.
//! 4. Otherwise reconcile: the points of `s_l` that lie within `combine_distance_m` of a
//!    map segment of nearly the same direction (within `reconcile_angle_deg`), inside its
//!    extent and seen from the same side, are already in the map. When there are none,
//!    add `s_l` to the map. Otherwise `s_l` is cut to its runs of other points; each run
//!    long enough for a segment (the extractor's `min_points` and `min_length_m`) is
//!    refitted on its own points and integrated from step 2. Without this, a scan segment
//!    that fails the test is inserted whole over what it overlaps: on a curved wall the
//!    chords pile up (Sack & Burgard's method on the simulated round room: 103 m of segments for a
//!    31 m wall), and under registration blur one wall becomes two or three parallel
//!    lines.
//!
//! The integration is sequential in log order, as in the paper, so the result does not
//! depend on the number of threads.

use serde::{Deserialize, Serialize};

use super::split_merge::{Scratch, SplitMergeConfig, extract_scan_with};
use super::{LineExtractor, MethodStats};
use crate::error::{Error, Result};
use crate::geom::{Moments, Point2, line_angle_between};
use crate::point_map::PointMap;
use crate::segment::Segment;
use crate::segment_index::{BandConfig, SegmentIndex, combine, opposite_sides, overlap_along};

/// Parameters of the incremental method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IncrementalConfig {
    /// The per-scan split-and-merge extractor.
    pub split_merge: SplitMergeConfig,
    /// End-point distance for combining a scan segment with a map segment, metres
    /// (Sack & Burgard: 10 cm). Default 0.10.
    pub combine_distance_m: f64,
    /// Required overlap along the map segment, metres; negative allows a gap. Default 0.
    pub combine_overlap_m: f64,
    /// The band within which a union is still one line. Its `max_m` is the per-scan
    /// extractor's `split_threshold_m` (a union split-and-merge would split again is not
    /// one line).
    pub band: BandConfig,
    /// Largest direction difference for giving up overlapped points, degrees. Default 20.
    pub reconcile_angle_deg: f64,
    /// Another per-scan extractor of [`crate::scan_lines`] (`split-merge`, `iepf`,
    /// `incremental`, `line-regression`, `ransac`, `ransac-ist`, `hough`, `hough-ist`,
    /// `em`) instead of the built-in split-and-merge, run on each cluster with Nguyen et
    /// al.'s common parameters (MinNumPoints, MinLength and the noise floor from
    /// `split_merge`);
    /// randomised ones are seeded by the scan's index. Default none: the built-in one.
    pub scan_extractor: Option<String>,
}

impl Default for IncrementalConfig {
    fn default() -> Self {
        IncrementalConfig {
            split_merge: SplitMergeConfig::default(),
            combine_distance_m: 0.10,
            combine_overlap_m: 0.0,
            band: BandConfig::default(),
            reconcile_angle_deg: 20.0,
            scan_extractor: None,
        }
    }
}

/// A scan segment with the index range of its points in the point map and its scan's
/// sensor position.
struct Piece {
    seg: Segment,
    points: std::ops::Range<usize>,
    origin: Point2,
}

/// What integration did, for the report.
#[derive(Default)]
struct Counts {
    combined: u64,
    inserted: u64,
    reconciled: u64,
    pieces_dropped: u64,
}

impl LineExtractor for IncrementalConfig {
    fn name(&self) -> &'static str {
        "incremental"
    }

    fn extract(&self, map: &PointMap, stats: &mut MethodStats) -> Result<Vec<Segment>> {
        use rayon::prelude::*;
        if !map.has_scans() {
            return Err(Error::Method {
                method: "incremental",
                reason: "needs scans in beam order (a CARMEN log), but the input is a plain \
                         point file; use --method offline or --method em"
                    .into(),
            });
        }
        // Step 1: per-scan split-and-merge, in parallel; order is kept by collect.
        let per_scan: Vec<Vec<Piece>> = match &self.scan_extractor {
            None => map
                .scans
                .par_iter()
                .map_init(Scratch::default, |scratch, span| {
                    let mut out = Vec::new();
                    extract_scan_with(
                        &map.points[span.range()],
                        &span.origin,
                        &self.split_merge,
                        scratch,
                        &mut |seg, r| {
                            out.push(Piece {
                                seg: seg.seen_from_origin(&span.origin),
                                points: span.start + r.start..span.start + r.end,
                                origin: span.origin,
                            });
                        },
                    );
                    out
                })
                .collect(),
            Some(name) => {
                let e = crate::scan_lines::by_name(name).ok_or_else(|| {
                    Error::Config(format!(
                        "extract.incremental.scan_extractor: unknown extractor '{name}' (known: {})",
                        crate::scan_lines::names().join(", ")
                    ))
                })?;
                map.scans
                    .par_iter()
                    .enumerate()
                    .map(|(k, span)| self.scan_pieces(e.as_ref(), map, span, k as u64))
                    .collect()
            }
        };
        let scan_segments: usize = per_scan.iter().map(Vec::len).sum();

        // Steps 2-4: sequential integration in log order.
        let mut index = SegmentIndex::new();
        let mut counts = Counts::default();
        let mut queue: Vec<Piece> = Vec::new();
        let n_scans = per_scan.len() as u64;
        crate::progress::start("scans integrated", Some(n_scans));
        for (k, pieces) in per_scan.into_iter().enumerate() {
            for piece in pieces {
                queue.push(piece);
                while let Some(p) = queue.pop() {
                    self.integrate(&mut index, p, map, &mut queue, &mut counts);
                }
            }
            if k % 256 == 255 {
                crate::progress::advance(256);
            }
        }
        crate::progress::advance(n_scans % 256);
        stats.insert("scan_segments".into(), scan_segments.into());
        stats.insert("combined".into(), counts.combined.into());
        stats.insert("inserted".into(), counts.inserted.into());
        stats.insert("reconciled".into(), counts.reconciled.into());
        stats.insert("pieces_dropped".into(), counts.pieces_dropped.into());
        Ok(index.into_segments())
    }
}

impl IncrementalConfig {
    /// Steps 2-4 for one piece; pieces cut from it go onto `queue`.
    fn integrate(
        &self,
        index: &mut SegmentIndex,
        piece: Piece,
        map: &PointMap,
        queue: &mut Vec<Piece>,
        counts: &mut Counts,
    ) {
        let thr = self.combine_distance_m;
        let floor = self.split_merge.sigma_floor_m;
        // The union is one line when split-and-merge would not split it again.
        let band = BandConfig {
            max_m: self
                .band
                .max_m
                .min(self.split_merge.split_threshold_m)
                .min(thr),
            ..self.band
        };
        let seg = &piece.seg;
        let near = index.candidates(seg, thr);
        // Steps 2-3: the closest map segment whose union with `seg` is one line.
        let mut order: Vec<(f64, usize)> = Vec::new();
        for &slot in &near {
            let Some(target) = &index.slots[slot] else {
                continue;
            };
            let d1 = target.line.distance(&seg.start);
            let d2 = target.line.distance(&seg.end);
            if d1 > thr || d2 > thr || overlap_along(target, seg) < self.combine_overlap_m {
                continue;
            }
            order.push((d1 + d2, slot));
        }
        order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let pts = &map.points[piece.points.clone()];
        let mut target: Option<(usize, Segment)> = None;
        for &(_, slot) in &order {
            let Some(t) = &index.slots[slot] else {
                continue;
            };
            let w = band.width(t, seg, floor);
            let Some(u) = combine(t, seg, floor) else {
                continue;
            };
            if u.line.distance(&t.start) <= w
                && u.line.distance(&t.end) <= w
                && !splits(&u.line, pts, w)
            {
                target = Some((slot, u));
                break;
            }
        }
        // Step 4: the points other map segments of its direction, seen from its side,
        // already hold.
        let max_angle = self.reconcile_angle_deg.to_radians();
        let target_slot = target.as_ref().map(|(slot, _)| *slot);
        let overlapped: Vec<&Segment> = near
            .iter()
            .filter(|&&slot| Some(slot) != target_slot)
            .filter_map(|&slot| index.slots[slot].as_ref())
            .filter(|m| {
                line_angle_between(m.line.alpha_rad, seg.line.alpha_rad) <= max_angle
                    && !opposite_sides(m, seg)
                    && overlap_along(m, seg) > 0.0
            })
            .collect();
        let covered = |p: &Point2| {
            overlapped.iter().any(|m| {
                let (lo, hi) = m.interval();
                let t = m.line.along(p);
                t >= lo && t <= hi && m.line.distance(p) <= thr
            })
        };
        let flags: Vec<bool> = if overlapped.is_empty() {
            Vec::new()
        } else {
            pts.iter().map(covered).collect()
        };
        if !flags.iter().any(|&c| c) {
            match target {
                Some((slot, u)) => {
                    index.replace(slot, u);
                    counts.combined += 1;
                }
                None => {
                    index.insert(piece.seg);
                    counts.inserted += 1;
                }
            }
            return;
        }
        counts.reconciled += 1;
        // Runs of points not in the map yet.
        let sm = &self.split_merge;
        let mut k = 0;
        while k < flags.len() {
            if flags[k] {
                k += 1;
                continue;
            }
            let start = k;
            while k < flags.len() && !flags[k] {
                k += 1;
            }
            let run = &pts[start..k];
            let first = &run[0];
            let last = &run[run.len() - 1];
            let fitted = (run.len() >= sm.min_points.max(2))
                .then(|| Segment::fit(Moments::of_points(run), [first, last], floor))
                .flatten()
                .filter(|s| s.length() >= sm.min_length_m);
            match fitted {
                Some(s) => queue.push(Piece {
                    seg: s.seen_from_origin(&piece.origin),
                    points: piece.points.start + start..piece.points.start + k,
                    origin: piece.origin,
                }),
                None => counts.pieces_dropped += 1,
            }
        }
    }
}

impl IncrementalConfig {
    /// The pieces of one scan from a [`crate::scan_lines`] extractor: it runs on the
    /// scan's points relative to the sensor (lines do not depend on the frame's heading);
    /// each line's points are those within `split_threshold_m` of it inside its extent,
    /// cut into runs of consecutive beams (at a skip of more than one beam or a cluster
    /// gap); each run of at least MinNumPoints and MinLength is a piece, its segment the
    /// runs' TLS fit in the world frame.
    fn scan_pieces(
        &self,
        e: &dyn crate::scan_lines::ScanExtractor,
        map: &PointMap,
        span: &crate::point_map::ScanSpan,
        index: u64,
    ) -> Vec<Piece> {
        let sm = &self.split_merge;
        let common = crate::scan_lines::Common {
            min_points: sm.min_points,
            min_length_m: sm.min_length_m,
            sigma_m: sm.sigma_floor_m,
            cluster_gap_m: sm.cluster_gap_m,
            cluster_gap_per_m: sm.cluster_gap_per_m,
            ..crate::scan_lines::Common::default()
        };
        let world = &map.points[span.range()];
        let local: Vec<Point2> = world
            .iter()
            .map(|p| Point2::from(p - span.origin))
            .collect();
        let mut rng = crate::scan_lines::Rng::new(index.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let lines = crate::scan_lines::extract_scan(e, &local, true, &common, &mut rng);
        let mut out = Vec::with_capacity(lines.len());
        for l in lines {
            let (lo, hi) = l.interval();
            let idx: Vec<usize> = (0..local.len())
                .filter(|&i| {
                    let t = l.line.along(&local[i]);
                    l.line.distance(&local[i]) <= sm.split_threshold_m
                        && t >= lo - 1e-9
                        && t <= hi + 1e-9
                })
                .collect();
            // One piece per run of beams: the shared merge joins collinear pieces across
            // doors and gaps, and a piece must be a contiguous stretch of the scan.
            let mut a = 0;
            for b in 1..=idx.len() {
                let cut = b == idx.len() || {
                    let (p, q) = (idx[b - 1], idx[b]);
                    let range = local[p].coords.norm().min(local[q].coords.norm());
                    q - p > 2
                        || (local[q] - local[p]).norm()
                            > sm.cluster_gap_m + sm.cluster_gap_per_m * range
                };
                if !cut {
                    continue;
                }
                let run = &idx[a..b];
                a = b;
                if run.len() < sm.min_points {
                    continue;
                }
                let (i0, i1) = (run[0], run[run.len() - 1]);
                let mut m = Moments::default();
                for &i in run {
                    m.push(&world[i], 1.0);
                }
                if let Some(seg) = Segment::fit(m, [&world[i0], &world[i1]], sm.sigma_floor_m)
                    .filter(|s| s.length() >= sm.min_length_m)
                {
                    out.push(Piece {
                        seg: seg.seen_from_origin(&span.origin),
                        points: span.start + i0..span.start + i1 + 1,
                        origin: span.origin,
                    });
                }
            }
        }
        out
    }
}

/// True when split-and-merge would split `points` off `line`: two adjacent points on the
/// same side of it, both farther than `w` (Nguyen et al. Algorithm 1's rule; one far point is noise).
fn splits(line: &crate::geom::Line, points: &[Point2], w: f64) -> bool {
    let mut prev = 0.0f64;
    for p in points {
        let d = line.signed_distance(p);
        if d.abs() > w && prev.abs() > w && d.signum() == prev.signum() {
            return true;
        }
        prev = d;
    }
    false
}
