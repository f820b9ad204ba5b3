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
}
