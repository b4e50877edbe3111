//! The ideal platform: one double integrator per DOF (seed II.D, eq. 16 with dt = tick).

/// State of one DOF: position (m or rad) and velocity (m/s or rad/s).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DofState {
    /// Position or angle.
    pub pos: f64,
    /// Velocity or rate.
    pub vel: f64,
}

impl DofState {
    /// Integrate exactly over `dt_s` with the acceleration `acc` held constant (zero-order
    /// hold): `pos += vel·dt + ½·acc·dt²`, `vel += acc·dt`.
    #[inline]
    pub fn step(&mut self, acc: f64, dt_s: f64) {
        self.pos += self.vel * dt_s + 0.5 * acc * dt_s * dt_s;
        self.vel += acc * dt_s;
    }

    /// The state after `step(acc, dt_s)`, without changing `self`.
    #[inline]
    pub fn next(self, acc: f64, dt_s: f64) -> DofState {
        let mut s = self;
        s.step(acc, dt_s);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::DofState;

    #[test]
    fn constant_acceleration_is_integrated_exactly() {
        let mut s = DofState::default();
        let dt = 1e-3;
        for _ in 0..1000 {
            s.step(2.0, dt);
        }
        // x = ½ a t², v = a t at t = 1 s (to rounding).
        assert!((s.pos - 1.0).abs() < 1e-12, "{}", s.pos);
        assert!((s.vel - 2.0).abs() < 1e-12, "{}", s.vel);
    }
}
