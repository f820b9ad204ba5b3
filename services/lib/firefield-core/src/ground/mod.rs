//! A ground that follows the floor, obstacles that can be seen gone, and a ceiling that hides
//! nothing (issue 16 item 3): [`GroundMode::Local`], beside the paper's [`GroundMode::Paper`].
//!
//! The paper's Algorithm 1 keeps one height per cell, the highest return, and one ground for
//! the whole map, the 20th percentile of those heights within 10 m of the robot. Under a
//! ceiling every cell's highest return is the ceiling, so the ground is the ceiling and the
//! walls vanish; an obstacle once seen is an obstacle for ever; a ramp or a step is judged
//! against the ground where the robot is. Local mode, as Nav2's obstacle layer and elevation
//! mapping do:
//!
//! - **Returns per cell** ([`Returns`]): up to [`RETURNS_PER_CELL`] distinct heights of the
//!   cell's returns, quantised to [`HEIGHT_QUANTUM_M`] (1 cm, saturating at ±327 m), ascending.
//!   When a cell has more distinct heights, the one between its lowest and its highest whose
//!   removal leaves the narrowest gap is dropped: the lowest and the highest are always kept,
//!   the others stay spread over the cell's extent (a wall from 0 to 2.6 m keeps heights about
//!   every 0.4 m or closer, so one lies between `h_robot_m` and `max_obstacle_height_m`), and
//!   every kept height is one that was seen. A cell's **floor** is its lowest return: the floor
//!   under a ceiling, not the ceiling.
//! - **Local ground** ([`LocalGround`]): the map is cut into square blocks of
//!   [`GROUND_BLOCK_M`] (in whole cells, at least one); the ground of every cell of a block is
//!   the 20th percentile (NumPy's linear method, as [`crate::field::percentile_linear`]) of the
//!   floors of the observed cells of the blocks whose centres lie within 10 m of the block's
//!   centre. Each block's floors are kept as runs of equal quantised heights, so the cost is
//!   O(cells) to gather the floors plus, per block, the neighbouring blocks' runs sorted: about
//!   80 blocks of a few runs each on a floor (a few thousand blocks on a 200 m map, far from the
//!   cells × window of a per-cell percentile).
//! - **Obstacles**: a cell is an obstacle when one of its returns lies more than `h_robot_m`
//!   and at most `max_obstacle_height_m` above its local ground. A ceiling, a hanging lamp or a
//!   tree's canopy above `max_obstacle_height_m` is not an obstacle.
//! - **Free-space clearing** ([`crate::field::HeightGrid::insert_scan_from`]): a beam from the
//!   sensor's origin to its return passes through the cells strictly between the origin's cell
//!   and the return's cell (the Bresenham line, [`crate::los::bresenham`], out to
//!   [`MAX_CLEAR_RANGE_M`] from the origin). Where its height over such a cell lies between
//!   [`CLEAR_ABOVE_FLOOR_M`] and `max_obstacle_height_m` above the cell's floor, the beam saw
//!   free space where an obstacle standing on that floor would have been: the cell keeps only its
//!   floor (its other returns are dropped), as Nav2's obstacle layer clears a whole column. A
//!   person who walked away, a door opened, a LiDAR outlier. A scan clears before it marks, so it
//!   never clears what it sees itself. Nor does it clear next to what it sees: a cell within one
//!   cell (8-connected) of a return of the scan standing [`CLEAR_ABOVE_FLOOR_M`] or more above
//!   its cell's floor keeps its returns. A wall fills its cells only in part, and the beams that
//!   graze it on their way to its far end pass through the free part of cells it stands in; they
//!   saw no free space where the wall is, and clearing them would open gaps that heat leaks
//!   through. Linear in each beam's cells.
//!
//! Clearing takes a whole column, so a beam passing under a table top clears it, as Nav2's
//! obstacle layer does; the table comes back with the next scan that hits it.
//!
//! Known limits: on a slope the 20th percentile of a 10 m disc lies about 5 m downhill, so a
//! slope steeper than about `h_robot_m / 5 m` (0.1 for a 0.5 m robot) marks its uphill cells;
//! a cell seen only from above keeps its lowest return as its floor (a table top seen from
//! above is its own floor until the floor under it is seen).

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::field::{FieldError, HeightGrid};
use crate::los;

/// The services' and `--ground local`'s default: returns higher above the local ground are not
/// obstacles, m.
pub const DEFAULT_MAX_OBSTACLE_HEIGHT_M: f64 = 2.0;
/// Side of the blocks that share one local ground, m (rounded to whole cells, at least one).
pub const GROUND_BLOCK_M: f64 = 2.0;
/// The most distinct heights kept per cell.
pub const RETURNS_PER_CELL: usize = 8;
/// Heights are kept in steps of this, m.
pub const HEIGHT_QUANTUM_M: f64 = 0.01;
/// A beam lower than this above a cell's floor (a floor return's own beam) clears nothing, m.
pub const CLEAR_ABOVE_FLOOR_M: f64 = 0.05;
/// Beams clear cells out to this distance from the sensor, m (the work per beam is bounded).
pub const MAX_CLEAR_RANGE_M: f64 = 30.0;

/// An empty slot of a cell's returns.
const EMPTY: i16 = i16::MIN;

/// One cell's returns: quantised heights ascending, then [`EMPTY`].
pub(crate) type Slot = [i16; RETURNS_PER_CELL];

/// How the ground and the obstacles are found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "mode")]
pub enum GroundMode {
    /// The paper's Algorithm 1: each cell's highest return against one ground around the robot.
    #[default]
    Paper,
    /// Each cell's returns against the ground of its own block; returns higher than
    /// `max_obstacle_height_m` above that ground are not obstacles (the module's description).
    Local { max_obstacle_height_m: f64 },
}

impl GroundMode {
    /// [`GroundMode::Local`], its height finite and above zero.
    pub fn local(max_obstacle_height_m: f64) -> Result<Self, FieldError> {
        check_max_obstacle_height(max_obstacle_height_m)?;
        Ok(Self::Local {
            max_obstacle_height_m,
        })
    }

    /// Checks the parameters of the mode (a deserialised one too).
    pub(crate) fn validated(self) -> Result<Self, FieldError> {
        match self {
            Self::Paper => Ok(self),
            Self::Local {
                max_obstacle_height_m,
            } => Self::local(max_obstacle_height_m),
        }
    }

    /// The height above which returns are not obstacles, in local mode.
    #[must_use]
    pub fn max_obstacle_height_m(self) -> Option<f64> {
        match self {
            Self::Paper => None,
            Self::Local {
                max_obstacle_height_m,
            } => Some(max_obstacle_height_m),
        }
    }

    /// `"paper"` or `"local"`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Local { .. } => "local",
        }
    }
}

fn check_max_obstacle_height(value: f64) -> Result<(), FieldError> {
    let name = "max_obstacle_height_m";
    if !value.is_finite() {
        return Err(FieldError::NotFinite { name, value });
    }
    if value <= 0.0 {
        return Err(FieldError::NotPositive { name, value });
    }
    Ok(())
}

/// A height in quanta of [`HEIGHT_QUANTUM_M`], saturating (never [`EMPTY`]).
fn quantise(z_m: f64) -> i16 {
    (z_m / HEIGHT_QUANTUM_M).round().clamp(-32767.0, 32767.0) as i16
}

/// The height of a quantised value, m.
#[must_use]
fn height_of(q: i16) -> f64 {
    f64::from(q) / 100.0
}

mod clearing;
mod local;
mod returns;
#[cfg(test)]
mod tests;

pub(crate) use clearing::clear_beams;
pub use local::LocalGround;
pub use returns::Returns;
#[allow(clippy::wildcard_imports)]
use returns::*;

/// Whether a cell's returns make it an obstacle over `ground_m`.
fn is_obstacle_slot(
    slot: &[i16; RETURNS_PER_CELL],
    ground_m: f64,
    h_robot_m: f64,
    max_obstacle_height_m: f64,
) -> bool {
    values(slot).iter().any(|&q| {
        let above = height_of(q) - ground_m;
        above > h_robot_m && above <= max_obstacle_height_m
    })
}

/// Whether cell `index` of `heights` is an obstacle in local mode.
pub(crate) fn is_obstacle(
    heights: &HeightGrid,
    ground: &LocalGround,
    index: usize,
    h_robot_m: f64,
    max_obstacle_height_m: f64,
) -> bool {
    let Some(g) = ground.of_cell(heights.spec().width(), index) else {
        return false;
    };
    let slot = match heights.returns() {
        Some(r) => r.slot(index).copied(),
        None => heights.heights_m().get(index).map(|&h| single(h)),
    };
    slot.is_some_and(|slot| is_obstacle_slot(&slot, g, h_robot_m, max_obstacle_height_m))
}

/// The obstacles of local mode into `obstacle` (its allocation reused), rows in parallel on
/// large grids.
pub(crate) fn obstacles_into(
    heights: &HeightGrid,
    ground: &LocalGround,
    h_robot_m: f64,
    max_obstacle_height_m: f64,
    obstacle: &mut Vec<bool>,
) {
    let spec = heights.spec();
    let w = spec.width().max(1);
    obstacle.clear();
    obstacle.resize(spec.len(), false);
    let row_pass = |(row, out): (usize, &mut [bool])| {
        for (col, o) in out.iter_mut().enumerate() {
            *o = is_obstacle(
                heights,
                ground,
                row * w + col,
                h_robot_m,
                max_obstacle_height_m,
            );
        }
    };
    if spec.len() >= los::PARALLEL_MIN_CELLS {
        obstacle.par_chunks_mut(w).enumerate().for_each(row_pass);
    } else {
        obstacle.chunks_mut(w).enumerate().for_each(row_pass);
    }
}
