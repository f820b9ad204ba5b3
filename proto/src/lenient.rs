//! Deserialisers that accept a CBOR integer where a float is expected.
//!
//! Many CBOR encoders (JavaScript's, Python's `cbor2` for `3` rather than `3.0`, C libraries
//! that pick the shortest form) write an integral number as a CBOR integer. ciborium refuses
//! an integer for an `f64` field, so every `f64` field of the wire types goes through these
//! functions (serialisation is unchanged: we always write floats).

use std::fmt;

use serde::de::{self, Deserialize, Deserializer, Visitor};

/// An `f64` that deserialises from any CBOR number.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Num(pub(crate) f64);

struct NumVisitor;

impl Visitor<'_> for NumVisitor {
    type Value = f64;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a number")
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<f64, E> {
        Ok(v)
    }

    fn visit_f32<E: de::Error>(self, v: f32) -> Result<f64, E> {
        Ok(f64::from(v))
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<f64, E> {
        Ok(v as f64)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<f64, E> {
        Ok(v as f64)
    }

    fn visit_u128<E: de::Error>(self, v: u128) -> Result<f64, E> {
        Ok(v as f64)
    }

    fn visit_i128<E: de::Error>(self, v: i128) -> Result<f64, E> {
        Ok(v as f64)
    }
}

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_any(NumVisitor).map(Num)
    }
}

/// For `f64` fields.
pub(crate) fn f64<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    Num::deserialize(deserializer).map(|n| n.0)
}

/// For `Option<f64>` fields (use with `#[serde(default)]`).
pub(crate) fn opt_f64<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Option<f64>, D::Error> {
    Option::<Num>::deserialize(deserializer).map(|n| n.map(|n| n.0))
}

/// For `[f64; N]` fields.
pub(crate) fn array<'de, D: Deserializer<'de>, const N: usize>(
    deserializer: D,
) -> Result<[f64; N], D::Error>
where
    [Num; N]: Deserialize<'de>,
{
    <[Num; N]>::deserialize(deserializer).map(|a| a.map(|n| n.0))
}

/// For `Vec<[f64; N]>` fields.
pub(crate) fn vec_of_arrays<'de, D: Deserializer<'de>, const N: usize>(
    deserializer: D,
) -> Result<Vec<[f64; N]>, D::Error>
where
    [Num; N]: Deserialize<'de>,
{
    Vec::<[Num; N]>::deserialize(deserializer)
        .map(|v| v.into_iter().map(|a| a.map(|n| n.0)).collect())
}
