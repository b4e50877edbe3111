//! The one error type of the log writer; every message names the log file.

use std::fmt;
use std::path::PathBuf;

/// Why a log could not be created or written.
#[derive(Debug)]
pub enum LogError {
    /// The file (or its directory) could not be created.
    Create {
        path: PathBuf,
        source: std::io::Error,
    },
    /// Writing a record (or the summary) failed; the file is incomplete.
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The channel list given at creation is unusable (empty or repeated topic).
    BadChannel { path: PathBuf, what: String },
    /// A message for a topic that has no channel in this log.
    UnknownTopic { path: PathBuf, topic: String },
    /// The writer thread could not be started or ended by a panic.
    Thread { path: PathBuf, what: String },
}

impl fmt::Display for LogError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LogError::Create { path, source } => {
                write!(f, "cannot create log '{}': {source}", path.display())
            }
            LogError::Write { path, source } => {
                write!(f, "writing '{}' failed: {source}", path.display())
            }
            LogError::BadChannel { path, what } => {
                write!(f, "log '{}': bad channel list: {what}", path.display())
            }
            LogError::UnknownTopic { path, topic } => {
                write!(f, "log '{}' has no channel '{topic}'", path.display())
            }
            LogError::Thread { path, what } => {
                write!(f, "writer thread of '{}': {what}", path.display())
            }
        }
    }
}

impl std::error::Error for LogError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            LogError::Create { source, .. } => Some(source),
            LogError::Write { source, .. } => Some(source),
            _ => None,
        }
    }
}
