//! What the summary section needs, gathered while the log is written, and the summary
//! section itself (with the data end record before it and the footer after it).
//!
//! The chunk indexes, one per chunk, are spilled to an unlinked temporary file as they come
//! and copied into the summary at the end, so that the writer's memory does not grow with
//! the length of the log.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{self, BufWriter, Read, Seek, SeekFrom, Write};

use mcap::records::{
    op, AttachmentIndex, Channel, ChunkIndex, DataEnd, MetadataIndex, SchemaHeader, Statistics,
    SummaryOffset,
};

use crate::records;
use crate::sink::Sink;
use crate::spec::ChannelSpec;

/// A summary group: its records' opcode, offset and length.
type Group = (u8, u64, u64);

/// Bytes of the spill file's buffer.
const SPILL_BUFFER_BYTES: usize = 16 * 1024;

pub struct Summary {
    spill: BufWriter<File>,
    chunk_count: u32,
    pub metadata: Vec<MetadataIndex>,
    pub attachments: Vec<AttachmentIndex>,
    /// Least and greatest message log time.
    bounds: Option<(u64, u64)>,
    scratch: Vec<u8>,
}

impl Summary {
    pub fn new() -> io::Result<Summary> {
        Ok(Summary {
            spill: BufWriter::with_capacity(SPILL_BUFFER_BYTES, spill_file()?),
            chunk_count: 0,
            metadata: Vec::new(),
            attachments: Vec::new(),
            bounds: None,
            scratch: Vec::new(),
        })
    }

    /// Count a chunk and keep its index (in the spill file).
    pub fn add_chunk(&mut self, index: &ChunkIndex) -> io::Result<()> {
        let (lo, hi) = (index.message_start_time, index.message_end_time);
        self.bounds = Some(match self.bounds {
            None => (lo, hi),
            Some((a, b)) => (a.min(lo), b.max(hi)),
        });
        self.scratch.clear();
        records::put(&mut self.scratch, op::CHUNK_INDEX, index)?;
        self.spill.write_all(&self.scratch)?;
        self.chunk_count += 1;
        Ok(())
    }

    /// Write the data end record, the summary section, the footer and the closing magic.
    /// `channels[k]` has channel and schema id `k + 1` and `counts[k]` messages.
    pub fn write(
        mut self,
        sink: &mut Sink,
        channels: &[ChannelSpec],
        counts: &[u64],
    ) -> io::Result<()> {
        let mut buf = Vec::new();
        let data_section_crc = sink.take_crc();
        records::put(&mut buf, op::DATA_END, &DataEnd { data_section_crc })?;
        sink.write_all(&buf)?;
        let _ = sink.take_crc(); // the summary CRC starts at the summary
        let summary_start = sink.pos();
        let mut groups = Vec::new();
        buf.clear();
        for (k, c) in channels.iter().enumerate() {
            let header = SchemaHeader {
                id: channel_id(k)?,
                name: c.schema_name.clone(),
                encoding: c.schema_encoding.clone(),
            };
            records::put_schema(&mut buf, &header, &c.schema_data)?;
        }
        group(sink, &mut groups, op::SCHEMA, &buf)?;
        buf.clear();
        for (k, c) in channels.iter().enumerate() {
            let channel = Channel {
                id: channel_id(k)?,
                schema_id: channel_id(k)?,
                topic: c.topic.clone(),
                message_encoding: c.message_encoding.clone(),
                metadata: BTreeMap::new(),
            };
            records::put(&mut buf, op::CHANNEL, &channel)?;
        }
        group(sink, &mut groups, op::CHANNEL, &buf)?;
        buf.clear();
        records::put(
            &mut buf,
            op::STATISTICS,
            &self.statistics(channels.len(), counts)?,
        )?;
        group(sink, &mut groups, op::STATISTICS, &buf)?;
        // the chunk indexes, straight from the spill file
        let mut spill = self.spill.into_inner().map_err(|e| e.into_error())?;
        let spilled = spill.stream_position()?;
        spill.seek(SeekFrom::Start(0))?;
        if spilled > 0 {
            groups.push((op::CHUNK_INDEX, sink.pos(), spilled));
            let copied = io::copy(&mut (&mut spill).take(spilled), sink)?;
            if copied != spilled {
                return Err(io::Error::other("the chunk index spill file was cut short"));
            }
        }
        buf.clear();
        for a in &self.attachments {
            records::put(&mut buf, op::ATTACHMENT_INDEX, a)?;
        }
        group(sink, &mut groups, op::ATTACHMENT_INDEX, &buf)?;
        buf.clear();
        for m in &self.metadata {
            records::put(&mut buf, op::METADATA_INDEX, m)?;
        }
        group(sink, &mut groups, op::METADATA_INDEX, &buf)?;
        let summary_offset_start = sink.pos();
        buf.clear();
        for &(group_opcode, group_start, group_length) in &groups {
            let offset = SummaryOffset {
                group_opcode,
                group_start,
                group_length,
            };
            records::put(&mut buf, op::SUMMARY_OFFSET, &offset)?;
        }
        sink.write_all(&buf)?;
        // footer: its CRC covers the summary and the footer up to the CRC itself
        buf.clear();
        buf.push(op::FOOTER);
        buf.extend_from_slice(&20u64.to_le_bytes());
        buf.extend_from_slice(&summary_start.to_le_bytes());
        buf.extend_from_slice(&summary_offset_start.to_le_bytes());
        sink.write_all(&buf)?;
        let summary_crc = sink.crc();
        sink.write_all(&summary_crc.to_le_bytes())?;
        sink.write_all(mcap::MAGIC)?;
        self.scratch = Vec::new();
        Ok(())
    }

    fn statistics(&self, n_channels: usize, counts: &[u64]) -> io::Result<Statistics> {
        let (message_start_time, message_end_time) = self.bounds.unwrap_or((0, 0));
        let mut channel_message_counts = BTreeMap::new();
        for (k, &n) in counts.iter().enumerate() {
            if n > 0 {
                channel_message_counts.insert(channel_id(k)?, n);
            }
        }
        Ok(Statistics {
            message_count: counts.iter().sum(),
            schema_count: u16::try_from(n_channels).map_err(io::Error::other)?,
            channel_count: n_channels as u32,
            attachment_count: self.attachments.len() as u32,
            metadata_count: self.metadata.len() as u32,
            chunk_count: self.chunk_count,
            message_start_time,
            message_end_time,
            channel_message_counts,
        })
    }
}

/// Write one group of summary records (none if empty) and note where it lies.
fn group(sink: &mut Sink, groups: &mut Vec<Group>, opcode: u8, bytes: &[u8]) -> io::Result<()> {
    if !bytes.is_empty() {
        groups.push((opcode, sink.pos(), bytes.len() as u64));
        sink.write_all(bytes)?;
    }
    Ok(())
}

/// The MCAP id of the channel (and of its schema) at position `k`: `k + 1`.
pub fn channel_id(k: usize) -> io::Result<u16> {
    u16::try_from(k + 1).map_err(|_| io::Error::other("more than 65535 channels"))
}

/// An unlinked file in the temporary directory: gone when closed, or when the process dies.
fn spill_file() -> io::Result<File> {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    let path = std::env::temp_dir().join(format!(
        ".mca-log-chunk-index-{}-{nanos}",
        std::process::id()
    ));
    let file = File::options()
        .read(true)
        .write(true)
        .create_new(true)
        .open(&path)?;
    std::fs::remove_file(&path)?;
    Ok(file)
}
