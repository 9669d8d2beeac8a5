//! `linemap scanlines`: every scan's lines from one per-scan extractor, as JSON.

use std::path::PathBuf;

use crate::error::Result;
use crate::output::write_json;

use super::{BagArgs, extractor_named, log_scans};

/// Arguments of `linemap scanlines`.
#[derive(Debug, clap::Args)]
pub struct ScanLinesArgs {
    /// The log (CARMEN or a ROS 2 bag).
    pub log: PathBuf,
    /// The extractor: split-merge, iepf, incremental, line-regression, ransac,
    /// ransac-ist, hough, hough-ist, em.
    #[arg(long, default_value = "split-merge")]
    pub extractor: String,
    /// Run on the whole scan instead of on each cluster (range-jump segment).
    #[arg(long)]
    pub no_cluster: bool,
    /// Seed of the randomised extractors (ransac, ransac-ist, em).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The JSON file to write.
    #[arg(long, short)]
    pub output: PathBuf,
    /// Reading a bag: topic, poses, frame.
    #[command(flatten)]
    pub bag: BagArgs,
}

pub(super) fn scanlines(args: ScanLinesArgs) -> Result<()> {
    use crate::scan_lines::{Common, Rng, extract_scan, scan_points};
    let e = extractor_named(&args.extractor)?;
    let scans = log_scans(&args.log, &args.bag)?;
    let common = Common::default();
    let mut rng = Rng::new(args.seed);
    let lines: Vec<Vec<serde_json::Value>> = scans
        .iter()
        .map(|s| {
            extract_scan(
                e.as_ref(),
                &scan_points(s),
                !args.no_cluster,
                &common,
                &mut rng,
            )
            .iter()
            .map(|l| {
                serde_json::json!({
                    "r": l.line.r_m, "alpha": l.line.alpha_rad,
                    "start": [l.start.x, l.start.y], "end": [l.end.x, l.end.y],
                    "cov": l.cov, "support": l.support,
                })
            })
            .collect()
        })
        .collect();
    let n: usize = lines.iter().map(Vec::len).sum();
    write_json(
        &args.output,
        &serde_json::json!({
            "extractor": e.name(), "clustered": !args.no_cluster, "seed": args.seed,
            "frame": "laser", "units": "m", "scans": lines,
        }),
    )?;
    say!(
        "{}: {} scans, {n} lines ({}): {}",
        args.log.display(),
        scans.len(),
        e.name(),
        args.output.display()
    );
    Ok(())
}
