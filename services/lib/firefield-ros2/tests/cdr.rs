//! The CDR codec against rosbags (an independent ROS 2 implementation): every case in
//! tests/data/ros2/cases.json decodes to the values written beside it and encodes back to the
//! same bytes, and damaged payloads (truncated, hostile counts, bad bools, bad strings, other
//! encapsulations) are refused with an error, never a panic. `make_cases.py` made the data.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use firefield_ros2::cdr::{CdrError, CdrReader, CdrWriter};
use firefield_ros2::msg::builtin_interfaces::{Duration, Time};
use firefield_ros2::msg::geometry_msgs::{
    Point, Pose, PoseStamped, Quaternion, Transform, TransformStamped, Vector3,
};
use firefield_ros2::msg::nav_msgs::{MapMetaData, OccupancyGrid, Path};
use firefield_ros2::msg::sensor_msgs::{
    CameraInfo, CompressedImage, Image, PointCloud2, PointField, RegionOfInterest,
};
use firefield_ros2::msg::std_msgs::{ColorRGBA, Header};
use firefield_ros2::msg::tf2_msgs::TFMessage;
use firefield_ros2::msg::visualization_msgs::{Marker, MarkerArray, MeshFile, UVCoordinate};
use firefield_ros2::msg::{self, RosMessage};
use proptest::prelude::*;
use serde_json::Value;

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/ros2")
}

/// One rosbags case: its name, ROS type, CDR bytes and field values.
struct Case {
    name: String,
    type_name: String,
    bytes: Vec<u8>,
    value: Value,
}

fn cases() -> Vec<Case> {
    let text = std::fs::read_to_string(data_dir().join("cases.json")).unwrap();
    let index: serde_json::Map<String, Value> = serde_json::from_str(&text).unwrap();
    index
        .into_iter()
        .map(|(name, case)| Case {
            bytes: std::fs::read(data_dir().join(case["file"].as_str().unwrap())).unwrap(),
            type_name: case["type"].as_str().unwrap().to_owned(),
            value: case["value"].clone(),
            name,
        })
        .collect()
}

fn case(name: &str) -> Case {
    cases().into_iter().find(|c| c.name == name).unwrap()
}

// ---- the JSON values of make_cases.py as Rust messages ----

fn uint(v: &Value, key: &str) -> u64 {
    v[key]
        .as_u64()
        .unwrap_or_else(|| panic!("{key}: {:?}", v[key]))
}

fn u32_(v: &Value, key: &str) -> u32 {
    u32::try_from(uint(v, key)).unwrap()
}

fn i32_(v: &Value, key: &str) -> i32 {
    i32::try_from(v[key].as_i64().unwrap()).unwrap()
}

fn f64_(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap()
}

#[allow(clippy::cast_possible_truncation)] // the cases' float32 values, as rosbags packs them
fn f32_(v: &Value, key: &str) -> f32 {
    f64_(v, key) as f32
}

fn string(v: &Value, key: &str) -> String {
    v[key].as_str().unwrap().to_owned()
}

fn boolean(v: &Value, key: &str) -> bool {
    v[key].as_bool().unwrap()
}

fn list<'a>(v: &'a Value, key: &str) -> &'a [Value] {
    v[key].as_array().unwrap()
}

fn bytes(v: &Value, key: &str) -> Vec<u8> {
    list(v, key)
        .iter()
        .map(|b| u8::try_from(b.as_u64().unwrap()).unwrap())
        .collect()
}

fn f64s<const N: usize>(v: &Value, key: &str) -> [f64; N] {
    let values: Vec<f64> = list(v, key).iter().map(|x| x.as_f64().unwrap()).collect();
    values.try_into().unwrap()
}

fn time(v: &Value) -> Time {
    Time {
        sec: i32_(v, "sec"),
        nanosec: u32_(v, "nanosec"),
    }
}

fn duration(v: &Value) -> Duration {
    Duration {
        sec: i32_(v, "sec"),
        nanosec: u32_(v, "nanosec"),
    }
}

fn header(v: &Value) -> Header {
    Header {
        stamp: time(&v["stamp"]),
        frame_id: string(v, "frame_id"),
    }
}

fn point(v: &Value) -> Point {
    Point {
        x: f64_(v, "x"),
        y: f64_(v, "y"),
        z: f64_(v, "z"),
    }
}

fn vector3(v: &Value) -> Vector3 {
    Vector3 {
        x: f64_(v, "x"),
        y: f64_(v, "y"),
        z: f64_(v, "z"),
    }
}

fn quaternion(v: &Value) -> Quaternion {
    Quaternion {
        x: f64_(v, "x"),
        y: f64_(v, "y"),
        z: f64_(v, "z"),
        w: f64_(v, "w"),
    }
}

fn pose(v: &Value) -> Pose {
    Pose {
        position: point(&v["position"]),
        orientation: quaternion(&v["orientation"]),
    }
}

fn pose_stamped(v: &Value) -> PoseStamped {
    PoseStamped {
        header: header(&v["header"]),
        pose: pose(&v["pose"]),
    }
}

fn color(v: &Value) -> ColorRGBA {
    ColorRGBA {
        r: f32_(v, "r"),
        g: f32_(v, "g"),
        b: f32_(v, "b"),
        a: f32_(v, "a"),
    }
}

fn image(v: &Value) -> Image {
    Image {
        header: header(&v["header"]),
        height: u32_(v, "height"),
        width: u32_(v, "width"),
        encoding: string(v, "encoding"),
        is_bigendian: u8::try_from(uint(v, "is_bigendian")).unwrap(),
        step: u32_(v, "step"),
        data: bytes(v, "data"),
    }
}

fn camera_info(v: &Value) -> CameraInfo {
    let roi = &v["roi"];
    CameraInfo {
        header: header(&v["header"]),
        height: u32_(v, "height"),
        width: u32_(v, "width"),
        distortion_model: string(v, "distortion_model"),
        d: list(v, "d").iter().map(|x| x.as_f64().unwrap()).collect(),
        k: f64s(v, "k"),
        r: f64s(v, "r"),
        p: f64s(v, "p"),
        binning_x: u32_(v, "binning_x"),
        binning_y: u32_(v, "binning_y"),
        roi: RegionOfInterest {
            x_offset: u32_(roi, "x_offset"),
            y_offset: u32_(roi, "y_offset"),
            height: u32_(roi, "height"),
            width: u32_(roi, "width"),
            do_rectify: boolean(roi, "do_rectify"),
        },
    }
}

fn point_cloud2(v: &Value) -> PointCloud2 {
    PointCloud2 {
        header: header(&v["header"]),
        height: u32_(v, "height"),
        width: u32_(v, "width"),
        fields: list(v, "fields")
            .iter()
            .map(|f| PointField {
                name: string(f, "name"),
                offset: u32_(f, "offset"),
                datatype: u8::try_from(uint(f, "datatype")).unwrap(),
                count: u32_(f, "count"),
            })
            .collect(),
        is_bigendian: boolean(v, "is_bigendian"),
        point_step: u32_(v, "point_step"),
        row_step: u32_(v, "row_step"),
        data: bytes(v, "data"),
        is_dense: boolean(v, "is_dense"),
    }
}

fn compressed_image(v: &Value) -> CompressedImage {
    CompressedImage {
        header: header(&v["header"]),
        format: string(v, "format"),
        data: bytes(v, "data"),
    }
}

fn tf_message(v: &Value) -> TFMessage {
    TFMessage {
        transforms: list(v, "transforms")
            .iter()
            .map(|t| TransformStamped {
                header: header(&t["header"]),
                child_frame_id: string(t, "child_frame_id"),
                transform: Transform {
                    translation: vector3(&t["transform"]["translation"]),
                    rotation: quaternion(&t["transform"]["rotation"]),
                },
            })
            .collect(),
    }
}

fn occupancy_grid(v: &Value) -> OccupancyGrid {
    let info = &v["info"];
    OccupancyGrid {
        header: header(&v["header"]),
        info: MapMetaData {
            map_load_time: time(&info["map_load_time"]),
            resolution: f32_(info, "resolution"),
            width: u32_(info, "width"),
            height: u32_(info, "height"),
            origin: pose(&info["origin"]),
        },
        data: list(v, "data")
            .iter()
            .map(|c| i8::try_from(c.as_i64().unwrap()).unwrap())
            .collect(),
    }
}

fn path(v: &Value) -> Path {
    Path {
        header: header(&v["header"]),
        poses: list(v, "poses").iter().map(pose_stamped).collect(),
    }
}

fn marker(v: &Value) -> Marker {
    Marker {
        header: header(&v["header"]),
        ns: string(v, "ns"),
        id: i32_(v, "id"),
        type_: i32_(v, "type"),
        action: i32_(v, "action"),
        pose: pose(&v["pose"]),
        scale: vector3(&v["scale"]),
        color: color(&v["color"]),
        lifetime: duration(&v["lifetime"]),
        frame_locked: boolean(v, "frame_locked"),
        points: list(v, "points").iter().map(point).collect(),
        colors: list(v, "colors").iter().map(color).collect(),
        texture_resource: string(v, "texture_resource"),
        texture: compressed_image(&v["texture"]),
        uv_coordinates: list(v, "uv_coordinates")
            .iter()
            .map(|uv| UVCoordinate {
                u: f32_(uv, "u"),
                v: f32_(uv, "v"),
            })
            .collect(),
        text: string(v, "text"),
        mesh_resource: string(v, "mesh_resource"),
        mesh_file: MeshFile {
            filename: string(&v["mesh_file"], "filename"),
            data: bytes(&v["mesh_file"], "data"),
        },
        mesh_use_embedded_materials: boolean(v, "mesh_use_embedded_materials"),
    }
}

fn marker_array(v: &Value) -> MarkerArray {
    MarkerArray {
        markers: list(v, "markers").iter().map(marker).collect(),
    }
}

// ---- the checks, for any message type ----

/// decode(bytes) == value, encode(value) == bytes, and the round trip with writer padding.
fn check_case<M: RosMessage + PartialEq + std::fmt::Debug>(case: &Case, value: &M) {
    assert_eq!(M::NAME, case.type_name, "{}", case.name);
    let decoded: M = msg::decode(&case.bytes).unwrap_or_else(|e| panic!("{}: {e}", case.name));
    assert_eq!(&decoded, value, "{}: decode", case.name);
    let encoded = msg::encode(value).unwrap();
    assert_eq!(encoded, case.bytes, "{}: encode", case.name);
    for pad in 1..=3 {
        let mut padded = encoded.clone();
        padded.resize(encoded.len() + pad, 0);
        assert_eq!(&msg::decode::<M>(&padded).unwrap(), value, "{}", case.name);
    }
}

/// Every strict prefix of the case is refused (each field takes bytes, so none is complete).
fn check_truncations<M: RosMessage + std::fmt::Debug>(case: &Case) {
    for len in 0..case.bytes.len() {
        let result = msg::decode::<M>(&case.bytes[..len]);
        assert!(result.is_err(), "{} cut at {len}: {result:?}", case.name);
    }
}

/// Runs `f::<M>` with the Rust type of a case's ROS type.
macro_rules! for_case_type {
    ($case:expr, $f:ident) => {
        match $case.type_name.as_str() {
            "sensor_msgs/msg/Image" => $f::<Image>($case, &image(&$case.value)),
            "sensor_msgs/msg/CameraInfo" => $f::<CameraInfo>($case, &camera_info(&$case.value)),
            "sensor_msgs/msg/PointCloud2" => $f::<PointCloud2>($case, &point_cloud2(&$case.value)),
            "sensor_msgs/msg/CompressedImage" => {
                $f::<CompressedImage>($case, &compressed_image(&$case.value))
            }
            "tf2_msgs/msg/TFMessage" => $f::<TFMessage>($case, &tf_message(&$case.value)),
            "geometry_msgs/msg/PoseStamped" => {
                $f::<PoseStamped>($case, &pose_stamped(&$case.value))
            }
            "nav_msgs/msg/OccupancyGrid" => {
                $f::<OccupancyGrid>($case, &occupancy_grid(&$case.value))
            }
            "nav_msgs/msg/Path" => $f::<Path>($case, &path(&$case.value)),
            "visualization_msgs/msg/Marker" => $f::<Marker>($case, &marker(&$case.value)),
            "visualization_msgs/msg/MarkerArray" => {
                $f::<MarkerArray>($case, &marker_array(&$case.value))
            }
            other => panic!("{}: no Rust type for {other}", $case.name),
        }
    };
}

fn truncations<M: RosMessage + std::fmt::Debug>(case: &Case, _: &M) {
    check_truncations::<M>(case);
}

#[test]
fn every_rosbags_case_decodes_to_its_values_and_encodes_to_its_bytes() {
    let cases = cases();
    assert!(cases.len() >= 10, "cases.json has {} cases", cases.len());
    for case in &cases {
        for_case_type!(case, check_case);
    }
}

#[test]
fn every_top_level_type_has_a_case() {
    let cases = cases();
    for name in [
        Image::NAME,
        CameraInfo::NAME,
        PointCloud2::NAME,
        CompressedImage::NAME,
        TFMessage::NAME,
        PoseStamped::NAME,
        OccupancyGrid::NAME,
        Path::NAME,
        Marker::NAME,
        MarkerArray::NAME,
    ] {
        assert!(
            cases.iter().any(|c| c.type_name == name),
            "no case of {name}"
        );
    }
}

#[test]
fn every_truncation_of_every_case_is_an_error() {
    for case in &cases() {
        for_case_type!(case, truncations);
    }
}

#[test]
fn the_cases_hold_what_their_names_say() {
    let img = image(&case("image_32fc1").value);
    let pixels: Vec<f32> = img
        .data
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
        .collect();
    assert_eq!((img.width, img.height, img.step), (4, 3, 16));
    assert_eq!(pixels.len(), 12);
    assert!((pixels[11] - 3.5).abs() < f32::EPSILON);

    let cloud = point_cloud2(&case("point_cloud2_xyzi").value);
    assert_eq!(cloud.point_step, 16);
    let offsets: Vec<(&str, u32, u8)> = cloud
        .fields
        .iter()
        .map(|f| (f.name.as_str(), f.offset, f.datatype))
        .collect();
    assert_eq!(
        offsets,
        [
            ("x", 0, PointField::FLOAT32),
            ("y", 4, PointField::FLOAT32),
            ("z", 8, PointField::FLOAT32),
            ("intensity", 12, PointField::FLOAT32)
        ]
    );

    let grid = occupancy_grid(&case("occupancy_grid_3x2").value);
    assert_eq!(grid.data, [OccupancyGrid::UNKNOWN, 0, 100, 50, -1, 100]);

    let markers = marker_array(&case("marker_array_three").value);
    let kinds: Vec<i32> = markers.markers.iter().map(|m| m.type_).collect();
    assert_eq!(
        kinds,
        [
            Marker::CYLINDER,
            Marker::LINE_STRIP,
            Marker::TEXT_VIEW_FACING
        ]
    );
    assert_eq!(markers.markers[1].points.len(), 3);
    assert_eq!(markers.markers[2].text, "fire 1: 850 K");
}

// ---- hostile input ----

#[test]
fn encapsulation_header_is_checked() {
    let good = case("pose_stamped").bytes;
    let expected = pose_stamped(&case("pose_stamped").value);

    let mut options = good.clone();
    options[2] = 0xab;
    options[3] = 0x03;
    assert_eq!(msg::decode::<PoseStamped>(&options).unwrap(), expected);

    let mut big_endian = good.clone();
    big_endian[1] = 0x00;
    let e = msg::decode::<PoseStamped>(&big_endian).unwrap_err();
    assert_eq!(e, CdrError::BigEndian);
    assert_eq!(
        e.to_string(),
        "big-endian CDR (encapsulation 00 00) is not supported"
    );

    for id in [[0x00, 0x03], [0x00, 0x07], [0x01, 0x01], [0xff, 0xff]] {
        let mut other = good.clone();
        other[..2].copy_from_slice(&id);
        assert_eq!(
            msg::decode::<PoseStamped>(&other).unwrap_err(),
            CdrError::UnsupportedEncapsulation { id }
        );
    }
    assert_eq!(
        msg::decode::<PoseStamped>(&[0, 1]).unwrap_err().to_string(),
        "truncated CDR: needed 4 bytes at offset 0, 2 left"
    );
}

#[test]
fn a_huge_byte_count_is_refused_before_allocating() {
    let c = case("image_32fc1");
    let mut bytes = c.bytes.clone();
    // The data count is the u32 right before the 48 pixel bytes.
    let at = bytes.len() - 48 - 4;
    bytes[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    let e = msg::decode::<Image>(&bytes).unwrap_err();
    assert_eq!(
        e,
        CdrError::SequenceTooLong {
            count: u32::MAX,
            offset: at,
            left: 48
        }
    );
    assert_eq!(
        e.to_string(),
        format!("sequence of 4294967295 elements at offset {at} exceeds the 48 bytes left")
    );
}

#[test]
fn a_huge_message_count_is_refused_before_allocating() {
    let mut bytes = case("tf_two_transforms").bytes;
    bytes[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
    let left = bytes.len() - 8;
    assert_eq!(
        msg::decode::<TFMessage>(&bytes).unwrap_err(),
        CdrError::SequenceTooLong {
            count: u32::MAX,
            offset: 4,
            left
        }
    );
    // A count the bytes could hold by size, but whose elements are not there.
    bytes[4..8].copy_from_slice(&3u32.to_le_bytes());
    assert!(matches!(
        msg::decode::<TFMessage>(&bytes),
        Err(CdrError::Truncated { .. } | CdrError::StringTooLong { .. })
    ));
}

#[test]
fn a_huge_string_length_is_refused() {
    let mut bytes = case("pose_stamped").bytes;
    // Header: stamp (8 bytes), then the frame_id length at offset 12.
    bytes[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    let left = bytes.len() - 16;
    assert_eq!(
        msg::decode::<PoseStamped>(&bytes).unwrap_err(),
        CdrError::StringTooLong {
            len: u32::MAX,
            offset: 12,
            left
        }
    );
}

#[test]
fn a_bool_other_than_0_or_1_is_refused() {
    let mut bytes = case("point_cloud2_xyzi").bytes;
    let last = bytes.len() - 1; // is_dense
    assert_eq!(bytes[last], 1);
    bytes[last] = 2;
    let e = msg::decode::<PointCloud2>(&bytes).unwrap_err();
    assert_eq!(
        e,
        CdrError::InvalidBool {
            value: 2,
            offset: last
        }
    );
    assert_eq!(
        e.to_string(),
        format!("invalid bool 2 at offset {last} (must be 0 or 1)")
    );
}

#[test]
fn strings_must_be_utf8_and_nul_terminated() {
    let c = case("pose_stamped");
    // frame_id "map": length 4 at offset 12, then "map\0".
    assert_eq!(&c.bytes[12..20], &[4, 0, 0, 0, b'm', b'a', b'p', 0]);

    let mut bad_utf8 = c.bytes.clone();
    bad_utf8[17] = 0xff;
    assert_eq!(
        msg::decode::<PoseStamped>(&bad_utf8).unwrap_err(),
        CdrError::InvalidUtf8 { offset: 12 }
    );

    let mut no_nul = c.bytes.clone();
    no_nul[19] = b'!';
    assert_eq!(
        msg::decode::<PoseStamped>(&no_nul).unwrap_err(),
        CdrError::StringNotTerminated { offset: 12 }
    );
}

#[test]
fn an_empty_string_without_nul_reads_as_empty() {
    // Some writers send "" as a zero length and no NUL; Fast-CDR reads it, so do we.
    let mut w = CdrWriter::new();
    Time { sec: 1, nanosec: 2 }.write(&mut w);
    w.write_u32(0);
    let bytes = w.finish().unwrap();
    let h: Header = msg::decode(&bytes).unwrap();
    assert_eq!(h.frame_id, "");
}

#[test]
fn a_length_over_u32_is_an_encode_error_not_a_panic() {
    // Only the writer's bookkeeping is exercised: the length is declared, not allocated.
    let mut w = CdrWriter::new();
    w.write_sequence_len(usize::MAX);
    w.write_u32(7);
    assert!(matches!(
        w.finish(),
        Err(CdrError::LengthOverflow {
            what: "sequence",
            ..
        })
    ));
}

// ---- sizes and fast paths ----

#[test]
fn a_thermal_frame_and_a_large_cloud_round_trip() {
    let pixels: Vec<u8> = (0..640 * 512)
        .flat_map(|i: u32| (i as f32 * 0.01).to_le_bytes())
        .collect();
    let img = Image {
        header: Header {
            stamp: Time::from_ns(1_765_000_000_123_456_789).unwrap(),
            frame_id: "thermal_optical".into(),
        },
        height: 512,
        width: 640,
        encoding: "32FC1".into(),
        is_bigendian: 0,
        step: 640 * 4,
        data: pixels,
    };
    let bytes = msg::encode(&img).unwrap();
    assert_eq!(
        bytes.len(),
        4 + 8 + 4 + 16 + 4 + 4 + 4 + 6 + 1 + 1 + 4 + 4 + 640 * 512 * 4
    );
    assert_eq!(msg::decode::<Image>(&bytes).unwrap(), img);

    // 200 k points of x, y, z, intensity: the data is copied whole, not byte by byte.
    let cloud = PointCloud2 {
        height: 1,
        width: 200_000,
        point_step: 16,
        row_step: 16 * 200_000,
        data: vec![0x5a; 16 * 200_000],
        ..PointCloud2::default()
    };
    let bytes = msg::encode(&cloud).unwrap();
    let mut r = CdrReader::new(&bytes).unwrap();
    let back = PointCloud2::read(&mut r).unwrap();
    assert_eq!(back, cloud);
    assert_eq!(r.remaining(), 0);
}

#[test]
fn time_converts_to_and_from_nanoseconds() {
    let t = Time::from_ns(1_765_000_000_123_456_789).unwrap();
    assert_eq!(
        t,
        Time {
            sec: 1_765_000_000,
            nanosec: 123_456_789
        }
    );
    assert_eq!(t.to_ns(), Some(1_765_000_000_123_456_789));
    assert_eq!(Time::from_ns(u64::MAX), None);
    assert_eq!(
        Time {
            sec: -1,
            nanosec: 0
        }
        .to_ns(),
        None
    );
}

#[test]
fn quaternion_defaults_to_identity() {
    assert_eq!(
        Pose::default().orientation,
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0
        }
    );
    let tf = TransformStamped::default();
    assert_eq!(tf.transform.rotation, Quaternion::default());
}

// ---- properties ----

/// Decodes `bytes` as every top-level type; only the absence of a panic is asserted.
fn decode_all(bytes: &[u8]) {
    let _ = msg::decode::<Image>(bytes);
    let _ = msg::decode::<CameraInfo>(bytes);
    let _ = msg::decode::<PointCloud2>(bytes);
    let _ = msg::decode::<CompressedImage>(bytes);
    let _ = msg::decode::<TFMessage>(bytes);
    let _ = msg::decode::<PoseStamped>(bytes);
    let _ = msg::decode::<OccupancyGrid>(bytes);
    let _ = msg::decode::<Path>(bytes);
    let _ = msg::decode::<Marker>(bytes);
    let _ = msg::decode::<MarkerArray>(bytes);
}

fn arb_header() -> impl Strategy<Value = Header> {
    (any::<i32>(), any::<u32>(), ".{0,12}").prop_map(|(sec, nanosec, frame_id)| Header {
        stamp: Time { sec, nanosec },
        frame_id,
    })
}

fn arb_point() -> impl Strategy<Value = Point> {
    (-1e6..1e6f64, -1e6..1e6f64, -1e6..1e6f64).prop_map(|(x, y, z)| Point { x, y, z })
}

fn arb_marker() -> impl Strategy<Value = Marker> {
    (
        arb_header(),
        "[a-z]{0,8}",
        any::<i32>(),
        0..13i32,
        proptest::collection::vec(arb_point(), 0..5),
        proptest::collection::vec((0.0..1.0f32, 0.0..1.0f32), 0..3),
        ".{0,16}",
        proptest::collection::vec(any::<u8>(), 0..9),
        any::<bool>(),
    )
        .prop_map(
            |(header, ns, id, type_, points, uvs, text, mesh, frame_locked)| Marker {
                header,
                ns,
                id,
                type_,
                points,
                uv_coordinates: uvs
                    .into_iter()
                    .map(|(u, v)| UVCoordinate { u, v })
                    .collect(),
                text,
                mesh_file: MeshFile {
                    filename: "m.stl".into(),
                    data: mesh,
                },
                frame_locked,
                ..Marker::default()
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn random_bodies_never_panic(body in proptest::collection::vec(any::<u8>(), 0..400)) {
        let mut bytes = vec![0, 1, 0, 0];
        bytes.extend_from_slice(&body);
        decode_all(&bytes);
    }

    #[test]
    fn damaged_cases_never_panic(
        which in 0usize..11,
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
    ) {
        let cases = cases();
        let case = &cases[which % cases.len()];
        let mut bytes = case.bytes.clone();
        for (at, value) in edits {
            let i = at.index(bytes.len());
            bytes[i] = value;
        }
        decode_all(&bytes);
    }

    #[test]
    fn markers_round_trip(markers in proptest::collection::vec(arb_marker(), 0..4)) {
        let array = MarkerArray { markers };
        let bytes = msg::encode(&array).unwrap();
        prop_assert_eq!(msg::decode::<MarkerArray>(&bytes).unwrap(), array);
    }

    #[test]
    fn images_and_grids_round_trip(
        header in arb_header(),
        data in proptest::collection::vec(any::<u8>(), 0..64),
        cells in proptest::collection::vec(any::<i8>(), 0..64),
        d in proptest::collection::vec(-1.0..1.0f64, 0..9),
    ) {
        let img = Image { header: header.clone(), width: 3, encoding: "mono8".into(), data, ..Image::default() };
        prop_assert_eq!(msg::decode::<Image>(&msg::encode(&img).unwrap()).unwrap(), img);
        let grid = OccupancyGrid { header: header.clone(), data: cells, ..OccupancyGrid::default() };
        prop_assert_eq!(msg::decode::<OccupancyGrid>(&msg::encode(&grid).unwrap()).unwrap(), grid);
        let info = CameraInfo { header, d, ..CameraInfo::default() };
        prop_assert_eq!(msg::decode::<CameraInfo>(&msg::encode(&info).unwrap()).unwrap(), info);
    }
}
