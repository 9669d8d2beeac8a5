//! Integration tests: eval (truth-based figures, Nguyen et al.'s line matching), export (SVG, DXF
//! parsed back) and render, on hand-made maps and a hand-simulated room.

use linemap::Point2;
use linemap::eval::{EvalConfig, evaluate_truth, match_lines};
use linemap::io::{Input, LoadStats};
use linemap::scan::Pose2;
use linemap::scan::{NO_RETURN, Scan};
use linemap::segment::Segment;
use linemap::segment::segment_between;

fn seg(a: (f64, f64), b: (f64, f64)) -> Segment {
    segment_between(Point2::new(a.0, a.1), Point2::new(b.0, b.1))
}

/// A 10 m x 6 m room with a 4 m wall dividing it half-way.
fn room() -> Vec<Segment> {
    vec![
        seg((0.0, 0.0), (10.0, 0.0)),
        seg((10.0, 0.0), (10.0, 6.0)),
        seg((10.0, 6.0), (0.0, 6.0)),
        seg((0.0, 6.0), (0.0, 0.0)),
        seg((5.0, 0.0), (5.0, 4.0)),
    ]
}

/// Distance along the ray from `o` with direction `(c, s)` to segment `a`-`b`.
fn ray_hit(o: Point2, c: f64, s: f64, a: &Point2, b: &Point2) -> Option<f64> {
    let (ex, ey) = (b.x - a.x, b.y - a.y);
    let det = c * (-ey) - s * (-ex);
    if det.abs() < 1e-12 {
        return None;
    }
    let (wx, wy) = (a.x - o.x, a.y - o.y);
    let t = (wx * (-ey) - wy * (-ex)) / det;
    let u = (c * wy - s * wx) / det;
    (t > 1e-9 && (0.0..=1.0).contains(&u)).then_some(t)
}

/// Noise-free 360-degree scans of `walls` from a few poses, with a deterministic
/// +-5 mm ripple on the ranges.
fn scans_of(walls: &[Segment]) -> Vec<Scan> {
    let poses = [
        (2.0, 2.0),
        (2.5, 3.0),
        (3.0, 4.5),
        (7.0, 4.5),
        (7.5, 3.0),
        (8.0, 2.0),
    ];
    poses
        .iter()
        .enumerate()
        .map(|(k, &(x, y))| {
            let n = 720;
            let inc = std::f64::consts::TAU / n as f64;
            let ranges = (0..n)
                .map(|i| {
                    let a = -std::f64::consts::PI + i as f64 * inc;
                    let (c, s) = (a.cos(), a.sin());
                    walls
                        .iter()
                        .filter_map(|w| ray_hit(Point2::new(x, y), c, s, &w.start, &w.end))
                        .min_by(f64::total_cmp)
                        .map(|r| (r + 0.005 * ((i * 7 + k) as f64).sin()) as f32)
                        .unwrap_or(NO_RETURN)
                })
                .collect();
            Scan {
                stamp_s: k as f64,
                world_from_sensor: Pose2 {
                    x_m: x,
                    y_m: y,
                    theta_rad: 0.0,
                },
                angle_min_rad: -std::f64::consts::PI,
                angle_increment_rad: inc,
                ranges_m: ranges,
            }
        })
        .collect()
}

#[test]
fn truth_as_map_scores_one() {
    let t = room();
    let e = evaluate_truth(&t, &t, None, &EvalConfig::default());
    assert!((e.coverage - 1.0).abs() < 1e-9);
    assert!((e.precision - 1.0).abs() < 1e-9);
    assert_eq!(e.phantom_length_m, 0.0);
    assert_eq!(e.lines.matches, 5);
    assert!((e.lines.true_pos - 1.0).abs() < 1e-12);
    assert_eq!(e.lines.false_pos, 0.0);
}

#[test]
fn truth_shifted_by_10cm_scores_zero_coverage() {
    let t = room();
    let shifted: Vec<Segment> = t
        .iter()
        .map(|s| {
            // Move each wall 10 cm along its normal.
            let n = s.line.normal() * 0.10;
            segment_between(s.start + n, s.end + n)
        })
        .collect();
    let e = evaluate_truth(&shifted, &t, None, &EvalConfig::default());
    assert!(e.coverage < 1e-9, "{}", e.coverage);
    assert_eq!(e.lines.matches, 0, "10 cm is chi2 = 11 > 2.77");
    assert_eq!(e.lines.false_pos, 1.0);
}

#[test]
fn extra_segment_in_empty_corridor_is_phantom() {
    let t = room();
    let mut ext = t.clone();
    ext.push(seg((7.0, 2.5), (9.0, 2.5)));
    let e = evaluate_truth(&ext, &t, None, &EvalConfig::default());
    assert!(
        (e.phantom_length_m - 2.0).abs() < 1e-6,
        "{}",
        e.phantom_length_m
    );
    assert!((e.coverage - 1.0).abs() < 1e-9);
    // 36 m of truth and 2 m of phantom.
    assert!((e.precision - 36.0 / 38.0).abs() < 1e-6, "{}", e.precision);
    assert_eq!(e.lines.matches, 5);
    assert!((e.lines.false_pos - 1.0 / 6.0).abs() < 1e-12);
}

#[test]
fn wall_in_three_collinear_pieces_counts_three_segments() {
    let t = room();
    let mut ext: Vec<Segment> = t[1..].to_vec();
    ext.extend([
        seg((0.0, 0.0), (3.0, 0.0)),
        seg((3.0, 0.0), (7.0, 0.0)),
        seg((7.0, 0.0), (10.0, 0.0)),
    ]);
    let e = evaluate_truth(&ext, &t, None, &EvalConfig::default());
    assert_eq!(e.walls[0].segments, 3);
    assert_eq!(e.walls[1].segments, 1);
    assert!((e.segments_per_observed_wall - 7.0 / 5.0).abs() < 1e-9);
    // Only one of the three pieces matches the wall's line in Nguyen et al.'s one-to-one sense.
    assert_eq!(e.lines.matches, 5);
    assert!((e.lines.false_pos - 2.0 / 7.0).abs() < 1e-12);
}

#[test]
fn chi_square_uses_segment_covariance() {
    let t = room();
    // 6 cm off: chi2 = 0.0036 / 0.0009 = 4 > 2.77 with the truth sigma alone; the
    // segment's own var r of 0.03^2 halves it to 2, inside the gate.
    let mut s = seg((0.0, 0.06), (10.0, 0.06));
    assert_eq!(
        match_lines(&[s.clone()], &t, &EvalConfig::default()).matches,
        0
    );
    s.cov = [[0.03f64.powi(2), 0.0], [0.0, 1e-6]];
    let m = match_lines(&[s], &t, &EvalConfig::default());
    assert_eq!(m.matches, 1, "chi2 = 0.0036 / 0.0018 = 2 <= 2.77");
    assert!((m.pairs[0].chi2 - 2.0).abs() < 0.01, "{:?}", m.pairs);
}

#[test]
fn simulated_room_map_covers_the_observed_truth() {
    let t = room();
    let scans = scans_of(&t);
    let cfg = linemap::Config::default();
    let out =
        linemap::pipeline::run_input(Input::Scans(scans), LoadStats::default(), &cfg).unwrap();
    assert!(!out.segments.is_empty());
    let e = evaluate_truth(&out.segments, &t, Some(&out.map.points), &cfg.eval);
    assert!(e.observed_length_m > 20.0, "{}", e.observed_length_m);
    assert!(e.coverage > 0.9, "coverage {}", e.coverage);
    assert!(e.precision > 0.9, "precision {}", e.precision);
    assert!(e.phantom_length_m < 0.5, "phantom {}", e.phantom_length_m);
    assert!(e.lines.true_pos >= 0.8, "{:?}", e.lines);
    assert!(e.lines.sigma_dr_m.unwrap() < 0.03);
    assert!(out.report.error.mean_m < 0.02);
}

#[test]
fn svg_parses_back_to_the_segments() {
    let t = room();
    let svg = linemap::export::to_svg(&t, &[], "world");
    let lines: Vec<&str> = svg.lines().filter(|l| l.starts_with("<line")).collect();
    assert_eq!(lines.len(), t.len());
    let attr = |l: &str, k: &str| -> f64 {
        let key = format!(" {k}=\"");
        let i = l.find(&key).unwrap() + key.len();
        let j = l[i..].find('"').unwrap();
        l[i..i + j].parse().unwrap()
    };
    for (l, s) in lines.iter().zip(&t) {
        assert!((attr(l, "x1") - s.start.x).abs() < 1e-6);
        assert!((attr(l, "y1") + s.start.y).abs() < 1e-6, "y is flipped");
        assert!((attr(l, "x2") - s.end.x).abs() < 1e-6);
        assert!((attr(l, "y2") + s.end.y).abs() < 1e-6);
    }
    // The viewBox covers every end point (in flipped y).
    let vb = svg.split("viewBox=\"").nth(1).unwrap();
    let vb: Vec<f64> = vb[..vb.find('"').unwrap()]
        .split(' ')
        .map(|v| v.parse().unwrap())
        .collect();
    for s in &t {
        for p in [s.start, s.end] {
            assert!(p.x >= vb[0] && p.x <= vb[0] + vb[2]);
            assert!(-p.y >= vb[1] && -p.y <= vb[1] + vb[3]);
        }
    }
}

#[test]
fn dxf_parses_back_to_the_segments() {
    let t = room();
    let dxf = linemap::export::to_dxf(&t, "world");
    // Group code / value pairs.
    let rows: Vec<&str> = dxf.lines().collect();
    assert_eq!(rows.len() % 2, 0);
    let pairs: Vec<(i32, &str)> = rows
        .chunks(2)
        .map(|p| (p[0].trim().parse().unwrap(), p[1]))
        .collect();
    assert_eq!(pairs.last(), Some(&(0, "EOF")));
    assert!(pairs.contains(&(1, "AC1009")));
    let mut ents: Vec<[f64; 4]> = Vec::new();
    let mut layer_ok = true;
    for (k, &(code, v)) in pairs.iter().enumerate() {
        if code == 0 && v == "LINE" {
            let mut c = [f64::NAN; 4];
            for &(code, v) in pairs[k + 1..].iter().take_while(|p| p.0 != 0) {
                match code {
                    8 => layer_ok &= v == "WALLS",
                    10 => c[0] = v.parse().unwrap(),
                    20 => c[1] = v.parse().unwrap(),
                    11 => c[2] = v.parse().unwrap(),
                    21 => c[3] = v.parse().unwrap(),
                    _ => {}
                }
            }
            ents.push(c);
        }
    }
    assert!(layer_ok);
    assert_eq!(ents.len(), t.len());
    for (c, s) in ents.iter().zip(&t) {
        let want = [s.start.x, s.start.y, s.end.x, s.end.y];
        for k in 0..4 {
            assert!((c[k] - want[k]).abs() < 1e-6, "{c:?} vs {want:?}");
        }
    }
}

#[test]
fn render_draws_points_and_segments_where_they_are() {
    let t = room();
    let scans = scans_of(&t);
    let map = linemap::PointMap::from_scans(&scans, |_, _| true);
    // Without the legend, whose taller strip would change the frame below.
    let cfg = linemap::render::RenderConfig {
        metres_per_pixel: 0.05,
        legend: false,
        ..Default::default()
    };
    let img = linemap::render::render(&map, &t, &cfg).unwrap();
    // 10 m x 6 m (plus the range ripple) at 5 cm/px plus margins and the scale strip.
    let w0 = 200 + 2 * cfg.margin_px + 1;
    assert!((w0..=w0 + 1).contains(&img.width()), "{}", img.width());
    assert!(img.height() > 120 + 2 * cfg.margin_px);
    let (lo, hi) = linemap::render::extent(&map, &t).unwrap();
    let frame = linemap::render::Frame::fit(lo, hi, 24, &cfg).unwrap();
    assert_eq!((frame.width, frame.height), (img.width(), img.height()));
    // The middle of the divider (5, 2) is drawn in its orientation's colour; the room
    // centre of the right half (7.5, 4) is empty.
    let (x, y) = frame.pixel_from_world(&Point2::new(5.0, 2.0));
    let p = img.get_pixel(x as u32, y as u32).0;
    let divider = t
        .iter()
        .find(|s| s.distance(&Point2::new(5.0, 2.0)) < 1e-6)
        .expect("the divider");
    assert_eq!(
        p,
        linemap::render::orientation_colour(divider.line.alpha_rad)
    );
    let (x, y) = frame.pixel_from_world(&Point2::new(7.5, 4.0));
    assert_eq!(img.get_pixel(x as u32, y as u32).0, [255, 255, 255]);
}

#[test]
fn true_pos_observed_counts_only_walls_the_data_saw() {
    let t = room();
    // Points only along the bottom wall and the divider; the map has exactly those.
    let mut pts: Vec<Point2> = (0..500)
        .map(|i| Point2::new(i as f64 * 0.02, 0.005))
        .collect();
    pts.extend((0..200).map(|i| Point2::new(5.005, i as f64 * 0.02)));
    let ext = vec![t[0].clone(), t[4].clone()];
    let e = evaluate_truth(&ext, &t, Some(&pts), &EvalConfig::default());
    assert_eq!(e.observed_walls, 2, "{:?}", e.walls);
    assert!((e.coverage - 1.0).abs() < 0.02, "{}", e.coverage);
    assert!((e.lines.true_pos - 2.0 / 5.0).abs() < 1e-12);
    assert_eq!(e.lines.true_pos_observed, Some(1.0));
    // Without points every wall counts as observed.
    let e = evaluate_truth(&ext, &t, None, &EvalConfig::default());
    assert_eq!(e.lines.true_pos_observed, Some(2.0 / 5.0));
}
