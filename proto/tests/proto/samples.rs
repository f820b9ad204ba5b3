//! One valid instance of every message, and a macro to run code over every message type.

use firefield_proto::RobotId;
use firefield_proto::msg::{
    DepthImage, FieldConfig, Fire, FireSource, Fires, Goal, Grid, GridSpec, GridUpdate, Header,
    HotCluster, HotClusters, Intrinsics, OperatorFire, OperatorFireAction, Path, PlanState,
    PointCloud, Pose, Status, Stop, ThermalEncoding, ThermalImage, ThermalView, Transform,
};

pub const STAMP_NS: u64 = 1_717_171_717_123_456_789;

pub fn spot() -> RobotId {
    RobotId::new("spot1").unwrap()
}

pub fn header() -> Header {
    Header::map(STAMP_NS, &spot())
}

pub fn mount() -> Transform {
    // 90° about x: a camera looking forward on a z-up body (approximately normalised).
    Transform {
        translation_m: [0.3, 0.0, 0.5],
        rotation_xyzw: [-0.5, 0.5, -0.5, 0.5],
    }
}

pub fn intrinsics() -> Intrinsics {
    Intrinsics {
        fx: 400.0,
        fy: 401.5,
        cx: 319.5,
        cy: 255.5,
        distortion: [-0.1, 0.01, 0.001, -0.002, 0.0],
    }
}

pub fn pose() -> Pose {
    Pose::new(header(), 1.5, -2.25, 0.5, 0.75)
}

pub fn hot_clusters() -> HotClusters {
    HotClusters {
        stamp_ns: STAMP_NS,
        frame_id: "map".into(),
        robot_id: "spot1".into(),
        clusters: vec![
            HotCluster {
                id: 0,
                n_points: 120,
                centroid: [3.0, 1.0, 0.4],
                min: [2.7, 0.7, 0.0],
                max: [3.3, 1.3, 0.8],
                max_temperature_k: 465.65,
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
        n_hot: 125,
        view: Some(ThermalView {
            map_from_thermal: mount(),
            width: 640,
            height: 512,
            intrinsics: intrinsics(),
            max_range_m: 8.0,
        }),
    }
}

pub fn fires() -> Fires {
    Fires {
        stamp_ns: STAMP_NS,
        frame_id: "map".into(),
        robot_id: "spot1".into(),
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

pub fn operator_add() -> OperatorFire {
    OperatorFire {
        stamp_ns: STAMP_NS,
        frame_id: "map".into(),
        robot_id: "spot1".into(),
        action: OperatorFireAction::Add {
            fire_id: None,
            x_m: -4.0,
            y_m: 2.0,
            power_w: 150_000.0,
        },
    }
}

pub fn operator_clear() -> OperatorFire {
    OperatorFire {
        action: OperatorFireAction::Clear { fire_id: 7 },
        ..operator_add()
    }
}

pub fn grid_spec() -> GridSpec {
    GridSpec {
        width: 4,
        height: 3,
        resolution_m: 0.1,
        origin_x_m: -10.0,
        origin_y_m: -10.0,
    }
}

pub fn occupancy() -> Grid {
    let values = [
        0.0,
        0.5,
        1.0,
        f32::NAN,
        0.25,
        0.0,
        0.0,
        1.0,
        0.1,
        0.2,
        0.3,
        0.4,
    ];
    Grid::occupancy_from_f32(header(), grid_spec(), &values).unwrap()
}

pub fn heat_flux() -> Grid {
    let values: Vec<f32> = (0..12).map(|i| i as f32 * 250.5).collect();
    Grid::heat_flux_from_f32(header(), grid_spec(), &values).unwrap()
}

/// The window of columns 1..3 of rows 1..2 of [`occupancy`], on top of the grid stamped one
/// second earlier.
pub fn occupancy_update() -> GridUpdate {
    let h = header();
    let spec = grid_spec();
    GridUpdate {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        width: spec.width,
        height: spec.height,
        resolution_m: spec.resolution_m,
        origin_x_m: spec.origin_x_m,
        origin_y_m: spec.origin_y_m,
        encoding: firefield_proto::msg::GridEncoding::OccupancyU8,
        base_stamp_ns: STAMP_NS - 1_000_000_000,
        col: 1,
        row: 1,
        window_width: 2,
        window_height: 1,
        data: vec![0, 254],
    }
}

/// One cell (row 2, column 3) of [`heat_flux`].
pub fn heat_flux_update() -> GridUpdate {
    GridUpdate {
        encoding: firefield_proto::msg::GridEncoding::F32Le,
        col: 3,
        row: 2,
        window_width: 1,
        window_height: 1,
        data: 1250.5_f32.to_le_bytes().to_vec(),
        ..occupancy_update()
    }
}

pub fn goal() -> Goal {
    Goal {
        stamp_ns: STAMP_NS,
        frame_id: "map".into(),
        robot_id: "spot1".into(),
        goal_id: "g-42".into(),
        x_m: 8.0,
        y_m: -3.5,
    }
}

pub fn path() -> Path {
    Path {
        stamp_ns: STAMP_NS,
        frame_id: "map".into(),
        robot_id: "spot1".into(),
        goal_id: "g-42".into(),
        poses: vec![[0.0, 0.0], [0.1, 0.1], [0.2, 0.1]],
        length_m: 0.2414,
        cost: 0.31,
        max_heat_flux_w_m2: 812.5,
        heat_dose_j_m2: 196.0,
    }
}

pub fn status() -> Status {
    Status {
        stamp_ns: STAMP_NS,
        frame_id: "map".into(),
        robot_id: "spot1".into(),
        goal_id: "g-42".into(),
        state: PlanState::GoalInHazard,
        message: "goal cell receives 3.1 kW/m²".into(),
    }
}

pub fn field_config() -> FieldConfig {
    FieldConfig {
        stamp_ns: STAMP_NS,
        frame_id: "map".into(),
        robot_id: "spot1".into(),
        caution: 1.0,
        beta: 10.0,
        h_robot_m: 0.3,
        robot_radius_m: 0.0,
    }
}

pub fn stop() -> Stop {
    Stop {
        stamp_ns: STAMP_NS,
        frame_id: String::new(),
        robot_id: "spot1".into(),
        reason: "operator pressed stop".into(),
        goal_id: String::new(),
    }
}

pub fn thermal_kelvin() -> ThermalImage {
    let kelvin: Vec<f32> = (0..6).map(|i| 290.0 + i as f32 * 40.0).collect();
    ThermalImage {
        stamp_ns: STAMP_NS,
        frame_id: "thermal_optical".into(),
        robot_id: "spot1".into(),
        width: 3,
        height: 2,
        encoding: ThermalEncoding::KelvinF32,
        scale_k_per_count: 1.0,
        data: firefield_proto::bulk::f32_to_le_bytes(&kelvin),
        intrinsics: intrinsics(),
        robot_from_thermal: mount(),
        map_from_robot: Transform::from_translation_yaw([1.0, 2.0, 0.0], 0.3),
    }
}

pub fn thermal_counts() -> ThermalImage {
    let counts: Vec<u16> = vec![2931, 2932, 3731, 4657, 0, 65535];
    ThermalImage {
        encoding: ThermalEncoding::CountsU16,
        scale_k_per_count: 0.1,
        data: firefield_proto::bulk::u16_to_le_bytes(&counts),
        ..thermal_kelvin()
    }
}

pub fn depth() -> DepthImage {
    let mm: Vec<u16> = vec![0, 1000, 1500, 2000, 65535, 1];
    DepthImage {
        stamp_ns: STAMP_NS,
        frame_id: "depth_optical".into(),
        robot_id: "spot1".into(),
        width: 2,
        height: 3,
        depth_scale_m: 0.001,
        data: firefield_proto::bulk::u16_to_le_bytes(&mm),
        intrinsics: Intrinsics::pinhole(380.0, 380.0, 0.5, 1.0),
        thermal_from_depth: Transform {
            translation_m: [0.02, 0.0, 0.0],
            rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
        },
        robot_from_depth: mount(),
        map_from_robot: Transform::from_translation_yaw([1.0, 2.0, 0.0], 0.3),
    }
}

pub fn lidar() -> PointCloud {
    PointCloud::from_xyz(
        header(),
        &[[1.0, 2.0, 0.0], [1.5, 2.5, 0.75], [-3.0, 0.0, 1.0]],
    )
    .unwrap()
}

pub fn thermal_cloud() -> PointCloud {
    PointCloud::from_xyzt(header(), &[[3.0, 1.0, 0.4, 465.0], [3.1, 1.0, 0.5, 420.25]]).unwrap()
}

/// Runs `$body` with `$T` bound to every message type in turn.
macro_rules! for_each_message_type {
    ($T:ident => $body:block) => {{
        use firefield_proto::msg::*;
        {
            type $T = Pose;
            $body
        }
        {
            type $T = HotClusters;
            $body
        }
        {
            type $T = Fires;
            $body
        }
        {
            type $T = OperatorFire;
            $body
        }
        {
            type $T = Grid;
            $body
        }
        {
            type $T = GridUpdate;
            $body
        }
        {
            type $T = Goal;
            $body
        }
        {
            type $T = Path;
            $body
        }
        {
            type $T = Status;
            $body
        }
        {
            type $T = FieldConfig;
            $body
        }
        {
            type $T = Stop;
            $body
        }
        {
            type $T = ThermalImage;
            $body
        }
        {
            type $T = DepthImage;
            $body
        }
        {
            type $T = PointCloud;
            $body
        }
    }};
}
pub(crate) use for_each_message_type;

/// The encoding of one valid sample of every message.
pub fn all_encoded() -> Vec<Vec<u8>> {
    use firefield_proto::encode;
    vec![
        encode(&pose()).unwrap(),
        encode(&hot_clusters()).unwrap(),
        encode(&fires()).unwrap(),
        encode(&operator_add()).unwrap(),
        encode(&operator_clear()).unwrap(),
        encode(&occupancy()).unwrap(),
        encode(&heat_flux()).unwrap(),
        encode(&occupancy_update()).unwrap(),
        encode(&heat_flux_update()).unwrap(),
        encode(&goal()).unwrap(),
        encode(&path()).unwrap(),
        encode(&status()).unwrap(),
        encode(&field_config()).unwrap(),
        encode(&stop()).unwrap(),
        encode(&thermal_kelvin()).unwrap(),
        encode(&thermal_counts()).unwrap(),
        encode(&depth()).unwrap(),
        encode(&lidar()).unwrap(),
        encode(&thermal_cloud()).unwrap(),
    ]
}
