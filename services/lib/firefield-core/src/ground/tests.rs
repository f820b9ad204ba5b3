use nalgebra::{Point2, Point3};

use super::*;
use crate::field::GROUND_PERCENTILE;
use crate::field::{Field, FieldParams, LineOfSight, percentile_linear};
use crate::fire::Caution;
use crate::grid::GridSpec;

fn local(h_robot_m: f64) -> FieldParams {
    FieldParams::new(Caution::default(), h_robot_m, 0.0)
        .unwrap()
        .with_ground(GroundMode::local(DEFAULT_MAX_OBSTACLE_HEIGHT_M).unwrap())
        .unwrap()
}

fn paper(h_robot_m: f64) -> FieldParams {
    FieldParams::new(Caution::default(), h_robot_m, 0.0).unwrap()
}

fn obstacle_at(field: &Field, x: f64, y: f64) -> bool {
    field.obstacle[field.spec.index(field.spec.cell_of(x, y).unwrap())]
}

/// A closed 8 × 8 m room (walls from x, y = ±4 m) with its floor at 0 and a ceiling at
/// 2.6 m, every 5 cm, on a 12 m map at 0.1 m.
pub(crate) fn room() -> (GridSpec, Vec<Point3<f64>>) {
    let spec = GridSpec::square(12.0, 0.1, None).unwrap();
    let mut points = Vec::new();
    let steps = |a: f64, b: f64| {
        let n = ((b - a) / 0.05).round() as usize;
        (0..=n).map(move |k| a + k as f64 * 0.05)
    };
    for x in steps(-3.95, 3.95) {
        for y in steps(-3.95, 3.95) {
            points.push(Point3::new(x, y, 0.0));
            points.push(Point3::new(x, y, 2.6));
        }
    }
    for t in steps(-4.0, 4.0) {
        for z in steps(0.0, 2.6) {
            for (x, y) in [(t, -4.0), (t, 4.0), (-4.0, t), (4.0, t)] {
                points.push(Point3::new(x, y, z));
            }
        }
    }
    (spec, points)
}

#[test]
fn under_a_ceiling_local_mode_finds_the_floor_and_the_walls() {
    let (spec, points) = room();
    let mut heights = HeightGrid::with_returns(spec);
    heights.insert(&points);
    let fires = [];
    let paper = Field::compute(
        &heights,
        Point2::origin(),
        &fires,
        paper(0.5),
        LineOfSight::None,
    );
    // The paper's defect: the ground is the ceiling, and no wall is left.
    assert!((paper.ground_m.unwrap() - 2.6).abs() < 1e-6, "{paper:?}");
    assert_eq!(paper.n_obstacle_cells(), 0);
    let field = Field::compute(
        &heights,
        Point2::origin(),
        &fires,
        local(0.5),
        LineOfSight::None,
    );
    assert!(field.ground_m.unwrap().abs() < 0.01, "{:?}", field.ground_m);
    for t in [-3.5, -1.0, 0.0, 2.2, 3.9] {
        for (x, y) in [(t, -4.0), (t, 4.0), (-4.0, t), (4.0, t)] {
            assert!(obstacle_at(&field, x, y), "a wall at {x},{y}");
        }
    }
    for (x, y) in [(0.0, 0.0), (-3.7, -3.7), (3.7, 2.0), (1.0, -3.7)] {
        assert!(!obstacle_at(&field, x, y), "free at {x},{y}");
    }
    // Exactly the wall cells: four sides of 81 cells, the corners shared.
    let n_wall = (0..spec.len())
        .filter(|&i| {
            let centre = spec.centre(spec.cell(i));
            ((centre.x.abs() - 4.05).abs() < 0.06 && centre.y.abs() < 4.1)
                || ((centre.y.abs() - 4.05).abs() < 0.06 && centre.x.abs() < 4.1)
        })
        .count();
    assert!(field.n_obstacle_cells() <= n_wall + 40, "{}", n_wall);
    assert!(field.n_obstacle_cells() >= 4 * 78);
}

/// A floor every 5 cm over `spec`.
fn floor(spec: &GridSpec, z: impl Fn(f64, f64) -> f64) -> Vec<Point3<f64>> {
    (0..spec.len())
        .map(|i| {
            let centre = spec.centre(spec.cell(i));
            Point3::new(centre.x, centre.y, z(centre.x, centre.y))
        })
        .collect()
}

#[test]
fn a_person_who_walked_away_is_cleared_by_the_beams_through_their_cell() {
    let spec = GridSpec::square(20.0, 0.1, None).unwrap();
    let sensor = Point3::new(0.0, 0.0, 1.0);
    let mut heights = HeightGrid::with_returns(spec);
    heights.insert_scan_from(sensor, &floor(&spec, |_, _| 0.0), 2.0);
    // A person at (3, 0.05): a 1.8 m column of returns.
    let person: Vec<Point3<f64>> = (0..=36)
        .map(|k| Point3::new(3.05, 0.05, f64::from(k) * 0.05))
        .collect();
    heights.insert_scan_from(sensor, &person, 2.0);
    let robot = Point2::origin();
    for params in [paper(0.5), local(0.5)] {
        let field = Field::compute(&heights, robot, &[], params, LineOfSight::None);
        assert!(obstacle_at(&field, 3.05, 0.05), "{params:?}");
    }
    // They walked away: a later scan sees the wall behind, through their cell at 1 m.
    let wall: Vec<Point3<f64>> = (0..=20)
        .map(|k| Point3::new(6.05, 0.05 + f64::from(k - 10) * 0.02, 1.0))
        .collect();
    let (_, changed) = heights.insert_scan_from(sensor, &wall, 2.0);
    let person_cell = spec.index(spec.cell_of(3.05, 0.05).unwrap());
    assert!(changed.contains(&person_cell));
    assert_eq!(heights.returns().unwrap().heights_m(person_cell), vec![0.0]);
    let field = Field::compute(&heights, robot, &[], local(0.5), LineOfSight::None);
    assert!(!obstacle_at(&field, 3.05, 0.05), "cleared in local mode");
    assert!(obstacle_at(&field, 6.05, 0.05), "the wall stays");
    let field = Field::compute(&heights, robot, &[], paper(0.5), LineOfSight::None);
    assert!(obstacle_at(&field, 3.05, 0.05), "the paper's never clears");
}

#[test]
fn beams_that_leave_the_map_clear_the_cells_they_crossed_on_it() {
    // The robot near the map's east edge; a crate in front of it, then the room beyond the map
    // (returns off the grid). The beams to those returns clear the crate's cells on the map, and
    // those from a robot off the map that cross it clear them too.
    let spec = GridSpec::square(10.0, 0.1, None).unwrap();
    let crate_at = |heights: &mut HeightGrid| {
        let column: Vec<Point3<f64>> = (0..=16)
            .flat_map(|k| {
                let z = f64::from(k) * 0.05;
                [Point3::new(2.05, 0.05, z), Point3::new(2.05, 0.15, z)]
            })
            .collect();
        heights.insert_scan_from(Point3::new(4.55, 0.05, 0.6), &column, 2.0);
    };
    let far: Vec<Point3<f64>> = (0..=10)
        .map(|k| Point3::new(-9.0, 0.05 + f64::from(k - 5) * 0.01, 0.6))
        .collect();
    for sensor in [Point3::new(4.55, 0.05, 0.6), Point3::new(7.0, 0.1, 0.6)] {
        let mut heights = HeightGrid::with_returns(spec);
        heights.insert_scan_from(sensor, &floor(&spec, |_, _| 0.0), 2.0);
        crate_at(&mut heights);
        let cell = spec.index(spec.cell_of(2.05, 0.05).unwrap());
        assert!(heights.returns().unwrap().heights_m(cell).len() > 1);
        let (_, changed) = heights.insert_scan_from(sensor, &far, 2.0);
        assert!(changed.contains(&cell), "{sensor:?}");
        assert_eq!(
            heights.returns().unwrap().heights_m(cell),
            vec![0.0],
            "{sensor:?}"
        );
    }
}

#[test]
fn clearing_keeps_the_floor_s_noise_and_a_scan_seen_again_changes_nothing() {
    let spec = GridSpec::square(20.0, 0.1, None).unwrap();
    let sensor = Point3::new(0.05, 0.05, 0.6);
    // A noisy floor (0, 1 or 3 cm) and a 1.5 m wall along y = 1.05 seen at grazing
    // incidence: the beams to its far end pass through its near cells.
    let mut scan = floor(&spec, |x, y| {
        [0.0, 0.01, 0.03][((x + y) * 10.0).round().rem_euclid(3.0) as usize]
    });
    scan.extend((0..400).flat_map(|k| {
        let x = -2.0 + f64::from(k) * 0.01;
        [0.6, 1.0, 1.4].map(|z| Point3::new(x, 1.05, z))
    }));
    let mut heights = HeightGrid::with_returns(spec);
    let (_, first) = heights.insert_scan_from(sensor, &scan, 2.0);
    assert!(!first.is_empty());
    let kept = heights.clone();
    // The same scan again: the grazed wall cells are cleared and seen again, the floor's
    // returns are below any beam's 5 cm: nothing changed, nothing reported.
    let (_, again) = heights.insert_scan_from(sensor, &scan, 2.0);
    assert_eq!(again, Vec::<usize>::new());
    assert_eq!(heights, kept);
    // A cell with floor noise and a box on it, passed over at 0.5 m: the box goes, the
    // noise stays.
    let cell = spec.index(spec.cell_of(-3.05, 0.05).unwrap());
    let returns = heights.returns().unwrap();
    assert_eq!(returns.heights_m(cell).len(), 1);
    heights.insert(&[
        Point3::new(-3.05, 0.05, 0.02),
        Point3::new(-3.05, 0.05, 0.8),
    ]);
    let beyond = [Point3::new(-6.05, 0.05, 0.4)];
    let (_, changed) = heights.insert_scan_from(sensor, &beyond, 2.0);
    assert!(changed.contains(&cell));
    let kept = heights.returns().unwrap().heights_m(cell);
    assert_eq!(kept.len(), 2, "{kept:?}");
    assert!(kept.iter().all(|&h| h < 0.05), "{kept:?}");
}

#[test]
fn beams_that_graze_a_wall_do_not_open_gaps_in_it() {
    let spec = GridSpec::square(20.0, 0.1, None).unwrap();
    // A 1.5 m wall standing in the row y in [1.0, 1.1), seen from (-5, 1.45) at 0.6 m.
    let sensor = Point3::new(-5.05, 1.45, 0.6);
    let wall = |step: f64, heights: &[f64]| -> Vec<Point3<f64>> {
        let n = (4.0 / step).round() as i32;
        (0..=n)
            .flat_map(|k| {
                let x = -2.0 + f64::from(k) * step;
                heights.iter().map(move |&z| Point3::new(x, 1.02, z))
            })
            .collect()
    };
    let mut scan = floor(&spec, |_, _| 0.0);
    scan.extend(wall(0.01, &[0.6, 1.0, 1.4]));
    let mut heights = HeightGrid::with_returns(spec);
    heights.insert_scan_from(sensor, &scan, 2.0);
    // A later scan samples the wall every 0.2 m, as a LiDAR does at grazing incidence: the
    // beams to its far end pass through the free part of the cells it stands in.
    heights.insert_scan_from(sensor, &wall(0.2, &[1.0]), 2.0);
    let returns = heights.returns().unwrap();
    for k in 0..40 {
        let x = -1.95 + f64::from(k) * 0.1;
        let cell = spec.index(spec.cell_of(x, 1.05).unwrap());
        let top = returns.heights_m(cell).last().copied();
        assert!(
            top.is_some_and(|t| t >= 0.6),
            "a gap at x = {x:.2}: {top:?}"
        );
    }
}

#[test]
fn the_updated_ground_is_the_ground_computed_afresh() {
    let spec = GridSpec::new(240, 180, 0.1, -12.0, -9.0).unwrap();
    let mut rng = crate::rng::SplitMix64::new(11);
    let mut heights = HeightGrid::with_returns(spec);
    // A noisy floor over two thirds of the map, a raised platform, a few walls.
    let first: Vec<Point3<f64>> = (0..30_000)
        .map(|_| {
            let (x, y) = (rng.range(-12.0, 4.0), rng.range(-9.0, 9.0));
            let z = if x > 0.0 && y > 3.0 { 0.4 } else { 0.0 } + rng.range(-0.02, 0.02);
            Point3::new(x, y, z)
        })
        .collect();
    heights.insert(&first);
    for step in [0.0, 0.01] {
        let mut ground = LocalGround::compute(&heights, step);
        let mut h = heights.clone();
        for k in 0..30 {
            // New ground seen further out, lower floors under old returns, walls.
            let scan: Vec<Point3<f64>> = (0..400)
                .map(|_| {
                    let (x, y) = (rng.range(-12.0, 12.0), rng.range(-9.0, 9.0));
                    let z = if k % 3 == 0 {
                        rng.range(0.0, 2.0)
                    } else {
                        rng.range(-0.3, 0.05)
                    };
                    Point3::new(x, y, z)
                })
                .collect();
            let (_, changed) = h.insert_changed(&scan);
            let before = ground.ground_m.clone();
            let moved = ground.update(&h, &changed);
            let fresh = LocalGround::compute(&h, step);
            assert_eq!(ground, fresh, "step {step}, scan {k}");
            assert_eq!(moved, before != fresh.ground_m, "step {step}, scan {k}");
        }
    }
}

#[test]
fn a_ramp_and_a_step_are_ground_in_local_mode() {
    let spec = GridSpec::new(400, 100, 0.1, -10.0, -5.0).unwrap();
    // Flat at 0 up to x = 0, a ramp rising 1 m over 10 m, flat at 1 m beyond x = 10.
    let ramp = floor(&spec, |x, _| (x * 0.1).clamp(0.0, 1.0));
    // Flat at 0, a 0.3 m step up at x = 10.
    let step = floor(&spec, |x, _| if x >= 10.0 { 0.3 } else { 0.0 });
    let robot = Point2::new(-8.0, 0.0);
    // The upper level from where less than a fifth of the 10 m around its blocks is lower.
    for (what, points, h_robot_m, upper_x) in [("ramp", ramp, 0.5, 12.0), ("step", step, 0.2, 16.0)]
    {
        let mut heights = HeightGrid::with_returns(spec);
        heights.insert(&points);
        let upper: Vec<usize> = (0..spec.len())
            .filter(|&i| spec.centre(spec.cell(i)).x > upper_x)
            .collect();
        let field = Field::compute(&heights, robot, &[], paper(h_robot_m), LineOfSight::None);
        assert!(upper.iter().all(|&i| field.obstacle[i]), "{what}: paper");
        let field = Field::compute(&heights, robot, &[], local(h_robot_m), LineOfSight::None);
        assert_eq!(field.ground_m, Some(0.0), "{what}");
        assert!(upper.iter().all(|&i| !field.obstacle[i]), "{what}: local");
        // Nothing below on the lower level either.
        assert!(
            (0..spec.len())
                .filter(|&i| spec.centre(spec.cell(i)).x < -1.0)
                .all(|i| !field.obstacle[i]),
            "{what}"
        );
    }
}

#[test]
fn a_hanging_lamp_above_the_obstacle_height_is_not_an_obstacle() {
    let spec = GridSpec::square(10.0, 0.1, None).unwrap();
    let mut points = floor(&spec, |_, _| 0.0);
    // A lamp at 2.4 m, and a shelf at 1.5 m (within 2 m of the floor).
    for k in 0..10 {
        let d = f64::from(k) * 0.02;
        points.push(Point3::new(1.0 + d, 1.0, 2.4));
        points.push(Point3::new(-2.0 + d, 1.0, 1.5));
    }
    let mut heights = HeightGrid::new(spec);
    heights.insert(&points);
    let field = Field::compute(
        &heights,
        Point2::origin(),
        &[],
        local(0.5),
        LineOfSight::None,
    );
    assert!(!obstacle_at(&field, 1.05, 1.05));
    assert!(obstacle_at(&field, -1.95, 1.05));
    let field = Field::compute(
        &heights,
        Point2::origin(),
        &[],
        paper(0.5),
        LineOfSight::None,
    );
    assert!(obstacle_at(&field, 1.05, 1.05), "the paper's lamp");
}

#[test]
fn the_block_ground_is_the_percentile_of_the_floors_within_ten_metres() {
    let spec = GridSpec::new(300, 260, 0.1, -12.0, -9.0).unwrap();
    let mut rng = crate::rng::SplitMix64::new(4);
    let mut heights = HeightGrid::with_returns(spec);
    let points: Vec<Point3<f64>> = (0..60_000)
        .map(|_| {
            Point3::new(
                rng.range(-12.0, 18.0),
                rng.range(-9.0, 17.0),
                rng.range(-1.0, 3.0),
            )
        })
        .collect();
    heights.insert(&points);
    let ground = LocalGround::compute(&heights, 0.0);
    let returns = heights.returns().unwrap();
    let bs = ground.block_cells;
    for b in [
        0,
        7,
        40,
        ground.ground_m.len() - 1,
        ground.ground_m.len() / 2,
    ] {
        let (br, bc) = (b / ground.blocks_wide, b % ground.blocks_wide);
        let mid = |start: usize, n: usize| (start + (start + bs).min(n)) as f64 * 0.5;
        let x = spec.origin_x_m() + mid(bc * bs, spec.width()) * 0.1;
        let y = spec.origin_y_m() + mid(br * bs, spec.height()) * 0.1;
        let mut local: Vec<f64> = (0..spec.len())
            .filter(|&i| {
                let (r, c) = spec.cell(i);
                let xc = spec.origin_x_m() + mid(c / bs * bs, spec.width()) * 0.1;
                let yc = spec.origin_y_m() + mid(r / bs * bs, spec.height()) * 0.1;
                (xc - x).powi(2) + (yc - y).powi(2) <= 100.0
            })
            .filter_map(|i| returns.floor_m(i))
            .collect();
        let want = percentile_linear(&mut local, GROUND_PERCENTILE);
        assert_eq!(ground.ground_m[b], want, "block {b}");
    }
}

#[test]
fn parameters_saved_before_the_ground_mode_load_in_the_papers_mode() {
    let old = r#"{"caution":1.0,"h_robot_m":0.5,"robot_radius_m":0.2,"ground_step_m":0.01}"#;
    let params: FieldParams = serde_json::from_str(old).unwrap();
    assert_eq!(params.ground_mode(), GroundMode::Paper);
    let local = params.with_local_ground();
    let json = serde_json::to_string(&local).unwrap();
    assert_eq!(serde_json::from_str::<FieldParams>(&json).unwrap(), local);
    assert_eq!(
        local.ground_mode().max_obstacle_height_m(),
        Some(DEFAULT_MAX_OBSTACLE_HEIGHT_M)
    );
    assert!(
        params
            .with_ground(GroundMode::Local {
                max_obstacle_height_m: -1.0
            })
            .is_err()
    );
}

#[test]
fn a_full_cell_keeps_its_floor_and_top_and_merges_the_nearest() {
    let mut slot = [EMPTY; RETURNS_PER_CELL];
    for q in [50, 0, 100, 10, 260, 120, 200, 230] {
        assert!(add(&mut slot, q));
    }
    assert!(!add(&mut slot, 100), "already kept");
    // Full: without 5 the gap is 0..10, the narrowest; the floor stays, 5 goes.
    assert!(!add(&mut slot, 5));
    assert_eq!(values(&slot), &[0, 10, 50, 100, 120, 200, 230, 260]);
    // Without 255 the gap is 230..260; without 0, -3..10: 0 goes, -3 is the floor.
    assert!(!add(&mut slot, 255));
    assert!(add(&mut slot, -3));
    assert_eq!(values(&slot), &[-3, 10, 50, 100, 120, 200, 230, 260]);
    assert!(clear(&mut slot));
    assert_eq!(values(&slot), &[-3]);
    assert!(!clear(&mut slot));
    assert_eq!(quantise(1e9), 32767);
    assert_eq!(quantise(-1e9), -32767);
    assert!(GroundMode::local(0.0).is_err());
    assert!(GroundMode::local(f64::NAN).is_err());
    assert_eq!(
        GroundMode::local(2.0).unwrap().max_obstacle_height_m(),
        Some(2.0)
    );
}

#[test]
fn a_cell_is_clearable_exactly_when_clearing_changes_it() {
    // Random sets of returns (up to the cap, so some merge), tested against `clear` itself:
    // the shortcut the beams take must skip only cells that clearing leaves as they are.
    let mut rng = crate::rng::SplitMix64::new(41);
    let mut seen = [false; 2];
    for _ in 0..20_000 {
        let mut slot = EMPTY_SLOT;
        let base = rng.range(-2.0, 2.0);
        for _ in 0..(rng.next_u64() % 12) {
            // Mostly near the floor, where the band decides.
            let z = base + rng.range(0.0, 1.0).powi(3) * 2.5;
            add(&mut slot, quantise(z));
        }
        let Some(floor_q) = returns::floor(&slot) else {
            continue;
        };
        let mut after = slot;
        let changed = clear(&mut after);
        assert_eq!(clearable(&slot, floor_q), changed, "{slot:?}");
        seen[usize::from(changed)] = true;
    }
    assert_eq!(seen, [true, true]);
}

#[test]
fn the_order_of_a_scan_s_beams_changes_nothing_it_clears() {
    // Beams in a row that end in one cell walk their line once; shuffled, every beam walks its
    // own. A map with clutter to clear (boxes and posts up to 3 m) must come out the same either
    // way, cell for cell: in the sensor's order (ring by ring: neighbouring beams of a ring end
    // together) and azimuth by azimuth with the rings downwards (the rings' returns on a wall
    // end together, the highest first, which a low obstacle cap keeps from clearing).
    let spec = GridSpec::square(30.0, 0.1, None).unwrap();
    let sensor = Point3::new(0.3, -0.2, 0.5);
    let mut rng = crate::rng::SplitMix64::new(7);
    let mut clutter: Vec<Point3<f64>> = Vec::new();
    for _ in 0..300 {
        let (x, y) = (rng.range(-14.0, 14.0), rng.range(-14.0, 14.0));
        let top = rng.range(0.1, 3.0);
        clutter.extend((0..8).map(|k| Point3::new(x, y, top * f64::from(k) / 7.0)));
    }
    let rings: Vec<Point3<f64>> = crate::workload::ring_scan(0.5, 900, 6.0, 20.0)
        .into_iter()
        .map(|p| p + sensor.coords - nalgebra::Vector3::new(0.0, 0.0, 0.5))
        .collect();
    let mut by_azimuth = rings.clone();
    let azimuth = |p: &Point3<f64>| ((p.y - sensor.y).atan2(p.x - sensor.x) * 1e6).round();
    by_azimuth.sort_by(|a, b| azimuth(a).total_cmp(&azimuth(b)).then(b.z.total_cmp(&a.z)));
    let mut shuffled = rings.clone();
    crate::workload::shuffle(&mut shuffled, &mut rng);
    let mut before = HeightGrid::with_returns(spec);
    before.insert_scan_from(sensor, &floor(&spec, |_, _| 0.0), 2.0);
    before.insert(&clutter);
    for max_obstacle_height_m in [2.0, 0.6] {
        let clear = |scan: &[Point3<f64>]| {
            let mut heights = before.clone();
            let (_, mut changed) = heights.insert_scan_from(sensor, scan, max_obstacle_height_m);
            changed.sort_unstable();
            (heights, changed)
        };
        let (expected, changed) = clear(&shuffled);
        assert!(changed.len() > 100, "{} cells changed", changed.len());
        assert_ne!(expected, before);
        for scan in [&rings, &by_azimuth] {
            let (heights, changed_too) = clear(scan);
            assert_eq!(changed_too, changed, "cap {max_obstacle_height_m}");
            assert_eq!(heights, expected, "cap {max_obstacle_height_m}");
        }
    }
}

#[test]
fn clearable_bits_are_the_cells_clearable_one_by_one() {
    // The walk's bit per cell against the cell's own test, on chunks of random returns (some
    // cells empty, some full and merged), on a grid whose width is not a multiple of a chunk.
    let spec = GridSpec::new(203, 7, 0.1, 0.0, 0.0).unwrap();
    let mut rng = crate::rng::SplitMix64::new(43);
    let mut returns = Returns::new(spec.len());
    for i in 0..spec.len() {
        if rng.next_u64() % 5 == 0 {
            continue;
        }
        let base = rng.range(-2.0, 2.0);
        for _ in 0..(rng.next_u64() % 12) {
            returns.add(i, base + rng.range(0.0, 1.0).powi(3) * 2.5);
        }
    }
    let mut seen = [0; 2];
    for k in 0..spec.len().div_ceil(returns::CHUNK_CELLS) + 2 {
        let bits = returns.clearable_bits(k);
        for j in 0..returns::CHUNK_CELLS {
            let i = k * returns::CHUNK_CELLS + j;
            let one_by_one = returns
                .slot(i)
                .and_then(|slot| returns::floor(slot).map(|f| clearable(slot, f)))
                .unwrap_or(false);
            assert_eq!(bits >> j & 1 == 1, one_by_one, "cell {i}");
            seen[usize::from(one_by_one)] += 1;
        }
    }
    assert!(seen[0] > 200 && seen[1] > 200, "{seen:?}");
}

/// Free-space clearing as the module describes it, beam by beam and cell by cell along each
/// beam's whole Bresenham line, without the walk's shortcuts (grouped lines, the span, the
/// candidates' bits, the early end): the cells it changed, sorted.
fn clear_naively(
    spec: &GridSpec,
    returns: &mut Returns,
    origin: Point3<f64>,
    points: &[Point3<f64>],
    max_obstacle_height_m: f64,
) -> Vec<usize> {
    let (w, h) = (spec.width() as i64, spec.height() as i64);
    let mut protected = vec![false; spec.len()];
    for p in points.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
        let Some((row, col)) = spec.cell_of(p.x, p.y) else {
            continue;
        };
        let floor_m = returns.floor_m(spec.index((row, col)));
        if floor_m.is_some_and(|f| p.z - f < CLEAR_ABOVE_FLOOR_M) {
            continue;
        }
        for (r, c) in (-1..=1).flat_map(|dr| (-1..=1).map(move |dc| (dr, dc))) {
            let (r, c) = (row as i64 + r, col as i64 + c);
            if (0..h).contains(&r) && (0..w).contains(&c) {
                protected[(r * w + c) as usize] = true;
            }
        }
    }
    let from = clearing::signed_cell(spec, origin.x, origin.y).unwrap();
    let mut changed = Vec::new();
    for p in points.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
        let (dx, dy) = (p.x - origin.x, p.y - origin.y);
        let len2 = dx * dx + dy * dy;
        if len2 == 0.0 {
            continue;
        }
        let scale = (MAX_CLEAR_RANGE_M / len2.sqrt()).min(1.0);
        let to = clearing::signed_cell(spec, origin.x + dx * scale, origin.y + dy * scale).unwrap();
        los::bresenham(from, to, |r, c| {
            if (r, c) == from || (r, c) == to || !(0..h).contains(&r) || !(0..w).contains(&c) {
                return true;
            }
            let i = (r * w + c) as usize;
            let Some(floor_m) = returns.floor_m(i) else {
                return true;
            };
            let centre = spec.centre((r as usize, c as usize));
            let t =
                (((centre.x - origin.x) * dx + (centre.y - origin.y) * dy) / len2).clamp(0.0, 1.0);
            let above = origin.z + t * (p.z - origin.z) - floor_m;
            let sees_free = (CLEAR_ABOVE_FLOOR_M..=max_obstacle_height_m).contains(&above);
            if !protected[i] && sees_free && returns.slot_mut(i).is_some_and(clear) {
                changed.push(i);
            }
            true
        });
    }
    changed.sort_unstable();
    changed
}

#[test]
fn clearing_is_the_naive_walk_of_every_beam() {
    // Clutter to clear (boxes and posts up to 3 m) on a floor, scanned from sensors in the map,
    // at its edge and off it, with scans that reach past the map and past the clearing range
    // (and a point that is not finite): the walk clears exactly the cells the naive walk does.
    let spec = GridSpec::new(300, 200, 0.1, -15.0, -10.0).unwrap();
    let mut rng = crate::rng::SplitMix64::new(11);
    let mut clutter: Vec<Point3<f64>> = Vec::new();
    for _ in 0..400 {
        let (x, y) = (rng.range(-15.0, 15.0), rng.range(-10.0, 10.0));
        let top = rng.range(0.1, 3.0);
        clutter.extend((0..8).map(|k| Point3::new(x, y, top * f64::from(k) / 7.0)));
    }
    let mut before = HeightGrid::with_returns(spec);
    before.insert(&floor(&spec, |x, y| 0.01 * ((x * 3.0).sin() + y.cos())));
    before.insert(&clutter);
    let mut total = 0;
    for sensor in [
        Point3::new(0.3, -0.2, 0.5),
        Point3::new(14.93, 9.97, 1.2),
        Point3::new(-19.0, 3.0, 0.8),
    ] {
        let mut scan: Vec<Point3<f64>> = crate::workload::ring_scan(0.5, 600, 9.0, 25.0)
            .into_iter()
            .map(|p| p + sensor.coords - nalgebra::Vector3::new(0.0, 0.0, 0.5))
            .collect();
        scan.extend((0..500).map(|_| {
            let (a, r) = (rng.range(0.0, std::f64::consts::TAU), rng.range(0.5, 60.0));
            Point3::new(
                sensor.x + r * a.cos(),
                sensor.y + r * a.sin(),
                rng.range(0.0, 2.5),
            )
        }));
        scan.push(Point3::new(f64::NAN, 0.0, 0.0));
        for max_obstacle_height_m in [2.0, 0.6] {
            let mut expected = before.returns().unwrap().clone();
            let naive = clear_naively(&spec, &mut expected, sensor, &scan, max_obstacle_height_m);
            let mut returns = before.returns().unwrap().clone();
            let mut cleared = Vec::new();
            clear_beams(
                &spec,
                &mut returns,
                sensor,
                &scan,
                max_obstacle_height_m,
                &mut cleared,
            );
            let mut walked: Vec<usize> = cleared.iter().map(|&(i, _)| i).collect();
            walked.sort_unstable();
            assert_eq!(walked, naive, "{sensor:?}, cap {max_obstacle_height_m}");
            assert!(
                returns == expected,
                "{sensor:?}, cap {max_obstacle_height_m}"
            );
            total += naive.len();
            assert!(
                naive.len() > 40 || max_obstacle_height_m < 1.0,
                "{sensor:?}"
            );
        }
    }
    assert!(total > 500, "{total} cells cleared");
}

#[test]
fn clearing_reaches_the_first_and_last_rows_and_columns_of_a_short_scan() {
    // Scans of floor returns a few metres off (they protect nothing), all two rows (or two
    // columns) from the sensor's: the lines' cells span a small box of the map, and boxes stand
    // in its first and last rows (or columns), which the lines' first and last steps cross.
    let spec = GridSpec::square(20.0, 0.1, None).unwrap();
    let sensor = Point3::new(0.05, 0.05, 1.5);
    let steps = |a: f64, b: f64| {
        (0..=(((b - a) / 0.1).round() as i32)).map(move |k| a + 0.1 * f64::from(k))
    };
    for across in [false, true] {
        // (along, across) to (x, y): the scan along x, or along y.
        let at = |along: f64, off: f64| if across { (off, along) } else { (along, off) };
        let boxes: Vec<(f64, f64)> = steps(0.55, 0.85)
            .map(|a| at(a, 0.05))
            .chain(steps(2.55, 2.95).map(|a| at(a, 0.25)))
            .collect();
        let mut before = HeightGrid::with_returns(spec);
        before.insert(&floor(&spec, |_, _| 0.0));
        for &(x, y) in &boxes {
            before.insert(&[Point3::new(x, y, 0.0), Point3::new(x, y, 0.3)]);
        }
        let scan: Vec<Point3<f64>> = steps(3.05, 4.55)
            .map(|a| {
                let (x, y) = at(a, 0.25);
                Point3::new(x, y, 0.0)
            })
            .collect();
        let mut expected = before.returns().unwrap().clone();
        let naive = clear_naively(&spec, &mut expected, sensor, &scan, 2.0);
        for (row_of_sensor, boxes) in [(true, &boxes[..4]), (false, &boxes[4..])] {
            let cleared = boxes
                .iter()
                .filter(|&&(x, y)| naive.contains(&spec.index(spec.cell_of(x, y).unwrap())))
                .count();
            assert!(
                cleared > 0,
                "across {across}, the sensor's {row_of_sensor}: {naive:?}"
            );
        }
        let mut returns = before.returns().unwrap().clone();
        let mut cleared = Vec::new();
        clear_beams(&spec, &mut returns, sensor, &scan, 2.0, &mut cleared);
        let mut walked: Vec<usize> = cleared.iter().map(|&(i, _)| i).collect();
        walked.sort_unstable();
        assert_eq!(walked, naive, "across {across}");
        assert!(returns == expected, "across {across}");
    }
}
