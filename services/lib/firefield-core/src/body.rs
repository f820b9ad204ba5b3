//! The robot's body in the heat.
//!
//! The planner plans the robot's centre. With a robot radius `ρ > 0` the obstacles are inflated
//! by `ρ` so that the body clears them; the heat must be too, or the robot's side could stand in
//! `q ≥ q_danger` while its centre does not. A cell is **thermally lethal** when it is inside a
//! fire's hemisphere or its heat term `min(q / q_danger, 1)` is 1; every cell whose centre lies
//! within `ρ` of a thermally lethal cell's centre is lethal too (the same exact inflation as the
//! obstacles', [`crate::field::inflate`]). With `ρ = 0` nothing changes: the thermally lethal
//! cells already have an occupancy of 1.

use crate::field::inflate_into;
use crate::grid::GridSpec;

/// Whether a cell of heat flux `q_w_m2` (and inside a fire or not) is thermally lethal: its
/// heat term, computed as the blend computes it (in f64, then rounded to f32), is 1.
#[must_use]
pub fn thermally_lethal(q_w_m2: f32, inside_fire: bool, q_danger_w_m2: f64) -> bool {
    inside_fire || (f64::from(q_w_m2) / q_danger_w_m2).min(1.0) as f32 >= 1.0
}

/// The thermally lethal cells of a field into `lethal`, and their inflation by `radius_m` into
/// `inflated` (buffers reused); every inflated cell's occupancy set to 1.
pub fn inflate_heat_into(
    spec: &GridSpec,
    heat_flux_w_m2: &[f32],
    inside_fire: &[bool],
    q_danger_w_m2: f64,
    radius_m: f64,
    (lethal, inflated): (&mut Vec<bool>, &mut Vec<bool>),
    occupancy: &mut [f32],
) {
    lethal.clear();
    lethal.extend(
        heat_flux_w_m2
            .iter()
            .zip(inside_fire)
            .map(|(&q, &inside)| thermally_lethal(q, inside, q_danger_w_m2)),
    );
    inflate_into(spec, lethal, radius_m, inflated);
    if radius_m > 0.0 {
        for (o, &hot) in occupancy.iter_mut().zip(inflated.iter()) {
            if hot {
                *o = 1.0;
            }
        }
    }
}

/// The offsets `(dr, dc)` of the cells whose centre lies within `radius_m` of a cell's centre,
/// as [`inflate_into`] decides it (squared cell distances are exact integers in f64).
#[must_use]
pub fn disk_offsets(spec: &GridSpec, radius_m: f64) -> Vec<(i64, i64)> {
    if !(radius_m > 0.0) {
        return vec![(0, 0)];
    }
    let r_cells2 = (radius_m / spec.resolution_m()).powi(2) * (1.0 + 1e-9);
    let reach = r_cells2.sqrt().floor() as i64 + 1;
    (-reach..=reach)
        .flat_map(|dr| (-reach..=reach).map(move |dc| (dr, dc)))
        .filter(|&(dr, dc)| ((dr * dr + dc * dc) as f64) <= r_cells2)
        .collect()
}

/// After the cells `flipped` of `source` changed, `inflated` (the inflation of `source` by the
/// disk `offsets`) made right again around them; returns the cells whose inflation changed.
pub fn reinflate_around(
    spec: &GridSpec,
    offsets: &[(i64, i64)],
    source: &[bool],
    inflated: &mut [bool],
    flipped: &[usize],
) -> Vec<usize> {
    let (w, h) = (spec.width() as i64, spec.height() as i64);
    let cell_at =
        |r: i64, c: i64| ((0..h).contains(&r) && (0..w).contains(&c)).then(|| (r * w + c) as usize);
    let mut around: Vec<usize> = Vec::new();
    for &i in flipped {
        let (r, c) = ((i as i64) / w, (i as i64) % w);
        around.extend(
            offsets
                .iter()
                .filter_map(|&(dr, dc)| cell_at(r + dr, c + dc)),
        );
    }
    around.sort_unstable();
    around.dedup();
    let mut changed = Vec::new();
    for i in around {
        let (r, c) = ((i as i64) / w, (i as i64) % w);
        let now = offsets.iter().any(|&(dr, dc)| {
            cell_at(r + dr, c + dc).is_some_and(|j| source.get(j).copied().unwrap_or(false))
        });
        if let Some(d) = inflated.get_mut(i) {
            if *d != now {
                *d = now;
                changed.push(i);
            }
        }
    }
    changed
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::{Field, FieldParams, HeightGrid, LineOfSight};
    use crate::fire::{Caution, Fire};
    use nalgebra::{Point2, Point3};

    fn flat(spec: GridSpec) -> HeightGrid {
        let floor: Vec<Point3<f64>> = (0..spec.len())
            .map(|i| {
                let centre = spec.centre(spec.cell(i));
                Point3::new(centre.x, centre.y, 0.0)
            })
            .collect();
        let mut heights = HeightGrid::new(spec);
        heights.insert(&floor);
        heights
    }

    #[test]
    fn the_robot_body_keeps_its_radius_from_the_danger() {
        let spec = GridSpec::new(120, 120, 0.1, -6.0, -6.0).unwrap();
        let heights = flat(spec);
        let fire = Fire::from_power(0.0, 0.0, 78_500.0).unwrap();
        let q_danger = Caution::default().q_danger_w_m2();
        let d_safe = fire.safe_distance_m(q_danger);
        for radius_m in [0.0, 0.3, 0.6] {
            let params = FieldParams::new(Caution::default(), 0.5, radius_m).unwrap();
            let field = Field::compute(
                &heights,
                Point2::origin(),
                &[fire],
                params,
                LineOfSight::Linear,
            );
            for i in 0..spec.len() {
                let p = spec.centre(spec.cell(i));
                let r = p.x.hypot(p.y);
                let lethal = field.occupancy[i] >= 1.0;
                // Cells whose centre is within the radius of a cell in danger are lethal; a
                // tenth of a cell of slack for the danger zone's cell boundary.
                if r < d_safe + radius_m - 0.15 {
                    assert!(lethal, "ρ {radius_m}: {p:.2} at {r:.2} m is not lethal");
                }
                if r > d_safe + radius_m + 0.15 {
                    assert!(!lethal, "ρ {radius_m}: {p:.2} at {r:.2} m is lethal");
                }
                assert_eq!(field.heat_inflated[i], lethal, "{p:.2}");
            }
        }
    }

    #[test]
    fn the_offsets_are_the_inflation_disk() {
        let spec = GridSpec::new(40, 30, 0.1, 0.0, 0.0).unwrap();
        let mut source = vec![false; spec.len()];
        for i in [0, 75, 612, 1199] {
            source[i] = true;
        }
        for radius_m in [0.0, 0.1, 0.25, 0.6] {
            let mut want = Vec::new();
            inflate_into(&spec, &source, radius_m, &mut want);
            let mut got = vec![false; spec.len()];
            let offsets = disk_offsets(&spec, radius_m);
            let changed = reinflate_around(&spec, &offsets, &source, &mut got, &[0, 75, 612, 1199]);
            assert_eq!(got, want, "ρ {radius_m}");
            assert_eq!(changed.len(), want.iter().filter(|&&x| x).count());
        }
    }
}
