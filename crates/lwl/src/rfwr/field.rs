//! One receptive field: centre, metric, local linear model learned by recursive least
//! squares with forgetting (eq. 8), ridge priors (§3.1.3, appendix 8.1) and the memory
//! traces `W, E, H, R` of eq. 16.
//!
//! Layout: `x̃ = ((x - c)ᵀ, 1)ᵀ` has `n1 = n + 1` entries, the constant last. `β` and `H`
//! are `n1 × m` row-major (`β[i*m + j]`), `P` and `R` are `n1 × n1` row-major.

use crate::metric::{Metric, Penalty};
use serde::{Deserialize, Serialize};

/// State of one receptive field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Field {
    /// Centre `c` (normalised input space).
    pub c: Vec<f64>,
    /// Distance metric `D = MᵀM`.
    pub metric: Metric,
    /// Local linear model `β`, `n1 × m`.
    pub beta: Vec<f64>,
    /// Inverse weighted covariance `P`, `n1 × n1`.
    pub p: Vec<f64>,
    /// Ridge parameters `r` (one per entry of `x̃`); the prior in `P⁻¹` is `diag(r²)`.
    pub ridge: Vec<f64>,
    /// Ridge increments to `P⁻¹` not yet applied (appendix 8.1's accumulation).
    pub ridge_pending: Vec<f64>,
    /// Forgetting factor `λ` of this field.
    pub lambda: f64,
    /// Forgotten sum of activations since creation (effective number of samples).
    pub n_data: f64,
    /// Whether the traces (and metric learning) have started.
    pub traces_on: bool,
    /// Trace `W` (eq. 16).
    pub w_sum: f64,
    /// Trace `E` split by output (`E = Σ_j e_out[j]`).
    pub e_out: Vec<f64>,
    /// Trace of `w ẽᵀẽ`, the errors after the update (`ẽ = (1-h) e_cv`), kept like `E`;
    /// `e_fit / E` measures how young the field's statistics are (transient damping).
    /// Absent in files of format version 2 and earlier, which then read 0.
    #[serde(default)]
    pub e_fit: f64,
    /// Trace `H`, `n1 × m`.
    pub h: Vec<f64>,
    /// Trace `R`, `n1 × n1`.
    pub r: Vec<f64>,
    /// Learning rate of every stored entry of `M`.
    pub alpha: Vec<f64>,
    /// IDBD log learning rates (`β_ij` of eq. 25).
    pub meta_b: Vec<f64>,
    /// IDBD memory (`h_ij` of eq. 26).
    pub meta_h: Vec<f64>,
}

/// What one RLS step produced, for the gradients that follow it.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct StepInfo {
    /// `e_cvᵀ e_cv` (error before the update).
    pub e2: f64,
    /// `h = w x̃ᵀ P^{n+1} x̃`.
    pub h: f64,
}

impl Field {
    /// A fresh field at `c` with metric `metric`, `P = diag(1/r²)` and zero traces.
    pub fn new(
        c: &[f64],
        metric: Metric,
        ridge: &[f64],
        n_out: usize,
        lambda: f64,
        alpha: f64,
    ) -> Field {
        let n1 = c.len() + 1;
        let len = metric.storage_len();
        let mut p = vec![0.0; n1 * n1];
        for i in 0..n1 {
            p[i * n1 + i] = 1.0 / (ridge[i] * ridge[i]);
        }
        Field {
            c: c.to_vec(),
            metric,
            beta: vec![0.0; n1 * n_out],
            p,
            ridge: ridge.to_vec(),
            ridge_pending: vec![0.0; n1],
            lambda,
            n_data: 0.0,
            traces_on: false,
            w_sum: 0.0,
            e_out: vec![0.0; n_out],
            e_fit: 0.0,
            h: vec![0.0; n1 * n_out],
            r: vec![0.0; n1 * n1],
            alpha: vec![alpha; len],
            meta_b: vec![alpha.ln(); len],
            meta_h: vec![0.0; len],
        }
    }

    /// Resets everything but the centre, in place (no allocation), as [`Field::new`] would
    /// with metric `metric` scaled so that `M = scale · M(metric)`.
    pub fn reset(&mut self, metric: &Metric, scale: f64, ridge: &[f64], lambda: f64, alpha: f64) {
        let n1 = self.n1();
        for (v, d) in self.metric.m_mut().iter_mut().zip(metric.m()) {
            *v = scale * d;
        }
        self.metric.refresh_d();
        self.beta.fill(0.0);
        self.p.fill(0.0);
        for i in 0..n1 {
            self.p[i * n1 + i] = 1.0 / (ridge[i] * ridge[i]);
        }
        self.ridge.copy_from_slice(ridge);
        self.ridge_pending.fill(0.0);
        self.lambda = lambda;
        self.n_data = 0.0;
        self.traces_on = false;
        self.w_sum = 0.0;
        self.e_out.fill(0.0);
        self.e_fit = 0.0;
        self.h.fill(0.0);
        self.r.fill(0.0);
        self.alpha.fill(alpha);
        self.meta_b.fill(alpha.ln());
        self.meta_h.fill(0.0);
    }

    /// `n + 1`.
    #[inline]
    pub fn n1(&self) -> usize {
        self.c.len() + 1
    }

    /// Number of outputs.
    #[inline]
    pub fn n_out(&self) -> usize {
        self.e_out.len()
    }

    /// Trace `E`.
    pub fn e_sum(&self) -> f64 {
        self.e_out.iter().sum()
    }

    /// The transient damping factor `(e_fit / E)⁴ ∈ [0, 1]`: the ratio of the errors after
    /// the update to those before it, `(1-h)²` averaged over the traces, is small while
    /// the field's leverages are large (a young field fits its few samples almost exactly)
    /// and tends to 1 as it matures. 1 while `E` is zero or not finite.
    pub fn transient(&self) -> f64 {
        let e = self.e_sum();
        if e > 0.0 && e.is_finite() { (self.e_fit / e).powi(4).clamp(0.0, 1.0) } else { 1.0 }
    }

    /// Bias-adjusted weighted mean squared error (eq. 19); `None` before the traces start.
    pub fn wmse(&self, penalty: Penalty) -> Option<f64> {
        (self.traces_on && self.w_sum > 0.0)
            .then(|| self.e_sum() / self.w_sum - penalty.value(&self.metric))
    }

    /// Writes `x̃ = ((x - c)ᵀ, 1)ᵀ` into `xt`.
    #[inline]
    pub fn tilde(&self, x: &[f64], xt: &mut [f64]) {
        for ((t, a), c) in xt.iter_mut().zip(x).zip(&self.c) {
            *t = a - c;
        }
        xt[self.c.len()] = 1.0;
    }

    /// Local prediction `ŷ_j = Σ_i x̃_i β_ij` written into `out`.
    #[inline]
    pub fn local_prediction(&self, xt: &[f64], out: &mut [f64]) {
        let m = self.n_out();
        out.fill(0.0);
        for (i, xi) in xt.iter().enumerate() {
            let row = &self.beta[i * m..(i + 1) * m];
            for (o, b) in out.iter_mut().zip(row) {
                *o += xi * b;
            }
        }
    }

    /// One recursive-least-squares step with forgetting (eq. 8):
    /// `P ← (P - P x̃ x̃ᵀ P / (λ/w + x̃ᵀ P x̃)) / λ`, `β ← β + w P x̃ e_cvᵀ`.
    ///
    /// Writes `e_cv = y - βᵀx̃` (before the step) into `e_cv` and `u = P^{n+1} x̃` into `u`;
    /// uses `px` as scratch. Returns `None` (and changes nothing) if a denominator is not
    /// finite and positive. The form `λ + w x̃ᵀPx̃` avoids dividing by `w`.
    pub(crate) fn rls(
        &mut self,
        xt: &[f64],
        y: &[f64],
        w: f64,
        lambda: f64,
        e_cv: &mut [f64],
        px: &mut [f64],
        u: &mut [f64],
    ) -> Option<StepInfo> {
        let n1 = self.n1();
        let m = self.n_out();
        for a in 0..n1 {
            let row = &self.p[a * n1..(a + 1) * n1];
            px[a] = row.iter().zip(xt).map(|(p, x)| p * x).sum();
        }
        let s0: f64 = px.iter().zip(xt).map(|(p, x)| p * x).sum();
        let denom = lambda + w * s0;
        if !(denom.is_finite() && denom > 0.0 && s0 >= 0.0) {
            return None;
        }
        self.local_prediction(xt, e_cv);
        for (e, t) in e_cv.iter_mut().zip(y) {
            *e = t - *e;
        }
        let e2: f64 = e_cv.iter().map(|e| e * e).sum();
        if !e2.is_finite() {
            return None;
        }
        let k = w / denom;
        let inv_l = 1.0 / lambda;
        // Row-wise over the whole matrix (vectorises); `px[a] * px[b]` is commutative
        // bit for bit, so `P` stays exactly symmetric.
        for (row, pa) in self.p.chunks_exact_mut(n1).zip(px.iter()) {
            for (v, pb) in row.iter_mut().zip(px.iter()) {
                *v = (*v - k * (pa * pb)) * inv_l;
            }
        }
        for (ui, pi) in u.iter_mut().zip(px.iter()) {
            *ui = pi / denom;
        }
        for a in 0..n1 {
            let wu = w * u[a];
            for j in 0..m {
                self.beta[a * m + j] += wu * e_cv[j];
            }
        }
        Some(StepInfo { e2, h: w * s0 / denom })
    }

    /// Adds `delta` to the diagonal entry `i` of `P⁻¹` (a fake data point `x = e_i`, `y = 0`
    /// with weight `delta`, no forgetting), keeping `β` the regression solution. A negative
    /// `delta` removes prior; it is skipped when it would leave `P⁻¹` indefinite.
    pub(crate) fn add_ridge_point(&mut self, i: usize, delta: f64, px: &mut [f64]) -> bool {
        let n1 = self.n1();
        let m = self.n_out();
        let pii = self.p[i * n1 + i];
        let denom = 1.0 + delta * pii;
        if !(denom.is_finite() && denom > 1e-6) {
            return false;
        }
        for a in 0..n1 {
            px[a] = self.p[a * n1 + i];
        }
        let k = delta / denom;
        for (row, pa) in self.p.chunks_exact_mut(n1).zip(px.iter()) {
            for (v, pb) in row.iter_mut().zip(px.iter()) {
                *v -= k * (pa * pb);
            }
        }
        // e = 0 - β_i (row i), β += delta · P^{new} e_i eᵀ = delta · px/denom · eᵀ.
        for j in 0..m {
            let e = -self.beta[i * m + j];
            for a in 0..n1 {
                self.beta[a * m + j] += k * px[a] * e;
            }
        }
        true
    }

    /// The traces of eq. 16 after an RLS step: `W ← λW + w`, `E ← λE + w e_cvᵀe_cv`, and
    /// beside them `e_fit ← λ e_fit + w (1-h)² e_cvᵀe_cv`.
    pub(crate) fn update_w_e(&mut self, w: f64, lambda: f64, e_cv: &[f64], info: StepInfo) {
        self.w_sum = lambda * self.w_sum + w;
        for (e, v) in self.e_out.iter_mut().zip(e_cv) {
            *e = lambda * *e + w * v * v;
        }
        let keep = 1.0 - info.h;
        self.e_fit = lambda * self.e_fit + w * keep * keep * info.e2;
    }

    /// The traces of eq. 16: `H ← λH + w x̃ e_cvᵀ/(1-h)`, `R ← λR + w² e_cvᵀe_cv x̃x̃ᵀ/(1-h)`.
    pub(crate) fn update_h_r(
        &mut self,
        w: f64,
        lambda: f64,
        xt: &[f64],
        e_cv: &[f64],
        info: StepInfo,
    ) {
        let n1 = self.n1();
        let m = self.n_out();
        let inv = 1.0 / (1.0 - info.h);
        for a in 0..n1 {
            let s = w * xt[a] * inv;
            for j in 0..m {
                let v = &mut self.h[a * m + j];
                *v = lambda * *v + s * e_cv[j];
            }
        }
        let s = w * w * info.e2 * inv;
        for a in 0..n1 {
            for b in a..n1 {
                let v = lambda * self.r[a * n1 + b] + s * xt[a] * xt[b];
                self.r[a * n1 + b] = v;
                self.r[b * n1 + a] = v;
            }
        }
    }

    /// `uᵀ H ẽ` (the `(P x̃ ẽᵀ) ⊗ H` of eq. 17) and `uᵀ R u` (the `(P x̃ x̃ᵀ P) ⊗ R`).
    #[inline]
    pub(crate) fn trace_products(&self, u: &[f64], resid: &[f64]) -> (f64, f64) {
        let n1 = self.n1();
        let m = self.n_out();
        let mut a = 0.0;
        for i in 0..n1 {
            let row = &self.h[i * m..(i + 1) * m];
            a += u[i] * row.iter().zip(resid).map(|(h, e)| h * e).sum::<f64>();
        }
        let mut b = 0.0;
        for i in 0..n1 {
            let row = &self.r[i * n1..(i + 1) * n1];
            b += u[i] * row.iter().zip(u).map(|(r, v)| r * v).sum::<f64>();
        }
        (a, b)
    }

    /// Whether every learned number is finite.
    pub fn is_finite(&self) -> bool {
        self.beta.iter().chain(&self.p).chain(self.metric.m()).all(|v| v.is_finite())
    }
}
