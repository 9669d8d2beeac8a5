//! The per-scan line extractors compared by Nguyen et al., *A comparison of line
//! extraction algorithms using 2D laser rangefinder for indoor mobile robotics* (2005),
//! and the RANSAC variant of the IST Lisbon landmark-matching paper (*Discussion of the
//! application of several landmark extraction and matching algorithms*), behind one
//! trait, [`ScanExtractor`], each in its own file:
//!
//! | name | file | Nguyen et al. |
//! |---|---|---|
//! | `split-merge` | [`split_merge`] | Algorithm 1, least-squares line per set |
//! | `iepf` | [`split_merge`] | Algorithm 1 with the end-point line (iterative end-point fit) |
//! | `incremental` | [`incremental`] | Algorithm 3 (line tracking), 5 points a step |
//! | `line-regression` | [`line_regression`] | Algorithm 2: windows, fidelity array, clustering |
//! | `ransac` | [`ransac`] | Algorithm 4 |
//! | `ransac-ist` | [`ransac`] | the IST paper's Algorithm 1: samples within D degrees, r^2 >= 0.9 |
//! | `hough` | [`hough`] | Algorithm 5 |
//! | `hough-ist` | [`hough_ist`] | the IST paper's Algorithm 2: local maxima of one coarse accumulator |
//! | `em` | [`em`] | Algorithm 6 |
//!
//! Shared, as in Nguyen et al. s III-G: the clustering at range jumps ([`clusters`],
//! optional: their "+ Clus." rows), the total-least-squares fit with its `(r, alpha)`
//! covariance ([`Segment::fit`]), and the chi-square merge of collinear segments of a scan
//! ([`merge_collinear`], `ValidGate` 2.77) applied to every extractor's output, then
//! `MinNumPoints` (9), `MinLength` (0.4 m) and an rms residual of at most
//! InlierThreshold. Additions to Nguyen et al., each measured in the benchmark:
//! segments whose union is one line within the noise merge even when the gate refuses
//! them ([`Common::union_rms_sigmas`]); a segment must be backed by returns along its
//! whole length, so every extractor's segments are cut where more than a few beams miss
//! the line (a door, an occlusion) and the merge never joins pieces across such a gap
//! ([`gaps`], issue 31). Points are in the sensor frame, in beam order; every randomised extractor takes its random numbers from a seeded generator.
//! [`mod@bench`] scores them against truth lines as Nguyen et al.'s Table I does.

pub mod bench;
pub mod em;
pub mod gaps;
pub mod hough;
pub mod hough_ist;
pub mod incremental;
pub mod line_regression;
pub mod ransac;
pub mod split_merge;

use serde::{Deserialize, Serialize};

use crate::geom::{Moments, Point2, line_angle_between, wrap_angle};

/// Largest direction difference of two segments merged by their union's residual,
/// degrees.
pub const UNION_MAX_ANGLE_DEG: f64 = 2.0;
use crate::rng::SplitMix64;
use crate::segment::Segment;

/// The parameters every extractor shares (Nguyen et al. s IV-A).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Common {
    /// MinNumPoints. Default 9.
    pub min_points: usize,
    /// MinLength, metres. Default 0.4.
    pub min_length_m: f64,
    /// sigma_sensor, metres: the noise floor of the line covariance. Default 0.01.
    pub sigma_m: f64,
    /// InlierThreshold, metres: the largest distance of a point from its line. Default
    /// 0.02.
    pub inlier_m: f64,
    /// Points within this many InlierThresholds of a line that RANSAC, Hough or EM keep
    /// are removed from the set. Default 1: the inliers only, as in Nguyen et al. The
    /// IST paper's 3X (3) took the ends of the neighbouring walls at a shallow bend (at
    /// 12.9 degrees a neighbour stays within 6 cm of the line for 26 cm past the corner;
    /// issue 31); the noise tail it was meant to remove (returns 2-4 cm off a wall) now
    /// forms at most a line beside the wall that the union test merges back into it.
    pub remove_factor: f64,
    /// The gap rule ([`gaps`]): a segment is cut, and two segments are not merged,
    /// where more than this many consecutive beams have no return within `gap_band_m`
    /// of the line. Default 3.
    pub max_gap_beams: usize,
    /// The band of the gap rule, metres. Default 0.04 (2 InlierThresholds).
    pub gap_band_m: f64,
    /// ValidGate: the chi-square gate of the merge (75 % for 2 degrees of freedom).
    /// Default 2.77.
    pub valid_gate: f64,
    /// Two segments within 2 degrees also merge when the TLS line of their union keeps
    /// an rms residual of at most this many `sigma_m`: one wall cut by a door or an
    /// occlusion, whose pieces' lines are too precise for the gate (their covariances
    /// allow 0.2 degrees, they differ by 0.3-0.6 on the simulated office). 0 switches it
    /// off. Default 1.3 (split-and-merge + clustering on the office: FalsePos 3.6 % ->
    /// 2.0 %, TruePos unchanged).
    pub union_rms_sigmas: f64,
    /// Lines whose points lie farther than this from them (rms), metres, are dropped:
    /// Nguyen et al. let only inliers (within InlierThreshold) make a line. Default 0.02.
    pub max_rms_m: f64,
    /// Clustering: a gap between consecutive points larger than `cluster_gap_m` +
    /// `cluster_gap_per_m` x range breaks the scan. Defaults 0.3 and 0.03 (the
    /// incremental method's; Nguyen et al. used "very large values").
    pub cluster_gap_m: f64,
    /// See `cluster_gap_m`.
    pub cluster_gap_per_m: f64,
}

impl Default for Common {
    fn default() -> Self {
        Common {
            min_points: 9,
            min_length_m: 0.4,
            sigma_m: 0.01,
            inlier_m: 0.02,
            remove_factor: 1.0,
            max_gap_beams: 3,
            gap_band_m: 0.04,
            valid_gate: 2.77,
            union_rms_sigmas: 1.3,
            max_rms_m: 0.02,
            cluster_gap_m: 0.3,
            cluster_gap_per_m: 0.03,
        }
    }
}

/// The random numbers of the randomised extractors (RANSAC, EM), seeded.
pub struct Rng(SplitMix64);

impl Rng {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Rng {
        Rng(SplitMix64::new(seed))
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        self.0.below(n)
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        self.0.next_f64()
    }
}

/// A per-scan line extractor.
pub trait ScanExtractor: Send + Sync {
    /// Stable name, as on the command line.
    fn name(&self) -> &'static str;
    /// True when it draws random numbers (its benchmark figures are averaged over seeds).
    fn randomised(&self) -> bool {
        false
    }
    /// Appends the lines of `points` (sensor frame, beam order, one cluster or a whole
    /// scan) to `out`. Each segment is the TLS fit of its points ([`fit`]).
    fn extract(&self, points: &[Point2], common: &Common, rng: &mut Rng, out: &mut Vec<Segment>);
}

/// Every extractor with its default parameters, in Nguyen et al.'s order.
pub fn all() -> Vec<Box<dyn ScanExtractor>> {
    vec![
        Box::new(split_merge::SplitMerge::default()),
        Box::new(split_merge::SplitMerge::iepf()),
        Box::new(incremental::Incremental::default()),
        Box::new(line_regression::LineRegression::default()),
        Box::new(ransac::Ransac::default()),
        Box::new(ransac::RansacIst::default()),
        Box::new(hough::Hough::default()),
        Box::new(hough_ist::HoughIst::default()),
        Box::new(em::Em::default()),
    ]
}

/// The names [`by_name`] knows.
pub fn names() -> Vec<&'static str> {
    all().iter().map(|e| e.name()).collect()
}

/// The extractor called `name`.
pub fn by_name(name: &str) -> Option<Box<dyn ScanExtractor>> {
    all().into_iter().find(|e| e.name() == name)
}

/// The TLS segment of `points` (moments and extent), `None` when degenerate.
pub fn fit(points: &[Point2], common: &Common) -> Option<Segment> {
    let mut m = Moments::default();
    for p in points {
        m.push(p, 1.0);
    }
    Segment::fit(m, points, common.sigma_m)
}

/// The TLS segment of the points `idx` of `points`.
pub fn fit_indices(points: &[Point2], idx: &[usize], common: &Common) -> Option<Segment> {
    let mut m = Moments::default();
    for &i in idx {
        m.push(&points[i], 1.0);
    }
    Segment::fit(m, idx.iter().map(|&i| &points[i]), common.sigma_m)
}

/// Index ranges of the clusters of a scan: breaks at gaps larger than the clustering
/// threshold; clusters of fewer than `min_points` points are dropped (Nguyen et al.
/// s III-G).
pub fn clusters(points: &[Point2], common: &Common) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..=points.len() {
        let boundary = i == points.len() || {
            let gap = (points[i] - points[i - 1]).norm();
            let range = points[i - 1].coords.norm().min(points[i].coords.norm());
            gap > common.cluster_gap_m + common.cluster_gap_per_m * range
        };
        if boundary {
            if i - start >= common.min_points {
                out.push(start..i);
            }
            start = i;
        }
    }
    out
}

/// The chi-square distance of two lines' `(r, alpha)` under their summed covariance.
pub fn chi2(a: &Segment, b: &Segment) -> f64 {
    let dr = a.line.r_m - b.line.r_m;
    let da = wrap_angle(a.line.alpha_rad - b.line.alpha_rad);
    let c = [
        [a.cov[0][0] + b.cov[0][0], a.cov[0][1] + b.cov[0][1]],
        [a.cov[1][0] + b.cov[1][0], a.cov[1][1] + b.cov[1][1]],
    ];
    let det = c[0][0] * c[1][1] - c[0][1] * c[1][0];
    if det <= 0.0 {
        return f64::INFINITY;
    }
    (dr * dr * c[1][1] - 2.0 * dr * da * c[0][1] + da * da * c[0][0]) / det
}

/// Nguyen et al.'s merge: while two segments' lines are within the chi-square gate (or
/// their union is one line within the noise, [`Common::union_rms_sigmas`]) and their
/// union is backed by returns along its whole length ([`gaps`]: no door or occlusion
/// between them) and within the rms limit, the closest pair is replaced by the fit of
/// their points (the moments add exactly), its ends the extreme projections of both.
pub fn merge_collinear(segs: &mut Vec<Segment>, gaps: &gaps::ScanGaps, common: &Common) {
    let union_rms = common.union_rms_sigmas * common.sigma_m;
    // Pairs found across a gap, by their segments' (support, r, alpha): not tried again.
    let mut refused: Vec<[(u32, u64, u64); 2]> = Vec::new();
    let key = |s: &Segment| (s.support, s.line.r_m.to_bits(), s.line.alpha_rad.to_bits());
    loop {
        let mut cand: Vec<(f64, usize, usize)> = Vec::new();
        for i in 0..segs.len() {
            for j in i + 1..segs.len() {
                let mut d = chi2(&segs[i], &segs[j]);
                if d >= common.valid_gate
                    && union_rms > 0.0
                    && line_angle_between(segs[i].line.alpha_rad, segs[j].line.alpha_rad)
                        < UNION_MAX_ANGLE_DEG.to_radians()
                    && segs[i]
                        .moments
                        .combine(&segs[j].moments)
                        .fit(0.0)
                        .is_some_and(|f| f.rms_residual_m <= union_rms)
                {
                    // One line as good as the noise allows: merged, after the pairs the
                    // gate itself accepts.
                    d = common.valid_gate * (1.0 - 1e-9);
                }
                if d < common.valid_gate {
                    cand.push((d, i, j));
                }
            }
        }
        cand.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut merged = false;
        for (_, i, j) in cand {
            let pair = [key(&segs[i]), key(&segs[j])];
            if refused.contains(&pair) {
                continue;
            }
            let m = segs[i].moments.combine(&segs[j].moments);
            let ends = [segs[i].start, segs[i].end, segs[j].start, segs[j].end];
            // A union the rms filter would drop is no merge (it deleted both pieces).
            let Some(u) = Segment::fit(m, &ends, common.sigma_m).filter(|u| {
                u.moments
                    .fit(0.0)
                    .is_some_and(|f| f.rms_residual_m <= common.max_rms_m)
            }) else {
                continue;
            };
            if !gaps.backed(&u, (segs[i].support + segs[j].support) as usize, common) {
                refused.push(pair);
                continue;
            }
            segs[i] = u;
            segs.swap_remove(j);
            merged = true;
            break;
        }
        if !merged {
            return;
        }
    }
}

/// The lines of one scan: `points` in the sensor frame in beam order; with `cluster`,
/// the extractor runs on each cluster, otherwise on the whole scan; each segment is cut
/// at the gaps of its support ([`gaps`]); then the merge and the MinNumPoints /
/// MinLength / rms filter.
pub fn extract_scan(
    extractor: &dyn ScanExtractor,
    points: &[Point2],
    cluster: bool,
    common: &Common,
    rng: &mut Rng,
) -> Vec<Segment> {
    let mut raw = Vec::new();
    if cluster {
        for c in clusters(points, common) {
            extractor.extract(&points[c], common, rng, &mut raw);
        }
    } else if points.len() >= common.min_points {
        extractor.extract(points, common, rng, &mut raw);
    }
    let gaps = gaps::ScanGaps::new(points);
    let mut out = Vec::with_capacity(raw.len());
    for s in raw {
        gaps.cut(s, common, &mut out);
    }
    merge_collinear(&mut out, &gaps, common);
    out.retain(|s| {
        s.support as usize >= common.min_points
            && s.length() >= common.min_length_m
            && s.moments
                .fit(0.0)
                .is_some_and(|f| f.rms_residual_m <= common.max_rms_m)
    });
    out.sort_by(|a, b| {
        (a.line.alpha_rad, a.line.r_m)
            .partial_cmp(&(b.line.alpha_rad, b.line.r_m))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    out
}

/// The returns of a scan in its sensor frame, in beam order.
pub fn scan_points(scan: &crate::scan::Scan) -> Vec<Point2> {
    (0..scan.ranges_m.len())
        .filter(|&i| scan.is_return(i))
        .map(|i| {
            let a = scan.angle_min_rad + i as f64 * scan.angle_increment_rad;
            let r = f64::from(scan.ranges_m[i]);
            Point2::new(r * a.cos(), r * a.sin())
        })
        .collect()
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A scan of a square room of side `side` seen from its centre, 0.5 degree beams over
    /// 360 degrees, range noise `sigma` from `seed`.
    pub(crate) fn square_room(side: f64, sigma: f64, seed: u64) -> Vec<Point2> {
        let mut rng = SplitMix64::new(seed);
        let h = side / 2.0;
        (0..720)
            .map(|i| {
                let a = -std::f64::consts::PI + (i as f64 + 0.25) * 0.5f64.to_radians();
                let (c, s) = (a.cos(), a.sin());
                let t = (h / c.abs()).min(h / s.abs());
                let r = t + sigma * rng.normal();
                Point2::new(r * c, r * s)
            })
            .collect()
    }

    /// A scan of a regular polygon room of `sides` walls of `wall` metres seen from its
    /// centre, 0.5 degree beams over 180 degrees, range noise `sigma` from `seed`; with
    /// the walls, as end points, that the scan sees whole.
    pub(crate) fn polygon_room(
        sides: usize,
        wall: f64,
        sigma: f64,
        seed: u64,
    ) -> (Vec<Point2>, Vec<(Point2, Point2)>) {
        let mut rng = SplitMix64::new(seed);
        let step = std::f64::consts::TAU / sides as f64;
        let radius = wall / (2.0 * (step / 2.0).sin());
        let corner = |k: usize| {
            let a = -std::f64::consts::FRAC_PI_2 + (k as f64 + 0.3) * step;
            Point2::new(radius * a.cos(), radius * a.sin())
        };
        let walls: Vec<(Point2, Point2)> = (0..sides).map(|k| (corner(k), corner(k + 1))).collect();
        let pts = (0..361)
            .filter_map(|i| {
                let a = -std::f64::consts::FRAC_PI_2 + i as f64 * 0.5f64.to_radians();
                let d = Point2::new(a.cos(), a.sin()).coords;
                // The nearest wall the ray meets.
                let t = walls
                    .iter()
                    .filter_map(|(p, q)| {
                        let e = q - p;
                        let den = d.x * e.y - d.y * e.x;
                        if den.abs() < 1e-12 {
                            return None;
                        }
                        let t = (p.x * e.y - p.y * e.x) / den;
                        let u = (p.x * d.y - p.y * d.x) / den;
                        (t > 0.0 && (0.0..=1.0).contains(&u)).then_some(t)
                    })
                    .fold(f64::INFINITY, f64::min);
                t.is_finite()
                    .then(|| Point2::from(d * (t + sigma * rng.normal())))
            })
            .collect();
        // Walls seen whole: both corners in the scan's half plane x >= 0.
        let seen = walls
            .into_iter()
            .filter(|(p, q)| p.x >= 0.0 && q.x >= 0.0)
            .collect();
        (pts, seen)
    }

    /// The walls of `walls` that some segment of `lines` finds: within 3 degrees, both
    /// of its end points within 5 cm of the wall, covering at least half of it.
    pub(crate) fn walls_found(lines: &[Segment], walls: &[(Point2, Point2)]) -> usize {
        walls
            .iter()
            .filter(|(p, q)| {
                let along = (q - p).normalize();
                let alpha = along.y.atan2(along.x) + std::f64::consts::FRAC_PI_2;
                lines.iter().any(|l| {
                    let near = |x: &Point2| crate::geom::point_segment_distance(x, p, q) < 0.05;
                    let t = |x: &Point2| (x - p).dot(&along);
                    let (a, b) = (t(&l.start).min(t(&l.end)), t(&l.start).max(t(&l.end)));
                    let cover = b.min((q - p).norm()) - a.max(0.0);
                    line_angle_between(l.line.alpha_rad, alpha) < 3f64.to_radians()
                        && near(&l.start)
                        && near(&l.end)
                        && cover >= 0.5 * (q - p).norm()
                })
            })
            .count()
    }

    /// Shallow bends (issue 31): rooms of 18, 28 and 36 walls of 0.9 m (bends of 20,
    /// 12.9 and 10 degrees), 5 mm noise. Prints what each extractor finds (the table the
    /// shallow-bends run linked from docs/design/scan-lines.md records):
    /// `cargo test --release --lib shallow_bends_table -- --ignored --nocapture`.
    #[test]
    #[ignore = "a table, run by hand"]
    fn shallow_bends_table() {
        for sides in [18usize, 28, 36] {
            let (pts, walls) = polygon_room(sides, 0.9, 0.005, 1);
            let common = Common::default();
            for e in all() {
                for cluster in [false, true] {
                    let lines = extract_scan(e.as_ref(), &pts, cluster, &common, &mut Rng::new(1));
                    eprintln!(
                        "sides {sides} bend {:.1} {} cluster {cluster}: {} of {} walls, {} lines",
                        360.0 / sides as f64,
                        e.name(),
                        walls_found(&lines, &walls),
                        walls.len(),
                        lines.len()
                    );
                }
            }
        }
    }

    /// Issue 31: at bends of 12.9 and 20 degrees IEPF finds at least 80 % of the walls
    /// in view, each to within 5 cm at both ends. The other extractors do not yet reach
    /// the bound (their segments run past the corner by up to one neighbour's inlier
    /// stretch); the measured counts are in the run docs/design/scan-lines.md links.
    #[test]
    fn iepf_finds_the_walls_at_shallow_bends() {
        for sides in [18usize, 28] {
            let (pts, walls) = polygon_room(sides, 0.9, 0.005, 1);
            let common = Common::default();
            let e = split_merge::SplitMerge::iepf();
            for cluster in [false, true] {
                let lines = extract_scan(&e, &pts, cluster, &common, &mut Rng::new(1));
                let found = walls_found(&lines, &walls);
                assert!(
                    found as f64 >= 0.8 * walls.len() as f64,
                    "{sides} walls, cluster {cluster}: {found} of {} found",
                    walls.len()
                );
            }
        }
    }

    /// Each extractor, with and without clustering, finds the 4 walls of a square room
    /// within 2 cm and 1 degree and nothing else.
    #[test]
    fn every_extractor_finds_the_four_walls_of_a_square_room() {
        let pts = square_room(6.0, 0.01, 3);
        let common = Common::default();
        for e in all() {
            for cluster in [false, true] {
                let lines = extract_scan(e.as_ref(), &pts, cluster, &common, &mut Rng::new(1));
                let brief: Vec<String> = lines
                    .iter()
                    .map(|l| {
                        format!(
                            "r {:.3} a {:.2} n {} len {:.2}",
                            l.line.r_m,
                            l.line.alpha_rad.to_degrees(),
                            l.support,
                            l.length()
                        )
                    })
                    .collect();
                assert_eq!(
                    lines.len(),
                    4,
                    "{} (cluster {cluster}): {brief:#?}",
                    e.name()
                );
                for want in [0.0, 90.0, 180.0, -90.0f64] {
                    let a = want.to_radians();
                    let hit = lines.iter().any(|l| {
                        (l.line.r_m - 3.0).abs() < 0.02
                            && wrap_angle(l.line.alpha_rad - a).abs() < 1f64.to_radians()
                    });
                    assert!(
                        hit,
                        "{} (cluster {cluster}): no wall at {want} deg: {brief:#?}",
                        e.name()
                    );
                }
            }
        }
    }

    /// The merge joins collinear pieces of one wall when the returns between them lie on
    /// the line, and keeps them apart across a door (beams through it hit a wall 2 m
    /// behind) or a stretch of beams without returns, and never joins parallel walls.
    #[test]
    fn merge_joins_collinear_pieces_only_where_returns_back_the_gap() {
        let common = Common::default();
        // 0.5 degree beams from -60 to 60 degrees onto the wall y = 2; beams with
        // |x| < 0.4 at the wall go through a door to y = 4 (or have no return).
        let scan = |door: Option<f64>| -> Vec<Point2> {
            (0..241)
                .filter_map(|i| {
                    let a = (30.0 + 0.5 * i as f64).to_radians();
                    let x = 2.0 / a.tan();
                    match door {
                        Some(y) if x.abs() < 0.4 => Some(Point2::new(y / a.tan(), y)),
                        None if x.abs() < 0.4 => None,
                        _ => Some(Point2::new(x, 2.0)),
                    }
                })
                .collect()
        };
        let piece = |pts: &[Point2], lo: f64, hi: f64| {
            let p: Vec<Point2> = pts
                .iter()
                .copied()
                .filter(|p| p.y == 2.0 && p.x >= lo && p.x <= hi)
                .collect();
            fit(&p, &common).unwrap()
        };
        let wall = scan(Some(2.0));
        for (pts, joined) in [(wall, true), (scan(Some(4.0)), false), (scan(None), false)] {
            let gaps = gaps::ScanGaps::new(&pts);
            let far = fit(&[Point2::new(-2.0, 3.0), Point2::new(2.0, 3.0)], &common).unwrap();
            let mut segs = vec![piece(&pts, -4.0, -0.4), piece(&pts, 0.4, 4.0), far];
            merge_collinear(&mut segs, &gaps, &common);
            assert_eq!(segs.len(), if joined { 2 } else { 3 }, "joined {joined}");
            assert!(
                segs.iter()
                    .all(|s| (s.line.r_m - 2.0).abs() < 1e-9 || s.line.r_m > 2.9)
            );
        }
    }
}
