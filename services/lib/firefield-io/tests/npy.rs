//! `.npy` reader and writer: round trips for each element type and shape, hand-written headers
//! (big-endian, bool, Fortran order, versions 2.0 and 3.0), every error path, conformance files.

// Tests: a failed unwrap is a failed test, and values are compared bit-exactly on purpose.
#![allow(clippy::unwrap_used, clippy::float_cmp)]

use std::path::Path;

use firefield_io::IoError;
use firefield_io::npy::{
    NpyArray, NpyData, NpyElement, NpyError, encode_npy, parse_npy, read_npy, write_npy,
};

fn data(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../tests/data/conformance")
        .join(name)
}

/// A `.npy` file with a version-1.0 header holding `dict`, unpadded, and `body`.
fn npy_v1(dict: &str, body: &[u8]) -> Vec<u8> {
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&u16::try_from(dict.len()).unwrap().to_le_bytes());
    bytes.extend_from_slice(dict.as_bytes());
    bytes.extend_from_slice(body);
    bytes
}

fn npy_v2(major: u8, dict: &str, body: &[u8]) -> Vec<u8> {
    let mut bytes = vec![0x93, b'N', b'U', b'M', b'P', b'Y', major, 0];
    bytes.extend_from_slice(&u32::try_from(dict.len()).unwrap().to_le_bytes());
    bytes.extend_from_slice(dict.as_bytes());
    bytes.extend_from_slice(body);
    bytes
}

const SHAPES: [&[usize]; 6] = [&[], &[0], &[5], &[2, 3], &[2, 0, 3], &[3, 1, 2, 2]];

fn round_trip<T: NpyElement>(make: impl Fn(usize) -> T, wrap: impl Fn(Vec<T>) -> NpyData) {
    for shape in SHAPES {
        let n = shape.iter().product();
        let values: Vec<T> = (0..n).map(&make).collect();
        let bytes = encode_npy(shape, &values).unwrap();
        // Version 1.0, header (magic included) padded to 64 bytes, ending in '\n'.
        assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
        let header_len = usize::from(u16::from_le_bytes([bytes[8], bytes[9]]));
        assert_eq!((10 + header_len) % 64, 0, "{shape:?}");
        assert_eq!(bytes[10 + header_len - 1], b'\n');
        assert_eq!(bytes.len(), 10 + header_len + n * size_of::<T>());
        let array = parse_npy(&bytes).unwrap();
        assert_eq!(array.shape, shape);
        assert_eq!(array.data, wrap(values));
        assert_eq!(array.dtype_name(), T::DESCR);
        assert_eq!(array.len(), n);
    }
}

#[test]
fn round_trips_every_element_type_and_shape() {
    round_trip(|i| i as u8 ^ 0xa5, NpyData::U8);
    round_trip(|i| (i as i8).wrapping_mul(-13), NpyData::I8);
    round_trip(|i| u16::MAX - i as u16 * 1000, NpyData::U16);
    round_trip(|i| i16::MIN + i as i16, NpyData::I16);
    round_trip(|i| u32::MAX - i as u32, NpyData::U32);
    round_trip(|i| i32::MIN + i as i32 * 7, NpyData::I32);
    round_trip(|i| u64::MAX - i as u64, NpyData::U64);
    round_trip(|i| i64::MIN + i as i64, NpyData::I64);
    round_trip(|i| i as f32 / 3.0 - 1e-30, NpyData::F32);
    round_trip(|i| (i as f64).sqrt() * -1e300, NpyData::F64);
}

#[test]
fn writes_numpy_header_text() {
    let bytes = encode_npy(&[200, 200], &vec![0_f32; 40000]).unwrap();
    assert_eq!(bytes.len(), 128 + 160_000);
    let header = std::str::from_utf8(&bytes[10..128]).unwrap();
    assert!(header.starts_with("{'descr': '<f4', 'fortran_order': False, 'shape': (200, 200), }"));
    assert!(
        header
            .trim_end_matches('\n')
            .trim_end_matches(' ')
            .ends_with('}')
    );
    let one_d = encode_npy(&[3], &[1_u8, 2, 3]).unwrap();
    assert!(
        std::str::from_utf8(&one_d[10..64])
            .unwrap()
            .contains("'shape': (3,)")
    );
    let scalar = encode_npy(&[], &[1.5_f64]).unwrap();
    assert!(
        std::str::from_utf8(&scalar[10..64])
            .unwrap()
            .contains("'shape': ()")
    );
}

#[test]
fn nan_and_infinity_are_kept() {
    let values = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -0.0];
    let array = parse_npy(&encode_npy(&[4], &values).unwrap()).unwrap();
    let NpyData::F32(read) = array.data else {
        panic!("{array:?}")
    };
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&read), bits(&values));
}

#[test]
fn file_round_trip_and_path_in_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("grid.npy");
    write_npy(&path, &[2, 2], &[1_i32, 2, 3, 4]).unwrap();
    assert_eq!(
        read_npy(&path).unwrap().data,
        NpyData::I32(vec![1, 2, 3, 4])
    );

    let error = write_npy(&path, &[2, 3], &[1_i32, 2, 3, 4]).unwrap_err();
    assert_eq!(
        error.to_string(),
        format!(
            "{}: shape (2, 3) holds 6 elements, data has 4",
            path.display()
        )
    );
    std::fs::write(&path, b"PK\x03\x04").unwrap();
    let error = read_npy(&path).unwrap_err();
    assert!(matches!(
        error,
        IoError::Npy {
            error: NpyError::NotNpy,
            ..
        }
    ));
    assert_eq!(
        error.to_string(),
        format!(
            "{}: not a NumPy .npy file: it does not start with \\x93NUMPY",
            path.display()
        )
    );
    assert!(matches!(
        read_npy(&dir.path().join("nope.npy")),
        Err(IoError::Read { .. })
    ));
}

#[test]
fn encode_checks_the_shape() {
    assert_eq!(
        encode_npy(&[3], &[1_u8, 2]).unwrap_err(),
        NpyError::ShapeMismatch {
            shape: "(3,)".into(),
            expected: 3,
            found: 2
        }
    );
    assert_eq!(
        encode_npy::<u8>(&[], &[]).unwrap_err(),
        NpyError::ShapeMismatch {
            shape: "()".into(),
            expected: 1,
            found: 0
        }
    );
    assert!(matches!(
        encode_npy::<u8>(&[usize::MAX, 2], &[]).unwrap_err(),
        NpyError::ShapeOverflow { .. }
    ));
}

#[test]
fn big_endian_and_byte_order_free_descriptors() {
    let mut body = Vec::new();
    for v in [1.5_f32, -2.0, 1e-3] {
        body.extend_from_slice(&v.to_be_bytes());
    }
    let array = parse_npy(&npy_v1(
        "{'descr': '>f4', 'fortran_order': False, 'shape': (3,), }",
        &body,
    ))
    .unwrap();
    assert_eq!(array.data, NpyData::F32(vec![1.5, -2.0, 1e-3]));
    assert_eq!(array.dtype_name(), "<f4");

    let mut body = Vec::new();
    for v in [-5_i64, 1 << 40] {
        body.extend_from_slice(&v.to_be_bytes());
    }
    let array = parse_npy(&npy_v1(
        "{'descr':'>i8','fortran_order':False,'shape':(2,)}",
        &body,
    ))
    .unwrap();
    assert_eq!(array.data, NpyData::I64(vec![-5, 1 << 40]));
    assert_eq!(array.to_f64(), vec![-5.0, 1_099_511_627_776.0]);

    let array = parse_npy(&npy_v1(
        "{'descr': '|b1', 'fortran_order': False, 'shape': (2, 2), }\n",
        &[0, 1, 1, 0],
    ))
    .unwrap();
    assert_eq!(array.data, NpyData::Bool(vec![false, true, true, false]));
    assert_eq!(array.to_f64(), vec![0.0, 1.0, 1.0, 0.0]);
    assert_eq!(array.dtype_name(), "|b1");

    let array = parse_npy(&npy_v1(
        "{\"descr\": \"|u1\", \"shape\": (3L,), \"fortran_order\": False}",
        &[7, 8, 9],
    ))
    .unwrap();
    assert_eq!(array.data, NpyData::U8(vec![7, 8, 9]));

    let array = parse_npy(&npy_v1(
        "{'descr': '<u2', 'fortran_order': False, 'shape': (1,), }",
        &[1, 2],
    ))
    .unwrap();
    assert_eq!(array.data, NpyData::U16(vec![0x0201]));
}

#[test]
fn fortran_order_is_transposed_into_c_order() {
    // np.asfortranarray(np.arange(6).reshape(2, 3)) stores 0 3 1 4 2 5.
    let body: Vec<u8> = [0_i16, 3, 1, 4, 2, 5]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let array = parse_npy(&npy_v1(
        "{'descr': '<i2', 'fortran_order': True, 'shape': (2, 3), }",
        &body,
    ))
    .unwrap();
    assert_eq!(array.shape, vec![2, 3]);
    assert_eq!(array.data, NpyData::I16(vec![0, 1, 2, 3, 4, 5]));

    // 3-D: element (i, j, k) = 100 i + 10 j + k of shape (2, 3, 4), stored first index fastest.
    let (a, b, c) = (2, 3, 4);
    let mut stored = Vec::new();
    for k in 0..c {
        for j in 0..b {
            for i in 0..a {
                stored.push(f64::from(100 * i + 10 * j + k));
            }
        }
    }
    let body: Vec<u8> = stored.iter().flat_map(|v| v.to_le_bytes()).collect();
    let array = parse_npy(&npy_v1(
        "{'descr': '<f8', 'fortran_order': True, 'shape': (2, 3, 4), }",
        &body,
    ))
    .unwrap();
    let mut expected = Vec::new();
    for i in 0..a {
        for j in 0..b {
            for k in 0..c {
                expected.push(f64::from(100 * i + 10 * j + k));
            }
        }
    }
    assert_eq!(array.data, NpyData::F64(expected));

    // Fortran order of 1-D and empty arrays is the identity.
    let array = parse_npy(&npy_v1(
        "{'descr': '|u1', 'fortran_order': True, 'shape': (3,), }",
        &[1, 2, 3],
    ))
    .unwrap();
    assert_eq!(array.data, NpyData::U8(vec![1, 2, 3]));
    let array = parse_npy(&npy_v1(
        "{'descr': '|u1', 'fortran_order': True, 'shape': (3, 0), }",
        &[],
    ))
    .unwrap();
    assert!(array.is_empty());
}

#[test]
fn version_2_and_3_headers() {
    let dict = "{'descr': '<u4', 'fortran_order': False, 'shape': (2,), }          \n";
    let body: Vec<u8> = [7_u32, 1 << 31]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    for major in [2, 3] {
        let array = parse_npy(&npy_v2(major, dict, &body)).unwrap();
        assert_eq!(array.data, NpyData::U32(vec![7, 1 << 31]));
    }
}

#[test]
fn header_errors() {
    let err = |bytes: &[u8]| parse_npy(bytes).unwrap_err();
    let body = [0_u8; 16];
    assert_eq!(err(b""), NpyError::NotNpy);
    assert_eq!(err(b"ply\n"), NpyError::NotNpy);
    assert_eq!(err(b"\x93NUMPY\x01"), NpyError::NotNpy);
    assert_eq!(err(b"\x93NUMPY\x01\x00\x05"), NpyError::NotNpy);
    assert_eq!(
        err(b"\x93NUMPY\x04\x00\x00\x00"),
        NpyError::UnsupportedVersion { major: 4, minor: 0 }
    );
    assert_eq!(
        err(b"\x93NUMPY\x01\x00\x40\x00{'descr'"),
        NpyError::TruncatedHeader {
            header_len: 64,
            found: 8
        }
    );
    assert_eq!(
        err(&npy_v1(
            "{'descr': '|O', 'fortran_order': False, 'shape': (2,), }",
            &body
        ))
        .to_string(),
        "object arrays (dtype `|O`) are not supported"
    );
    assert_eq!(
        err(&npy_v1(
            "{'descr': [('x', '<f4'), ('y', '<f4')], 'fortran_order': False, 'shape': (2,), }",
            &body
        )),
        NpyError::StructuredDtype
    );
    for descr in ["<f2", "<c8", "<U5", "|S3", "<M8[ns]", "|V4", ""] {
        let dict = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': (1,), }}");
        assert_eq!(
            err(&npy_v1(&dict, &body)),
            NpyError::UnsupportedDtype(descr.into()),
            "{descr}"
        );
    }
    assert_eq!(
        err(&npy_v1("{'descr': '<f4', 'shape': (1,), }", &body)),
        NpyError::MissingKey("fortran_order")
    );
    assert_eq!(
        err(&npy_v1("{'descr': '<f4', 'fortran_order': False, }", &body)),
        NpyError::MissingKey("shape")
    );
    assert_eq!(
        err(&npy_v1(
            "{'descr': '<f4', 'fortran_order': False, 'shape': (1,), 'extra': 1}",
            &body
        )),
        NpyError::UnexpectedKey("extra".into())
    );
    for bad in [
        "",
        "descr",
        "{'descr': '<f4' 'fortran_order': False, 'shape': (1,)}",
        "{'descr': '<f4', 'fortran_order': false, 'shape': (1,)}",
        "{'descr': '<f4', 'fortran_order': False, 'shape': (-1,)}",
        "{'descr': '<f4', 'fortran_order': False, 'shape': (1.5,)}",
        "{'descr': '<f4', 'fortran_order': False, 'shape': [1]}",
        "{'descr': '<f4', 'fortran_order': False, 'shape': (1,",
        "{'descr: '<f4'}",
        "{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999999999999999,)}",
    ] {
        let error = err(&npy_v1(bad, &body));
        assert!(
            matches!(error, NpyError::BadHeader { .. }),
            "{bad}: {error}"
        );
    }
}

#[test]
fn data_errors() {
    let err = |dict: &str, body: &[u8]| parse_npy(&npy_v1(dict, body)).unwrap_err();
    let error = err(
        "{'descr': '<f4', 'fortran_order': False, 'shape': (200, 200), }",
        &[0; 1000],
    );
    assert_eq!(
        error.to_string(),
        "truncated: shape (200, 200) of <f4 needs 160000 bytes of data, file holds 1000"
    );
    // Huge shapes with tiny files: an error, not an allocation.
    let error = err(
        "{'descr': '<f8', 'fortran_order': False, 'shape': (4294967296, 4294967296), }",
        &[0; 8],
    );
    assert!(
        matches!(
            error,
            NpyError::ShapeOverflow { .. } | NpyError::Truncated { .. }
        ),
        "{error}"
    );
    let error = err(
        "{'descr': '<f8', 'fortran_order': False, 'shape': (18446744073709551615,), }",
        &[0; 8],
    );
    assert!(matches!(error, NpyError::ShapeOverflow { .. }), "{error}");
    let error = err(
        "{'descr': '|u1', 'fortran_order': True, 'shape': (1000000, 1000000), }",
        &[0; 8],
    );
    assert!(
        matches!(
            error,
            NpyError::Truncated {
                expected: 1_000_000_000_000,
                found: 8,
                ..
            }
        ),
        "{error}"
    );
}

#[test]
fn trailing_bytes_after_the_data_are_ignored() {
    let array = parse_npy(&npy_v1(
        "{'descr': '|u1', 'fortran_order': False, 'shape': (2,), }",
        &[1, 2, 3],
    ))
    .unwrap();
    assert_eq!(array.data, NpyData::U8(vec![1, 2]));
}

#[test]
fn conformance_files() {
    let thermal = read_npy(&data("frame1_thermal_k.npy")).unwrap();
    assert_eq!(thermal.shape, vec![120, 160]);
    assert_eq!(thermal.dtype_name(), "<f4");
    let values = thermal.to_f64();
    assert_eq!(values[0], f64::from(297.848_36_f32));
    assert_eq!(values[120 * 160 - 1], f64::from(312.516_88_f32));
    let sum: f64 = values.iter().sum();
    assert!((sum - 6_049_046.235_626_221).abs() < 1e-6, "{sum}");

    let labels = read_npy(&data("scene1_expected_labels.npy")).unwrap();
    assert_eq!(labels.shape, vec![20430]);
    let NpyData::I32(labels) = labels.data else {
        panic!("labels are {}", labels.dtype_name())
    };
    assert_eq!(labels.iter().map(|&l| i64::from(l)).sum::<i64>(), -40026);

    let obstacle = read_npy(&data("scene1_expected_obstacle.npy")).unwrap();
    assert_eq!(
        (obstacle.shape.as_slice(), obstacle.dtype_name()),
        ([200, 200].as_slice(), "|u1")
    );
    assert_eq!(obstacle.to_f64().iter().sum::<f64>(), 156.0);

    let expected: NpyArray = read_npy(&data("frame1_expected_temperature_k.npy")).unwrap();
    assert_eq!(
        (expected.shape.as_slice(), expected.dtype_name()),
        ([5000].as_slice(), "<f8")
    );
    let values = expected.to_f64();
    assert_eq!(values.iter().filter(|v| v.is_nan()).count(), 2484);
    let sum: f64 = values.iter().filter(|v| !v.is_nan()).sum();
    assert!((sum - 790_336.082_458_496_1).abs() < 1e-6, "{sum}");

    // Re-encoding gives NumPy's bytes exactly.
    let raw = std::fs::read(data("frame1_thermal_k.npy")).unwrap();
    let NpyData::F32(v) = thermal.data else {
        unreachable!()
    };
    assert_eq!(encode_npy(&thermal.shape, &v).unwrap(), raw);
}
