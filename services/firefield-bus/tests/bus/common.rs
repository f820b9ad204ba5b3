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

/// The keys of the liveliness tokens matching `pattern` that `bus` sees, sorted.
pub async fn liveliness_keys(bus: &Bus, pattern: &str) -> Vec<String> {
    let replies = within("liveliness get", bus.session().liveliness().get(pattern))
        .await
        .unwrap();
    let mut found = Vec::new();
    while let Ok(reply) = within("liveliness reply", replies.recv_async()).await {
        if let Ok(sample) = reply.result() {
            found.push(sample.key_expr().as_str().to_owned());
        }
    }
    found.sort();
    found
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
    connect_through(to, locators).await
}

/// A session connected to `to` through `locators` (`to`'s, or a relay's to it), once `to` is
/// its peer.
async fn connect_through(to: &Bus, locators: Vec<String>) -> Bus {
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

/// A session connected to `to` through a TCP relay on loopback that carries `to`'s bytes to it
/// at `bytes_per_s` at most (a slow radio link), and its own bytes to `to` unthrottled; once
/// `to` is its peer.
pub async fn connect_slowly(to: &Bus, bytes_per_s: f64) -> Bus {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let target = within("locators", to.locators()).await[0]
        .trim_start_matches("tcp/")
        .to_owned();
    let relay = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = relay.local_addr().unwrap().port();
    tokio::spawn(async move {
        let (near, _) = relay.accept().await.unwrap();
        let far = tokio::net::TcpStream::connect(target).await.unwrap();
        let (mut near_rx, mut near_tx) = near.into_split();
        let (mut far_rx, mut far_tx) = far.into_split();
        tokio::spawn(async move {
            let _ = tokio::io::copy(&mut near_rx, &mut far_tx).await;
        });
        // `to`'s bytes, 16 kB at a time, each chunk held until the rate allows it.
        let mut chunk = vec![0_u8; 16 * 1024];
        let mut due = tokio::time::Instant::now();
        while let Ok(n) = far_rx.read(&mut chunk).await {
            if n == 0 || near_tx.write_all(&chunk[..n]).await.is_err() {
                break;
            }
            due += Duration::from_secs_f64(n as f64 / bytes_per_s);
            tokio::time::sleep_until(due).await;
        }
    });
    connect_through(to, vec![format!("tcp/127.0.0.1:{port}")]).await
}
