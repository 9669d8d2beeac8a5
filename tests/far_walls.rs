//! Issue 31, items 3 and 4: far walls under registration blur. The simulator's long hall
//! (`linemap synth --world long-hall --pose-noise 0.02 0.3 --pose-noise-memory 50
//! --max-range 25`) is seen from up to 25 m with a heading error that keeps its value
//! over about 50 scans, so whole stretches of the path see a far wall 5-13 cm beside
//! where the near scans see it. Precision-weighted fits and the expected-error band
//! (`merge.heading_sigma_deg`) join those views into one line; segments without support
//! along most of their length are refused.

use linemap::eval::{EvalConfig, TruthEval, evaluate_truth};
use linemap::geom::{Moments, Point2};
use linemap::io::{Input, LoadStats};
use linemap::merge::{MergeConfig, refuse_unsupported};
use linemap::point_map::PointMap;
use linemap::segment::segment_between;
use linemap::synth::{SimOptions, World, simulate_with};
use linemap::{Config, Method};

/// The seeds of the long hall whose blur puts far views beside the near ones (the other
/// seeds of 1-5 came out within precision 0.99 before the fix too).
const SEEDS: [u64; 3] = [2, 4, 5];

/// Builds the far-blur long hall of `seed` with `cfg` and scores it over the truth walls
/// of at least 0.4 m (Nguyen et al.'s MinLength, as the other blurred-world tests).
fn far_hall(seed: u64, cfg: &Config) -> TruthEval {
    let sim = simulate_with(World::LongHall, seed, &SimOptions::FAR_BLUR);
    let truth: Vec<_> = sim
        .truth
        .iter()
        .map(|w| segment_between(w.start, w.end))
        .collect();
    let out = linemap::pipeline::run_input(Input::Scans(sim.scans), LoadStats::default(), cfg)
        .expect("builds");
    let eval = EvalConfig {
        min_wall_length_m: 0.4,
        ..EvalConfig::default()
    };
    evaluate_truth(&out.segments, &truth, Some(&out.map.points), &eval)
}

fn config(method: Method) -> Config {
    let mut cfg = Config::default();
    cfg.extract.method = method;
    cfg
}

/// Issue 31, must show: on the far-blur long hall every method keeps precision >= 0.92,
/// phantom length <= 1 m and coverage >= 0.95. Before the fix the incremental maps of
/// seeds 2, 4 and 5 had precision 0.80-0.87 (6-10 % of the length duplicated beside the
/// walls), the offline map of seed 2 0.923 and the EM map of seed 4 0.928
/// (docs/runs/2026-12-20-far-walls.md).
#[test]
fn far_walls_join_the_near_views_with_every_method() {
    for seed in SEEDS {
        for method in [Method::Incremental, Method::Offline, Method::Em] {
            let e = far_hall(seed, &config(method));
            eprintln!(
                "long-hall far blur seed {seed} / {method}: {} segments, coverage {:.3}, \
                 precision {:.3}, phantom {:.2} m",
                e.segments, e.coverage, e.precision, e.phantom_length_m
            );
            assert!(
                e.precision >= 0.92,
                "seed {seed} / {method}: precision {}",
                e.precision
            );
            assert!(
                e.coverage >= 0.95,
                "seed {seed} / {method}: coverage {}",
                e.coverage
            );
            assert!(
                e.phantom_length_m <= 1.0,
                "seed {seed} / {method}: phantom {}",
                e.phantom_length_m
            );
        }
    }
}

/// The test above can fail: with every point weighing the same (`heading_sigma_deg = 0`,
/// the band without the expected error: the code before the fix), the incremental map of
/// seed 2 has far views beside its walls.
#[test]
fn without_the_weights_far_views_come_out_beside_the_walls() {
    let mut cfg = config(Method::Incremental);
    cfg.merge.heading_sigma_deg = 0.0;
    let e = far_hall(2, &cfg);
    assert!(e.precision < 0.9, "precision {}", e.precision);
}

/// Item 4: the blur's memory is counted in scans when asked. The error of scans `k` apart
/// correlates as about `exp(-k / 50)`; with the default (5 m of travel, 20 scans of the
/// hall's straight legs) scans 50 apart have all but forgotten it.
#[test]
fn pose_noise_memory_is_counted_in_scans() {
    let lag_correlation = |opts: &SimOptions, lag: usize| {
        let sim = simulate_with(World::LongHall, 3, opts);
        let e: Vec<f64> = sim
            .scans
            .iter()
            .zip(&sim.true_poses)
            .map(|(s, t)| linemap::geom::wrap_angle(s.world_from_sensor.theta_rad - t.theta_rad))
            .collect();
        let var = e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64;
        let c = e.windows(lag + 1).map(|w| w[0] * w[lag]).sum::<f64>() / (e.len() - lag) as f64;
        c / var
    };
    let far = SimOptions::FAR_BLUR;
    let short = SimOptions {
        pose_noise_memory_scans: 0.0,
        ..far
    };
    let (c_far, c_short) = (lag_correlation(&far, 25), lag_correlation(&short, 25));
    // exp(-25/50) = 0.61; exp(-25 * 0.25 / 5) = 0.29 on straight legs (turns count more).
    assert!(c_far > 0.4, "memory 50: lag-25 correlation {c_far}");
    assert!(
        c_short < c_far - 0.2,
        "memory 5 m: lag-25 correlation {c_short}"
    );
    // The max range: no return beyond 25 m.
    let sim = simulate_with(World::LongHall, 3, &far);
    let longest = sim
        .scans
        .iter()
        .flat_map(|s| s.ranges_m.iter())
        .filter(|r| r.is_finite())
        .fold(0.0f32, |a, &r| a.max(r));
    assert!(
        longest > 24.0 && longest <= 25.05,
        "longest return {longest}"
    );
}

/// A segment through the points of `a`-`b`, `n` of them.
fn fitted(a: (f64, f64), b: (f64, f64), n: usize) -> linemap::Segment {
    let (pa, pb) = (Point2::new(a.0, a.1), Point2::new(b.0, b.1));
    let pts: Vec<Point2> = (0..n)
        .map(|i| pa + (pb - pa) * (i as f64 / (n - 1) as f64))
        .collect();
    linemap::Segment::fit(Moments::of_points(&pts), &pts, 0.01).unwrap()
}

/// Item 3, phantoms: a line across open floor, from one wall's end to the other's (what
/// EM drew through the blurred hall of the issue), has points only at its two ends: it is
/// refused, and the two walls, seen along their length, stay. With the check off
/// (`min_supported_share = 0`, the code before) all three stay.
#[test]
fn a_line_without_support_along_most_of_its_length_is_refused() {
    let wall = |y: f64| (0..200).map(move |i| Point2::new(i as f64 * 0.025, y));
    let map = PointMap {
        points: wall(0.0).chain(wall(4.0)).collect(),
        scans: Vec::new(),
    };
    let segs = vec![
        fitted((0.0, 0.0), (4.975, 0.0), 200),
        fitted((0.0, 4.0), (4.975, 4.0), 200),
        fitted((0.0, 0.0), (4.975, 4.0), 40),
    ];
    let cfg = MergeConfig::default();
    let (kept, refused) = refuse_unsupported(segs.clone(), &map, &cfg);
    assert_eq!(refused, 1);
    assert_eq!(kept.len(), 2);
    assert!(
        kept.iter().all(|s| s.line.alpha_rad.sin().abs() > 0.999),
        "{kept:?}"
    );
    let off = MergeConfig {
        min_supported_share: 0.0,
        ..cfg
    };
    assert_eq!(refuse_unsupported(segs, &map, &off).1, 0);
}
