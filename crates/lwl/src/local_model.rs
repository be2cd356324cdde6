//! The machinery LWR and LWPLS share: the normalised sample store, the metric
//! `D = h·diag(1/σ²)`, neighbour search (k-d tree or brute force) and the query loop. The
//! learners differ only in the local fit ([`LocalFit`]).

use crate::bandwidth::{self, BandwidthSearch};
use crate::error::{Error, Result, check_len, check_vector};
use crate::index::SpatialIndex;
use crate::local_params::LocalParams;
use crate::memory::{Columns, Memory, Neighbour};
use std::cell::RefCell;

/// What one local fit did.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FitInfo {
    /// Samples with weight above the cutoff.
    pub neighbours: usize,
    /// Sum of their weights: the effective number of points.
    pub sum_w: f64,
    /// No sample was above the cutoff: the prediction is the mean of the stored outputs.
    pub fallback: bool,
    /// The normal equations needed extra regularisation beyond the ridge.
    pub regularised: bool,
    /// Projections used (LWPLS; mean over outputs).
    pub projections: f64,
}

/// Everything a local fit reads about the query's metric and columns.
pub struct FitContext<'a> {
    /// The store (normalised samples).
    pub memory: &'a Memory,
    /// Input columns.
    pub inputs: &'a [usize],
    /// Output columns.
    pub outputs: &'a [usize],
    /// `1/σ_j` of each input column: `D = h·diag(scale²)`.
    pub scale: &'a [f64],
    /// Metric scale.
    pub h: f64,
    /// The learner's parameters.
    pub params: &'a LocalParams,
}

impl FitContext<'_> {
    /// Kernel weight of a neighbour.
    #[inline]
    pub fn weight(&self, n: &Neighbour) -> f64 {
        self.params.kernel.weight(self.h * n.q0)
    }

    /// Base radius `q_limit(cutoff)/h` of the neighbour search.
    pub fn radius0(&self) -> f64 {
        self.params.kernel.q_limit(self.params.cutoff) / self.h
    }
}

/// A local model fitted at one query from its weighted neighbours.
pub trait LocalFit: Sync {
    /// Writes the prediction at `query` (normalised input columns) into `out` (normalised
    /// output columns); optionally the slope `∂y/∂x` (row-major `outputs × inputs`).
    /// `nb` is non-empty.
    fn fit(
        &self,
        ctx: &FitContext<'_>,
        nb: &[Neighbour],
        query: &[f64],
        out: &mut [f64],
        slope: Option<&mut [f64]>,
    ) -> FitInfo;

    /// The leave-one-out prediction at stored sample `i` whose neighbours `nb` (at its own
    /// inputs) include `i` itself: the fit at `x_i` without sample `i`. The default is an
    /// explicit refit.
    fn loo(
        &self,
        ctx: &FitContext<'_>,
        nb: &[Neighbour],
        i: usize,
        query: &[f64],
        out: &mut [f64],
    ) -> FitInfo {
        explicit_loo(self, ctx, nb, i, query, out)
    }
}

/// Leave-one-out by refitting without sample `i` (the fallback without neighbours is the
/// mean of the other stored outputs).
pub fn explicit_loo<F: LocalFit + ?Sized>(
    fit: &F,
    ctx: &FitContext<'_>,
    nb: &[Neighbour],
    i: usize,
    query: &[f64],
    out: &mut [f64],
) -> FitInfo {
    block_out(fit, ctx, nb, i, 0, query, out)
}

/// Refit at stored sample `i` without the samples stored at positions `i−block ..= i+block`
/// (leave-a-block-out; `block = 0` is leave-one-out). Without neighbours left, the
/// prediction is the mean of the outputs outside the block.
pub fn block_out<F: LocalFit + ?Sized>(
    fit: &F,
    ctx: &FitContext<'_>,
    nb: &[Neighbour],
    i: usize,
    block: usize,
    query: &[f64],
    out: &mut [f64],
) -> FitInfo {
    let hi = i.saturating_add(block).min(ctx.memory.len().saturating_sub(1));
    range_out(fit, ctx, nb, i.saturating_sub(block)..=hi, query, out)
}

/// The stored positions of cross-validation fold `fold` of `k` over `n` samples: the
/// contiguous segment of the `i` with `⌊i·k/n⌋ = fold`. Folds differ in size by at most
/// one sample.
pub fn fold_range(n: usize, k: usize, fold: usize) -> std::ops::RangeInclusive<usize> {
    let lo = (fold * n).div_ceil(k);
    let hi = ((fold + 1) * n).div_ceil(k);
    lo..=hi.saturating_sub(1)
}

/// The fold (of `k` over `n` samples) holding stored position `i`.
pub fn fold_of(n: usize, k: usize, i: usize) -> usize {
    i * k / n
}

/// Refit at `query` without the samples stored at the positions `left_out` (an explicit
/// refit on the remaining neighbours). Without neighbours left, the prediction is the mean
/// of the stored outputs outside `left_out`.
pub fn range_out<F: LocalFit + ?Sized>(
    fit: &F,
    ctx: &FitContext<'_>,
    nb: &[Neighbour],
    left_out: std::ops::RangeInclusive<usize>,
    query: &[f64],
    out: &mut [f64],
) -> FitInfo {
    let (lo, hi) = (*left_out.start(), *left_out.end());
    let rest: Vec<Neighbour> =
        nb.iter().copied().filter(|n| n.index < lo || n.index > hi).collect();
    if rest.is_empty() {
        let mem = ctx.memory;
        let hi = hi.min(mem.len() - 1);
        let n_out = (mem.len() - (hi - lo + 1)) as f64;
        for (o, &c) in out.iter_mut().zip(ctx.outputs) {
            let inside: f64 = (lo..=hi).map(|k| mem.row(k)[c]).sum();
            let total = mem.len() as f64 * mem.column_mean(c);
            *o = if n_out > 0.0 { (total - inside) / n_out } else { 0.0 };
        }
        return FitInfo { fallback: true, ..FitInfo::default() };
    }
    fit.fit(ctx, &rest, query, out, None)
}

#[derive(Default)]
struct Scratch {
    nb: Vec<Neighbour>,
    xq: Vec<f64>,
    scale: Vec<f64>,
    out: Vec<f64>,
}

thread_local! {
    // Per-thread buffers so that `predict(&self)` does not allocate after warm-up.
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// A memory plus metric, index and selected bandwidth: the state of LWR and LWPLS.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalModel {
    pub(crate) params: LocalParams,
    pub(crate) memory: Memory,
    pub(crate) col_norm: Vec<f64>,
    pub(crate) columns: Columns,
    // `1/σ` of every stored column, frozen by `finish_training`; live statistics before.
    pub(crate) scale: Option<Vec<f64>>,
    pub(crate) index: Option<SpatialIndex>,
    pub(crate) h: f64,
    pub(crate) search: Option<BandwidthSearch>,
}

impl LocalModel {
    /// A model from checked parameters.
    pub fn new(params: LocalParams) -> Result<LocalModel> {
        params.check()?;
        let col_norm: Vec<f64> = params.norm_in.iter().chain(&params.norm_out).copied().collect();
        Ok(LocalModel {
            memory: Memory::new(params.n_in, params.n_out),
            columns: Columns::forward(params.n_in, params.n_out),
            col_norm,
            scale: None,
            index: None,
            h: params.h,
            search: None,
            params,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &LocalParams {
        &self.params
    }

    /// The store (samples divided by `norm_in` / `norm_out`).
    pub fn memory(&self) -> &Memory {
        &self.memory
    }

    /// The metric scale in use.
    pub fn h(&self) -> f64 {
        self.h
    }

    /// Sets `h` directly (as the leave-one-out search does).
    pub fn set_h(&mut self, h: f64) -> Result<()> {
        if !(h.is_finite() && h > 0.0) {
            return Err(Error::invalid_param("h", h, "must be finite and > 0"));
        }
        self.h = h;
        Ok(())
    }

    /// The last leave-one-out search, if any.
    pub fn bandwidth_search(&self) -> Option<&BandwidthSearch> {
        self.search.as_ref()
    }

    /// Whether a k-d tree currently serves the forward columns.
    pub fn has_index(&self) -> bool {
        self.index.is_some()
    }

    /// Stores a sample (raw units). On error nothing changes.
    pub fn add(&mut self, x: &[f64], y: &[f64]) -> Result<()> {
        check_vector("x", x, self.params.n_in)?;
        check_vector("y", y, self.params.n_out)?;
        let n_in = self.params.n_in;
        let xs: Vec<f64> = x.iter().zip(&self.col_norm).map(|(v, s)| v / s).collect();
        let ys: Vec<f64> = y.iter().zip(&self.col_norm[n_in..]).map(|(v, s)| v / s).collect();
        if let Some(c) = xs.iter().chain(&ys).position(|v| !v.is_finite()) {
            let (what, index, value) =
                if c < n_in { ("x", c, x[c]) } else { ("y", c - n_in, y[c - n_in]) };
            return Err(Error::NonFinite { what, index, value });
        }
        self.memory.add(&xs, &ys)?;
        if let Some(idx) = &self.index {
            // Rebuild once the brute-force tail is a sizeable share of the memory.
            let tail = self.memory.len() - idx.n_indexed();
            if tail > 1024.max(idx.n_indexed() / 4) {
                self.rebuild_index();
            }
        }
        Ok(())
    }

    /// Stores many samples (row-major). Every value is checked first; on error nothing
    /// changes.
    pub fn add_batch(&mut self, xs: &[f64], ys: &[f64]) -> Result<()> {
        let (n_in, n_out) = (self.params.n_in, self.params.n_out);
        let n = xs.len() / n_in;
        check_len("xs", xs.len(), n * n_in)?;
        check_vector("ys", ys, n * n_out)?;
        crate::error::check_finite("xs", xs)?;
        let mut trial = self.clone();
        for i in 0..n {
            trial.add(&xs[i * n_in..(i + 1) * n_in], &ys[i * n_out..(i + 1) * n_out])?;
        }
        *self = trial;
        Ok(())
    }

    /// Freezes the metric scales at the current column statistics, (re)builds the index
    /// and, with `loo` on, selects `h` by leave-one-out with the local fit `fit`.
    pub fn finish<F: LocalFit>(&mut self, fit: &F) -> Result<()> {
        if self.memory.is_empty() {
            return Err(Error::Empty("no samples stored".into()));
        }
        let scale: Vec<f64> =
            (0..self.memory.n_cols()).map(|c| 1.0 / self.memory.column_std(c)).collect();
        self.scale = Some(scale);
        self.rebuild_index();
        if self.params.loo {
            let mut search = bandwidth::select(self, fit)?;
            self.h = search.best_h;
            if self.params.loo_descent > 0 {
                let (factors, err) = bandwidth::descend(self, fit, self.params.loo_descent)?;
                self.scale_inputs(&factors)?;
                search.descent = Some((factors, err));
            }
            self.search = Some(search);
        }
        Ok(())
    }

    fn rebuild_index(&mut self) {
        let inputs = self.columns.inputs().to_vec();
        self.index = match (&self.scale, self.params.index.uses_tree(inputs.len())) {
            (Some(all), true) => {
                let s: Vec<f64> = inputs.iter().map(|&c| all[c]).collect();
                SpatialIndex::build(&self.memory, &inputs, &s)
            }
            _ => None,
        };
    }

    /// Multiplies the frozen metric scales of the forward input columns by `factors`
    /// (`D_jj` by `factors_j²`) and rebuilds the index. Needs `finish` first.
    pub fn scale_inputs(&mut self, factors: &[f64]) -> Result<()> {
        check_vector("factors", factors, self.params.n_in)?;
        if let Some(f) = factors.iter().find(|f| !(**f > 0.0)) {
            return Err(Error::invalid_param("factors", f, "must be > 0"));
        }
        let Some(scale) = &mut self.scale else {
            return Err(Error::Empty("the metric is frozen by finish_training".into()));
        };
        for (&c, f) in self.columns.inputs().iter().zip(factors) {
            scale[c] *= f;
        }
        self.rebuild_index();
        Ok(())
    }

    /// `1/σ` of stored column `c` (frozen or live).
    pub fn column_scale(&self, c: usize) -> f64 {
        match &self.scale {
            Some(s) => s[c],
            None => 1.0 / self.memory.column_std(c),
        }
    }

    /// Every stored row with kernel weight above the cutoff at `query` (normalised input
    /// columns `inputs`, scales `scale`), in storage order.
    pub fn neighbours(
        &self,
        inputs: &[usize],
        scale: &[f64],
        query: &[f64],
        h: f64,
        out: &mut Vec<Neighbour>,
    ) {
        let radius0 = self.params.kernel.q_limit(self.params.cutoff) / h;
        match &self.index {
            Some(idx) if idx.serves(inputs, scale) => {
                idx.neighbours(&self.memory, query, radius0, out)
            }
            _ => {
                out.clear();
                self.memory.scan(0..self.memory.len(), inputs, scale, query, radius0, out);
            }
        }
    }

    /// Brute-force neighbours, bypassing the index (the reference for tests and benches).
    pub fn neighbours_brute(
        &self,
        inputs: &[usize],
        scale: &[f64],
        query: &[f64],
        h: f64,
        out: &mut Vec<Neighbour>,
    ) {
        let radius0 = self.params.kernel.q_limit(self.params.cutoff) / h;
        out.clear();
        self.memory.scan(0..self.memory.len(), inputs, scale, query, radius0, out);
    }

    /// The forward columns.
    pub fn columns(&self) -> &Columns {
        &self.columns
    }

    /// Predicts the stored columns `columns.outputs()` from raw values `x` of
    /// `columns.inputs()` with the local fit `fit`; optionally the slope (raw units,
    /// row-major outputs × inputs).
    pub fn predict_with<F: LocalFit>(
        &self,
        fit: &F,
        columns: &Columns,
        x: &[f64],
        y: &mut [f64],
        slope: Option<&mut [f64]>,
        brute: bool,
    ) -> Result<FitInfo> {
        let mut slope = slope;
        let (inputs, outputs) = (columns.inputs(), columns.outputs());
        check_vector("x", x, inputs.len())?;
        check_len("y", y.len(), outputs.len())?;
        if let Some(s) = &slope {
            check_len("slope", s.len(), outputs.len() * inputs.len())?;
        }
        if inputs.iter().chain(outputs).any(|&c| c >= self.memory.n_cols()) {
            return Err(Error::invalid_param("columns", format!("{columns:?}"), "out of range"));
        }
        if self.memory.is_empty() {
            return Err(Error::Empty("cannot predict from an empty memory".into()));
        }
        SCRATCH.with(|s| {
            let mut s = s.borrow_mut();
            let Scratch { nb, xq, scale, out } = &mut *s;
            xq.clear();
            xq.extend(x.iter().zip(inputs).map(|(v, &c)| v / self.col_norm[c]));
            if let Some(c) = xq.iter().position(|v| !v.is_finite()) {
                return Err(Error::NonFinite { what: "x", index: c, value: x[c] });
            }
            scale.clear();
            scale.extend(inputs.iter().map(|&c| self.column_scale(c)));
            if brute {
                self.neighbours_brute(inputs, scale, xq, self.h, nb);
            } else {
                self.neighbours(inputs, scale, xq, self.h, nb);
            }
            out.clear();
            out.resize(outputs.len(), 0.0);
            let info = if nb.is_empty() {
                for (o, &c) in out.iter_mut().zip(outputs) {
                    *o = self.memory.column_mean(c);
                }
                FitInfo { fallback: true, ..FitInfo::default() }
            } else {
                let ctx = self.context(inputs, outputs, scale, self.h);
                let info = fit.fit(&ctx, nb, xq, out, slope.as_deref_mut());
                if let Some(sl) = slope {
                    for (r, &co) in outputs.iter().enumerate() {
                        for (k, &ci) in inputs.iter().enumerate() {
                            sl[r * inputs.len() + k] *= self.col_norm[co] / self.col_norm[ci];
                        }
                    }
                }
                info
            };
            for ((yo, o), &c) in y.iter_mut().zip(out.iter()).zip(outputs) {
                *yo = o * self.col_norm[c];
            }
            Ok(info)
        })
    }

    /// The fit context for a query on `inputs → outputs` at `h`.
    pub fn context<'a>(
        &'a self,
        inputs: &'a [usize],
        outputs: &'a [usize],
        scale: &'a [f64],
        h: f64,
    ) -> FitContext<'a> {
        FitContext { memory: &self.memory, inputs, outputs, scale, h, params: &self.params }
    }

    /// Learner diagnostics: selected `h`, leave-one-out error, mean effective points.
    pub fn diagnostics(&self) -> Vec<(String, f64)> {
        let mut d = vec![
            ("h".to_owned(), self.h),
            ("stored".to_owned(), self.memory.len() as f64),
            ("kd_tree".to_owned(), f64::from(u8::from(self.index.is_some()))),
        ];
        if let Some(s) = &self.search {
            d.push(("loo_nmse".into(), s.best_loo_nmse));
            d.push(("loo_points".into(), s.points as f64));
            d.push(("mean_effective_points".into(), s.mean_sum_w));
            d.push(("mean_neighbours".into(), s.mean_neighbours));
            d.push(("mean_projections".into(), s.mean_projections));
            if let Some((factors, err)) = &s.descent {
                d.push(("loo_nmse_after_descent".into(), *err));
                for (j, f) in factors.iter().enumerate() {
                    d.push((format!("metric_factor_{j}"), f * f));
                }
            }
            for (h, e) in s.grid.iter().zip(&s.loo_nmse) {
                if let Some(e) = e {
                    d.push((format!("loo_nmse_at_h={h:.6}"), *e));
                }
            }
        }
        d
    }
}
