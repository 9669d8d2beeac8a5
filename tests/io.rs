//! Integration tests: io (CARMEN and point-file loading, bad input).

use std::io::Write;
use std::path::{Path, PathBuf};

use linemap::Error;
use linemap::io::{Input, IoConfig, LoadStats, load};
use linemap::scan::{NO_RETURN, Pose2, Scan};

use crate::support::{real_logs, shared_data};

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("writing a fixture");
    p
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(bytes).expect("gzip");
    enc.finish().expect("gzip")
}

fn strict() -> IoConfig {
    IoConfig::default()
}

fn lenient() -> IoConfig {
    IoConfig {
        lenient: true,
        ..IoConfig::default()
    }
}

fn scans(input: Input) -> Vec<Scan> {
    match input {
        Input::Scans(s) => s,
        Input::Points(_) => panic!("expected scans"),
    }
}

/// A FLASER line with `ranges`, pose (x, y, theta) and stamp.
fn flaser(ranges: &[f32], x: f64, y: f64, t: f64, stamp: f64) -> String {
    let r: Vec<String> = ranges.iter().map(|r| format!("{r}")).collect();
    format!(
        "FLASER {} {} {x} {y} {t} {x} {y} {t} {stamp} host {stamp}\n",
        ranges.len(),
        r.join(" ")
    )
}

/// Loads `text` from a fresh file named `name`, returning the result and the path.
fn load_text(
    name: &str,
    text: &str,
    cfg: &IoConfig,
) -> (linemap::Result<(Input, LoadStats)>, PathBuf) {
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write(dir.path(), name, text.as_bytes());
    let r = load(&p, cfg);
    (r, p)
}

/// Asserts a parse error at `line` whose message names the file and contains `field`.
fn assert_parse_error(
    r: linemap::Result<(Input, LoadStats)>,
    path: &Path,
    line: usize,
    field: &str,
) -> String {
    let e = r.expect_err("expected an error");
    let msg = e.to_string();
    match &e {
        Error::Parse { line: l, .. } => assert_eq!(*l, line, "{msg}"),
        other => panic!("expected a parse error, got {other:?}"),
    }
    assert!(msg.contains(&format!("line {line},")), "{msg}");
    assert!(msg.contains(field), "field {field:?} not in {msg}");
    assert!(
        msg.contains(&path.display().to_string()),
        "path not in {msg}"
    );
    msg
}

// ---------------------------------------------------------------- real data

/// (folder, scans, valid points) from ../shared/data/README.md.
const REAL: &[(&str, u64, u64)] = &[
    ("fr079-gfs", 4_791, 1_688_756),
    ("fr101-gfs", 292, 92_565),
    ("intel-gfs", 910, 159_628),
    ("csail-gfs", 406, 142_659),
    ("csail-robotmapping", 686, 241_549),
    ("aces-gfs", 440, 78_569),
    ("edmonton-gfs", 340, 57_832),
    // README: 143,494 (readings within 1 m of the largest, 51.25 m, are no-returns). Our
    // rule agrees: the exact largest value occurs once, but 51.15 m (9,264 times) lies
    // within the margin, so 51.25 m is the sentinel. The 863 readings of exactly 50.00 m
    // (a probable second no-return code, SOURCE.md) stay valid by design: 50.00 m is 1.25
    // m below the sentinel and one value per scan is also what a real wall can give; the
    // rule only looks at the top of the range.
    ("acapulco-gfs", 861, 143_494),
    ("belgioioso-gfs", 395, 141_896),
    ("orebro-gfs", 237, 41_909),
    ("fr-campus-gfs", 2_008, 535_698),
    ("mrpt-gh25-real", 163, 175_054),
    ("mrpt-malaga-csfac", 99, 31_761),
    ("mrpt-localization-demo", 72, 25_870),
];

#[test]
fn every_real_log_loads_with_the_readme_counts() {
    if crate::support::shared_data_or_skip("every_real_log_loads_with_the_readme_counts").is_none()
    {
        return;
    }
    let logs = real_logs();
    assert!(
        !logs.is_empty(),
        "no logs under {}",
        shared_data().display()
    );
    let mut seen = Vec::new();
    for (folder, path) in &logs {
        let (input, stats) = load(path, &strict()).unwrap_or_else(|e| panic!("{e}"));
        let scans = scans(input);
        let &(_, want_scans, want_valid) = REAL
            .iter()
            .find(|r| r.0 == folder)
            .unwrap_or_else(|| panic!("no expected counts for {folder}"));
        assert_eq!(stats.format, "carmen");
        assert_eq!(
            stats.gzip,
            path.extension().is_some_and(|e| e == "gz"),
            "{folder}"
        );
        assert_eq!(stats.scans, want_scans, "{folder} scans");
        assert_eq!(scans.len() as u64, want_scans, "{folder} scans");
        assert_eq!(stats.valid_points, want_valid, "{folder} valid points");
        let returns: usize = scans.iter().map(Scan::return_count).sum();
        assert_eq!(returns as u64, want_valid, "{folder} returns in scans");
        let d = &stats.dropped;
        assert_eq!(
            stats.beams,
            stats.valid_points + d.max_range + d.non_positive + d.non_finite
        );
        assert_eq!(stats.skipped_broken_lines, 0);
        seen.push(folder.clone());
    }
    for (folder, _, _) in REAL {
        assert!(seen.iter().any(|s| s == folder), "{folder}: no log found");
    }
}

#[test]
fn fr079_details_match_source_md() {
    let Some(p) = crate::support::shared_file_or_skip(
        "fr079_details_match_source_md",
        "fr079-gfs/freiburg-079-corrected.log.gz",
    ) else {
        return;
    };
    let (input, stats) = load(&p, &strict()).unwrap();
    let scans = scans(input);
    // SOURCE.md: ODOM x9725, FLASER x4791, NEFF x4791, PARAM x187, # x2; 81.91 m sentinel.
    assert_eq!(stats.skipped_messages.get("ODOM"), Some(&9725));
    assert_eq!(stats.skipped_messages.get("NEFF"), Some(&4791));
    assert_eq!(stats.skipped_messages.get("PARAM"), Some(&187));
    assert_eq!(stats.skipped_messages.get("comment"), Some(&2));
    assert!((stats.sentinel_m.unwrap() - 81.91).abs() < 1e-4);
    assert_eq!(stats.dropped.max_range, 36_004);
    assert!(scans.iter().all(|s| s.ranges_m.len() == 360));
    assert!((scans[0].angle_min_rad + std::f64::consts::FRAC_PI_2).abs() < 1e-7);
    assert!((scans[0].angle_increment_rad - 0.5f64.to_radians()).abs() < 1e-7);
    // Stamps are seconds since the start of the log (0.227623 first), increasing.
    assert!((scans[0].stamp_s - 0.227623).abs() < 1e-9);
    assert!(scans.windows(2).all(|w| w[1].stamp_s >= w[0].stamp_s));
}

#[test]
fn robotlaser1_gh25_uses_explicit_angles_and_max_range() {
    let Some(p) = crate::support::shared_file_or_skip(
        "robotlaser1_gh25_uses_explicit_angles_and_max_range",
        "mrpt-gh25-real/gh25_real_top_laser.carmen.log.gz",
    ) else {
        return;
    };
    let (input, stats) = load(&p, &strict()).unwrap();
    let scans = scans(input);
    // SOURCE.md: 1081 beams from -135 deg at 0.25 deg; 1,149 invalid readings written as 0.
    assert!(scans.iter().all(|s| s.ranges_m.len() == 1081));
    assert!((scans[0].angle_min_rad - (-2.356194)).abs() < 1e-7);
    assert!((scans[0].angle_increment_rad - 0.004363).abs() < 1e-9);
    assert_eq!(stats.dropped.non_positive, 1_149);
    assert_eq!(stats.sentinel_m, None, "19.00 m tops are real returns");
}

// ---------------------------------------------------------------- good synthetic input

#[test]
fn gzip_round_trip_through_write_flaser() {
    let mut scans_in = Vec::new();
    for k in 0..30 {
        let mut ranges: Vec<f32> = (0..361)
            .map(|i| 1.0 + (i as f32) * 0.01 + k as f32 * 0.1)
            .collect();
        ranges[5] = NO_RETURN;
        ranges[6] = f32::NAN;
        scans_in.push(Scan {
            stamp_s: 100.0 + f64::from(k),
            world_from_sensor: Pose2 {
                x_m: f64::from(k) * 0.5,
                y_m: -1.25,
                theta_rad: 0.1 * f64::from(k),
            },
            angle_min_rad: -std::f64::consts::FRAC_PI_2,
            angle_increment_rad: 0.5f64.to_radians(),
            ranges_m: ranges,
        });
    }
    let mut text = Vec::new();
    linemap::io::carmen::write_flaser(&mut text, &scans_in, 81.91).unwrap();
    let dir = tempfile::tempdir().unwrap();
    // No .gz in the name: gzip is found by its magic bytes.
    let p = write(dir.path(), "roundtrip.log", &gzip(&text));
    let (input, stats) = load(&p, &strict()).unwrap();
    assert!(stats.gzip);
    let out = scans(input);
    assert_eq!(out.len(), scans_in.len());
    // 30 sentinel readings (beam 5 and beam 6 of every scan are written as 81.91).
    assert!((stats.sentinel_m.unwrap() - 81.91).abs() < 1e-4);
    assert_eq!(stats.dropped.max_range, 60);
    for (a, b) in scans_in.iter().zip(&out) {
        assert!((a.stamp_s - b.stamp_s).abs() < 1e-6);
        assert!((a.world_from_sensor.x_m - b.world_from_sensor.x_m).abs() < 1e-6);
        assert!((a.world_from_sensor.y_m - b.world_from_sensor.y_m).abs() < 1e-6);
        assert!((a.world_from_sensor.theta_rad - b.world_from_sensor.theta_rad).abs() < 1e-6);
        assert!((a.angle_min_rad - b.angle_min_rad).abs() < 1e-7);
        assert!((a.angle_increment_rad - b.angle_increment_rad).abs() < 1e-7);
        for (i, (ra, rb)) in a.ranges_m.iter().zip(&b.ranges_m).enumerate() {
            if i == 5 || i == 6 {
                assert_eq!(*rb, NO_RETURN);
            } else {
                assert!((ra - rb).abs() < 1e-3, "beam {i}: {ra} vs {rb}");
            }
        }
    }
}

#[test]
fn crlf_tabs_and_missing_timestamps_are_accepted() {
    let text = "# comment\r\nPARAM robot_front_laser_max 80.99\r\n\r\n\
                FLASER\t3\t1.0 2.0\t3.0 0.5 -0.5 1.0 0 0 0\r\n\
                ODOM 0 0 0 0 0 0 1.0 host 1.0\r\n\
                FLASER 3 1 2 3 1.5 2.5 0.0 1.5 2.5 0.0 42.5 host 42.6\r\n";
    let (r, _) = load_text("crlf.log", text, &strict());
    let (input, stats) = r.unwrap();
    let s = scans(input);
    assert_eq!(s.len(), 2);
    assert_eq!(s[0].ranges_m, vec![1.0, 2.0, 3.0]);
    assert_eq!(s[0].stamp_s, 0.0);
    assert_eq!(
        s[0].world_from_sensor,
        Pose2 {
            x_m: 0.5,
            y_m: -0.5,
            theta_rad: 1.0
        }
    );
    assert_eq!(s[1].stamp_s, 42.5);
    assert_eq!(stats.lines, 6);
    assert_eq!(stats.skipped_messages.get("comment"), Some(&1));
    assert_eq!(stats.skipped_messages.get("PARAM"), Some(&1));
    assert_eq!(stats.skipped_messages.get("ODOM"), Some(&1));
    assert_eq!(stats.skipped_messages.get("empty"), Some(&1));
    // Three beams: neither 180/181 nor 360/361, so 180 deg spread evenly.
    assert!((s[0].angle_min_rad + std::f64::consts::FRAC_PI_2).abs() < 1e-7);
    assert!((s[0].angle_increment_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-7);
}

#[test]
fn flaser_angle_conventions() {
    use linemap::io::carmen::flaser_angles;
    let deg = |d: f64| d.to_radians();
    for (n, step) in [(180, 1.0), (181, 1.0), (360, 0.5), (361, 0.5)] {
        let (a0, da) = flaser_angles(n);
        assert!(
            (a0 - deg(-90.0)).abs() < 1e-12 && (da - deg(step)).abs() < 1e-12,
            "n={n}"
        );
    }
    let (a0, da) = flaser_angles(91);
    assert!((a0 - deg(-90.0)).abs() < 1e-12 && (da - deg(2.0)).abs() < 1e-12);
}

#[test]
fn unknown_messages_are_skipped_and_counted() {
    let text = format!(
        "SYNC 1\nRLASER 1 2 3\nFOO bar\nNEFF 12\n{}",
        flaser(&[1.0, 2.0], 0.0, 0.0, 0.0, 1.0)
    );
    let (r, _) = load_text("k.log", &text, &strict());
    let (_, stats) = r.unwrap();
    for k in ["SYNC", "RLASER", "FOO", "NEFF"] {
        assert_eq!(stats.skipped_messages.get(k), Some(&1), "{k}");
    }
}

#[test]
fn robotlaser1_line_is_read() {
    let text = "ROBOTLASER1 0 -1.0 2.0 0.5 5.0 0.01 0 5 1.0 0 6.5 5.0 2.5 2 0.3 0.4 \
                10.0 20.0 0.25 11 21 0.3 0 0 0 0 0 77.5 host 77.6\n";
    let (r, _) = load_text("rl.log", text, &strict());
    let (input, stats) = r.unwrap();
    let s = scans(input);
    assert_eq!(s[0].angle_min_rad, -1.0);
    assert_eq!(s[0].angle_increment_rad, 0.5);
    assert_eq!(
        s[0].world_from_sensor,
        Pose2 {
            x_m: 10.0,
            y_m: 20.0,
            theta_rad: 0.25
        }
    );
    assert_eq!(s[0].stamp_s, 77.5);
    assert_eq!(s[0].ranges_m[0], 1.0);
    assert!(s[0].ranges_m[1].is_nan());
    assert_eq!(s[0].ranges_m[2], NO_RETURN);
    assert_eq!(
        s[0].ranges_m[3], NO_RETURN,
        "reading == max range is a no-return"
    );
    assert_eq!(s[0].ranges_m[4], 2.5);
    assert_eq!(stats.dropped.max_range, 2);
    assert_eq!(stats.dropped.non_positive, 1);
    assert_eq!(stats.valid_points, 2);
}

#[test]
fn non_finite_and_non_positive_readings_are_counted() {
    let text = flaser(
        &[1.0, f32::NAN, f32::INFINITY, 0.0, -1.0, 2.0],
        0.0,
        0.0,
        0.0,
        1.0,
    );
    let (r, _) = load_text("d.log", &text, &strict());
    let (input, stats) = r.unwrap();
    let s = scans(input);
    assert_eq!(stats.dropped.non_finite, 2);
    assert_eq!(stats.dropped.non_positive, 2);
    assert_eq!(stats.dropped.max_range, 0);
    assert_eq!(stats.valid_points, 2);
    assert!(s[0].ranges_m[1..5].iter().all(|r| r.is_nan()));
}

#[test]
fn sentinel_rule() {
    // 12 readings of 81.91 (>= 10): sentinel; 81.0 lies within 1 m below it, 80.5 not.
    let mut text = String::new();
    for _ in 0..12 {
        text += &flaser(&[81.91, 81.0, 80.5, 3.0], 0.0, 0.0, 0.0, 1.0);
    }
    let (r, _) = load_text("s.log", &text, &strict());
    let (input, stats) = r.unwrap();
    let s = scans(input);
    assert!((stats.sentinel_m.unwrap() - 81.91).abs() < 1e-4);
    assert_eq!(stats.dropped.max_range, 24);
    assert_eq!(s[0].ranges_m, vec![NO_RETURN, NO_RETURN, 80.5, 3.0]);

    // Only 9 equal tops: no sentinel, everything is a return.
    let mut text = String::new();
    for k in 0..9 {
        text += &flaser(&[81.91, 80.0 + k as f32 * 0.1, 3.0], 0.0, 0.0, 0.0, 1.0);
    }
    let (r, _) = load_text("s2.log", &text, &strict());
    let (_, stats) = r.unwrap();
    assert_eq!(stats.sentinel_m, None);
    assert_eq!(stats.dropped.max_range, 0);

    // Many distinct quantised values near the top, none a large share: no sentinel,
    // though some values repeat 10 times (linemap's simulated circle log).
    let mut text = String::new();
    for k in 0..24 {
        let mut r: Vec<f32> = (0..50)
            .map(|i| 8.0 + (i as f32) * 0.01 + (k % 2) as f32 * 0.005)
            .collect();
        r.push(2.0);
        text += &flaser(&r, 0.0, 0.0, 0.0, 1.0);
    }
    let (r, _) = load_text("s7.log", &text, &strict());
    let (_, stats) = r.unwrap();
    assert_eq!(stats.sentinel_m, None);
    assert_eq!(stats.valid_points, 24 * 51);
    // ... but the same file passes with a tiny share required.
    let cfg = IoConfig {
        sentinel_min_share: 0.001,
        ..strict()
    };
    let (r, _) = load_text("s7.log", &text, &cfg);
    assert!(r.unwrap().1.sentinel_m.is_some());

    // Acapulco's shape: the code (51.15) repeats, a stray 51.25 tops it once.
    let mut text = flaser(&[51.25, 2.0], 0.0, 0.0, 0.0, 1.0);
    for _ in 0..10 {
        text += &flaser(&[51.15, 50.3, 50.2, 2.0], 0.0, 0.0, 0.0, 1.0);
    }
    let (r, _) = load_text("s3.log", &text, &strict());
    let (_, stats) = r.unwrap();
    assert!((stats.sentinel_m.unwrap() - 51.25).abs() < 1e-4);
    // 51.25, then 51.15 and 50.3 (>= 50.25) in each of 10 scans; 50.2 is a return.
    assert_eq!(stats.dropped.max_range, 21);

    // A configured max range adds to it (50.2 m goes too); the sentinel is unchanged.
    let cfg = IoConfig {
        max_range_m: Some(50.0),
        ..strict()
    };
    let (r, _) = load_text("s4.log", &text, &cfg);
    let (_, stats) = r.unwrap();
    assert!((stats.sentinel_m.unwrap() - 51.25).abs() < 1e-4);
    assert_eq!(stats.dropped.max_range, 31);
    assert_eq!(stats.valid_points, 11);
    // A wider margin reaches 50.2 m as well.
    let cfg = IoConfig {
        sentinel_margin_m: 1.1,
        ..strict()
    };
    let (r, _) = load_text("s5.log", &text, &cfg);
    assert_eq!(r.unwrap().1.dropped.max_range, 31);
    // ROBOTLASER1 scans never take part: 12 equal tops below the declared max stay returns.
    let mut text = String::new();
    for _ in 0..12 {
        text += "ROBOTLASER1 0 -1.0 1.0 1.0 80.0 0.01 0 2 30.0 2.0 0 0 0 0 0 0 0 0 0 0 0 0 1 h 1\n";
    }
    let (r, _) = load_text("s6.log", &text, &strict());
    let (_, stats) = r.unwrap();
    assert_eq!(stats.sentinel_m, None);
    assert_eq!(stats.valid_points, 24);
}

/// Issue 11 regression: a log whose ranges are all the same value (a round room seen
/// from its centre) was refused as all-sentinel; those readings are returns.
#[test]
fn all_equal_ranges_are_returns_not_a_sentinel() {
    let mut text = String::new();
    for k in 0..20 {
        text += &flaser(&[2.5; 30], 0.0, 0.0, 0.1 * k as f64, k as f64);
    }
    let (r, _) = load_text("round.log", &text, &strict());
    let (input, stats) = r.expect("loads");
    assert_eq!(stats.sentinel_m, None);
    assert_eq!(stats.dropped.max_range, 0);
    assert!(
        scans(input)
            .iter()
            .all(|s| s.ranges_m.iter().all(|&r| r == 2.5))
    );
}

#[test]
fn point_file_loads_as_points() {
    let (r, _) = load_text("pts.txt", "# x y\n1 2\n3.5\t4\r\n", &strict());
    let (input, stats) = r.unwrap();
    let Input::Points(map) = input else {
        panic!("expected points")
    };
    assert_eq!(map.points.len(), 2);
    assert!(map.scans.is_empty());
    assert_eq!(stats.format, "points");
    assert_eq!(stats.valid_points, 2);
}

// ---------------------------------------------------------------- bad input

#[test]
fn truncated_line_is_a_parse_error() {
    let text = format!(
        "{}FLASER 3 1.0 2.0",
        flaser(&[1.0, 2.0, 3.0], 0.0, 0.0, 0.0, 1.0)
    );
    let (r, p) = load_text("trunc.log", &text, &strict());
    assert_parse_error(r, &p, 2, "range 3 of 3");
}

#[test]
fn truncated_pose_is_a_parse_error() {
    let (r, p) = load_text("pose.log", "FLASER 2 1.0 2.0 0 0 0 0\n", &strict());
    let msg = assert_parse_error(r, &p, 1, "odom_y (field 9)");
    assert!(
        msg.contains("expected at least 10 fields") && msg.contains("got 8"),
        "{msg}"
    );
}

#[test]
fn non_numeric_field_is_a_parse_error() {
    let (r, p) = load_text("nan.log", "FLASER 3 1.0 abc 2.0 0 0 0 0 0 0\n", &strict());
    let msg = assert_parse_error(r, &p, 1, "range 2 of 3 (field 4)");
    assert!(msg.contains("expected a number, got 'abc'"), "{msg}");
    let (r, p) = load_text("cnt.log", "FLASER three 1.0\n", &strict());
    assert_parse_error(r, &p, 1, "num_readings (field 2)");
}

#[test]
fn fewer_ranges_than_declared_is_a_parse_error() {
    // Declares 4, holds 3, full tail: the pose shifts and the hostname lands on a number.
    let (r, p) = load_text(
        "few.log",
        "FLASER 4 1 2 3 0 0 0 0 0 0 12.5 host 12.6\n",
        &strict(),
    );
    let msg = assert_parse_error(r, &p, 1, "ipc_timestamp");
    assert!(msg.contains("fewer than the 4 readings"), "{msg}");
    // Hand-written, no tail: too few fields.
    let (r, p) = load_text("few2.log", "FLASER 4 1 2 3 0 0 0 0 0 0\n", &strict());
    let msg = assert_parse_error(r, &p, 1, "odom_theta");
    assert!(
        msg.contains("expected at least 12 fields") && msg.contains("got 11"),
        "{msg}"
    );
}

#[test]
fn huge_declared_count_is_refused_before_allocating() {
    let (r, p) = load_text("huge.log", "FLASER 4000000000 1 2 3\n", &strict());
    let msg = assert_parse_error(r, &p, 1, "num_readings (field 2)");
    assert!(
        msg.contains("4000000000") && msg.contains("max_beams_per_scan = 100000"),
        "{msg}"
    );
    let (r, p) = load_text("huge2.log", "FLASER 99999999999999999999999 1\n", &strict());
    assert_parse_error(r, &p, 1, "num_readings");
    let text = "ROBOTLASER1 0 -1.0 2.0 0.5 5.0 0.01 0 2 1.0 2.0 4000000000 0 0 0\n";
    let (r, p) = load_text("huge3.log", text, &strict());
    assert_parse_error(r, &p, 1, "num_remissions (field 12)");
}

#[test]
fn non_finite_pose_is_a_parse_error() {
    let (r, p) = load_text("pose.log", "FLASER 2 1.0 2.0 nan 0 0 0 0 0\n", &strict());
    let msg = assert_parse_error(r, &p, 1, "x (field 5)");
    assert!(msg.contains("finite"), "{msg}");
    let text = "ROBOTLASER1 0 -1.0 2.0 0.5 5.0 0.01 0 1 1.0 0 1 inf 0 0 0 0 0 0 0 0 0 1 h 1\n";
    let (r, p) = load_text("pose2.log", text, &strict());
    assert_parse_error(r, &p, 1, "laser_y (field 13)");
}

/// ROBOTLASER1 angles are bounded as the ROS 2 reader's are: a start angle beyond two
/// turns, an increment beyond one, or no increment between several readings is an error
/// naming the line and field (such lines used to load, every beam's direction noise,
/// and the build ended with "no points left after filtering").
#[test]
fn absurd_robotlaser1_angles_are_parse_errors() {
    let line = |start: &str, res: &str| {
        format!(
            "ROBOTLASER1 0 {start} 2.0 {res} 5.0 0.01 0 2 1.0 1.1 0 0 0 0 0 0 0 0 0 0 0 0 1 h 1\n"
        )
    };
    let (r, p) = load_text("start.log", &line("-1e300", "0.5"), &strict());
    let msg = assert_parse_error(r, &p, 1, "start_angle (field 3)");
    assert!(msg.contains("within +-12.566 rad"), "{msg}");
    let (r, p) = load_text("res.log", &line("-1.0", "1e300"), &strict());
    let msg = assert_parse_error(r, &p, 1, "angular_res (field 5)");
    assert!(msg.contains("within +-6.283 rad"), "{msg}");
    let (r, p) = load_text("zero.log", &line("-1.0", "0"), &strict());
    let msg = assert_parse_error(r, &p, 1, "angular_res (field 5)");
    assert!(msg.contains("non-zero increment"), "{msg}");
    // Within the bounds (a negative increment sweeps the other way) it loads.
    let (r, _) = load_text("ok.log", &line("1.0", "-0.5"), &strict());
    assert!(r.is_ok());
}

#[test]
fn truncated_robotlaser1_is_a_parse_error() {
    let (r, p) = load_text("rl.log", "ROBOTLASER1 0 -1.0 2.0 0.5\n", &strict());
    assert_parse_error(r, &p, 1, "max_range (field 6)");
    let (r, p) = load_text(
        "rl2.log",
        "ROBOTLASER1 0 -1.0 2.0 0.5 5.0 0.01 0 3 1 2\n",
        &strict(),
    );
    assert_parse_error(r, &p, 1, "range 3 of 3 (field 12)");
}

#[test]
fn empty_file_and_no_valid_points_are_empty_input() {
    for (name, text) in [
        ("empty.log", ""),
        ("comments.log", "# nothing\n\n"),
        ("zeros.log", "FLASER 3 0 0 0 0 0 0 0 0 0\n"),
        ("odom.log", "ODOM 0 0 0 0 0 0 1 h 1\n"),
    ] {
        let (r, p) = load_text(name, text, &strict());
        let e = r.expect_err(name);
        assert!(matches!(e, Error::EmptyInput { .. }), "{name}: {e:?}");
        assert!(e.to_string().contains(&p.display().to_string()), "{e}");
    }
}

#[test]
fn corrupt_and_truncated_gzip_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        dir.path(),
        "bad.log.gz",
        &[0x1f, 0x8b, 8, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9],
    );
    let e = load(&p, &strict()).expect_err("corrupt gzip");
    assert!(matches!(e, Error::Io { .. }), "{e:?}");
    assert!(e.to_string().contains("bad.log.gz"), "{e}");

    let mut text = String::new();
    for k in 0..200 {
        text += &flaser(&[1.0 + k as f32, 2.0, 3.0], 0.0, 0.0, 0.0, 1.0);
    }
    let gz = gzip(text.as_bytes());
    for cut in [gz.len() / 2, gz.len() - 4, 12] {
        let p = write(dir.path(), "cut.log.gz", &gz[..cut]);
        let e = load(&p, &strict()).expect_err("truncated gzip");
        assert!(matches!(e, Error::Io { .. } | Error::Parse { .. }), "{e:?}");
        assert!(e.to_string().contains("cut.log.gz"), "{e}");
    }
}

#[test]
fn directory_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let e = load(dir.path(), &strict()).expect_err("directory");
    assert!(matches!(e, Error::Unsupported { .. }), "{e:?}");
    assert!(e.to_string().contains("directory"), "{e}");
    let e = load(&dir.path().join("missing.log"), &strict()).expect_err("missing");
    assert!(
        matches!(e, Error::Io { .. }) && e.to_string().contains("missing.log"),
        "{e}"
    );
}

#[test]
fn unsupported_content_names_the_line() {
    let (r, p) = load_text("x.csv", "# header\nx,y\n1,2\n", &strict());
    let e = r.expect_err("unsupported");
    assert!(matches!(e, Error::Unsupported { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("line 2") && msg.contains(&p.display().to_string()),
        "{msg}"
    );
}

#[test]
fn lenient_mode_skips_and_counts_broken_lines() {
    let good = flaser(&[1.0, 2.0], 0.0, 0.0, 0.0, 1.0);
    let mut text = String::new();
    for k in 0..8 {
        text += &good;
        text += &format!("FLASER 2 1.0 bad{k} 0 0 0 0 0 0\n");
    }
    text += "FLASER 4000000000\n";
    let (r, p) = load_text("len.log", &text, &strict());
    assert_parse_error(r, &p, 2, "range 2 of 2");
    let (r, _) = load_text("len.log", &text, &lenient());
    let (input, stats) = r.unwrap();
    assert_eq!(scans(input).len(), 8);
    assert_eq!(stats.skipped_broken_lines, 9);
    assert_eq!(
        stats.broken_line_examples.len(),
        linemap::io::BROKEN_LINE_EXAMPLES
    );
    assert!(
        stats.broken_line_examples[0].starts_with("line 2, field range 2 of 2"),
        "{:?}",
        stats.broken_line_examples
    );
    assert!(stats.broken_line_examples[1].starts_with("line 4,"));
    assert!(stats.broken_line_examples[0].contains("len.log"));
}

#[test]
fn many_chunks_give_the_same_result_as_one() {
    // ~1 MB of lines crosses several parallel chunks; the first error and the scans must
    // not depend on where the chunks are cut.
    let mut text = String::new();
    let ranges: Vec<f32> = (0..181).map(|i| 1.0 + i as f32 * 0.01).collect();
    for k in 0..1200 {
        text += &flaser(&ranges, k as f64, 0.0, 0.0, k as f64);
    }
    let (r, _) = load_text("big.log", &text, &strict());
    let (input, stats) = r.unwrap();
    let s = scans(input);
    assert_eq!(stats.lines, 1200);
    assert!(s.iter().enumerate().all(|(k, s)| s.stamp_s == k as f64));
    text += "FLASER 1 x 0 0 0 0 0 0\n";
    let (r, p) = load_text("big.log", &text, &strict());
    assert_parse_error(r, &p, 1201, "range 1 of 1");
}

#[test]
fn binary_file_is_unsupported() {
    // An MRPT simplemap (binary) next to its CARMEN conversion; gzipped too.
    for name in [
        "mrpt-gh25-real/gh25_real_top_laser.simplemap",
        "mrpt-malaga-csfac/malaga-cs-fac-building.simplemap.gz",
    ] {
        let Some(p) = crate::support::shared_file_or_skip("binary_file_is_unsupported", name)
        else {
            continue;
        };
        let e = load(&p, &strict()).expect_err(name);
        assert!(
            matches!(e, Error::Unsupported { .. } | Error::EmptyInput { .. }),
            "{name}: {e:?}"
        );
        assert!(
            e.to_string()
                .contains(name.rsplit('/').next().unwrap_or(name)),
            "{e}"
        );
    }
}

/// Issue 30: text is read as a stream, so `io.max_input_bytes` bounds one line, not
/// the file. A gzip of 4 MB of zeros (one endless line) is refused naming the line, the
/// file and the key, after reading little more than the limit; a plain file over the
/// limit in short lines loads whole (it used to be refused).
#[test]
fn a_line_over_the_limit_is_a_clear_error_and_the_file_is_not_bounded() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    // 4 MB of zeros in a few kilobytes of gzip.
    let bomb = dir.path().join("zeros.log.gz");
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    gz.write_all(&vec![0u8; 4 << 20]).unwrap();
    let bytes = gz.finish().unwrap();
    assert!(bytes.len() < 20_000);
    std::fs::write(&bomb, &bytes).unwrap();
    let cfg = linemap::io::IoConfig {
        max_input_bytes: 1 << 20,
        ..linemap::io::IoConfig::default()
    };
    let err = linemap::io::load(&bomb, &cfg).unwrap_err().to_string();
    assert!(
        err.contains("io.max_input_bytes")
            && err.contains("line 1,")
            && err.contains("after decompression")
            && err.contains("zeros.log.gz"),
        "{err}"
    );
    let plain = dir.path().join("big.txt");
    std::fs::write(&plain, "0 0\n".repeat(300_000)).unwrap();
    let (_, stats) = linemap::io::load(&plain, &cfg).unwrap();
    assert_eq!(stats.valid_points, 300_000);
    assert_eq!(stats.lines, 300_000);
}

/// A named pipe at `dir/name` that a thread feeds `bytes`: a file whose size the reader
/// cannot know beforehand, as `<(...)`, `/dev/stdin` or `/dev/zero`. The writer stops
/// quietly when the reader closes early; it is not joined, so a reader that never opens
/// the pipe cannot hang the test.
#[cfg(unix)]
fn pipe_of(dir: &Path, name: &str, bytes: Vec<u8>) -> PathBuf {
    let p = dir.join(name);
    let made = std::process::Command::new("mkfifo").arg(&p).status();
    assert!(made.is_ok_and(|s| s.success()), "mkfifo {}", p.display());
    let q = p.clone();
    std::thread::spawn(move || {
        if let Ok(mut f) = std::fs::OpenOptions::new().write(true).open(&q) {
            let _ = f.write_all(&bytes);
        }
    });
    p
}

/// Pipes stream like files: a pipe of short lines larger than `io.max_input_bytes`
/// loads whole (it used to be refused), and a pipe of one endless line (as
/// `/dev/zero`, which once OOM-killed `linemap build` at 24 GB) is refused after
/// little more than the limit, naming the line, the file and the key.
#[cfg(unix)]
#[test]
fn pipes_stream_and_one_endless_line_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = IoConfig {
        max_input_bytes: 1 << 20,
        ..IoConfig::default()
    };
    let big = pipe_of(dir.path(), "big.fifo", "0 0\n".repeat(1 << 19).into_bytes());
    let (input, stats) = load(&big, &cfg).unwrap();
    assert!(matches!(input, Input::Points(_)));
    assert_eq!(stats.valid_points, 1 << 19);
    let zeros = pipe_of(dir.path(), "zeros.fifo", vec![b'0'; 3 << 20]);
    let err = load(&zeros, &cfg).map(|_| ()).unwrap_err().to_string();
    assert!(
        err.contains("line 1,") && err.contains("io.max_input_bytes") && err.contains("zeros.fifo"),
        "{err}"
    );
}

/// Gzip through a pipe streams too: a gzip bomb of short lines loads, a pipe of empty
/// gzip members is an empty input, and a small gzip pipe loads as a gzip file does.
#[cfg(unix)]
#[test]
fn gzip_from_a_pipe_streams() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = IoConfig {
        max_input_bytes: 1 << 20,
        ..IoConfig::default()
    };
    let bomb = gzip(&"0 0\n".repeat(1 << 20).into_bytes());
    assert!(bomb.len() < 50_000);
    let p = pipe_of(dir.path(), "bomb.fifo", bomb);
    let (_, stats) = load(&p, &cfg).unwrap();
    assert!(stats.gzip && stats.valid_points == 1 << 20, "{stats:?}");
    let empty_member = gzip(b"");
    let members = empty_member.repeat((2 << 20) / empty_member.len());
    let p = pipe_of(dir.path(), "members.fifo", members);
    let err = load(&p, &cfg).map(|_| ()).unwrap_err().to_string();
    assert!(
        err.contains("empty") && err.contains("members.fifo"),
        "{err}"
    );
    let p = pipe_of(dir.path(), "ok.fifo", gzip(b"1 2\n3 4\n"));
    let (_, stats) = load(&p, &cfg).unwrap();
    assert!(stats.gzip && stats.valid_points == 2, "{stats:?}");
}

/// A pose that is not finite is an error naming the scan and the field, and nothing of
/// that scan is written (the reader would refuse the line).
#[test]
fn writing_a_non_finite_pose_is_an_error() {
    let scan = |x_m: f64| Scan {
        stamp_s: 1.0,
        world_from_sensor: Pose2 {
            x_m,
            y_m: 0.0,
            theta_rad: 0.0,
        },
        // FLASER's own layout for 3 beams (-90 degrees every 90), so only the pose is wrong.
        angle_min_rad: -std::f64::consts::FRAC_PI_2,
        angle_increment_rad: std::f64::consts::FRAC_PI_2,
        ranges_m: vec![1.0, 2.0, 3.0],
    };
    let mut out = Vec::new();
    let e = linemap::io::carmen::write_flaser(&mut out, &[scan(0.0), scan(f64::NAN)], 81.91)
        .unwrap_err();
    assert_eq!(e.kind(), std::io::ErrorKind::InvalidData);
    let e = e.to_string();
    assert!(
        e.contains("scan 1") && e.contains("x_m") && e.contains("NaN"),
        "{e}"
    );
    let text = String::from_utf8(out).unwrap();
    assert_eq!(text.lines().count(), 1, "{text}");
    assert!(!text.contains("NaN"), "{text}");
}

/// Map files (`eval`, `render`, `compare`'s truth) are read under the input limit too:
/// a map from a pipe over `io.max_input_bytes` is refused with the file and the key
/// named (it used to be read whole, so `eval /dev/zero` had no bound), and one under it
/// reads as a file does.
#[cfg(unix)]
#[test]
fn map_files_are_bounded_by_the_input_limit() {
    let dir = tempfile::tempdir().unwrap();
    let big = pipe_of(dir.path(), "big.map.fifo", vec![b' '; 3 << 20]);
    let err = linemap::eval::read_line_map(&big, 1 << 20)
        .map(|_| ())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("exceeds the limit of 1048576")
            && err.contains("io.max_input_bytes")
            && err.contains("big.map.fifo"),
        "{err}"
    );
    let map = br#"{"segments": [{"start": [0, 0], "end": [1, 0]}]}"#.to_vec();
    let ok = pipe_of(dir.path(), "ok.map.fifo", map);
    let (_, segments) = linemap::eval::read_line_map(&ok, 1 << 20).unwrap();
    assert_eq!(segments.len(), 1);
}

/// Issue 32: coordinates so far from the origin that an `f64` there resolves less than
/// a millimetre (a log at 1e15 m resolves 0.125 m) are refused with the scan or point,
/// the coordinate and the resolution; UTM-sized coordinates (5e6 m) load.
#[test]
fn far_coordinates_are_refused_not_silently_coarse() {
    let r = [1.0f32, 1.0, 1.0];
    let text = format!(
        "{}{}",
        flaser(&r, 0.0, 0.0, 0.0, 1.0),
        flaser(&r, 1e15, 2.0, 0.0, 2.0)
    );
    let (res, p) = load_text("far.log", &text, &strict());
    let e = res.expect_err("a pose at 1e15 m").to_string();
    assert!(
        e.contains("scan 2")
            && e.contains("pose's x")
            && e.contains("1.250e-1 m")
            && e.contains(&p.display().to_string()),
        "{e}"
    );
    let utm = format!(
        "{}{}",
        flaser(&r, 5e6, 4e6, 0.0, 1.0),
        flaser(&r, 5e6 + 1.0, 4e6, 0.0, 2.0)
    );
    let (res, _) = load_text("utm.log", &utm, &strict());
    let s = scans(res.unwrap_or_else(|e| panic!("{e}")).0);
    assert_eq!(s.len(), 2);
    let (res, _) = load_text("far.xy", "0 0\n1 1\n2 -3e12\n", &strict());
    let e = res.expect_err("a point at 3e12 m").to_string();
    assert!(e.contains("point 3") && e.contains("its y"), "{e}");
}
