//! The projection kernel of [`super::register_with`]: points moved and projected in blocks, the
//! nearest depth per pixel (the occlusion test), and each point's temperature; portable code
//! beside the versions `multiversion` compiles for wider vector units.

use multiversion::multiversion;
use nalgebra::{Isometry3, Point3};

use super::{RegistrationStats, occlusion_limit_m};
use crate::camera::CameraModel;

/// Clouds of at least this many points are registered on two threads (when rayon has them);
/// the result does not depend on it.
pub const PARALLEL_MIN_POINTS: usize = 1 << 16;
/// Points per block of the first sweep of [`register`]: a block's buffers stay in L1.
pub(super) const BLOCK_POINTS: usize = 512;
/// Before a block is projected, the points this many blocks later are read ([`read_ahead`]).
pub(super) const READ_AHEAD_BLOCKS: usize = 2;
/// The pixel of a valid point's record ([`record`]) when the point is behind the thermal camera
/// or outside its image (`NO_PIXEL` cut to 32 bits).
pub(super) const OUT_OF_VIEW: u32 = u32::MAX;
/// The pixel of the record of a point that is not valid ([`is_valid_depth_point`]).
pub(super) const INVALID_POINT: u32 = u32::MAX - 1;
/// The nearest depth of a pixel no point has reached yet: `f32::INFINITY`'s bits. For depths
/// of points in view (positive, not NaN) the order of the bits is the order of the numbers.
pub(super) const FAR: u32 = 0x7f80_0000;

/// A point's record between the sweeps of [`register`]: its pixel (row-major index,
/// [`OUT_OF_VIEW`] or [`INVALID_POINT`]) in the low 32 bits and the bits of its thermal-frame
/// depth rounded to `f32` in the high 32 bits.
// Always inlined, like `pixel_codes_portable`, its caller.
#[allow(clippy::inline_always)]
#[inline(always)]
pub(super) fn record(pixel: u32, depth_m: f32) -> u64 {
    (u64::from(depth_m.to_bits()) << 32) | u64::from(pixel)
}

/// The pixel and the depth's bits of a [`record`].
#[allow(clippy::inline_always)]
#[inline(always)]
pub(super) fn unpack(record: u64) -> (u32, u32) {
    (record as u32, (record >> 32) as u32)
}

/// What the first sweep of [`register`] gives for a part of the cloud.
#[derive(Debug)]
pub(super) struct Projected {
    /// The [`record`] of each valid point, in input order, as the bits of an `f64`: the second
    /// sweep replaces each with the point's temperature, so the temperature vector is its own
    /// scratch.
    pub(super) records: Vec<f64>,
    /// The bits of the nearest depth (`f32`) of the points on each pixel, row-major, [`FAR`]
    /// where none is.
    pub(super) nearest: Vec<u32>,
    /// `n_invalid` and `n_outside_view`.
    pub(super) stats: RegistrationStats,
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
pub(super) struct Moved {
    pub(super) x: [f64; BLOCK_POINTS],
    pub(super) y: [f64; BLOCK_POINTS],
    pub(super) z: [f64; BLOCK_POINTS],
    pub(super) valid: [bool; BLOCK_POINTS],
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
pub(super) fn pixel_codes(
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
/// `moved`; then [`CameraModel::pixel_code_of`] of the moved points (without the distortion
/// polynomial for an undistorted camera), and their records. In one
/// loop the two sets of constants (quaternion and translation; intrinsics, distortion and image
/// size) did not fit the vector registers together and were reloaded at every step: two loops
/// are 5–10 % faster, with the same arithmetic.
// `&` between the tests is deliberate: evaluating them all keeps the loop free of branches.
// Always inlined: in a build for a CPU of its own (`pixel_codes`), a call would run this
// baseline one instead.
#[allow(clippy::needless_bitwise_bool, clippy::inline_always)]
#[inline(always)]
pub(super) fn pixel_codes_portable(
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
    let undistorted = camera.is_undistorted();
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
        if undistorted {
            codes::<false>(camera, moved, records);
        } else {
            codes::<true>(camera, moved, records);
        }
    }
}

/// The [`record`] of each moved point of a block ([`pixel_codes_portable`]'s second loop), by
/// [`CameraModel::pixel_code_of`].
#[allow(clippy::inline_always)]
#[inline(always)]
fn codes<const DISTORTED: bool>(camera: &CameraModel, moved: &Moved, records: &mut [f64]) {
    let from = moved.x.iter().zip(&moved.y).zip(&moved.z).zip(&moved.valid);
    for (record, (((&x, &y), &z), &valid)) in records.iter_mut().zip(from) {
        // An index in the image fits 32 bits (see above); `NO_PIXEL` becomes `OUT_OF_VIEW`.
        let pixel = camera.pixel_code_of::<DISTORTED>(x, y, z) as u32;
        let pixel = if valid { pixel } else { INVALID_POINT };
        *record = f64::from_bits(self::record(pixel, z as f32));
    }
}

/// Each point of `records` with a pixel lowers that pixel's nearest depth in `nearest` to its
/// own; returns the counts of the records' invalid points and points out of view. The records
/// of the points in view are first packed into `in_view` (without a branch, as in
/// [`project_block`]), so that the loop of updates has no test at all: with the points out of
/// view in it, under a select or a branch, it took twice as long. The updates land anywhere in
/// the image, like the reads of [`temperatures`], and do not vectorise: they are most of what
/// the z-buffer costs.
pub(super) fn nearest_depths(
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
pub(super) fn seen_pixels(nearest: &[u32], kelvin: &[f32], pixels: &mut [u64]) {
    seen_pixels_portable(nearest, kelvin, pixels);
}

/// [`seen_pixels`] (always inlined, like [`pixel_codes_portable`]).
#[allow(clippy::inline_always)]
#[inline(always)]
pub(super) fn seen_pixels_portable(nearest: &[u32], kelvin: &[f32], pixels: &mut [u64]) {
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
pub(super) fn temperatures(
    temperature_k: &mut [f64],
    pixels: &[u64],
    hot_k: f64,
) -> RegistrationStats {
    temperatures_portable(temperature_k, pixels, hot_k)
}

/// [`temperatures`] in one loop (always inlined, like [`pixel_codes_portable`]).
// `&` between the tests is deliberate, as in `pixel_codes_portable`: no branch.
#[allow(clippy::needless_bitwise_bool, clippy::inline_always)]
#[inline(always)]
pub(super) fn temperatures_portable(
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

/// Reads a coordinate of every other point of `points` (one in each 48 bytes: every cache line)
/// and discards it: [`project_block`] reads the block [`READ_AHEAD_BLOCKS`] ahead of its own, so
/// that its cache lines are on their way while the blocks before it are computed. The hardware
/// prefetcher alone left the first loop of [`pixel_codes`] waiting on memory at every block:
/// on the bench's 500k points, perf put 36 % of the samples in [`pixel_codes`] before, 18 %
/// after and 15 % here, and the call took about a fifth less (docs/performance.md). Safe Rust
/// has no prefetch instruction (the workspace forbids `unsafe`): these are plain loads, all
/// independent, so that many are in flight at once.
pub(super) fn read_ahead(points: &[Point3<f64>]) {
    let mut bits = 0u64;
    for p in points.iter().step_by(2) {
        bits ^= p.x.to_bits();
    }
    std::hint::black_box(bits);
}

/// One block of the first sweep of [`register`], the first [`BLOCK_POINTS`] points of `rest`
/// (the cloud from the block on, whose later points are read ahead): the records of its valid
/// points appended to `out.records` (written there directly, then the invalid points' packed
/// away), their depths in `out.nearest`, the counts of invalid points and points out of view
/// added; `scratch` holds the records of the block's points in view and its moved points.
pub(super) fn project_block(
    rest: &[Point3<f64>],
    thermal_from_depth: &Isometry3<f64>,
    camera: &CameraModel,
    scratch: (&mut [u64; BLOCK_POINTS], &mut Moved),
    out: &mut Projected,
) {
    let n = rest.len().min(BLOCK_POINTS);
    let points = &rest[..n];
    if let Some(ahead) = rest.get(READ_AHEAD_BLOCKS * BLOCK_POINTS..) {
        read_ahead(&ahead[..ahead.len().min(BLOCK_POINTS)]);
    }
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
