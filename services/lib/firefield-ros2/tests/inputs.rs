//! The robot side: ROS 2 sensors and TF in, firefield's sensor messages out, each placed with
//! the transforms at its stamp; bad inputs dropped with a counted reason.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)]

use firefield_proto::RobotId;
use firefield_proto::msg::ThermalEncoding;
use firefield_ros2::config::Ros2Config;
use firefield_ros2::convert::yaw_quaternion;
use firefield_ros2::inputs::{InputError, RobotInputs};
use firefield_ros2::msg::builtin_interfaces::Time;
use firefield_ros2::msg::geometry_msgs::{Transform, TransformStamped, Vector3};
use firefield_ros2::msg::sensor_msgs::{CameraInfo, Image, PointCloud2, PointField};
use firefield_ros2::msg::std_msgs::Header;
use firefield_ros2::msg::tf2_msgs::TFMessage;

const SEC: i32 = 1_765_000_000;

fn header(frame: &str, sec: i32, nanosec: u32) -> Header {
    Header {
        stamp: Time { sec, nanosec },
        frame_id: frame.into(),
    }
}

fn tf(
    parent: &str,
    child: &str,
    sec: i32,
    nanosec: u32,
    xyz: [f64; 3],
    yaw: f64,
) -> TransformStamped {
    TransformStamped {
        header: header(parent, sec, nanosec),
        child_frame_id: child.into(),
        transform: Transform {
            translation: Vector3 {
                x: xyz[0],
                y: xyz[1],
                z: xyz[2],
            },
            rotation: yaw_quaternion(yaw),
        },
    }
}

fn camera_info(frame: &str) -> CameraInfo {
    CameraInfo {
        header: header(frame, SEC, 0),
        width: 4,
        height: 3,
        distortion_model: "plumb_bob".into(),
        d: vec![0.1, -0.01, 0.0, 0.0, 0.0],
        k: [100.0, 0.0, 2.0, 0.0, 100.0, 1.5, 0.0, 0.0, 1.0],
        ..CameraInfo::default()
    }
}

/// A robot whose body moves from x = 0 to x = 2 m over one second (map -> body), with a
/// thermal camera, a depth camera and a LiDAR mounted on it.
fn robot() -> RobotInputs {
    let mut inputs = RobotInputs::new(RobotId::new("spot1").unwrap(), Ros2Config::default());
    let moving = TFMessage {
        transforms: vec![
            tf("map", "body", SEC, 0, [0.0, 0.0, 0.5], 0.0),
            tf("map", "body", SEC + 1, 0, [2.0, 0.0, 0.5], 0.0),
        ],
    };
    inputs.on_tf(&moving, false).unwrap();
    let mounts = TFMessage {
        transforms: vec![
            tf("body", "thermal_optical", SEC, 0, [0.3, 0.0, 0.2], 0.0),
            tf("body", "depth_optical", SEC, 0, [0.3, 0.05, 0.2], 0.0),
            tf(
                "/body",
                "lidar",
                SEC,
                0,
                [0.0, 0.0, 0.4],
                std::f64::consts::FRAC_PI_2,
            ),
        ],
    };
    inputs.on_tf(&mounts, true).unwrap();
    inputs
        .on_thermal_info(&camera_info("thermal_optical"))
        .unwrap();
    inputs.on_depth_info(&camera_info("depth_optical")).unwrap();
    inputs
}

fn image(frame: &str, nanosec: u32, encoding: &str, pixel: &[u8], step_pad: usize) -> Image {
    let (w, h) = (4_u32, 3_u32);
    let row = pixel.len() * w as usize + step_pad;
    let mut data = Vec::new();
    for _ in 0..h {
        for _ in 0..w {
            data.extend_from_slice(pixel);
        }
        data.extend(std::iter::repeat_n(0xEE, step_pad));
    }
    Image {
        header: header(frame, SEC, nanosec),
        height: h,
        width: w,
        encoding: encoding.into(),
        is_bigendian: 0,
        step: row as u32,
        data,
    }
}

#[test]
fn a_thermal_frame_is_placed_with_the_pose_at_its_stamp_and_its_mount() {
    let mut inputs = robot();
    let out = inputs
        .on_thermal(&image(
            "thermal_optical",
            500_000_000,
            "32FC1",
            &400.0_f32.to_le_bytes(),
            3,
        ))
        .unwrap();
    let pose = &out.poses[0];
    assert!((pose.x_m - 1.0).abs() < 1e-9, "midway: {}", pose.x_m);
    assert_eq!(pose.stamp_ns, 1_765_000_000_500_000_000);
    let thermal = out.thermal.unwrap();
    assert_eq!(thermal.encoding, ThermalEncoding::KelvinF32);
    assert_eq!(
        thermal.kelvin().unwrap(),
        vec![400.0; 12],
        "row padding dropped"
    );
    assert_eq!(thermal.frame_id, "thermal_optical");
    assert_eq!(thermal.robot_from_thermal.translation_m, [0.3, 0.0, 0.2]);
    assert!((thermal.map_from_robot.translation_m[0] - 1.0).abs() < 1e-9);
    assert_eq!(thermal.intrinsics.distortion, [0.1, -0.01, 0.0, 0.0, 0.0]);

    // Decikelvin counts: 4000 × 0.1 = 400 K.
    let counts = inputs
        .on_thermal(&image(
            "thermal_optical",
            0,
            "16UC1",
            &4000_u16.to_le_bytes(),
            0,
        ))
        .unwrap()
        .thermal
        .unwrap();
    assert_eq!(counts.encoding, ThermalEncoding::CountsU16);
    assert_eq!(counts.kelvin().unwrap(), vec![400.0; 12]);
}

#[test]
fn depth_comes_in_millimetres_or_metres_and_knows_the_thermal_camera() {
    let mut inputs = robot();
    let mm = inputs
        .on_depth(&image(
            "depth_optical",
            0,
            "16UC1",
            &1500_u16.to_le_bytes(),
            0,
        ))
        .unwrap()
        .depth
        .unwrap();
    assert_eq!(mm.depth_counts().unwrap(), vec![1500; 12]);
    assert_eq!(mm.depth_scale_m, 0.001);
    assert!((mm.thermal_from_depth.translation_m[1] - 0.05).abs() < 1e-12);
    let m = inputs
        .on_depth(&image(
            "depth_optical",
            0,
            "32FC1",
            &1.5_f32.to_le_bytes(),
            0,
        ))
        .unwrap()
        .depth
        .unwrap();
    assert_eq!(m.depth_counts().unwrap(), vec![1500; 12]);
    let nan = inputs
        .on_depth(&image(
            "depth_optical",
            0,
            "32FC1",
            &f32::NAN.to_le_bytes(),
            0,
        ))
        .unwrap()
        .depth
        .unwrap();
    assert_eq!(nan.depth_counts().unwrap(), vec![0; 12], "no return");
}

fn cloud(points: &[[f32; 4]], x_offset: u32) -> PointCloud2 {
    let field = |name: &str, offset| PointField {
        name: name.into(),
        offset,
        datatype: PointField::FLOAT32,
        count: 1,
    };
    // intensity first, then x, y, z, then 4 bytes of padding: a 20-byte point.
    let mut data = Vec::new();
    for p in points {
        for v in [p[3], p[0], p[1], p[2], 0.0] {
            data.extend_from_slice(&v.to_le_bytes());
        }
    }
    PointCloud2 {
        header: header("lidar", SEC, 0),
        height: 1,
        width: points.len() as u32,
        fields: vec![
            field("intensity", 0),
            field("x", x_offset),
            field("y", 8),
            field("z", 12),
        ],
        is_bigendian: false,
        point_step: 20,
        row_step: 20 * points.len() as u32,
        data,
        is_dense: false,
    }
}

#[test]
fn a_lidar_cloud_goes_to_the_map_frame_without_its_nan_points() {
    let mut inputs = robot();
    let out = inputs
        .on_cloud(&cloud(
            &[
                [1.0, 0.0, 0.0, 9.0],
                [f32::NAN, 0.0, 0.0, 1.0],
                [0.0, 2.0, -0.9, 3.0],
            ],
            4,
        ))
        .unwrap();
    let lidar = out.lidar.unwrap();
    assert_eq!(lidar.frame_id, "map");
    assert_eq!(lidar.n_points, 2);
    let xyz = lidar.xyz().unwrap();
    // The LiDAR is turned 90° left on the body at (0, 0, 0.5) + (0, 0, 0.4): its x is the map's y.
    let close = |a: [f32; 3], b: [f32; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5);
    assert!(close(xyz[0], [0.0, 1.0, 0.9]), "{:?}", xyz[0]);
    assert!(close(xyz[1], [-2.0, 0.0, 0.0]), "{:?}", xyz[1]);
    assert_eq!(
        lidar.sensor_origin_m.map(|o| (o[2] * 10.0).round()),
        Some(9.0)
    );
}

#[test]
fn bad_inputs_are_dropped_with_a_counted_reason_and_nothing_is_guessed() {
    let mut inputs = robot();
    let px = 400.0_f32.to_le_bytes();
    // 0.35 s past the last map -> body sample: beyond the 0.1 s tolerance.
    let late = Image {
        header: header("thermal_optical", SEC + 1, 350_000_000),
        ..image("thermal_optical", 0, "32FC1", &px, 0)
    };
    let err = inputs.on_thermal(&late).unwrap_err();
    assert!(matches!(err, InputError::Tf(_)), "{err}");
    assert!(err.to_string().contains("0.35 s"), "{err}");
    // A step that does not match: more rows than data.
    let mut short = image("thermal_optical", 0, "32FC1", &px, 0);
    short.step = 64;
    assert!(matches!(
        inputs.on_thermal(&short),
        Err(InputError::Image(_))
    ));
    let mut odd = image("thermal_optical", 0, "bgr8", &[1, 2, 3], 0);
    odd.step = 12;
    assert!(matches!(inputs.on_thermal(&odd), Err(InputError::Image(_))));
    // Fields that lie: x beyond the point.
    assert!(matches!(
        inputs.on_cloud(&cloud(&[[1.0, 0.0, 0.0, 0.0]], 18)),
        Err(InputError::Cloud(_))
    ));
    let mut truncated = cloud(&[[1.0, 0.0, 0.0, 0.0]; 3], 4);
    truncated.data.truncate(50);
    assert!(matches!(
        inputs.on_cloud(&truncated),
        Err(InputError::Cloud(_))
    ));
    // An unknown frame.
    let lost = Image {
        header: header("elsewhere", SEC, 0),
        ..image("thermal_optical", 0, "32FC1", &px, 0)
    };
    assert!(matches!(inputs.on_thermal(&lost), Err(InputError::Tf(_))));
    let dropped = inputs.dropped();
    assert_eq!(dropped.get("tf_unknown"), Some(&2));
    assert_eq!(dropped.get("bad_image"), Some(&2));
    assert_eq!(dropped.get("bad_cloud"), Some(&2));
    // Without a camera_info, no frame.
    let mut bare = RobotInputs::new(RobotId::new("spot1").unwrap(), Ros2Config::default());
    assert!(matches!(
        bare.on_thermal(&image("thermal_optical", 0, "32FC1", &px, 0)),
        Err(InputError::NoCameraInfo(_))
    ));
}
