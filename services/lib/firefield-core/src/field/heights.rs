//! The height grid: the LiDAR point filter, the highest point of every cell (and every
//! return, for local ground), the percentile of the ground.

use nalgebra::Point3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::bucketed::{self, InsertWorkspace};
use super::{GROUND_PERCENTILE, GROUND_RADIUS_M};
use crate::grid::GridSpec;
use crate::ground::{self, Returns};
use crate::los;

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
///
/// [`GroundMode::Local`]: crate::ground::GroundMode::Local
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
    ///
    /// [`GroundMode::Local`]: crate::ground::GroundMode::Local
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
    ///
    /// A large batch into a large grid that keeps no returns (the paper's, a whole LiDAR cloud)
    /// is partitioned by block of cells first (`bucketed`): the same heights,
    /// bit for bit, without a cache miss per point. A caller that inserts large batches again
    /// and again keeps an [`InsertWorkspace`] for that partition ([`Self::insert_in`]).
    pub fn insert(&mut self, points: &[Point3<f64>]) -> InsertStats {
        self.insert_in(&mut InsertWorkspace::new(), points)
    }

    /// [`Self::insert`], with the partition of a large batch in `workspace`: the same heights.
    pub fn insert_in(
        &mut self,
        workspace: &mut InsertWorkspace,
        points: &[Point3<f64>],
    ) -> InsertStats {
        if self.returns.is_none() && bucketed::pays(self.spec.len(), points.len()) {
            return bucketed::insert(&self.spec, &mut self.height_m, points, workspace);
        }
        let mut stats = InsertStats::default();
        for p in points {
            let Some(i) = stats.admit(&self.spec, p) else {
                continue;
            };
            let Some(h) = self.height_m.get_mut(i) else {
                continue;
            };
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
                let c = spec.centre((row, col));
                let (dx, dy) = (c.x - robot_x_m, c.y - robot_y_m);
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
pub(crate) fn least_obstacle_m(ground_m: f64, h_robot_m: f64) -> Option<f32> {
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
pub(crate) fn fit<T: Clone>(buffer: &mut Vec<T>, len: usize, value: T) {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The heights one point at a time, as `insert` takes them for a small batch.
    fn one_by_one(spec: GridSpec, points: &[Point3<f64>]) -> (Vec<f32>, InsertStats) {
        let mut grid = HeightGrid::new(spec);
        let mut stats = InsertStats::default();
        for chunk in points.chunks(1) {
            stats += grid.insert(chunk);
        }
        (grid.height_m, stats)
    }

    #[test]
    fn bucketed_inserts_give_the_same_bits_as_one_point_at_a_time() {
        let spec = bucketed::test_grid();
        let mut points = bucketed::scattered(200_000, 7);
        // Many points in one cell, signed zeros, and points that are dropped.
        for k in 0..2000 {
            let z = if k % 2 == 0 { 0.0 } else { -0.0 };
            points.push(Point3::new(1.01, 2.02, z));
        }
        points.push(Point3::new(f64::NAN, 0.0, 1.0));
        points.push(Point3::new(0.0, 0.0, f64::INFINITY));
        points.push(Point3::new(1e9, 0.0, 1.0));
        assert!(
            bucketed::pays(spec.len(), points.len()),
            "the test must take the partition"
        );
        let mut partitioned = HeightGrid::new(spec);
        let stats = partitioned.insert(&points);
        let (plain, plain_stats) = one_by_one(spec, &points);
        assert_eq!(stats, plain_stats);
        assert_eq!(stats.n_invalid, 2);
        assert!(stats.n_outside > 0);
        let same = partitioned
            .height_m
            .iter()
            .zip(&plain)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        assert!(same, "the bucketed heights differ from one-at-a-time's");
    }

    #[test]
    fn a_kept_workspace_gives_the_heights_of_a_fresh_one() {
        let spec = bucketed::test_grid();
        let mut workspace = InsertWorkspace::new();
        // Large, then smaller (the pool keeps the first batch's entries), then larger again.
        for (n, seed) in [(300_000, 1), (120_000, 2), (400_000, 3)] {
            let points = bucketed::scattered(n, seed);
            assert!(bucketed::pays(spec.len(), points.len()));
            let mut kept = HeightGrid::new(spec);
            let kept_stats = kept.insert_in(&mut workspace, &points);
            let mut fresh = HeightGrid::new(spec);
            let fresh_stats = fresh.insert(&points);
            assert_eq!(kept_stats, fresh_stats);
            let same = kept
                .height_m
                .iter()
                .zip(&fresh.height_m)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "batch of {n}: the kept workspace's heights differ");
        }
    }
}
