//! Which clusters are fires: `firefield field --hot-cloud --all-clusters` models every cluster
//! that passes the fire rule (`--min-fire-points`, `--min-fire-radius-m`), `firefield cluster`
//! says which ones do, and the field node takes the same clusters as the command line.

// Tests: a panic is a failure with its message, and expected values are compared exactly.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)]

mod common;

use std::path::{Path, PathBuf};

use common::*;
use firefield_core::dbscan::DbscanParams;
use firefield_core::detect::{self, DEFAULT_HOT_K, FireRule};
use firefield_core::field::FieldParams;
use firefield_core::grid::GridSpec;
use firefield_io::{PlyCloud, PlyFormat, Precision, write_ply};
use firefield_nodes::field::FieldNode;
use firefield_proto::RobotId;
use firefield_proto::msg::{HotCluster, HotClusters, MAP_FRAME};
use nalgebra::{Point2, Point3};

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

/// Flat ground over the 10 m map centred on (0, 0).
fn flat_lidar(dir: &Path) -> PathBuf {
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

/// A grid of `nx × ny` hot points from `corner`, `step_m` apart, at heights 0.2–0.4 m.
fn grid(pts: &mut Vec<[f64; 3]>, corner: Point2<f64>, (nx, ny): (u32, u32), step_m: f64) {
    for i in 0..nx {
        for j in 0..ny {
            let z = 0.2 + 0.2 * f64::from((i + j) % 2);
            let (x, y) = (
                corner.x + step_m * f64::from(i),
                corner.y + step_m * f64::from(j),
            );
            pts.push([x, y, z]);
        }
    }
}

/// Cluster 0: 40 points, 0.6 × 0.4 m at (-2.5, -2.5) (R ≈ 0.36 m); cluster 1: 25 points,
/// 0.2 × 0.2 m at (2.63, 2.63) (R ≈ 0.14 m); cluster 2: a 3-point stereo-outlier blob, 0.4 m
/// long, at (2.7, -2.5) (R = 0.2 m). Cold points between them.
fn two_fires_and_noise(dir: &Path) -> PathBuf {
    let mut hot = Vec::new();
    let mut a = Vec::new();
    for i in 0..8 {
        for j in 0..5 {
            a.push([
                -2.8 + 0.6 * f64::from(i) / 7.0,
                -2.7 + 0.1 * f64::from(j),
                0.3,
            ]);
        }
    }
    hot.extend(a);
    grid(&mut hot, Point2::new(2.53, 2.53), (5, 5), 0.05);
    for k in 0..3 {
        hot.push([2.5 + 0.2 * f64::from(k), -2.5, 0.5]);
    }
    let mut t = vec![900.0; hot.len()];
    for k in 0..20 {
        hot.push([-1.0 + 0.1 * f64::from(k), 0.0, 0.1]);
        t.push(300.0);
    }
    let path = dir.join("hot.ply");
    write_cloud(&path, &hot, Some(&t));
    path
}

fn field(dir: &Path, lidar: &Path, hot: &Path, name: &str, extra: &[&str]) -> serde_json::Value {
    let out = dir.join(name);
    let mut args = vec![
        "field",
        "--lidar",
        path_str(lidar),
        "--robot",
        "0,0",
        "--hot-cloud",
        path_str(hot),
        "--size-m",
        "10",
        "--out",
        path_str(&out),
        "--json",
    ];
    args.extend_from_slice(extra);
    firefield(&args).assert_ok().json()
}

/// The centres of the fires a `field` summary used, rounded to the centimetre.
fn centres(s: &serde_json::Value) -> Vec<(i64, i64)> {
    s["fires"]
        .as_array()
        .unwrap()
        .iter()
        .map(|fire| {
            assert_eq!(fire["source"], "detected");
            (
                (f(&fire["x_m"]) * 100.0).round() as i64,
                (f(&fire["y_m"]) * 100.0).round() as i64,
            )
        })
        .collect()
}

fn ids(v: &serde_json::Value) -> Vec<u64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|i| i.as_u64().unwrap())
        .collect()
}

const A: (i64, i64) = (-250, -250);
const B: (i64, i64) = (263, 263);
const NOISE: (i64, i64) = (270, -250);

/// The heat flux of a `field` run at B's centre cell (row 76, column 76 of the 100 × 100 map).
fn flux_at_b(dir: &Path, name: &str) -> f64 {
    npy_f64(&dir.join(name).join("heat_flux.npy"))[76 * 100 + 76]
}

#[test]
fn all_clusters_models_the_two_fires_and_not_the_noise() {
    let dir = tempfile::tempdir().unwrap();
    let (lidar, hot) = (flat_lidar(dir.path()), two_fires_and_noise(dir.path()));

    // The paper's pick: the largest cluster only, however many there are.
    let paper = field(dir.path(), &lidar, &hot, "paper", &[]);
    assert_eq!(paper["detection"]["n_clusters"], 3);
    assert_eq!(paper["detection"]["fire"], 0);
    assert_eq!(ids(&paper["detection"]["fire_clusters"]), [0]);
    assert!(paper["detection"].get("fire_rule").is_none());
    assert_eq!(centres(&paper), [A]);

    // The services' rule: every cluster of at least 20 points, the outlier blob left out.
    let all = field(dir.path(), &lidar, &hot, "all", &["--all-clusters"]);
    assert_eq!(ids(&all["detection"]["fire_clusters"]), [0, 1]);
    assert_eq!(all["detection"]["fire_rule"]["min_points"], 20);
    assert_eq!(f(&all["detection"]["fire_rule"]["min_radius_m"]), 0.0);
    assert_eq!(centres(&all), [A, B]);
    // And the second fire is in the field, not only in the summary: its cell is lethal.
    let q_danger = f(&all["q_danger_w_m2"]);
    assert!(flux_at_b(dir.path(), "all") > q_danger);
    assert!(flux_at_b(dir.path(), "paper") < q_danger);
    assert!(f(&all["n_lethal_cells"]) > f(&paper["n_lethal_cells"]));
}

#[test]
fn the_fire_rule_flags_change_which_clusters_are_fires() {
    let dir = tempfile::tempdir().unwrap();
    let (lidar, hot) = (flat_lidar(dir.path()), two_fires_and_noise(dir.path()));
    let run = |name: &str, extra: &[&str]| {
        let mut args = vec!["--all-clusters"];
        args.extend_from_slice(extra);
        let s = field(dir.path(), &lidar, &hot, name, &args);
        (ids(&s["detection"]["fire_clusters"]), centres(&s))
    };
    // Down to 3 points the outlier blob is a fire too.
    assert_eq!(
        run("p3", &["--min-fire-points", "3"]),
        (vec![0, 1, 2], vec![A, B, NOISE])
    );
    // From 30 points only the 40-point cluster.
    assert_eq!(run("p30", &["--min-fire-points", "30"]), (vec![0], vec![A]));
    // A radius floor of 0.15 m leaves out the 0.14 m fire...
    assert_eq!(
        run("r015", &["--min-fire-radius-m", "0.15"]),
        (vec![0], vec![A])
    );
    // ... but not the 3-point blob (0.2 m) once its points suffice: the two parts are separate.
    assert_eq!(
        run(
            "p3r015",
            &["--min-fire-points", "3", "--min-fire-radius-m", "0.15"]
        ),
        (vec![0, 2], vec![A, NOISE])
    );
    // More points than any cluster: no fire at all, and no flux.
    let none = field(
        dir.path(),
        &lidar,
        &hot,
        "p50",
        &["--all-clusters", "--min-fire-points", "50"],
    );
    assert!(none["fires"].as_array().unwrap().is_empty());
    assert_eq!(f(&none["max_heat_flux_w_m2"]), 0.0);
}

#[test]
fn cluster_reports_which_clusters_pass_the_fire_rule() {
    let dir = tempfile::tempdir().unwrap();
    let hot = two_fires_and_noise(dir.path());
    let cluster = |extra: &[&str]| {
        let mut args = vec!["cluster", "--cloud", path_str(&hot), "--json"];
        args.extend_from_slice(extra);
        firefield(&args).assert_ok().json()
    };
    let is_fire = |s: &serde_json::Value| -> Vec<bool> {
        s["clusters"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["is_fire"].as_bool().unwrap())
            .collect()
    };
    let s = cluster(&[]);
    assert_eq!(is_fire(&s), [true, true, false]);
    assert_eq!(s["n_fires"], 2);
    assert_eq!(s["fire_rule"]["min_points"], 20);
    // The paper's pick and its fit are unchanged, and each cluster keeps its fields.
    assert_eq!(s["fire"], 0);
    assert_eq!(s["fire_fit"]["cluster"], 0);
    let sizes: Vec<u64> = s["clusters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["n_points"].as_u64().unwrap())
        .collect();
    assert_eq!(sizes, [40, 25, 3]);
    assert!(s["clusters"][1]["radius_m"].is_number());
    let s = cluster(&["--min-fire-points", "3", "--min-fire-radius-m", "0.15"]);
    assert_eq!(is_fire(&s), [true, false, true]);
    assert_eq!(s["n_fires"], 2);
    assert_eq!(s["fire"], 0);
}

#[test]
fn bad_fire_rule_flags_are_a_bad_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let (lidar, hot) = (flat_lidar(dir.path()), two_fires_and_noise(dir.path()));
    let out = dir.path().join("out");
    let field = |extra: &[&str]| {
        let mut args = vec![
            "field",
            "--lidar",
            path_str(&lidar),
            "--robot",
            "0,0",
            "--hot-cloud",
            path_str(&hot),
            "--out",
            path_str(&out),
        ];
        args.extend_from_slice(extra);
        firefield(&args)
    };
    field(&["--all-clusters", "--min-fire-points", "0"]).assert_error(2, "at least 1");
    field(&["--all-clusters", "--min-fire-points", "-3"]).assert_error(2, "not a whole number");
    field(&["--all-clusters", "--min-fire-points", "2.5"]).assert_error(2, "not a whole number");
    field(&["--all-clusters", "--min-fire-radius-m", "-0.1"]).assert_error(2, "negative");
    field(&["--all-clusters", "--min-fire-radius-m", "nan"]).assert_error(2, "not a finite number");
    // The rule selects among all clusters: without --all-clusters it would be ignored.
    field(&["--min-fire-points", "5"]).assert_error(2, "--all-clusters");
    field(&["--min-fire-radius-m", "0.2"]).assert_error(2, "--all-clusters");
    assert!(!out.exists(), "a refused command line writes nothing");
    let cluster = |extra: &[&str]| {
        let mut args = vec!["cluster", "--cloud", path_str(&hot)];
        args.extend_from_slice(extra);
        firefield(&args)
    };
    cluster(&["--min-fire-points", "0"]).assert_error(2, "at least 1");
    cluster(&["--min-fire-radius-m", "inf"]).assert_error(2, "not a finite number");
}

/// The hot clusters perception would publish for the cloud (as the perception node builds
/// them from the same detection).
fn hot_clusters(hot: &Path) -> HotClusters {
    let cloud = firefield_io::read_ply(hot).unwrap();
    let d = detect::detect(
        &cloud.points,
        cloud.temperature_k.as_deref().unwrap(),
        DEFAULT_HOT_K,
        DbscanParams::default(),
    )
    .unwrap();
    HotClusters {
        stamp_ns: 1_000,
        frame_id: MAP_FRAME.to_owned(),
        robot_id: "spot1".to_owned(),
        clusters: d
            .clusters
            .iter()
            .map(|c| HotCluster {
                id: c.id,
                n_points: c.n_points as u32,
                centroid: c.centroid,
                min: c.min,
                max: c.max,
                max_temperature_k: c.max_temperature_k,
            })
            .collect(),
        fire: d.fire,
        n_hot: d.n_hot as u32,
        view: None,
    }
}

/// The fires `[x, y, radius, power]` the field node models after one frame of `msg`.
fn node_fires(rule: Option<FireRule>, msg: &HotClusters) -> Vec<[f64; 4]> {
    let spec = GridSpec::square(10.0, 0.1, None).unwrap();
    let mut node = FieldNode::new(RobotId::new("spot1").unwrap(), spec, FieldParams::default());
    if let Some(rule) = rule {
        node = node.with_fire_rule(rule);
    }
    node.on_hot_clusters(msg.stamp_ns, msg).unwrap();
    node.fire_map()
        .active()
        .iter()
        .map(|f| [f.x_m, f.y_m, f.radius_m, f.power_w])
        .collect()
}

fn cli_fires(s: &serde_json::Value) -> Vec<[f64; 4]> {
    s["fires"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| {
            [
                f(&x["x_m"]),
                f(&x["y_m"]),
                f(&x["radius_m"]),
                f(&x["power_w"]),
            ]
        })
        .collect()
}

#[test]
fn the_field_node_and_the_command_line_take_the_same_clusters_as_fires() {
    let dir = tempfile::tempdir().unwrap();
    let (lidar, hot) = (flat_lidar(dir.path()), two_fires_and_noise(dir.path()));
    let msg = hot_clusters(&hot);
    assert_eq!(msg.clusters.len(), 3);

    // The defaults: the node's rule is the command line's, fire for fire, bit for bit.
    let cli = cli_fires(&field(dir.path(), &lidar, &hot, "all", &["--all-clusters"]));
    let node = node_fires(None, &msg);
    assert_eq!(node.len(), 2);
    assert_eq!(node, cli);
    assert_eq!(
        FieldNode::new(
            RobotId::new("spot1").unwrap(),
            GridSpec::square(10.0, 0.1, None).unwrap(),
            FieldParams::default()
        )
        .fire_rule(),
        FireRule::default()
    );

    // Another rule, given to both: still the same fires.
    let cli = cli_fires(&field(
        dir.path(),
        &lidar,
        &hot,
        "p3r015",
        &[
            "--all-clusters",
            "--min-fire-points",
            "3",
            "--min-fire-radius-m",
            "0.15",
        ],
    ));
    let node = node_fires(Some(FireRule::new(3, 0.15).unwrap()), &msg);
    assert_eq!(node.len(), 2);
    assert_eq!(node, cli);
}
