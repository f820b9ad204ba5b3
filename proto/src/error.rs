//! The one error type of the crate.

/// Why a key, an id or a message was refused.
///
/// Messages name the offending field with its path inside the message (`clusters[2].max[0]`,
/// `map_from_robot.rotation_xyzw`), so a log line is enough to find the bug in the sender.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ProtoError {
    /// A robot id that could be spliced into a key expression unsafely.
    #[error("invalid robot id {id:?}: {reason}")]
    InvalidRobotId {
        /// The refused id (truncated to 80 characters).
        id: String,
        /// What rule it breaks.
        reason: &'static str,
    },
    /// The payload is larger than [`crate::Limits::max_message_bytes`]; nothing was decoded.
    #[error("payload is {size} bytes, over the {limit}-byte limit")]
    TooLarge {
        /// Payload size in bytes.
        size: usize,
        /// The limit in bytes.
        limit: usize,
    },
    /// Serialising to CBOR failed.
    #[error("CBOR encoding failed: {0}")]
    Encode(String),
    /// The bytes are not CBOR, or not the CBOR map of the expected message.
    #[error("CBOR decoding failed: {0}")]
    Decode(String),
    /// The payload holds more than one CBOR item.
    #[error("{0} trailing bytes after the CBOR message")]
    TrailingBytes(usize),
    /// A NaN or infinite float.
    #[error("{field} is {value}, expected a finite number")]
    NotFinite {
        /// Path of the field inside the message.
        field: String,
        /// The value found.
        value: f64,
    },
    /// A value outside its allowed range.
    #[error("{field} is {value}, expected {expected}")]
    OutOfRange {
        /// Path of the field inside the message.
        field: String,
        /// The value found, formatted.
        value: String,
        /// The allowed range, in words.
        expected: String,
    },
    /// A quaternion whose norm is not 1 within 1e-3.
    #[error("{field} is not a unit quaternion (norm {norm}, expected 1 ± 1e-3)")]
    NotNormalised {
        /// Path of the field inside the message.
        field: String,
        /// Its Euclidean norm.
        norm: f64,
    },
    /// A string, list or point count over its limit.
    #[error("{field} has {len} {unit}, over the limit of {max}")]
    OverLimit {
        /// Path of the field inside the message.
        field: String,
        /// Its length.
        len: u64,
        /// The limit.
        max: u64,
        /// What is counted ("characters", "items", "points").
        unit: &'static str,
    },
    /// Grid or image dimensions that are zero or too large.
    #[error("{what} is {width} × {height}: {reason}")]
    Dimensions {
        /// "grid", "thermal image", ...
        what: &'static str,
        /// Width in cells or pixels.
        width: u64,
        /// Height in cells or pixels.
        height: u64,
        /// What is wrong with them.
        reason: String,
    },
    /// A bulk byte string whose length does not match the dimensions it claims.
    #[error("{what} data is {actual} bytes, expected {expected} for {layout}")]
    DataLength {
        /// "grid", "thermal image", "point cloud", ...
        what: &'static str,
        /// Bytes found.
        actual: usize,
        /// Bytes expected.
        expected: u64,
        /// The layout the expectation comes from, e.g. `200 × 200 occupancy_u8`.
        layout: String,
    },
    /// The data is in another encoding than the accessor reads.
    #[error("{what} has encoding {actual}, expected {expected}")]
    WrongEncoding {
        /// "grid", "point cloud", ...
        what: &'static str,
        /// The encoding found.
        actual: String,
        /// The encoding the accessor reads.
        expected: &'static str,
    },
    /// Any other inconsistency inside a message.
    #[error("{field}: {reason}")]
    Invalid {
        /// Path of the field inside the message.
        field: String,
        /// What is wrong.
        reason: String,
    },
}

impl ProtoError {
    /// Prefixes the field path of this error with `prefix` (`fx` becomes `intrinsics.fx`).
    #[must_use]
    pub fn at(mut self, prefix: &str) -> Self {
        match &mut self {
            Self::NotFinite { field, .. }
            | Self::OutOfRange { field, .. }
            | Self::NotNormalised { field, .. }
            | Self::OverLimit { field, .. }
            | Self::Invalid { field, .. } => {
                *field = if field.is_empty() {
                    prefix.to_owned()
                } else if field.starts_with('[') {
                    format!("{prefix}{field}")
                } else {
                    format!("{prefix}.{field}")
                };
            }
            _ => {}
        }
        self
    }
}
