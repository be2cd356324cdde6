//! `lwl.LWPR`: the Rust [`lwl::Lwpr`] with views of its receptive fields.

use crate::arrays::{full_matrix, to_numpy};
use crate::learner::PyLearner;
use crate::params::ParamValue;
use lwl::lwpr::{FieldView, InitD, Prediction};
use lwl::{Kernel, Lwpr, LwprParams};
use pyo3::exceptions::PyIndexError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

impl PyLearner for Lwpr {
    type Scratch = Prediction;
    const DETAILED: bool = true;

    fn from_model(m: lwl::io::Model) -> Option<Self> {
        match m {
            lwl::io::Model::Lwpr(m) => Some(m),
            _ => None,
        }
    }

    fn default_params(n_in: usize, n_out: usize) -> LwprParams {
        LwprParams::new(n_in, n_out)
    }

    fn build(params: LwprParams) -> lwl::Result<Self> {
        params.build()
    }

    fn n_in(&self) -> usize {
        Lwpr::n_in(self)
    }

    fn n_out(&self) -> usize {
        Lwpr::n_out(self)
    }

    fn param_items(&self) -> Vec<(&'static str, ParamValue)> {
        use ParamValue::{Bool, Float, Int, List, Matrix, Text};
        let p = self.params();
        let init_d = match &p.init_d {
            InitD::Spherical(d) => Float(*d),
            InitD::Diagonal(d) => List(d.clone()),
            InitD::Full(d) => Matrix(d.clone(), p.n_in),
        };
        let kernel = match p.kernel {
            Kernel::Gaussian => "gaussian",
            Kernel::BiSquare => "bisquare",
        };
        vec![
            ("n_in", Int(p.n_in)),
            ("n_out", Int(p.n_out)),
            ("init_d", init_d),
            ("init_alpha", Float(p.init_alpha)),
            ("penalty", Float(p.penalty)),
            ("w_gen", Float(p.w_gen)),
            ("w_prune", Float(p.w_prune)),
            ("init_lambda", Float(p.init_lambda)),
            ("final_lambda", Float(p.final_lambda)),
            ("tau_lambda", Float(p.tau_lambda)),
            ("init_s2", Float(p.init_s2)),
            ("add_threshold", Float(p.add_threshold)),
            ("meta", Bool(p.meta)),
            ("meta_rate", Float(p.meta_rate)),
            ("diag_only", Bool(p.diag_only)),
            ("update_d", Bool(p.update_d)),
            ("kernel", Text(kernel.into())),
            ("cutoff", Float(p.cutoff)),
            ("max_projections", Int(p.max_projections)),
            ("direction_terms", Bool(p.direction_terms)),
            ("steps", Text(p.step_rules().name().into())),
            ("norm_in", List(p.norm_in.clone())),
            ("norm_out", List(p.norm_out.clone())),
        ]
    }

    fn learn(&mut self, x: &[f64], y: &[f64], y_pred: &mut [f64]) -> lwl::Result<()> {
        self.update(x, y, y_pred)
    }

    fn predict(&self, x: &[f64], y: &mut [f64]) -> lwl::Result<()> {
        Lwpr::predict(self, x, y)
    }

    fn scratch(&self) -> Prediction {
        Prediction::new(Lwpr::n_in(self), Lwpr::n_out(self))
    }

    fn predict_detailed(
        &self,
        x: &[f64],
        s: &mut Prediction,
        y: &mut [f64],
        conf: &mut [f64],
        jac: &mut [f64],
    ) -> lwl::Result<()> {
        Lwpr::predict_detailed(self, x, s)?;
        y.copy_from_slice(&s.y);
        conf.copy_from_slice(&s.conf);
        jac.copy_from_slice(&s.jacobian);
        Ok(())
    }
}

fn field_dict<'py>(py: Python<'py>, f: &FieldView<'_>, n: usize) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let (beta0, x0) = f.mean();
    d.set_item("center", to_numpy(py, f.center().to_vec(), &[n])?)?;
    d.set_item("D", to_numpy(py, full_matrix(f.metric().d(), n), &[n, n])?)?;
    d.set_item("M", to_numpy(py, full_matrix(f.metric().m(), n), &[n, n])?)?;
    d.set_item("n_projections", f.n_projections())?;
    d.set_item("n_data", f.n_data())?;
    d.set_item("sum_weights", f.sum_weights())?;
    d.set_item("trustworthy", f.trustworthy())?;
    d.set_item("betas", to_numpy(py, f.betas().collect(), &[f.n_projections()])?)?;
    d.set_item("beta0", beta0)?;
    d.set_item("x0", to_numpy(py, x0.to_vec(), &[n])?)?;
    d.set_item("lambda", f.lambda())?;
    let lr = f.learning_rates().to_vec();
    let len = lr.len();
    d.set_item("learning_rates", to_numpy(py, lr, &[len])?)?;
    Ok(d)
}

fn check_output(model: &Lwpr, output: usize) -> PyResult<()> {
    if output >= model.n_out() {
        return Err(PyIndexError::new_err(format!(
            "output {output} out of range for a model with {} outputs",
            model.n_out()
        )));
    }
    Ok(())
}

crate::learner_class! {
    /// Locally Weighted Projection Regression (Vijayakumar & Schaal), incremental.
    ///
    /// ``LWPR(n_in, n_out, **params)`` with the parameters of the Rust ``LwprParams`` by their
    /// documented names (``init_d``, ``init_alpha``, ``w_gen``, ``norm_in``, ...), checked by
    /// the Rust code. Learn with ``update``, predict with ``predict``; receptive fields are in
    /// normalised input units (inputs divided by ``norm_in``).
    LWPR, "LWPR", Lwpr,
    {
        /// Number of samples learned.
        #[getter]
        fn n_updates(&self) -> u64 {
            self.model.n_updates()
        }

        /// Number of receptive fields, one entry per output.
        #[getter]
        fn n_fields(&self) -> Vec<usize> {
            self.model.n_fields()
        }

        /// Mean number of projections over all receptive fields (0 with none).
        #[getter]
        fn mean_projections(&self) -> f64 {
            self.model.mean_projections()
        }

        /// The receptive fields of `output`, one dict each: ``center``, ``D`` and ``M``
        /// (n_in × n_in), ``n_projections``, ``n_data``, ``sum_weights``, ``trustworthy``,
        /// ``betas``, ``beta0``, ``x0``, ``lambda``, ``learning_rates`` (copies).
        #[pyo3(signature = (output = 0))]
        fn fields<'py>(&self, py: Python<'py>, output: usize) -> PyResult<Bound<'py, PyList>> {
            check_output(&self.model, output)?;
            let n = self.model.n_in();
            let items = self
                .model
                .fields(output)
                .map(|f| field_dict(py, &f, n))
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)
        }

        /// Centres of the receptive fields of `output`, shape (n_fields, n_in).
        #[pyo3(signature = (output = 0))]
        fn centers<'py>(&self, py: Python<'py>, output: usize) -> PyResult<Bound<'py, PyAny>> {
            check_output(&self.model, output)?;
            let n = self.model.n_in();
            let data: Vec<f64> =
                self.model.fields(output).flat_map(|f| f.center().iter().copied()).collect();
            to_numpy(py, data.clone(), &[data.len() / n, n])
        }

        /// Distance metrics `D` of the receptive fields of `output`, shape
        /// (n_fields, n_in, n_in).
        #[pyo3(signature = (output = 0))]
        fn distance_metrics<'py>(
            &self,
            py: Python<'py>,
            output: usize,
        ) -> PyResult<Bound<'py, PyAny>> {
            check_output(&self.model, output)?;
            let n = self.model.n_in();
            let data: Vec<f64> =
                self.model.fields(output).flat_map(|f| full_matrix(f.metric().d(), n)).collect();
            let k = data.len() / (n * n);
            to_numpy(py, data, &[k, n, n])
        }

        /// Receptive fields per output, projections per field and samples seen, as text.
        fn __repr__(&self) -> String {
            format!(
                "LWPR(n_in={}, n_out={}, n_updates={}, n_fields={:?})",
                self.model.n_in(),
                self.model.n_out(),
                self.model.n_updates(),
                self.model.n_fields()
            )
        }
    }
}

/// Imports a model saved by the LWPR C library (its binary or XML file; the kind is detected
/// from the content) as an :class:`LWPR` that predicts what the reference predicts and can go
/// on learning. Raises ``OSError`` when the file cannot be read and ``ValueError`` when it is
/// not a valid LWPR C library file.
#[pyfunction]
pub fn import_lwpr_c(py: Python<'_>, path: std::path::PathBuf) -> PyResult<LWPR> {
    let (file, kind) = crate::files::read(py, &path)?;
    match (kind, file.model) {
        (
            lwl::io::FileKind::LwprCBinary | lwl::io::FileKind::LwprCXml,
            lwl::io::Model::Lwpr(model),
        ) => Ok(LWPR { model, meta: file.meta }),
        _ => Err(pyo3::exceptions::PyValueError::new_err(format!(
            "{}: not an LWPR C library file (use LWPR.load or lwl.load for lwl's own files)",
            path.display()
        ))),
    }
}
