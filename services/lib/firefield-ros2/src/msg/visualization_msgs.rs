//! `visualization_msgs`: markers for RViz and Foxglove (Jazzy's field list, with textures and
//! mesh files).

use super::builtin_interfaces::Duration;
use super::geometry_msgs::{Point, Pose, Vector3};
use super::sensor_msgs::CompressedImage;
use super::std_msgs::{ColorRGBA, Header};
use super::{Primitive, RosMessage, TypeDescription, read_sequence, write_sequence};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `visualization_msgs/msg/UVCoordinate`: a texture coordinate of a marker's point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UVCoordinate {
    /// u, `0..=1` across the texture.
    pub u: f32,
    /// v, `0..=1` down the texture.
    pub v: f32,
}

impl RosMessage for UVCoordinate {
    const NAME: &'static str = "visualization_msgs/msg/UVCoordinate";

    fn write(&self, w: &mut CdrWriter) {
        w.write_f32(self.u);
        w.write_f32(self.v);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            u: r.read_f32()?,
            v: r.read_f32()?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .field("u", Primitive::Float32)
            .field("v", Primitive::Float32)
            .build()
    }
}

/// `visualization_msgs/msg/MeshFile`: a mesh sent inline with a marker.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default)]
pub struct MeshFile {
    /// The file's name (its extension names its format).
    pub filename: String,
    /// The file's bytes.
    pub data: Vec<u8>,
}

impl RosMessage for MeshFile {
    const NAME: &'static str = "visualization_msgs/msg/MeshFile";

    fn write(&self, w: &mut CdrWriter) {
        w.write_string(&self.filename);
        w.write_byte_sequence(&self.data);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            filename: r.read_string()?,
            data: r.read_byte_sequence()?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .field("filename", Primitive::String)
            .sequence("data", Primitive::UInt8)
            .build()
    }

    fn encoded_len_hint(&self) -> usize {
        16 + self.filename.len() + self.data.len()
    }
}

/// `visualization_msgs/msg/Marker`: one shape to draw (Jazzy's definition).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Marker {
    /// Stamp and the frame the pose is in.
    pub header: Header,
    /// Namespace; (`ns`, `id`) names the marker.
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// The shape: [`Marker::ARROW`] .. [`Marker::ARROW_STRIP`] (the .msg's `type`).
    pub type_: i32,
    /// [`Marker::ADD`], [`Marker::DELETE`] or [`Marker::DELETEALL`].
    pub action: i32,
    /// Pose of the shape.
    pub pose: Pose,
    /// Size, metres (its meaning depends on the shape).
    pub scale: Vector3,
    /// Colour of the whole marker (when `colors` is empty).
    pub color: ColorRGBA,
    /// How long the marker lives; zero is forever.
    pub lifetime: Duration,
    /// Whether the marker follows its frame as the frame moves.
    pub frame_locked: bool,
    /// Points of line strips, lists, point sets and triangle lists.
    pub points: Vec<Point>,
    /// One colour per point (optional).
    pub colors: Vec<ColorRGBA>,
    /// Texture URI (`file://`, `package://`, or `embedded://` for `texture`).
    pub texture_resource: String,
    /// An embedded texture.
    pub texture: CompressedImage,
    /// One texture coordinate per point.
    pub uv_coordinates: Vec<UVCoordinate>,
    /// Text of a [`Marker::TEXT_VIEW_FACING`] marker.
    pub text: String,
    /// Mesh URI of a [`Marker::MESH_RESOURCE`] marker.
    pub mesh_resource: String,
    /// An embedded mesh.
    pub mesh_file: MeshFile,
    /// Whether a mesh's own materials are used.
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    /// Shape: an arrow.
    pub const ARROW: i32 = 0;
    /// Shape: a box.
    pub const CUBE: i32 = 1;
    /// Shape: a sphere.
    pub const SPHERE: i32 = 2;
    /// Shape: a cylinder along z.
    pub const CYLINDER: i32 = 3;
    /// Shape: a polyline through `points`.
    pub const LINE_STRIP: i32 = 4;
    /// Shape: a segment per pair of `points`.
    pub const LINE_LIST: i32 = 5;
    /// Shape: a box at each point.
    pub const CUBE_LIST: i32 = 6;
    /// Shape: a sphere at each point.
    pub const SPHERE_LIST: i32 = 7;
    /// Shape: a dot at each point.
    pub const POINTS: i32 = 8;
    /// Shape: `text`, always facing the viewer.
    pub const TEXT_VIEW_FACING: i32 = 9;
    /// Shape: the mesh at `mesh_resource`.
    pub const MESH_RESOURCE: i32 = 10;
    /// Shape: a triangle per three `points`.
    pub const TRIANGLE_LIST: i32 = 11;
    /// Shape: arrows along `points`.
    pub const ARROW_STRIP: i32 = 12;
    /// Action: add or replace the marker (ns, id).
    pub const ADD: i32 = 0;
    /// Action: same as [`Marker::ADD`].
    pub const MODIFY: i32 = 0;
    /// Action: delete the marker (ns, id).
    pub const DELETE: i32 = 2;
    /// Action: delete every marker (of `ns`, if set).
    pub const DELETEALL: i32 = 3;
}

impl RosMessage for Marker {
    const NAME: &'static str = "visualization_msgs/msg/Marker";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write_string(&self.ns);
        w.write_i32(self.id);
        w.write_i32(self.type_);
        w.write_i32(self.action);
        self.pose.write(w);
        self.scale.write(w);
        self.color.write(w);
        self.lifetime.write(w);
        w.write_bool(self.frame_locked);
        write_sequence(w, &self.points);
        write_sequence(w, &self.colors);
        w.write_string(&self.texture_resource);
        self.texture.write(w);
        write_sequence(w, &self.uv_coordinates);
        w.write_string(&self.text);
        w.write_string(&self.mesh_resource);
        self.mesh_file.write(w);
        w.write_bool(self.mesh_use_embedded_materials);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            ns: r.read_string()?,
            id: r.read_i32()?,
            type_: r.read_i32()?,
            action: r.read_i32()?,
            pose: Pose::read(r)?,
            scale: Vector3::read(r)?,
            color: ColorRGBA::read(r)?,
            lifetime: Duration::read(r)?,
            frame_locked: r.read_bool()?,
            points: read_sequence(r)?,
            colors: read_sequence(r)?,
            texture_resource: r.read_string()?,
            texture: CompressedImage::read(r)?,
            uv_coordinates: read_sequence(r)?,
            text: r.read_string()?,
            mesh_resource: r.read_string()?,
            mesh_file: MeshFile::read(r)?,
            mesh_use_embedded_materials: r.read_bool()?,
        })
    }

    fn description() -> TypeDescription {
        let mut b = TypeDescription::builder(Self::NAME);
        for (name, value) in [
            ("ARROW", "0"),
            ("CUBE", "1"),
            ("SPHERE", "2"),
            ("CYLINDER", "3"),
            ("LINE_STRIP", "4"),
            ("LINE_LIST", "5"),
            ("CUBE_LIST", "6"),
            ("SPHERE_LIST", "7"),
            ("POINTS", "8"),
            ("TEXT_VIEW_FACING", "9"),
            ("MESH_RESOURCE", "10"),
            ("TRIANGLE_LIST", "11"),
            ("ARROW_STRIP", "12"),
            ("ADD", "0"),
            ("MODIFY", "0"),
            ("DELETE", "2"),
            ("DELETEALL", "3"),
        ] {
            b = b.constant(name, Primitive::Int32, value);
        }
        b.nested::<Header>("header")
            .field("ns", Primitive::String)
            .field("id", Primitive::Int32)
            .field("type", Primitive::Int32)
            .field("action", Primitive::Int32)
            .nested::<Pose>("pose")
            .nested::<Vector3>("scale")
            .nested::<ColorRGBA>("color")
            .nested::<Duration>("lifetime")
            .field("frame_locked", Primitive::Bool)
            .nested_sequence::<Point>("points")
            .nested_sequence::<ColorRGBA>("colors")
            .field("texture_resource", Primitive::String)
            .nested::<CompressedImage>("texture")
            .nested_sequence::<UVCoordinate>("uv_coordinates")
            .field("text", Primitive::String)
            .field("mesh_resource", Primitive::String)
            .nested::<MeshFile>("mesh_file")
            .field("mesh_use_embedded_materials", Primitive::Bool)
            .build()
    }

    fn encoded_len_hint(&self) -> usize {
        320 + self.header.frame_id.len()
            + self.ns.len()
            + 24 * self.points.len()
            + 16 * self.colors.len()
            + self.texture_resource.len()
            + self.texture.encoded_len_hint()
            + 8 * self.uv_coordinates.len()
            + self.text.len()
            + self.mesh_resource.len()
            + self.mesh_file.encoded_len_hint()
    }
}

/// `visualization_msgs/msg/MarkerArray`: markers published together.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MarkerArray {
    /// The markers.
    pub markers: Vec<Marker>,
}

impl RosMessage for MarkerArray {
    const NAME: &'static str = "visualization_msgs/msg/MarkerArray";

    fn write(&self, w: &mut CdrWriter) {
        write_sequence(w, &self.markers);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            markers: read_sequence(r)?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .nested_sequence::<Marker>("markers")
            .build()
    }

    fn encoded_len_hint(&self) -> usize {
        8 + self
            .markers
            .iter()
            .map(RosMessage::encoded_len_hint)
            .sum::<usize>()
    }
}
