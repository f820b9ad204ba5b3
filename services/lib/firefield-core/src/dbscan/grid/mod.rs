//! The grid of the clustering: the points sorted into fine cells, grouped in blocks, with the
//! neighbour blocks of every block found without a hash map.
//!
//! A fine cell is a cube of side `s = eps (1 − m) / √3`, so that any two of its points lie within
//! `eps` of each other, in f64 as the brute force computes it: the margin `m` (10⁻⁴ at least)
//! covers the rounding of the cell assignment, at most about 3.3·10⁻¹⁶ of the cloud's range, by a
//! factor of 65 (`MAX_RANGE_IN_EPS` bounds the range; `super::dbscan` splits larger clouds at
//! their gaps). A block holds 2 × 2 × 2 fine cells, side `2s > eps`: points within `eps` lie in
//! the same or adjacent blocks, i.e. in the 9 *rows* of 3 blocks, consecutive along z, around a
//! block. The points are sorted by (block, fine cell), so that a row of blocks is a contiguous
//! range of blocks, of fine cells ("slots") and of points.

mod rows;
mod sort;

use nalgebra::Point3;

pub(super) use rows::{Row, RowFinder, Rows};

/// Largest range of the cloud, in units of eps, for the margin argument above: up to it
/// `m = max(10⁻⁴, 10⁻¹³ · range / eps) ≤ 0.1`, and `2s ≥ 1.039 eps` still.
pub(super) const MAX_RANGE_IN_EPS: f64 = 1e12;

/// Blocks of the bounding box (with padding) allowed per point for the dense row index.
const DENSE_BLOCKS_PER_POINT: u128 = 8;
/// ... and at least this many, whatever the number of points.
const DENSE_BLOCKS_MIN: u128 = 1 << 12;

/// The row offsets (dx, dy) of the 9 rows around a block: its own row first, then the 4 sharing
/// a face, then the 4 diagonal ones (the closer rows first, for the early stops of the counts).
pub(super) const ALL_ROWS: [(i8, i8); 9] = [
    (0, 0),
    (-1, 0),
    (1, 0),
    (0, -1),
    (0, 1),
    (-1, -1),
    (-1, 1),
    (1, -1),
    (1, 1),
];
/// The own row and the 4 rows "after" it in the order of the blocks: with the blocks after a
/// block in its own row, every pair of neighbour blocks once.
pub(super) const FORWARD_ROWS: [(i8, i8); 5] = [(0, 0), (0, 1), (1, -1), (1, 0), (1, 1)];

/// The points sorted by block and fine cell, structure of arrays.
#[derive(Debug)]
pub(super) struct Grid {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
    /// Sorted position → index of the point in the input.
    pub order: Vec<u32>,
    /// The points of slot (occupied fine cell) `k`: `slot_start[k]..slot_start[k + 1]`.
    pub slot_start: Vec<u32>,
    /// The fine cell of slot `k` in its block (x, y, z, one bit each).
    pub slot_sub: Vec<u8>,
    /// The slots of block `j`: `block_slot[j]..block_slot[j + 1]`.
    pub block_slot: Vec<u32>,
    /// The points of block `j`: `block_start[j]..block_start[j + 1]`.
    pub block_start: Vec<u32>,
    /// Sorted position → slot.
    pub slot_of: Vec<u32>,
    /// Sorted position → half cell in the block (see `half_in_block`): two points whose half
    /// cells are at most one apart along each axis lie within eps of each other.
    pub half: Vec<u8>,
    pub finder: RowFinder,
}

/// The bounding box of a cloud.
#[derive(Debug, Clone, Copy)]
pub(super) struct Bounds {
    pub lo: [f64; 3],
    pub hi: [f64; 3],
}

impl Bounds {
    /// The bounds of finite points (an empty box if there are none).
    pub fn of<'a>(points: impl Iterator<Item = &'a Point3<f64>>) -> Self {
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in points {
            for (a, v) in [p.x, p.y, p.z].into_iter().enumerate() {
                lo[a] = if v < lo[a] { v } else { lo[a] };
                hi[a] = if v > hi[a] { v } else { hi[a] };
            }
        }
        Self { lo, hi }
    }

    /// The largest extent along an axis (infinite when it overflows).
    pub fn range(&self) -> f64 {
        (0..3).map(|a| self.hi[a] - self.lo[a]).fold(0.0, f64::max)
    }
}

/// The geometry of the grid over a cloud.
struct Geometry {
    lo: [f64; 3],
    /// 1 / side of a half cell (half a fine cell).
    inv_half: f64,
    /// Blocks along each axis, with one of padding on each side.
    dims: [u128; 3],
}

impl Geometry {
    fn new(bounds: &Bounds, eps: f64) -> Self {
        let Bounds { lo, hi } = *bounds;
        let range = bounds.range();
        let margin = (1e-13 * range / eps).clamp(1e-4, 0.1);
        let side = eps * (1.0 - margin) / 3f64.sqrt();
        // Exactly twice 1 / side: the half cells split the fine cells exactly.
        let inv_half = 2.0 * (1.0 / side);
        let mut dims = [0u128; 3];
        for a in 0..3 {
            let half_max = ((hi[a] - lo[a]) * inv_half) as u64;
            dims[a] = u128::from(half_max >> 2) + 3;
        }
        Self { lo, inv_half, dims }
    }

    /// The half cell of a point, from 0 along each axis: its fine cell is that over 2, its
    /// block that over 4. The quotients are not negative: truncation is the floor.
    #[inline]
    fn half(&self, p: &Point3<f64>) -> [u64; 3] {
        [
            ((p.x - self.lo[0]) * self.inv_half) as u64,
            ((p.y - self.lo[1]) * self.inv_half) as u64,
            ((p.z - self.lo[2]) * self.inv_half) as u64,
        ]
    }

    /// `half` in u32, when the half cells fit (with the dense row index, or when `radix_sorted`
    /// finds the dimensions narrow enough).
    #[inline]
    fn half32(&self, p: &Point3<f64>) -> [u32; 3] {
        [
            ((p.x - self.lo[0]) * self.inv_half) as u32,
            ((p.y - self.lo[1]) * self.inv_half) as u32,
            ((p.z - self.lo[2]) * self.inv_half) as u32,
        ]
    }

    fn strides(&self) -> [u128; 2] {
        [self.dims[1] * self.dims[2], self.dims[2]]
    }

    fn n_cells(&self) -> u128 {
        self.dims[0] * self.dims[1] * self.dims[2]
    }
}

/// The fine cell within its block, 0..8, from the half cell.
#[inline]
fn sub_cell(h: [u64; 3]) -> u64 {
    (((h[0] >> 1) & 1) << 2) | (((h[1] >> 1) & 1) << 1) | ((h[2] >> 1) & 1)
}

/// `sub_cell` in u32.
#[inline]
fn sub_cell32(h: [u32; 3]) -> u32 {
    (((h[0] >> 1) & 1) << 2) | (((h[1] >> 1) & 1) << 1) | ((h[2] >> 1) & 1)
}

/// `half_in_block` in u32.
#[inline]
fn half_in_block32(h: [u32; 3]) -> u8 {
    (((h[0] & 3) << 4) | ((h[1] & 3) << 2) | (h[2] & 3)) as u8
}

/// The half cell within its block, 0..64 (x, y, z, two bits each), from the half cell.
#[inline]
fn half_in_block(h: [u64; 3]) -> u8 {
    (((h[0] & 3) << 4) | ((h[1] & 3) << 2) | (h[2] & 3)) as u8
}

/// The vectors of the last grid and of its sort, kept for the next one (see
/// [`super::DbscanWorkspace`]).
#[derive(Debug, Default)]
pub(super) struct GridBuffers {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    order: Vec<u32>,
    slot_start: Vec<u32>,
    slot_sub: Vec<u8>,
    block_slot: Vec<u32>,
    block_start: Vec<u32>,
    slot_of: Vec<u32>,
    half: Vec<u8>,
    prefix: Vec<[u32; 2]>,
    cell: Vec<u32>,
    keys64: Vec<u64>,
    keys128: Vec<u128>,
    /// The sort's scratch.
    scratch: sort::Scratch,
}

impl Grid {
    /// Sorts `points` (finite, at least one, within `bounds`, at most `MAX_RANGE_IN_EPS · eps`
    /// across), in the vectors of `buffers`.
    pub fn new(
        points: &[Point3<f64>],
        bounds: &Bounds,
        eps: f64,
        buffers: &mut GridBuffers,
    ) -> Self {
        let n = points.len();
        let geometry = Geometry::new(bounds, eps);
        let n_cells = geometry.n_cells();
        let dense = n_cells <= (DENSE_BLOCKS_PER_POINT * n as u128).max(DENSE_BLOCKS_MIN)
            && n_cells * 8 <= u128::from(u32::MAX);
        if dense {
            Self::counting_sorted(points, &geometry, buffers)
        } else {
            Self::radix_sorted(points, &geometry, buffers)
        }
    }

    /// Gives the grid's vectors back to `buffers`, for the next grid.
    pub fn recycle(self, buffers: &mut GridBuffers) {
        buffers.x = self.x;
        buffers.y = self.y;
        buffers.z = self.z;
        buffers.order = self.order;
        buffers.slot_start = self.slot_start;
        buffers.slot_sub = self.slot_sub;
        buffers.block_slot = self.block_slot;
        buffers.block_start = self.block_start;
        buffers.slot_of = self.slot_of;
        buffers.half = self.half;
        match self.finder {
            RowFinder::Dense { prefix, cell, .. } => {
                buffers.prefix = prefix;
                buffers.cell = cell;
            }
            RowFinder::Sorted64 { keys, .. } => buffers.keys64 = keys,
            RowFinder::Sorted128 { keys, .. } => buffers.keys128 = keys,
        }
    }

    pub fn n_slots(&self) -> usize {
        self.slot_start.len() - 1
    }

    pub fn n_blocks(&self) -> usize {
        self.block_slot.len() - 1
    }
}
