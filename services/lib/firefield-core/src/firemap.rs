//! The edge's fire map (docs/method.md, "Fire memory"): fires persist when the robot looks
//! away, are smoothed when re-observed, and are cleared only when their location was inside the
//! thermal camera's view, unoccluded, and showed no hot points — or when an operator clears them.
//! Operators may also inject known fires. Time is an argument (`now_ns`), never read here.

use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use crate::camera::CameraModel;
use crate::fire::{Fire, FireError};

/// How the fire map associates, smooths and clears.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FireMapParams {
    /// An observation within `max(gate_m, R_track + R_obs)` of a tracked fire's centre updates it.
    pub gate_m: f64,
    /// Weight of a new observation in the smoothed position and radius (1 = no smoothing).
    pub smoothing: f64,
    /// Consecutive frames that must see a fire's location cold before it is cleared.
    pub clear_after_cold_frames: u32,
    /// The modelled fire ([`TrackedFire::fire`], the one the field is computed from) follows its
    /// smoothed estimate once the estimate's centre is at least this far from it, m.
    #[serde(default = "default_follow_m")]
    pub follow_m: f64,
    /// ... or once the estimate's radius differs from the modelled one's by at least this
    /// fraction of it (the power, which goes as the radius squared, by about twice as much).
    #[serde(default = "default_follow_radius")]
    pub follow_radius: f64,
}

/// [`FireMapParams::follow_m`] by default: half a cell of the paper's 0.1 m grid. A fire moved
/// by `δ` moves every contour of its flux by at most `δ`.
fn default_follow_m() -> f64 {
    0.05
}

/// [`FireMapParams::follow_radius`] by default: 2.5 %. A fire's radius scaled by `1 + ε` scales
/// the distance of each contour of its flux by `1 + ε` (its power by about `1 + 2ε`): 2.5 % moves
/// a danger contour 2 m from the fire by 5 cm, the position's step. The smoothed radius of a
/// fire re-observed in place in the simulator scatters by about ±1.5 % from frame to frame, so
/// this step is still taken now and then (a few times in ten seconds at 5 Hz). A step of 5 %
/// was taken less often, but then the modelled fire could stay 5 % larger than the estimate,
/// enough for the `wall-approach` scenario to keep the robot off the wall it should hug (once
/// in 16 runs).
fn default_follow_radius() -> f64 {
    0.025
}

impl Default for FireMapParams {
    fn default() -> Self {
        Self {
            gate_m: 1.0,
            smoothing: 0.3,
            clear_after_cold_frames: 2,
            follow_m: default_follow_m(),
            follow_radius: default_follow_radius(),
        }
    }
}

impl TrackedFire {
    /// The smoothed estimate of the fire (the modelled fire where there is none of its own).
    #[must_use]
    pub fn estimate(&self) -> Fire {
        self.estimate.unwrap_or(self.fire)
    }

    /// A new estimate: kept as the estimate, and taken as the modelled fire too once it is
    /// [`FireMapParams::follow_m`] or `follow_radius` away from it.
    fn follow(&mut self, estimate: Fire, params: &FireMapParams) {
        let moved = (estimate.x_m - self.fire.x_m).hypot(estimate.y_m - self.fire.y_m);
        let grown = (estimate.radius_m - self.fire.radius_m).abs();
        // `!(a < b)`: a parameter that is NaN follows every estimate.
        if !(moved < params.follow_m) || !(grown < params.follow_radius * self.fire.radius_m) {
            self.fire = estimate;
            self.estimate = None;
        } else {
            self.estimate = Some(estimate);
        }
    }
}

/// Where a tracked fire came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FireSource {
    Observed,
    Operator,
}

/// A fire in the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrackedFire {
    pub id: u32,
    /// The fire as modelled: what the field is computed from and what is published. It follows
    /// the smoothed estimate in steps ([`FireMapParams::follow_m`], `follow_radius`), so that a
    /// fire re-observed in place, whose estimate wanders by a centimetre or a percent from frame
    /// to frame, does not recompute (and resend) the heat flux of the whole map every frame.
    pub fire: Fire,
    /// The smoothed estimate of the observations (`None`: the same as `fire`, as for an
    /// operator's fire, which observations do not move).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimate: Option<Fire>,
    /// Height of the observed hot points' centroid (where to look for the fire), m.
    pub z_m: f64,
    pub source: FireSource,
    pub first_seen_ns: u64,
    pub last_seen_ns: u64,
    pub n_observations: u32,
    /// Consecutive frames in which the fire's location was visible and cold.
    pub cold_frames: u32,
}

/// A fire fitted to a hot cluster of one frame, in the map frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub fire: Fire,
    pub z_m: f64,
}

/// What the thermal camera could see of a map point in one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Visibility {
    /// Behind the camera, outside the image or out of range.
    OutsideView,
    /// Something nearer than the point blocks the view.
    Occluded,
    /// The camera looked at the point with nothing in between.
    Visible,
    /// In view, but with no depth to tell whether it is occluded.
    Unknown,
}

/// The thermal camera of one frame: where it was and what it saw.
#[derive(Debug, Clone, PartialEq)]
pub struct ThermalView {
    pub map_from_thermal: Isometry3<f64>,
    pub camera: CameraModel,
    pub max_range_m: f64,
    /// Per thermal pixel, the nearest depth return that landed on it (m, `INFINITY` where none).
    pub range_image_m: Option<Vec<f32>>,
    /// How much nearer than the point a return must be to occlude it, m.
    pub occlusion_margin_m: f64,
}

impl ThermalView {
    /// A view without depth: every point in the frustum counts as [`Visibility::Visible`].
    #[must_use]
    pub fn frustum(
        map_from_thermal: Isometry3<f64>,
        camera: CameraModel,
        max_range_m: f64,
    ) -> Self {
        Self {
            map_from_thermal,
            camera,
            max_range_m,
            range_image_m: None,
            occlusion_margin_m: 0.5,
        }
    }

    /// Records the depth returns of a frame (points in the thermal optical frame) as a range image.
    pub fn set_depth<'a>(&mut self, points_in_thermal: impl IntoIterator<Item = &'a Point3<f64>>) {
        let (w, h) = (self.camera.width() as usize, self.camera.height() as usize);
        let mut range = vec![f32::INFINITY; w * h];
        for p in points_in_thermal {
            if let Some((col, row)) = self.camera.pixel(p) {
                let r = &mut range[row as usize * w + col as usize];
                *r = r.min(p.coords.norm() as f32);
            }
        }
        self.range_image_m = Some(range);
    }

    /// What this view saw of a map point.
    #[must_use]
    pub fn visibility(&self, point_in_map: &Point3<f64>) -> Visibility {
        let p = self.map_from_thermal.inverse_transform_point(point_in_map);
        let range = p.coords.norm();
        let Some((col, row)) = self.camera.pixel(&p) else {
            return Visibility::OutsideView;
        };
        if !(range <= self.max_range_m) {
            return Visibility::OutsideView;
        }
        let Some(ranges) = &self.range_image_m else {
            return Visibility::Visible;
        };
        // The nearest return in a 5 × 5 window around the pixel.
        let (w, h) = (
            i64::from(self.camera.width()),
            i64::from(self.camera.height()),
        );
        let mut nearest = f64::INFINITY;
        for dr in -2..=2 {
            for dc in -2..=2 {
                let (r, c) = (i64::from(row) + dr, i64::from(col) + dc);
                if r >= 0 && c >= 0 && r < h && c < w {
                    if let Some(&v) = ranges.get((r * w + c) as usize) {
                        nearest = nearest.min(f64::from(v));
                    }
                }
            }
        }
        if nearest.is_infinite() {
            Visibility::Unknown
        } else if nearest < range - self.occlusion_margin_m {
            Visibility::Occluded
        } else {
            Visibility::Visible
        }
    }
}

/// What decides whether the thermal camera of a frame looked at a map point unobstructed.
pub trait Sees {
    /// Whether the point was in view and unoccluded (so a fire there, unseen, is out).
    fn sees(&self, point_in_map: &Point3<f64>) -> bool;
}

impl Sees for ThermalView {
    fn sees(&self, point_in_map: &Point3<f64>) -> bool {
        self.visibility(point_in_map) == Visibility::Visible
    }
}

/// What one update changed.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FireMapChange {
    pub added: Vec<u32>,
    pub updated: Vec<u32>,
    pub cleared: Vec<u32>,
}

impl FireMapChange {
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.added.is_empty() && self.updated.is_empty() && self.cleared.is_empty()
    }
}

/// The fire map.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FireMap {
    params: FireMapParams,
    fires: Vec<TrackedFire>,
    next_id: u32,
}

impl FireMap {
    #[must_use]
    pub fn new(params: FireMapParams) -> Self {
        Self {
            params,
            fires: Vec::new(),
            next_id: 0,
        }
    }

    /// A map holding `fires` (ids unique), as another edge kept them: new ids follow theirs.
    #[must_use]
    pub fn with_fires(params: FireMapParams, fires: Vec<TrackedFire>) -> Self {
        let next_id = fires
            .iter()
            .map(|f| f.id.wrapping_add(1))
            .max()
            .unwrap_or(0);
        Self {
            params,
            fires,
            next_id,
        }
    }

    /// How the map associates, smooths and clears.
    #[must_use]
    pub fn params(&self) -> FireMapParams {
        self.params
    }

    #[must_use]
    pub fn fires(&self) -> &[TrackedFire] {
        &self.fires
    }

    /// The fires to model, in id order.
    #[must_use]
    pub fn active(&self) -> Vec<Fire> {
        self.fires.iter().map(|f| f.fire).collect()
    }

    fn allocate_id(&mut self) -> u32 {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1);
        id
    }

    /// An operator marks a known fire; returns its id.
    pub fn add_operator(
        &mut self,
        now_ns: u64,
        x_m: f64,
        y_m: f64,
        power_w: f64,
    ) -> Result<u32, FireError> {
        let fire = Fire::from_power(x_m, y_m, power_w)?;
        let id = self.allocate_id();
        self.fires.push(TrackedFire {
            id,
            fire,
            z_m: 0.0,
            source: FireSource::Operator,
            estimate: None,
            first_seen_ns: now_ns,
            last_seen_ns: now_ns,
            n_observations: 0,
            cold_frames: 0,
        });
        Ok(id)
    }

    /// Clears a fire (an operator's command); `false` when there is no such fire.
    pub fn clear(&mut self, id: u32) -> bool {
        let before = self.fires.len();
        self.fires.retain(|f| f.id != id);
        self.fires.len() != before
    }

    /// Folds in the fires observed in one frame. `view` is the thermal camera of that frame;
    /// without it nothing can be cleared.
    pub fn observe(
        &mut self,
        now_ns: u64,
        observations: &[Observation],
        view: Option<&dyn Sees>,
    ) -> FireMapChange {
        let mut change = FireMapChange::default();
        let mut matched = vec![false; self.fires.len()];
        let alpha = self.params.smoothing.clamp(0.0, 1.0);
        let params = self.params;
        for obs in observations {
            // Association and smoothing on the estimates: the modelled fires lag them.
            let best = self
                .fires
                .iter()
                .enumerate()
                .filter(|(_, t)| {
                    let e = t.estimate();
                    let d = (e.x_m - obs.fire.x_m).hypot(e.y_m - obs.fire.y_m);
                    d <= params.gate_m.max(e.radius_m + obs.fire.radius_m)
                })
                .min_by(|(_, a), (_, b)| {
                    let (a, b) = (a.estimate(), b.estimate());
                    let da = (a.x_m - obs.fire.x_m).hypot(a.y_m - obs.fire.y_m);
                    let db = (b.x_m - obs.fire.x_m).hypot(b.y_m - obs.fire.y_m);
                    da.total_cmp(&db)
                })
                .map(|(i, _)| i);
            if let Some(i) = best {
                matched[i] = true;
                let t = &mut self.fires[i];
                t.last_seen_ns = now_ns;
                t.n_observations = t.n_observations.saturating_add(1);
                t.cold_frames = 0;
                if t.source == FireSource::Observed {
                    let mix = |old: f64, new: f64| old + alpha * (new - old);
                    let e = t.estimate();
                    if let Ok(mut f) = Fire::from_radius(
                        mix(e.x_m, obs.fire.x_m),
                        mix(e.y_m, obs.fire.y_m),
                        mix(e.radius_m, obs.fire.radius_m),
                    ) {
                        // The burning object where it was last seen (the modelled fire takes it
                        // with the estimate, in the same steps).
                        f.extent_m = obs.fire.extent_m;
                        t.follow(f, &params);
                        t.z_m = mix(t.z_m, obs.z_m);
                    }
                }
                if !change.updated.contains(&t.id) {
                    change.updated.push(t.id);
                }
            } else {
                let id = self.allocate_id();
                self.fires.push(TrackedFire {
                    id,
                    fire: obs.fire,
                    estimate: None,
                    z_m: obs.z_m,
                    source: FireSource::Observed,
                    first_seen_ns: now_ns,
                    last_seen_ns: now_ns,
                    n_observations: 1,
                    cold_frames: 0,
                });
                matched.push(true);
                change.added.push(id);
            }
        }
        if let Some(view) = view {
            let threshold = self.params.clear_after_cold_frames.max(1);
            for (t, &seen_hot) in self.fires.iter_mut().zip(&matched) {
                if seen_hot || t.source != FireSource::Observed {
                    continue;
                }
                let e = t.estimate();
                let centre = Point3::new(e.x_m, e.y_m, t.z_m);
                if view.sees(&centre) {
                    t.cold_frames += 1;
                    if t.cold_frames >= threshold {
                        change.cleared.push(t.id);
                    }
                }
            }
            self.fires.retain(|t| !change.cleared.contains(&t.id));
        }
        change
    }
}

#[cfg(test)]
mod tests;
