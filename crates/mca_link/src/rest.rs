//! The command stream at rest: while the supervisor is idle or latched in fault and the
//! command does not change, a platform gains nothing from a command every tick, and each
//! put costs the server's and the platform's CPU. Such commands are published as a
//! heartbeat, every `period_ticks`; any change (the state, a newly applied input sample, any
//! column but `t` by more than [`REST_TOLERANCE`] from the last published command) is
//! published at once, and every command of the other states is published. So the first
//! command that used a sample goes out at its tick in every state: the heartbeat only thins
//! a stream that says nothing new (no input, no motion).

use mca_core::supervisor::SupervisorState;

/// The largest difference of a column (SI units: m, m/s, rad...) that is no change. After a
/// park the velocities decay towards zero without ever reaching it (1e-100 m/s and less):
/// far below what any actuator resolves, and compared with the last *published* command, so
/// the platform's held command never drifts further than this from the server's.
pub const REST_TOLERANCE: f64 = 1e-9;

/// Decides, tick by tick, which commands at rest are published (one thread at a time).
#[derive(Clone, Debug)]
pub struct RestHeartbeat {
    period_ticks: u64,
    /// The last published command: its state, its input sample, its columns after `t`, its
    /// tick.
    last: Option<(SupervisorState, u64, [f64; 18], u64)>,
}

impl RestHeartbeat {
    /// A heartbeat of one command in `period_ticks` at rest (1 = every command).
    pub fn new(period_ticks: u64) -> RestHeartbeat {
        RestHeartbeat {
            period_ticks: period_ticks.max(1),
            last: None,
        }
    }

    /// True when the command of tick `tick`, which used the input sample `input_seq`, is to be
    /// published (and is then the last one).
    pub fn admit(
        &mut self,
        state: SupervisorState,
        tick: u64,
        input_seq: u64,
        row: &[f64; 19],
    ) -> bool {
        let mut cols = [0.0; 18];
        cols.copy_from_slice(&row[1..]);
        let at_rest = matches!(state, SupervisorState::Idle | SupervisorState::Fault);
        let publish = match &self.last {
            Some((s, q, c, t)) if at_rest && *s == state && *q == input_seq && same(c, &cols) => {
                tick.wrapping_sub(*t) >= self.period_ticks
            }
            _ => true,
        };
        if publish {
            self.last = Some((state, input_seq, cols, tick));
        }
        publish
    }
}

/// Every column within [`REST_TOLERANCE`] (a NaN is the same only as the same NaN).
fn same(a: &[f64; 18], b: &[f64; 18]) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (x - y).abs() <= REST_TOLERANCE || x.to_bits() == y.to_bits())
}

#[cfg(test)]
mod tests {
    use super::*;
    use SupervisorState::{Engaging, Fault, Idle, Running};

    fn row(t: f64, x: f64) -> [f64; 19] {
        let mut r = [0.0; 19];
        r[0] = t;
        r[1] = x;
        r
    }

    #[test]
    fn an_unchanged_command_at_rest_is_a_heartbeat() {
        let mut h = RestHeartbeat::new(10);
        let sent: Vec<u64> = (0..35)
            .filter(|&k| h.admit(Idle, k, 0, &row(k as f64 * 1e-3, 0.0)))
            .collect();
        assert_eq!(sent, [0, 10, 20, 30]); // `t` alone is no change
    }

    #[test]
    fn a_change_or_a_moving_state_is_published_at_once() {
        let mut h = RestHeartbeat::new(10);
        assert!(h.admit(Idle, 0, 0, &row(0.0, 0.0)));
        assert!(!h.admit(Idle, 1, 0, &row(0.001, 0.0)));
        assert!(h.admit(Idle, 2, 0, &row(0.002, 0.5))); // a column changed
        assert!(h.admit(Engaging, 3, 0, &row(0.003, 0.5))); // the state changed
        for k in 4..30 {
            assert!(
                h.admit(Running, k, 0, &row(0.0, 0.5)),
                "running: every command"
            );
        }
        assert!(h.admit(Fault, 30, 0, &row(0.0, 0.5)));
        assert!(!h.admit(Fault, 31, 0, &row(0.0, 0.5)));
        assert!(h.admit(Fault, 32, 0, &row(0.0, f64::NAN)));
        assert!(!h.admit(Fault, 33, 0, &row(0.0, f64::NAN)));
        assert!(h.admit(Fault, 34, 0, &row(0.0, 0.0)));
    }

    #[test]
    fn a_decay_below_the_tolerance_is_no_change_and_cannot_drift_past_it() {
        let mut h = RestHeartbeat::new(1000);
        assert!(h.admit(Idle, 0, 0, &row(0.0, 1e-113)));
        assert!(!h.admit(Idle, 1, 0, &row(0.0, -0.0)));
        // creeping by 0.3 tolerance per tick: published each time it adds up to more
        let sent: Vec<u64> = (2..15)
            .filter(|&k| h.admit(Idle, k, 0, &row(0.0, k as f64 * 0.3 * REST_TOLERANCE)))
            .collect();
        assert_eq!(sent, [4, 8, 12]);
    }

    #[test]
    fn a_newly_applied_sample_is_published_at_once_even_at_rest() {
        let mut h = RestHeartbeat::new(10);
        assert!(h.admit(Idle, 0, 7, &row(0.0, 0.0)));
        assert!(!h.admit(Idle, 1, 7, &row(0.0, 0.0)));
        assert!(
            h.admit(Idle, 2, 8, &row(0.0, 0.0)),
            "sample 8 is echoed at its tick"
        );
        assert!(!h.admit(Idle, 3, 8, &row(0.0, 0.0)));
    }

    #[test]
    fn a_period_of_one_publishes_every_command() {
        let mut h = RestHeartbeat::new(0);
        assert!((0..20).all(|k| h.admit(Idle, k, 0, &row(0.0, 0.0))));
    }
}
