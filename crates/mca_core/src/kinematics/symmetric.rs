//! The joints of a hexapod with three-fold symmetry, the usual driving-simulator layout.

use super::hexapod::{Vec3, ACTUATORS};

/// Base joint pairs at `120°·k ± base_gap_deg` on a circle of `base_radius_m`, platform
/// joint pairs at `120°·k + 60° ∓ platform_gap_deg` on a circle of `platform_radius_m`
/// (both in their frame's `z = 0` plane); base joint `120°·k + base_gap_deg` is joined to
/// platform joint `120°·k + 60° − platform_gap_deg` (the usual zig-zag). Returns
/// `(base_joints, platform_joints)`.
pub fn symmetric_joints(
    base_radius_m: f64,
    base_gap_deg: f64,
    platform_radius_m: f64,
    platform_gap_deg: f64,
) -> ([Vec3; ACTUATORS], [Vec3; ACTUATORS]) {
    let mut base = [[0.0; 3]; ACTUATORS];
    let mut platform = [[0.0; 3]; ACTUATORS];
    for i in 0..ACTUATORS {
        let k = (i / 2) as f64;
        let s = if i % 2 == 1 { 1.0 } else { -1.0 };
        let b = (120.0 * k + s * base_gap_deg).to_radians();
        let p = (120.0 * k + s * (60.0 - platform_gap_deg)).to_radians();
        base[i] = [base_radius_m * b.cos(), base_radius_m * b.sin(), 0.0];
        platform[i] = [
            platform_radius_m * p.cos(),
            platform_radius_m * p.sin(),
            0.0,
        ];
    }
    (base, platform)
}
