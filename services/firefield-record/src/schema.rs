//! A JSON Schema (draft 2020-12) of each proto payload, written into the MCAP file so that a
//! viewer can show the CBOR messages field by field. Byte strings (bulk arrays) are described
//! as base64 strings, the convention of JSON-based MCAP tools.

use firefield_proto::keys::{self, Topic};
use serde_json::{Value, json};

/// Schema encoding of every schema this crate writes.
pub const SCHEMA_ENCODING: &str = "jsonschema";

/// Message encoding of every channel this crate writes: the exact CBOR wire bytes.
pub const MESSAGE_ENCODING: &str = "cbor";

/// The payload type name and its JSON Schema for a concrete key, if the key is a known topic.
#[must_use]
pub fn for_key(key: &str) -> Option<(&'static str, Vec<u8>)> {
    // The fleet's map carries the payload of each robot's view of it.
    let topic = if key == keys::fleet_fires() {
        Topic::FleetFires
    } else {
        keys::parse(key)?.topic()?
    };
    Some((topic.payload(), for_topic(topic).to_string().into_bytes()))
}

/// The JSON Schema of the payload of `topic`.
#[must_use]
pub fn for_topic(topic: Topic) -> Value {
    let name = topic.payload();
    let mut all = vec![
        ("stamp_ns", uint()),
        ("frame_id", string()),
        ("robot_id", string()),
    ];
    all.extend(fields(name));
    let mut schema = object(&all);
    // Fields a message may leave out: described, not required.
    for (field, value) in optional_fields(name) {
        if let Some(Value::Object(properties)) = schema.get_mut("properties") {
            properties.insert(field.to_owned(), value);
        }
    }
    if let Value::Object(map) = &mut schema {
        map.insert(
            "$schema".to_owned(),
            json!("https://json-schema.org/draft/2020-12/schema"),
        );
        map.insert("title".to_owned(), json!(format!("firefield.{name}")));
        map.insert(
            "description".to_owned(),
            json!(format!(
                "firefield {name} on firefield/{{robot_id}}/{topic}, a CBOR map (firefield docs/protocol.md)"
            )),
        );
    }
    schema
}

/// The fields of the payload type `name` after the header.
fn fields(name: &str) -> Vec<(&'static str, Value)> {
    match name {
        "Pose" | "ThermalImage" | "DepthImage" | "PointCloud" => sensor_fields(name),
        "HotClusters" | "Grid" | "GridUpdate" | "Fires" | "OperatorFire" | "FieldConfig"
        | "FleetFires" => field_fields(name),
        _ => plan_fields(name),
    }
}

/// The fields of the payload type `name` that a message may leave out.
fn optional_fields(name: &str) -> Vec<(&'static str, Value)> {
    match name {
        "PointCloud" => vec![("sensor_origin_m", vec_n(3))],
        "Step" => vec![("grid_heard_ns", uint())],
        _ => Vec::new(),
    }
}

fn sensor_fields(name: &str) -> Vec<(&'static str, Value)> {
    match name {
        "Pose" => vec![
            ("x_m", number()),
            ("y_m", number()),
            ("z_m", number()),
            ("yaw_rad", number()),
        ],
        "ThermalImage" => vec![
            ("width", uint()),
            ("height", uint()),
            ("encoding", one_of(&["kelvin_f32", "counts_u16"])),
            ("scale_k_per_count", number()),
            ("data", bytes()),
            ("intrinsics", intrinsics()),
            ("robot_from_thermal", transform()),
            ("map_from_robot", transform()),
        ],
        "DepthImage" => vec![
            ("width", uint()),
            ("height", uint()),
            ("depth_scale_m", number()),
            ("data", bytes()),
            ("intrinsics", intrinsics()),
            ("thermal_from_depth", transform()),
            ("robot_from_depth", transform()),
            ("map_from_robot", transform()),
        ],
        "PointCloud" => vec![
            ("n_points", uint()),
            ("has_temperature", json!({"type": "boolean"})),
            ("data", bytes()),
        ],
        _ => Vec::new(),
    }
}

fn field_fields(name: &str) -> Vec<(&'static str, Value)> {
    match name {
        "HotClusters" => vec![
            (
                "clusters",
                array(&object(&[
                    ("id", uint()),
                    ("n_points", uint()),
                    ("centroid", vec_n(3)),
                    ("min", vec_n(3)),
                    ("max", vec_n(3)),
                    ("max_temperature_k", number()),
                ])),
            ),
            ("fire", json!({"type": ["integer", "null"], "minimum": 0})),
            ("n_hot", uint()),
            ("view", json!({"type": ["object", "null"]})),
        ],
        "Grid" => vec![
            ("width", uint()),
            ("height", uint()),
            ("resolution_m", number()),
            ("origin_x_m", number()),
            ("origin_y_m", number()),
            ("encoding", one_of(&["occupancy_u8", "f32_le"])),
            ("data", bytes()),
        ],
        "GridUpdate" => vec![
            ("width", uint()),
            ("height", uint()),
            ("resolution_m", number()),
            ("origin_x_m", number()),
            ("origin_y_m", number()),
            ("encoding", one_of(&["occupancy_u8", "f32_le"])),
            ("base_stamp_ns", uint()),
            ("col", uint()),
            ("row", uint()),
            ("window_width", uint()),
            ("window_height", uint()),
            ("data", bytes()),
        ],
        "Fires" => vec![
            (
                "fires",
                array(&object(&[
                    ("id", uint()),
                    ("x_m", number()),
                    ("y_m", number()),
                    ("radius_m", number()),
                    ("power_w", number()),
                    ("source", one_of(&["observed", "operator"])),
                    ("last_seen_ns", uint()),
                ])),
            ),
            ("caution", number()),
            ("q_danger_w_m2", number()),
        ],
        "FleetFires" => vec![(
            "fires",
            array(&object(&[
                ("id", uint()),
                ("x_m", number()),
                ("y_m", number()),
                ("radius_m", number()),
                ("power_w", number()),
                ("source", one_of(&["observed", "operator"])),
                ("robot_id", string()),
                ("fire_id", uint()),
                ("last_seen_ns", uint()),
                ("seen_by", array(&string())),
            ])),
        )],
        "OperatorFire" => vec![("action", json!({"type": "object"}))],
        "FieldConfig" => vec![
            ("caution", number()),
            ("beta", number()),
            ("h_robot_m", number()),
            ("robot_radius_m", number()),
        ],
        _ => Vec::new(),
    }
}

fn plan_fields(name: &str) -> Vec<(&'static str, Value)> {
    match name {
        "Goal" => vec![("goal_id", string()), ("x_m", number()), ("y_m", number())],
        "Path" => vec![
            ("goal_id", string()),
            ("poses", array(&vec_n(2))),
            ("length_m", number()),
            ("cost", number()),
            ("max_heat_flux_w_m2", number()),
            ("heat_dose_j_m2", number()),
        ],
        "Status" => vec![
            ("goal_id", string()),
            (
                "state",
                one_of(&[
                    "planning",
                    "following",
                    "reached",
                    "no_path",
                    "goal_in_hazard",
                    "start_in_hazard",
                    "cancelled",
                    "stopped",
                    "link_lost",
                ]),
            ),
            ("message", string()),
        ],
        "Stop" => vec![("reason", string()), ("goal_id", string())],
        "Step" => vec![(
            "inputs",
            array(&object(&[("topic", string()), ("stamp_ns", uint())])),
        )],
        _ => Vec::new(),
    }
}

fn object(fields: &[(&str, Value)]) -> Value {
    let properties: serde_json::Map<String, Value> = fields
        .iter()
        .map(|(name, value)| ((*name).to_owned(), value.clone()))
        .collect();
    let required: Vec<&str> = fields.iter().map(|(name, _)| *name).collect();
    json!({"type": "object", "properties": properties, "required": required})
}

fn number() -> Value {
    json!({"type": "number"})
}

fn uint() -> Value {
    json!({"type": "integer", "minimum": 0})
}

fn string() -> Value {
    json!({"type": "string"})
}

fn bytes() -> Value {
    json!({"type": "string", "contentEncoding": "base64"})
}

fn one_of(values: &[&str]) -> Value {
    json!({"type": "string", "enum": values})
}

fn array(items: &Value) -> Value {
    json!({"type": "array", "items": items})
}

fn vec_n(n: usize) -> Value {
    json!({"type": "array", "items": number(), "minItems": n, "maxItems": n})
}

fn transform() -> Value {
    object(&[("translation_m", vec_n(3)), ("rotation_xyzw", vec_n(4))])
}

fn intrinsics() -> Value {
    object(&[
        ("fx", number()),
        ("fy", number()),
        ("cx", number()),
        ("cy", number()),
        ("distortion", vec_n(5)),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_topic_has_a_schema_with_the_header_fields() {
        for topic in Topic::ALL {
            let schema = for_topic(topic);
            let required = schema["required"].as_array().unwrap();
            for field in ["stamp_ns", "frame_id", "robot_id"] {
                assert!(required.iter().any(|r| r == field), "{topic}: {field}");
            }
            assert!(
                required.len() > 3,
                "{topic} has no fields beyond the header"
            );
        }
    }

    #[test]
    fn a_lidar_scan_may_give_its_sensor_origin() {
        let schema = for_topic(Topic::Lidar);
        assert_eq!(schema["properties"]["sensor_origin_m"]["minItems"], 3);
        let required = schema["required"].as_array().unwrap();
        assert!(!required.iter().any(|r| r == "sensor_origin_m"));
    }

    #[test]
    fn keys_map_to_their_payload() {
        let (name, data) = for_key("firefield/spot1/field/heat_flux").unwrap();
        assert_eq!(name, "Grid");
        let schema: Value = serde_json::from_slice(&data).unwrap();
        assert_eq!(schema["properties"]["encoding"]["enum"][1], "f32_le");
        assert!(for_key("firefield/spot1/misc/thing").is_none());
        let (name, _) = for_key("firefield/fleet/fires").unwrap();
        assert_eq!(name, "FleetFires");
        let (name, data) = for_key("firefield/spot1/field/occupancy_update").unwrap();
        assert_eq!(name, "GridUpdate");
        let schema: Value = serde_json::from_slice(&data).unwrap();
        assert!(
            schema["required"]
                .as_array()
                .unwrap()
                .iter()
                .any(|r| r == "base_stamp_ns")
        );
    }
}
