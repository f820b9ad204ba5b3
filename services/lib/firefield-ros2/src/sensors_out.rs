//! firefield's sensor messages as a Spot's ROS 2 driver publishes them (what the simulator
//! speaks with `--ros2`): `16UC1`/`32FC1` images with their camera infos, the LiDAR cloud as a
//! `PointCloud2` in the `lidar` frame, and the frames on `/tf` and `/tf_static`.

use firefield_proto::msg::{
    DepthImage, Intrinsics, PointCloud, ThermalEncoding, ThermalImage, Transform,
};
use nalgebra::{Isometry3, Point3, Quaternion as NaQuaternion, Translation3, UnitQuaternion};

use crate::convert::{ConvertError, header};
use crate::msg::geometry_msgs::{Quaternion, Transform as RosTransform, TransformStamped, Vector3};
use crate::msg::sensor_msgs::{CameraInfo, Image, PointCloud2, PointField};
use crate::msg::tf2_msgs::TFMessage;

/// The LiDAR's frame on the simulated Spot: the body's axes, at the sensor's origin.
pub const LIDAR_FRAME: &str = "lidar";

fn isometry(t: &Transform) -> Isometry3<f64> {
    let [x, y, z] = t.translation_m;
    let [qx, qy, qz, qw] = t.rotation_xyzw;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_quaternion(NaQuaternion::new(qw, qx, qy, qz)),
    )
}

/// `parent_from_child` as a ROS transform at `stamp_ns`.
pub fn transform(
    stamp_ns: u64,
    parent: &str,
    child: &str,
    t: &Isometry3<f64>,
) -> Result<TransformStamped, ConvertError> {
    let v = t.translation.vector;
    let q = t.rotation.quaternion();
    Ok(TransformStamped {
        header: header(stamp_ns, parent)?,
        child_frame_id: child.to_owned(),
        transform: RosTransform {
            translation: Vector3 {
                x: v.x,
                y: v.y,
                z: v.z,
            },
            rotation: Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        },
    })
}

/// A camera's `camera_info` (plumb_bob) at `stamp_ns`.
pub fn camera_info(
    stamp_ns: u64,
    frame: &str,
    width: u32,
    height: u32,
    k: &Intrinsics,
) -> Result<CameraInfo, ConvertError> {
    Ok(CameraInfo {
        header: header(stamp_ns, frame)?,
        width,
        height,
        distortion_model: "plumb_bob".into(),
        d: k.distortion.to_vec(),
        k: [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        ..CameraInfo::default()
    })
}

/// A thermal frame as a ROS image: `16UC1` counts (the robot side's `thermal_scale` must be the
/// frame's `scale_k_per_count`) or `32FC1` kelvin; its camera info; its mount on the body.
pub fn thermal(
    t: &ThermalImage,
    body: &str,
) -> Result<(Image, CameraInfo, TransformStamped), ConvertError> {
    let (encoding, bytes) = match t.encoding {
        ThermalEncoding::CountsU16 => ("16UC1", 2),
        ThermalEncoding::KelvinF32 => ("32FC1", 4),
    };
    let image = Image {
        header: header(t.stamp_ns, &t.frame_id)?,
        height: t.height,
        width: t.width,
        encoding: encoding.into(),
        is_bigendian: 0,
        step: t.width * bytes,
        data: t.data.clone(),
    };
    let info = camera_info(t.stamp_ns, &t.frame_id, t.width, t.height, &t.intrinsics)?;
    let mount = transform(
        t.stamp_ns,
        body,
        &t.frame_id,
        &isometry(&t.robot_from_thermal),
    )?;
    Ok((image, info, mount))
}

/// A depth frame as a ROS `16UC1` image in millimetres (the frame's scale must be 1 mm), its
/// camera info and its mount on the body.
pub fn depth(
    d: &DepthImage,
    body: &str,
) -> Result<(Image, CameraInfo, TransformStamped), ConvertError> {
    if (d.depth_scale_m - 0.001).abs() > 1e-12 {
        return Err(ConvertError::Invalid(format!(
            "depth scale {} m: a 16UC1 depth image is in millimetres",
            d.depth_scale_m
        )));
    }
    let image = Image {
        header: header(d.stamp_ns, &d.frame_id)?,
        height: d.height,
        width: d.width,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: d.width * 2,
        data: d.data.clone(),
    };
    let info = camera_info(d.stamp_ns, &d.frame_id, d.width, d.height, &d.intrinsics)?;
    let mount = transform(
        d.stamp_ns,
        body,
        &d.frame_id,
        &isometry(&d.robot_from_depth),
    )?;
    Ok((image, info, mount))
}

/// The robot's pose (`map_from_robot`) on `/tf`.
pub fn pose_tf(
    stamp_ns: u64,
    map: &str,
    body: &str,
    map_from_robot: &Transform,
) -> Result<TFMessage, ConvertError> {
    Ok(TFMessage {
        transforms: vec![transform(stamp_ns, map, body, &isometry(map_from_robot))?],
    })
}

/// A map-frame LiDAR cloud as a `PointCloud2` (`x`, `y`, `z` FLOAT32, 12-byte points) in the
/// [`LIDAR_FRAME`]: the body's axes at the cloud's sensor origin. Also the LiDAR's mount on the
/// body (for `/tf_static`).
pub fn lidar(
    cloud: &PointCloud,
    map_from_robot: &Transform,
    body: &str,
) -> Result<(PointCloud2, TransformStamped), ConvertError> {
    let origin = cloud
        .sensor_origin_m
        .ok_or_else(|| ConvertError::Invalid("a LiDAR cloud without its sensor origin".into()))?;
    let map_from_body = isometry(map_from_robot);
    let in_body = map_from_body.inverse() * Point3::new(origin[0], origin[1], origin[2]);
    let body_from_lidar = Isometry3::translation(in_body.x, in_body.y, in_body.z);
    let lidar_from_map = (map_from_body * body_from_lidar).inverse();
    let points = cloud
        .xyz()
        .map_err(|e| ConvertError::Invalid(e.to_string()))?;
    let mut data = Vec::with_capacity(points.len() * 12);
    for p in &points {
        let l = lidar_from_map * Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        for v in [l.x, l.y, l.z] {
            data.extend_from_slice(&(v as f32).to_le_bytes());
        }
    }
    let field = |name: &str, offset| PointField {
        name: name.into(),
        offset,
        datatype: PointField::FLOAT32,
        count: 1,
    };
    let n = u32::try_from(points.len()).unwrap_or(u32::MAX);
    let msg = PointCloud2 {
        header: header(cloud.stamp_ns, LIDAR_FRAME)?,
        height: 1,
        width: n,
        fields: vec![field("x", 0), field("y", 4), field("z", 8)],
        is_bigendian: false,
        point_step: 12,
        row_step: 12 * n,
        data,
        is_dense: true,
    };
    let mount = transform(cloud.stamp_ns, body, LIDAR_FRAME, &body_from_lidar)?;
    Ok((msg, mount))
}
