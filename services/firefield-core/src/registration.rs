//! Thermal–depth registration (SPEC section 1.1): every depth point is moved into the thermal
//! camera frame with `thermal_from_depth`, projected with the thermal intrinsics and
//! distortion, and takes the temperature of the pixel it lands on.

use multiversion::multiversion;
use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use crate::camera::{CameraModel, NO_PIXEL};

/// Default scale of 16-bit thermal counts: 0.1 K per count (decikelvin, as on Spot CAM+IR).
pub const DEFAULT_SCALE_K_PER_COUNT: f64 = 0.1;

/// Why a frame could not be registered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegistrationError {
    #[error("thermal image has {len} pixels, expected {width} × {height}")]
    ImageSize { len: usize, width: u32, height: u32 },
    #[error(
        "thermal image is {image_width} × {image_height} but its camera_info says {camera_width} × {camera_height}"
    )]
    CameraMismatch {
        image_width: u32,
        image_height: u32,
        camera_width: u32,
        camera_height: u32,
    },
    #[error("thermal scale must be a positive finite number of kelvin per count, got {0}")]
    BadScale(f64),
    #[error("depth image has {len} pixels, expected {width} × {height}")]
    DepthSize { len: usize, width: u32, height: u32 },
    #[error("depth scale must be a positive finite number of metres per unit, got {0}")]
    BadDepthScale(f64),
}

/// A thermal image in kelvin, row-major. NaN pixels have no reading.
#[derive(Debug, Clone, PartialEq)]
pub struct ThermalImage {
    width: u32,
    height: u32,
    kelvin: Vec<f32>,
}

impl ThermalImage {
    pub fn from_kelvin(
        width: u32,
        height: u32,
        kelvin: Vec<f32>,
    ) -> Result<Self, RegistrationError> {
        if kelvin.len() as u64 != u64::from(width) * u64::from(height) {
            return Err(RegistrationError::ImageSize {
                len: kelvin.len(),
                width,
                height,
            });
        }
        Ok(Self {
            width,
            height,
            kelvin,
        })
    }

    /// An image of 16-bit counts, `scale_k_per_count` kelvin each. Saturated pixels keep their
    /// (saturated) temperature: they are still hot.
    pub fn from_counts(
        width: u32,
        height: u32,
        counts: &[u16],
        scale_k_per_count: f64,
    ) -> Result<Self, RegistrationError> {
        if !(scale_k_per_count.is_finite() && scale_k_per_count > 0.0) {
            return Err(RegistrationError::BadScale(scale_k_per_count));
        }
        let kelvin = counts
            .iter()
            .map(|&c| (f64::from(c) * scale_k_per_count) as f32)
            .collect();
        Self::from_kelvin(width, height, kelvin)
    }

    #[must_use]
    pub fn width(&self) -> u32 {
        self.width
    }

    #[must_use]
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Temperature of pixel `(col, row)`.
    #[must_use]
    pub fn at(&self, col: u32, row: u32) -> Option<f32> {
        if col >= self.width || row >= self.height {
            return None;
        }
        self.kelvin
            .get(row as usize * self.width as usize + col as usize)
            .copied()
    }
}

/// What registration did with the points of one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RegistrationStats {
    /// Points given (pixels, for a depth image).
    pub n_points_in: usize,
    /// Dropped: NaN / infinite coordinates or zero depth.
    pub n_invalid: usize,
    /// Valid points behind the thermal camera or outside its image.
    pub n_outside_view: usize,
    /// Valid points on a thermal pixel with no reading (NaN).
    pub n_no_reading: usize,
    /// Valid points that took a temperature.
    pub n_with_temperature: usize,
    /// Points hotter than the hot threshold.
    pub n_hot: usize,
}

/// The temperature-annotated cloud of one frame, in the depth frame, in input order: the valid
/// points of the input cloud ([`Self::points`], borrowed, not copied) and their temperatures.
#[derive(Debug, Clone, PartialEq)]
pub struct Registered<'a> {
    /// The whole input cloud, valid points and others.
    input: &'a [Point3<f64>],
    /// Temperature of each valid point (the `i`-th of [`Self::points`]), NaN where it has none.
    pub temperature_k: Vec<f64>,
    pub stats: RegistrationStats,
}

impl<'a> Registered<'a> {
    /// The valid input points ([`is_valid_depth_point`]) in input order, one for each of
    /// `temperature_k`.
    #[must_use]
    pub fn points(&self) -> ValidPoints<'a> {
        ValidPoints {
            rest: self.input.iter(),
            remaining: self.temperature_k.len(),
            all_valid: self.stats.n_invalid == 0,
        }
    }
}

/// The valid points of a registered cloud ([`Registered::points`]).
#[derive(Debug, Clone)]
pub struct ValidPoints<'a> {
    rest: std::slice::Iter<'a, Point3<f64>>,
    /// How many valid points `rest` holds.
    remaining: usize,
    /// Every point of `rest` is valid (the common case): no test.
    all_valid: bool,
}

impl<'a> Iterator for ValidPoints<'a> {
    type Item = &'a Point3<f64>;

    fn next(&mut self) -> Option<Self::Item> {
        let p = if self.all_valid {
            self.rest.next()?
        } else {
            self.rest.find(|p| is_valid_depth_point(p))?
        };
        self.remaining = self.remaining.saturating_sub(1);
        Some(p)
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        (self.remaining, Some(self.remaining))
    }
}

impl ExactSizeIterator for ValidPoints<'_> {}

/// Whether a depth point is usable: finite, and not at zero depth.
#[must_use]
pub fn is_valid_depth_point(p: &Point3<f64>) -> bool {
    p.x.is_finite() && p.y.is_finite() && p.z.is_finite() && p.z != 0.0
}

/// Registers a depth cloud (depth optical frame) with a thermal image. The result borrows the
/// cloud: its points are the valid ones of `points`, not a copy.
///
/// Each block of [`BLOCK_POINTS`] points is done in two passes: first the pixel of every
/// point (arithmetic on the points alone, [`pixel_codes`]), then the pixels are read
/// ([`temperatures`]). The reads land anywhere in the image and mostly miss the cache; in a
/// loop of their own they overlap instead of each waiting behind the projection of the next
/// point. Clouds of at least
/// [`PARALLEL_MIN_POINTS`] points are split in two halves, one per thread, when rayon has more
/// than one; the result does not depend on it.
pub fn register<'a>(
    points: &'a [Point3<f64>],
    thermal_from_depth: &Isometry3<f64>,
    camera: &CameraModel,
    image: &ThermalImage,
    hot_k: f64,
) -> Result<Registered<'a>, RegistrationError> {
    if (image.width, image.height) != (camera.width(), camera.height()) {
        return Err(RegistrationError::CameraMismatch {
            image_width: image.width,
            image_height: image.height,
            camera_width: camera.width(),
            camera_height: camera.height(),
        });
    }
    let run = |part_points: &[Point3<f64>], capacity: usize| {
        let mut part = Registered {
            input: points,
            temperature_k: Vec::with_capacity(capacity),
            stats: RegistrationStats::default(),
        };
        // Scratch for every block, filled once.
        let mut codes = [NO_PIXEL; BLOCK_POINTS];
        let mut temperature_k = [0.0f64; BLOCK_POINTS];
        let mut moved = Moved::default();
        for block in part_points.chunks(BLOCK_POINTS) {
            register_block(
                block,
                thermal_from_depth,
                camera,
                image,
                hot_k,
                (&mut codes, &mut temperature_k, &mut moved),
                &mut part,
            );
        }
        part
    };
    let mut whole = if points.len() >= PARALLEL_MIN_POINTS && rayon::current_num_threads() > 1 {
        // Two halves, joined in order: the same temperatures and counts as one pass.
        let (first, second) = points.split_at(points.len() / 2);
        // The first half's vector has room for both, so the second is copied once.
        let (mut a, b) = rayon::join(|| run(first, points.len()), || run(second, second.len()));
        a.temperature_k.extend_from_slice(&b.temperature_k);
        a.stats += b.stats;
        a
    } else {
        run(points, points.len())
    };
    whole.stats.n_points_in = points.len();
    Ok(whole)
}

/// Clouds of at least this many points are registered on two threads (when rayon has them);
/// the result does not depend on it.
pub const PARALLEL_MIN_POINTS: usize = 1 << 16;
/// Points per block of the two passes of [`register`]: a block's buffers stay in L1.
const BLOCK_POINTS: usize = 512;
/// The pixel code of a point that is not valid ([`is_valid_depth_point`]); a valid point outside
/// the thermal camera's view has [`NO_PIXEL`].
const INVALID: u64 = NO_PIXEL - 1;

impl std::ops::AddAssign for RegistrationStats {
    fn add_assign(&mut self, rhs: Self) {
        self.n_points_in += rhs.n_points_in;
        self.n_invalid += rhs.n_invalid;
        self.n_outside_view += rhs.n_outside_view;
        self.n_no_reading += rhs.n_no_reading;
        self.n_with_temperature += rhs.n_with_temperature;
        self.n_hot += rhs.n_hot;
    }
}

/// Scratch of [`pixel_codes`]: a block of points moved into the thermal camera's frame, as three
/// arrays, and whether each was valid.
#[derive(Debug)]
struct Moved {
    x: [f64; BLOCK_POINTS],
    y: [f64; BLOCK_POINTS],
    z: [f64; BLOCK_POINTS],
    valid: [bool; BLOCK_POINTS],
}

impl Default for Moved {
    fn default() -> Self {
        Self {
            x: [0.0; BLOCK_POINTS],
            y: [0.0; BLOCK_POINTS],
            z: [0.0; BLOCK_POINTS],
            valid: [false; BLOCK_POINTS],
        }
    }
}

/// The pixel code of every point (depth optical frame) of `points` into `codes`: the row-major
/// index of its thermal pixel, [`NO_PIXEL`] for a valid point outside the thermal camera's view,
/// [`INVALID`] for a point that is not [`is_valid_depth_point`].
///
/// [`pixel_codes_portable`] compiled three times, for AVX-512, for AVX2 and for the baseline
/// (SSE2), the first the CPU has chosen at run time. The results are the same to the bit: every
/// step is an IEEE operation, correctly rounded at any vector width, and Rust never fuses a
/// multiply and an add of its own accord (`pixel_codes_are_the_same_on_every_instruction_set`).
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
fn pixel_codes(
    points: &[Point3<f64>],
    thermal_from_depth: &Isometry3<f64>,
    camera: &CameraModel,
    codes: &mut [u64],
    moved: &mut Moved,
) {
    pixel_codes_portable(points, thermal_from_depth, camera, codes, moved);
}

/// [`pixel_codes`] without a branch, block by block ([`BLOCK_POINTS`]) in two loops: the
/// extrinsic by nalgebra's arithmetic for `isometry * point` (the unit quaternion's
/// `t = 2 q×p`, `p + w t + q×t`, then the translation), written out so that it vectorises, into
/// `moved`; then [`CameraModel::pixel_code`] of the moved points. In one loop the two sets of
/// constants (quaternion and translation; intrinsics, distortion and image size) did not fit
/// the vector registers together and were reloaded at every step: two loops are 5–10 % faster,
/// with the same arithmetic.
// `&` between the tests is deliberate: evaluating them all keeps the loop free of branches.
// Always inlined: in a build for a CPU of its own (`pixel_codes`), a call would run this
// baseline one instead.
#[allow(clippy::needless_bitwise_bool, clippy::inline_always)]
#[inline(always)]
fn pixel_codes_portable(
    points: &[Point3<f64>],
    thermal_from_depth: &Isometry3<f64>,
    camera: &CameraModel,
    codes: &mut [u64],
    moved: &mut Moved,
) {
    let q = thermal_from_depth.rotation.quaternion();
    let (qx, qy, qz, qw) = (q.i, q.j, q.k, q.w);
    let t = thermal_from_depth.translation.vector;
    let (tx, ty, tz) = (t.x, t.y, t.z);
    for (points, codes) in points
        .chunks(BLOCK_POINTS)
        .zip(codes.chunks_mut(BLOCK_POINTS))
    {
        let Moved { x, y, z, valid } = moved;
        let into = x.iter_mut().zip(y.iter_mut()).zip(z.iter_mut());
        for ((p, ((x, y), z)), valid) in points.iter().zip(into).zip(valid.iter_mut()) {
            let (px, py, pz) = (p.x, p.y, p.z);
            *valid = px.is_finite() & py.is_finite() & pz.is_finite() & (pz != 0.0);
            let ux = (qy * pz - qz * py) * 2.0;
            let uy = (qz * px - qx * pz) * 2.0;
            let uz = (qx * py - qy * px) * 2.0;
            let cx = qy * uz - qz * uy;
            let cy = qz * ux - qx * uz;
            let cz = qx * uy - qy * ux;
            *x = ux * qw + cx + px + tx;
            *y = uy * qw + cy + py + ty;
            *z = uz * qw + cz + pz + tz;
        }
        let from = moved.x.iter().zip(&moved.y).zip(&moved.z).zip(&moved.valid);
        for (code, (((&x, &y), &z), &valid)) in codes.iter_mut().zip(from) {
            let pixel = camera.pixel_code(x, y, z);
            *code = if valid { pixel } else { INVALID };
        }
    }
}

/// The temperature of every point given its pixel code (NaN for a point with no pixel) into
/// `temperature_k`, and the counts of the points' fates (all but `n_points_in`). One loop of
/// reads that land anywhere in the image, without a branch: the reads overlap instead of each
/// waiting for the last, and with AVX2 or AVX-512 they are vector gathers. Compiled like [`pixel_codes`]: loads, conversions from f32 and integer
/// counts give the same results on every instruction set.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
fn temperatures(
    codes: &[u64],
    kelvin: &[f32],
    hot_k: f64,
    temperature_k: &mut [f64],
) -> RegistrationStats {
    temperatures_portable(codes, kelvin, hot_k, temperature_k)
}

/// [`temperatures`] in one loop (always inlined, like [`pixel_codes_portable`]).
#[allow(clippy::inline_always)]
#[inline(always)]
fn temperatures_portable(
    codes: &[u64],
    kelvin: &[f32],
    hot_k: f64,
    temperature_k: &mut [f64],
) -> RegistrationStats {
    let (mut n_invalid, mut n_outside_view, mut n_no_reading) = (0, 0, 0);
    let (mut n_with_temperature, mut n_hot) = (0, 0);
    for (t, &code) in temperature_k.iter_mut().zip(codes) {
        // A point out of view reads pixel 0 in vain (the image is never empty): a select, not
        // a branch, as points fall in and out of view at random. In view, `code` is an index
        // into the image, so it fits a usize.
        let in_view = code < INVALID;
        let reading = kelvin
            .get(if in_view { code as usize } else { 0 })
            .map_or(f64::NAN, |&k| f64::from(k));
        // A select on the bits, which the compiler keeps a select.
        *t = f64::from_bits(if in_view {
            reading.to_bits()
        } else {
            f64::NAN.to_bits()
        });
        let has_reading = !t.is_nan();
        n_invalid += usize::from(code == INVALID);
        n_outside_view += usize::from(code == NO_PIXEL);
        n_no_reading += usize::from(in_view && !has_reading);
        n_with_temperature += usize::from(has_reading);
        n_hot += usize::from(*t > hot_k);
    }
    RegistrationStats {
        n_points_in: 0,
        n_invalid,
        n_outside_view,
        n_no_reading,
        n_with_temperature,
        n_hot,
    }
}

/// One block of [`register`] (at most [`BLOCK_POINTS`] points), its temperatures and counts
/// added to `out`; `scratch` holds the block's pixel codes and temperatures.
fn register_block(
    points: &[Point3<f64>],
    thermal_from_depth: &Isometry3<f64>,
    camera: &CameraModel,
    image: &ThermalImage,
    hot_k: f64,
    scratch: (
        &mut [u64; BLOCK_POINTS],
        &mut [f64; BLOCK_POINTS],
        &mut Moved,
    ),
    out: &mut Registered,
) {
    let n = points.len().min(BLOCK_POINTS);
    let points = &points[..n];
    let (codes, temperature_k, moved) = scratch;
    let (codes, temperature_k) = (&mut codes[..n], &mut temperature_k[..n]);
    // Pass 1: the pixel (row-major index) of every point, or why it has none.
    pixel_codes(points, thermal_from_depth, camera, codes, moved);
    // Pass 2: the temperatures, in a loop of reads alone (they overlap).
    let stats = temperatures(codes, &image.kelvin, hot_k, temperature_k);
    let n_invalid = stats.n_invalid;
    out.stats += stats;
    if n_invalid == 0 {
        out.temperature_k.extend_from_slice(temperature_k);
    } else {
        // The temperatures of the valid points, packed without a branch: every one is written
        // at the end of the packed ones, which move on past a valid one only.
        let start = out.temperature_k.len();
        out.temperature_k.resize(start + n, 0.0);
        let packed = &mut out.temperature_k[start..];
        let mut n_packed = 0;
        for (&t, &code) in temperature_k.iter().zip(&*codes) {
            // `n_packed` ≤ the points seen so far < n: always in the slice.
            if let Some(slot) = packed.get_mut(n_packed) {
                *slot = t;
            }
            n_packed += usize::from(code != INVALID);
        }
        out.temperature_k.truncate(start + n_packed);
    }
}
/// Back-projects a rectified depth image (row-major units of `depth_scale_m`, 0 = no depth) into
/// the depth optical frame: pixel `(u, v)` holding `d` is `z = d·scale`,
/// `x = (u − cx)·z/fx`, `y = (v − cy)·z/fy`. Zero pixels become points at zero depth, which
/// [`register`] counts as invalid, so the counts cover every pixel.
pub fn depth_image_points(
    depth: &[u16],
    camera: &CameraModel,
    depth_scale_m: f64,
) -> Result<Vec<Point3<f64>>, RegistrationError> {
    if !(depth_scale_m.is_finite() && depth_scale_m > 0.0) {
        return Err(RegistrationError::BadDepthScale(depth_scale_m));
    }
    let (w, h) = (camera.width(), camera.height());
    if depth.len() as u64 != u64::from(w) * u64::from(h) {
        return Err(RegistrationError::DepthSize {
            len: depth.len(),
            width: w,
            height: h,
        });
    }
    Ok(depth
        .iter()
        .enumerate()
        .map(|(i, &d)| {
            let (u, v) = ((i % w as usize) as f64, (i / w as usize) as f64);
            let z = f64::from(d) * depth_scale_m;
            if d == 0 {
                Point3::new(0.0, 0.0, 0.0)
            } else {
                camera.unproject_rectified(u, v, z)
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::PlumbBob;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};
    use proptest::prelude::*;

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

    /// A thermal image whose pixel value encodes its position.
    fn coded_image() -> ThermalImage {
        let kelvin = (0..160 * 120).map(|i| 300.0 + i as f32 * 0.01).collect();
        ThermalImage::from_kelvin(160, 120, kelvin).unwrap()
    }

    /// What [`reference_register`] gives: the kept points copied.
    struct Reference {
        points: Vec<Point3<f64>>,
        temperature_k: Vec<f64>,
        stats: RegistrationStats,
    }

    /// [`register`] as it was first written, one point at a time: the reference the faster one
    /// must equal, to the bit.
    fn reference_register(
        points: &[Point3<f64>],
        thermal_from_depth: &Isometry3<f64>,
        camera: &CameraModel,
        image: &ThermalImage,
        hot_k: f64,
    ) -> Reference {
        let mut stats = RegistrationStats {
            n_points_in: points.len(),
            ..RegistrationStats::default()
        };
        let mut kept = Vec::with_capacity(points.len());
        let mut temperature_k = Vec::with_capacity(points.len());
        for p in points {
            if !is_valid_depth_point(p) {
                stats.n_invalid += 1;
                continue;
            }
            kept.push(*p);
            let in_thermal = thermal_from_depth * p;
            let t = match camera.pixel(&in_thermal) {
                None => {
                    stats.n_outside_view += 1;
                    f64::NAN
                }
                Some((col, row)) => {
                    let t = image.at(col, row).map_or(f64::NAN, f64::from);
                    if t.is_nan() {
                        stats.n_no_reading += 1;
                    } else {
                        stats.n_with_temperature += 1;
                        if t > hot_k {
                            stats.n_hot += 1;
                        }
                    }
                    t
                }
            };
            temperature_k.push(t);
        }
        Reference {
            points: kept,
            temperature_k,
            stats,
        }
    }

    #[test]
    fn counts_scale_to_kelvin_and_saturation_stays_hot() {
        let img = ThermalImage::from_counts(2, 1, &[2931, 4656], 0.1).unwrap();
        assert!((img.at(0, 0).unwrap() - 293.1).abs() < 1e-4);
        // 192.5 °C, the paper camera's ceiling, is still above 100 °C.
        assert!(f64::from(img.at(1, 0).unwrap()) > 373.15);
        assert!(ThermalImage::from_counts(2, 1, &[1, 2], 0.0).is_err());
        assert!(ThermalImage::from_kelvin(2, 2, vec![0.0; 3]).is_err());
    }

    #[test]
    fn invalid_and_outside_points_are_counted() {
        let cam = camera();
        let img = coded_image();
        let pts = [
            Point3::new(0.0, 0.0, 2.0),
            Point3::new(f64::NAN, 0.0, 1.0),
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.0, 0.0, -2.0),
            Point3::new(50.0, 0.0, 1.0),
        ];
        let r = register(&pts, &Isometry3::identity(), &cam, &img, 373.15).unwrap();
        assert_eq!(r.points().len(), 3);
        assert_eq!(
            r.points().copied().collect::<Vec<_>>(),
            [pts[0], pts[3], pts[4]]
        );
        assert_eq!(r.stats.n_points_in, 5);
        assert_eq!(r.stats.n_invalid, 2);
        assert_eq!(r.stats.n_outside_view, 2);
        assert_eq!(r.stats.n_with_temperature, 1);
        // The optical axis lands on (80, 60) (79.5 and 59.5 round to even).
        assert_eq!(r.temperature_k[0], f64::from(img.at(80, 60).unwrap()));
        assert!(r.temperature_k[1].is_nan() && r.temperature_k[2].is_nan());
    }

    #[test]
    fn wrong_image_size_is_refused() {
        let img = ThermalImage::from_kelvin(10, 10, vec![300.0; 100]).unwrap();
        assert!(matches!(
            register(&[], &Isometry3::identity(), &camera(), &img, 373.15),
            Err(RegistrationError::CameraMismatch { .. })
        ));
    }

    #[test]
    fn depth_images_back_project_every_pixel() {
        let cam = CameraModel::pinhole(4, 3, 2.0, 2.0, 1.5, 1.0).unwrap();
        let mut depth = vec![1000u16; 12];
        depth[5] = 0;
        let pts = depth_image_points(&depth, &cam, 0.001).unwrap();
        assert_eq!(pts.len(), 12);
        // Pixel (u=1, v=1) is index 5: no depth.
        assert!(!is_valid_depth_point(&pts[5]));
        // Pixel (u=3, v=2): x = (3 − 1.5)/2, y = (2 − 1)/2 at z = 1.
        assert!((pts[11] - Point3::new(0.75, 0.5, 1.0)).norm() < 1e-12);
        assert!(depth_image_points(&depth[..5], &cam, 0.001).is_err());
        assert!(depth_image_points(&depth, &cam, f64::NAN).is_err());
    }

    #[test]
    fn a_large_cloud_registers_the_same_in_parallel_as_in_one_pass() {
        let cam = camera();
        let img = coded_image();
        let mut rng = crate::rng::SplitMix64::new(8);
        let points: Vec<Point3<f64>> = (0..PARALLEL_MIN_POINTS * 3 + 123)
            .map(|i| match i % 97 {
                0 => Point3::new(f64::NAN, 0.0, 1.0),
                1 => Point3::new(0.0, 0.0, 0.0),
                2 => Point3::new(0.0, 0.0, -1.0),
                _ => Point3::new(
                    rng.range(-3.0, 3.0),
                    rng.range(-2.0, 2.0),
                    rng.range(0.3, 8.0),
                ),
            })
            .collect();
        let iso = Isometry3::from_parts(
            Translation3::new(0.02, -0.01, 0.03),
            UnitQuaternion::from_euler_angles(0.01, -0.02, 0.005),
        );
        let whole = register(&points, &iso, &cam, &img, 301.0).unwrap();
        let one_pass = reference_register(&points, &iso, &cam, &img, 301.0);
        assert_eq!(whole.points().copied().collect::<Vec<_>>(), one_pass.points);
        assert_eq!(whole.stats, one_pass.stats);
        let bits = |t: &[f64]| t.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&whole.temperature_k), bits(&one_pass.temperature_k));
        assert!(whole.stats.n_invalid > 0 && whole.stats.n_outside_view > 0);
        assert!(whole.stats.n_hot > 0 && whole.stats.n_hot < whole.stats.n_with_temperature);
    }

    #[test]
    fn registration_equals_the_reference_on_one_thread_and_on_two() {
        let cam = camera();
        // Pixels without a reading here and there.
        let mut kelvin: Vec<f32> = (0..160 * 120).map(|i| 300.0 + i as f32 * 0.01).collect();
        for k in kelvin.iter_mut().step_by(13) {
            *k = f32::NAN;
        }
        let img = ThermalImage::from_kelvin(160, 120, kelvin).unwrap();
        let iso = Isometry3::from_parts(
            Translation3::new(-0.03, 0.02, 0.01),
            UnitQuaternion::from_euler_angles(-0.02, 0.01, 0.03),
        );
        let mut rng = crate::rng::SplitMix64::new(31);
        for (n, invalid_every) in [(0, 0), (1, 1), (1500, 0), (3000, 7), (200_001, 1009)] {
            let points: Vec<Point3<f64>> = (0..n)
                .map(|i| {
                    if invalid_every > 0 && i % invalid_every == 0 {
                        Point3::new(0.0, f64::NAN, 0.0)
                    } else {
                        Point3::new(
                            rng.range(-3.0, 3.0),
                            rng.range(-2.0, 2.0),
                            rng.range(-0.5, 8.0),
                        )
                    }
                })
                .collect();
            let want = reference_register(&points, &iso, &cam, &img, 305.0);
            let bits = |t: &[f64]| t.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            for threads in [1, 2] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let got = pool
                    .install(|| register(&points, &iso, &cam, &img, 305.0))
                    .unwrap();
                let got_points: Vec<Point3<f64>> = got.points().copied().collect();
                assert_eq!(got_points, want.points, "{n} points, {threads} threads");
                assert_eq!(got.points().len(), want.points.len());
                assert_eq!(got.stats, want.stats, "{n} points, {threads} threads");
                assert_eq!(bits(&got.temperature_k), bits(&want.temperature_k));
            }
            if n > 1000 {
                let s = want.stats;
                assert!(s.n_outside_view > 0 && s.n_no_reading > 0 && s.n_hot > 0);
            }
        }
    }

    /// The baseline, the AVX2 and the AVX-512 builds of the projection loop give the same codes,
    /// and those of the temperature loop the same temperatures and counts (on a CPU without
    /// AVX-512 or AVX2, the dispatched build is one of the others).
    #[test]
    fn pixel_codes_are_the_same_on_every_instruction_set() {
        #[multiversion(targets("x86_64+avx2+fma+bmi1+bmi2+lzcnt+popcnt"))]
        fn pixel_codes_avx2(
            points: &[Point3<f64>],
            thermal_from_depth: &Isometry3<f64>,
            camera: &CameraModel,
            codes: &mut [u64],
            moved: &mut Moved,
        ) {
            pixel_codes_portable(points, thermal_from_depth, camera, codes, moved);
        }
        #[multiversion(targets("x86_64+avx2+fma+bmi1+bmi2+lzcnt+popcnt"))]
        fn temperatures_avx2(
            codes: &[u64],
            kelvin: &[f32],
            hot_k: f64,
            temperature_k: &mut [f64],
        ) -> RegistrationStats {
            temperatures_portable(codes, kelvin, hot_k, temperature_k)
        }
        let bits = |t: &[f64]| t.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let cameras = [
            camera(),
            CameraModel::pinhole(640, 512, 500.0, 500.0, 319.5, 255.5).unwrap(),
        ];
        let iso = Isometry3::from_parts(
            Translation3::new(0.02, -0.01, 0.03),
            UnitQuaternion::from_euler_angles(0.01, -0.02, 0.005),
        );
        let mut rng = crate::rng::SplitMix64::new(41);
        let mut points = vec![
            Point3::new(f64::NAN, 0.0, 1.0),
            Point3::new(0.0, f64::INFINITY, 1.0),
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(0.0, 0.0, -0.0),
            Point3::new(1e300, -1e300, 1e-300),
        ];
        points.extend((0..100_003).map(|_| {
            Point3::new(
                rng.range(-4.0, 4.0),
                rng.range(-3.0, 3.0),
                rng.range(-1.0, 10.0),
            )
        }));
        for cam in &cameras {
            for extrinsic in [Isometry3::identity(), iso] {
                let mut want = vec![0; points.len()];
                let moved = &mut Moved::default();
                pixel_codes_portable(&points, &extrinsic, cam, &mut want, moved);
                let mut got = vec![1; points.len()];
                pixel_codes(&points, &extrinsic, cam, &mut got, moved);
                assert_eq!(got, want);
                let mut got = vec![1; points.len()];
                pixel_codes_avx2(&points, &extrinsic, cam, &mut got, moved);
                assert_eq!(got, want);
                assert!(want.iter().filter(|&&c| c < INVALID).count() > 10_000);
                assert!(want.contains(&INVALID) && want.contains(&NO_PIXEL));
                // Pixels of every kind of reading: NaN, hot, not hot.
                let n_pixels = cam.width() as usize * cam.height() as usize;
                let kelvin: Vec<f32> = (0..n_pixels)
                    .map(|i| match i % 7 {
                        0 => f32::NAN,
                        k => 290.0 + k as f32 * 3.3,
                    })
                    .collect();
                let mut want_t = vec![0.0; points.len()];
                let want_stats = temperatures_portable(&want, &kelvin, 301.0, &mut want_t);
                let mut got_t = vec![1.0; points.len()];
                assert_eq!(temperatures(&want, &kelvin, 301.0, &mut got_t), want_stats);
                assert_eq!(bits(&got_t), bits(&want_t));
                let mut got_t = vec![1.0; points.len()];
                assert_eq!(
                    temperatures_avx2(&want, &kelvin, 301.0, &mut got_t),
                    want_stats
                );
                assert_eq!(bits(&got_t), bits(&want_t));
                let s = want_stats;
                assert!(s.n_no_reading > 0 && s.n_hot > 0 && s.n_hot < s.n_with_temperature);
            }
        }
    }

    proptest! {
        /// A point placed on the ray of a pixel centre (through the extrinsic) takes that pixel.
        #[test]
        fn registration_round_trips_a_projected_point(
            col in 0u32..160, row in 0u32..120, depth in 0.3f64..30.0,
            tx in -0.2f64..0.2, ty in -0.2f64..0.2, tz in -0.2f64..0.2,
            roll in -0.3f64..0.3, pitch in -0.3f64..0.3, yaw in -0.3f64..0.3,
        ) {
            let cam = CameraModel::pinhole(160, 120, 144.0, 144.0, 79.5, 59.5).unwrap();
            let thermal_from_depth = Isometry3::from_parts(
                Translation3::from(Vector3::new(tx, ty, tz)),
                UnitQuaternion::from_euler_angles(roll, pitch, yaw),
            );
            let in_thermal = cam.unproject_rectified(f64::from(col), f64::from(row), depth);
            let in_depth = thermal_from_depth.inverse() * in_thermal;
            let img = coded_image();
            let cloud = [in_depth];
            let r = register(&cloud, &thermal_from_depth, &cam, &img, 373.15).unwrap();
            prop_assert_eq!(r.temperature_k[0], f64::from(img.at(col, row).unwrap()));
        }
    }
}
