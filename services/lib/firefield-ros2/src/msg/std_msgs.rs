//! `std_msgs`: the header every stamped message carries, and a colour.

use super::builtin_interfaces::Time;
use super::{Primitive, RosMessage, TypeDescription};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `std_msgs/msg/Header`: when and in which frame a message's data was taken.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default)]
pub struct Header {
    /// Acquisition time.
    pub stamp: Time,
    /// The coordinate frame of the data.
    pub frame_id: String,
}

impl RosMessage for Header {
    const NAME: &'static str = "std_msgs/msg/Header";

    fn write(&self, w: &mut CdrWriter) {
        self.stamp.write(w);
        w.write_string(&self.frame_id);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            stamp: Time::read(r)?,
            frame_id: r.read_string()?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .nested::<Time>("stamp")
            .field("frame_id", Primitive::String)
            .build()
    }

    fn encoded_len_hint(&self) -> usize {
        16 + self.frame_id.len()
    }
}

/// `std_msgs/msg/ColorRGBA`: a colour, each channel in `0..=1`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ColorRGBA {
    /// Red.
    pub r: f32,
    /// Green.
    pub g: f32,
    /// Blue.
    pub b: f32,
    /// Opacity (0 is invisible).
    pub a: f32,
}

impl RosMessage for ColorRGBA {
    const NAME: &'static str = "std_msgs/msg/ColorRGBA";

    fn write(&self, w: &mut CdrWriter) {
        w.write_f32(self.r);
        w.write_f32(self.g);
        w.write_f32(self.b);
        w.write_f32(self.a);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            r: r.read_f32()?,
            g: r.read_f32()?,
            b: r.read_f32()?,
            a: r.read_f32()?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .field("r", Primitive::Float32)
            .field("g", Primitive::Float32)
            .field("b", Primitive::Float32)
            .field("a", Primitive::Float32)
            .build()
    }
}
