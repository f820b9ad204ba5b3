//! Decoding hostile input never panics: arbitrary bytes, arbitrary CBOR values, CBOR maps
//! built from our own field names, and mutated valid messages.

use ciborium::Value;
use firefield_proto::{Validate, decode};
use proptest::prelude::*;

use crate::samples::{self, for_each_message_type};

/// Tries to decode `bytes` as every message type; only panics matter.
fn decode_as_everything(bytes: &[u8]) {
    for_each_message_type!(T => {
        if let Ok(msg) = decode::<T>(bytes) {
            // Whatever decodes is valid, and re-encodes to something that decodes again.
            msg.validate().unwrap();
            let again = firefield_proto::encode(&msg).unwrap();
            decode::<T>(&again).unwrap();
        }
    });
}

/// Field names of our messages, so random maps reach deep into the deserialisers.
const NAMES: &[&str] = &[
    "stamp_ns",
    "frame_id",
    "robot_id",
    "x_m",
    "y_m",
    "z_m",
    "yaw_rad",
    "clusters",
    "id",
    "n_points",
    "centroid",
    "min",
    "max",
    "max_temperature_k",
    "fire",
    "n_hot",
    "view",
    "map_from_thermal",
    "translation_m",
    "rotation_xyzw",
    "width",
    "height",
    "intrinsics",
    "fx",
    "fy",
    "cx",
    "cy",
    "distortion",
    "max_range_m",
    "fires",
    "radius_m",
    "power_w",
    "source",
    "last_seen_ns",
    "caution",
    "q_danger_w_m2",
    "action",
    "fire_id",
    "resolution_m",
    "origin_x_m",
    "origin_y_m",
    "encoding",
    "data",
    "goal_id",
    "poses",
    "length_m",
    "cost",
    "max_heat_flux_w_m2",
    "heat_dose_j_m2",
    "state",
    "message",
    "beta",
    "h_robot_m",
    "robot_radius_m",
    "reason",
    "scale_k_per_count",
    "robot_from_thermal",
    "map_from_robot",
    "depth_scale_m",
    "thermal_from_depth",
    "robot_from_depth",
    "has_temperature",
    "base_stamp_ns",
    "col",
    "row",
    "window_width",
    "window_height",
];

/// Strings our enums and ids use.
const WORDS: &[&str] = &[
    "spot1",
    "map",
    "add",
    "clear",
    "observed",
    "operator",
    "occupancy_u8",
    "f32_le",
    "kelvin_f32",
    "counts_u16",
    "planning",
    "goal_in_hazard",
    "link_lost",
    "spot/1",
    "",
];

fn leaf() -> impl Strategy<Value = Value> {
    prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        any::<u64>().prop_map(|x| Value::Integer(x.into())),
        any::<i64>().prop_map(|x| Value::Integer(x.into())),
        (0_u64..300).prop_map(|x| Value::Integer(x.into())),
        any::<f64>().prop_map(Value::Float),
        prop_oneof![Just(0.0), Just(1.0), Just(0.1), Just(f64::NAN)].prop_map(Value::Float),
        proptest::sample::select(WORDS).prop_map(|s| Value::Text(s.to_owned())),
        ".{0,8}".prop_map(Value::Text),
        proptest::collection::vec(any::<u8>(), 0..40).prop_map(Value::Bytes),
        (any::<u64>(), any::<u8>())
            .prop_map(|(tag, x)| Value::Tag(tag, Box::new(Value::Integer(x.into())))),
    ]
}

fn value() -> impl Strategy<Value = Value> {
    leaf().prop_recursive(5, 64, 8, |inner| {
        prop_oneof![
            proptest::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
            proptest::collection::vec(
                (
                    proptest::sample::select(NAMES).prop_map(|s| Value::Text(s.to_owned())),
                    inner.clone()
                ),
                0..10
            )
            .prop_map(Value::Map),
            proptest::collection::vec((inner.clone(), inner), 0..4).prop_map(Value::Map),
        ]
    })
}

fn encode_value(v: &Value) -> Vec<u8> {
    let mut bytes = Vec::new();
    ciborium::into_writer(v, &mut bytes).unwrap();
    bytes
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..256)) {
        decode_as_everything(&bytes);
    }

    #[test]
    fn arbitrary_cbor_values_never_panic(v in value()) {
        decode_as_everything(&encode_value(&v));
    }

    #[test]
    fn mutated_messages_never_panic(
        which in 0_usize..17,
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..4),
        cut in any::<prop::sample::Index>(),
        truncate in any::<bool>(),
    ) {
        let mut bytes = samples::all_encoded().swap_remove(which);
        for (at, byte) in edits {
            let i = at.index(bytes.len());
            bytes[i] = byte;
        }
        if truncate {
            bytes.truncate(cut.index(bytes.len()));
        }
        decode_as_everything(&bytes);
    }

    #[test]
    fn finite_poses_round_trip_exactly(
        x in -1e6_f64..1e6, y in -1e6_f64..1e6, z in -100.0_f64..100.0, yaw in -10.0_f64..10.0,
        stamp in any::<u64>(),
    ) {
        let pose = firefield_proto::msg::Pose::new(
            firefield_proto::msg::Header::map(stamp, &samples::spot()), x, y, z, yaw,
        );
        let back: firefield_proto::msg::Pose =
            decode(&firefield_proto::encode(&pose).unwrap()).unwrap();
        prop_assert_eq!(back, pose);
    }

    #[test]
    fn heat_flux_grids_round_trip_exactly(
        (width, height, values) in (1_u32..20, 1_u32..20).prop_flat_map(|(w, h)| {
            let n = (w * h) as usize;
            (Just(w), Just(h), proptest::collection::vec(-1e9_f32..1e9, n))
        }),
    ) {
        let spec = firefield_proto::msg::GridSpec {
            width, height, resolution_m: 0.1, origin_x_m: -1.0, origin_y_m: 2.0,
        };
        let grid = firefield_proto::msg::Grid::heat_flux_from_f32(samples::header(), spec, &values)
            .unwrap();
        let back: firefield_proto::msg::Grid =
            decode(&firefield_proto::encode(&grid).unwrap()).unwrap();
        prop_assert_eq!(back.heat_flux_w_m2().unwrap(), values);
    }
}

#[test]
fn huge_declared_lengths_do_not_allocate() {
    // A byte string, a text string, an array and a map each claiming 2⁶⁴ − 1 entries, alone
    // and as the `data` of a grid: the decoder must fail on the missing bytes, not allocate.
    let heads: [&[u8]; 4] = [
        &[0x5B, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF],
        &[0x7B, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF],
        &[0x9B, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF],
        &[0xBB, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF],
    ];
    for head in heads {
        decode_as_everything(head);
        let mut grid = vec![0xA1, 0x64];
        grid.extend_from_slice(b"data");
        grid.extend_from_slice(head);
        decode_as_everything(&grid);
    }
    // Deep nesting is refused, not a stack overflow.
    let mut deep = vec![0x81; 100_000];
    deep.push(0x00);
    decode_as_everything(&deep);
    let mut deep = [0xA1, 0x61, b'a'].repeat(50_000);
    deep.push(0x00);
    decode_as_everything(&deep);
    let err = decode::<firefield_proto::msg::Pose>(&deep).unwrap_err();
    assert!(err.to_string().contains("nested deeper than"), "{err}");
}
