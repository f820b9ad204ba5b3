//! The way out of a hazard (docs/method.md, "Escapes from a hazard"), for a robot whose cell is
//! lethal.
//!
//! An escape never enters a geometric obstacle (nor cuts a corner past one), and while it is in
//! the hazard it never moves to a cell of higher heat flux: it leaves downhill. Of the downhill
//! ways out it takes the one of the lowest peak flux (over the cells it enters), and of those
//! the shortest; the plan goes on from the first cell out of the hazard as any plan does.
//!
//! A robot can stand where no way out is downhill: between fires (the sum of their fluxes has
//! a minimum there), or in a pocket of walls. Then, and only then, the escape is the way out of
//! the lowest peak flux without that rule (then the shortest), and says so
//! ([`Escape::rises`]): standing still in the heat is never safer.
//!
//! Both searches run on the hazard the robot stands in (its lethal cells that are not
//! obstacles) and the cells just out of it: their cost is that region's size, not the map's.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::grid::{Cell, GridSpec};
use crate::plan::{NEIGHBOURS, neighbour};

/// What an escape needs to know besides the cost map: which lethal cells are geometric
/// obstacles (never entered), and the heat flux of every cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Hazard {
    obstacle: Vec<bool>,
    heat_flux_w_m2: Vec<f32>,
}

/// Why a [`Hazard`] was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HazardError {
    #[error("the obstacle grid has {got} cells, the map {want}")]
    ObstacleLength { got: usize, want: usize },
    #[error("the heat-flux grid has {got} cells, the map {want}")]
    FluxLength { got: usize, want: usize },
    #[error("heat flux at cell ({row}, {col}) is {value}, not a finite number ≥ 0")]
    BadFlux { row: usize, col: usize, value: f32 },
}

impl Hazard {
    /// The geometric obstacles (not inflated: the cells the robot's centre must never enter) and
    /// the heat flux, W/m², of the grid `spec`, row-major.
    pub fn new(
        spec: &GridSpec,
        obstacle: Vec<bool>,
        heat_flux_w_m2: Vec<f32>,
    ) -> Result<Self, HazardError> {
        let want = spec.len();
        if obstacle.len() != want {
            return Err(HazardError::ObstacleLength {
                got: obstacle.len(),
                want,
            });
        }
        if heat_flux_w_m2.len() != want {
            return Err(HazardError::FluxLength {
                got: heat_flux_w_m2.len(),
                want,
            });
        }
        if let Some(i) = heat_flux_w_m2
            .iter()
            .position(|q| !(q.is_finite() && *q >= 0.0))
        {
            let (row, col) = spec.cell(i);
            return Err(HazardError::BadFlux {
                row,
                col,
                value: heat_flux_w_m2[i],
            });
        }
        Ok(Self {
            obstacle,
            heat_flux_w_m2,
        })
    }

    /// Whether cell `i` is a geometric obstacle.
    #[must_use]
    pub fn is_obstacle(&self, i: usize) -> bool {
        self.obstacle.get(i).copied().unwrap_or(true)
    }

    /// The heat flux of cell `i`, W/m².
    #[must_use]
    pub fn heat_flux_w_m2(&self, i: usize) -> f64 {
        self.heat_flux_w_m2.get(i).map_or(0.0, |&q| f64::from(q))
    }
}

/// A way out of the hazard.
#[derive(Debug, Clone, PartialEq)]
pub struct Escape {
    /// From the start to the first cell out of the hazard, both included.
    pub cells: Vec<Cell>,
    /// Its length, m.
    pub length_m: f64,
    /// The highest heat flux of the cells it enters (the start excluded), W/m².
    pub peak_w_m2: f64,
    /// No way out was downhill: this one moves to a hotter cell somewhere in the hazard.
    pub rises: bool,
    /// Cells the two searches settled.
    pub settled: usize,
}

/// The escape from `start` (a lethal cell) on a grid whose lethal cells are `lethal`; `None`
/// when every way out of the hazard goes through an obstacle.
pub(crate) fn escape(
    spec: &GridSpec,
    lethal: impl Fn(usize) -> bool,
    hazard: &Hazard,
    start: Cell,
) -> Option<Escape> {
    let moves = Moves {
        spec,
        lethal: &lethal,
        hazard,
    };
    for downhill in [true, false] {
        let Some((peak, settled_peak)) = moves.lowest_peak(start, downhill) else {
            continue;
        };
        let (cells, length_m, settled) = moves.shortest_within(start, downhill, peak)?;
        return Some(Escape {
            cells,
            length_m,
            peak_w_m2: peak,
            rises: !downhill,
            settled: settled + settled_peak,
        });
    }
    None
}

/// The moves of an escape.
struct Moves<'a, L: Fn(usize) -> bool> {
    spec: &'a GridSpec,
    lethal: &'a L,
    hazard: &'a Hazard,
}

impl<L: Fn(usize) -> bool> Moves<'_, L> {
    /// Calls `f(cell, index, step_m)` for every move an escape may make out of `at` (a cell of
    /// the hazard): not into an obstacle, no corner cut past one, and, `downhill`, into a cell
    /// of the hazard only if it is no hotter than `at`.
    fn each(&self, at: Cell, downhill: bool, mut f: impl FnMut(Cell, usize, f64)) {
        let res = self.spec.resolution_m();
        let q_at = self.hazard.heat_flux_w_m2(self.spec.index(at));
        let free =
            |cell: Option<Cell>| cell.is_some_and(|c| !self.hazard.is_obstacle(self.spec.index(c)));
        for (dr, dc) in NEIGHBOURS {
            let Some(to) = neighbour(self.spec, at, dr, dc) else {
                continue;
            };
            let j = self.spec.index(to);
            if self.hazard.is_obstacle(j) {
                continue;
            }
            let diagonal = dr != 0 && dc != 0;
            if diagonal
                && !(free(neighbour(self.spec, at, dr, 0)) && free(neighbour(self.spec, at, 0, dc)))
            {
                continue;
            }
            if downhill && (self.lethal)(j) && self.hazard.heat_flux_w_m2(j) > q_at {
                continue;
            }
            let step = if diagonal {
                res * std::f64::consts::SQRT_2
            } else {
                res
            };
            f(to, j, step);
        }
    }

    /// The lowest peak flux over the ways out of the hazard from `start` (a bottleneck
    /// Dijkstra), and the cells it settled; `None` when no way out exists.
    fn lowest_peak(&self, start: Cell, downhill: bool) -> Option<(f64, usize)> {
        let mut best = vec![f64::INFINITY; self.spec.len()];
        let mut heap = BinaryHeap::new();
        let s = self.spec.index(start);
        best[s] = 0.0;
        heap.push(Reverse((Key(0.0), s)));
        let mut settled = 0;
        while let Some(Reverse((Key(peak), i))) = heap.pop() {
            if peak > best[i] {
                continue;
            }
            settled += 1;
            if i != s && !(self.lethal)(i) {
                return Some((peak, settled));
            }
            self.each(self.spec.cell(i), downhill, |_, j, _| {
                let through = peak.max(self.hazard.heat_flux_w_m2(j));
                if through < best[j] {
                    best[j] = through;
                    heap.push(Reverse((Key(through), j)));
                }
            });
        }
        None
    }

    /// The shortest way out of the hazard from `start` through cells no hotter than `peak`:
    /// its cells, its length and the cells settled.
    fn shortest_within(
        &self,
        start: Cell,
        downhill: bool,
        peak: f64,
    ) -> Option<(Vec<Cell>, f64, usize)> {
        let n = self.spec.len();
        let mut dist = vec![f64::INFINITY; n];
        let mut from = vec![usize::MAX; n];
        let mut heap = BinaryHeap::new();
        let s = self.spec.index(start);
        dist[s] = 0.0;
        heap.push(Reverse((Key(0.0), s)));
        let mut settled = 0;
        while let Some(Reverse((Key(d), i))) = heap.pop() {
            if d > dist[i] {
                continue;
            }
            settled += 1;
            if i != s && !(self.lethal)(i) {
                let mut cells = vec![self.spec.cell(i)];
                let mut at = i;
                while at != s {
                    at = *from.get(at)?;
                    cells.push(self.spec.cell(at));
                }
                cells.reverse();
                return Some((cells, d, settled));
            }
            self.each(self.spec.cell(i), downhill, |_, j, step| {
                if self.hazard.heat_flux_w_m2(j) > peak {
                    return;
                }
                let through = d + step;
                if through < dist[j] {
                    dist[j] = through;
                    from[j] = i;
                    heap.push(Reverse((Key(through), j)));
                }
            });
        }
        None
    }
}

/// An f64 ordered by `total_cmp` (the searches push no NaN), ties broken by the cell index.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Key(f64);

impl Eq for Key {}

impl PartialOrd for Key {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Key {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}
