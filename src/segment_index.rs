//! The one home of the segment index and the union refit that the incremental method,
//! the merge step and EM share: an R*-tree over segment boxes (`SegmentIndex`), the
//! exact union refit from moments (`combine`), the rule that decides whether two
//! segments are one wall ([`BandConfig::fuse`]), and the uniform [`SegmentGrid`] for
//! nearest-segment queries with a cut-off (the per-point error of [`crate::report`] and
//! merging's side and band look-ups).
//!
//! # One wall or two
//!
//! Registration blur makes one wall seen from many poses a band a few centimetres wide,
//! and the band is wider where the poses were worse. A fixed threshold (Sack & Burgard's 10 cm) is
//! either too tight for a blurred wall (it comes out as two or three parallel lines) or
//! too loose for a curve (chords that combine grow past the curve). The band is taken
//! from the data instead: for segments `a` and `b`,
//!
//! ```text
//! w = clamp(k · sqrt(σ_a² + σ_b² + p_a² + p_b²), min_m, max_m)
//! ```
//!
//! with `σ` each segment's spread: the larger of its residual spread (the standard
//! deviation of its own points about its line, from its moments, at least the sensor
//! floor) and its band spread ([`Segment::band_m`]: the spread of all points near it seen
//! from its side, which under blur includes the points a duplicate took), and `p` the standard deviation
//! of each line's position at the middle of `b` (from the `(r, α)` covariance), `k` =
//! `sigmas`. The two are fused when the line refitted on the union of their points keeps
//! all four end points within `w`: the test split-and-merge applies to a set of points
//! (would this set be split again?), applied to the end points, which for two straight
//! pieces are the points farthest from the union's line. A union that fails stays two
//! segments: the split falls where the pieces meet.
//!
//! The two faces of a thick wall are two true lines 10-30 cm apart, each seen from its own
//! side; duplicates of one face are seen from the same side. Segments know where they
//! were seen from ([`Segment::view`]); when two were seen from opposite sides of their
//! common line, the band is capped at `opposite_max_m` (5 cm: a wall without thickness
//! seen from both sides still becomes one line, two faces 10 cm apart stay two).
//!
//! Far views: a heading error rotates a whole scan about its sensor, so a wall seen from
//! range `ρ` may lie `ρ σ_θ` beside its near views though its own points are sharp. The
//! merge step gives each segment that expected error ([`Segment::expected_m`]) and its
//! precision-weighted moments ([`Segment::wmoments`]); [`BandConfig::width_with`] counts the
//! expected error as spread and lets the band pass `max_m`, up to `expected_max_m`, and
//! the union refit uses the weighted moments.

use rstar::{AABB, Envelope, RTree, primitives::GeomWithData, primitives::Rectangle};
use serde::{Deserialize, Serialize};

use crate::cells::CellIndex;
use crate::geom::Point2;
use crate::segment::Segment;

/// How wide a band two segments may share and still be one wall (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BandConfig {
    /// Band half-width in standard deviations of the pair's spread, `k`. Default 2.5.
    pub sigmas: f64,
    /// Narrowest band, metres. Default 0.02.
    pub min_m: f64,
    /// Widest band, metres. Default 0.10 (the incremental method, Sack & Burgard's 10 cm) or
    /// 0.15 (the merge step, the widest blur band of real logs).
    pub max_m: f64,
    /// Widest band between segments seen from opposite sides, metres. Default 0.05.
    pub opposite_max_m: f64,
    /// Widest band when a segment's expected error ([`Segment::expected_m`], far views
    /// under heading blur) asks for more than `max_m`, metres. Default 0.30.
    #[serde(default = "default_expected_max_m")]
    pub expected_max_m: f64,
}

fn default_expected_max_m() -> f64 {
    0.30
}

impl Default for BandConfig {
    fn default() -> Self {
        BandConfig {
            sigmas: 2.5,
            min_m: 0.02,
            max_m: 0.10,
            opposite_max_m: 0.05,
            expected_max_m: default_expected_max_m(),
        }
    }
}

/// Segments whose mean view along the normal is below this are taken as seen from no
/// side in particular (edge-on, or from both sides).
const MIN_SIDE: f64 = 0.2;

/// True when `a` and `b` were seen from opposite sides of `a`'s line.
pub fn opposite_sides(a: &Segment, b: &Segment) -> bool {
    let sa = a.side_of(&a.line);
    let sb = b.side_of(&a.line);
    sa.abs() >= MIN_SIDE && sb.abs() >= MIN_SIDE && sa * sb < 0.0
}

fn midpoint(s: &Segment) -> Point2 {
    Point2::from((s.start.coords + s.end.coords) * 0.5)
}

impl BandConfig {
    /// The band half-width `w` of the pair, metres, for point noise at least
    /// `sigma_floor_m`; capped at `opposite_max_m` for segments seen from opposite sides.
    pub fn width(&self, a: &Segment, b: &Segment, sigma_floor_m: f64) -> f64 {
        self.width_with(a, b, sigma_floor_m, false)
    }

    /// [`BandConfig::width`], with each segment's expected error
    /// ([`Segment::expected_m`]) counted as its spread when `expected` is set: a far
    /// view's own points are sharp, but under heading blur the whole view may lie that
    /// far beside the wall. The band may then grow past `max_m` to `sigmas` expected
    /// errors, at most `expected_max_m`.
    pub fn width_with(&self, a: &Segment, b: &Segment, sigma_floor_m: f64, expected: bool) -> f64 {
        let m = midpoint(b);
        let (ea, eb) = if expected {
            (a.expected_m, b.expected_m)
        } else {
            (0.0, 0.0)
        };
        let (sa, sb) = (
            a.spread_m(sigma_floor_m).max(a.band_m).max(ea),
            b.spread_m(sigma_floor_m).max(b.band_m).max(eb),
        );
        let (pa, pb) = (a.position_sigma_at(&m), b.position_sigma_at(&m));
        let far = (self.sigmas * (ea * ea + eb * eb).sqrt()).min(self.expected_max_m);
        let w = (self.sigmas * (sa * sa + sb * sb + pa * pa + pb * pb).sqrt())
            .clamp(self.min_m, self.max_m.max(self.min_m).max(far));
        if opposite_sides(a, b) {
            w.min(self.opposite_max_m)
        } else {
            w
        }
    }

    /// The union of `a` and `b` when they are one wall: the refit on their points keeps
    /// all four end points within the pair's band. `None` otherwise.
    pub fn fuse(&self, a: &Segment, b: &Segment, sigma_floor_m: f64) -> Option<Segment> {
        self.fuse_with(a, b, sigma_floor_m, false)
    }

    /// [`BandConfig::fuse`] with the band of [`BandConfig::width_with`].
    pub fn fuse_with(
        &self,
        a: &Segment,
        b: &Segment,
        sigma_floor_m: f64,
        expected: bool,
    ) -> Option<Segment> {
        let w = self.width_with(a, b, sigma_floor_m, expected);
        let u = combine(a, b, sigma_floor_m)?;
        [a.start, a.end, b.start, b.end]
            .iter()
            .all(|p| u.line.distance(p) <= w)
            .then_some(u)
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
///
/// When either carries precision-weighted moments ([`Segment::wmoments`]), the line is
/// the weighted fit of the union (scaled to the points' count for the covariance), so a
/// far, blurred view hardly moves a near, sharp one.
pub(crate) fn combine(a: &Segment, b: &Segment, sigma_floor_m: f64) -> Option<Segment> {
    let m = a.moments.combine(&b.moments);
    let ends = [&a.start, &a.end, &b.start, &b.end];
    let weighted = a.wmoments.weight > 0.0 || b.wmoments.weight > 0.0;
    if !weighted {
        let mut s = Segment::fit(m, ends, sigma_floor_m)?;
        s.view = a.view + b.view;
        s.band_m = a.band_m.max(b.band_m);
        return Some(s);
    }
    let ((wa, na), (wb, nb)) = (a.weighted(), b.weighted());
    let wm = wa.combine(&wb);
    let mut s = Segment::fit(wm.scaled(m.weight / wm.weight), ends, sigma_floor_m)?;
    s.moments = m;
    s.support = m.weight.round().max(0.0) as u32;
    s.wmoments = wm;
    s.wpoints = na + nb;
    s.expected_m = harmonic_expected(a, b);
    s.view = a.view + b.view;
    s.band_m = a.band_m.max(b.band_m);
    Some(s)
}

/// The count-weighted harmonic mean of the expected errors of `a` and `b`
/// ([`Segment::expected_m`]), 0 when either is unmeasured.
fn harmonic_expected(a: &Segment, b: &Segment) -> f64 {
    let (ea, eb) = (a.expected_m, b.expected_m);
    if ea <= 0.0 || eb <= 0.0 {
        return 0.0;
    }
    let (na, nb) = (a.moments.weight.max(1.0), b.moments.weight.max(1.0));
    ((na + nb) / (na / (ea * ea) + nb / (eb * eb))).sqrt()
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

/// A uniform grid over the segments for nearest-segment queries with a cut-off: each
/// cell lists every segment that comes within `max_distance_m` of any point of the cell,
/// so a point's nearest segment within the cut-off is among its own cell's list. Cells
/// are stored in compressed rows (one offsets array, one id array).
pub struct SegmentGrid<'a> {
    segments: &'a [Segment],
    cells: CellIndex,
    offsets: Vec<u32>,
    /// Per cell, `(segment, lower bound of its distance from any point of the cell)`,
    /// sorted by the bound so a query stops early.
    ids: Vec<(u32, f32)>,
    max_distance_m: f64,
}

impl<'a> SegmentGrid<'a> {
    /// Largest number of cells; the cell size grows to stay below it.
    const MAX_CELLS: f64 = 4.0e6;

    /// Indexes `segments` for queries up to `max_distance_m`.
    pub fn new(segments: &'a [Segment], max_distance_m: f64) -> SegmentGrid<'a> {
        let mut lo = Point2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        for s in segments {
            for p in [s.start, s.end] {
                lo = Point2::new(lo.x.min(p.x), lo.y.min(p.y));
                hi = Point2::new(hi.x.max(p.x), hi.y.max(p.y));
            }
        }
        if segments.is_empty() {
            lo = Point2::origin();
            hi = Point2::origin();
        }
        let pad = max_distance_m;
        let cells = CellIndex::new(
            Point2::new(lo.x - pad, lo.y - pad),
            Point2::new(hi.x + pad, hi.y + pad),
            (max_distance_m * 0.2).max(0.05),
            Self::MAX_CELLS,
        );
        let cell_m = cells.cell_m;
        // A cell is listed when its centre lies within max + half the cell diagonal.
        let reach = max_distance_m + cell_m * std::f64::consts::FRAC_1_SQRT_2;
        let half_diag = cell_m * std::f64::consts::FRAC_1_SQRT_2;
        let cells_of = |s: &Segment, f: &mut dyn FnMut(usize, f32)| {
            let (c0, r0) = cells.clamped_cell_of(&Point2::new(
                s.start.x.min(s.end.x) - reach,
                s.start.y.min(s.end.y) - reach,
            ));
            let (c1, r1) = cells.clamped_cell_of(&Point2::new(
                s.start.x.max(s.end.x) + reach,
                s.start.y.max(s.end.y) + reach,
            ));
            for r in r0..=r1 {
                for c in c0..=c1 {
                    let d = s.distance(&cells.centre(c, r));
                    if d <= reach {
                        // Rounded down so the f32 bound never exceeds the true one.
                        let lb = ((d - half_diag).max(0.0) as f32).next_down().max(0.0);
                        f(cells.index(c, r), lb);
                    }
                }
            }
        };
        let n = cells.len();
        let mut counts = vec![0u32; n + 1];
        for s in segments {
            cells_of(s, &mut |k, _| counts[k + 1] += 1);
        }
        for k in 1..counts.len() {
            counts[k] += counts[k - 1];
        }
        let mut fill = counts.clone();
        let mut ids = vec![(0u32, 0f32); counts[n] as usize];
        for (i, s) in segments.iter().enumerate() {
            cells_of(s, &mut |k, lb| {
                ids[fill[k] as usize] = (i as u32, lb);
                fill[k] += 1;
            });
        }
        for k in 0..n {
            ids[counts[k] as usize..counts[k + 1] as usize]
                .sort_unstable_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        }
        SegmentGrid {
            segments,
            cells,
            offsets: counts,
            ids,
            max_distance_m,
        }
    }

    /// Calls `f` with every segment that may lie within the cut-off of `p` (a superset:
    /// the caller measures), in the grid's order.
    pub fn for_each_near(&self, p: &Point2, mut f: impl FnMut(usize)) {
        let Some((c, r)) = self.cells.cell_of(p) else {
            return;
        };
        let k = self.cells.index(c, r);
        for &(i, _) in &self.ids[self.offsets[k] as usize..self.offsets[k + 1] as usize] {
            f(i as usize);
        }
    }

    /// The nearest segment within the cut-off and its distance, if any.
    pub fn nearest(&self, p: &Point2) -> Option<(usize, f64)> {
        let (c, r) = self.cells.cell_of(p)?;
        let k = self.cells.index(c, r);
        let mut best: Option<(usize, f64)> = None;
        let mut best_d = self.max_distance_m;
        for &(i, lb) in &self.ids[self.offsets[k] as usize..self.offsets[k + 1] as usize] {
            if f64::from(lb) > best_d {
                break;
            }
            let s = &self.segments[i as usize];
            let d = crate::geom::point_segment_distance(p, &s.start, &s.end);
            if d <= best_d && best.is_none_or(|(bi, bd)| d < bd || (d == bd && (i as usize) < bi)) {
                best = Some((i as usize, d));
                best_d = d;
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::{Moments, Vector2};

    /// A segment of `n` points along `y = y` from `x0` to `x1`, seen from direction
    /// `seen` (a unit vector towards the sensors), with band spread `band_m`.
    fn wall(y: f64, x0: f64, x1: f64, n: usize, seen: Vector2, band_m: f64) -> Segment {
        let pts: Vec<Point2> = (0..n)
            .map(|i| Point2::new(x0 + (x1 - x0) * i as f64 / (n - 1) as f64, y))
            .collect();
        let mut s = Segment::fit(Moments::of_points(&pts), &pts, 0.01).unwrap();
        s.view = seen * n as f64;
        s.band_m = band_m;
        s
    }

    /// Two parallel pieces 12 cm apart inside a 4 cm blur band: one wall when seen from
    /// the same side, two faces when seen from opposite sides.
    #[test]
    fn side_decides_between_a_duplicate_and_two_faces() {
        let band = BandConfig {
            max_m: 0.15,
            ..BandConfig::default()
        };
        let below = Vector2::new(0.0, -1.0);
        let a = wall(0.0, 0.0, 4.0, 200, below, 0.04);
        let same = wall(0.12, 0.5, 3.5, 150, below, 0.04);
        let other = wall(0.12, 0.5, 3.5, 150, -below, 0.04);
        assert!(!opposite_sides(&a, &same) && opposite_sides(&a, &other));
        assert!(band.fuse(&a, &same, 0.01).is_some(), "a duplicate fuses");
        assert!(band.fuse(&a, &other, 0.01).is_none(), "two faces stay two");
        // Without a blur band the same duplicate is too far apart for 2.5 sigma.
        let tight = wall(0.12, 0.5, 3.5, 150, below, 0.0);
        let a_tight = wall(0.0, 0.0, 4.0, 200, below, 0.0);
        assert!(band.fuse(&a_tight, &tight, 0.01).is_none());
    }
}
