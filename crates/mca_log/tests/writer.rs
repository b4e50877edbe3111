//! McapLog writes a valid MCAP file: channels, schemas, metadata, attachments, messages with
//! offset times and per-channel sequences, zstd chunks, a summary; a file cut after a flush
//! holds every message written before it.

mod common;

use std::collections::BTreeMap;

use common::{scratch, spec, OFFSET_NS};
use mca_log::{AttachmentSpec, LogError, McapLog};
use mcap::records::Record;

#[test]
fn a_finished_log_reads_back_with_every_record() {
    let dir = scratch("finished");
    let path = dir.join("sub/a.mcap");
    let mut s = spec();
    s.metadata.push((
        "config".into(),
        BTreeMap::from([("hash".into(), "abc".into())]),
    ));
    s.attachments.push(AttachmentSpec {
        name: "config.json".into(),
        media_type: "application/json".into(),
        data: b"{}".to_vec(),
    });
    let mut log = McapLog::create(&path, &s).unwrap();
    let tick = log.channel("/tick").unwrap();
    let events = log.channel("/events").unwrap();
    for i in 0..500u64 {
        log.write(tick, 1000 + i, 2000 + i, &i.to_le_bytes())
            .unwrap();
        if i % 100 == 0 {
            log.write(events, 1000 + i, 1000 + i, b"{\"kind\":\"state\"}")
                .unwrap();
            log.flush().unwrap();
        }
    }
    let stats = log.finish().unwrap();
    assert_eq!(stats.messages, vec![500, 5]);
    assert_eq!(stats.flushes, 5);

    let bytes = std::fs::read(&path).unwrap();
    let mut n = 0u64;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/tick" {
            let i = u64::from_le_bytes(m.data[..8].try_into().unwrap());
            assert_eq!(u64::from(m.sequence), i);
            assert_eq!(m.log_time, (1000 + i).saturating_add_signed(OFFSET_NS));
            assert_eq!(m.publish_time, (2000 + i).saturating_add_signed(OFFSET_NS));
            let schema = m.channel.schema.as_ref().unwrap();
            assert_eq!(schema.name, "mca_msgs/msg/TickTiming");
            assert_eq!(schema.encoding, "ros2msg");
            assert_eq!(m.channel.message_encoding, "cdr");
            n += 1;
        }
    }
    assert_eq!(n, 500);

    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let st = summary.stats.as_ref().unwrap();
    assert_eq!(
        (st.message_count, st.channel_count, st.schema_count),
        (505, 2, 2)
    );
    assert_eq!((st.metadata_count, st.attachment_count), (2, 1));
    // one per flush (5), the last one at finish
    assert_eq!(summary.chunk_indexes.len(), 6);
    assert!(summary
        .chunk_indexes
        .iter()
        .all(|c| c.compression == "zstd"));

    // the footer's summary CRC and the data end's data section CRC hold
    let footer_at = bytes.len() - 8 - 29;
    let le = |at: usize, n: usize| {
        let mut v = [0u8; 8];
        v[..n].copy_from_slice(&bytes[at..at + n]);
        u64::from_le_bytes(v)
    };
    let summary_start = le(footer_at + 9, 8) as usize;
    let summary_crc = le(footer_at + 25, 4) as u32;
    assert_eq!(
        summary_crc,
        crc32fast::hash(&bytes[summary_start..footer_at + 25])
    );
    let data_end_at = summary_start - 13;
    assert_eq!(bytes[data_end_at], 0x0f);
    let data_crc = le(data_end_at + 9, 4) as u32;
    assert_eq!(data_crc, crc32fast::hash(&bytes[..data_end_at]));

    let mut header = None;
    let mut metadata = Vec::new();
    for r in mcap::read::LinearReader::new(&bytes).unwrap() {
        match r.unwrap() {
            Record::Header(h) => header = Some(h),
            Record::Metadata(m) => metadata.push(m),
            _ => {}
        }
    }
    let header = header.unwrap();
    assert_eq!(
        (header.profile.as_str(), header.library.as_str()),
        ("ros2", "mca-test/1")
    );
    assert_eq!(metadata[0].name, "mca");
    assert_eq!(metadata[0].metadata["version"], "9.9.9");
    assert_eq!(
        metadata[0].metadata["monotonic_to_unix_offset_ns"],
        OFFSET_NS.to_string()
    );
    assert_eq!(metadata[1].name, "config");
    assert_eq!(metadata[1].metadata["hash"], "abc");
}

#[test]
fn a_file_cut_after_a_flush_keeps_every_message_before_it() {
    let dir = scratch("cut");
    let path = dir.join("cut.mcap");
    let mut log = McapLog::create(&path, &spec()).unwrap();
    let tick = log.channel("/tick").unwrap();
    for i in 0..300u64 {
        log.write(tick, i, i, &[7u8; 100]).unwrap();
    }
    log.flush().unwrap();
    let flushed_len = std::fs::metadata(&path).unwrap().len() as usize;
    for i in 300..400u64 {
        log.write(tick, i, i, &[7u8; 100]).unwrap();
    }
    // the process "dies" here: the bytes on disk are what the kernel had at the flush
    let on_disk = std::fs::read(&path).unwrap();
    assert_eq!(
        on_disk.len(),
        flushed_len,
        "nothing written between flushes"
    );
    drop(log);
    let mut messages = 0;
    for r in mcap::read::LinearReader::new_with_options(
        &on_disk,
        mcap::read::Options::IgnoreEndMagic.into(),
    )
    .unwrap()
    {
        match r {
            Ok(Record::Chunk { header, data }) => {
                let records = mcap::read::ChunkReader::new(header, &data).unwrap();
                messages += records
                    .filter(|r| matches!(r, Ok(Record::Message { .. })))
                    .count();
            }
            Ok(_) => {}
            Err(_) => break, // the end of the cut file
        }
    }
    assert_eq!(messages, 300);
}

#[test]
fn bad_channel_lists_and_paths_are_named_errors() {
    let dir = scratch("bad");
    let mut s = spec();
    s.channels.push(s.channels[0].clone());
    let err = McapLog::create(dir.join("dup.mcap"), &s).err().unwrap();
    assert!(matches!(err, LogError::BadChannel { .. }));
    assert!(err.to_string().contains("dup.mcap") && err.to_string().contains("/tick"));

    s.channels.clear();
    let err = McapLog::create(dir.join("none.mcap"), &s).err().unwrap();
    assert!(err.to_string().contains("no channels"), "{err}");

    std::fs::write(dir.join("file"), b"x").unwrap();
    let err = McapLog::create(dir.join("file/under_a_file.mcap"), &spec())
        .err()
        .unwrap();
    assert!(matches!(err, LogError::Create { .. }), "{err}");
    assert!(err.to_string().contains("under_a_file.mcap"), "{err}");

    let log = McapLog::create(dir.join("ok.mcap"), &spec()).unwrap();
    let err = log.channel("/nope").unwrap_err();
    assert!(err.to_string().contains("has no channel '/nope'"), "{err}");
}
