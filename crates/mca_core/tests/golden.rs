//! The golden files of `tests/golden/` (written by `tools/regen_golden.py`, Python) load in
//! Rust and give the values the golden README documents.

use std::path::PathBuf;

use mca_core::table::Table;

fn golden(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/golden")
        .join(name)
}

#[test]
fn toy_table_loads_with_the_documented_structure() {
    let table = Table::load(&golden("toy.mcat")).expect("toy.mcat loads");
    assert_eq!(table.format_minor, 1);
    assert!(table.producer.starts_with("mca "), "{}", table.producer);
    assert_eq!(table.config_hash_hex().len(), 64);
    assert!(table.config.is_object());
    assert_eq!(table.axes.len(), 1);
    let ax = table.axis("yaw").expect("axis yaw");
    assert_eq!(
        (
            ax.model.name(),
            ax.tracked.name(),
            ax.tilt.map(|t| t.name())
        ),
        ("1dof", "rate", None)
    );
    assert_eq!((ax.n_theta, ax.n_u, ax.n_z), (1, 1, 1));
    assert_eq!((ax.n_regions(), ax.n_nodes(), ax.n_leaves()), (3, 2, 3));
    assert_eq!((ax.tree_depth, ax.max_tests), (2, 4));
    assert_eq!((ax.theta_min[0], ax.theta_max[0]), (-3.0, 3.0));
    assert_eq!(ax.region_active_set(0), &[] as &[u32]);
    assert_eq!(ax.region_active_set(1), &[0]);
    assert_eq!(ax.region_active_set(2), &[1]);
    let qp = ax.mpqp();
    assert_eq!(
        (qp.h, qp.f_theta, qp.f),
        (&[1.0][..], &[-1.0][..], &[0.0][..])
    );
    assert_eq!(
        (qp.a, qp.b, qp.s),
        (
            &[1.0, -1.0, -1.0][..],
            &[1.0, 1.0, 1.5][..],
            &[0.0, 0.0, -1.0][..]
        )
    );
}

#[test]
fn toy_table_gives_the_exact_law_and_the_fallback() {
    let table = Table::load(&golden("toy.mcat")).expect("toy.mcat loads");
    let ax = table.axis("yaw").expect("axis yaw");
    let mut u = [0.0];
    // Every θ = k/100 of the box, plus the region boundaries exactly.
    let mut thetas: Vec<f64> = (-300..=300).map(|k| f64::from(k) / 100.0).collect();
    thetas.extend([-1.0, 1.0, 2.5, f64::from_bits(2.5f64.to_bits() + 1)]);
    for theta in thetas {
        let loc = ax.evaluate_into(&[theta], &mut u);
        assert!(loc.tests <= ax.max_tests);
        let expected_region = if theta <= -1.0 {
            2
        } else if theta <= 1.0 {
            0
        } else {
            1
        };
        assert_eq!(loc.region, expected_region, "theta {theta}");
        // u = clamp(θ, −1, 1) exactly where feasible; (2.5, 3] is infeasible: region 1's
        // law (u = 1) is the fallback.
        assert_eq!(u[0], theta.clamp(-1.0, 1.0), "theta {theta}");
        assert_eq!(loc.inside, theta <= 2.5 + 1e-9, "theta {theta}");
        let seq = ax.locate_sequential(&[theta]);
        assert_eq!(seq.inside, loc.inside);
    }
}

/// The exact solution of a QP in one variable, `min ½hz² + qz  s.t.  a_i z ≤ r_i`:
/// `Some(clamp(−q/h, lower, upper))`, or `None` when infeasible (with a margin `tol`).
fn solve_scalar_qp(h: f64, q: f64, a: &[f64], r: &[f64], tol: f64) -> Option<f64> {
    let (mut lower, mut upper) = (f64::NEG_INFINITY, f64::INFINITY);
    for (&ai, &ri) in a.iter().zip(r) {
        if ai > 0.0 {
            upper = upper.min(ri / ai);
        } else if ai < 0.0 {
            lower = lower.max(ri / ai);
        } else if ri < -tol {
            return None;
        }
    }
    (lower <= upper + tol).then(|| (-q / h).clamp(lower, upper.max(lower)))
}

#[test]
fn heave_small_law_equals_the_exact_qp_solution() {
    let table = Table::load(&golden("heave_small.mcat")).expect("heave_small.mcat loads");
    assert_eq!(table.axes.len(), 1);
    let ax = table.axis("heave").expect("axis heave");
    assert_eq!(
        (ax.model.name(), ax.tracked.name()),
        ("1dof", "specific_force")
    );
    assert_eq!((ax.mpc.horizon, ax.mpc.control_horizon), (3, 1)); // small.toml
    assert_eq!(ax.mpc.parameter_names, ["pos_m", "vel_m_s", "ref_m_s2"]);
    assert_eq!((ax.n_theta, ax.n_u, ax.n_z), (3, 1, 1));
    assert_eq!(
        (ax.theta_min.as_slice(), ax.theta_max.as_slice()),
        (&[-0.25, -0.5, -4.0][..], &[0.25, 0.5, 4.0][..])
    );
    assert!(ax.n_regions() > 1);
    // n_z = 1: the mp-QP min ½Hz² + (Fθ+f)z s.t. Az ≤ b + Sθ is solved exactly by a clamp,
    // independently of the builder. Compare at seeded points away from the feasibility
    // boundary (where the tolerance of the table's membership test decides).
    let qp = ax.mpqp();
    let q_rows = qp.n_constraints;
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut unit = move || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let (mut feasible, mut infeasible) = (0, 0);
    let mut u = [0.0];
    for _ in 0..5000 {
        let theta: Vec<f64> = (0..3)
            .map(|i| ax.theta_min[i] + (ax.theta_max[i] - ax.theta_min[i]) * unit())
            .collect();
        let dot = |row: &[f64]| row.iter().zip(&theta).map(|(a, t)| a * t).sum::<f64>();
        let q = qp.f[0] + dot(qp.f_theta);
        let r: Vec<f64> = (0..q_rows)
            .map(|i| qp.b[i] + dot(&qp.s[3 * i..3 * i + 3]))
            .collect();
        let strict = solve_scalar_qp(qp.h[0], q, qp.a, &r, -1e-6);
        let loose = solve_scalar_qp(qp.h[0], q, qp.a, &r, 1e-6);
        let loc = ax.evaluate_into(&theta, &mut u);
        assert!(loc.tests <= ax.max_tests);
        match (strict, loose) {
            (Some(z), _) => {
                feasible += 1;
                assert!(loc.inside, "theta {theta:?} is feasible");
                assert!(
                    (u[0] - z).abs() <= 1e-7,
                    "theta {theta:?}: law {} vs QP {z}",
                    u[0]
                );
            }
            (None, None) => {
                infeasible += 1;
                assert!(!loc.inside, "theta {theta:?} is infeasible");
                assert!(u[0].is_finite());
            }
            (None, Some(_)) => {} // within 1e-6 of the feasibility boundary
        }
    }
    assert!(
        feasible > 1000 && infeasible > 10,
        "{feasible} feasible, {infeasible} infeasible"
    );
}
