use super::*;
use firefield_proto::RobotId;
use firefield_proto::msg::Header;

fn header() -> Header {
    Header::map(1_700_000_001_250_000_000, &RobotId::new("spot1").unwrap())
}

const ALL: [Schema; 4] = [
    Schema::Grid,
    Schema::SceneUpdate,
    Schema::PointCloud,
    Schema::FrameTransform,
];

#[test]
fn each_schema_is_titled_by_its_foxglove_type() {
    for s in ALL {
        let v: Value = serde_json::from_str(s.json_schema()).unwrap();
        assert_eq!(v["title"], s.name());
        assert_eq!(v["$schema"], "https://json-schema.org/draft/2020-12/schema");
    }
}

/// What Foxglove's JSON Schema reader needs of an object schema, and what we promise on
/// top (strict objects); the problems found are pushed onto `errors`, each with its path.
fn check_object(schema: &Value, path: &str, errors: &mut Vec<String>) {
    if schema["type"] != "object" {
        errors.push(format!("{path}: not \"type\": \"object\""));
    }
    let Some(properties) = schema["properties"].as_object() else {
        errors.push(format!("{path}: no properties"));
        return;
    };
    if schema["additionalProperties"] != false {
        errors.push(format!("{path}: unknown fields allowed"));
    }
    let mut required: Vec<&str> = schema["required"]
        .as_array()
        .map(|r| r.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default();
    required.sort_unstable();
    let mut names: Vec<&str> = properties.keys().map(String::as_str).collect();
    names.sort_unstable();
    if required != names {
        errors.push(format!("{path}: required {required:?}, fields {names:?}"));
    }
    for (name, field) in properties {
        check_field(field, &format!("{path}.{name}"), errors);
    }
}

fn check_field(field: &Value, path: &str, errors: &mut Vec<String>) {
    if field.get("$ref").is_some() {
        errors.push(format!("{path}: $ref (Foxglove does not follow it)"));
    }
    if let Some(alternatives) = field["oneOf"].as_array() {
        // An enum: Foxglove names each value by its title.
        let named_numbers = alternatives
            .iter()
            .all(|a| a["const"].is_u64() && a["title"].is_string());
        if !named_numbers || field["type"] != "integer" {
            errors.push(format!("{path}: an enum must be titled integer constants"));
        }
        return;
    }
    match field["type"].as_str() {
        Some("boolean" | "number" | "integer") => {}
        Some("string") => {
            if field.get("contentEncoding").is_some_and(|e| e != "base64") {
                errors.push(format!("{path}: contentEncoding other than base64"));
            }
        }
        Some("object") => check_object(field, path, errors),
        Some("array") => {
            let items = &field["items"];
            if items.get("contentEncoding").is_some() {
                errors.push(format!("{path}[]: contentEncoding in an array"));
            }
            check_field(items, &format!("{path}[]"), errors);
        }
        other => errors.push(format!("{path}: type {other:?}")),
    }
}

#[test]
fn foxglove_can_read_the_schemas_and_they_are_strict() {
    for s in ALL {
        let v: Value = serde_json::from_str(s.json_schema()).unwrap();
        let mut errors = Vec::new();
        check_object(&v, s.name(), &mut errors);
        assert!(errors.is_empty(), "{errors:#?}");
    }
    // The check can fail: a reference, an untyped field and a loose object are caught.
    let mut errors = Vec::new();
    check_object(
        &json!({"type": "object", "properties": {
            "a": {"$ref": "#/$defs/a"},
            "b": {"description": "no type"},
            "c": {"type": "object", "properties": {}},
        }, "required": ["a", "b", "c"], "additionalProperties": false}),
        "t",
        &mut errors,
    );
    for field in ["t.a: $ref", "t.b: type", "t.c: unknown fields"] {
        assert!(
            errors.iter().any(|e| e.starts_with(field)),
            "{field}: {errors:#?}"
        );
    }
}

#[test]
fn the_numeric_types_are_foxglove_s() {
    let v: Value = serde_json::from_str(GRID_SCHEMA).unwrap();
    let values: Vec<(&str, u64)> =
        v["properties"]["fields"]["items"]["properties"]["type"]["oneOf"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| (a["title"].as_str().unwrap(), a["const"].as_u64().unwrap()))
            .collect();
    assert_eq!(
        values,
        [
            ("UNKNOWN", 0),
            ("UINT8", 1),
            ("INT8", 2),
            ("UINT16", 3),
            ("INT16", 4),
            ("UINT32", 5),
            ("INT32", 6),
            ("FLOAT32", 7),
            ("FLOAT64", 8),
        ]
    );
    // A point cloud packs its points with the same field description.
    let cloud: Value = serde_json::from_str(POINT_CLOUD_SCHEMA).unwrap();
    assert_eq!(
        cloud["properties"]["fields"]["items"],
        v["properties"]["fields"]["items"]
    );
    assert!(values.contains(&("UINT8", u64::from(UINT8))));
    assert!(values.contains(&("FLOAT32", u64::from(FLOAT32))));
}

#[test]
fn a_heat_flux_grid_keeps_its_geometry_and_bytes() {
    let spec = firefield_proto::msg::GridSpec {
        width: 3,
        height: 2,
        resolution_m: 0.1,
        origin_x_m: -10.0,
        origin_y_m: -5.0,
    };
    let g = Grid::heat_flux_from_f32(header(), spec, &[0.0, 1.0, 2.0, 3.0, 4.0, 5.5]).unwrap();
    let payload = firefield_proto::encode(&g).unwrap();
    let d = derive("firefield/spot1/field/heat_flux", &payload);
    assert_eq!(d.len(), 1);
    assert_eq!(d[0].topic, "/foxglove/spot1/heat_flux");
    let m = &d[0].message;
    assert_eq!(
        m["timestamp"],
        json!({"sec": 1_700_000_001_u64, "nsec": 250_000_000})
    );
    assert_eq!(m["pose"]["position"]["x"], -10.0);
    assert_eq!(m["column_count"], 3);
    assert_eq!(m["row_stride"], 12);
    assert_eq!(m["fields"][0]["type"], FLOAT32);
    let data = base64::engine::general_purpose::STANDARD
        .decode(m["data"].as_str().unwrap())
        .unwrap();
    assert_eq!(data, g.data);
}

#[test]
fn unknown_keys_and_garbage_give_nothing() {
    assert!(derive("firefield/spot1/field/heat_flux", b"\xff\x00garbage").is_empty());
    assert!(derive("firefield/spot1/misc/thing", b"").is_empty());
    assert!(derive("elsewhere", b"").is_empty());
}

#[test]
fn a_grid_update_shows_the_full_grid_it_assembles() {
    use firefield_proto::updates::{Encoded, GridEncoder};
    let spec = firefield_proto::msg::GridSpec {
        width: 1024,
        height: 512,
        resolution_m: 0.1,
        origin_x_m: -10.0,
        origin_y_m: -5.0,
    };
    let mut cells = vec![0_u8; 1024 * 512];
    let first = Grid::occupancy_from_u8(header(), spec, cells.clone()).unwrap();
    cells[1024 * 7 + 3] = 254;
    let mut h = header();
    h.stamp_ns += 1;
    let second = Grid::occupancy_from_u8(h, spec, cells).unwrap();
    let mut encoder = GridEncoder::default();
    encoder.encode(first.clone());
    let Encoded::Update(update) = encoder.encode(second.clone()) else {
        panic!("one cell changed");
    };
    let mut frames = GridFrames::default();
    let key = "firefield/spot1/field/occupancy_update";
    let update_bytes = firefield_proto::encode(&update).unwrap();
    // No full grid yet: nothing to show.
    assert!(frames.derive(key, &update_bytes).is_empty());
    let full = frames.derive(
        "firefield/spot1/field/occupancy",
        &firefield_proto::encode(&first).unwrap(),
    );
    assert_eq!(full[0].message, grid(&first));
    let d = frames.derive(key, &update_bytes);
    assert_eq!(d.len(), 1);
    assert_eq!(d[0].topic, "/foxglove/spot1/occupancy");
    assert_eq!(d[0].message, grid(&second));
    // Applied once only: the same update again names a base that is gone.
    assert!(frames.derive(key, &update_bytes).is_empty());
    // The publisher's heartbeat of the grid shown: nothing new to show.
    let window = firefield_proto::msg::Window {
        col: 0,
        row: 0,
        width: 1,
        height: 1,
    };
    let beat = firefield_proto::updates::heartbeat_of(&second).unwrap();
    assert!(
        frames
            .derive(key, &firefield_proto::encode(&beat).unwrap())
            .is_empty()
    );
    // The heartbeat was applied: the next change, on the same grid, shows.
    let mut third = second.clone();
    third.stamp_ns += 1;
    third.data[0] = 254;
    let change =
        firefield_proto::updates::update_of_window(second.stamp_ns, &third, window).unwrap();
    let d = frames.derive(key, &firefield_proto::encode(&change).unwrap());
    assert_eq!(d[0].message, grid(&third));
    // Other keys go through `derive`.
    assert_eq!(
        frames.derive("firefield/spot1/field/heat_flux", b"garbage"),
        Vec::new()
    );
}
