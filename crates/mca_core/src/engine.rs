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
//! ~125 µs before the tick deadline (see [`phase`]); [`Engine::shift_phase`] moves it by hand.
//! With `input_wait_ns` a tick whose sample is due but late holds its start for it, at most
//! that long ([`input_wait`]).
//!
//! A consumer blocked in [`Engine::wait`] is woken by `Thread::unpark` (a futex on Linux)
//! right after the record is queued. The wake-up handshake is the store-buffering pattern with
//! `SeqCst` fences on both sides, so a wake-up is never lost.

use std::sync::atomic::{fence, AtomicBool, AtomicI32, AtomicI64, AtomicU64, AtomicU8, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::{JoinHandle, Thread};
use std::time::Duration;

use crossbeam_queue::ArrayQueue;

use crate::cueing::Cueing;
use crate::sample::{Counters, InputVerdict, PlatformCommand, TickInfo, VehicleSample};
use crate::supervisor::{ControlRequest, SupervisorState};
use crate::CoreError;

pub mod input_wait;
pub mod phase;
use input_wait::{InputWait, WaitOutcome};
use phase::PhaseLock;
pub use phase::PhaseLockState;

/// A thread that falls this many periods behind its grid re-anchors the grid (counted).
pub const RESYNC_TICKS: u64 = 100;

/// Lateness above which a tick counts as "missed" in [`EngineStatus::missed_ticks`] (2 ms).
pub const MISSED_TICK_NS: i64 = 2_000_000;

/// Capacity of the control-request queue.
const REQUEST_CAPACITY: usize = 64;

/// `CLOCK_MONOTONIC` in nanoseconds (the clock of Python's `time.monotonic_ns()` on Linux).
pub fn monotonic_ns() -> u64 {
    os::monotonic_ns()
}

/// How the tick thread runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EngineConfig {
    /// Tick rate (Hz); the period is rounded to whole nanoseconds.
    pub tick_rate_hz: f64,
    /// Busy-wait this long before each deadline instead of sleeping (µs).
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
}

impl Default for EngineConfig {
    fn default() -> Self {
        EngineConfig {
            tick_rate_hz: 1000.0,
            spin_us: 100.0,
            realtime_priority: 0,
            queue_capacity: 65536,
            phase_lock: true,
            phase_target_ns: phase::DEFAULT_TARGET_LEAD_NS,
            input_wait_ns: input_wait::DEFAULT_WAIT_NS,
        }
    }
}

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
    /// The supervisor state changed during tick `tick`.
    State {
        tick: u64,
        from: SupervisorState,
        to: SupervisorState,
    },
}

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
    /// Ticks that started more than [`MISSED_TICK_NS`] after their deadline.
    pub missed_ticks: u64,
    pub max_lateness_ns: i64,
    pub max_compute_ns: u64,
    /// Times the grid was re-anchored after falling [`RESYNC_TICKS`] behind.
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
    /// Sum of every grid move so far, by the lock and by [`Engine::shift_phase`] (ns).
    pub phase_shift_ns: i64,
    /// Ticks that held their start for a late input and got it ([`input_wait`]).
    pub input_waits: u64,
    /// Ticks that held their start for the whole `input_wait_ns` and got no input.
    pub input_wait_timeouts: u64,
    /// The cueing counters as of the last tick.
    pub counters: Counters,
}

/// State shared by the tick thread and the handles.
struct Shared {
    inputs: ArrayQueue<Incoming>,
    requests: ArrayQueue<ControlRequest>,
    records: ArrayQueue<TickRecord>,
    events: ArrayQueue<EngineEvent>,
    stop: AtomicBool,
    running: AtomicBool,
    waiting: AtomicBool,
    waiter: Mutex<Option<Thread>>,
    wait_lock: Mutex<()>,
    state: AtomicU8,
    ticks: AtomicU64,
    late_ticks: AtomicU64,
    missed_ticks: AtomicU64,
    max_lateness_ns: AtomicI64,
    max_compute_ns: AtomicU64,
    resyncs: AtomicU64,
    inputs_received: AtomicU64,
    inputs_dropped: AtomicU64,
    requests_dropped: AtomicU64,
    records_dropped: AtomicU64,
    events_dropped: AtomicU64,
    /// i32::MIN = pending, 0 = not requested, 1 = applied, < 0 = −errno.
    realtime: AtomicI32,
    counters: Mutex<Counters>,
    /// Manual grid move waiting for the next tick (ns).
    pending_shift_ns: AtomicI64,
    phase_state: AtomicU8,
    /// i64::MIN = no estimate.
    phase_lead_ns: AtomicI64,
    phase_shift_ns: AtomicI64,
    input_waits: AtomicU64,
    input_wait_timeouts: AtomicU64,
}

const RT_PENDING: i32 = i32::MIN;

impl Shared {
    fn push_event(&self, event: EngineEvent) {
        if self.events.push(event).is_err() {
            self.events_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Wake a consumer parked in [`Engine::wait`]. Never blocks (try_lock only).
    fn notify(&self) {
        fence(Ordering::SeqCst);
        if self.waiting.load(Ordering::SeqCst) {
            if let Ok(guard) = self.waiter.try_lock() {
                if let Some(thread) = guard.as_ref() {
                    thread.unpark();
                }
            }
            // A failed try_lock means the consumer is registering: it re-checks the queue
            // after its fence, so the record is seen without the unpark.
        }
    }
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

/// The real-time engine: owns the tick thread and the queues.
pub struct Engine {
    shared: Arc<Shared>,
    config: EngineConfig,
    period_ns: u64,
    /// The cueing state while the thread is not running (lock order: `handle`, then `idle`).
    idle: Mutex<Option<Cueing>>,
    handle: Mutex<Option<JoinHandle<Cueing>>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Engine {
    /// Allocate every queue; the thread starts with [`Engine::start`].
    pub fn new(cueing: Cueing, config: EngineConfig) -> Result<Engine, CoreError> {
        if !(config.tick_rate_hz.is_finite()
            && config.tick_rate_hz > 0.0
            && config.tick_rate_hz <= 100_000.0)
        {
            return Err(CoreError::Config(format!(
                "engine.tick_rate_hz must be in (0, 100000], got {}",
                config.tick_rate_hz
            )));
        }
        let period_ns = (1e9 / config.tick_rate_hz).round() as u64;
        if !(config.spin_us.is_finite()
            && config.spin_us >= 0.0
            && config.spin_us * 1e3 <= period_ns as f64)
        {
            return Err(CoreError::Config(format!(
                "engine.spin_us must be in [0, period = {} us], got {}",
                period_ns as f64 / 1e3,
                config.spin_us
            )));
        }
        if !(0..=99).contains(&config.realtime_priority) {
            return Err(CoreError::Config(format!(
                "engine.realtime_priority must be in 0..=99, got {}",
                config.realtime_priority
            )));
        }
        if config.queue_capacity == 0 || config.queue_capacity > 1 << 24 {
            return Err(CoreError::Config(format!(
                "engine.queue_capacity must be in 1..=16777216, got {}",
                config.queue_capacity
            )));
        }
        if config.phase_target_ns >= period_ns {
            return Err(CoreError::Config(format!(
                "engine.phase_target must be below the period ({} us), got {} us",
                period_ns as f64 / 1e3,
                config.phase_target_ns as f64 / 1e3
            )));
        }
        if config.input_wait_ns >= period_ns {
            return Err(CoreError::Config(format!(
                "engine.input_wait must be below the period ({} us), got {} us",
                period_ns as f64 / 1e3,
                config.input_wait_ns as f64 / 1e3
            )));
        }
        let cap = config.queue_capacity;
        let shared = Arc::new(Shared {
            inputs: ArrayQueue::new(cap),
            requests: ArrayQueue::new(REQUEST_CAPACITY),
            records: ArrayQueue::new(cap),
            events: ArrayQueue::new(cap),
            stop: AtomicBool::new(false),
            running: AtomicBool::new(false),
            waiting: AtomicBool::new(false),
            waiter: Mutex::new(None),
            wait_lock: Mutex::new(()),
            state: AtomicU8::new(cueing.state() as u8),
            ticks: AtomicU64::new(0),
            late_ticks: AtomicU64::new(0),
            missed_ticks: AtomicU64::new(0),
            max_lateness_ns: AtomicI64::new(0),
            max_compute_ns: AtomicU64::new(0),
            resyncs: AtomicU64::new(0),
            inputs_received: AtomicU64::new(0),
            inputs_dropped: AtomicU64::new(0),
            requests_dropped: AtomicU64::new(0),
            records_dropped: AtomicU64::new(0),
            events_dropped: AtomicU64::new(0),
            realtime: AtomicI32::new(RT_PENDING),
            counters: Mutex::new(cueing.counters()),
            pending_shift_ns: AtomicI64::new(0),
            phase_state: AtomicU8::new(
                PhaseLock::new(config.phase_lock, period_ns, config.phase_target_ns)
                    .state()
                    .to_u8(),
            ),
            phase_lead_ns: AtomicI64::new(i64::MIN),
            phase_shift_ns: AtomicI64::new(0),
            input_waits: AtomicU64::new(0),
            input_wait_timeouts: AtomicU64::new(0),
        });
        Ok(Engine {
            shared,
            config,
            period_ns,
            idle: Mutex::new(Some(cueing)),
            handle: Mutex::new(None),
        })
    }

    /// The configuration this engine was made with.
    pub fn config(&self) -> &EngineConfig {
        &self.config
    }

    /// Start the tick thread. Error if it is already running.
    pub fn start(&self) -> Result<(), CoreError> {
        let mut handle_slot = lock(&self.handle);
        let Some(cueing) = lock(&self.idle).take() else {
            return Err(CoreError::InvalidRequest(
                "engine: start while already running".into(),
            ));
        };
        self.shared.stop.store(false, Ordering::SeqCst);
        self.shared.running.store(true, Ordering::SeqCst);
        let shared = Arc::clone(&self.shared);
        let period_ns = self.period_ns;
        let spin_ns = (self.config.spin_us * 1e3).round() as u64;
        let priority = self.config.realtime_priority;
        let first_tick = self.shared.ticks.load(Ordering::SeqCst);
        let lock = PhaseLock::new(
            self.config.phase_lock,
            period_ns,
            self.config.phase_target_ns,
        );
        let pacing = Pacing {
            lock,
            wait: InputWait::new(self.config.input_wait_ns),
        };
        let spawned = std::thread::Builder::new()
            .name("mca-tick".into())
            .spawn(move || {
                tick_loop(
                    cueing, &shared, period_ns, spin_ns, priority, first_tick, pacing,
                )
            });
        match spawned {
            Ok(handle) => {
                *handle_slot = Some(handle);
                Ok(())
            }
            Err(err) => {
                // The closure (and the Cueing in it) is lost with the failed spawn.
                self.shared.running.store(false, Ordering::SeqCst);
                Err(CoreError::Engine(format!(
                    "cannot start the tick thread: {err}"
                )))
            }
        }
    }

    /// Stop the tick thread and join it. A no-op when it is not running.
    pub fn stop(&self) -> Result<(), CoreError> {
        let mut handle_slot = lock(&self.handle);
        let Some(handle) = handle_slot.take() else {
            return Ok(());
        };
        self.shared.stop.store(true, Ordering::SeqCst);
        let joined = handle.join();
        self.shared.running.store(false, Ordering::SeqCst);
        match joined {
            Ok(cueing) => {
                *lock(&self.idle) = Some(cueing);
                Ok(())
            }
            Err(_) => Err(CoreError::Engine("the tick thread panicked".into())),
        }
    }

    /// True while the tick thread runs.
    pub fn is_running(&self) -> bool {
        self.shared.running.load(Ordering::SeqCst)
    }

    /// Hand a sample over, stamped with the receive time now. Never blocks; false = queue full
    /// (the sample is dropped and counted).
    pub fn push_input(&self, sample: VehicleSample) -> bool {
        self.push_input_at(sample, monotonic_ns())
    }

    /// As [`Engine::push_input`] with an explicit receive time (ns, `CLOCK_MONOTONIC`).
    pub fn push_input_at(&self, sample: VehicleSample, receive_ns: u64) -> bool {
        self.shared.inputs_received.fetch_add(1, Ordering::Relaxed);
        if self
            .shared
            .inputs
            .push(Incoming { sample, receive_ns })
            .is_err()
        {
            self.shared.inputs_dropped.fetch_add(1, Ordering::Relaxed);
            return false;
        }
        true
    }

    /// Move the deadline grid by `delta_ns` (positive = later ticks), applied at the next
    /// tick: that one interval becomes `period + delta`. `|delta| < period`, else an error.
    /// Moves requested before the next tick add up (clamped to less than one period).
    /// With the phase lock on, the lock pulls the phase back to its target afterwards.
    pub fn shift_phase(&self, delta_ns: i64) -> Result<(), CoreError> {
        if delta_ns.unsigned_abs() >= self.period_ns {
            return Err(CoreError::InvalidRequest(format!(
                "engine: |shift_phase delta| must be < the period ({} ns), got {delta_ns}",
                self.period_ns
            )));
        }
        self.shared
            .pending_shift_ns
            .fetch_add(delta_ns, Ordering::SeqCst);
        Ok(())
    }

    /// Queue a control request for the next tick. False = queue full (dropped, counted).
    /// While the thread is stopped the request is applied at once to the held cueing state.
    pub fn request(&self, request: ControlRequest) -> Result<bool, CoreError> {
        let mut idle = lock(&self.idle);
        if let Some(cueing) = idle.as_mut() {
            let before = cueing.state();
            let tick = self.shared.ticks.load(Ordering::SeqCst);
            let verdict = cueing.request(request);
            self.shared.push_event(EngineEvent::Request {
                tick,
                request,
                accepted: verdict.is_ok(),
            });
            let after = cueing.state();
            if after != before {
                self.shared.push_event(EngineEvent::State {
                    tick,
                    from: before,
                    to: after,
                });
            }
            self.shared.state.store(after as u8, Ordering::SeqCst);
            return verdict.map(|()| true);
        }
        if self.shared.requests.push(request).is_err() {
            self.shared.requests_dropped.fetch_add(1, Ordering::Relaxed);
            return Ok(false);
        }
        Ok(true)
    }

    /// Block until a record is ready or `timeout` passes; true = a record is ready.
    pub fn wait(&self, timeout: Duration) -> bool {
        let shared = &*self.shared;
        if !shared.records.is_empty() {
            return true;
        }
        let deadline = std::time::Instant::now() + timeout;
        let _serial = lock(&shared.wait_lock);
        {
            *lock(&shared.waiter) = Some(std::thread::current());
        }
        let ready = loop {
            shared.waiting.store(true, Ordering::SeqCst);
            fence(Ordering::SeqCst);
            if !shared.records.is_empty() {
                break true;
            }
            let now = std::time::Instant::now();
            if now >= deadline {
                break false;
            }
            std::thread::park_timeout(deadline - now);
        };
        shared.waiting.store(false, Ordering::SeqCst);
        ready
    }

    /// Take the oldest record, if any.
    pub fn pop_record(&self) -> Option<TickRecord> {
        self.shared.records.pop()
    }

    /// Take the oldest event, if any.
    pub fn pop_event(&self) -> Option<EngineEvent> {
        self.shared.events.pop()
    }

    /// Records waiting to be taken.
    pub fn pending_records(&self) -> usize {
        self.shared.records.len()
    }

    /// The supervisor state as of the last tick.
    pub fn state(&self) -> SupervisorState {
        state_from_u8(self.shared.state.load(Ordering::SeqCst))
    }

    /// A snapshot of every counter.
    pub fn status(&self) -> EngineStatus {
        let s = &*self.shared;
        let realtime = match s.realtime.load(Ordering::SeqCst) {
            RT_PENDING => RealtimeStatus::Pending,
            0 => RealtimeStatus::NotRequested,
            1 => RealtimeStatus::Applied,
            e => RealtimeStatus::Failed(-e),
        };
        let counters = match lock(&self.idle).as_ref() {
            Some(c) => c.counters(),
            None => *lock(&s.counters),
        };
        EngineStatus {
            running: s.running.load(Ordering::SeqCst),
            state: self.state(),
            ticks: s.ticks.load(Ordering::SeqCst),
            late_ticks: s.late_ticks.load(Ordering::Relaxed),
            missed_ticks: s.missed_ticks.load(Ordering::Relaxed),
            max_lateness_ns: s.max_lateness_ns.load(Ordering::Relaxed),
            max_compute_ns: s.max_compute_ns.load(Ordering::Relaxed),
            resyncs: s.resyncs.load(Ordering::Relaxed),
            inputs_received: s.inputs_received.load(Ordering::Relaxed),
            inputs_dropped: s.inputs_dropped.load(Ordering::Relaxed),
            requests_dropped: s.requests_dropped.load(Ordering::Relaxed),
            records_dropped: s.records_dropped.load(Ordering::Relaxed),
            events_dropped: s.events_dropped.load(Ordering::Relaxed),
            realtime,
            period_ns: self.period_ns,
            phase_lock: PhaseLockState::from_u8(s.phase_state.load(Ordering::Relaxed)),
            phase_lead_ns: match s.phase_lead_ns.load(Ordering::Relaxed) {
                i64::MIN => None,
                v => Some(v),
            },
            phase_shift_ns: s.phase_shift_ns.load(Ordering::Relaxed),
            input_waits: s.input_waits.load(Ordering::Relaxed),
            input_wait_timeouts: s.input_wait_timeouts.load(Ordering::Relaxed),
            counters,
        }
    }
}

impl Drop for Engine {
    fn drop(&mut self) {
        // Join the thread; a panic in it has nowhere to go from a destructor.
        let _ = self.stop();
    }
}

/// What moves the tick starts off the plain grid: the phase lock and the input wait.
struct Pacing {
    lock: PhaseLock,
    wait: InputWait,
}

/// The tick thread. Allocation-free after the first lines (priority, clock read).
fn tick_loop(
    mut cueing: Cueing,
    shared: &Shared,
    period_ns: u64,
    spin_ns: u64,
    priority: i32,
    first_tick: u64,
    pacing: Pacing,
) -> Cueing {
    let Pacing { mut lock, mut wait } = pacing;
    let rt = if priority > 0 {
        match os::set_fifo_priority(priority) {
            Ok(()) => 1,
            Err(errno) => -errno.max(1),
        }
    } else {
        0
    };
    shared.realtime.store(rt, Ordering::SeqCst);

    let mut command = PlatformCommand::default();
    let mut tick = first_tick;
    let mut grid_start_ns = monotonic_ns() + period_ns;
    let mut grid_index: u64 = 0;
    let mut last_state = cueing.state();
    let mut last_receive_ns: u64 = 0;
    let mut phase_shift_ns: i64 = shared.phase_shift_ns.load(Ordering::Relaxed);
    let max_shift_ns = period_ns.min(i64::MAX as u64) as i64 - 1;
    let mut max_lateness_ns: i64 = shared.max_lateness_ns.load(Ordering::Relaxed);
    let mut max_compute_ns: u64 = shared.max_compute_ns.load(Ordering::Relaxed);

    while !shared.stop.load(Ordering::Acquire) {
        let deadline_ns = grid_start_ns + grid_index * period_ns;
        os::sleep_until_ns(deadline_ns.saturating_sub(spin_ns));
        let mut start_ns = monotonic_ns();
        if start_ns < deadline_ns {
            // Before the deadline: warm the caches for the tick. Even when that runs past the
            // deadline it costs the tick little, since the tick then finds warm data: the
            // memory reads are moved, not added (this VM wakes up to ~90 µs late from the
            // sleep, so a margin here would skip the warm-up in most ticks).
            cueing.warm();
            start_ns = monotonic_ns();
        }
        while start_ns < deadline_ns {
            std::hint::spin_loop();
            start_ns = monotonic_ns();
        }
        let (waited, after_wait_ns) = wait.wait(
            deadline_ns,
            start_ns,
            || !shared.inputs.is_empty() || shared.stop.load(Ordering::Relaxed),
            monotonic_ns,
        );
        start_ns = after_wait_ns;
        match waited {
            WaitOutcome::NoWait => {}
            WaitOutcome::Arrived => {
                shared.input_waits.fetch_add(1, Ordering::Relaxed);
            }
            WaitOutcome::TimedOut => {
                shared.input_wait_timeouts.fetch_add(1, Ordering::Relaxed);
            }
        }

        // Control requests, in order.
        while let Some(request) = shared.requests.pop() {
            let accepted = cueing.request(request).is_ok();
            shared.push_event(EngineEvent::Request {
                tick,
                request,
                accepted,
            });
            let now = cueing.state();
            if now != last_state {
                shared.push_event(EngineEvent::State {
                    tick,
                    from: last_state,
                    to: now,
                });
                last_state = now;
            }
        }

        // Inputs: those present now, in order (a flooding producer cannot stall the tick).
        let n_inputs = shared.inputs.len();
        let mut new_receive_ns: Option<u64> = None;
        for _ in 0..n_inputs {
            let Some(incoming) = shared.inputs.pop() else {
                break;
            };
            let verdict = cueing.push_input(&incoming.sample);
            if matches!(verdict, InputVerdict::Accepted) {
                last_receive_ns = incoming.receive_ns;
                new_receive_ns = Some(incoming.receive_ns);
            }
            shared.push_event(EngineEvent::Input {
                seq: incoming.sample.seq,
                t_sender_s: incoming.sample.t_s,
                receive_ns: incoming.receive_ns,
                tick,
                verdict,
            });
        }

        wait.observe(n_inputs);
        let info = cueing.tick(&mut command);
        let end_ns = monotonic_ns();
        if info.state != last_state {
            shared.push_event(EngineEvent::State {
                tick,
                from: last_state,
                to: info.state,
            });
            last_state = info.state;
        }

        let timing = TickTiming {
            deadline_ns,
            start_ns,
            end_ns,
        };
        let record = TickRecord {
            command,
            info,
            timing,
            input_receive_ns: last_receive_ns,
        };
        if shared.records.push(record).is_err() {
            shared.records_dropped.fetch_add(1, Ordering::Relaxed);
        }
        shared.state.store(info.state as u8, Ordering::SeqCst);
        shared.ticks.store(tick + 1, Ordering::SeqCst);
        shared.notify();

        let lateness_ns = timing.lateness_ns();
        if lateness_ns > period_ns as i64 {
            shared.late_ticks.fetch_add(1, Ordering::Relaxed);
        }
        if lateness_ns > MISSED_TICK_NS {
            shared.missed_ticks.fetch_add(1, Ordering::Relaxed);
        }
        if lateness_ns > max_lateness_ns {
            max_lateness_ns = lateness_ns;
            shared.max_lateness_ns.store(lateness_ns, Ordering::Relaxed);
        }
        let compute_ns = timing.compute_ns();
        if compute_ns > max_compute_ns {
            max_compute_ns = compute_ns;
            shared.max_compute_ns.store(compute_ns, Ordering::Relaxed);
        }
        if let Ok(mut counters) = shared.counters.try_lock() {
            *counters = cueing.counters();
        }

        // Phase: the lock's slew plus any manual shift, applied to the next deadline. The lead
        // is taken from the deadline, so a sample that a held tick waited for reads as late.
        let lead_ns = new_receive_ns.map(|r| deadline_ns as i64 - r as i64);
        let manual_ns = shared
            .pending_shift_ns
            .swap(0, Ordering::SeqCst)
            .clamp(-max_shift_ns, max_shift_ns);
        let slew_ns = lock.update(lead_ns); // this tick's lead was measured before the move
        lock.moved(manual_ns);
        let delta_ns = (manual_ns + slew_ns).clamp(-max_shift_ns, max_shift_ns);
        if delta_ns != 0 {
            grid_start_ns = grid_start_ns.saturating_add_signed(delta_ns);
            phase_shift_ns = phase_shift_ns.saturating_add(delta_ns);
            shared
                .phase_shift_ns
                .store(phase_shift_ns, Ordering::Relaxed);
        }
        shared
            .phase_state
            .store(lock.state().to_u8(), Ordering::Relaxed);
        shared
            .phase_lead_ns
            .store(lock.lead_ns().unwrap_or(i64::MIN), Ordering::Relaxed);

        tick += 1;
        grid_index += 1;
        if end_ns > deadline_ns + RESYNC_TICKS * period_ns {
            grid_start_ns = end_ns + period_ns;
            grid_index = 0;
            shared.resyncs.fetch_add(1, Ordering::Relaxed);
            lock.reset();
            wait.reset();
        }
    }
    if let Ok(mut counters) = shared.counters.lock() {
        *counters = cueing.counters();
    }
    cueing
}

/// The three OS calls the engine needs, each a thin wrapper around one libc function.
#[allow(unsafe_code)] // reason: libc FFI (clock_gettime, clock_nanosleep, pthread_setschedparam); each call's arguments are valid locals.
mod os {
    pub fn monotonic_ns() -> u64 {
        let mut ts = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC exists on every Linux.
        let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
        debug_assert_eq!(rc, 0);
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    }

    /// Sleep until the absolute `CLOCK_MONOTONIC` time `deadline_ns` (returns at once if past).
    pub fn sleep_until_ns(deadline_ns: u64) {
        let ts = libc::timespec {
            tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
            tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
        };
        loop {
            // SAFETY: `ts` is a valid timespec; the remainder pointer may be null with TIMER_ABSTIME.
            let rc = unsafe {
                libc::clock_nanosleep(
                    libc::CLOCK_MONOTONIC,
                    libc::TIMER_ABSTIME,
                    &ts,
                    std::ptr::null_mut(),
                )
            };
            if rc != libc::EINTR {
                return;
            }
        }
    }

    /// SCHED_FIFO at `priority` for the calling thread; Err(errno) when not permitted.
    pub fn set_fifo_priority(priority: i32) -> Result<(), i32> {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: pthread_self() is the calling thread; `param` is a valid sched_param.
        let rc =
            unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
        if rc == 0 {
            Ok(())
        } else {
            Err(rc)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cueing::Algorithm;
    use crate::table::Table;

    /// A table with no MPC axes and the default online config: enough for the washout.
    fn washout_table() -> Table {
        Table {
            format_minor: 0,
            producer: "test".into(),
            config_hash: [0; 32],
            config: serde_json::from_str(include_str!("../tests/data/default_config.json"))
                .expect("fixture parses"),
            axes: Vec::new(),
        }
    }

    fn washout_engine(capacity: usize) -> Engine {
        let table = washout_table();
        let cueing = Cueing::new(&table, Algorithm::ClassicalWashout, 1e-3, true).expect("cueing");
        let config = EngineConfig {
            queue_capacity: capacity,
            phase_lock: false,
            ..EngineConfig::default()
        };
        Engine::new(cueing, config).expect("engine")
    }

    fn sample(seq: u64) -> VehicleSample {
        VehicleSample {
            seq,
            t_s: seq as f64 * 1e-3,
            specific_force_m_s2: [0.5, 0.0, 9.80665],
            angular_rate_rad_s: [0.0; 3],
        }
    }

    #[test]
    fn ticks_on_the_grid_and_loses_no_input() {
        let engine = washout_engine(4096);
        engine.start().expect("start");
        engine.request(ControlRequest::Engage).expect("queued");
        let t0 = monotonic_ns();
        let mut seq = 0;
        let mut records = Vec::new();
        while monotonic_ns() - t0 < 300_000_000 {
            seq += 1;
            assert!(engine.push_input(sample(seq)));
            if engine.wait(Duration::from_millis(50)) {
                while let Some(r) = engine.pop_record() {
                    records.push(r);
                }
            }
        }
        engine.stop().expect("stop");
        while let Some(r) = engine.pop_record() {
            records.push(r);
        }
        let status = engine.status();
        assert!(!status.running);
        assert_eq!(records.len() as u64, status.ticks);
        assert!(
            (250..=350).contains(&records.len()),
            "{} ticks in 0.3 s",
            records.len()
        );
        for (k, w) in records.windows(2).enumerate() {
            assert_eq!(w[1].info.tick, w[0].info.tick + 1, "tick {k}");
            if status.resyncs == 0 {
                assert_eq!(w[1].timing.deadline_ns - w[0].timing.deadline_ns, 1_000_000);
            }
            assert!(w[1].timing.start_ns >= w[1].timing.deadline_ns);
        }
        let mut seen = Vec::new();
        let mut states = Vec::new();
        while let Some(e) = engine.pop_event() {
            match e {
                EngineEvent::Input { seq, verdict, .. } => {
                    assert_eq!(verdict, InputVerdict::Accepted);
                    seen.push(seq);
                }
                EngineEvent::Request {
                    request, accepted, ..
                } => {
                    assert_eq!((request, accepted), (ControlRequest::Engage, true));
                }
                EngineEvent::State { to, .. } => states.push(to),
            }
        }
        assert_eq!(seen, (1..=seq).collect::<Vec<_>>());
        assert_eq!(states.first(), Some(&SupervisorState::Engaging));
        assert_eq!(status.counters.accepted, seq);
        assert_eq!(
            status.inputs_dropped + status.records_dropped + status.events_dropped,
            0
        );
        assert_eq!(records.last().map(|r| r.info.input_seq), Some(seq));
    }

    #[test]
    fn a_waiting_consumer_wakes_soon_after_the_tick() {
        let engine = washout_engine(1024);
        engine.start().expect("start");
        let mut wake_us = Vec::new();
        for _ in 0..200 {
            while engine.pop_record().is_some() {}
            if engine.wait(Duration::from_millis(100)) {
                let woke = monotonic_ns();
                if let Some(r) = engine.pop_record() {
                    wake_us.push(woke.saturating_sub(r.timing.end_ns) as f64 / 1e3);
                }
            }
        }
        engine.stop().expect("stop");
        assert!(wake_us.len() > 150);
        wake_us.sort_by(f64::total_cmp);
        let p50 = wake_us[wake_us.len() / 2];
        assert!(p50 < 500.0, "median wake-up {p50} us");
    }

    #[test]
    fn full_queues_are_counted_not_waited_for() {
        let engine = washout_engine(8);
        for seq in 1..=20 {
            assert_eq!(engine.push_input(sample(seq)), seq <= 8);
        }
        engine.start().expect("start");
        std::thread::sleep(Duration::from_millis(50));
        engine.stop().expect("stop");
        let s = engine.status();
        assert_eq!(s.inputs_dropped, 12);
        assert_eq!(engine.pending_records(), 8);
        assert_eq!(s.records_dropped, s.ticks - 8);
        assert!(s.ticks > 20);
    }

    #[test]
    fn bad_settings_and_double_start_are_errors() {
        let engine = washout_engine(8);
        engine.start().expect("start");
        assert!(matches!(engine.start(), Err(CoreError::InvalidRequest(_))));
        engine.stop().expect("stop");
        engine.stop().expect("stop twice is a no-op");
        let table = washout_table();
        for config in [
            EngineConfig {
                tick_rate_hz: 0.0,
                ..EngineConfig::default()
            },
            EngineConfig {
                spin_us: 2000.0,
                ..EngineConfig::default()
            },
            EngineConfig {
                realtime_priority: 100,
                ..EngineConfig::default()
            },
            EngineConfig {
                queue_capacity: 0,
                ..EngineConfig::default()
            },
        ] {
            let cueing =
                Cueing::new(&table, Algorithm::ClassicalWashout, 1e-3, true).expect("cueing");
            assert!(matches!(
                Engine::new(cueing, config),
                Err(CoreError::Config(_))
            ));
        }
    }
}
