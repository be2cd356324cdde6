//! The built-in benchmark data as numpy arrays: exactly what `lwl eval --dataset` learns
//! from and `lwl dataset` writes.

use crate::arrays::to_numpy;
use crate::errors::to_py;
use lwl::datasets::{CrossData, Dataset};
use pyo3::prelude::*;

/// A pair of numpy arrays.
type Pair<'py> = (Bound<'py, PyAny>, Bound<'py, PyAny>);
/// Two pairs, flattened: `(x_train, y_train, x_test, y_test)`.
type Quad<'py> = (Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>);

/// `(x, y)` of `data` as arrays of shape `(n, n_in)` and `(n,)`.
fn arrays<'py>(py: Python<'py>, data: Dataset) -> PyResult<Pair<'py>> {
    let n = data.len();
    let x = to_numpy(py, data.x, &[n, data.n_in])?;
    let y = to_numpy(py, data.y, &[n])?;
    Ok((x, y))
}

/// The cross benchmark `name` (`cross2d`, `cross10d`, `cross20d`) for `seed`: a fixed
/// training set of `points` samples and the 41 × 41 test grid, each with `irrelevant`
/// extra N(0, 0.05²) inputs, as `(x_train, y_train, x_test, y_test)`.
#[pyfunction]
#[pyo3(signature = (name, points = 500, seed = 1, irrelevant = 0))]
pub fn cross_data<'py>(
    py: Python<'py>,
    name: &str,
    points: usize,
    seed: u64,
    irrelevant: usize,
) -> PyResult<Quad<'py>> {
    let mut data = CrossData::named(name, seed, irrelevant).map_err(to_py)?;
    let test = data.test();
    let train = data.fixed(points);
    let (x_train, y_train) = arrays(py, train)?;
    let (x_test, y_test) = arrays(py, test)?;
    Ok((x_train, y_train, x_test, y_test))
}
