//! Planning messages: goal, path, status, stop.

use std::fmt;

use serde::{Deserialize, Serialize};

use super::impl_stamped;
use crate::ProtoError;
use crate::lenient;
use crate::validate::{self, Limits, Validate, finite, items, non_negative};

/// `plan/goal`: where an operator sends the robot, map frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    /// See [`super::Header::stamp_ns`].
    pub stamp_ns: u64,
    /// See [`super::Header::frame_id`] (`map`).
    pub frame_id: String,
    /// See [`super::Header::robot_id`].
    pub robot_id: String,
    /// Operator-chosen id, echoed by [`Path`] and [`Status`] (non-empty, ≤ 128 characters).
    pub goal_id: String,
    /// Goal x, metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub x_m: f64,
    /// Goal y, metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub y_m: f64,
}

impl Validate for Goal {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        validate::header(&self.frame_id, &self.robot_id, limits)?;
        validate::non_empty_id("goal_id", &self.goal_id, limits)?;
        finite("x_m", self.x_m)?;
        finite("y_m", self.y_m)
    }
}

/// `plan/path`: the planned path to a goal and its exposure report, map frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Path {
    /// See [`super::Header::stamp_ns`].
    pub stamp_ns: u64,
    /// See [`super::Header::frame_id`] (`map`).
    pub frame_id: String,
    /// See [`super::Header::robot_id`].
    pub robot_id: String,
    /// The goal this path leads to.
    pub goal_id: String,
    /// Waypoints `[x_m, y_m]`, start first.
    #[serde(deserialize_with = "lenient::vec_of_arrays")]
    pub poses: Vec<[f64; 2]>,
    /// Path length, metres.
    #[serde(deserialize_with = "lenient::f64")]
    pub length_m: f64,
    /// A* cost (metres weighted by `C = 1 + β·O`).
    #[serde(deserialize_with = "lenient::f64")]
    pub cost: f64,
    /// Peak heat flux along the path, W/m².
    #[serde(deserialize_with = "lenient::f64")]
    pub max_heat_flux_w_m2: f64,
    /// Heat dose `∫ q dt` at the nominal speed, J/m².
    #[serde(deserialize_with = "lenient::f64")]
    pub heat_dose_j_m2: f64,
}

impl Validate for Path {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        validate::header(&self.frame_id, &self.robot_id, limits)?;
        validate::non_empty_id("goal_id", &self.goal_id, limits)?;
        items("poses", self.poses.len(), limits)?;
        for (i, pose) in self.poses.iter().enumerate() {
            validate::finite_all(&format!("poses[{i}]"), pose)?;
        }
        non_negative("length_m", self.length_m)?;
        non_negative("cost", self.cost)?;
        non_negative("max_heat_flux_w_m2", self.max_heat_flux_w_m2)?;
        non_negative("heat_dose_j_m2", self.heat_dose_j_m2)
    }
}

/// State of the planner for the current goal (wire names in snake_case).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanState {
    /// `"planning"`: computing a path.
    Planning,
    /// `"following"`: a path is published and the robot follows it.
    Following,
    /// `"reached"`: the robot is at the goal.
    Reached,
    /// `"no_path"`: no passable path exists.
    NoPath,
    /// `"goal_in_hazard"`: the goal cell is lethal.
    GoalInHazard,
    /// `"start_in_hazard"`: the robot stands in a hazard; the path is the cheapest way out.
    StartInHazard,
    /// `"cancelled"`: the goal was replaced or withdrawn.
    Cancelled,
    /// `"stopped"`: an operator stop command was received.
    Stopped,
    /// `"link_lost"`: the planner lost its inputs (pose or grid) for too long.
    LinkLost,
}

impl PlanState {
    /// Every state.
    pub const ALL: [Self; 9] = [
        Self::Planning,
        Self::Following,
        Self::Reached,
        Self::NoPath,
        Self::GoalInHazard,
        Self::StartInHazard,
        Self::Cancelled,
        Self::Stopped,
        Self::LinkLost,
    ];

    /// The wire name.
    #[must_use]
    pub const fn as_str(self) -> &'static str {
        match self {
            Self::Planning => "planning",
            Self::Following => "following",
            Self::Reached => "reached",
            Self::NoPath => "no_path",
            Self::GoalInHazard => "goal_in_hazard",
            Self::StartInHazard => "start_in_hazard",
            Self::Cancelled => "cancelled",
            Self::Stopped => "stopped",
            Self::LinkLost => "link_lost",
        }
    }
}

impl fmt::Display for PlanState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// `plan/status`: what the planner is doing, for operators.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Status {
    /// See [`super::Header::stamp_ns`].
    pub stamp_ns: u64,
    /// See [`super::Header::frame_id`].
    pub frame_id: String,
    /// See [`super::Header::robot_id`].
    pub robot_id: String,
    /// The goal concerned (empty when there is none, e.g. stopped while idle).
    pub goal_id: String,
    /// Planner state.
    pub state: PlanState,
    /// Human-readable detail (≤ 4096 characters).
    pub message: String,
}

impl Validate for Status {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        validate::header(&self.frame_id, &self.robot_id, limits)?;
        validate::id("goal_id", &self.goal_id, limits)?;
        validate::text("message", &self.message, limits)
    }
}

/// `plan/stop`: an operator stops the robot or withdraws a goal.
///
/// With an empty `goal_id` it is a stop: the planner drops whatever goal it has and reports
/// `stopped`, and the robot holds until a new goal. With a `goal_id` it cancels that goal
/// only: the planner reports `cancelled` if it is the current goal and ignores it otherwise
/// (a cancel that crossed a newer goal must not stop the newer one).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stop {
    /// See [`super::Header::stamp_ns`].
    pub stamp_ns: u64,
    /// See [`super::Header::frame_id`].
    pub frame_id: String,
    /// See [`super::Header::robot_id`].
    pub robot_id: String,
    /// Why (free text, ≤ 4096 characters, may be empty).
    pub reason: String,
    /// The goal to cancel; empty (or absent on the wire) for a stop.
    #[serde(default)]
    pub goal_id: String,
}

impl Stop {
    /// Whether this is a stop (no goal named) rather than the cancel of one goal.
    #[must_use]
    pub fn is_stop(&self) -> bool {
        self.goal_id.is_empty()
    }
}

impl Validate for Stop {
    fn validate_with(&self, limits: &Limits) -> Result<(), ProtoError> {
        validate::header(&self.frame_id, &self.robot_id, limits)?;
        validate::text("reason", &self.reason, limits)?;
        validate::id("goal_id", &self.goal_id, limits)
    }
}

impl_stamped!(Goal, Path, Status, Stop);
