//! The simulated Spot's sensors: their geometry (the constants below) and their rendering by
//! ray casting the scene.
//!
//! Frames: the robot frame has x forward, y left, z up, its origin on the ground under the
//! body centre (the body itself is about 0.5 m up), so `map_from_robot` has `z = 0`; camera
//! frames are optical (z forward, x right, y down).

use firefield_proto::bulk;
use firefield_proto::msg::Intrinsics;
use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector3};

use crate::frames;
use crate::noise::FrameNoise;
use crate::scene::{DeviceShape, Scene, Surface, Trace};

const DEG: f64 = std::f64::consts::PI / 180.0;

// ---- thermal camera ------------------------------------------------------------------------

/// `frame_id` of thermal images.
pub const THERMAL_FRAME: &str = "thermal_optical";
/// Thermal image columns (a low-cost radiometric core).
pub const THERMAL_WIDTH: u32 = 160;
/// Thermal image rows.
pub const THERMAL_HEIGHT: u32 = 120;
/// Thermal focal length, pixels: about 50° horizontal and 38.5° vertical field of view.
pub const THERMAL_F_PX: f64 = 172.0;
/// Thermal plumb_bob distortion `[k1, k2, p1, p2, k3]` (mild barrel).
pub const THERMAL_DISTORTION: [f64; 5] = [-0.12, 0.03, 0.0005, -0.0003, 0.0];
/// Thermal camera position in the robot frame, m (front top of the body).
pub const THERMAL_POSITION_M: [f64; 3] = [0.35, 0.0, 0.6];
/// Thermal camera pitch below the horizontal, rad (12°).
pub const THERMAL_PITCH_DOWN_RAD: f64 = 12.0 * DEG;
/// The camera saturates at 192.5 °C, like the paper's: anything hotter reads this.
pub const THERMAL_SATURATION_K: f64 = 465.65;
/// Kelvin per count of the published `counts_u16` images (decikelvin, as on Spot CAM+IR).
pub const THERMAL_SCALE_K_PER_COUNT: f64 = 0.1;
/// Ambient surfaces (the ground away from fires), K.
pub const AMBIENT_K: f64 = 293.15;
/// Walls, K.
pub const WALL_K: f64 = 292.15;
/// The clear sky, K (outdoors it reads cold).
pub const SKY_K: f64 = 240.0;
/// The burner tray while lit, K: hot, but below the 100 °C detection threshold.
pub const TRAY_LIT_K: f64 = 358.15;
/// Ground warming at a lit tray's edge, K; it fades over about half a metre (always < 100 °C).
pub const GROUND_WARMING_K: f64 = 35.0;
/// Radiating temperature of the flame gas, K.
pub const FLAME_K: f64 = 1200.0;
/// Flames absorb and emit over this length: emissivity `1 − exp(−chord / L)`.
pub const FLAME_ABSORPTION_LENGTH_M: f64 = 0.15;
/// Thermal noise (NETD), K, standard deviation.
pub const THERMAL_NOISE_K: f64 = 0.08;
/// Rays travelling farther than this see the sky, m.
const THERMAL_MAX_RANGE_M: f64 = 200.0;

// ---- depth camera --------------------------------------------------------------------------

/// `frame_id` of depth images.
pub const DEPTH_FRAME: &str = "depth_optical";
/// Depth image columns (Spot's front stereo at half resolution).
pub const DEPTH_WIDTH: u32 = 212;
/// Depth image rows.
pub const DEPTH_HEIGHT: u32 = 120;
/// Depth focal length, pixels: 60° horizontal, 36° vertical field of view (rectified).
pub const DEPTH_F_PX: f64 = 183.597;
/// Depth camera position in the robot frame, m: 2 cm behind, 1 cm left of and 2 cm below the
/// thermal camera.
pub const DEPTH_POSITION_M: [f64; 3] = [0.33, 0.01, 0.58];
/// Depth camera pitch below the horizontal, rad (12°, as the thermal camera).
pub const DEPTH_PITCH_DOWN_RAD: f64 = 12.0 * DEG;
/// Mounting error of the depth camera about the robot's z axis, rad (1°): the extrinsic
/// `thermal_from_depth` is not a pure translation.
pub const DEPTH_YAW_ERROR_RAD: f64 = 1.0 * DEG;
/// Mounting error of the depth camera about its optical axis, rad (0.5°).
pub const DEPTH_ROLL_ERROR_RAD: f64 = 0.5 * DEG;
/// Metres per depth count (millimetres).
pub const DEPTH_SCALE_M: f64 = 0.001;
/// Nearest depth the stereo measures, m.
pub const DEPTH_MIN_M: f64 = 0.3;
/// Farthest depth, m; beyond it (and on the sky) pixels are 0 = no depth.
pub const DEPTH_MAX_M: f64 = 10.0;
/// Depth noise: standard deviation `a + b·z²`, m (stereo error grows with the square of depth:
/// 1 cm at 2 m, 5 cm at 5 m, 20 cm at 10 m).
pub const DEPTH_NOISE_M: (f64, f64) = (0.001, 0.002);
/// Fraction of pixels with no depth (stereo dropouts).
pub const DEPTH_DROPOUT_FRACTION: f64 = 0.02;
/// Fraction of pixels with a grossly wrong depth (mismatched stereo features): uniform over the
/// measuring range, at least [`DEPTH_OUTLIER_MIN_ERROR_M`] from the true depth. Only pixels with
/// something to match (a surface or flames within range) can be wrong; the sky and the far
/// ground give no depth.
pub const DEPTH_OUTLIER_FRACTION: f64 = 0.015;
/// Smallest error of an outlier, m (smaller errors are the ordinary noise).
pub const DEPTH_OUTLIER_MIN_ERROR_M: f64 = 1.5;
/// Half size of the stereo matching window, pixels (5 × 5). Flames are strongly textured: a
/// pixel whose window holds flame takes the flame's depth ("foreground fattening"), unless
/// something nearer than the flame fills the pixel itself.
pub const DEPTH_MATCH_HALF_WINDOW_PX: i64 = 2;

// ---- LiDAR -----------------------------------------------------------------------------------

/// LiDAR position in the robot frame, m (on top of the body).
pub const LIDAR_POSITION_M: [f64; 3] = [-0.1, 0.0, 0.6];
/// Number of laser channels (a 16-channel puck, as on Spot's EAP).
pub const LIDAR_CHANNELS: u32 = 16;
/// Elevation of the lowest channel, rad (−15°); channels are 2° apart up to +15°.
pub const LIDAR_LOWEST_ELEVATION_RAD: f64 = -15.0 * DEG;
/// Elevation step between channels, rad.
pub const LIDAR_CHANNEL_STEP_RAD: f64 = 2.0 * DEG;
/// Azimuth samples per revolution (0.2°): 16 × 1800 = 28 800 rays per scan.
pub const LIDAR_AZIMUTH_STEPS: u32 = 1800;
/// Farthest return, m.
pub const LIDAR_MAX_RANGE_M: f64 = 15.0;
/// Nearest return, m (closer hits are the robot itself and are dropped).
pub const LIDAR_MIN_RANGE_M: f64 = 0.3;
/// Range noise, m, standard deviation.
pub const LIDAR_NOISE_M: f64 = 0.01;

/// Thermal intrinsics as published.
#[must_use]
pub fn thermal_intrinsics() -> Intrinsics {
    Intrinsics {
        fx: THERMAL_F_PX,
        fy: THERMAL_F_PX,
        cx: (f64::from(THERMAL_WIDTH) - 1.0) / 2.0,
        cy: (f64::from(THERMAL_HEIGHT) - 1.0) / 2.0,
        distortion: THERMAL_DISTORTION,
    }
}

/// Depth intrinsics as published (rectified: no distortion).
#[must_use]
pub fn depth_intrinsics() -> Intrinsics {
    Intrinsics::pinhole(
        DEPTH_F_PX,
        DEPTH_F_PX,
        (f64::from(DEPTH_WIDTH) - 1.0) / 2.0,
        (f64::from(DEPTH_HEIGHT) - 1.0) / 2.0,
    )
}

fn translation([x, y, z]: [f64; 3]) -> Translation3<f64> {
    Translation3::new(x, y, z)
}

/// Mount of the thermal camera: its optical frame in the robot frame.
#[must_use]
pub fn robot_from_thermal() -> Isometry3<f64> {
    Isometry3::from_parts(
        translation(THERMAL_POSITION_M),
        frames::robot_from_optical(THERMAL_PITCH_DOWN_RAD, 0.0, 0.0),
    )
}

/// Mount of the depth camera: its optical frame in the robot frame.
#[must_use]
pub fn robot_from_depth() -> Isometry3<f64> {
    Isometry3::from_parts(
        translation(DEPTH_POSITION_M),
        frames::robot_from_optical(
            DEPTH_PITCH_DOWN_RAD,
            DEPTH_YAW_ERROR_RAD,
            DEPTH_ROLL_ERROR_RAD,
        ),
    )
}

/// The extrinsic calibration `thermal_from_depth = robot_from_thermal⁻¹ · robot_from_depth`.
#[must_use]
pub fn thermal_from_depth() -> Isometry3<f64> {
    robot_from_thermal().inverse() * robot_from_depth()
}

/// Mount of the LiDAR (axes as the robot's).
#[must_use]
pub fn robot_from_lidar() -> Isometry3<f64> {
    Isometry3::from_parts(translation(LIDAR_POSITION_M), UnitQuaternion::identity())
}

/// Normalised undistorted coordinates `(x, y)` whose plumb_bob distortion is `(xd, yd)`
/// (OpenCV's fixed-point iteration; converges for the mild distortion of the thermal lens).
fn undistort(xd: f64, yd: f64, [k1, k2, p1, p2, k3]: [f64; 5]) -> Point2<f64> {
    let (mut x, mut y) = (xd, yd);
    for _ in 0..30 {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        x = (xd - dx) / radial;
        y = (yd - dy) / radial;
    }
    Point2::new(x, y)
}

/// Pixel rays of a camera, row-major, in its optical frame with `z = 1` (so a ray's parameter
/// is the depth `z`).
fn pixel_rays(intrinsics: &Intrinsics, width: u32, height: u32) -> Vec<Vector3<f64>> {
    let mut rays = Vec::with_capacity(width as usize * height as usize);
    for row in 0..height {
        for col in 0..width {
            let xd = (f64::from(col) - intrinsics.cx) / intrinsics.fx;
            let yd = (f64::from(row) - intrinsics.cy) / intrinsics.fy;
            let p = undistort(xd, yd, intrinsics.distortion);
            rays.push(Vector3::new(p.x, p.y, 1.0));
        }
    }
    rays
}

/// The fixed geometry of every sensor, with its rays precomputed.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Rig {
    thermal_rays: Vec<Vector3<f64>>,
    depth_rays: Vec<Vector3<f64>>,
    /// Unit directions in the robot frame, channel-major.
    lidar_rays: Vec<Vector3<f64>>,
    robot_from_thermal: Isometry3<f64>,
    robot_from_depth: Isometry3<f64>,
    robot_from_lidar: Isometry3<f64>,
}

impl Rig {
    pub fn new() -> Self {
        let mut lidar_rays =
            Vec::with_capacity(LIDAR_CHANNELS as usize * LIDAR_AZIMUTH_STEPS as usize);
        for ch in 0..LIDAR_CHANNELS {
            let (se, ce) =
                (LIDAR_LOWEST_ELEVATION_RAD + f64::from(ch) * LIDAR_CHANNEL_STEP_RAD).sin_cos();
            for az in 0..LIDAR_AZIMUTH_STEPS {
                let (sa, ca) = (std::f64::consts::TAU * f64::from(az)
                    / f64::from(LIDAR_AZIMUTH_STEPS))
                .sin_cos();
                lidar_rays.push(Vector3::new(ce * ca, ce * sa, se));
            }
        }
        Self {
            thermal_rays: pixel_rays(&thermal_intrinsics(), THERMAL_WIDTH, THERMAL_HEIGHT),
            depth_rays: pixel_rays(&depth_intrinsics(), DEPTH_WIDTH, DEPTH_HEIGHT),
            lidar_rays,
            robot_from_thermal: robot_from_thermal(),
            robot_from_depth: robot_from_depth(),
            robot_from_lidar: robot_from_lidar(),
        }
    }

    /// Thermal pixels in kelvin, row-major, as the camera reads them (noise, saturation).
    pub fn thermal_k(
        &self,
        scene: &Scene,
        map_from_robot: &Isometry3<f64>,
        lit: &[bool],
        noise: FrameNoise,
    ) -> Vec<f64> {
        let map_from_cam = map_from_robot * self.robot_from_thermal;
        let o = map_from_cam.translation.vector;
        let r = map_from_cam.rotation.to_rotation_matrix();
        self.thermal_rays
            .iter()
            .enumerate()
            .map(|(i, ray)| {
                let d = r * ray;
                let trace = scene.trace(&o, &d, THERMAL_MAX_RANGE_M, lit, true);
                let background_k = match trace.surface {
                    Surface::Sky => SKY_K,
                    Surface::Wall => WALL_K,
                    Surface::Tray(k) => {
                        let burning = lit.get(k).copied().unwrap_or(false);
                        if burning && scene.devices.get(k).is_some_and(DeviceShape::is_object) {
                            FLAME_K
                        } else if burning {
                            TRAY_LIT_K
                        } else {
                            AMBIENT_K
                        }
                    }
                    Surface::Ground => {
                        let p = o + d * trace.t;
                        ground_k(scene, lit, p.x, p.y)
                    }
                };
                let chord_m = trace.flame_chord * d.norm();
                let emissivity = 1.0 - (-chord_m / FLAME_ABSORPTION_LENGTH_M).exp();
                let radiance =
                    (1.0 - emissivity) * background_k.powi(4) + emissivity * FLAME_K.powi(4);
                let t_k = radiance.powf(0.25) + THERMAL_NOISE_K * noise.gaussian(i as u64, 0);
                t_k.clamp(0.0, THERMAL_SATURATION_K)
            })
            .collect()
    }

    /// Depth counts (mm), row-major, 0 = no depth.
    pub fn depth_mm(
        &self,
        scene: &Scene,
        map_from_robot: &Isometry3<f64>,
        lit: &[bool],
        noise: FrameNoise,
    ) -> Vec<u16> {
        let map_from_cam = map_from_robot * self.robot_from_depth;
        let o = map_from_cam.translation.vector;
        let r = map_from_cam.rotation.to_rotation_matrix();
        let traces: Vec<Trace> = self
            .depth_rays
            .iter()
            .map(|ray| scene.trace(&o, &(r * ray), DEPTH_MAX_M, lit, true))
            .collect();
        let (w, h) = (i64::from(DEPTH_WIDTH), i64::from(DEPTH_HEIGHT));
        (0..traces.len())
            .map(|i| {
                let (col, row) = (i as i64 % w, i as i64 / w);
                let own = traces.get(i).copied();
                let opaque_t = own.map_or(f64::INFINITY, |t| t.t);
                // The flame this pixel's matching window locks on to: its own, else the
                // nearest flame in the window that lies in front of the pixel's surface.
                let flame = own.and_then(|t| t.first_flame).or_else(|| {
                    let mut best: Option<(f64, f64)> = None;
                    let k = DEPTH_MATCH_HALF_WINDOW_PX;
                    for nr in (row - k).max(0)..=(row + k).min(h - 1) {
                        for nc in (col - k).max(0)..=(col + k).min(w - 1) {
                            let Some(f) = traces
                                .get((nr * w + nc) as usize)
                                .and_then(|t| t.first_flame)
                            else {
                                continue;
                            };
                            if f.0 < opaque_t && best.is_none_or(|b| f.0 < b.0) {
                                best = Some(f);
                            }
                        }
                    }
                    best
                });
                let i = i as u64;
                // Stereo matches the flames' texture somewhere inside the transparent gas.
                let true_z = match flame {
                    Some((t_in, t_out)) => Some(t_in + noise.uniform(i, 0) * (t_out - t_in)),
                    None => own.filter(|t| t.surface != Surface::Sky).map(|t| t.t),
                };
                if noise.uniform(i, 1) < DEPTH_DROPOUT_FRACTION {
                    return 0;
                }
                let Some(true_z) = true_z else {
                    return 0;
                };
                let z = if noise.uniform(i, 2) < DEPTH_OUTLIER_FRACTION {
                    outlier_depth(true_z, noise.uniform(i, 3))
                } else {
                    true_z
                        + (DEPTH_NOISE_M.0 + DEPTH_NOISE_M.1 * true_z * true_z)
                            * noise.gaussian(i, 4)
                };
                if (DEPTH_MIN_M..=DEPTH_MAX_M).contains(&z) {
                    // In range: at most 10 000 mm, well within u16.
                    (z / DEPTH_SCALE_M).round() as u16
                } else {
                    0
                }
            })
            .collect()
    }

    /// Where the LiDAR is in the map, with the robot at `map_from_robot`: the origin of its
    /// beams.
    #[must_use]
    pub fn lidar_origin(&self, map_from_robot: &Isometry3<f64>) -> Point3<f64> {
        Point3::from((map_from_robot * self.robot_from_lidar).translation.vector)
    }

    /// One LiDAR revolution in the map frame.
    pub fn lidar_points(
        &self,
        scene: &Scene,
        map_from_robot: &Isometry3<f64>,
        noise: FrameNoise,
    ) -> Vec<[f32; 3]> {
        let map_from_lidar = map_from_robot * self.robot_from_lidar;
        let o = map_from_lidar.translation.vector;
        let r = map_from_lidar.rotation.to_rotation_matrix();
        let mut points = Vec::with_capacity(self.lidar_rays.len() / 2);
        for (i, ray) in self.lidar_rays.iter().enumerate() {
            let d = r * ray;
            let trace = scene.trace(&o, &d, LIDAR_MAX_RANGE_M, &[], false);
            if trace.surface == Surface::Sky || trace.t < LIDAR_MIN_RANGE_M {
                continue;
            }
            let range = trace.t + LIDAR_NOISE_M * noise.gaussian(i as u64, 0);
            let p = Point3::from(o + d * range);
            points.push([p.x as f32, p.y as f32, p.z as f32]);
        }
        points
    }
}

/// A wrong stereo depth, uniform over the measuring range but at least
/// [`DEPTH_OUTLIER_MIN_ERROR_M`] from the true depth `z`.
fn outlier_depth(z: f64, u: f64) -> f64 {
    let below = (z - DEPTH_OUTLIER_MIN_ERROR_M - DEPTH_MIN_M).max(0.0);
    let above = (DEPTH_MAX_M - z - DEPTH_OUTLIER_MIN_ERROR_M).max(0.0);
    let s = u * (below + above);
    if s < below {
        DEPTH_MIN_M + s
    } else {
        z + DEPTH_OUTLIER_MIN_ERROR_M + (s - below)
    }
}

/// Ground temperature at a map point: ambient, warmer next to lit trays.
fn ground_k(scene: &Scene, lit: &[bool], x: f64, y: f64) -> f64 {
    let warming: f64 = scene
        .devices
        .iter()
        .zip(lit)
        .filter(|&(_, &is_lit)| is_lit)
        .map(|(dev, _)| {
            let d = dev.footprint_distance_m(x, y) / 0.5;
            GROUND_WARMING_K * (-d * d).exp()
        })
        .sum();
    AMBIENT_K + warming.min(GROUND_WARMING_K * 1.5)
}

/// Thermal kelvin to published counts (decikelvin), rounded.
pub(crate) fn thermal_counts(kelvin: &[f64]) -> Vec<u8> {
    let counts: Vec<u16> = kelvin
        .iter()
        .map(|&k| {
            (k / THERMAL_SCALE_K_PER_COUNT)
                .round()
                .clamp(0.0, f64::from(u16::MAX)) as u16
        })
        .collect();
    bulk::u16_to_le_bytes(&counts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use firefield_core::camera::{CameraModel, PlumbBob};

    #[test]
    fn thermal_rays_project_back_to_their_pixels() {
        let k = thermal_intrinsics();
        let [k1, k2, p1, p2, k3] = k.distortion;
        let cam = CameraModel::new(
            THERMAL_WIDTH,
            THERMAL_HEIGHT,
            [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
            PlumbBob { k1, k2, p1, p2, k3 },
        )
        .unwrap();
        let rays = pixel_rays(&k, THERMAL_WIDTH, THERMAL_HEIGHT);
        for (i, ray) in rays.iter().enumerate() {
            let uv = cam.project(&Point3::from(*ray * 3.0)).unwrap();
            let (col, row) = ((i % 160) as f64, (i / 160) as f64);
            assert!(
                (uv.x - col).abs() < 1e-6 && (uv.y - row).abs() < 1e-6,
                "{i}: {} {}",
                uv.x,
                uv.y
            );
        }
    }

    #[test]
    fn outliers_are_far_from_the_truth_and_in_range() {
        for i in 0..100 {
            let u = f64::from(i) / 100.0;
            for z in [0.5, 2.0, 5.0, 9.5] {
                let o = outlier_depth(z, u);
                assert!((DEPTH_MIN_M..=DEPTH_MAX_M).contains(&o), "{z} {u} {o}");
                assert!(
                    (o - z).abs() >= DEPTH_OUTLIER_MIN_ERROR_M - 1e-9,
                    "{z} {u} {o}"
                );
            }
        }
    }
}
