//! Integration tests: the whole pipeline on simulated worlds, against their truth.

use crate::support::with_threads;
use linemap::eval::{EvalConfig, evaluate_truth};
use linemap::io::{Input, LoadStats};
use linemap::segment::segment_between;
use linemap::synth::{World, simulate};
use linemap::{Config, Method, Segment};

/// Runs `method` on a simulated world; returns the output and the truth as segments.
pub fn run_sim(world: World, seed: u64, cfg: &Config) -> (linemap::Output, Vec<Segment>) {
    let sim = simulate(world, seed);
    let truth = sim
        .truth
        .iter()
        .map(|w| segment_between(w.start, w.end))
        .collect();
    let out = linemap::pipeline::run_input(Input::Scans(sim.scans), LoadStats::default(), cfg)
        .expect("pipeline runs");
    (out, truth)
}

fn config(method: Method) -> Config {
    let mut cfg = Config::default();
    cfg.extract.method = method;
    cfg
}

/// Issue 2, must show: on the office world without people every observed truth wall
/// longer than 1 m has an extracted segment within 5 cm and 5 degrees over at least
/// 90 % of its observed length, no extracted segment lies farther than 10 cm from a
/// truth wall, and there are fewer than 2 segments per truth wall on average.
#[test]
fn incremental_office_matches_truth() {
    let (out, truth) = run_sim(World::Office, 1, &config(Method::Incremental));
    let cfg = EvalConfig {
        match_angle_deg: 5.0,
        ..EvalConfig::default()
    };
    let e = evaluate_truth(&out.segments, &truth, Some(&out.map.points), &cfg);
    eprintln!(
        "office/incremental: {} segments, coverage {:.3}, precision {:.3}, {:.2} segments/wall, max dist {:.3} m",
        e.segments, e.coverage, e.precision, e.segments_per_observed_wall, e.max_segment_distance_m
    );
    for w in &e.walls {
        // Observed: at least 0.5 m of it seen (a segment needs 0.4 m, Nguyen et al.'s MinLength).
        if w.length_m > 1.0 && w.observed_m >= 0.5 {
            assert!(
                w.coverage() >= 0.9,
                "truth wall {} ({:.2} m, {:.2} m observed) covered {:.3}",
                w.wall,
                w.length_m,
                w.observed_m,
                w.coverage()
            );
        }
    }
    for (i, d) in e.segment_max_distance_m.iter().enumerate() {
        assert!(
            *d <= 0.10,
            "segment {i} {:?} lies {d:.3} m from the truth",
            out.segments[i]
        );
    }
    assert!(
        e.segments_per_observed_wall < 2.0,
        "{:.2} segments per observed wall",
        e.segments_per_observed_wall
    );
}

/// The map does not depend on the number of threads.
#[test]
fn incremental_is_thread_count_independent() {
    let cfg = config(Method::Incremental);
    let run = |threads| with_threads(threads, || run_sim(World::Office, 3, &cfg).0.segments);
    assert_eq!(run(1), run(2));
}

/// Issue 2, must show: every CARMEN log in ../shared/data loads and builds a map with
/// the incremental method (filter on); the map explains its points (Sack & Burgard's error).
#[test]
fn every_shared_log_builds_an_incremental_map() {
    let Some(data) =
        crate::support::shared_data_or_skip("every_shared_log_builds_an_incremental_map")
    else {
        return;
    };
    let mut logs: Vec<std::path::PathBuf> = std::fs::read_dir(data)
        .expect("../shared/data is readable")
        .flatten()
        .filter(|e| e.path().is_dir())
        .flat_map(|d| std::fs::read_dir(d.path()).unwrap().flatten())
        .map(|e| e.path())
        .filter(|p| {
            let n = p.to_string_lossy();
            n.ends_with(".log") || n.ends_with(".log.gz")
        })
        .collect();
    logs.sort();
    assert!(logs.len() >= 14, "found only {} logs", logs.len());
    let cfg = config(Method::Incremental);
    for log in &logs {
        let out = linemap::run(log, &cfg).unwrap_or_else(|e| panic!("{}: {e}", log.display()));
        let r = &out.report;
        eprintln!(
            "{}: {} points, {} segments, error {:.2} cm, within 1 m {:.3}, {:.2} s",
            log.display(),
            r.points,
            r.segments.count,
            r.error.mean_m * 100.0,
            r.error.fraction_within,
            r.timings_secs.total
        );
        if std::env::var_os("LINEMAP_NO_ASSERT").is_some() {
            continue;
        }
        assert!(
            r.segments.count >= 20,
            "{}: {} segments",
            log.display(),
            r.segments.count
        );
        assert!(
            (r.segments.count as u64) * 50 < r.points,
            "{}: a segment per {} points is no simplification",
            log.display(),
            r.points / r.segments.count as u64
        );
        assert!(
            r.error.mean_m < 0.15,
            "{}: error {} m",
            log.display(),
            r.error.mean_m
        );
        assert!(
            r.error.fraction_within > 0.75,
            "{}: only {:.3} of the points within 1 m of a segment (sparse long-range returns form no segment)",
            log.display(),
            r.error.fraction_within
        );
    }
}

/// Issue 31, the jamb: a wall along y = 0 from x = 0 to 5 m (5 mm noise) and a face
/// along x = 4.8 m from y = 0.1 to 0.6 m. Every method that reads plain points keeps the
/// wall to within 3 cm of x = 5 m (the corner step used to cut it at the face, dropping
/// the 0.2 m past it), and the face reaches down to the wall.
#[test]
fn a_wall_running_past_a_jamb_keeps_its_end() {
    use linemap::PointMap;
    use linemap::geom::Point2;
    // Seeded noise of about +-5 mm.
    let mut rng = linemap::scan_lines::Rng::new(12345);
    let mut noise = || (rng.unit() - 0.5) * 0.01;
    let mut points: Vec<Point2> = (0..=500)
        .map(|i| Point2::new(i as f64 * 0.01, noise()))
        .collect();
    points.extend((0..=50).map(|i| Point2::new(4.8 + noise(), 0.1 + i as f64 * 0.01)));
    for method in [Method::Offline, Method::Em] {
        let map = PointMap {
            points: points.clone(),
            scans: Vec::new(),
        };
        let out =
            linemap::pipeline::run_input(Input::Points(map), LoadStats::default(), &config(method))
                .expect("pipeline runs");
        let wall = out
            .segments
            .iter()
            .find(|s| s.length() > 4.0)
            .unwrap_or_else(|| panic!("{method:?}: no wall in {:?}", out.segments));
        let far = wall.start.x.max(wall.end.x);
        assert!(
            (far - 5.0).abs() < 0.03,
            "{method:?}: the wall ends at x = {far}"
        );
        let face = out
            .segments
            .iter()
            .find(|s| (s.start.x - 4.8).abs() < 0.03 && (s.end.x - 4.8).abs() < 0.03)
            .unwrap_or_else(|| panic!("{method:?}: no face in {:?}", out.segments));
        let low = face.start.y.min(face.end.y);
        assert!(low.abs() < 0.03, "{method:?}: the face stops at y = {low}");
    }
}
