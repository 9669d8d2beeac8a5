//! Golden maps: the bundled office log's map for each method, committed under maps/ as
//! `office.<method>.lines.json`. A change that moves any end point by more than 1 µm, or
//! changes the segment count, fails here; review the diff and regenerate with
//! `UPDATE_GOLDEN=1 cargo test golden`.

use std::path::PathBuf;

use linemap::segment::LineMapJson;
use linemap::{Config, Method};

fn repo(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

#[test]
fn golden_office_maps() {
    let update = std::env::var_os("UPDATE_GOLDEN").is_some();
    for method in [Method::Incremental, Method::Offline, Method::Em] {
        let mut cfg = Config::default();
        cfg.extract.method = method;
        let out = linemap::run(&repo("data/office.log.gz"), &cfg).unwrap();
        let got = out.line_map();
        let path = repo(&format!("maps/office.{method}.lines.json"));
        if update {
            linemap::output::write_json(&path, &got).unwrap();
            continue;
        }
        let want: LineMapJson = serde_json::from_slice(&std::fs::read(&path).unwrap_or_else(|e| {
            panic!("{}: {e} (create it with UPDATE_GOLDEN=1)", path.display())
        }))
        .unwrap();
        assert_eq!(
            got.segments.len(),
            want.segments.len(),
            "{method}: segment count changed against {}",
            path.display()
        );
        for (i, (g, w)) in got.segments.iter().zip(&want.segments).enumerate() {
            let d = (0..2)
                .map(|k| {
                    (g.start[k] - w.start[k])
                        .abs()
                        .max((g.end[k] - w.end[k]).abs())
                })
                .fold(0.0, f64::max);
            assert!(
                d <= 1e-6,
                "{method}: segment {i} moved by {d} m: {g:?} vs {w:?} ({})",
                path.display()
            );
            assert_eq!(g.support, w.support, "{method}: segment {i} support");
        }
    }
}
