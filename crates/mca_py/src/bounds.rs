//! `_core.axis_bounds`: the bounds the core clamps every DOF's command by (braking law,
//! velocity limit, ±a_max, viability guard), for baselines that compute their own law and
//! must respect the platform exactly as the core does.

use mca_core::config::{OnlineConfig, CUEING_AXES};
use mca_core::platform::DofState;
use mca_core::saturation::DofBounds;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::to_py;

/// The bounds of one DOF (units of that DOF: m or rad).
#[pyclass(module = "mca_server._core", name = "DofBounds", frozen)]
pub struct PyDofBounds {
    bounds: DofBounds,
}

#[pymethods]
impl PyDofBounds {
    /// `(acceleration, bound code)`: `u_law` clamped by every bound at state `(x, v)`
    /// for one tick of `dt_s` (codes as `saturation::Bound`: 0 none, 1 braking, 2 velocity
    /// limit, 3 performance, 4 viability).
    fn saturate(&self, x: f64, v: f64, u_law: f64, dt_s: f64) -> (f64, u8) {
        let s = self
            .bounds
            .saturate(DofState { pos: x, vel: v }, u_law, dt_s);
        (s.acc, s.bound as u8)
    }

    #[getter]
    fn pos_max(&self) -> f64 {
        self.bounds.limits.pos_max
    }

    #[getter]
    fn vel_max(&self) -> f64 {
        self.bounds.limits.vel_max
    }

    #[getter]
    fn acc_max(&self) -> f64 {
        self.bounds.limits.acc_max
    }
}

/// `{axis: (linear DOF, tilt DOF or None)}` for every cueing axis of the online config in
/// `config_json` (`Config.to_dict()` as JSON).
#[pyfunction]
pub fn axis_bounds<'py>(py: Python<'py>, config_json: &str) -> PyResult<Bound<'py, PyDict>> {
    let cfg = OnlineConfig::from_json_text(config_json).map_err(to_py)?;
    let out = PyDict::new(py);
    for (i, name) in CUEING_AXES.iter().enumerate() {
        let (lin, tilt) = DofBounds::of_axis(&cfg, i);
        let lin = Py::new(py, PyDofBounds { bounds: lin })?;
        let tilt = tilt
            .map(|b| Py::new(py, PyDofBounds { bounds: b }))
            .transpose()?;
        out.set_item(*name, (lin, tilt))?;
    }
    Ok(out)
}
