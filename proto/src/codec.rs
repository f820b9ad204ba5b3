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
///
/// The message is serialised twice: once to count its bytes, then into a buffer of exactly
/// that size. A grid's cells are one byte string, so counting costs next to nothing, and a
/// 16 MB heat-flux grid no longer grows its buffer by doubling to 32 MB while it is written.
pub fn encode<T: Serialize>(msg: &T) -> Result<Vec<u8>, ProtoError> {
    let error = |e: ciborium::ser::Error<std::io::Error>| ProtoError::Encode(e.to_string());
    let mut count = Count(0);
    ciborium::into_writer(msg, &mut count).map_err(error)?;
    let mut bytes = Vec::with_capacity(count.0);
    ciborium::into_writer(msg, &mut bytes).map_err(error)?;
    Ok(bytes)
}

/// A writer that only counts what it is given.
struct Count(usize);

impl std::io::Write for Count {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0 += buf.len();
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_large_message_is_encoded_into_a_buffer_of_its_own_size() {
        // A 16 MB byte string, as a 2000 × 2000 heat-flux grid's cells.
        let cells = serde_bytes::ByteBuf::from(vec![7u8; 16_000_000]);
        let bytes = encode(&cells).unwrap();
        assert_eq!(bytes.len(), 16_000_005, "a 5-byte CBOR head and the cells");
        assert_eq!(
            bytes.capacity(),
            bytes.len(),
            "no room left over from growing"
        );
        let back: serde_bytes::ByteBuf = ciborium::from_reader(bytes.as_slice()).unwrap();
        assert_eq!(back, cells);
    }
}
