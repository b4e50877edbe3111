//! The real-time data plane of `mca serve`, in Rust threads that never take the GIL.
//!
//! - [`link::Link`] owns the server's one Zenoh session (opened from the same JSON5 config
//!   as before: TLS, mTLS, user/password, ACL, the listen endpoint);
//! - the vehicle-motion subscriber's callback, on a zenoh thread, decodes and checks each
//!   CDR payload ([`wire`]) and hands it to the core's engine with its receive stamp
//!   ([`plane::Plane::ingest`]);
//! - the engine's tick thread encodes each tick's command and puts it with the protocol's QoS
//!   (express, BLOCK, REAL_TIME) right after the tick, with a hexapod's guard and actuator
//!   set-points ([`plane::Plane::publish_on_tick`]); a publisher thread turns the engine's
//!   events into log records every few ms ([`plane::Plane::pump_once`]);
//! - everything the log needs leaves through bounded queues ([`records::LogQueue`]) that the
//!   recorder drains; what does not fit is counted, never waited for;
//! - the control plane (Python) takes `control`/`config` queries from a bounded inbox
//!   ([`queries::QueryChannel`]), puts the status and asks for control requests' verdicts
//!   ([`plane::Plane::request`]) on the same session.

pub mod keys;
pub mod link;
pub mod names;
pub mod plane;
pub mod queries;
pub mod records;
pub mod rest;
pub mod rt;
pub mod status;
pub mod wire;

pub use link::{Link, LinkConfig, LinkError};
