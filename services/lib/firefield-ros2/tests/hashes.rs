//! RIHS01 type hashes and ros2msg schemas, computed from the Rust type descriptions, against
//! the values rosbags gives for ROS 2 Jazzy (tests/data/ros2/hashes.json, hash_inputs.json,
//! schemas.json; `make_cases.py` made them). A hash that drifts here would make rmw_zenoh
//! peers ignore firefield's topics.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::PathBuf;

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
use firefield_ros2::msg::{
    self, ElementType, Primitive, RosMessage, Shape, TypeDescription, dds_type_name,
};

/// What the tests compare for one type.
struct Computed {
    name: &'static str,
    description: TypeDescription,
    hash: String,
    schema: String,
}

fn computed<M: RosMessage>() -> Computed {
    Computed {
        name: M::NAME,
        description: M::description(),
        hash: msg::type_hash::<M>(),
        schema: msg::ros2msg_schema::<M>(),
    }
}

fn all_types() -> Vec<Computed> {
    vec![
        computed::<Time>(),
        computed::<Duration>(),
        computed::<Header>(),
        computed::<ColorRGBA>(),
        computed::<Point>(),
        computed::<Vector3>(),
        computed::<Quaternion>(),
        computed::<Pose>(),
        computed::<PoseStamped>(),
        computed::<Transform>(),
        computed::<TransformStamped>(),
        computed::<Image>(),
        computed::<CameraInfo>(),
        computed::<RegionOfInterest>(),
        computed::<PointCloud2>(),
        computed::<PointField>(),
        computed::<CompressedImage>(),
        computed::<TFMessage>(),
        computed::<OccupancyGrid>(),
        computed::<MapMetaData>(),
        computed::<Path>(),
        computed::<Marker>(),
        computed::<MarkerArray>(),
        computed::<UVCoordinate>(),
        computed::<MeshFile>(),
    ]
}

fn pinned(file: &str) -> BTreeMap<String, String> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/ros2")
        .join(file);
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn pinned_files_cover_exactly_the_rust_types() {
    let names: Vec<&str> = all_types().iter().map(|t| t.name).collect();
    for file in ["hashes.json", "hash_inputs.json", "schemas.json"] {
        let keys: Vec<String> = pinned(file).into_keys().collect();
        let mut sorted = names.clone();
        sorted.sort_unstable();
        assert_eq!(keys, sorted, "{file}");
    }
}

#[test]
fn hash_json_is_byte_identical_to_what_rosbags_hashes() {
    let inputs = pinned("hash_inputs.json");
    for t in all_types() {
        assert_eq!(t.description.hash_json(), inputs[t.name], "{}", t.name);
    }
}

#[test]
fn computed_hashes_equal_the_pinned_jazzy_hashes() {
    let hashes = pinned("hashes.json");
    for t in all_types() {
        assert_eq!(t.hash, hashes[t.name], "{}", t.name);
        assert!(t.hash.starts_with("RIHS01_"));
        let hex = &t.hash["RIHS01_".len()..];
        assert_eq!(hex.len(), 64);
        assert!(hex.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f')));
    }
}

#[test]
fn well_known_hashes() {
    // Pinned here as well as in hashes.json, so that regenerating the data cannot move the two
    // hashes firefield's ROS 2 peers look up most.
    assert_eq!(
        msg::type_hash::<Image>(),
        "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47"
    );
    assert_eq!(
        msg::type_hash::<TFMessage>(),
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
    );
}

#[test]
fn schemas_are_what_rosbags_writes() {
    let schemas = pinned("schemas.json");
    for t in all_types() {
        assert_eq!(t.schema, schemas[t.name], "{}", t.name);
    }
}

#[test]
fn schema_shape() {
    let schema = msg::ros2msg_schema::<PoseStamped>();
    let sep = "=".repeat(80);
    assert_eq!(
        schema,
        format!(
            "std_msgs/Header header\ngeometry_msgs/Pose pose\n\
             {sep}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
             {sep}\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n\
             {sep}\nMSG: geometry_msgs/Pose\ngeometry_msgs/Point position\n\
             geometry_msgs/Quaternion orientation\n\
             {sep}\nMSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n\
             {sep}\nMSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
        )
    );
    let camera = msg::ros2msg_schema::<CameraInfo>();
    assert!(camera.contains("\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\n"));
    let markers = msg::ros2msg_schema::<MarkerArray>();
    assert!(markers.starts_with("visualization_msgs/Marker[] markers\n"));
    assert!(markers.contains("\nint32 CYLINDER=3\n"));
    assert!(markers.contains("\ngeometry_msgs/Point[] points\n"));
    assert_eq!(markers.matches("MSG: std_msgs/Header\n").count(), 1);
}

#[test]
fn descriptions_list_each_reference_once_sorted() {
    for t in all_types() {
        let names: Vec<&str> = t
            .description
            .referenced_type_descriptions
            .iter()
            .map(|r| r.type_name)
            .collect();
        let mut sorted = names.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(names, sorted, "{}", t.name);
        assert!(!names.contains(&t.name));
        // Every nested field names a type the description carries.
        for d in std::iter::once(&t.description.type_description)
            .chain(&t.description.referenced_type_descriptions)
        {
            for f in &d.fields {
                if let ElementType::Nested(n) = f.field_type.element {
                    assert!(names.contains(&n), "{}: {n} missing", t.name);
                }
            }
        }
    }
}

#[test]
fn field_type_ids_follow_rep_2011() {
    let info = CameraInfo::description();
    let ids: Vec<(&str, u8, u64)> = info
        .type_description
        .fields
        .iter()
        .map(|f| (f.name, f.field_type.type_id(), f.field_type.capacity()))
        .collect();
    assert_eq!(
        ids,
        [
            ("header", 1, 0),
            ("height", 7, 0),
            ("width", 7, 0),
            ("distortion_model", 17, 0),
            ("d", 155, 0),
            ("k", 59, 9),
            ("r", 59, 9),
            ("p", 59, 12),
            ("binning_x", 7, 0),
            ("binning_y", 7, 0),
            ("roi", 1, 0),
        ]
    );
    let bounded = msg::FieldType {
        element: ElementType::BoundedString(8),
        shape: Shape::BoundedSequence(3),
    };
    assert_eq!(bounded.type_id(), 21 + 96);
    assert_eq!(bounded.string_capacity(), 8);
    assert_eq!(bounded.msg_text(), "string<=8[<=3]");
    assert_eq!(Primitive::Bool.type_id(), 15);
}

#[test]
fn dds_type_names() {
    for (ros, dds) in [
        (Image::NAME, "sensor_msgs::msg::dds_::Image_"),
        (TFMessage::NAME, "tf2_msgs::msg::dds_::TFMessage_"),
        (
            MarkerArray::NAME,
            "visualization_msgs::msg::dds_::MarkerArray_",
        ),
        (Time::NAME, "builtin_interfaces::msg::dds_::Time_"),
    ] {
        assert_eq!(dds_type_name(ros).as_deref(), Some(dds));
    }
    for bad in [
        "",
        "Image",
        "sensor_msgs/Image",
        "a//b",
        "a/msg/b/c",
        "a/msg/b c",
    ] {
        assert_eq!(dds_type_name(bad), None, "{bad:?}");
    }
}
