//! The strings of the Python API ↔ the core's enums.

use mca_core::cueing::Algorithm;
use mca_core::sample::InputVerdict;
use mca_core::supervisor::{ControlRequest, SupervisorState};
use pyo3::PyResult;

use crate::errors::input;

pub fn algorithm(name: &str) -> PyResult<Algorithm> {
    match name {
        "mpc" => Ok(Algorithm::ExplicitMpc),
        "washout" => Ok(Algorithm::ClassicalWashout),
        _ => Err(input(format!(
            "algorithm must be 'mpc' or 'washout', got {name:?}"
        ))),
    }
}

pub fn request(name: &str) -> PyResult<ControlRequest> {
    mca_link::names::parse_request(name).ok_or_else(|| {
        input(format!(
            "request must be one of 'engage', 'park', 'estop', 'reset', got {name:?}"
        ))
    })
}

pub fn state(state: SupervisorState) -> &'static str {
    state.name()
}

/// (`"accepted"` | `"rejected"`, reason or None).
pub fn verdict(v: InputVerdict) -> (&'static str, Option<&'static str>) {
    let reason = mca_link::names::reject_reason(v);
    (
        if reason.is_none() {
            "accepted"
        } else {
            "rejected"
        },
        reason,
    )
}
