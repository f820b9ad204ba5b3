//! The ROS 2 (Jazzy) message types firefield speaks, as plain structs with the .msg files'
//! fields in their order, each with its CDR codec ([`RosMessage`]) and its REP-2011 type
//! description, from which the RIHS01 type hash ([`type_hash`]) and the MCAP `ros2msg` schema
//! ([`ros2msg_schema`]) are computed.
//!
//! The codec is faithful, not validating: it reads what the bytes say (a NaN, an image whose
//! `data` does not match `step * height`). Checking values is the job of whoever turns a ROS
//! message into a firefield one.
//!
//! ```
//! use firefield_ros2::msg::{self, geometry_msgs::Point};
//!
//! let p = Point { x: 1.0, y: 2.0, z: 3.0 };
//! let bytes = msg::encode(&p)?;
//! assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
//! assert_eq!(msg::decode::<Point>(&bytes)?, p);
//! assert_eq!(
//!     msg::type_hash::<Point>(),
//!     "RIHS01_6963084842a9b04494d6b2941d11444708d892da2f4b09843b9c43f42a7f6881"
//! );
//! # Ok::<(), firefield_ros2::cdr::CdrError>(())
//! ```

pub mod builtin_interfaces;
mod description;
pub mod geometry_msgs;
pub mod nav_msgs;
pub mod sensor_msgs;
pub mod std_msgs;
pub mod tf2_msgs;
pub mod visualization_msgs;

pub use description::{
    Constant, ElementType, Field, FieldType, IndividualTypeDescription, Primitive, Shape,
    TypeDescription, TypeDescriptionBuilder,
};

use crate::cdr::{CdrError, CdrReader, CdrWriter};

/// A ROS 2 message type: its name, its CDR codec and its type description.
pub trait RosMessage: Sized {
    /// The ROS name, e.g. "sensor_msgs/msg/Image".
    const NAME: &'static str;

    /// Appends the message's fields (no encapsulation header) to `w`.
    fn write(&self, w: &mut CdrWriter);

    /// Reads the message's fields from `r`.
    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError>;

    /// The REP-2011 type description of this type (its fields) plus every type it references,
    /// used for the RIHS01 hash and for the ros2msg schema text.
    fn description() -> TypeDescription;

    /// Roughly how many bytes the message encodes to, so that [`encode`] allocates once (an
    /// image or a point cloud is megabytes). Only a hint.
    fn encoded_len_hint(&self) -> usize {
        64
    }
}

/// The CDR payload of `m`: the encapsulation header `00 01 00 00`, then its fields, unpadded
/// (as rmw_zenoh_cpp and rosbags write it).
///
/// Fails only for a string or sequence longer than `u32::MAX`, which CDR cannot express.
pub fn encode<M: RosMessage>(m: &M) -> Result<Vec<u8>, CdrError> {
    let mut w = CdrWriter::with_capacity(m.encoded_len_hint());
    m.write(&mut w);
    w.finish()
}

/// Reads a message from a CDR payload (header included). Bytes after the message (writers may
/// pad the payload to a multiple of 4) are ignored.
pub fn decode<M: RosMessage>(bytes: &[u8]) -> Result<M, CdrError> {
    let mut r = CdrReader::new(bytes)?;
    M::read(&mut r)
}

/// The RIHS01 type hash of `M` (REP-2011): `"RIHS01_"` and 64 lowercase hex digits, computed
/// from [`RosMessage::description`].
#[must_use]
pub fn type_hash<M: RosMessage>() -> String {
    M::description().rihs01()
}

/// The DDS type name that rmw_zenoh_cpp puts in key expressions and liveliness tokens:
/// `"sensor_msgs/msg/Image"` -> `"sensor_msgs::msg::dds_::Image_"`. `None` unless the name
/// has three non-empty parts of letters, digits and `_`.
///
/// ```
/// use firefield_ros2::msg::dds_type_name;
///
/// assert_eq!(
///     dds_type_name("tf2_msgs/msg/TFMessage").as_deref(),
///     Some("tf2_msgs::msg::dds_::TFMessage_")
/// );
/// assert_eq!(dds_type_name("sensor_msgs/Image"), None);
/// ```
#[must_use]
pub fn dds_type_name(ros_name: &str) -> Option<String> {
    let parts: Vec<&str> = ros_name.split('/').collect();
    let [package, kind, name] = parts.as_slice() else {
        return None;
    };
    let valid =
        |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_');
    (valid(package) && valid(kind) && valid(name))
        .then(|| format!("{package}::{kind}::dds_::{name}_"))
}

/// The MCAP `ros2msg` schema text of `M`, as rosbag2 writes it: its .msg text, then for every
/// type it depends on a line of 80 `=`, a line `MSG: pkg/Type` and that type's .msg text.
#[must_use]
pub fn ros2msg_schema<M: RosMessage>() -> String {
    M::description().ros2msg_schema()
}

/// Writes an unbounded sequence of messages: the count, then each element.
pub fn write_sequence<M: RosMessage>(w: &mut CdrWriter, items: &[M]) {
    w.write_sequence_len(items.len());
    for item in items {
        item.write(w);
    }
}

/// Reads an unbounded sequence of messages. The count is checked against the bytes left before
/// anything is allocated, and the reservation is capped by them too, so a hostile count costs
/// no more memory than the payload's size.
pub fn read_sequence<M: RosMessage>(r: &mut CdrReader<'_>) -> Result<Vec<M>, CdrError> {
    let count = r.read_sequence_len(1)?;
    let cap = count.min(r.remaining() / std::mem::size_of::<M>().max(1));
    let mut items = Vec::with_capacity(cap);
    for _ in 0..count {
        items.push(M::read(r)?);
    }
    Ok(items)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dds_names() {
        assert_eq!(
            dds_type_name("sensor_msgs/msg/Image").as_deref(),
            Some("sensor_msgs::msg::dds_::Image_")
        );
        assert_eq!(dds_type_name("a/msg/"), None);
        assert_eq!(dds_type_name("a/msg/B/C"), None);
        assert_eq!(dds_type_name("a b/msg/C"), None);
    }
}
