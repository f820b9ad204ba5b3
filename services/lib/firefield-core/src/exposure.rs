//! The exposure report of a path (docs/method.md, "Exposure report"): its length, the peak heat
//! flux along it and the heat dose `∫ q dt` received walking it at a nominal speed.

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use crate::grid::GridSpec;

/// Nominal walking speed of the robot, m/s (the simulated Spot walks about 1 m/s).
pub const NOMINAL_SPEED_M_S: f64 = 1.0;

/// Exposure along a path.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Exposure {
    pub length_m: f64,
    pub max_heat_flux_w_m2: f64,
    pub heat_dose_j_m2: f64,
    pub duration_s: f64,
}

/// Exposure walking the polyline `poses` (map frame) at `speed_m_s` through a heat-flux grid.
///
/// Each segment is sampled every quarter cell at most; the flux of a sample is that of the cell
/// it falls in (0 outside the grid), and the dose is the midpoint sum of `q · dt`.
#[must_use]
pub fn along_poses(
    spec: &GridSpec,
    heat_flux_w_m2: &[f32],
    poses: &[Point2<f64>],
    speed_m_s: f64,
) -> Exposure {
    let flux_at = |p: Point2<f64>| {
        spec.cell_of(p.x, p.y)
            .and_then(|c| heat_flux_w_m2.get(spec.index(c)))
            .map_or(0.0, |&q| f64::from(q))
    };
    let mut e = Exposure::default();
    let Some(&first) = poses.first() else {
        return e;
    };
    e.max_heat_flux_w_m2 = flux_at(first);
    let step = spec.resolution_m() / 4.0;
    for pair in poses.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let len = (b.x - a.x).hypot(b.y - a.y);
        if !len.is_finite() {
            continue;
        }
        e.length_m += len;
        let n = ((len / step).ceil() as usize).clamp(1, 1_000_000);
        let dl = len / n as f64;
        for k in 0..n {
            let t = (k as f64 + 0.5) / n as f64;
            let q = flux_at(a + (b - a) * t);
            e.max_heat_flux_w_m2 = e.max_heat_flux_w_m2.max(q);
            if speed_m_s > 0.0 {
                e.heat_dose_j_m2 += q * dl / speed_m_s;
            }
        }
        e.max_heat_flux_w_m2 = e.max_heat_flux_w_m2.max(flux_at(b));
    }
    if speed_m_s > 0.0 {
        e.duration_s = e.length_m / speed_m_s;
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_flux_gives_flux_times_time() {
        let spec = GridSpec::new(100, 10, 0.1, 0.0, 0.0).unwrap();
        let flux = vec![1000.0f32; spec.len()];
        let e = along_poses(
            &spec,
            &flux,
            &[Point2::new(0.05, 0.5), Point2::new(5.05, 0.5)],
            0.5,
        );
        assert!((e.length_m - 5.0).abs() < 1e-12);
        assert!((e.duration_s - 10.0).abs() < 1e-12);
        assert!((e.heat_dose_j_m2 - 10_000.0).abs() < 1e-6);
        assert_eq!(e.max_heat_flux_w_m2, 1000.0);
    }

    #[test]
    fn the_peak_is_found_between_poses() {
        let spec = GridSpec::new(100, 1, 0.1, 0.0, 0.0).unwrap();
        let mut flux = vec![0.0f32; spec.len()];
        flux[50] = 3000.0;
        let e = along_poses(
            &spec,
            &flux,
            &[Point2::new(0.05, 0.05), Point2::new(9.95, 0.05)],
            1.0,
        );
        assert_eq!(e.max_heat_flux_w_m2, 3000.0);
        // 0.1 m of the path at 3 kW/m² and 1 m/s.
        assert!(
            (e.heat_dose_j_m2 - 300.0).abs() < 1.0,
            "{}",
            e.heat_dose_j_m2
        );
        assert_eq!(along_poses(&spec, &flux, &[], 1.0), Exposure::default());
    }
}
