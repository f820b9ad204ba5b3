//! PLY point clouds: the `vertex` element's `x y z` and optional `temperature` (Kelvin).
//!
//! The reader takes the three PLY formats (`ascii`, `binary_little_endian`,
//! `binary_big_endian`, version 1.0), any scalar property type, list properties, and any number of
//! elements: those before `vertex` (faces, ...) are skipped, those after it are ignored. Values
//! are kept exactly as stored (`float` widened to `f64`), NaN and infinities included: counting
//! and dropping them is the caller's decision.
//!
//! The writer produces one element `vertex` with `x y z [temperature]`, all `float` or all
//! `double` as the cloud's [`Precision`] says.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::Point3;

use crate::error::{IoError, read_bytes, write_bytes};

/// Storage type of `x y z` (and `temperature`) in a PLY file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Precision {
    /// `float` (IEEE 754 single precision).
    F32,
    /// `double`.
    F64,
}

/// The body encoding of a PLY file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlyFormat {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

impl PlyFormat {
    /// The name on the header's `format` line.
    #[must_use]
    pub fn header_name(self) -> &'static str {
        match self {
            Self::Ascii => "ascii",
            Self::BinaryLittleEndian => "binary_little_endian",
            Self::BinaryBigEndian => "binary_big_endian",
        }
    }

    fn from_header_name(name: &str) -> Option<Self> {
        [Self::Ascii, Self::BinaryLittleEndian, Self::BinaryBigEndian]
            .into_iter()
            .find(|format| format.header_name() == name)
    }
}

/// A point cloud as stored in a PLY file.
#[derive(Debug, Clone, PartialEq)]
pub struct PlyCloud {
    pub points: Vec<Point3<f64>>,
    /// One temperature per point (Kelvin), when the file has a `temperature` property.
    pub temperature_k: Option<Vec<f64>>,
    /// How `x` was stored (read) or how the coordinates are to be stored (write).
    pub precision: Precision,
}

impl PlyCloud {
    /// A cloud without temperatures.
    #[must_use]
    pub fn new(points: Vec<Point3<f64>>, precision: Precision) -> Self {
        Self {
            points,
            temperature_k: None,
            precision,
        }
    }

    /// A temperature-annotated cloud; there must be one temperature per point.
    pub fn with_temperature(
        points: Vec<Point3<f64>>,
        temperature_k: Vec<f64>,
        precision: Precision,
    ) -> Result<Self, PlyError> {
        check_temperature_len(points.len(), Some(&temperature_k))?;
        Ok(Self {
            points,
            temperature_k: Some(temperature_k),
            precision,
        })
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.points.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    #[must_use]
    pub fn has_temperature(&self) -> bool {
        self.temperature_k.is_some()
    }

    /// The temperatures, or [`PlyError::MissingProperty`] for a cloud without them (for callers
    /// that need a temperature-annotated cloud).
    pub fn require_temperature(&self) -> Result<&[f64], PlyError> {
        self.temperature_k
            .as_deref()
            .ok_or(PlyError::MissingProperty {
                name: "temperature",
            })
    }
}

/// Why bytes are not a readable PLY cloud, or a cloud cannot be written.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlyError {
    #[error("not a PLY file: the first line is not `ply`")]
    NotPly,
    #[error("PLY header has no `end_header` line")]
    UnterminatedHeader,
    #[error("PLY header line {line}: {problem}: `{text}`")]
    BadHeaderLine {
        line: usize,
        problem: &'static str,
        text: String,
    },
    #[error("PLY header has no `format` line")]
    MissingFormat,
    #[error(
        "PLY header line {line}: unknown format `{format}` (expected ascii, binary_little_endian \
         or binary_big_endian, version 1.0)"
    )]
    UnknownFormat { line: usize, format: String },
    #[error("PLY header line {line}: unknown property type `{name}`")]
    UnknownType { line: usize, name: String },
    #[error("PLY header line {line}: element {element} count {count} is too large")]
    CountOverflow {
        line: usize,
        element: String,
        count: String,
    },
    #[error("PLY has no `vertex` element")]
    NoVertexElement,
    #[error("PLY has no `{name}` property on element vertex")]
    MissingProperty { name: &'static str },
    #[error("PLY property `{name}` on element vertex is a list, expected a scalar")]
    ListCoordinate { name: &'static str },
    #[error("truncated: header says {expected} {element} elements, data holds {found}")]
    Truncated {
        element: String,
        expected: usize,
        found: usize,
    },
    #[error("{element} element {index} has a list of negative length {length}")]
    NegativeListLength {
        element: String,
        index: usize,
        length: i64,
    },
    #[error("line {line}: not ASCII text")]
    NotText { line: usize },
    #[error("line {line}: `{token}` is not a valid {ty}")]
    MalformedNumber {
        line: usize,
        token: String,
        ty: &'static str,
    },
    #[error("line {line}: element {element} needs {expected} values, the line has {found}")]
    WrongValueCount {
        line: usize,
        element: String,
        expected: usize,
        found: usize,
    },
    #[error("cloud has {temperatures} temperatures for {points} points")]
    TemperatureLength { points: usize, temperatures: usize },
}

/// Parses a PLY file held in memory.
pub fn parse_ply(bytes: &[u8]) -> Result<PlyCloud, PlyError> {
    let header = parse_header(bytes)?;
    let Some(vertex_index) = header.elements.iter().position(|e| e.name == "vertex") else {
        return Err(PlyError::NoVertexElement);
    };
    // `vertex_index < len`, so `split_at` cannot panic and `rest` is not empty.
    let (before, rest) = header.elements.split_at(vertex_index);
    let Some(vertex) = rest.first() else {
        return Err(PlyError::NoVertexElement);
    };
    let layout = VertexLayout::new(vertex)?;
    let body = bytes.get(header.body_start..).unwrap_or_default();
    match header.format {
        PlyFormat::Ascii => read_ascii(body, header.body_line, before, vertex, &layout),
        PlyFormat::BinaryLittleEndian => read_binary(body, false, before, vertex, &layout),
        PlyFormat::BinaryBigEndian => read_binary(body, true, before, vertex, &layout),
    }
}

/// Reads a PLY file.
pub fn read_ply(path: &Path) -> Result<PlyCloud, IoError> {
    parse_ply(&read_bytes(path)?).map_err(|error| IoError::Ply {
        path: path.to_path_buf(),
        error,
    })
}

/// Encodes a cloud as a PLY file with one element `vertex`: `x y z`, plus `temperature` when the
/// cloud has temperatures, all as `float` or all as `double` per [`PlyCloud::precision`]
/// (values outside the `float` range become infinite).
pub fn encode_ply(cloud: &PlyCloud, format: PlyFormat) -> Result<Vec<u8>, PlyError> {
    let temperature = cloud.temperature_k.as_deref();
    check_temperature_len(cloud.points.len(), temperature)?;
    let ty = match cloud.precision {
        Precision::F32 => "float",
        Precision::F64 => "double",
    };
    let mut header = format!(
        "ply\nformat {} 1.0\ncomment written by firefield-io\nelement vertex {}\n",
        format.header_name(),
        cloud.points.len()
    );
    for name in ["x", "y", "z"]
        .into_iter()
        .chain(temperature.map(|_| "temperature"))
    {
        // Writing to a String cannot fail.
        let _ = writeln!(header, "property {ty} {name}");
    }
    header.push_str("end_header\n");

    let per_point = if temperature.is_some() { 4 } else { 3 };
    let value_size = match cloud.precision {
        Precision::F32 => 4,
        Precision::F64 => 8,
    };
    let mut out = header.into_bytes();
    out.reserve(cloud.points.len() * per_point * value_size);
    let mut text = String::new();
    for (i, point) in cloud.points.iter().enumerate() {
        let t = temperature.and_then(|t| t.get(i)).copied();
        for (k, value) in [point.x, point.y, point.z].into_iter().chain(t).enumerate() {
            match format {
                PlyFormat::Ascii => {
                    text.clear();
                    if k > 0 {
                        text.push(' ');
                    }
                    // Display prints the shortest text that parses back to the same value.
                    let _ = match cloud.precision {
                        Precision::F32 => write!(text, "{}", value as f32),
                        Precision::F64 => write!(text, "{value}"),
                    };
                    out.extend_from_slice(text.as_bytes());
                }
                PlyFormat::BinaryLittleEndian => match cloud.precision {
                    Precision::F32 => out.extend_from_slice(&(value as f32).to_le_bytes()),
                    Precision::F64 => out.extend_from_slice(&value.to_le_bytes()),
                },
                PlyFormat::BinaryBigEndian => match cloud.precision {
                    Precision::F32 => out.extend_from_slice(&(value as f32).to_be_bytes()),
                    Precision::F64 => out.extend_from_slice(&value.to_be_bytes()),
                },
            }
        }
        if format == PlyFormat::Ascii {
            out.push(b'\n');
        }
    }
    Ok(out)
}

/// Writes a cloud as a PLY file (see [`encode_ply`]).
pub fn write_ply(path: &Path, cloud: &PlyCloud, format: PlyFormat) -> Result<(), IoError> {
    let bytes = encode_ply(cloud, format).map_err(|error| IoError::Ply {
        path: path.to_path_buf(),
        error,
    })?;
    write_bytes(path, &bytes)
}

fn check_temperature_len(points: usize, temperature: Option<&[f64]>) -> Result<(), PlyError> {
    match temperature {
        Some(t) if t.len() != points => Err(PlyError::TemperatureLength {
            points,
            temperatures: t.len(),
        }),
        _ => Ok(()),
    }
}

mod body;
mod header;

#[allow(clippy::wildcard_imports)]
use body::*;
#[allow(clippy::wildcard_imports)]
use header::*;
