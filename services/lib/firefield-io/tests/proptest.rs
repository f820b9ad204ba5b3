//! Properties: the parsers never panic on hostile bytes, and random clouds and arrays round-trip.

// Tests: a failed unwrap is a failed test, and values are compared bit-exactly on purpose.
#![allow(clippy::unwrap_used, clippy::float_cmp)]

use firefield_io::camera_info::parse_camera_info;
use firefield_io::npy::{NpyData, encode_npy, parse_npy};
use firefield_io::ply::{PlyCloud, PlyFormat, Precision, encode_ply, parse_ply};
use nalgebra::Point3;
use proptest::prelude::*;

const PLY_PREFIXES: [&str; 5] = [
    "",
    "ply\nformat ascii 1.0\nelement vertex 3\n",
    "ply\nformat binary_little_endian 1.0\nelement face 2\nproperty list uchar int v\n\
     element vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
    "ply\r\nformat binary_big_endian 1.0\r\nelement vertex 1000000000\r\nproperty double x\r\n\
     property double y\r\nproperty double z\r\nproperty uchar temperature\r\nend_header\r\n",
    "ply\nformat ascii 1.0\nelement vertex 2\nproperty int x\nproperty int y\nproperty int z\n\
     end_header\n",
];

const NPY_PREFIXES: [&[u8]; 4] = [
    b"",
    b"\x93NUMPY\x01\x00",
    b"\x93NUMPY\x01\x00\x40\x00{'descr': '<f4', 'fortran_order': True, 'shape': (",
    b"\x93NUMPY\x02\x00\x10\x00\x00\x00{'descr': '|b1', ",
];

/// A valid camera_info file, to damage.
const CAMERA_INFO: &str = "image_width: 640\nimage_height: 512\ncamera_name: thermal\n\
camera_matrix:\n  rows: 3\n  cols: 3\n  data: [500, 0, 319.5, 0, 501.5, 255.5, 0, 0, 1]\n\
distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  \
data: [-0.1, 0.01, 0.001, -0.001, 0]\n";

fn format() -> impl Strategy<Value = PlyFormat> {
    prop_oneof![
        Just(PlyFormat::Ascii),
        Just(PlyFormat::BinaryLittleEndian),
        Just(PlyFormat::BinaryBigEndian),
    ]
}

/// A valid file with some bytes overwritten and possibly cut short.
fn mutate(mut bytes: Vec<u8>, edits: &[(usize, u8)], keep: usize) -> Vec<u8> {
    for &(at, value) in edits {
        if !bytes.is_empty() {
            let at = at % bytes.len();
            bytes[at] = value;
        }
    }
    bytes.truncate(keep.max(1));
    bytes
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn ply_parse_never_panics(prefix in 0..PLY_PREFIXES.len(), tail in prop::collection::vec(any::<u8>(), 0..256)) {
        let mut bytes = PLY_PREFIXES[prefix].as_bytes().to_vec();
        bytes.extend(tail);
        let _ = parse_ply(&bytes);
    }

    #[test]
    fn ply_parse_never_panics_on_damaged_files(
        format in format(),
        n in 0_usize..6,
        edits in prop::collection::vec((any::<usize>(), any::<u8>()), 1..6),
        keep in any::<usize>(),
    ) {
        let points = (0..n).map(|i| Point3::new(i as f64, 1.0, -2.5)).collect();
        let cloud = PlyCloud::with_temperature(points, vec![300.0; n], Precision::F32).unwrap();
        let bytes = encode_ply(&cloud, format).unwrap();
        let keep = keep % (bytes.len() + 1);
        let _ = parse_ply(&mutate(bytes, &edits, keep));
    }

    #[test]
    fn npy_parse_never_panics(prefix in 0..NPY_PREFIXES.len(), tail in prop::collection::vec(any::<u8>(), 0..256)) {
        let mut bytes = NPY_PREFIXES[prefix].to_vec();
        bytes.extend(tail);
        let _ = parse_npy(&bytes);
    }

    #[test]
    fn npy_parse_never_panics_on_damaged_files(
        shape in prop::collection::vec(0_usize..4, 0..4),
        edits in prop::collection::vec((any::<usize>(), any::<u8>()), 1..6),
        keep in any::<usize>(),
    ) {
        let n = shape.iter().product();
        let bytes = encode_npy(&shape, &vec![1.0_f64; n]).unwrap();
        let keep = keep % (bytes.len() + 1);
        let _ = parse_npy(&mutate(bytes, &edits, keep));
    }

    #[test]
    fn random_clouds_round_trip(
        format in format(),
        double in any::<bool>(),
        values in prop::collection::vec(any::<[u64; 4]>(), 0..40),
        temperature in any::<bool>(),
    ) {
        // Any bit pattern, NaN payloads aside (their bits need not survive text).
        let value = |bits: u64| {
            let v = if double { f64::from_bits(bits) } else { f64::from(f32::from_bits(bits as u32)) };
            if v.is_nan() { f64::NAN } else { v }
        };
        let precision = if double { Precision::F64 } else { Precision::F32 };
        let points = values.iter().map(|v| Point3::new(value(v[0]), value(v[1]), value(v[2]))).collect();
        let cloud = PlyCloud {
            points,
            temperature_k: temperature.then(|| values.iter().map(|v| value(v[3])).collect()),
            precision,
        };
        let back = parse_ply(&encode_ply(&cloud, format).unwrap()).unwrap();
        let canonical = |c: &PlyCloud| {
            let bits = |v: f64| if v.is_nan() { u64::MAX } else { v.to_bits() };
            let points: Vec<_> = c.points.iter().map(|p| [bits(p.x), bits(p.y), bits(p.z)]).collect();
            let t: Option<Vec<_>> = c.temperature_k.as_ref().map(|t| t.iter().map(|&v| bits(v)).collect());
            (points, t, c.precision)
        };
        prop_assert_eq!(canonical(&back), canonical(&cloud));
    }

    #[test]
    fn random_arrays_round_trip(shape in prop::collection::vec(0_usize..5, 0..4), seed in any::<u64>()) {
        let n: usize = shape.iter().product();
        let values: Vec<i64> = (0..n as u64).map(|i| (seed ^ i.wrapping_mul(0x9e37_79b9_7f4a_7c15)) as i64).collect();
        let array = parse_npy(&encode_npy(&shape, &values).unwrap()).unwrap();
        prop_assert_eq!(array.shape, shape);
        prop_assert_eq!(array.data, NpyData::I64(values));
    }

    #[test]
    fn camera_info_parse_never_panics_on_damaged_files(
        edits in prop::collection::vec((any::<usize>(), any::<u8>()), 0..8),
        keep in 0..400_usize,
    ) {
        let bytes = mutate(CAMERA_INFO.as_bytes().to_vec(), &edits, keep);
        let _ = parse_camera_info(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn camera_info_parse_never_panics_on_hostile_numbers(
        width in prop_oneof![Just("0".to_owned()), Just("-1".to_owned()), Just("1e308".to_owned()),
            Just("4294967296".to_owned()), Just(".nan".to_owned()), "[0-9]{1,12}"],
        entry in prop_oneof![Just(".inf".to_owned()), Just("-.inf".to_owned()), Just(".nan".to_owned()),
            Just("1e400".to_owned()), Just("~".to_owned()), Just("[1, 2]".to_owned()), "-?[0-9]{1,4}(\\.[0-9]{1,4})?"],
        rows in 0..6_u32,
    ) {
        let text = format!(
            "image_width: {width}\nimage_height: 512\ncamera_matrix:\n  rows: {rows}\n  cols: 3\n  \
             data: [{entry}, 0, 319.5, 0, {entry}, 255.5, 0, 0, 1]\ndistortion_model: plumb_bob\n\
             distortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [{entry}, 0, 0, 0, 0]\n"
        );
        let _ = parse_camera_info(&text);
    }
}
