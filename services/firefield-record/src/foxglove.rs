//! Visualisation channels that Foxglove renders with no plugin: each recorded firefield message
//! that has a picture is also written as a Foxglove message (JSON encoding). The channel's schema
//! is named after the Foxglove type (`foxglove.Grid`, ...), which is what Foxglove's panels look
//! for, with encoding `jsonschema`; its data is firefield's own JSON Schema of that documented
//! message type, kept in `schemas/foxglove/` (one file per type). The schemas are strict (every
//! field required, no unknown field) and written the way Foxglove's JSON Schema reader walks
//! them: every object inline (no `$ref`), every field with a `type`.
//!
//! | firefield key (`firefield/{robot}/...`) | topic | schema |
//! |---|---|---|
//! | `field/occupancy` | `/foxglove/{robot}/occupancy` | `foxglove.Grid`, one UINT8 `occupancy` field (`round(O·254)`, 255 unknown) |
//! | `field/heat_flux` | `/foxglove/{robot}/heat_flux` | `foxglove.Grid`, one FLOAT32 `heat_flux_w_m2` field |
//! | `field/occupancy_update`, `field/heat_flux_update` | the grid's topic above | the full `foxglove.Grid` the update gives ([`GridFrames`]; nothing for a heartbeat, which changes nothing) |
//! | `field/fires` | `/foxglove/{robot}/scene/fires` | `foxglove.SceneUpdate`: a sphere per fire (its hemisphere's radius), a ring at its safe distance, a label |
//! | `plan/path` | `/foxglove/{robot}/scene/path` | `foxglove.SceneUpdate`: the path as a line strip |
//! | `state/pose` | `/foxglove/{robot}/scene/robot` | `foxglove.SceneUpdate`: the robot's body and heading in `base_link` |
//! | `state/pose` | `/foxglove/{robot}/tf` | `foxglove.FrameTransform` `map` → `base_link` |
//! | `perception/thermal_cloud` | `/foxglove/{robot}/thermal_cloud` | `foxglove.PointCloud` with x, y, z and a FLOAT32 `temperature_k` field |
//!
//! A windowed grid update is shown as the full grid it assembles (the grid of its key plus the
//! updates since, see [`firefield_proto::updates`]), so a viewer always has the whole map; an
//! update that does not apply (one missed) shows nothing until the next full grid.
//!
//! Grids, fires, path and cloud are in the `map` frame. Each scene entity has a topic of its
//! own, so that a viewer seeking in the file (which shows the latest message of each topic)
//! still shows the fires, the path and the robot together.

use base64::Engine;
use firefield_proto::keys::{self, Topic};
use std::collections::HashMap;

use firefield_proto::msg::{Fires, Grid, GridEncoding, GridUpdate, Path, PointCloud, Pose};
use firefield_proto::updates::GridAssembler;
use serde::de::DeserializeOwned;
use serde_json::{Value, json};

/// Message encoding of the Foxglove channels.
pub const MESSAGE_ENCODING: &str = "json";

/// The frame of the grids, fires, path and clouds.
pub const MAP_FRAME: &str = "map";

/// The robot's body frame; `/foxglove/{robot}/tf` places it in [`MAP_FRAME`].
pub const ROBOT_FRAME: &str = "base_link";

/// Our JSON Schema of `foxglove.Grid`.
pub const GRID_SCHEMA: &str = include_str!("../schemas/foxglove/Grid.json");
/// Our JSON Schema of `foxglove.SceneUpdate`.
pub const SCENE_UPDATE_SCHEMA: &str = include_str!("../schemas/foxglove/SceneUpdate.json");
/// Our JSON Schema of `foxglove.PointCloud`.
pub const POINT_CLOUD_SCHEMA: &str = include_str!("../schemas/foxglove/PointCloud.json");
/// Our JSON Schema of `foxglove.FrameTransform`.
pub const FRAME_TRANSFORM_SCHEMA: &str = include_str!("../schemas/foxglove/FrameTransform.json");

/// The Foxglove message types this crate writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Schema {
    Grid,
    SceneUpdate,
    PointCloud,
    FrameTransform,
}

impl Schema {
    /// The schema name Foxglove looks for (`foxglove.Grid`, ...).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Grid => "foxglove.Grid",
            Self::SceneUpdate => "foxglove.SceneUpdate",
            Self::PointCloud => "foxglove.PointCloud",
            Self::FrameTransform => "foxglove.FrameTransform",
        }
    }

    /// Our JSON Schema of the type (the bytes of `schemas/foxglove/{Type}.json`).
    #[must_use]
    pub const fn json_schema(self) -> &'static str {
        match self {
            Self::Grid => GRID_SCHEMA,
            Self::SceneUpdate => SCENE_UPDATE_SCHEMA,
            Self::PointCloud => POINT_CLOUD_SCHEMA,
            Self::FrameTransform => FRAME_TRANSFORM_SCHEMA,
        }
    }
}

/// One Foxglove message derived from a firefield message.
#[derive(Debug, Clone, PartialEq)]
pub struct Derived {
    /// The channel's topic, `/foxglove/{robot}/...`.
    pub topic: String,
    pub schema: Schema,
    /// The message, JSON.
    pub message: Value,
}

/// Whether `topic` is one of the visualisation channels (not a recorded wire key).
#[must_use]
pub fn is_foxglove_topic(topic: &str) -> bool {
    topic.starts_with("/foxglove/")
}

/// The Foxglove messages showing the firefield message `payload` received on `key`; none for
/// keys without a picture and for payloads that do not decode (the wire bytes are still
/// recorded as they came).
#[must_use]
pub fn derive(key: &str, payload: &[u8]) -> Vec<Derived> {
    let Some(parsed) = keys::parse(key) else {
        return Vec::new();
    };
    let Some(topic) = parsed.topic() else {
        return Vec::new();
    };
    let robot = parsed.robot_id.as_str();
    let out = |name: &str, schema: Schema, message: Value| Derived {
        topic: format!("/foxglove/{robot}/{name}"),
        schema,
        message,
    };
    match topic {
        Topic::Occupancy | Topic::HeatFlux => decode::<Grid>(payload)
            .map(|g| vec![out(topic.name(), Schema::Grid, grid(&g))])
            .unwrap_or_default(),
        Topic::Fires => decode::<Fires>(payload)
            .map(|f| vec![out("scene/fires", Schema::SceneUpdate, fires(&f))])
            .unwrap_or_default(),
        Topic::Path => decode::<Path>(payload)
            .map(|p| vec![out("scene/path", Schema::SceneUpdate, path(&p))])
            .unwrap_or_default(),
        Topic::Pose => decode::<Pose>(payload)
            .map(|p| {
                vec![
                    out("tf", Schema::FrameTransform, frame_transform(&p)),
                    out("scene/robot", Schema::SceneUpdate, robot_scene(&p)),
                ]
            })
            .unwrap_or_default(),
        Topic::ThermalCloud => decode::<PointCloud>(payload)
            .ok()
            .and_then(|c| point_cloud(&c))
            .map(|m| vec![out("thermal_cloud", Schema::PointCloud, m)])
            .unwrap_or_default(),
        _ => Vec::new(),
    }
}

/// [`derive()`] with the grids assembled: a full grid is kept per key, and a windowed update
/// gives the Foxglove grid of the full grid it assembles on top of it.
#[derive(Debug, Default)]
pub struct GridFrames {
    /// Per full-grid key (`firefield/{robot}/field/occupancy`, ...).
    grids: HashMap<String, GridAssembler>,
}

impl GridFrames {
    /// The Foxglove messages showing `payload` received on `key` (see [`derive()`]).
    pub fn derive(&mut self, key: &str, payload: &[u8]) -> Vec<Derived> {
        let Some(parsed) = keys::parse(key) else {
            return Vec::new();
        };
        let Some(topic) = parsed.topic() else {
            return Vec::new();
        };
        let robot = &parsed.robot_id;
        let derived = |grid_topic: Topic, g: &Grid| {
            vec![Derived {
                topic: format!("/foxglove/{robot}/{}", grid_topic.name()),
                schema: Schema::Grid,
                message: grid(g),
            }]
        };
        match (topic, topic.updated_grid()) {
            (Topic::Occupancy | Topic::HeatFlux, _) => match decode::<Grid>(payload) {
                Ok(g) => {
                    let assembler = self.grids.entry(key.to_owned()).or_default();
                    derived(topic, assembler.apply_full(g))
                }
                Err(_) => Vec::new(),
            },
            (_, Some(grid_topic)) => {
                let Ok(update) = decode::<GridUpdate>(payload) else {
                    return Vec::new();
                };
                let Some(assembler) = self.grids.get_mut(&grid_topic.key(robot)) else {
                    return Vec::new();
                };
                match assembler.apply_update(&update) {
                    // A heartbeat, an update on its own state, changes nothing shown: the grid
                    // shown stays (a 2000 × 2000 heat flux is 21 MB of Foxglove grid).
                    Ok(_) if update.base_stamp_ns == update.stamp_ns => Vec::new(),
                    Ok(g) => derived(grid_topic, g),
                    Err(e) => {
                        tracing::debug!(key, error = %e, "grid update not shown");
                        Vec::new()
                    }
                }
            }
            _ => derive(key, payload),
        }
    }
}

fn decode<T: DeserializeOwned + firefield_proto::Validate>(
    payload: &[u8],
) -> Result<T, firefield_proto::ProtoError> {
    firefield_proto::decode(payload)
}

/// `{sec, nsec}` of a time in ns since the Unix epoch.
fn time(stamp_ns: u64) -> Value {
    json!({"sec": stamp_ns / 1_000_000_000, "nsec": stamp_ns % 1_000_000_000})
}

fn vector3(x: f64, y: f64, z: f64) -> Value {
    json!({"x": x, "y": y, "z": z})
}

fn identity() -> Value {
    json!({"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0})
}

/// The rotation by `yaw_rad` about z.
fn yaw_quaternion(yaw_rad: f64) -> Value {
    let half = 0.5 * yaw_rad;
    json!({"x": 0.0, "y": 0.0, "z": half.sin(), "w": half.cos()})
}

fn pose(x: f64, y: f64, z: f64) -> Value {
    json!({"position": vector3(x, y, z), "orientation": identity()})
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

/// Values of `foxglove.NumericType`, the storage of a packed field.
const UINT8: u8 = 1;
const FLOAT32: u8 = 7;

/// A firefield grid as a `foxglove.Grid`: the pose is the outer corner of cell (0, 0) and the
/// data is the wire's bytes, whose cell order (x fastest, then y) is the one Foxglove reads.
#[must_use]
pub fn grid(g: &Grid) -> Value {
    let (name, numeric_type) = match g.encoding {
        GridEncoding::OccupancyU8 => ("occupancy", UINT8),
        GridEncoding::F32Le => ("heat_flux_w_m2", FLOAT32),
    };
    let cell_stride = g.encoding.cell_bytes();
    json!({
        "timestamp": time(g.stamp_ns),
        "frame_id": g.frame_id,
        "pose": pose(g.origin_x_m, g.origin_y_m, 0.0),
        "column_count": g.width,
        "cell_size": {"x": g.resolution_m, "y": g.resolution_m},
        "row_stride": u64::from(g.width) * cell_stride,
        "cell_stride": cell_stride,
        "fields": [{"name": name, "offset": 0, "type": numeric_type}],
        "data": base64::engine::general_purpose::STANDARD.encode(&g.data),
    })
}

/// A `foxglove.SceneEntity` with every primitive list empty; the caller fills some in.
fn entity(stamp_ns: u64, frame_id: &str, id: &str, frame_locked: bool) -> Value {
    json!({
        "timestamp": time(stamp_ns),
        "frame_id": frame_id,
        "id": id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame_locked,
        "metadata": [],
        "arrows": [],
        "cubes": [],
        "spheres": [],
        "cylinders": [],
        "lines": [],
        "triangles": [],
        "texts": [],
        "models": [],
    })
}

fn scene_update(entity: Value) -> Value {
    let mut update = serde_json::Map::new();
    update.insert("deletions".to_owned(), Value::Array(Vec::new()));
    update.insert("entities".to_owned(), Value::Array(vec![entity]));
    Value::Object(update)
}

/// Points of the circle of radius `r` about `(x, y)` at height `z`, for a line loop.
fn circle(x: f64, y: f64, z: f64, r: f64) -> Vec<Value> {
    const SEGMENTS: u32 = 72;
    (0..SEGMENTS)
        .map(|i| {
            let a = std::f64::consts::TAU * f64::from(i) / f64::from(SEGMENTS);
            vector3(x + r * a.cos(), y + r * a.sin(), z)
        })
        .collect()
}

fn line(kind: u8, points: Vec<Value>, thickness: f64, rgba: Value) -> Value {
    let mut line = json!({
        "type": kind,
        "pose": pose(0.0, 0.0, 0.0),
        "thickness": thickness,
        "scale_invariant": false,
        "colors": [],
        "indices": [],
    });
    line["points"] = Value::Array(points);
    line["color"] = rgba;
    line
}

/// Values of `foxglove.LineType`: an open polyline, and one closed back to its first point.
const LINE_STRIP: u8 = 0;
const LINE_LOOP: u8 = 1;

/// `field/fires`: entity `fires` in the map frame, a sphere of the fire's radius at each fire,
/// a ring at its safe distance (at the message's `q_danger_w_m2`) and a label.
#[must_use]
pub fn fires(f: &Fires) -> Value {
    let mut e = entity(f.stamp_ns, &f.frame_id, "fires", false);
    let mut spheres = Vec::new();
    let mut lines = Vec::new();
    let mut texts = Vec::new();
    let mut metadata = vec![json!({"key": "q_danger_w_m2", "value": f.q_danger_w_m2.to_string()})];
    for fire in &f.fires {
        let d = 2.0 * fire.radius_m;
        spheres.push(json!({
            "pose": pose(fire.x_m, fire.y_m, 0.0),
            "size": vector3(d, d, d),
            "color": color(1.0, 0.35, 0.0, 0.8),
        }));
        let safe_m = safe_distance_m(fire.power_w, f.q_danger_w_m2);
        if safe_m.is_finite() && safe_m > 0.0 {
            lines.push(line(
                LINE_LOOP,
                circle(fire.x_m, fire.y_m, 0.05, safe_m),
                0.05,
                color(1.0, 0.85, 0.0, 1.0),
            ));
        }
        texts.push(json!({
            "pose": pose(fire.x_m, fire.y_m, d.max(0.5) + 0.3),
            "billboard": true,
            "font_size": 14.0,
            "scale_invariant": true,
            "color": color(1.0, 1.0, 1.0, 1.0),
            "text": format!("fire {}: {:.0} kW, safe {:.2} m", fire.id, fire.power_w / 1000.0, safe_m),
        }));
        metadata.push(json!({
            "key": format!("fire {}", fire.id),
            "value": format!("x_m={} y_m={} radius_m={} power_w={} safe_distance_m={safe_m}",
                fire.x_m, fire.y_m, fire.radius_m, fire.power_w),
        }));
    }
    e["spheres"] = Value::Array(spheres);
    e["lines"] = Value::Array(lines);
    e["texts"] = Value::Array(texts);
    e["metadata"] = Value::Array(metadata);
    scene_update(e)
}

/// docs/method.md, "Caution and q_danger": `d_safe = sqrt(P·χ / (4π q_danger))`.
fn safe_distance_m(power_w: f64, q_danger_w_m2: f64) -> f64 {
    firefield_core::fire::safe_distance_m(power_w, q_danger_w_m2)
}

/// `plan/path`: entity `path` in the map frame, the poses as a line strip.
#[must_use]
pub fn path(p: &Path) -> Value {
    let mut e = entity(p.stamp_ns, &p.frame_id, "path", false);
    let points: Vec<Value> = p.poses.iter().map(|q| vector3(q[0], q[1], 0.1)).collect();
    e["lines"] = json!([line(LINE_STRIP, points, 0.08, color(0.0, 0.8, 1.0, 1.0))]);
    e["metadata"] = json!([
        {"key": "goal_id", "value": p.goal_id},
        {"key": "length_m", "value": p.length_m.to_string()},
        {"key": "max_heat_flux_w_m2", "value": p.max_heat_flux_w_m2.to_string()},
        {"key": "heat_dose_j_m2", "value": p.heat_dose_j_m2.to_string()},
    ]);
    scene_update(e)
}

/// `state/pose`: the transform `map` → `base_link`.
#[must_use]
pub fn frame_transform(p: &Pose) -> Value {
    json!({
        "timestamp": time(p.stamp_ns),
        "parent_frame_id": p.frame_id,
        "child_frame_id": ROBOT_FRAME,
        "translation": vector3(p.x_m, p.y_m, p.z_m),
        "rotation": yaw_quaternion(p.yaw_rad),
    })
}

/// `state/pose`: entity `robot` in `base_link` (following it): Spot's body as a box and an
/// arrow along its heading (+x).
#[must_use]
pub fn robot_scene(p: &Pose) -> Value {
    let mut e = entity(p.stamp_ns, ROBOT_FRAME, "robot", true);
    e["cubes"] = json!([{
        "pose": pose(0.0, 0.0, 0.3),
        "size": vector3(1.1, 0.5, 0.3),
        "color": color(0.95, 0.8, 0.1, 1.0),
    }]);
    e["arrows"] = json!([{
        "pose": pose(0.0, 0.0, 0.5),
        "shaft_length": 0.6,
        "shaft_diameter": 0.05,
        "head_length": 0.2,
        "head_diameter": 0.12,
        "color": color(1.0, 1.0, 1.0, 1.0),
    }]);
    e["metadata"] = json!([{"key": "robot_id", "value": p.robot_id}]);
    scene_update(e)
}

/// `perception/thermal_cloud` as a `foxglove.PointCloud`: x, y, z and `temperature_k`, the
/// wire's packed little-endian f32 (`None` without temperatures).
#[must_use]
pub fn point_cloud(c: &PointCloud) -> Option<Value> {
    if !c.has_temperature {
        return None;
    }
    let field = |name: &str, offset: u32| json!({"name": name, "offset": offset, "type": FLOAT32});
    Some(json!({
        "timestamp": time(c.stamp_ns),
        "frame_id": c.frame_id,
        "pose": pose(0.0, 0.0, 0.0),
        "point_stride": PointCloud::POINT_STEP_XYZT,
        "fields": [field("x", 0), field("y", 4), field("z", 8), field("temperature_k", 12)],
        "data": base64::engine::general_purpose::STANDARD.encode(&c.data),
    }))
}

#[cfg(test)]
mod tests;
