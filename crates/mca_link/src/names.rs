//! The names of the core's enums and the fields of its events in the JSON of the log, the
//! status and the Python API, and how values are written there (floats as Python's `repr`,
//! bytes as hex).

use mca_core::engine::EngineEvent;
use mca_core::sample::{InputVerdict, RejectReason};
use mca_core::supervisor::{ControlRequest, SupervisorState, TransitionCause};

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

/// One field value of an engine event ([`event_fields`]).
#[derive(Clone, Debug, PartialEq)]
pub enum FieldValue {
    U64(u64),
    F64(f64),
    Bool(bool),
    Text(String),
    /// A missing value (an accepted sample's reject reason).
    None,
}

impl From<FieldValue> for serde_json::Value {
    fn from(v: FieldValue) -> serde_json::Value {
        match v {
            FieldValue::U64(x) => x.into(),
            FieldValue::F64(x) => x.into(), // null when not finite, as JSON has no NaN
            FieldValue::Bool(x) => x.into(),
            FieldValue::Text(x) => x.into(),
            FieldValue::None => serde_json::Value::Null,
        }
    }
}

/// An engine event as named fields: the one mapping behind the log's `/events` records and
/// the Python `Engine.events()` dicts. `kind` is `input`, `request` or `state`.
pub fn event_fields(event: &EngineEvent) -> Vec<(&'static str, FieldValue)> {
    use FieldValue::{Bool, Text, F64, U64};
    let text = |s: &str| Text(s.to_owned());
    match *event {
        EngineEvent::Input {
            seq,
            t_sender_s,
            receive_ns,
            tick,
            verdict,
        } => {
            let reason = reject_reason(verdict);
            vec![
                ("kind", text("input")),
                ("seq", U64(seq)),
                ("t_sender_s", F64(t_sender_s)),
                ("receive_ns", U64(receive_ns)),
                ("tick", U64(tick)),
                (
                    "verdict",
                    text(if reason.is_none() {
                        "accepted"
                    } else {
                        "rejected"
                    }),
                ),
                ("reason", reason.map_or(FieldValue::None, text)),
            ]
        }
        EngineEvent::Request {
            tick,
            request: req,
            accepted,
        } => vec![
            ("kind", text("request")),
            ("tick", U64(tick)),
            ("request", text(request(req))),
            ("accepted", Bool(accepted)),
        ],
        EngineEvent::State {
            tick,
            from,
            to,
            cause,
        } => {
            let mut fields = vec![
                ("kind", text("state")),
                ("tick", U64(tick)),
                ("from", text(state(from))),
                ("to", text(state(to))),
                ("reason", Text(cause.to_string())),
            ];
            if let TransitionCause::StaleInput { input_age_s } = cause {
                fields.push(("input_age_ms", F64(input_age_s * 1e3)));
            }
            fields
        }
    }
}
