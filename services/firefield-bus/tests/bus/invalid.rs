//! Invalid payloads are dropped and counted; valid ones still get through.

use std::io;
use std::sync::{Arc, Mutex};

use firefield_bus::CBOR;
use firefield_proto::codec;
use firefield_proto::keys::{self, topic};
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
    let mut poses = within("subscribe", b.subscribe(topic::POSE, 16))
        .await
        .unwrap();
    let publisher = within("publisher", a.publisher(topic::POSE, false))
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
