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

// ---------------------------------------------------------------------------------------------
// Header

/// Declares the PLY scalar types once: their header names, sizes, binary and ascii decoding.
macro_rules! scalars {
    ($($variant:ident: $ty:ty, $name:literal $(| $alias:literal)*;)+) => {
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        enum Scalar { $($variant),+ }

        impl Scalar {
            fn from_name(name: &str) -> Option<Self> {
                match name {
                    $($name $(| $alias)* => Some(Self::$variant),)+
                    _ => None,
                }
            }

            fn name(self) -> &'static str {
                match self { $(Self::$variant => $name,)+ }
            }

            fn size(self) -> usize {
                match self { $(Self::$variant => size_of::<$ty>(),)+ }
            }

            /// Reads one value, or `None` when the data ends first.
            fn read(self, cursor: &mut Cursor<'_>, big_endian: bool) -> Option<f64> {
                match self {
                    $(Self::$variant => cursor.array().map(|bytes| {
                        f64::from(if big_endian {
                            <$ty>::from_be_bytes(bytes)
                        } else {
                            <$ty>::from_le_bytes(bytes)
                        })
                    }),)+
                }
            }

            /// Parses one ascii value, exactly as the binary type would hold it.
            fn parse(self, token: &str) -> Option<f64> {
                match self { $(Self::$variant => token.parse::<$ty>().ok().map(f64::from),)+ }
            }
        }
    };
}

scalars! {
    I8: i8, "char" | "int8";
    U8: u8, "uchar" | "uint8";
    I16: i16, "short" | "int16";
    U16: u16, "ushort" | "uint16";
    I32: i32, "int" | "int32";
    U32: u32, "uint" | "uint32";
    F32: f32, "float" | "float32";
    F64: f64, "double" | "float64";
}

impl Scalar {
    fn is_integer(self) -> bool {
        !matches!(self, Self::F32 | Self::F64)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
struct Property {
    name: String,
    kind: Kind,
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

impl Element {
    /// Bytes per element in a binary body when it has no list property.
    fn fixed_stride(&self) -> Option<usize> {
        self.properties
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(s) => Some(s.size()),
                Kind::List { .. } => None,
            })
            .sum()
    }

    /// The fewest bytes one element takes in a binary body (empty lists).
    fn min_stride(&self) -> usize {
        self.properties
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(s) | Kind::List { count: s, .. } => s.size(),
            })
            .sum()
    }

    fn truncated(&self, found: usize) -> PlyError {
        PlyError::Truncated {
            element: self.name.clone(),
            expected: self.count,
            found,
        }
    }
}

#[derive(Debug)]
struct Header {
    format: PlyFormat,
    elements: Vec<Element>,
    /// Byte offset of the body.
    body_start: usize,
    /// Line number (1-based) of the first body line, for ascii error messages.
    body_line: usize,
}

/// Lines of a byte buffer, numbered from 1, without their `\n` or `\r\n`.
struct Lines<'a> {
    rest: &'a [u8],
    number: usize,
}

impl<'a> Iterator for Lines<'a> {
    type Item = (usize, &'a [u8]);

    fn next(&mut self) -> Option<Self::Item> {
        if self.rest.is_empty() {
            return None;
        }
        let mut parts = self.rest.splitn(2, |&b| b == b'\n');
        let line = parts.next().unwrap_or_default();
        self.rest = parts.next().unwrap_or_default();
        self.number += 1;
        Some((self.number, line.strip_suffix(b"\r").unwrap_or(line)))
    }
}

/// Text from the file for an error message: control characters escaped, at most 80 characters.
fn shown(text: &str) -> String {
    const MAX: usize = 80;
    let mut escaped: String = text.escape_debug().take(MAX + 1).collect();
    if escaped.chars().count() > MAX {
        escaped = escaped.chars().take(MAX).chain("...".chars()).collect();
    }
    escaped
}

fn parse_header(bytes: &[u8]) -> Result<Header, PlyError> {
    let mut lines = Lines {
        rest: bytes,
        number: 0,
    };
    match lines.next() {
        Some((_, first)) if first.trim_ascii_end() == b"ply" => {}
        _ => return Err(PlyError::NotPly),
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let Some((number, raw)) = lines.next() else {
            return Err(PlyError::UnterminatedHeader);
        };
        let bad = |problem| PlyError::BadHeaderLine {
            line: number,
            problem,
            text: shown(&String::from_utf8_lossy(raw)),
        };
        let Ok(line) = std::str::from_utf8(raw) else {
            return Err(bad("not ASCII text"));
        };
        let tokens: Vec<&str> = line.split_ascii_whitespace().collect();
        match tokens.as_slice() {
            [] | ["comment" | "obj_info", ..] => {}
            ["format", name, version] => {
                format = Some(
                    PlyFormat::from_header_name(name)
                        .filter(|_| *version == "1.0")
                        .ok_or_else(|| PlyError::UnknownFormat {
                            line: number,
                            format: shown(&format!("{name} {version}")),
                        })?,
                );
            }
            ["format", ..] => {
                return Err(PlyError::UnknownFormat {
                    line: number,
                    format: shown(line.trim_start().trim_start_matches("format").trim()),
                });
            }
            ["element", name, count] => {
                let count = match count.parse::<usize>() {
                    Ok(count) => count,
                    Err(_) if count.bytes().all(|b| b.is_ascii_digit()) => {
                        return Err(PlyError::CountOverflow {
                            line: number,
                            element: shown(name),
                            count: shown(count),
                        });
                    }
                    Err(_) => return Err(bad("element count is not a number")),
                };
                elements.push(Element {
                    name: (*name).to_owned(),
                    count,
                    properties: Vec::new(),
                });
            }
            ["property", rest @ ..] => {
                let (kind, name) = parse_property(number, rest, bad)?;
                let Some(element) = elements.last_mut() else {
                    return Err(bad("property before any element"));
                };
                element.properties.push(Property {
                    name: name.to_owned(),
                    kind,
                });
            }
            ["end_header"] => break,
            _ => return Err(bad("unknown header line")),
        }
    }
    Ok(Header {
        format: format.ok_or(PlyError::MissingFormat)?,
        elements,
        body_start: bytes.len() - lines.rest.len(),
        body_line: lines.number + 1,
    })
}

/// Parses what follows `property` on a header line: `TYPE NAME` or `list COUNT ITEM NAME`;
/// `bad` describes a malformed line.
fn parse_property<'a>(
    line: usize,
    tokens: &[&'a str],
    bad: impl Fn(&'static str) -> PlyError,
) -> Result<(Kind, &'a str), PlyError> {
    let scalar = |name: &str| {
        Scalar::from_name(name).ok_or_else(|| PlyError::UnknownType {
            line,
            name: shown(name),
        })
    };
    match *tokens {
        ["list", count, item, name] => {
            let count = scalar(count)?;
            if !count.is_integer() {
                return Err(bad("list count type must be an integer type"));
            }
            Ok((
                Kind::List {
                    count,
                    item: scalar(item)?,
                },
                name,
            ))
        }
        [ty, name] => Ok((Kind::Scalar(scalar(ty)?), name)),
        _ => Err(bad(
            "expected `property TYPE NAME` or `property list COUNT ITEM NAME`",
        )),
    }
}

// ---------------------------------------------------------------------------------------------
// Body

/// Where the wanted properties sit among the vertex element's properties.
#[derive(Debug)]
struct VertexLayout {
    xyz: [usize; 3],
    temperature: Option<usize>,
    precision: Precision,
}

impl VertexLayout {
    fn new(vertex: &Element) -> Result<Self, PlyError> {
        let find = |name: &'static str| -> Result<Option<(usize, Scalar)>, PlyError> {
            match vertex.properties.iter().position(|p| p.name == name) {
                None => Ok(None),
                Some(i) => match vertex.properties.get(i).map(|p| p.kind) {
                    Some(Kind::Scalar(s)) => Ok(Some((i, s))),
                    _ => Err(PlyError::ListCoordinate { name }),
                },
            }
        };
        let required = |name| find(name)?.ok_or(PlyError::MissingProperty { name });
        let (x, x_type) = required("x")?;
        let (y, _) = required("y")?;
        let (z, _) = required("z")?;
        Ok(Self {
            xyz: [x, y, z],
            temperature: find("temperature")?.map(|(i, _)| i),
            precision: if x_type == Scalar::F64 {
                Precision::F64
            } else {
                Precision::F32
            },
        })
    }
}

/// The vertices being collected.
struct Collector<'l> {
    layout: &'l VertexLayout,
    points: Vec<Point3<f64>>,
    temperature_k: Option<Vec<f64>>,
}

impl<'l> Collector<'l> {
    fn new(layout: &'l VertexLayout, capacity: usize) -> Self {
        Self {
            layout,
            points: Vec::with_capacity(capacity),
            temperature_k: layout.temperature.map(|_| Vec::with_capacity(capacity)),
        }
    }

    /// Takes one vertex from its property values (one per property, lists as 0).
    fn push(&mut self, values: &[f64]) {
        let value = |i: usize| values.get(i).copied().unwrap_or(f64::NAN);
        let [x, y, z] = self.layout.xyz;
        self.points.push(Point3::new(value(x), value(y), value(z)));
        if let (Some(t), Some(temperature)) = (self.layout.temperature, &mut self.temperature_k) {
            temperature.push(value(t));
        }
    }

    fn finish(self) -> PlyCloud {
        PlyCloud {
            points: self.points,
            temperature_k: self.temperature_k,
            precision: self.layout.precision,
        }
    }
}

/// A read position in a binary body.
struct Cursor<'a> {
    rest: &'a [u8],
}

impl Cursor<'_> {
    fn skip(&mut self, n: usize) -> Option<()> {
        self.rest = self.rest.get(n..)?;
        Some(())
    }

    fn array<const N: usize>(&mut self) -> Option<[u8; N]> {
        let (head, rest) = self.rest.split_first_chunk::<N>()?;
        self.rest = rest;
        Some(*head)
    }
}

/// Why one binary element could not be read.
enum Fault {
    Truncated,
    NegativeList(i64),
}

/// Reads one binary element, storing each scalar property's value in `values`.
fn read_binary_element(
    cursor: &mut Cursor<'_>,
    element: &Element,
    big_endian: bool,
    values: &mut [f64],
) -> Result<(), Fault> {
    for (property, value) in element.properties.iter().zip(values.iter_mut()) {
        match property.kind {
            Kind::Scalar(s) => *value = s.read(cursor, big_endian).ok_or(Fault::Truncated)?,
            Kind::List { count, item } => {
                let n = count.read(cursor, big_endian).ok_or(Fault::Truncated)?;
                if n < 0.0 {
                    // An integer count type: the value is an exact integer.
                    return Err(Fault::NegativeList(n as i64));
                }
                let bytes = (n as usize)
                    .checked_mul(item.size())
                    .ok_or(Fault::Truncated)?;
                cursor.skip(bytes).ok_or(Fault::Truncated)?;
            }
        }
    }
    Ok(())
}

/// Runs through `element.count` binary elements, handing each one's values to `each`.
fn walk_binary(
    cursor: &mut Cursor<'_>,
    element: &Element,
    big_endian: bool,
    mut each: impl FnMut(&[f64]),
) -> Result<(), PlyError> {
    if element.properties.is_empty() {
        return Ok(());
    }
    let mut values = vec![0.0; element.properties.len()];
    for index in 0..element.count {
        // Every element takes at least one byte, so a huge count stops at the end of the data.
        read_binary_element(cursor, element, big_endian, &mut values).map_err(
            |fault| match fault {
                Fault::Truncated => element.truncated(index),
                Fault::NegativeList(length) => PlyError::NegativeListLength {
                    element: element.name.clone(),
                    index,
                    length,
                },
            },
        )?;
        each(&values);
    }
    Ok(())
}

fn read_binary(
    body: &[u8],
    big_endian: bool,
    before: &[Element],
    vertex: &Element,
    layout: &VertexLayout,
) -> Result<PlyCloud, PlyError> {
    let mut cursor = Cursor { rest: body };
    for element in before {
        match element.fixed_stride() {
            Some(stride) if stride > 0 => {
                let fits = element
                    .count
                    .checked_mul(stride)
                    .and_then(|bytes| cursor.skip(bytes));
                if fits.is_none() {
                    return Err(element.truncated(cursor.rest.len() / stride));
                }
            }
            _ => walk_binary(&mut cursor, element, big_endian, |_| {})?,
        }
    }
    if let Some(stride) = vertex.fixed_stride() {
        let available = cursor.rest.len() / stride;
        if available < vertex.count {
            return Err(vertex.truncated(available));
        }
    }
    // min_stride ≥ 3: x y z are scalars.
    let capacity = vertex
        .count
        .min(cursor.rest.len() / vertex.min_stride().max(1));
    let mut collector = Collector::new(layout, capacity);
    walk_binary(&mut cursor, vertex, big_endian, |values| {
        collector.push(values);
    })?;
    Ok(collector.finish())
}

fn read_ascii(
    body: &[u8],
    first_line: usize,
    before: &[Element],
    vertex: &Element,
    layout: &VertexLayout,
) -> Result<PlyCloud, PlyError> {
    let mut lines = Lines {
        rest: body,
        number: first_line.saturating_sub(1),
    }
    .filter(|(_, line)| !line.trim_ascii().is_empty());
    let mut walk = |element: &Element, each: &mut dyn FnMut(&[f64])| -> Result<(), PlyError> {
        if element.properties.is_empty() {
            return Ok(());
        }
        let mut values = vec![0.0; element.properties.len()];
        for index in 0..element.count {
            let Some((number, line)) = lines.next() else {
                return Err(element.truncated(index));
            };
            let Ok(line) = std::str::from_utf8(line) else {
                return Err(PlyError::NotText { line: number });
            };
            parse_ascii_element(number, line, element, &mut values)?;
            each(&values);
        }
        Ok(())
    };
    for element in before {
        walk(element, &mut |_| {})?;
    }
    // Each ascii vertex takes at least six bytes ("0 0 0\n").
    let capacity = vertex.count.min(body.len() / 6 + 1);
    let mut collector = Collector::new(layout, capacity);
    walk(vertex, &mut |values| collector.push(values))?;
    Ok(collector.finish())
}

/// Parses one ascii line holding one element.
fn parse_ascii_element(
    number: usize,
    line: &str,
    element: &Element,
    values: &mut [f64],
) -> Result<(), PlyError> {
    let mut tokens = line.split_ascii_whitespace();
    let mut expected = 0_usize;
    let wrong_count = |expected| PlyError::WrongValueCount {
        line: number,
        element: element.name.clone(),
        expected,
        found: line.split_ascii_whitespace().count(),
    };
    let mut next = |ty: Scalar, expected: &mut usize| -> Result<f64, PlyError> {
        *expected += 1;
        let token = tokens.next().ok_or_else(|| wrong_count(*expected))?;
        ty.parse(token).ok_or_else(|| PlyError::MalformedNumber {
            line: number,
            token: shown(token),
            ty: ty.name(),
        })
    };
    for (property, value) in element.properties.iter().zip(values.iter_mut()) {
        match property.kind {
            Kind::Scalar(s) => *value = next(s, &mut expected)?,
            Kind::List { count, item } => {
                let n = next(count, &mut expected)?;
                if n < 0.0 {
                    return Err(PlyError::MalformedNumber {
                        line: number,
                        token: format!("{n}"),
                        ty: "list length",
                    });
                }
                // Stops at the first missing token, so a huge length cannot loop for long.
                for _ in 0..n as usize {
                    next(item, &mut expected)?;
                }
            }
        }
    }
    if tokens.next().is_some() {
        return Err(wrong_count(expected));
    }
    Ok(())
}
