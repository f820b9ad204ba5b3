use super::*;
use nalgebra::{Translation3, UnitQuaternion, Vector3};

fn obs(x: f64, y: f64, r: f64) -> Observation {
    Observation {
        fire: Fire::from_radius(x, y, r).unwrap(),
        z_m: 0.3,
    }
}

/// A thermal camera at (-3, 0, 0.5) looking along +x (optical z = map x).
fn view_towards_origin() -> ThermalView {
    // Optical frame: z forward, x right, y down. Map: x forward, y left, z up.
    let rotation = UnitQuaternion::from_matrix(&nalgebra::Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    ));
    let pose = Isometry3::from_parts(Translation3::from(Vector3::new(-3.0, 0.0, 0.5)), rotation);
    ThermalView::frustum(
        pose,
        CameraModel::pinhole(160, 120, 144.0, 144.0, 79.5, 59.5).unwrap(),
        10.0,
    )
}

#[test]
fn fires_persist_when_the_robot_looks_away() {
    let mut map = FireMap::new(FireMapParams::default());
    let c = map.observe(1, &[obs(0.0, 0.0, 0.4)], None);
    assert_eq!(c.added, vec![0]);
    // Nothing observed, no view: the fire stays.
    assert!(map.observe(2, &[], None).is_empty());
    assert_eq!(map.fires().len(), 1);
}

#[test]
fn re_observation_smooths_position_and_radius() {
    let mut map = FireMap::new(FireMapParams::default());
    map.observe(1, &[obs(0.0, 0.0, 0.4)], None);
    let c = map.observe(2, &[obs(0.5, 0.0, 0.6)], None);
    assert_eq!(c.updated, vec![0]);
    let f = &map.fires()[0];
    assert!((f.fire.x_m - 0.15).abs() < 1e-12);
    assert!((f.fire.radius_m - 0.46).abs() < 1e-12);
    assert_eq!((f.n_observations, f.last_seen_ns), (2, 2));
    // Power follows the smoothed radius.
    assert!((f.fire.power_w - crate::fire::power_from_radius_w(0.46)).abs() < 1e-6);
    // Far away: a second fire.
    let c = map.observe(3, &[obs(5.0, 5.0, 0.3)], None);
    assert_eq!(c.added, vec![1]);
}

#[test]
fn the_modelled_fire_follows_its_estimate_in_steps() {
    let mut map = FireMap::new(FireMapParams::default());
    map.observe(1, &[obs(0.0, 0.0, 0.4)], None);
    let modelled = map.fires()[0].fire;
    // Observations scattered by a centimetre and a percent around the fire: the estimate
    // moves, the modelled fire (the field's) does not.
    let scatter = [
        (0.01, 0.0, 0.404),
        (-0.01, 0.01, 0.397),
        (0.0, -0.01, 0.403),
    ];
    for (t, &(x, y, r)) in (2..).zip(scatter.iter().cycle().take(30)) {
        let c = map.observe(t, &[obs(x, y, r)], None);
        assert_eq!(c.updated, vec![0], "a re-observation is reported");
        assert_eq!(map.fires()[0].fire, modelled);
    }
    let wandered = map.fires()[0].estimate();
    assert_ne!(wandered, modelled);
    assert!(wandered.x_m.abs() < 0.01 && (wandered.radius_m - 0.4).abs() < 0.004);
    // The fire moves 20 cm: the modelled fire follows once the estimate is 5 cm away, and
    // the first step already takes all of the estimate.
    let mut t = 100;
    while map.fires()[0].fire == modelled {
        t += 1;
        assert!(t < 110, "the modelled fire never followed");
        map.observe(t, &[obs(0.2, 0.0, 0.4)], None);
    }
    let f = &map.fires()[0];
    assert!(f.fire.x_m >= 0.05 && f.estimate.is_none(), "{f:?}");
    // So does a fire that grows, on its radius alone: an estimate of 0.409 m (2.25 % more)
    // is within the step, the next one, 0.4213 m, is not.
    let mut map = FireMap::new(FireMapParams::default());
    map.observe(1, &[obs(0.0, 0.0, 0.4)], None);
    map.observe(2, &[obs(0.0, 0.0, 0.43)], None);
    assert_eq!(
        map.fires()[0].fire.radius_m,
        0.4,
        "2.25 % is within the step"
    );
    map.observe(3, &[obs(0.0, 0.0, 0.45)], None);
    let f = &map.fires()[0];
    assert!((f.fire.radius_m - 0.4213).abs() < 1e-12, "{f:?}");
    // Zero steps: the modelled fire is the estimate, always.
    let mut map = FireMap::new(FireMapParams {
        follow_m: 0.0,
        follow_radius: 0.0,
        ..FireMapParams::default()
    });
    map.observe(1, &[obs(0.0, 0.0, 0.4)], None);
    map.observe(2, &[obs(0.001, 0.0, 0.4)], None);
    assert!((map.fires()[0].fire.x_m - 0.0003).abs() < 1e-12);
}

#[test]
fn a_fire_map_saved_before_the_estimates_loads_with_the_default_steps() {
    let mut map = FireMap::new(FireMapParams::default());
    map.observe(1, &[obs(0.0, 0.0, 0.4)], None);
    map.observe(2, &[obs(0.01, 0.0, 0.4)], None);
    let mut json = serde_json::to_value(&map).unwrap();
    // What the state file of an older service held: no steps, no estimates.
    let params = json["params"].as_object_mut().unwrap();
    params.remove("follow_m");
    params.remove("follow_radius");
    json["fires"][0].as_object_mut().unwrap().remove("estimate");
    let old: FireMap = serde_json::from_value(json).unwrap();
    assert_eq!(old.params, FireMapParams::default());
    assert_eq!(old.fires()[0].estimate(), old.fires()[0].fire);
    // And today's round-trips, estimates and all.
    let text = serde_json::to_string(&map).unwrap();
    assert_eq!(serde_json::from_str::<FireMap>(&text).unwrap(), map);
}

#[test]
fn a_fire_seen_cold_is_cleared() {
    let mut map = FireMap::new(FireMapParams::default());
    map.observe(1, &[obs(0.0, 0.0, 0.4)], None);
    let view = view_towards_origin();
    assert_eq!(
        view.visibility(&Point3::new(0.0, 0.0, 0.3)),
        Visibility::Visible
    );
    assert!(
        map.observe(2, &[], Some(&view as &dyn Sees))
            .cleared
            .is_empty()
    );
    assert_eq!(
        map.observe(3, &[], Some(&view as &dyn Sees)).cleared,
        vec![0]
    );
    assert!(map.fires().is_empty());
}

#[test]
fn a_fire_out_of_view_or_occluded_is_kept() {
    let mut map = FireMap::new(FireMapParams::default());
    map.observe(1, &[obs(0.0, 5.0, 0.4)], None);
    let view = view_towards_origin();
    assert_eq!(
        view.visibility(&Point3::new(0.0, 5.0, 0.3)),
        Visibility::OutsideView
    );
    for t in 2..10 {
        assert!(map.observe(t, &[], Some(&view as &dyn Sees)).is_empty());
    }
    // A wall 1 m in front of the camera occludes a fire at the origin.
    let mut map = FireMap::new(FireMapParams::default());
    map.observe(1, &[obs(0.0, 0.0, 0.4)], None);
    let mut view = view_towards_origin();
    let wall: Vec<Point3<f64>> = (-60..=60)
        .flat_map(|i| {
            (-60..=60).map(move |j| Point3::new(f64::from(i) * 0.02, f64::from(j) * 0.02, 1.0))
        })
        .collect();
    view.set_depth(&wall);
    assert_eq!(
        view.visibility(&Point3::new(0.0, 0.0, 0.3)),
        Visibility::Occluded
    );
    for t in 2..10 {
        assert!(map.observe(t, &[], Some(&view as &dyn Sees)).is_empty());
    }
    assert_eq!(map.fires().len(), 1);
}

#[test]
fn operator_fires_are_kept_until_an_operator_clears_them() {
    let mut map = FireMap::new(FireMapParams::default());
    let id = map.add_operator(1, 0.0, 0.0, 50_000.0).unwrap();
    let view = view_towards_origin();
    for t in 2..10 {
        assert!(
            map.observe(t, &[], Some(&view as &dyn Sees))
                .cleared
                .is_empty()
        );
    }
    // Re-observing it does not move it.
    map.observe(11, &[obs(0.3, 0.0, 0.2)], None);
    assert_eq!(map.fires()[0].fire.x_m, 0.0);
    assert!(map.clear(id));
    assert!(!map.clear(id));
    assert!(map.add_operator(1, f64::NAN, 0.0, 1.0).is_err());
}
