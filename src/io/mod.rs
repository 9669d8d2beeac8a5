//! Input: CARMEN logs (plain or gzipped) and plain point files.
//!
//! [`load`] opens the file, gunzips it as it reads when it starts with the gzip magic
//! bytes `1f 8b` (whatever its name), then picks the format from the content. Text is
//! read as a stream of line batches ([`stream`]): [`IoConfig::max_input_bytes`] bounds
//! one line, not the file (a 1 GB log loads with the defaults). A bag in a file is read
//! record by record: `max_input_bytes` bounds one record (a chunk), not the file. A
//! gzipped bag, or one from a pipe or device, is read whole, at most `max_input_bytes`
//! of it, of the file and after decompression. Then:
//!
//! 0. a **ROS 2 bag** (MCAP) when it starts with the MCAP magic; read by
//!    [`ros2::read_file`] (a file) or [`ros2::read`] (bytes in memory);
//! 1. a **CARMEN log** when one of the first [`DETECT_LINES`] data lines (not blank, not a
//!    `#` comment) starts with a CARMEN message keyword ([`carmen::KEYWORDS`]: `FLASER`,
//!    `ROBOTLASER1`, `ODOM`, `PARAM`, `NEFF`, `SYNC`, `RLASER`, ...); read by
//!    [`carmen::read`];
//! 2. else a **point file** when the first data line is two numbers; read by
//!    [`points::read`];
//! 3. else [`Error::Unsupported`].
//!
//! Lines are split on `\n` and fields on ASCII whitespace, so CRLF line ends and tabs are
//! accepted. Both readers parse fixed-size chunks of lines in parallel (rayon) and join
//! the chunks in file order, so results and the reported first error do not depend on the
//! thread count.
//!
//! Errors name the file, the 1-based line and the field ([`Error::Parse`]); with
//! [`IoConfig::lenient`] broken lines are skipped and counted in
//! [`LoadStats::skipped_broken_lines`] instead. An empty file, or one with no valid point,
//! is [`Error::EmptyInput`]. Memory stays proportional to the (decompressed) input: no
//! allocation is sized by a count the file declares before that count is checked against
//! [`IoConfig::max_beams_per_scan`].

pub mod carmen;
pub mod inputs;
pub mod points;
pub mod ros1;
pub mod ros2;
pub mod rosbag2;
pub mod stream;
pub mod window;

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::point_map::PointMap;
use crate::scan::Scan;

/// Data lines looked at when detecting the format.
pub const DETECT_LINES: usize = 16;

/// Broken lines kept as examples in [`LoadStats::broken_line_examples`].
pub const BROKEN_LINE_EXAMPLES: usize = 5;

/// Parameters of loading.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IoConfig {
    /// Skip broken lines (counting them in the report) instead of failing. Default false.
    pub lenient: bool,
    /// Readings within this distance below the file's largest reading are no-returns when
    /// that largest reading is a detected sentinel (see `sentinel_min_count`), metres.
    /// Default 1.0 (the datasets' SOURCE.md: readings "at or near the file's largest
    /// value").
    pub sentinel_margin_m: f64,
    /// The file's largest reading `M` is a no-return sentinel when at least this many
    /// readings equal one value within `sentinel_margin_m` below `M` exactly (a sensor
    /// writes its no-return code over and over; real returns near the top are all
    /// different). The value need not be `M` itself: acapulco's code is 51.14-51.16 m
    /// with single stray readings up to 51.25 m. The value must also hold at least
    /// `sentinel_min_share` of the readings in that window. Only scans without a max
    /// range of their own (FLASER) take part in the search and are subject to the
    /// sentinel; ROBOTLASER1 scans use their declared max range. Default 10.
    pub sentinel_min_count: u64,
    /// Share of the readings within `sentinel_margin_m` below the file's largest reading
    /// that the repeated value must hold to be a sentinel, 0..1. Default 0.25: the real
    /// codes hold 47 % (orebro, 32.763 m next to 32.767 m) to 100 % of that window, while
    /// millimetre-quantised real returns at the top of a log without no-returns spread
    /// over hundreds of values (linemap's simulated circle log: 36 of 6,026, 0.6 %).
    pub sentinel_min_share: f64,
    /// Readings at or above this range are no-returns, metres, in addition to the file's
    /// own max range (ROBOTLASER1) and the sentinel; `None` = only those. Default none.
    pub max_range_m: Option<f64>,
    /// Largest beam (or remission) count accepted in one message (bounds memory whatever
    /// the file claims). Default 100,000.
    pub max_beams_per_scan: usize,
    /// Largest line of a text input (CARMEN log, point file), and largest ROS 2 bag,
    /// bytes, after decompression: a gzip of one endless line, or a bag that inflates to
    /// gigabytes, is refused before it fills memory. The text file as a whole has no
    /// bound (it is read in batches of lines). Default 268,435,456 (256 MiB).
    pub max_input_bytes: u64,
    /// ROS 2 bags: the `sensor_msgs/msg/LaserScan` topic to read (`--topic`); `None` =
    /// the only one. Default none.
    pub scan_topic: Option<String>,
    /// ROS 2 bags: a topic of `nav_msgs/msg/Odometry`, `geometry_msgs/msg/PoseStamped`
    /// or `PoseWithCovarianceStamped` that gives the robot's pose (`--pose-topic`);
    /// `None` = the transforms (`/tf`, `/tf_static`). Default none.
    pub pose_topic: Option<String>,
    /// ROS 2 bags: the frame the map is built in (`--fixed-frame`). Default `map`.
    pub fixed_frame: String,
    /// ROS 2 bags: the robot frame a PoseStamped pose topic places (an Odometry names
    /// its own `child_frame_id`). Default `base_link`.
    pub base_frame: String,
    /// Any input: keep the scans stamped at or after this time (`--start`): seconds
    /// from the recording's start (`30`), or `@` and an absolute stamp in seconds
    /// (`@1103000000.5`); see [`window`]. Default none.
    pub start: Option<String>,
    /// Any input: keep the scans stamped at or before this time (`--end`), as `start`.
    /// Default none.
    pub end: Option<String>,
}

impl Default for IoConfig {
    fn default() -> Self {
        IoConfig {
            lenient: false,
            sentinel_margin_m: 1.0,
            sentinel_min_count: 10,
            sentinel_min_share: 0.25,
            max_range_m: None,
            max_beams_per_scan: 100_000,
            max_input_bytes: 256 << 20,
            scan_topic: None,
            pose_topic: None,
            fixed_frame: "map".into(),
            base_frame: "base_link".into(),
            start: None,
            end: None,
        }
    }
}

/// Readings dropped while loading, by reason.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DroppedReadings {
    /// At or above the max range, or at the file's no-return sentinel.
    pub max_range: u64,
    /// Zero or negative.
    pub non_positive: u64,
    /// NaN or infinite.
    pub non_finite: u64,
}

/// Serialises a path as text, non-UTF-8 bytes replaced (see [`LoadStats::path`]).
fn lossy_path<S: serde::Serializer>(path: &Path, s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_str(&path.to_string_lossy())
}

/// The frame of inputs that name none (CARMEN logs, point files).
pub const WORLD_FRAME: &str = "world";

fn world_frame() -> String {
    WORLD_FRAME.into()
}

/// What loading found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoadStats {
    /// The input file (written as UTF-8 text, bytes that are not replaced by U+FFFD:
    /// the report names the file, it is not read back as a path).
    #[serde(serialize_with = "lossy_path")]
    pub path: PathBuf,
    /// `"carmen"`, `"points"` or `"mcap"`.
    pub format: String,
    /// The frame the scans' poses (and so the map) are in: [`WORLD_FRAME`] for CARMEN
    /// logs and point files; for a bag, the fixed frame the transforms were looked up
    /// in, or the frame of the pose topic's poses (an Odometry's `odom`) when the poses
    /// came from it. Every output names this frame.
    #[serde(default = "world_frame")]
    pub frame: String,
    /// The first and last scan stamps, seconds (`None` for point files and logs
    /// without stamps).
    #[serde(default)]
    pub stamps_s: Option<[f64; 2]>,
    /// Whether the file was gzipped.
    pub gzip: bool,
    /// Lines read.
    pub lines: u64,
    /// Scans loaded.
    pub scans: u64,
    /// Beams in all scans.
    pub beams: u64,
    /// Valid returns (points).
    pub valid_points: u64,
    /// Readings dropped, by reason.
    pub dropped: DroppedReadings,
    /// The detected no-return sentinel, metres, if any.
    pub sentinel_m: Option<f64>,
    /// Lines skipped by kind (`ODOM`, `PARAM`, `NEFF`, `comment`, `empty`, ...).
    pub skipped_messages: BTreeMap<String, u64>,
    /// Broken lines skipped under `lenient` (0 otherwise: a broken line is an error).
    pub skipped_broken_lines: u64,
    /// The first few broken lines skipped under `lenient`, as error messages.
    pub broken_line_examples: Vec<String>,
    /// Chunks of a bag found damaged (the decompressor failed, a record's length ran
    /// past the chunk's end, the CRC did not match) and skipped with their messages;
    /// each also has a warning.
    #[serde(default)]
    pub damaged_chunks: u64,
    /// A bag's earliest and latest log time, nanoseconds (the recording's start for
    /// `--start`/`--end`); not in the report.
    #[serde(skip)]
    pub log_range_ns: Option<(u64, u64)>,
    /// What loading could only partly read (a bag cut short, damaged chunks skipped,
    /// scans without a pose).
    pub warnings: Vec<String>,
}

impl Default for LoadStats {
    fn default() -> Self {
        LoadStats {
            path: PathBuf::new(),
            format: String::new(),
            frame: world_frame(),
            stamps_s: None,
            gzip: false,
            lines: 0,
            scans: 0,
            beams: 0,
            valid_points: 0,
            dropped: DroppedReadings::default(),
            sentinel_m: None,
            skipped_messages: BTreeMap::new(),
            skipped_broken_lines: 0,
            broken_line_examples: Vec::new(),
            damaged_chunks: 0,
            log_range_ns: None,
            warnings: Vec::new(),
        }
    }
}

/// A loaded input.
#[derive(Debug, Clone)]
pub enum Input {
    /// Registered scans from a log.
    Scans(Vec<Scan>),
    /// World-frame points without scan structure.
    Points(PointMap),
}

/// Loads `path`, detecting the format (see the module docs). Text (CARMEN logs and
/// point files, plain or gzip) is read as a stream of line batches
/// ([`stream::Batches`]): `io.max_input_bytes` bounds one line, not the file. A bag in
/// a file is read record by record ([`ros2::read_file`]): `io.max_input_bytes` bounds one
/// record (a chunk); a gzipped bag or a bag from a pipe is read whole, within it.
pub fn load(path: &Path, cfg: &IoConfig) -> Result<(Input, LoadStats)> {
    let (input, stats) = load_any(path, cfg)?;
    finish_load(input, stats, path, cfg)
}

/// What every loader's result goes through: the `--start`/`--end` window, the
/// far-coordinate check and the stamp range.
fn finish_load(
    input: Input,
    mut stats: LoadStats,
    path: &Path,
    cfg: &IoConfig,
) -> Result<(Input, LoadStats)> {
    let input = window::apply(
        input,
        &mut stats,
        cfg.start.as_deref(),
        cfg.end.as_deref(),
        path,
    )?;
    near_origin(&input, path)?;
    stats.stamps_s = stamp_range(&input);
    Ok((input, stats))
}

/// The first and last scan stamps of `input` (see [`LoadStats::stamps_s`]).
fn stamp_range(input: &Input) -> Option<[f64; 2]> {
    let Input::Scans(scans) = input else {
        return None;
    };
    let mut stamps = scans.iter().map(|s| s.stamp_s).filter(|t| t.is_finite());
    let first = stamps.next()?;
    let range = stamps.fold([first, first], |[lo, hi], t| [lo.min(t), hi.max(t)]);
    (range[1] > 0.0).then_some(range)
}

fn load_any(path: &Path, cfg: &IoConfig) -> Result<(Input, LoadStats)> {
    if let Some(yaml) = rosbag2::bag_yaml(path) {
        let (scans, stats) = rosbag2::read_folder(&yaml, path, cfg)?;
        return Ok((Input::Scans(scans), stats));
    }
    let mut opened = stream::open(path)?;
    let head = opened
        .peek(rosbag2::SQLITE_MAGIC.len())
        .map_err(|source| Error::Io {
            action: if opened.gzip {
                "decompressing gzip input (corrupt or truncated?)"
            } else {
                "reading input"
            },
            source,
            path: path.to_path_buf(),
        })?;
    let file = !opened.gzip && std::fs::metadata(path).is_ok_and(|m| m.is_file());
    if file && rosbag2::is_sqlite(&head) {
        let (scans, stats) = rosbag2::read_db3(path, cfg)?;
        return Ok((Input::Scans(scans), stats));
    }
    if ros1::is_ros1(&head) {
        let gzip = opened.gzip;
        drop(opened);
        let (scans, mut stats) = if file {
            ros1::read_file(path, cfg)?
        } else {
            let (buf, _) = read_input(path, cfg.max_input_bytes)?;
            ros1::read(&buf, path, cfg)?
        };
        stats.gzip = gzip;
        return Ok((Input::Scans(scans), stats));
    }
    if ros2::is_mcap(&head) {
        let gzip = opened.gzip;
        drop(opened);
        // A bag in a file is read record by record; a gzipped bag or one from a pipe
        // (no length to tell a cut from damage) whole, within `io.max_input_bytes`.
        if !gzip && std::fs::metadata(path).is_ok_and(|m| m.is_file()) {
            let (scans, stats) = ros2::read_file(path, cfg)?;
            return Ok((Input::Scans(scans), stats));
        }
        let (buf, gzip) = read_input(path, cfg.max_input_bytes)?;
        let mut out = load_bytes_any(&buf, path, cfg)?;
        out.1.gzip = gzip;
        return Ok(out);
    }
    let gzip = opened.gzip;
    let mut batches = stream::Batches::new(opened, path, cfg.max_input_bytes);
    let Some(first) = batches.next_batch()? else {
        return Err(Error::EmptyInput {
            reason: "empty file".into(),
            path: path.to_path_buf(),
        });
    };
    let format = detect(&first);
    batches.unread(first);
    let mut out = match format {
        Format::Carmen => {
            let (scans, stats) = carmen::read_stream(batches, path, cfg)?;
            (Input::Scans(scans), stats)
        }
        Format::Points => {
            let (map, stats) = points::read_stream(batches, path, cfg)?;
            (Input::Points(map), stats)
        }
        Format::Empty => {
            return Err(Error::EmptyInput {
                reason: "no data lines (only blank lines and comments)".into(),
                path: path.to_path_buf(),
            });
        }
        Format::Unknown(first) => return Err(unknown_format(first, path)),
    };
    out.1.gzip = gzip;
    Ok(out)
}

/// The error for a text whose first data line (`line`) is neither format.
fn unknown_format(line: usize, path: &Path) -> Error {
    Error::Unsupported {
        reason: format!(
            "line {line}: expected a CARMEN message keyword (FLASER, ROBOTLASER1, ...) \
             or two numbers `x y`"
        ),
        path: path.to_path_buf(),
    }
}

/// Parses an already read (and decompressed) input; `path` is only used in messages
/// and stats.
pub fn load_bytes(buf: &[u8], path: &Path, cfg: &IoConfig) -> Result<(Input, LoadStats)> {
    let (input, stats) = load_bytes_any(buf, path, cfg)?;
    finish_load(input, stats, path, cfg)
}

/// Farthest a pose or point may lie from the origin, metres. An `f64` there resolves
/// 2^30 / 2^52 m = 0.24 micrometres; the grid's and the fits' arithmetic loses a few
/// orders of magnitude more and stays far below a millimetre. UTM coordinates (up to
/// 10^7 m) pass; beyond this a map would be silently coarse (at 10^15 m, 0.125 m).
pub const MAX_COORDINATE_M: f64 = 1e9;

/// Refuses an input with a pose or point farther than [`MAX_COORDINATE_M`] from the
/// origin, naming the scan or point, the coordinate and the resolution there.
fn near_origin(input: &Input, path: &Path) -> Result<()> {
    let far = |v: f64| v.is_finite() && v.abs() > MAX_COORDINATE_M;
    let refuse = |what: String, v: f64| {
        // The spacing of f64 values at |v|.
        let step = 2f64.powi(v.abs().log2().floor() as i32 - 52);
        Err(Error::Unsupported {
            reason: format!(
                "{what} = {v:e} m lies farther than {MAX_COORDINATE_M:e} m from the origin, \
                 where coordinates resolve only {step:.3e} m: the map would be silently \
                 coarse; subtract a local origin from the log's coordinates"
            ),
            path: path.to_path_buf(),
        })
    };
    match input {
        Input::Scans(scans) => {
            for (k, s) in scans.iter().enumerate() {
                let p = &s.world_from_sensor;
                for (axis, v) in [("x", p.x_m), ("y", p.y_m)] {
                    if far(v) {
                        return refuse(
                            format!("scan {} (stamp {} s): the pose's {axis}", k + 1, s.stamp_s),
                            v,
                        );
                    }
                }
            }
        }
        Input::Points(map) => {
            for (k, p) in map.points.iter().enumerate() {
                for (axis, v) in [("x", p.x), ("y", p.y)] {
                    if far(v) {
                        return refuse(format!("point {}: its {axis}", k + 1), v);
                    }
                }
            }
        }
    }
    Ok(())
}

fn load_bytes_any(buf: &[u8], path: &Path, cfg: &IoConfig) -> Result<(Input, LoadStats)> {
    if ros2::is_mcap(buf) {
        let (scans, stats) = ros2::read(buf, path, cfg)?;
        return Ok((Input::Scans(scans), stats));
    }
    match detect(buf) {
        Format::Carmen => {
            let (scans, stats) = carmen::read(buf, path, cfg)?;
            Ok((Input::Scans(scans), stats))
        }
        Format::Points => {
            let (map, stats) = points::read(buf, path, cfg)?;
            Ok((Input::Points(map), stats))
        }
        Format::Empty => Err(Error::EmptyInput {
            reason: if buf.is_empty() {
                "empty file".into()
            } else {
                "no data lines (only blank lines and comments)".into()
            },
            path: path.to_path_buf(),
        }),
        Format::Unknown(first) => Err(unknown_format(first, path)),
    }
}

/// Largest start-angle magnitude a scan reader accepts, radians: two turns.
pub(crate) const MAX_ANGLE_RAD: f64 = 4.0 * std::f64::consts::PI;
/// Largest beam-increment magnitude a scan reader accepts, radians: one turn.
pub(crate) const MAX_INCREMENT_RAD: f64 = 2.0 * std::f64::consts::PI;

/// Reads `path` whole, gunzipping it when it starts with the gzip magic `1f 8b`, and at
/// most `max_bytes` bytes of it, both of the file and (for gzip) after decompression;
/// more is an [`Error::Limit`] naming `io.max_input_bytes`. The bound holds for files
/// whose size is not known in advance too (pipes, `/dev/zero`, `<(...)`): reading stops
/// one byte past the limit. Returns the bytes and whether they were gzipped.
pub fn read_input(path: &Path, max_bytes: u64) -> Result<(Vec<u8>, bool)> {
    read_bounded(path, max_bytes, "reading input")
}

/// [`read_input`] with its own words for a failed read (`action`, as "reading map").
pub fn read_bounded(path: &Path, max_bytes: u64, action: &'static str) -> Result<(Vec<u8>, bool)> {
    let io_error = |action: &'static str| {
        move |source| Error::Io {
            action,
            source,
            path: path.to_path_buf(),
        }
    };
    let mut file = std::fs::File::open(path).map_err(io_error(action))?;
    let meta = file.metadata().map_err(io_error(action))?;
    if meta.is_dir() {
        return Err(Error::Unsupported {
            reason: "is a directory; expected a file".into(),
            path: path.to_path_buf(),
        });
    }
    let too_large = |what: &'static str, got: u64| {
        Error::Limit {
            what,
            got,
            limit: max_bytes,
            setting: "io.max_input_bytes",
        }
        .in_file(path)
    };
    const FILE_BYTES: &str = "input bytes (reading stops one byte past the limit)";
    if meta.is_file() && meta.len() > max_bytes {
        return Err(too_large("input bytes (the file's size)", meta.len()));
    }
    // The first two bytes tell gzip from plain text; a pipe may deliver them apart.
    let mut magic = Vec::with_capacity(2);
    (&mut file)
        .take(2)
        .read_to_end(&mut magic)
        .map_err(io_error(action))?;
    let gzip = magic == [0x1f, 0x8b];
    // The file's own bytes are bounded in both cases, so a pipe of empty gzip members
    // cannot run forever either.
    let raw = magic
        .as_slice()
        .chain(file)
        .take(max_bytes.saturating_add(1));
    if !gzip {
        let (out, over) = read_capped(raw, max_bytes, meta.len()).map_err(io_error(action))?;
        if over {
            return Err(too_large(FILE_BYTES, max_bytes.saturating_add(1)));
        }
        return Ok((out, false));
    }
    let mut decoder = flate2::read::MultiGzDecoder::new(std::io::BufReader::new(raw));
    let hint = meta.len().saturating_mul(4);
    let read = read_capped(&mut decoder, max_bytes, hint);
    // The compressed bytes ran past the limit (only a pipe can do this: a regular
    // file's size was checked above); the decoder's error, if any, is the cut.
    if decoder.get_ref().get_ref().limit() == 0 {
        return Err(too_large(FILE_BYTES, max_bytes.saturating_add(1)));
    }
    let (out, over) = read.map_err(io_error("decompressing gzip input (corrupt or truncated?)"))?;
    if over {
        return Err(too_large(
            "gzip input bytes after decompression (decompression stops one byte past the limit)",
            max_bytes.saturating_add(1),
        ));
    }
    Ok((out, true))
}

/// Reads `reader` to its end, but at most `max_bytes` bytes; returns them and whether
/// more followed (one more byte is read to tell). `size_hint` (the file's size, when
/// known) sizes the buffer up to the limit.
pub(crate) fn read_capped(
    mut reader: impl Read,
    max_bytes: u64,
    size_hint: u64,
) -> std::io::Result<(Vec<u8>, bool)> {
    let reserve = size_hint.min(max_bytes).min(usize::MAX as u64) as usize;
    let mut out = Vec::with_capacity(reserve);
    (&mut reader).take(max_bytes).read_to_end(&mut out)?;
    let mut one = Vec::with_capacity(1);
    reader.take(1).read_to_end(&mut one)?;
    Ok((out, !one.is_empty()))
}

/// The detected format of an input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Carmen,
    Points,
    /// No data line at all.
    Empty,
    /// Neither; the 1-based line number of the first data line.
    Unknown(usize),
}

fn detect(buf: &[u8]) -> Format {
    let mut first: Option<(usize, &[u8])> = None;
    let mut seen = 0;
    for (i, line) in buf.split(|&b| b == b'\n').enumerate() {
        let mut fields = fields(line);
        let Some(f0) = fields.next() else { continue };
        if f0.starts_with(b"#") {
            continue;
        }
        if carmen::is_keyword(f0) {
            return Format::Carmen;
        }
        if first.is_none() {
            first = Some((i + 1, line));
        }
        seen += 1;
        if seen >= DETECT_LINES {
            break;
        }
    }
    match first {
        None => Format::Empty,
        Some((line_no, line)) => {
            let f: Vec<&[u8]> = fields(line).take(3).collect();
            if f.len() == 2 && f.iter().all(|t| parse_f64(t).is_some()) {
                Format::Points
            } else {
                Format::Unknown(line_no)
            }
        }
    }
}

/// The whitespace-separated fields of one line.
pub(crate) fn fields(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    line.split(u8::is_ascii_whitespace)
        .filter(|t| !t.is_empty())
}

/// Parses a field as `f64`; `None` when it is not a number (NaN and inf are numbers).
pub(crate) fn parse_f64(t: &[u8]) -> Option<f64> {
    fast_float2::parse(t).ok()
}

/// Parses a field as `f32`; `None` when it is not a number (NaN and inf are numbers).
/// `fast-float2` parses the bytes directly (no UTF-8 check), correctly rounded like
/// `str::parse`; the whole field must be a number.
pub(crate) fn parse_f32(t: &[u8]) -> Option<f32> {
    fast_float2::parse(t).ok()
}

/// A field shown in a message: lossy UTF-8, cut to 40 characters.
pub(crate) fn show(t: &[u8]) -> String {
    let s = String::from_utf8_lossy(t);
    if s.chars().count() > 40 {
        let cut: String = s.chars().take(40).collect();
        format!("'{cut}...'")
    } else {
        format!("'{s}'")
    }
}

/// A broken line, before the file name is attached.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct LineError {
    /// 1-based line number.
    pub line: usize,
    /// Field name or 1-based position.
    pub field: String,
    /// Expected vs got.
    pub reason: String,
}

impl LineError {
    pub(crate) fn new(field: impl Into<String>, reason: impl Into<String>) -> LineError {
        LineError {
            line: 0,
            field: field.into(),
            reason: reason.into(),
        }
    }

    pub(crate) fn into_error(self, path: &Path) -> Error {
        Error::Parse {
            line: self.line,
            field: self.field,
            reason: self.reason,
            path: path.to_path_buf(),
        }
    }
}

/// What a line parser made of one line.
pub(crate) enum Parsed<T> {
    /// A record.
    Record(T),
    /// A line skipped on purpose, by kind (`comment`, `empty`, `ODOM`, ...).
    Skipped(&'static str),
    /// A skipped line of a kind named by the file (unknown keyword).
    SkippedOther(String),
}

/// The lines of a whole input, parsed.
pub(crate) struct ParsedLines<T> {
    pub records: Vec<T>,
    pub lines: u64,
    pub skipped: BTreeMap<String, u64>,
    pub broken: u64,
    pub broken_examples: Vec<String>,
}

/// Bytes per parallel chunk (lines are never split).
const CHUNK_BYTES: usize = 256 * 1024;

/// Splits `buf` into chunks of whole lines, about [`CHUNK_BYTES`] each.
fn chunks(buf: &[u8]) -> Vec<&[u8]> {
    let mut out = Vec::with_capacity(buf.len() / CHUNK_BYTES + 1);
    let mut rest = buf;
    while !rest.is_empty() {
        if rest.len() <= CHUNK_BYTES {
            out.push(rest);
            break;
        }
        let cut = match memchr_newline(&rest[CHUNK_BYTES..]) {
            Some(i) => CHUNK_BYTES + i + 1,
            None => rest.len(),
        };
        let (a, b) = rest.split_at(cut);
        out.push(a);
        rest = b;
    }
    out
}

fn memchr_newline(b: &[u8]) -> Option<usize> {
    b.iter().position(|&c| c == b'\n')
}

struct ChunkOut<T> {
    records: Vec<T>,
    lines: usize,
    skipped: BTreeMap<String, u64>,
    broken: u64,
    examples: Vec<LineError>,
    error: Option<LineError>,
}

/// Parses every line of `buf` with `parse_line` (given the line's fields), in parallel
/// over chunks, joined in file order. Strict mode returns the first broken line (in
/// file order) as an error; lenient mode counts broken lines.
pub(crate) fn parse_lines<T, F>(
    buf: &[u8],
    path: &Path,
    lenient: bool,
    parse_line: F,
) -> Result<ParsedLines<T>>
where
    T: Send,
    F: Fn(&[&[u8]]) -> std::result::Result<Parsed<T>, LineError> + Sync,
{
    parse_lines_at(buf, 0, path, lenient, &parse_line)
}

/// Parses every line of a stream ([`stream::Batches`]) as [`parse_lines`] does, batch by
/// batch, with line numbers counted over the whole stream; the text of one batch at a
/// time is in memory.
pub(crate) fn parse_stream<T, F>(
    mut batches: stream::Batches<'_>,
    path: &Path,
    lenient: bool,
    parse_line: F,
) -> Result<ParsedLines<T>>
where
    T: Send,
    F: Fn(&[&[u8]]) -> std::result::Result<Parsed<T>, LineError> + Sync,
{
    let mut all = ParsedLines {
        records: Vec::new(),
        lines: 0,
        skipped: BTreeMap::new(),
        broken: 0,
        broken_examples: Vec::new(),
    };
    while let Some(batch) = batches.next_batch()? {
        let part = parse_lines_at(&batch, batches.lines_before, path, lenient, &parse_line)?;
        drop(batch);
        batches.consumed(part.lines as usize);
        all.lines += part.lines;
        all.broken += part.broken;
        for (k, v) in part.skipped {
            *all.skipped.entry(k).or_default() += v;
        }
        for e in part.broken_examples {
            if all.broken_examples.len() < BROKEN_LINE_EXAMPLES {
                all.broken_examples.push(e);
            }
        }
        all.records.extend(part.records);
    }
    Ok(all)
}

/// [`parse_lines`] of a buffer whose first line is line `first_line + 1` of the file.
fn parse_lines_at<T, F>(
    buf: &[u8],
    first_line: usize,
    path: &Path,
    lenient: bool,
    parse_line: &F,
) -> Result<ParsedLines<T>>
where
    T: Send,
    F: Fn(&[&[u8]]) -> std::result::Result<Parsed<T>, LineError> + Sync,
{
    let parts: Vec<ChunkOut<T>> = chunks(buf)
        .into_par_iter()
        .map(|chunk| {
            let mut out = ChunkOut {
                records: Vec::new(),
                lines: 0,
                skipped: BTreeMap::new(),
                broken: 0,
                examples: Vec::new(),
                error: None,
            };
            let mut toks: Vec<&[u8]> = Vec::new();
            // A chunk ends with '\n' (except maybe the last): don't count an empty tail.
            let body = chunk.strip_suffix(b"\n").unwrap_or(chunk);
            for (i, line) in body.split(|&b| b == b'\n').enumerate() {
                out.lines = i + 1;
                toks.clear();
                toks.extend(fields(line));
                let parsed = if toks.is_empty() {
                    Ok(Parsed::Skipped("empty"))
                } else if toks[0].starts_with(b"#") {
                    Ok(Parsed::Skipped("comment"))
                } else {
                    parse_line(&toks)
                };
                match parsed {
                    Ok(Parsed::Record(r)) => out.records.push(r),
                    Ok(Parsed::Skipped(kind)) => {
                        *out.skipped.entry(kind.to_string()).or_default() += 1;
                    }
                    Ok(Parsed::SkippedOther(kind)) => {
                        *out.skipped.entry(kind).or_default() += 1;
                    }
                    Err(mut e) => {
                        e.line = i + 1;
                        if !lenient {
                            out.error = Some(e);
                            break;
                        }
                        out.broken += 1;
                        if out.examples.len() < BROKEN_LINE_EXAMPLES {
                            out.examples.push(e);
                        }
                    }
                }
            }
            out
        })
        .collect();

    let mut all = ParsedLines {
        records: Vec::with_capacity(parts.iter().map(|p| p.records.len()).sum()),
        lines: 0,
        skipped: BTreeMap::new(),
        broken: 0,
        broken_examples: Vec::new(),
    };
    let mut line0 = first_line;
    for part in parts {
        if let Some(mut e) = part.error {
            e.line += line0;
            return Err(e.into_error(path));
        }
        for mut e in part.examples {
            if all.broken_examples.len() < BROKEN_LINE_EXAMPLES {
                e.line += line0;
                all.broken_examples.push(e.into_error(path).to_string());
            }
        }
        all.broken += part.broken;
        for (k, v) in part.skipped {
            *all.skipped.entry(k).or_default() += v;
        }
        all.records.extend(part.records);
        line0 += part.lines;
    }
    all.lines = (line0 - first_line) as u64;
    Ok(all)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_cover_the_buffer_on_line_boundaries() {
        let mut buf = Vec::new();
        for i in 0..100_000 {
            buf.extend_from_slice(format!("{i} {}\n", i * 2).as_bytes());
        }
        let parts = chunks(&buf);
        assert!(parts.len() > 1);
        assert_eq!(parts.iter().map(|p| p.len()).sum::<usize>(), buf.len());
        for p in &parts {
            assert_eq!(p.last(), Some(&b'\n'));
        }
    }

    #[test]
    fn float_fields_parse_like_std() {
        for t in [
            "1", "-2.5", "+3", ".5", "1e3", "81.91", "0.000", "nan", "NaN", "inf", "-inf",
        ] {
            let want: f32 = t.parse().unwrap();
            let got = parse_f32(t.as_bytes()).unwrap();
            assert!(got == want || (got.is_nan() && want.is_nan()), "{t}");
            let want: f64 = t.parse().unwrap();
            let got = parse_f64(t.as_bytes()).unwrap();
            assert!(got == want || (got.is_nan() && want.is_nan()), "{t}");
        }
        for t in ["", "abc", "1.0x", "1,5", "--1", "1e", "0x10"] {
            assert_eq!(parse_f32(t.as_bytes()), None, "{t}");
            assert_eq!(parse_f64(t.as_bytes()), None, "{t}");
        }
    }

    #[test]
    fn detect_formats() {
        assert_eq!(detect(b"# c\n\nFLASER 1 1.0 0 0 0 0 0 0\n"), Format::Carmen);
        assert_eq!(detect(b"# c\n1.0 2.0\n3 4\n"), Format::Points);
        assert_eq!(detect(b"1.0 2.0 3.0\n"), Format::Unknown(1));
        assert_eq!(detect(b"hello world\n"), Format::Unknown(1));
        assert_eq!(detect(b"# only\n\n  \r\n"), Format::Empty);
        assert_eq!(detect(b""), Format::Empty);
        // A keyword on a later line still makes it CARMEN.
        assert_eq!(detect(b"garbage\nODOM 0 0 0\n"), Format::Carmen);
    }

    /// Streamed in small batches, a text parses to the same records, line counts and
    /// first-error line as parsed whole.
    #[test]
    fn a_stream_parses_as_the_whole_text() {
        let mut buf = Vec::new();
        for i in 0..20_000 {
            buf.extend_from_slice(format!("{i} 1\n").as_bytes());
            if i % 997 == 0 {
                buf.extend_from_slice(b"# note\n\n");
            }
        }
        let parse = |t: &[&[u8]]| {
            parse_f64(t[0])
                .map(Parsed::Record)
                .ok_or_else(|| LineError::new("x", "not a number"))
        };
        let path = Path::new("f");
        let streamed = |text: &[u8]| {
            let opened = stream::Opened {
                reader: Box::new(std::io::Cursor::new(text.to_vec())),
                gzip: false,
            };
            let batches = stream::Batches::new(opened, path, 1 << 20).with_batch_bytes(1000);
            parse_stream(batches, path, false, parse)
        };
        let whole = parse_lines(&buf, path, false, parse).expect("valid");
        let s = streamed(&buf).expect("valid");
        assert_eq!(s.records, whole.records);
        assert_eq!((s.lines, &s.skipped), (whole.lines, &whole.skipped));
        buf.extend_from_slice(b"x 1\n");
        let want = parse_lines(&buf, path, false, parse)
            .err()
            .map(|e| e.to_string());
        let got = streamed(&buf).err().map(|e| e.to_string());
        assert!(
            want.as_deref().is_some_and(|w| w.contains("line 20043")),
            "{want:?}"
        );
        assert_eq!(got, want);
    }

    #[test]
    fn line_numbers_are_global_across_chunks() {
        let mut buf = Vec::new();
        for i in 0..60_000 {
            buf.extend_from_slice(format!("{i} 1\n").as_bytes());
        }
        buf.extend_from_slice(b"x 1\n");
        let err = parse_lines(&buf, Path::new("f"), false, |t| {
            parse_f64(t[0])
                .map(Parsed::Record)
                .ok_or_else(|| LineError::new("x", "not a number"))
        })
        .err()
        .map(|e| e.to_string());
        assert_eq!(err.as_deref(), Some("line 60001, field x: not a number: f"));
    }
}
