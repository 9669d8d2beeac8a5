//! `linemap render`: a map drawn over the static points of a log as PNG.

use std::path::PathBuf;

use crate::config::Config;
use crate::error::Result;
use crate::output::encode_png;

use super::ViewArgs;

/// Arguments of `linemap render`.
#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// The map to draw.
    pub map: PathBuf,
    /// The log (or point file) whose static points go under the map.
    #[arg(long)]
    pub log: PathBuf,
    /// The PNG to write.
    #[arg(long, short)]
    pub output: PathBuf,
    /// Which part and at what scale.
    #[command(flatten)]
    pub view: ViewArgs,
    /// A JSON or TOML config file (loading, filter, rendering).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Do not filter dynamic beams of the log.
    #[arg(long)]
    pub no_filter: bool,
}

pub(super) fn render_map(args: RenderArgs) -> Result<()> {
    let mut cfg = match &args.config {
        Some(p) => Config::from_file(p)?,
        None => Config::default(),
    };
    if args.no_filter {
        cfg.grid.enabled = false;
    }
    args.view.apply(&mut cfg.render);
    cfg.validate()?;
    let (json, segments) = crate::eval::read_line_map(&args.map, cfg.io.max_input_bytes)?;
    let (input, _) = crate::io::load(&args.log, &cfg.io)?;
    let (map, _) =
        crate::pipeline::static_points(input, &cfg.grid).map_err(|e| e.in_file(&args.log))?;
    let legend = crate::render::Legend::measured(
        json.method.as_deref(),
        &segments,
        &map.points,
        &cfg.report,
    );
    let img = crate::render::render_with_legend(&map, &segments, &cfg.render, &legend)
        .map_err(|e| e.in_file(&args.map))?;
    crate::output::write_atomic(&args.output, &encode_png(&img)?)?;
    say!("wrote {}", args.output.display());
    Ok(())
}
