//! `_core.Cueing`: one single-threaded cueing instance (offline cueing, tests).

use std::path::PathBuf;
use std::sync::Arc;

use mca_core::config::CUEING_AXES;
use mca_core::cueing::{Algorithm, Cueing, FirstMove};
use mca_core::drive::{cue_drive, cue_drive_with};
use mca_core::sample::{Counters, InputVerdict, PlatformCommand, TickInfo};
use mca_core::table::Table;
use numpy::ndarray::Array2;
use numpy::{PyArray1, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{input, to_py};
use crate::samples::{sample_from, vehicle_rows};
use crate::{names, replay, rows, table};

/// "accepted" or the rejection reason.
fn verdict_name(v: InputVerdict) -> &'static str {
    match names::verdict(v) {
        (_, Some(reason)) => reason,
        (accepted, None) => accepted,
    }
}

/// One cueing instance: `step` one tick at a time or `run` a whole drive.
#[pyclass(module = "mca_server._core", name = "Cueing")]
pub struct PyCueing {
    cueing: Cueing,
    table: Arc<Table>,
    algorithm: Algorithm,
    tick_dt_s: f64,
    command: PlatformCommand,
    last_info: TickInfo,
    last_verdict: Option<InputVerdict>,
    run_counters: Counters,
}

#[pymethods]
impl PyCueing {
    /// Most memory the commands of one `run`/`replay` may take (bytes): the core's bound.
    #[classattr]
    const MAX_OUTPUT_BYTES: u64 = mca_core::drive::MAX_OUTPUT_BYTES;
    /// Bytes of one output row (19 float64).
    #[classattr]
    const ROW_BYTES: u64 = mca_core::drive::ROW_BYTES;

    #[new]
    #[pyo3(signature = (table_path, algorithm = "mpc", tick_rate_hz = 1000.0, supervised = false))]
    fn new(
        table_path: PathBuf,
        algorithm: &str,
        tick_rate_hz: f64,
        supervised: bool,
    ) -> PyResult<Self> {
        let algorithm = names::algorithm(algorithm)?;
        if !(tick_rate_hz.is_finite() && tick_rate_hz > 0.0) {
            return Err(input(format!(
                "tick_rate_hz must be a positive number, got {tick_rate_hz}"
            )));
        }
        let table = Arc::new(table::load(&table_path)?);
        let tick_dt_s = 1.0 / tick_rate_hz;
        let cueing = Cueing::new(&table, algorithm, tick_dt_s, supervised).map_err(to_py)?;
        Ok(PyCueing {
            cueing,
            table,
            algorithm,
            tick_dt_s,
            command: PlatformCommand::default(),
            last_info: TickInfo::default(),
            last_verdict: None,
            run_counters: Counters::default(),
        })
    }

    /// Hand over `sample` (or nothing) and run one tick; the 19-column command.
    #[pyo3(signature = (sample = None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        sample: Option<Vec<f64>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        self.last_verdict = match sample {
            Some(values) => Some(self.cueing.push_input(&sample_from(&values)?)),
            None => None,
        };
        self.last_info = self.cueing.tick(&mut self.command);
        Ok(PyArray1::from_slice(py, &self.command.row))
    }

    /// Hand over one sample without ticking (as the engine does when several samples
    /// arrive within one tick); returns the verdict: "accepted" or the rejection reason.
    fn push(&mut self, sample: Vec<f64>) -> PyResult<&'static str> {
        let verdict = self.cueing.push_input(&sample_from(&sample)?);
        self.last_verdict = Some(verdict);
        Ok(verdict_name(verdict))
    }

    /// Cue a whole drive `(n, 7)` `[t, ax, ay, az, p, q, r]` at any rate → `(m, 19)` at the
    /// tick rate. A fresh offline run (independent of `step`); GIL released.
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        vehicle: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let rows_in = vehicle_rows(&vehicle)?;
        let table = &*self.table;
        let (algorithm, dt_s) = (self.algorithm, self.tick_dt_s);
        let (out, counters) = py
            .detach(move || {
                let mut out: Vec<[f64; 19]> = Vec::new(); // cue_drive reserves the exact size
                cue_drive(table, algorithm, dt_s, &rows_in, &mut out).map(|c| (out, c))
            })
            .map_err(to_py)?;
        self.run_counters = counters;
        let m = out.len();
        let flat = out.into_flattened();
        let arr = Array2::from_shape_vec((m, 19), flat).map_err(|e| input(e.to_string()))?;
        Ok(PyArray2::from_owned_array(py, arr))
    }

    /// As `run`, with the first move of every MPC axis from the Python callable
    /// `law(axis, theta) -> (moves, feasible)` instead of the table (e.g. the same mp-QP
    /// solved online): `((m, 19) rows, calls that said infeasible)`. Holds the GIL.
    fn run_with_law<'py>(
        &self,
        py: Python<'py>,
        vehicle: PyReadonlyArray2<'py, f64>,
        law: &Bound<'py, PyAny>,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, u64)> {
        if self.algorithm != Algorithm::ExplicitMpc {
            return Err(input(
                "run_with_law replaces the explicit MPC law: use algorithm 'mpc'",
            ));
        }
        let rows_in = vehicle_rows(&vehicle)?;
        let mut py_law = PyLaw {
            law,
            error: None,
            infeasible: 0,
        };
        let mut out: Vec<[f64; 19]> = Vec::new();
        cue_drive_with(&self.table, self.tick_dt_s, &rows_in, &mut out, &mut py_law)
            .map_err(to_py)?;
        if let Some(err) = py_law.error {
            return Err(err);
        }
        let m = out.len();
        let arr = Array2::from_shape_vec((m, 19), out.into_flattened())
            .map_err(|e| input(e.to_string()))?;
        Ok((PyArray2::from_owned_array(py, arr), py_law.infeasible))
    }

    /// Re-run a logged session in one call (GIL released): `n_ticks` ticks from this
    /// Cueing's next tick; per tick its requests (refusals ignored), then its input rows
    /// `[tick, seq, t, ax, ay, az, p, q, r]` (sorted by tick), then one tick → `(n_ticks, 19)`.
    fn replay<'py>(
        &mut self,
        py: Python<'py>,
        n_ticks: usize,
        inputs: PyReadonlyArray2<'py, f64>,
        requests: Vec<(i64, String)>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let first = self.cueing.counters().ticks;
        let plan = replay::plan(first, n_ticks, &inputs, &requests)?;
        drop(inputs);
        let mut last = replay::Last {
            command: self.command,
            info: self.last_info,
            verdict: self.last_verdict,
        };
        let cueing = &mut self.cueing;
        let out = py.detach(|| replay::run(cueing, &plan, &mut last));
        if n_ticks > 0 {
            (self.command, self.last_info, self.last_verdict) =
                (last.command, last.info, last.verdict);
        }
        let arr = Array2::from_shape_vec((n_ticks, 19), out).map_err(|e| input(e.to_string()))?;
        Ok(PyArray2::from_owned_array(py, arr))
    }

    /// A control request: "engage" | "park" | "estop" | "reset" (StateError if invalid now).
    fn request(&mut self, req: &str) -> PyResult<()> {
        self.cueing.request(names::request(req)?).map_err(to_py)
    }

    #[getter]
    fn state(&self) -> &'static str {
        names::state(self.cueing.state())
    }

    #[getter]
    fn counters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        rows::counters(py, &self.cueing.counters())
    }

    /// Counters of the last `run` (samples accepted and rejected by reason, ticks).
    #[getter]
    fn run_counters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        rows::counters(py, &self.run_counters)
    }

    #[getter]
    fn limits<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        rows::limits(py, self.cueing.limits())
    }

    /// Verdict on the sample of the last `step`: None (no sample), "accepted" or the reason.
    #[getter]
    fn last_verdict(&self) -> Option<&'static str> {
        self.last_verdict.map(verdict_name)
    }

    /// Diagnostics of the last `step` as a `TICK_COLUMNS` row (timing columns are 0).
    #[getter]
    fn last_tick<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let rec = mca_core::engine::TickRecord {
            command: self.command,
            info: self.last_info,
            ..Default::default()
        };
        let mut row = [0.0; rows::TICK_COLUMNS.len()];
        rows::tick_row(&rec, &mut row);
        PyArray1::from_slice(py, &row)
    }

    #[getter]
    fn tick_rate_hz(&self) -> f64 {
        1.0 / self.tick_dt_s
    }
}

/// A Python law as the core's [`FirstMove`]: the first error stops further calls (the
/// moves are then zero) and is raised when the run ends.
struct PyLaw<'a, 'py> {
    law: &'a Bound<'py, PyAny>,
    error: Option<PyErr>,
    infeasible: u64,
}

impl PyLaw<'_, '_> {
    fn call(&self, axis: usize, theta: &[f64], u: &mut [f64]) -> PyResult<bool> {
        let theta = PyArray1::from_slice(self.law.py(), theta);
        let (moves, feasible): (Vec<f64>, bool) =
            self.law.call1((CUEING_AXES[axis], theta))?.extract()?;
        if moves.len() != u.len() {
            return Err(input(format!(
                "law({}, theta) returned {} moves, the axis has {}",
                CUEING_AXES[axis],
                moves.len(),
                u.len()
            )));
        }
        u.copy_from_slice(&moves);
        Ok(feasible)
    }
}

impl FirstMove for PyLaw<'_, '_> {
    fn first_move(&mut self, axis: usize, theta: &[f64], u: &mut [f64]) {
        u.fill(0.0);
        if self.error.is_some() {
            return;
        }
        match self.call(axis, theta, u) {
            Ok(feasible) => self.infeasible += u64::from(!feasible),
            Err(err) => {
                u.fill(0.0);
                self.error = Some(err);
            }
        }
    }
}
