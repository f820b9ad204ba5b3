//! Sorting the points into their blocks and fine cells.

use nalgebra::Point3;

use super::{
    Geometry, Grid, GridBuffers, RowFinder, half_in_block, half_in_block32, sub_cell, sub_cell32,
};
use crate::reuse::{emptied, filled, sized};

/// A point as the sort moves it: coordinates, index in the input, tag, half cell in the block.
type Moved = (f64, f64, f64, u32, u32, u8);

/// The sort's own vectors, kept between grids.
#[derive(Debug, Default)]
pub(super) struct Scratch {
    slab_start: Vec<u32>,
    fill: Vec<u32>,
    count: Vec<u32>,
    copy: Vec<Moved>,
    keys: Vec<u64>,
    keys2: Vec<u64>,
    idx2: Vec<u32>,
    halves: Vec<u8>,
    block_keys: Vec<u128>,
    slot_id: Vec<u32>,
}

/// LSD radix sort of `keys` (their low `bits` bits) into the permutation `idx` (emptied
/// first), with the scratch vectors of `scratch`: the sorted keys and the permutation.
fn radix_sort(
    mut keys: Vec<u64>,
    bits: u32,
    mut idx: Vec<u32>,
    scratch: &mut Scratch,
) -> (Vec<u64>, Vec<u32>) {
    let n = keys.len();
    idx.clear();
    idx.extend(0..n as u32);
    if bits == 0 || n < 2 {
        return (keys, idx);
    }
    let passes = bits.div_ceil(11);
    let width = bits.div_ceil(passes);
    let mask = (1u64 << width) - 1;
    // Each pass writes every element.
    let mut keys2 = sized(&mut scratch.keys2, n, 0);
    let mut idx2 = sized(&mut scratch.idx2, n, 0);
    let mut count = filled(&mut scratch.count, 1 << width, 0);
    for pass in 0..passes {
        let shift = pass * width;
        count.fill(0);
        for &k in &keys {
            count[((k >> shift) & mask) as usize] += 1;
        }
        if count[((keys[0] >> shift) & mask) as usize] as usize == n {
            continue;
        }
        let mut total = 0u32;
        for c in &mut count {
            let here = *c;
            *c = total;
            total += here;
        }
        for (&k, &i) in keys.iter().zip(&idx) {
            let at = &mut count[((k >> shift) & mask) as usize];
            keys2[*at as usize] = k;
            idx2[*at as usize] = i;
            *at += 1;
        }
        std::mem::swap(&mut keys, &mut keys2);
        std::mem::swap(&mut idx, &mut idx2);
    }
    (scratch.keys2, scratch.idx2, scratch.count) = (keys2, idx2, count);
    (keys, idx)
}

/// The points in sorted order, as the sort goes: coordinates, index in the input, a tag (for a
/// while the key, block cell × 8 + fine cell, then the slot) and half cell in the block.
struct Sorted {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    order: Vec<u32>,
    tag: Vec<u32>,
    half: Vec<u8>,
}

impl Sorted {
    /// Room for `n` points, in the grid's vectors of `buffers`; every one is then put in its
    /// place ([`by_slab`] moves each point once).
    fn new(n: usize, buffers: &mut GridBuffers) -> Self {
        Self {
            x: sized(&mut buffers.x, n, 0.0),
            y: sized(&mut buffers.y, n, 0.0),
            z: sized(&mut buffers.z, n, 0.0),
            order: sized(&mut buffers.order, n, 0),
            tag: sized(&mut buffers.slot_of, n, 0),
            half: sized(&mut buffers.half, n, 0),
        }
    }

    #[inline]
    fn put(&mut self, pos: usize, (x, y, z, order, tag, half): Moved) {
        self.x[pos] = x;
        self.y[pos] = y;
        self.z[pos] = z;
        self.order[pos] = order;
        self.tag[pos] = tag;
        self.half[pos] = half;
    }

    #[inline]
    fn get(&self, pos: usize) -> Moved {
        (
            self.x[pos],
            self.y[pos],
            self.z[pos],
            self.order[pos],
            self.tag[pos],
            self.half[pos],
        )
    }
}

/// The slots and blocks of the points sorted by key (block × 8 + fine cell): the starts of the
/// slots and their fine cells, of the blocks in slots and in points, and the blocks' keys.
struct Runs {
    slot_start: Vec<u32>,
    slot_sub: Vec<u8>,
    block_slot: Vec<u32>,
    block_start: Vec<u32>,
    block_keys: Vec<u128>,
}

impl Runs {
    /// The runs of `keys` (`n` of them), in the vectors of `buffers`.
    fn of(keys: impl Iterator<Item = u128>, n: usize, buffers: &mut GridBuffers) -> Self {
        let mut runs = Self {
            slot_start: emptied(&mut buffers.slot_start),
            slot_sub: emptied(&mut buffers.slot_sub),
            block_slot: emptied(&mut buffers.block_slot),
            block_start: emptied(&mut buffers.block_start),
            block_keys: emptied(&mut buffers.scratch.block_keys),
        };
        let mut previous = u128::MAX;
        for (pos, key) in keys.enumerate() {
            if key != previous {
                if previous == u128::MAX || key >> 3 != previous >> 3 {
                    runs.block_slot.push(runs.slot_start.len() as u32);
                    runs.block_start.push(pos as u32);
                    runs.block_keys.push(key >> 3);
                }
                runs.slot_start.push(pos as u32);
                runs.slot_sub.push((key & 7) as u8);
                previous = key;
            }
        }
        runs.slot_start.push(n as u32);
        runs.block_slot.push((runs.slot_start.len() - 1) as u32);
        runs.block_start.push(n as u32);
        runs
    }
}

impl Grid {
    /// Few blocks in the bounding box: a counting sort by block and fine cell, whose counts
    /// become the dense row index, in two steps, each writing to few places at once: the points
    /// by slab of blocks (same x), then each slab by block and fine cell (through a copy of
    /// it).
    pub(super) fn counting_sorted(
        points: &[Point3<f64>],
        geometry: &Geometry,
        buffers: &mut GridBuffers,
    ) -> Self {
        let mut sorted = by_slab(points, geometry, buffers);
        let Blocks {
            prefix,
            cell,
            block_start,
            slot_start,
            slot_sub,
            block_slot,
        } = by_block(&mut sorted, geometry, buffers);
        let strides = geometry.strides();
        Self {
            x: sorted.x,
            y: sorted.y,
            z: sorted.z,
            order: sorted.order,
            slot_start,
            slot_sub,
            block_slot,
            block_start,
            slot_of: sorted.tag,
            half: sorted.half,
            finder: RowFinder::Dense {
                prefix,
                cell,
                strides: [strides[0] as isize, strides[1] as isize],
            },
        }
    }

    /// Many blocks in the bounding box: the points radix-sorted by key (block's linear index,
    /// fine cell), the rows found by cursors over the occupied blocks' keys.
    pub(super) fn radix_sorted(
        points: &[Point3<f64>],
        geometry: &Geometry,
        buffers: &mut GridBuffers,
    ) -> Self {
        let n = points.len();
        let strides = geometry.strides();
        let bits = 128 - (geometry.n_cells() * 8 - 1).leading_zeros();
        let mut halves = filled(&mut buffers.scratch.halves, n, 0);
        let narrow = geometry.dims.iter().all(|&d| d * 4 <= u128::from(u32::MAX));
        let (order, runs) = if bits <= 64 && narrow {
            let (s0, s1) = (strides[0] as u64, strides[1] as u64);
            let mut keys = emptied(&mut buffers.scratch.keys);
            keys.extend(points.iter().zip(halves.iter_mut()).map(|(p, half)| {
                let h = geometry.half32(p);
                *half = half_in_block32(h);
                let b = h.map(|v| u64::from(v >> 2) + 1);
                ((b[0] * s0 + b[1] * s1 + b[2]) << 3) | u64::from(sub_cell32(h))
            }));
            let idx = std::mem::take(&mut buffers.order);
            let (keys, order) = radix_sort(keys, bits, idx, &mut buffers.scratch);
            let runs = Runs::of(keys.iter().map(|&k| u128::from(k)), n, buffers);
            buffers.scratch.keys = keys;
            (order, runs)
        } else {
            // Only for clouds millions of eps across in every direction.
            let mut pairs: Vec<(u128, u32)> = points
                .iter()
                .zip(halves.iter_mut())
                .enumerate()
                .map(|(i, (p, half))| {
                    let h = geometry.half(p);
                    *half = half_in_block(h);
                    let b = h.map(|v| u128::from(v >> 2) + 1);
                    let block = b[0] * strides[0] + b[1] * strides[1] + b[2];
                    ((block << 3) | u128::from(sub_cell(h)), i as u32)
                })
                .collect();
            pairs.sort_unstable();
            let runs = Runs::of(pairs.iter().map(|&(k, _)| k), n, buffers);
            (pairs.into_iter().map(|(_, i)| i).collect(), runs)
        };
        // All the keys, with the rows' offsets, are below 2^61 when the cells' keys fit in u64.
        let finder = if bits <= 64 {
            let mut keys = emptied(&mut buffers.keys64);
            keys.extend(runs.block_keys.iter().map(|&k| k as u64));
            keys.push(u64::MAX);
            RowFinder::Sorted64 {
                keys,
                strides: strides.map(|s| s as u64),
            }
        } else {
            let mut keys = emptied(&mut buffers.keys128);
            keys.extend_from_slice(&runs.block_keys);
            keys.push(u128::MAX);
            RowFinder::Sorted128 { keys, strides }
        };
        buffers.scratch.block_keys = runs.block_keys;
        let mut slot_of = filled(&mut buffers.slot_of, n, 0);
        for (k, w) in runs.slot_start.windows(2).enumerate() {
            slot_of[w[0] as usize..w[1] as usize].fill(k as u32);
        }
        // Every element written, in place: a loop of a few instructions keeps many of its reads
        // of `points` (in input order: mostly cache misses) in flight at once.
        let (mut x, mut y, mut z) = (
            sized(&mut buffers.x, n, 0.0),
            sized(&mut buffers.y, n, 0.0),
            sized(&mut buffers.z, n, 0.0),
        );
        let mut half = sized(&mut buffers.half, n, 0);
        let into = x.iter_mut().zip(&mut y).zip(&mut z).zip(&mut half);
        for (&i, (((x, y), z), half)) in order.iter().zip(into) {
            let p = &points[i as usize];
            (*x, *y, *z) = (p.x, p.y, p.z);
            *half = halves[i as usize];
        }
        buffers.scratch.halves = halves;
        Self {
            x,
            y,
            z,
            order,
            slot_start: runs.slot_start,
            slot_sub: runs.slot_sub,
            block_slot: runs.block_slot,
            block_start: runs.block_start,
            slot_of,
            half,
            finder,
        }
    }
}

/// The points by slab of blocks (the same block x), each tagged with its key (the slabs' starts
/// in `buffers.scratch.slab_start`). (The half cells fit in u32 with the dense index: the cells do, eight times
/// over.)
fn by_slab(points: &[Point3<f64>], geometry: &Geometry, buffers: &mut GridBuffers) -> Sorted {
    let n = points.len();
    let n_slabs = geometry.dims[0] as usize;
    let strides = geometry.strides().map(|s| s as u32);
    let mut slab_start = filled(&mut buffers.scratch.slab_start, n_slabs + 1, 0);
    for p in points {
        slab_start[geometry.half32(p)[0] as usize >> 2] += 1;
    }
    let mut total = 0;
    for s in &mut slab_start {
        let count = *s;
        *s = total;
        total += count;
    }
    let mut fill = emptied(&mut buffers.scratch.fill);
    fill.extend_from_slice(&slab_start);
    let mut sorted = Sorted::new(n, buffers);
    for (i, p) in points.iter().enumerate() {
        let h = geometry.half32(p);
        let slab = (h[0] >> 2) as usize;
        // The first slab of the grid is padding.
        let block =
            (slab as u32 + 1) * strides[0] + ((h[1] >> 2) + 1) * strides[1] + (h[2] >> 2) + 1;
        let at = &mut fill[slab];
        let key = (block << 3) | sub_cell32(h);
        sorted.put(
            *at as usize,
            (p.x, p.y, p.z, i as u32, key, half_in_block32(h)),
        );
        *at += 1;
    }
    (buffers.scratch.slab_start, buffers.scratch.fill) = (slab_start, fill);
    sorted
}

/// The dense row index, the occupied blocks and the slots of [`Grid`], from the points sorted
/// by slab.
struct Blocks {
    prefix: Vec<[u32; 2]>,
    cell: Vec<u32>,
    block_start: Vec<u32>,
    slot_start: Vec<u32>,
    slot_sub: Vec<u8>,
    block_slot: Vec<u32>,
}

/// Each slab's points by block and fine cell, in one move: counts per fine cell of the slab, then
/// the numbers of occupied blocks and of points before each block cell (the dense row index),
/// the blocks and slots in order, then the points at their places (through a copy of the slab).
/// The tags become the slots.
fn by_block(sorted: &mut Sorted, geometry: &Geometry, buffers: &mut GridBuffers) -> Blocks {
    let n = sorted.x.len();
    let n_cells = geometry.n_cells() as usize;
    let n_slabs = geometry.dims[0] as usize;
    let slab_cells = (geometry.dims[1] * geometry.dims[2]) as usize;
    let mut blocks = Blocks {
        // Every cell's entry is written below: the first slab's (padding) here, the others' in
        // the loop and after it.
        prefix: sized(&mut buffers.prefix, n_cells + 1, [0; 2]),
        cell: emptied(&mut buffers.cell),
        block_start: emptied(&mut buffers.block_start),
        slot_start: emptied(&mut buffers.slot_start),
        slot_sub: emptied(&mut buffers.slot_sub),
        block_slot: emptied(&mut buffers.block_slot),
    };
    let scratch = &mut buffers.scratch;
    let slab_start = &scratch.slab_start;
    // Per fine cell of a slab (block cell × 8 + fine cell): its points, where its next point
    // goes, its slot.
    let mut count = filled(&mut scratch.count, slab_cells * 8, 0);
    let mut fill = filled(&mut scratch.fill, slab_cells * 8, 0);
    let mut slot_id = filled(&mut scratch.slot_id, slab_cells * 8, 0);
    let mut copy = emptied(&mut scratch.copy);
    blocks.prefix[..slab_cells].fill([0; 2]);
    let mut total = 0u32;
    // (The padding slabs, first and last, have no points.)
    for s in 0..n_slabs - 1 {
        let (r0, r1) = (slab_start[s] as usize, slab_start[s + 1] as usize);
        let base = (s + 1) * slab_cells;
        for &k in &sorted.tag[r0..r1] {
            count[k as usize - base * 8] += 1;
        }
        for (c, pair) in blocks.prefix[base..base + slab_cells]
            .iter_mut()
            .enumerate()
        {
            *pair = [blocks.cell.len() as u32, total];
            let fine = &mut count[c * 8..c * 8 + 8];
            if fine.iter().all(|&k| k == 0) {
                continue;
            }
            blocks.cell.push((base + c) as u32);
            blocks.block_start.push(total);
            blocks.block_slot.push(blocks.slot_start.len() as u32);
            for (sub, k) in fine.iter_mut().enumerate() {
                if *k > 0 {
                    slot_id[c * 8 + sub] = blocks.slot_start.len() as u32;
                    fill[c * 8 + sub] = total;
                    blocks.slot_start.push(total);
                    blocks.slot_sub.push(sub as u8);
                    total += *k;
                    *k = 0;
                }
            }
        }
        copy.clear();
        copy.extend((r0..r1).map(|i| sorted.get(i)));
        for &(x, y, z, o, k, h) in &copy {
            let f = k as usize - base * 8;
            let at = &mut fill[f];
            sorted.put(*at as usize, (x, y, z, o, slot_id[f], h));
            *at += 1;
        }
    }
    (scratch.count, scratch.fill, scratch.slot_id, scratch.copy) = (count, fill, slot_id, copy);
    let n_blocks = blocks.cell.len() as u32;
    blocks.prefix[(n_slabs - 1) * slab_cells..].fill([n_blocks, total]);
    blocks.block_start.push(total);
    blocks.block_slot.push(blocks.slot_start.len() as u32);
    blocks.slot_start.push(n as u32);
    blocks
}
