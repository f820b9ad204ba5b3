//! The bytes on the bus, read with a generic CBOR decoder, as a tool in another language
//! would: keys, value types, enum spellings (docs/protocol.md).

use ciborium::Value;
use firefield_proto::msg::{Goal, Grid, OperatorFire, OperatorFireAction, ThermalImage};
use firefield_proto::{ProtoError, decode, encode};
use serde::Serialize;

use crate::samples;

fn value_of<T: Serialize>(msg: &T) -> Value {
    let bytes = encode(msg).unwrap();
    ciborium::from_reader(bytes.as_slice()).unwrap()
}

fn entries(v: &Value) -> &[(Value, Value)] {
    match v {
        Value::Map(entries) => entries,
        other => panic!("expected a CBOR map, got {other:?}"),
    }
}

fn keys(v: &Value) -> Vec<String> {
    let mut keys: Vec<String> = entries(v)
        .iter()
        .map(|(k, _)| match k {
            Value::Text(t) => t.clone(),
            other => panic!("non-text key {other:?}"),
        })
        .collect();
    keys.sort();
    keys
}

fn field<'a>(v: &'a Value, name: &str) -> &'a Value {
    entries(v)
        .iter()
        .find(|(k, _)| k.as_text() == Some(name))
        .map_or_else(|| panic!("no key {name}"), |(_, v)| v)
}

fn assert_keys(v: &Value, expected: &[&str]) {
    let mut expected: Vec<String> = expected.iter().map(|s| (*s).to_owned()).collect();
    expected.extend(["stamp_ns", "frame_id", "robot_id"].map(String::from));
    expected.sort();
    assert_eq!(keys(v), expected);
    assert!(field(v, "stamp_ns").is_integer());
    assert!(field(v, "frame_id").is_text());
    assert_eq!(field(v, "robot_id").as_text(), Some("spot1"));
}

fn assert_float_array(v: &Value, len: usize) {
    let items = v
        .as_array()
        .unwrap_or_else(|| panic!("expected an array, got {v:?}"));
    assert_eq!(items.len(), len);
    assert!(items.iter().all(Value::is_float), "{v:?}");
}

#[test]
fn pose_keys() {
    let v = value_of(&samples::pose());
    assert_keys(&v, &["x_m", "y_m", "z_m", "yaw_rad"]);
    assert_eq!(
        field(&v, "stamp_ns"),
        &Value::Integer(samples::STAMP_NS.into())
    );
    assert!(field(&v, "yaw_rad").is_float());
}

#[test]
fn maps_have_definite_lengths() {
    // 0xA7: a map of 7 pairs with its length in the header (no indefinite-length maps, which
    // some decoders do not support).
    assert_eq!(encode(&samples::pose()).unwrap()[0], 0xA7);
}

#[test]
fn hot_clusters_keys() {
    let v = value_of(&samples::hot_clusters());
    assert_keys(&v, &["clusters", "fire", "n_hot", "view"]);
    assert_eq!(field(&v, "fire"), &Value::Integer(0.into()));
    let cluster = &field(&v, "clusters").as_array().unwrap()[0];
    let mut cluster_keys = keys(cluster);
    cluster_keys.sort();
    assert_eq!(
        cluster_keys,
        [
            "centroid",
            "id",
            "max",
            "max_temperature_k",
            "min",
            "n_points"
        ]
    );
    assert_float_array(field(cluster, "centroid"), 3);
    assert_float_array(field(cluster, "min"), 3);
    assert_float_array(field(cluster, "max"), 3);
    let view = field(&v, "view");
    assert_eq!(
        keys(view),
        [
            "height",
            "intrinsics",
            "map_from_thermal",
            "max_range_m",
            "width"
        ]
    );
    let t = field(view, "map_from_thermal");
    assert_eq!(keys(t), ["rotation_xyzw", "translation_m"]);
    assert_float_array(field(t, "rotation_xyzw"), 4);
    assert_eq!(
        keys(field(view, "intrinsics")),
        ["cx", "cy", "distortion", "fx", "fy"]
    );

    let mut none = samples::hot_clusters();
    none.fire = None;
    none.view = None;
    let v = value_of(&none);
    assert_eq!(
        field(&v, "fire"),
        &Value::Null,
        "no fire is null, not absent"
    );
    assert_eq!(field(&v, "view"), &Value::Null);
}

#[test]
fn fires_keys_and_source_spelling() {
    let v = value_of(&samples::fires());
    assert_keys(&v, &["fires", "caution", "q_danger_w_m2"]);
    let fires = field(&v, "fires").as_array().unwrap();
    assert_eq!(
        keys(&fires[0]),
        [
            "id",
            "last_seen_ns",
            "power_w",
            "radius_m",
            "source",
            "x_m",
            "y_m"
        ]
    );
    assert_eq!(field(&fires[0], "source").as_text(), Some("observed"));
    assert_eq!(field(&fires[1], "source").as_text(), Some("operator"));
}

#[test]
fn operator_fire_is_one_flat_map() {
    let add = value_of(&samples::operator_add());
    assert_keys(&add, &["action", "fire_id", "x_m", "y_m", "power_w"]);
    assert_eq!(field(&add, "action").as_text(), Some("add"));
    assert_eq!(field(&add, "fire_id"), &Value::Null);
    assert!(field(&add, "power_w").is_float());
    let clear = value_of(&samples::operator_clear());
    assert_keys(&clear, &["action", "fire_id", "x_m", "y_m", "power_w"]);
    assert_eq!(field(&clear, "action").as_text(), Some("clear"));
    assert_eq!(field(&clear, "fire_id"), &Value::Integer(7.into()));
    assert_eq!(field(&clear, "x_m"), &Value::Null);
}

#[test]
fn grid_keys_and_data_is_a_byte_string() {
    for (grid, encoding, len) in [
        (samples::occupancy(), "occupancy_u8", 12),
        (samples::heat_flux(), "f32_le", 48),
    ] {
        let v = value_of(&grid);
        assert_keys(
            &v,
            &[
                "width",
                "height",
                "resolution_m",
                "origin_x_m",
                "origin_y_m",
                "encoding",
                "data",
            ],
        );
        assert_eq!(field(&v, "encoding").as_text(), Some(encoding));
        let data = field(&v, "data");
        assert!(
            matches!(data, Value::Bytes(b) if b.len() == len),
            "data must be a CBOR byte string, got {data:?}"
        );
        assert_eq!(field(&v, "width"), &Value::Integer(4.into()));
        assert_eq!(field(&v, "height"), &Value::Integer(3.into()));
    }
}

#[test]
fn grid_update_keys_and_data_is_a_byte_string() {
    for (update, encoding, len) in [
        (samples::occupancy_update(), "occupancy_u8", 2),
        (samples::heat_flux_update(), "f32_le", 4),
    ] {
        let v = value_of(&update);
        assert_keys(
            &v,
            &[
                "width",
                "height",
                "resolution_m",
                "origin_x_m",
                "origin_y_m",
                "encoding",
                "base_stamp_ns",
                "col",
                "row",
                "window_width",
                "window_height",
                "data",
            ],
        );
        assert_eq!(field(&v, "encoding").as_text(), Some(encoding));
        let data = field(&v, "data");
        assert!(
            matches!(data, Value::Bytes(b) if b.len() == len),
            "data must be a CBOR byte string, got {data:?}"
        );
        assert_eq!(
            field(&v, "base_stamp_ns"),
            &Value::Integer((samples::STAMP_NS - 1_000_000_000).into())
        );
    }
}

#[test]
fn plan_keys_and_state_spelling() {
    let v = value_of(&samples::goal());
    assert_keys(&v, &["goal_id", "x_m", "y_m"]);
    assert_eq!(field(&v, "goal_id").as_text(), Some("g-42"));

    let v = value_of(&samples::path());
    assert_keys(
        &v,
        &[
            "goal_id",
            "poses",
            "length_m",
            "cost",
            "max_heat_flux_w_m2",
            "heat_dose_j_m2",
        ],
    );
    let poses = field(&v, "poses").as_array().unwrap();
    assert_eq!(poses.len(), 3);
    for pose in poses {
        assert_float_array(pose, 2);
    }

    let v = value_of(&samples::status());
    assert_keys(&v, &["goal_id", "state", "message"]);
    assert_eq!(field(&v, "state").as_text(), Some("goal_in_hazard"));
    let spellings: Vec<String> = firefield_proto::msg::PlanState::ALL
        .iter()
        .map(|s| {
            let mut msg = samples::status();
            msg.state = *s;
            field(&value_of(&msg), "state")
                .as_text()
                .unwrap()
                .to_owned()
        })
        .collect();
    assert_eq!(
        spellings,
        [
            "planning",
            "following",
            "reached",
            "no_path",
            "goal_in_hazard",
            "start_in_hazard",
            "cancelled",
            "stopped",
            "link_lost"
        ]
    );

    let v = value_of(&samples::field_config());
    assert_keys(&v, &["caution", "beta", "h_robot_m", "robot_radius_m"]);
    let v = value_of(&samples::stop());
    assert_keys(&v, &["reason", "goal_id"]);
}

/// A stop written before `goal_id` existed (or by a tool that leaves it out) is a stop.
#[test]
fn a_stop_without_goal_id_is_a_stop() {
    let map = Value::Map(vec![
        (Value::Text("stamp_ns".into()), Value::Integer(5.into())),
        (Value::Text("frame_id".into()), Value::Text(String::new())),
        (Value::Text("robot_id".into()), Value::Text("spot1".into())),
        (Value::Text("reason".into()), Value::Text("halt".into())),
    ]);
    let mut bytes = Vec::new();
    ciborium::into_writer(&map, &mut bytes).unwrap();
    let stop: firefield_proto::msg::Stop = decode(&bytes).unwrap();
    assert!(stop.is_stop());
    assert_eq!(stop.reason, "halt");
    let mut cancel = samples::stop();
    cancel.goal_id = "g7".into();
    assert!(!cancel.is_stop());
}

#[test]
fn sensor_keys_and_bulk_byte_strings() {
    let v = value_of(&samples::thermal_counts());
    assert_keys(
        &v,
        &[
            "width",
            "height",
            "encoding",
            "scale_k_per_count",
            "data",
            "intrinsics",
            "robot_from_thermal",
            "map_from_robot",
        ],
    );
    assert_eq!(field(&v, "encoding").as_text(), Some("counts_u16"));
    assert!(field(&v, "data").is_bytes());
    assert_float_array(field(field(&v, "intrinsics"), "distortion"), 5);
    assert_eq!(
        field(&value_of(&samples::thermal_kelvin()), "encoding").as_text(),
        Some("kelvin_f32")
    );

    let v = value_of(&samples::depth());
    assert_keys(
        &v,
        &[
            "width",
            "height",
            "depth_scale_m",
            "data",
            "intrinsics",
            "thermal_from_depth",
            "robot_from_depth",
            "map_from_robot",
        ],
    );
    assert!(field(&v, "data").is_bytes());

    let v = value_of(&samples::thermal_cloud());
    assert_keys(&v, &["n_points", "has_temperature", "data"]);
    assert_eq!(field(&v, "has_temperature"), &Value::Bool(true));
    assert!(matches!(field(&v, "data"), Value::Bytes(b) if b.len() == 32));
}

/// Re-encodes a generic map, as a foreign client would write it.
fn encode_value(v: &Value) -> Vec<u8> {
    let mut bytes = Vec::new();
    ciborium::into_writer(v, &mut bytes).unwrap();
    bytes
}

fn text(s: &str) -> Value {
    Value::Text(s.to_owned())
}

fn header_entries() -> Vec<(Value, Value)> {
    vec![
        (text("stamp_ns"), Value::Integer(5.into())),
        (text("frame_id"), text("map")),
        (text("robot_id"), text("spot1")),
    ]
}

#[test]
fn integers_are_accepted_where_floats_are_expected() {
    // cbor2, cbor-x and friends write 8.0 as the integer 8.
    let mut entries = header_entries();
    entries.extend([
        (text("goal_id"), text("g")),
        (text("x_m"), Value::Integer(8.into())),
        (text("y_m"), Value::Integer((-3).into())),
    ]);
    let goal: Goal = decode(&encode_value(&Value::Map(entries))).unwrap();
    assert_eq!((goal.x_m, goal.y_m), (8.0, -3.0));
}

#[test]
fn unknown_keys_are_ignored_and_key_order_is_free() {
    let mut entries = header_entries();
    entries.reverse();
    entries.extend([
        (text("y_m"), Value::Float(1.5)),
        (text("future_field"), Value::Array(vec![Value::Map(vec![])])),
        (text("goal_id"), text("g")),
        (text("x_m"), Value::Float(2.5)),
    ]);
    let goal: Goal = decode(&encode_value(&Value::Map(entries))).unwrap();
    assert_eq!((goal.x_m, goal.y_m, goal.goal_id.as_str()), (2.5, 1.5, "g"));
}

#[test]
fn a_foreign_operator_clear_needs_only_the_id() {
    let mut entries = header_entries();
    entries.extend([
        (text("action"), text("clear")),
        (text("fire_id"), Value::Integer(3.into())),
    ]);
    let msg: OperatorFire = decode(&encode_value(&Value::Map(entries))).unwrap();
    assert_eq!(msg.action, OperatorFireAction::Clear { fire_id: 3 });

    let mut entries = header_entries();
    entries.push((text("action"), text("clear")));
    let err = decode::<OperatorFire>(&encode_value(&Value::Map(entries))).unwrap_err();
    assert!(err.to_string().contains("requires fire_id"), "{err}");

    let mut entries = header_entries();
    entries.extend([
        (text("action"), text("add")),
        (text("x_m"), Value::Integer(1.into())),
        (text("y_m"), Value::Float(2.0)),
    ]);
    let err = decode::<OperatorFire>(&encode_value(&Value::Map(entries))).unwrap_err();
    assert!(err.to_string().contains("power_w"), "{err}");

    let mut entries = header_entries();
    entries.push((text("action"), text("ignite")));
    assert!(decode::<OperatorFire>(&encode_value(&Value::Map(entries))).is_err());
}

#[test]
fn a_grid_written_with_an_array_of_numbers_still_decodes() {
    // Some clients cannot write byte strings; accepting an array costs nothing.
    let v = value_of(&samples::occupancy());
    let entries: Vec<(Value, Value)> = entries(&v)
        .iter()
        .map(|(k, v)| match (k.as_text(), v) {
            (Some("data"), Value::Bytes(b)) => (
                k.clone(),
                Value::Array(b.iter().map(|&x| Value::Integer(x.into())).collect()),
            ),
            _ => (k.clone(), v.clone()),
        })
        .collect();
    let grid: Grid = decode(&encode_value(&Value::Map(entries))).unwrap();
    assert_eq!(grid, samples::occupancy());
}

#[test]
fn thermal_scale_defaults_to_decikelvin() {
    let v = value_of(&samples::thermal_counts());
    let entries: Vec<(Value, Value)> = entries(&v)
        .iter()
        .filter(|(k, _)| k.as_text() != Some("scale_k_per_count"))
        .cloned()
        .collect();
    let image: ThermalImage = decode(&encode_value(&Value::Map(entries))).unwrap();
    assert_eq!(image.scale_k_per_count, 0.1);
}

#[test]
fn trailing_bytes_and_truncation_are_refused() {
    let mut bytes = encode(&samples::goal()).unwrap();
    bytes.push(0x00);
    assert_eq!(
        decode::<Goal>(&bytes).unwrap_err(),
        ProtoError::TrailingBytes(1)
    );
    bytes.truncate(bytes.len() - 3);
    assert!(matches!(decode::<Goal>(&bytes), Err(ProtoError::Decode(_))));
    assert!(matches!(decode::<Goal>(&[]), Err(ProtoError::Decode(_))));
}

#[test]
fn another_message_type_is_refused() {
    let bytes = encode(&samples::pose()).unwrap();
    let err = decode::<Goal>(&bytes).unwrap_err();
    assert!(matches!(err, ProtoError::Decode(_)), "{err}");
    assert!(err.to_string().contains("goal_id"), "{err}");
}
