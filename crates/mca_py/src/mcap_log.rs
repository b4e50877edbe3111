//! `_core.McapLog`: the Rust MCAP writer (crate `mca_log`) on its own thread, with the
//! producer methods of the Python `Recorder` (`put`, `put_many`, `put_json`, `close`).
//!
//! `put*` only try-push into a bounded queue (a record that does not fit is counted in
//! `dropped`); the file is written, flushed every `flush_interval_s` and finished by a Rust
//! thread that never takes the GIL.

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use mca_log::{
    AttachmentSpec, ChannelId, ChannelSpec, LogSender, LogSpec, LogStats, LogThread, McapLog,
    Record,
};
use pyo3::import_exception;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyMapping};

use crate::errors::input;

import_exception!(mca_server.errors, LogError);

/// `(topic, schema name, schema encoding, schema bytes, message encoding)`.
pub type ChannelTuple<'py> = (String, String, String, Bound<'py, PyBytes>, String);
/// `(name, media type, data)`.
pub type AttachmentTuple<'py> = (String, String, Bound<'py, PyBytes>);

fn log_err(err: mca_log::LogError) -> PyErr {
    LogError::new_err(err.to_string())
}

/// A closed log's stats as the Python `Recorder` reports them (`RecorderStats`).
fn recorder_stats(py: Python<'_>, path: &std::path::Path, s: LogStats) -> PyResult<Py<PyAny>> {
    let messages = PyDict::new(py); // in channel order, as the Python recorder's
    for (topic, n) in s.topics.into_iter().zip(s.messages) {
        messages.set_item(topic, n)?;
    }
    let cls = py
        .import("mca_server.log.recorder")?
        .getattr("RecorderStats")?;
    let kwargs = PyDict::new(py);
    kwargs.set_item("longest_flush_s", s.longest_flush_ns as f64 * 1e-9)?;
    kwargs.set_item("total_flush_s", s.total_flush_ns as f64 * 1e-9)?;
    let stats = cls.call(
        (path.display().to_string(), messages, s.flushes, s.dropped),
        Some(&kwargs),
    )?;
    Ok(stats.unbind())
}

#[pyclass(module = "mca_server._core", name = "McapLog", frozen)]
pub struct PyMcapLog {
    path: PathBuf,
    topics: HashMap<String, ChannelId>,
    sender: LogSender,
    native_id: Option<u64>,
    /// The thread until `close`, then what it wrote.
    state: Mutex<(Option<LogThread>, Option<Py<PyAny>>)>,
}

impl PyMcapLog {
    /// The Python object of a log thread started in Rust (e.g. one that also drains the
    /// data plane's queue, `LogThread::spawn_with_drain`): its `put*` feed `sender`.
    pub fn from_thread(
        path: PathBuf,
        spec: &LogSpec,
        thread: LogThread,
        sender: LogSender,
    ) -> Self {
        let topics = spec
            .channels
            .iter()
            .enumerate()
            .map(|(k, c)| (c.topic.clone(), ChannelId(k)))
            .collect();
        // the thread notes its id first thing; wait for it a little
        let native_id = (0..100).find_map(|_| {
            thread.native_id().or_else(|| {
                std::thread::sleep(Duration::from_millis(1));
                None
            })
        });
        PyMcapLog {
            path,
            topics,
            sender,
            native_id,
            state: Mutex::new((Some(thread), None)),
        }
    }

    /// A producer's end of this log's queue and the channel of each of `topics` (for the
    /// data plane, which feeds the log from Rust).
    pub fn feed(&self, topics: &[&str]) -> PyResult<(LogSender, Vec<ChannelId>)> {
        let ids = topics
            .iter()
            .map(|t| self.channel(t))
            .collect::<PyResult<_>>()?;
        Ok((self.sender.clone(), ids))
    }

    fn channel(&self, topic: &str) -> PyResult<ChannelId> {
        self.topics.get(topic).copied().ok_or_else(|| {
            LogError::new_err(format!(
                "log '{}' has no channel '{topic}'",
                self.path.display()
            ))
        })
    }

    fn push(&self, channel: ChannelId, log_ns: u64, publish_ns: u64, data: Vec<u8>) {
        self.sender.push(Record {
            channel,
            log_ns,
            publish_ns,
            data,
        });
    }
}

#[pymethods]
impl PyMcapLog {
    #[new]
    #[pyo3(signature = (path, channels, metadata, attachments, library, flush_interval_s = 0.05,
                        *, version = "", chunk_size = 262_144, max_queue = 65_536))]
    #[allow(clippy::too_many_arguments)] // reason: Python keyword arguments of the constructor
    fn new(
        py: Python<'_>,
        path: PathBuf,
        channels: Vec<ChannelTuple<'_>>,
        metadata: Option<&Bound<'_, PyMapping>>,
        attachments: Vec<AttachmentTuple<'_>>,
        library: String,
        flush_interval_s: f64,
        version: &str,
        chunk_size: u64,
        max_queue: usize,
    ) -> PyResult<Self> {
        let interval = flush_interval(flush_interval_s)?;
        let spec = log_spec(
            channels,
            metadata,
            attachments,
            library,
            version,
            chunk_size,
        )?;
        let (thread, sender) = py
            .detach(|| {
                let log = McapLog::create(&path, &spec)?;
                LogThread::spawn(log, interval, max_queue)
            })
            .map_err(log_err)?;
        Ok(PyMcapLog::from_thread(path, &spec, thread, sender))
    }

    /// Log one message; `time_ns`/`publish_ns` are CLOCK_MONOTONIC ns. Never blocks.
    #[pyo3(signature = (topic, time_ns, data, publish_ns = None))]
    fn put(&self, topic: &str, time_ns: u64, data: &[u8], publish_ns: Option<u64>) -> PyResult<()> {
        let channel = self.channel(topic)?;
        self.push(
            channel,
            time_ns,
            publish_ns.unwrap_or(time_ns),
            data.to_vec(),
        );
        Ok(())
    }

    /// Log a batch of messages of one topic.
    #[pyo3(signature = (topic, times_ns, datas, publish_ns = None))]
    fn put_many(
        &self,
        topic: &str,
        times_ns: Vec<u64>,
        datas: Vec<Bound<'_, PyBytes>>,
        publish_ns: Option<Vec<u64>>,
    ) -> PyResult<()> {
        let channel = self.channel(topic)?;
        let publish_ns = publish_ns.unwrap_or_else(|| times_ns.clone());
        if times_ns.len() != datas.len() || publish_ns.len() != datas.len() {
            return Err(input(format!(
                "put_many('{topic}'): {} times, {} payloads, {} publish times",
                times_ns.len(),
                datas.len(),
                publish_ns.len()
            )));
        }
        for ((t, p), d) in times_ns.into_iter().zip(publish_ns).zip(datas) {
            self.push(channel, t, p, d.as_bytes().to_vec());
        }
        Ok(())
    }

    /// Log one JSON message (events, status, rejected samples).
    fn put_json(&self, topic: &str, time_ns: u64, obj: &Bound<'_, PyAny>) -> PyResult<()> {
        let channel = self.channel(topic)?;
        let py = obj.py();
        let kwargs = PyDict::new(py);
        kwargs.set_item("separators", (",", ":"))?;
        let text: String = py
            .import("json")?
            .call_method("dumps", (obj,), Some(&kwargs))?
            .extract()?;
        self.push(channel, time_ns, time_ns, text.into_bytes());
        Ok(())
    }

    /// Records not taken so far (queue full or log closed).
    #[getter]
    fn dropped(&self) -> u64 {
        self.sender.dropped()
    }

    /// The OS thread id of the writer thread.
    #[getter]
    fn native_id(&self) -> Option<u64> {
        self.native_id
    }

    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// Write what is queued, finish the file (summary, indexes) and close it.
    fn close(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let mut state = self
            .state
            .lock()
            .map_err(|_| LogError::new_err("log writer state poisoned"))?;
        if let Some(thread) = state.0.take() {
            let stats = py.detach(|| thread.stop()).map_err(log_err)?;
            state.1 = Some(recorder_stats(py, &self.path, stats)?);
        }
        state
            .1
            .as_ref()
            .map(|s| s.clone_ref(py))
            .ok_or_else(|| LogError::new_err(format!("writing '{}' failed", self.path.display())))
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    fn __exit__(
        &self,
        py: Python<'_>,
        _exc_type: &Bound<'_, PyAny>,
        _exc: &Bound<'_, PyAny>,
        _tb: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        self.close(py).map(|_| ())
    }
}

/// The flush interval of a Python argument (s).
pub fn flush_interval(flush_interval_s: f64) -> PyResult<Duration> {
    if !(flush_interval_s.is_finite() && flush_interval_s > 0.0) {
        return Err(input(format!(
            "flush_interval_s must be a positive number, got {flush_interval_s}"
        )));
    }
    Ok(Duration::from_secs_f64(flush_interval_s))
}

/// The [`LogSpec`] of the constructor's arguments (offset taken now).
pub fn log_spec(
    channels: Vec<ChannelTuple<'_>>,
    metadata: Option<&Bound<'_, PyMapping>>,
    attachments: Vec<AttachmentTuple<'_>>,
    library: String,
    version: &str,
    chunk_size: u64,
) -> PyResult<LogSpec> {
    let channels = channels
        .into_iter()
        .map(
            |(topic, schema_name, schema_encoding, schema_data, message_encoding)| ChannelSpec {
                topic,
                schema_name,
                schema_encoding,
                schema_data: schema_data.as_bytes().to_vec(),
                message_encoding,
            },
        )
        .collect();
    let mut spec = LogSpec::new(library, version, offset_now_ns(), channels);
    spec.chunk_size_bytes = chunk_size;
    if let Some(m) = metadata {
        for item in m.items()?.iter() {
            let (name, record): (String, BTreeMap<String, String>) = item.extract()?;
            spec.metadata.push((name, record));
        }
    }
    spec.attachments = attachments
        .into_iter()
        .map(|(name, media_type, data)| AttachmentSpec {
            name,
            media_type,
            data: data.as_bytes().to_vec(),
        })
        .collect();
    Ok(spec)
}

/// Unix time minus CLOCK_MONOTONIC now (ns), as the Python recorder takes it at start.
fn offset_now_ns() -> i64 {
    let unix_ns = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0);
    unix_ns - mca_core::engine::monotonic_ns() as i64
}
