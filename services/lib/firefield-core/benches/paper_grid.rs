//! The paper's 200 × 200 grid at 0.1 m: Algorithm 1 with Bresenham line of sight, then A* from
//! corner to corner; plus detection and registration at the paper's scale.
//!
//! Run: `cargo bench -p firefield-core --bench paper_grid`.

// A benchmark on fixed, valid inputs: a failure is a bug to see at once.
#![allow(clippy::expect_used)]

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use firefield_core::camera::{CameraModel, PlumbBob};
use firefield_core::dbscan::DbscanParams;
use firefield_core::detect::{DEFAULT_HOT_K, detect};
use firefield_core::field::{Field, FieldParams, HeightGrid, LineOfSight};
use firefield_core::fire::Fire;
use firefield_core::grid::GridSpec;
use firefield_core::plan::{CostMap, DEFAULT_BETA};
use firefield_core::registration::{ThermalImage, register};
use firefield_core::rng::SplitMix64;
use nalgebra::{Isometry3, Point2, Point3};

/// Ground everywhere, three walls, as a LiDAR would see them.
fn scene_heights(spec: GridSpec) -> HeightGrid {
    let mut rng = SplitMix64::new(7);
    let mut points = Vec::new();
    for _ in 0..60_000 {
        points.push(Point3::new(
            rng.range(-10.0, 10.0),
            rng.range(-10.0, 10.0),
            rng.range(-0.02, 0.02),
        ));
    }
    for (x0, y0, x1, y1) in [
        (-2.0, 1.0, 2.0, 1.0),
        (4.0, -6.0, 4.0, 2.0),
        (-8.0, 5.0, -3.0, 5.0),
    ] {
        for _ in 0..3000 {
            let t = rng.unit();
            points.push(Point3::new(
                x0 + t * (x1 - x0),
                y0 + t * (y1 - y0),
                rng.range(0.0, 1.5),
            ));
        }
    }
    let mut heights = HeightGrid::new(spec);
    heights.insert(&points);
    heights
}

fn bench_grid(c: &mut Criterion) {
    let spec = GridSpec::square(20.0, 0.1, None).expect("valid grid");
    let heights = scene_heights(spec);
    let fires = [Fire::from_power(0.0, 0.0, 78_500.0).expect("valid fire")];
    let params = FieldParams::default();
    c.bench_function("field 200x200, 1 fire, Bresenham LoS", |b| {
        b.iter(|| {
            Field::compute(
                black_box(&heights),
                Point2::new(-9.0, -9.0),
                &fires,
                params,
                LineOfSight::Bresenham,
            )
        });
    });
    let field = Field::compute(
        &heights,
        Point2::new(-9.0, -9.0),
        &fires,
        params,
        LineOfSight::Bresenham,
    );
    let map = CostMap::new(spec, field.occupancy.clone(), DEFAULT_BETA).expect("valid cost map");
    c.bench_function("A* 200x200 corner to corner, heat field", |b| {
        b.iter(|| {
            map.plan(
                black_box(Point2::new(-9.95, -9.95)),
                Point2::new(9.95, 9.95),
            )
            .expect("a path")
        });
    });
    c.bench_function("field + A* 200x200 (the paper's grid)", |b| {
        b.iter(|| {
            let field = Field::compute(
                &heights,
                Point2::new(-9.0, -9.0),
                &fires,
                params,
                LineOfSight::Bresenham,
            );
            let map = CostMap::new(spec, field.occupancy, DEFAULT_BETA).expect("valid cost map");
            map.plan(Point2::new(-9.95, -9.95), Point2::new(9.95, 9.95))
                .expect("a path")
        });
    });
}

fn bench_detect(c: &mut Criterion) {
    // 20 000 cold points, a 400-point flame, 30 hot outliers: scene1's proportions.
    let mut rng = SplitMix64::new(11);
    let mut points = Vec::new();
    let mut temperature = Vec::new();
    for _ in 0..20_000 {
        points.push(Point3::new(
            rng.range(-10.0, 10.0),
            rng.range(-10.0, 10.0),
            rng.range(0.0, 2.0),
        ));
        temperature.push(rng.range(280.0, 340.0));
    }
    for _ in 0..400 {
        points.push(Point3::new(
            rng.range(-0.4, 0.4),
            rng.range(-0.4, 0.4),
            rng.range(0.0, 0.8),
        ));
        temperature.push(rng.range(380.0, 465.0));
    }
    for _ in 0..30 {
        points.push(Point3::new(
            rng.range(-10.0, 10.0),
            rng.range(-10.0, 10.0),
            rng.range(0.0, 2.0),
        ));
        temperature.push(400.0);
    }
    c.bench_function("detect 20k points (430 hot)", |b| {
        b.iter(|| {
            detect(
                black_box(&points),
                &temperature,
                DEFAULT_HOT_K,
                DbscanParams::default(),
            )
            .expect("valid")
        });
    });
}

fn bench_register(c: &mut Criterion) {
    let camera = CameraModel::new(
        160,
        120,
        [144.0, 0.0, 79.5, 0.0, 144.0, 59.5, 0.0, 0.0, 1.0],
        PlumbBob {
            k1: -0.18,
            k2: 0.04,
            p1: 0.001,
            p2: -0.0007,
            k3: 0.0,
        },
    )
    .expect("valid camera");
    let image = ThermalImage::from_kelvin(160, 120, vec![300.0; 160 * 120]).expect("valid image");
    let mut rng = SplitMix64::new(3);
    let points: Vec<Point3<f64>> = (0..100_000)
        .map(|_| {
            Point3::new(
                rng.range(-3.0, 3.0),
                rng.range(-2.0, 2.0),
                rng.range(0.5, 8.0),
            )
        })
        .collect();
    c.bench_function("register 100k depth points, 160x120 thermal", |b| {
        b.iter(|| {
            register(
                black_box(&points),
                &Isometry3::identity(),
                &camera,
                &image,
                DEFAULT_HOT_K,
            )
            .expect("valid")
        });
    });
}

criterion_group!(benches, bench_grid, bench_detect, bench_register);
criterion_main!(benches);
