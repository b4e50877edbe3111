//! Engine tests on the washout (a table without MPC axes): grid, hand-over, queues, errors.

use std::time::Duration;

use super::*;
use crate::cueing::Algorithm;
use crate::cueing::Cueing;
use crate::table::Table;
use crate::CoreError;

/// A table with no MPC axes and the default online config: enough for the washout.
fn washout_table() -> Table {
    Table {
        format_minor: 0,
        producer: "test".into(),
        config_hash: [0; 32],
        config: serde_json::from_str(include_str!("../../tests/data/default_config.json"))
            .expect("fixture parses"),
        axes: Vec::new(),
    }
}

fn washout_engine(capacity: usize) -> Engine {
    let table = washout_table();
    let cueing = Cueing::new(&table, Algorithm::ClassicalWashout, 1e-3, true).expect("cueing");
    let config = EngineConfig {
        queue_capacity: capacity,
        phase_lock: false,
        ..EngineConfig::default()
    };
    Engine::new(cueing, config).expect("engine")
}

fn sample(seq: u64) -> VehicleSample {
    VehicleSample {
        seq,
        t_s: seq as f64 * 1e-3,
        specific_force_m_s2: [0.5, 0.0, 9.80665],
        angular_rate_rad_s: [0.0; 3],
    }
}

/// What 0.3 s of a running engine fed one sample per wait produced.
struct Run {
    records: Vec<TickRecord>,
    status: EngineStatus,
    events: Vec<EngineEvent>,
    last_seq: u64,
}

fn run_for_300_ms() -> Run {
    let engine = washout_engine(4096);
    engine.start().expect("start");
    engine.request(ControlRequest::Engage).expect("queued");
    let t0 = monotonic_ns();
    let mut seq = 0;
    let mut records = Vec::new();
    while monotonic_ns() - t0 < 300_000_000 {
        seq += 1;
        assert!(engine.push_input(sample(seq)));
        if engine.wait(Duration::from_millis(50)) {
            while let Some(r) = engine.pop_record() {
                records.push(r);
            }
        }
    }
    engine.stop().expect("stop");
    while let Some(r) = engine.pop_record() {
        records.push(r);
    }
    let events = std::iter::from_fn(|| engine.pop_event()).collect();
    Run {
        records,
        status: engine.status(),
        events,
        last_seq: seq,
    }
}

/// Gross bounds only (they hold on a loaded machine): the exact tick count is
/// [`ticks_at_the_rate_in_wall_time`]'s.
#[test]
fn ticks_on_the_grid_and_loses_no_input() {
    let Run {
        records,
        status,
        events,
        last_seq: seq,
    } = run_for_300_ms();
    assert!(!status.running);
    assert_eq!(records.len() as u64, status.ticks);
    assert!(records.len() >= 50, "{} ticks in 0.3 s", records.len());
    for (k, w) in records.windows(2).enumerate() {
        assert_eq!(w[1].info.tick, w[0].info.tick + 1, "tick {k}");
        if status.resyncs == 0 {
            assert_eq!(w[1].timing.deadline_ns - w[0].timing.deadline_ns, 1_000_000);
        }
        // never before the early-start window (the input queued there starts the tick)
        let early_ns = EngineConfig::default().early_start_ns;
        assert!(w[1].timing.start_ns + early_ns >= w[1].timing.deadline_ns);
    }
    let mut seen = Vec::new();
    let mut states = Vec::new();
    for e in events {
        match e {
            EngineEvent::Input { seq, verdict, .. } => {
                assert_eq!(verdict, InputVerdict::Accepted);
                seen.push(seq);
            }
            EngineEvent::Request {
                request, accepted, ..
            } => {
                assert_eq!((request, accepted), (ControlRequest::Engage, true));
            }
            EngineEvent::State { to, .. } => states.push(to),
        }
    }
    assert_eq!(seen, (1..=seq).collect::<Vec<_>>());
    assert_eq!(states.first(), Some(&SupervisorState::Engaging));
    assert_eq!(status.counters.accepted, seq);
    assert_eq!(
        status.inputs_dropped + status.records_dropped + status.events_dropped,
        0
    );
    assert_eq!(records.last().map(|r| r.info.input_seq), Some(seq));
}

/// The tick count equals elapsed time × rate (±50 ticks in 0.3 s): needs an unloaded
/// machine, so run with `cargo test -- --ignored`.
#[test]
#[ignore = "timing"]
fn ticks_at_the_rate_in_wall_time() {
    let run = run_for_300_ms();
    assert!(
        (250..=350).contains(&run.records.len()),
        "{} ticks in 0.3 s",
        run.records.len()
    );
}

/// The wake-up delays of a consumer blocked in `wait`, in µs, over 200 waits.
fn wake_up_delays_us() -> Vec<f64> {
    let engine = washout_engine(1024);
    engine.start().expect("start");
    let mut wake_us = Vec::new();
    for _ in 0..200 {
        while engine.pop_record().is_some() {}
        if engine.wait(Duration::from_millis(100)) {
            let woke = monotonic_ns();
            if let Some(r) = engine.pop_record() {
                wake_us.push(woke.saturating_sub(r.timing.end_ns) as f64 / 1e3);
            }
        }
    }
    engine.stop().expect("stop");
    wake_us
}

#[test]
fn a_waiting_consumer_is_woken_by_the_tick() {
    let wake_us = wake_up_delays_us();
    assert!(
        wake_us.len() > 150,
        "{} of 200 waits saw a record",
        wake_us.len()
    );
}

/// Median wake-up below 500 µs: needs an unloaded machine (`cargo test -- --ignored`).
#[test]
#[ignore = "timing"]
fn a_waiting_consumer_wakes_soon_after_the_tick() {
    let mut wake_us = wake_up_delays_us();
    assert!(wake_us.len() > 150);
    wake_us.sort_by(f64::total_cmp);
    let p50 = wake_us[wake_us.len() / 2];
    assert!(p50 < 500.0, "median wake-up {p50} us");
}

#[test]
fn full_queues_are_counted_not_waited_for() {
    let engine = washout_engine(8);
    for seq in 1..=20 {
        assert_eq!(engine.push_input(sample(seq)), seq <= 8);
    }
    engine.start().expect("start");
    // Until the record queue has overflowed; a loaded machine may take longer than 20 ms.
    let t0 = std::time::Instant::now();
    while engine.status().ticks <= 20 && t0.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(10));
    }
    engine.stop().expect("stop");
    let s = engine.status();
    assert_eq!(s.inputs_dropped, 12);
    assert_eq!(engine.pending_records(), 8);
    assert_eq!(s.records_dropped, s.ticks - 8);
    assert!(s.ticks > 20);
}

#[test]
fn bad_settings_and_double_start_are_errors() {
    let engine = washout_engine(8);
    engine.start().expect("start");
    assert!(matches!(engine.start(), Err(CoreError::Transition { .. })));
    engine.stop().expect("stop");
    engine.stop().expect("stop twice is a no-op");
    let table = washout_table();
    for config in [
        EngineConfig {
            tick_rate_hz: 0.0,
            ..EngineConfig::default()
        },
        EngineConfig {
            spin_us: 2000.0,
            ..EngineConfig::default()
        },
        EngineConfig {
            realtime_priority: 100,
            ..EngineConfig::default()
        },
        EngineConfig {
            queue_capacity: 0,
            ..EngineConfig::default()
        },
        EngineConfig {
            early_start_ns: 1_000_000,
            ..EngineConfig::default()
        },
    ] {
        let cueing = Cueing::new(&table, Algorithm::ClassicalWashout, 1e-3, true).expect("cueing");
        assert!(matches!(
            Engine::new(cueing, config),
            Err(CoreError::Config(_))
        ));
    }
}

/// Ticks that took a new input and started before their deadline, out of those that took one.
fn early_starts(early_start_ns: u64) -> (usize, usize) {
    let table = washout_table();
    let cueing = Cueing::new(&table, Algorithm::ClassicalWashout, 1e-3, true).expect("cueing");
    let engine = Engine::new(
        cueing,
        EngineConfig {
            phase_lock: false,
            input_wait_ns: 0,
            early_start_ns,
            ..EngineConfig::default()
        },
    )
    .expect("engine");
    engine.start().expect("start");
    let mut records = Vec::new();
    for seq in 1..=200 {
        assert!(engine.push_input(sample(seq)));
        std::thread::sleep(Duration::from_micros(1700)); // a phase that moves every sample
        while let Some(r) = engine.pop_record() {
            records.push(r);
        }
    }
    engine.stop().expect("stop");
    let mut last_receive_ns = 0;
    let (mut took, mut early) = (0, 0);
    for r in records {
        if r.input_receive_ns != last_receive_ns {
            last_receive_ns = r.input_receive_ns;
            took += 1;
            early += usize::from(r.timing.start_ns < r.timing.deadline_ns);
        }
    }
    (early, took)
}

/// Gross bounds (a loaded machine may wake the thread late): without the window no tick
/// starts before its deadline; with a window of 0.9 periods most ticks that take a sample
/// start at its push.
#[test]
fn an_input_in_the_early_window_starts_its_tick_before_the_deadline() {
    let (early, took) = early_starts(0);
    assert!(took > 100, "{took} ticks took an input");
    assert_eq!(early, 0, "without the window a tick starts at its deadline");
    let (early, took) = early_starts(900_000);
    assert!(took > 100, "{took} ticks took an input");
    assert!(5 * early > took, "{early} of {took} started early");
}

#[test]
fn a_record_sink_takes_every_record_on_the_tick_thread() {
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::sync::Arc;
    let engine = washout_engine(64);
    let seen = Arc::new(AtomicU64::new(0));
    let count = Arc::clone(&seen);
    let tick_thread = Arc::new(std::sync::Mutex::new(None));
    let name = Arc::clone(&tick_thread);
    engine.set_record_sink(Some(Box::new(move |rec: &TickRecord| {
        assert_eq!(
            rec.info.tick,
            count.fetch_add(1, Ordering::SeqCst),
            "in tick order"
        );
        *name.lock().unwrap() = std::thread::current().name().map(str::to_owned);
    })));
    engine.start().expect("start");
    std::thread::sleep(Duration::from_millis(200)); // more ticks than the queue holds
    engine.stop().expect("stop");
    let ticks = engine.status().ticks;
    assert!(ticks > 64, "{ticks} ticks");
    assert_eq!(
        seen.load(Ordering::SeqCst),
        ticks,
        "every record to the sink"
    );
    assert!(engine.pop_record().is_none(), "none queued");
    assert_eq!(engine.status().records_dropped, 0);
    assert_eq!(tick_thread.lock().unwrap().as_deref(), Some("mca-tick"));
    engine.set_record_sink(None);
    engine.start().expect("start again");
    assert!(engine.wait(Duration::from_secs(2)));
    engine.stop().expect("stop");
    assert!(
        engine.pop_record().is_some(),
        "without the sink records are queued again"
    );
}
