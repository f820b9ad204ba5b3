//! The workloads of the performance issue, at scale, on generated (deterministic) data:
//! registration of 500k depth points, DBSCAN on 200k hot points (and on 200k points of each shape
//! of issue 20: dense blobs with noise, a sparse scatter, long lines, one big blob, at
//! min_samples 2, 5 and 10), the field on 2000 × 2000 cells with 3 fires and walls (each stage,
//! and both line-of-sight modes), and A* corner to corner on that field. The generators are those
//! of `firefield bench`.
//!
//! Run: `cargo bench -p firefield-core --bench scale` (a filter after `--` selects workloads).

// A benchmark on fixed, valid inputs: a failure is a bug to see at once.
#![allow(clippy::expect_used)]

use std::hint::black_box;
use std::time::Duration;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use firefield_core::camera::{CameraModel, PlumbBob};
use firefield_core::dbscan::{DbscanParams, DbscanWorkspace};
use firefield_core::field::{
    Field, FieldParams, FieldWorkspace, HeightGrid, LineOfSight, blend_occupancy, heat_flux,
    inflate,
};
use firefield_core::fire::Fire;
use firefield_core::grid::GridSpec;
use firefield_core::incremental::{FieldUpdate, IncrementalField};
use firefield_core::los;
use firefield_core::plan::{CostMap, DEFAULT_BETA, SearchWorkspace};
use firefield_core::registration::{RegistrationWorkspace, ThermalImage};
use firefield_core::rng::SplitMix64;
use firefield_core::workload::{self, three_fires, walled_ground};
use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion};

fn bench_field(c: &mut Criterion) {
    let spec = GridSpec::square(200.0, 0.1, None).expect("valid grid");
    let grid = walled_ground(spec, 200.0, &mut SplitMix64::new(2026));
    let fires = three_fires().expect("valid fires");
    let params = FieldParams::default();
    let mut g = c.benchmark_group("field 2000x2000");
    g.sample_size(20).measurement_time(Duration::from_secs(8));
    g.bench_function("full update, 3 fires, linear LoS", |b| {
        b.iter(|| {
            Field::compute(
                black_box(&grid),
                Point2::origin(),
                &fires,
                params,
                LineOfSight::Linear,
            )
        });
    });
    // The same, as a service repeats it: into the buffers of the last update.
    let mut steady = Field::compute(&grid, Point2::origin(), &fires, params, LineOfSight::Linear);
    let mut workspace = FieldWorkspace::default();
    g.bench_function(
        "full update into reused buffers, 3 fires, linear LoS",
        |b| {
            b.iter(|| {
                steady.compute_into(
                    &mut workspace,
                    black_box(&grid),
                    Point2::origin(),
                    &fires,
                    params,
                    LineOfSight::Linear,
                );
            });
        },
    );
    drop((steady, workspace));
    // The stages of a full update.
    let ground = grid.local_ground_m(0.0, 0.0);
    let obstacle = grid.obstacles(ground, params.h_robot_m());
    g.bench_function("stage: local ground", |b| {
        b.iter(|| black_box(&grid).local_ground_m(0.0, 0.0));
    });
    g.bench_function("stage: obstacles", |b| {
        b.iter(|| black_box(&grid).obstacles(ground, params.h_robot_m()));
    });
    g.bench_function("stage: inflation by 0.3 m (EDT)", |b| {
        b.iter(|| inflate(&spec, black_box(&obstacle), 0.3));
    });
    g.bench_function("stage: visibility of 1 fire, linear", |b| {
        b.iter(|| los::visibility(&spec, black_box(&obstacle), Point2::new(10.0, 5.0)));
    });
    g.bench_function("stage: heat flux, 3 fires, linear LoS", |b| {
        b.iter(|| heat_flux(&spec, black_box(&obstacle), &fires, LineOfSight::Linear));
    });
    g.bench_function("stage: heat flux, 3 fires, no LoS", |b| {
        b.iter(|| heat_flux(&spec, black_box(&obstacle), &fires, LineOfSight::None));
    });
    let (flux, inside) = heat_flux(&spec, &obstacle, &fires, LineOfSight::Linear);
    g.bench_function("stage: blend", |b| {
        b.iter(|| blend_occupancy(black_box(&obstacle), &flux, &inside, 2500.0));
    });
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    g.bench_function("full update, 3 fires, Bresenham LoS", |b| {
        b.iter(|| {
            Field::compute(
                black_box(&grid),
                Point2::origin(),
                &fires,
                params,
                LineOfSight::Bresenham,
            )
        });
    });
    g.finish();
}

/// The incremental field at 2000 × 2000: one LiDAR scan that adds a wall far from the robot
/// (beyond the local ground's 10 m), and one fire moved. The state is cloned outside the timing.
fn bench_incremental(c: &mut Criterion) {
    let spec = GridSpec::square(200.0, 0.1, None).expect("valid grid");
    let grid = walled_ground(spec, 200.0, &mut SplitMix64::new(2026));
    let fires = three_fires().expect("valid fires");
    let state = IncrementalField::new(
        grid,
        Point2::origin(),
        &fires,
        FieldParams::default(),
        LineOfSight::Linear,
    );
    let mut rng = SplitMix64::new(9);
    // 600 points of a 3 m wall, 1.5 m high, 30 m from the robot and 25 m from the nearest fire.
    let scan: Vec<Point3<f64>> = (0..600)
        .map(|_| {
            Point3::new(
                rng.range(30.0, 33.0),
                rng.range(-20.0, -19.9),
                rng.range(0.6, 1.5),
            )
        })
        .collect();
    let moved = Fire::from_power(12.0, 6.0, 78_500.0).expect("valid fire");
    {
        let mut check = state.clone();
        let (_, update) = check.insert_scan(&scan);
        assert!(matches!(update, FieldUpdate::Window { .. }), "{update:?}");
    }
    let mut g = c.benchmark_group("field incremental 2000x2000");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    g.bench_function("one LiDAR scan (a 3 m wall, 30 m away)", |b| {
        b.iter_batched(
            || state.clone(),
            |mut s| {
                s.insert_scan(black_box(&scan));
                s
            },
            BatchSize::LargeInput,
        );
    });
    g.bench_function("one fire moved", |b| {
        b.iter_batched(
            || state.clone(),
            |mut s| {
                s.move_fire(0, black_box(moved));
                s
            },
            BatchSize::LargeInput,
        );
    });
    g.finish();
}

/// One LiDAR revolution with free-space clearing, as the field service takes each scan: 16
/// rings of 1800 beams from 0.5 m over a floor, walls at 8 m, on a 60 m map at 0.1 m with local
/// ground, the same scan again and again (the steady state: nothing left to clear).
fn bench_clearing(c: &mut Criterion) {
    let spec = GridSpec::square(60.0, 0.1, None).expect("valid grid");
    let scan = workload::ring_scan(0.5, 1800, 8.0, 20.0);
    let origin = Point3::new(0.0, 0.0, 0.5);
    let mut grid = HeightGrid::with_returns(spec);
    grid.insert_scan_from(origin, &scan, 2.0);
    let mut g = c.benchmark_group("clearing");
    g.sample_size(20);
    g.bench_function(format!("{} points, 60 m map at 0.1 m", scan.len()), |b| {
        b.iter(|| grid.insert_scan_from(origin, black_box(&scan), 2.0).1.len());
    });
    g.finish();
}

fn bench_plan(c: &mut Criterion) {
    let spec = GridSpec::square(200.0, 0.1, None).expect("valid grid");
    let grid = walled_ground(spec, 200.0, &mut SplitMix64::new(2026));
    let field = Field::compute(
        &grid,
        Point2::origin(),
        &three_fires().expect("valid fires"),
        FieldParams::default(),
        LineOfSight::Linear,
    );
    let map = CostMap::new(spec, field.occupancy, DEFAULT_BETA).expect("valid cost map");
    let mut g = c.benchmark_group("plan");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    g.bench_function("A* 2000x2000 corner to corner, heat field", |b| {
        b.iter(|| {
            map.plan(
                black_box(Point2::new(-99.95, -99.95)),
                Point2::new(99.95, 99.95),
            )
            .expect("a path")
        });
    });
    // As the planner node plans: in one workspace, whose pages stay mapped between plans.
    let mut search = SearchWorkspace::new();
    g.bench_function(
        "A* 2000x2000 corner to corner, heat field, workspace kept",
        |b| {
            b.iter(|| {
                map.plan_in(
                    &mut search,
                    black_box(Point2::new(-99.95, -99.95)),
                    Point2::new(99.95, 99.95),
                )
                .expect("a path")
            });
        },
    );
    g.finish();
}

fn bench_dbscan(c: &mut Criterion) {
    let mut rng = SplitMix64::new(5);
    // 70 flames of a large fire scene, 3 m × 3 m × 2 m each.
    let hot: Vec<Point3<f64>> = (0..200_000)
        .map(|i| {
            let (cx, cy) = (f64::from(i % 10) * 8.0, f64::from(i % 7) * 9.0);
            Point3::new(
                cx + rng.range(-1.5, 1.5),
                cy + rng.range(-1.5, 1.5),
                rng.range(0.0, 2.0),
            )
        })
        .collect();
    // Very close to a fire: 14 500 hot points in a 1.2 m × 1.2 m × 1.5 m flame.
    let close: Vec<Point3<f64>> = (0..14_500)
        .map(|_| {
            Point3::new(
                rng.range(-0.6, 0.6),
                rng.range(-0.6, 0.6),
                rng.range(0.0, 1.5),
            )
        })
        .collect();
    let params = DbscanParams::default();
    // One workspace, as the perception service keeps.
    let mut ws = DbscanWorkspace::new();
    let mut g = c.benchmark_group("dbscan");
    g.sample_size(20).measurement_time(Duration::from_secs(8));
    g.bench_function("200k hot points, eps 0.5, min_samples 2", |b| {
        b.iter(|| ws.run(black_box(&hot), params).expect("valid").len());
    });
    g.bench_function("14.5k hot points close to a fire", |b| {
        b.iter(|| ws.run(black_box(&close), params).expect("valid").len());
    });
    let params3 = DbscanParams::new(0.5, 5).expect("valid");
    g.bench_function("200k hot points, eps 0.5, min_samples 5", |b| {
        b.iter(|| ws.run(black_box(&hot), params3).expect("valid").len());
    });
    g.finish();
}

/// Issue 20: every shape at 200k points, at the paper's min_samples 2 and the larger 5 and 10.
fn bench_dbscan_shapes(c: &mut Criterion) {
    let shapes = workload::dbscan_shapes(&mut SplitMix64::new(20));
    let mut g = c.benchmark_group("dbscan shapes 200k");
    g.sample_size(15).measurement_time(Duration::from_secs(4));
    for (name, points) in &shapes {
        for min_samples in [2, 5, 10] {
            let params = DbscanParams::new(0.5, min_samples).expect("valid");
            let mut ws = DbscanWorkspace::new();
            g.bench_function(format!("{name}, eps 0.5, min_samples {min_samples}"), |b| {
                b.iter(|| ws.run(black_box(points), params).expect("valid").len());
            });
        }
    }
    g.finish();
}

fn bench_register(c: &mut Criterion) {
    let mut rng = SplitMix64::new(2026);
    let camera = CameraModel::pinhole(640, 512, 500.0, 500.0, 319.5, 255.5).expect("camera");
    let image = ThermalImage::from_kelvin(640, 512, vec![300.0; 640 * 512]).expect("image");
    let cloud: Vec<Point3<f64>> = (0..500_000)
        .map(|_| {
            Point3::new(
                rng.range(-4.0, 4.0),
                rng.range(-3.0, 3.0),
                rng.range(0.5, 10.0),
            )
        })
        .collect();
    let mut g = c.benchmark_group("registration");
    g.sample_size(30);
    // In one workspace, as the perception service registers frame after frame.
    let mut ws = RegistrationWorkspace::new();
    g.bench_function("500k depth points, 640x512 thermal", |b| {
        b.iter(|| {
            let r = ws
                .register(
                    black_box(&cloud),
                    &Isometry3::identity(),
                    &camera,
                    &image,
                    373.15,
                )
                .expect("valid");
            ws.recycle(black_box(r).temperature_k);
        });
    });
    // The general case at the same size: a distorted thermal camera, a real extrinsic, and
    // one point in ten without depth (as in a depth image), so every step does its work.
    let distorted = CameraModel::new(
        640,
        512,
        [500.0, 0.0, 319.5, 0.0, 500.0, 255.5, 0.0, 0.0, 1.0],
        PlumbBob {
            k1: -0.18,
            k2: 0.04,
            p1: 0.001,
            p2: -0.0007,
            k3: 0.0,
        },
    )
    .expect("camera");
    let thermal_from_depth = Isometry3::from_parts(
        Translation3::new(0.02, -0.01, 0.03),
        UnitQuaternion::from_euler_angles(0.01, -0.02, 0.005),
    );
    let with_holes: Vec<Point3<f64>> = cloud
        .iter()
        .enumerate()
        .map(|(i, p)| if i % 10 == 0 { Point3::origin() } else { *p })
        .collect();
    g.bench_function(
        "500k depth points, 640x512 thermal, distortion, extrinsic, 10% without depth",
        |b| {
            b.iter(|| {
                let r = ws
                    .register(
                        black_box(&with_holes),
                        &thermal_from_depth,
                        &distorted,
                        &image,
                        373.15,
                    )
                    .expect("valid");
                ws.recycle(black_box(r).temperature_k);
            });
        },
    );
    g.finish();
}

criterion_group!(
    benches,
    bench_field,
    bench_clearing,
    bench_incremental,
    bench_plan,
    bench_dbscan,
    bench_dbscan_shapes,
    bench_register
);
criterion_main!(benches);
