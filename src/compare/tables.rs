//! The comparison's tables: built once as [`Table`]s of text cells, written as the
//! Markdown report (`README.md`) and, by [`super::html`], as HTML, so both show the same
//! numbers; `compare.json` holds every figure unrounded.
//!
//! Tables: [`results_table`] (a row per dataset and method: segments, length, error,
//! duplicated share, runtime, truth figures), [`scan_extractor_table`] (the incremental
//! method with each per-scan extractor) and [`sweep_table`] (a row per sweep value).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::{Comparison, RunFigures, ScanExtractorRun};
use crate::error::Result;

/// A table of text cells. A cell written in backticks is code.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Column titles.
    pub header: Vec<String>,
    /// Per column: right-aligned (numbers).
    pub right: Vec<bool>,
    /// The rows, each as long as the header.
    pub rows: Vec<Vec<String>>,
}

impl Table {
    /// The table as Markdown lines (an empty cell is written `| |`).
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "| {} |", self.header.join(" | "));
        let align: String = self
            .right
            .iter()
            .map(|&r| if r { "---:|" } else { "---|" })
            .collect();
        let _ = writeln!(s, "|{align}");
        for row in &self.rows {
            s.push('|');
            for c in row {
                if c.is_empty() {
                    s.push_str(" |");
                } else {
                    let _ = write!(s, " {} |", md_escape(c));
                }
            }
            s.push('\n');
        }
        s
    }
}

/// The results of every method on every dataset.
pub fn results_table(cmp: &Comparison) -> Table {
    let header = [
        "dataset",
        "points",
        "method",
        "segments",
        "length (m)",
        "error (cm)",
        "duplicated",
        "runtime (s)",
        "coverage",
        "precision",
        "phantom (m)",
        "seg/wall",
        "TruePos (observed)",
        "FalsePos",
        "σΔr (cm)",
        "σΔα (deg)",
    ]
    .map(String::from)
    .to_vec();
    let mut right = vec![true; header.len()];
    right[0] = false;
    right[2] = false;
    let failed_row = |name: &str, points: String, method: String, why: &str| {
        let mut row = vec![name.to_string(), points, method, format!("failed: {why}")];
        row.resize(header.len(), String::new());
        row
    };
    let mut rows = Vec::new();
    for d in &cmp.datasets {
        if let Some(f) = &d.failed
            && d.runs.is_empty()
        {
            rows.push(failed_row(&d.name, "-".into(), "all".into(), f));
            continue;
        }
        for r in &d.runs {
            match (&r.figures, &r.failed) {
                (Some(f), _) => {
                    let t = f.truth.as_ref();
                    rows.push(vec![
                        d.name.clone(),
                        d.points.to_string(),
                        r.method.to_string(),
                        f.segments.to_string(),
                        format!("{:.1}", f.length_m),
                        format!("{:.2}", f.error.mean_m * 100.0),
                        fmt_dup(f),
                        fmt_secs(f.runtime_s),
                        fmt_opt(t.map(|t| t.coverage), 1.0, 3),
                        fmt_opt(t.map(|t| t.precision), 1.0, 3),
                        fmt_opt(t.map(|t| t.phantom_length_m), 1.0, 2),
                        fmt_opt(t.map(|t| t.segments_per_observed_wall), 1.0, 2),
                        t.map(|t| {
                            format!(
                                "{:.3} ({})",
                                t.true_pos,
                                fmt_opt(t.true_pos_observed, 1.0, 3)
                            )
                        })
                        .unwrap_or_else(|| "-".into()),
                        fmt_opt(t.map(|t| t.false_pos), 1.0, 3),
                        fmt_opt(t.and_then(|t| t.sigma_dr_m), 100.0, 2),
                        fmt_opt(
                            t.and_then(|t| t.sigma_dalpha_rad),
                            180.0 / std::f64::consts::PI,
                            2,
                        ),
                    ]);
                }
                (None, f) => rows.push(failed_row(
                    &d.name,
                    d.points.to_string(),
                    r.method.to_string(),
                    f.as_deref().unwrap_or("unknown"),
                )),
            }
        }
    }
    drop_empty_columns(Table {
        header,
        right,
        rows,
    })
}

/// `t` without the columns that hold no value in any row (only `-` or nothing: the
/// truth columns when no dataset has truth, as on real logs).
fn drop_empty_columns(t: Table) -> Table {
    let keep: Vec<bool> = (0..t.header.len())
        .map(|c| {
            t.rows.is_empty()
                || t.rows
                    .iter()
                    .any(|r| r.get(c).is_some_and(|v| !v.is_empty() && v != "-"))
        })
        .collect();
    let pick = |v: Vec<String>| -> Vec<String> {
        v.into_iter()
            .zip(&keep)
            .filter_map(|(x, k)| k.then_some(x))
            .collect()
    };
    Table {
        header: pick(t.header),
        right: t
            .right
            .into_iter()
            .zip(&keep)
            .filter_map(|(x, k)| k.then_some(x))
            .collect(),
        rows: t.rows.into_iter().map(pick).collect(),
    }
}

/// The per-scan extractors that ran on any dataset, in first-seen order.
fn extractor_names(cmp: &Comparison) -> Vec<&str> {
    let mut v: Vec<&str> = Vec::new();
    for r in cmp.datasets.iter().flat_map(|d| d.scan_extractors.iter()) {
        if !v.contains(&r.extractor.as_str()) {
            v.push(&r.extractor);
        }
    }
    v
}

/// The incremental method with each per-scan extractor: a row per dataset, a column per
/// extractor, each cell segments / error (cm) / extraction + merge (s); `None` when no
/// extractor ran.
pub fn scan_extractor_table(cmp: &Comparison) -> Option<Table> {
    let names = extractor_names(cmp);
    if names.is_empty() {
        return None;
    }
    let mut header = vec!["dataset".to_string()];
    header.extend(names.iter().map(|n| n.to_string()));
    let mut right = vec![true; header.len()];
    right[0] = false;
    let rows = cmp
        .datasets
        .iter()
        .filter(|d| !d.scan_extractors.is_empty())
        .map(|d| {
            let mut row = vec![d.name.clone()];
            row.extend(names.iter().map(|n| {
                match d.scan_extractors.iter().find(|r| r.extractor == *n) {
                    Some(ScanExtractorRun {
                        segments: Some(k),
                        error_mean_m: Some(e),
                        runtime_s: Some(t),
                        ..
                    }) => format!("{k} / {:.2} / {}", e * 100.0, fmt_secs(*t)),
                    Some(r) => format!("failed: {}", r.failed.as_deref().unwrap_or("unknown")),
                    None => "-".into(),
                }
            }));
            row
        })
        .collect();
    Some(Table {
        header,
        right,
        rows,
    })
}

/// A row per dataset, swept method and value: segments and error.
pub fn sweep_table(cmp: &Comparison) -> Table {
    let mut rows = Vec::new();
    for d in &cmp.datasets {
        for sw in &d.sweeps {
            for p in &sw.points {
                let (seg, err) = match (&p.failed, p.segments, p.error_mean_m) {
                    (None, Some(n), Some(e)) => (n.to_string(), format!("{:.2}", e * 100.0)),
                    (f, _, _) => (
                        format!("failed: {}", f.as_deref().unwrap_or("unknown")),
                        String::new(),
                    ),
                };
                rows.push(vec![
                    d.name.clone(),
                    sw.method.to_string(),
                    format!("`{}`", sw.path),
                    p.value.to_string(),
                    seg,
                    err,
                ]);
            }
        }
    }
    Table {
        header: [
            "dataset",
            "method",
            "setting",
            "value",
            "segments",
            "error (cm)",
        ]
        .map(String::from)
        .to_vec(),
        right: vec![false, false, false, true, true, true],
        rows,
    }
}

/// The text above the results table: what every column means.
pub const INTRO: &str = "every method on the same static points of each dataset (after the \
    dynamic-beam filter), followed by the shared merge-and-extend stage. Runtime = \
    extraction + merge, seconds. Error = Sack & Burgard's mean distance of the points within \
    1 m of a segment. Truth columns only for simulated logs with a `<stem>.truth.json`: \
    coverage, precision and phantom length as in `linemap eval`; TruePos/FalsePos and σΔr, \
    σΔα are Nguyen et al.'s chi-square line-matching figures. Duplicated = the share of the \
    map's length that lies within 15 cm of a longer segment of nearly the same direction \
    seen from the same side (`linemap eval`; the two faces of a thick wall are not \
    duplicates); `a → b` gives a baseline map's share (an earlier version's, `--baseline`) \
    and this run's.";

/// The text above the per-scan extractor table.
pub const EXTRACTOR_INTRO: &str = "Nguyen et al.'s per-scan extractors (`--scan-extractor`, \
    `src/scan_lines/`) in place of the incremental method's built-in split-and-merge (its row \
    above); each cell is segments / error (cm) / extraction + merge (s).";

/// The text above the sweep table.
pub const SWEEP_INTRO: &str =
    "Each method's main threshold swept; methods compare at equal map size.";

/// The Markdown report.
pub fn markdown(cmp: &Comparison, has_sweep: bool) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Line-extraction methods compared\n");
    let _ = writeln!(
        s,
        "Generated by `{}` (linemap {}), run from the repository root: {INTRO}\n",
        cmp.command, cmp.tool_version
    );
    let _ = writeln!(
        s,
        "![segments, runtime, error per dataset and method](figures.png)\n"
    );
    let _ = writeln!(
        s,
        "The figures as vector graphics: [figures.svg](figures.svg){}; every table, figure \
         and a zoomable vector map per dataset and method: [index.html](index.html).\n",
        if has_sweep {
            ", [sweep.svg](sweep.svg)"
        } else {
            ""
        }
    );
    s.push_str(&results_table(cmp).markdown());
    for d in cmp.datasets.iter().filter(|d| !d.runs.is_empty()) {
        if let Some(f) = &d.failed {
            let _ = writeln!(s, "\n{}: {}", d.name, md_escape(f));
        }
    }
    let _ = writeln!(s, "\n## Maps\n");
    for d in &cmp.datasets {
        if let Some(p) = &d.maps_png {
            let _ = writeln!(
                s,
                "### {}\n\n`{}`\n\n![{} maps]({})\n",
                d.name,
                d.input.display(),
                d.name,
                p
            );
        }
    }
    if let Some(t) = scan_extractor_table(cmp) {
        let _ = writeln!(
            s,
            "## The incremental method with each per-scan extractor\n"
        );
        let _ = writeln!(s, "{EXTRACTOR_INTRO}\n");
        s.push_str(&t.markdown());
        let _ = writeln!(s);
    }
    if has_sweep {
        let _ = writeln!(s, "## Error versus number of segments\n");
        let _ = writeln!(s, "{SWEEP_INTRO}\n\n![error versus segments](sweep.png)\n");
        s.push_str(&sweep_table(cmp).markdown());
    }
    s
}

/// Writes `compare.json` (every figure) and `README.md` (the Markdown report) into
/// `out_dir`; returns their paths (Markdown, JSON).
pub fn write_tables(
    cmp: &Comparison,
    out_dir: &Path,
    has_sweep: bool,
) -> Result<(PathBuf, PathBuf)> {
    let json = out_dir.join("compare.json");
    crate::output::write_json(&json, cmp)?;
    let path = out_dir.join("README.md");
    crate::output::write_atomic(&path, markdown(cmp, has_sweep).as_bytes())?;
    Ok((path, json))
}

/// A value times `scale` with `digits` decimals, `-` when missing.
fn fmt_opt(v: Option<f64>, scale: f64, digits: usize) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{:.*}", digits, v * scale),
        _ => "-".into(),
    }
}

/// The duplicated share as a percentage, with the baseline's before it when known.
fn fmt_dup(f: &RunFigures) -> String {
    match f.baseline_duplicated_share {
        Some(b) => format!("{:.1} % → {:.1} %", b * 100.0, f.duplicated_share * 100.0),
        None => format!("{:.1} %", f.duplicated_share * 100.0),
    }
}

/// Seconds in one format down a column: one decimal from 10 s, else three (to the
/// millisecond), and `< 0.001` below a millisecond.
fn fmt_secs(v: f64) -> String {
    if v >= 10.0 {
        format!("{v:.1}")
    } else if v >= 0.0005 {
        format!("{v:.3}")
    } else {
        "< 0.001".into()
    }
}

/// Keeps a message on one table cell.
fn md_escape(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runtimes_share_one_format() {
        assert_eq!(fmt_secs(0.027), "0.027");
        assert_eq!(fmt_secs(0.00945), "0.009");
        assert_eq!(fmt_secs(0.0001), "< 0.001");
        assert_eq!(fmt_secs(9.45), "9.450");
        assert_eq!(fmt_secs(12.34), "12.3");
    }

    /// A column of only `-` and empty cells goes; one value keeps it.
    #[test]
    fn columns_without_a_value_are_dropped() {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        let t = Table {
            header: s(&["dataset", "error", "coverage", "precision"]),
            right: vec![false, true, true, true],
            rows: vec![
                s(&["fr079", "3.1", "-", "-"]),
                s(&["broken", "failed: x", "", ""]),
                s(&["office", "1.2", "-", "0.98"]),
            ],
        };
        let t = drop_empty_columns(t);
        assert_eq!(t.header, s(&["dataset", "error", "precision"]));
        assert_eq!(t.right, [false, true, true]);
        assert_eq!(t.rows[2], s(&["office", "1.2", "0.98"]));
    }
}
