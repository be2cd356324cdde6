//! `lwl.LWR` and `lwl.LWPLS`: the memory-based Rust learners [`lwl::Lwr`] and
//! [`lwl::Lwpls`].
//!
//! They learn by storing samples; `finish_training` freezes the metric scales, builds the
//! k-d tree and (with `loo`) selects the bandwidth `h` by leave-one-out.
//!
//! INTERIM pickling (until `lwl::io` stores these models): the core gives them no serde
//! form, so the bytes hold the parameters (as the text `set_text` reads), the stored samples
//! and the memory size at the last `finish_training`; loading replays exactly that. The
//! state after `finish_training` depends only on the samples stored by then (it recomputes
//! scales, index and bandwidth from scratch, deterministically), and later samples are
//! plain appends, so the replayed model is equal to the original, `==` included. Loading
//! therefore costs one bandwidth search.

use crate::learner::PyLearner;
use crate::params::ParamValue;
use crate::rfwr::kernel_name;
use lwl::learner::{Learner, ParamText};
use lwl::local_model::LocalModel;
use lwl::local_params::{IndexMode, LocalParams};
use lwl::{Lwpls, LwplsParams, Lwr, LwrParams};
use serde::{Deserialize, Serialize};

/// What the binding needs of a memory-based core model.
pub trait MemoryLearner: Learner + Clone + PartialEq + Send + Sync + Sized {
    /// Its parameters.
    type Params: ParamText + Clone + PartialEq + std::fmt::Debug + Send + Sync;
    /// Model kind in the bytes.
    const KIND: &'static str;
    /// Defaults.
    fn default_params(n_in: usize, n_out: usize) -> Self::Params;
    /// Checks and builds.
    fn build(p: Self::Params) -> lwl::Result<Self>;
    /// The shared parameters.
    fn local_params(p: &Self::Params) -> &LocalParams;
    /// Parameters beyond the shared ones.
    fn extra_items(p: &Self::Params) -> Vec<(&'static str, ParamValue)>;
    /// The shared state.
    fn local(&self) -> &LocalModel;
    /// Stores a batch atomically.
    fn store_batch(&mut self, xs: &[f64], ys: &[f64]) -> lwl::Result<()>;
}

impl MemoryLearner for Lwr {
    type Params = LwrParams;
    const KIND: &'static str = "lwr";
    fn default_params(n_in: usize, n_out: usize) -> LwrParams {
        LwrParams::new(n_in, n_out)
    }
    fn build(p: LwrParams) -> lwl::Result<Self> {
        p.build()
    }
    fn local_params(p: &LwrParams) -> &LocalParams {
        &p.local
    }
    fn extra_items(_: &LwrParams) -> Vec<(&'static str, ParamValue)> {
        Vec::new()
    }
    fn local(&self) -> &LocalModel {
        self.model()
    }
    fn store_batch(&mut self, xs: &[f64], ys: &[f64]) -> lwl::Result<()> {
        self.add_batch(xs, ys)
    }
}

impl MemoryLearner for Lwpls {
    type Params = LwplsParams;
    const KIND: &'static str = "lwpls";
    fn default_params(n_in: usize, n_out: usize) -> LwplsParams {
        LwplsParams::new(n_in, n_out)
    }
    fn build(p: LwplsParams) -> lwl::Result<Self> {
        p.build()
    }
    fn local_params(p: &LwplsParams) -> &LocalParams {
        &p.local
    }
    fn extra_items(p: &LwplsParams) -> Vec<(&'static str, ParamValue)> {
        vec![("phi", ParamValue::Float(p.phi)), ("n_projections", ParamValue::Int(p.n_projections))]
    }
    fn local(&self) -> &LocalModel {
        self.model()
    }
    fn store_batch(&mut self, xs: &[f64], ys: &[f64]) -> lwl::Result<()> {
        self.add_batch(xs, ys)
    }
}

/// A memory-based model with what the binding needs to pickle it: its parameters and the
/// memory size at the last successful `finish_training`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(into = "Snapshot", try_from = "Snapshot")]
#[serde(bound = "")]
pub struct Memorised<L: MemoryLearner> {
    params: L::Params,
    /// The core model.
    pub model: L,
    finished_at: Option<usize>,
}

/// The serialised form of [`Memorised`].
#[derive(Serialize, Deserialize)]
pub struct Snapshot {
    n_in: usize,
    n_out: usize,
    params: Vec<(String, String)>,
    /// Raw (unnormalised) samples, row-major `x ++ y` per row.
    rows: Vec<f64>,
    finished_at: Option<usize>,
}

fn index_name(m: IndexMode) -> &'static str {
    match m {
        IndexMode::Auto => "auto",
        IndexMode::Tree => "tree",
        IndexMode::Brute => "brute",
    }
}

fn items<L: MemoryLearner>(p: &L::Params) -> Vec<(&'static str, ParamValue)> {
    use ParamValue::{Bool, Float, Int, List, Text};
    let l = L::local_params(p);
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
    v.extend(L::extra_items(p));
    v
}

fn item_text(v: &ParamValue) -> String {
    let join = |v: &[f64]| v.iter().map(|f| format!("{f}")).collect::<Vec<_>>().join(",");
    match v {
        ParamValue::Float(f) => format!("{f}"),
        ParamValue::Int(i) => i.to_string(),
        ParamValue::Bool(b) => b.to_string(),
        ParamValue::Text(t) => t.clone(),
        ParamValue::List(l) | ParamValue::Matrix(l, _) => join(l),
    }
}

/// A raw value whose normalisation `raw / norm` is exactly `stored` (division is correctly
/// rounded and monotone in `raw`, and `stored` is an image of it, so a short walk from
/// `stored * norm` finds one).
fn preimage(stored: f64, norm: f64) -> Result<f64, String> {
    let mut raw = stored * norm;
    for _ in 0..64 {
        let back = raw / norm;
        if back == stored {
            return Ok(raw);
        }
        raw = next_float(raw, back < stored);
    }
    Err(format!("cannot recover a stored sample ({stored} with divisor {norm})"))
}

/// The neighbouring float of finite `x`, upwards or downwards.
fn next_float(x: f64, up: bool) -> f64 {
    if x == 0.0 {
        let tiny = f64::from_bits(1);
        return if up { tiny } else { -tiny };
    }
    let bits = x.to_bits();
    f64::from_bits(if (x > 0.0) == up { bits + 1 } else { bits - 1 })
}

impl<L: MemoryLearner> From<Memorised<L>> for Snapshot {
    fn from(m: Memorised<L>) -> Snapshot {
        let l = L::local_params(&m.params);
        let norm: Vec<f64> = l.norm_in.iter().chain(&l.norm_out).copied().collect();
        let rows = m
            .model
            .local()
            .memory()
            .rows()
            .chunks(norm.len())
            .flat_map(|r| r.iter().zip(&norm).map(|(s, n)| preimage(*s, *n).unwrap_or(s * n)))
            .collect();
        Snapshot {
            n_in: l.n_in,
            n_out: l.n_out,
            params: items::<L>(&m.params)
                .iter()
                .skip(2)
                .map(|(k, v)| ((*k).to_owned(), item_text(v)))
                .collect(),
            rows,
            finished_at: m.finished_at,
        }
    }
}

impl<L: MemoryLearner> TryFrom<Snapshot> for Memorised<L> {
    type Error = String;
    fn try_from(s: Snapshot) -> Result<Self, String> {
        let mut p = L::default_params(s.n_in, s.n_out);
        for (k, v) in &s.params {
            p.set_text(k, v).map_err(|e| e.to_string())?;
        }
        let mut m = Memorised::<L>::new(p).map_err(|e| e.to_string())?;
        let cols = s.n_in + s.n_out;
        if cols == 0 || s.rows.len() % cols != 0 {
            return Err("sample rows do not match the dimensions".into());
        }
        let n_rows = s.rows.len() / cols;
        let split = s.finished_at.unwrap_or(0);
        if split > n_rows {
            return Err("finish point beyond the stored samples".into());
        }
        m.store_rows(&s.rows[..split * cols]).map_err(|e| e.to_string())?;
        if s.finished_at.is_some() {
            PyLearner::finish_training(&mut m).map_err(|e| e.to_string())?;
        }
        m.store_rows(&s.rows[split * cols..]).map_err(|e| e.to_string())?;
        // A pre-image that fails (it cannot for a model this binding wrote) shows here.
        if Snapshot::from(m.clone()).rows != s.rows {
            return Err("stored samples do not round-trip".into());
        }
        Ok(m)
    }
}

impl<L: MemoryLearner> Memorised<L> {
    fn new(params: L::Params) -> lwl::Result<Self> {
        Ok(Memorised { model: L::build(params.clone())?, params, finished_at: None })
    }

    fn store_rows(&mut self, rows: &[f64]) -> lwl::Result<()> {
        let (n_in, n_out) = (self.model.n_in(), self.model.n_out());
        let cols = n_in + n_out;
        let n = rows.len() / cols;
        let mut xs = Vec::with_capacity(n * n_in);
        let mut ys = Vec::with_capacity(n * n_out);
        for r in rows.chunks(cols) {
            xs.extend_from_slice(&r[..n_in]);
            ys.extend_from_slice(&r[n_in..]);
        }
        self.model.store_batch(&xs, &ys)
    }

    /// The number of stored samples.
    pub fn n_samples(&self) -> usize {
        self.model.local().memory().len()
    }
}

impl<L: MemoryLearner> PyLearner for Memorised<L> {
    type Params = L::Params;
    type Scratch = ();
    const KIND: &'static str = L::KIND;
    const DETAILED: bool = false;
    const ONLINE: bool = false;

    fn default_params(n_in: usize, n_out: usize) -> L::Params {
        L::default_params(n_in, n_out)
    }

    fn build(params: L::Params) -> lwl::Result<Self> {
        Memorised::new(params)
    }

    fn n_in(&self) -> usize {
        self.model.n_in()
    }

    fn n_out(&self) -> usize {
        self.model.n_out()
    }

    fn param_items(&self) -> Vec<(&'static str, ParamValue)> {
        items::<L>(&self.params)
    }

    fn learn(&mut self, x: &[f64], y: &[f64], _y_pred: &mut [f64]) -> lwl::Result<()> {
        self.model.learn(x, y)
    }

    fn learn_batch(&mut self, xs: &[f64], ys: &[f64], _out: &mut [f64]) -> lwl::Result<()> {
        // One sample is stored all or nothing by `learn` itself; `store_batch` copies the
        // model to be atomic, which a loop of single-sample updates should not pay.
        if xs.len() == self.model.n_in() {
            return self.model.learn(xs, ys);
        }
        self.model.store_batch(xs, ys)
    }

    fn predict(&self, x: &[f64], y: &mut [f64]) -> lwl::Result<()> {
        self.model.predict(x, y)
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
        self.model.predict(x, y)
    }

    fn check_loaded(&self) -> lwl::Result<()> {
        Ok(())
    }

    fn finish_training(&mut self) -> lwl::Result<()> {
        let mut trial = self.model.clone();
        trial.finish_training()?;
        self.model = trial;
        self.finished_at = Some(self.n_samples());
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
            self.model.n_samples()
        }

        /// The metric scale `h` in use (the selected one after ``finish_training``).
        #[getter]
        fn h_selected(&self) -> f64 {
            $crate::memory::MemoryLearner::local(&self.model.model).h()
        }

        /// The last leave-one-out search as a dict (``grid``, ``loo_nmse`` with None for
        /// candidates not evaluated, ``best_h``, ``best_loo_nmse``, ``mean_neighbours``,
        /// ``mean_sum_w``, ``mean_projections``, ``points``), or None.
        fn bandwidth_search<'py>(
            &self,
            py: pyo3::Python<'py>,
        ) -> pyo3::PyResult<Option<pyo3::Bound<'py, pyo3::types::PyDict>>> {
            use pyo3::types::PyDictMethods;
            let Some(s) = $crate::memory::MemoryLearner::local(&self.model.model)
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
                self.model.n_samples(),
                $crate::memory::MemoryLearner::local(&self.model.model).h()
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
    LWR, "LWR", Memorised<Lwr>
}

memory_class! {
    /// Locally weighted partial least squares (memory-based): every query fits a weighted
    /// PLS model to the stored samples near it.
    ///
    /// ``LWPLS(n_in, n_out, **params)`` with the parameters of ``LWR`` plus ``phi`` (the
    /// projection stop ratio) and ``n_projections`` (0: the stop rule). ``update`` stores
    /// samples (and returns None); call ``finish_training`` before predicting.
    LWPLS, "LWPLS", Memorised<Lwpls>
}
