//! Argument groups shared by several commands: reading bags and time windows
//! ([`BagArgs`]), the part of a map a PNG shows ([`ViewArgs`]).

/// Reading bags (which topic, which poses, which frame: help heading "Bags") and any
/// input's time window (heading "Input").
#[derive(Debug, Default, clap::Args)]
pub struct BagArgs {
    /// Any input: only the scans from this time on: seconds from the recording's start,
    /// or @STAMP (absolute, seconds; `linemap info` prints the range).
    #[arg(
        long,
        value_name = "S|@STAMP",
        allow_hyphen_values = true,
        help_heading = "Input"
    )]
    pub start: Option<String>,
    /// Any input: only the scans up to this time, as --start.
    #[arg(
        long,
        value_name = "S|@STAMP",
        allow_hyphen_values = true,
        help_heading = "Input"
    )]
    pub end: Option<String>,
    /// The sensor_msgs/msg/LaserScan topic of a bag (default: the only one).
    #[arg(long, value_name = "TOPIC", help_heading = "Bags")]
    pub topic: Option<String>,
    /// Take the robot's pose from this Odometry, PoseStamped or PoseWithCovarianceStamped
    /// topic instead of /tf (the laser's offset still comes from /tf_static).
    #[arg(long, value_name = "TOPIC", help_heading = "Bags")]
    pub pose_topic: Option<String>,
    /// The frame the map is built in (default: map).
    #[arg(long, value_name = "FRAME", help_heading = "Bags")]
    pub fixed_frame: Option<String>,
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
    pub(super) fn apply(&self, cfg: &mut crate::render::RenderConfig) {
        if let Some(r) = self.region {
            cfg.region = Some(r);
        }
        if let Some(m) = self.metres_per_pixel {
            cfg.metres_per_pixel = m;
        }
    }
}
