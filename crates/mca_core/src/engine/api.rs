//! The [`Engine`] handle: checks the settings, allocates the queues, starts and stops the
//! tick thread, and hands inputs, requests, records and events across (never blocking the
//! tick thread).

use std::sync::atomic::{fence, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use super::input_wait::InputWait;
use super::phase::PhaseLock;
use super::shared::{lock, EngineStatus, Shared};
use super::tick_loop::{tick_loop, LoopSettings, Pacing};
use super::{monotonic_ns, EngineConfig, EngineEvent, Incoming, TickRecord};
use crate::cueing::Cueing;
use crate::sample::VehicleSample;
use crate::supervisor::{ControlRequest, SupervisorState};
use crate::CoreError;

/// The real-time engine: owns the tick thread and the queues.
pub struct Engine {
    shared: Arc<Shared>,
    config: EngineConfig,
    period_ns: u64,
    /// The cueing state while the thread is not running (lock order: `handle`, then `idle`).
    idle: Mutex<Option<Cueing>>,
    handle: Mutex<Option<JoinHandle<Cueing>>>,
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
        if config.early_start_ns >= period_ns {
            return Err(CoreError::Config(format!(
                "engine.early_start must be below the period ({} us), got {} us",
                period_ns as f64 / 1e3,
                config.early_start_ns as f64 / 1e3
            )));
        }
        let phase = PhaseLock::new(config.phase_lock, period_ns, config.phase_target_ns).state();
        let shared = Arc::new(Shared::new(
            config.queue_capacity,
            cueing.state(),
            cueing.counters(),
            phase,
        ));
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
            return Err(CoreError::Transition {
                request: "start",
                state: "running",
            });
        };
        self.shared.control.stop.store(false, Ordering::SeqCst);
        self.shared.control.running.store(true, Ordering::SeqCst);
        let shared = Arc::clone(&self.shared);
        let settings = LoopSettings {
            period_ns: self.period_ns,
            spin_ns: (self.config.spin_us * 1e3).round() as u64,
            early_ns: self.config.early_start_ns,
            priority: self.config.realtime_priority,
            first_tick: self.shared.counters.ticks.load(Ordering::SeqCst),
        };
        let pacing = Pacing {
            lock: PhaseLock::new(
                self.config.phase_lock,
                self.period_ns,
                self.config.phase_target_ns,
            ),
            wait: InputWait::new(self.config.input_wait_ns),
        };
        let spawned = std::thread::Builder::new()
            .name("mca-tick".into())
            .spawn(move || tick_loop(cueing, &shared, settings, pacing));
        match spawned {
            Ok(handle) => {
                *handle_slot = Some(handle);
                Ok(())
            }
            Err(err) => {
                // The closure (and the Cueing in it) is lost with the failed spawn.
                self.shared.control.running.store(false, Ordering::SeqCst);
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
        self.shared.control.stop.store(true, Ordering::SeqCst);
        let joined = handle.join();
        self.shared.control.running.store(false, Ordering::SeqCst);
        match joined {
            Ok(cueing) => {
                *lock(&self.idle) = Some(cueing);
                Ok(())
            }
            Err(_) => Err(CoreError::WorkerPanic("the tick thread")),
        }
    }

    /// Hand each tick's record to `sink` on the tick thread from the next tick on, instead of
    /// the record queue ([`Engine::pop_record`]); `None` returns to the queue. The sink runs
    /// inside the tick: whatever it spends (a put that blocks) delays the next ticks, which
    /// then catch up on the grid. Set it before [`Engine::start`] so that no record takes
    /// the queue first. Waits for a running call of the old sink to return.
    pub fn set_record_sink(&self, sink: Option<super::RecordSink>) {
        *lock(&self.shared.sink) = sink;
    }

    /// True while the tick thread runs.
    pub fn is_running(&self) -> bool {
        self.shared.control.running.load(Ordering::SeqCst)
    }

    /// Hand a sample over, stamped with the receive time now. Never blocks; false = queue full
    /// (the sample is dropped and counted).
    pub fn push_input(&self, sample: VehicleSample) -> bool {
        self.push_input_at(sample, monotonic_ns())
    }

    /// As [`Engine::push_input`] with an explicit receive time (ns, `CLOCK_MONOTONIC`).
    pub fn push_input_at(&self, sample: VehicleSample, receive_ns: u64) -> bool {
        self.shared
            .drops
            .inputs_received
            .fetch_add(1, Ordering::Relaxed);
        if self
            .shared
            .queues
            .inputs
            .push(Incoming { sample, receive_ns })
            .is_err()
        {
            self.shared
                .drops
                .inputs_dropped
                .fetch_add(1, Ordering::Relaxed);
            return false;
        }
        self.shared.wake_tick(); // a tick holding its start for this input
        true
    }

    /// Move the deadline grid by `delta_ns` (positive = later ticks), applied at the next
    /// tick: that one interval becomes `period + delta`. `|delta| < period`, else an error.
    /// Moves requested before the next tick add up (clamped to less than one period).
    /// With the phase lock on, the lock pulls the phase back to its target afterwards.
    pub fn shift_phase(&self, delta_ns: i64) -> Result<(), CoreError> {
        if delta_ns.unsigned_abs() >= self.period_ns {
            return Err(CoreError::BadArgument(format!(
                "engine: |shift_phase delta| must be < the period ({} ns), got {delta_ns}",
                self.period_ns
            )));
        }
        self.shared
            .phase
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
            let tick = self.shared.counters.ticks.load(Ordering::SeqCst);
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
                    cause: cueing.transition_cause(),
                });
            }
            self.shared
                .control
                .state
                .store(after as u8, Ordering::SeqCst);
            return verdict.map(|()| true);
        }
        if self.shared.queues.requests.push(request).is_err() {
            self.shared
                .drops
                .requests_dropped
                .fetch_add(1, Ordering::Relaxed);
            return Ok(false);
        }
        Ok(true)
    }

    /// Block until a record is ready or `timeout` passes; true = a record is ready.
    pub fn wait(&self, timeout: Duration) -> bool {
        let shared = &*self.shared;
        if !shared.queues.records.is_empty() {
            return true;
        }
        let deadline = std::time::Instant::now() + timeout;
        let _serial = lock(&shared.wakeup.wait_lock);
        {
            *lock(&shared.wakeup.waiter) = Some(std::thread::current());
        }
        let ready = loop {
            shared.wakeup.waiting.store(true, Ordering::SeqCst);
            fence(Ordering::SeqCst);
            if !shared.queues.records.is_empty() {
                break true;
            }
            let now = std::time::Instant::now();
            if now >= deadline {
                break false;
            }
            std::thread::park_timeout(deadline - now);
        };
        shared.wakeup.waiting.store(false, Ordering::SeqCst);
        ready
    }

    /// Take the oldest record, if any.
    pub fn pop_record(&self) -> Option<TickRecord> {
        self.shared.queues.records.pop()
    }

    /// Take the oldest event, if any.
    pub fn pop_event(&self) -> Option<EngineEvent> {
        self.shared.queues.events.pop()
    }

    /// Records waiting to be taken.
    pub fn pending_records(&self) -> usize {
        self.shared.queues.records.len()
    }

    /// The supervisor state as of the last tick.
    pub fn state(&self) -> SupervisorState {
        self.shared.state()
    }

    /// A snapshot of every counter.
    pub fn status(&self) -> EngineStatus {
        let counters = match lock(&self.idle).as_ref() {
            Some(c) => c.counters(),
            None => *lock(&self.shared.counters.cueing),
        };
        self.shared.status(self.period_ns, counters)
    }
}

impl Drop for Engine {
    fn drop(&mut self) {
        // Join the thread; a panic in it has nowhere to go from a destructor.
        let _ = self.stop();
    }
}
