//! The incremental method (001 s2.1): split-and-merge on each scan, each scan's segments
//! integrated into a global map as they come.
//!
//! Parameters ([`IncrementalConfig`], defaults in parentheses):
//! - `split_merge`: the per-scan extractor, see [`super::split_merge`].
//! - `combine_distance_m` (default 0.10): both end points of a scan segment must lie this close to
//!   the line of the map segment it joins (001: "10cm in our current system").
//! - `combine_overlap_m` (default 0.0): the two must overlap along the map segment's line by at
//!   least this much (001: "if s_l partly overlaps with s*"); negative values allow a gap.
//!
//! Algorithm, for each scan in log order:
//! 1. Extract the scan's segments (in parallel over scans: extraction of one scan does
//!    not depend on the map).
//! 2. For each scan segment `s_l`, find the map segment `s*` whose line is closest, the
//!    distance being the sum of the distances of `s_l`'s end points from the line of
//!    `s*`; candidates come from an R*-tree over the map segments' bounding boxes grown
//!    by `combine_distance_m`, so a look-up is O(log S).
//! 3. If both distances are within `combine_distance_m` and the two overlap, replace `s*`
//!    by the line fitted to the union of both point sets (001 eq. 1-2). The paper keeps
//!    the points and subsamples them to 20,000; we keep the points' moments instead,
//!    which refit the union exactly in O(1) with no subsampling. The new end points are
//!    the extreme projections of the four old end points onto the new line.
//! 4. Otherwise add `s_l` to the map.
//!
//! The integration is sequential in log order, as in the paper, so the result does not
//! depend on the number of threads.

use rstar::{AABB, Envelope, RTree, primitives::GeomWithData, primitives::Rectangle};
use serde::{Deserialize, Serialize};

use super::split_merge::{Scratch, SplitMergeConfig, extract_scan};
use super::{LineExtractor, MethodStats};
use crate::error::{Error, Result};
use crate::point_map::PointMap;
use crate::segment::Segment;

/// Parameters of the incremental method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IncrementalConfig {
    /// The per-scan split-and-merge extractor.
    pub split_merge: SplitMergeConfig,
    /// End-point distance for combining a scan segment with a map segment, metres
    /// (001: 10 cm). Default 0.10.
    pub combine_distance_m: f64,
    /// Required overlap along the map segment, metres; negative allows a gap. Default 0.
    pub combine_overlap_m: f64,
}

impl Default for IncrementalConfig {
    fn default() -> Self {
        IncrementalConfig {
            split_merge: SplitMergeConfig::default(),
            combine_distance_m: 0.10,
            combine_overlap_m: 0.0,
        }
    }
}

/// Entry in the R*-tree: a segment's bounding box and its slot in the map.
pub(crate) type BoxEntry = GeomWithData<Rectangle<[f64; 2]>, usize>;

/// The bounding box of `s`, grown by `margin` on each side.
pub(crate) fn grown_box(s: &Segment, margin: f64) -> AABB<[f64; 2]> {
    AABB::from_corners(
        [
            s.start.x.min(s.end.x) - margin,
            s.start.y.min(s.end.y) - margin,
        ],
        [
            s.start.x.max(s.end.x) + margin,
            s.start.y.max(s.end.y) + margin,
        ],
    )
}

pub(crate) fn box_entry(s: &Segment, slot: usize) -> BoxEntry {
    let b = grown_box(s, 0.0);
    GeomWithData::new(Rectangle::from_corners(b.lower(), b.upper()), slot)
}

/// Combines two segments: the exact TLS line of the union of their points, with end
/// points the extreme projections of all four end points onto it.
pub(crate) fn combine(a: &Segment, b: &Segment, sigma_floor_m: f64) -> Option<Segment> {
    let m = a.moments.combine(&b.moments);
    let mut s = Segment::fit(m, [&a.start, &a.end, &b.start, &b.end], sigma_floor_m)?;
    s.view = a.view + b.view;
    Some(s)
}

/// Overlap of `s` with `target` along `target`'s line, metres (negative: a gap).
pub(crate) fn overlap_along(target: &Segment, s: &Segment) -> f64 {
    let (lo, hi) = target.interval();
    let (a, b) = s.interval_on(&target.line);
    hi.min(b) - lo.max(a)
}

/// The global segment map under construction: slots plus an R*-tree over boxes that
/// contain each live segment. A slot's box only grows (a refit segment that stays inside
/// its old box keeps the tree untouched), so candidate look-ups stay conservative and
/// most updates cost nothing.
pub(crate) struct SegmentIndex {
    pub slots: Vec<Option<Segment>>,
    boxes: Vec<BoxEntry>,
    tree: RTree<BoxEntry>,
}

fn contains(outer: &BoxEntry, inner: &AABB<[f64; 2]>) -> bool {
    let o = outer.geom();
    let (lo, hi) = (o.lower(), o.upper());
    let (ilo, ihi) = (inner.lower(), inner.upper());
    lo[0] <= ilo[0] && lo[1] <= ilo[1] && hi[0] >= ihi[0] && hi[1] >= ihi[1]
}

impl SegmentIndex {
    pub fn new() -> SegmentIndex {
        SegmentIndex {
            slots: Vec::new(),
            boxes: Vec::new(),
            tree: RTree::new(),
        }
    }

    pub fn insert(&mut self, s: Segment) -> usize {
        let slot = self.slots.len();
        let entry = box_entry(&s, slot);
        self.tree.insert(entry);
        self.boxes.push(entry);
        self.slots.push(Some(s));
        slot
    }

    pub fn replace(&mut self, slot: usize, s: Segment) {
        let b = grown_box(&s, 0.0);
        if !contains(&self.boxes[slot], &b) {
            self.tree.remove(&self.boxes[slot]);
            let old = self.boxes[slot].geom();
            let merged = AABB::from_corners(old.lower(), old.upper()).merged(&b);
            let entry = GeomWithData::new(
                Rectangle::from_corners(merged.lower(), merged.upper()),
                slot,
            );
            self.tree.insert(entry);
            self.boxes[slot] = entry;
        }
        self.slots[slot] = Some(s);
    }

    /// Empties `slot`; its box stays in the tree and is skipped by look-ups.
    pub fn remove(&mut self, slot: usize) -> Option<Segment> {
        self.slots[slot].take()
    }

    /// Live slots whose boxes meet `s`'s box grown by `margin`, sorted.
    pub fn candidates(&self, s: &Segment, margin: f64) -> Vec<usize> {
        let mut v: Vec<usize> = self
            .tree
            .locate_in_envelope_intersecting(&grown_box(s, margin))
            .map(|e| e.data)
            .filter(|&i| self.slots[i].is_some())
            .collect();
        v.sort_unstable();
        v
    }

    pub fn into_segments(self) -> Vec<Segment> {
        self.slots.into_iter().flatten().collect()
    }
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
        let per_scan: Vec<Vec<Segment>> = map
            .scans
            .par_iter()
            .map_init(Scratch::default, |scratch, span| {
                let mut out = Vec::new();
                extract_scan(
                    &map.points[span.range()],
                    &span.origin,
                    &self.split_merge,
                    scratch,
                    &mut out,
                );
                out.into_iter()
                    .map(|s| s.seen_from_origin(&span.origin))
                    .collect::<Vec<_>>()
            })
            .collect();
        let scan_segments: usize = per_scan.iter().map(Vec::len).sum();

        // Steps 2-4: sequential integration in log order.
        let mut index = SegmentIndex::new();
        let mut combined = 0u64;
        for seg in per_scan.into_iter().flatten() {
            match self.closest(&index, &seg) {
                Some(slot) => {
                    let target = index.slots[slot]
                        .as_ref()
                        .expect("candidate slots are live");
                    if let Some(new) = combine(target, &seg, self.split_merge.sigma_floor_m) {
                        index.replace(slot, new);
                        combined += 1;
                    } else {
                        index.insert(seg);
                    }
                }
                None => {
                    index.insert(seg);
                }
            }
        }
        stats.insert("scan_segments".into(), scan_segments.into());
        stats.insert("combined".into(), combined.into());
        Ok(index.into_segments())
    }
}

impl IncrementalConfig {
    /// Step 2-3: the map segment to combine `seg` with, if any.
    fn closest(&self, index: &SegmentIndex, seg: &Segment) -> Option<usize> {
        let thr = self.combine_distance_m;
        let mut best: Option<(usize, f64)> = None;
        for slot in index.candidates(seg, thr) {
            let Some(target) = &index.slots[slot] else {
                continue;
            };
            let d1 = target.line.distance(&seg.start);
            let d2 = target.line.distance(&seg.end);
            if d1 > thr || d2 > thr {
                continue;
            }
            if overlap_along(target, seg) < self.combine_overlap_m {
                continue;
            }
            let d = d1 + d2;
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((slot, d));
            }
        }
        best.map(|(s, _)| s)
    }
}
