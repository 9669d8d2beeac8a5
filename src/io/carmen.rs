//! CARMEN logs: the reader ([`read`]) and a `FLASER` writer ([`write_flaser`]).
//!
//! Two messages carry registered scans; every other line is skipped and counted by kind
//! in [`LoadStats::skipped_messages`] (`ODOM`, `PARAM`, `NEFF`, `SYNC`, `RLASER`, unknown
//! keywords, `comment` for `#` lines, `empty`).
//!
//! - `FLASER n r_1..r_n x y theta odom_x odom_y odom_theta ipc_timestamp hostname
//!   logger_timestamp`. `x y theta` is the registered laser pose (`world_from_sensor`);
//!   the odometry pose is read but not used. A line may end right after the six pose
//!   fields (hand-written files): the stamp is then 0. Angles are not stored; the CARMEN
//!   convention is applied: n = 180 or 181 beams are 1 deg apart from -90 deg; n = 360 or
//!   361 are 0.5 deg apart from -90 deg; any other n spreads a 180 deg field of view
//!   evenly, `-90 deg + i * 180 deg / (n - 1)` (our choice; a single beam points at 0).
//!   FLASER has no max range: no-returns are found by the sentinel rule below.
//! - `ROBOTLASER1 laser_type start_angle fov angular_res max_range accuracy
//!   remission_mode n r_1..r_n n_rem rem_1..rem_nrem laser_x laser_y laser_theta robot_x
//!   robot_y robot_theta tv rv forward_safety side_safety turn_axis timestamp hostname
//!   logger_timestamp`. Beam `i` is at `start_angle + i * angular_res`; readings at or
//!   above `max_range` are no-returns; the laser pose is `world_from_sensor`. The line
//!   must reach `laser_theta`; the stamp is `timestamp` when present, else 0.
//!
//! The reader works in two steps (raw records, then checked scans):
//!
//! 1. parse every line into a [`RawScan`] (raw `f32` readings, pose, angles, declared
//!    max range); counts are checked against [`IoConfig::max_beams_per_scan`] before
//!    anything is allocated; a non-numeric field, a line shorter than its declared
//!    counts or a non-finite pose is a broken line ([`Error::Parse`], or skipped and
//!    counted under [`IoConfig::lenient`]);
//! 2. find the file's no-return sentinel over all readings ([`find_sentinel`], rule in
//!    [`IoConfig::sentinel_min_count`]), then classify each reading in place: NaN or
//!    infinite -> `non_finite` (stored NaN); `<= 0` -> `non_positive` (NaN); at or above
//!    the scan's max range, [`IoConfig::max_range_m`], or within
//!    [`IoConfig::sentinel_margin_m`] below a detected sentinel -> `max_range` (stored
//!    [`NO_RETURN`]); else a return.

use std::io::Write;
use std::path::Path;

use rayon::prelude::*;

use super::{
    DroppedReadings, IoConfig, LineError, LoadStats, Parsed, parse_f32, parse_f64, parse_lines,
    show,
};
use crate::error::{Error, Result};
use crate::scan::{NO_RETURN, Pose2, Scan};

/// Message keywords that mark a file as a CARMEN log. Only `FLASER` and `ROBOTLASER1`
/// are loaded; the others are skipped and counted.
pub const KEYWORDS: &[&str] = &[
    "FLASER",
    "RLASER",
    "LASER3",
    "LASER4",
    "ROBOTLASER1",
    "ROBOTLASER2",
    "RAWLASER1",
    "RAWLASER2",
    "RAWLASER3",
    "RAWLASER4",
    "ODOM",
    "TRUEPOS",
    "PARAM",
    "SYNC",
    "NEFF",
    "SONAR",
    "BUMPER",
    "SCANMARK",
    "POSITIONLASER",
    "NMEAGGA",
    "NMEARMC",
];

/// True when `t` is one of [`KEYWORDS`].
pub fn is_keyword(t: &[u8]) -> bool {
    KEYWORDS.iter().any(|k| k.as_bytes() == t)
}

/// One scan message as written in the log, before its readings are checked.
#[derive(Debug, Clone, PartialEq)]
pub struct RawScan {
    /// Time stamp, seconds (0 when the line has none).
    pub stamp_s: f64,
    /// Registered laser pose.
    pub world_from_sensor: Pose2,
    /// Angle of beam 0, radians, sensor frame.
    pub angle_min_rad: f64,
    /// Angle between beams, radians.
    pub angle_increment_rad: f64,
    /// The message's own max range, metres (ROBOTLASER1), if positive.
    pub max_range_m: Option<f32>,
    /// The readings as written, metres.
    pub ranges_m: Vec<f32>,
}

/// FLASER's implied beam angles for `n` beams: `(angle_min_rad, angle_increment_rad)`.
pub fn flaser_angles(n: usize) -> (f64, f64) {
    let half = std::f64::consts::FRAC_PI_2;
    match n {
        180 | 181 => (-half, 1f64.to_radians()),
        360 | 361 => (-half, 0.5f64.to_radians()),
        0 | 1 => (0.0, 0.0),
        _ => (-half, std::f64::consts::PI / (n - 1) as f64),
    }
}

fn num_f64(toks: &[&[u8]], i: usize, name: &str) -> std::result::Result<f64, LineError> {
    let t = toks[i];
    parse_f64(t).ok_or_else(|| {
        LineError::new(
            format!("{name} (field {})", i + 1),
            format!("expected a number, got {}", show(t)),
        )
    })
}

fn finite_f64(toks: &[&[u8]], i: usize, name: &str) -> std::result::Result<f64, LineError> {
    let v = num_f64(toks, i, name)?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(LineError::new(
            format!("{name} (field {})", i + 1),
            format!("expected a finite number, got {}", show(toks[i])),
        ))
    }
}

/// An angle field: finite and at most `limit` radians in magnitude (the ROS 2 reader's
/// bounds), so a corrupt field is named instead of turning every beam into noise.
fn angle_f64(
    toks: &[&[u8]],
    i: usize,
    name: &str,
    limit: f64,
) -> std::result::Result<f64, LineError> {
    let v = finite_f64(toks, i, name)?;
    if v.abs() > limit {
        return Err(LineError::new(
            format!("{name} (field {})", i + 1),
            format!(
                "expected an angle within +-{limit:.3} rad, got {}",
                show(toks[i])
            ),
        ));
    }
    Ok(v)
}

fn count(
    toks: &[&[u8]],
    i: usize,
    name: &str,
    cfg: &IoConfig,
) -> std::result::Result<usize, LineError> {
    let t = toks[i];
    let field = || format!("{name} (field {})", i + 1);
    let n: u64 = std::str::from_utf8(t)
        .ok()
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| {
            LineError::new(
                field(),
                format!("expected a non-negative integer count, got {}", show(t)),
            )
        })?;
    if n > cfg.max_beams_per_scan as u64 {
        return Err(LineError::new(
            field(),
            format!(
                "declares {n} values, more than max_beams_per_scan = {} (raise io.max_beams_per_scan)",
                cfg.max_beams_per_scan
            ),
        ));
    }
    Ok(n as usize)
}

/// Checks that the line has at least `need` fields, else names the first missing one.
fn need(
    toks: &[&[u8]],
    need: usize,
    missing: impl FnOnce(usize) -> String,
    what: &str,
) -> std::result::Result<(), LineError> {
    if toks.len() >= need {
        return Ok(());
    }
    Err(LineError::new(
        missing(toks.len()),
        format!(
            "line ends early: expected at least {need} fields ({what}), got {}",
            toks.len()
        ),
    ))
}

fn ranges(toks: &[&[u8]], first: usize, n: usize) -> std::result::Result<Vec<f32>, LineError> {
    let mut out = Vec::with_capacity(n);
    for (k, t) in toks[first..first + n].iter().enumerate() {
        match parse_f32(t) {
            Some(v) => out.push(v),
            None => {
                return Err(LineError::new(
                    format!("range {} of {n} (field {})", k + 1, first + k + 1),
                    format!("expected a number, got {}", show(t)),
                ));
            }
        }
    }
    Ok(out)
}

/// Parses one `FLASER` line (its fields, keyword first).
pub(crate) fn parse_flaser(
    toks: &[&[u8]],
    cfg: &IoConfig,
) -> std::result::Result<RawScan, LineError> {
    need(toks, 2, |_| "num_readings (field 2)".into(), "FLASER n")?;
    let n = count(toks, 1, "num_readings", cfg)?;
    let pose_at = 2 + n;
    need(
        toks,
        pose_at + 6,
        |got| {
            if got < pose_at {
                format!("range {} of {n} (field {})", got - 1, got + 1)
            } else {
                format!("{} (field {})", FLASER_POSE[got - pose_at], got + 1)
            }
        },
        &format!("{n} declared readings, then x y theta odom_x odom_y odom_theta"),
    )?;
    let ranges_m = ranges(toks, 2, n)?;
    // A line with fewer readings than declared shifts the pose into later fields.
    let hint = |mut e: LineError| {
        e.reason.push_str(&format!(
            " (does the line hold fewer than the {n} readings it declares?)"
        ));
        e
    };
    let x = finite_f64(toks, pose_at, "x").map_err(hint)?;
    let y = finite_f64(toks, pose_at + 1, "y").map_err(hint)?;
    let theta = finite_f64(toks, pose_at + 2, "theta").map_err(hint)?;
    for (k, name) in FLASER_POSE.iter().enumerate().skip(3) {
        num_f64(toks, pose_at + k, name).map_err(hint)?;
    }
    let stamp_s = if toks.len() > pose_at + 6 {
        num_f64(toks, pose_at + 6, "ipc_timestamp").map_err(hint)?
    } else {
        0.0
    };
    let (angle_min_rad, angle_increment_rad) = flaser_angles(n);
    Ok(RawScan {
        stamp_s,
        world_from_sensor: Pose2 {
            x_m: x,
            y_m: y,
            theta_rad: theta,
        },
        angle_min_rad,
        angle_increment_rad,
        max_range_m: None,
        ranges_m,
    })
}

const FLASER_POSE: [&str; 6] = ["x", "y", "theta", "odom_x", "odom_y", "odom_theta"];
const RL_HEAD: [&str; 8] = [
    "ROBOTLASER1",
    "laser_type",
    "start_angle",
    "fov",
    "angular_res",
    "max_range",
    "accuracy",
    "remission_mode",
];
const RL_POSE: [&str; 3] = ["laser_x", "laser_y", "laser_theta"];

/// Parses one `ROBOTLASER1` line (its fields, keyword first).
pub(crate) fn parse_robotlaser1(
    toks: &[&[u8]],
    cfg: &IoConfig,
) -> std::result::Result<RawScan, LineError> {
    need(
        toks,
        9,
        |got| {
            if got < 8 {
                format!("{} (field {})", RL_HEAD[got], got + 1)
            } else {
                "num_readings (field 9)".into()
            }
        },
        "the ROBOTLASER1 header and num_readings",
    )?;
    let start = angle_f64(toks, 2, "start_angle", super::MAX_ANGLE_RAD)?;
    num_f64(toks, 3, "fov")?;
    let res = angle_f64(toks, 4, "angular_res", super::MAX_INCREMENT_RAD)?;
    let max_range = num_f64(toks, 5, "max_range")?;
    let n = count(toks, 8, "num_readings", cfg)?;
    if res == 0.0 && n > 1 {
        return Err(LineError::new(
            "angular_res (field 5)",
            format!("0 with {n} readings: expected a non-zero increment"),
        ));
    }
    let rem_at = 9 + n;
    need(
        toks,
        rem_at + 1,
        |got| {
            if got < rem_at {
                format!("range {} of {n} (field {})", got - 8, got + 1)
            } else {
                format!("num_remissions (field {})", rem_at + 1)
            }
        },
        &format!("{n} declared readings, then num_remissions"),
    )?;
    let ranges_m = ranges(toks, 9, n)?;
    let n_rem = count(toks, rem_at, "num_remissions", cfg)?;
    let pose_at = rem_at + 1 + n_rem;
    need(
        toks,
        pose_at + 3,
        |got| {
            if got < pose_at {
                format!("remission {} of {n_rem} (field {})", got - rem_at, got + 1)
            } else {
                format!("{} (field {})", RL_POSE[got - pose_at], got + 1)
            }
        },
        &format!("{n_rem} declared remissions, then laser_x laser_y laser_theta"),
    )?;
    let x = finite_f64(toks, pose_at, "laser_x")?;
    let y = finite_f64(toks, pose_at + 1, "laser_y")?;
    let theta = finite_f64(toks, pose_at + 2, "laser_theta")?;
    // robot pose (3), tv rv forward_safety side_safety turn_axis (5), then the stamp.
    let stamp_at = pose_at + 11;
    let stamp_s = if toks.len() > stamp_at {
        num_f64(toks, stamp_at, "timestamp")?
    } else {
        0.0
    };
    Ok(RawScan {
        stamp_s,
        world_from_sensor: Pose2 {
            x_m: x,
            y_m: y,
            theta_rad: theta,
        },
        angle_min_rad: start,
        angle_increment_rad: res,
        max_range_m: (max_range.is_finite() && max_range > 0.0).then_some(max_range as f32),
        ranges_m,
    })
}

fn skipped_kind(t: &[u8]) -> Parsed<RawScan> {
    if let Some(k) = KEYWORDS.iter().find(|k| k.as_bytes() == t) {
        return Parsed::Skipped(k);
    }
    // Unknown keyword: keep its name when it looks like one, so the map stays small.
    let plain = t.len() <= 32 && t.iter().all(|b| b.is_ascii_alphanumeric() || *b == b'_');
    if plain {
        Parsed::SkippedOther(String::from_utf8_lossy(t).into_owned())
    } else {
        Parsed::Skipped("other")
    }
}

/// Parses one CARMEN line (its fields, keyword first).
pub(crate) fn parse_line(
    toks: &[&[u8]],
    cfg: &IoConfig,
) -> std::result::Result<Parsed<RawScan>, LineError> {
    match toks[0] {
        b"FLASER" => parse_flaser(toks, cfg).map(Parsed::Record),
        b"ROBOTLASER1" => parse_robotlaser1(toks, cfg).map(Parsed::Record),
        other => Ok(skipped_kind(other)),
    }
}

/// Whether reading `r` of a scan with max range `scan_max` is at or above a declared
/// max range.
fn over_declared_max(r: f32, scan_max: Option<f32>, cfg_max: Option<f64>) -> bool {
    scan_max.is_some_and(|m| r >= m) || cfg_max.is_some_and(|m| f64::from(r) >= m)
}

/// Finds the file's no-return sentinel (rule in [`IoConfig::sentinel_min_count`]): the
/// largest finite positive reading `M` of the scans without a declared max range
/// (FLASER), when at least `sentinel_min_count` of their readings equal one value in
/// `[M - sentinel_margin_m, M]` and at least `sentinel_min_share` of the readings in
/// that window, and some reading lies below the window (a file whose readings all lie
/// in it has no returns to tell a code from). Scans with their own max range (ROBOTLASER1) take no
/// part: they mark no-returns themselves, and the top of their real returns must not
/// be mistaken for a code.
pub fn find_sentinel(scans: &[RawScan], cfg: &IoConfig) -> Option<f32> {
    let usable = |s: &RawScan, r: f32| s.max_range_m.is_none() && r.is_finite() && r > 0.0;
    let top = scans
        .par_iter()
        .map(|s| {
            s.ranges_m
                .iter()
                .copied()
                .filter(|&r| usable(s, r))
                .fold(f32::NEG_INFINITY, f32::max)
        })
        .reduce(|| f32::NEG_INFINITY, f32::max);
    if !top.is_finite() {
        return None;
    }
    let lo = f64::from(top) - cfg.sentinel_margin_m;
    // A code marks the beams that saw nothing, among beams that saw something: when no
    // reading lies below the window (a round room seen from its centre, a log whose
    // ranges are all one value) there is nothing to tell it from, and it is a return.
    let below = scans
        .par_iter()
        .map(|s| {
            s.ranges_m
                .iter()
                .filter(|&&r| usable(s, r) && f64::from(r) < lo)
                .count()
        })
        .sum::<usize>();
    if below == 0 {
        return None;
    }
    let mut near: Vec<f32> = scans
        .par_iter()
        .flat_map_iter(|s| {
            s.ranges_m
                .iter()
                .copied()
                .filter(move |&r| usable(s, r) && f64::from(r) >= lo)
        })
        .collect();
    near.sort_unstable_by(f32::total_cmp);
    let mut best_run = 0u64;
    let mut i = 0;
    while i < near.len() {
        let mut j = i;
        while j < near.len() && near[j] == near[i] {
            j += 1;
        }
        best_run = best_run.max((j - i) as u64);
        i = j;
    }
    let share_ok = best_run as f64 >= cfg.sentinel_min_share * near.len() as f64;
    (best_run >= cfg.sentinel_min_count.max(1) && share_ok).then_some(top)
}

/// Classifies the readings of `raw` in place (see the module docs) and returns the
/// checked scan.
fn check(
    raw: RawScan,
    sentinel: Option<f32>,
    cfg: &IoConfig,
    dropped: &mut DroppedReadings,
) -> Scan {
    let no_return_from = sentinel.map(|s| f64::from(s) - cfg.sentinel_margin_m);
    let mut ranges_m = raw.ranges_m;
    for r in &mut ranges_m {
        if !r.is_finite() {
            dropped.non_finite += 1;
            *r = f32::NAN;
        } else if *r <= 0.0 {
            dropped.non_positive += 1;
            *r = f32::NAN;
        } else if over_declared_max(*r, raw.max_range_m, cfg.max_range_m)
            || (raw.max_range_m.is_none() && no_return_from.is_some_and(|lo| f64::from(*r) >= lo))
        {
            dropped.max_range += 1;
            *r = NO_RETURN;
        }
    }
    // The heading wrapped into (-pi, pi], as a quaternion's yaw reads back.
    let mut world_from_sensor = raw.world_from_sensor;
    world_from_sensor.theta_rad = crate::geom::wrap_angle(world_from_sensor.theta_rad);
    Scan {
        stamp_s: raw.stamp_s,
        world_from_sensor,
        // Rounded to float32, the precision of a ROS LaserScan, so a log and the bag
        // made from it (`linemap convert`) give the same points. The text carries six or
        // seven digits, less than float32's 24 bits, so nothing real is lost.
        angle_min_rad: f64::from(raw.angle_min_rad as f32),
        angle_increment_rad: f64::from(raw.angle_increment_rad as f32),
        ranges_m,
    }
}

/// Reads a CARMEN log from its (decompressed) bytes; `path` names it in messages.
pub fn read(buf: &[u8], path: &Path, cfg: &IoConfig) -> Result<(Vec<Scan>, LoadStats)> {
    let parsed = parse_lines(buf, path, cfg.lenient, |toks| parse_line(toks, cfg))?;
    finish(parsed, path, cfg)
}

/// Reads a CARMEN log as a stream of line batches ([`crate::io::stream`]): the text of
/// one batch at a time is in memory, the parsed scans as they grow. The same scans and
/// stats as [`read`] of the whole text.
pub fn read_stream(
    batches: crate::io::stream::Batches<'_>,
    path: &Path,
    cfg: &IoConfig,
) -> Result<(Vec<Scan>, LoadStats)> {
    let parsed = crate::io::parse_stream(batches, path, cfg.lenient, |toks| parse_line(toks, cfg))?;
    finish(parsed, path, cfg)
}

/// The scans and stats of a parsed log: the sentinel found over all readings, then
/// every scan checked.
fn finish(
    parsed: crate::io::ParsedLines<RawScan>,
    path: &Path,
    cfg: &IoConfig,
) -> Result<(Vec<Scan>, LoadStats)> {
    let raw = parsed.records;
    let sentinel = find_sentinel(&raw, cfg);
    let mut stats = LoadStats {
        path: path.to_path_buf(),
        format: "carmen".into(),
        lines: parsed.lines,
        scans: raw.len() as u64,
        beams: raw.iter().map(|s| s.ranges_m.len() as u64).sum(),
        sentinel_m: sentinel.map(f64::from),
        skipped_messages: parsed.skipped,
        skipped_broken_lines: parsed.broken,
        broken_line_examples: parsed.broken_examples,
        ..LoadStats::default()
    };
    let checked: Vec<(Scan, DroppedReadings)> = raw
        .into_par_iter()
        .map(|r| {
            let mut d = DroppedReadings::default();
            let s = check(r, sentinel, cfg, &mut d);
            (s, d)
        })
        .collect();
    let mut scans = Vec::with_capacity(checked.len());
    for (s, d) in checked {
        stats.dropped.max_range += d.max_range;
        stats.dropped.non_positive += d.non_positive;
        stats.dropped.non_finite += d.non_finite;
        scans.push(s);
    }
    let d = &stats.dropped;
    stats.valid_points = stats.beams - d.max_range - d.non_positive - d.non_finite;
    if scans.is_empty() {
        return Err(Error::EmptyInput {
            reason: format!(
                "no FLASER or ROBOTLASER1 scans in {} lines (skipped: {})",
                stats.lines,
                describe(&stats.skipped_messages)
            ),
            path: path.to_path_buf(),
        });
    }
    if stats.valid_points == 0 {
        return Err(Error::EmptyInput {
            reason: format!(
                "no valid readings in {} scans: {} beams, {} at max range or sentinel, \
                 {} zero or negative, {} not finite",
                stats.scans, stats.beams, d.max_range, d.non_positive, d.non_finite
            ),
            path: path.to_path_buf(),
        });
    }
    Ok((scans, stats))
}

fn describe(kinds: &std::collections::BTreeMap<String, u64>) -> String {
    if kinds.is_empty() {
        return "nothing".into();
    }
    kinds
        .iter()
        .map(|(k, v)| format!("{v} {k}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Writes `scans` as `FLASER` lines (the registered pose in both pose fields), with
/// no-return and invalid readings written as `no_return_m` (CARMEN's sentinel, e.g.
/// 81.91). A scan whose pose is not finite, or whose beam angles FLASER cannot hold
/// (they are implied by the beam count, [`flaser_angles`]), is an
/// [`std::io::ErrorKind::InvalidData`] error naming the scan, before anything of that
/// scan is written: the log would not load back, or its beams would point elsewhere.
pub fn write_flaser(out: &mut impl Write, scans: &[Scan], no_return_m: f32) -> std::io::Result<()> {
    for (k, s) in scans.iter().enumerate() {
        if let Some((field, v)) = s.world_from_sensor.non_finite() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("scan {k}: pose {field} = {v}, expected finite (not written)"),
            ));
        }
        let (min, inc) = flaser_angles(s.ranges_m.len());
        if (s.angle_min_rad - min).abs() > 1e-6 || (s.angle_increment_rad - inc).abs() > 1e-6 {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!(
                    "scan {k}: {} beams from {:.4} rad every {:.6} rad, which FLASER (beam \
                     angles implied by the count: {min:.4} rad every {inc:.6} rad) cannot \
                     hold; write a .mcap instead",
                    s.ranges_m.len(),
                    s.angle_min_rad,
                    s.angle_increment_rad,
                ),
            ));
        }
        write!(out, "FLASER {}", s.ranges_m.len())?;
        for r in &s.ranges_m {
            let r = if r.is_finite() && *r > 0.0 {
                *r
            } else {
                no_return_m
            };
            write!(out, " {r:.3}")?;
        }
        let p = &s.world_from_sensor;
        writeln!(
            out,
            " {x:.6} {y:.6} {t:.6} {x:.6} {y:.6} {t:.6} {ts:.6} linemap-synth {ts:.6}",
            x = p.x_m,
            y = p.y_m,
            t = p.theta_rad,
            ts = s.stamp_s
        )?;
    }
    Ok(())
}
