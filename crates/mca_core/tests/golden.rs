//! The golden files of `tests/golden/` (written by `tools/regen_golden.py`, Python) load in
//! Rust and give the values the golden README documents.

use std::path::PathBuf;

use mca_core::table::Table;

fn golden(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/golden").join(name)
}

#[test]
fn toy_table_loads_with_the_documented_structure() {
    let table = Table::load(&golden("toy.mcat")).expect("toy.mcat loads");
    assert_eq!(table.format_minor, 0);
    assert!(table.producer.starts_with("mca "), "{}", table.producer);
    assert_eq!(table.config_hash_hex().len(), 64);
    assert!(table.config.is_object());
    assert_eq!(table.axes.len(), 1);
    let ax = table.axis("yaw").expect("axis yaw");
    assert_eq!((ax.model.as_str(), ax.tracked.as_str(), ax.tilt.as_deref()), ("1dof", "rate", None));
    assert_eq!((ax.n_theta, ax.n_u, ax.n_z), (1, 1, 1));
    assert_eq!((ax.n_regions(), ax.n_nodes(), ax.n_leaves()), (3, 2, 3));
    assert_eq!((ax.tree_depth, ax.max_tests), (2, 4));
    assert_eq!((ax.theta_min[0], ax.theta_max[0]), (-3.0, 3.0));
    assert_eq!(ax.region_active_set(0), &[] as &[u32]);
    assert_eq!(ax.region_active_set(1), &[0]);
    assert_eq!(ax.region_active_set(2), &[1]);
    let qp = ax.mpqp();
    assert_eq!((qp.h, qp.f_theta, qp.f), (&[1.0][..], &[-1.0][..], &[0.0][..]));
    assert_eq!((qp.a, qp.b, qp.s), (&[1.0, -1.0, -1.0][..], &[1.0, 1.0, 1.5][..], &[0.0, 0.0, -1.0][..]));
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
