//! Pinhole camera with plumb_bob (Brown–Conrady) distortion, in the OpenCV / ROS conventions of
//! docs/method.md ("Frames, units and numbers"): optical frame (z forward, x right, y down), pixel
//! centres at integer `(u, v)`, a point takes the pixel at column `round(u)`, row `round(v)`.

use nalgebra::{Point2, Point3};
use serde::{Deserialize, Serialize};

/// Why a camera model could not be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CameraError {
    #[error("image size {width}x{height} is empty")]
    EmptyImage { width: u32, height: u32 },
    #[error("camera parameter {name} = {value} is not finite")]
    NotFinite { name: &'static str, value: f64 },
    #[error("focal length {name} = {value} must be positive")]
    BadFocalLength { name: &'static str, value: f64 },
    #[error(
        "distortion coefficient {name} = {value} is out of range (|{name}| ≤ {MAX_DISTORTION})"
    )]
    DistortionOutOfRange { name: &'static str, value: f64 },
}

/// The largest distortion coefficient taken. Real lenses have |k|, |p| of order 1 (fisheye
/// fits reach tens); much larger ones overflow the projection to NaN (found by the fuzzer:
/// `fuzz/regressions/camera_info/`).
pub const MAX_DISTORTION: f64 = 1.0e4;

/// plumb_bob distortion coefficients `k1 k2 p1 p2 k3`, as in a ROS `camera_info`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PlumbBob {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl PlumbBob {
    /// Applies the distortion to normalised image coordinates `(x', y')`: the distorted point.
    #[must_use]
    #[inline]
    pub fn distort(&self, x: f64, y: f64) -> Point2<f64> {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        Point2::new(xd, yd)
    }

    /// The largest squared normalised radius up to which the radial polynomial is monotonic.
    ///
    /// Beyond it the model folds back on itself and a point far outside the field of view can
    /// land inside the image; such points get no pixel. Returns `f64::INFINITY` when the model
    /// is monotonic over every radius a real lens sees (up to r = 20, about 87°).
    #[must_use]
    pub fn monotonic_r2(&self) -> f64 {
        // d/dr [r (1 + k1 r² + k2 r⁴ + k3 r⁶)] = 1 + 3 k1 s + 5 k2 s² + 7 k3 s³ with s = r².
        const S_MAX: f64 = 400.0;
        const STEPS: u32 = 40_000;
        let slope = |s: f64| 1.0 + s * (3.0 * self.k1 + s * (5.0 * self.k2 + s * 7.0 * self.k3));
        let mut previous = 0.0;
        for i in 1..=STEPS {
            let s = S_MAX * f64::from(i) / f64::from(STEPS);
            if slope(s) <= 0.0 {
                // Refine the root between the last good sample and this one.
                let (mut lo, mut hi) = (previous, s);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if slope(mid) > 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                return lo;
            }
            previous = s;
        }
        f64::INFINITY
    }
}

/// `x.round_ties_even()`, the same value (but possibly the sign of a zero) without a call into
/// the maths library (which `round_ties_even` is on x86-64 without SSE4.1): adding and taking away
/// 2^52 rounds to the nearest integer, ties to even, in the default rounding mode. Values of
/// magnitude 2^52 or more are already integers (or not finite) and are returned as they are.
#[must_use]
#[inline]
pub fn round_ties_even(x: f64) -> f64 {
    if x.abs() < TWO_52 {
        if x >= 0.0 {
            (x + TWO_52) - TWO_52
        } else {
            (x - TWO_52) + TWO_52
        }
    } else {
        x
    }
}

/// What [`CameraModel::pixel_code_of`] gives a point with no pixel. No pixel index reaches it (an
/// image has fewer than `u32::MAX²` pixels).
pub(crate) const NO_PIXEL: u64 = u64::MAX;

/// 2^52: below it in magnitude, `(x + 2^52) − 2^52` rounds `x` to an integer.
const TWO_52: f64 = 4_503_599_627_370_496.0;

/// [`round_ties_even`] for the pixel test, by bit operations only (no branch): the same value
/// below 2^52 in magnitude; at or above it, a value just as far beyond any image (or infinite).
#[must_use]
#[inline]
fn round_to_integer(x: f64) -> f64 {
    // x ≥ 0 (and +0.0): (x + 2^52) − 2^52; x < 0 (and −0.0): (x − 2^52) + 2^52, as
    // `round_ties_even` computes them. NaN stays NaN.
    let s = TWO_52.copysign(x);
    (x + s) - s
}

/// The integer `k` as an integer, for an integer-valued `k` in `[0, 2^32)` (or −0.0): `k + 2^52`
/// is exact and holds `k` in the low 32 bits of its mantissa. Other values give other numbers
/// below 2^32 (never used).
#[must_use]
#[inline]
fn low_integer_bits(k: f64) -> u64 {
    (k + TWO_52).to_bits() & 0xFFFF_FFFF
}

/// A pinhole camera with its image size and plumb_bob distortion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraModel {
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    skew: f64,
    distortion: PlumbBob,
    /// Cached [`PlumbBob::monotonic_r2`].
    max_r2: f64,
}

impl CameraModel {
    /// Builds a camera from `camera_info`-style intrinsics; every number must be finite and the
    /// focal lengths positive.
    pub fn new(
        width: u32,
        height: u32,
        camera_matrix: [f64; 9],
        distortion: PlumbBob,
    ) -> Result<Self, CameraError> {
        if width == 0 || height == 0 {
            return Err(CameraError::EmptyImage { width, height });
        }
        let names = [
            "fx", "skew", "cx", "k[3]", "fy", "cy", "k[6]", "k[7]", "k[8]",
        ];
        for (name, value) in names.iter().zip(camera_matrix) {
            if !value.is_finite() {
                return Err(CameraError::NotFinite { name, value });
            }
        }
        for (name, value) in [
            ("k1", distortion.k1),
            ("k2", distortion.k2),
            ("p1", distortion.p1),
            ("p2", distortion.p2),
            ("k3", distortion.k3),
        ] {
            if !value.is_finite() {
                return Err(CameraError::NotFinite { name, value });
            }
            if value.abs() > MAX_DISTORTION {
                return Err(CameraError::DistortionOutOfRange { name, value });
            }
        }
        let [fx, skew, cx, _, fy, cy, ..] = camera_matrix;
        if fx <= 0.0 {
            return Err(CameraError::BadFocalLength {
                name: "fx",
                value: fx,
            });
        }
        if fy <= 0.0 {
            return Err(CameraError::BadFocalLength {
                name: "fy",
                value: fy,
            });
        }
        Ok(Self {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            skew,
            distortion,
            max_r2: distortion.monotonic_r2(),
        })
    }

    /// An undistorted pinhole camera.
    pub fn pinhole(
        width: u32,
        height: u32,
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
    ) -> Result<Self, CameraError> {
        Self::new(
            width,
            height,
            [fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
            PlumbBob::default(),
        )
    }

    #[must_use]
    pub fn width(&self) -> u32 {
        self.width
    }

    #[must_use]
    pub fn height(&self) -> u32 {
        self.height
    }

    #[must_use]
    pub fn fx(&self) -> f64 {
        self.fx
    }

    #[must_use]
    pub fn fy(&self) -> f64 {
        self.fy
    }

    #[must_use]
    pub fn cx(&self) -> f64 {
        self.cx
    }

    #[must_use]
    pub fn cy(&self) -> f64 {
        self.cy
    }

    #[must_use]
    pub fn distortion(&self) -> PlumbBob {
        self.distortion
    }

    /// Continuous pixel coordinates `(u, v)` (as `x`, `y`) of a point in the optical frame, or
    /// `None` when the point is not in front of the camera (`z ≤ 0`), not finite, or beyond the
    /// radius where the distortion model is valid.
    #[must_use]
    #[inline]
    pub fn project(&self, p: &Point3<f64>) -> Option<Point2<f64>> {
        if !(p.z > 0.0) || !p.x.is_finite() || !p.y.is_finite() || !p.z.is_finite() {
            return None;
        }
        let x = p.x / p.z;
        let y = p.y / p.z;
        if x * x + y * y > self.max_r2 {
            return None;
        }
        let d = self.distortion.distort(x, y);
        let u = self.fx * d.x + self.skew * d.y + self.cx;
        let v = self.fy * d.y + self.cy;
        Some(Point2::new(u, v))
    }

    /// The pixel `(col, row)` a point lands on (`round(u)`, `round(v)`, ties to even as NumPy
    /// rounds), or `None` when it is behind the camera or outside the image.
    #[must_use]
    #[inline]
    pub fn pixel(&self, p: &Point3<f64>) -> Option<(u32, u32)> {
        let uv = self.project(p)?;
        let col = round_ties_even(uv.x);
        let row = round_ties_even(uv.y);
        if col >= 0.0 && row >= 0.0 && col < f64::from(self.width) && row < f64::from(self.height) {
            Some((col as u32, row as u32))
        } else {
            None
        }
    }

    /// Whether the camera has no distortion (every coefficient zero, as a rectified image's
    /// `camera_info` says): then `pixel_code_of::<false>` gives `pixel_code_of::<true>`'s codes.
    #[must_use]
    pub(crate) fn is_undistorted(&self) -> bool {
        self.distortion == PlumbBob::default()
    }

    /// [`Self::pixel`] of a point `(px, py, pz)` in the optical frame as a row-major pixel index,
    /// `row · width + col`, or [`NO_PIXEL`]: the same decision on the same arithmetic, written
    /// without a branch so that a loop over points vectorises and never mispredicts (points fall
    /// in and out of view at random).
    ///
    /// `DISTORTED = false` leaves the distortion polynomial out, for an
    /// [`Self::is_undistorted`] camera only: with every coefficient zero the polynomial gives
    /// each finite coordinate back unchanged (but for the sign of a zero, which no pixel index
    /// sees) and turns an infinite one into NaN, which fails the image test as the infinity
    /// does, so the codes are the same.
    #[must_use]
    // `&` between the tests is deliberate: evaluating them all is what keeps it free of
    // branches. Always inlined, so that a loop compiled for a CPU of its own (registration's
    // `pixel_codes`) computes it with that CPU's instructions.
    #[allow(clippy::needless_bitwise_bool, clippy::inline_always)]
    #[inline(always)]
    pub(crate) fn pixel_code_of<const DISTORTED: bool>(&self, px: f64, py: f64, pz: f64) -> u64 {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        // Every test is evaluated and combined with `&`; where one fails, the values computed
        // past it may be meaningless (infinite, NaN) but are not used.
        let in_front = (pz > 0.0) & px.is_finite() & py.is_finite() & pz.is_finite();
        let x = px / pz;
        let y = py / pz;
        let in_model = !(x * x + y * y > self.max_r2);
        let d = if DISTORTED {
            self.distortion.distort(x, y)
        } else {
            Point2::new(x, y)
        };
        let u = self.fx * d.x + self.skew * d.y + self.cx;
        let v = self.fy * d.y + self.cy;
        let col = round_to_integer(u);
        let row = round_to_integer(v);
        // NaN fails every comparison.
        let in_image = (col >= 0.0) & (row >= 0.0) & (col < w) & (row < h);
        // In the image, col < width and row < height are integers below 2^32: exact as
        // integers, and so is the index (below u32::MAX², in u64). Elsewhere a number not used.
        let index = low_integer_bits(row) * u64::from(self.width) + low_integer_bits(col);
        if in_front & in_model & in_image {
            index
        } else {
            NO_PIXEL
        }
    }

    /// The optical-frame ray direction (z = 1) through the undistorted pixel `(u, v)`; inverse of
    /// [`Self::project`] when there is no distortion. Used to back-project depth images, which are
    /// rectified.
    #[must_use]
    pub fn unproject_rectified(&self, u: f64, v: f64, z: f64) -> Point3<f64> {
        let y = (v - self.cy) / self.fy;
        let x = (u - self.cx - self.skew * y) / self.fx;
        Point3::new(x * z, y * z, z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> CameraModel {
        CameraModel::new(
            160,
            120,
            [144.0, 0.0, 79.5, 0.0, 144.0, 59.5, 0.0, 0.0, 1.0],
            PlumbBob {
                k1: -0.18,
                k2: 0.04,
                p1: 0.001,
                p2: -0.0007,
                k3: 0.0,
            },
        )
        .unwrap()
    }

    #[test]
    fn rounding_equals_the_standard_library() {
        let mut rng = crate::rng::SplitMix64::new(17);
        let mut values = vec![
            0.5,
            1.5,
            2.5,
            -0.5,
            -1.5,
            -2.5,
            0.0,
            -0.0,
            0.499_999_999_999_999_94,
        ];
        values.extend([
            4_503_599_627_370_495.5,
            -4_503_599_627_370_495.5,
            1e300,
            -1e300,
        ]);
        values.extend([
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
        ]);
        for _ in 0..100_000 {
            let k = rng.range(-2000.0, 2000.0).floor();
            values.push(k + 0.5);
            values.push(rng.range(-1e6, 1e6));
            values.push(rng.range(-3.0, 3.0));
        }
        for x in values {
            let (got, want) = (round_ties_even(x), x.round_ties_even());
            // Equal as numbers (a zero may come out with the other sign).
            assert!(got == want, "{x}: {got} vs {want}");
        }
        assert!(round_ties_even(f64::NAN).is_nan());
    }

    #[test]
    fn pixel_indices_decide_exactly_as_pixel() {
        let mut rng = crate::rng::SplitMix64::new(23);
        let folding = CameraModel::new(
            64,
            48,
            [40.0, 0.3, 31.5, 0.0, 41.0, 23.5, 0.0, 0.0, 1.0],
            PlumbBob {
                k1: -0.3,
                k2: 0.01,
                p1: 0.002,
                p2: -0.001,
                k3: 0.0,
            },
        )
        .unwrap();
        let pinhole = CameraModel::pinhole(640, 512, 500.0, 500.0, 319.5, 255.5).unwrap();
        // Undistorted, with skew and the principal point at the image's corner: -0.0 and +0.0
        // coordinates land on the first column and row.
        let skewed = CameraModel::new(
            64,
            48,
            [40.0, 0.5, 0.0, 0.0, 41.0, 0.0, 0.0, 0.0, 1.0],
            PlumbBob::default(),
        )
        .unwrap();
        assert!(pinhole.is_undistorted() && skewed.is_undistorted());
        assert!(!camera().is_undistorted() && !folding.is_undistorted());
        for cam in [camera(), folding, pinhole, skewed] {
            let (w, h) = (f64::from(cam.width()), f64::from(cam.height()));
            let mut points = vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(0.0, 0.0, -1.0),
                Point3::new(f64::NAN, 0.0, 1.0),
                Point3::new(0.0, f64::INFINITY, 1.0),
                Point3::new(0.0, 0.0, f64::INFINITY),
                Point3::new(1e300, 1e300, 1e-300),
                Point3::new(-1e300, 0.0, 1e-300),
                Point3::new(3.0, 0.0, 1.0),
            ];
            // Rays through pixel borders and centres (ties), just inside and outside the
            // image, and random points in and far out of view.
            for _ in 0..20_000 {
                let u = (rng.range(-2.0, w + 2.0) * 2.0).round() / 2.0;
                let v = (rng.range(-2.0, h + 2.0) * 2.0).round() / 2.0;
                let z = rng.range(0.1, 20.0);
                points.push(cam.unproject_rectified(u, v, z));
                points.push(Point3::new(
                    rng.range(-30.0, 30.0),
                    rng.range(-30.0, 30.0),
                    rng.range(-5.0, 10.0),
                ));
            }
            points.extend([
                Point3::new(-0.0, -0.0, 1.0),
                Point3::new(-0.0, 0.0, 2.0),
                Point3::new(0.0, -0.0, 3.0),
                Point3::new(f64::INFINITY, 0.0, 1.0),
                Point3::new(1.0, 1.0, f64::MIN_POSITIVE),
            ]);
            let got: Vec<u64> = points
                .iter()
                .map(|p| cam.pixel_code_of::<true>(p.x, p.y, p.z))
                .collect();
            if cam.is_undistorted() {
                // Without the polynomial: the same codes.
                for (p, &index) in points.iter().zip(&got) {
                    assert_eq!(cam.pixel_code_of::<false>(p.x, p.y, p.z), index, "{p:?}");
                }
            }
            for (p, &index) in points.iter().zip(&got) {
                let want = cam.pixel(p).map_or(NO_PIXEL, |(col, row)| {
                    u64::from(row) * u64::from(cam.width()) + u64::from(col)
                });
                assert_eq!(index, want, "{p:?}");
            }
            assert!(got.iter().filter(|&&i| i != NO_PIXEL).count() > 5000);
        }
    }

    #[test]
    fn optical_axis_hits_the_principal_point() {
        let c = camera();
        let uv = c.project(&Point3::new(0.0, 0.0, 2.0)).unwrap();
        assert!((uv.x - 79.5).abs() < 1e-12 && (uv.y - 59.5).abs() < 1e-12);
        // 79.5 and 59.5 round to even: column 80, row 60.
        assert_eq!(c.pixel(&Point3::new(0.0, 0.0, 2.0)), Some((80, 60)));
    }

    #[test]
    fn points_behind_or_outside_get_no_pixel() {
        let c = camera();
        assert_eq!(c.pixel(&Point3::new(0.0, 0.0, -1.0)), None);
        assert_eq!(c.pixel(&Point3::new(0.0, 0.0, 0.0)), None);
        assert_eq!(c.pixel(&Point3::new(5.0, 0.0, 1.0)), None);
        assert_eq!(c.pixel(&Point3::new(f64::NAN, 0.0, 1.0)), None);
    }

    #[test]
    fn distortion_matches_the_opencv_formula() {
        let d = PlumbBob {
            k1: 0.1,
            k2: 0.01,
            p1: 0.002,
            p2: 0.003,
            k3: 0.001,
        };
        let (x, y) = (0.3, -0.2);
        let r2: f64 = 0.13;
        let radial = 1.0 + 0.1 * r2 + 0.01 * r2 * r2 + 0.001 * r2 * r2 * r2;
        let xd = x * radial + 2.0 * 0.002 * x * y + 0.003 * (r2 + 2.0 * x * x);
        let yd = y * radial + 0.002 * (r2 + 2.0 * y * y) + 2.0 * 0.003 * x * y;
        let a = d.distort(x, y);
        assert!((a.x - xd).abs() < 1e-15 && (a.y - yd).abs() < 1e-15);
    }

    #[test]
    fn folding_distortion_limits_the_valid_radius() {
        // 1 + 3 k1 s = 0 at s = 1/0.9: beyond r² = 1.11 the model folds back.
        let d = PlumbBob {
            k1: -0.3,
            ..PlumbBob::default()
        };
        let s = d.monotonic_r2();
        assert!((s - 1.0 / 0.9).abs() < 1e-6, "{s}");
        assert!(camera().distortion().monotonic_r2().is_infinite());
        let c = CameraModel::new(
            640,
            480,
            [100.0, 0.0, 320.0, 0.0, 100.0, 240.0, 0.0, 0.0, 1.0],
            d,
        )
        .unwrap();
        // A point at 60° off axis (r = 1.73) would fold back near the centre; it is rejected.
        assert_eq!(c.project(&Point3::new(1.73, 0.0, 1.0)), None);
    }

    #[test]
    fn bad_intrinsics_are_refused() {
        let k = [0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0];
        assert!(matches!(
            CameraModel::new(10, 10, k, PlumbBob::default()),
            Err(CameraError::BadFocalLength { name: "fx", .. })
        ));
        let k = [1.0, 0.0, f64::NAN, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0];
        assert!(matches!(
            CameraModel::new(10, 10, k, PlumbBob::default()),
            Err(CameraError::NotFinite { name: "cx", .. })
        ));
        assert!(CameraModel::pinhole(0, 10, 1.0, 1.0, 0.0, 0.0).is_err());
    }

    #[test]
    fn rectified_unprojection_inverts_projection() {
        let c = CameraModel::pinhole(640, 480, 380.0, 381.0, 320.5, 239.5).unwrap();
        let p = Point3::new(0.4, -0.3, 2.5);
        let uv = c.project(&p).unwrap();
        let q = c.unproject_rectified(uv.x, uv.y, p.z);
        assert!((p - q).norm() < 1e-12);
    }
}
