//! Occupancy grid over the whole log and the dynamic-beam filter (Sack & Burgard s2.2: "We compute
//! an occupancy grid map of the environment and identify all beams that end in cells not
//! covered by obstacles. These beams are regarded as reflected by dynamic objects and
//! filtered out before the line extraction.").
//!
//! # Parameters (see [`GridConfig`])
//!
//! - `enabled` (default true): run the filter (`--no-filter` turns it off).
//! - `resolution_m` (default 0.05): cell side.
//! - `max_cells` (default 50,000,000): largest grid accepted; it also bounds the memory of the
//!   per-worker count grids (8 bytes per cell in all of them together).
//! - `max_free_range_m` (default 20.0): free-space marking along a return stops this far from the
//!   sensor.
//! - `no_return_clear_m` (default 10.0): a no-return beam marks cells free up to this range.
//! - `stop_short_m` (default 0.10): free-space marking stops this far before a return's end point.
//! - `occupied_ratio` (default 0.15): a cell is occupied when at least this fraction of the beams
//!   that reached it ended in it.
//! - `free_ratio` (default 0.10), `min_observations` (default 10): a cell is free when at most this
//!   fraction of at least `min_observations` beams ended in it.
//! - `neighbourhood_cells` (default 2): the neighbourhood radius of the classification (2 =
//!   5x5 cells, +-10 cm).
//!
//! # Algorithm
//!
//! 1. **Rays.** For every beam of every scan, in the world frame: the sensor origin `o`,
//!    the direction `d`, and (a) for a return at range `r`: the end point `o + r d` (a
//!    hit) and the free segment `o -> o + min(r - stop_short_m, max_free_range_m) d`
//!    (none when that length is not positive); (b) for a no-return (`+inf`): the free
//!    segment `o -> o + no_return_clear_m d` and no hit; (c) NaN, zero or negative
//!    readings, or non-finite poses, are skipped.
//! 2. **Extent.** The grid covers the bounding box of all ray ends and origins plus
//!    `neighbourhood_cells + 1` cells of margin (and half a cell on the low side). More than `max_cells` cells is an
//!    [`Error::Limit`] naming `grid.max_cells`.
//! 3. **Counts.** Every free segment is walked with the exact Amanatides-Woo traversal
//!    ([`raycast::traverse`], in its branch-free flat-index form [`raycast::count_cells`]); each cell it visits (start and end cell included) gets one
//!    *miss*; each hit's end cell gets one *hit*. Counts are `u32`, so they are exact.
//! 4. **Occupancy from counts.** With the whole log at hand the counts themselves are the
//!    evidence: the hit ratio `q(c) = hits / (hits + misses)`. A cell is *occupied* when
//!    `hits > 0` and `q >= occupied_ratio`, *free* when `hits + misses >=
//!    min_observations` and `q <= free_ratio` (seen through at least 9 times per hit).
//! 5. **Classification.** A return is *dynamic* (removed) when its end cell is free **and**
//!    no cell within `neighbourhood_cells` (Chebyshev distance) of it is occupied.
//!    No-returns and skipped readings are never removed (they have no point anyway).
//!
//! # Choices where the paper is vague
//!
//! - *Half-cell blur at walls.* Three measures keep a beam that ends at a real wall:
//!   (i) free marking stops `stop_short_m` (two cells) before the end point, so a beam
//!   does not clear the wall cells just in front of where it hits; (ii) the neighbourhood
//!   test (5x5 by default): a wall blurred over two or three cell rows (noise, a wall on
//!   a cell boundary, registration errors of a few cm in SLAM-corrected logs) always has
//!   an occupied row within two cells of any of its end points, even when the front rows
//!   are crossed by grazing rays more often than hit;
//!   (iii) the end cell must be positively free (`free_ratio`, `min_observations`), not merely "not
//!   occupied", so rarely seen cells are never judged. A beam grazing a wall ends in a
//!   wall cell whose neighbourhood holds the wall's occupied cells, so it is kept.
//! - *Moving-object evidence.* The paper's grid is built from the same log it filters;
//!   so is ours. A person standing still long enough becomes "occupied" and is kept.
//! - *Hit ratio, not summed log-odds.* A summed log-odds `hits l_occ - misses l_free`
//!   with a fixed "free" bound tends, for cells seen many times, to the ratio bound
//!   `l_free / (l_occ + l_free)` (32 % with the usual 0.85 / 0.4): on fr079 that removed
//!   10 % of all returns, mostly chair and table legs hit by a third of the beams that
//!   pass their cell. A person's trail is hit by a few scans and seen through by hundreds
//!   (q of a few %), so a ratio bound well below the occupied one separates the two.
//! - *Defaults* were chosen on the hall world (labels) and four real logs (fraction
//!   removed; no labels, so lower is safer once the hall recall holds):
//!
//!   | neighbourhood, occupied_ratio, free_ratio | hall dynamic removed | hall static removed | fr079 | acapulco | intel | fr101 |
//!   |---|---:|---:|---:|---:|---:|---:|
//!   | 3x3, 0.25, 0.10 | 99.18 % | 0 | 6.46 % | 7.02 % | 2.42 % | 3.24 % |
//!   | 5x5, 0.25, 0.10 | 99.18 % | 0 | 3.74 % | 4.15 % | 1.45 % | 2.14 % |
//!   | 3x3, 0.25, 0.05 | 95.36 % | 0 | 4.62 % | 2.38 % | 1.42 % | 1.76 % |
//!   | **5x5, 0.15, 0.10** | **99.18 %** | **0** | **2.76 %** | **3.01 %** | **0.96 %** | **1.37 %** |
//!
//!   A tighter `free_ratio` (0.05) lowers the real-log figures further but brings the
//!   hall recall down to the 95 % bound, so it was not taken.
//! - *No-returns* clear only `no_return_clear_m`: a CARMEN no-return may be glass or a
//!   black surface close by, so clearing to the sensor's 80 m would wrongly free walls.
//! - *Free range* is capped (`max_free_range_m`) for cost: 1.7 M beams of fr079 at 5 cm
//!   already mean about 10^8 cell visits.
//!
//! # Parallelism and determinism
//!
//! Scans are split into contiguous chunks, one per rayon worker (fewer when their count
//! grids together would exceed `max_cells`); each chunk counts into its own grid and the
//! grids are summed. Integer addition is exact and commutative, so the counts, and hence
//! every classification, are identical for any number of threads. The classification
//! is a per-scan parallel map collected in order.

pub mod raycast;
pub mod render;
#[cfg(test)]
mod tests;

use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::geom::Point2;
use crate::point_map::PointMap;
use crate::scan::Scan;

pub use render::{render_filter, render_grid};

/// Parameters of the occupancy grid and the dynamic-beam filter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridConfig {
    /// Run the filter. Default true (Sack & Burgard s2.2 filters before every method).
    pub enabled: bool,
    /// Cell side, metres. Default 0.05 (issue 3; Sack & Burgard does not give its resolution).
    pub resolution_m: f64,
    /// Largest grid accepted, cells; also bounds all per-worker count grids together.
    /// Default 50,000,000 (400 MB of counts).
    pub max_cells: u64,
    /// Free-space marking along a return stops this far from the sensor, metres.
    /// Default 20.0 (issue 3's cost note; indoor logs rarely see farther).
    pub max_free_range_m: f64,
    /// A no-return beam marks cells free up to this range, metres. Default 10.0 (a
    /// CARMEN no-return can be glass or black close by; chosen short of the 80 m sensor).
    pub no_return_clear_m: f64,
    /// Free-space marking stops this far before a return's end point, metres. Default
    /// 0.10 (two cells: keeps beams from clearing the wall they hit).
    pub stop_short_m: f64,
    /// A cell is occupied when at least this fraction of the beams reaching it ended in
    /// it. Default 0.15 (well below the ~1/3 of beams a chair leg stops in a 5 cm cell,
    /// above the few per cent of a person's trail; chosen on fr079 and the hall world,
    /// see the module docs).
    pub occupied_ratio: f64,
    /// A cell is free when at most this fraction of the beams reaching it ended in it.
    /// Default 0.10 (issue 3: "seen through far more often than hit").
    pub free_ratio: f64,
    /// A cell is judged free only after this many beams reached it (hits + misses).
    /// Default 10 (rarely seen cells are never judged).
    pub min_observations: u32,
    /// Chebyshev radius of the neighbourhood that must hold no occupied cell, cells.
    /// Default 2 (5x5; tolerates the blur of walls over 2-3 cells in registered logs;
    /// chosen on the hall world and fr079, see the module docs).
    pub neighbourhood_cells: u32,
}

impl Default for GridConfig {
    fn default() -> Self {
        GridConfig {
            enabled: true,
            resolution_m: 0.05,
            max_cells: 50_000_000,
            max_free_range_m: 20.0,
            no_return_clear_m: 10.0,
            stop_short_m: 0.10,
            occupied_ratio: 0.15,
            free_ratio: 0.10,
            min_observations: 10,
            neighbourhood_cells: 2,
        }
    }
}

impl GridConfig {
    fn validate(&self) -> Result<()> {
        let positive = |v: f64, key: &str| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::Config(format!(
                    "grid.{key} must be finite and > 0, got {v}"
                )))
            }
        };
        positive(self.resolution_m, "resolution_m")?;
        for (v, key) in [
            (self.max_free_range_m, "max_free_range_m"),
            (self.no_return_clear_m, "no_return_clear_m"),
            (self.stop_short_m, "stop_short_m"),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Config(format!(
                    "grid.{key} must be finite and >= 0, got {v}"
                )));
            }
        }
        if !(0.0 <= self.free_ratio
            && self.free_ratio < self.occupied_ratio
            && self.occupied_ratio <= 1.0)
        {
            return Err(Error::Config(format!(
                "need 0 <= grid.free_ratio ({}) < grid.occupied_ratio ({}) <= 1",
                self.free_ratio, self.occupied_ratio
            )));
        }
        Ok(())
    }
}

/// What the filter did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FilterStats {
    /// Beams in all scans.
    pub beams: u64,
    /// Returns (beams with an end point).
    pub returns: u64,
    /// No-return beams (used to clear free space).
    pub no_returns: u64,
    /// Returns classified dynamic and removed.
    pub dynamic_beams: u64,
    /// `dynamic_beams / returns` (0 when there are no returns).
    pub dynamic_fraction: f64,
    /// Cell side, metres.
    pub resolution_m: f64,
    /// Grid width, cells.
    pub grid_width_cells: usize,
    /// Grid height, cells.
    pub grid_height_cells: usize,
    /// World position of the grid's lower-left corner, metres.
    pub grid_origin_m: [f64; 2],
    /// Cells classified occupied.
    pub occupied_cells: u64,
    /// Cells classified free.
    pub free_cells: u64,
    /// Free-space cell visits (the sum of all misses).
    pub cell_visits: u64,
    /// Count grids used in parallel (one per worker, bounded by `max_cells`).
    pub count_grids: usize,
    /// Wall-clock seconds for grid and classification.
    pub time_s: f64,
}

/// Hit and miss counts over the whole log, with the thresholds that read them.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    /// World position of the lower-left corner of cell (0, 0), metres.
    pub origin_m: [f64; 2],
    /// Cell side, metres.
    pub resolution_m: f64,
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Beams ending in each cell, row-major (`j * width + i`).
    pub hits: Vec<u32>,
    /// Beams passing through each cell (free-space marks), row-major.
    pub misses: Vec<u32>,
    /// Occupied at or above this hit ratio.
    pub occupied_ratio: f64,
    /// Free at or below this hit ratio.
    pub free_ratio: f64,
    /// Free only with at least this many observations.
    pub min_observations: u32,
}

impl OccupancyGrid {
    /// The cell holding world point `p`, as `(column, row)`, `None` outside the grid.
    pub fn cell_of(&self, p: &Point2) -> Option<(usize, usize)> {
        let g = self.to_grid(p.x, p.y);
        if !(g[0] >= 0.0 && g[1] >= 0.0) {
            return None;
        }
        let (i, j) = (g[0] as usize, g[1] as usize);
        (i < self.width && j < self.height).then_some((i, j))
    }

    /// Flat index of cell `(i, j)`.
    pub fn index(&self, i: usize, j: usize) -> usize {
        j * self.width + i
    }

    /// The hit ratio `hits / (hits + misses)` of cell `idx`; `None` when unknown.
    pub fn hit_ratio(&self, idx: usize) -> Option<f64> {
        let (h, m) = (u64::from(self.hits[idx]), u64::from(self.misses[idx]));
        (h + m > 0).then(|| h as f64 / (h + m) as f64)
    }

    /// True when cell `idx` is occupied.
    pub fn is_occupied(&self, idx: usize) -> bool {
        let (h, m) = (f64::from(self.hits[idx]), f64::from(self.misses[idx]));
        h > 0.0 && h >= self.occupied_ratio * (h + m)
    }

    /// True when cell `idx` is free: seen through far more often than hit.
    pub fn is_free(&self, idx: usize) -> bool {
        let (h, m) = (u64::from(self.hits[idx]), u64::from(self.misses[idx]));
        h + m >= u64::from(self.min_observations) && h as f64 <= self.free_ratio * (h + m) as f64
    }

    /// True when no beam touched cell `idx`.
    pub fn is_unknown(&self, idx: usize) -> bool {
        self.hits[idx] == 0 && self.misses[idx] == 0
    }

    /// True when a beam ending at world point `p` is dynamic: its cell is free and no
    /// cell within `radius` cells is occupied. Points outside the grid are not dynamic.
    pub fn ends_in_free_space(&self, p: &Point2, radius: u32) -> bool {
        let Some((i, j)) = self.cell_of(p) else {
            return false;
        };
        if !self.is_free(self.index(i, j)) {
            return false;
        }
        let r = radius as usize;
        let (i0, i1) = (i.saturating_sub(r), (i + r).min(self.width - 1));
        let (j0, j1) = (j.saturating_sub(r), (j + r).min(self.height - 1));
        (j0..=j1).all(|jj| (i0..=i1).all(|ii| !self.is_occupied(self.index(ii, jj))))
    }

    fn to_grid(&self, x: f64, y: f64) -> [f64; 2] {
        [
            (x - self.origin_m[0]) / self.resolution_m,
            (y - self.origin_m[1]) / self.resolution_m,
        ]
    }
}

/// The filtered point map and what was removed.
#[derive(Debug, Clone)]
pub struct Filtered {
    /// Points of the static beams (returns kept), per-scan order kept.
    pub map: PointMap,
    /// Points of the removed (dynamic) beams, same span structure.
    pub removed: PointMap,
    /// Per scan, per beam: true when the beam was classified dynamic.
    pub dynamic: Vec<Vec<bool>>,
    /// The occupancy grid the classification used.
    pub grid: OccupancyGrid,
    /// What the filter did.
    pub stats: FilterStats,
}

/// One beam's contribution: the free segment and the hit, world frame.
struct Ray {
    origin: [f64; 2],
    free_end: Option<[f64; 2]>,
    hit: Option<[f64; 2]>,
}

/// The ray of beam `i` of `scan` (step 1), `None` when the reading says nothing.
#[inline]
fn ray(scan: &Scan, i: usize, cfg: &GridConfig) -> Option<Ray> {
    let r = *scan.ranges_m.get(i)?;
    let p = &scan.world_from_sensor;
    let origin = [p.x_m, p.y_m];
    let a = scan.beam_angle_in_world(i);
    let (s, c) = a.sin_cos();
    if !(origin[0].is_finite() && origin[1].is_finite() && s.is_finite()) {
        return None;
    }
    let at = |t: f64| [origin[0] + t * c, origin[1] + t * s];
    if r.is_finite() && r > 0.0 {
        let r = f64::from(r);
        let free = (r - cfg.stop_short_m).min(cfg.max_free_range_m);
        Some(Ray {
            origin,
            free_end: (free > 0.0).then(|| at(free)),
            hit: Some(at(r)),
        })
    } else if r == crate::scan::NO_RETURN {
        let free = cfg.no_return_clear_m;
        Some(Ray {
            origin,
            free_end: (free > 0.0).then(|| at(free)),
            hit: None,
        })
    } else {
        None
    }
}

/// Bounding box `[min_x, min_y, max_x, max_y]` of all rays (step 2); `None` when empty.
fn extent(scans: &[Scan], cfg: &GridConfig) -> Option<[f64; 4]> {
    let grow = |b: &mut [f64; 4], p: [f64; 2]| {
        b[0] = b[0].min(p[0]);
        b[1] = b[1].min(p[1]);
        b[2] = b[2].max(p[0]);
        b[3] = b[3].max(p[1]);
    };
    let empty = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    // min/max are exact and order-independent, so the parallel reduction is deterministic.
    let b = scans
        .par_iter()
        .map(|scan| {
            let mut b = empty;
            for i in 0..scan.ranges_m.len() {
                if let Some(r) = ray(scan, i, cfg) {
                    grow(&mut b, r.origin);
                    if let Some(p) = r.free_end {
                        grow(&mut b, p);
                    }
                    if let Some(p) = r.hit {
                        grow(&mut b, p);
                    }
                }
            }
            b
        })
        .reduce(
            || empty,
            |a, b| {
                [
                    a[0].min(b[0]),
                    a[1].min(b[1]),
                    a[2].max(b[2]),
                    a[3].max(b[3]),
                ]
            },
        );
    (b[0] <= b[2] && b[1] <= b[3]).then_some(b)
}

/// Builds the occupancy grid of `scans` (steps 1-4); also returns the number of count
/// grids used.
pub fn build_grid(scans: &[Scan], cfg: &GridConfig) -> Result<(OccupancyGrid, usize)> {
    cfg.validate()?;
    let res = cfg.resolution_m;
    let margin = f64::from(cfg.neighbourhood_cells) + 1.0;
    let b = extent(scans, cfg).unwrap_or([0.0; 4]);
    // Half a cell more on the low side puts the lowest point at a cell centre, away from
    // boundaries, so rounding never moves it out of the grid.
    let origin_m = [b[0] - (margin + 0.5) * res, b[1] - (margin + 0.5) * res];
    let w = ((b[2] - origin_m[0]) / res).floor() + 1.0 + margin;
    let h = ((b[3] - origin_m[1]) / res).floor() + 1.0 + margin;
    let cells_f = w * h;
    if cells_f.is_nan() || cells_f > cfg.max_cells as f64 {
        return Err(Error::Limit {
            what: "occupancy grid cells (extent of the log at grid.resolution_m)",
            got: if cells_f.is_finite() {
                cells_f as u64
            } else {
                u64::MAX
            },
            limit: cfg.max_cells,
            setting: "grid.max_cells",
        });
    }
    let (width, height) = (w as usize, h as usize);
    let cells = width * height;
    let beams: u64 = scans.iter().map(|s| s.ranges_m.len() as u64).sum();
    if beams >= u64::from(u32::MAX) {
        return Err(Error::Limit {
            what: "beams in one log (u32 cell counts)",
            got: beams,
            limit: u64::from(u32::MAX) - 1,
            setting: "(split the log)",
        });
    }

    // Step 3: one count grid per chunk of scans, summed exactly.
    let by_memory = (cfg.max_cells as usize / cells.max(1)).max(1);
    let n_chunks = rayon::current_num_threads()
        .min(by_memory)
        .min(scans.len())
        .max(1);
    let chunk_len = scans.len().div_ceil(n_chunks).max(1);
    let to_grid = |p: [f64; 2]| [(p[0] - origin_m[0]) / res, (p[1] - origin_m[1]) / res];
    let count = |chunk: &[Scan]| {
        let mut hits = vec![0u32; cells];
        let mut misses = vec![0u32; cells];
        for scan in chunk {
            for i in 0..scan.ranges_m.len() {
                let Some(r) = ray(scan, i, cfg) else {
                    continue;
                };
                if let Some(e) = r.free_end {
                    raycast::count_cells(&mut misses, width, to_grid(r.origin), to_grid(e));
                }
                if let Some(p) = r.hit {
                    let g = to_grid(p);
                    hits[g[1] as usize * width + g[0] as usize] += 1;
                }
            }
        }
        (hits, misses)
    };
    let mut parts: Vec<(Vec<u32>, Vec<u32>)> = scans.par_chunks(chunk_len).map(count).collect();
    let (mut hits, mut misses) = parts
        .pop()
        .unwrap_or_else(|| (vec![0; cells], vec![0; cells]));
    for (h, m) in &parts {
        hits.par_iter_mut()
            .zip(h.par_iter())
            .for_each(|(a, b)| *a += b);
        misses
            .par_iter_mut()
            .zip(m.par_iter())
            .for_each(|(a, b)| *a += b);
    }
    Ok((
        OccupancyGrid {
            origin_m,
            resolution_m: res,
            width,
            height,
            hits,
            misses,
            occupied_ratio: cfg.occupied_ratio,
            free_ratio: cfg.free_ratio,
            min_observations: cfg.min_observations,
        },
        n_chunks,
    ))
}

/// Removes beams that end in free space (Sack & Burgard s2.2): builds the occupancy grid over all
/// `scans` and drops every return whose end cell is free with no occupied cell around it.
/// Deterministic for any number of threads.
pub fn filter_dynamic(scans: &[Scan], cfg: &GridConfig) -> Result<Filtered> {
    let t0 = Instant::now();
    let (grid, count_grids) = build_grid(scans, cfg)?;

    // Step 5: classify every return, scans in parallel, collected in order. Cell states
    // first (bit 0 occupied, bit 1 free), so the neighbourhood test reads bytes.
    let state: Vec<u8> = (0..grid.hits.len())
        .into_par_iter()
        .map(|c| u8::from(grid.is_occupied(c)) | (u8::from(grid.is_free(c)) << 1))
        .collect();
    let r = cfg.neighbourhood_cells as usize;
    let is_dynamic = |p: &Point2| {
        let Some((i, j)) = grid.cell_of(p) else {
            return false;
        };
        if state[grid.index(i, j)] & 2 == 0 {
            return false;
        }
        let (i0, i1) = (i.saturating_sub(r), (i + r).min(grid.width - 1));
        let (j0, j1) = (j.saturating_sub(r), (j + r).min(grid.height - 1));
        (j0..=j1).all(|jj| {
            let row = &state[grid.index(i0, jj)..=grid.index(i1, jj)];
            row.iter().all(|s| s & 1 == 0)
        })
    };
    let dynamic: Vec<Vec<bool>> = scans
        .par_iter()
        .map(|scan| {
            (0..scan.ranges_m.len())
                .map(|i| scan.endpoint_in_world(i).is_some_and(|p| is_dynamic(&p)))
                .collect()
        })
        .collect();

    let map = PointMap::from_scans(scans, |s, b| !dynamic[s][b]);
    let removed = PointMap::from_scans(scans, |s, b| dynamic[s][b]);
    let beams: u64 = scans.iter().map(|s| s.ranges_m.len() as u64).sum();
    let no_returns: u64 = scans
        .iter()
        .map(|s| {
            s.ranges_m
                .iter()
                .filter(|r| **r == crate::scan::NO_RETURN)
                .count() as u64
        })
        .sum();
    let returns = (map.points.len() + removed.points.len()) as u64;
    let dynamic_beams = removed.points.len() as u64;
    let occupied_cells = state.par_iter().filter(|s| **s & 1 != 0).count() as u64;
    let free_cells = state.par_iter().filter(|s| **s & 2 != 0).count() as u64;
    let cell_visits = grid.misses.par_iter().map(|m| u64::from(*m)).sum();
    let stats = FilterStats {
        beams,
        returns,
        no_returns,
        dynamic_beams,
        dynamic_fraction: if returns > 0 {
            dynamic_beams as f64 / returns as f64
        } else {
            0.0
        },
        resolution_m: grid.resolution_m,
        grid_width_cells: grid.width,
        grid_height_cells: grid.height,
        grid_origin_m: grid.origin_m,
        occupied_cells,
        free_cells,
        cell_visits,
        count_grids,
        time_s: t0.elapsed().as_secs_f64(),
    };
    Ok(Filtered {
        map,
        removed,
        dynamic,
        grid,
        stats,
    })
}
