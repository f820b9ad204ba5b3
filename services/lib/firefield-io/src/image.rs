//! 16-bit single-channel PNG images (depth in millimetres, thermal counts).

use std::path::Path;

use png::{BitDepth, ColorType};

use crate::error::{IoError, read_bytes, write_bytes};

/// Largest image accepted, in pixels (8192 × 8192, 128 MiB of samples): a hostile header
/// cannot make the decoder allocate more.
pub const MAX_PIXELS: u64 = 1 << 26;

/// Most bytes the PNG decoder may allocate for its own buffers (chunks, metadata).
const DECODER_LIMIT_BYTES: usize = 64 << 20;

/// A 16-bit single-channel image.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Gray16 {
    pub width: u32,
    pub height: u32,
    /// `width × height` samples, row-major (row 0 first).
    pub data: Vec<u16>,
}

impl Gray16 {
    /// The sample at column `u`, row `v`.
    #[must_use]
    pub fn get(&self, u: u32, v: u32) -> Option<u16> {
        if u >= self.width || v >= self.height {
            return None;
        }
        let index = u64::from(v) * u64::from(self.width) + u64::from(u);
        self.data.get(usize::try_from(index).ok()?).copied()
    }
}

/// Why bytes are not a readable 16-bit single-channel PNG, or an image cannot be encoded.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    #[error("expected a 16-bit single-channel PNG, found {bits}-bit {color}")]
    WrongFormat { bits: u8, color: &'static str },
    #[error("PNG of {width}x{height} pixels is larger than the {MAX_PIXELS}-pixel limit")]
    TooLarge { width: u32, height: u32 },
    #[error("image of {width}x{height} pixels has {found} samples")]
    SizeMismatch {
        width: u32,
        height: u32,
        found: usize,
    },
    #[error("invalid PNG: {0}")]
    Decode(png::DecodingError),
    #[error("cannot encode PNG: {0}")]
    Encode(png::EncodingError),
}

// Hand-written rather than `#[from]`, which would also make the inner error the `source()`
// of an error whose message already includes it.
impl From<png::DecodingError> for ImageError {
    fn from(error: png::DecodingError) -> Self {
        Self::Decode(error)
    }
}

impl From<png::EncodingError> for ImageError {
    fn from(error: png::EncodingError) -> Self {
        Self::Encode(error)
    }
}

fn color_name(color: ColorType) -> &'static str {
    match color {
        ColorType::Grayscale => "grayscale",
        ColorType::Rgb => "RGB",
        ColorType::Indexed => "indexed",
        ColorType::GrayscaleAlpha => "grayscale+alpha",
        ColorType::Rgba => "RGBA",
    }
}

/// Decodes a 16-bit single-channel PNG held in memory.
pub fn decode_png_u16(bytes: &[u8]) -> Result<Gray16, ImageError> {
    let mut decoder = png::Decoder::new_with_limits(
        bytes,
        png::Limits {
            bytes: DECODER_LIMIT_BYTES,
        },
    );
    decoder.set_transformations(png::Transformations::IDENTITY);
    let info = decoder.read_header_info()?;
    let (width, height) = (info.width, info.height);
    if info.color_type != ColorType::Grayscale || info.bit_depth != BitDepth::Sixteen {
        return Err(ImageError::WrongFormat {
            bits: info.bit_depth as u8,
            color: color_name(info.color_type),
        });
    }
    let pixels = u64::from(width) * u64::from(height);
    if pixels > MAX_PIXELS {
        return Err(ImageError::TooLarge { width, height });
    }
    let mut reader = decoder.read_info()?;
    // Bounded by MAX_PIXELS above.
    let mut buffer = vec![0_u8; reader.output_buffer_size()];
    let frame = reader.next_frame(&mut buffer)?;
    let samples = buffer.get(..frame.buffer_size()).unwrap_or_default();
    let data = samples
        .chunks_exact(2)
        .map(|pair| pair.try_into().map_or(0, u16::from_be_bytes))
        .collect();
    Ok(Gray16 {
        width,
        height,
        data,
    })
}

/// Reads a 16-bit single-channel PNG file.
pub fn read_png_u16(path: &Path) -> Result<Gray16, IoError> {
    decode_png_u16(&read_bytes(path)?).map_err(|error| IoError::Image {
        path: path.to_path_buf(),
        error,
    })
}

/// Encodes a 16-bit grayscale PNG.
pub fn encode_png_u16(image: &Gray16) -> Result<Vec<u8>, ImageError> {
    let expected = u64::from(image.width) * u64::from(image.height);
    if u64::try_from(image.data.len()).ok() != Some(expected) {
        return Err(ImageError::SizeMismatch {
            width: image.width,
            height: image.height,
            found: image.data.len(),
        });
    }
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, image.width, image.height);
    encoder.set_color(ColorType::Grayscale);
    encoder.set_depth(BitDepth::Sixteen);
    let mut writer = encoder.write_header()?;
    let samples: Vec<u8> = image.data.iter().flat_map(|v| v.to_be_bytes()).collect();
    writer.write_image_data(&samples)?;
    writer.finish()?;
    Ok(out)
}

/// Writes a 16-bit grayscale PNG file.
pub fn write_png_u16(path: &Path, image: &Gray16) -> Result<(), IoError> {
    let bytes = encode_png_u16(image).map_err(|error| IoError::Image {
        path: path.to_path_buf(),
        error,
    })?;
    write_bytes(path, &bytes)
}
