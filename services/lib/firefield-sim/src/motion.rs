//! Path following: a carrot on the polyline, chased at constant speed (Spot walks
//! omnidirectionally, so it moves towards the carrot while its heading turns towards the motion
//! at a bounded rate).

/// The carrot is this far ahead of the robot's projection on the path, m.
pub const LOOKAHEAD_M: f64 = 0.4;
/// The path is done when the robot is this close to its last pose, m.
pub const ARRIVAL_TOLERANCE_M: f64 = 0.15;
/// Fastest turn of the heading, rad/s.
pub const MAX_YAW_RATE_RAD_S: f64 = 1.5;
/// Integration step, s.
pub(crate) const SUBSTEP_S: f64 = 0.02;

/// A polyline with its cumulative arc lengths.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Polyline {
    points: Vec<[f64; 2]>,
    /// `cumulative[i]` = arc length from the start to `points[i]`.
    cumulative: Vec<f64>,
}

impl Polyline {
    /// The finite poses of `poses` (non-finite ones are skipped), consecutive duplicates merged;
    /// `None` when nothing is left.
    pub fn new(poses: &[[f64; 2]]) -> Option<Self> {
        let mut points: Vec<[f64; 2]> = Vec::with_capacity(poses.len());
        for p in poses
            .iter()
            .filter(|p| p[0].is_finite() && p[1].is_finite())
        {
            if points
                .last()
                .is_none_or(|q| (p[0] - q[0]).hypot(p[1] - q[1]) > 1e-9)
            {
                points.push(*p);
            }
        }
        let mut cumulative = Vec::with_capacity(points.len());
        let mut s = 0.0;
        let mut previous: Option<[f64; 2]> = None;
        for p in &points {
            if let Some(q) = previous {
                s += (p[0] - q[0]).hypot(p[1] - q[1]);
            }
            cumulative.push(s);
            previous = Some(*p);
        }
        (!points.is_empty()).then_some(Self { points, cumulative })
    }

    pub fn length_m(&self) -> f64 {
        self.cumulative.last().copied().unwrap_or(0.0)
    }

    pub fn last(&self) -> [f64; 2] {
        self.points.last().copied().unwrap_or([0.0, 0.0])
    }

    /// The point at arc length `s` (clamped to the path).
    pub fn at(&self, s: f64) -> [f64; 2] {
        let s = s.clamp(0.0, self.length_m());
        let i = self.cumulative.partition_point(|&c| c <= s);
        let (Some(a), Some(b), Some(&sa), Some(&sb)) = (
            i.checked_sub(1).and_then(|j| self.points.get(j)),
            self.points.get(i),
            i.checked_sub(1).and_then(|j| self.cumulative.get(j)),
            self.cumulative.get(i),
        ) else {
            return self.last();
        };
        let f = if sb > sa { (s - sa) / (sb - sa) } else { 0.0 };
        [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]
    }

    /// Arc length of the point of the path nearest to `p`, searched between `from_s` and
    /// `to_s` only (so a path passing near itself does not make the robot skip ahead).
    pub fn project(&self, p: [f64; 2], from_s: f64, to_s: f64) -> f64 {
        let mut best = (f64::INFINITY, from_s);
        for (i, (a, b)) in self
            .points
            .iter()
            .zip(self.points.iter().skip(1))
            .enumerate()
        {
            let (Some(&sa), Some(&sb)) = (self.cumulative.get(i), self.cumulative.get(i + 1))
            else {
                break;
            };
            if sb < from_s || sa > to_s {
                continue;
            }
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let len2 = dx * dx + dy * dy;
            let f = if len2 > 0.0 {
                (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let s = (sa + f * (sb - sa)).clamp(from_s, to_s);
            let q = self.at(s);
            let d = (p[0] - q[0]).hypot(p[1] - q[1]);
            if d < best.0 {
                best = (d, s);
            }
        }
        if self.points.len() == 1 {
            return 0.0;
        }
        best.1
    }
}

/// Wraps an angle to `(−π, π]`.
pub(crate) fn wrap_angle(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let w = a.rem_euclid(tau);
    if w > std::f64::consts::PI { w - tau } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polylines_measure_and_project() {
        let p = Polyline::new(&[[0.0, 0.0], [0.0, 0.0], [3.0, 0.0], [3.0, 4.0]]).unwrap();
        assert!((p.length_m() - 7.0).abs() < 1e-12);
        assert_eq!(p.at(4.0), [3.0, 1.0]);
        assert_eq!(p.at(100.0), [3.0, 4.0]);
        assert!((p.project([1.0, 0.5], 0.0, 7.0) - 1.0).abs() < 1e-12);
        assert!((p.project([3.5, 2.0], 0.0, 7.0) - 5.0).abs() < 1e-12);
        // Restricted to the window, the projection cannot jump ahead.
        assert!((p.project([3.5, 2.0], 0.0, 2.0) - 2.0).abs() < 1e-12);
        assert!(Polyline::new(&[[f64::NAN, 0.0]]).is_none());
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-12);
    }
}
