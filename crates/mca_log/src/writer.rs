//! [`McapLog`]: the MCAP file of a server run, written as the Python recorder writes it.
//!
//! Layout: header (profile `ros2`, the caller's library string), the schemas and channels
//! (in a first chunk of their own), the `mca` metadata record and the caller's metadata and
//! attachments, each flushed to the OS at creation so that they survive a crash; then the
//! messages in zstd chunks, each closed by [`McapLog::flush`] or when it reaches the chunk
//! size; [`McapLog::finish`] writes the summary (schemas, channels, statistics, chunk,
//! metadata and attachment indexes) and the footer.
//!
//! Chunks are built in memory and written whole (mcap's buffered chunk mode), so a file cut
//! anywhere holds whole chunks plus at most one partial record at its end, which `mca log
//! recover` skips.
//!
//! Memory: the mcap writer keeps one chunk index per chunk until `finish` (the crate docs
//! give the figure); the chunk buffer, the compressor and the file buffer are reused.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use mcap::records::MessageHeader;
use mcap::{Attachment, WriteOptions, Writer};

use crate::error::LogError;
use crate::spec::{LogSpec, PROFILE};

/// A channel of an open log: its index in the [`LogSpec::channels`] list.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ChannelId(pub usize);

/// What a log wrote so far.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LogStats {
    /// The topics, in channel order.
    pub topics: Vec<String>,
    /// Messages written per channel (same order as `topics`).
    pub messages: Vec<u64>,
    /// Flushes (chunk closed and file flushed to the OS).
    pub flushes: u64,
    /// Records the writer thread could not take (queue full); 0 for a bare [`McapLog`].
    pub dropped: u64,
    /// Wall time of the longest flush (ns).
    pub longest_flush_ns: u64,
}

struct Channel {
    mcap_id: u16,
    next_sequence: u32,
}

/// An MCAP log being written (single-threaded; [`crate::LogThread`] runs one on a thread).
pub struct McapLog {
    path: PathBuf,
    writer: Writer<BufWriter<File>>,
    channels: Vec<Channel>,
    offset_ns: i64,
    stats: LogStats,
}

impl McapLog {
    /// Create `path` (and its directory) and write everything but the messages.
    pub fn create(path: impl AsRef<Path>, spec: &LogSpec) -> Result<McapLog, LogError> {
        let path = path.as_ref().to_path_buf();
        check_channels(&path, spec)?;
        let file = open(&path)?;
        let options = WriteOptions::new()
            .profile(PROFILE)
            .library(spec.library.clone())
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(spec.chunk_size_bytes))
            // Build each chunk in memory and write it whole (no seeking back in the file).
            .disable_seeking(true)
            // Compress on this thread: the writer must not add threads of its own.
            .compression_threads(0);
        let write_err = |source| LogError::Write {
            path: path.clone(),
            source,
        };
        let mut writer = options
            .create(BufWriter::with_capacity(256 * 1024, file))
            .map_err(write_err)?;
        let mut channels = Vec::with_capacity(spec.channels.len());
        for c in &spec.channels {
            let schema_id = writer
                .add_schema(&c.schema_name, &c.schema_encoding, &c.schema_data)
                .map_err(write_err)?;
            let mcap_id = writer
                .add_channel(schema_id, &c.topic, &c.message_encoding, &BTreeMap::new())
                .map_err(write_err)?;
            channels.push(Channel {
                mcap_id,
                next_sequence: 0,
            });
        }
        for (name, record) in spec.metadata_records() {
            let metadata = mcap::records::Metadata {
                name,
                metadata: record,
            };
            writer.write_metadata(&metadata).map_err(write_err)?;
        }
        let now_ns = unix_now_ns();
        for a in &spec.attachments {
            let attachment = Attachment {
                log_time: now_ns,
                create_time: now_ns,
                name: a.name.clone(),
                media_type: a.media_type.clone(),
                data: std::borrow::Cow::Borrowed(&a.data),
            };
            writer.attach(&attachment).map_err(write_err)?;
        }
        writer.flush().map_err(write_err)?;
        let stats = LogStats {
            topics: spec.channels.iter().map(|c| c.topic.clone()).collect(),
            messages: vec![0; spec.channels.len()],
            ..LogStats::default()
        };
        Ok(McapLog {
            path,
            writer,
            channels,
            offset_ns: spec.monotonic_to_unix_offset_ns,
            stats,
        })
    }

    /// The channel of `topic`.
    pub fn channel(&self, topic: &str) -> Result<ChannelId, LogError> {
        self.stats
            .topics
            .iter()
            .position(|t| t == topic)
            .map(ChannelId)
            .ok_or_else(|| LogError::UnknownTopic {
                path: self.path.clone(),
                topic: topic.to_string(),
            })
    }

    /// Write one message; `log_ns`/`publish_ns` are `CLOCK_MONOTONIC` ns. Its sequence is
    /// the channel's message count so far.
    pub fn write(
        &mut self,
        channel: ChannelId,
        log_ns: u64,
        publish_ns: u64,
        data: &[u8],
    ) -> Result<(), LogError> {
        let Some(c) = self.channels.get_mut(channel.0) else {
            return Err(LogError::UnknownTopic {
                path: self.path.clone(),
                topic: format!("#{}", channel.0),
            });
        };
        let header = MessageHeader {
            channel_id: c.mcap_id,
            sequence: c.next_sequence,
            log_time: log_ns.saturating_add_signed(self.offset_ns),
            publish_time: publish_ns.saturating_add_signed(self.offset_ns),
        };
        c.next_sequence = c.next_sequence.wrapping_add(1);
        self.stats.messages[channel.0] += 1;
        let path = &self.path;
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|source| LogError::Write {
                path: path.clone(),
                source,
            })
    }

    /// Close the current chunk (if any message is in it) and flush the file to the OS: a
    /// process killed after this loses nothing written before it.
    pub fn flush(&mut self) -> Result<(), LogError> {
        let start = Instant::now();
        let path = &self.path;
        self.writer.flush().map_err(|source| LogError::Write {
            path: path.clone(),
            source,
        })?;
        let took_ns = u64::try_from(start.elapsed().as_nanos()).unwrap_or(u64::MAX);
        self.stats.flushes += 1;
        self.stats.longest_flush_ns = self.stats.longest_flush_ns.max(took_ns);
        Ok(())
    }

    /// What was written so far.
    pub fn stats(&self) -> &LogStats {
        &self.stats
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Write the last chunk, the summary and the footer, and close the file.
    pub fn finish(mut self) -> Result<LogStats, LogError> {
        let path = self.path.clone();
        self.writer.finish().map_err(|source| LogError::Write {
            path: path.clone(),
            source,
        })?;
        // The summary went through the BufWriter: flush it and surface the error here
        // rather than in a drop.
        let stats = std::mem::take(&mut self.stats);
        let mut buffered = self.writer.into_inner();
        buffered.flush().map_err(|source| LogError::Write {
            path,
            source: source.into(),
        })?;
        Ok(stats)
    }
}

fn check_channels(path: &Path, spec: &LogSpec) -> Result<(), LogError> {
    let bad = |what: String| LogError::BadChannel {
        path: path.to_path_buf(),
        what,
    };
    if spec.channels.is_empty() {
        return Err(bad("no channels".to_string()));
    }
    for (k, c) in spec.channels.iter().enumerate() {
        if c.topic.is_empty() {
            return Err(bad(format!("channel {k} has an empty topic")));
        }
        if spec.channels[..k].iter().any(|o| o.topic == c.topic) {
            return Err(bad(format!("topic '{}' given twice", c.topic)));
        }
    }
    Ok(())
}

fn open(path: &Path) -> Result<File, LogError> {
    let create_err = |source| LogError::Create {
        path: path.to_path_buf(),
        source,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(create_err)?;
    }
    File::create(path).map_err(create_err)
}

fn unix_now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}
