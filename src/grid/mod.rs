//! Occupancy grid over the whole log and the dynamic-beam filter (Sack & Burgard s2.2: "We compute
//! an occupancy grid map of the environment and identify all beams that end in cells not
//! covered by obstacles. These beams are regarded as reflected by dynamic objects and
//! filtered out before the line extraction.").
//!
//! # Parameters (see [`GridConfig`])
//!
//! - `enabled` (default true): run the filter (`--no-filter` turns it off).
//! - `resolution_m` (default 0.05): cell side.
//! - `max_cells` (default 50,000,000): most cells stored (the 16 x 16-cell blocks beams
//!   touched, see step 2); the box may hold up to 16 times as many. Each worker's count
//!   grid holds at most this many cells too, so memory is bounded by
//!   `(2 + threads) * 4` bytes per cell.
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
//! - `epochs` (default 16), `absence_p` (0.001), `min_absent_epochs` (2), `min_hit_epochs`
//!   (5), `max_epoch_hit_share` (0.5), `persistent_ratio` (0.04): the evidence over time
//!   (step 5 below); `epochs = 1` turns it off.
//! - `free_space` (default `judged`): where the misses are kept (step 3c).
//!
//! # Algorithm
//!
//! 1. **Rays.** For every beam of every scan, in the world frame: the sensor origin `o`,
//!    the direction `d`, and (a) for a return at range `r`: the end point `o + r d` (a
//!    hit) and the free segment `o -> o + min(r - stop_short_m, max_free_range_m) d`
//!    (none when that length is not positive); (b) for a no-return (`+inf`): the free
//!    segment `o -> o + no_return_clear_m d` and no hit; (c) NaN, zero or negative
//!    readings, or non-finite poses, are skipped.
//! 2. **Extent and storage.** The grid covers the bounding box of all ray ends and
//!    origins plus `neighbourhood_cells + 1` cells of margin (and half a cell on the low
//!    side); its bounds are a [`CellIndex`] ([`OccupancyGrid::cells`]), as EM's and the
//!    segment grid's are. Cells are *stored* in blocks of 16 x 16 ([`blocks`]): only the
//!    blocks a beam ends in or passes through, so time and memory follow the traversed
//!    cells, not the box (a campus's box is mostly space no beam reaches). A box of more
//!    than 16 x `max_cells` cells, or more than `max_cells` stored cells, is an
//!    [`Error::Limit`] naming `grid.max_cells`.
//! 3. **Counts.** Every free segment is walked with the exact Amanatides-Woo traversal
//!    ([`raycast::traverse`]); each cell it visits (start and end cell included) gets one
//!    *miss*; each hit's end cell gets one *hit*. Counts are `u32`, so they are exact.
//!    The hits come first; then, when the blocks hit cover at least a quarter of the box
//!    (a building) or the box is small (at most 4 M cells, 16 MB a count grid: a tile
//!    of [`crate::tiles`]), the misses are counted in a flat dense grid of the box
//!    ([`raycast::count_cells`], the fastest walk), else (a campus, a long corridor) only
//!    in the blocks a free segment passes, found by a walk at block scale first
//!    ([`blocks::count_ray`]). Both count exactly the same cells; the choice follows the
//!    data alone, not the threads.
//!    (c) *Where the misses are kept.* The classification reads the cells that hold a
//!    return and their neighbours' hits, never the misses of a cell no return ended in
//!    (steps 4 to 6). So by default (`free_space = judged`) only the blocks with a hit
//!    keep their misses; the cells of a free segment outside them are walked and
//!    dropped. The filter's result is the same as with the misses kept in every block a
//!    beam passed (`free_space = everywhere`, which `build --ros-map` and `--grid-png`
//!    choose, as their pictures show the whole free space). A campus's open ground is
//!    walked by many beams and holds few returns, so most of its blocks keep nothing.
//! 4. **Occupancy from counts.** With the whole log at hand the counts themselves are the
//!    evidence: the hit ratio `q(c) = hits / (hits + misses)`. A cell is *occupied* when
//!    `hits > 0`, `q >= occupied_ratio` and it is not transient (step 5), *free* when
//!    `hits + misses >= min_observations` and `q <= free_ratio` (seen through at least 9
//!    times per hit).
//! 5. **Evidence over time** (`epochs`, default 16). The scans are cut into equal runs
//!    (epochs, fixed by the log, not by the threads); every cell with a hit gets its hits
//!    and misses per epoch. With `q_on` the cell's ratio over the epochs in which it was
//!    hit (one observation added to the denominator), an epoch without hits and `m`
//!    misses is a *clear absence* when `(1 - q_on)^m < absence_p` (0.001): a surface
//!    there all the time would almost surely have been hit. A cell with at least
//!    `min_absent_epochs` (2) clear absences is *transient*: something stood there and
//!    left, came later, or passed. A cell that is not transient, with `q >=
//!    persistent_ratio` (0.04), whose 3x3 neighbourhood (transient cells left out) was hit
//!    in at least `min_hit_epochs` (5) epochs with no epoch holding more than
//!    `max_epoch_hit_share` (half) of those hits is *persistent*: hit steadily, like glass
//!    that returns a share of the beams all the time.
//! 6. **Classification.** A return is *dynamic* (removed) when its end cell is transient
//!    and no cell within `neighbourhood_cells` (Chebyshev distance) is occupied, or when
//!    its end cell is free, neither transient nor persistent, and no cell within
//!    `neighbourhood_cells` is occupied or persistent. Evidence of change overrides the
//!    weak protection of a persistent cell; only occupied cells protect a transient one
//!    (the blurred front of a wall). No-returns and skipped readings are never removed
//!    (they have no point anyway).
//!
//! Sack & Burgard note that the offline methods can "retrospectively identify measurements
//! as dynamic": step 5 is that. The persistence rule costs some people: a walkway crossed
//! again and again all through the log looks, cell by cell, like a pane that returns a
//! few beams in a hundred; the pooled neighbourhood and the bunching bound keep most of
//! them out. Limits: an object that stays for the whole log is static (nothing tells it
//! apart from a wall); a door that is open for part of the log is removed like the cart;
//! glass returning fewer than `persistent_ratio` of the beams is still removed; the
//! per-scan incremental method cannot use glass returns at all (one in ten beams never
//! gives two neighbouring points on a line). What the evidence over time removes on the
//! hall and the changing hall: `docs/design/filter.md`.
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
//!   so is ours. A person standing still for a while and then leaving is transient (step
//!   5) and removed, unless within `neighbourhood_cells` of an occupied cell.
//! - *Hit ratio, not summed log-odds.* A summed log-odds `hits l_occ - misses l_free`
//!   with a fixed "free" bound tends, for cells seen many times, to the ratio bound
//!   `l_free / (l_occ + l_free)` (32 % with the usual 0.85 / 0.4), which removes chair
//!   and table legs hit by a third of the beams that pass their cell. A person's trail is hit by a few scans and seen through by hundreds
//!   (q of a few %), so a ratio bound well below the occupied one separates the two.
//! - *Defaults* were chosen on the hall world (labels) and four real logs (fraction
//!   removed; no labels, so lower is safer once the hall recall holds); the table is in
//!   `docs/design/filter.md`.
//! - *No-returns* clear only `no_return_clear_m`: a CARMEN no-return may be glass or a
//!   black surface close by, so clearing to the sensor's 80 m would wrongly free walls.
//! - *Free range* is capped (`max_free_range_m`) for cost: every cell a free segment
//!   crosses is one visit, so the walk's cost grows with the range.
//!
//! # Parallelism and determinism
//!
//! Scans are split into contiguous chunks, one per rayon worker; each chunk counts into
//! its own grid and the grids are summed. The stored blocks are laid out in row-major
//! block order whatever worker touched them first. Integer addition is exact and commutative, so the counts, and hence
//! every classification, are identical for any number of threads. The classification
//! is a per-scan parallel map collected in order.

pub mod blocks;
pub mod rank;
pub mod raycast;
pub mod render;
#[cfg(test)]
mod tests;

use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::cells::CellIndex;
use crate::error::{Error, Result};
use crate::geom::Point2;
use crate::point_map::PointMap;
use crate::scan::Scan;
use blocks::{BLOCK_CELLS, BlockCounts, BlockLayout};
use rank::HitRank;

pub use render::{render_filter, render_grid};

/// Parameters of the occupancy grid and the dynamic-beam filter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GridConfig {
    /// Run the filter. Default true (Sack & Burgard s2.2 filters before every method).
    pub enabled: bool,
    /// Cell side, metres. Default 0.05 (Sack & Burgard does not give its resolution).
    pub resolution_m: f64,
    /// Most cells stored (16 x 16-cell blocks beams touched; the box may hold 16 times
    /// as many); each worker's count grid holds at most this many too. Default
    /// 50,000,000 (200 MB per count array).
    pub max_cells: u64,
    /// Free-space marking along a return stops this far from the sensor, metres.
    /// Default 20.0 (the walk's cost grows with it; indoor logs rarely see farther).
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
    /// docs/design/filter.md).
    pub occupied_ratio: f64,
    /// A cell is free when at most this fraction of the beams reaching it ended in it.
    /// Default 0.10 ("seen through far more often than hit").
    pub free_ratio: f64,
    /// A cell is judged free only after this many beams reached it (hits + misses).
    /// Default 10 (rarely seen cells are never judged).
    pub min_observations: u32,
    /// Chebyshev radius of the neighbourhood that must hold no occupied cell, cells.
    /// Default 2 (5x5; tolerates the blur of walls over 2-3 cells in registered logs;
    /// chosen on the hall world and fr079, docs/design/filter.md).
    pub neighbourhood_cells: u32,
    /// The log is cut into this many equal runs of scans (epochs) for the evidence over
    /// time; 1 turns that evidence off (the whole-log counts alone decide). Default 16.
    pub epochs: u32,
    /// An epoch in which a hit cell was seen through `m` times and never hit is a *clear
    /// absence* when a surface there, hit at the cell's ratio while present, would have
    /// been hit with probability at least `1 - absence_p`. Default 0.001.
    pub absence_p: f64,
    /// A hit cell with at least this many clear absences is *transient*: something was
    /// there for a while and left (or came, or passed). Default 2.
    pub min_absent_epochs: u32,
    /// A cell (not transient) is hit steadily over time when the hits of its 3x3
    /// neighbourhood fall in at least this many epochs, none holding more than
    /// `max_epoch_hit_share` of them. Default 5 (chosen on the changing hall,
    /// docs/design/filter.md).
    pub min_hit_epochs: u32,
    /// See `min_hit_epochs`: hits that bunch in one epoch (a person who stood there a
    /// while) are not steady. Default 0.5.
    pub max_epoch_hit_share: f64,
    /// A cell hit steadily over time keeps its returns (and those of free cells around it)
    /// from this hit ratio up, though below `occupied_ratio`: glass and other surfaces that
    /// return a share of the beams all the time. Default 0.04.
    pub persistent_ratio: f64,
    /// Where the misses are kept (step 3c): `judged`, only in the blocks that hold a
    /// return, all the classification reads; or `everywhere` a beam passed, which the
    /// pictures and the map_server grid of the whole free space need (`build
    /// --ros-map`, `--grid-png` and `--filter-png` choose it). Default `judged`. The
    /// filter's result is the same either way.
    pub free_space: FreeSpace,
}

/// Where the occupancy grid keeps its miss counts ([`GridConfig::free_space`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FreeSpace {
    /// Only in the blocks that hold a return (the cells the classification reads).
    #[default]
    Judged,
    /// In every block a beam passed (the whole free space).
    Everywhere,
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
            epochs: 16,
            absence_p: 0.001,
            min_absent_epochs: 2,
            min_hit_epochs: 5,
            max_epoch_hit_share: 0.5,
            persistent_ratio: 0.04,
            free_space: FreeSpace::Judged,
        }
    }
}

impl GridConfig {
    pub(crate) fn validate(&self) -> Result<()> {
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
        if !(0.0 < self.persistent_ratio && self.persistent_ratio <= self.occupied_ratio) {
            return Err(Error::Config(format!(
                "need 0 < grid.persistent_ratio ({}) <= grid.occupied_ratio ({})",
                self.persistent_ratio, self.occupied_ratio
            )));
        }
        if !(self.absence_p > 0.0 && self.absence_p < 1.0) {
            return Err(Error::Config(format!(
                "grid.absence_p must be a probability in (0, 1), got {}",
                self.absence_p
            )));
        }
        if !(self.max_epoch_hit_share > 0.0 && self.max_epoch_hit_share <= 1.0) {
            return Err(Error::Config(format!(
                "grid.max_epoch_hit_share must be a share in (0, 1], got {}",
                self.max_epoch_hit_share
            )));
        }
        if self.min_absent_epochs == 0 || self.min_hit_epochs == 0 {
            return Err(Error::Config(format!(
                "grid.min_absent_epochs ({}) and grid.min_hit_epochs ({}) must be at least 1",
                self.min_absent_epochs, self.min_hit_epochs
            )));
        }
        if self.max_cells == 0 || self.min_observations == 0 {
            return Err(Error::Config(format!(
                "grid.max_cells ({}) and grid.min_observations ({}) must be at least 1",
                self.max_cells, self.min_observations
            )));
        }
        if self.epochs == 0 || self.epochs > 1024 {
            return Err(Error::Config(format!(
                "grid.epochs must be from 1 to 1024, got {}",
                self.epochs
            )));
        }
        if self.neighbourhood_cells > 64 {
            return Err(Error::Config(format!(
                "grid.neighbourhood_cells must be at most 64 cells, got {}",
                self.neighbourhood_cells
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
    /// Cells with storage: the 16 x 16-cell blocks that beams touched (the box has
    /// `grid_width_cells * grid_height_cells`).
    pub stored_cells: u64,
    /// World position of the grid's lower-left corner, metres.
    pub grid_origin_m: [f64; 2],
    /// Cells classified occupied.
    pub occupied_cells: u64,
    /// Cells classified free.
    pub free_cells: u64,
    /// Epochs of the evidence over time (1: off).
    pub epochs: usize,
    /// Judged cells hit in too few epochs: something was there for a while and left.
    pub transient_cells: u64,
    /// Cells below `occupied_ratio` that keep their returns because they were hit
    /// steadily over time (glass).
    pub persistent_cells: u64,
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
    /// Where each cell's counts are: blocks of 16 x 16 cells, stored only where beams
    /// passed ([`blocks`]); [`Self::index`] gives a cell's flat index.
    pub layout: BlockLayout,
    /// Beams ending in each stored cell, by flat index ([`Self::index`]).
    pub hits: Vec<u32>,
    /// Beams passing through each stored cell (free-space marks), by flat index.
    pub misses: Vec<u32>,
    /// Occupied at or above this hit ratio.
    pub occupied_ratio: f64,
    /// Free at or below this hit ratio.
    pub free_ratio: f64,
    /// Occupied from this hit ratio up when hit steadily over time.
    pub persistent_ratio: f64,
    /// Free only with at least this many observations.
    pub min_observations: u32,
    /// Epochs the evidence over time was counted in.
    pub epochs: usize,
    /// Flat indices of the cells with at least one hit, ascending.
    pub hit_cells: Vec<usize>,
    /// Per cell, its index in `hit_cells` (none for cells never hit).
    slot_of: HitRank,
    /// Per hit cell (same order): its evidence over time, judged and transient flags.
    change: Vec<u8>,
    /// Where the misses were kept: with [`FreeSpace::Judged`] only the blocks holding a
    /// hit have storage, and every other cell reads as never seen.
    pub free_space: FreeSpace,
    /// Free-space cell visits of all the free segments (wherever their misses were kept).
    pub cell_visits: u64,
}

impl OccupancyGrid {
    /// The cell holding world point `p`, as `(column, row)`, `None` outside the grid.
    pub fn cell_of(&self, p: &Point2) -> Option<(usize, usize)> {
        self.cells().cell_of(p)
    }

    /// Flat index of cell `(i, j)` into [`Self::hits`] and [`Self::misses`]; a cell
    /// no beam came near has an index into a block of zeros (never seen).
    pub fn index(&self, i: usize, j: usize) -> usize {
        self.layout.index(i, j)
    }

    /// Cells with storage: the blocks beams touched, 256 cells each (the box has
    /// `width * height`).
    pub fn stored_cells(&self) -> usize {
        self.hits.len()
    }

    /// The grid's bounds and indexing (origin, cell side, columns, rows).
    pub fn cells(&self) -> CellIndex {
        CellIndex::from_parts(
            Point2::new(self.origin_m[0], self.origin_m[1]),
            self.resolution_m,
            self.width,
            self.height,
        )
    }

    /// The hit ratio `hits / (hits + misses)` of cell `idx`; `None` when unknown.
    pub fn hit_ratio(&self, idx: usize) -> Option<f64> {
        let (h, m) = (u64::from(self.hits[idx]), u64::from(self.misses[idx]));
        (h + m > 0).then(|| h as f64 / (h + m) as f64)
    }

    /// The evidence-over-time flags of cell `idx` (0 for cells never hit).
    fn change_of(&self, idx: usize) -> u8 {
        self.slot_of.rank(idx).map_or(0, |s| self.change[s])
    }

    /// True when cell `idx` was judged over time and found transient: hit in too few of
    /// the epochs in which a static surface would have been hit.
    pub fn is_transient(&self, idx: usize) -> bool {
        self.change_of(idx) & TRANSIENT != 0
    }

    /// True when cell `idx` is occupied: hit at a ratio of at least `occupied_ratio` and
    /// not transient. Occupied cells keep every return within the neighbourhood.
    pub fn is_occupied(&self, idx: usize) -> bool {
        let (h, m) = (f64::from(self.hits[idx]), f64::from(self.misses[idx]));
        h > 0.0 && h >= self.occupied_ratio * (h + m) && self.change_of(idx) & TRANSIENT == 0
    }

    /// True when cell `idx` was hit steadily over time (in at least `min_hit_epochs`
    /// epochs, not transient) at a ratio of at least `persistent_ratio`: glass. Such a cell
    /// keeps its own returns, not its neighbours'.
    pub fn is_persistent(&self, idx: usize) -> bool {
        self.change_of(idx) & PERSISTENT != 0
    }

    /// The state the classification reads: the [`CELL_OCCUPIED`], [`CELL_PERSISTENT`],
    /// [`CELL_FREE`] and [`CELL_TRANSIENT`] bits of cell `idx`.
    pub fn cell_state(&self, idx: usize) -> u8 {
        if self.hits[idx] == 0 {
            // Never hit: neither occupied, persistent nor transient.
            return if self.is_free(idx) { CELL_FREE } else { 0 };
        }
        let bit = |on: bool, b: u8| if on { b } else { 0 };
        bit(self.is_occupied(idx), CELL_OCCUPIED)
            | bit(self.is_persistent(idx), CELL_PERSISTENT)
            | bit(self.is_free(idx), CELL_FREE)
            | bit(self.is_transient(idx), CELL_TRANSIENT)
    }

    /// True when a return ending in cell `(i, j)` is dynamic, with `state(idx)` the
    /// [`Self::cell_state`] of a cell: the cell is transient and no cell within `radius`
    /// is occupied, or it is free (and neither transient nor persistent) and no cell
    /// within `radius` is occupied or persistent. Evidence of change overrides the weak
    /// protection of glass; only occupied cells protect a transient one (a wall's blur).
    fn dynamic_at(&self, i: usize, j: usize, radius: u32, state: impl Fn(usize) -> u8) -> bool {
        let own = state(self.index(i, j));
        let clear_of = |bits: u8, r: usize| {
            let (i0, i1) = (i.saturating_sub(r), (i + r).min(self.width - 1));
            let (j0, j1) = (j.saturating_sub(r), (j + r).min(self.height - 1));
            (j0..=j1).all(|jj| (i0..=i1).all(|ii| state(self.index(ii, jj)) & bits == 0))
        };
        if own & CELL_TRANSIENT != 0 {
            clear_of(CELL_OCCUPIED, radius as usize)
        } else if own & (CELL_FREE | CELL_PERSISTENT) == CELL_FREE {
            clear_of(CELL_OCCUPIED, radius as usize) && clear_of(CELL_PERSISTENT, radius as usize)
        } else {
            false
        }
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

    /// Per stored cell, [`CELL_OCCUPIED`] when an occupied cell lies within `radius`
    /// (Chebyshev distance) and [`CELL_PERSISTENT`] when a persistent one does, from
    /// the cell states `state` ([`Self::cell_state`] of every stored cell). Both kinds
    /// are hit cells, so each marks its neighbourhood: the cost follows the hit cells,
    /// not the returns times the neighbourhood. Cells of blocks without storage are
    /// never the end cell of a return, so their marks are not kept.
    fn near_marks(&self, state: &[u8], radius: u32) -> Vec<u8> {
        let r = radius as usize;
        let mut near = vec![0u8; state.len()];
        for &c in &self.hit_cells {
            let bits = state[c] & (CELL_OCCUPIED | CELL_PERSISTENT);
            if bits == 0 {
                continue;
            }
            let (i, j) = self.layout.cell(c);
            let (i0, i1) = (i.saturating_sub(r), (i + r).min(self.width - 1));
            let (j0, j1) = (j.saturating_sub(r), (j + r).min(self.height - 1));
            for jj in j0..=j1 {
                for ii in i0..=i1 {
                    if self.layout.is_stored(ii, jj) {
                        near[self.layout.index(ii, jj)] |= bits;
                    }
                }
            }
        }
        near
    }

    /// True when a beam ending at world point `p` is dynamic (see the module docs, step 6,
    /// for the rule). Points outside the grid are not dynamic.
    pub fn ends_in_free_space(&self, p: &Point2, radius: u32) -> bool {
        self.cell_of(p)
            .is_some_and(|(i, j)| self.dynamic_at(i, j, radius, |c| self.cell_state(c)))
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

/// The world-frame direction `(sin, cos)` of every beam of every scan, computed once:
/// the grid's passes and the classification all read it (16 bytes per beam; the sine and
/// cosine were the filter's largest cost after the traversal).
fn directions(scans: &[Scan]) -> Vec<Vec<(f64, f64)>> {
    scans
        .par_iter()
        .map(|scan| {
            (0..scan.ranges_m.len())
                .map(|i| scan.beam_angle_in_world(i).sin_cos())
                .collect()
        })
        .collect()
}

/// The ray of beam `i` of `scan` (step 1) with direction `dir` (from [`directions`]),
/// `None` when the reading says nothing.
#[inline]
fn ray(scan: &Scan, i: usize, dir: (f64, f64), cfg: &GridConfig) -> Option<Ray> {
    let r = *scan.ranges_m.get(i)?;
    let p = &scan.world_from_sensor;
    ray_from([p.x_m, p.y_m], r, dir, cfg)
}

/// The ray of a reading `r` taken at `origin` in direction `dir` (see [`ray`]).
#[inline]
fn ray_from(origin: [f64; 2], r: f32, dir: (f64, f64), cfg: &GridConfig) -> Option<Ray> {
    let (s, c) = dir;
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

/// True when the reading `r` taken at `origin` in direction `dir` counts in a cell of
/// the box `bx` (its free segment crosses it or its hit lies in it): the beams a tile's
/// [`Window`] needs.
pub(crate) fn beam_meets(
    origin: [f64; 2],
    r: f32,
    dir: (f64, f64),
    cfg: &GridConfig,
    bx: &[f64; 4],
) -> bool {
    ray_from(origin, r, dir, cfg).is_some_and(|ray| clip_ray(ray, bx).is_some())
}

/// Where a tile's grid lies ([`filter_dynamic_on`]): on the cell lattice of the whole
/// map's grid, its rays cut to the tile's filter box. Every cell of the box is counted
/// as the whole map's grid counts it, and no beam is walked outside it, so a beam
/// crossing several tiles costs each only its stretch inside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Window {
    /// The whole map's grid origin ([`grid_origin`]).
    pub lattice: [f64; 2],
    /// The box `[x0, y0, x1, y1]` the rays are cut to, metres.
    pub clip: [f64; 4],
}

/// `r` cut to the box: the part of its free segment inside (walked from where it
/// enters), its hit when inside; `None` when nothing of it is inside.
fn clip_ray(r: Ray, bx: &[f64; 4]) -> Option<Ray> {
    let inside = |p: &[f64; 2]| p[0] >= bx[0] && p[0] <= bx[2] && p[1] >= bx[1] && p[1] <= bx[3];
    let hit = r.hit.filter(inside);
    let free = r.free_end.and_then(|e| {
        let (a, b) = (
            Point2::new(r.origin[0], r.origin[1]),
            Point2::new(e[0], e[1]),
        );
        let (t0, t1) = crate::geom::segment_in_box(a, b, bx)?;
        let at = |t: f64| [a.x + t * (b.x - a.x), a.y + t * (b.y - a.y)];
        let start = if t0 > 0.0 { at(t0) } else { r.origin };
        let end = if t1 < 1.0 { at(t1) } else { e };
        Some((start, end))
    });
    match (free, hit) {
        (Some((a, b)), hit) => Some(Ray {
            origin: a,
            free_end: Some(b),
            hit,
        }),
        (None, Some(p)) => Some(Ray {
            origin: p,
            free_end: None,
            hit: Some(p),
        }),
        (None, None) => None,
    }
}

/// [`ray`], cut to the window's box when there is one.
#[inline]
fn ray_in(
    scan: &Scan,
    i: usize,
    dir: (f64, f64),
    cfg: &GridConfig,
    window: Option<&Window>,
) -> Option<Ray> {
    let r = ray(scan, i, dir, cfg)?;
    match window {
        None => Some(r),
        Some(w) => clip_ray(r, &w.clip),
    }
}

/// Bounding box `[min_x, min_y, max_x, max_y]` of all rays (step 2); `None` when empty.
fn extent(
    scans: &[Scan],
    dirs: &[Vec<(f64, f64)>],
    cfg: &GridConfig,
    window: Option<&Window>,
) -> Option<[f64; 4]> {
    // min/max are exact and order-independent, so the parallel reduction is deterministic.
    let b = scans
        .par_iter()
        .zip(dirs)
        .map(|(scan, dirs)| scan_box(scan, dirs.iter().copied(), cfg, window))
        .reduce(|| NO_BOX, box_union);
    (b[0] <= b[2] && b[1] <= b[3]).then_some(b)
}

/// The box of no point: the identity of [`box_union`].
const NO_BOX: [f64; 4] = [
    f64::INFINITY,
    f64::INFINITY,
    f64::NEG_INFINITY,
    f64::NEG_INFINITY,
];

/// The smallest box holding both boxes `[min_x, min_y, max_x, max_y]`.
fn box_union(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    [
        a[0].min(b[0]),
        a[1].min(b[1]),
        a[2].max(b[2]),
        a[3].max(b[3]),
    ]
}

/// Bounding box of one scan's rays (origin, free segment end and hit of each), its
/// beams' directions in order; [`NO_BOX`] when it has none.
fn scan_box(
    scan: &Scan,
    dirs: impl Iterator<Item = (f64, f64)>,
    cfg: &GridConfig,
    window: Option<&Window>,
) -> [f64; 4] {
    let grow = |b: &mut [f64; 4], p: [f64; 2]| {
        b[0] = b[0].min(p[0]);
        b[1] = b[1].min(p[1]);
        b[2] = b[2].max(p[0]);
        b[3] = b[3].max(p[1]);
    };
    let mut b = NO_BOX;
    for (i, d) in dirs.enumerate() {
        if let Some(r) = ray_in(scan, i, d, cfg, window) {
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
}

/// The bounding box `[min_x, min_y, max_x, max_y]` of the rays of `scan` as the filter
/// counts them (sensor, free segment ends, hits); `None` when it has none. Every cell
/// the scan's beams count in lies in it.
pub fn ray_box(scan: &Scan, cfg: &GridConfig) -> Option<[f64; 4]> {
    let dirs = (0..scan.ranges_m.len()).map(|i| scan.beam_angle_in_world(i).sin_cos());
    let b = scan_box(scan, dirs, cfg, None);
    (b[0] <= b[2] && b[1] <= b[3]).then_some(b)
}

/// Builds the occupancy grid of `scans` (steps 1-5); also returns the number of count
/// grids used.
pub fn build_grid(scans: &[Scan], cfg: &GridConfig) -> Result<(OccupancyGrid, usize)> {
    build_grid_on(scans, &directions(scans), cfg, None, None)
}

/// The origin (lower-left corner of cell (0, 0)) the grid of `scans` has: half a cell
/// and the margin below the lowest ray end, so the lowest point lies at a cell centre,
/// away from boundaries, and rounding never moves it out of the grid. `None` for scans
/// without a ray. A tile's grid takes its map's origin as its lattice
/// (`filter_dynamic_on`), so both share their cells.
pub fn grid_origin(scans: &[Scan], cfg: &GridConfig) -> Option<[f64; 2]> {
    // Scan by scan, so the directions of a campus's beams are never all held at once.
    let b = scans
        .par_iter()
        .filter_map(|s| ray_box(s, cfg))
        .reduce_with(box_union)?;
    Some(origin_below(b, cfg, None))
}

/// The grid origin for the ray extent `b`: as [`grid_origin`] says, or with `lattice`
/// the lattice point (`lattice` plus whole cells) at least as far below.
fn origin_below(b: [f64; 4], cfg: &GridConfig, lattice: Option<[f64; 2]>) -> [f64; 2] {
    let res = cfg.resolution_m;
    let margin = f64::from(cfg.neighbourhood_cells) + 1.0;
    let own = [b[0] - (margin + 0.5) * res, b[1] - (margin + 0.5) * res];
    match lattice {
        None => own,
        Some(l) => [
            l[0] + ((own[0] - l[0]) / res).floor() * res,
            l[1] + ((own[1] - l[1]) / res).floor() * res,
        ],
    }
}

/// [`build_grid`] with the beams' directions at hand, in a tile's window when given,
/// with the misses counted densely (`Some(true)`), on the stored blocks (`Some(false)`)
/// or as step 3b chooses (`None`); the tests compare the two.
fn build_grid_on(
    scans: &[Scan],
    dirs: &[Vec<(f64, f64)>],
    cfg: &GridConfig,
    window: Option<&Window>,
    dense_misses: Option<bool>,
) -> Result<(OccupancyGrid, usize)> {
    cfg.validate()?;
    let res = cfg.resolution_m;
    let margin = f64::from(cfg.neighbourhood_cells) + 1.0;
    let b = extent(scans, dirs, cfg, window).unwrap_or([0.0; 4]);
    let origin_m = origin_below(b, cfg, window.map(|w| w.lattice));
    let w = ((b[2] - origin_m[0]) / res).floor() + 1.0 + margin;
    let h = ((b[3] - origin_m[1]) / res).floor() + 1.0 + margin;
    let cells_f = w * h;
    // The directory holds one u32 per 256 cells of the box; only the blocks beams touch
    // have storage. The box may be up to `BOX_CELLS_PER_CELL` times `max_cells`.
    let box_limit = cfg.max_cells.saturating_mul(BOX_CELLS_PER_CELL);
    if cells_f.is_nan() || cells_f > box_limit as f64 {
        return Err(Error::Limit {
            what: "occupancy grid box cells (extent of the log at grid.resolution_m; \
                   at most 16 x grid.max_cells)",
            got: if cells_f.is_finite() {
                cells_f as u64
            } else {
                u64::MAX
            },
            limit: box_limit,
            setting: "grid.max_cells",
        });
    }
    let (width, height) = (w as usize, h as usize);
    let index = CellIndex::from_parts(Point2::new(origin_m[0], origin_m[1]), res, width, height);
    let empty = || {
        BlockCounts::empty(width, height).ok_or(Error::Limit {
            what: "occupancy grid blocks (16 x 16 cells each) in the box of the log: \
                   coarser cells or tiles make fewer",
            got: (width as u64)
                .div_ceil(16)
                .saturating_mul((height as u64).div_ceil(16)),
            limit: blocks::MAX_DIRECTORY_BLOCKS as u64,
            setting: "grid.resolution_m",
        })
    };
    // Stored cells of one worker's grid (a subset of the summed grid's, so a worker over
    // the limit means the sum is over it too: the error does not depend on the threads).
    let over_limit = |c: &BlockCounts| -> Result<()> {
        if c.stored_cells() as u64 > cfg.max_cells {
            return Err(stored_limit(c.stored_cells() as u64, cfg.max_cells));
        }
        Ok(())
    };
    let beams: u64 = scans.iter().map(|s| s.ranges_m.len() as u64).sum();
    if beams >= u64::from(u32::MAX) {
        return Err(Error::Limit {
            what: "beams in one log (u32 cell counts)",
            got: beams,
            limit: u64::from(u32::MAX) - 1,
            setting: "(split the log)",
        });
    }

    // Epochs: equal runs of scans, fixed by the log alone (not by the thread count).
    let epochs = (cfg.epochs as usize).clamp(1, scans.len().max(1));
    let epoch_start = |e: usize| e * scans.len() / epochs;
    // Count grids: one per chunk of whole epochs.
    let n_chunks = rayon::current_num_threads().min(epochs).max(1);
    let chunk_epochs: Vec<std::ops::Range<usize>> = (0..n_chunks)
        .map(|c| c * epochs / n_chunks..(c + 1) * epochs / n_chunks)
        .collect();
    let to_grid = |p: [f64; 2]| index.grid_coords(p[0], p[1]);
    let hit_cell = |p: [f64; 2]| {
        let g = to_grid(p);
        (g[0] as usize, g[1] as usize)
    };

    crate::progress::start("beams traversed for hits", Some(beams));
    let epoch_beams = |range: std::ops::Range<usize>| -> u64 {
        scans[range].iter().map(|s| s.ranges_m.len() as u64).sum()
    };

    // Step 3a: hits, one grid per chunk, summed exactly.
    let parts: Vec<BlockCounts> = chunk_epochs
        .par_iter()
        .map(|es| {
            let mut hits = empty()?;
            for e in es.clone() {
                let range = epoch_start(e)..epoch_start(e + 1);
                for (scan, dirs) in scans[range.clone()].iter().zip(&dirs[range.clone()]) {
                    for (i, &d) in dirs.iter().enumerate() {
                        if let Some(p) = ray_in(scan, i, d, cfg, window).and_then(|r| r.hit) {
                            let (ci, cj) = hit_cell(p);
                            hits.add(ci, cj);
                        }
                    }
                }
                over_limit(&hits)?;
                crate::progress::advance(epoch_beams(range));
            }
            Ok(hits)
        })
        .collect::<Result<_>>()?;
    let hit_layout = union_of(parts.iter().map(|p| &p.layout))?;
    let hits = BlockCounts::sum(hit_layout, &parts);
    drop(parts);
    let hit_coords: Vec<(usize, usize)> = (BLOCK_CELLS..hits.counts.len())
        .filter(|&c| hits.counts[c] > 0)
        .map(|c| hits.layout.cell(c))
        .collect();

    // Step 3b: misses. Where the blocks hit cover much of the box (a building), the
    // box is counted densely, as a flat row-major grid (the fastest walk); where they
    // do not (a campus, a long corridor), only the blocks a free segment passes get
    // storage. Both count exactly the same cells; the choice follows the data alone.
    let hit_rank = HitRank::new(
        hits.counts.len(),
        hit_coords.iter().map(|&(i, j)| hits.layout.index(i, j)),
    );
    let box_cells = width * height;
    let dense = dense_misses.unwrap_or(
        box_cells <= DENSE_BOX_CELLS || box_cells <= DENSE_BOX_PER_HIT_CELL * hits.layout.len(),
    ) && (box_cells * n_chunks) as u64 <= cfg.max_cells;
    let judged = cfg.free_space == FreeSpace::Judged;
    crate::progress::start("beams traversed for misses", Some(beams));
    let pass = MissPass {
        keep_sunk: !judged,
        scans,
        dirs,
        cfg,
        window,
        chunk_epochs: &chunk_epochs,
        epoch_start: &epoch_start,
        hit_coords: &hit_coords,
        hits: &hits,
        hit_rank: &hit_rank,
        to_grid: &to_grid,
        epoch_beams: &epoch_beams,
    };
    let (layout, misses, per_epoch, cell_visits) = if dense {
        let (parts, per_epoch, visits) = pass.run(&DenseMisses { width, height })?;
        let misses = parts
            .into_iter()
            .map(|(m, _)| m)
            .reduce(|mut a, b| {
                a.par_iter_mut()
                    .zip(b.par_iter())
                    .for_each(|(x, y)| *x += y);
                a
            })
            .unwrap_or_else(|| vec![0; box_cells]);
        // Blocks with storage: those hit, and (everywhere) those passed.
        let mut marked = vec![false; hits.layout.directory_blocks()];
        if !judged {
            let bx = width.div_ceil(blocks::BLOCK);
            for (c, &m) in misses.iter().enumerate() {
                if m > 0 {
                    let (i, j) = (c % width, c / width);
                    marked[(j / blocks::BLOCK) * bx + i / blocks::BLOCK] = true;
                }
            }
        }
        let layout = blocks::layout_with(&hits.layout, &marked);
        if layout.len() as u64 > cfg.max_cells {
            return Err(stored_limit(layout.len() as u64, cfg.max_cells));
        }
        let mut stored = vec![0u32; layout.len()];
        for (c, &m) in misses.iter().enumerate() {
            if m > 0 {
                let (i, j) = (c % width, c / width);
                if layout.is_stored(i, j) {
                    stored[layout.index(i, j)] = m;
                }
            }
        }
        (layout, stored, per_epoch, visits)
    } else if judged {
        // Step 3c: only the blocks hit keep misses; the cells of a free segment outside
        // them go to the sink and are dropped.
        let layout = hits.layout.clone();
        let (parts, per_epoch, visits) = pass.run(&SparseMisses { layout: &layout })?;
        let misses = sum_parts(parts, layout.len());
        (layout, misses, per_epoch, visits)
    } else {
        // The blocks every free segment passes, walked at block scale (1/256 of the
        // cells), and those hit; slots in row-major block order.
        let marks: Vec<Vec<bool>> = chunk_epochs
            .par_iter()
            .map(|es| {
                let mut marks = vec![false; hits.layout.directory_blocks()];
                let range = epoch_start(es.start)..epoch_start(es.end);
                for (scan, dirs) in scans[range.clone()].iter().zip(&dirs[range]) {
                    for (i, &d) in dirs.iter().enumerate() {
                        if let Some(r) = ray_in(scan, i, d, cfg, window)
                            && let Some(e) = r.free_end
                        {
                            blocks::mark_ray(
                                &hits.layout,
                                &mut marks,
                                to_grid(r.origin),
                                to_grid(e),
                            );
                        }
                    }
                }
                marks
            })
            .collect();
        let mut marked = vec![false; hits.layout.directory_blocks()];
        for m in &marks {
            marked.iter_mut().zip(m).for_each(|(a, b)| *a |= b);
        }
        drop(marks);
        let layout = blocks::layout_with(&hits.layout, &marked);
        drop(marked);
        if layout.len() as u64 > cfg.max_cells {
            return Err(stored_limit(layout.len() as u64, cfg.max_cells));
        }
        let sparse = SparseMisses { layout: &layout };
        let (mut parts, per_epoch, visits) = pass.run(&sparse)?;
        let overflow: Vec<[[f64; 2]; 2]> = parts
            .iter_mut()
            .flat_map(|(_, o)| std::mem::take(o))
            .collect();
        let misses = sum_parts(parts, layout.len());
        if overflow.is_empty() {
            (layout, misses, per_epoch, visits)
        } else {
            // Cells the block walk missed (a segment through a block corner): give
            // their blocks storage, in the canonical order, and add them. Counts are
            // integers, so the order they are added in does not matter.
            let mut extra = empty()?;
            for &[a, b] in &overflow {
                blocks::count_unstored(&layout, &mut extra, a, b);
            }
            let wide = union_of([&layout, &extra.layout].into_iter())?;
            if wide.len() as u64 > cfg.max_cells {
                return Err(stored_limit(wide.len() as u64, cfg.max_cells));
            }
            let old = BlockCounts {
                layout,
                counts: misses,
            };
            let misses = BlockCounts::sum(wide.clone(), &[old, extra]);
            (wide, misses.counts, per_epoch, visits)
        }
    };
    // Hits in the final layout. Its slots follow the blocks in row-major order, as the
    // hit layout's do, so the hit cells keep their order (and their ranks).
    let (hits, slot_of) = if layout == hits.layout {
        (hits.counts, hit_rank)
    } else {
        drop(hit_rank);
        let hits = BlockCounts::sum(layout.clone(), std::slice::from_ref(&hits)).counts;
        let slot_of = HitRank::new(
            layout.len(),
            hit_coords.iter().map(|&(i, j)| layout.index(i, j)),
        );
        (hits, slot_of)
    };
    let hit_cells: Vec<usize> = hit_coords
        .iter()
        .map(|&(i, j)| layout.index(i, j))
        .collect();
    let slots = hit_cells.len();

    // Step 5: the evidence over time of every hit cell.
    let change: Vec<u8> = (0..slots)
        .into_par_iter()
        .map(|s| {
            let counts = |e: usize| per_epoch[e * slots + s];
            // The cell's hit ratio while it was there: over the epochs with hits.
            let (mut h_on, mut n_on) = (0u64, 0u64);
            for e in 0..epochs {
                let [h, m] = counts(e);
                if h > 0 {
                    h_on += u64::from(h);
                    n_on += u64::from(h) + u64::from(m);
                }
            }
            // An epoch without hits is a clear absence when a surface there at that
            // ratio would have been hit with probability >= 1 - absence_p. The ratio
            // counts one more observation than it had, so a cell hit once in one look
            // (ratio 1) does not make every later miss an absence.
            let log_miss = (-(h_on as f64 / (n_on + 1) as f64)).ln_1p();
            let absent = (0..epochs)
                .filter(|&e| {
                    let [h, m] = counts(e);
                    h == 0 && f64::from(m) * log_miss < cfg.absence_p.ln()
                })
                .count();
            if absent >= cfg.min_absent_epochs as usize {
                TRANSIENT
            } else {
                0
            }
        })
        .collect();

    // Steady low-ratio cells (glass): the hits of a cell and its 3x3 neighbours that are
    // not transient, pooled per epoch (one in ten beams on 5 cm cells is too few to judge
    // a cell alone), must fall in at least `min_hit_epochs` epochs with no epoch holding
    // more than `max_epoch_hit_share` of them; the cell's own ratio must reach
    // `persistent_ratio`.
    let change: Vec<u8> = (0..slots)
        .into_par_iter()
        .map_init(
            || vec![0u32; epochs],
            |pooled, s| {
                let c = hit_cells[s];
                let own_q_ok = f64::from(hits[c])
                    >= cfg.persistent_ratio * (f64::from(hits[c]) + f64::from(misses[c]));
                if change[s] & TRANSIENT != 0 || !own_q_ok {
                    return change[s];
                }
                let (i, j) = hit_coords[s];
                pooled.fill(0);
                for jj in j.saturating_sub(1)..=(j + 1).min(height - 1) {
                    for ii in i.saturating_sub(1)..=(i + 1).min(width - 1) {
                        let Some(n) = slot_of.rank(layout.index(ii, jj)) else {
                            continue;
                        };
                        if change[n] & TRANSIENT != 0 {
                            continue;
                        }
                        for (e, h) in pooled.iter_mut().enumerate() {
                            *h += per_epoch[e * slots + n][0];
                        }
                    }
                }
                let present = pooled.iter().filter(|h| **h > 0).count() as u32;
                let total: u32 = pooled.iter().sum();
                let h_max = pooled.iter().copied().max().unwrap_or(0);
                let steady = present >= cfg.min_hit_epochs
                    && f64::from(h_max) <= cfg.max_epoch_hit_share * f64::from(total);
                change[s] | if steady { PERSISTENT } else { 0 }
            },
        )
        .collect();

    Ok((
        OccupancyGrid {
            origin_m,
            resolution_m: res,
            width,
            height,
            layout,
            hits,
            misses,
            occupied_ratio: cfg.occupied_ratio,
            free_ratio: cfg.free_ratio,
            persistent_ratio: cfg.persistent_ratio,
            min_observations: cfg.min_observations,
            epochs,
            hit_cells,
            slot_of,
            change,
            free_space: cfg.free_space,
            cell_visits,
        },
        n_chunks,
    ))
}

/// A dense count grid (the box, row-major) is used for the misses when the box holds at
/// most this many cells per stored cell of the blocks hit (see step 3b)...
const DENSE_BOX_PER_HIT_CELL: usize = 4;
/// ... or at most this many cells (16 MB a count grid: a tile, a small building).
const DENSE_BOX_CELLS: usize = 4_000_000;

/// Where a pass counts the misses of its free segments: a flat dense grid or the
/// stored blocks.
trait MissGrid: Sync {
    /// A worker's empty counts, and the flat index of each hit cell in them.
    fn counts(&self, hit_coords: &[(usize, usize)]) -> (Vec<u32>, Vec<usize>);
    /// Counts the segment `a -> b` (cell units): the cells it visited, and false when
    /// some went to the sink (see [`blocks::count_ray`]).
    fn count(&self, counts: &mut [u32], a: [f64; 2], b: [f64; 2]) -> (u64, bool);
}

/// The box as one row-major grid.
struct DenseMisses {
    width: usize,
    height: usize,
}

impl MissGrid for DenseMisses {
    fn counts(&self, hit_coords: &[(usize, usize)]) -> (Vec<u32>, Vec<usize>) {
        let flat = hit_coords
            .iter()
            .map(|&(i, j)| j * self.width + i)
            .collect();
        (vec![0; self.width * self.height], flat)
    }
    #[inline]
    fn count(&self, counts: &mut [u32], a: [f64; 2], b: [f64; 2]) -> (u64, bool) {
        (raycast::count_cells(counts, self.width, a, b), true)
    }
}

/// The stored blocks, with one sink block more.
struct SparseMisses<'a> {
    layout: &'a BlockLayout,
}

impl MissGrid for SparseMisses<'_> {
    fn counts(&self, hit_coords: &[(usize, usize)]) -> (Vec<u32>, Vec<usize>) {
        let flat = hit_coords
            .iter()
            .map(|&(i, j)| self.layout.index(i, j))
            .collect();
        (vec![0; self.layout.len() + BLOCK_CELLS], flat)
    }
    #[inline]
    fn count(&self, counts: &mut [u32], a: [f64; 2], b: [f64; 2]) -> (u64, bool) {
        (
            walk_cells(a, b),
            blocks::count_ray(self.layout, counts, a, b),
        )
    }
}

/// The cell-wise sum of the workers' miss counts, the first `len` of each (the sink
/// block dropped). Integer sums: exact and order-free.
fn sum_parts(parts: MissParts, len: usize) -> Vec<u32> {
    let mut misses: Option<Vec<u32>> = None;
    for (mut m, _) in parts {
        m.truncate(len);
        misses = Some(match misses {
            None => m,
            Some(mut a) => {
                a.par_iter_mut()
                    .zip(m.par_iter())
                    .for_each(|(x, y)| *x += y);
                a
            }
        });
    }
    misses.unwrap_or_else(|| vec![0; len])
}

/// Cells the walk of the segment `a -> b` (cell units, non-negative: inside the grid)
/// visits: one per cell boundary crossed, plus the first ([`raycast::traverse`]).
/// Truncation is floor here (`f64::floor` is a library call on the baseline x86-64).
#[inline]
fn walk_cells(a: [f64; 2], b: [f64; 2]) -> u64 {
    let steps = |p: f64, q: f64| (q as u64).abs_diff(p as u64);
    steps(a[0], b[0]) + steps(a[1], b[1]) + 1
}

/// What the misses pass (step 3b) reads.
struct MissPass<'a> {
    /// Keep the segments that reached the sink (their cells are counted after).
    keep_sunk: bool,
    scans: &'a [Scan],
    dirs: &'a [Vec<(f64, f64)>],
    cfg: &'a GridConfig,
    window: Option<&'a Window>,
    chunk_epochs: &'a [std::ops::Range<usize>],
    epoch_start: &'a (dyn Fn(usize) -> usize + Sync),
    hit_coords: &'a [(usize, usize)],
    hits: &'a BlockCounts,
    /// Per flat index of the hit layout, the cell's rank among the hit cells.
    hit_rank: &'a HitRank,
    to_grid: &'a (dyn Fn([f64; 2]) -> [f64; 2] + Sync),
    epoch_beams: &'a (dyn Fn(std::ops::Range<usize>) -> u64 + Sync),
}

/// Per worker its miss counts and the segments that reached the sink.
type MissParts = Vec<(Vec<u32>, Vec<[[f64; 2]; 2]>)>;

impl MissPass<'_> {
    /// Counts the misses, one grid per chunk of epochs, and per epoch the hits and
    /// misses of every hit cell (differences of the chunk's running counts at the
    /// epoch's end), in epoch order.
    fn run<G: MissGrid>(&self, grid: &G) -> Result<(MissParts, Vec<[u32; 2]>, u64)> {
        let slots = self.hit_coords.len();
        // One array for all epochs; each chunk writes its own epochs' rows.
        let epochs = self.chunk_epochs.last().map_or(0, |es| es.end);
        let mut per_epoch = vec![[0u32; 2]; epochs * slots];
        let mut rows: Vec<&mut [[u32; 2]]> = Vec::with_capacity(self.chunk_epochs.len());
        let mut rest = per_epoch.as_mut_slice();
        for es in self.chunk_epochs {
            let (mine, more) = rest.split_at_mut(es.len() * slots);
            rows.push(mine);
            rest = more;
        }
        type Part = (Vec<u32>, Vec<[[f64; 2]; 2]>, u64);
        let parts: Vec<Part> = self
            .chunk_epochs
            .par_iter()
            .zip(rows)
            .map(|(es, per_epoch)| {
                let (mut misses, flat) = grid.counts(self.hit_coords);
                let mut sunk = Vec::new();
                let mut visits = 0u64;
                let mut seen = vec![0u32; slots];
                for (k, e) in es.clone().enumerate() {
                    let row = &mut per_epoch[k * slots..(k + 1) * slots];
                    let range = (self.epoch_start)(e)..(self.epoch_start)(e + 1);
                    let scans = self.scans[range.clone()].iter();
                    for (scan, dirs) in scans.zip(&self.dirs[range.clone()]) {
                        for (i, &d) in dirs.iter().enumerate() {
                            let Some(r) = ray_in(scan, i, d, self.cfg, self.window) else {
                                continue;
                            };
                            if let Some(e) = r.free_end {
                                let (a, b) = ((self.to_grid)(r.origin), (self.to_grid)(e));
                                let (n, complete) = grid.count(&mut misses, a, b);
                                visits += n;
                                if !complete && self.keep_sunk {
                                    sunk.push([a, b]);
                                }
                            }
                            if let Some(p) = r.hit {
                                let g = (self.to_grid)(p);
                                let c = self.hits.layout.index(g[0] as usize, g[1] as usize);
                                row[self.hit_rank.rank_of_hit(c)][0] += 1;
                            }
                        }
                    }
                    // Hit cells are stored, so the sink never holds one.
                    for (s, &c) in flat.iter().enumerate() {
                        row[s][1] = misses[c] - seen[s];
                        seen[s] = misses[c];
                    }
                    crate::progress::advance((self.epoch_beams)(range));
                }
                (misses, sunk, visits)
            })
            .collect();
        let visits = parts.iter().map(|p| p.2).sum();
        let out = parts.into_iter().map(|(m, o, _)| (m, o)).collect();
        Ok((out, per_epoch, visits))
    }
}

/// The rule of step 6 from a cell's own state and its neighbourhood's marks
/// ([`OccupancyGrid::near_marks`]): transient with no occupied cell near, or free
/// (neither transient nor persistent) with no occupied or persistent cell near.
#[inline]
fn dynamic_from(own: u8, near: u8) -> bool {
    if own & CELL_TRANSIENT != 0 {
        near & CELL_OCCUPIED == 0
    } else if own & (CELL_FREE | CELL_PERSISTENT) == CELL_FREE {
        near & (CELL_OCCUPIED | CELL_PERSISTENT) == 0
    } else {
        false
    }
}

/// [`OccupancyGrid::cell_state`] bit: occupied ([`OccupancyGrid::is_occupied`]).
pub const CELL_OCCUPIED: u8 = 1;
/// [`OccupancyGrid::cell_state`] bit: hit steadily ([`OccupancyGrid::is_persistent`]).
pub const CELL_PERSISTENT: u8 = 2;
/// [`OccupancyGrid::cell_state`] bit: free ([`OccupancyGrid::is_free`]).
pub const CELL_FREE: u8 = 4;
/// [`OccupancyGrid::cell_state`] bit: transient ([`OccupancyGrid::is_transient`]).
pub const CELL_TRANSIENT: u8 = 8;

/// Flag of a hit cell with at least `min_absent_epochs` clear absences.
const TRANSIENT: u8 = 1;
/// Flag of a hit cell, not transient, hit steadily over time (see `build_grid_with`).
const PERSISTENT: u8 = 2;

/// The box of the grid may hold this many times `grid.max_cells` cells: its block
/// directory costs 4 bytes per 256 of them.
const BOX_CELLS_PER_CELL: u64 = 16;

/// The canonical union of block layouts over one grid.
fn union_of<'a>(layouts: impl Iterator<Item = &'a BlockLayout>) -> Result<BlockLayout> {
    let layouts: Vec<&BlockLayout> = layouts.collect();
    BlockCounts::union(&layouts).ok_or(Error::Limit {
        what: "occupancy grid blocks (16 x 16 cells each) in the box of the log: coarser \
               cells or tiles make fewer",
        got: u64::MAX,
        limit: blocks::MAX_DIRECTORY_BLOCKS as u64,
        setting: "grid.resolution_m",
    })
}

/// The error for a grid whose stored cells exceed `grid.max_cells`.
fn stored_limit(got: u64, limit: u64) -> Error {
    Error::Limit {
        what: "occupancy grid cells stored (the 16 x 16-cell blocks beams touched)",
        got,
        limit,
        setting: "grid.max_cells",
    }
}

/// Removes beams that end in free space (Sack & Burgard s2.2): builds the occupancy grid over all
/// `scans` and drops every return whose end cell is free with no occupied cell around it.
/// Deterministic for any number of threads.
pub fn filter_dynamic(scans: &[Scan], cfg: &GridConfig) -> Result<Filtered> {
    let t0 = Instant::now();
    filter_dynamic_on(scans, &directions(scans), cfg, None, t0)
}

/// [`filter_dynamic`] in a tile's [`Window`] when given: a tile of the map
/// ([`crate::tiles`]) classifies its returns with the map's own cells, counted as the
/// whole map counts them within the window's box. Returns outside the box are not
/// judged (kept); the tile keeps only points well inside it. `dirs` are the beams' world-frame `(sin, cos)`, per scan and
/// beam, as `Scan::beam_angle_in_world(i).sin_cos()` gives them (the tile computed
/// them already); `t0` is when the stage started, for its time.
pub(crate) fn filter_dynamic_on(
    scans: &[Scan],
    dirs: &[Vec<(f64, f64)>],
    cfg: &GridConfig,
    window: Option<&Window>,
    t0: Instant,
) -> Result<Filtered> {
    let (grid, count_grids) = build_grid_on(scans, dirs, cfg, window, None)?;

    // Step 6: classify every return, scans in parallel, collected in order. Cell states
    // first, then which cells have an occupied or a persistent cell within the
    // neighbourhood (each such cell marks the cells around it), so the test of a return
    // reads two bytes.
    let state: Vec<u8> = (0..grid.hits.len())
        .into_par_iter()
        .map(|c| grid.cell_state(c))
        .collect();
    let near = grid.near_marks(&state, cfg.neighbourhood_cells);
    let is_dynamic = |p: &Point2| {
        grid.cell_of(p).is_some_and(|(i, j)| {
            let c = grid.index(i, j);
            dynamic_from(state[c], near[c])
        })
    };
    // Per scan and beam: dynamic or not. Then the kept and removed end points go
    // straight into the two maps (from the same directions, so they are the points
    // `Scan::endpoint_in_world` gives), with no per-scan point vectors copied into the
    // maps after (fresh memory: page faults).
    let hit_of = |scan: &Scan, i: usize, d: (f64, f64)| {
        ray(scan, i, d, cfg)
            .and_then(|r| r.hit)
            .map(|p| Point2::new(p[0], p[1]))
    };
    // Per scan: the flags, and how many end points it keeps and removes.
    let (dynamic, counts): (Vec<Vec<bool>>, Vec<[usize; 2]>) = scans
        .par_iter()
        .zip(dirs)
        .map(|(scan, dirs)| {
            let mut n = [0, 0];
            let mut flag = |(i, &d): (usize, &(f64, f64))| {
                hit_of(scan, i, d).is_some_and(|p| {
                    let dynamic = is_dynamic(&p);
                    n[usize::from(dynamic)] += 1;
                    dynamic
                })
            };
            let flags = dirs.iter().enumerate().map(&mut flag).collect();
            (flags, n)
        })
        .unzip();
    let point_map = |removed: bool| {
        let mut spans = Vec::with_capacity(scans.len());
        let mut start = 0;
        for (scan, n) in scans.iter().zip(&counts) {
            let n = n[usize::from(removed)];
            let origin = scan.world_from_sensor.origin();
            spans.push(crate::point_map::ScanSpan {
                start,
                end: start + n,
                origin,
            });
            start += n;
        }
        let mut points = vec![Point2::origin(); start];
        let mut parts = Vec::with_capacity(scans.len());
        let mut rest = points.as_mut_slice();
        for span in &spans {
            let (mine, more) = rest.split_at_mut(span.end - span.start);
            parts.push(mine);
            rest = more;
        }
        parts
            .into_par_iter()
            .zip(scans.par_iter().zip(dirs).zip(&dynamic))
            .for_each(|(out, ((scan, dirs), flags))| {
                let mut k = 0;
                for (i, &d) in dirs.iter().enumerate() {
                    if flags[i] == removed
                        && let Some(p) = hit_of(scan, i, d)
                    {
                        out[k] = p;
                        k += 1;
                    }
                }
            });
        PointMap {
            points,
            scans: spans,
        }
    };
    let map = point_map(false);
    let removed = point_map(true);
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
    let occupied_cells = state
        .par_iter()
        .filter(|s| **s & CELL_OCCUPIED != 0)
        .count() as u64;
    let free_cells = state.par_iter().filter(|s| **s & CELL_FREE != 0).count() as u64;
    let transient_cells = grid.change.iter().filter(|f| **f & TRANSIENT != 0).count() as u64;
    let persistent_cells = grid
        .hit_cells
        .par_iter()
        .filter(|&&c| grid.is_persistent(c) && !grid.is_occupied(c))
        .count() as u64;
    let cell_visits = grid.cell_visits;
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
        stored_cells: grid.stored_cells() as u64,
        grid_origin_m: grid.origin_m,
        occupied_cells,
        free_cells,
        epochs: grid.epochs,
        transient_cells,
        persistent_cells,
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
