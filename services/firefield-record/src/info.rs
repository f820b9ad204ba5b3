//! [`info`] (what a file holds, like the `mcap info` tool) and [`recover`] (rewrite a
//! truncated file into a complete one).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::time::Duration;

use mcap::sans_io::LinearReaderOptions;
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};

use crate::error::{RecordError, one_line};
use crate::recorder::write_options;

/// One channel of a file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// The channel id in the file.
    pub id: u16,
    /// The topic (for firefield recordings, the Zenoh key).
    pub topic: String,
    /// The message encoding (`cbor`).
    pub message_encoding: String,
    /// The schema name (the proto type, e.g. `Grid`), if the channel has a schema.
    pub schema_name: Option<String>,
    /// The schema encoding (`jsonschema`), if the channel has a schema.
    pub schema_encoding: Option<String>,
    /// Messages on this channel.
    pub message_count: u64,
}

/// What an MCAP file holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Info {
    /// The file.
    pub path: PathBuf,
    /// Channels, by id.
    pub channels: Vec<ChannelInfo>,
    /// Messages in the file.
    pub message_count: u64,
    /// Earliest log time, ns since the Unix epoch (`None` without messages).
    pub start_ns: Option<u64>,
    /// Latest log time, ns since the Unix epoch (`None` without messages).
    pub end_ns: Option<u64>,
    /// `end - start`.
    pub duration: Duration,
    /// Whether the numbers come from the file's summary section; `false` when it has none
    /// (an unfinished file) and the messages were counted by reading it through.
    pub from_summary: bool,
    /// Why reading stopped early, when the file is truncated or damaged (scans only).
    pub truncated: Option<String>,
}

impl std::fmt::Display for Info {
    /// A listing in the manner of the `mcap info` tool.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "file: {}", self.path.display())?;
        writeln!(f, "messages: {}", self.message_count)?;
        writeln!(f, "duration: {:.3} s", self.duration.as_secs_f64())?;
        if let (Some(start), Some(end)) = (self.start_ns, self.end_ns) {
            writeln!(f, "start: {start} ns\nend: {end} ns")?;
        }
        match (&self.truncated, self.from_summary) {
            (Some(reason), _) => writeln!(f, "summary: none, read up to: {reason}")?,
            (None, false) => writeln!(f, "summary: none, read to the end")?,
            (None, true) => {}
        }
        writeln!(f, "channels:")?;
        for c in &self.channels {
            let schema = match (&c.schema_name, &c.schema_encoding) {
                (Some(name), Some(encoding)) => format!("{name} [{encoding}]"),
                (Some(name), None) => name.clone(),
                _ => "no schema".to_owned(),
            };
            writeln!(
                f,
                "  ({}) {} {} msgs [{}] {schema}",
                c.id, c.topic, c.message_count, c.message_encoding
            )?;
        }
        Ok(())
    }
}

/// Reads what `path` holds: from its summary section when it has one (read from the end of
/// the file: only the footer and the summary are loaded), else by reading it through, message
/// by message, as far as it is readable. Memory use does not grow with the file.
pub fn info(path: impl AsRef<Path>) -> Result<Info, RecordError> {
    let path = path.as_ref();
    let read_error = |e: &dyn std::fmt::Display| RecordError::Read {
        path: path.to_path_buf(),
        reason: one_line(e),
    };
    let mut file = File::open(path).map_err(|e| read_error(&e))?;
    // A file without a summary, or with a damaged one, is scanned instead.
    if let Ok(Some(summary)) = read_summary(&mut file) {
        if let Some(stats) = &summary.stats {
            let mut channels: Vec<ChannelInfo> = summary
                .channels
                .values()
                .map(|channel| ChannelInfo {
                    id: channel.id,
                    topic: channel.topic.clone(),
                    message_encoding: channel.message_encoding.clone(),
                    schema_name: channel.schema.as_ref().map(|s| s.name.clone()),
                    schema_encoding: channel.schema.as_ref().map(|s| s.encoding.clone()),
                    message_count: stats
                        .channel_message_counts
                        .get(&channel.id)
                        .copied()
                        .unwrap_or(0),
                })
                .collect();
            channels.sort_by_key(|c| c.id);
            let (start_ns, end_ns) = if stats.message_count == 0 {
                (None, None)
            } else {
                (Some(stats.message_start_time), Some(stats.message_end_time))
            };
            return Ok(Info {
                path: path.to_path_buf(),
                channels,
                message_count: stats.message_count,
                start_ns,
                end_ns,
                duration: duration(start_ns, end_ns),
                from_summary: true,
                truncated: None,
            });
        }
    }
    file.seek(SeekFrom::Start(0)).map_err(|e| read_error(&e))?;
    scan(path, BufReader::new(file))
}

/// The summary section of `source`, seeking to the footer and reading only the summary.
fn read_summary(source: &mut (impl Read + Seek)) -> Result<Option<mcap::Summary>, String> {
    let file_size = source.seek(SeekFrom::End(0)).map_err(one_line)?;
    let mut reader =
        SummaryReader::new_with_options(SummaryReaderOptions::default().with_file_size(file_size));
    while let Some(event) = reader.next_event() {
        match event.map_err(one_line)? {
            SummaryReadEvent::SeekRequest(to) => {
                let at = source.seek(to).map_err(one_line)?;
                reader.notify_seeked(at);
            }
            SummaryReadEvent::ReadRequest(need) => {
                let read = source.read(reader.insert(need)).map_err(one_line)?;
                reader.notify_read(read);
            }
        }
    }
    Ok(reader.finish())
}

fn scan(path: &Path, source: impl Read) -> Result<Info, RecordError> {
    let mut channels: BTreeMap<u16, ChannelInfo> = BTreeMap::new();
    let (mut count, mut start, mut end) = (0_u64, None::<u64>, None::<u64>);
    let mut truncated = None;
    for message in mcap::io::MessageReader::new_with_options(source, tolerant()) {
        let message = match message {
            Ok(message) => message,
            Err(e)
                if count == 0 && channels.is_empty() && matches!(e, mcap::McapError::BadMagic) =>
            {
                return Err(RecordError::Read {
                    path: path.to_path_buf(),
                    reason: format!("not an MCAP file: {}", one_line(e)),
                });
            }
            Err(e) => {
                truncated = Some(one_line(e));
                break;
            }
        };
        let channel = &message.channel;
        channels
            .entry(channel.id)
            .or_insert_with(|| ChannelInfo {
                id: channel.id,
                topic: channel.topic.clone(),
                message_encoding: channel.message_encoding.clone(),
                schema_name: channel.schema.as_ref().map(|s| s.name.clone()),
                schema_encoding: channel.schema.as_ref().map(|s| s.encoding.clone()),
                message_count: 0,
            })
            .message_count += 1;
        count += 1;
        start = Some(start.map_or(message.log_time, |s| s.min(message.log_time)));
        end = Some(end.map_or(message.log_time, |e| e.max(message.log_time)));
    }
    Ok(Info {
        path: path.to_path_buf(),
        channels: channels.into_values().collect(),
        message_count: count,
        start_ns: start,
        end_ns: end,
        duration: duration(start, end),
        from_summary: false,
        truncated,
    })
}

fn duration(start_ns: Option<u64>, end_ns: Option<u64>) -> Duration {
    match (start_ns, end_ns) {
        (Some(start), Some(end)) => Duration::from_nanos(end.saturating_sub(start)),
        _ => Duration::ZERO,
    }
}

/// Reading options for files that may lack their end: no end magic required (chunk CRCs are
/// not checked, as with the reader's defaults).
pub(crate) fn tolerant() -> LinearReaderOptions {
    LinearReaderOptions::default().with_skip_end_magic(true)
}

/// What [`recover`] rewrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecoverStats {
    /// Messages copied into the output.
    pub messages: u64,
    /// Channels in the output.
    pub channels: usize,
    /// Why reading the input stopped before its end (`None`: it was read to the end).
    pub stopped_at: Option<String>,
}

/// Reads `input` as far as it is readable (a recording cut short by a crash, a full disk, a
/// copy taken while recording) and writes every message read into `output`, a complete file
/// with a summary section. Streams: memory use does not grow with the file.
pub fn recover(
    input: impl AsRef<Path>,
    output: impl AsRef<Path>,
) -> Result<RecoverStats, RecordError> {
    recover_with_progress(input, output, &mut |_, _| {})
}

/// [`recover`], telling `progress(bytes_read, input_bytes)` after each message.
pub fn recover_with_progress(
    input: impl AsRef<Path>,
    output: impl AsRef<Path>,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<RecoverStats, RecordError> {
    let (input, output) = (input.as_ref(), output.as_ref());
    let file = File::open(input).map_err(|e| RecordError::Read {
        path: input.to_path_buf(),
        reason: one_line(e),
    })?;
    let total = file.metadata().map_or(0, |m| m.len());
    let bytes_read = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let source = crate::read::Counting {
        file,
        read: std::sync::Arc::clone(&bytes_read),
    };
    let write_error = |e: &dyn std::fmt::Display| RecordError::Write {
        path: output.to_path_buf(),
        reason: one_line(e),
    };
    let file = File::create(output).map_err(|e| RecordError::Create {
        path: output.to_path_buf(),
        reason: one_line(e),
    })?;
    let mut writer = write_options()
        .create(BufWriter::new(file))
        .map_err(|e| write_error(&e))?;
    let mut messages = 0_u64;
    let mut channels = std::collections::BTreeSet::new();
    let mut stopped_at = None;
    for message in mcap::io::MessageReader::new_with_options(BufReader::new(source), tolerant()) {
        match message {
            Ok(message) => {
                writer.write(&message).map_err(|e| write_error(&e))?;
                channels.insert(message.channel.id);
                messages += 1;
                progress(bytes_read.load(std::sync::atomic::Ordering::Relaxed), total);
            }
            Err(mcap::McapError::BadMagic) if messages == 0 => {
                return Err(RecordError::Read {
                    path: input.to_path_buf(),
                    reason: "not an MCAP file (bad magic)".to_owned(),
                });
            }
            Err(e) => {
                stopped_at = Some(one_line(e));
                break;
            }
        }
    }
    writer.finish().map_err(|e| write_error(&e))?;
    let file = writer
        .into_inner()
        .into_inner()
        .map_err(|e| write_error(e.error()))?;
    file.sync_all().map_err(|e| write_error(&e))?;
    if let Some(reason) = &stopped_at {
        tracing::info!(input = %input.display(), messages, "recovered up to: {reason}");
    }
    Ok(RecoverStats {
        messages,
        channels: channels.len(),
        stopped_at,
    })
}
