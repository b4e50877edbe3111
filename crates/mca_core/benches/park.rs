//! The work of a park's first tick on one 2-DOF axis (`transition`): the budgets of the rail
//! and its tilt, then the plan (`ParkPlan::coordinate`), which simulates the rail's return
//! with its tilt once per candidate plan. End states of a drive on the default ±2.6 m rail:
//! one the perception budget fits (one simulated return), the end of a braking to a stop (the
//! cancellation brakes the rail; one), a rail far out and fast (the budget raised for the
//! stop), one whose stop the tilt masks (two), and one whose masking fails and whose budget
//! is bisected (the worst case: eight). The per-tick budget is 1 ms.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use mca_core::config::{OnlineConfig, SURGE};
use mca_core::platform::DofState;
use mca_core::saturation::DofBounds;
use mca_core::transition::{fit_budget, DofKind, ParkPlan, TiltPark};

const G: f64 = 9.80665;
const PARK_TIME_S: f64 = 12.0;

/// The default config's surge bounds (rail, pitch).
fn surge_bounds() -> (DofBounds, DofBounds) {
    let cfg = OnlineConfig::from_json_text(include_str!("../tests/data/default_config.json"))
        .expect("the default config");
    let (lin, tilt) = DofBounds::of_axis(&cfg, SURGE);
    (lin, tilt.expect("surge has its pitch"))
}

/// The plans of the rail and the tilt from (`lin`, `th`), as `Axis::plan_park` makes them.
fn plan(b: &(DofBounds, DofBounds), lin: DofState, th: DofState) -> (ParkPlan, ParkPlan) {
    let (lb, tb) = b;
    let mut lp = fit_budget(lin, &lb.limits, DofKind::Linear, PARK_TIME_S);
    let tp = fit_budget(th, &tb.limits, DofKind::Rotation, PARK_TIME_S);
    let tilt = TiltPark {
        state: th,
        bounds: tb,
        plan: tp,
    };
    lp.coordinate(lin, lb, &tilt, G, PARK_TIME_S);
    (lp, tp)
}

fn bench(c: &mut Criterion) {
    let tilted = |f: f64| DofState {
        pos: (f / G).asin(),
        vel: 0.0,
    };
    let cases = [
        ("gentle", DofState { pos: 0.5, vel: 0.2 }, tilted(0.4)),
        (
            "braking_stop",
            DofState {
                pos: 1.5,
                vel: 0.65,
            },
            tilted(0.658),
        ),
        (
            "far_and_fast",
            DofState { pos: 2.0, vel: 1.0 },
            tilted(-0.3),
        ),
        ("masked", DofState { pos: 1.0, vel: 0.9 }, tilted(0.0)),
        (
            "bisected",
            DofState {
                pos: -1.5,
                vel: -1.4,
            },
            tilted(0.0),
        ),
    ];
    let bounds = surge_bounds();
    let mut g = c.benchmark_group("park_plan");
    for (name, lin, th) in cases {
        let (lp, _) = plan(&bounds, lin, th);
        eprintln!(
            "{name}: rail budget {:.3} m/s² (stop {:.3}), felt level {:.3} m/s², masked {}, \
             guarded {}",
            lp.acc,
            lp.stop_acc,
            lp.felt_level_m_s2,
            lp.mask_tilt_rad > 0.0,
            lp.guarded
        );
        g.bench_function(name, |b| {
            b.iter(|| plan(&bounds, black_box(lin), black_box(th)))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
