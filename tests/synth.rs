//! Integration tests: synth, the simulated worlds.

use std::io::Read;
use std::path::PathBuf;

use linemap::geom::{Point2, Vector2};
use linemap::scan::NO_RETURN;
use linemap::segment::LineMapJson;
use linemap::synth::{self, LabelsJson, Sim, World};

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("data")
}

fn nearest_truth_m(sim: &Sim, p: &Point2) -> f64 {
    sim.truth
        .iter()
        .map(|w| w.distance(p))
        .fold(f64::INFINITY, f64::min)
}

/// Distance from `p` to the nearest person's outline at time `t_s`.
fn nearest_person_m(sim: &Sim, t_s: f64, p: &Point2) -> f64 {
    synth::people_at(sim.world, sim.seed, &sim.options, t_s)
        .iter()
        .map(|d| ((p - d.center).norm() - d.radius_m).abs())
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn same_seed_same_run_other_seed_other_noise() {
    for world in World::ALL {
        let a = synth::simulate(world, 11);
        assert_eq!(a, synth::simulate(world, 11), "{world}");
        let b = synth::simulate(world, 12);
        assert_eq!(
            a.truth, b.truth,
            "{world}: the walls do not depend on the seed"
        );
        assert_eq!(a.scans.len(), b.scans.len());
        let (mut same, mut all) = (0, 0);
        for (sa, sb) in a.scans.iter().zip(&b.scans) {
            assert_eq!(
                sa.world_from_sensor, sb.world_from_sensor,
                "{world}: same path"
            );
            for (ra, rb) in sa.ranges_m.iter().zip(&sb.ranges_m) {
                if ra.is_finite() {
                    all += 1;
                    same += usize::from(ra == rb);
                }
            }
        }
        assert!(
            same * 20 < all,
            "{world}: {same} of {all} ranges equal across seeds"
        );
    }
}

#[test]
fn every_return_lies_on_a_truth_wall_or_a_person() {
    for world in World::ALL {
        let sim = synth::simulate(world, 1);
        assert_eq!(sim.dynamic.len(), sim.scans.len());
        let (mut returns, mut dynamic) = (0, 0);
        for (scan, labels) in sim.scans.iter().zip(&sim.dynamic) {
            assert_eq!(scan.ranges_m.len(), synth::BEAMS);
            assert_eq!(labels.len(), synth::BEAMS);
            for (i, &is_dynamic) in labels.iter().enumerate() {
                let Some(p) = scan.endpoint_in_world(i) else {
                    assert_eq!(
                        scan.ranges_m[i], NO_RETURN,
                        "{world}: only no-returns lack points"
                    );
                    assert!(!is_dynamic);
                    continue;
                };
                returns += 1;
                let r = f64::from(scan.ranges_m[i]);
                assert!(r <= synth::MAX_RANGE_M + 0.05, "{world}: range {r}");
                // Walls are 0.4 m away at least, people step aside at 0.3 m.
                assert!(r >= 0.25, "{world}: range {r}");
                if is_dynamic {
                    dynamic += 1;
                    let d = nearest_person_m(&sim, scan.stamp_s, &p);
                    assert!(
                        d < 0.05,
                        "{world}: dynamic beam {i} ends {d} m from any person"
                    );
                } else {
                    let d = nearest_truth_m(&sim, &p);
                    assert!(
                        d < 0.05,
                        "{world}: static beam {i} ends {d} m from any wall"
                    );
                }
            }
        }
        assert!(
            returns > 100 * sim.scans.len(),
            "{world}: {returns} returns"
        );
        if matches!(world, World::Hall | World::LongHall) {
            assert!(dynamic > 1000, "people are seen: {dynamic}");
        } else {
            assert_eq!(dynamic, 0, "{world} has no people");
        }
    }
}

#[test]
fn dynamic_beams_do_not_end_on_walls_where_people_are_not() {
    // A person is between the robot and the wall: the static world alone would have
    // given a longer range on most dynamic beams. Cast against the truth to check.
    let sim = synth::simulate(World::Hall, 1);
    let (mut shorter, mut total) = (0, 0);
    for (scan, labels) in sim.scans.iter().zip(&sim.dynamic) {
        for (i, _) in labels.iter().enumerate().filter(|(_, d)| **d) {
            let a = scan.beam_angle_in_world(i);
            let dir = Vector2::new(a.cos(), a.sin());
            let wall = cast_truth(&sim, &scan.world_from_sensor.origin(), &dir);
            total += 1;
            shorter +=
                usize::from(f64::from(scan.ranges_m[i]) < wall.unwrap_or(f64::INFINITY) - 0.1);
        }
    }
    assert!(
        total > 0 && shorter * 100 >= total * 99,
        "{shorter} of {total}"
    );
}

/// Nearest intersection of a ray with the truth walls, written independently of the
/// simulator's ray caster.
fn cast_truth(sim: &Sim, o: &Point2, d: &Vector2) -> Option<f64> {
    let mut best: Option<f64> = None;
    for w in &sim.truth {
        let e = w.end - w.start;
        let denom = d.x * e.y - d.y * e.x;
        if denom.abs() < 1e-12 {
            continue;
        }
        let ao = w.start - o;
        let t = (ao.x * e.y - ao.y * e.x) / denom;
        let s = (ao.x * d.y - ao.y * d.x) / denom;
        if t > 1e-9 && (0.0..=1.0).contains(&s) && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    }
    best.filter(|t| *t <= synth::MAX_RANGE_M)
}

#[test]
fn office_range_noise_has_one_centimetre_std() {
    // In the office the truth is the geometry, so the noise-free range is a ray cast
    // against the truth walls.
    let sim = synth::simulate(World::Office, 1);
    let (mut n, mut sum, mut sum_sq) = (0usize, 0.0, 0.0);
    let mut mismatched = 0;
    for scan in &sim.scans {
        for i in 0..scan.ranges_m.len() {
            let a = scan.beam_angle_in_world(i);
            let t = cast_truth(
                &sim,
                &scan.world_from_sensor.origin(),
                &Vector2::new(a.cos(), a.sin()),
            );
            match (t, scan.is_return(i)) {
                (Some(t), true) => {
                    let e = f64::from(scan.ranges_m[i]) - t;
                    n += 1;
                    sum += e;
                    sum_sq += e * e;
                }
                (None, false) => {}
                _ => mismatched += 1,
            }
        }
    }
    assert_eq!(
        mismatched, 0,
        "returns where the truth has a wall, and only there"
    );
    let mean = sum / n as f64;
    let std = (sum_sq / n as f64 - mean * mean).sqrt();
    assert!(n > 100_000, "{n}");
    assert!(mean.abs() < 5e-4, "mean {mean}");
    assert!(
        (std - 0.01).abs() < 0.001,
        "std {std} m, want 0.01 m within 10 %"
    );
}

#[test]
fn scans_follow_the_flaser_convention() {
    for world in World::ALL {
        let sim = synth::simulate(world, 1);
        for (k, s) in sim.scans.iter().enumerate() {
            assert_eq!(s.angle_min_rad, -std::f64::consts::FRAC_PI_2);
            assert_eq!(s.angle_increment_rad, std::f64::consts::PI / 360.0);
            if k > 0 {
                let prev = &sim.scans[k - 1];
                assert!(s.stamp_s > prev.stamp_s, "{world}: time goes forward");
                let step = (s.world_from_sensor.origin() - prev.world_from_sensor.origin()).norm();
                let dt = s.stamp_s - prev.stamp_s;
                assert!(
                    step <= 0.25 + 1e-9 && step / dt <= 0.5 + 1e-9,
                    "{world}: {step} m in {dt} s"
                );
            }
        }
    }
}

fn gunzip(path: &std::path::Path) -> String {
    let mut text = String::new();
    flate2::read::GzDecoder::new(std::fs::File::open(path).expect("the log exists"))
        .read_to_string(&mut text)
        .expect("the log is gzipped text");
    text
}

#[test]
fn write_world_writes_log_truth_and_labels() {
    let dir = tempfile::tempdir().unwrap();
    synth::write_world(World::Hall, 4, dir.path()).unwrap();
    let sim = synth::simulate(World::Hall, 4);

    // The log: one FLASER line per scan, ranges to the millimetre, no-returns as 81.91.
    let text = gunzip(&dir.path().join("hall.log.gz"));
    let lines: Vec<&str> = text.lines().filter(|l| l.starts_with("FLASER ")).collect();
    assert_eq!(lines.len(), sim.scans.len());
    for (line, scan) in lines.iter().zip(&sim.scans) {
        let f: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(f[1], "360");
        assert_eq!(f.len(), 2 + 360 + 9);
        for (i, r) in scan.ranges_m.iter().enumerate() {
            let v: f32 = f[2 + i].parse().unwrap();
            if r.is_finite() {
                assert!((v - r).abs() <= 0.0006, "{v} vs {r}");
            } else {
                assert_eq!(v, synth::NO_RETURN_SENTINEL_M);
            }
        }
        let x: f64 = f[2 + 360].parse().unwrap();
        assert!((x - scan.world_from_sensor.x_m).abs() < 1e-6);
    }

    // The truth and the labels.
    let truth: LineMapJson =
        serde_json::from_slice(&std::fs::read(dir.path().join("hall.truth.json")).unwrap())
            .unwrap();
    assert_eq!(truth, synth::truth_json(&sim));
    assert_eq!(truth.segments.len(), sim.truth.len());
    let labels: LabelsJson =
        serde_json::from_slice(&std::fs::read(dir.path().join("hall.labels.json")).unwrap())
            .unwrap();
    assert_eq!(labels.to_mask(), sim.dynamic);
    assert_eq!((labels.world, labels.seed), (World::Hall, 4));
}

fn load_back(world: World) {
    let dir = tempfile::tempdir().expect("a temporary folder");
    synth::write_world(world, 1, dir.path()).expect("the world is written");
    let sim = synth::simulate(world, 1);
    let path = dir.path().join(format!("{world}.log.gz"));
    let (input, stats) = linemap::io::load(&path, &Default::default()).expect("the log loads");
    let linemap::io::Input::Scans(scans) = input else {
        panic!("{world}: a log loads as scans");
    };
    assert_eq!(scans.len(), sim.scans.len());
    assert_eq!(stats.scans as usize, sim.scans.len());
    for (a, b) in scans.iter().zip(&sim.scans) {
        assert!((a.angle_min_rad - b.angle_min_rad).abs() < 1e-7);
        assert!((a.angle_increment_rad - b.angle_increment_rad).abs() < 1e-7);
        let (pa, pb) = (a.world_from_sensor, b.world_from_sensor);
        assert!((pa.x_m - pb.x_m).abs() < 1e-6 && (pa.y_m - pb.y_m).abs() < 1e-6);
        assert!(linemap::geom::wrap_angle(pa.theta_rad - pb.theta_rad).abs() < 1e-6);
        assert_eq!(a.ranges_m.len(), b.ranges_m.len());
        for (ra, rb) in a.ranges_m.iter().zip(&b.ranges_m) {
            if rb.is_finite() {
                assert!((ra - rb).abs() <= 0.0006, "{world}: {ra} vs {rb}");
            } else {
                assert!(!ra.is_finite(), "{world}: no-return loaded as {ra}");
            }
        }
    }
}

#[test]
fn office_and_hall_logs_load_back() {
    load_back(World::Office);
    load_back(World::Hall);
}

// The circle log has no no-returns; its longest ranges repeat millimetre values, which
// the loader's sentinel rule must not take for a no-return code (io.sentinel_min_share).
#[test]
fn circle_log_loads_back() {
    load_back(World::Circle);
}

#[test]
fn bundled_data_is_what_the_simulator_writes() {
    // data/ is regenerated by tools/make_data.sh; this fails when it is stale.
    let dir = tempfile::tempdir().unwrap();
    for (stem, world, opts) in synth::BUNDLED {
        synth::write_sim_as(&synth::simulate_with(world, 1, &opts), stem, dir.path()).unwrap();
        for ext in ["log.gz", "truth.json", "labels.json"] {
            let name = format!("{stem}.{ext}");
            let fresh = std::fs::read(dir.path().join(&name)).unwrap();
            let bundled = std::fs::read(data_dir().join(&name))
                .unwrap_or_else(|e| panic!("data/{name}: {e}; run tools/make_data.sh"));
            assert!(
                fresh == bundled,
                "data/{name} is stale; run tools/make_data.sh"
            );
        }
    }
    let office = std::fs::metadata(data_dir().join("office.log.gz"))
        .unwrap()
        .len();
    assert!(office < 1_000_000, "data/office.log.gz is {office} bytes");
}

#[test]
fn places_where_people_were_are_seen_empty_at_other_times() {
    // What a grid filter needs: nearly every dynamic endpoint lies on a beam of some
    // other scan that passed through it and ended well behind it.
    let sim = synth::simulate(World::Hall, 1);
    let (mut seen_through, mut total) = (0, 0);
    for (k, (scan, labels)) in sim.scans.iter().zip(&sim.dynamic).enumerate() {
        for (i, _) in labels.iter().enumerate().filter(|(_, d)| **d) {
            let p = scan
                .endpoint_in_world(i)
                .expect("dynamic beams are returns");
            total += 1;
            let through = sim.scans.iter().enumerate().any(|(j, other)| {
                let o = other.world_from_sensor.origin();
                let v = p - o;
                let rel = v.y.atan2(v.x) - other.world_from_sensor.theta_rad - other.angle_min_rad;
                let rel = rel.rem_euclid(std::f64::consts::TAU);
                let b = (rel / other.angle_increment_rad).round() as usize;
                if j == k || b >= other.ranges_m.len() {
                    return false;
                }
                let a = other.beam_angle_in_world(b);
                let off = (v.x * a.sin() - v.y * a.cos()).abs();
                let r = f64::from(other.ranges_m[b]);
                off < 0.05 && r > v.norm() + 0.5
            });
            seen_through += usize::from(through);
        }
    }
    assert!(total > 1000);
    assert!(
        seen_through * 100 >= total * 90,
        "{seen_through} of {total}"
    );
}
