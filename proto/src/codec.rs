//! The only encode / decode pair of firefield: serde ↔ CBOR (RFC 8949).
//!
//! ```
//! use firefield_proto::{codec, msg, RobotId};
//! let spot = RobotId::new("spot1")?;
//! let pose = msg::Pose::new(msg::Header::map(1_700_000_000_000_000_000, &spot), 1.0, 2.0, 0.0, 0.5);
//! let bytes = codec::encode(&pose)?;
//! let back: msg::Pose = codec::decode(&bytes)?;
//! assert_eq!(back, pose);
//! # Ok::<(), firefield_proto::ProtoError>(())
//! ```

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::{Limits, ProtoError, Validate};

/// The Zenoh encoding of every firefield payload.
pub const ENCODING: &str = "application/cbor";

/// Deepest nesting the decoder follows. Our messages nest 4 levels; unknown extra fields may
/// nest somewhat deeper, but not enough to exhaust a thread's stack.
const MAX_DEPTH: usize = 32;

/// Serialises `msg` as a CBOR map (definite lengths, shortest lossless float widths, so the
/// same message always gives the same bytes).
pub fn encode<T: Serialize>(msg: &T) -> Result<Vec<u8>, ProtoError> {
    let mut bytes = Vec::new();
    ciborium::into_writer(msg, &mut bytes).map_err(|e| ProtoError::Encode(e.to_string()))?;
    Ok(bytes)
}

/// Decodes one message and validates it, with [`Limits::DEFAULT`].
pub fn decode<T: DeserializeOwned + Validate>(bytes: &[u8]) -> Result<T, ProtoError> {
    decode_with_limits(bytes, &Limits::DEFAULT)
}

/// Decodes one message and validates it against `limits`.
///
/// Refuses, before decoding anything, a payload longer than `limits.max_message_bytes`; then
/// refuses bytes that are not exactly one CBOR item of the expected shape, then anything
/// [`Validate::validate_with`] refuses.
pub fn decode_with_limits<T: DeserializeOwned + Validate>(
    bytes: &[u8],
    limits: &Limits,
) -> Result<T, ProtoError> {
    if bytes.len() > limits.max_message_bytes {
        return Err(ProtoError::TooLarge {
            size: bytes.len(),
            limit: limits.max_message_bytes,
        });
    }
    let mut rest = bytes;
    let msg: T = ciborium::de::from_reader_with_recursion_limit(&mut rest, MAX_DEPTH)
        .map_err(|e| ProtoError::Decode(describe(&e)))?;
    if !rest.is_empty() {
        return Err(ProtoError::TrailingBytes(rest.len()));
    }
    msg.validate_with(limits)?;
    Ok(msg)
}

fn describe<E: std::fmt::Debug>(e: &ciborium::de::Error<E>) -> String {
    use ciborium::de::Error;
    match e {
        Error::Io(e) => format!("truncated or unreadable payload ({e:?})"),
        Error::Syntax(offset) => format!("invalid CBOR at byte {offset}"),
        Error::Semantic(Some(offset), msg) => format!("{msg} (at byte {offset})"),
        Error::Semantic(None, msg) => msg.clone(),
        Error::RecursionLimitExceeded => format!("nested deeper than {MAX_DEPTH} levels"),
    }
}
