//! The supervisor driven through its cycle with real ticks, offline drives, config errors,
//! and a tick of every axis without allocation.

use super::*;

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
