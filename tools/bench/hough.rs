//! Benchmarks of the offline (Hough) method on ../shared/data/fr079-gfs (4,791 scans,
//! 1.69 M points):
//! - `extract/hough/fr079_points`: the extraction alone on the loaded point map
//!   (normals, voting, iterative search), default thread pool;
//! - `pipeline/offline/fr079`: the whole build, load and filter included (then merge,
//!   extend and the error figure), default thread pool.
//!
//! Run: `cargo bench --bench hough`. The split of one build by stage is printed first
//! (from the pipeline report and the method's own `timings_secs`).
//!
//! Measured 2026-12-13 on the 2-core project machine (load average ~3 from other jobs),
//! occupancy-grid filter on: `pipeline/offline/fr079` 1.68 s [1.66, 1.70];
//! `extract/hough/fr079_points` (unfiltered map) 1.15 s. One build split as load
//! 0.057 s, filter 0.225 s, extract 1.409 s (normals 0.12, voting and point grid 0.18,
//! iterative search 1.10), merge 0.005 s, evaluate 0.056 s.
//!
//! Measured 2026-12-17 with the point groups (load average about 1):
//! `pipeline/offline/fr079` 1.41 s [1.35, 1.48]; `extract/hough/fr079_points` 0.82 s
//! [0.80, 0.84]; then `cargo bench --bench extract -- pipeline/incremental`: 0.65 s
//! [0.61, 0.69], so offline / incremental = 2.2x. One build split as load 0.12 s, filter
//! 0.47 s, extract 1.01 s (normals 0.18, groups 0.12, voting 0.04, search 0.66), merge
//! 0.13 s, evaluate 0.07 s.

// criterion_group! and criterion_main! generate undocumented functions.
#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use linemap::extract::{LineExtractor, Method, MethodStats};
use linemap::io::IoConfig;

#[path = "common.rs"]
mod common;
use common::fr079;

fn benches(c: &mut Criterion) {
    let Some(path) = fr079() else { return };
    let mut cfg = linemap::Config::default();
    cfg.extract.method = Method::Offline;

    // One build, split by stage.
    let out = linemap::run(&path, &cfg).expect("fr079 builds");
    let t = &out.report.timings_secs;
    eprintln!(
        "fr079 offline: {} points, {} segments; load {:.3} s, filter {:.3} s, extract {:.3} s \
         ({}), merge {:.3} s, evaluate {:.3} s, total {:.3} s",
        out.report.points,
        out.segments.len(),
        t.load,
        t.filter,
        t.extract,
        out.report.method_stats["timings_secs"],
        t.merge,
        t.evaluate,
        t.total
    );

    let (input, _) = linemap::io::load(&path, &IoConfig::default()).expect("fr079 loads");
    let map = match input {
        linemap::io::Input::Scans(scans) => linemap::PointMap::from_scans(&scans, |_, _| true),
        linemap::io::Input::Points(map) => map,
    };
    let mut g = c.benchmark_group("extract/hough");
    g.sample_size(10);
    g.throughput(Throughput::Elements(map.points.len() as u64));
    g.bench_function("fr079_points", |b| {
        b.iter(|| {
            cfg.extract
                .offline
                .extract(&map, &mut MethodStats::new())
                .expect("extracts")
                .len()
        })
    });
    g.finish();

    let mut g = c.benchmark_group("pipeline/offline");
    g.sample_size(10);
    g.bench_function("fr079", |b| {
        b.iter(|| linemap::run(&path, &cfg).expect("fr079 builds"))
    });
    g.finish();
}

criterion_group!(hough, benches);
criterion_main!(hough);
