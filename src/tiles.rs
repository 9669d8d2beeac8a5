//! Tiles: one map built as square tiles, each on its own, then stitched.
//!
//! A campus is too big to build as one piece on one machine, and its pieces do not need
//! each other except at their seams. `build --tile-size M` (and `linemap plan`'s tile
//! tasks, [`crate::cluster`]) cut the map into square tiles of side `M` on a grid aligned
//! to multiples of `M`, and build each tile alone:
//!
//! 1. **Beams.** A tile takes every beam that counts in a cell of its *filter box* (its
//!    free segment crosses the box or its return ends in it): the tile grown by the margin
//!    and by the filter's neighbourhood ([`filter_pad_m`]); the other beams of each scan
//!    become skipped readings (NaN), so scans, their order and the filter's epochs stay
//!    those of the whole log. Every beam that touches a cell of the box is there, so the
//!    hit and miss counts of the box's cells, per epoch too, are those of the whole log,
//!    and a return ending within the margin is classified as in the whole map. The rays
//!    are cut to the box ([`crate::grid`]'s tile window), so a beam that crosses several
//!    tiles is walked in each only where it lies in that tile's box. (A ray walked from
//!    where it enters the box may, at a crossing that grazes a cell corner, step through
//!    the other of the two cells beside that corner: rounding, once in millions of cells.)
//! 2. **Filter, extract, merge** as the pipeline does ([`crate::pipeline`]), on the
//!    static returns that end within the tile grown by the margin (`tile_margin_m`,
//!    default 2 m): a wall crossing the tile's edge is extracted whole up to the margin.
//! 3. **Clip.** Each segment is clipped to the tile's own square (its *core*); what lies
//!    in the margin belongs to the neighbour. The tile's result is its clipped
//!    segments, its core's static points (as `f32` offsets from the tile's corner:
//!    within 2 micrometres on tiles up to 64 m, [`TileResult::points`]) and counts.
//! 4. **Stitch** ([`stitch`]): all tiles' segments go through the same merge and extend
//!    step once more, which joins the two halves of a wall cut at a seam (they meet end
//!    to end on one line); the per-point error is taken over all cores' points.
//!
//! The segments' moments keep the points of the whole tile (margin included), so two
//! halves joined at a seam count the points of the overlap twice in their fitted line;
//! the overlap is a margin's width, so this weighs a few per cent of a long wall's points.
//!
//! Determinism: tiles are numbered row by row from the lowest corner; [`run_tiles`]
//! builds as many at once as there are threads (a tile's filter parallelises over its
//! epochs, and a tile's scans often fall in one or two of them) and keeps their results
//! in that order; the stitch merges them in that order. Each tile's result does not
//! depend on the threads, so `build --tile-size` and `plan` + `run-task` + `stitch` give
//! the same bytes.

use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::config::Config;
use crate::error::{Error, Result};
use crate::geom::Point2;
use crate::point_map::{PointMap, ScanSpan};
use crate::scan::Scan;
use crate::segment::Segment;

/// Parameters of tiled builds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TilesConfig {
    /// Tile side, metres (`--tile-size`); `None` = tiles only above
    /// `auto_above_returns`. Default none.
    pub size_m: Option<f64>,
    /// A log with more returns than this is built in tiles of `auto_size_m` when no
    /// size is given; 0 = never. Default 40,000,000: below it one piece is faster and
    /// fits in a few GB; above it tiles bound the memory (docs/tiles.md says how this
    /// was chosen).
    pub auto_above_returns: u64,
    /// Tile side of the automatic tiling, metres. Default 50.
    pub auto_size_m: f64,
    /// Each tile is built from the returns within this distance of its square, so a
    /// wall crossing its edge is extracted whole up to there, metres. Default 2.
    pub margin_m: f64,
}

impl Default for TilesConfig {
    fn default() -> Self {
        TilesConfig {
            size_m: None,
            auto_above_returns: 40_000_000,
            auto_size_m: 50.0,
            margin_m: 2.0,
        }
    }
}

impl TilesConfig {
    pub(crate) fn validate(&self) -> Result<()> {
        if let Some(s) = self.size_m {
            check_size(s, "tiles.size_m (--tile-size)")?;
        }
        check_size(self.auto_size_m, "tiles.auto_size_m")?;
        if !(self.margin_m.is_finite() && self.margin_m >= 0.0 && self.margin_m <= 100.0) {
            return Err(Error::Config(format!(
                "tiles.margin_m must be from 0 to 100 (m), got {}",
                self.margin_m
            )));
        }
        Ok(())
    }

    /// The tile side for a log of `returns` returns: the size given, else the automatic
    /// one above `auto_above_returns`, else none (one piece).
    pub fn size_for(&self, returns: u64) -> Option<f64> {
        self.size_m.or_else(|| {
            (self.auto_above_returns > 0 && returns > self.auto_above_returns)
                .then_some(self.auto_size_m)
        })
    }
}

/// One tile of the grid of tiles: its number and its square.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TileSpec {
    /// Number of the tile among the map's tiles (row by row from the lowest corner).
    pub index: usize,
    /// Column and row of the tile in the grid of multiples of the tile size.
    pub cell: [i64; 2],
    /// The tile's own square `[x0, y0, x1, y1]`, metres: `x0 <= x < x1`.
    pub core: [f64; 4],
    /// The whole map's grid origin ([`crate::grid::grid_origin`]): the tile's filter
    /// grid lies on its cell lattice.
    pub lattice_m: [f64; 2],
}

impl TileSpec {
    /// True when `p` lies in the tile's own square.
    pub fn owns(&self, p: &Point2) -> bool {
        let c = &self.core;
        p.x >= c[0] && p.x < c[2] && p.y >= c[1] && p.y < c[3]
    }

    /// The tile's square grown by `pad` on every side.
    pub fn grown(&self, pad: f64) -> [f64; 4] {
        let c = &self.core;
        [c[0] - pad, c[1] - pad, c[2] + pad, c[3] + pad]
    }
}

/// What one tile built: its clipped segments, its core's points and counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TileResult {
    /// The tile.
    pub tile: TileSpec,
    /// Its segments, clipped to its core.
    pub segments: Vec<Segment>,
    /// The static points of its core as offsets from the core's lower corner, metres,
    /// rounded to `f32` (24 bits: within 0.5 um per 16 m of offset, 2 um on a 64 m tile).
    pub points: Vec<[f32; 2]>,
    /// Returns ending in the core.
    pub returns: u64,
    /// Of those, the ones the filter removed as dynamic.
    pub dynamic: u64,
    /// Beams the tile took (those that count in a cell of its filter box).
    pub beams: u64,
    /// Segments before clipping.
    pub segments_extracted: usize,
    /// Seconds to build the tile.
    pub time_s: f64,
}

impl TileResult {
    /// The core's points in the world frame (from their `f32` offsets).
    pub fn world_points(&self) -> impl Iterator<Item = Point2> + '_ {
        let (x0, y0) = (self.tile.core[0], self.tile.core[1]);
        self.points
            .iter()
            .map(move |p| Point2::new(x0 + f64::from(p[0]), y0 + f64::from(p[1])))
    }
}

/// The tiles of the map of `scans`: the squares of side `size_m` that hold at least one
/// return's end point, numbered row by row from the lowest corner.
pub fn plan_tiles(scans: &[Scan], size_m: f64, cfg: &Config) -> Result<Vec<TileSpec>> {
    check_size(size_m, "tiles.size_m (--tile-size)")?;
    let lattice_m = crate::grid::grid_origin(scans, &cfg.grid).unwrap_or([0.0; 2]);
    let cells: std::collections::BTreeSet<(i64, i64)> = scans
        .par_iter()
        .map(|s| {
            let mut set = std::collections::BTreeSet::new();
            for i in 0..s.ranges_m.len() {
                if let Some(p) = s.endpoint_in_world(i) {
                    let c = ((p.x / size_m).floor() as i64, (p.y / size_m).floor() as i64);
                    set.insert((c.1, c.0));
                }
            }
            set
        })
        .reduce(Default::default, |mut a, b| {
            a.extend(b);
            a
        });
    Ok(cells
        .into_iter()
        .enumerate()
        .map(|(index, (cy, cx))| TileSpec {
            index,
            cell: [cx, cy],
            core: [
                cx as f64 * size_m,
                cy as f64 * size_m,
                (cx + 1) as f64 * size_m,
                (cy + 1) as f64 * size_m,
            ],
            lattice_m,
        })
        .collect())
}

/// A tile size (the setting `key`) must be from 1 m to 100 km.
fn check_size(size_m: f64, key: &str) -> Result<()> {
    if !(size_m.is_finite() && (1.0..=100_000.0).contains(&size_m)) {
        return Err(Error::Config(format!(
            "{key} must be from 1 to 100000 (m), got {size_m}"
        )));
    }
    Ok(())
}

/// How far past the margin the filter box reaches, metres: the classification reads the
/// cells within `neighbourhood_cells` of a return's cell, and the evidence over time
/// pools 3 x 3 cells, plus a cell for rounding and one for the cell a ray cut at the
/// box's edge starts in.
pub fn filter_pad_m(cfg: &Config) -> f64 {
    (f64::from(cfg.grid.neighbourhood_cells.max(1)) + 3.0) * cfg.grid.resolution_m
}

/// The part of the segment from `a` to `b` inside the box, as parameters `[t0, t1]`;
/// `None` when it misses the box or only touches it.
fn clip(a: Point2, b: Point2, bx: &[f64; 4]) -> Option<(f64, f64)> {
    crate::geom::segment_in_box(a, b, bx).filter(|(t0, t1)| t0 < t1)
}

/// Each scan's ray box ([`crate::grid::ray_box`]): a tile looks at the beams of a scan
/// only when this box meets the tile's filter box. Computed once for all tiles of a map.
pub fn scan_boxes(scans: &[Scan], cfg: &Config) -> Vec<Option<[f64; 4]>> {
    scans
        .par_iter()
        .map(|s| crate::grid::ray_box(s, &cfg.grid))
        .collect()
}

/// Per scan and beam, the world-frame `(sin, cos)` of the beam.
type Directions = Vec<Vec<(f64, f64)>>;

/// The scans of `tile`: every beam that counts in the filter box kept, the others
/// skipped (NaN); scans without such a beam keep no beams. `boxes` is [`scan_boxes`].
/// Returns them, their beams' world-frame `(sin, cos)` (what the filter reads, computed
/// here once) and the count of beams kept.
fn tile_scans(
    scans: &[Scan],
    boxes: &[Option<[f64; 4]>],
    tile: &TileSpec,
    cfg: &Config,
) -> (Vec<Scan>, Directions, u64) {
    let pad = cfg.tiles_margin_m() + filter_pad_m(cfg);
    let bx = tile.grown(pad);
    type Kept = (Scan, Vec<(f64, f64)>, u64);
    let out: Vec<Kept> = scans
        .par_iter()
        .zip(boxes)
        .map(|(s, sb)| {
            let o = s.world_from_sensor.origin();
            let empty = || Scan {
                stamp_s: s.stamp_s,
                world_from_sensor: s.world_from_sensor,
                angle_min_rad: s.angle_min_rad,
                angle_increment_rad: s.angle_increment_rad,
                ranges_m: Vec::new(),
            };
            let near = sb
                .is_some_and(|b| b[0] <= bx[2] && b[2] >= bx[0] && b[1] <= bx[3] && b[3] >= bx[1]);
            if !near {
                return (empty(), Vec::new(), 0);
            }
            let dirs: Vec<(f64, f64)> = (0..s.ranges_m.len())
                .map(|i| s.beam_angle_in_world(i).sin_cos())
                .collect();
            let mut kept = 0u64;
            let ranges: Vec<f32> = s
                .ranges_m
                .iter()
                .zip(&dirs)
                .map(|(&r, &dir)| {
                    if crate::grid::beam_meets([o.x, o.y], r, dir, &cfg.grid, &bx) {
                        kept += 1;
                        r
                    } else {
                        f32::NAN
                    }
                })
                .collect();
            if kept == 0 {
                return (empty(), Vec::new(), 0);
            }
            (
                Scan {
                    ranges_m: ranges,
                    ..empty()
                },
                dirs,
                kept,
            )
        })
        .collect();
    let beams = out.iter().map(|(_, _, k)| k).sum();
    let (scans, dirs) = out.into_iter().map(|(s, d, _)| (s, d)).unzip();
    (scans, dirs, beams)
}

/// The points of `map` inside the box, scan spans kept (empty spans for scans without
/// any).
fn points_in(map: &PointMap, bx: &[f64; 4]) -> PointMap {
    let inside = |p: &Point2| p.x >= bx[0] && p.x < bx[2] && p.y >= bx[1] && p.y < bx[3];
    let mut out = PointMap {
        points: Vec::new(),
        scans: Vec::with_capacity(map.scans.len()),
    };
    if map.scans.is_empty() {
        out.points = map.points.iter().copied().filter(inside).collect();
        return out;
    }
    for span in &map.scans {
        let start = out.points.len();
        out.points
            .extend(map.points[span.range()].iter().copied().filter(inside));
        out.scans.push(ScanSpan {
            start,
            end: out.points.len(),
            origin: span.origin,
        });
    }
    out
}

/// Builds every tile of `tiles` ([`run_tile`]), as many at once as the thread pool has
/// threads, and returns their results in tile order (or the first tile's error, in tile
/// order). `done` is called as each tile ends. At most one tile per thread is in flight,
/// so memory holds that many tiles' grids and points.
pub fn run_tiles(
    scans: &[Scan],
    boxes: &[Option<[f64; 4]>],
    tiles: &[TileSpec],
    cfg: &Config,
    done: &(dyn Fn() + Sync),
) -> Result<Vec<TileResult>> {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let next = AtomicUsize::new(0);
    let slots: Vec<Mutex<Option<Result<TileResult>>>> =
        tiles.iter().map(|_| Mutex::new(None)).collect();
    let lanes = rayon::current_num_threads().clamp(1, tiles.len().max(1));
    // The tiles' own stages (filter, extraction) report no progress: the count is tiles.
    crate::progress::nested(|| {
        rayon::scope(|s| {
            for _ in 0..lanes {
                s.spawn(|_| {
                    loop {
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        let Some(tile) = tiles.get(k) else { break };
                        let r = run_tile(scans, boxes, tile, cfg);
                        let failed = r.is_err();
                        if let Ok(mut slot) = slots[k].lock() {
                            *slot = Some(r);
                        }
                        done();
                        if failed {
                            // Later tiles are not needed: the first error in tile order
                            // is one of those already taken.
                            next.store(tiles.len(), Ordering::Relaxed);
                        }
                    }
                });
            }
        })
    });
    let mut out = Vec::with_capacity(tiles.len());
    for slot in slots {
        match slot.into_inner().ok().flatten() {
            Some(r) => out.push(r?),
            None => unreachable!("a tile before the first failed one was not built"),
        }
    }
    Ok(out)
}

/// Builds one tile of the map of `scans` (see the module docs); `boxes` is
/// [`scan_boxes`] of the scans (computed once for all tiles of a map).
pub fn run_tile(
    scans: &[Scan],
    boxes: &[Option<[f64; 4]>],
    tile: &TileSpec,
    cfg: &Config,
) -> Result<TileResult> {
    let t0 = Instant::now();
    let (tile_scans, dirs, beams) = tile_scans(scans, boxes, tile, cfg);
    let margin_box = tile.grown(cfg.tiles_margin_m());
    let (map, dynamic_in_core) = if cfg.grid.enabled {
        let window = crate::grid::Window {
            lattice: tile.lattice_m,
            clip: tile.grown(cfg.tiles_margin_m() + filter_pad_m(cfg)),
        };
        let f = crate::grid::filter_dynamic_on(&tile_scans, &dirs, &cfg.grid, Some(&window), t0)?;
        let dynamic = f.removed.points.iter().filter(|p| tile.owns(p)).count() as u64;
        (f.map, dynamic)
    } else {
        (PointMap::from_scans(&tile_scans, |_, _| true), 0)
    };
    drop((tile_scans, dirs));
    let map = points_in(&map, &margin_box);

    let core: Vec<[f32; 2]> = map
        .points
        .iter()
        .filter(|p| tile.owns(p))
        .map(|p| [(p.x - tile.core[0]) as f32, (p.y - tile.core[1]) as f32])
        .collect();
    let mut segments = Vec::new();
    let mut extracted = 0;
    if !map.points.is_empty() {
        let mut stats = crate::extract::MethodStats::new();
        let mut raw = cfg
            .extract
            .extractor(&cfg.merge)
            .extract(&map, &mut stats)?;
        crate::merge::observe(&mut raw, &map, &cfg.merge);
        let (merged, _) = crate::merge::merge_and_extend(raw, &cfg.merge);
        let (merged, _) = crate::merge::refuse_unsupported(merged, &map, &cfg.merge);
        extracted = merged.len();
        segments = merged
            .into_iter()
            .filter_map(|s| clip_segment(s, &tile.core))
            .collect();
    }
    Ok(TileResult {
        tile: *tile,
        segments,
        returns: core.len() as u64 + dynamic_in_core,
        dynamic: dynamic_in_core,
        points: core,
        beams,
        segments_extracted: extracted,
        time_s: t0.elapsed().as_secs_f64(),
    })
}

/// `s` clipped to the box, its line, moments and view kept; `None` when no part of it
/// lies inside.
fn clip_segment(mut s: Segment, bx: &[f64; 4]) -> Option<Segment> {
    let (t0, t1) = clip(s.start, s.end, bx)?;
    let d = s.end - s.start;
    let (a, b) = (s.start + d * t0, s.start + d * t1);
    s.start = a;
    s.end = b;
    Some(s)
}

/// What the stitch made of the tiles.
#[derive(Debug, Clone)]
pub struct Stitched {
    /// The final segments, sorted as the pipeline sorts them.
    pub segments: Vec<Segment>,
    /// What the final merge did.
    pub merge: crate::merge::MergeStats,
    /// The tiles' figures.
    pub stats: TileStats,
}

/// The tiles of a tiled build, for the report.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TileStats {
    /// Tile side, metres.
    pub size_m: f64,
    /// Margin around each tile, metres.
    pub margin_m: f64,
    /// Tiles built.
    pub tiles: usize,
    /// Returns ending in the tiles.
    pub returns: u64,
    /// Of those, the ones the filter removed as dynamic.
    pub dynamic_beams: u64,
    /// `dynamic_beams / returns`.
    pub dynamic_fraction: f64,
    /// Beams taken by the tiles together (a beam crossing several tiles counts in each).
    pub beams_taken: u64,
    /// Segments the tiles kept after clipping, all together.
    pub segments_clipped: usize,
    /// Most seconds one tile took.
    pub slowest_tile_s: f64,
}

/// Stitches the tiles' results (in tile order) into one map's segments: their segments
/// (taken out of the results) through the merge and extend step. The points stay in
/// the results, for [`evaluate`] and [`into_map`].
pub fn stitch(results: &mut [TileResult], cfg: &Config, size_m: f64) -> Stitched {
    let segments: Vec<Segment> = results
        .iter_mut()
        .flat_map(|r| std::mem::take(&mut r.segments))
        .collect();
    let clipped = segments.len();
    let (segments, merge) = crate::merge::merge_and_extend(segments, &cfg.merge);
    let returns: u64 = results.iter().map(|r| r.returns).sum();
    let dynamic: u64 = results.iter().map(|r| r.dynamic).sum();
    Stitched {
        segments,
        merge,
        stats: TileStats {
            size_m,
            margin_m: cfg.tiles_margin_m(),
            tiles: results.len(),
            returns,
            dynamic_beams: dynamic,
            dynamic_fraction: if returns > 0 {
                dynamic as f64 / returns as f64
            } else {
                0.0
            },
            beams_taken: results.iter().map(|r| r.beams).sum(),
            segments_clipped: clipped,
            slowest_tile_s: results.iter().map(|r| r.time_s).fold(0.0, f64::max),
        },
    }
}

/// The per-point error ([`crate::report::evaluate`]) of `segments` over all tiles'
/// core points, read from their `f32` offsets: the same figures as over the map of
/// [`into_map`], without holding both.
pub fn evaluate(
    results: &[TileResult],
    segments: &[Segment],
    cfg: &crate::report::ReportConfig,
) -> crate::report::ErrorStats {
    let grid = crate::segment_index::SegmentGrid::new(segments, cfg.max_distance_m);
    let mut d = Vec::with_capacity(results.iter().map(|r| r.points.len()).sum());
    for r in results {
        let (x0, y0) = (r.tile.core[0], r.tile.core[1]);
        d.par_extend(r.points.par_iter().with_min_len(4096).map(|p| {
            let q = Point2::new(x0 + f64::from(p[0]), y0 + f64::from(p[1]));
            grid.nearest(&q).map_or(f64::INFINITY, |(_, d)| d)
        }));
    }
    crate::report::error_stats(d, cfg.max_distance_m)
}

/// All tiles' core points in one map (world frame, tile by tile); each tile's `f32`
/// points are freed as soon as they are copied.
pub fn into_map(results: Vec<TileResult>) -> PointMap {
    let mut points = Vec::with_capacity(results.iter().map(|r| r.points.len()).sum());
    for r in results {
        points.extend(r.world_points());
    }
    PointMap {
        points,
        scans: Vec::new(),
    }
}

/// Magic of [`points_bytes`]: the format's name and version.
const POINTS_MAGIC: &[u8; 8] = b"LMTPTS01";

/// A tile's points as bytes: the magic `LMTPTS01`, the count (`u64`), then each point's two
/// `f32` offsets, little-endian.
pub fn points_bytes(points: &[[f32; 2]]) -> Vec<u8> {
    let mut out = Vec::with_capacity(16 + points.len() * 8);
    out.extend_from_slice(POINTS_MAGIC);
    out.extend_from_slice(&(points.len() as u64).to_le_bytes());
    for p in points {
        out.extend_from_slice(&p[0].to_le_bytes());
        out.extend_from_slice(&p[1].to_le_bytes());
    }
    out
}

/// The points of [`points_bytes`]; an error says what is wrong with the bytes.
pub fn points_from_bytes(b: &[u8]) -> std::result::Result<Vec<[f32; 2]>, String> {
    if b.len() < 16 || &b[..8] != POINTS_MAGIC {
        return Err("not a linemap tile points file (no LMTPTS01 header)".into());
    }
    let mut n = [0u8; 8];
    n.copy_from_slice(&b[8..16]);
    let n = u64::from_le_bytes(n);
    let body = &b[16..];
    if (body.len() as u64) != n.saturating_mul(8) {
        return Err(format!(
            "{n} points declared, {} bytes of points present (expected {})",
            body.len(),
            n.saturating_mul(8)
        ));
    }
    Ok(body
        .chunks_exact(8)
        .map(|c| {
            let f = |k: usize| f32::from_le_bytes([c[k], c[k + 1], c[k + 2], c[k + 3]]);
            [f(0), f(4)]
        })
        .collect())
}

#[cfg(test)]
mod tests {
    #[test]
    fn points_round_trip_and_damage_is_an_error() {
        let p = vec![[1.5f32, -2.25], [f32::MIN_POSITIVE, 3e7]];
        let b = points_bytes(&p);
        assert_eq!(points_from_bytes(&b), Ok(p));
        assert!(points_from_bytes(&b[..b.len() - 1]).is_err());
        assert!(points_from_bytes(b"LMTPTS00").is_err());
    }

    use super::*;

    #[test]
    fn clipping_keeps_the_part_inside() {
        let bx = [0.0, 0.0, 10.0, 10.0];
        let (a, b) = (Point2::new(-5.0, 5.0), Point2::new(15.0, 5.0));
        assert_eq!(clip(a, b, &bx), Some((0.25, 0.75)));
        assert!(crate::geom::segment_in_box(a, b, &bx).is_some());
        let (c, d) = (Point2::new(-5.0, 11.0), Point2::new(15.0, 11.0));
        assert_eq!(clip(c, d, &bx), None);
        assert!(crate::geom::segment_in_box(c, d, &bx).is_none());
        // Inside whole.
        let (e, f) = (Point2::new(1.0, 1.0), Point2::new(2.0, 3.0));
        assert_eq!(clip(e, f, &bx), Some((0.0, 1.0)));
    }
}
