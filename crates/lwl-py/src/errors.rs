//! `lwl::Error` to the Python exception a Python user expects, keeping the Rust message.

use lwl::Error;
use pyo3::PyErr;
use pyo3::exceptions::{
    PyFileNotFoundError, PyOSError, PyPermissionError, PyRuntimeError, PyValueError,
};

/// Bad data, bad parameters and malformed model files are `ValueError`; file-system
/// trouble is `OSError`; a numerical failure (or a variant added later) is `RuntimeError`.
pub fn to_py(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::InvalidParam { .. }
        | Error::UnknownParam { .. }
        | Error::DimensionMismatch { .. }
        | Error::NonFinite { .. }
        | Error::UnknownDataset(_)
        | Error::Empty(_)
        | Error::DataFile { .. }
        | Error::Format { .. } => PyValueError::new_err(msg),
        Error::Io { .. } => PyOSError::new_err(msg),
        _ => PyRuntimeError::new_err(msg),
    }
}

/// An operating-system error on `path`, as the matching `OSError` subclass.
pub fn io_to_py(path: &std::path::Path, e: &std::io::Error) -> PyErr {
    let msg = format!("{}: {e}", path.display());
    match e.kind() {
        std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(msg),
        std::io::ErrorKind::PermissionDenied => PyPermissionError::new_err(msg),
        _ => PyOSError::new_err(msg),
    }
}

/// Extension trait: `result.py()?` converts an `lwl::Result`.
pub trait IntoPyResult<T> {
    /// Converts the error with [`to_py`].
    fn py(self) -> pyo3::PyResult<T>;
}

impl<T> IntoPyResult<T> for lwl::Result<T> {
    fn py(self) -> pyo3::PyResult<T> {
        self.map_err(to_py)
    }
}
