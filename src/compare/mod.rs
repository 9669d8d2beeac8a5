//! `linemap compare`: every method on every dataset, as a Markdown report and a web page
//! with SVG and PNG figures in the manner of Sack & Burgard's Fig. 3.
//!
//! Parameters ([`CompareOptions`]): the inputs (files, or folders searched recursively
//! for logs), the methods (default incremental, offline, em), the output folder (default maps), the
//! config of every run, the threshold sweeps ([`default_sweeps`]) and the width of each
//! map panel (default 640 px).
//!
//! Per dataset:
//!
//! 1. load it once, and run the dynamic-beam filter once ([`crate::pipeline::static_points`]);
//!    every method then runs on the same static points (through
//!    [`crate::pipeline::run_input`] with the filtered map), and its runtime is its own
//!    extraction plus the shared merge-and-extend stage;
//! 2. a method that fails (an error, or a panic) is recorded as `failed: <reason>` and
//!    the comparison goes on;
//! 3. the truth is `<stem>.truth.json` next to the input (as the simulator writes it);
//!    when present, the truth figures of [`crate::eval::evaluate_truth`] are computed
//!    against the static points;
//! 4. the maps are rendered side by side at one scale, chosen so each panel is at most
//!    `map_width_px` wide;
//! 5. the sweep: each method's main threshold is set to each of its values (by config
//!    path, so a sweep is any numeric config key) and the method re-run, giving the
//!    per-point error against the number of segments: methods compared at equal map
//!    size.
//!
//! Outputs in the folder, each file written atomically:
//!
//! - [`tables`]: `README.md` (the Markdown report: tables, links) and `compare.json`
//!   (every figure);
//! - [`figures`]: `figures.svg` and `.png` (segments, runtime on a log axis, error per
//!   point: bars per dataset and method), `sweep.svg` and `.png` (error against
//!   segments, each point labelled with its setting), `<dataset>.maps.png` (the methods'
//!   maps side by side) and `<dataset>.<method>.svg` (one zoomable vector map each);
//! - [`html`]: `index.html`, one self-contained page with the tables, the figures and
//!   the SVG maps.

use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::config::Config;
use crate::error::{Error, Result};
use crate::extract::Method;
use crate::io::Input;
use crate::point_map::PointMap;
use crate::report::ErrorStats;
use crate::segment::Segment;

pub mod figures;
pub mod html;
pub mod tables;

/// A sweep of one numeric config key for one method.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sweep {
    /// The method swept.
    pub method: Method,
    /// Dotted config path, e.g. `extract.em.penalty_scale`.
    pub path: String,
    /// The values.
    pub values: Vec<f64>,
}

impl Sweep {
    /// Parses `METHOD:CONFIG.PATH=V1,V2,...`.
    pub fn parse(spec: &str) -> Result<Sweep> {
        let bad = |why: &str| {
            Error::Config(format!(
                "--sweep {spec:?}: {why} (expected METHOD:CONFIG.PATH=V1,V2,...)"
            ))
        };
        let (m, rest) = spec.split_once(':').ok_or_else(|| bad("no ':'"))?;
        let (path, vals) = rest.split_once('=').ok_or_else(|| bad("no '='"))?;
        let method = <Method as clap::ValueEnum>::from_str(m.trim(), true)
            .map_err(|_| bad("unknown method"))?;
        let values = vals
            .split(',')
            .map(|v| {
                v.trim()
                    .parse::<f64>()
                    .map_err(|_| bad("values must be numbers"))
            })
            .collect::<Result<Vec<f64>>>()?;
        if path.trim().is_empty() || values.is_empty() {
            return Err(bad("empty path or values"));
        }
        Ok(Sweep {
            method,
            path: path.trim().to_string(),
            values,
        })
    }
}

/// The main threshold of each method: incremental, the split distance of
/// split-and-merge; offline, Sack & Burgard's ACCU_MIN (the smallest accumulator peak); EM, the
/// multiplier of the per-line BIC penalty.
pub fn default_sweeps() -> Vec<Sweep> {
    vec![
        Sweep {
            method: Method::Incremental,
            path: "extract.incremental.split_merge.split_threshold_m".into(),
            values: vec![0.02, 0.03, 0.05, 0.08, 0.12, 0.2],
        },
        Sweep {
            method: Method::Offline,
            path: "extract.offline.accu_min".into(),
            values: vec![5.0, 9.0, 15.0, 25.0, 40.0, 60.0],
        },
        Sweep {
            method: Method::Em,
            path: "extract.em.penalty_scale".into(),
            values: vec![0.25, 0.5, 1.0, 2.0, 4.0, 8.0],
        },
    ]
}

/// `cfg` with the numeric key at dotted `path` set to `value` (integers stay integers).
pub fn with_setting(cfg: &Config, path: &str, value: f64) -> Result<Config> {
    let mut v = serde_json::to_value(cfg).map_err(|e| Error::Config(e.to_string()))?;
    let ptr = format!("/{}", path.replace('.', "/"));
    let slot = v
        .pointer_mut(&ptr)
        .ok_or_else(|| Error::Config(format!("no config key {path}")))?;
    *slot = if slot.is_u64() || slot.is_i64() {
        serde_json::json!(value.round() as i64)
    } else if slot.is_f64() {
        serde_json::json!(value)
    } else {
        return Err(Error::Config(format!("config key {path} is not a number")));
    };
    serde_json::from_value(v).map_err(|e| Error::Config(format!("{path} = {value}: {e}")))
}

/// What to compare and where to write it.
#[derive(Debug, Clone)]
pub struct CompareOptions {
    /// Files or folders.
    pub inputs: Vec<PathBuf>,
    /// Methods, in column order.
    pub methods: Vec<Method>,
    /// Output folder.
    pub out_dir: PathBuf,
    /// Config of every run (its `extract.method` is overridden).
    pub config: Config,
    /// Threshold sweeps (empty: none).
    pub sweeps: Vec<Sweep>,
    /// Largest width of one map panel, pixels.
    pub map_width_px: u32,
    /// Print no progress.
    pub quiet: bool,
    /// The command line that regenerates the report, quoted in it.
    pub command: String,
    /// A folder of earlier maps (`<dataset>.<method>.lines.json`, or `.lines.json.gz`,
    /// e.g. of an earlier version) whose duplicated share is shown beside each run's.
    pub baseline: Option<PathBuf>,
    /// Per-scan extractors ([`crate::scan_lines`]) to run inside the incremental method
    /// on each dataset with scans, beside the built-in one (empty: none).
    pub scan_extractors: Vec<String>,
}

/// Truth figures of one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TruthSummary {
    /// Fraction of observed truth length covered.
    pub coverage: f64,
    /// Fraction of extracted length near the truth.
    pub precision: f64,
    /// Extracted length far from any truth wall, metres.
    pub phantom_length_m: f64,
    /// Segments per observed truth wall.
    pub segments_per_observed_wall: f64,
    /// Nguyen et al.'s TruePos.
    pub true_pos: f64,
    /// Nguyen et al.'s FalsePos.
    pub false_pos: f64,
    /// TruePos over the observed truth walls only.
    pub true_pos_observed: Option<f64>,
    /// σ of Δr over the matches, metres.
    pub sigma_dr_m: Option<f64>,
    /// σ of Δα over the matches, radians.
    pub sigma_dalpha_rad: Option<f64>,
}

/// Figures of one successful run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunFigures {
    /// Segments.
    pub segments: usize,
    /// Their total length, metres.
    pub length_m: f64,
    /// Sack & Burgard's per-point error.
    pub error: ErrorStats,
    /// Extraction plus merge-and-extend, seconds.
    pub runtime_s: f64,
    /// Share of the map's length that duplicates a longer segment seen from the same
    /// side (see [`crate::eval::duplicates`]).
    pub duplicated_share: f64,
    /// The same figure of the baseline map, when one was given and found.
    pub baseline_duplicated_share: Option<f64>,
    /// Against the truth, when there is one.
    pub truth: Option<TruthSummary>,
}

/// One method on one dataset.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodRun {
    /// The method.
    pub method: Method,
    /// Its figures, when it ran.
    pub figures: Option<RunFigures>,
    /// Why it failed, when it did.
    pub failed: Option<String>,
}

/// One value of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepPoint {
    /// The config value.
    pub value: f64,
    /// Segments, when the run succeeded.
    pub segments: Option<usize>,
    /// Mean per-point error, metres, when the run succeeded.
    pub error_mean_m: Option<f64>,
    /// Why it failed, when it did.
    pub failed: Option<String>,
}

/// One sweep on one dataset.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepResult {
    /// The method.
    pub method: Method,
    /// The config path swept.
    pub path: String,
    /// The runs.
    pub points: Vec<SweepPoint>,
}

/// The incremental method with one per-scan extractor on one dataset.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScanExtractorRun {
    /// The extractor's name.
    pub extractor: String,
    /// Segments, when the run succeeded.
    pub segments: Option<usize>,
    /// Mean per-point error, metres.
    pub error_mean_m: Option<f64>,
    /// Extraction + merge, seconds.
    pub runtime_s: Option<f64>,
    /// Why it failed, when it did.
    pub failed: Option<String>,
}

/// Everything about one dataset.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DatasetResult {
    /// Short name (the file stem).
    pub name: String,
    /// The input file.
    pub input: PathBuf,
    /// The truth file, when found.
    pub truth: Option<PathBuf>,
    /// Static points the methods saw.
    pub points: u64,
    /// Loading, seconds.
    pub load_s: f64,
    /// Dynamic-beam filter, seconds.
    pub filter_s: f64,
    /// Why the dataset could not be loaded (or its truth read), when so.
    pub failed: Option<String>,
    /// Per method.
    pub runs: Vec<MethodRun>,
    /// Per swept method.
    pub sweeps: Vec<SweepResult>,
    /// The incremental method with each per-scan extractor: (extractor, segments, mean
    /// error in metres, extraction + merge seconds), or the failure.
    pub scan_extractors: Vec<ScanExtractorRun>,
    /// The side-by-side maps PNG, relative to the output folder.
    pub maps_png: Option<String>,
    /// Each method's SVG map, relative to the output folder.
    pub map_svgs: Vec<figures::MapSvg>,
}

impl DatasetResult {
    /// An empty result for dataset `name` read from `input`.
    pub fn new(name: &str, input: &Path) -> DatasetResult {
        DatasetResult {
            name: name.to_string(),
            input: input.to_path_buf(),
            truth: None,
            points: 0,
            load_s: 0.0,
            filter_s: 0.0,
            failed: None,
            runs: Vec::new(),
            sweeps: Vec::new(),
            scan_extractors: Vec::new(),
            maps_png: None,
            map_svgs: Vec::new(),
        }
    }
}

/// The whole comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// linemap's version.
    pub tool_version: &'static str,
    /// The command line that regenerates the report.
    pub command: String,
    /// The methods.
    pub methods: Vec<Method>,
    /// Per dataset.
    pub datasets: Vec<DatasetResult>,
}

impl DatasetResult {
    /// What failed on this dataset, one line each (empty when everything ran): the load,
    /// the filter or the truth, each method, each sweep point, each per-scan extractor.
    pub fn failures(&self) -> Vec<String> {
        let name = &self.name;
        let mut out: Vec<String> = self.failed.iter().map(|e| format!("{name}: {e}")).collect();
        for r in &self.runs {
            if let Some(e) = &r.failed {
                out.push(format!("{name}: {}: {e}", r.method));
            }
        }
        for sw in &self.sweeps {
            for p in &sw.points {
                if let Some(e) = &p.failed {
                    out.push(format!(
                        "{name}: sweep {} {}={}: {e}",
                        sw.method, sw.path, p.value
                    ));
                }
            }
        }
        for x in &self.scan_extractors {
            if let Some(e) = &x.failed {
                out.push(format!("{name}: incremental with {}: {e}", x.extractor));
            }
        }
        out
    }
}

/// What a comparison wrote and what failed in it.
#[derive(Debug, Clone)]
pub struct CompareOutcome {
    /// The figures.
    pub comparison: Comparison,
    /// Every file written, the Markdown report first.
    pub written: Vec<PathBuf>,
}

impl CompareOutcome {
    /// The datasets on which anything failed.
    pub fn failed_datasets(&self) -> usize {
        self.comparison
            .datasets
            .iter()
            .filter(|d| !d.failures().is_empty())
            .count()
    }
}

/// Expands folders into the log files below them (sorted, by
/// [`crate::io::inputs::LOG_SUFFIXES`]); files are kept as given.
pub fn expand_inputs(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in inputs {
        // A rosbag2 folder (with metadata.yaml) is one recording.
        if p.is_dir() && crate::io::rosbag2::bag_yaml(p).is_none() {
            out.extend(crate::io::inputs::logs_in(p, true)?);
        } else {
            out.push(p.clone());
        }
    }
    if out.is_empty() {
        return Err(Error::EmptyInput {
            reason: "no log files found".into(),
            path: inputs.first().cloned().unwrap_or_default(),
        });
    }
    Ok(out)
}

/// The truth file of a simulated log: `<stem>.truth.json` beside it.
pub fn truth_path(input: &Path) -> PathBuf {
    let stem = crate::pipeline::output_stem(input);
    input.with_file_name(format!("{stem}.truth.json"))
}

/// Runs `f`, turning a panic into an error message.
fn guarded<T>(f: impl FnOnce() -> Result<T>) -> std::result::Result<T, String> {
    match std::panic::catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(e.to_string()),
        Err(p) => {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown".into());
            Err(format!("panic: {msg}"))
        }
    }
}

/// Each method's segments (`None` when it failed).
pub type MethodMaps = Vec<(Method, Option<Vec<Segment>>)>;

/// Runs one method on a static map.
fn run_method(
    map: &PointMap,
    cfg: &Config,
) -> std::result::Result<crate::pipeline::Output, String> {
    guarded(|| {
        crate::pipeline::run_input(
            Input::Points(map.clone()),
            crate::io::LoadStats::default(),
            cfg,
        )
    })
}

/// Compares the methods on one input, the `n`-th of `total` (for progress).
fn compare_one(
    input: &Path,
    name: &str,
    (n, total): (usize, usize),
    opts: &CompareOptions,
) -> (DatasetResult, MethodMaps, PointMap) {
    let cfg = &opts.config;
    let mut ds = DatasetResult::new(name, input);
    if !opts.quiet {
        eprintln!(
            "compare: [{n}/{total}] {name}: load and filter {}",
            input.display()
        );
    }
    let t = Instant::now();
    let loaded = guarded(|| crate::io::load(input, &cfg.io));
    ds.load_s = t.elapsed().as_secs_f64();
    let input_data = match loaded {
        Ok((i, _)) => i,
        Err(e) => {
            ds.failed = Some(format!("load: {e}"));
            return (ds, Vec::new(), PointMap::default());
        }
    };
    let t = Instant::now();
    let map = match guarded(|| crate::pipeline::static_points(input_data, &cfg.grid)) {
        Ok((m, _)) => m,
        Err(e) => {
            ds.failed = Some(format!("filter: {e}"));
            return (ds, Vec::new(), PointMap::default());
        }
    };
    ds.filter_s = t.elapsed().as_secs_f64();
    ds.points = map.points.len() as u64;

    let tp = truth_path(input);
    let truth = if tp.is_file() {
        match crate::eval::read_line_map(&tp, cfg.io.max_input_bytes) {
            Ok((_, t)) => {
                ds.truth = Some(tp);
                Some(t)
            }
            Err(e) => {
                ds.failed = Some(format!("truth: {e}"));
                None
            }
        }
    } else {
        None
    };

    let maps = compare_map(&mut ds, &map, truth.as_deref(), opts);
    if !opts.quiet {
        let failed = ds.failures().len();
        eprintln!(
            "compare: [{n}/{total}] {name}: done{}",
            if failed > 0 {
                format!(", {failed} runs failed")
            } else {
                String::new()
            }
        );
    }
    (ds, maps, map)
}

/// Runs every method (and the sweeps) on one static map, filling `ds.runs` and
/// `ds.sweeps`; returns each method's segments.
pub fn compare_map(
    ds: &mut DatasetResult,
    map: &PointMap,
    truth: Option<&[Segment]>,
    opts: &CompareOptions,
) -> MethodMaps {
    let cfg = &opts.config;
    let name = ds.name.clone();
    let mut maps = Vec::new();
    let sweeps: Vec<&Sweep> = opts
        .sweeps
        .iter()
        .filter(|s| opts.methods.contains(&s.method))
        .collect();
    let extractors = if map.has_scans() {
        opts.scan_extractors.len()
    } else {
        0
    };
    // Every run on this dataset, for the progress count.
    let runs =
        opts.methods.len() + sweeps.iter().map(|s| s.values.len()).sum::<usize>() + extractors;
    let mut run = 0;
    let mut progress = |what: &str| {
        run += 1;
        if !opts.quiet {
            eprintln!("compare: {name}: run {run}/{runs}: {what}");
        }
    };
    for &method in &opts.methods {
        let mut c = cfg.clone();
        c.extract.method = method;
        progress(&method.to_string());
        match run_method(map, &c) {
            Ok(out) => {
                let te = truth.map(|t| {
                    let e =
                        crate::eval::evaluate_truth(&out.segments, t, Some(&map.points), &cfg.eval);
                    TruthSummary {
                        coverage: e.coverage,
                        precision: e.precision,
                        phantom_length_m: e.phantom_length_m,
                        segments_per_observed_wall: e.segments_per_observed_wall,
                        true_pos: e.lines.true_pos,
                        false_pos: e.lines.false_pos,
                        true_pos_observed: e.lines.true_pos_observed,
                        sigma_dr_m: e.lines.sigma_dr_m,
                        sigma_dalpha_rad: e.lines.sigma_dalpha_rad,
                    }
                });
                let tm = &out.report.timings_secs;
                let baseline = opts.baseline.as_ref().and_then(|dir| {
                    let plain = dir.join(format!("{name}.{method}.lines.json"));
                    let gz = dir.join(format!("{name}.{method}.lines.json.gz"));
                    let path = if plain.is_file() { plain } else { gz };
                    let read = crate::eval::read_line_map(&path, cfg.io.max_input_bytes);
                    // A baseline in a set that is not whole is left out, with a word.
                    if let Err(e @ Error::NotWhole { .. }) = &read {
                        eprintln!("linemap: warning: baseline left out: {e}");
                    }
                    let (_, mut segs) = read.ok()?;
                    crate::merge::observe(&mut segs, map, &cfg.merge);
                    Some(crate::eval::duplicates(&segs, &cfg.eval).share)
                });
                ds.runs.push(MethodRun {
                    method,
                    figures: Some(RunFigures {
                        segments: out.segments.len(),
                        length_m: crate::segment::total_length(&out.segments),
                        error: out.report.error.clone(),
                        runtime_s: tm.extract + tm.merge,
                        duplicated_share: crate::eval::duplicates(&out.segments, &cfg.eval).share,
                        baseline_duplicated_share: baseline,
                        truth: te,
                    }),
                    failed: None,
                });
                maps.push((method, Some(out.segments)));
            }
            Err(e) => {
                ds.runs.push(MethodRun {
                    method,
                    figures: None,
                    failed: Some(e),
                });
                maps.push((method, None));
            }
        }
    }

    for sweep in sweeps {
        let mut points = Vec::new();
        for &value in &sweep.values {
            progress(&format!("sweep {} {}={value}", sweep.method, sweep.path));
            let mut c = cfg.clone();
            c.extract.method = sweep.method;
            let r = with_setting(&c, &sweep.path, value)
                .map_err(|e| e.to_string())
                .and_then(|c| run_method(map, &c));
            points.push(match r {
                Ok(out) => SweepPoint {
                    value,
                    segments: Some(out.segments.len()),
                    error_mean_m: Some(out.report.error.mean_m),
                    failed: None,
                },
                Err(e) => SweepPoint {
                    value,
                    segments: None,
                    error_mean_m: None,
                    failed: Some(e),
                },
            });
        }
        ds.sweeps.push(SweepResult {
            method: sweep.method,
            path: sweep.path.clone(),
            points,
        });
    }

    if map.has_scans() {
        for name in &opts.scan_extractors {
            let mut c = cfg.clone();
            c.extract.method = Method::Incremental;
            c.extract.incremental.scan_extractor = Some(name.clone());
            progress(&format!("incremental with {name}"));
            ds.scan_extractors.push(match run_method(map, &c) {
                Ok(out) => ScanExtractorRun {
                    extractor: name.clone(),
                    segments: Some(out.segments.len()),
                    error_mean_m: Some(out.report.error.mean_m),
                    runtime_s: Some(
                        out.report.timings_secs.extract + out.report.timings_secs.merge,
                    ),
                    failed: None,
                },
                Err(e) => ScanExtractorRun {
                    extractor: name.clone(),
                    segments: None,
                    error_mean_m: None,
                    runtime_s: None,
                    failed: Some(e),
                },
            });
        }
    }
    maps
}

/// Runs the comparison and writes the report; returns what it wrote and the figures
/// (whose [`DatasetResult::failures`] say what failed).
pub fn run_compare(opts: &CompareOptions) -> Result<CompareOutcome> {
    let inputs = expand_inputs(&opts.inputs)?;
    std::fs::create_dir_all(&opts.out_dir).map_err(|source| Error::Io {
        action: "creating output folder",
        source,
        path: opts.out_dir.clone(),
    })?;
    let mut names: Vec<String> = Vec::new();
    let mut datasets = Vec::new();
    let mut maps_written = Vec::new();
    for (i, input) in inputs.iter().enumerate() {
        let mut name = crate::pipeline::output_stem(input);
        if names.contains(&name) {
            name = format!("{name}-{}", names.len() + 1);
        }
        names.push(name.clone());
        let (mut ds, maps, map) = compare_one(input, &name, (i + 1, inputs.len()), opts);
        if ds.points > 0 {
            let img = figures::side_by_side(&map, &maps, opts)?;
            let file = format!("{name}.maps.png");
            let png = crate::output::encode_png(&img)?;
            crate::output::write_atomic(&opts.out_dir.join(&file), &png)?;
            maps_written.push(opts.out_dir.join(&file));
            ds.maps_png = Some(file);
            ds.map_svgs = figures::write_map_svgs(&name, &map, &maps, &opts.out_dir)?;
            maps_written.extend(ds.map_svgs.iter().map(|m| opts.out_dir.join(&m.file)));
        }
        datasets.push(ds);
    }
    let comparison = Comparison {
        tool_version: env!("CARGO_PKG_VERSION"),
        command: opts.command.clone(),
        methods: opts.methods.clone(),
        datasets,
    };
    if !opts.quiet {
        eprintln!("compare: writing the report and its figures");
    }
    let mut written = write_report(&comparison, &opts.out_dir)?;
    written.extend(maps_written);
    Ok(CompareOutcome {
        comparison,
        written,
    })
}

/// Writes the report into `out_dir`: `compare.json`, `README.md`, `figures.svg` and
/// `.png`, `sweep.svg` and `.png` (when there are sweeps) and `index.html`; returns the
/// files written, the Markdown file first. The maps (`<dataset>.maps.png`,
/// `<dataset>.<method>.svg`) are written by [`run_compare`] as each dataset finishes.
pub fn write_report(cmp: &Comparison, out_dir: &Path) -> Result<Vec<PathBuf>> {
    let has_sweep = cmp.datasets.iter().any(|d| !d.sweeps.is_empty());
    let mut written = Vec::new();
    written.extend(figures::figures_plot(cmp)?.write(out_dir, "figures")?);
    if has_sweep {
        written.extend(figures::sweep_plot(cmp)?.write(out_dir, "sweep")?);
    }
    let html = out_dir.join("index.html");
    crate::output::write_atomic(&html, html::index_html(cmp, has_sweep).as_bytes())?;
    written.push(html);
    let (md, json) = tables::write_tables(cmp, out_dir, has_sweep)?;
    written.insert(0, md);
    written.push(json);
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::figures::{nice_step, range_label, side_by_side, tick_label};
    use super::*;

    #[test]
    fn sweep_specs_parse_and_apply() {
        let s =
            Sweep::parse("incremental:extract.incremental.split_merge.split_threshold_m=0.02,0.1")
                .unwrap();
        assert_eq!(s.method, Method::Incremental);
        assert_eq!(s.values, vec![0.02, 0.1]);
        let c = with_setting(&Config::default(), &s.path, 0.1).unwrap();
        assert_eq!(c.extract.incremental.split_merge.split_threshold_m, 0.1);
        // Integers stay integers.
        let c = with_setting(
            &Config::default(),
            "extract.incremental.split_merge.min_points",
            12.0,
        )
        .unwrap();
        assert_eq!(c.extract.incremental.split_merge.min_points, 12);
        assert!(with_setting(&Config::default(), "extract.nope", 1.0).is_err());
        assert!(Sweep::parse("bogus:x=1").is_err());
        assert!(Sweep::parse("em:x=a").is_err());
    }

    #[test]
    fn ticks_are_round() {
        assert_eq!(nice_step(10.0), 2.0);
        assert_eq!(nice_step(0.7), 0.2);
        assert_eq!(tick_label(0.5), "0.5");
        assert_eq!(tick_label(20.0), "20");
        assert_eq!(tick_label(0.001), "1e-3");
        // Enough decimals that neighbouring ticks differ.
        assert_eq!(range_label(2.05, 0.3), "2.05");
        assert_eq!(range_label(2.1, 0.3), "2.1");
        assert_eq!(range_label(20.0, 60.0), "20");
        assert_eq!(range_label(-0.0, 1.0), "0");
    }

    #[test]
    fn truth_sits_beside_the_log() {
        assert_eq!(
            truth_path(Path::new("d/office.log.gz")),
            PathBuf::from("d/office.truth.json")
        );
    }

    /// Scans of a 10 m x 6 m room with a divider, from six poses.
    fn room_map() -> (PointMap, Vec<Segment>) {
        use crate::segment::segment_between;
        let p = |x: f64, y: f64| crate::geom::Point2::new(x, y);
        let walls = vec![
            segment_between(p(0.0, 0.0), p(10.0, 0.0)),
            segment_between(p(10.0, 0.0), p(10.0, 6.0)),
            segment_between(p(10.0, 6.0), p(0.0, 6.0)),
            segment_between(p(0.0, 6.0), p(0.0, 0.0)),
            segment_between(p(5.0, 0.0), p(5.0, 4.0)),
        ];
        let scans: Vec<crate::scan::Scan> = [(2.0, 2.0), (3.0, 4.5), (7.0, 4.5), (8.0, 2.0)]
            .iter()
            .map(|&(x, y)| {
                let n = 720;
                let inc = std::f64::consts::TAU / n as f64;
                let ranges = (0..n)
                    .map(|i| {
                        let a = -std::f64::consts::PI + i as f64 * inc;
                        let (c, s) = (a.cos(), a.sin());
                        walls
                            .iter()
                            .filter_map(|w| {
                                let (ex, ey) = (w.end.x - w.start.x, w.end.y - w.start.y);
                                let det = -c * ey + s * ex;
                                if det.abs() < 1e-12 {
                                    return None;
                                }
                                let (wx, wy) = (w.start.x - x, w.start.y - y);
                                let t = (-wx * ey + wy * ex) / det;
                                let u = (c * wy - s * wx) / det;
                                (t > 1e-9 && (0.0..=1.0).contains(&u)).then_some(t)
                            })
                            .min_by(f64::total_cmp)
                            .map(|r| r as f32)
                            .unwrap_or(crate::scan::NO_RETURN)
                    })
                    .collect();
                crate::scan::Scan {
                    stamp_s: 0.0,
                    world_from_sensor: crate::scan::Pose2 {
                        x_m: x,
                        y_m: y,
                        theta_rad: 0.0,
                    },
                    angle_min_rad: -std::f64::consts::PI,
                    angle_increment_rad: inc,
                    ranges_m: ranges,
                }
            })
            .collect();
        (PointMap::from_scans(&scans, |_, _| true), walls)
    }

    #[test]
    fn report_of_an_in_memory_room() {
        let dir = tempfile::tempdir().unwrap();
        let out = std::env::var_os("LINEMAP_TEST_KEEP")
            .map(PathBuf::from)
            .unwrap_or_else(|| dir.path().to_path_buf());
        std::fs::create_dir_all(&out).unwrap();
        let (map, truth) = room_map();
        let mut sweeps = default_sweeps();
        sweeps[0].values = vec![0.02, 0.05, 0.2];
        let opts = CompareOptions {
            inputs: vec![],
            methods: vec![Method::Incremental, Method::Offline, Method::Em],
            out_dir: out.clone(),
            config: Config::default(),
            sweeps,
            map_width_px: 400,
            quiet: true,
            command: String::new(),
            baseline: None,
            scan_extractors: vec!["ransac".into()],
        };
        let mut ds = DatasetResult::new("room", Path::new("room.log"));
        ds.points = map.points.len() as u64;
        let maps = compare_map(&mut ds, &map, Some(&truth), &opts);
        assert_eq!(ds.runs.len(), 3);
        let inc = ds.runs[0].figures.as_ref().expect("incremental runs");
        assert!(inc.segments >= 5, "{inc:?}");
        assert!(inc.truth.as_ref().unwrap().coverage > 0.9);
        // Every run either has figures or says why it failed.
        for r in &ds.runs {
            assert!(r.figures.is_some() != r.failed.is_some());
        }
        assert_eq!(ds.sweeps[0].points.len(), 3);
        let img = side_by_side(&map, &maps, &opts).unwrap();
        assert!(img.width() > 3 * 100 && img.width() <= 3 * 400 + 4 * 12);
        let png = crate::output::encode_png(&img).unwrap();
        crate::output::write_atomic(&out.join("room.maps.png"), &png).unwrap();
        ds.maps_png = Some("room.maps.png".into());
        ds.map_svgs = figures::write_map_svgs("room", &map, &maps, &out).unwrap();
        assert_eq!(ds.map_svgs.len(), 3);
        let cmp = Comparison {
            tool_version: "test",
            command: "linemap compare room.log".into(),
            methods: opts.methods.clone(),
            datasets: vec![ds],
        };
        let written = write_report(&cmp, &out).unwrap();
        assert_eq!(written.len(), 7, "{written:?}");
        assert!(written.iter().all(|p| p.is_file()), "{written:?}");
        let md = std::fs::read_to_string(&written[0]).unwrap();
        assert!(md.contains("| room | "), "{md}");
        // Three method rows, one row of per-scan extractor runs, then one row per sweep
        // value (3 + 6 + 6).
        assert_eq!(md.matches("| room | ").count(), 3 + 1 + 3 + 6 + 6, "{md}");
        assert!(md.contains("## The incremental method with each per-scan extractor"));
        let r = &cmp.datasets[0].scan_extractors[0];
        assert!(r.extractor == "ransac" && r.segments.unwrap() >= 4, "{r:?}");
        for f in [
            "figures.png",
            "figures.svg",
            "sweep.png",
            "sweep.svg",
            "compare.json",
            "index.html",
            "room.em.svg",
        ] {
            assert!(out.join(f).is_file(), "{f}");
        }
        let html = std::fs::read_to_string(out.join("index.html")).unwrap();
        assert!(html.contains("src=\"room.incremental.svg\""), "{html}");
        // The same numbers as the Markdown: the incremental row's error.
        let inc = cmp.datasets[0].runs[0].figures.as_ref().unwrap();
        let err = format!("{:.2}", inc.error.mean_m * 100.0);
        assert!(
            md.contains(&err) && html.contains(&format!(">{err}<")),
            "{err}"
        );
    }
}
