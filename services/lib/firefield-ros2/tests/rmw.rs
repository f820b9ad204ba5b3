//! rmw_zenoh_cpp's conventions: tokens and keys against strings derived by hand from
//! rmw_zenoh_cpp's liveliness_utils.cpp, QoS chunks, attachments byte for byte, and GIDs against
//! values computed independently with Python's `xxhash` (tests/data/rmw/make_gids.py).

// Helpers outside #[test] functions unwrap too: a panic there is a failed test.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;

use firefield_ros2::rmw::{
    self, ATTACHMENT_LEN, Attachment, AttachmentError, AttachmentSequence, Durability, Entity,
    EntityKind, History, Liveliness, LivelinessToken, NodeName, Qos, Reliability, RmwDuration,
    RmwError,
};

const ZID: &str = "aac3178e146ba6f1fc6e6a4085e77f21";
const OCCUPANCY: &str = "nav_msgs::msg::dds_::OccupancyGrid_";
const POSE_STAMPED: &str = "geometry_msgs::msg::dds_::PoseStamped_";

fn hash() -> String {
    format!("RIHS01_{}", "5e4a2b8c".repeat(8))
}

fn root_node() -> NodeName {
    NodeName::new(0, ZID, 0, "/", "/", "firefield").unwrap()
}

fn spot_node() -> NodeName {
    NodeName::new(7, ZID, 2, "/", "/spot1", "firefield").unwrap()
}

fn occupancy_publisher() -> Entity {
    Entity::new(
        &spot_node(),
        EntityKind::Publisher,
        5,
        "/spot1/firefield/occupancy",
        OCCUPANCY,
        &hash(),
        Qos::map(),
    )
    .unwrap()
}

fn goal_subscription() -> Entity {
    Entity::new(
        &spot_node(),
        EntityKind::Subscription,
        6,
        "/goal_pose",
        POSE_STAMPED,
        &hash(),
        Qos::default_profile(),
    )
    .unwrap()
}

// ---------------------------------------------------------------------------------------------
// Tokens and keys
// ---------------------------------------------------------------------------------------------

#[test]
fn node_token_is_rmw_zenohs() {
    // ADMIN_SPACE/domain/zid/nid/id(=nid)/NN/mangle(enclave)/mangle(ns)/mangle(name).
    assert_eq!(
        root_node().token(),
        "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/firefield"
    );
    assert_eq!(
        spot_node().token(),
        "@ros2_lv/7/aac3178e146ba6f1fc6e6a4085e77f21/2/2/NN/%/%spot1/firefield"
    );
    let enclaved = NodeName::new(0, ZID, 3, "/secure/robots", "/a/b", "n_1").unwrap();
    assert_eq!(
        enclaved.token(),
        "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/3/3/NN/%secure%robots/%a%b/n_1"
    );
    assert_eq!(enclaved.fully_qualified(), "/a/b/n_1");
    assert_eq!(root_node().fully_qualified(), "/firefield");
}

#[test]
fn publisher_token_is_rmw_zenohs() {
    // ... /MP/enclave/ns/node/mangle(topic)/type/hash/qos: the map profile's chunk is
    // ":1:,1:,:,:,," (only durability 1 = transient local and depth 1 differ from the default).
    let expected = format!(
        "@ros2_lv/7/aac3178e146ba6f1fc6e6a4085e77f21/2/5/MP/%/%spot1/firefield/\
         %spot1%firefield%occupancy/nav_msgs::msg::dds_::OccupancyGrid_/{}/:1:,1:,:,:,,",
        hash()
    );
    assert_eq!(occupancy_publisher().token(), expected);
}

#[test]
fn subscription_token_is_rmw_zenohs() {
    let expected = format!(
        "@ros2_lv/7/aac3178e146ba6f1fc6e6a4085e77f21/2/6/MS/%/%spot1/firefield/\
         %goal_pose/geometry_msgs::msg::dds_::PoseStamped_/{}/::,10:,:,:,,",
        hash()
    );
    assert_eq!(goal_subscription().token(), expected);
}

#[test]
fn service_and_client_tokens_use_ss_and_sc() {
    let node = root_node();
    let service = Entity::new(
        &node,
        EntityKind::Service,
        4,
        "/firefield/stop",
        "std_srvs::srv::dds_::Trigger_",
        &hash(),
        Qos::default_profile(),
    )
    .unwrap();
    assert_eq!(
        service.token(),
        format!(
            "@ros2_lv/0/{ZID}/0/4/SS/%/%/firefield/%firefield%stop/\
             std_srvs::srv::dds_::Trigger_/{}/::,10:,:,:,,",
            hash()
        )
    );
    let client = Entity::new(
        &node,
        EntityKind::Client,
        9,
        "/firefield/stop",
        "std_srvs::srv::dds_::Trigger_",
        &hash(),
        Qos::default_profile(),
    )
    .unwrap();
    assert!(
        client
            .token()
            .contains("/0/9/SC/%/%/firefield/%firefield%stop/")
    );
}

#[test]
fn topic_keys_strip_the_leading_slash() {
    let h = hash();
    assert_eq!(
        rmw::topic_key(0, "/firefield/occupancy", OCCUPANCY, &h).unwrap(),
        format!("0/firefield/occupancy/nav_msgs::msg::dds_::OccupancyGrid_/{h}")
    );
    assert_eq!(
        occupancy_publisher().topic_key(),
        format!("7/spot1/firefield/occupancy/nav_msgs::msg::dds_::OccupancyGrid_/{h}")
    );
    assert_eq!(
        rmw::topic_key_any_hash(0, "/tf", "tf2_msgs::msg::dds_::TFMessage_").unwrap(),
        "0/tf/tf2_msgs::msg::dds_::TFMessage_/*"
    );
    assert_eq!(rmw::liveliness_key_all(3), "@ros2_lv/3/**");
}

#[test]
fn mangling_replaces_every_slash() {
    assert_eq!(rmw::mangle("/"), "%");
    assert_eq!(rmw::mangle("/firefield/occupancy"), "%firefield%occupancy");
    assert_eq!(
        rmw::demangle("%firefield%occupancy"),
        "/firefield/occupancy"
    );
}

// ---------------------------------------------------------------------------------------------
// Name validation
// ---------------------------------------------------------------------------------------------

fn reason(e: RmwError) -> String {
    match e {
        RmwError::InvalidName { reason, .. } => reason,
        other => panic!("expected InvalidName, got {other:?}"),
    }
}

#[test]
fn bad_topic_names_are_errors_with_a_reason() {
    let h = hash();
    let bad = |topic: &str| reason(rmw::topic_key(0, topic, OCCUPANCY, &h).unwrap_err());
    assert!(bad("").contains("empty"));
    assert!(bad("/").contains("'/' alone"));
    assert!(bad("firefield/occupancy").contains("fully qualified"));
    assert!(bad("/firefield//occupancy").contains("//"));
    assert!(bad("/firefield/occupancy/").contains("ends with '/'"));
    assert!(bad("/~/occupancy").contains("'~'"));
    assert!(bad("/{node}/occupancy").contains("'{'"));
    assert!(bad("/fire field").contains("' '"));
    assert!(bad("/firefield/*").contains("'*'"));
    assert!(bad("/firefield/2d").contains("digit"));
    // The message names the kind of name and the name itself.
    let e = rmw::topic_key(0, "firefield", OCCUPANCY, &h).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("invalid topic name \"firefield\": ")
    );
}

#[test]
fn bad_node_names_are_errors() {
    let bad = |name: &str| reason(NodeName::new(0, ZID, 0, "/", "/", name).unwrap_err());
    assert!(bad("").contains("empty"));
    assert!(bad("spot1/firefield").contains("'/'"));
    assert!(bad("fire-field").contains("'-'"));
    assert!(bad("1firefield").contains("digit"));
    assert!(bad(&"n".repeat(256)).contains("255"));
    assert!(NodeName::new(0, ZID, 0, "/", "/", &"n".repeat(255)).is_ok());
}

#[test]
fn bad_namespaces_enclaves_zids_types_and_hashes_are_errors() {
    let what = |e: RmwError| match e {
        RmwError::InvalidName { what, .. } => what,
        other => panic!("expected InvalidName, got {other:?}"),
    };
    assert_eq!(
        what(NodeName::new(0, ZID, 0, "/", "spot1", "n").unwrap_err()),
        "namespace"
    );
    assert_eq!(
        what(NodeName::new(0, ZID, 0, "/", "/spot1/", "n").unwrap_err()),
        "namespace"
    );
    assert_eq!(
        what(NodeName::new(0, ZID, 0, "", "/", "n").unwrap_err()),
        "enclave"
    );
    assert_eq!(
        what(NodeName::new(0, "ab/cd", 0, "/", "/", "n").unwrap_err()),
        "Zenoh session id"
    );
    assert_eq!(
        what(NodeName::new(0, "", 0, "/", "/", "n").unwrap_err()),
        "Zenoh session id"
    );
    let node = root_node();
    let entity = |dds_type: &str, type_hash: &str| {
        Entity::new(
            &node,
            EntityKind::Publisher,
            1,
            "/a",
            dds_type,
            type_hash,
            Qos::default(),
        )
    };
    assert_eq!(
        what(entity("nav_msgs/msg/OccupancyGrid", &hash()).unwrap_err()),
        "DDS type name"
    );
    assert_eq!(what(entity(OCCUPANCY, "*").unwrap_err()), "type hash");
    assert_eq!(what(entity(OCCUPANCY, "").unwrap_err()), "type hash");
    let service = Entity::new(
        &node,
        EntityKind::Service,
        1,
        "stop",
        "std_srvs::srv::dds_::Trigger_",
        &hash(),
        Qos::default(),
    );
    assert_eq!(what(service.unwrap_err()), "service name");
}

// ---------------------------------------------------------------------------------------------
// QoS
// ---------------------------------------------------------------------------------------------

#[test]
fn qos_chunks_of_firefields_profiles() {
    assert_eq!(Qos::RMW_ZENOH_DEFAULT.to_keyexpr(), "::,:,:,:,,");
    // Best effort = 2; depth 5.
    assert_eq!(Qos::sensor_data().to_keyexpr(), "2::,5:,:,:,,");
    assert_eq!(Qos::default_profile().to_keyexpr(), "::,10:,:,:,,");
    assert_eq!(Qos::default(), Qos::default_profile());
    // Transient local = 1; depth 1.
    assert_eq!(Qos::map().to_keyexpr(), ":1:,1:,:,:,,");
}

#[test]
fn qos_chunks_of_every_field() {
    let qos = Qos {
        reliability: Reliability::BestEffort,
        durability: Durability::TransientLocal,
        history: History::KeepAll,
        depth: 0,
        deadline: RmwDuration { sec: 1, nsec: 500 },
        lifespan: RmwDuration {
            sec: RmwDuration::INFINITE.sec,
            nsec: 7,
        },
        liveliness: Liveliness::ManualByTopic,
        lease: RmwDuration { sec: 2, nsec: 0 },
    };
    assert_eq!(qos.to_keyexpr(), "2:1:2,0:1,500:,7:3,2,0");
    assert_eq!(Qos::from_keyexpr("2:1:2,0:1,500:,7:3,2,0").unwrap(), qos);
    // The sensor data profile seen by a node that asked for a deadline of 0.1 s.
    let qos = Qos {
        deadline: RmwDuration {
            sec: 0,
            nsec: 100_000_000,
        },
        ..Qos::sensor_data()
    };
    assert_eq!(qos.to_keyexpr(), "2::,5:0,100000000:,:,,");
}

#[test]
fn entities_declare_the_qos_rmw_zenoh_adapts() {
    // System defaults, depth 0 and unspecified durations are what rmw_zenoh_cpp's
    // best_available_qos replaces by its own defaults before writing the token.
    let unspecified = Qos {
        reliability: Reliability::SystemDefault,
        durability: Durability::SystemDefault,
        history: History::SystemDefault,
        depth: 0,
        deadline: RmwDuration::UNSPECIFIED,
        lifespan: RmwDuration::UNSPECIFIED,
        liveliness: Liveliness::SystemDefault,
        lease: RmwDuration::UNSPECIFIED,
    };
    assert_eq!(unspecified.to_keyexpr(), "0:0:0,0:0,0:0,0:0,0,0");
    assert_eq!(unspecified.adapted(), Qos::RMW_ZENOH_DEFAULT);
    let e = Entity::new(
        &root_node(),
        EntityKind::Publisher,
        1,
        "/a",
        OCCUPANCY,
        &hash(),
        unspecified,
    )
    .unwrap();
    assert!(e.token().ends_with("/::,:,:,:,,"), "{}", e.token());
    assert_eq!(e.qos(), Qos::RMW_ZENOH_DEFAULT);
    // Values that are already concrete are left alone.
    assert_eq!(Qos::map().adapted(), Qos::map());
}

#[test]
fn qos_chunks_round_trip() {
    for qos in [
        Qos::RMW_ZENOH_DEFAULT,
        Qos::sensor_data(),
        Qos::default_profile(),
        Qos::map(),
    ] {
        assert_eq!(Qos::from_keyexpr(&qos.to_keyexpr()).unwrap(), qos);
    }
    // Values written explicitly although they are the defaults read the same.
    assert_eq!(
        Qos::from_keyexpr("1:2:1,42:9223372036,854775807:,:1,,").unwrap(),
        Qos::RMW_ZENOH_DEFAULT
    );
}

#[test]
fn junk_qos_chunks_are_errors() {
    for junk in [
        "",
        "::,:,:,:,",                      // liveliness with 2 values
        "::,:,:,:,,:",                    // 7 fields
        ":::,:,:,,",                      // history without depth
        "::,:,:,:,,,",                    // liveliness with 4 values
        "x::,:,:,:,,",                    // not a number
        "-1::,:,:,:,,",                   // signed
        "+1::,:,:,:,,",                   // signed
        " 1::,:,:,:,,",                   // whitespace
        "4::,:,:,:,,",                    // BEST_AVAILABLE reliability
        ":3:,:,:,:,,",                    // UNKNOWN durability
        "::3,:,:,:,,",                    // UNKNOWN history
        "::,:,:,:2,,",                    // deprecated MANUAL_BY_NODE
        "::,18446744073709551616:,:,:,,", // depth past u64
        "::,:1.5,:,:,,",                  // fractional seconds
    ] {
        let e = Qos::from_keyexpr(junk).unwrap_err();
        assert!(
            matches!(&e, RmwError::Qos { keyexpr, .. } if keyexpr == junk),
            "{junk:?}: {e:?}"
        );
    }
}

// ---------------------------------------------------------------------------------------------
// Parsing tokens
// ---------------------------------------------------------------------------------------------

#[test]
fn tokens_parse_back_to_the_same_entities() {
    let node = root_node();
    assert_eq!(
        LivelinessToken::parse(node.token()).unwrap(),
        LivelinessToken::Node(node.clone())
    );
    for entity in [occupancy_publisher(), goal_subscription()] {
        let parsed = LivelinessToken::parse(entity.token()).unwrap();
        assert_eq!(parsed.node(), entity.node());
        assert_eq!(parsed.gid(), entity.gid());
        assert_eq!(parsed, LivelinessToken::Entity(entity));
    }
    let LivelinessToken::Entity(e) = LivelinessToken::parse(occupancy_publisher().token()).unwrap()
    else {
        panic!("not an entity");
    };
    assert_eq!(e.kind(), EntityKind::Publisher);
    assert_eq!(e.entity_id(), 5);
    assert_eq!(e.topic(), "/spot1/firefield/occupancy");
    assert_eq!(e.dds_type(), OCCUPANCY);
    assert_eq!(e.type_hash(), hash());
    assert_eq!(e.qos(), Qos::map());
    assert_eq!(e.node().namespace(), "/spot1");
    assert_eq!(e.node().domain(), 7);
    assert_eq!(e.node().zid(), ZID);
    assert_eq!(e.node().node_id(), 2);
}

#[test]
fn a_parsed_token_keeps_its_string_and_so_its_gid() {
    // A QoS chunk with an explicit default value: not what Entity::new would write, but the
    // GID its owner computed is the hash of this exact string.
    let token = format!(
        "@ros2_lv/0/{ZID}/0/11/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/{}/1::,7:,:,:,,",
        hash()
    );
    let parsed = LivelinessToken::parse(&token).unwrap();
    assert_eq!(parsed.token(), token);
    assert_eq!(parsed.gid(), rmw::gid_of(&token));
    let LivelinessToken::Entity(e) = parsed else {
        panic!("not an entity");
    };
    assert_eq!(
        e.qos(),
        Qos {
            depth: 7,
            ..Qos::RMW_ZENOH_DEFAULT
        }
    );
}

#[test]
fn junk_tokens_are_errors() {
    let h = hash();
    let good = format!("@ros2_lv/0/{ZID}/0/1/MP/%/%/n/%t/{OCCUPANCY}/{h}/::,:,:,:,,");
    assert!(LivelinessToken::parse(&good).is_ok());
    let token_errors = [
        String::new(),
        "@ros2_lv/0".to_owned(),
        good.replace("@ros2_lv", "@ros3_lv"),
        good.replace("/MP/", "/XX/"),
        good.replace("/MP/", "/NN/"),
        good.replace("/0/1/", "/0/x/"),
        good.replace("/0/1/", "/0//"),
        format!("@ros2_lv/0/{ZID}/0/1/NN/%/%/n"),
        format!("@ros2_lv/0/{ZID}/0/0/MP/%/%/n"),
        format!("@ros2_lv/99999999999/{ZID}/0/0/NN/%/%/n"),
        format!("{good}/extra"),
    ];
    for junk in &token_errors {
        let e = LivelinessToken::parse(junk).unwrap_err();
        assert!(matches!(e, RmwError::Token { .. }), "{junk:?}: {e:?}");
    }
    // Bad names and QoS inside a well-formed token are reported as such.
    assert!(matches!(
        LivelinessToken::parse(&good.replace("/%t/", "/t/")),
        Err(RmwError::InvalidName {
            what: "topic name",
            ..
        })
    ));
    assert!(matches!(
        LivelinessToken::parse(&good.replace("::,:,:,:,,", "::,:,:,:")),
        Err(RmwError::Qos { .. })
    ));
}

// ---------------------------------------------------------------------------------------------
// GIDs
// ---------------------------------------------------------------------------------------------

#[test]
fn gids_match_pythons_xxhash() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/rmw/gids.json");
    let json = std::fs::read_to_string(path).unwrap();
    let expected: BTreeMap<String, String> = serde_json::from_str(&json).unwrap();
    let ours: BTreeMap<String, String> = [
        (root_node().token().to_owned(), hex(&root_node().gid())),
        (
            occupancy_publisher().token().to_owned(),
            hex(&occupancy_publisher().gid()),
        ),
        (
            goal_subscription().token().to_owned(),
            hex(&goal_subscription().gid()),
        ),
    ]
    .into_iter()
    .collect();
    // Same tokens (the script writes the hand-derived strings) and the same GIDs.
    assert_eq!(ours, expected);
}

#[test]
fn gid_is_xxh3_128_low_half_first() {
    // XXH3-128 of "" is 0x99aa06d3014798d86001c324468d497f: the GID starts with the low 64
    // bits' little-endian bytes (…7f 49 8d 46 …) and ends with the high 64 bits'.
    assert_eq!(hex(&rmw::gid_of("")), "7f498d4624c30160d8984701d306aa99");
}

fn hex(bytes: &[u8]) -> String {
    hex::encode(bytes)
}

// ---------------------------------------------------------------------------------------------
// Attachments
// ---------------------------------------------------------------------------------------------

#[test]
fn attachment_bytes_are_exact() {
    let gid: [u8; 16] = std::array::from_fn(|i| 0xa0 + i as u8);
    let a = Attachment {
        sequence_number: 1,
        source_timestamp_ns: 1_700_000_000_123_456_789,
        gid,
    };
    let bytes = a.to_bytes();
    assert_eq!(bytes.len(), 33);
    assert_eq!(ATTACHMENT_LEN, 33);
    let mut expected = Vec::new();
    expected.extend_from_slice(&[1, 0, 0, 0, 0, 0, 0, 0]); // i64 LE 1
    // 1_700_000_000_123_456_789 = 0x1797_9CFE_3D85_CD15 (hand-checked), LE:
    assert_eq!(1_700_000_000_123_456_789_i64, 0x1797_9CFE_3D85_CD15);
    expected.extend_from_slice(&[0x15, 0xcd, 0x85, 0x3d, 0xfe, 0x9c, 0x97, 0x17]);
    expected.push(0x10); // LEB128 sequence length 16
    expected.extend_from_slice(&gid);
    assert_eq!(bytes.to_vec(), expected);
    assert_eq!(Attachment::parse(&bytes).unwrap(), a);
}

#[test]
fn attachment_round_trips_extreme_values() {
    for (seq, stamp) in [(i64::MAX, i64::MIN), (-1, 0), (0, -1)] {
        let a = Attachment {
            sequence_number: seq,
            source_timestamp_ns: stamp,
            gid: [0xff; 16],
        };
        assert_eq!(Attachment::parse(&a.to_bytes()).unwrap(), a);
    }
}

#[test]
fn other_attachments_are_errors() {
    let good = Attachment {
        sequence_number: 3,
        source_timestamp_ns: 4,
        gid: [7; 16],
    }
    .to_bytes();
    assert_eq!(
        Attachment::parse(&good[..32]),
        Err(AttachmentError::Length(32))
    );
    assert_eq!(Attachment::parse(&[]), Err(AttachmentError::Length(0)));
    let mut padded = good.to_vec();
    padded.push(0);
    assert_eq!(Attachment::parse(&padded), Err(AttachmentError::Length(34)));
    let mut wrong_len = good;
    wrong_len[16] = 0x18;
    assert_eq!(
        Attachment::parse(&wrong_len),
        Err(AttachmentError::GidLength(0x18))
    );
    // rmw_zenoh 0.2.0-0.2.3: "sequence_number", i64, "source_timestamp", i64, "source_gid",
    // the GID, each string with its LEB128 length.
    let mut legacy = Vec::new();
    legacy.push(15);
    legacy.extend_from_slice(b"sequence_number");
    legacy.extend_from_slice(&3_i64.to_le_bytes());
    legacy.push(16);
    legacy.extend_from_slice(b"source_timestamp");
    legacy.extend_from_slice(&4_i64.to_le_bytes());
    legacy.push(10);
    legacy.extend_from_slice(b"source_gid");
    legacy.push(16);
    legacy.extend_from_slice(&[7; 16]);
    assert_eq!(Attachment::parse(&legacy), Err(AttachmentError::Legacy));
}

#[test]
fn a_publishers_attachments_count_from_one() {
    let publisher = occupancy_publisher();
    let mut seq = AttachmentSequence::new(publisher.gid());
    let first = seq.next_attachment(100);
    let second = seq.next_attachment(250);
    assert_eq!(
        first,
        Attachment {
            sequence_number: 1,
            source_timestamp_ns: 100,
            gid: publisher.gid(),
        }
    );
    assert_eq!(second.sequence_number, 2);
    assert_eq!(second.source_timestamp_ns, 250);
}
