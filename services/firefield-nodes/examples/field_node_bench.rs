//! The field node's update time on a 2000 × 2000 map (200 m at 0.1 m, flat ground with walls,
//! three operator fires): one LiDAR scan (a 3 m wall 30 m from the robot) and one fire moved,
//! each the median of `runs` updates (`cargo run --release -p firefield-nodes --example
//! field_node_bench [runs]`). An update is the node's whole step: the field, the wire grids and
//! the comparison with the last ones.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Instant;

use firefield_core::field::FieldParams;
use firefield_core::grid::GridSpec;
use firefield_core::rng::SplitMix64;
use firefield_nodes::field::{FieldInput, FieldNode};
use firefield_proto::RobotId;
use firefield_proto::msg::{Header, OperatorFire, OperatorFireAction, PointCloud};

fn median(mut ms: Vec<f64>) -> f64 {
    ms.sort_by(f64::total_cmp);
    ms[ms.len() / 2]
}

fn operator_fire(
    stamp_ns: u64,
    fire_id: Option<u32>,
    x_m: f64,
    y_m: f64,
    power_w: f64,
) -> OperatorFire {
    let h = Header::map(stamp_ns, &RobotId::new("spot1").unwrap());
    OperatorFire {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        action: OperatorFireAction::Add {
            fire_id,
            x_m,
            y_m,
            power_w,
        },
    }
}

#[allow(clippy::too_many_lines)] // One scenario, timed step by step.
fn main() {
    let runs: usize = std::env::args()
        .nth(1)
        .map_or(9, |a| a.parse().expect("runs is a count"));
    let robot = RobotId::new("spot1").unwrap();
    let spec = GridSpec::square(200.0, 0.1, None).unwrap();
    let mut rng = SplitMix64::new(6);
    let ground = firefield_core::workload::walled_ground(spec, 200.0, &mut rng);
    // The ground as one LiDAR scan: each cell's height at its centre.
    let points: Vec<[f32; 3]> = ground
        .heights_m()
        .iter()
        .enumerate()
        .filter(|(_, h)| h.is_finite())
        .map(|(i, &h)| {
            let (row, col) = spec.cell(i);
            let (x, _) = spec.centre((0, col));
            let (_, y) = spec.centre((row, 0));
            [x as f32, y as f32, h]
        })
        .collect();
    let mut node = FieldNode::new(robot.clone(), spec, FieldParams::default());
    let mut stamp = 1_u64;
    let scan = PointCloud::from_xyz(Header::map(stamp, &robot), &points).unwrap();
    let t = Instant::now();
    node.step(&FieldInput::Lidar(scan)).unwrap();
    println!(
        "first update (full map): {:.1} ms",
        t.elapsed().as_secs_f64() * 1e3
    );
    let mut ids = Vec::new();
    for (x, y, p) in [
        (10.0, 5.0, 78_500.0),
        (-30.0, 40.0, 200_000.0),
        (60.0, -50.0, 50_000.0),
    ] {
        stamp += 1;
        node.step(&FieldInput::OperatorFire(operator_fire(
            stamp, None, x, y, p,
        )))
        .unwrap();
        ids.push(node.fire_map().fires().last().unwrap().id);
    }

    // The same walls into the field alone (no wire grids): what the field itself costs.
    let fires = node.fire_map().active();
    let mut field_alone = firefield_core::incremental::IncrementalField::new(
        ground.clone(),
        (0.0, 0.0),
        &fires,
        FieldParams::default(),
        firefield_core::field::LineOfSight::Linear,
    );
    let mut walls = Vec::new();
    let mut scan_ms = Vec::new();
    for k in 0..runs {
        stamp += 1;
        // A new 3 m wall each time (the same one twice would change nothing).
        let y0 = -20.0 - 0.5 * k as f64;
        let wall: Vec<[f32; 3]> = (0..600)
            .map(|_| {
                [
                    rng.range(30.0, 33.0) as f32,
                    rng.range(y0, y0 + 0.1) as f32,
                    rng.range(0.6, 1.5) as f32,
                ]
            })
            .collect();
        walls.push(wall.clone());
        let scan = PointCloud::from_xyz(Header::map(stamp, &robot), &wall).unwrap();
        let t = Instant::now();
        let out = node.step(&FieldInput::Lidar(scan)).unwrap();
        scan_ms.push(t.elapsed().as_secs_f64() * 1e3);
        assert!(out.occupancy.is_some(), "the wall changes the occupancy");
    }
    let mut alone_ms = Vec::new();
    for wall in &walls {
        let points: Vec<nalgebra::Point3<f64>> = wall
            .iter()
            .map(|p| nalgebra::Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
            .collect();
        let t = Instant::now();
        field_alone.insert_scan(&points);
        alone_ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let mut fire_ms = Vec::new();
    for k in 0..runs {
        stamp += 1;
        let old = ids[0];
        let x = 12.0 + 0.7 * k as f64;
        let t = Instant::now();
        node.step(&FieldInput::OperatorFire(operator_fire(
            stamp,
            Some(old),
            x,
            6.0,
            78_500.0,
        )))
        .unwrap();
        fire_ms.push(t.elapsed().as_secs_f64() * 1e3);
        ids[0] = node.fire_map().fires().last().unwrap().id;
    }
    println!(
        "field node, 2000×2000, one LiDAR scan: median {:.1} ms over {runs}",
        median(scan_ms)
    );
    println!(
        "of which the incremental field alone: median {:.1} ms",
        median(alone_ms)
    );
    println!(
        "field node, 2000×2000, one fire moved: median {:.1} ms over {runs}",
        median(fire_ms)
    );
}
