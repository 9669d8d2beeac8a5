//! `linemap stitch`: a plan's tasks gathered into the maps and `batch.json`.

use std::path::{Path, PathBuf};

use crate::cluster::BatchEntry;
use crate::error::{Error, Result};

use super::outputs::{OPTIONAL_OUTPUTS, outputs_args, write_outputs};
use super::with_threads;

/// Arguments of `linemap stitch`.
#[derive(Debug, clap::Args)]
pub struct StitchArgs {
    /// The plan (`plan.json` written by `linemap plan`).
    pub plan: PathBuf,
    /// Folder for the maps and `batch.json` (default: the plan's folder).
    #[arg(long)]
    pub out_dir: Option<PathBuf>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `linemap stitch`: a plan's tasks gathered into the maps and `batch.json`.
pub(super) fn stitch(args: StitchArgs) -> Result<()> {
    let plan = crate::cluster::Plan::load(&args.plan)?;
    let out_dir = args.out_dir.clone().unwrap_or_else(|| {
        args.plan
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."))
            .to_path_buf()
    });
    if plan.is_tiled() {
        return stitch_tiles(&args, &plan, &out_dir);
    }
    let done = crate::cluster::stitch(&args.plan, &plan, &out_dir, &OPTIONAL_OUTPUTS)?;
    let failed: Vec<&BatchEntry> = done.entries.iter().filter(|e| !e.ok).collect();
    for e in &failed {
        eprintln!("linemap: error: {}", e.error.as_deref().unwrap_or("failed"));
    }
    let total = done.entries.len();
    if !args.quiet {
        say!(
            "batch: {} of {total} inputs built, {} failed; wrote {} files into {}",
            total - failed.len(),
            failed.len(),
            done.written.len(),
            out_dir.display()
        );
    }
    if !failed.is_empty() {
        return Err(Error::Batch {
            failed: failed.len(),
            total,
            summary: done.summary,
        });
    }
    Ok(())
}

/// `linemap stitch` of a tiled plan: the tiles' results merged into one map, written
/// as `build --tile-size` writes it.
fn stitch_tiles(args: &StitchArgs, plan: &crate::cluster::Plan, out_dir: &Path) -> Result<()> {
    let (results, load, size_m) = crate::cluster::gather_tiles(&args.plan, plan)?;
    let input = plan.resolve(&load.path);
    let timings = crate::report::StageTimings {
        extract: results.iter().map(|r| r.time_s).sum(),
        ..Default::default()
    };
    let out = with_threads(plan.config.threads, || {
        crate::pipeline::finish_tiled(results, load, &plan.config, size_m, timings, &|_, _| {})
    })?;
    let b = outputs_args(plan.outputs, out_dir, args.quiet);
    write_outputs(&b, &plan.config, &input, out)?;
    Ok(())
}
