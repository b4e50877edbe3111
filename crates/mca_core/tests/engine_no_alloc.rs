//! The engine's tick thread allocates nothing after start-up: a counting global allocator
//! (all threads) sees zero allocations over 300 ms of 1 kHz ticks with inputs, requests and
//! a consumer draining records. The only test in this binary, so nothing else allocates.

mod alloc_counter;

use std::time::Duration;

use mca_core::cueing::{Algorithm, Cueing};
use mca_core::engine::{monotonic_ns, Engine, EngineConfig};
use mca_core::sample::VehicleSample;
use mca_core::supervisor::ControlRequest;
use mca_core::table::Table;

use alloc_counter::counting_all_threads;

fn table() -> Table {
    let path = std::env::var_os("MCA_TEST_TABLE").map_or_else(
        || {
            std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("../../tests/golden/heave_small.mcat")
        },
        std::path::PathBuf::from,
    );
    Table::load(&path).unwrap_or_else(|_| Table {
        // No built table yet: the washout-only table of the default config.
        format_minor: 0,
        producer: "test".into(),
        config_hash: [0; 32],
        config: serde_json::from_str(include_str!("data/default_config.json")).expect("fixture"),
        axes: Vec::new(),
    })
}

#[test]
fn the_running_engine_does_not_allocate() {
    let table = table();
    let algorithm = if table.axes.is_empty() {
        Algorithm::ClassicalWashout
    } else {
        Algorithm::ExplicitMpc
    };
    let cueing = Cueing::new(&table, algorithm, 1e-3, true).expect("cueing");
    let engine = Engine::new(
        cueing,
        EngineConfig {
            queue_capacity: 4096,
            ..EngineConfig::default()
        },
    )
    .expect("engine");
    engine.start().expect("start");
    // Start-up (thread spawn, name, scheduler) is over after the first ticks.
    assert!(engine.wait(Duration::from_secs(1)));
    std::thread::sleep(Duration::from_millis(20));
    let ticks_before = engine.status().ticks;

    let (drained, allocs) = counting_all_threads(|| {
        let t0 = monotonic_ns();
        let mut seq = 0;
        let mut drained = 0u64;
        let mut requested = false;
        while monotonic_ns() - t0 < 300_000_000 {
            seq += 1;
            let sample = VehicleSample {
                seq,
                t_s: seq as f64 * 1e-3,
                specific_force_m_s2: [1.0, -0.5, 9.80665],
                angular_rate_rad_s: [0.0, 0.0, 0.05],
            };
            assert!(engine.push_input(sample));
            if !requested {
                // Engage is valid from idle, so no error message is built.
                assert!(engine.request(ControlRequest::Engage).expect("queued"));
                requested = true;
            }
            if engine.wait(Duration::from_millis(20)) {
                while engine.pop_record().is_some() {
                    drained += 1;
                }
                while engine.pop_event().is_some() {}
            }
        }
        drained
    });
    let ticks = engine.status().ticks - ticks_before;
    engine.stop().expect("stop");
    assert!(ticks > 200, "only {ticks} ticks");
    assert!(drained > 200);
    assert_eq!(allocs, 0, "{allocs} allocations over {ticks} ticks");
    // The counter is live: one allocation on purpose is seen.
    let (probe, n) = counting_all_threads(|| std::hint::black_box(Vec::<u64>::with_capacity(4)));
    drop(probe);
    assert_eq!(n, 1);
}
