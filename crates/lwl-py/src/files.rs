//! Model files from Python: `lwl` decodes and checks them (`lwl::io`); this maps the outcome
//! to Python exceptions and classes.

use crate::errors::{io_to_py, to_py};
use crate::lwpr::LWPR;
use crate::memory::{LWPLS, LWR};
use crate::rfwr::RFWR;
use lwl::Error;
use lwl::io::{FileKind, Model, ModelFile};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::{Path, PathBuf};

/// Reads and checks a model file of any kind `lwl` reads (detected from its content). A
/// file that cannot be read raises the matching `OSError` subclass; a malformed one a
/// `ValueError` that starts with the path, as the command line reports it.
pub fn read(py: Python<'_>, path: &Path) -> PyResult<(ModelFile, FileKind)> {
    let bytes = std::fs::read(path).map_err(|e| io_to_py(path, &e))?;
    py.detach(|| ModelFile::from_bytes(&bytes)).map_err(|e| match e {
        Error::Format { reason } => {
            to_py(Error::Format { reason: format!("{}: {reason}", path.display()) })
        }
        other => to_py(other),
    })
}

/// Reads any model file ``lwl`` reads (its binary ``.lwl`` or JSON file, whatever the
/// extension, or an LWPR C library file) and returns it as the class it holds:
/// :class:`LWPR`, :class:`RFWR`, :class:`LWR` or :class:`LWPLS`. Raises ``OSError`` when
/// the file cannot be read and ``ValueError`` when it is not a valid model file.
#[pyfunction]
pub fn load(py: Python<'_>, path: PathBuf) -> PyResult<Py<PyAny>> {
    let (ModelFile { meta, model }, _) = read(py, &path)?;
    Ok(match model {
        Model::Lwpr(model) => Py::new(py, LWPR { model, meta })?.into_any(),
        Model::Rfwr(model) => Py::new(py, RFWR { model, meta })?.into_any(),
        Model::Lwr(model) => Py::new(py, LWR { model, meta })?.into_any(),
        Model::Lwpls(model) => Py::new(py, LWPLS { model, meta })?.into_any(),
        other => {
            return Err(PyValueError::new_err(format!(
                "{}: {} models have no Python class",
                path.display(),
                other.algorithm()
            )));
        }
    })
}
