//! A typed message crosses from one session to another, CBOR-encoded.

use firefield_bus::CBOR;
use firefield_proto::codec;
use firefield_proto::keys::{self, topic};
use firefield_proto::msg::{Header, Pose};
use zenoh::handlers::RingChannel;

use crate::common::{STAMP_NS, listener, pair, pose, spot, within};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_pose_put_on_one_session_arrives_decoded_on_the_other() {
    let (a, b) = pair().await;
    // A plain Zenoh subscriber beside the typed one, to look at the wire.
    let raw = within(
        "raw subscriber",
        b.session()
            .declare_subscriber(keys::pose(&spot()))
            .with(RingChannel::new(4)),
    )
    .await
    .unwrap();
    let mut poses = within("subscribe", b.subscribe(topic::POSE, 4))
        .await
        .unwrap();
    assert_eq!(poses.try_recv(), None, "nothing was published yet");
    let publisher = within("publisher", a.publisher(topic::POSE, false))
        .await
        .unwrap();
    assert_eq!(publisher.key(), "firefield/spot1/state/pose");
    within("a subscriber matches", publisher.wait_for_subscribers())
        .await
        .unwrap();
    assert!(
        within("matching", publisher.has_subscribers())
            .await
            .unwrap()
    );

    let sent = pose(1.5);
    within("put", publisher.put(&sent)).await.unwrap();

    assert_eq!(within("typed recv", poses.recv()).await, Some(sent.clone()));
    assert_eq!(poses.dropped(), 0);
    let sample = within("raw recv", raw.recv_async()).await.unwrap();
    assert_eq!(sample.key_expr().as_str(), "firefield/spot1/state/pose");
    assert_eq!(sample.encoding(), &CBOR);
    assert_eq!(sample.encoding().to_string(), "application/cbor");
    let bytes = sample.payload().to_bytes();
    assert_eq!(bytes.as_ref(), codec::encode(&sent).unwrap().as_slice());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_subscriber_keeps_the_newest_samples() {
    // One session: Zenoh hands a put to local subscribers before `put` returns, so all ten
    // are in the ring before the first `try_recv`.
    let a = listener().await;
    let mut poses = within("subscribe", a.subscribe(topic::POSE, 2))
        .await
        .unwrap();
    let publisher = within("publisher", a.publisher(topic::POSE, false))
        .await
        .unwrap();
    for i in 0..10 {
        within("put", publisher.put(&pose(f64::from(i))))
            .await
            .unwrap();
    }
    let mut seen = Vec::new();
    while let Some(msg) = poses.try_recv() {
        seen.push(msg.x_m);
    }
    assert_eq!(seen, [8.0, 9.0], "the two newest of ten");

    for i in 10..13 {
        within("put", publisher.put(&pose(f64::from(i))))
            .await
            .unwrap();
    }
    assert_eq!(poses.try_recv_latest().map(|p| p.x_m), Some(12.0));
    assert_eq!(poses.try_recv(), None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_publisher_refuses_invalid_messages() {
    let (a, _b) = pair().await;
    let publisher = within("publisher", a.publisher(topic::POSE, true))
        .await
        .unwrap();
    let e = within("nan", publisher.put(&pose(f64::NAN)))
        .await
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("refusing to publish on firefield/spot1/state/pose: x_m is NaN"),
        "{e}"
    );
    let other = firefield_proto::RobotId::new("spot2").unwrap();
    let foreign = Pose::new(Header::map(STAMP_NS, &other), 0.0, 0.0, 0.0, 0.0);
    let e = within("foreign", publisher.put(&foreign))
        .await
        .unwrap_err()
        .to_string();
    assert!(e.contains("robot_id") && e.contains("spot2"), "{e}");
    // Nothing refused was cached for late joiners.
    let mut late = within("subscribe", a.subscribe(topic::POSE, 1))
        .await
        .unwrap();
    assert_eq!(late.try_recv(), None);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fleet_subscriber_hears_every_robot() {
    let (a, b) = pair().await;
    let spot2 = firefield_proto::RobotId::new("spot2").unwrap();
    let a2 = a.with_robot(spot2.clone());
    assert_eq!(a2.robot_id(), &spot2);
    let mut fleet = within("subscribe", b.subscribe_fleet(topic::POSE, 8))
        .await
        .unwrap();
    assert_eq!(fleet.key(), "firefield/*/state/pose");
    let p1 = within("p1", a.publisher(topic::POSE, false)).await.unwrap();
    let p2 = within("p2", a2.publisher(topic::POSE, false))
        .await
        .unwrap();
    within("p1 matched", p1.wait_for_subscribers())
        .await
        .unwrap();
    within("p2 matched", p2.wait_for_subscribers())
        .await
        .unwrap();
    let from2 = Pose::new(Header::map(STAMP_NS, &spot2), 5.0, 6.0, 0.0, 0.0);
    within("put 1", p1.put(&pose(1.0))).await.unwrap();
    within("put 2", p2.put(&from2)).await.unwrap();
    let mut robots = vec![
        within("recv", fleet.recv()).await.unwrap().robot_id,
        within("recv", fleet.recv()).await.unwrap().robot_id,
    ];
    robots.sort();
    assert_eq!(robots, ["spot1", "spot2"]);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn recv_ends_when_the_session_closes() {
    let a = listener().await;
    let mut poses = within("subscribe", a.subscribe(topic::POSE, 1))
        .await
        .unwrap();
    let waiting = tokio::spawn(async move { poses.recv().await });
    within("close", a.close()).await;
    assert_eq!(within("recv ends", waiting).await.unwrap(), None);
}
