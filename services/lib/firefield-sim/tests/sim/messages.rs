//! Every message the simulator produces is valid and survives the wire unchanged.

use firefield_proto::msg::{DepthImage, PointCloud, Pose, Stamped, ThermalEncoding, ThermalImage};
use firefield_proto::{Message, decode, encode};
use firefield_sim::{Scenario, sensors};

use crate::common::{at, sim};

fn round_trip<T: Message + PartialEq + std::fmt::Debug>(msg: &T) {
    msg.validate().unwrap();
    let bytes = encode(msg).unwrap();
    let back: T = decode(&bytes).unwrap();
    assert_eq!(&back, msg);
}

#[test]
fn every_message_is_valid_and_round_trips() {
    for name in Scenario::builtin_names() {
        let mut sim = sim(name);
        for t_s in [0.0, 2.5, 6.0] {
            let now = at(t_s);
            sim.step(now);
            let pose = sim.pose(now);
            let thermal = sim.thermal(now);
            let depth = sim.depth(now);
            let lidar = sim.lidar(now);
            round_trip::<Pose>(&pose);
            round_trip::<ThermalImage>(&thermal);
            round_trip::<DepthImage>(&depth);
            round_trip::<PointCloud>(&lidar);
            for m in [
                pose.header(),
                thermal.header(),
                depth.header(),
                lidar.header(),
            ] {
                assert_eq!((m.stamp_ns, m.robot_id.as_str()), (now, "spot1"));
            }
            assert_eq!(pose.frame_id, "map");
            assert_eq!(lidar.frame_id, "map");
            assert_eq!(thermal.frame_id, "thermal_optical");
            assert_eq!(depth.frame_id, "depth_optical");
        }
    }
}

#[test]
fn images_carry_their_calibration_and_pose() {
    let sim = sim("wall-approach");
    let now = at(1.0);
    let thermal = sim.thermal(now);
    let depth = sim.depth(now);
    let pose = sim.pose(now);
    assert_eq!((thermal.width, thermal.height), (160, 120));
    assert_eq!(thermal.encoding, ThermalEncoding::CountsU16);
    assert_eq!(thermal.scale_k_per_count, 0.1);
    assert_eq!(thermal.data.len(), 160 * 120 * 2);
    assert_eq!(thermal.intrinsics, sensors::thermal_intrinsics());
    assert!(thermal.intrinsics.distortion[0] != 0.0);
    assert_eq!(thermal.map_from_robot, pose.map_from_robot());
    assert_eq!(depth.map_from_robot, pose.map_from_robot());
    assert_eq!((depth.width, depth.height), (212, 120));
    assert_eq!(depth.depth_scale_m, 0.001);
    assert_eq!(depth.intrinsics.distortion, [0.0; 5]);
    assert_eq!(
        (pose.x_m, pose.y_m, pose.z_m, pose.yaw_rad),
        (-8.0, 0.0, 0.0, 0.0)
    );
    // thermal_from_depth = robot_from_thermal⁻¹ · robot_from_depth, computed independently.
    let expected = crate::common::iso(&thermal.robot_from_thermal).inverse()
        * crate::common::iso(&depth.robot_from_depth);
    let got = crate::common::iso(&depth.thermal_from_depth);
    let p = nalgebra::Point3::new(0.3, -0.2, 3.0);
    assert!((expected * p - got * p).norm() < 1e-12);
    // Nearly co-located, slightly turned: a real extrinsic, not the identity.
    let t = got.translation.vector.norm();
    assert!((0.01..0.06).contains(&t), "{t}");
    assert!(got.rotation.angle() > 0.005);
    // The cameras sit at the front top of the robot, looking forward and down.
    let rft = crate::common::iso(&thermal.robot_from_thermal);
    let axis = rft.rotation * nalgebra::Vector3::z();
    assert!(axis.x > 0.95 && axis.z < -0.1, "{axis}");
    assert!((rft.translation.vector.z - 0.6).abs() < 1e-12);
}

#[test]
fn thermal_readings_are_plausible() {
    // Facing the lit device from 3 m: ambient ground, saturated flames, cold sky.
    let sim = crate::common::sim_at("wide-margin", -3.0, 0.0, 0.0);
    let k = sim.thermal(at(1.0)).kelvin().unwrap();
    let max = k.iter().copied().fold(f32::MIN, f32::max);
    let min = k.iter().copied().fold(f32::MAX, f32::min);
    assert!((465.5..=465.7).contains(&max), "{max}");
    assert!((239.0..241.0).contains(&min), "{min}");
    let saturated = k.iter().filter(|&&t| t > 465.0).count();
    // The flames cover a few hundred pixels at 3 m.
    assert!((150..3000).contains(&saturated), "{saturated}");
    // Bottom centre row: the ground in front of the robot, about ambient.
    let ground = k[119 * 160 + 80];
    assert!((292.5..294.5).contains(&ground), "{ground}");
    // Unlit: nothing above 300 K.
    let off = crate::common::sim_at("fire-off", -3.0, 0.0, 0.0);
    let k = off.thermal(at(1.0)).kelvin().unwrap();
    assert!(k.iter().all(|&t| t < 300.0));
}

#[test]
fn depth_is_in_range_with_holes_and_a_plausible_ground() {
    let sim = crate::common::sim_at("fire-off", -3.0, 0.0, 0.0);
    let depth = sim.depth(at(1.0));
    let d = depth.depth_counts().unwrap();
    assert!(d.iter().all(|&mm| mm == 0 || (300..=10_000).contains(&mm)));
    let holes = d.iter().filter(|&&mm| mm == 0).count() as f64 / d.len() as f64;
    // Dropouts (2 %) plus the far ground and sky in the top rows.
    assert!((0.02..0.5).contains(&holes), "{holes}");
    // The bottom rows see the ground about 1.0–1.2 m ahead of the camera.
    let row = 119 * 212;
    let mut bottom: Vec<u16> = d[row..row + 212]
        .iter()
        .copied()
        .filter(|&v| v > 0)
        .collect();
    bottom.sort_unstable();
    let median = f64::from(bottom[bottom.len() / 2]) / 1000.0;
    assert!((0.9..1.3).contains(&median), "{median}");
}

#[test]
fn frames_render_in_a_few_milliseconds() {
    use std::time::Instant;
    let sim = crate::common::sim_at("two-fires", -3.0, -1.0, 0.0);
    let n = 10;
    let time = |f: &dyn Fn(u64)| {
        let t0 = Instant::now();
        for k in 0..n {
            f(at(f64::from(k)));
        }
        t0.elapsed().as_secs_f64() * 1000.0 / f64::from(n)
    };
    let thermal = time(&|now| drop(sim.thermal(now)));
    let depth = time(&|now| drop(sim.depth(now)));
    let lidar = time(&|now| drop(sim.lidar(now)));
    println!("thermal {thermal:.2} ms, depth {depth:.2} ms, lidar {lidar:.2} ms per frame");
    // A few ms each in an opt-level-1 test build; the bound leaves room for a loaded machine.
    for ms in [thermal, depth, lidar] {
        assert!(ms < 60.0, "{thermal} {depth} {lidar}");
    }
}
