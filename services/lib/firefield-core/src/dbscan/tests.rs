use std::collections::HashMap;

use nalgebra::{Point3, Vector3};
use proptest::prelude::*;

use super::*;

/// Brute force over all pairs: connected components of core points numbered by their lowest
/// core index; a border point takes the lowest cluster number among its core neighbours.
fn brute(points: &[Point3<f64>], eps: f64, min_samples: usize) -> Vec<i32> {
    let n = points.len();
    let near = |i: usize, j: usize| (points[i] - points[j]).norm_squared() <= eps * eps;
    let core: Vec<bool> = (0..n)
        .map(|i| (0..n).filter(|&j| near(i, j)).count() >= min_samples)
        .collect();
    let mut labels = vec![NOISE; n];
    let mut next = 0;
    for s in 0..n {
        if !core[s] || labels[s] != NOISE {
            continue;
        }
        // Flood the component of core points from s.
        let mut stack = vec![s];
        labels[s] = next;
        while let Some(i) = stack.pop() {
            for j in 0..n {
                if core[j] && labels[j] == NOISE && near(i, j) {
                    labels[j] = next;
                    stack.push(j);
                }
            }
        }
        next += 1;
    }
    for b in 0..n {
        if core[b] {
            continue;
        }
        labels[b] = (0..n)
            .filter(|&j| core[j] && near(b, j))
            .map(|j| labels[j])
            .min()
            .unwrap_or(NOISE);
    }
    labels
}

/// An independent reference for clouds too large for [`brute`]: every pair within eps found on
/// cubes of side eps in a hash map, then the same rules (the previous general algorithm).
fn reference(points: &[Point3<f64>], eps: f64, min_samples: usize) -> Vec<i32> {
    let n = points.len();
    let key = |p: &Point3<f64>| {
        [
            (p.x / eps).floor() as i64,
            (p.y / eps).floor() as i64,
            (p.z / eps).floor() as i64,
        ]
    };
    let mut cubes: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    for (i, p) in points.iter().enumerate() {
        cubes.entry(key(p)).or_default().push(i);
    }
    let mut neighbours: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (i, p) in points.iter().enumerate() {
        let k = key(p);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(cube) = cubes.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) else {
                        continue;
                    };
                    for &j in cube {
                        if (p - points[j]).norm_squared() <= eps * eps {
                            neighbours[i].push(j);
                        }
                    }
                }
            }
        }
    }
    let core: Vec<bool> = neighbours.iter().map(|v| v.len() >= min_samples).collect();
    let mut labels = vec![NOISE; n];
    let mut next = 0;
    for s in 0..n {
        if !core[s] || labels[s] != NOISE {
            continue;
        }
        let mut stack = vec![s];
        labels[s] = next;
        while let Some(i) = stack.pop() {
            for &j in &neighbours[i] {
                if core[j] && labels[j] == NOISE {
                    labels[j] = next;
                    stack.push(j);
                }
            }
        }
        next += 1;
    }
    for b in 0..n {
        if !core[b] {
            labels[b] = neighbours[b]
                .iter()
                .filter(|&&j| core[j])
                .map(|&j| labels[j])
                .min()
                .unwrap_or(NOISE);
        }
    }
    labels
}

thread_local! {
    /// One workspace per test thread, reused by every test the thread runs, in whatever order.
    static WORKSPACE: std::cell::RefCell<DbscanWorkspace> =
        std::cell::RefCell::new(DbscanWorkspace::new());
}

/// The labels of `dbscan`, checked against a workspace that has clustered other clouds before.
fn run(points: &[Point3<f64>], eps: f64, min_samples: usize) -> Vec<i32> {
    let params = DbscanParams::new(eps, min_samples).unwrap();
    let fresh = dbscan(points, params).unwrap();
    let reused = WORKSPACE.with(|w| w.borrow_mut().run(points, params).unwrap().to_vec());
    assert_eq!(reused, fresh, "a reused workspace gave other labels");
    fresh
}

#[test]
fn a_workspace_gives_fresh_labels_after_any_cloud() {
    // Large then small, dense then sparse, each row index, the split path, an error, an empty
    // cloud: every run equals a fresh one.
    let dense = cloud(31, 20_000, 5, 0.4, 10.0);
    let mut spread = cloud(32, 3_000, 3, 0.4, 6.0);
    spread.push(Point3::new(3e4, 0.0, 0.0));
    let mut wide = cloud(33, 2_000, 2, 0.4, 6.0);
    wide.push(Point3::new(4e7, -4e7, 4e7));
    wide.push(Point3::new(-4e7, 4e7, -4e7));
    let small = cloud(34, 300, 2, 0.3, 3.0);
    let mut bad = small.clone();
    bad[17].y = f64::NAN;
    let mut workspace = DbscanWorkspace::new();
    for (points, eps) in [
        (&dense, 0.5),
        (&small, 0.5),
        (&spread, 0.5),
        (&dense, 0.3),
        (&wide, 0.5),
        (&small, 1e-13),
        (&dense, 0.5),
    ] {
        for min_samples in [2, 10, 3] {
            let params = DbscanParams::new(eps, min_samples).unwrap();
            let fresh = dbscan(points, params).unwrap();
            assert_eq!(workspace.run(points, params).unwrap(), &fresh[..]);
            assert_eq!(
                workspace.run(&bad, params),
                Err(DbscanError::NotFinite { index: 17 })
            );
            assert_eq!(workspace.run(&[], params).unwrap(), &[] as &[i32]);
        }
    }
}

#[test]
fn two_blobs_and_noise() {
    let mut pts = Vec::new();
    for i in 0..10 {
        pts.push(Point3::new(f64::from(i) * 0.1, 0.0, 0.0));
        pts.push(Point3::new(10.0 + f64::from(i) * 0.1, 0.0, 0.0));
    }
    pts.push(Point3::new(5.0, 5.0, 5.0));
    let labels = dbscan(&pts, DbscanParams::default()).unwrap();
    assert_eq!(labels[0], 0);
    assert_eq!(labels[1], 1);
    assert!(labels.iter().step_by(2).take(10).all(|&l| l == 0));
    assert_eq!(labels[20], NOISE);
}

#[test]
fn eps_is_inclusive() {
    let pts = [Point3::new(0.0, 0.0, 0.0), Point3::new(0.5, 0.0, 0.0)];
    assert_eq!(dbscan(&pts, DbscanParams::default()).unwrap(), vec![0, 0]);
    let pts = [
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(0.500_000_1, 0.0, 0.0),
    ];
    assert_eq!(
        dbscan(&pts, DbscanParams::default()).unwrap(),
        vec![NOISE, NOISE]
    );
    // Three points on a line eps apart: with min_samples 3 only the middle one is core.
    let pts = [
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(0.5, 0.0, 0.0),
        Point3::new(1.0, 0.0, 0.0),
    ];
    assert_eq!(run(&pts, 0.5, 3), vec![0, 0, 0]);
    assert_eq!(run(&pts, 0.5, 4), vec![NOISE; 3]);
}

#[test]
fn negative_coordinates() {
    let pts = [Point3::new(-0.1, -0.1, -0.1), Point3::new(0.1, 0.1, 0.1)];
    assert_eq!(dbscan(&pts, DbscanParams::default()).unwrap(), vec![0, 0]);
    let pts: Vec<Point3<f64>> = (0..40)
        .map(|i| Point3::new(-100.0 - 0.2 * f64::from(i), -3.0, -7.5))
        .collect();
    for min_samples in [1, 2, 3, 5, 7] {
        assert_eq!(run(&pts, 0.5, min_samples), brute(&pts, 0.5, min_samples));
    }
}

#[test]
fn border_points_go_to_the_first_cluster() {
    // Two cores groups (3 points each) with a border point between them, min_samples 3.
    let pts = [
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(0.1, 0.0, 0.0),
        Point3::new(0.2, 0.0, 0.0),
        Point3::new(0.6, 0.0, 0.0), // border: near 0.2 and 1.0 only
        Point3::new(1.0, 0.0, 0.0),
        Point3::new(1.1, 0.0, 0.0),
        Point3::new(1.2, 0.0, 0.0),
    ];
    let labels = dbscan(&pts, DbscanParams::new(0.45, 3).unwrap()).unwrap();
    assert_eq!(labels, brute(&pts, 0.45, 3));
    assert_eq!(labels[3], 0);
    // A true border point (3 points within eps, min_samples 4) between two clusters, created
    // in either order: it takes the lowest id.
    let mut pts = vec![
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(0.05, 0.0, 0.0),
        Point3::new(0.1, 0.0, 0.0),
        Point3::new(0.15, 0.0, 0.0),
        Point3::new(0.58, 0.0, 0.0), // border: near 0.15 and 1.0 only
        Point3::new(1.0, 0.0, 0.0),
        Point3::new(1.05, 0.0, 0.0),
        Point3::new(1.1, 0.0, 0.0),
        Point3::new(1.15, 0.0, 0.0),
    ];
    let labels = run(&pts, 0.45, 4);
    assert_eq!(labels, brute(&pts, 0.45, 4));
    assert_eq!(labels, vec![0, 0, 0, 0, 0, 1, 1, 1, 1]);
    pts.swap(0, 8);
    let labels = run(&pts, 0.45, 4);
    assert_eq!(labels, brute(&pts, 0.45, 4));
    assert_eq!(labels, vec![0, 1, 1, 1, 0, 0, 0, 0, 1]);
}

#[test]
fn edge_cases() {
    assert!(dbscan(&[], DbscanParams::default()).unwrap().is_empty());
    assert!(run(&[], 0.5, 7).is_empty());
    let one = [Point3::new(1.0, 2.0, 3.0)];
    assert_eq!(dbscan(&one, DbscanParams::default()).unwrap(), vec![NOISE]);
    assert_eq!(
        dbscan(&one, DbscanParams::new(0.5, 1).unwrap()).unwrap(),
        vec![0]
    );
    assert_eq!(run(&one, 0.5, 5), vec![NOISE]);
    assert!(dbscan(&[Point3::new(f64::NAN, 0.0, 0.0)], DbscanParams::default()).is_err());
    assert!(
        dbscan(
            &[Point3::new(0.0, f64::INFINITY, 0.0)],
            DbscanParams::default()
        )
        .is_err()
    );
    assert!(DbscanParams::new(0.0, 2).is_err());
    assert!(DbscanParams::new(f64::NAN, 2).is_err());
    assert!(DbscanParams::new(0.5, 0).is_err());
    // Huge coordinates neither overflow nor merge far points.
    let far = [Point3::new(1e300, 0.0, 0.0), Point3::new(-1e300, 0.0, 0.0)];
    assert_eq!(
        dbscan(&far, DbscanParams::default()).unwrap(),
        vec![NOISE, NOISE]
    );
    // min_samples larger than the cloud: all noise.
    let pts: Vec<Point3<f64>> = (0..50)
        .map(|i| Point3::new(0.01 * f64::from(i), 0.0, 0.0))
        .collect();
    assert_eq!(run(&pts, 0.5, 51), vec![NOISE; 50]);
    assert_eq!(run(&pts, 0.5, 50), vec![0; 50]);
    assert_eq!(run(&pts, 0.5, usize::MAX), vec![NOISE; 50]);
    // A tiny eps and a huge one.
    assert_eq!(run(&pts, 1e-300, 1), (0..50).collect::<Vec<i32>>());
    assert_eq!(run(&pts, 1e300, 2), vec![0; 50]);
}

#[test]
fn duplicate_points() {
    // 30 copies of one point, 4 of another 0.3 away, one lone copy pair far away.
    let mut pts = vec![Point3::new(1.0, -2.0, 0.5); 30];
    pts.extend(vec![Point3::new(1.3, -2.0, 0.5); 4]);
    pts.extend(vec![Point3::new(9.0, 9.0, 9.0); 2]);
    pts.push(Point3::new(1.0, -2.0, 0.5));
    for min_samples in [1, 2, 3, 5, 31, 32, 35, 36, 40] {
        assert_eq!(
            run(&pts, 0.5, min_samples),
            brute(&pts, 0.5, min_samples),
            "min_samples {min_samples}"
        );
    }
}

#[test]
fn huge_ranges_fall_back_without_changing_the_labels() {
    // Dense clusters, a sparse scatter and far outliers: the dense row index does not fit, then
    // the keys need 128 bits, then the cloud must be split at its gaps.
    let base = cloud(7, 1500, 4, 0.4, 6.0);
    for outliers in [
        vec![Point3::new(3e4, 0.0, 0.0)],
        vec![Point3::new(4e7, -4e7, 4e7), Point3::new(-4e7, 4e7, -4e7)],
        vec![
            Point3::new(1e300, 1e300, -1e300),
            Point3::new(1e300, 1e300, -1e300),
            Point3::new(-1e300, 0.0, 0.0),
            Point3::new(1e15, 2.0, 0.0),
            Point3::new(1e15, 2.3, 0.0),
        ],
    ] {
        let mut pts = outliers.clone();
        pts.extend(&base);
        pts.extend(&outliers);
        for min_samples in [1, 2, 3, 6] {
            assert_eq!(
                run(&pts, 0.5, min_samples),
                brute(&pts, 0.5, min_samples),
                "{outliers:?}, min_samples {min_samples}"
            );
        }
    }
    // Many groups far apart: the split keeps the numbering by lowest core index.
    let mut pts = Vec::new();
    for i in 0..200 {
        let far = f64::from(i % 7) * 1e200 - 3e200;
        pts.push(Point3::new(far, 0.1 * f64::from(i % 3), 0.0));
    }
    for min_samples in [1, 2, 3, 10, 30] {
        assert_eq!(run(&pts, 0.5, min_samples), brute(&pts, 0.5, min_samples));
    }
}

/// A seeded cloud: `n_blobs` flames of `spread_m` plus uniform noise over `extent_m`.
fn cloud(seed: u64, n: usize, n_blobs: usize, spread_m: f64, extent_m: f64) -> Vec<Point3<f64>> {
    let mut rng = crate::rng::SplitMix64::new(seed);
    let centres: Vec<[f64; 3]> = (0..n_blobs.max(1))
        .map(|_| {
            [
                rng.range(0.0, extent_m),
                rng.range(0.0, extent_m),
                rng.range(0.0, 2.0),
            ]
        })
        .collect();
    (0..n)
        .map(|i| {
            if i % 5 == 4 || n_blobs == 0 {
                Point3::new(
                    rng.range(0.0, extent_m),
                    rng.range(0.0, extent_m),
                    rng.range(0.0, 2.0),
                )
            } else {
                let c = centres[i % centres.len()];
                Point3::new(
                    c[0] + rng.range(-spread_m, spread_m),
                    c[1] + rng.range(-spread_m, spread_m),
                    c[2] + rng.range(-spread_m, spread_m),
                )
            }
        })
        .collect()
}

#[test]
fn equals_the_brute_force_on_dense_and_sparse_clouds() {
    // Very dense (thousands of points per eps-ball), dense, sparse, and everything at once.
    for (seed, n, blobs, spread, extent) in [
        (1, 3000, 1, 0.3, 1.0),
        (2, 3000, 3, 0.05, 4.0),
        (3, 2500, 20, 1.0, 30.0),
        (4, 2000, 0, 0.0, 25.0),
        (5, 3000, 7, 0.4, 8.0),
    ] {
        let pts = cloud(seed, n, blobs, spread, extent);
        for min_samples in [1, 2, 3, 4, 5, 10, 25] {
            assert_eq!(
                run(&pts, 0.5, min_samples),
                brute(&pts, 0.5, min_samples),
                "seed {seed}, min_samples {min_samples}"
            );
        }
    }
}

#[test]
fn equals_the_reference_on_large_clouds() {
    for (seed, n, blobs, spread) in [
        (10, 60_000, 30, 1.0),
        (11, 30_000, 2, 0.4),
        (12, 40_000, 0, 0.0),
    ] {
        let pts = cloud(seed, n, blobs, spread, 60.0);
        for min_samples in [2, 5, 10] {
            let labels = run(&pts, 0.5, min_samples);
            assert_eq!(labels, reference(&pts, 0.5, min_samples), "seed {seed}");
            assert!(labels.contains(&NOISE) || blobs > 0);
        }
    }
}

#[test]
fn points_exactly_eps_apart_across_fine_cells_are_joined() {
    // Along each axis and the diagonals, at eps and just beyond it: exactly the pairs within eps,
    // in f64, are neighbours.
    let eps = 0.5f64;
    let mut pts = Vec::new();
    for (k, d) in [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.6, 0.8, 0.0],
        [0.0, 0.6, 0.8],
    ]
    .iter()
    .enumerate()
    {
        let base = Point3::new(10.0 * k as f64, 3.3, -1.7);
        pts.push(base);
        pts.push(base + Vector3::new(d[0], d[1], d[2]) * eps);
        let far = Point3::new(10.0 * k as f64 + 5.0, 3.3, -1.7);
        pts.push(far);
        pts.push(far + Vector3::new(d[0], d[1], d[2]) * (eps * (1.0 + 1e-12)));
    }
    for min_samples in [1, 2, 3] {
        assert_eq!(run(&pts, eps, min_samples), brute(&pts, eps, min_samples));
    }
    // A lattice of spacing eps: every point has its 6 axis neighbours exactly eps away.
    let mut lattice = Vec::new();
    for i in 0..6 {
        for j in 0..5 {
            for k in 0..4 {
                lattice.push(Point3::new(
                    -1.0 + eps * f64::from(i),
                    2.0 + eps * f64::from(j),
                    eps * f64::from(k),
                ));
            }
        }
    }
    for min_samples in [2, 3, 4, 5, 6, 7, 8] {
        assert_eq!(
            run(&lattice, eps, min_samples),
            brute(&lattice, eps, min_samples),
            "min_samples {min_samples}"
        );
    }
}

/// A standard normal deviate (Box–Muller).
fn gaussian(rng: &mut crate::rng::SplitMix64) -> f64 {
    let u = 1.0 - rng.unit();
    let v = rng.unit();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// The four shapes of the benchmark (benches/scale.rs), at a few thousand points.
fn shapes(seed: u64) -> Vec<(&'static str, Vec<Point3<f64>>)> {
    let mut rng = crate::rng::SplitMix64::new(seed);
    // Dense blobs (σ = 0.6 m) with 10 % uniform noise.
    let mut blobs = Vec::new();
    for _ in 0..4 {
        let c = [
            rng.range(0.0, 8.0),
            rng.range(0.0, 8.0),
            rng.range(0.0, 3.0),
        ];
        for _ in 0..700 {
            blobs.push(Point3::new(
                c[0] + 0.6 * gaussian(&mut rng),
                c[1] + 0.6 * gaussian(&mut rng),
                c[2] + 0.6 * gaussian(&mut rng),
            ));
        }
    }
    for _ in 0..300 {
        blobs.push(Point3::new(
            rng.range(-2.0, 10.0),
            rng.range(-2.0, 10.0),
            rng.range(-2.0, 5.0),
        ));
    }
    // A sparse uniform scatter: 1.5 points per m³.
    let sparse: Vec<Point3<f64>> = (0..3000)
        .map(|_| {
            Point3::new(
                rng.range(-20.0, 20.0),
                rng.range(-6.0, 6.0),
                rng.range(0.0, 4.0),
            )
        })
        .collect();
    // Long thin lines, 0.05 m spacing, ±1 cm of jitter.
    let mut lines = Vec::new();
    for _ in 0..6 {
        let start = [
            rng.range(-5.0, 5.0),
            rng.range(-5.0, 5.0),
            rng.range(0.0, 3.0),
        ];
        let theta = rng.range(0.0, std::f64::consts::TAU);
        let dir = [theta.cos(), theta.sin(), rng.range(-0.05, 0.05)];
        for k in 0..500 {
            let t = 0.05 * f64::from(k);
            lines.push(Point3::new(
                start[0] + t * dir[0] + rng.range(-0.01, 0.01),
                start[1] + t * dir[1] + rng.range(-0.01, 0.01),
                start[2] + t * dir[2] + rng.range(-0.01, 0.01),
            ));
        }
    }
    // One big dense blob.
    let one: Vec<Point3<f64>> = (0..3000)
        .map(|_| {
            Point3::new(
                0.8 * gaussian(&mut rng),
                0.8 * gaussian(&mut rng),
                0.8 * gaussian(&mut rng),
            )
        })
        .collect();
    vec![
        ("blobs", blobs),
        ("sparse", sparse),
        ("lines", lines),
        ("one blob", one),
    ]
}

#[test]
fn every_shape_equals_the_brute_force() {
    for (name, pts) in shapes(20) {
        for min_samples in [1, 2, 3, 5, 10, 20] {
            assert_eq!(
                run(&pts, 0.5, min_samples),
                brute(&pts, 0.5, min_samples),
                "{name}, min_samples {min_samples}"
            );
        }
        // Another eps: other cells, other clusters.
        for min_samples in [2, 5] {
            assert_eq!(
                run(&pts, 0.23, min_samples),
                brute(&pts, 0.23, min_samples),
                "{name}, eps 0.23, min_samples {min_samples}"
            );
        }
    }
}

#[test]
fn every_shape_far_from_the_origin_equals_the_brute_force() {
    // The same shapes translated a thousand kilometres away, and spread over a huge box by one
    // far point (rows found by the sorted keys instead of the dense index).
    for (name, pts) in shapes(21) {
        let moved: Vec<Point3<f64>> = pts
            .iter()
            .map(|p| p + Vector3::new(1e6, -2e6, 3e5))
            .collect();
        let mut spread = pts.clone();
        spread.push(Point3::new(5e3, -5e3, 5e3));
        for min_samples in [2, 5, 10] {
            assert_eq!(
                run(&moved, 0.5, min_samples),
                brute(&moved, 0.5, min_samples),
                "{name} moved, min_samples {min_samples}"
            );
            assert_eq!(
                run(&spread, 0.5, min_samples),
                brute(&spread, 0.5, min_samples),
                "{name} spread, min_samples {min_samples}"
            );
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// Dense clouds (up to 400 points in a box a few eps across), random eps.
    #[test]
    fn equals_brute_force_on_dense_clouds(
        raw in proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0), 0..400),
        size in 0.05f64..3.0,
        eps in 0.05f64..1.0,
        min_samples in 1usize..=2,
    ) {
        let pts: Vec<Point3<f64>> =
            raw.iter().map(|&(x, y, z)| Point3::new(x * size, y * size - 7.0, z * size)).collect();
        let params = DbscanParams::new(eps, min_samples).unwrap();
        prop_assert_eq!(dbscan(&pts, params).unwrap(), brute(&pts, eps, min_samples));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]
    #[test]
    fn equals_brute_force_connected_components(
        raw in proptest::collection::vec((-3.0f64..3.0, -3.0f64..3.0, -1.0f64..1.0), 0..120),
        eps in 0.1f64..1.0,
        min_samples in 1usize..5,
    ) {
        let pts: Vec<Point3<f64>> = raw.iter().map(|&(x, y, z)| Point3::new(x, y, z)).collect();
        let params = DbscanParams::new(eps, min_samples).unwrap();
        prop_assert_eq!(dbscan(&pts, params).unwrap(), brute(&pts, eps, min_samples));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]
    /// Larger min_samples on dense clouds, where cells of every occupancy meet: core cells
    /// without a test, counted points, border points between clusters.
    #[test]
    fn equals_brute_force_for_larger_min_samples(
        raw in proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0), 0..400),
        size in (0.1f64..4.0, 0.1f64..4.0, 0.05f64..2.0),
        eps in 0.1f64..1.0,
        min_samples in 3usize..=10,
    ) {
        let pts: Vec<Point3<f64>> = raw
            .iter()
            .map(|&(x, y, z)| Point3::new(x * size.0 - 1.0, y * size.1, z * size.2 + 2.0))
            .collect();
        let params = DbscanParams::new(eps, min_samples).unwrap();
        prop_assert_eq!(dbscan(&pts, params).unwrap(), brute(&pts, eps, min_samples));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// Points on a coarse lattice of eps / 4 (many pairs exactly eps apart, duplicates) with
    /// min_samples 3..10.
    #[test]
    fn equals_brute_force_on_lattices(
        raw in proptest::collection::vec((0u8..12, 0u8..12, 0u8..6), 0..300),
        min_samples in 3usize..=10,
    ) {
        let eps = 0.5;
        let pts: Vec<Point3<f64>> = raw
            .iter()
            .map(|&(x, y, z)| {
                Point3::new(f64::from(x) * 0.125, f64::from(y) * 0.125 - 5.0, f64::from(z) * 0.125)
            })
            .collect();
        let params = DbscanParams::new(eps, min_samples).unwrap();
        prop_assert_eq!(dbscan(&pts, params).unwrap(), brute(&pts, eps, min_samples));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]
    /// Sparse clouds with a few dense knots: small and big blocks side by side, every
    /// min_samples.
    #[test]
    fn equals_brute_force_on_sparse_clouds_with_knots(
        raw in proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0.0f64..1.0), 0..300),
        knots in proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0, 0usize..40), 0..4),
        eps in 0.2f64..1.5,
        min_samples in 1usize..=10,
    ) {
        let mut pts: Vec<Point3<f64>> =
            raw.iter().map(|&(x, y, z)| Point3::new(20.0 * x, 20.0 * y, 3.0 * z)).collect();
        for (k, &(x, y, m)) in knots.iter().enumerate() {
            for i in 0..m {
                let t = i as f64 * 0.37 + k as f64;
                pts.push(Point3::new(20.0 * x + 0.3 * t.sin(), 20.0 * y + 0.3 * t.cos(), 1.5));
            }
        }
        let params = DbscanParams::new(eps, min_samples).unwrap();
        prop_assert_eq!(dbscan(&pts, params).unwrap(), brute(&pts, eps, min_samples));
    }
}

/// Which row index the grid of a cloud uses.
fn row_index(points: &[Point3<f64>], eps: f64) -> &'static str {
    let bounds = grid::Bounds::of(points.iter());
    match grid::Grid::new(points, &bounds, eps, &mut grid::GridBuffers::default()).finder {
        grid::RowFinder::Dense { .. } => "dense",
        grid::RowFinder::Sorted64 { .. } => "sorted64",
        grid::RowFinder::Sorted128 { .. } => "sorted128",
    }
}

#[test]
fn the_tests_cover_every_row_index() {
    let base = cloud(7, 1500, 4, 0.4, 6.0);
    assert_eq!(row_index(&base, 0.5), "dense");
    let mut spread = base.clone();
    spread.push(Point3::new(3e4, 0.0, 0.0));
    assert_eq!(row_index(&spread, 0.5), "sorted64");
    let mut wide = base;
    wide.push(Point3::new(4e7, -4e7, 4e7));
    wide.push(Point3::new(-4e7, 4e7, -4e7));
    assert_eq!(row_index(&wide, 0.5), "sorted128");
    // The long lines span too many blocks for the dense index.
    for (name, pts) in shapes(20) {
        let expected = if name == "lines" { "sorted64" } else { "dense" };
        assert_eq!(row_index(&pts, 0.5), expected, "{name}");
    }
}

#[test]
fn a_tiny_eps_splits_the_cloud_into_many_parts_quickly() {
    // 1e-13 m: the cloud is 1e14 eps across, split at its gaps into lone points and duplicates.
    let mut pts = cloud(9, 20_000, 5, 0.5, 20.0);
    for i in 0..500 {
        let p = pts[i * 7];
        pts.push(p);
    }
    for min_samples in [1, 2, 3] {
        assert_eq!(
            run(&pts, 1e-13, min_samples),
            reference(&pts, 1e-13, min_samples),
            "min_samples {min_samples}"
        );
    }
}
