//! `firefield example`: every offline stage on a built-in scene — the paper's wall experiment
//! (a lit propane device at the origin, a 1.5 m wall from (-2, 1) to (2, 1), the robot walking
//! from (-5, 1.6) to (5, 1.6)) — writing each stage's files as the other commands would.

use std::path::PathBuf;

use anyhow::Result;
use firefield_core::dbscan::DbscanParams;
use firefield_core::detect::{DEFAULT_HOT_K, detect};
use firefield_core::exposure::{self, NOMINAL_SPEED_M_S};
use firefield_core::field::{Field, FieldParams, HeightGrid, LineOfSight};
use firefield_core::fire::Caution;
use firefield_core::grid::GridSpec;
use firefield_core::plan::{CostMap, DEFAULT_BETA};
use firefield_core::rng::SplitMix64;
use firefield_io::{PlyCloud, PlyFormat, Precision};
use firefield_render::{MapLayers, default_px_per_cell, encode_png, render_map};
use nalgebra::{Point2, Point3};
use serde::Serialize;

use crate::args;
use crate::files;
use crate::output::Outcome;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Directory for the scene's clouds, the grids, the plan and map.png.
    #[arg(long, default_value = "firefield-example")]
    out: PathBuf,
    /// Caution φ (the paper's wall experiment uses a large margin).
    #[arg(long, default_value_t = 3.0, value_parser = args::non_negative)]
    caution: f64,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

const START_M: Point2<f64> = Point2::new(-5.0, 1.6);
const GOAL_M: Point2<f64> = Point2::new(5.0, 1.6);

/// LiDAR of the scene: noisy ground over the whole map and the wall.
fn lidar(rng: &mut SplitMix64) -> Vec<Point3<f64>> {
    let mut points = Vec::new();
    for _ in 0..80_000 {
        points.push(Point3::new(
            rng.range(-10.0, 10.0),
            rng.range(-10.0, 10.0),
            rng.range(-0.03, 0.03),
        ));
    }
    for _ in 0..6_000 {
        points.push(Point3::new(
            rng.range(-2.0, 2.0),
            rng.range(0.98, 1.08),
            rng.range(0.0, 1.5),
        ));
    }
    points
}

/// What the fused thermal camera sees: the flames over the device, cold ground and wall, and a
/// few hot stereo outliers.
fn hot_cloud(rng: &mut SplitMix64) -> (Vec<Point3<f64>>, Vec<f64>) {
    let mut points = Vec::new();
    let mut temperature = Vec::new();
    for _ in 0..500 {
        // Flames over a 0.5 m × 0.4 m burner, 0.45 m tall (a fire of about the paper's 78.5 kW),
        // the camera saturating at 192.5 °C.
        points.push(Point3::new(
            rng.range(-0.25, 0.25),
            rng.range(-0.2, 0.2),
            rng.range(0.0, 0.45),
        ));
        temperature.push(rng.range(380.0, 465.65));
    }
    for _ in 0..8_000 {
        points.push(Point3::new(
            rng.range(-6.0, 6.0),
            rng.range(-4.0, 4.0),
            rng.range(0.0, 0.05),
        ));
        temperature.push(rng.range(285.0, 320.0));
    }
    for _ in 0..12 {
        points.push(Point3::new(
            rng.range(-8.0, 8.0),
            rng.range(-8.0, 8.0),
            rng.range(0.0, 2.0),
        ));
        temperature.push(rng.range(380.0, 420.0));
    }
    (points, temperature)
}

fn as_f32(points: Vec<Point3<f64>>) -> Vec<Point3<f64>> {
    points
        .into_iter()
        .map(|p| p.map(|v| f64::from(v as f32)))
        .collect()
}

#[derive(Debug, Serialize)]
struct Summary {
    out: PathBuf,
    n_hot: usize,
    n_clusters: usize,
    fire: Option<FireOut>,
    ground_height_m: Option<f64>,
    n_obstacle_cells: usize,
    n_lethal_cells: usize,
    q_danger_w_m2: f64,
    start: (f64, f64),
    goal: (f64, f64),
    path_length_m: f64,
    path_cost: f64,
    max_heat_flux_w_m2: f64,
    heat_dose_j_m2: f64,
    min_fire_distance_m: Option<f64>,
    map_png: PathBuf,
}

#[derive(Debug, Serialize)]
struct FireOut {
    x_m: f64,
    y_m: f64,
    radius_m: f64,
    power_w: f64,
    safe_distance_m: f64,
}

pub fn run(a: &Args) -> Result<Outcome> {
    files::create_dir(&a.out)?;
    let mut rng = SplitMix64::new(2026);
    // Rounded to f32 as the files hold them, so that the other commands re-run on the files
    // reproduce every number.
    let lidar = as_f32(lidar(&mut rng));
    let (hot_points, hot_t) = hot_cloud(&mut rng);
    let hot_points = as_f32(hot_points);
    let hot_t: Vec<f64> = hot_t.into_iter().map(|t| f64::from(t as f32)).collect();
    firefield_io::write_ply(
        &a.out.join("lidar.ply"),
        &PlyCloud::new(lidar.clone(), Precision::F32),
        PlyFormat::BinaryLittleEndian,
    )?;
    firefield_io::write_ply(
        &a.out.join("hot.ply"),
        &PlyCloud::with_temperature(hot_points.clone(), hot_t.clone(), Precision::F32)?,
        PlyFormat::BinaryLittleEndian,
    )?;

    let detection = detect(&hot_points, &hot_t, DEFAULT_HOT_K, DbscanParams::default())?;
    let fires: Vec<_> = detection.fire().into_iter().collect();
    let spec = GridSpec::square(20.0, 0.1, None)?;
    let mut heights = HeightGrid::new(spec);
    heights.insert(&lidar);
    let params = FieldParams::new(Caution::new(a.caution)?, 0.5, 0.0)?;
    let field = Field::compute(&heights, START_M, &fires, params, LineOfSight::Bresenham);
    super::field::write_grids(&a.out, &spec, &heights, &field)?;

    let map = CostMap::new(spec, field.occupancy.clone(), DEFAULT_BETA)?;
    let plan = map.plan(START_M, GOAL_M)?;
    let poses = plan.poses(&spec);
    let exposure = exposure::along_poses(&spec, &field.heat_flux_w_m2, &poses, NOMINAL_SPEED_M_S);
    // The JSON's positions are `[x, y]` arrays.
    let (start_xy, goal_xy) = ((START_M.x, START_M.y), (GOAL_M.x, GOAL_M.y));
    let poses_xy: Vec<(f64, f64)> = poses.iter().map(|p| (p.x, p.y)).collect();
    files::write(
        &a.out.join("plan.json"),
        &serde_json::to_vec_pretty(&serde_json::json!({
            "status": "ok", "start": start_xy, "goal": goal_xy,
            "cells": plan.cells, "poses": poses_xy,
            "cost": plan.cost, "length_m": plan.length_m,
            "max_heat_flux_w_m2": exposure.max_heat_flux_w_m2, "heat_dose_j_m2": exposure.heat_dose_j_m2,
        }))?,
    )?;

    let q_danger = params.q_danger_w_m2();
    let layers = MapLayers {
        spec,
        occupancy: &field.occupancy,
        heat_flux_w_m2: Some(&field.heat_flux_w_m2),
        obstacle: Some(&field.obstacle),
        fires: &fires,
        q_danger_w_m2: q_danger,
        path: &poses,
        start: Some(START_M),
        goal: Some(GOAL_M),
        robot: None,
        title: Some("firefield example: the wall experiment"),
    };
    let map_png = a.out.join("map.png");
    files::write(
        &map_png,
        &encode_png(&render_map(&layers, default_px_per_cell(&spec))?)?,
    )?;

    let min_fire_distance_m = fires.first().map(|f| {
        poses
            .iter()
            .map(|p| (p.x - f.x_m).hypot(p.y - f.y_m))
            .fold(f64::INFINITY, f64::min)
    });
    let summary = Summary {
        out: a.out.clone(),
        n_hot: detection.n_hot,
        n_clusters: detection.clusters.len(),
        fire: fires.first().map(|f| FireOut {
            x_m: f.x_m,
            y_m: f.y_m,
            radius_m: f.radius_m,
            power_w: f.power_w,
            safe_distance_m: f.safe_distance_m(q_danger),
        }),
        ground_height_m: field.ground_m,
        n_obstacle_cells: field.n_obstacle_cells(),
        n_lethal_cells: field.n_lethal_cells(),
        q_danger_w_m2: q_danger,
        start: start_xy,
        goal: goal_xy,
        path_length_m: plan.length_m,
        path_cost: plan.cost,
        max_heat_flux_w_m2: exposure.max_heat_flux_w_m2,
        heat_dose_j_m2: exposure.heat_dose_j_m2,
        min_fire_distance_m,
        map_png,
    };
    Outcome::new(&summary, a.json)
}
