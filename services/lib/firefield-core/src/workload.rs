//! Generated scenes for the benchmarks (`cargo bench` and `firefield bench`), so both measure
//! the same workload: deterministic, from [`SplitMix64`].

use nalgebra::Point3;

use crate::field::HeightGrid;
use crate::fire::{Fire, FireError};
use crate::grid::GridSpec;
use crate::rng::SplitMix64;

/// Flat ground (one LiDAR point per cell, ±2 cm) with 20 walls 2 m high and a tenth of the map
/// long, alternately along x and y, over a square map of side `size_m` centred on the origin.
#[must_use]
pub fn walled_ground(spec: GridSpec, size_m: f64, rng: &mut SplitMix64) -> HeightGrid {
    let half = size_m / 2.0;
    let mut points: Vec<Point3<f64>> = (0..spec.len())
        .map(|_| {
            Point3::new(
                rng.range(-half, half),
                rng.range(-half, half),
                rng.range(-0.02, 0.02),
            )
        })
        .collect();
    for k in 0..20 {
        let (x0, y0) = (rng.range(-half, half), rng.range(-half, half));
        let horizontal = k % 2 == 0;
        for _ in 0..20_000 {
            let t = rng.range(0.0, size_m / 10.0);
            let (x, y) = if horizontal {
                (x0 + t, y0)
            } else {
                (x0, y0 + t)
            };
            points.push(Point3::new(x, y, rng.range(0.0, 2.0)));
        }
    }
    let mut grid = HeightGrid::new(spec);
    grid.insert(&points);
    grid
}

/// The three fires of the 200 m map's workload (78.5 kW, 200 kW, 50 kW).
pub fn three_fires() -> Result<[Fire; 3], FireError> {
    Ok([
        Fire::from_power(10.0, 5.0, 78_500.0)?,
        Fire::from_power(-30.0, 40.0, 200_000.0)?,
        Fire::from_power(60.0, -50.0, 50_000.0)?,
    ])
}
