//! The edge as pure state machines: the field service's ([`FieldMachine`]) and the planner's
//! ([`PlannerMachine`]), each driven in [`Step`]s by its Zenoh shell live and by
//! `firefield replay --run-edge` from a recording alike.
//!
//! A step is one call: the inputs that arrived since the last one, and `now`. Inside a machine
//! is everything that makes the service's outputs: the order of the inputs (a [`Sequencer`],
//! each input held at most `max_hold_ns` after it arrived), the field's catch-up when it is
//! behind (more than `merge_above` inputs due at one step fold into one update), the encoding
//! of each grid in full or as a windowed update (one [`WindowEncoder`](firefield_proto::updates::WindowEncoder) per grid), the periodic
//! republish of the unchanged outputs (a grid in full within its byte budget, its heartbeat
//! otherwise), and the planner's refresh of its path and its judgement of a field gone silent.
//! All of it runs on `now` as the caller gives it (virtual time), never on a clock of its own.
//!
//! Each step that did anything is described by a [`Step`] message (its `now` and its inputs by
//! key and stamp), which the shell publishes on `field/steps` or `plan/steps`: the same steps
//! on the same inputs give the same outputs, byte for byte, so a recording of a mission re-runs
//! the edge exactly as it ran, even where it fell behind.

mod field;
mod planner;

use std::collections::HashMap;

use firefield_proto::RobotId;
use firefield_proto::keys::Topic;
use firefield_proto::msg::{Fires, GridUpdate, Header, Path, Status, Step, StepInput};

use crate::NodeError;
use crate::field::FieldInput;
use crate::planner::PlannerInput;
use crate::sequence::{Sequenced, Sequencer};
use crate::wire_grid::SharedGrid;

const NS_PER_S: u64 = 1_000_000_000;

pub use field::{FieldMachine, FieldTiming};
pub use planner::{PlannerMachine, PlannerTiming};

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

/// When the first input held in `seq` will have waited `max_hold_ns`, if one is held: the
/// latest time the machine steps again without an input.
fn overdue_at<T: Sequenced>(seq: &Held<T>, max_hold_ns: u64) -> Option<u64> {
    seq.peek().map(|(at, _)| at.saturating_add(max_hold_ns))
}

/// The inputs of `seq` due at `now_ns`: in order, then any held `max_hold_ns` or longer, or all
/// of them on `flush`.
fn release<T: Sequenced>(seq: &mut Held<T>, now_ns: u64, max_hold_ns: u64, flush: bool) -> Vec<T> {
    let mut due: Vec<T> = std::iter::from_fn(|| seq.pop()).map(|(_, t)| t).collect();
    loop {
        let overdue = overdue_at(seq, max_hold_ns).is_some_and(|at| flush || now_ns >= at);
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
