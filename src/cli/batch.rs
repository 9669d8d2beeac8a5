//! A batch of `build` inputs: folders expanded into their logs, one output stem per
//! input, each input built in turn with failures and panics kept to that input and
//! `batch.json` rewritten after each.

use std::path::{Path, PathBuf};

use crate::cluster::BatchEntry;
use crate::error::{Error, Result};
use crate::extract::Method;
use crate::output::write_json;

/// Builds each of `inputs` with `build_input`, in turn. An error or a panic is that
/// input's failure (reported on stderr as it happens) and the batch goes on. After each
/// input `summary` (`batch.json`) is rewritten, atomically, with every outcome so far:
/// a batch stopped at any point leaves a valid summary of what it did.
pub(super) fn run_batch(
    inputs: &[PathBuf],
    summary: &Path,
    method: Method,
    mut build_input: impl FnMut(&Path) -> Result<BatchEntry>,
) -> Result<Vec<BatchEntry>> {
    let mut entries = Vec::with_capacity(inputs.len());
    for input in inputs {
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| build_input(input)))
            .unwrap_or_else(|panic| Err(panicked(input, panic.as_ref())));
        entries.push(outcome.unwrap_or_else(|e| {
            eprintln!("linemap: error: {e}");
            BatchEntry {
                input: input.clone(),
                ok: false,
                error: Some(e.to_string()),
                segments: None,
                error_mean_m: None,
                time_s: None,
            }
        }));
        write_json(
            summary,
            &crate::cluster::batch_json(&entries, inputs.len(), method),
        )?;
    }
    Ok(entries)
}

/// The error for a build of `input` that panicked, with the panic's message.
pub(super) fn panicked(input: &Path, panic: &(dyn std::any::Any + Send)) -> Error {
    let message = panic
        .downcast_ref::<String>()
        .map(String::as_str)
        .or_else(|| panic.downcast_ref::<&str>().copied())
        .unwrap_or("(no message)");
    Error::Panicked {
        message: message.to_string(),
        path: input.to_path_buf(),
    }
}

/// Refuses a batch in which two inputs of one stem would write the same files into
/// `out_dir`, the second over the first.
pub(super) fn distinct_stems(inputs: &[PathBuf], out_dir: &Path) -> Result<()> {
    let mut stems: std::collections::BTreeMap<String, &PathBuf> = Default::default();
    for input in inputs {
        if let Some(first) = stems.insert(crate::pipeline::output_stem(input), input) {
            return Err(Error::Config(format!(
                "{} and {} would both write {}.* into {}: build them into different --out-dir folders",
                first.display(),
                input.display(),
                crate::pipeline::output_stem(input),
                out_dir.display()
            )));
        }
    }
    Ok(())
}

/// The inputs with folders replaced by the logs in them ([`crate::io::inputs`]), sorted
/// (not recursive).
pub(super) fn expand_inputs(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for input in inputs {
        // A rosbag2 folder (with metadata.yaml) is one recording, not a batch.
        if !input.is_dir() || crate::io::rosbag2::bag_yaml(input).is_some() {
            out.push(input.clone());
            continue;
        }
        let logs = crate::io::inputs::logs_in(input, false)?;
        if logs.is_empty() {
            return Err(Error::EmptyInput {
                reason: format!(
                    "no {} files in this folder",
                    crate::io::inputs::suffixes_text(false)
                ),
                path: input.clone(),
            });
        }
        out.extend(logs);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn built(input: &Path) -> BatchEntry {
        BatchEntry {
            input: input.to_path_buf(),
            ok: true,
            error: None,
            segments: Some(4),
            error_mean_m: Some(0.01),
            time_s: Some(0.5),
        }
    }

    fn read_summary(path: &Path) -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
    }

    /// Issue 32: a panic in one input is that input's failure, with its message; the
    /// batch goes on, and `batch.json` is valid with every outcome so far after each.
    #[test]
    fn a_panic_in_one_input_fails_that_input_only() {
        let dir = tempfile::tempdir().unwrap();
        let summary = dir.path().join("batch.json");
        let inputs: Vec<PathBuf> = ["a.log", "b.mcap", "c.log"].map(PathBuf::from).into();
        let mut seen = Vec::new();
        let entries = run_batch(&inputs, &summary, Method::Incremental, |input| {
            // What the summary held when this input started.
            seen.push(summary.exists().then(|| read_summary(&summary)));
            if input == Path::new("b.mcap") {
                panic!("index out of bounds: the len is 3 but the index is 7");
            }
            Ok(built(input))
        })
        .unwrap();
        assert_eq!(
            entries.iter().map(|e| e.ok).collect::<Vec<_>>(),
            [true, false, true]
        );
        let error = entries[1].error.as_deref().unwrap();
        assert!(
            error.contains("panicked")
                && error.contains("the index is 7")
                && error.contains("b.mcap"),
            "{error}"
        );
        // Before the first input nothing; then one, then two outcomes, each file whole.
        assert!(seen[0].is_none());
        assert_eq!(seen[1].as_ref().unwrap()["done"], 1);
        assert_eq!(seen[2].as_ref().unwrap()["done"], 2);
        assert_eq!(seen[2].as_ref().unwrap()["failed"], 1);
        let last = read_summary(&summary);
        assert_eq!(last["inputs"], 3);
        assert_eq!(last["done"], 3);
        assert_eq!(last["failed"], 1);
        assert_eq!(last["entries"][1]["input"], "b.mcap");
        assert_eq!(last["entries"][1]["ok"], false);
        assert_eq!(last["entries"][2]["segments"], 4);
    }

    /// A panic with a formatted message and one with a fixed text both keep their text.
    #[test]
    fn panic_messages_are_kept() {
        let fixed = std::panic::catch_unwind(|| panic!("fixed text")).unwrap_err();
        let formatted = std::panic::catch_unwind(|| panic!("{} bytes", 7)).unwrap_err();
        let e = panicked(Path::new("x.log"), fixed.as_ref()).to_string();
        assert!(e.contains("fixed text") && e.contains("x.log"), "{e}");
        let e = panicked(Path::new("x.log"), formatted.as_ref()).to_string();
        assert!(e.contains("7 bytes"), "{e}");
    }
}
