//! What the gateway knows of each robot, as seen on Zenoh, and its JSON views.

use std::collections::BTreeMap;
use std::sync::{Arc, PoisonError, RwLock};
use std::time::Instant;

use base64::Engine as _;
use firefield_core::fire::safe_distance_m;
use firefield_proto::keys::Service;
use firefield_proto::msg::{
    FieldConfig, FireSource, Fires, FleetFires, Goal, Grid, GridEncoding, Path, Pose, Status,
};
use serde::Serialize;
use serde_json::{Value, json};
use tokio::sync::broadcast;

/// A value and when the gateway received it.
#[derive(Debug, Clone)]
pub(crate) struct Timed<T> {
    pub value: T,
    pub at: Instant,
}

impl<T> Timed<T> {
    pub fn now(value: T) -> Self {
        Self {
            value,
            at: Instant::now(),
        }
    }

    fn age_s(&self) -> f64 {
        self.at.elapsed().as_secs_f64()
    }
}

/// One robot, as far as the gateway has seen it.
#[derive(Debug, Default)]
pub(crate) struct Robot {
    /// Services with a liveliness token now (a service once seen and gone is `false`).
    pub services: BTreeMap<Service, bool>,
    pub pose: Option<Timed<Pose>>,
    pub goal: Option<Timed<Goal>>,
    pub path: Option<Timed<Path>>,
    pub status: Option<Timed<Status>>,
    /// The robot's own last report (`state/status`: `link_lost`, `following` again).
    pub own_status: Option<Timed<Status>>,
    pub fires: Option<Timed<Fires>>,
    pub config: Option<Timed<FieldConfig>>,
    pub occupancy: Option<Timed<Arc<Grid>>>,
    pub heat_flux: Option<Timed<Arc<Grid>>>,
    pub last_seen: Option<Instant>,
}

/// One of a robot's grids.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Layer {
    Occupancy,
    HeatFlux,
}

impl Layer {
    fn slot(self, robot: &mut Robot) -> &mut Option<Timed<Arc<Grid>>> {
        match self {
            Self::Occupancy => &mut robot.occupancy,
            Self::HeatFlux => &mut robot.heat_flux,
        }
    }

    fn of(self, robot: &Robot) -> Option<&Timed<Arc<Grid>>> {
        match self {
            Self::Occupancy => robot.occupancy.as_ref(),
            Self::HeatFlux => robot.heat_flux.as_ref(),
        }
    }

    fn of_mut(self, robot: &mut Robot) -> Option<&mut Timed<Arc<Grid>>> {
        self.slot(robot).as_mut()
    }
}

/// Which piece of a robot's state changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Pose,
    Goal,
    Path,
    Status,
    /// The robot's own report (`state/status`).
    RobotStatus,
    Fires,
    Config,
    Grid,
    Services,
    /// The fleet's fire map (`firefield/fleet/fires`): no robot's own.
    FleetFires,
}

/// A change, announced to every stream.
#[derive(Debug, Clone)]
pub(crate) struct Update {
    /// The robot changed; empty for the fleet's own keys ([`Kind::FleetFires`]), which no
    /// robot id can be.
    pub robot_id: String,
    pub kind: Kind,
}

/// Every robot seen, the fleet's fire map, and the announcements of their changes.
#[derive(Debug)]
pub(crate) struct Fleet {
    robots: RwLock<BTreeMap<String, Robot>>,
    /// The last `firefield/fleet/fires`.
    fires: RwLock<Option<Timed<FleetFires>>>,
    updates: broadcast::Sender<Update>,
}

/// Capacity of the update announcements: a stream that falls further behind is sent the whole
/// state again instead of the updates it missed.
const UPDATES: usize = 1024;

impl Fleet {
    pub fn new() -> Self {
        Self {
            robots: RwLock::new(BTreeMap::new()),
            fires: RwLock::new(None),
            updates: broadcast::channel(UPDATES).0,
        }
    }

    pub fn subscribe(&self) -> broadcast::Receiver<Update> {
        self.updates.subscribe()
    }

    /// Changes robot `robot_id` (creating it) and announces `kind`.
    pub fn update(&self, robot_id: &str, kind: Kind, change: impl FnOnce(&mut Robot)) {
        {
            let mut robots = self.robots.write().unwrap_or_else(PoisonError::into_inner);
            let robot = robots.entry(robot_id.to_owned()).or_default();
            change(robot);
            robot.last_seen = Some(Instant::now());
        }
        // No stream listening is not an error.
        let _ = self.updates.send(Update {
            robot_id: robot_id.to_owned(),
            kind,
        });
    }

    /// A robot's grid as received on `layer`. The grid it already holds, received again (the
    /// field's periodic republish), only refreshes its age: no stream is told, so none
    /// sends the same cells again (a 2000 × 2000 grid is 27 MB of a `grid` message). The
    /// comparison is made out of the fleet's lock.
    pub fn update_grid(&self, robot_id: &str, layer: Layer, grid: Grid) {
        let held = self.read(robot_id, |r| layer.of(r).map(|t| Arc::clone(&t.value)));
        if held.flatten().is_some_and(|h| *h == grid) {
            let mut robots = self.robots.write().unwrap_or_else(PoisonError::into_inner);
            if let Some(robot) = robots.get_mut(robot_id) {
                if let Some(t) = layer.of_mut(robot) {
                    t.at = Instant::now();
                }
                robot.last_seen = Some(Instant::now());
            }
            return;
        }
        self.update(robot_id, Kind::Grid, |r| {
            *layer.slot(r) = Some(Timed::now(Arc::new(grid)));
        });
    }

    /// Reads robot `robot_id`, if it was seen.
    pub fn read<R>(&self, robot_id: &str, f: impl FnOnce(&Robot) -> R) -> Option<R> {
        let robots = self.robots.read().unwrap_or_else(PoisonError::into_inner);
        robots.get(robot_id).map(f)
    }

    /// Reads every robot, in robot id order.
    pub fn read_all<R>(&self, mut f: impl FnMut(&str, &Robot) -> R) -> Vec<R> {
        let robots = self.robots.read().unwrap_or_else(PoisonError::into_inner);
        robots.iter().map(|(id, r)| f(id, r)).collect()
    }

    /// Keeps the fleet's fire map as received, and announces it.
    pub fn update_fleet_fires(&self, fires: FleetFires) {
        *self.fires.write().unwrap_or_else(PoisonError::into_inner) = Some(Timed::now(fires));
        // No stream listening is not an error.
        let _ = self.updates.send(Update {
            robot_id: String::new(),
            kind: Kind::FleetFires,
        });
    }

    /// The whole fleet (PROTOCOL.md, `GET /api/v1/fleet`): every robot in robot id order, with
    /// where it is and where it goes, and the fleet's fire map.
    pub fn fleet_view(&self) -> Value {
        let robots = self.read_all(fleet_robot_view);
        let held = self.fires.read().unwrap_or_else(PoisonError::into_inner);
        let map = held.as_ref().map(|t| &t.value);
        let fires: Vec<Value> = map
            .map(|m| m.fires.iter().map(fleet_fire_view).collect())
            .unwrap_or_default();
        json!({
            "robots": robots,
            "fires": fires,
            "fires_stamp_ns": map.map(|m| m.stamp_ns),
        })
    }
}

fn source_name(source: FireSource) -> &'static str {
    match source {
        FireSource::Observed => "observed",
        FireSource::Operator => "operator",
    }
}

/// One robot of [`Fleet::fleet_view`].
fn fleet_robot_view(robot_id: &str, robot: &Robot) -> Value {
    let pose = robot
        .pose
        .as_ref()
        .map(|t| json!({"x_m": t.value.x_m, "y_m": t.value.y_m, "yaw_rad": t.value.yaw_rad}));
    let goal = robot
        .goal
        .as_ref()
        .map(|t| json!({"goal_id": t.value.goal_id, "x_m": t.value.x_m, "y_m": t.value.y_m}));
    json!({
        "robot_id": robot_id,
        "services": services_view(robot),
        "age_s": robot.last_seen.map(|t| t.elapsed().as_secs_f64()),
        "pose": pose,
        "goal": goal,
        "state": robot.status.as_ref().map(|t| t.value.state.as_str()),
    })
}

/// One fire of the fleet's map, with the field names of [`firefield_proto::msg::FleetFire`].
fn fleet_fire_view(fire: &firefield_proto::msg::FleetFire) -> Value {
    json!({
        "id": fire.id, "x_m": fire.x_m, "y_m": fire.y_m, "radius_m": fire.radius_m,
        "power_w": fire.power_w, "source": source_name(fire.source),
        "robot_id": fire.robot_id, "fire_id": fire.fire_id,
        "last_seen_ns": fire.last_seen_ns, "seen_by": fire.seen_by,
    })
}

/// A fleet view without its ages (each robot's `age_s`): two views that differ only in time
/// tell a client nothing new.
pub(crate) fn fleet_without_ages(view: &Value) -> Value {
    let mut v = view.clone();
    if let Some(robots) = v.get_mut("robots").and_then(Value::as_array_mut) {
        for robot in robots {
            if let Some(map) = robot.as_object_mut() {
                map.remove("age_s");
            }
        }
    }
    v
}

/// `{service: alive}` for every service.
pub(crate) fn services_view(robot: &Robot) -> Value {
    let map: serde_json::Map<String, Value> = Service::ALL
        .iter()
        .map(|s| {
            let alive = robot.services.get(s).copied().unwrap_or(false);
            (s.as_str().to_owned(), Value::Bool(alive))
        })
        .collect();
    Value::Object(map)
}

fn with_age<T: Serialize>(timed: Option<&Timed<T>>, view: impl FnOnce(&T) -> Value) -> Value {
    let Some(t) = timed else {
        return Value::Null;
    };
    let mut v = view(&t.value);
    if let Value::Object(map) = &mut v {
        map.insert("age_s".to_owned(), json!(t.age_s()));
    }
    v
}

pub(crate) fn pose_view(robot: &Robot) -> Value {
    with_age(
        robot.pose.as_ref(),
        |p| json!({"x_m": p.x_m, "y_m": p.y_m, "z_m": p.z_m, "yaw_rad": p.yaw_rad, "stamp_ns": p.stamp_ns}),
    )
}

pub(crate) fn goal_view(robot: &Robot) -> Value {
    with_age(
        robot.goal.as_ref(),
        |g| json!({"goal_id": g.goal_id, "x_m": g.x_m, "y_m": g.y_m, "stamp_ns": g.stamp_ns}),
    )
}

pub(crate) fn path_view(robot: &Robot) -> Value {
    with_age(robot.path.as_ref(), |p| {
        json!({
            "goal_id": p.goal_id, "poses": p.poses, "length_m": p.length_m, "cost": p.cost,
            "max_heat_flux_w_m2": p.max_heat_flux_w_m2, "heat_dose_j_m2": p.heat_dose_j_m2,
            "stamp_ns": p.stamp_ns,
        })
    })
}

pub(crate) fn status_view(robot: &Robot) -> Value {
    status_of(robot.status.as_ref())
}

/// The robot's own last report, as [`status_view`].
pub(crate) fn robot_status_view(robot: &Robot) -> Value {
    status_of(robot.own_status.as_ref())
}

fn status_of(status: Option<&Timed<Status>>) -> Value {
    with_age(
        status,
        |s| json!({"goal_id": s.goal_id, "state": s.state.as_str(), "message": s.message, "stamp_ns": s.stamp_ns}),
    )
}

pub(crate) fn fires_view(robot: &Robot) -> Value {
    with_age(robot.fires.as_ref(), |f| {
        let fires: Vec<Value> = f
            .fires
            .iter()
            .map(|fire| {
                json!({
                    "id": fire.id, "x_m": fire.x_m, "y_m": fire.y_m, "radius_m": fire.radius_m,
                    "power_w": fire.power_w,
                    "source": source_name(fire.source),
                    "last_seen_ns": fire.last_seen_ns,
                    "safe_distance_m": safe_distance_m(fire.power_w, f.q_danger_w_m2),
                })
            })
            .collect();
        json!({"fires": fires, "caution": f.caution, "q_danger_w_m2": f.q_danger_w_m2, "stamp_ns": f.stamp_ns})
    })
}

pub(crate) fn config_view(robot: &Robot) -> Value {
    with_age(robot.config.as_ref(), |c| {
        json!({
            "caution": c.caution, "beta": c.beta, "h_robot_m": c.h_robot_m,
            "robot_radius_m": c.robot_radius_m, "stamp_ns": c.stamp_ns,
        })
    })
}

/// The grid's geometry and ages (no cells).
pub(crate) fn grid_info(robot: &Robot) -> Value {
    let Some(o) = &robot.occupancy else {
        return Value::Null;
    };
    let g = &o.value;
    json!({
        "width": g.width, "height": g.height, "resolution_m": g.resolution_m,
        "origin_x_m": g.origin_x_m, "origin_y_m": g.origin_y_m, "stamp_ns": g.stamp_ns,
        "age_s": o.age_s(),
        "heat_flux_age_s": robot.heat_flux.as_ref().map(Timed::age_s),
    })
}

/// The whole state of one robot (PROTOCOL.md "State").
pub(crate) fn state_view(robot_id: &str, robot: &Robot) -> Value {
    json!({
        "robot_id": robot_id,
        "services": services_view(robot),
        "pose": pose_view(robot),
        "goal": goal_view(robot),
        "path": path_view(robot),
        "status": status_view(robot),
        "robot_status": robot_status_view(robot),
        "fires": fires_view(robot),
        "config": config_view(robot),
        "grid": grid_info(robot),
    })
}

/// The robot's occupancy grid and its heat flux when that is on the same grid (it always is,
/// from one field service).
pub(crate) fn grid_layers(robot: &Robot) -> Option<(Arc<Grid>, Option<Arc<Grid>>)> {
    let g = Arc::clone(&robot.occupancy.as_ref()?.value);
    let flux = robot
        .heat_flux
        .as_ref()
        .map(|h| Arc::clone(&h.value))
        .filter(|h| {
            h.encoding == GridEncoding::F32Le
                && h.spec() == g.spec()
                && h.data.len() == g.data.len() * 4
        });
    Some((g, flux))
}

/// The largest finite heat flux of a grid, 0 without one.
fn max_flux(flux: Option<&Grid>) -> f32 {
    flux.map_or(0.0, |h| {
        h.data
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .filter(|q| q.is_finite())
            .fold(0.0_f32, f32::max)
    })
}

/// The stream's `grid` object: the geometry and every cell of both layers.
pub(crate) fn grid_cells_json(g: &Grid, flux: Option<&Grid>) -> Value {
    let b64 = base64::engine::general_purpose::STANDARD;
    json!({
        "width": g.width, "height": g.height, "resolution_m": g.resolution_m,
        "origin_x_m": g.origin_x_m, "origin_y_m": g.origin_y_m, "stamp_ns": g.stamp_ns,
        "occupancy_b64": b64.encode(&g.data),
        "heat_flux_b64": flux.map(|h| b64.encode(&h.data)),
        "heat_flux_max_w_m2": max_flux(flux),
    })
}

/// What a stream sends for the robot's current grids, given the grids it sent last.
#[derive(Debug, PartialEq)]
pub(crate) enum GridMessage {
    /// The same cells and stamp as sent (a republish): nothing to send.
    Unchanged,
    /// A `grid_update` object: the window of the cells that changed in either layer.
    Update(Value),
    /// The whole grid goes (a new geometry, a layer come or gone, or a change too large).
    Full,
}

/// The `grid_update` from the grids `sent` (occupancy and heat flux) to the current ones, as
/// `firefield_proto::updates` decides for the grids on Zenoh: a window of the cells changed
/// in either layer, when the grid is at least `WINDOW_MIN_BYTES` and the window less than half
/// of it. Only the stamp changed: an empty window.
pub(crate) fn grid_update_json(
    sent: (&Grid, Option<&Grid>),
    g: &Grid,
    flux: Option<&Grid>,
) -> GridMessage {
    use firefield_proto::msg::Window;
    use firefield_proto::updates::{changed_window, update_of_window};
    let (sent_g, sent_flux) = sent;
    if sent_g.spec() != g.spec()
        || sent_g.encoding != g.encoding
        || sent_g.data.len() != g.data.len()
        || sent_flux.is_some() != flux.is_some()
    {
        return GridMessage::Full;
    }
    let windows = [
        changed_window(sent_g, g),
        sent_flux.zip(flux).and_then(|(a, b)| changed_window(a, b)),
    ];
    let window = windows.into_iter().flatten().reduce(|a, b| {
        let (col, row) = (a.col.min(b.col), a.row.min(b.row));
        let end_col = (a.col + a.width).max(b.col + b.width);
        let end_row = (a.row + a.height).max(b.row + b.height);
        Window {
            col,
            row,
            width: end_col - col,
            height: end_row - row,
        }
    });
    let b64 = base64::engine::general_purpose::STANDARD;
    let (occupancy, heat_flux) = match window {
        None if sent_g.stamp_ns == g.stamp_ns => return GridMessage::Unchanged,
        None => (Some(String::new()), flux.map(|_| String::new())),
        Some(window) => {
            let Some(occupancy) = update_of_window(sent_g.stamp_ns, g, window) else {
                return GridMessage::Full;
            };
            let heat_flux = match flux {
                Some(h) => match update_of_window(sent_g.stamp_ns, h, window) {
                    Some(u) => Some(b64.encode(&u.data)),
                    None => return GridMessage::Full,
                },
                None => None,
            };
            (Some(b64.encode(&occupancy.data)), heat_flux)
        }
    };
    let window = window.unwrap_or(Window {
        col: 0,
        row: 0,
        width: 0,
        height: 0,
    });
    GridMessage::Update(json!({
        "stamp_ns": g.stamp_ns, "base_stamp_ns": sent_g.stamp_ns,
        "col": window.col, "row": window.row,
        "window_width": window.width, "window_height": window.height,
        "occupancy_b64": occupancy, "heat_flux_b64": heat_flux,
        "heat_flux_max_w_m2": max_flux(flux),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use firefield_proto::RobotId;
    use firefield_proto::msg::{GridSpec, Header};
    use std::time::Duration;

    fn occupancy(stamp_ns: u64, first: u8) -> Grid {
        let spec = GridSpec {
            width: 4,
            height: 3,
            resolution_m: 0.1,
            origin_x_m: 0.0,
            origin_y_m: 0.0,
        };
        let robot = RobotId::new("spot1").unwrap();
        let mut cells = vec![0; 12];
        cells[0] = first;
        Grid::occupancy_from_u8(Header::map(stamp_ns, &robot), spec, cells).unwrap()
    }

    #[test]
    fn a_grid_received_again_refreshes_its_age_and_tells_no_stream() {
        let fleet = Fleet::new();
        let mut updates = fleet.subscribe();
        fleet.update_grid("spot1", Layer::Occupancy, occupancy(1, 0));
        assert_eq!(updates.try_recv().unwrap().kind, Kind::Grid);
        // Held for ten seconds, then received again: younger, and nobody told.
        {
            let mut robots = fleet.robots.write().unwrap();
            let t = robots.get_mut("spot1").unwrap().occupancy.as_mut().unwrap();
            t.at = Instant::now().checked_sub(Duration::from_secs(10)).unwrap();
        }
        fleet.update_grid("spot1", Layer::Occupancy, occupancy(1, 0));
        assert!(updates.try_recv().is_err(), "the same grid announced again");
        let age = fleet
            .read("spot1", |r| r.occupancy.as_ref().unwrap().age_s())
            .unwrap();
        assert!(age < 5.0, "age {age} s");
        // The same cells at another stamp, other cells, or the other layer: a change.
        for (layer, grid) in [
            (Layer::Occupancy, occupancy(2, 0)),
            (Layer::Occupancy, occupancy(2, 7)),
            (Layer::HeatFlux, occupancy(2, 7)),
        ] {
            fleet.update_grid("spot1", layer, grid.clone());
            assert_eq!(updates.try_recv().unwrap().kind, Kind::Grid);
            let held = fleet.read("spot1", |r| layer.of(r).map(|t| Arc::clone(&t.value)));
            assert_eq!(held.flatten().as_deref(), Some(&grid));
        }
    }
}
