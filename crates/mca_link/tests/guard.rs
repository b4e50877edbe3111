//! A hexapod's data plane without a network: every command passes the runtime guard, one
//! actuator set-point is published and logged per command, and a command whose actuators
//! leave their strokes is held safe, counted, logged as a fault and latches fault.

mod common;

use std::sync::Arc;
use std::time::Duration;

use mca_core::engine::{monotonic_ns, EngineConfig};
use mca_core::kinematics::symmetric::symmetric_joints;
use mca_core::kinematics::workspace::ActuatorLimits;
use mca_core::kinematics::{ActuatorGuard, Actuators, Hexapod};
use mca_core::supervisor::{ControlRequest, SupervisorState};
use mca_link::plane::{Outlet, Plane};
use mca_link::records::Topic;
use mca_link::wire::{self, VehicleMotion, ACTUATOR_COMMAND_SIZE};

/// Strokes of +-2 mm around the neutral length: the washout's first motion leaves them.
const STROKE_HALF_M: f64 = 0.002;

fn guard() -> (ActuatorGuard, ActuatorLimits) {
    let (base, platform) = symmetric_joints(0.9, 10.0, 0.6, 10.0);
    let hexapod = Hexapod::new(base, platform, 1.1, [true, false]).expect("hexapod");
    let mut a = Actuators::default();
    hexapod.solve(&[0.0; 6], &[0.0; 6], &mut a);
    let limits = ActuatorLimits {
        length_min_m: a.length_m[0] - STROKE_HALF_M,
        length_max_m: a.length_m[0] + STROKE_HALF_M,
        velocity_m_s: 0.5,
    };
    (ActuatorGuard::new(hexapod, limits), limits)
}

fn f64_at(b: &[u8], at: usize) -> f64 {
    f64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

#[test]
fn actuators_beside_every_command_and_none_outside_the_strokes() {
    let engine = common::engine(EngineConfig {
        phase_lock: false,
        spin_us: 0.0,
        input_wait_ns: 0,
        ..EngineConfig::default()
    });
    let (g, limits) = guard();
    let plane = Arc::new(Plane::new(engine, 4096, 1 << 16).with_guard(g));
    plane.engine().start().expect("start");
    let pump = {
        let plane = Arc::clone(&plane);
        std::thread::spawn(move || {
            let (mut commands, mut actuators) = (Vec::new(), Vec::new());
            let mut put = |outlet: Outlet, b: &[u8]| {
                match outlet {
                    Outlet::Command => commands.push(b.to_vec()),
                    Outlet::Actuators => actuators.push(b.to_vec()),
                }
                true
            };
            while plane.pump_once(Duration::from_millis(5), &mut put) {}
            (commands, actuators)
        })
    };
    let mut seq = 0u64;
    let mut send = |n: u64| {
        for _ in 0..n {
            seq += 1;
            let m = VehicleMotion {
                seq,
                stamp_ns: seq as i64 * 1_000_000,
                specific_force_m_s2: [3.0, 1.0, 9.81],
                angular_rate_rad_s: [0.0, 0.0, 0.2],
            };
            plane.ingest(&wire::encode_vehicle_motion(&m), monotonic_ns());
            std::thread::sleep(Duration::from_millis(1));
        }
    };
    send(50);
    let verdict = plane
        .request(ControlRequest::Engage, Duration::from_secs(2))
        .expect("verdict");
    assert!(verdict.accepted);
    send(1500);
    plane.engine().stop().expect("stop");
    plane.finish();
    let (commands, actuators) = pump.join().expect("pump");
    let records = plane.log().drain(usize::MAX);
    let of = |t: Topic| records.iter().filter(|r| r.topic == t).collect::<Vec<_>>();

    assert_eq!(actuators.len(), commands.len(), "one set-point per command");
    assert_eq!(of(Topic::PlatformActuators).len(), actuators.len());
    for (c, a) in commands.iter().zip(&actuators) {
        assert_eq!(a.len(), ACTUATOR_COMMAND_SIZE);
        assert_eq!(a[5], 1, "rails carry x");
        assert_eq!(u64_at(a, 12), u64_at(c, 12), "same seq");
        assert_eq!(u64_at(a, 20), u64_at(c, 20), "same tick");
        for i in 0..6 {
            let (l, v) = (f64_at(a, 36 + 8 * i), f64_at(a, 84 + 8 * i));
            assert!(
                (limits.length_min_m..=limits.length_max_m).contains(&l),
                "{l}"
            );
            assert!(v.abs() <= limits.velocity_m_s, "{v}");
        }
        assert_eq!(
            f64_at(a, 132),
            f64_at(c, 44 + 8),
            "rail x = the command's x"
        );
    }
    let held = plane.counts().actuators_held.expect("a hexapod");
    assert!(
        held > 0,
        "the strokes are too short for the washout's motion"
    );
    let faults: Vec<serde_json::Value> = of(Topic::Events)
        .iter()
        .map(|r| serde_json::from_slice(&r.data).expect("json"))
        .filter(|v: &serde_json::Value| v["what"] == "actuator_limit")
        .collect();
    assert!(!faults.is_empty());
    let first = faults[0]["first"][0].as_str().unwrap_or("");
    assert!(first.contains("actuator "), "{first}");
    assert_eq!(plane.engine().status().state, SupervisorState::Fault);
    let last = commands.last().expect("commands");
    assert_eq!(last[5], SupervisorState::Fault as u8, "fault latched");
}
