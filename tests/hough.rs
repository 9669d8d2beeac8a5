//! Integration tests: the offline Hough method on hand-built worlds with known truth.

use crate::support::with_threads;
use linemap::config::Config;
use linemap::eval::{EvalConfig, TruthEval, evaluate_truth};
use linemap::extract::{LineExtractor, Method, MethodStats};
use linemap::geom::{Line, Point2};
use linemap::io::{Input, LoadStats};
use linemap::pipeline::run_input;
use linemap::scan::{NO_RETURN, Pose2, Scan};
use linemap::segment::segment_between;
use linemap::{PointMap, Segment};

/// SplitMix64 for seeded noise.
struct Rng(u64);

impl Rng {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Approximately normal (sum of 4 uniforms), unit variance.
    fn gauss(&mut self) -> f64 {
        let s: f64 = (0..4).map(|_| self.next_f64()).sum();
        (s - 2.0) * 3.0f64.sqrt()
    }
}

type Wall = ((f64, f64), (f64, f64));

/// A room of 10 x 6 m: outer walls, an inner wall at x = 5 with a 0.9 m door, and a
/// 1 x 0.6 m cupboard.
fn office_walls() -> Vec<Wall> {
    vec![
        ((0.0, 0.0), (10.0, 0.0)),
        ((10.0, 0.0), (10.0, 6.0)),
        ((10.0, 6.0), (0.0, 6.0)),
        ((0.0, 6.0), (0.0, 0.0)),
        // Inner wall with a door from y = 2.5 to 3.4.
        ((5.0, 0.0), (5.0, 2.5)),
        ((5.0, 3.4), (5.0, 6.0)),
        // Cupboard.
        ((7.5, 4.5), (8.5, 4.5)),
        ((8.5, 4.5), (8.5, 5.1)),
        ((8.5, 5.1), (7.5, 5.1)),
        ((7.5, 5.1), (7.5, 4.5)),
    ]
}

fn raycast(walls: &[Wall], o: Point2, dir: f64, max_range: f64) -> Option<f64> {
    let d = Point2::new(dir.cos(), dir.sin()) - Point2::origin();
    let mut best: Option<f64> = None;
    for &((ax, ay), (bx, by)) in walls {
        let a = Point2::new(ax, ay);
        let e = Point2::new(bx, by) - a;
        let den = d.x * e.y - d.y * e.x;
        if den.abs() < 1e-12 {
            continue;
        }
        let w = a - o;
        let t = (w.x * e.y - w.y * e.x) / den;
        let u = (w.x * d.y - w.y * d.x) / den;
        if t > 1e-6 && (0.0..=1.0).contains(&u) && t <= max_range && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    }
    best
}

/// Scans along a loop through both rooms: 360 beams over 180°, σ = 1 cm range noise.
fn simulate(walls: &[Wall], seed: u64) -> Vec<Scan> {
    let mut rng = Rng(seed);
    let mut poses = Vec::new();
    let waypoints: [(f64, f64); 7] = [
        (1.5, 1.5),
        (3.5, 2.0),
        (6.5, 3.0),
        (8.5, 2.0),
        (6.5, 1.2),
        (3.0, 4.5),
        (1.5, 3.5),
    ];
    for w in waypoints.windows(2) {
        let (a, b) = (w[0], w[1]);
        let heading = (b.1 - a.1).atan2(b.0 - a.0);
        for i in 0..12 {
            let f = i as f64 / 12.0;
            poses.push(Pose2 {
                x_m: a.0 + (b.0 - a.0) * f,
                y_m: a.1 + (b.1 - a.1) * f,
                theta_rad: heading
                    + if i % 2 == 0 {
                        0.0
                    } else {
                        std::f64::consts::PI
                    },
            });
        }
    }
    poses
        .into_iter()
        .enumerate()
        .map(|(k, pose)| {
            let angle_min = -std::f64::consts::FRAC_PI_2;
            let inc = std::f64::consts::PI / 360.0;
            let ranges = (0..360)
                .map(|i| {
                    let dir = pose.theta_rad + angle_min + i as f64 * inc;
                    match raycast(walls, pose.origin(), dir, 30.0) {
                        Some(r) => (r + 0.01 * rng.gauss()) as f32,
                        None => NO_RETURN,
                    }
                })
                .collect();
            Scan {
                stamp_s: k as f64,
                world_from_sensor: pose,
                angle_min_rad: angle_min,
                angle_increment_rad: inc,
                ranges_m: ranges,
            }
        })
        .collect()
}

fn truth(walls: &[Wall]) -> Vec<Segment> {
    walls
        .iter()
        .map(|&((ax, ay), (bx, by))| segment_between(Point2::new(ax, ay), Point2::new(bx, by)))
        .collect()
}

fn config(method: Method) -> Config {
    let mut cfg = Config::default();
    cfg.extract.method = method;
    cfg
}

fn run(scans: Vec<Scan>, cfg: &Config) -> linemap::Output {
    run_input(Input::Scans(scans), LoadStats::default(), cfg).expect("pipeline runs")
}

fn judge(out: &linemap::Output, walls: &[Wall]) -> TruthEval {
    let cfg = EvalConfig {
        match_angle_deg: 5.0,
        ..EvalConfig::default()
    };
    evaluate_truth(&out.segments, &truth(walls), Some(&out.map.points), &cfg)
}

#[test]
fn offline_recovers_the_office_room_against_truth() {
    let walls = office_walls();
    let out = run(simulate(&walls, 11), &config(Method::Offline));
    let e = judge(&out, &walls);
    assert!(e.observed_walls >= 8, "{e:#?}");
    assert!(e.coverage >= 0.95, "coverage {} {e:#?}", e.coverage);
    assert!(e.precision >= 0.98, "precision {} {e:#?}", e.precision);
    assert!(
        e.segments_per_observed_wall <= 1.5,
        "segments per wall {} {e:#?}",
        e.segments_per_observed_wall
    );
    // The door stays open: no segment crosses the gap at x = 5.
    for s in &out.segments {
        if (s.start.x - 5.0).abs() < 0.1 && (s.end.x - 5.0).abs() < 0.1 {
            let (y0, y1) = (s.start.y.min(s.end.y), s.start.y.max(s.end.y));
            assert!(y1 <= 2.6 || y0 >= 3.3, "segment bridges the door: {s:?}");
        }
    }
}

#[test]
fn offline_needs_no_more_segments_per_wall_than_incremental() {
    let walls = office_walls();
    let scans = simulate(&walls, 12);
    let off = judge(&run(scans.clone(), &config(Method::Offline)), &walls);
    let inc = judge(&run(scans, &config(Method::Incremental)), &walls);
    assert!(
        off.segments_per_observed_wall <= inc.segments_per_observed_wall,
        "offline {} vs incremental {}",
        off.segments_per_observed_wall,
        inc.segments_per_observed_wall
    );
}

#[test]
fn offline_output_does_not_depend_on_thread_count() {
    let walls = office_walls();
    let scans = simulate(&walls, 13);
    let cfg = config(Method::Offline);
    let in_pool = |n: usize| with_threads(n, || run(scans.clone(), &cfg).segments);
    let one = in_pool(1);
    let two = in_pool(2);
    let three = in_pool(3);
    assert!(!one.is_empty());
    assert_eq!(one, two);
    assert_eq!(one, three);
}

#[test]
fn normals_and_full_voting_agree_on_quality() {
    let walls = office_walls();
    let scans = simulate(&walls, 14);
    let mut full = config(Method::Offline);
    full.extract.offline.use_normals = false;
    let with = run(scans.clone(), &config(Method::Offline));
    let without = run(scans, &full);
    assert_eq!(with.report.method_stats["normals_used"], true);
    assert_eq!(without.report.method_stats["normals_used"], false);
    let votes = |o: &linemap::Output| o.report.method_stats["votes"].as_u64().unwrap();
    // The normal window (±3° of 180°) cuts the votes by an order of magnitude.
    assert!(
        votes(&with) * 8 < votes(&without),
        "{} vs {}",
        votes(&with),
        votes(&without)
    );
    let (a, b) = (judge(&with, &walls), judge(&without, &walls));
    assert!(
        a.coverage >= 0.95 && b.coverage >= 0.95,
        "{} {}",
        a.coverage,
        b.coverage
    );
    assert!(
        a.precision >= 0.98 && b.precision >= 0.98,
        "{} {}",
        a.precision,
        b.precision
    );
}

/// Plain points (no scan structure): the method still runs (every point votes in every
/// row), and the order of the points does not matter.
#[test]
fn plain_points_in_any_order_give_the_same_walls() {
    let walls = office_walls();
    let map = PointMap::from_scans(&simulate(&walls, 15), |_, _| true);
    let mut points = map.points.clone();
    let cfg = linemap::extract::hough::HoughConfig::default();
    let extract = |pts: Vec<Point2>| {
        let mut segs = cfg
            .extract(
                &PointMap {
                    points: pts,
                    scans: Vec::new(),
                },
                &mut MethodStats::new(),
            )
            .expect("extracts");
        linemap::segment::sort_segments(&mut segs);
        segs
    };
    let a = extract(points.clone());
    // A fixed permutation: reverse, then interleave halves.
    points.reverse();
    let half = points.len() / 2;
    let shuffled: Vec<Point2> = (0..points.len())
        .map(|i| {
            if i % 2 == 0 {
                points[i / 2]
            } else {
                points[half + i / 2]
            }
        })
        .collect();
    assert_eq!(shuffled.len(), points.len());
    let b = extract(shuffled);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert!(
            (x.start - y.start).norm() < 1e-9 && (x.end - y.end).norm() < 1e-9,
            "{x:?} {y:?}"
        );
        assert_eq!(x.support, y.support);
    }
    let e = evaluate_truth(
        &a,
        &truth(&walls),
        Some(&map.points),
        &EvalConfig {
            match_angle_deg: 5.0,
            ..EvalConfig::default()
        },
    );
    assert!(e.coverage >= 0.9, "{e:#?}");
}

/// `n` points along `line` from -`half_m` to +`half_m`, with 1 cm Gaussian noise across.
fn noisy_wall(line: &Line, half_m: f64, n: usize, seed: u64) -> Vec<Point2> {
    let mut rng = Rng(seed);
    (0..n)
        .map(|i| {
            line.point_at(-half_m + 2.0 * half_m * i as f64 / (n - 1) as f64)
                + line.normal() * (0.01 * rng.gauss())
        })
        .collect()
}

/// The offline method's best-supported segment of plain `points`.
fn longest_segment(cfg: &linemap::extract::hough::HoughConfig, points: Vec<Point2>) -> Segment {
    cfg.extract(
        &PointMap {
            points,
            scans: Vec::new(),
        },
        &mut MethodStats::new(),
    )
    .expect("extracts")
    .into_iter()
    .max_by_key(|s| s.support)
    .expect("a segment")
}

/// Every segment's points lie within the inlier band of its line, and each segment's
/// line is the TLS line of its points (the refit, not the accumulator cell).
#[test]
fn segment_lines_are_refitted_not_quantised() {
    // One oblique 12 m wall: a cell line (0.5°) would be 5 cm off at its ends.
    let cfg = linemap::extract::hough::HoughConfig::default();
    let main = longest_segment(&cfg, noisy_wall(&Line::new(3.0, 0.3), 6.0, 3000, 5));
    assert!(main.support >= 2950, "{main:?}");
    assert!((main.length() - 12.0).abs() < 0.1, "{main:?}");
    assert!(
        linemap::geom::line_angle_between(main.line.alpha_rad, 0.3) < 0.002,
        "{main:?}"
    );
    assert!((main.line.r_m - 3.0).abs() < 0.005, "{main:?}");

    // Issue 10: a test that fails when the refit is taken out. A 40 m wall at an angle
    // just short of an angle-bin boundary: the cell line is 0.25-0.5 degrees off, 9-17 cm
    // at the wall's ends, so the band collected once around it holds only the middle
    // of the wall; the refits re-collect it around the fitted line and hold more.
    let long = noisy_wall(&Line::new(2.0, 17.499f64.to_radians()), 20.0, 10_000, 9);
    let longest = |cfg: &linemap::extract::hough::HoughConfig| longest_segment(cfg, long.clone());
    let with = longest(&cfg);
    let without = longest(&linemap::extract::hough::HoughConfig {
        refine_iterations: 0,
        ..cfg
    });
    eprintln!(
        "40 m wall: with the refit {} points, {:.2} m; without {} points, {:.2} m",
        with.support,
        with.length(),
        without.support,
        without.length()
    );
    // Measured: 7,614 points (30.5 m) with the three refits, 5,691 (29.8 m) without.
    assert!(
        with.support >= 7000 && 10 * with.support >= 12 * without.support,
        "the refits should hold a fifth more of the wall than one band: {with:?} vs {without:?}"
    );
}

/// The simulator's world, run through the whole pipeline with `method`.
fn run_world(
    world: linemap::synth::World,
    seed: u64,
    cfg: &Config,
) -> (linemap::Output, Vec<Segment>) {
    let sim = linemap::synth::simulate(world, seed);
    let truth = sim
        .truth
        .iter()
        .map(|w| segment_between(w.start, w.end))
        .collect();
    (run(sim.scans, cfg), truth)
}

fn judge_truth(out: &linemap::Output, truth: &[Segment]) -> TruthEval {
    let cfg = EvalConfig {
        match_angle_deg: 5.0,
        ..EvalConfig::default()
    };
    evaluate_truth(&out.segments, truth, Some(&out.map.points), &cfg)
}

/// Issue 4, must show: on the simulator's office world (no people) the offline map covers
/// at least 95 % of the observed truth length by segments within 5 cm and 5 degrees, at
/// least 98 % of the extracted length lies within 5 cm of a truth wall, at most 1.5
/// segments per observed truth wall, and fewer segments per wall than the incremental
/// method on the same world.
#[test]
fn offline_office_world_against_truth_and_incremental() {
    use linemap::synth::World;
    for seed in [1, 2] {
        let (off, truth) = run_world(World::Office, seed, &config(Method::Offline));
        let (inc, _) = run_world(World::Office, seed, &config(Method::Incremental));
        let e = judge_truth(&off, &truth);
        let i = judge_truth(&inc, &truth);
        eprintln!(
            "office seed {seed}: offline {} segments, coverage {:.4}, precision {:.4}, {:.3} segments/wall; \
             incremental {} segments, coverage {:.4}, precision {:.4}, {:.3} segments/wall",
            e.segments,
            e.coverage,
            e.precision,
            e.segments_per_observed_wall,
            i.segments,
            i.coverage,
            i.precision,
            i.segments_per_observed_wall
        );
        assert!(e.observed_walls > 10, "{e:#?}");
        assert!(
            e.coverage >= 0.95,
            "seed {seed}: coverage {:.4}",
            e.coverage
        );
        assert!(
            e.precision >= 0.98,
            "seed {seed}: precision {:.4}",
            e.precision
        );
        assert!(
            e.segments_per_observed_wall <= 1.5,
            "seed {seed}: {:.3} segments per observed wall",
            e.segments_per_observed_wall
        );
        assert!(
            e.segments_per_observed_wall < i.segments_per_observed_wall,
            "seed {seed}: offline {:.3} vs incremental {:.3} segments per wall",
            e.segments_per_observed_wall,
            i.segments_per_observed_wall
        );
    }
}

/// The offline map of a simulated world does not depend on the number of threads.
#[test]
fn offline_office_world_is_thread_count_independent() {
    let cfg = config(Method::Offline);
    let segments = |threads| {
        with_threads(threads, || {
            run_world(linemap::synth::World::Office, 3, &cfg).0.segments
        })
    };
    let one = segments(1);
    assert!(!one.is_empty());
    assert_eq!(one, segments(2));
}

/// Incremental and offline side by side on every CARMEN log in ../shared/data: points,
/// segments, Sack & Burgard's mean error and extraction time. Prints a Markdown table; slow, so
/// ignored by default: `cargo test compare_methods_on_shared_logs -- --ignored --nocapture`.
#[test]
#[ignore]
fn compare_methods_on_shared_logs() {
    let Some(data) = crate::support::shared_data_or_skip("compare_methods_on_shared_logs") else {
        return;
    };
    let Ok(dirs) = std::fs::read_dir(&data) else {
        return;
    };
    let mut logs: Vec<std::path::PathBuf> = dirs
        .flatten()
        .flat_map(|d| std::fs::read_dir(d.path()).into_iter().flatten().flatten())
        .map(|f| f.path())
        .filter(|p| {
            let n = p.to_string_lossy();
            n.ends_with(".log") || n.ends_with(".log.gz")
        })
        .collect();
    logs.sort();
    println!("| log | points | method | segments | mean error cm | extract s | total s |");
    println!("|---|---:|---|---:|---:|---:|---:|");
    for log in &logs {
        for method in [Method::Incremental, Method::Offline] {
            let name = log
                .parent()
                .and_then(|p| p.file_name())
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            match linemap::run(log, &config(method)) {
                Ok(out) => println!(
                    "| {name} | {} | {method} | {} | {:.2} | {:.2} | {:.2} |",
                    out.report.points,
                    out.segments.len(),
                    out.report.error.mean_m * 100.0,
                    out.report.timings_secs.extract,
                    out.report.timings_secs.total
                ),
                Err(e) => println!("| {name} | - | {method} | error: {e} | | | |"),
            }
        }
    }
}
