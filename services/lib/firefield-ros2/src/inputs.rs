//! The robot side of the ROS 2 face, as a pure state machine: a real Spot's ROS 2 sensors and
//! TF in, firefield's sensor messages out (docs/ros2.md, "Inputs"). Each frame is placed with
//! the transforms at its header stamp; one whose transforms are not known within the tolerance
//! is dropped and counted, never guessed.

use std::collections::BTreeMap;

use firefield_proto::RobotId;
use firefield_proto::msg::{
    DepthImage, Header as FfHeader, Intrinsics, MAP_FRAME, PointCloud, Pose, ThermalEncoding,
    ThermalImage, Transform,
};
use nalgebra::{Isometry3, Point3};

use crate::config::Ros2Config;
use crate::convert::{self, ConvertError};
use crate::msg::sensor_msgs::{CameraInfo, Image, PointCloud2, PointField};
use crate::msg::tf2_msgs::TFMessage;
use crate::tf::{StampedTransform, TfBuffer, TfConfig};

/// Why a ROS 2 input was dropped: the counter it goes to, and the detail for the log.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InputError {
    /// No `camera_info` for the image's camera yet.
    #[error("no camera_info yet for {0}")]
    NoCameraInfo(&'static str),
    /// A `camera_info` that cannot describe firefield's pinhole + plumb_bob camera.
    #[error("camera_info: {0}")]
    CameraInfo(String),
    /// The image's encoding, step or size do not hold together.
    #[error("image: {0}")]
    Image(String),
    /// The cloud's fields lie (offsets beyond the point, no x/y/z FLOAT32, a wrong size).
    #[error("point cloud: {0}")]
    Cloud(String),
    /// A transform the message needs is unknown within the tolerance.
    #[error("tf: {0}")]
    Tf(String),
    /// The stamp or another field does not convert.
    #[error(transparent)]
    Convert(#[from] ConvertError),
    /// The firefield message built does not validate.
    #[error("{0}")]
    Proto(String),
}

impl InputError {
    /// The counter this error goes to.
    #[must_use]
    pub fn reason(&self) -> &'static str {
        match self {
            Self::NoCameraInfo(_) => "no_camera_info",
            Self::CameraInfo(_) => "bad_camera_info",
            Self::Image(_) => "bad_image",
            Self::Cloud(_) => "bad_cloud",
            Self::Tf(_) => "tf_unknown",
            Self::Convert(_) => "unconvertible",
            Self::Proto(_) => "invalid",
        }
    }
}

/// What one input gave: firefield messages to publish (the pose at the frame's stamp first).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Outputs {
    pub poses: Vec<Pose>,
    pub thermal: Option<ThermalImage>,
    pub depth: Option<DepthImage>,
    pub lidar: Option<PointCloud>,
}

/// The robot side's state: TF, the two cameras' calibrations, the counts of drops per reason.
#[derive(Debug)]
pub struct RobotInputs {
    robot: RobotId,
    config: Ros2Config,
    tf: TfBuffer,
    thermal_info: Option<(String, Intrinsics)>,
    depth_info: Option<(String, Intrinsics)>,
    dropped: BTreeMap<&'static str, u64>,
}

fn tolerance_ns(config: &Ros2Config) -> u64 {
    (config.tf_tolerance_s * 1e9).round() as u64
}

fn transform_of(iso: &Isometry3<f64>) -> Transform {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Transform {
        translation_m: [t.x, t.y, t.z],
        rotation_xyzw: [q.i, q.j, q.k, q.w],
    }
}

/// The intrinsics of a `camera_info`: `plumb_bob` (or `rational_polynomial` with its first five
/// coefficients in the same order when the rest are zero), or no distortion at all.
pub fn intrinsics(info: &CameraInfo) -> Result<Intrinsics, InputError> {
    let k = &info.k;
    let (fx, fy, cx, cy) = (k[0], k[4], k[2], k[5]);
    if !(fx > 0.0 && fy > 0.0 && fx.is_finite() && fy.is_finite()) {
        return Err(InputError::CameraInfo(format!(
            "K has focal lengths fx = {fx}, fy = {fy}: give positive ones"
        )));
    }
    if !(cx.is_finite() && cy.is_finite()) {
        return Err(InputError::CameraInfo(
            "K's principal point is not finite".into(),
        ));
    }
    let mut distortion = [0.0; 5];
    let model = info.distortion_model.as_str();
    let extra_nonzero = info.d.iter().skip(5).any(|&c| c != 0.0);
    match model {
        "" if info.d.iter().all(|&c| c == 0.0) => {}
        "plumb_bob" | "rational_polynomial" if !extra_nonzero => {
            for (dst, &src) in distortion.iter_mut().zip(&info.d) {
                *dst = src;
            }
        }
        other => {
            return Err(InputError::CameraInfo(format!(
                "distortion model {other:?} with {} coefficients: firefield takes plumb_bob",
                info.d.len()
            )));
        }
    }
    if distortion.iter().any(|c| !c.is_finite()) {
        return Err(InputError::CameraInfo("D is not finite".into()));
    }
    Ok(Intrinsics {
        fx,
        fy,
        cx,
        cy,
        distortion,
    })
}

/// The rows of an image: `height` rows of `row_bytes` each, `step` apart. `step` and the data
/// length must hold them.
fn rows(image: &Image, pixel_bytes: usize) -> Result<impl Iterator<Item = &[u8]>, InputError> {
    if image.is_bigendian != 0 && pixel_bytes > 1 {
        return Err(InputError::Image(format!(
            "{} is big-endian: firefield takes little-endian images",
            image.encoding
        )));
    }
    let (w, h, step) = (
        image.width as usize,
        image.height as usize,
        image.step as usize,
    );
    if w == 0 || h == 0 {
        return Err(InputError::Image(format!(
            "{w} x {h} pixels: an empty image"
        )));
    }
    let row_bytes = w * pixel_bytes;
    if step < row_bytes {
        return Err(InputError::Image(format!(
            "step {step} is less than {w} pixels of {pixel_bytes} bytes"
        )));
    }
    let needed = step * (h - 1) + row_bytes;
    if image.data.len() < needed {
        return Err(InputError::Image(format!(
            "{} bytes of data for {h} rows of step {step}: {needed} needed",
            image.data.len()
        )));
    }
    Ok(image
        .data
        .chunks(step)
        .take(h)
        .map(move |row| &row[..row_bytes]))
}

/// The pixels of an image without its row padding.
fn packed(image: &Image, pixel_bytes: usize) -> Result<Vec<u8>, InputError> {
    let mut data = Vec::with_capacity(image.width as usize * image.height as usize * pixel_bytes);
    for row in rows(image, pixel_bytes)? {
        data.extend_from_slice(row);
    }
    Ok(data)
}

/// `msg` if it validates as a firefield message.
fn validated<T: firefield_proto::Validate>(msg: T) -> Result<T, InputError> {
    msg.validate()
        .map_err(|e| InputError::Proto(e.to_string()))?;
    Ok(msg)
}

/// A frame placed in the world: its stamp, the robot's pose then, and its sensor's mount.
struct Placed {
    stamp_ns: u64,
    map_from_body: Isometry3<f64>,
    body_from_sensor: Isometry3<f64>,
    pose: Pose,
}

impl RobotInputs {
    /// The robot side for `robot` with `config` (frames, topic names, thermal scaling).
    #[must_use]
    pub fn new(robot: RobotId, config: Ros2Config) -> Self {
        Self {
            robot,
            config,
            tf: TfBuffer::new(TfConfig::default()),
            thermal_info: None,
            depth_info: None,
            dropped: BTreeMap::new(),
        }
    }

    /// Inputs dropped so far, per reason.
    #[must_use]
    pub fn dropped(&self) -> &BTreeMap<&'static str, u64> {
        &self.dropped
    }

    fn count<T>(&mut self, result: Result<T, InputError>) -> Result<T, InputError> {
        if let Err(e) = &result {
            *self.dropped.entry(e.reason()).or_default() += 1;
        }
        result
    }

    /// `/tf` (`is_static` false) or `/tf_static`: every transform of the message that is valid
    /// goes into the buffer; the invalid ones are counted (`bad_tf`) and, if none was valid,
    /// the error of the first returned. Out: the robot's pose at the stamp of each transform
    /// of the body frame (the pose stream between frames).
    pub fn on_tf(&mut self, msg: &TFMessage, is_static: bool) -> Result<Vec<Pose>, InputError> {
        let mut first = None;
        let mut body_stamps = Vec::new();
        let mut inserted = 0_usize;
        for t in &msg.transforms {
            let one = convert::stamp_ns(t.header.stamp)
                .map_err(InputError::from)
                .and_then(|stamp| {
                    let tr = &t.transform;
                    let s = StampedTransform {
                        parent: t.header.frame_id.clone(),
                        child: t.child_frame_id.clone(),
                        stamp_ns: i64::try_from(stamp).unwrap_or(i64::MAX),
                        translation: [tr.translation.x, tr.translation.y, tr.translation.z],
                        rotation: [tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w],
                    };
                    self.tf
                        .insert(&s, is_static)
                        .map_err(|e| InputError::Tf(e.to_string()))?;
                    Ok(stamp)
                });
            match one {
                Ok(stamp) => {
                    inserted += 1;
                    if t.child_frame_id.trim_start_matches('/') == self.config.body_frame {
                        body_stamps.push(stamp);
                    }
                }
                Err(e) => {
                    *self.dropped.entry("bad_tf").or_default() += 1;
                    first.get_or_insert(e);
                }
            }
        }
        if let Some(e) = first {
            if inserted == 0 {
                return Err(e);
            }
        }
        Ok(body_stamps
            .into_iter()
            .filter_map(|stamp| self.pose_at(stamp).ok().map(|(_, pose)| pose))
            .collect())
    }

    /// A thermal `camera_info`.
    pub fn on_thermal_info(&mut self, info: &CameraInfo) -> Result<(), InputError> {
        let result = intrinsics(info);
        let k = self.count(result)?;
        self.thermal_info = Some((info.header.frame_id.clone(), k));
        Ok(())
    }

    /// A depth `camera_info`.
    pub fn on_depth_info(&mut self, info: &CameraInfo) -> Result<(), InputError> {
        let result = intrinsics(info);
        let k = self.count(result)?;
        self.depth_info = Some((info.header.frame_id.clone(), k));
        Ok(())
    }

    fn lookup(
        &self,
        target: &str,
        source: &str,
        stamp_ns: u64,
    ) -> Result<Isometry3<f64>, InputError> {
        self.tf
            .lookup(
                target,
                source,
                i64::try_from(stamp_ns).unwrap_or(i64::MAX),
                tolerance_ns(&self.config),
            )
            .map_err(|e| InputError::Tf(e.to_string()))
    }

    /// The robot's pose in the map at `stamp_ns`, from TF.
    fn pose_at(&self, stamp_ns: u64) -> Result<(Isometry3<f64>, Pose), InputError> {
        let map_from_body =
            self.lookup(&self.config.map_frame, &self.config.body_frame, stamp_ns)?;
        let t = map_from_body.translation.vector;
        let (_, _, yaw) = map_from_body.rotation.euler_angles();
        let pose = Pose::new(FfHeader::map(stamp_ns, &self.robot), t.x, t.y, t.z, yaw);
        Ok((map_from_body, pose))
    }

    /// The pose and the sensor's mount at the stamp of a frame with `header`.
    fn place(&self, header: &crate::msg::std_msgs::Header) -> Result<Placed, InputError> {
        let stamp_ns = convert::stamp_ns(header.stamp)?;
        let (map_from_body, pose) = self.pose_at(stamp_ns)?;
        let body_from_sensor = self.lookup(&self.config.body_frame, &header.frame_id, stamp_ns)?;
        Ok(Placed {
            stamp_ns,
            map_from_body,
            body_from_sensor,
            pose,
        })
    }

    /// A thermal image: `32FC1` in kelvin, or `16UC1`/`mono16` as raw × `thermal_scale` +
    /// `thermal_offset` kelvin. Out: the pose at its stamp and a `sensors/thermal` frame.
    pub fn on_thermal(&mut self, image: &Image) -> Result<Outputs, InputError> {
        let result = self.thermal(image);
        self.count(result)
    }

    fn thermal(&self, image: &Image) -> Result<Outputs, InputError> {
        let (_, k) = self
            .thermal_info
            .as_ref()
            .ok_or(InputError::NoCameraInfo("the thermal camera"))?;
        let placed = self.place(&image.header)?;
        let (scale, offset) = (self.config.thermal_scale, self.config.thermal_offset);
        let (encoding, data) = match image.encoding.as_str() {
            "32FC1" => (ThermalEncoding::KelvinF32, packed(image, 4)?),
            "16UC1" | "mono16" if offset == 0.0 => (ThermalEncoding::CountsU16, packed(image, 2)?),
            "16UC1" | "mono16" => {
                let mut data = Vec::with_capacity(image.width as usize * image.height as usize * 4);
                for row in rows(image, 2)? {
                    for px in row.chunks_exact(2) {
                        let raw = f64::from(u16::from_le_bytes([px[0], px[1]]));
                        data.extend_from_slice(&((raw * scale + offset) as f32).to_le_bytes());
                    }
                }
                (ThermalEncoding::KelvinF32, data)
            }
            other => {
                return Err(InputError::Image(format!(
                    "thermal encoding {other:?}: give 32FC1 (kelvin), 16UC1 or mono16"
                )));
            }
        };
        let header = FfHeader::new(placed.stamp_ns, &image.header.frame_id, &self.robot);
        let thermal = validated(ThermalImage {
            stamp_ns: header.stamp_ns,
            frame_id: header.frame_id,
            robot_id: header.robot_id,
            width: image.width,
            height: image.height,
            encoding,
            scale_k_per_count: scale,
            data,
            intrinsics: *k,
            robot_from_thermal: transform_of(&placed.body_from_sensor),
            map_from_robot: transform_of(&placed.map_from_body),
        })?;
        Ok(Outputs {
            poses: vec![placed.pose],
            thermal: Some(thermal),
            ..Outputs::default()
        })
    }

    /// A depth image: `16UC1` in millimetres (REP 118) or `32FC1` in metres (non-finite or
    /// non-positive: no return). Out: the pose at its stamp and a `sensors/depth` frame; it
    /// needs the thermal camera's frame (from its `camera_info`) for `thermal_from_depth`.
    pub fn on_depth(&mut self, image: &Image) -> Result<Outputs, InputError> {
        let result = self.depth(image);
        self.count(result)
    }

    fn depth(&self, image: &Image) -> Result<Outputs, InputError> {
        let (_, k) = self
            .depth_info
            .as_ref()
            .ok_or(InputError::NoCameraInfo("the depth camera"))?;
        let (thermal_frame, _) = self
            .thermal_info
            .as_ref()
            .ok_or(InputError::NoCameraInfo("the thermal camera"))?;
        let placed = self.place(&image.header)?;
        let frame = image.header.frame_id.as_str();
        let thermal_from_depth = self.lookup(thermal_frame, frame, placed.stamp_ns)?;
        let data = match image.encoding.as_str() {
            "16UC1" | "mono16" => packed(image, 2)?,
            "32FC1" => {
                let mut data = Vec::with_capacity(image.width as usize * image.height as usize * 2);
                for row in rows(image, 4)? {
                    for px in row.chunks_exact(4) {
                        let m = f32::from_le_bytes([px[0], px[1], px[2], px[3]]);
                        let mm = if m.is_finite() && m > 0.0 {
                            (f64::from(m) * 1000.0).round().min(f64::from(u16::MAX)) as u16
                        } else {
                            0
                        };
                        data.extend_from_slice(&mm.to_le_bytes());
                    }
                }
                data
            }
            other => {
                return Err(InputError::Image(format!(
                    "depth encoding {other:?}: give 16UC1 (mm) or 32FC1 (m)"
                )));
            }
        };
        let header = FfHeader::new(placed.stamp_ns, frame, &self.robot);
        let depth = validated(DepthImage {
            stamp_ns: header.stamp_ns,
            frame_id: header.frame_id,
            robot_id: header.robot_id,
            width: image.width,
            height: image.height,
            depth_scale_m: 0.001,
            data,
            intrinsics: *k,
            thermal_from_depth: transform_of(&thermal_from_depth),
            robot_from_depth: transform_of(&placed.body_from_sensor),
            map_from_robot: transform_of(&placed.map_from_body),
        })?;
        Ok(Outputs {
            poses: vec![placed.pose],
            depth: Some(depth),
            ..Outputs::default()
        })
    }

    /// A LiDAR cloud: `x`, `y`, `z` FLOAT32 fields at any offsets and `point_step`,
    /// little-endian, dense or not (points with a NaN dropped). Out: the pose at its stamp and
    /// `sensors/lidar` in the map frame with the sensor's origin.
    pub fn on_cloud(&mut self, cloud: &PointCloud2) -> Result<Outputs, InputError> {
        let result = self.cloud(cloud);
        self.count(result)
    }

    fn cloud(&self, cloud: &PointCloud2) -> Result<Outputs, InputError> {
        let stamp_ns = convert::stamp_ns(cloud.header.stamp)?;
        let frame = cloud.header.frame_id.as_str();
        let (_, pose) = self.pose_at(stamp_ns)?;
        let map_from_lidar = self.lookup(&self.config.map_frame, frame, stamp_ns)?;
        let points = cloud_points(cloud)?;
        let mapped: Vec<[f32; 3]> = points
            .iter()
            .map(|p| {
                let m =
                    map_from_lidar * Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                [m.x as f32, m.y as f32, m.z as f32]
            })
            .collect();
        let origin = map_from_lidar.translation.vector;
        let lidar = PointCloud::from_xyz(FfHeader::map(stamp_ns, &self.robot), &mapped)
            .and_then(|c| c.with_sensor_origin([origin.x, origin.y, origin.z]))
            .map_err(|e| InputError::Proto(e.to_string()))?;
        debug_assert_eq!(lidar.frame_id, MAP_FRAME);
        Ok(Outputs {
            poses: vec![pose],
            lidar: Some(lidar),
            ..Outputs::default()
        })
    }
}

/// The finite `[x, y, z]` of a `PointCloud2`, checked against what its fields claim.
pub fn cloud_points(cloud: &PointCloud2) -> Result<Vec<[f32; 3]>, InputError> {
    if cloud.is_bigendian {
        return Err(InputError::Cloud("big-endian clouds are not taken".into()));
    }
    let step = cloud.point_step as usize;
    let offset_of = |name: &str| -> Result<usize, InputError> {
        let field = cloud
            .fields
            .iter()
            .find(|f| f.name == name)
            .ok_or_else(|| InputError::Cloud(format!("no field {name:?}")))?;
        if field.datatype != PointField::FLOAT32 || field.count != 1 {
            return Err(InputError::Cloud(format!(
                "field {name:?} is datatype {} × {}: firefield takes FLOAT32 × 1",
                field.datatype, field.count
            )));
        }
        let offset = field.offset as usize;
        if offset + 4 > step {
            return Err(InputError::Cloud(format!(
                "field {name:?} at offset {offset} does not fit a point of {step} bytes"
            )));
        }
        Ok(offset)
    };
    let (ox, oy, oz) = (offset_of("x")?, offset_of("y")?, offset_of("z")?);
    let n = cloud.width as usize * cloud.height as usize;
    let row_step = cloud.row_step as usize;
    let width = cloud.width as usize;
    if row_step < width * step {
        return Err(InputError::Cloud(format!(
            "row_step {row_step} is less than {width} points of {step} bytes"
        )));
    }
    let needed = if n == 0 {
        0
    } else {
        row_step * (cloud.height as usize - 1) + width * step
    };
    if cloud.data.len() < needed {
        return Err(InputError::Cloud(format!(
            "{} bytes of data for {} x {} points (row_step {row_step}, point_step {step}): {needed} needed",
            cloud.data.len(),
            cloud.width,
            cloud.height
        )));
    }
    let read = |b: &[u8], o: usize| f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    let mut points = Vec::with_capacity(n);
    for row in 0..cloud.height as usize {
        let base = row * row_step;
        for i in 0..width {
            let p = &cloud.data[base + i * step..base + (i + 1) * step];
            let xyz = [read(p, ox), read(p, oy), read(p, oz)];
            if xyz.iter().all(|c| c.is_finite()) {
                points.push(xyz);
            }
        }
    }
    Ok(points)
}
