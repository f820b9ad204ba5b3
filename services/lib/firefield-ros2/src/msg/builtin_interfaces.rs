//! `builtin_interfaces`: time and duration.

use super::{Primitive, RosMessage, TypeDescription};
use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// `builtin_interfaces/msg/Time`: a point in time, seconds and nanoseconds since the epoch of
/// the clock that stamped it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds within the second, `0..1_000_000_000`.
    pub nanosec: u32,
}

impl Time {
    /// The time `stamp_ns` nanoseconds after the epoch; `None` past the year 2038 (`sec` is an
    /// `int32` in ROS 2).
    #[must_use]
    pub fn from_ns(stamp_ns: u64) -> Option<Self> {
        let sec = i32::try_from(stamp_ns / 1_000_000_000).ok()?;
        let nanosec = (stamp_ns % 1_000_000_000) as u32;
        Some(Self { sec, nanosec })
    }

    /// Nanoseconds since the epoch; `None` before it (negative `sec`).
    #[must_use]
    pub fn to_ns(self) -> Option<u64> {
        let sec = u64::try_from(self.sec).ok()?;
        sec.checked_mul(1_000_000_000)?
            .checked_add(u64::from(self.nanosec))
    }
}

impl RosMessage for Time {
    const NAME: &'static str = "builtin_interfaces/msg/Time";

    fn write(&self, w: &mut CdrWriter) {
        w.write_i32(self.sec);
        w.write_u32(self.nanosec);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            sec: r.read_i32()?,
            nanosec: r.read_u32()?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .field("sec", Primitive::Int32)
            .field("nanosec", Primitive::UInt32)
            .build()
    }
}

/// `builtin_interfaces/msg/Duration`: a span of time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Duration {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds added to `sec`, `0..1_000_000_000`.
    pub nanosec: u32,
}

impl RosMessage for Duration {
    const NAME: &'static str = "builtin_interfaces/msg/Duration";

    fn write(&self, w: &mut CdrWriter) {
        w.write_i32(self.sec);
        w.write_u32(self.nanosec);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Self {
            sec: r.read_i32()?,
            nanosec: r.read_u32()?,
        })
    }

    fn description() -> TypeDescription {
        TypeDescription::builder(Self::NAME)
            .field("sec", Primitive::Int32)
            .field("nanosec", Primitive::UInt32)
            .build()
    }
}
