//! `firefield bench`: the standard workloads of the performance targets on generated data,
//! measured on this machine and printed beside their targets.

use std::time::Instant;

use anyhow::Result;
use firefield_core::camera::CameraModel;
use firefield_core::dbscan::{DbscanParams, DbscanWorkspace};
use firefield_core::field::{
    Field, FieldParams, FieldWorkspace, HeightGrid, InsertWorkspace, LineOfSight,
};
use firefield_core::fire::Fire;
use firefield_core::grid::GridSpec;
use firefield_core::incremental::IncrementalField;
use firefield_core::plan::{CostMap, DEFAULT_BETA, SearchWorkspace};
use firefield_core::registration::{RegistrationWorkspace, ThermalImage};
use firefield_core::rng::SplitMix64;
use firefield_core::workload::{self, three_fires, walled_ground};
use firefield_services::latency::{self, EndToEndOptions};
use nalgebra::{Isometry3, Point2, Point3};
use serde::Serialize;

use crate::output::Outcome;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Repetitions of each workload (the median is reported).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=100))]
    runs: u32,
    /// Worker threads for the stages that use them (registration and the field's rows): the
    /// targets are stated for one core.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=256))]
    threads: u32,
    /// Print the results as JSON.
    #[arg(long)]
    json: bool,
    /// Leave out the end-to-end run (perception, field and planner on in-process Zenoh).
    #[arg(long)]
    no_end_to_end: bool,
    /// Also load one edge with fleets of these sizes (comma-separated, e.g. 1,2,4,8): each robot
    /// at 10 frames and 2 LiDAR scans a second on the paper's 200 × 200 map; reported in `fleet`.
    #[arg(long, value_name = "N,...", value_delimiter = ',', value_parser = clap::value_parser!(u32).range(1..=64))]
    fleet: Vec<u32>,
}

/// One fleet size on one edge ([`firefield_services::fleet_load`]).
#[derive(Debug, Serialize)]
struct FleetRow {
    robots: usize,
    /// Frames sent to each robot (10 a second).
    frames: usize,
    /// Frames that gave a path, all robots.
    paths: usize,
    /// Frames that should have changed a plan and gave none.
    missing_paths: usize,
    path_p50_ms: Option<f64>,
    path_p99_ms: Option<f64>,
    /// The process (edge, router, the frames' puts), percent of one core.
    cpu_percent: f64,
    cpu_percent_per_robot: f64,
}

#[derive(Debug, Serialize)]
struct Row {
    stage: &'static str,
    workload: &'static str,
    median_ms: f64,
    target_ms: f64,
    meets_target: bool,
}

/// The end-to-end run's frames and their new paths.
#[derive(Debug, Serialize)]
struct EndToEndPaths {
    frames: usize,
    /// Frames that gave a new path.
    paths: usize,
    /// Frames that should have changed the plan (a fire lit or gone out) and gave no path (see
    /// `EndToEnd::missing_paths`: on a loaded machine a message dropped or inputs folded into
    /// one update); the figures are of the others.
    missing_paths: usize,
}

#[derive(Debug, Serialize)]
struct Summary {
    runs: u32,
    /// Worker threads (`--threads`; 1 by default, as the targets are stated).
    threads: u32,
    results: Vec<Row>,
    #[serde(skip_serializing_if = "Option::is_none")]
    end_to_end: Option<EndToEndPaths>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    fleet: Vec<FleetRow>,
}

/// Median wall time of `runs` calls, ms.
fn median_ms<T>(runs: u32, mut f: impl FnMut() -> T) -> f64 {
    median_ms_from(runs, || (), |()| f())
}

/// Untimed calls before the timed ones: at least [`WARM_UP_CALLS`], and more until
/// [`WARM_UP_SECONDS`] have passed (capped at [`WARM_UP_MAX_CALLS`]). The first calls of a
/// workload in a fresh process pay for what its steady state does not: the allocator's first
/// mappings of multi-megabyte buffers (a thousand page faults each), caches and branch
/// predictors still cold. Criterion warms up the same way; the targets are steady-state figures.
const WARM_UP_CALLS: u32 = 2;
const WARM_UP_SECONDS: f64 = 0.3;
const WARM_UP_MAX_CALLS: u32 = 100;

/// Median wall time of `runs` calls of `f` on a fresh `setup()` each (not timed), ms, after the
/// warm-up calls.
fn median_ms_from<S, T>(runs: u32, mut setup: impl FnMut() -> S, mut f: impl FnMut(S) -> T) -> f64 {
    let warm_up = Instant::now();
    for call in 0..WARM_UP_MAX_CALLS {
        if call >= WARM_UP_CALLS && warm_up.elapsed().as_secs_f64() >= WARM_UP_SECONDS {
            break;
        }
        let input = setup();
        drop(std::hint::black_box(f(input)));
    }
    let mut times: Vec<f64> = (0..runs.max(1))
        .map(|_| {
            let input = setup();
            let start = Instant::now();
            let out = std::hint::black_box(f(input));
            let ms = start.elapsed().as_secs_f64() * 1e3;
            drop(out);
            ms
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times.get(times.len() / 2).copied().unwrap_or(f64::NAN)
}

fn row(stage: &'static str, workload: &'static str, median_ms: f64, target_ms: f64) -> Row {
    Row {
        stage,
        workload,
        median_ms,
        target_ms,
        meets_target: median_ms <= target_ms,
    }
}

pub fn run(a: &Args) -> Result<Outcome> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads as usize)
        .build()?;
    let mut results = pool.install(|| workloads(a.runs))?;
    let mut end_to_end_paths = None;
    if !a.no_end_to_end {
        let (rows, counts) = end_to_end(a.runs)?;
        results.extend(rows);
        end_to_end_paths = Some(counts);
    }
    let fleet = a
        .fleet
        .iter()
        .map(|&n| fleet_load(n as usize))
        .collect::<Result<Vec<_>>>()?;
    Outcome::new(
        &Summary {
            runs: a.runs,
            threads: a.threads,
            results,
            end_to_end: end_to_end_paths,
            fleet,
        },
        a.json,
    )
}

/// Registration: 500 k depth points into a 640 × 512 thermal image.
fn registration(runs: u32, rng: &mut SplitMix64) -> Result<Row> {
    let camera = CameraModel::pinhole(640, 512, 500.0, 500.0, 319.5, 255.5)?;
    let image = ThermalImage::from_kelvin(640, 512, vec![300.0; 640 * 512])?;
    let cloud: Vec<Point3<f64>> = (0..500_000)
        .map(|_| {
            Point3::new(
                rng.range(-4.0, 4.0),
                rng.range(-3.0, 3.0),
                rng.range(0.5, 10.0),
            )
        })
        .collect();
    // In one workspace, as the perception service registers frame after frame.
    let mut workspace = RegistrationWorkspace::new();
    let ms = median_ms(runs, || {
        let registered =
            workspace.register(&cloud, &Isometry3::identity(), &camera, &image, 373.15);
        registered.map(|r| {
            let n_hot = r.stats.n_hot;
            workspace.recycle(r.temperature_k);
            n_hot
        })
    });
    Ok(row(
        "registration",
        "500k depth points into a 640×512 thermal image",
        ms,
        3.0,
    ))
}

/// Each workload of the targets, measured.
fn workloads(runs: u32) -> Result<Vec<Row>> {
    let mut rng = SplitMix64::new(2026);
    let mut results = Vec::new();

    results.push(registration(runs, &mut rng)?);

    // Clustering: 200 k hot points in flames of a large fire scene, eps 0.5, min_samples 2.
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
    let params = DbscanParams::default();
    // In one workspace, as the perception service clusters frame after frame.
    let mut workspace = DbscanWorkspace::new();
    let ms = median_ms(runs, || workspace.run(&hot, params).map(<[i32]>::len));
    results.push(row(
        "clustering",
        "DBSCAN on 200k hot points, eps 0.5, min_samples 2",
        ms,
        20.0,
    ));
    results.extend(cluster_shapes(runs, &mut rng)?);

    // Field: 2000 × 2000 cells, 3 fires, walls, line of sight; the full update as a service
    // repeats it (the field service's, when the local ground moves): into the buffers of the
    // last update, so that it measures the computation and not the first touch of 56 MB of
    // fresh pages (a fresh `Field::compute` costs about twice as much).
    let big = GridSpec::square(200.0, 0.1, None)?;
    let grid = walled_ground(big, 200.0, &mut rng);
    let fires = three_fires()?;
    let field_params = FieldParams::default();
    // The robot (for the local ground) at the origin.
    let robot = Point2::origin();
    let mut steady = Field::compute(&grid, robot, &fires, field_params, LineOfSight::Linear);
    let mut workspace = FieldWorkspace::default();
    let ms = median_ms(runs, || {
        steady.compute_into(
            &mut workspace,
            &grid,
            robot,
            &fires,
            field_params,
            LineOfSight::Linear,
        );
    });
    drop((steady, workspace));
    results.push(row(
        "field",
        "2000×2000 cells, 3 fires, walls, line of sight (full update, buffers reused)",
        ms,
        30.0,
    ));

    results.extend(from_a_cloud(runs, big, &fires, field_params, &mut rng));

    // Planning on that field, corner to corner, and on the paper's 200 × 200.
    let field = Field::compute(&grid, robot, &fires, field_params, LineOfSight::Linear);
    let map = CostMap::new(big, field.occupancy, DEFAULT_BETA)?;
    // In one workspace, as the planner node plans.
    let mut search = SearchWorkspace::new();
    let ms = median_ms(runs, || {
        map.plan_in(
            &mut search,
            Point2::new(-99.95, -99.95),
            Point2::new(99.95, 99.95),
        )
    });
    results.push(row(
        "planning",
        "A* on 2000×2000, opposite corners, heat field",
        ms,
        100.0,
    ));
    let small = GridSpec::square(20.0, 0.1, None)?;
    let small_grid = walled_ground(small, 20.0, &mut rng);
    let small_fires = [Fire::from_power(0.0, 0.0, 78_500.0)?];
    let small_field = Field::compute(
        &small_grid,
        robot,
        &small_fires,
        field_params,
        LineOfSight::Linear,
    );
    let small_map = CostMap::new(small, small_field.occupancy, DEFAULT_BETA)?;
    let ms = median_ms(runs, || {
        small_map.plan_in(
            &mut search,
            Point2::new(-9.95, -9.95),
            Point2::new(9.95, 9.95),
        )
    });
    results.push(row("planning", "A* on the paper's 200×200", ms, 2.0));

    results.extend(incremental(runs, grid, &fires, field_params, &mut rng)?);
    Ok(results)
}

/// DBSCAN on the shapes a real fire gives, 200k points each in a random order, eps 0.5
/// ([`workload::dbscan_shapes`]): dense blobs seen at close range (at min_samples 2 and 10), long
/// thin lines of hot pipe, one cluster holding every point, and sparse scatter.
fn cluster_shapes(runs: u32, rng: &mut SplitMix64) -> Result<Vec<Row>> {
    let [blobs, lines, giant, sparse] = workload::dbscan_shapes(rng).map(|(_, points)| points);
    let paper = DbscanParams::default();
    let dense = DbscanParams::new(0.5, 10)?;
    let shapes: [(&'static str, &[Point3<f64>], DbscanParams); 5] = [
        (
            "DBSCAN, dense fire blobs (60 × 3000, σ 0.6 m, 10 % noise), min_samples 2",
            &blobs,
            paper,
        ),
        ("DBSCAN, dense fire blobs, min_samples 10", &blobs, dense),
        (
            "DBSCAN, 50 thin lines of 4000 points 5 cm apart",
            &lines,
            paper,
        ),
        ("DBSCAN, 200k points in one cluster", &giant, paper),
        ("DBSCAN, 200k points of sparse scatter", &sparse, paper),
    ];
    Ok(shapes
        .into_iter()
        .map(|(name, points, params)| {
            let mut workspace = DbscanWorkspace::new();
            let ms = median_ms(runs, || workspace.run(points, params).map(<[i32]>::len));
            row("clustering", name, ms, 20.0)
        })
        .collect())
}

/// The height grid of a whole LiDAR cloud (2.16 M points in random order, floor and 40 walls)
/// on the 2000 × 2000 map, and the full update from it: height grid and field with 3 fires.
fn from_a_cloud(
    runs: u32,
    spec: GridSpec,
    fires: &[Fire],
    params: FieldParams,
    rng: &mut SplitMix64,
) -> Vec<Row> {
    let cloud = workload::lidar_cloud(200.0, 2_160_000, 40, rng);
    // A fresh grid a call, the partition in one workspace kept between calls (the steady state;
    // docs/performance.md says what a fresh process pays more).
    let mut inserts = InsertWorkspace::new();
    let ms = median_ms_from(
        runs,
        || HeightGrid::new(spec),
        |mut grid| {
            let stats = grid.insert_in(&mut inserts, &cloud);
            (grid, stats)
        },
    );
    let mut rows = vec![row(
        "height grid",
        "a whole LiDAR cloud: 2.16M points (floor, 40 walls) into 2000×2000",
        ms,
        25.0,
    )];
    let mut grid = HeightGrid::new(spec);
    grid.insert(&cloud);
    let mut field = Field::compute(&grid, Point2::origin(), fires, params, LineOfSight::Linear);
    let mut workspace = FieldWorkspace::default();
    let ms = median_ms_from(
        runs,
        || HeightGrid::new(spec),
        |mut grid| {
            grid.insert_in(&mut inserts, &cloud);
            field.compute_into(
                &mut workspace,
                &grid,
                Point2::origin(),
                fires,
                params,
                LineOfSight::Linear,
            );
            grid
        },
    );
    rows.push(row(
        "field",
        "2.16M-point cloud → height grid + field, 3 fires, 40 walls (full update)",
        ms,
        60.0,
    ));
    rows
}

/// The incremental field at 2000 × 2000 (the state is copied outside the timing): one LiDAR
/// scan of a 3 m wall 30 m from the robot, and one fire moved. "Proportional to what changed":
/// their targets are the full update's.
fn incremental(
    runs: u32,
    grid: firefield_core::field::HeightGrid,
    fires: &[Fire],
    field_params: FieldParams,
    rng: &mut SplitMix64,
) -> Result<Vec<Row>> {
    let mut results = Vec::new();
    let state = IncrementalField::new(
        grid,
        Point2::origin(),
        fires,
        field_params,
        LineOfSight::Linear,
    );
    let scan: Vec<Point3<f64>> = (0..600)
        .map(|_| {
            Point3::new(
                rng.range(30.0, 33.0),
                rng.range(-20.0, -19.9),
                rng.range(0.6, 1.5),
            )
        })
        .collect();
    let ms = median_ms_from(
        runs,
        || state.clone(),
        |mut s| {
            s.insert_scan(&scan);
            s
        },
    );
    results.push(row(
        "field, incremental",
        "2000×2000: one LiDAR scan (a 3 m wall, 30 m away)",
        ms,
        30.0,
    ));
    let moved = Fire::from_power(12.0, 6.0, 78_500.0)?;
    let ms = median_ms_from(
        runs,
        || state.clone(),
        |mut s| {
            s.move_fire(0, moved);
            s
        },
    );
    results.push(row(
        "field, incremental",
        "2000×2000: one fire moved",
        ms,
        30.0,
    ));
    Ok(results)
}

/// The pipeline end to end, 200 × 200, on in-process Zenoh (see
/// [`firefield_services::latency`]): `runs` cycles of a fire lit and going out, two new paths
/// each (at least 5 cycles). Its services run on a tokio runtime of two workers and use the
/// global rayon pool, not `--threads`.
fn end_to_end(runs: u32) -> Result<(Vec<Row>, EndToEndPaths)> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let options = EndToEndOptions {
        cycles: runs.max(5),
        ..EndToEndOptions::default()
    };
    let measured = runtime.block_on(latency::end_to_end(options))?;
    let frames = measured.frames.len();
    let paths = measured.paths();
    // A fire lit or gone out must change the plan, two frames in three. A frame may lose its
    // path to a dropped message (counted in `missing_paths`); far fewer paths than that means
    // the run measured something else.
    let expected = frames * 2 / 3;
    if paths * 10 < expected * 9 {
        anyhow::bail!(
            "the end-to-end run gave {paths} new paths for {frames} frames (expected {expected})"
        );
    }
    let counts = EndToEndPaths {
        frames,
        paths,
        missing_paths: measured.missing_paths(),
    };
    let p50 = |stage: fn(&latency::FrameLatency) -> Option<f64>| {
        measured.median_ms(stage).unwrap_or(f64::NAN)
    };
    let rows = vec![
        row(
            "end to end",
            "200×200: sensor frame in → hot clusters out (perception)",
            p50(|f| f.hot_clusters_ms),
            10.0,
        ),
        row(
            "end to end",
            "200×200: sensor frame in → occupancy grid out (field)",
            p50(|f| f.occupancy_ms),
            10.0,
        ),
        row(
            "end to end",
            "200×200: sensor frame in → new path out (planner), p50",
            p50(|f| f.path_ms),
            10.0,
        ),
    ];
    Ok((rows, counts))
}

/// `robots` robots on one edge for 9 s of frames (see [`firefield_services::fleet_load`]), on a
/// tokio runtime of two workers.
fn fleet_load(robots: usize) -> Result<FleetRow> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let options = firefield_services::fleet_load::FleetLoadOptions {
        robots,
        ..Default::default()
    };
    let load = runtime.block_on(firefield_services::fleet_load::fleet_load(options))?;
    Ok(FleetRow {
        robots: load.robots,
        frames: load.frames,
        paths: load.path_ms.len(),
        missing_paths: load.missing_paths,
        path_p50_ms: load.path_quantile_ms(0.5),
        path_p99_ms: load.path_quantile_ms(0.99),
        cpu_percent: load.cpu_percent(),
        cpu_percent_per_robot: load.cpu_percent_per_robot(),
    })
}
