//! `linemap info INPUT`: what an input holds and what `build` would read from it, as
//! `ros2 bag info` tells for a bag: the format (and a rosbag2 folder's storage, files
//! and compression), the time range of the messages' log times, every topic with its
//! type, serialisation and message count, the frames of `/tf` and `/tf_static` (each
//! transform edge, static or not, and its topics), and the scan topic, fixed frame,
//! scan frame and pose source `build` would pick with the same flags, and why; when
//! `build` would refuse the input, its error instead. A CARMEN log or point file gives
//! its format, scan count and the scans' time range. With `--start`/`--end` the
//! recording's figures stay whole and a `window` tells what `build` would keep: the
//! scans in the window, their stamps and how many fall outside (the scans are read as
//! `build` reads them, so this costs a full load).

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::BagArgs;
use crate::error::{Error, Result};
use crate::io::ros2::messages::Collected;
use crate::io::{self, IoConfig, LoadStats, ros1, ros2, rosbag2};

/// Arguments of `linemap info`.
#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// The input: a bag (MCAP, SQLite3 `.db3`, ROS 1 `.bag`), a rosbag2 folder or its
    /// metadata.yaml, a CARMEN log or a point file.
    pub input: PathBuf,
    /// What `build` would read with these flags.
    #[command(flatten)]
    pub bag: BagArgs,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// One topic of a bag.
#[derive(Debug, Clone, Serialize)]
pub struct TopicInfo {
    /// The topic as the bag names it.
    pub name: String,
    /// Its message type as the bag writes it.
    #[serde(rename = "type")]
    pub type_name: String,
    /// Its serialisation (`cdr`, `ros1`).
    pub encoding: String,
    /// Messages.
    pub count: u64,
}

/// One edge of the transform tree.
#[derive(Debug, Clone, Serialize)]
pub struct EdgeInfo {
    /// Parent frame.
    pub parent: String,
    /// Child frame.
    pub child: String,
    /// From a static transform topic.
    #[serde(rename = "static")]
    pub is_static: bool,
    /// The topics it came on.
    pub topics: Vec<String>,
}

/// What `build` would read.
#[derive(Debug, Clone, Serialize)]
pub struct Pick {
    /// The scan topic (bags).
    pub scan_topic: Option<String>,
    /// Why that topic.
    pub why: Option<String>,
    /// The frame of the map.
    pub fixed_frame: Option<String>,
    /// The scans' frame.
    pub scan_frame: Option<String>,
    /// Where the poses come from.
    pub poses: String,
}

/// What `linemap info` reports.
#[derive(Debug, Clone, Serialize)]
pub struct Info {
    /// The input as given.
    pub input: String,
    /// Format (and a folder's storage, files and compression).
    pub format: String,
    /// The files read (a rosbag2 folder's, in order).
    pub files: Vec<String>,
    /// Earliest log time (scans' stamps for a log), seconds.
    pub start_s: Option<f64>,
    /// Latest log time, seconds.
    pub end_s: Option<f64>,
    /// `end_s - start_s`.
    pub duration_s: Option<f64>,
    /// Messages read (scans for a log).
    pub messages: u64,
    /// Topics, sorted by name.
    pub topics: Vec<TopicInfo>,
    /// Transform edges, sorted.
    pub transforms: Vec<EdgeInfo>,
    /// What `build` would read, or why it would refuse: `Err` holds the error text.
    pub build: std::result::Result<Pick, String>,
    /// With `--start`/`--end`: the scans `build` would keep.
    pub window: Option<WindowInfo>,
    /// Warnings of reading (a cut file, damaged chunks).
    pub warnings: Vec<String>,
}

/// The scans inside `--start`/`--end`, as `build` would read them.
#[derive(Debug, Clone, Serialize)]
pub struct WindowInfo {
    /// Scans kept.
    pub scans: u64,
    /// Scans outside the window.
    pub outside: u64,
    /// First kept scan stamp, seconds.
    pub start_s: Option<f64>,
    /// Last kept scan stamp, seconds.
    pub end_s: Option<f64>,
}

/// The scans `build` would keep from `path` under the window of `cfg`, or `None` when
/// `cfg` has no window. A window that keeps nothing is `build`'s error.
fn window_info(path: &Path, cfg: &IoConfig) -> Result<Option<WindowInfo>> {
    if cfg.start.is_none() && cfg.end.is_none() {
        return Ok(None);
    }
    let (_, stats) = io::load(path, cfg)?;
    Ok(Some(WindowInfo {
        scans: stats.scans,
        outside: stats
            .skipped_messages
            .get(io::window::OUTSIDE)
            .copied()
            .unwrap_or(0),
        start_s: stats.stamps_s.map(|r| r[0]),
        end_s: stats.stamps_s.map(|r| r[1]),
    }))
}

/// A bag's messages, the reader's stats, its files and its format in words.
type Bag = (Collected, LoadStats, Vec<PathBuf>, String);

/// The messages of a bag at `path` (any kind), or `None` when it is not a bag.
fn collect_bag(path: &Path, cfg: &IoConfig) -> Result<Option<Bag>> {
    if let Some(yaml) = rosbag2::bag_yaml(path) {
        let (c, stats, meta) = rosbag2::collect_folder(&yaml, path, cfg)?;
        let format = meta.describe();
        return Ok(Some((c, stats, meta.files, format)));
    }
    if !path.is_file() {
        return Ok(None);
    }
    let mut head = [0u8; 16];
    let got = std::fs::File::open(path)
        .and_then(|mut f| ros2::read_full(&mut f, &mut head))
        .map_err(|source| Error::Io {
            action: "reading input",
            source,
            path: path.to_path_buf(),
        })?;
    let head = &head[..got];
    let (c, stats) = if rosbag2::is_sqlite(head) {
        rosbag2::collect_db3_alone(path, cfg)?
    } else if ros1::is_ros1(head) {
        ros1::collect_alone(path, cfg)?
    } else if ros2::is_mcap(head) {
        ros2::collect_alone(path, cfg)?
    } else {
        return Ok(None);
    };
    let format = stats.format.clone();
    Ok(Some((c, stats, vec![path.to_path_buf()], format)))
}

/// What `path` holds and what `build` would read from it with `cfg`.
pub fn info(path: &Path, cfg: &IoConfig) -> Result<Info> {
    let Some((c, stats, files, format)) = collect_bag(path, cfg)? else {
        return log_info(path, cfg);
    };
    let range = c
        .log_range_ns
        .map(|(a, b)| (a as f64 * 1e-9, b as f64 * 1e-9));
    let topics = c
        .topics()
        .into_iter()
        .map(|(name, type_name, encoding, count)| TopicInfo {
            name,
            type_name,
            encoding,
            count,
        })
        .collect();
    let (build, transforms) = match ros2::plan(&c, path, cfg) {
        Ok(plan) => {
            let edges = plan
                .edges()
                .into_iter()
                .map(|(parent, child, is_static, topics)| EdgeInfo {
                    parent,
                    child,
                    is_static,
                    topics,
                })
                .collect();
            let pick = Pick {
                scan_topic: Some(plan.topic.clone()),
                why: Some(plan.topic_why.clone()),
                fixed_frame: Some(plan.fixed.clone()),
                scan_frame: Some(plan.sensor_frame.clone()),
                poses: plan.poses_text(cfg),
            };
            (Ok(pick), edges)
        }
        Err(e) => (Err(e.to_string()), Vec::new()),
    };
    let (build, window) = match (build, window_info(path, cfg)) {
        (Ok(pick), Ok(window)) => (Ok(pick), window),
        (Ok(_), Err(e)) => (Err(e.to_string()), None),
        (Err(e), _) => (Err(e), None),
    };
    Ok(Info {
        input: path.display().to_string(),
        format,
        files: files.iter().map(|f| f.display().to_string()).collect(),
        start_s: range.map(|r| r.0),
        end_s: range.map(|r| r.1),
        duration_s: range.map(|r| r.1 - r.0),
        messages: c.messages as u64,
        topics,
        transforms,
        build,
        window,
        warnings: stats.warnings,
    })
}

/// A CARMEN log or point file: loaded as `build` loads it.
fn log_info(path: &Path, cfg: &IoConfig) -> Result<Info> {
    let whole = IoConfig {
        start: None,
        end: None,
        ..cfg.clone()
    };
    let (input, stats) = io::load(path, &whole)?;
    let (messages, range, poses) = match &input {
        io::Input::Scans(scans) => {
            let lo = scans
                .iter()
                .map(|s| s.stamp_s)
                .fold(f64::INFINITY, f64::min);
            let hi = scans
                .iter()
                .map(|s| s.stamp_s)
                .fold(f64::NEG_INFINITY, f64::max);
            let range = (!scans.is_empty()).then_some((lo, hi));
            (
                scans.len() as u64,
                range,
                "the log's registered laser poses",
            )
        }
        io::Input::Points(map) => (
            map.points.len() as u64,
            None,
            "none: points in the world frame",
        ),
    };
    Ok(Info {
        input: path.display().to_string(),
        format: stats.format.clone(),
        files: vec![path.display().to_string()],
        start_s: range.map(|r| r.0),
        end_s: range.map(|r| r.1),
        duration_s: range.map(|r| r.1 - r.0),
        messages,
        topics: Vec::new(),
        transforms: Vec::new(),
        build: Ok(Pick {
            scan_topic: None,
            why: None,
            fixed_frame: None,
            scan_frame: None,
            poses: poses.into(),
        }),
        window: window_info(path, cfg)?,
        warnings: stats.warnings,
    })
}

impl std::fmt::Display for Info {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let opt =
            |v: Option<f64>, unit: &str| v.map_or("-".to_string(), |v| format!("{v:.9} {unit}"));
        writeln!(f, "Input:        {}", self.input)?;
        writeln!(f, "Format:       {}", self.format)?;
        writeln!(f, "Files:        {}", self.files.join(", "))?;
        writeln!(f, "Duration:     {}", opt(self.duration_s, "s"))?;
        writeln!(f, "Start:        {}", opt(self.start_s, "s"))?;
        writeln!(f, "End:          {}", opt(self.end_s, "s"))?;
        writeln!(f, "Messages:     {}", self.messages)?;
        let w = self.topics.iter().map(|t| t.name.len()).max().unwrap_or(0);
        let wt = self
            .topics
            .iter()
            .map(|t| t.type_name.len())
            .max()
            .unwrap_or(0);
        for (k, t) in self.topics.iter().enumerate() {
            let label = if k == 0 { "Topics:" } else { "" };
            writeln!(
                f,
                "{label:<14}{:<w$}  {:<wt$}  {:<4}  {} messages",
                t.name, t.type_name, t.encoding, t.count
            )?;
        }
        for (k, e) in self.transforms.iter().enumerate() {
            let label = if k == 0 { "Transforms:" } else { "" };
            let kind = if e.is_static { "static" } else { "over time" };
            writeln!(
                f,
                "{label:<14}{} -> {} ({kind}, {})",
                e.parent,
                e.child,
                e.topics.join(", ")
            )?;
        }
        match &self.build {
            Ok(p) => {
                if let (Some(t), Some(why)) = (&p.scan_topic, &p.why) {
                    writeln!(f, "Build reads:  {t} ({why})")?;
                }
                if let (Some(fixed), Some(frame)) = (&p.fixed_frame, &p.scan_frame) {
                    writeln!(f, "Frames:       map in '{fixed}', scans in '{frame}'")?;
                }
                writeln!(f, "Poses:        {}", p.poses)?;
            }
            Err(e) => writeln!(f, "Build:        would fail: {e}")?,
        }
        if let Some(w) = &self.window {
            writeln!(
                f,
                "Window:       {} scans, {} to {} ({} outside --start/--end)",
                w.scans,
                opt(w.start_s, "s"),
                opt(w.end_s, "s"),
                w.outside
            )?;
        }
        for w in &self.warnings {
            writeln!(f, "Warning:      {w}")?;
        }
        Ok(())
    }
}

/// Runs `linemap info`: prints text or JSON to stdout.
pub fn run(args: &InfoArgs) -> Result<String> {
    let mut cfg = IoConfig::default();
    args.bag.apply(&mut cfg);
    let info = info(&args.input, &cfg)?;
    if args.json {
        serde_json::to_string_pretty(&info).map_err(|e| Error::Config(e.to_string()))
    } else {
        Ok(info.to_string())
    }
}
