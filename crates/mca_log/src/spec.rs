//! What a log holds besides its messages: channels, metadata and attachments, given by the
//! caller (the schema texts have one source, the Python `protocol.SCHEMAS`; the server
//! builds this list with `mca_server.log.channels.log_channels()`).

use std::collections::BTreeMap;

/// One MCAP channel and its schema.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChannelSpec {
    /// Topic name, e.g. `/platform/command`.
    pub topic: String,
    /// Schema name, e.g. `mca_msgs/msg/PlatformCommand`.
    pub schema_name: String,
    /// Schema encoding: `ros2msg`, `jsonschema`.
    pub schema_encoding: String,
    /// The schema text.
    pub schema_data: Vec<u8>,
    /// Message encoding: `cdr`, `json`.
    pub message_encoding: String,
}

/// One attachment (written at creation, stamped with the creation's wall time).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AttachmentSpec {
    pub name: String,
    pub media_type: String,
    pub data: Vec<u8>,
}

/// Everything a log is created with.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LogSpec {
    /// The header's library string, e.g. `mca-server/0.1.0`.
    pub library: String,
    /// `version` of the `mca` metadata record.
    pub version: String,
    /// Unix time minus `CLOCK_MONOTONIC` at start (ns): added to every message time, and
    /// written as `monotonic_to_unix_offset_ns` in the `mca` metadata record.
    pub monotonic_to_unix_offset_ns: i64,
    /// The channels, in id order (ids 1, 2, ... as the Python recorder gives them).
    pub channels: Vec<ChannelSpec>,
    /// Metadata records after `mca`, in order (a record named `mca` replaces the writer's).
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    pub attachments: Vec<AttachmentSpec>,
    /// Uncompressed bytes after which a chunk is closed even between flushes.
    pub chunk_size_bytes: u64,
}

/// The chunk size of the Python recorder.
pub const DEFAULT_CHUNK_SIZE_BYTES: u64 = 256 * 1024;

/// The MCAP profile of every mca log.
pub const PROFILE: &str = "ros2";

impl LogSpec {
    /// A spec with no metadata or attachments and the default chunk size.
    pub fn new(
        library: impl Into<String>,
        version: impl Into<String>,
        monotonic_to_unix_offset_ns: i64,
        channels: Vec<ChannelSpec>,
    ) -> LogSpec {
        LogSpec {
            library: library.into(),
            version: version.into(),
            monotonic_to_unix_offset_ns,
            channels,
            metadata: Vec::new(),
            attachments: Vec::new(),
            chunk_size_bytes: DEFAULT_CHUNK_SIZE_BYTES,
        }
    }

    /// The metadata records in file order: `mca` first (unless the caller gives one).
    pub(crate) fn metadata_records(&self) -> Vec<(String, BTreeMap<String, String>)> {
        let mut out = Vec::with_capacity(self.metadata.len() + 1);
        if !self.metadata.iter().any(|(name, _)| name == "mca") {
            let mca = BTreeMap::from([
                ("version".to_string(), self.version.clone()),
                (
                    "monotonic_to_unix_offset_ns".to_string(),
                    self.monotonic_to_unix_offset_ns.to_string(),
                ),
            ]);
            out.push(("mca".to_string(), mca));
        }
        out.extend(self.metadata.iter().cloned());
        out
    }
}
