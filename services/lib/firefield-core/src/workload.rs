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

/// A whole LiDAR cloud of a burning building's floor, as registered scans pile it up: `n`
/// points in random order over a square map of side `size_m` centred on the origin, 70 % on the
/// floor (±2 cm) and 30 % on `walls` walls 2.5 m high, each a tenth of the map long,
/// alternately along x and y.
#[must_use]
pub fn lidar_cloud(size_m: f64, n: usize, walls: usize, rng: &mut SplitMix64) -> Vec<Point3<f64>> {
    let half = size_m / 2.0;
    let wall_lines: Vec<(f64, f64, bool)> = (0..walls)
        .map(|k| (rng.range(-half, half), rng.range(-half, half), k % 2 == 0))
        .collect();
    (0..n)
        .map(|_| {
            if wall_lines.is_empty() || rng.range(0.0, 1.0) < 0.7 {
                return Point3::new(
                    rng.range(-half, half),
                    rng.range(-half, half),
                    rng.range(-0.02, 0.02),
                );
            }
            let k = (rng.range(0.0, wall_lines.len() as f64) as usize).min(wall_lines.len() - 1);
            let (x0, y0, horizontal) = wall_lines[k];
            let t = rng.range(0.0, size_m / 10.0);
            let (x, y) = if horizontal {
                (x0 + t, y0)
            } else {
                (x0, y0 + t)
            };
            Point3::new(x, y, rng.range(0.0, 2.5))
        })
        .collect()
}

/// The hot points of a fire seen at close range by a 640 × 512 thermal camera: `blobs` dense
/// Gaussian blobs (σ = `sigma_m`) of `per_blob` points, centres uniform over 60 × 60 × 3 m, plus
/// a tenth as many points scattered uniformly over the same box.
#[must_use]
pub fn fire_blobs(
    blobs: usize,
    per_blob: usize,
    sigma_m: f64,
    rng: &mut SplitMix64,
) -> Vec<Point3<f64>> {
    let mut gauss = || {
        // Box–Muller.
        let u = rng.range(f64::MIN_POSITIVE, 1.0);
        let v = rng.range(0.0, 1.0);
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    };
    let mut points = Vec::with_capacity(blobs * per_blob * 11 / 10);
    // The centres and the scatter from a stream of their own (`gauss` holds `rng`).
    let mut rng2 = SplitMix64::new(0x0f1e);
    let centres: Vec<(f64, f64, f64)> = (0..blobs)
        .map(|_| {
            (
                rng2.range(-30.0, 30.0),
                rng2.range(-30.0, 30.0),
                rng2.range(0.0, 3.0),
            )
        })
        .collect();
    for &(cx, cy, cz) in &centres {
        for _ in 0..per_blob {
            let (dx, dy, dz) = (gauss(), gauss(), gauss());
            points.push(Point3::new(
                cx + sigma_m * dx,
                cy + sigma_m * dy,
                cz + sigma_m * dz,
            ));
        }
    }
    for _ in 0..blobs * per_blob / 10 {
        points.push(Point3::new(
            rng2.range(-30.0, 30.0),
            rng2.range(-30.0, 30.0),
            rng2.range(0.0, 3.0),
        ));
    }
    points
}

/// `lines` long thin lines of `per_line` points 5 cm apart (±1 cm), in random directions over a
/// 100 m square: a hot pipe, a burning cable tray.
#[must_use]
pub fn thin_lines(lines: usize, per_line: usize, rng: &mut SplitMix64) -> Vec<Point3<f64>> {
    let mut points = Vec::with_capacity(lines * per_line);
    for _ in 0..lines {
        let (x0, y0, z0) = (
            rng.range(-50.0, 50.0),
            rng.range(-50.0, 50.0),
            rng.range(0.0, 3.0),
        );
        let a = rng.range(0.0, std::f64::consts::TAU);
        let (dx, dy) = (a.cos() * 0.05, a.sin() * 0.05);
        for k in 0..per_line {
            let t = k as f64;
            points.push(Point3::new(
                x0 + t * dx + rng.range(-0.01, 0.01),
                y0 + t * dy + rng.range(-0.01, 0.01),
                z0 + rng.range(-0.01, 0.01),
            ));
        }
    }
    points
}

/// `n` points in one dense cluster: a ball of radius 3 m, uniform.
#[must_use]
pub fn one_cluster(n: usize, rng: &mut SplitMix64) -> Vec<Point3<f64>> {
    let mut points = Vec::with_capacity(n);
    while points.len() < n {
        let p = Point3::new(
            rng.range(-3.0, 3.0),
            rng.range(-3.0, 3.0),
            rng.range(-3.0, 3.0),
        );
        if p.coords.norm() <= 3.0 {
            points.push(p);
        }
    }
    points
}

/// `n` points scattered uniformly over a `side_m` square, 0–3 m high: hot embers, or a sparse
/// cloud with few neighbours within eps.
#[must_use]
pub fn sparse_scatter(n: usize, side_m: f64, rng: &mut SplitMix64) -> Vec<Point3<f64>> {
    let half = side_m / 2.0;
    (0..n)
        .map(|_| {
            Point3::new(
                rng.range(-half, half),
                rng.range(-half, half),
                rng.range(0.0, 3.0),
            )
        })
        .collect()
}

/// One revolution of a spinning LiDAR `height_m` above a flat floor at z = 0, as a robot carries
/// it: 16 rings from −15° to +15° in steps of 2°, `azimuths` beams a ring. Beams that point
/// down hit the floor out to `max_range_m`; every other sector of 30° is closed by a wall of
/// 1.5 m at `wall_m`, which stops the floor beams beyond it and takes the level beams' returns.
/// In the sensor's order (ring by ring) and relative to it in x and y; the origin is
/// `(0, 0, height_m)`.
#[must_use]
pub fn ring_scan(
    height_m: f64,
    azimuths: usize,
    wall_m: f64,
    max_range_m: f64,
) -> Vec<Point3<f64>> {
    let mut points = Vec::new();
    for ring in 0..16 {
        let elevation = (-15.0 + 2.0 * f64::from(ring)).to_radians();
        for a in 0..azimuths {
            let azimuth = std::f64::consts::TAU * a as f64 / azimuths as f64;
            let (c, s) = (azimuth.cos(), azimuth.sin());
            let wall = (azimuth.to_degrees() / 30.0) as usize % 2 == 0;
            if elevation < 0.0 {
                let r = height_m / (-elevation).tan();
                if r < max_range_m && !(wall && r > wall_m) {
                    points.push(Point3::new(r * c, r * s, 0.0));
                    continue;
                }
            }
            let z = height_m + wall_m * elevation.tan();
            if wall && (0.0..=1.5).contains(&z) {
                points.push(Point3::new(wall_m * c, wall_m * s, z));
            }
        }
    }
    points
}

/// The points in a random order (Fisher–Yates), as no sensor delivers them sorted by cluster.
pub fn shuffle(points: &mut [Point3<f64>], rng: &mut SplitMix64) {
    for i in (1..points.len()).rev() {
        let j = (rng.next_u64() % (i as u64 + 1)) as usize;
        points.swap(i, j);
    }
}

/// The four shapes of issue 20 at 200k points each, shuffled: dense fire blobs (60 × 3000,
/// σ 0.6 m, 10 % scatter), long thin lines (50 × 4000, 5 cm apart), one cluster, and a sparse
/// scatter over 1 km.
#[must_use]
pub fn dbscan_shapes(rng: &mut SplitMix64) -> [(&'static str, Vec<Point3<f64>>); 4] {
    let mut shapes = [
        ("dense fire blobs", fire_blobs(60, 3_000, 0.6, rng)),
        ("thin lines", thin_lines(50, 4_000, rng)),
        ("one cluster", one_cluster(200_000, rng)),
        ("sparse scatter", sparse_scatter(200_000, 1000.0, rng)),
    ];
    for (_, points) in &mut shapes {
        shuffle(points, rng);
    }
    shapes
}
