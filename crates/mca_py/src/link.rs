//! `_core.Link`: the Rust data plane (mca_link) on the server's one Zenoh session, and the
//! small API the Python control plane uses on that session. Every wait releases the GIL.

use std::sync::Mutex;
use std::time::Duration;

use mca_link::plane::PlaneCounts;
use mca_link::queries::PendingQuery;
use mca_link::records::{LogRecord, TOPICS};
use mca_link::wire;
use mca_link::{Link, LinkConfig};
use mca_log::Record;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::engine::PyEngine;
use crate::errors::{input, McaError, ProtocolError, StateError};
use crate::kinematics::PyHexapod;
use crate::mcap_log::PyMcapLog;
use crate::names;

/// Longest uninterrupted wait before Python signals (Ctrl-C) are checked.
const SIGNAL_CHECK: Duration = Duration::from_millis(50);

fn seconds(timeout_s: f64) -> PyResult<Duration> {
    if timeout_s.is_nan() || timeout_s < 0.0 {
        return Err(input(format!("timeout_s must be >= 0, got {timeout_s}")));
    }
    Ok(Duration::from_secs_f64(timeout_s.min(1e9)))
}

#[pyclass(module = "mca_server._core", name = "Link", frozen)]
pub struct PyLink {
    link: Link,
}

#[pymethods]
impl PyLink {
    #[new]
    #[pyo3(signature = (engine, zenoh_json5, prefix, rig, io_priority = 0, keep_tids = Vec::new(),
                        log_capacity = 32_768, query_capacity = 64, hexapod = None,
                        rest_command_rate_hz = 50.0))]
    #[allow(clippy::too_many_arguments)] // reason: Python keyword arguments of the constructor
    fn new(
        py: Python<'_>,
        engine: &PyEngine,
        zenoh_json5: String,
        prefix: String,
        rig: String,
        io_priority: i32,
        keep_tids: Vec<i32>,
        log_capacity: usize,
        query_capacity: usize,
        hexapod: Option<PyRef<'_, PyHexapod>>,
        rest_command_rate_hz: f64,
    ) -> PyResult<Self> {
        if !(0..=99).contains(&io_priority) {
            return Err(input(format!(
                "io_priority must be in 0..=99, got {io_priority}"
            )));
        }
        if !(rest_command_rate_hz.is_finite() && rest_command_rate_hz > 0.0) {
            return Err(input(format!(
                "rest_command_rate_hz must be a number > 0, got {rest_command_rate_hz}"
            )));
        }
        let cfg = LinkConfig {
            zenoh_json5,
            prefix,
            rig,
            io_priority,
            keep_tids,
            log_capacity,
            query_capacity,
            guard: hexapod.map(|h| h.guard()),
            rest_command_rate_hz,
        };
        let shared = engine.shared();
        let link = py
            .detach(|| Link::open(shared, &cfg))
            .map_err(|e| McaError::new_err(e.to_string()))?;
        Ok(PyLink { link })
    }

    /// Start the publisher thread and declare the liveliness token.
    fn start(&self, py: Python<'_>) -> PyResult<()> {
        py.detach(|| self.link.start())
            .map_err(|e| McaError::new_err(e.to_string()))
    }

    /// Inputs stop, the engine stops, the last ticks are published and logged, the session
    /// closes (GIL released).
    fn stop(&self, py: Python<'_>) {
        py.detach(|| self.link.stop());
    }

    /// The next control/config query, waiting at most `timeout_s`; None if none came.
    fn next_query(&self, py: Python<'_>, timeout_s: f64) -> PyResult<Option<PyQuery>> {
        let deadline = std::time::Instant::now() + seconds(timeout_s)?;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            let slice = left.min(SIGNAL_CHECK);
            if let Some(q) = py.detach(|| self.link.queries().next(slice)) {
                return Ok(Some(PyQuery {
                    kind: q.kind.name(),
                    request: q.request.clone(),
                    query: Mutex::new(Some(q)),
                }));
            }
            py.check_signals()?;
            if left <= SIGNAL_CHECK {
                return Ok(None);
            }
        }
    }

    /// Queue a control request for the next tick and wait for its verdict:
    /// (accepted, tick). StateError: queue full, refused while stopped, or no verdict in time.
    #[pyo3(signature = (request, timeout_s = 1.0))]
    fn request(&self, py: Python<'_>, request: &str, timeout_s: f64) -> PyResult<(bool, u64)> {
        let req = names::request(request)?;
        let timeout = seconds(timeout_s)?;
        let verdict = py
            .detach(|| self.link.plane().request(req, timeout))
            .map_err(StateError::new_err)?;
        Ok((verdict.accepted, verdict.tick))
    }

    /// Put a status document (JSON text) on `<prefix>/<rig>/status`.
    fn put_status(&self, py: Python<'_>, json: String) -> PyResult<()> {
        py.detach(|| self.link.put_status(&json))
            .map_err(|e| McaError::new_err(e.to_string()))
    }

    /// Take up to `max_records` log records, grouped by topic:
    /// [(topic, log_ns list, publish_ns list, payload list)], each group in queue order.
    #[pyo3(signature = (max_records = 65_536))]
    fn drain_log<'py>(&self, py: Python<'py>, max_records: usize) -> Vec<TopicBatch<'py>> {
        let records = self.link.plane().log().drain(max_records);
        group(py, &records)
    }

    /// From now on the publisher thread hands every log record to `log` (the Rust writer),
    /// every few ms, without Python; ``drain_log`` then returns nothing. LogError if `log`
    /// lacks one of the data plane's channels.
    fn record_to(&self, log: PyRef<'_, PyMcapLog>) -> PyResult<()> {
        let names: Vec<&str> = TOPICS.iter().map(|t| t.name()).collect();
        let (sender, ids) = log.feed(&names)?;
        self.link
            .plane()
            .forward_log(Box::new(move |records: Vec<LogRecord>| {
                for r in records {
                    let k = TOPICS.iter().position(|t| *t == r.topic).unwrap_or(0);
                    sender.push(Record {
                        channel: ids[k],
                        log_ns: r.log_ns,
                        publish_ns: r.publish_ns,
                        data: r.data,
                    });
                }
            }));
        Ok(())
    }

    /// Records waiting for the recorder.
    fn pending_log(&self) -> usize {
        self.link.plane().log().len()
    }

    /// Counters of the data plane (see the stub for the keys).
    fn status<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c: PlaneCounts = self.link.plane().counts();
        let d = PyDict::new(py);
        d.set_item("rejected_malformed", c.malformed)?;
        d.set_item("dropped_queue_full", c.queue_full)?;
        d.set_item("commands_published", c.commands_published)?;
        d.set_item("commands_skipped_at_rest", c.commands_skipped_at_rest)?;
        d.set_item("put_errors", c.put_errors)?;
        d.set_item("max_put_us", c.max_put_ns as f64 / 1e3)?;
        d.set_item("max_publish_delay_us", c.max_publish_delay_ns as f64 / 1e3)?;
        let dropped = PyDict::new(py);
        for (topic, n) in TOPICS.iter().zip(c.log_dropped) {
            dropped.set_item(topic.name(), n)?;
        }
        d.set_item("log_dropped", dropped)?;
        if let Some(held) = c.actuators_held {
            d.set_item("actuator_commands_held", held)?;
        }
        d.set_item("log_pending", self.link.plane().log().len())?;
        d.set_item("queries_refused", self.link.queries().refused())?;
        let io = self.link.io_realtime();
        d.set_item("io_priority", io.priority)?;
        d.set_item("io_threads_raised", io.raised)?;
        d.set_item("io_threads_refused", io.refused)?;
        d.set_item("io_refused_errno", io.refused_errno)?;
        Ok(d)
    }
}

/// One topic's records of a drain: (topic, log_ns, publish_ns, payloads).
type TopicBatch<'py> = (&'static str, Vec<u64>, Vec<u64>, Vec<Bound<'py, PyBytes>>);

fn group<'py>(py: Python<'py>, records: &[LogRecord]) -> Vec<TopicBatch<'py>> {
    let mut out = Vec::new();
    for topic in TOPICS {
        let mine: Vec<&LogRecord> = records.iter().filter(|r| r.topic == topic).collect();
        if mine.is_empty() {
            continue;
        }
        out.push((
            topic.name(),
            mine.iter().map(|r| r.log_ns).collect(),
            mine.iter().map(|r| r.publish_ns).collect(),
            mine.iter().map(|r| PyBytes::new(py, &r.data)).collect(),
        ));
    }
    out
}

/// A `control` or `config` query waiting for its answer; the first answer ends it (the
/// querier learns at once that no more replies come).
#[pyclass(module = "mca_server._core", name = "Query", frozen)]
pub struct PyQuery {
    kind: &'static str,
    request: String,
    query: Mutex<Option<PendingQuery>>,
}

impl PyQuery {
    fn answer(
        &self,
        py: Python<'_>,
        send: impl FnOnce(&PendingQuery) -> Result<(), String> + Send,
    ) -> PyResult<()> {
        let taken = self
            .query
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take();
        let Some(query) = taken else {
            return Err(StateError::new_err("this query was answered already"));
        };
        py.detach(move || send(&query)).map_err(McaError::new_err)
    }
}

#[pymethods]
impl PyQuery {
    /// `"control"` or `"config"`.
    #[getter]
    fn kind(&self) -> &'static str {
        self.kind
    }

    /// The request text (payload, else the `request=` parameter), trimmed, lower case.
    #[getter]
    fn request(&self) -> &str {
        &self.request
    }

    /// Answer with `json` and end the query (GIL released); StateError if answered already.
    fn reply(&self, py: Python<'_>, json: String) -> PyResult<()> {
        self.answer(py, move |q| q.reply(&json))
    }

    /// Answer with an error reply `json` and end the query (GIL released).
    fn reply_err(&self, py: Python<'_>, json: String) -> PyResult<()> {
        self.answer(py, move |q| q.reply_err(&json))
    }
}

/// The Rust encoder of `PlatformCommand` (what the data plane puts), for tests and tools.
#[pyfunction]
pub fn encode_platform_command<'py>(
    py: Python<'py>,
    state: u8,
    seq: u64,
    tick: u64,
    stamp_ns: i64,
    input_seq: u64,
    row: [f64; 19],
) -> Bound<'py, PyBytes> {
    let h = wire::CommandHeader {
        state,
        seq,
        tick,
        stamp_ns,
        input_seq,
    };
    PyBytes::new(py, &wire::encode_platform_command(&h, &row))
}

/// The Rust decoder of `VehicleMotion`: (seq, stamp_ns, specific_force, angular_rate);
/// ProtocolError with the data plane's reason when the payload is malformed.
#[pyfunction]
#[allow(clippy::type_complexity)]
pub fn decode_vehicle_motion(payload: &[u8]) -> PyResult<(u64, i64, [f64; 3], [f64; 3])> {
    let m =
        wire::decode_vehicle_motion(payload).map_err(|e| ProtocolError::new_err(e.to_string()))?;
    Ok((
        m.seq,
        m.stamp_ns,
        m.specific_force_m_s2,
        m.angular_rate_rad_s,
    ))
}
