//! The reference's rate of change for a table with a trend parameter
//! (`cueing.<axis>.reference_trend_s` > 0): the finite difference of the reference the law
//! tracks, tick to tick, through a first-order low-pass of time constant
//! `reference_rate_filter_s` (exact discretisation at the tick dt).

/// First-order filtered rate of the tracked reference. The first tick after a reset reads
/// rate 0 (no previous reference), so a cue always starts from a rate of 0.
#[derive(Clone, Copy, Debug)]
pub(super) struct ReferenceRate {
    /// Filter gain per tick, `1 − e^(−dt/τ)`.
    gain: f64,
    dt_s: f64,
    previous: Option<f64>,
    rate: f64,
}

impl ReferenceRate {
    pub(super) fn new(filter_s: f64, dt_s: f64) -> ReferenceRate {
        ReferenceRate {
            gain: -(-dt_s / filter_s).exp_m1(),
            dt_s,
            previous: None,
            rate: 0.0,
        }
    }

    /// Take this tick's reference; the filtered rate after it.
    pub(super) fn update(&mut self, reference: f64) -> f64 {
        if let Some(p) = self.previous {
            let raw = (reference - p) / self.dt_s;
            self.rate += self.gain * (raw - self.rate);
        }
        self.previous = Some(reference);
        self.rate
    }

    /// The current estimate (no update).
    pub(super) fn rate(&self) -> f64 {
        self.rate
    }

    /// Forget the history (outside the cue): the next update starts from rate 0.
    pub(super) fn reset(&mut self) {
        self.previous = None;
        self.rate = 0.0;
    }
}

/// `rate` cut so that the level a trend of `tau_s` predicts from it, `reference + τ·rate`,
/// lies in `[−limit, limit]` (the reference box). NaN-free inputs give a finite result; no
/// panic on any input (min/max, not clamp).
pub(super) fn cut_to_box(rate: f64, reference: f64, limit: f64, tau_s: f64) -> f64 {
    rate.max((-limit - reference) / tau_s)
        .min((limit - reference) / tau_s)
}

#[cfg(test)]
mod tests {
    use super::{cut_to_box, ReferenceRate};

    #[test]
    fn the_cut_keeps_the_predicted_level_in_the_box() {
        // braking onset: r = −3, r' = −30, τ = 0.3 → −12 predicted; cut to −6
        let rate = cut_to_box(-30.0, -3.0, 6.0, 0.3);
        assert!((rate - (-10.0)).abs() < 1e-12, "{rate}");
        assert!((-3.0 + 0.3 * rate + 6.0).abs() < 1e-12);
        // inside the box: unchanged, either sign
        assert_eq!(cut_to_box(4.0, 1.0, 6.0, 0.3), 4.0);
        assert_eq!(cut_to_box(-4.0, 1.0, 6.0, 0.3), -4.0);
        // a reference beyond the box: the rate may only bring it back
        assert!(cut_to_box(1.0, 7.0, 6.0, 0.3) <= (6.0 - 7.0) / 0.3 + 1e-12);
    }

    #[test]
    fn a_ramp_reads_its_slope_after_the_filter_settles() {
        let dt_s = 1e-3;
        let mut r = ReferenceRate::new(0.05, dt_s);
        assert_eq!(
            r.update(1.0),
            0.0,
            "the first tick has no previous reference"
        );
        let mut rate = 0.0;
        for k in 1..=1000 {
            rate = r.update(1.0 + 4.0 * k as f64 * dt_s);
        }
        // after 1 s = 20 time constants the lag is e^-20 of the step in rate
        assert!((rate - 4.0).abs() < 1e-6, "{rate}");
        assert_eq!(r.rate(), rate);
    }

    #[test]
    fn the_filter_takes_one_time_constant_to_reach_63_percent() {
        let dt_s = 1e-3;
        let mut r = ReferenceRate::new(0.05, dt_s);
        r.update(0.0);
        let mut rate = 0.0;
        for k in 1..=50 {
            rate = r.update(2.0 * k as f64 * dt_s);
        }
        let expected = 2.0 * (1.0 - (-1.0f64).exp());
        assert!((rate - expected).abs() < 1e-9, "{rate} vs {expected}");
    }

    #[test]
    fn a_reset_starts_from_zero_rate() {
        let mut r = ReferenceRate::new(0.05, 1e-3);
        r.update(0.0);
        r.update(1.0);
        assert!(r.rate() > 0.0);
        r.reset();
        assert_eq!(r.rate(), 0.0);
        assert_eq!(r.update(5.0), 0.0);
    }
}
