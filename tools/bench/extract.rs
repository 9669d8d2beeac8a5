//! Benchmarks of the incremental method on ../shared/data/fr079-gfs (4,791 scans,
//! 1.69 M points):
//! - `extract/split_merge/fr079_scans`: per-scan split-and-merge over every scan, one
//!   thread (throughput in scans per second);
//! - `pipeline/incremental/fr079`: the whole build, load and filter included, on the
//!   default thread pool.
//!
//! Run: `cargo bench --bench extract`.

// criterion_group! and criterion_main! generate undocumented functions.
#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use linemap::extract::split_merge::{Scratch, SplitMergeConfig, extract_scan};
use linemap::io::{Input, IoConfig};

#[path = "common.rs"]
mod common;
use common::fr079;

fn benches(c: &mut Criterion) {
    let Some(path) = fr079() else { return };
    let (input, _) = linemap::io::load(&path, &IoConfig::default()).expect("fr079 loads");
    let Input::Scans(scans) = input else {
        panic!("fr079 is a scan log")
    };
    let map = linemap::PointMap::from_scans(&scans, |_, _| true);
    let cfg = SplitMergeConfig::default();

    let mut g = c.benchmark_group("extract/split_merge");
    g.sample_size(20);
    g.throughput(Throughput::Elements(map.scans.len() as u64));
    g.bench_function("fr079_scans", |b| {
        let mut scratch = Scratch::default();
        let mut out = Vec::with_capacity(64);
        b.iter(|| {
            let mut n = 0;
            for span in &map.scans {
                out.clear();
                extract_scan(
                    &map.points[span.range()],
                    &span.origin,
                    &cfg,
                    &mut scratch,
                    &mut out,
                );
                n += out.len();
            }
            n
        })
    });
    g.finish();

    let mut g = c.benchmark_group("pipeline/incremental");
    g.sample_size(10);
    let cfg = linemap::Config::default();
    g.bench_function("fr079", |b| {
        b.iter(|| linemap::run(&path, &cfg).expect("fr079 builds"))
    });
    g.finish();
}

criterion_group!(extract, benches);
criterion_main!(extract);
