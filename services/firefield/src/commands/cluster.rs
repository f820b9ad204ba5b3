//! `firefield cluster`: hot points, DBSCAN and the fire fit (docs/method.md), and
//! which clusters the services' [`FireRule`] takes as fires.

use std::path::PathBuf;

use anyhow::Result;
use firefield_core::dbscan::DbscanParams;
use firefield_core::detect::{
    self, Cluster, DEFAULT_HOT_K, DEFAULT_MIN_FIRE_POINTS, DEFAULT_MIN_FIRE_RADIUS_M, Detection,
    FireRule,
};
use firefield_core::fire::q_danger_w_m2;
use serde::Serialize;

use crate::args;
use crate::files;
use crate::output::{Outcome, Timing};

/// Detection options shared by `cluster` and `field --hot-cloud`.
#[derive(Debug, Clone, clap::Args)]
pub struct DetectArgs {
    /// Points hotter than this are hot, K.
    #[arg(long, default_value_t = DEFAULT_HOT_K, value_parser = args::finite)]
    pub hot_k: f64,
    /// DBSCAN neighbourhood radius, m.
    #[arg(long, default_value_t = 0.5, value_parser = args::positive)]
    pub eps_m: f64,
    /// DBSCAN core-point count, the point itself included.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u32).range(1..))]
    pub min_samples: u32,
}

impl DetectArgs {
    /// Reads a temperature-annotated PLY cloud and runs detection on it (timed as `detection`).
    pub fn detect(&self, cloud: &std::path::Path, timing: &mut Timing) -> Result<Detection> {
        let ply = files::read_ply(cloud)?;
        let temperature = ply
            .require_temperature()
            .map_err(|e| anyhow::anyhow!("{}: {e}", cloud.display()))?;
        let params = DbscanParams::new(self.eps_m, self.min_samples as usize)?;
        Ok(timing.time("detection", || {
            detect::detect(&ply.points, temperature, self.hot_k, params)
        })?)
    }
}

/// The [`FireRule`] of `min_points` (≥ 1) and `min_radius_m` (finite, ≥ 0), as the command line
/// gives them (`--min-fire-points`, `--min-fire-radius-m`).
pub fn fire_rule(min_points: usize, min_radius_m: f64) -> Result<FireRule> {
    Ok(FireRule::new(min_points, min_radius_m)?)
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Temperature-annotated cloud: PLY with x y z temperature (K).
    #[arg(long)]
    cloud: PathBuf,
    #[command(flatten)]
    detect: DetectArgs,
    /// The fire rule: a cluster of fewer points is not a fire (reported as `is_fire`; the
    /// services' default).
    #[arg(long, value_name = "N", default_value_t = DEFAULT_MIN_FIRE_POINTS, value_parser = args::at_least_one)]
    min_fire_points: usize,
    /// The fire rule: a cluster fitted with a smaller radius is not a fire, m (the services'
    /// default: no floor beyond the fit's 5 cm).
    #[arg(long, value_name = "R", default_value_t = DEFAULT_MIN_FIRE_RADIUS_M, value_parser = args::non_negative)]
    min_fire_radius_m: f64,
    /// Write one int32 label per input point as .npy: -2 not hot or invalid, -1 noise, else the
    /// cluster id.
    #[arg(long)]
    labels: Option<PathBuf>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct FireFit {
    cluster: u32,
    x_m: f64,
    y_m: f64,
    radius_m: f64,
    power_w: f64,
    safe_distance_m: f64,
}

/// A cluster as reported: the cluster and whether the fire rule takes it as a fire.
#[derive(Debug, Serialize)]
struct ClusterSummary<'a> {
    #[serde(flatten)]
    cluster: &'a Cluster,
    is_fire: bool,
}

#[derive(Debug, Serialize)]
struct Summary<'a> {
    n_points: usize,
    n_hot: usize,
    n_invalid: usize,
    n_not_hot: usize,
    n_noise: usize,
    n_clusters: usize,
    clusters: Vec<ClusterSummary<'a>>,
    /// The id of the cluster with the most points (the paper's pick), or null.
    fire: Option<u32>,
    /// That cluster fitted as a fire, with its safe distance at caution 1.
    fire_fit: Option<FireFit>,
    /// The rule that sets each cluster's `is_fire` (the services model every such cluster).
    fire_rule: FireRule,
    /// The number of clusters that are fires by that rule.
    n_fires: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    labels: Option<&'a PathBuf>,
    /// Compute time, ms (file I/O excluded).
    timing_ms: Timing,
}

pub fn run(a: &Args) -> Result<Outcome> {
    let rule = fire_rule(a.min_fire_points, a.min_fire_radius_m)?;
    let mut timing = Timing::default();
    let detection = a.detect.detect(&a.cloud, &mut timing)?;
    if let Some(path) = &a.labels {
        files::write_npy(path, &[detection.labels.len()], &detection.labels)?;
    }
    let fire_fit = detection
        .fire
        .zip(detection.fire())
        .map(|(cluster, f)| FireFit {
            cluster,
            x_m: f.x_m,
            y_m: f.y_m,
            radius_m: f.radius_m,
            power_w: f.power_w,
            safe_distance_m: f.safe_distance_m(q_danger_w_m2(1.0)),
        });
    let clusters: Vec<ClusterSummary> = detection
        .clusters
        .iter()
        .map(|cluster| ClusterSummary {
            cluster,
            is_fire: rule.is_fire(cluster),
        })
        .collect();
    let n_fires = clusters.iter().filter(|c| c.is_fire).count();
    let summary = Summary {
        n_points: detection.n_points,
        n_hot: detection.n_hot,
        n_invalid: detection.n_invalid,
        n_not_hot: detection.n_points - detection.n_hot - detection.n_invalid,
        n_noise: detection.n_noise(),
        n_clusters: detection.clusters.len(),
        clusters,
        fire: detection.fire,
        fire_fit,
        fire_rule: rule,
        n_fires,
        labels: a.labels.as_ref(),
        timing_ms: timing,
    };
    Outcome::new(&summary, a.json)
}
