//! Learning the receptive field's shape `M` and its ridge parameters `r` from the
//! stochastic gradient of the penalised leave-one-out cost (eqs. 12-17, 18, 21-27).
//!
//! # The derivatives used
//!
//! After the RLS step of a sample with activation `w`, let `u = P^{n+1} x̃`,
//! `ẽ = y - x̃ᵀβ^{n+1} = (1-h) e_cv`, `a = uᵀ Hⁿ ẽ`, `b = uᵀ Rⁿ u`, `t = x̃ᵀu`, and `W, E` the
//! updated traces. Eq. 17 gives
//!
//! `g(w) = Σ_i ∂J1,i/∂w ≈ -E/W² + (e_cvᵀe_cv - 2a - 2b)/W`,
//! `∂J/∂M = ∂w/∂M · g + (w/W) γ ∂ΣD²/∂M`.
//!
//! For IDBD (eq. 26) we need `∂²J/∂M_kl²`. We differentiate the expression above exactly,
//! holding the old traces `Hⁿ, Rⁿ, λEⁿ, λWⁿ` fixed: with `du/dw = -t u`, `dẽ/dw = -t ẽ`
//! (Sherman-Morrison), `da/dw = -2ta`, `db/dw = -2tb`, so
//!
//! `g'(w) = -e_cvᵀe_cv/W² + 2E/W³ - (e_cvᵀe_cv - 2a - 2b)/W² + 4t(a + b)/W`,
//! `∂²J/∂M² = ∂²w/∂M² g + (∂w/∂M)² g' + γ ∂w/∂M (W-w)/W² ∂ΣD²/∂M + (w/W) γ ∂²ΣD²/∂M²`.
//!
//! The printed eq. 27 lists a different set of terms for `g'` (it counts the `H` term of
//! `-g/W` twice, drops the `R` terms, and adds `2ẽᵀẽh/(wW)`) and omits the third term
//! (the `w`-dependence of the penalty's weight `w/W`); ours is the exact derivative of what
//! eq. 17 computes and is pinned by a finite-difference test. `∂²w/∂M_kl²` is
//! `K''(q)(∂q/∂M_kl)² + K'(q)·2(x_l - c_l)²`, which for the Gaussian is eq. 27's
//! `(∂w/∂M)²/w - w(x_l - c_l)²`.
//!
//! The ridge gradient (eq. 21) treats `r_i` as a fake point `x = e_i`, `y = 0` of weight
//! `r_i²`: `∂J/∂r_i = (2r_i/W)(2 P_iᵀ H β_iᵀ - 2 P_iᵀ R P_i)` with `P_i` the `i`-th column of
//! `P^{n+1}`, `β_i` the `i`-th row of `β^{n+1}`, and the updated traces. The batch version
//! of both gradients is in [`super::batch`] and checked against finite differences there.

use super::field::{Field, StepInfo};
use crate::kernel::Kernel;
use crate::metric::Penalty;

/// Scratch for the gradient of one field (lengths: `n`, `n`, and the metric's storage).
#[derive(Debug, Clone, Default)]
pub(crate) struct GradScratch {
    pub mdx: Vec<f64>,
    pub dq: Vec<f64>,
    pub pen: Vec<f64>,
    pub pen2: Vec<f64>,
    pub grad: Vec<f64>,
    pub grad2: Vec<f64>,
}

impl GradScratch {
    pub fn new(n: usize, len: usize) -> Self {
        GradScratch {
            mdx: vec![0.0; n],
            dq: vec![0.0; len],
            pen: vec![0.0; len],
            pen2: vec![0.0; len],
            grad: vec![0.0; len],
            grad2: vec![0.0; len],
        }
    }
}

/// Inputs of the metric gradient of one sample, after the RLS step and the `W, E` update
/// but before the `H, R` update.
pub(crate) struct Sample<'a> {
    pub dx: &'a [f64],
    pub q: f64,
    pub w: f64,
    pub u: &'a [f64],
    pub resid: &'a [f64],
    pub info: StepInfo,
}

/// `g(w)` and `g'(w)` of the module docs.
pub(crate) fn weight_sensitivity(field: &Field, s: &Sample<'_>) -> (f64, f64) {
    let w_sum = field.w_sum;
    let e_sum = field.e_sum();
    let (a, b) = field.trace_products(s.u, s.resid);
    let inner = s.info.e2 - 2.0 * a - 2.0 * b;
    let g = -e_sum / (w_sum * w_sum) + inner / w_sum;
    let t = s.info.h / s.w;
    let w2 = w_sum * w_sum;
    let g1 = -s.info.e2 / w2 + 2.0 * e_sum / (w2 * w_sum) - inner / w2 + 4.0 * t * (a + b) / w_sum;
    (g, g1)
}

/// Fills `gs.grad` with `∂J/∂M` and, if `second`, `gs.grad2` with `∂²J/∂M_kl²`.
pub(crate) fn metric_gradient(
    field: &Field,
    kernel: Kernel,
    pen: Penalty,
    s: &Sample<'_>,
    second: bool,
    gs: &mut GradScratch,
) {
    let metric = &field.metric;
    let (g, g1) = weight_sensitivity(field, s);
    let k1 = kernel.dweight_dq(s.q, s.w);
    let k2 = kernel.d2weight_dq2(s.q, s.w);
    metric.m_times(s.dx, &mut gs.mdx);
    metric.dq_dm(s.dx, &gs.mdx, &mut gs.dq);
    pen.dp_dm(metric, &mut gs.pen);
    if second {
        pen.d2p_dm2(metric, &mut gs.pen2);
    }
    let penalty = pen.gamma;
    let w_sum = field.w_sum;
    let share = s.w / w_sum;
    let pen_dw = penalty * (w_sum - s.w) / (w_sum * w_sum);
    for_learned(metric.n(), metric.is_diagonal(), |idx, l| {
        let dw = k1 * gs.dq[idx];
        gs.grad[idx] = dw * g + share * penalty * gs.pen[idx];
        if second {
            let d2w = k2 * gs.dq[idx] * gs.dq[idx] + k1 * 2.0 * s.dx[l] * s.dx[l];
            gs.grad2[idx] =
                d2w * g + dw * dw * g1 + pen_dw * dw * gs.pen[idx] + share * penalty * gs.pen2[idx];
        }
    });
}

/// Calls `f(idx, l)` for every learned entry `M_kl` (stored at `idx`) of an `n`-input metric,
/// without the integer divisions of `Metric::index_kl`: the diagonal, or the upper triangle `l ≥ k`. The
/// other entries of the gradient buffers are never written and stay zero.
#[inline]
fn for_learned(n: usize, diagonal: bool, mut f: impl FnMut(usize, usize)) {
    if diagonal {
        for i in 0..n {
            f(i, i);
        }
    } else {
        for k in 0..n {
            for l in k..n {
                f(k * n + l, l);
            }
        }
    }
}

/// Applies one step to `M`: plain gradient descent (eq. 13) or IDBD (eqs. 25-26), on the
/// derivatives scaled by `damping` (the transient damping factor, 1 without it: the step
/// is taken on `damping · J`, so IDBD sees `damping` times both derivatives).
///
/// Safeguard (from the LWPR reference behaviour; the paper has none): an element whose
/// step would exceed `0.1·max|M|` is not moved and its learning rate is halved. IDBD's
/// change of a log learning rate is clipped to ±0.1 per step.
pub(crate) fn step_metric(field: &mut Field, gs: &GradScratch, meta: Option<f64>, damping: f64) {
    let limit = 0.1 * field.metric.max_abs_m();
    let Field { metric, alpha, meta_b, meta_h, .. } = field;
    let (n, diagonal) = (metric.n(), metric.is_diagonal());
    let m = metric.m_mut();
    for_learned(n, diagonal, |idx, _| {
        let g = damping * gs.grad[idx];
        if !g.is_finite() {
            return;
        }
        match meta {
            None => {
                let step = alpha[idx] * g;
                if step.abs() > limit {
                    alpha[idx] *= 0.5;
                } else {
                    m[idx] -= step;
                }
            }
            Some(theta) => {
                let db = (-theta * g * meta_h[idx]).clamp(-0.1, 0.1);
                meta_b[idx] += db;
                let a = meta_b[idx].exp();
                let mut step = a * g;
                if step.abs() > limit {
                    meta_b[idx] -= std::f64::consts::LN_2;
                    step = 0.0;
                }
                alpha[idx] = a;
                m[idx] -= step;
                let g2 = damping * gs.grad2[idx];
                let g2 = if g2.is_finite() { g2 } else { 0.0 };
                let keep = (1.0 - a * g2).max(0.0);
                meta_h[idx] = meta_h[idx] * keep - step;
            }
        }
    });
    field.metric.refresh_d();
}

/// `∂J/∂r_i` of eq. 21 (see the module docs), using the field's current `P`, `β`, `H`, `R`.
pub(crate) fn ridge_gradient(field: &Field, i: usize) -> f64 {
    let n1 = field.n1();
    let m = field.n_out();
    let p = &field.p;
    let mut hb = 0.0;
    for a in 0..n1 {
        let pai = p[a * n1 + i];
        let mut s = 0.0;
        for j in 0..m {
            s += field.h[a * m + j] * field.beta[i * m + j];
        }
        hb += pai * s;
    }
    let mut rr = 0.0;
    for a in 0..n1 {
        let pai = p[a * n1 + i];
        let row = &field.r[a * n1..(a + 1) * n1];
        let mut s = 0.0;
        for b in 0..n1 {
            s += row[b] * p[b * n1 + i];
        }
        rr += pai * s;
    }
    2.0 * field.ridge[i] * (2.0 * hb - 2.0 * rr) / field.w_sum
}
