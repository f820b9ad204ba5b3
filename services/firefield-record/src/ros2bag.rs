//! rosbag2 recordings in MCAP storage (docs/ros2.md, "Bags"): [`BagWriter`] writes one the way
//! `ros2 bag record -s mcap` does, so that `ros2 bag info`, the mcap ROS 2 readers and
//! rosbags open it; [`is_rosbag2`] tells a rosbag2 file from a firefield recording, which
//! [`crate::messages`] reads alike (zstd and lz4 chunks).
//!
//! The layout rosbag2_storage_mcap writes, and this writer follows:
//! - the header's profile is `ros2`;
//! - one schema per message type: its name is the ROS type (`nav_msgs/msg/OccupancyGrid`), its
//!   encoding `ros2msg`, its data the `.msg` text with every type it uses after a line of `=`
//!   and `MSG: pkg/Type`;
//! - one channel per topic: the topic name (`/firefield/occupancy`), message encoding `cdr`,
//!   metadata `offered_qos_profiles` (the publishers' QoS as rosbag2's YAML) and
//!   `topic_type_hash` (RIHS01);
//! - a message's log time is when it was received, its publish time when it was sent;
//! - a metadata record `rosbag2` whose `serialized_metadata` is the bag's `metadata.yaml`
//!   content (version 9), so the file alone is a complete bag.

use std::collections::{BTreeMap, HashMap};
use std::fmt::{self, Write as _};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use firefield_ros2::msg::{self, RosMessage};
use firefield_ros2::rmw::{Durability, History, Liveliness, Qos, Reliability, RmwDuration};

use crate::error::{RecordError, one_line};
use crate::info::Info;

/// The rosbag2 metadata version written (Jazzy's).
pub const METADATA_VERSION: u32 = 9;

/// Whether `info` describes a rosbag2 recording: its channels carry `cdr` (firefield's own
/// carry `cbor` and `json`).
#[must_use]
pub fn is_rosbag2(info: &Info) -> bool {
    !info.channels.is_empty() && info.channels.iter().any(|c| c.message_encoding == "cdr")
}

/// A topic of a [`BagWriter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BagTopic(u16);

#[derive(Debug)]
struct TopicStats {
    channel: u16,
    name: String,
    type_name: &'static str,
    type_hash: String,
    qos_yaml: String,
    messages: u64,
}

/// What a finished bag holds.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct BagStats {
    pub path: PathBuf,
    pub messages: u64,
    /// Messages per topic.
    pub topics: BTreeMap<String, u64>,
}

/// A rosbag2 MCAP file being written (see the module documentation). Chunks are
/// zstd-compressed, as `ros2 bag record` compresses them by default.
pub struct BagWriter {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    schemas: HashMap<&'static str, u16>,
    topics: Vec<TopicStats>,
    by_name: HashMap<String, BagTopic>,
    sequence: u32,
    first_ns: Option<u64>,
    last_ns: u64,
}

impl fmt::Debug for BagWriter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("BagWriter")
            .field("path", &self.path)
            .field("topics", &self.topics)
            .finish_non_exhaustive()
    }
}

impl BagWriter {
    /// Creates `path`, replacing any file there, and writes the header.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, RecordError> {
        let path = path.as_ref();
        let create_error = |e: &dyn fmt::Display| RecordError::Create {
            path: path.to_path_buf(),
            reason: one_line(e),
        };
        let file = File::create(path).map_err(|e| create_error(&e))?;
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("firefield ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(4 * 1024 * 1024))
            .create(BufWriter::new(file))
            .map_err(|e| create_error(&e))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            schemas: HashMap::new(),
            topics: Vec::new(),
            by_name: HashMap::new(),
            sequence: 0,
            first_ns: None,
            last_ns: 0,
        })
    }

    fn write_error(&self, e: impl fmt::Display) -> RecordError {
        RecordError::Write {
            path: self.path.clone(),
            reason: one_line(e),
        }
    }

    /// The topic `name` of type `M`, offered with `qos` (declared on first use; the same name
    /// with another type is an error, as in rosbag2).
    pub fn topic<M: RosMessage>(&mut self, name: &str, qos: &Qos) -> Result<BagTopic, RecordError> {
        if let Some(&topic) = self.by_name.get(name) {
            let known = self.topics[usize::from(topic.0)].type_name;
            if known != M::NAME {
                return Err(self.write_error(format!(
                    "topic {name} is already recorded as {known}, not {}",
                    M::NAME
                )));
            }
            return Ok(topic);
        }
        let schema = if let Some(&id) = self.schemas.get(M::NAME) {
            id
        } else {
            let text = msg::ros2msg_schema::<M>();
            let id = self
                .writer
                .add_schema(M::NAME, "ros2msg", text.as_bytes())
                .map_err(|e| self.write_error(e))?;
            self.schemas.insert(M::NAME, id);
            id
        };
        let type_hash = msg::type_hash::<M>();
        let qos_yaml = qos_profiles_yaml(std::slice::from_ref(qos));
        let metadata = BTreeMap::from([
            ("offered_qos_profiles".to_owned(), qos_yaml.clone()),
            ("topic_type_hash".to_owned(), type_hash.clone()),
        ]);
        let channel = self
            .writer
            .add_channel(schema, name, "cdr", &metadata)
            .map_err(|e| self.write_error(e))?;
        let topic = BagTopic(
            u16::try_from(self.topics.len())
                .map_err(|_| self.write_error("more than 65535 topics in one bag"))?,
        );
        self.topics.push(TopicStats {
            channel,
            name: name.to_owned(),
            type_name: M::NAME,
            type_hash,
            qos_yaml,
            messages: 0,
        });
        self.by_name.insert(name.to_owned(), topic);
        Ok(topic)
    }

    /// Writes one CDR payload (encapsulation header included) on `topic`.
    pub fn write_cdr(
        &mut self,
        topic: BagTopic,
        cdr: &[u8],
        log_time_ns: u64,
        publish_time_ns: u64,
    ) -> Result<(), RecordError> {
        let index = usize::from(topic.0);
        let Some(channel_id) = self.topics.get(index).map(|t| t.channel) else {
            return Err(self.write_error("no such topic in this bag"));
        };
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        self.writer
            .write_to_known_channel(&header, cdr)
            .map_err(|e| self.write_error(e))?;
        self.topics[index].messages += 1;
        self.first_ns = Some(self.first_ns.map_or(log_time_ns, |t| t.min(log_time_ns)));
        self.last_ns = self.last_ns.max(log_time_ns);
        Ok(())
    }

    /// Encodes `m` and writes it on `topic`.
    pub fn write<M: RosMessage>(
        &mut self,
        topic: BagTopic,
        m: &M,
        log_time_ns: u64,
        publish_time_ns: u64,
    ) -> Result<(), RecordError> {
        let cdr = msg::encode(m).map_err(|e| self.write_error(e))?;
        self.write_cdr(topic, &cdr, log_time_ns, publish_time_ns)
    }

    /// Finishes the current chunk, so that the file is readable up to here.
    pub fn flush(&mut self) -> Result<(), RecordError> {
        self.writer.flush().map_err(|e| self.write_error(e))
    }

    /// Writes the `rosbag2` metadata record and the summary, and closes the file.
    pub fn finish(mut self) -> Result<BagStats, RecordError> {
        let yaml = self.metadata_yaml();
        let metadata = mcap::records::Metadata {
            name: "rosbag2".to_owned(),
            metadata: BTreeMap::from([("serialized_metadata".to_owned(), yaml)]),
        };
        self.writer
            .write_metadata(&metadata)
            .map_err(|e| self.write_error(e))?;
        self.writer.finish().map_err(|e| self.write_error(e))?;
        let topics: BTreeMap<String, u64> = self
            .topics
            .iter()
            .map(|t| (t.name.clone(), t.messages))
            .collect();
        Ok(BagStats {
            path: self.path.clone(),
            messages: topics.values().sum(),
            topics,
        })
    }

    /// The bag's `metadata.yaml` content (`rosbag2_bagfile_information`'s value).
    fn metadata_yaml(&self) -> String {
        let start = self.first_ns.unwrap_or(0);
        let duration = self.last_ns.saturating_sub(start);
        let count: u64 = self.topics.iter().map(|t| t.messages).sum();
        let file_name = self
            .path
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        let mut y = String::new();
        // `write!` to a String cannot fail.
        let _ = writeln!(y, "version: {METADATA_VERSION}");
        let _ = writeln!(y, "storage_identifier: mcap");
        let _ = writeln!(y, "duration:\n  nanoseconds: {duration}");
        let _ = writeln!(y, "starting_time:\n  nanoseconds_since_epoch: {start}");
        let _ = writeln!(y, "message_count: {count}");
        if self.topics.is_empty() {
            let _ = writeln!(y, "topics_with_message_count: []");
        } else {
            let _ = writeln!(y, "topics_with_message_count:");
        }
        for t in &self.topics {
            let _ = writeln!(y, "  - topic_metadata:");
            let _ = writeln!(y, "      name: {}", yaml_string(&t.name));
            let _ = writeln!(y, "      type: {}", t.type_name);
            let _ = writeln!(y, "      serialization_format: cdr");
            let _ = writeln!(
                y,
                "      offered_qos_profiles: {}",
                yaml_string(&t.qos_yaml)
            );
            let _ = writeln!(y, "      type_description_hash: {}", t.type_hash);
            let _ = writeln!(y, "    message_count: {}", t.messages);
        }
        let _ = writeln!(y, "compression_format: \"\"");
        let _ = writeln!(y, "compression_mode: \"\"");
        let _ = writeln!(y, "relative_file_paths:\n  - {}", yaml_string(&file_name));
        let _ = writeln!(y, "files:");
        let _ = writeln!(y, "  - path: {}", yaml_string(&file_name));
        let _ = writeln!(
            y,
            "    starting_time:\n      nanoseconds_since_epoch: {start}"
        );
        let _ = writeln!(y, "    duration:\n      nanoseconds: {duration}");
        let _ = writeln!(y, "    message_count: {count}");
        let _ = writeln!(y, "custom_data: ~");
        let _ = write!(y, "ros_distro: jazzy");
        y
    }
}

/// A YAML double-quoted scalar.
fn yaml_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            c if c.is_control() => {
                let _ = write!(out, "\\u{:04x}", u32::from(c));
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// `offered_qos_profiles` as rosbag2 (metadata version 9) writes it: a YAML list of profiles
/// with the policies by name.
#[must_use]
pub fn qos_profiles_yaml(profiles: &[Qos]) -> String {
    let mut y = String::new();
    for q in profiles {
        let history = match q.history {
            History::SystemDefault => "system_default",
            History::KeepLast => "keep_last",
            History::KeepAll => "keep_all",
        };
        let reliability = match q.reliability {
            Reliability::SystemDefault => "system_default",
            Reliability::Reliable => "reliable",
            Reliability::BestEffort => "best_effort",
        };
        let durability = match q.durability {
            Durability::SystemDefault => "system_default",
            Durability::TransientLocal => "transient_local",
            Durability::Volatile => "volatile",
        };
        let liveliness = match q.liveliness {
            Liveliness::SystemDefault => "system_default",
            Liveliness::Automatic => "automatic",
            Liveliness::ManualByTopic => "manual_by_topic",
        };
        // Unspecified durations are infinite (rmw_zenoh_cpp's reading of them).
        let time = |d: RmwDuration| {
            let d = if d == RmwDuration::UNSPECIFIED {
                RmwDuration::INFINITE
            } else {
                d
            };
            format!("\n    sec: {}\n    nsec: {}", d.sec, d.nsec)
        };
        let _ = writeln!(y, "- history: {history}");
        let _ = writeln!(y, "  depth: {}", q.depth);
        let _ = writeln!(y, "  reliability: {reliability}");
        let _ = writeln!(y, "  durability: {durability}");
        let _ = writeln!(y, "  deadline:{}", time(q.deadline));
        let _ = writeln!(y, "  lifespan:{}", time(q.lifespan));
        let _ = writeln!(y, "  liveliness: {liveliness}");
        let _ = writeln!(y, "  liveliness_lease_duration:{}", time(q.lease));
        let _ = writeln!(y, "  avoid_ros_namespace_conventions: false");
    }
    y
}
