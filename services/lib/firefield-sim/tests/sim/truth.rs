//! The simulator's truth: the heat flux the robot would really receive.

use nalgebra::Point2;

use crate::common::{at, sim};

#[test]
fn a_lit_device_gives_its_calibrated_flux_falling_with_the_inverse_square() {
    let sim = sim("wide-margin");
    let now = at(1.0);
    assert!((sim.true_heat_flux_w_m2(0.45, 0.0, now) - 6400.0).abs() < 1e-9);
    assert!((sim.true_heat_flux_w_m2(0.0, -0.45, now) - 6400.0).abs() < 1e-9);
    assert!((sim.true_heat_flux_w_m2(0.9, 0.0, now) - 1600.0).abs() < 1e-9);
    let q3 = sim.true_heat_flux_w_m2(-1.8, 2.4, now);
    assert!((q3 - 6400.0 * (0.45_f64 / 3.0).powi(2)).abs() < 1e-9);
    // Clamped at 0.2 m.
    let q_max = 6400.0 * (0.45_f64 / 0.2).powi(2);
    assert!((sim.true_heat_flux_w_m2(0.0, 0.0, now) - q_max).abs() < 1e-9);
    assert!((sim.true_heat_flux_w_m2(0.1, 0.0, now) - q_max).abs() < 1e-9);
    assert_eq!(sim.lit_devices(now), vec![Point2::origin()]);
}

#[test]
fn an_unlit_device_gives_nothing() {
    let sim = sim("fire-off");
    assert_eq!(sim.true_heat_flux_w_m2(0.45, 0.0, at(10.0)), 0.0);
    assert!(sim.lit_devices(at(10.0)).is_empty());
}

#[test]
fn the_wall_shadows_the_fire_after_ignition() {
    let sim = sim("wall");
    // Before ignition at 5 s nothing burns.
    assert_eq!(sim.true_heat_flux_w_m2(0.0, -1.0, at(4.9)), 0.0);
    assert!(sim.lit_devices(at(4.9)).is_empty());
    let now = at(5.0);
    assert!((sim.true_heat_flux_w_m2(0.0, -1.0, now) - 6400.0 * 0.45 * 0.45).abs() < 1e-9);
    // Behind the wall (y > 1.05 within its shadow): zero.
    for x in [-2.5, -1.5, 0.0, 1.0, 2.5] {
        assert_eq!(sim.true_heat_flux_w_m2(x, 1.6, now), 0.0, "x = {x}");
    }
    assert_eq!(
        sim.true_heat_flux_w_m2(0.0, 1.0, now),
        0.0,
        "inside the wall"
    );
    // Past the shadow's edge (the line from the fire through the wall's end), lit again.
    assert!(sim.true_heat_flux_w_m2(4.0, 1.6, now) > 0.0);
    assert!(sim.true_heat_flux_w_m2(0.0, 0.9, now) > 0.0);
}

#[test]
fn fires_add_up() {
    let sim = sim("two-fires");
    let now = at(1.0);
    // Midway between (0, 0) and (0, -4): two times the flux at 2 m.
    let q = sim.true_heat_flux_w_m2(0.0, -2.0, now);
    assert!(
        (q - 2.0 * 6400.0 * (0.45_f64 / 2.0).powi(2)).abs() < 1e-9,
        "{q}"
    );
    assert_eq!(sim.lit_devices(now).len(), 2);
}
