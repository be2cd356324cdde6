//! What the binding needs from a Rust model, and the generic `update` / `predict` / file and
//! pickling code every Python class shares (files and pickles are `lwl::io` model files).
//!
//! Adding a learner takes: its `lwl::io::Persist` in the library, `impl PyLearner for
//! lwl::Rfwr` in its own file (like `lwpr.rs`, `rfwr.rs`), one
//! `learner_class! { RFWR, "RFWR", lwl::Rfwr, { views } }`, one `m.add_class` line in
//! `lib.rs`, an arm in `files::load`, the name in `python/lwl/__init__.py` and `_lwl.pyi`, and a
//! `RFWRRegressor(_IncrementalRegressor)` in `python/lwl/sklearn.py` whose `__init__` lists
//! the parameters. Memory-based learners expose `finish_training` (bandwidth selection) in
//! their `views` block by calling [`PyLearner::finish_training`]; the scikit-learn layer calls
//! it after every `fit` / `partial_fit` when the model has it.

use crate::arrays::{Rows, rows, to_numpy};
use crate::errors::IntoPyResult;
use crate::params::{self, ParamValue};
use lwl::io::{Encoding, Meta, Model, ModelFile, Persist};
use lwl::learner::ParamText;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyTuple};
use std::path::Path;

/// A Rust model the Python package exposes. Its file format is the library's
/// ([`Persist`]: `lwl::io` encodes, decodes and validates it; the binding only picks the
/// encoding and maps errors).
///
/// Its parameters are the [`Persist::Params`] the file stores, settable by their documented
/// names ([`ParamText`]).
pub trait PyLearner: Persist<Params: ParamText> + Clone + PartialEq + Send + Sync {
    /// Per-call scratch of [`PyLearner::predict_detailed`].
    type Scratch: Send;
    /// The model of this kind inside `m`; `None` when it holds another learner.
    fn from_model(m: Model) -> Option<Self>;
    /// Default parameters for the given dimensions.
    fn default_params(n_in: usize, n_out: usize) -> Self::Params;
    /// Checks the parameters and builds an empty model.
    fn build(params: Self::Params) -> lwl::Result<Self>;
    /// Input dimension.
    fn n_in(&self) -> usize;
    /// Output dimension.
    fn n_out(&self) -> usize;
    /// Every parameter by its documented name (`n_in`, `n_out` first).
    fn param_items(&self) -> Vec<(&'static str, ParamValue)>;
    /// Learns one sample; `y_pred` receives the prediction the model's update computes for it.
    fn learn(&mut self, x: &[f64], y: &[f64], y_pred: &mut [f64]) -> lwl::Result<()>;
    /// Predicts one sample.
    fn predict(&self, x: &[f64], y: &mut [f64]) -> lwl::Result<()>;
    /// Whether [`PyLearner::predict_detailed`] gives a confidence and a Jacobian.
    const DETAILED: bool;
    /// Scratch for [`PyLearner::predict_detailed`].
    fn scratch(&self) -> Self::Scratch;
    /// Prediction `y`, one standard deviation `conf` (length `n_out`) and the Jacobian
    /// `jac` (row-major `n_out × n_in`).
    fn predict_detailed(
        &self,
        x: &[f64],
        s: &mut Self::Scratch,
        y: &mut [f64],
        conf: &mut [f64],
        jac: &mut [f64],
    ) -> lwl::Result<()>;
    /// Work after a run of updates (memory-based learners select their bandwidth here).
    fn finish_training(&mut self) -> lwl::Result<()> {
        Ok(())
    }
    /// Whether [`PyLearner::learn`] computes a prediction (memory-based learners only store
    /// the sample; their `update` returns `None`).
    const ONLINE: bool = true;
    /// Learns `n` samples (row-major `xs`, `ys`), writing each one's `y_pred` into `out`.
    /// Learners that can store a batch atomically override this so that a failure late in
    /// the batch leaves them unchanged.
    fn learn_batch(&mut self, xs: &[f64], ys: &[f64], out: &mut [f64]) -> lwl::Result<()> {
        let (n_in, n_out) = (self.n_in(), self.n_out());
        for i in 0..xs.len() / n_in {
            self.learn(
                &xs[i * n_in..(i + 1) * n_in],
                &ys[i * n_out..(i + 1) * n_out],
                &mut out[i * n_out..(i + 1) * n_out],
            )?;
        }
        Ok(())
    }
}

/// `Model(n_in, n_out, **params)`.
pub fn new_model<M: PyLearner>(
    n_in: i64,
    n_out: i64,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<M> {
    let mut p =
        M::default_params(params::dimension("n_in", n_in)?, params::dimension("n_out", n_out)?);
    params::apply(&mut p, kwargs)?;
    M::build(p).py()
}

fn value_error(msg: String) -> PyErr {
    PyValueError::new_err(msg)
}

fn check_finite(what: &str, r: &Rows<'_>) -> PyResult<()> {
    match r.first_non_finite()? {
        None => Ok(()),
        Some((i, j, v)) if r.ndim == 2 => {
            Err(value_error(format!("{what}[{i}, {j}] is not finite ({v})")))
        }
        Some((_, j, v)) => Err(value_error(format!("{what}[{j}] is not finite ({v})"))),
    }
}

/// Shape checks of `update(x, y)`: returns the number of samples.
fn check_update_shapes(n_in: usize, n_out: usize, x: &Rows<'_>, y: &Rows<'_>) -> PyResult<usize> {
    if x.ndim <= 1 {
        if x.cols != n_in {
            let hint = if x.ndim == 1 && n_in == 1 {
                "; pass a 2-D array of shape (N, 1) for a batch"
            } else {
                ""
            };
            return Err(value_error(format!("x: expected {n_in} inputs, got {}{hint}", x.cols)));
        }
        if y.ndim == 2 || y.cols != n_out {
            return Err(value_error(format!(
                "y: expected {n_out} outputs for one sample, got shape {:?}",
                y.shape
            )));
        }
        return Ok(1);
    }
    if x.cols != n_in {
        return Err(value_error(format!("x: expected {n_in} columns (inputs), got {}", x.cols)));
    }
    let ok = match y.ndim {
        2 => y.rows == x.rows && y.cols == n_out,
        1 => n_out == 1 && y.cols == x.rows,
        _ => false,
    };
    if !ok {
        return Err(value_error(format!(
            "y: expected shape ({}, {n_out}){} for x of shape {:?}, got {:?}",
            x.rows,
            if n_out == 1 { format!(" or ({},)", x.rows) } else { String::new() },
            x.shape,
            y.shape
        )));
    }
    Ok(x.rows)
}

/// `update(x, y)`: one sample (1-D `x`) or a batch (2-D `x`). Everything is checked before the
/// first sample is learned, so bad input leaves the model unchanged (and the memory-based
/// learners store a batch all or nothing, so even an error of the core does). The interpreter is
/// released while learning. Returns the prediction the Rust update computes for each sample
/// (`y_pred` of `Lwpr::update`), in the shape of `y`.
pub fn update<'py, M: PyLearner>(
    py: Python<'py>,
    model: &mut M,
    x: &Bound<'py, PyAny>,
    y: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyAny>> {
    let (n_in, n_out) = (model.n_in(), model.n_out());
    let xr = rows(x, "x")?;
    let yr = rows(y, "y")?;
    let n = check_update_shapes(n_in, n_out, &xr, &yr)?;
    check_finite("x", &xr)?;
    check_finite("y", &yr)?;
    let (xs, ys) = (xr.data()?, yr.data()?);
    let out = py.detach(|| -> lwl::Result<Vec<f64>> {
        let mut out = vec![0.0; n * n_out];
        model.learn_batch(&xs[..n * n_in], &ys[..n * n_out], &mut out)?;
        Ok(out)
    });
    let out = out.py()?;
    if !M::ONLINE {
        return Ok(py.None().into_bound(py));
    }
    to_numpy(py, out, &yr.shape)
}

/// `predict(x, return_conf, return_jacobian)`; the interpreter is released while predicting.
pub fn predict<'py, M: PyLearner>(
    py: Python<'py>,
    model: &M,
    x: &Bound<'py, PyAny>,
    return_conf: bool,
    return_jacobian: bool,
) -> PyResult<Bound<'py, PyAny>> {
    if !(return_conf || return_jacobian) {
        return predict_each(py, model, x, |m, x, y| m.predict(x, y));
    }
    let (n_in, n_out) = (model.n_in(), model.n_out());
    let xr = input_rows(model, x)?;
    if !M::DETAILED {
        return Err(PyRuntimeError::new_err(format!(
            "{} gives no confidence or Jacobian",
            M::ALGORITHM
        )));
    }
    let n = xr.rows;
    let xs = xr.data()?;
    let (y, conf, jac) = py
        .detach(|| -> lwl::Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
            let mut y = vec![0.0; n * n_out];
            let mut conf = vec![0.0; n * n_out];
            let mut jac = vec![0.0; n * n_out * n_in];
            let mut s = model.scratch();
            for i in 0..n {
                model.predict_detailed(
                    &xs[i * n_in..(i + 1) * n_in],
                    &mut s,
                    &mut y[i * n_out..(i + 1) * n_out],
                    &mut conf[i * n_out..(i + 1) * n_out],
                    &mut jac[i * n_out * n_in..(i + 1) * n_out * n_in],
                )?;
            }
            Ok((y, conf, jac))
        })
        .py()?;
    let single = xr.ndim <= 1;
    let y_shape: Vec<usize> = if single { vec![n_out] } else { vec![n, n_out] };
    let mut parts = vec![to_numpy(py, y, &y_shape)?];
    if return_conf {
        parts.push(to_numpy(py, conf, &y_shape)?);
    }
    if return_jacobian {
        let j_shape: Vec<usize> = if single { vec![n_out, n_in] } else { vec![n, n_out, n_in] };
        parts.push(to_numpy(py, jac, &j_shape)?);
    }
    Ok(PyTuple::new(py, parts)?.into_any())
}

/// `f(model, x_i, y_i)` for each row of `x` (one sample or a batch), checked as `predict`
/// checks it; returns the predictions shaped as `predict` does. The interpreter is
/// released meanwhile.
pub fn predict_each<'py, M: PyLearner>(
    py: Python<'py>,
    model: &M,
    x: &Bound<'py, PyAny>,
    f: impl Fn(&M, &[f64], &mut [f64]) -> lwl::Result<()> + Send + Sync,
) -> PyResult<Bound<'py, PyAny>> {
    let (n_in, n_out) = (model.n_in(), model.n_out());
    let xr = input_rows(model, x)?;
    let n = xr.rows;
    let xs = xr.data()?;
    let y = py
        .detach(|| -> lwl::Result<Vec<f64>> {
            let mut y = vec![0.0; n * n_out];
            for i in 0..n {
                f(model, &xs[i * n_in..(i + 1) * n_in], &mut y[i * n_out..(i + 1) * n_out])?;
            }
            Ok(y)
        })
        .py()?;
    let y_shape: Vec<usize> = if xr.ndim <= 1 { vec![n_out] } else { vec![n, n_out] };
    to_numpy(py, y, &y_shape)
}

/// `x` as rows of the model's inputs: the right width, finite.
fn input_rows<'py, M: PyLearner>(model: &M, x: &Bound<'py, PyAny>) -> PyResult<Rows<'py>> {
    let n_in = model.n_in();
    let xr = rows(x, "x")?;
    if xr.cols != n_in {
        let hint = if xr.ndim == 1 && n_in == 1 {
            "; pass a 2-D array of shape (N, 1) for a batch"
        } else {
            ""
        };
        return Err(value_error(format!(
            "x: expected {n_in} {}, got {}{hint}",
            if xr.ndim == 2 { "columns (inputs)" } else { "inputs" },
            xr.cols
        )));
    }
    check_finite("x", &xr)?;
    Ok(xr)
}

/// The model's bytes: lwl's binary model-file format (what `save` writes to a `.lwl` file),
/// encoded with the interpreter released.
pub fn to_bytes<'py, M: PyLearner>(
    py: Python<'py>,
    model: &M,
    meta: &Meta,
) -> PyResult<Bound<'py, PyBytes>> {
    let bytes = py.detach(|| lwl::io::encode(meta, model, Encoding::Binary)).py()?;
    Ok(PyBytes::new(py, &bytes))
}

/// The model in `file` if it holds this learner; otherwise a `ValueError` naming both.
fn unpack<M: PyLearner>(file: ModelFile, origin: &str) -> PyResult<(M, Meta)> {
    let ModelFile { meta, model } = file;
    let found = model.algorithm();
    M::from_model(model).map(|m| (m, meta)).ok_or_else(|| {
        value_error(format!(
            "{origin}this is an {found} model, not {} (lwl.load returns the class a file \
             holds)",
            M::ALGORITHM
        ))
    })
}

/// A model from bytes of any model file `lwl` reads (usually from `to_bytes`); malformed
/// bytes are a `ValueError` with the library's reason.
pub fn from_bytes<M: PyLearner>(py: Python<'_>, bytes: &[u8]) -> PyResult<(M, Meta)> {
    let (file, _) = py.detach(|| ModelFile::from_bytes(bytes)).py()?;
    unpack(file, "")
}

/// Writes the model atomically with the library's save, in the encoding the extension
/// names (`.json` or `.lwl`, as `lwl fit --out`). Another extension is a `ValueError`; a
/// failed write an `OSError`, and the file is left as it was.
pub fn save<M: PyLearner>(py: Python<'_>, model: &M, meta: &Meta, path: &Path) -> PyResult<()> {
    Encoding::from_path(path).map_err(|e| value_error(e.to_string()))?;
    py.detach(|| lwl::io::save(path, meta, model)).py()
}

/// Reads any model file (binary or JSON, by content) and checks it is one of this learner.
pub fn load<M: PyLearner>(py: Python<'_>, path: &Path) -> PyResult<(M, Meta)> {
    let (file, _) = crate::files::read(py, path)?;
    unpack(file, &format!("{}: ", path.display()))
}

/// `meta` with new input or output names, checked against the model's dimensions (the rule
/// loading applies).
pub fn renamed(
    meta: &Meta,
    inputs: Option<Vec<String>>,
    outputs: Option<Vec<String>>,
    n_in: usize,
    n_out: usize,
) -> PyResult<Meta> {
    let new = Meta {
        input_names: inputs.unwrap_or_else(|| meta.input_names.clone()),
        output_names: outputs.unwrap_or_else(|| meta.output_names.clone()),
    };
    new.check(n_in, n_out).map_err(|e| match e {
        // The reason alone: no file is involved yet.
        lwl::Error::Format { reason } => value_error(reason),
        other => crate::errors::to_py(other),
    })?;
    Ok(new)
}

/// A parameter by name, for `model.<name>` attribute access.
pub fn param_attr<'py, M: PyLearner>(
    py: Python<'py>,
    model: &M,
    class: &str,
    name: &str,
) -> PyResult<Bound<'py, PyAny>> {
    model
        .param_items()
        .iter()
        .find(|(k, _)| *k == name)
        .map(|(_, v)| v.to_object(py))
        .unwrap_or_else(|| {
            Err(pyo3::exceptions::PyAttributeError::new_err(format!(
                "'{class}' object has no attribute '{name}'"
            )))
        })
}

/// Defines a Python class `$name` over the Rust model `$model` (which implements
/// [`PyLearner`]) with the methods every learner shares; `$extra` adds learner-specific
/// methods (e.g. views of the receptive fields).
#[macro_export]
macro_rules! learner_class {
    (
        $(#[$doc:meta])*
        $class:ident, $name:literal, $model:ty,
        { $($extra:tt)* }
    ) => {
        $(#[$doc])*
        #[pyo3::pyclass(module = "lwl", name = $name)]
        pub struct $class {
            pub(crate) model: $model,
            /// Column names saved with the model (`x1..`, `y1..` unless set or loaded).
            pub(crate) meta: lwl::io::Meta,
        }

        #[pyo3::pymethods]
        impl $class {
            /// Builds an empty model with `n_in` inputs, `n_out` outputs and parameters given
            /// by their documented names (see `get_params()`); invalid values raise ValueError.
            #[new]
            #[pyo3(signature = (n_in, n_out, **params))]
            fn py_new(
                n_in: i64,
                n_out: i64,
                params: Option<&pyo3::Bound<'_, pyo3::types::PyDict>>,
            ) -> pyo3::PyResult<Self> {
                let model: $model = $crate::learner::new_model(n_in, n_out, params)?;
                let meta = lwl::io::Meta::default_names(
                    $crate::learner::PyLearner::n_in(&model),
                    $crate::learner::PyLearner::n_out(&model),
                );
                Ok(Self { model, meta })
            }

            /// Learns one sample (1-D `x` of length n_in, `y` of length n_out) or a batch
            /// (2-D `x` of shape (N, n_in), `y` of shape (N, n_out), or (N,) when n_out is
            /// 1), in row order. Returns the prediction the Rust update computes for each
            /// sample (see the Rust `update`), in the shape of `y`; None for the memory-based
            /// learners, which only store samples. Bad input raises ValueError and leaves the
            /// model unchanged.
            fn update<'py>(
                &mut self,
                py: pyo3::Python<'py>,
                x: &pyo3::Bound<'py, pyo3::PyAny>,
                y: &pyo3::Bound<'py, pyo3::PyAny>,
            ) -> pyo3::PyResult<pyo3::Bound<'py, pyo3::PyAny>> {
                $crate::learner::update(py, &mut self.model, x, y)
            }

            /// Predicts one sample (1-D `x`, result of shape (n_out,)) or a batch (2-D `x`,
            /// result (N, n_out)). With `return_conf` also returns one standard deviation of
            /// a new observation per output; with `return_jacobian` also dy/dx, of shape
            /// (n_out, n_in) per sample. Several threads may predict at once.
            #[pyo3(signature = (x, return_conf = false, return_jacobian = false))]
            fn predict<'py>(
                &self,
                py: pyo3::Python<'py>,
                x: &pyo3::Bound<'py, pyo3::PyAny>,
                return_conf: bool,
                return_jacobian: bool,
            ) -> pyo3::PyResult<pyo3::Bound<'py, pyo3::PyAny>> {
                $crate::learner::predict(py, &self.model, x, return_conf, return_jacobian)
            }

            /// Input dimension.
            #[getter]
            fn n_in(&self) -> usize {
                $crate::learner::PyLearner::n_in(&self.model)
            }

            /// Output dimension.
            #[getter]
            fn n_out(&self) -> usize {
                $crate::learner::PyLearner::n_out(&self.model)
            }

            /// Every parameter by its documented name, as a new dict.
            fn get_params<'py>(
                &self,
                py: pyo3::Python<'py>,
            ) -> pyo3::PyResult<pyo3::Bound<'py, pyo3::types::PyDict>> {
                $crate::params::to_dict(py, &$crate::learner::PyLearner::param_items(&self.model))
            }

            /// Parameters are read-only attributes: `model.w_gen`.
            fn __getattr__<'py>(
                &self,
                py: pyo3::Python<'py>,
                name: &str,
            ) -> pyo3::PyResult<pyo3::Bound<'py, pyo3::PyAny>> {
                $crate::learner::param_attr(py, &self.model, $name, name)
            }

            /// Input column names, saved with the model (``lwl predict`` reads a CSV file's
            /// inputs by them). ``x1, x2, ...`` unless set or loaded from a file; setting
            /// needs ``n_in`` distinct non-empty names.
            #[getter]
            fn get_input_names(&self) -> Vec<String> {
                self.meta.input_names.clone()
            }

            #[setter]
            fn set_input_names(&mut self, names: Vec<String>) -> pyo3::PyResult<()> {
                let (n, m) = (self.n_in(), self.n_out());
                self.meta = $crate::learner::renamed(&self.meta, Some(names), None, n, m)?;
                Ok(())
            }

            /// Output column names, saved with the model (the header of ``lwl predict``).
            /// ``y1, y2, ...`` unless set or loaded; setting needs ``n_out`` distinct
            /// non-empty names.
            #[getter]
            fn get_output_names(&self) -> Vec<String> {
                self.meta.output_names.clone()
            }

            #[setter]
            fn set_output_names(&mut self, names: Vec<String>) -> pyo3::PyResult<()> {
                let (n, m) = (self.n_in(), self.n_out());
                self.meta = $crate::learner::renamed(&self.meta, None, Some(names), n, m)?;
                Ok(())
            }

            /// The model in lwl's binary model-file format: the bytes ``save`` writes to a
            /// ``.lwl`` file, which ``from_bytes``, ``load``, ``lwl.load`` and the ``lwl``
            /// command line read.
            fn to_bytes<'py>(
                &self,
                py: pyo3::Python<'py>,
            ) -> pyo3::PyResult<pyo3::Bound<'py, pyo3::types::PyBytes>> {
                $crate::learner::to_bytes(py, &self.model, &self.meta)
            }

            /// The model stored in ``data`` (``to_bytes``, or the content of any model file
            /// of this learner); malformed data, or another learner's, raises ValueError.
            #[staticmethod]
            fn from_bytes(py: pyo3::Python<'_>, data: &[u8]) -> pyo3::PyResult<Self> {
                let (model, meta) = $crate::learner::from_bytes(py, data)?;
                Ok(Self { model, meta })
            }

            /// Writes the model file ``path`` atomically (a crash leaves the old file or the
            /// new one): ``.json`` is lwl's JSON encoding, ``.lwl`` its binary one, as with
            /// ``lwl fit --out``; another extension raises ValueError, a failed write OSError.
            fn save(&self, py: pyo3::Python<'_>, path: std::path::PathBuf) -> pyo3::PyResult<()> {
                $crate::learner::save(py, &self.model, &self.meta, &path)
            }

            /// Reads a model file (binary or JSON, recognised by content; e.g. from ``save``
            /// or ``lwl fit``): a missing file raises FileNotFoundError, a malformed one, or
            /// one of another learner, ValueError with the reason.
            #[staticmethod]
            fn load(py: pyo3::Python<'_>, path: std::path::PathBuf) -> pyo3::PyResult<Self> {
                let (model, meta) = $crate::learner::load(py, &path)?;
                Ok(Self { model, meta })
            }

            /// Pickling, ``copy.copy`` and ``copy.deepcopy`` go through ``to_bytes`` /
            /// ``from_bytes`` (no temporary files).
            fn __reduce__<'py>(
                slf: &pyo3::Bound<'py, Self>,
            ) -> pyo3::PyResult<(pyo3::Bound<'py, pyo3::PyAny>, (pyo3::Bound<'py, pyo3::types::PyBytes>,))> {
                use pyo3::types::PyAnyMethods;
                let py = slf.py();
                let this = slf.borrow();
                let bytes = $crate::learner::to_bytes(py, &this.model, &this.meta)?;
                Ok((slf.get_type().getattr("from_bytes")?, (bytes,)))
            }

            /// Two models are equal when their whole learned state and their column names
            /// are.
            fn __eq__(&self, other: pyo3::PyRef<'_, Self>) -> bool {
                self.model == other.model && self.meta == other.meta
            }

            $($extra)*
        }
    };
}
