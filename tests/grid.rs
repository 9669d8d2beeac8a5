//! Integration tests: grid. The dynamic-beam filter against the simulator's per-beam
//! labels, its effect on the incremental map of the hall world, and the real CARMEN logs.

use linemap::Config;
use linemap::grid::{Filtered, GridConfig, filter_dynamic};
use linemap::io::{Input, IoConfig, LoadStats};
use linemap::synth::{Sim, SimOptions, World, simulate, simulate_with};

use crate::support::{assert_success, with_threads};

/// (dynamic returns, dynamic removed, static returns, static removed).
fn confusion(sim: &Sim, f: &Filtered) -> (usize, usize, usize, usize) {
    let mut c = (0, 0, 0, 0);
    for (s, scan) in sim.scans.iter().enumerate() {
        for b in 0..scan.ranges_m.len() {
            if !scan.is_return(b) {
                continue;
            }
            let removed = usize::from(f.dynamic[s][b]);
            if sim.dynamic[s][b] {
                c.0 += 1;
                c.1 += removed;
            } else {
                c.2 += 1;
                c.3 += removed;
            }
        }
    }
    c
}

#[test]
fn hall_with_people_removes_the_people_and_keeps_the_walls() {
    for seed in [1, 2] {
        let sim = simulate(World::Hall, seed);
        let f = filter_dynamic(&sim.scans, &GridConfig::default()).unwrap();
        let (d, d_removed, s, s_removed) = confusion(&sim, &f);
        assert!(
            d > 1000,
            "seed {seed}: the hall has people: {d} dynamic returns"
        );
        let recall = d_removed as f64 / d as f64;
        let false_rate = s_removed as f64 / s as f64;
        eprintln!(
            "hall seed {seed}: removed {d_removed}/{d} dynamic ({:.2} %), {s_removed}/{s} static ({:.3} %)",
            recall * 100.0,
            false_rate * 100.0
        );
        assert!(
            recall >= 0.95,
            "seed {seed}: {d_removed} of {d} dynamic removed"
        );
        assert!(
            false_rate <= 0.01,
            "seed {seed}: {s_removed} of {s} static removed"
        );
        assert_eq!(f.stats.dynamic_beams as usize, d_removed + s_removed);
    }
}

#[test]
fn office_without_people_loses_almost_nothing() {
    let sim = simulate(World::Office, 1);
    assert!(
        sim.dynamic.iter().flatten().all(|d| !d),
        "no people in the office"
    );
    let f = filter_dynamic(&sim.scans, &GridConfig::default()).unwrap();
    eprintln!(
        "office: removed {} of {} returns ({:.3} %)",
        f.stats.dynamic_beams,
        f.stats.returns,
        f.stats.dynamic_fraction * 100.0
    );
    assert!(f.stats.returns > 10_000);
    assert!(
        f.stats.dynamic_fraction <= 0.005,
        "removed {} of {}",
        f.stats.dynamic_beams,
        f.stats.returns
    );
}

#[test]
fn hall_filter_is_identical_for_any_thread_count() {
    let sim = simulate(World::Hall, 3);
    let run = |threads| {
        with_threads(threads, || {
            filter_dynamic(&sim.scans, &GridConfig::default()).unwrap()
        })
    };
    let one = run(1);
    let two = run(2);
    assert_eq!(one.grid, two.grid);
    assert_eq!(one.dynamic, two.dynamic);
    assert_eq!(one.map, two.map);
}

/// Largest distance of a segment from the nearest truth wall, sampled every ~2 cm.
fn distance_from_truth(seg: &linemap::Segment, sim: &Sim) -> f64 {
    let len = (seg.end - seg.start).norm();
    let n = ((len / 0.02).ceil() as usize).max(1);
    (0..=n)
        .map(|k| {
            let p = seg.start + (seg.end - seg.start) * (k as f64 / n as f64);
            sim.truth
                .iter()
                .map(|w| w.distance(&p))
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max)
}

fn hall_map(sim: &Sim, filter: bool) -> Vec<(f64, f64)> {
    let mut cfg = Config::default();
    cfg.extract.method = linemap::Method::Incremental;
    cfg.grid.enabled = filter;
    let out =
        linemap::pipeline::run_input(Input::Scans(sim.scans.clone()), LoadStats::default(), &cfg)
            .expect("the hall pipeline runs");
    assert_eq!(out.report.filter.is_some(), filter);
    out.segments
        .iter()
        .map(|s| (distance_from_truth(s, sim), (s.end - s.start).norm()))
        .collect()
}

#[test]
fn hall_incremental_map_has_no_phantom_walls_with_the_filter() {
    let sim = simulate(World::Hall, 1);
    let on = hall_map(&sim, true);
    let worst = on.iter().map(|d| d.0).fold(0.0, f64::max);
    assert!(!on.is_empty());
    assert!(
        worst <= 0.20,
        "with the filter a segment lies {worst:.3} m from every truth wall"
    );
    // Without the filter the people's trails become segments away from every wall.
    let off = hall_map(&sim, false);
    let phantoms: Vec<_> = off.iter().filter(|d| d.0 > 0.20).collect();
    eprintln!(
        "hall: {} segments with the filter (worst {worst:.3} m); without: {} segments, {} phantoms ({:.1} m)",
        on.len(),
        off.len(),
        phantoms.len(),
        phantoms.iter().map(|d| d.1).sum::<f64>()
    );
    assert!(
        !phantoms.is_empty(),
        "without the filter the people should leave phantom segments"
    );
}

/// Every CARMEN log under ../shared/data: the filter runs, removes a small fraction,
/// and the counts are printed for the table of docs/design/filter.md (`cargo test grid::real -- --nocapture`).
#[test]
fn real_logs_filter_counts() {
    let Some(data) = crate::support::shared_data_or_skip("real_logs_filter_counts") else {
        return;
    };
    let Ok(dirs) = std::fs::read_dir(&data) else {
        return;
    };
    let mut logs: Vec<_> = dirs
        .flatten()
        .flat_map(|d| std::fs::read_dir(d.path()).into_iter().flatten().flatten())
        .map(|e| e.path())
        .filter(|p| {
            let n = p.to_string_lossy();
            n.ends_with(".log") || n.ends_with(".log.gz") || n.ends_with(".carmen")
        })
        .collect();
    logs.sort();
    assert!(!logs.is_empty());
    for path in logs {
        let (input, _) = linemap::io::load(&path, &IoConfig::default()).unwrap();
        let Input::Scans(scans) = input else {
            panic!("{} is a scan log", path.display())
        };
        let f = filter_dynamic(&scans, &GridConfig::default()).unwrap();
        let s = &f.stats;
        eprintln!(
            "{}: {} scans, {} returns, {} dynamic ({:.3} %), grid {}x{} at {} m, {:.3} s",
            path.strip_prefix(&data).unwrap_or(&path).display(),
            scans.len(),
            s.returns,
            s.dynamic_beams,
            s.dynamic_fraction * 100.0,
            s.grid_width_cells,
            s.grid_height_cells,
            s.resolution_m,
            s.time_s
        );
        assert!(s.returns > 10_000, "{}", path.display());
        assert!(
            s.dynamic_beams > 0,
            "{}: real logs have people",
            path.display()
        );
        // No labels here: the bound catches a filter gone wrong. The defaults remove 1-3 %
        // indoors; fr-campus (outdoor: foliage is seen through, cars and people) ~9 %.
        assert!(s.dynamic_fraction < 0.12, "{}", path.display());
    }
}

/// `linemap build hall.log.gz --grid-png --filter-png`: both pictures written, the report
/// carries the filter's figures; with `--no-filter` neither picture nor figures.
#[test]
fn cli_writes_grid_and_filter_pngs() {
    let dir = tempfile::tempdir().unwrap();
    linemap::synth::write_world(World::Hall, 1, dir.path()).unwrap();
    let input = dir.path().join("hall.log.gz");
    let run = |out: &std::path::Path, extra: &[&str]| {
        let res = std::process::Command::new(env!("CARGO_BIN_EXE_linemap"))
            .arg("build")
            .arg(&input)
            .arg("--out-dir")
            .arg(out)
            .args(["--grid-png", "--filter-png", "--quiet"])
            .args(extra)
            .output()
            .unwrap();
        assert_success(&res);
    };
    let on = dir.path().join("on");
    run(&on, &[]);
    let grid = image::open(on.join("hall.incremental.grid.png")).unwrap();
    let filter = image::open(on.join("hall.incremental.filter.png"))
        .unwrap()
        .to_rgb8();
    assert_eq!(
        (grid.width(), grid.height()),
        (filter.width(), filter.height())
    );
    assert!(
        filter.pixels().any(|p| p.0 == [230, 20, 20]),
        "red removed points"
    );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(on.join("hall.incremental.report.json")).unwrap())
            .unwrap();
    assert!(report["filter"]["dynamic_beams"].as_u64().unwrap() > 1000);
    assert!(report["filter"]["dynamic_fraction"].as_f64().unwrap() < 0.2);

    let off = dir.path().join("off");
    run(&off, &["--no-filter"]);
    assert!(!off.join("hall.incremental.grid.png").exists());
    assert!(!off.join("hall.incremental.filter.png").exists());
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(off.join("hall.incremental.report.json")).unwrap())
            .unwrap();
    assert!(report["filter"].is_null());
}

/// Returns of `sim` within 5 cm of one of `walls` (world frame, clean poses), as
/// (scan, beam).
fn returns_near(sim: &Sim, walls: &[linemap::synth::TruthWall]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (s, scan) in sim.scans.iter().enumerate() {
        for b in 0..scan.ranges_m.len() {
            if let Some(p) = scan.endpoint_in_world(b)
                && walls.iter().any(|w| w.distance(&p) < 0.05)
            {
                out.push((s, b));
            }
        }
    }
    out
}

/// The changing hall: a cart parked for the first 40 % of the scans, a glass pane that
/// returns one beam in ten (`linemap synth --world hall --parked 0.4 --glass 0.1`).
const CHANGING_HALL: SimOptions = SimOptions {
    pose_noise_m: 0.0,
    pose_noise_deg: 0.0,
    wall_thickness_m: 0.0,
    glass_return_share: 0.1,
    parked_share: 0.4,
    pose_noise_memory_scans: 0.0,
    max_range_m: 0.0,
};

/// Sack & Burgard: the offline methods can "retrospectively identify measurements as
/// dynamic". A cart that stood in the hall for the first 40 % of the scans and then left is
/// removed, though it was hit in most scans that saw it while it stood; a glass pane that
/// returns one beam in ten stays, though it is seen through nine times in ten.
#[test]
fn changing_hall_the_cart_that_left_goes_and_the_glass_stays() {
    let opts = CHANGING_HALL;
    for seed in [1, 2] {
        let sim = simulate_with(World::Hall, seed, &opts);
        let f = filter_dynamic(&sim.scans, &GridConfig::default()).unwrap();
        let cart = returns_near(&sim, &linemap::synth::parked_walls(World::Hall));
        let glass = returns_near(&sim, &linemap::synth::glass_walls(World::Hall));
        let removed = |v: &[(usize, usize)]| v.iter().filter(|&&(s, b)| f.dynamic[s][b]).count();
        let (cart_removed, glass_removed) = (removed(&cart), removed(&glass));
        let (d, d_removed, s, s_removed) = confusion(&sim, &f);
        eprintln!(
            "changing hall seed {seed}: cart {cart_removed}/{} removed, glass {glass_removed}/{} removed; \
             all dynamic {d_removed}/{d}, static {s_removed}/{s}; {} transient cells, {} persistent",
            cart.len(),
            glass.len(),
            f.stats.transient_cells,
            f.stats.persistent_cells
        );
        assert!(cart.len() > 500 && glass.len() > 300);
        assert!(
            cart_removed as f64 >= 0.95 * cart.len() as f64,
            "seed {seed}: {cart_removed} of {} cart returns removed",
            cart.len()
        );
        assert!(
            glass_removed as f64 <= 0.25 * glass.len() as f64,
            "seed {seed}: {glass_removed} of {} glass returns removed",
            glass.len()
        );
        assert!(d_removed as f64 >= 0.95 * d as f64, "seed {seed}");
        assert!(s_removed as f64 <= 0.01 * s as f64, "seed {seed}");
    }
    // Without the evidence over time (one epoch), the cart stays and the glass goes: the
    // test above is about that evidence.
    let sim = simulate_with(World::Hall, 1, &opts);
    let one = GridConfig {
        epochs: 1,
        ..GridConfig::default()
    };
    let f = filter_dynamic(&sim.scans, &one).unwrap();
    let cart = returns_near(&sim, &linemap::synth::parked_walls(World::Hall));
    let glass = returns_near(&sim, &linemap::synth::glass_walls(World::Hall));
    let removed = |v: &[(usize, usize)]| v.iter().filter(|&&(s, b)| f.dynamic[s][b]).count();
    eprintln!(
        "one epoch: cart {}/{} removed, glass {}/{} removed",
        removed(&cart),
        cart.len(),
        removed(&glass),
        glass.len()
    );
    assert!(removed(&cart) * 2 < cart.len());
    assert!(removed(&glass) * 2 > glass.len());
}

/// Share of the length of `walls` within 5 cm and 5 degrees of a segment of `segments`,
/// sampled every 2 cm.
fn covered_share(segments: &[linemap::Segment], walls: &[linemap::synth::TruthWall]) -> f64 {
    let (mut covered, mut total) = (0usize, 0usize);
    for w in walls {
        let d = w.end - w.start;
        let n = (d.norm() / 0.02).ceil().max(1.0) as usize;
        for k in 0..=n {
            let p = w.start + d * (k as f64 / n as f64);
            total += 1;
            covered += usize::from(segments.iter().any(|s| {
                let u = s.end - s.start;
                let sin = (u.perp(&d) / (u.norm() * d.norm())).abs();
                sin < 5f64.to_radians().sin()
                    && linemap::geom::point_segment_distance(&p, &s.start, &s.end) < 0.05
            }));
        }
    }
    covered as f64 / total.max(1) as f64
}

/// Issue 10, must show: in the map of the changing hall the glass pane is a wall and the cart
/// that left is not, for the global methods (Hough and EM see the pane's sparse returns
/// across all scans). The per-scan method cannot see the pane: one return in ten is never
/// two neighbouring beams on a line, so split-and-merge finds no segment there; that is
/// printed, not asserted.
#[test]
fn changing_hall_maps_have_the_glass_and_not_the_cart() {
    let opts = CHANGING_HALL;
    let glass = linemap::synth::glass_walls(World::Hall);
    let cart = linemap::synth::parked_walls(World::Hall);
    for (seed, method) in [1, 2].into_iter().flat_map(|seed| {
        [
            linemap::Method::Incremental,
            linemap::Method::Offline,
            linemap::Method::Em,
        ]
        .map(|m| (seed, m))
    }) {
        let sim = simulate_with(World::Hall, seed, &opts);

        let mut cfg = Config::default();
        cfg.extract.method = method;
        let out = linemap::pipeline::run_input(
            Input::Scans(sim.scans.clone()),
            LoadStats::default(),
            &cfg,
        )
        .expect("the changing hall builds");
        let (g, c) = (
            covered_share(&out.segments, &glass),
            covered_share(&out.segments, &cart),
        );
        eprintln!(
            "changing hall seed {seed} {method}: glass {:.0} % covered, cart {:.0} % covered, {} segments",
            g * 100.0,
            c * 100.0,
            out.segments.len()
        );
        assert!(
            c <= 0.05,
            "{method}: the cart that left is in the map ({c:.2})"
        );
        if method != linemap::Method::Incremental {
            assert!(
                g >= 0.8,
                "{method}: the glass pane is not in the map ({g:.2})"
            );
        }
    }
}
