//! The file formats firefield reads from outside (`firefield-io`): PLY clouds, NumPy `.npy`
//! arrays, ROS `camera_info` YAML and 16-bit PNG images, through the same `parse_*` /
//! `decode_*` functions the `read_*` functions call.

use firefield_io::camera_info::parse_camera_info;
use firefield_io::image::{MAX_PIXELS, decode_png_u16, encode_png_u16};
use firefield_io::npy::{NpyArray, NpyData, encode_npy, parse_npy};
use firefield_io::ply::{PlyCloud, PlyFormat, Precision, encode_ply, parse_ply};
use nalgebra::{Point2, Point3};

use crate::{Outcome, Verdict, Violation, ensure};

fn verdict<T, E>(
    target: &'static str,
    parsed: Result<T, E>,
    check: impl FnOnce(&T) -> Result<(), String>,
) -> Outcome {
    match parsed {
        Ok(value) => match check(&value) {
            Ok(()) => Ok(Verdict::Accepted),
            Err(what) => Err(Violation { target, what }),
        },
        Err(_) => Ok(Verdict::Refused),
    }
}

/// A PLY file, as `read_ply` parses it. What is accepted has one temperature per point when
/// it has temperatures, no more points than the bytes can hold (three bytes or characters per
/// vertex at least), and survives a round trip through each of the three formats as `double`
/// bit for bit (NaN as NaN).
pub fn ply(data: &[u8]) -> Outcome {
    verdict("ply", parse_ply(data), |cloud| {
        if let Some(t) = &cloud.temperature_k {
            ensure(t.len() == cloud.points.len(), || {
                format!("{} temperatures for {} points", t.len(), cloud.points.len())
            })?;
        }
        ensure(cloud.points.len().saturating_mul(3) <= data.len(), || {
            format!("{} points out of {} bytes", cloud.points.len(), data.len())
        })?;
        let exact = PlyCloud {
            precision: Precision::F64,
            ..cloud.clone()
        };
        for format in [
            PlyFormat::Ascii,
            PlyFormat::BinaryLittleEndian,
            PlyFormat::BinaryBigEndian,
        ] {
            let bytes = encode_ply(&exact, format)
                .map_err(|e| format!("cannot write the parsed cloud as {format:?}: {e}"))?;
            let back = parse_ply(&bytes)
                .map_err(|e| format!("the parsed cloud, written as {format:?}, is refused: {e}"))?;
            ensure(ply_bits(&back) == ply_bits(&exact), || {
                format!("the parsed cloud changed through {format:?}")
            })?;
        }
        Ok(())
    })
}

/// A cloud's values as bits (every NaN the same), its temperatures and its precision.
type PlyBits = (Vec<[u64; 3]>, Option<Vec<u64>>, Precision);

fn ply_bits(cloud: &PlyCloud) -> PlyBits {
    let bits = |v: f64| if v.is_nan() { u64::MAX } else { v.to_bits() };
    (
        cloud
            .points
            .iter()
            .map(|p| [bits(p.x), bits(p.y), bits(p.z)])
            .collect(),
        cloud
            .temperature_k
            .as_ref()
            .map(|t| t.iter().map(|&v| bits(v)).collect()),
        cloud.precision,
    )
}

/// A `.npy` file, as `read_npy` parses it. What is accepted holds exactly the product of its
/// shape elements, no more data than the file, and (bool arrays aside: there is no writer for
/// them) is written back by `encode_npy` as an array of the same shape and bits.
pub fn npy(data: &[u8]) -> Outcome {
    verdict("npy", parse_npy(data), |array| {
        let count = array
            .shape
            .iter()
            .try_fold(1_usize, |n, &d| n.checked_mul(d))
            .ok_or_else(|| format!("accepted shape {:?}, whose size overflows", array.shape))?;
        ensure(count == array.len(), || {
            format!("shape {:?} with {} elements", array.shape, array.len())
        })?;
        let (bits, element_bytes) = npy_bits(&array.data);
        ensure(count.saturating_mul(element_bytes) <= data.len(), || {
            format!(
                "{count} elements of {element_bytes} bytes out of a {}-byte file",
                data.len()
            )
        })?;
        let Some(written) = rewrite_npy(array) else {
            return Ok(());
        };
        let bytes = written.map_err(|e| format!("cannot write the parsed array back: {e}"))?;
        let back = parse_npy(&bytes).map_err(|e| format!("the written array is refused: {e}"))?;
        ensure(back.shape == array.shape, || {
            format!("shape {:?} came back as {:?}", array.shape, back.shape)
        })?;
        ensure(npy_bits(&back.data).0 == bits, || {
            "the elements changed through a write and a read".to_owned()
        })
    })
}

/// `encode_npy` of the array, or `None` for a bool array (no writer).
fn rewrite_npy(array: &NpyArray) -> Option<Result<Vec<u8>, firefield_io::NpyError>> {
    let shape = &array.shape;
    Some(match &array.data {
        NpyData::Bool(_) => return None,
        NpyData::U8(v) => encode_npy(shape, v),
        NpyData::I8(v) => encode_npy(shape, v),
        NpyData::U16(v) => encode_npy(shape, v),
        NpyData::I16(v) => encode_npy(shape, v),
        NpyData::U32(v) => encode_npy(shape, v),
        NpyData::I32(v) => encode_npy(shape, v),
        NpyData::I64(v) => encode_npy(shape, v),
        NpyData::U64(v) => encode_npy(shape, v),
        NpyData::F32(v) => encode_npy(shape, v),
        NpyData::F64(v) => encode_npy(shape, v),
    })
}

/// Every element's bits, and the element size in bytes.
fn npy_bits(data: &NpyData) -> (Vec<u64>, usize) {
    fn all<T: Copy>(v: &[T], bits: impl Fn(T) -> u64) -> (Vec<u64>, usize) {
        (v.iter().map(|&x| bits(x)).collect(), size_of::<T>())
    }
    match data {
        NpyData::Bool(v) => all(v, u64::from),
        NpyData::U8(v) => all(v, u64::from),
        NpyData::I8(v) => all(v, |x| x as u64),
        NpyData::U16(v) => all(v, u64::from),
        NpyData::I16(v) => all(v, |x| x as u64),
        NpyData::U32(v) => all(v, u64::from),
        NpyData::I32(v) => all(v, |x| x as u64),
        NpyData::I64(v) => all(v, |x| x as u64),
        NpyData::U64(v) => all(v, |x| x),
        NpyData::F32(v) => all(v, |x| u64::from(x.to_bits())),
        NpyData::F64(v) => all(v, f64::to_bits),
    }
}

/// A `camera_info` YAML file, as `read_camera_info` reads it (UTF-8, then parsed). What is
/// accepted is a usable camera: non-empty image, positive finite focal lengths, finite
/// principal point and distortion; the optical axis projects, finitely, onto the principal
/// point; and the camera written back as `camera_info` YAML parses to the same numbers.
pub fn camera_info(data: &[u8]) -> Outcome {
    let Ok(text) = std::str::from_utf8(data) else {
        return Ok(Verdict::Refused);
    };
    verdict("camera_info", parse_camera_info(text), |camera| {
        let d = camera.distortion();
        let numbers = [
            camera.fx(),
            camera.fy(),
            camera.cx(),
            camera.cy(),
            d.k1,
            d.k2,
            d.p1,
            d.p2,
            d.k3,
        ];
        ensure(numbers.iter().all(|v| v.is_finite()), || {
            format!("accepted non-finite intrinsics {numbers:?}")
        })?;
        ensure(camera.fx() > 0.0 && camera.fy() > 0.0, || {
            format!("accepted focal lengths {} and {}", camera.fx(), camera.fy())
        })?;
        ensure(camera.width() > 0 && camera.height() > 0, || {
            format!("accepted a {} × {} image", camera.width(), camera.height())
        })?;
        // The optical axis has x' = y' = 0, which every distortion leaves alone: it lands
        // exactly on the principal point (compared as numbers, so that -0 equals 0).
        let axis = camera.project(&Point3::new(0.0, 0.0, 1.0));
        let principal = Point2::new(camera.cx(), camera.cy());
        #[allow(clippy::float_cmp)]
        let on_principal = axis == Some(principal);
        ensure(on_principal, || {
            format!("the optical axis projects to {axis:?}, not {principal:?}")
        })?;
        // A point anywhere must not panic; off-image points give None.
        let _ = camera.pixel(&Point3::new(1.0e6, -1.0e6, 1.0));
        let ray = camera.unproject_rectified(camera.cx(), camera.cy(), 1.0);
        #[allow(clippy::float_cmp)]
        let on_axis = ray == Point3::new(0.0, 0.0, 1.0);
        ensure(on_axis, || {
            format!("the principal point unprojects to {ray:?}")
        })?;

        // Written back without skew: compare what the accessors give.
        let yaml = format!(
            "image_width: {}\nimage_height: {}\ncamera_matrix:\n  rows: 3\n  cols: 3\n  \
             data: [{:?}, 0.0, {:?}, 0.0, {:?}, {:?}, 0.0, 0.0, 1.0]\n\
             distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  \
             data: [{:?}, {:?}, {:?}, {:?}, {:?}]\n",
            camera.width(),
            camera.height(),
            camera.fx(),
            camera.cx(),
            camera.fy(),
            camera.cy(),
            d.k1,
            d.k2,
            d.p1,
            d.p2,
            d.k3,
        );
        let back = parse_camera_info(&yaml)
            .map_err(|e| format!("the camera written back is refused: {e}\n{yaml}"))?;
        let bd = back.distortion();
        let again = [
            back.fx(),
            back.fy(),
            back.cx(),
            back.cy(),
            bd.k1,
            bd.k2,
            bd.p1,
            bd.p2,
            bd.k3,
        ];
        let same = numbers
            .iter()
            .zip(&again)
            .all(|(a, b)| a.to_bits() == b.to_bits())
            && (back.width(), back.height()) == (camera.width(), camera.height());
        ensure(same, || {
            format!("the camera written back parses to {again:?}, not {numbers:?}")
        })
    })
}

/// A 16-bit single-channel PNG, as `read_png_u16` decodes it. What is accepted has one sample
/// per pixel, at most `MAX_PIXELS`, and encodes and decodes back to the same image.
pub fn png_u16(data: &[u8]) -> Outcome {
    verdict("png_u16", decode_png_u16(data), |image| {
        let pixels = u64::from(image.width) * u64::from(image.height);
        ensure(pixels <= MAX_PIXELS, || {
            format!("accepted {} × {} pixels", image.width, image.height)
        })?;
        ensure(image.data.len() as u64 == pixels, || {
            format!(
                "{} samples for {} × {} pixels",
                image.data.len(),
                image.width,
                image.height
            )
        })?;
        let bytes = encode_png_u16(image).map_err(|e| format!("cannot re-encode: {e}"))?;
        let back =
            decode_png_u16(&bytes).map_err(|e| format!("the re-encoding is refused: {e}"))?;
        ensure(&back == image, || {
            "the image changed through a re-encoding".to_owned()
        })
    })
}
