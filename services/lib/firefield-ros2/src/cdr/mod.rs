//! Classic CDR (XCDR1), little-endian, as Fast-CDR writes it for ROS 2 and rmw_zenoh_cpp puts it
//! on the wire: a 4-byte encapsulation header `00 01 00 00`, then the fields in declaration
//! order.
//!
//! - Primitives are aligned to their size (2, 4 or 8 bytes), relative to the first byte after
//!   the header; padding bytes are written as zero and not checked on read.
//! - A string is a `u32` length that counts the trailing NUL, the UTF-8 bytes, then the NUL.
//! - A sequence is a `u32` element count, then the elements; a fixed array is the elements only.
//! - A bool is one byte, 0 or 1.
//!
//! [`CdrReader`] checks every read against the bytes left, and checks a sequence's count against
//! them before it allocates anything, so a hostile count cannot make it reserve gigabytes.
//! Offsets in [`CdrError`] count from the first byte of the payload, header included, so they
//! match a hex dump of the Zenoh sample.

mod reader;
mod writer;

pub use reader::CdrReader;
pub use writer::CdrWriter;

/// The encapsulation header [`CdrWriter`] writes: CDR little-endian, no options.
pub const ENCAPSULATION_CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Length of the encapsulation header, and so the origin of alignment.
const HEADER_LEN: usize = 4;

/// Why CDR bytes could not be read, or a value could not be written.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CdrError {
    /// The payload ends before a value does.
    #[error("truncated CDR: needed {needed} bytes at offset {offset}, {left} left")]
    Truncated {
        /// Bytes the value needs.
        needed: usize,
        /// Offset of the value in the payload (after its alignment padding).
        offset: usize,
        /// Bytes the payload has from `offset` on.
        left: usize,
    },
    /// A sequence's element count is more than the bytes left could hold; nothing was allocated.
    #[error("sequence of {count} elements at offset {offset} exceeds the {left} bytes left")]
    SequenceTooLong {
        /// The count read from the payload.
        count: u32,
        /// Offset of the count.
        offset: usize,
        /// Bytes the payload has after the count.
        left: usize,
    },
    /// A string's length is more than the bytes left.
    #[error("string of {len} bytes at offset {offset} exceeds the {left} bytes left")]
    StringTooLong {
        /// The length read from the payload (it counts the NUL).
        len: u32,
        /// Offset of the length.
        offset: usize,
        /// Bytes the payload has after the length.
        left: usize,
    },
    /// A string whose last byte is not NUL.
    #[error("string at offset {offset} is not NUL-terminated")]
    StringNotTerminated {
        /// Offset of the string's length.
        offset: usize,
    },
    /// A string whose bytes are not UTF-8.
    #[error("string at offset {offset} is not valid UTF-8")]
    InvalidUtf8 {
        /// Offset of the string's length.
        offset: usize,
    },
    /// A bool byte other than 0 or 1.
    #[error("invalid bool {value} at offset {offset} (must be 0 or 1)")]
    InvalidBool {
        /// The byte read.
        value: u8,
        /// Its offset.
        offset: usize,
    },
    /// Encapsulation `00 00`: CDR big-endian, which firefield does not read.
    #[error("big-endian CDR (encapsulation 00 00) is not supported")]
    BigEndian,
    /// Any encapsulation other than `00 00` and `00 01` (parameter lists, XCDR2, ...).
    #[error(
        "unsupported CDR encapsulation {:02x} {:02x} (only 00 01, CDR little-endian, is read)",
        .id[0], .id[1]
    )]
    UnsupportedEncapsulation {
        /// The first two bytes of the payload.
        id: [u8; 2],
    },
    /// A string or sequence too long for CDR's 32-bit length; nothing was encoded.
    #[error("{what} of {len} elements does not fit CDR's 32-bit length")]
    LengthOverflow {
        /// "string" or "sequence".
        what: &'static str,
        /// Its length.
        len: usize,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_counts_from_after_the_header() {
        let mut w = CdrWriter::new();
        w.write_u8(1);
        w.write_f64(2.0);
        let bytes = w.finish().unwrap();
        // 4 header + 1 + 7 padding + 8
        assert_eq!(bytes.len(), 20);
        assert_eq!(&bytes[..5], &[0, 1, 0, 0, 1]);
        let mut r = CdrReader::new(&bytes).unwrap();
        assert_eq!(r.read_u8().unwrap(), 1);
        assert!((r.read_f64().unwrap() - 2.0).abs() < f64::EPSILON);
        assert_eq!(r.remaining(), 0);
    }

    #[test]
    fn truncation_names_offset_and_bytes_left() {
        let mut bytes = vec![0, 1, 0, 0];
        bytes.extend_from_slice(&[0; 34]);
        let mut r = CdrReader::new(&bytes).unwrap();
        r.take(1, 31).unwrap(); // pos 35
        let e = r.read_u32().unwrap_err();
        assert_eq!(
            e.to_string(),
            "truncated CDR: needed 4 bytes at offset 36, 2 left"
        );
    }

    #[test]
    fn huge_sequence_count_is_refused_before_allocating() {
        let mut bytes = vec![0, 1, 0, 0, 0, 0, 0, 0];
        bytes.extend_from_slice(&u32::MAX.to_le_bytes());
        bytes.extend_from_slice(&[0; 12]);
        let mut r = CdrReader::new(&bytes).unwrap();
        r.read_u32().unwrap();
        let e = r.read_byte_sequence().unwrap_err();
        assert_eq!(
            e.to_string(),
            "sequence of 4294967295 elements at offset 8 exceeds the 12 bytes left"
        );
    }

    #[test]
    fn f64_sequence_fast_path_round_trips() {
        let values: Vec<f64> = (0..100).map(|i| f64::from(i) * 0.25).collect();
        let mut w = CdrWriter::new();
        w.write_u8(7);
        w.write_f64_sequence(&values);
        w.write_f32_sequence(&[1.5, -2.0]);
        let bytes = w.finish().unwrap();
        let mut r = CdrReader::new(&bytes).unwrap();
        assert_eq!(r.read_u8().unwrap(), 7);
        assert_eq!(r.read_f64_sequence().unwrap(), values);
        assert_eq!(r.read_f32_sequence().unwrap(), vec![1.5, -2.0]);
    }
}
