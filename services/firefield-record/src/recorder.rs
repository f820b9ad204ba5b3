//! [`Recorder`]: subscribes a key expression and writes every sample into an MCAP file.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use firefield_bus::{Bus, Clock, RawSubscriber, WallClock};
use firefield_proto::keys;

use crate::error::{RecordError, one_line};
use crate::schema::{self, MESSAGE_ENCODING, SCHEMA_ENCODING};

/// How a [`Recorder`] subscribes and writes.
#[derive(Clone)]
pub struct RecordOptions {
    /// The key expression subscribed (default `firefield/**`).
    pub keys: String,
    /// Samples queued between Zenoh and the writer thread (at least 1, default 1024). When the
    /// queue is full the sample is dropped and counted in [`RecordStats::dropped`]: a slow
    /// disk never stalls the Zenoh session.
    pub capacity: usize,
    /// The longest time a received message stays in an unfinished chunk (default 1 s): a
    /// recorder killed at any moment leaves a file readable up to that long ago.
    pub flush_interval: Duration,
    /// Where log times (receive times) come from (default the wall clock).
    pub clock: Arc<dyn Clock>,
    /// Write the Foxglove visualisation channels beside the wire ones (default `true`).
    pub foxglove: bool,
}

impl fmt::Debug for RecordOptions {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("RecordOptions")
            .field("keys", &self.keys)
            .field("capacity", &self.capacity)
            .field("flush_interval", &self.flush_interval)
            .field("foxglove", &self.foxglove)
            .finish_non_exhaustive()
    }
}

impl Default for RecordOptions {
    fn default() -> Self {
        Self {
            keys: keys::fleet_all(),
            capacity: 1024,
            flush_interval: Duration::from_secs(1),
            clock: Arc::new(WallClock),
            foxglove: true,
        }
    }
}

/// What a finished recording holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordStats {
    /// The file written.
    pub path: PathBuf,
    /// Messages written on the wire (`cbor`) channels.
    pub messages: u64,
    /// Messages written on the Foxglove visualisation channels.
    pub foxglove_messages: u64,
    /// Channels (distinct keys) written.
    pub channels: usize,
    /// Samples lost because the queue to the writer was full.
    pub dropped: u64,
    /// Delete samples, which carry no payload and are not recorded.
    pub deletes: u64,
}

enum Event {
    Sample {
        key: String,
        payload: Vec<u8>,
        log_time_ns: u64,
    },
    Delete,
    Stop,
}

/// Records everything published on a key expression into one MCAP file.
///
/// Each key becomes a channel (topic = the key, message encoding `cbor`, the exact wire bytes)
/// with the JSON Schema of its proto type; log time is the receive time on the
/// [`RecordOptions::clock`], publish time the message's `stamp_ns` (0 when it has none).
/// Chunks are lz4-compressed and finished at least every [`RecordOptions::flush_interval`];
/// [`Recorder::stop`] writes the summary section (dropping the recorder also finishes the file,
/// in the background, with no report). A file is written by one thread of its own, so the
/// async runtime never waits on the disk.
pub struct Recorder {
    path: PathBuf,
    subscriber: RawSubscriber,
    events: SyncSender<Event>,
    dropped: Arc<AtomicU64>,
    thread: JoinHandle<Result<RecordStats, RecordError>>,
}

impl fmt::Debug for Recorder {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .field("keys", &self.subscriber.key())
            .finish_non_exhaustive()
    }
}

impl Recorder {
    /// Creates `path` (replacing any file there) and starts recording `options.keys` on
    /// `bus`'s session. Returns once the subscriber is declared.
    pub async fn start(
        bus: &Bus,
        path: impl AsRef<Path>,
        options: RecordOptions,
    ) -> Result<Self, RecordError> {
        let path = path.as_ref().to_path_buf();
        let mut sink = McapWriter::create(&path)?;
        sink.set_foxglove(options.foxglove);
        let (events, receiver) = std::sync::mpsc::sync_channel(options.capacity.max(1));
        let dropped = Arc::new(AtomicU64::new(0));
        let flush_interval = options.flush_interval;
        let thread = std::thread::Builder::new()
            .name("firefield-record".to_owned())
            .spawn(move || sink.run(&receiver, flush_interval))
            .map_err(|e| RecordError::Create {
                path: path.clone(),
                reason: format!("cannot start the writer thread: {}", one_line(e)),
            })?;
        let (tx, lost, clock) = (events.clone(), Arc::clone(&dropped), options.clock);
        let subscriber = bus
            .subscribe_raw(options.keys.clone(), move |sample| {
                let event = match sample.payload {
                    None => Event::Delete,
                    Some(payload) => Event::Sample {
                        key: sample.key,
                        payload,
                        log_time_ns: clock.now_ns(),
                    },
                };
                match tx.try_send(event) {
                    Err(TrySendError::Full(_)) => {
                        let n = lost.fetch_add(1, Ordering::Relaxed) + 1;
                        if n.is_power_of_two() {
                            tracing::warn!(dropped = n, "recorder queue full, samples dropped");
                        }
                    }
                    // Disconnected: the writer thread has stopped on an error, which `stop`
                    // reports.
                    Ok(()) | Err(TrySendError::Disconnected(_)) => {}
                }
            })
            .await;
        let subscriber = match subscriber {
            Ok(subscriber) => subscriber,
            Err(e) => {
                let _ = events.send(Event::Stop);
                let _ = thread.join();
                return Err(RecordError::Subscribe {
                    key: options.keys,
                    reason: e.to_string(),
                });
            }
        };
        tracing::info!(path = %path.display(), keys = %options.keys, "recording");
        Ok(Self {
            path,
            subscriber,
            events,
            dropped,
            thread,
        })
    }

    /// The file being written.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Stops subscribing, writes what is queued, and finishes the file (summary section,
    /// footer).
    pub async fn stop(self) -> Result<RecordStats, RecordError> {
        let Self {
            path,
            subscriber,
            events,
            dropped,
            thread,
        } = self;
        if let Err(e) = subscriber.close().await {
            tracing::warn!(path = %path.display(), error = %e, "cannot undeclare the recorder's subscriber");
        }
        let joined = tokio::task::spawn_blocking(move || {
            // Blocks while the queue is full, which the writer thread is draining; fails only
            // when the thread has already ended, whose result is read below.
            let _ = events.send(Event::Stop);
            thread.join()
        })
        .await;
        let mut stats = match joined {
            Ok(Ok(result)) => result?,
            Ok(Err(_)) | Err(_) => return Err(RecordError::Aborted { path }),
        };
        stats.dropped = dropped.load(Ordering::Relaxed);
        tracing::info!(path = %stats.path.display(), messages = stats.messages, "recording finished");
        Ok(stats)
    }
}

/// An MCAP file being written the way the [`Recorder`] writes it: one `cbor` channel per key
/// (the exact wire bytes, the JSON Schema of the key's proto type), beside it the Foxglove
/// visualisation channels ([`crate::foxglove`]), lz4 chunks. [`McapWriter::write`] takes the
/// log time as given, so a replay can record on its own clock; the caller flushes
/// ([`McapWriter::flush`]) as often as it wants the file readable.
pub struct McapWriter {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: HashMap<String, u16>,
    foxglove_channels: HashMap<String, u16>,
    foxglove_schemas: HashMap<crate::foxglove::Schema, u16>,
    /// The grids assembled from full grids and windowed updates, for their Foxglove channels.
    grid_frames: crate::foxglove::GridFrames,
    foxglove: bool,
    sequence: u32,
    messages: u64,
    foxglove_messages: u64,
    deletes: u64,
}

impl fmt::Debug for McapWriter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("McapWriter")
            .field("path", &self.path)
            .field("messages", &self.messages)
            .finish_non_exhaustive()
    }
}

/// The options of every file this crate writes: chunked, lz4-compressed, a chunk closed at
/// 4 MiB uncompressed at the latest.
pub(crate) fn write_options() -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .profile("firefield")
        .compression(Some(mcap::Compression::Lz4))
        .chunk_size(Some(4 * 1024 * 1024))
}

impl McapWriter {
    /// Creates `path`, replacing any file there, and writes the header.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, RecordError> {
        let path = path.as_ref();
        let create_error = |e: &dyn fmt::Display| RecordError::Create {
            path: path.to_path_buf(),
            reason: one_line(e),
        };
        let file = File::create(path).map_err(|e| create_error(&e))?;
        let writer = write_options()
            .create(BufWriter::new(file))
            .map_err(|e| create_error(&e))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            channels: HashMap::new(),
            foxglove_channels: HashMap::new(),
            foxglove_schemas: HashMap::new(),
            grid_frames: crate::foxglove::GridFrames::default(),
            foxglove: true,
            sequence: 0,
            messages: 0,
            foxglove_messages: 0,
            deletes: 0,
        })
    }

    /// The file being written.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether to write the Foxglove visualisation channels (on by default).
    pub fn set_foxglove(&mut self, on: bool) {
        self.foxglove = on;
    }

    /// Messages written on the `cbor` channels (the Foxglove ones not counted).
    #[must_use]
    pub fn messages(&self) -> u64 {
        self.messages
    }

    fn write_error(&self, e: impl fmt::Display) -> RecordError {
        RecordError::Write {
            path: self.path.clone(),
            reason: one_line(e),
        }
    }

    /// Writes events until told to stop; a chunk is finished once its oldest message is
    /// `flush_interval` old (and never sooner than needed: an idle recorder just waits).
    fn run(
        mut self,
        events: &Receiver<Event>,
        flush_interval: Duration,
    ) -> Result<RecordStats, RecordError> {
        // When the unfinished chunk must be finished; `None` while it is empty.
        let mut flush_at: Option<Instant> = None;
        loop {
            let event = match flush_at {
                None => events.recv().map_err(|_| RecvTimeoutError::Disconnected),
                Some(at) => events.recv_timeout(at.saturating_duration_since(Instant::now())),
            };
            match event {
                Ok(Event::Sample {
                    key,
                    payload,
                    log_time_ns,
                }) => {
                    self.write(&key, &payload, log_time_ns)?;
                    flush_at.get_or_insert_with(|| Instant::now() + flush_interval);
                }
                Ok(Event::Delete) => self.deletes += 1,
                Ok(Event::Stop) | Err(RecvTimeoutError::Disconnected) => break,
                Err(RecvTimeoutError::Timeout) => {}
            }
            if flush_at.is_some_and(|at| Instant::now() >= at) {
                self.flush()?;
                flush_at = None;
            }
        }
        self.finish()
    }

    /// Finishes the open chunk, so that everything written so far is readable from the file.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.writer.flush().map_err(|e| self.write_error(e))
    }

    /// Writes the sample `payload` received on `key` at `log_time_ns` (publish time: its
    /// `stamp_ns`), and the Foxglove messages that show it.
    pub fn write(
        &mut self,
        key: &str,
        payload: &[u8],
        log_time_ns: u64,
    ) -> Result<(), RecordError> {
        let channel_id = if let Some(&id) = self.channels.get(key) {
            id
        } else {
            let schema_id = match schema::for_key(key) {
                Some((name, data)) => self
                    .writer
                    .add_schema(name, SCHEMA_ENCODING, &data)
                    .map_err(|e| self.write_error(e))?,
                None => 0,
            };
            let id = self
                .writer
                .add_channel(schema_id, key, MESSAGE_ENCODING, &BTreeMap::new())
                .map_err(|e| self.write_error(e))?;
            self.channels.insert(key.to_owned(), id);
            id
        };
        let publish_time = stamp_ns(payload).unwrap_or(0);
        self.write_record(channel_id, log_time_ns, publish_time, payload)?;
        self.messages += 1;
        if !self.foxglove {
            return Ok(());
        }
        for derived in self.grid_frames.derive(key, payload) {
            let channel_id = self.foxglove_channel(&derived.topic, derived.schema)?;
            let bytes = derived.message.to_string().into_bytes();
            self.write_record(channel_id, log_time_ns, publish_time, &bytes)?;
            self.foxglove_messages += 1;
        }
        Ok(())
    }

    fn write_record(
        &mut self,
        channel_id: u16,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time,
            publish_time,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| self.write_error(e))?;
        self.sequence = self.sequence.wrapping_add(1);
        Ok(())
    }

    fn foxglove_channel(
        &mut self,
        topic: &str,
        schema: crate::foxglove::Schema,
    ) -> Result<u16, RecordError> {
        if let Some(&id) = self.foxglove_channels.get(topic) {
            return Ok(id);
        }
        let schema_id = if let Some(&id) = self.foxglove_schemas.get(&schema) {
            id
        } else {
            let id = self
                .writer
                .add_schema(
                    schema.name(),
                    SCHEMA_ENCODING,
                    schema.json_schema().as_bytes(),
                )
                .map_err(|e| self.write_error(e))?;
            self.foxglove_schemas.insert(schema, id);
            id
        };
        let id = self
            .writer
            .add_channel(
                schema_id,
                topic,
                crate::foxglove::MESSAGE_ENCODING,
                &BTreeMap::new(),
            )
            .map_err(|e| self.write_error(e))?;
        self.foxglove_channels.insert(topic.to_owned(), id);
        Ok(id)
    }

    /// Writes the summary section and the footer, and syncs the file to disk.
    pub fn finish(mut self) -> Result<RecordStats, RecordError> {
        self.writer.finish().map_err(|e| self.write_error(e))?;
        let Self {
            path,
            writer,
            channels,
            messages,
            foxglove_messages,
            deletes,
            ..
        } = self;
        let file = writer
            .into_inner()
            .into_inner()
            .map_err(|e| RecordError::Write {
                path: path.clone(),
                reason: one_line(e.error()),
            })?;
        file.sync_all().map_err(|e| RecordError::Write {
            path: path.clone(),
            reason: one_line(e),
        })?;
        Ok(RecordStats {
            path,
            messages,
            foxglove_messages,
            channels: channels.len(),
            dropped: 0,
            deletes,
        })
    }
}

/// The `stamp_ns` field of a CBOR map, if the payload is one and has it as an unsigned integer.
#[must_use]
pub fn stamp_ns(payload: &[u8]) -> Option<u64> {
    #[derive(serde::Deserialize)]
    struct Stamp {
        stamp_ns: Option<u64>,
    }
    ciborium::de::from_reader::<Stamp, _>(payload)
        .ok()
        .and_then(|s| s.stamp_ns)
}
