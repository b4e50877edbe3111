//! [`McapLog`]: the MCAP file of a server run, written as the Python recorder writes it.
//!
//! Layout: magic, header (profile `ros2`, the caller's library string), the schemas and
//! channels, the `mca` metadata record, the caller's metadata and attachments (all flushed
//! to the OS at creation, so that they survive a crash); then the messages in zstd chunks,
//! each followed by its message indexes and closed by [`McapLog::flush`] or when it reaches
//! the chunk size; [`McapLog::finish`] writes the data end record, the summary (schemas,
//! channels, statistics, chunk, attachment and metadata indexes, summary offsets), the
//! footer and the closing magic.
//!
//! A chunk is built in memory and written whole, so a file cut anywhere holds whole chunks
//! plus at most one partial record at its end, which `mca log recover` skips.
//!
//! The records are the `mcap` crate's types; the writer frames chunks and the summary
//! itself (rather than through `mcap::Writer`) so that the chunk indexes, one per chunk,
//! can go to a spill file instead of memory: the memory of a log does not grow with its
//! length.

use std::fs::File;
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use mcap::records::{op, AttachmentHeader, AttachmentIndex, Header, MessageHeader, Metadata};
use mcap::records::{Channel as ChannelRecord, MetadataIndex, SchemaHeader};

use crate::chunk::ChunkBuilder;
use crate::error::LogError;
use crate::records;
use crate::sink::Sink;
use crate::spec::{ChannelSpec, LogSpec, PROFILE};
use crate::summary::{channel_id, Summary};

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
    /// Wall time of all flushes (ns).
    pub total_flush_ns: u64,
}

struct Channel {
    mcap_id: u16,
    next_sequence: u32,
}

/// An MCAP log being written (single-threaded; [`crate::LogThread`] runs one on a thread).
/// Dropped without [`McapLog::finish`], the file is left as a crash leaves it: whole chunks
/// up to the last flush, no summary (`mca log recover` makes it whole).
pub struct McapLog {
    path: PathBuf,
    sink: Sink,
    chunk: ChunkBuilder,
    chunk_size_bytes: usize,
    channels: Vec<Channel>,
    specs: Vec<ChannelSpec>,
    summary: Summary,
    offset_ns: i64,
    stats: LogStats,
}

impl McapLog {
    /// Create `path` (and its directory) and write everything but the messages.
    pub fn create(path: impl AsRef<Path>, spec: &LogSpec) -> Result<McapLog, LogError> {
        let path = path.as_ref().to_path_buf();
        check_channels(&path, spec)?;
        let mut sink = Sink::new(open(&path)?);
        let write_err = |source| LogError::Write {
            path: path.clone(),
            source,
        };
        let mut summary = Summary::new().map_err(write_err)?;
        write_preamble(&mut sink, &mut summary, spec).map_err(write_err)?;
        let channels: Vec<Channel> = (0..spec.channels.len())
            .map(|k| {
                channel_id(k).map(|mcap_id| Channel {
                    mcap_id,
                    next_sequence: 0,
                })
            })
            .collect::<io::Result<_>>()
            .map_err(write_err)?;
        let chunk =
            ChunkBuilder::new(channels.iter().map(|c| c.mcap_id).collect()).map_err(write_err)?;
        let stats = LogStats {
            topics: spec.channels.iter().map(|c| c.topic.clone()).collect(),
            messages: vec![0; spec.channels.len()],
            ..LogStats::default()
        };
        Ok(McapLog {
            path,
            sink,
            chunk,
            chunk_size_bytes: usize::try_from(spec.chunk_size_bytes).unwrap_or(usize::MAX),
            channels,
            specs: spec.channels.clone(),
            summary,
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
        self.chunk.add(channel.0, &header, data);
        if self.chunk.len() > self.chunk_size_bytes {
            self.close_chunk().map_err(|e| self.write_err(e))?;
        }
        Ok(())
    }

    fn close_chunk(&mut self) -> io::Result<()> {
        if self.chunk.is_empty() {
            return Ok(());
        }
        let (bytes, index) = self.chunk.close(self.sink.pos())?;
        self.sink.write_all(bytes)?;
        self.summary.add_chunk(&index)
    }

    fn write_err(&self, source: io::Error) -> LogError {
        LogError::Write {
            path: self.path.clone(),
            source,
        }
    }

    /// Close the current chunk (if any message is in it) and flush the file to the OS: a
    /// process killed after this loses nothing written before it.
    pub fn flush(&mut self) -> Result<(), LogError> {
        let start = Instant::now();
        self.close_chunk()
            .and_then(|()| self.sink.flush_to_os())
            .map_err(|e| self.write_err(e))?;
        let took_ns = u64::try_from(start.elapsed().as_nanos()).unwrap_or(u64::MAX);
        self.stats.flushes += 1;
        self.stats.longest_flush_ns = self.stats.longest_flush_ns.max(took_ns);
        self.stats.total_flush_ns = self.stats.total_flush_ns.saturating_add(took_ns);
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
        self.close_chunk().map_err(|e| self.write_err(e))?;
        let McapLog {
            path,
            mut sink,
            specs,
            summary,
            stats,
            ..
        } = self;
        summary
            .write(&mut sink, &specs, &stats.messages)
            .and_then(|()| sink.flush_to_os())
            .map_err(|source| LogError::Write { path, source })?;
        Ok(stats)
    }
}

/// Magic, header, schemas, channels, metadata and attachments, flushed to the OS.
fn write_preamble(sink: &mut Sink, summary: &mut Summary, spec: &LogSpec) -> io::Result<()> {
    let mut buf = Vec::from(mcap::MAGIC);
    let header = Header {
        profile: PROFILE.into(),
        library: spec.library.clone(),
    };
    records::put(&mut buf, op::HEADER, &header)?;
    for (k, c) in spec.channels.iter().enumerate() {
        let id = channel_id(k)?;
        let schema = SchemaHeader {
            id,
            name: c.schema_name.clone(),
            encoding: c.schema_encoding.clone(),
        };
        records::put_schema(&mut buf, &schema, &c.schema_data)?;
        let channel = ChannelRecord {
            id,
            schema_id: id,
            topic: c.topic.clone(),
            message_encoding: c.message_encoding.clone(),
            metadata: Default::default(),
        };
        records::put(&mut buf, op::CHANNEL, &channel)?;
    }
    sink.write_all(&buf)?;
    for (name, record) in spec.metadata_records() {
        buf.clear();
        let offset = sink.pos();
        let metadata = Metadata {
            name,
            metadata: record,
        };
        records::put(&mut buf, op::METADATA, &metadata)?;
        sink.write_all(&buf)?;
        summary.metadata.push(MetadataIndex {
            offset,
            length: buf.len() as u64,
            name: metadata.name,
        });
    }
    let now_ns = unix_now_ns();
    for a in &spec.attachments {
        buf.clear();
        let offset = sink.pos();
        let header = AttachmentHeader {
            log_time: now_ns,
            create_time: now_ns,
            name: a.name.clone(),
            media_type: a.media_type.clone(),
        };
        records::put_attachment(&mut buf, &header, &a.data)?;
        sink.write_all(&buf)?;
        summary.attachments.push(AttachmentIndex {
            offset,
            length: buf.len() as u64,
            log_time: now_ns,
            create_time: now_ns,
            data_size: a.data.len() as u64,
            name: a.name.clone(),
            media_type: a.media_type.clone(),
        });
    }
    sink.flush_to_os()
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
