//! The TF buffer: interpolation, chains through static and dynamic edges, inverse lookups,
//! tolerance, pruning, re-parenting and rejected input.

// Helpers outside #[test] functions unwrap too: a panic there is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

use firefield_ros2::tf::{StampedTransform, TfBuffer, TfConfig, TfError};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

const S: i64 = 1_000_000_000;

/// `parent_from_child` at `stamp_ns`: a translation and a yaw (rotation about z).
fn tf(parent: &str, child: &str, stamp_ns: i64, xyz: [f64; 3], yaw_rad: f64) -> StampedTransform {
    StampedTransform {
        parent: parent.into(),
        child: child.into(),
        stamp_ns,
        translation: xyz,
        rotation: [0.0, 0.0, (yaw_rad / 2.0).sin(), (yaw_rad / 2.0).cos()],
    }
}

fn iso(xyz: [f64; 3], yaw_rad: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_rad),
    )
}

fn assert_iso_eq(a: &Isometry3<f64>, b: &Isometry3<f64>) {
    let dt = (a.translation.vector - b.translation.vector).norm();
    let dr = a.rotation.angle_to(&b.rotation);
    assert!(dt < 1e-9 && dr < 1e-9, "{a} != {b} (dt {dt}, dr {dr})");
}

fn assert_point_eq(a: &Point3<f64>, b: &Point3<f64>) {
    assert!((a - b).norm() < 1e-9, "{a} != {b}");
}

#[test]
fn translation_is_interpolated_linearly() {
    let mut buf = TfBuffer::default();
    buf.insert(&tf("map", "body", 0, [0.0, 0.0, 0.0], 0.0), false)
        .unwrap();
    buf.insert(&tf("map", "body", 2 * S, [2.0, 4.0, -6.0], 0.0), false)
        .unwrap();
    let mid = buf.lookup("map", "body", S, 0).unwrap();
    assert_iso_eq(&mid, &iso([1.0, 2.0, -3.0], 0.0));
    let quarter = buf.lookup("map", "body", S / 2, 0).unwrap();
    assert_iso_eq(&quarter, &iso([0.5, 1.0, -1.5], 0.0));
    // At a sample exactly, that sample.
    let end = buf.lookup("map", "body", 2 * S, 0).unwrap();
    assert_iso_eq(&end, &iso([2.0, 4.0, -6.0], 0.0));
}

#[test]
fn rotation_is_slerped() {
    let mut buf = TfBuffer::default();
    buf.insert(&tf("map", "body", 0, [0.0; 3], 0.0), false)
        .unwrap();
    buf.insert(&tf("map", "body", S, [0.0; 3], FRAC_PI_2), false)
        .unwrap();
    let mid = buf.lookup("map", "body", S / 2, 0).unwrap();
    // Halfway through a 90° yaw is a 45° yaw (a linear blend of the quaternions would be too,
    // after normalisation, only at the midpoint: check a quarter as well).
    assert_iso_eq(&mid, &iso([0.0; 3], FRAC_PI_4));
    let x_in_map = mid * Point3::new(1.0, 0.0, 0.0);
    let h = FRAC_PI_4.cos();
    assert_point_eq(&x_in_map, &Point3::new(h, h, 0.0));
    let quarter = buf.lookup("map", "body", S / 4, 0).unwrap();
    assert!((quarter.rotation.angle() - FRAC_PI_2 / 4.0).abs() < 1e-12);
}

#[test]
fn slerp_takes_the_short_way_round() {
    // +170° then -170° (the same as +190°): halfway is 180°, not 0°; q and -q are one rotation.
    let mut buf = TfBuffer::default();
    let a = 170_f64.to_radians();
    buf.insert(&tf("map", "body", 0, [0.0; 3], a), false)
        .unwrap();
    buf.insert(&tf("map", "body", S, [0.0; 3], -a), false)
        .unwrap();
    let mid = buf.lookup("map", "body", S / 2, 0).unwrap();
    assert!((mid.rotation.angle() - std::f64::consts::PI).abs() < 1e-9);
}

/// map -> odom (dynamic), odom -> body (dynamic), body -> lidar (static).
fn robot() -> TfBuffer {
    let mut buf = TfBuffer::default();
    buf.insert(&tf("body", "lidar", 0, [0.1, 0.0, 0.3], FRAC_PI_2), true)
        .unwrap();
    for k in 0..=4 {
        let t = k * S;
        let x = k as f64;
        buf.insert(&tf("map", "odom", t, [0.0, 0.01 * x, 0.0], 0.0), false)
            .unwrap();
        buf.insert(&tf("odom", "body", t, [x, 0.0, 0.0], 0.1 * x), false)
            .unwrap();
    }
    buf
}

#[test]
fn a_chain_of_three_frames_composes_with_a_static_edge() {
    let buf = robot();
    let t = 2 * S + S / 2;
    let map_from_lidar = buf.lookup("map", "lidar", t, 0).unwrap();
    let map_from_odom = iso([0.0, 0.025, 0.0], 0.0);
    let odom_from_body = iso([2.5, 0.0, 0.0], 0.25);
    let body_from_lidar = iso([0.1, 0.0, 0.3], FRAC_PI_2);
    let expected = map_from_odom * odom_from_body * body_from_lidar;
    assert_iso_eq(&map_from_lidar, &expected);
    // Applied to a point: the lidar's origin is where the body puts it.
    let origin = map_from_lidar * Point3::origin();
    assert_point_eq(&origin, &(expected * Point3::origin()));
    // A lookup that ends at an intermediate frame.
    let odom_from_lidar = buf.lookup("odom", "lidar", t, 0).unwrap();
    assert_iso_eq(&odom_from_lidar, &(odom_from_body * body_from_lidar));
}

#[test]
fn inverse_lookups_go_down_the_tree() {
    let buf = robot();
    let t = 3 * S;
    let map_from_lidar = buf.lookup("map", "lidar", t, 0).unwrap();
    let lidar_from_map = buf.lookup("lidar", "map", t, 0).unwrap();
    assert_iso_eq(&lidar_from_map, &map_from_lidar.inverse());
    assert_iso_eq(&(lidar_from_map * map_from_lidar), &Isometry3::identity());
    let p = Point3::new(1.0, -2.0, 0.5);
    assert_point_eq(&(lidar_from_map * (map_from_lidar * p)), &p);
    // Same frame: identity, even at a time with no samples.
    assert_iso_eq(
        &buf.lookup("odom", "odom", 100 * S, 0).unwrap(),
        &Isometry3::identity(),
    );
}

#[test]
fn sibling_frames_meet_at_their_common_parent() {
    let mut buf = robot();
    buf.insert(&tf("body", "camera", 0, [0.2, 0.0, 0.1], 0.0), true)
        .unwrap();
    let camera_from_lidar = buf.lookup("camera", "lidar", 7 * S, 0).unwrap();
    let body_from_camera = iso([0.2, 0.0, 0.1], 0.0);
    let body_from_lidar = iso([0.1, 0.0, 0.3], FRAC_PI_2);
    assert_iso_eq(
        &camera_from_lidar,
        &(body_from_camera.inverse() * body_from_lidar),
    );
}

#[test]
fn static_edges_hold_at_any_time() {
    let buf = robot();
    for t in [i64::MIN, -5 * S, 0, 1_000 * S, i64::MAX] {
        let body_from_lidar = buf.lookup("body", "lidar", t, 0).unwrap();
        assert_iso_eq(&body_from_lidar, &iso([0.1, 0.0, 0.3], FRAC_PI_2));
    }
}

#[test]
fn stamps_outside_the_samples_need_the_tolerance() {
    let mut buf = TfBuffer::default();
    buf.insert(&tf("map", "body", S, [1.0, 0.0, 0.0], 0.0), false)
        .unwrap();
    buf.insert(&tf("map", "body", 2 * S, [2.0, 0.0, 0.0], 0.0), false)
        .unwrap();
    let tol = S as u64 / 10;
    // Exactly at the tolerance before the oldest: the oldest sample, not an extrapolation.
    let early = buf.lookup("map", "body", S - S / 10, tol).unwrap();
    assert_iso_eq(&early, &iso([1.0, 0.0, 0.0], 0.0));
    // After the newest, within the tolerance: the newest.
    let late = buf.lookup("map", "body", 2 * S + S / 20, tol).unwrap();
    assert_iso_eq(&late, &iso([2.0, 0.0, 0.0], 0.0));
    // One nanosecond past the tolerance.
    let e = buf.lookup("map", "body", S - S / 10 - 1, tol).unwrap_err();
    assert_eq!(
        e,
        TfError::OutOfTolerance {
            parent: "map".into(),
            child: "body".into(),
            stamp_ns: S - S / 10 - 1,
            gap_ns: tol + 1,
            before_samples: true,
            tolerance_ns: tol,
        }
    );
    // The message says which edge and how far.
    let e = buf
        .lookup("map", "body", S - 35 * S / 100, tol)
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "no transform map -> body at 0.65 s: nearest sample is 0.35 s away (before its \
         samples; tolerance 0.1 s)"
    );
    let e = buf.lookup("map", "body", 3 * S, 0).unwrap_err();
    assert_eq!(
        e.to_string(),
        "no transform map -> body at 3 s: nearest sample is 1 s away (after its samples; \
         tolerance 0 s)"
    );
}

#[test]
fn a_single_sample_holds_only_within_the_tolerance() {
    let mut buf = TfBuffer::default();
    buf.insert(&tf("map", "body", 5 * S, [1.0, 0.0, 0.0], 0.0), false)
        .unwrap();
    assert!(buf.lookup("map", "body", 5 * S, 0).is_ok());
    assert!(buf.lookup("map", "body", 5 * S + 1, 0).is_err());
    assert!(buf.lookup("map", "body", 5 * S + 1, 1).is_ok());
}

#[test]
fn the_failing_edge_is_named_in_a_chain() {
    let buf = robot();
    // Every dynamic edge ends at 4 s; the error names the first one met from the source up.
    let e = buf.lookup("map", "lidar", 10 * S, S as u64).unwrap_err();
    assert!(
        matches!(&e, TfError::OutOfTolerance { parent, child, gap_ns, before_samples: false, .. }
            if parent == "odom" && child == "body" && *gap_ns == 6 * S as u64),
        "{e:?}"
    );
}

#[test]
fn unknown_and_disconnected_frames_are_errors() {
    let mut buf = robot();
    assert_eq!(
        buf.lookup("map", "gripper", 0, 0).unwrap_err(),
        TfError::UnknownFrame("gripper".into())
    );
    assert_eq!(
        buf.lookup("nowhere", "map", 0, 0).unwrap_err(),
        TfError::UnknownFrame("nowhere".into())
    );
    buf.insert(&tf("world", "other_robot", 0, [0.0; 3], 0.0), true)
        .unwrap();
    let e = buf.lookup("map", "other_robot", 0, 0).unwrap_err();
    assert_eq!(
        e,
        TfError::Disconnected {
            target_frame: "map".into(),
            source_frame: "other_robot".into(),
        }
    );
    assert!(e.to_string().contains("not connected"));
}

#[test]
fn history_is_pruned_and_bounded() {
    let mut buf = TfBuffer::new(TfConfig {
        history_ns: 10 * S as u64,
        ..TfConfig::default()
    });
    for k in 0..=20 {
        buf.insert(&tf("map", "body", k * S, [k as f64, 0.0, 0.0], 0.0), false)
            .unwrap();
    }
    let edge = buf.edge("body").unwrap();
    assert_eq!(
        (edge.oldest_ns, edge.newest_ns, edge.samples),
        (10 * S, 20 * S, 11)
    );
    assert!(!edge.is_static);
    assert_eq!(edge.parent, "map");
    assert_eq!(buf.sample_count(), 11);
    // What was pruned is gone for lookups (the nearest sample is 10 s, 5 s away).
    let e = buf.lookup("map", "body", 5 * S, 0).unwrap_err();
    assert!(matches!(e, TfError::OutOfTolerance { gap_ns, .. } if gap_ns == 5 * S as u64));
    assert!(buf.lookup("map", "body", 10 * S + S / 2, 0).is_ok());
    // A sample older than the window is refused, and the buffer is unchanged.
    let e = buf
        .insert(&tf("map", "body", 9 * S, [0.0; 3], 0.0), false)
        .unwrap_err();
    assert!(matches!(e, TfError::TooOld { stamp_ns, newest_ns, .. }
        if stamp_ns == 9 * S && newest_ns == 20 * S));
    assert_eq!(buf.sample_count(), 11);

    // The number of samples is bounded too.
    let mut small = TfBuffer::new(TfConfig {
        max_samples_per_edge: 3,
        ..TfConfig::default()
    });
    for k in 0..100 {
        small
            .insert(&tf("map", "body", k, [0.0; 3], 0.0), false)
            .unwrap();
    }
    let edge = small.edge("body").unwrap();
    assert_eq!((edge.samples, edge.oldest_ns, edge.newest_ns), (3, 97, 99));
}

#[test]
fn out_of_order_samples_are_sorted_and_repeated_stamps_replaced() {
    let mut buf = TfBuffer::default();
    buf.insert(&tf("map", "body", 2 * S, [2.0, 0.0, 0.0], 0.0), false)
        .unwrap();
    buf.insert(&tf("map", "body", 0, [0.0, 0.0, 0.0], 0.0), false)
        .unwrap();
    buf.insert(&tf("map", "body", S, [9.0, 0.0, 0.0], 0.0), false)
        .unwrap();
    buf.insert(&tf("map", "body", S, [1.0, 0.0, 0.0], 0.0), false)
        .unwrap();
    assert_eq!(buf.edge("body").unwrap().samples, 3);
    let at = |t| {
        buf.lookup("map", "body", t, 0)
            .unwrap()
            .translation
            .vector
            .x
    };
    assert!((at(S / 2) - 0.5).abs() < 1e-12);
    assert!((at(S) - 1.0).abs() < 1e-12);
    assert!((at(3 * S / 2) - 1.5).abs() < 1e-12);
}

#[test]
fn reparenting_replaces_the_edge() {
    let mut buf = robot();
    assert_eq!(buf.parent("body"), Some("odom"));
    // The body is now localised directly in the map.
    buf.insert(&tf("map", "body", 5 * S, [7.0, 0.0, 0.0], 0.0), false)
        .unwrap();
    assert_eq!(buf.parent("body"), Some("map"));
    let edge = buf.edge("body").unwrap();
    assert_eq!((edge.samples, edge.oldest_ns), (1, 5 * S));
    let map_from_lidar = buf.lookup("map", "lidar", 5 * S, 0).unwrap();
    assert_iso_eq(
        &map_from_lidar,
        &(iso([7.0, 0.0, 0.0], 0.0) * iso([0.1, 0.0, 0.3], FRAC_PI_2)),
    );
    // odom keeps its own edge to map but has no child any more: it and body meet at map.
    assert_eq!(buf.parent("odom"), Some("map"));
    assert!(buf.lookup("odom", "body", 4 * S, S as u64).is_ok());
    // A static transform replaces a dynamic edge, and a dynamic one a static edge.
    buf.insert(&tf("map", "body", 0, [3.0, 0.0, 0.0], 0.0), true)
        .unwrap();
    assert!(buf.edge("body").unwrap().is_static);
    assert_iso_eq(
        &buf.lookup("map", "body", -S, 0).unwrap(),
        &iso([3.0, 0.0, 0.0], 0.0),
    );
    buf.insert(&tf("map", "body", 6 * S, [4.0, 0.0, 0.0], 0.0), false)
        .unwrap();
    assert!(!buf.edge("body").unwrap().is_static);
    assert!(buf.lookup("map", "body", -S, 0).is_err());
}

#[test]
fn cycles_are_rejected() {
    let mut buf = TfBuffer::default();
    buf.insert(&tf("a", "b", 0, [0.0; 3], 0.0), true).unwrap();
    buf.insert(&tf("b", "c", 0, [0.0; 3], 0.0), true).unwrap();
    let e = buf
        .insert(&tf("c", "a", 0, [0.0; 3], 0.0), true)
        .unwrap_err();
    assert_eq!(
        e,
        TfError::Cycle {
            parent: "c".into(),
            child: "a".into(),
        }
    );
    assert_eq!(buf.parent("a"), None);
    assert_eq!(
        buf.insert(&tf("a", "a", 0, [0.0; 3], 0.0), true),
        Err(TfError::SelfParent { frame: "a".into() })
    );
    // Moving c up under a is fine (no cycle).
    buf.insert(&tf("a", "c", 0, [0.0; 3], 0.0), true).unwrap();
    assert_eq!(buf.parent("c"), Some("a"));
}

#[test]
fn non_finite_and_non_rotation_input_is_rejected() {
    let mut buf = TfBuffer::default();
    let mut t = tf("map", "body", 0, [0.0; 3], 0.0);
    t.translation[1] = f64::NAN;
    assert!(matches!(
        buf.insert(&t, false),
        Err(TfError::NonFinite {
            what: "translation",
            ..
        })
    ));
    let mut t = tf("map", "body", 0, [0.0; 3], 0.0);
    t.rotation[3] = f64::INFINITY;
    assert!(matches!(
        buf.insert(&t, true),
        Err(TfError::NonFinite {
            what: "rotation",
            ..
        })
    ));
    for rotation in [[0.0; 4], [0.0, 0.0, 0.0, 2.0], [0.0, 0.0, 0.0, 0.99]] {
        let mut t = tf("map", "body", 0, [0.0; 3], 0.0);
        t.rotation = rotation;
        let e = buf.insert(&t, false).unwrap_err();
        assert!(matches!(e, TfError::NotAUnitQuaternion { .. }), "{e:?}");
    }
    // Nothing was stored.
    assert_eq!(buf.frame_count(), 0);
    assert_eq!(buf.sample_count(), 0);
    // A rotation a little off unit norm (|q|² = 1.0048) is normalised.
    let mut t = tf("map", "body", 0, [0.0; 3], 0.0);
    let h = FRAC_PI_4.sin() * 1.0024;
    t.rotation = [0.0, 0.0, h, h];
    buf.insert(&t, true).unwrap();
    let r = buf.lookup("map", "body", 0, 0).unwrap().rotation;
    assert!((r.quaternion().norm() - 1.0).abs() < 1e-12);
    assert!((r.angle() - FRAC_PI_2).abs() < 1e-12);
}

#[test]
fn frame_ids_are_checked_and_lose_a_leading_slash() {
    let mut buf = TfBuffer::default();
    assert!(matches!(
        buf.insert(&tf("", "body", 0, [0.0; 3], 0.0), true),
        Err(TfError::EmptyFrame { .. })
    ));
    assert!(matches!(
        buf.insert(&tf("map", "/", 0, [0.0; 3], 0.0), true),
        Err(TfError::EmptyFrame { .. })
    ));
    assert!(matches!(
        buf.insert(&tf("map", &"x".repeat(2000), 0, [0.0; 3], 0.0), true),
        Err(TfError::FrameTooLong { len: 2000 })
    ));
    buf.insert(&tf("/map", "/body", 0, [1.0, 0.0, 0.0], 0.0), true)
        .unwrap();
    assert!(buf.has_frame("map") && buf.has_frame("/body"));
    assert_eq!(buf.parent("body"), Some("map"));
    assert!(buf.lookup("map", "/body", 0, 0).is_ok());
}

#[test]
fn the_number_of_frames_is_bounded() {
    let mut buf = TfBuffer::new(TfConfig {
        max_frames: 3,
        ..TfConfig::default()
    });
    buf.insert(&tf("map", "odom", 0, [0.0; 3], 0.0), true)
        .unwrap();
    buf.insert(&tf("odom", "body", 0, [0.0; 3], 0.0), true)
        .unwrap();
    let e = buf
        .insert(&tf("body", "lidar", 0, [0.0; 3], 0.0), true)
        .unwrap_err();
    assert!(matches!(e, TfError::TooManyFrames { max: 3, .. }));
    assert_eq!(buf.frame_count(), 3);
    // Known frames can still be updated.
    buf.insert(&tf("odom", "body", 0, [1.0, 0.0, 0.0], 0.0), true)
        .unwrap();
}

#[test]
fn stamped_transforms_round_trip_through_isometries() {
    let parent_from_child = iso([1.0, 2.0, 3.0], 0.7);
    let t = StampedTransform::from_isometry("map", "body", 42, &parent_from_child);
    assert_eq!(
        (t.parent.as_str(), t.child.as_str(), t.stamp_ns),
        ("map", "body", 42)
    );
    let mut buf = TfBuffer::default();
    buf.insert(&t, false).unwrap();
    assert_iso_eq(
        &buf.lookup("map", "body", 42, 0).unwrap(),
        &parent_from_child,
    );
}
