//! Fire detection (docs/method.md): points hotter than `T_hot` are clustered with
//! DBSCAN; each cluster is fitted with the fire model; the paper's rule picks the cluster with the
//! most points as the fire. [`FireRule`] is this crate's rule for which clusters are fires when
//! there may be more than one (the services, `firefield field --all-clusters`).

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use crate::dbscan::{DbscanError, DbscanParams, DbscanWorkspace, NOISE};
use crate::fire::{self, Extent, Fire};

/// `T_hot = 373.15 K` (100 °C).
pub const DEFAULT_HOT_K: f64 = 373.15;
/// Label of a point that is not hot, or not valid.
pub const NOT_HOT: i32 = -2;
/// Smallest fitted fire radius, m: a cluster of coincident points still has an extent.
pub const MIN_FIRE_RADIUS_M: f64 = 0.05;

/// [`FireRule::min_points`] by default. Blobs of stereo outliers (mismatched features and
/// edges that take a hot pixel's temperature) come in groups of a few points; a flame in the
/// thermal camera's view gives far more, out to the 8 m to which perception trusts the camera.
/// In the simulator (160 × 120 thermal pixels, the paper's 0.5 × 0.4 m device) the flame gives
/// at least 105 points at 8 m (70 at 9 m, hundreds within 5 m), and outlier blobs have at most
/// 10 points with the robot 1.2 m or more from the device (from 1 m, inside the fire's safe
/// distance, one blob in 400 frames reached 25). 20 lies between the two, nearer the noise: a
/// fire left out is the more dangerous error, and a fire of a quarter of the device's footprint
/// should still pass at 8 m.
pub const DEFAULT_MIN_FIRE_POINTS: usize = 20;
/// [`FireRule::min_radius_m`] by default, m: no floor beyond the fit's own
/// [`MIN_FIRE_RADIUS_M`]. Size does not tell noise from fire (outlier blobs are scattered, so
/// their boxes are large), and a small fire still burns a robot that comes close.
pub const DEFAULT_MIN_FIRE_RADIUS_M: f64 = 0.0;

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

/// Why a [`FireRule`] could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FireRuleError {
    #[error("the minimum number of fire points must be at least 1, got 0")]
    NoPoints,
    #[error("the minimum fire radius must be finite and not negative, got {0} m")]
    BadRadius(f64),
}

/// Which hot clusters are fires: every cluster with at least `min_points` points whose fitted
/// radius is at least `min_radius_m` (and whose fit is finite).
///
/// The paper takes only the cluster with the most points ([`Detection::fire`]): its experiments
/// had one fire. A real fire is rarely one blob: several objects burn, a fire spreads, two
/// devices are lit; each must be modelled, or the planner routes the robot past the ones left
/// out. Modelling a noise blob as a fire costs a detour; leaving a fire out can cost the robot.
/// So the field service, and `firefield field --all-clusters`, model every cluster that passes
/// this rule, and its defaults ([`DEFAULT_MIN_FIRE_POINTS`], [`DEFAULT_MIN_FIRE_RADIUS_M`]) reject
/// only what is known to be noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FireRule {
    min_points: usize,
    min_radius_m: f64,
}

impl Default for FireRule {
    fn default() -> Self {
        Self {
            min_points: DEFAULT_MIN_FIRE_POINTS,
            min_radius_m: DEFAULT_MIN_FIRE_RADIUS_M,
        }
    }
}

impl FireRule {
    /// A rule taking clusters of at least `min_points` points (≥ 1) and a fitted radius of at
    /// least `min_radius_m` (finite, ≥ 0; every fit is at least [`MIN_FIRE_RADIUS_M`]).
    pub fn new(min_points: usize, min_radius_m: f64) -> Result<Self, FireRuleError> {
        if min_points == 0 {
            return Err(FireRuleError::NoPoints);
        }
        if !(min_radius_m.is_finite() && min_radius_m >= 0.0) {
            return Err(FireRuleError::BadRadius(min_radius_m));
        }
        Ok(Self {
            min_points,
            min_radius_m,
        })
    }

    /// The fewest points a fire's cluster has.
    #[must_use]
    pub fn min_points(&self) -> usize {
        self.min_points
    }

    /// The smallest fitted radius of a fire, m.
    #[must_use]
    pub fn min_radius_m(&self) -> f64 {
        self.min_radius_m
    }

    /// Whether `cluster` is a fire. A fit that is not finite is never one (a NaN radius fails
    /// the comparison).
    #[must_use]
    pub fn is_fire(&self, cluster: &Cluster) -> bool {
        let f = cluster.fire();
        cluster.n_points >= self.min_points
            && cluster.radius_m >= self.min_radius_m
            && f.x_m.is_finite()
            && f.y_m.is_finite()
            && f.radius_m.is_finite()
    }

    /// The clusters that are fires, in their order.
    #[must_use]
    pub fn fires<'a>(&self, clusters: &'a [Cluster]) -> Vec<&'a Cluster> {
        clusters.iter().filter(|c| self.is_fire(c)).collect()
    }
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
    /// The cluster `id` of `n_points` points with that centroid, bounding box and hottest point,
    /// fitted with the fire model (docs/method.md, "The fire fit and the power model"): the
    /// hemisphere's radius from the box's two largest extents, at least [`MIN_FIRE_RADIUS_M`].
    /// Detection fits its clusters with it, and the field node the clusters it receives.
    #[must_use]
    pub fn from_box(
        id: u32,
        n_points: usize,
        centroid: [f64; 3],
        min: [f64; 3],
        max: [f64; 3],
        max_temperature_k: f64,
    ) -> Self {
        let extents = [max[0] - min[0], max[1] - min[1], max[2] - min[2]];
        let radius_m = fire::radius_from_extents_m(extents).max(MIN_FIRE_RADIUS_M);
        Self {
            id,
            n_points,
            centroid,
            min,
            max,
            radius_m,
            area_m2: fire::hemisphere_area_m2(radius_m),
            power_w: fire::power_from_radius_w(radius_m),
            max_temperature_k,
        }
    }

    /// The fire this cluster is modelled as: a hemisphere on the box centre.
    #[must_use]
    pub fn fire(&self) -> Fire {
        Fire {
            x_m: 0.5 * (self.min[0] + self.max[0]),
            y_m: 0.5 * (self.min[1] + self.max[1]),
            radius_m: self.radius_m,
            power_w: self.power_w,
            extent_m: Some(Extent {
                min_xy_m: [self.min[0], self.min[1]],
                max_xy_m: [self.max[0], self.max[1]],
            }),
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
/// point without a reading (not hot, still valid). A caller that detects frame after frame
/// keeps a [`DetectWorkspace`] and calls [`detect_with`].
pub fn detect(
    points: &[Point3<f64>],
    temperature_k: &[f64],
    hot_k: f64,
    params: DbscanParams,
) -> Result<Detection, DetectError> {
    detect_with(
        &mut DetectWorkspace::default(),
        points,
        temperature_k,
        hot_k,
        params,
    )
}

/// What [`detect_with`] keeps from one cloud to the next: DBSCAN's [`DbscanWorkspace`] and the
/// hot points.
#[derive(Debug, Default)]
pub struct DetectWorkspace {
    dbscan: DbscanWorkspace,
    hot_index: Vec<usize>,
    hot_points: Vec<Point3<f64>>,
}

/// [`detect`] in the vectors of `workspace`: the same detection.
pub fn detect_with(
    workspace: &mut DetectWorkspace,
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
    let hot_index = &mut workspace.hot_index;
    hot_index.clear();
    for (i, (p, &t)) in points.iter().zip(temperature_k).enumerate() {
        let valid = p.x.is_finite() && p.y.is_finite() && p.z.is_finite() && !t.is_infinite();
        if !valid {
            n_invalid += 1;
        } else if t > hot_k {
            hot_index.push(i);
        }
    }
    let hot_points = &mut workspace.hot_points;
    hot_points.clear();
    hot_points.extend(hot_index.iter().map(|&i| points[i]));
    let hot_labels = workspace.dbscan.run(hot_points, params)?;
    let mut labels = vec![NOT_HOT; points.len()];
    for (&i, &l) in hot_index.iter().zip(hot_labels) {
        labels[i] = l;
    }
    let n_clusters = hot_labels
        .iter()
        .copied()
        .max()
        .map_or(0, |m| (m + 1) as usize);
    let mut acc = vec![Accumulator::default(); n_clusters];
    for (&i, &l) in hot_index.iter().zip(hot_labels) {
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
        Cluster::from_box(
            id,
            self.n,
            [self.sum[0] / n, self.sum[1] / n, self.sum[2] / n],
            self.min,
            self.max,
            self.max_t,
        )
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
    fn one_workspace_detects_frame_after_frame_as_a_fresh_one() {
        // Frames of different sizes, a frame with no hot point, a bad one: each detection in the
        // kept workspace equals a fresh one.
        let mut workspace = DetectWorkspace::default();
        let frame = |n: usize, blobs: usize| {
            let (mut pts, mut t) = (Vec::new(), Vec::new());
            for b in 0..blobs {
                blob(&mut pts, &mut t, 12.0 * b as f64, 0.0, n, 0.2);
                blob(&mut pts, &mut t, 12.0 * b as f64, 5.0, 1, 0.2);
            }
            pts.push(Point3::new(0.0, -4.0, 0.0));
            t.push(290.0);
            (pts, t)
        };
        for (n, blobs) in [(40, 5), (3, 1), (0, 0), (25, 9), (2, 2)] {
            let (pts, t) = frame(n, blobs);
            let fresh = detect(&pts, &t, DEFAULT_HOT_K, DbscanParams::default()).unwrap();
            let kept = detect_with(
                &mut workspace,
                &pts,
                &t,
                DEFAULT_HOT_K,
                DbscanParams::default(),
            )
            .unwrap();
            assert_eq!(kept, fresh, "{n} points, {blobs} blobs");
            assert_eq!(kept.clusters.len(), if n >= 2 { blobs } else { 0 });
            assert!(
                detect_with(
                    &mut workspace,
                    &pts,
                    &t[1..],
                    DEFAULT_HOT_K,
                    DbscanParams::default()
                )
                .is_err()
            );
        }
    }

    /// `n` points along x from `x0`, spaced `step_m`, at 600 K.
    fn blob(pts: &mut Vec<Point3<f64>>, t: &mut Vec<f64>, x0: f64, y0: f64, n: usize, step_m: f64) {
        for i in 0..n {
            pts.push(Point3::new(x0 + step_m * i as f64, y0, 0.0));
            t.push(600.0);
        }
    }

    #[test]
    fn the_fire_rule_takes_every_cluster_that_passes_not_only_the_largest() {
        let (mut pts, mut t) = (Vec::new(), Vec::new());
        blob(&mut pts, &mut t, 0.0, 0.0, 40, 0.02); // 40 points, 0.78 m long
        blob(&mut pts, &mut t, 5.0, 0.0, 20, 0.01); // exactly the default minimum
        blob(&mut pts, &mut t, 10.0, 0.0, 19, 0.01); // one point short
        blob(&mut pts, &mut t, 15.0, 0.0, 3, 0.2); // a stereo-outlier blob
        let d = detect(&pts, &t, DEFAULT_HOT_K, DbscanParams::default()).unwrap();
        let sizes: Vec<usize> = d.clusters.iter().map(|c| c.n_points).collect();
        assert_eq!(sizes, [40, 20, 19, 3]);
        // The paper: one fire, the largest cluster.
        assert_eq!(d.fire, Some(0));
        // The rule: every cluster of at least 20 points.
        let rule = FireRule::default();
        let ids: Vec<u32> = rule.fires(&d.clusters).iter().map(|c| c.id).collect();
        assert_eq!(ids, [0, 1]);
        assert!(!rule.is_fire(&d.clusters[2]) && !rule.is_fire(&d.clusters[3]));
        // Fewer points: the 19-point cluster too, and with 3 the outlier blob.
        let ids =
            |rule: FireRule| -> Vec<u32> { rule.fires(&d.clusters).iter().map(|c| c.id).collect() };
        assert_eq!(ids(FireRule::new(19, 0.0).unwrap()), [0, 1, 2]);
        assert_eq!(ids(FireRule::new(3, 0.0).unwrap()), [0, 1, 2, 3]);
        // A radius floor: the 20-point cluster (0.19 m long → R = 0.095 m) and the 19-point one
        // are too small for 0.1 m; the scattered outlier blob (0.4 m → 0.2 m) is not.
        assert!(
            (d.clusters[1].radius_m - 0.095).abs() < 1e-9,
            "{}",
            d.clusters[1].radius_m
        );
        assert_eq!(ids(FireRule::new(3, 0.1).unwrap()), [0, 3]);
        assert_eq!(ids(FireRule::new(41, 0.0).unwrap()), Vec::<u32>::new());
    }

    #[test]
    fn the_fire_rule_refuses_meaningless_parameters() {
        assert_eq!(FireRule::new(0, 0.0), Err(FireRuleError::NoPoints));
        for r in [-0.01, f64::NAN, f64::INFINITY] {
            assert!(
                matches!(FireRule::new(1, r), Err(FireRuleError::BadRadius(_))),
                "{r}"
            );
        }
        let rule = FireRule::new(1, 0.0).unwrap();
        assert_eq!((rule.min_points(), rule.min_radius_m()), (1, 0.0));
        let d = FireRule::default();
        assert_eq!(
            (d.min_points(), d.min_radius_m()),
            (DEFAULT_MIN_FIRE_POINTS, DEFAULT_MIN_FIRE_RADIUS_M)
        );
        assert_eq!(FireRule::new(20, 0.0), Ok(d));
    }

    #[test]
    fn a_fit_that_is_not_finite_is_never_a_fire() {
        let lenient = FireRule::new(1, 0.0).unwrap();
        let ok = Cluster::from_box(0, 30, [0.0; 3], [0.0; 3], [0.5, 0.5, 0.5], 600.0);
        assert!(lenient.is_fire(&ok));
        let nan = Cluster::from_box(0, 30, [0.0; 3], [f64::NAN, 0.0, 0.0], [0.5; 3], 600.0);
        let inf = Cluster::from_box(0, 30, [0.0; 3], [0.0; 3], [f64::INFINITY, 0.5, 0.5], 600.0);
        assert!(!lenient.is_fire(&nan) && !lenient.is_fire(&inf));
    }

    #[test]
    fn from_box_is_the_fit_detection_makes() {
        let (mut pts, mut t) = (Vec::new(), Vec::new());
        blob(&mut pts, &mut t, 1.0, 2.0, 25, 0.03);
        let d = detect(&pts, &t, DEFAULT_HOT_K, DbscanParams::default()).unwrap();
        let c = &d.clusters[0];
        let again = Cluster::from_box(
            c.id,
            c.n_points,
            c.centroid,
            c.min,
            c.max,
            c.max_temperature_k,
        );
        assert_eq!(&again, c);
    }

    #[test]
    fn coincident_points_get_the_minimum_radius() {
        let pts = [Point3::new(1.0, 1.0, 0.0); 3];
        let d = detect(&pts, &[600.0; 3], DEFAULT_HOT_K, DbscanParams::default()).unwrap();
        assert_eq!(d.clusters[0].radius_m, MIN_FIRE_RADIUS_M);
    }
}
