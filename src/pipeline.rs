//! The pipeline: load, filter, extract, merge and extend, evaluate, (render). Each stage
//! is timed; the report records what each stage did and the effective config.

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use crate::config::Config;
use crate::error::{Error, Result};
use crate::extract::{Method, MethodStats};
use crate::grid::{FilterStats, GridConfig};
use crate::io::{Input, LoadStats};
use crate::merge::MergeStats;
use crate::point_map::PointMap;
use crate::report::{ErrorStats, SegmentStats, StageTimings};
use crate::segment::{LineMapJson, Segment};

/// Everything needed to judge and reproduce a run.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// linemap's version.
    pub tool_version: &'static str,
    /// The method run.
    pub method: Method,
    /// What loading found.
    pub input: LoadStats,
    /// What registration did, when it ran (`register.method`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub register: Option<crate::register::RegisterStats>,
    /// What the dynamic-beam filter did, when it ran on the whole map.
    pub filter: Option<FilterStats>,
    /// The tiles, when the map was built in tiles (`tiles`; the filter ran per tile).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tiles: Option<crate::tiles::TileStats>,
    /// Points handed to the method.
    pub points: u64,
    /// The method's own figures.
    pub method_stats: MethodStats,
    /// What merging and extending did.
    pub merge: MergeStats,
    /// Segment count and length.
    pub segments: SegmentStats,
    /// Sack & Burgard's per-point error against the points handed to the method.
    pub error: ErrorStats,
    /// Wall-clock seconds per stage.
    pub timings_secs: StageTimings,
    /// The effective configuration.
    pub config: Config,
}

/// The result of a run.
#[derive(Debug, Clone)]
pub struct Output {
    /// The final segments, sorted.
    pub segments: Vec<Segment>,
    /// The points the method saw (after filtering).
    pub map: PointMap,
    /// The report.
    pub report: Report,
    /// The occupancy grid of the dynamic-beam filter, when it ran.
    pub grid: Option<crate::grid::OccupancyGrid>,
    /// The points the filter removed, when it ran.
    pub removed: Option<PointMap>,
    /// The scans' registered poses, when registration ran.
    pub registered: Option<Vec<crate::scan::Scan>>,
}

impl Output {
    /// The map in its JSON form.
    pub fn line_map(&self) -> LineMapJson {
        LineMapJson {
            frame: self.report.input.frame.clone(),
            units: "m".into(),
            method: Some(self.report.method.name().into()),
            segments: self.segments.iter().map(Segment::to_json).collect(),
        }
    }

    /// The map as a PNG image over its points, with a legend of the method, the
    /// segments and the per-point error of this run.
    pub fn render(&self, cfg: &crate::render::RenderConfig) -> Result<image::RgbImage> {
        let legend = crate::render::Legend {
            method: Some(self.report.method.name().to_string()),
            segments: self.segments.len(),
            total_length_m: self.report.segments.total_length_m,
            error: Some(self.report.error.clone()),
        };
        crate::render::render_with_legend(&self.map, &self.segments, cfg, &legend)
    }
}

/// A stage of the pipeline as it ends: its name and its seconds (for progress output).
pub type StageObserver<'a> = &'a (dyn Fn(&str, f64) + Sync);

/// Runs the pipeline on the file at `path`.
pub fn run(path: &Path, cfg: &Config) -> Result<Output> {
    run_observed(path, cfg, &|_, _| {})
}

/// [`run`], telling `on_stage` as each stage ends (load, register, filter, extract,
/// merge, evaluate).
pub fn run_observed(path: &Path, cfg: &Config, on_stage: StageObserver) -> Result<Output> {
    cfg.validate()?;
    let t0 = Instant::now();
    // Load the log (or point file).
    let (input, load_stats) = crate::io::load(path, &cfg.io)?;
    let load = t0.elapsed().as_secs_f64();
    on_stage("load", load);
    let tiled = match (&input, cfg.register.method) {
        (Input::Scans(_), None) => cfg.tiles.size_for(load_stats.valid_points),
        _ => None,
    };
    if cfg.register.method.is_some() && cfg.tiles.size_m.is_some() {
        return Err(Error::Config(
            "tiles and registration do not go together: registration needs the whole log \
             (register first, then build the registered log in tiles)"
                .into(),
        ));
    }
    let mut out = match (input, tiled) {
        (Input::Scans(scans), Some(size_m)) => {
            run_tiled(scans, load_stats, cfg, size_m, on_stage).map_err(|e| e.in_file(path))?
        }
        (input, _) => {
            run_input_observed(input, load_stats, cfg, on_stage).map_err(|e| e.in_file(path))?
        }
    };
    out.report.timings_secs.load = load;
    out.report.timings_secs.total = t0.elapsed().as_secs_f64();
    Ok(out)
}

/// Runs the pipeline from filtering on, on an already loaded input.
pub fn run_input(input: Input, load_stats: LoadStats, cfg: &Config) -> Result<Output> {
    run_input_observed(input, load_stats, cfg, &|_, _| {})
}

/// [`run_input`], telling `on_stage` as each stage ends.
pub fn run_input_observed(
    input: Input,
    mut load_stats: LoadStats,
    cfg: &Config,
    on_stage: StageObserver,
) -> Result<Output> {
    cfg.validate()?;
    let t0 = Instant::now();
    let mut timings = StageTimings::default();

    // Registration of odometry-only poses (scan-to-map ICP), before everything else.
    let (input, register, registered) =
        register_input(input, &mut load_stats.warnings, cfg, on_stage)?;

    // Sack & Burgard s2.2: occupancy grid over all scans, drop beams ending in free space.
    let t = Instant::now();
    let (map, filtered) = static_points(input, &cfg.grid)?;
    let (filter, grid, removed) = match filtered {
        Some(f) => (Some(f.stats), Some(f.grid), Some(f.removed)),
        None => (None, None, None),
    };
    timings.filter = t.elapsed().as_secs_f64();
    on_stage("filter", timings.filter);
    if map.points.is_empty() {
        return Err(Error::EmptyInput {
            reason: "no points left after filtering".into(),
            path: load_stats.path.clone(),
        });
    }

    // Extract segments with the configured method.
    let t = Instant::now();
    let mut method_stats = MethodStats::new();
    let mut raw = cfg
        .extract
        .extractor(&cfg.merge)
        .extract(&map, &mut method_stats)?;
    timings.extract = t.elapsed().as_secs_f64();
    on_stage(cfg.extract.method.name(), timings.extract);

    // Sack & Burgard s2.2: merge collinear segments, extend them to meet at corners. Merging needs
    // to know from which side each segment was seen.
    let t = Instant::now();
    crate::merge::observe(&mut raw, &map, &cfg.merge);
    let (segments, mut merge) = crate::merge::merge_and_extend(raw, &cfg.merge);
    let (segments, refused) = crate::merge::refuse_unsupported(segments, &map, &cfg.merge);
    merge.refused_unsupported = refused;
    merge.segments_out = segments.len();
    timings.merge = t.elapsed().as_secs_f64();
    on_stage("merge", timings.merge);

    // Sack & Burgard Fig. 3: per-point approximation error.
    let t = Instant::now();
    let error = crate::report::evaluate(&map.points, &segments, &cfg.report);
    timings.evaluate = t.elapsed().as_secs_f64();
    on_stage("evaluate", timings.evaluate);
    timings.total = t0.elapsed().as_secs_f64();

    let report = Report {
        tool_version: env!("CARGO_PKG_VERSION"),
        method: cfg.extract.method,
        input: load_stats,
        register,
        filter,
        tiles: None,
        points: map.points.len() as u64,
        method_stats,
        merge,
        segments: SegmentStats::of(&segments),
        error,
        timings_secs: timings,
        config: cfg.clone(),
    };
    Ok(Output {
        segments,
        map,
        report,
        grid,
        removed,
        registered,
    })
}

/// The scans registered first when `cfg.register.method` is set (their logged poses
/// become odometry), with the registration's statistics and the registered poses;
/// other inputs unchanged.
fn register_input(
    input: Input,
    warnings: &mut Vec<String>,
    cfg: &Config,
    on_stage: StageObserver,
) -> Result<(
    Input,
    Option<crate::register::RegisterStats>,
    Option<Vec<crate::scan::Scan>>,
)> {
    Ok(match (input, cfg.register.method) {
        (Input::Scans(mut scans), Some(method)) => {
            // The logged poses as odometry: none, or never moving, is an error; a jump
            // is taken as a reset, with a warning naming the scan (`register::odometry`).
            warnings.extend(crate::register::check_odometry(&mut scans)?);
            let stats = match method {
                crate::register::Register::Icp => crate::register::icp(&mut scans, &cfg.register),
                crate::register::Register::Fastslam => {
                    let t = Instant::now();
                    let f = crate::register::fastslam_registration(&mut scans, &cfg.register);
                    let fc = &cfg.register.fastslam;
                    crate::register::RegisterStats {
                        method: format!(
                            "fastslam ({} proposal, {}, {}, {} particles{})",
                            crate::register::value_name(fc.proposal),
                            fc.landmarks,
                            crate::register::value_name(fc.association),
                            fc.particles,
                            match fc.motion {
                                crate::register::fastslam::Motion::Odometry => "",
                                crate::register::fastslam::Motion::Icp => ", on icp's poses",
                            }
                        ),
                        scans: scans.len(),
                        matched_share: f.matched_share,
                        landmarks: Some(f.landmarks),
                        resamplings: Some(f.resamplings),
                        diverse_scans: Some(f.diverse_scans),
                        polish_shift_m: fc.polish.then_some(f.polish_shift_m),
                        time_s: t.elapsed().as_secs_f64(),
                        ..Default::default()
                    }
                }
            };
            // A non-finite pose would be written into the TUM file and place the scan
            // nowhere: an error, not output.
            if let Some((k, (field, v))) = scans
                .iter()
                .enumerate()
                .find_map(|(k, s)| s.world_from_sensor.non_finite().map(|f| (k, f)))
            {
                return Err(Error::Method {
                    method: "register",
                    reason: format!(
                        "{}: scan {k}: the registered pose has {field} = {v}, expected finite \
                         (no poses written)",
                        stats.method
                    ),
                });
            }
            let poses = scans
                .iter()
                .map(|s| crate::scan::Scan {
                    ranges_m: Vec::new(),
                    ..s.clone()
                })
                .collect();
            on_stage("register", stats.time_s);
            (Input::Scans(scans), Some(stats), Some(poses))
        }
        (Input::Points(_), Some(_)) => {
            return Err(Error::Method {
                method: "register",
                reason: "registration needs scans (a log), not a point file".into(),
            });
        }
        (input, _) => (input, None, None),
    })
}

/// Builds the map of `scans` in tiles of `size_m` ([`crate::tiles`]): every tile (as
/// many at once as there are threads), then the stitch, then the per-point error over
/// all tiles' points. The same bytes as `linemap plan` + `run-task` + `stitch`. The
/// scans are dropped once the tiles are built.
pub fn run_tiled(
    scans: Vec<crate::scan::Scan>,
    load_stats: LoadStats,
    cfg: &Config,
    size_m: f64,
    on_stage: StageObserver,
) -> Result<Output> {
    cfg.validate()?;
    let t0 = Instant::now();
    let mut timings = StageTimings::default();
    let tiles = crate::tiles::plan_tiles(&scans, size_m, cfg)?;
    let boxes = crate::tiles::scan_boxes(&scans, cfg);
    crate::progress::start("tiles built", Some(tiles.len() as u64));
    let done = || crate::progress::advance_outer(1);
    let results = crate::tiles::run_tiles(&scans, &boxes, &tiles, cfg, &done)?;
    drop((scans, boxes));
    timings.extract = t0.elapsed().as_secs_f64();
    on_stage("tiles", timings.extract);
    finish_tiled(results, load_stats, cfg, size_m, timings, on_stage)
}

/// The stitch and the report of a tiled build from its tiles' results (in tile order).
pub fn finish_tiled(
    mut results: Vec<crate::tiles::TileResult>,
    load_stats: LoadStats,
    cfg: &Config,
    size_m: f64,
    mut timings: StageTimings,
    on_stage: StageObserver,
) -> Result<Output> {
    let t = Instant::now();
    let stitched = crate::tiles::stitch(&mut results, cfg, size_m);
    timings.merge = t.elapsed().as_secs_f64();
    on_stage("stitch", timings.merge);
    if results.iter().all(|r| r.points.is_empty()) {
        return Err(Error::EmptyInput {
            reason: "no points left after filtering".into(),
            path: load_stats.path.clone(),
        });
    }
    let t = Instant::now();
    let error = crate::tiles::evaluate(&results, &stitched.segments, &cfg.report);
    let map = crate::tiles::into_map(results);
    timings.evaluate = t.elapsed().as_secs_f64();
    on_stage("evaluate", timings.evaluate);
    timings.total = timings.extract + timings.merge + timings.evaluate;
    let mut method_stats = MethodStats::new();
    method_stats.insert(
        "tiles".into(),
        serde_json::Value::from(stitched.stats.tiles as u64),
    );
    let report = Report {
        tool_version: env!("CARGO_PKG_VERSION"),
        method: cfg.extract.method,
        input: load_stats,
        register: None,
        filter: None,
        tiles: Some(stitched.stats),
        points: map.points.len() as u64,
        method_stats,
        merge: stitched.merge,
        segments: SegmentStats::of(&stitched.segments),
        error,
        timings_secs: timings,
        config: cfg.clone(),
    };
    Ok(Output {
        segments: stitched.segments,
        map,
        report,
        grid: None,
        removed: None,
        registered: None,
    })
}

/// The static points of a loaded input, the pipeline's filter stage: the dynamic-beam
/// filter ([`crate::grid::filter_dynamic`]) when `grid.enabled` and the input has scans,
/// with what it found (its map moved out into the first value); else all points and
/// `None`. The one place the filter is run, for `build`, `render`, `eval` and `compare`.
pub fn static_points(
    input: Input,
    grid: &GridConfig,
) -> Result<(PointMap, Option<crate::grid::Filtered>)> {
    Ok(match input {
        Input::Scans(scans) if grid.enabled => {
            let mut f = crate::grid::filter_dynamic(&scans, grid)?;
            (std::mem::take(&mut f.map), Some(f))
        }
        Input::Scans(scans) => (PointMap::from_scans(&scans, |_, _| true), None),
        Input::Points(map) => (map, None),
    })
}

/// The output file stem of an input path: its file name without `.gz`, `.log`,
/// `.txt`, `.carmen` and bag suffixes (`.mcap`, `.db3`, `.bag`); a rosbag2
/// `metadata.yaml` is named by its folder.
pub fn output_stem(path: &Path) -> String {
    let yaml = path.file_name().is_some_and(|n| n == "metadata.yaml");
    let named = match path.parent().and_then(Path::file_name) {
        Some(folder) if yaml => Path::new(folder),
        _ => path,
    };
    let mut name = named
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "input".into());
    for suffix in [
        ".gz", ".log", ".clf", ".txt", ".carmen", ".xy", ".mcap", ".db3", ".bag",
    ] {
        if let Some(s) = name.strip_suffix(suffix) {
            name = s.to_string();
        }
    }
    if name.is_empty() {
        "input".into()
    } else {
        name
    }
}
