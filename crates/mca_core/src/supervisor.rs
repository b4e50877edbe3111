//! The safety state machine (DESIGN.md §4):
//! `Idle → Engaging → Running → Parking → Idle`, and a latched `Fault`.
//!
//! | from | request / event | to |
//! |---|---|---|
//! | Idle | Engage | Engaging (ramp of the reference from neutral over `engage_time_s`) |
//! | Engaging | ramp done | Running |
//! | Engaging, Running | Park, or no accepted input for `stale_timeout_s` | Parking |
//! | Parking | at neutral, or `park_time_s` elapsed | Idle |
//! | any | EStop | Fault (fastest stop within limits) |
//! | Fault | Reset | Idle |
//!
//! Park while Parking and EStop while Fault are accepted as no-ops (idempotent); every other
//! request not in the table is `CoreError::Transition`. A new supervisor comes up Idle
//! (or Running for unsupervised offline cueing). Time is counted in ticks.
//!
//! **Hold, then act** on a gap in the input: while Engaging or Running, the cue follows the
//! last accepted reference unchanged for the first half of `stale_timeout_s` (a host stall
//! or a late frame changes nothing), then that reference decays to zero along a raised
//! cosine over the second half ([`Supervisor::hold_weight`]), and at the timeout the
//! supervisor parks. Every transition records why ([`TransitionCause`]).

use std::f64::consts::PI;
use std::fmt;

use crate::config::SupervisorParams;
use crate::CoreError;

/// Supervisor state (u8 on the wire and in logs).
#[repr(u8)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SupervisorState {
    /// At rest, holding still; waits for Engage.
    #[default]
    Idle = 0,
    /// Ramping the cue in from neutral.
    Engaging = 1,
    /// Cueing.
    Running = 2,
    /// Soft stop and return to neutral.
    Parking = 3,
    /// Latched after an e-stop; needs Reset.
    Fault = 4,
}

/// An operator request.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ControlRequest {
    /// Idle → Engaging.
    Engage,
    /// Engaging/Running → Parking.
    Park,
    /// Any → Fault.
    EStop,
    /// Fault → Idle.
    Reset,
}

impl SupervisorState {
    /// The name of the Python API and the logs: `idle`, `engaging`, `running`, `parking`,
    /// `fault`.
    pub fn name(self) -> &'static str {
        match self {
            SupervisorState::Idle => "idle",
            SupervisorState::Engaging => "engaging",
            SupervisorState::Running => "running",
            SupervisorState::Parking => "parking",
            SupervisorState::Fault => "fault",
        }
    }
}

impl ControlRequest {
    /// The name of the Python API and the logs: `engage`, `park`, `estop`, `reset`.
    pub fn name(self) -> &'static str {
        match self {
            ControlRequest::Engage => "engage",
            ControlRequest::Park => "park",
            ControlRequest::EStop => "estop",
            ControlRequest::Reset => "reset",
        }
    }
}

/// Why the supervisor entered its current state (the reason each state change carries).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TransitionCause {
    /// The state a new supervisor comes up in.
    Start,
    /// An operator request (engage, park, e-stop, reset).
    Requested(ControlRequest),
    /// No accepted input for `input_age_s` while Engaging or Running.
    StaleInput {
        /// Time since the last accepted input (or the engage), s.
        input_age_s: f64,
    },
    /// The engage ramp is complete.
    EngageDone,
    /// Parking reached neutral.
    AtNeutral,
    /// Parking lasted `park_time_s` without reaching neutral.
    ParkTimeout,
}

impl fmt::Display for TransitionCause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TransitionCause::Start => write!(f, "start"),
            TransitionCause::Requested(ControlRequest::EStop) => write!(f, "e-stop requested"),
            TransitionCause::Requested(r) => write!(f, "{} requested", r.name()),
            TransitionCause::StaleInput { input_age_s } => {
                write!(f, "stale input for {:.0} ms", input_age_s * 1e3)
            }
            TransitionCause::EngageDone => write!(f, "engage ramp done"),
            TransitionCause::AtNeutral => write!(f, "at neutral"),
            TransitionCause::ParkTimeout => write!(f, "park time elapsed"),
        }
    }
}

/// The state machine and its timers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Supervisor {
    state: SupervisorState,
    entered_tick: u64,
    /// Tick of the last Engage: input counts as fresh from then on.
    engaged_tick: u64,
    engage_ticks: f64,
    park_ticks: f64,
    stale_ticks: f64,
    /// False for offline cueing: input never goes stale.
    supervised: bool,
    dt_s: f64,
    cause: TransitionCause,
}

impl Supervisor {
    /// A supervisor ticking every `dt_s`; `Idle` if `supervised`, else `Running`.
    pub fn new(p: &SupervisorParams, dt_s: f64, supervised: bool) -> Supervisor {
        Supervisor {
            state: if supervised {
                SupervisorState::Idle
            } else {
                SupervisorState::Running
            },
            entered_tick: 0,
            engaged_tick: 0,
            engage_ticks: (p.engage_time_s / dt_s).max(1.0),
            park_ticks: p.park_time_s / dt_s,
            stale_ticks: p.stale_timeout_s / dt_s,
            supervised,
            dt_s,
            cause: TransitionCause::Start,
        }
    }

    /// Current state.
    pub fn state(&self) -> SupervisorState {
        self.state
    }

    /// Tick at which the current state was entered.
    pub fn entered_tick(&self) -> u64 {
        self.entered_tick
    }

    /// Why the current state was entered.
    pub fn cause(&self) -> TransitionCause {
        self.cause
    }

    /// Ticks since input was last fresh: the latest accepted sample's tick, or the engage if
    /// later (input counts as fresh from the engage on).
    fn input_age_ticks(&self, tick: u64, last_input_tick: Option<u64>) -> u64 {
        let fresh = last_input_tick.map_or(self.engaged_tick, |t| t.max(self.engaged_tick));
        tick - fresh.min(tick)
    }

    /// The weight of the held reference at `tick` (hold, then act): 1 while the input is
    /// younger than half of `stale_timeout_s`, then `½(1 + cos(π·s))` with `s` going from 0
    /// to 1 over the second half, 0 from the timeout on. 1 outside Engaging/Running and for
    /// offline cueing.
    pub fn hold_weight(&self, tick: u64, last_input_tick: Option<u64>) -> f64 {
        use SupervisorState as S;
        if !self.supervised || !matches!(self.state, S::Engaging | S::Running) {
            return 1.0;
        }
        let age = self.input_age_ticks(tick, last_input_tick) as f64;
        let hold = 0.5 * self.stale_ticks;
        if age <= hold {
            1.0
        } else if age >= self.stale_ticks {
            0.0
        } else {
            0.5 * (1.0 + (PI * (age - hold) / (self.stale_ticks - hold)).cos())
        }
    }

    fn enter(&mut self, s: SupervisorState, tick: u64) {
        self.state = s;
        self.entered_tick = tick;
    }

    /// Apply an operator request at `tick`; a state change records the request as its cause.
    pub fn request(&mut self, req: ControlRequest, tick: u64) -> Result<(), CoreError> {
        let before = self.state;
        self.apply_request(req, tick)?;
        if self.state != before {
            self.cause = TransitionCause::Requested(req);
        }
        Ok(())
    }

    fn apply_request(&mut self, req: ControlRequest, tick: u64) -> Result<(), CoreError> {
        use ControlRequest as R;
        use SupervisorState as S;
        match (req, self.state) {
            (R::EStop, S::Fault) | (R::Park, S::Parking) => Ok(()),
            (R::EStop, _) => {
                self.enter(S::Fault, tick);
                Ok(())
            }
            (R::Engage, S::Idle) => {
                self.enter(S::Engaging, tick);
                self.engaged_tick = tick;
                Ok(())
            }
            (R::Park, S::Engaging | S::Running) => {
                self.enter(S::Parking, tick);
                Ok(())
            }
            (R::Reset, S::Fault) => {
                self.enter(S::Idle, tick);
                Ok(())
            }
            (r, s) => Err(CoreError::Transition {
                request: r.name(),
                state: s.name(),
            }),
        }
    }

    /// Timed transitions at the start of `tick`. `last_input_tick` = tick of the latest
    /// accepted sample (None = none yet); `at_neutral` = every DOF at rest at neutral;
    /// `check_stale` = false for offline cueing.
    pub fn update(
        &mut self,
        tick: u64,
        last_input_tick: Option<u64>,
        at_neutral: bool,
        check_stale: bool,
    ) {
        use SupervisorState as S;
        let since = (tick - self.entered_tick) as f64;
        match self.state {
            S::Engaging | S::Running => {
                // Input counts as fresh from the engage on (not from the Running entry, so
                // that the ramp's end does not restart the stale timer).
                let age = self.input_age_ticks(tick, last_input_tick);
                if check_stale && age as f64 > self.stale_ticks {
                    self.enter(S::Parking, tick);
                    self.cause = TransitionCause::StaleInput {
                        input_age_s: age as f64 * self.dt_s,
                    };
                } else if self.state == S::Engaging && since >= self.engage_ticks {
                    self.enter(S::Running, tick);
                    self.cause = TransitionCause::EngageDone;
                }
            }
            S::Parking if at_neutral || since >= self.park_ticks => {
                self.enter(S::Idle, tick);
                self.cause = if at_neutral {
                    TransitionCause::AtNeutral
                } else {
                    TransitionCause::ParkTimeout
                };
            }
            _ => {}
        }
    }

    /// Engage ramp factor in [0, 1] (1 outside Engaging).
    pub fn ramp(&self, tick: u64) -> f64 {
        if self.state == SupervisorState::Engaging {
            ((tick - self.entered_tick) as f64 / self.engage_ticks).clamp(0.0, 1.0)
        } else {
            1.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ControlRequest as R;
    use SupervisorState as S;

    fn params() -> SupervisorParams {
        SupervisorParams {
            stale_timeout_s: 0.03,
            engage_time_s: 2.0,
            park_time_s: 4.0,
            max_specific_force_m_s2: 30.0,
            max_angular_rate_rad_s: 10.0,
        }
    }

    #[test]
    fn full_cycle_with_timed_transitions() {
        let mut s = Supervisor::new(&params(), 1e-3, true);
        assert_eq!(s.state(), S::Idle);
        s.request(R::Engage, 10).unwrap();
        assert_eq!(s.state(), S::Engaging);
        assert_eq!(s.ramp(1010), 0.5);
        s.update(1009, Some(1000), false, true);
        assert_eq!(s.state(), S::Engaging);
        s.update(2010, Some(2000), false, true);
        assert_eq!(s.state(), S::Running);
        s.request(R::Park, 3000).unwrap();
        assert_eq!(s.state(), S::Parking);
        s.update(3001, Some(3000), false, true);
        assert_eq!(s.state(), S::Parking);
        s.update(3002, Some(3000), true, true);
        assert_eq!(s.state(), S::Idle);
    }

    #[test]
    fn parking_ends_after_park_time_even_off_neutral() {
        let mut s = Supervisor::new(&params(), 1e-3, true);
        s.request(R::Engage, 0).unwrap();
        s.request(R::Park, 5).unwrap();
        s.update(4004, None, false, false);
        assert_eq!(s.state(), S::Parking);
        s.update(4005, None, false, false);
        assert_eq!(s.state(), S::Idle);
    }

    #[test]
    fn stale_input_parks_while_running_and_engaging() {
        let mut s = Supervisor::new(&params(), 1e-3, true);
        s.request(R::Engage, 100).unwrap();
        // No input at all: stale 30 ms after the engage.
        s.update(130, None, false, true);
        assert_eq!(s.state(), S::Engaging);
        s.update(131, None, false, true);
        assert_eq!(s.state(), S::Parking);
        // The stale timer runs across the end of the ramp: last input at 1990, Running from
        // 2000, stale at 2021 (not 2031).
        let mut s = Supervisor::new(&params(), 1e-3, true);
        s.request(R::Engage, 0).unwrap();
        s.update(2000, Some(1990), false, true);
        assert_eq!(s.state(), S::Running);
        s.update(2020, Some(1990), false, true);
        assert_eq!(s.state(), S::Running);
        s.update(2021, Some(1990), false, true);
        assert_eq!(s.state(), S::Parking);
        // Offline cueing never goes stale.
        let mut s = Supervisor::new(&params(), 1e-3, false);
        assert_eq!(s.state(), S::Running);
        s.update(1_000_000, None, false, false);
        assert_eq!(s.state(), S::Running);
    }

    #[test]
    fn estop_latches_until_reset_and_invalid_requests_are_errors() {
        for start in [S::Idle, S::Engaging, S::Running, S::Parking] {
            let mut s = Supervisor::new(&params(), 1e-3, true);
            s.state = start;
            s.request(R::EStop, 1).unwrap();
            assert_eq!(s.state(), S::Fault);
            s.update(100_000, Some(99_999), true, true);
            assert_eq!(s.state(), S::Fault, "latched");
            assert!(s.request(R::Engage, 2).is_err());
            assert!(s.request(R::Park, 2).is_err());
            s.request(R::EStop, 2).unwrap();
            s.request(R::Reset, 3).unwrap();
            assert_eq!(s.state(), S::Idle);
        }
        let mut s = Supervisor::new(&params(), 1e-3, true);
        assert!(s.request(R::Reset, 0).is_err());
        assert!(s.request(R::Park, 0).is_err());
        s.request(R::Engage, 0).unwrap();
        assert!(s.request(R::Engage, 0).is_err());
        assert!(s.request(R::Reset, 0).is_err());
        let msg = s.request(R::Reset, 0).unwrap_err().to_string();
        assert!(msg.contains("reset") && msg.contains("engaging"), "{msg}");
    }

    #[test]
    fn a_short_gap_holds_the_reference_and_a_long_one_parks_with_its_reason() {
        // stale timeout 30 ms: full hold to 15 ms, raised-cosine decay to 0 at 30 ms
        let mut s = Supervisor::new(&params(), 1e-3, true);
        s.request(R::Engage, 0).unwrap();
        s.update(2000, Some(2000), false, true);
        assert_eq!(
            (s.state(), s.cause()),
            (S::Running, TransitionCause::EngageDone)
        );
        let w = |s: &Supervisor, k: u64| s.hold_weight(k, Some(2000));
        assert_eq!(w(&s, 2000), 1.0);
        assert_eq!(
            w(&s, 2015),
            1.0,
            "the first half of the timeout holds unchanged"
        );
        assert!((w(&s, 2022) - 0.5 * (1.0 + (PI * 7.0 / 15.0).cos())).abs() < 1e-12);
        let decay: Vec<f64> = (2015..=2030).map(|k| w(&s, k)).collect();
        assert!(decay.windows(2).all(|p| p[1] < p[0]), "{decay:?}");
        assert_eq!(w(&s, 2030), 0.0);
        // a gap shorter than the timeout: input again at 2025, no park, full weight again
        for k in 2001..=2025 {
            s.update(k, Some(2000), false, true);
        }
        s.update(2026, Some(2025), false, true);
        assert_eq!(s.state(), S::Running);
        assert_eq!(s.hold_weight(2026, Some(2025)), 1.0);
        // a long gap: parks one tick after the timeout, and says why
        s.update(2055, Some(2025), false, true);
        assert_eq!(s.state(), S::Running);
        s.update(2056, Some(2025), false, true);
        assert_eq!(s.state(), S::Parking);
        assert_eq!(
            s.cause(),
            TransitionCause::StaleInput { input_age_s: 0.031 }
        );
        assert_eq!(s.cause().to_string(), "stale input for 31 ms");
        assert_eq!(
            s.hold_weight(2056, Some(2025)),
            1.0,
            "parking: no cue to weigh"
        );
        s.update(2057, Some(2025), true, true);
        assert_eq!(
            (s.state(), s.cause()),
            (S::Idle, TransitionCause::AtNeutral)
        );
        // offline cueing never decays
        let off = Supervisor::new(&params(), 1e-3, false);
        assert_eq!(off.hold_weight(1_000_000, None), 1.0);
    }

    #[test]
    fn every_transition_names_its_cause() {
        let mut s = Supervisor::new(&params(), 1e-3, true);
        assert_eq!(s.cause(), TransitionCause::Start);
        s.request(R::Engage, 0).unwrap();
        assert_eq!(s.cause().to_string(), "engage requested");
        s.request(R::Park, 5).unwrap();
        assert_eq!(s.cause().to_string(), "park requested");
        s.request(R::Park, 6).unwrap(); // a no-op keeps the cause of the state
        assert_eq!(s.cause(), TransitionCause::Requested(R::Park));
        s.update(4005, None, false, true);
        assert_eq!(
            (s.state(), s.cause().to_string()),
            (S::Idle, "park time elapsed".into())
        );
        s.request(R::EStop, 4006).unwrap();
        assert_eq!(s.cause().to_string(), "e-stop requested");
        assert!(s.request(R::Engage, 4007).is_err());
        assert_eq!(
            s.cause(),
            TransitionCause::Requested(R::EStop),
            "a refusal changes nothing"
        );
        s.request(R::Reset, 4008).unwrap();
        assert_eq!(
            (s.state(), s.cause().to_string()),
            (S::Idle, "reset requested".into())
        );
    }
}
