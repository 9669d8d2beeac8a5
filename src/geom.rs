//! Geometry core: points, lines in Hessian normal form, and the total-least-squares
//! line fit with its covariance.
//!
//! The fit follows Lu & Milios as quoted by Sack & Burgard (eq. 1-2):
//!
//! ```text
//! tan 2φ = -2 Σ (x̄ - xᵢ)(ȳ - yᵢ) / Σ ((ȳ - yᵢ)² - (x̄ - xᵢ)²)
//! r      = x̄ cos φ + ȳ sin φ
//! ```
//!
//! Everything is computed from [`Moments`]: the weight sum, the weighted mean and the
//! centred second moments of a point set. Two `Moments` combine exactly in O(1)
//! (Chan et al.'s parallel update), so merging two segments refits the line of the
//! union of their points without revisiting a single point. The same struct takes
//! weights, which is the weighted total-least-squares M-step of EM (Sack & Burgard eq. 8-10).
//!
//! The covariance of (r, α) is the first-order propagation used by Arras & Siegwart
//! (and by Nguyen et al., Nguyen et al.) for isotropic point noise σ²:
//!
//! ```text
//! var α   = σ² / (λ₁ - λ₂)          λ₁ ≥ λ₂ the eigenvalues of the scatter matrix
//! var r   = σ² / n + t̄² var α       t̄ the centroid's coordinate along the line
//! cov r,α = t̄ var α
//! ```
//!
//! σ² is the fit's own residual variance λ₂ / (n - 2), floored at the sensor variance
//! given by the caller, so a perfect synthetic wall does not claim zero uncertainty.

use serde::{Deserialize, Serialize};

/// A point in the world frame, metres.
pub type Point2 = nalgebra::Point2<f64>;
/// A vector in the world frame, metres.
pub type Vector2 = nalgebra::Vector2<f64>;

/// Infinite line `x cos α + y sin α = r` with `r >= 0` and `α` in `(-π, π]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Line {
    /// Distance of the line from the origin, metres (`>= 0`).
    pub r_m: f64,
    /// Angle of the line's normal from the x axis, radians, in `(-π, π]`.
    pub alpha_rad: f64,
}

impl Line {
    /// The line with normal angle `alpha_rad` at signed offset `r_m`, normalised so that
    /// `r_m >= 0` and `alpha_rad` lies in `(-π, π]`.
    pub fn new(r_m: f64, alpha_rad: f64) -> Line {
        let (r, a) = if r_m < 0.0 {
            (-r_m, alpha_rad + std::f64::consts::PI)
        } else {
            (r_m, alpha_rad)
        };
        Line {
            r_m: r,
            alpha_rad: wrap_angle(a),
        }
    }

    /// The line through `p` with unit direction angle `direction_rad`.
    pub fn through(p: Point2, direction_rad: f64) -> Line {
        let alpha = direction_rad + std::f64::consts::FRAC_PI_2;
        Line::new(p.x * alpha.cos() + p.y * alpha.sin(), alpha)
    }

    /// Unit normal `(cos α, sin α)`.
    pub fn normal(&self) -> Vector2 {
        Vector2::new(self.alpha_rad.cos(), self.alpha_rad.sin())
    }

    /// Unit direction along the line, the normal turned by +90 degrees.
    pub fn direction(&self) -> Vector2 {
        Vector2::new(-self.alpha_rad.sin(), self.alpha_rad.cos())
    }

    /// Signed distance of `p` from the line (positive on the side the normal points to).
    pub fn signed_distance(&self, p: &Point2) -> f64 {
        p.x * self.alpha_rad.cos() + p.y * self.alpha_rad.sin() - self.r_m
    }

    /// Distance of `p` from the line, metres.
    pub fn distance(&self, p: &Point2) -> f64 {
        self.signed_distance(p).abs()
    }

    /// Coordinate of `p` along the line's direction (from the foot of the normal).
    pub fn along(&self, p: &Point2) -> f64 {
        self.direction().dot(&p.coords)
    }

    /// The point of the line at coordinate `t` along its direction.
    pub fn point_at(&self, t: f64) -> Point2 {
        Point2::from(self.normal() * self.r_m + self.direction() * t)
    }

    /// Orthogonal projection of `p` onto the line.
    pub fn project(&self, p: &Point2) -> Point2 {
        self.point_at(self.along(p))
    }

    /// Intersection with `other`, or `None` when the two are (nearly) parallel.
    pub fn intersection(&self, other: &Line) -> Option<Point2> {
        let (n1, n2) = (self.normal(), other.normal());
        let det = n1.x * n2.y - n1.y * n2.x;
        if det.abs() < 1e-9 {
            return None;
        }
        let x = (self.r_m * n2.y - other.r_m * n1.y) / det;
        let y = (n1.x * other.r_m - n2.x * self.r_m) / det;
        Some(Point2::new(x, y))
    }
}

/// Axis-aligned bounds `(min, max)` of `points`, `None` when empty.
pub fn bounds(points: &[Point2]) -> Option<(Point2, Point2)> {
    let first = *points.first()?;
    Some(points.iter().fold((first, first), |(lo, hi), p| {
        (
            Point2::new(lo.x.min(p.x), lo.y.min(p.y)),
            Point2::new(hi.x.max(p.x), hi.y.max(p.y)),
        )
    }))
}

/// Wraps an angle to `(-π, π]`.
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    // `%` is exact, and the identity below one turn: skip its slow library call there.
    let mut w = if a.abs() < TAU { a } else { a % TAU };
    if w <= -PI {
        w += TAU;
    } else if w > PI {
        w -= TAU;
    }
    w
}

/// `a` modulo π, in `[0, π)`; without the slow library remainder below two turns.
pub fn mod_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if a.abs() >= TAU {
        return a.rem_euclid(PI);
    }
    let mut w = a;
    while w < 0.0 {
        w += PI;
    }
    while w >= PI {
        w -= PI;
    }
    w
}

/// Smallest angle between two undirected lines, radians in `[0, π/2]`.
pub fn line_angle_between(a_rad: f64, b_rad: f64) -> f64 {
    let d = wrap_angle(a_rad - b_rad).abs();
    if d > std::f64::consts::FRAC_PI_2 {
        std::f64::consts::PI - d
    } else {
        d
    }
}

/// Distance from `p` to the segment `a`-`b`, metres.
pub fn point_segment_distance(p: &Point2, a: &Point2, b: &Point2) -> f64 {
    point_segment_distance_sq(p, a, b).sqrt()
}

/// Squared distance from `p` to the segment `a`-`b`.
pub fn point_segment_distance_sq(p: &Point2, a: &Point2, b: &Point2) -> f64 {
    let ab = b - a;
    let ap = p - a;
    let len_sq = ab.norm_squared();
    let t = if len_sq > 0.0 {
        (ap.dot(&ab) / len_sq).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (ap - ab * t).norm_squared()
}

/// The parameters `[t0, t1]` of the part of the segment `a + t (b - a)`, `0 <= t <= 1`,
/// inside the box `[x0, y0, x1, y1]` (Liang-Barsky); `None` when it misses the box.
pub fn segment_in_box(a: Point2, b: Point2, bx: &[f64; 4]) -> Option<(f64, f64)> {
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-d.x, a.x - bx[0]),
        (d.x, bx[2] - a.x),
        (-d.y, a.y - bx[1]),
        (d.y, bx[3] - a.y),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
            if t0 > t1 {
                return None;
            }
        }
    }
    Some((t0, t1))
}

/// Weighted first and centred second moments of a 2-D point set.
///
/// `weight` is the number of points for unit weights. All sums are centred on the
/// mean, which keeps them exact to rounding for points far from the origin.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Moments {
    /// Sum of weights (the point count for unit weights).
    pub weight: f64,
    /// Weighted mean x, metres.
    pub mean_x: f64,
    /// Weighted mean y, metres.
    pub mean_y: f64,
    /// Σ w (x - x̄)², m².
    pub sxx: f64,
    /// Σ w (x - x̄)(y - ȳ), m².
    pub sxy: f64,
    /// Σ w (y - ȳ)², m².
    pub syy: f64,
}

impl Moments {
    /// Moments of a single point with weight `w`.
    pub fn of_point(p: &Point2, w: f64) -> Moments {
        Moments {
            weight: w,
            mean_x: p.x,
            mean_y: p.y,
            ..Moments::default()
        }
    }

    /// Moments of a set of points with unit weights.
    pub fn of_points<'a>(points: impl IntoIterator<Item = &'a Point2>) -> Moments {
        let mut m = Moments::default();
        for p in points {
            m.push(p, 1.0);
        }
        m
    }

    /// Adds one point with weight `w` (Welford's update).
    pub fn push(&mut self, p: &Point2, w: f64) {
        if w <= 0.0 {
            return;
        }
        let total = self.weight + w;
        let dx = p.x - self.mean_x;
        let dy = p.y - self.mean_y;
        let f = w / total;
        self.mean_x += dx * f;
        self.mean_y += dy * f;
        let g = self.weight * f;
        self.sxx += dx * dx * g;
        self.sxy += dx * dy * g;
        self.syy += dy * dy * g;
        self.weight = total;
    }

    /// Exact moments of the union of two point sets (Chan et al.).
    pub fn combine(&self, other: &Moments) -> Moments {
        if self.weight <= 0.0 {
            return *other;
        }
        if other.weight <= 0.0 {
            return *self;
        }
        let total = self.weight + other.weight;
        let dx = other.mean_x - self.mean_x;
        let dy = other.mean_y - self.mean_y;
        let g = self.weight * other.weight / total;
        Moments {
            weight: total,
            mean_x: self.mean_x + dx * other.weight / total,
            mean_y: self.mean_y + dy * other.weight / total,
            sxx: self.sxx + other.sxx + dx * dx * g,
            sxy: self.sxy + other.sxy + dx * dy * g,
            syy: self.syy + other.syy + dy * dy * g,
        }
    }

    /// The same points with every weight multiplied by `f` (`f >= 0`).
    pub fn scaled(&self, f: f64) -> Moments {
        Moments {
            weight: self.weight * f,
            sxx: self.sxx * f,
            sxy: self.sxy * f,
            syy: self.syy * f,
            ..*self
        }
    }

    /// The centroid.
    pub fn mean(&self) -> Point2 {
        Point2::new(self.mean_x, self.mean_y)
    }

    /// Eigenvalues `(λ₁, λ₂)`, `λ₁ >= λ₂`, of the scatter matrix.
    pub fn eigenvalues(&self) -> (f64, f64) {
        let half_trace = 0.5 * (self.sxx + self.syy);
        let d = (0.25 * (self.sxx - self.syy).powi(2) + self.sxy * self.sxy).sqrt();
        (half_trace + d, (half_trace - d).max(0.0))
    }

    /// Total-least-squares line (Lu & Milios, Sack & Burgard eq. 1-2), or `None` for fewer than two
    /// points' worth of weight or a degenerate (all coincident) set.
    pub fn fit_line(&self) -> Option<Line> {
        if self.weight.is_nan() || self.weight <= 0.0 {
            return None;
        }
        let (l1, _) = self.eigenvalues();
        if l1.is_nan() || l1 <= 0.0 {
            return None;
        }
        // Sack & Burgard eq. 1 with sums centred on the mean: tan 2φ = -2 sxy / (syy - sxx).
        let phi = 0.5 * (-2.0 * self.sxy).atan2(self.syy - self.sxx);
        // Sack & Burgard eq. 2.
        let r = self.mean_x * phi.cos() + self.mean_y * phi.sin();
        Some(Line::new(r, phi))
    }

    /// The line and its (r, α) covariance for point noise at least `sigma_floor_m`.
    pub fn fit(&self, sigma_floor_m: f64) -> Option<LineFit> {
        let line = self.fit_line()?;
        let (l1, l2) = self.eigenvalues();
        let dof = self.weight - 2.0;
        let resid_var = if dof > 0.0 { l2 / dof } else { 0.0 };
        let sigma2 = resid_var.max(sigma_floor_m * sigma_floor_m);
        let spread = (l1 - l2).max(1e-12);
        let var_a = sigma2 / spread;
        let t = line.along(&self.mean());
        let var_r = sigma2 / self.weight + t * t * var_a;
        let cov_ra = t * var_a;
        Some(LineFit {
            line,
            cov: [[var_r, cov_ra], [cov_ra, var_a]],
            rms_residual_m: (l2 / self.weight).sqrt(),
        })
    }
}

/// A fitted line with the covariance of its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineFit {
    /// The fitted line.
    pub line: Line,
    /// Covariance of `(r, α)`: `[[σ_rr, σ_rα], [σ_rα, σ_αα]]`, m² / m·rad / rad².
    pub cov: [[f64; 2]; 2],
    /// Root-mean-square distance of the points from the line, metres.
    pub rms_residual_m: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mod_pi_matches_the_remainder() {
        for i in -2000..2000 {
            let a = i as f64 * 0.0071;
            let want = a.rem_euclid(std::f64::consts::PI);
            assert!(
                (mod_pi(a) - want).abs() < 1e-12,
                "{a}: {} vs {want}",
                mod_pi(a)
            );
        }
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn fit_recovers_a_known_line() {
        // Points on y = 2 (normal +y, r = 2).
        let pts: Vec<Point2> = (0..50).map(|i| Point2::new(i as f64 * 0.1, 2.0)).collect();
        let line = Moments::of_points(&pts).fit_line().unwrap();
        assert!(close(line.r_m, 2.0, 1e-12), "{line:?}");
        assert!(close(line.alpha_rad, std::f64::consts::FRAC_PI_2, 1e-12));
    }

    #[test]
    fn fit_of_oblique_line_matches_eq_1_2() {
        let alpha = 0.7_f64;
        let truth = Line::new(3.0, alpha);
        let pts: Vec<Point2> = (-20..20)
            .map(|i| {
                let n = if i % 2 == 0 { 0.01 } else { -0.01 };
                let p = truth.point_at(i as f64 * 0.05);
                p + truth.normal() * n
            })
            .collect();
        let line = Moments::of_points(&pts).fit_line().unwrap();
        assert!(close(line.r_m, 3.0, 1e-3), "{line:?}");
        assert!(close(line.alpha_rad, alpha, 1e-3), "{line:?}");
    }

    #[test]
    fn negative_offset_is_normalised() {
        let l = Line::new(-1.0, 0.0);
        assert!(close(l.r_m, 1.0, 1e-15));
        assert!(close(l.alpha_rad, std::f64::consts::PI, 1e-15));
        assert!(close(l.distance(&Point2::new(-1.0, 5.0)), 0.0, 1e-12));
    }

    #[test]
    fn combine_equals_fit_of_union() {
        let a: Vec<Point2> = (0..30)
            .map(|i| Point2::new(100.0 + i as f64 * 0.03, 50.0 + (i as f64).sin() * 0.01))
            .collect();
        let b: Vec<Point2> = (0..17)
            .map(|i| Point2::new(101.5 + i as f64 * 0.04, 50.02 + (i as f64).cos() * 0.01))
            .collect();
        let ma = Moments::of_points(&a);
        let mb = Moments::of_points(&b);
        let all = Moments::of_points(a.iter().chain(b.iter()));
        let c = ma.combine(&mb);
        for (x, y) in [
            (c.weight, all.weight),
            (c.mean_x, all.mean_x),
            (c.mean_y, all.mean_y),
            (c.sxx, all.sxx),
            (c.sxy, all.sxy),
            (c.syy, all.syy),
        ] {
            assert!(close(x, y, 1e-9), "{c:?} vs {all:?}");
        }
    }

    #[test]
    fn covariance_shrinks_with_more_points_and_is_symmetric() {
        let mk = |n: usize| {
            let pts: Vec<Point2> = (0..n)
                .map(|i| Point2::new(i as f64 / n as f64, 1.0))
                .collect();
            Moments::of_points(&pts).fit(0.01).unwrap()
        };
        let small = mk(10);
        let big = mk(1000);
        assert!(big.cov[1][1] < small.cov[1][1]);
        assert!(big.cov[0][0] < small.cov[0][0]);
        assert_eq!(small.cov[0][1], small.cov[1][0]);
        // var α for n points uniform on a 1 m wall is σ² / Σ t² ≈ σ² · 12 / n.
        assert!(
            close(big.cov[1][1], 1e-4 * 12.0 / 1000.0, 2e-7),
            "{:?}",
            big.cov
        );
    }

    #[test]
    fn point_segment_distance_handles_ends_and_degenerate() {
        let a = Point2::new(0.0, 0.0);
        let b = Point2::new(1.0, 0.0);
        assert!(close(
            point_segment_distance(&Point2::new(0.5, 2.0), &a, &b),
            2.0,
            1e-12
        ));
        assert!(close(
            point_segment_distance(&Point2::new(2.0, 0.0), &a, &b),
            1.0,
            1e-12
        ));
        assert!(close(
            point_segment_distance(&Point2::new(3.0, 4.0), &a, &a),
            5.0,
            1e-12
        ));
    }

    #[test]
    fn intersection_of_perpendicular_lines() {
        let v = Line::new(2.0, 0.0); // x = 2
        let h = Line::new(3.0, std::f64::consts::FRAC_PI_2); // y = 3
        let p = v.intersection(&h).unwrap();
        assert!(close(p.x, 2.0, 1e-12) && close(p.y, 3.0, 1e-12), "{p:?}");
        assert!(v.intersection(&Line::new(5.0, 0.0)).is_none());
    }
}
