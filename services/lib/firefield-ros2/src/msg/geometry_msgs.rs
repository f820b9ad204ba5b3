//! `geometry_msgs`: points, vectors, rotations, poses and transforms.

use super::std_msgs::Header;
use super::{Primitive, RosMessage, TypeDescription};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `geometry_msgs/msg/Point`: a position, metres.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Point {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl RosMessage for Point {
    const NAME: &'static str = "geometry_msgs/msg/Point";

    fn write(&self, w: &mut CdrWriter) {
        w.write_f64_array(&[self.x, self.y, self.z]);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let [x, y, z] = r.read_f64_array()?;
        Ok(Self { x, y, z })
    }

    fn description() -> TypeDescription {
        xyz(Self::NAME)
    }
}

/// `geometry_msgs/msg/Vector3`: a free vector (a translation, a scale).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl RosMessage for Vector3 {
    const NAME: &'static str = "geometry_msgs/msg/Vector3";

    fn write(&self, w: &mut CdrWriter) {
        w.write_f64_array(&[self.x, self.y, self.z]);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let [x, y, z] = r.read_f64_array()?;
        Ok(Self { x, y, z })
    }

    fn description() -> TypeDescription {
        xyz(Self::NAME)
    }
}

/// The description of a type of three `float64` fields `x`, `y`, `z`.
fn xyz(name: &'static str) -> TypeDescription {
    TypeDescription::builder(name)
        .field("x", Primitive::Float64)
        .field("y", Primitive::Float64)
        .field("z", Primitive::Float64)
        .build()
}

/// `geometry_msgs/msg/Quaternion`: a rotation. Its default is the identity (`w` = 1), as in
/// the .msg file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl RosMessage for Quaternion {
    const NAME: &'static str = "geometry_msgs/msg/Quaternion";

    fn write(&self, w: &mut CdrWriter) {
        w.write_f64_array(&[self.x, self.y, self.z, self.w]);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let [x, y, z, w] = r.read_f64_array()?;
        Ok(Self { x, y, z, w })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .field("x", Primitive::Float64)
            .field("y", Primitive::Float64)
            .field("z", Primitive::Float64)
            .field("w", Primitive::Float64)
            .build()
    }
}

/// `geometry_msgs/msg/Pose`: a position and an orientation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Position, metres.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

impl RosMessage for Pose {
    const NAME: &'static str = "geometry_msgs/msg/Pose";

    fn write(&self, w: &mut CdrWriter) {
        self.position.write(w);
        self.orientation.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            position: Point::read(r)?,
            orientation: Quaternion::read(r)?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .nested::<Point>("position")
            .nested::<Quaternion>("orientation")
            .build()
    }
}

/// `geometry_msgs/msg/PoseStamped`: a pose in the header's frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

impl RosMessage for PoseStamped {
    const NAME: &'static str = "geometry_msgs/msg/PoseStamped";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.pose.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            pose: Pose::read(r)?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .nested::<Header>("header")
            .nested::<Pose>("pose")
            .build()
    }
}

/// `geometry_msgs/msg/Transform`: a translation and a rotation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Transform {
    /// Translation, metres.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

impl RosMessage for Transform {
    const NAME: &'static str = "geometry_msgs/msg/Transform";

    fn write(&self, w: &mut CdrWriter) {
        self.translation.write(w);
        self.rotation.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            translation: Vector3::read(r)?,
            rotation: Quaternion::read(r)?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .nested::<Vector3>("translation")
            .nested::<Quaternion>("rotation")
            .build()
    }
}

/// `geometry_msgs/msg/TransformStamped`: the transform that maps points in `child_frame_id`
/// into `header.frame_id` (tf2's `parent_from_child`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// `parent_from_child`.
    pub transform: Transform,
}

impl RosMessage for TransformStamped {
    const NAME: &'static str = "geometry_msgs/msg/TransformStamped";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write_string(&self.child_frame_id);
        self.transform.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            child_frame_id: r.read_string()?,
            transform: Transform::read(r)?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .nested::<Header>("header")
            .field("child_frame_id", Primitive::String)
            .nested::<Transform>("transform")
            .build()
    }
}
