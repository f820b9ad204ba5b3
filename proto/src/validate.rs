//! [`Validate`]: what a decoded message must satisfy before it enters a service, and the
//! [`Limits`] that bound it.

use crate::{ProtoError, RobotId};

/// Bounds applied by [`crate::codec::decode_with_limits`] and [`Validate::validate_with`].
///
/// The defaults ([`Limits::DEFAULT`]) fit every message of a 20 m × 20 m mission with room to
/// spare and keep a hostile payload from making a service allocate gigabytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Largest payload accepted by the decoder, checked before decoding (default 256 MiB).
    pub max_message_bytes: usize,
    /// Largest `width × height` of a grid or an image (default 16 Mi cells, i.e. 4096²).
    pub max_cells: u64,
    /// Largest point count of a point cloud (default 50 M).
    pub max_points: u64,
    /// Longest list (clusters, fires, path poses; default 16 Mi items).
    pub max_items: usize,
    /// Longest `frame_id` or `goal_id`, in characters (default 128).
    pub max_id_chars: usize,
    /// Longest free text (`message`, `reason`), in characters (default 4096).
    pub max_text_chars: usize,
}

impl Limits {
    /// The default limits.
    pub const DEFAULT: Self = Self {
        max_message_bytes: 256 * 1024 * 1024,
        max_cells: 16 * 1024 * 1024,
        max_points: 50_000_000,
        max_items: 16 * 1024 * 1024,
        max_id_chars: 128,
        max_text_chars: 4096,
    };
}

impl Default for Limits {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Invariants of a message that serde's types cannot express: finite floats, unit
/// quaternions, bulk data consistent with its dimensions, bounded sizes, valid ids.
///
/// [`crate::codec::decode`] runs it on every decoded message; senders may run it before
/// publishing.
pub trait Validate {
    /// Checks the message against `limits`.
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError>;

    /// Checks the message against [`Limits::DEFAULT`].
    fn validate(&self) -> Result<(), ProtoError> {
        self.validate_with(&Limits::DEFAULT)
    }
}

// ---- helpers shared by the message modules ------------------------------------------------

pub(crate) fn finite(field: &str, value: f64) -> Result<(), ProtoError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ProtoError::NotFinite {
            field: field.to_owned(),
            value,
        })
    }
}

pub(crate) fn finite_all(field: &str, values: &[f64]) -> Result<(), ProtoError> {
    for (i, &value) in values.iter().enumerate() {
        finite(&format!("[{i}]"), value).map_err(|e| e.at(field))?;
    }
    Ok(())
}

pub(crate) fn out_of_range(field: &str, value: f64, expected: &str) -> ProtoError {
    ProtoError::OutOfRange {
        field: field.to_owned(),
        value: value.to_string(),
        expected: expected.to_owned(),
    }
}

/// Finite and `> 0`.
pub(crate) fn positive(field: &str, value: f64) -> Result<(), ProtoError> {
    finite(field, value)?;
    if value > 0.0 {
        Ok(())
    } else {
        Err(out_of_range(field, value, "a value > 0"))
    }
}

/// Finite and `≥ 0`.
pub(crate) fn non_negative(field: &str, value: f64) -> Result<(), ProtoError> {
    finite(field, value)?;
    if value >= 0.0 {
        Ok(())
    } else {
        Err(out_of_range(field, value, "a value ≥ 0"))
    }
}

fn chars(field: &str, s: &str, max: usize) -> Result<(), ProtoError> {
    // Cheap pre-check: a string of at most `max` bytes has at most `max` characters.
    if s.len() <= max {
        return Ok(());
    }
    let len = s.chars().count();
    if len <= max {
        Ok(())
    } else {
        Err(ProtoError::OverLimit {
            field: field.to_owned(),
            len: len as u64,
            max: max as u64,
            unit: "characters",
        })
    }
}

/// An identifier (`frame_id`, `goal_id`): at most `max_id_chars`.
pub(crate) fn id(field: &str, s: &str, limits: &Limits) -> Result<(), ProtoError> {
    chars(field, s, limits.max_id_chars)
}

/// A non-empty identifier.
pub(crate) fn non_empty_id(field: &str, s: &str, limits: &Limits) -> Result<(), ProtoError> {
    if s.is_empty() {
        return Err(ProtoError::Invalid {
            field: field.to_owned(),
            reason: "must not be empty".to_owned(),
        });
    }
    id(field, s, limits)
}

/// Free text: at most `max_text_chars`.
pub(crate) fn text(field: &str, s: &str, limits: &Limits) -> Result<(), ProtoError> {
    chars(field, s, limits.max_text_chars)
}

/// A list of at most `max_items`.
pub(crate) fn items(field: &str, len: usize, limits: &Limits) -> Result<(), ProtoError> {
    if len <= limits.max_items {
        Ok(())
    } else {
        Err(ProtoError::OverLimit {
            field: field.to_owned(),
            len: len as u64,
            max: limits.max_items as u64,
            unit: "items",
        })
    }
}

/// The three header fields every message carries.
pub(crate) fn header(frame_id: &str, robot_id: &str, limits: &Limits) -> Result<(), ProtoError> {
    RobotId::check(robot_id)?;
    id("frame_id", frame_id, limits)
}

/// Non-zero dimensions whose product is at most `max_cells`; returns the product.
pub(crate) fn dims(
    what: &'static str,
    width: u32,
    height: u32,
    max_cells: u64,
) -> Result<u64, ProtoError> {
    let refuse = |reason: String| ProtoError::Dimensions {
        what,
        width: u64::from(width),
        height: u64::from(height),
        reason,
    };
    if width == 0 || height == 0 {
        return Err(refuse("dimensions must be non-zero".to_owned()));
    }
    let cells = u64::from(width) * u64::from(height);
    if cells > max_cells {
        return Err(refuse(format!(
            "{cells} cells, over the limit of {max_cells}"
        )));
    }
    Ok(cells)
}

/// `actual == cells × element_bytes`, else a [`ProtoError::DataLength`] naming `layout`.
pub(crate) fn data_len(
    what: &'static str,
    actual: usize,
    cells: u64,
    element_bytes: u64,
    layout: impl FnOnce() -> String,
) -> Result<(), ProtoError> {
    let expected = cells.saturating_mul(element_bytes);
    if actual as u64 == expected {
        Ok(())
    } else {
        Err(ProtoError::DataLength {
            what,
            actual,
            expected,
            layout: layout(),
        })
    }
}

/// Every little-endian f32 of `bytes` is finite (`bytes.len()` is a multiple of 4, checked
/// by the caller; a trailing partial value is ignored).
pub(crate) fn f32_le_finite(field: &str, bytes: &[u8]) -> Result<(), ProtoError> {
    for (i, value) in crate::bulk::f32_le(bytes).enumerate() {
        if !value.is_finite() {
            return Err(ProtoError::NotFinite {
                field: format!("{field}[{i}]"),
                value: f64::from(value),
            });
        }
    }
    Ok(())
}

/// The ids of a list are unique.
pub(crate) fn unique_ids(field: &str, ids: impl Iterator<Item = u32>) -> Result<(), ProtoError> {
    let mut ids: Vec<u32> = ids.collect();
    ids.sort_unstable();
    match ids.windows(2).find(|w| w[0] == w[1]) {
        None => Ok(()),
        Some(w) => Err(ProtoError::Invalid {
            field: field.to_owned(),
            reason: format!("id {} appears more than once", w[0]),
        }),
    }
}
