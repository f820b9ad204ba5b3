//! Decoding refuses what must not enter a service, with a message that names the problem.

use firefield_proto::msg::{Grid, HotClusters, OperatorFireAction, PointCloud};
use firefield_proto::{Limits, Message, ProtoError, Validate, decode, decode_with_limits, encode};

use crate::samples;

/// Encodes `msg` (encoding does not validate) and returns the decoder's refusal.
fn refusal<T: Message + std::fmt::Debug>(msg: &T) -> ProtoError {
    let bytes = encode(msg).unwrap();
    let err = decode::<T>(&bytes).expect_err("decode accepted an invalid message");
    assert_eq!(
        msg.validate().unwrap_err().to_string(),
        err.to_string(),
        "decode and validate disagree"
    );
    err
}

#[test]
fn nan_and_infinity_are_refused() {
    let mut pose = samples::pose();
    pose.x_m = f64::NAN;
    let err = refusal(&pose);
    assert!(
        matches!(&err, ProtoError::NotFinite { field, .. } if field == "x_m"),
        "{err}"
    );
    assert_eq!(err.to_string(), "x_m is NaN, expected a finite number");

    let mut goal = samples::goal();
    goal.y_m = f64::INFINITY;
    assert!(matches!(refusal(&goal), ProtoError::NotFinite { .. }));

    let mut clusters = samples::hot_clusters();
    clusters.clusters[1].max[2] = f64::NEG_INFINITY;
    assert_eq!(
        refusal(&clusters).to_string(),
        "clusters[1].max[2] is -inf, expected a finite number"
    );

    let mut path = samples::path();
    path.poses[2][1] = f64::NAN;
    assert!(refusal(&path).to_string().starts_with("poses[2][1] is NaN"));

    let mut clusters = samples::hot_clusters();
    if let Some(view) = clusters.view.as_mut() {
        view.intrinsics.fx = f64::NAN;
    }
    assert!(
        refusal(&clusters)
            .to_string()
            .starts_with("view.intrinsics.fx is NaN")
    );
}

#[test]
fn nan_inside_bulk_data_is_refused() {
    let mut grid = samples::heat_flux();
    grid.data[8..12].copy_from_slice(&f32::NAN.to_le_bytes());
    let err = refusal(&grid);
    assert!(err.to_string().starts_with("data[2] is NaN"), "{err}");
    assert!(grid.heat_flux_w_m2().is_err());

    let mut image = samples::thermal_kelvin();
    image.data[0..4].copy_from_slice(&f32::INFINITY.to_le_bytes());
    assert!(matches!(refusal(&image), ProtoError::NotFinite { .. }));
    assert!(image.kelvin().is_err());

    let mut cloud = samples::thermal_cloud();
    cloud.data[28..32].copy_from_slice(&f32::NAN.to_le_bytes());
    assert!(refusal(&cloud).to_string().starts_with("data[7] is NaN"));
}

fn occupancy_200() -> Grid {
    let mut spec = samples::grid_spec();
    spec.width = 200;
    spec.height = 200;
    Grid::occupancy_from_f32(samples::header(), spec, &vec![0.0; 40_000]).unwrap()
}

#[test]
fn wrong_data_length_is_refused_with_a_clear_message() {
    let mut grid = occupancy_200();
    grid.validate().unwrap();
    grid.data.truncate(1000);
    let err = refusal(&grid);
    assert_eq!(
        err.to_string(),
        "grid data is 1000 bytes, expected 40000 for 200 × 200 occupancy_u8"
    );
    assert_eq!(grid.occupancy_u8().unwrap_err(), err);
    assert_eq!(grid.occupancy_f32(0.0).unwrap_err(), err);

    let mut flux = samples::heat_flux();
    flux.data.push(0);
    assert_eq!(
        refusal(&flux).to_string(),
        "grid data is 49 bytes, expected 48 for 4 × 3 f32_le"
    );
    // Claiming another encoding for the same bytes is a length mismatch, too.
    flux.data.pop();
    flux.encoding = firefield_proto::msg::GridEncoding::OccupancyU8;
    assert!(matches!(refusal(&flux), ProtoError::DataLength { .. }));

    let mut image = samples::thermal_counts();
    image.width = 4;
    assert_eq!(
        refusal(&image).to_string(),
        "thermal image data is 12 bytes, expected 16 for 4 × 2 counts_u16"
    );

    let mut depth = samples::depth();
    depth.data.pop();
    assert!(matches!(refusal(&depth), ProtoError::DataLength { .. }));

    let mut cloud = samples::lidar();
    cloud.n_points = 4;
    assert_eq!(
        refusal(&cloud).to_string(),
        "point cloud data is 36 bytes, expected 48 for 4 points × 12 bytes (x y z f32_le)"
    );
    let mut cloud = samples::lidar();
    cloud.has_temperature = true;
    assert!(matches!(refusal(&cloud), ProtoError::DataLength { .. }));
}

#[test]
fn grid_update_windows_must_fit_the_grid_and_their_data() {
    let update = samples::occupancy_update();
    update.validate().unwrap();
    samples::heat_flux_update().validate().unwrap();
    // Outside the 4 × 3 grid, by its corner or by its size (with sums that overflow u32).
    for (col, row, w, h) in [
        (3, 1, 2, 1),
        (1, 3, 2, 1),
        (0, 0, 5, 1),
        (u32::MAX, 0, 2, 1),
        (0, u32::MAX, 2, 1),
    ] {
        let mut bad = update.clone();
        (bad.col, bad.row, bad.window_width, bad.window_height) = (col, row, w, h);
        bad.data = vec![0; (w * h) as usize];
        let err = refusal(&bad);
        assert!(err.to_string().contains("outside the 4 × 3 grid"), "{err}");
    }
    let mut empty = update.clone();
    empty.window_width = 0;
    empty.data.clear();
    assert!(matches!(refusal(&empty), ProtoError::Dimensions { .. }));
    // A window of 2^40 cells: refused on its dimensions, before any data is looked at.
    let mut huge = update.clone();
    (huge.window_width, huge.window_height) = (1 << 20, 1 << 20);
    assert!(matches!(refusal(&huge), ProtoError::Dimensions { .. }));
    let mut short = update.clone();
    short.data.pop();
    assert_eq!(
        refusal(&short).to_string(),
        "grid update data is 1 bytes, expected 2 for 2 × 1 occupancy_u8"
    );
    let mut nan = samples::heat_flux_update();
    nan.data = f32::NAN.to_le_bytes().to_vec();
    assert!(matches!(refusal(&nan), ProtoError::NotFinite { .. }));
    let mut grid = update.clone();
    grid.width = 1 << 20;
    grid.height = 1 << 20;
    assert!(matches!(refusal(&grid), ProtoError::Dimensions { .. }));
    let mut origin = update;
    origin.origin_x_m = f64::INFINITY;
    assert!(matches!(refusal(&origin), ProtoError::NotFinite { .. }));
}

#[test]
fn huge_or_empty_dimensions_are_refused_before_the_data() {
    let mut grid = samples::occupancy();
    grid.width = 1 << 20;
    grid.height = 1 << 20;
    let err = refusal(&grid);
    assert!(matches!(err, ProtoError::Dimensions { .. }), "{err}");
    assert!(err.to_string().contains("over the limit"), "{err}");

    grid.width = u32::MAX;
    grid.height = u32::MAX;
    assert!(matches!(refusal(&grid), ProtoError::Dimensions { .. }));

    let mut grid = samples::occupancy();
    grid.height = 0;
    grid.data.clear();
    assert!(refusal(&grid).to_string().contains("non-zero"));

    let mut image = samples::thermal_kelvin();
    image.width = 1 << 16;
    image.height = 1 << 16;
    assert!(matches!(refusal(&image), ProtoError::Dimensions { .. }));

    let mut cloud = samples::lidar();
    cloud.n_points = 50_000_001;
    assert!(matches!(refusal(&cloud), ProtoError::OverLimit { .. }));

    let mut grid = samples::occupancy();
    grid.resolution_m = -0.1;
    assert!(matches!(refusal(&grid), ProtoError::OutOfRange { .. }));
}

#[test]
fn limits_are_configurable() {
    let grid = occupancy_200();
    let bytes = encode(&grid).unwrap();
    let small = Limits {
        max_cells: 10_000,
        ..Limits::DEFAULT
    };
    assert!(matches!(
        decode_with_limits::<Grid>(&bytes, &small),
        Err(ProtoError::Dimensions { .. })
    ));
    assert!(grid.occupancy_u8_with(&small).is_err());
    assert!(grid.occupancy_u8().is_ok());

    let tiny = Limits {
        max_message_bytes: 1000,
        ..Limits::DEFAULT
    };
    assert_eq!(
        decode_with_limits::<Grid>(&bytes, &tiny).unwrap_err(),
        ProtoError::TooLarge {
            size: bytes.len(),
            limit: 1000
        }
    );
    assert!(decode_with_limits::<Grid>(&bytes, &Limits::default()).is_ok());

    let few = Limits {
        max_items: 1,
        ..Limits::DEFAULT
    };
    assert!(matches!(
        decode_with_limits::<HotClusters>(&encode(&samples::hot_clusters()).unwrap(), &few),
        Err(ProtoError::OverLimit { .. })
    ));
    let cloud = samples::lidar();
    let points = Limits {
        max_points: 2,
        ..Limits::DEFAULT
    };
    assert!(cloud.validate_with(&points).is_err());
    assert!(cloud.xyz_with(&points).is_err());
}

#[test]
fn bad_robot_ids_are_refused() {
    for bad in ["spot/1", "*", "spot1/**", "", "spot$1", "spot 1", "robot?"] {
        let mut pose = samples::pose();
        pose.robot_id = bad.to_owned();
        assert!(
            matches!(refusal(&pose), ProtoError::InvalidRobotId { .. }),
            "{bad:?}"
        );
    }
}

#[test]
fn quaternions_must_be_unit() {
    let mut depth = samples::depth();
    depth.thermal_from_depth.rotation_xyzw = [0.0, 0.0, 0.0, 1.01];
    let err = refusal(&depth);
    assert!(
        matches!(&err, ProtoError::NotNormalised { field, .. } if field == "thermal_from_depth.rotation_xyzw"),
        "{err}"
    );
    depth.thermal_from_depth.rotation_xyzw = [0.0, 0.0, 0.0, 1.0009];
    depth.validate().unwrap();
    depth.thermal_from_depth.rotation_xyzw = [0.0; 4];
    assert!(matches!(refusal(&depth), ProtoError::NotNormalised { .. }));

    let mut clusters = samples::hot_clusters();
    if let Some(view) = clusters.view.as_mut() {
        view.map_from_thermal.rotation_xyzw = [1.0, 1.0, 0.0, 0.0];
    }
    assert!(matches!(
        refusal(&clusters),
        ProtoError::NotNormalised { .. }
    ));
}

#[test]
fn ids_and_text_are_bounded() {
    let mut goal = samples::goal();
    goal.goal_id = "g".repeat(128);
    goal.validate().unwrap();
    goal.goal_id = "g".repeat(129);
    assert_eq!(
        refusal(&goal).to_string(),
        "goal_id has 129 characters, over the limit of 128"
    );
    goal.goal_id = String::new();
    assert!(matches!(refusal(&goal), ProtoError::Invalid { .. }));
    // 128 two-byte characters are 128 characters, not 256.
    goal.goal_id = "é".repeat(128);
    goal.validate().unwrap();

    let mut pose = samples::pose();
    pose.frame_id = "f".repeat(129);
    assert!(matches!(refusal(&pose), ProtoError::OverLimit { .. }));

    let mut status = samples::status();
    status.goal_id = String::new();
    status.validate().unwrap();
    status.message = "x".repeat(4097);
    assert!(matches!(refusal(&status), ProtoError::OverLimit { .. }));

    let mut stop = samples::stop();
    stop.reason = "x".repeat(5000);
    assert!(matches!(refusal(&stop), ProtoError::OverLimit { .. }));
}

#[test]
fn cluster_and_fire_lists_are_consistent() {
    let mut clusters = samples::hot_clusters();
    clusters.fire = Some(9);
    assert_eq!(refusal(&clusters).to_string(), "fire: no cluster has id 9");

    let mut clusters = samples::hot_clusters();
    clusters.clusters[1].id = 0;
    assert!(
        refusal(&clusters)
            .to_string()
            .contains("id 0 appears more than once")
    );

    let mut clusters = samples::hot_clusters();
    clusters.clusters[0].min[0] = 4.0;
    assert!(
        refusal(&clusters)
            .to_string()
            .starts_with("clusters[0].min[0]")
    );

    let mut clusters = samples::hot_clusters();
    clusters.clusters[0].n_points = 0;
    assert!(matches!(refusal(&clusters), ProtoError::Invalid { .. }));

    let mut fires = samples::fires();
    fires.fires[1].id = 1;
    assert!(matches!(refusal(&fires), ProtoError::Invalid { .. }));

    let mut fires = samples::fires();
    fires.fires[0].power_w = -1.0;
    assert_eq!(
        refusal(&fires).to_string(),
        "fires[0].power_w is -1, expected a value ≥ 0"
    );

    let mut fires = samples::fires();
    fires.q_danger_w_m2 = 0.0;
    assert!(matches!(refusal(&fires), ProtoError::OutOfRange { .. }));
}

#[test]
fn physical_parameters_must_make_sense() {
    let mut config = samples::field_config();
    config.beta = -1.0;
    assert!(matches!(refusal(&config), ProtoError::OutOfRange { .. }));
    let mut config = samples::field_config();
    config.robot_radius_m = f64::NAN;
    assert!(matches!(refusal(&config), ProtoError::NotFinite { .. }));

    let mut add = samples::operator_add();
    add.action = OperatorFireAction::Add {
        fire_id: Some(2),
        x_m: 1.0,
        y_m: 1.0,
        power_w: 0.0,
    };
    assert!(matches!(refusal(&add), ProtoError::OutOfRange { .. }));

    let mut path = samples::path();
    path.heat_dose_j_m2 = -5.0;
    assert!(matches!(refusal(&path), ProtoError::OutOfRange { .. }));

    let mut image = samples::thermal_counts();
    image.scale_k_per_count = 0.0;
    assert!(matches!(refusal(&image), ProtoError::OutOfRange { .. }));

    let mut depth = samples::depth();
    depth.intrinsics.fy = -380.0;
    assert!(
        refusal(&depth)
            .to_string()
            .starts_with("intrinsics.fy is -380")
    );

    let mut clusters = samples::hot_clusters();
    if let Some(view) = clusters.view.as_mut() {
        view.max_range_m = 0.0;
    }
    assert!(matches!(refusal(&clusters), ProtoError::OutOfRange { .. }));
}

#[test]
fn empty_messages_are_fine() {
    let cloud = PointCloud::from_xyz(samples::header(), &[]).unwrap();
    let back: PointCloud = decode(&encode(&cloud).unwrap()).unwrap();
    assert_eq!(back.n_points, 0);
    let mut fires = samples::fires();
    fires.fires.clear();
    fires.validate().unwrap();
}
