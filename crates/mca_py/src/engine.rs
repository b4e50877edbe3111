//! `_core.Engine`: the real-time tick thread (mca_core::engine), GIL-free.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use mca_core::cueing::Cueing;
use mca_core::engine::{Engine, EngineConfig, EngineEvent, RealtimeStatus};
use mca_core::sample::VehicleSample;
use mca_link::names::FieldValue;
use numpy::PyArray2;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::errors::{input, to_py, StateError};
use crate::{names, rows, table};

/// Longest uninterrupted wait before Python signals (Ctrl-C) are checked.
const SIGNAL_CHECK: Duration = Duration::from_millis(50);

#[pyclass(module = "mca_server._core", name = "Engine", frozen)]
pub struct PyEngine {
    engine: Arc<Engine>,
}

impl PyEngine {
    /// The engine, shared with the data plane (`_core.Link`).
    pub(crate) fn shared(&self) -> Arc<Engine> {
        Arc::clone(&self.engine)
    }
}

#[pymethods]
impl PyEngine {
    #[new]
    #[pyo3(signature = (table_path, algorithm = "mpc", tick_rate_hz = 1000.0, spin_us = 0.0,
                        realtime_priority = 0, queue_capacity = 65536, supervised = true,
                        phase_lock = true, phase_target_us = 50.0, input_wait_us = 300.0,
                        early_start_us = 200.0))]
    #[allow(clippy::too_many_arguments)] // reason: Python keyword arguments of the constructor
    fn new(
        table_path: PathBuf,
        algorithm: &str,
        tick_rate_hz: f64,
        spin_us: f64,
        realtime_priority: i32,
        queue_capacity: usize,
        supervised: bool,
        phase_lock: bool,
        phase_target_us: f64,
        input_wait_us: f64,
        early_start_us: f64,
    ) -> PyResult<Self> {
        let algorithm = names::algorithm(algorithm)?;
        if !(tick_rate_hz.is_finite() && tick_rate_hz > 0.0) {
            return Err(input(format!(
                "tick_rate_hz must be a positive number, got {tick_rate_hz}"
            )));
        }
        if !(phase_target_us.is_finite() && phase_target_us >= 0.0) {
            return Err(input(format!(
                "phase_target_us must be a number >= 0, got {phase_target_us}"
            )));
        }
        for (name, v) in [
            ("input_wait_us", input_wait_us),
            ("early_start_us", early_start_us),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(input(format!("{name} must be a number >= 0, got {v}")));
            }
        }
        let table = table::load(&table_path)?;
        let cueing =
            Cueing::new(&table, algorithm, 1.0 / tick_rate_hz, supervised).map_err(to_py)?;
        let config = EngineConfig {
            tick_rate_hz,
            spin_us,
            realtime_priority,
            queue_capacity,
            phase_lock,
            phase_target_ns: (phase_target_us * 1e3).round() as u64,
            input_wait_ns: (input_wait_us * 1e3).round() as u64,
            early_start_ns: (early_start_us * 1e3).round() as u64,
        };
        let engine = Engine::new(cueing, config).map_err(to_py)?;
        Ok(PyEngine {
            engine: Arc::new(engine),
        })
    }

    /// Start the tick thread (StateError if it runs already).
    fn start(&self) -> PyResult<()> {
        self.engine.start().map_err(to_py)
    }

    /// Stop the tick thread and join it (GIL released while joining).
    fn stop(&self, py: Python<'_>) -> PyResult<()> {
        py.detach(|| self.engine.stop()).map_err(to_py)
    }

    /// Hand over one sample, stamped on receipt; never blocks. False = input queue full (dropped).
    fn push_input(&self, seq: u64, t_sender_s: f64, values: Vec<f64>) -> PyResult<bool> {
        let [ax, ay, az, p, q, r] = values[..] else {
            return Err(input(format!(
                "values must be [ax, ay, az, p, q, r] (6 values), got {}",
                values.len()
            )));
        };
        let sample = VehicleSample {
            seq,
            t_s: t_sender_s,
            specific_force_m_s2: [ax, ay, az],
            angular_rate_rad_s: [p, q, r],
        };
        Ok(self.engine.push_input(sample))
    }

    /// Move the deadline grid by `delta_ns` (positive = later), applied at the next tick;
    /// InputError unless |delta_ns| < period.
    fn shift_phase(&self, delta_ns: i64) -> PyResult<()> {
        self.engine.shift_phase(delta_ns).map_err(to_py)
    }

    /// A control request, applied at the next tick (verdict as an event); when stopped,
    /// applied at once (StateError if invalid in the current state).
    fn request(&self, req: &str) -> PyResult<()> {
        let queued = self.engine.request(names::request(req)?).map_err(to_py)?;
        if !queued {
            return Err(StateError::new_err(format!(
                "control queue full, request {req:?} dropped"
            )));
        }
        Ok(())
    }

    /// Block (GIL released) until output is ready or `timeout_s` passes; True = ready.
    fn wait(&self, py: Python<'_>, timeout_s: f64) -> PyResult<bool> {
        if timeout_s.is_nan() || timeout_s < 0.0 {
            return Err(input(format!("timeout_s must be >= 0, got {timeout_s}")));
        }
        let deadline = std::time::Instant::now() + Duration::from_secs_f64(timeout_s.min(1e9));
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            let slice = left.min(SIGNAL_CHECK);
            if py.detach(|| self.engine.wait(slice)) {
                return Ok(true);
            }
            py.check_signals()?;
            if left <= SIGNAL_CHECK {
                return Ok(false);
            }
        }
    }

    /// Take everything produced so far: commands (k, 19), ticks (k, len(TICK_COLUMNS)), events.
    #[pyo3(signature = (max_records = None))]
    #[allow(clippy::type_complexity)]
    fn drain<'py>(
        &self,
        py: Python<'py>,
        max_records: Option<usize>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyList>,
    )> {
        let k = self
            .engine
            .pending_records()
            .min(max_records.unwrap_or(usize::MAX));
        let width = rows::TICK_COLUMNS.len();
        let mut commands = Vec::with_capacity(k * 19);
        let mut ticks = vec![0.0; k * width];
        let mut taken = 0;
        for row in ticks.chunks_exact_mut(width) {
            let Some(rec) = self.engine.pop_record() else {
                break;
            };
            commands.extend_from_slice(&rec.command.row);
            rows::tick_row(&rec, row);
            taken += 1;
        }
        ticks.truncate(taken * width);
        let commands = numpy::ndarray::Array2::from_shape_vec((taken, 19), commands)
            .map_err(|e| input(e.to_string()))?;
        let ticks = numpy::ndarray::Array2::from_shape_vec((taken, width), ticks)
            .map_err(|e| input(e.to_string()))?;
        let events = PyList::empty(py);
        while let Some(event) = self.engine.pop_event() {
            events.append(event_dict(py, &event)?)?;
        }
        Ok((
            PyArray2::from_owned_array(py, commands),
            PyArray2::from_owned_array(py, ticks),
            events,
        ))
    }

    /// Counters and timing figures (see the stub for the keys).
    fn status<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.engine.status();
        let d = PyDict::new(py);
        d.set_item("running", s.running)?;
        d.set_item("state", names::state(s.state))?;
        d.set_item("ticks", s.ticks)?;
        d.set_item("late_ticks", s.late_ticks)?;
        d.set_item("missed_ticks", s.missed_ticks)?;
        d.set_item("max_lateness_us", s.max_lateness_ns as f64 / 1e3)?;
        d.set_item("max_compute_us", s.max_compute_ns as f64 / 1e3)?;
        d.set_item("resyncs", s.resyncs)?;
        d.set_item("inputs_received", s.inputs_received)?;
        d.set_item("inputs_dropped", s.inputs_dropped)?;
        d.set_item("requests_dropped", s.requests_dropped)?;
        d.set_item("records_dropped", s.records_dropped)?;
        d.set_item("events_dropped", s.events_dropped)?;
        let (rt, errno) = match s.realtime {
            RealtimeStatus::NotRequested => ("not_requested", 0),
            RealtimeStatus::Applied => ("applied", 0),
            RealtimeStatus::Failed(e) => ("failed", e),
            RealtimeStatus::Pending => ("pending", 0),
        };
        d.set_item("realtime", rt)?;
        d.set_item("realtime_errno", errno)?;
        d.set_item("period_ns", s.period_ns)?;
        d.set_item("phase_lock", s.phase_lock.name())?;
        d.set_item("phase_lead_us", s.phase_lead_ns.map(|v| v as f64 / 1e3))?;
        d.set_item("phase_shift_us", s.phase_shift_ns as f64 / 1e3)?;
        d.set_item(
            "phase_target_us",
            self.engine.config().phase_target_ns as f64 / 1e3,
        )?;
        d.set_item(
            "input_wait_us",
            self.engine.config().input_wait_ns as f64 / 1e3,
        )?;
        d.set_item(
            "early_start_us",
            self.engine.config().early_start_ns as f64 / 1e3,
        )?;
        d.set_item("input_waits", s.input_waits)?;
        d.set_item("input_wait_timeouts", s.input_wait_timeouts)?;
        d.set_item("counters", rows::counters(py, &s.counters)?)?;
        Ok(d)
    }

    #[getter]
    fn state(&self) -> &'static str {
        names::state(self.engine.state())
    }

    #[getter]
    fn running(&self) -> bool {
        self.engine.is_running()
    }
}

fn event_dict<'py>(py: Python<'py>, event: &EngineEvent) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (key, value) in mca_link::names::event_fields(event) {
        match value {
            FieldValue::U64(x) => d.set_item(key, x)?,
            FieldValue::F64(x) => d.set_item(key, x)?,
            FieldValue::Bool(x) => d.set_item(key, x)?,
            FieldValue::Text(x) => d.set_item(key, x)?,
            FieldValue::None => d.set_item(key, py.None())?,
        }
    }
    Ok(d)
}
