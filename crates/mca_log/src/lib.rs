//! The MCAP log of `mca serve`, written from Rust: the same file as the Python recorder
//! (`mca_server.log.recorder`), so that the data plane's records never go through Python.
//!
//! - [`McapLog`]: the writer ([`McapLog::create`] with a [`LogSpec`], [`McapLog::write`],
//!   [`McapLog::flush`], [`McapLog::finish`]).
//! - [`LogThread`]: a `McapLog` on its own thread, fed through a bounded queue
//!   ([`LogThread::spawn`] → [`LogSender::push`], never blocking) and optionally by a drain
//!   function too ([`LogThread::spawn_with_drain`]), flushed every `flush_interval`,
//!   finished at [`LogThread::stop`].
//!
//! A flush closes the current zstd chunk and hands the file to the OS, so a `kill -9` loses
//! at most about one flush interval, and `mca log recover` turns the cut file into a valid
//! one.
//!
//! Memory is flat: the records are the `mcap` crate's, but the chunks and the summary are
//! framed here rather than by `mcap::Writer`, which keeps every chunk index in memory until
//! `finish` (about 0.28 KB per chunk, ~3.3 MB per 10 minutes at a 50 ms flush); the chunk
//! indexes go to an unlinked spill file instead, as the Python recorder's do
//! (`tests/memory.rs` checks it).

mod chunk;
mod error;
mod records;
mod sink;
mod spec;
mod summary;
mod thread;
mod writer;

pub use error::LogError;
pub use spec::{AttachmentSpec, ChannelSpec, LogSpec, DEFAULT_CHUNK_SIZE_BYTES, PROFILE};
pub use thread::{LogSender, LogThread, Record, DEFAULT_FLUSH_INTERVAL};
pub use writer::{ChannelId, LogStats, McapLog};
