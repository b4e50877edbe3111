//! The runtime guard of a hexapod: no actuator set-point outside its limits is published.
//!
//! The per-DOF box is proven to keep every actuator in its stroke (docs/hexapod.md), so the
//! guard only fires on a numerical edge or a config whose box was not proven. Then the
//! command is **held safe**: replaced by the last command that passed, at rest (velocities,
//! accelerations and rates 0), and counted; the caller latches `fault`.

use std::fmt;

use super::hexapod::{Actuators, Hexapod, ACTUATORS};
use super::workspace::ActuatorLimits;

/// Columns of a platform command (time, pose, velocities, accelerations, rotation rates and
/// accelerations: docs/protocol.md §2.2).
pub const COMMAND_COLUMNS: usize = 19;
/// The command's columns that are rates of change (`vx` … `yaw_rate`), zeroed to hold.
const MOTION: std::ops::Range<usize> = 7..16;

/// Why one command was held: its time, the actuator that left its limits and its figures.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeldCommand {
    pub t_s: f64,
    /// Actuator index, 0-based.
    pub actuator: usize,
    pub length_m: f64,
    pub rate_m_s: f64,
    pub limits: ActuatorLimits,
}

impl fmt::Display for HeldCommand {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let l = &self.limits;
        write!(
            f,
            "t={:.3} s: actuator {} length {:.4} m, rate {:.4} m/s (limits [{}, {}] m, {} m/s)",
            self.t_s,
            self.actuator + 1,
            self.length_m,
            self.rate_m_s,
            l.length_min_m,
            l.length_max_m,
            l.velocity_m_s
        )
    }
}

/// Inverse kinematics and limit check of every command, holding the last safe one.
#[derive(Clone, Debug)]
pub struct ActuatorGuard {
    hexapod: Hexapod,
    limits: ActuatorLimits,
    /// The last command that passed, at rest.
    safe: Option<[f64; COMMAND_COLUMNS]>,
    held: u64,
}

/// Pose `x, y, z, roll, pitch, yaw` and its rate from a command row.
fn pose_and_rate(row: &[f64; COMMAND_COLUMNS]) -> ([f64; 6], [f64; 6]) {
    let pose = std::array::from_fn(|j| row[1 + j]);
    let rate = std::array::from_fn(|j| if j < 3 { row[7 + j] } else { row[10 + j] });
    (pose, rate)
}

impl ActuatorGuard {
    pub fn new(hexapod: Hexapod, limits: ActuatorLimits) -> ActuatorGuard {
        ActuatorGuard {
            hexapod,
            limits,
            safe: None,
            held: 0,
        }
    }

    pub fn limits(&self) -> ActuatorLimits {
        self.limits
    }

    /// Commands held so far.
    pub fn held(&self) -> u64 {
        self.held
    }

    /// The `rails` field of an `ActuatorCommand`: bit 0 rails carry x, bit 1 y.
    pub fn rails_bits(&self) -> u8 {
        let [x, y] = self.hexapod.rails_xy();
        u8::from(x) | (u8::from(y) << 1)
    }

    /// Rail set-points `x, y, x_rate, y_rate` of a command (0 where no rail).
    pub fn rail(&self, row: &[f64; COMMAND_COLUMNS]) -> [f64; 4] {
        let [x, y] = self.hexapod.rails_xy();
        let pick = |on: bool, v: f64| if on { v } else { 0.0 };
        [
            pick(x, row[1]),
            pick(y, row[2]),
            pick(x, row[7]),
            pick(y, row[8]),
        ]
    }

    fn solve(&self, row: &[f64; COMMAND_COLUMNS], out: &mut Actuators) {
        let (pose, rate) = pose_and_rate(row);
        self.hexapod.solve(&pose, &rate, out);
    }

    /// The first actuator outside its limits (a length first, then a speed), if any.
    fn violation(&self, a: &Actuators) -> Option<usize> {
        let l = &self.limits;
        let bad_length = |x: f64| !(l.length_min_m..=l.length_max_m).contains(&x);
        let bad_rate = |v: f64| v.is_nan() || v.abs() > l.velocity_m_s;
        (0..ACTUATORS)
            .find(|&i| bad_length(a.length_m[i]))
            .or_else(|| (0..ACTUATORS).find(|&i| bad_rate(a.rate_m_s[i])))
    }

    /// Check `row` and write the actuators of what may be published into `out`. A row whose
    /// actuators leave their limits is replaced by the last safe command at rest (its time
    /// kept; neutral if none passed yet) and the reason is returned.
    pub fn check(
        &mut self,
        row: &mut [f64; COMMAND_COLUMNS],
        out: &mut Actuators,
    ) -> Option<HeldCommand> {
        self.solve(row, out);
        let Some(i) = self.violation(out) else {
            let mut safe = *row;
            safe[MOTION].fill(0.0);
            self.safe = Some(safe);
            return None;
        };
        let why = HeldCommand {
            t_s: row[0],
            actuator: i,
            length_m: out.length_m[i],
            rate_m_s: out.rate_m_s[i],
            limits: self.limits,
        };
        let mut held = self.safe.unwrap_or([0.0; COMMAND_COLUMNS]);
        held[0] = row[0];
        *row = held;
        self.held += 1;
        self.solve(row, out);
        Some(why)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::symmetric;

    fn guard() -> ActuatorGuard {
        let (base, platform) = symmetric::symmetric_joints(0.9, 10.0, 0.6, 10.0);
        let hexapod = Hexapod::new(base, platform, 1.1, [false, false]).unwrap();
        let mut a = Actuators::default();
        hexapod.solve(&[0.0; 6], &[0.0; 6], &mut a);
        let neutral = a.length_m[0];
        ActuatorGuard::new(
            hexapod,
            ActuatorLimits {
                length_min_m: neutral - 0.1,
                length_max_m: neutral + 0.1,
                velocity_m_s: 0.5,
            },
        )
    }

    fn row(t_s: f64, z_m: f64, vz_m_s: f64) -> [f64; COMMAND_COLUMNS] {
        let mut r = [0.0; COMMAND_COLUMNS];
        r[0] = t_s;
        r[3] = z_m;
        r[9] = vz_m_s;
        r
    }

    #[test]
    fn commands_outside_the_strokes_are_held_at_the_last_safe_pose_at_rest() {
        let mut g = guard();
        let lim = g.limits();
        let mut out = Actuators::default();
        let inputs = [
            row(0.000, 0.0, 0.0),
            row(0.001, 0.05, 0.1), // inside
            row(0.002, 0.6, 0.0),  // 60 cm of heave: out of the stroke
            row(0.003, f64::NAN, 0.0),
            row(0.004, 0.0, 2.0), // too fast
            row(0.005, 0.0, 0.0),
        ];
        let mut reasons = Vec::new();
        for input in inputs {
            let mut r = input;
            if let Some(why) = g.check(&mut r, &mut out) {
                reasons.push(why);
                assert_eq!(r[0], input[0], "the held command keeps its time");
                assert_eq!((r[3], r[9]), (0.05, 0.0), "last safe pose, at rest");
            } else {
                assert_eq!(r, input, "a safe command passes unchanged");
            }
            for i in 0..ACTUATORS {
                assert!((lim.length_min_m..=lim.length_max_m).contains(&out.length_m[i]));
                assert!(out.rate_m_s[i].abs() <= lim.velocity_m_s);
            }
        }
        assert_eq!(g.held(), 3);
        assert_eq!(reasons.len(), 3);
        let text = reasons[0].to_string();
        assert!(text.starts_with("t=0.002 s: actuator "), "{text}");
        assert!(reasons[1].length_m.is_nan());
        assert!(reasons[2].rate_m_s.abs() > lim.velocity_m_s);
    }

    #[test]
    fn a_first_unsafe_command_is_held_at_neutral() {
        let mut g = guard();
        let mut out = Actuators::default();
        let mut r = row(0.5, 1.0, 0.0);
        assert!(g.check(&mut r, &mut out).is_some());
        let mut neutral = [0.0; COMMAND_COLUMNS];
        neutral[0] = 0.5;
        assert_eq!(r, neutral);
    }

    #[test]
    fn rails_carry_x_and_y_only_when_configured() {
        let (base, platform) = symmetric::symmetric_joints(0.9, 10.0, 0.6, 10.0);
        let hexapod = Hexapod::new(base, platform, 1.1, [true, false]).unwrap();
        let g = ActuatorGuard::new(
            hexapod,
            ActuatorLimits {
                length_min_m: 0.5,
                length_max_m: 2.0,
                velocity_m_s: 1.0,
            },
        );
        let mut r = [0.0; COMMAND_COLUMNS];
        (r[1], r[2], r[7], r[8]) = (0.3, 0.2, 0.4, 0.1);
        assert_eq!(g.rails_bits(), 1);
        assert_eq!(g.rail(&r), [0.3, 0.0, 0.4, 0.0]);
    }
}
