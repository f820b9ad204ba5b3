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
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn obs(x: f64, y: f64, r: f64) -> Observation {
        Observation {
            fire: Fire::from_radius(x, y, r).unwrap(),
            z_m: 0.3,
        }
    }

    /// A thermal camera at (-3, 0, 0.5) looking along +x (optical z = map x).
    fn view_towards_origin() -> ThermalView {
        // Optical frame: z forward, x right, y down. Map: x forward, y left, z up.
        let rotation = UnitQuaternion::from_matrix(&nalgebra::Matrix3::new(
            0.0, 0.0, 1.0, //
            -1.0, 0.0, 0.0, //
            0.0, -1.0, 0.0,
        ));
        let pose =
            Isometry3::from_parts(Translation3::from(Vector3::new(-3.0, 0.0, 0.5)), rotation);
        ThermalView::frustum(
            pose,
            CameraModel::pinhole(160, 120, 144.0, 144.0, 79.5, 59.5).unwrap(),
            10.0,
        )
    }

    #[test]
    fn fires_persist_when_the_robot_looks_away() {
        let mut map = FireMap::new(FireMapParams::default());
        let c = map.observe(1, &[obs(0.0, 0.0, 0.4)], None);
        assert_eq!(c.added, vec![0]);
        // Nothing observed, no view: the fire stays.
        assert!(map.observe(2, &[], None).is_empty());
        assert_eq!(map.fires().len(), 1);
    }

    #[test]
    fn re_observation_smooths_position_and_radius() {
        let mut map = FireMap::new(FireMapParams::default());
        map.observe(1, &[obs(0.0, 0.0, 0.4)], None);
        let c = map.observe(2, &[obs(0.5, 0.0, 0.6)], None);
        assert_eq!(c.updated, vec![0]);
        let f = &map.fires()[0];
        assert!((f.fire.x_m - 0.15).abs() < 1e-12);
        assert!((f.fire.radius_m - 0.46).abs() < 1e-12);
        assert_eq!((f.n_observations, f.last_seen_ns), (2, 2));
        // Power follows the smoothed radius.
        assert!((f.fire.power_w - crate::fire::power_from_radius_w(0.46)).abs() < 1e-6);
        // Far away: a second fire.
        let c = map.observe(3, &[obs(5.0, 5.0, 0.3)], None);
        assert_eq!(c.added, vec![1]);
    }

    #[test]
    fn the_modelled_fire_follows_its_estimate_in_steps() {
        let mut map = FireMap::new(FireMapParams::default());
        map.observe(1, &[obs(0.0, 0.0, 0.4)], None);
        let modelled = map.fires()[0].fire;
        // Observations scattered by a centimetre and a percent around the fire: the estimate
        // moves, the modelled fire (the field's) does not.
        let scatter = [
            (0.01, 0.0, 0.404),
            (-0.01, 0.01, 0.397),
            (0.0, -0.01, 0.403),
        ];
        for (t, &(x, y, r)) in (2..).zip(scatter.iter().cycle().take(30)) {
            let c = map.observe(t, &[obs(x, y, r)], None);
            assert_eq!(c.updated, vec![0], "a re-observation is reported");
            assert_eq!(map.fires()[0].fire, modelled);
        }
        let wandered = map.fires()[0].estimate();
        assert_ne!(wandered, modelled);
        assert!(wandered.x_m.abs() < 0.01 && (wandered.radius_m - 0.4).abs() < 0.004);
        // The fire moves 20 cm: the modelled fire follows once the estimate is 5 cm away, and
        // the first step already takes all of the estimate.
        let mut t = 100;
        while map.fires()[0].fire == modelled {
            t += 1;
            assert!(t < 110, "the modelled fire never followed");
            map.observe(t, &[obs(0.2, 0.0, 0.4)], None);
        }
        let f = &map.fires()[0];
        assert!(f.fire.x_m >= 0.05 && f.estimate.is_none(), "{f:?}");
        // So does a fire that grows, on its radius alone: an estimate of 0.409 m (2.25 % more)
        // is within the step, the next one, 0.4213 m, is not.
        let mut map = FireMap::new(FireMapParams::default());
        map.observe(1, &[obs(0.0, 0.0, 0.4)], None);
        map.observe(2, &[obs(0.0, 0.0, 0.43)], None);
        assert_eq!(
            map.fires()[0].fire.radius_m,
            0.4,
            "2.25 % is within the step"
        );
        map.observe(3, &[obs(0.0, 0.0, 0.45)], None);
        let f = &map.fires()[0];
        assert!((f.fire.radius_m - 0.4213).abs() < 1e-12, "{f:?}");
        // Zero steps: the modelled fire is the estimate, always.
        let mut map = FireMap::new(FireMapParams {
            follow_m: 0.0,
            follow_radius: 0.0,
            ..FireMapParams::default()
        });
        map.observe(1, &[obs(0.0, 0.0, 0.4)], None);
        map.observe(2, &[obs(0.001, 0.0, 0.4)], None);
        assert!((map.fires()[0].fire.x_m - 0.0003).abs() < 1e-12);
    }

    #[test]
    fn a_fire_map_saved_before_the_estimates_loads_with_the_default_steps() {
        let mut map = FireMap::new(FireMapParams::default());
        map.observe(1, &[obs(0.0, 0.0, 0.4)], None);
        map.observe(2, &[obs(0.01, 0.0, 0.4)], None);
        let mut json = serde_json::to_value(&map).unwrap();
        // What the state file of an older service held: no steps, no estimates.
        let params = json["params"].as_object_mut().unwrap();
        params.remove("follow_m");
        params.remove("follow_radius");
        json["fires"][0].as_object_mut().unwrap().remove("estimate");
        let old: FireMap = serde_json::from_value(json).unwrap();
        assert_eq!(old.params, FireMapParams::default());
        assert_eq!(old.fires()[0].estimate(), old.fires()[0].fire);
        // And today's round-trips, estimates and all.
        let text = serde_json::to_string(&map).unwrap();
        assert_eq!(serde_json::from_str::<FireMap>(&text).unwrap(), map);
    }

    #[test]
    fn a_fire_seen_cold_is_cleared() {
        let mut map = FireMap::new(FireMapParams::default());
        map.observe(1, &[obs(0.0, 0.0, 0.4)], None);
        let view = view_towards_origin();
        assert_eq!(
            view.visibility(&Point3::new(0.0, 0.0, 0.3)),
            Visibility::Visible
        );
        assert!(
            map.observe(2, &[], Some(&view as &dyn Sees))
                .cleared
                .is_empty()
        );
        assert_eq!(
            map.observe(3, &[], Some(&view as &dyn Sees)).cleared,
            vec![0]
        );
        assert!(map.fires().is_empty());
    }

    #[test]
    fn a_fire_out_of_view_or_occluded_is_kept() {
        let mut map = FireMap::new(FireMapParams::default());
        map.observe(1, &[obs(0.0, 5.0, 0.4)], None);
        let view = view_towards_origin();
        assert_eq!(
            view.visibility(&Point3::new(0.0, 5.0, 0.3)),
            Visibility::OutsideView
        );
        for t in 2..10 {
            assert!(map.observe(t, &[], Some(&view as &dyn Sees)).is_empty());
        }
        // A wall 1 m in front of the camera occludes a fire at the origin.
        let mut map = FireMap::new(FireMapParams::default());
        map.observe(1, &[obs(0.0, 0.0, 0.4)], None);
        let mut view = view_towards_origin();
        let wall: Vec<Point3<f64>> = (-60..=60)
            .flat_map(|i| {
                (-60..=60).map(move |j| Point3::new(f64::from(i) * 0.02, f64::from(j) * 0.02, 1.0))
            })
            .collect();
        view.set_depth(&wall);
        assert_eq!(
            view.visibility(&Point3::new(0.0, 0.0, 0.3)),
            Visibility::Occluded
        );
        for t in 2..10 {
            assert!(map.observe(t, &[], Some(&view as &dyn Sees)).is_empty());
        }
        assert_eq!(map.fires().len(), 1);
    }

    #[test]
    fn operator_fires_are_kept_until_an_operator_clears_them() {
        let mut map = FireMap::new(FireMapParams::default());
        let id = map.add_operator(1, 0.0, 0.0, 50_000.0).unwrap();
        let view = view_towards_origin();
        for t in 2..10 {
            assert!(
                map.observe(t, &[], Some(&view as &dyn Sees))
                    .cleared
                    .is_empty()
            );
        }
        // Re-observing it does not move it.
        map.observe(11, &[obs(0.3, 0.0, 0.2)], None);
        assert_eq!(map.fires()[0].fire.x_m, 0.0);
        assert!(map.clear(id));
        assert!(!map.clear(id));
        assert!(map.add_operator(1, f64::NAN, 0.0, 1.0).is_err());
    }
}
