//! Cases beyond the published conformance ones (tests/data/reference, made by
//! tests/reference/make_cases.py with NumPy, scikit-learn, scikit-image and SciPy, independently
//! of the Rust code): an off-centre map at 0.15 m with two fires and other parameters, DBSCAN
//! with border points, PNG depth and thermal inputs with a full plumb_bob model, a rectangular
//! cost grid.

// Tests: a panic is a failure with its message, and expected values are compared exactly.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)]

mod common;

use common::*;

fn reference(case: &str, name: &str) -> std::path::PathBuf {
    data("reference").join(case).join(name)
}

fn read_case(case: &str) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(reference(case, "case.json")).unwrap()).unwrap()
}

/// Runs `field` on scene2 into `dir`; returns the case and the summary.
fn scene2_field(dir: &std::path::Path) -> (serde_json::Value, serde_json::Value) {
    let c = read_case("scene2");
    let lidar = reference("scene2", "lidar.ply");
    let mut args: Vec<String> = [
        "field",
        "--lidar",
        path_str(&lidar),
        "--robot",
        &xy(&c["robot"]),
        "--origin",
        &xy(&c["origin"]),
        "--size-m",
        &f(&c["size_m"]).to_string(),
        "--resolution-m",
        &f(&c["resolution_m"]).to_string(),
        "--caution",
        &f(&c["caution"]).to_string(),
        "--h-robot-m",
        &f(&c["h_robot_m"]).to_string(),
        "--out",
        path_str(dir),
        "--json",
    ]
    .iter()
    .map(ToString::to_string)
    .collect();
    for fire in c["fires"].as_array().unwrap() {
        if fire["source"] == "radius" {
            args.push("--fire".into());
            args.push(format!(
                "{},{},{}",
                f(&fire["x_m"]),
                f(&fire["y_m"]),
                f(&fire["radius_m"])
            ));
        } else {
            args.push("--fire-power".into());
            args.push(format!(
                "{},{},{}",
                f(&fire["x_m"]),
                f(&fire["y_m"]),
                f(&fire["power_w"])
            ));
        }
    }
    let argv: Vec<&str> = args.iter().map(String::as_str).collect();
    let s = firefield(&argv).assert_ok().json();
    (c, s)
}

#[test]
fn scene2_two_fires_off_centre_map() {
    let dir = tempfile::tempdir().unwrap();
    let (c, s) = scene2_field(dir.path());
    let e = &c["expected"];
    assert_eq!(s["grid"]["width"], e["n_cells"]);
    assert_close(
        f(&s["ground_height_m"]),
        f(&e["ground_height_m"]),
        1e-9,
        "ground",
    );
    assert_eq!(s["n_obstacle_cells"], e["n_obstacle_cells"]);
    assert_eq!(s["n_lidar_outside"], 2);
    for (i, fire) in c["fires"].as_array().unwrap().iter().enumerate() {
        assert_close(
            f(&s["fires"][i]["power_w"]),
            f(&fire["power_w"]),
            1e-9,
            "power",
        );
        assert_close(
            f(&s["fires"][i]["radius_m"]),
            f(&fire["radius_m"]),
            1e-9,
            "radius",
        );
    }
    assert_same_grid(
        &npy_f64(&dir.path().join("obstacle.npy")),
        &npy_f64(&reference("scene2", "expected_obstacle.npy")),
        "obstacle",
    );
    assert_same_grid(
        &npy_f64(&dir.path().join("height.npy")),
        &npy_f64(&reference("scene2", "expected_height.npy")),
        "height",
    );
    let got = npy_f64(&dir.path().join("heat_flux.npy"));
    let want = npy_f64(&reference("scene2", "expected_heat_flux.npy"));
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!((g - w).abs() <= 1e-5 * w.abs(), "flux at {i}: {g} vs {w}");
    }
    let got = npy_f64(&dir.path().join("occupancy.npy"));
    let want = npy_f64(&reference("scene2", "expected_occupancy.npy"));
    for (i, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!((g - w).abs() <= 1e-6, "occupancy at {i}: {g} vs {w}");
    }
}

#[test]
fn scene2_plan_on_our_field_is_the_dijkstra_optimum() {
    let dir = tempfile::tempdir().unwrap();
    let (c, _) = scene2_field(dir.path());
    let e = &c["expected"];
    let occ = dir.path().join("occupancy.npy");
    let p = firefield(&[
        "plan",
        "--occupancy",
        path_str(&occ),
        "--resolution-m",
        "0.15",
        "--origin",
        &xy(&c["origin"]),
        "--start",
        &xy(&c["robot"]),
        "--goal",
        &xy(&c["goal"]),
        "--beta",
        &f(&c["beta"]).to_string(),
        "--json",
    ])
    .assert_ok()
    .json();
    assert_eq!(p["start_cell"], e["start_cell"]);
    assert_eq!(p["goal_cell"], e["goal_cell"]);
    assert_close(f(&p["cost"]), f(&e["plan_cost"]), 1e-6, "plan cost");
}

#[test]
fn cloud3_dbscan_with_border_points() {
    let c = read_case("cloud3");
    let dir = tempfile::tempdir().unwrap();
    let labels = dir.path().join("labels.npy");
    let cloud = reference("cloud3", "cloud.ply");
    let s = firefield(&[
        "cluster",
        "--cloud",
        path_str(&cloud),
        "--eps-m",
        &f(&c["eps_m"]).to_string(),
        "--min-samples",
        &c["min_samples"].to_string(),
        "--labels",
        path_str(&labels),
        "--json",
    ])
    .assert_ok()
    .json();
    let e = &c["expected"];
    assert_eq!(s["n_hot"], e["n_hot"]);
    assert_eq!(s["n_clusters"], e["n_clusters"]);
    assert_eq!(s["n_noise"], e["n_noise"]);
    let got: Vec<i64> = npy_f64(&labels).iter().map(|&v| v as i64).collect();
    let want: Vec<i64> = npy_f64(&reference("cloud3", "expected_labels.npy"))
        .iter()
        .map(|&v| v as i64)
        .collect();
    assert!(same_partition(&got, &want), "not scikit-learn's partition");
    for key in ["x_m", "y_m", "radius_m", "power_w"] {
        assert_close(f(&s["fire_fit"][key]), f(&e["fire"][key]), 1e-6, key);
    }
}

#[test]
fn frame2_png_depth_and_thermal_counts() {
    let c = read_case("frame2");
    let dir = tempfile::tempdir().unwrap();
    let t = &c["thermal_from_depth"]["t"];
    let q = &c["thermal_from_depth"]["q_xyzw"];
    let extrinsic = format!(
        "{},{},{},{},{},{},{}",
        f(&t[0]),
        f(&t[1]),
        f(&t[2]),
        f(&q[0]),
        f(&q[1]),
        f(&q[2]),
        f(&q[3])
    );
    let out = dir.path().join("cloud.ply");
    let (depth, dinfo) = (
        reference("frame2", "depth.png"),
        reference("frame2", "depth_info.yaml"),
    );
    let (thermal, tinfo) = (
        reference("frame2", "thermal.png"),
        reference("frame2", "thermal_info.yaml"),
    );
    let s = firefield(&[
        "fuse",
        "--depth",
        path_str(&depth),
        "--depth-info",
        path_str(&dinfo),
        "--thermal",
        path_str(&thermal),
        "--thermal-info",
        path_str(&tinfo),
        "--thermal-from-depth",
        &extrinsic,
        "--thermal-scale-k",
        "0.1",
        "--out",
        path_str(&out),
        "--json",
    ])
    .assert_ok()
    .json();
    let e = &c["expected"];
    for key in ["n_points_in", "n_invalid", "n_with_temperature", "n_hot"] {
        assert_eq!(s[key], e[key], "{key}");
    }
    let temps = firefield_io::read_ply(&out).unwrap().temperature_k.unwrap();
    let want = npy_f64(&reference("frame2", "expected_temperature_k.npy"));
    assert_eq!(temps.len(), want.len());
    for (i, (g, w)) in temps.iter().zip(&want).enumerate() {
        assert!(
            g == w || (g.is_nan() && w.is_nan()),
            "point {i}: {g} vs {w}"
        );
    }
}

#[test]
fn grid4_rectangular_plan_is_the_dijkstra_optimum() {
    let c = read_case("grid4");
    let occ = reference("grid4", "occupancy.npy");
    let p = firefield(&[
        "plan",
        "--occupancy",
        path_str(&occ),
        "--resolution-m",
        &f(&c["resolution_m"]).to_string(),
        "--origin",
        &xy(&c["origin"]),
        "--start",
        &xy(&c["start"]),
        "--goal",
        &xy(&c["goal"]),
        "--beta",
        &f(&c["beta"]).to_string(),
        "--json",
    ])
    .assert_ok()
    .json();
    assert_eq!(p["start_cell"], serde_json::json!([2, 2]));
    assert_eq!(p["goal_cell"], serde_json::json!([42, 66]));
    assert_close(
        f(&p["cost"]),
        f(&c["expected"]["plan_cost"]),
        1e-9,
        "plan cost",
    );
}
