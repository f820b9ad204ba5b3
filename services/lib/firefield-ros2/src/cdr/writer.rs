//! [`CdrWriter`]: builds a CDR little-endian payload, aligned as classic CDR requires.

use super::{CdrError, ENCAPSULATION_CDR_LE, HEADER_LEN};

/// Builds a CDR little-endian payload: the encapsulation header, then each value written,
/// aligned as classic CDR requires.
///
/// Writing never fails on the spot; a string or sequence longer than `u32::MAX` (which CDR
/// cannot express) is remembered and returned by [`CdrWriter::finish`], and the writer ignores
/// everything written after it.
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
    error: Option<CdrError>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    /// A writer holding only the encapsulation header.
    #[must_use]
    pub fn new() -> Self {
        Self::with_capacity(0)
    }

    /// A writer holding only the encapsulation header, with room for `body_bytes` more.
    #[must_use]
    pub fn with_capacity(body_bytes: usize) -> Self {
        let mut buf = Vec::with_capacity(HEADER_LEN.saturating_add(body_bytes));
        buf.extend_from_slice(&ENCAPSULATION_CDR_LE);
        Self { buf, error: None }
    }

    /// The payload written so far (header included), or the first length overflow.
    pub fn finish(self) -> Result<Vec<u8>, CdrError> {
        match self.error {
            Some(e) => Err(e),
            None => Ok(self.buf),
        }
    }

    /// Bytes written so far, header included.
    #[must_use]
    pub fn len(&self) -> usize {
        self.buf.len()
    }

    /// Whether nothing but the header has been written.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.buf.len() <= HEADER_LEN
    }

    fn ok(&self) -> bool {
        self.error.is_none()
    }

    /// Pads with zeros until the body length is a multiple of `align`.
    fn align(&mut self, align: usize) {
        let body = self.buf.len() - HEADER_LEN;
        let pad = (align - body % align) % align;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    fn put<const N: usize>(&mut self, bytes: [u8; N]) {
        if self.ok() {
            self.align(N);
            self.buf.extend_from_slice(&bytes);
        }
    }

    /// Writes a `u32` length, or records the overflow.
    fn put_len(&mut self, what: &'static str, len: usize) {
        match u32::try_from(len) {
            Ok(n) => self.write_u32(n),
            Err(_) => {
                if self.ok() {
                    self.error = Some(CdrError::LengthOverflow { what, len });
                }
            }
        }
    }

    /// Writes a bool as one byte, 0 or 1.
    pub fn write_bool(&mut self, v: bool) {
        self.put([u8::from(v)]);
    }

    /// Writes a `uint8` (or `byte`, `char`).
    pub fn write_u8(&mut self, v: u8) {
        self.put([v]);
    }

    /// Writes an `int8`.
    pub fn write_i8(&mut self, v: i8) {
        self.put(v.to_le_bytes());
    }

    /// Writes a `uint16`, aligned to 2.
    pub fn write_u16(&mut self, v: u16) {
        self.put(v.to_le_bytes());
    }

    /// Writes an `int16`, aligned to 2.
    pub fn write_i16(&mut self, v: i16) {
        self.put(v.to_le_bytes());
    }

    /// Writes a `uint32`, aligned to 4.
    pub fn write_u32(&mut self, v: u32) {
        self.put(v.to_le_bytes());
    }

    /// Writes an `int32`, aligned to 4.
    pub fn write_i32(&mut self, v: i32) {
        self.put(v.to_le_bytes());
    }

    /// Writes a `uint64`, aligned to 8.
    pub fn write_u64(&mut self, v: u64) {
        self.put(v.to_le_bytes());
    }

    /// Writes an `int64`, aligned to 8.
    pub fn write_i64(&mut self, v: i64) {
        self.put(v.to_le_bytes());
    }

    /// Writes a `float32`, aligned to 4.
    pub fn write_f32(&mut self, v: f32) {
        self.put(v.to_le_bytes());
    }

    /// Writes a `float64`, aligned to 8.
    pub fn write_f64(&mut self, v: f64) {
        self.put(v.to_le_bytes());
    }

    /// Writes a `string`: its length counting the NUL, its bytes, the NUL.
    pub fn write_string(&mut self, s: &str) {
        self.put_len("string", s.len().saturating_add(1));
        if self.ok() {
            self.buf.reserve(s.len() + 1);
            self.buf.extend_from_slice(s.as_bytes());
            self.buf.push(0);
        }
    }

    /// Writes the `u32` element count of a sequence whose elements the caller writes next.
    pub fn write_sequence_len(&mut self, len: usize) {
        self.put_len("sequence", len);
    }

    /// Writes a `uint8[]` (or `byte[]`) sequence: its count and the bytes, in one copy.
    pub fn write_byte_sequence(&mut self, bytes: &[u8]) {
        self.put_len("sequence", bytes.len());
        if self.ok() {
            self.buf.extend_from_slice(bytes);
        }
    }

    /// Writes an `int8[]` sequence.
    pub fn write_i8_sequence(&mut self, values: &[i8]) {
        self.put_len("sequence", values.len());
        if self.ok() {
            self.buf.extend(values.iter().map(|&v| v as u8));
        }
    }

    /// Writes a fixed `float32[N]` array (no count): aligned once, then the values.
    pub fn write_f32_array(&mut self, values: &[f32]) {
        if self.ok() && !values.is_empty() {
            self.align(4);
            self.buf.reserve(values.len() * 4);
            for v in values {
                self.buf.extend_from_slice(&v.to_le_bytes());
            }
        }
    }

    /// Writes a `float32[]` sequence.
    pub fn write_f32_sequence(&mut self, values: &[f32]) {
        self.put_len("sequence", values.len());
        self.write_f32_array(values);
    }

    /// Writes a fixed `float64[N]` array (no count): aligned once, then the values.
    pub fn write_f64_array(&mut self, values: &[f64]) {
        if self.ok() && !values.is_empty() {
            self.align(8);
            self.buf.reserve(values.len() * 8);
            for v in values {
                self.buf.extend_from_slice(&v.to_le_bytes());
            }
        }
    }

    /// Writes a `float64[]` sequence.
    pub fn write_f64_sequence(&mut self, values: &[f64]) {
        self.put_len("sequence", values.len());
        self.write_f64_array(values);
    }
}
