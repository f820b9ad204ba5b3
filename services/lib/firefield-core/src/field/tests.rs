//! Algorithm 1's tests: the field's parts and the whole.

use nalgebra::{Point2, Point3};

use super::*;
use crate::fire::Caution;
use crate::{footprint, los};

#[test]
fn percentile_matches_numpy_linear() {
    // np.percentile([1, 2, 3, 4, 10], 20) = 1.8; np.percentile([5], 20) = 5.
    assert!(
        (percentile_linear(&mut [10.0, 2.0, 4.0, 1.0, 3.0], 20.0).unwrap() - 1.8).abs() < 1e-12
    );
    assert_eq!(percentile_linear(&mut [5.0], 20.0), Some(5.0));
    assert_eq!(percentile_linear(&mut [], 20.0), None);
    // np.percentile(range(11), 20) = 2.0 exactly (no interpolation).
    let mut v: Vec<f64> = (0..11).map(f64::from).rev().collect();
    assert_eq!(percentile_linear(&mut v, 20.0), Some(2.0));
}

#[test]
fn ground_is_local_to_the_robot() {
    let spec = GridSpec::square(40.0, 1.0, None).unwrap();
    let mut h = HeightGrid::new(spec);
    // Ground at 0 near the robot, a raised plateau at 5 m beyond 10 m.
    let mut pts = Vec::new();
    for i in -20..20 {
        for j in -20..20 {
            let (x, y) = (f64::from(i) + 0.5, f64::from(j) + 0.5);
            let z = if x > 5.0 { 5.0 } else { 0.0 };
            pts.push(Point3::new(x, y, z));
        }
    }
    pts.push(Point3::new(f64::NAN, 0.0, 0.0));
    pts.push(Point3::new(100.0, 0.0, 0.0));
    let stats = h.insert(&pts);
    assert_eq!((stats.n_invalid, stats.n_outside), (1, 1));
    // The filter: not finite first (also in z), then outside; the cell's row-major index.
    assert_eq!(
        lidar_cell(&spec, &Point3::new(1e9, 0.0, f64::INFINITY)),
        Err(DroppedPoint::Invalid)
    );
    assert_eq!(
        lidar_cell(&spec, &Point3::new(100.0, 0.0, 0.0)),
        Err(DroppedPoint::Outside)
    );
    assert_eq!(
        lidar_cell(&spec, &Point3::new(-19.5, -18.5, 3.0)),
        Ok(spec.index((1, 0)))
    );
    // Nothing above 0 lies within 10 m of (-10, 0); nothing at 0 within 10 m of (17, 0).
    assert_eq!(h.local_ground_m(-10.0, 0.0), Some(0.0));
    assert_eq!(h.local_ground_m(17.0, 0.0), Some(5.0));
    let obstacles = h.obstacles(h.local_ground_m(-10.0, 0.0), 0.5);
    assert_eq!(obstacles.iter().filter(|&&o| o).count(), 15 * 40);
    assert!(
        !h.obstacles(h.local_ground_m(17.0, 0.0), 0.5)
            .iter()
            .any(|&o| o)
    );
    assert!(HeightGrid::new(spec).local_ground_m(0.0, 0.0).is_none());
}

#[test]
fn inflation_is_a_disk_of_the_robot_radius() {
    let spec = GridSpec::new(21, 21, 0.1, 0.0, 0.0).unwrap();
    let mut obstacle = vec![false; spec.len()];
    obstacle[spec.index((10, 10))] = true;
    let inflated = inflate(&spec, &obstacle, 0.3);
    for (i, &cell) in inflated.iter().enumerate() {
        let (r, c) = spec.cell(i);
        let d2 = (r as f64 - 10.0).powi(2) + (c as f64 - 10.0).powi(2);
        assert_eq!(cell, d2 <= 9.0, "cell {r},{c}");
    }
    assert_eq!(inflate(&spec, &obstacle, 0.0), obstacle);
    assert!(
        !inflate(&spec, &vec![false; spec.len()], 1.0)
            .iter()
            .any(|&b| b)
    );
}

#[test]
fn distance_transform_equals_brute_force() {
    let spec = GridSpec::new(13, 9, 1.0, 0.0, 0.0).unwrap();
    let mask: Vec<bool> = (0..spec.len()).map(|i| (i * 7919) % 23 == 0).collect();
    let d = squared_distance_cells(&spec, &mask);
    for (i, &got) in d.iter().enumerate() {
        let (r, c) = spec.cell(i);
        let brute = (0..spec.len())
            .filter(|&j| mask[j])
            .map(|j| {
                let (rj, cj) = spec.cell(j);
                (r as f64 - rj as f64).powi(2) + (c as f64 - cj as f64).powi(2)
            })
            .fold(f64::INFINITY, f64::min);
        assert_eq!(got, brute);
    }
}

#[test]
fn a_wall_casts_a_heat_shadow() {
    let spec = GridSpec::square(10.0, 0.1, None).unwrap();
    let mut obstacle = vec![false; spec.len()];
    // A wall along y = 1 m from x = -2 to 2.
    for col in 30..70 {
        obstacle[spec.index((60, col))] = true;
    }
    let fire = Fire::from_radius(0.0, 0.0, 0.3).unwrap();
    let (flux, inside) = heat_flux(&spec, &obstacle, &[fire], LineOfSight::Bresenham);
    let behind = spec.cell_of(0.0, 2.0).unwrap();
    let open = spec.cell_of(0.0, -2.0).unwrap();
    assert_eq!(flux[spec.index(behind)], 0.0);
    assert!((f64::from(flux[spec.index(open)]) - fire.flux_at_w_m2(0.05, -1.95)).abs() < 1e-2);
    assert!(inside[spec.index(spec.cell_of(0.0, 0.0).unwrap())]);
    let (open_flux, _) = heat_flux(&spec, &obstacle, &[fire], LineOfSight::None);
    assert!(open_flux[spec.index(behind)] > 0.0);
}

/// One fire seen from everywhere: every cell's flux is `Fire::flux_at_w_m2` of its centre,
/// rounded to f32, bit for bit, in each line-of-sight mode and in the full update.
#[test]
fn the_field_is_the_fires_flux_kernel_at_each_cell_centre() {
    let spec = GridSpec::new(37, 23, 0.17, -3.1, -1.9).unwrap();
    let obstacle = vec![false; spec.len()];
    let fire = Fire::from_power(0.4, 0.3, 78_500.0).unwrap();
    let want: Vec<u32> = (0..spec.len())
        .map(|i| {
            let centre = spec.centre(spec.cell(i));
            (fire.flux_at_w_m2(centre.x, centre.y) as f32).to_bits()
        })
        .collect();
    let bits = |flux: &[f32]| flux.iter().map(|q| q.to_bits()).collect::<Vec<_>>();
    let heights = heights_of(spec, &obstacle);
    for mode in [
        LineOfSight::Bresenham,
        LineOfSight::Linear,
        LineOfSight::None,
    ] {
        let (flux, _) = heat_flux(&spec, &obstacle, &[fire], mode);
        assert_eq!(bits(&flux), want, "{mode:?}");
        let field = Field::compute(
            &heights,
            Point2::origin(),
            &[fire],
            FieldParams::default(),
            mode,
        );
        assert_eq!(bits(&field.heat_flux_w_m2), want, "{mode:?}");
    }
}

#[test]
fn fires_add_up() {
    let spec = GridSpec::square(10.0, 0.1, None).unwrap();
    let obstacle = vec![false; spec.len()];
    let a = Fire::from_power(-2.0, 0.0, 50_000.0).unwrap();
    let b = Fire::from_power(2.0, 0.0, 20_000.0).unwrap();
    let (fa, _) = heat_flux(&spec, &obstacle, &[a], LineOfSight::Bresenham);
    let (fb, _) = heat_flux(&spec, &obstacle, &[b], LineOfSight::Bresenham);
    let (fab, _) = heat_flux(&spec, &obstacle, &[a, b], LineOfSight::Bresenham);
    for i in 0..spec.len() {
        assert!((fab[i] - (fa[i] + fb[i])).abs() <= 1e-3 * fab[i].max(1.0));
    }
}

/// The heat flux as it was computed before it went row-parallel: one cell at a time, fires
/// in order, per-cell Bresenham rays.
fn sequential_heat_flux(
    spec: &GridSpec,
    obstacle: &[bool],
    fires: &[Fire],
    occlusion: bool,
) -> (Vec<f32>, Vec<bool>) {
    let mut flux = vec![0.0f64; spec.len()];
    let mut inside = vec![false; spec.len()];
    for fire in fires {
        // A burning object's own cells do not shade it.
        let seen = footprint::obstacles_seen_by(spec, obstacle, fire);
        let rays = los::Rays::new(spec, &seen, fire.xy_m());
        let kernel = fire.flux_kernel();
        for i in 0..spec.len() {
            let centre = spec.centre(spec.cell(i));
            let d2 = kernel.d2_m2(centre.x, centre.y);
            if kernel.is_inside(d2) {
                inside[i] = true;
            }
            if !occlusion || rays.clear(spec.cell(i)) {
                flux[i] += kernel.at_d2_w_m2(d2);
            }
        }
    }
    (flux.into_iter().map(|q| q as f32).collect(), inside)
}

/// Walls and boxes on a grid, fires inside and one off the grid.
/// Heights observed in every cell: 2 m on `obstacle`, the floor elsewhere.
fn heights_of(spec: GridSpec, obstacle: &[bool]) -> HeightGrid {
    let mut heights = HeightGrid::new(spec);
    let points: Vec<Point3<f64>> = (0..spec.len())
        .map(|i| {
            let centre = spec.centre(spec.cell(i));
            Point3::new(centre.x, centre.y, if obstacle[i] { 2.0 } else { 0.0 })
        })
        .collect();
    heights.insert(&points);
    heights
}

fn walled_scene(w: usize, h: usize, seed: u64) -> (GridSpec, Vec<bool>, Vec<Fire>) {
    let spec = GridSpec::new(w, h, 0.1, -(w as f64) * 0.05, -(h as f64) * 0.05).unwrap();
    let mut rng = crate::rng::SplitMix64::new(seed);
    let mut obstacle = vec![false; spec.len()];
    for k in 0..12 {
        let (r0, c0) = (
            (rng.unit() * h as f64) as usize,
            (rng.unit() * w as f64) as usize,
        );
        let len = 10 + (rng.unit() * 60.0) as usize;
        for t in 0..len {
            let (r, c) = if k % 2 == 0 {
                (r0, c0 + t)
            } else {
                (r0 + t, c0)
            };
            if r < h && c < w {
                obstacle[r * w + c] = true;
            }
        }
    }
    let (hx, hy) = (w as f64 * 0.05, h as f64 * 0.05);
    let fires = vec![
        Fire::from_power(rng.range(-hx, hx), rng.range(-hy, hy), 78_500.0).unwrap(),
        Fire::from_power(rng.range(-hx, hx), rng.range(-hy, hy), 200_000.0).unwrap(),
        Fire::from_power(hx + 3.0, 0.5, 50_000.0).unwrap(),
    ];
    (spec, obstacle, fires)
}

#[test]
fn the_heat_flux_is_the_same_bit_for_bit_sequential_or_parallel_in_every_mode() {
    // 330 × 250 cells: above the parallel threshold; 90 × 70: below it.
    for (w, h) in [(330, 250), (90, 70)] {
        let (spec, obstacle, fires) = walled_scene(w, h, w as u64);
        let want = sequential_heat_flux(&spec, &obstacle, &fires, true);
        let open = sequential_heat_flux(&spec, &obstacle, &fires, false);
        // Bresenham and the linear shadow casting agree on every cell, to the bit.
        assert_eq!(
            heat_flux(&spec, &obstacle, &fires, LineOfSight::Bresenham),
            want
        );
        assert_eq!(
            heat_flux(&spec, &obstacle, &fires, LineOfSight::Linear),
            want
        );
        assert_eq!(heat_flux(&spec, &obstacle, &fires, LineOfSight::None), open);
        // The walls do cast shadows here.
        assert!(want.0.iter().zip(&open.0).filter(|(a, b)| a != b).count() > 100);
    }
}

#[test]
fn the_field_update_is_the_same_bit_for_bit_above_and_below_the_parallel_threshold() {
    // The same scene computed on a grid above the threshold and cut into windows below it:
    // obstacles and blend are per cell, so each window must equal its part of the whole.
    let spec = GridSpec::new(400, 200, 0.1, 0.0, 0.0).unwrap();
    let mut rng = crate::rng::SplitMix64::new(3);
    let mut heights = HeightGrid::new(spec);
    let points: Vec<Point3<f64>> = (0..200_000)
        .map(|i| {
            let z = if i % 50 == 0 {
                2.0
            } else {
                rng.range(0.0, 0.1)
            };
            Point3::new(rng.range(0.0, 40.0), rng.range(0.0, 20.0), z)
        })
        .collect();
    heights.insert(&points);
    let ground = heights.local_ground_m(20.0, 10.0);
    let obstacle = heights.obstacles(ground, 0.5);
    let flux: Vec<f32> = (0..spec.len()).map(|i| (i % 5000) as f32).collect();
    let inside: Vec<bool> = (0..spec.len()).map(|i| i % 77 == 0).collect();
    let occupancy = blend_occupancy(&obstacle, &flux, &inside, 2500.0);
    for start in (0..spec.len()).step_by(20_000) {
        let end = start + 20_000;
        let expect: Vec<bool> = heights.heights_m()[start..end]
            .iter()
            .map(|&h| f64::from(h) - ground.unwrap() > 0.5)
            .collect();
        assert_eq!(obstacle[start..end], expect[..]);
        let part = blend_occupancy(
            &obstacle[start..end],
            &flux[start..end],
            &inside[start..end],
            2500.0,
        );
        assert_eq!(occupancy[start..end], part[..]);
    }
    assert!(obstacle.iter().any(|&o| o) && !obstacle.iter().all(|&o| o));
}

#[test]
fn the_fused_full_update_equals_its_stages_bit_for_bit() {
    // Field::compute runs flux and blend in one pass; it must equal the public stages.
    for (w, h) in [(330, 250), (90, 70)] {
        let (spec, obstacle, mut fires) = walled_scene(w, h, 7 + w as u64);
        // A fire whose hemisphere covers many cells, at the map's edge.
        fires.push(Fire::from_power(-(w as f64) * 0.05, 0.3, 2_000_000.0).unwrap());
        let heights = heights_of(spec, &obstacle);
        for radius_m in [0.0, 0.25] {
            let params = FieldParams::new(Caution::default(), 0.5, radius_m).unwrap();
            for mode in [LineOfSight::Linear, LineOfSight::None] {
                let field = Field::compute(&heights, Point2::origin(), &fires, params, mode);
                assert_eq!(field.obstacle, obstacle);
                let inflated = inflate(&spec, &obstacle, radius_m);
                let (flux, inside) = heat_flux(&spec, &obstacle, &fires, mode);
                let mut occupancy = blend_occupancy(&inflated, &flux, &inside, 2500.0);
                let (mut lethal, mut hot) = (Vec::new(), Vec::new());
                body::inflate_heat_into(
                    &spec,
                    &flux,
                    &inside,
                    2500.0,
                    radius_m,
                    (&mut lethal, &mut hot),
                    &mut occupancy,
                );
                assert_eq!(field.heat_lethal, lethal);
                assert_eq!(field.heat_inflated, hot);
                assert_eq!(field.inflated, inflated);
                assert_eq!(field.inside_fire, inside);
                assert!(inside.iter().filter(|&&i| i).count() > 50);
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&field.heat_flux_w_m2), bits(&flux), "{w}x{h} {mode:?}");
                assert_eq!(bits(&field.occupancy), bits(&occupancy), "{w}x{h} {mode:?}");
            }
        }
    }
}

#[test]
fn a_field_computed_into_reused_buffers_equals_a_fresh_one_bit_for_bit() {
    // One field and one workspace through scenes of other sizes, parameters, fires and
    // modes, in an order where each grows, shrinks or keeps the buffers of the last.
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let mut field: Option<Field> = None;
    let mut workspace = FieldWorkspace::default();
    let cases = [
        (330, 250, 0.0, LineOfSight::Linear, 3),
        (330, 250, 0.25, LineOfSight::Linear, 2),
        (90, 70, 0.0, LineOfSight::None, 3),
        (330, 250, 0.0, LineOfSight::Linear, 4),
        (90, 70, 0.25, LineOfSight::Bresenham, 1),
        (330, 250, 0.25, LineOfSight::Linear, 0),
        (330, 250, 0.0, LineOfSight::Linear, 3),
    ];
    for (case, (w, h, radius_m, mode, n_fires)) in cases.into_iter().enumerate() {
        let (spec, obstacle, mut fires) = walled_scene(w, h, 11 + case as u64);
        fires.push(Fire::from_power(0.0, 0.3, 2_000_000.0).unwrap());
        fires.truncate(n_fires);
        let heights = heights_of(spec, &obstacle);
        let caution = Caution::new(0.5 + case as f64 * 0.3).unwrap();
        let params = FieldParams::new(caution, 0.5, radius_m).unwrap();
        let want = Field::compute(&heights, Point2::origin(), &fires, params, mode);
        let got = field.get_or_insert_with(|| want.clone());
        got.compute_into(
            &mut workspace,
            &heights,
            Point2::origin(),
            &fires,
            params,
            mode,
        );
        let what = format!("case {case}: {w}x{h} {mode:?}");
        assert_eq!(
            bits(&got.heat_flux_w_m2),
            bits(&want.heat_flux_w_m2),
            "{what}"
        );
        assert_eq!(bits(&got.occupancy), bits(&want.occupancy), "{what}");
        assert_eq!(*got, want, "{what}");
        assert!(
            want.n_obstacle_cells() > 0 && want.n_lethal_cells() > 0,
            "{what}"
        );
    }
}

#[test]
fn the_f32_obstacle_threshold_decides_as_the_f64_test() {
    let mut rng = crate::rng::SplitMix64::new(17);
    let mut grounds = vec![0.0, -0.0, 1e-30, -3.7, 0.1, 1e7, -1e30];
    grounds.extend((0..200).map(|_| rng.range(-50.0, 50.0)));
    for &g in &grounds {
        for h_robot_m in [0.0, 0.5, 0.3, 1e-9, rng.range(0.0, 3.0)] {
            let least = least_obstacle_m(g, h_robot_m);
            let passes = |h: f32| f64::from(h) - g > h_robot_m;
            let mut heights = vec![
                0.0,
                -0.0,
                f32::INFINITY,
                f32::NEG_INFINITY,
                f32::NAN,
                f32::MAX,
                f32::MIN_POSITIVE,
            ];
            if let Some(t) = least {
                // The threshold and its neighbours, and values around it.
                let bits = t.to_bits();
                heights.extend([t, f32::from_bits(bits + 1), f32::from_bits(bits - 1)]);
                heights.extend((0..50).map(|_| t + rng.range(-1e-3, 1e-3) as f32));
            }
            heights.extend((0..200).map(|_| (g + h_robot_m + rng.range(-1.0, 1.0)) as f32));
            for h in heights {
                let got = least.is_some_and(|t| h >= t);
                assert_eq!(
                    got,
                    passes(h),
                    "g {g} h_robot {h_robot_m} h {h} least {least:?}"
                );
            }
        }
    }
    assert_eq!(least_obstacle_m(f64::NAN, 0.5), None);
    assert_eq!(least_obstacle_m(0.0, f64::INFINITY), None);
}

#[test]
fn the_blend_in_f32_has_the_bits_of_the_blend_in_f64() {
    let mut rng = crate::rng::SplitMix64::new(23);
    for q_danger_w_m2 in [2500.0, 25_000.0, 1250.0, 2500.0 / 0.8, 2500.0 / 3.0] {
        let Some(q_danger) = blend_in_f32(
            &GridSpec::square(200.0, 0.1, None).unwrap(),
            &[Fire::from_power(10.0, 5.0, 78_500.0).unwrap()],
            q_danger_w_m2,
        ) else {
            // Not an f32 value: the f64 path.
            assert_ne!(f64::from(q_danger_w_m2 as f32), q_danger_w_m2);
            continue;
        };
        for k in 0..200_000 {
            let q = match k % 3 {
                0 => rng.range(0.0, 3.0 * q_danger_w_m2) as f32,
                1 => 10f64.powf(rng.range(-20.0, 20.0)) as f32,
                _ => f32::from_bits((rng.unit() * f64::from(f32::MAX.to_bits())) as u32),
            };
            let want = (f64::from(q) / q_danger_w_m2).min(1.0) as f32;
            let got = (q / q_danger).min(1.0);
            assert_eq!(got.to_bits(), want.to_bits(), "q {q} q_danger {q_danger}");
        }
    }
    // A fire too faint for normal quotients keeps the f64 blend.
    let faint = Fire {
        power_w: 1e-300,
        ..Fire::from_power(0.0, 0.0, 1.0).unwrap()
    };
    let spec = GridSpec::square(20.0, 0.1, None).unwrap();
    assert_eq!(blend_in_f32(&spec, &[faint], 2500.0), None);
    assert_eq!(blend_in_f32(&spec, &[], 2500.0), Some(2500.0));
}

#[test]
fn the_local_ground_takes_exactly_the_cells_within_ten_metres() {
    // A brute-force selection over every cell against the windowed one, at map edges too.
    let spec = GridSpec::new(300, 260, 0.1, -12.0, -9.0).unwrap();
    let mut rng = crate::rng::SplitMix64::new(9);
    let mut heights = HeightGrid::new(spec);
    let points: Vec<Point3<f64>> = (0..40_000)
        .map(|_| {
            Point3::new(
                rng.range(-12.0, 18.0),
                rng.range(-9.0, 17.0),
                rng.range(-1.0, 1.0),
            )
        })
        .collect();
    heights.insert(&points);
    for robot in [
        Point2::origin(),
        Point2::new(-11.9, -8.9),
        Point2::new(17.5, 16.5),
        Point2::new(-25.0, 0.0),
        Point2::new(40.0, 40.0),
    ] {
        let mut local: Vec<f64> = (0..spec.len())
            .filter(|&i| heights.heights_m()[i].is_finite())
            .filter(|&i| {
                let centre = spec.centre(spec.cell(i));
                (centre.x - robot.x).powi(2) + (centre.y - robot.y).powi(2) <= 100.0
            })
            .map(|i| f64::from(heights.heights_m()[i]))
            .collect();
        let want = percentile_linear(&mut local, GROUND_PERCENTILE);
        assert_eq!(
            heights.local_ground_m(robot.x, robot.y),
            want,
            "robot {robot:?}"
        );
    }
    assert_eq!(heights.local_ground_m(f64::NAN, 0.0), None);
}

#[test]
fn occupancy_blends_obstacles_fire_and_flux() {
    let o = blend_occupancy(
        &[true, false, false, false],
        &[0.0, 1250.0, 9000.0, 10.0],
        &[false, false, false, true],
        2500.0,
    );
    assert_eq!(o, vec![1.0, 0.5, 1.0, 1.0]);
}

#[test]
fn params_are_validated() {
    let c = Caution::default();
    assert!(FieldParams::new(c, -0.1, 0.0).is_err());
    assert!(FieldParams::new(c, 0.5, f64::NAN).is_err());
    assert!(FieldParams::new(c, 0.5, 0.3).is_ok());
    let p = FieldParams::new(c, 0.5, 0.3).unwrap();
    assert!(p.with_ground_step_m(-0.01).is_err());
    assert!(p.with_ground_step_m(f64::NAN).is_err());
    assert!(p.with_ground_step_m(f64::INFINITY).is_err());
    assert_eq!(p.with_ground_step_m(0.01).unwrap().ground_step_m(), 0.01);
    assert_eq!(
        p.ground_step_m(),
        0.0,
        "the paper's exact ground by default"
    );
}
