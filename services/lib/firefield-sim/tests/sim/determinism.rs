//! Replays are exact: the same scenario and the same times give byte-identical messages.

use firefield_proto::encode;
use firefield_proto::msg::Path;
use firefield_sim::{Scenario, Sim};

use crate::common::{START_NS, at};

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

/// Runs a short mission and returns every encoded message.
fn run(scenario: &Scenario) -> Vec<Vec<u8>> {
    let mut sim = Sim::new(scenario, START_NS).unwrap();
    sim.follow(&path(vec![[-5.0, 1.6], [-2.0, 2.5], [3.0, 2.0]]));
    let mut out = Vec::new();
    for k in 0..8 {
        let now = at(0.9 * f64::from(k));
        sim.step(now);
        out.push(encode(&sim.pose(now)).unwrap());
        out.push(encode(&sim.thermal(now)).unwrap());
        out.push(encode(&sim.depth(now)).unwrap());
        out.push(encode(&sim.lidar(now)).unwrap());
    }
    out
}

#[test]
fn the_same_scenario_and_times_give_the_same_bytes() {
    let s = Scenario::builtin("wall").unwrap();
    let a = run(&s);
    let b = run(&s);
    assert_eq!(a, b);
    // Rendering twice at the same time, or out of order, changes nothing.
    let sim = Sim::new(&s, START_NS).unwrap();
    let first = encode(&sim.depth(at(6.0))).unwrap();
    let _ = sim.depth(at(2.0));
    assert_eq!(encode(&sim.depth(at(6.0))).unwrap(), first);
}

#[test]
fn the_seed_and_the_frame_time_change_the_noise() {
    let s = Scenario::builtin("wall").unwrap();
    let mut other = s.clone();
    other.seed += 1;
    let a = Sim::new(&s, START_NS).unwrap();
    let b = Sim::new(&other, START_NS).unwrap();
    assert_ne!(a.depth(at(1.0)).data, b.depth(at(1.0)).data);
    assert_ne!(a.lidar(at(1.0)).data, b.lidar(at(1.0)).data);
    assert_ne!(a.thermal(at(1.0)).data, b.thermal(at(1.0)).data);
    assert_ne!(a.depth(at(1.0)).data, a.depth(at(1.1)).data);
    // The pose is noise-free.
    assert_eq!(a.pose(at(1.0)), b.pose(at(1.0)));
}
