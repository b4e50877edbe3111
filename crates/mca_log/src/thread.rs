//! [`LogThread`]: a [`McapLog`] on a thread of its own, flushed every `flush_interval`.
//!
//! Producers never block and never touch the file. Records arrive through the thread's
//! bounded queue ([`LogSender::push`] is a try-push: a record that does not fit is counted
//! in `dropped`), and, with [`LogThread::spawn_with_drain`], also from a caller's drain
//! function, for a producer that keeps its own bounded queue (the data plane's `LogQueue`)
//! and counts its own drops.
//!
//! The thread sleeps between looks at its sources (every flush interval, or every
//! `poll_interval` with a drain function) and takes everything waiting at once: a producer
//! never wakes it, so a record costs the producer a queue push and no system call.
//! [`LogThread::stop`] wakes it, writes what is queued, finishes the file and returns its
//! stats.

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{self, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::error::LogError;
use crate::writer::{ChannelId, LogStats, McapLog};

/// One message for the log; times are `CLOCK_MONOTONIC` ns.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Record {
    pub channel: ChannelId,
    pub log_ns: u64,
    pub publish_ns: u64,
    pub data: Vec<u8>,
}

/// The flush interval of the Python recorder (and `service.flush_interval_s`'s default).
pub const DEFAULT_FLUSH_INTERVAL: Duration = Duration::from_millis(50);

/// Looks at the source after stop, at most.
const FINAL_TAKES: usize = 64;

struct Shared {
    stop: AtomicBool,
    dropped: AtomicU64,
    /// The writer thread's OS thread id (0 until it has started).
    tid: AtomicU64,
    /// Records in the queue (the queue itself is unbounded: it holds only what waits).
    queued: AtomicUsize,
    capacity: usize,
}

/// The producers' end of [`LogThread::spawn`]'s queue (cheap to clone).
#[derive(Clone)]
pub struct LogSender {
    tx: Sender<Record>,
    shared: Arc<Shared>,
}

impl LogSender {
    /// Queue a record without blocking; false (and counted) when the queue is full or the
    /// writer has stopped.
    pub fn push(&self, record: Record) -> bool {
        let s = &self.shared;
        if s.queued.fetch_add(1, Ordering::AcqRel) >= s.capacity {
            s.queued.fetch_sub(1, Ordering::AcqRel);
        } else if self.tx.send(record).is_ok() {
            return true;
        }
        s.dropped.fetch_add(1, Ordering::Relaxed);
        false
    }

    /// Records not taken so far.
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }
}

/// A producer's drain function: appends the records waiting.
type DrainFn = Box<dyn FnMut(&mut Vec<Record>) + Send>;

/// Where the thread's records come from: its queue, and a producer's drain function.
struct Source {
    rx: mpsc::Receiver<Record>,
    drain: Option<DrainFn>,
}

/// A log being written by its own thread.
pub struct LogThread {
    handle: Option<JoinHandle<Result<LogStats, LogError>>>,
    shared: Arc<Shared>,
    path: std::path::PathBuf,
}

impl LogThread {
    /// Run `log` on a thread fed by a queue of at most `capacity` records, taken and
    /// written every `flush_interval`.
    pub fn spawn(
        log: McapLog,
        flush_interval: Duration,
        capacity: usize,
    ) -> Result<(LogThread, LogSender), LogError> {
        Self::start(log, flush_interval, flush_interval, capacity, None)
    }

    /// As [`LogThread::spawn`], and the thread also calls `drain` every `poll_interval` (and
    /// at stop until it gives nothing); `drain` appends the records waiting to the vector it
    /// is given. For a producer with a bounded queue of its own (that counts its own drops),
    /// beside producers that use the returned [`LogSender`].
    pub fn spawn_with_drain(
        log: McapLog,
        flush_interval: Duration,
        capacity: usize,
        poll_interval: Duration,
        drain: impl FnMut(&mut Vec<Record>) + Send + 'static,
    ) -> Result<(LogThread, LogSender), LogError> {
        let drain: DrainFn = Box::new(drain);
        Self::start(log, flush_interval, poll_interval, capacity, Some(drain))
    }

    fn start(
        log: McapLog,
        flush_interval: Duration,
        poll_interval: Duration,
        capacity: usize,
        drain: Option<DrainFn>,
    ) -> Result<(LogThread, LogSender), LogError> {
        let (tx, rx) = mpsc::channel();
        let source = Source { rx, drain };
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            dropped: AtomicU64::new(0),
            tid: AtomicU64::new(0),
            queued: AtomicUsize::new(0),
            capacity,
        });
        let path = log.path().to_path_buf();
        let inner = shared.clone();
        let handle = std::thread::Builder::new()
            .name("mca-log".into())
            .spawn(move || {
                inner.tid.store(os_thread_id(), Ordering::Relaxed);
                run(log, flush_interval, poll_interval, source, &inner)
            })
            .map_err(|e| LogError::Thread {
                path: path.clone(),
                what: e.to_string(),
            })?;
        let sender = LogSender {
            tx,
            shared: shared.clone(),
        };
        let thread = LogThread {
            handle: Some(handle),
            shared,
            path,
        };
        Ok((thread, sender))
    }

    /// Records its queue did not take so far (a drain function's producer counts its own).
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// The writer thread's OS thread id (Linux tid), once it has started.
    pub fn native_id(&self) -> Option<u64> {
        Some(self.shared.tid.load(Ordering::Relaxed)).filter(|&t| t != 0)
    }

    /// Write what is queued, finish the file and return what was written.
    pub fn stop(mut self) -> Result<LogStats, LogError> {
        self.stop_and_join()
    }

    fn stop_and_join(&mut self) -> Result<LogStats, LogError> {
        let Some(handle) = self.handle.take() else {
            return Err(LogError::Thread {
                path: self.path.clone(),
                what: "already stopped".into(),
            });
        };
        self.shared.stop.store(true, Ordering::Release);
        handle.thread().unpark();
        let mut stats = handle.join().map_err(|_| LogError::Thread {
            path: self.path.clone(),
            what: "panicked".into(),
        })??;
        stats.dropped = self.dropped();
        Ok(stats)
    }
}

impl Drop for LogThread {
    /// A thread not stopped explicitly still finishes its file.
    fn drop(&mut self) {
        if self.handle.is_some() {
            let _ = self.stop_and_join();
        }
    }
}

fn run(
    mut log: McapLog,
    flush_interval: Duration,
    poll_interval: Duration,
    mut source: Source,
    shared: &Shared,
) -> Result<LogStats, LogError> {
    let mut batch = Vec::new();
    let mut next_flush = Instant::now() + flush_interval;
    loop {
        let wait = next_flush
            .saturating_duration_since(Instant::now())
            .min(poll_interval);
        std::thread::park_timeout(wait);
        let stopping = shared.stop.load(Ordering::Acquire);
        take(&mut source, &mut batch, shared);
        for r in batch.drain(..) {
            log.write(r.channel, r.log_ns, r.publish_ns, &r.data)?;
        }
        if stopping {
            break;
        }
        let now = Instant::now();
        if now >= next_flush {
            log.flush()?;
            next_flush = now + flush_interval;
        }
    }
    // what a producer still pushed (bounded, should one keep pushing), then the summary
    for _ in 0..FINAL_TAKES {
        take(&mut source, &mut batch, shared);
        if batch.is_empty() {
            break;
        }
        for r in batch.drain(..) {
            log.write(r.channel, r.log_ns, r.publish_ns, &r.data)?;
        }
    }
    log.finish()
}

/// Append every record waiting in `source` to `out`.
fn take(source: &mut Source, out: &mut Vec<Record>, shared: &Shared) {
    let before = out.len();
    out.extend(source.rx.try_iter());
    shared
        .queued
        .fetch_sub(out.len() - before, Ordering::AcqRel);
    if let Some(drain) = &mut source.drain {
        drain(out);
    }
}

/// The calling thread's Linux tid, read from procfs (0 if unavailable).
fn os_thread_id() -> u64 {
    std::fs::read_link("/proc/thread-self")
        .ok()
        .and_then(|p| p.file_name()?.to_str()?.parse().ok())
        .unwrap_or(0)
}
