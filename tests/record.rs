//! Missions as MCAP (issue 5): a recorded demo reads back with its schemas and counts, its
//! Foxglove channels validate against our JSON Schemas of the Foxglove message types
//! (`services/firefield-record/schemas/foxglove/`), which refuse broken messages, a cut
//! recording recovers, replay publishes the recorded inputs with their timing, and the edge
//! re-run on a recording is deterministic.

// Tests: a panic is a failure with its message, and expected values are compared exactly.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::float_cmp)]

mod common;

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::OnceLock;
use std::time::Duration;

use base64::Engine;
use common::*;
use firefield_proto::msg::{Grid, Path as PlanPath};
use firefield_record::Recorded;

/// One headless wall demo, recorded, shared by the tests (it is the slow part).
fn wall_recording() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    let dir = DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let mcap = dir.path().join("A.mcap");
        let s = firefield(&[
            "demo",
            "--headless",
            "--scenario",
            "wall",
            "--json",
            // The headless default of ten times real time: on a loaded machine the field
            // service may fall behind and fold inputs together, which the re-run reproduces
            // from the recorded steps.
            "--record",
            path_str(&mcap),
        ]);
        s.assert_ok();
        assert_eq!(s.json()["reached_goal"], true, "{s:?}");
        dir
    });
    Box::leak(dir.path().join("A.mcap").into_boxed_path())
}

fn read_all(path: &Path) -> Vec<Recorded> {
    firefield_record::messages(path)
        .unwrap()
        .collect::<Result<Vec<_>, _>>()
        .unwrap()
}

/// The bytes of our JSON Schema of the Foxglove type `name` (`foxglove.Grid` is `Grid.json`),
/// the one file the recorder embeds.
fn schema_file(name: &str) -> Vec<u8> {
    let file = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../firefield-record/schemas/foxglove")
        .join(format!("{}.json", name.trim_start_matches("foxglove.")));
    std::fs::read(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()))
}

#[test]
fn a_recorded_demo_holds_every_key_with_its_schema_and_counts() {
    let mcap = wall_recording();
    let messages = read_all(mcap);
    let info = firefield(&["mcap", "info", path_str(mcap), "--json"])
        .assert_ok()
        .json();
    assert_eq!(info["message_count"].as_u64(), Some(messages.len() as u64));
    // Every channel's count is the number of messages read back on it.
    let mut counts: BTreeMap<&str, u64> = BTreeMap::new();
    for m in &messages {
        *counts.entry(&m.topic).or_default() += 1;
    }
    for c in info["channels"].as_array().unwrap() {
        let topic = c["topic"].as_str().unwrap();
        assert_eq!(
            c["message_count"].as_u64(),
            counts.get(topic).copied(),
            "{topic}"
        );
    }
    // The wire channels: the exact CBOR of each proto type, with its JSON Schema; the
    // publish time is the message's stamp, the log time on the demo's clock.
    for m in messages
        .iter()
        .filter(|m| m.topic.starts_with("firefield/"))
    {
        assert_eq!(m.message_encoding, "cbor", "{}", m.topic);
        let schema = m.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "jsonschema");
        let topic = firefield_proto::keys::parse(&m.topic)
            .unwrap()
            .topic()
            .unwrap();
        assert_eq!(schema.name, topic.payload());
        assert_eq!(
            Some(m.publish_time_ns),
            firefield_record::stamp_ns(&m.data),
            "{}",
            m.topic
        );
        if topic == firefield_proto::keys::Topic::Occupancy {
            let grid: Grid = firefield_proto::decode(&m.data).unwrap();
            assert_eq!((grid.width, grid.height), (200, 200));
        }
    }
    for key in [
        "state/pose",
        "sensors/lidar",
        "sensors/thermal",
        "sensors/depth",
        "perception/hot_clusters",
        "perception/thermal_cloud",
        "field/occupancy",
        "field/heat_flux",
        "field/fires",
        "plan/path",
        "plan/status",
        "plan/goal",
        "config/field",
    ] {
        let topic = format!("firefield/spot1/{key}");
        assert!(
            counts.get(topic.as_str()) > Some(&0),
            "no {topic}: {counts:?}"
        );
    }
    // One visualisation message per message shown (and two per pose: transform and robot).
    let n = |t: &str| counts.get(t).copied().unwrap_or(0);
    assert_eq!(
        n("/foxglove/spot1/occupancy"),
        n("firefield/spot1/field/occupancy")
    );
    assert_eq!(
        n("/foxglove/spot1/heat_flux"),
        n("firefield/spot1/field/heat_flux")
    );
    assert_eq!(
        n("/foxglove/spot1/scene/fires"),
        n("firefield/spot1/field/fires")
    );
    assert_eq!(
        n("/foxglove/spot1/scene/path"),
        n("firefield/spot1/plan/path")
    );
    assert_eq!(n("/foxglove/spot1/tf"), n("firefield/spot1/state/pose"));
    assert_eq!(
        n("/foxglove/spot1/scene/robot"),
        n("firefield/spot1/state/pose")
    );
    assert_eq!(
        n("/foxglove/spot1/thermal_cloud"),
        n("firefield/spot1/perception/thermal_cloud")
    );
}

#[test]
fn the_foxglove_channels_validate_against_our_schemas() {
    let messages = read_all(wall_recording());
    let mut validators: HashMap<String, jsonschema::Validator> = HashMap::new();
    let mut seen: BTreeMap<String, u64> = BTreeMap::new();
    for m in messages
        .iter()
        .filter(|m| m.topic.starts_with("/foxglove/"))
    {
        assert_eq!(m.message_encoding, "json", "{}", m.topic);
        let schema = m.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "jsonschema");
        let validator = validators.entry(schema.name.clone()).or_insert_with(|| {
            // The channel carries our schema file, byte for byte, under Foxglove's name.
            let file = schema_file(&schema.name);
            assert!(
                schema.data == file,
                "{} is not {}.json",
                schema.name,
                schema.name
            );
            let parsed: serde_json::Value = serde_json::from_slice(&file).unwrap();
            assert_eq!(parsed["title"], schema.name.as_str());
            jsonschema::validator_for(&parsed).unwrap()
        });
        let message: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let errors: Vec<String> = validator
            .iter_errors(&message)
            .map(|e| format!("{e} at {}", e.instance_path()))
            .collect();
        assert!(errors.is_empty(), "{}: {errors:?}", m.topic);
        *seen.entry(m.topic.clone()).or_default() += 1;
    }
    for topic in [
        "/foxglove/spot1/occupancy",
        "/foxglove/spot1/heat_flux",
        "/foxglove/spot1/scene/fires",
        "/foxglove/spot1/scene/path",
        "/foxglove/spot1/scene/robot",
        "/foxglove/spot1/tf",
        "/foxglove/spot1/thermal_cloud",
    ] {
        assert!(seen.get(topic) > Some(&0), "no {topic}: {seen:?}");
    }
}

/// The last message on `topic` for which `has` holds, as JSON.
fn last_json(
    messages: &[Recorded],
    topic: &str,
    has: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    messages
        .iter()
        .rev()
        .filter(|m| m.topic == topic)
        .map(|m| serde_json::from_slice::<serde_json::Value>(&m.data).unwrap())
        .find(|v| has(v))
        .unwrap_or_else(|| panic!("no such message on {topic}"))
}

/// How a test breaks a message at a JSON pointer.
enum Break {
    /// Drop the field at the pointer (a required one).
    Remove,
    /// Put this value there instead (of a wrong type, or out of range).
    Set(serde_json::Value),
    /// Add this field, unknown to the schema, to the object at the pointer.
    Add(&'static str),
}

fn broken(message: &serde_json::Value, pointer: &str, how: &Break) -> serde_json::Value {
    let mut bad = message.clone();
    match how {
        Break::Remove => {
            let (parent, field) = pointer.rsplit_once('/').unwrap();
            let object = bad.pointer_mut(parent).unwrap().as_object_mut().unwrap();
            assert!(object.remove(field).is_some(), "no {pointer}");
        }
        Break::Set(value) => *bad.pointer_mut(pointer).unwrap() = value.clone(),
        Break::Add(field) => {
            let object = bad.pointer_mut(pointer).unwrap().as_object_mut().unwrap();
            assert!(object.insert((*field).to_owned(), 1.into()).is_none());
        }
    }
    bad
}

/// A recorded message of one Foxglove type and the ways the tests break it.
struct Broken {
    schema: &'static str,
    message: serde_json::Value,
    breaks: Vec<(&'static str, Break)>,
}

/// A message of each type firefield writes (and of each entity it shows), each with a field
/// removed, a field of the wrong type or out of range, and a field misspelled.
fn broken_messages(messages: &[Recorded]) -> Vec<Broken> {
    use serde_json::json;
    let non_empty = |pointer: &'static str| {
        move |v: &serde_json::Value| {
            v.pointer(pointer)
                .and_then(serde_json::Value::as_array)
                .is_some_and(|a| !a.is_empty())
        }
    };
    let any = |_: &serde_json::Value| true;
    let case = |schema, message, breaks| Broken {
        schema,
        message,
        breaks,
    };
    vec![
        case(
            "foxglove.Grid",
            last_json(messages, "/foxglove/spot1/occupancy", any),
            vec![
                ("/data", Break::Remove),
                ("/column_count", Break::Set(json!("200"))),
                ("/row_stride", Break::Set(json!(-1))),
                ("/fields/0/type", Break::Set(json!(9))),
                ("/cell_size", Break::Add("z")),
                ("", Break::Add("colum_count")),
            ],
        ),
        case(
            "foxglove.Grid",
            last_json(messages, "/foxglove/spot1/heat_flux", any),
            vec![
                ("/pose/orientation/w", Break::Remove),
                ("/data", Break::Set(json!([0, 1]))),
                ("/fields/0", Break::Add("ofset")),
            ],
        ),
        case(
            "foxglove.FrameTransform",
            last_json(messages, "/foxglove/spot1/tf", any),
            vec![
                ("/rotation", Break::Remove),
                ("/translation/x", Break::Set(json!("1.0"))),
                ("/timestamp/nsec", Break::Set(json!(1_000_000_000))),
                ("", Break::Add("child_frame")),
            ],
        ),
        case(
            "foxglove.PointCloud",
            last_json(messages, "/foxglove/spot1/thermal_cloud", any),
            vec![
                ("/point_stride", Break::Remove),
                ("/fields/3/offset", Break::Set(json!(-12))),
                ("/fields/3/type", Break::Set(json!("FLOAT32"))),
                ("", Break::Add("point_step")),
            ],
        ),
        case(
            "foxglove.SceneUpdate",
            last_json(
                messages,
                "/foxglove/spot1/scene/fires",
                non_empty("/entities/0/lines"),
            ),
            vec![
                ("/deletions", Break::Remove),
                ("/entities/0/frame_locked", Break::Remove),
                ("/entities/0/spheres/0/size", Break::Remove),
                ("/entities/0/spheres/0/color/r", Break::Set(json!("1"))),
                ("/entities/0/spheres/0/color/a", Break::Set(json!(1.5))),
                ("/entities/0/lines/0/type", Break::Set(json!(3))),
                (
                    "/entities/0/lines/0/points/0",
                    Break::Set(json!([0.0, 0.0])),
                ),
                ("/entities/0/texts/0/text", Break::Set(json!(7))),
                ("/entities/0/metadata/0/value", Break::Set(json!(1.0))),
                ("/entities/0/spheres/0", Break::Add("radius")),
                ("/entities/0", Break::Add("sphere")),
                ("", Break::Add("entity")),
            ],
        ),
        case(
            "foxglove.SceneUpdate",
            last_json(messages, "/foxglove/spot1/scene/robot", any),
            vec![
                ("/entities/0/arrows/0/shaft_length", Break::Remove),
                ("/entities/0/cubes/0/pose/position", Break::Set(json!(null))),
                ("/entities/0/lifetime/sec", Break::Set(json!(0.5))),
                ("/entities/0/cubes/0", Break::Add("colour")),
            ],
        ),
    ]
}

#[test]
fn our_schemas_refuse_a_broken_message_of_each_type() {
    let messages = read_all(wall_recording());
    for Broken {
        schema,
        message,
        breaks,
    } in broken_messages(&messages)
    {
        let file: serde_json::Value = serde_json::from_slice(&schema_file(schema)).unwrap();
        let v = jsonschema::validator_for(&file).unwrap();
        // The message as recorded passes: it is each broken copy that must fail.
        assert!(v.is_valid(&message), "{schema}: {message}");
        for (pointer, how) in &breaks {
            let bad = broken(&message, pointer, how);
            assert!(
                !v.is_valid(&bad),
                "{schema} accepts the message broken at {pointer:?}"
            );
        }
    }
}

/// Whether the JSON number `v` is `x` as written: serde_json's default float parsing is
/// best-effort (without its `float_roundtrip` feature it may be off by an ulp or two), so a
/// computed value is compared to a few ulps.
fn same_f64(v: &serde_json::Value, x: f64) -> bool {
    v.as_f64()
        .is_some_and(|y| (y - x).abs() <= 4.0 * f64::EPSILON * y.abs().max(x.abs()))
}

#[test]
fn the_foxglove_messages_show_what_the_wire_says() {
    let messages = read_all(wall_recording());
    let json = |m: &Recorded| -> serde_json::Value { serde_json::from_slice(&m.data).unwrap() };
    // Each visualisation message follows the wire message it shows, at the same log time.
    for (i, m) in messages.iter().enumerate() {
        let shown = match m.topic.as_str() {
            "firefield/spot1/field/heat_flux" => "/foxglove/spot1/heat_flux",
            "firefield/spot1/field/occupancy" => "/foxglove/spot1/occupancy",
            _ => continue,
        };
        let grid: Grid = firefield_proto::decode(&m.data).unwrap();
        let f = &messages[i + 1];
        assert_eq!(f.topic, shown);
        assert_eq!(f.log_time_ns, m.log_time_ns);
        let g = json(f);
        assert_eq!(g["frame_id"], "map");
        assert_eq!(g["column_count"], grid.width);
        assert_eq!(g["cell_size"]["x"], grid.resolution_m);
        assert_eq!(g["pose"]["position"]["x"], grid.origin_x_m);
        assert_eq!(g["pose"]["position"]["y"], grid.origin_y_m);
        let stride = g["cell_stride"].as_u64().unwrap();
        assert_eq!(
            g["row_stride"].as_u64(),
            Some(stride * u64::from(grid.width))
        );
        let data = base64::engine::general_purpose::STANDARD
            .decode(g["data"].as_str().unwrap())
            .unwrap();
        assert_eq!(data, grid.data);
        assert_eq!(
            g["timestamp"]["sec"].as_u64().unwrap() * 1_000_000_000
                + g["timestamp"]["nsec"].as_u64().unwrap(),
            grid.stamp_ns
        );
    }
    // The robot's transform is its pose; the fires' rings are at their safe distance.
    let pose = messages
        .iter()
        .position(|m| m.topic == "firefield/spot1/state/pose")
        .unwrap();
    let p: firefield_proto::msg::Pose = firefield_proto::decode(&messages[pose].data).unwrap();
    let tf = messages[pose..]
        .iter()
        .find(|m| m.topic == "/foxglove/spot1/tf")
        .map(json)
        .unwrap();
    assert_eq!(tf["parent_frame_id"], "map");
    assert_eq!(tf["child_frame_id"], "base_link");
    assert!(same_f64(&tf["translation"]["x"], p.x_m), "{tf}");
    assert!((tf["rotation"]["z"].as_f64().unwrap() - (p.yaw_rad / 2.0).sin()).abs() < 1e-12);
    let (fires, scene) = messages
        .iter()
        .zip(&messages[1..])
        .rfind(|(m, _)| m.topic == "firefield/spot1/field/fires")
        .unwrap();
    let fires: firefield_proto::msg::Fires = firefield_proto::decode(&fires.data).unwrap();
    let scene = json(scene);
    let entity = &scene["entities"][0];
    assert_eq!(entity["frame_id"], "map");
    assert!(!fires.fires.is_empty(), "no fire in {fires:?}");
    // A sphere per fire, in order; a ring per fire with a safe distance (a fire without one has
    // no ring, so the rings are matched to the fires in order, skipping those).
    let spheres = entity["spheres"].as_array().unwrap();
    assert_eq!(spheres.len(), fires.fires.len());
    let mut rings = entity["lines"].as_array().unwrap().iter();
    for (fire, sphere) in fires.fires.iter().zip(spheres) {
        assert!(
            same_f64(&sphere["pose"]["position"]["x"], fire.x_m),
            "{sphere}"
        );
        let safe = firefield_core::fire::safe_distance_m(fire.power_w, fires.q_danger_w_m2);
        if !(safe.is_finite() && safe > 0.0) {
            continue;
        }
        let ring = &rings.next().unwrap()["points"][0];
        let r =
            (ring["x"].as_f64().unwrap() - fire.x_m).hypot(ring["y"].as_f64().unwrap() - fire.y_m);
        assert!(
            (r - safe).abs() < 1e-9,
            "fire {}: ring {r} m, safe distance {safe} m",
            fire.id
        );
    }
    assert!(rings.next().is_none(), "a ring without its fire");
}

#[test]
fn a_cut_recording_recovers_up_to_where_it_was_cut() {
    let mcap = wall_recording();
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(mcap).unwrap();
    let total = read_all(mcap).len() as u64;
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    // The cut file reads as far as it goes, then says where it stopped.
    let partial: Vec<_> = firefield_record::messages(&cut).unwrap().collect();
    assert!(partial.last().unwrap().is_err());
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
    assert!(recovered > 0 && recovered < total, "{recovered} of {total}");
    assert_eq!(recovered, partial.len() as u64 - 1);
    assert!(r["stopped_at"].is_string());
    let again = read_all(&fixed);
    assert_eq!(again.len() as u64, recovered);
    // The recovered messages are the original's first ones, byte for byte.
    for (a, b) in again.iter().zip(read_all(mcap)) {
        assert_eq!(
            (&a.topic, a.log_time_ns, &a.data),
            (&b.topic, b.log_time_ns, &b.data)
        );
    }
    // Garbage is refused with one line, never a panic.
    let garbage = dir.path().join("garbage.mcap");
    std::fs::write(&garbage, b"this is not an mcap file at all").unwrap();
    firefield(&["mcap", "recover", path_str(&garbage), path_str(&fixed)])
        .assert_error(1, "not an MCAP file");
    firefield(&["replay", path_str(&garbage), "--max-speed"]).assert_error(1, "garbage.mcap");
    firefield(&["replay", path_str(&dir.path().join("none.mcap"))]).assert_error(1, "none.mcap");
    firefield(&["replay", path_str(mcap), "--speed", "0"]).assert_error(2, "not positive");
    firefield(&["replay", path_str(mcap), "--speed", "2", "--max-speed"])
        .assert_error(2, "cannot be used with");
}

/// The edge's outputs of a recording, as compared bit for bit: on each of `field/occupancy`
/// and `field/heat_flux` the grid's stamp (that of the input it was computed on), geometry and
/// data bytes, on `plan/path` the goal and the
/// poses' f64 bits, each in recorded order; a message equal to the previous one on its key
/// (the field service's periodic republish of an unchanged map) is counted once.
#[derive(Debug, PartialEq)]
struct EdgeOutputs {
    occupancy: Vec<(u64, u32, u32, u64, Vec<u8>)>,
    heat_flux: Vec<(u64, u32, u32, u64, Vec<u8>)>,
    paths: Vec<(String, Vec<[u64; 2]>)>,
}

/// Appends `x` unless it repeats the last element.
fn push<T: PartialEq>(v: &mut Vec<T>, x: T) {
    if v.last() != Some(&x) {
        v.push(x);
    }
}

fn edge_outputs(path: &Path) -> EdgeOutputs {
    let mut out = EdgeOutputs {
        occupancy: Vec::new(),
        heat_flux: Vec::new(),
        paths: Vec::new(),
    };
    // Grids sent as windowed updates count as the full grid they give.
    let mut occupancy = firefield_proto::updates::GridAssembler::default();
    let mut heat_flux = firefield_proto::updates::GridAssembler::default();
    for m in read_all(path) {
        let brief = |g: &Grid| {
            (
                g.stamp_ns,
                g.width,
                g.height,
                g.resolution_m.to_bits(),
                g.data.clone(),
            )
        };
        let full = || -> Grid { firefield_proto::decode(&m.data).unwrap() };
        let update =
            || -> firefield_proto::msg::GridUpdate { firefield_proto::decode(&m.data).unwrap() };
        match m.topic.as_str() {
            "firefield/spot1/field/occupancy" => {
                push(&mut out.occupancy, brief(occupancy.apply_full(full())));
            }
            "firefield/spot1/field/heat_flux" => {
                push(&mut out.heat_flux, brief(heat_flux.apply_full(full())));
            }
            "firefield/spot1/field/occupancy_update" => {
                if let Ok(g) = occupancy.apply_update(&update()) {
                    push(&mut out.occupancy, brief(g));
                }
            }
            "firefield/spot1/field/heat_flux_update" => {
                if let Ok(g) = heat_flux.apply_update(&update()) {
                    push(&mut out.heat_flux, brief(g));
                }
            }
            "firefield/spot1/plan/path" => {
                let p: PlanPath = firefield_proto::decode(&m.data).unwrap();
                let poses = p
                    .poses
                    .iter()
                    .map(|q| [q[0].to_bits(), q[1].to_bits()])
                    .collect();
                push(&mut out.paths, (p.goal_id, poses));
            }
            _ => {}
        }
    }
    out
}

/// Fails unless every output of the live run is one of the re-run's, in the same order, and
/// the live run has most of them; says how many it lacks. The live field publishes grids as
/// state (Zenoh drops a put when the link's queue is full and the next grid supersedes it), so
/// the recorder may miss one, and the live services stop with the mission, before the last
/// inputs recorded reach them.
fn reproduced<T: PartialEq>(what: &str, live: &[T], rerun: &[T], describe: impl Fn(&T) -> String) {
    let list = |v: &[T]| v.iter().map(&describe).collect::<Vec<_>>().join(" ");
    let mut rest = rerun.iter();
    let in_order = live.iter().all(|x| rest.any(|y| y == x));
    assert!(
        in_order && 4 * live.len() >= 3 * rerun.len(),
        "the re-run does not reproduce the live {what}s\n live:   {}\n re-run: {}",
        list(live),
        list(rerun)
    );
    eprintln!(
        "live {what}s: {} of the re-run's {}, all reproduced in order",
        live.len(),
        rerun.len()
    );
}

/// A grid as `stamp mod 10^11 ns:cells that are lethal`.
fn grid_brief(g: &(u64, u32, u32, u64, Vec<u8>)) -> String {
    let lethal = g.4.iter().filter(|&&c| c >= 99).count();
    format!("{}:{lethal}", g.0 % 100_000_000_000)
}

/// The edge's outputs in a recording, by key (`field/occupancy`): the payloads in order.
fn wire_outputs(path: &Path) -> BTreeMap<String, Vec<Vec<u8>>> {
    let mut out: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
    for m in read_all(path) {
        let Some(key) = m.topic.strip_prefix("firefield/spot1/") else {
            continue;
        };
        if key.starts_with("field/") && key != "field/operator_fires"
            || key.starts_with("plan/") && !matches!(key, "plan/goal" | "plan/stop")
        {
            out.entry(key.to_owned()).or_default().push(m.data);
        }
    }
    out
}

/// Fails unless the live payloads of `key` are the re-run's, byte for byte and in order. The
/// recording may lack some of the grids (bulk topics: Zenoh drops a grid's put on a full queue,
/// the next superseding it, and a 10x demo on a loaded machine fills it), each of them one more
/// in the re-run; of every other output it holds them all.
fn byte_identical(key: &str, live: &[Vec<u8>], rerun: &[Vec<u8>]) {
    let mut rest = rerun.iter();
    let position = live.iter().position(|x| !rest.any(|y| y == x));
    assert!(
        position.is_none(),
        "{key}: live payload {} of {} is not the re-run's next ones ({} in the re-run)",
        position.unwrap_or(0),
        live.len(),
        rerun.len()
    );
    let bulk = matches!(
        key,
        "field/occupancy" | "field/heat_flux" | "field/obstacles"
    );
    assert!(
        !live.is_empty() && (bulk || live.len() == rerun.len()),
        "{key}: the recording holds {} of the re-run's {}",
        live.len(),
        rerun.len()
    );
    eprintln!(
        "{key}: {} live payloads, the re-run's {}",
        live.len(),
        rerun.len()
    );
}

fn replay_edge(input: &Path, output: &Path) -> serde_json::Value {
    firefield(&[
        "replay",
        path_str(input),
        "--max-speed",
        "--run-edge",
        "--record",
        path_str(output),
        "--listen",
        "tcp/127.0.0.1:0",
        "--json",
    ])
    .assert_ok()
    .json()
}

#[test]
fn the_edge_rerun_on_a_recording_is_deterministic() {
    let a = wall_recording();
    let dir = tempfile::tempdir().unwrap();
    let (b, b2, c) = (
        dir.path().join("B.mcap"),
        dir.path().join("B2.mcap"),
        dir.path().join("C.mcap"),
    );
    let s = replay_edge(a, &b);
    assert_eq!(s["refused"], 0, "{s}");
    assert!(s["stopped_at"].is_null());
    // The live services' steps are in the recording, and the re-run followed them all.
    assert_eq!(s["followed"]["field"], true, "{s}");
    assert_eq!(s["followed"]["planner"], true, "{s}");
    assert_eq!(s["followed"]["missing_inputs"], 0, "{s}");
    assert_eq!(s["followed"]["steps_lost"], 0, "{s}");
    // Byte for byte what the live edge published (of what the recorder got).
    let (live, rerun) = (wire_outputs(a), wire_outputs(&b));
    for (key, live) in &live {
        byte_identical(key, live, rerun.get(key).map_or(&[][..], Vec::as_slice));
    }
    let merged: u64 = live
        .get("field/steps")
        .into_iter()
        .flatten()
        .map(|p| {
            let step: firefield_proto::msg::Step = firefield_proto::decode(p).unwrap();
            u64::from(step.merged)
        })
        .sum();
    eprintln!("the live field service folded {merged} inputs together when behind");
    replay_edge(a, &b2);
    replay_edge(&b, &c);
    let (out_b, out_b2, out_c) = (edge_outputs(&b), edge_outputs(&b2), edge_outputs(&c));
    // The re-run maps the fire and plans around it.
    assert!(
        out_b.occupancy.len() > 1 && out_b.heat_flux.len() > 1,
        "{s}"
    );
    assert!(!out_b.paths.is_empty());
    let lit = |g: &(u64, u32, u32, u64, Vec<u8>)| {
        g.4.chunks_exact(4)
            .any(|q| f32::from_le_bytes([q[0], q[1], q[2], q[3]]) > 100.0)
    };
    assert!(out_b.heat_flux.iter().any(lit));
    // The same inputs give the same outputs, bit for bit: twice on the live recording, and on
    // the replay's own recording (its inputs are the live ones, re-recorded).
    assert_eq!(out_b, out_b2);
    assert_eq!(out_b, out_c);
    // And what the live mission gave: the live services take their inputs in the order of their
    // stamps, as the re-run does, so every live grid and path is the re-run's, bit for bit.
    let out_a = edge_outputs(a);
    reproduced(
        "occupancy grid",
        &out_a.occupancy,
        &out_b.occupancy,
        grid_brief,
    );
    reproduced(
        "heat flux grid",
        &out_a.heat_flux,
        &out_b.heat_flux,
        grid_brief,
    );
    reproduced("path", &out_a.paths, &out_b.paths, |(_, poses)| {
        format!("{}", poses.len())
    });
    // Every recorded input is replayed, in recorded order, with its log time.
    let inputs = |p: &Path| -> Vec<(String, u64, Vec<u8>)> {
        read_all(p)
            .into_iter()
            .filter(|m| {
                m.topic.starts_with("firefield/")
                    && ![
                        "field/occupancy",
                        "field/heat_flux",
                        "field/obstacles",
                        "field/occupancy_update",
                        "field/heat_flux_update",
                        "field/obstacles_update",
                        "field/fires",
                        "plan/path",
                        "plan/status",
                        "field/steps",
                        "plan/steps",
                    ]
                    .iter()
                    .any(|k| m.topic.ends_with(k))
            })
            .map(|m| (m.topic, m.log_time_ns, m.data))
            .collect()
    };
    assert_eq!(inputs(a), inputs(&b));
}

#[test]
fn replay_publishes_the_recorded_inputs_with_their_timing() {
    let a = wall_recording();
    let recorded: Vec<Recorded> = read_all(a)
        .into_iter()
        .filter(|m| m.topic == "firefield/spot1/state/pose")
        .collect();
    let span_s = (recorded.last().unwrap().log_time_ns - recorded[0].log_time_ns) as f64 * 1e-9;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .unwrap();
    runtime.block_on(async {
        let robot = firefield_proto::RobotId::new("spot1").unwrap();
        let bus = firefield_bus::Bus::open(&firefield_bus::BusConfig::loopback_test(robot))
            .await
            .unwrap();
        let endpoint = bus.locators().await[0].clone();
        let (tx, mut rx) = tokio::sync::mpsc::channel::<(String, Vec<u8>)>(4096);
        let _sub = bus
            .session()
            .declare_subscriber("firefield/spot1/**")
            .callback(move |s| {
                let _ = tx.try_send((
                    s.key_expr().as_str().to_owned(),
                    s.payload().to_bytes().into_owned(),
                ));
            })
            .await
            .unwrap();
        let speed = 8.0;
        let started = std::time::Instant::now();
        let run = tokio::task::spawn_blocking(move || {
            firefield(&[
                "replay",
                path_str(wall_recording()),
                "--speed",
                &speed.to_string(),
                "--connect",
                &endpoint,
                "--listen",
                "tcp/127.0.0.1:0",
                "--json",
            ])
        });
        let run = tokio::time::timeout(Duration::from_secs(120), run)
            .await
            .unwrap()
            .unwrap();
        let elapsed_s = started.elapsed().as_secs_f64();
        run.assert_ok();
        // The original timing, scaled: no faster than the recording at 8×.
        assert!(
            elapsed_s >= span_s / speed,
            "{elapsed_s} s for {span_s} s at {speed}×"
        );
        let mut poses = Vec::new();
        let mut outputs = 0;
        while let Ok(Some((key, payload))) =
            tokio::time::timeout(Duration::from_secs(2), rx.recv()).await
        {
            match key.as_str() {
                "firefield/spot1/state/pose" => poses.push(payload),
                "firefield/spot1/field/occupancy" | "firefield/spot1/plan/path" => outputs += 1,
                _ => {}
            }
        }
        // Every recorded pose, byte for byte and in order; none of the edge's outputs.
        let expected: Vec<&Vec<u8>> = recorded.iter().map(|m| &m.data).collect();
        let first_difference = poses.iter().zip(&expected).position(|(p, e)| p != *e);
        assert!(
            poses.iter().collect::<Vec<_>>() == expected,
            "{} poses received of {} recorded, first difference at {first_difference:?}",
            poses.len(),
            expected.len()
        );
        assert_eq!(outputs, 0);
        bus.close().await;
    });
}
