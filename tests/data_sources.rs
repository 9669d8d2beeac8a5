//! `tools/get_data.py` and its table `tools/data_sources.tsv`: every dataset folder of
//! `../shared/data` is in the table, and the files there match it; a damaged file is
//! named and fails the check, a missing one fails `--check` with its own exit code.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::support::shared_data_or_skip;

fn repo(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Runs `get_data.py --check --dest dest`: (exit code, stdout).
fn check(dest: &Path) -> (i32, String) {
    let out = Command::new("python3")
        .arg(repo("tools/get_data.py"))
        .arg("--check")
        .arg("--dest")
        .arg(dest)
        .output()
        .expect("python3 runs");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    (out.status.code().unwrap_or(-1), text)
}

/// The table's (folder, file, sha256) rows.
fn table() -> Vec<(String, String, String)> {
    std::fs::read_to_string(repo("tools/data_sources.tsv"))
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| {
            let c: Vec<&str> = l.split('\t').collect();
            assert_eq!(c.len(), 5, "tools/data_sources.tsv: {l}");
            (c[0].into(), c[1].into(), c[3].into())
        })
        .collect()
}

#[test]
fn the_shared_data_matches_the_table_of_sources() {
    let Some(data) = shared_data_or_skip("the_shared_data_matches_the_table_of_sources") else {
        return;
    };
    let rows = table();
    for d in std::fs::read_dir(&data).unwrap().flatten() {
        if d.path().join("SOURCE.md").is_file() {
            let name = d.file_name().to_string_lossy().into_owned();
            assert!(
                rows.iter().any(|r| r.0 == name),
                "../shared/data/{name} is not in tools/data_sources.tsv"
            );
        }
    }
    let (code, text) = check(&data);
    assert_eq!(code, 0, "{text}");
    let ok = text.lines().filter(|l| l.starts_with("ok ")).count();
    assert_eq!(ok, rows.len(), "{text}");
}

#[test]
fn a_damaged_or_missing_data_file_fails_the_check() {
    let dir = tempfile::tempdir().unwrap();
    let (code, text) = check(dir.path());
    assert_eq!(code, 2, "nothing there: {text}");
    assert!(
        text.contains("missing   fr079-gfs/freiburg-079-corrected.log.gz"),
        "{text}"
    );
    let (folder, file, _) = &table()[0];
    std::fs::create_dir(dir.path().join(folder)).unwrap();
    std::fs::write(dir.path().join(folder).join(file), b"not the log").unwrap();
    let (code, text) = check(dir.path());
    assert_eq!(code, 1, "{text}");
    assert!(
        text.contains(&format!("MISMATCH  {folder}/{file}")),
        "{text}"
    );
}
