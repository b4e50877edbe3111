//! Offline cueing (`cue_drive`) of a braking step and an ISO 3888-1-like double lane change:
//! every row inside every limit, for the classical washout and the explicit MPC.

mod common;

use mca_core::cueing::Algorithm;
use mca_core::drive::cue_drive;
use mca_core::sample::col;

const G: f64 = 9.80665;

/// 12 s at 100 Hz: a 3 m/s² braking step at 1 s, a heave bump, released at 6 s.
fn braking_step() -> Vec<[f64; 7]> {
    (0..1200)
        .map(|k| {
            let t = k as f64 * 0.01;
            let on = if (1.0..6.0).contains(&t) { 1.0 } else { 0.0 };
            [t, -3.0 * on, 0.0, G + 1.5 * on, 0.0, 0.0, 0.0]
        })
        .collect()
}

/// A double lane change at 80 km/h: two lateral sine periods of ±4 m/s², yaw rate with it.
fn double_lane_change() -> Vec<[f64; 7]> {
    (0..800)
        .map(|k| {
            let t = k as f64 * 0.01;
            let phase = ((t - 1.0) / 4.0).clamp(0.0, 1.0);
            let ay = 4.0 * (2.0 * std::f64::consts::TAU * phase).sin();
            let r = ay / 22.2;
            [t, 0.0, ay, G, 0.0, 0.0, r]
        })
        .collect()
}

fn cue(algorithm: Algorithm, drive: &[[f64; 7]], table: &mca_core::table::Table) -> Vec<[f64; 19]> {
    let mut out = Vec::new();
    let counters = cue_drive(table, algorithm, 1e-3, drive, &mut out).unwrap();
    assert_eq!(counters.accepted as usize, drive.len());
    assert_eq!(out.len() as u64, counters.ticks);
    let dt = 1e-3;
    let t_end = drive[drive.len() - 1][0];
    assert_eq!(out.len(), ((t_end - drive[0][0]) / dt + 1e-9) as usize + 1);
    out
}

fn check_all(rows: &[[f64; 19]], table: &mca_core::table::Table) {
    let cue =
        mca_core::cueing::Cueing::new(table, Algorithm::ClassicalWashout, 1e-3, false).unwrap();
    let limits = *cue.limits();
    for (k, r) in rows.iter().enumerate() {
        let prev = k.checked_sub(1).map(|p| &rows[p]);
        if let Err(e) = common::check_row(r, prev, &limits, 1e-3) {
            panic!("row {k}: {e}");
        }
    }
}

#[test]
fn washout_keeps_every_limit_on_a_step_and_a_double_lane_change() {
    let table = common::washout_table();
    for drive in [braking_step(), double_lane_change()] {
        let rows = cue(Algorithm::ClassicalWashout, &drive, &table);
        check_all(&rows, &table);
        assert!(rows
            .iter()
            .any(|r| r[col::POS].abs() + r[col::POS + 1].abs() > 0.05));
    }
}

/// RMS error of the platform's heave specific force against the vehicle's.
fn heave_rms(rows: &[[f64; 19]], drive: &[[f64; 7]]) -> f64 {
    let mut j = 0;
    let mut sum = 0.0;
    for r in rows {
        while j + 1 < drive.len() && drive[j + 1][0] <= r[col::T] + 1e-12 {
            j += 1;
        }
        sum += (r[col::FORCE + 2] - drive[j][3]).powi(2);
    }
    (sum / rows.len() as f64).sqrt()
}

#[test]
fn explicit_mpc_keeps_every_limit_on_a_step_and_a_double_lane_change() {
    let table = common::mpc_table();
    for drive in [braking_step(), double_lane_change()] {
        let mpc = cue(Algorithm::ExplicitMpc, &drive, &table);
        let washout = cue(Algorithm::ClassicalWashout, &drive, &table);
        check_all(&mpc, &table);
        check_all(&washout, &table);
        // A figure, not a gate: fidelity depends on the tuning (docs/saturation.md §5).
        let (e_mpc, e_wo) = (heave_rms(&mpc, &drive), heave_rms(&washout, &drive));
        eprintln!("heave RMS error: explicit MPC {e_mpc:.4} m/s², washout {e_wo:.4} m/s²");
        assert!(e_mpc.is_finite() && e_wo.is_finite());
    }
}
