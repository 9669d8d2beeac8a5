//! The Hough lines of the IST Lisbon landmark paper (*Discussion of the application of
//! several landmark extraction and matching algorithms*, its Algorithm 2 and Table 2):
//! one coarse accumulator, its local maxima above a vote threshold, at most a few lines.
//! Not Nguyen et al.'s iterative Hough ([`super::hough`]), which takes one peak at a
//! time and removes its votes.
//!
//! Parameters, with the paper's Table 2 values as defaults: the `rho` interval
//! `[r_min_m, r_max_m]` = [-5, 5] m in bins of `r_res_m` = 0.12 m, the `phi` interval
//! [0, pi) in bins of `angle_res_deg` = 45 degrees (the paper's pi/4: four rows),
//! `min_votes` = 50 ("minimum number of votes a line must have") and `max_lines` = 5.
//!
//! 1. Every point votes, in each `phi` row, for the `rho` bin of `x cos phi + y sin phi`
//!    (Algorithm 2, lines 2-7). Points whose `rho` falls outside the interval do not vote
//!    in that row.
//! 2. The local maxima of the accumulator with at least `min_votes` votes (line 9): a
//!    cell is one when no neighbour of its 8 has more votes (among equal neighbours the
//!    first in the accumulator's order). The rows wrap: beyond `phi` = pi lies `phi` = 0
//!    with `rho` negated.
//! 3. The `max_lines` maxima with the most votes, strongest first, give the lines
//!    (line 10).
//!
//! Departures from the paper, each needed to use its lines as this crate's landmarks:
//! - *Votes, not a normalised accumulator.* Algorithm 2 normalises the accumulator by
//!   its maximum (line 8) and then compares it with `t`, which Table 2 gives as 50 votes;
//!   a normalised cell never exceeds 1, so the threshold is applied to the votes, as the
//!   table describes it.
//! - *Refined lines, with extents.* The paper's lines are the cells' centres (`rho` to
//!   0.12 m, `phi` to 45 degrees) and have no ends. Here each maximum, strongest first,
//!   takes the points that voted for its cell and are still free, fits their total
//!   least-squares line, then refits three times to the free points within
//!   InlierThreshold ([`Common::inlier_m`]) of the last fit; the result is a
//!   [`Segment`] with the `(r, alpha)` covariance and end points every per-scan extractor
//!   returns, and is dropped with fewer than MinNumPoints inliers. The points within
//!   `remove_factor` InlierThresholds of a kept line are no longer free, so two maxima
//!   of one wall (a wall between two rows peaks in both) give one line, as
//!   [`Common::remove_factor`] does for RANSAC and Hough.
//! - *The shared filters.* As for every extractor of [`super`], the lines then pass the
//!   collinear merge, MinNumPoints, MinLength and the rms residual limit in
//!   [`super::extract_scan`]; with clustering (FastSLAM's use) the algorithm runs on
//!   each cluster, so `max_lines` and `min_votes` apply per cluster.
//! - *Points, not an image.* The paper rasterises the scan ("edge points" of an image
//!   `I`); the points vote directly here.
//!
//! What to expect: with four rows of 45 degrees, a wall whose normal lies between rows
//! spreads its votes over many `rho` bins (at 12 degrees from a row, a 0.12 m bin holds
//! 0.58 m of it), so 50 votes are reached only by walls near a row's angle or seen
//! densely; and nothing beyond 5 m of the sensor is found. These are the paper's
//! settings for a short-range sensor; `linemap scanbench` shows how they do on a log.

use super::{Common, Rng, ScanExtractor, fit_indices};
use crate::geom::{Line, Point2};
use crate::segment::Segment;

/// The IST paper's Hough lines (Algorithm 2).
#[derive(Debug, Clone)]
pub struct HoughIst {
    /// Lower end of the `rho` interval, metres. Default -5 (the paper's Table 2).
    pub r_min_m: f64,
    /// Upper end of the `rho` interval, metres. Default 5 (Table 2).
    pub r_max_m: f64,
    /// `rho` bin, metres. Default 0.12 (Table 2's Delta rho).
    pub r_res_m: f64,
    /// `phi` bin over [0, 180) degrees. Default 45 (Table 2's Delta phi, pi/4).
    pub angle_res_deg: f64,
    /// Fewest votes of a line. Default 50 (Table 2's t).
    pub min_votes: u32,
    /// Most lines. Default 5 (Table 2's "lines max").
    pub max_lines: usize,
}

impl Default for HoughIst {
    fn default() -> Self {
        HoughIst {
            r_min_m: -5.0,
            r_max_m: 5.0,
            r_res_m: 0.12,
            angle_res_deg: 45.0,
            min_votes: 50,
            max_lines: 5,
        }
    }
}

/// Refits of a maximum's line to the free points near it (departures, module docs).
const REFITS: usize = 3;

impl HoughIst {
    /// The accumulator's shape: `(phi rows, rho bins)`.
    fn shape(&self) -> (usize, usize) {
        let n_a = (180.0 / self.angle_res_deg).round().max(1.0) as usize;
        let n_r = ((self.r_max_m - self.r_min_m) / self.r_res_m)
            .ceil()
            .max(1.0) as usize;
        (n_a, n_r)
    }

    /// `(cos, sin)` of row `a`'s angle.
    fn trig(&self, a: usize) -> (f64, f64) {
        let (s, c) = (a as f64 * self.angle_res_deg).to_radians().sin_cos();
        (c, s)
    }

    /// The `rho` bin of signed distance `rho`, if inside the interval.
    fn bin(&self, rho: f64, n_r: usize) -> Option<usize> {
        let b = ((rho - self.r_min_m) / self.r_res_m).floor();
        (b >= 0.0 && (b as usize) < n_r).then_some(b as usize)
    }

    /// Steps 1-3: the accumulator of `pts` and its strongest local maxima, `(row, bin,
    /// votes)`, strongest first (the earlier cell among equals), at most `max_lines`.
    fn maxima(&self, pts: &[Point2]) -> Vec<(usize, usize, u32)> {
        let (n_a, n_r) = self.shape();
        let mut acc = vec![0u32; n_a * n_r];
        for p in pts {
            for a in 0..n_a {
                let (c, s) = self.trig(a);
                if let Some(b) = self.bin(p.x * c + p.y * s, n_r) {
                    acc[a * n_r + b] += 1;
                }
            }
        }
        // The cell at row `a` (may be -1 or n_a: wrapped, rho negated) and bin `b`.
        let cell = |a: isize, b: usize| -> Option<usize> {
            let (row, b) = if a < 0 || a >= n_a as isize {
                let rho = self.r_min_m + (b as f64 + 0.5) * self.r_res_m;
                (a.rem_euclid(n_a as isize) as usize, self.bin(-rho, n_r)?)
            } else {
                (a as usize, b)
            };
            Some(row * n_r + b)
        };
        let mut out = Vec::new();
        for a in 0..n_a {
            for b in 0..n_r {
                let k = a * n_r + b;
                let v = acc[k];
                if v < self.min_votes {
                    continue;
                }
                let mut is_max = true;
                'n: for da in -1isize..=1 {
                    for db in -1isize..=1 {
                        if da == 0 && db == 0 {
                            continue;
                        }
                        let nb = b as isize + db;
                        if nb < 0 || nb >= n_r as isize {
                            continue;
                        }
                        let Some(j) = cell(a as isize + da, nb as usize) else {
                            continue;
                        };
                        if j != k && (acc[j] > v || (acc[j] == v && j < k)) {
                            is_max = false;
                            break 'n;
                        }
                    }
                }
                if is_max {
                    out.push((a, b, v));
                }
            }
        }
        out.sort_by(|x, y| y.2.cmp(&x.2).then((x.0, x.1).cmp(&(y.0, y.1))));
        out.truncate(self.max_lines);
        out
    }
}

impl ScanExtractor for HoughIst {
    fn name(&self) -> &'static str {
        "hough-ist"
    }

    fn extract(&self, pts: &[Point2], common: &Common, _: &mut Rng, out: &mut Vec<Segment>) {
        let (_, n_r) = self.shape();
        let mut live: Vec<usize> = (0..pts.len()).collect();
        for (a, b, _) in self.maxima(pts) {
            // The free points that voted for this cell.
            let (c, s) = self.trig(a);
            let mut inliers: Vec<usize> = live
                .iter()
                .copied()
                .filter(|&i| self.bin(pts[i].x * c + pts[i].y * s, n_r) == Some(b))
                .collect();
            let mut seg = None;
            for _ in 0..=REFITS {
                if inliers.len() < common.min_points {
                    seg = None;
                    break;
                }
                let Some(fit) = fit_indices(pts, &inliers, common) else {
                    seg = None;
                    break;
                };
                inliers = super::ransac::within(pts, &live, &fit.line, common.inlier_m);
                seg = Some(fit);
            }
            let Some(seg) = seg.filter(|_| inliers.len() >= common.min_points) else {
                continue;
            };
            let line: Line = seg.line;
            let gone =
                super::ransac::within(pts, &live, &line, common.remove_factor * common.inlier_m);
            out.push(seg);
            super::ransac::remove(&mut live, &gone);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::wrap_angle;
    use crate::rng::SplitMix64;

    /// A room corner seen from inside, rotated by `turn_deg`: the walls `x = 2.5` (y from
    /// -3 to 2) and `y = 2` (x from -3 to 2.5) of the unrotated room, 0.5 degree beams
    /// over 180 degrees from -45 degrees, 1 cm range noise. Returns the points and the
    /// walls' `(r, alpha)`.
    fn corner(turn_deg: f64, seed: u64) -> (Vec<Point2>, [(f64, f64); 2]) {
        let mut rng = SplitMix64::new(seed);
        let t = turn_deg.to_radians();
        let pts = (0..360)
            .filter_map(|i| {
                // The beam in the room's frame.
                let a = (-45.0 + 0.5 * f64::from(i)).to_radians();
                let (s, c) = a.sin_cos();
                let tx = if c > 1e-9 { 2.5 / c } else { f64::INFINITY };
                let ty = if s > 1e-9 { 2.0 / s } else { f64::INFINITY };
                let r = tx.min(ty);
                let hit = Point2::new(r * c, r * s);
                let inside = hit.x >= -3.0 && hit.y >= -3.0;
                let r = r + 0.01 * rng.normal();
                // Turned into the sensor frame.
                inside.then(|| Point2::new(r * (a + t).cos(), r * (a + t).sin()))
            })
            .collect();
        (
            pts,
            [(2.5, t), (2.0, wrap_angle(std::f64::consts::FRAC_PI_2 + t))],
        )
    }

    fn found(lines: &[Segment], (r, a): (f64, f64)) -> bool {
        lines.iter().any(|l| {
            (l.line.r_m - r).abs() < 0.02
                && wrap_angle(l.line.alpha_rad - a).abs() < 1f64.to_radians()
        })
    }

    /// A room corner whose walls lie along two of the accumulator's rows: both walls,
    /// within 2 cm and a degree, and nothing else; with or without clustering.
    #[test]
    fn finds_both_walls_of_a_room_corner() {
        let common = Common::default();
        let (pts, walls) = corner(0.0, 1);
        for cluster in [false, true] {
            let lines = super::super::extract_scan(
                &HoughIst::default(),
                &pts,
                cluster,
                &common,
                &mut Rng::new(1),
            );
            assert_eq!(lines.len(), 2, "cluster {cluster}: {lines:?}");
            for w in walls {
                assert!(
                    found(&lines, w),
                    "cluster {cluster}: {w:?} not in {lines:?}"
                );
            }
        }
    }

    /// The same corner turned by 12 degrees, off the rows. With the paper's four rows
    /// each wall spreads over 0.9 m of `rho` (7-8 bins of about 25 votes), so no cell
    /// reaches 50 votes and nothing is found (module docs, *What to expect*); with rows
    /// every 5 degrees the peaks' cells (at 10 and 100 degrees) hold most of each wall,
    /// and the refit lands on the walls, 2 degrees from the cells.
    #[test]
    fn refits_walls_between_the_rows() {
        let (pts, walls) = corner(12.0, 2);
        let run = |h: &HoughIst| {
            super::super::extract_scan(h, &pts, true, &Common::default(), &mut Rng::new(1))
        };
        let paper = run(&HoughIst::default());
        assert!(paper.is_empty(), "{paper:?}");
        let fine = run(&HoughIst {
            angle_res_deg: 5.0,
            ..HoughIst::default()
        });
        assert_eq!(fine.len(), 2, "{fine:?}");
        for w in walls {
            assert!(found(&fine, w), "{w:?} not in {fine:?}");
        }
    }

    /// The accumulator: local maxima only, at least `min_votes`, at most `max_lines`,
    /// strongest first.
    #[test]
    fn maxima_are_local_thresholded_and_capped() {
        let (pts, _) = corner(0.0, 3);
        let h = HoughIst::default();
        let m = h.maxima(&pts);
        assert!(m.len() >= 2 && m.len() <= h.max_lines, "{m:?}");
        assert!(m.windows(2).all(|w| w[0].2 >= w[1].2), "{m:?}");
        assert!(m.iter().all(|x| x.2 >= h.min_votes), "{m:?}");
        // The two strongest are the walls: row 0 (phi 0, rho 2.5) and row 2 (phi 90, rho 2).
        let rho = |b: usize| h.r_min_m + (b as f64 + 0.5) * h.r_res_m;
        assert_eq!((m[0].0, m[1].0).min((m[1].0, m[0].0)), (0, 2), "{m:?}");
        for &(a, b, _) in &m[..2] {
            let want = if a == 0 { 2.5 } else { 2.0 };
            assert!((rho(b) - want).abs() <= h.r_res_m, "{m:?}");
        }
        let strict = HoughIst {
            min_votes: 10_000,
            ..HoughIst::default()
        };
        assert!(strict.maxima(&pts).is_empty());
        let one = HoughIst {
            max_lines: 1,
            ..HoughIst::default()
        };
        assert_eq!(one.maxima(&pts), m[..1].to_vec());
    }
}
