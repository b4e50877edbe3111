//! What the tick thread and the [`Engine`](super::Engine) handles share: the hand-over
//! queues, the run flags, the counters and the phase readings, and the [`EngineStatus`]
//! snapshot made of them. Everything is an atomic or a lock-free queue, so the tick thread
//! never blocks on a handle (the one mutex it touches, the cueing counters, is `try_lock`ed).

use std::sync::atomic::{fence, AtomicBool, AtomicI32, AtomicI64, AtomicU64, AtomicU8, Ordering};
use std::sync::{Mutex, MutexGuard, PoisonError};
use std::thread::Thread;

use crossbeam_queue::ArrayQueue;

use super::phase::PhaseLockState;
use super::{EngineEvent, Incoming, TickRecord};
use crate::sample::Counters;
use crate::supervisor::{ControlRequest, SupervisorState};

/// Capacity of the control-request queue.
const REQUEST_CAPACITY: usize = 64;

/// `Control::realtime` before the thread has started.
const RT_PENDING: i32 = i32::MIN;

/// Outcome of the request for SCHED_FIFO.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RealtimeStatus {
    /// Normal scheduling was asked for (priority 0).
    NotRequested,
    /// SCHED_FIFO with the configured priority is in force.
    Applied,
    /// The request failed with this errno (e.g. 1 = EPERM); the thread runs normally.
    Failed(i32),
    /// The thread has not started yet.
    Pending,
}

/// A snapshot of the engine's counters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EngineStatus {
    pub running: bool,
    pub state: SupervisorState,
    /// Ticks run since the first start.
    pub ticks: u64,
    /// Ticks that started more than one period after their deadline.
    pub late_ticks: u64,
    /// Ticks that started more than [`super::MISSED_TICK_NS`] after their deadline.
    pub missed_ticks: u64,
    pub max_lateness_ns: i64,
    pub max_compute_ns: u64,
    /// Times the grid was re-anchored after falling [`super::RESYNC_TICKS`] behind.
    pub resyncs: u64,
    pub inputs_received: u64,
    pub inputs_dropped: u64,
    pub requests_dropped: u64,
    pub records_dropped: u64,
    pub events_dropped: u64,
    pub realtime: RealtimeStatus,
    pub period_ns: u64,
    /// What the phase lock is doing.
    pub phase_lock: PhaseLockState,
    /// Its filtered lead, deadline − latest input receive (ns); None = no estimate yet.
    pub phase_lead_ns: Option<i64>,
    /// Sum of every grid move so far, by the lock and by [`super::Engine::shift_phase`] (ns).
    pub phase_shift_ns: i64,
    /// Ticks that held their start for a late input and got it ([`super::input_wait`]).
    pub input_waits: u64,
    /// Ticks that held their start for the whole `input_wait_ns` and got no input.
    pub input_wait_timeouts: u64,
    /// The cueing counters as of the last tick.
    pub counters: Counters,
}

/// The bounded lock-free queues of the hand-over, allocated once.
pub(super) struct Queues {
    pub inputs: ArrayQueue<Incoming>,
    pub requests: ArrayQueue<ControlRequest>,
    pub records: ArrayQueue<TickRecord>,
    pub events: ArrayQueue<EngineEvent>,
}

/// Whether the thread runs, and what it last reported about itself.
pub(super) struct Control {
    pub stop: AtomicBool,
    pub running: AtomicBool,
    /// The supervisor state as of the last tick (`SupervisorState as u8`).
    pub state: AtomicU8,
    /// [`RT_PENDING`], 0 = not requested, 1 = applied, < 0 = −errno.
    pub realtime: AtomicI32,
}

/// The consumer side of the wake-up handshake of [`super::Engine::wait`].
pub(super) struct Wakeup {
    pub waiting: AtomicBool,
    pub waiter: Mutex<Option<Thread>>,
    /// One waiter at a time.
    pub wait_lock: Mutex<()>,
}

/// Tick timing counters and the cueing counters.
pub(super) struct TickCounters {
    pub ticks: AtomicU64,
    pub late_ticks: AtomicU64,
    pub missed_ticks: AtomicU64,
    pub max_lateness_ns: AtomicI64,
    pub max_compute_ns: AtomicU64,
    pub resyncs: AtomicU64,
    pub input_waits: AtomicU64,
    pub input_wait_timeouts: AtomicU64,
    pub cueing: Mutex<Counters>,
}

/// What was pushed and what was dropped for want of queue space.
pub(super) struct Drops {
    pub inputs_received: AtomicU64,
    pub inputs_dropped: AtomicU64,
    pub requests_dropped: AtomicU64,
    pub records_dropped: AtomicU64,
    pub events_dropped: AtomicU64,
}

/// The phase lock's readings and the manual grid move waiting for the next tick.
pub(super) struct PhaseShared {
    /// Manual grid move waiting for the next tick (ns).
    pub pending_shift_ns: AtomicI64,
    /// `PhaseLockState::to_u8`.
    pub state: AtomicU8,
    /// i64::MIN = no estimate.
    pub lead_ns: AtomicI64,
    pub shift_ns: AtomicI64,
}

/// State shared by the tick thread and the handles.
pub(super) struct Shared {
    pub queues: Queues,
    pub control: Control,
    pub wakeup: Wakeup,
    /// The tick thread, parked while it holds its start for a late input.
    pub input_wake: Wakeup,
    pub counters: TickCounters,
    pub drops: Drops,
    pub phase: PhaseShared,
    /// The embedder's publisher, called on the tick thread with each record instead of
    /// queueing it ([`super::Engine::set_record_sink`]).
    pub sink: Mutex<Option<super::RecordSink>>,
}

/// Lock `m`, also when a panicking thread poisoned it (the data are plain counters).
pub(super) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

fn state_from_u8(v: u8) -> SupervisorState {
    match v {
        1 => SupervisorState::Engaging,
        2 => SupervisorState::Running,
        3 => SupervisorState::Parking,
        4 => SupervisorState::Fault,
        _ => SupervisorState::Idle,
    }
}

impl Shared {
    /// Every queue allocated (`capacity` each, requests [`REQUEST_CAPACITY`]), counters at 0.
    pub fn new(
        capacity: usize,
        state: SupervisorState,
        counters: Counters,
        phase: PhaseLockState,
    ) -> Shared {
        Shared {
            queues: Queues {
                inputs: ArrayQueue::new(capacity),
                requests: ArrayQueue::new(REQUEST_CAPACITY),
                records: ArrayQueue::new(capacity),
                events: ArrayQueue::new(capacity),
            },
            control: Control {
                stop: AtomicBool::new(false),
                running: AtomicBool::new(false),
                state: AtomicU8::new(state as u8),
                realtime: AtomicI32::new(RT_PENDING),
            },
            wakeup: Wakeup {
                waiting: AtomicBool::new(false),
                waiter: Mutex::new(None),
                wait_lock: Mutex::new(()),
            },
            input_wake: Wakeup {
                waiting: AtomicBool::new(false),
                waiter: Mutex::new(None),
                wait_lock: Mutex::new(()),
            },
            counters: TickCounters {
                ticks: AtomicU64::new(0),
                late_ticks: AtomicU64::new(0),
                missed_ticks: AtomicU64::new(0),
                max_lateness_ns: AtomicI64::new(0),
                max_compute_ns: AtomicU64::new(0),
                resyncs: AtomicU64::new(0),
                input_waits: AtomicU64::new(0),
                input_wait_timeouts: AtomicU64::new(0),
                cueing: Mutex::new(counters),
            },
            drops: Drops {
                inputs_received: AtomicU64::new(0),
                inputs_dropped: AtomicU64::new(0),
                requests_dropped: AtomicU64::new(0),
                records_dropped: AtomicU64::new(0),
                events_dropped: AtomicU64::new(0),
            },
            phase: PhaseShared {
                pending_shift_ns: AtomicI64::new(0),
                state: AtomicU8::new(phase.to_u8()),
                lead_ns: AtomicI64::new(i64::MIN),
                shift_ns: AtomicI64::new(0),
            },
            sink: Mutex::new(None),
        }
    }

    pub fn push_event(&self, event: EngineEvent) {
        if self.queues.events.push(event).is_err() {
            self.drops.events_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Wake a consumer parked in [`super::Engine::wait`]. Never blocks (try_lock only).
    pub fn notify(&self) {
        fence(Ordering::SeqCst);
        if self.wakeup.waiting.load(Ordering::SeqCst) {
            if let Ok(guard) = self.wakeup.waiter.try_lock() {
                if let Some(thread) = guard.as_ref() {
                    thread.unpark();
                }
            }
            // A failed try_lock means the consumer is registering: it re-checks the queue
            // after its fence, so the record is seen without the unpark.
        }
    }

    /// The calling thread is the tick thread ([`Shared::park_tick_until`] parks it).
    pub fn register_tick_thread(&self) {
        *lock(&self.input_wake.waiter) = Some(std::thread::current());
    }

    /// Wake the tick thread if it holds its start for an input (after a push). Never blocks.
    pub fn wake_tick(&self) {
        fence(Ordering::SeqCst);
        if self.input_wake.waiting.load(Ordering::SeqCst) {
            if let Ok(guard) = self.input_wake.waiter.try_lock() {
                if let Some(thread) = guard.as_ref() {
                    thread.unpark();
                }
            }
        }
    }

    /// On the tick thread: sleep until `ready()` may have changed (a push woke it) or until
    /// `until_ns`, whichever is first; the same store-buffering handshake as [`Shared::notify`],
    /// so a push between the check and the park is never missed.
    pub fn park_tick_until(&self, until_ns: u64, ready: &impl Fn() -> bool) {
        self.input_wake.waiting.store(true, Ordering::SeqCst);
        fence(Ordering::SeqCst);
        if !ready() {
            let now_ns = super::os::monotonic_ns();
            if now_ns < until_ns {
                std::thread::park_timeout(std::time::Duration::from_nanos(until_ns - now_ns));
            }
        }
        self.input_wake.waiting.store(false, Ordering::SeqCst);
    }

    /// Record the outcome of the SCHED_FIFO request (`Err(errno)` when refused).
    pub fn set_realtime(&self, requested: bool, outcome: Result<(), i32>) {
        let code = match (requested, outcome) {
            (false, _) => 0,
            (true, Ok(())) => 1,
            (true, Err(errno)) => -errno.max(1),
        };
        self.control.realtime.store(code, Ordering::SeqCst);
    }

    /// The supervisor state as of the last tick.
    pub fn state(&self) -> SupervisorState {
        state_from_u8(self.control.state.load(Ordering::SeqCst))
    }

    /// A snapshot of every counter; `counters` are the cueing counters to report.
    pub fn status(&self, period_ns: u64, counters: Counters) -> EngineStatus {
        let realtime = match self.control.realtime.load(Ordering::SeqCst) {
            RT_PENDING => RealtimeStatus::Pending,
            0 => RealtimeStatus::NotRequested,
            1 => RealtimeStatus::Applied,
            e => RealtimeStatus::Failed(-e),
        };
        let (c, d, p) = (&self.counters, &self.drops, &self.phase);
        EngineStatus {
            running: self.control.running.load(Ordering::SeqCst),
            state: self.state(),
            ticks: c.ticks.load(Ordering::SeqCst),
            late_ticks: c.late_ticks.load(Ordering::Relaxed),
            missed_ticks: c.missed_ticks.load(Ordering::Relaxed),
            max_lateness_ns: c.max_lateness_ns.load(Ordering::Relaxed),
            max_compute_ns: c.max_compute_ns.load(Ordering::Relaxed),
            resyncs: c.resyncs.load(Ordering::Relaxed),
            inputs_received: d.inputs_received.load(Ordering::Relaxed),
            inputs_dropped: d.inputs_dropped.load(Ordering::Relaxed),
            requests_dropped: d.requests_dropped.load(Ordering::Relaxed),
            records_dropped: d.records_dropped.load(Ordering::Relaxed),
            events_dropped: d.events_dropped.load(Ordering::Relaxed),
            realtime,
            period_ns,
            phase_lock: PhaseLockState::from_u8(p.state.load(Ordering::Relaxed)),
            phase_lead_ns: match p.lead_ns.load(Ordering::Relaxed) {
                i64::MIN => None,
                v => Some(v),
            },
            phase_shift_ns: p.shift_ns.load(Ordering::Relaxed),
            input_waits: c.input_waits.load(Ordering::Relaxed),
            input_wait_timeouts: c.input_wait_timeouts.load(Ordering::Relaxed),
            counters,
        }
    }
}
