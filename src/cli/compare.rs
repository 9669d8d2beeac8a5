//! `linemap compare`: the methods on datasets, written as a report.

use std::path::PathBuf;

use crate::config::Config;
use crate::error::{Error, Result};
use crate::extract::Method;

use super::with_threads;

/// Arguments of `linemap compare`.
#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// Logs, bags or point files, or folders searched recursively for logs (the
    /// suffixes of [`crate::io::inputs`]).
    #[arg(required = true, help = inputs_help())]
    pub inputs: Vec<PathBuf>,
    /// Methods to run, comma-separated.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "incremental,offline,em"
    )]
    pub methods: Vec<Method>,
    /// Folder for the report (`README.md`, `compare.json`, `index.html`, SVG and PNG
    /// figures, SVG maps). The committed report
    /// in `maps/` is regenerated only by naming it.
    #[arg(long, default_value = "out/compare")]
    pub out_dir: PathBuf,
    /// A JSON or TOML config file for every run.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Skip the error-versus-segments sweep.
    #[arg(long)]
    pub no_sweep: bool,
    /// Skip the incremental method with each per-scan extractor of Nguyen et al.
    #[arg(long)]
    pub no_scan_extractors: bool,
    /// Override a method's sweep: `METHOD:CONFIG.PATH=V1,V2,...`, e.g.
    /// `em:extract.em.penalty_scale=0.5,1,2` (repeatable).
    #[arg(long)]
    pub sweep: Vec<String>,
    /// A folder of earlier maps (`<dataset>.<method>.lines.json`) whose duplicated share
    /// the report shows beside each run's, e.g. maps of an earlier version.
    #[arg(long)]
    pub baseline: Option<PathBuf>,
    /// Width of each map in the side-by-side PNGs, pixels (100 to 20000).
    #[arg(long, default_value_t = 640, value_parser = clap::value_parser!(u32).range(100..=20_000))]
    pub map_width_px: u32,
    /// Worker threads (0 = one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// The help of `compare`'s inputs, with the suffixes of [`crate::io::inputs`].
fn inputs_help() -> String {
    format!(
        "Logs, bags or point files, or folders searched (recursively) for every {} file",
        crate::io::inputs::suffixes_text(true)
    )
}

pub(super) fn compare(args: CompareArgs) -> Result<()> {
    let mut cfg = match &args.config {
        Some(p) => Config::from_file(p)?,
        None => Config::default(),
    };
    if let Some(t) = args.threads {
        cfg.threads = t;
    }
    cfg.validate()?;
    let mut sweeps = crate::compare::default_sweeps();
    for spec in &args.sweep {
        let s = crate::compare::Sweep::parse(spec)?;
        sweeps.retain(|x| x.method != s.method);
        sweeps.push(s);
    }
    if args.no_sweep {
        sweeps.clear();
    }
    // A mistyped baseline would leave its column empty without a word.
    if let Some(dir) = &args.baseline
        && !dir.is_dir()
    {
        return Err(Error::Unsupported {
            reason: "--baseline must be a folder of earlier maps".into(),
            path: dir.clone(),
        });
    }
    let opts = crate::compare::CompareOptions {
        inputs: args.inputs,
        methods: args.methods,
        out_dir: args.out_dir,
        config: cfg.clone(),
        sweeps,
        map_width_px: args.map_width_px,
        quiet: args.quiet,
        command: std::iter::once("linemap".to_string())
            .chain(std::env::args().skip(1))
            .collect::<Vec<_>>()
            .join(" "),
        baseline: args.baseline,
        scan_extractors: if args.no_scan_extractors {
            Vec::new()
        } else {
            crate::scan_lines::names()
                .iter()
                .map(|s| s.to_string())
                .collect()
        },
    };
    let outcome = with_threads(cfg.threads, || crate::compare::run_compare(&opts))?;
    let datasets = &outcome.comparison.datasets;
    // Failures go to stderr whatever -q says: the exit code alone does not say which.
    for d in datasets {
        for f in d.failures() {
            eprintln!("compare: failed: {f}");
        }
    }
    if !args.quiet {
        for p in &outcome.written {
            say!("wrote {}", p.display());
        }
    }
    let failed = outcome.failed_datasets();
    if failed > 0 {
        return Err(Error::Batch {
            failed,
            total: datasets.len(),
            summary: outcome.written[0].clone(),
        });
    }
    Ok(())
}
