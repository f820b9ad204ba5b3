//! The planner service's logic (edge): plans on every new goal and every new grid, reports the
//! path with its exposure and the state of the goal (docs/protocol.md, `plan/status`).

use firefield_core::exposure::{self, NOMINAL_SPEED_M_S};
use firefield_core::grid::GridSpec;
use firefield_core::plan::{CostMap, DEFAULT_BETA, PlanError, SearchWorkspace};
use firefield_proto::RobotId;
use firefield_proto::msg::{FieldConfig, Goal, Grid, Header, Path, PlanState, Pose, Status, Stop};
use nalgebra::Point2;

use crate::NodeError;
use crate::convert::grid_spec;
use crate::sequence::{Cadence, Sequenced};

/// The robot is at the goal within this distance, m.
pub const DEFAULT_REACHED_TOLERANCE_M: f64 = 0.3;

/// Poses kept for plans on inputs stamped in the past (a grid is stamped with the sensor input
/// it was computed on): at 50 Hz, 10 s.
pub const POSE_HISTORY: usize = 512;

/// What the planner publishes after an input.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlannerOutput {
    pub path: Option<Path>,
    pub status: Option<Status>,
}

/// An input of the planner node, handed to it one at a time in the order of a [`Sequencer`](crate::sequence::Sequencer)
/// (see [`Sequenced::sequencer`]) and at its own stamp, as the field's are: a grid is planned
/// from the robot's pose at the grid's stamp, however the two arrived.
#[derive(Debug, Clone)]
pub enum PlannerInput {
    Config(FieldConfig),
    Goal(Goal),
    Stop(Stop),
    Pose(Pose),
    HeatFlux(Grid),
    Obstacles(Grid),
    Occupancy(Grid),
}

impl Sequenced for PlannerInput {
    /// The streams in rank order: only the robot's pose is periodic. A grid is stamped with
    /// the input it was computed on, so it waits for the pose stream to pass that stamp, and
    /// its heat flux and obstacles (published first, same stamp) come before it.
    const CADENCE: &'static [Cadence] = &[
        Cadence::Sporadic,
        Cadence::Sporadic,
        Cadence::Sporadic,
        Cadence::Periodic,
        Cadence::Sporadic,
        Cadence::Sporadic,
        Cadence::Sporadic,
    ];
    const CAPACITY: usize = 256;

    fn stream(&self) -> usize {
        match self {
            Self::Config(_) => 0,
            Self::Goal(_) => 1,
            Self::Stop(_) => 2,
            Self::Pose(_) => 3,
            Self::HeatFlux(_) => 4,
            Self::Obstacles(_) => 5,
            Self::Occupancy(_) => 6,
        }
    }

    fn stamp_ns(&self) -> u64 {
        match self {
            Self::Config(m) => m.stamp_ns,
            Self::Goal(m) => m.stamp_ns,
            Self::Stop(m) => m.stamp_ns,
            Self::Pose(m) => m.stamp_ns,
            Self::HeatFlux(m) | Self::Obstacles(m) | Self::Occupancy(m) => m.stamp_ns,
        }
    }
}

/// The planner node.
#[derive(Debug)]
pub struct PlannerNode {
    robot: RobotId,
    beta: f64,
    speed_m_s: f64,
    reached_tolerance_m: f64,
    goal: Option<Goal>,
    grid: Option<(GridSpec, Vec<f32>)>,
    /// The stamp and bytes of the occupancy grid planned on: the field service's periodic
    /// republish of it is not planned again.
    grid_wire: Option<(u64, Vec<u8>)>,
    heat_flux: Option<(GridSpec, Vec<f32>)>,
    /// The geometric obstacles of `field/obstacles`.
    obstacles: Option<(GridSpec, Vec<bool>)>,
    /// The robot's recent poses by stamp (at most [`POSE_HISTORY`]): a plan starts at the
    /// robot's pose at the stamp of the input that asked for it, as a transform lookup does.
    poses: std::collections::VecDeque<(u64, Point2<f64>)>,
    state: Option<PlanState>,
    last_cells: Vec<(usize, usize)>,
    /// The last path published for the current goal: sent again by [`PlannerNode::refresh`].
    last_path: Option<Path>,
    replans: u32,
    /// A*'s vectors, kept from one plan to the next ([`SearchWorkspace`]).
    search: SearchWorkspace,
}

impl PlannerNode {
    #[must_use]
    pub fn new(robot: RobotId) -> Self {
        Self {
            robot,
            beta: DEFAULT_BETA,
            speed_m_s: NOMINAL_SPEED_M_S,
            reached_tolerance_m: DEFAULT_REACHED_TOLERANCE_M,
            goal: None,
            grid: None,
            grid_wire: None,
            heat_flux: None,
            obstacles: None,
            poses: std::collections::VecDeque::new(),
            state: None,
            last_cells: Vec::new(),
            last_path: None,
            replans: 0,
            search: SearchWorkspace::new(),
        }
    }

    /// The robot this node serves.
    #[must_use]
    pub fn robot_id(&self) -> &RobotId {
        &self.robot
    }

    /// Times a plan for the current goal changed after the first one.
    #[must_use]
    pub fn replans(&self) -> u32 {
        self.replans
    }

    #[must_use]
    pub fn state(&self) -> Option<PlanState> {
        self.state
    }

    #[must_use]
    pub fn goal(&self) -> Option<&Goal> {
        self.goal.as_ref()
    }

    /// A new goal replaces the current one and is planned at once.
    pub fn on_goal(&mut self, now_ns: u64, goal: Goal) -> PlannerOutput {
        self.goal = Some(goal);
        self.last_cells.clear();
        self.last_path = None;
        self.replans = 0;
        self.state = None;
        self.plan(now_ns)
    }

    /// The operator cancels the goal (`DELETE .../goal`) or stops the robot.
    pub fn on_cancel(&mut self, now_ns: u64, state: PlanState, message: &str) -> PlannerOutput {
        let Some(goal) = self.goal.take() else {
            return PlannerOutput::default();
        };
        self.last_cells.clear();
        self.last_path = None;
        self.state = Some(state);
        PlannerOutput {
            path: None,
            status: Some(self.status(now_ns, &goal.goal_id, state, message.to_owned())),
        }
    }

    /// `plan/stop`: a stop drops the goal (`stopped`); a cancel naming the current goal drops
    /// it (`cancelled`); a cancel naming another goal is ignored.
    pub fn on_stop(&mut self, now_ns: u64, stop: &Stop) -> PlannerOutput {
        let reason = if stop.reason.is_empty() {
            String::new()
        } else {
            format!(": {}", stop.reason)
        };
        if stop.is_stop() {
            return self.on_cancel(now_ns, PlanState::Stopped, &format!("stopped{reason}"));
        }
        match &self.goal {
            Some(goal) if goal.goal_id == stop.goal_id => {
                self.on_cancel(now_ns, PlanState::Cancelled, &format!("cancelled{reason}"))
            }
            _ => PlannerOutput::default(),
        }
    }

    /// Takes one input at its own stamp: the stamp of every path and status it gives.
    pub fn step(&mut self, input: PlannerInput) -> Result<PlannerOutput, NodeError> {
        let now_ns = input.stamp_ns();
        Ok(match input {
            PlannerInput::Config(m) => self.on_config(now_ns, &m),
            PlannerInput::Goal(m) => self.on_goal(now_ns, m),
            PlannerInput::Stop(m) => self.on_stop(now_ns, &m),
            PlannerInput::Pose(m) => self.on_pose(now_ns, &m),
            PlannerInput::HeatFlux(m) => {
                self.on_heat_flux(&m)?;
                PlannerOutput::default()
            }
            PlannerInput::Obstacles(m) => {
                self.on_obstacles(&m)?;
                PlannerOutput::default()
            }
            PlannerInput::Occupancy(m) => self.on_occupancy(now_ns, &m)?,
        })
    }

    /// Whether `grid` is the occupancy grid already planned on (same stamp, same cells): the
    /// field service sends its unchanged grid again every few seconds.
    #[must_use]
    pub fn is_current_grid(&self, grid: &Grid) -> bool {
        self.grid.is_some()
            && self
                .grid_wire
                .as_ref()
                .is_some_and(|(stamp, data)| *stamp == grid.stamp_ns && *data == grid.data)
    }

    /// `field/occupancy`: replan on the new grid (the grid already planned on, sent again, is
    /// ignored).
    pub fn on_occupancy(&mut self, now_ns: u64, grid: &Grid) -> Result<PlannerOutput, NodeError> {
        if self.is_current_grid(grid) {
            return Ok(PlannerOutput::default());
        }
        let spec = grid_spec(grid)?;
        // Unknown cells (255) are taken as free, as the paper's unobserved cells are.
        let occupancy = grid.occupancy_f32(0.0)?;
        self.grid = Some((spec, occupancy));
        self.grid_wire = Some((grid.stamp_ns, grid.data.clone()));
        Ok(self.plan(now_ns))
    }

    /// `field/heat_flux`: used for the exposure report of the next plan.
    pub fn on_heat_flux(&mut self, grid: &Grid) -> Result<(), NodeError> {
        self.heat_flux = Some((grid_spec(grid)?, grid.heat_flux_w_m2()?));
        Ok(())
    }

    /// `field/obstacles`: the geometric obstacles an escape from a hazard must not enter
    /// (with the heat flux of the same grid, what lets the planner plan one).
    pub fn on_obstacles(&mut self, grid: &Grid) -> Result<(), NodeError> {
        let spec = grid_spec(grid)?;
        let mask = grid
            .occupancy_u8()?
            .iter()
            .map(|&b| b == firefield_proto::msg::OCCUPANCY_LETHAL)
            .collect();
        self.obstacles = Some((spec, mask));
        Ok(())
    }

    /// `config/field`: β of the cost.
    pub fn on_config(&mut self, now_ns: u64, config: &FieldConfig) -> PlannerOutput {
        if config.beta.is_finite()
            && config.beta >= 0.0
            && config.beta.to_bits() != self.beta.to_bits()
        {
            self.beta = config.beta;
            return self.plan(now_ns);
        }
        PlannerOutput::default()
    }

    /// `state/pose`: the start of the next plan; reports `reached` at the goal.
    pub fn on_pose(&mut self, now_ns: u64, pose: &Pose) -> PlannerOutput {
        let first = self.poses.is_empty();
        // In stamp order (a pose out of order goes where it belongs), the oldest dropped.
        let at = self.poses.partition_point(|(t, _)| *t <= pose.stamp_ns);
        self.poses
            .insert(at, (pose.stamp_ns, Point2::new(pose.x_m, pose.y_m)));
        if self.poses.len() > POSE_HISTORY {
            self.poses.pop_front();
        }
        let Some(goal) = &self.goal else {
            return PlannerOutput::default();
        };
        if (pose.x_m - goal.x_m).hypot(pose.y_m - goal.y_m) <= self.reached_tolerance_m {
            let goal_id = goal.goal_id.clone();
            self.goal = None;
            self.last_path = None;
            self.state = Some(PlanState::Reached);
            return PlannerOutput {
                path: None,
                status: Some(self.status(
                    now_ns,
                    &goal_id,
                    PlanState::Reached,
                    "the robot is at the goal".into(),
                )),
            };
        }
        if first {
            self.plan(now_ns)
        } else {
            PlannerOutput::default()
        }
    }

    /// The current path again, stamped `now_ns`, while the robot is to follow it: the robot's
    /// watchdog takes a path as fresh when it arrives, and stops without one
    /// (`stale_plan_s`). Nothing while planning, after a failure, or without a goal.
    pub fn refresh(&mut self, now_ns: u64) -> Option<Path> {
        let goal = self.goal.as_ref()?;
        if !matches!(
            self.state,
            Some(PlanState::Following | PlanState::StartInHazard)
        ) {
            return None;
        }
        let path = self.last_path.as_mut()?;
        if path.goal_id != goal.goal_id {
            return None;
        }
        path.stamp_ns = now_ns;
        Some(path.clone())
    }

    /// The planner's inputs are too old to plan on (no occupancy grid for longer than the
    /// limit): it stops sending paths and reports `link_lost` once; the goal is kept, and the
    /// next grid plans it again and publishes the path even if it is unchanged.
    pub fn on_inputs_stale(&mut self, now_ns: u64, message: &str) -> PlannerOutput {
        let Some(goal) = &self.goal else {
            return PlannerOutput::default();
        };
        if self.state == Some(PlanState::LinkLost) {
            return PlannerOutput::default();
        }
        let goal_id = goal.goal_id.clone();
        self.grid = None;
        self.grid_wire = None;
        self.last_cells.clear();
        self.last_path = None;
        self.state = Some(PlanState::LinkLost);
        PlannerOutput {
            path: None,
            status: Some(self.status(now_ns, &goal_id, PlanState::LinkLost, message.to_owned())),
        }
    }

    fn status(&self, now_ns: u64, goal_id: &str, state: PlanState, message: String) -> Status {
        let h = Header::map(now_ns, &self.robot);
        Status {
            stamp_ns: h.stamp_ns,
            frame_id: h.frame_id,
            robot_id: h.robot_id,
            goal_id: goal_id.to_owned(),
            state,
            message,
        }
    }

    /// The robot's last pose stamped no later than `stamp_ns` (the oldest kept when all are
    /// later).
    fn pose_at(&self, stamp_ns: u64) -> Option<Point2<f64>> {
        let after = self.poses.partition_point(|(t, _)| *t <= stamp_ns);
        self.poses.get(after.saturating_sub(1)).map(|(_, xy)| *xy)
    }

    /// The cost map of `occupancy`; from a start in a hazard, with the obstacles and the heat
    /// of the same grid that an escape needs (copied only then: a plan that is no escape does
    /// not look at them).
    fn cost_map(
        &self,
        spec: &GridSpec,
        occupancy: &[f32],
        start: Point2<f64>,
    ) -> Result<CostMap, PlanError> {
        let map = CostMap::new(*spec, occupancy.to_vec(), self.beta)?;
        let escape = spec
            .cell_of(start.x, start.y)
            .is_some_and(|cell| map.is_lethal(cell));
        match (&self.obstacles, &self.heat_flux) {
            (Some((ospec, obstacle)), Some((fspec, flux)))
                if escape && ospec == spec && fspec == spec =>
            {
                map.with_hazard(obstacle.clone(), flux.clone())
            }
            _ => Ok(map),
        }
    }

    /// Plans from the robot (its pose at `now_ns`) to the goal on the current grid.
    fn plan(&mut self, now_ns: u64) -> PlannerOutput {
        let Some(goal) = self.goal.clone() else {
            return PlannerOutput::default();
        };
        let (Some((spec, occupancy)), Some(start)) = (&self.grid, self.pose_at(now_ns)) else {
            return self.report(
                now_ns,
                &goal.goal_id,
                PlanState::Planning,
                "waiting for the map and the robot's pose".into(),
                None,
            );
        };
        let map = match self.cost_map(spec, occupancy, start) {
            Ok(map) => map,
            Err(e) => {
                return self.report(
                    now_ns,
                    &goal.goal_id,
                    PlanState::NoPath,
                    e.to_string(),
                    None,
                );
            }
        };
        match map.plan_in(&mut self.search, start, Point2::new(goal.x_m, goal.y_m)) {
            Ok(plan) => {
                let mut poses = plan.poses(spec);
                // The path starts at the robot and ends at the goal itself, not at cell centres.
                if let Some(first) = poses.first_mut() {
                    *first = start;
                }
                if let Some(last) = poses.last_mut() {
                    *last = Point2::new(goal.x_m, goal.y_m);
                }
                // The exposure needs the heat flux of the same grid; the length does not.
                let e = match &self.heat_flux {
                    Some((fspec, flux)) if fspec == spec => {
                        exposure::along_poses(spec, flux, &poses, self.speed_m_s)
                    }
                    _ => exposure::Exposure {
                        length_m: poses
                            .windows(2)
                            .map(|w| (w[1].x - w[0].x).hypot(w[1].y - w[0].y))
                            .sum(),
                        ..exposure::Exposure::default()
                    },
                };
                if !self.last_cells.is_empty() && self.last_cells != plan.cells {
                    self.replans += 1;
                }
                let changed = self.last_cells != plan.cells;
                self.last_cells.clone_from(&plan.cells);
                let h = Header::map(now_ns, &self.robot);
                let path = Path {
                    stamp_ns: h.stamp_ns,
                    frame_id: h.frame_id,
                    robot_id: h.robot_id,
                    goal_id: goal.goal_id.clone(),
                    poses: poses.iter().map(|p| [p.x, p.y]).collect(),
                    length_m: e.length_m,
                    cost: plan.cost,
                    max_heat_flux_w_m2: e.max_heat_flux_w_m2,
                    heat_dose_j_m2: e.heat_dose_j_m2,
                };
                let (state, message) = if plan.escape {
                    (
                        PlanState::StartInHazard,
                        format!(
                            "the robot is in a hazard: escaping along {:.1} m",
                            e.length_m
                        ),
                    )
                } else {
                    (
                        PlanState::Following,
                        format!(
                            "{:.1} m, peak {:.0} W/m², dose {:.0} J/m²",
                            e.length_m, e.max_heat_flux_w_m2, e.heat_dose_j_m2
                        ),
                    )
                };
                let status_changed = self.state != Some(state);
                self.state = Some(state);
                if changed {
                    self.last_path = Some(path.clone());
                }
                PlannerOutput {
                    path: changed.then_some(path),
                    status: (changed || status_changed)
                        .then(|| self.status(now_ns, &goal.goal_id, state, message)),
                }
            }
            Err(e) => {
                let state = match e {
                    PlanError::GoalInHazard { .. } => PlanState::GoalInHazard,
                    _ => PlanState::NoPath,
                };
                self.last_cells.clear();
                self.last_path = None;
                self.report(now_ns, &goal.goal_id, state, e.to_string(), None)
            }
        }
    }

    /// A status (only when the state changed) and maybe a path.
    fn report(
        &mut self,
        now_ns: u64,
        goal_id: &str,
        state: PlanState,
        message: String,
        path: Option<Path>,
    ) -> PlannerOutput {
        let changed = self.state != Some(state);
        self.state = Some(state);
        PlannerOutput {
            path,
            status: changed.then(|| self.status(now_ns, goal_id, state, message)),
        }
    }
}
