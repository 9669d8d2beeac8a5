//! Loading benchmarks: `io/carmen/fr079` loads the 2 MB gzipped fr079 log (about 1.7 M
//! readings), gunzip included; `io/carmen/fr079-parse` parses the already decompressed
//! bytes. Skipped with a message when ../shared/data is not there.

#![allow(missing_docs)] // criterion_group! generates an undocumented pub fn

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{Criterion, criterion_group, criterion_main};
use linemap::io::{IoConfig, load, load_bytes, read_input};

fn fr079() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/fr079-gfs/freiburg-079-corrected.log.gz")
}

fn bench_carmen(c: &mut Criterion) {
    let path = fr079();
    if !path.exists() {
        eprintln!("skipping io/carmen/fr079: {} not found", path.display());
        return;
    }
    let cfg = IoConfig::default();
    let mut g = c.benchmark_group("io/carmen");
    g.sample_size(20);
    g.bench_function("fr079", |b| {
        b.iter(|| black_box(load(black_box(&path), &cfg).expect("fr079 loads")))
    });
    let (bytes, _) = read_input(&path, IoConfig::default().max_input_bytes).expect("fr079 reads");
    g.bench_function("fr079-parse", |b| {
        b.iter(|| black_box(load_bytes(black_box(&bytes), &path, &cfg).expect("fr079 parses")))
    });
    g.finish();
}

criterion_group!(benches, bench_carmen);
criterion_main!(benches);
