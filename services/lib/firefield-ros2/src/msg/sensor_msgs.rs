//! `sensor_msgs`: images, camera calibration, point clouds.

use super::std_msgs::Header;
use super::{Primitive, RosMessage, TypeDescription, read_sequence, write_sequence};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// The `Image::encoding` names firefield uses (sensor_msgs/image_encodings.hpp).
pub mod image_encodings {
    /// One `float32` channel (a radiometric thermal image, a depth image in metres).
    pub const TYPE_32FC1: &str = "32FC1";
    /// One `uint16` channel (a depth image in millimetres, raw thermal counts).
    pub const TYPE_16UC1: &str = "16UC1";
    /// One `uint8` channel.
    pub const MONO8: &str = "mono8";
    /// One `uint16` channel.
    pub const MONO16: &str = "mono16";
    /// Three `uint8` channels, red first.
    pub const RGB8: &str = "rgb8";
    /// Three `uint8` channels, blue first.
    pub const BGR8: &str = "bgr8";
}

/// The `CameraInfo::distortion_model` names (sensor_msgs/distortion_models.hpp).
pub mod distortion_models {
    /// Brown-Conrady: `d` = k1, k2, t1, t2, k3.
    pub const PLUMB_BOB: &str = "plumb_bob";
    /// `d` = k1, k2, t1, t2, k3, k4, k5, k6.
    pub const RATIONAL_POLYNOMIAL: &str = "rational_polynomial";
    /// Fisheye (Kannala-Brandt): `d` = k1, k2, k3, k4.
    pub const EQUIDISTANT: &str = "equidistant";
}

/// `sensor_msgs/msg/Image`: an uncompressed image, row after row.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default)]
pub struct Image {
    /// Acquisition time; the frame is the camera's optical frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel layout ([`image_encodings`]).
    pub encoding: String,
    /// 1 if multi-byte channels are big-endian (a `uint8` in the .msg, not a bool).
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// `step * height` bytes.
    pub data: Vec<u8>,
}

impl RosMessage for Image {
    const NAME: &'static str = "sensor_msgs/msg/Image";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write_u32(self.height);
        w.write_u32(self.width);
        w.write_string(&self.encoding);
        w.write_u8(self.is_bigendian);
        w.write_u32(self.step);
        w.write_byte_sequence(&self.data);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            height: r.read_u32()?,
            width: r.read_u32()?,
            encoding: r.read_string()?,
            is_bigendian: r.read_u8()?,
            step: r.read_u32()?,
            data: r.read_byte_sequence()?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .nested::<Header>("header")
            .field("height", Primitive::UInt32)
            .field("width", Primitive::UInt32)
            .field("encoding", Primitive::String)
            .field("is_bigendian", Primitive::UInt8)
            .field("step", Primitive::UInt32)
            .sequence("data", Primitive::UInt8)
            .build()
    }

    fn encoded_len_hint(&self) -> usize {
        64 + self.header.frame_id.len() + self.encoding.len() + self.data.len()
    }
}

/// `sensor_msgs/msg/RegionOfInterest`: a window of an image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct RegionOfInterest {
    /// Leftmost column.
    pub x_offset: u32,
    /// Topmost row.
    pub y_offset: u32,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Whether the window is of the rectified image.
    pub do_rectify: bool,
}

impl RosMessage for RegionOfInterest {
    const NAME: &'static str = "sensor_msgs/msg/RegionOfInterest";

    fn write(&self, w: &mut CdrWriter) {
        w.write_u32(self.x_offset);
        w.write_u32(self.y_offset);
        w.write_u32(self.height);
        w.write_u32(self.width);
        w.write_bool(self.do_rectify);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            x_offset: r.read_u32()?,
            y_offset: r.read_u32()?,
            height: r.read_u32()?,
            width: r.read_u32()?,
            do_rectify: r.read_bool()?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .field("x_offset", Primitive::UInt32)
            .field("y_offset", Primitive::UInt32)
            .field("height", Primitive::UInt32)
            .field("width", Primitive::UInt32)
            .field("do_rectify", Primitive::Bool)
            .build()
    }
}

/// `sensor_msgs/msg/CameraInfo`: a camera's calibration. Matrices are row-major.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CameraInfo {
    /// Stamp and the camera's optical frame.
    pub header: Header,
    /// Rows of the calibrated image.
    pub height: u32,
    /// Columns of the calibrated image.
    pub width: u32,
    /// [`distortion_models`].
    pub distortion_model: String,
    /// Distortion coefficients, as many as the model takes.
    pub d: Vec<f64>,
    /// Intrinsic matrix of the raw image, 3x3: fx 0 cx, 0 fy cy, 0 0 1.
    pub k: [f64; 9],
    /// Rectification rotation, 3x3 (stereo; identity for a monocular camera).
    pub r: [f64; 9],
    /// Projection matrix of the rectified image, 3x4.
    pub p: [f64; 12],
    /// Horizontal binning (0 or 1: none).
    pub binning_x: u32,
    /// Vertical binning (0 or 1: none).
    pub binning_y: u32,
    /// The calibrated window (all zeros: the full image).
    pub roi: RegionOfInterest,
}

impl RosMessage for CameraInfo {
    const NAME: &'static str = "sensor_msgs/msg/CameraInfo";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write_u32(self.height);
        w.write_u32(self.width);
        w.write_string(&self.distortion_model);
        w.write_f64_sequence(&self.d);
        w.write_f64_array(&self.k);
        w.write_f64_array(&self.r);
        w.write_f64_array(&self.p);
        w.write_u32(self.binning_x);
        w.write_u32(self.binning_y);
        self.roi.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            height: r.read_u32()?,
            width: r.read_u32()?,
            distortion_model: r.read_string()?,
            d: r.read_f64_sequence()?,
            k: r.read_f64_array()?,
            r: r.read_f64_array()?,
            p: r.read_f64_array()?,
            binning_x: r.read_u32()?,
            binning_y: r.read_u32()?,
            roi: RegionOfInterest::read(r)?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .nested::<Header>("header")
            .field("height", Primitive::UInt32)
            .field("width", Primitive::UInt32)
            .field("distortion_model", Primitive::String)
            .sequence("d", Primitive::Float64)
            .array("k", Primitive::Float64, 9)
            .array("r", Primitive::Float64, 9)
            .array("p", Primitive::Float64, 12)
            .field("binning_x", Primitive::UInt32)
            .field("binning_y", Primitive::UInt32)
            .nested::<RegionOfInterest>("roi")
            .build()
    }

    fn encoded_len_hint(&self) -> usize {
        300 + self.header.frame_id.len() + self.distortion_model.len() + 8 * self.d.len()
    }
}

/// `sensor_msgs/msg/PointField`: where one channel of a [`PointCloud2`]'s points is.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default)]
pub struct PointField {
    /// Channel name (`x`, `y`, `z`, `intensity`, `rgb`).
    pub name: String,
    /// Byte offset within a point.
    pub offset: u32,
    /// [`PointField::INT8`] .. [`PointField::FLOAT64`].
    pub datatype: u8,
    /// Values per point in this channel.
    pub count: u32,
}

impl PointField {
    /// `int8`.
    pub const INT8: u8 = 1;
    /// `uint8`.
    pub const UINT8: u8 = 2;
    /// `int16`.
    pub const INT16: u8 = 3;
    /// `uint16`.
    pub const UINT16: u8 = 4;
    /// `int32`.
    pub const INT32: u8 = 5;
    /// `uint32`.
    pub const UINT32: u8 = 6;
    /// `float32`.
    pub const FLOAT32: u8 = 7;
    /// `float64`.
    pub const FLOAT64: u8 = 8;
}

impl RosMessage for PointField {
    const NAME: &'static str = "sensor_msgs/msg/PointField";

    fn write(&self, w: &mut CdrWriter) {
        w.write_string(&self.name);
        w.write_u32(self.offset);
        w.write_u8(self.datatype);
        w.write_u32(self.count);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            name: r.read_string()?,
            offset: r.read_u32()?,
            datatype: r.read_u8()?,
            count: r.read_u32()?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .constant("INT8", Primitive::UInt8, "1")
            .constant("UINT8", Primitive::UInt8, "2")
            .constant("INT16", Primitive::UInt8, "3")
            .constant("UINT16", Primitive::UInt8, "4")
            .constant("INT32", Primitive::UInt8, "5")
            .constant("UINT32", Primitive::UInt8, "6")
            .constant("FLOAT32", Primitive::UInt8, "7")
            .constant("FLOAT64", Primitive::UInt8, "8")
            .field("name", Primitive::String)
            .field("offset", Primitive::UInt32)
            .field("datatype", Primitive::UInt8)
            .field("count", Primitive::UInt32)
            .build()
    }
}

/// `sensor_msgs/msg/PointCloud2`: points as rows of `point_step`-byte records laid out by
/// `fields`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default)]
pub struct PointCloud2 {
    /// Stamp and the frame the points are in.
    pub header: Header,
    /// Rows (1 for an unordered cloud).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// The channels of a point.
    pub fields: Vec<PointField>,
    /// Whether multi-byte values are big-endian (a bool here, unlike `Image`'s).
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// `row_step * height` bytes.
    pub data: Vec<u8>,
    /// True if no point is invalid (NaN).
    pub is_dense: bool,
}

impl RosMessage for PointCloud2 {
    const NAME: &'static str = "sensor_msgs/msg/PointCloud2";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write_u32(self.height);
        w.write_u32(self.width);
        write_sequence(w, &self.fields);
        w.write_bool(self.is_bigendian);
        w.write_u32(self.point_step);
        w.write_u32(self.row_step);
        w.write_byte_sequence(&self.data);
        w.write_bool(self.is_dense);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            height: r.read_u32()?,
            width: r.read_u32()?,
            fields: read_sequence(r)?,
            is_bigendian: r.read_bool()?,
            point_step: r.read_u32()?,
            row_step: r.read_u32()?,
            data: r.read_byte_sequence()?,
            is_dense: r.read_bool()?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .nested::<Header>("header")
            .field("height", Primitive::UInt32)
            .field("width", Primitive::UInt32)
            .nested_sequence::<PointField>("fields")
            .field("is_bigendian", Primitive::Bool)
            .field("point_step", Primitive::UInt32)
            .field("row_step", Primitive::UInt32)
            .sequence("data", Primitive::UInt8)
            .field("is_dense", Primitive::Bool)
            .build()
    }

    fn encoded_len_hint(&self) -> usize {
        let fields: usize = self.fields.iter().map(|f| 24 + f.name.len()).sum();
        64 + self.header.frame_id.len() + fields + self.data.len()
    }
}

/// `sensor_msgs/msg/CompressedImage`: an encoded image (`format` "jpeg", "png", ...).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default)]
pub struct CompressedImage {
    /// Acquisition time and the camera's optical frame.
    pub header: Header,
    /// The codec, e.g. "jpeg" or "png" (image_transport writes "rgb8; jpeg compressed bgr8").
    pub format: String,
    /// The encoded bytes.
    pub data: Vec<u8>,
}

impl RosMessage for CompressedImage {
    const NAME: &'static str = "sensor_msgs/msg/CompressedImage";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        w.write_string(&self.format);
        w.write_byte_sequence(&self.data);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            format: r.read_string()?,
            data: r.read_byte_sequence()?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .nested::<Header>("header")
            .field("format", Primitive::String)
            .sequence("data", Primitive::UInt8)
            .build()
    }

    fn encoded_len_hint(&self) -> usize {
        32 + self.header.frame_id.len() + self.format.len() + self.data.len()
    }
}
