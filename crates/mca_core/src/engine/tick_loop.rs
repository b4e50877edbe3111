//! The tick thread: sleep to the deadline (or to an input queued in the early-start window
//! before it), warm, spin, maybe hold for a late input, then requests → inputs → tick
//! ([`crate::step`]), then hand the record over and move the grid.
//!
//! Allocation-free after the first lines (priority, clock read): every queue was allocated
//! in [`super::Engine::new`], and nothing here blocks on a handle. A record sink, when the
//! embedder sets one ([`super::Engine::set_record_sink`]), is the embedder's code.

use std::sync::atomic::Ordering;

use super::input_wait::{InputWait, WaitOutcome};
use super::os;
use super::phase::PhaseLock;
use super::shared::Shared;
use super::Incoming;
use super::{EngineEvent, TickRecord, TickTiming, MISSED_TICK_NS, RESYNC_TICKS};
use crate::cueing::Cueing;
use crate::sample::{InputVerdict, PlatformCommand};
use crate::step::{step, StepEvents};
use crate::supervisor::{ControlRequest, SupervisorState, TransitionCause};

/// The early-start window is used while inputs come: within this many ticks of the last
/// tick that took one (a sender at 100 Hz keeps it; a server without a client sleeps once
/// per tick, to the deadline).
const EARLY_ARMED_TICKS: u64 = 32;

/// Stack the tick thread writes once before its first tick: the deeper call paths of later
/// states (engage, parking, a fault) then find their stack pages mapped (and locked under
/// the server's `mlockall`) instead of faulting them in mid-drive. A spawned thread has
/// 2 MiB of stack.
const STACK_PREFAULT_BYTES: usize = 256 * 1024;

#[inline(never)]
fn prefault_stack() {
    let pages = [0u8; STACK_PREFAULT_BYTES];
    std::hint::black_box(&pages);
}

/// What moves the tick starts off the plain grid: the phase lock and the input wait.
pub(super) struct Pacing {
    pub lock: PhaseLock,
    pub wait: InputWait,
}

/// The fixed settings of one run of the thread.
pub(super) struct LoopSettings {
    pub period_ns: u64,
    pub spin_ns: u64,
    /// Early-start window before each deadline (ns; 0 = off).
    pub early_ns: u64,
    pub priority: i32,
    /// The tick number of the first tick of this run (ticks count on across restarts).
    pub first_tick: u64,
}

/// The deadline grid `grid_start + grid_index · period` and the moves made to it.
struct Grid {
    start_ns: u64,
    index: u64,
    period_ns: u64,
    /// Sum of every move so far (ns), as reported in the status.
    shift_ns: i64,
    /// Largest move in one tick: less than one period (ns).
    max_shift_ns: i64,
}

impl Grid {
    fn deadline_ns(&self) -> u64 {
        self.start_ns + self.index * self.period_ns
    }

    /// The phase lock's slew plus any manual shift, applied to the next deadline. The lead
    /// is taken from the deadline, so a sample that a held tick waited for reads as late.
    fn move_phase(&mut self, shared: &Shared, lock: &mut PhaseLock, lead_ns: Option<i64>) {
        let phase = &shared.phase;
        let manual_ns = phase
            .pending_shift_ns
            .swap(0, Ordering::SeqCst)
            .clamp(-self.max_shift_ns, self.max_shift_ns);
        let slew_ns = lock.update(lead_ns); // this tick's lead was measured before the move
        lock.moved(manual_ns);
        let delta_ns = (manual_ns + slew_ns).clamp(-self.max_shift_ns, self.max_shift_ns);
        if delta_ns != 0 {
            self.start_ns = self.start_ns.saturating_add_signed(delta_ns);
            self.shift_ns = self.shift_ns.saturating_add(delta_ns);
            phase.shift_ns.store(self.shift_ns, Ordering::Relaxed);
        }
        phase.state.store(lock.state().to_u8(), Ordering::Relaxed);
        phase
            .lead_ns
            .store(lock.lead_ns().unwrap_or(i64::MIN), Ordering::Relaxed);
    }
}

/// Sleep until `deadline − spin`, warm the caches if there is time left, spin to the
/// deadline; the start time (ns).
fn reach_deadline(cueing: &Cueing, deadline_ns: u64, spin_ns: u64) -> u64 {
    os::sleep_until_ns(deadline_ns.saturating_sub(spin_ns));
    let mut start_ns = os::monotonic_ns();
    if start_ns < deadline_ns {
        // Before the deadline: warm the caches for the tick. Even when that runs past the
        // deadline it costs the tick little, since the tick then finds warm data: the
        // memory reads are moved, not added. No margin is kept before the deadline: the
        // sleep often returns late by more than the warm-up takes, and a margin would then
        // skip the warm-up in most ticks.
        cueing.warm();
        start_ns = os::monotonic_ns();
    }
    while start_ns < deadline_ns {
        std::hint::spin_loop();
        start_ns = os::monotonic_ns();
    }
    start_ns
}

/// Sleep until `deadline − early`, warm the caches, then park until an input is pushed or
/// the deadline, whichever is first; the start time (ns). A sample pushed in the window (the
/// phase lock puts it there) starts its tick at once instead of at the grid point; the grid
/// itself does not move, so the command rate stays the tick rate. A sample queued before
/// the window does not start the tick early: it came early, and a tick started at the
/// window's opening would leave the sample due in the window to the next tick, a state the
/// phase lock (which sees the lead modulo the period) would not leave.
fn reach_deadline_or_input(
    cueing: &Cueing,
    shared: &Shared,
    deadline_ns: u64,
    early_ns: u64,
) -> u64 {
    os::sleep_until_ns(deadline_ns.saturating_sub(early_ns));
    cueing.warm();
    let pushes = &shared.drops.inputs_received;
    let before = pushes.load(Ordering::SeqCst);
    let pushed = || {
        (pushes.load(Ordering::SeqCst) != before && !shared.queues.inputs.is_empty())
            || shared.control.stop.load(Ordering::Relaxed)
    };
    let mut now_ns = os::monotonic_ns();
    while now_ns < deadline_ns && !pushed() {
        shared.park_tick_until(deadline_ns, &pushed);
        now_ns = os::monotonic_ns();
    }
    now_ns
}

/// Count a held start in the status.
fn count_wait(shared: &Shared, waited: WaitOutcome) {
    let c = &shared.counters;
    match waited {
        WaitOutcome::NoWait => {}
        WaitOutcome::Arrived => {
            c.input_waits.fetch_add(1, Ordering::Relaxed);
        }
        WaitOutcome::TimedOut => {
            c.input_wait_timeouts.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// The largest lateness and compute time seen so far (kept locally, published on change).
struct Maxima {
    lateness_ns: i64,
    compute_ns: u64,
}

/// Count the tick's lateness and compute time.
fn count_timing(shared: &Shared, timing: &TickTiming, period_ns: u64, max: &mut Maxima) {
    let c = &shared.counters;
    let lateness_ns = timing.lateness_ns();
    if lateness_ns > period_ns as i64 {
        c.late_ticks.fetch_add(1, Ordering::Relaxed);
    }
    if lateness_ns > MISSED_TICK_NS {
        c.missed_ticks.fetch_add(1, Ordering::Relaxed);
    }
    if lateness_ns > max.lateness_ns {
        max.lateness_ns = lateness_ns;
        c.max_lateness_ns.store(lateness_ns, Ordering::Relaxed);
    }
    let compute_ns = timing.compute_ns();
    if compute_ns > max.compute_ns {
        max.compute_ns = compute_ns;
        c.max_compute_ns.store(compute_ns, Ordering::Relaxed);
    }
}

/// Turns what a step does into engine events of tick `tick`.
struct Report<'a> {
    shared: &'a Shared,
    tick: u64,
    /// Receive time of the last accepted input of this tick.
    new_receive_ns: Option<u64>,
}

impl StepEvents<Incoming> for Report<'_> {
    fn request(&mut self, request: ControlRequest, accepted: bool) {
        self.shared.push_event(EngineEvent::Request {
            tick: self.tick,
            request,
            accepted,
        });
    }

    fn input(&mut self, incoming: &Incoming, verdict: InputVerdict) {
        if matches!(verdict, InputVerdict::Accepted) {
            self.new_receive_ns = Some(incoming.receive_ns);
        }
        self.shared.push_event(EngineEvent::Input {
            seq: incoming.sample.seq,
            t_sender_s: incoming.sample.t_s,
            receive_ns: incoming.receive_ns,
            tick: self.tick,
            verdict,
        });
    }

    fn state(&mut self, from: SupervisorState, to: SupervisorState, cause: TransitionCause) {
        self.shared.push_event(EngineEvent::State {
            tick: self.tick,
            from,
            to,
            cause,
        });
    }
}

/// The tick thread's body; returns the cueing state when asked to stop.
pub(super) fn tick_loop(
    mut cueing: Cueing,
    shared: &Shared,
    settings: LoopSettings,
    pacing: Pacing,
) -> Cueing {
    let Pacing { mut lock, mut wait } = pacing;
    let LoopSettings {
        period_ns,
        spin_ns,
        early_ns,
        priority,
        first_tick,
    } = settings;
    if priority > 0 {
        shared.set_realtime(true, os::set_fifo_priority(priority));
    } else {
        shared.set_realtime(false, Ok(()));
    }

    shared.register_tick_thread();
    prefault_stack();
    let mut command = PlatformCommand::default();
    let mut tick = first_tick;
    let mut grid = Grid {
        start_ns: os::monotonic_ns() + period_ns,
        index: 0,
        period_ns,
        shift_ns: shared.phase.shift_ns.load(Ordering::Relaxed),
        max_shift_ns: period_ns.min(i64::MAX as u64) as i64 - 1,
    };
    let mut last_receive_ns: u64 = 0;
    let mut ticks_without_input = EARLY_ARMED_TICKS;
    let mut max = Maxima {
        lateness_ns: shared.counters.max_lateness_ns.load(Ordering::Relaxed),
        compute_ns: shared.counters.max_compute_ns.load(Ordering::Relaxed),
    };
    let queues = &shared.queues;

    while !shared.control.stop.load(Ordering::Acquire) {
        let deadline_ns = grid.deadline_ns();
        let ready = || !queues.inputs.is_empty() || shared.control.stop.load(Ordering::Relaxed);
        let start_ns = if early_ns > 0 && ticks_without_input < EARLY_ARMED_TICKS {
            reach_deadline_or_input(&cueing, shared, deadline_ns, early_ns)
        } else {
            reach_deadline(&cueing, deadline_ns, spin_ns)
        };
        let (waited, start_ns) =
            wait.wait(deadline_ns, start_ns, ready, os::monotonic_ns, |until| {
                shared.park_tick_until(until, &ready)
            });
        count_wait(shared, waited);

        // Requests, then the inputs present now, in order (a flooding producer cannot
        // stall the tick), then the tick.
        let n_inputs = queues.inputs.len();
        let mut report = Report {
            shared,
            tick,
            new_receive_ns: None,
        };
        let info = step(
            &mut cueing,
            std::iter::from_fn(|| queues.requests.pop()),
            (0..n_inputs).map_while(|_| queues.inputs.pop()),
            &mut command,
            &mut report,
        );
        let end_ns = os::monotonic_ns();
        let new_receive_ns = report.new_receive_ns;
        if let Some(receive_ns) = new_receive_ns {
            last_receive_ns = receive_ns;
        }
        wait.observe(n_inputs);
        ticks_without_input = if n_inputs > 0 {
            0
        } else {
            ticks_without_input.saturating_add(1)
        };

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
        let sunk = match shared.sink.try_lock() {
            Ok(mut sink) => sink.as_mut().map(|f| f(&record)).is_some(),
            Err(_) => false, // being replaced: this one record takes the queue
        };
        if !sunk && queues.records.push(record).is_err() {
            shared.drops.records_dropped.fetch_add(1, Ordering::Relaxed);
        }
        shared
            .control
            .state
            .store(info.state as u8, Ordering::SeqCst);
        shared.counters.ticks.store(tick + 1, Ordering::SeqCst);
        shared.notify();

        count_timing(shared, &timing, period_ns, &mut max);
        if let Ok(mut counters) = shared.counters.cueing.try_lock() {
            *counters = cueing.counters();
        }
        let lead_ns = new_receive_ns.map(|r| deadline_ns as i64 - r as i64);
        grid.move_phase(shared, &mut lock, lead_ns);

        tick += 1;
        grid.index += 1;
        if end_ns > deadline_ns + RESYNC_TICKS * period_ns {
            grid.start_ns = end_ns + period_ns;
            grid.index = 0;
            shared.counters.resyncs.fetch_add(1, Ordering::Relaxed);
            lock.reset();
            wait.reset();
        }
    }
    if let Ok(mut counters) = shared.counters.cueing.lock() {
        *counters = cueing.counters();
    }
    cueing
}
