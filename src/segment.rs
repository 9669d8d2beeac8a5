//! Line segments and the line map, the product of every method.

use serde::{Deserialize, Serialize};

use crate::geom::{Line, Moments, Point2, point_segment_distance};

/// One wall segment: a piece of a fitted line between two end points.
#[derive(Debug, Clone, PartialEq)]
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
        })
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
}

impl SegmentJson {
    /// Turns a JSON segment back into a [`Segment`]. The line comes from the end points;
    /// the covariance is kept when given, else set from `default_cov`.
    pub fn to_segment(&self, default_cov: [[f64; 2]; 2]) -> Segment {
        let start = Point2::new(self.start[0], self.start[1]);
        let end = Point2::new(self.end[0], self.end[1]);
        let d = end - start;
        let line = Line::through(start, d.y.atan2(d.x));
        let mut m = Moments::of_point(&start, 1.0);
        m.push(&end, 1.0);
        Segment {
            start,
            end,
            line,
            support: self.support.unwrap_or(0),
            cov: self.cov.unwrap_or(default_cov),
            moments: m,
        }
    }
}

/// A map of wall segments in metres, world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LineMapJson {
    /// Frame of all coordinates (always `"world"`).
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
