//! The field service's machine ([`FieldMachine`]) and its timing.

use firefield_proto::RobotId;
use firefield_proto::keys::Topic;
use firefield_proto::msg::Fires;
use firefield_proto::updates::{Encoded, WindowEncoder};

use super::{Held, Keyed, NS_PER_S, Namer, Out, Stepped, overdue_at, release, step_message};
use crate::field::{FieldInput, FieldNode, FieldOutput};
use crate::sequence::Sequenced;
use crate::wire_grid::{GridChange, SharedGrid};

/// The field machine's timing (defaults: the live service's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldTiming {
    /// An input held this long after it arrived is released anyway: a stream whose inputs are
    /// on their way must not stop the service (2 s).
    pub max_hold_ns: u64,
    /// When more inputs than this that change the field are due at one step, the service is
    /// behind (keeping up, one LiDAR scan and one frame's clusters come due together): they are
    /// folded into one update instead of one each, and so it catches up (4).
    pub merge_above: usize,
    /// How often the unchanged outputs go again: the fires, and each grid in full or, when it
    /// is not due in full, as its heartbeat (2 s).
    pub republish_period_ns: u64,
    /// The republish of an unchanged grid in full sends at most this many bytes a second on
    /// average for each grid: a grid goes again in full once it is `bytes / rate` old, never
    /// more often than the period (1 MB/s). The paper's 200 × 200 grids (40 kB and 160 kB) go
    /// every 2 s; a 2000 × 2000 map's occupancy (4 MB) every 4 s, its heat flux (16 MB) every
    /// 16 s, and their heartbeats in between.
    pub republish_bytes_per_s: f64,
}

impl Default for FieldTiming {
    fn default() -> Self {
        Self {
            max_hold_ns: 2 * NS_PER_S,
            merge_above: 4,
            republish_period_ns: 2 * NS_PER_S,
            republish_bytes_per_s: 1_000_000.0,
        }
    }
}

impl FieldTiming {
    /// How long an unchanged grid of `bytes` waits to be republished in full.
    #[must_use]
    pub fn republish_interval_ns(&self, bytes: usize) -> u64 {
        let budget_s = bytes as f64 / self.republish_bytes_per_s;
        let budget_ns = if budget_s.is_finite() && budget_s < (u64::MAX / NS_PER_S) as f64 {
            (budget_s * 1e9) as u64
        } else {
            u64::MAX
        };
        self.republish_period_ns.max(budget_ns)
    }
}

/// One grid's last output and how the next goes.
#[derive(Debug, Default)]
struct LastGrid {
    encoder: WindowEncoder,
    grid: Option<SharedGrid>,
    /// When it last went in full (a change or a republish).
    sent_full_ns: Option<u64>,
}

impl LastGrid {
    /// The node's new grid, in full on `topic` or as the update of its changed window.
    fn send(&mut self, now_ns: u64, topic: Topic, change: GridChange, out: &mut Vec<Out>) {
        let encoded = self.encoder.encode(&change.grid.read(), change.changed);
        self.grid = Some(change.grid.clone());
        match encoded {
            Encoded::Full => {
                self.sent_full_ns = Some(now_ns);
                out.push(Out::Grid {
                    topic,
                    grid: change.grid,
                });
            }
            Encoded::Update(update) => out.push(Out::Update {
                topic: topic.update_topic().unwrap_or(topic),
                update,
                latest: Some(change.grid),
            }),
        }
    }

    /// The grid again: in full when due, else its heartbeat (in full when it has none: a small
    /// grid, or a stamp that may name another state).
    fn republish(&mut self, now_ns: u64, topic: Topic, timing: &FieldTiming, out: &mut Vec<Out>) {
        let Some(grid) = &self.grid else { return };
        let interval = timing.republish_interval_ns(grid.read().data.len());
        // A step early by a scheduling hiccup does not wait a whole period more.
        let slack = 100_000_000;
        let due = self
            .sent_full_ns
            .is_none_or(|at| now_ns.saturating_sub(at) + slack >= interval);
        let heartbeat = if due {
            None
        } else {
            self.encoder.heartbeat(&grid.read())
        };
        if let Some(update) = heartbeat {
            out.push(Out::Update {
                topic: topic.update_topic().unwrap_or(topic),
                update,
                latest: None,
            });
        } else {
            self.sent_full_ns = Some(now_ns);
            out.push(Out::Grid {
                topic,
                grid: grid.clone(),
            });
        }
    }
}

/// The field service's state machine: LiDAR, hot clusters, pose, operator fires and config
/// in; occupancy, heat flux, obstacles (each in full or as windowed updates) and fires out.
#[derive(Debug)]
pub struct FieldMachine {
    node: FieldNode,
    timing: FieldTiming,
    robot: RobotId,
    held: Held<FieldInput>,
    namer: Namer,
    occupancy: LastGrid,
    heat_flux: LastGrid,
    obstacles: LastGrid,
    fires: Option<Fires>,
    next_republish_ns: Option<u64>,
    /// The next step's number.
    seq: u64,
}

impl FieldMachine {
    #[must_use]
    pub fn new(node: FieldNode, timing: FieldTiming) -> Self {
        Self {
            robot: node.robot_id().clone(),
            node,
            timing,
            held: FieldInput::sequencer(),
            namer: Namer::default(),
            occupancy: LastGrid::default(),
            heat_flux: LastGrid::default(),
            obstacles: LastGrid::default(),
            fires: None,
            next_republish_ns: None,
            seq: 0,
        }
    }

    #[must_use]
    pub fn node(&self) -> &FieldNode {
        &self.node
    }

    /// The node, for what precedes the first step (a fire map restored from disk).
    pub fn node_mut(&mut self) -> &mut FieldNode {
        &mut self.node
    }

    #[must_use]
    pub fn timing(&self) -> &FieldTiming {
        &self.timing
    }

    /// When the machine next has something to do without an input (an input overdue, the
    /// republish), if ever: the shell's next step is due then at the latest.
    #[must_use]
    pub fn deadline(&self) -> Option<u64> {
        let overdue = overdue_at(&self.held, self.timing.max_hold_ns);
        [overdue, self.next_republish_ns]
            .into_iter()
            .flatten()
            .min()
    }

    /// One step at `now_ns`: takes `inputs` (in arrival order), hands the node what is due
    /// (everything held on `flush`: the service is stopping), updates the field after each
    /// input that changes it (or once after all of them when it is behind), and republishes
    /// when that is due.
    pub fn step(&mut self, now_ns: u64, inputs: Vec<FieldInput>, flush: bool) -> Stepped {
        let mut names = Vec::with_capacity(inputs.len());
        for input in inputs {
            names.push(self.namer.name(input.topic(), input.stamp()));
            self.held
                .push(input.stream(), input.stamp_ns(), (now_ns, input));
        }
        let due = release(&mut self.held, now_ns, self.timing.max_hold_ns, flush);
        let mut stepped = Stepped::default();
        let acted = !names.is_empty() || !due.is_empty() || flush;
        self.run(now_ns, due, &mut stepped);
        let next = *self
            .next_republish_ns
            .get_or_insert(now_ns.saturating_add(self.timing.republish_period_ns));
        let republish = now_ns >= next;
        if republish {
            self.next_republish_ns = Some(now_ns.saturating_add(self.timing.republish_period_ns));
            self.republish(now_ns, &mut stepped.outputs);
        }
        if acted || republish {
            let mut step = step_message(&self.robot, &mut self.seq, now_ns, names);
            step.flush = flush;
            step.merged = u32::try_from(stepped.merged).unwrap_or(u32::MAX);
            stepped.step = Some(step);
        }
        stepped
    }

    fn run(&mut self, now_ns: u64, due: Vec<FieldInput>, stepped: &mut Stepped) {
        let changing = due
            .iter()
            .filter(|i| !matches!(i, FieldInput::Pose(_)))
            .count();
        let merge = changing > self.timing.merge_above;
        if merge {
            stepped.merged = changing;
        }
        let mut stamp = None;
        for input in due {
            let what = match &input {
                FieldInput::Config(_) => "field config refused",
                FieldInput::OperatorFire(_) => "operator fire refused",
                FieldInput::Pose(_) => "pose dropped",
                FieldInput::Lidar(_) => "lidar dropped",
                FieldInput::HotClusters(_) => "hot clusters dropped",
                FieldInput::FleetFires(_) => "fleet fires dropped",
            };
            if let Err(e) = self.node.apply(&input) {
                stepped.refused.push((what, e));
            }
            stamp = Some(input.stamp_ns());
            if !merge && self.node.is_dirty() {
                self.update(now_ns, input.stamp_ns(), stepped);
            }
        }
        if let (true, Some(stamp)) = (merge && self.node.is_dirty(), stamp) {
            self.update(now_ns, stamp, stepped);
        }
    }

    /// Updates the field at `stamp_ns`; what changed goes out.
    fn update(&mut self, now_ns: u64, stamp_ns: u64, stepped: &mut Stepped) {
        let FieldOutput {
            occupancy,
            heat_flux,
            obstacles,
            fires,
        } = match self.node.update(stamp_ns) {
            Ok(out) => out,
            Err(e) => {
                stepped.refused.push(("field update failed", e));
                return;
            }
        };
        let out = &mut stepped.outputs;
        // Heat flux first: the planner takes it for the exposure of the plan the grid triggers.
        if let Some(h) = heat_flux {
            self.heat_flux.send(now_ns, Topic::HeatFlux, h, out);
        }
        // The obstacles before the occupancy too: an escape planned on the grid needs them.
        if let Some(o) = obstacles {
            self.obstacles.send(now_ns, Topic::Obstacles, o, out);
        }
        if let Some(f) = fires {
            out.push(Out::Fires(f.clone()));
            self.fires = Some(f);
        }
        if let Some(o) = occupancy {
            self.occupancy.send(now_ns, Topic::Occupancy, o, out);
        }
    }

    /// The last outputs again: this resynchronises a subscriber that missed an update.
    fn republish(&mut self, now_ns: u64, out: &mut Vec<Out>) {
        self.heat_flux
            .republish(now_ns, Topic::HeatFlux, &self.timing, out);
        self.obstacles
            .republish(now_ns, Topic::Obstacles, &self.timing, out);
        if let Some(f) = &self.fires {
            out.push(Out::Fires(f.clone()));
        }
        self.occupancy
            .republish(now_ns, Topic::Occupancy, &self.timing, out);
    }
}
