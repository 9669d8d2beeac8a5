//! Issue 13: the per-scan extractors of Nguyen et al. and the IST Lisbon paper, scored
//! as in Nguyen et al.'s Table I on simulated office scans with truth lines.

use linemap::scan_lines::bench::{markdown, sim_scans, table};
use linemap::scan_lines::{Common, Rng, all, by_name, extract_scan, scan_points};
use linemap::synth::{World, simulate};

use crate::support::assert_success;

/// Must show: on the office scans split-and-merge (with clustering) reaches TruePos >=
/// 0.90 with FalsePos <= 0.03; every extractor with clustering keeps TruePos >= 0.85
/// and FalsePos <= 0.10, and the table has a row per extractor and mode. Except
/// `hough-ist`, the IST paper's Hough lines with its parameters (issue 34): its rho
/// interval of 5 m and 50 votes miss the office's far and short walls (measured TruePos
/// 37 / 36 %, FalsePos 3.7 / 0 %), so it is held to FalsePos <= 0.10 and TruePos >= 0.25.
#[test]
fn office_scans_table_one() {
    let sim = simulate(World::Office, 1);
    let common = Common::default();
    let scans = sim_scans(&sim, 4, &common);
    let truth: usize = scans.iter().map(|s| s.truth.as_ref().unwrap().len()).sum();
    assert!(
        scans.len() > 100 && truth > 400,
        "{} scans, {truth} truth lines",
        scans.len()
    );
    let rows = table(&all(), &scans, &common, 2);
    eprintln!("{}", markdown(&rows));
    assert_eq!(rows.len(), 2 * all().len());
    for r in &rows {
        let (tp, fp) = (r.true_pos_pct.unwrap(), r.false_pos_pct.unwrap());
        if r.algorithm == "split-merge + clus." || r.algorithm == "iepf + clus." {
            assert!(
                tp >= 90.0 && fp <= 3.0,
                "{}: TruePos {tp} FalsePos {fp}",
                r.algorithm
            );
        }
        if r.algorithm.starts_with("hough-ist") {
            assert!(
                tp >= 25.0 && fp <= 10.0,
                "{}: TruePos {tp} FalsePos {fp}",
                r.algorithm
            );
        } else if r.algorithm.ends_with("+ clus.") {
            assert!(
                tp >= 85.0 && fp <= 10.0,
                "{}: TruePos {tp} FalsePos {fp}",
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
