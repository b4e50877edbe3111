//! The workspace proof against seeded random samples: the largest proven box holds no
//! violation in 10⁶ poses and rates; a slightly larger one is not proven, and boxes past the
//! strokes are refused with a real counterexample.

mod hexapod_fixture;

use hexapod_fixture::{driving_hexapod, example_shape, Rng, LIMITS};
use mca_core::kinematics::workspace::{largest_box, prove, prove_lengths, DofBox, Verdict};
use mca_core::kinematics::{Actuators, Hexapod};

const SAMPLES: usize = 1_000_000;

/// Violations among `SAMPLES` seeded poses and rates inside `bx` (faces over-sampled).
fn violations(hex: &Hexapod, bx: &DofBox, seed: u64) -> (usize, f64, f64, f64) {
    let mut rng = Rng(seed);
    let mut out = Actuators::default();
    let (mut bad, mut l_min, mut l_max, mut v_max) = (0, f64::INFINITY, 0.0f64, 0.0f64);
    for _ in 0..SAMPLES {
        let pose: [f64; 6] = std::array::from_fn(|j| rng.symmetric(bx.pose[j]));
        let rate: [f64; 6] = std::array::from_fn(|j| rng.symmetric(bx.rate[j]));
        hex.solve(&pose, &rate, &mut out);
        for i in 0..6 {
            let (l, v) = (out.length_m[i], out.rate_m_s[i].abs());
            l_min = l_min.min(l);
            l_max = l_max.max(l);
            v_max = v_max.max(v);
            if !(LIMITS.length_min_m..=LIMITS.length_max_m).contains(&l) || v > LIMITS.velocity_m_s
            {
                bad += 1;
            }
        }
    }
    (bad, l_min, l_max, v_max)
}

fn scaled(bx: &DofBox, pose_scale: f64, rate_scale: f64) -> DofBox {
    DofBox {
        pose: bx.pose.map(|h| h * pose_scale),
        rate: bx.rate.map(|h| h * rate_scale),
    }
}

#[test]
fn the_largest_proven_box_holds_no_violation_in_a_million_samples() {
    for (rails, seed) in [(false, 1), (true, 2)] {
        let hex = driving_hexapod(rails);
        let shape = example_shape();
        let derived = largest_box(&hex, &LIMITS, &shape).expect("derivable");
        assert_eq!(
            prove(&hex, &LIMITS, &derived).expect("proof runs"),
            Verdict::Proven
        );
        let (bad, l_min, l_max, v_max) = violations(&hex, &derived, seed);
        assert_eq!(bad, 0, "rails {rails}: {bad} violations in {derived:?}");
        // The box is not needlessly small: samples come close to a limit (the stroke or the
        // speed binds within a few per cent).
        let mut neutral = Actuators::default();
        hex.solve(&[0.0; 6], &[0.0; 6], &mut neutral);
        let l0 = neutral.length_m[0];
        let use_of_stroke = ((LIMITS.length_max_m - l_max) / (LIMITS.length_max_m - l0))
            .min((l_min - LIMITS.length_min_m) / (l0 - LIMITS.length_min_m));
        assert!(
            use_of_stroke < 0.05,
            "rails {rails}: stroke slack {use_of_stroke}"
        );
        assert!(
            v_max > 0.8 * LIMITS.velocity_m_s,
            "rails {rails}: speed {v_max}"
        );
        if rails {
            assert_eq!(
                &derived.pose[..2],
                &shape.pose[..2],
                "rails keep their limits"
            );
        }
    }
}

#[test]
fn a_box_past_the_strokes_is_refused_with_a_real_counterexample() {
    let hex = driving_hexapod(false);
    let derived = largest_box(&hex, &LIMITS, &example_shape()).expect("derivable");
    assert_ne!(
        prove_lengths(&hex, &LIMITS, &scaled(&derived, 1.01, 1.0).pose),
        Verdict::Proven
    );
    let Verdict::Violated(w) = prove(&hex, &LIMITS, &scaled(&derived, 1.3, 1.0)).expect("runs")
    else {
        panic!("a box 30 % too large must have a counterexample");
    };
    let mut out = Actuators::default();
    hex.solve(&w.pose, &[0.0; 6], &mut out);
    let l = out.length_m[w.actuator];
    assert!(
        !(LIMITS.length_min_m..=LIMITS.length_max_m).contains(&l),
        "{w:?}: {l}"
    );
    assert!((l - w.value).abs() < 1e-12);
    let bx = scaled(&derived, 1.3, 1.0);
    assert!(
        (0..6).all(|j| w.pose[j].abs() <= bx.pose[j] + 1e-12),
        "witness inside the box"
    );
    // Too fast: the rates alone 20 % over the derived ones.
    let Verdict::Violated(w) = prove(&hex, &LIMITS, &scaled(&derived, 1.0, 1.2)).expect("runs")
    else {
        panic!("rates 20 % too fast must have a counterexample");
    };
    hex.solve(&w.pose, &w.rate, &mut out);
    assert!(
        out.rate_m_s[w.actuator].abs() > LIMITS.velocity_m_s,
        "{w:?}"
    );
}
