//! Locally weighted partial least squares (overview paper, eq. 4): at each query, weighted
//! PLS ([`crate::projection`]) on the neighbours, with the weighted means as the local
//! origin (eq. 4b) and the prediction of eq. 4d.
//!
//! * PLS runs on the inputs in metric units (`x_j/σ_j`, the coordinates of
//!   `D = h·diag(1/σ²)`), so the "spherical inputs need one projection" property refers to
//!   the normalised inputs.
//! * Vector outputs: one PLS per output, sharing the weights.
//! * Projections: `n_projections > 0` fixes the count; otherwise eq. 5 adds projections
//!   while each lowers the weighted squared residual by the ratio `phi` (the first is
//!   always used), up to the input dimension.
//! * Leave-one-out (eq. 3) refits explicitly without the sample: PLS with a data-driven
//!   stop rule has no rank-one closed form.

use crate::error::{Error, Result};
use crate::learner::{Learner, ParamText, parse};
use crate::local_model::{FitContext, FitInfo, LocalFit, LocalModel};
use crate::local_params::LocalParams;
use crate::lwr::forward_builders;
use crate::memory::{Columns, Neighbour};
use crate::projection::{Method, ProjectionModel, Stop, Workspace, fit_into};
use std::cell::RefCell;

/// Parameters of [`Lwpls`]: the shared [`LocalParams`] plus `phi` (default 0.5) and
/// `n_projections` (default 0: use the stop rule). `ridge` shrinks each projection's
/// regression, `β = sᵀW res / (sᵀW s + ridge/h)`: LWR's virtual-weight ridge along the
/// projection direction.
///
/// ```
/// use lwl::lwpls::LwplsParams;
/// use lwl::Learner;
/// let mut m = LwplsParams::new(2, 1).h(2.0).ridge(0.0).loo(false).build().unwrap();
/// for i in 0..100 {
///     let x = [(i % 10) as f64 / 10.0, (i / 10) as f64 / 10.0];
///     m.learn(&x, &[3.0 * x[0] - x[1]]).unwrap();
/// }
/// let mut y = [0.0];
/// m.predict(&[0.45, 0.5], &mut y).unwrap();
/// assert!((y[0] - 0.85).abs() < 1e-9);
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LwplsParams {
    /// The shared parameters.
    pub local: LocalParams,
    /// Ratio of eq. 5.
    pub phi: f64,
    /// Fixed number of projections (0: eq. 5).
    pub n_projections: usize,
}

const EXTRA_KEYS: &[&str] = &["phi", "n_projections"];

impl LwplsParams {
    /// Defaults for `n_in` inputs and `n_out` outputs.
    pub fn new(n_in: usize, n_out: usize) -> Self {
        LwplsParams { local: LocalParams::new(n_in, n_out), phi: 0.5, n_projections: 0 }
    }

    forward_builders!(h: f64, kernel: crate::Kernel, cutoff: f64, ridge: f64, h_grid: Vec<f64>,
        loo: bool, loo_points: usize, cv_folds: usize, loo_block: usize, loo_descent: usize, index: crate::local_params::IndexMode, seed: u64,
        norm_in: Vec<f64>, norm_out: Vec<f64>);

    /// Sets `phi`.
    pub fn phi(mut self, phi: f64) -> Self {
        self.phi = phi;
        self
    }

    /// Sets a fixed number of projections (0: the stop rule).
    pub fn n_projections(mut self, r: usize) -> Self {
        self.n_projections = r;
        self
    }

    /// Validates the parameters.
    pub fn check(&self) -> Result<()> {
        self.local.check()?;
        if !(self.phi > 0.0 && self.phi <= 1.0) {
            return Err(Error::invalid_param("phi", self.phi, "must be in (0, 1]"));
        }
        if self.n_projections > self.local.n_in {
            return Err(Error::invalid_param(
                "n_projections",
                self.n_projections,
                format!("at most the input dimension {}", self.local.n_in),
            ));
        }
        Ok(())
    }

    /// Validates and builds an empty model.
    pub fn build(self) -> Result<Lwpls> {
        self.check()?;
        let fit = LwplsFit { phi: self.phi, n_projections: self.n_projections };
        Ok(Lwpls { model: LocalModel::new(self.local)?, fit })
    }
}

fn all_keys() -> &'static [&'static str] {
    static KEYS: std::sync::OnceLock<Vec<&'static str>> = std::sync::OnceLock::new();
    KEYS.get_or_init(|| {
        LocalParams::keys().iter().copied().chain(EXTRA_KEYS.iter().copied()).collect()
    })
}

impl ParamText for LwplsParams {
    fn set_text(&mut self, key: &str, value: &str) -> Result<()> {
        match key {
            "phi" => self.phi = parse::f64_value(key, value)?,
            "n_projections" => self.n_projections = parse::usize_value(key, value)?,
            _ => {
                return self.local.set_text(key, value).map_err(|e| match e {
                    Error::UnknownParam { name, .. } => {
                        Error::UnknownParam { name, valid: all_keys().join(", ") }
                    }
                    e => e,
                });
            }
        }
        Ok(())
    }

    fn keys(&self) -> &'static [&'static str] {
        all_keys()
    }
}

/// The LWPLS local fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LwplsFit {
    /// Ratio of eq. 5.
    pub phi: f64,
    /// Fixed count (0: eq. 5).
    pub n_projections: usize,
}

/// Per-thread buffers of the LWPLS fit, so that `predict(&self)` allocates only while they
/// grow to the largest neighbourhood seen.
#[derive(Default)]
struct Scratch {
    xs: Vec<f64>,
    w: Vec<f64>,
    ys: Vec<f64>,
    zq: Vec<f64>,
    grad: Vec<f64>,
    pls: ProjectionModel,
    ws: Workspace,
}

thread_local! {
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

impl LocalFit for LwplsFit {
    fn fit(
        &self,
        ctx: &FitContext<'_>,
        nb: &[Neighbour],
        query: &[f64],
        out: &mut [f64],
        slope: Option<&mut [f64]>,
    ) -> FitInfo {
        SCRATCH.with(|s| self.fit_with(&mut s.borrow_mut(), ctx, nb, query, out, slope))
    }
}

impl LwplsFit {
    fn fit_with(
        &self,
        sc: &mut Scratch,
        ctx: &FitContext<'_>,
        nb: &[Neighbour],
        query: &[f64],
        out: &mut [f64],
        slope: Option<&mut [f64]>,
    ) -> FitInfo {
        let n = ctx.inputs.len();
        let Scratch { xs, w, ys, zq, grad, pls, ws } = sc;
        xs.clear();
        w.clear();
        for nbr in nb {
            let row = ctx.memory.row(nbr.index);
            xs.extend(ctx.inputs.iter().zip(ctx.scale).map(|(&c, &s)| row[c] * s));
            w.push(ctx.weight(nbr));
        }
        ys.clear();
        ys.resize(nb.len(), 0.0);
        let sum_w: f64 = w.iter().sum();
        let mut info = FitInfo { neighbours: nb.len(), sum_w, ..FitInfo::default() };
        let stop = if self.n_projections > 0 {
            Stop::Fixed(self.n_projections)
        } else {
            Stop::Ratio { phi: self.phi, max: n }
        };
        let mut slope = slope;
        let mut r_total = 0.0;
        for (r, &col) in ctx.outputs.iter().enumerate() {
            for (y, nbr) in ys.iter_mut().zip(nb) {
                *y = ctx.memory.row(nbr.index)[col];
            }
            // LWR's ridge (a virtual weight on slopes in kernel widths) along each unit
            // direction in σ units: penalty ridge·β²/h.
            let ridge = ctx.params.ridge / ctx.h;
            match fit_into(pls, ws, Method::Pls, xs, n, ys, Some(w), stop, 0.0, ridge) {
                Ok(()) => {
                    zq.clear();
                    zq.extend(query.iter().zip(ctx.scale).map(|(q, s)| q * s));
                    out[r] = pls.predict_in_place(zq, n);
                    r_total += pls.n_projections() as f64;
                    if let Some(s) = slope.as_deref_mut() {
                        grad.clear();
                        grad.resize(n, 0.0);
                        pls.slope_into(grad);
                        for (j, g) in grad.iter().enumerate() {
                            s[r * n + j] = g * ctx.scale[j];
                        }
                    }
                }
                Err(_) => {
                    // Only all-zero weights get here (bisquare on its boundary).
                    out[r] = ctx.memory.column_mean(col);
                    info.fallback = true;
                }
            }
        }
        info.projections = r_total / ctx.outputs.len() as f64;
        info
    }
}

/// A locally weighted PLS model over a growing memory of samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Lwpls {
    pub(crate) model: LocalModel,
    pub(crate) fit: LwplsFit,
}

impl Lwpls {
    /// The shared state (memory, metric, index, bandwidth search).
    pub fn model(&self) -> &LocalModel {
        &self.model
    }

    /// Stores many samples at once (row-major); on error nothing is stored.
    pub fn add_batch(&mut self, xs: &[f64], ys: &[f64]) -> Result<()> {
        self.model.add_batch(xs, ys)
    }

    /// The projection stop ratio `phi` of the parameters.
    pub fn phi(&self) -> f64 {
        self.fit.phi
    }

    /// The fixed number of projections of the parameters (0: the stop rule).
    pub fn n_projections(&self) -> usize {
        self.fit.n_projections
    }

    /// Sets `h` directly.
    pub fn set_h(&mut self, h: f64) -> Result<()> {
        self.model.set_h(h)
    }

    /// Prediction with the local slope (row-major `n_out × n_in`, raw units) and the fit
    /// statistics (neighbours, effective points, projections).
    pub fn predict_full(&self, x: &[f64], y: &mut [f64], slope: &mut [f64]) -> Result<FitInfo> {
        self.model.predict_with(&self.fit, self.model.columns(), x, y, Some(slope), false)
    }

    /// Prediction of any stored columns from other stored columns of the same memory.
    pub fn predict_columns(&self, columns: &Columns, x: &[f64], y: &mut [f64]) -> Result<FitInfo> {
        self.model.predict_with(&self.fit, columns, x, y, None, false)
    }

    /// The prediction with the brute-force neighbour search.
    pub fn predict_brute(&self, x: &[f64], y: &mut [f64]) -> Result<FitInfo> {
        self.model.predict_with(&self.fit, self.model.columns(), x, y, None, true)
    }

    /// Predicts many queries (row-major) in parallel over queries.
    pub fn predict_batch(&self, xs: &[f64], ys: &mut [f64]) -> Result<()> {
        crate::lwr::predict_batch(&self.model, &self.fit, xs, ys)
    }
}

impl Learner for Lwpls {
    fn n_in(&self) -> usize {
        self.model.params().n_in
    }

    fn n_out(&self) -> usize {
        self.model.params().n_out
    }

    fn learn(&mut self, x: &[f64], y: &[f64]) -> Result<()> {
        self.model.add(x, y)
    }

    fn predict(&self, x: &[f64], y: &mut [f64]) -> Result<()> {
        self.model.predict_with(&self.fit, self.model.columns(), x, y, None, false).map(|_| ())
    }

    fn finish_training(&mut self) -> Result<()> {
        let fit = self.fit;
        self.model.finish(&fit)
    }

    fn mean_projections(&self) -> Option<f64> {
        self.model.bandwidth_search().map(|s| s.mean_projections)
    }

    fn diagnostics(&self) -> Vec<(String, f64)> {
        self.model.diagnostics()
    }
}
