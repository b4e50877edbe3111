//! The one error type of the core.

/// Every failure of the core, one variant each, with a message naming what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum CoreError {
    /// The table file is not a valid `.mcat` file.
    #[error("table: {0}")]
    Table(String),
}
