//! rmw_zenoh_cpp's conventions (ROS 2 Jazzy, rmw_zenoh 0.2.4 and later), as pure functions and
//! types: the data key expression of a topic, the liveliness tokens that put nodes, publishers,
//! subscriptions, services and clients in the ROS graph, their QoS chunk, the entity GID and the
//! attachment carried by every published sample. Nothing here opens a session: the bus declares
//! what these functions build.
//!
//! ```
//! use firefield_ros2::rmw::{Entity, EntityKind, NodeName, Qos};
//! let hash = format!("RIHS01_{}", "ab".repeat(32));
//! let node = NodeName::new(0, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "/", "/", "firefield")?;
//! assert_eq!(
//!     node.token(),
//!     "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/firefield"
//! );
//! let occupancy = Entity::new(
//!     &node,
//!     EntityKind::Publisher,
//!     1,
//!     "/firefield/occupancy",
//!     "nav_msgs::msg::dds_::OccupancyGrid_",
//!     &hash,
//!     Qos::map(),
//! )?;
//! assert_eq!(
//!     occupancy.topic_key(),
//!     format!("0/firefield/occupancy/nav_msgs::msg::dds_::OccupancyGrid_/{hash}")
//! );
//! assert_eq!(
//!     occupancy.token(),
//!     format!(
//!         "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/1/MP/%/%/firefield/\
//!          %firefield%occupancy/nav_msgs::msg::dds_::OccupancyGrid_/{hash}/:1:,1:,:,:,,"
//!     )
//! );
//! # Ok::<(), firefield_ros2::rmw::RmwError>(())
//! ```
//!
//! The layouts, from rmw_zenoh_cpp's `liveliness_utils.cpp`, `attachment_helpers.cpp` and
//! `qos.cpp`:
//!
//! - data key: `<domain>/<topic without its leading and trailing '/'>/<dds type>/<type hash>`;
//! - node token: `@ros2_lv/<domain>/<zid>/<node id>/<node id>/NN/<enclave>/<namespace>/<node>`;
//! - entity token: `@ros2_lv/<domain>/<zid>/<node id>/<entity id>/<MP|MS|SS|SC>/<enclave>/`
//!   `<namespace>/<node>/<topic>/<dds type>/<type hash>/<qos>`, every '/' inside a name
//!   written '%' (the root namespace "/" is "%");
//! - GID: XXH3-128 of the entity's whole token, low 64 bits then high 64 bits, each
//!   little-endian;
//! - attachment: zenoh-ext serialization of (i64 sequence number, i64 source timestamp in ns,
//!   the 16-byte GID as a sequence), 33 bytes.

mod attachment;
mod entity;
mod names;
mod qos;

pub use attachment::{ATTACHMENT_LEN, Attachment, AttachmentError, AttachmentSequence};
pub use entity::{Entity, EntityKind, LivelinessToken, NodeName};
pub use names::{demangle, gid_of, liveliness_key_all, mangle, topic_key, topic_key_any_hash};
pub use qos::{Durability, History, Liveliness, Qos, Reliability, RmwDuration};

/// First chunk of every liveliness token of rmw_zenoh_cpp.
pub const ADMIN_SPACE: &str = "@ros2_lv";

/// Length of an entity GID (`RMW_GID_STORAGE_SIZE` in Jazzy).
pub const GID_LEN: usize = 16;

/// An entity GID: what `rmw_gid_t` carries for rmw_zenoh_cpp (see [`gid_of`]).
pub type Gid = [u8; GID_LEN];

/// A name, key or token that rmw_zenoh_cpp would not produce or accept.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RmwError {
    /// A ROS name (topic, namespace, node, enclave), a session id, a type name or a type hash
    /// that cannot go into a key expression or is not a valid ROS name.
    #[error("invalid {what} {name:?}: {reason}")]
    InvalidName {
        /// Which kind of name ("topic name", "node name", ...).
        what: &'static str,
        /// The name as given.
        name: String,
        /// The rule it breaks.
        reason: String,
    },
    /// A QoS chunk that does not follow `qos_to_keyexpr`'s layout.
    #[error("invalid QoS key expression {keyexpr:?}: {reason}")]
    Qos {
        /// The chunk as given.
        keyexpr: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A liveliness token that does not follow rmw_zenoh_cpp's layout.
    #[error("invalid liveliness token {token:?}: {reason}")]
    Token {
        /// The token as given.
        token: String,
        /// What is wrong with it.
        reason: String,
    },
}
