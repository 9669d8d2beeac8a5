//! Command-line interface: clap arguments, turned into a [`Config`] and run. Nothing here
//! prints errors or picks exit codes; `main` does. One file per command (`build.rs`,
//! `compare.rs`, ...); `args.rs` holds the argument groups several commands share,
//! `batch.rs`, `outputs.rs` and `progress.rs` the parts of `build` that `plan`,
//! `run-task` and `stitch` reuse.

use std::path::Path;

use clap::{Parser, Subcommand};

use crate::config::Config;
use crate::error::{Error, Result};

/// `println!` that returns an error instead of panicking when stdout is closed (`linemap
/// config | head`); `main` exits quietly on a broken pipe.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*).map_err(|source| $crate::error::Error::Io {
            action: "writing",
            source,
            path: "<stdout>".into(),
        })?;
    }};
}

mod args;
mod batch;
mod build;
mod compare;
mod config;
mod convert;
mod drift;
mod eval;
pub mod info;
mod outputs;
mod plan;
mod progress;
mod render;
mod run_task;
mod scanbench;
mod scanlines;
mod stitch;
mod suggest;
mod synth;

pub use args::{BagArgs, ViewArgs};
pub use build::{
    BuildArgs, InputArgs, MethodArgs, OutputArgs, PerformanceArgs, RegisterArgs, build_config,
};
pub use compare::CompareArgs;
pub use convert::{BagCompression, ConvertArgs};
pub use drift::DriftArgs;
pub use eval::{EvalArgs, EvalOutput};
pub use outputs::OPTIONAL_OUTPUTS;
pub use render::RenderArgs;
pub use run_task::RunTaskArgs;
pub use scanbench::ScanBenchArgs;
pub use scanlines::ScanLinesArgs;
pub use stitch::StitchArgs;
pub use synth::SynthArgs;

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

/// Parses the command line, as [`clap::Parser::try_parse`] does, with a suggestion for a
/// mistyped long flag where clap has none (see `suggest.rs`).
pub fn parse() -> std::result::Result<Cli, clap::Error> {
    parse_from(std::env::args_os())
}

/// [`parse`] of the given command line (the program name first).
pub fn parse_from<I, T>(argv: I) -> std::result::Result<Cli, clap::Error>
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString>,
{
    use clap::CommandFactory as _;
    let argv: Vec<std::ffi::OsString> = argv.into_iter().map(Into::into).collect();
    let words: Vec<String> = argv
        .iter()
        .skip(1)
        .map(|a| a.to_string_lossy().into_owned())
        .collect();
    Cli::try_parse_from(&argv).map_err(|e| suggest::suggest_flag(e, &Cli::command(), &words))
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Build(args) => build::build(args),
        Command::Synth(args) => synth::synth(args),
        Command::Eval(args) => eval::eval(args),
        Command::Compare(args) => compare::compare(args),
        Command::Render(args) => render::render_map(args),
        Command::Convert(args) => convert::convert(args),
        Command::Scanlines(args) => scanlines::scanlines(args),
        Command::Drift(args) => drift::drift(args),
        Command::Scanbench(args) => scanbench::scanbench(args),
        Command::Plan(args) => plan::plan(args),
        Command::RunTask(args) => run_task::run_task(args),
        Command::Stitch(args) => stitch::stitch(args),
        Command::Info(args) => {
            let text = info::run(&args)?;
            say!("{}", text.trim_end());
            Ok(())
        }
        Command::Config => config::run(),
    }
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
