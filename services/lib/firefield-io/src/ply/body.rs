//! The PLY body: the `vertex` element's values read in ascii or binary, the other elements
//! skipped.

use nalgebra::Point3;

use super::header::{Element, Kind, Lines, Scalar, shown};
use super::{PlyCloud, PlyError, Precision};

/// Where the wanted properties sit among the vertex element's properties.
#[derive(Debug)]
pub(super) struct VertexLayout {
    pub(super) xyz: [usize; 3],
    pub(super) temperature: Option<usize>,
    pub(super) precision: Precision,
}

impl VertexLayout {
    pub(super) fn new(vertex: &Element) -> Result<Self, PlyError> {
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
pub(super) struct Collector<'l> {
    pub(super) layout: &'l VertexLayout,
    pub(super) points: Vec<Point3<f64>>,
    pub(super) temperature_k: Option<Vec<f64>>,
}

impl<'l> Collector<'l> {
    pub(super) fn new(layout: &'l VertexLayout, capacity: usize) -> Self {
        Self {
            layout,
            points: Vec::with_capacity(capacity),
            temperature_k: layout.temperature.map(|_| Vec::with_capacity(capacity)),
        }
    }

    /// Takes one vertex from its property values (one per property, lists as 0).
    pub(super) fn push(&mut self, values: &[f64]) {
        let value = |i: usize| values.get(i).copied().unwrap_or(f64::NAN);
        let [x, y, z] = self.layout.xyz;
        self.points.push(Point3::new(value(x), value(y), value(z)));
        if let (Some(t), Some(temperature)) = (self.layout.temperature, &mut self.temperature_k) {
            temperature.push(value(t));
        }
    }

    pub(super) fn finish(self) -> PlyCloud {
        PlyCloud {
            points: self.points,
            temperature_k: self.temperature_k,
            precision: self.layout.precision,
        }
    }
}

/// A read position in a binary body.
pub(super) struct Cursor<'a> {
    pub(super) rest: &'a [u8],
}

impl Cursor<'_> {
    pub(super) fn skip(&mut self, n: usize) -> Option<()> {
        self.rest = self.rest.get(n..)?;
        Some(())
    }

    pub(super) fn array<const N: usize>(&mut self) -> Option<[u8; N]> {
        let (head, rest) = self.rest.split_first_chunk::<N>()?;
        self.rest = rest;
        Some(*head)
    }
}

/// Why one binary element could not be read.
pub(super) enum Fault {
    Truncated,
    NegativeList(i64),
}

/// Reads one binary element, storing each scalar property's value in `values`.
pub(super) fn read_binary_element(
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
pub(super) fn walk_binary(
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

pub(super) fn read_binary(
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

pub(super) fn read_ascii(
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
pub(super) fn parse_ascii_element(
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
