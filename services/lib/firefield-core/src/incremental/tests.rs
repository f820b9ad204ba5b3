use super::*;
use crate::fire::Caution;
use crate::rng::SplitMix64;

fn assert_same(state: &IncrementalField, robot: Point2<f64>, mode: LineOfSight, what: &str) {
    let want = Field::compute(
        state.heights(),
        robot,
        &state.field().fires,
        state.field().params,
        mode,
    );
    let got = state.field();
    assert_eq!(got.ground_m, want.ground_m, "{what}: ground");
    assert_eq!(got.obstacle, want.obstacle, "{what}: obstacles");
    assert_eq!(got.inflated, want.inflated, "{what}: inflation");
    assert_eq!(got.inside_fire, want.inside_fire, "{what}: inside");
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert!(
        bits(&got.heat_flux_w_m2) == bits(&want.heat_flux_w_m2),
        "{what}: flux differs at {} cells",
        got.heat_flux_w_m2
            .iter()
            .zip(&want.heat_flux_w_m2)
            .filter(|(a, b)| a.to_bits() != b.to_bits())
            .count()
    );
    assert!(
        bits(&got.occupancy) == bits(&want.occupancy),
        "{what}: occupancy"
    );
    assert_eq!(got, &want, "{what}");
}

/// Every cell whose flux or occupancy differs between `before` and `after` lies in
/// `changed`; returns whether it was a window.
fn assert_covers(before: &Field, after: &Field, changed: Changed, what: &str) -> bool {
    let w = after.spec.width();
    let differs = (0..after.spec.len()).filter(|&i| {
        before.heat_flux_w_m2[i].to_bits() != after.heat_flux_w_m2[i].to_bits()
            || before.occupancy[i].to_bits() != after.occupancy[i].to_bits()
    });
    match changed {
        Changed::Everything => false,
        Changed::Nothing => {
            assert_eq!(differs.count(), 0, "{what}: changed, said nothing");
            false
        }
        Changed::Window(c) => {
            for i in differs {
                let (row, col) = (i / w, i % w);
                assert!(
                    (c.row_start..c.row_end).contains(&row)
                        && (c.col_start..c.col_end).contains(&col),
                    "{what}: cell {row},{col} changed outside {c:?}"
                );
            }
            true
        }
    }
}

/// Flat ground with a few walls, over a `w × h` map at 0.1 m.
fn ground(rng: &mut SplitMix64, w: usize, h: usize) -> HeightGrid {
    let spec = GridSpec::new(w, h, 0.1, -(w as f64) * 0.05, -(h as f64) * 0.05).unwrap();
    let (hx, hy) = (w as f64 * 0.05, h as f64 * 0.05);
    let mut points: Vec<Point3<f64>> = (0..w * h)
        .map(|_| {
            Point3::new(
                rng.range(-hx, hx),
                rng.range(-hy, hy),
                rng.range(-0.02, 0.02),
            )
        })
        .collect();
    for _ in 0..4 {
        let (x0, y0) = (rng.range(-hx, hx), rng.range(-hy, hy));
        let along_x = rng.unit() < 0.5;
        for _ in 0..300 {
            let t = rng.range(0.0, hx.min(hy));
            let (x, y) = if along_x { (x0 + t, y0) } else { (x0, y0 + t) };
            points.push(Point3::new(x, y, rng.range(0.0, 1.5)));
        }
    }
    let mut grid = HeightGrid::new(spec);
    grid.insert(&points);
    grid
}

/// A scan: a short wall or box somewhere (tall), or a few low points (no flip).
fn scan(rng: &mut SplitMix64, spec: &GridSpec) -> Vec<Point3<f64>> {
    let (w, h) = (spec.width() as f64 * 0.1, spec.height() as f64 * 0.1);
    let (ox, oy) = (spec.origin_x_m(), spec.origin_y_m());
    // Mostly beyond the local ground's 10 m (there, the ground moves and all is redone).
    let (mut x0, mut y0) = (ox + rng.range(0.0, w), oy + rng.range(0.0, h));
    for _ in 0..20 {
        if x0.hypot(y0) > 15.0 || rng.unit() < 0.1 {
            break;
        }
        (x0, y0) = (ox + rng.range(0.0, w), oy + rng.range(0.0, h));
    }
    let tall = rng.unit() < 0.8;
    (0..rng.range(5.0, 120.0) as usize)
        .map(|_| {
            let z = if tall {
                rng.range(0.6, 2.0)
            } else {
                rng.range(-0.01, 0.01)
            };
            Point3::new(x0 + rng.range(0.0, 1.5), y0 + rng.range(0.0, 0.4), z)
        })
        .collect()
}

fn random_fire(rng: &mut SplitMix64, spec: &GridSpec) -> Fire {
    let (w, h) = (spec.width() as f64 * 0.1, spec.height() as f64 * 0.1);
    Fire::from_power(
        spec.origin_x_m() + rng.range(-0.1, 1.1) * w,
        spec.origin_y_m() + rng.range(-0.1, 1.1) * h,
        rng.range(5_000.0, 200_000.0),
    )
    .unwrap()
}

#[test]
fn incremental_updates_equal_the_full_field_cell_for_cell() {
    let mut rng = SplitMix64::new(66);
    for (case, (w, h)) in [(90, 70), (400, 340), (520, 260), (240, 480)]
        .into_iter()
        .enumerate()
    {
        for mode in [
            LineOfSight::Linear,
            LineOfSight::Bresenham,
            LineOfSight::None,
        ] {
            let radius_m = if case % 2 == 0 { 0.3 } else { 0.0 };
            let params = FieldParams::new(Caution::default(), 0.5, radius_m).unwrap();
            let heights = ground(&mut rng, w, h);
            let spec = *heights.spec();
            let mut fires: Vec<Fire> = (0..3).map(|_| random_fire(&mut rng, &spec)).collect();
            let mut robot = Point2::origin();
            let mut state = IncrementalField::new(heights, robot, &fires, params, mode);
            assert_same(&state, robot, mode, "new");
            assert_eq!(state.take_changed(), Changed::Everything);
            let mut windows = 0;
            let mut changed_windows = 0;
            for step in 0..40 {
                let what = format!("{w}x{h} {mode:?} step {step}");
                let before = state.field().clone();
                match step % 8 {
                    0 => {
                        let k = (rng.unit() * fires.len() as f64) as usize;
                        let fire = random_fire(&mut rng, &spec);
                        state.move_fire(k, fire);
                        if let Some(slot) = fires.get_mut(k) {
                            *slot = fire;
                        }
                    }
                    1 if fires.len() > 1 => {
                        state.remove_fire(0);
                        fires.remove(0);
                    }
                    2 => {
                        let fire = random_fire(&mut rng, &spec);
                        state.move_fire(usize::MAX, fire);
                        fires.push(fire);
                    }
                    3 => {
                        robot = Point2::new(rng.range(-0.5, 0.5), rng.range(-0.5, 0.5));
                        state.set_robot(robot);
                    }
                    _ => {
                        let points = scan(&mut rng, &spec);
                        let (_, update) = state.insert_scan(&points);
                        windows += usize::from(matches!(update, FieldUpdate::Window { .. }));
                    }
                }
                assert_eq!(state.field().fires, fires, "{what}");
                assert_same(&state, robot, mode, &what);
                let changed = state.take_changed();
                changed_windows +=
                    usize::from(assert_covers(&before, state.field(), changed, &what));
                assert_eq!(state.take_changed(), Changed::Nothing, "{what}");
            }
            if case > 0 {
                assert!(changed_windows > 5, "{w}x{h} {mode:?}: {changed_windows}");
            }
            // The scans did take the incremental path, not only the full one.
            if case > 0 {
                assert!(windows > 5, "{w}x{h} {mode:?}: {windows} window updates");
            }
        }
    }
}

#[test]
fn incremental_updates_equal_the_full_field_cell_for_cell_in_local_ground_mode() {
    let mut rng = SplitMix64::new(67);
    for (case, (w, h)) in [(90, 70), (400, 340), (240, 480)].into_iter().enumerate() {
        for mode in [LineOfSight::Linear, LineOfSight::None] {
            let radius_m = if case % 2 == 0 { 0.3 } else { 0.0 };
            let params = FieldParams::new(Caution::default(), 0.5, radius_m)
                .unwrap()
                .with_ground_step_m(if case == 1 { 0.01 } else { 0.0 })
                .unwrap()
                .with_local_ground();
            // A paper grid: the incremental field starts keeping its returns.
            let heights = ground(&mut rng, w, h);
            let spec = *heights.spec();
            let mut fires: Vec<Fire> = (0..3).map(|_| random_fire(&mut rng, &spec)).collect();
            let mut robot = Point2::origin();
            let mut state = IncrementalField::new(heights, robot, &fires, params, mode);
            assert!(state.heights().returns().is_some());
            assert_same(&state, robot, mode, "new");
            let (mut windows, mut cleared) = (0, 0);
            for step in 0..40 {
                let what = format!("local {w}x{h} {mode:?} step {step}");
                let before = state.field().clone();
                match step % 6 {
                    0 => {
                        let fire = random_fire(&mut rng, &spec);
                        state.move_fire(0, fire);
                        fires[0] = fire;
                    }
                    1 => {
                        robot = Point2::new(rng.range(-3.0, 3.0), rng.range(-3.0, 3.0));
                        state.set_robot(robot);
                    }
                    2 => {
                        let points = scan(&mut rng, &spec);
                        let (_, update) = state.insert_scan(&points);
                        windows += usize::from(matches!(update, FieldUpdate::Window { .. }));
                    }
                    _ => {
                        // From a sensor 0.5 m up somewhere on the map: beams clear walls.
                        let origin = Point3::new(
                            rng.range(-2.0, 2.0),
                            rng.range(-2.0, 2.0),
                            rng.range(0.3, 1.0),
                        );
                        let points = scan(&mut rng, &spec);
                        let (_, update) = state.insert_scan_from(origin, &points);
                        windows += usize::from(matches!(update, FieldUpdate::Window { .. }));
                        let after = &state.field().obstacle;
                        cleared += before
                            .obstacle
                            .iter()
                            .zip(after)
                            .filter(|&(&was, &now)| was && !now)
                            .count();
                    }
                }
                assert_eq!(state.field().fires, fires, "{what}");
                assert_same(&state, robot, mode, &what);
                let changed = state.take_changed();
                assert_covers(&before, state.field(), changed, &what);
            }
            if case > 0 {
                assert!(windows > 3, "{w}x{h} {mode:?}: {windows} window updates");
                assert!(cleared > 0, "{w}x{h} {mode:?}: nothing cleared");
            }
        }
    }
    // Back to the paper's mode, and to local again: one call each.
    let heights = ground(&mut rng, 120, 100);
    let spec = *heights.spec();
    let fires = [random_fire(&mut rng, &spec)];
    let paper = FieldParams::default();
    let mut state = IncrementalField::new(
        heights,
        Point2::origin(),
        &fires,
        paper,
        LineOfSight::Linear,
    );
    assert!(state.heights().returns().is_none());
    for params in [paper.with_local_ground(), paper, paper.with_local_ground()] {
        assert_eq!(state.set_params(params), FieldUpdate::Full);
        let points = scan(&mut rng, &spec);
        state.insert_scan_from(Point3::new(0.0, 0.0, 0.5), &points);
        assert_same(
            &state,
            Point2::origin(),
            LineOfSight::Linear,
            &format!("{params:?}"),
        );
    }
}

#[test]
fn a_burning_object_built_up_by_the_scans_keeps_the_incremental_field_exact() {
    let mut rng = SplitMix64::new(16);
    for mode in [LineOfSight::Linear, LineOfSight::Bresenham] {
        let params = FieldParams::new(Caution::default(), 0.5, 0.2).unwrap();
        // Flat ground, observed in every cell (no wall to shade what is looked at).
        let spec = GridSpec::new(200, 160, 0.1, -10.0, -8.0).unwrap();
        let floor: Vec<Point3<f64>> = (0..spec.len())
            .map(|i| {
                let centre = spec.centre(spec.cell(i));
                Point3::new(centre.x, centre.y, 0.0)
            })
            .collect();
        let mut heights = HeightGrid::new(spec);
        heights.insert(&floor);
        let robot = Point2::origin();
        // A fire on the box the scans raise, and another beside it that the box shades.
        let burning = Fire::from_radius(3.0, 2.0, 0.8).unwrap();
        let fires = vec![burning, Fire::from_radius(-1.0, 2.0, 0.4).unwrap()];
        let mut state = IncrementalField::new(heights, robot, &fires, params, mode);
        let mut inside_footprint = 0;
        for step in 0..30 {
            let what = format!("{mode:?} step {step}");
            let before = state.field().clone();
            let n = rng.range(3.0, 40.0) as usize;
            let points: Vec<Point3<f64>> = (0..n)
                .map(|_| {
                    // Mostly the box (within the fire's fit), some clutter west of it.
                    let (dx, dy) = if rng.unit() < 0.7 {
                        inside_footprint += 1;
                        (rng.range(-0.55, 0.55), rng.range(-0.55, 0.55))
                    } else {
                        (rng.range(-1.6, -0.7), rng.range(-1.2, 1.2))
                    };
                    Point3::new(3.0 + dx, 2.0 + dy, rng.range(0.6, 1.5))
                })
                .collect();
            state.insert_scan(&points);
            assert_same(&state, robot, mode, &what);
            let changed = state.take_changed();
            assert_covers(&before, state.field(), changed, &what);
        }
        assert!(inside_footprint > 100);
        // What it is all for: beside the burning box, its heat.
        let spec = *state.spec();
        let beside = spec.index(spec.cell_of(4.45, 2.05).unwrap());
        let q = state.field().heat_flux_w_m2[beside];
        let obstacle = state.field().obstacle[beside];
        assert!(
            q > 1000.0,
            "{mode:?}: {q} W/m² beside the box (an obstacle: {obstacle})"
        );
    }
}

#[test]
fn new_parameters_recompute_into_the_same_buffers_as_a_full_field() {
    let mut rng = SplitMix64::new(12);
    let heights = ground(&mut rng, 400, 340);
    let spec = *heights.spec();
    let fires: Vec<Fire> = (0..3).map(|_| random_fire(&mut rng, &spec)).collect();
    let mode = LineOfSight::Linear;
    let mut state = IncrementalField::new(
        heights,
        Point2::origin(),
        &fires,
        FieldParams::default(),
        mode,
    );
    for (caution, h_robot_m, radius_m, step) in [
        (2.0, 0.5, 0.0, 0.0),
        (1.0, 0.3, 0.3, 0.0),
        (0.5, 0.3, 0.0, 0.01),
    ] {
        let params = FieldParams::new(Caution::new(caution).unwrap(), h_robot_m, radius_m);
        let params = params.unwrap().with_ground_step_m(step).unwrap();
        assert_eq!(state.set_params(params), FieldUpdate::Full);
        assert_eq!(state.set_params(params), FieldUpdate::Unchanged);
        assert_same(&state, Point2::origin(), mode, &format!("{params:?}"));
        // And the incremental paths on top of the recomputed buffers.
        let fire = random_fire(&mut rng, &spec);
        state.move_fire(1, fire);
        let points = scan(&mut rng, &spec);
        state.insert_scan(&points);
        assert_same(
            &state,
            Point2::origin(),
            mode,
            &format!("{params:?}, then a fire, a scan"),
        );
    }
}

#[test]
fn with_a_ground_step_a_floor_scan_that_moves_the_percentile_recomputes_nothing() {
    let mut rng = SplitMix64::new(8);
    let heights = ground(&mut rng, 120, 120);
    let spec = *heights.spec();
    let fires = [random_fire(&mut rng, &spec)];
    // Floor returns a few millimetres above the floor around the robot: they raise cells
    // (heights are the maximum seen) and so move the 20th percentile, by millimetres.
    let floor: Vec<Point3<f64>> = (0..400)
        .map(|_| Point3::new(rng.range(-4.0, 4.0), rng.range(-4.0, 4.0), 0.019))
        .collect();
    let mode = LineOfSight::Linear;
    let exact = FieldParams::default();
    let stepped = exact.with_ground_step_m(0.01).unwrap();
    let before = exact.local_ground_m(&heights, Point2::origin());
    let mut after = heights.clone();
    after.insert(&floor);
    let moved = exact.local_ground_m(&after, Point2::origin());
    assert_ne!(before, moved, "the scan must move the exact ground");
    assert_eq!(
        stepped.local_ground_m(&heights, Point2::origin()),
        stepped.local_ground_m(&after, Point2::origin()),
        "... and not the stepped one"
    );
    let mut state = IncrementalField::new(heights.clone(), Point2::origin(), &fires, exact, mode);
    assert_eq!(state.insert_scan(&floor).1, FieldUpdate::Full);
    let mut state = IncrementalField::new(heights, Point2::origin(), &fires, stepped, mode);
    assert_ne!(state.insert_scan(&floor).1, FieldUpdate::Full);
    assert_same(
        &state,
        Point2::origin(),
        mode,
        "stepped ground, a floor scan",
    );
    // The robot moving a little: the same.
    assert_ne!(state.set_robot(Point2::new(0.3, -0.2)), FieldUpdate::Full);
    assert_same(
        &state,
        Point2::new(0.3, -0.2),
        mode,
        "stepped ground, the robot moved",
    );
}

#[test]
fn a_scan_that_flips_nothing_changes_nothing() {
    let mut rng = SplitMix64::new(5);
    let heights = ground(&mut rng, 80, 80);
    let spec = *heights.spec();
    let fires = [random_fire(&mut rng, &spec)];
    let mut state = IncrementalField::new(
        heights,
        Point2::origin(),
        &fires,
        FieldParams::default(),
        LineOfSight::Linear,
    );
    let before = state.field().clone();
    // Points below the ground's highest cells: nothing is raised.
    let low = [Point3::new(0.05, 0.05, -1.0), Point3::new(1.0, 1.0, -0.5)];
    assert_eq!(state.insert_scan(&low).1, FieldUpdate::Unchanged);
    assert_eq!(state.field(), &before);
    assert_eq!(state.set_fires(&fires), FieldUpdate::Unchanged);
}
