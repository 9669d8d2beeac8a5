//! Issue 13: the per-scan extractors of Nguyen et al. and the IST Lisbon paper, scored
//! as in Nguyen et al.'s Table I on simulated office scans with truth lines.

use linemap::scan_lines::bench::{
    TruthPiece, markdown, match_lines, segment_matches, sim_scans, table,
};
use linemap::scan_lines::{Common, Rng, all, by_name, extract_scan, scan_points};
use linemap::synth::{World, simulate};
use linemap::{Line, Point2};

use crate::support::assert_success;

/// Must show (issues 13 and 31): on the office scans, against truth pieces split at
/// doors and where a wall leaves view, split-and-merge and IEPF, with and without
/// clustering, reach TruePos >= 0.90 with FalsePos <= 0.03 and a segment match (both
/// end points within 5 cm of the piece) >= 0.85; every extractor in both modes keeps
/// TruePos >= 0.85, FalsePos <= 0.10 and a segment match >= 0.75, and the table has a
/// row per extractor and mode. Except `hough-ist`, the IST paper's Hough lines with its
/// parameters (issue 34): its rho interval of 5 m and 50 votes miss the office's far
/// and short walls (measured TruePos 31-43 %), so it is held to FalsePos <= 0.10 and
/// TruePos >= 0.25.
#[test]
fn office_scans_table_one() {
    let sim = simulate(World::Office, 1);
    let common = Common::default();
    let scans = sim_scans(&sim, 4, &common);
    let truth: usize = scans.iter().map(|s| s.truth.as_ref().unwrap().len()).sum();
    assert!(
        scans.len() > 100 && truth > 500,
        "{} scans, {truth} truth pieces",
        scans.len()
    );
    let rows = table(&all(), &scans, &common, 2);
    eprintln!("{}", markdown(&rows));
    assert_eq!(rows.len(), 2 * all().len());
    for r in &rows {
        let (tp, fp) = (r.true_pos_pct.unwrap(), r.false_pos_pct.unwrap());
        let sm = r.segment_match_pct.unwrap();
        if r.algorithm.starts_with("split-merge") || r.algorithm.starts_with("iepf") {
            assert!(
                tp >= 90.0 && fp <= 3.0 && sm >= 85.0,
                "{}: TruePos {tp} FalsePos {fp} segment match {sm}",
                r.algorithm
            );
        }
        if r.algorithm.starts_with("hough-ist") {
            assert!(
                tp >= 25.0 && fp <= 10.0,
                "{}: TruePos {tp} FalsePos {fp}",
                r.algorithm
            );
        } else {
            assert!(
                tp >= 85.0 && fp <= 10.0 && sm >= 75.0,
                "{}: TruePos {tp} FalsePos {fp} segment match {sm}",
                r.algorithm
            );
        }
        assert!(
            r.sigma_dr_cm.unwrap() < 2.0 && r.sigma_dalpha_deg.unwrap() < 1.0,
            "{r:?}"
        );
    }
}

/// The randomised extractors give the same lines for the same seed.
#[test]
fn randomised_extractors_repeat_with_their_seed() {
    let sim = simulate(World::Office, 1);
    let pts = scan_points(&sim.scans[40]);
    let common = Common::default();
    for name in ["ransac", "ransac-ist", "em"] {
        let e = by_name(name).unwrap();
        assert!(e.randomised());
        let run = |seed| {
            extract_scan(e.as_ref(), &pts, true, &common, &mut Rng::new(seed))
                .iter()
                .map(|s| (s.line.r_m, s.line.alpha_rad, s.support))
                .collect::<Vec<_>>()
        };
        let a = run(7);
        assert!(!a.is_empty(), "{name}");
        assert_eq!(a, run(7), "{name}");
    }
}

/// `linemap scanlines` writes one list of lines per scan, in log order, with r, alpha,
/// start, end and cov; an unknown extractor is an error that lists the known ones.
#[test]
fn scanlines_writes_every_scans_lines() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lines.json");
    let log = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/office.log.gz");
    let bin = env!("CARGO_BIN_EXE_linemap");
    let st = std::process::Command::new(bin)
        .args([
            "scanlines",
            log.to_str().unwrap(),
            "--extractor",
            "line-regression",
            "-o",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert_success(&st);
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(v["extractor"], "line-regression");
    assert_eq!(v["frame"], "laser");
    let scans = v["scans"].as_array().unwrap();
    assert_eq!(scans.len(), 439);
    let first = &scans
        .iter()
        .find(|s| !s.as_array().unwrap().is_empty())
        .unwrap()[0];
    for key in ["r", "alpha", "start", "end", "cov", "support"] {
        assert!(!first[key].is_null(), "{key}: {first}");
    }
    let st = std::process::Command::new(bin)
        .args([
            "scanlines",
            log.to_str().unwrap(),
            "--extractor",
            "magic",
            "-o",
        ])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(
        !st.status.success() && err.contains("magic") && err.contains("ransac-ist"),
        "{err}"
    );
}

/// `extract.incremental.scan_extractor` (`build --scan-extractor`): the incremental map
/// of the bundled office with each per-scan extractor covers the truth walls (>= 0.95,
/// precision >= 0.98) with about one segment per wall (45-52 segments, 48 with the
/// built-in one). Except `hough-ist` (issue 34: the IST paper's parameters, a 5 m rho
/// interval and 50 votes, miss the far and short walls; measured 32 segments, coverage
/// 0.835): precision >= 0.98 and coverage >= 0.75.
#[test]
fn the_incremental_map_with_each_scan_extractor() {
    use linemap::eval::{EvalConfig, evaluate_truth, read_line_map};
    let repo = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let (_, truth) = read_line_map(&repo.join("data/office.truth.json"), u64::MAX).unwrap();
    for name in linemap::scan_lines::names() {
        let mut cfg = linemap::Config::default();
        cfg.extract.incremental.scan_extractor = Some(name.to_string());
        let out = linemap::run(&repo.join("data/office.log.gz"), &cfg).unwrap();
        let e = evaluate_truth(
            &out.segments,
            &truth,
            Some(&out.map.points),
            &EvalConfig::default(),
        );
        eprintln!(
            "{name}: {} segments, coverage {:.3}, precision {:.3}, error {:.2} cm",
            out.segments.len(),
            e.coverage,
            e.precision,
            out.report.error.mean_m * 100.0
        );
        if name == "hough-ist" {
            assert!(e.coverage >= 0.75 && e.precision >= 0.98, "{name}: {e:?}");
            continue;
        }
        assert!(
            (45..=52).contains(&out.segments.len()),
            "{name}: {}",
            out.segments.len()
        );
        assert!(e.coverage >= 0.95 && e.precision >= 0.98, "{name}: {e:?}");
    }
    let mut cfg = linemap::Config::default();
    cfg.extract.incremental.scan_extractor = Some("magic".into());
    let err = cfg.validate().unwrap_err().to_string();
    assert!(
        err.contains("scan_extractor") && err.contains("hough"),
        "{err}"
    );
}

/// Office scans with doors, made here (not by the simulator) and labelled as a person
/// would: a 20 m corridor (walls y = +-1) with 0.9 m doors into 3 m x 3 m rooms, seen
/// from 24 poses along it, each heading along or against it; 360 beams of 0.5 degree
/// over 180 degrees, 15 m range, 1 cm range noise. Each beam knows the wall piece it
/// hits; a truth piece is a run of beams on one piece (cut where more than 3 beams miss
/// it), of at least 9 returns over at least 0.4 m. Returns the scans (points in the
/// sensor frame) with their truth pieces.
fn office_with_doors() -> Vec<(Vec<Point2>, Vec<TruthPiece>)> {
    type W = (Point2, Point2);
    let p = Point2::new;
    let mut walls: Vec<W> = vec![(p(0.0, -1.0), p(0.0, 1.0)), (p(20.0, -1.0), p(20.0, 1.0))];
    for (side, doors) in [
        (1.0, [3.0, 7.5, 12.0, 16.5]),
        (-1.0, [5.25, 9.75, 14.25, 18.0]),
    ] {
        let mut x = 0.0;
        for d in doors {
            walls.push((p(x, side), p(d - 0.45, side)));
            x = d + 0.45;
            // The room behind the door.
            walls.push((p(d - 1.5, side), p(d - 1.5, 4.0 * side)));
            walls.push((p(d + 1.5, side), p(d + 1.5, 4.0 * side)));
            walls.push((p(d - 1.5, 4.0 * side), p(d + 1.5, 4.0 * side)));
        }
        walls.push((p(x, side), p(20.0, side)));
    }
    let mut rng = Rng::new(31);
    let mut normal = move || {
        let (u, v) = (rng.unit().max(1e-12), rng.unit());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    };
    let mut out = Vec::new();
    for k in 0..24 {
        let (x0, y0) = (1.0 + 0.75 * k as f64, 0.3 * ((k % 5) as f64 - 2.0) / 2.0);
        let heading = if k % 2 == 0 {
            0.0
        } else {
            std::f64::consts::PI
        } + 0.05 * (k % 3) as f64;
        // Per beam: the nearest wall hit, as (wall, range).
        let mut pts = Vec::new();
        let mut on_wall: Vec<Vec<(usize, Point2)>> = vec![Vec::new(); walls.len()];
        for i in 0..360 {
            let a = heading - std::f64::consts::FRAC_PI_2 + (i as f64 + 0.5) * 0.5f64.to_radians();
            let d = (a.cos(), a.sin());
            let hit = walls
                .iter()
                .enumerate()
                .filter_map(|(w, (s, e))| {
                    let (ex, ey) = (e.x - s.x, e.y - s.y);
                    let den = d.0 * ey - d.1 * ex;
                    if den.abs() < 1e-12 {
                        return None;
                    }
                    let (sx, sy) = (s.x - x0, s.y - y0);
                    let t = (sx * ey - sy * ex) / den;
                    let u = (sx * d.1 - sy * d.0) / den;
                    (t > 0.0 && (0.0..=1.0).contains(&u)).then_some((w, t))
                })
                .min_by(|a, b| a.1.total_cmp(&b.1));
            let Some((w, t)) = hit.filter(|h| h.1 < 15.0) else {
                continue;
            };
            let r = t + 0.01 * normal();
            let b = a - heading;
            let q = Point2::new(r * b.cos(), r * b.sin());
            pts.push(q);
            on_wall[w].push((i, q));
        }
        // The truth pieces, in the sensor frame.
        let (sh, ch) = heading.sin_cos();
        let to_sensor = |q: &Point2| {
            let (dx, dy) = (q.x - x0, q.y - y0);
            Point2::new(ch * dx + sh * dy, -sh * dx + ch * dy)
        };
        let mut truth = Vec::new();
        for (w, hits) in on_wall.iter().enumerate() {
            let (s, e) = (to_sensor(&walls[w].0), to_sensor(&walls[w].1));
            let line = Line::through(s, (e.y - s.y).atan2(e.x - s.x));
            for run in hits.chunk_by(|a, b| b.0 - a.0 <= 4) {
                let (first, last) = (&run[0].1, &run[run.len() - 1].1);
                if run.len() >= 9 && (line.along(last) - line.along(first)).abs() >= 0.4 {
                    truth.push(TruthPiece::new(line, first, last));
                }
            }
        }
        out.push((pts, truth));
    }
    out
}

/// Issue 31, item 1: on office scans with doors, labelled with the corridor wall split
/// at each door, the per-scan extractors do not bridge the doors. Split-and-merge with
/// clustering: TruePos >= 0.90, segment match (both end points within 5 cm of the
/// piece, half of it covered) >= 0.85, FalsePos <= 0.10, and the same without
/// clustering; line regression and RANSAC (seeds 1-3), with and without clustering:
/// TruePos >= 0.85, segment match >= 0.75, FalsePos <= 0.10. Before the gap rule the merge joined the pieces across each door
/// (TruePos 0.59-0.68, segment match 0.30-0.37 on the issue's scans).
#[test]
fn office_scans_with_doors_keep_doorways_open() {
    let scans = office_with_doors();
    let pieces: usize = scans.iter().map(|s| s.1.len()).sum();
    assert!(pieces > 24 * 5, "{pieces} truth pieces");
    let common = Common::default();
    for name in ["split-merge", "line-regression", "ransac"] {
        let e = by_name(name).unwrap();
        for cluster in [true, false] {
            let seeds = if e.randomised() { 3 } else { 1 };
            let (mut lines, mut matched, mut seg_pieces) = (0usize, 0usize, 0usize);
            for seed in 1..=seeds {
                let mut rng = Rng::new(seed);
                for (pts, truth) in &scans {
                    let l = extract_scan(e.as_ref(), pts, cluster, &common, &mut rng);
                    lines += l.len();
                    matched += match_lines(&l, truth).len();
                    seg_pieces += segment_matches(&l, truth).0;
                }
            }
            let n = (pieces * seeds as usize) as f64;
            let (tp, sm) = (matched as f64 / n, seg_pieces as f64 / n);
            let fp = 1.0 - matched as f64 / lines.max(1) as f64;
            eprintln!(
                "{name} cluster {cluster}: {lines} lines for {pieces} pieces x {seeds}, \
                 TruePos {tp:.3} FalsePos {fp:.3} segment match {sm:.3}"
            );
            let (tp_min, sm_min) = if name == "split-merge" {
                (0.90, 0.85)
            } else {
                (0.85, 0.75)
            };
            assert!(
                tp >= tp_min && sm >= sm_min && fp <= 0.10,
                "{name} cluster {cluster}: TruePos {tp:.3} segment match {sm:.3} FalsePos {fp:.3}"
            );
        }
    }
}
