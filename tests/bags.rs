//! Bags as robots record them (issue 33): rosbag2 folders (MCAP and SQLite3, zstd per
//! file and per message, split into two files) and ROS 1 bags (uncompressed, bz2, lz4
//! chunks), written by an independent library, the Python `rosbags` package
//! (tools/rosbags_bag.py; `.ci/run` installs it, the tests skip loudly without it), from
//! the bundled office log; `linemap info`; `--start`/`--end`; bad input.

use std::path::{Path, PathBuf};

use linemap::io::{Input, IoConfig, LoadStats, load};
use linemap::pipeline::run_input;
use linemap::scan::Scan;
use linemap::{Config, Method, Output};

fn repo(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// True when python3 has `rosbags`; else prints SKIPPED and the fix.
fn rosbags_or_skip(test: &str) -> bool {
    use std::io::Write;
    let ok = std::process::Command::new("python3")
        .args(["-c", "import rosbags.rosbag2, rosbags.rosbag1"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED {test}: needs python3 with the rosbags library \
             (`pip install rosbags==0.10.9`; .ci/run installs it)"
        );
    }
    ok
}

const OFFICE: &str = "data/office.log.gz";

/// Writes the office log as a bag of `kind` with `flags` at `out`.
fn write(out: &Path, kind: &str, flags: &[&str]) {
    let (_, stats) = load(&repo(OFFICE), &IoConfig::default()).unwrap();
    let cut = stats.sentinel_m.unwrap() - IoConfig::default().sentinel_margin_m;
    let res = std::process::Command::new("python3")
        .arg(repo("tools/rosbags_bag.py"))
        .arg(repo(OFFICE))
        .arg(out)
        .args(["--kind", kind, "--no-return-from", &cut.to_string()])
        .args(flags)
        .output()
        .expect("python3 runs");
    assert!(
        res.status.success(),
        "tools/rosbags_bag.py {kind} {flags:?}: {}",
        String::from_utf8_lossy(&res.stderr)
    );
}

/// Every kind the issue names: (name, rosbags kind, flags, the file or folder).
fn kinds() -> Vec<(&'static str, &'static str, Vec<&'static str>, &'static str)> {
    vec![
        ("mcap", "mcap", vec![], "mcap"),
        (
            "mcap, zstd per file",
            "mcap",
            vec!["--compression", "file"],
            "mcapf",
        ),
        (
            "mcap, zstd per message",
            "mcap",
            vec!["--compression", "message"],
            "mcapm",
        ),
        ("sqlite3", "sqlite3", vec![], "db"),
        (
            "sqlite3, zstd per file",
            "sqlite3",
            vec!["--compression", "file"],
            "dbf",
        ),
        (
            "sqlite3, zstd per message",
            "sqlite3",
            vec!["--compression", "message"],
            "dbm",
        ),
        (
            "sqlite3, split in two files",
            "sqlite3",
            vec!["--split"],
            "dbsplit",
        ),
        (
            "mcap, split in two files",
            "mcap",
            vec!["--split", "--compression", "file"],
            "mcsplit",
        ),
        ("ros1", "ros1", vec![], "r.bag"),
        (
            "ros1, bz2 chunks",
            "ros1",
            vec!["--ros1-compression", "bz2"],
            "rb.bag",
        ),
        (
            "ros1, lz4 chunks",
            "ros1",
            vec!["--ros1-compression", "lz4"],
            "rl.bag",
        ),
    ]
}

fn scans(path: &Path, io: &IoConfig) -> Vec<Scan> {
    match load(path, io).unwrap_or_else(|e| panic!("{e}")) {
        (Input::Scans(s), _) => s,
        (Input::Points(_), _) => panic!("{}: no scans", path.display()),
    }
}

fn build(scans: Vec<Scan>, method: Method) -> Output {
    let mut cfg = Config::default();
    cfg.extract.method = method;
    run_input(Input::Scans(scans), LoadStats::default(), &cfg).expect("builds")
}

/// Issue 33, must show: each input kind written by `rosbags` from a log gives the log's
/// scans (same count, stamps, ranges and poses within 1e-9) and so, with every method,
/// the same segments (count within 2 %) and per-point error (within 1 %); a split bag
/// is one recording and one map; `linemap info` tells each kind ([`check_info`]). (A float32 range of the log, written as a float32 by
/// rosbags, reads back bit for bit; its quaternions are `sin`/`cos` of the half
/// heading, a unit in the last place off at most.)
#[test]
fn bags_of_every_kind_from_rosbags_build_the_logs_map() {
    if !rosbags_or_skip("bags_of_every_kind_from_rosbags_build_the_logs_map") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let io = IoConfig::default();
    let log = scans(&repo(OFFICE), &io);
    let maps: Vec<Output> = [Method::Incremental, Method::Offline, Method::Em]
        .into_iter()
        .map(|m| build(log.clone(), m))
        .collect();
    for (what, kind, flags, name) in kinds() {
        let out = dir.path().join(name);
        write(&out, kind, &flags);
        check_info(&out, what, kind, &flags, &io);
        let back = scans(&out, &io);
        assert_eq!(back.len(), log.len(), "{what}: scans");
        for (a, b) in log.iter().zip(&back) {
            assert!((a.stamp_s - b.stamp_s).abs() < 1e-9, "{what}: stamps");
            assert_eq!(a.ranges_m.len(), b.ranges_m.len(), "{what}: beams");
            let same = |x: f32, y: f32| x == y || (x.is_nan() && y.is_nan());
            assert!(
                a.ranges_m
                    .iter()
                    .zip(&b.ranges_m)
                    .all(|(x, y)| same(*x, *y)),
                "{what}: ranges"
            );
            let (p, q) = (&a.world_from_sensor, &b.world_from_sensor);
            let d =
                (p.x_m - q.x_m).abs() + (p.y_m - q.y_m).abs() + (p.theta_rad - q.theta_rad).abs();
            assert!(d < 1e-9, "{what}: pose {p:?} vs {q:?}");
        }
        for (m, a) in [Method::Incremental, Method::Offline, Method::Em]
            .into_iter()
            .zip(&maps)
        {
            let b = build(back.clone(), m);
            let (n0, n1) = (a.segments.len() as f64, b.segments.len() as f64);
            let (e0, e1) = (a.report.error.mean_m, b.report.error.mean_m);
            assert!(
                (n0 - n1).abs() <= 0.02 * n0,
                "{what}/{m}: {n0} vs {n1} segments"
            );
            assert!(
                (e0 - e1).abs() <= 0.01 * e0,
                "{what}/{m}: error {e0} vs {e1} m"
            );
        }
    }
}

/// `linemap info` on each kind: the format, the three topics with their counts, the
/// two transform edges, the scan topic and frames `build` picks; a split bag's two files
/// as one recording.
fn check_info(out: &Path, what: &str, kind: &str, flags: &[&str], io: &IoConfig) {
    let info = linemap::cli::info::info(out, io).unwrap_or_else(|e| panic!("{what}: {e}"));
    let want = match kind {
        "ros1" => "ros1",
        "mcap" => "storage mcap",
        _ => "storage sqlite3",
    };
    assert!(info.format.contains(want), "{what}: {}", info.format);
    if flags.contains(&"--compression") {
        assert!(info.format.contains("zstd"), "{what}: {}", info.format);
    }
    let split = flags.contains(&"--split");
    assert_eq!(
        info.files.len(),
        if split { 2 } else { 1 },
        "{what}: {:?}",
        info.files
    );
    assert_eq!(info.messages, 2 * 439 + 1, "{what}");
    let counts: Vec<(String, u64)> = info
        .topics
        .iter()
        .map(|t| (t.name.clone(), t.count))
        .collect();
    let want: Vec<(String, u64)> = [("/scan", 439), ("/tf", 439), ("/tf_static", 1)]
        .iter()
        .map(|(t, n)| (t.to_string(), *n))
        .collect();
    assert_eq!(counts, want, "{what}");
    let scan_type = &info.topics[0].type_name;
    assert!(
        scan_type.starts_with("sensor_msgs/") && scan_type.ends_with("LaserScan"),
        "{what}"
    );
    let edges: Vec<(String, String, bool)> = info
        .transforms
        .iter()
        .map(|e| (e.parent.clone(), e.child.clone(), e.is_static))
        .collect();
    assert_eq!(
        edges,
        vec![
            ("base_link".into(), "laser".into(), true),
            ("map".into(), "base_link".into(), false)
        ],
        "{what}"
    );
    let pick = info
        .build
        .as_ref()
        .unwrap_or_else(|e| panic!("{what}: {e}"));
    assert_eq!(pick.scan_topic.as_deref(), Some("/scan"), "{what}");
    assert_eq!(pick.scan_frame.as_deref(), Some("laser"), "{what}");
    assert!(
        (info.duration_s.unwrap() - 192.715038).abs() < 1e-6,
        "{what}"
    );
    let text = info.to_string();
    assert!(
        text.contains("/tf_static") && text.contains("Build reads:  /scan"),
        "{what}: {text}"
    );
}

/// `--topic scan` finds `/scan` (ROS name resolution); a topic the bag lacks is an error
/// listing what it holds.
#[test]
fn topic_names_resolve_as_ros_does() {
    if !rosbags_or_skip("topic_names_resolve_as_ros_does") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("r.bag");
    write(&bag, "ros1", &[]);
    let mut io = IoConfig {
        scan_topic: Some("scan".into()),
        ..IoConfig::default()
    };
    assert_eq!(scans(&bag, &io).len(), 439);
    io.scan_topic = Some("/front_scan".into());
    let e = load(&bag, &io).unwrap_err().to_string();
    assert!(
        e.contains("/front_scan") && e.contains("/tf_static (tf2_msgs/TFMessage, 1 messages)"),
        "{e}"
    );
    assert!(e.contains("r.bag"), "{e}");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_linemap"))
        .arg("info")
        .arg(&bag)
        .args(["--topic", "scan"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("Build reads:  /scan (named by --topic scan)"),
        "{text}"
    );
    assert!(text.contains("Format:       ros1 bag"), "{text}");
    // Output files are named by the bag (a rosbag2 yaml by its folder).
    use linemap::pipeline::output_stem;
    assert_eq!(output_stem(&bag), "r");
    assert_eq!(
        output_stem(&dir.path().join("robot").join("metadata.yaml")),
        "robot"
    );
    assert_eq!(output_stem(Path::new("robot_0.db3")), "robot_0");
}

/// `--start`/`--end` on a bag and on the CARMEN log it came from: the same scans, those
/// stamped in the window; absolute stamps (`@`) and seconds from the start agree; a
/// window with no scan is an error giving the ranges.
#[test]
fn a_time_window_on_a_bag_and_a_log() {
    if !rosbags_or_skip("a_time_window_on_a_bag_and_a_log") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("db");
    write(&bag, "sqlite3", &[]);
    let window = |start: &str, end: &str| IoConfig {
        start: Some(start.into()),
        end: Some(end.into()),
        ..IoConfig::default()
    };
    let all = scans(&repo(OFFICE), &IoConfig::default());
    let t0 = all.iter().map(|s| s.stamp_s).fold(f64::INFINITY, f64::min);
    let want: Vec<f64> = all
        .iter()
        .map(|s| s.stamp_s)
        .filter(|t| (t0 + 20.0..=t0 + 60.0).contains(t))
        .collect();
    assert!(
        want.len() > 10 && want.len() < all.len() / 2,
        "{} scans",
        want.len()
    );
    for (path, io) in [
        (repo(OFFICE), window("20", "60")),
        (bag.clone(), window("20", "60")),
        (
            repo(OFFICE),
            window(&format!("@{}", t0 + 20.0), &format!("@{}", t0 + 60.0)),
        ),
    ] {
        let got: Vec<f64> = scans(&path, &io).iter().map(|s| s.stamp_s).collect();
        assert_eq!(got.len(), want.len(), "{}", path.display());
        assert!(got.iter().zip(&want).all(|(a, b)| (a - b).abs() < 1e-9));
    }
    let (_, stats) = load(&bag, &window("20", "60")).unwrap();
    assert_eq!(stats.scans as usize, want.len());
    assert_eq!(
        stats.skipped_messages["scans outside --start/--end"] as usize,
        439 - want.len()
    );
    let e = load(&bag, &window("500", "600")).unwrap_err().to_string();
    assert!(
        e.contains("no scan lies in --start/--end") && e.contains("192.715038"),
        "{e}"
    );
    // `linemap info` with the window: the recording stays whole, the window tells the
    // scans `build` keeps; an empty window is `build`'s error.
    for path in [&bag, &repo(OFFICE)] {
        let what = path.display();
        let whole = linemap::cli::info::info(path, &IoConfig::default()).unwrap();
        assert!(whole.window.is_none(), "{what}");
        let info = linemap::cli::info::info(path, &window("20", "60")).unwrap();
        assert_eq!(info.start_s, whole.start_s, "{what}");
        assert_eq!(info.messages, whole.messages, "{what}");
        let w = info.window.as_ref().expect("a window");
        assert_eq!(w.scans as usize, want.len(), "{what}");
        assert_eq!(w.outside as usize, all.len() - want.len(), "{what}");
        assert!((w.start_s.unwrap() - want[0]).abs() < 1e-9, "{what}");
        assert!(
            (w.end_s.unwrap() - want[want.len() - 1]).abs() < 1e-9,
            "{what}"
        );
        assert!(info.to_string().contains("outside --start/--end"), "{what}");
        let empty = linemap::cli::info::info(path, &window("500", "600"));
        match empty {
            Ok(i) => assert!(
                matches!(&i.build, Err(e) if e.contains("no scan lies")) && i.window.is_none(),
                "{what}: {:?}",
                i.build
            ),
            Err(e) => assert!(e.to_string().contains("no scan lies"), "{what}: {e}"),
        }
    }
}

/// Bad input, each a clear error naming the file: a `.db3` without its `topics` table,
/// a folder whose metadata.yaml names an unknown compression or files that are not
/// there, a ROS 1 bag cut in the middle (what was read before the cut: a warning with
/// the byte; cut before any scan: an error saying so).
#[test]
fn bad_bags_of_the_new_kinds_are_clear_errors() {
    if !rosbags_or_skip("bad_bags_of_the_new_kinds_are_clear_errors") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let io = IoConfig::default();
    let err = |p: &Path| load(p, &io).unwrap_err().to_string();

    let db = dir.path().join("db");
    write(&db, "sqlite3", &[]);
    let file = db.join("db.db3");
    let conn = rusqlite::Connection::open(&file).unwrap();
    conn.execute_batch("DROP TABLE topics").unwrap();
    drop(conn);
    let e = err(&file);
    assert!(
        e.contains("table 'topics' is missing") && e.contains("db.db3"),
        "{e}"
    );

    let yaml = |p: &Path| p.join("metadata.yaml");
    let edit = |p: &Path, from: &str, to: &str| {
        let text = std::fs::read_to_string(yaml(p)).unwrap();
        assert!(text.contains(from), "{text}");
        std::fs::write(yaml(p), text.replace(from, to)).unwrap();
    };
    let zf = dir.path().join("zf");
    write(&zf, "mcap", &["--compression", "file"]);
    edit(&zf, "compression_format: zstd", "compression_format: lz5");
    let e = err(&zf);
    assert!(
        e.contains("compression_format 'lz5' is not supported") && e.contains("metadata.yaml"),
        "{e}"
    );

    let split = dir.path().join("split");
    write(&split, "sqlite3", &["--split"]);
    std::fs::remove_file(split.join("split_1.db3")).unwrap();
    let e = err(&split);
    assert!(
        e.contains("not there") && e.contains("split_1.db3") && e.contains("metadata.yaml"),
        "{e}"
    );
    let e = err(&yaml(&split));
    assert!(e.contains("split_1.db3"), "{e}");

    // lz4 frames decompress block by block, so the cut chunk gives what came before the
    // cut (a bz2 chunk is one 900 kB block: cut inside, it gives nothing).
    let bag = dir.path().join("r.bag");
    write(&bag, "ros1", &["--ros1-compression", "lz4"]);
    let bytes = std::fs::read(&bag).unwrap();
    let half = dir.path().join("half.bag");
    std::fs::write(&half, &bytes[..bytes.len() / 2]).unwrap();
    let (input, stats) = load(&half, &io).unwrap_or_else(|e| panic!("{e}"));
    let Input::Scans(s) = input else { panic!() };
    assert!(
        s.len() > 50 && s.len() < 439,
        "{} scans before the cut",
        s.len()
    );
    let w = stats.warnings.join("; ");
    assert!(
        w.contains("cut short at byte") && w.contains("complete messages before the cut"),
        "{w}"
    );
    let early = dir.path().join("early.bag");
    std::fs::write(&early, &bytes[..5000]).unwrap();
    let e = err(&early);
    assert!(e.contains("cut short") && e.contains("early.bag"), "{e}");
}
