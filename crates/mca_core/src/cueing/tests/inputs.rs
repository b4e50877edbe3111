//! Inputs: rejected samples hold the reference, the command stays within the limits for
//! any input sequence (property), same inputs give the same rows, `warm` changes nothing.

use super::events::{event, play};
use super::*;

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 32,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x6d63_615f_6375_6569),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// Every axis by (aggressive) explicit MPC: every tick inside every limit, in every
    /// supervisor state, with arbitrary inputs and requests.
    #[test]
    fn explicit_mpc_every_tick_inside_every_limit(
        events in proptest::collection::vec(event(), 1..50),
        supervised in any::<bool>(),
    ) {
        let mut c = mpc(supervised);
        let _ = c.request(ControlRequest::Engage);
        let limits = *c.limits();
        play(&mut c, &events, |out, prev| out.check_limits(prev, &limits, DT))?;
    }
}

fn run_rows(c: &mut Cueing, inputs: &[Option<VehicleSample>]) -> Vec<[f64; 19]> {
    let mut out = PlatformCommand::default();
    inputs
        .iter()
        .flat_map(|s| {
            if let Some(s) = s {
                c.push_input(s);
            }
            (0..7)
                .map(|_| {
                    c.tick(&mut out);
                    out.row
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn non_finite_and_out_of_order_samples_are_rejected_and_the_reference_held() {
    let good = drive(600);
    let clean: Vec<_> = good.iter().map(|s| Some(*s)).collect();
    // Same drive with bad samples in place of some good ones: NaN, inf, out of range,
    // duplicate and older seq. Each is rejected, so the previous reference is held — exactly
    // as if nothing had arrived.
    let mut dirty = clean.clone();
    let mut held = clean.clone();
    let bad = |k: usize, s: &VehicleSample| -> VehicleSample {
        let mut b = *s;
        match k % 5 {
            0 => b.specific_force_m_s2[1] = f64::NAN,
            1 => b.angular_rate_rad_s[0] = f64::INFINITY,
            2 => b.specific_force_m_s2[0] = 1e6,
            3 => b.seq -= 1,
            _ => b.seq = 1,
        }
        b
    };
    for k in (50..600).step_by(37) {
        dirty[k] = Some(bad(k, &good[k]));
        held[k] = None;
    }
    // A rejected sample must not consume its seq: the next good one is still accepted.
    let (mut a, mut b) = (mpc(false), mpc(false));
    let rows_dirty = run_rows(&mut a, &dirty);
    let rows_held = run_rows(&mut b, &held);
    assert_eq!(rows_dirty, rows_held);
    let c = a.counters();
    let n_bad = (50..600).step_by(37).count() as u64;
    assert_eq!(c.accepted, 600 - n_bad);
    assert_eq!(
        c.rejected_nonfinite + c.rejected_range + c.rejected_order,
        n_bad
    );
    assert!(c.rejected_nonfinite >= 2 && c.rejected_range >= 2 && c.rejected_order >= 2);
    assert_eq!(
        a.push_input(&sample(600, [0.0; 3], 0.0)),
        InputVerdict::Rejected(RejectReason::Duplicate)
    );
    assert_eq!(
        a.push_input(&sample(3, [0.0; 3], 0.0)),
        InputVerdict::Rejected(RejectReason::OutOfOrder)
    );
    assert_eq!(
        a.push_input(&sample(601, [0.0, 0.0, 31.0], 0.0)),
        InputVerdict::Rejected(RejectReason::OutOfRange)
    );
}

#[test]
fn same_table_and_inputs_give_bit_identical_outputs() {
    let inputs: Vec<_> = drive(800).into_iter().map(Some).collect();
    for alg in [Algorithm::ExplicitMpc, Algorithm::ClassicalWashout] {
        let mut a = Cueing::new(&synth_table(), alg, DT, false).unwrap();
        let mut b = Cueing::new(&synth_table(), alg, DT, false).unwrap();
        let ra = run_rows(&mut a, &inputs);
        let rb = run_rows(&mut b, &inputs);
        let bits =
            |r: &Vec<[f64; 19]>| -> Vec<u64> { r.iter().flatten().map(|x| x.to_bits()).collect() };
        assert_eq!(bits(&ra), bits(&rb));
        // Not trivially constant: the drive moved the platform.
        assert!(ra.iter().any(|r| r[col::POS].abs() > 0.01));
    }
}

/// `warm` (the engine calls it before each tick) reads the table and changes nothing: the
/// same outputs bit for bit, the same counters, no allocation.
#[test]
fn warming_the_caches_changes_no_output_and_allocates_nothing() {
    let inputs = drive(800);
    let mut plain = mpc(false);
    let mut warmed = mpc(false);
    let (mut a, mut b) = (PlatformCommand::default(), PlatformCommand::default());
    let mut allocations = 0;
    for s in &inputs {
        plain.push_input(s);
        warmed.push_input(s);
        for _ in 0..7 {
            let ((), n) = alloc_count::counting(|| warmed.warm());
            allocations += n;
            let (ia, ib) = (plain.tick(&mut a), warmed.tick(&mut b));
            assert_eq!(ia, ib);
            let bits = |c: &PlatformCommand| c.row.map(f64::to_bits);
            assert_eq!(bits(&a), bits(&b));
        }
    }
    assert_eq!(allocations, 0);
    assert_eq!(plain.counters(), warmed.counters());
    assert!(a.row[col::POS].abs() > 0.01, "the drive moved the platform");
}
