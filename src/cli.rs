//! Command-line interface: clap arguments, turned into a [`Config`] and run. Nothing here
//! prints errors or picks exit codes; `main` does.

use std::path::{Path, PathBuf};

use clap::{Parser, Subcommand};

use crate::config::Config;
use crate::error::{Error, Result};
use crate::extract::Method;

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
}

/// Arguments of `linemap build`.
#[derive(Debug, clap::Args)]
pub struct BuildArgs {
    /// Input: a CARMEN log (plain or .gz) or an `x y` point file. Default: the bundled
    /// simulated office log, data/office.log.gz.
    pub input: Option<PathBuf>,
    /// Line-extraction method (overrides the config file).
    #[arg(long, value_enum)]
    pub method: Option<Method>,
    /// Folder for the map, report and PNG.
    #[arg(long, default_value = "out")]
    pub out_dir: PathBuf,
    /// Also render a PNG of the map over its points.
    #[arg(long)]
    pub png: bool,
    /// A JSON or TOML config file; keys not given keep their defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Do not filter dynamic beams.
    #[arg(long)]
    pub no_filter: bool,
    /// Skip broken input lines (counted in the report) instead of failing.
    #[arg(long)]
    pub lenient: bool,
    /// Worker threads (0 = one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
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
    /// Folder for `<world>.log.gz`, `<world>.truth.json` and `<world>.labels.json`.
    #[arg(long, default_value = "data")]
    pub out_dir: PathBuf,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Build(args) => build(args),
        Command::Synth(args) => synth(args),
        Command::Config => {
            let text = serde_json::to_string_pretty(&Config::default())
                .map_err(|e| Error::Config(e.to_string()))?;
            println!("{text}");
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
    if args.no_filter {
        cfg.grid.enabled = false;
    }
    if args.lenient {
        cfg.io.lenient = true;
    }
    if let Some(t) = args.threads {
        cfg.threads = t;
    }
    Ok(cfg)
}

fn with_threads<T: Send>(threads: usize, f: impl FnOnce() -> Result<T> + Send) -> Result<T> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Config(format!("thread pool: {e}")))?;
    pool.install(f)
}

fn build(args: BuildArgs) -> Result<()> {
    let cfg = build_config(&args)?;
    let input = args
        .input
        .clone()
        .unwrap_or_else(|| PathBuf::from(DEFAULT_INPUT));
    let spinner = progress(args.quiet, &format!("building {}", input.display()));
    let mut out = with_threads(cfg.threads, || crate::pipeline::run(&input, &cfg))?;
    spinner.finish_and_clear();

    std::fs::create_dir_all(&args.out_dir).map_err(|source| Error::Io {
        action: "creating output folder",
        source,
        path: args.out_dir.clone(),
    })?;
    let stem = format!(
        "{}.{}",
        crate::pipeline::output_stem(&input),
        cfg.extract.method
    );
    let png_path = args.out_dir.join(format!("{stem}.png"));
    if args.png {
        let t = std::time::Instant::now();
        let img = crate::render::render(&out.map, &out.segments, &cfg.render)?;
        let bytes = encode_png(&img)?;
        crate::pipeline::write_atomic(&png_path, &bytes)?;
        out.report.timings_secs.render = t.elapsed().as_secs_f64();
        out.report.timings_secs.total += out.report.timings_secs.render;
    }
    let map_path = args.out_dir.join(format!("{stem}.lines.json"));
    let report_path = args.out_dir.join(format!("{stem}.report.json"));
    write_json(&map_path, &out.line_map())?;
    write_json(&report_path, &out.report)?;
    if !args.quiet {
        let r = &out.report;
        println!(
            "{}: {} points, {} segments ({:.1} m), error {:.2} cm mean / {:.2} cm p95, {:.3} s",
            input.display(),
            r.points,
            r.segments.count,
            r.segments.total_length_m,
            r.error.mean_m * 100.0,
            r.error.p95_m * 100.0,
            r.timings_secs.total
        );
        println!("wrote {}", map_path.display());
        println!("wrote {}", report_path.display());
        if args.png {
            println!("wrote {}", png_path.display());
        }
    }
    Ok(())
}

fn synth(args: SynthArgs) -> Result<()> {
    let sim = crate::synth::simulate(args.world, args.seed);
    crate::synth::write_sim(&sim, &args.out_dir)?;
    if !args.quiet {
        let s = sim.stats();
        println!(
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
            println!(
                "wrote {}",
                args.out_dir.join(format!("{}.{ext}", args.world)).display()
            );
        }
    }
    Ok(())
}

/// Serialises `value` as pretty JSON and writes it atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let mut bytes =
        serde_json::to_vec_pretty(value).map_err(|e| Error::Config(format!("json: {e}")))?;
    bytes.push(b'\n');
    crate::pipeline::write_atomic(path, &bytes)
}

/// Encodes an image as PNG bytes.
pub fn encode_png(img: &image::RgbImage) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| Error::Image(e.to_string()))?;
    Ok(bytes)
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
