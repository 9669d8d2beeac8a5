//! `linemap eval`: a map's scores, printed as JSON.

use std::path::PathBuf;

use crate::config::Config;
use crate::error::{Error, Result};

/// Arguments of `linemap eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// The map to score (a `.lines.json` written by `linemap build`).
    pub map: PathBuf,
    /// The truth: the simulator's `<world>.truth.json` or any map JSON whose segments
    /// have `start` and `end`. Without it, only the duplicated share (and, with `--log`,
    /// the per-point error) is reported.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// The log the map was built from: its static points decide which truth was
    /// observed, give the per-point error of Sack & Burgard (2004), and tell from where segments without a
    /// `seen_from` were seen (maps of older versions).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// A JSON or TOML config file (for loading and filtering the log, and `eval`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Do not filter dynamic beams of the log.
    #[arg(long)]
    pub no_filter: bool,
    /// Leave the per-wall and per-segment lists out of the JSON.
    #[arg(long)]
    pub brief: bool,
}

/// What `linemap eval` prints.
#[derive(Debug, serde::Serialize)]
pub struct EvalOutput {
    /// The map scored.
    pub map: PathBuf,
    /// The truth file, when given.
    pub truth: Option<PathBuf>,
    /// The log, when given.
    pub log: Option<PathBuf>,
    /// Static points of the log used for observed-ness and the per-point error.
    pub points: Option<u64>,
    /// The duplicated share of the map (no truth needed).
    pub duplicates: crate::eval::DuplicateStats,
    /// The truth-based figures (coverage, precision, phantom length, segments per
    /// wall, Nguyen et al.'s TruePos/FalsePos), when the truth is given.
    #[serde(flatten)]
    pub truth_eval: Option<crate::eval::TruthEval>,
    /// Sack & Burgard's per-point error against the log's static points, when the log is given.
    pub error: Option<crate::report::ErrorStats>,
}

pub(super) fn eval(args: EvalArgs) -> Result<()> {
    let mut cfg = match &args.config {
        Some(p) => Config::from_file(p)?,
        None => Config::default(),
    };
    if args.no_filter {
        cfg.grid.enabled = false;
    }
    cfg.validate()?;
    let (_, mut segments) = crate::eval::read_line_map(&args.map, cfg.io.max_input_bytes)?;
    let truth = match &args.truth {
        Some(t) => Some(crate::eval::read_line_map(t, cfg.io.max_input_bytes)?.1),
        None => None,
    };
    let static_map = match &args.log {
        Some(log) => {
            let (input, _) = crate::io::load(log, &cfg.io)?;
            Some(crate::pipeline::static_points(input, &cfg.grid)?.0)
        }
        None => None,
    };
    if let Some(map) = &static_map {
        crate::merge::observe(&mut segments, map, &cfg.merge);
    }
    let points = static_map.as_ref().map(|m| m.points.as_slice());
    let mut truth_eval = truth
        .as_deref()
        .map(|t| crate::eval::evaluate_truth(&segments, t, points, &cfg.eval));
    if let (true, Some(te)) = (args.brief, truth_eval.as_mut()) {
        te.walls.clear();
        te.segment_max_distance_m.clear();
        te.lines.pairs.clear();
    }
    let error = points.map(|p| crate::report::evaluate(p, &segments, &cfg.report));
    let out = EvalOutput {
        map: args.map,
        truth: args.truth,
        log: args.log,
        points: points.map(|p| p.len() as u64),
        duplicates: crate::eval::duplicates(&segments, &cfg.eval),
        truth_eval,
        error,
    };
    let text = serde_json::to_string_pretty(&out).map_err(|e| Error::Config(e.to_string()))?;
    say!("{text}");
    Ok(())
}
