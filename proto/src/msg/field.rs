//! Perception and field messages: hot clusters, the fire map, operator fires, field config.

use serde::{Deserialize, Serialize, Serializer};

use super::{Intrinsics, Transform, impl_stamped};
use crate::ProtoError;
use crate::lenient;
use crate::validate::{
    self, Limits, Validate, finite, finite_all, items, non_negative, positive, unique_ids,
};

/// One DBSCAN cluster of hot points (docs/method.md, "Hot points and DBSCAN"), map frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HotCluster {
    /// Cluster id, unique within its message.
    pub id: u32,
    /// Number of hot points in the cluster (≥ 1).
    pub n_points: u32,
    /// Mean of the points, metres `[x, y, z]`.
    #[serde(deserialize_with = "lenient::array")]
    pub centroid: [f64; 3],
    /// Lower corner of the axis-aligned bounding box, metres `[x, y, z]`.
    #[serde(deserialize_with = "lenient::array")]
    pub min: [f64; 3],
    /// Upper corner of the axis-aligned bounding box, metres `[x, y, z]`.
    #[serde(deserialize_with = "lenient::array")]
    pub max: [f64; 3],
    /// Hottest point of the cluster, kelvin.
    #[serde(deserialize_with = "lenient::f64")]
    pub max_temperature_k: f64,
}

impl Validate for HotCluster {
    fn validate_with(&self, _limits: &Limits) -> Result<(), ProtoError> {
        if self.n_points == 0 {
            return Err(ProtoError::Invalid {
                field: "n_points".to_owned(),
                reason: "a cluster has at least one point".to_owned(),
            });
        }
        finite_all("centroid", &self.centroid)?;
        finite_all("min", &self.min)?;
        finite_all("max", &self.max)?;
        if let Some(axis) = (0..3).find(|&i| self.min[i] > self.max[i]) {
            return Err(ProtoError::Invalid {
                field: format!("min[{axis}]"),
                reason: format!(
                    "{} is above max[{axis}] = {}",
                    self.min[axis], self.max[axis]
                ),
            });
        }
        positive("max_temperature_k", self.max_temperature_k)
    }
}

/// Where the thermal camera looked for one frame: the edge clears a remembered fire only when
/// its location was inside this view (within `max_range_m`, unoccluded) and showed no hot
/// points (docs/method.md, "Fire memory").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ThermalView {
    /// Pose of the thermal optical frame (z forward, x right, y down) in the map.
    pub map_from_thermal: Transform,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Thermal camera intrinsics.
    pub intrinsics: Intrinsics,
    /// Farthest distance at which a fire would have been seen hot, metres (typically the
    /// depth sensor's range).
    #[serde(deserialize_with = "lenient::f64")]
    pub max_range_m: f64,
}

impl Validate for ThermalView {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        self.map_from_thermal
            .validate_with(limits)
            .map_err(|e| e.at("map_from_thermal"))?;
        validate::dims("thermal view", self.width, self.height, limits.max_cells)?;
        self.intrinsics
            .validate_with(limits)
            .map_err(|e| e.at("intrinsics"))?;
        positive("max_range_m", self.max_range_m)
    }
}

/// `perception/hot_clusters`: every cluster of hot points of one thermal frame, map frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HotClusters {
    /// See [`super::Header::stamp_ns`].
    pub stamp_ns: u64,
    /// See [`super::Header::frame_id`] (`map`).
    pub frame_id: String,
    /// See [`super::Header::robot_id`].
    pub robot_id: String,
    /// Every cluster (possibly none).
    pub clusters: Vec<HotCluster>,
    /// Id of the cluster the paper's rule picks as the fire (most points), or null.
    pub fire: Option<u32>,
    /// Number of points hotter than `T_hot` in the frame, clustered or not.
    pub n_hot: u32,
    /// Where the camera looked (null when unknown, e.g. no pose yet).
    pub view: Option<ThermalView>,
}

impl Validate for HotClusters {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        validate::header(&self.frame_id, &self.robot_id, limits)?;
        items("clusters", self.clusters.len(), limits)?;
        for (i, cluster) in self.clusters.iter().enumerate() {
            cluster
                .validate_with(limits)
                .map_err(|e| e.at(&format!("clusters[{i}]")))?;
        }
        unique_ids("clusters", self.clusters.iter().map(|c| c.id))?;
        if let Some(fire) = self.fire {
            if !self.clusters.iter().any(|c| c.id == fire) {
                return Err(ProtoError::Invalid {
                    field: "fire".to_owned(),
                    reason: format!("no cluster has id {fire}"),
                });
            }
        }
        if let Some(view) = &self.view {
            view.validate_with(limits).map_err(|e| e.at("view"))?;
        }
        Ok(())
    }
}

/// Where a fire of the fire map comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FireSource {
    /// Seen by the robot's thermal camera (`"observed"`).
    Observed,
    /// Injected by an operator (`"operator"`).
    Operator,
}

/// One fire of the edge's fire map: a hemisphere of radius `radius_m` emitting `power_w`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fire {
    /// Track id, unique within the map.
    pub id: u32,
    /// Centre x, metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub x_m: f64,
    /// Centre y, metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub y_m: f64,
    /// Hemisphere radius `R`, metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub radius_m: f64,
    /// Radiated power `P`, watts.
    #[serde(deserialize_with = "lenient::f64")]
    pub power_w: f64,
    /// Observed or operator-injected.
    pub source: FireSource,
    /// Last time the fire was observed (or injected), ns since the Unix epoch.
    pub last_seen_ns: u64,
}

impl Validate for Fire {
    fn validate_with(&self, _limits: &Limits) -> Result<(), ProtoError> {
        finite("x_m", self.x_m)?;
        finite("y_m", self.y_m)?;
        non_negative("radius_m", self.radius_m)?;
        non_negative("power_w", self.power_w)
    }
}

/// `field/fires`: the edge's fire map and the danger threshold in force.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fires {
    /// See [`super::Header::stamp_ns`].
    pub stamp_ns: u64,
    /// See [`super::Header::frame_id`] (`map`).
    pub frame_id: String,
    /// See [`super::Header::robot_id`].
    pub robot_id: String,
    /// Every remembered fire.
    pub fires: Vec<Fire>,
    /// Caution parameter `φ` in force.
    #[serde(deserialize_with = "lenient::f64")]
    pub caution: f64,
    /// Danger threshold `q_danger = 2500 / max(0.1, φ)`, W/m².
    #[serde(deserialize_with = "lenient::f64")]
    pub q_danger_w_m2: f64,
}

impl Validate for Fires {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        validate::header(&self.frame_id, &self.robot_id, limits)?;
        items("fires", self.fires.len(), limits)?;
        for (i, fire) in self.fires.iter().enumerate() {
            fire.validate_with(limits)
                .map_err(|e| e.at(&format!("fires[{i}]")))?;
        }
        unique_ids("fires", self.fires.iter().map(|f| f.id))?;
        non_negative("caution", self.caution)?;
        positive("q_danger_w_m2", self.q_danger_w_m2)
    }
}

/// What an operator does to the fire map.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OperatorFireAction {
    /// Inject a known fire (Algorithm 1 allows it) at `(x_m, y_m)` radiating `power_w`.
    /// With `fire_id` set, replaces the operator fire of that id; otherwise the edge assigns
    /// an id.
    Add {
        /// Fire to replace, or `None` for a new fire.
        fire_id: Option<u32>,
        /// Centre x, metres.
        x_m: f64,
        /// Centre y, metres.
        y_m: f64,
        /// Radiated power, watts (> 0).
        power_w: f64,
    },
    /// Remove fire `fire_id` (observed or operator) from the fire map.
    Clear {
        /// Fire to remove.
        fire_id: u32,
    },
}

/// `field/operator_fires`: an operator adds or clears a fire.
///
/// Wire form (one flat CBOR map, every key always present):
/// `{stamp_ns, frame_id, robot_id, action: "add" | "clear", fire_id: u32 | null,
/// x_m: f64 | null, y_m: f64 | null, power_w: f64 | null}`. `add` requires `x_m`, `y_m`,
/// `power_w`; `clear` requires `fire_id` and ignores the others (they may be absent).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(try_from = "OperatorFireWire")]
pub struct OperatorFire {
    /// See [`super::Header::stamp_ns`].
    pub stamp_ns: u64,
    /// See [`super::Header::frame_id`] (`map`).
    pub frame_id: String,
    /// See [`super::Header::robot_id`].
    pub robot_id: String,
    /// What to do.
    pub action: OperatorFireAction,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum ActionKind {
    Add,
    Clear,
}

#[derive(Serialize)]
struct OperatorFireWireRef<'a> {
    stamp_ns: u64,
    frame_id: &'a str,
    robot_id: &'a str,
    action: ActionKind,
    fire_id: Option<u32>,
    x_m: Option<f64>,
    y_m: Option<f64>,
    power_w: Option<f64>,
}

#[derive(Deserialize)]
struct OperatorFireWire {
    stamp_ns: u64,
    frame_id: String,
    robot_id: String,
    action: ActionKind,
    #[serde(default)]
    fire_id: Option<u32>,
    #[serde(default, deserialize_with = "lenient::opt_f64")]
    x_m: Option<f64>,
    #[serde(default, deserialize_with = "lenient::opt_f64")]
    y_m: Option<f64>,
    #[serde(default, deserialize_with = "lenient::opt_f64")]
    power_w: Option<f64>,
}

impl TryFrom<OperatorFireWire> for OperatorFire {
    type Error = String;

    fn try_from(w: OperatorFireWire) -> Result<Self, String> {
        let action = match w.action {
            ActionKind::Add => {
                let (Some(x_m), Some(y_m), Some(power_w)) = (w.x_m, w.y_m, w.power_w) else {
                    return Err("action \"add\" requires x_m, y_m and power_w".to_owned());
                };
                OperatorFireAction::Add {
                    fire_id: w.fire_id,
                    x_m,
                    y_m,
                    power_w,
                }
            }
            ActionKind::Clear => {
                let Some(fire_id) = w.fire_id else {
                    return Err("action \"clear\" requires fire_id".to_owned());
                };
                OperatorFireAction::Clear { fire_id }
            }
        };
        Ok(Self {
            stamp_ns: w.stamp_ns,
            frame_id: w.frame_id,
            robot_id: w.robot_id,
            action,
        })
    }
}

impl Serialize for OperatorFire {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let (action, fire_id, x_m, y_m, power_w) = match self.action {
            OperatorFireAction::Add {
                fire_id,
                x_m,
                y_m,
                power_w,
            } => (
                ActionKind::Add,
                fire_id,
                Some(x_m),
                Some(y_m),
                Some(power_w),
            ),
            OperatorFireAction::Clear { fire_id } => {
                (ActionKind::Clear, Some(fire_id), None, None, None)
            }
        };
        OperatorFireWireRef {
            stamp_ns: self.stamp_ns,
            frame_id: &self.frame_id,
            robot_id: &self.robot_id,
            action,
            fire_id,
            x_m,
            y_m,
            power_w,
        }
        .serialize(serializer)
    }
}

impl Validate for OperatorFire {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        validate::header(&self.frame_id, &self.robot_id, limits)?;
        match self.action {
            OperatorFireAction::Add {
                x_m, y_m, power_w, ..
            } => {
                finite("x_m", x_m)?;
                finite("y_m", y_m)?;
                positive("power_w", power_w)
            }
            OperatorFireAction::Clear { .. } => Ok(()),
        }
    }
}

/// `config/field`: the field service's tunable parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FieldConfig {
    /// See [`super::Header::stamp_ns`].
    pub stamp_ns: u64,
    /// See [`super::Header::frame_id`].
    pub frame_id: String,
    /// See [`super::Header::robot_id`].
    pub robot_id: String,
    /// Caution `φ` (≥ 0; default 1): `q_danger = 2500 W/m² / max(0.1, φ)`.
    #[serde(deserialize_with = "lenient::f64")]
    pub caution: f64,
    /// Occupancy weight `β` of the planning cost `C = 1 + β·O` (≥ 0; default 10).
    #[serde(deserialize_with = "lenient::f64")]
    pub beta: f64,
    /// Robot height: a cell is an obstacle when `height − ground > h_robot_m`, metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub h_robot_m: f64,
    /// Obstacle inflation radius, metres (0 reproduces the paper).
    #[serde(deserialize_with = "lenient::f64")]
    pub robot_radius_m: f64,
}

impl Validate for FieldConfig {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        validate::header(&self.frame_id, &self.robot_id, limits)?;
        non_negative("caution", self.caution)?;
        non_negative("beta", self.beta)?;
        non_negative("h_robot_m", self.h_robot_m)?;
        non_negative("robot_radius_m", self.robot_radius_m)
    }
}

impl_stamped!(HotClusters, Fires, OperatorFire, FieldConfig);
