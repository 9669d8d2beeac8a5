//! Points that lie in one small square (and, for the offline method, have normals in one
//! sector), taken as one weighted point by the offline method and EM.
//!
//! A global map holds each wall many times over (fr079: 1.6 M points for about 1.5 km of
//! wall), and the methods' costs (the offline search's band queries, sorts and vote
//! removals; EM's E-steps) grow with the points, not with the walls. A group stands at its
//! members' centroid, weighted by their count; each method keeps its members (the offline
//! method) or their exact moments (EM) for what must be exact: fits, covariances, end
//! points and supports.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::geom::{Point2, mod_pi};

/// The points of a map in groups.
pub(crate) struct Groups {
    /// Each group's centroid, world frame.
    pub points: Vec<Point2>,
    /// Each group's point count.
    pub weights: Vec<u32>,
    /// Each group's normal angle (the axial mean of its members'), radians; `None` for a
    /// group of points without a reliable normal.
    pub normals: Vec<Option<f64>>,
    /// `start[g]..start[g + 1]` indexes `members` for group `g`.
    start: Vec<u32>,
    /// Point indices, group by group, ascending within a group.
    members: Vec<u32>,
}

impl Groups {
    /// Groups `points` (inside the box `bounds`) by `cell_m` squares and by the
    /// `sector_rad` sector of their normal angle (`normals[i]`, modulo π; points without
    /// one form their own groups). `cell_m` 0 makes every point its own group. Groups are
    /// in cell order, members ascending. `setting` names the setting behind `cell_m` in
    /// the error for a key wider than 64 bits.
    pub fn new(
        points: &[Point2],
        normals: &[Option<f64>],
        bounds: (Point2, Point2),
        cell_m: f64,
        sector_rad: f64,
        setting: &'static str,
    ) -> Result<Groups> {
        let n = points.len();
        if cell_m <= 0.0 || n == 0 {
            return Ok(Groups {
                points: points.to_vec(),
                weights: vec![1; n],
                normals: normals.to_vec(),
                start: (0..=n as u32).collect(),
                members: (0..n as u32).collect(),
            });
        }
        let (lo, hi) = bounds;
        // Cell coordinates are truncated quotients: points lie at or above `lo`.
        let cell = |v: f64, o: f64| ((v - o) / cell_m).max(0.0) as u64;
        let sectors = (std::f64::consts::PI / sector_rad.max(1e-6))
            .ceil()
            .min(65_535.0) as u64;
        let bits = |max: u64| u64::BITS - max.leading_zeros();
        // The code of a point without a normal is `sectors`.
        let (bx, by, bc) = (
            bits(cell(hi.x, lo.x)),
            bits(cell(hi.y, lo.y)),
            bits(sectors),
        );
        if bx + by + bc > 64 {
            return Err(Error::Limit {
                what: "point-group key bits",
                got: u64::from(bx + by + bc),
                limit: 64,
                setting,
            });
        }
        let key = |p: &Point2, a: &Option<f64>| {
            let code = match a {
                Some(a) => {
                    ((mod_pi(*a) / std::f64::consts::PI * sectors as f64) as u64).min(sectors - 1)
                }
                None => sectors,
            };
            (cell(p.x, lo.x) << (by + bc)) | (cell(p.y, lo.y) << bc) | code
        };
        // Sorted (key, point index) pairs; packed into one integer when they fit, which
        // halves what the sort moves.
        let bi = bits(n as u64 - 1);
        let sorted: Vec<(u64, u32)> = if bx + by + bc + bi <= 64 {
            let mut packed: Vec<u64> = points
                .par_iter()
                .zip(normals)
                .enumerate()
                .map(|(i, (p, a))| (key(p, a) << bi) | i as u64)
                .collect();
            packed.par_sort_unstable();
            let mask = (1u64 << bi) - 1;
            packed
                .par_iter()
                .map(|&v| (v >> bi, (v & mask) as u32))
                .collect()
        } else {
            let mut pairs: Vec<(u64, u32)> = points
                .par_iter()
                .zip(normals)
                .enumerate()
                .map(|(i, (p, a))| (key(p, a), i as u32))
                .collect();
            pairs.par_sort_unstable();
            pairs
        };
        let mut start = vec![0u32];
        for i in 1..=n {
            if i == n || sorted[i].0 != sorted[i - 1].0 {
                start.push(i as u32);
            }
        }
        let members: Vec<u32> = sorted.par_iter().map(|&(_, i)| i).collect();
        drop(sorted);
        let summaries: Vec<(Point2, Option<f64>)> = start
            .par_windows(2)
            .map(|w| summarise(points, normals, &members[w[0] as usize..w[1] as usize]))
            .collect();
        Ok(Groups {
            points: summaries.iter().map(|s| s.0).collect(),
            weights: start.windows(2).map(|w| w[1] - w[0]).collect(),
            normals: summaries.iter().map(|s| s.1).collect(),
            start,
            members,
        })
    }

    /// Number of groups.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// The point indices of group `g`, ascending.
    pub fn members(&self, g: usize) -> &[u32] {
        &self.members[self.start[g] as usize..self.start[g + 1] as usize]
    }
}

/// The centroid of the points `group` and the mean of their normals, if they have
/// them.
fn summarise(points: &[Point2], normals: &[Option<f64>], group: &[u32]) -> (Point2, Option<f64>) {
    let first = group[0] as usize;
    let f = points[first];
    let a0 = normals[first];
    let (mut sx, mut sy, mut sa) = (0.0, 0.0, 0.0);
    for &i in group {
        let p = &points[i as usize];
        // Offsets from the first member: no loss far from the origin.
        sx += p.x - f.x;
        sy += p.y - f.y;
        if let (Some(a0), Some(a)) = (a0, normals[i as usize]) {
            // Normals are directions modulo π, and a group's lie in one sector: the
            // difference to the first member's, taken into [-π/2, π/2), is exact.
            sa += mod_pi(a - a0 + std::f64::consts::FRAC_PI_2) - std::f64::consts::FRAC_PI_2;
        }
    }
    let n = group.len() as f64;
    (
        Point2::new(f.x + sx / n, f.y + sy / n),
        a0.map(|a0| a0 + sa / n),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_group_by_cell_and_normal_sector() {
        let pts = [
            Point2::new(0.001, 0.001),
            Point2::new(0.5, 0.5),
            Point2::new(0.003, 0.009),
            Point2::new(0.004, 0.002),
            Point2::new(0.505, 0.501),
        ];
        // 10° sectors: the first and third normals share one (modulo π they are the
        // same), the fourth is in another.
        let d = std::f64::consts::PI / 180.0;
        let normals = [Some(1.0 * d), None, Some(181.0 * d), Some(45.0 * d), None];
        let bounds = (Point2::new(0.0, 0.0), Point2::new(0.505, 0.501));
        let g = Groups::new(&pts, &normals, bounds, 0.01, 10.0 * d, "cell").unwrap();
        // In cell order: both of cell (0, 0) first, then cell (50, 50).
        assert_eq!(g.len(), 3);
        assert_eq!(g.members(0), &[0, 2]);
        assert_eq!(g.members(1), &[3]);
        assert_eq!(g.members(2), &[1, 4]);
        assert_eq!(g.weights, vec![2, 1, 2]);
        assert!((g.points[0] - Point2::new(0.002, 0.005)).norm() < 1e-12);
        assert!(
            (g.normals[0].unwrap() - 1.0 * d).abs() < 1e-9,
            "{:?}",
            g.normals[0]
        );
        assert!((g.normals[1].unwrap() - 45.0 * d).abs() < 1e-12);
        assert_eq!(g.normals[2], None);
        assert!((g.points[2] - Point2::new(0.5025, 0.5005)).norm() < 1e-12);

        let alone = Groups::new(&pts, &normals, bounds, 0.0, 10.0 * d, "cell").unwrap();
        assert_eq!(alone.len(), 5);
        assert_eq!(alone.members(4), &[4]);
    }

    #[test]
    fn a_key_too_wide_is_an_error_not_a_wrap() {
        let pts = [Point2::new(0.0, 0.0), Point2::new(1.0e6, 1.0e6)];
        let bounds = (pts[0], pts[1]);
        // 2^40 cells a side: 80 bits of cell key.
        let err = Groups::new(&pts, &[None, None], bounds, 1e-6, 0.3, "cell").err();
        assert!(
            matches!(err, Some(Error::Limit { setting, .. }) if setting == "cell"),
            "{err:?}"
        );
        // At 1 cm it fits.
        assert_eq!(
            Groups::new(&pts, &[None, None], bounds, 0.01, 0.3, "cell")
                .unwrap()
                .len(),
            2
        );
    }
}
