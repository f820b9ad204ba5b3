//! The method where a real fire differs from the demo, through the CLI: a burning object that
//! must not shade its own heat, and escapes from a hazard that must not go through the fire or
//! a wall.

// Tests: a panic is a failure with its message; cells are compared exactly.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)]

mod common;

use std::path::{Path, PathBuf};

use common::*;
use firefield_io::{PlyCloud, PlyFormat, Precision, write_ply};
use nalgebra::{Point2, Point3};

fn write_cloud(path: &Path, points: &[[f64; 3]], temperature: Option<f64>) {
    let pts: Vec<Point3<f64>> = points
        .iter()
        .map(|p| Point3::new(p[0], p[1], p[2]))
        .collect();
    let cloud = match temperature {
        Some(t) => PlyCloud::with_temperature(pts, vec![t; points.len()], Precision::F32).unwrap(),
        None => PlyCloud::new(pts, Precision::F32),
    };
    write_ply(path, &cloud, PlyFormat::BinaryLittleEndian).unwrap();
}

/// A flat floor of 20 × 20 m, one return per 10 cm cell.
fn floor() -> Vec<[f64; 3]> {
    let mut pts = Vec::new();
    for i in 0..200 {
        for j in 0..200 {
            pts.push([f64::from(i) * 0.1 - 9.95, f64::from(j) * 0.1 - 9.95, 0.0]);
        }
    }
    pts
}

/// The surface of an axis-aligned box `[lo.x, hi.x] × [lo.y, hi.y] × [0, z1]`: its top and four
/// sides, a point every 5 cm (what a LiDAR and a fused thermal camera see of it from all around).
fn box_surface(lo: Point2<f64>, hi: Point2<f64>, z1: f64) -> Vec<[f64; 3]> {
    let (x0, y0, x1, y1) = (lo.x, lo.y, hi.x, hi.y);
    let steps = |a: f64, b: f64| {
        let n = ((b - a) / 0.05).round() as usize;
        (0..=n).map(move |k| a + (b - a) * k as f64 / n as f64)
    };
    let mut pts = Vec::new();
    for x in steps(x0, x1) {
        for y in steps(y0, y1) {
            pts.push([x, y, z1]);
        }
        for z in steps(0.0, z1) {
            pts.push([x, y0, z]);
            pts.push([x, y1, z]);
        }
    }
    for y in steps(y0, y1) {
        for z in steps(0.0, z1) {
            pts.push([x0, y, z]);
            pts.push([x1, y, z]);
        }
    }
    pts
}

/// `firefield field` on the floor plus `solid` (walls and the object), with `burning` as the
/// hot cloud at 900 K; the summary and the heat-flux grid (row-major, row 0 at y = −10 m).
fn field_of(dir: &Path, solid: &[[f64; 3]], burning: &[[f64; 3]]) -> (serde_json::Value, Vec<f64>) {
    let lidar = dir.join("lidar.ply");
    let mut points = floor();
    points.extend_from_slice(solid);
    write_cloud(&lidar, &points, None);
    let hot = dir.join("hot.ply");
    write_cloud(&hot, burning, Some(900.0));
    let out = dir.join("field");
    let s = firefield(&[
        "field",
        "--lidar",
        path_str(&lidar),
        "--robot",
        "-6,0",
        "--hot-cloud",
        path_str(&hot),
        "--out",
        path_str(&out),
        "--json",
    ])
    .assert_ok()
    .json();
    (s, npy_f64(&out.join("heat_flux.npy")))
}

/// The heat flux of the cell holding `(x, y)` on the 200 × 200 map centred on the origin.
fn flux_at(flux: &[f64], x: f64, y: f64) -> f64 {
    let col = ((x + 10.0) / 0.1).floor() as usize;
    let row = ((y + 10.0) / 0.1).floor() as usize;
    flux[row * 200 + col]
}

/// `q(r)` of the first fire of a field summary at the centre of the cell holding `(x, y)`.
fn open_flux(s: &serde_json::Value, x: f64, y: f64) -> f64 {
    let fire = &s["fires"][0];
    let centre = |v: f64| ((v + 10.0) / 0.1).floor() * 0.1 - 10.0 + 0.05;
    let r = (centre(x) - f(&fire["x_m"])).hypot(centre(y) - f(&fire["y_m"]));
    let r = r.max(f(&fire["radius_m"]));
    f(&fire["power_w"]) * 0.35 / (4.0 * std::f64::consts::PI * r * r)
}

#[test]
fn a_burning_box_heats_what_stands_beside_it() {
    let dir = tempfile::tempdir().unwrap();
    // A burning 1 × 1 × 1 m box at the origin: it is the fire, and it is an obstacle.
    let object = box_surface(Point2::new(-0.5, -0.5), Point2::new(0.5, 0.5), 1.0);
    let (s, flux) = field_of(dir.path(), &object, &object);
    assert_eq!(s["fires"].as_array().unwrap().len(), 1);
    assert!(
        s["n_obstacle_cells"].as_u64().unwrap() >= 100,
        "the box is an obstacle"
    );
    // Beside it, at 0.8, 1 and 2 m from its centre and on every side: the fire's q(r), as if
    // the box were not there (today's code gave 0 W/m²).
    for (x, y) in [
        (0.8, 0.0),
        (1.0, 0.0),
        (2.0, 0.0),
        (-0.8, 0.0),
        (0.0, 1.0),
        (0.0, -2.0),
    ] {
        let want = open_flux(&s, x, y);
        assert_close(
            flux_at(&flux, x, y),
            want,
            1e-5,
            &format!("flux at ({x}, {y})"),
        );
        assert!(want > 400.0);
    }
}

#[test]
fn a_burning_car_heats_what_stands_beside_it() {
    let dir = tempfile::tempdir().unwrap();
    // 4 × 2 × 1.5 m.
    let car = box_surface(Point2::new(-2.0, -1.0), Point2::new(2.0, 1.0), 1.5);
    let (s, flux) = field_of(dir.path(), &car, &car);
    for (x, y) in [(2.3, 0.0), (0.0, 1.3), (-1.5, -1.4), (3.5, 2.0)] {
        let want = open_flux(&s, x, y);
        assert_close(
            flux_at(&flux, x, y),
            want,
            1e-5,
            &format!("flux at ({x}, {y})"),
        );
        assert!(want > 1000.0, "{want} at ({x}, {y})");
    }
}

#[test]
fn a_wall_beyond_a_burning_box_still_shades_its_heat() {
    let dir = tempfile::tempdir().unwrap();
    let object = box_surface(Point2::new(-0.5, -0.5), Point2::new(0.5, 0.5), 1.0);
    // A 1.5 m wall 2 m east of the box, 4 m long, 20 cm thick.
    let wall = box_surface(Point2::new(2.0, -2.0), Point2::new(2.2, 2.0), 1.5);
    let mut solid = object.clone();
    solid.extend_from_slice(&wall);
    let (s, flux) = field_of(dir.path(), &solid, &object);
    assert_close(
        flux_at(&flux, 1.5, 0.0),
        open_flux(&s, 1.5, 0.0),
        1e-5,
        "before the wall",
    );
    assert_eq!(flux_at(&flux, 3.0, 0.0), 0.0, "behind the wall");
    assert_eq!(flux_at(&flux, 4.0, 1.0), 0.0, "behind the wall");
    assert!(flux_at(&flux, -3.0, 0.0) > 0.0, "on the open side");
}

/// `firefield field` of a 78.5 kW fire at the origin at caution 3 on the floor plus `solid`;
/// the output folder.
fn fire_field(dir: &Path, solid: &[[f64; 3]]) -> PathBuf {
    let lidar = dir.join("lidar.ply");
    let mut points = floor();
    points.extend_from_slice(solid);
    write_cloud(&lidar, &points, None);
    let out = dir.join("field");
    firefield(&[
        "field",
        "--lidar",
        path_str(&lidar),
        "--robot",
        "-6,0",
        "--fire-power",
        "0,0,78500",
        "--caution",
        "3",
        "--out",
        path_str(&out),
    ])
    .assert_ok();
    out
}

fn plan(field: &Path, start: &str, goal: &str, hazard: bool) -> Run {
    let occupancy = field.join("occupancy.npy");
    let flux = field.join("heat_flux.npy");
    let obstacle = field.join("obstacle.npy");
    let mut args = vec![
        "plan",
        "--occupancy",
        path_str(&occupancy),
        "--resolution-m",
        "0.1",
        "--origin",
        "-10,-10",
        "--start",
        start,
        "--goal",
        goal,
        "--heat-flux",
        path_str(&flux),
        "--json",
    ];
    if hazard {
        args.extend(["--obstacle", path_str(&obstacle)]);
    }
    firefield(&args)
}

/// The heat flux of every cell of a plan's escape never rises; the plan never enters a cell
/// of `obstacle`.
fn assert_leaves_downhill(field: &Path, p: &serde_json::Value) {
    let flux = npy_f64(&field.join("heat_flux.npy"));
    let obstacle = npy_f64(&field.join("obstacle.npy"));
    let cells: Vec<(usize, usize)> = p["cells"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            (
                c[0].as_u64().unwrap() as usize,
                c[1].as_u64().unwrap() as usize,
            )
        })
        .collect();
    let exit = p["escape_exit"].as_u64().unwrap() as usize;
    for (k, &(r, c)) in cells.iter().enumerate() {
        assert_eq!(
            obstacle[r * 200 + c],
            0.0,
            "cell {k} ({r}, {c}) is an obstacle"
        );
        if k > 0 && k < exit {
            let (pr, pc) = cells[k - 1];
            assert!(
                flux[r * 200 + c] <= flux[pr * 200 + pc],
                "the escape rises at cell {k}"
            );
        }
    }
}

#[test]
fn an_escape_beside_a_fire_leaves_downhill_and_never_nears_the_fire() {
    let dir = tempfile::tempdir().unwrap();
    let field = fire_field(dir.path(), &[]);
    // Without the obstacles an escape cannot tell walls from heat: no plan, and it says why.
    let blind = plan(&field, "-1,0", "1.8,0", false);
    blind.assert_error(3, "--obstacle");
    assert_eq!(blind.json()["status"], "no_path");
    let p = plan(&field, "-1,0", "1.8,0", true).assert_ok().json();
    assert_eq!(p["status"], "start_in_hazard");
    assert_eq!(p["escape"], true);
    assert_leaves_downhill(&field, &p);
    let closest = p["poses"]
        .as_array()
        .unwrap()
        .iter()
        .map(|q| f(&q[0]).hypot(f(&q[1])))
        .fold(f64::INFINITY, f64::min);
    // It stood 1 m from the fire; it passed 0.07 m from its centre before.
    assert!(closest > 0.95, "closest to the fire: {closest} m");
    // Its peak is what it stood in (the flux of the start's cell at most), and it is reported.
    let start_flux = open_flux(
        &serde_json::json!({"fires": [{"x_m": 0.0, "y_m": 0.0, "radius_m": 0.342, "power_w": 78500.0}]}),
        -1.0,
        0.0,
    );
    assert!(f(&p["max_heat_flux_w_m2"]) <= start_flux * 1.0001);
    assert!(f(&p["escape_peak_w_m2"]) <= start_flux * 1.0001);
    assert!(f(&p["heat_dose_j_m2"]) > 0.0);
}

#[test]
fn an_escape_never_goes_through_a_wall() {
    let dir = tempfile::tempdir().unwrap();
    // A 1.5 m wall right behind the robot, from y = −2 to 2: the shade beyond it is the
    // nearest cool place, and only a way through the wall reaches it at once.
    let wall = box_surface(Point2::new(-1.45, -2.0), Point2::new(-1.3, 2.0), 1.5);
    let field = fire_field(dir.path(), &wall);
    let p = plan(&field, "-1.15,0", "-3,0", true).assert_ok().json();
    assert_eq!(p["escape"], true);
    assert_leaves_downhill(&field, &p);
}
