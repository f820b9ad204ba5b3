//! DBSCAN on the grid ([`super::grid`]), in four sweeps over the blocks. Blocks of at most
//! `SMALL_BLOCK` points are *small* (nearly all of them in a sparse cloud), the others *big*.
//!
//! 1. **Core points** (`counting`). The pairs of points of small blocks (the same or neighbour
//!    ones) are tested one by one, once each, and counted on both sides. A fine cell with at
//!    least `min_samples` points holds only core points, with no distance computed (its points
//!    are all within eps of each other); so does the block's part of the 27 half cells around a
//!    point (a lower bound, enough for many points of a dense region). The other points of big
//!    blocks count their neighbours in contiguous runs of points, the own block first, and stop
//!    at `min_samples`; and give the points of small blocks around their neighbours in the big
//!    block. For `min_samples ≤ 2` this sweep is merged into the next one: a pair within eps
//!    makes both points core.
//! 2. **Components** (`components`). Union-find on the fine cells holding core points (all the
//!    core points of a cell are in one cluster): the pairs of small blocks, then the cells of
//!    each big block, then each big block with its neighbours, joined at the first core–core
//!    pair within eps (adjacent fine cells first) and skipped at once when both blocks are
//!    already in the same set (in a dense cloud, nearly all of them).
//! 3. **Numbering**, in the order of each cluster's lowest-indexed core point, as scikit-learn
//!    does.
//! 4. **Border points** (`border`, `min_samples ≥ 3`): each non-core point takes the lowest
//!    cluster among its core neighbours: from the pairs found by sweep 1 when it knows them all,
//!    else from the core cells around, those of a higher cluster than the best so far skipped.
//!
//! Bounding boxes of the cells (that of a lone point is itself) let a point, or a cell, skip a
//! cell it cannot reach. Every test of a pair is the brute force's: squared distance ≤ eps², in
//! f64; the boxes and the half cells only ever skip pairs beyond eps or take pairs within it.

mod border;
mod components;
mod counting;
mod tables;

use super::NOISE;
use super::grid::{Bounds, Grid, GridBuffers};
use crate::reuse::{emptied, filled};

/// Cells with at least this many points get a bounding box (that of a lone point is itself).
const BOX_MIN_POINTS: usize = 2;
/// Blocks of at most this many points are small: the pairs of points of small blocks (the same
/// or neighbours) are tested one by one, once each, as in a sparse cloud nearly all are.
const SMALL_BLOCK: usize = 4;
/// The forward rows of a small block, with the blocks between them, are scanned in two ranges
/// when they hold at most this many points.
const MERGED_POINTS: usize = 32;
/// Forward rows of a small block at most this many points apart are scanned as one.
const MERGE_GAP: usize = 4;
/// Up to this `min_samples`, the neighbours of a non-core point of a small block are kept for
/// sweep 4 (there are fewer than `min_samples`); above, the point is searched again.
const MAX_LISTED: u32 = 16;
/// No box; no core cell in a block (in `rep`).
const NONE: u32 = u32::MAX;
/// A block whose core cells are not (known to be) in one set.
const MIXED: u32 = u32::MAX - 1;

/// Union-find with path halving and union by size.
#[derive(Debug)]
struct DisjointSets {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl DisjointSets {
    /// `n` sets of one, in the vectors of `buffers`.
    fn new(n: usize, buffers: &mut Buffers) -> Self {
        let mut parent = emptied(&mut buffers.parent);
        parent.extend(0..n as u32);
        Self {
            parent,
            size: filled(&mut buffers.size, n, 1),
        }
    }

    #[inline]
    fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let grand = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = grand;
            x = grand;
        }
        x
    }

    /// Joins the sets of `a` and `b`.
    #[inline]
    fn union(&mut self, a: u32, b: u32) {
        let (mut a, mut b) = (self.find(a), self.find(b));
        if a == b {
            return;
        }
        if self.size[a as usize] < self.size[b as usize] {
            std::mem::swap(&mut a, &mut b);
        }
        self.parent[b as usize] = a;
        self.size[a as usize] += self.size[b as usize];
    }
}

/// An axis-aligned box: min x, y, z, max x, y, z.
type Aabb = [f64; 6];

/// The larger of two finite numbers (without the NaN handling of `f64::max`).
#[inline]
fn fmax(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

/// Squared distance from a point to a box, at most the squared distance (as the brute force
/// computes it) to any point in it: rounding is monotonic.
#[inline]
fn point_box_d2(p: [f64; 3], b: &Aabb) -> f64 {
    let gx = fmax(fmax(b[0] - p[0], p[0] - b[3]), 0.0);
    let gy = fmax(fmax(b[1] - p[1], p[1] - b[4]), 0.0);
    let gz = fmax(fmax(b[2] - p[2], p[2] - b[5]), 0.0);
    gx * gx + gy * gy + gz * gz
}

/// Squared distance between two boxes, at most that of any two points in them.
#[inline]
fn box_box_d2(a: &Aabb, b: &Aabb) -> f64 {
    let gx = fmax(fmax(b[0] - a[3], a[0] - b[3]), 0.0);
    let gy = fmax(fmax(b[1] - a[4], a[1] - b[4]), 0.0);
    let gz = fmax(fmax(b[2] - a[5], a[2] - b[5]), 0.0);
    gx * gx + gy * gy + gz * gz
}

/// What sweep 1 leaves to the next ones, by sorted position: pairs of points within eps (all
/// those between points of small blocks, and, for non-core points of small blocks, those with
/// big blocks), and the non-core points whose neighbours are not all known, to search.
#[derive(Debug, Default)]
struct Pairs {
    pairs: Vec<(u32, u32)>,
    /// Increasing.
    search: Vec<u32>,
}

/// The vectors of the grid and of the sweeps, kept between runs (see
/// [`super::DbscanWorkspace`]): each is taken when a sweep needs it and given back at the end.
#[derive(Debug, Default)]
pub(super) struct Buffers {
    grid: GridBuffers,
    box_of: Vec<u32>,
    boxes: Vec<Aabb>,
    core: Vec<bool>,
    n_core: Vec<u32>,
    in_big: Vec<bool>,
    /// Sweep 1's.
    count: Vec<u32>,
    pairs: Vec<(u32, u32)>,
    search: Vec<u32>,
    counts: Vec<u32>,
    unlisted: Vec<u32>,
    /// Sweep 2's.
    parent: Vec<u32>,
    size: Vec<u32>,
    rep: Vec<u32>,
    block_root: Vec<u32>,
    /// Sweeps 3 and 4's.
    root: Vec<u32>,
    first: Vec<u32>,
    root_at: Vec<u32>,
    cluster_of_root: Vec<i32>,
    slot_cluster: Vec<i32>,
    point_cluster: Vec<i32>,
    candidates: Vec<(i32, u32)>,
}

/// The grid and what the sweeps share.
struct Sweeps<'g> {
    g: &'g Grid,
    eps2: f64,
    /// The bounding box of each slot with at least `BOX_MIN_POINTS` points (index in `boxes`),
    /// or `NONE`.
    box_of: Vec<u32>,
    boxes: Vec<Aabb>,
    /// Whether each point (by sorted position) is a core point; empty while every point counts as
    /// one (`min_samples ≤ 2`, before the components).
    core: Vec<bool>,
    /// The number of core points of each slot.
    n_core: Vec<u32>,
    /// Whether each point (by sorted position) is in a big block.
    in_big: Vec<bool>,
}

impl<'g> Sweeps<'g> {
    fn new(g: &'g Grid, eps: f64, buffers: &mut Buffers) -> Self {
        let n_slots = g.n_slots();
        let mut box_of = filled(&mut buffers.box_of, n_slots, NONE);
        let mut boxes = emptied(&mut buffers.boxes);
        for (k, b) in box_of.iter_mut().enumerate() {
            let (p0, p1) = (g.slot_start[k] as usize, g.slot_start[k + 1] as usize);
            if p1 - p0 < BOX_MIN_POINTS {
                continue;
            }
            let mut bb = [
                f64::INFINITY,
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ];
            for i in p0..p1 {
                let (x, y, z) = (g.x[i], g.y[i], g.z[i]);
                bb[0] = if x < bb[0] { x } else { bb[0] };
                bb[1] = if y < bb[1] { y } else { bb[1] };
                bb[2] = if z < bb[2] { z } else { bb[2] };
                bb[3] = fmax(bb[3], x);
                bb[4] = fmax(bb[4], y);
                bb[5] = fmax(bb[5], z);
            }
            *b = boxes.len() as u32;
            boxes.push(bb);
        }
        let mut n_core = emptied(&mut buffers.n_core);
        n_core.extend(g.slot_start.windows(2).map(|w| w[1] - w[0]));
        let mut in_big = filled(&mut buffers.in_big, g.x.len(), false);
        for w in g.block_start.windows(2) {
            let (b0, b1) = (w[0] as usize, w[1] as usize);
            if b1 - b0 > SMALL_BLOCK {
                in_big[b0..b1].fill(true);
            }
        }
        Self {
            g,
            eps2: eps * eps,
            box_of,
            boxes,
            core: Vec::new(),
            n_core,
            in_big,
        }
    }

    /// Gives the sweeps' vectors back to `buffers`.
    fn recycle(self, buffers: &mut Buffers) {
        buffers.box_of = self.box_of;
        buffers.boxes = self.boxes;
        buffers.core = self.core;
        buffers.n_core = self.n_core;
        buffers.in_big = self.in_big;
    }

    #[inline]
    fn point(&self, i: usize) -> [f64; 3] {
        [self.g.x[i], self.g.y[i], self.g.z[i]]
    }

    #[inline]
    fn slot_range(&self, k: u32) -> (usize, usize) {
        (
            self.g.slot_start[k as usize] as usize,
            self.g.slot_start[k as usize + 1] as usize,
        )
    }

    /// The slots of the blocks `lo..hi`.
    #[inline]
    fn slots_of(&self, (lo, hi): (u32, u32)) -> std::ops::Range<u32> {
        self.g.block_slot[lo as usize]..self.g.block_slot[hi as usize]
    }

    /// The points of the blocks `lo..hi`.
    #[inline]
    fn points_of(&self, (lo, hi): (u32, u32)) -> (usize, usize) {
        (
            self.g.block_start[lo as usize] as usize,
            self.g.block_start[hi as usize] as usize,
        )
    }

    #[inline]
    fn aabb(&self, k: u32) -> Option<&Aabb> {
        let b = self.box_of[k as usize];
        (b != NONE).then(|| &self.boxes[b as usize])
    }

    #[inline]
    fn d2(&self, p: [f64; 3], i: usize) -> f64 {
        let (dx, dy, dz) = (p[0] - self.g.x[i], p[1] - self.g.y[i], p[2] - self.g.z[i]);
        dx * dx + dy * dy + dz * dz
    }

    /// How many of the points `lo..hi` lie within eps of `p`.
    #[inline]
    fn count_near(&self, p: [f64; 3], lo: usize, hi: usize) -> u32 {
        let (xs, ys, zs) = (&self.g.x[lo..hi], &self.g.y[lo..hi], &self.g.z[lo..hi]);
        let mut c = 0u32;
        for ((&x, &y), &z) in xs.iter().zip(ys).zip(zs) {
            let (dx, dy, dz) = (p[0] - x, p[1] - y, p[2] - z);
            c += u32::from(dx * dx + dy * dy + dz * dz <= self.eps2);
        }
        c
    }

    /// Whether a core point among `lo..hi` lies within eps of `p`; `all_core`: they all are.
    #[inline]
    fn any_near(&self, p: [f64; 3], lo: usize, hi: usize, all_core: bool) -> bool {
        if all_core {
            (lo..hi).any(|i| self.d2(p, i) <= self.eps2)
        } else {
            (lo..hi).any(|i| self.core[i] && self.d2(p, i) <= self.eps2)
        }
    }

    /// Whether the point at sorted position `i` is a core point (they all count as such while
    /// `core` is empty).
    #[inline]
    fn is_core(&self, i: usize) -> bool {
        self.core.is_empty() || self.core[i]
    }

    /// Whether all the points of slot `k` are core points.
    #[inline]
    fn all_core(&self, k: u32) -> bool {
        let (p0, p1) = self.slot_range(k);
        self.n_core[k as usize] as usize == p1 - p0
    }

    /// Whether a core point of slot `b` lies within eps of `p`.
    fn point_near_slot(&self, p: [f64; 3], b: u32) -> bool {
        if let Some(bb) = self.aabb(b) {
            if point_box_d2(p, bb) > self.eps2 {
                return false;
            }
        }
        let (q0, q1) = self.slot_range(b);
        self.any_near(p, q0, q1, self.all_core(b))
    }

    /// Whether a core point of slot `a` and one of slot `b` lie within eps of each other.
    fn slots_near(&self, a: u32, b: u32) -> bool {
        let (p0, p1) = self.slot_range(a);
        let (q0, q1) = self.slot_range(b);
        let box_b = self.aabb(b);
        // The boxes first (a lone point is its own box; two lone points are tested below).
        let apart = match (self.aabb(a), box_b) {
            (Some(box_a), Some(box_b)) => box_box_d2(box_a, box_b) > self.eps2,
            (Some(box_a), None) => point_box_d2(self.point(q0), box_a) > self.eps2,
            (None, Some(box_b)) => point_box_d2(self.point(p0), box_b) > self.eps2,
            (None, None) => false,
        };
        if apart {
            return false;
        }
        let (a_all, b_all) = (self.all_core(a), self.all_core(b));
        // Worth a test per point when `b` has more than two.
        let test_box = box_b.filter(|_| q1 - q0 > 2);
        (p0..p1).any(|i| {
            if !(a_all || self.core[i]) {
                return false;
            }
            let p = self.point(i);
            if test_box.is_some_and(|bb| point_box_d2(p, bb) > self.eps2) {
                return false;
            }
            self.any_near(p, q0, q1, b_all)
        })
    }

    /// Whether block `j` is small.
    #[inline]
    fn small(&self, j: u32) -> bool {
        let (b0, b1) = self.points_of((j, j + 1));
        b1 - b0 <= SMALL_BLOCK
    }
}

/// DBSCAN of `points` (finite, at least one, at most `MAX_RANGE_IN_EPS · eps` across), with
/// `(eps, min_samples)`, in the vectors of `buffers`: the labels into `labels` and, if given,
/// which points are core points into `core`.
pub(super) fn run(
    points: &[nalgebra::Point3<f64>],
    bounds: &Bounds,
    (eps, min_samples): (f64, usize),
    buffers: &mut Buffers,
    labels: &mut Vec<i32>,
    core_out: Option<&mut Vec<bool>>,
) {
    let n = points.len();
    let grid = Grid::new(points, bounds, eps, &mut buffers.grid);
    let g = &grid;
    let min_samples = min_samples.min(u32::MAX as usize) as u32;
    let n_slots = g.n_slots();
    let mut sweeps = Sweeps::new(g, eps, buffers);
    // Sweep 1, for min_samples ≥ 3.
    let mut found = Pairs::default();
    if min_samples >= 3 {
        (sweeps.core, found) = sweeps.core_points(min_samples, buffers);
        for (k, n_core) in sweeps.n_core.iter_mut().enumerate() {
            let (p0, p1) = (g.slot_start[k] as usize, g.slot_start[k + 1] as usize);
            *n_core = sweeps.core[p0..p1].iter().filter(|&&c| c).count() as u32;
        }
    }
    // Sweep 2.
    let mut sets = sweeps.components((min_samples >= 3).then_some(&found.pairs[..]), buffers);
    // Each slot's set, once.
    let mut root = emptied(&mut buffers.root);
    root.extend((0..n_slots as u32).map(|k| sets.find(k)));
    // For min_samples 2, the core slots are those with two points or a neighbour (a set of
    // more than one slot); for 1, all. Their points are all core points or none.
    let all_or_none = min_samples <= 2;
    if min_samples == 2 {
        for (k, n_core) in sweeps.n_core.iter_mut().enumerate() {
            if *n_core < 2 && sets.size[root[k] as usize] == 1 {
                *n_core = 0;
            }
        }
    }
    (buffers.parent, buffers.size) = (sets.parent, sets.size);
    let core = &sweeps.core;
    let core_points = |k: usize| {
        let (p0, p1) = (g.slot_start[k] as usize, g.slot_start[k + 1] as usize);
        (p0..p1).filter(move |&i| all_or_none || core[i])
    };
    // Sweep 3: clusters numbered by their lowest core index.
    let mut first = filled(&mut buffers.first, n_slots, u32::MAX);
    for (k, &r) in root.iter().enumerate() {
        if sweeps.n_core[k] == 0 {
            continue;
        }
        let lowest = core_points(k).map(|i| g.order[i]).min().unwrap_or(u32::MAX);
        first[r as usize] = first[r as usize].min(lowest);
    }
    let cluster_of_root = number(&first, n, buffers);
    buffers.first = first;
    labels.clear();
    labels.resize(n, NOISE);
    let mut slot_cluster = filled(&mut buffers.slot_cluster, n_slots, NOISE);
    let mut point_cluster = filled(
        &mut buffers.point_cluster,
        if min_samples >= 3 { n } else { 0 },
        NOISE,
    );
    for (k, (&r, slot_c)) in root.iter().zip(slot_cluster.iter_mut()).enumerate() {
        if sweeps.n_core[k] == 0 {
            continue;
        }
        let c = cluster_of_root[r as usize];
        *slot_c = c;
        for i in core_points(k) {
            labels[g.order[i] as usize] = c;
            if let Some(pc) = point_cluster.get_mut(i) {
                *pc = c;
            }
        }
    }
    (buffers.root, buffers.cluster_of_root) = (root, cluster_of_root);
    // Sweep 4.
    if min_samples >= 3 {
        let mut candidates = emptied(&mut buffers.candidates);
        sweeps.border_points(
            &found,
            (&point_cluster, &slot_cluster),
            &mut candidates,
            labels,
        );
        buffers.candidates = candidates;
    }
    (buffers.slot_cluster, buffers.point_cluster) = (slot_cluster, point_cluster);
    (buffers.pairs, buffers.search) = (found.pairs, found.search);
    if let Some(core) = core_out {
        core.clear();
        core.resize(n, false);
        for k in 0..n_slots {
            if sweeps.n_core[k] > 0 {
                for i in core_points(k) {
                    core[g.order[i] as usize] = true;
                }
            }
        }
    }
    sweeps.recycle(buffers);
    grid.recycle(&mut buffers.grid);
}

/// The cluster of each set's root, from the lowest input index of its core points (`first`,
/// `u32::MAX` for none; `n` points): numbered in that order, `NOISE` for a root without any.
fn number(first: &[u32], n: usize, buffers: &mut Buffers) -> Vec<i32> {
    let mut root_at = filled(&mut buffers.root_at, n, u32::MAX);
    for (r, &f) in first.iter().enumerate() {
        if f != u32::MAX {
            root_at[f as usize] = r as u32;
        }
    }
    let mut cluster_of_root = filled(&mut buffers.cluster_of_root, first.len(), NOISE);
    let mut next = 0i32;
    for &r in &root_at {
        if r != u32::MAX {
            cluster_of_root[r as usize] = next;
            next += 1;
        }
    }
    buffers.root_at = root_at;
    cluster_of_root
}
