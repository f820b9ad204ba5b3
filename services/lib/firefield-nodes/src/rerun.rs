//! The edge re-run on a recorded mission: the same [`FieldMachine`] and [`PlannerMachine`] the
//! live services drive, stepped as the live services stepped them (`firefield replay
//! --run-edge`).
//!
//! A recording of a firefield edge holds, besides the inputs, each service's [`Step`]s
//! (`field/steps`, `plan/steps`): when it called its machine and with which inputs. A machine
//! whose steps are in the recording is *followed*: each step runs at its own `now` on the
//! inputs it names, which gives the outputs the live service gave, byte for byte, even where it
//! fell behind and folded inputs together. A machine without steps in the recording (an older
//! recording, another edge) is *driven*: each recorded input is one step at its log time.
//!
//! The planner's grids are the field machine's outputs in the re-run, never the recorded ones.

use std::collections::{BTreeMap, HashMap, VecDeque};

use firefield_proto::keys::Topic;
use firefield_proto::msg::{
    FieldConfig, FleetFires, Goal, Grid, HotClusters, OperatorFire, PointCloud, Pose, Step,
    StepInput, Stop,
};

use crate::NodeError;
use crate::edge::{FieldMachine, Namer, Out, PlannerMachine, Stepped};
use crate::field::FieldInput;
use crate::planner::PlannerInput;

/// How long after a step was recorded (in the recorder's time) the inputs it names may still
/// turn up in the recording (they come from other publishers, over other links, than the
/// step): after that, the step runs without them and they count as missing.
pub const LOOKAHEAD_NS: u64 = 5_000_000_000;

/// A message out of the re-run: its topic (of the re-run's robot) and its payload.
pub type KeyedPayload = (Topic, Vec<u8>);

/// Which machines follow the recorded steps.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Follow {
    pub field: bool,
    pub planner: bool,
}

/// What the re-run did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RerunStats {
    /// Recorded steps run.
    pub steps_followed: u64,
    /// Inputs a recorded step named that the recording does not hold (the recorder missed
    /// them): the step ran without them, and the outputs from there on may differ.
    pub missing_inputs: u64,
    /// Recorded steps that never reached the recording (gaps in their `seq`): the re-run
    /// differs from the first on.
    pub steps_lost: u64,
    /// Inputs the nodes refused (invalid for the node, as live).
    pub node_refused: u64,
}

/// A recorded input, decoded.
#[derive(Debug, Clone)]
enum Msg {
    Pose(Pose),
    Lidar(PointCloud),
    HotClusters(HotClusters),
    FleetFires(FleetFires),
    OperatorFire(OperatorFire),
    Config(FieldConfig),
    Goal(Goal),
    Stop(Stop),
    Grid(Topic, Grid),
}

impl Msg {
    fn decode(topic: Topic, payload: &[u8]) -> Result<Option<Self>, NodeError> {
        fn d<T: firefield_proto::Message>(payload: &[u8]) -> Result<T, NodeError> {
            Ok(firefield_proto::decode(payload)?)
        }
        Ok(Some(match topic {
            Topic::Pose => Self::Pose(d(payload)?),
            Topic::Lidar => Self::Lidar(d(payload)?),
            Topic::HotClusters => Self::HotClusters(d(payload)?),
            Topic::FleetFires => Self::FleetFires(d(payload)?),
            Topic::OperatorFires => Self::OperatorFire(d(payload)?),
            Topic::FieldConfig => Self::Config(d(payload)?),
            Topic::Goal => Self::Goal(d(payload)?),
            Topic::Stop => Self::Stop(d(payload)?),
            _ => return Ok(None),
        }))
    }

    fn stamp_ns(&self) -> u64 {
        match self {
            Self::Pose(m) => m.stamp_ns,
            Self::Lidar(m) => m.stamp_ns,
            Self::HotClusters(m) => m.stamp_ns,
            Self::FleetFires(m) => m.stamp_ns,
            Self::OperatorFire(m) => m.stamp_ns,
            Self::Config(m) => m.stamp_ns,
            Self::Goal(m) => m.stamp_ns,
            Self::Stop(m) => m.stamp_ns,
            Self::Grid(_, m) => m.stamp_ns,
        }
    }

    fn field(&self) -> Option<FieldInput> {
        Some(match self {
            Self::Pose(m) => FieldInput::Pose(m.clone()),
            Self::Lidar(m) => FieldInput::Lidar(m.clone()),
            Self::HotClusters(m) => FieldInput::HotClusters(m.clone()),
            Self::FleetFires(m) => FieldInput::FleetFires(m.clone()),
            Self::OperatorFire(m) => FieldInput::OperatorFire(m.clone()),
            Self::Config(m) => FieldInput::Config(m.clone()),
            _ => return None,
        })
    }

    fn planner(&self) -> Option<PlannerInput> {
        Some(match self {
            Self::Pose(m) => PlannerInput::Pose(m.clone()),
            Self::Config(m) => PlannerInput::Config(m.clone()),
            Self::Goal(m) => PlannerInput::Goal(m.clone()),
            Self::Stop(m) => PlannerInput::Stop(m.clone()),
            Self::Grid(Topic::Occupancy, g) => PlannerInput::Occupancy(g.clone()),
            Self::Grid(Topic::HeatFlux, g) => PlannerInput::HeatFlux(g.clone()),
            Self::Grid(Topic::Obstacles, g) => PlannerInput::Obstacles(g.clone()),
            _ => return None,
        })
    }
}

const FIELD: u8 = 1;
const PLANNER: u8 = 2;

/// The inputs waiting for the recorded steps that name them.
#[derive(Debug, Default)]
struct Pool {
    /// Recorded inputs by name.
    entries: HashMap<(Topic, u64, u32), Entry>,
    namer: Namer,
    /// The field's grids by topic and stamp, each with the `now` of the step that made it.
    grids: HashMap<Topic, BTreeMap<u64, Vec<(u64, Grid)>>>,
    /// The last input taken of each topic: a step that names it again (the same message
    /// delivered twice to the service, as its own put echoed back, while the recorder got it
    /// once) gets it again.
    taken: HashMap<Topic, (u64, Msg)>,
}

#[derive(Debug)]
struct Entry {
    arrived_ns: u64,
    msg: Msg,
    /// The followed machines still to take it.
    takers: u8,
}

fn is_grid(topic: Topic) -> bool {
    matches!(topic, Topic::Occupancy | Topic::HeatFlux | Topic::Obstacles)
}

impl Pool {
    fn add(&mut self, topic: Topic, msg: Msg, takers: u8, arrived_ns: u64) {
        let n = self.namer.name(topic, msg.stamp_ns()).n;
        self.entries.insert(
            (topic, msg.stamp_ns(), n),
            Entry {
                arrived_ns,
                msg,
                takers,
            },
        );
    }

    /// A grid the field made at the step of `now_ns`.
    fn add_grid(&mut self, topic: Topic, grid: Grid, now_ns: u64) {
        self.grids
            .entry(topic)
            .or_default()
            .entry(grid.stamp_ns)
            .or_default()
            .push((now_ns, grid));
    }

    fn key(input: &StepInput) -> Option<(Topic, u64, u32)> {
        let (group, name) = input.topic.split_once('/')?;
        let topic = Topic::from_parts(group, name)?;
        Some((topic, input.stamp_ns, input.n))
    }

    /// Whether the input named is in for a step at `now_ns`. A grid is named by its stamp:
    /// the one a step takes is the last of that stamp the field made by the step's `now` (the
    /// full grid, its update and its republishes of one stamp all give the same grid; two
    /// updates of one stamp, the later).
    fn has(&self, input: &StepInput, now_ns: u64) -> bool {
        match Self::key(input) {
            Some((topic, stamp, _)) if is_grid(topic) => self
                .grids
                .get(&topic)
                .and_then(|g| g.get(&stamp))
                .is_some_and(|v| v.iter().any(|(at, _)| *at <= now_ns)),
            Some(key) => self.entries.contains_key(&key) || self.again(key).is_some(),
            None => false,
        }
    }

    /// The input of `key` taken before, when the step names another delivery of it.
    fn again(&self, (topic, stamp, n): (Topic, u64, u32)) -> Option<&Msg> {
        let (taken_stamp, msg) = self.taken.get(&topic)?;
        (n > 0 && *taken_stamp == stamp).then_some(msg)
    }

    /// The input for `taker` at a step at `now_ns`; `taker` no longer waits for it.
    fn take(&mut self, input: &StepInput, taker: u8, now_ns: u64) -> Option<Msg> {
        let key = Self::key(input)?;
        let (topic, stamp, _) = key;
        if is_grid(topic) {
            let grids = self.grids.get_mut(&topic)?;
            let grid = grids
                .get(&stamp)?
                .iter()
                .rev()
                .find(|(at, _)| *at <= now_ns)
                .map(|(_, g)| g.clone())?;
            // The planner takes the grids in the order they were made: the older ones are
            // named by no later step.
            grids.retain(|s, _| *s >= stamp);
            return Some(Msg::Grid(topic, grid));
        }
        let Some(entry) = self.entries.get_mut(&key) else {
            return self.again(key).cloned();
        };
        entry.takers &= !taker;
        let msg = if entry.takers == 0 {
            self.entries.remove(&key).map(|e| e.msg)?
        } else {
            entry.msg.clone()
        };
        self.taken.insert(topic, (stamp, msg.clone()));
        Some(msg)
    }

    /// Forgets the recorded inputs that arrived before `before_ns`: no step names them now.
    fn evict(&mut self, before_ns: u64) {
        self.entries.retain(|_, e| e.arrived_ns >= before_ns);
    }
}

/// See the module documentation.
#[derive(Debug)]
pub struct Rerun {
    field: FieldMachine,
    planner: PlannerMachine,
    follow: Follow,
    pool: Pool,
    /// The recorded steps still to run, each with when it was recorded.
    field_steps: VecDeque<(u64, Step)>,
    planner_steps: VecDeque<(u64, Step)>,
    /// The latest recorded time seen.
    now_ns: u64,
    /// The next recorded step expected of the field and of the planner.
    next_seq: (u64, u64),
    stats: RerunStats,
}

impl Rerun {
    #[must_use]
    pub fn new(field: FieldMachine, planner: PlannerMachine, follow: Follow) -> Self {
        Self {
            field,
            planner,
            follow,
            pool: Pool::default(),
            field_steps: VecDeque::new(),
            planner_steps: VecDeque::new(),
            now_ns: 0,
            next_seq: (0, 0),
            stats: RerunStats::default(),
        }
    }

    #[must_use]
    pub fn stats(&self) -> RerunStats {
        self.stats
    }

    /// One recorded message of the robot on `topic`, received at `log_time_ns`: an input of
    /// the edge or one of its services' steps (anything else is ignored). Returns what the
    /// machines publish as a result, in order. An undecodable payload is refused (an error; the
    /// re-run goes on without it).
    pub fn on_recorded(
        &mut self,
        topic: Topic,
        payload: &[u8],
        log_time_ns: u64,
    ) -> Result<Vec<KeyedPayload>, NodeError> {
        self.now_ns = self.now_ns.max(log_time_ns);
        let mut out = Vec::new();
        match topic {
            Topic::FieldSteps | Topic::PlanSteps => {
                let step: Step = firefield_proto::decode(payload)?;
                let (queue, next) = match (topic, self.follow.field, self.follow.planner) {
                    (Topic::FieldSteps, true, _) => (&mut self.field_steps, &mut self.next_seq.0),
                    (Topic::PlanSteps, _, true) => (&mut self.planner_steps, &mut self.next_seq.1),
                    _ => return Ok(out),
                };
                self.stats.steps_lost += step.seq.saturating_sub(*next);
                *next = step.seq + 1;
                queue.push_back((log_time_ns, step));
            }
            _ => {
                let Some(msg) = Msg::decode(topic, payload)? else {
                    return Ok(out);
                };
                let mut takers = 0;
                if msg.field().is_some() {
                    if self.follow.field {
                        takers |= FIELD;
                    } else if let Some(input) = msg.field() {
                        let stepped = self.field.step(log_time_ns, vec![input], false);
                        self.field_out(log_time_ns, &stepped, &mut out)?;
                    }
                }
                if msg.planner().is_some() {
                    if self.follow.planner {
                        takers |= PLANNER;
                    } else if let Some(input) = msg.planner() {
                        let stepped = self.planner.step(log_time_ns, vec![input], None, false);
                        self.planner_out(&stepped, &mut out)?;
                    }
                }
                if takers != 0 {
                    self.pool.add(topic, msg, takers, log_time_ns);
                }
            }
        }
        self.run_ready(&mut out)?;
        self.pool
            .evict(self.now_ns.saturating_sub(4 * LOOKAHEAD_NS));
        Ok(out)
    }

    /// The end of the recording: the steps still queued run on what the recording holds, and
    /// a driven machine releases everything it still holds.
    pub fn finish(&mut self) -> Result<Vec<KeyedPayload>, NodeError> {
        let mut out = Vec::new();
        let last_ns = self.now_ns;
        self.now_ns = u64::MAX;
        self.run_ready(&mut out)?;
        if !self.follow.field {
            let stepped = self.field.step(last_ns, Vec::new(), true);
            self.field_out(last_ns, &stepped, &mut out)?;
        }
        if !self.follow.planner {
            let stepped = self.planner.step(last_ns, Vec::new(), None, true);
            self.planner_out(&stepped, &mut out)?;
        }
        Ok(out)
    }

    /// Runs every queued step whose inputs are all in, or whose inputs are overdue.
    fn run_ready(&mut self, out: &mut Vec<KeyedPayload>) -> Result<(), NodeError> {
        loop {
            let mut progress = false;
            while let Some(step) = self.ready(true) {
                self.run_field_step(&step, out)?;
                progress = true;
            }
            while let Some(step) = self.ready(false) {
                self.run_planner_step(&step, out)?;
                progress = true;
            }
            if !progress {
                return Ok(());
            }
        }
    }

    /// The next step of the field's (or the planner's) queue if it may run now.
    fn ready(&mut self, field: bool) -> Option<Step> {
        let queue = if field {
            &mut self.field_steps
        } else {
            &mut self.planner_steps
        };
        let (logged_ns, step) = queue.front()?;
        let overdue = self.now_ns >= logged_ns.saturating_add(LOOKAHEAD_NS);
        if overdue || step.inputs.iter().all(|i| self.pool.has(i, step.stamp_ns)) {
            queue.pop_front().map(|(_, step)| step)
        } else {
            None
        }
    }

    /// The inputs `step` names, for `taker`, as `convert` makes them (what the recording
    /// lacks is counted, and the step runs without it).
    fn inputs_of<T>(
        &mut self,
        step: &Step,
        taker: u8,
        convert: impl Fn(&Msg) -> Option<T>,
    ) -> Vec<T> {
        let mut inputs = Vec::with_capacity(step.inputs.len());
        for name in &step.inputs {
            match self
                .pool
                .take(name, taker, step.stamp_ns)
                .as_ref()
                .and_then(&convert)
            {
                Some(input) => inputs.push(input),
                None => self.stats.missing_inputs += 1,
            }
        }
        self.stats.steps_followed += 1;
        inputs
    }

    fn run_field_step(
        &mut self,
        step: &Step,
        out: &mut Vec<KeyedPayload>,
    ) -> Result<(), NodeError> {
        let inputs = self.inputs_of(step, FIELD, Msg::field);
        let stepped = self.field.step(step.stamp_ns, inputs, step.flush);
        self.field_out(step.stamp_ns, &stepped, out)
    }

    fn run_planner_step(
        &mut self,
        step: &Step,
        out: &mut Vec<KeyedPayload>,
    ) -> Result<(), NodeError> {
        let inputs = self.inputs_of(step, PLANNER, Msg::planner);
        let stepped = self
            .planner
            .step(step.stamp_ns, inputs, step.grid_heard_ns, step.flush);
        self.planner_out(&stepped, out)
    }

    /// The field's outputs, encoded; its grids go on to the planner, as the live planner
    /// assembles them: to the pool for a followed planner, else at once.
    fn field_out(
        &mut self,
        now_ns: u64,
        stepped: &Stepped,
        out: &mut Vec<KeyedPayload>,
    ) -> Result<(), NodeError> {
        self.stats.node_refused += stepped.refused.len() as u64;
        let mut grids = Vec::new();
        let mut heard = false;
        for o in &stepped.outputs {
            out.push((o.topic(), o.encode()?));
            let grid = match o {
                Out::Grid { topic, grid } => Some((*topic, grid.snapshot())),
                Out::Update {
                    topic,
                    latest: Some(grid),
                    ..
                } => topic.updated_grid().map(|t| (t, grid.snapshot())),
                _ => None,
            };
            heard |= matches!(o.topic(), Topic::Occupancy | Topic::OccupancyUpdate);
            if let Some((topic, grid)) = grid {
                grids.push((topic, grid));
            }
        }
        if let Some(step) = &stepped.step {
            out.push((Topic::FieldSteps, firefield_proto::encode(step)?));
        }
        if self.follow.planner {
            for (topic, grid) in grids {
                self.pool.add_grid(topic, grid, now_ns);
            }
        } else if !grids.is_empty() || heard {
            let inputs = grids
                .into_iter()
                .filter_map(|(t, g)| Msg::Grid(t, g).planner())
                .collect();
            let heard_ns = heard.then_some(now_ns);
            let stepped = self.planner.step(now_ns, inputs, heard_ns, false);
            self.planner_out(&stepped, out)?;
        }
        Ok(())
    }

    fn planner_out(
        &mut self,
        stepped: &Stepped,
        out: &mut Vec<KeyedPayload>,
    ) -> Result<(), NodeError> {
        self.stats.node_refused += stepped.refused.len() as u64;
        for o in &stepped.outputs {
            out.push((o.topic(), o.encode()?));
        }
        if let Some(step) = &stepped.step {
            out.push((Topic::PlanSteps, firefield_proto::encode(step)?));
        }
        Ok(())
    }
}
