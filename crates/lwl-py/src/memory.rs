//! `lwl.LWR` and `lwl.LWPLS`: the memory-based Rust learners [`lwl::Lwr`] and
//! [`lwl::Lwpls`].
//!
//! They learn by storing samples; `finish_training` freezes the metric scales, builds the
//! k-d tree and (with `loo`) selects the bandwidth `h` by leave-one-out. Their files are the
//! library's (`lwl::io` stores the samples, scales, `h` and the last search), so loading
//! costs no new search.

use crate::learner::PyLearner;
use crate::params::ParamValue;
use crate::rfwr::kernel_name;
use lwl::io::{Model, Persist};
use lwl::learner::{Learner, ParamText};
use lwl::local_model::LocalModel;
use lwl::local_params::IndexMode;
use lwl::{Lwpls, LwplsParams, Lwr, LwrParams};

/// What the binding needs of a memory-based core model.
pub trait MemoryLearner:
    Learner + Persist<Params: ParamText> + Clone + PartialEq + Send + Sync + Sized
{
    /// Defaults.
    fn default_params(n_in: usize, n_out: usize) -> Self::Params;
    /// Checks and builds.
    fn build(p: Self::Params) -> lwl::Result<Self>;
    /// Parameters beyond the shared ones.
    fn extra_items(&self) -> Vec<(&'static str, ParamValue)>;
    /// The shared state.
    fn local(&self) -> &LocalModel;
    /// Stores a batch atomically.
    fn store_batch(&mut self, xs: &[f64], ys: &[f64]) -> lwl::Result<()>;
    /// The model of this kind inside `m`; `None` when it holds another learner.
    fn from_model(m: Model) -> Option<Self>;
}

impl MemoryLearner for Lwr {
    fn default_params(n_in: usize, n_out: usize) -> LwrParams {
        LwrParams::new(n_in, n_out)
    }
    fn build(p: LwrParams) -> lwl::Result<Self> {
        p.build()
    }
    fn extra_items(&self) -> Vec<(&'static str, ParamValue)> {
        Vec::new()
    }
    fn local(&self) -> &LocalModel {
        self.model()
    }
    fn store_batch(&mut self, xs: &[f64], ys: &[f64]) -> lwl::Result<()> {
        self.add_batch(xs, ys)
    }
    fn from_model(m: Model) -> Option<Self> {
        match m {
            Model::Lwr(m) => Some(m),
            _ => None,
        }
    }
}

impl MemoryLearner for Lwpls {
    fn default_params(n_in: usize, n_out: usize) -> LwplsParams {
        LwplsParams::new(n_in, n_out)
    }
    fn build(p: LwplsParams) -> lwl::Result<Self> {
        p.build()
    }
    fn extra_items(&self) -> Vec<(&'static str, ParamValue)> {
        vec![
            ("phi", ParamValue::Float(self.phi())),
            ("n_projections", ParamValue::Int(self.n_projections())),
        ]
    }
    fn local(&self) -> &LocalModel {
        self.model()
    }
    fn store_batch(&mut self, xs: &[f64], ys: &[f64]) -> lwl::Result<()> {
        self.add_batch(xs, ys)
    }
    fn from_model(m: Model) -> Option<Self> {
        match m {
            Model::Lwpls(m) => Some(m),
            _ => None,
        }
    }
}

fn index_name(m: IndexMode) -> &'static str {
    match m {
        IndexMode::Auto => "auto",
        IndexMode::Tree => "tree",
        IndexMode::Brute => "brute",
    }
}

fn items<L: MemoryLearner>(m: &L) -> Vec<(&'static str, ParamValue)> {
    use ParamValue::{Bool, Float, Int, List, Text};
    let l = m.local().params();
    let mut v = vec![
        ("n_in", Int(l.n_in)),
        ("n_out", Int(l.n_out)),
        ("h", Float(l.h)),
        ("kernel", Text(kernel_name(l.kernel).into())),
        ("cutoff", Float(l.cutoff)),
        ("ridge", Float(l.ridge)),
        ("h_grid", List(l.h_grid.clone())),
        ("loo", Bool(l.loo)),
        ("loo_points", Int(l.loo_points)),
        ("cv_folds", Int(l.cv_folds)),
        ("loo_block", Int(l.loo_block)),
        ("loo_descent", Int(l.loo_descent)),
        ("index", Text(index_name(l.index).into())),
        ("seed", Int(l.seed as usize)),
        ("norm_in", List(l.norm_in.clone())),
        ("norm_out", List(l.norm_out.clone())),
    ];
    v.extend(m.extra_items());
    v
}

/// The number of stored samples.
pub fn n_samples<L: MemoryLearner>(m: &L) -> usize {
    m.local().memory().len()
}

impl<L: MemoryLearner> PyLearner for L {
    type Scratch = ();
    const DETAILED: bool = false;
    const ONLINE: bool = false;

    fn from_model(m: Model) -> Option<Self> {
        <L as MemoryLearner>::from_model(m)
    }

    fn default_params(n_in: usize, n_out: usize) -> Self::Params {
        <L as MemoryLearner>::default_params(n_in, n_out)
    }

    fn build(params: Self::Params) -> lwl::Result<Self> {
        <L as MemoryLearner>::build(params)
    }

    fn n_in(&self) -> usize {
        Learner::n_in(self)
    }

    fn n_out(&self) -> usize {
        Learner::n_out(self)
    }

    fn param_items(&self) -> Vec<(&'static str, ParamValue)> {
        items(self)
    }

    fn learn(&mut self, x: &[f64], y: &[f64], _y_pred: &mut [f64]) -> lwl::Result<()> {
        Learner::learn(self, x, y)
    }

    fn learn_batch(&mut self, xs: &[f64], ys: &[f64], _out: &mut [f64]) -> lwl::Result<()> {
        // One sample is stored all or nothing by `learn` itself; `store_batch` copies the
        // model to be atomic, which a loop of single-sample updates should not pay.
        if xs.len() == Learner::n_in(self) {
            return Learner::learn(self, xs, ys);
        }
        self.store_batch(xs, ys)
    }

    fn predict(&self, x: &[f64], y: &mut [f64]) -> lwl::Result<()> {
        Learner::predict(self, x, y)
    }

    fn scratch(&self) {}

    fn predict_detailed(
        &self,
        x: &[f64],
        _s: &mut (),
        y: &mut [f64],
        _conf: &mut [f64],
        _jac: &mut [f64],
    ) -> lwl::Result<()> {
        Learner::predict(self, x, y)
    }

    fn finish_training(&mut self) -> lwl::Result<()> {
        // The core's `finish_training` may fail after freezing the scales; a trial copy
        // keeps the Python object unchanged on error.
        let mut trial = self.clone();
        Learner::finish_training(&mut trial)?;
        *self = trial;
        Ok(())
    }
}

/// A memory-based class: the shared methods plus `finish_training` and the views.
macro_rules! memory_class {
    ($(#[$doc:meta])* $class:ident, $name:literal, $model:ty) => {
    crate::learner_class! {
        $(#[$doc])*
        $class, $name, $model,
        {
        /// Freezes the metric scales at the stored data's standard deviations, builds the
        /// neighbour index and, with ``loo``, selects ``h`` from ``h_grid`` by
        /// leave-one-out. Call it after a run of ``update`` calls (the scikit-learn
        /// estimators call it after every ``fit`` / ``partial_fit``); with no stored
        /// sample it raises ValueError and changes nothing.
        fn finish_training(&mut self, py: pyo3::Python<'_>) -> pyo3::PyResult<()> {
            use $crate::errors::IntoPyResult;
            py.detach(|| $crate::learner::PyLearner::finish_training(&mut self.model)).py()
        }

        /// Number of stored samples.
        #[getter]
        fn n_samples(&self) -> usize {
            $crate::memory::n_samples(&self.model)
        }

        /// The metric scale `h` in use (the selected one after ``finish_training``).
        #[getter]
        fn h_selected(&self) -> f64 {
            $crate::memory::MemoryLearner::local(&self.model).h()
        }

        /// The last leave-one-out search as a dict (``grid``, ``loo_nmse`` with None for
        /// candidates not evaluated, ``best_h``, ``best_loo_nmse``, ``mean_neighbours``,
        /// ``mean_sum_w``, ``mean_projections``, ``points``), or None.
        fn bandwidth_search<'py>(
            &self,
            py: pyo3::Python<'py>,
        ) -> pyo3::PyResult<Option<pyo3::Bound<'py, pyo3::types::PyDict>>> {
            use pyo3::types::PyDictMethods;
            let Some(s) = $crate::memory::MemoryLearner::local(&self.model)
                .bandwidth_search()
            else {
                return Ok(None);
            };
            let d = pyo3::types::PyDict::new(py);
            d.set_item("grid", s.grid.clone())?;
            d.set_item("loo_nmse", s.loo_nmse.clone())?;
            d.set_item("best_h", s.best_h)?;
            d.set_item("best_loo_nmse", s.best_loo_nmse)?;
            d.set_item("mean_neighbours", s.mean_neighbours)?;
            d.set_item("mean_sum_w", s.mean_sum_w)?;
            d.set_item("mean_projections", s.mean_projections)?;
            d.set_item("points", s.points)?;
            Ok(Some(d))
        }

        /// Stored samples and the bandwidth, as text.
        fn __repr__(&self) -> String {
            format!(
                concat!($name, "(n_in={}, n_out={}, n_samples={}, h={})"),
                $crate::learner::PyLearner::n_in(&self.model),
                $crate::learner::PyLearner::n_out(&self.model),
                $crate::memory::n_samples(&self.model),
                $crate::memory::MemoryLearner::local(&self.model).h()
            )
        }
        }
    }
    };
}

memory_class! {
    /// Locally weighted regression (memory-based): every query fits a weighted linear
    /// model to the stored samples near it.
    ///
    /// ``LWR(n_in, n_out, **params)`` with the parameters of the Rust ``LwrParams``
    /// (``h``, ``kernel``, ``cutoff``, ``ridge``, ``h_grid``, ``loo``, ``loo_points``,
    /// ``cv_folds``, ``loo_block``, ``loo_descent``, ``index``, ``seed``, ``norm_in``, ``norm_out``).
    /// ``update`` stores samples (and returns None); call ``finish_training`` before
    /// predicting for the selected bandwidth and the index.
    LWR, "LWR", Lwr
}

memory_class! {
    /// Locally weighted partial least squares (memory-based): every query fits a weighted
    /// PLS model to the stored samples near it.
    ///
    /// ``LWPLS(n_in, n_out, **params)`` with the parameters of ``LWR`` plus ``phi`` (the
    /// projection stop ratio) and ``n_projections`` (0: the stop rule). ``update`` stores
    /// samples (and returns None); call ``finish_training`` before predicting.
    LWPLS, "LWPLS", Lwpls
}
