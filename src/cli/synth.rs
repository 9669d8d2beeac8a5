//! `linemap synth`: a simulated CARMEN log and its truth walls.

use std::path::PathBuf;

use crate::error::{Error, Result};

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

/// The thickest walls `synth` builds, metres.
const MAX_WALL_THICKNESS_M: f64 = 0.5;

pub(super) fn synth(args: SynthArgs) -> Result<()> {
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
