//! The bounds and indexing of a uniform grid of square cells, shared by the crate's
//! three grids: the occupancy grid of the dynamic-beam filter ([`crate::grid`]), EM's
//! component look-up grid ([`crate::extract::em`]) and the segment grid of the per-point
//! error and of merging (`SegmentGrid` in [`crate::segment_index`]).
//!
//! A [`CellIndex`] is an origin (the lower-left corner of cell `(0, 0)`), a cell side
//! and a number of columns and rows; cells are stored row-major (`j * nx + i`). It
//! answers which cell holds a point ([`CellIndex::cell_of`], `None` outside;
//! [`CellIndex::clamped_cell_of`], the nearest border cell outside) and where a cell's
//! centre lies. [`CellIndex::new`] sizes a grid over a box with a cap on the number of
//! cells (the cell side doubles until the grid fits); the occupancy grid, whose extent
//! rule is its own and which refuses rather than coarsens, uses [`CellIndex::from_parts`].

use crate::geom::Point2;

/// Bounds and indexing of a uniform grid: origin, cell side, columns and rows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellIndex {
    /// World position of the lower-left corner of cell `(0, 0)`, metres.
    pub origin: Point2,
    /// Cell side, metres.
    pub cell_m: f64,
    /// Columns (at least 1).
    pub nx: usize,
    /// Rows (at least 1).
    pub ny: usize,
}

impl CellIndex {
    /// A grid over the box `lo`-`hi` with its origin at `lo`: cells of `cell_m`,
    /// doubled until the grid has at most `max_cells` cells. A box with a non-finite
    /// side gets one cell rather than an endless doubling.
    pub fn new(lo: Point2, hi: Point2, cell_m: f64, max_cells: f64) -> CellIndex {
        let (w, h) = (hi.x - lo.x, hi.y - lo.y);
        if !(w.is_finite() && h.is_finite() && cell_m.is_finite() && cell_m > 0.0) {
            return CellIndex::from_parts(lo, cell_m, 1, 1);
        }
        let mut cell = cell_m;
        while (w / cell).ceil() * (h / cell).ceil() > max_cells {
            cell *= 2.0;
        }
        let count = |span: f64| ((span / cell).ceil() as usize).max(1);
        CellIndex::from_parts(lo, cell, count(w), count(h))
    }

    /// A grid of `nx` x `ny` cells of `cell_m` with its origin at `origin` (counts of
    /// 0 are taken as 1).
    pub fn from_parts(origin: Point2, cell_m: f64, nx: usize, ny: usize) -> CellIndex {
        CellIndex {
            origin,
            cell_m,
            nx: nx.max(1),
            ny: ny.max(1),
        }
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.nx * self.ny
    }

    /// Always false: a grid has at least one cell.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Continuous grid coordinates `[column, row]` of world point `(x, y)`: cell
    /// `(i, j)` covers `[i, i + 1) x [j, j + 1)`.
    #[inline]
    pub fn grid_coords(&self, x: f64, y: f64) -> [f64; 2] {
        [
            (x - self.origin.x) / self.cell_m,
            (y - self.origin.y) / self.cell_m,
        ]
    }

    /// The cell `(column, row)` holding `p`, `None` outside the grid (or for a
    /// non-finite point).
    #[inline]
    pub fn cell_of(&self, p: &Point2) -> Option<(usize, usize)> {
        let g = self.grid_coords(p.x, p.y);
        if !(g[0] >= 0.0 && g[1] >= 0.0) {
            return None;
        }
        let (i, j) = (g[0] as usize, g[1] as usize);
        (i < self.nx && j < self.ny).then_some((i, j))
    }

    /// The cell holding `p`, or the nearest border cell when `p` lies outside (a
    /// non-finite coordinate gives column or row 0).
    #[inline]
    pub fn clamped_cell_of(&self, p: &Point2) -> (usize, usize) {
        let g = self.grid_coords(p.x, p.y);
        let clamp = |v: f64, n: usize| (v.floor().max(0.0) as usize).min(n - 1);
        (clamp(g[0], self.nx), clamp(g[1], self.ny))
    }

    /// Flat (row-major) index of cell `(i, j)`.
    #[inline]
    pub fn index(&self, i: usize, j: usize) -> usize {
        j * self.nx + i
    }

    /// World position of the centre of cell `(i, j)`.
    #[inline]
    pub fn centre(&self, i: usize, j: usize) -> Point2 {
        Point2::new(
            self.origin.x + (i as f64 + 0.5) * self.cell_m,
            self.origin.y + (j as f64 + 0.5) * self.cell_m,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_cover_the_box_and_points_find_theirs() {
        let g = CellIndex::new(Point2::new(-1.0, 2.0), Point2::new(3.0, 3.0), 0.5, 1e6);
        assert_eq!((g.nx, g.ny, g.cell_m), (8, 2, 0.5));
        assert_eq!(g.cell_of(&Point2::new(-1.0, 2.0)), Some((0, 0)));
        assert_eq!(g.cell_of(&Point2::new(0.74, 2.6)), Some((3, 1)));
        assert_eq!(g.cell_of(&Point2::new(3.0, 2.0)), None);
        assert_eq!(g.cell_of(&Point2::new(-1.1, 2.0)), None);
        assert_eq!(g.cell_of(&Point2::new(f64::NAN, 2.0)), None);
        assert_eq!(g.clamped_cell_of(&Point2::new(3.0, 9.0)), (7, 1));
        assert_eq!(g.clamped_cell_of(&Point2::new(-5.0, f64::NAN)), (0, 0));
        assert_eq!(g.index(3, 1), 11);
        assert_eq!(g.centre(3, 1), Point2::new(0.75, 2.75));
    }

    #[test]
    fn the_cell_doubles_under_the_cap() {
        let g = CellIndex::new(Point2::origin(), Point2::new(100.0, 100.0), 0.1, 10_000.0);
        assert_eq!((g.nx, g.ny, g.cell_m), (63, 63, 1.6));
        assert!(g.len() <= 10_000);
        let far = CellIndex::new(Point2::origin(), Point2::new(f64::INFINITY, 1.0), 0.1, 1e6);
        assert_eq!((far.nx, far.ny), (1, 1));
        let huge = CellIndex::new(Point2::origin(), Point2::new(1e300, 1e300), 0.1, 4e6);
        assert!(huge.len() <= 4_000_000 && huge.cell_m.is_finite());
    }
}
