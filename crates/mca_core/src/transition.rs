//! Transitions the driver cannot feel: the park trajectory (operator park and stale-input
//! park) and the tilt-rate cap while engaging.
//!
//! **Park.** At the tick the supervisor enters Parking, each DOF gets a [`ParkPlan`]: an
//! acceleration budget `A` and a speed cap `V` for a velocity field to neutral,
//! `v_des = −sign(x)·min(V, √(2·0.8·A|x|), ω|x|)` tracked with gain `4ω` and clamped to `±A`
//! (the √ branch brakes at `0.8·A`, so the field is trackable with `A`). The budgets start at
//! the perception thresholds — `A = 0.25 m/s²` on the linear DOFs (below the 0.3 m/s²
//! target), `V = 2.7 °/s` on the tilt and yaw DOFs (below the 3 °/s target) — and are raised
//! only as far as needed for the estimated return to fit in 60 % of
//! `supervisor.park_time_s` ([`fit_budget`]); never above half the acceleration limit or
//! the velocity limit. On a 2-DOF axis a rail budget so raised is checked once more by
//! simulating the return with its tilt through the saturation, and lowered to the least
//! that returns in 75 % of `park_time_s` ([`ParkPlan::coordinate`]).
//!
//! On the 2-DOF axes the return is **tilt-coordinated** as far as the rail has room for it
//! ([`ParkPlan::coordinate`]): the rail cancels the part of the tilt's gravity component
//! `g·sin θ` above a felt level `L`: its law is `a = −(g·sin θ − clamp(g·sin θ, −L, L)) +
//! a_ret`, so the specific force felt on the axis,
//! `a + g·sin θ`, is `clamp(g·sin θ, −L, L) + a_ret` (|a_ret| ≤ A) while the tilt comes back
//! at its gentle rate. `L = 0` (full coordination: the felt force is the rail's own return)
//! wherever the rail has the velocity and the travel for it; otherwise `L` is the least level
//! whose cancelled part fits (a tilt returning at rate `V` through `Δθ` needs `g·Δθ²/(2V)`
//! of rail velocity and `g·Δθ³/(3V²)` of travel), so the felt force is held at `L` until the
//! tilt is below it instead of fading from what the cue left.
//!
//! **Engage.** While the reference ramps in, the tilt rate is capped at the same 2.7 °/s, so
//! the tilt coordination does not rotate the driver perceptibly on the way in.
//!
//! Every output here is a *law* command: the caller clamps it with the saturation and the
//! viability guard as always, so the limits hold on every tick whatever these laws ask.

use crate::config::DofLimits;
use crate::platform::DofState;
use crate::saturation::{Bound, DofBounds};

/// Linear acceleration budget of a park (m/s²): below the 0.3 m/s² perception target.
pub const PARK_ACC_M_S2: f64 = 0.25;
/// Tilt and yaw rate cap of a park and of the engage (rad/s): 2.7 °/s, below 3 °/s.
pub const PERCEIVED_RATE_RAD_S: f64 = 2.7 * std::f64::consts::PI / 180.0;
/// The estimated return must fit in this share of `park_time_s` (the rest: the field's
/// exponential tail to the neutral tolerance).
pub const PARK_TIME_SHARE: f64 = 0.6;
/// The field brakes at this share of the budget (the rest is the tracking margin).
pub const BRAKE_SHARE: f64 = 0.8;
/// The linear part of the field has the rate ω = `PARK_OMEGA_TIMES / park_time_s`.
pub const PARK_OMEGA_TIMES: f64 = 24.0;
/// Budgets never exceed this share of the DOF's acceleration limit.
pub const MAX_ACC_SHARE: f64 = 0.5;
/// The simulated coordinated return ([`ParkPlan::coordinate`]) steps at this period (s)
/// and counts as returned within this share of the rail's limits (the field's tail does
/// the rest in the remaining share of the park time).
const RETURN_SIM_DT_S: f64 = 0.04;
const RETURNED_REL: f64 = 0.02;
/// The simulated return must fit in this share of `park_time_s` (it is accurate, so the
/// share is larger than `PARK_TIME_SHARE` of the closed-form estimate).
const SIMULATED_TIME_SHARE: f64 = 0.75;

/// What a park may use on one DOF.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ParkPlan {
    /// Acceleration budget `A` (m/s² or rad/s²).
    pub acc: f64,
    /// Speed cap `V` (m/s or rad/s).
    pub vel: f64,
    /// Rate ω of the field's linear part (1/s).
    pub omega: f64,
    /// Felt level `L` (m/s²) above which the rail cancels the tilt's gravity component
    /// during the park ([`ParkPlan::coordinate`]): 0 cancels all of it, ∞ none.
    pub felt_level_m_s2: f64,
}

/// Which budget a DOF starts from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DofKind {
    /// A rail (surge, sway, heave): the specific force is the acceleration.
    Linear,
    /// A rotation (tilt, yaw): the rate is what is perceived.
    Rotation,
}

/// Time (s) to bring `s` to rest at 0 with acceleration `a` and speed cap `v`: stop the
/// current velocity, then a trapezoid (or triangle) of the field (braking at `0.8·a`).
pub fn return_time_s(s: DofState, a: f64, v: f64) -> f64 {
    let stop = s.vel.abs() / a;
    let d = (s.pos + s.vel * s.vel.abs() / (2.0 * a)).abs();
    let b = BRAKE_SHARE * a;
    // Accelerate at a up to the peak speed, cruise, brake at b.
    let per_peak2 = 1.0 / (2.0 * a) + 1.0 / (2.0 * b); // ramp distance / peak²
    let peak = v.min((d / per_peak2).sqrt());
    let ramps = peak / a + peak / b;
    stop + ramps + (d - per_peak2 * peak * peak).max(0.0) / peak.max(1e-12)
}

/// Bisection of (lo, hi] for the least x where `fits` holds (`fits` monotone, false at
/// `lo`): `steps` halvings, then the upper end, which fits if `hi` did.
fn bisect_least(mut lo: f64, mut hi: f64, steps: u32, fits: impl Fn(f64) -> bool) -> f64 {
    for _ in 0..steps {
        let mid = 0.5 * (lo + hi);
        if fits(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

/// The plan of one DOF at state `s`: the perception budget, raised by one common factor
/// (bisection) until the return fits in `PARK_TIME_SHARE · park_time_s`, within the limits.
pub fn fit_budget(s: DofState, l: &DofLimits, kind: DofKind, park_time_s: f64) -> ParkPlan {
    let a_max = MAX_ACC_SHARE * l.acc_max;
    let (a0, v0) = match kind {
        DofKind::Linear => (PARK_ACC_M_S2.min(a_max), l.vel_max),
        DofKind::Rotation => (a_max, PERCEIVED_RATE_RAD_S.min(l.vel_max)),
    };
    let budget = |k: f64| ((a0 * k).min(a_max), (v0 * k).min(l.vel_max));
    let target = PARK_TIME_SHARE * park_time_s;
    let fits = |k: f64| {
        let (a, v) = budget(k);
        return_time_s(s, a, v) <= target
    };
    let mut k = 1.0;
    if !fits(1.0) {
        let (mut lo, mut hi) = (1.0, 2.0);
        while !fits(hi) && budget(hi) != budget(hi * 0.5) {
            (lo, hi) = (hi, hi * 2.0);
        }
        k = bisect_least(lo, hi, 40, fits);
    }
    let (acc, vel) = budget(k);
    ParkPlan {
        acc,
        vel,
        omega: PARK_OMEGA_TIMES / park_time_s,
        felt_level_m_s2: f64::INFINITY,
    }
}

impl ParkPlan {
    /// The field's acceleration towards neutral for `s` (|result| ≤ `acc`).
    pub fn field(&self, s: DofState) -> f64 {
        let d = s.pos.abs();
        let brake = 2.0 * BRAKE_SHARE * self.acc * d;
        let v_des = -s.pos.signum() * self.vel.min(brake.sqrt()).min(self.omega * d);
        (4.0 * self.omega * (v_des - s.vel)).clamp(-self.acc, self.acc)
    }

    /// The rail's law on a 2-DOF axis (model tilt `tilt_rad`: felt force `a + g·sin θ`):
    /// cancel the tilt's gravity component above the plan's felt level, plus the field's
    /// return.
    pub fn coordinated(&self, s: DofState, tilt_rad: f64, gravity_m_s2: f64) -> f64 {
        let gs = gravity_m_s2 * tilt_rad.sin();
        let level = self.felt_level_m_s2;
        -(gs - gs.clamp(-level, level)) + self.field(s)
    }

    /// Decide, at the park's start, the felt level above which the rail (this plan, state
    /// `lin`, `limits`) cancels the gravity component of a tilt returning under `tilt_plan`
    /// from `tilt`. The tilt stops at θ_s and returns at its rate cap V; cancelling it from
    /// θ_s down to θ_s − Δθ needs `g·Δθ²/(2V)` of rail velocity, which must stay within half
    /// the velocity limit, and `g·Δθ³/(3V²)` of travel away from the tilt's side, which must
    /// fit between where the rail stops and 80 % of its limit. The largest such Δθ sets the
    /// level `L = g·sin(θ_s − Δθ)`: 0 where the whole tilt can be cancelled.
    ///
    /// The closed-form estimate of [`fit_budget`] is conservative (stop, then return) and
    /// does not know the tilt: the cancelling acceleration often brakes the rail (the cue's
    /// tilt and the rail's motion tend to point the same way). Where that estimate raised the
    /// rail's budget, the least budget whose return with the tilt, simulated, fits in
    /// `SIMULATED_TIME_SHARE · park_time_s` replaces it.
    pub fn coordinate(
        &mut self,
        lin: DofState,
        b: &DofBounds,
        tilt: DofState,
        tilt_plan: &ParkPlan,
        g: f64,
        park_time_s: f64,
    ) {
        let l = &b.limits;
        let a_t = tilt_plan.acc.max(1e-12);
        let th_stop = tilt.pos + tilt.vel * tilt.vel.abs() / (2.0 * a_t);
        let th = th_stop.abs();
        let w = tilt_plan.vel.max(1e-12);
        // The cancelling acceleration −g·sin θ moves the rail away from the tilt's side.
        let away = -th_stop.signum();
        let stop = lin.pos + lin.vel * lin.vel.abs() / (2.0 * self.acc);
        let room = (0.8 * l.pos_max - away * stop).max(0.0);
        let by_vel = (2.0 * w * 0.5 * l.vel_max / g).sqrt();
        let by_room = (3.0 * w * w * room / g).cbrt();
        let cancelled = th.min(by_vel).min(by_room);
        self.felt_level_m_s2 = g * (th - cancelled).sin();
        let base = PARK_ACC_M_S2.min(MAX_ACC_SHARE * l.acc_max);
        if self.acc <= base {
            return;
        }
        let target = SIMULATED_TIME_SHARE * park_time_s;
        let fits = |acc: f64| {
            let plan = ParkPlan { acc, ..*self };
            plan.coordinated_return_s(lin, b, tilt, tilt_plan, g, target) <= target
        };
        // The perception budget first (the common case: one simulation), else bisect
        // between it and the raised budget if that one fits (six more at most).
        if fits(base) {
            self.acc = base;
            return;
        }
        if !fits(self.acc) {
            return;
        }
        self.acc = bisect_least(base, self.acc, 5, fits);
    }

    /// Time (s) until the coordinated return of the rail from `lin` (with the tilt from
    /// `tilt` under `tilt_plan`) is within `RETURNED_REL` of neutral, simulated at
    /// `RETURN_SIM_DT_S`; `f64::INFINITY` past `horizon_s` or wherever the rail's saturation
    /// `b` (braking, velocity limit, viability) would change the law's command, since the felt
    /// force would then leave the plan's.
    fn coordinated_return_s(
        &self,
        lin: DofState,
        b: &DofBounds,
        tilt: DofState,
        tilt_plan: &ParkPlan,
        g: f64,
        horizon_s: f64,
    ) -> f64 {
        let dt = RETURN_SIM_DT_S;
        let (mut x, mut th) = (lin, tilt);
        let steps = (horizon_s / dt).ceil() as usize;
        let l = &b.limits;
        for k in 0..steps {
            if x.pos.abs() <= RETURNED_REL * l.pos_max && x.vel.abs() <= RETURNED_REL * l.vel_max {
                return k as f64 * dt;
            }
            let a = self.coordinated(x, th.pos, g);
            if b.saturate(x, a, dt).bound != Bound::None {
                return f64::INFINITY;
            }
            th.step(tilt_plan.field(th), dt);
            x.step(a, dt);
        }
        f64::INFINITY
    }
}

/// The tilt law `u` capped so that the tilt rate after the tick stays within
/// `PERCEIVED_RATE_RAD_S` (a rate already beyond it is only brought back).
pub fn cap_rate(u: f64, s: DofState, dt_s: f64) -> f64 {
    let w = PERCEIVED_RATE_RAD_S;
    let lo = ((-w - s.vel) / dt_s).min(0.0);
    let hi = ((w - s.vel) / dt_s).max(0.0);
    u.clamp(lo, hi)
}

#[cfg(test)]
#[path = "transition_tests.rs"]
mod tests;
