//! The wire types: one serde struct per payload of docs/protocol.md, "Messages", each a CBOR map
//! with snake_case keys and units in the names.
//!
//! Every message starts with the three header fields `stamp_ns` (ns since the Unix epoch),
//! `frame_id` and `robot_id`, written at the top level of its map (not nested), so that any
//! CBOR decoder in any language reads `msg["stamp_ns"]`. They are plain fields of each struct;
//! [`Header`] and [`Stamped`] bundle them for code that handles messages generically.
//!
//! Bulk arrays (grid cells, pixels, points) are CBOR byte strings holding little-endian
//! values (see [`crate::bulk`]). Decoders accept a CBOR integer wherever a float is expected,
//! as many encoders write `3.0` as `3`. Unknown keys are ignored, so fields may be added
//! without breaking older readers.

mod field;
mod fleet;
mod grid;
mod grid_update;
mod plan;
mod sensors;
mod step;

pub use field::{
    FieldConfig, Fire, FireSource, Fires, HotCluster, HotClusters, OperatorFire,
    OperatorFireAction, ThermalView,
};
pub use fleet::{FleetFire, FleetFires};
pub use grid::{Grid, GridEncoding, GridSpec, OCCUPANCY_LETHAL, OCCUPANCY_UNKNOWN, occupancy_byte};
pub use grid_update::{GridUpdate, Window, WindowBounds};
pub use plan::{Goal, Path, PlanState, Status, Stop};
pub use sensors::{
    DEFAULT_SCALE_K_PER_COUNT, DepthImage, PointCloud, ThermalEncoding, ThermalImage,
};
pub use step::{Step, StepInput};

use serde::{Deserialize, Serialize};

use crate::lenient;
use crate::validate::{self, Limits, Validate, finite, finite_all, positive};
use crate::{ProtoError, RobotId};

/// `frame_id` of everything expressed in the map frame (poses, grids, fires, clouds).
pub const MAP_FRAME: &str = "map";

/// The three fields every message carries, for constructors and generic code.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct Header {
    /// Acquisition or computation time, ns since the Unix epoch (from the service's clock).
    pub stamp_ns: u64,
    /// Frame of the message's geometry (`map` for everything in the map frame).
    pub frame_id: String,
    /// The robot the message is about (a valid [`RobotId`]).
    pub robot_id: String,
}

impl Header {
    /// A header for `robot` at `stamp_ns` in `frame_id`.
    #[must_use]
    pub fn new(stamp_ns: u64, frame_id: impl Into<String>, robot: &RobotId) -> Self {
        Self {
            stamp_ns,
            frame_id: frame_id.into(),
            robot_id: robot.as_str().to_owned(),
        }
    }

    /// A header in the map frame.
    #[must_use]
    pub fn map(stamp_ns: u64, robot: &RobotId) -> Self {
        Self::new(stamp_ns, MAP_FRAME, robot)
    }
}

/// Access to the header fields of any message.
pub trait Stamped {
    /// `stamp_ns`.
    fn stamp_ns(&self) -> u64;
    /// `frame_id`.
    fn frame_id(&self) -> &str;
    /// `robot_id`.
    fn robot_id(&self) -> &str;
    /// The three fields as a [`Header`].
    fn header(&self) -> Header {
        Header {
            stamp_ns: self.stamp_ns(),
            frame_id: self.frame_id().to_owned(),
            robot_id: self.robot_id().to_owned(),
        }
    }
}

macro_rules! impl_stamped {
    ($($t:ty),* $(,)?) => {$(
        impl crate::msg::Stamped for $t {
            fn stamp_ns(&self) -> u64 {
                self.stamp_ns
            }
            fn frame_id(&self) -> &str {
                &self.frame_id
            }
            fn robot_id(&self) -> &str {
                &self.robot_id
            }
        }
    )*};
}
pub(crate) use impl_stamped;

/// A rigid transform named by the frames it connects: `a_from_b` maps a point of frame `b`
/// into frame `a`, `p_a = R(q) · p_b + t`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation `t`, metres.
    #[serde(deserialize_with = "lenient::array")]
    pub translation_m: [f64; 3],
    /// Rotation `q` as a unit quaternion `[qx, qy, qz, qw]` (ROS order).
    #[serde(deserialize_with = "lenient::array")]
    pub rotation_xyzw: [f64; 4],
}

impl Transform {
    /// The identity.
    pub const IDENTITY: Self = Self {
        translation_m: [0.0; 3],
        rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
    };

    /// A translation followed by a rotation of `yaw_rad` about +z (a ground robot's pose).
    #[must_use]
    pub fn from_translation_yaw(translation_m: [f64; 3], yaw_rad: f64) -> Self {
        let (s, c) = (yaw_rad / 2.0).sin_cos();
        Self {
            translation_m,
            rotation_xyzw: [0.0, 0.0, s, c],
        }
    }
}

impl Default for Transform {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Validate for Transform {
    fn validate_with(&self, _limits: &Limits) -> Result<(), ProtoError> {
        finite_all("translation_m", &self.translation_m)?;
        finite_all("rotation_xyzw", &self.rotation_xyzw)?;
        let norm = self.rotation_xyzw.iter().map(|c| c * c).sum::<f64>().sqrt();
        if (norm - 1.0).abs() <= 1e-3 {
            Ok(())
        } else {
            Err(ProtoError::NotNormalised {
                field: "rotation_xyzw".to_owned(),
                norm,
            })
        }
    }
}

/// Pinhole intrinsics with plumb_bob (Brown–Conrady) distortion, as in a ROS `camera_info`.
///
/// Projection (OpenCV): `x' = x/z, y' = y/z`, distort, `u = fx·x'' + cx`, `v = fy·y'' + cy`;
/// pixel centres at integer `(u, v)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    #[serde(deserialize_with = "lenient::f64")]
    pub fx: f64,
    /// Focal length along y, pixels.
    #[serde(deserialize_with = "lenient::f64")]
    pub fy: f64,
    /// Principal point column, pixels.
    #[serde(deserialize_with = "lenient::f64")]
    pub cx: f64,
    /// Principal point row, pixels.
    #[serde(deserialize_with = "lenient::f64")]
    pub cy: f64,
    /// plumb_bob coefficients `[k1, k2, p1, p2, k3]` (OpenCV order); zeros when rectified.
    #[serde(deserialize_with = "lenient::array")]
    pub distortion: [f64; 5],
}

impl Intrinsics {
    /// Undistorted pinhole intrinsics.
    #[must_use]
    pub const fn pinhole(fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Self {
            fx,
            fy,
            cx,
            cy,
            distortion: [0.0; 5],
        }
    }
}

impl Validate for Intrinsics {
    fn validate_with(&self, _limits: &Limits) -> Result<(), ProtoError> {
        positive("fx", self.fx)?;
        positive("fy", self.fy)?;
        finite("cx", self.cx)?;
        finite("cy", self.cy)?;
        finite_all("distortion", &self.distortion)
    }
}

/// `state/pose`: the robot's pose in the map frame (`frame_id` = `map`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// See [`Header::stamp_ns`].
    pub stamp_ns: u64,
    /// See [`Header::frame_id`].
    pub frame_id: String,
    /// See [`Header::robot_id`].
    pub robot_id: String,
    /// Position x, metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub x_m: f64,
    /// Position y, metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub y_m: f64,
    /// Position z (height of the body frame), metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub z_m: f64,
    /// Heading about +z, radians, counter-clockwise from +x.
    #[serde(deserialize_with = "lenient::f64")]
    pub yaw_rad: f64,
}

impl Pose {
    /// A pose from its header and coordinates.
    #[must_use]
    pub fn new(header: Header, x_m: f64, y_m: f64, z_m: f64, yaw_rad: f64) -> Self {
        Self {
            stamp_ns: header.stamp_ns,
            frame_id: header.frame_id,
            robot_id: header.robot_id,
            x_m,
            y_m,
            z_m,
            yaw_rad,
        }
    }

    /// `map_from_robot` as a [`Transform`] (roll and pitch zero).
    #[must_use]
    pub fn map_from_robot(&self) -> Transform {
        Transform::from_translation_yaw([self.x_m, self.y_m, self.z_m], self.yaw_rad)
    }
}

impl Validate for Pose {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        validate::header(&self.frame_id, &self.robot_id, limits)?;
        finite("x_m", self.x_m)?;
        finite("y_m", self.y_m)?;
        finite("z_m", self.z_m)?;
        finite("yaw_rad", self.yaw_rad)
    }
}

impl_stamped!(Pose);
