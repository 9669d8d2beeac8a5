//! Nguyen et al.'s Table I: every extractor, with and without clustering, scored
//! against truth lines.
//!
//! **Truth pieces** of a simulated scan, as a person labelling it would draw them:
//! each return is assigned to the nearest truth wall within 3 cm of it, using the
//! scan's true pose (the simulator's walls are already cut at doors); a wall's returns,
//! in beam order, are cut where more than `max_gap_beams` (3) consecutive beams do not
//! hit it (the wall leaves view behind an occluder or the scan's edge); each stretch of
//! at least MinNumPoints returns over at least MinLength is a truth piece, its ends the
//! projections of its first and last returns onto the wall (Nguyen et al. drew theirs by
//! hand with the same two limits). Two pieces of one line (the sides of a door) are two
//! truth pieces, so a segment bridging the door matches at most one of them. (Until
//! issue 31 the truth was one line per wall line, which could not show bridging.)
//!
//! **Matching** (Nguyen et al. s IV-A): an extracted line and a truth piece's line match
//! when the chi-square distance of their `(r, alpha)` under the summed covariance (the
//! extracted line's own, the truth's `sigma_r = 0.03 m`, `sigma_alpha = 0.03 rad`) is
//! below MatchValidGate 2.77; pairs are taken closest first, each line at most once.
//! TruePos = matches / truth pieces, FalsePos = (extracted - matches) / extracted,
//! sigma_dr and sigma_dalpha the sample standard deviations of the matched pairs'
//! differences. The **segment match** asks for the extent as well: a piece is found when
//! an extracted segment has both end points within 5 cm of it and covers at least half
//! of it ([`segment_match`]); "segment false" is the share of extracted segments that
//! find no piece (a bridged door, a line past a corner).
//!
//! **Speed**: scans per second on one thread over the benchmark's scans, clustering
//! and merge included; randomised extractors are run with seeds 1..=`seeds` and their
//! figures averaged, as Nguyen et al. averaged 10 runs.

use std::time::Instant;

use serde::Serialize;

use super::{Common, Rng, ScanExtractor, extract_scan, scan_points};
use crate::geom::{Line, Point2, point_segment_distance, wrap_angle};
use crate::scan::{Pose2, Scan};
use crate::segment::Segment;
use crate::synth::TruthWall;

/// Truth standard deviations of Nguyen et al.: 3 cm and 0.03 rad.
pub const TRUTH_SIGMA_R_M: f64 = 0.03;
/// See [`TRUTH_SIGMA_R_M`].
pub const TRUTH_SIGMA_ALPHA_RAD: f64 = 0.03;
/// MatchValidGate.
pub const MATCH_GATE: f64 = 2.77;

/// A truth piece: the visible stretch of one wall in one scan, sensor frame.
#[derive(Debug, Clone)]
pub struct TruthPiece {
    /// The wall's line.
    pub line: Line,
    /// One end: the projection of the piece's first return onto the line.
    pub start: Point2,
    /// The other end: the projection of its last return.
    pub end: Point2,
}

impl TruthPiece {
    /// The piece from `a` to `b` on `line` (both projected onto it).
    pub fn new(line: Line, a: &Point2, b: &Point2) -> TruthPiece {
        let at = |p: &Point2| line.point_at(line.along(p));
        TruthPiece {
            start: at(a),
            end: at(b),
            line,
        }
    }
}

/// A scan of the benchmark: its points in the sensor frame and, when known, its truth
/// pieces in the sensor frame.
#[derive(Debug, Clone)]
pub struct BenchScan {
    /// Returns, sensor frame, beam order.
    pub points: Vec<Point2>,
    /// Truth pieces, sensor frame (`None`: no truth, speed and line count only).
    pub truth: Option<Vec<TruthPiece>>,
}

/// `sensor_from_world` applied to a world point.
fn to_sensor(pose: &Pose2, p: &Point2) -> Point2 {
    let (s, c) = pose.theta_rad.sin_cos();
    let (dx, dy) = (p.x - pose.x_m, p.y - pose.y_m);
    Point2::new(c * dx + s * dy, -s * dx + c * dy)
}

/// The truth pieces of `scan` seen from its `true_pose` (see the module docs): the
/// returns of each wall in beam order, cut where more than `common.max_gap_beams`
/// consecutive beams do not hit it.
pub fn truth_pieces(
    scan: &Scan,
    true_pose: &Pose2,
    walls: &[TruthWall],
    common: &Common,
) -> Vec<TruthPiece> {
    let within = 0.03;
    // Per wall, its returns as (beam index, sensor-frame point).
    let mut hits: Vec<Vec<(usize, Point2)>> = vec![Vec::new(); walls.len()];
    let mut at_true = scan.clone();
    at_true.world_from_sensor = *true_pose;
    for i in 0..scan.ranges_m.len() {
        let Some(p) = at_true.endpoint_in_world(i) else {
            continue;
        };
        let best = walls
            .iter()
            .enumerate()
            .map(|(k, w)| (k, w.distance(&p)))
            .filter(|(_, d)| *d <= within)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((k, _)) = best {
            hits[k].push((i, to_sensor(true_pose, &p)));
        }
    }
    let mut pieces = Vec::new();
    for (k, h) in hits.iter().enumerate() {
        let w = &walls[k];
        let (a, b) = (to_sensor(true_pose, &w.start), to_sensor(true_pose, &w.end));
        let d = b - a;
        if d.norm() < 1e-9 {
            continue;
        }
        let line = Line::through(a, d.y.atan2(d.x));
        let mut first = 0;
        for j in 1..=h.len() {
            if j < h.len() && h[j].0 - h[j - 1].0 <= common.max_gap_beams + 1 {
                continue;
            }
            let run = &h[first..j];
            first = j;
            if run.len() < common.min_points {
                continue;
            }
            let (lo, hi) = run
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    let t = line.along(&p.1);
                    (lo.min(t), hi.max(t))
                });
            if hi - lo >= common.min_length_m {
                pieces.push(TruthPiece::new(line, &run[0].1, &run[run.len() - 1].1));
            }
        }
    }
    pieces
}

/// Largest distance of an end point from its truth piece in a segment match, metres.
pub const SEGMENT_MATCH_M: f64 = 0.05;

/// True when `seg` matches `piece` as a segment: both of its end points within
/// [`SEGMENT_MATCH_M`] of the piece, and it covers at least half of the piece (so a
/// fragment does not count).
pub fn segment_match(seg: &Segment, piece: &TruthPiece) -> bool {
    let near = |x: &Point2| point_segment_distance(x, &piece.start, &piece.end) <= SEGMENT_MATCH_M;
    if !(near(&seg.start) && near(&seg.end)) {
        return false;
    }
    let l = &piece.line;
    let (p0, p1) = (l.along(&piece.start), l.along(&piece.end));
    let (s0, s1) = (l.along(&seg.start), l.along(&seg.end));
    let cover = s0.max(s1).min(p0.max(p1)) - s0.min(s1).max(p0.min(p1));
    cover >= 0.5 * (p1 - p0).abs()
}

/// The segment match of a scan: (truth pieces matched, extracted segments that match a
/// piece).
pub fn segment_matches(extracted: &[Segment], truth: &[TruthPiece]) -> (usize, usize) {
    let pieces = truth
        .iter()
        .filter(|p| extracted.iter().any(|s| segment_match(s, p)))
        .count();
    let segs = extracted
        .iter()
        .filter(|s| truth.iter().any(|p| segment_match(s, p)))
        .count();
    (pieces, segs)
}

/// Matched pairs `(extracted, truth)` by chi-square, closest first.
pub fn match_lines(extracted: &[Segment], truth: &[TruthPiece]) -> Vec<(usize, usize, f64, f64)> {
    let mut cand = Vec::new();
    for (i, e) in extracted.iter().enumerate() {
        for (j, t) in truth.iter().map(|p| &p.line).enumerate() {
            let dr = e.line.r_m - t.r_m;
            let da = wrap_angle(e.line.alpha_rad - t.alpha_rad);
            let c = [
                [e.cov[0][0] + TRUTH_SIGMA_R_M.powi(2), e.cov[0][1]],
                [e.cov[1][0], e.cov[1][1] + TRUTH_SIGMA_ALPHA_RAD.powi(2)],
            ];
            let det = c[0][0] * c[1][1] - c[0][1] * c[1][0];
            let d2 = (dr * dr * c[1][1] - 2.0 * dr * da * c[0][1] + da * da * c[0][0]) / det;
            if d2 < MATCH_GATE {
                cand.push((d2, i, j, dr, da));
            }
        }
    }
    cand.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut used_e, mut used_t) = (vec![false; extracted.len()], vec![false; truth.len()]);
    let mut out = Vec::new();
    for (_, i, j, dr, da) in cand {
        if !used_e[i] && !used_t[j] {
            used_e[i] = true;
            used_t[j] = true;
            out.push((i, j, dr, da));
        }
    }
    out
}

/// One row of Table I.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Extractor name, with `+ clus.` when clustered.
    pub algorithm: String,
    /// Scans per second on one thread.
    pub scans_per_s: f64,
    /// Lines extracted over all scans.
    pub lines: f64,
    /// Truth pieces over all scans (0 without truth).
    pub truth_lines: usize,
    /// Matches / truth lines, percent.
    pub true_pos_pct: Option<f64>,
    /// Unmatched share of the extracted lines, percent.
    pub false_pos_pct: Option<f64>,
    /// Segment match: truth pieces with an extracted segment whose end points lie
    /// within 5 cm of the piece ([`segment_match`]), percent.
    pub segment_match_pct: Option<f64>,
    /// Extracted segments that segment-match no truth piece, percent.
    pub segment_false_pct: Option<f64>,
    /// Standard deviation of the matched r differences, cm.
    pub sigma_dr_cm: Option<f64>,
    /// Standard deviation of the matched alpha differences, degrees.
    pub sigma_dalpha_deg: Option<f64>,
}

fn std_dev(v: &[f64]) -> Option<f64> {
    if v.len() < 2 {
        return None;
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    Some((v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt())
}

/// One extractor, with or without clustering, over `scans` with one seed.
fn run_once(
    e: &dyn ScanExtractor,
    scans: &[BenchScan],
    cluster: bool,
    common: &Common,
    seed: u64,
) -> (f64, Vec<Vec<Segment>>) {
    let mut rng = Rng::new(seed);
    let t = Instant::now();
    let lines: Vec<Vec<Segment>> = scans
        .iter()
        .map(|s| extract_scan(e, &s.points, cluster, common, &mut rng))
        .collect();
    (t.elapsed().as_secs_f64(), lines)
}

/// Table I over `scans`: every extractor of `extractors` without and with clustering;
/// randomised ones averaged over seeds `1..=seeds`. Runs on the calling thread.
pub fn table(
    extractors: &[Box<dyn ScanExtractor>],
    scans: &[BenchScan],
    common: &Common,
    seeds: u64,
) -> Vec<Row> {
    let truth_lines: usize = scans
        .iter()
        .filter_map(|s| s.truth.as_ref())
        .map(Vec::len)
        .sum();
    let has_truth = scans.iter().any(|s| s.truth.is_some());
    let mut rows = Vec::new();
    for e in extractors {
        for cluster in [false, true] {
            let runs = if e.randomised() { seeds.max(1) } else { 1 };
            let (mut time, mut lines, mut matches) = (0.0, 0usize, 0usize);
            let (mut seg_pieces, mut seg_good) = (0usize, 0usize);
            let (mut drs, mut das) = (Vec::new(), Vec::new());
            for seed in 1..=runs {
                let (t, out) = run_once(e.as_ref(), scans, cluster, common, seed);
                time += t;
                for (s, l) in scans.iter().zip(&out) {
                    lines += l.len();
                    if let Some(truth) = &s.truth {
                        let (p, g) = segment_matches(l, truth);
                        seg_pieces += p;
                        seg_good += g;
                        for (_, _, dr, da) in match_lines(l, truth) {
                            matches += 1;
                            drs.push(dr);
                            das.push(da);
                        }
                    }
                }
            }
            let k = runs as f64;
            let n_lines = lines as f64 / k;
            rows.push(Row {
                algorithm: format!("{}{}", e.name(), if cluster { " + clus." } else { "" }),
                scans_per_s: scans.len() as f64 * k / time.max(1e-12),
                lines: n_lines,
                truth_lines,
                true_pos_pct: has_truth
                    .then(|| 100.0 * matches as f64 / k / truth_lines.max(1) as f64),
                false_pos_pct: has_truth
                    .then(|| 100.0 * (1.0 - matches as f64 / k / n_lines.max(1e-12))),
                segment_match_pct: has_truth
                    .then(|| 100.0 * seg_pieces as f64 / k / truth_lines.max(1) as f64),
                segment_false_pct: has_truth
                    .then(|| 100.0 * (1.0 - seg_good as f64 / k / n_lines.max(1e-12))),
                sigma_dr_cm: std_dev(&drs).map(|v| v * 100.0),
                sigma_dalpha_deg: std_dev(&das).map(f64::to_degrees),
            });
        }
    }
    rows
}

/// Table I as Markdown.
pub fn markdown(rows: &[Row]) -> String {
    let f = |v: Option<f64>, d: usize| v.map_or("-".to_string(), |x| format!("{x:.d$}"));
    let mut s = String::from(
        "| algorithm | scans/s (1 thread) | lines | TruePos % | FalsePos % | segment match % | segment false % | sigma_dr cm | sigma_dalpha deg |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {:.0} | {:.0} | {} | {} | {} | {} | {} | {} |\n",
            r.algorithm,
            r.scans_per_s,
            r.lines,
            f(r.true_pos_pct, 1),
            f(r.false_pos_pct, 1),
            f(r.segment_match_pct, 1),
            f(r.segment_false_pct, 1),
            f(r.sigma_dr_cm, 2),
            f(r.sigma_dalpha_deg, 2)
        ));
    }
    s
}

/// The benchmark scans of a simulation: every `every`-th scan with its truth lines.
pub fn sim_scans(sim: &crate::synth::Sim, every: usize, common: &Common) -> Vec<BenchScan> {
    sim.scans
        .iter()
        .zip(&sim.true_poses)
        .step_by(every.max(1))
        .map(|(s, pose)| BenchScan {
            points: scan_points(s),
            truth: Some(truth_pieces(s, pose, &sim.truth, common)),
        })
        .collect()
}
