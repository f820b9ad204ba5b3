//! PLY reader and writer: round trips, hand-written fixtures for each header feature, every
//! error path, and the conformance clouds.

// Tests: a failed unwrap is a failed test, and values are compared bit-exactly on purpose.
#![allow(clippy::unwrap_used, clippy::float_cmp)]

use std::path::Path;

use firefield_io::IoError;
use firefield_io::ply::{
    PlyCloud, PlyError, PlyFormat, Precision, encode_ply, parse_ply, read_ply, write_ply,
};
use nalgebra::Point3;

const FORMATS: [PlyFormat; 3] = [
    PlyFormat::Ascii,
    PlyFormat::BinaryLittleEndian,
    PlyFormat::BinaryBigEndian,
];

fn data(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../tests/data/conformance")
        .join(name)
}

/// A header followed by a body.
fn file(header: &str, body: &[u8]) -> Vec<u8> {
    let mut bytes = header.as_bytes().to_vec();
    bytes.extend_from_slice(body);
    bytes
}

fn le_f32(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn bits(cloud: &PlyCloud) -> (Vec<[u64; 3]>, Option<Vec<u64>>) {
    (
        cloud
            .points
            .iter()
            .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
            .collect(),
        cloud
            .temperature_k
            .as_ref()
            .map(|t| t.iter().map(|v| v.to_bits()).collect()),
    )
}

/// Values that need every digit: thirds, tiny and huge magnitudes, signed zero, NaN, infinity.
fn tricky_cloud(precision: Precision, temperature: bool) -> PlyCloud {
    let round = |v: f64| match precision {
        Precision::F32 => f64::from(v as f32),
        Precision::F64 => v,
    };
    let values = [
        1.0 / 3.0,
        -2.0 / 7.0,
        1e-30,
        -3.4e38,
        0.0,
        -0.0,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        123_456.789,
        f64::from(f32::MIN_POSITIVE),
        -1.5,
    ];
    let points: Vec<Point3<f64>> = values
        .chunks(3)
        .map(|c| Point3::new(round(c[0]), round(c[1]), round(c[2])))
        .collect();
    let n = points.len();
    if temperature {
        let t = (0..n).map(|i| round(273.15 + i as f64 * 101.7)).collect();
        PlyCloud::with_temperature(points, t, precision).unwrap()
    } else {
        PlyCloud::new(points, precision)
    }
}

#[test]
fn round_trips_in_every_format_and_precision() {
    for format in FORMATS {
        for precision in [Precision::F32, Precision::F64] {
            for temperature in [false, true] {
                let cloud = tricky_cloud(precision, temperature);
                let bytes = encode_ply(&cloud, format).unwrap();
                let back = parse_ply(&bytes).unwrap();
                assert_eq!(back.precision, precision, "{format:?} {precision:?}");
                assert_eq!(back.has_temperature(), temperature);
                assert_eq!(
                    bits(&back),
                    bits(&cloud),
                    "{format:?} {precision:?} {temperature}"
                );
            }
        }
    }
}

#[test]
fn writes_the_documented_header() {
    let cloud = PlyCloud::with_temperature(
        vec![Point3::new(1.0, 2.0, 3.0)],
        vec![400.0],
        Precision::F64,
    )
    .unwrap();
    let text = String::from_utf8(encode_ply(&cloud, PlyFormat::Ascii).unwrap()).unwrap();
    assert_eq!(
        text,
        "ply\nformat ascii 1.0\ncomment written by firefield-io\nelement vertex 1\n\
         property double x\nproperty double y\nproperty double z\nproperty double temperature\n\
         end_header\n1 2 3 400\n"
    );
    let binary = encode_ply(
        &PlyCloud::new(vec![], Precision::F32),
        PlyFormat::BinaryBigEndian,
    )
    .unwrap();
    let text = String::from_utf8(binary).unwrap();
    assert!(text.contains("format binary_big_endian 1.0\n"));
    assert!(text.contains("element vertex 0\nproperty float x\n"));
    assert!(!text.contains("temperature"));
}

#[test]
fn empty_cloud_round_trips() {
    for format in FORMATS {
        let cloud = PlyCloud::new(vec![], Precision::F32);
        let back = parse_ply(&encode_ply(&cloud, format).unwrap()).unwrap();
        assert!(back.is_empty());
    }
}

#[test]
fn file_round_trip_and_path_in_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cloud.ply");
    let cloud = tricky_cloud(Precision::F32, true);
    write_ply(&path, &cloud, PlyFormat::BinaryLittleEndian).unwrap();
    assert_eq!(bits(&read_ply(&path).unwrap()), bits(&cloud));

    std::fs::write(
        &path,
        b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n",
    )
    .unwrap();
    let error = read_ply(&path).unwrap_err();
    assert!(matches!(
        error,
        IoError::Ply {
            error: PlyError::UnterminatedHeader,
            ..
        }
    ));
    assert_eq!(
        error.to_string(),
        format!("{}: PLY header has no `end_header` line", path.display())
    );

    let missing = dir.path().join("missing.ply");
    let error = read_ply(&missing).unwrap_err();
    assert!(matches!(error, IoError::Read { .. }));
    assert!(
        error
            .to_string()
            .starts_with(&format!("{}: cannot read: ", missing.display()))
    );
    assert_eq!(error.path(), missing);

    let error = write_ply(
        &dir.path().join("no/such/dir.ply"),
        &cloud,
        PlyFormat::Ascii,
    )
    .unwrap_err();
    assert!(matches!(error, IoError::Write { .. }));
}

#[test]
fn temperature_length_must_match() {
    let points = vec![Point3::origin(); 3];
    assert_eq!(
        PlyCloud::with_temperature(points.clone(), vec![1.0], Precision::F32).unwrap_err(),
        PlyError::TemperatureLength {
            points: 3,
            temperatures: 1
        }
    );
    let cloud = PlyCloud {
        points,
        temperature_k: Some(vec![]),
        precision: Precision::F32,
    };
    let error = encode_ply(&cloud, PlyFormat::Ascii).unwrap_err();
    assert_eq!(error.to_string(), "cloud has 0 temperatures for 3 points");
    assert_eq!(
        PlyCloud::new(vec![], Precision::F32)
            .require_temperature()
            .unwrap_err()
            .to_string(),
        "PLY has no `temperature` property on element vertex"
    );
}

/// A face element with a list property before the vertices, another element after them, and
/// the vertex properties in an unusual order with other properties between them.
#[test]
fn binary_skips_list_elements_before_vertex() {
    let header = "ply\nformat binary_little_endian 1.0\ncomment made by hand\nobj_info test\n\
                  element face 2\nproperty list uchar int vertex_indices\nproperty uchar flags\n\
                  element vertex 2\nproperty uchar red\nproperty float z\nproperty float y\n\
                  property float x\nproperty ushort temperature\n\
                  element edge 1\nproperty int vertex1\nend_header\n";
    let mut body = Vec::new();
    // face 0: 3 indices, flags; face 1: 0 indices, flags.
    body.push(3);
    for i in [0_i32, 1, 2] {
        body.extend_from_slice(&i.to_le_bytes());
    }
    body.push(7);
    body.extend_from_slice(&[0, 9]);
    // vertex 0 and 1.
    for (red, z, y, x, t) in [
        (255_u8, 3.0_f32, 2.0, 1.0, 300_u16),
        (0, -6.0, -5.0, -4.0, 1200),
    ] {
        body.push(red);
        body.extend(le_f32(&[z, y, x]));
        body.extend_from_slice(&t.to_le_bytes());
    }
    // The edge element is ignored, so its bytes may be anything (here: too short).
    body.extend_from_slice(&[1, 2]);
    let cloud = parse_ply(&file(header, &body)).unwrap();
    assert_eq!(
        cloud.points,
        vec![Point3::new(1.0, 2.0, 3.0), Point3::new(-4.0, -5.0, -6.0)]
    );
    assert_eq!(cloud.temperature_k, Some(vec![300.0, 1200.0]));
    assert_eq!(cloud.precision, Precision::F32);
}

#[test]
fn big_endian_with_every_scalar_type() {
    let header = "ply\nformat binary_big_endian 1.0\nelement vertex 1\n\
                  property char a\nproperty int8 b\nproperty uchar c\nproperty uint8 d\n\
                  property short e\nproperty int16 f\nproperty ushort g\nproperty uint16 h\n\
                  property int i\nproperty int32 j\nproperty uint k\nproperty uint32 l\n\
                  property float32 m\nproperty float64 n\n\
                  property double x\nproperty int y\nproperty short z\nproperty float temperature\n\
                  end_header\n";
    let mut body = vec![0xff, 0x80, 0xff, 0x01];
    body.extend_from_slice(&(-2_i16).to_be_bytes());
    body.extend_from_slice(&3_i16.to_be_bytes());
    body.extend_from_slice(&u16::MAX.to_be_bytes());
    body.extend_from_slice(&4_u16.to_be_bytes());
    body.extend_from_slice(&i32::MIN.to_be_bytes());
    body.extend_from_slice(&5_i32.to_be_bytes());
    body.extend_from_slice(&u32::MAX.to_be_bytes());
    body.extend_from_slice(&6_u32.to_be_bytes());
    body.extend_from_slice(&0.5_f32.to_be_bytes());
    body.extend_from_slice(&0.25_f64.to_be_bytes());
    body.extend_from_slice(&0.1_f64.to_be_bytes());
    body.extend_from_slice(&(-70_000_i32).to_be_bytes());
    body.extend_from_slice(&(-300_i16).to_be_bytes());
    body.extend_from_slice(&0.1_f32.to_be_bytes());
    let cloud = parse_ply(&file(header, &body)).unwrap();
    assert_eq!(cloud.points, vec![Point3::new(0.1, -70_000.0, -300.0)]);
    // Widened exactly, not re-rounded through decimal.
    assert_eq!(cloud.temperature_k, Some(vec![f64::from(0.1_f32)]));
    assert_eq!(cloud.precision, Precision::F64);
}

#[test]
fn integer_coordinates_read_as_f32_precision() {
    let header = "ply\nformat binary_little_endian 1.0\nelement vertex 1\n\
                  property uchar x\nproperty char y\nproperty uint z\nend_header\n";
    let mut body = vec![200, 0xfe];
    body.extend_from_slice(&4_000_000_000_u32.to_le_bytes());
    let cloud = parse_ply(&file(header, &body)).unwrap();
    assert_eq!(cloud.points, vec![Point3::new(200.0, -2.0, 4e9)]);
    assert_eq!(cloud.precision, Precision::F32);
    assert!(!cloud.has_temperature());
}

#[test]
fn ascii_with_crlf_blank_lines_and_a_face_element_first() {
    let text = "ply\r\nformat ascii 1.0\r\ncomment CRLF everywhere\r\nelement face 2\r\n\
                property list uchar int vertex_indices\r\nelement vertex 3\r\n\
                property float x\r\nproperty float y\r\nproperty float z\r\n\
                property uchar temperature\r\nend_header\r\n\
                3 0 1 2\r\n0\r\n\
                1 2 3 255\r\n\r\n  -4.5\t5e-3   nan 0\r\n\
                inf -inf 0.1 7\r\n\
                this line belongs to a later element and is ignored\r\n";
    let cloud = parse_ply(text.as_bytes()).unwrap();
    assert_eq!(cloud.len(), 3);
    assert_eq!(cloud.points[0], Point3::new(1.0, 2.0, 3.0));
    assert_eq!(cloud.points[1].x, -4.5);
    assert_eq!(cloud.points[1].y, f64::from(5e-3_f32));
    assert!(cloud.points[1].z.is_nan());
    assert_eq!(cloud.points[2].x, f64::INFINITY);
    assert_eq!(cloud.points[2].y, f64::NEG_INFINITY);
    assert_eq!(cloud.points[2].z, f64::from(0.1_f32));
    assert_eq!(cloud.temperature_k, Some(vec![255.0, 0.0, 7.0]));
}

#[test]
fn binary_after_crlf_end_header() {
    let header = "ply\r\nformat binary_little_endian 1.0\r\nelement vertex 1\r\n\
                  property float x\r\nproperty float y\r\nproperty float z\r\nend_header\r\n";
    // The first data byte is '\n' (0x0a): it must not be taken for the end of the header.
    let body = le_f32(&[f32::from_le_bytes([0x0a, 0, 0x80, 0x3f]), 2.0, 3.0]);
    let cloud = parse_ply(&file(header, &body)).unwrap();
    assert_eq!(cloud.points[0].y, 2.0);
    assert_eq!(
        cloud.points[0].x,
        f64::from(f32::from_le_bytes([0x0a, 0, 0x80, 0x3f]))
    );
}

#[test]
fn element_without_properties_takes_no_bytes() {
    let header = "ply\nformat binary_little_endian 1.0\nelement nothing 99999999999\n\
                  element vertex 1\nproperty float x\nproperty float y\nproperty float z\n\
                  end_header\n";
    let cloud = parse_ply(&file(header, &le_f32(&[1.0, 2.0, 3.0]))).unwrap();
    assert_eq!(cloud.points, vec![Point3::new(1.0, 2.0, 3.0)]);
}

const XYZ: &str = "property float x\nproperty float y\nproperty float z\n";

fn parse_error(bytes: &[u8]) -> PlyError {
    parse_ply(bytes).unwrap_err()
}

fn header_error(lines: &str) -> PlyError {
    parse_error(format!("ply\n{lines}end_header\n").as_bytes())
}

#[test]
fn header_errors() {
    assert_eq!(parse_error(b""), PlyError::NotPly);
    assert_eq!(parse_error(b"\x93NUMPY\x01\x00"), PlyError::NotPly);
    assert_eq!(
        parse_error(b"plyx\nformat ascii 1.0\nend_header\n"),
        PlyError::NotPly
    );
    assert_eq!(
        parse_error(b"ply\nformat ascii 1.0\n"),
        PlyError::UnterminatedHeader
    );
    assert_eq!(
        header_error(&format!("element vertex 1\n{XYZ}")),
        PlyError::MissingFormat
    );
    let error = header_error("format binary_middle_endian 1.0\n");
    assert!(
        matches!(error, PlyError::UnknownFormat { line: 2, .. }),
        "{error}"
    );
    assert_eq!(
        error.to_string(),
        "PLY header line 2: unknown format `binary_middle_endian 1.0` (expected ascii, \
         binary_little_endian or binary_big_endian, version 1.0)"
    );
    assert!(matches!(
        header_error("format ascii 2.0\n"),
        PlyError::UnknownFormat { .. }
    ));
    assert!(matches!(
        header_error("format ascii\n"),
        PlyError::UnknownFormat { .. }
    ));
    assert_eq!(
        header_error("format ascii 1.0\nelement vertex 1\nproperty float128 x\n"),
        PlyError::UnknownType {
            line: 4,
            name: "float128".into()
        }
    );
    assert_eq!(
        header_error("format ascii 1.0\nelement face 1\nproperty list uchar quad v\n"),
        PlyError::UnknownType {
            line: 4,
            name: "quad".into()
        }
    );
    assert!(matches!(
        header_error("format ascii 1.0\nelement face 1\nproperty list float int v\n"),
        PlyError::BadHeaderLine {
            line: 4,
            problem: "list count type must be an integer type",
            ..
        }
    ));
    assert!(matches!(
        header_error("format ascii 1.0\nproperty float x\n"),
        PlyError::BadHeaderLine {
            problem: "property before any element",
            ..
        }
    ));
    assert!(matches!(
        header_error("format ascii 1.0\nelement vertex -1\n"),
        PlyError::BadHeaderLine {
            problem: "element count is not a number",
            ..
        }
    ));
    assert!(matches!(
        header_error("format ascii 1.0\nbogus line\n"),
        PlyError::BadHeaderLine { .. }
    ));
    assert!(matches!(
        parse_error(b"ply\nformat ascii 1.0\ncomment \xff\xfe\nend_header\n"),
        PlyError::BadHeaderLine {
            problem: "not ASCII text",
            ..
        }
    ));
    let error = header_error("format ascii 1.0\nelement vertex 99999999999999999999999\n");
    assert!(
        matches!(error, PlyError::CountOverflow { line: 3, .. }),
        "{error}"
    );
    assert_eq!(
        error.to_string(),
        "PLY header line 3: element vertex count 99999999999999999999999 is too large"
    );
}

#[test]
fn property_errors() {
    assert_eq!(
        header_error("format ascii 1.0\nelement face 0\nproperty int v\n"),
        PlyError::NoVertexElement
    );
    assert_eq!(
        header_error("format ascii 1.0\nelement vertex 0\nproperty float x\nproperty float z\n"),
        PlyError::MissingProperty { name: "y" }
    );
    assert_eq!(
        header_error("format ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n")
            .to_string(),
        "PLY has no `z` property on element vertex"
    );
    assert_eq!(
        header_error(&format!(
            "format ascii 1.0\nelement vertex 0\n{XYZ}property list uchar float temperature\n"
        )),
        PlyError::ListCoordinate {
            name: "temperature"
        }
    );
    // x y z on another element do not count.
    assert_eq!(
        header_error(&format!(
            "format ascii 1.0\nelement vertex 0\nelement other 0\n{XYZ}"
        )),
        PlyError::MissingProperty { name: "x" }
    );
}

#[test]
fn truncated_binary_says_how_much_is_there() {
    let header =
        format!("ply\nformat binary_little_endian 1.0\nelement vertex 20000\n{XYZ}end_header\n");
    let body = vec![0_u8; 1337 * 12 + 5];
    let error = parse_error(&file(&header, &body));
    assert_eq!(
        error,
        PlyError::Truncated {
            element: "vertex".into(),
            expected: 20000,
            found: 1337
        }
    );
    assert_eq!(
        error.to_string(),
        "truncated: header says 20000 vertex elements, data holds 1337"
    );
}

#[test]
fn huge_counts_with_tiny_files_fail_without_allocating() {
    let huge = usize::MAX / 2;
    for format in ["binary_little_endian", "binary_big_endian", "ascii"] {
        let header = format!("ply\nformat {format} 1.0\nelement vertex {huge}\n{XYZ}end_header\n");
        let error = parse_error(&file(&header, b"1 2 3\n"));
        assert!(
            matches!(&error, PlyError::Truncated { expected, .. } if *expected == huge),
            "{format}: {error}"
        );
        // The same before the vertex element, with and without a list property.
        for face in ["property int a\n", "property list uchar int a\n"] {
            let header = format!(
                "ply\nformat {format} 1.0\nelement face {huge}\n{face}element vertex 1\n{XYZ}end_header\n"
            );
            let body: &[u8] = if format == "ascii" {
                b"0\n0\n0\n"
            } else {
                &[0; 40]
            };
            let error = parse_error(&file(&header, body));
            assert!(
                matches!(&error, PlyError::Truncated { element, .. } if element == "face"),
                "{format} {face}: {error}"
            );
        }
    }
}

#[test]
fn truncated_inside_a_list_and_negative_lists() {
    let header = format!(
        "ply\nformat binary_little_endian 1.0\nelement face 2\nproperty list char int v\n\
         element vertex 0\n{XYZ}end_header\n"
    );
    // Face 0 is complete (one index), face 1 says 200 indices but holds one.
    let mut body = vec![1, 0, 0, 0, 0, 100];
    body.extend_from_slice(&[0; 4]);
    assert_eq!(
        parse_error(&file(&header, &body)),
        PlyError::Truncated {
            element: "face".into(),
            expected: 2,
            found: 1
        }
    );
    body[5] = 0xff; // -1 as a char
    let error = parse_error(&file(&header, &body));
    assert_eq!(
        error,
        PlyError::NegativeListLength {
            element: "face".into(),
            index: 1,
            length: -1
        }
    );
    assert_eq!(
        error.to_string(),
        "face element 1 has a list of negative length -1"
    );
}

fn ascii(body: &str) -> PlyError {
    let header = format!("ply\nformat ascii 1.0\nelement vertex 2\n{XYZ}end_header\n");
    parse_error(&file(&header, body.as_bytes()))
}

#[test]
fn ascii_errors() {
    assert_eq!(
        ascii("1 2 3\n"),
        PlyError::Truncated {
            element: "vertex".into(),
            expected: 2,
            found: 1
        }
    );
    let error = ascii("1 2 3\n4 5\n");
    assert_eq!(
        error,
        PlyError::WrongValueCount {
            line: 9,
            element: "vertex".into(),
            expected: 3,
            found: 2
        }
    );
    assert_eq!(
        error.to_string(),
        "line 9: element vertex needs 3 values, the line has 2"
    );
    assert_eq!(
        ascii("1 2 3 4\n4 5 6\n"),
        PlyError::WrongValueCount {
            line: 8,
            element: "vertex".into(),
            expected: 3,
            found: 4
        }
    );
    let error = ascii("1 2 3\n4 five 6\n");
    assert_eq!(
        error,
        PlyError::MalformedNumber {
            line: 9,
            token: "five".into(),
            ty: "float"
        }
    );
    assert_eq!(error.to_string(), "line 9: `five` is not a valid float");
    assert_eq!(
        parse_error(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 \xff\n"),
        PlyError::NotText { line: 8 }
    );

    // Integer properties take integers in range only.
    let header = "ply\nformat ascii 1.0\nelement vertex 1\nproperty uchar x\nproperty float y\n\
                  property float z\nend_header\n";
    for bad in ["256", "-1", "1.5", "0x10"] {
        let error = parse_error(&file(header, format!("{bad} 0 0\n").as_bytes()));
        assert_eq!(
            error,
            PlyError::MalformedNumber {
                line: 8,
                token: bad.into(),
                ty: "uchar"
            }
        );
    }

    // Lists: the count decides how many values the line holds.
    let header = format!(
        "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int v\nproperty uchar f\n\
         element vertex 0\n{XYZ}end_header\n"
    );
    assert!(parse_ply(&file(&header, b"2 10 11 1\n")).is_ok());
    assert_eq!(
        parse_error(&file(&header, b"3 10 11 1\n")),
        PlyError::WrongValueCount {
            line: 11,
            element: "face".into(),
            expected: 5,
            found: 4
        }
    );
    assert_eq!(
        parse_error(&file(&header, b"1 10 11 1\n")),
        PlyError::WrongValueCount {
            line: 11,
            element: "face".into(),
            expected: 3,
            found: 4
        }
    );
    assert_eq!(
        parse_error(&file(&header, b"255 1\n")),
        PlyError::WrongValueCount {
            line: 11,
            element: "face".into(),
            expected: 3,
            found: 2
        }
    );
}

#[test]
fn conformance_binary_hot_cloud() {
    // Stats computed with NumPy from the same file.
    let cloud = read_ply(&data("scene1_hot.ply")).unwrap();
    assert_eq!(cloud.len(), 20430);
    assert_eq!(cloud.precision, Precision::F32);
    assert_eq!(
        cloud.points[0],
        Point3::new(
            f64::from(-3.822_601_3_f32),
            f64::from(-0.517_866_13_f32),
            f64::from(0.120_126_26_f32)
        )
    );
    let t = cloud.require_temperature().unwrap();
    assert_eq!(t[0], 410.853_515_625);
    assert_eq!(t[20429], f64::from(388.253_14_f32));
    let sum_t: f64 = t.iter().sum();
    assert!((sum_t - 6_580_872.850_921_631).abs() < 1e-6, "{sum_t}");
    let sum_x: f64 = cloud.points.iter().map(|p| p.x).sum();
    assert!((sum_x - -3_136.401_737_867_156).abs() < 1e-9, "{sum_x}");
}

#[test]
fn conformance_ascii_depth_cloud() {
    let cloud = read_ply(&data("frame1_depth.ply")).unwrap();
    assert_eq!(cloud.len(), 5000);
    assert!(!cloud.has_temperature());
    assert_eq!(
        cloud.points[0],
        Point3::new(
            -5.377_174_377_441_406,
            -0.322_335_451_841_354_37,
            7.614_777_565_002_441
        )
    );
    assert_eq!(cloud.points[4999].z, -0.074_058_301_746_845_25);
    let sum_z: f64 = cloud.points.iter().map(|p| p.z).sum();
    assert!((sum_z - 20_125.028_868_998_168).abs() < 1e-8, "{sum_z}");
}
