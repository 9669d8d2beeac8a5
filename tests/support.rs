//! Shared helpers for the integration tests.

use std::path::PathBuf;

/// `../shared/data` beside the repository, where the real CARMEN logs live.
#[allow(dead_code)]
pub fn shared_data() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data")
}

/// The `../shared/data` folder when it holds logs; otherwise `None`, after telling the
/// terminal (not the captured test output) that `test` is skipped and why. `cargo test`
/// shows only a failing test's captured output, so a plain `eprintln!` would skip
/// silently.
#[allow(dead_code)]
pub fn shared_data_or_skip(test: &str) -> Option<PathBuf> {
    use std::io::Write;
    let dir = shared_data();
    let has_logs = std::fs::read_dir(&dir)
        .map(|mut d| d.any(|e| e.is_ok_and(|e| e.path().is_dir())))
        .unwrap_or(false);
    if has_logs {
        return Some(dir);
    }
    let _ = writeln!(
        std::io::stderr(),
        "SKIPPED {test}: {} holds no logs. It is the folder of real SLAM-corrected CARMEN \
         logs beside the repository; `python3 tools/get_data.py` fetches them (the sources \
         are in tools/data_sources.tsv).",
        dir.display()
    );
    None
}

/// Skips (loudly, see [`shared_data_or_skip`]) when a file under `../shared/data` is
/// missing; returns its path otherwise.
#[allow(dead_code)]
pub fn shared_file_or_skip(test: &str, rel: &str) -> Option<PathBuf> {
    use std::io::Write;
    let p = shared_data().join(rel);
    if p.exists() {
        return Some(p);
    }
    let _ = writeln!(
        std::io::stderr(),
        "SKIPPED {test}: {} is missing (the real logs of ../shared/data; \
         `python3 tools/get_data.py` fetches them)",
        p.display()
    );
    None
}

/// Every CARMEN log under `../shared/data` as (folder, path), sorted; empty when the
/// folder is missing.
#[allow(dead_code)]
pub fn real_logs() -> Vec<(String, PathBuf)> {
    let Ok(dirs) = std::fs::read_dir(shared_data()) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for d in dirs.flatten() {
        let Ok(files) = std::fs::read_dir(d.path()) else {
            continue;
        };
        for f in files.flatten() {
            let name = f.file_name().to_string_lossy().into_owned();
            if name.ends_with(".log") || name.ends_with(".log.gz") {
                out.push((d.file_name().to_string_lossy().into_owned(), f.path()));
            }
        }
    }
    out.sort();
    out
}

/// True when `python3` with the official MCAP ROS 2 library (`mcap-ros2-support`) is
/// there; otherwise tells the terminal that `test` is skipped and how to get it.
#[allow(dead_code)]
pub fn python_ros2_or_skip(test: &str) -> bool {
    use std::io::Write;
    let ok = std::process::Command::new("python3")
        .args(["-c", "import mcap_ros2.writer, mcap_ros2.decoder"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED {test}: needs python3 with the official MCAP ROS 2 library \
             (`pip install mcap-ros2-support`; .ci/run installs it)"
        );
    }
    ok
}

/// Fails with the command's stderr unless it succeeded.
pub fn assert_success(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Runs `f` on a rayon pool of `threads` threads (for tests that a result does not
/// depend on the thread count).
pub fn with_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool")
        .install(f)
}
