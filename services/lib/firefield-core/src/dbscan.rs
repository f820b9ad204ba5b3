//! DBSCAN with scikit-learn's semantics (docs/method.md, "Hot points and DBSCAN"), by grid hashing
//! and union-find.
//!
//! A point is a core point when at least `min_samples` points, itself included, lie within
//! `eps` (Euclidean distance ≤ eps, in f64). Clusters are the connected components of core
//! points; a border point joins the cluster scikit-learn would give it: the one, among its core
//! neighbours' clusters, created first, i.e. holding the lowest-indexed core point. Cluster ids
//! are numbered in that same order, so the labels equal scikit-learn's, not only as a partition.

use std::collections::HashMap;

use nalgebra::Point3;

/// Label of a point that belongs to no cluster.
pub const NOISE: i32 = -1;

/// Why DBSCAN was not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DbscanError {
    #[error("eps must be a positive finite number of metres, got {0}")]
    BadEps(f64),
    #[error("min_samples must be at least 1, got {0}")]
    BadMinSamples(usize),
    #[error("point {index} is not finite")]
    NotFinite { index: usize },
    #[error("{0} points are more than DBSCAN accepts (at most {max})", max = u32::MAX)]
    TooMany(usize),
}

/// DBSCAN's parameters, validated on construction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DbscanParams {
    eps_m: f64,
    min_samples: usize,
}

impl DbscanParams {
    pub fn new(eps_m: f64, min_samples: usize) -> Result<Self, DbscanError> {
        if !(eps_m.is_finite() && eps_m > 0.0) {
            return Err(DbscanError::BadEps(eps_m));
        }
        if min_samples == 0 {
            return Err(DbscanError::BadMinSamples(min_samples));
        }
        Ok(Self { eps_m, min_samples })
    }

    #[must_use]
    pub fn eps_m(&self) -> f64 {
        self.eps_m
    }

    #[must_use]
    pub fn min_samples(&self) -> usize {
        self.min_samples
    }
}

impl Default for DbscanParams {
    /// The paper's `eps = 0.5 m`, `min_samples = 2`.
    fn default() -> Self {
        Self {
            eps_m: 0.5,
            min_samples: 2,
        }
    }
}

/// Union-find with path halving and union by size.
#[derive(Debug)]
struct DisjointSets {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl DisjointSets {
    fn new(n: usize) -> Self {
        Self {
            parent: (0..n as u32).collect(),
            size: vec![1; n],
        }
    }

    fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let grand = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = grand;
            x = grand;
        }
        x
    }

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

/// The points sorted into cubes of side `eps`: any two points within `eps` lie in the same or
/// adjacent cubes.
struct SpatialHash {
    /// Point indices, grouped by cube.
    order: Vec<u32>,
    /// Cube → range of `order`.
    cubes: HashMap<[i64; 3], (u32, u32)>,
}

/// The cube of side `eps` holding `p`. Saturating casts: far-away points share the outermost
/// cube, which is still correct (only slower), and no coordinate can overflow.
fn cube_key(p: &Point3<f64>, eps: f64) -> [i64; 3] {
    [
        (p.x / eps).floor() as i64,
        (p.y / eps).floor() as i64,
        (p.z / eps).floor() as i64,
    ]
}

impl SpatialHash {
    fn new(points: &[Point3<f64>], eps: f64) -> Self {
        let keys: Vec<[i64; 3]> = points.iter().map(|p| cube_key(p, eps)).collect();
        let mut order: Vec<u32> = (0..points.len() as u32).collect();
        order.sort_unstable_by_key(|&i| keys[i as usize]);
        let mut cubes = HashMap::new();
        let mut start = 0usize;
        while start < order.len() {
            let key = keys[order[start] as usize];
            let mut end = start + 1;
            while end < order.len() && keys[order[end] as usize] == key {
                end += 1;
            }
            cubes.insert(key, (start as u32, end as u32));
            start = end;
        }
        Self { order, cubes }
    }

    /// Calls `f(i, j)` once for every unordered pair of distinct points within `eps`.
    fn for_each_pair(&self, points: &[Point3<f64>], eps: f64, mut f: impl FnMut(u32, u32)) {
        let eps2 = eps * eps;
        // The 13 "forward" neighbour cubes plus the cube itself visit every pair once.
        let mut forward = Vec::with_capacity(13);
        for dx in -1i64..=1 {
            for dy in -1i64..=1 {
                for dz in -1i64..=1 {
                    if (dx, dy, dz) > (0, 0, 0) {
                        forward.push([dx, dy, dz]);
                    }
                }
            }
        }
        for (&key, &(start, end)) in &self.cubes {
            let own = &self.order[start as usize..end as usize];
            for (k, &i) in own.iter().enumerate() {
                let pi = &points[i as usize];
                for &j in &own[k + 1..] {
                    if (pi - points[j as usize]).norm_squared() <= eps2 {
                        f(i, j);
                    }
                }
            }
            for d in &forward {
                // A cube at the saturated edge has no neighbour beyond it.
                let (Some(x), Some(y), Some(z)) = (
                    key[0].checked_add(d[0]),
                    key[1].checked_add(d[1]),
                    key[2].checked_add(d[2]),
                ) else {
                    continue;
                };
                let Some(&(os, oe)) = self.cubes.get(&[x, y, z]) else {
                    continue;
                };
                let other = &self.order[os as usize..oe as usize];
                for &i in own {
                    let pi = &points[i as usize];
                    for &j in other {
                        if (pi - points[j as usize]).norm_squared() <= eps2 {
                            f(i, j);
                        }
                    }
                }
            }
        }
    }
}

/// Runs DBSCAN; returns one label per point: [`NOISE`] or a cluster id from 0.
pub fn dbscan(points: &[Point3<f64>], params: DbscanParams) -> Result<Vec<i32>, DbscanError> {
    if points.len() > u32::MAX as usize {
        return Err(DbscanError::TooMany(points.len()));
    }
    if let Some(index) = points
        .iter()
        .position(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
    {
        return Err(DbscanError::NotFinite { index });
    }
    if params.min_samples <= 2 {
        if let Some(labels) = connected_components(points, params.eps_m, params.min_samples) {
            return Ok(labels);
        }
    }
    Ok(general(points, params))
}

/// Largest `|coordinate| / eps` of the fine grid: below it, rounding in the cell assignment is
/// far smaller than the grid's safety margin (see [`connected_components`]).
const MAX_COORDINATE_IN_EPS: f64 = 1e6;
/// The fine grid is dense: at most this many cells per point (and at least 2^20 cells allowed).
const MAX_CELLS_PER_POINT: usize = 16;

/// DBSCAN for `min_samples ≤ 2`, where the clusters are the connected components of the
/// eps-neighbourhood graph (every point with a neighbour is a core point, there are no border
/// points), on a fine grid: cubes of side `eps / √3` (less a margin of 10⁻⁶ for rounding), so
/// that all the points of a cube lie within `eps` of each other and are joined without a single
/// distance computed; two cubes up to two apart are joined at the first pair within `eps`, and
/// not examined at all once they are in the same component. `None` when the points are too
/// spread out for a dense grid (or too far from the origin for the margin to hold): the general
/// algorithm then runs.
fn connected_components(points: &[Point3<f64>], eps: f64, min_samples: usize) -> Option<Vec<i32>> {
    let n = points.len();
    let side = eps / 3f64.sqrt() * (1.0 - 1e-6);
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for p in points {
        lo = [lo[0].min(p.x), lo[1].min(p.y), lo[2].min(p.z)];
        hi = [hi[0].max(p.x), hi[1].max(p.y), hi[2].max(p.z)];
    }
    let limit = MAX_COORDINATE_IN_EPS * eps;
    if !(lo.iter().chain(&hi).all(|v| v.abs() <= limit)) {
        return None;
    }
    // Two cells of padding on every side, so that neighbour offsets never leave the grid.
    let mut dims = [0usize; 3];
    for axis in 0..3 {
        dims[axis] = ((hi[axis] - lo[axis]) / side).floor() as usize + 5;
    }
    let n_cells = dims[0]
        .checked_mul(dims[1])
        .and_then(|c| c.checked_mul(dims[2]))
        .filter(|&c| c <= (MAX_CELLS_PER_POINT * n).max(1 << 20) && c < u32::MAX as usize)?;
    let (sy, sx) = (dims[2], dims[1] * dims[2]);
    // The quotients are not negative: truncation is the floor (and much cheaper than `floor`
    // without SSE4.1).
    let cell_of = |p: &Point3<f64>| {
        let ix = ((p.x - lo[0]) / side) as usize + 2;
        let iy = ((p.y - lo[1]) / side) as usize + 2;
        let iz = ((p.z - lo[2]) / side) as usize + 2;
        ix * sx + iy * sy + iz
    };
    // Counting sort of the points by cell. The occupied cells are numbered in the order of their
    // index ("slots", a few per cent of the cells): `slot_of[c]` is cell c's slot plus one (0:
    // empty), and the points of slot k are `sorted[start[k]..start[k + 1]]`. The union-find and
    // the flags work on the slots, compact enough to stay in the cache.
    let cell: Vec<u32> = points.iter().map(|p| cell_of(p) as u32).collect();
    let mut count = vec![0u32; n_cells];
    for &c in &cell {
        count[c as usize] += 1;
    }
    let mut slot_of = vec![0u32; n_cells];
    let mut occupied: Vec<u32> = Vec::new();
    let mut start: Vec<u32> = Vec::new();
    let mut total = 0u32;
    for (c, (&k, slot)) in count.iter().zip(slot_of.iter_mut()).enumerate() {
        if k > 0 {
            occupied.push(c as u32);
            start.push(total);
            *slot = occupied.len() as u32;
            total += k;
        }
    }
    start.push(total);
    let n_slots = occupied.len();
    // Where the next point of each slot goes; then each point's slot.
    let mut fill: Vec<u32> = start[..n_slots].to_vec();
    let mut sorted = vec![[0.0f64; 3]; n];
    let mut point_slot = Vec::with_capacity(n);
    for (p, &c) in points.iter().zip(&cell) {
        let k = slot_of[c as usize] as usize - 1;
        point_slot.push(k as u32);
        let at = &mut fill[k];
        sorted[*at as usize] = [p.x, p.y, p.z];
        *at += 1;
    }
    // Slots joined so far; `linked`: the slot's points have a neighbour in another cell.
    let mut sets = DisjointSets::new(n_slots);
    let mut linked = vec![false; n_slots];
    let (adjacent, farther) = forward_offsets(sx as i64, sy as i64);
    let eps2 = eps * eps;
    let near = |a: &[[f64; 3]], b: &[[f64; 3]]| {
        a.iter().any(|p| {
            b.iter().any(|q| {
                let (dx, dy, dz) = (p[0] - q[0], p[1] - q[1], p[2] - q[2]);
                dx * dx + dy * dy + dz * dz <= eps2
            })
        })
    };
    let range = |k: usize| start[k] as usize..start[k + 1] as usize;
    for forward in [&adjacent, &farther] {
        for (a, &cell_a) in occupied.iter().enumerate() {
            let mut root_a = sets.find(a as u32);
            for &offset in forward {
                // In the grid: two cells of padding on every side.
                let b_cell = (i64::from(cell_a) + offset) as usize;
                let b = slot_of[b_cell];
                if b == 0 {
                    continue;
                }
                let b = b - 1;
                if sets.find(b) == root_a {
                    continue;
                }
                if near(&sorted[range(a)], &sorted[range(b as usize)]) {
                    sets.union(a as u32, b);
                    root_a = sets.find(a as u32);
                    linked[a] = true;
                    linked[b as usize] = true;
                }
            }
        }
    }
    let core = |k: usize| min_samples <= 1 || linked[k] || start[k + 1] - start[k] >= 2;
    Some(label_slots(&point_slot, core, &mut sets))
}

/// The label of every point from its slot (`point_slot`): [`NOISE`] unless its slot is `core`,
/// else its component's, the components numbered in the order of their lowest core index, as
/// scikit-learn does.
fn label_slots(
    point_slot: &[u32],
    core: impl Fn(usize) -> bool,
    sets: &mut DisjointSets,
) -> Vec<i32> {
    let mut root_label = vec![NOISE; sets.parent.len()];
    let mut next = 0;
    let mut labels = vec![NOISE; point_slot.len()];
    for (label, &k) in labels.iter_mut().zip(point_slot) {
        if !core(k as usize) {
            continue;
        }
        let root = sets.find(k) as usize;
        if root_label[root] == NOISE {
            root_label[root] = next;
            next += 1;
        }
        *label = root_label[root];
    }
    labels
}

/// The 62 "forward" offsets of the 5 × 5 × 5 neighbourhood of a fine cell (strides `sx`, `sy`,
/// 1), which visit every pair of cells once: the 13 adjacent ones (whose pairs nearly always hold
/// a point pair within eps), and the 49 farther ones, examined once the adjacent ones have joined
/// most of each component.
fn forward_offsets(sx: i64, sy: i64) -> (Vec<i64>, Vec<i64>) {
    let (mut adjacent, mut farther) = (Vec::with_capacity(13), Vec::with_capacity(49));
    for dx in -2i64..=2 {
        for dy in -2i64..=2 {
            for dz in -2i64..=2 {
                if (dx, dy, dz) > (0, 0, 0) {
                    let offset = dx * sx + dy * sy + dz;
                    if dx.abs().max(dy.abs()).max(dz.abs()) == 1 {
                        adjacent.push(offset);
                    } else {
                        farther.push(offset);
                    }
                }
            }
        }
    }
    (adjacent, farther)
}

/// DBSCAN for any `min_samples`, on cubes of side `eps`.
fn general(points: &[Point3<f64>], params: DbscanParams) -> Vec<i32> {
    let n = points.len();
    let eps = params.eps_m;
    let hash = SpatialHash::new(points, eps);
    // Neighbour counts, self included.
    let mut count = vec![1u32; n];
    let mut sets = DisjointSets::new(n);
    let min_samples = params.min_samples as u32;
    if min_samples <= 2 {
        // Every point with one neighbour is core: components of the neighbourhood graph.
        hash.for_each_pair(points, eps, |i, j| {
            count[i as usize] += 1;
            count[j as usize] += 1;
            sets.union(i, j);
        });
    } else {
        hash.for_each_pair(points, eps, |i, j| {
            count[i as usize] += 1;
            count[j as usize] += 1;
        });
        hash.for_each_pair(points, eps, |i, j| {
            if count[i as usize] >= min_samples && count[j as usize] >= min_samples {
                sets.union(i, j);
            }
        });
    }
    let core: Vec<bool> = count.iter().map(|&c| c >= min_samples).collect();
    // Number the components in the order of their lowest core index, as scikit-learn does.
    let mut root_label: HashMap<u32, i32> = HashMap::new();
    let mut labels = vec![NOISE; n];
    for i in 0..n {
        if !core[i] {
            continue;
        }
        let root = sets.find(i as u32);
        let next = root_label.len() as i32;
        labels[i] = *root_label.entry(root).or_insert(next);
    }
    if min_samples > 2 {
        // Border points: the lowest-numbered cluster among their core neighbours.
        hash.for_each_pair(points, eps, |i, j| {
            let (i, j) = (i as usize, j as usize);
            for (border, other) in [(i, j), (j, i)] {
                if !core[border] && core[other] {
                    let candidate = labels[other];
                    if labels[border] == NOISE || candidate < labels[border] {
                        labels[border] = candidate;
                    }
                }
            }
        });
    }
    labels
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Brute force over all pairs: connected components of core points numbered by their lowest
    /// core index; a border point takes the lowest cluster number among its core neighbours.
    fn brute(points: &[Point3<f64>], eps: f64, min_samples: usize) -> Vec<i32> {
        let n = points.len();
        let near = |i: usize, j: usize| (points[i] - points[j]).norm_squared() <= eps * eps;
        let core: Vec<bool> = (0..n)
            .map(|i| (0..n).filter(|&j| near(i, j)).count() >= min_samples)
            .collect();
        let mut labels = vec![NOISE; n];
        let mut next = 0;
        for s in 0..n {
            if !core[s] || labels[s] != NOISE {
                continue;
            }
            // Flood the component of core points from s.
            let mut stack = vec![s];
            labels[s] = next;
            while let Some(i) = stack.pop() {
                for j in 0..n {
                    if core[j] && labels[j] == NOISE && near(i, j) {
                        labels[j] = next;
                        stack.push(j);
                    }
                }
            }
            next += 1;
        }
        for b in 0..n {
            if core[b] {
                continue;
            }
            labels[b] = (0..n)
                .filter(|&j| core[j] && near(b, j))
                .map(|j| labels[j])
                .min()
                .unwrap_or(NOISE);
        }
        labels
    }

    #[test]
    fn two_blobs_and_noise() {
        let mut pts = Vec::new();
        for i in 0..10 {
            pts.push(Point3::new(f64::from(i) * 0.1, 0.0, 0.0));
            pts.push(Point3::new(10.0 + f64::from(i) * 0.1, 0.0, 0.0));
        }
        pts.push(Point3::new(5.0, 5.0, 5.0));
        let labels = dbscan(&pts, DbscanParams::default()).unwrap();
        assert_eq!(labels[0], 0);
        assert_eq!(labels[1], 1);
        assert!(labels.iter().step_by(2).take(10).all(|&l| l == 0));
        assert_eq!(labels[20], NOISE);
    }

    #[test]
    fn eps_is_inclusive() {
        let pts = [Point3::new(0.0, 0.0, 0.0), Point3::new(0.5, 0.0, 0.0)];
        assert_eq!(dbscan(&pts, DbscanParams::default()).unwrap(), vec![0, 0]);
        let pts = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.500_000_1, 0.0, 0.0),
        ];
        assert_eq!(
            dbscan(&pts, DbscanParams::default()).unwrap(),
            vec![NOISE, NOISE]
        );
    }

    #[test]
    fn negative_coordinates_hash_to_the_right_cubes() {
        let pts = [Point3::new(-0.1, -0.1, -0.1), Point3::new(0.1, 0.1, 0.1)];
        assert_eq!(cube_key(&pts[0], 0.5), [-1, -1, -1]);
        assert_eq!(cube_key(&pts[1], 0.5), [0, 0, 0]);
        assert_eq!(dbscan(&pts, DbscanParams::default()).unwrap(), vec![0, 0]);
    }

    #[test]
    fn border_points_go_to_the_first_cluster() {
        // Two cores groups (3 points each) with a border point between them, min_samples 3.
        let pts = [
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.1, 0.0, 0.0),
            Point3::new(0.2, 0.0, 0.0),
            Point3::new(0.6, 0.0, 0.0), // border: near 0.2 and 1.0 only
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(1.1, 0.0, 0.0),
            Point3::new(1.2, 0.0, 0.0),
        ];
        let labels = dbscan(&pts, DbscanParams::new(0.45, 3).unwrap()).unwrap();
        assert_eq!(labels, brute(&pts, 0.45, 3));
        assert_eq!(labels[3], 0);
    }

    #[test]
    fn edge_cases() {
        assert!(dbscan(&[], DbscanParams::default()).unwrap().is_empty());
        let one = [Point3::new(1.0, 2.0, 3.0)];
        assert_eq!(dbscan(&one, DbscanParams::default()).unwrap(), vec![NOISE]);
        assert_eq!(
            dbscan(&one, DbscanParams::new(0.5, 1).unwrap()).unwrap(),
            vec![0]
        );
        assert!(dbscan(&[Point3::new(f64::NAN, 0.0, 0.0)], DbscanParams::default()).is_err());
        assert!(DbscanParams::new(0.0, 2).is_err());
        assert!(DbscanParams::new(0.5, 0).is_err());
        // Huge coordinates neither overflow nor merge far points.
        let far = [Point3::new(1e300, 0.0, 0.0), Point3::new(-1e300, 0.0, 0.0)];
        assert_eq!(
            dbscan(&far, DbscanParams::default()).unwrap(),
            vec![NOISE, NOISE]
        );
    }

    /// A seeded cloud: `n_blobs` flames of `spread_m` plus uniform noise over `extent_m`.
    fn cloud(
        seed: u64,
        n: usize,
        n_blobs: usize,
        spread_m: f64,
        extent_m: f64,
    ) -> Vec<Point3<f64>> {
        let mut rng = crate::rng::SplitMix64::new(seed);
        let centres: Vec<[f64; 3]> = (0..n_blobs.max(1))
            .map(|_| {
                [
                    rng.range(0.0, extent_m),
                    rng.range(0.0, extent_m),
                    rng.range(0.0, 2.0),
                ]
            })
            .collect();
        (0..n)
            .map(|i| {
                if i % 5 == 4 || n_blobs == 0 {
                    Point3::new(
                        rng.range(0.0, extent_m),
                        rng.range(0.0, extent_m),
                        rng.range(0.0, 2.0),
                    )
                } else {
                    let c = centres[i % centres.len()];
                    Point3::new(
                        c[0] + rng.range(-spread_m, spread_m),
                        c[1] + rng.range(-spread_m, spread_m),
                        c[2] + rng.range(-spread_m, spread_m),
                    )
                }
            })
            .collect()
    }

    #[test]
    fn the_fine_grid_equals_the_brute_force_on_dense_and_sparse_clouds() {
        // Very dense (thousands of points per eps-ball), dense, sparse, and everything at once.
        for (seed, n, blobs, spread, extent) in [
            (1, 3000, 1, 0.3, 1.0),
            (2, 3000, 3, 0.05, 4.0),
            (3, 2500, 20, 1.0, 30.0),
            (4, 2000, 0, 0.0, 25.0),
            (5, 3000, 7, 0.4, 8.0),
        ] {
            let pts = cloud(seed, n, blobs, spread, extent);
            for min_samples in [1, 2] {
                let params = DbscanParams::new(0.5, min_samples).unwrap();
                let labels = dbscan(&pts, params).unwrap();
                assert_eq!(
                    labels,
                    brute(&pts, 0.5, min_samples),
                    "seed {seed}, min_samples {min_samples}"
                );
                assert!(connected_components(&pts, 0.5, min_samples).is_some());
            }
        }
    }

    #[test]
    fn the_fine_grid_equals_the_general_algorithm_on_large_clouds() {
        for (seed, n, blobs, spread) in [
            (10, 60_000, 30, 1.0),
            (11, 30_000, 2, 0.4),
            (12, 40_000, 0, 0.0),
        ] {
            let pts = cloud(seed, n, blobs, spread, 60.0);
            let params = DbscanParams::default();
            let fast = connected_components(&pts, 0.5, 2).unwrap();
            assert_eq!(fast, general(&pts, params), "seed {seed}");
            assert!(fast.contains(&NOISE) || blobs > 0);
        }
    }

    #[test]
    fn points_exactly_eps_apart_across_fine_cells_are_joined() {
        // Along each axis and the diagonals, at eps and just beyond it: the fine grid joins
        // exactly the pairs within eps, in f64, as the general algorithm does.
        let eps = 0.5f64;
        let mut pts = Vec::new();
        for (k, d) in [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.6, 0.8, 0.0],
            [0.0, 0.6, 0.8],
        ]
        .iter()
        .enumerate()
        {
            let base = Point3::new(10.0 * k as f64, 3.3, -1.7);
            pts.push(base);
            pts.push(base + nalgebra::Vector3::new(d[0], d[1], d[2]) * eps);
            let far = Point3::new(10.0 * k as f64 + 5.0, 3.3, -1.7);
            pts.push(far);
            pts.push(far + nalgebra::Vector3::new(d[0], d[1], d[2]) * (eps * (1.0 + 1e-12)));
        }
        let params = DbscanParams::new(eps, 2).unwrap();
        assert_eq!(dbscan(&pts, params).unwrap(), brute(&pts, eps, 2));
        assert_eq!(dbscan(&pts, params).unwrap(), general(&pts, params));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        /// Dense clouds (up to 400 points in a box a few eps across), random eps.
        #[test]
        fn equals_brute_force_on_dense_clouds(
            raw in proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0), 0..400),
            size in 0.05f64..3.0,
            eps in 0.05f64..1.0,
            min_samples in 1usize..=2,
        ) {
            let pts: Vec<Point3<f64>> =
                raw.iter().map(|&(x, y, z)| Point3::new(x * size, y * size - 7.0, z * size)).collect();
            let params = DbscanParams::new(eps, min_samples).unwrap();
            prop_assert_eq!(dbscan(&pts, params).unwrap(), brute(&pts, eps, min_samples));
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]
        #[test]
        fn equals_brute_force_connected_components(
            raw in proptest::collection::vec((-3.0f64..3.0, -3.0f64..3.0, -1.0f64..1.0), 0..120),
            eps in 0.1f64..1.0,
            min_samples in 1usize..5,
        ) {
            let pts: Vec<Point3<f64>> = raw.iter().map(|&(x, y, z)| Point3::new(x, y, z)).collect();
            let params = DbscanParams::new(eps, min_samples).unwrap();
            prop_assert_eq!(dbscan(&pts, params).unwrap(), brute(&pts, eps, min_samples));
        }
    }
}
