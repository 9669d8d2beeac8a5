//! Integration tests: cli.

use std::process::Command;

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

/// A directory as input is refused with a clear message.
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
    assert!(String::from_utf8_lossy(&res.stderr).contains("is a directory"));
    assert!(!dir.path().join("out").exists());
}
