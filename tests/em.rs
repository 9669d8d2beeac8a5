//! Integration tests: em (fuzzy-k-means EM, issue 5).

use crate::support::with_threads;
use linemap::extract::em::{EmConfig, EmDistance};
use linemap::extract::{LineExtractor, MethodStats};
use linemap::geom::{Point2, Vector2};
use linemap::merge::{MergeConfig, merge_and_extend};
use linemap::report::nearest_segment_distances;
use linemap::{Config, Method, PointMap, Segment};

/// SplitMix64 for the hand-built point sets.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Approximately normal (sum of 4 uniforms), unit variance.
    fn normal(&mut self) -> f64 {
        (self.unit() + self.unit() + self.unit() + self.unit() - 2.0) * 3f64.sqrt()
    }
}

/// Points along a wall at `spacing`, Gaussian noise `sigma` across it.
fn wall(a: (f64, f64), b: (f64, f64), spacing: f64, sigma: f64, rng: &mut Rng) -> Vec<Point2> {
    let pa = Point2::new(a.0, a.1);
    let pb = Point2::new(b.0, b.1);
    let len = (pb - pa).norm();
    let d = (pb - pa) / len;
    let n = Vector2::new(-d.y, d.x);
    let k = (len / spacing) as usize;
    (0..=k)
        .map(|_| pa + d * (len * rng.unit()) + n * (sigma * rng.normal()))
        .collect()
}

/// A 6 m x 4 m room, 1 cm noise, `clutter` uniform points inside.
fn room(clutter: usize, seed: u64) -> PointMap {
    let mut rng = Rng(seed);
    let mut pts = Vec::new();
    let c = [(0.0, 0.0), (6.0, 0.0), (6.0, 4.0), (0.0, 4.0)];
    for i in 0..4 {
        pts.extend(wall(c[i], c[(i + 1) % 4], 0.005, 0.01, &mut rng));
    }
    for _ in 0..clutter {
        pts.push(Point2::new(0.5 + 5.0 * rng.unit(), 0.5 + 3.0 * rng.unit()));
    }
    PointMap {
        points: pts,
        scans: Vec::new(),
    }
}

fn run(cfg: &EmConfig, map: &PointMap) -> (Vec<Segment>, MethodStats) {
    let mut st = MethodStats::new();
    let raw = cfg.extract(map, &mut st).expect("em runs");
    let (segs, _) = merge_and_extend(raw, &MergeConfig::default());
    (segs, st)
}

#[test]
fn stops_adding_lines_on_four_walls() {
    for distance in [EmDistance::Segment, EmDistance::Line] {
        let cfg = EmConfig {
            distance,
            ..EmConfig::default()
        };
        let (segs, st) = run(&cfg, &room(300, 7));
        assert!(
            (4..=6).contains(&segs.len()),
            "{distance:?}: {} segments: {segs:?}\n{st:?}",
            segs.len()
        );
        let rounds = st["rounds"].as_array().expect("rounds recorded");
        assert!(rounds.len() < cfg.max_rounds, "never converged: {st:?}");
        let last = rounds.last().expect("a round");
        assert_eq!(last["added"], 0, "{st:?}");
        assert_eq!(last["removed"], 0, "{st:?}");
        // Each wall found to within a few cm.
        let walls = [
            (Point2::new(3.0, 0.0), 0.0),
            (Point2::new(6.0, 2.0), 90.0),
            (Point2::new(3.0, 4.0), 0.0),
            (Point2::new(0.0, 2.0), 90.0),
        ];
        for (mid, deg) in walls {
            let hit = segs.iter().any(|s| {
                s.distance(&mid) < 0.02
                    && linemap::geom::line_angle_between(
                        s.line.alpha_rad,
                        (deg + 90.0_f64).to_radians(),
                    ) < 1f64.to_radians()
            });
            assert!(hit, "{distance:?}: no segment at {mid:?}: {segs:?}");
        }
    }
}

#[test]
fn clutter_does_not_drag_a_wall() {
    let mut rng = Rng(11);
    let mut pts = wall((0.0, 0.0), (8.0, 0.0), 0.01, 0.01, &mut rng);
    // A dense blob of clutter 15 cm off the wall, beside its middle.
    for _ in 0..400 {
        pts.push(Point2::new(3.5 + rng.unit(), 0.15 + 0.3 * rng.unit()));
    }
    let map = PointMap {
        points: pts,
        scans: Vec::new(),
    };
    let (segs, st) = run(&EmConfig::default(), &map);
    let on_wall: Vec<&Segment> = segs
        .iter()
        .filter(|s| s.distance(&Point2::new(4.0, 0.0)) < 0.05 && s.length() > 6.0)
        .collect();
    assert_eq!(on_wall.len(), 1, "{segs:?} {st:?}");
    let s = on_wall[0];
    for p in [s.start, s.end] {
        assert!(p.y.abs() < 0.01, "wall dragged: {s:?}");
    }
}

#[test]
fn identical_for_any_thread_count() {
    let map = room(500, 3);
    let cfg = EmConfig::default();
    let one = with_threads(1, || run(&cfg, &map).0);
    let three = with_threads(3, || run(&cfg, &map).0);
    assert_eq!(one, three);
}

#[test]
fn arc_is_approximated_closely() {
    // A quarter circle of radius 3 m, 1 cm noise: EM's polygon stays within the noise.
    let mut rng = Rng(5);
    let pts: Vec<Point2> = (0..6000)
        .map(|_| {
            let a = std::f64::consts::FRAC_PI_2 * rng.unit();
            let r = 3.0 + 0.01 * rng.normal();
            Point2::new(r * a.cos(), r * a.sin())
        })
        .collect();
    let map = PointMap {
        points: pts,
        scans: Vec::new(),
    };
    let (segs, st) = run(&EmConfig::default(), &map);
    let d = nearest_segment_distances(&map.points, &segs, 1.0);
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    assert!(segs.len() >= 4 && segs.len() <= 30, "{} {st:?}", segs.len());
    assert!(
        mean < 0.02,
        "mean error {mean} with {} segments",
        segs.len()
    );
}

#[test]
fn bad_config_is_an_error() {
    let cfg = EmConfig {
        sigma_m: 0.0,
        ..EmConfig::default()
    };
    let mut st = MethodStats::new();
    let err = cfg.extract(&room(0, 1), &mut st).unwrap_err();
    assert!(err.to_string().contains("sigma_m"), "{err}");
}

mod sim {
    use linemap::config::Config;
    use linemap::eval::{EvalConfig, TruthEval, evaluate_truth};
    use linemap::extract::Method;
    use linemap::extract::em::EmConfig;
    use linemap::io::{Input, LoadStats};
    use linemap::synth::{World, simulate, truth_json};
    use linemap::{Output, Segment};

    pub fn run(world: World, seed: u64, cfg: &Config) -> (Output, Vec<Segment>) {
        let sim = simulate(world, seed);
        let truth: Vec<Segment> = truth_json(&sim)
            .segments
            .iter()
            .map(|s| s.to_segment([[0.0; 2]; 2]))
            .collect();
        let out = linemap::pipeline::run_input(Input::Scans(sim.scans), LoadStats::default(), cfg)
            .expect("pipeline runs");
        (out, truth)
    }

    pub fn config(method: Method, em: EmConfig) -> Config {
        let mut cfg = Config::default();
        cfg.extract.method = method;
        cfg.extract.em = em;
        cfg
    }

    /// The same, with the shared merge's band at most 3 cm: a wide band folds any
    /// polygon finer than about 20 sides on the circle into coarse chords, whatever the
    /// method produced.
    pub fn fine_config(method: Method, em: EmConfig) -> Config {
        let mut cfg = config(method, em);
        cfg.merge.band.max_m = 0.03;
        cfg
    }

    pub fn truth_eval(out: &Output, truth: &[Segment]) -> TruthEval {
        evaluate_truth(
            &out.segments,
            truth,
            Some(&out.map.points),
            &EvalConfig {
                match_angle_deg: 5.0,
                ..EvalConfig::default()
            },
        )
    }
}

#[test]
#[ignore = "exploration: prints figures of both variants on the simulator's worlds"]
fn explore_sim_worlds() {
    use linemap::extract::Method;
    use linemap::synth::World;
    for (world, seed) in [World::Circle, World::Office, World::Hall]
        .into_iter()
        .flat_map(|w| [(w, 1), (w, 2), (w, 3)])
    {
        let (inc, truth) = sim::run(
            world,
            seed,
            &sim::config(Method::Incremental, EmConfig::default()),
        );
        let t = sim::truth_eval(&inc, &truth);
        println!(
            "{world:?} seed {seed} incremental: {} segs err {:.4} cov {:.3} prec {:.3}",
            inc.segments.len(),
            inc.report.error.mean_m,
            t.coverage,
            t.precision
        );
        for distance in [EmDistance::Segment, EmDistance::Line] {
            for sigma in [0.01, 0.03] {
                let em = EmConfig {
                    distance,
                    sigma_m: sigma,
                    ..EmConfig::default()
                };
                let (o, truth) = sim::run(world, seed, &sim::config(Method::Em, em));
                let t = sim::truth_eval(&o, &truth);
                println!(
                    "{world:?} seed {seed} em {distance:?} sigma {sigma}: {} segs err {:.4} cov {:.3} prec {:.3} rounds {} extract {:.2}s",
                    o.segments.len(),
                    o.report.error.mean_m,
                    t.coverage,
                    t.precision,
                    o.report.method_stats["rounds"]
                        .as_array()
                        .map_or(0, Vec::len),
                    o.report.timings_secs.extract
                );
            }
        }
    }
}

/// EM on the simulator's worlds: sigma is the simulator's range noise (1 cm), which is
/// known there; the default (3 cm) is for registered real logs.
fn sim_em() -> EmConfig {
    EmConfig {
        sigma_m: linemap::synth::RANGE_SIGMA_M,
        ..EmConfig::default()
    }
}

/// Protocol for "at a comparable number of segments": the other method runs with its
/// defaults, giving `n` segments at error `e`. EM runs with its BIC penalty scale
/// starting at 1, doubled while EM has more than `n` segments and halved while it has
/// fewer (at most 12 runs), which traces EM's error-versus-segments curve. EM's error at
/// `n` segments is read off that curve: the linear interpolation between the two runs
/// that bracket `n`, or, when the runs do not bracket it, a run within 20 % of `n`. It
/// must be below `e`. Both methods use the 3 cm merge of
/// `sim::fine_config`; the error is Sack & Burgard's mean point-to-segment distance (Fig. 3).
fn assert_em_beats_on_circle(other: linemap::extract::Method) {
    use linemap::extract::Method;
    use linemap::synth::World;
    for seed in [1, 2] {
        let (o, _) = sim::run(
            World::Circle,
            seed,
            &sim::fine_config(other, EmConfig::default()),
        );
        let n_o = o.segments.len() as f64;
        let e_o = o.report.error.mean_m;
        let mut scale = 1.0;
        let mut curve: Vec<(f64, f64)> = Vec::new();
        for _ in 0..12 {
            let cfg = EmConfig {
                penalty_scale: scale,
                ..sim_em()
            };
            let (em, _) = sim::run(World::Circle, seed, &sim::fine_config(Method::Em, cfg));
            let n_em = em.segments.len() as f64;
            println!(
                "circle seed {seed}: {other} {n_o} segments {e_o:.5} m; EM penalty x{scale}: {n_em} segments {:.5} m",
                em.report.error.mean_m
            );
            if em.segments.is_empty() {
                // A penalty this high explains the room by the outlier component alone.
                break;
            }
            assert!(em.report.error.fraction_within > 0.99);
            curve.push((n_em, em.report.error.mean_m));
            let above = curve.iter().any(|c| c.0 >= n_o);
            let below = curve.iter().any(|c| c.0 <= n_o);
            if above && below {
                break;
            }
            scale *= if n_em > n_o { 2.0 } else { 0.5 };
        }
        let hi = curve
            .iter()
            .filter(|c| c.0 >= n_o)
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let lo = curve
            .iter()
            .filter(|c| c.0 <= n_o)
            .max_by(|a, b| a.0.total_cmp(&b.0));
        let e_em = match (lo, hi) {
            (Some(lo), Some(hi)) if hi.0 > lo.0 => {
                lo.1 + (hi.1 - lo.1) * (n_o - lo.0) / (hi.0 - lo.0)
            }
            (Some(c), _) | (_, Some(c)) if (c.0 - n_o).abs() <= 0.2 * n_o => c.1,
            _ => panic!("seed {seed}: no EM run near {n_o} segments: {curve:?}"),
        };
        println!(
            "circle seed {seed}: EM error at {n_o} segments {e_em:.5} m vs {other} {e_o:.5} m"
        );
        assert!(
            e_em < e_o,
            "seed {seed}: EM error {e_em:.5} m at {n_o} segments not below {other}'s {e_o:.5} m"
        );
    }
}

#[test]
fn circle_em_error_below_incremental() {
    assert_em_beats_on_circle(linemap::extract::Method::Incremental);
}

#[test]
fn circle_em_error_below_offline() {
    assert_em_beats_on_circle(linemap::extract::Method::Offline);
}

#[test]
fn office_coverage_and_precision() {
    use linemap::extract::Method;
    use linemap::synth::World;
    for distance in [EmDistance::Segment, EmDistance::Line] {
        for (seed, em) in [(1, sim_em()), (2, EmConfig::default())] {
            let em = EmConfig { distance, ..em };
            let sigma = em.sigma_m;
            let (o, truth) = sim::run(World::Office, seed, &sim::config(Method::Em, em));
            let t = sim::truth_eval(&o, &truth);
            assert!(
                t.coverage >= 0.9,
                "{distance:?} sigma {sigma} seed {seed}: coverage {:.3}",
                t.coverage
            );
            assert!(
                t.precision >= 0.97,
                "{distance:?} sigma {sigma} seed {seed}: precision {:.3}",
                t.precision
            );
            assert!(
                t.segments_per_observed_wall < 2.0,
                "{distance:?}: {:.2} segments per wall",
                t.segments_per_observed_wall
            );
        }
    }
}

/// Issue 10: EM's initial map is built with the run's own incremental and merge settings,
/// not their defaults: with the per-scan extractor asked for segments of at least 2 m,
/// EM starts from fewer lines.
#[test]
fn em_initial_map_uses_the_runs_settings() {
    let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/office.log.gz");
    let init_lines = |cfg: &Config| {
        let out = linemap::run(&path, cfg).expect("builds");
        out.report.method_stats["init_lines"]
            .as_u64()
            .expect("init_lines")
    };
    let mut cfg = Config::default();
    cfg.extract.method = Method::Em;
    let default_lines = init_lines(&cfg);
    cfg.extract.incremental.split_merge.min_length_m = 2.0;
    let long_only = init_lines(&cfg);
    assert!(
        long_only < default_lines,
        "initial lines: {long_only} with 2 m segments, {default_lines} by default"
    );
}
