//! `nav_msgs`: occupancy grids and paths.

use super::builtin_interfaces::Time;
use super::geometry_msgs::{Pose, PoseStamped};
use super::std_msgs::Header;
use super::{Primitive, RosMessage, TypeDescription, read_sequence, write_sequence};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `nav_msgs/msg/MapMetaData`: the geometry of an [`OccupancyGrid`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MapMetaData {
    /// When the map was loaded.
    pub map_load_time: Time,
    /// Cell side, metres.
    pub resolution: f32,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Pose of cell (0, 0)'s corner in the header's frame.
    pub origin: Pose,
}

impl RosMessage for MapMetaData {
    const NAME: &'static str = "nav_msgs/msg/MapMetaData";

    fn write(&self, w: &mut CdrWriter) {
        self.map_load_time.write(w);
        w.write_f32(self.resolution);
        w.write_u32(self.width);
        w.write_u32(self.height);
        self.origin.write(w);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            map_load_time: Time::read(r)?,
            resolution: r.read_f32()?,
            width: r.read_u32()?,
            height: r.read_u32()?,
            origin: Pose::read(r)?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .nested::<Time>("map_load_time")
            .field("resolution", Primitive::Float32)
            .field("width", Primitive::UInt32)
            .field("height", Primitive::UInt32)
            .nested::<Pose>("origin")
            .build()
    }
}

/// `nav_msgs/msg/OccupancyGrid`: a 2-D grid, row-major from (0, 0), each cell an occupancy
/// probability in percent, or -1 for unknown.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OccupancyGrid {
    /// Stamp and the map's frame.
    pub header: Header,
    /// Resolution, size and origin.
    pub info: MapMetaData,
    /// `width * height` cells: 0..=100, or -1 unknown.
    pub data: Vec<i8>,
}

impl OccupancyGrid {
    /// The value of a cell whose occupancy is unknown.
    pub const UNKNOWN: i8 = -1;
}

impl RosMessage for OccupancyGrid {
    const NAME: &'static str = "nav_msgs/msg/OccupancyGrid";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        self.info.write(w);
        w.write_i8_sequence(&self.data);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            info: MapMetaData::read(r)?,
            data: r.read_i8_sequence()?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .nested::<Header>("header")
            .nested::<MapMetaData>("info")
            .sequence("data", Primitive::Int8)
            .build()
    }

    fn encoded_len_hint(&self) -> usize {
        128 + self.header.frame_id.len() + self.data.len()
    }
}

/// `nav_msgs/msg/Path`: poses to follow, in order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Path {
    /// Stamp and the path's frame.
    pub header: Header,
    /// The poses.
    pub poses: Vec<PoseStamped>,
}

impl RosMessage for Path {
    const NAME: &'static str = "nav_msgs/msg/Path";

    fn write(&self, w: &mut CdrWriter) {
        self.header.write(w);
        write_sequence(w, &self.poses);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            header: Header::read(r)?,
            poses: read_sequence(r)?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .nested::<Header>("header")
            .nested_sequence::<PoseStamped>("poses")
            .build()
    }

    fn encoded_len_hint(&self) -> usize {
        32 + self.header.frame_id.len()
            + self
                .poses
                .iter()
                .map(|p| 80 + p.header.frame_id.len())
                .sum::<usize>()
    }
}
