//! The samples of one edge (static, or a dynamic history in stamp order) and their
//! interpolation at a stamp: linear for translations, slerp for rotations.

use std::collections::VecDeque;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// Above this |cos| between two quaternions, slerp is replaced by a normalised lerp (the
/// angle is too small for `sin` to be divided by).
const SLERP_LINEAR_THRESHOLD: f64 = 0.9995;

/// One sample of an edge: `parent_from_child` at `stamp_ns`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Sample {
    pub(super) stamp_ns: i64,
    pub(super) translation: Vector3<f64>,
    pub(super) rotation: UnitQuaternion<f64>,
}

impl Sample {
    pub(super) fn isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.translation), self.rotation)
    }
}

#[derive(Debug, Clone)]
pub(super) enum Samples {
    Static(Sample),
    /// Sorted by stamp, no two with the same stamp, never empty.
    Dynamic(VecDeque<Sample>),
}

/// The edge from a frame to its parent.
#[derive(Debug, Clone)]
pub(super) struct Edge {
    pub(super) parent: usize,
    pub(super) samples: Samples,
}

/// Spherical linear interpolation from `a` (s = 0) to `b` (s = 1) on the shorter arc.
fn slerp(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>, s: f64) -> UnitQuaternion<f64> {
    let qa = a.coords;
    let mut qb = b.coords;
    let mut cos = qa.dot(&qb);
    if cos < 0.0 {
        qb = -qb;
        cos = -cos;
    }
    let q = if cos > SLERP_LINEAR_THRESHOLD {
        qa + (qb - qa) * s
    } else {
        let angle = cos.acos();
        let sin = angle.sin();
        qa * (((1.0 - s) * angle).sin() / sin) + qb * ((s * angle).sin() / sin)
    };
    // `q` is within rounding (or, for the lerp, within 0.02 %) of unit norm, never zero.
    UnitQuaternion::new_normalize(Quaternion::from(q))
}

/// The sample at `stamp_ns`, interpolated between the two around it, or the nearest one if
/// it is within `tolerance_ns`; else how far the nearest is and whether it is after the stamp.
pub(super) fn sample_at(
    samples: &VecDeque<Sample>,
    stamp_ns: i64,
    tolerance_ns: u64,
) -> Result<Sample, (u64, bool)> {
    let i = samples.partition_point(|s| s.stamp_ns < stamp_ns);
    let (Some(before), Some(after)) = (
        i.checked_sub(1).and_then(|j| samples.get(j)),
        samples.get(i),
    ) else {
        // Outside the samples (or exactly at the first one, which `after` alone covers).
        let nearest = samples.get(i).or_else(|| samples.back());
        let Some(nearest) = nearest else {
            return Err((u64::MAX, true));
        };
        let gap = nearest.stamp_ns.abs_diff(stamp_ns);
        return if gap <= tolerance_ns {
            Ok(*nearest)
        } else {
            Err((gap, nearest.stamp_ns > stamp_ns))
        };
    };
    if after.stamp_ns == stamp_ns {
        return Ok(*after);
    }
    // before.stamp < stamp < after.stamp.
    let s =
        before.stamp_ns.abs_diff(stamp_ns) as f64 / before.stamp_ns.abs_diff(after.stamp_ns) as f64;
    Ok(Sample {
        stamp_ns,
        translation: before.translation + (after.translation - before.translation) * s,
        rotation: slerp(&before.rotation, &after.rotation, s),
    })
}
