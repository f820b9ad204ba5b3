//! `firefield render`: the outputs of `field` (and optionally a plan) as a PNG.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use firefield_render::{MapLayers, default_px_per_cell, encode_png, render_map};
use nalgebra::Point2;
use serde::Deserialize;

use super::field::{SUMMARY_FILE, Summary};
use crate::args;
use crate::files;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output directory of `firefield field` (its grids and field.json).
    #[arg(long)]
    field: PathBuf,
    /// A plan: the JSON that `firefield plan --json` printed.
    #[arg(long)]
    plan: Option<PathBuf>,
    /// Start X,Y to mark (default: the plan's start, else the field's robot).
    #[arg(long, value_name = "X,Y", value_parser = args::xy, allow_hyphen_values = true)]
    start: Option<Point2<f64>>,
    /// Goal X,Y to mark (default: the plan's goal).
    #[arg(long, value_name = "X,Y", value_parser = args::xy, allow_hyphen_values = true)]
    goal: Option<Point2<f64>>,
    /// Pixels per grid cell (default: about 800 pixels across).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64))]
    px_per_cell: Option<u32>,
    /// A title for the picture.
    #[arg(long)]
    title: Option<String>,
    /// The PNG to write.
    #[arg(long)]
    out: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

/// The plan's positions as its JSON has them, `[x, y]` arrays.
#[derive(Debug, Deserialize)]
struct PlanFile {
    #[serde(default)]
    poses: Vec<(f64, f64)>,
    start: Option<(f64, f64)>,
    goal: Option<(f64, f64)>,
}

#[derive(Debug, serde::Serialize)]
struct RenderSummary {
    out: PathBuf,
    width_px: u32,
    height_px: u32,
    px_per_cell: u32,
    n_path_poses: usize,
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    let bytes = files::read(path)?;
    serde_json::from_slice(&bytes)
        .with_context(|| format!("{}: not the expected JSON", path.display()))
}

fn read_f32_grid(path: &Path, rows: usize, cols: usize) -> Result<Vec<f32>> {
    let (r, c, array) = files::read_grid_npy(path)?;
    if (r, c) != (rows, cols) {
        bail!(
            "{}: grid is {r} × {c}, field.json says {rows} × {cols}",
            path.display()
        );
    }
    Ok(array.to_f64().into_iter().map(|v| v as f32).collect())
}

pub fn run(a: &Args) -> Result<crate::output::Outcome> {
    let summary: Summary = read_json(&a.field.join(SUMMARY_FILE))?;
    let spec = summary.grid.spec()?;
    let (rows, cols) = (spec.height(), spec.width());
    let occupancy = read_f32_grid(&a.field.join("occupancy.npy"), rows, cols)?;
    let heat_flux = read_f32_grid(&a.field.join("heat_flux.npy"), rows, cols)?;
    let obstacle: Vec<bool> = read_f32_grid(&a.field.join("obstacle.npy"), rows, cols)?
        .into_iter()
        .map(|v| v > 0.0)
        .collect();
    let plan: Option<PlanFile> = a.plan.as_deref().map(read_json).transpose()?;
    let fires: Vec<_> = summary
        .fires
        .iter()
        .map(super::field::FireSummary::fire)
        .collect();
    let point = |(x, y): (f64, f64)| Point2::new(x, y);
    let path: Vec<Point2<f64>> = plan
        .as_ref()
        .map_or_else(Vec::new, |p| p.poses.iter().copied().map(point).collect());
    let start = a
        .start
        .or_else(|| plan.as_ref().and_then(|p| p.start).map(point))
        .or(Some(point(summary.robot)));
    let goal = a
        .goal
        .or_else(|| plan.as_ref().and_then(|p| p.goal).map(point));
    let px = a.px_per_cell.unwrap_or_else(|| default_px_per_cell(&spec));
    let layers = MapLayers {
        spec,
        occupancy: &occupancy,
        heat_flux_w_m2: Some(&heat_flux),
        obstacle: Some(&obstacle),
        fires: &fires,
        q_danger_w_m2: summary.q_danger_w_m2,
        path: &path,
        start,
        goal,
        robot: None,
        title: a.title.as_deref(),
    };
    let image = render_map(&layers, px)?;
    files::write(&a.out, &encode_png(&image)?)?;
    crate::output::Outcome::new(
        &RenderSummary {
            out: a.out.clone(),
            width_px: image.width,
            height_px: image.height,
            px_per_cell: px,
            n_path_poses: path.len(),
        },
        a.json,
    )
}
