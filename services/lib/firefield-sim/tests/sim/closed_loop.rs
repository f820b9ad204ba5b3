//! The whole loop, offline: the simulator's sensors → perception (core registration and
//! detection) → the field (core height grid, fire memory, Algorithm 1) → the planner (core A*)
//! → the simulator walks the path. Each built-in scenario shows what it was made to show.

use firefield_core::detect::Detection;
use firefield_core::field::{Field, HeightGrid, LineOfSight};
use firefield_core::firemap::{FireMap, FireMapParams, Observation};
use firefield_core::plan::CostMap;
use firefield_proto::msg::Path;
use firefield_sim::{Scenario, Sim};
use nalgebra::{Point2, Point3};

use crate::common::{START_NS, at, perceive_sim};

/// Clusters smaller than this are stereo-outlier blobs, not fires.
const MIN_FIRE_POINTS: usize = 20;
const TICK_S: f64 = 0.5;

#[derive(Debug)]
pub struct Outcome {
    pub reached: bool,
    pub blocked: bool,
    pub time_s: f64,
    pub trajectory: Vec<Point2<f64>>,
    /// The path planned at each tick.
    pub paths: Vec<(f64, Vec<[f64; 2]>)>,
    pub max_true_flux_w_m2: f64,
    pub fires: Vec<(f64, f64, f64)>,
}

fn observations(d: &Detection) -> Vec<Observation> {
    d.clusters
        .iter()
        .filter(|c| c.n_points >= MIN_FIRE_POINTS)
        .map(|c| Observation {
            fire: c.fire(),
            z_m: c.centroid[2],
        })
        .collect()
}

pub fn run(scenario: &Scenario) -> Outcome {
    let mut sim = Sim::new(scenario, START_NS).unwrap();
    let spec = scenario.map.spec().unwrap();
    let params = scenario.field.params().unwrap();
    let goal = Point2::from(scenario.goal.unwrap());
    let mut heights = HeightGrid::new(spec);
    let mut fires = FireMap::new(FireMapParams::default());
    let mut out = Outcome {
        reached: false,
        blocked: false,
        time_s: 0.0,
        trajectory: Vec::new(),
        paths: Vec::new(),
        max_true_flux_w_m2: 0.0,
        fires: Vec::new(),
    };
    let mut t_s = 0.0;
    while t_s <= scenario.max_time_s {
        let now = at(t_s);
        sim.step(now);
        let here = sim.xy();
        out.trajectory.push(here);
        out.max_true_flux_w_m2 = out
            .max_true_flux_w_m2
            .max(sim.true_heat_flux_w_m2(here.x, here.y, now));
        if (here.x - goal.x).hypot(here.y - goal.y) < 0.3 && !sim.is_following() {
            out.reached = true;
            break;
        }
        if sim.is_blocked() {
            out.blocked = true;
            break;
        }
        let cloud = sim.lidar(now).xyz().unwrap();
        let pts: Vec<Point3<f64>> = cloud
            .iter()
            .map(|p| Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
            .collect();
        heights.insert(&pts);
        let perceived = perceive_sim(&sim, now);
        fires.observe(now, &observations(&perceived.detection), None);
        let field = Field::compute(
            &heights,
            here,
            &fires.active(),
            params,
            LineOfSight::Bresenham,
        );
        let costs = CostMap::new(spec, field.occupancy.clone(), scenario.field.beta).unwrap();
        if let Ok(plan) = costs.plan(here, goal) {
            let poses: Vec<[f64; 2]> = plan.poses(&spec).iter().map(|p| [p.x, p.y]).collect();
            sim.follow(&Path {
                stamp_ns: now,
                frame_id: "map".to_owned(),
                robot_id: scenario.robot_id.clone(),
                goal_id: scenario.name.clone(),
                poses: poses.clone(),
                length_m: plan.length_m,
                cost: plan.cost,
                max_heat_flux_w_m2: 0.0,
                heat_dose_j_m2: 0.0,
            });
            out.paths.push((t_s, poses));
        }
        t_s += TICK_S;
    }
    out.time_s = t_s;
    out.fires = fires
        .active()
        .iter()
        .map(|f| (f.x_m, f.y_m, f.power_w))
        .collect();
    out
}

fn min_distance(trajectory: &[Point2<f64>], to: Point2<f64>) -> f64 {
    trajectory
        .iter()
        .map(|p| (p.x - to.x).hypot(p.y - to.y))
        .fold(f64::INFINITY, f64::min)
}

fn builtin(name: &str) -> Outcome {
    let o = run(&Scenario::builtin(name).unwrap());
    println!(
        "{name}: reached {} in {:.1} s, min distance to (0,0) {:.2} m, max true flux {:.0} W/m², fires {:?}",
        o.reached,
        o.time_s,
        min_distance(&o.trajectory, Point2::origin()),
        o.max_true_flux_w_m2,
        o.fires
    );
    o
}

#[test]
fn fire_off_walks_straight_over_the_device() {
    let o = builtin("fire-off");
    assert!(o.reached && !o.blocked);
    assert!(o.fires.is_empty());
    assert!(min_distance(&o.trajectory, Point2::origin()) < 0.3);
    assert!(o.time_s < 12.0, "{}", o.time_s);
}

#[test]
fn a_wide_margin_keeps_further_from_the_fire_than_a_narrow_one() {
    let wide = builtin("wide-margin");
    let narrow = builtin("narrow-margin");
    for o in [&wide, &narrow] {
        assert!(o.reached && !o.blocked);
        assert_eq!(o.fires.len(), 1, "{:?}", o.fires);
        let (x, y, p) = o.fires[0];
        assert!(
            x.hypot(y) < 0.3 && (40e3..160e3).contains(&p),
            "{:?}",
            o.fires
        );
    }
    let (d_wide, d_narrow) = (
        min_distance(&wide.trajectory, Point2::origin()),
        min_distance(&narrow.trajectory, Point2::origin()),
    );
    assert!(d_wide > d_narrow + 0.3, "{d_wide} {d_narrow}");
    assert!(d_narrow > 0.6, "{d_narrow}");
    // The truth along the walked path stays below each scenario's danger threshold.
    assert!(
        wide.max_true_flux_w_m2 < 2500.0 / 3.0,
        "{}",
        wide.max_true_flux_w_m2
    );
    assert!(
        narrow.max_true_flux_w_m2 < 2500.0 / 0.5,
        "{}",
        narrow.max_true_flux_w_m2
    );
}

/// The `y` where a path or trajectory crosses `x`, if it does.
fn y_at(points: impl IntoIterator<Item = Point2<f64>>, x: f64) -> Option<f64> {
    let points: Vec<Point2<f64>> = points.into_iter().collect();
    points
        .windows(2)
        .find(|w| w[0].x < x && w[1].x >= x)
        .map(|w| 0.5 * (w[0].y + w[1].y))
}

#[test]
fn the_wall_shelters_the_path_after_ignition() {
    let o = builtin("wall-approach");
    assert!(o.reached && !o.blocked);
    assert_eq!(o.fires.len(), 1, "{:?}", o.fires);
    // Before ignition (5 s) the plan goes straight over the device...
    for (t, p) in o.paths.iter().filter(|(t, _)| *t < 5.0) {
        assert!(p.iter().all(|q| q[1].abs() < 0.2), "t {t}");
    }
    // ...after it, the plan and the walk pass behind the wall, right next to it (the wall is at
    // y in [0.95, 1.05]), rather than around the fire at a large distance.
    let after: Vec<_> = o.paths.iter().filter(|(t, _)| *t >= 5.5).collect();
    assert!(!after.is_empty());
    let first = after[0].1.iter().copied().map(Point2::from);
    let y = y_at(first, 0.0).unwrap();
    assert!((1.05..1.6).contains(&y), "{y}");
    let walked = y_at(o.trajectory.iter().copied(), 0.0).unwrap();
    assert!((1.05..1.6).contains(&walked), "{walked}");
    assert!(
        o.max_true_flux_w_m2 < 2500.0 / 3.0,
        "{}",
        o.max_true_flux_w_m2
    );
}

#[test]
fn two_fires_the_path_threads_between_them() {
    let o = builtin("two-fires");
    assert!(o.reached && !o.blocked);
    assert_eq!(o.fires.len(), 2, "{:?}", o.fires);
    // Where it crossed x = 0: between the devices at y = 0 and y = -4.
    let crossing = y_at(o.trajectory.iter().copied(), 0.0).unwrap();
    assert!((-3.2..-0.8).contains(&crossing), "{crossing}");
    assert!(o.max_true_flux_w_m2 < 2500.0, "{}", o.max_true_flux_w_m2);
}
