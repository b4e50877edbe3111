//! The one place where core errors become Python exceptions.
//!
//! The classes live in `mca_server.errors` (the single exception tree); they are imported
//! here rather than defined in the extension so that `except mca_server.TableError` catches
//! errors from Rust and from Python alike.

use mca_core::CoreError;
use pyo3::import_exception;
use pyo3::PyErr;

import_exception!(mca_server.errors, McaError);
import_exception!(mca_server.errors, TableError);
import_exception!(mca_server.errors, ConfigError);
import_exception!(mca_server.errors, InputError);
import_exception!(mca_server.errors, StateError);
import_exception!(mca_server.errors, BuildError);
import_exception!(mca_server.errors, ProtocolError);

/// Map a core error onto the Python exception tree (message kept verbatim).
pub fn to_py(err: CoreError) -> PyErr {
    let msg = err.to_string();
    with_message(err, msg)
}

/// As [`to_py`], naming the table file the error is about (I/O errors name it already).
pub fn to_py_at(err: CoreError, path: &std::path::Path) -> PyErr {
    let msg = match err {
        CoreError::Io { .. } => err.to_string(),
        _ => format!("{}: {err}", path.display()),
    };
    with_message(err, msg)
}

/// Every variant by name, so that a new one must be given its class here.
fn with_message(err: CoreError, msg: String) -> PyErr {
    match err {
        CoreError::BadMagic { .. }
        | CoreError::UnsupportedVersion { .. }
        | CoreError::Truncated { .. }
        | CoreError::TrailingBytes { .. }
        | CoreError::CrcMismatch { .. }
        | CoreError::BadHeader { .. }
        | CoreError::BadMetadata(_)
        | CoreError::MissingArray { .. }
        | CoreError::BadArray { .. }
        | CoreError::NonFinite { .. }
        | CoreError::IndexOutOfRange { .. }
        | CoreError::Io { .. } => TableError::new_err(msg),
        CoreError::Config(_) => ConfigError::new_err(msg),
        CoreError::Transition { .. } => StateError::new_err(msg),
        CoreError::BadArgument(_) | CoreError::OutputTooLarge { .. } => InputError::new_err(msg),
        CoreError::TreeBuild(_) => BuildError::new_err(msg),
        CoreError::WorkerPanic(_) | CoreError::Engine(_) => McaError::new_err(msg),
    }
}

/// A bad argument from Python (shape, name, value): `InputError`.
pub fn input(msg: impl Into<String>) -> PyErr {
    InputError::new_err(msg.into())
}
