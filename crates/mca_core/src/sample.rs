//! The data that crosses the core's boundary: input samples, commands, per-tick diagnostics.

use crate::config::Limits;
use crate::supervisor::SupervisorState;

/// One vehicle motion message (ISO 8855 body axes).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VehicleSample {
    /// Strictly increasing per sender; duplicates and older ones are rejected.
    pub seq: u64,
    /// Sender time stamp (s).
    pub t_s: f64,
    /// Specific force ax, ay, az (m/s², az ≈ +9.81 at rest).
    pub specific_force_m_s2: [f64; 3],
    /// Angular rates p, q, r (rad/s).
    pub angular_rate_rad_s: [f64; 3],
}

/// Columns of a platform command (the offline cueing CSV contract), in row order.
pub const COMMAND_COLUMNS: [&str; 19] = [
    "t",
    "x",
    "y",
    "z",
    "roll",
    "pitch",
    "yaw",
    "vx",
    "vy",
    "vz",
    "ax",
    "ay",
    "az",
    "roll_rate",
    "pitch_rate",
    "yaw_rate",
    "fx",
    "fy",
    "fz",
];

/// Column indices of [`COMMAND_COLUMNS`].
pub mod col {
    /// Tick time (s).
    pub const T: usize = 0;
    /// Position x, y, z (m): `POS + i`.
    pub const POS: usize = 1;
    /// Angles roll, pitch, yaw (rad): `ANGLE + i`.
    pub const ANGLE: usize = 4;
    /// Linear velocity (m/s): `VEL + i`.
    pub const VEL: usize = 7;
    /// Linear acceleration (m/s²): `ACC + i`.
    pub const ACC: usize = 10;
    /// Angular rates roll, pitch, yaw (rad/s): `RATE + i`.
    pub const RATE: usize = 13;
    /// Specific force on the platform fx, fy, fz (m/s²): `FORCE + i`.
    pub const FORCE: usize = 16;
}

/// One platform command: the state at the tick time and the acceleration applied from it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PlatformCommand {
    /// In [`COMMAND_COLUMNS`] order; `t` = tick time (s).
    pub row: [f64; 19],
}

impl PlatformCommand {
    /// Check the row against the limits: every value finite; |position|, |velocity|,
    /// |acceleration| of x, y, z; |angle|, |rate| of roll, pitch, yaw; and, given the previous
    /// tick's command, |angular acceleration| = |Δrate|/dt (with 1e-9 relative slack for the
    /// rounding of the difference). The error names the column.
    pub fn check_limits(
        &self,
        prev: Option<&PlatformCommand>,
        limits: &Limits,
        dt_s: f64,
    ) -> Result<(), String> {
        let r = &self.row;
        if let Some(i) = r.iter().position(|x| !x.is_finite()) {
            return Err(format!("{} = {} is not finite", COMMAND_COLUMNS[i], r[i]));
        }
        let lin = [limits.surge, limits.sway, limits.heave];
        let rot = [limits.roll, limits.pitch, limits.yaw];
        let check = |c: usize, v: f64, max: f64| {
            if v.abs() <= max {
                Ok(())
            } else {
                Err(format!("{} = {v} exceeds {max}", COMMAND_COLUMNS[c]))
            }
        };
        for k in 0..3 {
            check(col::POS + k, r[col::POS + k], lin[k].pos_max)?;
            check(col::VEL + k, r[col::VEL + k], lin[k].vel_max)?;
            check(col::ACC + k, r[col::ACC + k], lin[k].acc_max)?;
            check(col::ANGLE + k, r[col::ANGLE + k], rot[k].pos_max)?;
            check(col::RATE + k, r[col::RATE + k], rot[k].vel_max)?;
            if let Some(p) = prev {
                let acc = (r[col::RATE + k] - p.row[col::RATE + k]) / dt_s;
                check(col::RATE + k, acc, rot[k].acc_max * (1.0 + 1e-9) + 1e-9)
                    .map_err(|e| format!("d/dt {e}"))?;
            }
        }
        Ok(())
    }
}

/// Diagnostics of one tick.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TickInfo {
    /// Tick index since start.
    pub tick: u64,
    /// Supervisor state after this tick.
    pub state: SupervisorState,
    /// Seq of the latest accepted sample used by this tick (0 = none).
    pub input_seq: u64,
    /// Region per cueing axis (surge, sway, heave, yaw); -1 = no table used this tick.
    pub region: [i32; 4],
    /// False = the fallback region was used (θ outside the feasible set).
    pub inside: [bool; 4],
    /// `saturation::Bound` that clamped the linear DOF of each axis (as u8).
    pub active_bound: [u8; 4],
    /// Same for the tilt DOF of surge, sway.
    pub tilt_bound: [u8; 2],
}

/// Why a sample was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RejectReason {
    /// A NaN or an infinity in the time stamp or a value.
    NonFinite,
    /// The magnitude (Euclidean norm) of the specific force or of the angular rate above
    /// the configured maximum.
    OutOfRange,
    /// Same seq as the last accepted sample.
    Duplicate,
    /// Seq older than the last accepted sample.
    OutOfOrder,
}

/// Outcome of `Cueing::push_input`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputVerdict {
    /// Taken; it is the reference from the next tick on.
    Accepted,
    /// Dropped and counted; the previous reference is held.
    Rejected(RejectReason),
}

/// Running counts since start.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Samples accepted.
    pub accepted: u64,
    /// Samples rejected as non-finite.
    pub rejected_nonfinite: u64,
    /// Samples rejected as out of range.
    pub rejected_range: u64,
    /// Samples rejected as duplicate or out of order.
    pub rejected_order: u64,
    /// Ticks on which at least one axis used the fallback region.
    pub fallback_ticks: u64,
    /// Ticks done.
    pub ticks: u64,
}

/// Check one sample against the limits and the last accepted seq (None = none yet).
/// Order: non-finite, then out of range, then duplicate / out of order.
///
/// The range check bounds the magnitude of each vector, `|f| = √(fx² + fy² + fz²)` and
/// `|ω|`, not each component: a plausibility check of a physical quantity must not depend
/// on the frame's orientation (per component, a vector along a diagonal would pass with
/// √3 times the limit).
pub fn validate(
    s: &VehicleSample,
    last_seq: Option<u64>,
    max_specific_force_m_s2: f64,
    max_angular_rate_rad_s: f64,
) -> InputVerdict {
    let f = &s.specific_force_m_s2;
    let w = &s.angular_rate_rad_s;
    let verdict = if !(s.t_s.is_finite() && f.iter().chain(w).all(|x| x.is_finite())) {
        Some(RejectReason::NonFinite)
    } else if norm(f) > max_specific_force_m_s2 || norm(w) > max_angular_rate_rad_s {
        Some(RejectReason::OutOfRange)
    } else {
        match last_seq {
            Some(last) if s.seq == last => Some(RejectReason::Duplicate),
            Some(last) if s.seq < last => Some(RejectReason::OutOfOrder),
            _ => None,
        }
    };
    verdict.map_or(InputVerdict::Accepted, InputVerdict::Rejected)
}

fn norm(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(f: [f64; 3], w: [f64; 3]) -> VehicleSample {
        VehicleSample {
            seq: 1,
            t_s: 0.0,
            specific_force_m_s2: f,
            angular_rate_rad_s: w,
        }
    }

    #[test]
    fn range_check_bounds_the_magnitude_not_each_component() {
        let ok = InputVerdict::Accepted;
        let range = InputVerdict::Rejected(RejectReason::OutOfRange);
        let v = |f: [f64; 3], w: [f64; 3]| validate(&sample(f, w), None, 30.0, 10.0);
        // 20 m/s² on each axis: every component is below 30, the magnitude 34.6 is not
        assert_eq!(v([20.0, 20.0, 20.0], [0.0; 3]), range);
        assert_eq!(v([0.0, -29.9, 0.0], [0.0; 3]), ok);
        assert_eq!(v([18.0, 0.0, 24.0], [0.0; 3]), ok);
        assert_eq!(v([18.0, 0.1, 24.0], [0.0; 3]), range);
        assert_eq!(v([0.0; 3], [6.0, 0.0, -8.0]), ok);
        assert_eq!(v([0.0; 3], [6.0, 6.0, 6.0]), range);
    }
}
