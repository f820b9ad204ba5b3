//! The fire-aware occupancy grid of docs/method.md (the paper's Algorithm 1): height grid,
//! local ground, obstacles, line of sight, heat-flux field, blended occupancy, and the robot
//! footprint's obstacle inflation (docs/method.md, "The robot's body").

use nalgebra::Point2;

use crate::body;
use crate::fire::Fire;
use crate::grid::{Cell, GridError, GridSpec};
use crate::ground::{self, GroundMode, LocalGround};

mod bucketed;
mod flux;
mod heights;
mod inflate;
mod params;
#[cfg(test)]
mod tests;

pub use bucketed::InsertWorkspace;
pub use flux::*;
pub use heights::*;
pub use inflate::*;
pub use params::*;

/// Radius around the robot whose observed cells define the local ground, m.
pub const GROUND_RADIUS_M: f64 = 10.0;
/// Percentile of the local cell heights taken as the ground.
pub const GROUND_PERCENTILE: f64 = 20.0;

/// Why a field could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FieldError {
    #[error(transparent)]
    Grid(#[from] GridError),
    #[error("{name} must be finite, got {value}")]
    NotFinite { name: &'static str, value: f64 },
    #[error("{name} must not be negative, got {value}")]
    Negative { name: &'static str, value: f64 },
    #[error("{name} must be above zero, got {value}")]
    NotPositive { name: &'static str, value: f64 },
}

/// What a repeated full update ([`Field::compute_into`]) keeps between updates besides the
/// field itself: each fire's visibility mask.
#[derive(Debug, Clone, Default)]
pub struct FieldWorkspace {
    masks: Vec<Option<Vec<bool>>>,
}

/// Everything Algorithm 1 produces, for one set of inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    pub spec: GridSpec,
    pub params: FieldParams,
    /// Local ground height, `None` when nothing was observed within 10 m of the robot.
    pub ground_m: Option<f64>,
    /// Geometric obstacles (not inflated): these block radiation.
    pub obstacle: Vec<bool>,
    /// Obstacles inflated by the robot radius: these block the robot.
    pub inflated: Vec<bool>,
    pub heat_flux_w_m2: Vec<f32>,
    pub inside_fire: Vec<bool>,
    /// Thermally lethal cells: inside a fire, or a heat term of 1 ([`body`]).
    pub heat_lethal: Vec<bool>,
    /// The thermally lethal cells inflated by the robot radius: lethal to the robot's body.
    pub heat_inflated: Vec<bool>,
    pub occupancy: Vec<f32>,
    pub fires: Vec<Fire>,
}

impl Field {
    /// Runs Algorithm 1 on a height grid: ground around the robot, obstacles, inflation, heat
    /// flux of every fire with line of sight, blend.
    #[must_use]
    pub fn compute(
        heights: &HeightGrid,
        robot_xy_m: Point2<f64>,
        fires: &[Fire],
        params: FieldParams,
        mode: LineOfSight,
    ) -> Self {
        let mut field = Self::empty(*heights.spec(), params, fires);
        field.compute_into(
            &mut FieldWorkspace::default(),
            heights,
            robot_xy_m,
            fires,
            params,
            mode,
        );
        field
    }

    /// A field of nothing yet (no cells), to be computed into.
    pub(crate) fn empty(spec: GridSpec, params: FieldParams, fires: &[Fire]) -> Self {
        Self {
            spec,
            params,
            ground_m: None,
            obstacle: Vec::new(),
            inflated: Vec::new(),
            heat_flux_w_m2: Vec::new(),
            inside_fire: Vec::new(),
            heat_lethal: Vec::new(),
            heat_inflated: Vec::new(),
            occupancy: Vec::new(),
            fires: fires.to_vec(),
        }
    }

    /// [`Self::compute`] into `self`, reusing its buffers and `workspace`'s (the update a
    /// service repeats: no fresh pages for its outputs). The result is `compute`'s, bit for
    /// bit, whatever `self` held before (another grid, other parameters, other fires).
    pub fn compute_into(
        &mut self,
        workspace: &mut FieldWorkspace,
        heights: &HeightGrid,
        robot_xy_m: Point2<f64>,
        fires: &[Fire],
        params: FieldParams,
        mode: LineOfSight,
    ) {
        self.spec = *heights.spec();
        self.params = params;
        self.fires.clear();
        self.fires.extend_from_slice(fires);
        self.geometry_into(heights, robot_xy_m);
        if mode == LineOfSight::Bresenham {
            let (flux, inside) = heat_flux(&self.spec, &self.obstacle, fires, mode);
            self.occupancy =
                blend_occupancy(&self.inflated, &flux, &inside, params.q_danger_w_m2());
            self.heat_flux_w_m2 = flux;
            self.inside_fire = inside;
            self.inflate_heat();
        } else {
            visibility_masks_into(
                &self.spec,
                &self.obstacle,
                fires,
                mode,
                &mut workspace.masks,
            );
            let masks: Vec<Option<&[bool]>> =
                workspace.masks.iter().map(|m| m.as_deref()).collect();
            flux_and_occupancy_into(self, &masks);
        }
    }

    /// The thermally lethal cells and their inflation by the robot radius, folded into the
    /// occupancy ([`body`]).
    pub(crate) fn inflate_heat(&mut self) {
        body::inflate_heat_into(
            &self.spec,
            &self.heat_flux_w_m2,
            &self.inside_fire,
            self.params.q_danger_w_m2(),
            self.params.robot_radius_m(),
            (&mut self.heat_lethal, &mut self.heat_inflated),
            &mut self.occupancy,
        );
    }

    /// The local ground, the obstacles and their inflation of `heights` into `self` (for its
    /// spec and parameters), buffers reused.
    pub(crate) fn geometry_into(&mut self, heights: &HeightGrid, robot_xy_m: Point2<f64>) {
        self.geometry_with_into(heights, robot_xy_m, None);
    }

    /// [`Self::geometry_into`] with the local ground already computed (`local`; in local mode,
    /// computed here when `None`; ignored in the paper's).
    pub(crate) fn geometry_with_into(
        &mut self,
        heights: &HeightGrid,
        robot_xy_m: Point2<f64>,
        local: Option<&LocalGround>,
    ) {
        let computed;
        let local = match (self.params.ground_mode(), local) {
            (GroundMode::Local { .. }, None) => {
                computed = LocalGround::compute(heights, self.params.ground_step_m());
                Some(&computed)
            }
            (_, local) => local,
        };
        if let (
            GroundMode::Local {
                max_obstacle_height_m,
            },
            Some(local),
        ) = (self.params.ground_mode(), local)
        {
            self.ground_m = local.at(&self.spec, robot_xy_m);
            ground::obstacles_into(
                heights,
                local,
                self.params.h_robot_m(),
                max_obstacle_height_m,
                &mut self.obstacle,
            );
        } else {
            self.ground_m = self.params.local_ground_m(heights, robot_xy_m);
            heights.obstacles_into(self.ground_m, self.params.h_robot_m(), &mut self.obstacle);
        }
        inflate_into(
            &self.spec,
            &self.obstacle,
            self.params.robot_radius_m(),
            &mut self.inflated,
        );
    }

    /// Number of geometric obstacle cells.
    #[must_use]
    pub fn n_obstacle_cells(&self) -> usize {
        self.obstacle.iter().filter(|&&o| o).count()
    }

    /// Number of lethal cells (occupancy 1).
    #[must_use]
    pub fn n_lethal_cells(&self) -> usize {
        self.occupancy.iter().filter(|&&o| o >= 1.0).count()
    }

    /// Heat flux at a cell.
    #[must_use]
    pub fn heat_flux_at(&self, cell: Cell) -> f32 {
        self.heat_flux_w_m2[self.spec.index(cell)]
    }
}
