//! Sensor messages, as a Spot driver (or the simulator) publishes them: thermal and depth
//! images with their calibration and poses, and point clouds.
//!
//! The choices follow what perception needs (docs/method.md, "Thermal–depth registration"): each
//! image carries its intrinsics, its mount `robot_from_<camera>` and the robot pose
//! `map_from_robot` at acquisition (Spot's `transforms_snapshot` provides both), so a frame is
//! self-contained and replays without a pose stream.

use std::fmt;

use serde::{Deserialize, Serialize};

use super::{Header, Intrinsics, Transform, impl_stamped};
use crate::ProtoError;
use crate::bulk;
use crate::lenient;
use crate::validate::{self, Limits, Validate, positive};

/// How a [`ThermalImage`]'s `data` holds its pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ThermalEncoding {
    /// `"kelvin_f32"`: one little-endian f32 per pixel, kelvin.
    KelvinF32,
    /// `"counts_u16"`: one little-endian u16 per pixel; kelvin = counts × `scale_k_per_count`
    /// (0.1 on Spot CAM+IR: decikelvin).
    CountsU16,
}

impl ThermalEncoding {
    /// The wire name.
    #[must_use]
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::KelvinF32 => "kelvin_f32",
            Self::CountsU16 => "counts_u16",
        }
    }

    /// Bytes per pixel.
    #[must_use]
    pub const fn pixel_bytes(self) -> u64 {
        match self {
            Self::KelvinF32 => 4,
            Self::CountsU16 => 2,
        }
    }
}

impl fmt::Display for ThermalEncoding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Default [`ThermalImage::scale_k_per_count`]: decikelvin, as on Spot CAM+IR.
pub const DEFAULT_SCALE_K_PER_COUNT: f64 = 0.1;

fn default_scale_k_per_count() -> f64 {
    DEFAULT_SCALE_K_PER_COUNT
}

/// `sensors/thermal`: one radiometric thermal frame. `frame_id` names the thermal optical
/// frame (z forward, x right, y down).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThermalImage {
    /// See [`Header::stamp_ns`] (exposure time).
    pub stamp_ns: u64,
    /// See [`Header::frame_id`] (e.g. `thermal_optical`).
    pub frame_id: String,
    /// See [`Header::robot_id`].
    pub robot_id: String,
    /// Columns, pixels.
    pub width: u32,
    /// Rows, pixels.
    pub height: u32,
    /// Pixel format of `data`.
    pub encoding: ThermalEncoding,
    /// Kelvin per count for `counts_u16` (default 0.1); ignored for `kelvin_f32`.
    #[serde(
        default = "default_scale_k_per_count",
        deserialize_with = "lenient::f64"
    )]
    pub scale_k_per_count: f64,
    /// Pixels, row-major from the top-left; a CBOR byte string. Saturated pixels keep their
    /// (saturated) value: they are hot.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
    /// Thermal camera intrinsics and plumb_bob distortion.
    pub intrinsics: Intrinsics,
    /// Mount: the thermal optical frame in the robot body frame.
    pub robot_from_thermal: Transform,
    /// Robot body pose in the map at `stamp_ns`.
    pub map_from_robot: Transform,
}

impl ThermalImage {
    /// Checks dims (at most `max_cells` pixels) and data length.
    pub fn check_layout(&self, max_cells: u64) -> Result<(), ProtoError> {
        let pixels = validate::dims("thermal image", self.width, self.height, max_cells)?;
        validate::data_len(
            "thermal image",
            self.data.len(),
            pixels,
            self.encoding.pixel_bytes(),
            || format!("{} × {} {}", self.width, self.height, self.encoding),
        )
    }

    /// Pixel temperatures in kelvin, row-major (decoding counts with `scale_k_per_count`).
    pub fn kelvin(&self) -> Result<Vec<f32>, ProtoError> {
        self.kelvin_with(&Limits::DEFAULT)
    }

    /// [`ThermalImage::kelvin`] with explicit limits.
    pub fn kelvin_with(&self, limits: &Limits) -> Result<Vec<f32>, ProtoError> {
        self.check_layout(limits.max_cells)?;
        match self.encoding {
            ThermalEncoding::KelvinF32 => {
                validate::f32_le_finite("data", &self.data)?;
                Ok(bulk::f32_le(&self.data).collect())
            }
            ThermalEncoding::CountsU16 => {
                scale_k_per_count(self.scale_k_per_count)?;
                let scale = self.scale_k_per_count;
                Ok(bulk::u16_from_le_bytes(&self.data)?
                    .into_iter()
                    .map(|c| (f64::from(c) * scale) as f32)
                    .collect())
            }
        }
    }
}

impl Validate for ThermalImage {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        validate::header(&self.frame_id, &self.robot_id, limits)?;
        self.check_layout(limits.max_cells)?;
        scale_k_per_count(self.scale_k_per_count)?;
        if self.encoding == ThermalEncoding::KelvinF32 {
            validate::f32_le_finite("data", &self.data)?;
        }
        self.intrinsics
            .validate_with(limits)
            .map_err(|e| e.at("intrinsics"))?;
        self.robot_from_thermal
            .validate_with(limits)
            .map_err(|e| e.at("robot_from_thermal"))?;
        self.map_from_robot
            .validate_with(limits)
            .map_err(|e| e.at("map_from_robot"))
    }
}

/// The largest `scale_k_per_count` taken: 65 535 counts are then 65 535 K, finite as an f32
/// (radiometric cameras use about 0.01–0.1 K per count). A scale near `f32::MAX` made counts
/// infinite kelvin (found by the fuzzer: `fuzz/regressions/proto_thermal_image/`).
pub const MAX_SCALE_K_PER_COUNT: f64 = 1.0;

fn scale_k_per_count(value: f64) -> Result<(), ProtoError> {
    positive("scale_k_per_count", value)?;
    if value <= MAX_SCALE_K_PER_COUNT {
        Ok(())
    } else {
        Err(validate::out_of_range(
            "scale_k_per_count",
            value,
            "a value ≤ 1 K per count",
        ))
    }
}

/// `sensors/depth`: one rectified depth frame (distortion ignored). `frame_id` names the
/// depth optical frame. Pixel `(u, v)` holding `d` is the point
/// `z = d · depth_scale_m, x = (u − cx)·z/fx, y = (v − cy)·z/fy`; `d = 0` is no depth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DepthImage {
    /// See [`Header::stamp_ns`].
    pub stamp_ns: u64,
    /// See [`Header::frame_id`] (e.g. `depth_optical`).
    pub frame_id: String,
    /// See [`Header::robot_id`].
    pub robot_id: String,
    /// Columns, pixels.
    pub width: u32,
    /// Rows, pixels.
    pub height: u32,
    /// Metres per count (0.001: millimetres).
    #[serde(deserialize_with = "lenient::f64")]
    pub depth_scale_m: f64,
    /// Depth counts, one little-endian u16 per pixel, row-major; a CBOR byte string.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
    /// Depth camera intrinsics (rectified: distortion is ignored).
    pub intrinsics: Intrinsics,
    /// Extrinsic calibration: `p_thermal = thermal_from_depth · p_depth`.
    pub thermal_from_depth: Transform,
    /// Mount: the depth optical frame in the robot body frame.
    pub robot_from_depth: Transform,
    /// Robot body pose in the map at `stamp_ns`.
    pub map_from_robot: Transform,
}

impl DepthImage {
    /// Checks dims (at most `max_cells` pixels) and data length.
    pub fn check_layout(&self, max_cells: u64) -> Result<(), ProtoError> {
        let pixels = validate::dims("depth image", self.width, self.height, max_cells)?;
        validate::data_len("depth image", self.data.len(), pixels, 2, || {
            format!("{} × {} u16_le", self.width, self.height)
        })
    }

    /// Raw depth counts, row-major (0 = no depth; metres = count × `depth_scale_m`).
    pub fn depth_counts(&self) -> Result<Vec<u16>, ProtoError> {
        self.depth_counts_with(&Limits::DEFAULT)
    }

    /// [`DepthImage::depth_counts`] with explicit limits.
    pub fn depth_counts_with(&self, limits: &Limits) -> Result<Vec<u16>, ProtoError> {
        self.check_layout(limits.max_cells)?;
        bulk::u16_from_le_bytes(&self.data)
    }
}

impl Validate for DepthImage {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        validate::header(&self.frame_id, &self.robot_id, limits)?;
        self.check_layout(limits.max_cells)?;
        positive("depth_scale_m", self.depth_scale_m)?;
        self.intrinsics
            .validate_with(limits)
            .map_err(|e| e.at("intrinsics"))?;
        self.thermal_from_depth
            .validate_with(limits)
            .map_err(|e| e.at("thermal_from_depth"))?;
        self.robot_from_depth
            .validate_with(limits)
            .map_err(|e| e.at("robot_from_depth"))?;
        self.map_from_robot
            .validate_with(limits)
            .map_err(|e| e.at("map_from_robot"))
    }
}

/// `sensors/lidar` (no temperature) and `perception/thermal_cloud` (with temperature): points
/// in the frame `frame_id` (`map` for both topics).
///
/// Fixed layout: each point is `x_m, y_m, z_m` (and `temperature_k` when `has_temperature`)
/// as little-endian f32, interleaved, so a point is 12 or 16 bytes. All values are finite:
/// points without a temperature are left out of a thermal cloud.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointCloud {
    /// See [`Header::stamp_ns`].
    pub stamp_ns: u64,
    /// See [`Header::frame_id`] (`map`).
    pub frame_id: String,
    /// See [`Header::robot_id`].
    pub robot_id: String,
    /// Number of points.
    pub n_points: u32,
    /// Whether each point carries `temperature_k` after `x_m, y_m, z_m`.
    pub has_temperature: bool,
    /// The points; a CBOR byte string of `n_points × point_step` bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
    /// Where the sensor was when it took the points, `[x_m, y_m, z_m]` in `frame_id`
    /// (finite), or absent when it is not known. A LiDAR scan with its origin lets the field
    /// service clear the free space each beam passes through before its return; without it the
    /// scan only adds returns. Left out of the encoding when absent, so a cloud without it
    /// encodes as it always has.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_origin_m: Option<[f64; 3]>,
}

impl PointCloud {
    /// Bytes per point without temperature.
    pub const POINT_STEP_XYZ: u32 = 12;
    /// Bytes per point with temperature.
    pub const POINT_STEP_XYZT: u32 = 16;

    /// A cloud of `[x_m, y_m, z_m]` points (all finite).
    pub fn from_xyz(header: Header, points: &[[f32; 3]]) -> Result<Self, ProtoError> {
        Self::from_points(header, points, false)
    }

    /// A cloud of `[x_m, y_m, z_m, temperature_k]` points (all finite).
    pub fn from_xyzt(header: Header, points: &[[f32; 4]]) -> Result<Self, ProtoError> {
        Self::from_points(header, points, true)
    }

    fn from_points<const N: usize>(
        header: Header,
        points: &[[f32; N]],
        has_temperature: bool,
    ) -> Result<Self, ProtoError> {
        let n_points = u32::try_from(points.len()).map_err(|_| ProtoError::OverLimit {
            field: "points".to_owned(),
            len: points.len() as u64,
            max: u64::from(u32::MAX),
            unit: "points",
        })?;
        let flat = points.as_flattened();
        if let Some((i, &v)) = flat.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ProtoError::NotFinite {
                field: format!("points[{}][{}]", i / N, i % N),
                value: f64::from(v),
            });
        }
        let data = bulk::f32_to_le_bytes(flat);
        Ok(Self {
            stamp_ns: header.stamp_ns,
            frame_id: header.frame_id,
            robot_id: header.robot_id,
            n_points,
            has_temperature,
            data,
            sensor_origin_m: None,
        })
    }

    /// The cloud with the sensor's origin (see [`PointCloud::sensor_origin_m`]); an error if
    /// it is not finite.
    pub fn with_sensor_origin(mut self, origin_m: [f64; 3]) -> Result<Self, ProtoError> {
        validate_origin(&origin_m)?;
        self.sensor_origin_m = Some(origin_m);
        Ok(self)
    }

    /// Bytes per point: 12, or 16 with temperature.
    #[must_use]
    pub const fn point_step(&self) -> u32 {
        if self.has_temperature {
            Self::POINT_STEP_XYZT
        } else {
            Self::POINT_STEP_XYZ
        }
    }

    /// Checks the point count (at most `max_points`) and the data length.
    pub fn check_layout(&self, max_points: u64) -> Result<(), ProtoError> {
        let n = u64::from(self.n_points);
        if n > max_points {
            return Err(ProtoError::OverLimit {
                field: "n_points".to_owned(),
                len: n,
                max: max_points,
                unit: "points",
            });
        }
        validate::data_len(
            "point cloud",
            self.data.len(),
            n,
            u64::from(self.point_step()),
            || {
                let fields = if self.has_temperature {
                    "x y z temperature_k"
                } else {
                    "x y z"
                };
                format!(
                    "{} points × {} bytes ({fields} f32_le)",
                    self.n_points,
                    self.point_step()
                )
            },
        )
    }

    /// The points' `[x_m, y_m, z_m]` (temperatures, if any, are skipped).
    pub fn xyz(&self) -> Result<Vec<[f32; 3]>, ProtoError> {
        self.xyz_with(&Limits::DEFAULT)
    }

    /// [`PointCloud::xyz`] with explicit limits.
    pub fn xyz_with(&self, limits: &Limits) -> Result<Vec<[f32; 3]>, ProtoError> {
        let values = self.values(limits)?;
        let step = self.point_step() as usize / 4;
        // chunks_exact(step) with step ≥ 3 yields slices of at least 3 values.
        Ok(values
            .chunks_exact(step)
            .map(|p| [p[0], p[1], p[2]])
            .collect())
    }

    /// The points' `[x_m, y_m, z_m, temperature_k]`; an error if the cloud has no temperature.
    pub fn xyzt(&self) -> Result<Vec<[f32; 4]>, ProtoError> {
        self.xyzt_with(&Limits::DEFAULT)
    }

    /// [`PointCloud::xyzt`] with explicit limits.
    pub fn xyzt_with(&self, limits: &Limits) -> Result<Vec<[f32; 4]>, ProtoError> {
        if !self.has_temperature {
            return Err(ProtoError::WrongEncoding {
                what: "point cloud",
                actual: "x y z".to_owned(),
                expected: "x y z temperature_k",
            });
        }
        let values = self.values(limits)?;
        // chunks_exact(4) yields slices of exactly 4 values.
        Ok(values
            .chunks_exact(4)
            .map(|p| [p[0], p[1], p[2], p[3]])
            .collect())
    }

    fn values(&self, limits: &Limits) -> Result<Vec<f32>, ProtoError> {
        self.check_layout(limits.max_points)?;
        validate::f32_le_finite("data", &self.data)?;
        Ok(bulk::f32_le(&self.data).collect())
    }
}

impl Validate for PointCloud {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        validate::header(&self.frame_id, &self.robot_id, limits)?;
        self.check_layout(limits.max_points)?;
        validate::f32_le_finite("data", &self.data)?;
        match &self.sensor_origin_m {
            Some(origin) => validate_origin(origin),
            None => Ok(()),
        }
    }
}

fn validate_origin(origin_m: &[f64; 3]) -> Result<(), ProtoError> {
    match origin_m.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        Some((i, &value)) => Err(ProtoError::NotFinite {
            field: format!("sensor_origin_m[{i}]"),
            value,
        }),
        None => Ok(()),
    }
}

impl_stamped!(ThermalImage, DepthImage, PointCloud);
