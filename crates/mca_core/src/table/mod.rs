//! Loading and validation of `.mcat` region tables (see docs/table-format.md).
//!
//! [`Table::from_bytes`] performs every check of the format document (and the same structural
//! checks as the Python reader `mca_server.table.file_format`), so that the hot path in `locate.rs`
//! can index the flat arrays without further checks: every index it follows has been
//! verified to be in range and the tree is a proper binary tree rooted at node 0.
//! Loading allocates; nothing after it does.

//!
//! | file | job |
//! |---|---|
//! | `mod.rs` | [`Table`]: header, CRC, metadata, the axes of one file |
//! | `axis.rs` | [`AxisTable`]: one axis's arrays, their accessors, sharing between axes |
//! | `checks.rs` | the structural checks the hot path relies on, and the tree statistics |
//! | `arrays.rs` | reading the arrays out of the payload (dtype, shape, bounds) |
//! | `meta.rs` | the metadata JSON of the file and of each axis |

use std::path::Path;

use serde_json::Value;

use crate::CoreError;

mod arrays;
mod axis;
mod checks;
mod config_hash;
mod meta;

pub use arrays::{ArraySpec, TABLE_ARRAYS};
pub use axis::{AxisTable, ModelDofs, MpQp, Tilt, Tracked};
pub use config_hash::config_hash;
pub use meta::AxisMpc;

use meta::{parse_metadata, parse_producer, Metadata};

/// The 8 magic bytes at offset 0.
pub const MAGIC: [u8; 8] = *b"\x89MCAT\r\n\x1a";
/// The format major version this reader reads.
pub const FORMAT_MAJOR: u16 = 1;
/// Bytes of the fixed header (magic … producer).
pub const HEADER_LEN: usize = 72;
/// Bytes of the trailing CRC-32.
pub const CRC_LEN: usize = 4;
/// Largest table file [`Table::load`] reads (bytes), as the Python reader.
pub const MAX_TABLE_BYTES: u64 = 16 << 30;

/// A loaded, fully validated region table: one [`AxisTable`] per cueing axis.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// `format_minor` of the header (newer minors are accepted, additive only).
    pub format_minor: u16,
    /// Producer string of the header, e.g. `mca 0.1.0`.
    pub producer: String,
    /// SHA-256 of the resolved config (raw header bytes; compared by the caller).
    pub config_hash: [u8; 32],
    /// Metadata `config`: the Python `Config.to_dict()` (SI units, radians).
    pub config: Value,
    /// The axes, in file order.
    pub axes: Vec<AxisTable>,
}

impl Table {
    /// Parse and validate a whole table file held in memory (every check of the format).
    /// Arrays equal bit for bit across axes (surge and sway of a symmetric platform) are
    /// kept once in memory ([`AxisTable::shares_arrays_with`]).
    pub fn from_bytes(bytes: &[u8]) -> Result<Table, CoreError> {
        let Framing {
            format_minor,
            meta_len,
            payload_len,
            payload_at,
        } = framing(bytes, bytes.len() as u64)?;
        // From here on the file has exactly the declared length: every offset below it is in it.
        let body_len = bytes.len() - CRC_LEN;
        let stored = read_u32(bytes, body_len);
        let computed = crc32fast::hash(&bytes[..body_len]);
        if stored != computed {
            return Err(CoreError::CrcMismatch { stored, computed });
        }
        let mut config_hash = [0u8; 32];
        config_hash.copy_from_slice(&bytes[24..56]);
        let producer = parse_producer(&bytes[56..72])?;
        let meta_end = HEADER_LEN + meta_len as usize;
        let payload_at = payload_at as usize;
        if bytes[meta_end..payload_at].iter().any(|&b| b != 0) {
            return Err(CoreError::BadHeader {
                field: "padding",
                why: "the bytes between metadata and payload must be zero".into(),
            });
        }
        let meta = parse_metadata(&bytes[HEADER_LEN..meta_end])?;
        let table = Table {
            format_minor,
            producer,
            config_hash,
            config: Value::Null,
            axes: Vec::new(),
        };
        table.finish(meta, &bytes[payload_at..payload_at + payload_len as usize])
    }

    /// Read and validate a table file: a regular file of at most [`MAX_TABLE_BYTES`] (a FIFO
    /// or a device is refused, never read) whose size is the one its header declares (checked
    /// before the rest of the file is read).
    pub fn load(path: &Path) -> Result<Table, CoreError> {
        use std::io::Read as _;
        use std::os::unix::fs::OpenOptionsExt as _;
        let fail = |source| CoreError::Io {
            path: path.to_path_buf(),
            source,
        };
        let refuse = |why: String| fail(std::io::Error::new(std::io::ErrorKind::InvalidInput, why));
        // O_NONBLOCK: opening a FIFO without a writer must not block
        let file = std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(path)
            .map_err(fail)?;
        let info = file.metadata().map_err(fail)?;
        if !info.is_file() {
            return Err(refuse("not a regular file".into()));
        }
        if info.len() > MAX_TABLE_BYTES {
            return Err(refuse(format!(
                "{} bytes, more than the {MAX_TABLE_BYTES} a table may have",
                info.len()
            )));
        }
        // the header first: a file whose size it does not declare is refused unread
        let size = info.len();
        let mut bytes = Vec::with_capacity(HEADER_LEN + CRC_LEN);
        (&file)
            .take((HEADER_LEN + CRC_LEN) as u64)
            .read_to_end(&mut bytes)
            .map_err(fail)?;
        framing(&bytes, size)?;
        bytes.reserve_exact(size as usize - bytes.len());
        file.take(size - bytes.len() as u64 + 1) // one more: a file that grew is refused
            .read_to_end(&mut bytes)
            .map_err(fail)?;
        Table::from_bytes(&bytes)
    }

    /// The axis called `name` (`surge`, `sway`, `heave`, `yaw`), if the table has it.
    pub fn axis(&self, name: &str) -> Option<&AxisTable> {
        self.axes.iter().find(|a| a.name == name)
    }

    /// The config hash as 64 lowercase hex characters (as Python's `Config.hash`).
    pub fn config_hash_hex(&self) -> String {
        hex(&self.config_hash)
    }

    fn finish(mut self, meta: Metadata, payload: &[u8]) -> Result<Table, CoreError> {
        if meta.producer != self.producer {
            return Err(CoreError::BadMetadata(format!(
                "producer {:?} differs from the header's {:?}",
                meta.producer, self.producer
            )));
        }
        let header_hex = self.config_hash_hex();
        if meta.config_hash != header_hex {
            return Err(CoreError::BadMetadata(format!(
                "config_hash {:?} differs from the header's {header_hex}",
                meta.config_hash
            )));
        }
        let embedded = config_hash::config_hash(&meta.config);
        if embedded != self.config_hash {
            return Err(CoreError::BadMetadata(format!(
                "config hash mismatch: the header says {header_hex}, the embedded config \
                 hashes to {}",
                hex(&embedded)
            )));
        }
        if meta.axes.is_empty() {
            return Err(CoreError::BadMetadata("'axes' is empty".into()));
        }
        for (index, axis) in meta.axes.iter().enumerate() {
            let mut parsed = AxisTable::from_meta(index, axis, payload)?;
            parsed.share_arrays(&self.axes);
            if self.axes.iter().any(|a| a.name == parsed.name) {
                return Err(CoreError::BadMetadata(format!(
                    "duplicate axis name '{}'",
                    parsed.name
                )));
            }
            self.axes.push(parsed);
        }
        self.config = meta.config;
        Ok(self)
    }
}

/// What the fixed header declares about the file's layout.
struct Framing {
    format_minor: u16,
    meta_len: u64,
    payload_len: u64,
    payload_at: u64,
}

/// Magic, format version and the file length the header declares, checked against the
/// file's `actual` length: `head` is the whole file or at least its first
/// `HEADER_LEN + CRC_LEN` bytes (so [`Table::load`] can refuse a file of the wrong size
/// before reading it).
fn framing(head: &[u8], actual: u64) -> Result<Framing, CoreError> {
    if head.len() < MAGIC.len() || head[..MAGIC.len()] != MAGIC {
        let mut found = [0u8; 8];
        let n = head.len().min(8);
        found[..n].copy_from_slice(&head[..n]);
        if head.len() < MAGIC.len() && head == &MAGIC[..head.len()] {
            return Err(truncated("header", (HEADER_LEN + CRC_LEN) as u64, actual));
        }
        return Err(CoreError::BadMagic { found });
    }
    if actual < (HEADER_LEN + CRC_LEN) as u64 || head.len() < HEADER_LEN + CRC_LEN {
        let have = actual.min(head.len() as u64); // a file that shrank while being read
        return Err(truncated("header", (HEADER_LEN + CRC_LEN) as u64, have));
    }
    let major = read_u16(head, 8);
    if major != FORMAT_MAJOR {
        return Err(CoreError::UnsupportedVersion { major });
    }
    let format_minor = read_u16(head, 10);
    let meta_len = u64::from(read_u32(head, 12));
    let payload_len = read_u64(head, 16);
    let payload_at = align8(HEADER_LEN as u64 + meta_len);
    let expected = payload_at
        .checked_add(payload_len)
        .and_then(|v| v.checked_add(CRC_LEN as u64))
        .ok_or_else(|| truncated("payload", u64::MAX, actual))?;
    if actual < expected {
        let what = if actual < HEADER_LEN as u64 + meta_len {
            "metadata"
        } else {
            "payload"
        };
        return Err(truncated(what, expected, actual));
    }
    if actual > expected {
        return Err(CoreError::TrailingBytes { expected, actual });
    }
    Ok(Framing {
        format_minor,
        meta_len,
        payload_len,
        payload_at,
    })
}

fn truncated(what: &'static str, expected: u64, actual: u64) -> CoreError {
    CoreError::Truncated {
        what,
        expected,
        actual,
    }
}

fn align8(n: u64) -> u64 {
    n.div_ceil(8) * 8
}

fn read_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn read_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn read_u64(b: &[u8], at: usize) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

fn hex(bytes: &[u8]) -> String {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    bytes
        .iter()
        .flat_map(|&b| {
            [
                char::from(DIGITS[usize::from(b >> 4)]),
                char::from(DIGITS[usize::from(b & 15)]),
            ]
        })
        .collect()
}
