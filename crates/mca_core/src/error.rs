//! The one error type of the core.
//!
//! One variant per failure; every message names the file section, field, array, argument
//! or axis at fault so that a user sees what is wrong without a debugger. The Python
//! bindings map these onto the `mca_server.errors` tree in one place,
//! `crates/mca_py/src/errors.rs`:
//!
//! | variant | Python |
//! |---|---|
//! | the table variants (`BadMagic` … `IndexOutOfRange`, `Io`) | `TableError` |
//! | `Config` | `ConfigError` |
//! | `Transition` | `StateError` |
//! | `BadArgument`, `OutputTooLarge` | `InputError` |
//! | `TreeBuild` | `BuildError` |
//! | `WorkerPanic`, `Engine` | `McaError` |

use std::path::PathBuf;

/// Bytes in a GiB (for messages).
const GIB: f64 = (1u64 << 30) as f64;

/// Every failure of the core, one variant each, with a message naming what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// The first 8 bytes are not `\x89MCAT\r\n\x1a`.
    #[error(
        "bad magic: expected 89 4D 43 41 54 0D 0A 1A (\\x89MCAT\\r\\n\\x1a), found {found:02X?}"
    )]
    BadMagic {
        /// The 8 bytes found at offset 0.
        found: [u8; 8],
    },

    /// `format_major` is not the one this reader understands.
    #[error("unsupported format version {major}.x (this reader reads 1.x)")]
    UnsupportedVersion {
        /// The `format_major` field of the header.
        major: u16,
    },

    /// The file ends before the section `what` does.
    #[error("truncated {what}: the file needs {expected} bytes, it has {actual}")]
    Truncated {
        /// Which part of the file is cut short (`header`, `metadata`, `payload`, `crc`).
        what: &'static str,
        /// Bytes the header says the file has (at least).
        expected: u64,
        /// Bytes the file has.
        actual: u64,
    },

    /// The file is longer than `align8(72 + meta_len) + payload_len + 4`.
    #[error("trailing bytes: the header describes {expected} bytes, the file has {actual}")]
    TrailingBytes {
        /// Bytes the header describes.
        expected: u64,
        /// Bytes the file has.
        actual: u64,
    },

    /// The CRC-32 of the file does not match the stored one.
    #[error("CRC mismatch: stored {stored:#010x}, computed {computed:#010x}")]
    CrcMismatch {
        /// CRC-32 stored in the last 4 bytes.
        stored: u32,
        /// CRC-32 of every byte before them.
        computed: u32,
    },

    /// A fixed header field is malformed (producer not ASCII, non-zero padding).
    #[error("bad header field `{field}`: {why}")]
    BadHeader {
        /// Header field name as in docs/table-format.md.
        field: &'static str,
        /// What is wrong with it.
        why: String,
    },

    /// The metadata JSON is not valid or lacks/mistypes a key; the message names the key.
    #[error("bad metadata: {0}")]
    BadMetadata(String),

    /// A required array is not listed in the axis's `arrays`.
    #[error("axis `{axis}`: required array `{name}` is missing")]
    MissingArray {
        /// Axis name.
        axis: String,
        /// Array name.
        name: String,
    },

    /// An array has the wrong dtype, shape, alignment, bounds or content structure.
    #[error("axis `{axis}`: array `{name}`: {why}")]
    BadArray {
        /// Axis name.
        axis: String,
        /// Array name.
        name: String,
        /// What is wrong with it.
        why: String,
    },

    /// A float array holds a NaN or an infinity.
    #[error("axis `{axis}`: array `{name}` has a non-finite value at flat index {index}")]
    NonFinite {
        /// Axis name.
        axis: String,
        /// Array name.
        name: String,
        /// Flat (C-order) element index.
        index: usize,
    },

    /// An index array points outside the array it indexes.
    #[error(
        "axis `{axis}`: array `{name}` element {index} = {value} is out of range (must be in 0..{bound})"
    )]
    IndexOutOfRange {
        /// Axis name.
        axis: String,
        /// Index array name.
        name: String,
        /// Flat element index in that array.
        index: usize,
        /// The offending value.
        value: i64,
        /// Exclusive upper bound.
        bound: u64,
    },

    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating-system error.
        #[source]
        source: std::io::Error,
    },

    /// The online configuration (metadata `config`) is invalid; the message names the key.
    #[error("config: {0}")]
    Config(String),

    /// A control request the current state does not allow (the supervisor's transition
    /// table, or `start` on a running engine).
    #[error("{request} is not allowed in state {state}")]
    Transition {
        /// The request, as named in the Python API (`engage`, `park`, `estop`, `reset`,
        /// `start`).
        request: &'static str,
        /// The state it was refused in (`idle`, …, `fault`, or `running` for the engine).
        state: &'static str,
    },

    /// A caller's argument is outside its domain; the message names the argument and value.
    #[error("invalid argument: {0}")]
    BadArgument(String),

    /// The commands of a drive (or replay) would take more memory than the bound allows
    /// (`drive::MAX_OUTPUT_BYTES`); refused before anything is allocated.
    #[error(
        "the output of {ticks} ticks would take {bytes} bytes ({:.1} GiB), more than the \
         {limit_bytes} bytes ({:.0} GiB) one drive may produce; check the time column \
         (seconds) or cut the drive",
        *.bytes as f64 / GIB,
        *.limit_bytes as f64 / GIB
    )]
    OutputTooLarge {
        /// Output rows (ticks) the drive needs (saturated at `u64::MAX`).
        ticks: u64,
        /// Bytes they would take (saturated at `u64::MAX`).
        bytes: u64,
        /// The bound (`drive::MAX_OUTPUT_BYTES`).
        limit_bytes: u64,
    },

    /// The offline tree build could not produce a valid tree (message says why).
    #[error("tree build: {0}")]
    TreeBuild(String),

    /// A worker thread panicked (the named one); its work is lost.
    #[error("{0} panicked")]
    WorkerPanic(&'static str),

    /// The real-time engine could not start its thread (message says why).
    #[error("engine: {0}")]
    Engine(String),
}
