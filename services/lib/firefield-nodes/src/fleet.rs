//! The fleet's fire map (docs/protocol.md, "Fleets"): the fire maps of every robot of an edge
//! merged into one, so that a fire one robot sees protects the others.
//!
//! [`FleetMap`] takes each robot's `field/fires` and keeps one fleet fire per burning thing: the
//! reports of different robots within the association gate of each other are one fire, whose
//! estimate is the most recently seen report's. It gives the fleet's map
//! (`firefield/fleet/fires`) and, for each robot, its view (`field/fleet_fires`): the fleet fires
//! that robot does not report itself, which its field models besides its own map
//! ([`modelled_fires`]). It is pure: time comes in the messages.

use std::collections::BTreeMap;

use firefield_core::fire::Fire;
use firefield_proto::RobotId;
use firefield_proto::msg::{self, FleetFire, FleetFires, MAP_FRAME};

/// Two fires within `max(gate, R₁ + R₂)` of each other are one: the fire map's own gate
/// ([`firefield_core::firemap::FireMapParams::gate_m`]'s default).
pub const DEFAULT_GATE_M: f64 = 1.0;

/// One robot's report of a fire: its `field/fires` entry.
#[derive(Debug, Clone, PartialEq)]
struct Report {
    robot: RobotId,
    fire: msg::Fire,
}

impl Report {
    fn member(&self) -> (RobotId, u32) {
        (self.robot.clone(), self.fire.id)
    }
}

/// Whether fires at `a` and `b` (centre, radius) are within the gate of each other.
fn near(gate_m: f64, a: (f64, f64, f64), b: (f64, f64, f64)) -> bool {
    (a.0 - b.0).hypot(a.1 - b.1) <= gate_m.max(a.2 + b.2)
}

/// What a robot's fire map changed in the fleet's.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FleetChange {
    /// The fleet's map changed: it, and every robot's view, go out again.
    pub map: bool,
    /// The robot was not known: its view goes out (if the map did not change, only its).
    pub new_robot: Option<RobotId>,
}

/// The fleet's fire map.
#[derive(Debug, Clone)]
pub struct FleetMap {
    gate_m: f64,
    /// Each robot's latest fire map (its own fires only).
    robots: BTreeMap<RobotId, Vec<msg::Fire>>,
    /// The merged fires, in id order, with the reports each stands for.
    fires: Vec<(FleetFire, Vec<(RobotId, u32)>)>,
    next_id: u32,
    stamp_ns: u64,
}

impl Default for FleetMap {
    fn default() -> Self {
        Self::new(DEFAULT_GATE_M)
    }
}

impl FleetMap {
    #[must_use]
    pub fn new(gate_m: f64) -> Self {
        Self {
            gate_m,
            robots: BTreeMap::new(),
            fires: Vec::new(),
            next_id: 0,
            stamp_ns: 0,
        }
    }

    /// The robots whose fire maps it holds, in id order.
    pub fn robots(&self) -> impl Iterator<Item = &RobotId> {
        self.robots.keys()
    }

    /// Takes a robot's fire map (`field/fires`, validated); says what to publish. A message
    /// with an invalid robot id changes nothing.
    pub fn on_fires(&mut self, fires: &msg::Fires) -> FleetChange {
        let Ok(robot) = RobotId::new(&fires.robot_id) else {
            return FleetChange::default();
        };
        let new_robot = !self.robots.contains_key(&robot);
        if self.robots.get(&robot) == Some(&fires.fires) {
            return FleetChange::default();
        }
        self.robots.insert(robot.clone(), fires.fires.clone());
        FleetChange {
            map: self.rebuild(fires.stamp_ns),
            new_robot: new_robot.then_some(robot),
        }
    }

    /// Forgets a robot (it left the fleet for good): its reports no longer hold fires up.
    pub fn remove(&mut self, robot: &RobotId, now_ns: u64) -> bool {
        self.robots.remove(robot).is_some() && self.rebuild(now_ns)
    }

    /// The fleet's map, for `firefield/fleet/fires`.
    #[must_use]
    pub fn message(&self) -> FleetFires {
        FleetFires {
            stamp_ns: self.stamp_ns,
            frame_id: MAP_FRAME.to_owned(),
            robot_id: String::new(),
            fires: self.fires.iter().map(|(f, _)| f.clone()).collect(),
        }
    }

    /// What `robot`'s field models besides its own map, for its `field/fleet_fires`: the fleet
    /// fires it does not report itself.
    #[must_use]
    pub fn view_for(&self, robot: &RobotId) -> FleetFires {
        FleetFires {
            stamp_ns: self.stamp_ns,
            frame_id: MAP_FRAME.to_owned(),
            robot_id: robot.as_str().to_owned(),
            fires: self
                .fires
                .iter()
                .filter(|(_, members)| members.iter().all(|(r, _)| r != robot))
                .map(|(f, _)| f.clone())
                .collect(),
        }
    }

    /// Merges every robot's reports again; whether the fires changed (then `stamp_ns` is the
    /// map's new stamp).
    fn rebuild(&mut self, stamp_ns: u64) -> bool {
        let mut reports: Vec<Report> = self
            .robots
            .iter()
            .flat_map(|(robot, fires)| {
                fires.iter().map(|fire| Report {
                    robot: robot.clone(),
                    fire: fire.clone(),
                })
            })
            .collect();
        // The latest report first: it leads its group and gives the estimate.
        reports.sort_by(|a, b| {
            b.fire
                .last_seen_ns
                .cmp(&a.fire.last_seen_ns)
                .then_with(|| a.member().cmp(&b.member()))
        });
        let mut groups: Vec<Vec<Report>> = Vec::new();
        for report in reports {
            let at = (report.fire.x_m, report.fire.y_m, report.fire.radius_m);
            // The nearest group within the gate with no report of this robot yet (two fires of
            // one robot's map are two fires).
            let best = groups
                .iter()
                .enumerate()
                .filter(|(_, g)| g.iter().all(|r| r.robot != report.robot))
                .map(|(i, g)| {
                    let lead = &g[0].fire;
                    (i, (lead.x_m, lead.y_m, lead.radius_m))
                })
                .filter(|&(_, lead)| near(self.gate_m, lead, at))
                .min_by(|(_, a), (_, b)| {
                    let da = (a.0 - at.0).hypot(a.1 - at.1);
                    let db = (b.0 - at.0).hypot(b.1 - at.1);
                    da.total_cmp(&db)
                })
                .map(|(i, _)| i);
            match best {
                Some(i) => groups[i].push(report),
                None => groups.push(vec![report]),
            }
        }
        // Ids: a group keeps the id of the old fire it shares the most reports with (the
        // earliest such group takes it), else a new one.
        let mut taken = Vec::new();
        let mut fires = Vec::with_capacity(groups.len());
        for group in groups {
            let mut members: Vec<(RobotId, u32)> = group.iter().map(Report::member).collect();
            members.sort();
            let old = self
                .fires
                .iter()
                .filter(|(f, _)| !taken.contains(&f.id))
                .map(|(f, m)| (f.id, m.iter().filter(|x| members.contains(x)).count()))
                .filter(|&(_, shared)| shared > 0)
                .max_by(|a, b| a.1.cmp(&b.1).then_with(|| b.0.cmp(&a.0)))
                .map(|(id, _)| id);
            let id = old.unwrap_or_else(|| {
                let id = self.next_id;
                self.next_id = self.next_id.wrapping_add(1);
                id
            });
            taken.push(id);
            let lead = &group[0];
            let mut seen_by: Vec<String> = members.iter().map(|(r, _)| r.to_string()).collect();
            seen_by.dedup();
            fires.push((
                FleetFire {
                    id,
                    x_m: lead.fire.x_m,
                    y_m: lead.fire.y_m,
                    radius_m: lead.fire.radius_m,
                    power_w: lead.fire.power_w,
                    source: lead.fire.source,
                    robot_id: lead.robot.to_string(),
                    fire_id: lead.fire.id,
                    last_seen_ns: lead.fire.last_seen_ns,
                    seen_by,
                },
                members,
            ));
        }
        fires.sort_by_key(|(f, _)| f.id);
        if fires == self.fires || only_seen_again(&self.fires, &fires) {
            return false;
        }
        self.fires = fires;
        self.stamp_ns = stamp_ns;
        true
    }
}

/// A fire seen again where it was is not news for [`SEEN_AGAIN_NS`]: otherwise the fleet's map,
/// and every robot's view, would go out again at every camera frame of every robot.
pub const SEEN_AGAIN_NS: u64 = 1_000_000_000;

/// Whether `new` differs from `old` only in `last_seen_ns`, each by less than [`SEEN_AGAIN_NS`].
fn only_seen_again(
    old: &[(FleetFire, Vec<(RobotId, u32)>)],
    new: &[(FleetFire, Vec<(RobotId, u32)>)],
) -> bool {
    old.len() == new.len()
        && old.iter().zip(new).all(|((a, ma), (b, mb))| {
            ma == mb
                && a.last_seen_ns.abs_diff(b.last_seen_ns) < SEEN_AGAIN_NS
                && FleetFire {
                    last_seen_ns: b.last_seen_ns,
                    ..a.clone()
                } == *b
        })
}

/// The fires a robot's field models: its own, and those of the fleet's view that no own fire
/// stands for (within the gate of one), so that a fire both see is not counted twice while the
/// fleet's map catches up. A fleet fire that does not make a valid fire is left out.
#[must_use]
pub fn modelled_fires(own: &[Fire], fleet: &[FleetFire], gate_m: f64) -> Vec<Fire> {
    let mut fires = own.to_vec();
    for f in fleet {
        let at = (f.x_m, f.y_m, f.radius_m);
        if own
            .iter()
            .any(|o| near(gate_m, (o.x_m, o.y_m, o.radius_m), at))
        {
            continue;
        }
        let fire = if f.power_w > 0.0 {
            Fire::from_power(f.x_m, f.y_m, f.power_w)
        } else {
            Fire::from_radius(f.x_m, f.y_m, f.radius_m)
        };
        if let Ok(fire) = fire {
            fires.push(fire);
        }
    }
    fires
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // The positions are copied, not computed.
mod tests {
    use super::*;
    use firefield_proto::Validate;
    use firefield_proto::msg::{FireSource, Fires};

    fn fire(id: u32, x: f64, seen: u64) -> msg::Fire {
        msg::Fire {
            id,
            x_m: x,
            y_m: 0.0,
            radius_m: 0.5,
            power_w: firefield_core::fire::power_from_radius_w(0.5),
            source: FireSource::Observed,
            last_seen_ns: seen,
        }
    }

    fn map(robot: &str, stamp: u64, fires: Vec<msg::Fire>) -> Fires {
        Fires {
            stamp_ns: stamp,
            frame_id: "map".into(),
            robot_id: robot.into(),
            fires,
            caution: 1.0,
            q_danger_w_m2: 2500.0,
        }
    }

    fn id(s: &str) -> RobotId {
        RobotId::new(s).expect("valid")
    }

    #[test]
    fn a_fire_one_robot_sees_is_in_every_other_robots_view() {
        let mut fleet = FleetMap::default();
        let change = fleet.on_fires(&map("spot1", 10, vec![fire(4, 3.0, 10)]));
        assert!(change.map);
        assert_eq!(change.new_robot, Some(id("spot1")));
        let change = fleet.on_fires(&map("spot2", 11, vec![]));
        assert_eq!((change.map, change.new_robot), (false, Some(id("spot2"))));
        let all = fleet.message();
        assert_eq!(all.fires.len(), 1);
        let f = &all.fires[0];
        assert_eq!(
            (f.robot_id.as_str(), f.fire_id, f.last_seen_ns),
            ("spot1", 4, 10)
        );
        assert_eq!(f.seen_by, ["spot1"]);
        assert!(fleet.view_for(&id("spot1")).fires.is_empty(), "its own");
        assert_eq!(fleet.view_for(&id("spot2")).fires, all.fires);
        // The same map again changes nothing.
        assert_eq!(
            fleet.on_fires(&map("spot1", 12, vec![fire(4, 3.0, 10)])),
            FleetChange::default()
        );
    }

    #[test]
    fn two_robots_reports_of_one_fire_are_one_fleet_fire_with_the_latest_estimate() {
        let mut fleet = FleetMap::default();
        fleet.on_fires(&map("spot1", 10, vec![fire(0, 3.0, 10)]));
        let first = fleet.message().fires[0].id;
        fleet.on_fires(&map("spot2", 20, vec![fire(7, 3.4, 20)]));
        let all = fleet.message();
        assert_eq!(all.fires.len(), 1, "{all:?}");
        let f = &all.fires[0];
        assert_eq!(f.id, first, "the id is kept");
        assert_eq!((f.robot_id.as_str(), f.x_m), ("spot2", 3.4));
        assert_eq!(f.seen_by, ["spot1", "spot2"]);
        // Both report it: neither needs it from the fleet; a third robot gets it once.
        assert!(fleet.view_for(&id("spot1")).fires.is_empty());
        assert_eq!(fleet.view_for(&id("spot3")).fires.len(), 1);
        // spot2 sees it go out; spot1 still reports it: it stays, with spot1's estimate.
        fleet.on_fires(&map("spot2", 30, vec![]));
        let f = &fleet.message().fires[0];
        assert_eq!((f.id, f.robot_id.as_str(), f.x_m), (first, "spot1", 3.0));
        assert_eq!(fleet.view_for(&id("spot2")).fires.len(), 1);
        // Once nobody reports it, it is gone.
        assert!(fleet.on_fires(&map("spot1", 40, vec![])).map);
        assert!(fleet.message().fires.is_empty());
        assert_eq!(fleet.message().stamp_ns, 40);
    }

    #[test]
    fn a_fire_seen_again_in_place_is_news_only_once_a_second() {
        let mut fleet = FleetMap::default();
        fleet.on_fires(&map("spot1", 10, vec![fire(0, 3.0, 10)]));
        let s = 1_000_000_000;
        // Seen again 0.2 s later, in place: the map stays as it was.
        assert!(
            !fleet
                .on_fires(&map("spot1", 11, vec![fire(0, 3.0, 10 + s / 5)]))
                .map
        );
        assert_eq!(fleet.message().fires[0].last_seen_ns, 10);
        // A second later it is news; so is a move, at once.
        assert!(
            fleet
                .on_fires(&map("spot1", 12, vec![fire(0, 3.0, 10 + s)]))
                .map
        );
        assert!(
            fleet
                .on_fires(&map("spot1", 13, vec![fire(0, 3.1, 10 + s)]))
                .map
        );
    }

    #[test]
    fn fires_apart_or_of_one_robot_stay_apart() {
        let mut fleet = FleetMap::default();
        // Two fires of spot1 0.6 m apart are two fires (its own map says so).
        fleet.on_fires(&map("spot1", 10, vec![fire(0, 0.0, 10), fire(1, 0.6, 10)]));
        fleet.on_fires(&map("spot2", 10, vec![fire(0, 20.0, 10)]));
        let all = fleet.message();
        assert_eq!(all.fires.len(), 3);
        let ids: Vec<u32> = all.fires.iter().map(|f| f.id).collect();
        assert_eq!(ids, [0, 1, 2]);
        all.validate_with(&firefield_proto::Limits::default())
            .expect("a valid message");
        assert!(fleet.remove(&id("spot2"), 50));
        assert_eq!(fleet.message().fires.len(), 2);
        assert!(!fleet.remove(&id("spot2"), 60));
    }

    #[test]
    fn a_robot_models_the_fleets_fires_that_none_of_its_own_stands_for() {
        let own = [Fire::from_radius(0.0, 0.0, 0.5).expect("valid")];
        let far = FleetFire {
            id: 0,
            x_m: 5.0,
            y_m: 0.0,
            radius_m: 0.5,
            power_w: firefield_core::fire::power_from_radius_w(0.5),
            source: FireSource::Observed,
            robot_id: "spot2".into(),
            fire_id: 0,
            last_seen_ns: 0,
            seen_by: vec!["spot2".into()],
        };
        let same = FleetFire {
            x_m: 0.3,
            ..far.clone()
        };
        let fires = modelled_fires(&own, &[far, same], DEFAULT_GATE_M);
        assert_eq!(fires.len(), 2);
        assert_eq!(fires[1].x_m, 5.0);
        assert!((fires[1].radius_m - 0.5).abs() < 1e-9);
    }
}
