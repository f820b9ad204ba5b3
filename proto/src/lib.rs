//! firefield's wire contract (docs/protocol.md): the Zenoh key layout ([`keys`]), the messages
//! ([`msg`]), and the only encode / decode pair ([`codec`]). No Zenoh, no async: any service,
//! tool or test links this crate to speak the bus.
//!
//! - Keys: `firefield/{robot_id}/{group}/{name}`, built only by [`keys`] from a validated
//!   [`RobotId`].
//! - Payloads: CBOR maps with snake_case keys and units in the names; `stamp_ns`,
//!   `frame_id`, `robot_id` at the top level of every map; bulk arrays as little-endian CBOR
//!   byte strings ([`bulk`]).
//! - Decoding always validates ([`Validate`]): finite floats, unit quaternions, bulk data
//!   consistent with its dimensions, sizes within [`Limits`].

#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used))]

pub mod bulk;
pub mod codec;
mod error;
pub mod keys;
mod lenient;
pub mod msg;
mod robot_id;
pub mod updates;
mod validate;

pub use codec::{ENCODING, decode, decode_with_limits, encode};
pub use error::ProtoError;
pub use robot_id::RobotId;
pub use validate::{Limits, Validate};

/// A payload type of the bus: serialisable, decodable, validated, stamped.
pub trait Message:
    serde::Serialize + serde::de::DeserializeOwned + Validate + msg::Stamped
{
}

impl<T> Message for T where
    T: serde::Serialize + serde::de::DeserializeOwned + Validate + msg::Stamped
{
}
