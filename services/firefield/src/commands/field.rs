//! `firefield field`: the fire-aware occupancy grid of Algorithm 1 (docs/method.md).

use std::path::{Path, PathBuf};

use anyhow::Result;
use firefield_core::detect::{DEFAULT_MIN_FIRE_POINTS, DEFAULT_MIN_FIRE_RADIUS_M, FireRule};
use firefield_core::field::{
    Field, FieldParams, HeightGrid, InsertStats, InsertWorkspace, LineOfSight,
};
use firefield_core::fire::{Caution, Fire};
use firefield_core::grid::GridSpec;
use firefield_core::ground::{DEFAULT_MAX_OBSTACLE_HEIGHT_M, GroundMode};
use nalgebra::{Point2, Point3};
use serde::{Deserialize, Serialize};

use super::cluster::DetectArgs;
use crate::args;
use crate::files;
use crate::output::{Outcome, Timing};

/// The name of the summary `field` writes beside its grids, read back by `render`.
pub const SUMMARY_FILE: &str = "field.json";

#[derive(Debug, clap::Args)]
pub struct Args {
    /// LiDAR points in the map frame (PLY, x y z). Repeatable: scans in order (which matters only
    /// to free-space clearing, --lidar-origin).
    #[arg(long, required = true)]
    lidar: Vec<PathBuf>,
    /// How the ground and the obstacles are found: `paper`, Algorithm 1 (each cell's highest
    /// return against one ground, the 20th percentile within 10 m of the robot); `local`, each
    /// cell's returns against the ground of its own 2 m block (the 20th percentile of the
    /// lowest returns within 10 m of it), returns above --max-obstacle-height-m ignored (a
    /// ceiling hides no wall), and free-space clearing with --lidar-origin (the services' mode).
    #[arg(long, value_enum, value_name = "MODE")]
    ground: Option<GroundArg>,
    /// With --ground local: returns higher than this above the local ground are not
    /// obstacles, m [default: 2].
    #[arg(long, value_name = "H", requires = "ground", value_parser = args::positive)]
    max_obstacle_height_m: Option<f64>,
    /// With --ground local: the sensor position X,Y,Z of a --lidar scan (map frame), one per
    /// --lidar in their order. Each scan's beams clear the cells they pass through before their
    /// return of what earlier scans saw there (a person who walked away, a door opened). Without
    /// it nothing is cleared: a cloud may have been gathered from many places.
    #[arg(long = "lidar-origin", value_name = "X,Y,Z", requires = "ground", value_parser = args::xyz, allow_hyphen_values = true)]
    lidar_origins: Vec<(f64, f64, f64)>,
    /// Robot position X,Y: the local ground is taken within 10 m of it.
    #[arg(long, value_name = "X,Y", value_parser = args::xy, allow_hyphen_values = true)]
    robot: Point2<f64>,
    /// A fire X,Y,RADIUS_M: a hemisphere of that radius (repeatable).
    #[arg(long = "fire", value_name = "X,Y,RADIUS_M", value_parser = args::xy_positive, allow_hyphen_values = true)]
    fires: Vec<(f64, f64, f64)>,
    /// A fire X,Y,POWER_W of known power (repeatable).
    #[arg(long = "fire-power", value_name = "X,Y,POWER_W", value_parser = args::xy_positive, allow_hyphen_values = true)]
    fire_powers: Vec<(f64, f64, f64)>,
    /// A temperature-annotated cloud (map frame): detect the fire in it and use it.
    #[arg(long)]
    hot_cloud: Option<PathBuf>,
    /// With --hot-cloud, use every cluster that passes the fire rule (--min-fire-points,
    /// --min-fire-radius-m; the services' rule) as a fire, not only the largest.
    #[arg(long, requires = "hot_cloud")]
    all_clusters: bool,
    /// With --all-clusters, a cluster of fewer points is not a fire (the services' default).
    #[arg(long, value_name = "N", requires = "all_clusters", default_value_t = DEFAULT_MIN_FIRE_POINTS, value_parser = args::at_least_one)]
    min_fire_points: usize,
    /// With --all-clusters, a cluster fitted with a smaller radius is not a fire, m (the
    /// services' default: no floor beyond the fit's 5 cm).
    #[arg(long, value_name = "R", requires = "all_clusters", default_value_t = DEFAULT_MIN_FIRE_RADIUS_M, value_parser = args::non_negative)]
    min_fire_radius_m: f64,
    #[command(flatten)]
    detect: DetectArgs,
    /// Caution φ: the danger threshold is 2500 W/m² / max(0.1, φ).
    #[arg(long, default_value_t = 1.0, value_parser = args::non_negative)]
    caution: f64,
    /// Anything taller than this above the local ground is an obstacle, m.
    #[arg(long, default_value_t = 0.5, value_parser = args::non_negative)]
    h_robot_m: f64,
    /// Obstacles are inflated by this radius, m (0 reproduces the paper).
    #[arg(long, default_value_t = 0.0, value_parser = args::non_negative)]
    robot_radius_m: f64,
    /// Side of the square map, m.
    #[arg(long, default_value_t = 20.0, value_parser = args::positive)]
    size_m: f64,
    /// Cell size, m.
    #[arg(long, default_value_t = 0.1, value_parser = args::positive)]
    resolution_m: f64,
    /// Map coordinates X,Y of the outer corner of cell (0, 0); by default the map is centred on
    /// (0, 0).
    #[arg(long, value_name = "X,Y", value_parser = args::xy, allow_hyphen_values = true)]
    origin: Option<Point2<f64>>,
    /// How radiation is occluded: the paper's per-cell Bresenham rays; `linear`, the same cells
    /// found by shadow casting in time linear in the map; `auto`, Bresenham below 1 000 000
    /// cells and linear from there (where the rays' cost grows with cells × width); or `none`.
    #[arg(long, value_enum, default_value_t = LosArg::Auto)]
    line_of_sight: LosArg,
    /// Directory for height.npy, obstacle.npy, heat_flux.npy, occupancy.npy and field.json.
    #[arg(long)]
    out: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum GroundArg {
    Paper,
    Local,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum LosArg {
    Auto,
    Bresenham,
    Linear,
    None,
}

/// From this many cells `--line-of-sight auto` casts shadows (`linear`) instead of walking
/// Bresenham rays: on the 2000 × 2000 map of docs/performance.md the rays took 309 ms and the
/// shadows 31–34 ms for the same cells.
const AUTO_LINEAR_MIN_CELLS: usize = 1_000_000;

/// The grid geometry, as written to field.json.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GridSummary {
    pub width: usize,
    pub height: usize,
    pub resolution_m: f64,
    pub origin_x_m: f64,
    pub origin_y_m: f64,
}

impl GridSummary {
    pub fn spec(&self) -> Result<GridSpec> {
        Ok(GridSpec::new(
            self.width,
            self.height,
            self.resolution_m,
            self.origin_x_m,
            self.origin_y_m,
        )?)
    }
}

/// A fire the field used, as written to field.json.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FireSummary {
    pub x_m: f64,
    pub y_m: f64,
    pub radius_m: f64,
    pub power_w: f64,
    pub safe_distance_m: f64,
    /// "radius" (--fire), "power" (--fire-power) or "detected" (--hot-cloud).
    pub source: String,
}

impl FireSummary {
    pub fn fire(&self) -> Fire {
        Fire {
            x_m: self.x_m,
            y_m: self.y_m,
            radius_m: self.radius_m,
            power_w: self.power_w,
            extent_m: None,
        }
    }
}

#[derive(Debug, Serialize)]
struct DetectionSummary {
    n_points: usize,
    n_hot: usize,
    n_clusters: usize,
    fire: Option<u32>,
    /// The ids of the clusters used as fires: `fire` alone, or with --all-clusters every
    /// cluster that passes `fire_rule`.
    fire_clusters: Vec<u32>,
    /// The rule of --all-clusters (absent without it).
    #[serde(skip_serializing_if = "Option::is_none")]
    fire_rule: Option<FireRule>,
}

/// The summary of `field`, printed and written to field.json.
#[derive(Debug, Serialize, Deserialize)]
pub struct Summary {
    pub grid: GridSummary,
    /// `(x, y)`, not a point: `[x, y]` in field.json.
    pub robot: (f64, f64),
    /// Local ground height, or null when nothing was observed within 10 m of the robot.
    pub ground_height_m: Option<f64>,
    /// "paper" or "local" (--ground); in local mode `ground_height_m` is the ground of the
    /// robot's block.
    #[serde(default = "paper")]
    pub ground_mode: String,
    /// With --ground local, the height above the local ground above which returns are not
    /// obstacles, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_obstacle_height_m: Option<f64>,
    pub caution: f64,
    pub q_danger_w_m2: f64,
    pub h_robot_m: f64,
    pub robot_radius_m: f64,
    pub line_of_sight: String,
    pub n_lidar_points: usize,
    pub n_lidar_outside: usize,
    pub n_lidar_invalid: usize,
    pub n_observed_cells: usize,
    pub n_obstacle_cells: usize,
    pub n_inflated_cells: usize,
    pub n_lethal_cells: usize,
    pub max_heat_flux_w_m2: f64,
    pub fires: Vec<FireSummary>,
    #[serde(skip_deserializing)]
    detection: Option<DetectionSummary>,
    #[serde(skip_deserializing)]
    out: PathBuf,
    /// Compute time, ms (file I/O excluded).
    #[serde(skip_deserializing)]
    timing_ms: Timing,
}

fn paper() -> String {
    GroundMode::Paper.name().to_owned()
}

/// What clap cannot say: --max-obstacle-height-m and --lidar-origin belong to `--ground
/// local` (a usage error, exit 2, like clap's own).
pub fn check_usage(a: &Args) -> std::result::Result<(), String> {
    if a.ground != Some(GroundArg::Local)
        && (a.max_obstacle_height_m.is_some() || !a.lidar_origins.is_empty())
    {
        return Err("--max-obstacle-height-m and --lidar-origin need --ground local".to_owned());
    }
    Ok(())
}

/// The ground mode of the command line.
fn ground_mode(a: &Args) -> Result<GroundMode> {
    if a.ground == Some(GroundArg::Local) {
        return Ok(GroundMode::local(
            a.max_obstacle_height_m
                .unwrap_or(DEFAULT_MAX_OBSTACLE_HEIGHT_M),
        )?);
    }
    if a.max_obstacle_height_m.is_some() || !a.lidar_origins.is_empty() {
        anyhow::bail!("--max-obstacle-height-m and --lidar-origin need --ground local");
    }
    Ok(GroundMode::Paper)
}

pub fn run(a: &Args) -> Result<Outcome> {
    let spec = GridSpec::square(a.size_m, a.resolution_m, a.origin)?;
    let ground = ground_mode(a)?;
    if !a.lidar_origins.is_empty() && a.lidar_origins.len() != a.lidar.len() {
        anyhow::bail!(
            "{} --lidar-origin for {} --lidar: give one per scan",
            a.lidar_origins.len(),
            a.lidar.len()
        );
    }
    let params = FieldParams::new(Caution::new(a.caution)?, a.h_robot_m, a.robot_radius_m)?
        .with_ground(ground)?;
    let q_danger = params.q_danger_w_m2();

    let mut fires = Vec::new();
    for &(x, y, r) in &a.fires {
        fires.push((Fire::from_radius(x, y, r)?, "radius"));
    }
    for &(x, y, p) in &a.fire_powers {
        fires.push((Fire::from_power(x, y, p)?, "power"));
    }
    let mut timing = Timing::default();
    let mut detection = None;
    if let Some(hot) = &a.hot_cloud {
        let (detected, summary) = detected_fires(a, hot, &mut timing)?;
        fires.extend(detected.into_iter().map(|f| (f, "detected")));
        detection = Some(summary);
    }

    let (heights, stats, n_lidar_points) = height_grid(a, spec, ground, &mut timing)?;
    let mode = match a.line_of_sight {
        LosArg::Auto if spec.len() >= AUTO_LINEAR_MIN_CELLS => LineOfSight::Linear,
        LosArg::Auto | LosArg::Bresenham => LineOfSight::Bresenham,
        LosArg::Linear => LineOfSight::Linear,
        LosArg::None => LineOfSight::None,
    };
    let models: Vec<Fire> = fires.iter().map(|(f, _)| *f).collect();
    let field = timing.time("field", || {
        Field::compute(&heights, a.robot, &models, params, mode)
    });

    write_grids(&a.out, &spec, &heights, &field)?;
    let summary = Summary {
        grid: GridSummary {
            width: spec.width(),
            height: spec.height(),
            resolution_m: spec.resolution_m(),
            origin_x_m: spec.origin_x_m(),
            origin_y_m: spec.origin_y_m(),
        },
        robot: (a.robot.x, a.robot.y),
        ground_height_m: field.ground_m,
        ground_mode: ground.name().to_owned(),
        max_obstacle_height_m: ground.max_obstacle_height_m(),
        caution: a.caution,
        q_danger_w_m2: q_danger,
        h_robot_m: a.h_robot_m,
        robot_radius_m: a.robot_radius_m,
        line_of_sight: format!("{mode:?}").to_lowercase(),
        n_lidar_points,
        n_lidar_outside: stats.n_outside,
        n_lidar_invalid: stats.n_invalid,
        n_observed_cells: heights.n_observed(),
        n_obstacle_cells: field.n_obstacle_cells(),
        n_inflated_cells: field.inflated.iter().filter(|&&b| b).count(),
        n_lethal_cells: field.n_lethal_cells(),
        max_heat_flux_w_m2: field
            .heat_flux_w_m2
            .iter()
            .copied()
            .fold(0.0f32, f32::max)
            .into(),
        fires: fires
            .iter()
            .map(|(f, source)| FireSummary {
                x_m: f.x_m,
                y_m: f.y_m,
                radius_m: f.radius_m,
                power_w: f.power_w,
                safe_distance_m: f.safe_distance_m(q_danger),
                source: (*source).to_owned(),
            })
            .collect(),
        detection,
        out: a.out.clone(),
        timing_ms: timing,
    };
    let json = serde_json::to_vec_pretty(&summary)?;
    files::write(&a.out.join(SUMMARY_FILE), &json)?;
    Outcome::new(&summary, a.json)
}

/// The height grid of the --lidar scans in order (timed as `height_grid`), with free-space
/// clearing from their --lidar-origin in local mode; what the insertions counted, and the
/// number of points read.
fn height_grid(
    a: &Args,
    spec: GridSpec,
    ground: GroundMode,
    timing: &mut Timing,
) -> Result<(HeightGrid, InsertStats, usize)> {
    let scans = a
        .lidar
        .iter()
        .map(|path| files::read_ply(path).map(|cloud| cloud.points))
        .collect::<Result<Vec<_>>>()?;
    let n_lidar_points = scans.iter().map(Vec::len).sum();
    let mut heights = match ground {
        GroundMode::Paper => HeightGrid::new(spec),
        GroundMode::Local { .. } => HeightGrid::with_returns(spec),
    };
    let stats = timing.time("height_grid", || {
        let mut stats = InsertStats::default();
        // One partition for every large scan.
        let mut workspace = InsertWorkspace::new();
        for (k, points) in scans.iter().enumerate() {
            stats += match (a.lidar_origins.get(k), ground.max_obstacle_height_m()) {
                (Some(&(x, y, z)), Some(max_obstacle_height_m)) => {
                    let origin = Point3::new(x, y, z);
                    heights
                        .insert_scan_from(origin, points, max_obstacle_height_m)
                        .0
                }
                _ => heights.insert_in(&mut workspace, points),
            };
        }
        stats
    });
    Ok((heights, stats, n_lidar_points))
}

/// The fires of `--hot-cloud`: the paper's pick (the largest cluster, whatever its size: the
/// conformance cases), or with --all-clusters every cluster that passes the services' rule.
fn detected_fires(
    a: &Args,
    hot: &Path,
    timing: &mut Timing,
) -> Result<(Vec<Fire>, DetectionSummary)> {
    let d = a.detect.detect(hot, timing)?;
    let rule = if a.all_clusters {
        Some(super::cluster::fire_rule(
            a.min_fire_points,
            a.min_fire_radius_m,
        )?)
    } else {
        None
    };
    let chosen: Vec<_> = match rule {
        Some(rule) => rule.fires(&d.clusters),
        None => d.clusters.iter().filter(|c| Some(c.id) == d.fire).collect(),
    };
    let summary = DetectionSummary {
        n_points: d.n_points,
        n_hot: d.n_hot,
        n_clusters: d.clusters.len(),
        fire: d.fire,
        fire_clusters: chosen.iter().map(|c| c.id).collect(),
        fire_rule: rule,
    };
    Ok((chosen.iter().map(|c| c.fire()).collect(), summary))
}

/// Writes `height.npy`, `obstacle.npy`, `heat_flux.npy` and `occupancy.npy` into `dir`.
pub fn write_grids(dir: &Path, spec: &GridSpec, heights: &HeightGrid, field: &Field) -> Result<()> {
    files::create_dir(dir)?;
    let shape = [spec.height(), spec.width()];
    files::write_npy(&dir.join("height.npy"), &shape, heights.heights_m())?;
    let obstacle: Vec<u8> = field.obstacle.iter().map(|&o| u8::from(o)).collect();
    files::write_npy(&dir.join("obstacle.npy"), &shape, &obstacle)?;
    files::write_npy(&dir.join("heat_flux.npy"), &shape, &field.heat_flux_w_m2)?;
    files::write_npy(&dir.join("occupancy.npy"), &shape, &field.occupancy)?;
    Ok(())
}
