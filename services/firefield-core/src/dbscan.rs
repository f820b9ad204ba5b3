//! DBSCAN with scikit-learn's semantics (SPEC section 1.2), by grid hashing and union-find.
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
    Ok(labels)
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
