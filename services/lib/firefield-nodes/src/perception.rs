//! Perception (robot side): registers each thermal frame with the depth frame taken with it,
//! moves the annotated points into the map, finds the hot clusters and publishes them with the
//! camera's view (so the edge can clear fires it saw cold), plus a downsampled thermal cloud.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use firefield_core::dbscan::DbscanParams;
use firefield_core::detect::{self, DEFAULT_HOT_K};
use firefield_core::registration::{self, RegistrationWorkspace, ThermalImage as CoreThermal};
use firefield_proto::RobotId;
use firefield_proto::msg::{
    DepthImage, Header, HotCluster, HotClusters, PointCloud, ThermalImage, ThermalView,
};
use nalgebra::Point3;

use crate::NodeError;
use crate::convert::{CameraCache, isometry, transform};

/// Perception's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerceptionParams {
    pub hot_k: f64,
    pub dbscan: DbscanParams,
    /// A thermal and a depth frame pair when their stamps differ by at most this.
    pub max_pair_skew_ns: u64,
    /// Voxel of the published thermal cloud, m (the hottest point of each voxel is kept).
    pub cloud_voxel_m: f64,
    /// Most points in the published thermal cloud.
    pub max_cloud_points: usize,
    /// Range up to which the thermal camera is trusted to see a fire, m.
    pub max_range_m: f64,
}

impl Default for PerceptionParams {
    fn default() -> Self {
        Self {
            hot_k: DEFAULT_HOT_K,
            dbscan: DbscanParams::default(),
            max_pair_skew_ns: 100_000_000,
            cloud_voxel_m: 0.1,
            max_cloud_points: 20_000,
            max_range_m: 8.0,
        }
    }
}

/// What perception publishes for one registered frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PerceptionOutput {
    pub hot_clusters: HotClusters,
    pub thermal_cloud: PointCloud,
}

/// One registered frame's hot clusters, and what its thermal cloud is made of: the clusters are
/// what the edge waits for, so the perception service sends them before it builds the cloud
/// ([`Perception::thermal_cloud`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Detected {
    pub hot_clusters: HotClusters,
    /// The registered points, map frame, and their temperatures (NaN: no reading).
    points: Vec<Point3<f64>>,
    temperature_k: Vec<f64>,
}

/// The perception node.
#[derive(Debug)]
pub struct Perception {
    robot: RobotId,
    params: PerceptionParams,
    thermal: Option<ThermalImage>,
    depth: Option<DepthImage>,
    /// Detection's vectors, kept from frame to frame.
    workspace: detect::DetectWorkspace,
    /// Registration's, and the vector of temperatures given back by [`Self::recycle`].
    registration: RegistrationWorkspace,
    /// The depth frame's points, depth optical frame.
    depth_points: Vec<Point3<f64>>,
    /// A map-frame vector given back by [`Self::recycle`]: the next frame's.
    in_map: Vec<Point3<f64>>,
    /// The thermal and the depth camera's models, kept while their intrinsics stay the same.
    thermal_camera: CameraCache,
    depth_camera: CameraCache,
}

impl Perception {
    #[must_use]
    pub fn new(robot: RobotId, params: PerceptionParams) -> Self {
        Self {
            robot,
            params,
            thermal: None,
            depth: None,
            workspace: detect::DetectWorkspace::default(),
            registration: RegistrationWorkspace::new(),
            depth_points: Vec::new(),
            in_map: Vec::new(),
            thermal_camera: CameraCache::default(),
            depth_camera: CameraCache::default(),
        }
    }

    /// A thermal frame: processed with the waiting depth frame if their stamps pair.
    pub fn on_thermal(&mut self, thermal: ThermalImage) -> Result<Option<Detected>, NodeError> {
        self.thermal = Some(thermal);
        self.try_pair()
    }

    /// A depth frame: processed with the waiting thermal frame if their stamps pair.
    pub fn on_depth(&mut self, depth: DepthImage) -> Result<Option<Detected>, NodeError> {
        self.depth = Some(depth);
        self.try_pair()
    }

    fn try_pair(&mut self) -> Result<Option<Detected>, NodeError> {
        let (Some(t), Some(d)) = (&self.thermal, &self.depth) else {
            return Ok(None);
        };
        if t.stamp_ns.abs_diff(d.stamp_ns) > self.params.max_pair_skew_ns {
            // Keep the newer one waiting for its partner.
            if t.stamp_ns < d.stamp_ns {
                self.thermal = None;
            } else {
                self.depth = None;
            }
            return Ok(None);
        }
        let (Some(t), Some(d)) = (self.thermal.take(), self.depth.take()) else {
            return Ok(None);
        };
        self.detect(&t, &d).map(Some)
    }

    /// Registration, map transform, detection and the thermal cloud of one pair of frames.
    pub fn process(
        &mut self,
        thermal: &ThermalImage,
        depth: &DepthImage,
    ) -> Result<PerceptionOutput, NodeError> {
        let detected = self.detect(thermal, depth)?;
        let thermal_cloud = self.thermal_cloud(&detected);
        let Detected {
            hot_clusters,
            points,
            temperature_k,
        } = detected;
        self.keep(points, temperature_k);
        Ok(PerceptionOutput {
            hot_clusters,
            thermal_cloud: thermal_cloud?,
        })
    }

    /// Gives back a detected frame's vectors (its points and temperatures, 32 bytes a depth
    /// pixel), once its clusters and cloud are sent, for the next frame to fill: a node that
    /// recycles every frame allocates them once, and their pages stay mapped.
    pub fn recycle(&mut self, detected: Detected) {
        self.keep(detected.points, detected.temperature_k);
    }

    /// Keeps a frame's map-frame points and temperatures for the next frame.
    fn keep(&mut self, points: Vec<Point3<f64>>, temperature_k: Vec<f64>) {
        self.registration.recycle(temperature_k);
        if points.capacity() > self.in_map.capacity() {
            self.in_map = points;
        }
    }

    /// Registration, map transform and detection of one pair of frames: the hot clusters.
    pub fn detect(
        &mut self,
        thermal: &ThermalImage,
        depth: &DepthImage,
    ) -> Result<Detected, NodeError> {
        let thermal_camera =
            self.thermal_camera
                .get(&thermal.intrinsics, thermal.width, thermal.height)?;
        let image = CoreThermal::from_kelvin(thermal.width, thermal.height, thermal.kelvin()?)?;
        let depth_camera = self
            .depth_camera
            .get(&depth.intrinsics, depth.width, depth.height)?;
        // The depth points' vector is kept from frame to frame, and put back whatever happens.
        let mut points = std::mem::take(&mut self.depth_points);
        let registered = registration::depth_image_points_into(
            &depth.depth_counts()?,
            depth_camera,
            depth.depth_scale_m,
            &mut points,
        )
        .and_then(|()| {
            self.registration.register(
                &points,
                &isometry(&depth.thermal_from_depth),
                thermal_camera,
                &image,
                self.params.hot_k,
            )
        });
        let (in_map, temperature_k) = match registered {
            Ok(registered) => {
                let map_from_depth =
                    isometry(&depth.map_from_robot) * isometry(&depth.robot_from_depth);
                let mut in_map = std::mem::take(&mut self.in_map);
                in_map.clear();
                in_map.extend(registered.points().map(|p| map_from_depth * p));
                (in_map, registered.temperature_k)
            }
            Err(e) => {
                self.depth_points = points;
                return Err(e.into());
            }
        };
        self.depth_points = points;
        let detection = match detect::detect_with(
            &mut self.workspace,
            &in_map,
            &temperature_k,
            self.params.hot_k,
            self.params.dbscan,
        ) {
            Ok(detection) => detection,
            Err(e) => {
                self.keep(in_map, temperature_k);
                return Err(e.into());
            }
        };
        let map_from_thermal =
            isometry(&thermal.map_from_robot) * isometry(&thermal.robot_from_thermal);
        let stamp = thermal.stamp_ns.max(depth.stamp_ns);
        let clusters = detection
            .clusters
            .iter()
            .map(|c| HotCluster {
                id: c.id,
                n_points: c.n_points as u32,
                centroid: c.centroid,
                min: c.min,
                max: c.max,
                max_temperature_k: c.max_temperature_k,
            })
            .collect();
        let hot_clusters = HotClusters {
            stamp_ns: stamp,
            frame_id: firefield_proto::msg::MAP_FRAME.to_owned(),
            robot_id: self.robot.as_str().to_owned(),
            clusters,
            fire: detection.fire,
            n_hot: detection.n_hot as u32,
            view: Some(ThermalView {
                map_from_thermal: transform(&map_from_thermal),
                width: thermal.width,
                height: thermal.height,
                intrinsics: thermal.intrinsics,
                max_range_m: self.params.max_range_m,
            }),
        };
        Ok(Detected {
            hot_clusters,
            points: in_map,
            temperature_k,
        })
    }

    /// The thermal cloud of a detected frame: the hottest point of every voxel, at the frame's
    /// stamp.
    pub fn thermal_cloud(&self, detected: &Detected) -> Result<PointCloud, NodeError> {
        let cloud = self.downsample(&detected.points, &detected.temperature_k);
        let header = Header::map(detected.hot_clusters.stamp_ns, &self.robot);
        Ok(PointCloud::from_xyzt(header, &cloud)?)
    }

    /// The hottest point of every voxel, points without a reading left out, capped in number.
    fn downsample(&self, points: &[Point3<f64>], temperature_k: &[f64]) -> Vec<[f32; 4]> {
        let voxel = self.params.cloud_voxel_m.max(1e-3);
        let mut best: HashMap<[i64; 3], [f32; 4], BuildHasherDefault<VoxelHasher>> =
            HashMap::with_capacity_and_hasher(points.len() / 4, BuildHasherDefault::default());
        for (p, &t) in points.iter().zip(temperature_k) {
            if !t.is_finite() {
                continue;
            }
            let key = [
                (p.x / voxel).floor() as i64,
                (p.y / voxel).floor() as i64,
                (p.z / voxel).floor() as i64,
            ];
            let candidate = [p.x as f32, p.y as f32, p.z as f32, t as f32];
            best.entry(key)
                .and_modify(|b| {
                    if candidate[3] > b[3] {
                        *b = candidate;
                    }
                })
                .or_insert(candidate);
        }
        let mut out: Vec<[f32; 4]> = best.into_values().collect();
        // Deterministic order (replays compare bytes), hottest first when capping.
        out.sort_by(|a, b| {
            b[3].total_cmp(&a[3])
                .then(a[0].total_cmp(&b[0]))
                .then(a[1].total_cmp(&b[1]))
                .then(a[2].total_cmp(&b[2]))
        });
        out.truncate(self.params.max_cloud_points);
        out
    }
}

/// The hasher of the cloud's voxel keys: a multiply and a rotation per integer. The keys come
/// from the robot's own sensors, not from anyone who could pick colliding ones, and the default
/// SipHash took most of the cloud's time (about 1 ms of a 1.8 ms frame of 25 000 points).
#[derive(Debug, Default)]
struct VoxelHasher(u64);

impl VoxelHasher {
    const K: u64 = 0x9e37_79b9_7f4a_7c15;

    fn mix(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(23) ^ v).wrapping_mul(Self::K);
    }
}

impl Hasher for VoxelHasher {
    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut word = [0u8; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            self.mix(u64::from_le_bytes(word));
        }
    }

    fn write_i64(&mut self, v: i64) {
        self.mix(v as u64);
    }

    fn write_usize(&mut self, v: usize) {
        self.mix(v as u64);
    }

    fn finish(&self) -> u64 {
        // The high bits are the best mixed; hashbrown takes its control bits from the top.
        self.0 ^ (self.0 >> 29)
    }
}
