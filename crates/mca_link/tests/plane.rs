//! The data plane's accounting without a network: the real engine (washout cueing on the
//! core's test config), payloads through `Plane::ingest`, records through `pump_once`.

mod common;

use std::sync::Arc;
use std::time::Duration;

use mca_core::engine::{monotonic_ns, Engine, EngineConfig};
use mca_core::supervisor::ControlRequest;
use mca_link::plane::{Outlet, Plane};
use mca_link::records::{LogRecord, Topic};
use mca_link::wire::{self, VehicleMotion};

fn engine(queue_capacity: usize) -> Arc<Engine> {
    common::engine(EngineConfig {
        queue_capacity,
        phase_lock: false,
        spin_us: 0.0,
        input_wait_ns: 0,
        ..EngineConfig::default()
    })
}

fn motion(seq: u64, fx: f64) -> [u8; wire::VEHICLE_MOTION_SIZE] {
    wire::encode_vehicle_motion(&VehicleMotion {
        seq,
        stamp_ns: seq as i64 * 1_000_000,
        specific_force_m_s2: [fx, 0.0, 9.81],
        angular_rate_rad_s: [0.0; 3],
    })
}

fn pump_until_idle(plane: &Plane, sent: &mut Vec<Vec<u8>>) -> Vec<LogRecord> {
    let mut put = |_: Outlet, b: &[u8]| {
        sent.push(b.to_vec());
        true
    };
    while plane.pump_once(Duration::from_millis(5), &mut put) {}
    plane.log().drain(usize::MAX)
}

/// Engage (the verdict comes back accepted), then stop the engine.
fn engage_then_stop(plane: &Plane) {
    let verdict = plane
        .request(ControlRequest::Engage, Duration::from_secs(2))
        .expect("verdict");
    assert!(verdict.accepted);
    plane.engine().stop().expect("stop");
}

#[test]
fn every_sample_is_applied_logged_and_every_tick_published_in_order() {
    let plane = Arc::new(Plane::new(engine(4096), 4096, 1 << 16));
    plane.engine().start().expect("start");
    let pump = {
        let plane = Arc::clone(&plane);
        std::thread::spawn(move || {
            let mut sent = Vec::new();
            let mut put = |_: Outlet, b: &[u8]| {
                sent.push(b.to_vec());
                true
            };
            while plane.pump_once(Duration::from_millis(5), &mut put) {}
            sent
        })
    };
    for seq in 1..=100u64 {
        plane.ingest(&motion(seq, 0.5), monotonic_ns());
        if seq == 50 {
            plane.ingest(&motion(seq, 0.5), monotonic_ns()); // duplicate
            plane.ingest(b"\x00\x01\x00\x00\x01short", monotonic_ns()); // malformed
        }
        std::thread::sleep(Duration::from_micros(500));
    }
    engage_then_stop(&plane);
    plane.finish();
    let sent = pump.join().expect("pump");
    let records = plane.log().drain(usize::MAX);
    let of = |t: Topic| records.iter().filter(|r| r.topic == t).collect::<Vec<_>>();

    let ticks = plane.engine().status().ticks;
    assert_eq!(sent.len() as u64, ticks, "one command per tick");
    assert_eq!(of(Topic::PlatformCommand).len(), sent.len());
    assert_eq!(of(Topic::Tick).len(), sent.len());
    for (k, b) in sent.iter().enumerate() {
        assert_eq!(b.len(), wire::PLATFORM_COMMAND_SIZE);
        let seq = u64::from_le_bytes(b[12..20].try_into().expect("8 bytes"));
        assert_eq!(seq, k as u64 + 1, "command seq is gap-free");
    }
    let received = of(Topic::VehicleMotion);
    assert_eq!(
        received.len(),
        101,
        "every valid payload is logged with its verdict"
    );
    let verdicts: Vec<u8> = received.iter().map(|r| r.data[5]).collect();
    assert_eq!(
        verdicts.iter().filter(|&&v| v == 3).count(),
        1,
        "the duplicate"
    );
    for r in &received {
        let fx = f64::from_le_bytes(r.data[44..52].try_into().expect("8 bytes"));
        assert_eq!(fx, 0.5, "the logged values are the sample's");
    }
    let rejected: Vec<serde_json::Value> = of(Topic::InputRejected)
        .iter()
        .map(|r| serde_json::from_slice(&r.data).expect("json"))
        .collect();
    // the malformed payload is rejected on the ingest thread, the duplicate when the tick
    // applies it: either may be logged first
    let mut reasons: Vec<&str> = rejected
        .iter()
        .map(|v| v["reason"].as_str().unwrap_or(""))
        .collect();
    reasons.sort_unstable();
    assert_eq!(reasons, ["duplicate", "malformed"]);
    let malformed = rejected
        .iter()
        .find(|v| v["reason"] == "malformed")
        .expect("the malformed payload's record");
    assert_eq!(malformed["bytes"], 10);
    assert_eq!(
        malformed["payload_hex"],
        "0001000001".to_owned() + "73686f7274"
    );
    let counts = plane.counts();
    assert_eq!((counts.malformed, counts.queue_full), (1, 0));
    assert_eq!(counts.commands_published, ticks);
    assert_eq!(counts.log_dropped, [0; 6]);
    assert_eq!(counts.actuators_held, None, "no hexapod");
    let events = of(Topic::Events);
    assert!(events
        .iter()
        .any(|r| String::from_utf8_lossy(&r.data).contains("\"request\":\"engage\"")));
}

#[test]
fn a_recorder_that_falls_behind_costs_records_counted_never_a_command() {
    let plane = Plane::new(engine(4096), 4096, 64);
    plane.engine().start().expect("start");
    std::thread::sleep(Duration::from_millis(100));
    plane.engine().stop().expect("stop");
    plane.finish();
    let mut sent = Vec::new();
    let records = pump_until_idle(&plane, &mut sent);
    let ticks = plane.engine().status().ticks;
    assert!(ticks > 64, "{ticks} ticks");
    assert_eq!(sent.len() as u64, ticks, "every tick published");
    assert_eq!(records.len(), 64, "the log queue held 64");
    let dropped = plane.counts().log_dropped;
    assert_eq!(
        dropped[1] + dropped[2],
        2 * ticks - 64,
        "commands + ticks not taken are counted"
    );
}

#[test]
fn a_full_input_queue_is_counted_and_logged() {
    let plane = Plane::new(engine(8), 8, 1024);
    for seq in 1..=20u64 {
        plane.ingest(&motion(seq, 0.1), monotonic_ns());
    }
    let counts = plane.counts();
    assert_eq!(counts.queue_full, 12);
    let full = plane
        .log()
        .drain(usize::MAX)
        .into_iter()
        .filter(|r| r.topic == Topic::InputRejected)
        .count();
    assert_eq!(full, 12);
    assert_eq!(plane.engine().status().inputs_dropped, 12);
}

#[test]
fn on_the_tick_thread_every_command_is_published_in_order_and_events_still_logged() {
    use std::sync::Mutex;
    let plane = Arc::new(Plane::new(engine(4096), 4096, 1 << 16));
    type Sent = Vec<(Vec<u8>, Option<String>)>; // payload, publishing thread
    let sent: Arc<Mutex<Sent>> = Arc::default();
    let into = Arc::clone(&sent);
    plane.publish_on_tick(move |_, b| {
        let thread = std::thread::current().name().map(str::to_owned);
        into.lock().expect("lock").push((b.to_vec(), thread));
        true
    });
    plane.engine().start().expect("start");
    let pump = {
        let plane = Arc::clone(&plane);
        std::thread::spawn(move || {
            let mut put = |_: Outlet, _: &[u8]| panic!("no command through the pump");
            while plane.pump_once(Duration::from_millis(5), &mut put) {}
        })
    };
    for seq in 1..=50u64 {
        plane.ingest(&motion(seq, 0.5), monotonic_ns());
        std::thread::sleep(Duration::from_micros(500));
    }
    engage_then_stop(&plane);
    plane.stop_publishing_on_tick();
    plane.finish();
    pump.join().expect("pump");
    let sent = sent.lock().expect("lock");
    let ticks = plane.engine().status().ticks;
    assert_eq!(sent.len() as u64, ticks, "one command per tick");
    for (k, (b, thread)) in sent.iter().enumerate() {
        let seq = u64::from_le_bytes(b[12..20].try_into().expect("8 bytes"));
        assert_eq!(seq, k as u64 + 1, "command seq is gap-free");
        assert_eq!(thread.as_deref(), Some("mca-tick"));
    }
    let records = plane.log().drain(usize::MAX);
    let count = |t: Topic| records.iter().filter(|r| r.topic == t).count();
    assert_eq!(count(Topic::PlatformCommand) as u64, ticks);
    assert_eq!(count(Topic::VehicleMotion), 50);
    assert!(count(Topic::Events) >= 1, "the engage verdict is logged");
}
