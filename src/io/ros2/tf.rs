//! Planar transforms: compose and invert, a time series per parent/child pair looked up
//! at a stamp, and the tree of a recording's `/tf` and `/tf_static` (see the module docs
//! of [`super`]).

use std::collections::{BTreeSet, HashMap};

use super::cdr::{self, Planar};

pub(super) fn compose(a: &Planar, b: &Planar) -> Planar {
    let (s, c) = a.yaw.sin_cos();
    Planar {
        x: a.x + c * b.x - s * b.y,
        y: a.y + s * b.x + c * b.y,
        yaw: a.yaw + b.yaw,
    }
}

fn inverse(a: &Planar) -> Planar {
    let (s, c) = a.yaw.sin_cos();
    Planar {
        x: -(c * a.x + s * a.y),
        y: -(-s * a.x + c * a.y),
        yaw: -a.yaw,
    }
}

pub(super) const IDENTITY: Planar = Planar {
    x: 0.0,
    y: 0.0,
    yaw: 0.0,
};

/// A time series of planar poses, sorted by stamp (nanoseconds).
#[derive(Debug, Default, Clone)]
pub(super) struct Series(pub(super) Vec<(i64, Planar)>);

impl Series {
    pub(super) fn sort(&mut self) {
        self.0.sort_by_key(|(t, _)| *t);
    }

    /// The pose at `t`: the sample with that stamp, or the interpolation between the
    /// two nearest; `None` outside the series' time range.
    pub(super) fn at(&self, t: i64) -> Option<Planar> {
        let s = &self.0;
        let i = s.partition_point(|(ts, _)| *ts < t);
        if i < s.len() && s[i].0 == t {
            return Some(s[i].1);
        }
        if i == 0 || i == s.len() {
            return None;
        }
        let ((t0, a), (t1, b)) = (s[i - 1], s[i]);
        let f = (t - t0) as f64 / (t1 - t0) as f64;
        let dyaw = crate::geom::wrap_angle(b.yaw - a.yaw);
        Some(Planar {
            x: a.x + f * (b.x - a.x),
            y: a.y + f * (b.y - a.y),
            yaw: a.yaw + f * dyaw,
        })
    }
}

/// One parent/child edge of the transform tree.
#[derive(Debug, Clone)]
pub(super) struct Edge {
    pub(super) parent: String,
    /// The topics the edge's transforms came from.
    pub(super) topics: BTreeSet<String>,
    /// A static transform, or else the time series.
    pub(super) fixed: Option<Planar>,
    pub(super) series: Series,
}

/// The transform tree, child frame to its parent.
#[derive(Debug, Default)]
pub(super) struct TfTree {
    pub(super) edges: HashMap<String, Edge>,
}

/// Why a chain lookup failed.
pub(super) enum Lookup {
    /// The frames are not connected.
    Unconnected,
    /// An edge has no sample around the stamp.
    OutOfRange,
}

pub(super) fn trim(frame: &str) -> &str {
    frame.trim_start_matches('/')
}

impl TfTree {
    pub(super) fn add(
        &mut self,
        t: &cdr::TransformStamped,
        topic: &str,
        is_static: bool,
    ) -> std::result::Result<(), String> {
        let child = trim(&t.child_frame_id).to_string();
        let parent = trim(&t.header.frame_id).to_string();
        let e = self.edges.entry(child.clone()).or_insert_with(|| Edge {
            parent: parent.clone(),
            topics: BTreeSet::new(),
            fixed: None,
            series: Series::default(),
        });
        if e.parent != parent {
            return Err(format!(
                "frame '{child}' has two parents in the transforms: '{}' and '{parent}'",
                e.parent
            ));
        }
        if !e.topics.contains(topic) {
            e.topics.insert(topic.to_string());
        }
        if is_static {
            e.fixed = Some(t.transform);
        } else {
            e.series.0.push((t.header.stamp_ns, t.transform));
        }
        Ok(())
    }

    pub(super) fn finish(&mut self) {
        for e in self.edges.values_mut() {
            e.series.sort();
        }
    }

    /// The frames from `frame` up to its root.
    fn up(&self, frame: &str) -> Vec<String> {
        let mut out = vec![frame.to_string()];
        while let Some(e) = self.edges.get(out.last().map_or("", |s| s.as_str())) {
            if out.contains(&e.parent) || out.len() > 1000 {
                break;
            }
            out.push(e.parent.clone());
        }
        out
    }

    /// The cycle above `frame`, if its parents lead back to a frame already passed: the
    /// frames of the cycle from parent to child, the first repeated at the end, and the
    /// topics of its transforms.
    fn cycle_above(&self, frame: &str) -> Option<(Vec<String>, BTreeSet<String>)> {
        let mut seen = vec![frame.to_string()];
        while let Some(e) = self.edges.get(seen.last().map_or("", |s| s.as_str())) {
            if let Some(k) = seen.iter().position(|f| f == &e.parent) {
                let mut cycle = seen[k..].to_vec();
                let topics = cycle
                    .iter()
                    .filter_map(|c| self.edges.get(c))
                    .flat_map(|e| e.topics.iter().cloned())
                    .collect();
                cycle.push(e.parent.clone());
                cycle.reverse();
                return Some((cycle, topics));
            }
            if seen.len() > 1000 {
                return None;
            }
            seen.push(e.parent.clone());
        }
        None
    }

    /// An error text for a cycle above any of `frames` (see [`TfTree::cycle_above`]).
    pub(super) fn check_cycles(
        &self,
        frames: &[&str],
        fixed: &str,
    ) -> std::result::Result<(), String> {
        for frame in frames {
            let Some((cycle, topics)) = self.cycle_above(frame) else {
                continue;
            };
            let chain = cycle
                .iter()
                .map(|f| format!("'{f}'"))
                .collect::<Vec<_>>()
                .join(" -> ");
            let topics = topics.into_iter().collect::<Vec<_>>();
            let which = if topics.len() == 1 { "topic" } else { "topics" };
            return Err(format!(
                "{which} {}: the transforms form a cycle, {chain} (each frame the parent of \
                 the next), above the frame '{frame}', so the chain from the fixed frame \
                 '{fixed}' has no root; a transform tree has no cycles: drop one of these \
                 transforms",
                topics.join(", ")
            ));
        }
        Ok(())
    }

    /// `ancestor_from_frame` at `t` along the chain `up` (from `frame` to `ancestor`).
    fn down(&self, chain: &[String], t: i64) -> std::result::Result<Planar, Lookup> {
        let mut acc = IDENTITY;
        for child in chain.iter().rev().skip(1) {
            let e = &self.edges[child];
            let p = match e.fixed {
                Some(p) => p,
                None => e.series.at(t).ok_or(Lookup::OutOfRange)?,
            };
            acc = compose(&acc, &p);
        }
        Ok(acc)
    }

    /// `target_from_source` at `t`.
    pub(super) fn lookup(
        &self,
        target: &str,
        source: &str,
        t: i64,
    ) -> std::result::Result<Planar, Lookup> {
        let (up_s, up_t) = (self.up(source), self.up(target));
        let Some(anc) = up_s.iter().find(|f| up_t.contains(f)) else {
            return Err(Lookup::Unconnected);
        };
        let cut = |v: &[String]| -> Vec<String> {
            let k = v.iter().position(|f| f == anc).unwrap_or(0);
            v[..=k].to_vec()
        };
        let anc_from_source = self.down(&cut(&up_s), t)?;
        let anc_from_target = self.down(&cut(&up_t), t)?;
        Ok(compose(&inverse(&anc_from_target), &anc_from_source))
    }

    pub(super) fn connected(&self, a: &str, b: &str) -> bool {
        let up_a = self.up(a);
        self.up(b).iter().any(|f| up_a.contains(f))
    }

    pub(super) fn frames(&self) -> BTreeSet<String> {
        let mut out = BTreeSet::new();
        for (c, e) in &self.edges {
            out.insert(c.clone());
            out.insert(e.parent.clone());
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn series_interpolates_and_refuses_outside() {
        let mut s = Series::default();
        s.0.push((
            10,
            Planar {
                x: 0.0,
                y: 0.0,
                yaw: 3.0,
            },
        ));
        s.0.push((
            20,
            Planar {
                x: 1.0,
                y: 2.0,
                yaw: -3.0,
            },
        ));
        s.sort();
        let m = s.at(15).unwrap();
        assert!((m.x - 0.5).abs() < 1e-12 && (m.y - 1.0).abs() < 1e-12);
        // Yaw the short way round: 3.0 -> -3.0 passes through pi.
        assert!(
            (crate::geom::wrap_angle(m.yaw) - std::f64::consts::PI).abs() < 1e-9
                || (crate::geom::wrap_angle(m.yaw) + std::f64::consts::PI).abs() < 1e-9
        );
        assert_eq!(s.at(10).unwrap().yaw, 3.0);
        assert!(s.at(9).is_none() && s.at(21).is_none());
    }

    #[test]
    fn chains_compose_through_the_common_ancestor() {
        let mut tree = TfTree::default();
        let tr = |parent: &str, child: &str, x: f64, yaw: f64| cdr::TransformStamped {
            header: cdr::Header {
                stamp_s: 0.0,
                frame_id: parent.into(),
                stamp_ns: 0,
            },
            child_frame_id: child.into(),
            transform: Planar { x, y: 0.0, yaw },
        };
        tree.add(
            &tr("map", "odom", 1.0, std::f64::consts::FRAC_PI_2),
            "/tf_static",
            true,
        )
        .unwrap();
        tree.add(&tr("odom", "base_link", 2.0, 0.0), "/tf_static", true)
            .unwrap();
        tree.add(&tr("base_link", "laser", 0.5, 0.0), "/tf_static", true)
            .unwrap();
        tree.finish();
        let p = tree.lookup("map", "laser", 0).ok().unwrap();
        assert!(
            (p.x - 1.0).abs() < 1e-12 && (p.y - 2.5).abs() < 1e-12,
            "{p:?}"
        );
        // The other way round is the inverse.
        let q = tree.lookup("laser", "map", 0).ok().unwrap();
        let id = compose(&p, &q);
        assert!(id.x.abs() < 1e-12 && id.y.abs() < 1e-12 && id.yaw.abs() < 1e-12);
        assert!(
            tree.add(&tr("world", "odom", 0.0, 0.0), "/tf_static", true)
                .is_err()
        );
        assert!(!tree.connected("map", "camera"));
    }
}
