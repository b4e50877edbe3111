//! The bounds the command is clamped by (seed II.C, last paragraph) and the per-tick
//! viability guard.
//!
//! 1. **Law bounds** (the seed): `lb = max(u_brake_inf, u_lim_v_inf, −a_max)`,
//!    `ub = min(u_brake_sup, u_lim_v_sup, a_max)` with the braking law of table 2 or eq. (12)/(14)
//!    and the velocity-limit law `v(t) = (v0 − v_max)e^{−t/T_v} + v_max`, whose acceleration is
//!    `u_lim_v_sup = (v_max − v)/T_v` (and `u_lim_v_inf = (−v_max − v)/T_v`). The command is
//!    `min(max(u_law, lb), ub)` (if `lb > ub`, `ub` wins).
//! 2. **Viability guard** (ours, docs/saturation.md): the law bounds are continuous-time
//!    arguments evaluated with the MPC's coarse sample time; at the tick `dt` they do not prove
//!    the limits. The guard keeps the state in the set
//!    `V = { |v| ≤ V̄,  x + d(v⁺) ≤ X̄,  x − d(v⁻) ≥ −X̄ }`,
//!    `d(w) = w·(w/(2·a_b) + dt/2)`, `v⁺ = max(v, 0)`, `v⁻ = max(−v, 0)`,
//!    with `a_b = a_max`, `X̄ = x_max(1 − ε)`, `V̄ = v_max(1 − ε)`, `ε = 1e-9` (room for rounding).
//!    `d` is the distance the exactly-integrated double integrator covers while stopping with
//!    `u = clamp(−v/dt, ±a_b)` — the `dt/2` term bounds the last, partial braking tick. From any
//!    state of V, that stop input keeps the state in V (`x + d(v)` does not grow), so the
//!    admissible set `{u ∈ [−a_max, a_max] : next state ∈ V}` is never empty; it is an interval
//!    because, with `w = v + u·dt` and `x' = x + (v + w)·dt/2`, both stop functions are
//!    increasing in `w`. The guard clamps the command into it (closed form below), so every
//!    tick keeps `|x| ≤ x_max`, `|v| ≤ v_max`, `|u| ≤ a_max`.

use crate::braking::{eq14_bounds, table2_bounds, BrakingParams};
use crate::config::{BrakingLaw, DofLimits, OnlineConfig, HEAVE, SURGE, SWAY, YAW};
use crate::platform::DofState;

/// Which bound clamped a command (stored as u8 in `TickInfo`).
#[repr(u8)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Bound {
    /// The law's command was sent unchanged.
    #[default]
    None = 0,
    /// The braking law (table 2 or eq. 14).
    Braking = 1,
    /// The velocity-limit law.
    VelocityLimit = 2,
    /// The actuator performance limit ±a_max.
    Performance = 3,
    /// The per-tick viability guard.
    Viability = 4,
}

/// Relative room kept inside the position and velocity limits for rounding.
pub const GUARD_REL: f64 = 1e-9;

/// Everything that bounds the acceleration of one DOF (units of that DOF).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DofBounds {
    /// Position, velocity, acceleration limits.
    pub limits: DofLimits,
    /// Braking law parameters.
    pub braking: BrakingParams,
    /// Which braking law.
    pub law: BrakingLaw,
    /// T_v of the velocity-limit law (s).
    pub vel_time_constant_s: f64,
}

/// A clamped command and the bound that set it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Saturated {
    /// Acceleration to apply this tick.
    pub acc: f64,
    /// Which bound was active.
    pub bound: Bound,
}

/// Largest velocity `w` after the tick such that the upper stop function stays ≤ `x_lim`:
/// `x + (v + w)dt/2 + d(w⁺) ≤ x_lim`. For `w ≥ 0` it is the root of
/// `w²/(2a_b) + w·dt + c0 = 0`, `c0 = x + v·dt/2 − x_lim`, written without cancellation as
/// `w = −2c0/(dt + √(dt² − 2c0/a_b))`; if `c0 > 0` even `w = 0` is too much and the linear
/// part gives `w = 2(x_lim − x)/dt − v < 0`.
fn upper_w(x: f64, v: f64, x_lim: f64, a_b: f64, dt: f64) -> f64 {
    let c0 = x + 0.5 * v * dt - x_lim;
    if c0 <= 0.0 {
        -2.0 * c0 / (dt + (dt * dt - 2.0 * c0 / a_b).sqrt())
    } else {
        2.0 * (x_lim - x) / dt - v
    }
}

impl DofBounds {
    /// The bounds of one DOF with the braking parameters `braking_time_s`, `decel` and the
    /// velocity-limit time constant `tv_s`, in the units of `limits`.
    pub fn new(
        limits: DofLimits,
        braking_time_s: f64,
        decel: f64,
        tv_s: f64,
        cfg: &OnlineConfig,
    ) -> Self {
        DofBounds {
            limits,
            braking: BrakingParams {
                pos_max: limits.pos_max,
                braking_time_s,
                braking_decel: decel,
                c_v: cfg.mpc.c_v,
                c_u: cfg.mpc.c_u,
            },
            law: cfg.braking_law,
            vel_time_constant_s: tv_s,
        }
    }

    /// The bounds the core clamps cueing axis `axis` (`config::SURGE`..`YAW`) by: its linear
    /// DOF and, for surge and sway, its tilt DOF (pitch, roll).
    pub fn of_axis(cfg: &OnlineConfig, axis: usize) -> (DofBounds, Option<DofBounds>) {
        let c = &cfg.cueing[axis];
        let l = &cfg.limits;
        let lin_limits = match axis {
            SURGE => l.surge,
            SWAY => l.sway,
            HEAVE => l.heave,
            _ => l.yaw,
        };
        let lin = DofBounds::new(
            lin_limits,
            c.braking_time_s,
            c.braking_decel_m_s2,
            c.velocity_time_constant_s,
            cfg,
        );
        let tilt_limits = match axis {
            SURGE => Some(l.pitch),
            SWAY => Some(l.roll),
            _ => None,
        };
        let tilt = tilt_limits.map(|tl| {
            DofBounds::new(
                tl,
                c.tilt_braking_time_s,
                c.tilt_braking_decel_rad_s2,
                c.tilt_rate_time_constant_s,
                cfg,
            )
        });
        debug_assert!(axis <= YAW);
        (lin, tilt)
    }

    /// The seed's law interval `(lb, lb source, ub, ub source)` at state `s` for `u_law`.
    pub fn law_interval(&self, s: DofState, u_law: f64) -> (f64, Bound, f64, Bound) {
        let (b_inf, b_sup) = match self.law {
            BrakingLaw::Table2 => table2_bounds(s.pos, s.vel, u_law, &self.braking),
            BrakingLaw::Eq14 => eq14_bounds(s.pos, s.vel, &self.braking),
        };
        let v_max = self.limits.vel_max;
        let tv = self.vel_time_constant_s;
        let a = self.limits.acc_max;
        let (mut lb, mut lb_src) = (-a, Bound::Performance);
        let (mut ub, mut ub_src) = (a, Bound::Performance);
        for (lo, hi, src) in [
            (b_inf, b_sup, Bound::Braking),
            (
                (-v_max - s.vel) / tv,
                (v_max - s.vel) / tv,
                Bound::VelocityLimit,
            ),
        ] {
            if lo > lb {
                (lb, lb_src) = (lo, src);
            }
            if hi < ub {
                (ub, ub_src) = (hi, src);
            }
        }
        (lb, lb_src, ub, ub_src)
    }

    /// The viability guard's admissible interval `[lo, hi]` of accelerations for this tick
    /// (within ±a_max). Empty (`lo > hi`) only if `s` is outside V (by rounding).
    pub fn viable_interval(&self, s: DofState, dt_s: f64) -> (f64, f64) {
        let l = &self.limits;
        let x_lim = l.pos_max * (1.0 - GUARD_REL);
        let v_lim = l.vel_max * (1.0 - GUARD_REL);
        let a_b = l.acc_max;
        let w_hi = upper_w(s.pos, s.vel, x_lim, a_b, dt_s).min(v_lim);
        let w_lo = (-upper_w(-s.pos, -s.vel, x_lim, a_b, dt_s)).max(-v_lim);
        let lo = ((w_lo - s.vel) / dt_s).max(-a_b);
        let hi = ((w_hi - s.vel) / dt_s).min(a_b);
        (lo, hi)
    }

    /// The fastest stop within limits: `clamp(−v/dt, ±a_max)` (keeps V invariant).
    pub fn stop_command(&self, s: DofState, dt_s: f64) -> f64 {
        let a = self.limits.acc_max;
        (-s.vel / dt_s).clamp(-a, a)
    }

    /// Whether `s` is in the viability set V (with the guard's limits scaled by `1 + tol`).
    pub fn is_viable(&self, s: DofState, dt_s: f64, tol: f64) -> bool {
        let l = &self.limits;
        let x_lim = l.pos_max * (1.0 - GUARD_REL) * (1.0 + tol);
        let v_lim = l.vel_max * (1.0 - GUARD_REL) * (1.0 + tol);
        let d = |w: f64| w * (w / (2.0 * l.acc_max) + 0.5 * dt_s);
        s.vel.abs() <= v_lim
            && s.pos + d(s.vel.max(0.0)) <= x_lim
            && s.pos - d((-s.vel).max(0.0)) >= -x_lim
    }

    /// Clamp `u_law` by the law bounds, then by the viability guard. A non-finite `u_law` is
    /// taken as 0 (then clamped like any command). Allocation-free.
    pub fn saturate(&self, s: DofState, u_law: f64, dt_s: f64) -> Saturated {
        let u_law = if u_law.is_finite() { u_law } else { 0.0 };
        let (lb, lb_src, ub, ub_src) = self.law_interval(s, u_law);
        let (mut acc, mut bound) = (u_law, Bound::None);
        if acc < lb {
            (acc, bound) = (lb, lb_src);
        }
        if acc > ub {
            (acc, bound) = (ub, ub_src);
        }
        self.guard(s, acc, bound, dt_s)
    }

    /// The viability guard alone: clamp `acc` (set by `bound`) into [`Self::viable_interval`];
    /// if that is empty (the state left V by rounding) the stop command. Allocation-free.
    pub fn guard(&self, s: DofState, acc: f64, bound: Bound, dt_s: f64) -> Saturated {
        let (lo, hi) = self.viable_interval(s, dt_s);
        if lo
            .partial_cmp(&hi)
            .is_none_or(|o| o == std::cmp::Ordering::Greater)
        {
            return Saturated {
                acc: self.stop_command(s, dt_s),
                bound: Bound::Viability,
            };
        }
        let (mut acc, mut bound) = (acc, bound);
        if !acc.is_finite() {
            (acc, bound) = (0.0, Bound::Viability);
        }
        if acc < lo {
            (acc, bound) = (lo, Bound::Viability);
        }
        if acc > hi {
            (acc, bound) = (hi, Bound::Viability);
        }
        Saturated { acc, bound }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn bounds(law: BrakingLaw, c_v: f64, c_u: f64) -> DofBounds {
        DofBounds {
            limits: DofLimits {
                pos_max: 2.6,
                vel_max: 100.0,
                acc_max: 100.0,
            },
            braking: BrakingParams {
                pos_max: 2.6,
                braking_time_s: 2.5,
                braking_decel: 0.2,
                c_v,
                c_u,
            },
            law,
            vel_time_constant_s: 0.3,
        }
    }

    /// The seed's Fig. 2: x0 = 0, v0 = 0, the law asks u = 2 m/s² for ever; returns the
    /// largest position, the final position and how often each bound was active. Without
    /// `guard`, only the seed's law bounds clamp (the law's own behaviour).
    fn fig2(b: &DofBounds, dt: f64, secs: f64, guard: bool) -> (f64, f64, [usize; 5]) {
        let mut s = DofState::default();
        let (mut max_x, mut hits) = (f64::NEG_INFINITY, [0; 5]);
        for _ in 0..(secs / dt) as usize {
            let c = if guard {
                b.saturate(s, 2.0, dt)
            } else {
                let (lb, _, ub, src) = b.law_interval(s, 2.0);
                let acc = 2.0f64.max(lb).min(ub);
                let bound = if acc < 2.0 { src } else { Bound::None };
                Saturated { acc, bound }
            };
            hits[c.bound as usize] += 1;
            s.step(c.acc, dt);
            max_x = max_x.max(s.pos);
        }
        (max_x, s.pos, hits)
    }

    #[test]
    fn fig2_eq14_reaches_the_limit_without_overshoot_when_xi_at_least_one() {
        for c_u in [0.45, 0.5] {
            let b = bounds(BrakingLaw::Eq14, 1.0, c_u); // c_v²/(2c_u) = 1.11, 1.0
            let (max_x, end, hits) = fig2(&b, 1e-3, 40.0, false);
            assert!(max_x <= 2.6, "overshoot {max_x}");
            assert!(end > 2.6 - 1e-3, "limit not reached: {end}");
            assert!(hits[Bound::Braking as usize] > 0);
            let (max_x, end_g, _) = fig2(&b, 1e-3, 40.0, true);
            assert!(max_x <= 2.6 && (end_g - end).abs() < 1e-6);
        }
    }

    #[test]
    fn fig2_eq14_with_xi_below_one_overshoots_and_the_guard_stops_it() {
        let b = bounds(BrakingLaw::Eq14, 0.5, 0.45); // ξ = 0.53
        let (max_x, _, _) = fig2(&b, 1e-3, 40.0, false);
        assert!(max_x > 2.6 + 1e-3, "the law alone overshoots: {max_x}");
        let (max_x, _, hits) = fig2(&b, 1e-3, 40.0, true);
        assert!(max_x <= 2.6);
        assert!(hits[Bound::Viability as usize] > 0);
    }

    #[test]
    fn fig2_table2_reaches_the_limit_without_overshoot() {
        let b = bounds(BrakingLaw::Table2, 1.0, 0.45);
        let (max_x, end, hits) = fig2(&b, 1e-3, 60.0, false);
        assert!(max_x <= 2.6, "overshoot {max_x}");
        assert!(end > 2.5, "did not approach the limit: {end}");
        assert!(hits[Bound::Braking as usize] > 0);
    }

    #[test]
    fn velocity_limit_law_approaches_v_max_from_below() {
        let mut b = bounds(BrakingLaw::Eq14, 1.0, 0.45);
        b.limits.pos_max = 1e6;
        b.braking.pos_max = 1e6;
        b.limits.vel_max = 1.5;
        let mut s = DofState::default();
        let dt = 1e-3;
        for k in 0..3000 {
            let c = b.saturate(s, 50.0, dt);
            if k > 10 {
                assert_eq!(c.bound, Bound::VelocityLimit);
                assert!((c.acc - (1.5 - s.vel) / 0.3).abs() < 1e-12);
            }
            s.step(c.acc, dt);
            assert!(s.vel < 1.5);
        }
        assert!(s.vel > 1.5 - 1e-3, "v(3 s) = {}", s.vel);
    }

    fn arb_bounds() -> impl Strategy<Value = DofBounds> {
        (
            (0.01f64..5.0, 0.01f64..3.0, 0.01f64..20.0),
            (0.05f64..3.0, 0.01f64..5.0, 0.01f64..2.0),
            any::<bool>(),
        )
            .prop_map(|((x, v, a), (t, thd, tv), eq14)| DofBounds {
                limits: DofLimits {
                    pos_max: x,
                    vel_max: v,
                    acc_max: a,
                },
                braking: BrakingParams {
                    pos_max: x,
                    braking_time_s: t,
                    braking_decel: thd,
                    c_v: 1.0,
                    c_u: 0.45,
                },
                law: if eq14 {
                    BrakingLaw::Eq14
                } else {
                    BrakingLaw::Table2
                },
                vel_time_constant_s: tv,
            })
    }

    fn arb_u() -> impl Strategy<Value = f64> {
        prop_oneof![
            -30.0f64..30.0,
            -1e12f64..1e12,
            Just(f64::NAN),
            Just(f64::INFINITY),
            Just(f64::NEG_INFINITY),
            Just(f64::MAX),
            Just(-f64::MAX),
        ]
    }

    fn within(b: &DofBounds, s: DofState, u: f64) -> bool {
        let l = &b.limits;
        s.pos.is_finite()
            && s.vel.is_finite()
            && u.is_finite()
            && s.pos.abs() <= l.pos_max
            && s.vel.abs() <= l.vel_max
            && u.abs() <= l.acc_max
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 256,
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x6d63_615f_7361_7475),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        /// Any law, any sequence, from neutral: every tick inside every limit and in V.
        #[test]
        fn every_tick_stays_inside_the_limits(
            b in arb_bounds(),
            dt in prop_oneof![Just(1e-3), 1e-4f64..0.1],
            us in proptest::collection::vec(arb_u(), 1..400),
        ) {
            let mut s = DofState::default();
            for u in us {
                let c = b.saturate(s, u, dt);
                prop_assert!(within(&b, s, c.acc), "state {s:?} acc {}", c.acc);
                s.step(c.acc, dt);
                prop_assert!(within(&b, s, 0.0), "after: {s:?}");
                prop_assert!(b.is_viable(s, dt, 1e-9), "left V: {s:?}");
            }
        }

        /// From any state of V, the admissible interval is non-empty, contains the stop
        /// command, and every command in it keeps the state in V.
        #[test]
        fn viability_set_is_invariant(
            b in arb_bounds(),
            dt in 1e-4f64..0.1,
            fx in -1.0f64..1.0,
            fv in -1.0f64..1.0,
            pick in 0.0f64..1.0,
        ) {
            let s = DofState { pos: fx * b.limits.pos_max, vel: fv * b.limits.vel_max };
            prop_assume!(b.is_viable(s, dt, 0.0));
            let (lo, hi) = b.viable_interval(s, dt);
            prop_assert!(lo <= hi, "empty interval at {s:?}: [{lo}, {hi}]");
            let stop = b.stop_command(s, dt);
            let slack = 1e-9 * (1.0 + stop.abs());
            prop_assert!(lo - slack <= stop && stop <= hi + slack, "{stop} not in [{lo}, {hi}]");
            for u in [lo, hi, lo + pick * (hi - lo), stop] {
                let n = s.next(u, dt);
                prop_assert!(b.is_viable(n, dt, 1e-9), "u = {u} from {s:?} left V: {n:?}");
            }
        }
    }
}
