//! encode → decode gives back the same message, for every message.

use std::fmt::Debug;

use firefield_proto::msg::{
    Grid, GridEncoding, Header, OCCUPANCY_LETHAL, OCCUPANCY_UNKNOWN, PointCloud, Stamped,
};
use firefield_proto::{Message, decode, encode};

use crate::samples::{self, STAMP_NS};

fn round_trip<T: Message + PartialEq + Debug>(msg: &T) {
    msg.validate().expect("sample is valid");
    let bytes = encode(msg).unwrap();
    let back: T = decode(&bytes).unwrap();
    assert_eq!(&back, msg);
    // Deterministic: the same message always encodes to the same bytes (replay contract).
    assert_eq!(encode(&back).unwrap(), bytes);
    assert_eq!(back.stamp_ns(), STAMP_NS);
    assert_eq!(back.robot_id(), "spot1");
}

#[test]
fn every_message_round_trips() {
    round_trip(&samples::pose());
    round_trip(&samples::hot_clusters());
    round_trip(&samples::fires());
    round_trip(&samples::operator_add());
    round_trip(&samples::operator_clear());
    round_trip(&samples::occupancy());
    round_trip(&samples::heat_flux());
    round_trip(&samples::occupancy_update());
    round_trip(&samples::heat_flux_update());
    round_trip(&samples::goal());
    round_trip(&samples::path());
    round_trip(&samples::status());
    round_trip(&samples::field_config());
    round_trip(&samples::stop());
    round_trip(&samples::thermal_kelvin());
    round_trip(&samples::thermal_counts());
    round_trip(&samples::depth());
    round_trip(&samples::lidar());
    round_trip(&samples::thermal_cloud());
}

#[test]
fn hot_clusters_without_fire_or_view_round_trip() {
    let mut msg = samples::hot_clusters();
    msg.clusters.clear();
    msg.fire = None;
    msg.view = None;
    msg.n_hot = 0;
    round_trip(&msg);
}

#[test]
fn every_plan_state_round_trips() {
    for state in firefield_proto::msg::PlanState::ALL {
        let mut msg = samples::status();
        msg.state = state;
        round_trip(&msg);
    }
}

#[test]
fn occupancy_grid_stores_round_o_times_254() {
    let grid = samples::occupancy();
    assert_eq!(grid.encoding, GridEncoding::OccupancyU8);
    // 0, 0.5, 1, NaN, 0.25, 0, 0, 1, 0.1, 0.2, 0.3, 0.4
    assert_eq!(
        grid.occupancy_u8().unwrap(),
        &[0, 127, 254, 255, 64, 0, 0, 254, 25, 51, 76, 102]
    );
    let o = grid.occupancy_f32(1.0).unwrap();
    assert_eq!(o.len(), 12);
    assert_eq!(o[0], 0.0);
    assert_eq!(o[2], 1.0);
    assert_eq!(o[3], 1.0, "unknown maps to the caller's choice");
    assert!((o[1] - 0.5).abs() <= 0.5 / 254.0);
    assert!(grid.occupancy_f32(f32::NAN).unwrap()[3].is_nan());
    // Out-of-range values are clamped: above 1 is lethal, below 0 is free.
    let spec = samples::grid_spec();
    let clamped = Grid::occupancy_from_f32(
        samples::header(),
        spec,
        &[
            2.0,
            -1.0,
            f32::INFINITY,
            0.999,
            0.001,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ],
    )
    .unwrap();
    assert_eq!(
        &clamped.data[..5],
        &[OCCUPANCY_LETHAL, 0, OCCUPANCY_LETHAL, 254, 0]
    );
    assert_ne!(OCCUPANCY_LETHAL, OCCUPANCY_UNKNOWN);
}

#[test]
fn heat_flux_grid_is_f32_le_row_major() {
    let spec = samples::grid_spec();
    let values: Vec<f32> = (0..12).map(|i| i as f32 * 250.5).collect();
    let grid = samples::heat_flux();
    assert_eq!(grid.encoding, GridEncoding::F32Le);
    assert_eq!(grid.data.len(), 48);
    // Cell (row 1, col 2) is value index 1·width + 2, bytes 4·6 .. 4·7.
    let i = usize::try_from(spec.width).unwrap() + 2;
    assert_eq!(&grid.data[4 * i..4 * i + 4], &values[i].to_le_bytes());
    assert_eq!(grid.heat_flux_w_m2().unwrap(), values);
    assert_eq!(grid.spec(), spec);
    // The accessors refuse the other encoding.
    assert!(grid.occupancy_u8().is_err());
    assert!(samples::occupancy().heat_flux_w_m2().is_err());
}

#[test]
fn grid_constructors_refuse_wrong_value_counts_and_bad_specs() {
    let h = samples::header();
    let spec = samples::grid_spec();
    assert!(Grid::occupancy_from_f32(h.clone(), spec, &[0.0; 11]).is_err());
    assert!(Grid::heat_flux_from_f32(h.clone(), spec, &[0.0; 13]).is_err());
    assert!(Grid::occupancy_from_u8(h.clone(), spec, vec![0; 12]).is_ok());
    let mut nan = [0.0_f32; 12];
    nan[5] = f32::NAN;
    let err = Grid::heat_flux_from_f32(h.clone(), spec, &nan).unwrap_err();
    assert!(err.to_string().contains("heat_flux_w_m2[5]"), "{err}");
    let mut zero = spec;
    zero.resolution_m = 0.0;
    assert!(Grid::occupancy_from_f32(h.clone(), zero, &[0.0; 12]).is_err());
    let mut empty = spec;
    empty.width = 0;
    assert!(Grid::occupancy_from_f32(h, empty, &[]).is_err());
}

#[test]
fn sensor_accessors_decode_the_bulk_data() {
    let kelvin = samples::thermal_kelvin().kelvin().unwrap();
    assert_eq!(kelvin, vec![290.0, 330.0, 370.0, 410.0, 450.0, 490.0]);
    let counts = samples::thermal_counts().kelvin().unwrap();
    assert!((counts[0] - 293.1).abs() < 1e-3);
    assert!((counts[3] - 465.7).abs() < 1e-3);
    // A saturated pixel is still hot, not dropped.
    assert!((counts[5] - 6553.5).abs() < 1e-2);
    assert_eq!(
        samples::depth().depth_counts().unwrap(),
        vec![0, 1000, 1500, 2000, 65535, 1]
    );
    let lidar = samples::lidar();
    assert_eq!(lidar.point_step(), PointCloud::POINT_STEP_XYZ);
    assert_eq!(lidar.xyz().unwrap()[1], [1.5, 2.5, 0.75]);
    assert!(lidar.xyzt().is_err());
    let cloud = samples::thermal_cloud();
    assert_eq!(cloud.point_step(), PointCloud::POINT_STEP_XYZT);
    assert_eq!(cloud.xyzt().unwrap()[1], [3.1, 1.0, 0.5, 420.25]);
    assert_eq!(cloud.xyz().unwrap()[1], [3.1, 1.0, 0.5]);
    assert!(PointCloud::from_xyz(Header::default(), &[[f32::NAN, 0.0, 0.0]]).is_err());
}

#[test]
fn header_helpers_agree_with_the_fields() {
    let pose = samples::pose();
    assert_eq!(pose.header(), samples::header());
    assert_eq!(pose.frame_id(), "map");
    let t = pose.map_from_robot();
    assert_eq!(t.translation_m, [1.5, -2.25, 0.5]);
    assert!((t.rotation_xyzw[2] - (0.375_f64).sin()).abs() < 1e-12);
}

#[test]
fn a_lidar_scan_carries_its_sensor_origin_only_when_given() {
    let plain = samples::lidar();
    assert_eq!(plain.sensor_origin_m, None);
    let with = plain.clone().with_sensor_origin([1.0, 2.0, 0.55]).unwrap();
    round_trip(&with);
    assert_eq!(
        decode::<PointCloud>(&encode(&with).unwrap())
            .unwrap()
            .sensor_origin_m,
        Some([1.0, 2.0, 0.55])
    );
    // Without an origin the encoding has no such field: a scan encodes as it did before the
    // field existed, and a sender that never heard of it is understood.
    let bytes = encode(&plain).unwrap();
    let text = String::from_utf8_lossy(&bytes);
    assert!(!text.contains("sensor_origin_m"));
    assert!(encode(&with).unwrap().len() > bytes.len());
    assert!(
        plain
            .clone()
            .with_sensor_origin([f64::NAN, 0.0, 0.0])
            .is_err()
    );
    // A decoded origin that is not finite is refused, by name.
    let mut bad = with;
    bad.sensor_origin_m = Some([0.0, f64::INFINITY, 0.0]);
    let err = decode::<PointCloud>(&encode(&bad).unwrap()).unwrap_err();
    assert!(err.to_string().contains("sensor_origin_m[1]"), "{err}");
}
