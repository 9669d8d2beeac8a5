//! Integration tests: cli (the `linemap` binary: eval, exit codes, error messages).

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::support::assert_success;

fn linemap() -> Command {
    Command::new(env!("CARGO_BIN_EXE_linemap"))
}

fn write(path: &Path, text: &str) {
    std::fs::write(path, text).expect("writing a test file");
}

const ROOM: &str = r#"{"segments": [
  {"start": [0, 0], "end": [5, 0]},
  {"start": [5, 0], "end": [5, 4]},
  {"start": [5, 4], "end": [0, 4]},
  {"start": [0, 4], "end": [0, 0]}
]}"#;

#[test]
fn eval_of_truth_against_itself_prints_perfect_json() {
    let dir = tempfile::tempdir().unwrap();
    let truth = dir.path().join("room.truth.json");
    write(&truth, ROOM);
    let out = linemap()
        .args(["eval"])
        .arg(&truth)
        .arg("--truth")
        .arg(&truth)
        .output()
        .unwrap();
    assert_success(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let near = |k: &str, want: f64| (v[k].as_f64().unwrap() - want).abs() < 1e-9;
    assert!(near("coverage", 1.0), "{v}");
    assert!(near("precision", 1.0));
    assert_eq!(v["phantom_length_m"].as_f64(), Some(0.0));
    assert_eq!(v["lines"]["true_pos"].as_f64(), Some(1.0));
    assert_eq!(v["lines"]["false_pos"].as_f64(), Some(0.0));
    assert!(v["error"].is_null(), "no log, no per-point error");
}

#[test]
fn eval_of_shifted_map_and_brief_output() {
    let dir = tempfile::tempdir().unwrap();
    let truth = dir.path().join("t.json");
    let map = dir.path().join("m.json");
    write(&truth, ROOM);
    write(
        &map,
        r#"{"frame": "world", "units": "m", "method": "hand",
            "segments": [{"start": [0, 0.1], "end": [5, 0.1]},
                         {"start": [1, 2], "end": [3, 2]}]}"#,
    );
    let out = linemap()
        .arg("eval")
        .arg(&map)
        .arg("--truth")
        .arg(&truth)
        .arg("--brief")
        .output()
        .unwrap();
    assert_success(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["coverage"].as_f64(), Some(0.0), "{v}");
    assert!((v["phantom_length_m"].as_f64().unwrap() - 2.0).abs() < 1e-6);
    assert_eq!(v["lines"]["matches"].as_u64(), Some(0));
    assert_eq!(v["walls"].as_array().map(Vec::len), Some(0));
}

#[test]
fn eval_errors_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let truth = dir.path().join("t.json");
    write(&truth, ROOM);
    // Missing map file: exit 1, the path in the message.
    let missing = dir.path().join("nope.json");
    let out = linemap()
        .arg("eval")
        .arg(&missing)
        .arg("--truth")
        .arg(&truth)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("nope.json") && err.contains("reading map"),
        "{err}"
    );
    // Broken JSON: the file and the line.
    let bad = dir.path().join("bad.json");
    write(&bad, "{\"segments\": [\n  {\"start\": [0, 0]}\n]}");
    let out = linemap()
        .arg("eval")
        .arg(&bad)
        .arg("--truth")
        .arg(&truth)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.json") && err.contains("line 2"), "{err}");
    // No --truth: only the figures that need none (the duplicated share).
    let out = linemap().arg("eval").arg(&truth).output().unwrap();
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("\"duplicates\"") && !text.contains("coverage"),
        "{text}"
    );
    // No map: a usage error, exit 2.
    let out = linemap().arg("eval").output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}

/// `eval` and `render` read the map under `io.max_input_bytes`: an endless map
/// (`/dev/zero`) is refused at the limit with the file and the key named, instead of
/// being read until memory runs out.
#[cfg(unix)]
#[test]
fn an_endless_map_is_refused_at_the_input_limit() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("small.json");
    write(&cfg, r#"{"io": {"max_input_bytes": 1048576}}"#);
    let log = dir.path().join("pts.txt");
    write(&log, "0 0\n1 0\n");
    for args in [
        vec!["eval", "/dev/zero"],
        vec!["render", "/dev/zero", "--log"],
    ] {
        let mut cmd = linemap();
        cmd.args(&args);
        if args[0] == "render" {
            cmd.arg(&log).arg("-o").arg(dir.path().join("out.png"));
        }
        let out = cmd.arg("--config").arg(&cfg).output().unwrap();
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("/dev/zero") && err.contains("io.max_input_bytes"),
            "{args:?}: {err}"
        );
    }
}

#[test]
fn compare_reports_failures_without_crashing() {
    // A folder without logs is an error; a broken log is reported as failed, on stderr
    // (even with --quiet) and by the exit code, and the report is still written.
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let out = linemap().arg("compare").arg(&empty).output().unwrap();
    assert_eq!(out.status.code(), Some(1));

    let data = dir.path().join("data");
    std::fs::create_dir(&data).unwrap();
    write(&data.join("broken.log"), "FLASER not a number\n");
    let out_dir = dir.path().join("report");
    let out = linemap()
        .arg("compare")
        .arg(&data)
        .arg("--out-dir")
        .arg(&out_dir)
        .arg("--quiet")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("compare: failed: broken: load:") && err.contains("1 of 1 inputs failed"),
        "{err}"
    );
    let md = std::fs::read_to_string(out_dir.join("README.md")).unwrap();
    assert!(
        md.contains("| broken |") && md.contains("failed: load"),
        "{md}"
    );
    assert!(out_dir.join("figures.png").is_file());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("compare.json")).unwrap())
            .unwrap();
    assert_eq!(json["datasets"].as_array().map(Vec::len), Some(1));
}

/// `compare` of a good and a broken log: progress with counts on a pipe (datasets n/N,
/// runs n/N on each, sweep points named), every file it wrote named on stdout, the
/// failure named on stderr and exit code 1; the good log's runs are all there.
#[test]
fn compare_counts_its_progress_and_names_what_it_wrote() {
    let dir = tempfile::tempdir().unwrap();
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let broken = dir.path().join("broken.log");
    write(&broken, "FLASER 3 1.0 x 3.0 0 0 0 0 0 0\n");
    let out_dir = dir.path().join("report");
    let out = linemap()
        .arg("compare")
        .arg(repo.join("data/office.log.gz"))
        .arg(&broken)
        .args(["--methods", "incremental,offline", "--no-scan-extractors"])
        .args([
            "--sweep",
            "incremental:extract.incremental.split_merge.split_threshold_m=0.05",
            "--sweep",
            "offline:extract.offline.accu_min=12,20",
            "--out-dir",
        ])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    for line in [
        "compare: [1/2] office: load and filter",
        "compare: office: run 1/5: incremental",
        "compare: office: run 2/5: offline",
        "compare: office: run 5/5: sweep offline extract.offline.accu_min=20",
        "compare: [1/2] office: done\n",
        "compare: [2/2] broken: load and filter",
        "compare: failed: broken: load:",
        "1 of 2 inputs failed",
    ] {
        assert!(err.contains(line), "{line}: {err}");
    }
    let said = String::from_utf8_lossy(&out.stdout);
    let wrote: Vec<&str> = said
        .lines()
        .filter_map(|l| l.strip_prefix("wrote "))
        .collect();
    for f in [
        "README.md",
        "index.html",
        "compare.json",
        "figures.png",
        "office.maps.png",
    ] {
        assert!(
            wrote.iter().any(|w| w.ends_with(f)),
            "{f} not named: {said}"
        );
    }
    for w in &wrote {
        assert!(Path::new(w).is_file(), "{w}");
    }
}

/// `linemap build <file> --out-dir <dir>` on a broken file: non-zero exit, a message
/// naming the file and line, nothing written.
#[test]
fn bad_input_exits_non_zero_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let cases: [(&str, &[u8], &str); 3] = [
        (
            "broken.log",
            b"FLASER 3 1.0 2.0 3.0 0 0 0 0 0 0\nFLASER 3 1.0 x 3.0 0 0 0 0 0 0\n",
            "line 2, field range 2 of 3",
        ),
        (
            "huge.log",
            b"FLASER 4000000000 1 2\n",
            "line 1, field num_readings",
        ),
        ("empty.log", b"", "empty file"),
    ];
    for (name, bytes, want) in cases {
        let input = dir.path().join(name);
        std::fs::write(&input, bytes).unwrap();
        let res = Command::new(env!("CARGO_BIN_EXE_linemap"))
            .arg("build")
            .arg(&input)
            .arg("--out-dir")
            .arg(&out)
            .arg("--quiet")
            .output()
            .unwrap();
        assert!(!res.status.success(), "{name}: exit {:?}", res.status);
        let stderr = String::from_utf8_lossy(&res.stderr);
        assert!(stderr.contains(want), "{name}: {stderr}");
        assert!(stderr.contains(name), "{name}: {stderr}");
        let left: Vec<_> = std::fs::read_dir(&out).unwrap().collect();
        assert!(
            left.is_empty(),
            "{name}: files left in the out dir: {left:?}"
        );
    }
}

/// A folder without logs as input is refused with a clear message (a folder with logs is
/// a batch, see `a_batch_build_goes_past_a_failing_input`).
#[test]
fn directory_input_exits_non_zero() {
    let dir = tempfile::tempdir().unwrap();
    let res = Command::new(env!("CARGO_BIN_EXE_linemap"))
        .arg("build")
        .arg(dir.path())
        .arg("--out-dir")
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    assert!(!res.status.success());
    let err = String::from_utf8_lossy(&res.stderr);
    assert!(
        err.contains(
            "no .log, .log.gz, .clf, .clf.gz, .carmen, .carmen.gz, .mcap, .db3 or .bag files"
        ),
        "{err}"
    );
    assert!(!dir.path().join("out").exists());
}

/// `linemap build data/office.log.gz --png --svg --dxf`, then `linemap eval` of the map
/// against the office truth with the log: the exports hold the map's segments, the
/// scores are those of a good map.
#[test]
fn build_exports_and_eval_of_the_office_log() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let log = root.join("data/office.log.gz");
    let truth = root.join("data/office.truth.json");
    let dir = tempfile::tempdir().unwrap();
    let out = linemap()
        .arg("build")
        .arg(&log)
        .args(["--png", "--svg", "--dxf", "--quiet", "--out-dir"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_success(&out);
    let file = |ext: &str| dir.path().join(format!("office.incremental.{ext}"));
    let map_path = file("lines.json");
    let map: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&map_path).unwrap()).unwrap();
    let segs = map["segments"].as_array().unwrap();
    assert!(segs.len() > 10);

    let svg = std::fs::read_to_string(file("svg")).unwrap();
    assert_eq!(svg.matches("<line ").count(), segs.len());
    let first = svg.lines().find(|l| l.starts_with("<line")).unwrap();
    let x1 = segs[0]["start"][0].as_f64().unwrap();
    let y1 = segs[0]["start"][1].as_f64().unwrap();
    assert!(first.contains(&format!("x1=\"{x1:.6}\"")), "{first}");
    assert!(first.contains(&format!("y1=\"{:.6}\"", -y1)), "{first}");
    let dxf = std::fs::read_to_string(file("dxf")).unwrap();
    assert_eq!(dxf.matches("\n  0\nLINE\n  8\nWALLS\n").count(), segs.len());
    let png = image::open(file("png")).unwrap();
    assert!(png.width() > 100 && png.height() > 100);

    let out = linemap()
        .arg("eval")
        .arg(&map_path)
        .arg("--truth")
        .arg(&truth)
        .arg("--log")
        .arg(&log)
        .arg("--brief")
        .output()
        .unwrap();
    assert_success(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["coverage"].as_f64().unwrap() > 0.8, "{v}");
    assert!(v["precision"].as_f64().unwrap() > 0.8, "{v}");
    assert!(v["lines"]["true_pos"].as_f64().unwrap() > 0.5, "{v}");
    assert!(v["error"]["mean_m"].as_f64().unwrap() < 0.03, "{v}");
    assert!(v["points"].as_u64().unwrap() > 1000);
}

/// `synth`'s world options are checked before anything is simulated: a share outside
/// 0..1, a NaN noise and walls thicker than the rooms allow (they used to be built: 1e9
/// m walls gave 92 million km of truth walls) are errors naming the flag, and nothing is
/// written.
#[test]
fn synth_refuses_impossible_worlds() {
    let dir = tempfile::tempdir().unwrap();
    for (args, flag) in [
        (vec!["--wall-thickness", "0.6"], "--wall-thickness"),
        (vec!["--wall-thickness", "1e9"], "--wall-thickness"),
        (vec!["--pose-noise", "nan", "0.3"], "--pose-noise"),
        (vec!["--parked", "2"], "--parked"),
    ] {
        let out = linemap()
            .arg("synth")
            .args(&args)
            .arg("--out-dir")
            .arg(dir.path())
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(flag), "{args:?}: {err}");
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    // The bound itself is accepted.
    let out = linemap()
        .args(["synth", "--wall-thickness", "0.5", "-q", "--out-dir"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `compare --baseline` with a path that is not a folder is an error naming it, before
/// any run (a mistyped baseline used to leave the report's baseline column empty
/// without a word).
#[test]
fn compare_refuses_a_missing_baseline() {
    let dir = tempfile::tempdir().unwrap();
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = linemap()
        .arg("compare")
        .arg(repo.join("data/office.log.gz"))
        .arg("--baseline")
        .arg(dir.path().join("no-such-maps"))
        .arg("--out-dir")
        .arg(dir.path().join("report"))
        .arg("-q")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--baseline") && err.contains("no-such-maps"),
        "{err}"
    );
    assert!(!dir.path().join("report").exists());
}

/// `compare --map-width-px` out of its range (100 to 20000) is a usage error naming the
/// flag; it used to be clamped to 50 pixels (0) or tried at any size.
#[test]
fn compare_refuses_an_impossible_map_width() {
    let dir = tempfile::tempdir().unwrap();
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    for width in ["0", "99", "20001"] {
        let out = linemap()
            .arg("compare")
            .arg(repo.join("data/office.log.gz"))
            .args(["--map-width-px", width, "-q", "--out-dir"])
            .arg(dir.path().join("report"))
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{width}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("--map-width-px"), "{width}: {err}");
        assert!(!dir.path().join("report").exists());
    }
}

/// Issue 15: `synth` and `compare` with their default paths, run in a copy of the
/// repository's `data/` and `maps/`, write under `out/` and change no committed file.
#[test]
fn default_paths_leave_committed_files_alone() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let mut before = Vec::new();
    for sub in ["data", "maps"] {
        std::fs::create_dir_all(dir.path().join(sub)).unwrap();
        for e in std::fs::read_dir(repo.join(sub)).unwrap().flatten() {
            if e.path().is_file() {
                let to = dir.path().join(sub).join(e.file_name());
                std::fs::copy(e.path(), &to).unwrap();
                before.push((to.clone(), std::fs::read(&to).unwrap()));
            }
        }
    }
    let run = |args: &[&str]| {
        let out = linemap()
            .args(args)
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    run(&["synth", "--seed", "7", "-q"]);
    run(&[
        "compare",
        "data/office.log.gz",
        "--methods",
        "incremental,offline",
        "--no-sweep",
        "-q",
    ]);
    for (path, bytes) in &before {
        assert!(
            std::fs::read(path).unwrap() == *bytes,
            "{} changed",
            path.display()
        );
    }
    assert!(dir.path().join("out/office.log.gz").is_file());
    assert!(dir.path().join("out/compare/README.md").is_file());
}

/// Issue 11: an absurd thread count is a clear error, not a minute of thread start-up.
#[test]
fn too_many_threads_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = linemap()
        .args(["build", "--threads", "5000", "--out-dir"])
        .arg(dir.path())
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("threads") && err.contains("5000"), "{err}");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

/// Issue 11: a stage's limit error names the input file, and a saturated count reads
/// "too many to count" instead of 18446744073709551615.
#[test]
fn limit_errors_name_the_file_and_do_not_print_saturated_counts() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.json");
    write(&cfg, r#"{"render": {"metres_per_pixel": 1e-300}}"#);
    let out = linemap()
        .args(["build", "data/office.log.gz", "--png", "--config"])
        .arg(&cfg)
        .arg("--out-dir")
        .arg(dir.path().join("o"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("office.log.gz") && err.contains("too many to count"),
        "{err}"
    );
    assert!(!err.contains("18446744073709551615"), "{err}");
}

/// Issue 11: one stray point far from 60 wall points (1e4 to 1e300 m) gives every
/// method a map or a clear error naming the file, never a panic or an abort.
#[test]
fn a_far_stray_point_gives_a_map_or_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    for far in ["1e4", "1e6", "1e9", "1e15", "1e300"] {
        let mut text = String::new();
        for i in 0..30 {
            text += &format!(
                "{} 0\n0 {}\n",
                f64::from(i) * 0.05,
                f64::from(i) * 0.05 + 0.05
            );
        }
        text += &format!("{far} {far}\n");
        let input = dir.path().join(format!("p{far}.xy"));
        write(&input, &text);
        for method in ["incremental", "offline", "em"] {
            let out = linemap()
                .args(["build", "--method", method, "-q", "--out-dir"])
                .arg(dir.path().join("out"))
                .arg(&input)
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            match out.status.code() {
                Some(0) => {}
                Some(1) => assert!(
                    err.contains(&format!("p{far}.xy")) && !err.contains("panicked"),
                    "{method} at {far}: {err}"
                ),
                code => panic!("{method} at {far}: exit {code:?}: {err}"),
            }
        }
    }
}

/// A map with far or absurdly long segments (a 5,000 km one, one at 1e300 m) gives
/// `eval` figures in bounded time and `render` the picture of the log's building (the
/// far segment's ends lie outside the map's core and are cut, and the legend says so),
/// never a panic (the samples along segments are capped, see `eval.sample_step_m`).
#[test]
fn eval_and_render_of_far_segments_do_not_panic() {
    let dir = tempfile::tempdir().unwrap();
    let log = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/office.log.gz");
    for (name, seg) in [
        ("long", "[0, 0], \"end\": [5e6, 0]"),
        ("far", "[1e300, 0], \"end\": [-1e300, 0]"),
    ] {
        let map = dir.path().join(format!("{name}.json"));
        write(&map, &format!("{{\"segments\": [{{\"start\": {seg}}}]}}"));
        let out = linemap().arg("eval").arg(&map).output().unwrap();
        assert_success(&out);
        let out = linemap()
            .arg("render")
            .arg(&map)
            .arg("--log")
            .arg(&log)
            .arg("-o")
            .arg(dir.path().join(format!("{name}.png")))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{name}: {err}");
        let png = image::open(dir.path().join(format!("{name}.png"))).unwrap();
        assert!(
            png.width() < 2000 && png.height() < 2000,
            "{name}: the office's size, not the segment's: {} x {}",
            png.width(),
            png.height()
        );
    }
}

/// A build without `--png --svg` after one with them leaves no old picture or export
/// beside the new map.
#[test]
fn a_rebuild_removes_the_old_sets_optional_files() {
    let dir = tempfile::tempdir().unwrap();
    let log = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/office.log.gz");
    let out = dir.path().join("out");
    let build = |extra: &[&str]| {
        let o = linemap()
            .arg("build")
            .arg(&log)
            .arg("--out-dir")
            .arg(&out)
            .arg("-q")
            .args(extra)
            .output()
            .unwrap();
        assert_success(&o);
    };
    build(&["--png", "--svg"]);
    assert!(out.join("office.incremental.png").is_file());
    assert!(out.join("office.incremental.svg").is_file());
    std::fs::write(out.join("notes.txt"), b"mine").unwrap();
    build(&["--svg"]);
    assert_eq!(
        file_names(&out),
        [
            ".linemap",
            "notes.txt",
            "office.incremental.lines.json",
            "office.incremental.report.json",
            "office.incremental.svg"
        ]
    );
}

/// Issue 11: a build whose map cannot be put in place leaves the folder as it was: no new
/// PNG or report beside the old map, no temporary files; stale temporary files of a
/// killed run are removed by the next build.
#[test]
fn a_failed_build_leaves_the_old_output_set_and_no_temp_files() {
    let dir = tempfile::tempdir().unwrap();
    let log = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/office.log.gz");
    let out = dir.path().join("out");
    let build = |extra: &[&str]| {
        linemap()
            .arg("build")
            .arg(&log)
            .arg("--out-dir")
            .arg(&out)
            .args(["--png", "--svg"])
            .args(extra)
            .output()
            .unwrap()
    };
    let first = build(&[]);
    assert_success(&first);
    let read = |name: &str| std::fs::read(out.join(name)).unwrap();
    let (png, svg, report) = (
        read("office.incremental.png"),
        read("office.incremental.svg"),
        read("office.incremental.report.json"),
    );
    // A killed run's leftovers, one of them an hour old.
    let stale = out.join(".linemap-killed");
    std::fs::write(&stale, b"partial").unwrap();
    std::fs::File::options()
        .write(true)
        .open(&stale)
        .unwrap()
        .set_modified(std::time::SystemTime::now() - std::time::Duration::from_secs(3600))
        .unwrap();
    // The map's place is taken by a non-empty folder: the last rename fails.
    std::fs::remove_file(out.join("office.incremental.lines.json")).unwrap();
    std::fs::create_dir(out.join("office.incremental.lines.json")).unwrap();
    std::fs::write(out.join("office.incremental.lines.json/x"), b"").unwrap();
    let second = build(&["--method", "incremental", "--threads", "1"]);
    assert!(!second.status.success());
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(err.contains("office.incremental.lines.json"), "{err}");
    assert_eq!(read("office.incremental.png"), png, "the old PNG is back");
    assert_eq!(read("office.incremental.svg"), svg);
    assert_eq!(read("office.incremental.report.json"), report);
    assert_eq!(
        file_names(&out),
        [
            ".linemap",
            "office.incremental.lines.json",
            "office.incremental.png",
            "office.incremental.report.json",
            "office.incremental.svg"
        ],
        "no temporary files left, the stale one removed"
    );
}

/// Issue 32: the temporary files of a killed run (named for their owner's pid and start
/// time) are gone after the next run in that folder, even a young one and even when
/// that run fails; a file whose owner cannot be told stays until it is old.
#[test]
fn a_failing_build_removes_the_temp_files_of_killed_runs() {
    if !Path::new("/proc/self/stat").exists() {
        use std::io::Write;
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED a_failing_build_removes_the_temp_files_of_killed_runs: no /proc on \
             this machine, so owners cannot be told"
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let mut gone = std::process::Command::new("true").spawn().unwrap();
    let pid = gone.id();
    gone.wait().unwrap();
    let killed = out.join(format!(".linemap-{pid}-12345-partial"));
    let unknown = out.join(".linemap-partial");
    std::fs::write(&killed, b"partial").unwrap();
    std::fs::write(&unknown, b"partial").unwrap();
    let bad = dir.path().join("bad.log");
    std::fs::write(&bad, b"FLASER 3 1.0 1.0\n").unwrap();
    let st = linemap()
        .arg("build")
        .arg(&bad)
        .arg("--out-dir")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!st.status.success());
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(err.contains("removed 1 temporary files"), "{err}");
    assert!(!killed.exists(), "the killed run's file is gone");
    assert!(unknown.exists(), "a young file of an unknown owner stays");
}

/// Issue 11: a batch build goes past a failing input, names it, writes `batch.json` and
/// exits 1; a folder input builds every log in it.
#[test]
fn a_batch_build_goes_past_a_failing_input() {
    let dir = tempfile::tempdir().unwrap();
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("data");
    let logs = dir.path().join("logs");
    std::fs::create_dir(&logs).unwrap();
    std::fs::copy(data.join("circle.log.gz"), logs.join("circle.log.gz")).unwrap();
    write(&logs.join("broken.log"), "FLASER 3 1.0 2.0\n");
    let out = dir.path().join("out");
    let res = linemap()
        .arg("build")
        .arg(data.join("office.log.gz"))
        .arg(&logs)
        .arg("--out-dir")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(res.status.code(), Some(1));
    let err = String::from_utf8_lossy(&res.stderr);
    assert!(err.contains("broken.log"), "{err}");
    assert!(err.contains("1 of 3 inputs failed"), "{err}");
    for built in [
        "office.incremental.lines.json",
        "circle.incremental.lines.json",
    ] {
        assert!(out.join(built).is_file(), "{built}");
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("batch.json")).unwrap()).unwrap();
    assert_eq!(summary["inputs"], 3);
    assert_eq!(summary["failed"], 1);
    let entries = summary["entries"].as_array().unwrap();
    let broken = entries
        .iter()
        .find(|e| e["input"].as_str().unwrap().ends_with("broken.log"))
        .unwrap();
    assert_eq!(broken["ok"], false);
    assert!(
        broken["error"].as_str().unwrap().contains("line 1"),
        "{broken}"
    );
    assert!(
        entries
            .iter()
            .filter(|e| e["ok"] == true)
            .all(|e| e["segments"].as_u64() > Some(0))
    );
}

/// Issue 12: `convert` writes a bag that `build` reads back into the same map, and
/// `build --mcap --ros-map --geojson` writes the robotics outputs: a GeoJSON
/// FeatureCollection with one LineString per segment, a map_server YAML naming its PGM
/// with a grid of the filter's size holding occupied, free and unknown cells, an MCAP
/// file with the three map topics.
#[test]
fn convert_and_the_robotics_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let bag = d.join("office.mcap");
    let log = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/office.log.gz");
    let st = linemap()
        .args([
            "convert",
            log.to_str().unwrap(),
            "-o",
            bag.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_success(&st);
    for (input, out) in [(&bag, d.join("a")), (&log, d.join("b"))] {
        let st = linemap()
            .args([
                "build",
                input.to_str().unwrap(),
                "-q",
                "--mcap",
                "--ros-map",
                "--geojson",
            ])
            .arg("--out-dir")
            .arg(&out)
            .output()
            .unwrap();
        assert_success(&st);
    }
    let lines = |p: PathBuf| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
    };
    let (a, b) = (
        lines(d.join("a/office.incremental.lines.json")),
        lines(d.join("b/office.incremental.lines.json")),
    );
    assert_eq!(a["segments"], b["segments"], "the bag's map is the log's");
    let n = a["segments"].as_array().unwrap().len();

    let g = lines(d.join("a/office.incremental.geojson"));
    assert_eq!(g["type"], "FeatureCollection");
    let f = g["features"].as_array().unwrap();
    assert_eq!(f.len(), n);
    assert_eq!(f[0]["geometry"]["type"], "LineString");
    assert_eq!(
        f[0]["geometry"]["coordinates"][0],
        a["segments"][0]["start"]
    );
    assert!(f[0]["properties"]["support"].as_u64().unwrap() > 0);
    assert!(f[0]["properties"]["cov"].is_array());

    let yaml = std::fs::read_to_string(d.join("a/office.incremental.map.yaml")).unwrap();
    assert!(yaml.contains("image: office.incremental.map.pgm"), "{yaml}");
    for key in [
        "resolution: 0.05",
        "origin: [",
        "negate: 0",
        "occupied_thresh: 0.65",
        "free_thresh: 0.196",
    ] {
        assert!(yaml.contains(key), "{key}: {yaml}");
    }
    let pgm = std::fs::read(d.join("a/office.incremental.map.pgm")).unwrap();
    let text = String::from_utf8_lossy(&pgm[..20]).into_owned();
    let mut it = text.split_whitespace();
    assert_eq!(it.next(), Some("P5"));
    let (w, h): (usize, usize) = (
        it.next().unwrap().parse().unwrap(),
        it.next().unwrap().parse().unwrap(),
    );
    let report = lines(d.join("a/office.incremental.report.json"));
    // The picture of the free space needs the misses wherever a beam passed.
    assert_eq!(report["config"]["grid"]["free_space"], "everywhere");
    assert_eq!(
        w as u64,
        report["filter"]["grid_width_cells"].as_u64().unwrap()
    );
    assert_eq!(
        h as u64,
        report["filter"]["grid_height_cells"].as_u64().unwrap()
    );
    let cells = &pgm[pgm.len() - w * h..];
    let count = |v: u8| cells.iter().filter(|&&c| c == v).count();
    let (occ, free, unknown) = (count(0), count(254), count(205));
    assert_eq!(occ + free + unknown, w * h);
    assert!(
        occ > 1000 && free > 10 * occ && unknown > 0,
        "{occ} {free} {unknown}"
    );

    let m = std::fs::read(d.join("a/office.incremental.mcap")).unwrap();
    let topics: std::collections::BTreeSet<String> = mcap::MessageStream::new(&m)
        .unwrap()
        .map(|msg| msg.unwrap().channel.topic.clone())
        .collect();
    let want = ["/linemap/markers", "/linemap/points", "/linemap/scene"];
    assert_eq!(topics.iter().map(String::as_str).collect::<Vec<_>>(), want);

    // --ros-map without the filter's grid is a clear error naming the input.
    let st = linemap()
        .args([
            "build",
            bag.to_str().unwrap(),
            "-q",
            "--ros-map",
            "--no-filter",
        ])
        .arg("--out-dir")
        .arg(d.join("c"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(
        !st.status.success() && err.contains("--ros-map") && err.contains("office.mcap"),
        "{err}"
    );
}

/// Checks that `text` is one well-formed XML element tree (tags balanced and properly
/// nested, one root) whose root is `<svg`; returns the tag names seen.
fn check_xml(text: &str, what: &str) -> Vec<String> {
    let body = text.trim();
    assert!(body.starts_with("<svg"), "{what}: starts {:?}", &body[..40]);
    let mut stack: Vec<String> = Vec::new();
    let mut names = Vec::new();
    let mut roots = 0;
    let mut rest = body;
    while let Some(i) = rest.find('<') {
        let j = rest[i..].find('>').map(|j| i + j).expect("unclosed tag");
        let tag = &rest[i + 1..j];
        rest = &rest[j + 1..];
        if tag.starts_with('?') || tag.starts_with('!') {
            continue;
        }
        if let Some(name) = tag.strip_prefix('/') {
            let open = stack.pop().unwrap_or_default();
            assert_eq!(open, name.trim(), "{what}: </{name}> closes <{open}>");
            continue;
        }
        let name: String = tag
            .chars()
            .take_while(|c| !c.is_whitespace() && *c != '/')
            .collect();
        if stack.is_empty() {
            roots += 1;
        }
        names.push(name.clone());
        if !tag.ends_with('/') {
            stack.push(name);
        }
    }
    assert!(stack.is_empty(), "{what}: unclosed {stack:?}");
    assert_eq!(roots, 1, "{what}: one root element");
    names
}

/// Issue 15: `compare` writes every figure as SVG and PNG, an SVG map per dataset and
/// method, and an `index.html` that shows them with the tables' numbers.
#[test]
fn compare_writes_vector_figures_maps_and_a_web_page() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("report");
    let out = linemap()
        .arg("compare")
        .arg(repo.join("data/office.log.gz"))
        .args(["--methods", "incremental,offline", "--no-scan-extractors"])
        .args([
            "--sweep",
            "incremental:extract.incremental.split_merge.split_threshold_m=0.035,0.11",
            "--sweep",
            "offline:extract.offline.accu_min=12",
            "-q",
            "--out-dir",
        ])
        .arg(&out_dir)
        .output()
        .unwrap();
    assert_success(&out);
    let read = |name: &str| {
        std::fs::read_to_string(out_dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
    };

    // Figures: well-formed SVG with labelled axes and units; PNGs that decode, readable.
    let figures = read("figures.svg");
    check_xml(&figures, "figures.svg");
    for label in [
        "segments (count)",
        "extraction + merge (s, log axis)",
        "mean distance to the map (cm)",
        "office",
        "incremental",
        "offline",
    ] {
        assert!(figures.contains(label), "figures.svg lacks {label:?}");
    }
    let sweep = read("sweep.svg");
    check_xml(&sweep, "sweep.svg");
    for label in [
        "segments (count, log axis)",
        "error per point (cm)",
        "extract.offline.accu_min",
        // Each point labelled with its setting.
        "0.035",
        "0.11",
    ] {
        assert!(sweep.contains(label), "sweep.svg lacks {label:?}");
    }
    for png in ["figures.png", "sweep.png", "office.maps.png"] {
        let img = image::open(out_dir.join(png)).unwrap_or_else(|e| panic!("{png}: {e}"));
        assert!(img.width() >= 1200 || png.ends_with("maps.png"), "{png}");
        // Text and bars: not a blank page.
        let rgb = img.to_rgb8();
        let dark = rgb
            .pixels()
            .filter(|p| p.0.iter().all(|&c| c < 100))
            .count();
        assert!(dark > 500, "{png}: {dark} dark pixels");
    }

    // The maps: one SVG per method, a line per segment, the points bounded.
    let json: serde_json::Value = serde_json::from_str(&read("compare.json")).unwrap();
    let ds = &json["datasets"][0];
    for (k, method) in ["incremental", "offline"].iter().enumerate() {
        let name = format!("office.{method}.svg");
        let svg = read(&name);
        let tags = check_xml(&svg, &name);
        let segments = ds["runs"][k]["figures"]["segments"].as_u64().unwrap();
        assert!(segments > 10);
        let lines = tags.iter().filter(|t| *t == "line").count() as u64;
        assert_eq!(lines, segments, "{name}");
        assert!(svg.contains("viewBox=\""), "{name}");
        assert!(svg.len() < 200_000, "{name}: {} bytes", svg.len());
        assert_eq!(ds["map_svgs"][k]["file"].as_str(), Some(name.as_str()));
    }

    // The page: self-contained, showing the figures, the maps and the tables' numbers.
    let html = read("index.html");
    let md = read("README.md");
    assert!(html.starts_with("<!DOCTYPE html>") && html.trim_end().ends_with("</html>"));
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "no external links"
    );
    for file in [
        "figures.svg",
        "sweep.svg",
        "office.incremental.svg",
        "office.offline.svg",
    ] {
        assert!(
            html.contains(&format!("src=\"{file}\"")),
            "index.html lacks {file}"
        );
    }
    for (k, run) in ds["runs"].as_array().unwrap().iter().enumerate() {
        let f = &run["figures"];
        let err = format!("{:.2}", f["error"]["mean_m"].as_f64().unwrap() * 100.0);
        let segs = f["segments"].as_u64().unwrap().to_string();
        for cell in [&err, &segs] {
            assert!(
                md.contains(&format!("| {cell} |")),
                "run {k}: README lacks {cell}"
            );
            assert!(
                html.contains(&format!(">{cell}</td>")),
                "run {k}: html lacks {cell}"
            );
        }
    }
    assert!(md.contains("[index.html](index.html)"));
}

/// Issue 15: help texts name the papers (Sack & Burgard, Nguyen et al., the IST
/// landmark-matching paper), never by a bare file number such as "001".
#[test]
fn help_texts_cite_papers_by_name() {
    let top = linemap().arg("--help").output().unwrap();
    assert_success(&top);
    let top = String::from_utf8_lossy(&top.stdout).into_owned();
    let commands: Vec<String> = top
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .filter(|c| c != "help")
        .collect();
    assert!(commands.len() >= 8, "{commands:?}");
    let mut all = top;
    for c in &commands {
        let out = linemap().args([c.as_str(), "--help"]).output().unwrap();
        assert_success(&out);
        all.push_str(&String::from_utf8_lossy(&out.stdout));
    }
    for word in all.split(|ch: char| !ch.is_ascii_alphanumeric()) {
        assert!(
            !matches!(word, "000" | "001" | "002"),
            "bare paper number {word:?} in the help texts"
        );
    }
    assert!(all.contains("Sack & Burgard"), "no paper named");
    assert!(all.contains("Nguyen et al."), "no paper named");
}

/// The summary line's error says which points it is over: all (nothing added), some
/// (the share within 1 m of a segment), or none, instead of a mean of 0.00 cm over no
/// points, and an empty map's length is 0.0 m, not -0.0 m.
#[test]
fn the_summary_line_says_which_points_its_error_is_over() {
    let dir = tempfile::tempdir().unwrap();
    let summary = |name: &str, text: &str| {
        let input = dir.path().join(name);
        write(&input, text);
        let out = linemap()
            .args(["build", "--method", "offline", "--out-dir"])
            .arg(dir.path())
            .arg(&input)
            .output()
            .unwrap();
        assert_success(&out);
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let wall: String = (0..300)
        .map(|i| format!("{} 0\n", f64::from(i) * 0.01))
        .collect();
    let all = summary("wall.txt", &wall);
    assert!(all.contains("cm p95,") && !all.contains("within"), "{all}");
    // One point in 100 lies 10 m off: the error is over the other 99.
    let stray: String = (0..3).map(|k| format!("{k} 10\n")).collect();
    let some = summary("stray.txt", &format!("{wall}{stray}"));
    assert!(
        some.contains("of the 99.0 % of points within 1 m"),
        "{some}"
    );
    let none = summary("two.txt", "0 0\n1 0\n");
    assert!(
        none.contains("0 segments (0.0 m)") && none.contains("no point within 1 m of a segment"),
        "{none}"
    );
}

/// Issue 15: with stderr not a terminal (a file, a pipe), a build names each stage
/// with its time as it ends, in order, then one summary line.
#[test]
fn build_names_each_stage_on_a_plain_stderr() {
    let dir = tempfile::tempdir().unwrap();
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = linemap()
        .arg("build")
        .arg(repo.join("data/office.log.gz"))
        .arg("--out-dir")
        .arg(dir.path())
        .output()
        .unwrap();
    assert_success(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    let mut at = 0;
    for stage in ["load", "filter", "incremental", "merge", "evaluate"] {
        let needle = format!(": {stage} ");
        let found = err[at..]
            .find(&needle)
            .unwrap_or_else(|| panic!("stage {stage} missing or out of order in:\n{err}"));
        at += found + needle.len();
    }
    let summary = String::from_utf8_lossy(&out.stdout);
    assert_eq!(summary.lines().count(), 1, "{summary}");
    assert!(summary.contains("segments"), "{summary}");
    // The long stages say what they counted: both passes of the filter over every
    // beam, every scan integrated.
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("office.incremental.report.json")).unwrap(),
    )
    .unwrap();
    let beams = report["input"]["beams"].as_u64().unwrap();
    let scans = report["input"]["scans"].as_u64().unwrap();
    // Each count is report.json's: the beams, once per pass.
    assert!(
        err.contains(&format!(
            "({beams} beams traversed for hits, {beams} beams traversed for misses)"
        )),
        "{err}"
    );
    assert!(
        err.contains(&format!("({scans} scans integrated)")),
        "{err}"
    );
    // EM and the offline method count their rounds and peaks.
    for (method, what) in [("em", "EM rounds"), ("offline", "Hough peaks examined")] {
        let out = linemap()
            .arg("build")
            .arg(repo.join("data/office.log.gz"))
            .args(["--method", method, "--out-dir"])
            .arg(dir.path())
            .output()
            .unwrap();
        assert_success(&out);
        let err = String::from_utf8_lossy(&out.stderr);
        let line = err
            .lines()
            .find(|l| l.contains(&format!(": {method} ")))
            .unwrap_or_else(|| panic!("no {method} line in:\n{err}"));
        // The stage's counts, "(n what, m other)": EM's seed counts its scans too.
        let n: u64 = line
            .rsplit_once(" (")
            .and_then(|(_, r)| r.strip_suffix(')'))
            .and_then(|r| {
                r.split(", ")
                    .find_map(|c| c.strip_suffix(&format!(" {what}")))
            })
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no count of {what} in {line:?}"));
        assert!(n >= 1, "{line}");
    }
}

/// The names of the files in `dir`, sorted.
fn file_names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// A reader that has gone (`linemap config | head`) ends the program quietly with
/// success, not with a panic: the pipe's read end is closed before the program starts,
/// so its first write fails.
#[test]
fn a_closed_stdout_is_not_a_panic() {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = linemap()
        .arg("config")
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}: {stderr}", out.status);
    assert!(stderr.is_empty(), "{stderr}");
}

/// A registration flag for a registration the build does not run is an error naming
/// the flag, not silently ignored.
#[test]
fn registration_flags_need_their_registration() {
    let dir = tempfile::tempdir().unwrap();
    for (args, flag) in [
        (vec!["--particles", "5"], "--particles"),
        (
            vec!["--register", "icp", "--landmarks", "hough"],
            "--landmarks",
        ),
        (
            vec!["--register", "fastslam", "--no-loop-closure"],
            "--no-loop-closure",
        ),
        (vec!["--register", "icp", "--motion", "icp"], "--motion"),
        (vec!["--restarts", "3"], "--restarts"),
    ] {
        let out = linemap()
            .arg("build")
            .args(&args)
            .arg("--out-dir")
            .arg(dir.path())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(flag) && err.contains("--register"), "{err}");
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

/// Two batch inputs of one stem would overwrite each other's map: an error before
/// anything is built.
#[test]
fn batch_inputs_of_one_stem_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let log = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/office.log.gz");
    for sub in ["a", "b"] {
        std::fs::create_dir(dir.path().join(sub)).unwrap();
        std::fs::copy(&log, dir.path().join(sub).join("x.log.gz")).unwrap();
    }
    let out_dir = dir.path().join("out");
    let out = linemap()
        .arg("build")
        .arg(dir.path().join("a/x.log.gz"))
        .arg(dir.path().join("b/x.log.gz"))
        .arg("--out-dir")
        .arg(&out_dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("a/x.log.gz") && err.contains("b/x.log.gz"),
        "{err}"
    );
    assert!(!out_dir.join("x.incremental.lines.json").exists());
}

/// `drift -o x.log` refuses scans whose beam angles FLASER (angles implied by the beam
/// count) cannot hold, instead of writing a log whose beams point elsewhere; `.mcap`
/// keeps them.
#[test]
fn drift_refuses_beam_layouts_flaser_cannot_hold() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("three.log");
    // ROBOTLASER1: 3 beams from -0.5 rad every 0.5 rad.
    let line =
        "ROBOTLASER1 0 -0.5 0.5 0.5 30 0.1 0 3 1.0 1.0 1.0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1.0 h 1.0";
    write(&log, &format!("{line}\n{line}\n"));
    let out = linemap()
        .arg("drift")
        .arg(&log)
        .arg("-o")
        .arg(dir.path().join("d.log"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("scan 0") && err.contains(".mcap"), "{err}");
    assert!(!dir.path().join("d.log").exists());
    let out = linemap()
        .arg("drift")
        .arg(&log)
        .arg("-o")
        .arg(dir.path().join("d.mcap"))
        .output()
        .unwrap();
    assert_success(&out);
}

/// Issue 32: a log whose file name is not UTF-8 builds (it used to fail with "invalid
/// configuration: json: path contains invalid UTF-8 characters"); the outputs' stem and
/// the report name the file with the bad byte replaced by U+FFFD.
#[cfg(unix)]
#[test]
fn a_log_whose_name_is_not_utf8_builds() {
    use std::os::unix::ffi::OsStrExt;
    let dir = tempfile::tempdir().unwrap();
    let name = std::ffi::OsStr::from_bytes(b"of\xffice.log.gz");
    let log = dir.path().join(name);
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("data/office.log.gz"),
        &log,
    )
    .unwrap();
    let out = dir.path().join("out");
    let st = linemap()
        .arg("build")
        .arg(&log)
        .arg("--out-dir")
        .arg(&out)
        .arg("-q")
        .output()
        .unwrap();
    assert_success(&st);
    // The outputs' stem is the name as text too.
    let report = out.join("of\u{fffd}ice.incremental.report.json");
    let text = std::fs::read_to_string(report).unwrap();
    assert!(text.contains("of\u{fffd}ice.log.gz"), "{text}");
}
