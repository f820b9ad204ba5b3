//! Finding the rows of blocks around a block: two loads from the dense index, or cursors over
//! the sorted keys of the occupied blocks.

use super::Grid;

/// How the rows of a block are found.
#[derive(Debug)]
pub(in crate::dbscan) enum RowFinder {
    /// The bounding box's blocks are few: `prefix[c]` holds the numbers of occupied blocks and
    /// of points before block cell `c`, so that a row is two loads.
    Dense {
        prefix: Vec<[u32; 2]>,
        /// Linear index of each occupied block's cell.
        cell: Vec<u32>,
        /// Strides of x and y (z: 1).
        strides: [isize; 2],
    },
    /// Otherwise: the sorted keys (linear indices) of the occupied blocks, searched by cursors
    /// that only move forward while the blocks are visited in order; in u64 when they fit.
    /// Each list ends with the largest key, never reached.
    Sorted64 {
        keys: Vec<u64>,
        strides: [u64; 2],
    },
    Sorted128 {
        keys: Vec<u128>,
        strides: [u128; 2],
    },
}

/// A key of the sorted row index.
trait Key: Copy + Ord {
    fn wrapping_add(self, other: Self) -> Self;
    fn wrapping_sub(self, other: Self) -> Self;
    fn from_signed(d: i128) -> Self;
    fn one() -> Self;
    fn low_i8(self) -> i8;
}

macro_rules! key {
    ($t:ty) => {
        impl Key for $t {
            fn wrapping_add(self, other: Self) -> Self {
                <$t>::wrapping_add(self, other)
            }
            fn wrapping_sub(self, other: Self) -> Self {
                <$t>::wrapping_sub(self, other)
            }
            fn from_signed(d: i128) -> Self {
                d as $t
            }
            fn one() -> Self {
                1
            }
            fn low_i8(self) -> i8 {
                self as i8
            }
        }
    };
}
key!(u64);
key!(u128);

/// The rows around the block of key `key` (row offsets `offsets`), found from `cursors`.
#[inline]
fn cursor_rows<K: Key, const R: usize>(
    keys: &[K],
    key: K,
    offsets: &[i128; R],
    cursors: &mut [usize; R],
    start: &[u32],
    out: &mut [Row; R],
) {
    for ((o, &off), cur) in out.iter_mut().zip(offsets).zip(cursors.iter_mut()) {
        let centre = key.wrapping_add(K::from_signed(off));
        let (first, last) = (centre.wrapping_sub(K::one()), centre.wrapping_add(K::one()));
        // The last key is never reached: no bound to check.
        let mut lo = *cur;
        while keys[lo] < first {
            lo += 1;
        }
        *cur = lo;
        let mut hi = lo;
        while keys[hi] <= last {
            hi += 1;
        }
        *o = Row {
            blocks: (lo as u32, hi as u32),
            points: (start[lo] as usize, start[hi] as usize),
        };
    }
}

/// A row of blocks: its blocks `blocks.0..blocks.1` and their points `points.0..points.1`.
#[derive(Debug, Clone, Copy, Default)]
pub(in crate::dbscan) struct Row {
    pub blocks: (u32, u32),
    pub points: (usize, usize),
}

/// The rows of the blocks visited in increasing order, for a fixed set of row offsets.
#[derive(Debug)]
pub(in crate::dbscan) struct Rows<'a, const R: usize> {
    grid: &'a Grid,
    /// The offset of each row's centre from the block, in block keys.
    offsets: [i128; R],
    cursors: [usize; R],
}

impl<'a, const R: usize> Rows<'a, R> {
    pub fn new(grid: &'a Grid, rows: &[(i8, i8); R]) -> Self {
        let mut offsets = [0i128; R];
        let strides = match &grid.finder {
            RowFinder::Dense { strides, .. } => [strides[0] as i128, strides[1] as i128],
            RowFinder::Sorted64 { strides, .. } => strides.map(i128::from),
            RowFinder::Sorted128 { strides, .. } => strides.map(|s| s as i128),
        };
        for (o, &(dx, dy)) in offsets.iter_mut().zip(rows) {
            *o = i128::from(dx) * strides[0] + i128::from(dy) * strides[1];
        }
        Self {
            grid,
            offsets,
            cursors: [0; R],
        }
    }

    /// With the dense row index, the points after block `j` in the forward rows, in two ranges
    /// (with points of blocks that are not neighbours between the rows, as a few more distances
    /// are cheaper than more ranges): its own row and the next one along y; the three next along
    /// x.
    #[inline]
    pub fn forward_points(&self, j: usize) -> Option<[(usize, usize); 2]> {
        match &self.grid.finder {
            RowFinder::Dense {
                prefix,
                cell,
                strides,
            } => {
                let c = cell[j] as usize;
                let (sx, sy) = (strides[0] as usize, strides[1] as usize);
                let own_end = self.grid.block_start[j + 1] as usize;
                let next_y = prefix[c + sy + 2][1] as usize;
                let next_x = &prefix[c + sx - sy - 1..c + sx + sy + 3];
                Some([
                    (own_end, next_y),
                    (next_x[0][1] as usize, next_x[2 * sy + 3][1] as usize),
                ])
            }
            RowFinder::Sorted64 { .. } | RowFinder::Sorted128 { .. } => None,
        }
    }

    /// The offset along z, -1, 0 or 1, of block `i` in the row `k` of block `j`.
    #[inline]
    pub fn dz(&self, j: usize, i: u32, k: usize) -> i8 {
        let off = self.offsets[k];
        match &self.grid.finder {
            RowFinder::Dense { cell, .. } => {
                (i128::from(cell[i as usize]) - (i128::from(cell[j]) + off)) as i8
            }
            RowFinder::Sorted64 { keys, .. } => Key::low_i8(
                keys[i as usize].wrapping_sub(keys[j].wrapping_add(u64::from_signed(off))),
            ),
            RowFinder::Sorted128 { keys, .. } => Key::low_i8(
                keys[i as usize].wrapping_sub(keys[j].wrapping_add(u128::from_signed(off))),
            ),
        }
    }

    /// The rows of block `j`; `j` must not decrease from one call to the next.
    #[inline]
    pub fn get(&mut self, j: usize) -> [Row; R] {
        let mut out = [Row::default(); R];
        let start = &self.grid.block_start;
        match &self.grid.finder {
            RowFinder::Dense { prefix, cell, .. } => {
                let c = cell[j] as isize;
                for (o, &off) in out.iter_mut().zip(&self.offsets) {
                    // The padding keeps the row in the grid.
                    let centre = (c + off as isize) as usize;
                    let w = &prefix[centre - 1..centre + 3];
                    let (lo, hi) = (w[0], w[3]);
                    *o = Row {
                        blocks: (lo[0], hi[0]),
                        points: (lo[1] as usize, hi[1] as usize),
                    };
                }
            }
            RowFinder::Sorted64 { keys, .. } => cursor_rows(
                keys,
                keys[j],
                &self.offsets,
                &mut self.cursors,
                start,
                &mut out,
            ),
            RowFinder::Sorted128 { keys, .. } => cursor_rows(
                keys,
                keys[j],
                &self.offsets,
                &mut self.cursors,
                start,
                &mut out,
            ),
        }
        out
    }
}
