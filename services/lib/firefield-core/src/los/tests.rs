//! The tests of `los`.

use nalgebra::Point2;

use super::*;
use crate::rng::SplitMix64;

fn line(from: (i64, i64), to: (i64, i64)) -> Vec<(i64, i64)> {
    let mut cells = Vec::new();
    bresenham(from, to, |r, c| {
        cells.push((r, c));
        true
    });
    cells
}

#[test]
fn matches_skimage_draw_line() {
    // skimage.draw.line(0, 0, 3, 7) -> rr [0 0 1 1 2 2 3 3], cc [0 1 2 3 4 5 6 7]
    assert_eq!(
        line((0, 0), (3, 7)),
        vec![
            (0, 0),
            (0, 1),
            (1, 2),
            (1, 3),
            (2, 4),
            (2, 5),
            (3, 6),
            (3, 7)
        ]
    );
    // skimage.draw.line(5, 1, 0, 3) -> rr [5 4 3 2 1 0], cc [1 1 2 2 3 3]
    assert_eq!(
        line((5, 1), (0, 3)),
        vec![(5, 1), (4, 1), (3, 2), (2, 2), (1, 3), (0, 3)]
    );
    assert_eq!(line((2, 2), (2, 2)), vec![(2, 2)]);
}

#[test]
fn the_line_is_not_symmetric() {
    // The reason the direction is fixed: from the fire to the cell.
    // skimage.draw.line(0, 0, 1, 2): rr [0 1 1]; line(1, 2, 0, 0): rr [1 0 0].
    assert_eq!(line((0, 0), (1, 2)), vec![(0, 0), (1, 1), (1, 2)]);
    assert_eq!(line((1, 2), (0, 0)), vec![(1, 2), (0, 1), (0, 0)]);
}

#[test]
fn end_cells_do_not_block() {
    let spec = GridSpec::new(5, 1, 1.0, 0.0, 0.0).unwrap();
    let mut obstacle = vec![true, false, false, false, true];
    assert!(clear(&spec, &obstacle, (0, 0), (0, 4)));
    obstacle[2] = true;
    assert!(!clear(&spec, &obstacle, (0, 0), (0, 4)));
    assert!(clear(&spec, &obstacle, (0, 1), (0, 2)));
}

proptest::proptest! {
    /// The fast rays decide exactly as the plain Bresenham walk, from inside and outside.
    #[test]
    fn rays_equal_the_plain_walk(
        w in 1usize..30, h in 1usize..30,
        cells in proptest::collection::vec(proptest::bool::weighted(0.15), 900),
        sx in -40.0f64..70.0, sy in -40.0f64..70.0,
    ) {
        let spec = GridSpec::new(w, h, 1.0, 0.0, 0.0).unwrap();
        let obstacle = &cells[..w * h];
        let rays = Rays::new(&spec, obstacle, Point2::new(sx, sy));
        let from = (sy.floor() as i64, sx.floor() as i64);
        // Beyond four map sizes a source is visible by definition.
        let far = from.0.abs().max(from.1.abs()) > 4 * w.max(h) as i64;
        for i in 0..spec.len() {
            let to = spec.cell(i);
            let want = far || clear_signed(&spec, obstacle, from, to);
            proptest::prop_assert_eq!(rays.clear(to), want, "to {:?}", to);
        }
    }
}

/// A map with `n_walls` straight walls (horizontal, vertical or diagonal, some with a door)
/// and a few boxes, as a building seen from above.
fn walled_map(rng: &mut SplitMix64, w: usize, h: usize, n_walls: usize) -> Vec<bool> {
    let mut obstacle = vec![false; w * h];
    let mark = |r: f64, c: f64, obstacle: &mut Vec<bool>| {
        if r >= 0.0 && c >= 0.0 && (r as usize) < h && (c as usize) < w {
            obstacle[r as usize * w + c as usize] = true;
        }
    };
    for k in 0..n_walls {
        let (r0, c0) = (rng.range(0.0, h as f64), rng.range(0.0, w as f64));
        let len = rng.range(0.05, 0.3) * w.max(h) as f64;
        let (dr, dc) = match k % 4 {
            0 => (0.0, 1.0),
            1 => (1.0, 0.0),
            2 => (rng.range(-1.0, 1.0), 1.0),
            _ => (1.0, rng.range(-1.0, 1.0)),
        };
        let norm = (dr * dr + dc * dc).sqrt();
        let door = rng.range(0.2, 0.8) * len;
        let mut t = 0.0;
        while t < len {
            if (t - door).abs() > 4.0 || k % 3 != 0 {
                mark(r0 + t * dr / norm, c0 + t * dc / norm, &mut obstacle);
            }
            t += 0.5;
        }
    }
    for _ in 0..n_walls / 2 {
        let (r0, c0) = (rng.range(0.0, h as f64), rng.range(0.0, w as f64));
        let side = rng.range(2.0, 0.03 * w.max(h) as f64 + 3.0);
        for i in 0..side as usize {
            for j in 0..side as usize {
                mark(r0 + i as f64, c0 + j as f64, &mut obstacle);
            }
        }
    }
    obstacle
}

/// Cells where the linear sweep and the per-cell Bresenham rays disagree.
fn n_differing(spec: &GridSpec, obstacle: &[bool], source_xy_m: Point2<f64>) -> usize {
    let rays = Rays::new(spec, obstacle, source_xy_m);
    let swept = visibility(spec, obstacle, source_xy_m);
    (0..spec.len())
        .filter(|&i| swept[i] != rays.clear(spec.cell(i)))
        .count()
}

/// The issue allows the linear mode to differ from Bresenham on 1 % of the cells (shadow
/// edges); the exact shadow casting differs on none.
#[test]
fn the_linear_sweep_equals_bresenham_on_walled_maps() {
    let mut rng = SplitMix64::new(0x5EED);
    for (w, h, n_walls, n_maps) in [(40, 30, 6, 20), (200, 200, 12, 10), (320, 150, 20, 4)] {
        for _ in 0..n_maps {
            let spec = GridSpec::new(w, h, 0.1, 0.0, 0.0).unwrap();
            let obstacle = walled_map(&mut rng, w, h, n_walls);
            for _ in 0..3 {
                // Fires on the grid, and now and then beyond its edge.
                let x = rng.range(-0.2, 1.2) * w as f64 * 0.1;
                let y = rng.range(-0.2, 1.2) * h as f64 * 0.1;
                let differing = n_differing(&spec, &obstacle, Point2::new(x, y));
                assert_eq!(differing, 0, "{w}x{h}, fire at ({x}, {y})");
            }
        }
    }
}

#[test]
fn the_linear_sweep_equals_bresenham_on_a_2000_by_2000_map() {
    let mut rng = SplitMix64::new(2000);
    let spec = GridSpec::new(2000, 2000, 0.1, -100.0, -100.0).unwrap();
    let obstacle = walled_map(&mut rng, 2000, 2000, 40);
    assert!(obstacle.iter().filter(|&&o| o).count() > 20_000);
    assert_eq!(n_differing(&spec, &obstacle, Point2::new(10.0, 5.0)), 0);
}

#[test]
fn the_linear_sweep_is_right_in_the_open_and_along_rows_and_columns() {
    let spec = GridSpec::new(23, 17, 1.0, 0.0, 0.0).unwrap();
    let mut obstacle = vec![false; spec.len()];
    // No obstacle: every cell sees the source, wherever it is.
    for source in [
        Point2::new(11.5, 8.5),
        Point2::new(0.5, 0.5),
        Point2::new(-3.0, 30.0),
        Point2::new(1e9, 0.0),
    ] {
        assert!(visibility(&spec, &obstacle, source).iter().all(|&v| v));
    }
    // An obstacle on the source's row and one on its column shadow exactly what lies behind
    // them on that row and column; the source's own cell never blocks.
    obstacle[spec.index((8, 15))] = true;
    obstacle[spec.index((3, 11))] = true;
    obstacle[spec.index((8, 11))] = true;
    let seen = visibility(&spec, &obstacle, Point2::new(11.5, 8.5));
    for col in 0..23 {
        assert_eq!(seen[spec.index((8, col))], col <= 15, "row 8, col {col}");
    }
    for row in 0..17 {
        assert_eq!(seen[spec.index((row, 11))], row >= 3, "row {row}, col 11");
    }
    // Beyond four map sizes the source is visible everywhere, as for the rays.
    obstacle.fill(true);
    assert!(
        visibility(&spec, &obstacle, Point2::new(1e4, 0.0))
            .iter()
            .all(|&v| v)
    );
    assert!(!visibility(&spec, &obstacle, Point2::new(11.5, 8.5))[spec.index((8, 13))]);
}

proptest::proptest! {
    /// On random clutter (every cell a shadow edge), from inside and outside the grid, the
    /// sweep decides exactly as the per-cell Bresenham walk.
    #[test]
    fn the_linear_sweep_equals_the_plain_walk(
        w in 1usize..40, h in 1usize..40,
        cells in proptest::collection::vec(proptest::bool::weighted(0.2), 1600),
        sx in -60.0f64..100.0, sy in -60.0f64..100.0,
    ) {
        let spec = GridSpec::new(w, h, 1.0, 0.0, 0.0).unwrap();
        let obstacle = &cells[..w * h];
        let seen = visibility(&spec, obstacle, Point2::new(sx, sy));
        let from = (sy.floor() as i64, sx.floor() as i64);
        let far = from.0.abs().max(from.1.abs()) > 4 * w.max(h) as i64;
        for (i, &got) in seen.iter().enumerate() {
            let to = spec.cell(i);
            let want = far || clear_signed(&spec, obstacle, from, to);
            proptest::prop_assert_eq!(got, want, "to {:?}", to);
        }
    }
}

#[test]
fn a_source_outside_the_map_is_traced_from_outside() {
    let spec = GridSpec::new(5, 1, 1.0, 0.0, 0.0).unwrap();
    let obstacle = vec![false, false, true, false, false];
    let rays = Rays::new(&spec, &obstacle, Point2::new(-3.5, 0.5));
    assert!(!rays.clear((0, 4)));
    assert!(rays.clear((0, 1)));
    // Far away: taken as visible.
    assert!(Rays::new(&spec, &obstacle, Point2::new(1e9, 0.5)).clear((0, 4)));
}

#[test]
fn interior_in_grid_visits_the_lines_cells() {
    // Against the Bresenham line itself: its cells but the two ends, those on the grid, in
    // order. A line is monotonic on both axes and the grid is convex, so those form one run and
    // the walk may end where the line leaves the grid. Ends on the grid, around it and far off,
    // every octant, and lines that only graze a corner.
    let mut rng = SplitMix64::new(2027);
    let (width, height) = (23_usize, 17_usize);
    let mut cut_short = 0;
    for k in 0..20_000 {
        let spread = if k % 4 == 0 { 200.0 } else { 40.0 };
        let mut end = || {
            (
                rng.range(-spread, spread + 17.0).floor() as i64,
                rng.range(-spread, spread + 23.0).floor() as i64,
            )
        };
        let (from, to) = (end(), end());
        let full = line(from, to);
        let expected: Vec<(usize, usize)> = full[1..full.len().saturating_sub(1).max(1)]
            .iter()
            .filter(|&&(r, c)| (0..height as i64).contains(&r) && (0..width as i64).contains(&c))
            .map(|&(r, c)| (r as usize, c as usize))
            .collect();
        let mut visited = Vec::new();
        interior_in_grid(from, to, (width, height), |r, c| visited.push((r, c)));
        assert_eq!(visited, expected, "{from:?} -> {to:?}");
        cut_short += usize::from(
            full.len() > 2
                && !expected.is_empty()
                && full.last().is_some_and(|&(r, c)| {
                    !(0..height as i64).contains(&r) || !(0..width as i64).contains(&c)
                }),
        );
    }
    // Enough lines that leave the grid before their end.
    assert!(cut_short > 1000, "{cut_short}");
}
