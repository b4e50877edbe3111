//! Offline cueing of a whole recorded drive at the tick rate (`mca cue`, fidelity runs).

use crate::cueing::{Algorithm, Cueing, FirstMove};
use crate::sample::{col, Counters, PlatformCommand, VehicleSample};
use crate::step::{step_with, NoEvents};
use crate::table::Table;
use crate::CoreError;

/// Most memory the commands of one drive may take (bytes): 4 GiB, 7.8 h at 1 kHz. A longer
/// drive is refused before anything is allocated ([`CoreError::OutputTooLarge`]); `mca cue`
/// reads this bound through the bindings (`_core.Cueing.MAX_OUTPUT_BYTES`).
pub const MAX_OUTPUT_BYTES: u64 = 4 << 30;
/// Bytes of one output row (19 `f64`).
pub const ROW_BYTES: u64 = std::mem::size_of::<[f64; 19]>() as u64;

/// `ticks` (a count of output rows, any float ≥ 0) as a `usize` if their commands fit in
/// [`MAX_OUTPUT_BYTES`], else [`CoreError::OutputTooLarge`] naming the ticks and bytes.
pub fn check_output(ticks: f64) -> Result<usize, CoreError> {
    let bytes = ticks * ROW_BYTES as f64;
    if bytes <= MAX_OUTPUT_BYTES as f64 {
        return Ok(ticks as usize);
    }
    // float → int casts saturate: an absurd span shows as u64::MAX, still refused
    Err(CoreError::OutputTooLarge {
        ticks: ticks as u64,
        bytes: bytes as u64,
        limit_bytes: MAX_OUTPUT_BYTES,
    })
}

/// Offline cueing of a whole drive: vehicle rows `[t, ax, ay, az, p, q, r]` at any rate,
/// resampled by zero-order hold to the tick rate (at tick time t_k the latest row with
/// t ≤ t_k is the reference); `out` gets one 19-column row per tick from the first row's t
/// to the last's. Rows with a non-finite or out-of-range value are rejected and counted
/// (reference held); `t` must be finite and strictly increasing. Deterministic.
pub fn cue_drive(
    table: &Table,
    algorithm: Algorithm,
    tick_dt_s: f64,
    vehicle: &[[f64; 7]],
    out: &mut Vec<[f64; 19]>,
) -> Result<Counters, CoreError> {
    drive_by(table, algorithm, tick_dt_s, vehicle, out, None)
}

/// As [`cue_drive`] with the first move of every MPC axis from `law` (the core's θ, clamps
/// and integration around another solver of the same mp-QP).
pub fn cue_drive_with(
    table: &Table,
    tick_dt_s: f64,
    vehicle: &[[f64; 7]],
    out: &mut Vec<[f64; 19]>,
    law: &mut dyn FirstMove,
) -> Result<Counters, CoreError> {
    drive_by(
        table,
        Algorithm::ExplicitMpc,
        tick_dt_s,
        vehicle,
        out,
        Some(law),
    )
}

fn drive_by(
    table: &Table,
    algorithm: Algorithm,
    tick_dt_s: f64,
    vehicle: &[[f64; 7]],
    out: &mut Vec<[f64; 19]>,
    mut law: Option<&mut (dyn FirstMove + '_)>,
) -> Result<Counters, CoreError> {
    let mut cue = Cueing::new(table, algorithm, tick_dt_s, false)?;
    let (Some(first), Some(last)) = (vehicle.first(), vehicle.last()) else {
        return Err(CoreError::BadArgument("vehicle: no rows".into()));
    };
    for (i, w) in vehicle.windows(2).enumerate() {
        if w[1][0].partial_cmp(&w[0][0]) != Some(std::cmp::Ordering::Greater) {
            return Err(CoreError::BadArgument(format!(
                "vehicle row {}: t = {} does not increase (previous {})",
                i + 1,
                w[1][0],
                w[0][0]
            )));
        }
    }
    let (t0, t1) = (first[0], last[0]);
    if !(t0.is_finite() && t1.is_finite()) {
        return Err(CoreError::BadArgument("vehicle: t is not finite".into()));
    }
    let n = check_output(((t1 - t0) / tick_dt_s + 1e-9).floor() + 1.0)?;
    out.clear();
    out.reserve(n);
    let mut next = 0;
    let mut cmd = PlatformCommand::default();
    for k in 0..n {
        let t_k = t0 + k as f64 * tick_dt_s;
        let due = t_k + 1e-9 * tick_dt_s;
        let first = next;
        while next < vehicle.len() && vehicle[next][0] <= due {
            next += 1;
        }
        let inputs = (first..next).map(|i| {
            let v = &vehicle[i];
            VehicleSample {
                seq: i as u64 + 1,
                t_s: v[0],
                specific_force_m_s2: [v[1], v[2], v[3]],
                angular_rate_rad_s: [v[4], v[5], v[6]],
            }
        });
        step_with(
            &mut cue,
            [],
            inputs,
            &mut cmd,
            &mut NoEvents,
            law.as_deref_mut(),
        );
        cmd.row[col::T] = t_k;
        out.push(cmd.row);
    }
    Ok(cue.counters())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_tables::synth_table;

    const DT: f64 = 1e-3;

    #[test]
    fn cue_drive_resamples_by_zero_order_hold_and_checks_time() {
        let table = synth_table();
        let vehicle: Vec<[f64; 7]> = (0..=40)
            .map(|k| {
                let t = 1.0 + k as f64 * 0.05;
                [
                    t,
                    if k >= 10 { 0.3 } else { 0.0 },
                    0.0,
                    9.80665,
                    0.0,
                    0.0,
                    0.0,
                ]
            })
            .collect();
        let mut out = Vec::new();
        let counters = cue_drive(&table, Algorithm::ExplicitMpc, DT, &vehicle, &mut out).unwrap();
        assert_eq!(out.len(), 2001);
        assert_eq!(out[0][col::T], 1.0);
        assert!((out[2000][col::T] - 3.0).abs() < 1e-12);
        assert_eq!(counters.accepted, 41);
        assert_eq!(counters.ticks, 2001);
        // Step at t = 1.5 s: the tick at 1.499 s still sees 0, the tick at 1.5 s sees 0.3
        // (region 1 law: 1.5 · 2 · 0.3 = 0.9 m/s² at neutral, which the cue guard cuts to
        // the reference plus its margin, 0.3 + 0.15).
        assert_eq!(out[499][col::ACC], 0.0);
        assert!((out[500][col::ACC] - 0.45).abs() < 1e-12);
        let mut bad = vehicle.clone();
        bad[5][0] = bad[4][0];
        let e = cue_drive(&table, Algorithm::ExplicitMpc, DT, &bad, &mut out).unwrap_err();
        assert!(e.to_string().contains("row 5"), "{e}");
        assert!(cue_drive(&table, Algorithm::ExplicitMpc, DT, &[], &mut out).is_err());
    }

    #[test]
    fn a_drive_whose_commands_would_not_fit_is_refused_before_allocating() {
        let table = synth_table();
        let mut out = Vec::new();
        let mut two_rows = |t1: f64| {
            let rest = |t: f64| [t, 0.0, 0.0, 9.80665, 0.0, 0.0, 0.0];
            let e = cue_drive(
                &table,
                Algorithm::ExplicitMpc,
                DT,
                &[rest(0.0), rest(t1)],
                &mut out,
            );
            assert_eq!(out.capacity(), 0, "nothing allocated");
            e.unwrap_err()
        };
        // two rows 99 999 s apart: 99 999 001 ticks, 15.2 GB of commands
        let e = two_rows(99_999.0);
        let msg = e.to_string();
        assert!(
            matches!(
                e,
                CoreError::OutputTooLarge {
                    ticks: 99_999_001,
                    bytes: 15_199_848_152,
                    ..
                }
            ),
            "{msg}"
        );
        assert!(
            msg.contains("99999001 ticks") && msg.contains("15199848152 bytes"),
            "{msg}"
        );
        assert!(msg.contains(&MAX_OUTPUT_BYTES.to_string()), "{msg}");
        // an absurd span (1e300 s) saturates the figures and is refused the same way
        let e = two_rows(1e300);
        assert!(
            matches!(
                e,
                CoreError::OutputTooLarge {
                    ticks: u64::MAX,
                    ..
                }
            ),
            "{e}"
        );
        // the bound itself: the last tick count that fits passes, one more does not
        let fit = MAX_OUTPUT_BYTES / ROW_BYTES;
        assert_eq!(check_output(fit as f64).unwrap(), fit as usize);
        assert!(check_output(fit as f64 + 1.0).is_err());
    }

    /// The table's own law, handed in from outside.
    struct TableLaw<'t> {
        table: &'t Table,
        calls: usize,
    }

    impl FirstMove for TableLaw<'_> {
        fn first_move(&mut self, axis: usize, theta: &[f64], u: &mut [f64]) {
            let t = self
                .table
                .axis(crate::config::CUEING_AXES[axis])
                .expect("MPC axis");
            t.evaluate_into(theta, u);
            self.calls += 1;
        }
    }

    #[test]
    fn an_external_law_goes_through_the_same_tick() {
        let table = synth_table();
        let vehicle: Vec<[f64; 7]> = (0..=200)
            .map(|k| {
                let t = k as f64 * 0.01;
                [t, (3.0 * t).sin(), 0.5, 9.80665 + 0.2 * t, 0.0, 0.0, 0.1]
            })
            .collect();
        let (mut own, mut ext) = (Vec::new(), Vec::new());
        cue_drive(&table, Algorithm::ExplicitMpc, DT, &vehicle, &mut own).unwrap();
        let mut law = TableLaw {
            table: &table,
            calls: 0,
        };
        cue_drive_with(&table, DT, &vehicle, &mut ext, &mut law).unwrap();
        let mpc_axes = crate::config::CUEING_AXES
            .iter()
            .filter(|a| table.axis(a).is_some())
            .count();
        assert!(mpc_axes > 0);
        assert_eq!(law.calls, own.len() * mpc_axes);
        let bits = |rows: &[[f64; 19]]| -> Vec<u64> {
            rows.iter().flatten().map(|v| v.to_bits()).collect()
        };
        assert_eq!(bits(&own), bits(&ext));
    }
}
