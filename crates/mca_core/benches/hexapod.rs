//! Hexapod inverse kinematics: six lengths and six length rates (through the Jacobian) per
//! pose, the work of one tick. `python tools/bench_hexapod.py` runs this and times the numpy
//! reference of the same computation in the same run, and prints the ratio.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use mca_core::kinematics::symmetric::symmetric_joints;
use mca_core::kinematics::{Actuators, Hexapod};

const POSES: usize = 1024;

/// The driving hexapod of `examples/hexapod.toml`.
fn hexapod() -> Hexapod {
    let (base, platform) = symmetric_joints(1.1, 10.0, 0.7, 10.0);
    Hexapod::new(base, platform, 1.1, [false; 2]).expect("valid geometry")
}

/// A lively ring of poses and rates (different each call so nothing is hoisted).
fn poses() -> Vec<([f64; 6], [f64; 6])> {
    (0..POSES)
        .map(|k| {
            let t = k as f64 * 0.01;
            let q = [
                0.2 * (0.7 * t).sin(),
                0.15 * (1.1 * t).cos(),
                0.1 * (1.9 * t).sin(),
                0.2 * (0.5 * t).sin(),
                0.2 * (0.3 * t).cos(),
                0.3 * (0.2 * t).sin(),
            ];
            let v = [0.3, -0.2, 0.1, 0.4, -0.3, 0.2].map(|x: f64| x * (t + 1.0).cos());
            (q, v)
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let hex = hexapod();
    let ring = poses();
    let mut out = Actuators::default();
    let mut k = 0usize;
    c.bench_function("hexapod/ik_lengths_and_rates", |b| {
        b.iter(|| {
            let (q, v) = &ring[k % POSES];
            k += 1;
            hex.solve(black_box(q), black_box(v), &mut out);
            black_box(&out);
        });
    });
    let mut jac = [[0.0; 6]; 6];
    c.bench_function("hexapod/jacobian", |b| {
        b.iter(|| {
            let (q, _) = &ring[k % POSES];
            k += 1;
            hex.jacobian(black_box(q), &mut jac);
            black_box(&jac);
        });
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
