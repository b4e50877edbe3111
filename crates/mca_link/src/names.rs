//! The names of the core's enums in the JSON of the log, the status and the Python API, and
//! how values are written there (floats as Python's `repr`, bytes as hex).

use mca_core::sample::{InputVerdict, RejectReason};
use mca_core::supervisor::{ControlRequest, SupervisorState};

/// `engage`, `park`, `estop`, `reset`.
pub fn request(req: ControlRequest) -> &'static str {
    req.name()
}

/// The request of one of [`request`]'s names.
pub fn parse_request(name: &str) -> Option<ControlRequest> {
    match name {
        "engage" => Some(ControlRequest::Engage),
        "park" => Some(ControlRequest::Park),
        "estop" => Some(ControlRequest::EStop),
        "reset" => Some(ControlRequest::Reset),
        _ => None,
    }
}

/// `idle`, `engaging`, `running`, `parking`, `fault`.
pub fn state(state: SupervisorState) -> &'static str {
    state.name()
}

/// The reason of a rejected sample, None when accepted.
pub fn reject_reason(v: InputVerdict) -> Option<&'static str> {
    match v {
        InputVerdict::Accepted => None,
        InputVerdict::Rejected(r) => Some(match r {
            RejectReason::NonFinite => "nonfinite",
            RejectReason::OutOfRange => "out_of_range",
            RejectReason::Duplicate => "duplicate",
            RejectReason::OutOfOrder => "out_of_order",
        }),
    }
}

/// `ReceivedMotion.verdict`: 0 accepted, 1 non-finite, 2 out of range, 3 duplicate/older.
pub fn verdict_code(v: InputVerdict) -> u8 {
    match v {
        InputVerdict::Accepted => 0,
        InputVerdict::Rejected(RejectReason::NonFinite) => 1,
        InputVerdict::Rejected(RejectReason::OutOfRange) => 2,
        InputVerdict::Rejected(RejectReason::Duplicate | RejectReason::OutOfOrder) => 3,
    }
}

/// A float as Python's `repr` writes the usual values (`nan`, `inf`, `1.5`, `1000000.0`).
pub fn float_text(v: f64) -> String {
    if v.is_nan() {
        "nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{v:?}")
    }
}

/// Bytes as lower-case hex, two digits each.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}
