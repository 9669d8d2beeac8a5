//! Unit tests of the grid filter on small hand-built worlds: a rectangular room with an
//! inner wall, a robot driving a loop, and optionally a person (a disc) walking through.

use super::*;
use crate::scan::{NO_RETURN, Pose2};

/// SplitMix64, for the range noise.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// A simulated log: scans plus, per beam, whether it hit the person, and the incidence
/// angle (radians between beam and wall) of static returns.
struct World {
    scans: Vec<Scan>,
    dynamic: Vec<Vec<bool>>,
    incidence: Vec<Vec<f64>>,
}

fn walls() -> Vec<([f64; 2], [f64; 2])> {
    vec![
        ([0.0, 0.0], [10.0, 0.0]),
        ([10.0, 0.0], [10.0, 8.0]),
        ([10.0, 8.0], [0.0, 8.0]),
        ([0.0, 8.0], [0.0, 0.0]),
        // An inner wall the robot sees from both sides.
        ([4.0, 3.7], [6.5, 3.7]),
    ]
}

/// Range along the unit ray `o + t d` to segment `a b`, with the incidence angle.
fn hit_segment(o: [f64; 2], d: [f64; 2], a: [f64; 2], b: [f64; 2]) -> Option<(f64, f64)> {
    let e = [b[0] - a[0], b[1] - a[1]];
    let den = d[0] * e[1] - d[1] * e[0];
    if den.abs() < 1e-12 {
        return None;
    }
    let w = [a[0] - o[0], a[1] - o[1]];
    let t = (w[0] * e[1] - w[1] * e[0]) / den;
    let u = (w[0] * d[1] - w[1] * d[0]) / den;
    if t > 1e-9 && (0.0..=1.0).contains(&u) {
        let len = (e[0] * e[0] + e[1] * e[1]).sqrt();
        Some((t, (den / len).abs().asin()))
    } else {
        None
    }
}

/// Range along the unit ray to the disc at `c` with radius `r`.
fn hit_disc(o: [f64; 2], d: [f64; 2], c: [f64; 2], r: f64) -> Option<f64> {
    let w = [o[0] - c[0], o[1] - c[1]];
    let b = w[0] * d[0] + w[1] * d[1];
    let q = w[0] * w[0] + w[1] * w[1] - r * r;
    let disc = b * b - q;
    if disc < 0.0 {
        return None;
    }
    let t = -b - disc.sqrt();
    (t > 1e-9).then_some(t)
}

fn simulate(with_person: bool, n_scans: usize, seed: u64) -> World {
    let mut rng = Rng(seed);
    let walls = walls();
    let (mut scans, mut dynamic, mut incidence) = (Vec::new(), Vec::new(), Vec::new());
    for k in 0..n_scans {
        let phi = k as f64 / n_scans as f64 * std::f64::consts::TAU;
        let pose = Pose2 {
            x_m: 5.0 + 3.2 * phi.cos(),
            y_m: 4.0 + 2.4 * phi.sin(),
            theta_rad: phi + std::f64::consts::FRAC_PI_2,
        };
        // The person walks back and forth on a diagonal at 1 m/s (10 Hz scans), away
        // from the walls.
        let s = (k as f64 * 0.1) % 14.0;
        let s = if s > 7.0 { 14.0 - s } else { s };
        let person = [1.5 + s * 0.8, 6.5 - s * 0.35];
        let (mut ranges, mut dyn_mask, mut inc) = (Vec::new(), Vec::new(), Vec::new());
        for b in 0..361 {
            let a = pose.theta_rad - std::f64::consts::FRAC_PI_2 + b as f64 * 0.5f64.to_radians();
            let (o, d) = ([pose.x_m, pose.y_m], [a.cos(), a.sin()]);
            let mut best = (f64::INFINITY, 0.0);
            for (p, q) in &walls {
                if let Some(h) = hit_segment(o, d, *p, *q)
                    && h.0 < best.0
                {
                    best = h;
                }
            }
            let mut is_dyn = false;
            if with_person
                && let Some(t) = hit_disc(o, d, person, 0.2)
                && t < best.0
            {
                best = (t, std::f64::consts::FRAC_PI_2);
                is_dyn = true;
            }
            let r = if best.0 < 30.0 {
                (best.0 + 0.01 * rng.gauss()) as f32
            } else {
                NO_RETURN
            };
            ranges.push(r);
            dyn_mask.push(is_dyn);
            inc.push(best.1);
        }
        scans.push(Scan {
            stamp_s: k as f64 * 0.1,
            world_from_sensor: pose,
            angle_min_rad: -std::f64::consts::FRAC_PI_2,
            angle_increment_rad: 0.5f64.to_radians(),
            ranges_m: ranges,
        });
        dynamic.push(dyn_mask);
        incidence.push(inc);
    }
    World {
        scans,
        dynamic,
        incidence,
    }
}

/// (dynamic beams, dynamic removed, static returns, static removed).
fn confusion(world: &World, f: &Filtered) -> (usize, usize, usize, usize) {
    let mut c = (0, 0, 0, 0);
    for (s, scan) in world.scans.iter().enumerate() {
        for b in 0..scan.ranges_m.len() {
            if !scan.is_return(b) {
                continue;
            }
            match (world.dynamic[s][b], f.dynamic[s][b]) {
                (true, removed) => {
                    c.0 += 1;
                    c.1 += usize::from(removed);
                }
                (false, removed) => {
                    c.2 += 1;
                    c.3 += usize::from(removed);
                }
            }
        }
    }
    c
}

#[test]
fn removes_the_walking_person_and_keeps_the_walls() {
    let world = simulate(true, 600, 7);
    let f = filter_dynamic(&world.scans, &GridConfig::default()).unwrap();
    let (dyn_all, dyn_removed, stat_all, stat_removed) = confusion(&world, &f);
    assert!(dyn_all > 500, "the person is seen: {dyn_all} beams");
    let recall = dyn_removed as f64 / dyn_all as f64;
    let false_rate = stat_removed as f64 / stat_all as f64;
    assert!(
        recall >= 0.95,
        "removed {dyn_removed} of {dyn_all} dynamic beams"
    );
    assert!(
        false_rate <= 0.01,
        "removed {stat_removed} of {stat_all} static beams"
    );
    assert_eq!(f.stats.dynamic_beams as usize, dyn_removed + stat_removed);
    assert_eq!(f.stats.returns as usize, dyn_all + stat_all);
    assert_eq!(
        f.map.points.len() + f.removed.points.len(),
        dyn_all + stat_all
    );
    assert_eq!(f.map.scans.len(), world.scans.len());
}

#[test]
fn static_room_keeps_grazing_beams() {
    let world = simulate(false, 300, 11);
    let f = filter_dynamic(&world.scans, &GridConfig::default()).unwrap();
    let (_, _, stat_all, stat_removed) = confusion(&world, &f);
    assert!(
        stat_removed as f64 <= 0.005 * stat_all as f64,
        "removed {stat_removed} of {stat_all} static beams"
    );
    // Beams meeting a wall at under 15 degrees.
    let (mut grazing, mut grazing_removed) = (0, 0);
    for (s, scan) in world.scans.iter().enumerate() {
        for b in 0..scan.ranges_m.len() {
            if scan.is_return(b) && world.incidence[s][b] < 15f64.to_radians() {
                grazing += 1;
                grazing_removed += usize::from(f.dynamic[s][b]);
            }
        }
    }
    assert!(grazing > 200, "{grazing} grazing beams");
    assert!(
        grazing_removed as f64 <= 0.005 * grazing as f64,
        "removed {grazing_removed} of {grazing} grazing beams"
    );
}

#[test]
fn identical_for_any_thread_count() {
    let world = simulate(true, 200, 3);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| filter_dynamic(&world.scans, &GridConfig::default()).unwrap())
    };
    let one = run(1);
    assert_eq!(one.stats.count_grids, 1);
    for t in [2, 3, 5] {
        let other = run(t);
        assert_eq!(other.stats.count_grids, t);
        assert_eq!(one.grid, other.grid, "{t} threads");
        assert_eq!(one.dynamic, other.dynamic, "{t} threads");
        assert_eq!(one.map, other.map, "{t} threads");
    }
}

#[test]
fn counts_follow_the_beams() {
    // One scan, one beam along +x from (0, 0): a return at 1.0 m.
    let scan = Scan {
        stamp_s: 0.0,
        // Off the cell lattice (multiples of 5 cm), so no end lies on a cell boundary.
        world_from_sensor: Pose2 {
            x_m: 0.013,
            y_m: 0.013,
            theta_rad: 0.0,
        },
        angle_min_rad: 0.0,
        angle_increment_rad: 0.01,
        ranges_m: vec![1.0],
    };
    let cfg = GridConfig {
        free_space: FreeSpace::Everywhere,
        ..GridConfig::default()
    };
    let (g, _) = build_grid(std::slice::from_ref(&scan), &cfg).unwrap();
    let hit = g.cell_of(&Point2::new(1.013, 0.013)).unwrap();
    let origin = g.cell_of(&Point2::new(0.013, 0.013)).unwrap();
    assert_eq!(g.hits[g.index(hit.0, hit.1)], 1);
    assert_eq!(g.hits.iter().sum::<u32>(), 1);
    // Free marking from the origin cell to 0.90 m: 19 cells, stopping 2 cells short.
    assert_eq!(g.misses.iter().sum::<u32>(), 19);
    for i in origin.0..origin.0 + 19 {
        assert_eq!(g.misses[g.index(i, origin.1)], 1, "cell {i}");
    }
    assert_eq!(g.misses[g.index(hit.0 - 1, hit.1)], 0);
    assert_eq!(g.cell_visits, 19);
    // Judged, only the block of the hit keeps misses (the walk's cells in that block of
    // 16 x 16 cells); the visits are counted all the same.
    let judged = GridConfig::default();
    let (gj, _) = build_grid(std::slice::from_ref(&scan), &judged).unwrap();
    assert_eq!(gj.free_space, FreeSpace::Judged);
    assert_eq!(gj.cell_visits, 19);
    assert!(gj.stored_cells() < g.stored_cells());
    for i in origin.0..origin.0 + 19 {
        let kept = gj.layout.is_stored(i, origin.1);
        assert_eq!(kept, i / 16 == hit.0 / 16, "cell {i}");
        assert_eq!(
            gj.misses[gj.index(i, origin.1)],
            u32::from(kept),
            "cell {i}"
        );
    }

    // A no-return clears up to no_return_clear_m and records no hit.
    let mut nr = scan.clone();
    nr.ranges_m = vec![NO_RETURN, f32::NAN, -1.0];
    let (g, _) = build_grid(&[nr.clone()], &cfg).unwrap();
    assert_eq!(g.hits.iter().sum::<u32>(), 0);
    assert_eq!(g.misses.iter().sum::<u32>(), 201);
    let (gj, _) = build_grid(&[nr], &judged).unwrap();
    assert_eq!(
        (gj.stored_cells(), gj.cell_visits),
        (256, 201),
        "the block of zeros only"
    );
}

#[test]
fn a_cell_hit_once_and_seen_through_often_is_free() {
    // Many beams along +x through y = 0.025, and one short beam ending in their path.
    let mk = |r: f32| Scan {
        stamp_s: 0.0,
        world_from_sensor: Pose2 {
            x_m: 0.0,
            y_m: 0.0,
            theta_rad: 0.0,
        },
        angle_min_rad: 0.0,
        angle_increment_rad: 0.01,
        ranges_m: vec![r],
    };
    let mut scans: Vec<Scan> = (0..10).map(|_| mk(3.0)).collect();
    scans.push(mk(1.5));
    let f = filter_dynamic(&scans, &GridConfig::default()).unwrap();
    assert!(f.dynamic[10][0], "the short beam ends in free space");
    assert!(f.dynamic[..10].iter().all(|m| !m[0]), "the wall beams stay");
    assert_eq!(f.stats.dynamic_beams, 1);
    // With only five beams seen through it (6 observations < min_observations), the
    // cell is not yet free: kept.
    let mut few: Vec<Scan> = (0..5).map(|_| mk(3.0)).collect();
    few.push(mk(1.5));
    let f = filter_dynamic(&few, &GridConfig::default()).unwrap();
    assert_eq!(f.stats.dynamic_beams, 0);
}

#[test]
fn too_many_cells_is_a_limit_error_naming_the_key() {
    let world = simulate(false, 10, 1);
    let cfg = GridConfig {
        max_cells: 1000,
        ..GridConfig::default()
    };
    let err = filter_dynamic(&world.scans, &cfg).unwrap_err();
    assert!(matches!(
        err,
        Error::Limit {
            setting: "grid.max_cells",
            ..
        }
    ));
    assert!(err.to_string().contains("grid.max_cells"), "{err}");
}

/// Issue 32: with `grid.max_cells` raised to the top, a box of micrometre cells is still
/// a clear error (its block directory would pass u32), and it names the setting that
/// helps: coarser cells, not more of them.
#[test]
fn a_box_of_too_many_blocks_names_the_resolution() {
    let world = simulate(false, 10, 1);
    let cfg = GridConfig {
        max_cells: u64::MAX,
        resolution_m: 1e-5,
        ..GridConfig::default()
    };
    let err = filter_dynamic(&world.scans, &cfg).unwrap_err();
    assert!(
        matches!(
            err,
            Error::Limit {
                setting: "grid.resolution_m",
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("coarser cells"), "{err}");
}

#[test]
fn invalid_config_is_an_error() {
    let world = simulate(false, 2, 1);
    for cfg in [
        GridConfig {
            resolution_m: 0.0,
            ..GridConfig::default()
        },
        GridConfig {
            free_ratio: 0.5,
            ..GridConfig::default()
        },
        GridConfig {
            stop_short_m: f64::NAN,
            ..GridConfig::default()
        },
    ] {
        assert!(matches!(
            filter_dynamic(&world.scans, &cfg),
            Err(Error::Config(_))
        ));
    }
}

#[test]
fn empty_and_degenerate_input() {
    let f = filter_dynamic(&[], &GridConfig::default()).unwrap();
    assert_eq!(f.stats.returns, 0);
    assert!(f.map.points.is_empty());
    let bad = Scan {
        stamp_s: 0.0,
        world_from_sensor: Pose2 {
            x_m: f64::NAN,
            y_m: 0.0,
            theta_rad: 0.0,
        },
        angle_min_rad: 0.0,
        angle_increment_rad: 0.01,
        ranges_m: vec![1.0, 2.0],
    };
    let f = filter_dynamic(&[bad], &GridConfig::default()).unwrap();
    assert_eq!(f.stats.dynamic_beams, 0);
}

#[test]
fn pictures_have_the_grid_size_and_show_removed_points_red() {
    let world = simulate(true, 200, 5);
    let f = filter_dynamic(&world.scans, &GridConfig::default()).unwrap();
    let g = render_grid(&f.grid);
    assert_eq!(
        (g.width() as usize, g.height() as usize),
        (f.grid.width, f.grid.height)
    );
    let img = render_filter(&f.map, &f.removed, &f.grid);
    let red = img.pixels().filter(|p| p.0 == [230, 20, 20]).count();
    assert!(red > 0 && red <= f.removed.points.len());
    // A wall cell is dark in the grid picture.
    let (i, j) = f.grid.cell_of(&Point2::new(10.0 - 0.01, 4.0)).unwrap();
    let px = g.get_pixel(i as u32, (f.grid.height - 1 - j) as u32);
    assert!(px.0[0] < 100, "{px:?}");
}

#[test]
fn classification_agrees_with_the_grid_query() {
    let world = simulate(true, 200, 9);
    let cfg = GridConfig::default();
    let f = filter_dynamic(&world.scans, &cfg).unwrap();
    for (s, scan) in world.scans.iter().enumerate() {
        for b in 0..scan.ranges_m.len() {
            let want = scan
                .endpoint_in_world(b)
                .is_some_and(|p| f.grid.ends_in_free_space(&p, cfg.neighbourhood_cells));
            assert_eq!(f.dynamic[s][b], want, "scan {s} beam {b}");
        }
    }
    assert!(f.stats.dynamic_beams > 0);
}

/// The misses counted on the stored blocks are those of the dense grid, cell for cell,
/// and so is everything the filter decides (the hall, with people and a long box), with
/// the free space kept everywhere and only where judged.
#[test]
fn sparse_and_dense_misses_agree() {
    for free_space in [FreeSpace::Everywhere, FreeSpace::Judged] {
        sparse_and_dense_agree(free_space);
    }
}

fn sparse_and_dense_agree(free_space: FreeSpace) {
    let sim = crate::synth::simulate(crate::synth::World::Hall, 1);
    let cfg = GridConfig {
        free_space,
        ..GridConfig::default()
    };
    let dirs = directions(&sim.scans);
    let (dense, _) = build_grid_on(&sim.scans, &dirs, &cfg, None, Some(true)).unwrap();
    let (sparse, _) = build_grid_on(&sim.scans, &dirs, &cfg, None, Some(false)).unwrap();
    assert!(sparse.misses.iter().map(|m| u64::from(*m)).sum::<u64>() > 1_000_000);
    assert_eq!(dense.cell_visits, sparse.cell_visits);
    assert_eq!((dense.width, dense.height), (sparse.width, sparse.height));
    for j in 0..dense.height {
        for i in 0..dense.width {
            let (a, b) = (dense.index(i, j), sparse.index(i, j));
            assert_eq!(dense.hits[a], sparse.hits[b], "hits of cell ({i}, {j})");
            assert_eq!(
                dense.misses[a], sparse.misses[b],
                "misses of cell ({i}, {j})"
            );
            assert_eq!(
                dense.cell_state(a),
                sparse.cell_state(b),
                "state of ({i}, {j})"
            );
        }
    }
    // The sparse layout stores no more than the dense one's non-empty blocks.
    assert!(sparse.stored_cells() <= dense.stored_cells());
}

/// Keeping the misses only in the blocks hit changes nothing the filter decides, on a
/// building (the hall: the dense walk) and on a campus-like spread of two rooms far
/// apart (the block walk), while storing fewer cells; the free-space visits are the
/// same count.
#[test]
fn judged_free_space_decides_as_the_whole() {
    let hall = crate::synth::simulate(crate::synth::World::Hall, 2).scans;
    let mut apart = hall.clone();
    for s in &mut apart[hall.len() / 2..] {
        s.world_from_sensor.x_m += 2000.0;
    }
    for (scans, walk_blocks) in [(hall, false), (apart, true)] {
        let run = |free_space| {
            let cfg = GridConfig {
                free_space,
                ..GridConfig::default()
            };
            filter_dynamic(&scans, &cfg).unwrap()
        };
        let (whole, judged) = (run(FreeSpace::Everywhere), run(FreeSpace::Judged));
        assert!(
            whole.stats.dynamic_beams > 100,
            "{}",
            whole.stats.dynamic_beams
        );
        assert_eq!(whole.dynamic, judged.dynamic);
        assert_eq!(whole.map.points, judged.map.points);
        assert_eq!(whole.stats.cell_visits, judged.stats.cell_visits);
        assert_eq!(whole.stats.occupied_cells, judged.stats.occupied_cells);
        assert_eq!(whole.stats.transient_cells, judged.stats.transient_cells);
        assert_eq!(whole.stats.persistent_cells, judged.stats.persistent_cells);
        assert!(judged.stats.stored_cells < whole.stats.stored_cells);
        assert!(judged.stats.free_cells < whole.stats.free_cells);
        // Which walk ran follows the data (step 3b): the rooms far apart take the
        // block walk.
        let box_cells = (whole.stats.grid_width_cells * whole.stats.grid_height_cells) as u64;
        let sparse = box_cells > DENSE_BOX_CELLS as u64
            && box_cells > (DENSE_BOX_PER_HIT_CELL * judged.grid.stored_cells()) as u64;
        assert_eq!(sparse, walk_blocks, "box {box_cells} cells");
    }
}
