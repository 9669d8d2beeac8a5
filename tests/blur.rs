//! Issue 9: one segment per wall under registration blur. Every method on the bundled
//! blurred office (15 cm thick walls) and hall (2 cm / 0.3 degree pose blur), the round
//! room, and the tests that catch a method whose integration or merge is switched off.

use std::path::PathBuf;

use linemap::eval::{EvalConfig, TruthEval, duplicates, evaluate_truth, read_line_map};
use linemap::merge::{MergeConfig, merge_and_extend};
use linemap::synth::{SimOptions, World, simulate_with};
use linemap::{Config, Method, Output, Segment};

fn repo(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn config(method: Method) -> Config {
    let mut cfg = Config::default();
    cfg.extract.method = method;
    cfg
}

/// Builds the bundled log `data/<stem>.log.gz` and scores it against its truth.
fn build(stem: &str, cfg: &Config) -> (Output, Vec<Segment>, TruthEval) {
    build_eval(stem, cfg, &EvalConfig::default())
}

fn build_eval(stem: &str, cfg: &Config, eval: &EvalConfig) -> (Output, Vec<Segment>, TruthEval) {
    let out = linemap::run(&repo(&format!("data/{stem}.log.gz")), cfg).expect("builds");
    let (_, truth) =
        read_line_map(&repo(&format!("data/{stem}.truth.json")), u64::MAX).expect("truth");
    let e = evaluate_truth(&out.segments, &truth, Some(&out.map.points), eval);
    (out, truth, e)
}

/// The evaluation without truth walls shorter than Nguyen et al.'s MinLength (0.4 m): the blurred
/// office's 15 cm door jambs are observed walls that no method extracts, and would pull
/// coverage down and segments per wall (0 each) down with it.
fn extractable() -> EvalConfig {
    EvalConfig {
        min_wall_length_m: 0.4,
        ..EvalConfig::default()
    }
}

/// Issue 9, must show: on the blurred office and hall every method keeps coverage >=
/// 0.95, precision >= 0.92, at most 1.3 segments per observed wall (both over the truth
/// walls at least 0.4 m long), at most 3 % of the length duplicated and at most 1 m of
/// phantom length.
#[test]
fn every_method_on_blurred_worlds() {
    for stem in ["office-blur", "hall-blur"] {
        for method in [Method::Incremental, Method::Offline, Method::Em] {
            let (out, truth, e) = build_eval(stem, &config(method), &extractable());
            let all = evaluate_truth(
                &out.segments,
                &truth,
                Some(&out.map.points),
                &EvalConfig::default(),
            );
            let dup = duplicates(&out.segments, &EvalConfig::default());
            eprintln!(
                "{stem}/{method}: {} segments, coverage {:.3} (all walls {:.3}), precision {:.3}, \
                 {:.2} segments/wall (all walls {:.2}), duplicated {:.2} %, phantom {:.2} m, error {:.2} cm",
                e.segments,
                e.coverage,
                all.coverage,
                e.precision,
                e.segments_per_observed_wall,
                all.segments_per_observed_wall,
                dup.share * 100.0,
                e.phantom_length_m,
                out.report.error.mean_m * 100.0
            );
            assert!(
                e.coverage >= 0.95,
                "{stem}/{method}: coverage {}",
                e.coverage
            );
            assert!(
                e.precision >= 0.92,
                "{stem}/{method}: precision {}",
                e.precision
            );
            assert!(
                e.segments_per_observed_wall <= 1.3,
                "{stem}/{method}: {} segments per observed wall",
                e.segments_per_observed_wall
            );
            assert!(
                dup.share <= 0.03,
                "{stem}/{method}: duplicated {}",
                dup.share
            );
            assert!(
                dup.segments_side_unknown == 0,
                "{stem}/{method}: sides known"
            );
            assert!(
                e.phantom_length_m <= 1.0,
                "{stem}/{method}: phantom {}",
                e.phantom_length_m
            );
        }
    }
}

/// Issue 9, must show: a thick wall keeps its two faces. The blurred office's walls are
/// 15 cm thick; the wall between rooms N1 and N2 (x = 4, y from 2 to 6) is seen from
/// both rooms, and each method gives a segment on each face, none between them.
#[test]
fn thick_wall_keeps_both_faces() {
    for method in [Method::Incremental, Method::Offline, Method::Em] {
        let (out, _, _) = build("office-blur", &config(method));
        let on_face = |x: f64| {
            out.segments
                .iter()
                .filter(|s| {
                    let vertical = (s.start.x - s.end.x).abs() < 0.2 * s.length();
                    vertical
                        && s.length() > 2.0
                        && (0.5 * (s.start.x + s.end.x) - x).abs() < 0.04
                        && s.start.y.min(s.end.y) > 1.5
                        && s.start.y.max(s.end.y) < 6.5
                })
                .count()
        };
        let west = on_face(3.925);
        let east = on_face(4.075);
        let between = on_face(4.0);
        assert!(
            west >= 1 && east >= 1,
            "{method}: faces x = 3.925: {west}, x = 4.075: {east}"
        );
        assert_eq!(between, 0, "{method}: a segment between the faces");
    }
}

/// Issue 9: without blur the figures do not drop (the clean office and hall keep
/// precision 1.0 and at most 1.15 segments per wall, and nothing is duplicated).
#[test]
fn clean_worlds_stay_clean() {
    for stem in ["office", "hall"] {
        for method in [Method::Incremental, Method::Offline, Method::Em] {
            let (out, _, e) = build(stem, &config(method));
            let dup = duplicates(&out.segments, &EvalConfig::default());
            assert!(
                e.coverage >= 0.99,
                "{stem}/{method}: coverage {}",
                e.coverage
            );
            assert!(
                e.precision >= 0.999,
                "{stem}/{method}: precision {}",
                e.precision
            );
            assert!(
                e.segments_per_observed_wall <= 1.15,
                "{stem}/{method}: {} per wall",
                e.segments_per_observed_wall
            );
            assert!(
                dup.share <= 0.005,
                "{stem}/{method}: duplicated {}",
                dup.share
            );
        }
    }
}

/// Issue 9, must show: on the round room the incremental map no longer overlaps itself
/// (precision >= 0.95, where Sack & Burgard's rule alone gave 0.71 with 103 m of segments for a
/// 31 m wall).
#[test]
fn incremental_circle_does_not_pile_up_chords() {
    let (out, _, e) = build("circle", &config(Method::Incremental));
    let length = linemap::segment::total_length(&out.segments);
    eprintln!(
        "circle/incremental: {} segments, {length:.1} m, precision {:.3}, error {:.2} cm",
        out.segments.len(),
        e.precision,
        out.report.error.mean_m * 100.0
    );
    assert!(e.precision >= 0.95, "precision {}", e.precision);
    assert!(
        length < 1.1 * 31.4,
        "{length} m of segments for a 31.4 m wall"
    );
    assert!(out.report.error.mean_m < 0.015, "{:?}", out.report.error);
}

/// Issue 9: switch off the incremental method's integration (a scan segment never
/// combines with the map: `combine_distance_m` 0) and leave merge off: the map is then
/// the pile of scan segments, and this fails; with integration on, one wall is about one
/// segment before any merging.
#[test]
fn incremental_integration_is_what_makes_one_segment_per_wall() {
    let mut cfg = config(Method::Incremental);
    cfg.merge.merge = false;
    let (_, _, on) = build("office", &cfg);
    assert!(
        on.segments_per_observed_wall <= 1.5,
        "integration on, merge off: {} segments per wall",
        on.segments_per_observed_wall
    );
    cfg.extract.incremental.combine_distance_m = 0.0;
    let (_, _, off) = build("office", &cfg);
    assert!(
        off.segments_per_observed_wall > 10.0,
        "integration off: {} segments per wall",
        off.segments_per_observed_wall
    );
}

/// Issue 9: the merge step fuses the blurred duplicates the methods leave (with merge
/// off, the offline map of the blurred hall duplicates more than 3 % of its length; a
/// merge made a no-op fails here as well as in `every_method_on_blurred_worlds`).
#[test]
fn merge_fuses_blurred_duplicates() {
    let mut cfg = config(Method::Offline);
    cfg.merge.merge = false;
    let (raw, _, _) = build("hall-blur", &cfg);
    let before = duplicates(&raw.segments, &EvalConfig::default()).share;
    let (merged, _) = merge_and_extend(raw.segments.clone(), &cfg_merge());
    let after = duplicates(&merged, &EvalConfig::default()).share;
    eprintln!("hall-blur/offline duplicated: raw {before:.3}, merged {after:.3}");
    assert!(after <= 0.03, "merged: {after}");
    assert!(after < before, "merge changed nothing: {before} -> {after}");
}

fn cfg_merge() -> MergeConfig {
    MergeConfig::default()
}

/// Issue 9: merge is still idempotent on blurred maps of every method.
#[test]
fn merge_is_idempotent_on_blurred_maps() {
    for method in [Method::Incremental, Method::Offline, Method::Em] {
        let (out, _, _) = build("hall-blur", &config(method));
        let (again, stats) = merge_and_extend(out.segments.clone(), &cfg_merge());
        assert_eq!(stats.merged, 0, "{method}: merged again");
        assert_eq!(again.len(), out.segments.len());
        for (a, b) in again.iter().zip(&out.segments) {
            assert!((a.start - b.start).norm() < 1e-9 && (a.end - b.end).norm() < 1e-9);
        }
    }
}

/// The simulator's blur: the log records poses whose error has the asked standard
/// deviation and wanders slowly (neighbouring scans share most of it), while the ranges
/// are cast from the true poses.
#[test]
fn pose_blur_has_its_sigma_and_wanders_slowly() {
    let opts = SimOptions {
        wall_thickness_m: 0.0,
        ..SimOptions::BLURRED
    };
    let sim = simulate_with(World::Office, 4, &opts);
    let errs: Vec<[f64; 3]> = sim
        .scans
        .iter()
        .zip(&sim.true_poses)
        .map(|(s, t)| {
            let l = s.world_from_sensor;
            [
                l.x_m - t.x_m,
                l.y_m - t.y_m,
                linemap::geom::wrap_angle(l.theta_rad - t.theta_rad),
            ]
        })
        .collect();
    let n = errs.len() as f64;
    for (k, want) in [(0, 0.02), (1, 0.02), (2, 0.3f64.to_radians())] {
        let rms = (errs.iter().map(|e| e[k] * e[k]).sum::<f64>() / n).sqrt();
        assert!(
            rms > 0.5 * want && rms < 1.6 * want,
            "axis {k}: rms {rms}, sigma {want}"
        );
        // Correlation of neighbouring scans' errors: high (0.25 m apart, 5 m wander).
        let c: f64 = errs.windows(2).map(|w| w[0][k] * w[1][k]).sum::<f64>() / (n - 1.0);
        assert!(
            c / (rms * rms) > 0.8,
            "axis {k}: lag-1 correlation {}",
            c / (rms * rms)
        );
    }
    let clean = linemap::synth::simulate(World::Office, 4);
    assert_eq!(clean.scans[10].ranges_m, sim.scans[10].ranges_m);
}
