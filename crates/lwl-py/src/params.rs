//! Parameters between Python and the core: keyword arguments become `ParamText::set_text`
//! calls (so the names, parsing and validation are exactly the Rust ones), and parameter
//! values come back as plain Python values.

use crate::errors::IntoPyResult;
use lwl::learner::ParamText;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString};

/// A parameter value as Python shows it.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    /// A float.
    Float(f64),
    /// A count.
    Int(usize),
    /// A switch.
    Bool(bool),
    /// A name (e.g. the kernel).
    Text(String),
    /// One number per dimension.
    List(Vec<f64>),
    /// An `n×n` matrix, row-major.
    Matrix(Vec<f64>, usize),
}

impl ParamValue {
    /// The Python object: float, int, bool, str, list of floats or list of lists.
    pub fn to_object<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        Ok(match self {
            ParamValue::Float(v) => PyFloat::new(py, *v).into_any(),
            ParamValue::Int(v) => v.into_pyobject(py)?.into_any(),
            ParamValue::Bool(v) => PyBool::new(py, *v).to_owned().into_any(),
            ParamValue::Text(v) => PyString::new(py, v).into_any(),
            ParamValue::List(v) => PyList::new(py, v)?.into_any(),
            ParamValue::Matrix(v, n) => PyList::new(py, v.chunks((*n).max(1)))?.into_any(),
        })
    }
}

/// The text form `set_text` parses, of a Python value: `str` as is, `bool` as true/false,
/// integers in decimal, floats in shortest round-trip form, and any sequence or array of
/// numbers (nested for a matrix) as a flat comma list.
pub fn value_text(key: &str, v: &Bound<'_, PyAny>) -> PyResult<String> {
    if v.is_instance_of::<PyString>() {
        return v.extract::<String>();
    }
    if let Ok(b) = v.cast::<PyBool>() {
        return Ok(b.is_true().to_string());
    }
    if v.is_instance_of::<PyInt>() || is_numpy_integer(v)? {
        return v.str()?.extract::<String>();
    }
    if let Ok(f) = v.extract::<f64>() {
        return Ok(float_text(f));
    }
    let np = v.py().import("numpy")?;
    let flat = np
        .call_method1("asarray", (v,))
        .and_then(|a| a.call_method1("astype", ("float64",)))
        .and_then(|a| a.call_method0("ravel"))
        .and_then(|a| a.extract::<Vec<f64>>())
        .map_err(|_| {
            PyValueError::new_err(format!(
                "invalid parameter `{key}` = {}: expected a number, a bool, a string or a \
                 sequence of numbers",
                v.repr().map(|r| r.to_string()).unwrap_or_default()
            ))
        })?;
    Ok(flat.iter().map(|f| float_text(*f)).collect::<Vec<_>>().join(","))
}

fn is_numpy_integer(v: &Bound<'_, PyAny>) -> PyResult<bool> {
    let np = v.py().import("numpy")?;
    v.is_instance(&np.getattr("integer")?)
}

/// Rust's `Display` of an `f64` is the shortest text that parses back to the same number.
fn float_text(f: f64) -> String {
    format!("{f}")
}

/// Applies keyword arguments to `params` in order, each through `set_text`.
pub fn apply(params: &mut dyn ParamText, kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<()> {
    if let Some(kwargs) = kwargs {
        for (k, v) in kwargs.iter() {
            let key: String = k.extract()?;
            let text = value_text(&key, &v)?;
            params.set_text(&key, &text).py()?;
        }
    }
    Ok(())
}

/// A dimension argument: a negative number is the same `ValueError` the core gives for 0.
pub fn dimension(name: &str, v: i64) -> PyResult<usize> {
    if v < 1 {
        return Err(PyValueError::new_err(format!(
            "invalid parameter `{name}` = {v}: must be at least 1"
        )));
    }
    usize::try_from(v).map_err(|_| PyValueError::new_err(format!("`{name}` = {v} is too large")))
}

/// `{name: value}` for every parameter.
pub fn to_dict<'py>(
    py: Python<'py>,
    items: &[(&'static str, ParamValue)],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in items {
        d.set_item(*k, v.to_object(py)?)?;
    }
    Ok(d)
}
