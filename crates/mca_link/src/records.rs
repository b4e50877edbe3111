//! What the log needs, handed from the data plane to the recorder through bounded queues.
//!
//! The data-plane threads only ever `try` to push: a recorder that falls behind costs it
//! nothing but the records that did not fit, counted per topic (status `log_dropped`; the
//! recorder logs the counts as an event). Two queues, so that the rare JSON records (state
//! changes, request verdicts, rejected samples) are never crowded out by the per-tick ones.

use std::sync::atomic::{AtomicU64, Ordering};

use crossbeam_queue::ArrayQueue;

/// The log's topics (the recorder's MCAP channels).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Topic {
    /// CDR `ReceivedMotion`, one per sample the core judged.
    VehicleMotion,
    /// CDR `PlatformCommand`, one per published command.
    PlatformCommand,
    /// CDR `TickTiming`, one per tick.
    Tick,
    /// JSON: a rejected or malformed sample.
    InputRejected,
    /// JSON: a state change, a request and its verdict, a fault.
    Events,
    /// CDR `ActuatorCommand`, one per published command of a hexapod.
    PlatformActuators,
}

/// Every topic, in the order of [`LogQueue::dropped`].
pub const TOPICS: [Topic; 6] = [
    Topic::VehicleMotion,
    Topic::PlatformCommand,
    Topic::Tick,
    Topic::InputRejected,
    Topic::Events,
    Topic::PlatformActuators,
];

impl Topic {
    /// The MCAP topic name.
    pub fn name(self) -> &'static str {
        match self {
            Topic::VehicleMotion => "/vehicle/motion",
            Topic::PlatformCommand => "/platform/command",
            Topic::Tick => "/tick",
            Topic::InputRejected => "/input/rejected",
            Topic::Events => "/events",
            Topic::PlatformActuators => "/platform/actuators",
        }
    }

    fn index(self) -> usize {
        self as usize
    }

    fn is_json(self) -> bool {
        matches!(self, Topic::InputRejected | Topic::Events)
    }
}

/// One message for the log; times are `CLOCK_MONOTONIC` ns.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LogRecord {
    pub topic: Topic,
    pub log_ns: u64,
    pub publish_ns: u64,
    pub data: Vec<u8>,
}

/// The two bounded queues and the per-topic drop counts.
pub struct LogQueue {
    bulk: ArrayQueue<LogRecord>,
    json: ArrayQueue<LogRecord>,
    dropped: [AtomicU64; TOPICS.len()],
}

impl LogQueue {
    /// `bulk_capacity` records of the CDR topics, `json_capacity` of the JSON ones.
    pub fn new(bulk_capacity: usize, json_capacity: usize) -> LogQueue {
        LogQueue {
            bulk: ArrayQueue::new(bulk_capacity.max(1)),
            json: ArrayQueue::new(json_capacity.max(1)),
            dropped: Default::default(),
        }
    }

    /// Queue a record; false = full, the record is dropped and counted. Never blocks.
    pub fn push(&self, record: LogRecord) -> bool {
        let topic = record.topic;
        let queue = if topic.is_json() {
            &self.json
        } else {
            &self.bulk
        };
        if queue.push(record).is_err() {
            self.dropped[topic.index()].fetch_add(1, Ordering::Relaxed);
            return false;
        }
        true
    }

    /// Take up to `max` records, the JSON ones first.
    pub fn drain(&self, max: usize) -> Vec<LogRecord> {
        let mut out = Vec::with_capacity(max.min(self.len()));
        while out.len() < max {
            match self.json.pop().or_else(|| self.bulk.pop()) {
                Some(r) => out.push(r),
                None => break,
            }
        }
        out
    }

    /// Records waiting.
    pub fn len(&self) -> usize {
        self.bulk.len() + self.json.len()
    }

    /// True when nothing waits.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Records dropped so far, per topic in [`TOPICS`] order.
    pub fn dropped(&self) -> [u64; TOPICS.len()] {
        std::array::from_fn(|k| self.dropped[k].load(Ordering::Relaxed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(topic: Topic, n: u64) -> LogRecord {
        LogRecord {
            topic,
            log_ns: n,
            publish_ns: n,
            data: vec![n as u8],
        }
    }

    #[test]
    fn a_full_queue_counts_what_it_could_not_take_per_topic() {
        let q = LogQueue::new(3, 2);
        for n in 0..5 {
            q.push(rec(Topic::Tick, n));
        }
        assert!(q.push(rec(Topic::Events, 0)));
        assert!(q.push(rec(Topic::InputRejected, 1)));
        assert!(!q.push(rec(Topic::Events, 2)), "the JSON queue holds 2");
        assert_eq!(q.dropped(), [0, 0, 2, 0, 1, 0]);
        assert_eq!(q.len(), 5);
        let got = q.drain(10);
        let topics: Vec<_> = got.iter().map(|r| (r.topic, r.log_ns)).collect();
        assert_eq!(
            topics,
            [
                (Topic::Events, 0),
                (Topic::InputRejected, 1),
                (Topic::Tick, 0),
                (Topic::Tick, 1),
                (Topic::Tick, 2)
            ]
        );
        assert!(q.is_empty());
        // room again: nothing more is dropped
        assert!(q.push(rec(Topic::PlatformCommand, 9)));
        assert_eq!(q.dropped(), [0, 0, 2, 0, 1, 0]);
    }

    #[test]
    fn drain_takes_at_most_max_and_keeps_the_order() {
        let q = LogQueue::new(100, 4);
        for n in 0..50 {
            q.push(rec(Topic::PlatformCommand, n));
        }
        let a = q.drain(20);
        let b = q.drain(100);
        assert_eq!(a.len(), 20);
        assert_eq!(b.len(), 30);
        let order: Vec<u64> = a.iter().chain(&b).map(|r| r.log_ns).collect();
        assert_eq!(order, (0..50).collect::<Vec<_>>());
    }
}
