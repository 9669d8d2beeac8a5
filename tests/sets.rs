//! Issue 32: an output set is the old one or the new one after a kill at any instant,
//! and the readers refuse a set that is not whole.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

fn linemap() -> Command {
    Command::new(env!("CARGO_BIN_EXE_linemap"))
}

fn office() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/office.log.gz")
}

/// The old set's flags (and a looser split, so its map differs) and the new set's: each
/// has files the other lacks.
const OLD: &[&str] = &["--png", "--svg", "--mcap"];
const NEW: &[&str] = &["--png", "--dxf", "--geojson"];

fn build(out: &Path, flags: &[&str], config: Option<&Path>) -> Command {
    let mut c = linemap();
    c.arg("build")
        .arg(office())
        .args(flags)
        .args(["--threads", "1", "-q", "--out-dir"])
        .arg(out);
    if let Some(cfg) = config {
        c.arg("--config").arg(cfg);
    }
    c
}

/// Drops the wall-clock figures of a report (`time_s`, `timings_secs`), the only bytes
/// that differ between two builds of one input.
fn without_times(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.remove("time_s");
            m.remove("timings_secs");
            m.values_mut().for_each(without_times);
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(without_times),
        _ => {}
    }
}

/// What a reader sees in `dir`: every visible file by name (links followed; a link that
/// leads nowhere is no file), reports without their times.
fn visible_set(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut set = BTreeMap::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') {
            continue;
        }
        let Ok(mut bytes) = std::fs::read(e.path()) else {
            continue;
        };
        if name.ends_with(".report.json") {
            let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
            without_times(&mut v);
            bytes = serde_json::to_vec(&v).unwrap();
        }
        set.insert(name, bytes);
    }
    set
}

/// A copy of the folder `from` at `to`, links kept as links.
fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let (src, dst) = (e.path(), to.join(e.file_name()));
        let t = e.file_type().unwrap();
        if t.is_symlink() {
            std::os::unix::fs::symlink(std::fs::read_link(&src).unwrap(), &dst).unwrap();
        } else if t.is_dir() {
            copy_tree(&src, &dst);
        } else {
            std::fs::copy(&src, &dst).unwrap();
        }
    }
}

/// Every entry below `dir` with its inode and link target: a change is an output
/// landing (a file staged, a link made, a name switched or removed).
fn tree_state(dir: &Path, top_only: bool, into: &mut BTreeMap<PathBuf, (u64, Option<PathBuf>)>) {
    use std::os::unix::fs::MetadataExt;
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        let Ok(m) = p.symlink_metadata() else {
            continue;
        };
        if top_only && e.file_name().to_string_lossy().starts_with('.') {
            continue;
        }
        into.insert(p.clone(), (m.ino(), std::fs::read_link(&p).ok()));
        if m.is_dir() && !top_only {
            tree_state(&p, false, into);
        }
    }
}

/// Issue 32, must show: builds killed 0-5 ms after their first output lands leave the
/// old set or the new one, byte for byte, 48 times; `eval` reads every one; the next
/// build leaves no trace of the killed ones. 32 trials watch the names a user sees
/// (the commit), 16 the whole folder (a first staged file counts); the delays crowd
/// near 0 (`5 ms * (j / n)^2`), where a commit's few renames or its switch lie.
#[test]
fn a_build_killed_as_its_outputs_land_leaves_the_old_set_or_the_new() {
    let dir = tempfile::tempdir().unwrap();
    let looser = dir.path().join("looser.json");
    std::fs::write(
        &looser,
        r#"{"extract": {"incremental": {"split_merge": {"split_threshold_m": 0.2}}}}"#,
    )
    .unwrap();
    let template = dir.path().join("old");
    let fresh = dir.path().join("new");
    assert!(
        build(&template, OLD, Some(&looser))
            .status()
            .unwrap()
            .success()
    );
    assert!(build(&fresh, NEW, None).status().unwrap().success());
    let (old, new) = (visible_set(&template), visible_set(&fresh));
    assert_ne!(
        old.keys().collect::<Vec<_>>(),
        new.keys().collect::<Vec<_>>()
    );
    assert_ne!(
        old["office.incremental.lines.json"],
        new["office.incremental.lines.json"]
    );

    const TOP: u64 = 32;
    const TREE: u64 = 16;
    const TRIALS: u64 = TOP + TREE;
    let (mut saw_old, mut saw_new, mut killed) = (0, 0, 0);
    let mut out = PathBuf::new();
    for i in 0..TRIALS {
        out = dir.path().join(format!("out{i}"));
        copy_tree(&template, &out);
        let top_only = i < TOP;
        let (j, n) = if top_only { (i, TOP) } else { (i - TOP, TREE) };
        let mut before = BTreeMap::new();
        tree_state(&out, top_only, &mut before);
        let mut child = build(&out, NEW, None).spawn().unwrap();
        let started = Instant::now();
        loop {
            let mut now = BTreeMap::new();
            tree_state(&out, top_only, &mut now);
            if now != before || child.try_wait().unwrap().is_some() {
                break;
            }
            assert!(
                started.elapsed() < Duration::from_secs(60),
                "trial {i}: no output"
            );
        }
        std::thread::sleep(Duration::from_micros(5000 * j * j / (n * n)));
        let _ = child.kill();
        let status = child.wait().unwrap();
        if !status.success() {
            killed += 1;
        }
        let seen = visible_set(&out);
        if seen == old {
            saw_old += 1;
        } else if seen == new {
            saw_new += 1;
        } else {
            let differ: Vec<_> = old
                .keys()
                .chain(new.keys())
                .filter(|n| seen.get(*n) != old.get(*n) && seen.get(*n) != new.get(*n))
                .collect();
            let names: Vec<_> = seen.keys().collect();
            panic!(
                "trial {i}: a set neither old nor new: {names:?}; neither old nor new: {differ:?}"
            );
        }
        let eval = linemap()
            .arg("eval")
            .arg(out.join("office.incremental.lines.json"))
            .output()
            .unwrap();
        assert!(
            eval.status.success(),
            "trial {i}: {}",
            String::from_utf8_lossy(&eval.stderr)
        );
    }
    eprintln!("{TRIALS} kills: {killed} before the build ended; {saw_old} old sets, {saw_new} new");
    assert!(killed > 0, "no kill landed before its build ended");
    // The next build in a folder of a killed run: no set, link or temporary file of it.
    assert!(build(&out, NEW, None).status().unwrap().success());
    assert_eq!(visible_set(&out), new);
    let mut left: Vec<String> = std::fs::read_dir(out.join(".linemap"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    left.sort();
    assert_eq!(left.len(), 3, "{left:?}");
    assert_eq!(&left[..2], ["current", "lock"]);
    let temp = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(".linemap-"))
        .count();
    assert_eq!(temp, 0);
}

/// `eval` and `render` refuse a map whose set is not whole (its report cut short), with
/// a message naming the map and the file that differs; a whole set reads.
#[test]
fn readers_refuse_a_set_that_is_not_whole() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    assert!(build(&out, &[], None).status().unwrap().success());
    let map = out.join("office.incremental.lines.json");
    let eval = |m: &Path| linemap().arg("eval").arg(m).output().unwrap();
    assert!(eval(&map).status.success());
    let report = out.join(".linemap/current/office.incremental.report.json");
    let bytes = std::fs::read(&report).unwrap();
    std::fs::write(&report, &bytes[..bytes.len() / 2]).unwrap();
    let res = eval(&map);
    let err = String::from_utf8_lossy(&res.stderr);
    assert_eq!(res.status.code(), Some(1), "{err}");
    assert!(err.contains("output set not whole"), "{err}");
    assert!(
        err.contains("office.incremental.report.json of its set is"),
        "{err}"
    );
    assert!(err.contains("office.incremental.lines.json"), "{err}");
    let res = linemap()
        .arg("render")
        .arg(&map)
        .arg("--log")
        .arg(office())
        .arg("-o")
        .arg(dir.path().join("x.png"))
        .output()
        .unwrap();
    assert_eq!(res.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&res.stderr).contains("output set not whole"));
    assert!(!dir.path().join("x.png").exists());
    // A rebuild heals the folder.
    assert!(build(&out, &[], None).status().unwrap().success());
    assert!(eval(&map).status.success());
}
