//! The seed's braking laws (section II.C): acceleration bounds that slow a DOF down before
//! its workspace limit.
//!
//! * [`table2_bounds`]: table 2, the constant-`u_thd` washout law (eq. 15) of an ideal
//!   simulator, all four cases.
//! * [`eq14_bounds`]: the braking condition eq. (12) held with equality, whose closed-loop
//!   response is the second-order system eq. (13) and whose acceleration is eq. (14); at the
//!   current state (t = 0 of eq. 14, receding horizon) the bound is
//!   `u = 2(x_max − x − c_v·v·T)/(c_u·T²)` (= A1 − A2 of eq. 14, for every ξ).
//! * [`Eq14`]: the time response of eq. (13)/(14) from (x0, v0), robust for ξ < 1, ξ = 1 and
//!   ξ > 1, with the seed's A1, A2, k1, k2 for ξ > 1.
//!
//! All functions are allocation-free and return `(u_lim_inf, u_lim_sup)`; a side without a
//! bound is `−∞` / `+∞`.

/// Parameters of the braking laws of one DOF (units of that DOF).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BrakingParams {
    /// Workspace limit x_max (m or rad).
    pub pos_max: f64,
    /// T of eq. (8)–(12) and table 2 (s).
    pub braking_time_s: f64,
    /// u_thd of table 2 (m/s² or rad/s², > 0).
    pub braking_decel: f64,
    /// c_v of eq. (12).
    pub c_v: f64,
    /// c_u of eq. (12).
    pub c_u: f64,
}

/// Table 2 of the seed. `u_law` is the command being bounded (it selects the column:
/// `v + u·T ≥ 0` or `< 0`). For `v > 0` only the upper bound exists, for `v < 0` only the
/// lower one, for `v = 0` both (the `√` entries, the limit of both rows as `v → 0`).
/// A negative radicand (the position after T already past the limit) is taken as 0, i.e.
/// "stop within T": `u = −v/T`.
pub fn table2_bounds(x: f64, v: f64, u_law: f64, p: &BrakingParams) -> (f64, f64) {
    let t = p.braking_time_s;
    let thd = p.braking_decel;
    let mut inf = f64::NEG_INFINITY;
    let mut sup = f64::INFINITY;
    let reverses_up = v + u_law * t >= 0.0;
    if v >= 0.0 {
        sup = if reverses_up || v == 0.0 {
            ((2.0 * thd * (p.pos_max - x - v * t)).max(0.0).sqrt() - v) / t
        } else {
            -v / t
        };
    }
    if v <= 0.0 {
        inf = if !reverses_up || v == 0.0 {
            (-(2.0 * thd * (p.pos_max + x + v * t)).max(0.0).sqrt() - v) / t
        } else {
            -v / t
        };
    }
    (inf, sup)
}

/// Eq. (12) `|x + c_v·v·T + c_u·u·T²/2| ≤ x_max` solved for u: the bounds of the braking
/// condition at the current state (eq. 14 at t = 0).
pub fn eq14_bounds(x: f64, v: f64, p: &BrakingParams) -> (f64, f64) {
    let t = p.braking_time_s;
    let k = 2.0 / (p.c_u * t * t);
    let drift = x + p.c_v * v * t;
    (k * (-p.pos_max - drift), k * (p.pos_max - drift))
}

/// The second-order braking response of eq. (13): natural frequency ω_n = [2/(c_u·T²)]^½,
/// damping ξ = c_v/(2·c_u)^½.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Eq14 {
    /// ω_n (rad/s).
    pub omega_n_rad_s: f64,
    /// ξ.
    pub xi: f64,
}

impl Eq14 {
    /// From T, c_v, c_u.
    pub fn new(braking_time_s: f64, c_v: f64, c_u: f64) -> Eq14 {
        Eq14 {
            omega_n_rad_s: (2.0 / (c_u * braking_time_s * braking_time_s)).sqrt(),
            xi: c_v / (2.0 * c_u).sqrt(),
        }
    }

    /// `(x(t), v(t), u(t))` of eq. (13)/(14) from `(x0, v0)` towards `x_max`.
    ///
    /// With e = x − x_max, ë + 2ξω ė + ω² e = 0, σ = ξω, β² = ω²(ξ² − 1):
    /// e(t) = e^{−σt}[(C + σS)e0 + S·v0], ė(t) = e^{−σt}[−ω²S·e0 + (C − σS)v0] with
    /// C = cosh βt, S = sinh(βt)/β (β² > 0), C = cos γt, S = sin(γt)/γ (γ² = −β² > 0), and the
    /// series C = 1 + β²t²/2, S = t(1 + β²t²/6) when |β²|t² is tiny — one formula for every ξ,
    /// without the division by k1 − k2 that breaks down at ξ = 1. u = ë = −2σė − ω²e.
    pub fn response(&self, t_s: f64, x0: f64, v0: f64, x_max: f64) -> (f64, f64, f64) {
        let w = self.omega_n_rad_s;
        let sigma = self.xi * w;
        let beta2 = w * w * (self.xi * self.xi - 1.0);
        let bt2 = beta2 * t_s * t_s;
        let (c, s) = if bt2.abs() < 1e-8 {
            (1.0 + bt2 / 2.0, t_s * (1.0 + bt2 / 6.0))
        } else if beta2 > 0.0 {
            let b = beta2.sqrt();
            ((b * t_s).cosh(), (b * t_s).sinh() / b)
        } else {
            let g = (-beta2).sqrt();
            ((g * t_s).cos(), (g * t_s).sin() / g)
        };
        let e0 = x0 - x_max;
        let decay = (-sigma * t_s).exp();
        let e = decay * ((c + sigma * s) * e0 + s * v0);
        let de = decay * (-w * w * s * e0 + (c - sigma * s) * v0);
        (x_max + e, de, -2.0 * sigma * de - w * w * e)
    }

    /// The seed's coefficients `(k1, k2, A1, A2)` of eq. (14), defined for ξ > 1 only.
    pub fn seed_coefficients(&self, x0: f64, v0: f64, x_max: f64) -> Option<(f64, f64, f64, f64)> {
        if self.xi <= 1.0 {
            return None;
        }
        let (w, xi) = (self.omega_n_rad_s, self.xi);
        let r = (1.0 - 1.0 / (xi * xi)).sqrt();
        let (k1, k2) = (1.0 - r, 1.0 + r);
        let a = |k: f64| {
            w * (v0 - 2.0 * k * v0 * xi * xi - k * x0 * xi * w + k * xi * w * x_max)
                / (xi * (k1 - k2))
        };
        Some((k1, k2, a(k1), a(k2)))
    }

    /// u(t) of eq. (14) written as the seed does (ξ > 1 only).
    pub fn seed_accel(&self, t_s: f64, x0: f64, v0: f64, x_max: f64) -> Option<f64> {
        let (k1, k2, a1, a2) = self.seed_coefficients(x0, v0, x_max)?;
        let sw = self.xi * self.omega_n_rad_s;
        Some(a1 * (-k1 * sw * t_s).exp() - a2 * (-k2 * sw * t_s).exp())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SEED: BrakingParams = BrakingParams {
        pos_max: 2.6,
        braking_time_s: 2.5,
        braking_decel: 0.2,
        c_v: 1.0,
        c_u: 0.45,
    };

    #[test]
    fn table2_positive_velocity_not_reversing_uses_the_sqrt_law() {
        let (x, v, t) = (1.0, 0.4, SEED.braking_time_s);
        let (inf, sup) = table2_bounds(x, v, 1.0, &SEED);
        let want = ((2.0 * 0.2 * (2.6 - x - v * t)).sqrt() - v) / t;
        assert_eq!(sup, want);
        assert_eq!(inf, f64::NEG_INFINITY);
    }

    #[test]
    fn table2_positive_velocity_reversing_stops_within_t() {
        let (x, v) = (1.0, 0.4);
        // v + u·T < 0 with u = −1.
        let (inf, sup) = table2_bounds(x, v, -1.0, &SEED);
        assert_eq!(sup, -v / SEED.braking_time_s);
        assert_eq!(inf, f64::NEG_INFINITY);
    }

    #[test]
    fn table2_negative_velocity_reversing_stops_within_t() {
        let (x, v) = (-1.0, -0.4);
        // v + u·T ≥ 0 with u = 1.
        let (inf, sup) = table2_bounds(x, v, 1.0, &SEED);
        assert_eq!(inf, -v / SEED.braking_time_s);
        assert_eq!(sup, f64::INFINITY);
    }

    #[test]
    fn table2_negative_velocity_not_reversing_uses_the_sqrt_law() {
        let (x, v, t) = (-1.0, -0.4, SEED.braking_time_s);
        let (inf, sup) = table2_bounds(x, v, -1.0, &SEED);
        let want = (-(2.0 * 0.2 * (2.6 + x + v * t)).sqrt() - v) / t;
        assert_eq!(inf, want);
        assert_eq!(sup, f64::INFINITY);
    }

    #[test]
    fn table2_past_the_limit_within_t_means_stop_within_t() {
        let (inf, sup) = table2_bounds(2.5, 1.0, 0.0, &SEED);
        assert_eq!(sup, -1.0 / SEED.braking_time_s);
        assert_eq!(inf, f64::NEG_INFINITY);
        let (inf0, sup0) = table2_bounds(0.0, 0.0, 0.0, &SEED);
        assert!(inf0 < 0.0 && sup0 > 0.0 && inf0 == -sup0);
    }

    #[test]
    fn eq14_bound_is_eq12_solved_for_u_and_equals_a1_minus_a2() {
        let b = Eq14::new(SEED.braking_time_s, SEED.c_v, SEED.c_u);
        for &(x, v) in &[(0.0, 0.0), (1.0, 0.5), (-2.0, 1.2), (2.5, -0.3)] {
            let (inf, sup) = eq14_bounds(x, v, &SEED);
            let t = SEED.braking_time_s;
            // On the bound, eq. (12) holds with equality.
            let lhs = x + SEED.c_v * v * t + SEED.c_u * sup * t * t / 2.0;
            assert!((lhs - 2.6).abs() < 1e-12);
            let lhs = x + SEED.c_v * v * t + SEED.c_u * inf * t * t / 2.0;
            assert!((lhs + 2.6).abs() < 1e-12);
            let u0 = b.seed_accel(0.0, x, v, 2.6).unwrap();
            assert!(
                (u0 - sup).abs() < 1e-9 * sup.abs().max(1.0),
                "{u0} vs {sup}"
            );
        }
    }

    #[test]
    fn eq14_response_matches_the_seed_formula_for_xi_above_one() {
        let b = Eq14::new(1.5, 1.0, 0.45);
        assert!(b.xi > 1.0);
        for k in 0..50 {
            let t = k as f64 * 0.1;
            let (_, _, u) = b.response(t, 0.3, 0.8, 2.6);
            let seed = b.seed_accel(t, 0.3, 0.8, 2.6).unwrap();
            assert!((u - seed).abs() < 1e-9, "t={t}: {u} vs {seed}");
        }
    }

    #[test]
    fn eq14_response_is_continuous_across_xi_equal_one() {
        // c_v = sqrt(2 c_u) gives ξ = 1 exactly; neighbours on both sides agree with it.
        let c_u: f64 = 0.5;
        let crit = Eq14::new(1.0, (2.0 * c_u).sqrt(), c_u);
        assert!((crit.xi - 1.0).abs() < 1e-15);
        for &dxi in &[1e-7, -1e-7, 1e-4, -1e-4] {
            let near = Eq14::new(1.0, (2.0 * c_u).sqrt() * (1.0 + dxi), c_u);
            for k in 0..40 {
                let t = k as f64 * 0.1;
                let a = crit.response(t, 0.0, 1.0, 2.6);
                let b = near.response(t, 0.0, 1.0, 2.6);
                let tol = 10.0 * dxi.abs() + 1e-12;
                assert!((a.0 - b.0).abs() < tol && (a.2 - b.2).abs() < tol * 10.0);
                assert!(a.0.is_finite() && a.1.is_finite() && a.2.is_finite());
            }
        }
    }

    #[test]
    fn eq14_response_overshoots_only_when_xi_below_one() {
        // From rest at x0 = 0 towards x_max = 2.6 (the seed's Fig. 2 braking phase).
        let over = |c_v: f64, c_u: f64| {
            let b = Eq14::new(2.5, c_v, c_u);
            (0..2000)
                .map(|k| b.response(k as f64 * 0.01, 0.0, 0.0, 2.6).0)
                .fold(f64::NEG_INFINITY, f64::max)
                - 2.6
        };
        assert!(over(1.0, 0.45) <= 1e-12, "ξ > 1 must not overshoot");
        assert!(over(1.0, 0.5) <= 1e-12, "ξ = 1 must not overshoot");
        assert!(over(0.6, 0.45) > 1e-3, "ξ < 1 overshoots");
    }
}
