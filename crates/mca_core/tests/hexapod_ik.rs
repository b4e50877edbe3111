//! Hexapod inverse kinematics against an independent construction, symmetry, and the
//! Jacobian against finite differences.

#![allow(clippy::needless_range_loop)] // actuator index i runs over several arrays at once

mod hexapod_fixture;

use hexapod_fixture::{driving_hexapod, symmetric_joints, Rng};
use mca_core::kinematics::{Actuators, Hexapod};

type M4 = [[f64; 4]; 4];

fn mat_mul(a: &M4, b: &M4) -> M4 {
    let mut c = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            c[i][j] = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

/// Homogeneous transform `Trans(p)·Rz(yaw)·Ry(pitch)·Rx(roll)` built from the elementary
/// matrices, then joint-to-joint distances: the construction the closed form must match.
fn lengths_by_transform(
    base: &[[f64; 3]; 6],
    plat: &[[f64; 3]; 6],
    h: f64,
    q: &[f64; 6],
) -> [f64; 6] {
    let (r, p, y) = (q[3], q[4], q[5]);
    let rx = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, r.cos(), -r.sin(), 0.0],
        [0.0, r.sin(), r.cos(), 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let ry = [
        [p.cos(), 0.0, p.sin(), 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [-p.sin(), 0.0, p.cos(), 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let rz = [
        [y.cos(), -y.sin(), 0.0, 0.0],
        [y.sin(), y.cos(), 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let t = [
        [1.0, 0.0, 0.0, q[0]],
        [0.0, 1.0, 0.0, q[1]],
        [0.0, 0.0, 1.0, h + q[2]],
        [0.0, 0.0, 0.0, 1.0],
    ];
    let m = mat_mul(&t, &mat_mul(&rz, &mat_mul(&ry, &rx)));
    std::array::from_fn(|i| {
        let b = [plat[i][0], plat[i][1], plat[i][2], 1.0];
        let w: [f64; 3] = std::array::from_fn(|k| (0..4).map(|c| m[k][c] * b[c]).sum());
        let d: [f64; 3] = std::array::from_fn(|k| w[k] - base[i][k]);
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    })
}

fn random_pose(rng: &mut Rng) -> [f64; 6] {
    let half = [0.3, 0.3, 0.2, 0.35, 0.35, 0.5];
    std::array::from_fn(|j| rng.symmetric(half[j]))
}

#[test]
fn lengths_match_the_homogeneous_transform() {
    // An irregular geometry (joints off the plane, no symmetry) so that nothing cancels.
    let base = [
        [1.0, 0.2, 0.05],
        [0.3, 1.1, -0.02],
        [-0.6, 0.8, 0.0],
        [-0.9, -0.4, 0.03],
        [-0.2, -1.0, 0.01],
        [0.7, -0.7, -0.04],
    ];
    let plat = [
        [0.5, 0.3, -0.05],
        [0.1, 0.6, 0.02],
        [-0.4, 0.4, 0.0],
        [-0.5, -0.2, -0.03],
        [0.0, -0.6, 0.04],
        [0.45, -0.35, 0.01],
    ];
    let hex = Hexapod::new(base, plat, 0.95, [false; 2]).expect("valid");
    let mut rng = Rng(7);
    let mut out = Actuators::default();
    for _ in 0..10_000 {
        let q = random_pose(&mut rng);
        hex.solve(&q, &[0.0; 6], &mut out);
        let want = lengths_by_transform(&base, &plat, 0.95, &q);
        for i in 0..6 {
            assert!(
                (out.length_m[i] - want[i]).abs() < 1e-12,
                "pose {q:?} actuator {i}"
            );
        }
    }
}

#[test]
fn neutral_pose_of_a_symmetric_hexapod_has_equal_lengths() {
    for (rb, gb, rp, gp, h) in [(1.1, 10.0, 0.7, 10.0, 1.0), (0.8, 5.0, 0.5, 20.0, 0.6)] {
        let (base, plat) = symmetric_joints(rb, gb, rp, gp);
        let hex = Hexapod::new(base, plat, h, [false; 2]).expect("valid");
        let mut out = Actuators::default();
        hex.solve(&[0.0; 6], &[0.0; 6], &mut out);
        for l in out.length_m {
            assert!((l - out.length_m[0]).abs() < 1e-12, "{:?}", out.length_m);
        }
        // A pure heave keeps them equal, a pure surge does not.
        hex.solve(&[0.0, 0.0, 0.1, 0.0, 0.0, 0.0], &[0.0; 6], &mut out);
        assert!(out
            .length_m
            .iter()
            .all(|l| (l - out.length_m[0]).abs() < 1e-12));
        hex.solve(&[0.1, 0.0, 0.0, 0.0, 0.0, 0.0], &[0.0; 6], &mut out);
        assert!(out
            .length_m
            .iter()
            .any(|l| (l - out.length_m[0]).abs() > 1e-3));
    }
}

#[test]
fn rates_match_finite_differences_of_lengths() {
    for rails in [false, true] {
        let hex = driving_hexapod(rails);
        let mut rng = Rng(11);
        let (mut out, mut plus, mut minus) = (
            Actuators::default(),
            Actuators::default(),
            Actuators::default(),
        );
        let mut jac = [[0.0; 6]; 6];
        for _ in 0..5_000 {
            let q = random_pose(&mut rng);
            let rate: [f64; 6] = std::array::from_fn(|_| rng.symmetric(1.0));
            hex.solve(&q, &rate, &mut out);
            let step = 1e-6;
            let at = |s: f64| -> [f64; 6] { std::array::from_fn(|j| q[j] + s * rate[j]) };
            hex.solve(&at(step), &[0.0; 6], &mut plus);
            hex.solve(&at(-step), &[0.0; 6], &mut minus);
            hex.jacobian(&q, &mut jac);
            for i in 0..6 {
                let fd = (plus.length_m[i] - minus.length_m[i]) / (2.0 * step);
                assert!(
                    (out.rate_m_s[i] - fd).abs() < 1e-7,
                    "rails {rails} pose {q:?} actuator {i}: {} vs {fd}",
                    out.rate_m_s[i]
                );
                let via_j: f64 = (0..6).map(|j| jac[i][j] * rate[j]).sum();
                assert!((via_j - out.rate_m_s[i]).abs() < 1e-12);
                if rails {
                    assert_eq!((jac[i][0], jac[i][1]), (0.0, 0.0));
                }
            }
        }
    }
}

#[test]
fn rails_carry_x_and_y() {
    let on_rails = driving_hexapod(true);
    let alone = driving_hexapod(false);
    let (mut a, mut b) = (Actuators::default(), Actuators::default());
    on_rails.solve(
        &[2.0, -1.5, 0.05, 0.1, -0.05, 0.2],
        &[1.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        &mut a,
    );
    alone.solve(&[0.0, 0.0, 0.05, 0.1, -0.05, 0.2], &[0.0; 6], &mut b);
    assert_eq!(a.length_m, b.length_m);
    assert!(a.rate_m_s.iter().all(|r| r.abs() < 1e-15));
}

#[test]
fn bad_geometry_is_refused_naming_the_field() {
    let (mut base, plat) = symmetric_joints(1.1, 10.0, 0.7, 10.0);
    base[3][1] = f64::NAN;
    let err = Hexapod::new(base, plat, 1.0, [false; 2]).expect_err("NaN");
    assert!(err.to_string().contains("base_joints[3]"), "{err}");
    let (base, _) = symmetric_joints(1.1, 10.0, 0.7, 10.0);
    let err = Hexapod::new(base, base, 0.0, [false; 2]).expect_err("zero length");
    assert!(err.to_string().contains("actuator 1"), "{err}");
}
