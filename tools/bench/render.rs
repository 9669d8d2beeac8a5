//! Benchmarks of rendering and evaluation on a synthetic map the size of fr079
//! (1.7 M points, 600 segments over an 80 m x 40 m extent):
//! - `render/points_1.7M`: `render::render` at 5 cm/px (1,600 x 800 px), points and
//!   segments, the scale bar;
//! - `eval/truth_600`: `eval::evaluate_truth` of 600 segments against themselves with
//!   the 1.7 M points deciding observed-ness.
//!
//! Run: `cargo bench --bench render`.

// criterion_group! and criterion_main! generate undocumented functions.
#![allow(missing_docs)]

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use linemap::eval::{EvalConfig, evaluate_truth};
use linemap::render::{RenderConfig, render};
use linemap::segment::segment_between;
use linemap::{Point2, PointMap, Segment};

/// SplitMix64: a deterministic stream of `u64`.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn unit(state: &mut u64) -> f64 {
    (splitmix(state) >> 11) as f64 / (1u64 << 53) as f64
}

/// 600 axis-parallel walls of 1-5 m in an 80 m x 40 m box, and 1.7 M points on them.
fn synthetic() -> (PointMap, Vec<Segment>) {
    let mut s = 7u64;
    let segs: Vec<Segment> = (0..600)
        .map(|k| {
            let (x, y) = (unit(&mut s) * 75.0, unit(&mut s) * 35.0);
            let len = 1.0 + 4.0 * unit(&mut s);
            let b = if k % 2 == 0 {
                Point2::new(x + len, y)
            } else {
                Point2::new(x, y + len)
            };
            segment_between(Point2::new(x, y), b)
        })
        .collect();
    let points = (0..1_700_000)
        .map(|i| {
            let w = &segs[i % segs.len()];
            let t = unit(&mut s);
            let p = w.start + (w.end - w.start) * t;
            Point2::new(
                p.x + 0.01 * (unit(&mut s) - 0.5),
                p.y + 0.01 * (unit(&mut s) - 0.5),
            )
        })
        .collect();
    (
        PointMap {
            points,
            scans: Vec::new(),
        },
        segs,
    )
}

fn benches(c: &mut Criterion) {
    let (map, segs) = synthetic();
    let mut g = c.benchmark_group("render");
    g.sample_size(10);
    g.throughput(Throughput::Elements(map.points.len() as u64));
    g.bench_function("points_1.7M", |b| {
        b.iter(|| render(&map, &segs, &RenderConfig::default()).expect("renders"))
    });
    g.finish();
    let mut g = c.benchmark_group("eval");
    g.sample_size(10);
    g.bench_function("truth_600", |b| {
        b.iter(|| evaluate_truth(&segs, &segs, Some(&map.points), &EvalConfig::default()))
    });
    g.finish();
}

criterion_group!(benches_group, benches);
criterion_main!(benches_group);
