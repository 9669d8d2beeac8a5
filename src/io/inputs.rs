//! The files taken from a folder of inputs (`build`, `plan`, `compare`): one list of
//! suffixes for every command.
//!
//! A folder given as input stands for the logs in it, picked by name: CARMEN logs
//! (plain or gzipped; `.carmen.log.gz` ends in `.log.gz`), ROS 2 bags in MCAP or
//! SQLite3 and ROS 1 bags. Point files (`.xy`, `.txt`) are read only when named, as a
//! folder may hold notes. Case does not matter (`.LOG` is a log). A rosbag2 folder
//! (with `metadata.yaml`) is one recording, not a folder of inputs.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The suffixes (lower case) of the files a folder of inputs contributes.
pub const LOG_SUFFIXES: &[&str] = &[
    ".log",
    ".log.gz",
    ".clf",
    ".clf.gz",
    ".carmen",
    ".carmen.gz",
    ".mcap",
    ".db3",
    ".bag",
];

/// Whether a file of this name is taken from a folder of inputs.
pub fn is_log_name(name: &str) -> bool {
    let name = name.to_lowercase();
    LOG_SUFFIXES.iter().any(|s| name.ends_with(s))
}

/// The suffixes for help texts ("`.log`, `.log.gz`, ... or `.bag`", `quoted`) and
/// errors (".log, .log.gz, ... or .bag").
pub fn suffixes_text(quoted: bool) -> String {
    let quote = if quoted { "`" } else { "" };
    let quoted: Vec<String> = LOG_SUFFIXES
        .iter()
        .map(|s| format!("{quote}{s}{quote}"))
        .collect();
    match quoted.split_last() {
        Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
        _ => quoted.concat(),
    }
}

/// The logs in folder `dir`, sorted by path: its files with a suffix of
/// [`LOG_SUFFIXES`]; with `recursive` also those of its subfolders, a rosbag2 folder
/// taken whole. An error names a folder that cannot be listed.
pub fn logs_in(dir: &Path, recursive: bool) -> Result<Vec<PathBuf>> {
    let read = std::fs::read_dir(dir).map_err(|source| Error::Io {
        action: "listing input folder",
        source,
        path: dir.to_path_buf(),
    })?;
    let mut entries: Vec<PathBuf> = read.flatten().map(|e| e.path()).collect();
    entries.sort();
    let mut out = Vec::new();
    for p in entries {
        if p.is_dir() {
            if !recursive {
                continue;
            }
            if super::rosbag2::bag_yaml(&p).is_some() {
                out.push(p);
            } else {
                out.extend(logs_in(&p, true)?);
            }
        } else if p
            .file_name()
            .is_some_and(|n| is_log_name(&n.to_string_lossy()))
        {
            out.push(p);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_matched_by_suffix_whatever_the_case() {
        for n in [
            "a.log",
            "a.carmen.log.gz",
            "A.CLF.GZ",
            "b.carmen.gz",
            "x.mcap",
            "y.db3",
        ] {
            assert!(is_log_name(n), "{n}");
        }
        for n in ["a.xy", "notes.txt", "metadata.yaml", "a.log.bak"] {
            assert!(!is_log_name(n), "{n}");
        }
        assert!(suffixes_text(true).starts_with("`.log`, `.log.gz`,"));
        assert!(suffixes_text(true).ends_with(" or `.bag`"));
        assert!(suffixes_text(false).starts_with(".log, .log.gz, .clf, .clf.gz,"));
    }
}
