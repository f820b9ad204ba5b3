//! Thermal–depth registration (docs/method.md, "Thermal–depth registration"): every depth point is
//! moved into the thermal camera frame with `thermal_from_depth`, projected with the thermal
//! intrinsics and distortion, and takes the temperature of the pixel it lands on — if the thermal
//! camera sees it: of the points on one pixel only the nearest (within [`occlusion_limit_m`]) do;
//! the others are hidden behind them from the thermal camera and take none.

use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use crate::camera::CameraModel;
use crate::reuse::{emptied, filled, sized};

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
/// sweep goes block by block (`BLOCK_POINTS` points, whose buffers stay in L1; each block first
/// reads the points two blocks on, so that they arrive in time, `read_ahead`): the pixel and the
/// thermal-frame depth of every point (arithmetic on the points alone, `pixel_codes`),
/// the point's record, kept in the temperature vector itself; then each point in view lowers
/// its pixel's nearest depth (`nearest_depths`). Once every point has voted, each pixel's
/// deepest depth still seen and its reading are put side by side (`seen_pixels`), and the
/// second sweep reads each point's pixel (one read, which lands anywhere in the image and
/// mostly misses the cache; in a loop of their own the reads overlap) and replaces the record
/// with the temperature or NaN (`temperatures`). Clouds of at least [`PARALLEL_MIN_POINTS`]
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
/// its pixel's reading, as the paper does (no point is then counted occluded). A caller that
/// registers frame after frame keeps a [`RegistrationWorkspace`] instead.
pub fn register_with<'a>(
    points: &'a [Point3<f64>],
    thermal_from_depth: &Isometry3<f64>,
    camera: &CameraModel,
    image: &ThermalImage,
    hot_k: f64,
    occlusion: Occlusion,
) -> Result<Registered<'a>, RegistrationError> {
    RegistrationWorkspace::new().register_with(
        points,
        thermal_from_depth,
        camera,
        image,
        hot_k,
        occlusion,
    )
}

/// What registration keeps from one frame to the next: the z-buffer and the pixels' table of
/// the thermal image (4 MB at 640 × 512, twice the z-buffer on two threads), and the
/// temperature vector of a result given back with [`Self::recycle`] (8 bytes a point). A
/// service that registers every frame keeps one, so that these are allocated, and their pages
/// mapped by the kernel, once. Fresh, they may come back from the kernel at every call,
/// depending on the allocator's state: in a scratch loop of the bench's 500k-point frame, 1,904
/// page faults a call and nearly twice the time (docs/performance.md).
#[derive(Debug, Default)]
pub struct RegistrationWorkspace {
    /// The nearest depths of each half of the cloud ([`Projected::nearest`]).
    nearest: [Vec<u32>; 2],
    /// [`seen_pixels`]'s table.
    pixels: Vec<u64>,
    /// The records of the second half, on two threads.
    second_records: Vec<f64>,
    /// A result's temperature vector, given back: the next result's.
    temperatures: Vec<f64>,
}

impl RegistrationWorkspace {
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// [`register`], in this workspace: the same result.
    pub fn register<'a>(
        &mut self,
        points: &'a [Point3<f64>],
        thermal_from_depth: &Isometry3<f64>,
        camera: &CameraModel,
        image: &ThermalImage,
        hot_k: f64,
    ) -> Result<Registered<'a>, RegistrationError> {
        self.register_with(
            points,
            thermal_from_depth,
            camera,
            image,
            hot_k,
            Occlusion::ZBuffer,
        )
    }

    /// Gives back a result's temperature vector (`Registered::temperature_k`, or the vector
    /// taken from it) for the next result to use. Any `Vec<f64>` will do: its contents are not
    /// read.
    pub fn recycle(&mut self, temperature_k: Vec<f64>) {
        if temperature_k.capacity() > self.temperatures.capacity() {
            self.temperatures = temperature_k;
        }
    }

    /// [`register_with`], in this workspace: the same result.
    pub fn register_with<'a>(
        &mut self,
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
        let project = |part_points: &[Point3<f64>], mut records: Vec<f64>, nearest: Vec<u32>| {
            records.reserve(part_points.len());
            let mut part = Projected {
                records,
                nearest,
                stats: RegistrationStats::default(),
            };
            // Scratch for every block, filled once.
            let mut in_view = [0u64; BLOCK_POINTS];
            let mut moved = Moved::default();
            for start in (0..part_points.len()).step_by(BLOCK_POINTS) {
                project_block(
                    &part_points[start..],
                    thermal_from_depth,
                    camera,
                    (&mut in_view, &mut moved),
                    &mut part,
                );
            }
            part
        };
        let parallel = points.len() >= PARALLEL_MIN_POINTS && rayon::current_num_threads() > 1;
        let [first_nearest, second_nearest] = &mut self.nearest;
        let mut records = emptied(&mut self.temperatures);
        let mut whole = if parallel {
            // Two halves, joined in order: the same records, depths and counts as one pass.
            let (first, second) = points.split_at(points.len() / 2);
            // The first half's vector has room for both, so the second is copied once.
            records.reserve(points.len());
            let (mut a, b) = rayon::join(
                || project(first, records, filled(first_nearest, n_pixels, FAR)),
                || {
                    project(
                        second,
                        emptied(&mut self.second_records),
                        filled(second_nearest, n_pixels, FAR),
                    )
                },
            );
            a.records.extend_from_slice(&b.records);
            a.stats += b.stats;
            for (nearest, &other) in a.nearest.iter_mut().zip(&b.nearest) {
                *nearest = (*nearest).min(other);
            }
            self.second_records = b.records;
            *second_nearest = b.nearest;
            a
        } else {
            project(points, records, filled(first_nearest, n_pixels, FAR))
        };
        if occlusion == Occlusion::Paper {
            // No pixel has a nearest point: its limit is infinite, and every point takes it.
            whole.nearest.fill(FAR);
        }
        // What each pixel tells the second sweep, in one read: every entry is written.
        let mut pixels = sized(&mut self.pixels, n_pixels, 0);
        seen_pixels(&whole.nearest, &image.kelvin, &mut pixels);
        *first_nearest = whole.nearest;
        let table = &pixels[..];
        whole.stats += if parallel {
            let half = whole.records.len() / 2;
            let (a, b) = whole.records.split_at_mut(half);
            let (a, b) = rayon::join(
                || temperatures(a, table, hot_k),
                || temperatures(b, table, hot_k),
            );
            let mut both = a;
            both += b;
            both
        } else {
            temperatures(&mut whole.records, table, hot_k)
        };
        self.pixels = pixels;
        whole.stats.n_points_in = points.len();
        Ok(Registered {
            input: points,
            temperature_k: whole.records,
            stats: whole.stats,
        })
    }
}

mod kernel;
#[cfg(test)]
mod tests;

pub use kernel::PARALLEL_MIN_POINTS;
#[allow(clippy::wildcard_imports)]
use kernel::*;

/// Back-projects a rectified depth image (row-major units of `depth_scale_m`, 0 = no depth) into
/// the depth optical frame: pixel `(u, v)` holding `d` is `z = d·scale`,
/// `x = (u − cx)·z/fx`, `y = (v − cy)·z/fy`. Zero pixels become points at zero depth, which
/// [`register`] counts as invalid, so the counts cover every pixel.
pub fn depth_image_points(
    depth: &[u16],
    camera: &CameraModel,
    depth_scale_m: f64,
) -> Result<Vec<Point3<f64>>, RegistrationError> {
    let mut points = Vec::new();
    depth_image_points_into(depth, camera, depth_scale_m, &mut points)?;
    Ok(points)
}

/// [`depth_image_points`] into `points` (cleared first, and left empty on an error): a caller
/// that back-projects frame after frame keeps the vector, whose pages then stay mapped.
pub fn depth_image_points_into(
    depth: &[u16],
    camera: &CameraModel,
    depth_scale_m: f64,
    points: &mut Vec<Point3<f64>>,
) -> Result<(), RegistrationError> {
    points.clear();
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
    points.extend(depth.iter().enumerate().map(|(i, &d)| {
        let (u, v) = ((i % w as usize) as f64, (i / w as usize) as f64);
        let z = f64::from(d) * depth_scale_m;
        if d == 0 {
            Point3::new(0.0, 0.0, 0.0)
        } else {
            camera.unproject_rectified(u, v, z)
        }
    }));
    Ok(())
}
