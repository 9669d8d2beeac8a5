//! Truth-based evaluation of a line map: figures that over-segmentation cannot game.
//!
//! 001's per-point error rewards maps of many tiny segments. Against known truth walls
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
//! Nearest-segment look-ups use R*-trees over the segments and the points.

use rstar::{RTree, primitives::GeomWithData, primitives::Line as RLine};
use serde::{Deserialize, Serialize};

use crate::geom::{Point2, line_angle_between};
use crate::segment::Segment;

/// Parameters of the truth-based evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalConfig {
    /// Sampling step along truth and extracted segments, metres. Default 0.02.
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
    /// A truth wall counts as observed when this much of it is observed, metres.
    /// Default 0.2.
    pub min_observed_wall_m: f64,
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
    /// Truth walls with at least `min_observed_wall_m` observed.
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
    /// Extracted segments assigned to observed walls, over observed walls.
    pub segments_per_observed_wall: f64,
    /// Largest distance of any extracted sample from the truth, metres.
    pub max_segment_distance_m: f64,
    /// Per truth wall.
    pub walls: Vec<WallCoverage>,
    /// Per extracted segment (in input order), its largest distance from the truth.
    pub segment_max_distance_m: Vec<f64>,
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

/// Sample points along `s`, at the centres of steps of about `step` metres, with the
/// length each stands for.
fn samples(s: &Segment, step: f64) -> (Vec<Point2>, f64) {
    let len = s.length();
    let n = ((len / step).ceil() as usize).max(1);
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

    // Coverage of each truth wall.
    let mut walls = Vec::with_capacity(truth.len());
    for (wi, t) in truth.iter().enumerate() {
        let (pts, w) = samples(t, cfg.sample_step_m);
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
    for s in extracted {
        let (pts, w) = samples(s, cfg.sample_step_m);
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

    let observed: Vec<&WallCoverage> = walls
        .iter()
        .filter(|w| w.observed_m >= cfg.min_observed_wall_m)
        .collect();
    let observed_length: f64 = walls.iter().map(|w| w.observed_m).sum();
    let covered_length: f64 = walls.iter().map(|w| w.covered_m).sum();
    let assigned: usize = observed.iter().map(|w| w.segments).sum();
    TruthEval {
        truth_walls: truth.len(),
        observed_walls: observed.len(),
        observed_length_m: observed_length,
        coverage: if observed_length > 0.0 {
            covered_length / observed_length
        } else {
            0.0
        },
        segments: extracted.len(),
        extracted_length_m: extracted_length,
        precision: if extracted_length > 0.0 {
            precise / extracted_length
        } else {
            0.0
        },
        phantom_length_m: phantom,
        segments_per_observed_wall: if observed.is_empty() {
            0.0
        } else {
            assigned as f64 / observed.len() as f64
        },
        max_segment_distance_m: seg_max.iter().copied().fold(0.0, f64::max),
        walls,
        segment_max_distance_m: seg_max,
    }
}

/// A segment between two points (for truth walls and tests).
pub fn segment_between(a: Point2, b: Point2) -> Segment {
    crate::segment::SegmentJson {
        start: [a.x, a.y],
        end: [b.x, b.y],
        r: None,
        alpha: None,
        support: None,
        cov: None,
        length_m: None,
    }
    .to_segment([[0.0; 2]; 2])
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
