//! Input-synchronised tick phase: a tiny phase-locked loop on the engine's deadline grid.
//!
//! A simulator sending at the tick rate on its own absolute grid delivers its samples at a
//! fixed but random phase relative to the engine's grid, so a sample waits up to a whole
//! period for the tick that uses it. The lock measures the **lead** of every tick that took
//! a new sample, `lead = tick deadline − receive time of the latest sample`, filters it on the
//! circle (innovations are wrapped into one period around the estimate, so a lead that jumps
//! across the tick edge does not drag the mean through the middle) and slews the grid by at
//! most [`MAX_SLEW_NS`] per tick until the lead sits at the target
//! ([`DEFAULT_TARGET_LEAD_NS`] unless configured).
//!
//! Every grid move (slew or [`crate::engine::Engine::shift_phase`]) is added to the
//! estimate at once (a later tick start lengthens the lead by the same amount), so the loop
//! does not wait for the filter to see its own correction. A move changes one inter-tick
//! interval by less than a period: no tick is skipped or doubled. Without new samples for
//! [`HOLD_TICKS`] ticks the lock holds: the grid stays where it is. Plain integer
//! arithmetic, no allocation.

/// Where the lock puts the latest sample by default: this long before the tick deadline (ns),
/// the config's `engine.phase_target_us` default (`mca_server/config.py`).
pub const DEFAULT_TARGET_LEAD_NS: u64 = 50_000;
/// Largest grid move per tick made by the lock (ns).
pub const MAX_SLEW_NS: i64 = 20_000;
/// Within this of the target the lock reports `Locked` and stops slewing (ns).
pub const LOCK_WINDOW_NS: i64 = 25_000;
/// Slew only when the estimate is further than this from the target (ns): no dithering.
const DEADBAND_NS: i64 = 5_000;
/// Measurements before the estimate is trusted.
const MIN_SAMPLES: u32 = 16;
/// The filter gain is `1 / 2^FILTER_SHIFT` (an exponential mean over ~16 samples).
const FILTER_SHIFT: u32 = 4;
/// Ticks without a new sample after which the lock holds the grid.
pub const HOLD_TICKS: u64 = 100;

/// What the phase lock is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PhaseLockState {
    /// Disabled in the configuration (manual `shift_phase` still works).
    Off,
    /// No (or too few) samples yet: no estimate.
    Searching,
    /// Moving the grid toward the target.
    Slewing,
    /// The filtered lead is within [`LOCK_WINDOW_NS`] of the target.
    Locked,
    /// Samples stopped: the grid is kept where it was.
    Holding,
}

impl PhaseLockState {
    /// Encoding for an atomic.
    pub(crate) fn to_u8(self) -> u8 {
        match self {
            PhaseLockState::Off => 0,
            PhaseLockState::Searching => 1,
            PhaseLockState::Slewing => 2,
            PhaseLockState::Locked => 3,
            PhaseLockState::Holding => 4,
        }
    }

    /// Decoding of [`PhaseLockState::to_u8`].
    pub(crate) fn from_u8(v: u8) -> PhaseLockState {
        match v {
            1 => PhaseLockState::Searching,
            2 => PhaseLockState::Slewing,
            3 => PhaseLockState::Locked,
            4 => PhaseLockState::Holding,
            _ => PhaseLockState::Off,
        }
    }

    /// Lower-case name (Python status).
    pub fn name(self) -> &'static str {
        match self {
            PhaseLockState::Off => "off",
            PhaseLockState::Searching => "searching",
            PhaseLockState::Slewing => "slewing",
            PhaseLockState::Locked => "locked",
            PhaseLockState::Holding => "holding",
        }
    }
}

/// `x` wrapped into `(−period/2, period/2]`.
fn wrap(x: i64, period_ns: i64) -> i64 {
    let half = period_ns / 2;
    let r = (x + half).rem_euclid(period_ns) - half;
    if r == -half && period_ns % 2 == 0 {
        half
    } else {
        r
    }
}

/// The loop state, owned by the tick thread.
#[derive(Clone, Copy, Debug)]
pub struct PhaseLock {
    enabled: bool,
    period_ns: i64,
    target_ns: i64,
    /// Filtered lead (ns), on the circle of one period.
    lead_ns: i64,
    samples: u32,
    ticks_since_input: u64,
    state: PhaseLockState,
}

impl PhaseLock {
    /// A lock for a grid of `period_ns` aiming at a lead of `target_ns` (< period).
    pub fn new(enabled: bool, period_ns: u64, target_ns: u64) -> PhaseLock {
        PhaseLock {
            enabled,
            period_ns: period_ns.min(i64::MAX as u64) as i64,
            target_ns: target_ns
                .min(period_ns.saturating_sub(1))
                .min(i64::MAX as u64) as i64,
            lead_ns: 0,
            samples: 0,
            ticks_since_input: 0,
            state: if enabled {
                PhaseLockState::Searching
            } else {
                PhaseLockState::Off
            },
        }
    }

    pub fn state(&self) -> PhaseLockState {
        self.state
    }

    /// The filtered lead in `[0, period)` (ns), None before the first measurement.
    pub fn lead_ns(&self) -> Option<i64> {
        (self.samples > 0).then_some(self.lead_ns.rem_euclid(self.period_ns))
    }

    /// Forget the estimate (the grid was re-anchored).
    pub fn reset(&mut self) {
        self.samples = 0;
        if self.enabled {
            self.state = PhaseLockState::Searching;
        }
    }

    /// The grid moved by `delta_ns` (positive = later ticks): the lead moves with it.
    pub fn moved(&mut self, delta_ns: i64) {
        if self.samples > 0 {
            self.lead_ns = wrap(self.lead_ns + delta_ns, self.period_ns);
        }
    }

    /// One tick: `lead_ns` = deadline − receive of the latest new sample of this tick (None =
    /// no new sample). Returns the grid move for the next tick (ns; 0 = none), already
    /// accounted in the estimate.
    pub fn update(&mut self, lead_ns: Option<i64>) -> i64 {
        match lead_ns {
            Some(lead) => {
                self.ticks_since_input = 0;
                let lead = wrap(lead, self.period_ns);
                if self.samples == 0 {
                    self.lead_ns = lead;
                } else {
                    let innovation = wrap(lead - self.lead_ns, self.period_ns);
                    self.lead_ns =
                        wrap(self.lead_ns + (innovation >> FILTER_SHIFT), self.period_ns);
                }
                self.samples = self.samples.saturating_add(1);
            }
            None => self.ticks_since_input = self.ticks_since_input.saturating_add(1),
        }
        if !self.enabled {
            return 0;
        }
        if self.samples == 0 {
            self.state = PhaseLockState::Searching;
            return 0;
        }
        if self.ticks_since_input >= HOLD_TICKS {
            self.state = PhaseLockState::Holding;
            return 0;
        }
        if self.samples < MIN_SAMPLES {
            self.state = PhaseLockState::Searching;
            return 0;
        }
        // Lead too long (sample waits too much) → earlier ticks (negative move).
        let error = wrap(self.target_ns - self.lead_ns, self.period_ns);
        let delta = if error.abs() > DEADBAND_NS {
            error.clamp(-MAX_SLEW_NS, MAX_SLEW_NS)
        } else {
            0
        };
        self.moved(delta);
        let left = wrap(self.target_ns - self.lead_ns, self.period_ns);
        self.state = if left.abs() <= LOCK_WINDOW_NS {
            PhaseLockState::Locked
        } else {
            PhaseLockState::Slewing
        };
        delta
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: i64 = 1_000_000;

    #[test]
    fn wrap_maps_into_half_open_period() {
        assert_eq!(wrap(0, P), 0);
        assert_eq!(wrap(990_000, P), -10_000);
        assert_eq!(wrap(-990_000, P), 10_000);
        assert_eq!(wrap(500_000, P), 500_000);
        assert_eq!(wrap(-500_000, P), 500_000);
        assert_eq!(wrap(2_300_000, P), 300_000);
    }

    /// A simulated sender at a fixed phase: the loop converges to the target with bounded
    /// moves, and holds when the sender stops.
    #[test]
    fn converges_from_any_phase_with_bounded_moves() {
        for phase in [
            0, 1_000, 130_000, 400_000, 499_000, 501_000, 700_000, 999_000,
        ] {
            let mut lock = PhaseLock::new(true, P as u64, DEFAULT_TARGET_LEAD_NS);
            let mut grid = 0i64; // tick k starts at grid + k·P; sample k arrives at phase + k·P
            for k in 0..2_000i64 {
                let start = grid + k * P;
                // the latest sample received before the tick start
                let recv = phase + (start - phase).div_euclid(P) * P;
                let delta = lock.update(Some(start - recv));
                assert!(delta.abs() <= MAX_SLEW_NS);
                grid += delta;
            }
            assert_eq!(lock.state(), PhaseLockState::Locked, "phase {phase}");
            let lead = lock.lead_ns().expect("estimate");
            assert!(
                (lead - DEFAULT_TARGET_LEAD_NS as i64).abs() <= LOCK_WINDOW_NS,
                "phase {phase}: {lead}"
            );
            for _ in 0..HOLD_TICKS {
                assert_eq!(lock.update(None), 0);
            }
            assert_eq!(lock.state(), PhaseLockState::Holding);
        }
    }

    #[test]
    fn disabled_lock_never_moves() {
        let mut lock = PhaseLock::new(false, P as u64, DEFAULT_TARGET_LEAD_NS);
        for _ in 0..100 {
            assert_eq!(lock.update(Some(900_000)), 0);
        }
        assert_eq!(lock.state(), PhaseLockState::Off);
        assert_eq!(lock.lead_ns(), Some(900_000));
    }
}
