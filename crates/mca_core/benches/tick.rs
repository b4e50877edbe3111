//! A full 4-axis tick (`push_input` + `Cueing::tick`): explicit MPC against the classical
//! washout of the same config, in the same run. Prints p50 / p99 / p99.9 / max from
//! per-tick timing (each tick timed alone with `CLOCK_MONOTONIC`, ~20 ns of clock overhead
//! included), then criterion's own estimates.
//!
//! Table: `$MCA_BENCH_TABLE`, else the default config's table in the build cache
//! (`$MCA_CACHE_DIR` or `~/.cache/mca`, found by its embedded config; `mca build` or
//! `python tools/bench_core.py` puts it there). Without one, only the washout tick runs.

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion};
use mca_core::cueing::{Algorithm, Cueing};
use mca_core::engine::monotonic_ns;
use mca_core::sample::{PlatformCommand, VehicleSample};
use mca_core::table::Table;

const DEFAULT_CONFIG: &str = include_str!("../tests/data/default_config.json");
const TICK_DT_S: f64 = 1e-3;
const TIMED_TICKS: usize = 200_000;

/// A lively drive: lane changes, braking, bumps and yaw, one sample per tick.
fn sample(k: u64) -> VehicleSample {
    let t = k as f64 * TICK_DT_S;
    let w = std::f64::consts::TAU;
    VehicleSample {
        seq: k + 1,
        t_s: t,
        specific_force_m_s2: [
            3.0 * (w * 0.13 * t).sin() + if (t % 20.0) > 15.0 { -5.0 } else { 0.0 },
            4.0 * (w * 0.31 * t).sin(),
            9.80665 + 0.8 * (w * 2.1 * t).sin(),
        ],
        angular_rate_rad_s: [
            0.02 * (w * 0.7 * t).sin(),
            0.01,
            0.25 * (w * 0.31 * t).cos(),
        ],
    }
}

fn find_table() -> Option<(PathBuf, Table)> {
    if let Some(p) = std::env::var_os("MCA_BENCH_TABLE") {
        let p = PathBuf::from(p);
        let t = Table::load(&p).unwrap_or_else(|e| panic!("MCA_BENCH_TABLE {}: {e}", p.display()));
        return Some((p, t));
    }
    let dir = std::env::var_os("MCA_CACHE_DIR")
        .map(PathBuf::from)
        .or_else(|| {
            std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache").join("mca"))
        })?;
    let default: serde_json::Value = serde_json::from_str(DEFAULT_CONFIG).ok()?;
    std::fs::read_dir(&dir).ok()?.flatten().find_map(|entry| {
        let path = entry.path();
        let table = Table::load(&path).ok()?;
        (table.config == default).then_some((path, table))
    })
}

fn washout_table() -> Table {
    Table {
        format_minor: 0,
        producer: "bench".into(),
        config_hash: [0; 32],
        config: serde_json::from_str(DEFAULT_CONFIG).expect("default config parses"),
        axes: Vec::new(),
    }
}

/// Per-tick ns of `TIMED_TICKS` ticks after a warm-up, sorted.
fn timed(cueing: &mut Cueing) -> Vec<u64> {
    let mut out = PlatformCommand::default();
    for k in 0..10_000 {
        cueing.push_input(&sample(k));
        cueing.tick(&mut out);
    }
    let mut ns = Vec::with_capacity(TIMED_TICKS);
    for k in 10_000..(10_000 + TIMED_TICKS as u64) {
        let s = sample(k);
        let t0 = monotonic_ns();
        cueing.push_input(black_box(&s));
        black_box(cueing.tick(&mut out));
        ns.push(monotonic_ns() - t0);
    }
    ns.sort_unstable();
    ns
}

fn pct(sorted: &[u64], p: f64) -> u64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn report(name: &str, sorted: &[u64]) -> u64 {
    let mean = sorted.iter().sum::<u64>() as f64 / sorted.len() as f64;
    println!(
        "tick {name:<12} n={} mean={mean:.0} ns p50={} ns p99={} ns p99.9={} ns max={} ns",
        sorted.len(),
        pct(sorted, 0.5),
        pct(sorted, 0.99),
        pct(sorted, 0.999),
        sorted[sorted.len() - 1]
    );
    pct(sorted, 0.5)
}

fn bench_tick(c: &mut Criterion) {
    let clock = {
        let mut v: Vec<u64> = (0..10_000)
            .map(|_| {
                let t0 = monotonic_ns();
                monotonic_ns() - t0
            })
            .collect();
        v.sort_unstable();
        v[v.len() / 2]
    };
    println!("clock_gettime overhead (p50 of back-to-back reads): {clock} ns");

    let washout = washout_table();
    let mut wash =
        Cueing::new(&washout, Algorithm::ClassicalWashout, TICK_DT_S, false).expect("washout");
    let wash_p50 = report("washout", &timed(&mut wash));

    let mpc = find_table();
    match &mpc {
        Some((path, table)) => {
            let axes: Vec<&str> = table.axes.iter().map(|a| a.name.as_str()).collect();
            println!("MPC table {} (axes {axes:?})", path.display());
            let mut cue =
                Cueing::new(table, Algorithm::ExplicitMpc, TICK_DT_S, false).expect("mpc");
            let mpc_p50 = report("mpc 4-axis", &timed(&mut cue));
            println!(
                "ratio mpc/washout p50 = {:.2} (target: mpc p50 <= 1000 ns)",
                mpc_p50 as f64 / wash_p50.max(1) as f64
            );
        }
        None => println!("no default-config table found: only the washout tick was measured"),
    }

    let mut group = c.benchmark_group("tick");
    // Sequence numbers continue after the timed run (older ones would be rejected).
    let mut k = 1_000_000u64;
    let mut out = PlatformCommand::default();
    group.bench_function("washout", |b| {
        b.iter(|| {
            k += 1;
            wash.push_input(&sample(k));
            black_box(wash.tick(&mut out))
        })
    });
    if let Some((_, table)) = &mpc {
        let mut cue = Cueing::new(table, Algorithm::ExplicitMpc, TICK_DT_S, false).expect("mpc");
        let mut k = 0u64;
        group.bench_function("mpc_4axis", |b| {
            b.iter(|| {
                k += 1;
                cue.push_input(&sample(k));
                black_box(cue.tick(&mut out))
            })
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(std::time::Duration::from_secs(1))
        .measurement_time(std::time::Duration::from_secs(3));
    targets = bench_tick
}
criterion_main!(benches);
