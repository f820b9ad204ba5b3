//! Per-topic payload limits ([`firefield_bus::KeyLimits`]) on real Zenoh sessions.
//!
//! A binary of its own: the test drops payloads, which logs through the same `tracing`
//! callsite that `bus`'s `invalid` test captures with a thread-local subscriber, and tracing's
//! callsite interest cache does not survive two threads registering it at once.

#![allow(clippy::unwrap_used, clippy::expect_used)]

#[path = "bus/common.rs"]
#[allow(dead_code)]
mod common;

use firefield_proto::keys::Topic;
use firefield_proto::keys::topic;
use firefield_proto::msg::Goal;

use crate::common::{STAMP_NS, spot, within};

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
    let mut goals = within("goals", b.subscribe(topic::GOAL, 8)).await.unwrap();
    let mut fleet_goals = within("fleet goals", b.subscribe_fleet(topic::GOAL, 8))
        .await
        .unwrap();
    let mut stops = within("stops", b.subscribe(topic::STOP, 8)).await.unwrap();
    let goal_out = within("goal publisher", a.publisher(topic::GOAL, false))
        .await
        .unwrap();
    let stop_out = within("stop publisher", a.publisher(topic::STOP, false))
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
    let tight_out = within("b's goal publisher", b.publisher(topic::GOAL, false))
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
