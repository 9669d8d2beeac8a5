//! Line segments and the line map, the product of every method.

use serde::{Deserialize, Serialize};

use crate::geom::{Line, Moments, Point2, Vector2, point_segment_distance};

/// The unit of the precision weights of [`Segment::wmoments`], metres: a point whose
/// expected error is this has weight 1.
pub const WEIGHT_UNIT_M: f64 = 0.01;

/// One wall segment: a piece of a fitted line between two end points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// First end point, world frame, metres.
    pub start: Point2,
    /// Second end point, world frame, metres.
    pub end: Point2,
    /// The supporting line.
    pub line: Line,
    /// Number of points that produced the segment (weight sum for EM).
    pub support: u32,
    /// Covariance of `(r, α)` of the line.
    pub cov: [[f64; 2]; 2],
    /// Moments of the supporting points, so segments refit exactly when merged.
    pub moments: Moments,
    /// Where the segment was seen from: the sum, over its supporting points, of the unit
    /// vectors from the point towards the sensor that measured it (world frame; zero when
    /// unknown, as for plain point files). Merging adds them. Its component along a line's
    /// normal tells from which side of the line the segment was seen: the two faces of a
    /// wall are seen from opposite sides, duplicates of one face from the same side.
    pub view: Vector2,
    /// Spread of all the points about the line near the segment (not only its own
    /// supporting points), seen from its side, metres; 0 when not measured. Set by
    /// [`crate::merge::observe`]: under registration blur it is the width of the wall's
    /// band, which the segment's own points may not show.
    pub band_m: f64,
    /// Moments of the points near the segment, each weighted by its expected precision
    /// `u² / σᵢ²` with `σᵢ² = σ_r² + σ_p² + (ρᵢ σ_θ)²` (`ρᵢ` the point's range, `σ_θ` and
    /// `σ_p` the logged poses' heading and position error, `σ_r` the range noise, `u` =
    /// [`WEIGHT_UNIT_M`]), so a far, blurred view weighs little against a near, sharp
    /// one when segments are refitted as one; zero weight when not measured (point files,
    /// or before [`crate::merge::observe`]).
    #[serde(default)]
    pub wmoments: Moments,
    /// How many points `wmoments` holds (their unweighted count).
    #[serde(default)]
    pub wpoints: f64,
    /// The expected error of the segment's position from heading blur, metres: `σ_θ` ×
    /// the median range of its points (a far view's points are sharp, but the whole view
    /// may lie that far beside the wall); 0 when not measured. Set by
    /// [`crate::merge::observe`]; a union takes the count-weighted harmonic mean of its
    /// parts' (it is known as well as its surer part).
    #[serde(default)]
    pub expected_m: f64,
}

impl Segment {
    /// Fits a segment to moments `m`, with end points the extreme projections of
    /// `extent` onto the fitted line. `None` for degenerate moments.
    pub fn fit<'a>(
        m: Moments,
        extent: impl IntoIterator<Item = &'a Point2>,
        sigma_floor_m: f64,
    ) -> Option<Segment> {
        let fit = m.fit(sigma_floor_m)?;
        let line = fit.line;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in extent {
            let t = line.along(p);
            lo = lo.min(t);
            hi = hi.max(t);
        }
        if lo.is_nan() || hi.is_nan() || lo > hi {
            return None;
        }
        Some(Segment {
            start: line.point_at(lo),
            end: line.point_at(hi),
            line,
            support: m.weight.round().max(0.0) as u32,
            cov: fit.cov,
            moments: m,
            view: Vector2::zeros(),
            band_m: 0.0,
            wmoments: Moments::default(),
            wpoints: 0.0,
            expected_m: 0.0,
        })
    }

    /// The precision-weighted moments and their point count ([`Segment::wmoments`]), or
    /// the own points' moments with unit weights when none were measured.
    pub fn weighted(&self) -> (Moments, f64) {
        if self.wmoments.weight > 0.0 && self.wpoints > 0.0 {
            (self.wmoments, self.wpoints)
        } else {
            (self.moments, self.moments.weight)
        }
    }

    /// This segment with `view` set to `support` unit vectors from its midpoint towards
    /// `origin` (a per-scan segment, seen from one sensor position).
    pub fn seen_from_origin(mut self, origin: &Point2) -> Segment {
        let mid = Point2::from((self.start.coords + self.end.coords) * 0.5);
        let d = origin - mid;
        let n = d.norm();
        if n > 0.0 {
            self.view = d * (f64::from(self.support) / n);
        }
        self
    }

    /// The side of `line` this segment was seen from: the mean of its view vectors'
    /// components along `line`'s normal, in `[-1, 1]` (positive: the side the normal
    /// points to; 0 when unknown or seen edge-on).
    pub fn side_of(&self, line: &Line) -> f64 {
        let w = self.moments.weight.max(f64::from(self.support)).max(1.0);
        (self.view.dot(&line.normal()) / w).clamp(-1.0, 1.0)
    }

    /// Residual standard deviation of the supporting points about the line, metres:
    /// `sqrt(λ₂ / (n - 2))` from the moments, at least `floor_m`.
    pub fn spread_m(&self, floor_m: f64) -> f64 {
        let n = self.moments.weight;
        let (_, l2) = self.moments.eigenvalues();
        let s = if n > 2.0 {
            (l2 / (n - 2.0)).sqrt()
        } else {
            0.0
        };
        if s.is_finite() {
            s.max(floor_m)
        } else {
            floor_m
        }
    }

    /// Standard deviation of the line's position at `p` (a point on or near it) from its
    /// `(r, α)` covariance: `var r + t² var α - 2 t cov(r, α)`, `t` the coordinate of `p`
    /// along the line, metres.
    pub fn position_sigma_at(&self, p: &Point2) -> f64 {
        let t = self.line.along(p);
        let v = self.cov[0][0] + t * t * self.cov[1][1] - 2.0 * t * self.cov[0][1];
        if v.is_finite() {
            v.max(0.0).sqrt()
        } else {
            0.0
        }
    }

    /// Length, metres.
    pub fn length(&self) -> f64 {
        (self.end - self.start).norm()
    }

    /// Distance from `p` to the segment, metres.
    pub fn distance(&self, p: &Point2) -> f64 {
        point_segment_distance(p, &self.start, &self.end)
    }

    /// Interval `(lo, hi)` of the segment along its own line's direction.
    pub fn interval(&self) -> (f64, f64) {
        let a = self.line.along(&self.start);
        let b = self.line.along(&self.end);
        (a.min(b), a.max(b))
    }

    /// Interval of the segment's end points projected onto `line`.
    pub fn interval_on(&self, line: &Line) -> (f64, f64) {
        let a = line.along(&self.start);
        let b = line.along(&self.end);
        (a.min(b), a.max(b))
    }

    /// The serialisable form.
    pub fn to_json(&self) -> SegmentJson {
        SegmentJson {
            start: [self.start.x, self.start.y],
            end: [self.end.x, self.end.y],
            r: Some(self.line.r_m),
            alpha: Some(self.line.alpha_rad),
            support: Some(self.support),
            cov: Some(self.cov),
            length_m: Some(self.length()),
            seen_from: (self.view.norm() > 0.0).then(|| {
                let w = self.moments.weight.max(1.0);
                [self.view.x / w, self.view.y / w]
            }),
        }
    }
}

/// A segment as written to and read from map JSON.
///
/// `start` and `end` are required; the other fields are optional on input so hand-drawn
/// truth maps (just end points) load too.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentJson {
    /// First end point `[x, y]`, metres, world frame.
    pub start: [f64; 2],
    /// Second end point `[x, y]`, metres, world frame.
    pub end: [f64; 2],
    /// Line offset from the origin, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r: Option<f64>,
    /// Line normal angle, radians.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha: Option<f64>,
    /// Supporting points.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub support: Option<u32>,
    /// Covariance of `(r, alpha)`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cov: Option<[[f64; 2]; 2]>,
    /// Segment length, metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub length_m: Option<f64>,
    /// Where it was seen from: the mean unit vector from its points towards the sensors
    /// that saw them (length 1 when all saw it from one direction, near 0 when from all
    /// around or edge-on). Absent when unknown.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seen_from: Option<[f64; 2]>,
}

impl SegmentJson {
    /// A segment given by its end points alone (truth walls, tests).
    pub fn from_ends(a: Point2, b: Point2) -> SegmentJson {
        SegmentJson {
            start: [a.x, a.y],
            end: [b.x, b.y],
            r: None,
            alpha: None,
            support: None,
            cov: None,
            length_m: None,
            seen_from: None,
        }
    }

    /// Turns a JSON segment back into a [`Segment`]. The line comes from the end points;
    /// the covariance is kept when given, else set from `default_cov`.
    pub fn to_segment(&self, default_cov: [[f64; 2]; 2]) -> Segment {
        let start = Point2::new(self.start[0], self.start[1]);
        let end = Point2::new(self.end[0], self.end[1]);
        let d = end - start;
        let line = Line::through(start, d.y.atan2(d.x));
        let mut m = Moments::of_point(&start, 1.0);
        m.push(&end, 1.0);
        // Two unit-weight end points stand for the support; the view keeps its mean.
        let view = self
            .seen_from
            .map_or(Vector2::zeros(), |v| Vector2::new(v[0], v[1]) * m.weight);
        Segment {
            start,
            end,
            line,
            support: self.support.unwrap_or(0),
            cov: self.cov.unwrap_or(default_cov),
            moments: m,
            view,
            band_m: 0.0,
            wmoments: Moments::default(),
            wpoints: 0.0,
            expected_m: 0.0,
        }
    }
}

/// A map of wall segments in metres, in the frame [`LineMapJson::frame`] names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LineMapJson {
    /// Frame of all coordinates: `"world"` for CARMEN logs and point files, the
    /// bag's fixed frame (or its odometry frame) for bags.
    #[serde(default = "world")]
    pub frame: String,
    /// Unit of all lengths (always `"m"`).
    #[serde(default = "metres")]
    pub units: String,
    /// Method that produced the map, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<String>,
    /// The segments, sorted.
    pub segments: Vec<SegmentJson>,
}

fn world() -> String {
    "world".into()
}
fn metres() -> String {
    "m".into()
}

/// Sorts segments into the canonical output order: by start x, start y, then length,
/// with each segment's end points ordered so `start` is the lexicographically smaller.
pub fn sort_segments(segments: &mut [Segment]) {
    for s in segments.iter_mut() {
        if (s.end.x, s.end.y) < (s.start.x, s.start.y) {
            std::mem::swap(&mut s.start, &mut s.end);
        }
    }
    segments.sort_by(|a, b| {
        a.start
            .x
            .total_cmp(&b.start.x)
            .then(a.start.y.total_cmp(&b.start.y))
            .then(a.length().total_cmp(&b.length()))
    });
}

/// Total length of `segments`, metres.
pub fn total_length(segments: &[Segment]) -> f64 {
    segments.iter().map(Segment::length).sum()
}

/// A segment between two points (for truth walls and tests).
pub fn segment_between(a: Point2, b: Point2) -> Segment {
    SegmentJson::from_ends(a, b).to_segment([[0.0; 2]; 2])
}
