//! numpy in and out. A C-contiguous float64 array is read in place; anything else (another
//! dtype, Fortran order, a strided view, a list) is converted once by
//! `numpy.ascontiguousarray(x, dtype=float64)`.

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;

static NUMPY: PyOnceLock<Py<PyModule>> = PyOnceLock::new();

fn numpy(py: Python<'_>) -> PyResult<&Bound<'_, PyModule>> {
    let m = NUMPY.get_or_try_init(py, || py.import("numpy").map(Bound::unbind))?;
    Ok(m.bind(py))
}

/// A float64 array of up to two dimensions, viewed as `rows × cols` row-major numbers.
pub struct Rows<'py> {
    array: PyReadonlyArrayDyn<'py, f64>,
    /// Dimensions of the array as given (0, 1 or 2).
    pub ndim: usize,
    /// Number of rows (1 for a 0-d or 1-d array).
    pub rows: usize,
    /// Number of columns (the length of a 1-d array).
    pub cols: usize,
    /// The shape as given.
    pub shape: Vec<usize>,
}

impl Rows<'_> {
    /// The numbers, row-major.
    pub fn data(&self) -> PyResult<&[f64]> {
        // Contiguity is established in `rows`; a failure here is a bug, not bad data.
        self.array.as_slice().map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// The first non-finite number as `(row, col, value)`.
    pub fn first_non_finite(&self) -> PyResult<Option<(usize, usize, f64)>> {
        let data = self.data()?;
        Ok(data.iter().position(|v| !v.is_finite()).map(|i| {
            let cols = self.cols.max(1);
            (i / cols, i % cols, data[i])
        }))
    }
}

/// Converts `obj` (argument `what`) to a C-contiguous float64 array of at most 2 dimensions.
///
/// Booleans, integers and floats of any width are converted; complex numbers, strings, dates
/// and other non-real dtypes are a `TypeError`; more than two dimensions is a `ValueError`.
pub fn rows<'py>(obj: &Bound<'py, PyAny>, what: &str) -> PyResult<Rows<'py>> {
    let py = obj.py();
    let array: Bound<'py, PyArrayDyn<f64>> = match obj.cast::<PyArrayDyn<f64>>() {
        Ok(a) if a.is_c_contiguous() => a.clone(),
        _ => {
            let np = numpy(py)?;
            let as_array = np.call_method1("asarray", (obj,))?;
            let dtype = as_array.getattr("dtype")?;
            let kind: String = dtype.getattr("kind")?.extract()?;
            if !matches!(kind.as_str(), "b" | "i" | "u" | "f" | "O") {
                return Err(PyTypeError::new_err(format!(
                    "{what}: dtype {} is not supported; pass real numbers",
                    dtype.str()?
                )));
            }
            let kwargs = pyo3::types::PyDict::new(py);
            kwargs.set_item("dtype", np.getattr("float64")?)?;
            let converted = np.call_method("ascontiguousarray", (as_array,), Some(&kwargs))?;
            converted.cast_into::<PyArrayDyn<f64>>()?
        }
    };
    let shape = array.shape().to_vec();
    let (rows, cols) = match shape.as_slice() {
        [] => (1, 1),
        [n] => (1, *n),
        [r, c] => (*r, *c),
        _ => {
            return Err(PyValueError::new_err(format!(
                "{what}: expected a 1-D or 2-D array, got {} dimensions",
                shape.len()
            )));
        }
    };
    let array = array.try_readonly().map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    Ok(Rows { array, ndim: shape.len(), rows, cols, shape })
}

/// A new numpy array of `shape` owning `data` (no copy).
pub fn to_numpy<'py>(
    py: Python<'py>,
    data: Vec<f64>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), data)
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    Ok(a.into_pyarray(py).into_any())
}

/// `D` (or `M`) as a full `n×n` row-major matrix, whatever the storage.
pub fn full_matrix(stored: &[f64], n: usize) -> Vec<f64> {
    if stored.len() == n * n {
        return stored.to_vec();
    }
    let mut m = vec![0.0; n * n];
    for (i, v) in stored.iter().enumerate().take(n) {
        m[i * n + i] = *v;
    }
    m
}
