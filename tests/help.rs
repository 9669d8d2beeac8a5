//! Help that leads (issue 36, item 4): `build --help` opens with its input, method and
//! output options; a mistyped flag is answered with the flag it resembles; `config
//! --explain` documents every key; every command takes the same files from a folder.

use std::path::Path;
use std::process::{Command, Output};

fn linemap(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_linemap"))
        .args(args)
        .output()
        .unwrap()
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// The first screen of `build --help` (40 lines) holds the Input, Method and Outputs
/// headings with their common options, in that order, and registration comes after.
#[test]
fn build_help_opens_with_input_method_and_outputs() {
    let out = linemap(&["build", "--help"]);
    assert!(out.status.success());
    let help = text(&out.stdout);
    let lines: Vec<&str> = help.lines().collect();
    let first = &lines[..40.min(lines.len())];
    let at = |heading: &str| lines.iter().position(|l| *l == heading);
    for heading in ["Input:", "Method:", "Outputs:"] {
        assert!(
            first.contains(&heading),
            "{heading} not in the first 40 lines:\n{help}"
        );
    }
    for flag in ["--config", "--method", "--out-dir", "--png"] {
        let shown = first.iter().any(|l| l.trim_start().starts_with(flag));
        assert!(shown, "{flag} not in the first 40 lines:\n{help}");
    }
    let order: Vec<Option<usize>> = [
        "Input:",
        "Method:",
        "Outputs:",
        "Registration:",
        "Performance:",
    ]
    .iter()
    .map(|h| at(h))
    .collect();
    assert!(
        order.iter().all(Option::is_some),
        "a heading is missing:\n{help}"
    );
    assert!(
        order.windows(2).all(|w| w[0] < w[1]),
        "headings out of order: {order:?}"
    );
    // Every registration option is under its heading, after the outputs.
    let outputs = order[2].unwrap();
    for flag in [
        "--register",
        "--particles",
        "--landmarks",
        "--no-loop-closure",
    ] {
        let line = lines
            .iter()
            .position(|l| l.trim_start().starts_with(flag))
            .unwrap();
        assert!(
            line > order[3].unwrap() && line > outputs,
            "{flag} at line {line}"
        );
    }
}

/// `--pgn` gets "a similar argument exists: '--png'", not clap's "use '-- --pgn'"
/// (clap's Jaro similarity of `pgn` and `png` is 0.56, below its 0.7).
#[test]
fn a_mistyped_flag_is_answered_with_the_flag_it_resembles() {
    for (args, want) in [
        (&["build", "--pgn"][..], "--png"),
        (
            &["build", "data/office.log.gz", "--out-dri", "x"][..],
            "--out-dir",
        ),
        (&["eval", "m.json", "--berif"][..], "--brief"),
        (&["compare", "data", "--no-swepe"][..], "--no-sweep"),
    ] {
        let out = linemap(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = text(&out.stderr);
        assert!(
            err.contains(&format!("a similar argument exists: '{want}'")),
            "{args:?}: {err}"
        );
        assert!(
            !err.contains("use '--"),
            "{args:?}: the '--' tip is left: {err}"
        );
    }
    // Nothing near: no suggestion, clap's own message.
    let out = linemap(&["build", "--zzzzzz"]);
    assert_eq!(out.status.code(), Some(2));
    let err = text(&out.stderr);
    assert!(err.contains("unexpected argument '--zzzzzz'"), "{err}");
    assert!(!err.contains("similar argument"), "{err}");
}

/// `build` (and `plan`) and `compare` take the same files from a folder, by one list
/// of suffixes, and their help texts name that list.
#[test]
fn build_and_compare_take_the_same_files_from_a_folder() {
    let dir = tempfile::tempdir().unwrap();
    let logs = dir.path().join("logs");
    std::fs::create_dir(&logs).unwrap();
    let log = std::fs::read("data/office.log.gz").unwrap();
    for s in linemap::io::inputs::LOG_SUFFIXES {
        std::fs::write(logs.join(format!("run{}", s.to_uppercase())), &log).unwrap();
    }
    std::fs::write(logs.join("notes.txt"), "not a log\n").unwrap();
    let names = |paths: Vec<String>| {
        let mut n: Vec<String> = paths
            .iter()
            .map(|p| {
                Path::new(p)
                    .file_name()
                    .unwrap()
                    .to_string_lossy()
                    .into_owned()
            })
            .collect();
        n.sort();
        n
    };
    let want = names(
        linemap::io::inputs::LOG_SUFFIXES
            .iter()
            .map(|s| format!("run{}", s.to_uppercase()))
            .collect(),
    );
    // compare's folder search.
    let got = linemap::compare::expand_inputs(std::slice::from_ref(&logs)).unwrap();
    assert_eq!(
        names(got.iter().map(|p| p.display().to_string()).collect()),
        want
    );
    // build's, through the plan of the batch it would run.
    let out_dir = dir.path().join("plan");
    let out = linemap(&[
        "plan",
        logs.to_str().unwrap(),
        "--out-dir",
        out_dir.to_str().unwrap(),
        "-q",
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let plan: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("plan.json")).unwrap()).unwrap();
    let tasks = plan["tasks"].as_array().unwrap();
    let planned = names(
        tasks
            .iter()
            .map(|t| t["input"].as_str().unwrap().to_string())
            .collect(),
    );
    assert_eq!(planned, want);
    // Both help texts name every suffix.
    for cmd in ["build", "compare"] {
        let help = text(&linemap(&[cmd, "--help"]).stdout);
        for s in linemap::io::inputs::LOG_SUFFIXES {
            assert!(help.contains(&format!("`{s}`")), "{cmd} --help lacks {s}");
        }
    }
}
