//! Why a transform was not inserted or not found ([`TfError`]), and how its messages print
//! stamps and durations.

use std::fmt;

use super::MAX_FRAME_ID_LEN;

/// Why a transform was not inserted or not found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TfError {
    /// A frame id is empty (or "/").
    #[error("transform {parent:?} -> {child:?}: empty frame id")]
    EmptyFrame {
        /// The parent frame as given.
        parent: String,
        /// The child frame as given.
        child: String,
    },
    /// A frame id is longer than [`MAX_FRAME_ID_LEN`].
    #[error("frame id of {len} bytes (at most {MAX_FRAME_ID_LEN})")]
    FrameTooLong {
        /// Its length in bytes.
        len: usize,
    },
    /// The parent and the child are the same frame.
    #[error("transform {frame} -> {frame}: a frame cannot be its own parent")]
    SelfParent {
        /// The frame.
        frame: String,
    },
    /// The translation or the rotation has a NaN or an infinity.
    #[error("transform {parent} -> {child}: {what} {values:?} is not finite")]
    NonFinite {
        /// The parent frame.
        parent: String,
        /// The child frame.
        child: String,
        /// "translation" or "rotation".
        what: &'static str,
        /// The values as given.
        values: Vec<f64>,
    },
    /// The rotation is too far from a unit quaternion to be normalised.
    #[error(
        "transform {parent} -> {child}: rotation {rotation:?} (x, y, z, w) is not a unit \
         quaternion (|q|² = {norm2})"
    )]
    NotAUnitQuaternion {
        /// The parent frame.
        parent: String,
        /// The child frame.
        child: String,
        /// The quaternion as given.
        rotation: [f64; 4],
        /// Its squared norm.
        norm2: f64,
    },
    /// The transform would make the tree a cycle (`parent` is below `child`).
    #[error("transform {parent} -> {child} would close a cycle: {parent} is below {child}")]
    Cycle {
        /// The parent frame.
        parent: String,
        /// The child frame.
        child: String,
    },
    /// A dynamic sample older than the history the edge keeps.
    #[error(
        "transform {parent} -> {child} at {} s is older than the {} s kept before the newest \
         sample ({} s)",
        Seconds(*stamp_ns), Seconds::from(*history_ns), Seconds(*newest_ns)
    )]
    TooOld {
        /// The parent frame.
        parent: String,
        /// The child frame.
        child: String,
        /// The sample's stamp, ns.
        stamp_ns: i64,
        /// The edge's newest stamp, ns.
        newest_ns: i64,
        /// The history kept, ns.
        history_ns: u64,
    },
    /// The transform would add frames past `max_frames`.
    #[error("transform {parent} -> {child}: the buffer already holds {max} frames")]
    TooManyFrames {
        /// The parent frame.
        parent: String,
        /// The child frame.
        child: String,
        /// The bound.
        max: usize,
    },
    /// A looked-up frame is not in the buffer.
    #[error("unknown frame {0:?}")]
    UnknownFrame(String),
    /// The two frames are in different trees.
    #[error("frames {target_frame:?} and {source_frame:?} are not connected (no common ancestor)")]
    Disconnected {
        /// The target frame.
        target_frame: String,
        /// The source frame.
        source_frame: String,
    },
    /// A dynamic edge on the way has no sample near enough to the stamp.
    #[error(
        "no transform {parent} -> {child} at {} s: nearest sample is {} s away ({} its \
         samples; tolerance {} s)",
        Seconds(*stamp_ns), Seconds::from(*gap_ns),
        if *before_samples { "before" } else { "after" }, Seconds::from(*tolerance_ns)
    )]
    OutOfTolerance {
        /// The edge's parent frame.
        parent: String,
        /// The edge's child frame.
        child: String,
        /// The stamp looked up, ns.
        stamp_ns: i64,
        /// How far the nearest sample is, ns.
        gap_ns: u64,
        /// Whether the stamp is before the oldest sample (else after the newest).
        before_samples: bool,
        /// The tolerance of the lookup, ns.
        tolerance_ns: u64,
    },
}

/// A duration or stamp in ns, printed in seconds without trailing zeros ("0.35", "12", "-1.5").
#[derive(Debug, Clone, Copy)]
struct Seconds(i64);

impl From<u64> for Seconds {
    fn from(ns: u64) -> Self {
        Self(i64::try_from(ns).unwrap_or(i64::MAX))
    }
}

impl fmt::Display for Seconds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let sign = if self.0 < 0 { "-" } else { "" };
        let ns = self.0.unsigned_abs();
        let (s, frac) = (ns / 1_000_000_000, ns % 1_000_000_000);
        if frac == 0 {
            write!(f, "{sign}{s}")
        } else {
            let digits = format!("{frac:09}");
            write!(f, "{sign}{s}.{}", digits.trim_end_matches('0'))
        }
    }
}
