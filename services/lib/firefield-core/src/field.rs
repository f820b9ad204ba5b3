//! The fire-aware occupancy grid of docs/method.md (the paper's Algorithm 1): height grid,
//! local ground, obstacles, line of sight, heat-flux field, blended occupancy, and the robot
//! footprint's obstacle inflation (docs/method.md, "The robot's body").

use nalgebra::Point3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::body;
use crate::fire::{Caution, Fire, FluxKernel};
use crate::footprint;
use crate::grid::{Cell, GridError, GridSpec};
use crate::ground::{self, GroundMode, LocalGround, Returns};
use crate::los;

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
    pub fn local_ground_m(&self, heights: &HeightGrid, robot_xy_m: (f64, f64)) -> Option<f64> {
        if let GroundMode::Local { .. } = self.ground {
            return LocalGround::compute(heights, self.ground_step_m)
                .at(heights.spec(), robot_xy_m);
        }
        let ground = heights.local_ground_m(robot_xy_m.0, robot_xy_m.1)?;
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

/// What happened to the points given to [`HeightGrid::insert`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct InsertStats {
    /// Points that fell inside the grid.
    pub n_inside: usize,
    /// Finite points outside the grid.
    pub n_outside: usize,
    /// Points with a NaN or infinite coordinate, dropped.
    pub n_invalid: usize,
}

impl InsertStats {
    /// The LiDAR point filter ([`lidar_cell`]) of `p` on `spec`, counted here: the row-major
    /// index of the point's cell, `None` for a point that is dropped.
    pub fn admit(&mut self, spec: &GridSpec, p: &Point3<f64>) -> Option<usize> {
        match lidar_cell(spec, p) {
            Ok(i) => {
                self.n_inside += 1;
                Some(i)
            }
            Err(DroppedPoint::Invalid) => {
                self.n_invalid += 1;
                None
            }
            Err(DroppedPoint::Outside) => {
                self.n_outside += 1;
                None
            }
        }
    }
}

impl std::ops::AddAssign for InsertStats {
    fn add_assign(&mut self, rhs: Self) {
        self.n_inside += rhs.n_inside;
        self.n_outside += rhs.n_outside;
        self.n_invalid += rhs.n_invalid;
    }
}

/// Why a LiDAR point is not put into a height grid ([`lidar_cell`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DroppedPoint {
    /// A NaN or infinite coordinate (`z` too).
    #[error("the point has a coordinate that is not finite")]
    Invalid,
    /// A finite point outside the grid.
    #[error("the point lies outside the grid")]
    Outside,
}

/// The LiDAR point filter of every height-grid insertion ([`HeightGrid::insert`],
/// [`HeightGrid::insert_changed`] and the field node's scans): the row-major index of the cell
/// of `p` (map frame) in `spec`, or why the point is dropped: a NaN or infinite coordinate
/// first, then a finite point outside the grid ([`GridSpec::cell_of`]).
pub fn lidar_cell(spec: &GridSpec, p: &Point3<f64>) -> Result<usize, DroppedPoint> {
    if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
        return Err(DroppedPoint::Invalid);
    }
    let cell = spec.cell_of(p.x, p.y).ok_or(DroppedPoint::Outside)?;
    Ok(spec.index(cell))
}

/// The maximum height seen in every cell, `-inf` where nothing was observed; and, when it keeps
/// them, each cell's returns ([`Returns`]) that [`GroundMode::Local`] judges.
#[derive(Debug, Clone, PartialEq)]
pub struct HeightGrid {
    spec: GridSpec,
    height_m: Vec<f32>,
    /// Each cell's returns (`None`: the paper's grid, maximum heights only).
    returns: Option<Returns>,
}

impl HeightGrid {
    #[must_use]
    pub fn new(spec: GridSpec) -> Self {
        Self {
            spec,
            height_m: vec![f32::NEG_INFINITY; spec.len()],
            returns: None,
        }
    }

    /// A grid that keeps each cell's returns too (16 more bytes a cell), for
    /// [`GroundMode::Local`]: its floor under a ceiling, free-space clearing.
    #[must_use]
    pub fn with_returns(spec: GridSpec) -> Self {
        Self {
            returns: Some(Returns::new(spec.len())),
            ..Self::new(spec)
        }
    }

    /// Starts keeping returns (a grid that keeps them already is left as it is): each observed
    /// cell starts with one return at its maximum height, all a paper grid knows.
    pub fn keep_returns(&mut self) {
        if self.returns.is_none() {
            self.returns = Some(Returns::from_heights(&self.height_m));
        }
    }

    /// Each cell's returns, if the grid keeps them.
    #[must_use]
    pub fn returns(&self) -> Option<&Returns> {
        self.returns.as_ref()
    }

    #[must_use]
    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    /// The heights, row-major.
    #[must_use]
    pub fn heights_m(&self) -> &[f32] {
        &self.height_m
    }

    /// Raises each point's cell to the point's height (map frame); the points [`lidar_cell`]
    /// drops are only counted.
    pub fn insert<'a>(&mut self, points: impl IntoIterator<Item = &'a Point3<f64>>) -> InsertStats {
        let mut stats = InsertStats::default();
        for p in points {
            let Some(i) = stats.admit(&self.spec, p) else {
                continue;
            };
            let h = &mut self.height_m[i];
            *h = h.max(p.z as f32);
            if let Some(returns) = self.returns.as_mut() {
                returns.add(i, p.z);
            }
        }
        stats
    }

    /// A scan from a sensor at `origin` (map frame): free-space clearing of the kept returns
    /// along each beam ([`ground`]: a beam between 5 cm and `max_obstacle_height_m` above a
    /// cell's floor drops the cell's returns but its floor), then [`Self::insert_changed`] of
    /// the points. Returns the cells whose height or returns changed (sorted, each once). The
    /// maximum heights, the paper's, never go down; a grid that keeps no returns clears nothing.
    pub fn insert_scan_from<'a>(
        &mut self,
        origin: Point3<f64>,
        points: impl IntoIterator<Item = &'a Point3<f64>> + Clone,
        max_obstacle_height_m: f64,
    ) -> (InsertStats, Vec<usize>) {
        let mut cleared = Vec::new();
        if let Some(returns) = self.returns.as_mut() {
            ground::clear_beams(
                &self.spec,
                returns,
                origin,
                points.clone(),
                max_obstacle_height_m,
                &mut cleared,
            );
        }
        if cleared.is_empty() {
            return self.insert_changed(points);
        }
        // Clearing never lowers a maximum height; the heights before the scan's returns.
        cleared.sort_unstable_by_key(|&(i, _)| i);
        let heights_before: Vec<u32> = cleared
            .iter()
            .map(|&(i, _)| self.height_m.get(i).map_or(0, |h| h.to_bits()))
            .collect();
        let (stats, changed) = self.insert_changed(points);
        // A cell cleared and seen again as it was (a wall sampled by this scan too, behind the
        // beams that grazed it) has not changed: only the net changes are reported.
        let returns = self.returns.as_ref();
        let unchanged = |k: usize| {
            let (i, before) = &cleared[k];
            returns.and_then(|r| r.slot(*i)) == Some(before)
                && self.height_m.get(*i).map(|h| h.to_bits()) == heights_before.get(k).copied()
        };
        let mut net: Vec<usize> = changed
            .into_iter()
            .filter(|i| {
                cleared
                    .binary_search_by_key(i, |&(j, _)| j)
                    .map_or(true, |k| !unchanged(k))
            })
            .collect();
        net.extend(
            (0..cleared.len())
                .filter(|&k| !unchanged(k))
                .map(|k| cleared[k].0),
        );
        net.sort_unstable();
        net.dedup();
        (stats, net)
    }

    /// [`Self::insert`], and the cells whose height it raised or whose kept returns it changed
    /// (row-major indices, sorted, each once): what an incremental field needs to look at again.
    pub fn insert_changed<'a>(
        &mut self,
        points: impl IntoIterator<Item = &'a Point3<f64>>,
    ) -> (InsertStats, Vec<usize>) {
        let mut stats = InsertStats::default();
        let mut changed = Vec::new();
        for p in points {
            let Some(i) = stats.admit(&self.spec, p) else {
                continue;
            };
            let Some(h) = self.height_m.get_mut(i) else {
                continue;
            };
            let z = p.z as f32;
            // `max` as `insert` takes it: a NaN height is replaced, never kept.
            let raised = h.max(z);
            let mut change = raised.to_bits() != h.to_bits();
            *h = raised;
            if let Some(returns) = self.returns.as_mut() {
                change |= returns.add(i, p.z);
            }
            if change {
                changed.push(i);
            }
        }
        changed.sort_unstable();
        changed.dedup();
        (stats, changed)
    }

    /// Number of cells that have been observed.
    #[must_use]
    pub fn n_observed(&self) -> usize {
        self.height_m.iter().filter(|h| h.is_finite()).count()
    }

    /// The local ground: the 20th percentile (linear interpolation, NumPy's default) of the
    /// observed cell heights whose cell centres lie within 10 m of the robot; `None` when no
    /// observed cell is that close.
    #[must_use]
    pub fn local_ground_m(&self, robot_x_m: f64, robot_y_m: f64) -> Option<f64> {
        let r2 = GROUND_RADIUS_M * GROUND_RADIUS_M;
        let spec = &self.spec;
        // Only the rows and columns around the robot can hold a cell centre within the radius
        // (one cell of margin each side; the distance test below decides).
        let span = |robot: f64, origin: f64, n: usize| {
            let res = spec.resolution_m();
            let lo = ((robot - GROUND_RADIUS_M - origin) / res).floor() - 1.0;
            let hi = ((robot + GROUND_RADIUS_M - origin) / res).ceil() + 1.0;
            // NaN (a robot position that is not finite) gives an empty range.
            let lo = if lo > 0.0 {
                lo.min(n as f64) as usize
            } else {
                0
            };
            let hi = if hi > 0.0 {
                hi.min(n as f64) as usize
            } else {
                0
            };
            lo..hi.max(lo)
        };
        let rows = span(robot_y_m, spec.origin_y_m(), spec.height());
        let cols = span(robot_x_m, spec.origin_x_m(), spec.width());
        let mut local: Vec<f64> = Vec::new();
        for row in rows {
            let Some(heights) = self
                .height_m
                .get(row * spec.width() + cols.start..row * spec.width() + cols.end)
            else {
                continue;
            };
            for (col, h) in cols.clone().zip(heights) {
                if !h.is_finite() {
                    continue;
                }
                let (x, y) = spec.centre((row, col));
                let (dx, dy) = (x - robot_x_m, y - robot_y_m);
                if dx * dx + dy * dy <= r2 {
                    local.push(f64::from(*h));
                }
            }
        }
        percentile_linear(&mut local, GROUND_PERCENTILE)
    }

    /// Cells whose height exceeds the ground by more than `h_robot_m`.
    #[must_use]
    pub fn obstacles(&self, ground_m: Option<f64>, h_robot_m: f64) -> Vec<bool> {
        let mut obstacle = Vec::new();
        self.obstacles_into(ground_m, h_robot_m, &mut obstacle);
        obstacle
    }

    /// [`Self::obstacles`] into `obstacle`, whose allocation is reused.
    pub fn obstacles_into(&self, ground_m: Option<f64>, h_robot_m: f64, obstacle: &mut Vec<bool>) {
        const BLOCK: usize = 1 << 14;
        fit(obstacle, self.spec.len(), false);
        let Some(least) = ground_m.and_then(|g| least_obstacle_m(g, h_robot_m)) else {
            obstacle.fill(false);
            return;
        };
        // In blocks of plain loops that vectorise (a parallel iterator per cell cost four times
        // as much on one thread), the blocks on several threads. `h >= least` is
        // `f64::from(h) - g > h_robot_m` for every height (see `least_obstacle_m`), compared in
        // f32: twice the cells per instruction.
        let mark = |(out, heights): (&mut [bool], &[f32])| {
            for (o, &h) in out.iter_mut().zip(heights) {
                *o = h >= least;
            }
        };
        if self.spec.len() >= los::PARALLEL_MIN_CELLS {
            obstacle
                .par_chunks_mut(BLOCK)
                .zip(self.height_m.par_chunks(BLOCK))
                .for_each(mark);
        } else {
            mark((obstacle, &self.height_m));
        }
    }
}

/// The least f32 height `h` with `f64::from(h) - ground_m > h_robot_m`, `None` when there is
/// none. The test is monotonic in `h` (rounding is), so for every height that is not NaN it is
/// `h >= least`; a NaN height passes neither (and -0.0 and +0.0 pass alike).
fn least_obstacle_m(ground_m: f64, h_robot_m: f64) -> Option<f32> {
    let passes = |h: f32| f64::from(h) - ground_m > h_robot_m;
    // The f32 values other than NaN in order, as integers: -(bits of |x|) below zero.
    let value = |key: i64| {
        let magnitude = key.unsigned_abs() as u32;
        f32::from_bits(if key < 0 {
            magnitude | 0x8000_0000
        } else {
            magnitude
        })
    };
    let infinity = i64::from(f32::INFINITY.to_bits());
    let (mut lo, mut hi) = (-infinity, infinity);
    if !passes(value(hi)) {
        return None;
    }
    // The least key that passes lies in [lo, hi].
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if passes(value(mid)) {
            hi = mid;
        } else {
            lo = mid + 1;
        }
    }
    Some(value(hi))
}

/// Makes `buffer` hold `len` values, keeping its allocation: a buffer of another length is
/// refilled with `value`, one of the right length is left as it is (for callers that overwrite
/// every value).
fn fit<T: Clone>(buffer: &mut Vec<T>, len: usize, value: T) {
    if buffer.len() != len {
        buffer.clear();
        buffer.resize(len, value);
    }
}

/// The `q`-th percentile of `values` with linear interpolation between order statistics (NumPy's
/// default method); reorders `values`. `None` for an empty slice.
#[must_use]
pub fn percentile_linear(values: &mut [f64], q: f64) -> Option<f64> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let rank = (q / 100.0).clamp(0.0, 1.0) * (n - 1) as f64;
    let lo = rank.floor() as usize;
    let frac = rank - lo as f64;
    let (_, &mut lo_value, upper) = values.select_nth_unstable_by(lo, f64::total_cmp);
    if frac == 0.0 || upper.is_empty() {
        return Some(lo_value);
    }
    // The next order statistic is the minimum of the part above `lo`.
    let hi_value = upper.iter().copied().fold(f64::INFINITY, f64::min);
    // NumPy's lerp, written as it computes it so the results agree to the last bit.
    let diff = hi_value - lo_value;
    Some(if frac >= 0.5 {
        hi_value - diff * (1.0 - frac)
    } else {
        lo_value + diff * frac
    })
}

/// Marks every cell whose centre lies within `radius_m` of an obstacle cell's centre (exact
/// Euclidean distance transform, linear in the number of cells).
#[must_use]
pub fn inflate(spec: &GridSpec, obstacle: &[bool], radius_m: f64) -> Vec<bool> {
    let mut inflated = Vec::new();
    inflate_into(spec, obstacle, radius_m, &mut inflated);
    inflated
}

/// [`inflate`] into `inflated`, whose allocation is reused.
pub fn inflate_into(spec: &GridSpec, obstacle: &[bool], radius_m: f64, inflated: &mut Vec<bool>) {
    inflated.clear();
    if !(radius_m > 0.0) {
        inflated.extend_from_slice(obstacle);
        return;
    }
    let r_cells2 = (radius_m / spec.resolution_m()).powi(2) * (1.0 + 1e-9);
    inflated.reserve(spec.len());
    squared_distance_rows(spec, obstacle, |d2| {
        inflated.extend(d2.iter().map(|&d2| d2 <= r_cells2));
    });
}

/// Squared Euclidean distance, in cells², from every cell to the nearest `true` cell
/// (Felzenszwalb & Huttenlocher's separable transform); `f64::INFINITY` when there is none.
#[must_use]
pub fn squared_distance_cells(spec: &GridSpec, mask: &[bool]) -> Vec<f64> {
    let mut result = Vec::with_capacity(spec.len());
    squared_distance_rows(spec, mask, |d2| result.extend_from_slice(d2));
    result
}

/// [`squared_distance_cells`] handed to `each_row` one row at a time, in order.
fn squared_distance_rows(spec: &GridSpec, mask: &[bool], mut each_row: impl FnMut(&[f64])) {
    let (w, h) = (spec.width(), spec.height());
    // Pass 1, along each column: distance to the nearest marked cell in that column.
    let mut column = vec![f64::INFINITY; w * h];
    let mut f = vec![0.0; h.max(w)];
    let mut out = vec![0.0; h.max(w)];
    let mut scratch = Scratch::new(h.max(w));
    for col in 0..w {
        for row in 0..h {
            f[row] = if mask[row * w + col] {
                0.0
            } else {
                f64::INFINITY
            };
        }
        scratch.transform(&f[..h], &mut out[..h]);
        for row in 0..h {
            column[row * w + col] = out[row];
        }
    }
    // Pass 2, along each row.
    for row in 0..h {
        scratch.transform(&column[row * w..(row + 1) * w], &mut out[..w]);
        each_row(&out[..w]);
    }
}

/// Buffers of the 1D lower-envelope transform.
struct Scratch {
    v: Vec<usize>,
    z: Vec<f64>,
}

impl Scratch {
    fn new(n: usize) -> Self {
        Self {
            v: vec![0; n],
            z: vec![0.0; n + 1],
        }
    }

    /// `out[q] = min_p (q − p)² + f[p]`, with `f[p] = ∞` for unmarked cells.
    fn transform(&mut self, f: &[f64], out: &mut [f64]) {
        let n = f.len();
        // Only finite samples take part in the envelope.
        let mut k: isize = -1;
        for q in 0..n {
            if !f[q].is_finite() {
                continue;
            }
            let fq = f[q] + (q * q) as f64;
            loop {
                if k < 0 {
                    k = 0;
                    self.v[0] = q;
                    self.z[0] = f64::NEG_INFINITY;
                    self.z[1] = f64::INFINITY;
                    break;
                }
                let p = self.v[k as usize];
                let fp = f[p] + (p * p) as f64;
                let s = (fq - fp) / (2.0 * (q as f64 - p as f64));
                if s <= self.z[k as usize] {
                    k -= 1;
                    continue;
                }
                k += 1;
                self.v[k as usize] = q;
                self.z[k as usize] = s;
                self.z[k as usize + 1] = f64::INFINITY;
                break;
            }
        }
        if k < 0 {
            out.fill(f64::INFINITY);
            return;
        }
        let mut j = 0usize;
        for (q, o) in out.iter_mut().enumerate() {
            while self.z[j + 1] < q as f64 {
                j += 1;
            }
            let p = self.v[j];
            let d = q as f64 - p as f64;
            *o = d * d + f[p];
        }
    }
}

/// How line of sight between a fire and a cell is decided.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LineOfSight {
    /// The paper's: one Bresenham line from the fire's cell to every cell; blocked when an
    /// obstacle cell lies strictly between the two. The definition; its cost grows with the
    /// cells times the map's width behind walls.
    #[default]
    Bresenham,
    /// The same decision as `Bresenham`, made by exact shadow casting ([`los::Occluders`]):
    /// linear in the cells, for large maps. Equal to `Bresenham` on every cell (tested against
    /// it on walled maps, random clutter and a 2000 × 2000 map).
    Linear,
    /// No occlusion at all (every cell sees every fire).
    None,
}

/// How one fire's line of sight is looked up, per cell.
enum Sight<'a> {
    /// Every cell sees the fire.
    All,
    /// Bresenham, per cell.
    Rays(los::Rays<'a>),
    /// Precomputed, row-major.
    Mask(Vec<bool>),
}

/// The heat-flux field of several fires: per cell, the sum of `q(r)` over the fires it sees,
/// `r` the 2D distance from the cell centre to the fire centre ([`FluxKernel`]). Also returns the
/// cells inside any fire's hemisphere (lethal whatever the threshold). The obstacles of a fire's
/// own footprint do not shade that fire ([`footprint`]).
///
/// Grids of at least [`los::PARALLEL_MIN_CELLS`] cells are computed row-parallel; every cell
/// is computed by the same arithmetic in the same order (the kernel's, fires summed in their
/// order), so the result is the same bit for bit.
#[must_use]
pub fn heat_flux(
    spec: &GridSpec,
    obstacle: &[bool],
    fires: &[Fire],
    mode: LineOfSight,
) -> (Vec<f32>, Vec<bool>) {
    let (w, h) = (spec.width(), spec.height());
    let parallel = spec.len() >= los::PARALLEL_MIN_CELLS;
    let occluders = (mode == LineOfSight::Linear).then(|| los::Occluders::new(spec, obstacle));
    // Each fire's obstacles, its own footprint cleared (a burning object does not shade itself).
    let seen: Vec<std::borrow::Cow<[bool]>> = match mode {
        LineOfSight::Bresenham => fires
            .iter()
            .map(|fire| footprint::obstacles_seen_by(spec, obstacle, fire))
            .collect(),
        LineOfSight::Linear | LineOfSight::None => Vec::new(),
    };
    let sight_of = |(k, fire): (usize, &Fire)| match (mode, &occluders) {
        (LineOfSight::Bresenham, _) => {
            let obstacle = seen.get(k).map_or(obstacle, |seen| &**seen);
            Sight::Rays(los::Rays::new(spec, obstacle, (fire.x_m, fire.y_m)))
        }
        (LineOfSight::Linear, Some(occluders)) => {
            let mut visible = Vec::new();
            footprint::visibility_into(spec, obstacle, occluders, fire, &mut visible);
            Sight::Mask(visible)
        }
        (LineOfSight::Linear | LineOfSight::None, _) => Sight::All,
    };
    let sights: Vec<Sight> = if parallel && fires.len() > 1 {
        fires.par_iter().enumerate().map(sight_of).collect()
    } else {
        fires.iter().enumerate().map(sight_of).collect()
    };
    let kernels: Vec<FluxKernel> = fires.iter().map(Fire::flux_kernel).collect();
    // Cell-centre abscissae, as `spec.centre` computes them.
    let xs: Vec<f64> = (0..w).map(|col| spec.centre((0, col)).0).collect();
    let row_pass = |row: usize, flux: &mut [f32], inside: &mut [bool], sum: &mut Vec<f64>| {
        sum.clear();
        sum.resize(w, 0.0);
        let (_, y) = spec.centre((row, 0));
        for (kernel, sight) in kernels.iter().zip(&sights) {
            let cells = sum.iter_mut().zip(&xs).zip(inside.iter_mut());
            // Branch-free, so that it vectorises; adding +0.0 leaves a sum (never -0.0, as it
            // starts at +0.0) unchanged, so this is `if visible { sum += q }` bit for bit.
            let add = |visible: bool, ((sum, &x), inside): ((&mut f64, &f64), &mut bool)| {
                let d2 = kernel.d2_m2(x, y);
                *inside |= kernel.is_inside(d2);
                let q = kernel.at_d2_w_m2(d2);
                *sum += if visible { q } else { 0.0 };
            };
            match sight {
                Sight::All => cells.for_each(|cell| add(true, cell)),
                Sight::Mask(mask) => {
                    let row_mask = mask.get(row * w..(row + 1) * w).unwrap_or(&[]);
                    cells
                        .zip(row_mask)
                        .for_each(|(cell, &visible)| add(visible, cell));
                }
                Sight::Rays(rays) => cells
                    .enumerate()
                    .for_each(|(col, cell)| add(rays.clear((row, col)), cell)),
            }
        }
        for (q, &sum) in flux.iter_mut().zip(sum.iter()) {
            *q = sum as f32;
        }
    };
    let mut flux = vec![0.0f32; spec.len()];
    let mut inside = vec![false; spec.len()];
    if parallel {
        flux.par_chunks_mut(w)
            .zip(inside.par_chunks_mut(w))
            .enumerate()
            .for_each_init(Vec::new, |sum, (row, (flux, inside))| {
                row_pass(row, flux, inside, sum);
            });
    } else {
        let mut sum = Vec::new();
        for (row, (flux, inside)) in flux.chunks_mut(w).zip(inside.chunks_mut(w)).enumerate() {
            row_pass(row, flux, inside, &mut sum);
        }
    }
    debug_assert_eq!(flux.len(), w * h);
    (flux, inside)
}

/// The heat flux, the inside of the fires and the blended occupancy of every cell in one
/// row-parallel pass into `field` (its buffers reused), from its spec, fires, parameters and
/// inflated obstacles and each fire's visibility mask (`None`: seen from everywhere): equal,
/// bit for bit, to [`heat_flux`] with those masks followed by [`blend_occupancy`] on `inflated`;
/// then the heat's inflation by the robot radius ([`Field::inflate_heat`]).
pub(crate) fn flux_and_occupancy_into(field: &mut Field, masks: &[Option<&[bool]>]) {
    flux_and_blend_into(field, masks);
    field.inflate_heat();
}

fn flux_and_blend_into(field: &mut Field, masks: &[Option<&[bool]>]) {
    let Field {
        spec,
        params,
        inflated,
        heat_flux_w_m2: flux,
        inside_fire: inside,
        occupancy,
        fires,
        ..
    } = field;
    let (spec, fires, inflated) = (&*spec, fires.as_slice(), inflated.as_slice());
    let q_danger_w_m2 = params.q_danger_w_m2();
    let w = spec.width();
    let xs: Vec<f64> = (0..w).map(|col| spec.centre((0, col)).0).collect();
    // Every value is written below.
    fit(flux, spec.len(), 0.0);
    fit(inside, spec.len(), false);
    fit(occupancy, spec.len(), 0.0);
    let q_danger_f32 = blend_in_f32(spec, fires, q_danger_w_m2);
    let row_pass = |row: usize, out: (&mut [f32], &mut [bool], &mut [f32]), sum: &mut Vec<f64>| {
        let (flux, inside, occupancy) = out;
        flux_row(spec, &xs, fires, masks, row, sum, inside);
        let blocked = inflated.get(row * w..(row + 1) * w).unwrap_or(&[]);
        let cells = flux
            .iter_mut()
            .zip(occupancy.iter_mut())
            .zip(sum.iter())
            .zip(blocked)
            .zip(inside.iter());
        // Computed for every cell, then selected: branch-free, so that the divisions
        // vectorise (the same value where it is taken).
        match q_danger_f32 {
            Some(q_danger) => {
                for ((((q, o), &s), &b), &i) in cells {
                    *q = s as f32;
                    let heat = (*q / q_danger).min(1.0);
                    *o = if b | i { 1.0 } else { heat };
                }
            }
            None => {
                for ((((q, o), &s), &b), &i) in cells {
                    *q = s as f32;
                    let heat = (f64::from(*q) / q_danger_w_m2).min(1.0) as f32;
                    *o = if b | i { 1.0 } else { heat };
                }
            }
        }
    };
    if spec.len() >= los::PARALLEL_MIN_CELLS {
        flux.par_chunks_mut(w)
            .zip(inside.par_chunks_mut(w))
            .zip(occupancy.par_chunks_mut(w))
            .enumerate()
            .for_each_init(Vec::new, |sum, (row, ((f, i), o))| {
                row_pass(row, (f, i, o), sum);
            });
    } else {
        let mut sum = Vec::new();
        for (row, ((f, i), o)) in flux
            .chunks_mut(w)
            .zip(inside.chunks_mut(w))
            .zip(occupancy.chunks_mut(w))
            .enumerate()
        {
            row_pass(row, (f, i, o), &mut sum);
        }
    }
}

/// `q_danger_w_m2` as an f32 when the blend `(f64::from(q) / q_danger).min(1.0) as f32` may be
/// computed as `(q / q_danger).min(1.0)` in f32 with the same bits for every flux `q` of this
/// map: `q_danger` is an f32 value and no quotient is subnormal (each flux is 0 or at least the
/// faintest fire's at the farthest cell). Then the f64 quotient rounded to f32 is the f32
/// quotient (double rounding is innocuous for a division when the wider format has at least
/// twice the bits of the narrower, 53 ≥ 2 · 24: Figueroa, "When is double rounding
/// innocuous?", 1995), and rounding commutes with `min(1.0)`. Half the divisions' time.
fn blend_in_f32(spec: &GridSpec, fires: &[Fire], q_danger_w_m2: f64) -> Option<f32> {
    let q_danger = q_danger_w_m2 as f32;
    // The same value, exactly (not within a tolerance).
    let exact = f64::from(q_danger).to_bits() == q_danger_w_m2.to_bits();
    if !(exact && q_danger_w_m2 >= 1e-30 && q_danger.is_finite()) {
        return None;
    }
    // The map's extent, one cell beyond every centre.
    let res = spec.resolution_m();
    let (x0, y0) = (spec.origin_x_m() - res, spec.origin_y_m() - res);
    let x1 = spec.origin_x_m() + (spec.width() as f64 + 1.0) * res;
    let y1 = spec.origin_y_m() + (spec.height() as f64 + 1.0) * res;
    let faintest = fires
        .iter()
        .map(|fire| {
            let kernel = fire.flux_kernel();
            let dx = (fire.x_m - x0).abs().max((fire.x_m - x1).abs());
            let dy = (fire.y_m - y0).abs().max((fire.y_m - y1).abs());
            // Twice the largest d², against rounding, and never below the hemisphere's r² (so
            // the kernel's own clamp leaves it as it is).
            kernel.at_d2_w_m2(2.0 * kernel.clamped_d2_m2(dx * dx + dy * dy))
        })
        .fold(f64::INFINITY, f64::min);
    // Quotients of 2^-100 and more are normal f32 values with room to spare.
    (faintest.is_finite() && faintest / q_danger_w_m2 >= 2f64.powi(-100) || fires.is_empty())
        .then_some(q_danger)
}

/// The f64 heat-flux sums of one row into `sum` (each fire's [`FluxKernel`], fires in order, as
/// [`heat_flux`] adds them) and the row's inside-a-fire flags into `inside`, which only a fire's
/// bounding box can set.
fn flux_row(
    spec: &GridSpec,
    xs: &[f64],
    fires: &[Fire],
    masks: &[Option<&[bool]>],
    row: usize,
    sum: &mut Vec<f64>,
    inside: &mut [bool],
) {
    let w = spec.width();
    sum.clear();
    sum.resize(w, 0.0);
    inside.fill(false);
    let (_, y) = spec.centre((row, 0));
    for (k, fire) in fires.iter().enumerate() {
        let kernel = fire.flux_kernel();
        let q = |x: f64| kernel.at_w_m2(x, y);
        match masks.get(k).copied().flatten() {
            None => {
                for (s, &x) in sum.iter_mut().zip(xs) {
                    *s += q(x);
                }
            }
            Some(mask) => {
                const CHUNK: usize = 32;
                let row_mask = mask.get(row * w..(row + 1) * w).unwrap_or(&[]);
                let chunks = sum
                    .chunks_mut(CHUNK)
                    .zip(xs.chunks(CHUNK))
                    .zip(row_mask.chunks(CHUNK));
                for ((sum, xs), row_mask) in chunks {
                    // Adding +0.0 leaves a sum (never -0.0) unchanged: a stretch that does not
                    // see the fire is skipped, the others are summed branch-free.
                    if !row_mask.iter().fold(false, |any, &visible| any | visible) {
                        continue;
                    }
                    for ((s, &x), &visible) in sum.iter_mut().zip(xs).zip(row_mask) {
                        let q = q(x);
                        *s += if visible { q } else { 0.0 };
                    }
                }
            }
        }
        // Inside the hemisphere: only where |dy| < r and |dx| < r (then d2 ≥ r2 otherwise,
        // rounding being monotonic), one cell of margin for the column bounds.
        if (y - fire.y_m).abs() < fire.radius_m {
            let res = spec.resolution_m();
            let lo = ((fire.x_m - fire.radius_m - spec.origin_x_m()) / res).floor() - 1.0;
            let hi = ((fire.x_m + fire.radius_m - spec.origin_x_m()) / res).ceil() + 1.0;
            let lo = lo.clamp(0.0, w as f64) as usize;
            let hi = hi.clamp(0.0, w as f64) as usize;
            for col in lo..hi {
                if let (Some(&x), Some(cell)) = (xs.get(col), inside.get_mut(col)) {
                    *cell |= kernel.is_inside(kernel.d2_m2(x, y));
                }
            }
        }
    }
}

/// The blended occupancy `O = max(O_geom, min(T / q_danger, 1))`, with geometric obstacles
/// (already inflated) and the inside of every fire at 1.
#[must_use]
pub fn blend_occupancy(
    obstacle: &[bool],
    heat_flux_w_m2: &[f32],
    inside_fire: &[bool],
    q_danger_w_m2: f64,
) -> Vec<f32> {
    let blend = |((&obstacle, &q), &inside): ((&bool, &f32), &bool)| {
        if obstacle || inside {
            1.0
        } else {
            (f64::from(q) / q_danger_w_m2).min(1.0) as f32
        }
    };
    if obstacle.len() >= los::PARALLEL_MIN_CELLS {
        obstacle
            .par_iter()
            .zip(heat_flux_w_m2)
            .zip(inside_fire)
            .map(blend)
            .collect()
    } else {
        obstacle
            .iter()
            .zip(heat_flux_w_m2)
            .zip(inside_fire)
            .map(blend)
            .collect()
    }
}

/// The occluders of `obstacle` and every fire's visibility mask for `mode` (`Linear` and
/// `Bresenham` decide the same; `None` gives no masks), fires on two threads on large grids.
///
/// The masks go into `masks`, one per fire, reusing the allocations already there.
pub(crate) fn visibility_masks_into(
    spec: &GridSpec,
    obstacle: &[bool],
    fires: &[Fire],
    mode: LineOfSight,
    masks: &mut Vec<Option<Vec<bool>>>,
) -> Option<los::Occluders> {
    masks.resize_with(fires.len(), || None);
    if mode == LineOfSight::None {
        masks.fill(None);
        return None;
    }
    let occluders = los::Occluders::new(spec, obstacle);
    let sight = |(fire, mask): (&Fire, &mut Option<Vec<bool>>)| {
        let mask = mask.get_or_insert_with(Vec::new);
        footprint::visibility_into(spec, obstacle, &occluders, fire, mask);
    };
    if spec.len() >= los::PARALLEL_MIN_CELLS && fires.len() > 1 {
        fires.par_iter().zip(masks.par_iter_mut()).for_each(sight);
    } else {
        fires.iter().zip(masks.iter_mut()).for_each(sight);
    }
    Some(occluders)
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
        robot_xy_m: (f64, f64),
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
        robot_xy_m: (f64, f64),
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
    pub(crate) fn geometry_into(&mut self, heights: &HeightGrid, robot_xy_m: (f64, f64)) {
        self.geometry_with_into(heights, robot_xy_m, None);
    }

    /// [`Self::geometry_into`] with the local ground already computed (`local`; in local mode,
    /// computed here when `None`; ignored in the paper's).
    pub(crate) fn geometry_with_into(
        &mut self,
        heights: &HeightGrid,
        robot_xy_m: (f64, f64),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_matches_numpy_linear() {
        // np.percentile([1, 2, 3, 4, 10], 20) = 1.8; np.percentile([5], 20) = 5.
        assert!(
            (percentile_linear(&mut [10.0, 2.0, 4.0, 1.0, 3.0], 20.0).unwrap() - 1.8).abs() < 1e-12
        );
        assert_eq!(percentile_linear(&mut [5.0], 20.0), Some(5.0));
        assert_eq!(percentile_linear(&mut [], 20.0), None);
        // np.percentile(range(11), 20) = 2.0 exactly (no interpolation).
        let mut v: Vec<f64> = (0..11).map(f64::from).rev().collect();
        assert_eq!(percentile_linear(&mut v, 20.0), Some(2.0));
    }

    #[test]
    fn ground_is_local_to_the_robot() {
        let spec = GridSpec::square(40.0, 1.0, None).unwrap();
        let mut h = HeightGrid::new(spec);
        // Ground at 0 near the robot, a raised plateau at 5 m beyond 10 m.
        let mut pts = Vec::new();
        for i in -20..20 {
            for j in -20..20 {
                let (x, y) = (f64::from(i) + 0.5, f64::from(j) + 0.5);
                let z = if x > 5.0 { 5.0 } else { 0.0 };
                pts.push(Point3::new(x, y, z));
            }
        }
        pts.push(Point3::new(f64::NAN, 0.0, 0.0));
        pts.push(Point3::new(100.0, 0.0, 0.0));
        let stats = h.insert(&pts);
        assert_eq!((stats.n_invalid, stats.n_outside), (1, 1));
        // The filter: not finite first (also in z), then outside; the cell's row-major index.
        assert_eq!(
            lidar_cell(&spec, &Point3::new(1e9, 0.0, f64::INFINITY)),
            Err(DroppedPoint::Invalid)
        );
        assert_eq!(
            lidar_cell(&spec, &Point3::new(100.0, 0.0, 0.0)),
            Err(DroppedPoint::Outside)
        );
        assert_eq!(
            lidar_cell(&spec, &Point3::new(-19.5, -18.5, 3.0)),
            Ok(spec.index((1, 0)))
        );
        // Nothing above 0 lies within 10 m of (-10, 0); nothing at 0 within 10 m of (17, 0).
        assert_eq!(h.local_ground_m(-10.0, 0.0), Some(0.0));
        assert_eq!(h.local_ground_m(17.0, 0.0), Some(5.0));
        let obstacles = h.obstacles(h.local_ground_m(-10.0, 0.0), 0.5);
        assert_eq!(obstacles.iter().filter(|&&o| o).count(), 15 * 40);
        assert!(
            !h.obstacles(h.local_ground_m(17.0, 0.0), 0.5)
                .iter()
                .any(|&o| o)
        );
        assert!(HeightGrid::new(spec).local_ground_m(0.0, 0.0).is_none());
    }

    #[test]
    fn inflation_is_a_disk_of_the_robot_radius() {
        let spec = GridSpec::new(21, 21, 0.1, 0.0, 0.0).unwrap();
        let mut obstacle = vec![false; spec.len()];
        obstacle[spec.index((10, 10))] = true;
        let inflated = inflate(&spec, &obstacle, 0.3);
        for (i, &cell) in inflated.iter().enumerate() {
            let (r, c) = spec.cell(i);
            let d2 = (r as f64 - 10.0).powi(2) + (c as f64 - 10.0).powi(2);
            assert_eq!(cell, d2 <= 9.0, "cell {r},{c}");
        }
        assert_eq!(inflate(&spec, &obstacle, 0.0), obstacle);
        assert!(
            !inflate(&spec, &vec![false; spec.len()], 1.0)
                .iter()
                .any(|&b| b)
        );
    }

    #[test]
    fn distance_transform_equals_brute_force() {
        let spec = GridSpec::new(13, 9, 1.0, 0.0, 0.0).unwrap();
        let mask: Vec<bool> = (0..spec.len()).map(|i| (i * 7919) % 23 == 0).collect();
        let d = squared_distance_cells(&spec, &mask);
        for (i, &got) in d.iter().enumerate() {
            let (r, c) = spec.cell(i);
            let brute = (0..spec.len())
                .filter(|&j| mask[j])
                .map(|j| {
                    let (rj, cj) = spec.cell(j);
                    (r as f64 - rj as f64).powi(2) + (c as f64 - cj as f64).powi(2)
                })
                .fold(f64::INFINITY, f64::min);
            assert_eq!(got, brute);
        }
    }

    #[test]
    fn a_wall_casts_a_heat_shadow() {
        let spec = GridSpec::square(10.0, 0.1, None).unwrap();
        let mut obstacle = vec![false; spec.len()];
        // A wall along y = 1 m from x = -2 to 2.
        for col in 30..70 {
            obstacle[spec.index((60, col))] = true;
        }
        let fire = Fire::from_radius(0.0, 0.0, 0.3).unwrap();
        let (flux, inside) = heat_flux(&spec, &obstacle, &[fire], LineOfSight::Bresenham);
        let behind = spec.cell_of(0.0, 2.0).unwrap();
        let open = spec.cell_of(0.0, -2.0).unwrap();
        assert_eq!(flux[spec.index(behind)], 0.0);
        assert!((f64::from(flux[spec.index(open)]) - fire.flux_at_w_m2(0.05, -1.95)).abs() < 1e-2);
        assert!(inside[spec.index(spec.cell_of(0.0, 0.0).unwrap())]);
        let (open_flux, _) = heat_flux(&spec, &obstacle, &[fire], LineOfSight::None);
        assert!(open_flux[spec.index(behind)] > 0.0);
    }

    /// One fire seen from everywhere: every cell's flux is `Fire::flux_at_w_m2` of its centre,
    /// rounded to f32, bit for bit, in each line-of-sight mode and in the full update.
    #[test]
    fn the_field_is_the_fires_flux_kernel_at_each_cell_centre() {
        let spec = GridSpec::new(37, 23, 0.17, -3.1, -1.9).unwrap();
        let obstacle = vec![false; spec.len()];
        let fire = Fire::from_power(0.4, 0.3, 78_500.0).unwrap();
        let want: Vec<u32> = (0..spec.len())
            .map(|i| {
                let (x, y) = spec.centre(spec.cell(i));
                (fire.flux_at_w_m2(x, y) as f32).to_bits()
            })
            .collect();
        let bits = |flux: &[f32]| flux.iter().map(|q| q.to_bits()).collect::<Vec<_>>();
        let heights = heights_of(spec, &obstacle);
        for mode in [
            LineOfSight::Bresenham,
            LineOfSight::Linear,
            LineOfSight::None,
        ] {
            let (flux, _) = heat_flux(&spec, &obstacle, &[fire], mode);
            assert_eq!(bits(&flux), want, "{mode:?}");
            let field = Field::compute(&heights, (0.0, 0.0), &[fire], FieldParams::default(), mode);
            assert_eq!(bits(&field.heat_flux_w_m2), want, "{mode:?}");
        }
    }

    #[test]
    fn fires_add_up() {
        let spec = GridSpec::square(10.0, 0.1, None).unwrap();
        let obstacle = vec![false; spec.len()];
        let a = Fire::from_power(-2.0, 0.0, 50_000.0).unwrap();
        let b = Fire::from_power(2.0, 0.0, 20_000.0).unwrap();
        let (fa, _) = heat_flux(&spec, &obstacle, &[a], LineOfSight::Bresenham);
        let (fb, _) = heat_flux(&spec, &obstacle, &[b], LineOfSight::Bresenham);
        let (fab, _) = heat_flux(&spec, &obstacle, &[a, b], LineOfSight::Bresenham);
        for i in 0..spec.len() {
            assert!((fab[i] - (fa[i] + fb[i])).abs() <= 1e-3 * fab[i].max(1.0));
        }
    }

    /// The heat flux as it was computed before it went row-parallel: one cell at a time, fires
    /// in order, per-cell Bresenham rays.
    fn sequential_heat_flux(
        spec: &GridSpec,
        obstacle: &[bool],
        fires: &[Fire],
        occlusion: bool,
    ) -> (Vec<f32>, Vec<bool>) {
        let mut flux = vec![0.0f64; spec.len()];
        let mut inside = vec![false; spec.len()];
        for fire in fires {
            // A burning object's own cells do not shade it.
            let seen = footprint::obstacles_seen_by(spec, obstacle, fire);
            let rays = los::Rays::new(spec, &seen, (fire.x_m, fire.y_m));
            let kernel = fire.flux_kernel();
            for i in 0..spec.len() {
                let (x, y) = spec.centre(spec.cell(i));
                let d2 = kernel.d2_m2(x, y);
                if kernel.is_inside(d2) {
                    inside[i] = true;
                }
                if !occlusion || rays.clear(spec.cell(i)) {
                    flux[i] += kernel.at_d2_w_m2(d2);
                }
            }
        }
        (flux.into_iter().map(|q| q as f32).collect(), inside)
    }

    /// Walls and boxes on a grid, fires inside and one off the grid.
    /// Heights observed in every cell: 2 m on `obstacle`, the floor elsewhere.
    fn heights_of(spec: GridSpec, obstacle: &[bool]) -> HeightGrid {
        let mut heights = HeightGrid::new(spec);
        let points: Vec<Point3<f64>> = (0..spec.len())
            .map(|i| {
                let (x, y) = spec.centre(spec.cell(i));
                Point3::new(x, y, if obstacle[i] { 2.0 } else { 0.0 })
            })
            .collect();
        heights.insert(&points);
        heights
    }

    fn walled_scene(w: usize, h: usize, seed: u64) -> (GridSpec, Vec<bool>, Vec<Fire>) {
        let spec = GridSpec::new(w, h, 0.1, -(w as f64) * 0.05, -(h as f64) * 0.05).unwrap();
        let mut rng = crate::rng::SplitMix64::new(seed);
        let mut obstacle = vec![false; spec.len()];
        for k in 0..12 {
            let (r0, c0) = (
                (rng.unit() * h as f64) as usize,
                (rng.unit() * w as f64) as usize,
            );
            let len = 10 + (rng.unit() * 60.0) as usize;
            for t in 0..len {
                let (r, c) = if k % 2 == 0 {
                    (r0, c0 + t)
                } else {
                    (r0 + t, c0)
                };
                if r < h && c < w {
                    obstacle[r * w + c] = true;
                }
            }
        }
        let (hx, hy) = (w as f64 * 0.05, h as f64 * 0.05);
        let fires = vec![
            Fire::from_power(rng.range(-hx, hx), rng.range(-hy, hy), 78_500.0).unwrap(),
            Fire::from_power(rng.range(-hx, hx), rng.range(-hy, hy), 200_000.0).unwrap(),
            Fire::from_power(hx + 3.0, 0.5, 50_000.0).unwrap(),
        ];
        (spec, obstacle, fires)
    }

    #[test]
    fn the_heat_flux_is_the_same_bit_for_bit_sequential_or_parallel_in_every_mode() {
        // 330 × 250 cells: above the parallel threshold; 90 × 70: below it.
        for (w, h) in [(330, 250), (90, 70)] {
            let (spec, obstacle, fires) = walled_scene(w, h, w as u64);
            let want = sequential_heat_flux(&spec, &obstacle, &fires, true);
            let open = sequential_heat_flux(&spec, &obstacle, &fires, false);
            // Bresenham and the linear shadow casting agree on every cell, to the bit.
            assert_eq!(
                heat_flux(&spec, &obstacle, &fires, LineOfSight::Bresenham),
                want
            );
            assert_eq!(
                heat_flux(&spec, &obstacle, &fires, LineOfSight::Linear),
                want
            );
            assert_eq!(heat_flux(&spec, &obstacle, &fires, LineOfSight::None), open);
            // The walls do cast shadows here.
            assert!(want.0.iter().zip(&open.0).filter(|(a, b)| a != b).count() > 100);
        }
    }

    #[test]
    fn the_field_update_is_the_same_bit_for_bit_above_and_below_the_parallel_threshold() {
        // The same scene computed on a grid above the threshold and cut into windows below it:
        // obstacles and blend are per cell, so each window must equal its part of the whole.
        let spec = GridSpec::new(400, 200, 0.1, 0.0, 0.0).unwrap();
        let mut rng = crate::rng::SplitMix64::new(3);
        let mut heights = HeightGrid::new(spec);
        let points: Vec<Point3<f64>> = (0..200_000)
            .map(|i| {
                let z = if i % 50 == 0 {
                    2.0
                } else {
                    rng.range(0.0, 0.1)
                };
                Point3::new(rng.range(0.0, 40.0), rng.range(0.0, 20.0), z)
            })
            .collect();
        heights.insert(&points);
        let ground = heights.local_ground_m(20.0, 10.0);
        let obstacle = heights.obstacles(ground, 0.5);
        let flux: Vec<f32> = (0..spec.len()).map(|i| (i % 5000) as f32).collect();
        let inside: Vec<bool> = (0..spec.len()).map(|i| i % 77 == 0).collect();
        let occupancy = blend_occupancy(&obstacle, &flux, &inside, 2500.0);
        for start in (0..spec.len()).step_by(20_000) {
            let end = start + 20_000;
            let expect: Vec<bool> = heights.heights_m()[start..end]
                .iter()
                .map(|&h| f64::from(h) - ground.unwrap() > 0.5)
                .collect();
            assert_eq!(obstacle[start..end], expect[..]);
            let part = blend_occupancy(
                &obstacle[start..end],
                &flux[start..end],
                &inside[start..end],
                2500.0,
            );
            assert_eq!(occupancy[start..end], part[..]);
        }
        assert!(obstacle.iter().any(|&o| o) && !obstacle.iter().all(|&o| o));
    }

    #[test]
    fn the_fused_full_update_equals_its_stages_bit_for_bit() {
        // Field::compute runs flux and blend in one pass; it must equal the public stages.
        for (w, h) in [(330, 250), (90, 70)] {
            let (spec, obstacle, mut fires) = walled_scene(w, h, 7 + w as u64);
            // A fire whose hemisphere covers many cells, at the map's edge.
            fires.push(Fire::from_power(-(w as f64) * 0.05, 0.3, 2_000_000.0).unwrap());
            let heights = heights_of(spec, &obstacle);
            for radius_m in [0.0, 0.25] {
                let params = FieldParams::new(Caution::default(), 0.5, radius_m).unwrap();
                for mode in [LineOfSight::Linear, LineOfSight::None] {
                    let field = Field::compute(&heights, (0.0, 0.0), &fires, params, mode);
                    assert_eq!(field.obstacle, obstacle);
                    let inflated = inflate(&spec, &obstacle, radius_m);
                    let (flux, inside) = heat_flux(&spec, &obstacle, &fires, mode);
                    let mut occupancy = blend_occupancy(&inflated, &flux, &inside, 2500.0);
                    let (mut lethal, mut hot) = (Vec::new(), Vec::new());
                    body::inflate_heat_into(
                        &spec,
                        &flux,
                        &inside,
                        2500.0,
                        radius_m,
                        (&mut lethal, &mut hot),
                        &mut occupancy,
                    );
                    assert_eq!(field.heat_lethal, lethal);
                    assert_eq!(field.heat_inflated, hot);
                    assert_eq!(field.inflated, inflated);
                    assert_eq!(field.inside_fire, inside);
                    assert!(inside.iter().filter(|&&i| i).count() > 50);
                    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&field.heat_flux_w_m2), bits(&flux), "{w}x{h} {mode:?}");
                    assert_eq!(bits(&field.occupancy), bits(&occupancy), "{w}x{h} {mode:?}");
                }
            }
        }
    }

    #[test]
    fn a_field_computed_into_reused_buffers_equals_a_fresh_one_bit_for_bit() {
        // One field and one workspace through scenes of other sizes, parameters, fires and
        // modes, in an order where each grows, shrinks or keeps the buffers of the last.
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let mut field: Option<Field> = None;
        let mut workspace = FieldWorkspace::default();
        let cases = [
            (330, 250, 0.0, LineOfSight::Linear, 3),
            (330, 250, 0.25, LineOfSight::Linear, 2),
            (90, 70, 0.0, LineOfSight::None, 3),
            (330, 250, 0.0, LineOfSight::Linear, 4),
            (90, 70, 0.25, LineOfSight::Bresenham, 1),
            (330, 250, 0.25, LineOfSight::Linear, 0),
            (330, 250, 0.0, LineOfSight::Linear, 3),
        ];
        for (case, (w, h, radius_m, mode, n_fires)) in cases.into_iter().enumerate() {
            let (spec, obstacle, mut fires) = walled_scene(w, h, 11 + case as u64);
            fires.push(Fire::from_power(0.0, 0.3, 2_000_000.0).unwrap());
            fires.truncate(n_fires);
            let heights = heights_of(spec, &obstacle);
            let caution = Caution::new(0.5 + case as f64 * 0.3).unwrap();
            let params = FieldParams::new(caution, 0.5, radius_m).unwrap();
            let want = Field::compute(&heights, (0.0, 0.0), &fires, params, mode);
            let got = field.get_or_insert_with(|| want.clone());
            got.compute_into(&mut workspace, &heights, (0.0, 0.0), &fires, params, mode);
            let what = format!("case {case}: {w}x{h} {mode:?}");
            assert_eq!(
                bits(&got.heat_flux_w_m2),
                bits(&want.heat_flux_w_m2),
                "{what}"
            );
            assert_eq!(bits(&got.occupancy), bits(&want.occupancy), "{what}");
            assert_eq!(*got, want, "{what}");
            assert!(
                want.n_obstacle_cells() > 0 && want.n_lethal_cells() > 0,
                "{what}"
            );
        }
    }

    #[test]
    fn the_f32_obstacle_threshold_decides_as_the_f64_test() {
        let mut rng = crate::rng::SplitMix64::new(17);
        let mut grounds = vec![0.0, -0.0, 1e-30, -3.7, 0.1, 1e7, -1e30];
        grounds.extend((0..200).map(|_| rng.range(-50.0, 50.0)));
        for &g in &grounds {
            for h_robot_m in [0.0, 0.5, 0.3, 1e-9, rng.range(0.0, 3.0)] {
                let least = least_obstacle_m(g, h_robot_m);
                let passes = |h: f32| f64::from(h) - g > h_robot_m;
                let mut heights = vec![
                    0.0,
                    -0.0,
                    f32::INFINITY,
                    f32::NEG_INFINITY,
                    f32::NAN,
                    f32::MAX,
                    f32::MIN_POSITIVE,
                ];
                if let Some(t) = least {
                    // The threshold and its neighbours, and values around it.
                    let bits = t.to_bits();
                    heights.extend([t, f32::from_bits(bits + 1), f32::from_bits(bits - 1)]);
                    heights.extend((0..50).map(|_| t + rng.range(-1e-3, 1e-3) as f32));
                }
                heights.extend((0..200).map(|_| (g + h_robot_m + rng.range(-1.0, 1.0)) as f32));
                for h in heights {
                    let got = least.is_some_and(|t| h >= t);
                    assert_eq!(
                        got,
                        passes(h),
                        "g {g} h_robot {h_robot_m} h {h} least {least:?}"
                    );
                }
            }
        }
        assert_eq!(least_obstacle_m(f64::NAN, 0.5), None);
        assert_eq!(least_obstacle_m(0.0, f64::INFINITY), None);
    }

    #[test]
    fn the_blend_in_f32_has_the_bits_of_the_blend_in_f64() {
        let mut rng = crate::rng::SplitMix64::new(23);
        for q_danger_w_m2 in [2500.0, 25_000.0, 1250.0, 2500.0 / 0.8, 2500.0 / 3.0] {
            let Some(q_danger) = blend_in_f32(
                &GridSpec::square(200.0, 0.1, None).unwrap(),
                &[Fire::from_power(10.0, 5.0, 78_500.0).unwrap()],
                q_danger_w_m2,
            ) else {
                // Not an f32 value: the f64 path.
                assert_ne!(f64::from(q_danger_w_m2 as f32), q_danger_w_m2);
                continue;
            };
            for k in 0..200_000 {
                let q = match k % 3 {
                    0 => rng.range(0.0, 3.0 * q_danger_w_m2) as f32,
                    1 => 10f64.powf(rng.range(-20.0, 20.0)) as f32,
                    _ => f32::from_bits((rng.unit() * f64::from(f32::MAX.to_bits())) as u32),
                };
                let want = (f64::from(q) / q_danger_w_m2).min(1.0) as f32;
                let got = (q / q_danger).min(1.0);
                assert_eq!(got.to_bits(), want.to_bits(), "q {q} q_danger {q_danger}");
            }
        }
        // A fire too faint for normal quotients keeps the f64 blend.
        let faint = Fire {
            power_w: 1e-300,
            ..Fire::from_power(0.0, 0.0, 1.0).unwrap()
        };
        let spec = GridSpec::square(20.0, 0.1, None).unwrap();
        assert_eq!(blend_in_f32(&spec, &[faint], 2500.0), None);
        assert_eq!(blend_in_f32(&spec, &[], 2500.0), Some(2500.0));
    }

    #[test]
    fn the_local_ground_takes_exactly_the_cells_within_ten_metres() {
        // A brute-force selection over every cell against the windowed one, at map edges too.
        let spec = GridSpec::new(300, 260, 0.1, -12.0, -9.0).unwrap();
        let mut rng = crate::rng::SplitMix64::new(9);
        let mut heights = HeightGrid::new(spec);
        let points: Vec<Point3<f64>> = (0..40_000)
            .map(|_| {
                Point3::new(
                    rng.range(-12.0, 18.0),
                    rng.range(-9.0, 17.0),
                    rng.range(-1.0, 1.0),
                )
            })
            .collect();
        heights.insert(&points);
        for robot in [
            (0.0, 0.0),
            (-11.9, -8.9),
            (17.5, 16.5),
            (-25.0, 0.0),
            (40.0, 40.0),
        ] {
            let mut local: Vec<f64> = (0..spec.len())
                .filter(|&i| heights.heights_m()[i].is_finite())
                .filter(|&i| {
                    let (x, y) = spec.centre(spec.cell(i));
                    (x - robot.0).powi(2) + (y - robot.1).powi(2) <= 100.0
                })
                .map(|i| f64::from(heights.heights_m()[i]))
                .collect();
            let want = percentile_linear(&mut local, GROUND_PERCENTILE);
            assert_eq!(
                heights.local_ground_m(robot.0, robot.1),
                want,
                "robot {robot:?}"
            );
        }
        assert_eq!(heights.local_ground_m(f64::NAN, 0.0), None);
    }

    #[test]
    fn occupancy_blends_obstacles_fire_and_flux() {
        let o = blend_occupancy(
            &[true, false, false, false],
            &[0.0, 1250.0, 9000.0, 10.0],
            &[false, false, false, true],
            2500.0,
        );
        assert_eq!(o, vec![1.0, 0.5, 1.0, 1.0]);
    }

    #[test]
    fn params_are_validated() {
        let c = Caution::default();
        assert!(FieldParams::new(c, -0.1, 0.0).is_err());
        assert!(FieldParams::new(c, 0.5, f64::NAN).is_err());
        assert!(FieldParams::new(c, 0.5, 0.3).is_ok());
        let p = FieldParams::new(c, 0.5, 0.3).unwrap();
        assert!(p.with_ground_step_m(-0.01).is_err());
        assert!(p.with_ground_step_m(f64::NAN).is_err());
        assert!(p.with_ground_step_m(f64::INFINITY).is_err());
        assert_eq!(p.with_ground_step_m(0.01).unwrap().ground_step_m(), 0.01);
        assert_eq!(
            p.ground_step_m(),
            0.0,
            "the paper's exact ground by default"
        );
    }
}
