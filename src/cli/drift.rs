//! `linemap drift`: a registered log's poses replaced by drifting odometry.

use std::path::PathBuf;

use crate::error::{Error, Result};

use super::{BagArgs, log_scans};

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

pub(super) fn drift(args: DriftArgs) -> Result<()> {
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
