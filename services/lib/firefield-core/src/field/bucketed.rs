//! [`HeightGrid::insert`](super::HeightGrid::insert) of a whole LiDAR cloud into a large grid:
//! the points' cells computed a block of points at a time in vector registers, the points
//! partitioned by block of cells, then each block of heights raised while it sits in the cache.
//!
//! Inserting random points one at a time into a 2000 × 2000 grid misses the cache and the TLB
//! on nearly every point, and the machine's memory latency, not its arithmetic, sets the time.
//! Here memory is read and written in streams: the points once, the partition once each way,
//! the heights once.

use multiversion::multiversion;
use nalgebra::Point3;

use super::InsertStats;
use crate::grid::GridSpec;
use crate::reuse::{emptied, filled};

/// Cells per block of heights: 64 KiB, which stays in the L2 cache while its points are applied.
const BLOCK_CELLS: usize = 1 << BLOCK_SHIFT;
const BLOCK_SHIFT: u32 = 14;
/// Points per chunk of a block's list (8 KiB).
const CHUNK_POINTS: usize = 1024;
/// Points whose cells are computed together: their coordinates (24 KiB) and codes stay in L1.
const SWEEP_POINTS: usize = 1024;
/// The code of a point with a coordinate that is not finite.
const INVALID: u32 = u32::MAX;
/// The code of a finite point outside the grid.
const OUTSIDE: u32 = u32::MAX - 1;
/// Grids up to this many cells have a row-major index below both codes.
pub(super) const MAX_CELLS: usize = OUTSIDE as usize;
/// No chunk: the end of a block's list.
const NONE: u32 = u32::MAX;

/// Whether [`insert`] is the way to insert `n_points` into a grid of `n_cells`: a grid beyond
/// the L2 cache, a batch large enough that each block gets on average at least a quarter of a
/// chunk of points (the partition reserves a chunk a block beyond its points, in zeroed memory
/// that is touched only where points go), and row-major indices below the codes.
pub(super) fn pays(n_cells: usize, n_points: usize) -> bool {
    (1 << 19..=MAX_CELLS).contains(&n_cells)
        && n_points >= 1 << 16
        && n_cells.div_ceil(BLOCK_CELLS) * CHUNK_POINTS <= 4 * n_points
}

/// The grid's geometry as the vector loop reads it.
#[derive(Debug, Clone, Copy)]
struct Geometry {
    origin_x_m: f64,
    origin_y_m: f64,
    resolution_m: f64,
    width: f64,
    height: f64,
    width_cells: u32,
}

impl Geometry {
    fn of(spec: &GridSpec) -> Self {
        Self {
            origin_x_m: spec.origin_x_m(),
            origin_y_m: spec.origin_y_m(),
            resolution_m: spec.resolution_m(),
            width: spec.width() as f64,
            height: spec.height() as f64,
            // Below 2^32 for the grids `pays` takes (a wider one gives other codes, unused).
            width_cells: spec.width() as u32,
        }
    }
}

/// Raises `height_m` (the heights of `spec`, row-major) to each point's height, the same bits as
/// inserting the points one at a time in their order; `spec` passes [`pays`].
///
/// Three streams: the points' codes a sweep at a time ([`codes`]), each admitted point
/// appended with its cell and height to its block's list of chunks (a list keeps the points'
/// order, so each cell sees its points in order and `max` gives the same bits); then, block by
/// block, the block's heights read in order (so they come in at the memory's bandwidth, not its
/// latency) and raised by the block's points.
pub(super) fn insert(
    spec: &GridSpec,
    height_m: &mut [f32],
    points: &[Point3<f64>],
    workspace: &mut InsertWorkspace,
) -> InsertStats {
    let geometry = Geometry::of(spec);
    let n_blocks = height_m.len().div_ceil(BLOCK_CELLS);
    let mut stats = InsertStats::default();
    let mut lists = Lists::new(n_blocks, points.len(), workspace);
    let mut codes_of_sweep = [0u32; SWEEP_POINTS];
    for sweep in points.chunks(SWEEP_POINTS) {
        let codes_of_sweep = &mut codes_of_sweep[..sweep.len()];
        codes(geometry, sweep, codes_of_sweep);
        for (&code, p) in codes_of_sweep.iter().zip(sweep) {
            match code {
                INVALID => stats.n_invalid += 1,
                OUTSIDE => stats.n_outside += 1,
                cell => {
                    stats.n_inside += 1;
                    lists.push(cell, p.z as f32);
                }
            }
        }
    }
    for (block, heights) in height_m.chunks_mut(BLOCK_CELLS).enumerate() {
        let mut chunks = lists.chunks_of(block).peekable();
        if chunks.peek().is_none() {
            continue;
        }
        // One read a cache line, in order: the hardware prefetcher then streams the block in,
        // where the block's points alone would wait for each line in turn.
        let touched = heights
            .iter()
            .step_by(16)
            .fold(0u32, |acc, h| acc ^ h.to_bits());
        std::hint::black_box(touched);
        let first_cell = block * BLOCK_CELLS;
        for chunk in chunks {
            for &(cell, z) in chunk {
                if let Some(h) = heights.get_mut((cell as usize).wrapping_sub(first_cell)) {
                    *h = h.max(z);
                }
            }
        }
    }
    lists.recycle(workspace);
    stats
}

/// What a large insert ([`HeightGrid::insert_in`](super::HeightGrid::insert_in)) keeps from one
/// call to the next: the partition of the points by block of cells, 8 bytes a point of the
/// largest batch so far (17 MB for 2.16 M points) and a few bytes a block. A caller that inserts
/// cloud after cloud keeps one, so that this memory is mapped by the kernel once: allocated
/// afresh it may come back from the kernel at every call, depending on the allocator's state,
/// and then costs a page fault every 4 KiB (4,709 a call for the bench's 2.16 M points).
#[derive(Default)]
pub struct InsertWorkspace {
    pool: Vec<(u32, f32)>,
    next: Vec<u32>,
    first: Vec<u32>,
    last: Vec<u32>,
    filled: Vec<u16>,
}

/// The pool's size, not its millions of entries.
impl std::fmt::Debug for InsertWorkspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("InsertWorkspace")
            .field("pool_points", &self.pool.len())
            .finish_non_exhaustive()
    }
}

impl InsertWorkspace {
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }
}

/// Each block's points, in chunks of [`CHUNK_POINTS`] taken from one pool as they fill: every
/// block's list is a chain of chunks, in the order they were taken.
#[derive(Debug)]
struct Lists {
    /// The chunks, one after another: each admitted point's cell and height.
    pool: Vec<(u32, f32)>,
    /// Each chunk's successor in its block's list.
    next: Vec<u32>,
    /// Each block's first chunk.
    first: Vec<u32>,
    /// Each block's last chunk.
    last: Vec<u32>,
    /// How many points each block's last chunk holds.
    filled: Vec<u16>,
}

impl Lists {
    /// Empty lists in the vectors of `workspace`.
    fn new(n_blocks: usize, n_points: usize, workspace: &mut InsertWorkspace) -> Self {
        // Every chunk but each block's last is full.
        let chunks = n_points / CHUNK_POINTS + n_blocks.min(n_points);
        let mut pool = std::mem::take(&mut workspace.pool);
        if pool.len() < chunks * CHUNK_POINTS {
            // Zeroed memory: the pages of chunks never taken are never touched. A pool large
            // enough is kept as it is: only the entries written by `push` are ever read.
            pool = vec![(0, 0.0); chunks * CHUNK_POINTS];
        }
        let mut next = emptied(&mut workspace.next);
        next.reserve(chunks);
        Self {
            pool,
            next,
            first: filled(&mut workspace.first, n_blocks, NONE),
            last: filled(&mut workspace.last, n_blocks, NONE),
            filled: filled(&mut workspace.filled, n_blocks, 0),
        }
    }

    /// Gives the vectors back to `workspace`.
    fn recycle(self, workspace: &mut InsertWorkspace) {
        workspace.pool = self.pool;
        workspace.next = self.next;
        workspace.first = self.first;
        workspace.last = self.last;
        workspace.filled = self.filled;
    }

    /// Appends a point of cell `cell` (a row-major index of the grid) at height `z`.
    #[inline]
    fn push(&mut self, cell: u32, z: f32) {
        let block = (cell >> BLOCK_SHIFT) as usize;
        let (Some(last), Some(filled)) = (self.last.get_mut(block), self.filled.get_mut(block))
        else {
            return;
        };
        if *last == NONE || usize::from(*filled) == CHUNK_POINTS {
            let chunk = self.next.len() as u32;
            self.next.push(NONE);
            match self.next.get_mut(*last as usize) {
                Some(previous) => *previous = chunk,
                None => {
                    if let Some(first) = self.first.get_mut(block) {
                        *first = chunk;
                    }
                }
            }
            *last = chunk;
            *filled = 0;
        }
        if let Some(slot) = self
            .pool
            .get_mut(*last as usize * CHUNK_POINTS + usize::from(*filled))
        {
            *slot = (cell, z);
        }
        *filled += 1;
    }

    /// The points of `block`, a chunk at a time, in the order they were appended.
    fn chunks_of(&self, block: usize) -> impl Iterator<Item = &[(u32, f32)]> {
        let last = self.last.get(block).copied().unwrap_or(NONE);
        let filled = self.filled.get(block).map_or(0, |&n| usize::from(n));
        let mut chunk = self.first.get(block).copied().unwrap_or(NONE);
        std::iter::from_fn(move || {
            if chunk == NONE {
                return None;
            }
            let this = chunk as usize;
            let len = if chunk == last { filled } else { CHUNK_POINTS };
            chunk = self.next.get(this).copied().unwrap_or(NONE);
            self.pool
                .get(this * CHUNK_POINTS..this * CHUNK_POINTS + len)
                .or(Some(&[]))
        })
    }
}

/// Each point's row-major cell in `codes`, or [`INVALID`] (a coordinate that is not finite) or
/// [`OUTSIDE`] (finite, outside the grid): [`super::lidar_cell`]'s answer, to the bit, as the
/// same IEEE subtraction and division and the same comparisons (a quotient `q` in `[0, n)`
/// truncates to `floor(q)`). Compiled for AVX-512, AVX2 and the baseline (`multiversion`
/// chooses at run time); every version gives the same codes.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
fn codes(geometry: Geometry, points: &[Point3<f64>], codes: &mut [u32]) {
    codes_portable(geometry, points, codes);
}

/// [`codes`]: branch-free, so that it vectorises (always inlined into each version; the `&` of
/// the tests are not `&&` for that reason).
#[allow(clippy::inline_always, clippy::needless_bitwise_bool)]
#[inline(always)]
fn codes_portable(g: Geometry, points: &[Point3<f64>], codes: &mut [u32]) {
    for (code, p) in codes.iter_mut().zip(points) {
        let col = (p.x - g.origin_x_m) / g.resolution_m;
        let row = (p.y - g.origin_y_m) / g.resolution_m;
        let finite =
            (p.x.abs() < f64::INFINITY) & (p.y.abs() < f64::INFINITY) & (p.z.abs() < f64::INFINITY);
        let inside = (col >= 0.0) & (row >= 0.0) & (col < g.width) & (row < g.height);
        let cell = (row as u32)
            .wrapping_mul(g.width_cells)
            .wrapping_add(col as u32);
        *code = if !finite {
            INVALID
        } else if inside {
            cell
        } else {
            OUTSIDE
        };
    }
}

/// The tests' grid: 1000 × 700 cells of 0.1 m, from (-50, -35) m.
#[cfg(test)]
pub(super) fn test_grid() -> GridSpec {
    GridSpec::new(1000, 700, 0.1, -50.0, -35.0).unwrap()
}

/// `n` random points over [`test_grid`] and 5 m around it, heights from -1 to 3 m.
#[cfg(test)]
pub(super) fn scattered(n: usize, seed: u64) -> Vec<Point3<f64>> {
    let mut rng = crate::rng::SplitMix64::new(seed);
    (0..n)
        .map(|_| {
            Point3::new(
                rng.range(-55.0, 55.0),
                rng.range(-40.0, 40.0),
                rng.range(-1.0, 3.0),
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::field::lidar_cell;

    #[test]
    fn the_vector_codes_are_lidar_cell_s_answer() {
        let spec = test_grid();
        let mut points = scattered(5000, 11);
        // The edges, exact cell boundaries, signed zeros and what is dropped.
        for &(x, y) in &[
            (-50.0, -35.0),
            (50.0, 35.0),
            (49.999_999_999, 34.999_999_999),
            (-50.000_000_001, 0.0),
            (0.0, -0.0),
            (-0.0, 0.1),
            (0.3, 0.7),
            (f64::NAN, 0.0),
            (0.0, f64::INFINITY),
            (f64::NEG_INFINITY, 0.0),
            (1e300, -1e300),
        ] {
            points.push(Point3::new(x, y, 1.0));
        }
        points.push(Point3::new(0.0, 0.0, f64::NAN));
        let geometry = Geometry::of(&spec);
        let mut vector = vec![0u32; points.len()];
        codes(geometry, &points, &mut vector);
        let mut portable = vec![0u32; points.len()];
        codes_portable(geometry, &points, &mut portable);
        for ((p, &v), &s) in points.iter().zip(&vector).zip(&portable) {
            let expected = match lidar_cell(&spec, p) {
                Ok(i) => i as u32,
                Err(crate::field::DroppedPoint::Invalid) => INVALID,
                Err(crate::field::DroppedPoint::Outside) => OUTSIDE,
            };
            assert_eq!(v, expected, "{p:?}");
            assert_eq!(s, expected, "{p:?}");
        }
    }
}
