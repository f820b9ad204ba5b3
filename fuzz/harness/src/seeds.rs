//! The seed corpus of every target, generated from the real encoders and writers so it never
//! drifts from the formats: files named `valid-*` must be accepted, files named `bad-*`
//! refused (`tests/corpus.rs` checks both, and that `fuzz/corpus/<target>/` holds them;
//! `cargo run -p firefield-fuzz-harness --example write_corpus` rewrites them).
//!
//! Valid seeds are small, so that a fuzzer mutating them crosses [`crate::TIGHT_LIMITS`].

use firefield_io::image::{Gray16, encode_png_u16};
use firefield_io::npy::encode_npy;
use firefield_io::ply::{PlyCloud, PlyFormat, Precision, encode_ply};
use firefield_proto::msg::{
    DepthImage, FieldConfig, Fire, FireSource, Fires, Goal, Grid, GridEncoding, GridSpec,
    GridUpdate, Header, HotCluster, HotClusters, Intrinsics, OperatorFire, OperatorFireAction,
    Path, PlanState, PointCloud, Pose, Status, Stop, ThermalEncoding, ThermalImage, ThermalView,
    Transform,
};
use firefield_proto::{bulk, encode};
use nalgebra::Point3;

/// One seed file: its name in the corpus directory and its bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Seed {
    /// `valid-*.cbor`, `bad-*.ply`, ...
    pub name: String,
    /// The file's bytes.
    pub bytes: Vec<u8>,
}

/// Whether a seed of this name must be accepted (`valid-*`), refused (`bad-*`), or either.
#[must_use]
pub fn expected(name: &str) -> Option<crate::Verdict> {
    if name.starts_with("valid-") {
        Some(crate::Verdict::Accepted)
    } else if name.starts_with("bad-") {
        Some(crate::Verdict::Refused)
    } else {
        None
    }
}

/// The seeds of target `name` (none for an unknown name).
#[must_use]
pub fn seeds(target: &str) -> Vec<Seed> {
    let mut out = Seeds(Vec::new());
    match target {
        "proto_pose" => proto_pose(&mut out),
        "proto_hot_clusters" => proto_hot_clusters(&mut out),
        "proto_fires" => proto_fires(&mut out),
        "proto_operator_fire" => proto_operator_fire(&mut out),
        "proto_grid" => proto_grid(&mut out),
        "proto_grid_update" => proto_grid_update(&mut out),
        "proto_goal" => proto_goal(&mut out),
        "proto_path" => proto_path(&mut out),
        "proto_status" => proto_status(&mut out),
        "proto_field_config" => proto_field_config(&mut out),
        "proto_stop" => proto_stop(&mut out),
        "proto_thermal_image" => proto_thermal_image(&mut out),
        "proto_depth_image" => proto_depth_image(&mut out),
        "proto_point_cloud" => proto_point_cloud(&mut out),
        "ply" => ply(&mut out),
        "npy" => npy(&mut out),
        "camera_info" => camera_info(&mut out),
        "png_u16" => png_u16(&mut out),
        "gateway_json" => gateway_json(&mut out),
        _ => {}
    }
    out.0
}

struct Seeds(Vec<Seed>);

impl Seeds {
    fn add(&mut self, name: &str, bytes: Vec<u8>) {
        self.0.push(Seed {
            name: name.to_owned(),
            bytes,
        });
    }

    /// A message as CBOR. Encoding a message cannot fail (serde to a `Vec`, no map keys
    /// other than strings); an empty file would only be a weaker seed.
    fn cbor<T: serde::Serialize>(&mut self, name: &str, msg: &T) {
        self.add(name, encode(msg).unwrap_or_default());
    }

    /// A valid message, cut short, and followed by a stray byte.
    fn cbor_damaged<T: serde::Serialize>(&mut self, stem: &str, msg: &T) {
        let bytes = encode(msg).unwrap_or_default();
        let half = bytes.get(..bytes.len() / 2).unwrap_or_default().to_vec();
        self.add(&format!("bad-{stem}-truncated.cbor"), half);
        let mut trailing = bytes;
        trailing.push(0x00);
        self.add(&format!("bad-{stem}-trailing-byte.cbor"), trailing);
    }
}

const STAMP_NS: u64 = 1_717_171_717_000_000_000;

fn header() -> Header {
    Header {
        stamp_ns: STAMP_NS,
        frame_id: "map".to_owned(),
        robot_id: "spot1".to_owned(),
    }
}

fn mount() -> Transform {
    Transform {
        translation_m: [0.3, 0.0, 0.5],
        rotation_xyzw: [-0.5, 0.5, -0.5, 0.5],
    }
}

fn intrinsics() -> Intrinsics {
    Intrinsics {
        fx: 400.0,
        fy: 401.5,
        cx: 1.5,
        cy: 1.0,
        distortion: [-0.1, 0.01, 0.001, -0.002, 0.0],
    }
}

fn proto_pose(out: &mut Seeds) {
    let pose = Pose::new(header(), 1.5, -2.25, 0.5, 0.75);
    out.cbor("valid-pose.cbor", &pose);
    out.cbor(
        "bad-pose-nan.cbor",
        &Pose {
            x_m: f64::NAN,
            ..pose.clone()
        },
    );
    out.cbor(
        "bad-pose-robot-id.cbor",
        &Pose {
            robot_id: "spot/1".to_owned(),
            ..pose.clone()
        },
    );
    out.cbor("bad-pose-is-a-goal.cbor", &goal());
    out.cbor_damaged("pose", &pose);
    out.add("bad-empty.cbor", Vec::new());
}

fn hot_clusters() -> HotClusters {
    let h = header();
    HotClusters {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        clusters: vec![
            HotCluster {
                id: 0,
                n_points: 12,
                centroid: [3.0, 1.0, 0.4],
                min: [2.7, 0.7, 0.0],
                max: [3.3, 1.3, 0.8],
                max_temperature_k: 465.5,
            },
            HotCluster {
                id: 1,
                n_points: 2,
                centroid: [6.0, -1.0, 0.1],
                min: [5.9, -1.1, 0.1],
                max: [6.1, -0.9, 0.1],
                max_temperature_k: 380.0,
            },
        ],
        fire: Some(0),
        n_hot: 15,
        view: Some(ThermalView {
            map_from_thermal: mount(),
            width: 8,
            height: 6,
            intrinsics: intrinsics(),
            max_range_m: 8.0,
        }),
    }
}

fn proto_hot_clusters(out: &mut Seeds) {
    let msg = hot_clusters();
    out.cbor("valid-hot-clusters.cbor", &msg);
    out.cbor(
        "valid-no-clusters.cbor",
        &HotClusters {
            clusters: Vec::new(),
            fire: None,
            view: None,
            ..msg.clone()
        },
    );
    out.cbor(
        "bad-fire-names-no-cluster.cbor",
        &HotClusters {
            fire: Some(9),
            ..msg.clone()
        },
    );
    let mut duplicate = msg.clone();
    if let Some(c) = duplicate.clusters.get_mut(1) {
        c.id = 0;
    }
    out.cbor("bad-duplicate-ids.cbor", &duplicate);
    out.cbor_damaged("hot-clusters", &msg);
}

fn fires() -> Fires {
    let h = header();
    Fires {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        fires: vec![
            Fire {
                id: 1,
                x_m: 3.0,
                y_m: 1.0,
                radius_m: 0.342,
                power_w: 78_500.0,
                source: FireSource::Observed,
                last_seen_ns: STAMP_NS - 1_000,
            },
            Fire {
                id: 2,
                x_m: -4.0,
                y_m: 2.0,
                radius_m: 0.5,
                power_w: 150_000.0,
                source: FireSource::Operator,
                last_seen_ns: STAMP_NS,
            },
        ],
        caution: 1.0,
        q_danger_w_m2: 2500.0,
    }
}

fn proto_fires(out: &mut Seeds) {
    let msg = fires();
    out.cbor("valid-fires.cbor", &msg);
    out.cbor(
        "bad-infinite-q-danger.cbor",
        &Fires {
            q_danger_w_m2: f64::INFINITY,
            ..msg.clone()
        },
    );
    out.cbor_damaged("fires", &msg);
}

fn proto_operator_fire(out: &mut Seeds) {
    let h = header();
    let add = OperatorFire {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        action: OperatorFireAction::Add {
            fire_id: None,
            x_m: -4.0,
            y_m: 2.0,
            power_w: 150_000.0,
        },
    };
    out.cbor("valid-add.cbor", &add);
    out.cbor(
        "valid-replace.cbor",
        &OperatorFire {
            action: OperatorFireAction::Add {
                fire_id: Some(3),
                x_m: 1.0,
                y_m: 2.0,
                power_w: 1.0,
            },
            ..add.clone()
        },
    );
    out.cbor(
        "valid-clear.cbor",
        &OperatorFire {
            action: OperatorFireAction::Clear { fire_id: 7 },
            ..add.clone()
        },
    );
    out.cbor(
        "bad-zero-power.cbor",
        &OperatorFire {
            action: OperatorFireAction::Add {
                fire_id: None,
                x_m: 0.0,
                y_m: 0.0,
                power_w: 0.0,
            },
            ..add.clone()
        },
    );
    out.cbor_damaged("add", &add);
}

fn spec(width: u32, height: u32) -> GridSpec {
    GridSpec {
        width,
        height,
        resolution_m: 0.1,
        origin_x_m: -10.0,
        origin_y_m: -10.0,
    }
}

fn proto_grid(out: &mut Seeds) {
    let occupancy = [0.0, 0.5, 1.0, f32::NAN, 0.25, 0.0];
    let flux: Vec<f32> = (0..6_u8).map(|i| f32::from(i) * 250.5).collect();
    let (Ok(occupancy), Ok(flux)) = (
        Grid::occupancy_from_f32(header(), spec(3, 2), &occupancy),
        Grid::heat_flux_from_f32(header(), spec(2, 3), &flux),
    ) else {
        return;
    };
    out.cbor("valid-occupancy.cbor", &occupancy);
    out.cbor("valid-heat-flux.cbor", &flux);
    out.cbor(
        "bad-data-shorter-than-dims.cbor",
        &Grid {
            width: 4,
            ..occupancy.clone()
        },
    );
    out.cbor(
        "bad-width-1e9.cbor",
        &Grid {
            width: 1_000_000_000,
            ..occupancy.clone()
        },
    );
    let mut nan = flux.clone();
    if let Some(cell) = nan.data.get_mut(..4) {
        cell.copy_from_slice(&f32::NAN.to_le_bytes());
    }
    out.cbor("bad-nan-heat-flux.cbor", &nan);
    out.cbor_damaged("occupancy", &occupancy);
}

fn proto_grid_update(out: &mut Seeds) {
    let h = header();
    let occupancy = GridUpdate {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        width: 4,
        height: 3,
        resolution_m: 0.1,
        origin_x_m: -10.0,
        origin_y_m: -10.0,
        encoding: GridEncoding::OccupancyU8,
        base_stamp_ns: STAMP_NS - 200_000_000,
        col: 1,
        row: 1,
        window_width: 3,
        window_height: 2,
        data: vec![0, 127, 254, 255, 3, 1],
    };
    let flux = GridUpdate {
        encoding: GridEncoding::F32Le,
        col: 2,
        row: 0,
        window_width: 2,
        window_height: 1,
        data: bulk::f32_to_le_bytes(&[250.5, 1.0e4]),
        ..occupancy.clone()
    };
    out.cbor("valid-occupancy-update.cbor", &occupancy);
    out.cbor("valid-heat-flux-update.cbor", &flux);
    out.cbor(
        "bad-window-past-the-edge.cbor",
        &GridUpdate {
            col: 2,
            ..occupancy.clone()
        },
    );
    out.cbor(
        "bad-window-overflows-u32.cbor",
        &GridUpdate {
            row: u32::MAX,
            ..occupancy.clone()
        },
    );
    out.cbor(
        "bad-window-data-short.cbor",
        &GridUpdate {
            data: vec![0; 5],
            ..occupancy.clone()
        },
    );
    out.cbor(
        "bad-window-1e9-cells.cbor",
        &GridUpdate {
            window_width: 1_000_000_000,
            ..occupancy.clone()
        },
    );
    let mut nan = flux.clone();
    if let Some(cell) = nan.data.get_mut(..4) {
        cell.copy_from_slice(&f32::NAN.to_le_bytes());
    }
    out.cbor("bad-nan-heat-flux-update.cbor", &nan);
    out.cbor_damaged("occupancy-update", &occupancy);
}

fn goal() -> Goal {
    let h = header();
    Goal {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        goal_id: "g-42".to_owned(),
        x_m: 8.0,
        y_m: -3.5,
    }
}

fn proto_goal(out: &mut Seeds) {
    let msg = goal();
    out.cbor("valid-goal.cbor", &msg);
    out.cbor(
        "bad-empty-goal-id.cbor",
        &Goal {
            goal_id: String::new(),
            ..msg.clone()
        },
    );
    out.cbor_damaged("goal", &msg);
}

fn proto_path(out: &mut Seeds) {
    let h = header();
    let msg = Path {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        goal_id: "g-42".to_owned(),
        poses: vec![[0.0, 0.0], [0.1, 0.1], [0.2, 0.1]],
        length_m: 0.2414,
        cost: 0.31,
        max_heat_flux_w_m2: 812.5,
        heat_dose_j_m2: 196.0,
    };
    out.cbor("valid-path.cbor", &msg);
    out.cbor(
        "bad-negative-length.cbor",
        &Path {
            length_m: -1.0,
            ..msg.clone()
        },
    );
    out.cbor_damaged("path", &msg);
}

fn proto_status(out: &mut Seeds) {
    let h = header();
    let msg = Status {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        goal_id: "g-42".to_owned(),
        state: PlanState::GoalInHazard,
        message: "goal cell receives 3.1 kW/m²".to_owned(),
    };
    out.cbor("valid-status.cbor", &msg);
    out.cbor(
        "bad-message-5000-chars.cbor",
        &Status {
            message: "x".repeat(5000),
            ..msg.clone()
        },
    );
    out.cbor_damaged("status", &msg);
}

fn proto_field_config(out: &mut Seeds) {
    let h = header();
    let msg = FieldConfig {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        caution: 1.0,
        beta: 10.0,
        h_robot_m: 0.3,
        robot_radius_m: 0.0,
    };
    out.cbor("valid-config.cbor", &msg);
    out.cbor(
        "bad-negative-beta.cbor",
        &FieldConfig {
            beta: -1.0,
            ..msg.clone()
        },
    );
    out.cbor_damaged("config", &msg);
}

fn proto_stop(out: &mut Seeds) {
    let h = header();
    let msg = Stop {
        stamp_ns: h.stamp_ns,
        frame_id: String::new(),
        robot_id: h.robot_id,
        reason: "operator pressed stop".to_owned(),
        goal_id: String::new(),
    };
    out.cbor("valid-stop.cbor", &msg);
    out.cbor(
        "valid-cancel.cbor",
        &Stop {
            goal_id: "g-42".to_owned(),
            ..msg.clone()
        },
    );
    out.cbor(
        "bad-goal-id-200-chars.cbor",
        &Stop {
            goal_id: "g".repeat(200),
            ..msg.clone()
        },
    );
    out.cbor_damaged("stop", &msg);
}

fn thermal() -> ThermalImage {
    let h = header();
    let kelvin: Vec<f32> = (0..6_u8).map(|i| 290.0 + f32::from(i) * 40.0).collect();
    ThermalImage {
        stamp_ns: h.stamp_ns,
        frame_id: "thermal_optical".to_owned(),
        robot_id: h.robot_id,
        width: 3,
        height: 2,
        encoding: ThermalEncoding::KelvinF32,
        scale_k_per_count: 1.0,
        data: bulk::f32_to_le_bytes(&kelvin),
        intrinsics: intrinsics(),
        robot_from_thermal: mount(),
        map_from_robot: Transform::from_translation_yaw([1.0, 2.0, 0.0], 0.3),
    }
}

fn proto_thermal_image(out: &mut Seeds) {
    let kelvin = thermal();
    let counts = ThermalImage {
        encoding: ThermalEncoding::CountsU16,
        scale_k_per_count: 0.1,
        data: bulk::u16_to_le_bytes(&[2931, 2932, 3731, 4657, 0, 65535]),
        ..kelvin.clone()
    };
    out.cbor("valid-kelvin.cbor", &kelvin);
    out.cbor("valid-counts.cbor", &counts);
    out.cbor(
        "bad-not-a-unit-quaternion.cbor",
        &ThermalImage {
            robot_from_thermal: Transform {
                translation_m: [0.0; 3],
                rotation_xyzw: [0.0, 0.0, 0.0, 2.0],
            },
            ..kelvin.clone()
        },
    );
    out.cbor(
        "bad-counts-as-kelvin.cbor",
        &ThermalImage {
            encoding: ThermalEncoding::KelvinF32,
            ..counts.clone()
        },
    );
    out.cbor_damaged("kelvin", &kelvin);
}

fn proto_depth_image(out: &mut Seeds) {
    let h = header();
    let msg = DepthImage {
        stamp_ns: h.stamp_ns,
        frame_id: "depth_optical".to_owned(),
        robot_id: h.robot_id,
        width: 2,
        height: 3,
        depth_scale_m: 0.001,
        data: bulk::u16_to_le_bytes(&[0, 1000, 1500, 2000, 65535, 1]),
        intrinsics: Intrinsics::pinhole(380.0, 380.0, 0.5, 1.0),
        thermal_from_depth: Transform {
            translation_m: [0.02, 0.0, 0.0],
            rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
        },
        robot_from_depth: mount(),
        map_from_robot: Transform::from_translation_yaw([1.0, 2.0, 0.0], 0.3),
    };
    out.cbor("valid-depth.cbor", &msg);
    out.cbor(
        "bad-zero-scale.cbor",
        &DepthImage {
            depth_scale_m: 0.0,
            ..msg.clone()
        },
    );
    out.cbor_damaged("depth", &msg);
}

fn proto_point_cloud(out: &mut Seeds) {
    let (Ok(lidar), Ok(thermal)) = (
        PointCloud::from_xyz(
            header(),
            &[[1.0, 2.0, 0.0], [1.5, 2.5, 0.75], [-3.0, 0.0, 1.0]],
        ),
        PointCloud::from_xyzt(header(), &[[3.0, 1.0, 0.4, 465.0], [3.1, 1.0, 0.5, 420.25]]),
    ) else {
        return;
    };
    out.cbor("valid-lidar.cbor", &lidar);
    out.cbor("valid-thermal-cloud.cbor", &thermal);
    out.cbor(
        "bad-1e8-points.cbor",
        &PointCloud {
            n_points: 100_000_000,
            ..lidar.clone()
        },
    );
    out.cbor(
        "bad-temperature-flag-without-data.cbor",
        &PointCloud {
            has_temperature: true,
            ..lidar.clone()
        },
    );
    out.cbor_damaged("lidar", &lidar);
}

fn ply(out: &mut Seeds) {
    let points = vec![
        Point3::new(1.0, 2.0, 0.0),
        Point3::new(-1.5, 0.25, 3.0),
        Point3::new(f64::NAN, 0.0, f64::INFINITY),
    ];
    let plain = PlyCloud::new(points.clone(), Precision::F32);
    let Ok(hot) = PlyCloud::with_temperature(points, vec![300.0, 465.5, 290.0], Precision::F64)
    else {
        return;
    };
    for (name, cloud, format) in [
        ("valid-ascii.ply", &plain, PlyFormat::Ascii),
        (
            "valid-le-temperature.ply",
            &hot,
            PlyFormat::BinaryLittleEndian,
        ),
        ("valid-be.ply", &plain, PlyFormat::BinaryBigEndian),
    ] {
        out.add(name, encode_ply(cloud, format).unwrap_or_default());
    }
    out.add(
        "valid-faces-first.ply",
        b"ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\n\
          element vertex 2\nproperty int x\nproperty uchar y\nproperty short z\n\
          property float temperature\nend_header\n3 0 1 1\n1 2 3 400\n-4 5 6 500.5\n"
            .to_vec(),
    );
    let mut truncated = encode_ply(&hot, PlyFormat::BinaryLittleEndian).unwrap_or_default();
    truncated.truncate(truncated.len().saturating_sub(5));
    out.add("bad-truncated.ply", truncated);
    out.add(
        "bad-huge-count.ply",
        b"ply\nformat binary_big_endian 1.0\nelement vertex 1000000000000000000\n\
          property double x\nproperty double y\nproperty double z\nend_header\n\0\0\0\0"
            .to_vec(),
    );
    out.add(
        "bad-list-coordinate.ply",
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty list uchar float x\n\
          property float y\nproperty float z\nend_header\n1 0 0 0\n"
            .to_vec(),
    );
    out.add("bad-not-ply.ply", b"PLY\nformat ascii 1.0\n".to_vec());
}

/// A `.npy` file of version 1.0 with the dict `header` and the raw `data`.
fn npy_file(header: &str, data: &[u8]) -> Vec<u8> {
    let mut dict = header.as_bytes().to_vec();
    dict.push(b'\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    // Seed headers are a few dozen bytes.
    out.extend_from_slice(&u16::try_from(dict.len()).unwrap_or(0).to_le_bytes());
    out.extend_from_slice(&dict);
    out.extend_from_slice(data);
    out
}

fn npy(out: &mut Seeds) {
    let f32s = [1.0_f32, -2.5, 3.25, 0.0, f32::NAN, 7.0];
    out.add(
        "valid-f4-2x3.npy",
        encode_npy(&[2, 3], &f32s).unwrap_or_default(),
    );
    out.add(
        "valid-u2-image.npy",
        encode_npy(&[2, 2], &[0_u16, 1000, 65535, 1]).unwrap_or_default(),
    );
    out.add(
        "valid-f8-scalar.npy",
        encode_npy::<f64>(&[], &[293.15]).unwrap_or_default(),
    );
    let be: Vec<u8> = [1.5_f64, -2.0]
        .iter()
        .flat_map(|v| v.to_be_bytes())
        .collect();
    out.add(
        "valid-big-endian-fortran.npy",
        npy_file(
            "{'descr': '>f8', 'fortran_order': True, 'shape': (2, 1), }",
            &be,
        ),
    );
    out.add(
        "valid-bool.npy",
        npy_file(
            "{'descr': '|b1', 'fortran_order': False, 'shape': (3,), }",
            &[1, 0, 1],
        ),
    );
    out.add(
        "bad-shape-overflow.npy",
        npy_file(
            "{'descr': '<f4', 'fortran_order': False, 'shape': (4294967296, 4294967296, 16), }",
            &[0; 16],
        ),
    );
    out.add(
        "bad-truncated-data.npy",
        npy_file(
            "{'descr': '<i8', 'fortran_order': False, 'shape': (3,), }",
            &[0; 16],
        ),
    );
    out.add(
        "bad-object.npy",
        npy_file(
            "{'descr': '|O', 'fortran_order': False, 'shape': (1,), }",
            &[0; 8],
        ),
    );
}

const CAMERA_INFO: &str = "image_width: 640\nimage_height: 512\ncamera_name: thermal\n\
camera_matrix:\n  rows: 3\n  cols: 3\n  data: [500, 0, 319.5, 0, 501.5, 255.5, 0, 0, 1]\n\
distortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  \
data: [-0.1, 0.01, 0.001, -0.001, 0]\n\
rectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n";

fn camera_info(out: &mut Seeds) {
    out.add("valid-plumb-bob.yaml", CAMERA_INFO.as_bytes().to_vec());
    out.add(
        "valid-rational-polynomial.yaml",
        CAMERA_INFO
            .replace("plumb_bob", "rational_polynomial")
            .replace("cols: 5", "cols: 8")
            .replace("-0.001, 0]", "-0.001, 0, 0, 0, 0]")
            .into_bytes(),
    );
    out.add(
        "valid-no-distortion.yaml",
        b"image_width: 4\nimage_height: 3\ncamera_matrix: {rows: 3, cols: 3, \
          data: [2.0, 0.0, 1.5, 0.0, 2.0, 1.0, 0.0, 0.0, 1.0]}\n"
            .to_vec(),
    );
    out.add(
        "bad-nan-focal.yaml",
        CAMERA_INFO.replacen("500", ".nan", 1).into_bytes(),
    );
    out.add(
        "bad-wrong-shape.yaml",
        CAMERA_INFO.replacen("rows: 3", "rows: 2", 1).into_bytes(),
    );
    out.add(
        "bad-fisheye.yaml",
        CAMERA_INFO.replace("plumb_bob", "equidistant").into_bytes(),
    );
    out.add("bad-not-yaml.yaml", b"image_width: [\n".to_vec());
}

fn png_u16(out: &mut Seeds) {
    let image = Gray16 {
        width: 3,
        height: 2,
        data: vec![0, 1000, 65535, 1, 2, 3],
    };
    let Ok(bytes) = encode_png_u16(&image) else {
        return;
    };
    out.add("valid-3x2.png", bytes.clone());
    let mut truncated = bytes.clone();
    truncated.truncate(bytes.len() / 2);
    out.add("bad-truncated.png", truncated);
    // IHDR (type at bytes 12..16, data 16..29, CRC 29..33) claiming 2^31 - 1 columns, with
    // its CRC fixed so that the size check, not the checksum, refuses it.
    let mut wide = bytes;
    if let Some(width) = wide.get_mut(16..20) {
        width.copy_from_slice(&0x7fff_ffff_u32.to_be_bytes());
    }
    let crc = crc32(wide.get(12..29).unwrap_or_default());
    if let Some(stored) = wide.get_mut(29..33) {
        stored.copy_from_slice(&crc.to_be_bytes());
    }
    out.add("bad-huge-width.png", wide);
}

/// The CRC-32 of PNG chunks (ISO 3309, reflected, polynomial 0xEDB88320).
fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = u32::MAX;
    for &byte in bytes {
        crc ^= u32::from(byte);
        for _ in 0..8 {
            crc = if crc & 1 == 1 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

/// Operator commands: each seed is its selector byte (`gateway::Surface`), then the JSON.
fn gateway_json(out: &mut Seeds) {
    use crate::gateway::Surface;
    use firefield_gateway::parse::Route;
    let mut add = |name: &str, surface: Surface, json: &str| {
        let mut bytes = vec![surface.selector()];
        bytes.extend_from_slice(json.as_bytes());
        out.add(name, bytes);
    };
    let (goal, config, fire, ws) = (
        Surface::Http(Route::Goal),
        Surface::Http(Route::Config),
        Surface::Http(Route::AddFire),
        Surface::WebSocket,
    );
    add("valid-goal.json", goal, r#"{"x_m": 4.5, "y_m": -2.25}"#);
    add(
        "valid-config.json",
        config,
        r#"{"caution": 1.5, "beta": 10, "robot_radius_m": 0.3}"#,
    );
    add("valid-config-empty.json", config, "{}");
    add(
        "valid-fire.json",
        fire,
        r#"{"x_m": 7, "y_m": 3, "power_w": 78500}"#,
    );
    add(
        "valid-ws-goal.json",
        ws,
        r#"{"type": "goal", "request_id": "r1", "x_m": 1, "y_m": 2}"#,
    );
    add(
        "valid-ws-subscribe.json",
        ws,
        r#"{"type": "subscribe", "grid_hz": 50}"#,
    );
    add(
        "valid-ws-fire-clear.json",
        ws,
        r#"{"type": "fire_clear", "fire_id": "2"}"#,
    );
    add("valid-ws-stop.json", ws, r#"{"type": "stop"}"#);
    add(
        "valid-ws-config.json",
        ws,
        r#"{"type": "config", "request_id": 3, "caution": 2}"#,
    );
    add(
        "valid-ws-fire-add.json",
        ws,
        r#"{"type": "fire_add", "x_m": 1, "y_m": 1, "power_w": 1e6}"#,
    );
    add("bad-goal-missing-y.json", goal, r#"{"x_m": 4.5}"#);
    add(
        "bad-goal-extra-field.json",
        goal,
        r#"{"x_m": 1, "y_m": 2, "z_m": 0}"#,
    );
    add("bad-goal-huge.json", goal, r#"{"x_m": 1e400, "y_m": 0}"#);
    add("bad-config-caution.json", config, r#"{"caution": 101}"#);
    add("bad-config-beta-text.json", config, r#"{"beta": "ten"}"#);
    add(
        "bad-fire-zero-power.json",
        fire,
        r#"{"x_m": 0, "y_m": 0, "power_w": 0}"#,
    );
    add(
        "bad-fire-truncated.json",
        fire,
        r#"{"x_m": 0, "y_m": 0, "pow"#,
    );
    add(
        "bad-ws-unknown-type.json",
        ws,
        r#"{"type": "fly", "request_id": "r9"}"#,
    );
    add(
        "bad-ws-fire-clear.json",
        ws,
        r#"{"type": "fire_clear", "fire_id": -1}"#,
    );
    add(
        "bad-ws-subscribe.json",
        ws,
        r#"{"type": "subscribe", "grid_hz": -1}"#,
    );
    add("bad-ws-not-json.json", ws, "goal 1 2");
}
