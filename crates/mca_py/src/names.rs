//! The strings of the Python API ↔ the core's enums.

use mca_core::cueing::Algorithm;
use mca_core::sample::{InputVerdict, RejectReason};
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
    match name {
        "engage" => Ok(ControlRequest::Engage),
        "park" => Ok(ControlRequest::Park),
        "estop" => Ok(ControlRequest::EStop),
        "reset" => Ok(ControlRequest::Reset),
        _ => Err(input(format!(
            "request must be one of 'engage', 'park', 'estop', 'reset', got {name:?}"
        ))),
    }
}

pub fn request_name(req: ControlRequest) -> &'static str {
    req.name()
}

pub fn state(state: SupervisorState) -> &'static str {
    state.name()
}

/// (`"accepted"` | `"rejected"`, reason or None).
pub fn verdict(v: InputVerdict) -> (&'static str, Option<&'static str>) {
    match v {
        InputVerdict::Accepted => ("accepted", None),
        InputVerdict::Rejected(r) => (
            "rejected",
            Some(match r {
                RejectReason::NonFinite => "nonfinite",
                RejectReason::OutOfRange => "out_of_range",
                RejectReason::Duplicate => "duplicate",
                RejectReason::OutOfOrder => "out_of_order",
            }),
        ),
    }
}
