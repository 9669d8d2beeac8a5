//! `linemap compare`: every method on every dataset, as a Markdown report with PNG plots
//! in the manner of Sack & Burgard's Fig. 3.
//!
//! Parameters ([`CompareOptions`]): the inputs (files, or folders searched recursively
//! for logs), the methods (default incremental, offline, em), the output folder (default maps), the
//! config of every run, the threshold sweeps ([`default_sweeps`]) and the width of each
//! map panel (default 640 px).
//!
//! Per dataset:
//!
//! 1. load it once, and run the dynamic-beam filter once ([`crate::eval::static_map`]);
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
//! Outputs in the folder: `README.md` (tables, links), `compare.json` (every figure),
//! `figures.png` (segments, runtime on a log axis, error per point: bars per dataset and
//! method), `<dataset>.maps.png`, and `sweep.png`.

use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::time::Instant;

use image::RgbImage;
use serde::Serialize;

use crate::config::Config;
use crate::error::{Error, Result};
use crate::extract::Method;
use crate::io::Input;
use crate::point_map::PointMap;
use crate::render::{GLYPH_HEIGHT, PALETTE, RenderConfig, draw_text, fill_rect, text_width};
use crate::report::ErrorStats;
use crate::segment::Segment;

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

/// File names that count as logs when a folder is searched.
pub(crate) fn is_log_name(name: &str) -> bool {
    [
        ".log",
        ".log.gz",
        ".clf",
        ".clf.gz",
        ".carmen",
        ".carmen.gz",
        ".mcap",
    ]
    .iter()
    .any(|s| name.ends_with(s))
}

/// Expands folders into the log files below them (sorted); files are kept as given.
pub fn expand_inputs(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
        let rd = std::fs::read_dir(dir).map_err(|source| Error::Io {
            action: "listing folder",
            source,
            path: dir.to_path_buf(),
        })?;
        let mut entries: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(&p, out)?;
            } else if p
                .file_name()
                .is_some_and(|n| is_log_name(&n.to_string_lossy()))
            {
                out.push(p);
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            walk(p, &mut out)?;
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

/// Compares the methods on one input.
fn compare_one(
    input: &Path,
    name: &str,
    opts: &CompareOptions,
) -> (DatasetResult, MethodMaps, PointMap) {
    let cfg = &opts.config;
    let mut ds = DatasetResult::new(name, input);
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
    let map = match guarded(|| crate::eval::static_map(input_data, &cfg.grid)) {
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
        match crate::eval::read_line_map(&tp) {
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
    for &method in &opts.methods {
        let mut c = cfg.clone();
        c.extract.method = method;
        if !opts.quiet {
            eprintln!("compare: {name}: {method}");
        }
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
                    let (_, mut segs) = crate::eval::read_line_map(&path).ok()?;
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

    for sweep in opts
        .sweeps
        .iter()
        .filter(|s| opts.methods.contains(&s.method))
    {
        let mut points = Vec::new();
        for &value in &sweep.values {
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
            if !opts.quiet {
                eprintln!("compare: {}: incremental with {name}", ds.name);
            }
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

/// Runs the comparison and writes the report; returns the Markdown file's path.
pub fn run_compare(opts: &CompareOptions) -> Result<PathBuf> {
    let inputs = expand_inputs(&opts.inputs)?;
    std::fs::create_dir_all(&opts.out_dir).map_err(|source| Error::Io {
        action: "creating output folder",
        source,
        path: opts.out_dir.clone(),
    })?;
    let mut names: Vec<String> = Vec::new();
    let mut datasets = Vec::new();
    for input in &inputs {
        let mut name = crate::pipeline::output_stem(input);
        if names.contains(&name) {
            name = format!("{name}-{}", names.len() + 1);
        }
        names.push(name.clone());
        let (mut ds, maps, map) = compare_one(input, &name, opts);
        if ds.points > 0 {
            let img = side_by_side(&map, &maps, opts)?;
            let file = format!("{name}.maps.png");
            write_png(&opts.out_dir.join(&file), &img)?;
            ds.maps_png = Some(file);
        }
        datasets.push(ds);
    }
    let cmp = Comparison {
        tool_version: env!("CARGO_PKG_VERSION"),
        command: opts.command.clone(),
        methods: opts.methods.clone(),
        datasets,
    };
    write_report(&cmp, &opts.out_dir)
}

/// Writes `compare.json`, `figures.png`, `sweep.png` (when there are sweeps) and
/// `README.md` into `out_dir`; returns the Markdown file's path.
pub fn write_report(cmp: &Comparison, out_dir: &Path) -> Result<PathBuf> {
    let opts_out = out_dir;
    crate::cli::write_json(&opts_out.join("compare.json"), cmp)?;
    write_png(&opts_out.join("figures.png"), &figures_plot(cmp))?;
    let has_sweep = cmp.datasets.iter().any(|d| !d.sweeps.is_empty());
    if has_sweep {
        write_png(&opts_out.join("sweep.png"), &sweep_plot(cmp))?;
    }
    let md = markdown(cmp, has_sweep);
    let path = opts_out.join("README.md");
    crate::pipeline::write_atomic(&path, md.as_bytes())?;
    Ok(path)
}

fn write_png(path: &Path, img: &RgbImage) -> Result<()> {
    crate::pipeline::write_atomic(path, &crate::cli::encode_png(img)?)
}

const WHITE: [u8; 3] = [255, 255, 255];
const BLACK: [u8; 3] = [0, 0, 0];
const GREY: [u8; 3] = [200, 200, 200];

/// The colour of method `i` in the plots.
fn method_colour(i: usize) -> [u8; 3] {
    PALETTE[i % PALETTE.len()]
}

/// Pastes `src` into `dst` with its top-left corner at `(x, y)` (clipped).
fn paste(dst: &mut RgbImage, src: &RgbImage, x: u32, y: u32) {
    for (i, j, p) in src.enumerate_pixels() {
        let (u, v) = (x + i, y + j);
        if u < dst.width() && v < dst.height() {
            dst.put_pixel(u, v, *p);
        }
    }
}

/// The methods' maps of one dataset side by side at one scale, each under a title.
pub fn side_by_side(
    map: &PointMap,
    maps: &[(Method, Option<Vec<Segment>>)],
    opts: &CompareOptions,
) -> Result<RgbImage> {
    let base = &opts.config.render;
    let all: Vec<Segment> = maps
        .iter()
        .filter_map(|(_, s)| s.as_ref())
        .flatten()
        .cloned()
        .collect();
    let (lo, hi) = crate::render::extent(map, &all)
        .unwrap_or((crate::geom::Point2::origin(), crate::geom::Point2::origin()));
    let avail = f64::from(opts.map_width_px.saturating_sub(2 * base.margin_px).max(50));
    let mpp = base
        .metres_per_pixel
        .max((hi.x - lo.x) / avail)
        .max((hi.y - lo.y) / (1.5 * avail));
    let rcfg = RenderConfig {
        metres_per_pixel: mpp,
        line_width_px: base.line_width_px.min(2.0),
        ..base.clone()
    };
    let title_h = 34u32;
    let gap = 12u32;
    let mut panels = Vec::new();
    for (method, segs) in maps {
        // Every panel gets the same extent: the points plus two corner markers.
        let mut m = PointMap {
            points: map.points.clone(),
            scans: Vec::new(),
        };
        m.points.push(lo);
        m.points.push(hi);
        let (img, sub) = match segs {
            Some(s) => (
                crate::render::render(&m, s, &rcfg)?,
                format!("{} SEGMENTS", s.len()),
            ),
            None => (crate::render::render(&m, &[], &rcfg)?, "FAILED".to_string()),
        };
        panels.push((img, method.name().to_uppercase(), sub));
    }
    let w: u32 = panels.iter().map(|(p, _, _)| p.width() + gap).sum::<u32>() + gap;
    let h: u32 = panels.iter().map(|(p, _, _)| p.height()).max().unwrap_or(1) + title_h;
    let mut out = RgbImage::from_pixel(w.max(1), h, image::Rgb(WHITE));
    let mut x = gap;
    for (p, title, sub) in &panels {
        draw_text(&mut out, i64::from(x), 4, title, 2, BLACK);
        draw_text(&mut out, i64::from(x), 22, sub, 1, BLACK);
        paste(&mut out, p, x, title_h);
        x += p.width() + gap;
    }
    Ok(out)
}

/// A 1-2-5 step of about `range / 5`.
fn nice_step(range: f64) -> f64 {
    if !(range.is_finite() && range > 0.0) {
        return 1.0;
    }
    let raw = range / 5.0;
    let e = raw.log10().floor();
    let base = 10f64.powf(e);
    let f = raw / base;
    let m = if f <= 1.0 {
        1.0
    } else if f <= 2.0 {
        2.0
    } else if f <= 5.0 {
        5.0
    } else {
        10.0
    };
    m * base
}

/// A tick label: few digits, no trailing zeros.
fn tick_label(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    let s = if a >= 100.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.1}")
    } else if a >= 0.01 {
        format!("{v:.3}")
    } else {
        format!("{v:.0e}")
    };
    if s.contains('.') && !s.contains('e') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// A metric of the bar plot.
struct Metric {
    title: &'static str,
    log: bool,
    /// `values[dataset][method]`.
    values: Vec<Vec<Option<f64>>>,
}

/// Sack & Burgard Fig. 3: a bar panel per metric, a row per dataset, a bar per method.
fn figures_plot(cmp: &Comparison) -> RgbImage {
    let get = |f: &dyn Fn(&RunFigures) -> f64| -> Vec<Vec<Option<f64>>> {
        cmp.datasets
            .iter()
            .map(|d| {
                cmp.methods
                    .iter()
                    .map(|m| {
                        d.runs
                            .iter()
                            .find(|r| r.method == *m)
                            .and_then(|r| r.figures.as_ref())
                            .map(f)
                    })
                    .collect()
            })
            .collect()
    };
    let metrics = [
        Metric {
            title: "SEGMENTS",
            log: false,
            values: get(&|f| f.segments as f64),
        },
        Metric {
            title: "RUNTIME, s (LOG AXIS)",
            log: true,
            values: get(&|f| f.runtime_s),
        },
        Metric {
            title: "ERROR PER POINT, cm",
            log: false,
            values: get(&|f| f.error.mean_m * 100.0),
        },
    ];
    let labels: Vec<String> = cmp.datasets.iter().map(|d| d.name.clone()).collect();
    bar_chart(&labels, &cmp.methods, &metrics)
}

fn bar_chart(labels: &[String], methods: &[Method], metrics: &[Metric]) -> RgbImage {
    let nm = methods.len().max(1) as u32;
    let bar_h = 7u32;
    let row_h = nm * bar_h + 8;
    let label_w = labels
        .iter()
        .map(|l| text_width(l, 1))
        .max()
        .unwrap_or(0)
        .max(40) as u32
        + 12;
    let panel_w = 300u32;
    let panel_gap = 30u32;
    let top = 56u32;
    let bottom = 30u32;
    let rows = labels.len().max(1) as u32;
    let plot_h = rows * row_h;
    let w = label_w + metrics.len() as u32 * (panel_w + panel_gap) + 10;
    let h = top + plot_h + bottom;
    let mut img = RgbImage::from_pixel(w, h, image::Rgb(WHITE));
    // Legend.
    let mut lx = 10i64;
    for (i, m) in methods.iter().enumerate() {
        fill_rect(&mut img, lx as f64, 8.0, 10.0, 8.0, method_colour(i));
        draw_text(&mut img, lx + 14, 9, &m.name().to_uppercase(), 1, BLACK);
        lx += 14 + text_width(m.name(), 1) + 20;
    }
    // Dataset labels.
    for (k, l) in labels.iter().enumerate() {
        let y = top + k as u32 * row_h + (row_h - GLYPH_HEIGHT as u32) / 2;
        draw_text(&mut img, 6, i64::from(y), &l.to_uppercase(), 1, BLACK);
    }
    for (pi, metric) in metrics.iter().enumerate() {
        let x0 = f64::from(label_w + pi as u32 * (panel_w + panel_gap));
        let pw = f64::from(panel_w);
        let vals: Vec<f64> = metric
            .values
            .iter()
            .flatten()
            .flatten()
            .copied()
            .filter(|v| v.is_finite() && (!metric.log || *v > 0.0))
            .collect();
        let vmax = vals.iter().copied().fold(0.0, f64::max);
        // The axis: linear [0, max], or log decades around the values.
        let (lo, hi) = if metric.log {
            let vmin = vals.iter().copied().fold(f64::INFINITY, f64::min);
            if vals.is_empty() {
                (-3.0, 1.0)
            } else {
                let lo = vmin.log10().floor();
                (lo, vmax.log10().ceil().max(lo + 1.0))
            }
        } else {
            let step = nice_step(vmax.max(1e-9));
            (0.0, (vmax / step).ceil().max(1.0) * step)
        };
        let pos = |v: f64| -> f64 {
            let t = if metric.log {
                (v.max(1e-300).log10() - lo) / (hi - lo)
            } else {
                (v - lo) / (hi - lo)
            };
            x0 + t.clamp(0.0, 1.0) * pw
        };
        draw_text(
            &mut img,
            x0 as i64,
            i64::from(top) - 28,
            metric.title,
            1,
            BLACK,
        );
        // Grid and ticks.
        let ticks: Vec<f64> = if metric.log {
            (lo as i64..=hi as i64)
                .map(|e| 10f64.powi(e as i32))
                .collect()
        } else {
            let step = nice_step(hi);
            (0..=((hi / step).round() as i64))
                .map(|k| k as f64 * step)
                .collect()
        };
        for t in ticks {
            let x = pos(t);
            fill_rect(&mut img, x, f64::from(top), 1.0, f64::from(plot_h), GREY);
            let s = tick_label(t);
            let tw = text_width(&s, 1) as f64;
            draw_text(
                &mut img,
                (x - tw / 2.0) as i64,
                i64::from(top + plot_h + 6),
                &s,
                1,
                BLACK,
            );
        }
        fill_rect(&mut img, x0, f64::from(top), 1.0, f64::from(plot_h), BLACK);
        fill_rect(&mut img, x0, f64::from(top + plot_h), pw, 1.0, BLACK);
        for (k, row) in metric.values.iter().enumerate() {
            for (mi, v) in row.iter().enumerate() {
                let y = f64::from(top + k as u32 * row_h + 4 + mi as u32 * bar_h);
                match v {
                    Some(v) if v.is_finite() => {
                        let x1 = pos(*v);
                        let start = if metric.log { x0 } else { pos(0.0) };
                        fill_rect(
                            &mut img,
                            start + 1.0,
                            y,
                            (x1 - start).max(1.0),
                            6.0,
                            method_colour(mi),
                        );
                    }
                    _ => draw_text(&mut img, x0 as i64 + 4, y as i64, "x", 1, method_colour(mi)),
                }
            }
        }
    }
    img
}

/// Error versus number of segments: a panel per dataset, a polyline per method.
fn sweep_plot(cmp: &Comparison) -> RgbImage {
    let panels: Vec<&DatasetResult> = cmp
        .datasets
        .iter()
        .filter(|d| !d.sweeps.is_empty())
        .collect();
    let (pw, ph) = (320u32, 230u32);
    let cols = 3u32.min(panels.len().max(1) as u32);
    let rows = (panels.len() as u32).div_ceil(cols).max(1);
    let legend_h = 40u32;
    let mut img = RgbImage::from_pixel(cols * pw, rows * ph + legend_h, image::Rgb(WHITE));
    let mut lx = 10i64;
    for (i, m) in cmp.methods.iter().enumerate() {
        fill_rect(&mut img, lx as f64, 8.0, 10.0, 8.0, method_colour(i));
        draw_text(&mut img, lx + 14, 9, &m.name().to_uppercase(), 1, BLACK);
        lx += 14 + text_width(m.name(), 1) + 20;
    }
    let label = "X: SEGMENTS (LOG AXIS)  Y: ERROR PER POINT, cm";
    draw_text(&mut img, 10, 24, label, 1, BLACK);
    for (k, d) in panels.iter().enumerate() {
        let ox = f64::from((k as u32 % cols) * pw);
        let oy = f64::from(legend_h + (k as u32 / cols) * ph);
        let (l, r, t, b) = (
            ox + 44.0,
            ox + f64::from(pw) - 14.0,
            oy + 22.0,
            oy + f64::from(ph) - 26.0,
        );
        draw_text(
            &mut img,
            (ox + 44.0) as i64,
            (oy + 6.0) as i64,
            &d.name.to_uppercase(),
            1,
            BLACK,
        );
        let pts: Vec<(f64, f64)> = d
            .sweeps
            .iter()
            .flat_map(|s| s.points.iter())
            .filter_map(|p| Some((p.segments? as f64, p.error_mean_m? * 100.0)))
            .filter(|(s, e)| *s > 0.0 && e.is_finite())
            .collect();
        fill_rect(&mut img, l, t, 1.0, b - t, BLACK);
        fill_rect(&mut img, l, b, r - l, 1.0, BLACK);
        if pts.is_empty() {
            draw_text(
                &mut img,
                (l + 10.0) as i64,
                ((t + b) / 2.0) as i64,
                "NO RUNS",
                1,
                BLACK,
            );
            continue;
        }
        let smin = pts.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
        let smax = pts.iter().map(|p| p.0).fold(0.0, f64::max);
        let emax = pts.iter().map(|p| p.1).fold(0.0, f64::max);
        let (xlo, mut xhi) = (smin.log10().floor(), smax.log10().ceil());
        if xhi <= xlo {
            xhi = xlo + 1.0;
        }
        let ystep = nice_step(emax.max(1e-6));
        let yhi = (emax / ystep).ceil().max(1.0) * ystep;
        let px = |s: f64| l + (s.log10() - xlo) / (xhi - xlo) * (r - l);
        let py = |e: f64| b - (e / yhi).clamp(0.0, 1.0) * (b - t);
        for e in xlo as i64..=xhi as i64 {
            let v = 10f64.powi(e as i32);
            let x = px(v);
            fill_rect(&mut img, x, t, 1.0, b - t, GREY);
            let s = tick_label(v);
            draw_text(
                &mut img,
                (x - text_width(&s, 1) as f64 / 2.0) as i64,
                (b + 6.0) as i64,
                &s,
                1,
                BLACK,
            );
        }
        for k in 0..=((yhi / ystep).round() as i64) {
            let v = k as f64 * ystep;
            let y = py(v);
            fill_rect(&mut img, l, y, r - l, 1.0, GREY);
            let s = tick_label(v);
            draw_text(
                &mut img,
                (l - 4.0) as i64 - text_width(&s, 1),
                (y - 3.0) as i64,
                &s,
                1,
                BLACK,
            );
        }
        for s in &d.sweeps {
            let mi = cmp.methods.iter().position(|m| *m == s.method).unwrap_or(0);
            let c = method_colour(mi);
            let mut line: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter_map(|p| Some((p.segments? as f64, p.error_mean_m? * 100.0)))
                .filter(|(s, _)| *s > 0.0)
                .map(|(s, e)| (px(s), py(e)))
                .collect();
            line.sort_by(|a, b| a.0.total_cmp(&b.0));
            for w in line.windows(2) {
                crate::render::draw_line(&mut img, w[0], w[1], 1.5, c);
            }
            for p in &line {
                fill_rect(&mut img, p.0 - 2.0, p.1 - 2.0, 4.0, 4.0, c);
            }
        }
    }
    img
}

fn fmt_opt(v: Option<f64>, scale: f64, digits: usize) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{:.*}", digits, v * scale),
        _ => "-".into(),
    }
}

/// The Markdown report.
fn markdown(cmp: &Comparison, has_sweep: bool) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(s, "# Line-extraction methods compared\n");
    let _ = writeln!(
        s,
        "Generated by `{}` (linemap {}), run from the repository root: every method on the same static \
         points of each dataset (after the dynamic-beam filter), followed by the shared \
         merge-and-extend stage. Runtime = extraction + merge, seconds. Error = Sack & Burgard's mean \
         distance of the points within 1 m of a segment. Truth columns only for simulated \
         logs with a `<stem>.truth.json`: coverage, precision and phantom length as in \
         `linemap eval`; TruePos/FalsePos and σΔr, σΔα are Nguyen et al.'s chi-square line-matching \
         figures. Duplicated = the share of the map's length that lies within 15 cm of a longer \
         segment of nearly the same direction seen from the same side (`linemap eval`; the \
         two faces of a thick wall are not duplicates); `a → b` gives a baseline map's share \
         (an earlier version's, `--baseline`) and this run's.\n",
        cmp.command, cmp.tool_version
    );
    let _ = writeln!(
        s,
        "![segments, runtime, error per dataset and method](figures.png)\n"
    );
    let _ = writeln!(
        s,
        "| dataset | points | method | segments | length (m) | error (cm) | duplicated | runtime (s) | coverage | precision | phantom (m) | seg/wall | TruePos (observed) | FalsePos | σΔr (cm) | σΔα (deg) |"
    );
    let _ = writeln!(
        s,
        "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    for d in &cmp.datasets {
        if let Some(f) = &d.failed
            && d.runs.is_empty()
        {
            let _ = writeln!(
                s,
                "| {} | - | all | failed: {} | | | | | | | | | | | | |",
                d.name,
                md_escape(f)
            );
            continue;
        }
        for r in &d.runs {
            match (&r.figures, &r.failed) {
                (Some(f), _) => {
                    let t = f.truth.as_ref();
                    let _ = writeln!(
                        s,
                        "| {} | {} | {} | {} | {:.1} | {:.2} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                        d.name,
                        d.points,
                        r.method,
                        f.segments,
                        f.length_m,
                        f.error.mean_m * 100.0,
                        fmt_dup(f),
                        fmt_secs(f.runtime_s),
                        fmt_opt(t.map(|t| t.coverage), 1.0, 3),
                        fmt_opt(t.map(|t| t.precision), 1.0, 3),
                        fmt_opt(t.map(|t| t.phantom_length_m), 1.0, 2),
                        fmt_opt(t.map(|t| t.segments_per_observed_wall), 1.0, 2),
                        t.map(|t| format!(
                            "{:.3} ({})",
                            t.true_pos,
                            fmt_opt(t.true_pos_observed, 1.0, 3)
                        ))
                        .unwrap_or_else(|| "-".into()),
                        fmt_opt(t.map(|t| t.false_pos), 1.0, 3),
                        fmt_opt(t.and_then(|t| t.sigma_dr_m), 100.0, 2),
                        fmt_opt(
                            t.and_then(|t| t.sigma_dalpha_rad),
                            180.0 / std::f64::consts::PI,
                            2
                        ),
                    );
                }
                (None, f) => {
                    let _ = writeln!(
                        s,
                        "| {} | {} | {} | failed: {} | | | | | | | | | | | | |",
                        d.name,
                        d.points,
                        r.method,
                        md_escape(f.as_deref().unwrap_or("unknown"))
                    );
                }
            }
        }
    }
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
    let extractors: Vec<&str> = cmp
        .datasets
        .iter()
        .flat_map(|d| d.scan_extractors.iter().map(|r| r.extractor.as_str()))
        .fold(Vec::new(), |mut v, n| {
            if !v.contains(&n) {
                v.push(n);
            }
            v
        });
    if !extractors.is_empty() {
        let _ = writeln!(
            s,
            "## The incremental method with each per-scan extractor\n"
        );
        let _ = writeln!(
            s,
            "Nguyen et al.'s per-scan extractors (`--scan-extractor`, `src/scan_lines/`) in place of \
             the incremental method's built-in split-and-merge (its row above); each cell is \
             segments / error (cm) / extraction + merge (s).\n"
        );
        let _ = writeln!(s, "| dataset | {} |", extractors.join(" | "));
        let _ = writeln!(s, "|---|{}", "---:|".repeat(extractors.len()));
        for d in cmp
            .datasets
            .iter()
            .filter(|d| !d.scan_extractors.is_empty())
        {
            let cells: Vec<String> = extractors
                .iter()
                .map(
                    |n| match d.scan_extractors.iter().find(|r| r.extractor == *n) {
                        Some(ScanExtractorRun {
                            segments: Some(k),
                            error_mean_m: Some(e),
                            runtime_s: Some(t),
                            ..
                        }) => format!("{k} / {:.2} / {}", e * 100.0, fmt_secs(*t)),
                        Some(r) => format!(
                            "failed: {}",
                            md_escape(r.failed.as_deref().unwrap_or("unknown"))
                        ),
                        None => "-".into(),
                    },
                )
                .collect();
            let _ = writeln!(s, "| {} | {} |", d.name, cells.join(" | "));
        }
        let _ = writeln!(s);
    }
    if has_sweep {
        let _ = writeln!(s, "## Error versus number of segments\n");
        let _ = writeln!(
            s,
            "Each method's main threshold swept; methods compare at equal map size.\n\n![error versus segments](sweep.png)\n"
        );
        let _ = writeln!(
            s,
            "| dataset | method | setting | value | segments | error (cm) |"
        );
        let _ = writeln!(s, "|---|---|---|---:|---:|---:|");
        for d in &cmp.datasets {
            for sw in &d.sweeps {
                for p in &sw.points {
                    let (seg, err) = match (&p.failed, p.segments, p.error_mean_m) {
                        (None, Some(n), Some(e)) => (n.to_string(), format!("{:.2}", e * 100.0)),
                        (f, _, _) => (
                            format!("failed: {}", md_escape(f.as_deref().unwrap_or("unknown"))),
                            String::new(),
                        ),
                    };
                    let _ = writeln!(
                        s,
                        "| {} | {} | `{}` | {} | {} | {} |",
                        d.name, sw.method, sw.path, p.value, seg, err
                    );
                }
            }
        }
    }
    s
}

/// Seconds with three significant digits.
/// The duplicated share as a percentage, with the baseline's before it when known.
fn fmt_dup(f: &RunFigures) -> String {
    match f.baseline_duplicated_share {
        Some(b) => format!("{:.1} % → {:.1} %", b * 100.0, f.duplicated_share * 100.0),
        None => format!("{:.1} %", f.duplicated_share * 100.0),
    }
}

fn fmt_secs(v: f64) -> String {
    if v >= 10.0 {
        format!("{v:.1}")
    } else if v >= 0.01 {
        format!("{v:.3}")
    } else {
        format!("{v:.2e}")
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
        use crate::eval::segment_between;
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
        write_png(&out.join("room.maps.png"), &img).unwrap();
        ds.maps_png = Some("room.maps.png".into());
        let cmp = Comparison {
            tool_version: "test",
            command: "linemap compare room.log".into(),
            methods: opts.methods.clone(),
            datasets: vec![ds],
        };
        let md_path = write_report(&cmp, &out).unwrap();
        let md = std::fs::read_to_string(md_path).unwrap();
        assert!(md.contains("| room | "), "{md}");
        // Three method rows, one row of per-scan extractor runs, then one row per sweep
        // value (3 + 6 + 6).
        assert_eq!(md.matches("| room | ").count(), 3 + 1 + 3 + 6 + 6, "{md}");
        assert!(md.contains("## The incremental method with each per-scan extractor"));
        let r = &cmp.datasets[0].scan_extractors[0];
        assert!(r.extractor == "ransac" && r.segments.unwrap() >= 4, "{r:?}");
        for f in ["figures.png", "sweep.png", "compare.json"] {
            assert!(out.join(f).is_file(), "{f}");
        }
    }
}
