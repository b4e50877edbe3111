//! Tests of `Cueing` with a synthetic 4-axis table (two regions per axis, deliberately
//! aggressive affine laws, a fallback zone), built in memory so that the explicit-MPC path of
//! every axis is exercised without a built table.

use super::*;
use crate::config::DofLimits;
use crate::drive::cue_drive;
use crate::sample::COMMAND_COLUMNS;
use crate::table::AxisTable;
use crate::table::{ModelDofs, Tilt, Tracked};
use proptest::prelude::*;

const CONFIG: &str = include_str!("../../../tests/data/default_config.json");
const DT: f64 = 1e-3;

/// One axis: regions `ref ≤ 0` (law K) and `0 ≤ ref ≤ ref_lim/2` (law 1.5·K); the box allows
/// `|ref| ≤ ref_lim`, so `ref > ref_lim/2` falls back.
fn synth_axis(name: &str, lo: &[f64], hi: &[f64], law: &[f64]) -> AxisTable {
    let n = lo.len();
    let n_u = law.len() / (n + 1);
    let two = n == 5;
    let w = n + 1;
    let mut facets = Vec::new();
    let mut region_facet_offsets = vec![0u32];
    for region in 0..2 {
        for i in 0..n {
            let mut up = vec![0.0; w];
            up[i] = 1.0;
            up[n] = if i == n - 1 && region == 0 {
                0.0
            } else if i == n - 1 {
                0.5 * hi[i]
            } else {
                hi[i]
            };
            let mut down = vec![0.0; w];
            down[i] = -1.0;
            down[n] = if i == n - 1 && region == 1 {
                0.0
            } else {
                -lo[i]
            };
            facets.extend(up);
            facets.extend(down);
        }
        region_facet_offsets.push(((region + 1) * 2 * n) as u32);
    }
    let mut laws = law.to_vec();
    laws.extend(law.iter().map(|x| 1.5 * x));
    let mut split = vec![0.0; w];
    split[n - 1] = 1.0;
    let mut axis = AxisTable {
        name: name.into(),
        model: if two {
            ModelDofs::TwoDof
        } else {
            ModelDofs::OneDof
        },
        tracked: if name == "yaw" {
            Tracked::Rate
        } else {
            Tracked::SpecificForce
        },
        tilt: match name {
            "surge" => Some(Tilt::Pitch),
            "sway" => Some(Tilt::Roll),
            _ => None,
        },
        tilt_sign: match name {
            "surge" => -1.0,
            "sway" => 1.0,
            _ => 0.0,
        },
        sample_time_s: 0.1,
        horizon: 5,
        control_horizon: 2,
        parameter_names: (0..n).map(|i| format!("p{i}")).collect(),
        input_names: (0..n_u).map(|i| format!("u{i}")).collect(),
        n_theta: n,
        n_u,
        n_z: n_u,
        theta_min: lo.to_vec(),
        theta_max: hi.to_vec(),
        tree_depth: 1,
        max_tests: 1 + 2 * n as u32,
        n_constraints: 0,
        h: Vec::new(),
        f_theta: Vec::new(),
        f_lin: Vec::new(),
        a: Vec::new(),
        b: Vec::new(),
        s: Vec::new(),
        region_facet_offsets: region_facet_offsets.into(),
        facets: facets.into(),
        laws: laws.into(),
        region_active_offsets: [0, 0, 0].into(),
        active: [].into(),
        tree_hyperplanes: split.into(),
        tree_children: [-1, -2].into(),
        leaf_offsets: [0, 1, 2].into(),
        leaf_regions: [0, 1].into(),
        box_facets_from: [].into(),
        leaf_facet_skip: [].into(),
        leaf_entries: [].into(),
        region_first_rows: [].into(),
    };
    axis.derive_index();
    axis
}

fn synth_table() -> Table {
    let config: serde_json::Value = serde_json::from_str(CONFIG).unwrap();
    let cfg = OnlineConfig::from_json(&config).unwrap();
    let l = cfg.limits;
    let r = |i: usize| cfg.cueing[i].reference_limit_m_s2;
    let g = cfg.mpc.gravity_m_s2;
    let two = |lin: DofLimits, tilt: DofLimits, rl: f64| {
        let hi = [lin.pos_max, lin.vel_max, tilt.pos_max, tilt.vel_max, rl];
        let lo = hi.map(|x| -x);
        // u_lin = 2 ref − 0.3 x − 0.8 v; u_tilt = 4 (ref/g − tilt) − 4 rate.
        let law = [
            -0.3,
            -0.8,
            0.0,
            0.0,
            2.0,
            0.0,
            0.0,
            0.0,
            -4.0,
            -4.0,
            4.0 / g,
            0.0,
        ];
        (lo, hi, law)
    };
    let one = |lin: DofLimits, rl: f64| {
        let hi = [lin.pos_max, lin.vel_max, rl];
        (hi.map(|x| -x), hi, [-0.5, -1.0, 2.0, 0.0])
    };
    let (slo, shi, slaw) = two(l.surge, l.pitch, r(SURGE));
    let (ylo, yhi, ylaw) = two(l.sway, l.roll, r(SWAY));
    let (hlo, hhi, hlaw) = one(l.heave, r(HEAVE));
    let (wlo, whi, wlaw) = one(l.yaw, r(YAW));
    Table {
        format_minor: 0,
        producer: "synthetic".into(),
        config_hash: [0; 32],
        config,
        axes: vec![
            synth_axis("surge", &slo, &shi, &slaw),
            synth_axis("sway", &ylo, &yhi, &ylaw),
            synth_axis("heave", &hlo, &hhi, &hlaw),
            synth_axis("yaw", &wlo, &whi, &wlaw),
        ],
    }
}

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
    // At neutral: u_lin = 2·ref = −1 (inside every bound; table 2 allows
    // √(2·u_thd·x_max)/T = 1.07 m/s² from rest), fx = ax − g sin(pitch) = −1.
    assert_eq!(out.row[col::ACC], -1.0);
    assert_eq!(out.row[col::FORCE], -1.0);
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

#[derive(Clone, Debug)]
enum Event {
    Sample([f64; 4]),
    Request(ControlRequest),
    Ticks(usize),
}

fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -12.0f64..12.0,
        1 => -1e12f64..1e12,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
    ]
}

fn event() -> impl Strategy<Value = Event> {
    prop_oneof![
        6 => proptest::array::uniform4(value()).prop_map(Event::Sample),
        3 => (-9.0f64..9.0, -9.0f64..9.0, -3.0f64..3.0, -1.0f64..1.0)
            .prop_map(|(x, y, z, r)| Event::Sample([x, y, 9.81 + z, r])),
        2 => prop_oneof![
            Just(ControlRequest::Engage),
            Just(ControlRequest::Park),
            Just(ControlRequest::EStop),
            Just(ControlRequest::Reset),
        ].prop_map(Event::Request),
        4 => (1usize..3000).prop_map(Event::Ticks),
    ]
}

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
        let mut out = PlatformCommand::default();
        let mut prev: Option<PlatformCommand> = None;
        let (mut seq, mut nonfinite) = (0, 0);
        for ev in &events {
            let n = match ev {
                Event::Sample(v) => {
                    seq += 1;
                    let verdict = c.push_input(&sample(seq, [v[0], v[1], v[2]], v[3]));
                    if v.iter().any(|x| !x.is_finite()) {
                        nonfinite += 1;
                        prop_assert_eq!(verdict, InputVerdict::Rejected(RejectReason::NonFinite));
                    }
                    1 + (seq as usize % 25)
                }
                Event::Request(r) => {
                    let _ = c.request(*r);
                    1
                }
                Event::Ticks(n) => *n,
            };
            for _ in 0..n {
                let info = c.tick(&mut out);
                if let Err(e) = out.check_limits(prev.as_ref(), &limits, DT) {
                    return Err(TestCaseError::fail(format!("tick {} {:?}: {e}", info.tick, info.state)));
                }
                prev = Some(out);
            }
        }
        prop_assert_eq!(c.counters().rejected_nonfinite, nonfinite);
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

/// Drive the supervisor through its cycle with real ticks.
#[test]
fn supervisor_cycle_engage_run_stale_park_idle_estop_reset() {
    let mut c = mpc(true);
    let mut out: PlatformCommand;
    let limits = *c.limits();
    assert_eq!(c.state(), SupervisorState::Idle, "comes up idle");
    assert!(c.request(ControlRequest::Park).is_err());
    c.request(ControlRequest::Engage).unwrap();
    let mut seq = 0;
    let mut feed = |c: &mut Cueing, ticks: usize, f: [f64; 3]| {
        let mut out = PlatformCommand::default();
        let mut prev: Option<PlatformCommand> = None;
        for _ in 0..ticks {
            seq += 1;
            c.push_input(&sample(seq, f, 0.2));
            c.tick(&mut out);
            out.check_limits(prev.as_ref(), &limits, DT).unwrap();
            prev = Some(out);
        }
        out
    };
    // Engaging: the reference ramps in; half-way the cue is about half.
    let half = feed(&mut c, 1000, [2.0, 0.0, 9.80665]);
    assert_eq!(c.state(), SupervisorState::Engaging);
    assert!(half.row[col::ACC] > 0.0);
    feed(&mut c, 1001, [2.0, 0.0, 9.80665]);
    assert_eq!(c.state(), SupervisorState::Running);
    out = feed(&mut c, 3000, [2.0, 1.0, 10.5]);
    assert!(out.row[col::POS].abs() > 0.05, "moved while running");
    // Input stops: stale after supervisor.stale_timeout_s → parking.
    let stale_ticks = (c.config().supervisor.stale_timeout_s / DT).round() as usize;
    let mut prev = None;
    for k in 0..stale_ticks + 10 {
        c.tick(&mut out);
        assert_eq!(
            c.state() == SupervisorState::Parking,
            k >= stale_ticks,
            "tick {k}"
        );
        out.check_limits(prev.as_ref(), &limits, DT).unwrap();
        prev = Some(out);
    }
    // Parking returns to neutral within park_time_s, then idle.
    let park_ticks = (c.config().supervisor.park_time_s / DT) as usize;
    let mut k = 0;
    while c.state() == SupervisorState::Parking {
        c.tick(&mut out);
        out.check_limits(prev.as_ref(), &limits, DT).unwrap();
        prev = Some(out);
        k += 1;
        assert!(k <= park_ticks + 1);
    }
    assert_eq!(c.state(), SupervisorState::Idle);
    assert!(
        k + 40 < park_ticks,
        "reached neutral, not the timeout: {k} ticks"
    );
    eprintln!("parking took {k} ticks");
    assert!(
        out.row[col::POS].abs() < 3e-3 && out.row[col::ANGLE + 1].abs() < 1e-3,
        "{k} {:?}",
        out.row
    );
    // E-stop while running: fastest stop within limits, latched.
    c.request(ControlRequest::Engage).unwrap();
    out = feed(&mut c, 4000, [3.0, -3.0, 11.0]);
    let v0 = out.row[col::VEL].abs().max(out.row[col::VEL + 1].abs());
    assert!(v0 > 0.05, "moving before the e-stop: {v0}");
    c.request(ControlRequest::EStop).unwrap();
    let stop_ticks = (limits.surge.vel_max / limits.surge.acc_max / DT) as usize + 2;
    out = feed(&mut c, stop_ticks, [3.0, -3.0, 11.0]);
    assert_eq!(c.state(), SupervisorState::Fault);
    for k in 0..3 {
        assert_eq!(out.row[col::VEL + k], 0.0, "linear DOF {k} stopped");
    }
    feed(&mut c, 3000, [3.0, -3.0, 11.0]);
    assert_eq!(c.state(), SupervisorState::Fault, "latched");
    assert!(c.request(ControlRequest::Engage).is_err());
    c.request(ControlRequest::Reset).unwrap();
    assert_eq!(c.state(), SupervisorState::Idle);
}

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
    // (region 1 law: 1.5 · 2 · 0.3 = 0.9 m/s² at neutral).
    assert_eq!(out[499][col::ACC], 0.0);
    assert!((out[500][col::ACC] - 0.9).abs() < 1e-12);
    let mut bad = vehicle.clone();
    bad[5][0] = bad[4][0];
    let e = cue_drive(&table, Algorithm::ExplicitMpc, DT, &bad, &mut out).unwrap_err();
    assert!(e.to_string().contains("row 5"), "{e}");
    assert!(cue_drive(&table, Algorithm::ExplicitMpc, DT, &[], &mut out).is_err());
}

#[test]
fn config_errors_name_the_key_and_table_mismatch_is_reported() {
    let mut t = synth_table();
    t.config["translation"]["heave"]
        .as_object_mut()
        .unwrap()
        .remove("velocity_m_s");
    let e = Cueing::new(&t, Algorithm::ExplicitMpc, DT, false).unwrap_err();
    assert!(
        e.to_string().contains("translation.heave.velocity_m_s"),
        "{e}"
    );
    let mut t = synth_table();
    t.config["cueing"]["sway"]["model"] = "4dof".into();
    let e = Cueing::new(&t, Algorithm::ExplicitMpc, DT, false).unwrap_err();
    assert!(e.to_string().contains("cueing.sway.model"), "{e}");
    let mut t = synth_table();
    t.config["mpc"]["c_u"] = (-1.0).into();
    let e = Cueing::new(&t, Algorithm::ExplicitMpc, DT, false).unwrap_err();
    assert!(e.to_string().contains("mpc.c_u"), "{e}");
    let mut t = synth_table();
    t.axes.remove(2);
    let e = Cueing::new(&t, Algorithm::ExplicitMpc, DT, false).unwrap_err();
    assert!(e.to_string().contains("heave"), "{e}");
    // The washout baseline needs no table axes.
    assert!(Cueing::new(&t, Algorithm::ClassicalWashout, DT, false).is_ok());
    assert!(Cueing::new(&t, Algorithm::ClassicalWashout, 0.0, false).is_err());
}

/// The counting allocator shared with the integration tests (per-thread windows, so parallel
/// tests do not count each other); including it installs it for this test binary.
#[path = "../../../tests/alloc_counter/mod.rs"]
mod alloc_count;

#[test]
fn explicit_mpc_tick_on_every_axis_does_not_allocate() {
    let (v, n) = alloc_count::counting(|| std::hint::black_box(vec![1u8; 10]));
    assert!(n > 0 && v.len() == 10, "the counter counts");
    let inputs = drive(3000);
    for supervised in [true, false] {
        let mut c = mpc(supervised);
        let mut out = PlatformCommand::default();
        let mut total = 0;
        for (phase, chunk) in inputs.chunks(500).enumerate() {
            let req = [
                None,
                Some(ControlRequest::Engage),
                None,
                Some(ControlRequest::Park),
            ]
            .get(phase)
            .copied()
            .flatten()
            .or(match phase {
                4 => Some(ControlRequest::EStop),
                5 => Some(ControlRequest::Reset),
                _ => None,
            });
            if let Some(r) = req {
                let _ = c.request(r);
            }
            let ((), n) = alloc_count::counting(|| {
                for s in chunk {
                    c.push_input(s);
                    for _ in 0..4 {
                        c.tick(&mut out);
                    }
                }
            });
            total += n;
        }
        assert_eq!(total, 0, "supervised={supervised}");
        assert!(c.counters().ticks == 12_000);
    }
}
