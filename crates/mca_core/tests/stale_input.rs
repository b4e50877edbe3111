//! Hold, then act, on a gap in the input (supervisor.rs): a gap shorter than half the stale
//! timeout changes nothing, a longer one fades the held reference out, and at the timeout
//! the supervisor parks and says why. Default config (washout cueing, 1 kHz).

mod common;

use common::{check_row, washout_cueing};
use mca_core::cueing::Cueing;
use mca_core::sample::{PlatformCommand, VehicleSample};
use mca_core::supervisor::{ControlRequest, SupervisorState, TransitionCause};

const DT: f64 = 1e-3;

fn sample(seq: u64) -> VehicleSample {
    VehicleSample {
        seq,
        t_s: seq as f64 * DT,
        specific_force_m_s2: [2.0, -1.5, 10.3],
        angular_rate_rad_s: [0.0, 0.0, 0.2],
    }
}

/// Engaged and running on a steady input; returns the next seq.
fn running() -> (Cueing, u64) {
    let mut c = washout_cueing(true);
    c.request(ControlRequest::Engage).unwrap();
    let mut out = PlatformCommand::default();
    let mut seq = 0;
    while c.state() != SupervisorState::Running || seq < 2500 {
        seq += 1;
        c.push_input(&sample(seq));
        c.tick(&mut out);
    }
    assert_eq!(c.transition_cause(), TransitionCause::EngageDone);
    (c, seq + 1)
}

fn stale_ticks(c: &Cueing) -> u64 {
    (c.config().supervisor.stale_timeout_s / DT).round() as u64
}

/// `gap` ticks without input in `a`, the same input every tick in `b`, then both fed again
/// for 300 ticks; the rows of both, tick by tick.
fn gap_against_steady(gap: u64) -> (Vec<[f64; 19]>, Vec<[f64; 19]>, Cueing) {
    let (mut a, seq) = running();
    let mut b = a.clone();
    let (mut ra, mut rb) = (Vec::new(), Vec::new());
    let (mut oa, mut ob) = (PlatformCommand::default(), PlatformCommand::default());
    for k in 0..gap + 300 {
        if k >= gap {
            a.push_input(&sample(seq + k));
        }
        b.push_input(&sample(seq + k));
        a.tick(&mut oa);
        b.tick(&mut ob);
        ra.push(oa.row);
        rb.push(ob.row);
    }
    (ra, rb, a)
}

#[test]
fn a_gap_shorter_than_half_the_timeout_changes_nothing() {
    let (_, seq) = running();
    assert!(seq > 2000);
    let gap = stale_ticks(&washout_cueing(true)) / 2 - 5;
    let (ra, rb, a) = gap_against_steady(gap);
    let bits = |r: &[f64; 19]| r.map(f64::to_bits);
    assert!(
        ra.iter().zip(&rb).all(|(x, y)| bits(x) == bits(y)),
        "held = fed"
    );
    assert_eq!(a.state(), SupervisorState::Running);
}

#[test]
fn a_longer_gap_fades_the_cue_within_limits_and_does_not_park() {
    let c = washout_cueing(true);
    let stale = stale_ticks(&c);
    let limits = *c.limits();
    let gap = stale - 10;
    let (ra, rb, a) = gap_against_steady(gap);
    let hold = (stale / 2) as usize;
    // identical while held, different once the reference decays
    assert!(ra[..hold].iter().zip(&rb[..hold]).all(|(x, y)| x == y));
    let differs = ra[hold..].iter().zip(&rb[hold..]).position(|(x, y)| x != y);
    assert!(
        differs.is_some_and(|i| i <= 2),
        "decay from tick {hold} on: {differs:?}"
    );
    assert_eq!(
        a.state(),
        SupervisorState::Running,
        "input came back in time"
    );
    for (i, r) in ra.iter().enumerate() {
        check_row(r, i.checked_sub(1).map(|j| &ra[j]), &limits, DT).unwrap();
    }
}

#[test]
fn a_gap_longer_than_the_timeout_parks_and_says_why() {
    let (mut c, _seq) = running();
    let stale = stale_ticks(&c);
    let mut out = PlatformCommand::default();
    let mut parked_at = None;
    for k in 1..=stale + 5 {
        c.tick(&mut out);
        if parked_at.is_none() && c.state() == SupervisorState::Parking {
            parked_at = Some(k);
        }
    }
    // the last input was taken before tick 0 of the gap; the tick whose input is more than
    // `stale` ticks old parks
    assert_eq!(parked_at, Some(stale + 1));
    let cause = c.transition_cause();
    let TransitionCause::StaleInput { input_age_s } = cause else {
        panic!("cause {cause:?}");
    };
    assert!(
        (input_age_s - (stale + 1) as f64 * DT).abs() < 1e-9,
        "{input_age_s}"
    );
    assert_eq!(
        cause.to_string(),
        format!("stale input for {} ms", stale + 1)
    );
}
