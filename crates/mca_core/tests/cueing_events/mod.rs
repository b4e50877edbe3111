//! Arbitrary inputs for the property "every command at every tick is inside every limit",
//! shared by the integration test `cueing_limits` and the unit tests of `cueing` (which
//! include this file by path): sample values bounded, huge, NaN and infinite, sustained steps,
//! operator requests and runs of ticks, and the loop that plays them on a `Cueing`.
//!
//! Compiled inside the crate (unit tests) or outside it (integration tests), this file names
//! the core's types through its parent module: the includer imports `Cueing`,
//! `ControlRequest`, `InputVerdict`, `PlatformCommand`, `RejectReason` and `VehicleSample`.

use proptest::prelude::*;

use super::{ControlRequest, Cueing, InputVerdict, PlatformCommand, RejectReason, VehicleSample};

/// One step of an input sequence.
#[derive(Clone, Debug)]
pub enum Event {
    /// A sample: specific force x, y, z (m/s²), then angular rate roll, pitch, yaw (rad/s).
    Sample([f64; 6]),
    /// An operator request (an invalid one is an error and leaves the state unchanged).
    Request(ControlRequest),
    /// Ticks without a new sample.
    Ticks(usize),
}

fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -12.0f64..12.0,
        2 => -30.0f64..30.0,
        1 => -1e9f64..1e9,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(f64::MAX),
    ]
}

/// Arbitrary events: samples of any value, bounded steps, requests, runs of ticks.
pub fn event() -> impl Strategy<Value = Event> {
    prop_oneof![
        8 => proptest::array::uniform6(value()).prop_map(Event::Sample),
        // A step: a bounded sustained specific force / rate on every axis.
        3 => (-9.0f64..9.0, -9.0f64..9.0, -3.0f64..3.0, -1.0f64..1.0)
            .prop_map(|(x, y, z, r)| Event::Sample([x, y, 9.81 + z, 0.0, 0.0, r])),
        2 => prop_oneof![
            Just(ControlRequest::Engage),
            Just(ControlRequest::Park),
            Just(ControlRequest::EStop),
            Just(ControlRequest::Reset),
        ].prop_map(Event::Request),
        4 => (1usize..3000).prop_map(Event::Ticks),
    ]
}

/// Play the events on `cue`: a sample (seq 1, 2, … at 1 ms) is followed by 1..=20 ticks, a
/// request by one. Every tick's command must pass `check(command, previous command)`; every
/// non-finite sample must be rejected as such, and counted.
pub fn play(
    cue: &mut Cueing,
    events: &[Event],
    check: impl Fn(&PlatformCommand, Option<&PlatformCommand>) -> Result<(), String>,
) -> Result<(), TestCaseError> {
    let mut out = PlatformCommand::default();
    let mut prev: Option<PlatformCommand> = None;
    let (mut seq, mut nonfinite) = (0u64, 0u64);
    for ev in events {
        let ticks = match ev {
            Event::Sample(v) => {
                seq += 1;
                let s = VehicleSample {
                    seq,
                    t_s: seq as f64 * 1e-3,
                    specific_force_m_s2: [v[0], v[1], v[2]],
                    angular_rate_rad_s: [v[3], v[4], v[5]],
                };
                let verdict = cue.push_input(&s);
                if v.iter().any(|x| !x.is_finite()) {
                    nonfinite += 1;
                    prop_assert_eq!(verdict, InputVerdict::Rejected(RejectReason::NonFinite));
                }
                1 + (seq as usize % 20)
            }
            Event::Request(r) => {
                let _ = cue.request(*r);
                1
            }
            Event::Ticks(n) => *n,
        };
        for _ in 0..ticks {
            let info = cue.tick(&mut out);
            if let Err(e) = check(&out, prev.as_ref()) {
                return Err(TestCaseError::fail(format!(
                    "tick {} in {:?}: {e}",
                    info.tick, info.state
                )));
            }
            prev = Some(out);
        }
    }
    prop_assert_eq!(cue.counters().rejected_nonfinite, nonfinite);
    Ok(())
}
