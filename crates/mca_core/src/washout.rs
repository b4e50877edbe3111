//! The classical washout of the seed's Table 1, the baseline the explicit MPC is compared
//! against, for every axis.
//!
//! * Linear acceleration (surge, sway, heave): 2nd-order high-pass with the washout pole,
//!   `k·s³ / ((s² + 2ξω_n1 s + ω_n1²)(s + ω_w))`, output = platform acceleration demand.
//! * Tilt coordination (surge, sway): 2nd-order low-pass `k_t·ω_n2²/(s² + 2ξ ω_n2 s + ω_n2²)`
//!   of the specific force (unit DC gain; the table's numerator `k·ω_n2` is read as `k·ω_n2²`),
//!   tilt demand `asin(f_lp/g)` limited to the tilt angle, tracked by a critically damped PD
//!   ([`TILT_TRACK_OMEGA_RAD_S`]); the tilt-rate limit is the saturation's velocity-limit law.
//! * Rotational rate (yaw): 1st-order high-pass `k·s/(s + ω_b)` of the yaw rate, tracked
//!   dead-beat (`u = (r_cmd − ω)/dt`).
//!
//! Discretisation: Tustin (bilinear, no pre-warping) at the tick dt; at 1 kHz the warping of
//! these sub-5 rad/s corners is below 1e-5 relative. The outputs are *law* commands: the
//! caller clamps them with `saturation::DofBounds::saturate` like the MPC's, so the washout
//! never leaves the limits either. Allocation-free.

use crate::config::WashoutParams;
use crate::platform::DofState;

/// Bandwidth of the PD that tracks the tilt demand (rad/s).
pub const TILT_TRACK_OMEGA_RAD_S: f64 = 5.0;

/// A Tustin-discretised `(b0 s² + b1 s + b2)/(s² + a1 s + a2)`, transposed direct form II.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Biquad {
    n: [f64; 3],
    d: [f64; 2],
    s: [f64; 2],
}

impl Biquad {
    /// Discretise `num = [b0, b1, b2]`, `den = [1, a1, a2]` (continuous) at `dt_s`.
    pub fn tustin(num: [f64; 3], den: [f64; 3], dt_s: f64) -> Biquad {
        let k = 2.0 / dt_s;
        let k2 = k * k;
        let n = [
            num[0] * k2 + num[1] * k + num[2],
            -2.0 * num[0] * k2 + 2.0 * num[2],
            num[0] * k2 - num[1] * k + num[2],
        ];
        let d = [
            den[0] * k2 + den[1] * k + den[2],
            -2.0 * den[0] * k2 + 2.0 * den[2],
            den[0] * k2 - den[1] * k + den[2],
        ];
        Biquad {
            n: [n[0] / d[0], n[1] / d[0], n[2] / d[0]],
            d: [d[1] / d[0], d[2] / d[0]],
            s: [0.0; 2],
        }
    }

    /// One sample.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let y = self.n[0] * x + self.s[0];
        self.s[0] = self.n[1] * x - self.d[0] * y + self.s[1];
        self.s[1] = self.n[2] * x - self.d[1] * y;
        y
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.s = [0.0; 2];
    }
}

/// A Tustin-discretised `(b0 s + b1)/(s + a1)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FirstOrder {
    n: [f64; 2],
    d1: f64,
    s: f64,
}

impl FirstOrder {
    /// Discretise `num = [b0, b1]`, `den = [1, a1]` at `dt_s`.
    pub fn tustin(num: [f64; 2], den: [f64; 2], dt_s: f64) -> FirstOrder {
        let k = 2.0 / dt_s;
        let d0 = den[0] * k + den[1];
        FirstOrder {
            n: [(num[0] * k + num[1]) / d0, (-num[0] * k + num[1]) / d0],
            d1: (-den[0] * k + den[1]) / d0,
            s: 0.0,
        }
    }

    /// One sample.
    #[inline]
    pub fn step(&mut self, x: f64) -> f64 {
        let y = self.n[0] * x + self.s;
        self.s = self.n[1] * x - self.d1 * y;
        y
    }

    /// Back to rest.
    pub fn reset(&mut self) {
        self.s = 0.0;
    }
}

/// What a washout channel drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WashoutKind {
    /// Linear acceleration (+ tilt coordination if the axis has a tilt DOF).
    Linear,
    /// Rotational rate (yaw).
    Rate,
}

/// The washout filters of one cueing axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WashoutAxis {
    kind: WashoutKind,
    gain: f64,
    hp: Biquad,
    washout: FirstOrder,
    tilt: Option<(Biquad, f64)>,
    rate: FirstOrder,
    gravity_m_s2: f64,
    tilt_max_rad: f64,
}

impl WashoutAxis {
    /// Filters of one axis at the tick `dt_s`. `tilt_max_rad` = Some(angle limit) when the axis
    /// has a tilt DOF (then `tilt_gain` > 0 enables tilt coordination).
    pub fn new(
        p: &WashoutParams,
        kind: WashoutKind,
        tilt_max_rad: Option<f64>,
        gravity_m_s2: f64,
        dt_s: f64,
    ) -> WashoutAxis {
        let (w1, z1) = (p.hp_omega_rad_s, p.hp_zeta);
        let (w2, z2) = (p.tilt_omega_rad_s, p.tilt_zeta);
        let tilt = match tilt_max_rad {
            Some(_) if p.tilt_gain > 0.0 => Some((
                Biquad::tustin([0.0, 0.0, w2 * w2], [1.0, 2.0 * z2 * w2, w2 * w2], dt_s),
                p.tilt_gain,
            )),
            _ => None,
        };
        WashoutAxis {
            kind,
            gain: p.gain,
            hp: Biquad::tustin([1.0, 0.0, 0.0], [1.0, 2.0 * z1 * w1, w1 * w1], dt_s),
            washout: FirstOrder::tustin([1.0, 0.0], [1.0, p.washout_omega_rad_s], dt_s),
            tilt,
            rate: FirstOrder::tustin([1.0, 0.0], [1.0, p.rate_omega_rad_s], dt_s),
            gravity_m_s2,
            tilt_max_rad: tilt_max_rad.unwrap_or(0.0),
        }
    }

    /// Filters back to rest (on engage).
    pub fn reset(&mut self) {
        self.hp.reset();
        self.washout.reset();
        self.rate.reset();
        if let Some((lp, _)) = &mut self.tilt {
            lp.reset();
        }
    }

    /// One tick: `(linear law acceleration, tilt law acceleration)` for the reference
    /// (specific force m/s², or yaw rate rad/s for `Rate`) and the current DOF states.
    pub fn step(&mut self, reference: f64, lin: DofState, tilt: DofState, dt_s: f64) -> (f64, f64) {
        match self.kind {
            WashoutKind::Rate => {
                let r_cmd = self.gain * self.rate.step(reference);
                ((r_cmd - lin.vel) / dt_s, 0.0)
            }
            WashoutKind::Linear => {
                let acc = self.gain * self.washout.step(self.hp.step(reference));
                let tilt_acc = match &mut self.tilt {
                    Some((lp, k)) => {
                        let f_lp = *k * lp.step(reference);
                        let s = (f_lp / self.gravity_m_s2).clamp(-1.0, 1.0);
                        let lim = self.tilt_max_rad;
                        let demand = s.asin().clamp(-lim, lim);
                        let w = TILT_TRACK_OMEGA_RAD_S;
                        w * w * (demand - tilt.pos) - 2.0 * w * tilt.vel
                    }
                    None => 0.0,
                };
                (acc, tilt_acc)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1e-3;

    fn params() -> WashoutParams {
        WashoutParams {
            gain: 0.6,
            hp_omega_rad_s: 2.5,
            hp_zeta: 1.0,
            washout_omega_rad_s: 0.3,
            tilt_gain: 1.0,
            tilt_omega_rad_s: 1.0,
            tilt_zeta: 1.0,
            rate_omega_rad_s: 0.2,
        }
    }

    #[test]
    fn low_pass_has_unit_dc_gain_and_high_pass_washes_a_step_out() {
        let mut lp = Biquad::tustin([0.0, 0.0, 1.0], [1.0, 2.0, 1.0], DT);
        let mut hp = Biquad::tustin([1.0, 0.0, 0.0], [1.0, 5.0, 6.25], DT);
        let (mut y_lp, mut y_hp0, mut y_hp) = (0.0, 0.0, 0.0);
        for k in 0..40_000 {
            y_lp = lp.step(1.0);
            y_hp = hp.step(1.0);
            if k == 0 {
                y_hp0 = y_hp;
            }
        }
        assert!((y_lp - 1.0).abs() < 1e-6, "{y_lp}");
        assert!(
            y_hp.abs() < 1e-9 && (y_hp0 - 1.0).abs() < 0.01,
            "{y_hp0} {y_hp}"
        );
    }

    #[test]
    fn first_order_high_pass_matches_the_analytic_step_response() {
        // k s/(s + ω_b): y(t) = e^{−ω_b t} for a unit step (k = 1).
        let mut f = FirstOrder::tustin([1.0, 0.0], [1.0, 0.2], DT);
        for k in 0..10_000 {
            let y = f.step(1.0);
            let t = k as f64 * DT;
            assert!((y - (-0.2 * t).exp()).abs() < 1e-3, "t={t}: {y}");
        }
    }

    #[test]
    fn linear_channel_position_returns_to_neutral_after_a_step() {
        // Table 1: final position of the washout channel for a step is 0.
        let mut w = WashoutAxis::new(&params(), WashoutKind::Linear, None, 9.80665, DT);
        let mut s = DofState::default();
        let mut peak: f64 = 0.0;
        for _ in 0..(120.0 / DT) as usize {
            let (a, _) = w.step(1.0, s, DofState::default(), DT);
            s.step(a, DT);
            peak = peak.max(s.pos.abs());
        }
        assert!(peak > 0.05, "the step was cued: {peak}");
        assert!(s.pos.abs() < 1e-3 && s.vel.abs() < 1e-4, "{s:?}");
    }

    #[test]
    fn tilt_coordination_settles_at_the_sustained_specific_force() {
        let mut w = WashoutAxis::new(&params(), WashoutKind::Linear, Some(0.2), 9.80665, DT);
        let (lin, mut tilt) = (DofState::default(), DofState::default());
        for _ in 0..(30.0 / DT) as usize {
            let (_, u) = w.step(1.0, lin, tilt, DT);
            tilt.step(u, DT);
        }
        let want = (1.0f64 / 9.80665).asin();
        assert!((tilt.pos - want).abs() < 1e-4, "{} vs {want}", tilt.pos);
    }

    #[test]
    fn rate_channel_tracks_the_high_passed_yaw_rate() {
        let mut w = WashoutAxis::new(&params(), WashoutKind::Rate, None, 9.80665, DT);
        let mut s = DofState::default();
        for k in 0..5000 {
            let (u, _) = w.step(0.1, s, DofState::default(), DT);
            s.step(u, DT);
            let t = (k + 1) as f64 * DT;
            assert!(
                (s.vel - 0.06 * (-0.2 * t).exp()).abs() < 1e-4,
                "t={t}: {}",
                s.vel
            );
        }
    }
}
