//! [`LocalGround`]: the ground of every block of the map from its neighbourhood's floors.

use nalgebra::Point2;
use rayon::prelude::*;

use super::{GROUND_BLOCK_M, floor, height_of, single};
use crate::field::{GROUND_PERCENTILE, GROUND_RADIUS_M, HeightGrid};
use crate::grid::GridSpec;
use crate::los;

/// The ground of every block of the map ([`GroundMode::Local`]), and the floors it is made of
/// (so that a scan recomputes only the blocks it can have moved: [`LocalGround::update`]).
///
/// [`GroundMode::Local`]: super::GroundMode::Local
#[derive(Debug, Clone, PartialEq)]
pub struct LocalGround {
    pub(super) spec: GridSpec,
    pub(super) ground_step_m: f64,
    /// Side of a block, cells.
    pub(super) block_cells: usize,
    pub(super) blocks_wide: usize,
    pub(super) blocks_high: usize,
    /// Per block, row-major: its cells' floors as sorted runs of equal values.
    pub(super) runs: Vec<Vec<(i16, u32)>>,
    /// Per block, row-major: its ground, `None` when no floor lies within 10 m of it.
    pub(super) ground_m: Vec<Option<f64>>,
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
    pub(super) fn reach(&self) -> usize {
        (GROUND_RADIUS_M / (self.block_cells as f64 * self.spec.resolution_m())).ceil() as usize + 1
    }

    /// Block `b`'s centre: the middle of its cells' centres.
    pub(super) fn centre(&self, b: usize) -> Point2<f64> {
        let bc = self.block_cells;
        let middle = |start: usize, n: usize| {
            let end = (start + bc).min(n).max(start + 1);
            (start as f64 + end as f64) * 0.5
        };
        let (br, bcol) = (b / self.blocks_wide, b % self.blocks_wide);
        let res = self.spec.resolution_m();
        Point2::new(
            self.spec.origin_x_m() + middle(bcol * bc, self.spec.width()) * res,
            self.spec.origin_y_m() + middle(br * bc, self.spec.height()) * res,
        )
    }

    /// Whether block `n`'s centre lies within [`GROUND_RADIUS_M`] of block `b`'s.
    pub(super) fn within_reach(&self, b: usize, n: usize) -> bool {
        let (c, nc) = (self.centre(b), self.centre(n));
        (nc.x - c.x).powi(2) + (nc.y - c.y).powi(2) <= GROUND_RADIUS_M * GROUND_RADIUS_M
    }

    /// Block `b`'s ground: the percentile of the floors of the blocks within reach, rounded.
    pub(super) fn ground_of(&self, scratch: &mut Vec<(i16, u32)>, b: usize) -> Option<f64> {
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
    pub fn at(&self, spec: &GridSpec, xy_m: Point2<f64>) -> Option<f64> {
        let cell = spec.cell_of(xy_m.x, xy_m.y)?;
        self.of_cell(spec.width(), spec.index(cell))
    }
}

/// Cell `i`'s floor: its lowest return, or the paper's height when the grid keeps none.
pub(super) fn cell_floor(heights: &HeightGrid, i: usize) -> Option<i16> {
    match heights.returns() {
        Some(r) => r.slot(i).and_then(floor),
        None => heights.heights_m().get(i).and_then(|&h| floor(&single(h))),
    }
}

/// Sorted runs of equal values.
pub(super) fn runs_of(mut values: Vec<i16>) -> Vec<(i16, u32)> {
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
pub(super) fn percentile_of_runs(runs: &mut [(i16, u32)], q: f64) -> Option<f64> {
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
