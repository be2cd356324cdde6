//! LWPR distance-metric learning: the stochastic leave-one-out gradient of Humanoids
//! Table 3 (with the `T` and `C` memory terms of the projection directions), the penalty
//! `γ/n Σ D_ij²`, optional IDBD learning rates (Constructive paper appendix 8.2), and the
//! safeguards that keep a young or unlucky field from being destroyed by one step.

use super::field::{Dim, Field, Trace, dot};
use super::params::LwprParams;
use crate::kernel::Kernel;
use serde::{Deserialize, Serialize};

pub(crate) mod lane_update;
mod lanes;

/// Scratch buffers of the metric update, sized once per model.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub(crate) struct MetricScratch {
    mdx: Vec<f64>,
    dq: Vec<f64>,
    pen: Vec<f64>,
    a: Vec<f64>,
    /// The diagonal of `D`, contiguous.
    d_ll: Vec<f64>,
    /// Per-column factors of the vector kernels' gradients (`lanes`).
    dx2: Vec<f64>,
    dxx: Vec<f64>,
}

impl MetricScratch {
    pub fn new(n: usize, storage: usize) -> Self {
        MetricScratch {
            mdx: vec![0.0; n],
            dq: vec![0.0; storage],
            pen: vec![0.0; storage],
            a: vec![0.0; n],
            d_ll: vec![0.0; n],
            dx2: vec![0.0; n],
            dxx: vec![0.0; n],
        }
    }
}

/// Fraction of a projection's memory window `1/(1 − λ)` it must have seen before its
/// leave-one-out statistics (and so the metric gradient) start — the reference library's
/// rule; at the default `init_lambda = 0.999` that is 100 samples.
const LOO_START_FRACTION: f64 = 0.1;

/// Largest share of the weight a projection's leave-one-out statistics have not counted
/// (its first samples), relative to the weight they have counted, that enters the `W` of
/// its cost `J = E/W` with the bounded rules: `W = stat_w + min(W^(n+1) − stat_w, 0.3·stat_w)`. The
/// uncapped `W^(n+1)` (the reference rules) is the narrowing pressure that frees a field
/// created wider than the data (see `Field::loo_statistics`); uncapped it also never fades
/// for a field that receives little weight after its creation — in 21-D arm7 a young
/// field has seen `W^(n+1) ≈ 3` of which the statistics counted 1 after 140 updates, a
/// 67 % bias — and arm7 fields narrow without end (2,000-2,300 fields per torque, nMSE
/// 2.0 after 1 epoch, with only this component of the reference rules). Capped at 30 % the
/// bias is the reference's while the field is young on dense data (the global cross10d
/// field, seed 2: 9 counted of 17 at its first metric update, 73 of 81 a hundred updates
/// later) and at most 30 % elsewhere. Measured with the other bounded rules: arm7 21-D
/// (seed 1, 1 epoch) nMSE 0.149 at cap 0.3, 0.180 at 0.5, 0.161 at 0.15; cross10d with the
/// reference's settings (seeds 1-3) 0.0050 0.0085 0.0069 at 0.3, 0.0060 0.010 0.012 at 0.15,
/// and at 0.15 cross20d seed 2 keeps one global field (nMSE 1.0).
const MAX_UNCOUNTED_WEIGHT: f64 = 0.3;

/// Which rule set the metric steps follow (the `steps` parameter, [`LwprParams::steps`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Steps {
    /// `guarded`: any step larger than `0.1·max|M|` (diagonal entries: 30 % of themselves)
    /// is refused and halves the learning rate, `J = E/stat_w`, statistics from `n_in`
    /// samples. Fewer fields and better on robot data in temporal order; a field created
    /// wider than the data may stay so.
    Guarded,
    /// `bounded`: narrowing steps bounded at 30 % growth, the uncounted weight in `W`
    /// capped at 30 %. Better on shuffled data.
    Bounded,
    /// `reference` (the default): the reference library's rules, unbounded.
    Reference,
}

impl Steps {
    /// The rule set of `p`.
    pub fn of(p: &LwprParams) -> Steps {
        if p.reference_steps {
            Steps::Reference
        } else if p.bounded_steps {
            Steps::Bounded
        } else {
            Steps::Guarded
        }
    }

    /// The name the `steps` key takes.
    pub fn name(self) -> &'static str {
        match self {
            Steps::Guarded => "guarded",
            Steps::Bounded => "bounded",
            Steps::Reference => "reference",
        }
    }

    /// The rule set named `s` (`reference`, `guarded` or `bounded`).
    pub fn parse(s: &str) -> Option<Steps> {
        [Steps::Reference, Steps::Guarded, Steps::Bounded].into_iter().find(|r| r.name() == s)
    }

    /// Largest change of an IDBD log learning rate `ln α` in one update: ±0.1 with the
    /// reference rules (the reference library's limit), ±20 otherwise (the width of the
    /// clamp `[−10, 10]` on `ln α`, i.e. no limit per step; bit for bit the rule of earlier
    /// builds). Without the per-step limit one update may raise `α` by any factor up to
    /// `e^20`; with the reference's settings on cross20d (`meta_rate = 250`) that made the
    /// learning rates of a full metric jump, and the fields along the narrow ridge of the
    /// cross (`exp(−50 x2²)`) stayed too wide on seeds 1 and 3 (nMSE 0.0074 and 0.0081;
    /// 0.0059 and 0.0068 with both reference rules, see [`Steps::prune_first`]).
    pub(crate) fn max_log_rate_step(self) -> f64 {
        if self == Steps::Reference { REFERENCE_MAX_LOG_RATE_STEP } else { 2.0 * LOG_ALPHA_MAX }
    }

    /// Of two fields both activated above `w_prune`, whether the one with metric `a` (rather
    /// than `b`) is the smaller one, which is pruned. Both rules mean "the narrower field":
    /// with the guarded and bounded rules the larger `det D` (the RFWR paper's volume; exact
    /// and cheap, `M` is triangular); with the reference rules the larger `trace D`, the
    /// reference library's quantity (the version of it read for docs/lwpr-rules.md removes
    /// the field with the smaller trace: D13 there). They differ when inputs are irrelevant or span a subspace: `det D` of a
    /// 20-input field is a product over all 20 directions, most of which (cross20d: 8 null
    /// directions of the rotated plane and 10 noise inputs) carry no data, while
    /// `trace D` is dominated by the narrowest directions. On cross20d with the
    /// reference's settings, seeds 1-5: nMSE 0.0074 0.0057 0.0064 0.0061 0.0062 with the
    /// trace alone, 0.0077 0.0052 0.0076 0.0076 0.0089 with the ±0.1 rate limit alone,
    /// 0.0059 0.0048 0.0068 0.0060 0.0064 with both (0.0074 0.0055 0.0081 0.0065 0.0068
    /// with neither).
    pub(crate) fn prune_first(self, a: &crate::metric::Metric, b: &crate::metric::Metric) -> bool {
        if self == Steps::Reference {
            let trace = |m: &crate::metric::Metric| (0..m.n()).map(|i| m.d_at(i, i)).sum::<f64>();
            trace(a) >= trace(b)
        } else {
            a.log_det() >= b.log_det()
        }
    }
}

/// [`Steps::max_log_rate_step`] of the reference rules.
const REFERENCE_MAX_LOG_RATE_STEP: f64 = 0.1;

/// Effective samples a projection must have seen, at forgetting factor `lambda`, before its
/// leave-one-out statistics start: `0.1/(1 − λ)`, at least `n_in`. Without forgetting
/// (`λ = 1`) there is no memory window (the reference's rule would never start): `n_in`,
/// and then the summed stochastic gradient converges to the batch gradient
/// (`tests/lwpr_metric_gradient.rs`), the young-field transient of `loo_statistics` being
/// negligible.
#[inline]
pub(crate) fn loo_start(lambda: f64, n_in: usize) -> f64 {
    let n = n_in as f64;
    if lambda < 1.0 { (LOO_START_FRACTION / (1.0 - lambda)).max(n) } else { n }
}

/// Leverage above which a sample's leave-one-out residual is not trusted (the denominator
/// `1 − w h` would blow it up); such a sample updates no statistics of that projection.
const MAX_LEVERAGE: f64 = 0.99;
/// Bounds of the IDBD log learning rates.
const LOG_ALPHA_MIN: f64 = -10.0;
/// Largest relative decrease of a diagonal entry of a *diagonal* `M` in one step.
const MAX_RELATIVE_DIAGONAL_STEP: f64 = 0.3;
/// Largest relative growth of `|M_kl|` (a narrowing) in one step with the bounded rules, unless the
/// step is within `0.1·max|M|` (see [`StepRule::growth_limit`]).
const MAX_RELATIVE_GROWTH: f64 = 0.3;
const LOG_ALPHA_MAX: f64 = 10.0;

/// `Σ_i ∂J_1,r/∂w` and (for IDBD) `Σ_i ∂²J_1,r/∂w²` summed over the projections.
struct CostDerivatives {
    dj_dw: f64,
    d2j_dw2: f64,
    active: bool,
}

/// `∂J_1,r/∂û`, the gradient of a projection's leave-one-out cost
/// `J = (1/W) Σ_i w_i e_cv,i²` with respect to its (unit) direction `û`, written to `out`.
///
/// With `s_i = ûᵀz_i`, `P = 1/SS`, `β = SR/SS` and `e_cv,i = (res_i − β s_i)/(1 − w_i P s_i²)`:
/// `∂J/∂û = (1/W) [2T − 4 R P² C − 2 H P (u − 2βC)]`, where `T`, `R`, `C`, `H` are the memory
/// terms of Table 3 and `u = Σ w z res`. The first two terms are the paper's `[T − 2RPC]`
/// up to the factor 2 and the square on `P` that the units require (`RPC` alone has units
/// of `SS` times those of `T`); the third is the path through `β`, which the paper drops
/// because `H ≈ 0` near the least-squares solution and which costs nothing to keep.
pub(crate) fn cost_gradient_wrt_direction(
    pj: &super::field::Projection,
    p_inv: f64,
    big_w: f64,
    out: &mut [f64],
) {
    let n = out.len();
    for i in 0..n {
        out[i] = (2.0 * pj.t[i]
            - 4.0 * pj.r * p_inv * p_inv * pj.c[i]
            - 2.0 * pj.h * p_inv * (pj.u[i] - 2.0 * pj.beta * pj.c[i]))
            / big_w;
    }
}

impl Field {
    /// Updates the leave-one-out statistics of every projection (Table 3) and returns the
    /// derivatives of the cost with respect to the weight of the current sample.
    ///
    /// `E`, `H`, `R` accumulate from [`loo_start`] on (`0.1/(1 − λ)` samples, the reference
    /// library's rule). With the reference rules `W` is Table 3's `W^(n+1)`,
    /// the symbol of Table 2: the field's forgetting sum of *all* weights since its creation
    /// (`Field::w_sum`) — the reference library's combination. With the bounded rules `W` is the weight
    /// the statistics counted (`stat_w`) plus at most [`MAX_UNCOUNTED_WEIGHT`]` · stat_w` of
    /// the rest of `W^(n+1)`: the same pressure while it is small, bounded where it would
    /// not fade (arm7). Either way `J = E/W` counts (some of) the first samples of a field
    /// with zero error, a transient that leans
    /// `∂J/∂w = (e_cv² − …)/W − E/W²` towards narrowing while the field is young and fades as
    /// forgetting discounts those samples. That transient is what moves a field created much
    /// wider than the data off the plateau where its leave-one-out cost hardly depends on its
    /// size: on cross10d with `init_d = 0.25` the batch cost of the one global field is within
    /// 1 % for `D` from `0.1 I` to `I` and *falls* slightly as the field widens for most
    /// centres, so with `W = stat_w` (the mean error of the samples counted, no pressure) the
    /// gradient kept one global field on 2 seeds in 3 (nMSE 1.0). Uncapped, the same
    /// pressure makes fields narrow without bound on other data (arm7: thousands of fields).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)] // the dimension besides the update's inputs
    fn loo_statistics<D: Dim>(
        &mut self,
        d: D,
        w: f64,
        trace: &Trace,
        direction_terms: bool,
        meta: bool,
        steps: Steps,
        a: &mut [f64],
    ) -> CostDerivatives {
        let n = d.n();
        let lam = self.lambda;
        let n_proj = self.proj.len();
        // Bounded and reference rules: from 0.1/(1 − λ) samples (from `n_in`, the bounded
        // rules reach 0.48 instead of 0.34 on arm7 21-D in temporal order, 5 epochs, seed 1,
        // with 930-2,960 fields per torque).
        let start = if steps == Steps::Guarded { n as f64 } else { loo_start(lam, n) };
        let field_w = self.w_sum;
        let mut out = CostDerivatives { dj_dw: 0.0, d2j_dw2: 0.0, active: false };
        for r in 0..n_proj {
            let pj = &mut self.proj[r];
            let s = trace.s[r];
            let res_r = trace.res[r];
            let e = trace.res[r + 1];
            let p_inv = 1.0 / pj.ss;
            let h = p_inv * s * s;
            let lev = w * h;
            if pj.n_data <= start || lev >= MAX_LEVERAGE {
                continue;
            }
            let one_minus = 1.0 - lev;
            let e_cv = e / one_minus;
            let (h_old, r_old) = (pj.h, pj.r);
            pj.stat_w = lam * pj.stat_w + w;
            pj.e = (w * e_cv).mul_add(e_cv, lam * pj.e);
            pj.h = lam * pj.h + w * e_cv * s / one_minus;
            pj.r = lam * pj.r + w * w * s * s * e_cv * e_cv / one_minus;
            // The input residuals are recorded only for the direction terms.
            let z = if direction_terms { &trace.z[r * n..(r + 1) * n] } else { &[] };
            if direction_terms {
                // T and C only serve the direction terms: O(n) per projection saved otherwise.
                let (t, c) = (&mut pj.t[..n], &mut pj.c[..n]);
                let t_coef = w * (2.0 * w * e_cv * e_cv * s * p_inv - e_cv * pj.beta) / one_minus;
                for i in 0..n {
                    t[i] = lam * t[i] + t_coef * z[i];
                    c[i] = lam * c[i] + w * s * z[i];
                }
            }
            if r + 1 == n_proj {
                self.sum_e2 = (w * e).mul_add(e, lam * self.sum_e2);
                self.sum_e_cv2 = (w * e_cv).mul_add(e_cv, lam * self.sum_e_cv2);
            }
            let big_w = match steps {
                Steps::Reference => field_w,
                Steps::Bounded => {
                    pj.stat_w + (field_w - pj.stat_w).clamp(0.0, MAX_UNCOUNTED_WEIGHT * pj.stat_w)
                }
                Steps::Guarded => pj.stat_w,
            };
            let ps = p_inv * s;
            let inv_w = 1.0 / big_w;
            let mut dj =
                inv_w * (e_cv * e_cv - 2.0 * ps * e * h_old - 2.0 * ps * ps * r_old - pj.e * inv_w);
            // Dependence of the projection direction û on w: du/dw = z res_r and
            // dû/du = (I − ûûᵀ)/‖u‖ (Table 3's last term; see `cost_gradient_wrt_direction`).
            if direction_terms && pj.u_norm > 0.0 {
                let inv = 1.0 / pj.u_norm;
                cost_gradient_wrt_direction(pj, p_inv, big_w, a);
                let uz = dot(&pj.u, z) * inv;
                let mut av = 0.0;
                for i in 0..n {
                    av += a[i] * (z[i] - pj.u[i] * inv * uz);
                }
                dj += av * res_r * inv;
            }
            out.dj_dw += dj;
            if meta {
                // Second derivative: the scalar (per-projection) form of Constructive eq. 27.
                out.d2j_dw2 += -e_cv * e_cv * inv_w * inv_w
                    - 2.0 * inv_w * ((-inv_w - 2.0 * p_inv * s * s) * ps * e * h_old)
                    + 2.0 * inv_w * e * e * h
                    - inv_w * inv_w * (e_cv * e_cv - 2.0 * ps * e * h_old)
                    + 2.0 * pj.e * inv_w * inv_w * inv_w;
            }
            out.active = true;
        }
        out
    }

    /// Leave-one-out statistics and, if enabled and the field is old enough, one gradient
    /// step on `M`. `dx = x − c` and `q = dxᵀ D dx` for the current sample.
    ///
    /// The caller passes the dimension fixed at compile time for 1-4 inputs (`with_dim!`):
    /// with a diagonal metric and two projections (cross2d) the whole update is a few
    /// hundred scalar operations, and a loop of run-time length 2 costs as much in counters,
    /// checks and spills as the arithmetic it runs.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)] // the dimension besides the update's inputs
    pub(crate) fn update_metric_in<D: Dim>(
        &mut self,
        d: D,
        w: f64,
        q: f64,
        dx: &[f64],
        p: &LwprParams,
        trace: &Trace,
        buf: &mut MetricScratch,
    ) {
        let n = d.n();
        let steps = Steps::of(p);
        let deriv = self.loo_statistics(d, w, trace, p.direction_terms, p.meta, steps, &mut buf.a);
        if !p.update_d
            || !deriv.active
            || self.n_data <= 2.0 * n as f64
            || self.proj[0].stat_w <= 0.0
        {
            return;
        }
        // While the field is young its leave-one-out errors are far larger than its fitting
        // errors; scaling the step by (fit/cv)^4 lets the statistics settle first.
        let transient = (self.sum_e2 / (self.sum_e_cv2 + 1e-10)).powi(4).min(1.0);
        let kernel: Kernel = p.kernel;
        let dw_dq = kernel.dweight_dq(q, w);
        let d2w_dq2 = kernel.d2weight_dq2(q, w);
        // Bounded and reference rules: Table 3's W^(n+1) in the penalty's weight `w/W`, as the
        // reference (with the statistics' `stat_w` here the bounded rules reach 0.53 instead
        // of 0.34 on arm7 21-D in temporal order, 5 epochs, seed 1).
        let big_w = if steps == Steps::Guarded { self.proj[0].stat_w } else { self.w_sum };
        let pen_scale = w / big_w * p.penalty / n as f64;
        let diagonal = self.metric.is_diagonal();
        let max_step =
            0.1 * if diagonal { max_abs(&self.metric.m()[..n]) } else { self.metric.max_abs_m() };
        let rule = StepRule {
            meta: p.meta,
            meta_rate: p.meta_rate,
            max_step,
            max_growth: if steps == Steps::Reference { f64::INFINITY } else { MAX_RELATIVE_GROWTH },
            symmetric: steps == Steps::Guarded,
            max_log_step: steps.max_log_rate_step(),
        };
        if diagonal {
            // Fused O(n) pass: ∂q/∂M_ii = 2 M_ii dx_i², ∂ΣD²/∂M_ii = 4 M_ii³, ∂²ΣD²/∂M_ii² = 12 M_ii²,
            // then `D_ii = M_ii²` (what `Metric::refresh_d` computes).
            let (m, d_ii) = self.metric.diagonal_mut();
            let (m, d_ii, dx) = (&mut m[..n], &mut d_ii[..n], &dx[..n]);
            let (alpha, meta_h) = (&mut self.alpha[..n], &mut self.meta_h[..]);
            for i in 0..n {
                let mi = m[i];
                let dq = 2.0 * mi * dx[i] * dx[i];
                let dw = dw_dq * dq;
                let g = transient * deriv.dj_dw.mul_add(dw, pen_scale * 4.0 * mi * mi * mi);
                let g2 = if rule.meta {
                    let d2w = d2w_dq2 * dq * dq + dw_dq * 2.0 * dx[i] * dx[i];
                    transient
                        * (deriv.dj_dw * d2w + deriv.d2j_dw2 * dw * dw + pen_scale * 12.0 * mi * mi)
                } else {
                    0.0
                };
                let h = if rule.meta { Some(&mut meta_h[i]) } else { None };
                m[i] -= rule.step(g, g2, rule.diagonal_limit(mi), mi, &mut alpha[i], h);
                d_ii[i] = m[i] * m[i];
            }
        } else {
            // Full metric, learned entries k ≤ l: ∂q/∂M_kl = 2 dx_l (M dx)_k,
            // ∂ΣD²/∂M_kl = 4 (M D)_kl = 4 m_k·d_l (rows of M and of the symmetric D, from
            // column k on), ∂²ΣD²/∂M_kl² = 4 (D_ll + ‖m_k‖² + M_kl²); D is the value before
            // this step.
            if pen_scale != 0.0 {
                self.metric.md_upper(&mut buf.pen);
            } else {
                buf.pen.iter_mut().for_each(|v| *v = 0.0);
            }
            let terms = GradientTerms {
                transient,
                dj_dw: deriv.dj_dw,
                d2j_dw2: deriv.d2j_dw2,
                dw_dq,
                d2w_dq2,
                pen_scale,
            };
            if rule.meta {
                // `M dx` as well (in the vector kernels' own way, to the same bits).
                lanes::full_steps_meta(self, dx, &terms, &rule, buf);
            } else {
                self.metric.m_times(dx, &mut buf.mdx);
                full_steps::<false>(self, dx, &terms, &rule, buf);
                apply_steps(self, &buf.dq);
            }
            self.metric.refresh_d();
        }
    }
}

/// Largest `|v_i|`, NaN entries skipped, 0 if there is no other: [`Metric::max_abs_m`] for a
/// slice whose length the caller may know at compile time (a maximum is exact, so the order
/// of the comparisons does not matter).
///
/// [`Metric::max_abs_m`]: crate::metric::Metric::max_abs_m
#[inline(always)]
fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a: f64, b| a.max(b.abs()))
}

/// The scalars shared by every entry's gradient in one metric step.
struct GradientTerms {
    transient: f64,
    dj_dw: f64,
    d2j_dw2: f64,
    dw_dq: f64,
    d2w_dq2: f64,
    pen_scale: f64,
}

/// `M_kl −= dq_kl` for the learned entries `k ≤ l` of a full `M` (the steps of
/// [`full_steps`]).
fn apply_steps(f: &mut Field, dq: &[f64]) {
    let n = f.c.len();
    let m = f.metric.m_mut();
    for k in 0..n {
        for l in k..n {
            m[k * n + l] -= dq[k * n + l];
        }
    }
}

/// The steps of the learned entries `k ≤ l` of a full `M`, written to `buf.dq` (applied by
/// the caller, so that every entry's penalty term sees `M` before this step):
/// `∂q/∂M_kl = 2 dx_l (M dx)_k`, `∂ΣD²/∂M_kl = 4 (M D)_kl` (precomputed in `buf.pen`, zero
/// without penalty) and, with IDBD (`META`), `∂²ΣD²/∂M_kl² = 4 (D_ll + ‖m_k‖² + M_kl²)` with
/// `m_k` row `k` of `M`. Monomorphised on `META` and run over row slices: this is the inner
/// loop of the full-metric update (`n(n+1)/2` entries per active field).
fn full_steps<const META: bool>(
    f: &mut Field,
    dx: &[f64],
    t: &GradientTerms,
    rule: &StepRule,
    buf: &mut MetricScratch,
) {
    let n = f.c.len();
    let (m, d) = (f.metric.m(), f.metric.d());
    for k in 0..n {
        let row = k * n + k..(k + 1) * n;
        let m_row = &m[row.clone()];
        let row_sq: f64 = if META { m_row.iter().map(|v| v * v).sum() } else { 0.0 };
        let mdx_k = buf.mdx[k];
        let (dx_t, pen_row) = (&dx[k..n], &buf.pen[row.clone()]);
        let alpha_row = &mut f.alpha[row.clone()];
        let steps = &mut buf.dq[row.clone()];
        let mut h_row = if META { Some(&mut f.meta_h[row]) } else { None };
        for j in 0..n - k {
            let l = k + j;
            let (dxl, mkl) = (dx_t[j], m_row[j]);
            let dq = 2.0 * dxl * mdx_k;
            let dw = t.dw_dq * dq;
            let g = t.transient * (t.dj_dw * dw + t.pen_scale * 4.0 * pen_row[j]);
            let (g2, h) = match h_row.as_deref_mut() {
                Some(h_row) => {
                    let d2w = t.d2w_dq2 * dq * dq + t.dw_dq * 2.0 * dxl * dxl;
                    let pen2 = 4.0 * (d[l * n + l] + row_sq + mkl * mkl);
                    let g2 =
                        t.transient * (t.dj_dw * d2w + t.d2j_dw2 * dw * dw + t.pen_scale * pen2);
                    (g2, Some(&mut h_row[j]))
                }
                None => (0.0, None),
            };
            // Bounded and reference rules: no relative cap on the diagonal: in a full `M` a
            // diagonal entry is not the width along an axis, and narrowing the field along a
            // direction that is not an axis must lower some (`M_kk² = D_kk − Σ_(j<k) M_jk²`).
            let limit =
                if j == 0 && rule.symmetric { rule.diagonal_limit(mkl) } else { rule.max_step };
            steps[j] = rule.step(g, g2, limit, mkl, &mut alpha_row[j], h);
        }
    }
}

/// How one entry of `M` moves given its gradient `g` and curvature `g2`.
struct StepRule {
    meta: bool,
    meta_rate: f64,
    max_step: f64,
    /// Largest growth of `|M_kl|` relative to itself (∞ with the reference rules).
    max_growth: f64,
    /// The guarded rules: a growth of `|M_kl|` is limited like a decrease (`limit`).
    symmetric: bool,
    /// Largest change of `ln α` per update ([`Steps::max_log_rate_step`]); at least the
    /// Taylor range `0.05` of [`StepRule::step`], so that the vector kernels (`lanes`),
    /// which take only entries within that range, need not know it.
    max_log_step: f64,
}

impl StepRule {
    /// Limit of the decrease of `M_kk` of a diagonal metric in one step, where
    /// `M_kk = √D_kk` is the inverse width along axis `k`: besides `0.1·max|M|`, at most
    /// `30 %` of itself, so that a noisy gradient cannot drive `M_kk` into the stationary
    /// point `M_kk = 0` (a field infinitely wide along `k` whose gradient there vanishes) in a
    /// few steps. Fields on the narrow ridge of cross2d do exactly that without it (with the
    /// one-sided rule: nMSE 0.028 instead of 0.011 on a 100,000-point stream, seeds 1-2).
    /// Our addition; the reference has only `0.1·max|M|`.
    #[inline]
    fn diagonal_limit(&self, m_kk: f64) -> f64 {
        self.max_step.min(MAX_RELATIVE_DIAGONAL_STEP * m_kk.abs())
    }

    /// Largest growth of `|M_kl|` (a narrowing step) taken: `max(0.3·|M_kl|, 0.1·max|M|)` with
    /// the bounded rules, unbounded with the reference rules. The reference takes every narrowing step,
    /// which lets a field created wider than the data narrow at once, but a field whose
    /// noisy gradient asks for narrowing then shrinks by any factor in one step: on arm7
    /// (21-D, 1 epoch, seed 1, the other bounded rules) 470-1,230 fields per torque and
    /// nMSE 0.149 with this bound at 30 %, 0.595 and 1,180-2,450 fields at 100 %. An entry may
    /// always grow by `0.1·max|M|`, so that an off-diagonal entry at 0 and a small diagonal
    /// entry can still move. Our addition.
    #[inline]
    fn growth_limit(&self, m: f64, limit: f64) -> f64 {
        // ∞·0 would be NaN (and `NaN.max(x)` is `x`): the reference bound is ∞ from 0 too.
        if self.symmetric {
            limit
        } else if self.max_growth == f64::INFINITY {
            f64::INFINITY
        } else {
            (self.max_growth * m.abs()).max(self.max_step)
        }
    }

    /// The change to subtract from `M_kl` (currently `m`), updating its learning rate
    /// `alpha` (and with IDBD its trace `h`, Constructive eqs. 25-26: `ln α ← ln α − θ g h`,
    /// `h ← h [1 − α g2]⁺ − α g`, with `|Δ ln α|` at most `max_log_step`); a non-finite
    /// gradient is ignored.
    ///
    /// A step that would *shrink* `|M_kl|` by more than `limit` is not taken and halves the
    /// learning rate instead — the reference library's rule (it refuses decreases of `M_kl`;
    /// measuring `|M_kl|` makes it independent of the arbitrary sign of an off-diagonal
    /// entry). A step that grows `|M_kl|` narrows the field; it is refused (and halves `α`)
    /// only beyond [`StepRule::growth_limit`], never with the reference rules. Shrinking `M`
    /// is what destroys a field (towards `M = 0`, infinitely wide, with a vanishing
    /// gradient); narrowing lowers the field's activations and with them its gradient `∝ w`,
    /// though not always enough (arm7, see `growth_limit`). A rule that refuses large steps
    /// both ways at `0.1·max|M|` (this crate's former default) stops a wide field from ever
    /// narrowing: the leave-one-out cost of a field covering all of cross10d is flat in its
    /// size (`J(0.25 I) ≈ J(0.1 I) ≈ J(I)` to 1 %), so its gradient is mostly noise, and
    /// every large narrowing step was refused and halved `α` (92 of the 163 refusals of the
    /// first 30 updates on seed 1), which left one global field for good.
    #[inline(always)]
    fn step(
        &self,
        g: f64,
        g2: f64,
        limit: f64,
        m: f64,
        alpha: &mut f64,
        h: Option<&mut f64>,
    ) -> f64 {
        if !g.is_finite() {
            return 0.0;
        }
        // The part of a step `M ← M − step` towards 0 (a step from 0 only grows |M|);
        // negative for a growth of |M|.
        let shrink = |step: f64| if m == 0.0 { -step.abs() } else { step * m.signum() };
        let refused = |step: f64| {
            let toward_zero = shrink(step);
            toward_zero > limit || -toward_zero > self.growth_limit(m, limit)
        };
        match h {
            Some(h) => {
                // ln α ← ln α − θ g h, applied as α ← α·exp(Δ) with a cubic Taylor series for
                // small Δ (relative error < 3e-7): no ln/exp per entry on the hot path.
                let delta = -self.meta_rate * g * *h;
                let factor = if delta.abs() < 0.05 {
                    1.0 + delta * (1.0 + delta * (0.5 + delta / 6.0))
                } else {
                    delta.clamp(-self.max_log_step, self.max_log_step).exp()
                };
                *alpha = (*alpha * factor).clamp(LOG_ALPHA_MIN.exp(), LOG_ALPHA_MAX.exp());
                let step = *alpha * g;
                if refused(step) {
                    *alpha *= 0.5;
                    return 0.0;
                }
                let decay = if g2.is_finite() { (1.0 - *alpha * g2).max(0.0) } else { 0.0 };
                *h = *h * decay - step;
                step
            }
            None => {
                let step = *alpha * g;
                if refused(step) {
                    *alpha *= 0.5;
                    return 0.0;
                }
                step
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::field::Projection;
    use super::*;

    /// Batch leave-one-out cost of one projection along direction `u_hat` (λ = 1).
    fn batch_cost(u_hat: &[f64], z: &[Vec<f64>], res: &[f64], w: &[f64]) -> f64 {
        let s: Vec<f64> = z.iter().map(|zi| dot(u_hat, zi)).collect();
        let ss: f64 = (0..w.len()).map(|i| w[i] * s[i] * s[i]).sum();
        let sr: f64 = (0..w.len()).map(|i| w[i] * s[i] * res[i]).sum();
        let beta = sr / ss;
        let big_w: f64 = w.iter().sum();
        (0..w.len())
            .map(|i| w[i] * ((res[i] - beta * s[i]) / (1.0 - w[i] * s[i] * s[i] / ss)).powi(2))
            .sum::<f64>()
            / big_w
    }

    /// The memory terms of Table 3 accumulated in batch along `u_hat`.
    fn batch_projection(
        u_hat: &[f64],
        z: &[Vec<f64>],
        res: &[f64],
        w: &[f64],
    ) -> (Projection, f64, f64) {
        let n = u_hat.len();
        let mut pj = Projection::new(n, 0.0);
        let s: Vec<f64> = z.iter().map(|zi| dot(u_hat, zi)).collect();
        pj.ss = (0..w.len()).map(|i| w[i] * s[i] * s[i]).sum();
        pj.sr = (0..w.len()).map(|i| w[i] * s[i] * res[i]).sum();
        pj.beta = pj.sr / pj.ss;
        let p_inv = 1.0 / pj.ss;
        for i in 0..w.len() {
            let d = 1.0 - w[i] * p_inv * s[i] * s[i];
            let e_cv = (res[i] - pj.beta * s[i]) / d;
            pj.h += w[i] * e_cv * s[i] / d;
            pj.r += w[i] * w[i] * s[i] * s[i] * e_cv * e_cv / d;
            let tc = w[i] * (2.0 * w[i] * e_cv * e_cv * s[i] * p_inv - e_cv * pj.beta) / d;
            for k in 0..n {
                pj.t[k] += tc * z[i][k];
                pj.c[k] += w[i] * s[i] * z[i][k];
                pj.u[k] += w[i] * z[i][k] * res[i];
            }
        }
        (pj, p_inv, w.iter().sum())
    }

    /// The reference rules' rule: narrowing unbounded.
    fn rule(max_step: f64) -> StepRule {
        StepRule {
            meta: false,
            meta_rate: 0.0,
            max_step,
            max_growth: f64::INFINITY,
            symmetric: false,
            max_log_step: REFERENCE_MAX_LOG_RATE_STEP,
        }
    }

    #[test]
    fn with_the_reference_rules_a_log_learning_rate_moves_by_at_most_a_tenth_per_update() {
        assert_eq!(Steps::Reference.max_log_rate_step(), 0.1);
        // The other rule sets keep the former clamp of Δ at ±2·LOG_ALPHA_MAX (bit for bit).
        assert_eq!(Steps::Guarded.max_log_rate_step(), 20.0);
        assert_eq!(Steps::Bounded.max_log_rate_step(), 20.0);
        // Δ = −θ g h = −250 · 0.01 · (∓2) = ±5: α would change e^5-fold.
        for (h0, want) in [(-2.0, 0.1f64), (2.0, -0.1)] {
            let mr = StepRule { meta: true, meta_rate: 250.0, ..rule(10.0) };
            let (mut alpha, mut h) = (1.0, h0);
            let g = 0.01;
            let step = mr.step(g, 0.0, 10.0, 1.0, &mut alpha, Some(&mut h));
            assert!((alpha - want.exp()).abs() < 1e-15, "α {alpha}");
            assert_eq!(step, alpha * g);
            let free = StepRule { max_log_step: 20.0, ..mr };
            let (mut alpha, mut h) = (1.0, h0);
            free.step(g, 0.0, 10.0, 1.0, &mut alpha, Some(&mut h));
            assert!((alpha - (want * 50.0).exp()).abs() < 1e-9 * alpha, "α {alpha}");
        }
        // Small Δ (the Taylor range the vector kernels take) is not affected.
        let mr = StepRule { meta: true, meta_rate: 1.0, ..rule(10.0) };
        let (mut alpha, mut h) = (1.0, -2.0);
        mr.step(0.01, 0.0, 10.0, 1.0, &mut alpha, Some(&mut h));
        let d: f64 = 0.02;
        assert_eq!(alpha, 1.0 + d * (1.0 + d * (0.5 + d / 6.0)));
    }

    #[test]
    fn with_the_reference_rules_the_field_with_the_larger_trace_is_pruned() {
        use crate::metric::Metric;
        // a: det 0.4, trace 4.1; b: det 1, trace 2.
        let a = Metric::diagonal(&[4.0, 0.1]).unwrap();
        let b = Metric::diagonal(&[1.0, 1.0]).unwrap();
        assert!(Steps::Reference.prune_first(&a, &b));
        assert!(!Steps::Reference.prune_first(&b, &a));
        for steps in [Steps::Guarded, Steps::Bounded] {
            assert!(!steps.prune_first(&a, &b));
            assert!(steps.prune_first(&b, &a));
        }
        // Full metrics: the trace is Σ D_ii.
        let fa = Metric::full(&[4.0, 1.0, 1.0, 0.5], 2).unwrap();
        let fb = Metric::full(&[2.0, 0.0, 0.0, 2.0], 2).unwrap();
        // det: 1.0 vs 4.0; trace: 4.5 vs 4.
        assert!(Steps::Reference.prune_first(&fa, &fb));
        assert!(!Steps::Guarded.prune_first(&fa, &fb));
    }

    #[test]
    fn with_bounded_steps_a_narrowing_step_grows_an_entry_by_at_most_30_percent() {
        let r = StepRule { max_growth: MAX_RELATIVE_GROWTH, ..rule(0.1) };
        assert_eq!(r.growth_limit(2.0, 0.1), 0.6);
        // Small entries may always move by 0.1·max|M|.
        assert_eq!(r.growth_limit(0.1, 0.1), 0.1);
        assert_eq!(r.growth_limit(0.0, 0.1), 0.1);
        // M = 2: subtracting −0.7 grows it by 35 %: refused, α halved; −0.5 (25 %) taken.
        let mut alpha = 1.0;
        assert_eq!(r.step(-0.7, 0.0, 0.1, 2.0, &mut alpha, None), 0.0);
        assert_eq!(alpha, 0.5);
        let mut alpha = 1.0;
        assert_eq!(r.step(-0.5, 0.0, 0.1, 2.0, &mut alpha, None), -0.5);
        assert_eq!(alpha, 1.0);
        // A negative entry grows when the step is positive.
        assert_eq!(r.step(0.7, 0.0, 0.1, -2.0, &mut alpha, None), 0.0);
        assert_eq!(r.step(0.25, 0.0, 0.1, -2.0, &mut alpha, None), 0.125);
        // From 0: at most 0.1·max|M| either way.
        let mut alpha = 1.0;
        assert_eq!(r.step(0.2, 0.0, 0.1, 0.0, &mut alpha, None), 0.0);
        assert_eq!(r.step(-0.1, 0.0, 0.1, 0.0, &mut alpha, None), -0.05);
        // The shrink limit is unchanged; the reference rule takes the 35 % growth.
        let mut alpha = 1.0;
        assert_eq!(r.step(0.2, 0.0, 0.1, 2.0, &mut alpha, None), 0.0);
        let mut alpha = 1.0;
        assert_eq!(rule(0.1).step(-0.7, 0.0, 0.1, 2.0, &mut alpha, None), -0.7);
        assert_eq!(rule(0.1).growth_limit(0.0, 0.1), f64::INFINITY);
        // With IDBD a refused growth leaves the trace alone.
        let mr = StepRule { meta: true, meta_rate: 0.0, ..r };
        let (mut alpha, mut h) = (1.0, 0.5);
        assert_eq!(mr.step(-0.7, 0.0, 0.1, 2.0, &mut alpha, Some(&mut h)), 0.0);
        assert_eq!((alpha, h), (0.5, 0.5));
    }

    #[test]
    fn a_large_step_is_refused_only_when_it_shrinks_the_entry() {
        let r = rule(0.1);
        // M = 1: subtracting +0.5 shrinks it (refused, α halved); −0.5 grows it (taken).
        let mut alpha = 1.0;
        assert_eq!(r.step(0.5, 0.0, 0.1, 1.0, &mut alpha, None), 0.0);
        assert_eq!(alpha, 0.5);
        let mut alpha = 1.0;
        assert_eq!(r.step(-0.5, 0.0, 0.1, 1.0, &mut alpha, None), -0.5);
        assert_eq!(alpha, 1.0);
        // A negative entry: the roles swap (|M| is what the rule protects).
        let mut alpha = 1.0;
        assert_eq!(r.step(-0.5, 0.0, 0.1, -1.0, &mut alpha, None), 0.0);
        assert_eq!(alpha, 0.5);
        let mut alpha = 1.0;
        assert_eq!(r.step(0.5, 0.0, 0.1, -1.0, &mut alpha, None), 0.5);
        // From 0 every step grows |M|; a small shrinking step is taken.
        let mut alpha = 1.0;
        assert_eq!(r.step(0.5, 0.0, 0.1, 0.0, &mut alpha, None), 0.5);
        assert_eq!(r.step(0.05, 0.0, 0.1, 1.0, &mut alpha, None), 0.05);
        assert_eq!(alpha, 1.0);
        // Same rule with IDBD (θ = 0 keeps α fixed but for the halving).
        let mut h = 0.0;
        let mut alpha = 1.0;
        let mr = StepRule { meta: true, meta_rate: 0.0, ..rule(0.1) };
        assert_eq!(mr.step(0.5, 0.0, 0.1, 1.0, &mut alpha, Some(&mut h)), 0.0);
        assert_eq!((alpha, h), (0.5, 0.0));
        assert_eq!(mr.step(-0.5, 0.0, 0.1, 1.0, &mut alpha, Some(&mut h)), -0.25);
        assert_eq!(h, 0.25);
    }

    #[test]
    fn a_diagonal_entry_of_a_diagonal_metric_shrinks_by_at_most_30_percent() {
        let r = rule(10.0);
        assert_eq!(r.diagonal_limit(2.0), 0.6);
        assert_eq!(rule(0.2).diagonal_limit(2.0), 0.2);
        let mut alpha = 1.0;
        assert_eq!(r.step(0.7, 0.0, r.diagonal_limit(2.0), 2.0, &mut alpha, None), 0.0);
        assert_eq!(alpha, 0.5);
        let mut alpha = 1.0;
        assert_eq!(r.step(0.5, 0.0, r.diagonal_limit(2.0), 2.0, &mut alpha, None), 0.5);
        // Growing it is not limited.
        assert_eq!(r.step(-5.0, 0.0, r.diagonal_limit(2.0), 2.0, &mut alpha, None), -5.0);
    }

    #[test]
    fn leave_one_out_statistics_start_after_a_tenth_of_the_memory_window() {
        assert!((loo_start(0.999, 2) - 100.0).abs() < 1e-9);
        assert!((loo_start(0.99, 2) - 10.0).abs() < 1e-9);
        // Never before n_in samples; without forgetting after n_in.
        assert_eq!(loo_start(0.9, 20), 20.0);
        assert_eq!(loo_start(1.0, 3), 3.0);
    }

    /// A 1-D field fed y = x + noise: its statistics start after `loo_start` samples (bounded
    /// and reference rules) or after `n_in` (guarded); the returned ∂J/∂w must use `W` = the
    /// field's `w_sum` (Table 3's `W^(n+1)`) with the reference rules,
    /// `stat_w + min(w_sum − stat_w, 0.3·stat_w)` with the bounded ones, `stat_w` with the
    /// guarded ones. Returns how many updates the cap bound and how many it did not.
    fn check_cost_normalisation(steps: Steps) -> (usize, usize) {
        let metric = crate::metric::Metric::diagonal(&[1.0]).unwrap();
        let mut f = Field::new(&[0.0], metric, 1, 1.0, false, 0.99, 1e-10);
        let mut trace = Trace::new(1, 1);
        let mut a = vec![0.0; 1];
        let mut seed = 5u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut last = None;
        let (mut capped, mut free) = (0, 0);
        for i in 0..60 {
            let x = rnd();
            let y = x + 0.1 * rnd();
            let w = 0.5 + rnd().abs();
            f.update_regression(&[x], y, w, false, &mut trace);
            let (e_old, h_old, r_old) = (f.proj[0].e, f.proj[0].h, f.proj[0].r);
            let lev = w * trace.s[0] * trace.s[0] / f.proj[0].ss;
            let d = f.loo_statistics(
                super::super::field::Dynamic(1),
                w,
                &trace,
                false,
                false,
                steps,
                &mut a,
            );
            let start = if steps == Steps::Guarded { 1.0 } else { loo_start(f.lambda, 1) };
            let started = f.proj[0].n_data > start;
            assert_eq!(d.active, started && lev < MAX_LEVERAGE, "update {i}");
            if !d.active && started {
                continue;
            }
            if !started {
                assert_eq!((f.proj[0].e, f.proj[0].stat_w), (0.0, 0.0));
            } else {
                // Table 3 by hand with the rule's W.
                let (s, e) = (trace.s[0], trace.res[1]);
                let p_inv = 1.0 / f.proj[0].ss;
                let e_cv = e / (1.0 - w * p_inv * s * s);
                let (stat_w, w_sum) = (f.proj[0].stat_w, f.w_sum);
                let big_w = if steps == Steps::Reference {
                    w_sum
                } else if steps == Steps::Guarded {
                    stat_w
                } else if w_sum - stat_w > 0.3 * stat_w {
                    capped += 1;
                    1.3 * stat_w
                } else {
                    free += 1;
                    w_sum
                };
                let want = e_cv * e_cv / big_w
                    - 2.0 * p_inv * s * e * h_old / big_w
                    - 2.0 * (p_inv * s).powi(2) * r_old / big_w
                    - (f.lambda * e_old + w * e_cv * e_cv) / (big_w * big_w);
                assert!(
                    (d.dj_dw - want).abs() <= 1e-9 * want.abs().max(1e-6),
                    "{i}: {} vs {want}",
                    d.dj_dw
                );
                assert!(f.proj[0].stat_w < f.w_sum);
                last = Some(d.dj_dw);
            }
            f.anneal_lambda(1.0, 0.99);
        }
        assert!(last.is_some());
        (capped, free)
    }

    #[test]
    fn the_reference_cost_is_normalised_by_all_weights_of_the_field() {
        check_cost_normalisation(Steps::Reference);
    }

    #[test]
    fn with_bounded_steps_the_uncounted_weight_in_the_cost_is_capped_at_30_percent() {
        let (capped, free) = check_cost_normalisation(Steps::Bounded);
        assert!(capped > 0 && free > 0, "capped {capped}, free {free}");
    }

    #[test]
    fn with_the_guarded_rules_the_cost_is_normalised_by_the_weights_the_statistics_counted() {
        check_cost_normalisation(Steps::Guarded);
    }

    #[test]
    fn the_rule_set_follows_the_parameters() {
        let p = LwprParams::new(2, 1);
        assert_eq!(Steps::of(&p), Steps::Reference, "the default is the reference's rules");
        for s in [Steps::Guarded, Steps::Bounded, Steps::Reference] {
            assert_eq!(Steps::of(&p.clone().steps(s)), s);
            assert_eq!(Steps::parse(s.name()), Some(s));
            let mut q = p.clone();
            crate::learner::ParamText::set_text(&mut q, "steps", s.name()).unwrap();
            assert_eq!(q.step_rules(), s);
        }
        assert_eq!(Steps::parse("unbounded"), None);
        // Files written before the flags existed lack both: they load as guarded.
        let mut old = serde_json::to_value(&p).unwrap();
        let map = old.as_object_mut().unwrap();
        map.remove("bounded_steps");
        map.remove("reference_steps");
        let old: LwprParams = serde_json::from_value(old).unwrap();
        assert_eq!(old.step_rules(), Steps::Guarded);
    }

    #[test]
    fn with_the_guarded_rules_any_large_step_is_refused() {
        let r = StepRule { symmetric: true, max_growth: MAX_RELATIVE_GROWTH, ..rule(0.1) };
        // Shrinking or growing M = 1 by 0.5: refused, α halved.
        for step in [0.5, -0.5] {
            let mut alpha = 1.0;
            assert_eq!(r.step(step, 0.0, 0.1, 1.0, &mut alpha, None), 0.0);
            assert_eq!(alpha, 0.5);
        }
        // From 0 as well; small steps either way are taken.
        let mut alpha = 1.0;
        assert_eq!(r.step(0.5, 0.0, 0.1, 0.0, &mut alpha, None), 0.0);
        let mut alpha = 1.0;
        assert_eq!(r.step(0.05, 0.0, 0.1, 1.0, &mut alpha, None), 0.05);
        assert_eq!(r.step(-0.05, 0.0, 0.1, 1.0, &mut alpha, None), -0.05);
        assert_eq!(alpha, 1.0);
    }

    /// The metric update compiled for a fixed dimension (1-4 inputs, `with_dim!`) leaves a
    /// field exactly as the run-time-dimension code does, diagonal and full metrics, with
    /// and without IDBD and the direction terms, under every rule set; and the diagonal `D`
    /// it refreshes in the step loop is `Metric::refresh_d`'s.
    #[test]
    fn fixed_dimension_metric_updates_equal_the_run_time_dimension_ones() {
        use super::super::field::{Dynamic, Fixed};
        fn run<D: Dim>(d: D, diag: bool, p: &LwprParams, seed: u64) -> (Field, usize) {
            let n = d.n();
            let metric = crate::metric::Metric::scaled_identity(n, 2.0, diag).unwrap();
            let mut f = Field::new(&vec![0.1; n], metric, 2, p.init_alpha, p.meta, 0.99, 1e-10);
            let mut trace = Trace::new(n, 2);
            let mut buf = MetricScratch::new(n, f.metric.storage_len());
            let mut state = seed;
            let mut rnd = || {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            };
            let (mut dx, mut moved) = (vec![0.0; n], 0);
            for _ in 0..400 {
                let x: Vec<f64> = (0..n).map(|_| rnd()).collect();
                let y = (3.0 * x[0]).sin() + x.iter().sum::<f64>() + 0.05 * rnd();
                for i in 0..n {
                    dx[i] = x[i] - f.c[i];
                }
                let q = f.metric.quad(&dx);
                let w = p.kernel.weight(q);
                f.update_regression(&x, y, w, p.direction_terms, &mut trace);
                let before = f.metric.clone();
                f.update_metric_in(d, w, q, &dx, p, &trace, &mut buf);
                moved += usize::from(f.metric != before);
                f.anneal_lambda(0.99, 0.999);
            }
            (f, moved)
        }
        let base = LwprParams::new(1, 1).init_alpha(50.0).penalty(1e-3);
        let variants = [
            base.clone(),
            base.clone().meta(true).meta_rate(100.0),
            base.clone().meta(true).direction_terms(true).steps(Steps::Bounded),
            base.clone().steps(Steps::Guarded).direction_terms(true),
        ];
        macro_rules! compare {
            ($n:literal) => {
                for (v, p) in variants.iter().enumerate() {
                    for diag in [true, false] {
                        let seed = 10 * $n + v as u64;
                        let (fixed, moved) = run(Fixed::<$n>, diag, p, seed);
                        let (dynamic, _) = run(Dynamic($n), diag, p, seed);
                        assert!(
                            moved > 50,
                            "n {}, variant {v}: the metric moved {moved} times",
                            $n
                        );
                        assert!(fixed == dynamic, "n {}, variant {v}, diagonal {diag}", $n);
                        let mut refreshed = fixed.metric.clone();
                        refreshed.refresh_d();
                        assert!(refreshed == fixed.metric, "n {}, variant {v}: D", $n);
                    }
                }
            };
        }
        compare!(1);
        compare!(2);
        compare!(3);
        compare!(4);
    }

    #[test]
    fn direction_gradient_matches_finite_differences() {
        let n = 3;
        let mut seed = 11u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let z: Vec<Vec<f64>> = (0..40).map(|_| (0..n).map(|_| rnd()).collect()).collect();
        let res: Vec<f64> = z.iter().map(|zi| 0.8 * zi[0] - 0.3 * zi[1] + 0.1 * rnd()).collect();
        let w: Vec<f64> = (0..40).map(|_| 0.2 + rnd().abs()).collect();
        let u_hat = [0.7, -0.2, 0.4];
        let (pj, p_inv, big_w) = batch_projection(&u_hat, &z, &res, &w);
        let mut grad = vec![0.0; n];
        cost_gradient_wrt_direction(&pj, p_inv, big_w, &mut grad);
        for k in 0..n {
            let h = 1e-6;
            let mut up = u_hat;
            up[k] += h;
            let mut dn = u_hat;
            dn[k] -= h;
            let fd = (batch_cost(&up, &z, &res, &w) - batch_cost(&dn, &z, &res, &w)) / (2.0 * h);
            assert!(
                (fd - grad[k]).abs() < 1e-6 * (1.0 + fd.abs()),
                "k={k} fd={fd} analytic={}",
                grad[k]
            );
        }
    }
}
