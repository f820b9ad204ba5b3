//! [`CdrReader`]: reads a CDR little-endian payload, every read checked against the bytes left.

use super::{CdrError, HEADER_LEN};

/// Reads a CDR little-endian payload value by value; every read is checked against the bytes
/// left.
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    /// The whole payload, header included.
    data: &'a [u8],
    /// Offset of the next byte to read, in `data`.
    pos: usize,
}

impl<'a> CdrReader<'a> {
    /// A reader after the encapsulation header of `payload`.
    ///
    /// Accepts `00 01` (CDR little-endian) with any options bytes; refuses `00 00` (big-endian)
    /// and every other encapsulation.
    pub fn new(payload: &'a [u8]) -> Result<Self, CdrError> {
        let Some(&[a, b, _, _]) = payload.first_chunk::<HEADER_LEN>() else {
            return Err(CdrError::Truncated {
                needed: HEADER_LEN,
                offset: 0,
                left: payload.len(),
            });
        };
        match [a, b] {
            [0x00, 0x01] => Ok(Self {
                data: payload,
                pos: HEADER_LEN,
            }),
            [0x00, 0x00] => Err(CdrError::BigEndian),
            id => Err(CdrError::UnsupportedEncapsulation { id }),
        }
    }

    /// Offset of the next byte to read, counted from the start of the payload.
    #[must_use]
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Bytes left after the read position.
    #[must_use]
    pub fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }

    /// The offset `pos` moved up to the next multiple of `align` in the body.
    fn aligned(&self, align: usize) -> usize {
        let body = self.pos - HEADER_LEN;
        self.pos + (align - body % align) % align
    }

    /// Skips alignment padding, then takes `n` bytes.
    pub(super) fn take(&mut self, align: usize, n: usize) -> Result<&'a [u8], CdrError> {
        let offset = self.aligned(align);
        let left = self.data.len().saturating_sub(offset);
        let bytes = offset
            .checked_add(n)
            .and_then(|end| self.data.get(offset..end))
            .ok_or(CdrError::Truncated {
                needed: n,
                offset,
                left,
            })?;
        self.pos = offset + n;
        Ok(bytes)
    }

    fn get<const N: usize>(&mut self) -> Result<[u8; N], CdrError> {
        let bytes = self.take(N, N)?;
        let mut out = [0; N];
        out.copy_from_slice(bytes);
        Ok(out)
    }

    /// Reads a bool; a byte other than 0 or 1 is an error.
    pub fn read_bool(&mut self) -> Result<bool, CdrError> {
        let offset = self.pos;
        match self.get::<1>()? {
            [0] => Ok(false),
            [1] => Ok(true),
            [value] => Err(CdrError::InvalidBool { value, offset }),
        }
    }

    /// Reads a `uint8` (or `byte`, `char`).
    pub fn read_u8(&mut self) -> Result<u8, CdrError> {
        self.get().map(u8::from_le_bytes)
    }

    /// Reads an `int8`.
    pub fn read_i8(&mut self) -> Result<i8, CdrError> {
        self.get().map(i8::from_le_bytes)
    }

    /// Reads a `uint16`, aligned to 2.
    pub fn read_u16(&mut self) -> Result<u16, CdrError> {
        self.get().map(u16::from_le_bytes)
    }

    /// Reads an `int16`, aligned to 2.
    pub fn read_i16(&mut self) -> Result<i16, CdrError> {
        self.get().map(i16::from_le_bytes)
    }

    /// Reads a `uint32`, aligned to 4.
    pub fn read_u32(&mut self) -> Result<u32, CdrError> {
        self.get().map(u32::from_le_bytes)
    }

    /// Reads an `int32`, aligned to 4.
    pub fn read_i32(&mut self) -> Result<i32, CdrError> {
        self.get().map(i32::from_le_bytes)
    }

    /// Reads a `uint64`, aligned to 8.
    pub fn read_u64(&mut self) -> Result<u64, CdrError> {
        self.get().map(u64::from_le_bytes)
    }

    /// Reads an `int64`, aligned to 8.
    pub fn read_i64(&mut self) -> Result<i64, CdrError> {
        self.get().map(i64::from_le_bytes)
    }

    /// Reads a `float32`, aligned to 4. The value is not checked (NaN is a valid CDR float).
    pub fn read_f32(&mut self) -> Result<f32, CdrError> {
        self.get().map(f32::from_le_bytes)
    }

    /// Reads a `float64`, aligned to 8. The value is not checked (NaN is a valid CDR float).
    pub fn read_f64(&mut self) -> Result<f64, CdrError> {
        self.get().map(f64::from_le_bytes)
    }

    /// Reads a `string`: UTF-8, NUL-terminated. A length of 0 (no NUL at all, as some old
    /// writers send for an empty string) reads as "".
    pub fn read_string(&mut self) -> Result<String, CdrError> {
        let offset = self.aligned(4);
        let len = self.read_u32()?;
        if len == 0 {
            return Ok(String::new());
        }
        let left = self.remaining();
        if len as usize > left {
            return Err(CdrError::StringTooLong { len, offset, left });
        }
        let bytes = self.take(1, len as usize)?;
        let Some((&0, text)) = bytes.split_last() else {
            return Err(CdrError::StringNotTerminated { offset });
        };
        match std::str::from_utf8(text) {
            Ok(s) => Ok(s.to_owned()),
            Err(_) => Err(CdrError::InvalidUtf8 { offset }),
        }
    }

    /// Reads a sequence's `u32` element count and checks that `count * min_element_bytes`
    /// bytes are left (at least one byte per element is assumed, so a count never exceeds the
    /// bytes left). Call it before allocating for the elements.
    pub fn read_sequence_len(&mut self, min_element_bytes: usize) -> Result<usize, CdrError> {
        let offset = self.aligned(4);
        let count = self.read_u32()?;
        let left = self.remaining();
        let fits = (count as usize)
            .checked_mul(min_element_bytes.max(1))
            .is_some_and(|bytes| bytes <= left);
        if fits {
            Ok(count as usize)
        } else {
            Err(CdrError::SequenceTooLong {
                count,
                offset,
                left,
            })
        }
    }

    /// Reads a sequence of `count` primitives of `size` bytes each (count checked against the
    /// bytes left, which include the elements' alignment padding), and returns their bytes.
    fn primitive_sequence(&mut self, size: usize) -> Result<&'a [u8], CdrError> {
        let offset = self.aligned(4);
        let count = self.read_u32()?;
        let start = if count == 0 {
            self.pos
        } else {
            self.aligned(size)
        };
        let left = self.data.len().saturating_sub(start);
        match (count as usize).checked_mul(size) {
            Some(n) if n <= left => self.take(size, n),
            _ => Err(CdrError::SequenceTooLong {
                count,
                offset,
                left: self.remaining(),
            }),
        }
    }

    /// Reads a `uint8[]` (or `byte[]`) sequence into a `Vec` in one copy.
    pub fn read_byte_sequence(&mut self) -> Result<Vec<u8>, CdrError> {
        self.borrow_byte_sequence().map(<[u8]>::to_vec)
    }

    /// Reads a `uint8[]` sequence without copying it: the bytes borrowed from the payload.
    pub fn borrow_byte_sequence(&mut self) -> Result<&'a [u8], CdrError> {
        self.primitive_sequence(1)
    }

    /// Reads an `int8[]` sequence.
    pub fn read_i8_sequence(&mut self) -> Result<Vec<i8>, CdrError> {
        let bytes = self.primitive_sequence(1)?;
        Ok(bytes.iter().map(|&b| b as i8).collect())
    }

    /// Reads a `float32[]` sequence.
    pub fn read_f32_sequence(&mut self) -> Result<Vec<f32>, CdrError> {
        let bytes = self.primitive_sequence(4)?;
        Ok(f32s(bytes).collect())
    }

    /// Reads a `float64[]` sequence.
    pub fn read_f64_sequence(&mut self) -> Result<Vec<f64>, CdrError> {
        let bytes = self.primitive_sequence(8)?;
        Ok(f64s(bytes).collect())
    }

    /// Reads a fixed `float32[N]` array.
    pub fn read_f32_array<const N: usize>(&mut self) -> Result<[f32; N], CdrError> {
        let mut out = [0.0; N];
        if N > 0 {
            let bytes = self.take(4, N * 4)?;
            for (v, b) in out.iter_mut().zip(f32s(bytes)) {
                *v = b;
            }
        }
        Ok(out)
    }

    /// Reads a fixed `float64[N]` array.
    pub fn read_f64_array<const N: usize>(&mut self) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        if N > 0 {
            let bytes = self.take(8, N * 8)?;
            for (v, b) in out.iter_mut().zip(f64s(bytes)) {
                *v = b;
            }
        }
        Ok(out)
    }
}

/// The little-endian `f32`s in `bytes` (`chunks_exact` yields whole chunks only, so
/// `first_chunk` never misses and a trailing partial value is never read).
fn f32s(bytes: &[u8]) -> impl Iterator<Item = f32> + '_ {
    bytes
        .chunks_exact(4)
        .filter_map(<[u8]>::first_chunk::<4>)
        .map(|b| f32::from_le_bytes(*b))
}

/// The little-endian `f64`s in `bytes`.
fn f64s(bytes: &[u8]) -> impl Iterator<Item = f64> + '_ {
    bytes
        .chunks_exact(8)
        .filter_map(<[u8]>::first_chunk::<8>)
        .map(|b| f64::from_le_bytes(*b))
}
