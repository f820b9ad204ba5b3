//! DBSCAN with scikit-learn's semantics (docs/method.md, "Hot points and DBSCAN"), by the exact
//! grid-based algorithm: in time and memory linear in the number of points, but for clusters
//! packed just beyond eps of each other (the closest-pair tests between two cells can then take
//! the product of their sizes; no exact algorithm is known to avoid that in 3D).
//!
//! A point is a core point when at least `min_samples` points, itself included, lie within
//! `eps` (Euclidean distance ≤ eps, in f64: squared distance ≤ eps², as computed by
//! `(p - q).norm_squared() <= eps * eps`). Clusters are the connected components of core
//! points; a border point joins the cluster scikit-learn would give it: the one, among its core
//! neighbours' clusters, created first, i.e. holding the lowest-indexed core point. Cluster ids
//! are numbered in that same order, so the labels equal scikit-learn's, not only as a partition.
//!
//! `grid` sorts the points into fine cells of side `eps / √3` (all the points of one are
//! within eps of each other), grouped in blocks of 2 × 2 × 2 cells (the neighbours of a point lie
//! in the 27 blocks around its own); `cluster` finds the core points, joins their cells with
//! union-find, numbers the clusters and labels the border points. A cloud too wide for the
//! precision of the cell assignment (more than 10¹² eps across) is first split at its gaps wider
//! than `2 eps` (`split_at_gaps`), and each part is clustered alone.
//!
//! The labels are exactly the brute force's for every eps whose square is a normal number (from
//! about 10⁻¹⁵⁴ to 10¹⁵⁴); an infinite eps² makes every pair neighbours. Below, where the squares
//! underflow, "within eps" in f64 stops being a distance, and the labels follow the geometric
//! one.

mod cluster;
mod grid;
#[cfg(test)]
mod tests;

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

/// Runs DBSCAN; returns one label per point: [`NOISE`] or a cluster id from 0. A caller that
/// clusters again and again keeps a [`DbscanWorkspace`] instead.
pub fn dbscan(points: &[Point3<f64>], params: DbscanParams) -> Result<Vec<i32>, DbscanError> {
    let mut workspace = DbscanWorkspace::new();
    workspace.run(points, params)?;
    Ok(workspace.labels)
}

/// What DBSCAN keeps from one run to the next: its vectors (13–27 MB for 200k points) and the
/// last labels. A service that clusters every frame keeps one, so that this memory is
/// allocated, and its pages mapped by the kernel, once rather than at every frame: a fresh
/// vector costs a page fault per 4 KiB on first touch, and on the sparse scatter of 200k points
/// those faults took about 12 ms of a 30 ms call (docs/performance.md).
#[derive(Debug, Default)]
pub struct DbscanWorkspace {
    buffers: cluster::Buffers,
    labels: Vec<i32>,
}

impl DbscanWorkspace {
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Runs DBSCAN: one label per point, [`NOISE`] or a cluster id from 0, the same as
    /// [`dbscan`]'s. They stay in the workspace until its next run.
    pub fn run(
        &mut self,
        points: &[Point3<f64>],
        params: DbscanParams,
    ) -> Result<&[i32], DbscanError> {
        self.labels.clear();
        if points.len() > u32::MAX as usize {
            return Err(DbscanError::TooMany(points.len()));
        }
        if let Some(index) = points
            .iter()
            .position(|p| !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()))
        {
            return Err(DbscanError::NotFinite { index });
        }
        if points.is_empty() {
            return Ok(&self.labels);
        }
        let (eps, min_samples) = (params.eps_m, params.min_samples);
        if (eps * eps).is_infinite() {
            // Every squared distance, even an infinite one, is at most eps²: one neighbourhood.
            let label = if points.len() >= min_samples {
                0
            } else {
                NOISE
            };
            self.labels.resize(points.len(), label);
            return Ok(&self.labels);
        }
        let bounds = grid::Bounds::of(points.iter());
        if bounds.range() / eps <= grid::MAX_RANGE_IN_EPS {
            cluster::run(
                points,
                &bounds,
                (eps, min_samples),
                &mut self.buffers,
                &mut self.labels,
                None,
            );
        } else {
            self.labels = self.split_run(points, eps, min_samples);
        }
        Ok(&self.labels)
    }

    /// DBSCAN of a cloud too wide for one grid: parts with no point within eps of another part,
    /// each narrow enough, clustered alone, their clusters then numbered together by their
    /// lowest core index (within a part, the order of its clusters is the same, so a border
    /// point's lowest cluster stays the lowest).
    fn split_run(&mut self, points: &[Point3<f64>], eps: f64, min_samples: usize) -> Vec<i32> {
        let parts = split_at_gaps(points, eps);
        let mut labels = vec![NOISE; points.len()];
        // (lowest core index, part, local id) of every cluster.
        let mut clusters: Vec<(u32, usize, i32)> = Vec::new();
        let mut local: Vec<(Vec<i32>, Vec<bool>)> = Vec::with_capacity(parts.len());
        for (k, part) in parts.iter().enumerate() {
            let sub: Vec<Point3<f64>> = part.iter().map(|&i| points[i as usize]).collect();
            let (part_labels, core) = if sub.len() <= SMALL_PART {
                // (A tiny eps can leave many lone points.)
                pairwise(&sub, eps, min_samples)
            } else {
                let bounds = grid::Bounds::of(sub.iter());
                let (mut part_labels, mut core) = (Vec::new(), Vec::new());
                cluster::run(
                    &sub,
                    &bounds,
                    (eps, min_samples),
                    &mut self.buffers,
                    &mut part_labels,
                    Some(&mut core),
                );
                (part_labels, core)
            };
            let mut seen = 0;
            for ((&i, &l), &c) in part.iter().zip(&part_labels).zip(&core) {
                // The parts' indices are increasing: the first core point of cluster l comes
                // first.
                if c && l == seen {
                    clusters.push((i, k, l));
                    seen += 1;
                }
            }
            local.push((part_labels, core));
        }
        clusters.sort_unstable();
        let mut global: Vec<Vec<i32>> = local
            .iter()
            .map(|(l, _)| vec![NOISE; l.iter().copied().max().map_or(0, |m| (m + 1) as usize)])
            .collect();
        for (id, &(_, k, l)) in clusters.iter().enumerate() {
            global[k][l as usize] = id as i32;
        }
        for ((part, (part_labels, _)), ids) in parts.iter().zip(&local).zip(&global) {
            for (&i, &l) in part.iter().zip(part_labels) {
                if l != NOISE {
                    labels[i as usize] = ids[l as usize];
                }
            }
        }
        labels
    }
}

/// Parts of a split cloud with at most this many points are clustered pair by pair.
const SMALL_PART: usize = 32;

/// DBSCAN of a few points, pair by pair: the labels and which points are core points.
fn pairwise(points: &[Point3<f64>], eps: f64, min_samples: usize) -> (Vec<i32>, Vec<bool>) {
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
        if !core[b] {
            labels[b] = (0..n)
                .filter(|&j| core[j] && near(b, j))
                .map(|j| labels[j])
                .min()
                .unwrap_or(NOISE);
        }
    }
    (labels, core)
}

/// The points (their indices, increasing in each part) split into parts narrower than
/// `MAX_RANGE_IN_EPS · eps`, by cutting along an axis wherever consecutive coordinates are more
/// than `2 eps` apart: no point is then within eps of a point of another part (rounding is
/// monotonic). A part with no such gap along any axis spans at most `2 eps` per point, far below
/// the limit.
fn split_at_gaps(points: &[Point3<f64>], eps: f64) -> Vec<Vec<u32>> {
    let coordinate = |i: u32, axis: usize| points[i as usize].coords[axis];
    let mut done = Vec::new();
    // (part, axis to cut next, axes tried in a row without a cut)
    let mut work = vec![(
        (0..points.len() as u32).collect::<Vec<u32>>(),
        0usize,
        0usize,
    )];
    while let Some((mut part, axis, tried)) = work.pop() {
        let narrow = grid::Bounds::of(part.iter().map(|&i| &points[i as usize])).range() / eps
            <= grid::MAX_RANGE_IN_EPS;
        if narrow || tried == 3 {
            part.sort_unstable();
            done.push(part);
            continue;
        }
        part.sort_unstable_by(|&a, &b| coordinate(a, axis).total_cmp(&coordinate(b, axis)));
        let mut pieces = Vec::new();
        let mut start = 0;
        for k in 1..part.len() {
            if coordinate(part[k], axis) - coordinate(part[k - 1], axis) > 2.0 * eps {
                pieces.push(part[start..k].to_vec());
                start = k;
            }
        }
        let next = (axis + 1) % 3;
        if start == 0 {
            work.push((part, next, tried + 1));
        } else {
            pieces.push(part[start..].to_vec());
            work.extend(pieces.into_iter().map(|p| (p, next, 0)));
        }
    }
    done
}
