//! Command-line interface: clap arguments, turned into a [`Config`] and run. Nothing here
//! prints errors or picks exit codes; `main` does.

use std::path::{Path, PathBuf};

use clap::{Parser, Subcommand};

use crate::config::Config;
use crate::error::{Error, Result};
use crate::extract::Method;
use crate::output::{encode_png, json_bytes, write_json};

pub mod info;

/// `println!` that returns an error instead of panicking when stdout is closed (`linemap
/// config | head`); `main` exits quietly on a broken pipe.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*).map_err(|source| Error::Io {
            action: "writing",
            source,
            path: "<stdout>".into(),
        })?;
    }};
}

/// The bundled default input, relative to the repository root.
pub const DEFAULT_INPUT: &str = "data/office.log.gz";

/// linemap: global line maps from registered 2-D laser logs.
#[derive(Debug, Parser)]
#[command(name = "linemap", version, about, long_about = None)]
pub struct Cli {
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Build a line map from a log or point file.
    Build(BuildArgs),
    /// Write a simulated CARMEN log and its truth walls.
    Synth(SynthArgs),
    /// Print the full default configuration as JSON.
    Config,
    /// Score a map: its duplicated share; with --log the per-point error, with --truth
    /// coverage, precision and line matches against truth walls. Prints JSON.
    Eval(EvalArgs),
    /// Run the methods on datasets; write a Markdown report, index.html, and SVG and PNG figures and maps.
    Compare(CompareArgs),
    /// Draw a map (a `.lines.json`, plain or gzipped) over the static points of a log as PNG.
    Render(RenderArgs),
    /// Write a CARMEN log (or a bag) as a ROS 2 bag in MCAP: LaserScan on /scan, poses on
    /// /tf and /tf_static, with the ROS 2 schema texts.
    Convert(ConvertArgs),
    /// Every scan's lines in the laser frame from one per-scan extractor (Nguyen et al.
    /// 2005), as JSON.
    Scanlines(ScanLinesArgs),
    /// Replace a registered log's poses by drifting odometry (a test input for
    /// `build --register`); writes a ROS 2 bag (`.mcap`) or a CARMEN FLASER log.
    Drift(DriftArgs),
    /// Nguyen et al.'s Table I: every per-scan extractor, with and without clustering, on
    /// simulated scans with truth lines (or on a log's scans: speed and line counts).
    Scanbench(ScanBenchArgs),
    /// Plan a batch of logs for a job array: writes `OUT_DIR/plan.json` (the tasks, one
    /// per log, the inputs' SHA-256, the full config, the outputs asked for), taking the
    /// flags of `build`. See docs/cluster.md.
    Plan(BuildArgs),
    /// Run one task of a plan: `--task K`, else `SLURM_ARRAY_TASK_ID`, else
    /// `JOB_COMPLETION_INDEX`. Writes `tasks/<plan hash>-<K>/` beside the plan.
    RunTask(RunTaskArgs),
    /// Gather a plan's tasks into the output folder: the maps and `batch.json`, as
    /// `build` of the same inputs writes them (exit code 1 when an input failed).
    Stitch(StitchArgs),
    /// What an input holds (format, time range, topics, transforms) and what `build`
    /// would read from it.
    Info(info::InfoArgs),
}

/// Arguments of `linemap run-task`.
#[derive(Debug, clap::Args)]
pub struct RunTaskArgs {
    /// The plan (`plan.json` written by `linemap plan`).
    pub plan: PathBuf,
    /// The task to run, from 0 (default: `SLURM_ARRAY_TASK_ID`, else
    /// `JOB_COMPLETION_INDEX`).
    #[arg(long, value_name = "K")]
    pub task: Option<usize>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Arguments of `linemap stitch`.
#[derive(Debug, clap::Args)]
pub struct StitchArgs {
    /// The plan (`plan.json` written by `linemap plan`).
    pub plan: PathBuf,
    /// Folder for the maps and `batch.json` (default: the plan's folder).
    #[arg(long)]
    pub out_dir: Option<PathBuf>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Arguments of `linemap drift`.
#[derive(Debug, clap::Args)]
pub struct DriftArgs {
    /// The registered log.
    pub log: PathBuf,
    /// The drifted log to write: `.mcap` (any beam layout) or a CARMEN log (`.log`,
    /// `.log.gz`; FLASER, so 180/181/360/361 beams over 180 degrees only).
    #[arg(long, short)]
    pub output: PathBuf,
    /// Seed of the drift.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The drift model: `scale` (increments scaled by 1 + N(0, --scale-sigma), rotations
    /// biased by --rotation-bias) or `slip` (wheel-slip bursts and a heading bias that
    /// changes sign; the two options below do not apply).
    #[arg(long, value_enum, default_value_t = crate::register::DriftModel::Scale)]
    pub model: crate::register::DriftModel,
    /// Standard deviation of the increments' scale error.
    #[arg(long, default_value_t = 0.03)]
    pub scale_sigma: f64,
    /// Bias of the rotation increments.
    #[arg(long, default_value_t = 0.02)]
    pub rotation_bias: f64,
}

/// Arguments of `linemap scanlines`.
#[derive(Debug, clap::Args)]
pub struct ScanLinesArgs {
    /// The log (CARMEN or a ROS 2 bag).
    pub log: PathBuf,
    /// The extractor: split-merge, iepf, incremental, line-regression, ransac,
    /// ransac-ist, hough, hough-ist, em.
    #[arg(long, default_value = "split-merge")]
    pub extractor: String,
    /// Run on the whole scan instead of on each cluster (range-jump segment).
    #[arg(long)]
    pub no_cluster: bool,
    /// Seed of the randomised extractors (ransac, ransac-ist, em).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The JSON file to write.
    #[arg(long, short)]
    pub output: PathBuf,
    /// Reading a bag: topic, poses, frame.
    #[command(flatten)]
    pub bag: BagArgs,
}

/// Arguments of `linemap scanbench`.
#[derive(Debug, clap::Args)]
pub struct ScanBenchArgs {
    /// A log to time the extractors on (no truth: speed and line counts). Default: the
    /// simulator's office with truth lines per scan.
    pub log: Option<PathBuf>,
    /// Only these extractors (repeat the flag); default all.
    #[arg(long)]
    pub extractor: Vec<String>,
    /// Seeds 1..=N for the randomised extractors, averaged (Nguyen et al.: 10 runs).
    #[arg(long, default_value_t = 10)]
    pub seeds: u64,
    /// Take every N-th scan (default: 4 for the simulator, about 110 scans as Nguyen et
    /// al.'s 100; 1 for a log).
    #[arg(long)]
    pub every: Option<usize>,
    /// Simulator seed.
    #[arg(long, default_value_t = 1)]
    pub sim_seed: u64,
    /// Also write the table as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Reading bags (which topic, which poses, which frame) and any input's time window.
#[derive(Debug, Default, clap::Args)]
pub struct BagArgs {
    /// The sensor_msgs/msg/LaserScan topic of a bag (default: the only one).
    #[arg(long, value_name = "TOPIC")]
    pub topic: Option<String>,
    /// Take the robot's pose from this Odometry, PoseStamped or PoseWithCovarianceStamped
    /// topic instead of /tf (the laser's offset still comes from /tf_static).
    #[arg(long, value_name = "TOPIC")]
    pub pose_topic: Option<String>,
    /// The frame the map is built in (default: map).
    #[arg(long, value_name = "FRAME")]
    pub fixed_frame: Option<String>,
    /// Any input: only the scans from this time on: seconds from the recording's start,
    /// or @STAMP (absolute, seconds; `linemap info` prints the range).
    #[arg(long, value_name = "S|@STAMP", allow_hyphen_values = true)]
    pub start: Option<String>,
    /// Any input: only the scans up to this time, as --start.
    #[arg(long, value_name = "S|@STAMP", allow_hyphen_values = true)]
    pub end: Option<String>,
}

impl BagArgs {
    /// Puts the given flags into the loader's settings.
    pub fn apply(&self, io: &mut crate::io::IoConfig) {
        if let Some(t) = &self.topic {
            io.scan_topic = Some(t.clone());
        }
        if let Some(t) = &self.pose_topic {
            io.pose_topic = Some(t.clone());
        }
        if let Some(f) = &self.fixed_frame {
            io.fixed_frame = f.clone();
        }
        if let Some(t) = &self.start {
            io.start = Some(t.clone());
        }
        if let Some(t) = &self.end {
            io.end = Some(t.clone());
        }
    }
}

/// Chunk compression of a written bag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BagCompression {
    /// zstd (ROS 2's default).
    Zstd,
    /// lz4.
    Lz4,
    /// Uncompressed chunks.
    None,
}

/// Arguments of `linemap convert`.
#[derive(Debug, clap::Args)]
pub struct ConvertArgs {
    /// The log to convert (CARMEN, plain or gzipped, or a bag).
    pub input: PathBuf,
    /// The bag to write (`.mcap`).
    #[arg(long, short)]
    pub output: PathBuf,
    /// Chunk compression.
    #[arg(long, value_enum, default_value = "zstd")]
    pub compression: BagCompression,
    /// Reading a bag: topic, poses, frame.
    #[command(flatten)]
    pub bag: BagArgs,
    /// Skip broken input lines instead of failing.
    #[arg(long)]
    pub lenient: bool,
}

/// Parses `X0,Y0,X1,Y1` (metres) for `--region`.
fn parse_region(s: &str) -> std::result::Result<[f64; 4], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<std::result::Result<_, _>>()?;
    match v[..] {
        [x0, y0, x1, y1] if v.iter().all(|x| x.is_finite()) && x1 > x0 && y1 > y0 => {
            Ok([x0, y0, x1, y1])
        }
        _ => Err(format!(
            "expected X0,Y0,X1,Y1 in metres with X1 > X0 and Y1 > Y0, got {s:?}"
        )),
    }
}

/// The part of a map a PNG shows and its scale (`build --png`, `render`).
#[derive(Debug, Default, clap::Args)]
pub struct ViewArgs {
    /// Draw only this part of the map, world metres: `X0,Y0,X1,Y1`.
    #[arg(long, value_name = "X0,Y0,X1,Y1", allow_hyphen_values = true, value_parser = parse_region)]
    pub region: Option<[f64; 4]>,
    /// Scale of the PNG, metres per pixel (default 0.05).
    #[arg(long)]
    pub metres_per_pixel: Option<f64>,
}

impl ViewArgs {
    /// Sets the flags that were given on `cfg`.
    fn apply(&self, cfg: &mut crate::render::RenderConfig) {
        if let Some(r) = self.region {
            cfg.region = Some(r);
        }
        if let Some(m) = self.metres_per_pixel {
            cfg.metres_per_pixel = m;
        }
    }
}

/// Arguments of `linemap render`.
#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// The map to draw.
    pub map: PathBuf,
    /// The log (or point file) whose static points go under the map.
    #[arg(long)]
    pub log: PathBuf,
    /// The PNG to write.
    #[arg(long, short)]
    pub output: PathBuf,
    /// Which part and at what scale.
    #[command(flatten)]
    pub view: ViewArgs,
    /// A JSON or TOML config file (loading, filter, rendering).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Do not filter dynamic beams of the log.
    #[arg(long)]
    pub no_filter: bool,
}

/// Arguments of `linemap build` (and `linemap plan`).
#[derive(Debug, Default, clap::Args)]
pub struct BuildArgs {
    /// Inputs: CARMEN logs (plain or .gz), `x y` point files, or folders (every
    /// `.log`, `.log.gz`, `.clf`, `.carmen` and `.carmen.log.gz` file in them, sorted).
    /// Default: the bundled simulated office log, data/office.log.gz. With more than one
    /// input the build is a batch: each is built, a failure (a panic in linemap
    /// included) is reported and the batch goes on, `batch.json` in the output folder
    /// lists every input with its outcome and is rewritten as each input ends, and the
    /// exit code is 1 when any failed.
    pub inputs: Vec<PathBuf>,
    /// Line-extraction method (overrides the config file).
    #[arg(long, value_enum)]
    pub method: Option<Method>,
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
    /// The per-scan extractor inside the incremental method (Nguyen et al. 2005):
    /// split-merge, iepf, incremental, line-regression, ransac, ransac-ist, hough,
    /// hough-ist, em. Default: the built-in split-and-merge.
    #[arg(long, value_name = "NAME")]
    pub scan_extractor: Option<String>,
    /// Folder for the map, report and PNG.
    #[arg(long, default_value = "out")]
    pub out_dir: PathBuf,
    /// Also render a PNG of the map over its points.
    #[arg(long)]
    pub png: bool,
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
    /// A JSON or TOML config file; keys not given keep their defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Do not filter dynamic beams.
    #[arg(long)]
    pub no_filter: bool,
    /// Also write `<stem>.<method>.grid.png`: the filter's occupancy grid (needs the
    /// filter on).
    #[arg(long)]
    pub grid_png: bool,
    /// Also write `<stem>.<method>.filter.png`: removed points red over kept ones (needs
    /// the filter on).
    #[arg(long)]
    pub filter_png: bool,
    /// Skip broken input lines (counted in the report) instead of failing.
    #[arg(long)]
    pub lenient: bool,
    /// Build the map in square tiles of this side, metres, each filtered, extracted and
    /// merged alone, then stitched across the seams (`tiles.size_m`). Without it, logs
    /// of more than `tiles.auto_above_returns` returns (40 million) are built in tiles of
    /// `tiles.auto_size_m` (50 m).
    #[arg(long, value_name = "M")]
    pub tile_size: Option<f64>,
    /// Worker threads (0 = one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
    /// Reading ROS 2 bags: topic, poses, frame.
    #[command(flatten)]
    pub bag: BagArgs,
}

/// Arguments of `linemap synth`.
#[derive(Debug, clap::Args)]
pub struct SynthArgs {
    /// The world to simulate.
    #[arg(long, value_enum, default_value = "office")]
    pub world: crate::synth::World,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Registration blur of the logged poses: the standard deviations of the position
    /// error (metres, per axis) and of the heading error (degrees). The scans are cast
    /// from the true poses; the log records poses whose error wanders slowly along the
    /// path, as in SLAM-corrected logs. Real logs match about `0.02 0.3`.
    #[arg(long, num_args = 2, value_names = ["SIGMA_M", "SIGMA_DEG"])]
    pub pose_noise: Option<Vec<f64>>,
    /// Memory of the `--pose-noise` error, in scans: its correlation falls to 1/e over
    /// this many scans (0: over 5 m of travel). `50` keeps one error over about 12 m of
    /// the hall's path, so far walls come out of whole stretches beside the near views.
    #[arg(long, default_value_t = 0.0, value_name = "SCANS")]
    pub pose_noise_memory: f64,
    /// Max range of the simulated sensor, metres, at most 80 (0: 30 m).
    #[arg(long, default_value_t = 0.0, value_name = "M")]
    pub max_range: f64,
    /// Wall thickness, metres: the office's walls and free-standing wall pieces get two
    /// faces this far apart, at most 0.5 (0: walls without thickness).
    #[arg(long, default_value_t = 0.0)]
    pub wall_thickness: f64,
    /// Hall only: a glass pane between two pillars returns this share of the beams (0 to
    /// 1); the rest pass through it (0: no glass).
    #[arg(long, default_value_t = 0.0, value_name = "SHARE")]
    pub glass: f64,
    /// Hall only: a cart stands in the hall for this share of the scans, from the first,
    /// then it is gone (0 to 1; 0: no cart). Its returns are labelled dynamic.
    #[arg(long, default_value_t = 0.0, value_name = "SHARE")]
    pub parked: f64,
    /// File stem of the outputs. Default: the world's name.
    #[arg(long)]
    pub name: Option<String>,
    /// Folder for `<name>.log.gz`, `<name>.truth.json` and `<name>.labels.json`. The
    /// bundled logs in `data/` are regenerated only by naming it (`tools/make_data.sh`).
    #[arg(long, default_value = "out")]
    pub out_dir: PathBuf,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Arguments of `linemap eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// The map to score (a `.lines.json` written by `linemap build`).
    pub map: PathBuf,
    /// The truth: the simulator's `<world>.truth.json` or any map JSON whose segments
    /// have `start` and `end`. Without it, only the duplicated share (and, with `--log`,
    /// the per-point error) is reported.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// The log the map was built from: its static points decide which truth was
    /// observed, give the per-point error of Sack & Burgard (2004), and tell from where segments without a
    /// `seen_from` were seen (maps of older versions).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// A JSON or TOML config file (for loading and filtering the log, and `eval`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Do not filter dynamic beams of the log.
    #[arg(long)]
    pub no_filter: bool,
    /// Leave the per-wall and per-segment lists out of the JSON.
    #[arg(long)]
    pub brief: bool,
}

/// Arguments of `linemap compare`.
#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// Logs or point files, or folders searched (recursively) for `*.log`, `*.log.gz`,
    /// `*.clf`, `*.clf.gz`, `*.carmen`, `*.carmen.gz`.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Methods to run, comma-separated.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "incremental,offline,em"
    )]
    pub methods: Vec<Method>,
    /// Folder for the report (`README.md`, `compare.json`, `index.html`, SVG and PNG
    /// figures, SVG maps). The committed report
    /// in `maps/` is regenerated only by naming it.
    #[arg(long, default_value = "out/compare")]
    pub out_dir: PathBuf,
    /// A JSON or TOML config file for every run.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Skip the error-versus-segments sweep.
    #[arg(long)]
    pub no_sweep: bool,
    /// Skip the incremental method with each per-scan extractor of Nguyen et al.
    #[arg(long)]
    pub no_scan_extractors: bool,
    /// Override a method's sweep: `METHOD:CONFIG.PATH=V1,V2,...`, e.g.
    /// `em:extract.em.penalty_scale=0.5,1,2` (repeatable).
    #[arg(long)]
    pub sweep: Vec<String>,
    /// A folder of earlier maps (`<dataset>.<method>.lines.json`) whose duplicated share
    /// the report shows beside each run's, e.g. maps of an earlier version.
    #[arg(long)]
    pub baseline: Option<PathBuf>,
    /// Width of each map in the side-by-side PNGs, pixels (100 to 20000).
    #[arg(long, default_value_t = 640, value_parser = clap::value_parser!(u32).range(100..=20_000))]
    pub map_width_px: u32,
    /// Worker threads (0 = one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Build(args) => build(args),
        Command::Synth(args) => synth(args),
        Command::Eval(args) => eval(args),
        Command::Compare(args) => compare(args),
        Command::Render(args) => render_map(args),
        Command::Convert(args) => convert(args),
        Command::Scanlines(args) => scanlines(args),
        Command::Drift(args) => drift(args),
        Command::Scanbench(args) => scanbench(args),
        Command::Plan(args) => plan(args),
        Command::RunTask(args) => run_task(args),
        Command::Stitch(args) => stitch(args),
        Command::Info(args) => {
            let text = info::run(&args)?;
            say!("{}", text.trim_end());
            Ok(())
        }
        Command::Config => {
            let text = serde_json::to_string_pretty(&Config::default())
                .map_err(|e| Error::Config(e.to_string()))?;
            say!("{text}");
            Ok(())
        }
    }
}

/// Turns build flags and the optional config file into the effective config.
pub fn build_config(args: &BuildArgs) -> Result<Config> {
    let mut cfg = match &args.config {
        Some(p) => Config::from_file(p)?,
        None => Config::default(),
    };
    if let Some(m) = args.method {
        cfg.extract.method = m;
    }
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
    if let Some(e) = &args.scan_extractor {
        cfg.extract.incremental.scan_extractor = Some(e.clone());
    }
    if args.no_filter {
        cfg.grid.enabled = false;
    }
    if args.ros_map || args.grid_png {
        // Their pictures show the free space wherever a beam passed.
        cfg.grid.free_space = crate::grid::FreeSpace::Everywhere;
    }
    if args.lenient {
        cfg.io.lenient = true;
    }
    if let Some(m) = args.tile_size {
        cfg.tiles.size_m = Some(m);
    }
    if let Some(t) = args.threads {
        cfg.threads = t;
    }
    args.view.apply(&mut cfg.render);
    args.bag.apply(&mut cfg.io);
    cfg.validate()?;
    Ok(cfg)
}

fn extractor_named(name: &str) -> Result<Box<dyn crate::scan_lines::ScanExtractor>> {
    crate::scan_lines::by_name(name).ok_or_else(|| {
        Error::Config(format!(
            "unknown per-scan extractor '{name}' (known: {})",
            crate::scan_lines::names().join(", ")
        ))
    })
}

fn log_scans(path: &Path, bag: &BagArgs) -> Result<Vec<crate::scan::Scan>> {
    let mut cfg = Config::default();
    bag.apply(&mut cfg.io);
    cfg.validate()?;
    match crate::io::load(path, &cfg.io)?.0 {
        crate::io::Input::Scans(s) => Ok(s),
        crate::io::Input::Points(_) => Err(Error::Unsupported {
            reason: "a point file has no scans".into(),
            path: path.to_path_buf(),
        }),
    }
}

/// The suffixes of the files `build` writes only on request (`<stem>.<suffix>`).
pub const OPTIONAL_OUTPUTS: [&str; 10] = [
    "png",
    "svg",
    "dxf",
    "geojson",
    "mcap",
    "map.pgm",
    "map.yaml",
    "grid.png",
    "filter.png",
    "poses.tum",
];

fn drift(args: DriftArgs) -> Result<()> {
    for (name, v) in [
        ("--scale-sigma", args.scale_sigma),
        ("--rotation-bias", args.rotation_bias),
    ] {
        if !(v.is_finite() && v.abs() <= 1.0) {
            return Err(Error::Config(format!(
                "{name} must be within -1..=1, got {v}"
            )));
        }
    }
    let scans = log_scans(&args.log, &BagArgs::default())?;
    let drifted = match args.model {
        crate::register::DriftModel::Scale => {
            crate::register::drift(&scans, args.seed, args.scale_sigma, args.rotation_bias)
        }
        crate::register::DriftModel::Slip => crate::register::drift_slip(&scans, args.seed),
    };
    let is_mcap = args.output.extension().is_some_and(|e| e == "mcap");
    let bytes = if is_mcap {
        crate::io::ros2::write_bag(&drifted, &crate::io::ros2::BagOptions::default())?
    } else {
        let mut text = Vec::new();
        crate::io::carmen::write_flaser(&mut text, &drifted, 81.91).map_err(|source| {
            Error::Io {
                action: "writing log",
                source,
                path: args.output.clone(),
            }
        })?;
        if args.output.extension().is_some_and(|e| e == "gz") {
            use std::io::Write as _;
            let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
            gz.write_all(&text)
                .and_then(|_| gz.finish())
                .map_err(|source| Error::Io {
                    action: "compressing log",
                    source,
                    path: args.output.clone(),
                })?
        } else {
            text
        }
    };
    crate::output::write_atomic(&args.output, &bytes)?;
    let before: Vec<_> = scans.iter().map(|s| s.world_from_sensor).collect();
    let after: Vec<_> = drifted.iter().map(|s| s.world_from_sensor).collect();
    say!(
        "{}: {} scans with drifting odometry (seed {}), ATE against the original {:.3} m: {}",
        args.log.display(),
        scans.len(),
        args.seed,
        crate::register::ate_rmse(&after, &before),
        args.output.display()
    );
    Ok(())
}

fn scanlines(args: ScanLinesArgs) -> Result<()> {
    use crate::scan_lines::{Common, Rng, extract_scan, scan_points};
    let e = extractor_named(&args.extractor)?;
    let scans = log_scans(&args.log, &args.bag)?;
    let common = Common::default();
    let mut rng = Rng::new(args.seed);
    let lines: Vec<Vec<serde_json::Value>> = scans
        .iter()
        .map(|s| {
            extract_scan(
                e.as_ref(),
                &scan_points(s),
                !args.no_cluster,
                &common,
                &mut rng,
            )
            .iter()
            .map(|l| {
                serde_json::json!({
                    "r": l.line.r_m, "alpha": l.line.alpha_rad,
                    "start": [l.start.x, l.start.y], "end": [l.end.x, l.end.y],
                    "cov": l.cov, "support": l.support,
                })
            })
            .collect()
        })
        .collect();
    let n: usize = lines.iter().map(Vec::len).sum();
    write_json(
        &args.output,
        &serde_json::json!({
            "extractor": e.name(), "clustered": !args.no_cluster, "seed": args.seed,
            "frame": "laser", "units": "m", "scans": lines,
        }),
    )?;
    say!(
        "{}: {} scans, {n} lines ({}): {}",
        args.log.display(),
        scans.len(),
        e.name(),
        args.output.display()
    );
    Ok(())
}

fn scanbench(args: ScanBenchArgs) -> Result<()> {
    use crate::scan_lines::bench::{BenchScan, markdown, sim_scans, table};
    use crate::scan_lines::{Common, all, scan_points};
    let common = Common::default();
    let extractors = if args.extractor.is_empty() {
        all()
    } else {
        args.extractor
            .iter()
            .map(|n| extractor_named(n))
            .collect::<Result<Vec<_>>>()?
    };
    let (what, scans) = match &args.log {
        Some(p) => {
            let every = args.every.unwrap_or(1).max(1);
            let scans: Vec<BenchScan> = log_scans(p, &BagArgs::default())?
                .iter()
                .step_by(every)
                .map(|s| BenchScan {
                    points: scan_points(s),
                    truth: None,
                })
                .collect();
            (format!("{} ({})", p.display(), every_nth(every)), scans)
        }
        None => {
            let sim = crate::synth::simulate(crate::synth::World::Office, args.sim_seed);
            let every = args.every.unwrap_or(4).max(1);
            let scans = sim_scans(&sim, every, &common);
            (
                format!(
                    "simulated office, seed {}, {}",
                    args.sim_seed,
                    every_nth(every)
                ),
                scans,
            )
        }
    };
    let truth: usize = scans
        .iter()
        .filter_map(|s| s.truth.as_ref())
        .map(Vec::len)
        .sum();
    let points: usize = scans.iter().map(|s| s.points.len()).sum();
    let rows = table(&extractors, &scans, &common, args.seeds);
    let seeds = match args.seeds {
        1 => "with seed 1".to_string(),
        n => format!("averaged over seeds 1-{n}"),
    };
    say!(
        "{what}: {} scans, {points} returns, {truth} truth pieces; randomised extractors {seeds}\n",
        scans.len(),
    );
    say!("{}", markdown(&rows));
    if let Some(p) = &args.json {
        write_json(
            p,
            &serde_json::json!({"scans": scans.len(), "truth_lines": truth, "rows": rows}),
        )?;
    }
    Ok(())
}

/// "every scan", "every 2nd scan", "every 4th scan", ...
fn every_nth(n: usize) -> String {
    let suffix = match (n % 10, n % 100) {
        (_, 11..=13) => "th",
        (1, _) => "st",
        (2, _) => "nd",
        (3, _) => "rd",
        _ => "th",
    };
    match n {
        1 => "every scan".into(),
        n => format!("every {n}{suffix} scan"),
    }
}

fn convert(args: ConvertArgs) -> Result<()> {
    let mut cfg = Config::default();
    cfg.io.lenient = args.lenient;
    args.bag.apply(&mut cfg.io);
    cfg.validate()?;
    let (input, stats) = crate::io::load(&args.input, &cfg.io)?;
    for w in &stats.warnings {
        eprintln!("linemap: warning: {}: {w}", args.input.display());
    }
    let crate::io::Input::Scans(scans) = input else {
        return Err(Error::Unsupported {
            reason: "a point file has no scans to write as a bag".into(),
            path: args.input.clone(),
        });
    };
    let compression = match args.compression {
        BagCompression::Zstd => Some(mcap::Compression::Zstd),
        BagCompression::Lz4 => Some(mcap::Compression::Lz4),
        BagCompression::None => None,
    };
    let bytes = crate::io::ros2::write_bag(&scans, &crate::io::ros2::BagOptions { compression })?;
    crate::output::write_atomic(&args.output, &bytes)?;
    say!(
        "{}: {} scans written as a ROS 2 bag ({} bytes): {}",
        args.input.display(),
        scans.len(),
        bytes.len(),
        args.output.display()
    );
    Ok(())
}

pub use crate::config::MAX_THREADS;

fn with_threads<T: Send>(threads: usize, f: impl FnOnce() -> Result<T> + Send) -> Result<T> {
    if threads > MAX_THREADS {
        return Err(Error::Config(format!(
            "threads must be 0 (one per core) to {MAX_THREADS}, got {threads}"
        )));
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Config(format!("thread pool: {e}")))?;
    pool.install(f)
}

fn build(args: BuildArgs) -> Result<()> {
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
        return build_one(&args, &cfg, &input).map(|_| ());
    }
    let inputs = expand_inputs(&args.inputs)?;
    if let [one] = inputs.as_slice()
        && args.inputs.len() == 1
        && !args.inputs[0].is_dir()
    {
        return build_one(&args, &cfg, one).map(|_| ());
    }
    distinct_stems(&inputs, &args.out_dir)?;
    // A batch: keep going past failures and panics, say which failed, summarise.
    std::fs::create_dir_all(&args.out_dir).map_err(|source| Error::Io {
        action: "creating output folder",
        source,
        path: args.out_dir.clone(),
    })?;
    let summary = args.out_dir.join("batch.json");
    let entries = run_batch(&inputs, &summary, cfg.extract.method, |input| {
        build_one(&args, &cfg, input).map(|r| BatchEntry {
            input: input.to_path_buf(),
            ok: true,
            error: None,
            segments: Some(r.segments.count),
            error_mean_m: Some(r.error.mean_m),
            time_s: Some(r.timings_secs.total),
        })
    })?;
    let failed = entries.iter().filter(|e| !e.ok).count();
    if !args.quiet {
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

/// Builds each of `inputs` with `build_input`, in turn. An error or a panic is that
/// input's failure (reported on stderr as it happens) and the batch goes on. After each
/// input `summary` (`batch.json`) is rewritten, atomically, with every outcome so far:
/// a batch stopped at any point leaves a valid summary of what it did.
fn run_batch(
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
fn panicked(input: &Path, panic: &(dyn std::any::Any + Send)) -> Error {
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

use crate::cluster::BatchEntry;

/// Refuses a batch in which two inputs of one stem would write the same files into
/// `out_dir`, the second over the first.
fn distinct_stems(inputs: &[PathBuf], out_dir: &Path) -> Result<()> {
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

/// `linemap plan`: the batch `build` would run, as a plan of one task per log.
fn plan(args: BuildArgs) -> Result<()> {
    let cfg = build_config(&args)?;
    if args.inputs.is_empty() {
        return Err(Error::Config(
            "plan needs at least one INPUT (logs, or folders of logs)".into(),
        ));
    }
    let inputs = expand_inputs(&args.inputs)?;
    distinct_stems(&inputs, &args.out_dir)?;
    let outputs = crate::cluster::Outputs {
        png: args.png,
        svg: args.svg,
        svg_points: args.svg_points,
        geo_origin: args
            .geo_origin
            .map(|o| [o.lat_deg, o.lon_deg, o.heading_deg]),
        dxf: args.dxf,
        geojson: args.geojson,
        mcap: args.mcap,
        ros_map: args.ros_map,
        grid_png: args.grid_png,
        filter_png: args.filter_png,
    };
    // One log with a tile size (given, or automatic for a log that large): its tiles.
    let tiled = match inputs.as_slice() {
        [one] if cfg.register.method.is_none() => {
            let (input, stats) = crate::io::load(one, &cfg.io)?;
            match (input, cfg.tiles.size_for(stats.valid_points)) {
                (crate::io::Input::Scans(scans), Some(size)) => {
                    Some((crate::tiles::plan_tiles(&scans, size, &cfg)?, size))
                }
                _ => None,
            }
        }
        _ if cfg.tiles.size_m.is_some() => {
            return Err(Error::Config(
                "--tile-size plans the tiles of one log: give one INPUT (a batch of logs is \
                 planned one task per log, each built whole)"
                    .into(),
            ));
        }
        _ => None,
    };
    let plan = match tiled {
        Some((tiles, size)) => {
            crate::cluster::Plan::new_tiled(&inputs[0], cfg, outputs, size, &tiles)?
        }
        None => crate::cluster::Plan::new(&inputs, cfg, outputs)?,
    };
    let path = plan.write(&args.out_dir)?;
    if !args.quiet {
        say!(
            "plan {}: {} tasks (0 to {}); run `linemap run-task {} --task K` for each (or as \
             a job array), then `linemap stitch {}`",
            &plan.plan_hash[..crate::cluster::HASH_PREFIX_LEN],
            plan.tasks.len(),
            plan.tasks.len() - 1,
            path.display(),
            path.display()
        );
    }
    Ok(())
}

/// `linemap run-task`: one task of a plan, built as `build` builds it.
fn run_task(args: RunTaskArgs) -> Result<()> {
    let plan = crate::cluster::Plan::load(&args.plan)?;
    let k = crate::cluster::task_index(args.task, |v| std::env::var(v).ok())?;
    let build = |input: &Path, out_dir: &Path| {
        build_one(
            &outputs_args(plan.outputs, out_dir, args.quiet),
            &plan.config,
            input,
        )
    };
    let result = crate::cluster::run_task(&args.plan, &plan, k, &build)?;
    if let Some(e) = &result.error {
        // Recorded for stitch, like a failed input of a batch: the task itself succeeded.
        eprintln!("linemap: error: {e}");
    }
    if !args.quiet {
        say!(
            "task {k} of {}: {}; wrote {}",
            plan.tasks.len(),
            if result.ok { "built" } else { "failed" },
            plan.task_dir(&args.plan, k)
                .join(crate::cluster::TASK_RESULT)
                .display()
        );
    }
    Ok(())
}

/// `linemap stitch`: a plan's tasks gathered into the maps and `batch.json`.
fn stitch(args: StitchArgs) -> Result<()> {
    let plan = crate::cluster::Plan::load(&args.plan)?;
    let out_dir = args.out_dir.clone().unwrap_or_else(|| {
        args.plan
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."))
            .to_path_buf()
    });
    if plan.is_tiled() {
        return stitch_tiles(&args, &plan, &out_dir);
    }
    let done = crate::cluster::stitch(&args.plan, &plan, &out_dir, &OPTIONAL_OUTPUTS)?;
    let failed: Vec<&BatchEntry> = done.entries.iter().filter(|e| !e.ok).collect();
    for e in &failed {
        eprintln!("linemap: error: {}", e.error.as_deref().unwrap_or("failed"));
    }
    let total = done.entries.len();
    if !args.quiet {
        say!(
            "batch: {} of {total} inputs built, {} failed; wrote {} files into {}",
            total - failed.len(),
            failed.len(),
            done.written.len(),
            out_dir.display()
        );
    }
    if !failed.is_empty() {
        return Err(Error::Batch {
            failed: failed.len(),
            total,
            summary: done.summary,
        });
    }
    Ok(())
}

/// `linemap stitch` of a tiled plan: the tiles' results merged into one map, written
/// as `build --tile-size` writes it.
fn stitch_tiles(args: &StitchArgs, plan: &crate::cluster::Plan, out_dir: &Path) -> Result<()> {
    let (results, load, size_m) = crate::cluster::gather_tiles(&args.plan, plan)?;
    let input = plan.resolve(&load.path);
    let timings = crate::report::StageTimings {
        extract: results.iter().map(|r| r.time_s).sum(),
        ..Default::default()
    };
    let out = with_threads(plan.config.threads, || {
        crate::pipeline::finish_tiled(results, load, &plan.config, size_m, timings, &|_, _| {})
    })?;
    let b = outputs_args(plan.outputs, out_dir, args.quiet);
    write_outputs(&b, &plan.config, &input, out)?;
    Ok(())
}

/// The `build` arguments that write a plan's outputs into `out_dir`.
fn outputs_args(o: crate::cluster::Outputs, out_dir: &Path, quiet: bool) -> BuildArgs {
    BuildArgs {
        out_dir: out_dir.to_path_buf(),
        png: o.png,
        svg: o.svg,
        svg_points: o.svg_points,
        geo_origin: o.geo_origin.map(|[lat_deg, lon_deg, heading_deg]| {
            crate::export::geo::GeoOrigin {
                lat_deg,
                lon_deg,
                heading_deg,
            }
        }),
        dxf: o.dxf,
        geojson: o.geojson,
        mcap: o.mcap,
        ros_map: o.ros_map,
        grid_png: o.grid_png,
        filter_png: o.filter_png,
        quiet,
        ..BuildArgs::default()
    }
}

/// The inputs with folders replaced by the logs in them, sorted (not recursive).
fn expand_inputs(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let is_log = |p: &Path| {
        p.file_name()
            .is_some_and(|n| crate::compare::is_log_name(&n.to_string_lossy().to_lowercase()))
    };
    let mut out = Vec::new();
    for input in inputs {
        // A rosbag2 folder (with metadata.yaml) is one recording, not a batch.
        if !input.is_dir() || crate::io::rosbag2::bag_yaml(input).is_some() {
            out.push(input.clone());
            continue;
        }
        let read = std::fs::read_dir(input).map_err(|source| Error::Io {
            action: "listing input folder",
            source,
            path: input.clone(),
        })?;
        let mut logs: Vec<PathBuf> = read
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.is_file() && is_log(p))
            .collect();
        if logs.is_empty() {
            return Err(Error::EmptyInput {
                reason: "no .log, .log.gz, .clf or .carmen files in this folder".into(),
                path: input.clone(),
            });
        }
        logs.sort();
        out.extend(logs);
    }
    Ok(out)
}

/// Builds one input and writes its output set; returns its report.
fn build_one(args: &BuildArgs, cfg: &Config, input: &Path) -> Result<crate::pipeline::Report> {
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

/// Writes the output set of a built map (`out`, of `input`) into `args.out_dir` and
/// prints the summary line; returns the report.
fn write_outputs(
    args: &BuildArgs,
    cfg: &Config,
    input: &Path,
    mut out: crate::pipeline::Output,
) -> Result<crate::pipeline::Report> {
    for w in &out.report.input.warnings {
        eprintln!("linemap: warning: {}: {w}", input.display());
    }

    // The whole set is staged into a fresh folder, then one name is switched to it
    // (`crate::output::linked`): a reader never sees a partial set, even after a kill.
    let mut set = crate::output::LinkedSet::new(&args.out_dir)?;
    let stem = format!(
        "{}.{}",
        crate::pipeline::output_stem(input),
        cfg.extract.method
    );
    if args.png {
        let t = std::time::Instant::now();
        let img = out.render(&cfg.render).map_err(|e| e.in_file(input))?;
        set.stage(&format!("{stem}.png"), &encode_png(&img)?)?;
        out.report.timings_secs.render = t.elapsed().as_secs_f64();
        out.report.timings_secs.total += out.report.timings_secs.render;
    }
    let frame = out.report.input.frame.clone();
    if args.svg || args.svg_points {
        let points: &[crate::geom::Point2] = if args.svg_points {
            &out.map.points
        } else {
            &[]
        };
        let svg = crate::export::to_svg(&out.segments, points, &frame);
        set.stage(&format!("{stem}.svg"), svg.as_bytes())?;
    }
    if args.dxf {
        let dxf = crate::export::to_dxf(&out.segments, &frame);
        set.stage(&format!("{stem}.dxf"), dxf.as_bytes())?;
    }
    if args.geojson || args.geo_origin.is_some() {
        let g = crate::export::robotics::to_geojson(
            &out.segments,
            &frame,
            cfg.extract.method.name(),
            args.geo_origin.as_ref(),
        );
        set.stage(&format!("{stem}.geojson"), &json_bytes(&g)?)?;
    }
    if args.mcap {
        let r = &out.report;
        let metadata = [
            ("method", cfg.extract.method.name().to_string()),
            ("segments", out.segments.len().to_string()),
            ("error_mean_m", format!("{:.5}", r.error.mean_m)),
            ("input", input.display().to_string()),
        ];
        // At the last scan, to the microsecond and not past it (f64 seconds hold
        // today's stamps to about 0.2 microseconds).
        let stamp_ns = r
            .input
            .stamps_s
            .map_or(0, |[_, last]| ((last * 1e6).floor().max(0.0) as u64) * 1000);
        let bytes = crate::export::robotics::to_mcap(
            &out.segments,
            &out.map.points,
            &frame,
            stamp_ns,
            &metadata,
        )?;
        set.stage(&format!("{stem}.mcap"), &bytes)?;
    }
    if out.report.tiles.is_some() && (args.ros_map || args.grid_png || args.filter_png) {
        return Err(Error::Unsupported {
            reason: "--ros-map, --grid-png and --filter-png need the whole map's occupancy \
                     grid, and a map built in tiles has one grid per tile: build without \
                     --tile-size (and below tiles.auto_above_returns) for them"
                .into(),
            path: input.to_path_buf(),
        });
    }
    if args.ros_map {
        let Some(grid) = out.grid.as_ref() else {
            return Err(Error::Unsupported {
                reason: "--ros-map needs the filter's occupancy grid: a log with scans, \
                         without --no-filter"
                    .into(),
                path: input.to_path_buf(),
            });
        };
        let pgm_name = format!("{stem}.map.pgm");
        let (yaml, pgm) = crate::export::robotics::to_ros_map(grid, &pgm_name, &frame);
        set.stage(&pgm_name, &pgm)?;
        set.stage(&format!("{stem}.map.yaml"), yaml.as_bytes())?;
    }
    if let Some(grid) = out
        .grid
        .as_ref()
        .filter(|_| args.grid_png || args.filter_png)
    {
        if args.grid_png {
            let png = encode_png(&crate::render::grid::grid_png(grid, &cfg.render))?;
            set.stage(&format!("{stem}.grid.png"), &png)?;
        }
        if let (true, Some(removed)) = (args.filter_png, out.removed.as_ref()) {
            let png = encode_png(&crate::render::grid::filter_png(
                &out.map,
                removed,
                grid,
                &cfg.render,
            ))?;
            set.stage(&format!("{stem}.filter.png"), &png)?;
        }
    }
    if let Some(poses) = &out.registered {
        set.stage(
            &format!("{stem}.poses.tum"),
            crate::register::to_tum(poses).as_bytes(),
        )?;
    }
    set.stage(&format!("{stem}.report.json"), &json_bytes(&out.report)?)?;
    set.stage(&format!("{stem}.lines.json"), &json_bytes(&out.line_map())?)?;
    // The optional files an earlier build of this stem may have left: they go, so no
    // old picture or export stays beside the new map.
    for suffix in OPTIONAL_OUTPUTS {
        set.supersede(&format!("{stem}.{suffix}"));
    }
    let stale = set.stale_removed();
    let written = set.commit()?;
    if !args.quiet {
        // One summary line.
        let r = &out.report;
        let dynamic = match (&r.filter, &r.tiles) {
            (Some(f), _) => format!(" ({:.2} % of returns dynamic)", f.dynamic_fraction * 100.0),
            (None, Some(t)) if cfg.grid.enabled => format!(
                " ({:.2} % of returns dynamic; {} tiles of {} m)",
                t.dynamic_fraction * 100.0,
                t.tiles,
                t.size_m
            ),
            _ => String::new(),
        };
        let stale = if stale > 0 {
            format!("; removed {stale} stale temporary files of earlier runs")
        } else {
            String::new()
        };
        say!(
            "{}: {} points{dynamic}, {} segments ({:.1} m), {}, {:.3} s; wrote {} files {}{stale}",
            input.display(),
            r.points,
            r.segments.count,
            // An empty sum of floats is -0.0.
            r.segments.total_length_m + 0.0,
            error_summary(&r.error),
            r.timings_secs.total,
            written.len(),
            args.out_dir.join(format!("{stem}.*")).display(),
        );
    }
    Ok(out.report)
}

/// The per-point error for the summary line: mean and p95 of the points within
/// `max_distance_m` of a segment, and what share they are when not all.
fn error_summary(e: &crate::report::ErrorStats) -> String {
    if e.points_within == 0 {
        return format!("no point within {} m of a segment", e.max_distance_m);
    }
    let share = if e.points_within < e.points {
        format!(
            " of the {} of points within {} m",
            crate::report::percent(e.fraction_within),
            e.max_distance_m
        )
    } else {
        String::new()
    };
    format!(
        "error {:.2} cm mean / {:.2} cm p95{share}",
        e.mean_m * 100.0,
        e.p95_m * 100.0
    )
}

/// What `linemap eval` prints.
#[derive(Debug, serde::Serialize)]
pub struct EvalOutput {
    /// The map scored.
    pub map: PathBuf,
    /// The truth file, when given.
    pub truth: Option<PathBuf>,
    /// The log, when given.
    pub log: Option<PathBuf>,
    /// Static points of the log used for observed-ness and the per-point error.
    pub points: Option<u64>,
    /// The duplicated share of the map (no truth needed).
    pub duplicates: crate::eval::DuplicateStats,
    /// The truth-based figures (coverage, precision, phantom length, segments per
    /// wall, Nguyen et al.'s TruePos/FalsePos), when the truth is given.
    #[serde(flatten)]
    pub truth_eval: Option<crate::eval::TruthEval>,
    /// Sack & Burgard's per-point error against the log's static points, when the log is given.
    pub error: Option<crate::report::ErrorStats>,
}

fn eval(args: EvalArgs) -> Result<()> {
    let mut cfg = match &args.config {
        Some(p) => Config::from_file(p)?,
        None => Config::default(),
    };
    if args.no_filter {
        cfg.grid.enabled = false;
    }
    cfg.validate()?;
    let (_, mut segments) = crate::eval::read_line_map(&args.map, cfg.io.max_input_bytes)?;
    let truth = match &args.truth {
        Some(t) => Some(crate::eval::read_line_map(t, cfg.io.max_input_bytes)?.1),
        None => None,
    };
    let static_map = match &args.log {
        Some(log) => {
            let (input, _) = crate::io::load(log, &cfg.io)?;
            Some(crate::pipeline::static_points(input, &cfg.grid)?.0)
        }
        None => None,
    };
    if let Some(map) = &static_map {
        crate::merge::observe(&mut segments, map, &cfg.merge);
    }
    let points = static_map.as_ref().map(|m| m.points.as_slice());
    let mut truth_eval = truth
        .as_deref()
        .map(|t| crate::eval::evaluate_truth(&segments, t, points, &cfg.eval));
    if let (true, Some(te)) = (args.brief, truth_eval.as_mut()) {
        te.walls.clear();
        te.segment_max_distance_m.clear();
        te.lines.pairs.clear();
    }
    let error = points.map(|p| crate::report::evaluate(p, &segments, &cfg.report));
    let out = EvalOutput {
        map: args.map,
        truth: args.truth,
        log: args.log,
        points: points.map(|p| p.len() as u64),
        duplicates: crate::eval::duplicates(&segments, &cfg.eval),
        truth_eval,
        error,
    };
    let text = serde_json::to_string_pretty(&out).map_err(|e| Error::Config(e.to_string()))?;
    say!("{text}");
    Ok(())
}

fn compare(args: CompareArgs) -> Result<()> {
    let mut cfg = match &args.config {
        Some(p) => Config::from_file(p)?,
        None => Config::default(),
    };
    if let Some(t) = args.threads {
        cfg.threads = t;
    }
    cfg.validate()?;
    let mut sweeps = crate::compare::default_sweeps();
    for spec in &args.sweep {
        let s = crate::compare::Sweep::parse(spec)?;
        sweeps.retain(|x| x.method != s.method);
        sweeps.push(s);
    }
    if args.no_sweep {
        sweeps.clear();
    }
    // A mistyped baseline would leave its column empty without a word.
    if let Some(dir) = &args.baseline
        && !dir.is_dir()
    {
        return Err(Error::Unsupported {
            reason: "--baseline must be a folder of earlier maps".into(),
            path: dir.clone(),
        });
    }
    let opts = crate::compare::CompareOptions {
        inputs: args.inputs,
        methods: args.methods,
        out_dir: args.out_dir,
        config: cfg.clone(),
        sweeps,
        map_width_px: args.map_width_px,
        quiet: args.quiet,
        command: std::iter::once("linemap".to_string())
            .chain(std::env::args().skip(1))
            .collect::<Vec<_>>()
            .join(" "),
        baseline: args.baseline,
        scan_extractors: if args.no_scan_extractors {
            Vec::new()
        } else {
            crate::scan_lines::names()
                .iter()
                .map(|s| s.to_string())
                .collect()
        },
    };
    let outcome = with_threads(cfg.threads, || crate::compare::run_compare(&opts))?;
    let datasets = &outcome.comparison.datasets;
    // Failures go to stderr whatever -q says: the exit code alone does not say which.
    for d in datasets {
        for f in d.failures() {
            eprintln!("compare: failed: {f}");
        }
    }
    if !args.quiet {
        for p in &outcome.written {
            say!("wrote {}", p.display());
        }
    }
    let failed = outcome.failed_datasets();
    if failed > 0 {
        return Err(Error::Batch {
            failed,
            total: datasets.len(),
            summary: outcome.written[0].clone(),
        });
    }
    Ok(())
}

fn render_map(args: RenderArgs) -> Result<()> {
    let mut cfg = match &args.config {
        Some(p) => Config::from_file(p)?,
        None => Config::default(),
    };
    if args.no_filter {
        cfg.grid.enabled = false;
    }
    args.view.apply(&mut cfg.render);
    cfg.validate()?;
    let (json, segments) = crate::eval::read_line_map(&args.map, cfg.io.max_input_bytes)?;
    let (input, _) = crate::io::load(&args.log, &cfg.io)?;
    let (map, _) =
        crate::pipeline::static_points(input, &cfg.grid).map_err(|e| e.in_file(&args.log))?;
    let legend = crate::render::Legend::measured(
        json.method.as_deref(),
        &segments,
        &map.points,
        &cfg.report,
    );
    let img = crate::render::render_with_legend(&map, &segments, &cfg.render, &legend)
        .map_err(|e| e.in_file(&args.map))?;
    crate::output::write_atomic(&args.output, &encode_png(&img)?)?;
    say!("wrote {}", args.output.display());
    Ok(())
}

/// The thickest walls `synth` builds, metres.
const MAX_WALL_THICKNESS_M: f64 = 0.5;

fn synth(args: SynthArgs) -> Result<()> {
    let (pose_noise_m, pose_noise_deg) = match args.pose_noise.as_deref() {
        Some(&[m, deg]) => (m, deg),
        _ => (0.0, 0.0),
    };
    for (name, v) in [
        ("--pose-noise SIGMA_M", pose_noise_m),
        ("--pose-noise SIGMA_DEG", pose_noise_deg),
        ("--wall-thickness", args.wall_thickness),
        ("--pose-noise-memory", args.pose_noise_memory),
        ("--max-range", args.max_range),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(Error::Config(format!(
                "{name} must be a finite number >= 0, got {v}"
            )));
        }
    }
    // Half of it stays clear of the furniture (at least 0.3 m from the walls) and of the
    // robot's path; thicker walls would overlap them and close the doors.
    if args.wall_thickness > MAX_WALL_THICKNESS_M {
        return Err(Error::Config(format!(
            "--wall-thickness must be at most {MAX_WALL_THICKNESS_M} m (thicker walls would \
             overlap the office's furniture and the robot's path), got {}",
            args.wall_thickness
        )));
    }
    // Below the log's no-return sentinel (81.91 m), so a return is never read as none.
    if args.max_range > 80.0 {
        return Err(Error::Config(format!(
            "--max-range must be at most 80 m, got {}",
            args.max_range
        )));
    }
    for (name, v) in [("--glass", args.glass), ("--parked", args.parked)] {
        if !(0.0..=1.0).contains(&v) {
            return Err(Error::Config(format!(
                "{name} must be a share from 0 to 1, got {v}"
            )));
        }
    }
    let opts = crate::synth::SimOptions {
        pose_noise_m,
        pose_noise_deg,
        wall_thickness_m: args.wall_thickness,
        glass_return_share: args.glass,
        parked_share: args.parked,
        pose_noise_memory_scans: args.pose_noise_memory,
        max_range_m: args.max_range,
    };
    let name = args
        .name
        .clone()
        .unwrap_or_else(|| args.world.name().to_string());
    let sim = crate::synth::simulate_with(args.world, args.seed, &opts);
    crate::synth::write_sim_as(&sim, &name, &args.out_dir)?;
    if !args.quiet {
        let s = sim.stats();
        say!(
            "{} (seed {}): {} scans, {} returns, {} no-returns, {} dynamic, {} truth walls ({:.1} m), \
             path {:.1} m in {:.1} s",
            args.world,
            args.seed,
            s.scans,
            s.returns,
            s.no_returns,
            s.dynamic_returns,
            s.truth_walls,
            s.truth_length_m,
            s.path_length_m,
            s.duration_s
        );
        for ext in ["log.gz", "truth.json", "labels.json"] {
            say!(
                "wrote {}",
                args.out_dir.join(format!("{name}.{ext}")).display()
            );
        }
    }
    Ok(())
}

/// The build's progress sink: draws the running count on the terminal bar and keeps
/// the stage's counts for its line. Off a terminal (`lines`) a long count also prints
/// a line every [`PROGRESS_LINE_EVERY`], so a two-minute registration is not silent.
struct StageBar {
    bar: indicatif::ProgressBar,
    /// The counts of the running stage (a stage may count several things: registration
    /// counts scans, then loop closures), each with its total when known.
    counted: std::sync::Mutex<Vec<(&'static str, Option<u64>, u64)>>,
    /// Print progress lines (stderr is not a terminal), naming this input.
    lines: Option<String>,
    /// When the last progress line was printed (or the count started).
    last_line: std::sync::Mutex<std::time::Instant>,
}

/// How often a running count prints a line off a terminal.
const PROGRESS_LINE_EVERY: std::time::Duration = std::time::Duration::from_secs(10);

impl StageBar {
    fn new(bar: indicatif::ProgressBar, lines: Option<String>) -> StageBar {
        StageBar {
            bar,
            counted: std::sync::Mutex::new(Vec::new()),
            lines,
            last_line: std::sync::Mutex::new(std::time::Instant::now()),
        }
    }

    /// The counts of the stage that just ended, as " (n what, m other)", cleared for
    /// the next stage; empty when it counted nothing.
    fn take(&self) -> String {
        let counts = self
            .counted
            .lock()
            .map(|mut c| std::mem::take(&mut *c))
            .unwrap_or_default();
        if counts.is_empty() {
            return String::new();
        }
        let parts: Vec<String> = counts.iter().map(|(w, _, n)| format!("{n} {w}")).collect();
        format!(" ({})", parts.join(", "))
    }
}

impl crate::progress::Sink for StageBar {
    fn start(&self, what: &'static str, total: Option<u64>) {
        if let Ok(mut c) = self.counted.lock() {
            c.push((what, total, 0));
        }
        if let Ok(mut t) = self.last_line.lock() {
            *t = std::time::Instant::now();
        }
        self.bar.set_position(0);
        match total {
            Some(n) => {
                self.bar.set_length(n);
                self.bar.set_style(
                    indicatif::ProgressStyle::with_template(
                        "{spinner} {msg} [{bar:30}] {human_pos}/{human_len} {elapsed}",
                    )
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                    .progress_chars("=> "),
                );
            }
            None => {
                self.bar.unset_length();
                self.bar.set_style(
                    indicatif::ProgressStyle::with_template(
                        "{spinner} {msg} {human_pos} {elapsed}",
                    )
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
                );
            }
        }
        self.bar.set_message(what);
    }

    fn advance(&self, n: u64) {
        let Ok(mut c) = self.counted.lock() else {
            return;
        };
        let Some((what, total, k)) = c.last_mut() else {
            return;
        };
        *k += n;
        self.bar.inc(n);
        let Some(shown) = &self.lines else { return };
        if let Ok(mut t) = self.last_line.lock()
            && t.elapsed() >= PROGRESS_LINE_EVERY
        {
            *t = std::time::Instant::now();
            match total {
                Some(total) => eprintln!("linemap: {shown}: {k}/{total} {what}"),
                None => eprintln!("linemap: {shown}: {k} {what}"),
            }
        }
    }
}

/// A spinner on stderr, hidden when quiet or when stderr is not a terminal.
fn progress(quiet: bool, msg: &str) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new_spinner();
    pb.set_message(msg.to_string());
    pb.enable_steady_tick(std::time::Duration::from_millis(120));
    pb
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
