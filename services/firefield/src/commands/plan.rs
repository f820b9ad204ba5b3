//! `firefield plan`: A* on the cost map of an occupancy grid (docs/method.md, "Cost map and A*").

use std::path::PathBuf;

use anyhow::{Result, bail};
use firefield_core::exposure::{self, NOMINAL_SPEED_M_S};
use firefield_core::grid::{Cell, GridSpec};
use firefield_core::plan::{CostMap, DEFAULT_BETA, PlanError};
use firefield_io::NpyData;
use nalgebra::Point2;
use serde::Serialize;

use crate::args;
use crate::files;
use crate::output::{Outcome, Timing};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Occupancy grid (rows go up in y): float in [0, 1], or uint8 as on the wire (round(O·254),
    /// 254 lethal, 255 unknown, taken as free).
    #[arg(long)]
    occupancy: PathBuf,
    /// Cell size, m.
    #[arg(long, value_parser = args::positive)]
    resolution_m: f64,
    /// Map coordinates X,Y of the outer corner of cell (0, 0).
    #[arg(long, value_name = "X,Y", value_parser = args::xy, allow_hyphen_values = true)]
    origin: Point2<f64>,
    /// Start X,Y in the map frame.
    #[arg(long, value_name = "X,Y", value_parser = args::xy, allow_hyphen_values = true)]
    start: Point2<f64>,
    /// Goal X,Y in the map frame.
    #[arg(long, value_name = "X,Y", value_parser = args::xy, allow_hyphen_values = true)]
    goal: Point2<f64>,
    /// Weight β of the occupancy in the cost C = 1 + β·O.
    #[arg(long, default_value_t = DEFAULT_BETA, value_parser = args::non_negative)]
    beta: f64,
    /// Heat-flux grid (W/m², same shape): report the path's peak flux and heat dose.
    #[arg(long)]
    heat_flux: Option<PathBuf>,
    /// Geometric obstacle grid (same shape; nonzero is an obstacle, as `firefield field` writes
    /// `obstacle.npy`). With `--heat-flux`, a start in a hazard gets an escape that enters no
    /// obstacle and leaves downhill; without both, such a start gets no plan.
    #[arg(long)]
    obstacle: Option<PathBuf>,
    /// Walking speed for the heat dose, m/s.
    #[arg(long, default_value_t = NOMINAL_SPEED_M_S, value_parser = args::positive)]
    speed_m_s: f64,
    /// Print the result as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct Summary {
    /// "ok", "start_in_hazard" (an escape plan), or the failure: "no_path", "goal_in_hazard",
    /// "start_outside_map", "goal_outside_map".
    status: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    message: Option<String>,
    /// Positions are `(x, y)` here, not points: `[x, y]` in the JSON.
    start: (f64, f64),
    goal: (f64, f64),
    start_cell: Option<Cell>,
    goal_cell: Option<Cell>,
    beta: f64,
    cells: Vec<Cell>,
    poses: Vec<(f64, f64)>,
    cost: Option<f64>,
    length_m: Option<f64>,
    max_occupancy: Option<f32>,
    expanded: usize,
    escape: bool,
    /// With an escape: the index in `cells` of the first cell out of the hazard.
    #[serde(skip_serializing_if = "Option::is_none")]
    escape_exit: Option<usize>,
    /// With an escape: the highest heat flux of the cells it enters until it is out, W/m².
    #[serde(skip_serializing_if = "Option::is_none")]
    escape_peak_w_m2: Option<f64>,
    /// With an escape: no way out was downhill, and this one moves to a hotter cell.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    escape_rises: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    max_heat_flux_w_m2: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    heat_dose_j_m2: Option<f64>,
    /// Compute time, ms (file I/O excluded).
    timing_ms: Timing,
}

/// The grid of the `.npy` at `path` as f64, which must be `rows × cols` as the occupancy is.
fn same_shape(
    path: &std::path::Path,
    what: &str,
    (rows, cols): (usize, usize),
) -> Result<Vec<f64>> {
    let (r, c, grid) = files::read_grid_npy(path)?;
    if (r, c) != (rows, cols) {
        bail!(
            "{}: {what} is {r} × {c}, occupancy is {rows} × {cols}",
            path.display()
        );
    }
    Ok(grid.to_f64())
}

pub fn run(a: &Args) -> Result<Outcome> {
    let (rows, cols, array) = files::read_grid_npy(&a.occupancy)?;
    let spec = GridSpec::new(cols, rows, a.resolution_m, a.origin.x, a.origin.y)?;
    let occupancy: Vec<f32> = match &array.data {
        NpyData::U8(v) => v
            .iter()
            .map(|&b| if b == 255 { 0.0 } else { f32::from(b) / 254.0 })
            .collect(),
        NpyData::F32(v) => v.clone(),
        _ => array.to_f64().into_iter().map(|v| v as f32).collect(),
    };
    let heat_flux = a
        .heat_flux
        .as_ref()
        .map(|path| same_shape(path, "heat flux", (rows, cols)))
        .transpose()?
        .map(|grid| grid.into_iter().map(|v| v as f32).collect::<Vec<f32>>());
    let obstacle = a
        .obstacle
        .as_ref()
        .map(|path| same_shape(path, "obstacles", (rows, cols)))
        .transpose()?
        .map(|grid| grid.into_iter().map(|v| v != 0.0).collect::<Vec<bool>>());
    let mut timing = Timing::default();
    let map = timing
        .time("cost_map", || CostMap::new(spec, occupancy, a.beta))
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.occupancy.display()))?;
    let map = match (obstacle, &heat_flux) {
        (Some(obstacle), Some(flux)) => map.with_hazard(obstacle, flux.clone()).map_err(|e| {
            anyhow::anyhow!(
                "{}: {e}",
                a.obstacle.as_deref().unwrap_or(&a.occupancy).display()
            )
        })?,
        _ => map,
    };
    let mut summary = Summary {
        status: "ok",
        message: None,
        start: (a.start.x, a.start.y),
        goal: (a.goal.x, a.goal.y),
        start_cell: spec.cell_of(a.start.x, a.start.y),
        goal_cell: spec.cell_of(a.goal.x, a.goal.y),
        beta: a.beta,
        cells: Vec::new(),
        poses: Vec::new(),
        cost: None,
        length_m: None,
        max_occupancy: None,
        expanded: 0,
        escape: false,
        escape_exit: None,
        escape_peak_w_m2: None,
        escape_rises: false,
        max_heat_flux_w_m2: None,
        heat_dose_j_m2: None,
        timing_ms: Timing::default(),
    };
    let planned = timing.time("astar", || map.plan(a.start, a.goal));
    match planned {
        Ok(plan) => {
            summary.status = if plan.escape { "start_in_hazard" } else { "ok" };
            let poses = plan.poses(&spec);
            summary.poses = poses.iter().map(|p| (p.x, p.y)).collect();
            summary.cost = Some(plan.cost);
            summary.length_m = Some(plan.length_m);
            summary.max_occupancy = Some(plan.max_occupancy(&spec, map.occupancy()));
            summary.expanded = plan.expanded;
            summary.escape = plan.escape;
            summary.escape_exit = plan.escape_exit;
            summary.escape_peak_w_m2 = plan.escape_peak_w_m2;
            summary.escape_rises = plan.escape_rises;
            if let Some(flux) = &heat_flux {
                let e = timing.time("exposure", || {
                    exposure::along_poses(&spec, flux, &poses, a.speed_m_s)
                });
                summary.max_heat_flux_w_m2 = Some(e.max_heat_flux_w_m2);
                summary.heat_dose_j_m2 = Some(e.heat_dose_j_m2);
            }
            summary.cells = plan.cells;
            summary.timing_ms = timing;
            Outcome::new(&summary, a.json)
        }
        Err(e @ PlanError::NotFinite { .. }) => Err(e.into()),
        Err(e) => {
            summary.status = e.status();
            summary.timing_ms = timing;
            let mut message = e.to_string();
            if matches!(e, PlanError::EscapeUnknown { .. }) {
                message.push_str(
                    " (give --heat-flux and --obstacle, as `firefield field` writes them)",
                );
            }
            summary.message = Some(message.clone());
            Ok(Outcome::new(&summary, a.json)?.failed(message))
        }
    }
}
