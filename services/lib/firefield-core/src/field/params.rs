//! [`FieldParams`]: the field's parameters, validated on construction.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use super::{FieldError, HeightGrid};
use crate::fire::Caution;
use crate::ground::{self, GroundMode, LocalGround};

/// The parameters of the field, validated on construction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FieldParams {
    caution: Caution,
    h_robot_m: f64,
    robot_radius_m: f64,
    /// The local ground rounded to a multiple of this, m (0: the exact percentile, the paper's).
    #[serde(default)]
    ground_step_m: f64,
    /// How the ground and the obstacles are found ([`ground`]); the paper's when absent.
    #[serde(default)]
    ground: GroundMode,
}

impl FieldParams {
    /// `h_robot_m`: anything taller above the local ground is an obstacle; `robot_radius_m`:
    /// obstacles are inflated by it (0 reproduces the paper).
    pub fn new(caution: Caution, h_robot_m: f64, robot_radius_m: f64) -> Result<Self, FieldError> {
        for (name, value) in [("h_robot_m", h_robot_m), ("robot_radius_m", robot_radius_m)] {
            if !value.is_finite() {
                return Err(FieldError::NotFinite { name, value });
            }
            if value < 0.0 {
                return Err(FieldError::Negative { name, value });
            }
        }
        Ok(Self {
            caution,
            h_robot_m,
            robot_radius_m,
            ground_step_m: 0.0,
            ground: GroundMode::Paper,
        })
    }

    /// The same parameters with another ground mode (validated: a local mode's height finite
    /// and above zero). [`GroundMode::Paper`] is the paper's Algorithm 1; the services use
    /// `GroundMode::local(ground::DEFAULT_MAX_OBSTACLE_HEIGHT_M)`.
    pub fn with_ground(self, ground: GroundMode) -> Result<Self, FieldError> {
        Ok(Self {
            ground: ground.validated()?,
            ..self
        })
    }

    /// The same parameters in local ground mode with the default obstacle height
    /// ([`ground::DEFAULT_MAX_OBSTACLE_HEIGHT_M`]): what the services use.
    #[must_use]
    pub fn with_local_ground(self) -> Self {
        Self {
            ground: GroundMode::Local {
                max_obstacle_height_m: ground::DEFAULT_MAX_OBSTACLE_HEIGHT_M,
            },
            ..self
        }
    }

    #[must_use]
    pub fn ground_mode(&self) -> GroundMode {
        self.ground
    }

    /// The same parameters with the local ground rounded to the nearest multiple of
    /// `ground_step_m` (0: the exact percentile). A service on a real floor sees its 20th
    /// percentile move by micrometres with nearly every LiDAR scan, and any change of the ground
    /// recomputes the whole map; a step of a centimetre, below a LiDAR's noise, changes it only
    /// when the floor really does.
    pub fn with_ground_step_m(self, ground_step_m: f64) -> Result<Self, FieldError> {
        let name = "ground_step_m";
        if !ground_step_m.is_finite() {
            return Err(FieldError::NotFinite {
                name,
                value: ground_step_m,
            });
        }
        if ground_step_m < 0.0 {
            return Err(FieldError::Negative {
                name,
                value: ground_step_m,
            });
        }
        Ok(Self {
            ground_step_m,
            ..self
        })
    }

    #[must_use]
    pub fn ground_step_m(&self) -> f64 {
        self.ground_step_m
    }

    /// The local ground of `heights` around the robot ([`HeightGrid::local_ground_m`]), rounded
    /// to the ground step.
    /// In local mode, the ground of the robot's block ([`LocalGround::at`]), computed afresh.
    #[must_use]
    pub fn local_ground_m(&self, heights: &HeightGrid, robot_xy_m: Point2<f64>) -> Option<f64> {
        if let GroundMode::Local { .. } = self.ground {
            return LocalGround::compute(heights, self.ground_step_m)
                .at(heights.spec(), robot_xy_m);
        }
        let ground = heights.local_ground_m(robot_xy_m.x, robot_xy_m.y)?;
        let step = self.ground_step_m;
        Some(if step > 0.0 {
            (ground / step).round() * step
        } else {
            ground
        })
    }

    #[must_use]
    pub fn caution(&self) -> Caution {
        self.caution
    }

    #[must_use]
    pub fn h_robot_m(&self) -> f64 {
        self.h_robot_m
    }

    #[must_use]
    pub fn robot_radius_m(&self) -> f64 {
        self.robot_radius_m
    }

    #[must_use]
    pub fn q_danger_w_m2(&self) -> f64 {
        self.caution.q_danger_w_m2()
    }
}

impl Default for FieldParams {
    /// Caution 1, a 0.5 m robot height, no inflation.
    fn default() -> Self {
        Self {
            caution: Caution::default(),
            h_robot_m: 0.5,
            robot_radius_m: 0.0,
            ground_step_m: 0.0,
            ground: GroundMode::Paper,
        }
    }
}
