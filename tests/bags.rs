//! rosbag2 bags (issue 17, "Bags"): `firefield replay` of a bag that rosbags wrote (MCAP
//! storage, zstd chunks, as `ros2 bag record -s mcap` writes it) runs the robot side,
//! perception, field and planner on it; `firefield record --ros2` writes a bag that the mcap
//! readers and rosbags open.

// Tests: a panic is a failure with its message, and expected values are compared exactly.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)]

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::*;
use firefield_proto::msg::{Fires, Path as PlanPath};
use firefield_record::Recorded;

fn manifest() -> serde_json::Value {
    let text = std::fs::read_to_string(data("ros2bag/manifest.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn read_all(path: &Path) -> Vec<Recorded> {
    firefield_record::messages(path)
        .unwrap()
        .collect::<Result<Vec<_>, _>>()
        .unwrap()
}

fn decoded<T: firefield_proto::Message>(messages: &[Recorded], key: &str) -> Vec<T> {
    messages
        .iter()
        .filter(|m| m.topic == key)
        .map(|m| firefield_proto::decode::<T>(&m.data).unwrap())
        .collect()
}

/// The distance from `p` to the segment `a`–`b`.
fn to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

#[test]
fn a_rosbag2_bag_replays_through_perception_field_and_planner() {
    let manifest = manifest();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run.mcap");
    // The bag's directory, as `ros2 bag record` leaves it.
    let bag = data("ros2bag/spot_fire");
    let run = firefield(&[
        "replay",
        path_str(&bag),
        "--max-speed",
        "--record",
        path_str(&out),
        "--listen",
        "tcp/127.0.0.1:0",
        "--json",
    ]);
    let s = run.assert_ok().json();
    let ros2 = &s["ros2"];
    assert_eq!(ros2["format"], "rosbag2", "{s}");

    // Every input topic read, the one that is not an input skipped.
    let mut inputs: BTreeMap<String, u64> =
        serde_json::from_value(manifest["messages"].clone()).unwrap();
    let chatter = inputs.remove("/chatter").unwrap();
    let got: BTreeMap<String, u64> = serde_json::from_value(ros2["inputs"].clone()).unwrap();
    assert_eq!(got, inputs, "{s}");
    assert_eq!(s["skipped"], chatter, "{s}");

    // The cut thermal image and the lying depth image dropped, with their reasons; nothing else.
    let dropped: BTreeMap<String, u64> = serde_json::from_value(ros2["dropped"].clone()).unwrap();
    let expected: BTreeMap<String, u64> =
        serde_json::from_value(manifest["dropped"].clone()).unwrap();
    assert_eq!(dropped, expected, "{s}");
    // Each of the two drops costs its frame its pair.
    let frames = manifest["frames"].as_u64().unwrap();
    assert_eq!(ros2["frames_registered"], frames - 2, "{s}");
    assert_eq!(ros2["goals"], 1, "{s}");

    // The recording holds the converted inputs and the edge's outputs, on spot1's keys.
    let messages = read_all(&out);
    assert_eq!(
        s["recorded_messages"],
        messages.len() as u64 - foxglove_count(&messages)
    );
    let poses = messages
        .iter()
        .filter(|m| m.topic == "firefield/spot1/state/pose")
        .count() as u64;
    assert!(poses >= inputs["/tf"], "a pose per /tf sample: {poses}");

    // The fire on the wall, found where it burns.
    let fires: Vec<Fires> = decoded(&messages, "firefield/spot1/field/fires");
    let last = fires.last().expect("the field published its fires");
    let [fx, fy] = [
        manifest["fire"][0].as_f64().unwrap(),
        manifest["fire"][1].as_f64().unwrap(),
    ];
    let fire = last
        .fires
        .iter()
        .min_by(|a, b| {
            let da = (a.x_m - fx).hypot(a.y_m - fy);
            da.total_cmp(&(b.x_m - fx).hypot(b.y_m - fy))
        })
        .expect("a fire");
    assert!(
        (fire.x_m - fx).hypot(fire.y_m - fy) < 0.6,
        "the fire at ({}, {}), not near ({fx}, {fy})",
        fire.x_m,
        fire.y_m
    );

    // The bag's /goal_pose planned: from the robot to the goal, around the wall, never
    // through it.
    let paths: Vec<PlanPath> = decoded(&messages, "firefield/spot1/plan/path");
    let path = paths
        .iter()
        .rev()
        .find(|p| !p.poses.is_empty())
        .expect("a path to the bag's goal");
    assert_eq!(path.goal_id, "bag-1");
    let goal = [
        manifest["goal"][0].as_f64().unwrap(),
        manifest["goal"][1].as_f64().unwrap(),
    ];
    let end = path.poses[path.poses.len() - 1];
    assert!((end[0] - goal[0]).hypot(end[1] - goal[1]) < 0.2, "{end:?}");
    let start = path.poses[0];
    assert!((start[0] + 3.0).hypot(start[1]) < 0.3, "{start:?}");
    for p in &path.poses {
        assert!(
            to_segment(*p, [0.0, -3.0], [0.0, 3.0]) > 0.04,
            "the path crosses the wall at {p:?}"
        );
        assert!(
            (p[0] - fire.x_m).hypot(p[1] - fire.y_m) > fire.radius_m,
            "the path enters the fire at {p:?}"
        );
    }
}

fn foxglove_count(messages: &[Recorded]) -> u64 {
    messages
        .iter()
        .filter(|m| firefield_record::foxglove::is_foxglove_topic(&m.topic))
        .count() as u64
}

#[test]
fn a_bag_that_is_not_there_or_not_mcap_is_refused_before_anything_starts() {
    let tmp = tempfile::tempdir().unwrap();
    let empty = tmp.path().join("empty_bag");
    std::fs::create_dir(&empty).unwrap();
    firefield(&["replay", path_str(&empty), "--max-speed"]).assert_error(1, "holds no .mcap file");
    let junk = tmp.path().join("junk.mcap");
    std::fs::write(&junk, b"not an mcap file at all").unwrap();
    firefield(&["replay", path_str(&junk), "--max-speed"]).assert_error(1, "junk.mcap");
    // A topic table that does not parse is refused, naming the file.
    let config = tmp.path().join("ros2.toml");
    std::fs::write(&config, "[topics]\nthermal_imag = \"/x\"\n").unwrap();
    firefield(&[
        "replay",
        path_str(&data("ros2bag/spot_fire")),
        "--ros2-config",
        path_str(&config),
        "--max-speed",
    ])
    .assert_error(1, "ros2.toml");
}
