//! Issue 34, items 3-5 and its bad input: registration on odometry it was not tuned on
//! (`linemap drift --model slip`), the logged poses checked before registration, and
//! the generalisation table of docs/runs/2026-12-20-registration-generalisation.md.

use std::path::{Path, PathBuf};

use linemap::io::{Input, IoConfig, LoadStats, load};
use linemap::pipeline::run_input;
use linemap::register::{Register, ate_rmse, drift, drift_slip};
use linemap::scan::{Pose2, Scan};
use linemap::{Config, Output};

use crate::support::{assert_success, shared_file_or_skip, with_threads};

fn scans_of(path: &Path) -> Vec<Scan> {
    match load(path, &IoConfig::default()).unwrap_or_else(|e| panic!("{e}")) {
        (Input::Scans(s), _) => s,
        (Input::Points(_), _) => panic!("no scans"),
    }
}

fn poses(scans: &[Scan]) -> Vec<Pose2> {
    scans.iter().map(|s| s.world_from_sensor).collect()
}

fn office() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/office.log.gz")
}

fn build(scans: Vec<Scan>, method: Option<Register>) -> linemap::Result<Output> {
    let mut cfg = Config {
        threads: 2,
        ..Config::default()
    };
    cfg.register.method = method;
    // For the tables' before-and-after: `LINEMAP_LOOP_VERIFY=1` (or `0`) turns the
    // per-closure verification on (off).
    if let Ok(v) = std::env::var("LINEMAP_LOOP_VERIFY") {
        cfg.register.loop_verify = v == "1";
    }
    with_threads(2, || {
        run_input(Input::Scans(scans), LoadStats::default(), &cfg)
    })
}

/// A 25 m odometry reset at scan 200 of the drifted office: registration warns naming
/// scan 200 and predicts it from the step before, so the trajectory is as good as
/// without the jump (measured 0.006 m both); without the check the reset would stay in
/// the trajectory (ATE metres). Poses that never move are an error, not a trajectory; a
/// single scan is registered with a warning.
#[test]
fn bad_odometry_is_named_not_registered_silently() {
    let scans = scans_of(&office());
    let reference = poses(&scans);
    let drifted = drift(&scans, 1, 0.03, 0.02);
    let plain = build(drifted.clone(), Some(Register::Icp)).unwrap();
    let plain_ate = ate_rmse(&poses(plain.registered.as_ref().unwrap()), &reference);
    assert!(plain.report.input.warnings.is_empty());
    let mut jumped = drifted.clone();
    for s in &mut jumped[200..] {
        s.world_from_sensor.x_m += 25.0;
    }
    let out = build(jumped, Some(Register::Icp)).unwrap();
    let e = ate_rmse(&poses(out.registered.as_ref().unwrap()), &reference);
    let w = &out.report.input.warnings;
    assert!(
        w.len() == 1 && w[0].contains("scan 200 ") && w[0].contains("jumps"),
        "{w:?}"
    );
    assert!(
        e <= 1.5 * plain_ate + 0.01,
        "with the jump {e} m, without {plain_ate} m"
    );
    // No odometry: every pose the same.
    let mut still = drifted.clone();
    for s in &mut still {
        s.world_from_sensor = Pose2::default();
    }
    let err = build(still, Some(Register::Fastslam))
        .unwrap_err()
        .to_string();
    assert!(err.contains("no odometry"), "{err}");
    // One scan.
    let out = build(drifted[..1].to_vec(), Some(Register::Icp)).unwrap();
    let w = &out.report.input.warnings;
    assert!(w.len() == 1 && w[0].contains("scan 0 "), "{w:?}");
    assert_eq!(
        poses(out.registered.as_ref().unwrap()),
        poses(&drifted[..1])
    );
}

/// Through the binary: `drift --model slip` writes a log whose odometry differs from the
/// default model's and from the original; `build --register icp` of a log without
/// odometry fails naming the file and the cause, and writes no map.
#[test]
fn drift_slip_and_no_odometry_through_the_binary() {
    let dir = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_linemap");
    let run = |model: &str, out: &Path| {
        let st = std::process::Command::new(bin)
            .arg("drift")
            .arg(office())
            .args(["--model", model, "--seed", "2", "-o"])
            .arg(out)
            .output()
            .unwrap();
        assert_success(&st);
        scans_of(out)
    };
    let slip = run("slip", &dir.path().join("slip.mcap"));
    let scale = run("scale", &dir.path().join("scale.mcap"));
    let original = scans_of(&office());
    assert_eq!(poses(&slip), poses(&drift_slip(&original, 2)));
    let (e_slip, e_scale) = (
        ate_rmse(&poses(&slip), &poses(&original)),
        ate_rmse(&poses(&scale), &poses(&original)),
    );
    assert!(
        e_slip > 0.05 && (e_slip - e_scale).abs() > 0.01,
        "{e_slip} {e_scale}"
    );

    let mut still = original.clone();
    for s in &mut still {
        s.world_from_sensor = Pose2::default();
    }
    let log = dir.path().join("still.log");
    let mut text = Vec::new();
    linemap::io::carmen::write_flaser(&mut text, &still, 81.91).unwrap();
    std::fs::write(&log, text).unwrap();
    let out = dir.path().join("out");
    let st = std::process::Command::new(bin)
        .arg("build")
        .arg(&log)
        .args(["--register", "icp", "-q", "--out-dir"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!st.status.success());
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(
        err.contains("no odometry") && err.contains("still.log"),
        "{err}"
    );
    assert!(!out.join("still.incremental.poses.tum").exists());
}

/// The generalisation set: shared logs with corrected poses that no registration
/// default was tuned on (docs/runs/2026-12-20-registration-generalisation.md).
const UNSEEN: [&str; 8] = [
    "belgioioso-gfs/belgioioso-corrected.log.gz",
    "orebro-gfs/orebro-corrected.log.gz",
    "edmonton-gfs/edmonton-corrected.log.gz",
    "acapulco-gfs/acapulco-corrected.log.gz",
    "fr-campus-gfs/freiburg-campus-corrected.log.gz",
    "mrpt-gh25-real/gh25_real_top_laser.carmen.log.gz",
    "mrpt-malaga-csfac/malaga-cs-fac-building.carmen.log.gz",
    "mrpt-localization-demo/localization_demo.carmen.log.gz",
];

/// One registration of the table: ATE, registration seconds, map error.
fn table_cell(drifted: &[Scan], reference: &[Pose2], method: Register) -> (f64, f64, f64) {
    let out = build(drifted.to_vec(), Some(method)).unwrap();
    let st = out.report.register.as_ref().unwrap();
    (
        ate_rmse(&poses(out.registered.as_ref().unwrap()), reference),
        st.time_s,
        out.report.error.mean_m,
    )
}

/// For docs/runs/2026-12-20-registration-generalisation.md: `--register icp` and
/// `--register fastslam` as they come on the generalisation set (`UNSEEN`; or the logs
/// of `LINEMAP_LOGS`, comma-separated paths under ../shared/data), both drift models,
/// (`LINEMAP_MODELS`, default `scale,slip`), the drift seeds of `LINEMAP_SEEDS`
/// (default `1,2`): per row the odometry's ATE, each
/// method's ATE, registration seconds, map error against the map from the corrected
/// poses, and whether the ATE meets issue 34's bound max(5 cm, min(15 cm, 5 % of the
/// odometry's)).
/// `cargo test --release -j 1 --test integration register_unseen::generalisation_table -- --ignored --nocapture`
#[test]
#[ignore]
fn generalisation_table() {
    let logs: Vec<String> = std::env::var("LINEMAP_LOGS")
        .map(|v| v.split(',').map(str::to_string).collect())
        .unwrap_or_else(|_| UNSEEN.iter().map(|s| s.to_string()).collect());
    let seeds: Vec<u64> = std::env::var("LINEMAP_SEEDS")
        .unwrap_or_else(|_| "1,2".into())
        .split(',')
        .map(|s| s.trim().parse().unwrap())
        .collect();
    // `LINEMAP_METHODS=icp` (or `fastslam`) runs one method only.
    let methods: Vec<Register> = match std::env::var("LINEMAP_METHODS").as_deref() {
        Ok("icp") => vec![Register::Icp],
        Ok("fastslam") => vec![Register::Fastslam],
        _ => vec![Register::Icp, Register::Fastslam],
    };
    let models: Vec<String> = std::env::var("LINEMAP_MODELS")
        .unwrap_or_else(|_| "scale,slip".into())
        .split(',')
        .map(str::to_string)
        .collect();
    eprintln!(
        "| log | scans | model | seed | odometry | bound | ICP | ICP s | ICP map | FastSLAM | FastSLAM s | FastSLAM map |"
    );
    eprintln!("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for rel in &logs {
        let Some(path) = shared_file_or_skip("generalisation_table", rel) else {
            continue;
        };
        let scans = scans_of(&path);
        let reference = poses(&scans);
        let base = build(scans.clone(), None).unwrap().report.error.mean_m;
        let name = rel.split('/').next().unwrap();
        for model in &models {
            for &seed in &seeds {
                let drifted = match model.as_str() {
                    "scale" => drift(&scans, seed, 0.03, 0.02),
                    _ => drift_slip(&scans, seed),
                };
                let odo = ate_rmse(&poses(&drifted), &reference);
                let bound = 0.05f64.max(0.15f64.min(0.05 * odo));
                let cell = |m: Register| {
                    if !methods.contains(&m) {
                        return "- | - | -".to_string();
                    }
                    let (e, secs, map) = table_cell(&drifted, &reference, m);
                    let met = if e <= bound { "met" } else { "not" };
                    format!("{e:.3} {met} | {secs:.1} | {:.2}x", map / base)
                };
                eprintln!(
                    "| {name} | {} | {model} | {seed} | {odo:.3} | {bound:.3} | {} | {} |",
                    scans.len(),
                    cell(Register::Icp),
                    cell(Register::Fastslam)
                );
            }
        }
    }
}
