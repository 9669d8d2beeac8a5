//! The occupancy grid's and the filter's pictures (`build --grid-png`, `--filter-png`)
//! with a strip below: a scale bar (one pixel is one cell) and a key of the colours,
//! with the filter's counts. The cells are drawn by [`crate::grid::render_grid`] and
//! [`crate::grid::render_filter`].

use image::RgbImage;

use super::legend::{Row, draw_legend, legend_box, legend_height};
use super::{Frame, RenderConfig, SCALE_STRIP_PX, draw_scale_bar, scale_bar_length};
use crate::grid::{self, OccupancyGrid};
use crate::point_map::PointMap;

/// The grid's picture with its scale bar and key (text at `cfg.text_px`).
pub fn grid_png(g: &OccupancyGrid, cfg: &RenderConfig) -> RgbImage {
    let rows = vec![
        Row::Swatch([255; 3], "free: beams passed, none ended".into()),
        Row::Swatch(
            [0; 3],
            format!(
                "occupied: hit ratio at least {}",
                crate::report::percent(g.occupied_ratio)
            ),
        ),
        Row::Swatch([128; 3], "grey: hit ratio between".into()),
        Row::Swatch(grid::render::UNKNOWN.0, "unknown: no beam".into()),
    ];
    with_key(grid::render_grid(g), g.resolution_m, rows, cfg)
}

/// The filter's picture (kept points and removed ones) with its scale bar and key.
pub fn filter_png(
    kept: &PointMap,
    removed: &PointMap,
    g: &OccupancyGrid,
    cfg: &RenderConfig,
) -> RgbImage {
    let rows = vec![
        Row::Swatch(
            grid::render::KEPT.0,
            format!("kept: {} points", kept.points.len()),
        ),
        Row::Swatch(
            grid::render::REMOVED.0,
            format!("removed as dynamic: {} points", removed.points.len()),
        ),
    ];
    with_key(
        grid::render_filter(kept, removed, g),
        g.resolution_m,
        rows,
        cfg,
    )
}

/// Rows the key strip of the grid and filter pictures has room for (the grid's four and
/// the scale bar's), so both pictures of one grid have one size.
const KEY_ROWS: usize = 5;
/// The key box's least width, in units of the text size: room for the longest row.
const KEY_WIDTH_PX_PER_TEXT_PX: f64 = 30.0;

/// `cells` (one pixel a cell of `resolution_m`) above a strip with the scale bar and a
/// key box of `rows` and the bar's length; widened with white when the key needs room.
/// The size depends only on the cells and `cfg.text_px`.
fn with_key(
    cells: RgbImage,
    resolution_m: f64,
    mut rows: Vec<Row>,
    cfg: &RenderConfig,
) -> RgbImage {
    let px = cfg.text_px;
    let key_w = (KEY_WIDTH_PX_PER_TEXT_PX * px).ceil() as u32;
    let strip = SCALE_STRIP_PX
        .max(px.ceil() as u32 + 10)
        .max(legend_height(KEY_ROWS, px).ceil() as u32 + 8);
    let width = cells.width().max(key_w + (8.0 * px) as u32);
    let height = cells.height() + strip;
    let mut img = RgbImage::from_pixel(width, height, image::Rgb([255; 3]));
    image::imageops::replace(&mut img, &cells, 0, 0);
    let frame = Frame {
        x0_m: 0.0,
        y1_m: 0.0,
        metres_per_pixel: resolution_m,
        margin_px: 4.0,
        width,
        height,
    };
    // The bar takes at most the room left of the key, and a fifth of the width.
    let room_m = f64::from(width.saturating_sub(key_w)) * resolution_m / 2.0;
    let bar_m = scale_bar_length(room_m.min(f64::from(width) * resolution_m / 5.0));
    draw_scale_bar(&mut img, &frame, bar_m, px);
    rows.push(Row::Text(format!(
        "scale bar: {}",
        super::length_label(bar_m)
    )));
    let rect = legend_box(width, height, &rows, px);
    draw_legend(&mut img, rect, &rows, px);
    img
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{GridConfig, filter_dynamic};
    use crate::scan::{Pose2, Scan};

    /// Five scans from the origin of a wall 3 m ahead.
    fn filtered() -> crate::grid::Filtered {
        let scans: Vec<Scan> = (0..5)
            .map(|k| Scan {
                stamp_s: f64::from(k),
                world_from_sensor: Pose2 {
                    x_m: 0.0,
                    y_m: 0.0,
                    theta_rad: 0.0,
                },
                angle_min_rad: -0.5,
                angle_increment_rad: 0.01,
                ranges_m: vec![3.0; 100],
            })
            .collect();
        filter_dynamic(&scans, &GridConfig::default()).unwrap()
    }

    #[test]
    fn the_filter_and_grid_pictures_have_a_key_and_a_scale_bar() {
        let f = filtered();
        let cfg = RenderConfig::default();
        let removed = PointMap {
            points: f.map.points[..10].to_vec(),
            scans: vec![],
        };
        // One grid, one picture size.
        assert_eq!(
            grid_png(&f.grid, &cfg).dimensions(),
            filter_png(&f.map, &removed, &f.grid, &cfg).dimensions()
        );
        for (img, cells, colours) in [
            (
                filter_png(&f.map, &removed, &f.grid, &cfg),
                grid::render_filter(&f.map, &removed, &f.grid),
                vec![grid::render::REMOVED.0, grid::render::KEPT.0],
            ),
            (
                grid_png(&f.grid, &cfg),
                grid::render_grid(&f.grid),
                vec![grid::render::UNKNOWN.0, [0; 3]],
            ),
        ] {
            assert!(img.height() > cells.height() + 2 * cfg.text_px as u32);
            // The cells are unchanged above the strip.
            for (i, j, p) in cells.enumerate_pixels() {
                assert_eq!(img.get_pixel(i, j), p);
            }
            // The strip holds the key's swatches, its text and the scale bar.
            let strip: Vec<[u8; 3]> = (cells.height()..img.height())
                .flat_map(|j| (0..img.width()).map(move |i| (i, j)))
                .map(|(i, j)| img.get_pixel(i, j).0)
                .collect();
            for c in colours {
                assert!(strip.contains(&c), "no swatch of {c:?}");
            }
            let dark = strip.iter().filter(|p| p.iter().all(|&v| v < 50)).count();
            assert!(dark > 100, "{dark} dark pixels in the strip");
        }
    }
}
