//! The PLY header: the scalar types, the elements and their properties, as declared.

use super::*;

/// Declares the PLY scalar types once: their header names, sizes, binary and ascii decoding.
macro_rules! scalars {
    ($($variant:ident: $ty:ty, $name:literal $(| $alias:literal)*;)+) => {
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub(super) enum Scalar { $($variant),+ }

        impl Scalar {
            pub(super) fn from_name(name: &str) -> Option<Self> {
                match name {
                    $($name $(| $alias)* => Some(Self::$variant),)+
                    _ => None,
                }
            }

            pub(super) fn name(self) -> &'static str {
                match self { $(Self::$variant => $name,)+ }
            }

            pub(super) fn size(self) -> usize {
                match self { $(Self::$variant => size_of::<$ty>(),)+ }
            }

            /// Reads one value, or `None` when the data ends first.
            pub(super) fn read(self, cursor: &mut Cursor<'_>, big_endian: bool) -> Option<f64> {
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
            pub(super) fn parse(self, token: &str) -> Option<f64> {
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
    pub(super) fn is_integer(self) -> bool {
        !matches!(self, Self::F32 | Self::F64)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Kind {
    Scalar(Scalar),
    List { count: Scalar, item: Scalar },
}

#[derive(Debug)]
pub(super) struct Property {
    pub(super) name: String,
    pub(super) kind: Kind,
}

#[derive(Debug)]
pub(super) struct Element {
    pub(super) name: String,
    pub(super) count: usize,
    pub(super) properties: Vec<Property>,
}

impl Element {
    /// Bytes per element in a binary body when it has no list property.
    pub(super) fn fixed_stride(&self) -> Option<usize> {
        self.properties
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(s) => Some(s.size()),
                Kind::List { .. } => None,
            })
            .sum()
    }

    /// The fewest bytes one element takes in a binary body (empty lists).
    pub(super) fn min_stride(&self) -> usize {
        self.properties
            .iter()
            .map(|p| match p.kind {
                Kind::Scalar(s) | Kind::List { count: s, .. } => s.size(),
            })
            .sum()
    }

    pub(super) fn truncated(&self, found: usize) -> PlyError {
        PlyError::Truncated {
            element: self.name.clone(),
            expected: self.count,
            found,
        }
    }
}

#[derive(Debug)]
pub(super) struct Header {
    pub(super) format: PlyFormat,
    pub(super) elements: Vec<Element>,
    /// Byte offset of the body.
    pub(super) body_start: usize,
    /// Line number (1-based) of the first body line, for ascii error messages.
    pub(super) body_line: usize,
}

/// Lines of a byte buffer, numbered from 1, without their `\n` or `\r\n`.
pub(super) struct Lines<'a> {
    pub(super) rest: &'a [u8],
    pub(super) number: usize,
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
pub(super) fn shown(text: &str) -> String {
    const MAX: usize = 80;
    let mut escaped: String = text.escape_debug().take(MAX + 1).collect();
    if escaped.chars().count() > MAX {
        escaped = escaped.chars().take(MAX).chain("...".chars()).collect();
    }
    escaped
}

pub(super) fn parse_header(bytes: &[u8]) -> Result<Header, PlyError> {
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
pub(super) fn parse_property<'a>(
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
