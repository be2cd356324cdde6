//! Cross-validation selection of the metric scale `h` of `D = h·diag(1/σ²)` (overview
//! paper, eq. 3).
//!
//! For every candidate `h` (smallest first, i.e. widest kernels first) and every
//! sample `i` of the validation set, the learner predicts `y_i` at `x_i` without sample
//! `i`; the candidate with the smallest error wins. The error is the normalised
//! `Σ_i (y_i − ŷ_{−i})² / Σ_i (y_i − ȳ)²`, averaged over outputs, so vector outputs of
//! different scales count alike. Samples are processed in parallel (rayon).
//!
//! What is left out with sample `i`:
//!
//! * `cv_folds = k ≥ 2` (the default, 10): its whole *fold*, the contiguous segment of
//!   storage positions `j` with `⌊j·k/N⌋ = ⌊i·k/N⌋` (blocked k-fold cross-validation, by
//!   explicit refits). Data recorded along a trajectory have near-copies of every sample
//!   at the neighbouring positions, and the two schemes below then favour
//!   kernels so narrow that they only interpolate between those copies; a left-out
//!   segment of the record plays the part of a new trajectory. On samples in random
//!   order it is ordinary k-fold cross-validation.
//! * `cv_folds ≤ 1`, `loo_block = 0`: only itself (leave-one-out; LWR's exact closed
//!   form, [`LocalFit::loo`]);
//! * `cv_folds ≤ 1`, `loo_block = b`: the samples stored at positions `i−b ..= i+b`
//!   (leave-a-block-out, by explicit refits).
//!
//! Two economies, both documented parameters: with more than `loo_points` samples, the
//! residuals are taken at a seeded random subset (each still predicted from every sample
//! not left out with it); and the scan over the grid stops after [`PATIENCE`]
//! consecutive candidates worse than the best so far.

use crate::error::{Error, Result};
use crate::local_model::{
    FitInfo, LocalFit, LocalModel, block_out, fold_of, fold_range, range_out,
};
use crate::memory::Neighbour;
use rand::SeedableRng;
use rand::seq::index::sample;
use rand_pcg::Pcg64;
use rayon::prelude::*;

/// Consecutive worse candidates after which the grid scan stops.
pub const PATIENCE: usize = 3;

/// The outcome of a leave-one-out search.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BandwidthSearch {
    /// The candidates, in the order given.
    pub grid: Vec<f64>,
    /// Leave-one-out nMSE per candidate (`None`: not evaluated, past the early stop, or not
    /// finite).
    pub loo_nmse: Vec<Option<f64>>,
    /// The selected `h`.
    pub best_h: f64,
    /// Its leave-one-out nMSE.
    pub best_loo_nmse: f64,
    /// Mean sum of weights (effective points) of the leave-one-out fits at `best_h`.
    pub mean_sum_w: f64,
    /// Mean number of neighbours above the cutoff at `best_h`.
    pub mean_neighbours: f64,
    /// Mean projections per fit at `best_h` (LWPLS; 0 for LWR).
    pub mean_projections: f64,
    /// Number of samples whose leave-one-out residual was computed.
    pub points: usize,
    /// With `loo_descent`: the factors `f_j` by which the descent scaled each input's
    /// `√D_jj` (`D_jj ← f_j²·D_jj`) and the leave-one-out nMSE it reached.
    pub descent: Option<(Vec<f64>, f64)>,
}

/// Per-candidate totals.
struct Totals {
    sse: Vec<f64>,
    sum_w: f64,
    neighbours: f64,
    projections: f64,
}

/// The samples at which leave-one-out residuals are taken.
pub fn loo_subset(n: usize, max_points: usize, seed: u64) -> Vec<usize> {
    if max_points == 0 || n <= max_points {
        return (0..n).collect();
    }
    let mut rng = Pcg64::seed_from_u64(seed ^ 0x100_0000);
    let mut v = sample(&mut rng, n, max_points).into_vec();
    v.sort_unstable();
    v
}

/// Cross-validation prediction (as `cv_folds` / `loo_block` say) of every sample in
/// `points` at metric scale `h`, row-major
/// (`points.len() × n_out`, normalised units), with the fit statistics.
pub fn loo_predictions<F: LocalFit>(
    model: &LocalModel,
    fit: &F,
    points: &[usize],
    h: f64,
) -> Vec<(Vec<f64>, FitInfo)> {
    let cols = model.columns();
    let (inputs, outputs) = (cols.inputs(), cols.outputs());
    let scale: Vec<f64> = inputs.iter().map(|&c| model.column_scale(c)).collect();
    let p = model.params();
    points
        .par_iter()
        .map_init(Vec::<Neighbour>::new, |nb, &i| {
            let row = model.memory().row(i);
            let query: Vec<f64> = inputs.iter().map(|&c| row[c]).collect();
            model.neighbours(inputs, &scale, &query, h, nb);
            let ctx = model.context(inputs, outputs, &scale, h);
            let mut out = vec![0.0; outputs.len()];
            let (n, folds, block) = (model.memory().len(), p.cv_folds, p.loo_block);
            let info = if folds >= 2 {
                range_out(
                    fit,
                    &ctx,
                    nb,
                    fold_range(n, folds, fold_of(n, folds, i)),
                    &query,
                    &mut out,
                )
            } else if block == 0 {
                fit.loo(&ctx, nb, i, &query, &mut out)
            } else {
                block_out(fit, &ctx, nb, i, block, &query, &mut out)
            };
            (out, info)
        })
        .collect()
}

/// Leave-one-out nMSE (mean over outputs) and totals at `h` over `points`.
fn loo_error<F: LocalFit>(model: &LocalModel, fit: &F, points: &[usize], h: f64) -> (f64, Totals) {
    let mem = model.memory();
    let outputs = model.columns().outputs();
    let preds = loo_predictions(model, fit, points, h);
    let mut t =
        Totals { sse: vec![0.0; outputs.len()], sum_w: 0.0, neighbours: 0.0, projections: 0.0 };
    for (&i, (pred, info)) in points.iter().zip(&preds) {
        for (j, &c) in outputs.iter().enumerate() {
            t.sse[j] += (mem.row(i)[c] - pred[j]).powi(2);
        }
        t.sum_w += info.sum_w;
        t.neighbours += info.neighbours as f64;
        t.projections += info.projections;
    }
    let e = outputs
        .iter()
        .zip(&t.sse)
        .map(|(&c, s)| {
            let m = points.iter().map(|&i| mem.row(i)[c]).sum::<f64>() / points.len() as f64;
            let v = points.iter().map(|&i| (mem.row(i)[c] - m).powi(2)).sum::<f64>();
            if v > 0.0 { s / v } else { s / points.len() as f64 }
        })
        .sum::<f64>()
        / outputs.len() as f64;
    (e, t)
}

/// Gradient descent on all diagonal coefficients of `D` (the remark after eq. 3), from
/// the model's current metric and `h`: on `θ_j = log f_j` with `D_jj ← f_j²·D_jj`, the
/// gradient of the leave-one-out nMSE by central differences (step 0.05 in `θ`), then a
/// normalised step of length `α` (0.5 at first, ×1.5 after a success, ÷2 after a failure,
/// which is not taken). Returns the factors `f` and the error reached.
pub fn descend<F: LocalFit>(model: &LocalModel, fit: &F, steps: usize) -> Result<(Vec<f64>, f64)> {
    let p = model.params();
    let points = loo_subset(model.memory().len(), p.loo_points, p.seed);
    let n = p.n_in;
    let h = model.h();
    let eval = |theta: &[f64]| -> Result<f64> {
        let mut m = model.clone();
        let f: Vec<f64> = theta.iter().map(|t| t.exp()).collect();
        m.scale_inputs(&f)?;
        Ok(loo_error(&m, fit, &points, h).0)
    };
    let mut theta = vec![0.0; n];
    let mut err = eval(&theta)?;
    let mut alpha = 0.5;
    let delta = 0.05;
    for _ in 0..steps {
        let mut g = vec![0.0; n];
        for j in 0..n {
            let (mut tp, mut tm) = (theta.clone(), theta.clone());
            tp[j] += delta;
            tm[j] -= delta;
            g[j] = (eval(&tp)? - eval(&tm)?) / (2.0 * delta);
        }
        let norm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm > 0.0) {
            break;
        }
        let cand: Vec<f64> = theta.iter().zip(&g).map(|(t, gj)| t - alpha * gj / norm).collect();
        let e = eval(&cand)?;
        if e < err {
            theta = cand;
            err = e;
            alpha *= 1.5;
        } else {
            alpha *= 0.5;
        }
    }
    Ok((theta.iter().map(|t| t.exp()).collect(), err))
}

/// Runs the search on `model`'s stored samples.
pub fn select<F: LocalFit>(model: &LocalModel, fit: &F) -> Result<BandwidthSearch> {
    let mem = model.memory();
    if mem.len() < 2 {
        return Err(Error::Empty("leave-one-out needs at least two stored samples".into()));
    }
    let p = model.params();
    let points = loo_subset(mem.len(), p.loo_points, p.seed);
    let mut order: Vec<usize> = (0..p.h_grid.len()).collect();
    order.sort_by(|&a, &b| p.h_grid[a].total_cmp(&p.h_grid[b]));
    let mut loo_nmse = vec![None; p.h_grid.len()];
    let mut best: Option<(usize, f64, Totals)> = None;
    let mut worse = 0;
    for &g in &order {
        let h = p.h_grid[g];
        let (e, t) = loo_error(model, fit, &points, h);
        loo_nmse[g] = e.is_finite().then_some(e);
        match &best {
            _ if !e.is_finite() => worse += 1,
            Some((_, be, _)) if e >= *be => {
                worse += 1;
            }
            _ => {
                worse = 0;
                best = Some((g, e, t));
            }
        }
        if worse >= PATIENCE {
            break;
        }
    }
    let (g, e, t) = best.ok_or_else(|| Error::Numerical("no finite leave-one-out error".into()))?;
    let n = points.len() as f64;
    Ok(BandwidthSearch {
        grid: p.h_grid.clone(),
        loo_nmse,
        best_h: p.h_grid[g],
        best_loo_nmse: e,
        mean_sum_w: t.sum_w / n,
        mean_neighbours: t.neighbours / n,
        mean_projections: t.projections / n,
        points: points.len(),
        descent: None,
    })
}
