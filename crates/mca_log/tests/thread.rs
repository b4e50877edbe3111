//! LogThread: queue-fed and drain-fed threads write every record they take, flush on their
//! interval, count what does not fit, and finish the file at stop.

mod common;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::open_log;
use mca_log::{ChannelId, LogThread, Record};

fn record(channel: ChannelId, t_ns: u64, data: Vec<u8>) -> Record {
    Record {
        channel,
        log_ns: t_ns,
        publish_ns: t_ns,
        data,
    }
}

fn count_messages(path: &std::path::Path) -> usize {
    let bytes = std::fs::read(path).unwrap();
    let mut n = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        m.unwrap();
        n += 1;
    }
    n
}

#[test]
fn a_queue_fed_thread_writes_and_flushes_on_its_interval() {
    let (path, log) = open_log("queue");
    let tick = log.channel("/tick").unwrap();
    let (thread, sender) = LogThread::spawn(log, Duration::from_millis(10), 1 << 16).unwrap();
    let start = Instant::now();
    for i in 0..200u64 {
        assert!(sender.push(record(tick, i, vec![1; 50])));
        std::thread::sleep(Duration::from_millis(1));
    }
    // gross bound: a loaded machine may delay the thread, but not by most of the run
    let elapsed_ms = start.elapsed().as_millis() as u64;
    let tid = thread.native_id().expect("the thread reports its tid");
    assert!(tid > 0);
    let stats = thread.stop().unwrap();
    assert_eq!(stats.messages, vec![200, 0]);
    assert_eq!(stats.dropped, 0);
    assert!(
        stats.flushes >= elapsed_ms / 10 / 4,
        "{stats:?} in {elapsed_ms} ms"
    );
    assert_eq!(count_messages(&path), 200);
    // after stop, a push is refused and counted
    assert!(!sender.push(record(tick, 0, vec![])));
    assert_eq!(sender.dropped(), 1);
}

#[test]
fn a_full_queue_counts_what_it_could_not_take() {
    let (path, log) = open_log("full");
    let tick = log.channel("/tick").unwrap();
    let (thread, sender) = LogThread::spawn(log, Duration::from_millis(50), 2).unwrap();
    let pushed = 50_000u64;
    let taken = (0..pushed)
        .filter(|&i| sender.push(record(tick, i, vec![3; 200])))
        .count() as u64;
    let stats = thread.stop().unwrap();
    assert!(
        stats.dropped > 0,
        "a 2-record queue took a burst of {pushed}"
    );
    assert_eq!(stats.dropped + taken, pushed);
    assert_eq!(stats.messages[0], taken);
    assert_eq!(count_messages(&path) as u64, taken);
}

#[test]
fn a_drain_fed_thread_takes_everything_up_to_stop_beside_its_queue() {
    let (path, log) = open_log("drain");
    let events = log.channel("/events").unwrap();
    let tick = log.channel("/tick").unwrap();
    let queue: Arc<Mutex<Vec<Record>>> = Arc::default();
    let source = queue.clone();
    let (thread, sender) = LogThread::spawn_with_drain(
        log,
        Duration::from_millis(20),
        64,
        Duration::from_millis(5),
        move |out: &mut Vec<Record>| out.append(&mut source.lock().unwrap()),
    )
    .unwrap();
    for i in 0..1000u64 {
        queue
            .lock()
            .unwrap()
            .push(record(events, i, b"{}".to_vec()));
        if i % 100 == 0 {
            assert!(sender.push(record(tick, i, vec![])));
            std::thread::sleep(Duration::from_millis(7));
        }
    }
    let stats = thread.stop().unwrap();
    assert_eq!(stats.messages, vec![10, 1000]);
    assert!(stats.flushes >= 1, "{stats:?}");
    assert_eq!(count_messages(&path), 1010);
}

#[test]
fn a_dropped_thread_still_finishes_its_file() {
    let (path, log) = open_log("dropped");
    let tick = log.channel("/tick").unwrap();
    let (thread, sender) = LogThread::spawn(log, Duration::from_millis(50), 64).unwrap();
    for i in 0..10 {
        sender.push(record(tick, i, vec![]));
    }
    drop(thread);
    let bytes = std::fs::read(&path).unwrap();
    assert!(
        mcap::Summary::read(&bytes).unwrap().is_some(),
        "summary written"
    );
    assert_eq!(count_messages(&path), 10);
}
