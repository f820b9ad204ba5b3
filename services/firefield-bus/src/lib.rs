//! The small Zenoh layer every firefield service uses (docs/protocol.md): open a session from a
//! Zenoh JSON5 file plus command-line endpoints, publish and subscribe typed messages through the
//! one proto codec, keep the latest state for late joiners, declare liveliness, and share a clock,
//! logging and shutdown.
//!
//! ```no_run
//! # async fn demo() -> Result<(), firefield_bus::BusError> {
//! use firefield_bus::{Bus, BusConfig};
//! use firefield_proto::{keys::{Service, topic}, msg::Pose, RobotId};
//!
//! # let spot = RobotId::new("spot1").unwrap();
//! let bus = Bus::open(&BusConfig::new(spot)).await?;
//! let _alive = bus.alive(Service::Planner).await?;
//! let mut poses = bus.subscribe(topic::POSE, 1).await?;
//! while let Some(pose) = poses.recv().await {
//!     // plan from `pose` ...
//! #   let _ = pose;
//! }
//! # Ok(()) }
//! ```
//!
//! Late joiners: a publisher declared with `latest = true` keeps its last payload and answers
//! Zenoh queries on its own key with it; [`Bus::subscribe`] declares the subscriber, then
//! queries the key, and delivers the answers (newest per key) before the live samples. Any
//! Zenoh client gets the current state with a plain `get` on the key.

#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used))]

mod bus;
mod clock;
mod config;
mod error;
mod grid_subscriber;
mod key_limits;
mod limiter;
mod process;
mod raw;
pub mod ros2;
pub mod tls;

pub use bus::{AliveToken, Bus, CBOR, Payload, Publisher, Subscriber};
pub use clock::{Clock, SimClock, WallClock};
pub use config::{BusConfig, DEFAULT_HISTORY_TIMEOUT, MODES, PROTOCOLS};
pub use error::BusError;
pub use grid_subscriber::{GridSubscriber, RESYNC_GRACE, RESYNC_MIN_INTERVAL};
pub use key_limits::KeyLimits;
pub use process::{init_tracing, shutdown_signal};
pub use raw::{RawPublisher, RawSample, RawSubscriber};
