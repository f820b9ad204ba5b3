//! LiDAR scans through the field's height grid: walls are obstacles, the burner tray is not,
//! flames are transparent.

use firefield_core::field::HeightGrid;
use firefield_proto::msg::PointCloud;
use nalgebra::Point3;

use crate::common::{at, sim, sim_at};

fn points(cloud: &PointCloud) -> Vec<Point3<f64>> {
    cloud
        .xyz()
        .unwrap()
        .into_iter()
        .map(|[x, y, z]| Point3::new(f64::from(x), f64::from(y), f64::from(z)))
        .collect()
}

#[test]
fn scans_are_bounded_and_hit_the_ground_around_the_robot() {
    let sim = sim("fire-off");
    let cloud = sim.lidar(at(1.0));
    assert!(
        cloud.n_points <= 30_000 && cloud.n_points > 5_000,
        "{}",
        cloud.n_points
    );
    let pts = points(&cloud);
    // The ground reads z ≈ 0 (±3 cm noise) within 15 m.
    let ground = pts.iter().filter(|p| p.z.abs() < 0.04).count();
    assert!(ground * 10 > pts.len() * 9, "{ground} of {}", pts.len());
    for p in &pts {
        let r = (p - Point3::new(-5.1, 0.0, 0.6)).norm();
        assert!(r <= 15.1, "{p}");
    }
}

#[test]
fn the_wall_is_an_obstacle_and_the_tray_is_not() {
    let scenario = firefield_sim::Scenario::builtin("wall").unwrap();
    let spec = scenario.map.spec().unwrap();
    let mut heights = HeightGrid::new(spec);
    // Scans along the robot's line, after ignition (flames must not matter).
    for (k, x) in [-5.0, -4.0, -3.0, -2.5, -3.5].into_iter().enumerate() {
        let sim = sim_at("wall", x, 1.6, -0.3);
        heights.insert(&points(&sim.lidar(at(6.0 + f64::from(k as u8)))));
    }
    let ground = heights.local_ground_m(-5.0, 1.6).unwrap();
    assert!(ground.abs() < 0.03, "{ground}");
    let obstacle = heights.obstacles(Some(ground), scenario.field.h_robot_m);
    let cells_in = |x0: f64, x1: f64, y0: f64, y1: f64| {
        let mut cells = Vec::new();
        for i in 0..spec.len() {
            let centre = spec.centre(spec.cell(i));
            if (x0..=x1).contains(&centre.x) && (y0..=y1).contains(&centre.y) {
                cells.push(i);
            }
        }
        cells
    };
    // The cells the wall covers (two rows: its footprint is y in [0.95, 1.05]).
    let wall = cells_in(-1.96, 1.96, 0.9 + 1e-6, 1.1 - 1e-6);
    assert_eq!(wall.len(), 2 * 40);
    let observed: Vec<usize> = wall
        .iter()
        .copied()
        .filter(|&i| heights.heights_m()[i].is_finite())
        .collect();
    // Scanned from the north, the north row is seen along most of the wall's length...
    let north = cells_in(-1.96, 1.96, 1.0 + 1e-6, 1.1 - 1e-6);
    let north_seen = north
        .iter()
        .filter(|&&i| heights.heights_m()[i].is_finite())
        .count();
    assert!(
        north_seen * 10 >= north.len() * 8,
        "{north_seen} of {}",
        north.len()
    );
    // ...and every wall cell seen is an obstacle.
    assert!(observed.iter().all(|&i| obstacle[i]));
    // The tray's cells are seen, low, and not obstacles.
    let tray = cells_in(-0.2, 0.2, -0.15, 0.15);
    let seen: Vec<f32> = tray
        .iter()
        .map(|&i| heights.heights_m()[i])
        .filter(|h| h.is_finite())
        .collect();
    assert!(!seen.is_empty(), "the tray was not scanned");
    assert!(seen.iter().any(|&h| h > 0.06), "{seen:?}");
    assert!(tray.iter().all(|&i| !obstacle[i]));
    // Nothing but the wall is an obstacle (its end faces fall in the cells just past its ends).
    for (i, _) in obstacle.iter().enumerate().filter(|(_, o)| **o) {
        let centre = spec.centre(spec.cell(i));
        assert!(
            centre.x.abs() < 2.1 && (0.9..1.1).contains(&centre.y),
            "obstacle at {centre}"
        );
    }
}

#[test]
fn flames_are_transparent_to_the_lidar() {
    let sim = sim_at("wall", -3.0, 0.0, 0.0);
    let before = sim.lidar(at(4.0));
    let after = sim.lidar(at(6.0));
    // Same geometry (noise differs with the frame time): same points up to the noise.
    assert_eq!(before.n_points, after.n_points);
    let (a, b) = (points(&before), points(&after));
    assert!(a.iter().zip(&b).all(|(p, q)| (p - q).norm() < 0.1));
    // No return from the flame volume above the tray.
    assert!(
        !b.iter()
            .any(|p| p.x.abs() < 0.25 && p.y.abs() < 0.2 && p.z > 0.15)
    );
}
