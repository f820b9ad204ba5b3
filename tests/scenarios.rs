//! The paper's four experiments and one beyond it, run as the demo runs them: sim, perception,
//! field and planner on their own Zenoh sessions (loopback TCP, scouting off), on a simulated
//! clock faster than real time. Each asserts what the experiment shows.

// Tests: a panic is a failure with its message.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)]

use std::time::Duration;

use firefield_services::{DemoOptions, DemoSummary, run_demo};
use firefield_sim::Scenario;

fn run(name: &str) -> DemoSummary {
    run_scenario(&Scenario::builtin(name).unwrap())
}

/// What every mission with a fire lit must show: it reached its goal, the true heat flux the
/// robot received stayed below q_danger, and the exposure the planner's field gave along the
/// walk is there (a demo that lost the heat-flux grids reported 0 W/m² and no dose).
fn assert_safe_and_exposed(s: &DemoSummary) {
    assert!(s.reached_goal, "{s:?}");
    assert!(
        s.max_true_heat_flux_w_m2 < s.q_danger_w_m2,
        "{}: true flux {} ≥ {}",
        s.scenario,
        s.max_true_heat_flux_w_m2,
        s.q_danger_w_m2
    );
    assert!(
        s.max_true_heat_flux_w_m2 > 0.0,
        "{}: the fire was lit",
        s.scenario
    );
    assert!(
        s.max_heat_flux_w_m2 > 0.0,
        "{}: no modelled exposure",
        s.scenario
    );
    assert!(s.heat_dose_j_m2 > 0.0, "{}: no modelled dose", s.scenario);
    let flux = s
        .heat_flux
        .as_ref()
        .map(|(_, flux)| flux.iter().fold(0.0f32, |a, &q| a.max(q)));
    assert!(
        flux.is_some_and(|q| q > 0.0),
        "{}: no heat in the last grid",
        s.scenario
    );
}

fn run_scenario(scenario: &Scenario) -> DemoSummary {
    run_scenario_with(scenario, None)
}

/// The instant the missions start at, ns since the Unix epoch. The simulated sensors draw their
/// noise from the frames' stamps, so another start is another noisy world.
const START_NS: u64 = 1_765_000_000_000_000_000;

fn run_scenario_with(
    scenario: &Scenario,
    ros2: Option<firefield_services::Ros2Options>,
) -> DemoSummary {
    run_scenario_at(scenario, ros2, START_NS)
}

fn run_scenario_at(
    scenario: &Scenario,
    ros2: Option<firefield_services::Ros2Options>,
    start_ns: u64,
) -> DemoSummary {
    let name = scenario.name.clone();
    // The simulated clock does not wait for the services: when they fall behind, the robot
    // walks on an older plan. At 5 the wall-approach robot once passed 2.0 m from the fire
    // instead of hugging the wall, in a full CI run on a slow day; 2.5 leaves the services
    // twice the headroom, and the binary still takes about 40 s here.
    let options = DemoOptions {
        speedup: 2.5,
        timeout: Duration::from_secs(150),
        start_ns,
        ros2,
        ..DemoOptions::default()
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let summary = runtime.block_on(run_demo(scenario, &options)).unwrap();
    eprintln!("{name}: {}", serde_json::to_string(&summary).unwrap());
    summary
}

#[test]
fn fire_off_the_robot_walks_over_the_device() {
    let s = run("fire-off");
    assert!(s.reached_goal, "{s:?}");
    assert!(s.fires.is_empty(), "no fire may be found: {:?}", s.fires);
    assert!(
        s.min_fire_distance_m.unwrap() < 0.3,
        "straight over the device"
    );
    assert!(
        s.path_length_m < 10.6,
        "a straight walk of 10 m, got {}",
        s.path_length_m
    );
    assert_eq!(s.max_true_heat_flux_w_m2, 0.0);
}

#[test]
fn margins_the_wide_one_keeps_farther_and_both_stay_below_the_threshold() {
    let wide = run("wide-margin");
    let narrow = run("narrow-margin");
    for s in [&wide, &narrow] {
        assert_safe_and_exposed(s);
        assert_eq!(s.fires.len(), 1, "{:?}", s.fires);
        let f = &s.fires[0];
        assert!(
            f.x_m.hypot(f.y_m) < 0.3,
            "the fire is found at the device: {f:?}"
        );
        assert!(
            s.max_true_heat_flux_w_m2 < s.q_danger_w_m2,
            "{} ≥ {}",
            s.max_true_heat_flux_w_m2,
            s.q_danger_w_m2
        );
        assert!(s.max_heat_flux_w_m2 < s.q_danger_w_m2);
    }
    let (dw, dn) = (
        wide.min_fire_distance_m.unwrap(),
        narrow.min_fire_distance_m.unwrap(),
    );
    assert!(dw > dn + 0.5, "wide margin {dw} m, narrow {dn} m");
    assert!(wide.path_length_m > narrow.path_length_m);
    // The narrow pass still keeps the robot out of the fire itself.
    assert!(dn > narrow.fires[0].radius_m);
}

#[test]
fn wall_the_plan_changes_at_ignition_and_the_robot_walks_in_the_shadow() {
    let s = run("wall");
    assert_safe_and_exposed(&s);
    assert!(
        s.replans >= 1,
        "the plan must change when the fire ignites: {s:?}"
    );
    assert_eq!(s.fires.len(), 1, "{:?}", s.fires);
    // In the open, the straight line from (-5, 1.6) to (5, 1.6) would pass inside the fire's
    // safe distance (1.6 m from it); behind the wall the robot still walks it, without a detour.
    let unshadowed_safe = s.fires[0].safe_distance_m;
    assert!(
        unshadowed_safe > 1.6,
        "the open-field safe distance {unshadowed_safe} m"
    );
    assert!(
        s.path_length_m < 11.0,
        "no detour around the fire: {} m",
        s.path_length_m
    );
    // Where it passes the wall it is in the wall's shadow: no modelled heat reaches it there.
    // (How near it passes is the cost's choice: with C = 1 + β·O and β = 10 the cheapest route
    // rises to where the shadow is wider, about 2.05 m from the fire, against the open-field
    // safe distance of about 1.9 m; see docs/method.md, "The wall experiment".)
    let (spec, flux) = s.heat_flux.as_ref().expect("the last heat-flux grid");
    let along_the_wall: Vec<_> = s.trajectory.iter().filter(|p| p.x.abs() <= 2.0).collect();
    assert!(!along_the_wall.is_empty(), "{:?}", s.trajectory);
    for p in &along_the_wall {
        let cell = spec.cell_of(p.x, p.y).expect("in the map");
        assert_eq!(flux[spec.index(cell)], 0.0, "heat at {p}");
    }
    assert!(s.max_true_heat_flux_w_m2 < s.q_danger_w_m2);
}

/// `demo --ros2`: the whole loop through the ROS 2 face. The simulated Spot publishes its
/// cameras, LiDAR and TF as ROS 2 messages only; perception and the field hear them through the
/// robot side. The mission is as safe as on firefield's own keys, and the fire is found.
#[test]
fn wall_through_the_ros2_face_the_mission_is_as_safe() {
    let scenario = Scenario::builtin("wall").unwrap();
    let s = run_scenario_with(&scenario, Some(firefield_services::Ros2Options::new(0)));
    assert_safe_and_exposed(&s);
    assert_eq!(s.fires.len(), 1, "{:?}", s.fires);
    assert!(s.replans >= 1, "the plan changes at ignition: {s:?}");
}

#[test]
fn wall_approach_the_robot_hugs_the_wall_inside_the_open_field_safe_distance() {
    let s = run("wall-approach");
    assert_safe_and_exposed(&s);
    assert!(s.replans >= 1, "{s:?}");
    assert_eq!(s.fires.len(), 1, "{:?}", s.fires);
    let closest = s.min_fire_distance_m.unwrap();
    assert!(
        closest < s.fires[0].safe_distance_m - 0.3,
        "passes at {closest} m, safe distance {} m",
        s.fires[0].safe_distance_m
    );
    assert!(s.max_true_heat_flux_w_m2 < s.q_danger_w_m2);
}

/// The wall-approach test above holds for the noise of its own stamps. From the release demo,
/// which starts at the wall clock's time, the closest pass spread from 1.15 to 1.55 m over 14
/// runs (safe distance about 1.7 m): the experiment's point, as the issue states it, is that
/// every mission passes inside the open-field safe distance, safely, whatever the noise.
#[test]
fn wall_approach_with_other_noise_still_passes_inside_the_safe_distance() {
    let scenario = Scenario::builtin("wall-approach").unwrap();
    for start_ns in [START_NS + 7_777_000_000_003, START_NS + 31_415_926_535_897] {
        let s = run_scenario_at(&scenario, None, start_ns);
        assert_safe_and_exposed(&s);
        assert_eq!(s.fires.len(), 1, "start {start_ns}: {:?}", s.fires);
        let closest = s.min_fire_distance_m.unwrap();
        assert!(
            closest < s.fires[0].safe_distance_m,
            "start {start_ns}: passes at {closest} m, safe distance {} m",
            s.fires[0].safe_distance_m
        );
    }
}

#[test]
fn burning_box_its_own_box_does_not_shade_it_and_the_robot_keeps_away() {
    let s = run("burning-box");
    assert_safe_and_exposed(&s);
    assert_eq!(s.fires.len(), 1, "{:?}", s.fires);
    let fire = &s.fires[0];
    assert!(fire.x_m.hypot(fire.y_m) < 0.3, "{fire:?}");
    // Beside each face of the 1 m box, 0.15 m out, the heat is the fire's: lethal, not the
    // 0 W/m^2 of a box that shades itself.
    let (spec, flux) = s.heat_flux.as_ref().expect("the last heat-flux grid");
    for (x, y) in [(0.65, 0.0), (-0.65, 0.0), (0.0, 0.65), (0.0, -0.65)] {
        let q = flux[spec.index(spec.cell_of(x, y).unwrap())];
        assert!(f64::from(q) >= s.q_danger_w_m2, "{q} W/m^2 at ({x}, {y})");
    }
    let closest = s.min_fire_distance_m.unwrap();
    assert!(
        closest > fire.safe_distance_m,
        "passes at {closest} m, safe distance {} m",
        fire.safe_distance_m
    );
}

#[test]
fn two_fires_are_both_found_and_avoided() {
    let s = run("two-fires");
    assert_safe_and_exposed(&s);
    assert_eq!(s.fires.len(), 2, "{:?}", s.fires);
    assert!(s.max_true_heat_flux_w_m2 < s.q_danger_w_m2);
}

#[test]
fn with_spot_s_footprint_every_mission_keeps_its_body_out_of_the_danger() {
    // Spot's body is 1.1 × 0.5 m: a radius of 0.6 m around its centre. Obstacles and the
    // thermally lethal zone are both inflated by it.
    for name in [
        "wide-margin",
        "narrow-margin",
        "wall",
        "wall-approach",
        "two-fires",
        "burning-box",
    ] {
        let mut scenario = Scenario::builtin(name).unwrap();
        scenario.field.robot_radius_m = 0.6;
        let s = run_scenario(&scenario);
        // A body 1.2 m wide may find no way between two fires: refusing to plan is safe, and
        // then only what the robot received is checked.
        if name == "two-fires" && s.final_state.as_deref() == Some("no_path") {
            assert!(s.max_true_heat_flux_w_m2 < s.q_danger_w_m2, "{s:?}");
            continue;
        }
        assert_safe_and_exposed(&s);
        // Its centre keeps the safe distance plus its radius from every fire it found, unless
        // a wall's shadow covers it.
        if !name.starts_with("wall") {
            for f in &s.fires {
                let closest = s
                    .trajectory
                    .iter()
                    .map(|p| (p.x - f.x_m).hypot(p.y - f.y_m))
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    closest > f.safe_distance_m + 0.6 - 0.3,
                    "{name}: {closest} m from a fire of safe distance {} m",
                    f.safe_distance_m
                );
            }
        }
    }
}

/// The robot of a fleet's summary.
fn robot<'a>(s: &'a DemoSummary, id: &str) -> &'a firefield_services::RobotSummary {
    s.robots.iter().find(|r| r.robot_id == id).unwrap()
}

#[test]
fn fleet_a_robot_without_a_thermal_camera_goes_around_a_fire_another_saw() {
    let scenario = Scenario::builtin("fleet").unwrap();
    let s = run_scenario(&scenario);
    let ids: Vec<&str> = s.robots.iter().map(|r| r.robot_id.as_str()).collect();
    assert_eq!(ids, ["spot1", "spot2", "spot3", "spot4"], "{s:?}");
    assert!(s.reached_goal, "every robot with a goal reached it: {s:?}");
    let safe = s.fires.first().map(|f| f.safe_distance_m).unwrap();
    let blind = robot(&s, "spot1");
    assert!(!blind.thermal_camera);
    assert_eq!(blind.own_fires, 0, "it saw nothing itself: {blind:?}");
    assert!(blind.reached_goal, "{blind:?}");
    assert!(
        blind.max_heat_flux_w_m2 > 0.0,
        "its field models the fleet's fire: {blind:?}"
    );
    assert!(
        blind.min_fire_distance_m.unwrap() > safe,
        "{blind:?} passed within the safe distance {safe} m"
    );
    assert!(blind.max_true_heat_flux_w_m2 < s.q_danger_w_m2, "{blind:?}");
    let spotter = robot(&s, "spot2");
    assert_eq!(
        spotter.own_fires, 1,
        "the spotter saw the fire: {spotter:?}"
    );
    for r in &s.robots {
        assert!(r.max_true_heat_flux_w_m2 < s.q_danger_w_m2, "{r:?}");
    }

    // Alone, nobody sees the fire: the same robot walks straight at it. (What the fleet's map
    // is for: a robot without a camera is blind to a fire nobody reports.)
    let mut alone = scenario;
    alone.robots.retain(|r| r.robot_id == "spot1");
    let s = run_scenario(&alone);
    let blind = robot(&s, "spot1");
    assert_eq!(blind.max_heat_flux_w_m2, 0.0, "{blind:?}");
    assert!(blind.min_fire_distance_m.unwrap() < 1.0, "{blind:?}");
}
