//! Invalid payloads are dropped and counted; valid ones still get through.

use std::io;
use std::sync::{Arc, Mutex};

use firefield_bus::CBOR;
use firefield_proto::codec;
use firefield_proto::keys::{self, Topic};
use firefield_proto::msg::{Goal, Pose};

use crate::common::{STAMP_NS, pair, pose, spot, within};

/// 64 bytes from a fixed linear congruential generator.
fn noise() -> Vec<u8> {
    let mut state: u64 = 0x2545_f491_4f6c_dd1d;
    (0..64)
        .map(|_| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (state >> 56) as u8
        })
        .collect()
}

/// Log lines written by `tracing` on this thread, as text.
#[derive(Clone, Default)]
struct Captured(Arc<Mutex<Vec<u8>>>);

impl Captured {
    fn lines(&self) -> Vec<String> {
        let bytes = self.0.lock().unwrap().clone();
        String::from_utf8(bytes)
            .unwrap()
            .lines()
            .map(str::to_owned)
            .collect()
    }
}

impl io::Write for Captured {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn invalid_payloads_are_dropped_and_counted() {
    // The test body runs on this thread (`block_on`), and so does the decoding in `recv`.
    let log = Captured::default();
    let writer = log.clone();
    let _logging = tracing::subscriber::set_default(
        tracing_subscriber::fmt()
            .with_writer(move || writer.clone())
            .with_ansi(false)
            .with_max_level(tracing::Level::WARN)
            .finish(),
    );
    let (a, b) = pair().await;
    let mut poses = within("subscribe", b.subscribe::<Pose>(Topic::Pose, 16))
        .await
        .unwrap();
    let publisher = within("publisher", a.publisher::<Pose>(Topic::Pose, false))
        .await
        .unwrap();
    within("matched", publisher.wait_for_subscribers())
        .await
        .unwrap();
    let key = keys::pose(&spot());

    let noise = noise();
    assert!(codec::decode::<Pose>(&noise).is_err());
    let goal = Goal {
        stamp_ns: STAMP_NS,
        frame_id: "map".to_owned(),
        robot_id: "spot1".to_owned(),
        goal_id: "g1".to_owned(),
        x_m: 3.0,
        y_m: 4.0,
    };
    let nan_pose = pose(f64::NAN);
    // Raw puts on the same session, so they travel in order before the valid one.
    within("noise", a.session().put(&key, noise)).await.unwrap();
    within(
        "goal",
        a.session()
            .put(&key, codec::encode(&goal).unwrap())
            .encoding(CBOR),
    )
    .await
    .unwrap();
    within(
        "nan",
        a.session()
            .put(&key, codec::encode(&nan_pose).unwrap())
            .encoding(CBOR),
    )
    .await
    .unwrap();
    within("delete", a.session().delete(&key)).await.unwrap();
    let valid = pose(7.0);
    within("valid", publisher.put(&valid)).await.unwrap();

    let started = std::time::Instant::now();
    assert_eq!(within("recv", poses.recv()).await, Some(valid));
    let elapsed = started.elapsed();
    assert_eq!(poses.dropped(), 3, "noise, a goal and a NaN pose");
    assert_eq!(poses.try_recv(), None);

    // One warning naming the key and the first reason; the next two, within the same
    // second, are swallowed.
    let warnings: Vec<String> = log
        .lines()
        .into_iter()
        .filter(|l| l.contains("dropped an invalid payload"))
        .collect();
    assert!(!warnings.is_empty());
    let first = &warnings[0];
    assert!(
        first.contains("WARN")
            && first.contains("firefield/spot1/state/pose")
            && first.contains("CBOR decoding failed"),
        "{first}"
    );
    if elapsed < std::time::Duration::from_secs(1) {
        assert_eq!(warnings.len(), 1, "{warnings:#?}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn limits_apply_per_topic_on_receive_and_on_publish() {
    use firefield_bus::{Bus, BusConfig, KeyLimits};
    use firefield_proto::Limits;
    use firefield_proto::msg::Stop;

    let a = crate::common::listener().await;
    // b refuses goal ids longer than 4 characters on plan/goal, and only there.
    let limits = KeyLimits::from_toml("[topic.\"plan/goal\"]\nmax_id_chars = 4\n", "test").unwrap();
    assert_eq!(limits.for_topic(Topic::Goal).max_id_chars, 4);
    let mut cfg = BusConfig::loopback_test(spot());
    cfg.connect = within("locators", a.locators()).await;
    cfg.limits = limits;
    let b = within("open b", Bus::open(&cfg)).await.unwrap();
    let mut goals = within("goals", b.subscribe::<Goal>(Topic::Goal, 8))
        .await
        .unwrap();
    let mut fleet_goals = within("fleet goals", b.subscribe_fleet::<Goal>(Topic::Goal, 8))
        .await
        .unwrap();
    let mut stops = within("stops", b.subscribe::<Stop>(Topic::Stop, 8))
        .await
        .unwrap();
    let goal_out = within("goal publisher", a.publisher::<Goal>(Topic::Goal, false))
        .await
        .unwrap();
    let stop_out = within("stop publisher", a.publisher::<Stop>(Topic::Stop, false))
        .await
        .unwrap();
    within("goal matched", goal_out.wait_for_subscribers())
        .await
        .unwrap();
    within("stop matched", stop_out.wait_for_subscribers())
        .await
        .unwrap();

    let goal = |id: &str| Goal {
        stamp_ns: STAMP_NS,
        frame_id: "map".to_owned(),
        robot_id: "spot1".to_owned(),
        goal_id: id.to_owned(),
        x_m: 3.0,
        y_m: 4.0,
    };
    // a's default limits let the long id out; b drops it on both subscriptions.
    within("long goal", goal_out.put(&goal("goal-0001")))
        .await
        .unwrap();
    within("short goal", goal_out.put(&goal("g2")))
        .await
        .unwrap();
    let stop = Stop {
        stamp_ns: STAMP_NS,
        frame_id: "map".to_owned(),
        robot_id: "spot1".to_owned(),
        reason: "operator".to_owned(),
        goal_id: "goal-0001".to_owned(),
    };
    within("stop", stop_out.put(&stop)).await.unwrap();

    assert_eq!(within("goal", goals.recv()).await, Some(goal("g2")));
    assert_eq!(goals.dropped(), 1);
    assert_eq!(
        within("fleet goal", fleet_goals.recv()).await,
        Some(goal("g2"))
    );
    assert_eq!(fleet_goals.dropped(), 1);
    // plan/stop keeps the default limits: the same long goal id passes there.
    assert_eq!(within("stop", stops.recv()).await, Some(stop));
    assert_eq!(stops.dropped(), 0);

    // A publisher checks against its own key's limits before anything goes out.
    let tight_out = within(
        "b's goal publisher",
        b.publisher::<Goal>(Topic::Goal, false),
    )
    .await
    .unwrap();
    let refused = within("refused put", tight_out.put(&goal("goal-0003"))).await;
    assert!(
        refused
            .as_ref()
            .is_err_and(|e| e.to_string().contains("firefield/spot1/plan/goal")),
        "{refused:?}"
    );
    assert_eq!(*b.limits().for_topic(Topic::Stop), Limits::DEFAULT);
}
