//! The park budgets and a park of a 2-DOF axis through the real saturation: below the
//! perception targets whenever the park time allows, inside the limits always.

use super::*;
use crate::saturation::{Bound, DofBounds};

const DT: f64 = 1e-3;
const G: f64 = 9.80665;
/// The targets the budgets stay below (issue: 0.3 m/s², 3 °/s).
const SF_TARGET_M_S2: f64 = 0.3;
const RATE_TARGET_RAD_S: f64 = 3.0 * std::f64::consts::PI / 180.0;

/// The default config's surge bounds (linear, tilt): the ±2.6 m rail with its pitch.
fn surge_bounds() -> (DofBounds, DofBounds) {
    let json: serde_json::Value = serde_json::from_str(crate::test_tables::CONFIG).unwrap();
    let cfg = crate::config::OnlineConfig::from_json(&json).unwrap();
    let (lin, tilt) = DofBounds::of_axis(&cfg, crate::config::SURGE);
    (lin, tilt.unwrap())
}

fn rail() -> DofLimits {
    surge_bounds().0.limits
}

fn tilt() -> DofLimits {
    surge_bounds().1.limits
}

/// Park one 2-DOF axis (model tilt: felt force `a + g·sin θ`) from `lin`, `tilt0` through
/// the saturation; returns (max |felt force|, max |tilt rate|, ticks to neutral or None,
/// whether the plan keeps the perception budgets: not raised, and tilt-coordinated).
fn park(lin0: DofState, tilt0: DofState, park_time_s: f64) -> (f64, f64, Option<usize>, bool) {
    let (lb, tb) = surge_bounds();
    let mut lp = fit_budget(lin0, &lb.limits, DofKind::Linear, park_time_s);
    let tp = fit_budget(tilt0, &tb.limits, DofKind::Rotation, park_time_s);
    lp.coordinate(lin0, &lb, &tilt_park(tilt0, &tb, tp), G, park_time_s);
    park_with(lp, tp, lin0, tilt0, park_time_s)
}

fn tilt_park(state: DofState, bounds: &DofBounds, plan: ParkPlan) -> TiltPark<'_> {
    TiltPark {
        state,
        bounds,
        plan,
    }
}

/// [`park`] with the plans given.
fn park_with(
    lp: ParkPlan,
    tp: ParkPlan,
    lin0: DofState,
    tilt0: DofState,
    park_time_s: f64,
) -> (f64, f64, Option<usize>, bool) {
    let (lb, tb) = surge_bounds();
    let coordinated = lp.acc == PARK_ACC_M_S2 && lp.felt_level_m_s2 == 0.0;
    let masked = lp.mask_tilt_rad > 0.0 && lp.felt_level_m_s2 == PARK_ACC_M_S2;
    let gentle = (coordinated || masked) && tp.vel == PERCEIVED_RATE_RAD_S;
    let (mut lin, mut th) = (lin0, tilt0);
    let (mut felt, mut rate) = (0.0f64, 0.0f64);
    let n = (park_time_s / DT) as usize;
    for k in 0..n {
        let (law, tilt_law) = lp.laws(&tp, lin, th, G);
        let a = if lp.guarded {
            lb.guard(lin, law, Bound::None, DT).acc
        } else {
            lb.saturate(lin, law, DT).acc
        };
        let u = tb.saturate(th, tilt_law, DT).acc;
        felt = felt.max((a + G * th.pos.sin()).abs());
        lin.step(a, DT);
        th.step(u, DT);
        rate = rate.max(th.vel.abs());
        for (s, l) in [(lin, lb.limits), (th, tb.limits)] {
            assert!(
                s.pos.abs() <= l.pos_max && s.vel.abs() <= l.vel_max,
                "{s:?}"
            );
        }
        let neutral = |s: DofState, l: DofLimits| {
            s.pos.abs() <= 1e-3 * l.pos_max && s.vel.abs() <= 1e-3 * l.vel_max
        };
        if neutral(lin, lb.limits) && neutral(th, tb.limits) {
            return (felt, rate, Some(k + 1), gentle);
        }
    }
    (felt, rate, None, gentle)
}

#[test]
fn the_perception_budget_is_kept_when_the_park_time_allows_it() {
    let s = DofState { pos: 2.0, vel: 0.0 };
    let p = fit_budget(s, &rail(), DofKind::Linear, 12.0);
    assert_eq!((p.acc, p.vel), (PARK_ACC_M_S2, 1.5));
    let t = DofState { pos: 0.1, vel: 0.0 };
    let p = fit_budget(t, &tilt(), DofKind::Rotation, 12.0);
    assert_eq!(p.vel, PERCEIVED_RATE_RAD_S);
    // Too short a park time: the budget grows just enough, never beyond the limits.
    let p = fit_budget(s, &rail(), DofKind::Linear, 4.0);
    assert!(p.acc > PARK_ACC_M_S2 && p.acc <= 2.5, "{p:?}");
    assert!(return_time_s(s, p.acc, p.vel) <= PARK_TIME_SHARE * 4.0 + 1e-9);
    let far = DofState {
        pos: 2.6,
        vel: -1.5,
    };
    let p = fit_budget(far, &rail(), DofKind::Linear, 0.5);
    assert_eq!(
        (p.acc, p.vel),
        (2.5, 1.5),
        "capped at half the acceleration limit"
    );
    // Moving outwards: the stop fits in the room left before the limit.
    let out = DofState { pos: 2.0, vel: 1.0 };
    let room = 0.95 * 2.6 - 2.0;
    assert!((stop_in_room(out, &rail()) - 1.0 / (2.0 * room)).abs() < 1e-9);
    let fast = DofState { pos: 2.5, vel: 1.5 };
    assert_eq!(
        stop_in_room(fast, &rail()),
        0.9 * 5.0,
        "at most 90 % of the limit"
    );
    let back = DofState {
        pos: 2.0,
        vel: -1.0,
    };
    assert_eq!(stop_in_room(back, &rail()), 0.0);
}

#[test]
fn return_time_matches_a_simulated_field() {
    for (x, v) in [(2.0, 0.0), (-1.0, 0.8), (0.3, -1.2)] {
        let s0 = DofState { pos: x, vel: v };
        let p = ParkPlan {
            acc: 0.25,
            vel: 1.5,
            omega: 1e3, // no linear tail: the estimate covers the √ field and the stop
            felt_level_m_s2: f64::INFINITY,
            ..ParkPlan::default()
        };
        let mut s = s0;
        let mut t = 0.0;
        while (s.pos.abs() > 1e-2 || s.vel.abs() > 1e-2) && t < 100.0 {
            s.step(p.field(s), DT);
            t += DT;
        }
        let est = return_time_s(s0, 0.25, 1.5);
        assert!(
            t <= est * 1.15 + 0.5,
            "x={x} v={v}: {t} s vs estimate {est} s"
        );
    }
}

#[test]
fn park_of_a_tilted_and_displaced_axis_is_below_perception_and_reaches_neutral() {
    // From the end of a manoeuvre: the rail displaced and moving, a small tilt. Where the
    // plan cannot keep the budgets (the park time needs a larger one, or the rail has no room
    // to cancel the tilt's gravity component), only the limits and the return hold.
    let mut strict = 0;
    let mut cases = Vec::new();
    for x in [-2.2, -1.1, 0.0, 0.7, 1.6, 2.2] {
        for v in [-0.8, -0.3, 0.0, 0.4, 0.8] {
            for (th, w) in [(-2.0, 1.5), (0.0, 0.0), (1.0, -2.0), (2.0, 2.0)] {
                cases.push((x, v, f64::to_radians(th), f64::to_radians(w)));
            }
        }
    }
    for (case, &(x, v, th, w)) in cases.iter().enumerate() {
        let lin = DofState { pos: x, vel: v };
        let th = DofState { pos: th, vel: w };
        let (felt, rate, done, gentle) = park(lin, th, 12.0);
        if gentle {
            strict += 1;
            assert!(
                felt <= SF_TARGET_M_S2,
                "case {case} {lin:?} {th:?}: felt {felt}"
            );
        }
        assert!(rate <= RATE_TARGET_RAD_S, "case {case}: tilt rate {rate}");
        assert!(
            done.is_some(),
            "case {case} {lin:?} {th:?}: not at neutral in 12 s"
        );
    }
    // 96 of the 120 before the tilt masked the stop and the guard alone clamped the park
    assert!(
        strict * 20 >= cases.len() * 17,
        "a fair share of the end states keep the budgets: {strict} of {}",
        cases.len()
    );
}

#[test]
fn a_tilt_too_large_to_cancel_is_held_at_the_least_level_the_rail_fits() {
    // A large tilt (the felt force 1.2 m/s²) at rest, the rail at rest on the side the
    // cancellation drives it to: too much for full coordination, not too much for a level.
    let g_sin = 1.2;
    let th = DofState {
        pos: (g_sin / G).asin(),
        vel: 0.0,
    };
    for x in [-1.0, 0.0, 1.0] {
        let lin = DofState { pos: x, vel: 0.0 };
        let (lb, tb) = surge_bounds();
        let mut lp = fit_budget(lin, &lb.limits, DofKind::Linear, 12.0);
        let tp = fit_budget(th, &tb.limits, DofKind::Rotation, 12.0);
        lp.coordinate(lin, &lb, &tilt_park(th, &tb, tp), G, 12.0);
        let level = lp.felt_level_m_s2;
        assert!(level > 0.0 && level < g_sin, "x={x}: level {level}");
        let (felt, rate, done, _) = park(lin, th, 12.0);
        assert!(
            felt <= level + PARK_ACC_M_S2 + 1e-6,
            "x={x}: felt {felt} above the level {level} + the return"
        );
        assert!(
            felt < g_sin,
            "x={x}: felt {felt}: the tilt is partly cancelled"
        );
        assert!(rate <= RATE_TARGET_RAD_S && done.is_some(), "x={x}");
    }
}

#[test]
fn a_tilt_that_brakes_the_rail_keeps_the_perception_budget() {
    // The end of a braking to a stop: the rail far out and still moving outwards, the tilt
    // on the side whose cancellation brakes it. The closed-form estimate (stop, then return)
    // raises the rail's budget; the simulated coordinated return does not need it.
    let lin = DofState {
        pos: 1.5,
        vel: 0.65,
    };
    let th = DofState {
        pos: (0.658 / G).asin(),
        vel: 0.0,
    };
    let (lb, tb) = surge_bounds();
    let raised = fit_budget(lin, &lb.limits, DofKind::Linear, 12.0);
    assert!(raised.acc > PARK_ACC_M_S2, "{raised:?}");
    let tp = fit_budget(th, &tb.limits, DofKind::Rotation, 12.0);
    let mut lp = raised;
    lp.coordinate(lin, &lb, &tilt_park(th, &tb, tp), G, 12.0);
    assert_eq!((lp.acc, lp.felt_level_m_s2), (PARK_ACC_M_S2, 0.0));
    let (felt, rate, done, gentle) = park(lin, th, 12.0);
    assert!(gentle && felt <= SF_TARGET_M_S2, "felt {felt}");
    assert!(rate <= RATE_TARGET_RAD_S);
    assert!(done.is_some_and(|k| k as f64 * DT <= 12.0));
}

#[test]
fn a_rail_far_out_and_moving_outwards_is_masked_by_the_tilt() {
    // The end of a classical washout's launch: the rail far out, still moving outwards
    // fast, no tilt. Its stop within the room left needs more than the perception budget
    // (0.25 m/s²); the tilt leans against the rail's field so that the felt force stays
    // within that budget.
    let lin = DofState {
        pos: -1.18,
        vel: -0.94,
    };
    let th = DofState::default();
    let (lb, tb) = surge_bounds();
    let mut lp = fit_budget(lin, &lb.limits, DofKind::Linear, 12.0);
    assert!(lp.acc > SF_TARGET_M_S2, "{lp:?}");
    let tp = fit_budget(th, &tb.limits, DofKind::Rotation, 12.0);
    lp.coordinate(lin, &lb, &tilt_park(th, &tb, tp), G, 12.0);
    assert!(
        lp.mask_tilt_rad > 0.0 && lp.stop_acc > SF_TARGET_M_S2,
        "{lp:?}"
    );
    assert_eq!(lp.acc, PARK_ACC_M_S2, "the return at the perception budget");
    let (felt, rate, done, gentle) = park_with(lp, tp, lin, th, 12.0);
    assert!(gentle, "{lp:?}");
    assert!(felt <= PARK_ACC_M_S2 + 1e-9, "felt {felt}");
    assert!(rate <= RATE_TARGET_RAD_S, "tilt rate {rate}");
    assert!(done.is_some_and(|k| k as f64 * DT <= 12.0), "{done:?}");
    // The same stop unmasked is felt: the rail's raised budget itself.
    let plain = ParkPlan {
        acc: lp.stop_acc,
        mask_tilt_rad: 0.0,
        felt_level_m_s2: 0.0,
        ..lp
    };
    let (felt, _, done, _) = park_with(plain, tp, lin, th, 12.0);
    assert!(felt > SF_TARGET_M_S2 && done.is_some(), "felt {felt}");
}

#[test]
fn the_masking_lean_follows_the_field_within_its_cap() {
    let lp = ParkPlan {
        acc: PARK_ACC_M_S2,
        vel: 1.5,
        omega: 2.0,
        felt_level_m_s2: PARK_ACC_M_S2,
        mask_tilt_rad: MASK_TILT_RAD,
        stop_acc: 0.8,
        guarded: true,
    };
    // moving away from neutral: the stop at its budget, masked by the lean
    let s = DofState { pos: 0.5, vel: 0.3 };
    let a = lp.field(s);
    assert_eq!(a, -0.8, "the stop budget");
    let lean = lp.tilt_target_rad(s, G);
    assert!(
        (G * lean.sin() + a).abs() < 1e-12,
        "cancels the field: {lean}"
    );
    let fast = DofState { pos: 2.0, vel: 1.4 };
    let hard = ParkPlan {
        stop_acc: 2.0,
        ..lp
    };
    assert!(
        (hard.tilt_target_rad(fast, G) - MASK_TILT_RAD).abs() < 1e-12,
        "capped"
    );
    // moving towards neutral: the return at the perception budget, no lean
    let back = DofState {
        pos: 0.5,
        vel: -0.1,
    };
    assert!(lp.field(back).abs() <= PARK_ACC_M_S2);
    assert_eq!(lp.tilt_target_rad(back, G), 0.0);
    // Felt force: the field plus the tilt's gravity component, clamped to the level.
    for th in [-0.1, 0.0, 0.05, 0.1] {
        let f = lp.coordinated(s, th, G) + G * f64::sin(th);
        assert!(f.abs() <= PARK_ACC_M_S2 + 1e-12, "θ {th}: felt {f}");
    }
    let unmasked = ParkPlan {
        mask_tilt_rad: 0.0,
        ..lp
    };
    assert_eq!(unmasked.tilt_target_rad(fast, G), 0.0);
    assert!(
        unmasked.field(fast).abs() <= PARK_ACC_M_S2,
        "no stop budget unmasked"
    );
}

#[test]
fn a_short_park_time_trades_perception_for_reaching_neutral() {
    let lin = DofState { pos: 2.0, vel: 0.0 };
    let (felt, _, done, gentle) = park(lin, DofState::default(), 3.0);
    assert!(!gentle);
    assert!(done.is_some(), "reaches neutral in the short park time");
    assert!(felt > SF_TARGET_M_S2 && felt <= 2.5 + 1e-9, "{felt}");
}

#[test]
fn the_engage_cap_holds_the_tilt_rate_and_only_brakes_a_faster_one() {
    let w = PERCEIVED_RATE_RAD_S;
    let s = DofState { pos: 0.0, vel: 0.0 };
    assert!((s.next(cap_rate(1e3, s, DT), DT).vel - w).abs() < 1e-12);
    assert_eq!(cap_rate(0.01, s, DT), 0.01);
    let fast = DofState {
        pos: 0.0,
        vel: 2.0 * w,
    };
    assert_eq!(cap_rate(1.0, fast, DT), 0.0, "no faster");
    assert_eq!(cap_rate(-1.0, fast, DT), -1.0, "braking allowed");
}
