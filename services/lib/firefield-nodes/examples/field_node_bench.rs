//! The field node's update time on a 2000 × 2000 map (200 m at 0.1 m, flat ground with walls,
//! three operator fires, the services' local ground): one LiDAR scan (a new 3 m wall 30 m from
//! the map's centre, seen from 1.5 m with the LiDAR's origin) and one fire moved,
//! each the median of `runs` updates (`cargo run --release -p firefield-nodes --example
//! field_node_bench [runs]`). An update is the node's whole step: the field, and the wire grids
//! patched where the field changed. "What goes on the wire" adds what the field service does
//! with the step's outputs before the bus: the update of each changed window, built from the
//! window alone (the full grid, the late joiner's answer, is encoded only when one asks).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Instant;

use firefield_core::field::FieldParams;
use firefield_core::grid::GridSpec;
use firefield_core::rng::SplitMix64;
use firefield_nodes::field::FieldOutput;
use firefield_nodes::field::{FieldInput, FieldNode};
use firefield_proto::RobotId;
use firefield_proto::msg::{Header, OperatorFire, OperatorFireAction, PointCloud};
use firefield_proto::updates::{Encoded, WindowEncoder};

fn median(mut ms: Vec<f64>) -> f64 {
    ms.sort_by(f64::total_cmp);
    ms[ms.len() / 2]
}

/// The field service's encoders: what goes on the wire for a step's outputs; how many bytes of
/// grid data.
#[derive(Default)]
struct Wire {
    occupancy: WindowEncoder,
    heat_flux: WindowEncoder,
}

impl Wire {
    fn send(&mut self, out: &FieldOutput) -> usize {
        let mut bytes = 0;
        for (encoder, change) in [
            (&mut self.occupancy, &out.occupancy),
            (&mut self.heat_flux, &out.heat_flux),
        ] {
            if let Some(change) = change {
                let grid = change.grid.read();
                bytes += match encoder.encode(&grid, change.changed) {
                    Encoded::Full => grid.data.len(),
                    Encoded::Update(u) => std::hint::black_box(u).data.len(),
                };
            }
        }
        bytes
    }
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
    // Each observed cell's highest return; a wall's cell also its floor and its face halfway
    // up, as a LiDAR sees a wall (the local ground judges a cell by the returns between the
    // floor at its foot and 2 m above it, and these walls reach 2 m).
    let points: Vec<[f32; 3]> = ground
        .heights_m()
        .iter()
        .enumerate()
        .filter(|(_, h)| h.is_finite())
        .flat_map(|(i, &h)| {
            let (row, col) = spec.cell(i);
            let x = spec.centre((0, col)).x as f32;
            let y = spec.centre((row, 0)).y as f32;
            let face = (h > 0.1).then_some([[x, y, 0.0], [x, y, 0.5 * h]]);
            std::iter::once([x, y, h]).chain(face.into_iter().flatten())
        })
        .collect();
    let mut node = FieldNode::new(robot.clone(), spec, FieldParams::default());
    let mut stamp = 1_u64;
    let scan = PointCloud::from_xyz(Header::map(stamp, &robot), &points).unwrap();
    let mut wire = Wire::default();
    let t = Instant::now();
    let out = node.step(&FieldInput::Lidar(scan)).unwrap();
    wire.send(&out);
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
        let out = node
            .step(&FieldInput::OperatorFire(operator_fire(
                stamp, None, x, y, p,
            )))
            .unwrap();
        wire.send(&out);
        ids.push(node.fire_map().fires().last().unwrap().id);
    }

    // The same walls into the field alone (no wire grids): what the field itself costs.
    let fires = node.fire_map().active();
    // The node's first scan, as the node's heights hold it.
    let mut heights = firefield_core::field::HeightGrid::with_returns(spec);
    let first: Vec<nalgebra::Point3<f64>> = points
        .iter()
        .map(|p| nalgebra::Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
        .collect();
    heights.insert(&first);
    let mut field_alone = firefield_core::incremental::IncrementalField::new(
        heights,
        nalgebra::Point2::origin(),
        &fires,
        node.params(),
        firefield_core::field::LineOfSight::Linear,
    );
    let mut walls = Vec::new();
    let mut origins = Vec::new();
    let mut scan_ms = Vec::new();
    let mut scan_wire_ms = Vec::new();
    let mut scan_bytes = Vec::new();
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
        // From a LiDAR 0.6 m up, 1.5 m before the wall (a robot walking past it): each beam
        // clears what it passes (the services' local ground). Not from afar: the walled ground
        // is random, and beams drawn through its walls would clear what no LiDAR sees through.
        let origin = [31.5, y0 + 1.5, 0.6];
        origins.push(origin);
        let scan = PointCloud::from_xyz(Header::map(stamp, &robot), &wall)
            .unwrap()
            .with_sensor_origin(origin)
            .unwrap();
        let t = Instant::now();
        let out = node.step(&FieldInput::Lidar(scan)).unwrap();
        scan_ms.push(t.elapsed().as_secs_f64() * 1e3);
        scan_bytes.push(wire.send(&out) as f64);
        scan_wire_ms.push(t.elapsed().as_secs_f64() * 1e3);
        assert!(out.occupancy.is_some(), "the wall changes the occupancy");
    }
    let mut alone_ms = Vec::new();
    for (wall, &[x, y, z]) in walls.iter().zip(&origins) {
        let points: Vec<nalgebra::Point3<f64>> = wall
            .iter()
            .map(|p| nalgebra::Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
            .collect();
        let t = Instant::now();
        field_alone.insert_scan_from(nalgebra::Point3::new(x, y, z), &points);
        alone_ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let mut fire_ms = Vec::new();
    let mut fire_wire_ms = Vec::new();
    for k in 0..runs {
        stamp += 1;
        let old = ids[0];
        let x = 12.0 + 0.7 * k as f64;
        let t = Instant::now();
        let out = node
            .step(&FieldInput::OperatorFire(operator_fire(
                stamp,
                Some(old),
                x,
                6.0,
                78_500.0,
            )))
            .unwrap();
        fire_ms.push(t.elapsed().as_secs_f64() * 1e3);
        wire.send(&out);
        fire_wire_ms.push(t.elapsed().as_secs_f64() * 1e3);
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
        "and what goes on the wire (the service's encoding): median {:.1} ms, {:.0} bytes of cells",
        median(scan_wire_ms),
        median(scan_bytes)
    );
    println!(
        "field node, 2000×2000, one fire moved: median {:.1} ms over {runs}",
        median(fire_ms)
    );
    println!(
        "and what goes on the wire (the service's encoding): median {:.1} ms",
        median(fire_wire_ms)
    );
}
