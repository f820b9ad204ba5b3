//! `firefield model`: the fire model of docs/method.md on numbers.

use anyhow::{Result, bail};
use firefield_core::fire::{self, Caution, Fire};
use serde::Serialize;

use crate::args;
use crate::output::Outcome;

#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("size").required(true).args(["power_w", "radius_m", "footprint_m"])))]
pub struct Args {
    /// Radiated power of the fire, W.
    #[arg(long, value_parser = args::positive)]
    power_w: Option<f64>,
    /// Radius of the fire's hemisphere, m.
    #[arg(long, value_parser = args::positive)]
    radius_m: Option<f64>,
    /// The fire's footprint A,B in metres (the two largest extents of its hot cluster).
    #[arg(long, value_name = "A,B", value_parser = args::pair_positive)]
    footprint_m: Option<(f64, f64)>,
    /// Distance from the fire centre at which to report the heat flux, m.
    #[arg(long, value_parser = args::positive)]
    distance_m: Option<f64>,
    /// Caution φ: the danger threshold is 2500 W/m² / max(0.1, φ).
    #[arg(long, default_value_t = 1.0, value_parser = args::non_negative)]
    caution: f64,
    /// A heat flux measured at --distance-m (e.g. by calorimetry), W/m².
    #[arg(long, value_parser = args::positive, requires = "distance_m")]
    measured_flux_w_m2: Option<f64>,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct Summary {
    radius_m: f64,
    area_m2: f64,
    power_w: f64,
    caution: f64,
    q_danger_w_m2: f64,
    safe_distance_m: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    distance_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    flux_w_m2: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    inside_fire: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    measured_flux_w_m2: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    measured_safe_distance_m: Option<f64>,
    /// Total radiative output implied by the measurement, assuming isotropic radiation.
    #[serde(skip_serializing_if = "Option::is_none")]
    measured_radiative_power_w: Option<f64>,
    /// The model's safe distance minus the measured one.
    #[serde(skip_serializing_if = "Option::is_none")]
    safe_distance_error_m: Option<f64>,
}

pub fn run(a: &Args) -> Result<Outcome> {
    let caution = Caution::new(a.caution)?;
    let fire = match (a.power_w, a.radius_m, a.footprint_m) {
        (Some(p), None, None) => Fire::from_power(0.0, 0.0, p)?,
        (None, Some(r), None) => Fire::from_radius(0.0, 0.0, r)?,
        (None, None, Some((x, y))) => {
            Fire::from_radius(0.0, 0.0, fire::radius_from_footprint_m(x, y))?
        }
        _ => bail!("give exactly one of --power-w, --radius-m, --footprint-m"),
    };
    let q_danger = caution.q_danger_w_m2();
    let safe = fire.safe_distance_m(q_danger);
    let measured = a.measured_flux_w_m2.zip(a.distance_m);
    let measured_safe = measured.map(|(q, d)| fire::measured_safe_distance_m(q, d, q_danger));
    let summary = Summary {
        radius_m: fire.radius_m,
        area_m2: fire.area_m2(),
        power_w: fire.power_w,
        caution: caution.value(),
        q_danger_w_m2: q_danger,
        safe_distance_m: safe,
        distance_m: a.distance_m,
        flux_w_m2: a.distance_m.map(|d| fire.flux_at_distance_w_m2(d)),
        inside_fire: a.distance_m.map(|d| d < fire.radius_m),
        measured_flux_w_m2: a.measured_flux_w_m2,
        measured_safe_distance_m: measured_safe,
        measured_radiative_power_w: measured.map(|(q, d)| fire::measured_radiative_power_w(q, d)),
        safe_distance_error_m: measured_safe.map(|m| safe - m),
    };
    Outcome::new(&summary, a.json)
}
