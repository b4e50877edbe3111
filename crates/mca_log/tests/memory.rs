//! Memory over a 10-minute 1 kHz log (3 CDR messages per tick, a flush every 50 ms): flat
//! (the chunk indexes are spilled to a file). Run with
//! `cargo test -p mca_log --release --test memory -- --ignored --nocapture`; it prints the
//! figures and holds the growth to a gross bound.

mod common;

use common::{scratch, spec};
use mca_log::{ChannelSpec, McapLog};

fn rss_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches(" kB").trim().parse().ok())
        .unwrap()
}

#[test]
#[ignore = "timing"]
fn ten_minutes_at_1_khz_keep_memory_flat() {
    let dir = scratch("memory");
    let mut s = spec();
    let cdr = |topic: &str| ChannelSpec {
        topic: topic.into(),
        ..s.channels[0].clone()
    };
    s.channels = vec![
        cdr("/vehicle/motion"),
        cdr("/platform/command"),
        cdr("/tick"),
    ];
    let mut log = McapLog::create(dir.join("ten_minutes.mcap"), &s).unwrap();
    let ids: Vec<_> = s
        .channels
        .iter()
        .map(|c| log.channel(&c.topic).unwrap())
        .collect();
    let sizes = [92usize, 196, 106];
    let payloads: Vec<Vec<u8>> = sizes.iter().map(|&n| vec![0x5a; n]).collect();
    let ticks = 600_000u64;
    let mut marks = Vec::new();
    for tick in 0..ticks {
        let t_ns = 1_000_000_000 + tick * 1_000_000;
        for (k, id) in ids.iter().enumerate() {
            let mut data = payloads[k].clone();
            data[..8].copy_from_slice(&tick.to_le_bytes()); // not all alike, as real ones
            log.write(*id, t_ns, t_ns, &data).unwrap();
        }
        if tick % 50 == 49 {
            log.flush().unwrap();
        }
        if tick % 60_000 == 0 {
            marks.push(rss_kib());
        }
    }
    let end = rss_kib();
    let stats = log.finish().unwrap();
    let first_minute = marks[1];
    let growth_kib = end.saturating_sub(first_minute);
    println!(
        "10 min at 1 kHz: {} chunks, RSS per minute (KiB) {marks:?}, end {end}; \
         growth after the first minute {growth_kib} KiB = {:.0} B per chunk",
        stats.flushes,
        growth_kib as f64 * 1024.0 / (stats.flushes as f64 * 0.9)
    );
    assert_eq!(stats.flushes, 12_000);
    // gross: the allocator may keep a few pages more; 12 000 chunk indexes in memory would
    // be ~3 MiB
    assert!(growth_kib < 1024, "RSS grew {growth_kib} KiB");
}
