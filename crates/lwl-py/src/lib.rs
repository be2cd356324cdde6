//! The Python package `lwl`: a thin layer over the Rust crate. It converts arrays, maps errors
//! to Python exceptions, releases the interpreter around the Rust loops and saves, loads and
//! pickles through the library's model-file format (`lwl::io`); the algorithms and the
//! format live only in `lwl`.

pub mod arrays;
pub mod datasets;
pub mod errors;
pub mod files;
pub mod learner;
pub mod lwpr;
pub mod memory;
pub mod params;
pub mod rfwr;

use pyo3::prelude::*;

/// The native part of the package; `lwl/__init__.py` re-exports it.
#[pymodule]
#[pyo3(name = "_lwl")]
fn lwl_native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<lwpr::LWPR>()?;
    m.add_class::<rfwr::RFWR>()?;
    m.add_class::<memory::LWR>()?;
    m.add_class::<memory::LWPLS>()?;
    m.add_function(wrap_pyfunction!(lwpr::import_lwpr_c, m)?)?;
    m.add_function(wrap_pyfunction!(files::load, m)?)?;
    m.add_function(wrap_pyfunction!(datasets::cross_data, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
