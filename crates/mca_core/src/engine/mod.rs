//! The 1 kHz real-time tick thread with lock-free hand-over of inputs and commands.
//!
//! One thread owns a [`Cueing`] and runs [`Cueing::tick`] on **absolute deadlines**
//! `t0 + k · period`: it sleeps (`clock_nanosleep(TIMER_ABSTIME)`) until `deadline − spin`,
//! then, if it woke before the deadline, warms the caches for the tick ([`Cueing::warm`])
//! and spins on `CLOCK_MONOTONIC` for the rest of the last `spin_us`. A late tick is run at
//! once and the next deadline stays on the grid (catch-up), so the tick count always equals
//! elapsed time × rate; a thread that falls more than [`RESYNC_TICKS`] periods behind
//! re-anchors the grid and counts a resync.
//!
//! Hand-over, all through bounded lock-free queues (`crossbeam_queue::ArrayQueue`) allocated
//! in [`Engine::new`]; the tick loop never allocates and never blocks:
//! - **inputs** (any thread → tick): every pushed sample is applied in order at the next tick;
//!   a full queue rejects the push and counts a drop (the caller learns it from the return value);
//! - **control requests** (any thread → tick): applied at the next tick, the verdict is an event;
//! - **records** (tick → consumer): command + [`TickInfo`] + [`TickTiming`] of every tick;
//!   a full queue drops the record and counts it, the tick does not wait;
//! - **events** (tick → consumer): input verdicts, request verdicts, state changes.
//!
//! **Phase**: with `phase_lock` the grid slews (≤ 20 µs per tick) until inputs arrive
//! `phase_target_ns` before the tick deadline (see [`phase`]); [`Engine::shift_phase`] moves it by hand.
//! With `input_wait_ns` a tick whose sample is due but late holds its start for it, at most
//! that long ([`input_wait`]).
//!
//! A consumer blocked in [`Engine::wait`] is woken by `Thread::unpark` (a futex on Linux)
//! right after the record is queued. The wake-up handshake is the store-buffering pattern with
//! `SeqCst` fences on both sides, so a wake-up is never lost.

//!
//! | file | job |
//! |---|---|
//! | `api.rs` | [`Engine`]: settings check, start/stop, the hand-over calls |
//! | `tick_loop.rs` | the tick thread |
//! | `shared.rs` | queues, flags, counters and phase readings shared with the thread; [`EngineStatus`] |
//! | `phase.rs` | the phase lock on the deadline grid |
//! | `input_wait.rs` | holding a tick start for a late input |
//! | `os.rs` | the three libc calls (clock, absolute sleep, SCHED_FIFO) |

use crate::sample::InputVerdict;
use crate::sample::{PlatformCommand, TickInfo, VehicleSample};
use crate::supervisor::{ControlRequest, SupervisorState, TransitionCause};

mod api;
pub mod input_wait;
mod os;
pub mod phase;
mod shared;
mod tick_loop;

pub use api::Engine;
/// SCHED_FIFO for the calling thread, as the tick thread sets it (the data plane's threads too).
pub use os::set_fifo_priority;
pub use phase::PhaseLockState;
pub use shared::{EngineStatus, RealtimeStatus};

/// A thread that falls this many periods behind its grid re-anchors the grid (counted).
pub const RESYNC_TICKS: u64 = 100;

/// Lateness above which a tick counts as "missed" in [`EngineStatus::missed_ticks`] (2 ms).
pub const MISSED_TICK_NS: i64 = 2_000_000;

/// `CLOCK_MONOTONIC` in nanoseconds (the clock of Python's `time.monotonic_ns()` on Linux).
pub fn monotonic_ns() -> u64 {
    os::monotonic_ns()
}

/// Default early-start window (ns): the config's `engine.early_start_us` default.
pub const DEFAULT_EARLY_START_NS: u64 = 200_000;

/// How the tick thread runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EngineConfig {
    /// Tick rate (Hz); the period is rounded to whole nanoseconds.
    pub tick_rate_hz: f64,
    /// Busy-wait this long before each deadline instead of sleeping (µs). Not while the
    /// early start is armed (an input in the last ticks): the tick then parks until a push
    /// or its deadline, and a spin would burn the core the sender needs.
    pub spin_us: f64,
    /// SCHED_FIFO priority of the tick thread (1..=99); 0 = normal scheduling.
    pub realtime_priority: i32,
    /// Capacity of the input queue, the record queue and the event queue (each).
    pub queue_capacity: usize,
    /// Slew the grid so that inputs arrive just before the tick start ([`phase`]).
    pub phase_lock: bool,
    /// The lead the lock aims at: latest input receive this long before the deadline (ns).
    pub phase_target_ns: u64,
    /// Longest hold of a tick start for a due but late input (ns, < period; 0 = never).
    pub input_wait_ns: u64,
    /// A tick starts as soon as an input is queued this close to its deadline (ns, <
    /// period; 0 = at the deadline only): the command does not wait for the grid.
    pub early_start_ns: u64,
}

impl Default for EngineConfig {
    fn default() -> Self {
        EngineConfig {
            tick_rate_hz: 1000.0,
            spin_us: 0.0,
            realtime_priority: 0,
            queue_capacity: 65536,
            phase_lock: true,
            phase_target_ns: phase::DEFAULT_TARGET_LEAD_NS,
            input_wait_ns: input_wait::DEFAULT_WAIT_NS,
            early_start_ns: DEFAULT_EARLY_START_NS,
        }
    }
}

/// What the tick thread calls with each tick's record when set: the embedder's publisher
/// (the server's command put), so that a command leaves on the thread that computed it.
pub type RecordSink = Box<dyn FnMut(&TickRecord) + Send>;

/// When one tick ran (`CLOCK_MONOTONIC` ns).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TickTiming {
    /// The absolute deadline of this tick on the grid.
    pub deadline_ns: u64,
    /// When the tick started computing (after the sleep, the spin and any input wait).
    pub start_ns: u64,
    /// When the command was ready.
    pub end_ns: u64,
}

impl TickTiming {
    /// `start − deadline` (ns); negative never happens on a correct clock, kept signed anyway.
    pub fn lateness_ns(&self) -> i64 {
        self.start_ns as i64 - self.deadline_ns as i64
    }
    /// `end − start` (ns): inputs, requests and the tick itself.
    pub fn compute_ns(&self) -> u64 {
        self.end_ns.saturating_sub(self.start_ns)
    }
}

/// Everything one tick produced.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TickRecord {
    pub command: PlatformCommand,
    pub info: TickInfo,
    pub timing: TickTiming,
    /// Receive time (ns) of the latest accepted input used by this tick (0 = none yet).
    pub input_receive_ns: u64,
}

/// A sample as handed to the engine, stamped on receipt.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Incoming {
    sample: VehicleSample,
    receive_ns: u64,
}

impl std::borrow::Borrow<VehicleSample> for Incoming {
    fn borrow(&self) -> &VehicleSample {
        &self.sample
    }
}

/// What happened besides the per-tick record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EngineEvent {
    /// An input sample was validated by the tick `tick` (it takes effect in that tick).
    Input {
        seq: u64,
        t_sender_s: f64,
        receive_ns: u64,
        tick: u64,
        verdict: InputVerdict,
    },
    /// A control request was applied (`accepted`) or refused as an invalid transition.
    Request {
        tick: u64,
        request: ControlRequest,
        accepted: bool,
    },
    /// The supervisor state changed during tick `tick`, for `cause`.
    State {
        tick: u64,
        from: SupervisorState,
        to: SupervisorState,
        cause: TransitionCause,
    },
}

#[cfg(test)]
mod tests;
