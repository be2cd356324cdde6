//! `lwl.RFWR`: the Rust [`lwl::Rfwr`] (Receptive Field Weighted Regression).

use crate::arrays::{full_matrix, to_numpy};
use crate::learner::PyLearner;
use crate::params::ParamValue;
use lwl::rfwr::Prediction;
use lwl::{Kernel, Rfwr, RfwrParams};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

/// A list parameter as Python shows it: one value stays a number.
fn list_or_scalar(v: &[f64]) -> ParamValue {
    match v {
        [one] => ParamValue::Float(*one),
        _ => ParamValue::List(v.to_vec()),
    }
}

pub(crate) fn kernel_name(k: Kernel) -> &'static str {
    match k {
        Kernel::Gaussian => "gaussian",
        Kernel::BiSquare => "bisquare",
    }
}

impl PyLearner for Rfwr {
    type Scratch = Prediction;
    const DETAILED: bool = true;

    fn from_model(m: lwl::io::Model) -> Option<Self> {
        match m {
            lwl::io::Model::Rfwr(m) => Some(m),
            _ => None,
        }
    }

    fn default_params(n_in: usize, n_out: usize) -> RfwrParams {
        RfwrParams::new(n_in, n_out)
    }

    fn build(params: RfwrParams) -> lwl::Result<Self> {
        params.build()
    }

    fn n_in(&self) -> usize {
        Rfwr::n_in(self)
    }

    fn n_out(&self) -> usize {
        Rfwr::n_out(self)
    }

    fn param_items(&self) -> Vec<(&'static str, ParamValue)> {
        use ParamValue::{Bool, Float, Int, List, Text};
        let p = self.params();
        let init_d = if p.init_d.len() == p.n_in * p.n_in && p.n_in > 1 {
            ParamValue::Matrix(p.init_d.clone(), p.n_in)
        } else {
            list_or_scalar(&p.init_d)
        };
        vec![
            ("n_in", Int(p.n_in)),
            ("n_out", Int(p.n_out)),
            ("init_d", init_d),
            ("init_alpha", Float(p.init_alpha)),
            ("penalty", Float(p.penalty)),
            ("trace_penalty", Bool(p.trace_penalty)),
            ("w_gen", Float(p.w_gen)),
            ("w_prune", Float(p.w_prune)),
            ("init_lambda", Float(p.init_lambda)),
            ("final_lambda", Float(p.final_lambda)),
            ("tau_lambda", Float(p.tau_lambda)),
            ("diag_only", Bool(p.diag_only)),
            ("meta", Bool(p.meta)),
            ("meta_rate", Float(p.meta_rate)),
            ("init_ridge", list_or_scalar(&p.init_ridge)),
            ("bias_ridge", Float(p.bias_ridge)),
            ("ridge_rate", Float(p.ridge_rate)),
            ("update_d", Bool(p.update_d)),
            ("update_ridge", Bool(p.update_ridge)),
            ("outlier_phi", Float(p.outlier_phi)),
            ("min_samples", Float(p.min_samples)),
            ("max_growth", Float(p.max_growth)),
            ("transient_damping", Bool(p.transient_damping)),
            ("kernel", Text(kernel_name(p.kernel).into())),
            ("cutoff", Float(p.cutoff)),
            ("norm_in", List(p.norm_in.clone())),
            ("norm_out", List(p.norm_out.clone())),
            ("seed", Int(p.seed as usize)),
        ]
    }

    fn learn(&mut self, x: &[f64], y: &[f64], y_pred: &mut [f64]) -> lwl::Result<()> {
        self.update(x, y, y_pred)
    }

    fn predict(&self, x: &[f64], y: &mut [f64]) -> lwl::Result<()> {
        Rfwr::predict(self, x, y)
    }

    fn scratch(&self) -> Prediction {
        Prediction::new(Rfwr::n_in(self), Rfwr::n_out(self))
    }

    fn predict_detailed(
        &self,
        x: &[f64],
        s: &mut Prediction,
        y: &mut [f64],
        conf: &mut [f64],
        jac: &mut [f64],
    ) -> lwl::Result<()> {
        self.predict_full(x, s)?;
        y.copy_from_slice(&s.y);
        conf.copy_from_slice(&s.confidence);
        jac.copy_from_slice(&s.jacobian);
        Ok(())
    }
}

crate::learner_class! {
    /// Receptive Field Weighted Regression (Schaal & Atkeson 1998), incremental.
    ///
    /// ``RFWR(n_in, n_out, **params)`` with the parameters of the Rust ``RfwrParams`` by their
    /// documented names (``init_d``, ``init_alpha``, ``penalty``, ``w_gen``, ``init_ridge``,
    /// ``norm_in``, ...), checked by the Rust code. Learn with ``update``; ``predict`` gives
    /// a confidence and the exact Jacobian.
    RFWR, "RFWR", Rfwr,
    {
        /// Number of samples learned.
        #[getter]
        fn n_updates(&self) -> u64 {
            self.model.stats().updates
        }

        /// Number of receptive fields (shared by all outputs).
        #[getter]
        fn n_fields(&self) -> usize {
            self.model.n_fields()
        }

        /// What the structural rules did: ``updates``, ``created``, ``pruned``,
        /// ``reinitialised``, ``skipped``.
        fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
            let s = self.model.stats();
            let d = PyDict::new(py);
            d.set_item("updates", s.updates)?;
            d.set_item("created", s.created)?;
            d.set_item("pruned", s.pruned)?;
            d.set_item("reinitialised", s.reinitialised)?;
            d.set_item("skipped", s.skipped)?;
            Ok(d)
        }

        /// Predictions (like ``predict``) whose local models use only the slopes of the
        /// inputs where ``use_input`` (one bool per input) is true, the paper's "Test1" of
        /// §4.2; the activations still use every input (Rust ``predict_with_inputs``). With
        /// ``activations=True``, the model restricted to those inputs: the activations
        /// ignore the others too (Rust ``predict_on_inputs``).
        #[pyo3(signature = (x, use_input, *, activations = false))]
        fn predict_with_inputs<'py>(
            &self,
            py: Python<'py>,
            x: &Bound<'py, PyAny>,
            use_input: Vec<bool>,
            activations: bool,
        ) -> PyResult<Bound<'py, PyAny>> {
            let keep = use_input.as_slice();
            crate::learner::predict_each(py, &self.model, x, |m, x, y| {
                if activations {
                    m.predict_on_inputs(x, keep, y)
                } else {
                    m.predict_with_inputs(x, keep, y)
                }
            })
        }

        /// Centres of the receptive fields, shape (n_fields, n_in), in normalised input units.
        fn centers<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
            let n = self.model.n_in();
            let data: Vec<f64> =
                self.model.fields().iter().flat_map(|f| f.c.iter().copied()).collect();
            to_numpy(py, data, &[self.model.n_fields(), n])
        }

        /// Distance metrics `D` of the receptive fields, shape (n_fields, n_in, n_in), in
        /// normalised input units.
        fn distance_metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
            let n = self.model.n_in();
            let data: Vec<f64> =
                self.model.fields().iter().flat_map(|f| full_matrix(f.metric.d(), n)).collect();
            to_numpy(py, data, &[self.model.n_fields(), n, n])
        }

        /// The receptive fields, one dict each (copies): ``center``, ``D``, ``M``, ``beta``
        /// (shape (n_in + 1, n_out): the slopes of the inputs, then the intercept, applied to
        /// ``(x - center, 1)`` in normalised units), ``ridge`` (n_in + 1), ``lambda``,
        /// ``n_data`` (effective samples), ``W`` (the trace of eq. 16), ``learning_rates`` (of
        /// the stored entries of ``M``) and ``trustworthy`` (whether the
        /// field votes in predictions).
        fn fields<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
            let (n, m) = (self.model.n_in(), self.model.n_out());
            let items = self
                .model
                .fields()
                .iter()
                .map(|f| {
                    let d = PyDict::new(py);
                    d.set_item("center", to_numpy(py, f.c.clone(), &[n])?)?;
                    d.set_item("D", to_numpy(py, full_matrix(f.metric.d(), n), &[n, n])?)?;
                    d.set_item("M", to_numpy(py, full_matrix(f.metric.m(), n), &[n, n])?)?;
                    d.set_item("beta", to_numpy(py, f.beta.clone(), &[n + 1, m])?)?;
                    d.set_item("ridge", to_numpy(py, f.ridge.clone(), &[f.ridge.len()])?)?;
                    d.set_item("lambda", f.lambda)?;
                    d.set_item("n_data", f.n_data)?;
                    d.set_item("W", f.w_sum)?;
                    d.set_item("learning_rates", to_numpy(py, f.alpha.clone(), &[f.alpha.len()])?)?;
                    d.set_item("trustworthy", self.model.is_trusted(f))?;
                    Ok(d)
                })
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)
        }

        /// Receptive fields and samples learned, as text.
        fn __repr__(&self) -> String {
            format!(
                "RFWR(n_in={}, n_out={}, n_updates={}, n_fields={})",
                self.model.n_in(),
                self.model.n_out(),
                self.model.stats().updates,
                self.model.n_fields()
            )
        }
    }
}
