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

use nalgebra::Point3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::field::{FieldError, GROUND_PERCENTILE, GROUND_RADIUS_M, HeightGrid};
use crate::grid::GridSpec;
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

/// Cells per chunk of [`Returns`]' storage: a run of cells of one row (row-major), stored only
/// once one of them has a return.
const CHUNK_CELLS: usize = 64;

/// A chunk with no storage: none of its cells has a return.
const NO_CHUNK: u32 = u32::MAX;

/// The returns of a cell that has none.
const EMPTY_SLOT: Slot = [EMPTY; RETURNS_PER_CELL];

/// Per cell, up to [`RETURNS_PER_CELL`] distinct quantised heights, ascending (the module's
/// description): 16 bytes a cell for the cells of the chunks of [`CHUNK_CELLS`] that hold a
/// return, and 4 bytes per chunk. Memory follows what the LiDAR has seen, not the map: a
/// 2000 × 2000 map keeps 0.25 MB for its chunks until the robot has seen it.
#[derive(Debug, Clone)]
pub struct Returns {
    len: usize,
    /// Per chunk, its index in `slots` (in chunks), or [`NO_CHUNK`].
    chunk: Vec<u32>,
    slots: Vec<Slot>,
}

impl PartialEq for Returns {
    /// The same returns in every cell, however their chunks came to be stored.
    fn eq(&self, other: &Self) -> bool {
        self.len == other.len && (0..self.len).all(|i| self.slot(i) == other.slot(i))
    }
}

impl Eq for Returns {}

impl Returns {
    pub(crate) fn new(len: usize) -> Self {
        Self {
            len,
            chunk: vec![NO_CHUNK; len.div_ceil(CHUNK_CELLS)],
            slots: Vec::new(),
        }
    }

    /// One return per observed cell, at its height (what a paper height grid knows).
    pub(crate) fn from_heights(heights_m: &[f32]) -> Self {
        let mut returns = Self::new(heights_m.len());
        for (i, &h) in heights_m.iter().enumerate() {
            if h.is_finite() {
                if let Some(slot) = returns.slot_stored(i) {
                    *slot = single(h);
                }
            }
        }
        returns
    }

    /// The heights kept for cell `index`, m, ascending.
    #[must_use]
    pub fn heights_m(&self, index: usize) -> Vec<f64> {
        self.slot(index).map_or_else(Vec::new, |slot| {
            values(slot).iter().map(|&q| height_of(q)).collect()
        })
    }

    /// The lowest return of cell `index` (its floor), m.
    #[must_use]
    pub fn floor_m(&self, index: usize) -> Option<f64> {
        self.slot(index).and_then(floor).map(height_of)
    }

    /// Cell `index`'s returns (`None` outside the grid).
    pub(crate) fn slot(&self, index: usize) -> Option<&Slot> {
        if index >= self.len {
            return None;
        }
        match self.chunk.get(index / CHUNK_CELLS) {
            Some(&NO_CHUNK) | None => Some(&EMPTY_SLOT),
            Some(&c) => self
                .slots
                .get(c as usize * CHUNK_CELLS + index % CHUNK_CELLS),
        }
    }

    /// Cell `index`'s returns to change, if its chunk is stored (a cell with no return has
    /// nothing to clear).
    fn slot_mut(&mut self, index: usize) -> Option<&mut Slot> {
        if index >= self.len {
            return None;
        }
        match self.chunk.get(index / CHUNK_CELLS) {
            Some(&NO_CHUNK) | None => None,
            Some(&c) => self
                .slots
                .get_mut(c as usize * CHUNK_CELLS + index % CHUNK_CELLS),
        }
    }

    /// Cell `index`'s returns to change, its chunk stored first if it is not.
    fn slot_stored(&mut self, index: usize) -> Option<&mut Slot> {
        if index >= self.len {
            return None;
        }
        let entry = self.chunk.get_mut(index / CHUNK_CELLS)?;
        if *entry == NO_CHUNK {
            let next = u32::try_from(self.slots.len() / CHUNK_CELLS)
                .ok()
                .filter(|&n| n != NO_CHUNK)?;
            self.slots
                .resize(self.slots.len() + CHUNK_CELLS, EMPTY_SLOT);
            *entry = next;
        }
        let c = *entry as usize;
        self.slots.get_mut(c * CHUNK_CELLS + index % CHUNK_CELLS)
    }

    /// Adds a return at `z_m` to cell `index`; whether the cell's returns changed.
    pub(crate) fn add(&mut self, index: usize, z_m: f64) -> bool {
        let q = quantise(z_m);
        // A return already kept changes nothing, and stores no chunk.
        if self
            .slot(index)
            .is_some_and(|slot| values(slot).binary_search(&q).is_ok())
        {
            return false;
        }
        self.slot_stored(index).is_some_and(|slot| add(slot, q))
    }
}

/// The cell of a paper height: one return, or none.
fn single(h: f32) -> [i16; RETURNS_PER_CELL] {
    let mut slot = [EMPTY; RETURNS_PER_CELL];
    if h.is_finite() {
        slot[0] = quantise(f64::from(h));
    }
    slot
}

fn values(slot: &[i16; RETURNS_PER_CELL]) -> &[i16] {
    let len = slot
        .iter()
        .position(|&v| v == EMPTY)
        .unwrap_or(RETURNS_PER_CELL);
    slot.get(..len).unwrap_or(&[])
}

fn floor(slot: &[i16; RETURNS_PER_CELL]) -> Option<i16> {
    slot.first().copied().filter(|&v| v != EMPTY)
}

/// Adds `q` to a cell's sorted returns (merging the nearest two when full); whether it changed.
fn add(slot: &mut [i16; RETURNS_PER_CELL], q: i16) -> bool {
    let kept = values(slot);
    let len = kept.len();
    let Err(pos) = kept.binary_search(&q) else {
        return false;
    };
    let mut all = [EMPTY; RETURNS_PER_CELL + 1];
    for (k, v) in all.iter_mut().enumerate() {
        *v = match k.cmp(&pos) {
            std::cmp::Ordering::Less => slot[k],
            std::cmp::Ordering::Equal => q,
            std::cmp::Ordering::Greater => slot.get(k - 1).copied().unwrap_or(EMPTY),
        };
    }
    let drop = if len < RETURNS_PER_CELL {
        // Room for it: nothing dropped (the last slot of `all` is empty).
        RETURNS_PER_CELL
    } else {
        // The value between the floor and the top whose removal leaves the narrowest gap (the
        // lowest of equals): the heights kept stay spread over the cell's extent.
        (1..RETURNS_PER_CELL)
            .min_by_key(|&k| i32::from(all[k + 1]) - i32::from(all[k - 1]))
            .unwrap_or(1)
    };
    if drop < all.len() && all[drop] == q {
        return false;
    }
    let mut out = all.iter().enumerate().filter(|&(k, _)| k != drop);
    for v in slot.iter_mut() {
        *v = out.next().map_or(EMPTY, |(_, &v)| v);
    }
    true
}

/// Drops every return of a cell but its floor; whether it changed.
fn clear(slot: &mut Slot) -> bool {
    let Some(floor_q) = floor(slot) else {
        return false;
    };
    // The floor's own band (its noise) stays: a beam above it says nothing of it, and dropping
    // it would have the next scan put it back, a change of the cell every scan.
    let band = (CLEAR_ABOVE_FLOOR_M / HEIGHT_QUANTUM_M).round() as i32;
    let kept = values(slot)
        .iter()
        .take_while(|&&v| i32::from(v) - i32::from(floor_q) < band)
        .count();
    match slot.get_mut(kept..) {
        Some(rest) if rest.first().is_some_and(|&v| v != EMPTY) => {
            rest.fill(EMPTY);
            true
        }
        _ => false,
    }
}

/// The signed cell `(row, col)` of a map point (outside the grid too).
fn signed_cell(spec: &GridSpec, x_m: f64, y_m: f64) -> Option<(i64, i64)> {
    let col = ((x_m - spec.origin_x_m()) / spec.resolution_m()).floor();
    let row = ((y_m - spec.origin_y_m()) / spec.resolution_m()).floor();
    // 2^40 cells: far beyond any grid, and exact as an i64.
    let limit = 2f64.powi(40);
    (col.abs() < limit && row.abs() < limit).then_some((row as i64, col as i64))
}

/// Free-space clearing of the beams from `origin` to each of `points` (the module's
/// description); pushes each cell it changed onto `cleared`, once, with its returns before.
pub(crate) fn clear_beams<'a>(
    spec: &GridSpec,
    returns: &mut Returns,
    origin: Point3<f64>,
    points: impl IntoIterator<Item = &'a Point3<f64>> + Clone,
    max_obstacle_height_m: f64,
    cleared: &mut Vec<(usize, Slot)>,
) {
    if !(origin.x.is_finite() && origin.y.is_finite() && origin.z.is_finite()) {
        return;
    }
    let Some(from) = signed_cell(spec, origin.x, origin.y) else {
        return;
    };
    let (w, h) = (spec.width() as i64, spec.height() as i64);
    let protected = protected_cells(spec, returns, points.clone());
    let is_protected = |i: usize| {
        protected
            .get(i / 64)
            .is_some_and(|word| word & (1u64 << (i % 64)) != 0)
    };
    for p in points {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            continue;
        }
        let (dx, dy) = (p.x - origin.x, p.y - origin.y);
        let len2 = dx * dx + dy * dy;
        if !(len2 > 0.0) {
            continue;
        }
        // Out to the clearing range only.
        let scale = (MAX_CLEAR_RANGE_M / len2.sqrt()).min(1.0);
        let Some(to) = signed_cell(spec, origin.x + dx * scale, origin.y + dy * scale) else {
            continue;
        };
        los::bresenham(from, to, |row, col| {
            if (row, col) == from || (row, col) == to || row < 0 || col < 0 || row >= h || col >= w
            {
                return true;
            }
            let (row, col) = (row as usize, col as usize);
            let i = spec.index((row, col));
            if is_protected(i) {
                return true;
            }
            let Some(slot) = returns.slot_mut(i) else {
                return true;
            };
            let Some(floor_q) = floor(slot) else {
                return true;
            };
            // The beam's height over the cell centre's projection onto it.
            let (x, y) = spec.centre((row, col));
            let t = (((x - origin.x) * dx + (y - origin.y) * dy) / len2).clamp(0.0, 1.0);
            let z = origin.z + t * (p.z - origin.z);
            let above = z - height_of(floor_q);
            if above >= CLEAR_ABOVE_FLOOR_M && above <= max_obstacle_height_m {
                let before = *slot;
                // Once cleared, a cell has nothing more to drop: each is pushed once.
                if clear(slot) {
                    cleared.push((i, before));
                }
            }
            true
        });
    }
}

/// The cells no beam of a scan may clear (the module's description), a bit per cell: those
/// within one cell of a return of the scan standing [`CLEAR_ABOVE_FLOOR_M`] or more above its
/// cell's floor before the scan, or in a cell with no floor yet.
fn protected_cells<'a>(
    spec: &GridSpec,
    returns: &Returns,
    points: impl IntoIterator<Item = &'a Point3<f64>>,
) -> Vec<u64> {
    let mut bits = vec![0u64; spec.len().div_ceil(64)];
    let (w, h) = (spec.width(), spec.height());
    for p in points {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            continue;
        }
        let Some((row, col)) = spec.cell_of(p.x, p.y) else {
            continue;
        };
        // A return in a cell not seen before may stand on anything: it protects too.
        let floor_m = returns
            .slot(spec.index((row, col)))
            .and_then(floor)
            .map(height_of);
        if floor_m.is_some_and(|f| p.z - f < CLEAR_ABOVE_FLOOR_M) {
            continue;
        }
        for r in row.saturating_sub(1)..=(row + 1).min(h - 1) {
            for c in col.saturating_sub(1)..=(col + 1).min(w - 1) {
                let i = r * w + c;
                if let Some(word) = bits.get_mut(i / 64) {
                    *word |= 1u64 << (i % 64);
                }
            }
        }
    }
    bits
}

/// The ground of every block of the map ([`GroundMode::Local`]), and the floors it is made of
/// (so that a scan recomputes only the blocks it can have moved: [`LocalGround::update`]).
#[derive(Debug, Clone, PartialEq)]
pub struct LocalGround {
    spec: GridSpec,
    ground_step_m: f64,
    /// Side of a block, cells.
    block_cells: usize,
    blocks_wide: usize,
    blocks_high: usize,
    /// Per block, row-major: its cells' floors as sorted runs of equal values.
    runs: Vec<Vec<(i16, u32)>>,
    /// Per block, row-major: its ground, `None` when no floor lies within 10 m of it.
    ground_m: Vec<Option<f64>>,
}

impl LocalGround {
    /// The ground of every block of `heights` (their returns, or the paper's heights when the
    /// grid keeps none), each rounded to a multiple of `ground_step_m` when that is above 0.
    #[must_use]
    pub fn compute(heights: &HeightGrid, ground_step_m: f64) -> Self {
        let spec = *heights.spec();
        let res = spec.resolution_m();
        // At least one cell; a block wider than the map is one block.
        let side = spec.width().max(spec.height()).max(1) as f64;
        let block_cells = (GROUND_BLOCK_M / res).round().clamp(1.0, side) as usize;
        let (w, h) = (spec.width(), spec.height());
        let blocks_wide = w.div_ceil(block_cells);
        let blocks_high = h.div_ceil(block_cells);
        let n_blocks = blocks_wide * blocks_high;
        // Each block's floors, as sorted runs of equal values.
        let mut floors: Vec<Vec<i16>> = vec![Vec::new(); n_blocks];
        for row in 0..h {
            for col in 0..w {
                if let (Some(f), Some(block)) = (
                    cell_floor(heights, row * w + col),
                    floors.get_mut((row / block_cells) * blocks_wide + col / block_cells),
                ) {
                    block.push(f);
                }
            }
        }
        let mut ground = Self {
            spec,
            ground_step_m,
            block_cells,
            blocks_wide,
            blocks_high,
            runs: floors.into_iter().map(runs_of).collect(),
            ground_m: Vec::new(),
        };
        ground.ground_m = if spec.len() >= los::PARALLEL_MIN_CELLS {
            (0..n_blocks)
                .into_par_iter()
                .map_init(Vec::new, |scratch, b| ground.ground_of(scratch, b))
                .collect()
        } else {
            let mut scratch = Vec::new();
            (0..n_blocks)
                .map(|b| ground.ground_of(&mut scratch, b))
                .collect()
        };
        ground
    }

    /// The grounds again after the floors of the `changed` cells (row-major indices) may have
    /// changed in `heights`: their blocks' floors, then the ground of every block within reach
    /// of those; the same as [`Self::compute`] on `heights`, at the cost of the blocks touched.
    /// Returns whether any block's ground moved.
    pub fn update(&mut self, heights: &HeightGrid, changed: &[usize]) -> bool {
        let (w, h) = (self.spec.width(), self.spec.height());
        let bc = self.block_cells;
        let mut dirty: Vec<usize> = changed
            .iter()
            .filter(|&&i| i < self.spec.len())
            .map(|&i| ((i / w) / bc) * self.blocks_wide + (i % w) / bc)
            .collect();
        dirty.sort_unstable();
        dirty.dedup();
        let mut floors_moved = Vec::new();
        for &b in &dirty {
            let (br, bcol) = (b / self.blocks_wide, b % self.blocks_wide);
            let mut values = Vec::new();
            for row in br * bc..((br + 1) * bc).min(h) {
                for col in bcol * bc..((bcol + 1) * bc).min(w) {
                    if let Some(f) = cell_floor(heights, row * w + col) {
                        values.push(f);
                    }
                }
            }
            let runs = runs_of(values);
            if let Some(old) = self.runs.get_mut(b) {
                if *old != runs {
                    *old = runs;
                    floors_moved.push(b);
                }
            }
        }
        // Every block whose disc of blocks holds a block whose floors moved.
        let reach = self.reach();
        let mut affected = Vec::new();
        for &d in &floors_moved {
            let (dr, dc) = (d / self.blocks_wide, d % self.blocks_wide);
            for nr in dr.saturating_sub(reach)..(dr + reach + 1).min(self.blocks_high) {
                for nc in dc.saturating_sub(reach)..(dc + reach + 1).min(self.blocks_wide) {
                    let n = nr * self.blocks_wide + nc;
                    if self.within_reach(n, d) {
                        affected.push(n);
                    }
                }
            }
        }
        affected.sort_unstable();
        affected.dedup();
        let mut scratch = Vec::new();
        let mut moved = false;
        for b in affected {
            let g = self.ground_of(&mut scratch, b);
            if let Some(old) = self.ground_m.get_mut(b) {
                // By value, as two computed grounds compare: -0.0 is 0.0.
                if *old != g {
                    *old = g;
                    moved = true;
                }
            }
        }
        moved
    }

    /// How many blocks out a block's disc of [`GROUND_RADIUS_M`] can reach.
    fn reach(&self) -> usize {
        (GROUND_RADIUS_M / (self.block_cells as f64 * self.spec.resolution_m())).ceil() as usize + 1
    }

    /// Block `b`'s centre: the middle of its cells' centres.
    fn centre(&self, b: usize) -> (f64, f64) {
        let bc = self.block_cells;
        let middle = |start: usize, n: usize| {
            let end = (start + bc).min(n).max(start + 1);
            (start as f64 + end as f64) * 0.5
        };
        let (br, bcol) = (b / self.blocks_wide, b % self.blocks_wide);
        let res = self.spec.resolution_m();
        (
            self.spec.origin_x_m() + middle(bcol * bc, self.spec.width()) * res,
            self.spec.origin_y_m() + middle(br * bc, self.spec.height()) * res,
        )
    }

    /// Whether block `n`'s centre lies within [`GROUND_RADIUS_M`] of block `b`'s.
    fn within_reach(&self, b: usize, n: usize) -> bool {
        let (x, y) = self.centre(b);
        let (nx, ny) = self.centre(n);
        (nx - x).powi(2) + (ny - y).powi(2) <= GROUND_RADIUS_M * GROUND_RADIUS_M
    }

    /// Block `b`'s ground: the percentile of the floors of the blocks within reach, rounded.
    fn ground_of(&self, scratch: &mut Vec<(i16, u32)>, b: usize) -> Option<f64> {
        let (br, bcol) = (b / self.blocks_wide, b % self.blocks_wide);
        let reach = self.reach();
        scratch.clear();
        for nr in br.saturating_sub(reach)..(br + reach + 1).min(self.blocks_high) {
            for nc in bcol.saturating_sub(reach)..(bcol + reach + 1).min(self.blocks_wide) {
                let n = nr * self.blocks_wide + nc;
                if self.within_reach(b, n) {
                    scratch.extend_from_slice(self.runs.get(n).map_or(&[][..], Vec::as_slice));
                }
            }
        }
        let step = self.ground_step_m;
        percentile_of_runs(scratch, GROUND_PERCENTILE).map(|g| {
            if step > 0.0 {
                (g / step).round() * step
            } else {
                g
            }
        })
    }

    /// The ground of the cell of row-major index `index` of a grid of `width` columns.
    #[must_use]
    pub fn of_cell(&self, width: usize, index: usize) -> Option<f64> {
        let (row, col) = (index / width.max(1), index % width.max(1));
        self.ground_m
            .get((row / self.block_cells) * self.blocks_wide + col / self.block_cells)
            .copied()
            .flatten()
    }

    /// The ground at a map point: its block's; `None` outside the grid.
    #[must_use]
    pub fn at(&self, spec: &GridSpec, xy_m: (f64, f64)) -> Option<f64> {
        let cell = spec.cell_of(xy_m.0, xy_m.1)?;
        self.of_cell(spec.width(), spec.index(cell))
    }
}

/// Cell `i`'s floor: its lowest return, or the paper's height when the grid keeps none.
fn cell_floor(heights: &HeightGrid, i: usize) -> Option<i16> {
    match heights.returns() {
        Some(r) => r.slot(i).and_then(floor),
        None => heights.heights_m().get(i).and_then(|&h| floor(&single(h))),
    }
}

/// Sorted runs of equal values.
fn runs_of(mut values: Vec<i16>) -> Vec<(i16, u32)> {
    values.sort_unstable();
    let mut runs: Vec<(i16, u32)> = Vec::new();
    for v in values {
        match runs.last_mut() {
            Some((last, n)) if *last == v => *n += 1,
            _ => runs.push((v, 1)),
        }
    }
    runs
}

/// The `q`-th percentile (NumPy's linear method, as [`crate::field::percentile_linear`]
/// computes it, to the bit) of the multiset of heights given as `(value, count)` runs; reorders
/// `runs`.
fn percentile_of_runs(runs: &mut [(i16, u32)], q: f64) -> Option<f64> {
    let n: u64 = runs.iter().map(|&(_, c)| u64::from(c)).sum();
    if n == 0 {
        return None;
    }
    runs.sort_unstable_by_key(|&(v, _)| v);
    let rank = (q / 100.0).clamp(0.0, 1.0) * (n - 1) as f64;
    let lo = rank.floor() as u64;
    let frac = rank - lo as f64;
    // The values of order statistics `lo` and `lo + 1`.
    let (mut lo_value, mut hi_value) = (None, None);
    let mut seen = 0u64;
    for &(v, c) in runs.iter() {
        let next = seen + u64::from(c);
        if lo_value.is_none() && lo < next {
            lo_value = Some(v);
        }
        if lo + 1 < next {
            hi_value = Some(v);
            break;
        }
        seen = next;
    }
    let lo_value = height_of(lo_value?);
    let Some(hi_value) = hi_value.map(height_of) else {
        return Some(lo_value);
    };
    if frac == 0.0 {
        return Some(lo_value);
    }
    let diff = hi_value - lo_value;
    Some(if frac >= 0.5 {
        hi_value - diff * (1.0 - frac)
    } else {
        lo_value + diff * frac
    })
}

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::{Field, FieldParams, LineOfSight, percentile_linear};
    use crate::fire::Caution;

    fn local(h_robot_m: f64) -> FieldParams {
        FieldParams::new(Caution::default(), h_robot_m, 0.0)
            .unwrap()
            .with_ground(GroundMode::local(DEFAULT_MAX_OBSTACLE_HEIGHT_M).unwrap())
            .unwrap()
    }

    fn paper(h_robot_m: f64) -> FieldParams {
        FieldParams::new(Caution::default(), h_robot_m, 0.0).unwrap()
    }

    fn obstacle_at(field: &Field, x: f64, y: f64) -> bool {
        field.obstacle[field.spec.index(field.spec.cell_of(x, y).unwrap())]
    }

    /// A closed 8 × 8 m room (walls from x, y = ±4 m) with its floor at 0 and a ceiling at
    /// 2.6 m, every 5 cm, on a 12 m map at 0.1 m.
    pub(crate) fn room() -> (GridSpec, Vec<Point3<f64>>) {
        let spec = GridSpec::square(12.0, 0.1, None).unwrap();
        let mut points = Vec::new();
        let steps = |a: f64, b: f64| {
            let n = ((b - a) / 0.05).round() as usize;
            (0..=n).map(move |k| a + k as f64 * 0.05)
        };
        for x in steps(-3.95, 3.95) {
            for y in steps(-3.95, 3.95) {
                points.push(Point3::new(x, y, 0.0));
                points.push(Point3::new(x, y, 2.6));
            }
        }
        for t in steps(-4.0, 4.0) {
            for z in steps(0.0, 2.6) {
                for (x, y) in [(t, -4.0), (t, 4.0), (-4.0, t), (4.0, t)] {
                    points.push(Point3::new(x, y, z));
                }
            }
        }
        (spec, points)
    }

    #[test]
    fn under_a_ceiling_local_mode_finds_the_floor_and_the_walls() {
        let (spec, points) = room();
        let mut heights = HeightGrid::with_returns(spec);
        heights.insert(&points);
        let fires = [];
        let paper = Field::compute(&heights, (0.0, 0.0), &fires, paper(0.5), LineOfSight::None);
        // The paper's defect: the ground is the ceiling, and no wall is left.
        assert!((paper.ground_m.unwrap() - 2.6).abs() < 1e-6, "{paper:?}");
        assert_eq!(paper.n_obstacle_cells(), 0);
        let field = Field::compute(&heights, (0.0, 0.0), &fires, local(0.5), LineOfSight::None);
        assert!(field.ground_m.unwrap().abs() < 0.01, "{:?}", field.ground_m);
        for t in [-3.5, -1.0, 0.0, 2.2, 3.9] {
            for (x, y) in [(t, -4.0), (t, 4.0), (-4.0, t), (4.0, t)] {
                assert!(obstacle_at(&field, x, y), "a wall at {x},{y}");
            }
        }
        for (x, y) in [(0.0, 0.0), (-3.7, -3.7), (3.7, 2.0), (1.0, -3.7)] {
            assert!(!obstacle_at(&field, x, y), "free at {x},{y}");
        }
        // Exactly the wall cells: four sides of 81 cells, the corners shared.
        let n_wall = (0..spec.len())
            .filter(|&i| {
                let (x, y) = spec.centre(spec.cell(i));
                ((x.abs() - 4.05).abs() < 0.06 && y.abs() < 4.1)
                    || ((y.abs() - 4.05).abs() < 0.06 && x.abs() < 4.1)
            })
            .count();
        assert!(field.n_obstacle_cells() <= n_wall + 40, "{}", n_wall);
        assert!(field.n_obstacle_cells() >= 4 * 78);
    }

    /// A floor every 5 cm over `spec`.
    fn floor(spec: &GridSpec, z: impl Fn(f64, f64) -> f64) -> Vec<Point3<f64>> {
        (0..spec.len())
            .map(|i| {
                let (x, y) = spec.centre(spec.cell(i));
                Point3::new(x, y, z(x, y))
            })
            .collect()
    }

    #[test]
    fn a_person_who_walked_away_is_cleared_by_the_beams_through_their_cell() {
        let spec = GridSpec::square(20.0, 0.1, None).unwrap();
        let sensor = Point3::new(0.0, 0.0, 1.0);
        let mut heights = HeightGrid::with_returns(spec);
        heights.insert_scan_from(sensor, &floor(&spec, |_, _| 0.0), 2.0);
        // A person at (3, 0.05): a 1.8 m column of returns.
        let person: Vec<Point3<f64>> = (0..=36)
            .map(|k| Point3::new(3.05, 0.05, f64::from(k) * 0.05))
            .collect();
        heights.insert_scan_from(sensor, &person, 2.0);
        let robot = (0.0, 0.0);
        for params in [paper(0.5), local(0.5)] {
            let field = Field::compute(&heights, robot, &[], params, LineOfSight::None);
            assert!(obstacle_at(&field, 3.05, 0.05), "{params:?}");
        }
        // They walked away: a later scan sees the wall behind, through their cell at 1 m.
        let wall: Vec<Point3<f64>> = (0..=20)
            .map(|k| Point3::new(6.05, 0.05 + f64::from(k - 10) * 0.02, 1.0))
            .collect();
        let (_, changed) = heights.insert_scan_from(sensor, &wall, 2.0);
        let person_cell = spec.index(spec.cell_of(3.05, 0.05).unwrap());
        assert!(changed.contains(&person_cell));
        assert_eq!(heights.returns().unwrap().heights_m(person_cell), vec![0.0]);
        let field = Field::compute(&heights, robot, &[], local(0.5), LineOfSight::None);
        assert!(!obstacle_at(&field, 3.05, 0.05), "cleared in local mode");
        assert!(obstacle_at(&field, 6.05, 0.05), "the wall stays");
        let field = Field::compute(&heights, robot, &[], paper(0.5), LineOfSight::None);
        assert!(obstacle_at(&field, 3.05, 0.05), "the paper's never clears");
    }

    #[test]
    fn clearing_keeps_the_floor_s_noise_and_a_scan_seen_again_changes_nothing() {
        let spec = GridSpec::square(20.0, 0.1, None).unwrap();
        let sensor = Point3::new(0.05, 0.05, 0.6);
        // A noisy floor (0, 1 or 3 cm) and a 1.5 m wall along y = 1.05 seen at grazing
        // incidence: the beams to its far end pass through its near cells.
        let mut scan = floor(&spec, |x, y| {
            [0.0, 0.01, 0.03][((x + y) * 10.0).round().rem_euclid(3.0) as usize]
        });
        scan.extend((0..400).flat_map(|k| {
            let x = -2.0 + f64::from(k) * 0.01;
            [0.6, 1.0, 1.4].map(|z| Point3::new(x, 1.05, z))
        }));
        let mut heights = HeightGrid::with_returns(spec);
        let (_, first) = heights.insert_scan_from(sensor, &scan, 2.0);
        assert!(!first.is_empty());
        let kept = heights.clone();
        // The same scan again: the grazed wall cells are cleared and seen again, the floor's
        // returns are below any beam's 5 cm: nothing changed, nothing reported.
        let (_, again) = heights.insert_scan_from(sensor, &scan, 2.0);
        assert_eq!(again, Vec::<usize>::new());
        assert_eq!(heights, kept);
        // A cell with floor noise and a box on it, passed over at 0.5 m: the box goes, the
        // noise stays.
        let cell = spec.index(spec.cell_of(-3.05, 0.05).unwrap());
        let returns = heights.returns().unwrap();
        assert_eq!(returns.heights_m(cell).len(), 1);
        heights.insert(&[
            Point3::new(-3.05, 0.05, 0.02),
            Point3::new(-3.05, 0.05, 0.8),
        ]);
        let beyond = [Point3::new(-6.05, 0.05, 0.4)];
        let (_, changed) = heights.insert_scan_from(sensor, &beyond, 2.0);
        assert!(changed.contains(&cell));
        let kept = heights.returns().unwrap().heights_m(cell);
        assert_eq!(kept.len(), 2, "{kept:?}");
        assert!(kept.iter().all(|&h| h < 0.05), "{kept:?}");
    }

    #[test]
    fn beams_that_graze_a_wall_do_not_open_gaps_in_it() {
        let spec = GridSpec::square(20.0, 0.1, None).unwrap();
        // A 1.5 m wall standing in the row y in [1.0, 1.1), seen from (-5, 1.45) at 0.6 m.
        let sensor = Point3::new(-5.05, 1.45, 0.6);
        let wall = |step: f64, heights: &[f64]| -> Vec<Point3<f64>> {
            let n = (4.0 / step).round() as i32;
            (0..=n)
                .flat_map(|k| {
                    let x = -2.0 + f64::from(k) * step;
                    heights.iter().map(move |&z| Point3::new(x, 1.02, z))
                })
                .collect()
        };
        let mut scan = floor(&spec, |_, _| 0.0);
        scan.extend(wall(0.01, &[0.6, 1.0, 1.4]));
        let mut heights = HeightGrid::with_returns(spec);
        heights.insert_scan_from(sensor, &scan, 2.0);
        // A later scan samples the wall every 0.2 m, as a LiDAR does at grazing incidence: the
        // beams to its far end pass through the free part of the cells it stands in.
        heights.insert_scan_from(sensor, &wall(0.2, &[1.0]), 2.0);
        let returns = heights.returns().unwrap();
        for k in 0..40 {
            let x = -1.95 + f64::from(k) * 0.1;
            let cell = spec.index(spec.cell_of(x, 1.05).unwrap());
            let top = returns.heights_m(cell).last().copied();
            assert!(
                top.is_some_and(|t| t >= 0.6),
                "a gap at x = {x:.2}: {top:?}"
            );
        }
    }

    #[test]
    fn the_updated_ground_is_the_ground_computed_afresh() {
        let spec = GridSpec::new(240, 180, 0.1, -12.0, -9.0).unwrap();
        let mut rng = crate::rng::SplitMix64::new(11);
        let mut heights = HeightGrid::with_returns(spec);
        // A noisy floor over two thirds of the map, a raised platform, a few walls.
        let first: Vec<Point3<f64>> = (0..30_000)
            .map(|_| {
                let (x, y) = (rng.range(-12.0, 4.0), rng.range(-9.0, 9.0));
                let z = if x > 0.0 && y > 3.0 { 0.4 } else { 0.0 } + rng.range(-0.02, 0.02);
                Point3::new(x, y, z)
            })
            .collect();
        heights.insert(&first);
        for step in [0.0, 0.01] {
            let mut ground = LocalGround::compute(&heights, step);
            let mut h = heights.clone();
            for k in 0..30 {
                // New ground seen further out, lower floors under old returns, walls.
                let scan: Vec<Point3<f64>> = (0..400)
                    .map(|_| {
                        let (x, y) = (rng.range(-12.0, 12.0), rng.range(-9.0, 9.0));
                        let z = if k % 3 == 0 {
                            rng.range(0.0, 2.0)
                        } else {
                            rng.range(-0.3, 0.05)
                        };
                        Point3::new(x, y, z)
                    })
                    .collect();
                let (_, changed) = h.insert_changed(&scan);
                let before = ground.ground_m.clone();
                let moved = ground.update(&h, &changed);
                let fresh = LocalGround::compute(&h, step);
                assert_eq!(ground, fresh, "step {step}, scan {k}");
                assert_eq!(moved, before != fresh.ground_m, "step {step}, scan {k}");
            }
        }
    }

    #[test]
    fn a_ramp_and_a_step_are_ground_in_local_mode() {
        let spec = GridSpec::new(400, 100, 0.1, -10.0, -5.0).unwrap();
        // Flat at 0 up to x = 0, a ramp rising 1 m over 10 m, flat at 1 m beyond x = 10.
        let ramp = floor(&spec, |x, _| (x * 0.1).clamp(0.0, 1.0));
        // Flat at 0, a 0.3 m step up at x = 10.
        let step = floor(&spec, |x, _| if x >= 10.0 { 0.3 } else { 0.0 });
        let robot = (-8.0, 0.0);
        // The upper level from where less than a fifth of the 10 m around its blocks is lower.
        for (what, points, h_robot_m, upper_x) in
            [("ramp", ramp, 0.5, 12.0), ("step", step, 0.2, 16.0)]
        {
            let mut heights = HeightGrid::with_returns(spec);
            heights.insert(&points);
            let upper: Vec<usize> = (0..spec.len())
                .filter(|&i| spec.centre(spec.cell(i)).0 > upper_x)
                .collect();
            let field = Field::compute(&heights, robot, &[], paper(h_robot_m), LineOfSight::None);
            assert!(upper.iter().all(|&i| field.obstacle[i]), "{what}: paper");
            let field = Field::compute(&heights, robot, &[], local(h_robot_m), LineOfSight::None);
            assert_eq!(field.ground_m, Some(0.0), "{what}");
            assert!(upper.iter().all(|&i| !field.obstacle[i]), "{what}: local");
            // Nothing below on the lower level either.
            assert!(
                (0..spec.len())
                    .filter(|&i| spec.centre(spec.cell(i)).0 < -1.0)
                    .all(|i| !field.obstacle[i]),
                "{what}"
            );
        }
    }

    #[test]
    fn a_hanging_lamp_above_the_obstacle_height_is_not_an_obstacle() {
        let spec = GridSpec::square(10.0, 0.1, None).unwrap();
        let mut points = floor(&spec, |_, _| 0.0);
        // A lamp at 2.4 m, and a shelf at 1.5 m (within 2 m of the floor).
        for k in 0..10 {
            let d = f64::from(k) * 0.02;
            points.push(Point3::new(1.0 + d, 1.0, 2.4));
            points.push(Point3::new(-2.0 + d, 1.0, 1.5));
        }
        let mut heights = HeightGrid::new(spec);
        heights.insert(&points);
        let field = Field::compute(&heights, (0.0, 0.0), &[], local(0.5), LineOfSight::None);
        assert!(!obstacle_at(&field, 1.05, 1.05));
        assert!(obstacle_at(&field, -1.95, 1.05));
        let field = Field::compute(&heights, (0.0, 0.0), &[], paper(0.5), LineOfSight::None);
        assert!(obstacle_at(&field, 1.05, 1.05), "the paper's lamp");
    }

    #[test]
    fn the_block_ground_is_the_percentile_of_the_floors_within_ten_metres() {
        let spec = GridSpec::new(300, 260, 0.1, -12.0, -9.0).unwrap();
        let mut rng = crate::rng::SplitMix64::new(4);
        let mut heights = HeightGrid::with_returns(spec);
        let points: Vec<Point3<f64>> = (0..60_000)
            .map(|_| {
                Point3::new(
                    rng.range(-12.0, 18.0),
                    rng.range(-9.0, 17.0),
                    rng.range(-1.0, 3.0),
                )
            })
            .collect();
        heights.insert(&points);
        let ground = LocalGround::compute(&heights, 0.0);
        let returns = heights.returns().unwrap();
        let bs = ground.block_cells;
        for b in [
            0,
            7,
            40,
            ground.ground_m.len() - 1,
            ground.ground_m.len() / 2,
        ] {
            let (br, bc) = (b / ground.blocks_wide, b % ground.blocks_wide);
            let mid = |start: usize, n: usize| (start + (start + bs).min(n)) as f64 * 0.5;
            let x = spec.origin_x_m() + mid(bc * bs, spec.width()) * 0.1;
            let y = spec.origin_y_m() + mid(br * bs, spec.height()) * 0.1;
            let mut local: Vec<f64> = (0..spec.len())
                .filter(|&i| {
                    let (r, c) = spec.cell(i);
                    let xc = spec.origin_x_m() + mid(c / bs * bs, spec.width()) * 0.1;
                    let yc = spec.origin_y_m() + mid(r / bs * bs, spec.height()) * 0.1;
                    (xc - x).powi(2) + (yc - y).powi(2) <= 100.0
                })
                .filter_map(|i| returns.floor_m(i))
                .collect();
            let want = percentile_linear(&mut local, GROUND_PERCENTILE);
            assert_eq!(ground.ground_m[b], want, "block {b}");
        }
    }

    #[test]
    fn parameters_saved_before_the_ground_mode_load_in_the_papers_mode() {
        let old = r#"{"caution":1.0,"h_robot_m":0.5,"robot_radius_m":0.2,"ground_step_m":0.01}"#;
        let params: FieldParams = serde_json::from_str(old).unwrap();
        assert_eq!(params.ground_mode(), GroundMode::Paper);
        let local = params.with_local_ground();
        let json = serde_json::to_string(&local).unwrap();
        assert_eq!(serde_json::from_str::<FieldParams>(&json).unwrap(), local);
        assert_eq!(
            local.ground_mode().max_obstacle_height_m(),
            Some(DEFAULT_MAX_OBSTACLE_HEIGHT_M)
        );
        assert!(
            params
                .with_ground(GroundMode::Local {
                    max_obstacle_height_m: -1.0
                })
                .is_err()
        );
    }

    #[test]
    fn a_full_cell_keeps_its_floor_and_top_and_merges_the_nearest() {
        let mut slot = [EMPTY; RETURNS_PER_CELL];
        for q in [50, 0, 100, 10, 260, 120, 200, 230] {
            assert!(add(&mut slot, q));
        }
        assert!(!add(&mut slot, 100), "already kept");
        // Full: without 5 the gap is 0..10, the narrowest; the floor stays, 5 goes.
        assert!(!add(&mut slot, 5));
        assert_eq!(values(&slot), &[0, 10, 50, 100, 120, 200, 230, 260]);
        // Without 255 the gap is 230..260; without 0, -3..10: 0 goes, -3 is the floor.
        assert!(!add(&mut slot, 255));
        assert!(add(&mut slot, -3));
        assert_eq!(values(&slot), &[-3, 10, 50, 100, 120, 200, 230, 260]);
        assert!(clear(&mut slot));
        assert_eq!(values(&slot), &[-3]);
        assert!(!clear(&mut slot));
        assert_eq!(quantise(1e9), 32767);
        assert_eq!(quantise(-1e9), -32767);
        assert!(GroundMode::local(0.0).is_err());
        assert!(GroundMode::local(f64::NAN).is_err());
        assert_eq!(
            GroundMode::local(2.0).unwrap().max_obstacle_height_m(),
            Some(2.0)
        );
    }
}
