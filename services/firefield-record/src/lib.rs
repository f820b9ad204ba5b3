//! The firefield recorder (docs/operations.md, "Recording and replay"): every sample published
//! under `firefield/**` into an MCAP file that Foxglove and the `mcap` tools read.
//!
//! - [`Recorder`] subscribes a key expression on a [`firefield_bus::Bus`]'s session and writes
//!   one channel per key (topic = the key, message encoding `cbor`, the exact wire bytes), a
//!   JSON Schema per proto type ([`schema`]), log time = receive time, publish time = the
//!   message's `stamp_ns`; chunks are lz4-compressed and finished at least every second, so a
//!   recorder killed mid-mission leaves a file readable up to its last second.
//! - [`info`] tells what a file holds (channels, counts, times), like `mcap info`.
//! - [`recover`] rewrites a truncated or unfinished file into a complete one.
//! - [`foxglove`]: beside the wire channels, visualisation channels that Foxglove renders with
//!   no plugin (grids, fires, path, robot, thermal cloud, the robot's transform).
//! - [`messages`] reads a recording back in order (for replay); [`McapWriter`] writes one the
//!   way the recorder does, on a clock of the caller's.
//! - [`ros2bag`]: rosbag2 recordings in MCAP storage (`ros2 bag record -s mcap`), written by
//!   `firefield record --ros2` and replayed by `firefield replay`.
//!
//! ```no_run
//! # async fn demo(bus: &firefield_bus::Bus) -> Result<(), firefield_record::RecordError> {
//! use firefield_record::{RecordOptions, Recorder};
//! let recorder = Recorder::start(bus, "mission.mcap", RecordOptions::default()).await?;
//! // ... the mission ...
//! let stats = recorder.stop().await?;
//! let info = firefield_record::info(&stats.path)?;
//! assert_eq!(info.message_count, stats.messages + stats.foxglove_messages);
//! # Ok(()) }
//! ```

#![cfg_attr(test, allow(clippy::unwrap_used, clippy::expect_used))]

mod bag_recorder;
mod error;
pub mod foxglove;
mod info;
mod read;
mod recorder;
pub mod ros2bag;
pub mod schema;

pub use bag_recorder::{BagRecordOptions, BagRecorder};
pub use error::RecordError;
pub use info::{ChannelInfo, Info, RecoverStats, info, recover, recover_with_progress};
pub use read::{Messages, Recorded, RecordedSchema, messages};
pub use recorder::{McapWriter, RecordOptions, RecordStats, Recorder, stamp_ns};
