//! Issue 11: geometric properties every method must have. A rigid transform of the input
//! moves the map the same way; merging a merged map changes nothing; the order of the
//! points in a point file does not change the offline or the EM map.

use std::path::PathBuf;

use linemap::io::{Input, IoConfig, LoadStats, load};
use linemap::merge::{MergeConfig, merge_and_extend, observe};
use linemap::pipeline::run_input;
use linemap::scan::Pose2;
use linemap::{Config, Method, Point2, PointMap, Scan, Segment};

fn office_scans() -> Vec<Scan> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data/office.log.gz");
    match load(&path, &IoConfig::default()).expect("bundled office log") {
        (Input::Scans(s), _) => s,
        (Input::Points(_), _) => panic!("the office log has scans"),
    }
}

/// A rigid motion of the plane: rotate by `angle`, then translate by `(tx, ty)`.
#[derive(Debug, Clone, Copy)]
struct Rigid {
    angle: f64,
    tx: f64,
    ty: f64,
}

impl Rigid {
    fn point(&self, p: Point2) -> Point2 {
        let (s, c) = self.angle.sin_cos();
        Point2::new(c * p.x - s * p.y + self.tx, s * p.x + c * p.y + self.ty)
    }

    fn pose(&self, p: &Pose2) -> Pose2 {
        let o = self.point(Point2::new(p.x_m, p.y_m));
        Pose2 {
            x_m: o.x,
            y_m: o.y,
            theta_rad: p.theta_rad + self.angle,
        }
    }
}

fn config(method: Method) -> Config {
    let mut cfg = Config::default();
    cfg.extract.method = method;
    cfg.threads = 2;
    cfg
}

fn build(input: Input, cfg: &Config) -> linemap::Output {
    run_input(input, LoadStats::default(), cfg).expect("builds")
}

/// Points every 2 cm along the segments, with the segment's direction.
fn samples(segs: &[(Point2, Point2)]) -> Vec<(Point2, nalgebra::Vector2<f64>)> {
    let mut out = Vec::new();
    for &(a, b) in segs {
        let d = b - a;
        let len = d.norm();
        let n = (len / 0.02).ceil().max(1.0) as usize;
        for i in 0..=n {
            out.push((a + d * (i as f64 / n as f64), d / len.max(1e-12)));
        }
    }
    out
}

/// Share of `a`'s length that lies within 3 cm of a segment of `b` running within 5
/// degrees of the same direction.
pub(crate) fn covered(a: &[(Point2, Point2)], b: &[(Point2, Point2)]) -> f64 {
    let s = samples(a);
    let cos_max = 5f64.to_radians().cos();
    let hit = s
        .iter()
        .filter(|(p, dir)| {
            b.iter().any(|&(u, v)| {
                let d = v - u;
                let len2 = d.norm_squared().max(1e-24);
                let t = ((p - u).dot(&d) / len2).clamp(0.0, 1.0);
                let q = u + d * t;
                (p - q).norm() <= 0.03 && (d.dot(dir) / len2.sqrt()).abs() >= cos_max
            })
        })
        .count();
    hit as f64 / s.len().max(1) as f64
}

/// SplitMix64: a seeded stream for the shuffles.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn ends(segs: &[Segment]) -> Vec<(Point2, Point2)> {
    segs.iter().map(|s| (s.start, s.end)).collect()
}

/// A map built from a moved log is the moved map, for every method: both maps cover
/// each other (>= 97 % of the length within 3 cm and 5 degrees), the segment counts
/// agree within 10 % and the per-point error within 10 %. The quarter turn keeps the
/// filter's and the accumulators' axis-aligned cells aligned; the 0.3 rad turn does not,
/// so it can only be as close as the cell sizes allow.
#[test]
fn a_rigid_transform_of_the_input_moves_the_map() {
    let scans = office_scans();
    let motions = [
        Rigid {
            angle: std::f64::consts::FRAC_PI_2,
            tx: 10_000.5,
            ty: -2_500.25,
        },
        Rigid {
            angle: 0.3,
            tx: -37.0,
            ty: 1.5,
        },
    ];
    for method in [Method::Incremental, Method::Offline, Method::Em] {
        let cfg = config(method);
        let base = build(Input::Scans(scans.clone()), &cfg);
        for m in motions {
            let mut moved = scans.clone();
            for s in &mut moved {
                s.world_from_sensor = m.pose(&s.world_from_sensor);
            }
            let out = build(Input::Scans(moved), &cfg);
            let expect: Vec<_> = ends(&base.segments)
                .into_iter()
                .map(|(a, b)| (m.point(a), m.point(b)))
                .collect();
            let got = ends(&out.segments);
            let (fwd, back) = (covered(&expect, &got), covered(&got, &expect));
            let (n0, n1) = (base.segments.len() as f64, out.segments.len() as f64);
            let (e0, e1) = (base.report.error.mean_m, out.report.error.mean_m);
            eprintln!(
                "{method} {m:?}: {n0} -> {n1} segments, covered {fwd:.4} / {back:.4}, error {e0:.5} -> {e1:.5} m"
            );
            assert!(fwd >= 0.97 && back >= 0.97, "{method} {m:?}: {fwd} {back}");
            assert!((n1 - n0).abs() <= 0.1 * n0, "{method} {m:?}: {n0} vs {n1}");
            assert!((e1 - e0).abs() <= 0.1 * e0, "{method} {m:?}: {e0} vs {e1}");
        }
    }
}

/// Merge and extend is idempotent: on every method's merged map of the office, a
/// second pass (the pipeline's: observe the points, then merge and extend) returns the
/// same segments.
#[test]
fn merging_a_merged_map_changes_nothing() {
    let scans = office_scans();
    let merge = MergeConfig::default();
    for method in [Method::Incremental, Method::Offline, Method::Em] {
        let out = build(Input::Scans(scans.clone()), &config(method));
        let mut segs = out.segments.clone();
        observe(&mut segs, &out.map, &merge);
        let (again, _) = merge_and_extend(segs, &merge);
        assert_eq!(
            again.len(),
            out.segments.len(),
            "{method}: a second merge changed the count"
        );
        let (a, b) = (ends(&out.segments), ends(&again));
        let moved = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x.0 - y.0).norm().max((x.1 - y.1).norm()))
            .fold(0.0, f64::max);
        assert!(moved <= 1e-9, "{method}: an end moved by {moved} m");
    }
}

/// The offline method and EM on a point file see a set, not a sequence: the static
/// points of the office in three shuffled orders give the same map: the same count, the
/// offline ends within 1 um and EM's within 0.1 mm. EM stops at a tolerance, and sums
/// over the points taken in another order differ in their last bits, so its last step
/// lands a few tens of micrometres apart (46 um measured); the offline method's votes
/// and refits are order-free up to rounding.
#[test]
fn shuffled_points_give_the_same_offline_and_em_map() {
    let base_out = build(Input::Scans(office_scans()), &config(Method::Incremental));
    let points = base_out.map.points.clone();
    for method in [Method::Offline, Method::Em] {
        let cfg = config(method);
        let map = |p: Vec<Point2>| {
            Input::Points(PointMap {
                points: p,
                scans: Vec::new(),
            })
        };
        let reference = build(map(points.clone()), &cfg).segments;
        assert!(
            reference.len() > 20,
            "{method}: {} segments",
            reference.len()
        );
        for seed in 1..=3u64 {
            let mut shuffled = points.clone();
            let mut state = seed;
            for i in (1..shuffled.len()).rev() {
                let j = (splitmix(&mut state) % (i as u64 + 1)) as usize;
                shuffled.swap(i, j);
            }
            let got = build(map(shuffled), &cfg).segments;
            assert_eq!(got.len(), reference.len(), "{method}, shuffle {seed}");
            let moved = ends(&reference)
                .iter()
                .zip(&ends(&got))
                .map(|(x, y)| (x.0 - y.0).norm().max((x.1 - y.1).norm()))
                .fold(0.0, f64::max);
            let tolerance = if method == Method::Em { 1e-4 } else { 1e-6 };
            assert!(
                moved <= tolerance,
                "{method}, shuffle {seed}: an end moved by {moved} m"
            );
        }
    }
}
