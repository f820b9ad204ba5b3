//! [`Messages`]: the messages of a recording in file order (the order they were received), as
//! far as the file is readable.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{RecordError, one_line};

/// One recorded message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recorded {
    /// The channel's topic: a Zenoh key, or a `/foxglove/...` visualisation topic.
    pub topic: String,
    /// The channel's message encoding (`cbor`, `json`).
    pub message_encoding: String,
    /// When it was received, ns since the Unix epoch (on the recorder's clock).
    pub log_time_ns: u64,
    /// Its `stamp_ns` (0 when it has none).
    pub publish_time_ns: u64,
    /// The exact bytes recorded.
    pub data: Vec<u8>,
    /// The channel's schema, if it has one (shared by the channel's messages).
    pub schema: Option<Arc<RecordedSchema>>,
}

/// A channel's schema.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordedSchema {
    /// The proto type (`Grid`) on a wire channel, `foxglove.Grid` on a visualisation one.
    pub name: String,
    /// `jsonschema`.
    pub encoding: String,
    /// The schema itself.
    pub data: Vec<u8>,
}

/// A file that counts the bytes read from it (for progress).
pub(crate) struct Counting {
    pub(crate) file: File,
    pub(crate) read: Arc<AtomicU64>,
}

impl Read for Counting {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.file.read(buf)?;
        self.read.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
}

/// The messages of a file, in file order. A file cut short ends with one `Err` saying where
/// reading stopped; a file that is not MCAP at all fails at the first item.
pub struct Messages {
    path: PathBuf,
    inner: mcap::io::MessageReader<BufReader<Counting>>,
    read: u64,
    done: bool,
    bytes_read: Arc<AtomicU64>,
    total_bytes: u64,
    schemas: HashMap<u16, Arc<RecordedSchema>>,
}

impl std::fmt::Debug for Messages {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Messages")
            .field("path", &self.path)
            .field("read", &self.read)
            .finish_non_exhaustive()
    }
}

/// Opens `path` for reading its messages in order (streaming: memory does not grow with the
/// file).
pub fn messages(path: impl AsRef<Path>) -> Result<Messages, RecordError> {
    let path = path.as_ref();
    let file = File::open(path).map_err(|e| RecordError::Read {
        path: path.to_path_buf(),
        reason: one_line(e),
    })?;
    let total_bytes = file.metadata().map_or(0, |m| m.len());
    let bytes_read = Arc::new(AtomicU64::new(0));
    let counting = Counting {
        file,
        read: Arc::clone(&bytes_read),
    };
    Ok(Messages {
        path: path.to_path_buf(),
        inner: mcap::io::MessageReader::new_with_options(
            BufReader::new(counting),
            crate::info::tolerant(),
        ),
        read: 0,
        done: false,
        bytes_read,
        total_bytes,
        schemas: HashMap::new(),
    })
}

impl Messages {
    /// Bytes of the file read so far (ahead of the messages returned by at most a buffer).
    #[must_use]
    pub fn bytes_read(&self) -> u64 {
        self.bytes_read.load(Ordering::Relaxed)
    }

    /// The file's size.
    #[must_use]
    pub fn total_bytes(&self) -> u64 {
        self.total_bytes
    }
}

impl Iterator for Messages {
    type Item = Result<Recorded, RecordError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        match self.inner.next()? {
            Ok(m) => {
                self.read += 1;
                let schema = m.channel.schema.as_ref().map(|s| {
                    Arc::clone(self.schemas.entry(m.channel.id).or_insert_with(|| {
                        Arc::new(RecordedSchema {
                            name: s.name.clone(),
                            encoding: s.encoding.clone(),
                            data: s.data.to_vec(),
                        })
                    }))
                });
                Some(Ok(Recorded {
                    schema,
                    topic: m.channel.topic.clone(),
                    message_encoding: m.channel.message_encoding.clone(),
                    log_time_ns: m.log_time,
                    publish_time_ns: m.publish_time,
                    data: m.data.into_owned(),
                }))
            }
            Err(e) => {
                self.done = true;
                let reason = if self.read == 0 && matches!(e, mcap::McapError::BadMagic) {
                    "not an MCAP file (bad magic)".to_owned()
                } else {
                    format!("unreadable after {} messages: {}", self.read, one_line(e))
                };
                Some(Err(RecordError::Read {
                    path: self.path.clone(),
                    reason,
                }))
            }
        }
    }
}
