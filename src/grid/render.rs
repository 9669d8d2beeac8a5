//! Pictures of the occupancy grid and of what the filter removed, one pixel per cell,
//! north up (image row 0 is the grid's top row). `crate::render::grid` adds their
//! scale bar and key.

use image::{Rgb, RgbImage};

use super::OccupancyGrid;
use crate::geom::Point2;
use crate::point_map::PointMap;

/// Grey of cells no beam touched.
pub const UNKNOWN: Rgb<u8> = Rgb([200, 200, 215]);
/// Kept points.
pub const KEPT: Rgb<u8> = Rgb([70, 70, 70]);
/// Removed (dynamic) points.
pub const REMOVED: Rgb<u8> = Rgb([230, 20, 20]);

/// Renders the grid in grey levels: white = never hit, black = occupied (hit ratio at or
/// above `occupied_ratio`), grey in between; light blue-grey = unknown.
pub fn render_grid(grid: &OccupancyGrid) -> RgbImage {
    let mut img = RgbImage::new(grid.width as u32, grid.height as u32);
    for j in 0..grid.height {
        for i in 0..grid.width {
            let idx = grid.index(i, j);
            let px = if grid.is_unknown(idx) {
                UNKNOWN
            } else {
                // Darkness grows with the hit ratio; occupied cells are black.
                let q = grid.hit_ratio(idx).unwrap_or(0.0);
                let p = (q / grid.occupied_ratio).min(1.0);
                let v = (255.0 * (1.0 - p)).round() as u8;
                Rgb([v, v, v])
            };
            img.put_pixel(i as u32, (grid.height - 1 - j) as u32, px);
        }
    }
    img
}

/// Renders kept points dark grey and removed points red on white, in the grid's frame
/// (one pixel per cell). Points outside the grid are skipped.
pub fn render_filter(kept: &PointMap, removed: &PointMap, grid: &OccupancyGrid) -> RgbImage {
    let mut img = RgbImage::from_pixel(grid.width as u32, grid.height as u32, Rgb([255; 3]));
    let mut draw = |points: &[Point2], colour: Rgb<u8>| {
        for p in points {
            if let Some((i, j)) = grid.cell_of(p) {
                img.put_pixel(i as u32, (grid.height - 1 - j) as u32, colour);
            }
        }
    };
    draw(&kept.points, KEPT);
    draw(&removed.points, REMOVED);
    img
}
