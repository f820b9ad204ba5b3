//! The field and planner nodes on synthetic messages: what goes in, what comes out.

#![allow(clippy::unwrap_used, clippy::float_cmp, clippy::naive_bytecount)]

use firefield_core::field::FieldParams;
use firefield_core::grid::GridSpec;
use firefield_nodes::convert::transform;
use firefield_nodes::field::{FieldNode, FieldOutput};
use firefield_nodes::planner::{PlannerNode, PlannerOutput};
use firefield_proto::RobotId;
use firefield_proto::msg::{
    FieldConfig, Goal, Grid, Header, HotCluster, HotClusters, Intrinsics, OperatorFire,
    OperatorFireAction, PlanState, PointCloud, Pose, Stop, ThermalView,
};
use nalgebra::{Isometry3, Matrix3, Point2, Translation3, UnitQuaternion, Vector3};

fn robot() -> RobotId {
    RobotId::new("spot1").unwrap()
}

fn spec() -> GridSpec {
    GridSpec::square(20.0, 0.1, None).unwrap()
}

/// Flat ground and a 1.5 m wall along y = 1 from x = -2 to 2.
fn lidar() -> PointCloud {
    let mut pts = Vec::new();
    for i in 0..200 {
        for j in 0..200 {
            pts.push([i as f32 * 0.1 - 9.95, j as f32 * 0.1 - 9.95, 0.0]);
        }
    }
    for i in 0..40 {
        pts.push([i as f32 * 0.1 - 1.95, 1.05, 1.5]);
    }
    PointCloud::from_xyz(Header::map(1, &robot()), &pts).unwrap()
}

fn cluster(x: f64, y: f64, n: u32) -> HotCluster {
    HotCluster {
        id: 0,
        n_points: n,
        centroid: [x, y, 0.3],
        min: [x - 0.25, y - 0.2, 0.0],
        max: [x + 0.25, y + 0.2, 0.5],
        max_temperature_k: 465.65,
    }
}

/// A camera at `eye` looking along +x.
fn view(eye: [f64; 3]) -> ThermalView {
    let rotation =
        UnitQuaternion::from_matrix(&Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0));
    ThermalView {
        map_from_thermal: transform(&Isometry3::from_parts(
            Translation3::from(Vector3::from(eye)),
            rotation,
        )),
        width: 160,
        height: 120,
        intrinsics: Intrinsics::pinhole(172.0, 172.0, 79.5, 59.5),
        max_range_m: 8.0,
    }
}

fn clusters(now: u64, list: Vec<HotCluster>, view: Option<ThermalView>) -> HotClusters {
    HotClusters {
        stamp_ns: now,
        frame_id: "map".into(),
        robot_id: "spot1".into(),
        fire: if list.is_empty() { None } else { Some(0) },
        n_hot: list.iter().map(|c| c.n_points).sum(),
        clusters: list,
        view,
    }
}

#[test]
fn field_node_builds_the_grid_and_publishes_only_changes() {
    let mut node = FieldNode::new(robot(), spec(), FieldParams::default());
    node.on_lidar(&lidar()).unwrap();
    let out = node.update(10).unwrap();
    let occupancy = out.occupancy.expect("first grid");
    assert_eq!(occupancy.changed, None, "the first grid is new");
    let occupancy = occupancy.snapshot();
    assert_eq!((occupancy.width, occupancy.height), (200, 200));
    assert_eq!(
        occupancy
            .occupancy_u8()
            .unwrap()
            .iter()
            .filter(|&&v| v == 254)
            .count(),
        40
    );
    assert!(out.heat_flux.is_some() && out.fires.is_some());
    // Nothing changed: nothing to publish.
    assert_eq!(node.update(11).unwrap(), FieldOutput::default());
    // A fire: every output changes.
    node.on_hot_clusters(12, &clusters(12, vec![cluster(0.0, 0.0, 400)], None))
        .unwrap();
    let out = node.update(12).unwrap();
    let fires = out.fires.expect("fires changed");
    assert_eq!(fires.fires.len(), 1);
    // Extents 0.5 × 0.4 × 0.5: the two largest circumscribe R = √(0.5² + 0.5²) / 2.
    assert!((fires.fires[0].radius_m - 0.5f64.hypot(0.5) / 2.0).abs() < 1e-9);
    let flux = out.heat_flux.unwrap().snapshot().heat_flux_w_m2().unwrap();
    let spec = spec();
    // In front of the fire there is heat; behind the wall, none.
    assert!(flux[spec.index(spec.cell_of(0.0, -1.5).unwrap())] > 1000.0);
    assert_eq!(flux[spec.index(spec.cell_of(0.0, 2.0).unwrap())], 0.0);
    // Small clusters (outliers) are not fires.
    node.on_hot_clusters(13, &clusters(13, vec![cluster(5.0, 5.0, 2)], None))
        .unwrap();
    assert_eq!(node.fire_map().fires().len(), 1);
}

#[test]
fn a_fire_re_observed_in_place_does_not_resend_the_heat_flux_until_it_moves() {
    let mut node = FieldNode::new(robot(), spec(), FieldParams::default());
    node.on_lidar(&lidar()).unwrap();
    node.on_hot_clusters(2, &clusters(2, vec![cluster(0.0, 0.0, 400)], None))
        .unwrap();
    let first = node.update(2).unwrap();
    assert!(first.heat_flux.is_some() && first.occupancy.is_some());
    let modelled = node.fire_map().fires()[0].fire;
    // The same fire seen again, its clusters scattered by a centimetre: the estimate wanders,
    // the field (and what it sends) stays.
    for (now, dx) in (3..23).zip([0.01, -0.01, 0.0, 0.005].iter().cycle()) {
        node.on_hot_clusters(now, &clusters(now, vec![cluster(*dx, -*dx, 400)], None))
            .unwrap();
        let out = node.update(now).unwrap();
        assert!(
            out.heat_flux.is_none() && out.occupancy.is_none(),
            "frame {now} resent a grid"
        );
        // The fires message tells when the fire was last seen, with the modelled fire.
        let fires = out.fires.expect("the fire was seen again");
        assert_eq!(fires.fires[0].last_seen_ns, now);
        assert_eq!(fires.fires[0].x_m, modelled.x_m);
    }
    // Moved by 30 cm: within a few frames the field follows, and its flux is sent again.
    let mut resent = None;
    for now in 30..40 {
        node.on_hot_clusters(now, &clusters(now, vec![cluster(0.3, 0.0, 400)], None))
            .unwrap();
        if let Some(flux) = node.update(now).unwrap().heat_flux {
            resent = Some((now, flux));
            break;
        }
    }
    let (now, _flux) = resent.expect("the field followed the moved fire");
    assert!(now <= 31, "followed only at frame {now}");
    let moved = node.fire_map().fires()[0].fire;
    assert!(moved.x_m - modelled.x_m >= 0.05, "{moved:?}");
}

#[test]
fn field_node_clears_a_fire_seen_cold_but_not_one_behind_a_wall() {
    let mut node = FieldNode::new(robot(), spec(), FieldParams::default());
    node.on_lidar(&lidar()).unwrap();
    node.on_hot_clusters(
        1,
        &clusters(
            1,
            vec![cluster(0.0, 0.0, 400), cluster(0.0, 3.0, 300)],
            None,
        ),
    )
    .unwrap();
    node.update(1).unwrap();
    assert_eq!(node.fire_map().fires().len(), 2);
    // A camera at (-4, 0) looks along +x: it sees (0, 0) but the fire at (0, 3) is out of its
    // view. Two cold frames clear the first.
    for t in 2..4 {
        node.on_hot_clusters(t, &clusters(t, vec![], Some(view([-4.0, 0.0, 0.6]))))
            .unwrap();
    }
    let left: Vec<f64> = node.fire_map().fires().iter().map(|f| f.fire.y_m).collect();
    assert_eq!(left.len(), 1);
    assert!((left[0] - 3.0).abs() < 1e-9);
    // A fire at (3, 1.8) seen from (-3, 0.6) looking along +x: in the frustum, but the wall
    // (y = 1, x from -2 to 2) lies between them on the grid. Kept; without the wall, cleared.
    let flat = PointCloud::from_xyz(
        Header::map(1, &robot()),
        &lidar()
            .xyz()
            .unwrap()
            .into_iter()
            .filter(|p| p[2] < 1.0)
            .collect::<Vec<_>>(),
    )
    .unwrap();
    let fire_behind_wall = |scan: &PointCloud| {
        let mut node = FieldNode::new(robot(), spec(), FieldParams::default());
        node.on_lidar(scan).unwrap();
        node.on_hot_clusters(1, &clusters(1, vec![cluster(3.0, 1.8, 300)], None))
            .unwrap();
        node.update(1).unwrap();
        for t in 2..6 {
            node.on_hot_clusters(t, &clusters(t, vec![], Some(view([-3.0, 0.6, 0.6]))))
                .unwrap();
        }
        node.fire_map().fires().len()
    };
    assert_eq!(fire_behind_wall(&lidar()), 1, "occluded by the wall: kept");
    assert_eq!(
        fire_behind_wall(&flat),
        0,
        "in plain view and cold: cleared"
    );
}

#[test]
fn field_node_takes_operator_fires_and_live_config() {
    let mut node = FieldNode::new(robot(), spec(), FieldParams::default());
    node.on_lidar(&lidar()).unwrap();
    node.update(1).unwrap();
    let add = OperatorFire {
        stamp_ns: 2,
        frame_id: "map".into(),
        robot_id: "spot1".into(),
        action: OperatorFireAction::Add {
            fire_id: None,
            x_m: 5.0,
            y_m: -5.0,
            power_w: 50_000.0,
        },
    };
    let id = node.on_operator_fire(2, &add).unwrap().unwrap();
    let out = node.update(2).unwrap();
    assert_eq!(
        out.fires.unwrap().fires[0].source,
        firefield_proto::msg::FireSource::Operator
    );
    let config = FieldConfig {
        stamp_ns: 3,
        frame_id: "map".into(),
        robot_id: "spot1".into(),
        caution: 3.0,
        beta: 10.0,
        h_robot_m: 0.5,
        robot_radius_m: 0.3,
    };
    node.on_config(&config).unwrap();
    let out = node.update(3).unwrap();
    let fires = out.fires.unwrap();
    assert!((fires.q_danger_w_m2 - 2500.0 / 3.0).abs() < 1e-9);
    // Inflation by 0.3 m widens the wall: 40 cells long, 1 + 2·3 rows, plus the rounded ends.
    let lethal = out
        .occupancy
        .unwrap()
        .snapshot()
        .occupancy_u8()
        .unwrap()
        .iter()
        .filter(|&&v| v == 254)
        .count();
    assert!(lethal > 40 * 7, "{lethal}");
    let clear = OperatorFire {
        action: OperatorFireAction::Clear { fire_id: id },
        ..add
    };
    node.on_operator_fire(4, &clear).unwrap();
    assert!(node.fire_map().fires().is_empty());
    assert!(node.on_operator_fire(5, &clear).is_err(), "no such fire");
}

fn grid_with_fire() -> (Grid, Grid) {
    let mut node = FieldNode::new(robot(), spec(), FieldParams::default());
    node.on_lidar(&lidar()).unwrap();
    node.on_hot_clusters(1, &clusters(1, vec![cluster(0.0, 0.0, 400)], None))
        .unwrap();
    let out = node.update(1).unwrap();
    (
        out.occupancy.unwrap().snapshot(),
        out.heat_flux.unwrap().snapshot(),
    )
}

fn pose(x: f64, y: f64) -> Pose {
    Pose::new(Header::map(1, &robot()), x, y, 0.0, 0.0)
}

fn goal(x: f64, y: f64) -> Goal {
    Goal {
        stamp_ns: 1,
        frame_id: "map".into(),
        robot_id: "spot1".into(),
        goal_id: "g1".into(),
        x_m: x,
        y_m: y,
    }
}

#[test]
fn planner_plans_follows_and_reaches() {
    let (occ, flux) = grid_with_fire();
    let mut p = PlannerNode::new(robot());
    // A goal before the map: planning, no path.
    let out = p.on_goal(1, goal(5.0, -1.6));
    assert_eq!(out.status.unwrap().state, PlanState::Planning);
    assert!(out.path.is_none());
    p.on_heat_flux(&flux).unwrap();
    p.on_occupancy(2, &occ).unwrap();
    let out = p.on_pose(3, &pose(-5.0, -1.6));
    let path = out.path.expect("a path once the pose is known");
    assert_eq!(out.status.unwrap().state, PlanState::Following);
    assert_eq!(path.poses.first(), Some(&[-5.0, -1.6]));
    assert_eq!(path.poses.last(), Some(&[5.0, -1.6]));
    assert!(path.max_heat_flux_w_m2 < 2500.0);
    assert!(path.heat_dose_j_m2 > 0.0);
    // The same grid again: no new path, no new status.
    assert_eq!(p.on_occupancy(4, &occ).unwrap(), PlannerOutput::default());
    let out = p.on_pose(5, &pose(4.9, -1.55));
    assert_eq!(out.status.unwrap().state, PlanState::Reached);
    assert!(p.goal().is_none());
}

#[test]
fn planner_refuses_a_goal_in_the_fire_and_reports_no_path() {
    let (occ, _) = grid_with_fire();
    let mut p = PlannerNode::new(robot());
    p.on_occupancy(1, &occ).unwrap();
    p.on_pose(1, &pose(-5.0, 0.0));
    let out = p.on_goal(2, goal(0.0, 0.1));
    let status = out.status.unwrap();
    assert_eq!(status.state, PlanState::GoalInHazard);
    assert!(status.message.contains("lethal"), "{}", status.message);
    // Walled in: the wall plus a ring of lethal cells around the goal.
    let out = p.on_cancel(3, PlanState::Cancelled, "cancelled by the operator");
    assert_eq!(out.status.unwrap().state, PlanState::Cancelled);
}

#[test]
fn a_cancel_drops_only_the_goal_it_names_and_a_stop_drops_any() {
    let (occ, _) = grid_with_fire();
    let stop = |goal_id: &str| Stop {
        stamp_ns: 9,
        frame_id: String::new(),
        robot_id: "spot1".into(),
        reason: "operator".into(),
        goal_id: goal_id.into(),
    };
    let mut p = PlannerNode::new(robot());
    p.on_occupancy(1, &occ).unwrap();
    p.on_pose(1, &pose(-5.0, -1.6));
    p.on_goal(2, goal(5.0, -1.6));
    // A cancel that crossed a newer goal is ignored.
    assert_eq!(p.on_stop(3, &stop("g0")), PlannerOutput::default());
    assert_eq!(p.goal().map(|g| g.goal_id.as_str()), Some("g1"));
    let status = p.on_stop(4, &stop("g1")).status.unwrap();
    assert_eq!(
        (status.state, status.goal_id.as_str()),
        (PlanState::Cancelled, "g1")
    );
    assert_eq!(status.message, "cancelled: operator");
    assert!(p.goal().is_none());
    // Nothing left to cancel or stop: silence.
    assert_eq!(p.on_stop(5, &stop("")), PlannerOutput::default());
    p.on_goal(6, goal(5.0, -1.6));
    let status = p.on_stop(7, &stop("")).status.unwrap();
    assert_eq!(status.state, PlanState::Stopped);
    assert!(p.goal().is_none());
}

#[test]
fn the_planner_refreshes_its_path_and_stops_planning_on_stale_grids() {
    let (occ, flux) = grid_with_fire();
    let mut p = PlannerNode::new(robot());
    // No goal, or no plan yet: nothing to refresh.
    assert_eq!(p.refresh(1), None);
    p.on_goal(1, goal(5.0, -1.6));
    assert_eq!(p.refresh(2), None);
    p.on_heat_flux(&flux).unwrap();
    p.on_occupancy(2, &occ).unwrap();
    let first = p.on_pose(3, &pose(-5.0, -1.6)).path.unwrap();
    // While following, the same path again with a fresh stamp (the robot's watchdog).
    let again = p.refresh(10).unwrap();
    assert_eq!(again.stamp_ns, 10);
    assert_eq!(
        (again.goal_id.as_str(), &again.poses),
        (first.goal_id.as_str(), &first.poses)
    );
    // The grid is too old: link_lost once, no more paths, the goal kept.
    let lost = p.on_inputs_stale(11, "no occupancy grid for 6.0 s");
    let status = lost.status.unwrap();
    assert_eq!(
        (status.state, status.goal_id.as_str()),
        (PlanState::LinkLost, "g1")
    );
    assert!(lost.path.is_none());
    assert_eq!(p.on_inputs_stale(12, "still"), PlannerOutput::default());
    assert_eq!(p.refresh(13), None);
    assert_eq!(p.goal().map(|g| g.goal_id.as_str()), Some("g1"));
    // A fresh grid: the same path is published again at once, with `following`.
    let back = p.on_occupancy(14, &occ).unwrap();
    assert_eq!(back.path.unwrap().poses, first.poses);
    assert_eq!(back.status.unwrap().state, PlanState::Following);
    // Reached: nothing is refreshed any more.
    p.on_pose(15, &pose(4.9, -1.55));
    assert_eq!(p.refresh(16), None);
    // A cancelled goal is not refreshed either.
    p.on_goal(17, goal(5.0, -1.6));
    p.on_pose(18, &pose(-5.0, -1.6));
    assert!(p.refresh(19).is_some());
    p.on_cancel(20, PlanState::Cancelled, "cancelled");
    assert_eq!(p.refresh(21), None);
}

/// The node keeps its field incrementally (issue 6); what it publishes is still
/// `Field::compute` on everything it was given, bit for bit: scans that flip obstacles,
/// scans that change nothing, the robot moving, fires added, moved and cleared, a new config.
/// Its wire grids, patched in place where the field may have changed, are the full grids of
/// that field after every update, and each output's window is exactly the bounding box of the
/// cells that changed since the last output.
#[test]
#[allow(clippy::too_many_lines)] // Every kind of input in turn, each checked.
fn field_node_grids_equal_the_full_computation_bit_for_bit() {
    use firefield_core::field::{Field, HeightGrid, LineOfSight};
    use firefield_nodes::convert::wire_spec;
    use firefield_proto::updates::changed_window;
    let spec = spec();
    let mut node = FieldNode::new(robot(), spec, FieldParams::default());
    let mut heights = HeightGrid::new(spec);
    let mut robot_xy = Point2::origin();
    // The node's parameters: its ground step included.
    let mut params = node.params();
    assert_eq!(
        params.ground_step_m(),
        firefield_nodes::field::GROUND_STEP_M
    );
    let mut stamp = 1;
    // The grids published last, as the full computation gives them.
    let mut last: (Option<Grid>, Option<Grid>) = (None, None);
    let mut windows = 0;
    let mut check = |node: &mut FieldNode, heights: &HeightGrid, robot_xy, params, stamp| {
        let out = node.update(stamp).unwrap();
        let fires = node.fire_map().active();
        let want = Field::compute(heights, robot_xy, &fires, params, LineOfSight::Linear);
        let got = node.field().unwrap();
        assert_eq!(got, &want, "at {stamp}");
        let header = Header::map(stamp, &robot());
        let occupancy =
            Grid::occupancy_from_f32(header.clone(), wire_spec(&spec), &want.occupancy).unwrap();
        let flux =
            Grid::heat_flux_from_f32(header, wire_spec(&spec), &want.heat_flux_w_m2).unwrap();
        let grids = [
            ("occupancy", out.occupancy, occupancy, &mut last.0),
            ("heat flux", out.heat_flux, flux, &mut last.1),
        ];
        for (what, change, expected, last) in grids {
            let Some(change) = change else {
                // Nothing published: the last grid is still this field's.
                let last = last.as_ref().expect("a grid before");
                assert_eq!(last.data, expected.data, "{what} unchanged at {stamp}");
                continue;
            };
            assert_eq!(change.snapshot(), expected, "{what} at {stamp}");
            let window = last.as_ref().map(|prev| changed_window(prev, &expected));
            match window {
                None => assert_eq!(change.changed, None, "{what}: the first grid"),
                Some(window) => {
                    assert!(window.is_some(), "{what} published unchanged at {stamp}");
                    assert_eq!(change.changed, window, "{what} window at {stamp}");
                    // A window of a small part of the map: the windowed path, not the full.
                    windows += usize::from(window.is_some_and(|w| w.cells() * 4 < 200 * 200));
                }
            }
            *last = Some(expected);
        }
    };
    let insert = |heights: &mut HeightGrid, scan: &PointCloud| {
        let points: Vec<nalgebra::Point3<f64>> = scan
            .xyz()
            .unwrap()
            .iter()
            .map(|p| nalgebra::Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
            .collect();
        heights.insert(&points);
    };
    let scan = lidar();
    node.on_lidar(&scan).unwrap();
    insert(&mut heights, &scan);
    check(&mut node, &heights, robot_xy, params, stamp);
    let add = |stamp: u64, x_m: f64, fire_id: Option<u32>| OperatorFire {
        stamp_ns: stamp,
        frame_id: "map".into(),
        robot_id: "spot1".into(),
        action: OperatorFireAction::Add {
            fire_id,
            x_m,
            y_m: -2.0,
            power_w: 78_500.0,
        },
    };
    for step in 0..24_u32 {
        stamp += 1;
        let t = f64::from(step);
        match step % 6 {
            0 => {
                // A short wall somewhere: obstacles flip.
                let wall: Vec<[f32; 3]> = (0..15)
                    .map(|k| {
                        [
                            (t * 0.7 - 8.0) as f32 + k as f32 * 0.1,
                            (5.0 - t * 0.3) as f32,
                            1.2,
                        ]
                    })
                    .collect();
                let scan = PointCloud::from_xyz(Header::map(stamp, &robot()), &wall).unwrap();
                node.on_lidar(&scan).unwrap();
                insert(&mut heights, &scan);
            }
            1 => {
                let id = node.fire_map().fires().first().map(|f| f.id);
                node.on_operator_fire(stamp, &add(stamp, t * 0.5 - 6.0, id))
                    .unwrap();
            }
            2 => {
                robot_xy = Point2::new(t * 0.2 - 2.0, 1.0 - t * 0.1);
                node.on_pose(&Pose::new(
                    Header::map(stamp, &robot()),
                    robot_xy.x,
                    robot_xy.y,
                    0.0,
                    0.0,
                ));
                // A pose alone changes nothing published; with the next scan it counts.
                assert_eq!(node.update(stamp).unwrap(), FieldOutput::default());
                let low = PointCloud::from_xyz(Header::map(stamp, &robot()), &[[3.05, 3.05, 0.01]])
                    .unwrap();
                node.on_lidar(&low).unwrap();
                insert(&mut heights, &low);
            }
            3 => {
                node.on_hot_clusters(
                    stamp,
                    &clusters(stamp, vec![cluster(t * 0.3 - 4.0, -4.0, 300)], None),
                )
                .unwrap();
            }
            4 => {
                let config = FieldConfig {
                    stamp_ns: stamp,
                    frame_id: "map".into(),
                    robot_id: "spot1".into(),
                    caution: 1.0 + t * 0.1,
                    beta: 10.0,
                    h_robot_m: 0.5,
                    robot_radius_m: if step % 12 == 4 { 0.2 } else { 0.0 },
                };
                node.on_config(&config).unwrap();
                params = node.params();
            }
            _ => {
                // Two scans before one update (the service behind, folding its inputs).
                for k in 0..2 {
                    let wall: Vec<[f32; 3]> = (0..10)
                        .map(|i| {
                            [
                                -6.0 + i as f32 * 0.1,
                                -7.0 + k as f32 * 2.0 + (t as f32) * 0.1,
                                0.9,
                            ]
                        })
                        .collect();
                    let scan = PointCloud::from_xyz(Header::map(stamp, &robot()), &wall).unwrap();
                    node.on_lidar(&scan).unwrap();
                    insert(&mut heights, &scan);
                }
            }
        }
        check(&mut node, &heights, robot_xy, params, stamp);
    }
    assert!(!node.fire_map().fires().is_empty());
    assert!(windows >= 4, "{windows} small windows");
}

#[test]
fn an_escape_from_between_a_fire_and_a_wall_goes_around_the_wall() {
    // The fire at the origin and the 4 m wall along y = 1 (x from -2 to 2); the robot stands
    // between them, in the hazard, and its goal is behind the wall.
    let mut node = FieldNode::new(robot(), spec(), FieldParams::default());
    node.on_lidar(&lidar()).unwrap();
    node.on_hot_clusters(1, &clusters(1, vec![cluster(0.0, 0.0, 400)], None))
        .unwrap();
    let out = node.update(1).unwrap();
    let occ = out.occupancy.unwrap().snapshot();
    let flux = out.heat_flux.unwrap().snapshot();
    let obstacles = out.obstacles.expect("the obstacle grid").snapshot();
    let walls = obstacles.occupancy_u8().unwrap();
    assert_eq!(
        walls.iter().filter(|&&b| b == 254).count(),
        40,
        "the wall's cells"
    );
    assert!(walls.iter().all(|&b| b == 0 || b == 254));
    let spec = spec();
    let start = Point2::new(0.05, 0.75);
    let cell = |x: f64, y: f64| spec.index(spec.cell_of(x, y).unwrap());
    assert_eq!(
        occ.occupancy_u8().unwrap()[cell(start.x, start.y)],
        254,
        "in the hazard"
    );

    // Without the obstacles the planner cannot tell the wall from the heat: no plan.
    let mut blind = PlannerNode::new(robot());
    blind.on_heat_flux(&flux).unwrap();
    blind.on_occupancy(1, &occ).unwrap();
    blind.on_pose(1, &pose(start.x, start.y));
    let status = blind.on_goal(2, goal(0.05, 3.0)).status.unwrap();
    assert_eq!(status.state, PlanState::NoPath);
    assert!(
        status.message.contains("walls from heat"),
        "{}",
        status.message
    );

    let mut p = PlannerNode::new(robot());
    p.on_heat_flux(&flux).unwrap();
    p.on_obstacles(&obstacles).unwrap();
    p.on_occupancy(1, &occ).unwrap();
    p.on_pose(1, &pose(start.x, start.y));
    let out = p.on_goal(2, goal(0.05, 3.0));
    assert_eq!(out.status.unwrap().state, PlanState::StartInHazard);
    let path = out.path.expect("an escape");
    // Around the wall's end, never through it, and never nearer the fire than it stood.
    let q = flux.heat_flux_w_m2().unwrap();
    for w in path.poses.windows(2) {
        let (a, b) = (w[0], w[1]);
        for k in 0..=10 {
            let t = f64::from(k) / 10.0;
            let (x, y) = (a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t);
            assert_eq!(walls[cell(x, y)], 0, "through the wall at ({x:.2}, {y:.2})");
        }
    }
    assert!(
        path.poses.iter().any(|p| p[0].abs() > 1.95),
        "around an end of the wall"
    );
    let nearest = path
        .poses
        .iter()
        .map(|p| p[0].hypot(p[1]))
        .fold(f64::INFINITY, f64::min);
    assert!(nearest >= 0.74, "{nearest} m from the fire");
    assert!(path.max_heat_flux_w_m2 <= f64::from(q[cell(start.x, start.y)]) * 1.0001);
}

/// A scan taken from a LiDAR at `origin`: the floor of the whole map every 0.1 m, and `extra`.
fn scan_from(stamp: u64, origin: [f64; 3], extra: &[[f32; 3]]) -> PointCloud {
    let mut pts = Vec::new();
    for i in 0..200 {
        for j in 0..200 {
            pts.push([i as f32 * 0.1 - 9.95, j as f32 * 0.1 - 9.95, 0.0]);
        }
    }
    pts.extend_from_slice(extra);
    PointCloud::from_xyz(Header::map(stamp, &robot()), &pts)
        .unwrap()
        .with_sensor_origin(origin)
        .unwrap()
}

fn obstacle_at(node: &FieldNode, x: f64, y: f64) -> bool {
    let field = node.field().unwrap();
    field.obstacle[field.spec.index(field.spec.cell_of(x, y).unwrap())]
}

#[test]
fn a_person_who_walked_past_is_cleared_by_the_beams_that_pass_where_they_stood() {
    // A person 1.7 m tall at (2.05, 0.05), then gone: the next scan's beams from the LiDAR at
    // 0.5 m to the floor behind pass through their cell at about 0.25 m.
    let person: Vec<[f32; 3]> = (0..18).map(|k| [2.05, 0.05, k as f32 * 0.1]).collect();
    let origin = [0.05, 0.05, 0.5];
    let mut node = FieldNode::new(robot(), spec(), FieldParams::default());
    node.on_lidar(&scan_from(1, origin, &person)).unwrap();
    node.update(1).unwrap();
    assert!(obstacle_at(&node, 2.05, 0.05), "the person is an obstacle");
    node.on_lidar(&scan_from(2, origin, &[])).unwrap();
    let out = node.update(2).unwrap();
    assert!(!obstacle_at(&node, 2.05, 0.05), "the person is gone");
    // Published as a change of both grids.
    assert!(out.obstacles.is_some() && out.occupancy.is_some());

    // The paper's ground (opted into) never forgets, nor does a scan without its origin.
    let paper = FieldNode::new(robot(), spec(), FieldParams::default())
        .with_ground(firefield_core::ground::GroundMode::Paper)
        .unwrap();
    let unknown_origin = |stamp, extra: &[[f32; 3]]| PointCloud {
        sensor_origin_m: None,
        ..scan_from(stamp, origin, extra)
    };
    for (mut node, with_origin) in [
        (paper, true),
        (
            FieldNode::new(robot(), spec(), FieldParams::default()),
            false,
        ),
    ] {
        for (stamp, extra) in [(1, &person[..]), (2, &[][..])] {
            let scan = if with_origin {
                scan_from(stamp, origin, extra)
            } else {
                unknown_origin(stamp, extra)
            };
            node.on_lidar(&scan).unwrap();
            node.update(stamp).unwrap();
        }
        assert!(obstacle_at(&node, 2.05, 0.05), "with_origin {with_origin}");
    }
}

#[test]
fn under_a_ceiling_the_field_node_keeps_the_walls_of_the_room() {
    // A closed 8 × 8 m room, walls to the ceiling at 2.6 m, scanned from its middle.
    let mut extra = Vec::new();
    for i in 0..80 {
        let t = i as f32 * 0.1 - 3.95;
        for k in 0..=26 {
            let z = k as f32 * 0.1;
            extra.extend([[-3.95, t, z], [3.95, t, z], [t, -3.95, z], [t, 3.95, z]]);
        }
        for j in 0..80 {
            extra.push([t, j as f32 * 0.1 - 3.95, 2.6]);
        }
    }
    // Nothing is seen outside the room.
    extra.extend(
        (0..80).flat_map(|i| {
            (0..80).map(move |j| [i as f32 * 0.1 - 3.95, j as f32 * 0.1 - 3.95, 0.0])
        }),
    );
    let scan = PointCloud::from_xyz(Header::map(1, &robot()), &extra)
        .unwrap()
        .with_sensor_origin([0.05, 0.05, 0.5])
        .unwrap();
    let mut node = FieldNode::new(robot(), spec(), FieldParams::default());
    node.on_lidar(&scan).unwrap();
    node.update(1).unwrap();
    let field = node.field().unwrap();
    assert!(field.ground_m.unwrap().abs() < 0.05, "{:?}", field.ground_m);
    for (x, y) in [(-3.95, 0.05), (3.95, 1.05), (0.05, -3.95), (-2.05, 3.95)] {
        assert!(obstacle_at(&node, x, y), "wall at ({x}, {y})");
    }
    assert!(!obstacle_at(&node, 1.05, 1.05), "the room's floor is free");

    // The paper's Algorithm 1 takes the ceiling for the ground (2.6 m): no wall at all.
    let mut paper = FieldNode::new(robot(), spec(), FieldParams::default())
        .with_ground(firefield_core::ground::GroundMode::Paper)
        .unwrap();
    paper.on_lidar(&scan).unwrap();
    paper.update(1).unwrap();
    assert!((paper.field().unwrap().ground_m.unwrap() - 2.6).abs() < 0.05);
    assert!(!paper.field().unwrap().obstacle.contains(&true));
}
