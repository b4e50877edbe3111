//! Property: for arbitrary input sequences (bounded, unbounded, steps, noise, NaN/inf, huge
//! values) and arbitrary operator requests, every command at every 1 ms tick is finite and
//! inside every configured limit, in every supervisor state; non-finite inputs are rejected
//! and counted.

mod common;

use mca_core::cueing::{Algorithm, Cueing};
use mca_core::sample::{InputVerdict, PlatformCommand, RejectReason, VehicleSample};
use mca_core::supervisor::{ControlRequest, SupervisorState};
use mca_core::table::Table;
use proptest::prelude::*;

/// The built table, loaded once for all cases.
static TABLE: std::sync::LazyLock<Table> = std::sync::LazyLock::new(common::mpc_table);

#[derive(Clone, Debug)]
enum Event {
    Sample([f64; 6]),
    Request(ControlRequest),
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

fn event() -> impl Strategy<Value = Event> {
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

/// Run the events; a sample is followed by 1..20 ticks at 1 kHz. Returns the number of
/// non-finite samples pushed.
fn run(cue: &mut Cueing, events: &[Event]) -> Result<u64, TestCaseError> {
    let limits = *cue.limits();
    let dt = cue.tick_dt_s();
    let mut out = PlatformCommand::default();
    let mut prev: Option<[f64; 19]> = None;
    let (mut seq, mut nonfinite, mut states) = (0u64, 0u64, [false; 5]);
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
                let _ = cue.request(*r); // invalid ones are errors, state unchanged
                1
            }
            Event::Ticks(n) => *n,
        };
        for _ in 0..ticks {
            let info = cue.tick(&mut out);
            states[info.state as usize] = true;
            if let Err(e) = common::check_row(&out.row, prev.as_ref(), &limits, dt) {
                return Err(TestCaseError::fail(format!(
                    "tick {} in {:?}: {e}",
                    info.tick, info.state
                )));
            }
            prev = Some(out.row);
        }
    }
    prop_assert_eq!(cue.counters().rejected_nonfinite, nonfinite);
    Ok(nonfinite)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 40,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x6d63_615f_6c69_6d69),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn washout_supervised_stays_inside_every_limit(
        events in proptest::collection::vec(event(), 1..60),
    ) {
        let mut cue = common::washout_cueing(true);
        prop_assert_eq!(cue.state(), SupervisorState::Idle);
        cue.request(ControlRequest::Engage).unwrap();
        run(&mut cue, &events)?;
    }

    #[test]
    fn washout_offline_stays_inside_every_limit(
        events in proptest::collection::vec(event(), 1..60),
    ) {
        let mut cue = common::washout_cueing(false);
        run(&mut cue, &events)?;
    }

    #[test]
    fn explicit_mpc_stays_inside_every_limit(
        events in proptest::collection::vec(event(), 1..60),
        supervised in any::<bool>(),
    ) {
        let mut cue = Cueing::new(&TABLE, Algorithm::ExplicitMpc, 1e-3, supervised).unwrap();
        let _ = cue.request(ControlRequest::Engage);
        run(&mut cue, &events)?;
    }
}

/// Sustained maximal inputs on every axis push every DOF into its braking and guard bounds;
/// the limits hold and the bounds are reported.
#[test]
fn sustained_extreme_input_hits_the_bounds_but_not_the_limits() {
    let mut cue = common::washout_cueing(false);
    let limits = *cue.limits();
    let mut out = PlatformCommand::default();
    let mut prev = None;
    let mut seen = [0u32; 5];
    for k in 0..60_000u64 {
        let sign = if (k / 7000) % 2 == 0 { 1.0 } else { -1.0 };
        let s = VehicleSample {
            seq: k + 1,
            t_s: k as f64 * 1e-3,
            // |f| ≤ 29.1 m/s² (the range check bounds the magnitude, 30): every reference is
            // still far outside its table's box (surge/sway 6, heave 4 m/s²)
            specific_force_m_s2: [15.0 * sign, -15.0 * sign, 9.81 + 10.0 * sign],
            angular_rate_rad_s: [0.0, 0.0, 9.0 * sign],
        };
        assert_eq!(cue.push_input(&s), InputVerdict::Accepted);
        let info = cue.tick(&mut out);
        for b in info.active_bound.iter().chain(&info.tilt_bound) {
            seen[*b as usize] += 1;
        }
        common::check_row(&out.row, prev.as_ref(), &limits, 1e-3).unwrap();
        prev = Some(out.row);
    }
    // Braking, velocity-limit and performance bounds all clamp at some tick.
    assert!(seen[1] > 0 && seen[2] > 0 && seen[3] > 0, "{seen:?}");
}
