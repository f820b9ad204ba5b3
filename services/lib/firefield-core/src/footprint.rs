//! A burning object does not shade its own heat.
//!
//! Line of sight is traced from the fire's cell, and an obstacle cell strictly between the fire
//! and a cell blocks its heat. A burning crate, sofa or car is itself an obstacle taller than
//! the robot: traced naively, its own cells would hide the fire from everything beside it, and
//! the robot could brush a burning object in a field of 0 W/m².
//!
//! A fire's **own footprint** is the burning object: the obstacle cells that meet the fire's
//! disc (radius `R` around its centre, every cell whose square it touches) and are 8-connected
//! within it to a cell of the object. The object's cells are the obstacle cells that meet the
//! fire's extent, the horizontal bounding box of the hot cluster it was fitted to, grown by one
//! cell (a LiDAR return off a face lands in the cell beside it); for a fire without an extent
//! (given by its radius or power), the obstacle cell holding its centre. The disc holds the
//! extent (`R` circumscribes the two largest extents of the cluster's box, which are at least its
//! two horizontal ones), so the whole object as far as it burns is in the footprint, and a wall
//! it touches only as far as the disc reaches. The footprint does not occlude its own fire; it
//! still occludes every other fire, and every obstacle outside it (a wall beyond the object, or
//! a wall beside a flame whose hot points are not on it, as the paper's Algorithm 1 has it)
//! occludes as before. The disc is convex and holds the fire's centre, so a ray from the fire
//! leaves the footprint once: this is line of sight from the edge of the burning object instead
//! of its centre.
//!
//! [`obstacles_seen_by`] is the obstacle grid as one fire sees it; every line-of-sight method
//! (Bresenham rays, the linear sweep, the incremental field) decides on it, so they agree cell
//! for cell by construction.

use std::borrow::Cow;

use crate::fire::Fire;
use crate::grid::{Cell, GridSpec};
use crate::los::Occluders;

/// Whether the square of cell `(row, col)` meets the disc of `fire` (closed: a cell touching the
/// disc's edge is in the footprint).
#[must_use]
pub fn meets_disc(spec: &GridSpec, (row, col): Cell, fire: &Fire) -> bool {
    let res = spec.resolution_m();
    let x0 = spec.origin_x_m() + col as f64 * res;
    let y0 = spec.origin_y_m() + row as f64 * res;
    let dx = (x0 - fire.x_m).max(fire.x_m - (x0 + res)).max(0.0);
    let dy = (y0 - fire.y_m).max(fire.y_m - (y0 + res)).max(0.0);
    dx * dx + dy * dy <= fire.radius_m * fire.radius_m
}

/// The rows and the columns of the grid in which cells may meet `fire`'s disc (its bounding
/// box with a cell of margin each way; [`meets_disc`] decides).
fn disc_box(spec: &GridSpec, fire: &Fire) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
    let res = spec.resolution_m();
    let span = |centre: f64, origin: f64, len: usize| {
        let lo = ((centre - fire.radius_m - origin) / res).floor() - 1.0;
        let hi = ((centre + fire.radius_m - origin) / res).ceil() + 1.0;
        let clamp = |v: f64| v.clamp(0.0, len as f64) as usize;
        clamp(lo)..clamp(hi)
    };
    (
        span(fire.y_m, spec.origin_y_m(), spec.height()),
        span(fire.x_m, spec.origin_x_m(), spec.width()),
    )
}

/// The cells of the grid that meet `fire`'s disc, as row-major indices in ascending order.
/// Only the disc's bounding box is looked at.
#[must_use]
pub fn disc_cells(spec: &GridSpec, fire: &Fire) -> Vec<usize> {
    let (rows, cols) = disc_box(spec, fire);
    let w = spec.width();
    let mut out = Vec::new();
    for row in rows {
        for col in cols.clone() {
            if meets_disc(spec, (row, col), fire) {
                out.push(row * w + col);
            }
        }
    }
    out
}

/// The obstacle cells of `fire`'s own footprint (ascending row-major indices): the cells that
/// [`obstacles_seen_by`] clears. Empty for a fire in the open, or beside a wall it does not
/// burn on. Linear in the cells of the disc's bounding box.
#[must_use]
pub fn own_obstacle_cells(spec: &GridSpec, obstacle: &[bool], fire: &Fire) -> Vec<usize> {
    let is_obstacle = |(row, col): Cell| {
        obstacle
            .get(row * spec.width() + col)
            .copied()
            .unwrap_or(false)
    };
    let (rows, cols) = disc_box(spec, fire);
    let (bw, bh) = (cols.len(), rows.len());
    let at = |(row, col): Cell| (row - rows.start) * bw + (col - cols.start);
    let in_box = |(row, col): Cell| rows.contains(&row) && cols.contains(&col);
    // The object's cells: obstacles on its grown extent (or under its centre), in the disc.
    let mut stack: Vec<Cell> = Vec::new();
    match fire.extent_m {
        Some(extent) => {
            let res = spec.resolution_m();
            for row in rows.clone() {
                for col in cols.clone() {
                    let x0 = spec.origin_x_m() + col as f64 * res;
                    let y0 = spec.origin_y_m() + row as f64 * res;
                    let meets = x0 + res >= extent.min_xy_m[0] - res
                        && x0 <= extent.max_xy_m[0] + res
                        && y0 + res >= extent.min_xy_m[1] - res
                        && y0 <= extent.max_xy_m[1] + res;
                    if meets && is_obstacle((row, col)) && meets_disc(spec, (row, col), fire) {
                        stack.push((row, col));
                    }
                }
            }
        }
        None => {
            if let Some(centre) = spec.cell_of(fire.x_m, fire.y_m) {
                if in_box(centre) && is_obstacle(centre) {
                    stack.push(centre);
                }
            }
        }
    }
    // A flood from them over the obstacle cells that meet the disc, in the disc's box.
    let mut seen = vec![false; bw * bh];
    for &cell in &stack {
        if let Some(s) = seen.get_mut(at(cell)) {
            *s = true;
        }
    }
    let mut own = Vec::new();
    while let Some((row, col)) = stack.pop() {
        own.push(row * spec.width() + col);
        for (dr, dc) in crate::plan::NEIGHBOURS {
            let Some(next) = crate::plan::neighbour(spec, (row, col), dr, dc) else {
                continue;
            };
            if !in_box(next) {
                continue;
            }
            let Some(s) = seen.get_mut(at(next)) else {
                continue;
            };
            if !*s && is_obstacle(next) && meets_disc(spec, next, fire) {
                *s = true;
                stack.push(next);
            }
        }
    }
    own.sort_unstable();
    own
}

/// `obstacle` as `fire` sees it: the obstacle cells of its own footprint cleared. Borrowed, not
/// copied, when the footprint holds no obstacle (a fire in the open, the usual case).
#[must_use]
pub fn obstacles_seen_by<'a>(
    spec: &GridSpec,
    obstacle: &'a [bool],
    fire: &Fire,
) -> Cow<'a, [bool]> {
    let own = own_obstacle_cells(spec, obstacle, fire);
    if own.is_empty() {
        return Cow::Borrowed(obstacle);
    }
    let mut seen = obstacle.to_vec();
    for i in own {
        if let Some(o) = seen.get_mut(i) {
            *o = false;
        }
    }
    Cow::Owned(seen)
}

/// `fire`'s visibility into `visible`, as [`Occluders::visibility_into`] decides it on
/// [`obstacles_seen_by`]: `occluders` are the runs of `obstacle` itself, used as they are when
/// the fire's footprint holds no obstacle, else copied with the footprint's cells taken out.
pub fn visibility_into(
    spec: &GridSpec,
    obstacle: &[bool],
    occluders: &Occluders,
    fire: &Fire,
    visible: &mut Vec<bool>,
) {
    let source = fire.xy_m();
    let own = own_obstacle_cells(spec, obstacle, fire);
    if own.is_empty() {
        occluders.visibility_into(source, visible);
        return;
    }
    let seen = obstacles_seen_by(spec, obstacle, fire);
    let mut mine = occluders.clone();
    mine.update(&seen, &own);
    mine.visibility_into(source, visible);
}

#[cfg(test)]
mod tests {
    use nalgebra::Point2;

    use super::*;
    use crate::field::{LineOfSight, heat_flux};

    /// A 10 m map at 0.1 m centred on the origin, with a solid box of obstacle cells over
    /// `[lo.x, hi.x] × [lo.y, hi.y]` (cell centres inside).
    fn with_box(spec: &GridSpec, obstacle: &mut [bool], lo: Point2<f64>, hi: Point2<f64>) {
        for (i, o) in obstacle.iter_mut().enumerate() {
            let c = spec.centre(spec.cell(i));
            if (lo.x..=hi.x).contains(&c.x) && (lo.y..=hi.y).contains(&c.y) {
                *o = true;
            }
        }
    }

    fn map() -> GridSpec {
        GridSpec::new(100, 100, 0.1, -5.0, -5.0).unwrap()
    }

    #[test]
    fn the_footprint_is_every_cell_meeting_the_disc() {
        let spec = map();
        let fire = Fire::from_radius(0.0, 0.0, 0.25).unwrap();
        let cells = disc_cells(&spec, &fire);
        // The disc of 0.25 m around a cell corner meets the 6 × 6 cells around it less the four
        // corner ones (their nearest corner is 0.2·√2 ≈ 0.283 m away).
        assert_eq!(cells.len(), 32);
        for i in 0..spec.len() {
            let centre = spec.centre(spec.cell(i));
            let near = (centre.x.abs() - 0.05)
                .max(0.0)
                .hypot((centre.y.abs() - 0.05).max(0.0))
                <= 0.25;
            assert_eq!(cells.contains(&i), near, "cell at {centre}");
        }
    }

    #[test]
    fn a_burning_box_heats_what_is_beside_it_in_every_mode() {
        let spec = map();
        let mut obstacle = vec![false; spec.len()];
        // A 1 × 1 m burning box at the origin: the fire fit of its hot cluster.
        with_box(
            &spec,
            &mut obstacle,
            Point2::new(-0.5, -0.5),
            Point2::new(0.5, 0.5),
        );
        let fire = Fire::from_radius(0.0, 0.0, 2f64.sqrt() / 2.0).unwrap();
        let (open, _) = heat_flux(&spec, &vec![false; spec.len()], &[fire], LineOfSight::None);
        for mode in [LineOfSight::Bresenham, LineOfSight::Linear] {
            let (flux, _) = heat_flux(&spec, &obstacle, &[fire], mode);
            for x in [0.85, 1.05, 2.05, -0.85, -2.05] {
                let cell = spec.cell_of(x, 0.05).unwrap();
                let i = spec.index(cell);
                assert!(flux[i] > 0.0, "{mode:?}: no heat at x = {x}");
                assert_eq!(flux[i], open[i], "{mode:?}: x = {x}");
            }
        }
    }

    #[test]
    fn a_wall_beyond_a_burning_box_still_casts_its_shadow() {
        let spec = map();
        let mut obstacle = vec![false; spec.len()];
        with_box(
            &spec,
            &mut obstacle,
            Point2::new(-0.5, -0.5),
            Point2::new(0.5, 0.5),
        );
        // A wall 2 m east of the box, 3 m long.
        with_box(
            &spec,
            &mut obstacle,
            Point2::new(2.0, -1.5),
            Point2::new(2.2, 1.5),
        );
        let fire = Fire::from_radius(0.0, 0.0, 2f64.sqrt() / 2.0).unwrap();
        for mode in [LineOfSight::Bresenham, LineOfSight::Linear] {
            let (flux, _) = heat_flux(&spec, &obstacle, &[fire], mode);
            let at = |x: f64, y: f64| flux[spec.index(spec.cell_of(x, y).unwrap())];
            assert!(at(1.55, 0.05) > 0.0, "{mode:?}: between box and wall");
            assert_eq!(at(3.05, 0.05), 0.0, "{mode:?}: behind the wall");
            assert!(at(-3.05, 0.05) > 0.0, "{mode:?}: the other side");
        }
    }

    #[test]
    fn a_burning_object_still_shades_another_fire() {
        let spec = map();
        let mut obstacle = vec![false; spec.len()];
        with_box(
            &spec,
            &mut obstacle,
            Point2::new(-0.5, -0.5),
            Point2::new(0.5, 0.5),
        );
        let burning = Fire::from_radius(0.0, 0.0, 2f64.sqrt() / 2.0).unwrap();
        let other = Fire::from_radius(-3.0, 0.05, 0.3).unwrap();
        let (alone, _) = heat_flux(&spec, &obstacle, &[other], LineOfSight::Bresenham);
        let behind = spec.index(spec.cell_of(2.05, 0.05).unwrap());
        assert_eq!(alone[behind], 0.0, "the box shades the other fire");
        let (both, _) = heat_flux(&spec, &obstacle, &[burning, other], LineOfSight::Linear);
        let (just_burning, _) = heat_flux(&spec, &obstacle, &[burning], LineOfSight::Linear);
        assert_eq!(both[behind], just_burning[behind]);
    }

    #[test]
    fn a_fire_beside_a_wall_is_shaded_by_it_as_the_paper_has_it() {
        let spec = map();
        let mut obstacle = vec![false; spec.len()];
        with_box(
            &spec,
            &mut obstacle,
            Point2::new(2.0, -1.5),
            Point2::new(2.2, 1.5),
        );
        // Its disc reaches into the wall, but its centre is in the open: the wall is not the
        // burning object, and every obstacle shades as in Algorithm 1.
        for fire in [
            Fire::from_radius(0.0, 0.0, 0.5).unwrap(),
            Fire::from_radius(1.7, 0.0, 0.5).unwrap(),
        ] {
            assert!(own_obstacle_cells(&spec, &obstacle, &fire).is_empty());
            assert!(matches!(
                obstacles_seen_by(&spec, &obstacle, &fire),
                Cow::Borrowed(_)
            ));
        }
    }

    #[test]
    fn the_footprint_is_the_burning_object_within_the_disc() {
        let spec = map();
        let mut obstacle = vec![false; spec.len()];
        // A box touching a wall; the fire on the box.
        with_box(
            &spec,
            &mut obstacle,
            Point2::new(-0.5, -0.5),
            Point2::new(0.5, 0.5),
        );
        with_box(
            &spec,
            &mut obstacle,
            Point2::new(0.5, -3.0),
            Point2::new(0.7, 3.0),
        );
        // A crate inside the disc but apart from the box.
        with_box(
            &spec,
            &mut obstacle,
            Point2::new(-0.5, -1.0),
            Point2::new(-0.3, -0.8),
        );
        let fire = Fire::from_radius(0.0, 0.0, 2f64.sqrt() / 2.0 + 0.05).unwrap();
        let own = own_obstacle_cells(&spec, &obstacle, &fire);
        let seen = obstacles_seen_by(&spec, &obstacle, &fire);
        assert!(matches!(seen, Cow::Owned(_)));
        let cleared: Vec<usize> = (0..spec.len())
            .filter(|&i| obstacle[i] != seen[i])
            .collect();
        assert_eq!(cleared, own);
        for (i, &o) in obstacle.iter().enumerate() {
            let centre = spec.centre(spec.cell(i));
            let in_box = centre.x.abs() < 0.5 && centre.y.abs() < 0.5;
            let in_disc = meets_disc(&spec, spec.cell(i), &fire);
            let wall = (0.5..0.7).contains(&centre.x) && centre.y.abs() < 3.0;
            // The box, and the wall it touches as far as the disc reaches; not the crate.
            let want = o && in_disc && (in_box || wall);
            assert_eq!(own.contains(&i), want, "cell at {centre:.2}");
        }
    }

    #[test]
    fn a_burning_box_seen_from_two_sides_is_its_fire_s_footprint() {
        let spec = map();
        let mut obstacle = vec![false; spec.len()];
        // What a LiDAR sees of a 1 m box from its south-west: two faces; the inside unseen.
        with_box(
            &spec,
            &mut obstacle,
            Point2::new(-0.5, -0.5),
            Point2::new(0.5, -0.4),
        );
        with_box(
            &spec,
            &mut obstacle,
            Point2::new(-0.5, -0.5),
            Point2::new(-0.4, 0.5),
        );
        let extent = crate::fire::Extent {
            min_xy_m: [-0.5, -0.5],
            max_xy_m: [0.5, 0.5],
        };
        let fire = Fire {
            extent_m: Some(extent),
            ..Fire::from_radius(0.0, 0.0, 2f64.sqrt() / 2.0).unwrap()
        };
        // Its centre is in the unseen inside, not on an obstacle: the extent finds the object.
        assert!(!obstacle[spec.index(spec.cell_of(0.0, 0.0).unwrap())]);
        let own = own_obstacle_cells(&spec, &obstacle, &fire);
        let faces: Vec<usize> = (0..spec.len()).filter(|&i| obstacle[i]).collect();
        assert_eq!(own, faces);
        let (flux, _) = heat_flux(&spec, &obstacle, &[fire], LineOfSight::Linear);
        let beside = spec.index(spec.cell_of(-0.85, -0.85).unwrap());
        assert!(flux[beside] > 1000.0, "{} W/m² beside it", flux[beside]);
    }

    #[test]
    fn a_flame_beside_a_wall_its_disc_reaches_is_shaded_by_it() {
        let spec = map();
        let mut obstacle = vec![false; spec.len()];
        with_box(
            &spec,
            &mut obstacle,
            Point2::new(0.45, -2.0),
            Point2::new(0.6, 2.0),
        );
        // A flame 0.6 × 0.4 m whose circumscribed disc reaches into the wall; its hot points are
        // not on the wall.
        let extent = crate::fire::Extent {
            min_xy_m: [-0.3, -0.2],
            max_xy_m: [0.2, 0.2],
        };
        let fire = Fire {
            extent_m: Some(extent),
            ..Fire::from_radius(-0.05, 0.0, 0.5).unwrap()
        };
        assert!(disc_cells(&spec, &fire).iter().any(|&i| obstacle[i]));
        assert!(own_obstacle_cells(&spec, &obstacle, &fire).is_empty());
    }
}
