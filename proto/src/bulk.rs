//! Little-endian packing of bulk arrays into the byte strings the messages carry (docs/protocol.md,
//! "Encoding": "bulk arrays travel as CBOR byte strings (little-endian)").

use crate::ProtoError;

/// Packs `values` as consecutive little-endian f32.
#[must_use]
pub fn f32_to_le_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// Packs `values` as consecutive little-endian u16.
#[must_use]
pub fn u16_to_le_bytes(values: &[u16]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

/// Unpacks consecutive little-endian f32; the length must be a multiple of 4.
pub fn f32_from_le_bytes(bytes: &[u8]) -> Result<Vec<f32>, ProtoError> {
    multiple_of(bytes, 4)?;
    Ok(f32_le(bytes).collect())
}

/// Unpacks consecutive little-endian u16; the length must be a multiple of 2.
pub fn u16_from_le_bytes(bytes: &[u8]) -> Result<Vec<u16>, ProtoError> {
    multiple_of(bytes, 2)?;
    // chunks_exact(2) yields slices of exactly 2 bytes, so the indexing cannot fail.
    Ok(bytes
        .chunks_exact(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]))
        .collect())
}

/// Iterates the little-endian f32 of `bytes` (a trailing partial value is ignored).
pub(crate) fn f32_le(bytes: &[u8]) -> impl Iterator<Item = f32> + '_ {
    // chunks_exact(4) yields slices of exactly 4 bytes, so the indexing cannot fail.
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
}

fn multiple_of(bytes: &[u8], size: usize) -> Result<(), ProtoError> {
    if bytes.len() % size == 0 {
        Ok(())
    } else {
        Err(ProtoError::Invalid {
            field: "data".to_owned(),
            reason: format!(
                "{} bytes is not a whole number of {size}-byte values",
                bytes.len()
            ),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_is_little_endian() {
        let v = [1.0_f32, -2.5, 1e30];
        let b = f32_to_le_bytes(&v);
        assert_eq!(&b[..4], &1.0_f32.to_le_bytes());
        assert_eq!(f32_from_le_bytes(&b).unwrap(), v);
        let d = [0_u16, 1, 0xABCD];
        let b = u16_to_le_bytes(&d);
        assert_eq!(&b[4..], &[0xCD, 0xAB]);
        assert_eq!(u16_from_le_bytes(&b).unwrap(), d);
        assert!(f32_from_le_bytes(&[0; 5]).is_err());
        assert!(u16_from_le_bytes(&[0; 3]).is_err());
    }
}
