//! Cost map and A* (docs/method.md, "Cost map and A*"): `C = ∞` where `O ≥ 1`, else `C = 1 + β·O`;
//! 8-connected moves cost their length in metres times `C` of the cell entered; a diagonal move
//! needs both cells it cuts past to be passable; the octile heuristic makes A* return Dijkstra's
//! optimum. A start inside a hazard gets an escape plan (docs/method.md, "Escapes from a hazard").

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use crate::escape::{self, Hazard, HazardError};
use crate::grid::{Cell, GridError, GridSpec};

#[cfg(test)]
mod tests;

/// Default weight β of the occupancy in the cost.
pub const DEFAULT_BETA: f64 = 10.0;

/// Why no plan was made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error(transparent)]
    Grid(#[from] GridError),
    #[error("beta must be finite and not negative, got {0}")]
    BadBeta(f64),
    #[error("occupancy at cell ({row}, {col}) is {value}, not a number in [0, 1]")]
    BadOccupancy { row: usize, col: usize, value: f32 },
    #[error("{what} ({x_m}, {y_m}) is not finite")]
    NotFinite {
        what: &'static str,
        x_m: f64,
        y_m: f64,
    },
    #[error("start ({x_m}, {y_m}) is outside the map")]
    StartOutsideMap { x_m: f64, y_m: f64 },
    #[error("goal ({x_m}, {y_m}) is outside the map")]
    GoalOutsideMap { x_m: f64, y_m: f64 },
    #[error("goal ({x_m}, {y_m}) is in a lethal cell ({row}, {col}) with occupancy {occupancy}")]
    GoalInHazard {
        x_m: f64,
        y_m: f64,
        row: usize,
        col: usize,
        occupancy: f32,
    },
    #[error("no path from cell ({}, {}) to cell ({}, {})", start.0, start.1, goal.0, goal.1)]
    NoPath { start: Cell, goal: Cell },
    #[error(
        "the start, cell ({}, {}), is in a hazard, and without the obstacles and the heat flux \
         an escape cannot tell walls from heat",
        start.0,
        start.1
    )]
    EscapeUnknown { start: Cell },
    #[error(
        "the start, cell ({}, {}), is in a hazard with no way out that enters no obstacle",
        start.0,
        start.1
    )]
    NoEscape { start: Cell },
    #[error(transparent)]
    Hazard(#[from] HazardError),
}

impl PlanError {
    /// The status word of `plan/status` (docs/protocol.md) (and the `plan` command) for this
    /// outcome.
    #[must_use]
    pub fn status(&self) -> &'static str {
        match self {
            Self::StartOutsideMap { .. } => "start_outside_map",
            Self::GoalOutsideMap { .. } => "goal_outside_map",
            Self::GoalInHazard { .. } => "goal_in_hazard",
            Self::NoPath { .. } | Self::EscapeUnknown { .. } | Self::NoEscape { .. } => "no_path",
            Self::Hazard(_)
            | Self::Grid(_)
            | Self::BadBeta(_)
            | Self::BadOccupancy { .. }
            | Self::NotFinite { .. } => "invalid_input",
        }
    }
}

/// Traversal cost per metre of every cell; `f64::INFINITY` is lethal.
#[derive(Debug, Clone, PartialEq)]
pub struct CostMap {
    spec: GridSpec,
    occupancy: Vec<f32>,
    cost: Vec<f64>,
    beta: f64,
    /// The obstacles and heat flux an escape needs (none: no escape is planned).
    hazard: Option<Hazard>,
}

impl CostMap {
    /// Builds the cost map of an occupancy grid (values in [0, 1]; anything ≥ 1 is lethal).
    pub fn new(spec: GridSpec, occupancy: Vec<f32>, beta: f64) -> Result<Self, PlanError> {
        if !(beta.is_finite() && beta >= 0.0) {
            return Err(PlanError::BadBeta(beta));
        }
        spec.check_len(occupancy.len())?;
        if let Some(i) = occupancy.iter().position(|o| !(0.0..=1.0).contains(o)) {
            let (row, col) = spec.cell(i);
            return Err(PlanError::BadOccupancy {
                row,
                col,
                value: occupancy[i],
            });
        }
        let cost = occupancy
            .iter()
            .map(|&o| {
                if o >= 1.0 {
                    f64::INFINITY
                } else {
                    1.0 + beta * f64::from(o)
                }
            })
            .collect();
        Ok(Self {
            spec,
            occupancy,
            cost,
            beta,
            hazard: None,
        })
    }

    /// The same cost map, with what an escape needs to know of its lethal cells: which are
    /// geometric obstacles, and the heat flux ([`Hazard`]). Without it a start in a lethal cell
    /// gets no plan ([`PlanError::EscapeUnknown`]): an occupancy of 1 is a wall or a fire alike.
    pub fn with_hazard(
        self,
        obstacle: Vec<bool>,
        heat_flux_w_m2: Vec<f32>,
    ) -> Result<Self, PlanError> {
        let hazard = Hazard::new(&self.spec, obstacle, heat_flux_w_m2)?;
        Ok(Self {
            hazard: Some(hazard),
            ..self
        })
    }

    #[must_use]
    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    #[must_use]
    pub fn occupancy(&self) -> &[f32] {
        &self.occupancy
    }

    /// Cost per metre of each cell, row-major.
    #[must_use]
    pub fn costs(&self) -> &[f64] {
        &self.cost
    }

    #[must_use]
    pub fn beta(&self) -> f64 {
        self.beta
    }

    #[must_use]
    pub fn is_lethal(&self, cell: Cell) -> bool {
        self.cost[self.spec.index(cell)].is_infinite()
    }

    /// Plans from map point `start` to map point `goal`. A caller that plans again and again
    /// keeps a [`SearchWorkspace`] ([`Self::plan_in`]).
    pub fn plan(&self, start: Point2<f64>, goal: Point2<f64>) -> Result<Plan, PlanError> {
        self.plan_in(&mut SearchWorkspace::new(), start, goal)
    }

    /// [`Self::plan`], with the search's vectors in `workspace`: the same plan.
    pub fn plan_in(
        &self,
        workspace: &mut SearchWorkspace,
        start: Point2<f64>,
        goal: Point2<f64>,
    ) -> Result<Plan, PlanError> {
        for (what, p) in [("start", start), ("goal", goal)] {
            if !(p.x.is_finite() && p.y.is_finite()) {
                return Err(PlanError::NotFinite {
                    what,
                    x_m: p.x,
                    y_m: p.y,
                });
            }
        }
        let start_cell = self
            .spec
            .cell_of(start.x, start.y)
            .ok_or(PlanError::StartOutsideMap {
                x_m: start.x,
                y_m: start.y,
            })?;
        let goal_cell = self
            .spec
            .cell_of(goal.x, goal.y)
            .ok_or(PlanError::GoalOutsideMap {
                x_m: goal.x,
                y_m: goal.y,
            })?;
        if self.is_lethal(goal_cell) {
            return Err(PlanError::GoalInHazard {
                x_m: goal.x,
                y_m: goal.y,
                row: goal_cell.0,
                col: goal_cell.1,
                occupancy: self.occupancy[self.spec.index(goal_cell)],
            });
        }
        self.plan_cells_in(workspace, start_cell, goal_cell)
    }

    /// Plans between two cells of the grid (the goal must not be lethal). From a lethal start
    /// the plan is an escape ([`crate::escape`]) and then A* from the first cell out of the
    /// hazard; the escape's moves into the hazard cost `1 + β` per metre, the highest finite cost.
    pub fn plan_cells(&self, start: Cell, goal: Cell) -> Result<Plan, PlanError> {
        self.plan_cells_in(&mut SearchWorkspace::new(), start, goal)
    }

    /// [`Self::plan_cells`], with the search's vectors in `workspace`: the same plan.
    pub fn plan_cells_in(
        &self,
        workspace: &mut SearchWorkspace,
        start: Cell,
        goal: Cell,
    ) -> Result<Plan, PlanError> {
        if !self.is_lethal(start) {
            return astar(&self.spec, &self.cost, start, goal, false, workspace);
        }
        let hazard = self
            .hazard
            .as_ref()
            .ok_or(PlanError::EscapeUnknown { start })?;
        let lethal = |i: usize| self.cost.get(i).is_none_or(|c| c.is_infinite());
        let out = escape::escape(&self.spec, lethal, hazard, start)
            .ok_or(PlanError::NoEscape { start })?;
        let exit = out.cells.last().copied().unwrap_or(start);
        let on = astar(&self.spec, &self.cost, exit, goal, true, workspace)?;
        // The escape's own cost: each move its length times the cost of the cell entered.
        let escape_cost: f64 = out
            .cells
            .windows(2)
            .map(|pair| {
                let (a, b) = (pair[0], pair[1]);
                let step = if a.0 != b.0 && a.1 != b.1 {
                    self.spec.resolution_m() * std::f64::consts::SQRT_2
                } else {
                    self.spec.resolution_m()
                };
                let c = self.cost[self.spec.index(b)];
                step * if c.is_finite() { c } else { 1.0 + self.beta }
            })
            .sum();
        let exit_index = out.cells.len() - 1;
        let mut cells = out.cells;
        cells.extend(on.cells.into_iter().skip(1));
        Ok(Plan {
            cells,
            cost: escape_cost + on.cost,
            length_m: out.length_m + on.length_m,
            expanded: on.expanded + out.settled,
            escape: true,
            escape_exit: Some(exit_index),
            escape_peak_w_m2: Some(out.peak_w_m2),
            escape_rises: out.rises,
        })
    }
}

/// A plan on the grid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Cells from start to goal, both included.
    pub cells: Vec<Cell>,
    /// Sum of the move costs.
    pub cost: f64,
    /// Length of the cell path, m.
    pub length_m: f64,
    /// Cells A* took off the open list.
    pub expanded: usize,
    /// The start was in a hazard and the plan begins by leaving it.
    pub escape: bool,
    /// With an escape, the index in `cells` of the first cell out of the hazard.
    #[serde(default)]
    pub escape_exit: Option<usize>,
    /// With an escape, the highest heat flux of the cells it enters until it is out, W/m².
    #[serde(default)]
    pub escape_peak_w_m2: Option<f64>,
    /// With an escape: no way out was downhill, and this one moves to a hotter cell while in the
    /// hazard (the way out of the lowest peak flux).
    #[serde(default)]
    pub escape_rises: bool,
}

impl Plan {
    /// Map coordinates of the cell centres.
    #[must_use]
    pub fn poses(&self, spec: &GridSpec) -> Vec<Point2<f64>> {
        self.cells.iter().map(|&c| spec.centre(c)).collect()
    }

    /// Highest occupancy along the path.
    #[must_use]
    pub fn max_occupancy(&self, spec: &GridSpec, occupancy: &[f32]) -> f32 {
        self.cells
            .iter()
            .map(|&c| occupancy[spec.index(c)])
            .fold(0.0, f32::max)
    }
}

pub(crate) const NEIGHBOURS: [(i8, i8); 8] = [
    (-1, -1),
    (-1, 0),
    (-1, 1),
    (0, -1),
    (0, 1),
    (1, -1),
    (1, 0),
    (1, 1),
];

pub(crate) fn neighbour(spec: &GridSpec, (r, c): Cell, dr: i8, dc: i8) -> Option<Cell> {
    let r = r.checked_add_signed(isize::from(dr))?;
    let c = c.checked_add_signed(isize::from(dc))?;
    (r < spec.height() && c < spec.width()).then_some((r, c))
}

/// The unsigned integer whose order is `f64::total_cmp`'s order of `x` (its transform, then the
/// sign bit flipped to take signed order to unsigned).
fn order_key(x: f64) -> u64 {
    let bits = x.to_bits() as i64;
    ((bits ^ ((((bits >> 63) as u64) >> 1) as i64)) as u64) ^ (1 << 63)
}

/// An open-list entry: the [`order_key`] of its `f`, and its cell (its index, and its row, which
/// saves a division by the width per expansion).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Open {
    key: u64,
    index: u32,
    row: u32,
}

/// The open list: a radix heap (Ahuja, Mehlhorn, Orlin, Tarjan) on the [`order_key`] of `f`.
///
/// A* with a consistent heuristic takes its entries off in non-decreasing `f`, so every key
/// pushed is at least the last one popped; bucket `i > 0` holds the keys that first differ from
/// the last popped key at bit `i − 1`, bucket 0 the keys equal to it. A push appends to a bucket;
/// a pop takes from bucket 0, refilling it, when empty, from the lowest non-empty bucket (its
/// minimum becomes the last key and its entries move to lower buckets; those of cells closed
/// since they were pushed are dropped instead, see [`Self::pop`]). Every operation touches a few
/// contiguous vectors, where a binary heap of this size (hundreds of thousands of entries at
/// 2000 × 2000) missed the cache at each of its twenty levels.
///
/// Rounding can make a child's `f` a few ulps smaller than its parent's (`h` drops by exactly the
/// step's length in real numbers): such a key is raised to the last popped key, which only puts
/// it among the entries taken next, as a binary heap would also take it next. Entries of equal
/// key come off last in, first out: the ones pushed last are the deepest, so this breaks ties
/// towards the goal as the deeper-first rule did.
#[derive(Debug)]
struct OpenList {
    last: u64,
    buckets: [Vec<Open>; 65],
    /// Bit `i − 1` set: bucket `i > 0` holds entries (bucket 0 is looked at directly).
    filled: u64,
}

impl Default for OpenList {
    fn default() -> Self {
        Self {
            last: 0,
            buckets: std::array::from_fn(|_| Vec::new()),
            filled: 0,
        }
    }
}

impl OpenList {
    /// Empties the list, keeping its buckets' allocations.
    fn clear(&mut self) {
        for bucket in &mut self.buckets {
            bucket.clear();
        }
        self.last = 0;
        self.filled = 0;
    }

    fn bucket(&self, key: u64) -> usize {
        (u64::BITS - (key ^ self.last).leading_zeros()) as usize
    }

    fn push(&mut self, f: f64, index: u32, row: u32) {
        let key = order_key(f).max(self.last);
        self.put(Open { key, index, row });
    }

    fn put(&mut self, entry: Open) {
        let b = self.bucket(entry.key);
        if let Some(bucket) = self.buckets.get_mut(b) {
            bucket.push(entry);
            if b > 0 {
                self.filled |= 1 << (b - 1);
            }
        }
    }

    /// The entry of least key (of those pushed last among equal keys), but for entries of
    /// cells that are `closed` met on the way: an entry of a closed cell would come off only
    /// to be skipped, and is dropped instead of moved when its bucket is refilled (on the
    /// paper's grid half the entries are such, and each moved several times). The entries of
    /// open cells come off in the same order either way.
    fn pop(&mut self, closed: impl Fn(u32) -> bool) -> Option<Open> {
        loop {
            if let Some(entry) = self.buckets[0].pop() {
                return Some(entry);
            }
            // The lowest non-empty bucket: its least key of an open cell is the new last key,
            // and those entries all go to lower buckets (they now agree with it on every bit
            // above their first difference).
            if self.filled == 0 {
                return None;
            }
            let i = self.filled.trailing_zeros() as usize + 1;
            self.filled &= !(1 << (i - 1));
            let refill = self.buckets.get_mut(i)?;
            if refill.len() == 1 {
                // Its one entry would go to bucket 0 and straight off again.
                let entry = refill.pop()?;
                self.last = entry.key;
                return Some(entry);
            }
            let mut moving = std::mem::take(refill);
            moving.retain(|e| !closed(e.index));
            if let Some(least) = moving.iter().map(|e| e.key).min() {
                self.last = least;
                for &e in &moving {
                    self.put(e);
                }
            }
            // Keep the emptied vector's allocation for the next time this bucket fills.
            moving.clear();
            if let Some(bucket) = self.buckets.get_mut(i) {
                *bucket = moving;
            }
        }
    }
}

/// The cells from start to goal by the move into each cell (an index into [`NEIGHBOURS`]), and
/// the path's length.
fn trace_back(spec: &GridSpec, came_by: &[u8], start: Cell, goal: Cell) -> (Vec<Cell>, f64) {
    let res = spec.resolution_m();
    let mut cells = vec![goal];
    let mut at = goal;
    let mut length_m = 0.0;
    while at != start {
        let (dr, dc) = NEIGHBOURS[usize::from(came_by[spec.index(at)])];
        // The move came from a cell of the grid: these steps back never leave it.
        let from = (
            at.0.wrapping_add_signed(-isize::from(dr)),
            at.1.wrapping_add_signed(-isize::from(dc)),
        );
        length_m += if dr != 0 && dc != 0 {
            res * std::f64::consts::SQRT_2
        } else {
            res
        };
        cells.push(from);
        at = from;
    }
    cells.reverse();
    (cells, length_m)
}

// The moves N (row + 1), S, E (column + 1), W and the diagonals as indices into [`NEIGHBOURS`].
const MOVE_N: u8 = 6;
const MOVE_S: u8 = 1;
const MOVE_E: u8 = 4;
const MOVE_W: u8 = 3;
const MOVE_NE: u8 = 7;
const MOVE_NW: u8 = 5;
const MOVE_SE: u8 = 2;
const MOVE_SW: u8 = 0;

/// A* with the octile heuristic on per-cell costs (per metre, infinite where lethal).
///
/// The moves out of a cell are relaxed in the order N, S, E, W, then the diagonals (the order
/// entries enter the open list, on which ties depend); a diagonal also needs both cells it cuts
/// past to be passable, which keeps it on the grid.
fn astar(
    spec: &GridSpec,
    cost: &[f64],
    start: Cell,
    goal: Cell,
    escape: bool,
    workspace: &mut SearchWorkspace,
) -> Result<Plan, PlanError> {
    let res = spec.resolution_m();
    let diagonal = res * std::f64::consts::SQRT_2;
    let n = spec.len();
    let (w, h) = (spec.width(), spec.height());
    let heuristic = |r: usize, c: usize| {
        let dr = r.abs_diff(goal.0) as f64;
        let dc = c.abs_diff(goal.1) as f64;
        res * (dr.max(dc) + (std::f64::consts::SQRT_2 - 1.0) * dr.min(dc))
    };
    // `g` per cell, stored as its bits xor those of +inf, so that zero means "not reached" (a
    // fresh workspace's zeroed allocation: pages the search never reaches are never even
    // touched); a closed cell has its sign bit set, which makes every candidate compare as no
    // better than it, so one load decides both. The move into each cell is only read along the
    // path, where it is set.
    let SearchWorkspace {
        g_store,
        came_by,
        written,
        open,
    } = workspace.ready(n);
    let decode = |bits: u64| f64::from_bits(bits ^ INFINITY_BITS);
    let encode = |g: f64| g.to_bits() ^ INFINITY_BITS;
    let start_index = spec.index(start);
    let goal_index = spec.index(goal);
    g_store[start_index] = encode(0.0);
    written[start_index >> WRITTEN_SHIFT] = true;
    // Grids hold at most MAX_CELLS (25 million) cells: indices and rows fit in u32.
    open.push(
        heuristic(start.0, start.1),
        start_index as u32,
        start.0 as u32,
    );
    let mut expanded = 0usize;
    let mut reached = false;
    while let Some(entry) = open.pop(|index| {
        g_store
            .get(index as usize)
            .is_some_and(|&g| decode(g).is_sign_negative())
    }) {
        let index = entry.index as usize;
        let g_here = decode(g_store[index]);
        if g_here.is_sign_negative() {
            // Closed already (from an entry of lower f).
            continue;
        }
        // Its page is marked already: the cell was reached.
        g_store[index] = encode(-g_here);
        expanded += 1;
        if index == goal_index {
            reached = true;
            break;
        }
        let r = entry.row as usize;
        let c = index - r * w;
        // A lethal or off-grid target has infinite cost and is never relaxed (nor its wrapped
        // index used).
        // A macro rather than a closure: the closure was not inlined into its eight calls.
        macro_rules! relax {
            ($j:expr, $cost_j:expr, $nr:expr, $nc:expr, $step:expr, $by:expr) => {
                let (j, cost_j) = ($j, $cost_j);
                if cost_j.is_finite() {
                    let candidate = g_here + $step * cost_j;
                    // Closed cells hold a negative g (or -0.0): never improved on.
                    if candidate < decode(g_store[j]) {
                        let nr = $nr;
                        g_store[j] = encode(candidate);
                        written[j >> WRITTEN_SHIFT] = true;
                        came_by[j] = $by;
                        open.push(candidate + heuristic(nr, $nc), j as u32, nr as u32);
                    }
                }
            };
        }
        let [cost_n, cost_s, cost_e, cost_w] = side_costs(cost, index, (r, c), (w, h));
        let (up, down) = (index.wrapping_add(w), index.wrapping_sub(w));
        let (r_up, r_down) = (r + 1, r.wrapping_sub(1));
        let (c_east, c_west) = (c + 1, c.wrapping_sub(1));
        relax!(up, cost_n, r_up, c, res, MOVE_N);
        relax!(down, cost_s, r_down, c, res, MOVE_S);
        relax!(index + 1, cost_e, r, c_east, res, MOVE_E);
        relax!(index.wrapping_sub(1), cost_w, r, c_west, res, MOVE_W);
        let (north, south) = (cost_n.is_finite(), cost_s.is_finite());
        let (east, west) = (cost_e.is_finite(), cost_w.is_finite());
        if north && east {
            relax!(up + 1, cost[up + 1], r_up, c_east, diagonal, MOVE_NE);
        }
        if north && west {
            relax!(up - 1, cost[up - 1], r_up, c_west, diagonal, MOVE_NW);
        }
        if south && east {
            relax!(down + 1, cost[down + 1], r_down, c_east, diagonal, MOVE_SE);
        }
        if south && west {
            relax!(down - 1, cost[down - 1], r_down, c_west, diagonal, MOVE_SW);
        }
    }
    if !reached {
        return Err(PlanError::NoPath { start, goal });
    }
    let (cells, length_m) = trace_back(spec, came_by, start, goal);
    Ok(Plan {
        cells,
        cost: -decode(g_store[goal_index]),
        length_m,
        expanded,
        escape,
        escape_exit: None,
        escape_peak_w_m2: None,
        escape_rises: false,
    })
}

/// The costs of the four cells beside cell `index` (row `r`, column `c` of a `w × h` grid), N
/// (row + 1), S, E (column + 1), W: infinite off the grid.
// Inlined into the loop of every expansion, as the moves are.
#[allow(clippy::inline_always)]
#[inline(always)]
fn side_costs(
    cost: &[f64],
    index: usize,
    (r, c): (usize, usize),
    (w, h): (usize, usize),
) -> [f64; 4] {
    let at = |inside: bool, j: usize| if inside { cost[j] } else { f64::INFINITY };
    [
        at(r + 1 < h, index + w),
        at(r > 0, index.wrapping_sub(w)),
        at(c + 1 < w, index + 1),
        at(c > 0, index.wrapping_sub(1)),
    ]
}

/// The bits of `f64::INFINITY`, the `g` of a cell not reached.
const INFINITY_BITS: u64 = 0x7ff0_0000_0000_0000;

/// Cells of `g` per page of [`SearchWorkspace`]'s record of what a search wrote: 4 KiB of `g`.
const WRITTEN_SHIFT: u32 = 9;

/// What A* keeps from one plan to the next ([`CostMap::plan_in`]): each cell's `g` (8 bytes a
/// cell: 32 MB at 2000 × 2000) and the move into it (1 byte), the open list's buckets, and which
/// 4 KiB pages of `g` the last search wrote. A caller that plans again and again keeps one (the
/// planner node does), so that these pages are mapped by the kernel once: allocated afresh at
/// each plan, they may come back from the kernel a page fault per 4 KiB the search touches
/// (7,813 a plan corner to corner at 2000 × 2000). Between searches only the pages written are
/// zeroed again; a plan on a grid of another size starts from fresh vectors.
#[derive(Default)]
pub struct SearchWorkspace {
    g_store: Vec<u64>,
    came_by: Vec<u8>,
    /// Per page of `g_store`: written since it was last all zero.
    written: Vec<bool>,
    open: OpenList,
}

/// The vectors' sizes, not their millions of entries.
impl std::fmt::Debug for SearchWorkspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SearchWorkspace")
            .field("cells", &self.g_store.len())
            .field(
                "pages_written",
                &self.written.iter().filter(|&&w| w).count(),
            )
            .finish_non_exhaustive()
    }
}

impl SearchWorkspace {
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// The workspace for a search of a grid of `n` cells: `g_store` all zero, `written` all
    /// false, the open list empty.
    fn ready(&mut self, n: usize) -> &mut Self {
        if self.g_store.len() == n {
            for (page, written) in self.written.iter_mut().enumerate() {
                if std::mem::take(written) {
                    let start = page << WRITTEN_SHIFT;
                    let end = (start + (1 << WRITTEN_SHIFT)).min(n);
                    if let Some(g) = self.g_store.get_mut(start..end) {
                        g.fill(0);
                    }
                }
            }
        } else {
            // Zeroed allocations: pages never reached are never touched. `came_by` is only read
            // where this search writes it.
            self.g_store = vec![0; n];
            self.came_by = vec![0; n];
            self.written = vec![false; n.div_ceil(1 << WRITTEN_SHIFT)];
        }
        self.open.clear();
        self
    }
}
