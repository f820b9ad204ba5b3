//! The published conformance cases (tests/data/conformance, copied from shared/conformance):
//! each stage of the offline tool against outputs computed independently with NumPy,
//! scikit-learn, scikit-image and SciPy.

// Tests: a panic is a failure with its message, and expected values are compared exactly.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)]

mod common;

use common::*;
use firefield_io::NpyData;

fn scene1_field(dir: &std::path::Path) -> serde_json::Value {
    scene1_field_with(dir, &[])
}

fn scene1_field_with(dir: &std::path::Path, extra: &[&str]) -> serde_json::Value {
    let case = case("scene1_case.json");
    let robot = xy(&case["robot"]);
    let origin = xy(&case["grid"]["origin"]);
    let size = f(&case["grid"]["size_m"]).to_string();
    let res = f(&case["grid"]["resolution_m"]).to_string();
    let caution = f(&case["caution"]).to_string();
    let h_robot = f(&case["h_robot_m"]).to_string();
    let radius = f(&case["robot_radius_m"]).to_string();
    let lidar = conformance("scene1_lidar.ply");
    let hot = conformance("scene1_hot.ply");
    let mut args = vec![
        "field",
        "--lidar",
        path_str(&lidar),
        "--robot",
        &robot,
        "--hot-cloud",
        path_str(&hot),
        "--caution",
        &caution,
        "--h-robot-m",
        &h_robot,
        "--robot-radius-m",
        &radius,
        "--size-m",
        &size,
        "--resolution-m",
        &res,
        "--origin",
        &origin,
        "--out",
        path_str(dir),
        "--json",
    ];
    args.extend_from_slice(extra);
    let run = firefield(&args);
    run.assert_ok();
    run.json()
}

/// The linear-time shadow casting finds exactly the Bresenham cells: the same field, byte for
/// byte.
#[test]
fn scene1_linear_line_of_sight_gives_the_same_field() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    scene1_field(a.path());
    scene1_field_with(b.path(), &["--line-of-sight", "linear"]);
    for file in ["heat_flux.npy", "occupancy.npy", "obstacle.npy"] {
        let x = std::fs::read(a.path().join(file)).unwrap();
        let y = std::fs::read(b.path().join(file)).unwrap();
        assert!(x == y, "{file} differs between bresenham and linear");
    }
    // And it is not the unoccluded field: the scene's walls cast shadows.
    let c = tempfile::tempdir().unwrap();
    scene1_field_with(c.path(), &["--line-of-sight", "none"]);
    let x = std::fs::read(a.path().join("heat_flux.npy")).unwrap();
    let z = std::fs::read(c.path().join("heat_flux.npy")).unwrap();
    assert!(x != z, "the walls block radiation");
}

#[test]
fn scene1_field_matches_algorithm_1_cell_for_cell() {
    let dir = tempfile::tempdir().unwrap();
    let summary = scene1_field(dir.path());
    let case = case("scene1_case.json");
    let expected = &case["expected"];

    assert_close(
        f(&summary["ground_height_m"]),
        f(&expected["ground_height_m"]),
        1e-9,
        "ground",
    );
    assert_eq!(summary["n_obstacle_cells"], expected["n_obstacle_cells"]);
    let fire = &summary["fires"][0];
    assert_eq!(
        summary["fires"].as_array().unwrap().len(),
        1,
        "the largest cluster only"
    );
    for key in ["x_m", "y_m", "radius_m", "power_w"] {
        assert_close(f(&fire[key]), f(&expected["fire"][key]), 1e-6, key);
    }

    let obstacle = npy(&dir.path().join("obstacle.npy"));
    assert_eq!(obstacle.shape, vec![200, 200]);
    assert!(
        matches!(obstacle.data, NpyData::U8(_)),
        "obstacle.npy is u8"
    );
    assert_same_grid(
        &obstacle.to_f64(),
        &npy_f64(&conformance("scene1_expected_obstacle.npy")),
        "obstacle",
    );

    let flux = npy(&dir.path().join("heat_flux.npy"));
    assert!(matches!(flux.data, NpyData::F32(_)), "heat_flux.npy is f32");
    let want = npy_f64(&conformance("scene1_expected_heat_flux.npy"));
    for (i, (got, want)) in flux.to_f64().iter().zip(&want).enumerate() {
        // Shadowed cells must be exactly zero; lit cells equal to f32 precision.
        assert_eq!(
            *got == 0.0,
            *want == 0.0,
            "line of sight differs at cell {i}"
        );
        assert!(
            (got - want).abs() <= 1e-5 * want.abs(),
            "flux at cell {i}: {got} vs {want}"
        );
    }

    let occupancy = npy(&dir.path().join("occupancy.npy"));
    assert!(
        matches!(occupancy.data, NpyData::F32(_)),
        "occupancy.npy is f32"
    );
    let want = npy_f64(&conformance("scene1_expected_occupancy.npy"));
    for (i, (got, want)) in occupancy.to_f64().iter().zip(&want).enumerate() {
        assert!(
            (got - want).abs() <= 1e-6,
            "occupancy at cell {i}: {got} vs {want}"
        );
        assert_eq!(*got >= 1.0, *want >= 1.0, "lethal differs at cell {i}");
    }

    let height = npy(&dir.path().join("height.npy"));
    assert!(matches!(height.data, NpyData::F32(_)), "height.npy is f32");
    let heights = height.to_f64();
    let unobserved = heights.iter().filter(|h| **h == f64::NEG_INFINITY).count();
    assert_eq!(
        unobserved,
        40_000 - summary["n_observed_cells"].as_u64().unwrap() as usize
    );
}

#[test]
fn scene1_clusters_equal_dbscan() {
    let dir = tempfile::tempdir().unwrap();
    let labels_path = dir.path().join("labels.npy");
    let hot = conformance("scene1_hot.ply");
    let run = firefield(&[
        "cluster",
        "--cloud",
        path_str(&hot),
        "--labels",
        path_str(&labels_path),
        "--json",
    ]);
    run.assert_ok();
    let s = run.json();
    let expected = &case("scene1_case.json")["expected"];
    assert_eq!(s["n_clusters"], expected["n_clusters"]);
    assert_eq!(s["n_noise"], expected["n_noise"]);
    assert_eq!(s["n_not_hot"], expected["n_not_hot"]);
    assert_eq!(s["n_points"], 20_430);
    let labels = npy(&labels_path);
    assert!(matches!(labels.data, NpyData::I32(_)), "labels are int32");
    let got: Vec<i64> = labels.to_f64().iter().map(|&v| v as i64).collect();
    let want: Vec<i64> = npy_f64(&conformance("scene1_expected_labels.npy"))
        .iter()
        .map(|&v| v as i64)
        .collect();
    assert!(
        same_partition(&got, &want),
        "labels are not scikit-learn's partition"
    );
    // The fire is the largest cluster, fitted as docs/method.md says.
    let fire_id = s["fire"].as_u64().unwrap();
    let fire = s["clusters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["id"] == fire_id)
        .unwrap();
    assert_eq!(fire["n_points"], 400);
    assert_close(
        f(&fire["radius_m"]),
        f(&expected["fire"]["radius_m"]),
        1e-9,
        "radius",
    );
    assert_close(
        f(&fire["power_w"]),
        f(&expected["fire"]["power_w"]),
        1e-9,
        "power",
    );
    assert_close(
        f(&s["fire_fit"]["x_m"]),
        f(&expected["fire"]["x_m"]),
        1e-9,
        "x",
    );
}

#[test]
fn scene1_plan_is_the_dijkstra_optimum() {
    let case = case("scene1_case.json");
    let expected = &case["expected"];
    let occ = conformance("scene1_expected_occupancy.npy");
    let run = firefield(&[
        "plan",
        "--occupancy",
        path_str(&occ),
        "--resolution-m",
        "0.1",
        "--origin",
        &xy(&case["grid"]["origin"]),
        "--start",
        &xy(&case["robot"]),
        "--goal",
        &xy(&case["goal"]),
        "--beta",
        &f(&case["beta"]).to_string(),
        "--json",
    ]);
    run.assert_ok();
    let p = run.json();
    assert_eq!(p["status"], "ok");
    assert_close(f(&p["cost"]), f(&expected["plan_cost"]), 1e-9, "plan cost");
    assert_eq!(p["start_cell"], expected["start_cell"]);
    assert_eq!(p["goal_cell"], expected["goal_cell"]);
    let cells = p["cells"].as_array().unwrap();
    assert_eq!(cells.first().unwrap(), &expected["start_cell"]);
    assert_eq!(cells.last().unwrap(), &expected["goal_cell"]);
    assert_eq!(p["poses"].as_array().unwrap().len(), cells.len());
    assert!(f(&p["max_occupancy"]) < 1.0);
}

#[test]
fn scene1_end_to_end_plan_on_our_own_field() {
    let dir = tempfile::tempdir().unwrap();
    scene1_field(dir.path());
    let case = case("scene1_case.json");
    let occ = dir.path().join("occupancy.npy");
    let flux = dir.path().join("heat_flux.npy");
    let run = firefield(&[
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
        &xy(&case["robot"]),
        "--goal",
        &xy(&case["goal"]),
        "--json",
    ]);
    run.assert_ok();
    let p = run.json();
    assert_close(
        f(&p["cost"]),
        f(&case["expected"]["plan_cost"]),
        1e-6,
        "plan cost",
    );
    // The exposure report: the path stays below the danger threshold.
    assert!(f(&p["max_heat_flux_w_m2"]) < 2500.0);
    assert!(f(&p["heat_dose_j_m2"]) > 0.0);
}

/// `firefield fuse --json` on conformance frame 1 with the case's extrinsic and `extra`
/// flags, the cloud written to `out`: its summary.
fn fuse_frame1(
    case: &serde_json::Value,
    out: &std::path::Path,
    extra: &[&str],
) -> serde_json::Value {
    let t = &case["thermal_from_depth"]["t"];
    let q = &case["thermal_from_depth"]["q_xyzw"];
    let extrinsic = [&t[0], &t[1], &t[2], &q[0], &q[1], &q[2], &q[3]]
        .map(|v| f(v).to_string())
        .join(",");
    let (depth, thermal, info) = (
        conformance("frame1_depth.ply"),
        conformance("frame1_thermal_k.npy"),
        conformance("frame1_thermal_camera_info.yaml"),
    );
    let mut args = vec![
        "fuse",
        "--depth",
        path_str(&depth),
        "--thermal",
        path_str(&thermal),
        "--thermal-info",
        path_str(&info),
        "--thermal-from-depth",
        &extrinsic,
        "--out",
        path_str(out),
        "--json",
    ];
    args.extend_from_slice(extra);
    firefield(&args).assert_ok().json()
}

#[test]
fn frame1_registration_takes_the_expected_temperatures() {
    let dir = tempfile::tempdir().unwrap();
    let case = case("frame1_case.json");
    let out = dir.path().join("cloud.ply");
    let depth = conformance("frame1_depth.ply");
    let s = fuse_frame1(&case, &out, &[]);
    assert_eq!(s["n_points_in"], 5000);
    assert_eq!(s["n_invalid"], 0);
    assert_eq!(s["n_with_temperature"], case["n_with_temperature"]);
    let cloud = firefield_io::read_ply(&out).unwrap();
    let temps = cloud.temperature_k.expect("temperature property");
    let want = npy_f64(&conformance("frame1_expected_temperature_k.npy"));
    assert_eq!(temps.len(), want.len());
    for (i, (got, want)) in temps.iter().zip(&want).enumerate() {
        assert!(
            got == want || (got.is_nan() && want.is_nan()),
            "point {i}: {got} vs {want}"
        );
    }
    // Points stay in the depth frame, in input order.
    let input = firefield_io::read_ply(&depth).unwrap();
    assert_eq!(cloud.points, input.points);
}

#[test]
fn frame1_with_the_z_buffer_only_hides_points_never_changes_a_reading() {
    // The services' rule on the same frame: a point hidden behind a nearer one on its pixel
    // takes no reading; every other point takes the paper's.
    let dir = tempfile::tempdir().unwrap();
    let case = case("frame1_case.json");
    let out = dir.path().join("cloud.ply");
    let s = fuse_frame1(&case, &out, &["--occlusion", "z-buffer"]);
    let occluded = s["n_occluded"].as_u64().unwrap();
    assert!(
        occluded > 0,
        "the random cloud has points behind others on a pixel"
    );
    assert_eq!(
        s["n_with_temperature"].as_u64().unwrap() + occluded,
        case["n_with_temperature"].as_u64().unwrap()
    );
    let temps = firefield_io::read_ply(&out).unwrap().temperature_k.unwrap();
    let want = npy_f64(&conformance("frame1_expected_temperature_k.npy"));
    let hidden = temps
        .iter()
        .zip(&want)
        .filter(|(got, want)| got.is_nan() && !want.is_nan())
        .count();
    assert_eq!(hidden as u64, occluded);
    for (i, (got, want)) in temps.iter().zip(&want).enumerate() {
        assert!(got.is_nan() || got == want, "point {i}: {got} vs {want}");
    }
}
