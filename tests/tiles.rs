//! Issue 30: one map built in tiles (`build --tile-size`, `tiles.size_m`) and stitched.
//! The tile filter is the whole map's filter, a tiled map is the whole map's up to the
//! seams, and `plan` + `run-task` + `stitch` give `build --tile-size`'s bytes.

use std::path::{Path, PathBuf};
use std::process::Command;

use linemap::eval::{EvalConfig, duplicates, evaluate_truth, read_line_map};
use linemap::{Config, Method, Output};

use crate::support::shared_file_or_skip;

fn repo(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn config(method: Method, tile_m: Option<f64>) -> Config {
    let mut cfg = Config::default();
    cfg.extract.method = method;
    cfg.tiles.size_m = tile_m;
    cfg
}

fn linemap(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_linemap"))
        .args(args)
        .output()
        .expect("runs linemap")
}

/// Every tile filters the beams that cross it, and a return ending in a tile is
/// classified as in the whole map: the tiles' static points are the whole map's (the
/// hall, where people walk, so the filter removes something), and their dynamic counts
/// add up to the whole filter's.
#[test]
fn the_tiles_filter_as_the_whole_map_does() {
    let log = repo("data/hall.log.gz");
    let whole = linemap::run(&log, &config(Method::Incremental, None)).expect("builds");
    let tiled = linemap::run(&log, &config(Method::Incremental, Some(7.0))).expect("builds");
    let f = whole.report.filter.as_ref().expect("filtered");
    let t = tiled.report.tiles.as_ref().expect("tiled");
    assert!(t.tiles >= 4, "{} tiles", t.tiles);
    assert!(
        f.dynamic_beams > 100,
        "the hall's people: {}",
        f.dynamic_beams
    );
    assert_eq!(t.dynamic_beams, f.dynamic_beams);
    assert_eq!(t.returns, f.returns);
    // The same points: the tiles keep them as f32 offsets from their corner (within a
    // micrometre), in tile order, so compare counts and coordinate sums.
    assert_eq!(whole.map.points.len(), tiled.map.points.len());
    let sum = |o: &Output| {
        o.map
            .points
            .iter()
            .fold((0.0, 0.0), |(x, y), p| (x + p.x, y + p.y))
    };
    let (a, b) = (sum(&whole), sum(&tiled));
    let n = whole.map.points.len() as f64;
    assert!(
        (a.0 - b.0).abs() < 1e-5 * n && (a.1 - b.1).abs() < 1e-5 * n,
        "{a:?} {b:?}"
    );
}

/// A tiled map scored against the whole map: segment count, per-point error, the
/// duplicated share (points), and on a blurred world with truth, coverage and precision.
struct Versus {
    segments: (usize, usize),
    error_m: (f64, f64),
    duplicated: (f64, f64),
}

fn versus(log: &Path, method: Method, tile_m: f64) -> (Output, Output, Versus) {
    let whole = linemap::run(log, &config(method, None)).expect("builds whole");
    let tiled = linemap::run(log, &config(method, Some(tile_m))).expect("builds in tiles");
    let dup = |o: &Output| duplicates(&o.segments, &EvalConfig::default()).share * 100.0;
    let v = Versus {
        segments: (whole.segments.len(), tiled.segments.len()),
        error_m: (whole.report.error.mean_m, tiled.report.error.mean_m),
        duplicated: (dup(&whole), dup(&tiled)),
    };
    (whole, tiled, v)
}

/// The blurred hall in 10 m tiles, every method: coverage and precision within 1 % of the
/// whole map's (issue 30), against the truth walls.
#[test]
fn the_blurred_hall_in_tiles_keeps_coverage_and_precision() {
    let log = repo("data/hall-blur.log.gz");
    let (_, truth) = read_line_map(&repo("data/hall-blur.truth.json"), u64::MAX).expect("truth");
    for method in [Method::Incremental, Method::Offline, Method::Em] {
        let (whole, tiled, v) = versus(&log, method, 10.0);
        let score = |o: &Output| {
            evaluate_truth(
                &o.segments,
                &truth,
                Some(&o.map.points),
                &EvalConfig::default(),
            )
        };
        let (a, b) = (score(&whole), score(&tiled));
        assert!(tiled.report.tiles.as_ref().is_some_and(|t| t.tiles >= 4));
        assert!(
            (a.coverage - b.coverage).abs() <= 0.01 && (a.precision - b.precision).abs() <= 0.01,
            "{method}: coverage {:.4} -> {:.4}, precision {:.4} -> {:.4}; segments {:?}",
            a.coverage,
            b.coverage,
            a.precision,
            b.precision,
            v.segments
        );
    }
}

/// Without the stitch's merge a wall crossing a seam stays two segments: on the hall in
/// 5 m tiles the clipped pieces outnumber the stitched map's segments.
#[test]
fn the_stitch_joins_walls_cut_at_seams() {
    let log = repo("data/hall.log.gz");
    let tiled = linemap::run(&log, &config(Method::Incremental, Some(5.0))).expect("builds");
    let t = tiled.report.tiles.as_ref().expect("tiled");
    let whole = linemap::run(&log, &config(Method::Incremental, None)).expect("builds");
    assert!(
        t.segments_clipped as f64 >= 1.3 * tiled.segments.len() as f64,
        "{} clipped pieces, {} segments",
        t.segments_clipped,
        tiled.segments.len()
    );
    let (a, b) = (whole.segments.len() as f64, tiled.segments.len() as f64);
    assert!((b - a).abs() <= 0.1 * a, "whole {a}, tiled {b}");
}

/// fr079 in 20 m tiles (issue 30's check), the incremental method: segment count and
/// per-point error within 2 % of the whole map, duplicated share no higher by more than
/// 0.5 points. (The offline and EM figures are in docs/tiles.md: the offline method's
/// segment count and EM's error are not within 2 %.)
#[test]
fn fr079_in_20_m_tiles_is_the_whole_map() {
    let Some(log) = shared_file_or_skip(
        "fr079_in_20_m_tiles_is_the_whole_map",
        "fr079-gfs/freiburg-079-corrected.log.gz",
    ) else {
        return;
    };
    let (_, _, v) = versus(&log, Method::Incremental, 20.0);
    let rel = |(a, b): (f64, f64)| (b - a).abs() / a;
    assert!(
        rel((v.segments.0 as f64, v.segments.1 as f64)) <= 0.02,
        "segments {:?}",
        v.segments
    );
    assert!(rel(v.error_m) <= 0.02, "error {:?}", v.error_m);
    assert!(
        v.duplicated.1 <= v.duplicated.0 + 0.5,
        "duplicated % {:?}",
        v.duplicated
    );
}

/// The figures of docs/tiles.md: fr079 whole and in 20 m tiles, every method.
/// `cargo test --release --test integration tiles::tile_table -- --ignored --nocapture`
#[test]
#[ignore]
fn tile_table() {
    let Some(log) = shared_file_or_skip("tile_table", "fr079-gfs/freiburg-079-corrected.log.gz")
    else {
        return;
    };
    println!(
        "| method | segments whole / tiles | error cm whole / tiles | duplicated % whole / tiles | time s whole / tiles |"
    );
    println!("|---|---:|---:|---:|---:|");
    for method in [Method::Incremental, Method::Offline, Method::Em] {
        let (w, t, v) = versus(&log, method, 20.0);
        println!(
            "| {method} | {} / {} | {:.2} / {:.2} | {:.2} / {:.2} | {:.2} / {:.2} |",
            v.segments.0,
            v.segments.1,
            v.error_m.0 * 100.0,
            v.error_m.1 * 100.0,
            v.duplicated.0,
            v.duplicated.1,
            w.report.timings_secs.total,
            t.report.timings_secs.total
        );
    }
}

/// `linemap plan --tile-size` + `run-task` for every tile + `stitch` writes the bytes
/// `build --tile-size` writes (map and SVG); a stitch with a tile missing is refused,
/// naming it, with nothing written.
#[test]
fn a_tiled_plan_stitches_to_the_tiled_build() {
    let dir = tempfile::tempdir().expect("temp dir");
    let log = repo("data/office.log.gz");
    let log = log.to_str().expect("utf-8 path");
    let one = dir.path().join("one");
    let planned = dir.path().join("planned");
    let (one_s, planned_s) = (
        one.to_str().expect("utf-8"),
        planned.to_str().expect("utf-8"),
    );
    let built = linemap(&[
        "build",
        log,
        "--tile-size",
        "5",
        "--svg",
        "-q",
        "--out-dir",
        one_s,
    ]);
    assert!(
        built.status.success(),
        "{}",
        String::from_utf8_lossy(&built.stderr)
    );
    let p = linemap(&[
        "plan",
        log,
        "--tile-size",
        "5",
        "--svg",
        "-q",
        "--out-dir",
        planned_s,
    ]);
    assert!(p.status.success(), "{}", String::from_utf8_lossy(&p.stderr));
    let plan = planned.join("plan.json");
    let plan_s = plan.to_str().expect("utf-8");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&plan).expect("plan")).expect("json");
    let n = json["tasks"].as_array().expect("tasks").len();
    assert!(n >= 10, "{n} tiles");
    assert!(json["tasks"][0]["kind"] == "tile");
    for k in 0..n {
        let r = linemap(&["run-task", plan_s, "--task", &k.to_string(), "-q"]);
        assert!(
            r.status.success(),
            "task {k}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
    }
    // One task's result gone: refused, naming it, nothing written.
    let hash = json["plan_hash"].as_str().expect("hash")[..12].to_string();
    let done = planned.join(format!("tasks/{hash}-3/task.json"));
    let kept = std::fs::read(&done).expect("task 3 result");
    std::fs::remove_file(&done).expect("remove");
    let s = linemap(&["stitch", plan_s]);
    let err = String::from_utf8_lossy(&s.stderr);
    assert!(!s.status.success() && err.contains("task 3 ("), "{err}");
    assert!(!planned.join("office.incremental.lines.json").exists());
    std::fs::write(&done, kept).expect("put back");
    let s = linemap(&["stitch", plan_s, "-q"]);
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    for name in ["office.incremental.lines.json", "office.incremental.svg"] {
        let a = std::fs::read(one.join(name)).expect("built");
        let b = std::fs::read(planned.join(name)).expect("stitched");
        assert!(
            a == b,
            "{name} differs between build --tile-size and the stitched plan"
        );
    }
}

/// A map built in tiles has no whole occupancy grid: asking for the pictures or the
/// map_server files of it is an error naming why, and nothing is written (they used to
/// be left out without a word).
#[test]
fn grid_outputs_of_a_tiled_map_are_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().to_str().expect("utf-8");
    let log = repo("data/office.log.gz");
    for flag in ["--grid-png", "--filter-png", "--ros-map"] {
        let r = linemap(&[
            "build",
            log.to_str().expect("utf-8"),
            "--tile-size",
            "5",
            flag,
            "--out-dir",
            out,
        ]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            !r.status.success() && err.contains("in tiles"),
            "{flag}: {err}"
        );
    }
    assert_eq!(std::fs::read_dir(dir.path()).expect("dir").count(), 0);
}

/// Tiles are built as many at once as there are threads, each filtered with its rays cut
/// to its box: the map's bytes do not depend on the thread count.
#[test]
fn tiles_built_at_once_give_the_bytes_of_one_thread() {
    let dir = tempfile::tempdir().expect("temp dir");
    let log = repo("data/hall.log.gz");
    let log = log.to_str().expect("utf-8 path");
    let mut maps = Vec::new();
    for threads in ["1", "2", "3"] {
        let out = dir.path().join(threads);
        let out_s = out.to_str().expect("utf-8");
        let r = linemap(&[
            "build",
            log,
            "--tile-size",
            "6",
            "--threads",
            threads,
            "-q",
            "--out-dir",
            out_s,
        ]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        maps.push(std::fs::read(out.join("hall.incremental.lines.json")).expect("map"));
    }
    assert!(
        maps[0] == maps[1] && maps[1] == maps[2],
        "maps differ by threads"
    );
}
