//! Property: for arbitrary input sequences (bounded, unbounded, steps, noise, NaN/inf, huge
//! values) and arbitrary operator requests, every command at every 1 ms tick is finite and
//! inside every configured limit, in every supervisor state; non-finite inputs are rejected
//! and counted.

mod common;
/// The arbitrary events and the loop that plays them (shared with the unit tests).
mod cueing_events;

use cueing_events::{event, Event};
use mca_core::cueing::{Algorithm, Cueing};
use mca_core::sample::{InputVerdict, PlatformCommand, RejectReason, VehicleSample};
use mca_core::supervisor::{ControlRequest, SupervisorState};
use mca_core::table::Table;
use proptest::prelude::*;

/// The built table, loaded once for all cases.
static TABLE: std::sync::LazyLock<Table> = std::sync::LazyLock::new(common::mpc_table);

/// Play the events, checking every command with this test's own limit check.
fn run(cue: &mut Cueing, events: &[Event]) -> Result<(), TestCaseError> {
    let (limits, dt) = (*cue.limits(), cue.tick_dt_s());
    cueing_events::play(cue, events, |out, prev| {
        common::check_row(&out.row, prev.map(|p| &p.row), &limits, dt)
    })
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
