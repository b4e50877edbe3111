//! The control plane's inbox: `control` and `config` queries, taken from zenoh's callback
//! thread into a bounded channel that the Python server waits on (with the GIL released)
//! and answers with [`PendingQuery::reply`] / [`PendingQuery::reply_err`]. A full inbox
//! answers at once with an error reply instead of blocking zenoh's thread.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::Mutex;
use std::time::Duration;

use zenoh::query::Query;
use zenoh::Wait;

/// Which queryable a query came to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QueryKind {
    Control,
    Config,
}

impl QueryKind {
    pub fn name(self) -> &'static str {
        match self {
            QueryKind::Control => "control",
            QueryKind::Config => "config",
        }
    }
}

/// A query waiting for its answer (dropping it unanswered ends it with no reply).
pub struct PendingQuery {
    pub kind: QueryKind,
    /// The request text: the payload, else the `request=` (or `cmd=`) parameter, trimmed
    /// and lower-cased.
    pub request: String,
    reply_key: String,
    query: Query,
}

impl PendingQuery {
    /// A reply (JSON text) on the queryable's key.
    pub fn reply(&self, json: &str) -> Result<(), String> {
        self.query
            .reply(self.reply_key.clone(), json.to_owned())
            .wait()
            .map_err(|e| e.to_string())
    }

    /// An error reply (JSON text).
    pub fn reply_err(&self, json: &str) -> Result<(), String> {
        self.query
            .reply_err(json.to_owned())
            .wait()
            .map_err(|e| e.to_string())
    }
}

fn request_text(query: &Query) -> String {
    if let Some(p) = query.payload() {
        if !p.is_empty() {
            return String::from_utf8_lossy(&p.to_bytes()).trim().to_lowercase();
        }
    }
    let params = query.parameters();
    params
        .get("request")
        .or_else(|| params.get("cmd"))
        .unwrap_or("")
        .trim()
        .to_lowercase()
}

/// The bounded inbox.
pub struct QueryChannel {
    tx: Mutex<Option<SyncSender<PendingQuery>>>,
    rx: Mutex<Receiver<PendingQuery>>,
    refused: AtomicU64,
    closed: AtomicBool,
}

impl QueryChannel {
    pub fn new(capacity: usize) -> QueryChannel {
        let (tx, rx) = std::sync::mpsc::sync_channel(capacity.max(1));
        QueryChannel {
            tx: Mutex::new(Some(tx)),
            rx: Mutex::new(rx),
            refused: AtomicU64::new(0),
            closed: AtomicBool::new(false),
        }
    }

    /// From zenoh's callback: queue the query, or refuse it at once when the inbox is full.
    pub fn offer(&self, kind: QueryKind, reply_key: &str, query: Query) {
        let pending = PendingQuery {
            kind,
            request: request_text(&query),
            reply_key: reply_key.to_owned(),
            query,
        };
        let tx = self
            .tx
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .clone();
        let Some(tx) = tx else {
            return; // closed: dropped without a reply
        };
        if let Err(TrySendError::Full(p) | TrySendError::Disconnected(p)) = tx.try_send(pending) {
            self.refused.fetch_add(1, Ordering::Relaxed);
            let _ =
                p.reply_err(r#"{"ok": false, "error": "server busy: too many queries waiting"}"#);
        }
    }

    /// The next query, waiting at most `timeout`; None on timeout or once closed.
    pub fn next(&self, timeout: Duration) -> Option<PendingQuery> {
        if self.closed.load(Ordering::Acquire) {
            return None;
        }
        let rx = self
            .rx
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        rx.recv_timeout(timeout).ok()
    }

    /// Queries refused because the inbox was full.
    pub fn refused(&self) -> u64 {
        self.refused.load(Ordering::Relaxed)
    }

    /// No more queries are taken; waiting ones are dropped unanswered.
    pub fn close(&self) {
        self.closed.store(true, Ordering::Release);
        self.tx
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take();
    }
}
