//! Issue 11: fuzzing on stable Rust, as property tests (proptest) with fixed seeds. The
//! CARMEN and point parsers, the config parser and whole builds on tiny random inputs
//! must return a value or an error naming the file, never panic. The normal suite runs a
//! few hundred cases; `cargo test --release --test integration fuzz:: -- --ignored`
//! runs the long version (`LINEMAP_FUZZ_CASES`, default 20,000 per target).

use std::path::Path;

use linemap::io::{IoConfig, LoadStats, load_bytes};
use proptest::prelude::*;
use proptest::test_runner::{Config as RunnerConfig, RngAlgorithm, TestRng, TestRunner};

/// A runner with a fixed seed, so every run checks the same cases.
fn runner(cases: u32) -> TestRunner {
    let cfg = RunnerConfig {
        cases,
        failure_persistence: None,
        ..RunnerConfig::default()
    };
    TestRunner::new_with_rng(cfg, TestRng::deterministic_rng(RngAlgorithm::ChaCha))
}

fn long_cases() -> u32 {
    std::env::var("LINEMAP_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20_000)
}

/// A short valid FLASER line: 5 beams, laser and odometry poses, stamps.
const FLASER: &str = "FLASER 5 1.0 1.1 81.91 1.3 1.4 0.5 0.5 0.1 0.5 0.5 0.1 12.5 host 12.5";

/// Tokens that broke or could break parsers: huge and non-finite numbers, signs, counts.
fn nasty_token() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("-inf".to_string()),
        Just("1e309".to_string()),
        Just("-1e300".to_string()),
        Just("4000000000".to_string()),
        Just("18446744073709551616".to_string()),
        Just("-1".to_string()),
        Just("0".to_string()),
        Just("".to_string()),
        Just("FLASER".to_string()),
        Just("ROBOTLASER1".to_string()),
        any::<f64>().prop_map(|v| v.to_string()),
        any::<i64>().prop_map(|v| v.to_string()),
        "[ -~]{0,8}",
    ]
}

/// A log of a few valid lines with random token edits, line drops and byte flips.
fn mutated_log() -> impl Strategy<Value = Vec<u8>> {
    let line = (
        proptest::collection::vec((0usize..16, nasty_token()), 0..4),
        any::<bool>(),
    )
        .prop_map(|(edits, robotlaser)| {
            let base = if robotlaser {
                "ROBOTLASER1 0 -1.57 3.14 0.0087 30 0.01 0 4 1.0 1.1 1.2 1.3 0 0.5 0.5 0.1 \
                 0.5 0.5 0.1 0 0 0 0 0 12.5 host 12.5"
            } else {
                FLASER
            };
            let mut tokens: Vec<String> = base.split(' ').map(str::to_string).collect();
            for (i, t) in edits {
                let i = i % tokens.len();
                tokens[i] = t;
            }
            tokens.join(" ")
        });
    (
        proptest::collection::vec(line, 1..6),
        proptest::collection::vec((any::<usize>(), any::<u8>()), 0..3),
    )
        .prop_map(|(lines, flips)| {
            let mut bytes = lines.join("\n").into_bytes();
            for (at, b) in flips {
                if !bytes.is_empty() {
                    let i = at % bytes.len();
                    bytes[i] = b;
                }
            }
            bytes
        })
}

fn check_load(bytes: &[u8]) -> Result<(), TestCaseError> {
    let path = Path::new("fuzz.log");
    match load_bytes(bytes, path, &IoConfig::default()) {
        Ok(_) => Ok(()),
        Err(e) => {
            let msg = e.to_string();
            prop_assert!(
                msg.contains("fuzz.log"),
                "error without the file name: {msg}"
            );
            Ok(())
        }
    }
}

fn carmen(cases: u32) {
    runner(cases)
        .run(&mutated_log(), |bytes| check_load(&bytes))
        .unwrap();
}

fn points(cases: u32) {
    let line = prop_oneof![
        (any::<f64>(), any::<f64>()).prop_map(|(x, y)| format!("{x} {y}")),
        (nasty_token(), nasty_token()).prop_map(|(x, y)| format!("{x} {y}")),
        "[ -~]{0,20}",
    ];
    runner(cases)
        .run(&proptest::collection::vec(line, 1..8), |lines| {
            check_load(lines.join("\n").as_bytes())
        })
        .unwrap();
}

/// The default config as JSON with random numbers put in place of some of its numbers.
fn configs(cases: u32) {
    let text = serde_json::to_string(&linemap::Config::default()).unwrap();
    let numbers: Vec<(usize, usize)> = {
        let b = text.as_bytes();
        let mut v = Vec::new();
        let mut i = 0;
        while i < b.len() {
            if b[i].is_ascii_digit()
                || (b[i] == b'-' && b.get(i + 1).is_some_and(u8::is_ascii_digit))
            {
                let s = i;
                while i < b.len() && (b[i].is_ascii_digit() || b"-.e+".contains(&b[i])) {
                    i += 1;
                }
                v.push((s, i));
            }
            i += 1;
        }
        v
    };
    let edits = proptest::collection::vec(
        (
            any::<usize>(),
            prop_oneof![
                any::<f64>().prop_map(|v| if v.is_finite() {
                    v.to_string()
                } else {
                    "0".into()
                }),
                any::<i64>().prop_map(|v| v.to_string()),
                Just("-1".to_string()),
                Just("0".to_string()),
                Just("1e308".to_string()),
            ],
        ),
        1..4,
    );
    runner(cases)
        .run(&edits, |edits| {
            let mut spans: Vec<(usize, usize, String)> = edits
                .into_iter()
                .map(|(k, v)| {
                    let (s, e) = numbers[k % numbers.len()];
                    (s, e, v)
                })
                .collect();
            spans.sort_by_key(|s| std::cmp::Reverse(s.0));
            spans.dedup_by_key(|s| s.0);
            let mut t = text.clone();
            for (s, e, v) in spans {
                t.replace_range(s..e, &v);
            }
            // Parsing may fail (a float where an integer goes); validation may refuse;
            // neither may panic.
            if let Ok(cfg) = serde_json::from_str::<linemap::Config>(&t) {
                let _ = cfg.validate();
            }
            Ok(())
        })
        .unwrap();
}

/// Whole builds, every method, on 3-40 random points (some far away): a map or an
/// error, never a panic.
fn builds(cases: u32) {
    let point = prop_oneof![
        8 => (-10.0..10.0f64, -10.0..10.0f64),
        1 => (-1e12..1e12f64, -1e12..1e12f64),
    ];
    let input = (
        proptest::collection::vec(point, 3..40),
        prop_oneof![
            Just(linemap::Method::Incremental),
            Just(linemap::Method::Offline),
            Just(linemap::Method::Em)
        ],
    );
    runner(cases)
        .run(&input, |(pts, method)| {
            let map = linemap::PointMap {
                points: pts
                    .iter()
                    .map(|&(x, y)| linemap::Point2::new(x, y))
                    .collect(),
                scans: Vec::new(),
            };
            let mut cfg = linemap::Config::default();
            cfg.extract.method = method;
            let _ = linemap::pipeline::run_input(
                linemap::io::Input::Points(map),
                LoadStats::default(),
                &cfg,
            );
            Ok(())
        })
        .unwrap();
}

#[test]
fn carmen_parser_never_panics() {
    carmen(512);
}

#[test]
fn point_parser_never_panics() {
    points(512);
}

#[test]
fn config_parser_and_checks_never_panic() {
    configs(256);
}

#[test]
fn tiny_random_builds_never_panic() {
    builds(48);
}

/// The long run: `cargo test --release --test integration fuzz:: -- --ignored`.
#[test]
#[ignore = "long fuzz run; see the module docs"]
fn long_fuzz_run() {
    let n = long_cases();
    carmen(n);
    points(n);
    configs(n / 4);
    builds(n / 100);
}
