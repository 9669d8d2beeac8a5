//! `linemap plan`: the batch `build` would run, as a plan of tasks for a job array.

use crate::error::{Error, Result};

use super::batch::{distinct_stems, expand_inputs};
use super::build::{BuildArgs, build_config};

/// `linemap plan`: the batch `build` would run, as a plan of one task per log.
pub(super) fn plan(args: BuildArgs) -> Result<()> {
    let cfg = build_config(&args)?;
    if args.inputs.is_empty() {
        return Err(Error::Config(
            "plan needs at least one INPUT (logs, or folders of logs)".into(),
        ));
    }
    let inputs = expand_inputs(&args.inputs)?;
    distinct_stems(&inputs, &args.outputs.out_dir)?;
    let outputs = crate::cluster::Outputs {
        png: args.outputs.png,
        svg: args.outputs.svg,
        svg_points: args.outputs.svg_points,
        geo_origin: args
            .outputs
            .geo_origin
            .map(|o| [o.lat_deg, o.lon_deg, o.heading_deg]),
        dxf: args.outputs.dxf,
        geojson: args.outputs.geojson,
        mcap: args.outputs.mcap,
        ros_map: args.outputs.ros_map,
        grid_png: args.outputs.grid_png,
        filter_png: args.outputs.filter_png,
    };
    // One log with a tile size (given, or automatic for a log that large): its tiles.
    let tiled = match inputs.as_slice() {
        [one] if cfg.register.method.is_none() => {
            let (input, stats) = crate::io::load(one, &cfg.io)?;
            match (input, cfg.tiles.size_for(stats.valid_points)) {
                (crate::io::Input::Scans(scans), Some(size)) => {
                    Some((crate::tiles::plan_tiles(&scans, size, &cfg)?, size))
                }
                _ => None,
            }
        }
        _ if cfg.tiles.size_m.is_some() => {
            return Err(Error::Config(
                "--tile-size plans the tiles of one log: give one INPUT (a batch of logs is \
                 planned one task per log, each built whole)"
                    .into(),
            ));
        }
        _ => None,
    };
    let plan = match tiled {
        Some((tiles, size)) => {
            crate::cluster::Plan::new_tiled(&inputs[0], cfg, outputs, size, &tiles)?
        }
        None => crate::cluster::Plan::new(&inputs, cfg, outputs)?,
    };
    let path = plan.write(&args.outputs.out_dir)?;
    if !args.outputs.quiet {
        say!(
            "plan {}: {} tasks (0 to {}); run `linemap run-task {} --task K` for each (or as \
             a job array), then `linemap stitch {}`",
            &plan.plan_hash[..crate::cluster::HASH_PREFIX_LEN],
            plan.tasks.len(),
            plan.tasks.len() - 1,
            path.display(),
            path.display()
        );
    }
    Ok(())
}
