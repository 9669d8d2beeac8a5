//! `linemap scanbench`: Nguyen et al.'s comparison of per-scan extractors.

use std::path::PathBuf;

use crate::error::Result;
use crate::output::write_json;

use super::{BagArgs, extractor_named, log_scans};

/// Arguments of `linemap scanbench`.
#[derive(Debug, clap::Args)]
pub struct ScanBenchArgs {
    /// A log to time the extractors on (no truth: speed and line counts). Default: the
    /// simulator's office with truth lines per scan.
    pub log: Option<PathBuf>,
    /// Only these extractors (repeat the flag); default all.
    #[arg(long)]
    pub extractor: Vec<String>,
    /// Seeds 1..=N for the randomised extractors, averaged (Nguyen et al.: 10 runs).
    #[arg(long, default_value_t = 10)]
    pub seeds: u64,
    /// Take every N-th scan (default: 4 for the simulator, about 110 scans as Nguyen et
    /// al.'s 100; 1 for a log).
    #[arg(long)]
    pub every: Option<usize>,
    /// Simulator seed.
    #[arg(long, default_value_t = 1)]
    pub sim_seed: u64,
    /// Also write the table as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

pub(super) fn scanbench(args: ScanBenchArgs) -> Result<()> {
    use crate::scan_lines::bench::{BenchScan, markdown, sim_scans, table};
    use crate::scan_lines::{Common, all, scan_points};
    let common = Common::default();
    let extractors = if args.extractor.is_empty() {
        all()
    } else {
        args.extractor
            .iter()
            .map(|n| extractor_named(n))
            .collect::<Result<Vec<_>>>()?
    };
    let (what, scans) = match &args.log {
        Some(p) => {
            let every = args.every.unwrap_or(1).max(1);
            let scans: Vec<BenchScan> = log_scans(p, &BagArgs::default())?
                .iter()
                .step_by(every)
                .map(|s| BenchScan {
                    points: scan_points(s),
                    truth: None,
                })
                .collect();
            (format!("{} ({})", p.display(), every_nth(every)), scans)
        }
        None => {
            let sim = crate::synth::simulate(crate::synth::World::Office, args.sim_seed);
            let every = args.every.unwrap_or(4).max(1);
            let scans = sim_scans(&sim, every, &common);
            (
                format!(
                    "simulated office, seed {}, {}",
                    args.sim_seed,
                    every_nth(every)
                ),
                scans,
            )
        }
    };
    let truth: usize = scans
        .iter()
        .filter_map(|s| s.truth.as_ref())
        .map(Vec::len)
        .sum();
    let points: usize = scans.iter().map(|s| s.points.len()).sum();
    let rows = table(&extractors, &scans, &common, args.seeds);
    let seeds = match args.seeds {
        1 => "with seed 1".to_string(),
        n => format!("averaged over seeds 1-{n}"),
    };
    say!(
        "{what}: {} scans, {points} returns, {truth} truth pieces; randomised extractors {seeds}\n",
        scans.len(),
    );
    say!("{}", markdown(&rows));
    if let Some(p) = &args.json {
        write_json(
            p,
            &serde_json::json!({"scans": scans.len(), "truth_lines": truth, "rows": rows}),
        )?;
    }
    Ok(())
}

/// "every scan", "every 2nd scan", "every 4th scan", ...
fn every_nth(n: usize) -> String {
    let suffix = match (n % 10, n % 100) {
        (_, 11..=13) => "th",
        (1, _) => "st",
        (2, _) => "nd",
        (3, _) => "rd",
        _ => "th",
    };
    match n {
        1 => "every scan".into(),
        n => format!("every {n}{suffix} scan"),
    }
}
