//! Benchmark of the occupancy grid and dynamic-beam filter on ../shared/data/fr079-gfs
//! (4,791 scans, 1.69 M returns): `grid/filter/fr079` = [`linemap::grid::filter_dynamic`]
//! with the default config (grid build + classification + filtered point maps) on the
//! default thread pool. Loading is not timed.
//!
//! Run: `cargo bench --bench grid` (set `RAYON_NUM_THREADS=2` for the 2-core figure).
//!
//! Measured 2026-12-13 on the project's 2-core machine, shared with other builds (load
//! average 7-9): median 0.99-1.16 s wall with 2 threads; the same run used 0.40 s of CPU
//! (both threads together, from /proc/self/stat), so on 2 idle cores it is about 0.2 s.

// criterion_group! and criterion_main! generate undocumented functions.
#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use linemap::grid::{GridConfig, filter_dynamic};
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
    let cfg = GridConfig::default();
    let f = filter_dynamic(&scans, &cfg).expect("fr079 filters");
    eprintln!(
        "fr079: {} returns, {} dynamic ({:.3} %), grid {}x{} at {} m, {} cell visits, {} threads",
        f.stats.returns,
        f.stats.dynamic_beams,
        f.stats.dynamic_fraction * 100.0,
        f.stats.grid_width_cells,
        f.stats.grid_height_cells,
        f.stats.resolution_m,
        f.stats.cell_visits,
        rayon::current_num_threads()
    );

    let mut g = c.benchmark_group("grid/filter");
    g.sample_size(10);
    g.throughput(Throughput::Elements(f.stats.beams));
    g.bench_function("fr079", |b| {
        b.iter(|| filter_dynamic(&scans, &cfg).expect("fr079 filters"))
    });
    g.finish();
}

criterion_group!(grid, benches);
criterion_main!(grid);
