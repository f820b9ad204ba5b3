//! Shared helpers: bounded waits and pairs of connected sessions.

use std::future::{Future, IntoFuture};
use std::time::Duration;

use firefield_bus::{Bus, BusConfig};
use firefield_proto::RobotId;
use firefield_proto::msg::{Header, Pose};

/// The longest any single step may take before the test fails.
pub const STEP: Duration = Duration::from_secs(10);

/// A stamp in 2023, as a real message would carry.
pub const STAMP_NS: u64 = 1_700_000_000_000_000_000;

/// Awaits `future` (or a Zenoh builder), failing the test after [`STEP`].
pub async fn within<F: IntoFuture>(what: &str, future: F) -> F::Output {
    tokio::time::timeout(STEP, future.into_future())
        .await
        .unwrap_or_else(|elapsed| panic!("{what}: {elapsed} ({STEP:?})"))
}

/// Polls `check` until it returns `Some`, failing the test after [`STEP`]. For states that
/// Zenoh offers no notification for (peer lists, liveliness queries).
pub async fn eventually<T, F, Fut>(what: &str, mut check: F) -> T
where
    F: FnMut() -> Fut,
    Fut: Future<Output = Option<T>>,
{
    within(what, async {
        loop {
            if let Some(value) = check().await {
                return value;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await
}

pub fn spot() -> RobotId {
    RobotId::new("spot1").unwrap()
}

pub fn pose(x_m: f64) -> Pose {
    Pose::new(Header::map(STAMP_NS, &spot()), x_m, -2.0, 0.3, 0.7)
}

/// A session listening on `tcp/127.0.0.1:0`.
pub async fn listener() -> Bus {
    within(
        "open listener",
        Bus::open(&BusConfig::loopback_test(spot())),
    )
    .await
    .unwrap()
}

/// A session connected to `to` through the locator `to` reports, once `to` is its peer.
pub async fn connect_to(to: &Bus) -> Bus {
    let locators = within("locators", to.locators()).await;
    assert!(
        locators.iter().all(|l| l.starts_with("tcp/127.0.0.1:")) && !locators.is_empty(),
        "{locators:?}"
    );
    assert!(
        !locators[0].ends_with(":0"),
        "the chosen port: {locators:?}"
    );
    let mut cfg = BusConfig::loopback_test(spot());
    cfg.connect = locators;
    let bus = within("open connector", Bus::open(&cfg)).await.unwrap();
    let target = to.session().zid();
    eventually("the sessions see each other", || async {
        let peers: Vec<_> = bus.session().info().peers_zid().await.collect();
        peers.contains(&target).then_some(())
    })
    .await;
    bus
}

/// Two connected sessions: `(listener, connector)`.
pub async fn pair() -> (Bus, Bus) {
    let a = listener().await;
    let b = connect_to(&a).await;
    (a, b)
}
