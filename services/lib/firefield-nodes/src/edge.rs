//! The edge as pure state machines: the field service's ([`FieldMachine`]) and the planner's
//! ([`PlannerMachine`]), each driven in [`Step`]s by its Zenoh shell live and by
//! `firefield replay --run-edge` from a recording alike.
//!
//! A step is one call: the inputs that arrived since the last one, and `now`. Inside a machine
//! is everything that makes the service's outputs: the order of the inputs (a [`Sequencer`],
//! each input held at most `max_hold_ns` after it arrived), the field's catch-up when it is
//! behind (more than `merge_above` inputs due at one step fold into one update), the encoding
//! of each grid in full or as a windowed update (one [`WindowEncoder`] per grid), the periodic
//! republish of the unchanged outputs (a grid in full within its byte budget, its heartbeat
//! otherwise), and the planner's refresh of its path and its judgement of a field gone silent.
//! All of it runs on `now` as the caller gives it (virtual time), never on a clock of its own.
//!
//! Each step that did anything is described by a [`Step`] message (its `now` and its inputs by
//! key and stamp), which the shell publishes on `field/steps` or `plan/steps`: the same steps
//! on the same inputs give the same outputs, byte for byte, so a recording of a mission re-runs
//! the edge exactly as it ran, even where it fell behind.

use std::collections::HashMap;

use firefield_proto::RobotId;
use firefield_proto::keys::Topic;
use firefield_proto::msg::{Fires, GridUpdate, Header, Path, Status, Step, StepInput};
use firefield_proto::updates::{Encoded, WindowEncoder};

use crate::NodeError;
use crate::field::{FieldInput, FieldNode, FieldOutput};
use crate::planner::{PlannerInput, PlannerNode, PlannerOutput};
use crate::sequence::{Sequenced, Sequencer};
use crate::wire_grid::{GridChange, SharedGrid};

const NS_PER_S: u64 = 1_000_000_000;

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

/// The planner machine's timing (defaults: the live service's).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlannerTiming {
    /// An input held this long after it arrived is released anyway (2 s).
    pub max_hold_ns: u64,
    /// How often the current path goes again while the robot follows it: the robot's watchdog
    /// stops the robot when none has come for its `stale_plan_s` (250 ms).
    pub refresh_ns: u64,
    /// The planner does not plan on an occupancy grid last heard of longer ago than this (the
    /// field sends it, or its heartbeat, at least every republish period); it reports
    /// `link_lost` (5 s).
    pub max_grid_age_ns: u64,
}

impl Default for PlannerTiming {
    fn default() -> Self {
        Self {
            max_hold_ns: 2 * NS_PER_S,
            refresh_ns: 250_000_000,
            max_grid_age_ns: 5 * NS_PER_S,
        }
    }
}

/// A message a machine publishes, on its topic of the machine's robot.
#[derive(Debug, Clone, PartialEq)]
pub enum Out {
    /// A grid in full on `topic`; from now on it is also the topic's answer to late joiners.
    /// The grid is the field node's own, patched by its next step: encode it before that.
    Grid {
        topic: Topic,
        grid: SharedGrid,
    },
    /// A windowed update on `topic` (an `_update` topic) of its grid. `latest` is the grid it
    /// gives, the grid topic's late-joiner answer from now on (`None` for a heartbeat: the
    /// answer is unchanged).
    Update {
        topic: Topic,
        update: GridUpdate,
        latest: Option<SharedGrid>,
    },
    Fires(Fires),
    Path(Path),
    Status(Status),
}

impl Out {
    /// The topic the message goes on.
    #[must_use]
    pub fn topic(&self) -> Topic {
        match self {
            Self::Grid { topic, .. } | Self::Update { topic, .. } => *topic,
            Self::Fires(_) => Topic::Fires,
            Self::Path(_) => Topic::Path,
            Self::Status(_) => Topic::Status,
        }
    }

    /// The payload as it goes on the wire.
    pub fn encode(&self) -> Result<Vec<u8>, NodeError> {
        Ok(match self {
            Self::Grid { grid, .. } => firefield_proto::encode(&*grid.read())?,
            Self::Update { update, .. } => firefield_proto::encode(update)?,
            Self::Fires(m) => firefield_proto::encode(m)?,
            Self::Path(m) => firefield_proto::encode(m)?,
            Self::Status(m) => firefield_proto::encode(m)?,
        })
    }
}

/// What one step did.
#[derive(Debug, Default)]
pub struct Stepped {
    /// To publish, in this order.
    pub outputs: Vec<Out>,
    /// The step, when the machine did anything (took or released an input, ran a timer): to
    /// publish after the outputs, so that a recording re-runs it.
    pub step: Option<Step>,
    /// The inputs the node refused (dropped; its state unchanged), with what they were.
    pub refused: Vec<(&'static str, NodeError)>,
    /// The field was behind and folded this many inputs into one update (0: it was not).
    pub merged: usize,
}

/// An input of a machine, named by its key.
pub trait Keyed {
    /// The key the input came on.
    fn topic(&self) -> Topic;
    fn stamp(&self) -> u64;
}

impl Keyed for FieldInput {
    fn topic(&self) -> Topic {
        match self {
            Self::Config(_) => Topic::FieldConfig,
            Self::OperatorFire(_) => Topic::OperatorFires,
            Self::Pose(_) => Topic::Pose,
            Self::Lidar(_) => Topic::Lidar,
            Self::HotClusters(_) => Topic::HotClusters,
            Self::FleetFires(_) => Topic::FleetFires,
        }
    }
    fn stamp(&self) -> u64 {
        self.stamp_ns()
    }
}

impl Keyed for PlannerInput {
    fn topic(&self) -> Topic {
        match self {
            Self::Config(_) => Topic::FieldConfig,
            Self::Goal(_) => Topic::Goal,
            Self::Stop(_) => Topic::Stop,
            Self::Pose(_) => Topic::Pose,
            Self::HeatFlux(_) => Topic::HeatFlux,
            Self::Obstacles(_) => Topic::Obstacles,
            Self::Occupancy(_) => Topic::Occupancy,
        }
    }
    fn stamp(&self) -> u64 {
        self.stamp_ns()
    }
}

/// Names inputs as [`StepInput`]s: key, stamp, and which of that key's inputs of one stamp
/// (counted in arrival order). Replay names the recorded messages the same way.
#[derive(Debug, Default, Clone)]
pub struct Namer {
    last: HashMap<Topic, (u64, u32)>,
}

impl Namer {
    /// The name of the next input on `topic` stamped `stamp_ns`.
    pub fn name(&mut self, topic: Topic, stamp_ns: u64) -> StepInput {
        let entry = self.last.entry(topic).or_insert((stamp_ns, 0));
        let n = if entry.0 == stamp_ns && entry.1 > 0 {
            entry.1
        } else {
            entry.0 = stamp_ns;
            0
        };
        entry.1 = n + 1;
        StepInput {
            topic: topic.suffix(),
            stamp_ns,
            n,
        }
    }
}

/// A step's message.
fn step_message(robot: &RobotId, seq: &mut u64, now_ns: u64, inputs: Vec<StepInput>) -> Step {
    let h = Header::map(now_ns, robot);
    let this = *seq;
    *seq += 1;
    Step {
        stamp_ns: h.stamp_ns,
        frame_id: h.frame_id,
        robot_id: h.robot_id,
        seq: this,
        inputs,
        grid_heard_ns: None,
        flush: false,
        merged: 0,
    }
}

/// Inputs in the order of their stamps, each with when it arrived.
type Held<T> = Sequencer<(u64, T)>;

/// The inputs of `seq` due at `now_ns`: in order, then any held `max_hold_ns` or longer, or all
/// of them on `flush`.
fn release<T: Sequenced>(seq: &mut Held<T>, now_ns: u64, max_hold_ns: u64, flush: bool) -> Vec<T> {
    let mut due: Vec<T> = std::iter::from_fn(|| seq.pop()).map(|(_, t)| t).collect();
    loop {
        let overdue = seq
            .peek()
            .is_some_and(|(at, _)| flush || now_ns >= at.saturating_add(max_hold_ns));
        if !overdue {
            break;
        }
        if let Some((_, t)) = seq.flush() {
            due.push(t);
        }
        due.extend(std::iter::from_fn(|| seq.pop()).map(|(_, t)| t));
    }
    due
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
        let overdue = self
            .held
            .peek()
            .map(|(at, _)| at.saturating_add(self.timing.max_hold_ns));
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

/// The planner's state machine: goals, the field's grids, pose, stop and config in; path and
/// status out.
#[derive(Debug)]
pub struct PlannerMachine {
    node: PlannerNode,
    timing: PlannerTiming,
    robot: RobotId,
    held: Held<PlannerInput>,
    namer: Namer,
    next_refresh_ns: Option<u64>,
    /// When the occupancy was last heard of (a full grid, an update or a heartbeat).
    grid_heard_ns: Option<u64>,
    /// The next step's number.
    seq: u64,
}

impl PlannerMachine {
    #[must_use]
    pub fn new(node: PlannerNode, timing: PlannerTiming) -> Self {
        Self {
            robot: node.robot_id().clone(),
            node,
            timing,
            held: PlannerInput::sequencer(),
            namer: Namer::default(),
            next_refresh_ns: None,
            grid_heard_ns: None,
            seq: 0,
        }
    }

    #[must_use]
    pub fn node(&self) -> &PlannerNode {
        &self.node
    }

    /// The node, for what precedes the first step (a goal restored from disk).
    pub fn node_mut(&mut self) -> &mut PlannerNode {
        &mut self.node
    }

    /// When the machine next has something to do without an input (an input overdue, the
    /// path's refresh), if ever.
    #[must_use]
    pub fn deadline(&self) -> Option<u64> {
        let overdue = self
            .held
            .peek()
            .map(|(at, _)| at.saturating_add(self.timing.max_hold_ns));
        [overdue, self.next_refresh_ns].into_iter().flatten().min()
    }

    /// One step at `now_ns`: takes `inputs` (in arrival order; an occupancy grid that is the
    /// one planned on, the field's periodic republish, is nothing new and dropped), notes that
    /// the occupancy was last heard of at `grid_heard_ns` (a heartbeat counts), plans on what
    /// is due (everything held on `flush`), and refreshes the path, or reports the field gone
    /// silent, when that is due.
    pub fn step(
        &mut self,
        now_ns: u64,
        inputs: Vec<PlannerInput>,
        grid_heard_ns: Option<u64>,
        flush: bool,
    ) -> Stepped {
        let mut names = Vec::with_capacity(inputs.len());
        for input in inputs {
            names.push(self.namer.name(input.topic(), input.stamp()));
            if let PlannerInput::Occupancy(grid) = &input {
                if self.node.is_current_grid(grid) {
                    continue;
                }
            }
            self.held
                .push(input.stream(), input.stamp_ns(), (now_ns, input));
        }
        let heard_changed = grid_heard_ns.is_some() && grid_heard_ns != self.grid_heard_ns;
        if grid_heard_ns.is_some() {
            self.grid_heard_ns = grid_heard_ns;
        }
        let mut stepped = Stepped::default();
        let next = *self
            .next_refresh_ns
            .get_or_insert(now_ns.saturating_add(self.timing.refresh_ns));
        let tick = now_ns >= next;
        if tick {
            self.next_refresh_ns = Some(now_ns.saturating_add(self.timing.refresh_ns));
            let out = self.on_tick(now_ns);
            push_plan(out, &mut stepped.outputs);
        }
        let due = release(&mut self.held, now_ns, self.timing.max_hold_ns, flush);
        let acted = !names.is_empty() || !due.is_empty() || flush || tick || heard_changed;
        for input in due {
            let what = match &input {
                PlannerInput::Occupancy(_) => "occupancy dropped",
                PlannerInput::HeatFlux(_) => "heat flux dropped",
                PlannerInput::Obstacles(_) => "obstacles dropped",
                _ => "planner input dropped",
            };
            match self.node.step(input) {
                Ok(out) => push_plan(out, &mut stepped.outputs),
                Err(e) => stepped.refused.push((what, e)),
            }
        }
        if acted {
            let mut step = step_message(&self.robot, &mut self.seq, now_ns, names);
            step.grid_heard_ns = self.grid_heard_ns;
            step.flush = flush;
            stepped.step = Some(step);
        }
        stepped
    }

    /// The refresh: the current path again, or `link_lost` when the grids have stopped.
    fn on_tick(&mut self, now_ns: u64) -> PlannerOutput {
        let age_ns = self.grid_heard_ns.map(|at| now_ns.saturating_sub(at));
        match age_ns {
            Some(age) if age > self.timing.max_grid_age_ns => self.node.on_inputs_stale(
                now_ns,
                &format!(
                    "no occupancy grid from the field service for {:.1} s (limit {:.1} s)",
                    age as f64 * 1e-9,
                    self.timing.max_grid_age_ns as f64 * 1e-9
                ),
            ),
            _ => PlannerOutput {
                path: self.node.refresh(now_ns),
                status: None,
            },
        }
    }
}

fn push_plan(out: PlannerOutput, to: &mut Vec<Out>) {
    if let Some(p) = out.path {
        to.push(Out::Path(p));
    }
    if let Some(s) = out.status {
        to.push(Out::Status(s));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_large_grid_is_republished_in_full_within_the_byte_budget() {
        let t = FieldTiming::default();
        let period = t.republish_period_ns;
        // The paper's 200 × 200 grids: every period.
        assert_eq!(t.republish_interval_ns(160_000), period);
        assert_eq!(t.republish_interval_ns(40_000), period);
        assert_eq!(t.republish_interval_ns(0), period);
        // 2000 × 2000 at 1 MB/s: the heat flux's 16 MB, the occupancy's 4 MB.
        assert_eq!(t.republish_interval_ns(16_000_000), 16 * NS_PER_S);
        assert_eq!(t.republish_interval_ns(4_000_000), 4 * NS_PER_S);
        // The average rate of repetition never exceeds the budget (nor one grid a period).
        for bytes in [1_000, 2_000_000, 2_000_001, 7_777_777, 100_000_000] {
            let interval_s = t.republish_interval_ns(bytes) as f64 * 1e-9;
            assert!(bytes as f64 / interval_s <= t.republish_bytes_per_s * (1.0 + 1e-9));
            assert!(t.republish_interval_ns(bytes) >= period);
        }
        // A budget of nothing never republishes in full.
        let none = FieldTiming {
            republish_bytes_per_s: 0.0,
            ..t
        };
        assert_eq!(none.republish_interval_ns(1), u64::MAX);
    }

    #[test]
    fn inputs_are_named_by_key_stamp_and_delivery() {
        let mut namer = Namer::default();
        let a = namer.name(Topic::Pose, 5);
        let b = namer.name(Topic::Pose, 5);
        let c = namer.name(Topic::Pose, 6);
        let d = namer.name(Topic::Lidar, 6);
        assert_eq!((a.n, b.n, c.n, d.n), (0, 1, 0, 0));
        assert_eq!(a.topic, "state/pose");
        assert_eq!(d.topic, "sensors/lidar");
    }
}
