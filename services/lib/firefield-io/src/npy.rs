//! NumPy `.npy` arrays (format versions 1.0, 2.0 and 3.0) of booleans, integers and floats.
//!
//! The reader takes little- and big-endian data and Fortran-order arrays (returned in C order).
//! The writer produces what `np.save` does: version 1.0, little-endian, C order, the header
//! padded with spaces and ended by `\n` so that the data starts on a 64-byte boundary.

use std::path::Path;

use crate::error::{IoError, read_bytes, write_bytes};

const MAGIC: &[u8] = b"\x93NUMPY";

/// Why bytes are not a readable `.npy` array, or an array cannot be written.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NpyError {
    #[error("not a NumPy .npy file: it does not start with \\x93NUMPY")]
    NotNpy,
    #[error("unsupported .npy format version {major}.{minor} (expected 1.0, 2.0 or 3.0)")]
    UnsupportedVersion { major: u8, minor: u8 },
    #[error("truncated: .npy header says it is {header_len} bytes long, file holds {found}")]
    TruncatedHeader { header_len: usize, found: usize },
    #[error(".npy header is malformed: {problem} at byte {offset}")]
    BadHeader {
        problem: &'static str,
        offset: usize,
    },
    #[error(".npy header has no `{0}` key")]
    MissingKey(&'static str),
    #[error(".npy header has an unexpected key `{0}`")]
    UnexpectedKey(String),
    #[error("structured dtypes are not supported (descr is a list of fields)")]
    StructuredDtype,
    #[error("object arrays (dtype `{0}`) are not supported")]
    ObjectDtype(String),
    #[error("unsupported dtype `{0}` (expected bool, an integer or a float)")]
    UnsupportedDtype(String),
    #[error("shape {shape} has more elements than fit in memory")]
    ShapeOverflow { shape: String },
    #[error(
        "truncated: shape {shape} of {dtype} needs {expected} bytes of data, file holds {found}"
    )]
    Truncated {
        shape: String,
        dtype: String,
        expected: usize,
        found: usize,
    },
    #[error("shape {shape} holds {expected} elements, data has {found}")]
    ShapeMismatch {
        shape: String,
        expected: usize,
        found: usize,
    },
    #[error(".npy header of {0} bytes is too long")]
    HeaderTooLong(usize),
}

/// Conversion of one stored element (private: what the reader can decode).
trait Element: Copy {
    /// Decodes one element from exactly `size_of::<Self>()` bytes.
    fn decode(chunk: &[u8], big_endian: bool) -> Self;
    /// The value as `f64` (64-bit integers beyond 2^53 are rounded).
    fn as_f64(self) -> f64;
}

macro_rules! numeric_element {
    ($($ty:ty => $as_f64:expr),+ $(,)?) => {$(
        impl Element for $ty {
            fn decode(chunk: &[u8], big_endian: bool) -> Self {
                // `chunk` comes from `chunks_exact(size_of::<Self>())`; the fallback is unreachable.
                chunk.try_into().map_or(<$ty>::default(), |bytes| {
                    if big_endian {
                        <$ty>::from_be_bytes(bytes)
                    } else {
                        <$ty>::from_le_bytes(bytes)
                    }
                })
            }

            fn as_f64(self) -> f64 {
                ($as_f64)(self)
            }
        }
    )+};
}

numeric_element!(
    u8 => f64::from, i8 => f64::from, u16 => f64::from, i16 => f64::from,
    u32 => f64::from, i32 => f64::from, f32 => f64::from, f64 => f64::from,
    // No lossless conversion exists: values beyond 2^53 are rounded.
    i64 => |v: i64| v as f64, u64 => |v: u64| v as f64,
);

impl Element for bool {
    fn decode(chunk: &[u8], _big_endian: bool) -> Self {
        chunk.iter().any(|&b| b != 0)
    }

    fn as_f64(self) -> f64 {
        f64::from(u8::from(self))
    }
}

fn decode_all<T: Element>(bytes: &[u8], big_endian: bool) -> Vec<T> {
    bytes
        .chunks_exact(size_of::<T>())
        .map(|chunk| T::decode(chunk, big_endian))
        .collect()
}

/// Decoder of one dtype: element size and the function turning the data bytes into an array.
type Decoder = (usize, fn(&[u8], bool) -> NpyData);

/// Declares the element types once: the [`NpyData`] variants and their dtype codes.
macro_rules! npy_data {
    ($($variant:ident($ty:ty) = $code:literal, $name:literal;)+) => {
        /// The elements of an array, in C (row-major) order.
        #[derive(Debug, Clone, PartialEq)]
        pub enum NpyData {
            $($variant(Vec<$ty>),)+
        }

        impl NpyData {
            #[must_use]
            pub fn len(&self) -> usize {
                match self { $(Self::$variant(v) => v.len(),)+ }
            }

            #[must_use]
            pub fn is_empty(&self) -> bool {
                self.len() == 0
            }

            /// Every element as `f64` (booleans as 0 / 1, 64-bit integers rounded beyond 2^53).
            #[must_use]
            pub fn to_f64(&self) -> Vec<f64> {
                match self { $(Self::$variant(v) => v.iter().map(|&x| x.as_f64()).collect(),)+ }
            }

            /// The NumPy dtype string of the elements as NumPy writes them, e.g. `"<f4"`.
            #[must_use]
            pub fn dtype_name(&self) -> &'static str {
                match self { $(Self::$variant(_) => $name,)+ }
            }

            /// The decoder of a dtype code without its byte-order character (`"f4"`).
            fn decoder(code: &str) -> Option<Decoder> {
                match code {
                    $($code => Some((
                        size_of::<$ty>(),
                        |bytes, big_endian| Self::$variant(decode_all(bytes, big_endian)),
                    )),)+
                    _ => None,
                }
            }

            /// Reorders elements stored in Fortran (column-major) order into C order.
            fn fortran_to_c(self, shape: &[usize]) -> Self {
                match self { $(Self::$variant(v) => Self::$variant(fortran_to_c(shape, &v)),)+ }
            }
        }
    };
}

npy_data! {
    Bool(bool) = "b1", "|b1";
    U8(u8) = "u1", "|u1";
    I8(i8) = "i1", "|i1";
    U16(u16) = "u2", "<u2";
    I16(i16) = "i2", "<i2";
    U32(u32) = "u4", "<u4";
    I32(i32) = "i4", "<i4";
    I64(i64) = "i8", "<i8";
    U64(u64) = "u8", "<u8";
    F32(f32) = "f4", "<f4";
    F64(f64) = "f8", "<f8";
}

/// An n-dimensional array read from a `.npy` file.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Dimensions, slowest-varying first (`(rows, cols)` for an image); empty for a scalar.
    pub shape: Vec<usize>,
    /// The elements in C (row-major) order; `data.len()` is the product of `shape`.
    pub data: NpyData,
}

impl NpyArray {
    /// Number of elements.
    #[must_use]
    pub fn len(&self) -> usize {
        self.data.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Every element as `f64`, in C order (see [`NpyData::to_f64`]).
    #[must_use]
    pub fn to_f64(&self) -> Vec<f64> {
        self.data.to_f64()
    }

    /// The NumPy dtype string of the elements, e.g. `"<f4"` (little-endian whatever the file's
    /// byte order was: that is how they are held now).
    #[must_use]
    pub fn dtype_name(&self) -> &'static str {
        self.data.dtype_name()
    }
}

/// A type that can be written to a `.npy` file.
pub trait NpyElement: Copy {
    /// NumPy dtype string, little-endian (`"<f4"`).
    const DESCR: &'static str;
    /// Appends the element's little-endian bytes.
    fn write_le(self, out: &mut Vec<u8>);
}

macro_rules! npy_element {
    ($($ty:ty = $descr:literal),+) => {$(
        impl NpyElement for $ty {
            const DESCR: &'static str = $descr;

            fn write_le(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
        }
    )+};
}

npy_element!(
    u8 = "|u1",
    i8 = "|i1",
    u16 = "<u2",
    i16 = "<i2",
    u32 = "<u4",
    i32 = "<i4",
    u64 = "<u8",
    i64 = "<i8",
    f32 = "<f4",
    f64 = "<f8"
);

/// Parses a `.npy` file held in memory.
pub fn parse_npy(bytes: &[u8]) -> Result<NpyArray, NpyError> {
    let rest = bytes.strip_prefix(MAGIC).ok_or(NpyError::NotNpy)?;
    let Some((&[major, minor], rest)) = rest.split_first_chunk::<2>() else {
        return Err(NpyError::NotNpy);
    };
    let (header_len, rest) = match (major, minor) {
        (1, 0) => rest
            .split_first_chunk::<2>()
            .map(|(len, rest)| (usize::from(u16::from_le_bytes(*len)), rest)),
        (2 | 3, 0) => rest
            .split_first_chunk::<4>()
            .map(|(len, rest)| (u32::from_le_bytes(*len) as usize, rest)),
        _ => return Err(NpyError::UnsupportedVersion { major, minor }),
    }
    .ok_or(NpyError::NotNpy)?;
    let (Some(header), Some(data)) = (rest.get(..header_len), rest.get(header_len..)) else {
        return Err(NpyError::TruncatedHeader {
            header_len,
            found: rest.len(),
        });
    };
    let header = Header::parse(header)?;

    let descr = header.descr.as_str();
    let (big_endian, code) = match descr.as_bytes().first() {
        Some(b'>') => (true, descr.get(1..)),
        Some(b'<') => (false, descr.get(1..)),
        Some(b'|' | b'=') => (cfg!(target_endian = "big"), descr.get(1..)),
        _ => (cfg!(target_endian = "big"), Some(descr)),
    };
    let code = match code.unwrap_or_default() {
        "?" => "b1",
        code => code,
    };
    if code.starts_with('O') {
        return Err(NpyError::ObjectDtype(descr.to_owned()));
    }
    let Some((size, decode)) = NpyData::decoder(code) else {
        return Err(NpyError::UnsupportedDtype(descr.to_owned()));
    };

    let count = element_count(&header.shape)?;
    let expected = count
        .checked_mul(size)
        .ok_or_else(|| NpyError::ShapeOverflow {
            shape: shape_text(&header.shape),
        })?;
    let Some(data) = data.get(..expected) else {
        return Err(NpyError::Truncated {
            shape: shape_text(&header.shape),
            dtype: descr.to_owned(),
            expected,
            found: data.len(),
        });
    };
    let mut data = decode(data, big_endian);
    if header.fortran_order {
        data = data.fortran_to_c(&header.shape);
    }
    Ok(NpyArray {
        shape: header.shape,
        data,
    })
}

/// Reads a `.npy` file.
pub fn read_npy(path: &Path) -> Result<NpyArray, IoError> {
    parse_npy(&read_bytes(path)?).map_err(|error| IoError::Npy {
        path: path.to_path_buf(),
        error,
    })
}

/// Encodes an array as `np.save` would: version 1.0 (2.0 if the header needs it), C order,
/// data 64-byte aligned. `data` holds the elements in C order; its length must be the product
/// of `shape` (1 for an empty shape, a scalar).
pub fn encode_npy<T: NpyElement>(shape: &[usize], data: &[T]) -> Result<Vec<u8>, NpyError> {
    let expected = element_count(shape)?;
    if expected != data.len() {
        return Err(NpyError::ShapeMismatch {
            shape: shape_text(shape),
            expected,
            found: data.len(),
        });
    }
    let dict = format!(
        "{{'descr': '{}', 'fortran_order': False, 'shape': {}, }}",
        T::DESCR,
        shape_text(shape)
    );
    // magic (6) + version (2) + header length (2 in version 1.0, 4 in 2.0) + dict + '\n'.
    let padded = |prefix: usize| (prefix + dict.len() + 1).next_multiple_of(64) - prefix;
    let mut out = Vec::with_capacity(128 + size_of_val(data));
    out.extend_from_slice(MAGIC);
    let header_len = if let Ok(len) = u16::try_from(padded(10)) {
        out.extend_from_slice(&[1, 0]);
        out.extend_from_slice(&len.to_le_bytes());
        usize::from(len)
    } else {
        let len = padded(12);
        let len32 = u32::try_from(len).map_err(|_| NpyError::HeaderTooLong(len))?;
        out.extend_from_slice(&[2, 0]);
        out.extend_from_slice(&len32.to_le_bytes());
        len
    };
    out.extend_from_slice(dict.as_bytes());
    out.resize(out.len() + header_len - dict.len() - 1, b' ');
    out.push(b'\n');
    for &value in data {
        value.write_le(&mut out);
    }
    Ok(out)
}

/// Writes an array to a `.npy` file (see [`encode_npy`]).
pub fn write_npy<T: NpyElement>(path: &Path, shape: &[usize], data: &[T]) -> Result<(), IoError> {
    let bytes = encode_npy(shape, data).map_err(|error| IoError::Npy {
        path: path.to_path_buf(),
        error,
    })?;
    write_bytes(path, &bytes)
}

/// The product of the dimensions.
fn element_count(shape: &[usize]) -> Result<usize, NpyError> {
    shape
        .iter()
        .try_fold(1_usize, |count, &d| count.checked_mul(d))
        .ok_or_else(|| NpyError::ShapeOverflow {
            shape: shape_text(shape),
        })
}

/// A shape as a Python tuple: `()`, `(5,)`, `(2, 3)`.
fn shape_text(shape: &[usize]) -> String {
    if let [d] = shape {
        format!("({d},)")
    } else {
        let dims: Vec<String> = shape.iter().map(ToString::to_string).collect();
        format!("({})", dims.join(", "))
    }
}

/// Reorders `data`, stored in Fortran order for `shape`, into C order.
fn fortran_to_c<T: Copy>(shape: &[usize], data: &[T]) -> Vec<T> {
    // Fortran strides: the first axis varies fastest.
    let strides: Vec<usize> = shape
        .iter()
        .scan(1_usize, |stride, &d| {
            let this = *stride;
            *stride = stride.saturating_mul(d);
            Some(this)
        })
        .collect();
    let mut index = vec![0_usize; shape.len()];
    let mut offset = 0_usize;
    let mut out = Vec::with_capacity(data.len());
    for _ in 0..data.len() {
        if let Some(&value) = data.get(offset) {
            out.push(value);
        }
        // Advance the C-order odometer: the last axis varies fastest.
        for ((i, &d), &stride) in index.iter_mut().zip(shape).zip(&strides).rev() {
            *i += 1;
            offset += stride;
            if *i < d {
                break;
            }
            offset -= stride * d;
            *i = 0;
        }
    }
    out
}

/// The three keys of a `.npy` header.
#[derive(Debug)]
struct Header {
    descr: String,
    fortran_order: bool,
    shape: Vec<usize>,
}

impl Header {
    /// Parses the Python dict literal of a header, e.g.
    /// `{'descr': '<f4', 'fortran_order': False, 'shape': (200, 200), }`.
    fn parse(text: &[u8]) -> Result<Self, NpyError> {
        let mut p = Literal { text, pos: 0 };
        let (mut descr, mut fortran_order, mut shape) = (None, None, None);
        p.expect(b'{', "expected `{`")?;
        while !p.eat(b'}') {
            let key = p.string()?;
            p.expect(b':', "expected `:` after a key")?;
            match key {
                "descr" if p.peek() == Some(b'[') => return Err(NpyError::StructuredDtype),
                "descr" => descr = Some(p.string()?.to_owned()),
                "fortran_order" => fortran_order = Some(p.boolean()?),
                "shape" => shape = Some(p.tuple()?),
                other => return Err(NpyError::UnexpectedKey(other.to_owned())),
            }
            if !p.eat(b',') {
                p.expect(b'}', "expected `,` or `}`")?;
                break;
            }
        }
        Ok(Self {
            descr: descr.ok_or(NpyError::MissingKey("descr"))?,
            fortran_order: fortran_order.ok_or(NpyError::MissingKey("fortran_order"))?,
            shape: shape.ok_or(NpyError::MissingKey("shape"))?,
        })
    }
}

/// A cursor over the Python literal of a header; every method skips leading whitespace.
struct Literal<'a> {
    text: &'a [u8],
    pos: usize,
}

impl<'a> Literal<'a> {
    fn error(&self, problem: &'static str) -> NpyError {
        NpyError::BadHeader {
            problem,
            offset: self.pos,
        }
    }

    fn peek(&mut self) -> Option<u8> {
        while self.text.get(self.pos).is_some_and(u8::is_ascii_whitespace) {
            self.pos += 1;
        }
        self.text.get(self.pos).copied()
    }

    fn eat(&mut self, c: u8) -> bool {
        let found = self.peek() == Some(c);
        if found {
            self.pos += 1;
        }
        found
    }

    fn expect(&mut self, c: u8, problem: &'static str) -> Result<(), NpyError> {
        if self.eat(c) {
            Ok(())
        } else {
            Err(self.error(problem))
        }
    }

    /// A `'...'` or `"..."` string without escapes.
    fn string(&mut self) -> Result<&'a str, NpyError> {
        let Some(quote @ (b'\'' | b'"')) = self.peek() else {
            return Err(self.error("expected a quoted string"));
        };
        let start = self.pos + 1;
        let rest = self.text.get(start..).unwrap_or_default();
        let Some(len) = rest.iter().position(|&b| b == quote) else {
            return Err(self.error("unterminated string"));
        };
        let inner = rest.get(..len).unwrap_or_default();
        let Ok(inner) = std::str::from_utf8(inner) else {
            return Err(self.error("string is not UTF-8"));
        };
        self.pos = start + len + 1;
        Ok(inner)
    }

    fn word(&mut self) -> &'a [u8] {
        self.peek();
        let rest = self.text.get(self.pos..).unwrap_or_default();
        let len = rest
            .iter()
            .position(|b| !b.is_ascii_alphanumeric())
            .unwrap_or(rest.len());
        self.pos += len;
        rest.get(..len).unwrap_or_default()
    }

    fn boolean(&mut self) -> Result<bool, NpyError> {
        match self.word() {
            b"True" => Ok(true),
            b"False" => Ok(false),
            _ => Err(self.error("expected True or False")),
        }
    }

    /// A tuple of non-negative integers: `()`, `(5,)`, `(2, 3)` (Python 2's `3L` accepted).
    fn tuple(&mut self) -> Result<Vec<usize>, NpyError> {
        self.expect(b'(', "expected `(` starting the shape")?;
        let mut dims = Vec::new();
        while !self.eat(b')') {
            let word = self.word();
            let digits = word.strip_suffix(b"L").unwrap_or(word);
            let dim = std::str::from_utf8(digits)
                .ok()
                .filter(|d| !d.is_empty() && d.bytes().all(|b| b.is_ascii_digit()))
                .and_then(|d| d.parse::<usize>().ok())
                .ok_or_else(|| {
                    self.error("expected a non-negative dimension that fits in usize")
                })?;
            dims.push(dim);
            if !self.eat(b',') {
                self.expect(b')', "expected `,` or `)` in the shape")?;
                break;
            }
        }
        Ok(dims)
    }
}
