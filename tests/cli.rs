//! The offline commands' contract: the paper's numbers, statuses, exit codes, and a clear
//! one-line error (never a panic) for every kind of bad input.

// Tests: a panic is a failure with its message, and expected values are compared exactly.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)]

mod common;

use std::path::Path;

use common::*;
use firefield_io::{PlyCloud, PlyFormat, Precision, write_npy, write_ply};
use nalgebra::Point3;

fn model(args: &[&str]) -> serde_json::Value {
    let mut all = vec!["model", "--json"];
    all.extend_from_slice(args);
    let run = firefield(&all);
    run.assert_ok();
    run.json()
}

#[test]
fn model_reproduces_the_papers_validation_numbers() {
    // The paper's numbers (docs/method.md): P = 78.5 kW → q(0.45 m) = 10.79 kW/m², d_safe = 0.93 m (0.935).
    let m = model(&[
        "--power-w",
        "78500",
        "--distance-m",
        "0.45",
        "--measured-flux-w-m2",
        "6400",
    ]);
    let q_kw = f(&m["flux_w_m2"]) / 1000.0;
    assert!((q_kw - 10.79).abs() < 0.01, "{q_kw}");
    assert_eq!((f(&m["safe_distance_m"]) * 1000.0).round() / 1000.0, 0.935);
    assert_eq!(f(&m["q_danger_w_m2"]), 2500.0);
    // A ≈ 0.735 m², R ≈ 0.342 m.
    assert_eq!((f(&m["area_m2"]) * 1000.0).round() / 1000.0, 0.735);
    assert_eq!((f(&m["radius_m"]) * 1000.0).round() / 1000.0, 0.342);
    // 6.4 kW/m² measured at 0.45 m → 0.71–0.72 m, an error of about 0.22 m.
    let measured = f(&m["measured_safe_distance_m"]);
    assert!(
        (0.71..=0.72).contains(&((measured * 100.0).round() / 100.0)),
        "{measured}"
    );
    assert_eq!(
        (f(&m["safe_distance_error_m"]) * 100.0).round() / 100.0,
        0.22
    );
    assert_eq!((f(&m["measured_radiative_power_w"]) / 1000.0).round(), 16.0);
}

#[test]
fn model_accepts_radius_footprint_and_caution() {
    let by_radius = model(&["--radius-m", "0.342"]);
    assert_eq!((f(&by_radius["power_w"]) / 100.0).round() / 10.0, 78.5);
    // A 0.6 × 0.8 footprint circumscribes a circle of radius 0.5.
    let by_footprint = model(&["--footprint-m", "0.6,0.8"]);
    assert!((f(&by_footprint["radius_m"]) - 0.5).abs() < 1e-12);
    // Caution 2 halves the threshold; the safe distance grows by √2.
    let c1 = model(&["--power-w", "50000"]);
    let c2 = model(&["--power-w", "50000", "--caution", "2"]);
    assert_eq!(f(&c2["q_danger_w_m2"]), 1250.0);
    assert!((f(&c2["safe_distance_m"]) / f(&c1["safe_distance_m"]) - 2f64.sqrt()).abs() < 1e-12);
    // Caution is floored at 0.1.
    assert_eq!(
        f(&model(&["--power-w", "1", "--caution", "0"])["q_danger_w_m2"]),
        25_000.0
    );
    // The flux follows the inverse square.
    let near = model(&["--power-w", "50000", "--distance-m", "2"]);
    let far = model(&["--power-w", "50000", "--distance-m", "4"]);
    assert!((f(&near["flux_w_m2"]) / f(&far["flux_w_m2"]) - 4.0).abs() < 1e-12);
}

#[test]
fn model_refuses_bad_numbers() {
    firefield(&["model", "--power-w", "nan"]).assert_error(2, "not a finite number");
    firefield(&["model", "--power-w", "-3"]).assert_error(2, "not positive");
    firefield(&["model", "--radius-m", "inf"]).assert_error(2, "not a finite number");
    firefield(&["model", "--power-w", "1", "--radius-m", "1"])
        .assert_error(2, "cannot be used with");
    firefield(&["model"]).assert_error(2, "required");
    firefield(&["model", "--power-w", "1", "--measured-flux-w-m2", "5"])
        .assert_error(2, "--distance-m");
}

fn write_cloud(path: &Path, points: &[[f64; 3]], temperature: Option<&[f64]>) {
    let pts: Vec<Point3<f64>> = points
        .iter()
        .map(|p| Point3::new(p[0], p[1], p[2]))
        .collect();
    let cloud = match temperature {
        Some(t) => PlyCloud::with_temperature(pts, t.to_vec(), Precision::F32).unwrap(),
        None => PlyCloud::new(pts, Precision::F32),
    };
    write_ply(path, &cloud, PlyFormat::BinaryLittleEndian).unwrap();
}

#[test]
fn cluster_errors_are_one_clear_line() {
    let dir = tempfile::tempdir().unwrap();
    let no_temp = dir.path().join("no_temp.ply");
    write_cloud(&no_temp, &[[0.0, 0.0, 0.0]], None);
    firefield(&["cluster", "--cloud", path_str(&no_temp)]).assert_error(1, "temperature");

    let missing = dir.path().join("missing.ply");
    firefield(&["cluster", "--cloud", path_str(&missing)]).assert_error(1, "missing.ply");

    // A truncated binary file.
    let full = dir.path().join("full.ply");
    write_cloud(
        &full,
        &[[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0]],
        Some(&[400.0, 400.0, 400.0]),
    );
    let bytes = std::fs::read(&full).unwrap();
    let truncated = dir.path().join("truncated.ply");
    std::fs::write(&truncated, &bytes[..bytes.len() - 5]).unwrap();
    firefield(&["cluster", "--cloud", path_str(&truncated)]).assert_error(1, "truncated.ply");

    let garbage = dir.path().join("garbage.ply");
    std::fs::write(&garbage, b"\x00\x01 not a cloud").unwrap();
    firefield(&["cluster", "--cloud", path_str(&garbage)]).assert_error(1, "garbage.ply");

    firefield(&["cluster", "--cloud", path_str(&full), "--eps-m", "0"])
        .assert_error(2, "not positive");
    firefield(&["cluster", "--cloud", path_str(&full), "--min-samples", "0"])
        .assert_error(2, "min-samples");
}

#[test]
fn cluster_handles_empty_and_invalid_clouds() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty.ply");
    write_cloud(&empty, &[], Some(&[]));
    let s = firefield(&["cluster", "--cloud", path_str(&empty), "--json"])
        .assert_ok()
        .json();
    assert_eq!(
        (s["n_points"].as_u64(), s["n_clusters"].as_u64()),
        (Some(0), Some(0))
    );
    assert!(s["fire"].is_null());

    let labels = dir.path().join("labels.npy");
    let nan_cloud = dir.path().join("nan.ply");
    write_cloud(
        &nan_cloud,
        &[
            [f64::NAN, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [0.1, 0.0, 0.0],
            [5.0, 5.0, 5.0],
            [0.2, 0.0, 0.0],
        ],
        Some(&[900.0, 500.0, 500.0, 500.0, 300.0]),
    );
    let s = firefield(&[
        "cluster",
        "--cloud",
        path_str(&nan_cloud),
        "--labels",
        path_str(&labels),
        "--json",
    ])
    .assert_ok()
    .json();
    assert_eq!(s["n_invalid"], 1);
    assert_eq!(s["n_hot"], 3);
    let got: Vec<i64> = npy_f64(&labels).iter().map(|&v| v as i64).collect();
    assert_eq!(got, vec![-2, 0, 0, -1, -2]);
}

fn flat_lidar(dir: &Path) -> std::path::PathBuf {
    let mut pts = Vec::new();
    for i in 0..100 {
        for j in 0..100 {
            pts.push([f64::from(i) * 0.1 - 4.95, f64::from(j) * 0.1 - 4.95, 0.0]);
        }
    }
    let path = dir.join("lidar.ply");
    write_cloud(&path, &pts, None);
    path
}

#[test]
fn field_refuses_bad_arguments() {
    let dir = tempfile::tempdir().unwrap();
    let lidar = flat_lidar(dir.path());
    let out = dir.path().join("out");
    let base = [
        "field",
        "--lidar",
        path_str(&lidar),
        "--out",
        path_str(&out),
    ];
    let with = |extra: &[&str]| firefield_with(&base, extra);
    with(&["--robot", "0,0", "--resolution-m", "0"]).assert_error(2, "not positive");
    with(&["--robot", "0,nan"]).assert_error(2, "not a finite number");
    with(&["--robot", "0"]).assert_error(2, "expected 2");
    with(&["--robot", "0,0", "--fire", "1,1,0"]).assert_error(2, "positive");
    with(&[
        "--robot",
        "0,0",
        "--size-m",
        "100000",
        "--resolution-m",
        "0.001",
    ])
    .assert_error(1, "larger than the limit");
    with(&["--robot", "0,0", "--size-m", "0.01"]).assert_error(1, "empty");
    with(&["--robot", "0,0", "--caution", "-1"]).assert_error(2, "negative");
    // Negative coordinates parse without `=`.
    with(&["--robot", "-1,-2", "--fire", "-1,-1,0.3", "--json"]).assert_ok();
}

/// `firefield field --json` on `lidar`, the robot at (-3, 0), 78.5 kW at the origin, a map
/// `size_m` across: its summary.
fn field_beside_a_fire(
    lidar: &Path,
    size_m: &str,
    out: &Path,
    extra: &[&str],
) -> serde_json::Value {
    let mut args = vec![
        "field",
        "--lidar",
        path_str(lidar),
        "--robot",
        "-3,0",
        "--fire-power",
        "0,0,78500",
        "--size-m",
        size_m,
        "--out",
        path_str(out),
        "--json",
    ];
    args.extend_from_slice(extra);
    firefield(&args).assert_ok().json()
}

#[test]
fn field_with_a_fire_writes_all_four_grids() {
    let dir = tempfile::tempdir().unwrap();
    let lidar = flat_lidar(dir.path());
    let out = dir.path().join("out");
    let s = field_beside_a_fire(&lidar, "10", &out, &[]);
    assert_eq!(s["grid"]["width"], 100);
    assert_eq!(f(&s["grid"]["origin_x_m"]), -5.0);
    assert_eq!(s["n_obstacle_cells"], 0);
    assert!((f(&s["fires"][0]["safe_distance_m"]) - 0.935).abs() < 1e-3);
    for name in ["height", "obstacle", "heat_flux", "occupancy"] {
        assert_eq!(
            npy(&out.join(format!("{name}.npy"))).shape,
            vec![100, 100],
            "{name}"
        );
    }
    // Cell (50, 60) has its centre at (1.05, 0.05): flux q(r) at r = |(1.05, 0.05)|.
    let flux = npy_f64(&out.join("heat_flux.npy"));
    let r: f64 = 1.05f64.hypot(0.05);
    let q = 78_500.0 * 0.35 / (4.0 * std::f64::consts::PI * r * r);
    assert!((flux[50 * 100 + 60] - q).abs() < 1e-3 * q);
    let occ = npy_f64(&out.join("occupancy.npy"));
    assert!((occ[50 * 100 + 60] - (q / 2500.0).min(1.0)).abs() < 1e-6);
}

#[test]
fn field_line_of_sight_auto_casts_shadows_on_large_maps_only() {
    let dir = tempfile::tempdir().unwrap();
    let lidar = flat_lidar(dir.path());
    let run = |size_m: &str, extra: &[&str]| {
        let out = dir.path().join(format!("out-{size_m}-{}", extra.len()));
        field_beside_a_fire(&lidar, size_m, &out, extra)
    };
    // 100 × 100 cells: the paper's rays; 1000 × 1000: shadows (the same cells, linear time).
    assert_eq!(run("10", &[])["line_of_sight"], "bresenham");
    assert_eq!(run("100", &[])["line_of_sight"], "linear");
    assert_eq!(
        run("100", &["--line-of-sight", "bresenham"])["line_of_sight"],
        "bresenham"
    );
}

fn grid(
    dir: &Path,
    name: &str,
    rows: usize,
    cols: usize,
    lethal: &[(usize, usize)],
) -> std::path::PathBuf {
    let mut occ = vec![0.0f32; rows * cols];
    for &(r, c) in lethal {
        occ[r * cols + c] = 1.0;
    }
    let path = dir.join(name);
    write_npy(&path, &[rows, cols], &occ).unwrap();
    path
}

#[test]
fn plan_statuses_and_exit_codes() {
    let dir = tempfile::tempdir().unwrap();
    // A wall across column 5 of a 10 × 10 grid, and a lethal blob around (2, 2).
    let wall: Vec<(usize, usize)> = (0..10).map(|r| (r, 5)).collect();
    let walled = grid(dir.path(), "walled.npy", 10, 10, &wall);
    let plan = |occ: &Path, start: &str, goal: &str| {
        firefield(&[
            "plan",
            "--occupancy",
            path_str(occ),
            "--resolution-m",
            "1",
            "--origin",
            "0,0",
            "--start",
            start,
            "--goal",
            goal,
            "--json",
        ])
    };
    let no_path = plan(&walled, "0.5,0.5", "9.5,9.5");
    no_path.assert_error(3, "no path");
    assert_eq!(no_path.json()["status"], "no_path");
    let in_hazard = plan(&walled, "0.5,0.5", "5.5,5.5");
    in_hazard.assert_error(3, "lethal");
    assert_eq!(in_hazard.json()["status"], "goal_in_hazard");
    let outside = plan(&walled, "-0.5,0.5", "1.5,1.5");
    outside.assert_error(3, "outside the map");
    assert_eq!(outside.json()["status"], "start_outside_map");
    assert_eq!(
        plan(&walled, "0.5,0.5", "10.5,1.5").json()["status"],
        "goal_outside_map"
    );
    firefield(&[
        "plan",
        "--occupancy",
        path_str(&walled),
        "--resolution-m",
        "0",
        "--origin",
        "0,0",
        "--start",
        "0,0",
        "--goal",
        "1,1",
    ])
    .assert_error(2, "not positive");

    let ok = plan(&walled, "0.5,0.5", "0.5,9.5");
    ok.assert_ok();
    let p = ok.json();
    assert_eq!(p["status"], "ok");
    assert_eq!(f(&p["cost"]), 9.0);
    assert_eq!(p["cells"].as_array().unwrap().len(), 10);

    // A start inside a hazard gets an escape plan only where the walls and the heat are known
    // (`--obstacle`, `--heat-flux`: tests/safety.rs); on the occupancy alone a wall and a fire
    // are both lethal, and it says so.
    let blob: Vec<(usize, usize)> = (1..4).flat_map(|r| (1..4).map(move |c| (r, c))).collect();
    let blobbed = grid(dir.path(), "blob.npy", 10, 10, &blob);
    let blind = plan(&blobbed, "2.5,2.5", "8.5,2.5");
    blind.assert_error(3, "cannot tell walls from heat");
    assert_eq!(blind.json()["status"], "no_path");
    let flux = dir.path().join("blob_flux.npy");
    let mut q = vec![0.0f32; 100];
    for &(r, c) in &blob {
        q[r * 10 + c] = if (r, c) == (2, 2) { 4000.0 } else { 3000.0 };
    }
    write_npy(&flux, &[10, 10], &q).unwrap();
    let no_walls = grid(dir.path(), "no_walls.npy", 10, 10, &[]);
    let escape = firefield(&[
        "plan",
        "--occupancy",
        path_str(&blobbed),
        "--resolution-m",
        "1",
        "--origin",
        "0,0",
        "--start",
        "2.5,2.5",
        "--goal",
        "8.5,2.5",
        "--heat-flux",
        path_str(&flux),
        "--obstacle",
        path_str(&no_walls),
        "--json",
    ]);
    escape.assert_ok();
    let e = escape.json();
    assert_eq!(e["status"], "start_in_hazard");
    assert_eq!(e["escape"], true);
    assert_eq!(e["escape_exit"], 2);
    assert_eq!(
        e["cells"].as_array().unwrap().last().unwrap(),
        &serde_json::json!([2, 8])
    );
}

#[test]
fn plan_refuses_bad_grids() {
    let dir = tempfile::tempdir().unwrap();
    let nan = dir.path().join("nan.npy");
    write_npy(&nan, &[2, 2], &[0.0f32, f32::NAN, 0.0, 0.0]).unwrap();
    let one_d = dir.path().join("1d.npy");
    write_npy(&one_d, &[4], &[0.0f32; 4]).unwrap();
    let args = |occ: &Path| {
        firefield(&[
            "plan",
            "--occupancy",
            path_str(occ),
            "--resolution-m",
            "1",
            "--origin",
            "0,0",
            "--start",
            "0.5,0.5",
            "--goal",
            "1.5,1.5",
        ])
    };
    args(&nan).assert_error(1, "not a number in [0, 1]");
    args(&one_d).assert_error(1, "2-D");
    let text = dir.path().join("text.npy");
    std::fs::write(&text, "hello").unwrap();
    args(&text).assert_error(1, "text.npy");
}

#[test]
fn fuse_refuses_bad_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let depth = conformance("frame1_depth.ply");
    let thermal = conformance("frame1_thermal_k.npy");
    let info = conformance("frame1_thermal_camera_info.yaml");
    let out = dir.path().join("o.ply");
    let fuse = |depth: &Path, thermal: &Path, info: &Path, extrinsic: &str| {
        firefield(&[
            "fuse",
            "--depth",
            path_str(depth),
            "--thermal",
            path_str(thermal),
            "--thermal-info",
            path_str(info),
            "--thermal-from-depth",
            extrinsic,
            "--out",
            path_str(&out),
        ])
    };
    let id = "0,0,0,0,0,0,1";
    fuse(&depth, &thermal, &info, "0,0,0,0,0,0,3").assert_error(2, "norm");
    fuse(&depth, &thermal, &info, "0,0,0,0,0,1").assert_error(2, "expected 7");
    // A thermal image of the wrong size for its camera_info.
    let small = dir.path().join("small.npy");
    write_npy(&small, &[10, 10], &[300.0f32; 100]).unwrap();
    fuse(&depth, &small, &info, id).assert_error(1, "camera_info says 160 × 120");
    // A depth PNG without --depth-info.
    let png = dir.path().join("depth.png");
    let img = firefield_io::Gray16 {
        width: 4,
        height: 3,
        data: vec![1000; 12],
    };
    firefield_io::write_png_u16(&png, &img).unwrap();
    fuse(&png, &thermal, &info, id).assert_error(1, "--depth-info");
    // The depth given where the thermal should be.
    fuse(&depth, &depth, &info, id).assert_error(1, "not a NumPy .npy array or a 16-bit PNG");
    let bad_yaml = dir.path().join("bad.yaml");
    std::fs::write(&bad_yaml, "image_width: [").unwrap();
    fuse(&depth, &thermal, &bad_yaml, id).assert_error(1, "bad.yaml");
}

#[test]
fn fuse_reads_depth_and_thermal_pngs() {
    let dir = tempfile::tempdir().unwrap();
    // A 4 × 3 depth camera and thermal camera sharing one frame; every pixel at 2 m but one.
    let info = dir.path().join("cam.yaml");
    std::fs::write(
        &info,
        "image_width: 4\nimage_height: 3\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [2.0, 0.0, 1.5, 0.0, 2.0, 1.0, 0.0, 0.0, 1.0]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n",
    )
    .unwrap();
    let mut depth = vec![2000u16; 12];
    depth[0] = 0;
    let depth_png = dir.path().join("depth.png");
    firefield_io::write_png_u16(
        &depth_png,
        &firefield_io::Gray16 {
            width: 4,
            height: 3,
            data: depth,
        },
    )
    .unwrap();
    // Counts in decikelvin: pixel i holds 3000 + 1000·i (300 K, 400 K, ...).
    let counts: Vec<u16> = (0..12).map(|i| 3000 + 1000 * i).collect();
    let thermal_png = dir.path().join("thermal.png");
    firefield_io::write_png_u16(
        &thermal_png,
        &firefield_io::Gray16 {
            width: 4,
            height: 3,
            data: counts,
        },
    )
    .unwrap();
    let out = dir.path().join("cloud.ply");
    let s = firefield(&[
        "fuse",
        "--depth",
        path_str(&depth_png),
        "--depth-info",
        path_str(&info),
        "--thermal",
        path_str(&thermal_png),
        "--thermal-info",
        path_str(&info),
        "--thermal-from-depth",
        "0,0,0,0,0,0,1",
        "--out",
        path_str(&out),
        "--json",
    ])
    .assert_ok()
    .json();
    assert_eq!(s["n_points_in"], 12);
    assert_eq!(s["n_invalid"], 1);
    assert_eq!(s["n_with_temperature"], 11);
    // 400 K and above is hot: pixels 1..=11.
    assert_eq!(s["n_hot"], 11);
    let cloud = firefield_io::read_ply(&out).unwrap();
    let t = cloud.temperature_k.unwrap();
    // The first valid point is pixel 1, which sees itself: 400 K.
    assert!((t[0] - 400.0).abs() < 1e-3, "{}", t[0]);
    assert!((t[10] - 1400.0).abs() < 1e-3, "{}", t[10]);
}

#[test]
fn example_runs_every_stage_on_the_wall_experiment() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("example");
    let s = firefield(&["example", "--out", path_str(&out), "--json"])
        .assert_ok()
        .json();
    // The flame cluster is found at the device and sized like the paper's 78.5 kW fire.
    assert_eq!(s["n_clusters"], 1);
    assert!(f(&s["fire"]["x_m"]).hypot(f(&s["fire"]["y_m"])) < 0.05);
    assert!(
        (f(&s["fire"]["power_w"]) / 78_500.0 - 1.0).abs() < 0.1,
        "{}",
        s["fire"]["power_w"]
    );
    // The path stays below the danger threshold at caution 3 and does not wander.
    assert!(f(&s["max_heat_flux_w_m2"]) < f(&s["q_danger_w_m2"]));
    assert!(f(&s["path_length_m"]) < 12.0);
    assert_eq!(s["n_obstacle_cells"], 80, "the 4 m wall, two cells thick");
    for name in [
        "lidar.ply",
        "hot.ply",
        "height.npy",
        "obstacle.npy",
        "heat_flux.npy",
        "occupancy.npy",
        "plan.json",
        "map.png",
    ] {
        assert!(out.join(name).is_file(), "{name} was not written");
    }
    // The files are what the other commands read: render the example again from them.
    let png = dir.path().join("again.png");
    let field_dir = dir.path().join("field");
    let lidar = out.join("lidar.ply");
    let hot = out.join("hot.ply");
    firefield(&[
        "field",
        "--lidar",
        path_str(&lidar),
        "--robot",
        "-5,1.6",
        "--hot-cloud",
        path_str(&hot),
        "--caution",
        "3",
        "--out",
        path_str(&field_dir),
    ])
    .assert_ok();
    assert_same_grid(
        &npy_f64(&field_dir.join("occupancy.npy")),
        &npy_f64(&out.join("occupancy.npy")),
        "occupancy",
    );
    let plan = out.join("plan.json");
    firefield(&[
        "render",
        "--field",
        path_str(&field_dir),
        "--plan",
        path_str(&plan),
        "--out",
        path_str(&png),
    ])
    .assert_ok();
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
}

#[test]
fn render_draws_a_field_and_refuses_a_missing_one() {
    let dir = tempfile::tempdir().unwrap();
    let lidar = flat_lidar(dir.path());
    let field_dir = dir.path().join("field");
    firefield(&[
        "field",
        "--lidar",
        path_str(&lidar),
        "--robot",
        "0,0",
        "--fire",
        "1,1,0.3",
        "--size-m",
        "10",
        "--out",
        path_str(&field_dir),
    ])
    .assert_ok();
    let png = dir.path().join("map.png");
    let s = firefield(&[
        "render",
        "--field",
        path_str(&field_dir),
        "--px-per-cell",
        "3",
        "--out",
        path_str(&png),
        "--json",
    ])
    .assert_ok()
    .json();
    assert_eq!(s["px_per_cell"], 3);
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
    let reader = decoder.read_info().unwrap();
    assert_eq!(reader.info().width, s["width_px"].as_u64().unwrap() as u32);
    assert!(
        reader.info().width >= 300,
        "a 100-cell map at 3 px per cell"
    );
    let nowhere = dir.path().join("nowhere");
    firefield(&[
        "render",
        "--field",
        path_str(&nowhere),
        "--out",
        path_str(&png),
    ])
    .assert_error(1, "field.json");
}

#[test]
fn compute_stages_report_their_timing() {
    let dir = tempfile::tempdir().unwrap();
    let lidar = conformance("scene1_lidar.ply");
    let hot = conformance("scene1_hot.ply");
    let out = dir.path().join("f");
    let check = |s: &serde_json::Value, stages: &[&str]| {
        let t = &s["timing_ms"];
        let total = f(&t["total"]);
        let mut sum = 0.0;
        for stage in stages {
            let ms = f(&t[*stage]);
            assert!(ms >= 0.0, "{stage}: {t}");
            sum += ms;
        }
        assert!(
            (total - sum).abs() <= 1e-6 * total.max(1.0),
            "total {total} ≠ Σ stages {sum}: {t}"
        );
    };
    let field = firefield(&[
        "field",
        "--lidar",
        path_str(&lidar),
        "--robot",
        "-7.85,-8.69",
        "--hot-cloud",
        path_str(&hot),
        "--out",
        path_str(&out),
        "--json",
    ])
    .assert_ok()
    .json();
    check(&field, &["detection", "height_grid", "field"]);
    let occ = out.join("occupancy.npy");
    let flux = out.join("heat_flux.npy");
    let plan = firefield(&[
        "plan",
        "--occupancy",
        path_str(&occ),
        "--heat-flux",
        path_str(&flux),
        "--resolution-m",
        "0.1",
        "--origin",
        "-10,-10",
        "--start",
        "-7.85,-8.69",
        "--goal",
        "8.79,8.78",
        "--json",
    ])
    .assert_ok()
    .json();
    check(&plan, &["cost_map", "astar", "exposure"]);
    check(
        &firefield(&["cluster", "--cloud", path_str(&hot), "--json"])
            .assert_ok()
            .json(),
        &["detection"],
    );
}

#[test]
fn a_recorded_demo_reads_back_and_a_cut_recording_recovers() {
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("mission.mcap");
    let s = firefield(&[
        "demo",
        "--scenario",
        "fire-off",
        "--headless",
        "--json",
        "--record",
        path_str(&mcap),
    ])
    .assert_ok()
    .json();
    assert_eq!(s["reached_goal"], true);
    let info = firefield(&["mcap", "info", path_str(&mcap), "--json"])
        .assert_ok()
        .json();
    assert!(info["from_summary"].as_bool().unwrap());
    let topics: Vec<&str> = info["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["topic"].as_str().unwrap())
        .collect();
    for key in [
        "state/pose",
        "sensors/lidar",
        "sensors/thermal",
        "field/occupancy",
        "plan/path",
        "plan/status",
        "plan/goal",
    ] {
        assert!(
            topics.contains(&format!("firefield/spot1/{key}").as_str()),
            "no channel {key}: {topics:?}"
        );
    }
    for c in info["channels"].as_array().unwrap() {
        // The wire keys in CBOR; beside them the Foxglove visualisation channels in JSON.
        let foxglove = c["topic"].as_str().unwrap().starts_with("/foxglove/");
        assert_eq!(
            c["message_encoding"],
            if foxglove { "json" } else { "cbor" }
        );
        assert!(c["message_count"].as_u64().unwrap() > 0);
    }
    // A recorder killed mid-mission: the first half of the file, recovered into a whole one.
    let bytes = std::fs::read(&mcap).unwrap();
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let fixed = dir.path().join("fixed.mcap");
    let r = firefield(&[
        "mcap",
        "recover",
        path_str(&cut),
        path_str(&fixed),
        "--json",
    ])
    .assert_ok()
    .json();
    let recovered = r["messages"].as_u64().unwrap();
    let total = info["message_count"].as_u64().unwrap();
    assert!(recovered > 0 && recovered < total, "{recovered} of {total}");
    let again = firefield(&["mcap", "info", path_str(&fixed), "--json"])
        .assert_ok()
        .json();
    assert!(again["from_summary"].as_bool().unwrap());
    assert_eq!(again["message_count"].as_u64(), Some(recovered));
    firefield(&["mcap", "info", path_str(&dir.path().join("nothing.mcap"))])
        .assert_error(1, "nothing.mcap");
}

#[test]
fn services_take_per_topic_limits_from_a_file_and_refuse_a_bad_one() {
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, text: &str| {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        path
    };
    let bad_topic = write(
        "bad-topic.toml",
        "[topic.\"sensors/sonar\"]\nmax_cells = 10\n",
    );
    let zero = write("zero.toml", "[default]\nmax_message_bytes = 0\n");
    let good = write(
        "good.toml",
        "[default]\nmax_message_bytes = 1048576\n[topic.\"sensors/depth\"]\nmax_cells = 4096\n",
    );
    let listen = ["--listen", "tcp/127.0.0.1:0"];
    let out = dir.path().join("r.mcap");
    let record = |limits: &Path| {
        let mut args = vec![
            "record",
            "--out",
            path_str(&out),
            "--duration-s",
            "0.2",
            "--limits",
            path_str(limits),
        ];
        args.extend_from_slice(&listen);
        firefield(&args)
    };
    record(&bad_topic).assert_error(1, "no such topic");
    record(&zero).assert_error(1, "max_message_bytes = 0");
    record(&dir.path().join("missing.toml")).assert_error(1, "cannot read");
    record(&good).assert_ok();
    let mut field = vec!["run", "field", "--limits", path_str(&bad_topic)];
    field.extend_from_slice(&listen);
    firefield(&field).assert_error(1, "sensors/sonar");
}

#[test]
fn ros2_settings_are_checked_before_anything_starts() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("ros2.toml");
    std::fs::write(&bad, "[topics]\nocupancy = \"/map\"\n").unwrap();
    let bad = common::path_str(&bad);
    firefield(&["edge", "--ros2", "--ros2-config", bad]).assert_error(1, "ocupancy");
    firefield(&["edge", "--ros2", "--ros2-domain", "233"]).assert_error(1, "0 to 232");
    firefield(&["run", "field", "--ros2-domain", "3"]).assert_error(2, "--ros2");
}

/// `scripts/wall-route` (docs/method.md, "The wall experiment") on this build: the `wall`
/// scenario's cheapest route passes 2.05 m from a fire of the paper's 78.5 kW, outside its
/// 1.62 m safe distance, and the same route is inside the safe distance of a 300 kW fire.
#[test]
fn wall_route_passes_outside_the_paper_fire_s_safe_distance() {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/wall-route");
    let out = std::process::Command::new("bash")
        .arg(&script)
        .env("FIREFIELD", env!("CARGO_BIN_EXE_firefield"))
        .env("POWERS_KW", "78.5 300")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 2, "{stdout}");
    assert!(
        lines[0].contains("78.5 kW: route passes 2.05 m")
            && lines[0].contains("safe distance 1.62 m (outside)"),
        "{stdout}"
    );
    assert!(
        lines[1].contains("300.0 kW: route passes 2.05 m") && lines[1].contains("(inside)"),
        "{stdout}"
    );
}
