//! A uniform grid over the points, for "all live points within `h` of this line" without
//! scanning every point.
//!
//! Point indices are stored cell by cell (a counting sort, CSR layout). A band query walks
//! the grid along the line's steeper axis: for each row (or column) it computes the
//! interval of cells the band `|signed distance| <= h` crosses inside that row, so it
//! visits only the cells the band touches, O(cells on the line + points in them).
//!
//! The cells' offsets are kept only for the blocks of [`B`] x [`B`] cells that hold a
//! point: a directory of 4 bytes a block says where a block's offsets are, or that it is
//! empty. So the grid costs its points plus `(B² + 1) × 4` bytes an occupied block, not
//! 4 bytes a cell of the box: on the Freiburg campus (4 M cells of 15 cm for 325 k point
//! groups) the offsets took 16 MB. The cells and the order a query visits them in are
//! those of a flat grid; only where their offsets are stored differs.

use crate::geom::{Line, Point2};

/// Cells per side of a block of the directory.
const B: usize = 8;

/// Offsets per stored block: one per cell and the block's end.
const BLOCK_LEN: usize = B * B + 1;

/// Directory entry of a block holding no point.
const EMPTY: u32 = u32::MAX;

/// Uniform grid over a point set.
pub(crate) struct PointGrid {
    origin: Point2,
    cell_m: f64,
    nx: usize,
    ny: usize,
    /// Blocks along x.
    nbx: usize,
    /// Per block `(iy / B) * nbx + ix / B`, the first of its [`BLOCK_LEN`] entries in
    /// `start`, or [`EMPTY`].
    dir: Vec<u32>,
    /// Per stored block, `start[base + k]..start[base + k + 1]` indexes `items` for its
    /// cell `k = (iy % B) * B + ix % B`.
    start: Vec<u32>,
    /// Point indices, cell by cell, ascending within a cell.
    items: Vec<u32>,
    /// The points' coordinates in the same order, so a query reads memory in sequence.
    coords: Vec<[f64; 2]>,
    /// Removed points, in the same order (read in sequence by a query, unlike a flag per
    /// point index).
    removed: Vec<bool>,
    /// The slot in `items` of each point index, `u32::MAX` for points not held.
    slot_of: Vec<u32>,
}

/// Largest number of grid cells; the cell grows beyond the configured size to stay below.
const MAX_CELLS: f64 = 4.0e6;

impl PointGrid {
    /// Builds the grid over `points` with cells of at least `cell_m` metres.
    #[cfg(test)]
    pub fn new(points: &[Point2], lo: Point2, hi: Point2, cell_m: f64) -> PointGrid {
        PointGrid::with_filter(points, lo, hi, cell_m, |_| true)
    }

    /// Builds the grid over the points `i` of `points` with `keep(i)`, cells of at least
    /// `cell_m` metres.
    pub fn with_filter(
        points: &[Point2],
        lo: Point2,
        hi: Point2,
        cell_m: f64,
        keep: impl Fn(usize) -> bool,
    ) -> PointGrid {
        let w = (hi.x - lo.x).max(0.0);
        let h = (hi.y - lo.y).max(0.0);
        let cell_m = cell_m.max(((w * h) / MAX_CELLS).sqrt()).max(1e-3);
        let nx = ((w / cell_m).floor() as usize + 1).max(1);
        let ny = ((h / cell_m).floor() as usize + 1).max(1);
        let nbx = nx.div_ceil(B);
        let mut grid = PointGrid {
            origin: lo,
            cell_m,
            nx,
            ny,
            nbx,
            dir: vec![EMPTY; nbx * ny.div_ceil(B)],
            start: Vec::new(),
            items: Vec::new(),
            coords: Vec::new(),
            removed: Vec::new(),
            slot_of: vec![u32::MAX; points.len()],
        };
        // Each kept point with its block and its cell within the block.
        let kept: Vec<(u32, u32, u32)> = (0..points.len())
            .filter(|&i| keep(i))
            .map(|i| {
                let (blk, k) = grid.block_of(&points[i]);
                (i as u32, blk as u32, k as u32)
            })
            .collect();
        // Stored blocks in directory order, then the counts of their cells.
        for &(_, blk, _) in &kept {
            grid.dir[blk as usize] = 0;
        }
        let mut stored = 0u32;
        for d in &mut grid.dir {
            if *d != EMPTY {
                *d = stored * BLOCK_LEN as u32;
                stored += 1;
            }
        }
        grid.start = vec![0; stored as usize * BLOCK_LEN];
        for &(_, blk, k) in &kept {
            grid.start[(grid.dir[blk as usize] + k + 1) as usize] += 1;
        }
        let mut first = 0u32;
        for block in grid.start.chunks_exact_mut(BLOCK_LEN) {
            block[0] = first;
            for k in 0..B * B {
                block[k + 1] += block[k];
            }
            first = block[B * B];
        }
        let mut fill = grid.start.clone();
        grid.items = vec![0; kept.len()];
        grid.coords = vec![[0.0; 2]; kept.len()];
        for &(i, blk, k) in &kept {
            let slot = &mut fill[(grid.dir[blk as usize] + k) as usize];
            grid.items[*slot as usize] = i;
            grid.slot_of[i as usize] = *slot;
            let p = &points[i as usize];
            grid.coords[*slot as usize] = [p.x, p.y];
            *slot += 1;
        }
        grid.removed = vec![false; kept.len()];
        grid
    }

    /// Drops the removed points, in place: a query then visits what it would in
    /// [`PointGrid::with_filter`]'s grid over the points held and not removed (same
    /// cells, same order within a cell), without building a second grid.
    pub fn compact(&mut self) {
        let PointGrid {
            start,
            items,
            coords,
            removed,
            slot_of,
            ..
        } = self;
        let mut out = 0usize;
        for block in start.chunks_exact_mut(BLOCK_LEN) {
            let mut s0 = block[0] as usize;
            block[0] = out as u32;
            for k in 0..B * B {
                let s1 = block[k + 1] as usize;
                for slot in s0..s1 {
                    let i = items[slot] as usize;
                    if removed[slot] {
                        slot_of[i] = u32::MAX;
                    } else {
                        items[out] = i as u32;
                        coords[out] = coords[slot];
                        slot_of[i] = out as u32;
                        out += 1;
                    }
                }
                block[k + 1] = out as u32;
                s0 = s1;
            }
        }
        items.truncate(out);
        coords.truncate(out);
        *removed = vec![false; out];
    }

    /// Points held, removed ones included.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Removes point `i` from later queries (no-op for a point not held).
    pub fn remove(&mut self, i: usize) {
        if let Some(&slot) = self.slot_of.get(i)
            && slot != u32::MAX
        {
            self.removed[slot as usize] = true;
        }
    }

    /// The cell `(ix, iy)` of `p` (clamped to the grid).
    fn cell_of(&self, p: &Point2) -> (usize, usize) {
        let ix = (((p.x - self.origin.x) / self.cell_m).floor().max(0.0) as usize).min(self.nx - 1);
        let iy = (((p.y - self.origin.y) / self.cell_m).floor().max(0.0) as usize).min(self.ny - 1);
        (ix, iy)
    }

    /// The block of `p` and its cell within the block.
    fn block_of(&self, p: &Point2) -> (usize, usize) {
        let (ix, iy) = self.cell_of(p);
        ((iy / B) * self.nbx + ix / B, (iy % B) * B + ix % B)
    }

    /// The slots `s0..s1` in `items` of cell `(ix, iy)`.
    #[inline]
    fn cell_range(&self, ix: usize, iy: usize) -> (usize, usize) {
        match self.dir[(iy / B) * self.nbx + ix / B] {
            EMPTY => (0, 0),
            base => {
                let c = base as usize + (iy % B) * B + ix % B;
                (self.start[c] as usize, self.start[c + 1] as usize)
            }
        }
    }

    /// Calls `f(index, [x, y])` for every point not removed in a cell the band of
    /// half-width `h` around `line` touches, restricted to the box `[lo, hi]` (world
    /// frame). The caller tests the exact distance; cells are visited in a fixed order.
    pub fn for_each_near_line(
        &self,
        line: &Line,
        h: f64,
        lo: Point2,
        hi: Point2,
        mut f: impl FnMut(usize, [f64; 2]),
    ) {
        let (c, s) = (line.alpha_rad.cos(), line.alpha_rad.sin());
        // Walk rows when the line is steep (|cos α| >= |sin α|: the normal is mostly
        // along x), columns otherwise. In a row y ∈ [y0, y1] the band is
        // x ∈ [(r - h - y s) / c, (r + h - y s) / c], linear in y.
        let steep = c.abs() >= s.abs();
        let (n_rows, n_cols) = if steep {
            (self.ny, self.nx)
        } else {
            (self.nx, self.ny)
        };
        // Coordinates of the walked axis (v) and the crossed axis (u).
        let (v_org, u_org) = if steep {
            (self.origin.y, self.origin.x)
        } else {
            (self.origin.x, self.origin.y)
        };
        let (v_lo, v_hi, u_lo, u_hi) = if steep {
            (lo.y, hi.y, lo.x, hi.x)
        } else {
            (lo.x, hi.x, lo.y, hi.y)
        };
        // u = (r ± h - v * b) / a with a the normal component along u.
        let (a, b) = if steep { (c, s) } else { (s, c) };
        let cell = self.cell_m;
        let row_from = ((v_lo - v_org) / cell).floor().max(0.0) as usize;
        let row_to = (((v_hi - v_org) / cell).floor().max(0.0) as usize).min(n_rows - 1);
        if v_hi < v_org || row_from >= n_rows {
            return;
        }
        for row in row_from..=row_to {
            let y0 = (v_org + row as f64 * cell).max(v_lo);
            let y1 = (v_org + (row + 1) as f64 * cell).min(v_hi);
            let us = [
                (line.r_m - h - y0 * b) / a,
                (line.r_m + h - y0 * b) / a,
                (line.r_m - h - y1 * b) / a,
                (line.r_m + h - y1 * b) / a,
            ];
            let umin = us.iter().copied().fold(f64::INFINITY, f64::min).max(u_lo);
            let umax = us
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max)
                .min(u_hi);
            if umin.partial_cmp(&umax).is_none_or(|o| o.is_gt()) {
                continue;
            }
            let c0 = ((umin - u_org) / cell).floor();
            let c1 = ((umax - u_org) / cell).floor();
            if c1 < 0.0 || c0 >= n_cols as f64 {
                continue;
            }
            let c0 = c0.max(0.0) as usize;
            let c1 = (c1 as usize).min(n_cols - 1);
            for col in c0..=c1 {
                let (s0, s1) = if steep {
                    self.cell_range(col, row)
                } else {
                    self.cell_range(row, col)
                };
                let cell_items = self.items[s0..s1].iter().zip(&self.coords[s0..s1]);
                for ((&i, &q), &gone) in cell_items.zip(&self.removed[s0..s1]) {
                    if !gone {
                        f(i as usize, q);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Splitmix64, for seeded test points.
    fn rng(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = *seed;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn band_query_finds_exactly_the_brute_force_set() {
        let mut seed = 7;
        let pts: Vec<Point2> = (0..5000)
            .map(|_| Point2::new(rng(&mut seed) * 20.0 - 5.0, rng(&mut seed) * 10.0 + 3.0))
            .collect();
        let lo = Point2::new(-5.0, 3.0);
        let hi = Point2::new(15.0, 13.0);
        let grid = PointGrid::new(&pts, lo, hi, 0.25);
        for k in 0..40 {
            let alpha = -3.1 + k as f64 * 0.157;
            let line = Line::new(rng(&mut seed) * 12.0, alpha);
            let h = 0.07;
            let mut got = Vec::new();
            grid.for_each_near_line(&line, h, lo, hi, |i, _| {
                if line.distance(&pts[i]) <= h {
                    got.push(i);
                }
            });
            got.sort_unstable();
            let want: Vec<usize> = (0..pts.len())
                .filter(|&i| line.distance(&pts[i]) <= h)
                .collect();
            assert_eq!(got, want, "line {line:?}");
        }
    }

    impl PointGrid {
        /// Per cell (row-major), the points held and not removed, in slot order.
        fn cells(&self) -> Vec<Vec<(u32, [f64; 2])>> {
            let mut out = Vec::new();
            for iy in 0..self.ny {
                for ix in 0..self.nx {
                    let (s0, s1) = self.cell_range(ix, iy);
                    out.push(
                        (s0..s1)
                            .filter(|&s| !self.removed[s])
                            .map(|s| (self.items[s], self.coords[s]))
                            .collect(),
                    );
                }
            }
            out
        }
    }

    #[test]
    fn compacting_gives_the_grid_of_the_points_left() {
        let mut seed = 11;
        let pts: Vec<Point2> = (0..3000)
            .map(|_| Point2::new(rng(&mut seed) * 8.0, rng(&mut seed) * 5.0))
            .collect();
        let (lo, hi) = (Point2::new(0.0, 0.0), Point2::new(8.0, 5.0));
        let mut grid = PointGrid::new(&pts, lo, hi, 0.3);
        let gone = |i: usize| i.is_multiple_of(3) || i % 7 == 2;
        for i in (0..pts.len()).filter(|&i| gone(i)) {
            grid.remove(i);
        }
        grid.compact();
        let want = PointGrid::with_filter(&pts, lo, hi, 0.3, |i| !gone(i));
        assert_eq!(grid.cells(), want.cells());
        assert_eq!(grid.slot_of, want.slot_of);
        assert!(grid.removed.iter().all(|&r| !r));
        // Every point is in its own cell, its slot pointing back at it.
        let cells = grid.cells();
        for iy in 0..grid.ny {
            for ix in 0..grid.nx {
                for &(i, q) in &cells[iy * grid.nx + ix] {
                    assert_eq!(grid.cell_of(&pts[i as usize]), (ix, iy));
                    assert_eq!(q, [pts[i as usize].x, pts[i as usize].y]);
                    assert_eq!(grid.items[grid.slot_of[i as usize] as usize], i);
                }
            }
        }
        // Only blocks holding a point store offsets: two of a 1000 x 500-cell box.
        let far = [(0.1, 0.1), (0.2, 0.15), (99.9, 49.9)].map(|(x, y)| Point2::new(x, y));
        let sparse = PointGrid::new(&far, lo, Point2::new(100.0, 50.0), 0.1);
        assert_eq!((sparse.nx, sparse.ny), (1001, 501));
        assert_eq!(sparse.start.len(), 2 * BLOCK_LEN);
        assert_eq!(sparse.cells().iter().map(Vec::len).sum::<usize>(), 3);
        assert_eq!(grid.len(), (0..pts.len()).filter(|&i| !gone(i)).count());
    }

    #[test]
    fn removed_points_are_skipped() {
        let pts: Vec<Point2> = (0..50).map(|i| Point2::new(i as f64 * 0.1, 1.0)).collect();
        let (lo, hi) = (Point2::new(0.0, 1.0), Point2::new(4.9, 1.0));
        let mut grid = PointGrid::new(&pts, lo, hi, 0.25);
        for i in (0..50).step_by(2) {
            grid.remove(i);
        }
        grid.remove(10_000); // not held: no-op
        let line = Line::new(1.0, std::f64::consts::FRAC_PI_2);
        let mut got = Vec::new();
        grid.for_each_near_line(&line, 0.05, lo, hi, |i, _| got.push(i));
        got.sort_unstable();
        assert_eq!(got, (1..50).step_by(2).collect::<Vec<_>>());
    }

    #[test]
    fn box_restriction_keeps_only_points_inside() {
        let pts: Vec<Point2> = (0..100).map(|i| Point2::new(i as f64 * 0.1, 1.0)).collect();
        let grid = PointGrid::new(&pts, Point2::new(0.0, 1.0), Point2::new(9.9, 1.0), 0.25);
        let line = Line::new(1.0, std::f64::consts::FRAC_PI_2);
        let mut got = Vec::new();
        grid.for_each_near_line(
            &line,
            0.05,
            Point2::new(2.0, 0.9),
            Point2::new(3.0, 1.1),
            |i, _| got.push(i),
        );
        // Whole cells are visited; every point of the box must be among them.
        for i in 20..=30 {
            assert!(got.contains(&i), "{i} missing from {got:?}");
        }
        assert!(got.len() < 30, "{got:?}");
    }
}
