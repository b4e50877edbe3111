//! A symmetric driving hexapod and a seeded generator, shared by the hexapod tests.
#![allow(dead_code)] // each test binary uses a subset

pub use mca_core::kinematics::symmetric::symmetric_joints;
use mca_core::kinematics::workspace::ActuatorLimits;
use mca_core::kinematics::Hexapod;

/// The driving hexapod of `examples/hexapod.toml`.
pub fn driving_hexapod(rails: bool) -> Hexapod {
    let (base, platform) = symmetric_joints(1.1, 10.0, 0.7, 10.0);
    Hexapod::new(base, platform, 1.1, [rails, rails]).expect("valid geometry")
}

/// Its actuator limits.
pub const LIMITS: ActuatorLimits = ActuatorLimits {
    length_min_m: 1.0,
    length_max_m: 1.65,
    velocity_m_s: 0.6,
};

/// SplitMix64, seeded: uniform draws for the sampling checks.
pub struct Rng(pub u64);

impl Rng {
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in `[-half, half]`, with one draw in 16 pinned to an end (the box faces and
    /// corners are where limits bind).
    pub fn symmetric(&mut self, half: f64) -> f64 {
        let u = self.uniform();
        if self.uniform() < 1.0 / 16.0 {
            if u < 0.5 {
                -half
            } else {
                half
            }
        } else {
            (2.0 * u - 1.0) * half
        }
    }
}

/// The example's configured proportions: pose half-widths (m, rad) and rates (m/s, rad/s).
pub fn example_shape() -> mca_core::kinematics::workspace::DofBox {
    let deg = |d: f64| d.to_radians();
    mca_core::kinematics::workspace::DofBox {
        pose: [0.25, 0.25, 0.18, deg(18.0), deg(18.0), deg(22.0)],
        rate: [0.5, 0.5, 0.4, deg(30.0), deg(30.0), deg(35.0)],
    }
}
