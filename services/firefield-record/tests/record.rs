//! Records real Zenoh traffic (a router with publishers, the recorder on a client session)
//! and reads the files back with the mcap crate. Every await is bounded by a timeout.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::future::{Future, IntoFuture};
use std::sync::Arc;
use std::time::Duration;

use firefield_bus::{Bus, BusConfig, SimClock};
use firefield_proto::keys::topic;
use firefield_proto::msg::{Grid, GridSpec, Header, PlanState, Pose, Status};
use firefield_proto::{RobotId, encode};
use firefield_record::{RecordOptions, Recorder, info, recover};

/// These tests are about the wire channels; the Foxglove ones are tested with a real mission
/// in the workspace's tests/record.rs.
fn wire_only() -> RecordOptions {
    RecordOptions {
        foxglove: false,
        ..RecordOptions::default()
    }
}

const STEP: Duration = Duration::from_secs(10);
const STAMP_NS: u64 = 1_700_000_000_000_000_000;

async fn within<F: IntoFuture>(what: &str, future: F) -> F::Output {
    tokio::time::timeout(STEP, future.into_future())
        .await
        .unwrap_or_else(|elapsed| panic!("{what}: {elapsed} ({STEP:?})"))
}

/// Polls `check` until it returns `Some`, failing after [`STEP`].
async fn eventually<T, F, Fut>(what: &str, mut check: F) -> T
where
    F: FnMut() -> Fut,
    Fut: Future<Output = Option<T>>,
{
    within(what, async {
        loop {
            if let Some(value) = check().await {
                return value;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    })
    .await
}

fn spot() -> RobotId {
    RobotId::new("spot1").unwrap()
}

fn pose(i: u64) -> Pose {
    Pose::new(
        Header::map(STAMP_NS + i * 1_000_000, &spot()),
        i as f64,
        -2.0,
        0.3,
        0.7,
    )
}

fn grid(i: u64) -> Grid {
    let spec = GridSpec {
        width: 3,
        height: 2,
        resolution_m: 0.5,
        origin_x_m: -1.0,
        origin_y_m: 2.0,
    };
    Grid::occupancy_from_u8(
        Header::map(STAMP_NS + 500_000 + i * 1_000_000, &spot()),
        spec,
        vec![i as u8, 0, 127, 254, 255, 3],
    )
    .unwrap()
}

fn status(i: u64) -> Status {
    Status {
        stamp_ns: STAMP_NS + 700_000 + i * 1_000_000,
        frame_id: "map".to_owned(),
        robot_id: "spot1".to_owned(),
        goal_id: "g1".to_owned(),
        state: PlanState::Following,
        message: format!("step {i}"),
    }
}

/// A router with publishers, and a client session connected to it for the recorder.
async fn router_and_client() -> (Bus, Bus) {
    let router = within(
        "open router",
        Bus::open(&BusConfig {
            mode: Some("router".into()),
            ..BusConfig::loopback_test(spot())
        }),
    )
    .await
    .unwrap();
    let locators = within("locators", router.locators()).await;
    assert!(!locators.is_empty());
    let client = within(
        "open client",
        Bus::open(&BusConfig {
            mode: Some("client".into()),
            listen: Vec::new(),
            connect: locators,
            ..BusConfig::loopback_test(spot())
        }),
    )
    .await
    .unwrap();
    (router, client)
}

/// Publishes `n` poses, grids and statuses on `bus`, once each publisher sees a subscriber;
/// returns the wire bytes and stamps sent, per key.
async fn publish(bus: &Bus, n: u64) -> BTreeMap<String, Vec<(Vec<u8>, u64)>> {
    let poses = within("pose publisher", bus.publisher(topic::POSE, false))
        .await
        .unwrap();
    let grids = within("grid publisher", bus.publisher(topic::OCCUPANCY, false))
        .await
        .unwrap();
    let statuses = within("status publisher", bus.publisher(topic::STATUS, false))
        .await
        .unwrap();
    within("pose subscribers", poses.wait_for_subscribers())
        .await
        .unwrap();
    within("grid subscribers", grids.wait_for_subscribers())
        .await
        .unwrap();
    within("status subscribers", statuses.wait_for_subscribers())
        .await
        .unwrap();
    let mut sent: BTreeMap<String, Vec<(Vec<u8>, u64)>> = BTreeMap::new();
    for i in 0..n {
        let (p, g, s) = (pose(i), grid(i), status(i));
        within("put pose", poses.put(&p)).await.unwrap();
        within("put grid", grids.put(&g)).await.unwrap();
        within("put status", statuses.put(&s)).await.unwrap();
        for (key, bytes, stamp) in [
            (poses.key(), encode(&p).unwrap(), p.stamp_ns),
            (grids.key(), encode(&g).unwrap(), g.stamp_ns),
            (statuses.key(), encode(&s).unwrap(), s.stamp_ns),
        ] {
            sent.entry(key.to_owned()).or_default().push((bytes, stamp));
        }
    }
    sent
}

/// Every message of a complete file, per topic: `(bytes, publish_time)`, and its schemas.
fn read_back(bytes: &[u8]) -> BTreeMap<String, Vec<(Vec<u8>, u64)>> {
    let mut got: BTreeMap<String, Vec<(Vec<u8>, u64)>> = BTreeMap::new();
    for message in mcap::MessageStream::new(bytes).unwrap() {
        let message = message.unwrap();
        assert_eq!(message.channel.message_encoding, "cbor");
        got.entry(message.channel.topic.clone())
            .or_default()
            .push((message.data.into_owned(), message.publish_time));
    }
    got
}

fn sorted(mut v: Vec<(Vec<u8>, u64)>) -> Vec<(Vec<u8>, u64)> {
    v.sort_by_key(|(_, stamp)| *stamp);
    v
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn records_every_sample_with_its_schema_and_reads_back() {
    let (router, client) = router_and_client().await;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mission.mcap");
    let recorder = within("start", Recorder::start(&client, &path, wire_only()))
        .await
        .unwrap();
    let sent = publish(&router, 4).await;
    let expected: usize = sent.values().map(Vec::len).sum();
    // Wait until the recorder has flushed everything (at most a second), without stopping it.
    eventually("all messages readable while recording", || async {
        let info = info(&path).ok()?;
        (!info.from_summary && info.message_count == expected as u64).then_some(())
    })
    .await;
    let stats = within("stop", recorder.stop()).await.unwrap();
    assert_eq!(stats.messages, expected as u64);
    assert_eq!(stats.channels, 3);
    assert_eq!(stats.dropped, 0);

    let bytes = std::fs::read(&path).unwrap();
    let got = read_back(&bytes);
    assert_eq!(
        got.keys().collect::<Vec<_>>(),
        sent.keys().collect::<Vec<_>>()
    );
    for (key, messages) in &sent {
        assert_eq!(sorted(got[key].clone()), sorted(messages.clone()), "{key}");
    }

    let summary = mcap::Summary::read(&bytes)
        .unwrap()
        .expect("a summary section");
    let mut schemas: Vec<(String, String)> = summary
        .channels
        .values()
        .map(|c| {
            let schema = c.schema.as_ref().expect("a schema");
            assert_eq!(schema.encoding, "jsonschema");
            let doc: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
            assert!(doc["properties"]["stamp_ns"].is_object(), "{}", c.topic);
            (c.topic.clone(), schema.name.clone())
        })
        .collect();
    schemas.sort();
    assert_eq!(
        schemas,
        vec![
            ("firefield/spot1/field/occupancy".into(), "Grid".into()),
            ("firefield/spot1/plan/status".into(), "Status".into()),
            ("firefield/spot1/state/pose".into(), "Pose".into()),
        ]
    );
    assert!(summary.chunk_indexes.iter().all(|c| c.compression == "lz4"));

    let info = info(&path).unwrap();
    assert!(info.from_summary);
    assert_eq!(info.message_count, expected as u64);
    assert_eq!(info.channels.len(), 3);
    for channel in &info.channels {
        assert_eq!(channel.message_count, 4, "{}", channel.topic);
        assert_eq!(channel.message_encoding, "cbor");
        assert_eq!(channel.schema_encoding.as_deref(), Some("jsonschema"));
    }
    let (start, end) = (info.start_ns.unwrap(), info.end_ns.unwrap());
    assert!(start <= end);
    assert_eq!(info.duration, Duration::from_nanos(end - start));

    client.close().await;
    router.close().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_truncated_file_is_recovered_up_to_the_cut() {
    let (router, client) = router_and_client().await;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("full.mcap");
    // A zero flush interval finishes a chunk after every message, so the cut falls between
    // known messages.
    // Log times come from the clock given, here a simulated one.
    let clock = SimClock::new(STAMP_NS + 42);
    let options = RecordOptions {
        flush_interval: Duration::ZERO,
        clock: Arc::new(clock.clone()),
        ..wire_only()
    };
    let recorder = within("start", Recorder::start(&client, &path, options))
        .await
        .unwrap();
    let sent = publish(&router, 3).await;
    let expected: usize = sent.values().map(Vec::len).sum();
    eventually("all messages recorded", || async {
        let info = info(&path).ok()?;
        (info.message_count == expected as u64).then_some(())
    })
    .await;
    within("stop", recorder.stop()).await.unwrap();
    client.close().await;
    router.close().await;

    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut chunks = summary.chunk_indexes.clone();
    chunks.sort_by_key(|c| c.chunk_start_offset);
    assert!(chunks.len() >= 4, "{} chunks", chunks.len());
    // Cut in the middle of the fourth chunk: the first three chunks' messages survive.
    let cut_chunk = &chunks[3];
    let cut = (cut_chunk.chunk_start_offset + cut_chunk.chunk_length / 2) as usize;
    let kept: BTreeMap<String, Vec<u64>> = {
        let mut kept: BTreeMap<String, Vec<u64>> = BTreeMap::new();
        for chunk in &chunks[..3] {
            for message in summary.stream_chunk(&bytes, chunk).unwrap() {
                let message = message.unwrap();
                kept.entry(message.channel.topic.clone())
                    .or_default()
                    .push(message.publish_time);
            }
        }
        kept
    };
    let kept_count: usize = kept.values().map(Vec::len).sum();
    assert!(kept_count >= 3 && kept_count < expected, "{kept_count}");
    let cut_path = dir.path().join("cut.mcap");
    std::fs::write(&cut_path, &bytes[..cut]).unwrap();

    // The normal reader refuses the cut file, and it has no summary.
    let cut_bytes = std::fs::read(&cut_path).unwrap();
    assert!(!matches!(mcap::Summary::read(&cut_bytes), Ok(Some(_))));
    let complete_read = mcap::MessageStream::new(&cut_bytes)
        .is_ok_and(|stream| stream.collect::<Result<Vec<_>, _>>().is_ok());
    assert!(!complete_read, "the normal reader accepted a cut file");

    // info scans it as far as it goes.
    let scanned = info(&cut_path).unwrap();
    assert!(!scanned.from_summary);
    assert!(scanned.to_string().contains("summary: none"), "{scanned}");
    assert_eq!(scanned.message_count, kept_count as u64);
    assert!(scanned.truncated.is_some());

    // recover writes a complete file with exactly the messages before the cut.
    let out = dir.path().join("recovered.mcap");
    let stats = recover(&cut_path, &out).unwrap();
    assert_eq!(stats.messages, kept_count as u64);
    assert!(stats.stopped_at.is_some());
    let recovered = std::fs::read(&out).unwrap();
    assert!(mcap::Summary::read(&recovered).unwrap().is_some());
    let got = read_back(&recovered);
    for (key, stamps) in &kept {
        let sent_before_cut: Vec<(Vec<u8>, u64)> = sent[key]
            .iter()
            .filter(|(_, stamp)| stamps.contains(stamp))
            .cloned()
            .collect();
        assert_eq!(sent_before_cut.len(), stamps.len(), "{key}");
        assert_eq!(sorted(got[key].clone()), sorted(sent_before_cut), "{key}");
    }
    assert_eq!(got.values().map(Vec::len).sum::<usize>(), kept_count);
    let recovered_info = info(&out).unwrap();
    assert!(recovered_info.from_summary);
    assert_eq!(recovered_info.message_count, kept_count as u64);
    assert_eq!(recovered_info.start_ns, Some(STAMP_NS + 42));
    assert_eq!(recovered_info.end_ns, Some(STAMP_NS + 42));
    let listing = recovered_info.to_string();
    assert!(
        listing.contains("firefield/spot1/state/pose") && listing.contains("Pose [jsonschema]"),
        "{listing}"
    );
}

#[test]
fn not_an_mcap_file_is_refused_with_its_name() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("notes.mcap");
    std::fs::write(&path, b"these are not the bytes you are looking for").unwrap();
    let err = info(&path).unwrap_err().to_string();
    assert!(err.contains("notes.mcap"), "{err}");
    let err = recover(&path, dir.path().join("out.mcap"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("notes.mcap"), "{err}");
    let missing = info(dir.path().join("missing.mcap"))
        .unwrap_err()
        .to_string();
    assert!(missing.contains("missing.mcap"), "{missing}");
}

#[test]
fn stamp_ns_is_read_from_the_cbor_map() {
    let bytes = encode(&pose(3)).unwrap();
    assert_eq!(
        firefield_record::stamp_ns(&bytes),
        Some(STAMP_NS + 3_000_000)
    );
    assert_eq!(firefield_record::stamp_ns(b"\xa0"), None); // an empty map
    assert_eq!(firefield_record::stamp_ns(b"junk"), None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_keys_are_recorded_without_a_schema_and_deletes_are_counted() {
    let (router, client) = router_and_client().await;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("misc.mcap");
    let recorder = within("start", Recorder::start(&client, &path, wire_only()))
        .await
        .unwrap();
    let key = "firefield/spot1/misc/thing";
    let publisher = within("publisher", router.publisher_key::<Pose>(key, false))
        .await
        .unwrap();
    within("subscribers", publisher.wait_for_subscribers())
        .await
        .unwrap();
    // Sent first on the same session, so it has arrived once the put that follows is on disk.
    within("delete", router.session().delete(key))
        .await
        .unwrap();
    within("put", publisher.put(&pose(9))).await.unwrap();
    eventually("the put is on disk", || async {
        (info(&path).ok()?.message_count == 1).then_some(())
    })
    .await;
    let stats = within("stop", recorder.stop()).await.unwrap();
    assert_eq!((stats.messages, stats.deletes, stats.channels), (1, 1, 1));
    let info = info(&path).unwrap();
    let [channel] = info.channels.as_slice() else {
        panic!("{info}");
    };
    assert_eq!(channel.topic, key);
    assert_eq!(channel.schema_name, None);
    let bytes = std::fs::read(&path).unwrap();
    let got = read_back(&bytes);
    assert_eq!(
        got[key],
        vec![(encode(&pose(9)).unwrap(), STAMP_NS + 9_000_000)]
    );
    client.close().await;
    router.close().await;
}
