//! One zstd chunk being filled: its message records, a message index per channel, and at
//! close the chunk record, its message index records and its chunk index. Every buffer is
//! reused from chunk to chunk.

use std::collections::BTreeMap;
use std::io::{self, Write};

use binrw::BinWrite;
use mcap::records::{op, ChunkHeader, ChunkIndex, MessageHeader, MessageIndex, MessageIndexEntry};

use crate::records;

const COMPRESSION: &str = "zstd";

pub struct ChunkBuilder {
    /// The chunk's records, uncompressed.
    records: Vec<u8>,
    /// Per channel (in channel order): (log time, offset in `records`) of its messages.
    indexes: Vec<Vec<MessageIndexEntry>>,
    /// The channels' MCAP ids, in channel order.
    mcap_ids: Vec<u16>,
    /// Least and greatest log time of the chunk's messages.
    bounds: Option<(u64, u64)>,
    compressor: zstd::bulk::Compressor<'static>,
    compressed: Vec<u8>,
    /// The closed chunk: its record and its message index records.
    out: Vec<u8>,
}

impl ChunkBuilder {
    pub fn new(mcap_ids: Vec<u16>) -> io::Result<ChunkBuilder> {
        Ok(ChunkBuilder {
            records: Vec::new(),
            indexes: vec![Vec::new(); mcap_ids.len()],
            mcap_ids,
            bounds: None,
            compressor: zstd::bulk::Compressor::new(0)?, // zstd's default level, as Python's
            compressed: Vec::new(),
            out: Vec::new(),
        })
    }

    /// Add a message of the channel at `channel` (its index in channel order).
    pub fn add(&mut self, channel: usize, header: &MessageHeader, data: &[u8]) {
        let offset = self.records.len() as u64;
        self.indexes[channel].push(MessageIndexEntry {
            log_time: header.log_time,
            offset,
        });
        records::put_message(&mut self.records, header, data);
        let t = header.log_time;
        self.bounds = Some(match self.bounds {
            None => (t, t),
            Some((lo, hi)) => (lo.min(t), hi.max(t)),
        });
    }

    /// Uncompressed bytes so far.
    pub fn len(&self) -> usize {
        self.records.len()
    }

    /// True when no message is in the chunk.
    pub fn is_empty(&self) -> bool {
        self.bounds.is_none()
    }

    /// Close the chunk, to be written at file offset `start_offset`: the bytes to write (the
    /// chunk record and its message indexes) and its chunk index. The builder is empty after.
    pub fn close(&mut self, start_offset: u64) -> io::Result<(&[u8], ChunkIndex)> {
        let (start, end) = self.bounds.take().unwrap_or((0, 0));
        let uncompressed_crc = crc32fast::hash(&self.records);
        self.compressed.clear();
        self.compressed
            .reserve(zstd::zstd_safe::compress_bound(self.records.len()));
        self.compressor
            .compress_to_buffer(&self.records, &mut self.compressed)?;
        let header = ChunkHeader {
            message_start_time: start,
            message_end_time: end,
            uncompressed_size: self.records.len() as u64,
            uncompressed_crc,
            compression: COMPRESSION.to_string(),
            compressed_size: self.compressed.len() as u64,
        };
        self.out.clear();
        let compressed = &self.compressed;
        records::put_with(&mut self.out, op::CHUNK, |cur| {
            header.write_le(cur).map_err(io::Error::other)?;
            cur.write_all(compressed)
        })?;
        let chunk_length = self.out.len() as u64;
        let mut message_index_offsets = BTreeMap::new();
        for (entries, &channel_id) in self.indexes.iter_mut().zip(&self.mcap_ids) {
            if entries.is_empty() {
                continue;
            }
            message_index_offsets.insert(channel_id, start_offset + self.out.len() as u64);
            let index = MessageIndex {
                channel_id,
                records: std::mem::take(entries),
            };
            records::put(&mut self.out, op::MESSAGE_INDEX, &index)?;
            *entries = index.records;
            entries.clear(); // keeps its allocation for the next chunk
        }
        self.records.clear();
        let index = ChunkIndex {
            message_start_time: start,
            message_end_time: end,
            chunk_start_offset: start_offset,
            chunk_length,
            message_index_offsets,
            message_index_length: self.out.len() as u64 - chunk_length,
            compression: header.compression,
            compressed_size: header.compressed_size,
            uncompressed_size: header.uncompressed_size,
        };
        Ok((&self.out, index))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mcap::records::Record;

    #[test]
    fn a_closed_chunk_parses_back_with_its_message_indexes() {
        let mut b = ChunkBuilder::new(vec![1, 2]).unwrap();
        for i in 0..10u64 {
            let header = MessageHeader {
                channel_id: 1 + (i % 2) as u16,
                sequence: i as u32,
                log_time: 100 - i,
                publish_time: 0,
            };
            b.add((i % 2) as usize, &header, &[i as u8; 5]);
        }
        let (bytes, index) = b.close(1000).unwrap();
        let bytes = bytes.to_vec();
        assert!(b.is_empty());
        assert_eq!(b.len(), 0, "the records were cleared");
        assert_eq!(
            (index.message_start_time, index.message_end_time),
            (91, 100)
        );
        assert_eq!(index.chunk_start_offset, 1000);
        assert_eq!(index.message_index_offsets.len(), 2);
        let mut at = 0usize;
        let mut seen = Vec::new();
        while at < bytes.len() {
            let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
            let record = mcap::parse_record(bytes[at], &bytes[at + 9..at + 9 + len]).unwrap();
            match record {
                Record::Chunk { header, data } => {
                    assert_eq!(at as u64 + 9 + len as u64, index.chunk_length);
                    let n = mcap::read::ChunkReader::new(header, &data)
                        .unwrap()
                        .filter(|r| matches!(r, Ok(Record::Message { .. })))
                        .count();
                    assert_eq!(n, 10);
                }
                Record::MessageIndex(mi) => {
                    assert_eq!(
                        index.message_index_offsets[&mi.channel_id],
                        1000 + at as u64
                    );
                    seen.push((mi.channel_id, mi.records.len()));
                }
                other => panic!("{other:?}"),
            }
            at += 9 + len;
        }
        assert_eq!(seen, vec![(1, 5), (2, 5)]);
    }
}
