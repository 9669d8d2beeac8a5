//! The output set of a built map: every file `build` writes, staged together through
//! [`crate::output::LinkedSet`] (a reader never sees a partial set), and the summary line.

use std::path::Path;

use crate::config::Config;
use crate::error::{Error, Result};
use crate::output::{encode_png, json_bytes};

use super::build::OutputArgs;

/// The suffixes of the files `build` writes only on request (`<stem>.<suffix>`).
pub const OPTIONAL_OUTPUTS: [&str; 10] = [
    "png",
    "svg",
    "dxf",
    "geojson",
    "mcap",
    "map.pgm",
    "map.yaml",
    "grid.png",
    "filter.png",
    "poses.tum",
];

/// The `build` arguments that write a plan's outputs into `out_dir`.
pub(super) fn outputs_args(o: crate::cluster::Outputs, out_dir: &Path, quiet: bool) -> OutputArgs {
    OutputArgs {
        out_dir: out_dir.to_path_buf(),
        png: o.png,
        svg: o.svg,
        svg_points: o.svg_points,
        geo_origin: o.geo_origin.map(|[lat_deg, lon_deg, heading_deg]| {
            crate::export::geo::GeoOrigin {
                lat_deg,
                lon_deg,
                heading_deg,
            }
        }),
        dxf: o.dxf,
        geojson: o.geojson,
        mcap: o.mcap,
        ros_map: o.ros_map,
        grid_png: o.grid_png,
        filter_png: o.filter_png,
        quiet,
        ..OutputArgs::default()
    }
}

/// Writes the output set of a built map (`out`, of `input`) into `args.out_dir` and
/// prints the summary line; returns the report.
pub(super) fn write_outputs(
    args: &OutputArgs,
    cfg: &Config,
    input: &Path,
    mut out: crate::pipeline::Output,
) -> Result<crate::pipeline::Report> {
    for w in &out.report.input.warnings {
        eprintln!("linemap: warning: {}: {w}", input.display());
    }

    // The whole set is staged into a fresh folder, then one name is switched to it
    // (`crate::output::linked`): a reader never sees a partial set, even after a kill.
    let mut set = crate::output::LinkedSet::new(&args.out_dir)?;
    let stem = format!(
        "{}.{}",
        crate::pipeline::output_stem(input),
        cfg.extract.method
    );
    if args.png {
        let t = std::time::Instant::now();
        let img = out.render(&cfg.render).map_err(|e| e.in_file(input))?;
        set.stage(&format!("{stem}.png"), &encode_png(&img)?)?;
        out.report.timings_secs.render = t.elapsed().as_secs_f64();
        out.report.timings_secs.total += out.report.timings_secs.render;
    }
    stage_exports(&mut set, args, cfg, input, &out, &stem)?;
    stage_grids(&mut set, args, input, &out, &stem, &cfg.render)?;
    if let Some(poses) = &out.registered {
        set.stage(
            &format!("{stem}.poses.tum"),
            crate::register::to_tum(poses).as_bytes(),
        )?;
    }
    set.stage(&format!("{stem}.report.json"), &json_bytes(&out.report)?)?;
    set.stage(&format!("{stem}.lines.json"), &json_bytes(&out.line_map())?)?;
    // The optional files an earlier build of this stem may have left: they go, so no
    // old picture or export stays beside the new map.
    for suffix in OPTIONAL_OUTPUTS {
        set.supersede(&format!("{stem}.{suffix}"));
    }
    let stale = set.stale_removed();
    let written = set.commit()?;
    if !args.quiet {
        say!(
            "{}",
            summary_line(args, cfg, input, &out.report, &stem, written.len(), stale)
        );
    }
    Ok(out.report)
}

/// Stages the vector exports asked for: SVG, DXF, GeoJSON and the MCAP scene.
fn stage_exports(
    set: &mut crate::output::LinkedSet,
    args: &OutputArgs,
    cfg: &Config,
    input: &Path,
    out: &crate::pipeline::Output,
    stem: &str,
) -> Result<()> {
    let frame = out.report.input.frame.clone();
    if args.svg || args.svg_points {
        let points: &[crate::geom::Point2] = if args.svg_points {
            &out.map.points
        } else {
            &[]
        };
        let svg = crate::export::to_svg(&out.segments, points, &frame);
        set.stage(&format!("{stem}.svg"), svg.as_bytes())?;
    }
    if args.dxf {
        let dxf = crate::export::to_dxf(&out.segments, &frame);
        set.stage(&format!("{stem}.dxf"), dxf.as_bytes())?;
    }
    if args.geojson || args.geo_origin.is_some() {
        let g = crate::export::robotics::to_geojson(
            &out.segments,
            &frame,
            cfg.extract.method.name(),
            args.geo_origin.as_ref(),
        );
        set.stage(&format!("{stem}.geojson"), &json_bytes(&g)?)?;
    }
    if args.mcap {
        let r = &out.report;
        let metadata = [
            ("method", cfg.extract.method.name().to_string()),
            ("segments", out.segments.len().to_string()),
            ("error_mean_m", format!("{:.5}", r.error.mean_m)),
            ("input", input.display().to_string()),
        ];
        // At the last scan, to the microsecond and not past it (f64 seconds hold
        // today's stamps to about 0.2 microseconds).
        let stamp_ns = r
            .input
            .stamps_s
            .map_or(0, |[_, last]| ((last * 1e6).floor().max(0.0) as u64) * 1000);
        let bytes = crate::export::robotics::to_mcap(
            &out.segments,
            &out.map.points,
            &frame,
            stamp_ns,
            &metadata,
        )?;
        set.stage(&format!("{stem}.mcap"), &bytes)?;
    }
    Ok(())
}

/// Stages the pictures and exports of the filter's occupancy grid (ROS map, grid and
/// filter PNGs), which a map built in tiles does not have.
fn stage_grids(
    set: &mut crate::output::LinkedSet,
    args: &OutputArgs,
    input: &Path,
    out: &crate::pipeline::Output,
    stem: &str,
    render: &crate::render::RenderConfig,
) -> Result<()> {
    let frame = &out.report.input.frame;
    if out.report.tiles.is_some() && (args.ros_map || args.grid_png || args.filter_png) {
        return Err(Error::Unsupported {
            reason: "--ros-map, --grid-png and --filter-png need the whole map's occupancy \
                     grid, and a map built in tiles has one grid per tile: build without \
                     --tile-size (and below tiles.auto_above_returns) for them"
                .into(),
            path: input.to_path_buf(),
        });
    }
    if args.ros_map {
        let Some(grid) = out.grid.as_ref() else {
            return Err(Error::Unsupported {
                reason: "--ros-map needs the filter's occupancy grid: a log with scans, \
                         without --no-filter"
                    .into(),
                path: input.to_path_buf(),
            });
        };
        let pgm_name = format!("{stem}.map.pgm");
        let (yaml, pgm) = crate::export::robotics::to_ros_map(grid, &pgm_name, frame);
        set.stage(&pgm_name, &pgm)?;
        set.stage(&format!("{stem}.map.yaml"), yaml.as_bytes())?;
    }
    if let Some(grid) = out
        .grid
        .as_ref()
        .filter(|_| args.grid_png || args.filter_png)
    {
        if args.grid_png {
            let png = encode_png(&crate::render::grid::grid_png(grid, render))?;
            set.stage(&format!("{stem}.grid.png"), &png)?;
        }
        if let (true, Some(removed)) = (args.filter_png, out.removed.as_ref()) {
            let png = encode_png(&crate::render::grid::filter_png(
                &out.map, removed, grid, render,
            ))?;
            set.stage(&format!("{stem}.filter.png"), &png)?;
        }
    }
    Ok(())
}

/// The one line `build` prints per map: points, dynamic share, segments, error, time
/// and the files written.
fn summary_line(
    args: &OutputArgs,
    cfg: &Config,
    input: &Path,
    r: &crate::pipeline::Report,
    stem: &str,
    written: usize,
    stale: usize,
) -> String {
    let dynamic = match (&r.filter, &r.tiles) {
        (Some(f), _) => format!(" ({:.2} % of returns dynamic)", f.dynamic_fraction * 100.0),
        (None, Some(t)) if cfg.grid.enabled => format!(
            " ({:.2} % of returns dynamic; {} tiles of {} m)",
            t.dynamic_fraction * 100.0,
            t.tiles,
            t.size_m
        ),
        _ => String::new(),
    };
    let stale = if stale > 0 {
        format!("; removed {stale} stale temporary files of earlier runs")
    } else {
        String::new()
    };
    format!(
        "{}: {} points{dynamic}, {} segments ({:.1} m), {}, {:.3} s; wrote {} files {}{stale}",
        input.display(),
        r.points,
        r.segments.count,
        // An empty sum of floats is -0.0.
        r.segments.total_length_m + 0.0,
        error_summary(&r.error),
        r.timings_secs.total,
        written,
        args.out_dir.join(format!("{stem}.*")).display(),
    )
}

/// The per-point error for the summary line: mean and p95 of the points within
/// `max_distance_m` of a segment, and what share they are when not all.
fn error_summary(e: &crate::report::ErrorStats) -> String {
    if e.points_within == 0 {
        return format!("no point within {} m of a segment", e.max_distance_m);
    }
    let share = if e.points_within < e.points {
        format!(
            " of the {} of points within {} m",
            crate::report::percent(e.fraction_within),
            e.max_distance_m
        )
    } else {
        String::new()
    };
    format!(
        "error {:.2} cm mean / {:.2} cm p95{share}",
        e.mean_m * 100.0,
        e.p95_m * 100.0
    )
}
