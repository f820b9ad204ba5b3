//! The robot walks the path it is given at the scenario's speed, stops at its end, and holds.

use firefield_proto::msg::Path;
use firefield_sim::{Scenario, Sim};
use nalgebra::Point2;

use crate::common::{START_NS, at, sim};

fn path(poses: Vec<[f64; 2]>) -> Path {
    Path {
        stamp_ns: START_NS,
        frame_id: "map".to_owned(),
        robot_id: "spot1".to_owned(),
        goal_id: "g".to_owned(),
        poses,
        length_m: 0.0,
        cost: 0.0,
        max_heat_flux_w_m2: 0.0,
        heat_dose_j_m2: 0.0,
    }
}

#[test]
fn it_walks_a_path_at_its_speed_and_stops_at_the_end() {
    let mut sim = sim("fire-off");
    assert!(!sim.is_following());
    sim.follow(&path(vec![[-5.0, 0.0], [0.0, 0.0], [0.0, 3.0]]));
    assert!(sim.is_following());
    sim.step(at(2.0));
    let p = sim.xy();
    assert!((p.x + 3.0).abs() < 0.02 && p.y.abs() < 1e-9, "{p}");
    assert!((sim.distance_walked_m() - 2.0).abs() < 1e-9);
    assert!(sim.yaw_rad().abs() < 1e-9);
    // Steps at 20 Hz: still 1 m/s.
    for k in 1..=40 {
        sim.step(at(2.0 + 0.05 * f64::from(k)));
    }
    assert!((sim.distance_walked_m() - 4.0).abs() < 1e-6);
    // Round the corner: it cuts it a little (the carrot is 0.4 m ahead) and turns left.
    sim.step(at(6.5));
    let p = sim.xy();
    assert!(p.x.abs() < 0.2 && (1.3..2.0).contains(&p.y), "{p}");
    assert!((sim.yaw_rad() - std::f64::consts::FRAC_PI_2).abs() < 0.3);
    sim.step(at(20.0));
    assert!(!sim.is_following());
    let p = sim.xy();
    assert!(p.x.hypot(p.y - 3.0) <= 0.15 + 1e-9, "{p}");
    // Path length 8 m: it walked about that, and stood still once there.
    let walked = sim.distance_walked_m();
    assert!((7.5..8.1).contains(&walked), "{walked}");
    sim.step(at(30.0));
    assert_eq!(sim.distance_walked_m(), walked);
}

#[test]
fn hold_stops_it_and_a_new_path_replaces_the_old() {
    let mut sim = sim("fire-off");
    sim.follow(&path(vec![[-5.0, 0.0], [5.0, 0.0]]));
    sim.step(at(1.0));
    sim.hold();
    assert!(!sim.is_following());
    let here = sim.xy();
    sim.step(at(5.0));
    assert_eq!(sim.xy(), here);
    // A new path: it joins it where it stands and heads the new way.
    sim.follow(&path(vec![[-4.0, 0.0], [-4.0, -3.0]]));
    sim.step(at(7.0));
    let p = sim.xy();
    assert!((p.x + 4.0).abs() < 0.05 && (p.y + 2.0).abs() < 0.1, "{p}");
    assert!(sim.yaw_rad() < -1.0);
    // An empty path holds.
    sim.follow(&path(vec![]));
    assert!(!sim.is_following());
}

#[test]
fn time_never_runs_backwards_and_speed_comes_from_the_scenario() {
    let mut s = Scenario::builtin("fire-off").unwrap();
    s.speed_m_s = 0.5;
    let mut sim = Sim::new(&s, START_NS).unwrap();
    sim.follow(&path(vec![[-5.0, 0.0], [5.0, 0.0]]));
    sim.step(at(2.0));
    assert!((sim.distance_walked_m() - 1.0).abs() < 1e-9);
    sim.step(at(1.0));
    sim.step(at(2.0));
    assert!((sim.distance_walked_m() - 1.0).abs() < 1e-9);
    assert!((sim.elapsed_s(at(2.0)) - 2.0).abs() < 1e-9);
    assert!(!sim.is_over(at(89.0)) && sim.is_over(at(90.0)));
}

#[test]
fn it_walks_over_the_tray_but_not_through_a_wall() {
    let mut sim = sim("wall-approach");
    // Straight across the device (unlit until 5 s): no obstacle for Spot.
    sim.follow(&path(vec![[-8.0, 0.0], [0.0, 0.0], [2.0, 0.0]]));
    sim.step(at(12.0));
    assert!(!sim.is_following() && !sim.is_blocked());
    assert!(sim.xy().x > 1.8);
    // Straight into the wall: it stops in front of it.
    let mut sim = crate::common::sim_at("wall-approach", 0.0, 2.0, 0.0);
    sim.follow(&path(vec![[0.0, 2.0], [0.0, 0.0]]));
    sim.step(at(3.0));
    assert!(!sim.is_following() && sim.is_blocked());
    let y = sim.xy().y;
    assert!((1.05..1.1).contains(&y), "{y}");
}

#[test]
fn the_robot_waits_at_its_start_until_released() {
    // `wall` holds the robot until 6 s: a path given at once is walked only from then.
    let mut sim = sim("wall");
    sim.follow(&path(vec![[-5.0, 1.6], [5.0, 1.6]]));
    sim.step(at(5.9));
    assert_eq!(sim.xy(), Point2::new(-5.0, 1.6));
    sim.step(at(8.0));
    assert!(
        (sim.xy().x - -3.0).abs() < 0.1,
        "2 s of walking at 1 m/s: {:?}",
        sim.xy()
    );
}
