//! `linemap convert`: a log (or a bag) written as a ROS 2 bag in MCAP.

use std::path::PathBuf;

use crate::config::Config;
use crate::error::{Error, Result};

use super::BagArgs;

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

pub(super) fn convert(args: ConvertArgs) -> Result<()> {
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
