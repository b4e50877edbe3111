//! `Cueing::tick` and `push_input` allocate nothing after start-up: a counting global
//! allocator sees zero allocations over many ticks of every algorithm and supervisor state.

mod alloc_counter;
mod common;

use mca_core::cueing::{Algorithm, Cueing};
use mca_core::sample::{PlatformCommand, VehicleSample};
use mca_core::supervisor::ControlRequest;

use alloc_counter::counting;

/// Ticks through every supervisor state (requests themselves may allocate an error
/// message when refused, so only `push_input` + `tick` are counted).
fn exercise(cue: &mut Cueing) -> u64 {
    let mut out = PlatformCommand::default();
    let (mut seq, mut allocs) = (0, 0);
    let mut states = Vec::new();
    for phase in 0..6u64 {
        match phase {
            1 => cue.request(ControlRequest::Engage).ok(),
            3 => cue.request(ControlRequest::Park).ok(),
            4 => cue.request(ControlRequest::EStop).ok(),
            5 => cue.request(ControlRequest::Reset).ok(),
            _ => None,
        };
        let ((), n) = counting(|| {
            for k in 0..3000u64 {
                seq += 1;
                let x = (k as f64 * 0.003).sin();
                let r = if k % 500 == 0 { f64::NAN } else { 0.3 * x };
                let s = VehicleSample {
                    seq,
                    t_s: seq as f64 * 1e-3,
                    specific_force_m_s2: [3.0 * x, -2.0 * x, 9.81 + x],
                    angular_rate_rad_s: [0.0, 0.0, r],
                };
                cue.push_input(&s);
                cue.tick(&mut out);
            }
        });
        allocs += n;
        states.push(cue.state());
    }
    assert!(out.row.iter().all(|x| x.is_finite()));
    eprintln!("states after each phase: {states:?}");
    allocs
}

#[test]
fn washout_tick_does_not_allocate() {
    for supervised in [true, false] {
        let mut cue = common::washout_cueing(supervised);
        assert_eq!(exercise(&mut cue), 0, "supervised={supervised}");
    }
}

#[test]
fn explicit_mpc_tick_does_not_allocate() {
    let table = common::mpc_table();
    for supervised in [true, false] {
        let mut cue = Cueing::new(&table, Algorithm::ExplicitMpc, 1e-3, supervised).unwrap();
        assert_eq!(exercise(&mut cue), 0, "supervised={supervised}");
    }
}

#[test]
fn the_counter_counts() {
    let (v, allocs) = counting(|| std::hint::black_box((0..100u64).collect::<Vec<_>>()));
    assert_eq!(v.len(), 100);
    assert!(allocs > 0);
}
