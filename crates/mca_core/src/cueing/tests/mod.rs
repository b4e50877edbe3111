//! Tests of `Cueing` with a synthetic 4-axis table (two regions per axis, deliberately
//! aggressive affine laws, a fallback zone), built in memory so that the explicit-MPC path of
//! every axis is exercised without a built table.

use super::*;
use crate::sample::COMMAND_COLUMNS;
use crate::test_tables::synth_table;
use proptest::prelude::*;

const DT: f64 = 1e-3;

fn sample(seq: u64, f: [f64; 3], r: f64) -> VehicleSample {
    VehicleSample {
        seq,
        t_s: seq as f64 * DT,
        specific_force_m_s2: f,
        angular_rate_rad_s: [0.0, 0.0, r],
    }
}

fn mpc(supervised: bool) -> Cueing {
    Cueing::new(&synth_table(), Algorithm::ExplicitMpc, DT, supervised).unwrap()
}

#[test]
fn every_axis_uses_its_table_and_reports_regions_and_fallback() {
    let mut c = mpc(false);
    let mut out = PlatformCommand::default();
    c.push_input(&sample(1, [-1.0, -1.0, 9.0], -0.1));
    let info = c.tick(&mut out);
    assert_eq!(info.region, [0, 0, 0, 0]);
    assert_eq!(info.inside, [true; 4]);
    c.push_input(&sample(2, [1.0, 1.0, 10.0], 0.1));
    let info = c.tick(&mut out);
    assert_eq!(info.region, [1, 1, 1, 1]);
    assert_eq!(info.inside, [true; 4]);
    assert_eq!(c.counters().fallback_ticks, 0);
    // ref above half the box → fallback region (1), counted.
    c.push_input(&sample(3, [5.0, 0.0, 9.8], 0.0));
    let info = c.tick(&mut out);
    assert_eq!((info.region[SURGE], info.inside[SURGE]), (1, false));
    assert_eq!(c.counters().fallback_ticks, 1);
    assert_eq!(info.input_seq, 3);
}

#[test]
fn first_tick_applies_the_law_and_composes_the_specific_force() {
    let mut c = mpc(false);
    let mut out = PlatformCommand::default();
    c.push_input(&sample(1, [-0.5, 0.0, 9.80665], 0.0));
    c.tick(&mut out);
    // At neutral: u_lin = 2·ref = −1, a cue beyond the vehicle's −0.5 that the cue guard
    // cuts to ref − margin = −0.65 (inside every bound; table 2 allows
    // √(2·u_thd·x_max)/T = 1.07 m/s² from rest), fx = ax − g sin(pitch) = −0.65.
    assert!(
        (out.row[col::ACC] + 0.65).abs() < 1e-12,
        "{}",
        out.row[col::ACC]
    );
    assert_eq!(out.row[col::FORCE], out.row[col::ACC]);
    assert_eq!(out.row[col::FORCE + 2], 9.80665);
    for _ in 0..2000 {
        c.tick(&mut out);
    }
    // Tilt coordination: model tilt follows ref/g, platform pitch = −tilt (nose up for
    // braking), and fx = ax − g·sin(pitch) stays the perceived force.
    let pitch = out.row[col::ANGLE + 1];
    assert!(pitch > 0.01, "pitch {pitch}");
    let fx = out.row[col::ACC] - 9.80665 * pitch.sin();
    assert_eq!(out.row[col::FORCE], fx);
    assert_eq!(COMMAND_COLUMNS[col::FORCE], "fx");
}

/// The synthetic table's config with `cue_margin` set on every cueing axis.
fn mpc_with_margin(margin: f64) -> Cueing {
    let mut table = synth_table();
    for axis in ["surge", "sway", "heave", "yaw"] {
        table.config["cueing"][axis]["cue_margin"] = serde_json::json!(margin);
    }
    Cueing::new(&table, Algorithm::ExplicitMpc, DT, false).unwrap()
}

#[test]
fn the_cue_guard_keeps_the_cue_between_zero_and_the_reference_unless_a_bound_acts() {
    let (g, m) = (9.80665, 0.15);
    let mut guarded = mpc_with_margin(m);
    let mut free = mpc_with_margin(100.0);
    let (mut out, mut out_free) = (PlatformCommand::default(), PlatformCommand::default());
    let mut cut = 0;
    for (k, s) in drive(4000).iter().enumerate() {
        guarded.push_input(s);
        free.push_input(s);
        let info = guarded.tick(&mut out);
        free.tick(&mut out_free);
        let f = &s.specific_force_m_s2;
        // the cue the guard sees: the rail's acceleration plus the tilt's g·sin θ (fx, fy);
        // heave has no tilt term
        let cues = [
            (SURGE, f[0], out.row[col::FORCE]),
            (SWAY, f[1], out.row[col::FORCE + 1]),
            (HEAVE, f[2] - g, out.row[col::ACC + 2]),
        ];
        for (axis, r, cue) in cues {
            if info.active_bound[axis] == 0 {
                let (lo, hi) = (r.min(0.0) - m, r.max(0.0) + m);
                assert!(
                    cue >= lo - 1e-9 && cue <= hi + 1e-9,
                    "tick {k} axis {axis}: cue {cue} outside [{lo}, {hi}]"
                );
            }
        }
        cut += usize::from((out.row[col::ACC] - out_free.row[col::ACC]).abs() > 1e-12);
    }
    assert!(
        cut > 100,
        "the aggressive synthetic laws are cut often: {cut}"
    );
    // yaw is not guarded: its cue is a rate
    assert!(guarded.axes[YAW].cue_margin_m_s2.is_infinite());
}

fn drive(n: u64) -> Vec<VehicleSample> {
    (1..=n)
        .map(|k| {
            let t = k as f64 * 0.007;
            sample(
                k,
                [
                    3.0 * (0.7 * t).sin(),
                    2.0 * (1.3 * t).cos(),
                    9.8 + (2.0 * t).sin(),
                ],
                0.3 * (0.5 * t).sin(),
            )
        })
        .collect()
}

/// The counting allocator shared with the integration tests (per-thread windows, so parallel
/// tests do not count each other); including it installs it for this test binary.
#[path = "../../../tests/alloc_counter/mod.rs"]
mod alloc_count;

/// The arbitrary events of the limits property and the loop that plays them (shared with the
/// integration test `cueing_limits`).
#[path = "../../../tests/cueing_events/mod.rs"]
mod events;

/// Inputs: rejection, determinism, the command within limits, the warm-up.
mod inputs;
/// The supervisor's cycle, offline drives, config errors, no allocation per tick.
mod supervision;
