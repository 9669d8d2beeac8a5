//! Benchmark and report runs of the EM method (issue 5).
//!
//! `cargo bench --bench em` first runs the whole EM build of `../shared/data/fr079-gfs`
//! once and prints its per-round figures (iterations, lines added and removed, seconds
//! per round), then times EM on intel-gfs with criterion. With `LINEMAP_EM_ALL=1` the
//! report run covers every CARMEN log in `../shared/data` and prints incremental and EM
//! side by side (segments, Sack & Burgard's mean error, seconds). `LINEMAP_EM_LOGS=a,b` picks logs.

use std::path::{Path, PathBuf};
use std::time::Instant;

use criterion::Criterion;
use linemap::config::Config;
use linemap::extract::Method;
use linemap::io::{Input, LoadStats};

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data")
}

/// The CARMEN log of a data folder (the first `.log` or `.log.gz`).
fn log_of(folder: &Path) -> Option<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(folder)
        .ok()?
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            let s = p.to_string_lossy();
            s.ends_with(".log")
                || s.ends_with(".log.gz")
                || s.ends_with(".clf")
                || s.ends_with(".clf.gz")
        })
        .collect();
    v.sort();
    v.into_iter().next()
}

fn load(path: &Path) -> Option<Input> {
    match linemap::io::load(path, &Default::default()) {
        Ok((input, _)) => Some(input),
        Err(e) => {
            println!("{e}");
            None
        }
    }
}

fn config(method: Method) -> Config {
    let mut cfg = Config::default();
    cfg.extract.method = method;
    cfg
}

/// One pipeline run; prints a line and returns the report.
fn report_run(name: &str, input: Input, method: Method) -> Option<serde_json::Value> {
    let t = Instant::now();
    let out = linemap::pipeline::run_input(input, LoadStats::default(), &config(method));
    let secs = t.elapsed().as_secs_f64();
    match out {
        Ok(o) => {
            println!(
                "{name:24} {method:11} points {:>9} segments {:>6} mean_err_cm {:.2} within_1m {:.3} extract_s {:.2} total_s {:.2}",
                o.report.points,
                o.segments.len(),
                o.report.error.mean_m * 100.0,
                o.report.error.fraction_within,
                o.report.timings_secs.extract,
                secs
            );
            serde_json::to_value(&o.report.method_stats).ok()
        }
        Err(e) => {
            println!("{name:24} {method:11} error: {e}");
            None
        }
    }
}

fn main() {
    let all = std::env::var("LINEMAP_EM_ALL").is_ok_and(|v| v == "1");
    let picked: Option<Vec<String>> = std::env::var("LINEMAP_EM_LOGS")
        .ok()
        .map(|s| s.split(',').map(str::to_string).collect());
    let mut folders: Vec<String> = match (&picked, all) {
        (Some(v), _) => v.clone(),
        (None, true) => std::fs::read_dir(data_dir())
            .map(|d| {
                d.flatten()
                    .filter(|e| e.path().is_dir())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default(),
        (None, false) => vec!["fr079-gfs".into()],
    };
    folders.sort();
    for name in &folders {
        let Some(path) = log_of(&data_dir().join(name)) else {
            println!("{name}: no log");
            continue;
        };
        let Some(Input::Scans(scans)) = load(&path) else {
            println!("{name}: could not load {}", path.display());
            continue;
        };
        if all || picked.is_some() {
            report_run(name, Input::Scans(scans.clone()), Method::Incremental);
        }
        if let Some(stats) = report_run(name, Input::Scans(scans), Method::Em) {
            let keep = [
                "init_lines",
                "init_secs",
                "lines",
                "best_round",
                "iterations",
                "penalty_per_line",
                "segments_secs",
                "outlier_weight",
            ];
            for k in keep {
                println!("    {k}: {}", stats[k]);
            }
            if let Some(rounds) = stats["rounds"].as_array() {
                for r in rounds {
                    println!(
                        "    round {:>2}: lines_in {:>5} iterations {:>3} merged {:>4} removed {:>4} dropped {:>3} added {:>4} lines_out {:>5} penalized {:.4e} secs {:.2}",
                        r["round"],
                        r["lines_in"],
                        r["iterations"],
                        r["merged"],
                        r["removed"],
                        r["dropped"],
                        r["added"],
                        r["lines_out"],
                        r["penalized"].as_f64().unwrap_or(f64::NAN),
                        r["secs"].as_f64().unwrap_or(f64::NAN)
                    );
                }
            }
        }
    }
    if std::env::var("LINEMAP_EM_NO_CRITERION").is_ok_and(|v| v == "1") {
        return;
    }
    let mut c = Criterion::default().configure_from_args().sample_size(10);
    if let Some(Input::Scans(scans)) = log_of(&data_dir().join("intel-gfs")).and_then(|p| load(&p))
    {
        c.bench_function("em_intel_gfs_pipeline", |b| {
            b.iter(|| {
                linemap::pipeline::run_input(
                    Input::Scans(scans.clone()),
                    LoadStats::default(),
                    &config(Method::Em),
                )
            })
        });
    }
    c.final_summary();
}
