//! The bus messages, decoded as every subscriber decodes them: `decode_with_limits` with the
//! subscriber's [`Limits`] (the bus's `decode_for_key` adds only the robot-id check against
//! the key, covered here by [`header`]).
//!
//! Each input is decoded twice, under [`Limits::DEFAULT`] and under [`TIGHT_LIMITS`] (small
//! enough that a fuzzer reaches every limit), and what is accepted must:
//! - be no longer than `max_message_bytes`, and pass `validate_with` under the same limits;
//! - hold only finite floats (every float of its CBOR form, however deep);
//! - keep its sizes within the limits, checked here independently of `validate_with`: list
//!   lengths, grid and image dimensions, bulk data lengths, text lengths, a valid robot id;
//! - give what services read from it without error (`heat_flux_w_m2_with`, `kelvin_with`,
//!   `xyz_with`, ...), finite and of the advertised size;
//! - re-encode, decode to an equal value, and re-encode to the same bytes (the replay
//!   contract: one message, one encoding);
//! - when accepted under the tight limits, be accepted, equal, under the default ones.

use std::fmt::Debug;

use ciborium::Value;
use firefield_proto::msg::{
    DepthImage, FieldConfig, Fires, Goal, Grid, GridEncoding, GridUpdate, HotClusters,
    OperatorFire, OperatorFireAction, Path, PointCloud, Pose, Status, Stop, ThermalImage,
};
use firefield_proto::{Limits, Message, RobotId, Validate, decode_with_limits, encode, keys};

use crate::{Outcome, Verdict, Violation, ensure};

/// Limits small enough for a fuzzer to cross each one from a seed of a few hundred bytes.
pub const TIGHT_LIMITS: Limits = Limits {
    max_message_bytes: 4096,
    max_cells: 64,
    max_points: 64,
    max_items: 8,
    max_id_chars: 16,
    max_text_chars: 64,
};

/// Size invariants of one message type, checked without `validate_with`.
trait Sizes {
    fn sizes(&self, limits: &Limits) -> Result<(), String>;
}

fn check_message<T>(target: &'static str, data: &[u8]) -> Outcome
where
    T: Message + Sizes + PartialEq + Debug,
{
    let violation = |what: String| Violation { target, what };
    let default = decode_with_limits::<T>(data, &Limits::DEFAULT);
    let tight = decode_with_limits::<T>(data, &TIGHT_LIMITS);
    if let Ok(msg) = &default {
        accepted(msg, data, &Limits::DEFAULT)
            .map_err(|what| violation(format!("under the default limits: {what}")))?;
    }
    if let Ok(msg) = &tight {
        accepted(msg, data, &TIGHT_LIMITS)
            .map_err(|what| violation(format!("under the tight limits: {what}")))?;
        match &default {
            Ok(same) if same == msg => {}
            Ok(other) => {
                return Err(violation(format!(
                    "the default limits decode {other:?}, the tight ones {msg:?}"
                )));
            }
            Err(e) => {
                return Err(violation(format!(
                    "accepted under the tight limits, refused under the default ones: {e}"
                )));
            }
        }
    }
    Ok(if default.is_ok() {
        Verdict::Accepted
    } else {
        Verdict::Refused
    })
}

/// The invariants of a message `decode_with_limits(data, limits)` accepted.
fn accepted<T>(msg: &T, data: &[u8], limits: &Limits) -> Result<(), String>
where
    T: Message + Sizes + PartialEq + Debug,
{
    ensure(data.len() <= limits.max_message_bytes, || {
        format!(
            "accepted {} bytes, over max_message_bytes = {}",
            data.len(),
            limits.max_message_bytes
        )
    })?;
    msg.validate_with(limits)
        .map_err(|e| format!("decoded, then refused by validate_with: {e}"))?;
    header(msg, limits)?;
    msg.sizes(limits)?;

    let bytes = encode(msg).map_err(|e| format!("cannot re-encode: {e}"))?;
    let value: Value = ciborium::from_reader(bytes.as_slice())
        .map_err(|e| format!("the re-encoding is not CBOR: {e}"))?;
    finite_floats("", &value)?;
    // Lenient input (an integer for a float, unknown keys) may re-encode longer than it came.
    let unbounded = Limits {
        max_message_bytes: usize::MAX,
        ..*limits
    };
    let back: T = decode_with_limits(&bytes, &unbounded)
        .map_err(|e| format!("the re-encoding of {msg:?} does not decode: {e}"))?;
    ensure(&back == msg, || {
        format!("re-encoded and decoded, {msg:?} came back as {back:?}")
    })?;
    let again = encode(&back).map_err(|e| format!("cannot re-encode twice: {e}"))?;
    ensure(again == bytes, || {
        format!("{msg:?} has two encodings: {bytes:02x?} and {again:02x?}")
    })
}

/// The header of an accepted message: a robot id keys can be built from and parsed back to,
/// and a `frame_id` within `max_id_chars`.
fn header<T: Message>(msg: &T, limits: &Limits) -> Result<(), String> {
    let robot = RobotId::new(msg.robot_id())
        .map_err(|e| format!("accepted robot_id {:?}: {e}", msg.robot_id()))?;
    let key = keys::pose(&robot);
    let parsed = keys::parse(&key).ok_or_else(|| format!("key {key:?} does not parse"))?;
    ensure(parsed.robot_id == robot, || {
        format!("key {key:?} parses to robot {:?}", parsed.robot_id.as_str())
    })?;
    chars("frame_id", msg.frame_id(), limits.max_id_chars)
}

/// Every float in `value`, at any depth, is finite.
fn finite_floats(path: &str, value: &Value) -> Result<(), String> {
    match value {
        Value::Float(f) => ensure(f.is_finite(), || format!("accepted {path} = {f}")),
        Value::Array(items) => items
            .iter()
            .enumerate()
            .try_for_each(|(i, v)| finite_floats(&format!("{path}[{i}]"), v)),
        Value::Map(entries) => entries.iter().try_for_each(|(k, v)| {
            let name = k.as_text().map_or_else(|| format!("{k:?}"), str::to_owned);
            finite_floats(&format!("{path}.{name}"), v)
        }),
        Value::Tag(_, inner) => finite_floats(path, inner),
        _ => Ok(()),
    }
}

fn chars(field: &str, s: &str, max: usize) -> Result<(), String> {
    let n = s.chars().count();
    ensure(n <= max, || {
        format!("accepted a {field} of {n} characters, over the limit of {max}")
    })
}

fn items(field: &str, n: usize, limits: &Limits) -> Result<(), String> {
    ensure(n <= limits.max_items, || {
        format!(
            "accepted {n} {field}, over max_items = {}",
            limits.max_items
        )
    })
}

/// Non-zero dimensions within `max_cells`; the cell count.
fn dims(what: &str, width: u32, height: u32, max_cells: u64) -> Result<u64, String> {
    let cells = u64::from(width) * u64::from(height);
    ensure(cells > 0 && cells <= max_cells, || {
        format!("accepted a {width} × {height} {what}, limit {max_cells} cells")
    })?;
    Ok(cells)
}

fn data_len(what: &str, actual: usize, count: u64, element_bytes: u64) -> Result<(), String> {
    ensure(actual as u64 == count * element_bytes, || {
        format!("accepted a {what} of {count} × {element_bytes} bytes holding {actual} bytes")
    })
}

/// Values a service read from a message: all finite, `expected` of them.
fn read_values(what: &str, values: &[f32], expected: u64) -> Result<(), String> {
    ensure(values.len() as u64 == expected, || {
        format!("{what} gave {} values for {expected}", values.len())
    })?;
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(format!(
            "{what} gave {} at index {i} of an accepted message",
            values.get(i).copied().unwrap_or_default()
        )),
        None => Ok(()),
    }
}

fn unique(field: &str, ids: impl Iterator<Item = u32>) -> Result<(), String> {
    let mut ids: Vec<u32> = ids.collect();
    ids.sort_unstable();
    let before = ids.len();
    ids.dedup();
    ensure(ids.len() == before, || {
        format!("accepted duplicate {field} ids")
    })
}

impl Sizes for Pose {
    fn sizes(&self, _limits: &Limits) -> Result<(), String> {
        Ok(())
    }
}

impl Sizes for HotClusters {
    fn sizes(&self, limits: &Limits) -> Result<(), String> {
        items("clusters", self.clusters.len(), limits)?;
        unique("cluster", self.clusters.iter().map(|c| c.id))?;
        for c in &self.clusters {
            ensure(c.n_points > 0, || {
                format!("accepted empty cluster {}", c.id)
            })?;
            ensure((0..3).all(|i| c.min.get(i) <= c.max.get(i)), || {
                format!(
                    "accepted cluster {} with min {:?} > max {:?}",
                    c.id, c.min, c.max
                )
            })?;
            ensure(c.max_temperature_k > 0.0, || {
                format!("accepted cluster {} at {} K", c.id, c.max_temperature_k)
            })?;
        }
        if let Some(fire) = self.fire {
            ensure(self.clusters.iter().any(|c| c.id == fire), || {
                format!("accepted fire = {fire}, which names no cluster")
            })?;
        }
        if let Some(view) = &self.view {
            dims("thermal view", view.width, view.height, limits.max_cells)?;
            ensure(view.intrinsics.fx > 0.0 && view.intrinsics.fy > 0.0, || {
                format!("accepted view intrinsics {:?}", view.intrinsics)
            })?;
        }
        Ok(())
    }
}

impl Sizes for Fires {
    fn sizes(&self, limits: &Limits) -> Result<(), String> {
        items("fires", self.fires.len(), limits)?;
        unique("fire", self.fires.iter().map(|f| f.id))?;
        ensure(self.q_danger_w_m2 > 0.0 && self.caution >= 0.0, || {
            format!(
                "accepted caution {} and q_danger {} W/m²",
                self.caution, self.q_danger_w_m2
            )
        })
    }
}

impl Sizes for OperatorFire {
    fn sizes(&self, _limits: &Limits) -> Result<(), String> {
        match self.action {
            OperatorFireAction::Add { power_w, .. } => {
                ensure(power_w > 0.0, || format!("accepted a fire of {power_w} W"))
            }
            OperatorFireAction::Clear { .. } => Ok(()),
        }
    }
}

impl Sizes for Grid {
    fn sizes(&self, limits: &Limits) -> Result<(), String> {
        let cells = dims("grid", self.width, self.height, limits.max_cells)?;
        data_len("grid", self.data.len(), cells, self.encoding.cell_bytes())?;
        ensure(self.resolution_m > 0.0, || {
            format!("accepted resolution_m = {}", self.resolution_m)
        })?;
        match self.encoding {
            GridEncoding::OccupancyU8 => {
                let bytes = self
                    .occupancy_u8_with(limits)
                    .map_err(|e| format!("occupancy_u8_with refuses an accepted grid: {e}"))?;
                ensure(bytes.len() as u64 == cells, || {
                    format!("occupancy_u8_with gave {} cells for {cells}", bytes.len())
                })
            }
            GridEncoding::F32Le => {
                let flux = self
                    .heat_flux_w_m2_with(limits)
                    .map_err(|e| format!("heat_flux_w_m2_with refuses an accepted grid: {e}"))?;
                read_values("heat_flux_w_m2_with", &flux, cells)
            }
        }
    }
}

impl Sizes for GridUpdate {
    fn sizes(&self, limits: &Limits) -> Result<(), String> {
        dims("grid", self.width, self.height, limits.max_cells)?;
        let cells = dims(
            "grid window",
            self.window_width,
            self.window_height,
            limits.max_cells,
        )?;
        data_len(
            "grid update",
            self.data.len(),
            cells,
            self.encoding.cell_bytes(),
        )?;
        ensure(
            u64::from(self.col) + u64::from(self.window_width) <= u64::from(self.width)
                && u64::from(self.row) + u64::from(self.window_height) <= u64::from(self.height),
            || {
                format!(
                    "accepted a {} × {} window at ({}, {}) of a {} × {} grid",
                    self.window_width,
                    self.window_height,
                    self.col,
                    self.row,
                    self.width,
                    self.height
                )
            },
        )?;
        ensure(self.resolution_m > 0.0, || {
            format!("accepted resolution_m = {}", self.resolution_m)
        })?;
        if self.encoding == GridEncoding::F32Le {
            let values = firefield_proto::bulk::f32_from_le_bytes(&self.data)
                .map_err(|e| format!("the window's data is not f32s: {e}"))?;
            read_values("the window's heat flux", &values, cells)?;
        }
        // Applied on a full grid of its geometry (when small enough to build for every
        // input), it gives a grid that is valid.
        let grid_cells = dims("grid", self.width, self.height, limits.max_cells)?;
        if grid_cells > 1 << 16 {
            return Ok(());
        }
        let base = Grid {
            stamp_ns: self.base_stamp_ns,
            frame_id: self.frame_id.clone(),
            robot_id: self.robot_id.clone(),
            width: self.width,
            height: self.height,
            resolution_m: self.resolution_m,
            origin_x_m: self.origin_x_m,
            origin_y_m: self.origin_y_m,
            encoding: self.encoding,
            data: vec![0; (grid_cells * self.encoding.cell_bytes()) as usize],
        };
        let mut assembler = firefield_proto::updates::GridAssembler::default();
        assembler.apply_full(base);
        let grid = assembler
            .apply_update(self)
            .map_err(|e| format!("an accepted update does not apply on its base: {e}"))?;
        grid.validate_with(limits)
            .map_err(|e| format!("an accepted update gives an invalid grid: {e}"))
    }
}

impl Sizes for Goal {
    fn sizes(&self, limits: &Limits) -> Result<(), String> {
        ensure(!self.goal_id.is_empty(), || {
            "accepted an empty goal_id".to_owned()
        })?;
        chars("goal_id", &self.goal_id, limits.max_id_chars)
    }
}

impl Sizes for Path {
    fn sizes(&self, limits: &Limits) -> Result<(), String> {
        ensure(!self.goal_id.is_empty(), || {
            "accepted an empty goal_id".to_owned()
        })?;
        chars("goal_id", &self.goal_id, limits.max_id_chars)?;
        items("poses", self.poses.len(), limits)
    }
}

impl Sizes for Status {
    fn sizes(&self, limits: &Limits) -> Result<(), String> {
        chars("goal_id", &self.goal_id, limits.max_id_chars)?;
        chars("message", &self.message, limits.max_text_chars)
    }
}

impl Sizes for FieldConfig {
    fn sizes(&self, _limits: &Limits) -> Result<(), String> {
        let values = [self.caution, self.beta, self.h_robot_m, self.robot_radius_m];
        ensure(values.iter().all(|&v| v >= 0.0), || {
            format!("accepted a negative parameter in {self:?}")
        })
    }
}

impl Sizes for Stop {
    fn sizes(&self, limits: &Limits) -> Result<(), String> {
        chars("goal_id", &self.goal_id, limits.max_id_chars)?;
        chars("reason", &self.reason, limits.max_text_chars)
    }
}

impl Sizes for ThermalImage {
    fn sizes(&self, limits: &Limits) -> Result<(), String> {
        let pixels = dims("thermal image", self.width, self.height, limits.max_cells)?;
        data_len(
            "thermal image",
            self.data.len(),
            pixels,
            self.encoding.pixel_bytes(),
        )?;
        let kelvin = self
            .kelvin_with(limits)
            .map_err(|e| format!("kelvin_with refuses an accepted image: {e}"))?;
        read_values("kelvin_with", &kelvin, pixels)
    }
}

impl Sizes for DepthImage {
    fn sizes(&self, limits: &Limits) -> Result<(), String> {
        let pixels = dims("depth image", self.width, self.height, limits.max_cells)?;
        data_len("depth image", self.data.len(), pixels, 2)?;
        let counts = self
            .depth_counts_with(limits)
            .map_err(|e| format!("depth_counts_with refuses an accepted image: {e}"))?;
        ensure(counts.len() as u64 == pixels, || {
            format!(
                "depth_counts_with gave {} counts for {pixels}",
                counts.len()
            )
        })?;
        ensure(self.depth_scale_m > 0.0, || {
            format!("accepted depth_scale_m = {}", self.depth_scale_m)
        })
    }
}

impl Sizes for PointCloud {
    fn sizes(&self, limits: &Limits) -> Result<(), String> {
        let n = u64::from(self.n_points);
        ensure(n <= limits.max_points, || {
            format!(
                "accepted {n} points, over max_points = {}",
                limits.max_points
            )
        })?;
        data_len(
            "point cloud",
            self.data.len(),
            n,
            u64::from(self.point_step()),
        )?;
        let xyz = self
            .xyz_with(limits)
            .map_err(|e| format!("xyz_with refuses an accepted cloud: {e}"))?;
        read_values("xyz_with", xyz.as_flattened(), 3 * n)?;
        if self.has_temperature {
            let xyzt = self
                .xyzt_with(limits)
                .map_err(|e| format!("xyzt_with refuses an accepted cloud: {e}"))?;
            read_values("xyzt_with", xyzt.as_flattened(), 4 * n)?;
        }
        Ok(())
    }
}

macro_rules! message_targets {
    ($($name:ident: $ty:ty, $topic:literal;)+) => {$(
        #[doc = concat!("`", $topic, "`: bytes decoded as [`", stringify!($ty), "`].")]
        pub fn $name(data: &[u8]) -> Outcome {
            check_message::<$ty>(stringify!($name), data)
        }
    )+};
}

message_targets! {
    proto_pose: Pose, "state/pose";
    proto_hot_clusters: HotClusters, "perception/hot_clusters";
    proto_fires: Fires, "field/fires";
    proto_operator_fire: OperatorFire, "field/operator_fires";
    proto_grid: Grid, "field/occupancy and field/heat_flux";
    proto_grid_update: GridUpdate, "field/occupancy_update and field/heat_flux_update";
    proto_goal: Goal, "plan/goal";
    proto_path: Path, "plan/path";
    proto_status: Status, "plan/status";
    proto_field_config: FieldConfig, "config/field";
    proto_stop: Stop, "plan/stop";
    proto_thermal_image: ThermalImage, "sensors/thermal";
    proto_depth_image: DepthImage, "sensors/depth";
    proto_point_cloud: PointCloud, "sensors/lidar and perception/thermal_cloud";
}
