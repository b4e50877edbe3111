//! What the data plane counts (`Plane::counts`); `mca serve`'s status reports it.

use crate::records::TOPICS;

/// Counters of the data plane (status).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PlaneCounts {
    /// Payloads that were not a valid VehicleMotion.
    pub malformed: u64,
    /// Valid samples the engine's input queue could not take.
    pub queue_full: u64,
    pub commands_published: u64,
    /// Commands at rest not published between two heartbeats ([`crate::rest::RestHeartbeat`]).
    pub commands_skipped_at_rest: u64,
    /// Puts zenoh refused (the command was still logged).
    pub put_errors: u64,
    /// Longest `put` of a command (ns).
    pub max_put_ns: u64,
    /// Longest wait from a tick's end to its command's publication (ns).
    pub max_publish_delay_ns: u64,
    /// Log records dropped because the recorder fell behind, per topic (records::TOPICS).
    pub log_dropped: [u64; TOPICS.len()],
    /// A hexapod's commands the runtime guard held safe (None: no hexapod).
    pub actuators_held: Option<u64>,
}
