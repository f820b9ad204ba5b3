//! Between wire types and core types.

use firefield_core::camera::{CameraModel, PlumbBob};
use firefield_core::grid::GridSpec;
use firefield_proto::msg::{self, Intrinsics, Transform};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

use crate::NodeError;

/// A wire transform as an isometry (the quaternion is validated as unit on decode).
#[must_use]
pub fn isometry(t: &Transform) -> Isometry3<f64> {
    let [x, y, z] = t.translation_m;
    let [qx, qy, qz, qw] = t.rotation_xyzw;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_quaternion(Quaternion::new(qw, qx, qy, qz)),
    )
}

/// An isometry as a wire transform.
#[must_use]
pub fn transform(iso: &Isometry3<f64>) -> Transform {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Transform {
        translation_m: [t.x, t.y, t.z],
        rotation_xyzw: [q.i, q.j, q.k, q.w],
    }
}

/// A camera model, built again only when the intrinsics or the image size change (to the bit):
/// building one scans the distortion's radius of validity in 40,000 steps
/// ([`firefield_core::camera::PlumbBob::monotonic_r2`]), which took about as long as
/// registering the simulated Spot's frame (perception keeps its cameras' models; the field node
/// the model of the thermal view that comes with the hot clusters).
#[derive(Debug, Default)]
pub(crate) struct CameraCache(Option<(CameraKey, CameraModel)>);

/// The bits of a camera's intrinsics and its image size.
type CameraKey = ([u64; 9], u32, u32);

impl CameraCache {
    pub(crate) fn get(
        &mut self,
        intrinsics: &Intrinsics,
        width: u32,
        height: u32,
    ) -> Result<&CameraModel, NodeError> {
        let Intrinsics {
            fx,
            fy,
            cx,
            cy,
            distortion: [k1, k2, p1, p2, k3],
        } = *intrinsics;
        let key = (
            [fx, fy, cx, cy, k1, k2, p1, p2, k3].map(f64::to_bits),
            width,
            height,
        );
        let kept = match self.0.take() {
            Some((k, model)) if k == key => (k, model),
            _ => (key, camera(intrinsics, width, height)?),
        };
        Ok(&self.0.insert(kept).1)
    }
}

/// The camera model of wire intrinsics.
pub fn camera(intrinsics: &Intrinsics, width: u32, height: u32) -> Result<CameraModel, NodeError> {
    let [k1, k2, p1, p2, k3] = intrinsics.distortion;
    Ok(CameraModel::new(
        width,
        height,
        [
            intrinsics.fx,
            0.0,
            intrinsics.cx,
            0.0,
            intrinsics.fy,
            intrinsics.cy,
            0.0,
            0.0,
            1.0,
        ],
        PlumbBob { k1, k2, p1, p2, k3 },
    )?)
}

/// The core grid geometry of a wire grid.
pub fn grid_spec(grid: &msg::Grid) -> Result<GridSpec, NodeError> {
    Ok(GridSpec::new(
        grid.width as usize,
        grid.height as usize,
        grid.resolution_m,
        grid.origin_x_m,
        grid.origin_y_m,
    )?)
}

/// The wire grid geometry of a core spec.
#[must_use]
pub fn wire_spec(spec: &GridSpec) -> msg::GridSpec {
    msg::GridSpec {
        width: spec.width() as u32,
        height: spec.height() as u32,
        resolution_m: spec.resolution_m(),
        origin_x_m: spec.origin_x_m(),
        origin_y_m: spec.origin_y_m(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transforms_round_trip() {
        let t = Transform::from_translation_yaw([1.0, -2.0, 0.5], 0.7);
        let back = transform(&isometry(&t));
        for (a, b) in t.translation_m.iter().zip(&back.translation_m) {
            assert!((a - b).abs() < 1e-12);
        }
        for (a, b) in t.rotation_xyzw.iter().zip(&back.rotation_xyzw) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn a_kept_camera_model_is_the_model_of_the_latest_intrinsics() {
        // Each of the nine numbers and the image size, changed in turn, gives the model built
        // afresh; the same intrinsics again give the kept one (equal to a fresh one too).
        let base = Intrinsics {
            fx: 172.0,
            fy: 171.0,
            cx: 80.5,
            cy: 60.5,
            distortion: [-0.1, 0.02, 0.001, -0.002, 0.003],
        };
        let mut cache = CameraCache::default();
        let mut variants = vec![(base, 160, 120), (base, 161, 120), (base, 160, 121)];
        for k in 0..9 {
            let mut v = base;
            let field = match k {
                0 => &mut v.fx,
                1 => &mut v.fy,
                2 => &mut v.cx,
                3 => &mut v.cy,
                _ => &mut v.distortion[k - 4],
            };
            *field += 0.25;
            variants.push((v, 160, 120));
        }
        for (intrinsics, width, height) in variants.iter().chain(variants.iter().rev()) {
            let fresh = camera(intrinsics, *width, *height).unwrap();
            assert_eq!(cache.get(intrinsics, *width, *height).unwrap(), &fresh);
            assert_eq!(cache.get(intrinsics, *width, *height).unwrap(), &fresh);
        }
    }
}
