//! The perception pipeline of docs/method.md as the perception service runs it, built from
//! the wire messages and `firefield-core` only (independent of the simulator's own helpers).

use firefield_core::camera::{CameraModel, PlumbBob};
use firefield_core::dbscan::DbscanParams;
use firefield_core::detect::{DEFAULT_HOT_K, Detection, detect};
use firefield_core::registration::{self, depth_image_points, register};
use firefield_proto::msg::{DepthImage, ThermalImage, Transform};
use firefield_proto::{decode, encode};
use firefield_sim::{Scenario, Sim};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};

pub const START_NS: u64 = 1_700_000_000_000_000_000;

/// `now` at mission time `t_s`.
pub fn at(t_s: f64) -> u64 {
    START_NS + (t_s * 1e9).round() as u64
}

pub fn sim(name: &str) -> Sim {
    Sim::new(&Scenario::builtin(name).unwrap(), START_NS).unwrap()
}

/// A scenario with the robot placed at `(x, y, yaw)`.
pub fn sim_at(name: &str, x: f64, y: f64, yaw: f64) -> Sim {
    let mut s = Scenario::builtin(name).unwrap();
    s.start = [x, y];
    s.start_yaw_rad = yaw;
    Sim::new(&s, START_NS).unwrap()
}

pub fn iso(t: &Transform) -> Isometry3<f64> {
    let [x, y, z, w] = t.rotation_xyzw;
    let [tx, ty, tz] = t.translation_m;
    Isometry3::from_parts(
        Translation3::new(tx, ty, tz),
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
    )
}

/// What perception makes of one thermal + depth pair, after a trip over the wire.
pub struct Perceived {
    pub detection: Detection,
    /// Map-frame points with their temperatures (NaN where none).
    pub points: Vec<Point3<f64>>,
    pub temperature_k: Vec<f64>,
    pub stats: registration::RegistrationStats,
}

pub fn perceive(thermal: &ThermalImage, depth: &DepthImage) -> Perceived {
    let thermal: ThermalImage = decode(&encode(thermal).unwrap()).unwrap();
    let depth: DepthImage = decode(&encode(depth).unwrap()).unwrap();
    let k = thermal.intrinsics;
    let [k1, k2, p1, p2, k3] = k.distortion;
    let camera = CameraModel::new(
        thermal.width,
        thermal.height,
        [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
        PlumbBob { k1, k2, p1, p2, k3 },
    )
    .unwrap();
    let image = registration::ThermalImage::from_kelvin(
        thermal.width,
        thermal.height,
        thermal.kelvin().unwrap(),
    )
    .unwrap();
    let dk = depth.intrinsics;
    let depth_camera =
        CameraModel::pinhole(depth.width, depth.height, dk.fx, dk.fy, dk.cx, dk.cy).unwrap();
    let points = depth_image_points(
        &depth.depth_counts().unwrap(),
        &depth_camera,
        depth.depth_scale_m,
    )
    .unwrap();
    let registered = register(
        &points,
        &iso(&depth.thermal_from_depth),
        &camera,
        &image,
        DEFAULT_HOT_K,
    )
    .unwrap();
    let map_from_depth = iso(&depth.map_from_robot) * iso(&depth.robot_from_depth);
    let in_map: Vec<Point3<f64>> = registered.points().map(|p| map_from_depth * p).collect();
    let detection = detect(
        &in_map,
        &registered.temperature_k,
        DEFAULT_HOT_K,
        DbscanParams::default(),
    )
    .unwrap();
    Perceived {
        detection,
        points: in_map,
        temperature_k: registered.temperature_k,
        stats: registered.stats,
    }
}

pub fn perceive_sim(sim: &Sim, now_ns: u64) -> Perceived {
    perceive(&sim.thermal(now_ns), &sim.depth(now_ns))
}
