//! The planner's machine ([`PlannerMachine`]) and its timing.

use firefield_proto::RobotId;

use super::{Held, Keyed, NS_PER_S, Namer, Out, Stepped, overdue_at, release, step_message};
use crate::planner::{PlannerInput, PlannerNode, PlannerOutput};
use crate::sequence::Sequenced;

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
        let overdue = overdue_at(&self.held, self.timing.max_hold_ns);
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
