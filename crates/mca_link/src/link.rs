//! The server's one Zenoh session and its declarations: the vehicle-motion subscriber
//! (callback on a zenoh thread → [`Plane::ingest`]), the command publishers (put on the
//! engine's tick thread, [`Plane::publish_on_tick`]), the publisher thread that logs the
//! engine's events ([`Plane::pump_once`]), the status publisher, the control and config
//! queryables (handed to the control plane, [`QueryChannel`]) and the liveliness token.

use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use mca_core::engine::{monotonic_ns, Engine};
use mca_core::kinematics::ActuatorGuard;
use zenoh::bytes::Encoding;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::query::Queryable;
use zenoh::{Session, Wait};

use crate::keys::RigKeys;
use crate::plane::{Outlet, Plane};
use crate::queries::{QueryChannel, QueryKind};
use crate::rt;

/// How the publisher thread waits for the next tick at most (it is woken per tick).
const PUMP_WAIT: Duration = Duration::from_millis(20);

/// The hot publishers: the command and a hexapod's actuator set-points.
struct Outlets {
    command: Publisher<'static>,
    actuators: Option<Publisher<'static>>,
}

impl Outlets {
    fn put(&self, outlet: Outlet, bytes: &[u8]) -> bool {
        let to = match (outlet, &self.actuators) {
            (Outlet::Command, _) => &self.command,
            (Outlet::Actuators, Some(p)) => p,
            (Outlet::Actuators, None) => return false,
        };
        to.put(bytes.to_vec()).wait().is_ok()
    }
}

/// What [`Link::open`] needs.
#[derive(Clone, Debug)]
pub struct LinkConfig {
    /// The zenoh session config (JSON5 text, as `zenoh::Config::from_json5` reads it).
    pub zenoh_json5: String,
    pub prefix: String,
    pub rig: String,
    /// SCHED_FIFO priority of the publisher thread and zenoh's threads (0 = normal).
    pub io_priority: i32,
    /// Threads of this process that keep their scheduling (e.g. the Python interpreter's).
    pub keep_tids: Vec<i32>,
    /// Per-tick log records that may wait for the recorder.
    pub log_capacity: usize,
    /// Control/config queries that may wait for the control plane.
    pub query_capacity: usize,
    /// A hexapod's runtime guard: commands pass it, actuator set-points are published.
    pub guard: Option<ActuatorGuard>,
    /// Commands per second at rest (idle or fault, unchanged): a heartbeat
    /// ([`crate::rest::RestHeartbeat`]); at or above the tick rate, every tick's.
    pub rest_command_rate_hz: f64,
}

/// An error of the session or of a declaration, with zenoh's text.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LinkError(pub String);

impl std::fmt::Display for LinkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for LinkError {}

fn err(what: &str) -> impl FnOnce(zenoh::Error) -> LinkError + '_ {
    move |e| LinkError(format!("{what}: {}", zenoh_reason(&e.to_string())))
}

/// A zenoh error's message on one line, without the `at <zenoh source>.rs:<line>.` that
/// zenoh appends (where in zenoh it was raised is not the user's business), also where a
/// nested error put it inside brackets (`[… (os error 98) at …/tcp.rs:61.]`).
fn zenoh_reason(message: &str) -> String {
    let words: Vec<&str> = message.split_whitespace().collect();
    let mut out: Vec<String> = Vec::with_capacity(words.len());
    let mut i = 0;
    while i < words.len() {
        if words[i] == "at" {
            if let Some(closing) = words.get(i + 1).and_then(|w| source_location_tail(w)) {
                match out.last_mut() {
                    Some(last) => last.push_str(closing),
                    None if !closing.is_empty() => out.push(closing.to_owned()),
                    None => {}
                }
                i += 2;
                continue;
            }
        }
        out.push(words[i].to_owned());
        i += 1;
    }
    out.join(" ")
}

/// When `word` is `<path>.rs:<line>`, with an optional `.` and closing brackets after it:
/// those brackets (to keep); otherwise `None`.
fn source_location_tail(word: &str) -> Option<&str> {
    let located = word.trim_end_matches([']', ')', '}']);
    let closing = &word[located.len()..];
    let located = located.strip_suffix('.').unwrap_or(located);
    let (_, line) = located.rsplit_once(".rs:")?;
    (!line.is_empty() && line.bytes().all(|b| b.is_ascii_digit())).then_some(closing)
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Outcome of the SCHED_FIFO requests for the I/O threads.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct IoRealtime {
    pub priority: i32,
    pub raised: u32,
    /// errno of the first refusal (0 = none).
    pub refused_errno: i32,
    pub refused: u32,
}

/// The data plane on its session. [`Link::start`] starts publishing; [`Link::stop`] ends it.
pub struct Link {
    plane: Arc<Plane>,
    keys: RigKeys,
    session: Session,
    outlets: Mutex<Option<Arc<Outlets>>>,
    status_pub: Publisher<'static>,
    subscriber: Mutex<Option<Subscriber<()>>>,
    queryables: Mutex<Vec<Queryable<()>>>,
    token: Mutex<Option<LivelinessToken>>,
    pump: Mutex<Option<JoinHandle<()>>>,
    queries: Arc<QueryChannel>,
    io_priority: i32,
    io_realtime: Mutex<IoRealtime>,
}

impl Link {
    /// Open the session and declare everything; inputs flow into `engine` from here on.
    pub fn open(engine: Arc<Engine>, cfg: &LinkConfig) -> Result<Link, LinkError> {
        let rest_hz = cfg.rest_command_rate_hz;
        if !(rest_hz.is_finite() && rest_hz > 0.0) {
            return Err(LinkError(format!(
                "the rest command rate must be a number > 0 Hz, got {rest_hz}"
            )));
        }
        let rest_period_ticks = (engine.config().tick_rate_hz / rest_hz).round().max(1.0) as u64;
        let zconf = zenoh::Config::from_json5(&cfg.zenoh_json5)
            .map_err(err("the zenoh config is invalid"))?;
        let session = zenoh::open(zconf)
            .wait()
            .map_err(err("cannot open the zenoh session"))?;
        let keys = RigKeys::new(&cfg.prefix, &cfg.rig);
        let capacity = engine.config().queue_capacity;
        let mut plane =
            Plane::new(engine, capacity, cfg.log_capacity).with_rest_period(rest_period_ticks);
        let hot = |key: &str| {
            session
                .declare_publisher(key.to_owned())
                .encoding(Encoding::from("application/cdr"))
                .congestion_control(CongestionControl::Block)
                .priority(Priority::RealTime)
                .express(true)
                .wait()
        };
        let command_pub =
            hot(&keys.platform_command).map_err(err("cannot declare the command publisher"))?;
        let mut actuators_pub = None;
        if let Some(guard) = &cfg.guard {
            plane = plane.with_guard(guard.clone());
            actuators_pub = Some(
                hot(&keys.platform_actuators)
                    .map_err(err("cannot declare the actuator publisher"))?,
            );
        }
        let plane = Arc::new(plane);
        let outlets = Arc::new(Outlets {
            command: command_pub,
            actuators: actuators_pub,
        });
        let on_tick = Arc::clone(&outlets);
        plane.publish_on_tick(move |outlet, bytes| on_tick.put(outlet, bytes));
        let status_pub = session
            .declare_publisher(keys.status.clone())
            .encoding(Encoding::APPLICATION_JSON)
            .wait()
            .map_err(err("cannot declare the status publisher"))?;
        let queries = Arc::new(QueryChannel::new(cfg.query_capacity));
        let mut queryables = Vec::new();
        for (key, kind) in [
            (&keys.control, QueryKind::Control),
            (&keys.config, QueryKind::Config),
        ] {
            let channel = Arc::clone(&queries);
            let reply_key = key.clone();
            let q = session
                .declare_queryable(key.clone())
                .callback(move |query| channel.offer(kind, &reply_key, query))
                .wait()
                .map_err(err("cannot declare a queryable"))?;
            queryables.push(q);
        }
        let ingest = Arc::clone(&plane);
        let io_priority = cfg.io_priority;
        let subscriber = session
            .declare_subscriber(keys.vehicle_motion.clone())
            .callback(move |sample| {
                let receive_ns = monotonic_ns();
                ingest.ingest(&sample.payload().to_bytes(), receive_ns);
            })
            .wait()
            .map_err(err("cannot declare the vehicle-motion subscriber"))?;
        let link = Link {
            plane,
            keys,
            session,
            outlets: Mutex::new(Some(outlets)),
            status_pub,
            subscriber: Mutex::new(Some(subscriber)),
            queryables: Mutex::new(queryables),
            token: Mutex::new(None),
            pump: Mutex::new(None),
            queries,
            io_priority,
            io_realtime: Mutex::new(IoRealtime {
                priority: io_priority,
                ..IoRealtime::default()
            }),
        };
        if io_priority > 0 {
            link.raise_io_threads(&cfg.keep_tids);
        }
        Ok(link)
    }

    /// SCHED_FIFO for zenoh's threads (every thread now but the caller and `keep`).
    fn raise_io_threads(&self, keep: &[i32]) {
        let me = rt::current_tid();
        let mut out = lock(&self.io_realtime);
        for tid in rt::thread_ids() {
            if tid == me || keep.contains(&tid) {
                continue;
            }
            match rt::raise_thread(tid, self.io_priority) {
                Ok(()) => out.raised += 1,
                Err(errno) => {
                    out.refused += 1;
                    if out.refused_errno == 0 {
                        out.refused_errno = errno;
                    }
                }
            }
        }
    }

    /// Start the publisher thread and declare the liveliness token.
    pub fn start(&self) -> Result<(), LinkError> {
        let mut slot = lock(&self.pump);
        if slot.is_some() {
            return Ok(());
        }
        let Some(outlets) = lock(&self.outlets).clone() else {
            return Err(LinkError("the link was stopped; open a new one".into()));
        };
        let plane = Arc::clone(&self.plane);
        let priority = self.io_priority;
        let (tx, rx) = std::sync::mpsc::channel();
        let handle = std::thread::Builder::new()
            .name("mca-publish".into())
            .spawn(move || {
                let rt = if priority > 0 {
                    rt::raise_current(priority).err().unwrap_or(0)
                } else {
                    0
                };
                let _ = tx.send(rt);
                // the commands leave on the tick thread; a record that took the engine's
                // queue (while the sink was being set) is published from here
                let mut put = |outlet: Outlet, bytes: &[u8]| outlets.put(outlet, bytes);
                while plane.pump_once(PUMP_WAIT, &mut put) {}
            })
            .map_err(|e| LinkError(format!("cannot start the publisher thread: {e}")))?;
        if let Ok(errno) = rx.recv() {
            let mut io = lock(&self.io_realtime);
            if errno == 0 && priority > 0 {
                io.raised += 1;
            } else if errno != 0 {
                io.refused += 1;
                if io.refused_errno == 0 {
                    io.refused_errno = errno;
                }
            }
        }
        *slot = Some(handle);
        let token = self
            .session
            .liveliness()
            .declare_token(self.keys.alive.clone())
            .wait()
            .map_err(err("cannot declare the liveliness token"))?;
        *lock(&self.token) = Some(token);
        Ok(())
    }

    /// Stop in order: inputs and the token, the engine, then the publisher thread once it
    /// published and logged every tick; the queryables and the session close last.
    pub fn stop(&self) {
        if let Some(t) = lock(&self.token).take() {
            let _ = t.undeclare().wait();
        }
        if let Some(s) = lock(&self.subscriber).take() {
            let _ = s.undeclare().wait();
        }
        let _ = self.plane.engine().stop();
        self.plane.stop_publishing_on_tick();
        self.plane.finish();
        if let Some(h) = lock(&self.pump).take() {
            let _ = h.join();
        }
        if let Some(outlets) = lock(&self.outlets).take() {
            if let Ok(o) = Arc::try_unwrap(outlets) {
                let _ = o.command.undeclare().wait();
                if let Some(a) = o.actuators {
                    let _ = a.undeclare().wait();
                }
            }
        }
        for q in lock(&self.queryables).drain(..) {
            let _ = q.undeclare().wait();
        }
        self.queries.close();
        let _ = self.session.close().wait();
    }

    pub fn plane(&self) -> &Plane {
        &self.plane
    }

    pub fn queries(&self) -> &QueryChannel {
        &self.queries
    }

    /// Put one status document (JSON text) on `<prefix>/<rig>/status`.
    pub fn put_status(&self, json: &str) -> Result<(), LinkError> {
        self.status_pub
            .put(json.to_owned())
            .wait()
            .map_err(err("cannot put the status"))
    }

    /// The SCHED_FIFO outcome of the I/O threads.
    pub fn io_realtime(&self) -> IoRealtime {
        lock(&self.io_realtime).clone()
    }
}

impl Drop for Link {
    fn drop(&mut self) {
        self.stop();
    }
}

#[cfg(test)]
mod tests {
    use super::zenoh_reason;

    #[test]
    fn zenoh_reasons_lose_the_source_location_and_the_line_breaks() {
        let raw =
            "--> 1:5\n  |\n1 | { ,, }\n  = expected identifier at /x/zenoh-config/src/lib.rs:1486.";
        assert_eq!(
            zenoh_reason(raw),
            "--> 1:5 | 1 | { ,, } = expected identifier"
        );
        assert_eq!(
            zenoh_reason("Unicast not supported for foo protocol at a/lib.rs:183."),
            "Unicast not supported for foo protocol"
        );
        // Inside the brackets of a nested error (a busy endpoint, seen from outside).
        assert_eq!(
            zenoh_reason(
                "Can not create a new TCP listener bound to tcp/127.0.0.1:7447: [127.0.0.1:7447: \
                 Address already in use (os error 98) at /r/zenoh-link-commons/src/tcp.rs:61.]"
            ),
            "Can not create a new TCP listener bound to tcp/127.0.0.1:7447: [127.0.0.1:7447: \
             Address already in use (os error 98)]"
        );
        // An " at " that is not a source location stays.
        assert_eq!(
            zenoh_reason("bind failed at port 7447"),
            "bind failed at port 7447"
        );
    }
}
