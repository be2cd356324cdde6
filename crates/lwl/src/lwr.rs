//! Locally weighted regression (overview paper, eq. 2): at each query, a weighted least
//! squares fit of a linear model to the stored samples; the prediction is the fit's value
//! at the query.
//!
//! # The local fit
//! With weights `w_k = K(h·q₀_k)` of the neighbours above the cutoff, eq. 2 solves
//! `min Σ_k w_k (y_k − β₀ − bᵀ(x_k − x_q))² + Σ_j λ_j b_j²` and predicts `β₀`. It is
//! computed in the equivalent, better conditioned form centred on the weighted mean
//! `x̄`: `b = C⁻¹G` with `C = Σ w (x−x̄)(x−x̄)ᵀ + diag(λ)`, `G = Σ w (x−x̄)(y−ȳ)ᵀ`, and
//! `ŷ = ȳ + bᵀ(x_q − x̄)` (the intercept is not penalised, so the two forms are the same
//! problem). Vector outputs share `C`. The slope `b` is the Jacobian `∂ŷ/∂x` of the
//! local model and is returned on request.
//!
//! # Ridge
//! `λ_j = ridge / D_jj = ridge·σ_j²/h`: a virtual weight `ridge` on the slopes measured in
//! kernel widths, so it is scale free and independent of the data (which keeps the
//! leave-one-out closed form exact). It keeps neighbourhoods with fewer than `n+1`
//! distinct points, or with collinear inputs, finite: the unidentified slope components
//! shrink to zero. Should the system still not factor (ridge 0 and singular), a tiny
//! jitter is added and counted in [`FitInfo::regularised`].
//!
//! # Leave-one-out (exact)
//! The leave-one-out prediction at a stored `x_i` is the LWR fit at the query `x_i` from
//! all samples but `i`. At that query the weights of the other samples do not depend on
//! sample `i`, so deleting `i` is a rank-one downdate of one weighted least squares
//! problem, and Sherman–Morrison gives `y_i − ŷ_{−i} = (y_i − ŷ_i)/(1 − H_ii)` with the
//! self-leverage `H_ii = w_i (1/Σw + dᵀC⁻¹d)`, `d = x_i − x̄`, `w_i = K(0) = 1`, where
//! `ŷ_i` is the fit at `x_i` with `i` included. This is *not* the PRESS of one global fit:
//! every sample has its own local problem. When `1 − H_ii < 10⁻⁸` (a sample nearly alone
//! in its neighbourhood) the closed form is ill-conditioned and the sample is refitted
//! explicitly.

use crate::error::Result;
use crate::learner::{Learner, ParamText};
use crate::linalg::{cholesky_in_place, cholesky_solve};
use crate::local_model::{FitContext, FitInfo, LocalFit, LocalModel, explicit_loo};
use crate::local_params::LocalParams;
use crate::memory::{Columns, Neighbour};
use rayon::prelude::*;
use std::cell::RefCell;

/// Parameters of [`Lwr`]: the shared [`LocalParams`] (see its table).
///
/// ```
/// use lwl::lwr::LwrParams;
/// use lwl::Learner;
/// let mut m = LwrParams::new(1, 1).h(4.0).ridge(0.0).loo(false).build().unwrap();
/// for i in 0..50 {
///     let x = i as f64 / 10.0;
///     m.learn(&[x], &[2.0 * x + 1.0]).unwrap();
/// }
/// let mut y = [0.0];
/// m.predict(&[2.05], &mut y).unwrap();
/// assert!((y[0] - 5.1).abs() < 1e-6);
/// ```
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LwrParams {
    /// The shared parameters.
    pub local: LocalParams,
}

macro_rules! forward_builders {
    ($($name:ident: $t:ty),*) => {
        $(
            #[doc = concat!("Sets `", stringify!($name), "` (see [`LocalParams`]).")]
            pub fn $name(mut self, v: $t) -> Self {
                self.local = self.local.$name(v);
                self
            }
        )*
    };
}
#[allow(unused_imports)]
pub(crate) use forward_builders;

impl LwrParams {
    /// Defaults for `n_in` inputs and `n_out` outputs.
    pub fn new(n_in: usize, n_out: usize) -> Self {
        LwrParams { local: LocalParams::new(n_in, n_out) }
    }

    forward_builders!(h: f64, kernel: crate::Kernel, cutoff: f64, ridge: f64, h_grid: Vec<f64>,
        loo: bool, loo_points: usize, cv_folds: usize, loo_block: usize, loo_descent: usize, index: crate::local_params::IndexMode, seed: u64,
        norm_in: Vec<f64>, norm_out: Vec<f64>);

    /// Validates the parameters.
    pub fn check(&self) -> Result<()> {
        self.local.check()
    }

    /// Validates and builds an empty model.
    pub fn build(self) -> Result<Lwr> {
        Ok(Lwr { model: LocalModel::new(self.local)? })
    }
}

impl ParamText for LwrParams {
    fn set_text(&mut self, key: &str, value: &str) -> Result<()> {
        self.local.set_text(key, value)
    }

    fn keys(&self) -> &'static [&'static str] {
        LocalParams::keys()
    }
}

/// A locally weighted regression model over a growing memory of samples.
///
/// `learn` stores a sample; `finish_training` freezes the metric scales `σ`, builds the
/// k-d tree and, with `loo` on, selects `h` by leave-one-out. Before that, predictions use
/// the running `σ` of the stored data and brute force.
#[derive(Debug, Clone, PartialEq)]
pub struct Lwr {
    pub(crate) model: LocalModel,
}

/// The LWR local fit.
#[derive(Debug, Clone, Copy, Default)]
pub struct LwrFit;

thread_local! {
    static WORK: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
}

impl LwrFit {
    /// The fit; with `leverage_of = Some(w_i)` also the self-leverage `H_ii` at the query.
    fn solve(
        ctx: &FitContext<'_>,
        nb: &[Neighbour],
        query: &[f64],
        out: &mut [f64],
        slope: Option<&mut [f64]>,
        leverage_of: Option<f64>,
    ) -> (FitInfo, f64) {
        let (n, m) = (ctx.inputs.len(), ctx.outputs.len());
        WORK.with(|w| {
            let mut work = w.borrow_mut();
            work.clear();
            work.resize(n + m + 2 * n * n + n * m + n + n + m, 0.0);
            let (xbar, rest) = work.split_at_mut(n);
            let (ybar, rest) = rest.split_at_mut(m);
            let (c, rest) = rest.split_at_mut(n * n);
            let (backup, rest) = rest.split_at_mut(n * n);
            let (g, rest) = rest.split_at_mut(n * m);
            let (v, rest) = rest.split_at_mut(n);
            let (dx, dy) = rest.split_at_mut(n);
            let mut sum_w = 0.0;
            for nbr in nb {
                let w = ctx.weight(nbr);
                let row = ctx.memory.row(nbr.index);
                sum_w += w;
                for (a, &col) in xbar.iter_mut().zip(ctx.inputs) {
                    *a += w * row[col];
                }
                for (a, &col) in ybar.iter_mut().zip(ctx.outputs) {
                    *a += w * row[col];
                }
            }
            let mut info = FitInfo { neighbours: nb.len(), sum_w, ..FitInfo::default() };
            if sum_w <= 0.0 {
                // Bisquare weights can all be exactly zero on the cutoff boundary.
                for (o, &col) in out.iter_mut().zip(ctx.outputs) {
                    *o = ctx.memory.column_mean(col);
                }
                info.fallback = true;
                return (info, 1.0);
            }
            xbar.iter_mut().chain(ybar.iter_mut()).for_each(|a| *a /= sum_w);
            for nbr in nb {
                let w = ctx.weight(nbr);
                let row = ctx.memory.row(nbr.index);
                for (d, (&col, &xb)) in dx.iter_mut().zip(ctx.inputs.iter().zip(xbar.iter())) {
                    *d = row[col] - xb;
                }
                for (d, (&col, &yb)) in dy.iter_mut().zip(ctx.outputs.iter().zip(ybar.iter())) {
                    *d = row[col] - yb;
                }
                for j in 0..n {
                    let wd = w * dx[j];
                    for (ck, &dk) in c[j * n..=j * n + j].iter_mut().zip(&dx[..=j]) {
                        *ck += wd * dk;
                    }
                    for (gr, &dr) in g[j * m..(j + 1) * m].iter_mut().zip(dy.iter()) {
                        *gr += wd * dr;
                    }
                }
            }
            for j in 0..n {
                for k in 0..j {
                    c[k * n + j] = c[j * n + k];
                }
                c[j * n + j] += ctx.params.ridge / (ctx.h * ctx.scale[j] * ctx.scale[j]);
            }
            let trace = (0..n).map(|j| c[j * n + j]).sum::<f64>() / n as f64;
            backup.copy_from_slice(c);
            let mut jitter = 1e-12 * trace.max(1e-300);
            while !cholesky_in_place(c, n) {
                info.regularised = true;
                if !jitter.is_finite() || jitter > 1e300 {
                    // Nothing factors (cannot happen with finite data): local constant.
                    for (o, &yb) in out.iter_mut().zip(ybar.iter()) {
                        *o = yb;
                    }
                    return (info, 1.0);
                }
                c.copy_from_slice(backup);
                for j in 0..n {
                    c[j * n + j] += jitter;
                }
                jitter *= 100.0;
            }
            cholesky_solve(c, n, g, m);
            for (d, (&q, &xb)) in dx.iter_mut().zip(query.iter().zip(xbar.iter())) {
                *d = q - xb;
            }
            for (r, o) in out.iter_mut().enumerate() {
                *o = ybar[r] + (0..n).map(|j| g[j * m + r] * dx[j]).sum::<f64>();
            }
            if let Some(s) = slope {
                for r in 0..m {
                    for j in 0..n {
                        s[r * n + j] = g[j * m + r];
                    }
                }
            }
            let lev = match leverage_of {
                Some(wi) => {
                    v.copy_from_slice(dx);
                    cholesky_solve(c, n, v, 1);
                    wi * (1.0 / sum_w + dx.iter().zip(v.iter()).map(|(a, b)| a * b).sum::<f64>())
                }
                None => 0.0,
            };
            (info, lev)
        })
    }
}

impl LocalFit for LwrFit {
    fn fit(
        &self,
        ctx: &FitContext<'_>,
        nb: &[Neighbour],
        query: &[f64],
        out: &mut [f64],
        slope: Option<&mut [f64]>,
    ) -> FitInfo {
        Self::solve(ctx, nb, query, out, slope, None).0
    }

    fn loo(
        &self,
        ctx: &FitContext<'_>,
        nb: &[Neighbour],
        i: usize,
        query: &[f64],
        out: &mut [f64],
    ) -> FitInfo {
        let Ok(pos) = nb.binary_search_by_key(&i, |n| n.index) else {
            return explicit_loo(self, ctx, nb, i, query, out);
        };
        let wi = ctx.weight(&nb[pos]);
        let (info, lev) = Self::solve(ctx, nb, query, out, None, Some(wi));
        if info.fallback || info.regularised || !(1.0 - lev > 1e-8) {
            return explicit_loo(self, ctx, nb, i, query, out);
        }
        let row = ctx.memory.row(i);
        for (o, &c) in out.iter_mut().zip(ctx.outputs) {
            *o = row[c] - (row[c] - *o) / (1.0 - lev);
        }
        FitInfo { sum_w: info.sum_w - wi, neighbours: info.neighbours - 1, ..info }
    }
}

impl Lwr {
    /// The shared state (memory, metric, index, bandwidth search).
    pub fn model(&self) -> &LocalModel {
        &self.model
    }

    /// Stores many samples at once (row-major); on error nothing is stored.
    pub fn add_batch(&mut self, xs: &[f64], ys: &[f64]) -> Result<()> {
        self.model.add_batch(xs, ys)
    }

    /// Sets `h` directly.
    pub fn set_h(&mut self, h: f64) -> Result<()> {
        self.model.set_h(h)
    }

    /// Prediction with the local slope `∂y/∂x` (row-major `n_out × n_in`, raw units) and
    /// the fit statistics (neighbours, effective points).
    pub fn predict_full(&self, x: &[f64], y: &mut [f64], slope: &mut [f64]) -> Result<FitInfo> {
        self.model.predict_with(&LwrFit, self.model.columns(), x, y, Some(slope), false)
    }

    /// Prediction of any stored columns from any other stored columns of the same memory
    /// (e.g. an inverse model); the metric scales are those of the chosen columns.
    ///
    /// ```
    /// use lwl::lwr::LwrParams;
    /// use lwl::memory::Columns;
    /// use lwl::Learner;
    /// let mut m = LwrParams::new(1, 1).h(400.0).ridge(0.0).loo(false).build().unwrap();
    /// for i in 0..200 {
    ///     let x = i as f64 / 100.0;
    ///     m.learn(&[x], &[x * x]).unwrap(); // y = x², invertible on [0, 2]
    /// }
    /// let inverse = Columns::new(vec![1], vec![0], 2).unwrap();
    /// let mut x = [0.0];
    /// m.predict_columns(&inverse, &[1.44], &mut x).unwrap();
    /// assert!((x[0] - 1.2).abs() < 1e-3);
    /// ```
    pub fn predict_columns(&self, columns: &Columns, x: &[f64], y: &mut [f64]) -> Result<FitInfo> {
        self.model.predict_with(&LwrFit, columns, x, y, None, false)
    }

    /// The prediction with the brute-force neighbour search (the index's reference).
    pub fn predict_brute(&self, x: &[f64], y: &mut [f64]) -> Result<FitInfo> {
        self.model.predict_with(&LwrFit, self.model.columns(), x, y, None, true)
    }

    /// Predicts many queries (row-major) in parallel over queries.
    pub fn predict_batch(&self, xs: &[f64], ys: &mut [f64]) -> Result<()> {
        predict_batch(&self.model, &LwrFit, xs, ys)
    }
}

/// Parallel batch prediction for any local fit.
pub(crate) fn predict_batch<F: LocalFit>(
    model: &LocalModel,
    fit: &F,
    xs: &[f64],
    ys: &mut [f64],
) -> Result<()> {
    let (n_in, n_out) = (model.params().n_in, model.params().n_out);
    let n = xs.len() / n_in;
    crate::error::check_len("xs", xs.len(), n * n_in)?;
    crate::error::check_len("ys", ys.len(), n * n_out)?;
    crate::error::check_finite("xs", xs)?;
    xs.par_chunks(n_in).zip(ys.par_chunks_mut(n_out)).try_for_each(|(x, y)| {
        model.predict_with(fit, model.columns(), x, y, None, false).map(|_| ())
    })
}

impl Learner for Lwr {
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
        self.model.predict_with(&LwrFit, self.model.columns(), x, y, None, false).map(|_| ())
    }

    fn finish_training(&mut self) -> Result<()> {
        self.model.finish(&LwrFit)
    }

    fn diagnostics(&self) -> Vec<(String, f64)> {
        self.model.diagnostics()
    }
}
