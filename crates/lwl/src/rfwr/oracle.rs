//! A batch oracle for a trained RFWR model: a measuring instrument, not a learner.
//!
//! It keeps the model's field centres (and each field's ridge parameters), and for every
//! field minimises the penalised leave-one-out cost of eq. 12 over its metric **in batch**
//! on the given training data, then refits `β` by batch weighted ridge least squares
//! (eq. 7 with the fake points of §3.1.3) and predicts with the model's own eq. 4 (same
//! kernel, cutoff and trust rule — the oracle's result *is* an [`Rfwr`] whose fields carry
//! the batch metric, `β`, `P` and effective sample count). It answers one question: how
//! good can the paper's cost make these fields, with the incremental approximation, the
//! forgetting and the first steps' bias taken out?
//!
//! The cost of a field counts the samples it activates above the model's `cutoff` — the
//! samples the incremental field learns from (below it a sample contributes less than
//! `0.1 %` of its weight). It is evaluated by [`BatchProblem::cost`] (closed form, tested
//! against explicit refits). The search over `ln D_ii` (diagonal `D`): a full grid for
//! `n = 2`, a coordinate search (grid along each coordinate, golden-section refinement)
//! from the trained and the default metric otherwise, then Nelder-Mead from the best point
//! (or, with `local`, Nelder-Mead from the trained metric only: the optimum of the basin the
//! incremental learner is in); optionally Nelder-Mead over the entries of a full
//! upper-triangular `M` from there.

use super::Rfwr;
use super::batch::BatchProblem;
use super::minimise::{Best, coordinate_search, grid2, nelder_mead};
use crate::error::{Result, check_len};
use crate::kernel::Kernel;
use crate::metric::{Metric, Penalty};
use rayon::prelude::*;

/// Search settings of [`batch_oracle`].
#[derive(Debug, Clone)]
pub struct OracleOptions {
    /// After the diagonal optimum, search the full upper-triangular `M` by Nelder-Mead.
    pub full: bool,
    /// Only the local minimum of the trained metric's basin: Nelder-Mead from the trained
    /// `ln D_ii` (first start) instead of the global search.
    pub local: bool,
    /// Lower end of the `ln D_ii` grid.
    pub log_d_lo: f64,
    /// Upper end of the `ln D_ii` grid.
    pub log_d_hi: f64,
    /// Grid step in `ln D_ii`.
    pub step: f64,
    /// Cycles of the coordinate search.
    pub max_cycles: usize,
    /// Evaluations of each Nelder-Mead polish.
    pub nm_evals: usize,
}

impl Default for OracleOptions {
    /// `D_ii ∈ [0.01, 10⁴]` (a field of `D_ii = 0.01` spans the unit cube at activation
    /// ≥ 0.98; `γ D_ii² = 10` at 10⁴ with `γ = 1e-7`), step `ln` 0.25.
    fn default() -> Self {
        OracleOptions {
            full: false,
            local: false,
            log_d_lo: 0.01f64.ln(),
            log_d_hi: 1e4f64.ln(),
            step: 0.25,
            max_cycles: 4,
            nm_evals: 400,
        }
    }
}

/// What the oracle found for one field.
#[derive(Debug, Clone, PartialEq)]
pub struct OracleField {
    /// Eq. 12 at the trained model's metric, on the same data.
    pub cost_model: f64,
    /// Eq. 12 at the oracle's metric.
    pub cost: f64,
    /// The oracle's `D`, `n×n` row-major.
    pub d: Vec<f64>,
    /// `W = Σ w_i` over the samples activated above the cutoff (the field's effective
    /// samples, used by the trust rule of eq. 4).
    pub w_sum: f64,
    /// Samples activated above the cutoff.
    pub rows: usize,
}

/// The oracle model (an [`Rfwr`] with the batch fields) and the per-field results.
#[derive(Debug, Clone)]
pub struct Oracle {
    /// The trained model with every field's metric, `β`, `P` and `n_data` replaced.
    pub model: Rfwr,
    /// One entry per field, in the model's order.
    pub fields: Vec<OracleField>,
}

/// One field's batch problem on the normalised data, restricted to the samples it
/// activates above the cutoff.
pub struct FieldCost<'a> {
    c: &'a [f64],
    ridge: &'a [f64],
    x: &'a [f64],
    y: &'a [f64],
    m: usize,
    kernel: Kernel,
    penalty: Penalty,
    cutoff: f64,
}

impl<'a> FieldCost<'a> {
    /// A field at `c` with ridge `ridge` on rows `x` (`n` columns) and `y` (`m` columns).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        c: &'a [f64],
        ridge: &'a [f64],
        x: &'a [f64],
        y: &'a [f64],
        m: usize,
        kernel: Kernel,
        penalty: Penalty,
        cutoff: f64,
    ) -> Self {
        FieldCost { c, ridge, x, y, m, kernel, penalty, cutoff }
    }

    /// The rows activated above the cutoff under `metric`.
    pub fn active_rows(&self, metric: &Metric) -> (Vec<f64>, Vec<f64>) {
        let n = self.c.len();
        let q_limit = self.kernel.q_limit(self.cutoff);
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        let mut dx = vec![0.0; n];
        for (row, yrow) in self.x.chunks_exact(n).zip(self.y.chunks_exact(self.m)) {
            for i in 0..n {
                dx[i] = row[i] - self.c[i];
            }
            let q = metric.quad_limited(&dx, q_limit);
            if q > q_limit || self.kernel.weight(q) <= self.cutoff {
                continue;
            }
            xs.extend_from_slice(row);
            ys.extend_from_slice(yrow);
        }
        (xs, ys)
    }

    /// Eq. 12 under `metric` over the active rows; `+∞` without active rows or when the
    /// fit fails.
    pub fn cost(&self, metric: &Metric) -> f64 {
        let (xs, ys) = self.active_rows(metric);
        if ys.is_empty() {
            return f64::INFINITY;
        }
        self.problem(metric, &xs, &ys).cost().unwrap_or(f64::INFINITY)
    }

    fn problem<'b>(&'b self, metric: &'b Metric, xs: &'b [f64], ys: &'b [f64]) -> BatchProblem<'b> {
        BatchProblem {
            c: self.c,
            metric,
            kernel: self.kernel,
            ridge: self.ridge,
            penalty: self.penalty,
            x: xs,
            y: ys,
            m: self.m,
        }
    }
}

fn diagonal_of(theta: &[f64]) -> Option<Metric> {
    let d: Vec<f64> = theta.iter().map(|t| t.exp()).collect();
    Metric::diagonal(&d).ok()
}

/// The minimiser of eq. 12 over the metric of one field (see the module docs), starting
/// points `starts` in `ln D_ii`.
pub fn minimise_field(fc: &FieldCost<'_>, starts: &[Vec<f64>], opts: &OracleOptions) -> Metric {
    let n = fc.c.len();
    let mut f = |t: &[f64]| diagonal_of(t).map_or(f64::INFINITY, |m| fc.cost(&m));
    let mut candidates: Vec<Vec<f64>> = starts.to_vec();
    if opts.local {
        candidates.truncate(1);
    } else if n == 2 {
        candidates.push(grid2(&mut f, opts.log_d_lo, opts.log_d_hi, 2.0 * opts.step).theta);
    }
    let mut best: Option<Best> = None;
    for s in &candidates {
        let s: Vec<f64> = s.iter().map(|v| v.clamp(opts.log_d_lo, opts.log_d_hi)).collect();
        if opts.local {
            best = Some(nelder_mead(&mut f, &s, 0.25, opts.nm_evals));
            break;
        }
        let b = coordinate_search(
            &mut f,
            &s,
            opts.log_d_lo,
            opts.log_d_hi,
            opts.step,
            opts.max_cycles,
            1e-9,
        );
        if best.as_ref().is_none_or(|o| b.cost < o.cost) {
            best = Some(b);
        }
    }
    let best = best.expect("at least one start");
    let polished = nelder_mead(&mut f, &best.theta, 0.5, opts.nm_evals);
    let best = if polished.cost < best.cost { polished } else { best };
    let diag = diagonal_of(&best.theta).expect("finite cost implies a valid metric");
    if !opts.full || !best.cost.is_finite() {
        return diag;
    }
    let full = diag.to_full();
    let learned: Vec<usize> = (0..full.storage_len()).filter(|&i| full.is_learned(i)).collect();
    let to_metric = |t: &[f64]| {
        let mut m = full.clone();
        for (&idx, v) in learned.iter().zip(t) {
            m.m_mut()[idx] = *v;
        }
        m.refresh_d();
        m
    };
    let start: Vec<f64> = learned.iter().map(|&i| full.m()[i]).collect();
    let scale = 0.1 * start.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    let mut g = |t: &[f64]| fc.cost(&to_metric(t));
    let b = nelder_mead(&mut g, &start, scale, opts.nm_evals * 2);
    if b.cost < best.cost { to_metric(&b.theta) } else { diag }
}

fn d_full(metric: &Metric) -> Vec<f64> {
    let n = metric.n();
    (0..n * n).map(|k| metric.d_at(k / n, k % n)).collect()
}

/// Runs the oracle on `model`'s fields with the raw training data `x` (row-major, `n_in`
/// columns) and `y` (`n_out` columns). Fields are processed in parallel.
pub fn batch_oracle(model: &Rfwr, x: &[f64], y: &[f64], opts: &OracleOptions) -> Result<Oracle> {
    let (n, m) = (model.n_in(), model.n_out());
    let rows = y.len() / m.max(1);
    check_len("x", x.len(), rows * n)?;
    check_len("y", y.len(), rows * m)?;
    let mut xn = vec![0.0; x.len()];
    for (o, r) in xn.chunks_exact_mut(n).zip(x.chunks_exact(n)) {
        model.norm.input(r, o);
    }
    let yn: Vec<f64> = y.iter().enumerate().map(|(k, v)| model.norm.output(k % m, *v)).collect();
    let p = model.params();
    let d_def: Vec<f64> = (0..n).map(|i| model.default_metric.d_at(i, i).ln()).collect();
    let results: Vec<(Metric, OracleField, Option<super::batch::BatchFit>)> = model
        .fields
        .par_iter()
        .map(|field| {
            let fc = FieldCost::new(
                &field.c,
                &field.ridge,
                &xn,
                &yn,
                m,
                p.kernel,
                p.penalty_term(),
                p.cutoff,
            );
            let trained: Vec<f64> = (0..n).map(|i| field.metric.d_at(i, i).ln()).collect();
            let metric = minimise_field(&fc, &[trained, d_def.clone()], opts);
            let (xs, ys) = fc.active_rows(&metric);
            let fit =
                if ys.is_empty() { None } else { fc.problem(&metric, &xs, &ys).fit(None).ok() };
            let info = OracleField {
                cost_model: fc.cost(&field.metric),
                cost: fc.cost(&metric),
                d: d_full(&metric),
                w_sum: fit.as_ref().map_or(0.0, |f| f.w_sum),
                rows: ys.len() / m,
            };
            (metric, info, fit)
        })
        .collect();
    let mut out = model.clone();
    let mut fields = Vec::with_capacity(results.len());
    for (field, (metric, info, fit)) in out.fields.iter_mut().zip(results) {
        if let Some(fit) = fit {
            field.metric = if field.metric.is_diagonal() { metric } else { metric.to_full() };
            field.beta = fit.beta;
            field.p = fit.p;
            field.n_data = fit.w_sum;
        }
        fields.push(info);
    }
    Ok(Oracle { model: out, fields })
}
