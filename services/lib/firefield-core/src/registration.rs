//! Thermal–depth registration (docs/method.md, "Thermal–depth registration"): every depth point is
//! moved into the thermal camera frame with `thermal_from_depth`, projected with the thermal
//! intrinsics and distortion, and takes the temperature of the pixel it lands on — if the thermal
//! camera sees it: of the points on one pixel only the nearest (within [`occlusion_limit_m`]) do;
//! the others are hidden behind them from the thermal camera and take none.

use multiversion::multiversion;
use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use crate::camera::CameraModel;

/// Default scale of 16-bit thermal counts: 0.1 K per count (decikelvin, as on Spot CAM+IR).
pub const DEFAULT_SCALE_K_PER_COUNT: f64 = 0.1;

/// The absolute part of the occlusion tolerance, m: a point on a thermal pixel is seen when it
/// is at most `max(OCCLUSION_TOLERANCE_M, OCCLUSION_TOLERANCE_RELATIVE · z_nearest)` deeper
/// (thermal-frame z) than the pixel's nearest point ([`occlusion_limit_m`]). It covers the depth
/// noise of near points, where the relative part is small: below 1.67 m it is the larger part.
pub const OCCLUSION_TOLERANCE_M: f64 = 0.05;

/// The relative part of the occlusion tolerance ([`OCCLUSION_TOLERANCE_M`]): 3 % of the nearest
/// point's depth. The points of one pixel lie on a cone one pixel wide, so a single flat surface
/// at incidence θ (from its normal) spreads them over a depth of about `z · tan θ / f` (`f` the
/// thermal focal length in pixels; up to √2 times that when the surface is tilted across the
/// pixel's diagonal). 3 % keeps such a surface whole up to θ = atan(0.03 f): 77° for f = 144 px
/// (a 160 × 120 core, 58° wide), 79° for the simulated camera's 172 px, 86° for 500 px
/// (640 × 512); it also covers stereo noise (two points of one surface differ by more than the
/// tolerance in under 4 % of pixels at 5 m when the noise is 5 cm there). A background is
/// recognised as hidden when it is more than 3 % (and 5 cm) behind the foreground on the pixel:
/// 18 cm behind a fire 6 m away, 6 cm behind an object at 2 m.
pub const OCCLUSION_TOLERANCE_RELATIVE: f64 = 0.03;

/// The deepest thermal-frame z, m, at which a point on a pixel whose nearest point is at
/// `nearest_z_m` is still seen by the thermal camera:
/// `nearest_z_m + max(OCCLUSION_TOLERANCE_M, OCCLUSION_TOLERANCE_RELATIVE · nearest_z_m)`.
/// [`register`] evaluates it on depths rounded to `f32` (a relative error of 6·10⁻⁸, far inside
/// the tolerance); the nearest point itself is always seen.
#[must_use]
// Always inlined: it is a step of the pixels' loop, which is compiled for each CPU
// ([`seen_pixels`]).
#[allow(clippy::inline_always)]
#[inline(always)]
pub fn occlusion_limit_m(nearest_z_m: f64) -> f64 {
    nearest_z_m + OCCLUSION_TOLERANCE_M.max(OCCLUSION_TOLERANCE_RELATIVE * nearest_z_m)
}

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
    #[error(
        "thermal image of {width} × {height} pixels is too large to register (at most 2^32 − 2)"
    )]
    ImageTooLarge { width: u32, height: u32 },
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

/// What registration did with the points of one frame. Every point given is counted once:
/// `n_points_in = n_invalid + n_outside_view + n_occluded + n_no_reading + n_with_temperature`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RegistrationStats {
    /// Points given (pixels, for a depth image).
    pub n_points_in: usize,
    /// Dropped: NaN / infinite coordinates or zero depth.
    pub n_invalid: usize,
    /// Valid points behind the thermal camera or outside its image.
    pub n_outside_view: usize,
    /// Valid points in view but hidden from the thermal camera: deeper on their pixel than
    /// [`occlusion_limit_m`] of its nearest point. Their temperature is NaN, whatever the
    /// pixel reads.
    pub n_occluded: usize,
    /// Valid points seen on a thermal pixel with no reading (NaN).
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
/// The thermal camera sits centimetres from the depth camera, so it does not see every point
/// the depth camera saw: a point behind a nearer surface, from the thermal viewpoint, lands on
/// a pixel that shows that surface. A z-buffer keeps it from taking the surface's temperature
/// (a hot object would heat the wall behind it): on each pixel only the points within
/// [`occlusion_limit_m`] of the pixel's nearest point (thermal-frame z) take its reading; the
/// others are occluded (NaN, counted in [`RegistrationStats::n_occluded`]).
///
/// Two sweeps over the points and one over the pixels, in time linear in both. The first
/// sweep goes block by block ([`BLOCK_POINTS`] points, whose buffers stay in L1): the pixel and
/// the thermal-frame depth of every point (arithmetic on the points alone, [`pixel_codes`]),
/// the point's record, kept in the temperature vector itself; then each point in view lowers
/// its pixel's nearest depth ([`nearest_depths`]). Once every point has voted, each pixel's
/// deepest depth still seen and its reading are put side by side ([`seen_pixels`]), and the
/// second sweep reads each point's pixel (one read, which lands anywhere in the image and
/// mostly misses the cache; in a loop of their own the reads overlap) and replaces the record
/// with the temperature or NaN ([`temperatures`]). Clouds of at least [`PARALLEL_MIN_POINTS`]
/// points are split in two halves, one per thread, when rayon has more than one (the halves'
/// nearest depths are merged between the sweeps); the result does not depend on it.
pub fn register<'a>(
    points: &'a [Point3<f64>],
    thermal_from_depth: &Isometry3<f64>,
    camera: &CameraModel,
    image: &ThermalImage,
    hot_k: f64,
) -> Result<Registered<'a>, RegistrationError> {
    register_with(
        points,
        thermal_from_depth,
        camera,
        image,
        hot_k,
        Occlusion::ZBuffer,
    )
}

/// Which points of a pixel take its reading.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Occlusion {
    /// Only the nearest ([`occlusion_limit_m`]): what the thermal camera sees. The services'.
    #[default]
    ZBuffer,
    /// Every point that lands on it, hidden or not: the paper's rule (the
    /// conformance cases), `firefield fuse`'s default.
    Paper,
}

/// [`register`] with the occlusion rule chosen: [`Occlusion::Paper`] gives every point in view
/// its pixel's reading, as the paper does (no point is then counted occluded).
pub fn register_with<'a>(
    points: &'a [Point3<f64>],
    thermal_from_depth: &Isometry3<f64>,
    camera: &CameraModel,
    image: &ThermalImage,
    hot_k: f64,
    occlusion: Occlusion,
) -> Result<Registered<'a>, RegistrationError> {
    if (image.width, image.height) != (camera.width(), camera.height()) {
        return Err(RegistrationError::CameraMismatch {
            image_width: image.width,
            image_height: image.height,
            camera_width: camera.width(),
            camera_height: camera.height(),
        });
    }
    // A record holds a pixel index in 32 bits, below the two markers.
    let n_pixels = image.kelvin.len();
    if n_pixels > INVALID_POINT as usize {
        return Err(RegistrationError::ImageTooLarge {
            width: image.width,
            height: image.height,
        });
    }
    let project = |part_points: &[Point3<f64>], capacity: usize| {
        let mut part = Projected {
            records: Vec::with_capacity(capacity),
            nearest: vec![FAR; n_pixels],
            stats: RegistrationStats::default(),
        };
        // Scratch for every block, filled once.
        let mut in_view = [0u64; BLOCK_POINTS];
        let mut moved = Moved::default();
        for block in part_points.chunks(BLOCK_POINTS) {
            project_block(
                block,
                thermal_from_depth,
                camera,
                (&mut in_view, &mut moved),
                &mut part,
            );
        }
        part
    };
    let parallel = points.len() >= PARALLEL_MIN_POINTS && rayon::current_num_threads() > 1;
    let mut whole = if parallel {
        // Two halves, joined in order: the same records, depths and counts as one pass.
        let (first, second) = points.split_at(points.len() / 2);
        // The first half's vector has room for both, so the second is copied once.
        let (mut a, b) = rayon::join(
            || project(first, points.len()),
            || project(second, second.len()),
        );
        a.records.extend_from_slice(&b.records);
        a.stats += b.stats;
        for (nearest, &other) in a.nearest.iter_mut().zip(&b.nearest) {
            *nearest = (*nearest).min(other);
        }
        a
    } else {
        project(points, points.len())
    };
    if occlusion == Occlusion::Paper {
        // No pixel has a nearest point: its limit is infinite, and every point takes it.
        whole.nearest.fill(FAR);
    }
    // What each pixel tells the second sweep, in one read.
    let mut pixels = vec![0; n_pixels];
    seen_pixels(&whole.nearest, &image.kelvin, &mut pixels);
    drop(whole.nearest);
    let pixels = &pixels[..];
    whole.stats += if parallel {
        let half = whole.records.len() / 2;
        let (a, b) = whole.records.split_at_mut(half);
        let (a, b) = rayon::join(
            || temperatures(a, pixels, hot_k),
            || temperatures(b, pixels, hot_k),
        );
        let mut both = a;
        both += b;
        both
    } else {
        temperatures(&mut whole.records, pixels, hot_k)
    };
    whole.stats.n_points_in = points.len();
    Ok(Registered {
        input: points,
        temperature_k: whole.records,
        stats: whole.stats,
    })
}

/// Clouds of at least this many points are registered on two threads (when rayon has them);
/// the result does not depend on it.
pub const PARALLEL_MIN_POINTS: usize = 1 << 16;
/// Points per block of the first sweep of [`register`]: a block's buffers stay in L1.
const BLOCK_POINTS: usize = 512;
/// The pixel of a valid point's record ([`record`]) when the point is behind the thermal camera
/// or outside its image (`NO_PIXEL` cut to 32 bits).
const OUT_OF_VIEW: u32 = u32::MAX;
/// The pixel of the record of a point that is not valid ([`is_valid_depth_point`]).
const INVALID_POINT: u32 = u32::MAX - 1;
/// The nearest depth of a pixel no point has reached yet: `f32::INFINITY`'s bits. For depths
/// of points in view (positive, not NaN) the order of the bits is the order of the numbers.
const FAR: u32 = 0x7f80_0000;

/// A point's record between the sweeps of [`register`]: its pixel (row-major index,
/// [`OUT_OF_VIEW`] or [`INVALID_POINT`]) in the low 32 bits and the bits of its thermal-frame
/// depth rounded to `f32` in the high 32 bits.
// Always inlined, like `pixel_codes_portable`, its caller.
#[allow(clippy::inline_always)]
#[inline(always)]
fn record(pixel: u32, depth_m: f32) -> u64 {
    (u64::from(depth_m.to_bits()) << 32) | u64::from(pixel)
}

/// The pixel and the depth's bits of a [`record`].
#[allow(clippy::inline_always)]
#[inline(always)]
fn unpack(record: u64) -> (u32, u32) {
    (record as u32, (record >> 32) as u32)
}

/// What the first sweep of [`register`] gives for a part of the cloud.
#[derive(Debug)]
struct Projected {
    /// The [`record`] of each valid point, in input order, as the bits of an `f64`: the second
    /// sweep replaces each with the point's temperature, so the temperature vector is its own
    /// scratch.
    records: Vec<f64>,
    /// The bits of the nearest depth (`f32`) of the points on each pixel, row-major, [`FAR`]
    /// where none is.
    nearest: Vec<u32>,
    /// `n_invalid` and `n_outside_view`.
    stats: RegistrationStats,
}

impl std::ops::AddAssign for RegistrationStats {
    fn add_assign(&mut self, rhs: Self) {
        self.n_points_in += rhs.n_points_in;
        self.n_invalid += rhs.n_invalid;
        self.n_outside_view += rhs.n_outside_view;
        self.n_occluded += rhs.n_occluded;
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

/// The [`record`] of every point (depth optical frame) of `points` into `records`: the
/// row-major index of its thermal pixel, [`OUT_OF_VIEW`] for a valid point outside the thermal
/// camera's view, [`INVALID_POINT`] for a point that is not [`is_valid_depth_point`]; and its
/// thermal-frame z. The camera's image must have at most `INVALID_POINT` pixels ([`register`]
/// checks), so that its indices fit the record.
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
    records: &mut [f64],
    moved: &mut Moved,
) {
    pixel_codes_portable(points, thermal_from_depth, camera, records, moved);
}

/// [`pixel_codes`] without a branch, block by block ([`BLOCK_POINTS`]) in two loops: the
/// extrinsic by nalgebra's arithmetic for `isometry * point` (the unit quaternion's
/// `t = 2 q×p`, `p + w t + q×t`, then the translation), written out so that it vectorises, into
/// `moved`; then [`CameraModel::pixel_code`] of the moved points, and their records. In one
/// loop the two sets of constants (quaternion and translation; intrinsics, distortion and image
/// size) did not fit the vector registers together and were reloaded at every step: two loops
/// are 5–10 % faster, with the same arithmetic.
// `&` between the tests is deliberate: evaluating them all keeps the loop free of branches.
// Always inlined: in a build for a CPU of its own (`pixel_codes`), a call would run this
// baseline one instead.
#[allow(clippy::needless_bitwise_bool, clippy::inline_always)]
#[inline(always)]
fn pixel_codes_portable(
    points: &[Point3<f64>],
    thermal_from_depth: &Isometry3<f64>,
    camera: &CameraModel,
    records: &mut [f64],
    moved: &mut Moved,
) {
    let q = thermal_from_depth.rotation.quaternion();
    let (qx, qy, qz, qw) = (q.i, q.j, q.k, q.w);
    let t = thermal_from_depth.translation.vector;
    let (tx, ty, tz) = (t.x, t.y, t.z);
    for (points, records) in points
        .chunks(BLOCK_POINTS)
        .zip(records.chunks_mut(BLOCK_POINTS))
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
        for (record, (((&x, &y), &z), &valid)) in records.iter_mut().zip(from) {
            // An index in the image fits 32 bits (see above); `NO_PIXEL` becomes `OUT_OF_VIEW`.
            let pixel = camera.pixel_code(x, y, z) as u32;
            let pixel = if valid { pixel } else { INVALID_POINT };
            *record = f64::from_bits(self::record(pixel, z as f32));
        }
    }
}

/// Each point of `records` with a pixel lowers that pixel's nearest depth in `nearest` to its
/// own; returns the counts of the records' invalid points and points out of view. The records
/// of the points in view are first packed into `in_view` (without a branch, as in
/// [`project_block`]), so that the loop of updates has no test at all: with the points out of
/// view in it, under a select or a branch, it took twice as long. The updates land anywhere in
/// the image, like the reads of [`temperatures`], and do not vectorise: they are most of what
/// the z-buffer costs.
fn nearest_depths(
    records: &[f64],
    nearest: &mut [u32],
    in_view: &mut [u64; BLOCK_POINTS],
) -> (usize, usize) {
    let (mut n_invalid, mut n_outside_view) = (0, 0);
    for records in records.chunks(BLOCK_POINTS) {
        let mut n_in_view = 0;
        for record in records {
            let record = record.to_bits();
            let pixel = unpack(record).0;
            n_invalid += usize::from(pixel == INVALID_POINT);
            n_outside_view += usize::from(pixel == OUT_OF_VIEW);
            // `n_in_view` ≤ the records seen so far < BLOCK_POINTS: always in the array.
            if let Some(slot) = in_view.get_mut(n_in_view) {
                *slot = record;
            }
            n_in_view += usize::from(pixel < INVALID_POINT);
        }
        for &record in in_view.iter().take(n_in_view) {
            let (pixel, depth) = unpack(record);
            // Always in the buffer: a pixel in view is below the image's size.
            if let Some(z) = nearest.get_mut(pixel as usize) {
                // The minimum by a mask, stored every time: written as `min`, it was compiled
                // to a store skipped on the comparison with the value just read, a branch that
                // waited for that read (mostly a cache miss) and mispredicted at random.
                let old = *z;
                *z = old ^ ((old ^ depth) & 0u32.wrapping_sub(u32::from(depth < old)));
            }
        }
    }
    (n_invalid, n_outside_view)
}

/// For each pixel, from its nearest depth (`nearest`, as [`Projected::nearest`]) and its
/// reading (`kelvin`), what the second sweep of [`register`] needs of it in one read, into
/// `pixels`: in the high 32 bits the deepest `f32` depth still seen on it, the largest `f32`
/// not above [`occlusion_limit_m`] of the nearest depth (so that `depth <= limit` in `f32` is
/// the rule's test on `f64`); in the low 32 bits the bits of its reading. One loop over the
/// pixels, compiled like [`pixel_codes`].
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
fn seen_pixels(nearest: &[u32], kelvin: &[f32], pixels: &mut [u64]) {
    seen_pixels_portable(nearest, kelvin, pixels);
}

/// [`seen_pixels`] (always inlined, like [`pixel_codes_portable`]).
#[allow(clippy::inline_always)]
#[inline(always)]
fn seen_pixels_portable(nearest: &[u32], kelvin: &[f32], pixels: &mut [u64]) {
    for (pixel, (&z, &k)) in pixels.iter_mut().zip(nearest.iter().zip(kelvin)) {
        let limit = occlusion_limit_m(f64::from(f32::from_bits(z)));
        // Rounded to nearest, then down a step where that went up. The limit is at least
        // `OCCLUSION_TOLERANCE_M` (never NaN): its `f32` is positive, and the step below it is
        // the bits minus one (from infinity, `f32::MAX`).
        let rounded = limit as f32;
        let limit = if f64::from(rounded) > limit {
            f32::from_bits(rounded.to_bits().saturating_sub(1))
        } else {
            rounded
        };
        *pixel = (u64::from(limit.to_bits()) << 32) | u64::from(k.to_bits());
    }
}

/// The temperature of every valid point given its record (from [`pixel_codes`], in
/// `temperature_k` as an `f64`'s bits, replaced in place) and its pixel's entry in `pixels`
/// ([`seen_pixels`]): the pixel's reading if the point's depth is at most the pixel's limit,
/// else NaN (occluded), and NaN for a point with no pixel; and the counts of the points' fates
/// (`n_occluded`, `n_no_reading`, `n_with_temperature`, `n_hot`). One loop of reads that land
/// anywhere in the image, without a branch: the reads overlap instead of each waiting for the
/// last, and with AVX2 or AVX-512 they are vector gathers. Compiled like [`pixel_codes`]:
/// loads, conversions from f32, comparisons and integer counts give the same results on every
/// instruction set.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512cd+avx512dq+avx512vl+avx2+fma+bmi1+bmi2+lzcnt+popcnt",
    "x86_64+avx2+fma+bmi1+bmi2+lzcnt+popcnt"
))]
fn temperatures(temperature_k: &mut [f64], pixels: &[u64], hot_k: f64) -> RegistrationStats {
    temperatures_portable(temperature_k, pixels, hot_k)
}

/// [`temperatures`] in one loop (always inlined, like [`pixel_codes_portable`]).
// `&` between the tests is deliberate, as in `pixel_codes_portable`: no branch.
#[allow(clippy::needless_bitwise_bool, clippy::inline_always)]
#[inline(always)]
fn temperatures_portable(
    temperature_k: &mut [f64],
    pixels: &[u64],
    hot_k: f64,
) -> RegistrationStats {
    let (mut n_occluded, mut n_no_reading) = (0, 0);
    let (mut n_with_temperature, mut n_hot) = (0, 0);
    for t in temperature_k.iter_mut() {
        // Only valid points have a record here: a pixel, or `OUT_OF_VIEW`.
        let (pixel, depth) = unpack(t.to_bits());
        // A point out of view reads pixel 0 in vain (the image is never empty): a select, not
        // a branch, as points fall in and out of view at random.
        let in_view = pixel < INVALID_POINT;
        let entry = pixels
            .get(if in_view { pixel as usize } else { 0 })
            .copied()
            .unwrap_or(u64::MAX);
        let (reading, limit) = unpack(entry);
        let reading = f64::from(f32::from_bits(reading));
        let seen = in_view & (f32::from_bits(depth) <= f32::from_bits(limit));
        // A select on the bits, which the compiler keeps a select.
        *t = f64::from_bits(if seen {
            reading.to_bits()
        } else {
            f64::NAN.to_bits()
        });
        let has_reading = !t.is_nan();
        n_occluded += usize::from(in_view & !seen);
        n_no_reading += usize::from(seen & !has_reading);
        n_with_temperature += usize::from(has_reading);
        n_hot += usize::from(*t > hot_k);
    }
    RegistrationStats {
        n_occluded,
        n_no_reading,
        n_with_temperature,
        n_hot,
        ..RegistrationStats::default()
    }
}

/// One block of the first sweep of [`register`] (at most [`BLOCK_POINTS`] points): the
/// records of its valid points appended to `out.records` (written there directly, then the
/// invalid points' packed away), their depths in `out.nearest`, the counts of invalid points and
/// points out of view added; `scratch` holds the records of the block's points in view and its
/// moved points.
fn project_block(
    points: &[Point3<f64>],
    thermal_from_depth: &Isometry3<f64>,
    camera: &CameraModel,
    scratch: (&mut [u64; BLOCK_POINTS], &mut Moved),
    out: &mut Projected,
) {
    let n = points.len().min(BLOCK_POINTS);
    let points = &points[..n];
    let (in_view, moved) = scratch;
    let start = out.records.len();
    out.records.resize(start + n, 0.0);
    let records = &mut out.records[start..];
    // The pixel (row-major index) and the depth of every point, or why it has none.
    pixel_codes(points, thermal_from_depth, camera, records, moved);
    // Each point's vote for its pixel's nearest depth.
    let (n_invalid, n_outside_view) = nearest_depths(records, &mut out.nearest, in_view);
    out.stats.n_invalid += n_invalid;
    out.stats.n_outside_view += n_outside_view;
    if n_invalid > 0 {
        // The records of the valid points, packed in place without a branch: every one is
        // written at the end of the packed ones (never past itself), which move on past a
        // valid one only.
        let mut n_packed = 0;
        for i in 0..records.len() {
            let record = records.get(i).copied().unwrap_or_default();
            if let Some(slot) = records.get_mut(n_packed) {
                *slot = record;
            }
            n_packed += usize::from(unpack(record.to_bits()).0 != INVALID_POINT);
        }
        out.records.truncate(start + n_packed);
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

    /// [`register`] as it was first written, one point at a time, with the z-buffer in its
    /// plainest form (a first pass for each pixel's nearest depth): the reference the faster one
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
        // The pixel (col, row, row-major index) and f32 depth of each kept point.
        let mut on_pixel = Vec::with_capacity(points.len());
        let mut nearest = vec![f32::INFINITY; camera.width() as usize * camera.height() as usize];
        for p in points {
            if !is_valid_depth_point(p) {
                stats.n_invalid += 1;
                continue;
            }
            kept.push(*p);
            let in_thermal = thermal_from_depth * p;
            let pixel = camera.pixel(&in_thermal).map(|(col, row)| {
                let i = row as usize * camera.width() as usize + col as usize;
                let z = in_thermal.z as f32;
                nearest[i] = nearest[i].min(z);
                (col, row, i, z)
            });
            on_pixel.push(pixel);
        }
        let mut temperature_k = Vec::with_capacity(kept.len());
        for pixel in on_pixel {
            let t = match pixel {
                None => {
                    stats.n_outside_view += 1;
                    f64::NAN
                }
                Some((_, _, i, z)) if f64::from(z) > occlusion_limit_m(f64::from(nearest[i])) => {
                    stats.n_occluded += 1;
                    f64::NAN
                }
                Some((col, row, _, _)) => {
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
        assert_eq!(r.stats.n_occluded, 0);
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
        assert!(whole.stats.n_occluded > 0);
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
                assert!(s.n_occluded > 0);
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
            records: &mut [f64],
            moved: &mut Moved,
        ) {
            pixel_codes_portable(points, thermal_from_depth, camera, records, moved);
        }
        #[multiversion(targets("x86_64+avx2+fma+bmi1+bmi2+lzcnt+popcnt"))]
        fn seen_pixels_avx2(nearest: &[u32], kelvin: &[f32], pixels: &mut [u64]) {
            seen_pixels_portable(nearest, kelvin, pixels);
        }
        #[multiversion(targets("x86_64+avx2+fma+bmi1+bmi2+lzcnt+popcnt"))]
        fn temperatures_avx2(
            temperature_k: &mut [f64],
            pixels: &[u64],
            hot_k: f64,
        ) -> RegistrationStats {
            temperatures_portable(temperature_k, pixels, hot_k)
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
                let mut want = vec![0.0; points.len()];
                let moved = &mut Moved::default();
                pixel_codes_portable(&points, &extrinsic, cam, &mut want, moved);
                let mut got = vec![1.0; points.len()];
                pixel_codes(&points, &extrinsic, cam, &mut got, moved);
                assert_eq!(bits(&got), bits(&want));
                let mut got = vec![1.0; points.len()];
                pixel_codes_avx2(&points, &extrinsic, cam, &mut got, moved);
                assert_eq!(bits(&got), bits(&want));
                let pixels = || want.iter().map(|r| unpack(r.to_bits()).0);
                assert!(pixels().filter(|&p| p < INVALID_POINT).count() > 10_000);
                assert!(pixels().any(|p| p == INVALID_POINT) && pixels().any(|p| p == OUT_OF_VIEW));
                // Pixels of every kind of reading: NaN, hot, not hot.
                let n_pixels = cam.width() as usize * cam.height() as usize;
                let kelvin: Vec<f32> = (0..n_pixels)
                    .map(|i| match i % 7 {
                        0 => f32::NAN,
                        k => 290.0 + k as f32 * 3.3,
                    })
                    .collect();
                let mut nearest = vec![FAR; n_pixels];
                nearest_depths(&want, &mut nearest, &mut [0; BLOCK_POINTS]);
                let mut pixels = vec![0; n_pixels];
                seen_pixels_portable(&nearest, &kelvin, &mut pixels);
                for seen in [seen_pixels, seen_pixels_avx2] {
                    let mut got = vec![1; n_pixels];
                    seen(&nearest, &kelvin, &mut got);
                    assert_eq!(got, pixels);
                }
                let valid: Vec<f64> = want
                    .iter()
                    .filter(|r| unpack(r.to_bits()).0 != INVALID_POINT)
                    .copied()
                    .collect();
                let mut want_t = valid.clone();
                let want_stats = temperatures_portable(&mut want_t, &pixels, 301.0);
                let mut got_t = valid.clone();
                assert_eq!(temperatures(&mut got_t, &pixels, 301.0), want_stats);
                assert_eq!(bits(&got_t), bits(&want_t));
                let mut got_t = valid.clone();
                assert_eq!(temperatures_avx2(&mut got_t, &pixels, 301.0), want_stats);
                assert_eq!(bits(&got_t), bits(&want_t));
                let s = want_stats;
                assert!(s.n_no_reading > 0 && s.n_hot > 0 && s.n_hot < s.n_with_temperature);
                assert!(s.n_occluded > 0);
            }
        }
    }

    #[test]
    fn only_the_nearest_points_of_a_pixel_take_its_reading() {
        let cam = CameraModel::pinhole(4, 3, 2.0, 2.0, 1.5, 1.0).unwrap();
        // Pixel (2, 1) reads 350 K; pixel (3, 2) has no reading.
        let mut kelvin = vec![300.0; 12];
        kelvin[6] = 350.0;
        kelvin[11] = f32::NAN;
        let img = ThermalImage::from_kelvin(4, 3, kelvin).unwrap();
        // Points on the ray of pixel (2, 1), u = 2·x/z + 1.5, v = 2·y/z + 1, at depth z.
        let on_axis = |z: f64| Point3::new(0.25 * z, 0.0, z);
        let on_corner = |z: f64| Point3::new(0.75 * z, 0.5 * z, z);
        let pts = [
            // Near: the absolute 5 cm rules (3 % of 1 m is 3 cm).
            on_axis(1.1),
            on_axis(1.0),
            on_axis(1.049),
            on_axis(f64::NAN),
            // On another pixel, alone: seen.
            Point3::new(-0.25 * 9.0, 0.0, 9.0),
            // A pixel with no reading: its nearest has none, the one behind is occluded.
            on_corner(4.0),
            on_corner(5.0),
        ];
        let r = register(&pts, &Isometry3::identity(), &cam, &img, 340.0).unwrap();
        let t = &r.temperature_k;
        assert!(t[0].is_nan(), "1.1 m is behind 1.0 m + 5 cm");
        assert_eq!((t[1], t[2], t[3]), (350.0, 350.0, 300.0));
        assert!(t[4].is_nan() && t[5].is_nan());
        let s = r.stats;
        assert_eq!((s.n_invalid, s.n_outside_view), (1, 0));
        assert_eq!((s.n_occluded, s.n_no_reading), (2, 1));
        assert_eq!((s.n_with_temperature, s.n_hot), (3, 2));
        let parts = s.n_invalid + s.n_outside_view + s.n_occluded + s.n_no_reading;
        assert_eq!(parts + s.n_with_temperature, s.n_points_in);
        // Far: the relative 3 % rules.
        let pts = [on_axis(10.0), on_axis(10.29), on_axis(10.31)];
        let r = register(&pts, &Isometry3::identity(), &cam, &img, 340.0).unwrap();
        assert_eq!(r.temperature_k[..2], [350.0, 350.0]);
        assert!(r.temperature_k[2].is_nan());
        assert!((occlusion_limit_m(1.0) - 1.05).abs() < 1e-12);
        assert!((occlusion_limit_m(10.0) - 10.3).abs() < 1e-12);
    }

    /// The limit [`seen_pixels`] keeps for a pixel is the rule's, rounded down to `f32`: an
    /// `f32` depth passes the `f32` test exactly when it passes the rule in `f64`.
    #[test]
    fn pixel_limits_are_the_rule_rounded_down_to_f32() {
        let mut rng = crate::rng::SplitMix64::new(5);
        let mut nearest: Vec<u32> = (0..20_000)
            .map(|_| (rng.range(0.0, 12.0) as f32).to_bits())
            .collect();
        nearest.extend([
            FAR,
            0,
            f32::MAX.to_bits(),
            1.0f32.to_bits(),
            10.0f32.to_bits(),
        ]);
        let kelvin: Vec<f32> = (0..nearest.len()).map(|i| 290.0 + i as f32).collect();
        let mut pixels = vec![0; nearest.len()];
        seen_pixels_portable(&nearest, &kelvin, &mut pixels);
        for ((&z, &k), &entry) in nearest.iter().zip(&kelvin).zip(&pixels) {
            let (reading, limit) = unpack(entry);
            assert_eq!(reading, k.to_bits());
            let want = occlusion_limit_m(f64::from(f32::from_bits(z)));
            let (limit, above) = (f32::from_bits(limit), f32::from_bits(limit + 1));
            assert!(f64::from(limit) <= want, "{z}");
            // No pixel reached (infinitely far): the limit is infinite.
            assert!(limit == f32::INFINITY || f64::from(above) > want, "{z}");
            assert_eq!(limit == f32::INFINITY, z == FAR);
        }
    }

    /// Pinhole pixel rays through `(u, v)`, z = 1.
    fn ray(u: f64, v: f64, f: f64, cx: f64, cy: f64) -> Vector3<f64> {
        Vector3::new((u - cx) / f, (v - cy) / f, 1.0)
    }

    /// The scene of issue 16: a hot 0.5 m square at 2 m before a cold wall at 4 m, seen by a
    /// depth camera and by a thermal camera 7.5 cm to its right. The depth camera sees a strip
    /// of wall, left of the square, that the square hides from the thermal camera; without the
    /// z-buffer those points landed on pixels showing the square and took 600 K.
    #[test]
    fn the_wall_hidden_behind_a_hot_object_takes_no_temperature() {
        let (object_z, wall_z) = (2.0, 4.0);
        // The square's centre is off the axis so that no edge falls on a pixel boundary.
        let (ox, oy, half) = (0.03, 0.02, 0.25);
        let baseline = Vector3::new(0.075, 0.0, 0.0);
        let thermal_from_depth =
            Isometry3::from_parts(Translation3::from(-baseline), UnitQuaternion::identity());
        let on_object = |x: f64, y: f64| (x - ox).abs() <= half && (y - oy).abs() <= half;
        // The thermal camera's picture, ray-cast from its own centre (depth-frame baseline).
        let (tf, tcx, tcy) = (144.0, 79.5, 59.5);
        let cam = CameraModel::pinhole(160, 120, tf, tf, tcx, tcy).unwrap();
        let kelvin = (0..160 * 120)
            .map(|i| {
                let d = ray(f64::from(i % 160), f64::from(i / 160), tf, tcx, tcy);
                let hit = baseline + d * object_z;
                if on_object(hit.x, hit.y) {
                    600.0
                } else {
                    300.0
                }
            })
            .collect();
        let img = ThermalImage::from_kelvin(160, 120, kelvin).unwrap();
        // The depth camera: three times the thermal resolution, the same field of view.
        let (df, dcx, dcy) = (432.0, 239.5, 179.5);
        let points: Vec<Point3<f64>> = (0..480 * 360)
            .map(|i| {
                let d = ray(f64::from(i % 480), f64::from(i / 480), df, dcx, dcy);
                let z = if on_object(d.x * object_z, d.y * object_z) {
                    object_z
                } else {
                    wall_z
                };
                Point3::from(d * z)
            })
            .collect();
        let r = register(&points, &thermal_from_depth, &cam, &img, 373.15).unwrap();
        let (mut object, mut hidden, mut seen) = ([0, 0, 0], [0, 0, 0], [0, 0, 0]);
        // Per class: [NaN, 300 K, 600 K].
        let bin = |t: f64| {
            if t.is_nan() {
                0
            } else if t == 300.0 {
                1
            } else {
                assert_eq!(t, 600.0);
                2
            }
        };
        for (p, &t) in r.points().zip(&r.temperature_k) {
            let in_thermal = thermal_from_depth * p;
            if cam.pixel(&in_thermal).is_none() {
                assert!(t.is_nan());
            } else if p.z == object_z {
                object[bin(t)] += 1;
            } else {
                // From the thermal camera, the way to this wall point crosses z = 2 here.
                let crossing = baseline + in_thermal.coords * (object_z / wall_z);
                if on_object(crossing.x, crossing.y) {
                    hidden[bin(t)] += 1;
                } else {
                    seen[bin(t)] += 1;
                }
            }
        }
        // The hidden strip is 8 cm wide at 4 m: three thermal pixels, over 600 points.
        let n_hidden: usize = hidden.iter().sum();
        assert!(n_hidden > 600, "{hidden:?}");
        // None of it takes the square's heat; all but the points on the square's outline, on
        // pixels whose centre sees the wall (and so read 300 K), take nothing.
        assert_eq!(hidden[2], 0, "{hidden:?}");
        assert!(hidden[0] * 100 >= n_hidden * 95, "{hidden:?}");
        // The square is never occluded; all but its outline read 600 K.
        let n_object: usize = object.iter().sum();
        assert_eq!(object[0], 0, "{object:?}");
        assert!(object[2] * 100 >= n_object * 95, "{object:?}");
        // The wall the thermal camera sees is cold; only mixed pixels on the outline (a square
        // point nearer on the same pixel) lose it.
        let n_seen: usize = seen.iter().sum();
        assert_eq!(seen[2], 0, "{seen:?}");
        assert!(seen[1] * 100 >= n_seen * 99, "{seen:?}");
        // The hot points are the square's: the hot cluster does not grow onto the wall.
        assert_eq!(r.stats.n_hot, object[2]);
        assert_eq!(r.stats.n_occluded, hidden[0] + seen[0]);
        assert_eq!(r.stats.n_no_reading, 0);
    }

    /// A single flat surface at a grazing angle spreads the points of one pixel over several
    /// centimetres of depth: beyond the absolute tolerance, within the relative one. It stays
    /// whole (the nearest of its pixel's points does not hide the others).
    #[test]
    fn a_plane_at_a_grazing_angle_is_not_self_occluded() {
        let cam = camera();
        let thermal_from_depth = Isometry3::from_parts(
            Translation3::new(-0.075, 0.0, 0.0),
            UnitQuaternion::identity(),
        );
        let img = ThermalImage::from_kelvin(160, 120, vec![300.0; 160 * 120]).unwrap();
        // The plane through (0, 0, 3) whose normal is 70° from the optical axis, sampled every
        // 5 mm: about 50 points to a thermal pixel.
        let incidence = 70.0f64.to_radians();
        let along = Vector3::new(incidence.cos(), 0.0, incidence.sin());
        let points: Vec<Point3<f64>> = (0..320 * 200)
            .map(|i| {
                let s = -0.8 + f64::from(i % 320) * 0.005;
                let t = -0.5 + f64::from(i / 320) * 0.005;
                Point3::new(0.0, t, 3.0) + along * s
            })
            .collect();
        let r = register(&points, &thermal_from_depth, &cam, &img, 373.15).unwrap();
        let s = r.stats;
        assert_eq!(s.n_outside_view, 0);
        assert!(s.n_occluded * 1000 <= s.n_points_in, "{s:?}");
        assert_eq!(s.n_with_temperature + s.n_occluded, s.n_points_in);
        // The case is a grazing one: on some pixels the points span more than the absolute
        // tolerance alone would keep.
        let mut span = vec![(f64::INFINITY, f64::NEG_INFINITY); 160 * 120];
        for p in &points {
            let in_thermal = thermal_from_depth * p;
            let (col, row) = cam.pixel(&in_thermal).unwrap();
            let (near, far) = &mut span[row as usize * 160 + col as usize];
            *near = near.min(in_thermal.z);
            *far = far.max(in_thermal.z);
        }
        let widest = span
            .iter()
            .map(|(near, far)| far - near)
            .filter(|d| d.is_finite())
            .fold(0.0, f64::max);
        assert!(widest > OCCLUSION_TOLERANCE_M, "{widest}");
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
