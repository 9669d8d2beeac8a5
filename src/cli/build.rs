//! `linemap build`: its arguments, the effective config from flags and config file,
//! and the build of one input or a batch.

use std::path::{Path, PathBuf};

use crate::config::Config;
use crate::error::{Error, Result};
use crate::extract::Method;

use super::batch::{distinct_stems, expand_inputs, run_batch};
use super::outputs::write_outputs;
use super::progress::{StageBar, progress};
use super::{BagArgs, DEFAULT_INPUT, ViewArgs, with_threads};
use crate::cluster::BatchEntry;

/// Arguments of `linemap build` (and `linemap plan`), in the groups of its help.
#[derive(Debug, Default, clap::Args)]
pub struct BuildArgs {
    /// Inputs: logs, bags, point files or folders of logs (by the suffixes of
    /// [`crate::io::inputs::LOG_SUFFIXES`]); more than one is a batch.
    #[arg(help = inputs_help())]
    pub inputs: Vec<PathBuf>,
    /// What is read, and how.
    #[command(flatten)]
    pub input: InputArgs,
    /// The line-extraction method and its filter.
    #[command(flatten)]
    pub method: MethodArgs,
    /// What is written, and where.
    #[command(flatten)]
    pub outputs: OutputArgs,
    /// Registration of the scans before the map is built.
    #[command(flatten)]
    pub register: RegisterArgs,
    /// Threads and tiles.
    #[command(flatten)]
    pub performance: PerformanceArgs,
    /// Reading bags (topic, poses, frame: heading "Bags", last) and any input's time
    /// window (under "Input").
    #[command(flatten)]
    pub bag: BagArgs,
}

/// Puts the registration flags into `cfg`; a flag of a registration this build does
/// not run is an error.
fn apply_register(args: &RegisterArgs, cfg: &mut Config) -> Result<()> {
    if let Some(r) = args.register {
        cfg.register.method = Some(r);
    }
    if args.no_loop_closure {
        cfg.register.loop_closure = false;
    }
    // A registration flag for a registration that will not run is a mistake, not a
    // no-op (the method may come from the config file too).
    use crate::register::Register;
    for (given, flag, method) in [
        (args.landmarks.is_some(), "--landmarks", Register::Fastslam),
        (
            args.association.is_some(),
            "--association",
            Register::Fastslam,
        ),
        (args.proposal.is_some(), "--proposal", Register::Fastslam),
        (args.motion.is_some(), "--motion", Register::Fastslam),
        (args.particles.is_some(), "--particles", Register::Fastslam),
        (args.restarts.is_some(), "--restarts", Register::Fastslam),
        (args.seed.is_some(), "--seed", Register::Fastslam),
        (args.no_loop_closure, "--no-loop-closure", Register::Icp),
    ] {
        if given && cfg.register.method != Some(method) {
            return Err(Error::Config(format!(
                "{flag} is a setting of --register {}, which this build does not run",
                crate::register::value_name(method)
            )));
        }
    }
    let f = &mut cfg.register.fastslam;
    if let Some(l) = &args.landmarks {
        f.landmarks = l.clone();
    }
    if let Some(a) = args.association {
        f.association = a;
    }
    if let Some(p) = args.proposal {
        f.proposal = p;
    }
    if let Some(m) = args.motion {
        f.motion = m;
    }
    if let Some(n) = args.particles {
        f.particles = n;
    }
    if let Some(n) = args.restarts {
        f.restarts = n;
    }
    if let Some(s) = args.seed {
        f.seed = s;
    }
    Ok(())
}

/// The help of `build`'s inputs, with the suffixes of [`crate::io::inputs`].
fn inputs_help() -> String {
    format!(
        "Inputs: CARMEN logs (plain or gzipped), ROS 2 and ROS 1 bags, `x y` point files, or \
         folders (every {} file in them, sorted). Default: the bundled simulated office \
         log, data/office.log.gz. With more than one input the build is a batch: each is \
         built, a failure (a panic in linemap included) is reported and the batch goes on, \
         `batch.json` in the output folder lists every input with its outcome and is \
         rewritten as each input ends, and the exit code is 1 when any failed",
        crate::io::inputs::suffixes_text(true)
    )
}

/// `build`'s input options (help heading "Input").
#[derive(Debug, Default, clap::Args)]
#[command(next_help_heading = "Input")]
pub struct InputArgs {
    /// A JSON or TOML config file; keys not given keep their defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Skip broken input lines (counted in the report) instead of failing.
    #[arg(long)]
    pub lenient: bool,
}

/// `build`'s method options (help heading "Method").
#[derive(Debug, Default, clap::Args)]
#[command(next_help_heading = "Method")]
pub struct MethodArgs {
    /// Line-extraction method: incremental (per-scan split-and-merge integrated into a
    /// global map), offline (global iterative Hough) or em (fuzzy-k-means EM), Sack &
    /// Burgard s2.1-2.3; overrides the config file.
    #[arg(long, value_enum, hide_possible_values = true)]
    pub method: Option<Method>,
    /// Do not filter dynamic beams.
    #[arg(long)]
    pub no_filter: bool,
    /// The per-scan extractor inside the incremental method (Nguyen et al. 2005):
    /// split-merge, iepf, incremental, line-regression, ransac, ransac-ist, hough,
    /// hough-ist, em. Default: the built-in split-and-merge.
    #[arg(long, value_name = "NAME")]
    pub scan_extractor: Option<String>,
}

/// `build`'s outputs: the folder, the PNG and the exports (help heading "Outputs").
#[derive(Debug, Default, clap::Args)]
#[command(next_help_heading = "Outputs")]
pub struct OutputArgs {
    /// Also render a PNG of the map over its points.
    #[arg(long)]
    pub png: bool,
    /// Folder for the map, report and PNG.
    #[arg(long, default_value = "out")]
    pub out_dir: PathBuf,
    /// Which part of the map the PNG shows, and at what scale.
    #[command(flatten)]
    pub view: ViewArgs,
    /// Also export the map as SVG (metres, y up, with a scale bar).
    #[arg(long)]
    pub svg: bool,
    /// Draw the map's points under the segments in the SVG (implies --svg).
    #[arg(long)]
    pub svg_points: bool,
    /// Also export the map as DXF (R12 ASCII, LINE entities on layer WALLS, metres).
    #[arg(long)]
    pub dxf: bool,
    /// Also write `<stem>.<method>.geojson`: a FeatureCollection of LineStrings with
    /// lines.json's segment fields; in the map's metres (`"crs": null`), or in WGS 84
    /// with --geo-origin.
    #[arg(long)]
    pub geojson: bool,
    /// Place the map on the Earth for --geojson: the map origin's latitude and longitude
    /// and the compass bearing of its +x axis, degrees (`48.0128,7.8353,90`); the
    /// GeoJSON is then in WGS 84 longitude and latitude (implies --geojson).
    #[arg(long, value_name = "LAT,LON,HEADING")]
    pub geo_origin: Option<crate::export::geo::GeoOrigin>,
    /// Also write `<stem>.<method>.mcap`: the map for Foxglove (foxglove.SceneUpdate) and
    /// RViz (visualization_msgs/MarkerArray), with the static points as a PointCloud2.
    #[arg(long)]
    pub mcap: bool,
    /// Also write `<stem>.<method>.map.yaml` and `.map.pgm`: the occupancy grid as a ROS
    /// map_server map (needs scans and the filter on).
    #[arg(long)]
    pub ros_map: bool,
    /// Also write `<stem>.<method>.grid.png`: the filter's occupancy grid (needs the
    /// filter on).
    #[arg(long)]
    pub grid_png: bool,
    /// Also write `<stem>.<method>.filter.png`: removed points red over kept ones (needs
    /// the filter on).
    #[arg(long)]
    pub filter_png: bool,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `build`'s registration options (help heading "Registration").
#[derive(Debug, Default, clap::Args)]
#[command(next_help_heading = "Registration")]
pub struct RegisterArgs {
    /// Register the scans first (their logged poses become odometry): scan-to-map ICP,
    /// or FastSLAM with line landmarks. Writes `<stem>.<method>.poses.tum` beside the map.
    /// ICP runs scan-to-map ICP, then closes loops with a pose graph; FastSLAM takes its
    /// settings from the flags below and `register.fastslam` in a config file.
    #[arg(long, value_enum)]
    pub register: Option<crate::register::Register>,
    /// ICP: plain scan-to-map ICP, without the pose graph that closes loops after it
    /// (`register.loop_closure = false`).
    #[arg(long)]
    pub no_loop_closure: bool,
    /// FastSLAM: the per-scan extractor of its line landmarks: ransac (default) or
    /// hough (Nguyen et al.'s iterative Hough), hough-ist (the landmark paper's Hough
    /// lines, its Algorithm 2 with its parameters), or any other of `linemap scanlines`
    /// (split-merge, iepf, ...).
    #[arg(long, value_name = "NAME")]
    pub landmarks: Option<String>,
    /// FastSLAM: landmark association: mahalanobis (default: the smallest Mahalanobis
    /// distance within the chi-square gate), nn (the landmark paper's nearest neighbour:
    /// the particle's projections onto both lines within 0.5 m) or ml (maximum
    /// likelihood, a new landmark below p0).
    #[arg(long, value_enum)]
    pub association: Option<crate::register::fastslam::Association>,
    /// FastSLAM: where each particle's pose is drawn from: the odometry's motion model
    /// (FastSLAM 1.0), that model updated by the scan's matched lines (FastSLAM 2.0), or
    /// updated by the scan's points matched to the particle's landmarks and then by its
    /// lines (the default).
    #[arg(long, value_enum)]
    pub proposal: Option<crate::register::fastslam::Proposal>,
    /// FastSLAM: what stands for the odometry: the logged poses, or plain scan-to-map
    /// ICP's poses from them (the landmark paper's fifth model; its own motion noise,
    /// `register.fastslam.icp_motion_*`, wider where ICP and the logged odometry
    /// disagree, `register.fastslam.icp_disagreement`).
    #[arg(long, value_enum)]
    pub motion: Option<crate::register::fastslam::Motion>,
    /// FastSLAM: particles.
    #[arg(long)]
    pub particles: Option<usize>,
    /// FastSLAM: independent runs of the filter, each with its own seed; the path of
    /// largest whole-path weight over them is kept (default 1).
    #[arg(long)]
    pub restarts: Option<usize>,
    /// FastSLAM: seed.
    #[arg(long)]
    pub seed: Option<u64>,
}

/// `build`'s performance options (help heading "Performance").
#[derive(Debug, Default, clap::Args)]
#[command(next_help_heading = "Performance")]
pub struct PerformanceArgs {
    /// Worker threads (0 = one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Build the map in square tiles of this side, metres, each filtered, extracted and
    /// merged alone, then stitched across the seams (`tiles.size_m`). Without it, logs
    /// of more than `tiles.auto_above_returns` returns (40 million) are built in tiles of
    /// `tiles.auto_size_m` (50 m).
    #[arg(long, value_name = "M")]
    pub tile_size: Option<f64>,
}

/// Turns build flags and the optional config file into the effective config.
pub fn build_config(args: &BuildArgs) -> Result<Config> {
    let mut cfg = match &args.input.config {
        Some(p) => Config::from_file(p)?,
        None => Config::default(),
    };
    if let Some(m) = args.method.method {
        cfg.extract.method = m;
    }
    apply_register(&args.register, &mut cfg)?;
    if let Some(e) = &args.method.scan_extractor {
        cfg.extract.incremental.scan_extractor = Some(e.clone());
    }
    if args.method.no_filter {
        cfg.grid.enabled = false;
    }
    if args.outputs.ros_map || args.outputs.grid_png {
        // Their pictures show the free space wherever a beam passed.
        cfg.grid.free_space = crate::grid::FreeSpace::Everywhere;
    }
    if args.input.lenient {
        cfg.io.lenient = true;
    }
    if let Some(m) = args.performance.tile_size {
        cfg.tiles.size_m = Some(m);
    }
    if let Some(t) = args.performance.threads {
        cfg.threads = t;
    }
    args.outputs.view.apply(&mut cfg.render);
    args.bag.apply(&mut cfg.io);
    cfg.validate()?;
    Ok(cfg)
}

pub(super) fn build(args: BuildArgs) -> Result<()> {
    let cfg = build_config(&args)?;
    if args.inputs.is_empty() {
        let input = PathBuf::from(DEFAULT_INPUT);
        if !input.exists() {
            return Err(Error::EmptyInput {
                reason: "no INPUT given and the bundled default log is not here (run from \
                         the repository root, or name a log)"
                    .into(),
                path: input,
            });
        }
        return build_one(&args.outputs, &cfg, &input).map(|_| ());
    }
    let inputs = expand_inputs(&args.inputs)?;
    if let [one] = inputs.as_slice()
        && args.inputs.len() == 1
        && !args.inputs[0].is_dir()
    {
        return build_one(&args.outputs, &cfg, one).map(|_| ());
    }
    distinct_stems(&inputs, &args.outputs.out_dir)?;
    // A batch: keep going past failures and panics, say which failed, summarise.
    std::fs::create_dir_all(&args.outputs.out_dir).map_err(|source| Error::Io {
        action: "creating output folder",
        source,
        path: args.outputs.out_dir.clone(),
    })?;
    let summary = args.outputs.out_dir.join("batch.json");
    let entries = run_batch(&inputs, &summary, cfg.extract.method, |input| {
        build_one(&args.outputs, &cfg, input).map(|r| BatchEntry {
            input: input.to_path_buf(),
            ok: true,
            error: None,
            segments: Some(r.segments.count),
            error_mean_m: Some(r.error.mean_m),
            time_s: Some(r.timings_secs.total),
        })
    })?;
    let failed = entries.iter().filter(|e| !e.ok).count();
    if !args.outputs.quiet {
        say!(
            "batch: {} of {} inputs built, {failed} failed; wrote {}",
            entries.len() - failed,
            entries.len(),
            summary.display()
        );
    }
    if failed > 0 {
        return Err(Error::Batch {
            failed,
            total: entries.len(),
            summary,
        });
    }
    Ok(())
}

/// Builds one input and writes its output set; returns its report.
pub(super) fn build_one(
    args: &OutputArgs,
    cfg: &Config,
    input: &Path,
) -> Result<crate::pipeline::Report> {
    // Progress: on a terminal a bar for the stage running (what it counts, how far),
    // otherwise (batch jobs, CI logs) a line per stage as it ends with its time and
    // count; nothing with --quiet.
    use std::io::IsTerminal;
    let spinner = progress(args.quiet, &format!("building {}", input.display()));
    let lines = !args.quiet && !std::io::stderr().is_terminal();
    let shown = input.display().to_string();
    let bar = std::sync::Arc::new(StageBar::new(spinner.clone(), lines.then(|| shown.clone())));
    let _guard = (!args.quiet).then(|| crate::progress::install(bar.clone()));
    let on_stage = |stage: &str, secs: f64| {
        let counted = bar.take();
        if lines {
            eprintln!("linemap: {shown}: {stage} {secs:.3} s{counted}");
        } else {
            spinner.set_message(format!("building {shown}: {stage} done ({secs:.2} s)"));
        }
    };
    // Temporary files of killed runs go first, whether this build then succeeds or not.
    let stale = crate::output::remove_stale(&args.out_dir, crate::output::STALE_AFTER);
    if stale > 0 && !args.quiet {
        eprintln!(
            "linemap: removed {stale} temporary files of earlier runs that were killed from {}",
            args.out_dir.display()
        );
    }
    let out = with_threads(cfg.threads, || {
        crate::pipeline::run_observed(input, cfg, &on_stage)
    })?;
    spinner.finish_and_clear();
    write_outputs(args, cfg, input, out)
}
