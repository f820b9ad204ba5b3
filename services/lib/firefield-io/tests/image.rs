//! 16-bit PNG reader and writer.

// Tests: a failed unwrap is a failed test, and values are compared bit-exactly on purpose.
#![allow(clippy::unwrap_used, clippy::float_cmp)]

use firefield_io::IoError;
use firefield_io::image::{
    Gray16, ImageError, MAX_PIXELS, decode_png_u16, encode_png_u16, read_png_u16, write_png_u16,
};

fn hex(text: &str) -> Vec<u8> {
    (0..text.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&text[i..i + 2], 16).unwrap())
        .collect()
}

/// `Image.fromarray(np.array([[1, 2, 300], [4, 5, 60000]], np.uint16)).save(...)` with Pillow.
const PIL_GRAY16: &str = "89504e470d0a1a0a0000000d4948445200000003000000021000000000e88fe585000000\
                          1649444154789c636460646064d462616066607c69020003bf015483ab5b2d00000000\
                          49454e44ae426082";
/// `Image.fromarray(np.zeros((2, 3, 3), np.uint8))`: 8-bit RGB.
const PIL_RGB8: &str = "89504e470d0a1a0a0000000d49484452000000030000000208020000001216f14d0000000b\
                        49444154789c6360c00400001400017dfe1eee0000000049454e44ae426082";

#[test]
fn decodes_a_png_written_by_pillow() {
    let image = decode_png_u16(&hex(PIL_GRAY16)).unwrap();
    assert_eq!((image.width, image.height), (3, 2));
    assert_eq!(image.data, vec![1, 2, 300, 4, 5, 60000]);
    assert_eq!(image.get(2, 1), Some(60000));
    assert_eq!(image.get(0, 1), Some(4));
    assert_eq!(image.get(3, 0), None);
    assert_eq!(image.get(0, 2), None);
}

#[test]
fn round_trips_through_a_file() {
    let image = Gray16 {
        width: 5,
        height: 3,
        data: (0..15).map(|i| u16::MAX - i * 4099).collect(),
    };
    assert_eq!(
        decode_png_u16(&encode_png_u16(&image).unwrap()).unwrap(),
        image
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("depth.png");
    write_png_u16(&path, &image).unwrap();
    assert_eq!(read_png_u16(&path).unwrap(), image);
}

#[test]
fn rejects_other_pixel_formats_with_the_path() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("depth.png");
    std::fs::write(&path, hex(PIL_RGB8)).unwrap();
    let error = read_png_u16(&path).unwrap_err();
    assert!(matches!(
        error,
        IoError::Image {
            error: ImageError::WrongFormat { bits: 8, .. },
            ..
        }
    ));
    assert_eq!(
        error.to_string(),
        format!(
            "{}: expected a 16-bit single-channel PNG, found 8-bit RGB",
            path.display()
        )
    );
}

#[test]
fn rejects_encoding_a_wrong_sized_image() {
    let image = Gray16 {
        width: 4,
        height: 4,
        data: vec![0; 15],
    };
    assert_eq!(
        encode_png_u16(&image).unwrap_err().to_string(),
        "image of 4x4 pixels has 15 samples"
    );
}

/// A valid PNG signature and IHDR claiming `width × height` 16-bit grayscale, and no data.
fn header_only(width: u32, height: u32) -> Vec<u8> {
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend_from_slice(&width.to_be_bytes());
    ihdr.extend_from_slice(&height.to_be_bytes());
    ihdr.extend_from_slice(&[16, 0, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend_from_slice(&13_u32.to_be_bytes());
    png.extend_from_slice(&ihdr);
    png.extend_from_slice(&crc32(&ihdr).to_be_bytes());
    png
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = !0_u32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xedb8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

#[test]
fn hostile_headers_fail_without_allocating() {
    let error = decode_png_u16(&header_only(1 << 20, 1 << 20)).unwrap_err();
    assert!(
        matches!(
            error,
            ImageError::TooLarge {
                width: 1_048_576,
                height: 1_048_576
            }
        ),
        "{error}"
    );
    assert!(error.to_string().contains(&MAX_PIXELS.to_string()));
    // Within the limit but without data: a decoding error.
    assert!(matches!(
        decode_png_u16(&header_only(64, 64)).unwrap_err(),
        ImageError::Decode(_)
    ));
    assert!(matches!(
        decode_png_u16(b"not a png").unwrap_err(),
        ImageError::Decode(_)
    ));
    assert!(matches!(
        decode_png_u16(&[]).unwrap_err(),
        ImageError::Decode(_)
    ));
}
