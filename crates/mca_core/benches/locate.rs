//! Point location + affine law per axis: the stored tree against the sequential scan over the
//! same regions and against solving the same mp-QP online with Clarabel, all in one run.
//!
//!     MCA_BENCH_TABLE=path/to/table.mcat cargo bench -p mca_core --bench locate
//!
//! Without `MCA_BENCH_TABLE` a synthetic table is used (a 5-parameter partition of 4096
//! regions and a 3-parameter one of 512, built by the test writer). Printed per axis:
//! - exact, noise-free work: hyperplane tests per query (mean, max) and the table's bound;
//! - our own timing loop: ns per call, mean / p50 / p99 / p99.9 / max, timed call by call
//!   with `Instant` (the timer's own cost is printed and included), and the mean of batches
//!   of 64 calls (timer cost amortised); for seeded θ uniform in the box (every query a
//!   cold path: the worst case for caches and branch prediction) and for a seeded random
//!   walk (consecutive θ close, as at 1 kHz in a drive);
//! - the ratios sequential / tree and Clarabel / tree;
//! - then criterion's means for the same three functions.

use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus,
};
use criterion::Criterion;
use mca_core::table::{AxisTable, Table};

#[path = "../tests/writer/mod.rs"]
mod writer;

const POINTS: usize = 20_000;
const BATCH: usize = 64;

fn main() {
    let (table, source) = load_table();
    println!("table: {source}");
    let axes: Vec<&AxisTable> = table.axes.iter().collect();
    let mut sets = Vec::new();
    for ax in &axes {
        let points = random_points(ax, POINTS, 0x5EED ^ ax.n_regions() as u64);
        report_axis(ax, &points, source.starts_with("synthetic"));
        sets.push(points);
    }
    let mut c = Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_millis(1500))
        .sample_size(30)
        .configure_from_args();
    for (ax, points) in axes.iter().zip(&sets) {
        criterion_axis(&mut c, ax, points);
    }
    c.final_summary();
}

fn load_table() -> (Table, String) {
    if let Some(path) = std::env::var_os("MCA_BENCH_TABLE") {
        let path = Path::new(&path);
        let table = Table::load(path).unwrap_or_else(|e| panic!("MCA_BENCH_TABLE: {e}"));
        return (table, path.display().to_string());
    }
    let synth = |n_theta, n_u, depth, seed| {
        writer::synthetic(writer::Synth {
            n_theta,
            n_u,
            depth,
            p_coarse: 0.0,
            gap: 0.0,
            seed,
        })
    };
    let bytes = writer::encode(&[synth(5, 2, 11, 1), synth(3, 1, 8, 2)]);
    let table = Table::from_bytes(&bytes).expect("synthetic table is valid");
    (
        table,
        "synthetic (set MCA_BENCH_TABLE for a built table)".into(),
    )
}

/// A seeded random walk in the box: each call moves every parameter by up to ±0.5 % of
/// its range (θ of consecutive 1 ms ticks is close, as in a drive), clamped to the box.
fn random_walk(ax: &AxisTable, count: usize, seed: u64) -> Vec<f64> {
    let mut rng = writer::Rng(seed);
    let n = ax.n_theta;
    let mut theta: Vec<f64> = (0..n)
        .map(|i| 0.5 * (ax.theta_min[i] + ax.theta_max[i]))
        .collect();
    let mut out = Vec::with_capacity(count * n);
    for _ in 0..count {
        for (i, t) in theta.iter_mut().enumerate() {
            let step = 0.005 * (ax.theta_max[i] - ax.theta_min[i]);
            *t = (*t + rng.uniform(-step, step)).clamp(ax.theta_min[i], ax.theta_max[i]);
        }
        out.extend_from_slice(&theta);
    }
    out
}

/// Seeded θ uniform in the axis's box.
fn random_points(ax: &AxisTable, count: usize, seed: u64) -> Vec<f64> {
    let mut rng = writer::Rng(seed);
    (0..count)
        .flat_map(|_| {
            (0..ax.n_theta)
                .map(|i| rng.uniform(ax.theta_min[i], ax.theta_max[i]))
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Summary of per-call times in ns.
struct Stats {
    mean: f64,
    p50: f64,
    p99: f64,
    p999: f64,
    max: f64,
}

fn stats(mut ns: Vec<f64>) -> Stats {
    ns.sort_by(f64::total_cmp);
    let at = |q: f64| ns[((q * ns.len() as f64) as usize).min(ns.len() - 1)];
    Stats {
        mean: ns.iter().sum::<f64>() / ns.len() as f64,
        p50: at(0.5),
        p99: at(0.99),
        p999: at(0.999),
        max: ns[ns.len() - 1],
    }
}

/// Time `f(i)` call by call over `calls` calls (cycling the points); ns per call.
fn time_each(calls: usize, mut f: impl FnMut(usize)) -> Vec<f64> {
    let mut out = Vec::with_capacity(calls);
    for i in 0..calls {
        let t0 = Instant::now();
        f(i);
        out.push(t0.elapsed().as_nanos() as f64);
    }
    out
}

/// Time batches of `BATCH` calls; mean ns per call of each batch.
fn time_batches(calls: usize, mut f: impl FnMut(usize)) -> Vec<f64> {
    let mut out = Vec::with_capacity(calls / BATCH);
    for b in 0..calls / BATCH {
        let t0 = Instant::now();
        for i in b * BATCH..(b + 1) * BATCH {
            f(i);
        }
        out.push(t0.elapsed().as_nanos() as f64 / BATCH as f64);
    }
    out
}

/// Mean ns per call of the best of `passes` passes over all `count` points: robust to the
/// process being descheduled on a shared machine (reported as such, next to the mean).
fn best_pass_mean(count: usize, passes: usize, mut f: impl FnMut(usize)) -> f64 {
    (0..passes)
        .map(|_| {
            let t0 = Instant::now();
            for i in 0..count {
                f(i);
            }
            t0.elapsed().as_nanos() as f64 / count as f64
        })
        .fold(f64::INFINITY, f64::min)
}

fn print_stats(what: &str, s: &Stats) {
    println!(
        "  {what:<34} mean {:>9.1}  p50 {:>9.1}  p99 {:>9.1}  p99.9 {:>9.1}  max {:>10.1}",
        s.mean, s.p50, s.p99, s.p999, s.max
    );
}

fn report_axis(ax: &AxisTable, points: &[f64], synthetic: bool) {
    let n = ax.n_theta;
    let count = points.len() / n;
    let theta = |i: usize| &points[(i % count) * n..(i % count + 1) * n];
    println!(
        "\naxis {} ({}): {} regions, {} nodes, {} leaves, tree depth {}, max_tests {}, n_theta {}, n_u {}",
        ax.name,
        ax.model.name(),
        ax.n_regions(),
        ax.n_nodes(),
        ax.n_leaves(),
        ax.tree_depth,
        ax.max_tests,
        n,
        ax.n_u
    );

    // Exact work: hyperplane tests per query.
    let (mut sum, mut max, mut outside) = (0u64, 0u32, 0usize);
    let (mut seq_sum, mut seq_max) = (0u64, 0u32);
    let seq_points = count.min(2_000);
    for i in 0..count {
        let loc = ax.locate(theta(i));
        sum += u64::from(loc.tests);
        max = max.max(loc.tests);
        outside += usize::from(!loc.inside);
        if i < seq_points {
            let s = ax.locate_sequential(theta(i));
            seq_sum += u64::from(s.tests);
            seq_max = seq_max.max(s.tests);
        }
    }
    println!(
        "  hyperplane tests per query: tree mean {:.2} max {} (bound {}); sequential mean {:.1} max {}; {} of {} points outside every region (fallback)",
        sum as f64 / count as f64,
        max,
        ax.max_tests,
        seq_sum as f64 / seq_points as f64,
        seq_max,
        outside,
        count
    );

    // Wall time, our own loop.
    let overhead = stats(time_each(100_000, |_| {
        black_box(());
    }));
    println!(
        "  timer cost (empty call timed)    p50 {:.1} ns",
        overhead.p50
    );
    let mut u = vec![0.0; ax.n_u];
    let calls = 10 * count;
    // Warm the caches and the branch predictors the same way for all.
    let _ = time_batches(count, |i| {
        black_box(ax.evaluate_into(black_box(theta(i)), &mut u));
    });
    let tree_each = stats(time_each(calls, |i| {
        black_box(ax.evaluate_into(black_box(theta(i)), &mut u));
    }));
    let tree_batch = stats(time_batches(calls, |i| {
        black_box(ax.evaluate_into(black_box(theta(i)), &mut u));
    }));
    print_stats("tree locate+law, ns/call", &tree_each);
    print_stats(&format!("tree locate+law, batch {BATCH} mean"), &tree_batch);
    // The same points split by feasibility: uniform over the feasible set (where the mp-QP
    // has a solution and point location finds its region), and the rest (the fallback).
    for (what, feasible) in [("feasible", true), ("infeasible", false)] {
        let subset: Vec<f64> = (0..count)
            .filter(|&i| ax.locate(theta(i)).inside == feasible)
            .flat_map(|i| theta(i).to_vec())
            .collect();
        let k = subset.len() / n;
        if k == 0 {
            continue;
        }
        let at = |i: usize| &subset[(i % k) * n..(i % k + 1) * n];
        let tests = stats((0..k).map(|i| f64::from(ax.locate(at(i)).tests)).collect());
        let ns = time_each(10 * k, |i| {
            black_box(ax.evaluate_into(black_box(at(i)), &mut u));
        });
        // Each point's fastest of its 10 calls (one per pass over all k points, so its
        // data is as cold each time): what the call costs when the process is not
        // interrupted, per point; its tail is the work's, not the machine's.
        let per_point = (0..k)
            .map(|i| (0..10).map(|p| ns[p * k + i]).fold(f64::INFINITY, f64::min))
            .collect();
        println!(
            "  {what} θ only ({k} points): hyperplane tests per query mean {:.2} p50 {} p99 {} p99.9 {} max {}",
            tests.mean, tests.p50, tests.p99, tests.p999, tests.max
        );
        print_stats(&format!("{what}: tree locate+law, ns/call"), &stats(ns));
        print_stats(&format!("{what}: per point, best of 10"), &stats(per_point));
        // Each point's fastest of 5 calls after 3 untimed ones in a row: its data cached and
        // its branches learnt. Against the line above: what the cold path costs.
        let hot: Vec<f64> = (0..k)
            .map(|i| {
                for _ in 0..3 {
                    black_box(ax.evaluate_into(black_box(at(i)), &mut u));
                }
                let once = |u: &mut Vec<f64>| {
                    let t0 = Instant::now();
                    black_box(ax.evaluate_into(black_box(at(i)), u));
                    t0.elapsed().as_nanos() as f64
                };
                (0..5).map(|_| once(&mut u)).fold(f64::INFINITY, f64::min)
            })
            .collect();
        print_stats(&format!("{what}: per point, hot"), &stats(hot));
    }
    let walk = random_walk(ax, count, 0x3A1C);
    let step = |i: usize| &walk[(i % count) * n..(i % count + 1) * n];
    let walk_tests = (0..count)
        .map(|i| f64::from(ax.locate(step(i)).tests))
        .sum::<f64>()
        / count as f64;
    let walk_each = stats(time_each(calls, |i| {
        black_box(ax.evaluate_into(black_box(step(i)), &mut u));
    }));
    let walk_batch = stats(time_batches(calls, |i| {
        black_box(ax.evaluate_into(black_box(step(i)), &mut u));
    }));
    let best_uniform = best_pass_mean(count, 5, |i| {
        black_box(ax.evaluate_into(black_box(theta(i)), &mut u));
    });
    let best_walk = best_pass_mean(count, 5, |i| {
        black_box(ax.evaluate_into(black_box(step(i)), &mut u));
    });
    println!(
        "  best-of-5-passes mean ns/call (robust to preemption): uniform {best_uniform:.1}, walk {best_walk:.1}"
    );
    println!("  random walk: hyperplane tests per query mean {walk_tests:.2}");
    print_stats("walk: tree locate+law, ns/call", &walk_each);
    print_stats(
        &format!("walk: tree locate+law, batch {BATCH}"),
        &walk_batch,
    );
    let seq_calls = calls
        .min(20_000_000 / ax.n_regions().max(1))
        .max(BATCH * 10);
    let seq_each = stats(time_each(seq_calls, |i| {
        let loc = ax.locate_sequential(black_box(theta(i)));
        ax.law_into(loc.region as usize, theta(i), &mut u);
        black_box(&u);
    }));
    print_stats("sequential locate+law, ns/call", &seq_each);

    let mut qp = OnlineQp::new(ax);
    let qp_calls = count.min(5_000);
    let mut max_du: f64 = 0.0;
    let mut solved = 0usize;
    for i in 0..qp_calls.min(1_000) {
        if let Some(z) = qp.solve(theta(i)) {
            let loc = ax.evaluate_into(theta(i), &mut u);
            if loc.inside {
                solved += 1;
                for j in 0..ax.n_u {
                    max_du = max_du.max((z[j] - u[j]).abs());
                }
            }
        }
    }
    let qp_each = stats(time_each(qp_calls, |i| {
        black_box(qp.solve(black_box(theta(i))));
    }));
    print_stats("Clarabel online QP (warm data), ns", &qp_each);
    if synthetic {
        println!("  check: skipped (the synthetic laws are random, not the QP's solution)");
    } else {
        println!(
            "  check: Clarabel first move vs table law at {solved} feasible points: max |du| = {max_du:.2e}"
        );
    }
    println!(
        "  ratio of means: sequential / tree = {:.1}x, Clarabel / tree = {:.0}x (tree mean {:.1} ns, batch mean {:.1} ns)",
        seq_each.mean / tree_each.mean,
        qp_each.mean / tree_each.mean,
        tree_each.mean,
        tree_batch.mean
    );
}

fn criterion_axis(c: &mut Criterion, ax: &AxisTable, points: &[f64]) {
    let n = ax.n_theta;
    let count = points.len() / n;
    let mut u = vec![0.0; ax.n_u];
    let mut i = 0usize;
    c.bench_function(&format!("{}/tree_locate_law", ax.name), |b| {
        b.iter(|| {
            i = (i + 1) % count;
            black_box(ax.evaluate_into(black_box(&points[i * n..(i + 1) * n]), &mut u))
        })
    });
    c.bench_function(&format!("{}/sequential_locate_law", ax.name), |b| {
        b.iter(|| {
            i = (i + 1) % count;
            let t = black_box(&points[i * n..(i + 1) * n]);
            let loc = ax.locate_sequential(t);
            ax.law_into(loc.region as usize, t, &mut u);
            black_box(loc)
        })
    });
    let mut qp = OnlineQp::new(ax);
    c.bench_function(&format!("{}/clarabel_online_qp", ax.name), |b| {
        b.iter(|| {
            i = (i + 1) % count;
            black_box(qp.solve(black_box(&points[i * n..(i + 1) * n])).is_some())
        })
    });
}

/// The axis's mp-QP `min ½zᵀHz + (Fθ+f)ᵀz  s.t.  Az ≤ b + Sθ` as one Clarabel solver whose
/// `q` and `b` are updated for each θ (the fastest fair online baseline: no re-setup).
struct OnlineQp<'a> {
    ax: &'a AxisTable,
    solver: DefaultSolver<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
}

impl<'a> OnlineQp<'a> {
    fn new(ax: &'a AxisTable) -> OnlineQp<'a> {
        let qp = ax.mpqp();
        let (nz, m) = (ax.n_z, qp.n_constraints);
        let p = csc(nz, nz, |i, j| if i <= j { qp.h[i * nz + j] } else { 0.0 });
        let a = csc(m, nz, |i, j| qp.a[i * nz + j]);
        let settings: DefaultSettings<f64> = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .build()
            .expect("settings");
        let q = qp.f.to_vec();
        let b = qp.b.to_vec();
        let cones = [NonnegativeConeT(m)];
        let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).expect("solver");
        OnlineQp { ax, solver, q, b }
    }

    /// First move z[0..n_u] at θ, or None when Clarabel does not report `Solved`.
    fn solve(&mut self, theta: &[f64]) -> Option<&[f64]> {
        let qp = self.ax.mpqp();
        let n = self.ax.n_theta;
        for (i, q) in self.q.iter_mut().enumerate() {
            *q = qp.f[i] + dot(&qp.f_theta[i * n..(i + 1) * n], theta);
        }
        for (i, b) in self.b.iter_mut().enumerate() {
            *b = qp.b[i] + dot(&qp.s[i * n..(i + 1) * n], theta);
        }
        self.solver.update_q(&self.q).expect("update q");
        self.solver.update_b(&self.b).expect("update b");
        self.solver.solve();
        match self.solver.solution.status {
            SolverStatus::Solved => Some(&self.solver.solution.x[..self.ax.n_u]),
            _ => None,
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Dense `rows × cols` matrix given by `at(i, j)` as CSC, exact zeros left out.
fn csc(rows: usize, cols: usize, at: impl Fn(usize, usize) -> f64) -> CscMatrix<f64> {
    let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
    for j in 0..cols {
        for i in 0..rows {
            let v = at(i, j);
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}
