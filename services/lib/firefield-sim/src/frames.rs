//! Conversions between the wire's [`Transform`] and nalgebra's [`Isometry3`], named by the
//! frames they connect (`a_from_b` maps a point of `b` into `a`).

use firefield_proto::msg::Transform;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// The isometry of a wire transform (`p_a = R(q)·p_b + t`); the quaternion is normalised, and
/// a degenerate (zero) quaternion is taken as the identity rotation.
#[must_use]
pub fn isometry(t: &Transform) -> Isometry3<f64> {
    let [x, y, z, w] = t.rotation_xyzw;
    let q = Quaternion::new(w, x, y, z);
    let rotation = UnitQuaternion::try_new(q, 1e-12).unwrap_or_else(UnitQuaternion::identity);
    let [tx, ty, tz] = t.translation_m;
    Isometry3::from_parts(Translation3::new(tx, ty, tz), rotation)
}

/// The wire transform of an isometry.
#[must_use]
pub fn transform(iso: &Isometry3<f64>) -> Transform {
    let v = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Transform {
        translation_m: [v.x, v.y, v.z],
        rotation_xyzw: [q.i, q.j, q.k, q.w],
    }
}

/// `map_from_robot` of a ground robot at `(x, y)` heading `yaw_rad` (roll and pitch zero,
/// the robot frame's origin on the ground).
#[must_use]
pub fn map_from_robot(x_m: f64, y_m: f64, yaw_rad: f64) -> Isometry3<f64> {
    isometry(&Transform::from_translation_yaw([x_m, y_m, 0.0], yaw_rad))
}

/// The rotation taking an optical frame (z forward, x right, y down) into the robot frame
/// (x forward, y left, z up) for a camera looking forward, pitched down by `pitch_down_rad`,
/// then turned by small mounting errors `yaw_rad` (about robot z) and `roll_rad` (about the
/// optical axis).
#[must_use]
pub fn robot_from_optical(pitch_down_rad: f64, yaw_rad: f64, roll_rad: f64) -> UnitQuaternion<f64> {
    // Columns: the optical axes x (right = −y_robot), y (down = −z_robot), z (forward = x_robot).
    let base = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    ));
    let base = UnitQuaternion::from_rotation_matrix(&base);
    // A positive rotation about robot +y turns +x towards −z: it pitches the camera down.
    let pitch = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), pitch_down_rad);
    let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_rad);
    let roll = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll_rad);
    yaw * pitch * base * roll
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn optical_axes_point_where_a_camera_looks() {
        let r = robot_from_optical(0.0, 0.0, 0.0);
        assert!((r * Vector3::z() - Vector3::x()).norm() < 1e-12);
        assert!((r * Vector3::x() + Vector3::y()).norm() < 1e-12);
        assert!((r * Vector3::y() + Vector3::z()).norm() < 1e-12);
        let down = robot_from_optical(0.2, 0.0, 0.0) * Vector3::z();
        assert!(down.z < 0.0 && (down.z + 0.2_f64.sin()).abs() < 1e-12);
    }

    #[test]
    fn transforms_round_trip() {
        let iso = Isometry3::from_parts(
            Translation3::new(1.0, -2.0, 0.5),
            robot_from_optical(0.2, 0.01, -0.02),
        );
        let back = isometry(&transform(&iso));
        let p = Point3::new(0.3, 0.4, 2.0);
        assert!((iso * p - back * p).norm() < 1e-12);
        let m = map_from_robot(1.0, 2.0, std::f64::consts::FRAC_PI_2);
        assert!((m * Point3::new(1.0, 0.0, 0.0) - Point3::new(1.0, 3.0, 0.0)).norm() < 1e-12);
    }
}
