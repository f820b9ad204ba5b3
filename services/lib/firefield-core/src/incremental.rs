//! The field of [`Field::compute`] kept up to date as inputs change, doing the work that the
//! change calls for instead of the whole map's (issue 6, "field, incremental").
//!
//! What each update costs, honestly:
//! - [`IncrementalField::insert_scan`]: the scan's points, plus the local ground (the cells
//!   within 10 m of the robot). If the ground moved, every obstacle may change: a full update.
//!   Otherwise only cells whose obstacle flag flipped matter: their rows' and columns' runs,
//!   the robot-radius disk around them (inflation), and per fire the shadow cone they cast
//!   (out to the map's edge; nearly everything for a change next to a fire). No flip: nothing.
//! - [`IncrementalField::set_robot`]: the local ground; a full update only if it moved.
//! - [`IncrementalField::set_fires`] (one fire added, moved or removed): that fire's
//!   visibility sweep, then one pass of flux and blend over the map (the flux of every fire is
//!   summed per cell in f64 in fire order, as `Field::compute` does; keeping every fire's
//!   contribution per cell to avoid it would cost 8 bytes per cell per fire). No obstacle,
//!   ground, inflation or other fire's visibility work.
//!
//! In [`GroundMode::Local`] (the services' mode), the obstacle flag of a cell depends on its
//! own returns and its block's ground ([`crate::ground`]). A scan (with free-space clearing,
//! [`IncrementalField::insert_scan_from`]) computes again the floors of the blocks its changed
//! cells lie in and the ground of the blocks within reach of those ([`LocalGround::update`]);
//! if any block's ground moved, a full update; otherwise only the cells whose returns changed
//! can flip, and the window path above follows. Moving the robot only moves the ground reported for it.
//!
//! The result equals [`Field::compute`] on the same inputs, cell for cell and bit for bit
//! (tested on random scans, robot moves and fire moves).

use nalgebra::{Point2, Point3};

use crate::body;
use crate::field::{
    Field, FieldParams, HeightGrid, InsertStats, LineOfSight, flux_and_occupancy_into,
    visibility_masks_into,
};
use crate::fire::{Fire, FluxKernel};
use crate::footprint;
use crate::grid::GridSpec;
use crate::ground::{self, GroundMode, LocalGround};
use crate::los::Occluders;

/// What an update recomputed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldUpdate {
    /// Nothing the field depends on changed.
    Unchanged,
    /// The local ground moved (or the fires changed wholesale): everything was recomputed.
    Full,
    /// Obstacle cells flipped: `cells` cells were evaluated again (flux and occupancy).
    Window { flipped: usize, cells: usize },
    /// The fires changed: their flux and the occupancy were evaluated again over the map, the
    /// visibility of `swept` fires swept again.
    Fires { swept: usize },
}

/// The cells whose heat flux or occupancy an update may have changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Changed {
    /// None.
    Nothing,
    /// Only cells of this window.
    Window(CellWindow),
    /// Any cell.
    Everything,
}

/// A window of cells: rows `row_start..row_end`, columns `col_start..col_end` (never empty).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellWindow {
    pub row_start: usize,
    pub row_end: usize,
    pub col_start: usize,
    pub col_end: usize,
}

impl Changed {
    /// This and the cell `(row, col)`.
    #[must_use]
    pub fn with_cell(self, (row, col): (usize, usize)) -> Self {
        let cell = CellWindow {
            row_start: row,
            row_end: row + 1,
            col_start: col,
            col_end: col + 1,
        };
        match self {
            Self::Nothing => Self::Window(cell),
            Self::Window(w) => Self::Window(CellWindow {
                row_start: w.row_start.min(row),
                row_end: w.row_end.max(row + 1),
                col_start: w.col_start.min(col),
                col_end: w.col_end.max(col + 1),
            }),
            Self::Everything => Self::Everything,
        }
    }
}

/// A [`Field`] and what it was computed from, updated incrementally.
#[derive(Debug, Clone)]
pub struct IncrementalField {
    heights: HeightGrid,
    robot_xy_m: Point2<f64>,
    mode: LineOfSight,
    field: Field,
    /// The runs of `field.obstacle` (none without line of sight).
    occluders: Option<Occluders>,
    /// Per fire, its visibility (`None` without line of sight).
    visible: Vec<Option<Vec<bool>>>,
    /// The cells whose flux or occupancy may have changed since [`Self::take_changed`].
    changed: Changed,
    /// In local ground mode, the ground of every block the field was computed with.
    local: Option<LocalGround>,
}

impl IncrementalField {
    /// The field of these inputs, computed in full. `Bresenham` and `Linear` decide line of
    /// sight alike; both are kept up to date with the linear sweep. In local ground mode the
    /// heights start keeping returns if they did not ([`HeightGrid::keep_returns`]).
    #[must_use]
    pub fn new(
        mut heights: HeightGrid,
        robot_xy_m: Point2<f64>,
        fires: &[Fire],
        params: FieldParams,
        mode: LineOfSight,
    ) -> Self {
        if params.ground_mode() != GroundMode::Paper {
            heights.keep_returns();
        }
        let empty = Field::empty(*heights.spec(), params, fires);
        let mut state = Self {
            heights,
            robot_xy_m,
            mode,
            field: empty,
            occluders: None,
            visible: Vec::new(),
            changed: Changed::Everything,
            local: None,
        };
        state.recompute();
        state
    }

    /// The cells whose heat flux or occupancy may have changed since the last call (since
    /// [`Self::new`] for the first: all of them); a superset of the changed cells, never a
    /// cell fewer. What a consumer that keeps its own copy of the grids needs to look at.
    pub fn take_changed(&mut self) -> Changed {
        std::mem::replace(&mut self.changed, Changed::Nothing)
    }

    /// The current field.
    #[must_use]
    pub fn field(&self) -> &Field {
        &self.field
    }

    /// The height grid the field is computed from.
    #[must_use]
    pub fn heights(&self) -> &HeightGrid {
        &self.heights
    }

    /// Everything again, from the heights, the robot and the fires, into the buffers of the
    /// last update (a full update that repeats faults in no fresh pages).
    fn recompute(&mut self) {
        self.local = (self.field.params.ground_mode() != GroundMode::Paper)
            .then(|| LocalGround::compute(&self.heights, self.field.params.ground_step_m()));
        self.recompute_with_local();
    }

    /// [`Self::recompute`] with `self.local` already up to date.
    fn recompute_with_local(&mut self) {
        self.field
            .geometry_with_into(&self.heights, self.robot_xy_m, self.local.as_ref());
        self.occluders = visibility_masks_into(
            &self.field.spec,
            &self.field.obstacle,
            &self.field.fires,
            self.mode,
            &mut self.visible,
        );
        self.reflux();
    }

    /// New parameters: everything again, on the same heights, robot and fires (buffers
    /// reused). Unchanged parameters change nothing. The one call that switches a field to
    /// local ground mode (`params.with_local_ground()`): the heights start keeping returns,
    /// one per observed cell at its maximum height, and the scans that follow add theirs.
    pub fn set_params(&mut self, params: FieldParams) -> FieldUpdate {
        if params == self.field.params {
            return FieldUpdate::Unchanged;
        }
        if params.ground_mode() != GroundMode::Paper {
            self.heights.keep_returns();
        }
        self.field.params = params;
        self.recompute();
        FieldUpdate::Full
    }

    /// Flux, inside and occupancy over the whole map from the current masks.
    fn reflux(&mut self) {
        let masks: Vec<Option<&[bool]>> = self.visible.iter().map(|m| m.as_deref()).collect();
        flux_and_occupancy_into(&mut self.field, &masks);
        self.changed = Changed::Everything;
    }

    /// Moves the robot: only the local ground depends on it (in local ground mode, only the
    /// ground reported for it: no obstacle does).
    pub fn set_robot(&mut self, robot_xy_m: Point2<f64>) -> FieldUpdate {
        self.robot_xy_m = robot_xy_m;
        if let Some(local) = &self.local {
            self.field.ground_m = local.at(&self.field.spec, robot_xy_m);
            return FieldUpdate::Unchanged;
        }
        let ground_m = self.field.params.local_ground_m(&self.heights, robot_xy_m);
        if ground_m == self.field.ground_m {
            FieldUpdate::Unchanged
        } else {
            self.recompute();
            FieldUpdate::Full
        }
    }

    /// Adds a LiDAR scan (map frame) to the heights and updates the field (no free-space
    /// clearing: the sensor's origin is not known; see [`Self::insert_scan_from`]).
    pub fn insert_scan<'a>(
        &mut self,
        points: impl IntoIterator<Item = &'a Point3<f64>>,
    ) -> (InsertStats, FieldUpdate) {
        let (stats, changed) = self.heights.insert_changed(points);
        (stats, self.update_cells(changed))
    }

    /// Adds a LiDAR scan (map frame) taken from a sensor at `origin` (map frame): free-space
    /// clearing along its beams, then its returns ([`HeightGrid::insert_scan_from`], clearing
    /// up to the local mode's obstacle height, or the default one in the paper's mode, where
    /// only the kept returns are cleared and the field does not change for it).
    pub fn insert_scan_from<'a>(
        &mut self,
        origin: Point3<f64>,
        points: impl IntoIterator<Item = &'a Point3<f64>> + Clone,
    ) -> (InsertStats, FieldUpdate) {
        let max_obstacle_height_m = self
            .field
            .params
            .ground_mode()
            .max_obstacle_height_m()
            .unwrap_or(ground::DEFAULT_MAX_OBSTACLE_HEIGHT_M);
        let (stats, changed) = self
            .heights
            .insert_scan_from(origin, points, max_obstacle_height_m);
        (stats, self.update_cells(changed))
    }

    /// The field again after the heights or returns of the `changed` cells changed.
    fn update_cells(&mut self, changed: Vec<usize>) -> FieldUpdate {
        if changed.is_empty() {
            return FieldUpdate::Unchanged;
        }
        if let GroundMode::Local {
            max_obstacle_height_m,
        } = self.field.params.ground_mode()
        {
            // The blocks the changed cells' floors can move, not the whole map.
            let step = self.field.params.ground_step_m();
            let moved = if let Some(local) = self.local.as_mut() {
                local.update(&self.heights, &changed)
            } else {
                self.local = Some(LocalGround::compute(&self.heights, step));
                true
            };
            if moved {
                self.recompute_with_local();
                return FieldUpdate::Full;
            }
            let Some(local) = self.local.as_ref() else {
                return FieldUpdate::Unchanged;
            };
            // The same grounds: a cell's flag changes only if its returns did.
            let h_robot_m = self.field.params.h_robot_m();
            let flipped: Vec<usize> = changed
                .into_iter()
                .filter(|&i| {
                    let now = ground::is_obstacle(
                        &self.heights,
                        local,
                        i,
                        h_robot_m,
                        max_obstacle_height_m,
                    );
                    self.field.obstacle.get(i).is_some_and(|&was| was != now)
                })
                .collect();
            return self.flip(&flipped);
        }
        let raised = changed;
        let ground_m = self
            .field
            .params
            .local_ground_m(&self.heights, self.robot_xy_m);
        if ground_m != self.field.ground_m {
            self.recompute();
            return FieldUpdate::Full;
        }
        // The same ground: a cell's flag changes only if its height did.
        let h_robot_m = self.field.params.h_robot_m();
        let heights = self.heights.heights_m();
        let flipped: Vec<usize> = raised
            .into_iter()
            .filter(|&i| {
                let now = ground_m.is_some_and(|g| {
                    heights
                        .get(i)
                        .is_some_and(|&h| f64::from(h) - g > h_robot_m)
                });
                self.field.obstacle.get(i).is_some_and(|&was| was != now)
            })
            .collect();
        self.flip(&flipped)
    }

    /// Flips the obstacle flag of the `flipped` cells and updates inflation, visibility, flux
    /// and occupancy around them.
    fn flip(&mut self, flipped: &[usize]) -> FieldUpdate {
        if flipped.is_empty() {
            return FieldUpdate::Unchanged;
        }
        let spec = self.field.spec;
        // The fires whose own footprint held an obstacle before the change.
        let owned_before: Vec<bool> = self
            .field
            .fires
            .iter()
            .map(|fire| {
                !footprint::own_obstacle_cells(&spec, &self.field.obstacle, fire).is_empty()
            })
            .collect();
        for &i in flipped {
            if let Some(o) = self.field.obstacle.get_mut(i) {
                *o = !*o;
            }
        }
        let mut dirty = self.reinflate(flipped);
        // The flipped cells themselves, whatever their inflation did: a consumer of the obstacle
        // grid looks at the changed window too.
        dirty.extend_from_slice(flipped);
        if let Some(occluders) = self.occluders.as_mut() {
            occluders.update(&self.field.obstacle, flipped);
        }
        if let Some(occluders) = &self.occluders {
            let fires = self.field.fires.iter().zip(&owned_before);
            for ((fire, &owned), mask) in fires.zip(self.visible.iter_mut()) {
                let Some(mask) = mask.as_mut() else {
                    continue;
                };
                let obstacle = &self.field.obstacle;
                if !owned && footprint::own_obstacle_cells(&spec, obstacle, fire).is_empty() {
                    // No flipped cell is in the footprint: the fire sees the obstacles as they
                    // are, and only the flipped cells' shadow cones change.
                    dirty.extend(occluders.update_visibility(fire.xy_m(), mask, flipped));
                } else {
                    // A burning object's cells: its sweep again, on its own obstacles.
                    let before = mask.clone();
                    footprint::visibility_into(&spec, obstacle, occluders, fire, mask);
                    let changed = before.iter().zip(mask.iter()).map(|(a, b)| a != b);
                    dirty.extend(changed.enumerate().filter_map(|(i, c)| c.then_some(i)));
                }
            }
        }
        dirty.sort_unstable();
        dirty.dedup();
        self.reevaluate(&dirty);
        FieldUpdate::Window {
            flipped: flipped.len(),
            cells: dirty.len(),
        }
    }

    /// Inflation again around the `flipped` obstacle cells; returns the cells it changed.
    fn reinflate(&mut self, flipped: &[usize]) -> Vec<usize> {
        let spec = self.field.spec;
        let offsets = body::disk_offsets(&spec, self.field.params.robot_radius_m());
        body::reinflate_around(
            &spec,
            &offsets,
            &self.field.obstacle,
            &mut self.field.inflated,
            flipped,
        )
    }

    /// Flux and occupancy of the `cells` again, from the current masks, one cell at a time by
    /// the arithmetic of the full pass (each fire's [`FluxKernel`], fires in order, f64 sum, then
    /// f32).
    fn reevaluate(&mut self, cells: &[usize]) {
        let spec = self.field.spec;
        let q_danger = self.field.params.q_danger_w_m2();
        let mut heat_flipped = Vec::new();
        let kernels: Vec<FluxKernel> = self.field.fires.iter().map(Fire::flux_kernel).collect();
        for &i in cells {
            let (row, col) = spec.cell(i);
            let x = spec.centre((0, col)).x;
            let y = spec.centre((row, 0)).y;
            let mut sum = 0.0f64;
            let mut inside = false;
            for (kernel, mask) in kernels.iter().zip(&self.visible) {
                let d2 = kernel.d2_m2(x, y);
                inside |= kernel.is_inside(d2);
                let q = kernel.at_d2_w_m2(d2);
                let visible = mask
                    .as_ref()
                    .is_none_or(|m| m.get(i).copied().unwrap_or(false));
                sum += if visible { q } else { 0.0 };
            }
            let q = sum as f32;
            if let Some(f) = self.field.heat_flux_w_m2.get_mut(i) {
                *f = q;
            }
            if let Some(cell) = self.field.inside_fire.get_mut(i) {
                *cell = inside;
            }
            let lethal = body::thermally_lethal(q, inside, q_danger);
            if let Some(l) = self.field.heat_lethal.get_mut(i) {
                if *l != lethal {
                    *l = lethal;
                    heat_flipped.push(i);
                }
            }
        }
        // The heat's inflation by the robot's body, around the cells whose heat turned lethal
        // or safe.
        let offsets = body::disk_offsets(&spec, self.field.params.robot_radius_m());
        let mut occupancy_of: Vec<usize> = body::reinflate_around(
            &spec,
            &offsets,
            &self.field.heat_lethal,
            &mut self.field.heat_inflated,
            &heat_flipped,
        );
        occupancy_of.extend_from_slice(cells);
        occupancy_of.sort_unstable();
        occupancy_of.dedup();
        let field = &mut self.field;
        for i in occupancy_of {
            self.changed = self.changed.with_cell(spec.cell(i));
            let lethal = [&field.inflated, &field.inside_fire, &field.heat_inflated]
                .iter()
                .any(|mask| mask.get(i).copied().unwrap_or(false));
            let q = field.heat_flux_w_m2.get(i).copied().unwrap_or(0.0);
            if let Some(o) = field.occupancy.get_mut(i) {
                *o = if lethal {
                    1.0
                } else {
                    (f64::from(q) / q_danger).min(1.0) as f32
                };
            }
        }
    }

    /// Replaces the fires; the fires that stay where they were keep their visibility.
    pub fn set_fires(&mut self, fires: &[Fire]) -> FieldUpdate {
        if fires == self.field.fires.as_slice() {
            return FieldUpdate::Unchanged;
        }
        // An unchanged fire's mask is reused (the first one of the same position): moved out
        // to its last user, copied for any before it; the other old masks are buffers for the
        // fires swept again.
        // The same position and the same obstacles in its own footprint: the same visibility.
        let spec = self.field.spec;
        let obstacle = &self.field.obstacle;
        let own = |fire: &Fire| footprint::own_obstacle_cells(&spec, obstacle, fire);
        let old_own: Vec<Vec<usize>> = self.field.fires.iter().map(own).collect();
        let same: Vec<Option<usize>> = fires
            .iter()
            .map(|fire| {
                let fire_own = own(fire);
                self.field
                    .fires
                    .iter()
                    .zip(&old_own)
                    .position(|(old, old_own)| old.xy_m() == fire.xy_m() && *old_own == fire_own)
            })
            .collect();
        let mut old = std::mem::take(&mut self.visible);
        let mut visible: Vec<Option<Vec<bool>>> = Vec::with_capacity(fires.len());
        for (n, &k) in same.iter().enumerate() {
            let mask = match k {
                Some(k)
                    if same
                        .get(n + 1..)
                        .is_some_and(|rest| rest.contains(&Some(k))) =>
                {
                    old.get(k).cloned().flatten()
                }
                Some(k) => old.get_mut(k).and_then(Option::take),
                None => None,
            };
            visible.push(mask);
        }
        let mut spare = old.into_iter().flatten();
        let mut swept = 0;
        if let Some(occluders) = &self.occluders {
            for ((fire, k), mask) in fires.iter().zip(&same).zip(visible.iter_mut()) {
                if k.is_none() {
                    swept += 1;
                    let buffer = mask.insert(spare.next().unwrap_or_default());
                    footprint::visibility_into(
                        &self.field.spec,
                        &self.field.obstacle,
                        occluders,
                        fire,
                        buffer,
                    );
                }
            }
        }
        self.field.fires.clear();
        self.field.fires.extend_from_slice(fires);
        self.visible = visible;
        self.reflux();
        FieldUpdate::Fires { swept }
    }

    /// Moves (or changes) fire `index`; an index past the end adds the fire at the end.
    pub fn move_fire(&mut self, index: usize, fire: Fire) -> FieldUpdate {
        let mut fires = self.field.fires.clone();
        match fires.get_mut(index) {
            Some(slot) => *slot = fire,
            None => fires.push(fire),
        }
        self.set_fires(&fires)
    }

    /// Removes fire `index` (nothing if there is none).
    pub fn remove_fire(&mut self, index: usize) -> FieldUpdate {
        let mut fires = self.field.fires.clone();
        if index >= fires.len() {
            return FieldUpdate::Unchanged;
        }
        fires.remove(index);
        self.set_fires(&fires)
    }

    /// The grid geometry.
    #[must_use]
    pub fn spec(&self) -> &GridSpec {
        self.heights.spec()
    }
}

#[cfg(test)]
mod tests;
