//! Truth-based evaluation of a line map: figures that over-segmentation cannot game.
//!
//! Sack & Burgard's per-point error rewards maps of many tiny segments. Against known truth walls
//! (the simulator's, or any map JSON drawn by hand) we measure instead:
//!
//! - **coverage**: the truth is sampled every `sample_step_m`; a sample is *observed*
//!   when a data point lies within `observed_within_m` (all samples count as observed
//!   when no points are given). Coverage is the fraction of observed samples that have
//!   an extracted segment within `match_distance_m` whose direction differs by at most
//!   `match_angle_deg`.
//! - **precision**: extracted segments are sampled the same way; precision is the
//!   fraction of extracted length within `precision_distance_m` of a truth wall, the
//!   **phantom length** the extracted length farther than `phantom_distance_m`.
//! - **segments per observed wall**: each extracted segment is assigned to the truth
//!   wall that most of its samples match; the count of assigned segments over the number
//!   of observed walls (3 collinear pieces of one wall count 3).
//! - per wall: observed length and coverage; per extracted segment: the largest
//!   distance of its samples from the truth.
//!
//! - **Nguyen et al.'s figures** ([`match_lines`]): TruePos = matches / truth lines, FalsePos =
//!   (extracted - matches) / extracted, with extracted lines matched one-to-one to
//!   truth lines by a chi-square test on `(r, α)` (truth σ_r = 0.03 m, σ_α = 0.03 rad,
//!   gate 2.77), and the unbiased σ of `Δr`, `Δα` over the matches.
//!
//! - **duplicated share** ([`duplicates`], needs no truth): the share of the map's length
//!   that lies beside a longer segment of nearly the same direction, seen from the same
//!   side: a sample of a segment is duplicated when a longer segment (ties: the earlier)
//!   lies within `duplicate_distance_m`, differs in direction by at most
//!   `duplicate_angle_deg`, has the sample's foot inside its extent, and was not seen from
//!   the other side (the two faces of a thick wall are not duplicates). Each duplicated
//!   stretch counts once, on the shorter segment. Segments whose side is unknown (maps of
//!   point files, or maps written before the side was kept) count as same-side, so the
//!   figure is then an upper bound.
//!
//! Nearest-segment look-ups use R*-trees over the segments and the points.

use rstar::{RTree, primitives::GeomWithData, primitives::Line as RLine};
use serde::{Deserialize, Serialize};

use std::path::Path;

use crate::error::{Error, Result};
use crate::geom::{Point2, line_angle_between, wrap_angle};
use crate::segment::{LineMapJson, Segment};

/// Parameters of the truth-based evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    /// Sampling step along truth and extracted segments, metres. Default 0.02. Widened
    /// where a map would need more than 20 million samples (400 km of segments at 2 cm).
    pub sample_step_m: f64,
    /// A truth sample is observed when a data point lies this close, metres. Default 0.03.
    pub observed_within_m: f64,
    /// A truth sample is covered by a segment this close, metres. Default 0.05.
    pub match_distance_m: f64,
    /// ... whose direction differs by at most this much, degrees. Default 10.
    pub match_angle_deg: f64,
    /// Extracted length this close to the truth is precise, metres. Default 0.05.
    pub precision_distance_m: f64,
    /// Extracted length farther than this from the truth is phantom, metres. Default 0.20.
    pub phantom_distance_m: f64,
    /// A truth wall counts as observed when this much of it (or half of a shorter
    /// wall) is observed, metres. Default 0.2.
    pub min_observed_wall_m: f64,
    /// Standard deviation of the truth lines' r in the chi-square match, metres
    /// (Nguyen et al. s4: 0.03). Default 0.03.
    pub truth_sigma_r_m: f64,
    /// Standard deviation of the truth lines' α in the chi-square match, radians
    /// (Nguyen et al. s4: 0.03). Default 0.03.
    pub truth_sigma_alpha_rad: f64,
    /// Chi-square gate of a line match, 2 degrees of freedom (Nguyen et al. s4: 2.77, the 75 %
    /// quantile). Default 2.77.
    pub chi2_gate: f64,
    /// Truth walls shorter than this are left out of coverage, observed walls and
    /// segments per wall (they still count for precision), metres. Default 0 (all walls
    /// count); 0.4 (Nguyen et al.'s MinLength) leaves out what no method of the suite extracts,
    /// such as the 15 cm door jambs of a thick-walled world.
    pub min_wall_length_m: f64,
    /// Two segments this close are duplicates (when parallel and seen from the same
    /// side), metres: the widest registration-blur band of real logs. Default 0.15.
    pub duplicate_distance_m: f64,
    /// ... and when their directions differ by at most this much, degrees. Default 10.
    pub duplicate_angle_deg: f64,
}

impl EvalConfig {
    /// Checks every field: distances, steps and standard deviations > 0 (the wall
    /// length floors >= 0), angles within 0..=90 degrees, the gate > 0.
    pub(crate) fn validate(&self) -> Result<()> {
        for (key, unit, v, zero_ok) in [
            ("sample_step_m", "m", self.sample_step_m, false),
            ("observed_within_m", "m", self.observed_within_m, false),
            ("match_distance_m", "m", self.match_distance_m, false),
            (
                "precision_distance_m",
                "m",
                self.precision_distance_m,
                false,
            ),
            ("phantom_distance_m", "m", self.phantom_distance_m, false),
            ("min_observed_wall_m", "m", self.min_observed_wall_m, true),
            ("truth_sigma_r_m", "m", self.truth_sigma_r_m, false),
            (
                "truth_sigma_alpha_rad",
                "rad",
                self.truth_sigma_alpha_rad,
                false,
            ),
            ("chi2_gate", "chi-square", self.chi2_gate, false),
            ("min_wall_length_m", "m", self.min_wall_length_m, true),
            (
                "duplicate_distance_m",
                "m",
                self.duplicate_distance_m,
                false,
            ),
        ] {
            let ok = v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0));
            if !ok {
                let want = if zero_ok { ">= 0" } else { "> 0" };
                return Err(Error::Config(format!(
                    "eval.{key} must be {want} ({unit}), got {v}"
                )));
            }
        }
        for (key, v) in [
            ("match_angle_deg", self.match_angle_deg),
            ("duplicate_angle_deg", self.duplicate_angle_deg),
        ] {
            if !(v > 0.0 && v <= 90.0) {
                return Err(Error::Config(format!(
                    "eval.{key} must be within (0, 90] (degrees), got {v}"
                )));
            }
        }
        Ok(())
    }
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            sample_step_m: 0.02,
            observed_within_m: 0.03,
            match_distance_m: 0.05,
            match_angle_deg: 10.0,
            precision_distance_m: 0.05,
            phantom_distance_m: 0.20,
            min_observed_wall_m: 0.2,
            truth_sigma_r_m: 0.03,
            truth_sigma_alpha_rad: 0.03,
            chi2_gate: 2.77,
            min_wall_length_m: 0.0,
            duplicate_distance_m: 0.15,
            duplicate_angle_deg: 10.0,
        }
    }
}

/// Coverage of one truth wall.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WallCoverage {
    /// Index of the wall in the truth.
    pub wall: usize,
    /// Length of the wall, metres.
    pub length_m: f64,
    /// Observed length, metres.
    pub observed_m: f64,
    /// Observed length covered by a matching segment, metres.
    pub covered_m: f64,
    /// Extracted segments assigned to this wall.
    pub segments: usize,
}

impl WallCoverage {
    /// `covered_m / observed_m` (1 for unobserved walls).
    pub fn coverage(&self) -> f64 {
        if self.observed_m > 0.0 {
            self.covered_m / self.observed_m
        } else {
            1.0
        }
    }
}

/// The truth-based figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TruthEval {
    /// Truth walls.
    pub truth_walls: usize,
    /// Truth walls with at least `min_observed_wall_m` (or half their length) observed.
    pub observed_walls: usize,
    /// Observed truth length, metres.
    pub observed_length_m: f64,
    /// Fraction of the observed truth length covered.
    pub coverage: f64,
    /// Extracted segments.
    pub segments: usize,
    /// Extracted length, metres.
    pub extracted_length_m: f64,
    /// Fraction of extracted length within `precision_distance_m` of the truth.
    pub precision: f64,
    /// Extracted length farther than `phantom_distance_m` from the truth, metres.
    pub phantom_length_m: f64,
    /// Extracted segments assigned to observed walls, over observed walls; NaN (`null`
    /// in JSON, `-` in tables) when no wall is observed (0 over 0).
    pub segments_per_observed_wall: f64,
    /// Largest distance of any extracted sample from the truth, metres.
    pub max_segment_distance_m: f64,
    /// Per truth wall.
    pub walls: Vec<WallCoverage>,
    /// Per extracted segment (in input order), its largest distance from the truth.
    pub segment_max_distance_m: Vec<f64>,
    /// Nguyen et al.'s line-matching figures.
    pub lines: LineMatchStats,
}

/// How much of a map duplicates itself: see [`duplicates`].
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct DuplicateStats {
    /// Total map length, metres.
    pub length_m: f64,
    /// Length beside a longer same-side segment, metres.
    pub duplicated_m: f64,
    /// `duplicated_m / length_m` (0 for an empty map).
    pub share: f64,
    /// Segments with some duplicated length.
    pub segments_duplicated: usize,
    /// Segments whose side is unknown (counted as same-side).
    pub segments_side_unknown: usize,
}

/// The duplicated share of `segments` (see the module docs).
pub fn duplicates(segments: &[Segment], cfg: &EvalConfig) -> DuplicateStats {
    let tree = segment_tree(segments);
    // Rank: longer first, ties by index.
    let mut order: Vec<usize> = (0..segments.len()).collect();
    order.sort_by(|&a, &b| {
        segments[b]
            .length()
            .total_cmp(&segments[a].length())
            .then(a.cmp(&b))
    });
    let mut rank = vec![0usize; segments.len()];
    for (k, &i) in order.iter().enumerate() {
        rank[i] = k;
    }
    let max_angle = cfg.duplicate_angle_deg.to_radians();
    let d2 = cfg.duplicate_distance_m.powi(2);
    let mut out = DuplicateStats::default();
    let step = sample_step(segments, cfg.sample_step_m);
    for (i, s) in segments.iter().enumerate() {
        let (pts, w) = samples(s, step);
        out.length_m += w * pts.len() as f64;
        if s.view.norm() == 0.0 {
            out.segments_side_unknown += 1;
        }
        let mut dup = 0usize;
        for p in &pts {
            let q = [p.x, p.y];
            let hit = tree.locate_within_distance(q, d2).any(|e| {
                let j = e.data;
                let o = &segments[j];
                if rank[j] >= rank[i]
                    || line_angle_between(o.line.alpha_rad, s.line.alpha_rad) > max_angle
                {
                    return false;
                }
                let (lo, hi) = o.interval();
                let t = o.line.along(p);
                if t < lo || t > hi {
                    return false;
                }
                // Seen from opposite sides of the longer one's line: two faces.
                s.side_of(&o.line) * o.side_of(&o.line) >= 0.0
            });
            dup += usize::from(hit);
        }
        if dup > 0 {
            out.segments_duplicated += 1;
            out.duplicated_m += w * dup as f64;
        }
    }
    out.share = if out.length_m > 0.0 {
        out.duplicated_m / out.length_m
    } else {
        0.0
    };
    out
}

/// One chi-square match of an extracted segment to a truth line.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LineMatch {
    /// Index of the extracted segment.
    pub segment: usize,
    /// Index of the truth line.
    pub truth: usize,
    /// `dᵀ S⁻¹ d`.
    pub chi2: f64,
    /// `r - r_T` (after resolving the `(r, α)` / `(-r, α + π)` ambiguity), metres.
    pub dr_m: f64,
    /// `wrap(α - α_T)` (same), radians.
    pub dalpha_rad: f64,
}

/// Nguyen et al.'s figures (s4): extracted lines matched one-to-one to truth lines
/// by a chi-square test on `(r, α)`.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LineMatchStats {
    /// Truth lines.
    pub truth_lines: usize,
    /// Extracted segments.
    pub extracted: usize,
    /// Matched pairs.
    pub matches: usize,
    /// `matches / truth_lines` (Nguyen et al.'s TruePos).
    pub true_pos: f64,
    /// `(extracted - matches) / extracted` (Nguyen et al.'s FalsePos).
    pub false_pos: f64,
    /// Matches of observed truth walls over observed truth walls (TruePos restricted to
    /// what the data saw; set by [`evaluate_truth`], `None` from [`match_lines`]).
    pub true_pos_observed: Option<f64>,
    /// Unbiased standard deviation of `r - r_T` over the matches, metres (`None` below
    /// two matches).
    pub sigma_dr_m: Option<f64>,
    /// Unbiased standard deviation of `α - α_T` over the matches, radians.
    pub sigma_dalpha_rad: Option<f64>,
    /// Mean of `r - r_T`, metres (`None` without matches).
    pub mean_dr_m: Option<f64>,
    /// Mean of `α - α_T`, radians.
    pub mean_dalpha_rad: Option<f64>,
    /// The matches, by increasing chi-square.
    pub pairs: Vec<LineMatch>,
}

/// The difference `(dr, dα)` of `s`'s line from `t`'s and `s`'s covariance in the same
/// parametrisation, choosing between `(r, α)` and the equivalent `(-r, α + π)` the one
/// whose angle is closer to `t`'s. (Lines through the origin's neighbourhood flip `α` by
/// π for a small change; without this they would never match.)
fn line_difference(s: &Segment, t: &Segment) -> ([f64; 2], [[f64; 2]; 2]) {
    let da = wrap_angle(s.line.alpha_rad - t.line.alpha_rad);
    if da.abs() <= std::f64::consts::FRAC_PI_2 {
        ([s.line.r_m - t.line.r_m, da], s.cov)
    } else {
        // (r, α) -> (-r, α + π): Jacobian diag(-1, 1) flips the cross term.
        let c = s.cov;
        (
            [
                -s.line.r_m - t.line.r_m,
                wrap_angle(s.line.alpha_rad + std::f64::consts::PI - t.line.alpha_rad),
            ],
            [[c[0][0], -c[0][1]], [-c[1][0], c[1][1]]],
        )
    }
}

/// `dᵀ S⁻¹ d` for a 2x2 `S`; infinite when `S` is singular or not finite.
fn mahalanobis2(d: [f64; 2], s: [[f64; 2]; 2]) -> f64 {
    let det = s[0][0] * s[1][1] - s[0][1] * s[1][0];
    if !(det.is_finite() && det > 0.0) {
        return f64::INFINITY;
    }
    let q = d[0] * d[0] * s[1][1] - d[0] * d[1] * (s[0][1] + s[1][0]) + d[1] * d[1] * s[0][0];
    q / det
}

/// Matches extracted segments to truth lines (Nguyen et al. s4):
///
/// 1. for every pair, `d = [r - r_T, wrap(α - α_T)]` (resolving the `(-r, α + π)`
///    ambiguity) and `S = cov_seg + diag(σ_r², σ_α²)`, with the truth's σ from `cfg`;
/// 2. the pair is a candidate when `dᵀ S⁻¹ d <= chi2_gate` and, since a global map has
///    many collinear walls that share one infinite line (Nguyen et al. matched per scan, where
///    this does not arise), when the segment's end points projected onto the truth
///    line overlap the truth segment;
/// 3. candidates are taken greedily by increasing chi-square, each truth line and each
///    segment at most once.
pub fn match_lines(extracted: &[Segment], truth: &[Segment], cfg: &EvalConfig) -> LineMatchStats {
    let sr2 = cfg.truth_sigma_r_m.powi(2);
    let sa2 = cfg.truth_sigma_alpha_rad.powi(2);
    let mut cands: Vec<LineMatch> = Vec::new();
    for (ti, t) in truth.iter().enumerate() {
        let (t_lo, t_hi) = t.interval();
        for (si, s) in extracted.iter().enumerate() {
            let (s_lo, s_hi) = s.interval_on(&t.line);
            if s_hi.min(t_hi) <= s_lo.max(t_lo) {
                continue;
            }
            let (d, c) = line_difference(s, t);
            let cov = [[c[0][0] + sr2, c[0][1]], [c[1][0], c[1][1] + sa2]];
            let chi2 = mahalanobis2(d, cov);
            if chi2 <= cfg.chi2_gate {
                cands.push(LineMatch {
                    segment: si,
                    truth: ti,
                    chi2,
                    dr_m: d[0],
                    dalpha_rad: d[1],
                });
            }
        }
    }
    cands.sort_by(|a, b| {
        a.chi2
            .total_cmp(&b.chi2)
            .then(a.truth.cmp(&b.truth))
            .then(a.segment.cmp(&b.segment))
    });
    let mut truth_used = vec![false; truth.len()];
    let mut seg_used = vec![false; extracted.len()];
    let mut pairs = Vec::new();
    for m in cands {
        if !truth_used[m.truth] && !seg_used[m.segment] {
            truth_used[m.truth] = true;
            seg_used[m.segment] = true;
            pairs.push(m);
        }
    }
    let n = pairs.len();
    let mean = |f: fn(&LineMatch) -> f64| -> Option<f64> {
        (n > 0).then(|| pairs.iter().map(f).sum::<f64>() / n as f64)
    };
    let sd = |f: fn(&LineMatch) -> f64| -> Option<f64> {
        (n > 1).then(|| {
            let m = pairs.iter().map(f).sum::<f64>() / n as f64;
            (pairs.iter().map(|p| (f(p) - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
        })
    };
    LineMatchStats {
        truth_lines: truth.len(),
        extracted: extracted.len(),
        matches: n,
        true_pos: if truth.is_empty() {
            0.0
        } else {
            n as f64 / truth.len() as f64
        },
        false_pos: if extracted.is_empty() {
            0.0
        } else {
            (extracted.len() - n) as f64 / extracted.len() as f64
        },
        true_pos_observed: None,
        sigma_dr_m: sd(|p| p.dr_m),
        sigma_dalpha_rad: sd(|p| p.dalpha_rad),
        mean_dr_m: mean(|p| p.dr_m),
        mean_dalpha_rad: mean(|p| p.dalpha_rad),
        pairs,
    }
}

type SegEntry = GeomWithData<RLine<[f64; 2]>, usize>;

fn segment_tree(segments: &[Segment]) -> RTree<SegEntry> {
    RTree::bulk_load(
        segments
            .iter()
            .enumerate()
            .map(|(i, s)| {
                GeomWithData::new(RLine::new([s.start.x, s.start.y], [s.end.x, s.end.y]), i)
            })
            .collect(),
    )
}

/// Most samples a map is cut into: `sample_step_m` is widened for larger maps (at the
/// default 2 cm, 400 km of segments), so that a tiny file with absurdly long segments
/// cannot take unbounded time or memory.
const MAX_SAMPLES: f64 = 2e7;

/// The sampling step for `segments`: `step`, or wider where their total length would
/// need more than [`MAX_SAMPLES`] samples.
fn sample_step(segments: &[Segment], step: f64) -> f64 {
    let total: f64 = segments.iter().map(Segment::length).sum();
    step.max(total / MAX_SAMPLES)
}

/// Sample points along `s`, at the centres of steps of about `step` metres, with the
/// length each stands for.
fn samples(s: &Segment, step: f64) -> (Vec<Point2>, f64) {
    let len = s.length();
    // `min` keeps the count finite (a step of infinity gives one sample).
    let n = ((len / step).ceil().min(MAX_SAMPLES) as usize).max(1);
    let w = len / n as f64;
    let pts = (0..n)
        .map(|k| s.start + (s.end - s.start) * ((k as f64 + 0.5) / n as f64))
        .collect();
    (pts, w)
}

/// Evaluates `extracted` against `truth`. `points`, when given, decide which parts of
/// the truth were observed.
pub fn evaluate_truth(
    extracted: &[Segment],
    truth: &[Segment],
    points: Option<&[Point2]>,
    cfg: &EvalConfig,
) -> TruthEval {
    let ext_tree = segment_tree(extracted);
    let truth_tree = segment_tree(truth);
    let point_tree: Option<RTree<[f64; 2]>> =
        points.map(|p| RTree::bulk_load(p.iter().map(|q| [q.x, q.y]).collect()));
    let max_angle = cfg.match_angle_deg.to_radians();
    let md2 = cfg.match_distance_m * cfg.match_distance_m;
    let truth_step = sample_step(truth, cfg.sample_step_m);

    // Coverage of each truth wall.
    let mut walls = Vec::with_capacity(truth.len());
    for (wi, t) in truth.iter().enumerate() {
        if t.length() < cfg.min_wall_length_m {
            walls.push(WallCoverage {
                wall: wi,
                length_m: t.length(),
                observed_m: 0.0,
                covered_m: 0.0,
                segments: 0,
            });
            continue;
        }
        let (pts, w) = samples(t, truth_step);
        let mut observed = 0.0;
        let mut covered = 0.0;
        for p in &pts {
            let q = [p.x, p.y];
            let seen = match &point_tree {
                Some(tree) => tree
                    .locate_within_distance(q, cfg.observed_within_m.powi(2))
                    .next()
                    .is_some(),
                None => true,
            };
            if !seen {
                continue;
            }
            observed += w;
            let hit = ext_tree.locate_within_distance(q, md2).any(|e| {
                line_angle_between(extracted[e.data].line.alpha_rad, t.line.alpha_rad) <= max_angle
            });
            if hit {
                covered += w;
            }
        }
        walls.push(WallCoverage {
            wall: wi,
            length_m: t.length(),
            observed_m: observed,
            covered_m: covered,
            segments: 0,
        });
    }

    // Precision, phantom length, and the wall each extracted segment belongs to.
    let mut extracted_length = 0.0;
    let mut precise = 0.0;
    let mut phantom = 0.0;
    let mut seg_max = Vec::with_capacity(extracted.len());
    let extracted_step = sample_step(extracted, cfg.sample_step_m);
    for s in extracted {
        let (pts, w) = samples(s, extracted_step);
        let mut worst: f64 = 0.0;
        let mut votes: Vec<(usize, usize)> = Vec::new();
        for p in &pts {
            let q = [p.x, p.y];
            let d = truth_tree
                .nearest_neighbor(&q)
                .map(|e| rstar::PointDistance::distance_2(e, &q).sqrt())
                .unwrap_or(f64::INFINITY);
            worst = worst.max(d);
            if d <= cfg.precision_distance_m {
                precise += w;
            }
            if d > cfg.phantom_distance_m {
                phantom += w;
            }
            // The matching wall of this sample: the nearest within the match distance
            // and angle.
            let best = truth_tree
                .locate_within_distance(q, md2)
                .filter(|e| {
                    line_angle_between(truth[e.data].line.alpha_rad, s.line.alpha_rad) <= max_angle
                })
                .map(|e| (rstar::PointDistance::distance_2(e, &q), e.data))
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            if let Some((_, wi)) = best {
                match votes.iter_mut().find(|(k, _)| *k == wi) {
                    Some(v) => v.1 += 1,
                    None => votes.push((wi, 1)),
                }
            }
        }
        extracted_length += w * pts.len() as f64;
        seg_max.push(worst);
        // Assigned when most of its samples match one wall.
        if let Some(&(wi, n)) = votes
            .iter()
            .max_by(|a, b| a.1.cmp(&b.1).then(b.0.cmp(&a.0)))
            && 2 * n > pts.len()
        {
            walls[wi].segments += 1;
        }
    }

    let mut lines = match_lines(extracted, truth, cfg);
    // Short walls (a circle's polygon pieces) count when half of them is observed.
    let is_observed = |w: &WallCoverage| {
        w.observed_m > 0.0 && w.observed_m >= cfg.min_observed_wall_m.min(0.5 * w.length_m)
    };
    let n_obs = walls.iter().filter(|w| is_observed(w)).count();
    let matched_obs = lines
        .pairs
        .iter()
        .filter(|p| is_observed(&walls[p.truth]))
        .count();
    lines.true_pos_observed = (n_obs > 0).then(|| matched_obs as f64 / n_obs as f64);
    let observed: Vec<&WallCoverage> = walls.iter().filter(|w| is_observed(w)).collect();
    let observed_length: f64 = walls.iter().map(|w| w.observed_m).sum();
    let covered_length: f64 = walls.iter().map(|w| w.covered_m).sum();
    let assigned: usize = observed.iter().map(|w| w.segments).sum();
    TruthEval {
        truth_walls: truth.len(),
        observed_walls: observed.len(),
        observed_length_m: observed_length,
        coverage: if observed_length > 0.0 {
            (covered_length / observed_length).min(1.0)
        } else {
            0.0
        },
        segments: extracted.len(),
        extracted_length_m: extracted_length,
        // The two sums add the same samples in a different order: clamp their rounding
        // (a perfect map read 1.0000000000000007).
        precision: if extracted_length > 0.0 {
            (precise / extracted_length).min(1.0)
        } else {
            0.0
        },
        phantom_length_m: phantom,
        segments_per_observed_wall: if observed.is_empty() {
            f64::NAN
        } else {
            assigned as f64 / observed.len() as f64
        },
        max_segment_distance_m: seg_max.iter().copied().fold(0.0, f64::max),
        walls,
        segment_max_distance_m: seg_max,
        lines,
    }
}

/// Reads a map JSON file, plain or gzipped ([`LineMapJson`]: a linemap map, the
/// simulator's truth, or any file with `segments` of `start` and `end`) into segments. Segments without a
/// covariance get a zero one. The file is read as an input is ([`crate::io::read_input`]):
/// at most `max_bytes` (`io.max_input_bytes`), after decompression for a gzip, from a
/// file, a pipe or a device alike. Errors name the file, line and column.
pub fn read_line_map(path: &Path, max_bytes: u64) -> Result<(LineMapJson, Vec<Segment>)> {
    // An output set's map is checked against its set's manifest (`crate::output::linked`).
    let bytes = crate::output::read_output(path, max_bytes, "reading map")?;
    let text = String::from_utf8(bytes).map_err(|e| Error::Parse {
        line: 0,
        field: "text".into(),
        reason: format!("not UTF-8: {e}"),
        path: path.to_path_buf(),
    })?;
    let map: LineMapJson = serde_json::from_str(&text).map_err(|e| Error::Parse {
        line: e.line(),
        field: format!("column {}", e.column()),
        reason: format!("not a line map (expected {{\"segments\": [{{\"start\": [x, y], \"end\": [x, y]}}, ...]}}): {e}"),
        path: path.to_path_buf(),
    })?;
    for (i, s) in map.segments.iter().enumerate() {
        if !s.start.iter().chain(&s.end).all(|v| v.is_finite()) {
            return Err(Error::Parse {
                line: 0,
                field: format!("segments[{i}]"),
                reason: "end points must be finite numbers".into(),
                path: path.to_path_buf(),
            });
        }
    }
    let segs = map
        .segments
        .iter()
        .map(|s| s.to_segment([[0.0; 2]; 2]))
        .collect();
    Ok((map, segs))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segment::segment_between;

    fn seg(a: (f64, f64), b: (f64, f64)) -> Segment {
        segment_between(Point2::new(a.0, a.1), Point2::new(b.0, b.1))
    }

    fn room() -> Vec<Segment> {
        vec![
            seg((0.0, 0.0), (5.0, 0.0)),
            seg((5.0, 0.0), (5.0, 4.0)),
            seg((5.0, 4.0), (0.0, 4.0)),
            seg((0.0, 4.0), (0.0, 0.0)),
        ]
    }

    #[test]
    fn truth_as_map_scores_perfectly() {
        let t = room();
        let e = evaluate_truth(&t, &t, None, &EvalConfig::default());
        assert!((e.coverage - 1.0).abs() < 1e-9, "{e:?}");
        assert!((e.precision - 1.0).abs() < 1e-9);
        assert_eq!(e.phantom_length_m, 0.0);
        assert!((e.segments_per_observed_wall - 1.0).abs() < 1e-9);
    }

    /// Shares stay shares: a perfect map with a zero-length segment beside a 2 m one
    /// scored a precision of 1.0000000000000007 (two sums of the same samples in a
    /// different order).
    #[test]
    fn shares_never_exceed_one() {
        let t = vec![seg((0.0, 0.0), (0.0, 0.0)), seg((1.0, 1.0), (3.0, 1.0))];
        let e = evaluate_truth(&t, &t, None, &EvalConfig::default());
        assert!(e.precision <= 1.0 && e.coverage <= 1.0, "{e:?}");
        assert!(e.precision > 0.999 && e.coverage > 0.999, "{e:?}");
    }

    #[test]
    fn shifted_truth_covers_nothing() {
        let t = room();
        let shifted: Vec<Segment> = vec![
            seg((0.0, 0.1), (5.0, 0.1)),
            seg((4.9, 0.0), (4.9, 4.0)),
            seg((5.0, 3.9), (0.0, 3.9)),
            seg((0.1, 4.0), (0.1, 0.0)),
        ];
        let e = evaluate_truth(&shifted, &t, None, &EvalConfig::default());
        // Only the samples near the corners, within 5 cm of the perpendicular walls but
        // at 90 degrees to them, come close; the angle test rejects them.
        assert!(e.coverage < 1e-9, "{}", e.coverage);
    }

    #[test]
    fn phantom_segment_in_empty_corridor_is_counted() {
        let t = room();
        let mut ext = t.clone();
        ext.push(seg((2.0, 2.0), (3.0, 2.0)));
        let e = evaluate_truth(&ext, &t, None, &EvalConfig::default());
        assert!(
            (e.phantom_length_m - 1.0).abs() < 1e-6,
            "{}",
            e.phantom_length_m
        );
        assert!((e.precision - 18.0 / 19.0).abs() < 1e-6);
    }

    #[test]
    fn wall_split_in_three_counts_three_segments() {
        let t = vec![seg((0.0, 0.0), (6.0, 0.0))];
        let ext = vec![
            seg((0.0, 0.0), (2.0, 0.0)),
            seg((2.0, 0.0), (4.0, 0.0)),
            seg((4.0, 0.0), (6.0, 0.0)),
        ];
        let e = evaluate_truth(&ext, &t, None, &EvalConfig::default());
        assert_eq!(e.walls[0].segments, 3);
        assert!((e.segments_per_observed_wall - 3.0).abs() < 1e-9);
        assert!((e.coverage - 1.0).abs() < 1e-9);
    }

    #[test]
    fn unobserved_parts_do_not_count() {
        let t = vec![seg((0.0, 0.0), (4.0, 0.0))];
        // Points only on the first half; the map covers the first half.
        let pts: Vec<Point2> = (0..100)
            .map(|i| Point2::new(i as f64 * 0.02, 0.01))
            .collect();
        let ext = vec![seg((0.0, 0.0), (2.0, 0.0))];
        let e = evaluate_truth(&ext, &t, Some(&pts), &EvalConfig::default());
        assert!(
            (e.observed_length_m - 2.0).abs() < 0.05,
            "{}",
            e.observed_length_m
        );
        assert!(e.coverage > 0.97, "{}", e.coverage);
    }

    #[test]
    fn chi_square_matches_truth_one_to_one() {
        let t = room();
        let e = match_lines(&t, &t, &EvalConfig::default());
        assert_eq!(e.matches, 4);
        assert!((e.true_pos - 1.0).abs() < 1e-12);
        assert_eq!(e.false_pos, 0.0);
        assert!(e.sigma_dr_m.unwrap() < 1e-9);

        // 2 cm off: chi2 = (0.02 / 0.03)^2 = 0.44, a match; 10 cm: 11.1, none.
        let near = vec![seg((0.0, 0.02), (5.0, 0.02))];
        let e = match_lines(&near, &t, &EvalConfig::default());
        assert_eq!(e.matches, 1);
        assert!((e.pairs[0].dr_m - 0.02).abs() < 1e-9, "{:?}", e.pairs);
        let far = vec![seg((0.0, 0.1), (5.0, 0.1))];
        let e = match_lines(&far, &t, &EvalConfig::default());
        assert_eq!(e.matches, 0);
        assert_eq!(e.false_pos, 1.0);
        assert_eq!(e.true_pos, 0.0);
    }

    #[test]
    fn chi_square_resolves_the_r_alpha_ambiguity() {
        // A wall just above the origin and an estimate just below it: alpha differs by
        // pi, but (-r, alpha + pi) is 2 cm from the truth.
        let t = vec![seg((-1.0, 0.01), (1.0, 0.01))];
        let e = vec![seg((-1.0, -0.01), (1.0, -0.01))];
        assert!(line_angle_between(t[0].line.alpha_rad, e[0].line.alpha_rad) < 1e-9);
        assert!(wrap_angle(t[0].line.alpha_rad - e[0].line.alpha_rad).abs() > 3.0);
        let m = match_lines(&e, &t, &EvalConfig::default());
        assert_eq!(m.matches, 1);
        assert!((m.pairs[0].dr_m.abs() - 0.02).abs() < 1e-9);
        assert!(m.pairs[0].dalpha_rad.abs() < 1e-9);
    }

    #[test]
    fn chi_square_needs_overlap_along_the_line() {
        // Two truth walls on one infinite line; the segment lies beside the second.
        let t = vec![seg((0.0, 0.0), (2.0, 0.0)), seg((10.0, 0.0), (12.0, 0.0))];
        let e = vec![seg((10.0, 0.0), (12.0, 0.0))];
        let m = match_lines(&e, &t, &EvalConfig::default());
        assert_eq!(m.matches, 1);
        assert_eq!(m.pairs[0].truth, 1);
        assert!((m.true_pos - 0.5).abs() < 1e-12);
    }

    #[test]
    fn sigma_of_matched_differences_is_unbiased() {
        let t = vec![seg((0.0, 1.0), (5.0, 1.0)), seg((0.0, 3.0), (5.0, 3.0))];
        let e = vec![seg((0.0, 1.01), (5.0, 1.01)), seg((0.0, 2.99), (5.0, 2.99))];
        let m = match_lines(&e, &t, &EvalConfig::default());
        assert_eq!(m.matches, 2);
        // dr = +0.01, -0.01: mean 0, unbiased sd = sqrt(2 * 0.01^2 / 1).
        assert!((m.sigma_dr_m.unwrap() - (2.0f64).sqrt() * 0.01).abs() < 1e-9);
        assert!(m.mean_dr_m.unwrap().abs() < 1e-9);
    }

    #[test]
    fn short_truth_pieces_count_as_observed_walls() {
        // A circle of radius 2 m as 120 pieces of about 0.1 m: each is shorter than
        // min_observed_wall_m but fully observed.
        let n = 120;
        let pt = |k: usize| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            (2.0 * a.cos(), 2.0 * a.sin())
        };
        let t: Vec<Segment> = (0..n).map(|k| seg(pt(k), pt(k + 1))).collect();
        let e = evaluate_truth(&t, &t, None, &EvalConfig::default());
        assert_eq!(e.observed_walls, n);
        assert!((e.segments_per_observed_wall - 1.0).abs() < 1e-9);
        assert_eq!(e.lines.true_pos_observed, Some(1.0));
    }
}
