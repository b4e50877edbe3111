//! The data plane between Zenoh and the engine, without Zenoh types: what the subscriber's
//! callback does with a payload ([`Plane::ingest`]) and what the publisher thread does with
//! each tick's record and each engine event ([`Plane::pump_once`]), including a hexapod's
//! runtime guard and actuator set-points. Kept apart from the session so that its
//! accounting is tested without a network.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use crossbeam_queue::ArrayQueue;
use mca_core::engine::{monotonic_ns, Engine, EngineEvent, TickRecord};
use mca_core::kinematics::{ActuatorGuard, Actuators, HeldCommand};
use mca_core::supervisor::ControlRequest;
use serde_json::json;

use crate::names::{self, float_text, hex};
use crate::records::{LogQueue, LogRecord, Topic};
use crate::rest::RestHeartbeat;
pub use crate::status::PlaneCounts;
use crate::wire::{self, CommandHeader, VehicleMotion};

/// Most bytes of a malformed payload kept in its log record (hex).
pub const MALFORMED_KEEP_BYTES: usize = 256;
/// Verdicts kept for [`Plane::await_verdict`] (requests come one at a time).
const VERDICT_CAPACITY: usize = 64;
/// How often the publisher thread turns events into log records while the tick thread
/// publishes the commands itself ([`Plane::publish_on_tick`]).
const EVENT_PERIOD: Duration = Duration::from_millis(5);

/// Where the publisher thread puts a payload.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outlet {
    /// `<prefix>/<rig>/platform/command`.
    Command,
    /// `<prefix>/<rig>/platform/actuators` (a hexapod's).
    Actuators,
}

/// Where the publisher thread hands the log records when a writer takes them directly
/// ([`Plane::forward_log`]).
pub type LogForward = Box<dyn FnMut(Vec<LogRecord>) + Send>;

/// A hexapod's set-points for one published command.
struct SetPoints {
    rails: u8,
    actuators: Actuators,
    rail: [f64; 4],
}

/// A control request's outcome as the tick applied it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Verdict {
    pub request: ControlRequest,
    pub accepted: bool,
    pub tick: u64,
}

/// State shared by the subscriber callback, the publisher thread and the control plane.
pub struct Plane {
    engine: Arc<Engine>,
    log: LogQueue,
    /// Samples handed to the engine, in push order, until the engine reports on them.
    pushed: ArrayQueue<(VehicleMotion, u64)>,
    /// Keeps `pushed` and the engine's input queue in the same order with several senders.
    ingest_order: Mutex<()>,
    verdicts: Mutex<VecDeque<Verdict>>,
    verdict_ready: Condvar,
    request_serial: Mutex<()>,
    malformed: AtomicU64,
    queue_full: AtomicU64,
    commands: AtomicU64,
    put_errors: AtomicU64,
    max_put_ns: AtomicU64,
    max_publish_delay_ns: AtomicU64,
    stop: AtomicBool,
    /// A hexapod's runtime guard (only the thread that publishes locks it; the status reads
    /// `actuators_held`, so a control-plane thread never holds a lock the tick waits for).
    guard: Option<Mutex<ActuatorGuard>>,
    actuators_held: AtomicU64,
    /// The guard is holding: the fault of this run of held commands was raised.
    holding: AtomicBool,
    /// Which commands at rest are published (only the thread that publishes locks it).
    rest: Mutex<RestHeartbeat>,
    rest_skipped: AtomicU64,
    /// The tick thread publishes each command ([`Plane::publish_on_tick`]).
    on_tick: AtomicBool,
    /// A log writer that takes the records from the publisher thread ([`Plane::forward_log`]).
    forward: Mutex<Option<LogForward>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn json_bytes(v: &serde_json::Value) -> Vec<u8> {
    v.to_string().into_bytes()
}

impl Plane {
    /// `log_capacity` records of the per-tick topics may wait for the recorder.
    pub fn new(engine: Arc<Engine>, input_capacity: usize, log_capacity: usize) -> Plane {
        Plane {
            engine,
            log: LogQueue::new(log_capacity, 4096),
            pushed: ArrayQueue::new(2 * input_capacity.max(1)),
            ingest_order: Mutex::new(()),
            verdicts: Mutex::new(VecDeque::with_capacity(VERDICT_CAPACITY)),
            verdict_ready: Condvar::new(),
            request_serial: Mutex::new(()),
            malformed: AtomicU64::new(0),
            queue_full: AtomicU64::new(0),
            commands: AtomicU64::new(0),
            put_errors: AtomicU64::new(0),
            max_put_ns: AtomicU64::new(0),
            max_publish_delay_ns: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            guard: None,
            actuators_held: AtomicU64::new(0),
            holding: AtomicBool::new(false),
            rest: Mutex::new(RestHeartbeat::new(1)),
            rest_skipped: AtomicU64::new(0),
            on_tick: AtomicBool::new(false),
            forward: Mutex::new(None),
        }
    }

    /// A hexapod's plane: every command passes `guard` before it is published, and its
    /// actuator set-points are published and logged beside it.
    pub fn with_guard(mut self, guard: ActuatorGuard) -> Plane {
        self.guard = Some(Mutex::new(guard));
        self
    }

    /// At rest (idle or fault, the command unchanged) publish one command in `period_ticks`.
    pub fn with_rest_period(self, period_ticks: u64) -> Plane {
        *lock(&self.rest) = RestHeartbeat::new(period_ticks);
        self
    }

    pub fn engine(&self) -> &Engine {
        &self.engine
    }

    pub fn log(&self) -> &LogQueue {
        &self.log
    }

    /// One payload from the vehicle-motion subscriber, received at `receive_ns`: decoded,
    /// checked and handed to the engine; a malformed one is counted and logged with its bytes.
    pub fn ingest(&self, payload: &[u8], receive_ns: u64) {
        let m = match wire::decode_vehicle_motion(payload) {
            Ok(m) => m,
            Err(err) => {
                self.malformed.fetch_add(1, Ordering::Relaxed);
                let kept = &payload[..payload.len().min(MALFORMED_KEEP_BYTES)];
                self.log_json(
                    Topic::InputRejected,
                    receive_ns,
                    &json!({"reason": "malformed", "detail": err.to_string(),
                            "bytes": payload.len(), "receive_ns": receive_ns,
                            "payload_hex": hex(kept)}),
                );
                return;
            }
        };
        let pushed = {
            let _order = lock(&self.ingest_order);
            // an entry whose push fails below is skipped by seq when the events are paired
            let _ = self.pushed.push((m, receive_ns));
            self.engine.push_input_at(m.sample(), receive_ns)
        };
        if !pushed {
            self.queue_full.fetch_add(1, Ordering::Relaxed);
            self.log_json(
                Topic::InputRejected,
                receive_ns,
                &json!({"seq": m.seq, "reason": "queue_full", "receive_ns": receive_ns,
                        "bytes": payload.len()}),
            );
        }
    }

    /// A request or state event on `/events`: its fields and the time it was logged.
    fn log_event(&self, event: &EngineEvent) {
        let now = monotonic_ns();
        let mut ev: serde_json::Map<String, serde_json::Value> = names::event_fields(event)
            .into_iter()
            .map(|(k, v)| (k.to_owned(), v.into()))
            .collect();
        ev.insert("time_ns".into(), now.into());
        self.log_json(Topic::Events, now, &serde_json::Value::Object(ev));
    }

    fn log_json(&self, topic: Topic, log_ns: u64, v: &serde_json::Value) {
        self.log.push(LogRecord {
            topic,
            log_ns,
            publish_ns: log_ns,
            data: json_bytes(v),
        });
    }

    /// Wait up to `timeout` for the next tick, then publish every record with `put` and log
    /// every event. Returns false once stopped and everything produced was handled.
    pub fn pump_once(&self, timeout: Duration, put: &mut dyn FnMut(Outlet, &[u8]) -> bool) -> bool {
        let stopping = self.stop.load(Ordering::Acquire) && !self.engine.is_running();
        if self.on_tick.load(Ordering::Relaxed) {
            if !stopping {
                std::thread::sleep(timeout.min(EVENT_PERIOD)); // no wake-up per tick
            }
        } else {
            self.engine.wait(timeout);
        }
        while let Some(rec) = self.engine.pop_record() {
            self.publish(&rec, put);
        }
        while let Some(event) = self.engine.pop_event() {
            self.on_event(event);
        }
        if let Some(forward) = lock(&self.forward).as_mut() {
            let records = self.log.drain(usize::MAX);
            if !records.is_empty() {
                forward(records);
            }
        }
        !stopping
    }

    /// The command of `rec` as it may be published, and a hexapod's actuators for it.
    fn guarded(&self, rec: &TickRecord) -> ([f64; 19], Option<SetPoints>) {
        let mut row = rec.command.row;
        let Some(guard) = &self.guard else {
            return (row, None);
        };
        let mut g = lock(guard);
        let mut actuators = Actuators::default();
        let held = g.check(&mut row, &mut actuators);
        let out = SetPoints {
            rails: g.rails_bits(),
            actuators,
            rail: g.rail(&row),
        };
        let total = g.held();
        drop(g);
        self.actuators_held.store(total, Ordering::Relaxed);
        match held {
            Some(why) => self.on_held(&why, total),
            None => self.holding.store(false, Ordering::Relaxed),
        }
        (row, Some(out))
    }

    /// A command was held safe: the first of a run logs a `fault` event and latches fault.
    fn on_held(&self, why: &HeldCommand, total: u64) {
        if self.holding.swap(true, Ordering::Relaxed) {
            return;
        }
        let now = monotonic_ns();
        self.log_json(
            Topic::Events,
            now,
            &json!({"kind": "fault", "what": "actuator_limit", "held": total,
                    "first": [why.to_string()], "time_ns": now}),
        );
        // a full request queue already holds requests the tick applies first; e-stop is
        // asked again by the next held command of a new run
        let _ = self.engine.request(ControlRequest::EStop);
    }

    /// Publish each command on the tick thread that computed it, through `put`, from the
    /// next tick on (no hand-over to another thread: the least latency, one wake-up less per
    /// tick); the publisher thread then only logs events. Call before the engine starts.
    /// [`Plane::stop_publishing_on_tick`] ends it (it also breaks the `Arc` cycle: the
    /// engine's sink holds the plane).
    pub fn publish_on_tick(
        self: &Arc<Self>,
        mut put: impl FnMut(Outlet, &[u8]) -> bool + Send + 'static,
    ) {
        let plane = Arc::clone(self);
        self.on_tick.store(true, Ordering::Relaxed);
        self.engine
            .set_record_sink(Some(Box::new(move |rec: &TickRecord| {
                plane.publish(rec, &mut put);
            })));
    }

    /// Hand every log record to `forward` from the publisher thread (each pump, in queue
    /// order, the JSON ones first) instead of leaving them for [`LogQueue::drain`]: a log
    /// writer in Rust takes them without a Python thread in between.
    pub fn forward_log(&self, forward: LogForward) {
        *lock(&self.forward) = Some(forward);
    }

    /// Back to publishing from the publisher thread ([`Plane::publish_on_tick`]).
    pub fn stop_publishing_on_tick(&self) {
        self.engine.set_record_sink(None);
        self.on_tick.store(false, Ordering::Relaxed);
    }

    fn publish(&self, rec: &TickRecord, put: &mut dyn FnMut(Outlet, &[u8]) -> bool) {
        let (row, actuators) = self.guarded(rec);
        let info = &rec.info;
        if !lock(&self.rest).admit(info.state, info.tick, info.input_seq, &row) {
            self.rest_skipped.fetch_add(1, Ordering::Relaxed);
            self.log_tick(rec, 0);
            return;
        }
        let seq = self.commands.fetch_add(1, Ordering::Relaxed) + 1;
        let stamp_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as i64);
        let header = CommandHeader {
            state: rec.info.state as u8,
            seq,
            tick: rec.info.tick,
            stamp_ns,
            input_seq: rec.info.input_seq,
        };
        let bytes = wire::encode_platform_command(&header, &row);
        let before_ns = monotonic_ns();
        if !put(Outlet::Command, &bytes) {
            self.put_errors.fetch_add(1, Ordering::Relaxed);
        }
        let publish_ns = monotonic_ns();
        if let Some(p) = actuators {
            let bytes = wire::encode_actuator_command(p.rails, &header, &p.actuators, &p.rail);
            if !put(Outlet::Actuators, &bytes) {
                self.put_errors.fetch_add(1, Ordering::Relaxed);
            }
            self.log.push(LogRecord {
                topic: Topic::PlatformActuators,
                log_ns: publish_ns,
                publish_ns,
                data: bytes.to_vec(),
            });
        }
        self.max_put_ns
            .fetch_max(publish_ns - before_ns, Ordering::Relaxed);
        self.max_publish_delay_ns.fetch_max(
            publish_ns.saturating_sub(rec.timing.end_ns),
            Ordering::Relaxed,
        );
        self.log.push(LogRecord {
            topic: Topic::PlatformCommand,
            log_ns: publish_ns,
            publish_ns,
            data: bytes.to_vec(),
        });
        self.log_tick(rec, publish_ns);
    }

    /// The tick's timing record; `publish_ns` 0: its command was not published (at rest).
    fn log_tick(&self, rec: &TickRecord, publish_ns: u64) {
        self.log.push(LogRecord {
            topic: Topic::Tick,
            log_ns: rec.timing.start_ns,
            publish_ns: rec.timing.start_ns,
            data: wire::encode_tick_timing(rec, publish_ns).to_vec(),
        });
    }

    /// The pushed sample the engine reports on (pairs in push order, skipping orphans).
    fn take_pushed(&self, seq: u64, receive_ns: u64) -> Option<VehicleMotion> {
        while let Some((m, r)) = self.pushed.pop() {
            if m.seq == seq && r == receive_ns {
                return Some(m);
            }
        }
        None
    }

    fn on_event(&self, event: EngineEvent) {
        match event {
            EngineEvent::Input {
                seq,
                receive_ns,
                tick,
                verdict,
                ..
            } => {
                let m = self.take_pushed(seq, receive_ns).unwrap_or(VehicleMotion {
                    seq,
                    stamp_ns: 0, // not expected: every pushed sample is paired
                    specific_force_m_s2: [f64::NAN; 3],
                    angular_rate_rad_s: [f64::NAN; 3],
                });
                let code = names::verdict_code(verdict);
                self.log.push(LogRecord {
                    topic: Topic::VehicleMotion,
                    log_ns: receive_ns,
                    publish_ns: receive_ns,
                    data: wire::encode_received_motion(code, &m, receive_ns, tick).to_vec(),
                });
                if let Some(reason) = names::reject_reason(verdict) {
                    let values: Vec<String> = m
                        .specific_force_m_s2
                        .iter()
                        .chain(&m.angular_rate_rad_s)
                        .map(|v| float_text(*v))
                        .collect();
                    self.log_json(
                        Topic::InputRejected,
                        receive_ns,
                        &json!({"seq": seq, "reason": reason, "receive_ns": receive_ns,
                                "tick": tick, "values": values}),
                    );
                }
            }
            EngineEvent::Request {
                tick,
                request,
                accepted,
            } => {
                {
                    let mut v = lock(&self.verdicts);
                    if v.len() == VERDICT_CAPACITY {
                        v.pop_front();
                    }
                    v.push_back(Verdict {
                        request,
                        accepted,
                        tick,
                    });
                }
                self.verdict_ready.notify_all();
                self.log_event(&event);
            }
            EngineEvent::State { .. } => self.log_event(&event),
        }
    }

    /// Queue `request` for the next tick and wait for its verdict (at most `timeout`).
    /// Err: the request queue is full, the engine refused it, or no verdict came in time.
    pub fn request(&self, request: ControlRequest, timeout: Duration) -> Result<Verdict, String> {
        let _serial = lock(&self.request_serial);
        lock(&self.verdicts).clear(); // verdicts of earlier, timed-out requests
        match self.engine.request(request) {
            Ok(true) => {}
            Ok(false) => return Err("control queue full, request dropped".into()),
            Err(e) => return Err(e.to_string()),
        }
        let deadline = std::time::Instant::now() + timeout;
        let mut v = lock(&self.verdicts);
        loop {
            if let Some(k) = v.iter().position(|x| x.request == request) {
                let verdict = v[k];
                v.remove(k);
                return Ok(verdict);
            }
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Err(format!("no verdict in {} s", timeout.as_secs_f64()));
            }
            v = self
                .verdict_ready
                .wait_timeout(v, left)
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .0;
        }
    }

    /// No more ticks are wanted: once the engine has stopped, [`Plane::pump_once`] handles
    /// what is left and returns false.
    pub fn finish(&self) {
        self.stop.store(true, Ordering::Release);
    }

    /// The counters now.
    pub fn counts(&self) -> PlaneCounts {
        PlaneCounts {
            malformed: self.malformed.load(Ordering::Relaxed),
            queue_full: self.queue_full.load(Ordering::Relaxed),
            commands_published: self.commands.load(Ordering::Relaxed),
            commands_skipped_at_rest: self.rest_skipped.load(Ordering::Relaxed),
            put_errors: self.put_errors.load(Ordering::Relaxed),
            max_put_ns: self.max_put_ns.load(Ordering::Relaxed),
            max_publish_delay_ns: self.max_publish_delay_ns.load(Ordering::Relaxed),
            log_dropped: self.log.dropped(),
            actuators_held: self
                .guard
                .as_ref()
                .map(|_| self.actuators_held.load(Ordering::Relaxed)),
        }
    }
}
