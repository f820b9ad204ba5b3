//! Fire detection (SPEC sections 1.2 and 1.3): points hotter than `T_hot` are clustered with
//! DBSCAN; each cluster is fitted with the fire model; the paper's rule picks the cluster with the
//! most points as the fire.

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use crate::dbscan::{DbscanError, DbscanParams, NOISE, dbscan};
use crate::fire::{self, Fire};

/// `T_hot = 373.15 K` (100 °C).
pub const DEFAULT_HOT_K: f64 = 373.15;
/// Label of a point that is not hot, or not valid.
pub const NOT_HOT: i32 = -2;
/// Smallest fitted fire radius, m: a cluster of coincident points still has an extent.
pub const MIN_FIRE_RADIUS_M: f64 = 0.05;

/// Why detection failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DetectError {
    #[error("hot threshold must be finite, got {0}")]
    BadHotK(f64),
    #[error("{points} points but {temperatures} temperatures")]
    LengthMismatch { points: usize, temperatures: usize },
    #[error(transparent)]
    Dbscan(#[from] DbscanError),
}

/// One hot cluster with its fitted fire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cluster {
    pub id: u32,
    pub n_points: usize,
    pub centroid: [f64; 3],
    pub min: [f64; 3],
    pub max: [f64; 3],
    /// Hemisphere radius from the two largest extents of the bounding box.
    pub radius_m: f64,
    pub area_m2: f64,
    pub power_w: f64,
    pub max_temperature_k: f64,
}

impl Cluster {
    /// The fire this cluster is modelled as: a hemisphere on the box centre.
    #[must_use]
    pub fn fire(&self) -> Fire {
        Fire {
            x_m: 0.5 * (self.min[0] + self.max[0]),
            y_m: 0.5 * (self.min[1] + self.max[1]),
            radius_m: self.radius_m,
            power_w: self.power_w,
        }
    }
}

/// The result of detection on one cloud.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    pub n_points: usize,
    pub n_hot: usize,
    /// Points with a NaN or infinite coordinate, or an infinite temperature.
    pub n_invalid: usize,
    /// One label per input point: [`NOT_HOT`], [`NOISE`], or a cluster id.
    pub labels: Vec<i32>,
    pub clusters: Vec<Cluster>,
    /// The paper's pick: the id of the cluster with the most points (the lowest id on a tie).
    pub fire: Option<u32>,
}

impl Detection {
    /// Number of hot points that belong to no cluster.
    #[must_use]
    pub fn n_noise(&self) -> usize {
        self.labels.iter().filter(|&&l| l == NOISE).count()
    }

    /// The fire of the paper's pick.
    #[must_use]
    pub fn fire(&self) -> Option<Fire> {
        let id = self.fire?;
        self.clusters.iter().find(|c| c.id == id).map(Cluster::fire)
    }
}

/// Hot-point extraction, DBSCAN and the fire fit of every cluster. `temperature_k` is NaN for a
/// point without a reading (not hot, still valid).
pub fn detect(
    points: &[Point3<f64>],
    temperature_k: &[f64],
    hot_k: f64,
    params: DbscanParams,
) -> Result<Detection, DetectError> {
    if !hot_k.is_finite() {
        return Err(DetectError::BadHotK(hot_k));
    }
    if points.len() != temperature_k.len() {
        return Err(DetectError::LengthMismatch {
            points: points.len(),
            temperatures: temperature_k.len(),
        });
    }
    let mut n_invalid = 0;
    let mut hot_index = Vec::new();
    for (i, (p, &t)) in points.iter().zip(temperature_k).enumerate() {
        let valid = p.x.is_finite() && p.y.is_finite() && p.z.is_finite() && !t.is_infinite();
        if !valid {
            n_invalid += 1;
        } else if t > hot_k {
            hot_index.push(i);
        }
    }
    let hot_points: Vec<Point3<f64>> = hot_index.iter().map(|&i| points[i]).collect();
    let hot_labels = dbscan(&hot_points, params)?;
    let mut labels = vec![NOT_HOT; points.len()];
    for (&i, &l) in hot_index.iter().zip(&hot_labels) {
        labels[i] = l;
    }
    let n_clusters = hot_labels
        .iter()
        .copied()
        .max()
        .map_or(0, |m| (m + 1) as usize);
    let mut acc = vec![Accumulator::default(); n_clusters];
    for (&i, &l) in hot_index.iter().zip(&hot_labels) {
        if l >= 0 {
            acc[l as usize].add(&points[i], temperature_k[i]);
        }
    }
    let clusters: Vec<Cluster> = acc
        .iter()
        .enumerate()
        .map(|(id, a)| a.cluster(id as u32))
        .collect();
    let fire = clusters
        .iter()
        .max_by(|a, b| a.n_points.cmp(&b.n_points).then(b.id.cmp(&a.id)))
        .map(|c| c.id);
    Ok(Detection {
        n_points: points.len(),
        n_hot: hot_index.len(),
        n_invalid,
        labels,
        clusters,
        fire,
    })
}

#[derive(Debug, Clone)]
struct Accumulator {
    n: usize,
    sum: [f64; 3],
    min: [f64; 3],
    max: [f64; 3],
    max_t: f64,
}

impl Default for Accumulator {
    fn default() -> Self {
        Self {
            n: 0,
            sum: [0.0; 3],
            min: [f64::INFINITY; 3],
            max: [f64::NEG_INFINITY; 3],
            max_t: f64::NEG_INFINITY,
        }
    }
}

impl Accumulator {
    fn add(&mut self, p: &Point3<f64>, t: f64) {
        self.n += 1;
        for k in 0..3 {
            self.sum[k] += p[k];
            self.min[k] = self.min[k].min(p[k]);
            self.max[k] = self.max[k].max(p[k]);
        }
        self.max_t = self.max_t.max(t);
    }

    fn cluster(&self, id: u32) -> Cluster {
        let n = self.n as f64;
        let extents = [
            self.max[0] - self.min[0],
            self.max[1] - self.min[1],
            self.max[2] - self.min[2],
        ];
        let radius_m = fire::radius_from_extents_m(extents).max(MIN_FIRE_RADIUS_M);
        Cluster {
            id,
            n_points: self.n,
            centroid: [self.sum[0] / n, self.sum[1] / n, self.sum[2] / n],
            min: self.min,
            max: self.max,
            radius_m,
            area_m2: fire::hemisphere_area_m2(radius_m),
            power_w: fire::power_from_radius_w(radius_m),
            max_temperature_k: self.max_t,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_largest_cluster_is_the_fire() {
        let mut pts = Vec::new();
        let mut t = Vec::new();
        // A small hot blob (3 points), a large one (5 points) with a 0.6 × 0.8 footprint, cold
        // points, a NaN point, a point without a reading.
        for x in [10.0, 10.1, 10.2] {
            pts.push(Point3::new(x, 0.0, 0.0));
            t.push(500.0);
        }
        for (x, y, z) in [
            (0.0, 0.0, 0.0),
            (0.3, 0.2, 0.1),
            (0.6, 0.4, 0.2),
            (0.3, 0.8, 0.0),
            (0.2, 0.5, 0.0),
        ] {
            pts.push(Point3::new(x, y, z));
            t.push(700.0);
        }
        pts.push(Point3::new(0.1, 0.1, 0.1));
        t.push(300.0);
        pts.push(Point3::new(f64::NAN, 0.0, 0.0));
        t.push(900.0);
        pts.push(Point3::new(0.0, 0.1, 0.0));
        t.push(f64::NAN);
        let d = detect(&pts, &t, DEFAULT_HOT_K, DbscanParams::default()).unwrap();
        assert_eq!((d.n_points, d.n_hot, d.n_invalid), (11, 8, 1));
        assert_eq!(d.clusters.len(), 2);
        assert_eq!(d.fire, Some(1));
        let fire_cluster = &d.clusters[1];
        assert_eq!(fire_cluster.n_points, 5);
        assert!((fire_cluster.radius_m - 0.5).abs() < 1e-12);
        assert_eq!(fire_cluster.max_temperature_k, 700.0);
        let f = d.fire().unwrap();
        assert!((f.x_m - 0.3).abs() < 1e-12 && (f.y_m - 0.4).abs() < 1e-12);
        assert!((f.power_w - fire::power_from_radius_w(0.5)).abs() < 1e-6);
        assert_eq!(&d.labels[8..], &[NOT_HOT, NOT_HOT, NOT_HOT]);
    }

    #[test]
    fn no_hot_points_means_no_fire() {
        let d = detect(&[], &[], DEFAULT_HOT_K, DbscanParams::default()).unwrap();
        assert_eq!((d.n_hot, d.clusters.len(), d.fire), (0, 0, None));
        assert!(
            detect(
                &[Point3::origin()],
                &[],
                DEFAULT_HOT_K,
                DbscanParams::default()
            )
            .is_err()
        );
        assert!(detect(&[], &[], f64::NAN, DbscanParams::default()).is_err());
    }

    #[test]
    fn coincident_points_get_the_minimum_radius() {
        let pts = [Point3::new(1.0, 1.0, 0.0); 3];
        let d = detect(&pts, &[600.0; 3], DEFAULT_HOT_K, DbscanParams::default()).unwrap();
        assert_eq!(d.clusters[0].radius_m, MIN_FIRE_RADIUS_M);
    }
}
