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
//! the velocity limit.
//!
//! On the 2-DOF axes the rail's plan is then fixed by simulating its return with the tilt
//! ([`ParkPlan::coordinate`]); a plan whose simulated return keeps off the viability guard is
//! clamped by that guard alone, since the cue's braking and velocity-limit laws would only
//! add a felt force the plan avoids (after a washout's launch they braked the rail at
//! 0.6 m/s²). The limits hold either way: the guard keeps every tick inside them.
//!
//! The return is **tilt-coordinated** as far as the rail has room for it: the rail cancels
//! the part of the tilt's gravity component `g·sin θ` above a felt level `L`: its law is
//! `a = −(g·sin θ − clamp(g·sin θ, −L, L)) + a_ret`, so the specific force felt on the axis,
//! `a + g·sin θ`, is `clamp(g·sin θ, −L, L) + a_ret` (|a_ret| ≤ A) while the tilt comes back
//! at its gentle rate. `L = 0` (full coordination: the felt force is the rail's own return)
//! wherever the rail has the velocity and the travel for it; otherwise `L` is the least level
//! whose cancelled part fits (a tilt returning at rate `V` through `Δθ` needs `g·Δθ²/(2V)`
//! of rail velocity and `g·Δθ³/(3V²)` of travel), so the felt force is held at `L` until the
//! tilt is below it instead of fading from what the cue left.
//!
//! **Tilt masking of the rail's stop.** Where the rail is still moving away from neutral
//! and stopping it within its room needs more than the perception budget (the end of a
//! launch or a braking cued by a washout), or `L > 0`, the tilt leans against the rail's
//! field while the rail moves away: its target is `θ* = asin(−a_ret/g)` (at most
//! [`MASK_TILT_RAD`] or half its angle limit), and back to neutral once the rail returns.
//! The rail's law is `a = clamp(a_ret + g·sin θ, −L', L') − g·sin θ`, `L' = max(L, 0.25)`:
//! the felt force is that clamp, within `L'` by construction. Where the tilt has caught up,
//! the rail stops along its field unfelt; where it lags, the rail gives way. The stop has
//! the raised budget, the return towards neutral the perception one: masking a return
//! would need the lean to reverse at the braking point, which the tilt rate cap makes late,
//! and the rail would overshoot.
//!
//! **Engage.** While the reference ramps in, the tilt rate is capped at the same 2.7 °/s, so
//! the tilt coordination does not rotate the driver perceptibly on the way in.
//!
//! Every output here is a *law* command: the caller clamps it with the saturation and the
//! viability guard as always (a guarded park's rail with the guard alone), so the limits hold
//! on every tick whatever these laws ask.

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
/// A masked return (its stop masked, its return at the perception budget) may take this
/// share: its tail to the neutral tolerance is the field's, ≈ 1 s from `RETURNED_REL`.
const MASKED_TIME_SHARE: f64 = 0.85;
/// A DOF moving away from neutral at the park's start stops within this share of its
/// position limit, with at most this share of its acceleration limit.
const ROOM_SHARE: f64 = 0.95;
const ROOM_ACC_SHARE: f64 = 0.9;
/// The largest lean of a tilt masking the rail's stop (rad): 6°, `g·sin` of it ≈ 1 m/s².
pub const MASK_TILT_RAD: f64 = 6.0 * std::f64::consts::PI / 180.0;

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
    /// during the park ([`ParkPlan::coordinate`]): 0 cancels all of it, ∞ none. Under tilt
    /// masking, the bound of the felt force.
    pub felt_level_m_s2: f64,
    /// Tilt masking of this rail's stop: the largest lean (rad) of the tilt against the
    /// rail's field while the rail moves away from neutral; 0 (the default): none, the
    /// tilt returns to neutral.
    pub mask_tilt_rad: f64,
    /// Under tilt masking, the budget (m/s²) of the stop of a motion away from neutral.
    pub stop_acc: f64,
    /// The planned return keeps off the viability guard (simulated,
    /// [`ParkPlan::coordinate`]): the park's rail is clamped by the guard alone, not by the
    /// cue's braking and velocity-limit laws. Otherwise (the default) by the full saturation.
    pub guarded: bool,
}

/// The tilt of a 2-DOF axis at the park's start: its state, its saturation and its plan.
#[derive(Clone, Copy, Debug)]
pub struct TiltPark<'a> {
    /// Tilt angle (rad) and rate (rad/s).
    pub state: DofState,
    /// The tilt's saturation.
    pub bounds: &'a DofBounds,
    /// The tilt's own park plan ([`fit_budget`]).
    pub plan: ParkPlan,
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
        mask_tilt_rad: 0.0,
        stop_acc: acc,
        guarded: false,
    }
}

/// The least acceleration that stops `s`, moving away from neutral, within `ROOM_SHARE` of
/// its position limit (0 when it moves towards neutral), at most `ROOM_ACC_SHARE` of its
/// acceleration limit.
fn stop_in_room(s: DofState, l: &DofLimits) -> f64 {
    if s.pos * s.vel <= 0.0 {
        return 0.0;
    }
    let room = (ROOM_SHARE * l.pos_max - s.pos.abs()).max(1e-9);
    (s.vel * s.vel / (2.0 * room)).min(ROOM_ACC_SHARE * l.acc_max)
}

impl ParkPlan {
    /// The field's acceleration towards neutral for `s` (|result| ≤ `acc`).
    /// Under tilt masking, a motion away from neutral stops with `stop_acc` instead.
    pub fn field(&self, s: DofState) -> f64 {
        let d = s.pos.abs();
        let brake = 2.0 * BRAKE_SHARE * self.acc * d;
        let v_des = -s.pos.signum() * self.vel.min(brake.sqrt()).min(self.omega * d);
        let a = if self.stopping_masked(s) {
            self.stop_acc
        } else {
            self.acc
        };
        (4.0 * self.omega * (v_des - s.vel)).clamp(-a, a)
    }

    /// Whether the tilt masks the rail's field at `s`: masking planned, moving away from
    /// neutral.
    fn stopping_masked(&self, s: DofState) -> bool {
        self.mask_tilt_rad > 0.0 && s.pos * s.vel > 0.0
    }

    /// The field towards `target` instead of neutral (a tilt's masking lean).
    pub fn field_to(&self, s: DofState, target: f64) -> f64 {
        self.field(DofState {
            pos: s.pos - target,
            vel: s.vel,
        })
    }

    /// The rail's law on a 2-DOF axis (model tilt `tilt_rad`: felt force `a + g·sin θ`):
    /// cancel the tilt's gravity component above the plan's felt level, plus the field's
    /// return; under tilt masking, the field's return with the felt force (field plus the
    /// tilt's gravity component) clamped to the felt level.
    pub fn coordinated(&self, s: DofState, tilt_rad: f64, gravity_m_s2: f64) -> f64 {
        self.coordinated_with(self.field(s), gravity_m_s2 * tilt_rad.sin())
    }

    /// The tilt's park target (rad) while this rail (state `lin`) parks: neutral, or while
    /// the tilt masks the rail's stop the lean whose gravity component cancels the field.
    pub fn tilt_target_rad(&self, lin: DofState, gravity_m_s2: f64) -> f64 {
        self.lean_for(lin, self.field(lin), gravity_m_s2)
    }

    /// This rail's and its tilt's park laws at (`lin`, `tilt`), the tilt under `tilt_plan`:
    /// [`ParkPlan::coordinated`] and the tilt's field towards [`ParkPlan::tilt_target_rad`],
    /// with the rail's field evaluated once (the park's tick and its simulated return).
    pub fn laws(&self, tilt_plan: &ParkPlan, lin: DofState, tilt: DofState, g: f64) -> (f64, f64) {
        let field = self.field(lin);
        let rail = self.coordinated_with(field, g * tilt.pos.sin());
        (rail, tilt_plan.field_to(tilt, self.lean_for(lin, field, g)))
    }

    fn coordinated_with(&self, field: f64, gs: f64) -> f64 {
        let level = self.felt_level_m_s2;
        if self.mask_tilt_rad > 0.0 {
            return (field + gs).clamp(-level, level) - gs;
        }
        -(gs - gs.clamp(-level, level)) + field
    }

    fn lean_for(&self, lin: DofState, field: f64, g: f64) -> f64 {
        if !self.stopping_masked(lin) {
            return 0.0;
        }
        let cap = self.mask_tilt_rad.sin();
        (-field / g).clamp(-cap, cap).asin()
    }

    /// Plan the rail's park on a 2-DOF axis at the park's start (this plan from
    /// [`fit_budget`], state `lin`, saturation `b`, the tilt under its own plan).
    ///
    /// First the felt level above which the rail cancels the tilt's gravity component. The
    /// tilt stops at θ_s and returns at its rate cap V; cancelling it from θ_s down to
    /// θ_s − Δθ needs `g·Δθ²/(2V)` of rail velocity, which must stay within half the velocity
    /// limit, and `g·Δθ³/(3V²)` of travel away from the tilt's side, which must fit between
    /// where the rail stops and 80 % of its limit. The largest such Δθ sets the level
    /// `L = g·sin(θ_s − Δθ)`: 0 where the whole tilt can be cancelled. A rail moving away from
    /// neutral gets at least the budget that stops it within 95 % of its limit.
    ///
    /// Then the return is simulated with the tilt (`RETURN_SIM_DT_S` steps) and the first of
    /// these plans whose return keeps off the viability guard and fits in time is taken (it
    /// is then clamped by the guard alone, [`ParkPlan::guarded`]):
    /// 1. the perception budget with `L = 0` (in `SIMULATED_TIME_SHARE · park_time_s`): the
    ///    closed-form estimate of [`fit_budget`] is conservative (stop, then return) and does
    ///    not know the tilt, whose cancellation often brakes the rail;
    /// 2. tilt masking (module doc; in `MASKED_TIME_SHARE · park_time_s`): the stop at the
    ///    raised budget, masked, the return at the perception budget, the felt force held
    ///    within the larger of `L` and that budget;
    /// 3. the perception budget with its `L`; else the least budget between it and the
    ///    raised one (bisection, five more simulations).
    ///
    /// If none fits, the raised plan is clamped by the full saturation, as the cue is.
    pub fn coordinate(
        &mut self,
        lin: DofState,
        b: &DofBounds,
        tilt: &TiltPark,
        g: f64,
        park_time_s: f64,
    ) {
        self.felt_level_m_s2 = self.level_for_room(lin, &b.limits, tilt, g);
        self.acc = self.acc.max(stop_in_room(lin, &b.limits));
        self.stop_acc = self.acc;
        let base = PARK_ACC_M_S2.min(MAX_ACC_SHARE * b.limits.acc_max);
        let target = SIMULATED_TIME_SHARE * park_time_s;
        let fits = |plan: ParkPlan| plan.coordinated_return_s(lin, b, tilt, g, target) <= target;
        let raised = ParkPlan {
            guarded: true,
            ..*self
        };
        let with_acc = |acc: f64| ParkPlan {
            acc,
            stop_acc: acc,
            ..raised
        };
        // The perception budget, unmasked and fully cancelling: the common case, one
        // simulation.
        let gentle = with_acc(raised.acc.min(base));
        let gentle_fits = fits(gentle);
        if gentle_fits && gentle.felt_level_m_s2 == 0.0 {
            *self = gentle;
            return;
        }
        // Else the tilt masks the stop at the raised budget (the return is at the perception
        // one) and the felt force is held within the larger of L and that budget.
        let masked = ParkPlan {
            acc: base,
            felt_level_m_s2: self.felt_level_m_s2.max(base),
            mask_tilt_rad: MASK_TILT_RAD.min(0.5 * tilt.bounds.limits.pos_max),
            ..raised
        };
        let masked_target = MASKED_TIME_SHARE * park_time_s;
        if masked.coordinated_return_s(lin, b, tilt, g, masked_target) <= masked_target {
            *self = masked;
        } else if gentle_fits {
            *self = gentle;
        } else if fits(raised) {
            // the least budget between the perception one and the raised one (five more)
            *self = with_acc(bisect_least(base, raised.acc, 5, |a| fits(with_acc(a))));
        }
        // otherwise no planned return keeps off the guard: the full saturation clamps it
    }

    /// The closed-form felt level of [`ParkPlan::coordinate`] for the rail's room.
    fn level_for_room(&self, lin: DofState, l: &DofLimits, tilt: &TiltPark, g: f64) -> f64 {
        let a_t = tilt.plan.acc.max(1e-12);
        let th_stop = tilt.state.pos + tilt.state.vel * tilt.state.vel.abs() / (2.0 * a_t);
        let th = th_stop.abs();
        let w = tilt.plan.vel.max(1e-12);
        // The cancelling acceleration −g·sin θ moves the rail away from the tilt's side.
        let away = -th_stop.signum();
        let stop = lin.pos + lin.vel * lin.vel.abs() / (2.0 * self.acc);
        let room = (0.8 * l.pos_max - away * stop).max(0.0);
        let by_vel = (2.0 * w * 0.5 * l.vel_max / g).sqrt();
        let by_room = (3.0 * w * w * room / g).cbrt();
        let cancelled = th.min(by_vel).min(by_room);
        g * (th - cancelled).sin()
    }

    /// Time (s) until the coordinated return of the rail from `lin` (with the tilt under
    /// its plan, through its saturation) is within `RETURNED_REL` of neutral, simulated at
    /// `RETURN_SIM_DT_S`; `f64::INFINITY` past `horizon_s` or wherever the rail's viability
    /// guard `b` would change the law's command, since the felt force would then leave the
    /// plan's.
    fn coordinated_return_s(
        &self,
        lin: DofState,
        b: &DofBounds,
        tilt: &TiltPark,
        g: f64,
        horizon_s: f64,
    ) -> f64 {
        let dt = RETURN_SIM_DT_S;
        let (mut x, mut th) = (lin, tilt.state);
        let steps = (horizon_s / dt).ceil() as usize;
        let l = &b.limits;
        let returned = |s: DofState, l: &DofLimits| {
            s.pos.abs() <= RETURNED_REL * l.pos_max && s.vel.abs() <= RETURNED_REL * l.vel_max
        };
        for k in 0..steps {
            // the tilt's return is checked only where it leans (masking): its plain return
            // is the tilt plan's own, fitted on its own
            let tilt_back = self.mask_tilt_rad <= 0.0 || returned(th, &tilt.bounds.limits);
            if returned(x, l) && tilt_back {
                return k as f64 * dt;
            }
            let (a, u) = self.laws(&tilt.plan, x, th, g);
            if b.guard(x, a, Bound::None, dt).bound != Bound::None {
                return f64::INFINITY;
            }
            let u = tilt.bounds.saturate(th, u, dt).acc;
            th.step(u, dt);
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
