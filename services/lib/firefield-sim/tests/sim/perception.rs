//! The perception pipeline (core registration → map frame → core DBSCAN detection) on the
//! simulator's images finds the lit device, and nothing else.

use crate::common::{at, perceive_sim, sim_at};

const PAPER_POWER_W: f64 = 78_500.0;

/// Robot positions around the device at the origin, and how far (rad) the robot's heading is
/// turned away from the device (the thermal camera sees ±25°).
const VIEWS: [(f64, f64, f64); 8] = [
    (-3.0, 0.0, 0.0),
    (-2.0, 0.0, 0.0),
    (-1.6, 0.3, 0.1),
    (-4.5, 0.5, 0.1),
    (-3.5, -1.5, -0.2),
    (2.5, 1.0, 0.15),
    (0.3, -3.0, 0.0),
    (-5.0, 0.0, 0.0),
];

fn looking(x: f64, y: f64, off: f64) -> f64 {
    (-y).atan2(-x) + off
}

/// The perception pipeline's fire in one frame: its fit, its size and the next cluster's size.
fn checked_fire(sim: &firefield_sim::Sim, t_s: f64, what: &str) -> firefield_core::fire::Fire {
    let p = perceive_sim(sim, at(t_s));
    let d = &p.detection;
    let fire_id = d.fire.unwrap_or_else(|| panic!("{what} t {t_s}: no fire"));
    let c = d.clusters.iter().find(|c| c.id == fire_id).unwrap();
    let f = c.fire();
    let off = f.x_m.hypot(f.y_m);
    let ratio = f.power_w / PAPER_POWER_W;
    assert!(off < 0.3, "{what} t {t_s}: fire centre {off} m off");
    assert!(
        (0.5..2.0).contains(&ratio),
        "{what} t {t_s}: {} kW",
        f.power_w / 1000.0
    );
    assert!(c.n_points >= 100, "{what} t {t_s}: {} points", c.n_points);
    // Saturated like the paper's camera, and still hot.
    assert!(
        (465.0..=465.7).contains(&c.max_temperature_k),
        "{}",
        c.max_temperature_k
    );
    // Blobs of stereo outliers are far smaller than the fire.
    let second = d
        .clusters
        .iter()
        .filter(|o| o.id != fire_id)
        .map(|o| o.n_points)
        .max()
        .unwrap_or(0);
    assert!(
        second * 10 < c.n_points,
        "{what} t {t_s}: second cluster {second}"
    );
    f
}

#[test]
fn a_lit_device_in_view_is_found_at_its_place_with_the_papers_power() {
    for (i, &(x, y, off)) in VIEWS.iter().enumerate() {
        let sim = sim_at("wide-margin", x, y, looking(x, y, off));
        for t_s in [1.0, 1.1, 7.25] {
            checked_fire(&sim, t_s, &format!("view {i}"));
        }
    }
}

#[test]
fn the_fit_holds_frame_after_frame_up_to_5_m() {
    // Fresh noise every frame: every frame must pass, not just a lucky one.
    for r in [2.0, 3.5, 5.0] {
        let (x, y) = (-0.8 * r, 0.6 * r);
        let sim = sim_at("narrow-margin", x, y, looking(x, y, 0.05));
        for k in 0..20 {
            checked_fire(&sim, 0.05 * f64::from(k), &format!("{r} m"));
        }
    }
}

#[test]
fn from_close_up_the_fit_gives_the_papers_fire() {
    // 0.9 m from the centre, as the paper's robot came: R ≈ 0.34 m, P ≈ 78.5 kW.
    let sim = sim_at("wide-margin", -0.9, 0.0, 0.0);
    let f = checked_fire(&sim, 2.0, "0.9 m");
    assert!((f.power_w / PAPER_POWER_W - 1.0).abs() < 0.15, "{f:?}");
    assert!((f.radius_m - 0.342).abs() < 0.03, "{f:?}");
}

#[test]
fn far_away_the_fire_is_still_placed_right_but_looks_bigger() {
    // Stereo noise grows with the square of the range and widens the hot cluster's box.
    let near = perceive_sim(&sim_at("wide-margin", -2.0, 0.0, 0.0), at(1.0));
    let far = perceive_sim(
        &sim_at("wide-margin", -6.5, 2.0, looking(-6.5, 2.0, 0.0)),
        at(1.0),
    );
    let (near, far) = (
        near.detection.fire().unwrap(),
        far.detection.fire().unwrap(),
    );
    assert!(far.x_m.hypot(far.y_m) < 0.3, "{far:?}");
    assert!(far.power_w > near.power_w, "{near:?} {far:?}");
}

#[test]
fn an_unlit_device_gives_no_hot_point() {
    for &(x, y, off) in &VIEWS {
        let sim = sim_at("fire-off", x, y, looking(x, y, off));
        let p = perceive_sim(&sim, at(3.0));
        assert_eq!(p.detection.n_hot, 0);
        assert!(p.detection.clusters.is_empty() && p.detection.fire.is_none());
        // The device is seen (depth points on the tray) and reads ambient.
        let on_tray = p
            .points
            .iter()
            .zip(&p.temperature_k)
            .filter(|(q, t)| q.x.abs() < 0.2 && q.y.abs() < 0.15 && q.z > 0.05 && !t.is_nan())
            .count();
        assert!(on_tray > 0, "tray not seen from ({x}, {y})");
        assert!(p.stats.n_with_temperature > 5_000);
    }
}

#[test]
fn a_lit_device_out_of_view_gives_no_cluster() {
    // Facing away, and facing sideways.
    for (x, y, yaw) in [
        (-3.0, 0.0, std::f64::consts::PI),
        (-3.0, 0.0, 1.2),
        (0.0, 4.0, 1.57),
    ] {
        let sim = sim_at("wide-margin", x, y, yaw);
        let p = perceive_sim(&sim, at(2.0));
        assert!(p.detection.clusters.is_empty(), "({x}, {y}, {yaw})");
        assert_eq!(p.detection.n_hot, 0);
    }
}

#[test]
fn the_wall_fire_appears_at_ignition() {
    // Where the robot is at ignition, walking from the start towards the device.
    let sim = sim_at("wall", -3.0, 0.0, 0.0);
    assert_eq!(perceive_sim(&sim, at(4.9)).detection.n_hot, 0);
    let p = perceive_sim(&sim, at(5.1));
    let f = p.detection.fire().expect("the fire is seen at ignition");
    assert!(f.x_m.hypot(f.y_m) < 0.3);
    // From behind the wall's middle the fire is occluded.
    let hidden = sim_at("wall", 0.0, 2.5, -std::f64::consts::FRAC_PI_2);
    assert_eq!(perceive_sim(&hidden, at(10.0)).detection.n_hot, 0);
}

#[test]
fn both_fires_are_found_when_both_are_in_view() {
    // From (-4, -2) facing +x both devices, at (0, 0) and (0, -4), are within ±25°.
    let sim = sim_at("two-fires", -5.0, -2.0, 0.0);
    let p = perceive_sim(&sim, at(1.0));
    let big: Vec<_> = p
        .detection
        .clusters
        .iter()
        .filter(|c| c.n_points >= 50)
        .map(firefield_core::detect::Cluster::fire)
        .collect();
    assert_eq!(big.len(), 2, "{big:?}");
    for (dx, dy) in [(0.0, 0.0), (0.0, -4.0)] {
        assert!(
            big.iter().any(|f| (f.x_m - dx).hypot(f.y_m - dy) < 0.3),
            "no fire near ({dx}, {dy}): {big:?}"
        );
    }
}
