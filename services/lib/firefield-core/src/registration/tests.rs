use multiversion::multiversion;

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

thread_local! {
    /// One workspace per test thread, reused by every test the thread runs, in whatever order.
    static WORKSPACE: std::cell::RefCell<RegistrationWorkspace> =
        std::cell::RefCell::new(RegistrationWorkspace::new());
}

/// The bits of a result: its points, temperatures and counts (NaN equal to NaN), or its error.
fn bits_of(
    r: &Result<Registered<'_>, RegistrationError>,
) -> Result<RegisteredBits, RegistrationError> {
    r.as_ref()
        .map(|r| RegisteredBits {
            points: r.points().copied().collect(),
            temperature_bits: r.temperature_k.iter().map(|t| t.to_bits()).collect(),
            stats: r.stats,
        })
        .map_err(Clone::clone)
}

#[derive(Debug, PartialEq)]
struct RegisteredBits {
    points: Vec<Point3<f64>>,
    temperature_bits: Vec<u64>,
    stats: RegistrationStats,
}

/// [`super::register`] (every test here calls this one), checked against this thread's
/// workspace, which has registered other clouds into other images before: the same points,
/// temperatures to the bit, counts and errors. The result goes back into the workspace.
fn register<'a>(
    points: &'a [Point3<f64>],
    thermal_from_depth: &Isometry3<f64>,
    camera: &CameraModel,
    image: &ThermalImage,
    hot_k: f64,
) -> Result<Registered<'a>, RegistrationError> {
    let fresh = super::register(points, thermal_from_depth, camera, image, hot_k);
    WORKSPACE.with(|w| {
        let mut w = w.borrow_mut();
        let reused = w.register(points, thermal_from_depth, camera, image, hot_k);
        assert_eq!(
            bits_of(&reused),
            bits_of(&fresh),
            "a reused workspace differs"
        );
        if let Ok(r) = reused {
            w.recycle(r.temperature_k);
        }
    });
    fresh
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
    // The distorted camera, and one without distortion (whose projection leaves the
    // polynomial out).
    let pinhole = CameraModel::pinhole(160, 120, 150.0, 140.0, 80.5, 59.5).unwrap();
    for cam in [camera(), pinhole] {
        equals_the_reference_on_one_thread_and_on_two(&cam);
    }
}

fn equals_the_reference_on_one_thread_and_on_two(cam: &CameraModel) {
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
        let want = reference_register(&points, &iso, cam, &img, 305.0);
        let bits = |t: &[f64]| t.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let got = pool
                .install(|| register(&points, &iso, cam, &img, 305.0))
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

/// A frame of [`a_workspace_registers_like_a_fresh_one_after_any_frame`].
type Frame<'a> = (
    &'a [Point3<f64>],
    &'a CameraModel,
    &'a ThermalImage,
    Occlusion,
    usize,
);

#[test]
fn a_workspace_registers_like_a_fresh_one_after_any_frame() {
    // Large then small images, one thread and two, both occlusion rules, an error, an empty
    // cloud, and a recycled vector of another length full of other numbers: every result
    // equals a fresh one.
    let mut rng = crate::rng::SplitMix64::new(77);
    let cloud = |n: usize, rng: &mut crate::rng::SplitMix64| -> Vec<Point3<f64>> {
        (0..n)
            .map(|i| {
                if i % 31 == 0 {
                    Point3::new(0.0, 0.0, 0.0)
                } else {
                    Point3::new(
                        rng.range(-3.0, 3.0),
                        rng.range(-2.0, 2.0),
                        rng.range(0.3, 8.0),
                    )
                }
            })
            .collect()
    };
    let big_camera = CameraModel::pinhole(640, 512, 500.0, 500.0, 319.5, 255.5).unwrap();
    let big_image = ThermalImage::from_kelvin(
        640,
        512,
        (0..640 * 512)
            .map(|i| 290.0 + (i % 997) as f32 * 0.1)
            .collect(),
    )
    .unwrap();
    let iso = Isometry3::from_parts(
        Translation3::new(0.02, -0.01, 0.03),
        UnitQuaternion::from_euler_angles(0.01, -0.02, 0.005),
    );
    let large = cloud(PARALLEL_MIN_POINTS * 2 + 7, &mut rng);
    let small = cloud(5_000, &mut rng);
    // The cloud, the camera and its image, the rule, the threads.
    let frames: [Frame<'_>; 8] = [
        (&large, &big_camera, &big_image, Occlusion::ZBuffer, 2),
        (&small, &camera(), &coded_image(), Occlusion::ZBuffer, 1),
        (&large, &camera(), &coded_image(), Occlusion::Paper, 2),
        (&large, &big_camera, &big_image, Occlusion::ZBuffer, 1),
        (&small, &big_camera, &coded_image(), Occlusion::ZBuffer, 1),
        (&[], &big_camera, &big_image, Occlusion::ZBuffer, 1),
        (&small, &big_camera, &big_image, Occlusion::Paper, 2),
        (&large, &camera(), &coded_image(), Occlusion::ZBuffer, 2),
    ];
    let mut workspace = RegistrationWorkspace::new();
    for (round, &(points, cam, img, occlusion, threads)) in frames.iter().enumerate() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let fresh = pool.install(|| register_with(points, &iso, cam, img, 305.0, occlusion));
        let reused =
            pool.install(|| workspace.register_with(points, &iso, cam, img, 305.0, occlusion));
        assert_eq!(bits_of(&reused), bits_of(&fresh), "frame {round}");
        assert_eq!(
            fresh.is_err(),
            round == 4,
            "frame {round}: only the mismatched image fails"
        );
        // Given back, the vector is the next result's; a longer one of other numbers, too.
        let given = match reused {
            Ok(r) if round % 3 == 2 => vec![-1.5; r.temperature_k.len() + 1000],
            Ok(r) => r.temperature_k,
            Err(_) => continue,
        };
        let at = given.as_ptr();
        let fits = given.capacity() >= points.len();
        workspace.recycle(given);
        if fits {
            let again = workspace.register(points, &iso, cam, img, 305.0).unwrap();
            assert_eq!(
                again.temperature_k.as_ptr(),
                at,
                "frame {round}: not reused"
            );
            workspace.recycle(again.temperature_k);
        }
    }
}
