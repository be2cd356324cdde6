//! The LWPR model: one independent set of receptive fields per output dimension, field
//! creation at `w_gen`, pruning at `w_prune`, and prediction by the normalised weighted mean
//! of the trustworthy local models.

use super::cursor::Cursor;
use super::field::{Field, Trace};
use super::metric::MetricScratch;
use super::output::{NO_HINT, OutputModel};
use super::params::LwprParams;
use crate::error::{Result, check_len, check_vector};
use crate::kernel::Kernel;
use crate::metric::Metric;
use crate::norm::Normalization;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;

/// An LWPR model (Vijayakumar & Schaal): incremental, `O(n)` per field and update with a
/// diagonal metric. Build it from [`LwprParams`].
///
/// ```
/// use lwl::LwprParams;
/// let mut model = LwprParams::new(1, 1).init_d(20.0).build().unwrap();
/// let mut yp = [0.0];
/// for i in 0..3000 {
///     let x = (i % 200) as f64 / 100.0 - 1.0;
///     model.update(&[x], &[x.sin()], &mut yp).unwrap();
/// }
/// let mut y = [0.0];
/// model.predict(&[0.5], &mut y).unwrap();
/// assert!((y[0] - 0.5f64.sin()).abs() < 0.02);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Lwpr {
    pub(crate) params: LwprParams,
    pub(crate) norm: Normalization,
    pub(crate) outputs: Vec<OutputModel>,
    pub(crate) n_updates: u64,
    /// The initial metric of new fields (derived from `init_d`).
    pub(crate) init_metric: Metric,
    #[serde(skip)]
    scratch: UpdateScratch,
}

/// Preallocated buffers of `update`, so the hot path allocates nothing.
#[derive(Debug, Clone, Default)]
pub(crate) struct UpdateScratch {
    pub(crate) xn: Vec<f64>,
    pub(crate) dx: Vec<f64>,
    pub(crate) trace: Trace,
    pub(crate) metric: MetricScratch,
    /// Active fields `(index, q)` of the current update.
    pub(crate) active: Vec<(usize, f64)>,
    /// `kernel.q_limit(cutoff)` with the kernel and cutoff (bits) it was computed for: the
    /// `ln` of the Gaussian limit is then paid once, not on every update.
    q_lim: Option<(Kernel, u64, f64)>,
}

impl PartialEq for UpdateScratch {
    fn eq(&self, _: &Self) -> bool {
        true // scratch carries no state
    }
}

impl UpdateScratch {
    pub(crate) fn new(p: &LwprParams, storage: usize) -> Self {
        let n = p.n_in;
        UpdateScratch {
            xn: vec![0.0; n],
            dx: vec![0.0; n],
            trace: Trace::new(n, n),
            metric: MetricScratch::new(n, storage),
            active: Vec::with_capacity(64),
            q_lim: None,
        }
    }

    /// `p.kernel.q_limit(p.cutoff)`, recomputed only when the kernel or the cutoff changed.
    #[inline]
    pub(crate) fn q_limit(&mut self, p: &LwprParams) -> f64 {
        if let Some((kernel, bits, q_lim)) = self.q_lim
            && kernel == p.kernel
            && bits == p.cutoff.to_bits()
        {
            return q_lim;
        }
        let q_lim = p.kernel.q_limit(p.cutoff);
        self.q_lim = Some((p.kernel, p.cutoff.to_bits(), q_lim));
        q_lim
    }
}

/// What a detailed prediction returns, in a buffer the caller keeps and reuses (so that
/// repeated predictions allocate nothing). Create it with [`Prediction::new`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Prediction {
    /// Predicted outputs.
    pub y: Vec<f64>,
    /// One standard deviation of a new observation at `x`, per output (see
    /// [`Lwpr::predict_detailed`]).
    pub conf: Vec<f64>,
    /// Largest activation of a field of each output.
    pub max_activation: Vec<f64>,
    /// Jacobian `dy_i/dx_j`, row-major `n_out × n_in`.
    pub jacobian: Vec<f64>,
    slope: Vec<f64>,
    z: Vec<f64>,
    xn: Vec<f64>,
    sum_dw: Vec<f64>,
    sum_wdy: Vec<f64>,
    dw: Vec<f64>,
}

impl Prediction {
    /// Buffers for a model with `n_in` inputs and `n_out` outputs.
    pub fn new(n_in: usize, n_out: usize) -> Self {
        Prediction {
            y: vec![0.0; n_out],
            conf: vec![0.0; n_out],
            max_activation: vec![0.0; n_out],
            jacobian: vec![0.0; n_in * n_out],
            slope: vec![0.0; n_in],
            z: vec![0.0; n_in],
            xn: vec![0.0; n_in],
            sum_dw: vec![0.0; n_in],
            sum_wdy: vec![0.0; n_in],
            dw: vec![0.0; n_in],
        }
    }
}

thread_local! {
    /// Per-thread working vectors of `predict(&self)`: grown once, then reused.
    static PREDICT_SCRATCH: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
}

impl Lwpr {
    /// Builds a model with no receptive field from checked parameters.
    pub fn new(params: LwprParams) -> Result<Self> {
        params.check()?;
        let init_metric = params.initial_metric()?;
        let norm = Normalization::new(params.norm_in.clone(), params.norm_out.clone())?;
        let scratch = UpdateScratch::new(&params, init_metric.storage_len());
        Ok(Lwpr {
            outputs: vec![OutputModel::new(params.n_in); params.n_out],
            norm,
            n_updates: 0,
            init_metric,
            scratch,
            params,
        })
    }

    /// The parameters the model was built with.
    pub fn params(&self) -> &LwprParams {
        &self.params
    }

    /// Input dimension.
    pub fn n_in(&self) -> usize {
        self.params.n_in
    }

    /// Output dimension.
    pub fn n_out(&self) -> usize {
        self.params.n_out
    }

    /// Number of samples learned.
    pub fn n_updates(&self) -> u64 {
        self.n_updates
    }

    /// Receptive fields per output.
    pub fn n_fields(&self) -> Vec<usize> {
        self.outputs.iter().map(|o| o.fields.len()).collect()
    }

    /// Mean number of projections over all fields of all outputs.
    pub fn mean_projections(&self) -> f64 {
        let (mut sum, mut count) = (0usize, 0usize);
        for o in &self.outputs {
            for f in &o.fields {
                sum += f.n_proj();
                count += 1;
            }
        }
        if count == 0 { 0.0 } else { sum as f64 / count as f64 }
    }

    /// Read-only views of the fields of output `j`.
    pub fn fields(&self, j: usize) -> impl Iterator<Item = FieldView<'_>> {
        self.outputs.get(j).into_iter().flat_map(|o| o.fields.iter().map(|f| FieldView { f }))
    }

    /// Learns one sample. `y_pred` receives the prediction for `x` that the update computes
    /// on the way: the normalised weighted mean of the trustworthy fields activated by `x`,
    /// each as updated by this sample (what the reference library's update returns).
    ///
    /// Fields activated above `cutoff` are updated; a field is created at `x` when none is
    /// activated above `w_gen` (it copies the metric of the most activated field when that
    /// activation exceeds `0.1·w_gen`, else starts from `init_d`); when two fields are
    /// activated above `w_prune`, the one with the larger `det D` (the smaller field, as
    /// the RFWR paper prescribes) is removed. On error the model is unchanged.
    pub fn update(&mut self, x: &[f64], y: &[f64], y_pred: &mut [f64]) -> Result<()> {
        check_vector("x", x, self.params.n_in)?;
        check_vector("y", y, self.params.n_out)?;
        check_len("y_pred", y_pred.len(), self.params.n_out)?;
        self.ensure_dim();
        let Lwpr { params, norm, outputs, scratch, init_metric, .. } = self;
        norm.input(x, &mut scratch.xn);
        for (j, out) in outputs.iter_mut().enumerate() {
            let yn = norm.output(j, y[j]);
            let (pred, _) = out.update(yn, params, init_metric, scratch, &mut { NO_HINT });
            y_pred[j] = norm.output_back(j, pred);
        }
        self.n_updates += 1;
        Ok(())
    }

    /// Keeps neighbour lists from now on (Humanoids paper §4.2, with the exact relation
    /// documented in `lwpr/neighbours.rs`: two fields are neighbours unless their cutoff
    /// ellipsoids, widened by `√1.5`, are proved disjoint). With them,
    /// [`Lwpr::predict_with`] and [`Lwpr::update_with`] visit only the neighbourhood of an
    /// active field found from the cursor, and return bit for bit what the exhaustive
    /// [`Lwpr::predict`] and [`Lwpr::update`] return. Building costs `O(K² n)` per output;
    /// afterwards `update` and `update_with` maintain the lists (extra work on field
    /// creation, pruning, and when a metric shrinks by the factor 1.5). Diagonal metrics
    /// only: with `diag_only = false` this does nothing and the hinted calls scan every
    /// field. Neighbour lists are not serialised.
    pub fn enable_neighbours(&mut self) {
        let q_lim = self.params.kernel.q_limit(self.params.cutoff);
        self.ensure_dim();
        for o in &mut self.outputs {
            o.enable_neighbours(self.params.diag_only, q_lim);
        }
    }

    /// Stops keeping neighbour lists (the hinted calls then scan every field, and
    /// `update_with` rebuilds them on its next call).
    pub fn disable_neighbours(&mut self) {
        for o in &mut self.outputs {
            o.nb.clear();
        }
    }

    /// Whether neighbour lists are kept (see [`Lwpr::enable_neighbours`]).
    pub fn neighbours_enabled(&self) -> bool {
        self.outputs.first().is_some_and(|o| o.nb.q_limit().is_some())
    }

    /// Mean neighbour-list length over all fields of all outputs (0 without lists).
    pub fn mean_neighbours(&self) -> f64 {
        let (mut sum, mut count) = (0usize, 0usize);
        for o in &self.outputs {
            if o.nb.q_limit().is_none() {
                continue;
            }
            for k in 0..o.fields.len() {
                sum += o.nb.list(k).len();
                count += 1;
            }
        }
        if count == 0 { 0.0 } else { sum as f64 / count as f64 }
    }

    fn ensure_dim(&mut self) {
        if self.scratch.xn.len() != self.params.n_in {
            // A deserialised model arrives without scratch (and empty outputs without a dimension).
            self.scratch = UpdateScratch::new(&self.params, self.init_metric.storage_len());
            for o in &mut self.outputs {
                o.set_dim(self.params.n_in);
            }
        }
    }

    /// [`Lwpr::update`] with the search for the active fields started from `cursor` and
    /// confined to a neighbourhood when that is provably complete; the model and `y_pred`
    /// end up bit for bit as with `update`. Enables the neighbour lists on first use
    /// (an `O(K² n)` build). On error the model and the cursor are unchanged.
    pub fn update_with(
        &mut self,
        x: &[f64],
        y: &[f64],
        cursor: &mut Cursor,
        y_pred: &mut [f64],
    ) -> Result<()> {
        check_vector("x", x, self.params.n_in)?;
        check_vector("y", y, self.params.n_out)?;
        check_len("y_pred", y_pred.len(), self.params.n_out)?;
        self.ensure_dim();
        if !self.neighbours_enabled() && self.params.diag_only {
            self.enable_neighbours();
        }
        cursor.fit(self.params.n_out);
        let Lwpr { params, norm, outputs, scratch, init_metric, .. } = self;
        norm.input(x, &mut scratch.xn);
        for (j, out) in outputs.iter_mut().enumerate() {
            let yn = norm.output(j, y[j]);
            let (pred, confined) =
                out.update(yn, params, init_metric, scratch, &mut cursor.hints[j]);
            cursor.count(confined);
            y_pred[j] = norm.output_back(j, pred);
        }
        self.n_updates += 1;
        Ok(())
    }

    /// [`Lwpr::predict`] with the search for the active fields started from `cursor` and
    /// confined to a neighbourhood when that is provably complete; `y` is bit for bit that
    /// of `predict`. Without neighbour lists it scans every field. Mutates only the cursor.
    pub fn predict_with(&self, x: &[f64], cursor: &mut Cursor, y: &mut [f64]) -> Result<()> {
        check_vector("x", x, self.params.n_in)?;
        check_len("y", y.len(), self.params.n_out)?;
        cursor.fit(self.params.n_out);
        let n = self.params.n_in;
        PREDICT_SCRATCH.with(|cell| {
            let mut buf = cell.borrow_mut();
            if buf.len() < 3 * n {
                buf.resize(3 * n, 0.0);
            }
            let (xn, z) = buf.split_at_mut(n);
            self.norm.input(x, xn);
            for (j, out) in self.outputs.iter().enumerate() {
                let (sw, swy, confined) =
                    out.blend_with(xn, &self.params, &mut z[..2 * n], &mut cursor.hints[j]);
                cursor.count(confined);
                y[j] = self.norm.output_back(j, if sw > 0.0 { swy / sw } else { 0.0 });
            }
        });
        Ok(())
    }

    /// Predicts `y` at `x`. Only trustworthy fields activated above `cutoff` contribute;
    /// where no field does, the prediction is 0 in normalised output space (i.e. 0), the
    /// convention of the reference library. Allocation-free after the first call on a thread.
    pub fn predict(&self, x: &[f64], y: &mut [f64]) -> Result<()> {
        check_vector("x", x, self.params.n_in)?;
        check_len("y", y.len(), self.params.n_out)?;
        let n = self.params.n_in;
        PREDICT_SCRATCH.with(|cell| {
            let mut buf = cell.borrow_mut();
            if buf.len() < 3 * n {
                buf.resize(3 * n, 0.0);
            }
            let (xn, z) = buf.split_at_mut(n);
            self.norm.input(x, xn);
            for (j, out) in self.outputs.iter().enumerate() {
                let (sw, swy) = out.blend(xn, &self.params, &mut z[..2 * n]);
                y[j] = self.norm.output_back(j, if sw > 0.0 { swy / sw } else { 0.0 });
            }
        });
        Ok(())
    }

    /// Prediction with confidence, maximal activation and the Jacobian, into `out`
    /// (see [`Prediction::new`]).
    ///
    /// The confidence of output `j` is one standard deviation of a new observation:
    /// `conf² = Σ w_k σ_k² / Σ w_k + Σ w_k² σ_k² (1/W_k + Σ_r s_r²/SS_r) / (Σ w_k)²`, where
    /// `σ_k²` is field k's leave-one-out mean squared error, `W_k` its sum of weights and
    /// `s_r²/SS_r` the variance factors of its univariate regressions: the local noise,
    /// averaged with the activations, plus the variance of the blended local estimates
    /// (fields treated as independent). The Jacobian differentiates the normalised weighted
    /// mean exactly, including the dependence of the activations on `x`.
    pub fn predict_detailed(&self, x: &[f64], out: &mut Prediction) -> Result<()> {
        check_vector("x", x, self.params.n_in)?;
        let (n, m) = (self.params.n_in, self.params.n_out);
        if out.y.len() != m || out.jacobian.len() != n * m || out.xn.len() != n {
            *out = Prediction::new(n, m);
        }
        self.norm.input(x, &mut out.xn);
        let q_lim = self.params.kernel.q_limit(self.params.cutoff);
        for j in 0..m {
            let (mut sw, mut swy, mut sw_var, mut sw2_var, mut max_w) =
                (0.0, 0.0, 0.0, 0.0, 0.0f64);
            out.sum_dw.iter_mut().for_each(|v| *v = 0.0);
            out.sum_wdy.iter_mut().for_each(|v| *v = 0.0);
            // First pass: the weighted mean (needed by the Jacobian's second term).
            let model = &self.outputs[j];
            for (k, f) in model.fields.iter().enumerate() {
                let Some((w, _)) = activation(f, &out.xn, &self.params, q_lim, &mut out.z) else {
                    continue;
                };
                max_w = max_w.max(w);
                if !f.trustworthy {
                    continue;
                }
                let r_used = f.n_used();
                let mut var_factor = 1.0 / f.w_sum.max(1e-300);
                f.predict_local(&out.xn, r_used, &mut out.z, |r, s| {
                    var_factor += s * s / f.proj[r].ss
                });
                let yk = model.local_value(k, &out.xn, &mut out.z);
                let last = &f.proj[r_used - 1];
                let sigma2 = if last.stat_w > 0.0 { last.e / last.stat_w } else { last.mse() };
                sw += w;
                swy += w * yk;
                sw_var += w * sigma2;
                sw2_var += w * w * sigma2 * var_factor;
            }
            let yhat = if sw > 0.0 { swy / sw } else { 0.0 };
            out.y[j] = self.norm.output_back(j, yhat);
            out.max_activation[j] = max_w;
            let conf2 = if sw > 0.0 { sw_var / sw + sw2_var / (sw * sw) } else { 0.0 };
            out.conf[j] = conf2.max(0.0).sqrt() * self.norm.norm_out()[j];
            // Second pass: d(Σ w y_k / Σ w)/dx = Σ [w dy_k/dx + (y_k − ŷ) dw/dx] / Σ w.
            if sw > 0.0 {
                for (k, f) in model.fields.iter().enumerate() {
                    if !f.trustworthy {
                        continue;
                    }
                    let Some((w, q)) = activation(f, &out.xn, &self.params, q_lim, &mut out.z)
                    else {
                        continue;
                    };
                    let yk = model.local_value(k, &out.xn, &mut out.z);
                    model.local_gradient(k, &mut out.slope);
                    // dw/dx = dw/dq · 2 D (x − c).
                    for i in 0..n {
                        out.z[i] = out.xn[i] - f.c[i];
                    }
                    f.metric.d_times(&out.z, &mut out.dw);
                    let dwdq = self.params.kernel.dweight_dq(q, w);
                    for i in 0..n {
                        out.sum_wdy[i] += w * out.slope[i] + (yk - yhat) * dwdq * 2.0 * out.dw[i];
                    }
                }
            }
            for i in 0..n {
                let d = if sw > 0.0 { out.sum_wdy[i] / sw } else { 0.0 };
                out.jacobian[j * n + i] = d * self.norm.norm_out()[j] / self.norm.norm_in()[i];
            }
        }
        Ok(())
    }
}

/// Activation `(w, q)` of field `f` at normalised `xn` if it exceeds the cutoff; `dx` is scratch.
#[inline]
fn activation(
    f: &Field,
    xn: &[f64],
    p: &LwprParams,
    q_lim: f64,
    dx: &mut [f64],
) -> Option<(f64, f64)> {
    let q = f.metric.quad_between(xn, &f.c, q_lim, dx);
    if q >= q_lim {
        return None;
    }
    let w = p.kernel.weight(q);
    (w > p.cutoff).then_some((w, q))
}

/// A read-only view of one receptive field (normalised input units).
#[derive(Debug, Clone, Copy)]
pub struct FieldView<'a> {
    f: &'a Field,
}

impl<'a> FieldView<'a> {
    /// Centre `c`.
    pub fn center(&self) -> &'a [f64] {
        &self.f.c
    }
    /// Distance metric.
    pub fn metric(&self) -> &'a Metric {
        &self.f.metric
    }
    /// Number of projections.
    pub fn n_projections(&self) -> usize {
        self.f.n_proj()
    }
    /// Forgetting count of the samples the field has seen.
    pub fn n_data(&self) -> f64 {
        self.f.n_data
    }
    /// Forgetting sum of the field's weights.
    pub fn sum_weights(&self) -> f64 {
        self.f.w_sum
    }
    /// Whether the field takes part in predictions.
    pub fn trustworthy(&self) -> bool {
        self.f.trustworthy
    }
    /// Regression coefficients `β_r`.
    pub fn betas(&self) -> impl Iterator<Item = f64> + 'a {
        self.f.proj.iter().map(|p| p.beta)
    }
    /// Intercept `β_0` and input mean `x_0`.
    pub fn mean(&self) -> (f64, &'a [f64]) {
        (self.f.beta0, &self.f.x0)
    }
    /// Learning rates of the stored entries of `M` (layout of [`Metric::m`]).
    pub fn learning_rates(&self) -> &'a [f64] {
        &self.f.alpha
    }
    /// The field's forgetting factor λ.
    pub fn lambda(&self) -> f64 {
        self.f.lambda
    }
}

impl crate::Learner for Lwpr {
    fn n_in(&self) -> usize {
        self.params.n_in
    }
    fn n_out(&self) -> usize {
        self.params.n_out
    }
    fn learn(&mut self, x: &[f64], y: &[f64]) -> Result<()> {
        let mut yp = [0.0; 16];
        if self.params.n_out <= 16 {
            self.update(x, y, &mut yp[..self.params.n_out])
        } else {
            let mut v = vec![0.0; self.params.n_out];
            self.update(x, y, &mut v)
        }
    }
    fn predict(&self, x: &[f64], y: &mut [f64]) -> Result<()> {
        Lwpr::predict(self, x, y)
    }
    fn n_fields(&self) -> Vec<usize> {
        Lwpr::n_fields(self)
    }
    fn mean_projections(&self) -> Option<f64> {
        Some(Lwpr::mean_projections(self))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::Kernel;

    /// The cached cutoff radius follows every change of the cutoff and of the kernel.
    #[test]
    fn the_cached_q_limit_follows_the_cutoff_and_the_kernel() {
        let mut p = LwprParams::new(2, 1);
        let mut s = UpdateScratch::new(&p, 2);
        for (kernel, cutoff) in [
            (Kernel::Gaussian, 0.001),
            (Kernel::Gaussian, 0.001),
            (Kernel::Gaussian, 0.01),
            (Kernel::BiSquare, 0.01),
            (Kernel::BiSquare, 0.0),
            (Kernel::Gaussian, 0.0),
        ] {
            (p.kernel, p.cutoff) = (kernel, cutoff);
            let expected = kernel.q_limit(cutoff);
            assert_eq!(s.q_limit(&p).to_bits(), expected.to_bits(), "{kernel:?} {cutoff}");
        }
    }
}
