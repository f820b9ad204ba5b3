//! `firefield field --ground`: the paper's Algorithm 1 by default, and the local ground that
//! finds the floor under a ceiling, keeps the walls, ignores what hangs above the obstacle
//! height and clears what the beams see gone (issue 16 item 3).

// Tests: a panic is a failure with its message, and expected values are compared exactly.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)]

mod common;

use std::path::{Path, PathBuf};

use common::*;
use firefield_io::{PlyCloud, PlyFormat, Precision, write_ply};
use nalgebra::Point3;

fn write_cloud(path: &Path, points: Vec<Point3<f64>>) -> PathBuf {
    write_ply(
        path,
        &PlyCloud::new(points, Precision::F32),
        PlyFormat::BinaryLittleEndian,
    )
    .unwrap();
    path.to_path_buf()
}

/// `a, a + 5 cm, …, b`.
fn steps(a: f64, b: f64) -> impl Iterator<Item = f64> {
    let n = ((b - a) / 0.05).round() as usize;
    (0..=n).map(move |k| a + k as f64 * 0.05)
}

/// A closed 8 × 8 m room (walls at x, y = ±4.05 m, inside the cells at ±4.0..4.1) with its
/// floor at 0 and a ceiling at 2.6 m.
fn room(dir: &Path) -> PathBuf {
    let mut points = Vec::new();
    for x in steps(-3.95, 3.95) {
        for y in steps(-3.95, 3.95) {
            points.push(Point3::new(x, y, 0.0));
            points.push(Point3::new(x, y, 2.6));
        }
    }
    for t in steps(-4.05, 4.05) {
        for z in steps(0.0, 2.6) {
            for (x, y) in [(t, -4.05), (t, 4.05), (-4.05, t), (4.05, t)] {
                points.push(Point3::new(x, y, z));
            }
        }
    }
    write_cloud(&dir.join("room.ply"), points)
}

fn field(lidar: &[&Path], out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["field", "--robot", "0,0", "--size-m", "12"];
    for l in lidar {
        args.extend(["--lidar", path_str(l)]);
    }
    args.extend(["--out", path_str(out), "--json"]);
    args.extend_from_slice(extra);
    firefield(&args).assert_ok().json()
}

/// The cell of map point (x, y) on the 12 m map at 0.1 m centred on (0, 0).
fn cell(x: f64, y: f64) -> usize {
    let col = ((x + 6.0) / 0.1).floor() as usize;
    let row = ((y + 6.0) / 0.1).floor() as usize;
    row * 120 + col
}

#[test]
fn local_ground_finds_the_floor_and_the_walls_of_a_room_under_a_ceiling() {
    let dir = tempfile::tempdir().unwrap();
    let lidar = room(dir.path());
    let out = dir.path().join("local");
    let s = field(&[&lidar], &out, &["--ground", "local"]);
    assert_eq!(s["ground_mode"], "local");
    assert_eq!(f(&s["max_obstacle_height_m"]), 2.0);
    assert!(f(&s["ground_height_m"]).abs() < 0.01, "{s}");
    let obstacle = npy_f64(&out.join("obstacle.npy"));
    for t in [-4.0, -2.5, 0.0, 1.3, 4.0] {
        for (x, y) in [(t, -4.05), (t, 4.05), (-4.05, t), (4.05, t)] {
            assert_eq!(obstacle[cell(x, y)], 1.0, "a wall at {x},{y}");
        }
    }
    for (x, y) in [(0.0, 0.0), (-3.8, -3.8), (3.8, 1.0), (2.0, -3.5)] {
        assert_eq!(obstacle[cell(x, y)], 0.0, "free at {x},{y}");
    }
    // The walls and nothing else: four sides of 82 cells, the corners shared.
    assert_eq!(s["n_obstacle_cells"], 4 * 81);
    // A lower obstacle height leaves the walls' tops out, not the walls.
    let low = field(
        &[&lidar],
        &dir.path().join("low"),
        &["--ground", "local", "--max-obstacle-height-m", "1.2"],
    );
    assert_eq!(low["n_obstacle_cells"], 4 * 81);
}

#[test]
fn the_paper_ground_by_default_keeps_algorithm_one_and_its_ceiling_defect() {
    let dir = tempfile::tempdir().unwrap();
    let lidar = room(dir.path());
    let default = dir.path().join("default");
    let paper = dir.path().join("paper");
    let s = field(&[&lidar], &default, &[]);
    let p = field(&[&lidar], &paper, &["--ground", "paper"]);
    // Under a ceiling every cell's highest return is the ceiling: the ground is the ceiling and
    // the room has no obstacle (the defect local mode fixes, kept in the paper's mode).
    assert_eq!((f(&s["ground_height_m"]) * 100.0).round() / 100.0, 2.6);
    assert_eq!(s["n_obstacle_cells"], 0);
    assert_eq!(s["ground_mode"], "paper");
    assert!(s.get("max_obstacle_height_m").is_none());
    for key in [
        "ground_height_m",
        "n_obstacle_cells",
        "n_observed_cells",
        "n_lidar_points",
    ] {
        assert_eq!(s[key], p[key], "{key}");
    }
    for name in ["height", "obstacle", "heat_flux", "occupancy"] {
        let file = format!("{name}.npy");
        assert_eq!(
            std::fs::read(default.join(&file)).unwrap(),
            std::fs::read(paper.join(&file)).unwrap(),
            "{name}"
        );
    }
}

#[test]
fn a_later_scan_through_a_persons_cell_clears_it_in_local_mode_only() {
    let dir = tempfile::tempdir().unwrap();
    // Scan 1, from (0, 0, 1): the floor and a person, a 1.8 m column at (2.05, 0.05).
    let mut first: Vec<Point3<f64>> = Vec::new();
    for x in steps(-5.0, 5.0) {
        for y in steps(-5.0, 5.0) {
            first.push(Point3::new(x, y, 0.0));
        }
    }
    first.extend(steps(0.0, 1.8).map(|z| Point3::new(2.05, 0.05, z)));
    let first = write_cloud(&dir.path().join("first.ply"), first);
    // Scan 2, from the same place: they walked away, the beams reach a wall behind at 1 m.
    let second: Vec<Point3<f64>> = steps(-0.2, 0.2)
        .map(|y| Point3::new(4.05, 0.05 + y, 1.0))
        .collect();
    let second = write_cloud(&dir.path().join("second.ply"), second);
    let scans = [first.as_path(), second.as_path()];
    let origins = ["--lidar-origin", "0,0,1", "--lidar-origin", "0,0,1"];
    let out = dir.path().join("local");
    let mut local = vec!["--ground", "local"];
    local.extend(origins);
    field(&scans, &out, &local);
    let obstacle = npy_f64(&out.join("obstacle.npy"));
    assert_eq!(obstacle[cell(2.05, 0.05)], 0.0, "cleared");
    assert_eq!(obstacle[cell(4.05, 0.05)], 1.0, "the wall");
    // Without origins nothing is cleared; in the paper's mode an obstacle stays one.
    let kept = dir.path().join("kept");
    field(&scans, &kept, &["--ground", "local"]);
    assert_eq!(npy_f64(&kept.join("obstacle.npy"))[cell(2.05, 0.05)], 1.0);
    let paper = dir.path().join("paper");
    field(&scans, &paper, &[]);
    assert_eq!(npy_f64(&paper.join("obstacle.npy"))[cell(2.05, 0.05)], 1.0);
}

#[test]
fn ground_flags_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let lidar = room(dir.path());
    let out = dir.path().join("out");
    let base = [
        "field",
        "--lidar",
        path_str(&lidar),
        "--robot",
        "0,0",
        "--out",
        path_str(&out),
    ];
    let with = |extra: &[&str]| firefield_with(&base, extra);
    with(&["--max-obstacle-height-m", "2"]).assert_error(2, "--ground");
    with(&["--lidar-origin", "0,0,1"]).assert_error(2, "--ground");
    with(&["--ground", "local", "--max-obstacle-height-m", "0"]).assert_error(2, "not positive");
    with(&["--ground", "local", "--max-obstacle-height-m", "nan"])
        .assert_error(2, "not a finite number");
    with(&["--ground", "flat"]).assert_error(2, "flat");
    // A usage error like clap's own: exit 2.
    with(&["--ground", "paper", "--max-obstacle-height-m", "2"])
        .assert_error(2, "need --ground local");
    with(&["--ground", "paper", "--lidar-origin", "0,0,1"]).assert_error(2, "need --ground local");
    with(&[
        "--ground",
        "local",
        "--lidar-origin",
        "0,0,1",
        "--lidar-origin",
        "0,0,1",
    ])
    .assert_error(1, "one per scan");
}
