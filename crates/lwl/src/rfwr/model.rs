//! The RFWR model: the loop of §3.1.5 (update every field, create, prune, re-initialise
//! outliers) and the prediction of eq. 4 with its slope, Jacobian and confidence.

use super::field::Field;
use super::metric::{GradScratch, Sample, metric_gradient, ridge_gradient, step_metric};
use super::params::RfwrParams;
use crate::error::{Result, check_len, check_vector};
use crate::learner::Learner;
use crate::metric::Metric;
use crate::norm::Normalization;
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;
use serde::{Deserialize, Serialize};
use std::cell::RefCell;

/// Counters of what the structural rules did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RfwrStats {
    /// Successful calls of `update`.
    pub updates: u64,
    /// Fields created.
    pub created: u64,
    /// Fields pruned for overlap (§3.1.4).
    pub pruned: u64,
    /// Fields re-initialised by the wMSE outlier test.
    pub reinitialised: u64,
    /// Field updates skipped because a denominator was not finite and positive.
    pub skipped: u64,
}

/// Receptive Field Weighted Regression (Schaal & Atkeson 1998).
///
/// ```
/// use lwl::rfwr::RfwrParams;
/// let mut model = RfwrParams::new(1, 1).init_d(4.0).build().unwrap();
/// let mut y_pred = [0.0];
/// for i in 0..2000 {
///     let x = -1.0 + 2.0 * ((i * 7919) % 1000) as f64 / 1000.0;
///     model.update(&[x], &[x * x], &mut y_pred).unwrap();
/// }
/// let mut y = [0.0];
/// model.predict(&[0.5], &mut y).unwrap();
/// assert!((y[0] - 0.25).abs() < 0.05, "{}", y[0]);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rfwr {
    pub(crate) params: RfwrParams,
    pub(crate) norm: Normalization,
    pub(crate) default_metric: Metric,
    pub(crate) ridge0: Vec<f64>,
    pub(crate) min_samples: f64,
    pub(crate) fields: Vec<Field>,
    pub(crate) rng: Pcg64,
    pub(crate) stats: RfwrStats,
    #[serde(skip)]
    scratch: Scratch,
}

/// Preallocated buffers of `update`; not part of the model's state (equal by definition).
#[derive(Debug, Clone, Default)]
struct Scratch {
    xn: Vec<f64>,
    yn: Vec<f64>,
    dx: Vec<f64>,
    xt: Vec<f64>,
    e_cv: Vec<f64>,
    resid: Vec<f64>,
    yloc: Vec<f64>,
    pred: Vec<f64>,
    pred_all: Vec<f64>,
    px: Vec<f64>,
    u: Vec<f64>,
    w: Vec<f64>,
    m_old: Vec<f64>,
    grad: GradScratch,
}

impl PartialEq for Scratch {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl Scratch {
    fn new(n: usize, m: usize, len: usize) -> Self {
        Scratch {
            xn: vec![0.0; n],
            yn: vec![0.0; m],
            dx: vec![0.0; n],
            xt: vec![0.0; n + 1],
            e_cv: vec![0.0; m],
            resid: vec![0.0; m],
            yloc: vec![0.0; m],
            pred: vec![0.0; m],
            pred_all: vec![0.0; m],
            px: vec![0.0; n + 1],
            u: vec![0.0; n + 1],
            w: Vec::new(),
            m_old: vec![0.0; len],
            grad: GradScratch::new(n, len),
        }
    }
}

/// The richer prediction: output, confidence, local slope, Jacobian and activation.
///
/// Build it once with [`Prediction::new`] and reuse it; [`Rfwr::predict_full`] fills it
/// without allocating.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// The prediction (eq. 4), length `n_out`.
    pub y: Vec<f64>,
    /// One-standard-deviation confidence per output (see [`Rfwr::predict_full`]).
    pub confidence: Vec<f64>,
    /// Weighted mean of the fields' slopes `b_k`, `n_out × n_in` row-major.
    pub slope: Vec<f64>,
    /// The exact Jacobian `∂ŷ_j/∂x_i` of eq. 4, `n_out × n_in` row-major.
    pub jacobian: Vec<f64>,
    /// Largest activation of any field.
    pub max_activation: f64,
    /// Sum of the activations above the cutoff.
    pub sum_activation: f64,
}

impl Prediction {
    /// Buffers for a model with `n_in` inputs and `n_out` outputs.
    pub fn new(n_in: usize, n_out: usize) -> Self {
        Prediction {
            y: vec![0.0; n_out],
            confidence: vec![0.0; n_out],
            slope: vec![0.0; n_out * n_in],
            jacobian: vec![0.0; n_out * n_in],
            max_activation: 0.0,
            sum_activation: 0.0,
        }
    }
}

thread_local! {
    static PREDICT_SCRATCH: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
}

impl Rfwr {
    pub(crate) fn from_checked(params: RfwrParams) -> Rfwr {
        let default_metric = params.default_metric().expect("checked");
        let ridge0 = params.ridge_inputs().expect("checked");
        let norm = params.normalization().expect("checked");
        let scratch = Scratch::new(params.n_in, params.n_out, default_metric.storage_len());
        Rfwr {
            min_samples: params.min_samples_value(),
            rng: Pcg64::seed_from_u64(params.seed),
            params,
            norm,
            default_metric,
            ridge0,
            fields: Vec::new(),
            stats: RfwrStats::default(),
            scratch,
        }
    }

    /// Input dimension.
    pub fn n_in(&self) -> usize {
        self.params.n_in
    }

    /// Output dimension.
    pub fn n_out(&self) -> usize {
        self.params.n_out
    }

    /// Number of receptive fields.
    pub fn n_fields(&self) -> usize {
        self.fields.len()
    }

    /// The receptive fields (in normalised input space).
    pub fn fields(&self) -> &[Field] {
        &self.fields
    }

    /// The parameters the model was built from.
    pub fn params(&self) -> &RfwrParams {
        &self.params
    }

    /// Counters of creations, prunings, re-initialisations and skipped updates.
    pub fn stats(&self) -> RfwrStats {
        self.stats
    }

    /// Learns one sample and writes into `y_pred` the prediction the model made for `x`
    /// before learning it. On error (wrong length, NaN or infinity) the model is unchanged.
    pub fn update(&mut self, x: &[f64], y: &[f64], y_pred: &mut [f64]) -> Result<()> {
        check_len("y_pred", y_pred.len(), self.n_out())?;
        self.learn_sample(x, y)?;
        y_pred.copy_from_slice(&self.scratch.pred);
        Ok(())
    }

    fn ensure_scratch(&mut self) {
        if self.scratch.xn.len() != self.n_in() {
            self.scratch =
                Scratch::new(self.n_in(), self.n_out(), self.default_metric.storage_len());
        }
        if self.scratch.w.len() < self.fields.len() {
            self.scratch.w.resize(self.fields.len(), 0.0);
        }
    }

    fn learn_sample(&mut self, x: &[f64], y: &[f64]) -> Result<()> {
        check_vector("x", x, self.n_in())?;
        check_vector("y", y, self.n_out())?;
        self.ensure_scratch();
        let n = self.n_in();
        let m = self.n_out();
        let p = &self.params;
        let s = &mut self.scratch;
        self.norm.input(x, &mut s.xn);
        for j in 0..m {
            s.yn[j] = self.norm.output(j, y[j]);
        }
        let q_limit = p.kernel.q_limit(p.cutoff);
        let min_log_det = self.default_metric.log_det() - p.max_growth.ln();
        s.pred.fill(0.0);
        s.pred_all.fill(0.0);
        let trust = 2.0 * (n + 1) as f64;
        let (mut sum_t, mut sum_all) = (0.0, 0.0);
        let mut max_w = 0.0f64;
        for (k, field) in self.fields.iter_mut().enumerate() {
            for i in 0..n {
                s.dx[i] = s.xn[i] - field.c[i];
            }
            let q = field.metric.quad_limited(&s.dx, q_limit);
            let w = if q > q_limit { 0.0 } else { p.kernel.weight(q) };
            if w.is_nan() || w <= p.cutoff {
                s.w[k] = 0.0;
                continue;
            }
            s.w[k] = w;
            max_w = max_w.max(w);
            field.tilde(&s.xn, &mut s.xt);
            field.local_prediction(&s.xt, &mut s.yloc);
            let trusted = field.n_data >= trust;
            for j in 0..m {
                s.pred_all[j] += w * s.yloc[j];
                if trusted {
                    s.pred[j] += w * s.yloc[j];
                }
            }
            sum_all += w;
            if trusted {
                sum_t += w;
            }
            if !update_field(field, p, self.min_samples, min_log_det, q, w, s) {
                self.stats.skipped += 1;
            }
        }
        let (acc, sum_w) = if sum_t > 0.0 { (&s.pred, sum_t) } else { (&s.pred_all, sum_all) };
        for j in 0..m {
            let v = if sum_w > 0.0 { acc[j] / sum_w } else { 0.0 };
            s.yloc[j] = self.norm.output_back(j, v);
        }
        s.pred.copy_from_slice(&s.yloc);
        if max_w < p.w_gen {
            self.create_field();
        } else {
            self.prune();
        }
        self.reinit_outliers();
        self.stats.updates += 1;
        Ok(())
    }

    /// A new field at the current (normalised) sample with `M = M_def`. The creating sample
    /// is incorporated by one RLS step with `w = 1` so the field starts at the sample's
    /// output (the paper leaves the creating sample out; with `P = diag(1/r²)` that only
    /// delays the first fit by one sample).
    fn create_field(&mut self) {
        let s = &mut self.scratch;
        let mut field = Field::new(
            &s.xn,
            self.default_metric.clone(),
            &self.ridge0,
            self.params.n_out,
            self.params.init_lambda,
            self.params.init_alpha,
        );
        field.tilde(&s.xn, &mut s.xt);
        if field.rls(&s.xt, &s.yn, 1.0, 1.0, &mut s.e_cv, &mut s.px, &mut s.u).is_some() {
            field.n_data = 1.0;
        }
        self.fields.push(field);
        self.scratch.w.push(0.0);
        self.stats.created += 1;
    }

    /// §3.1.4: if two fields are activated above `w_prune`, remove the one with the larger
    /// `det(D)`. We compare the exact `ln det D = 2 Σ ln|M_ii|` (cheap because `M` is
    /// triangular) instead of the paper's approximation `Σ D_ii²`.
    fn prune(&mut self) {
        let w_prune = self.params.w_prune;
        let mut count = 0;
        let mut worst: Option<(usize, f64)> = None;
        for (k, field) in self.fields.iter().enumerate() {
            if self.scratch.w[k] > w_prune {
                count += 1;
                let ld = field.metric.log_det();
                if worst.is_none_or(|(_, best)| ld > best) {
                    worst = Some((k, ld));
                }
            }
        }
        if count >= 2 {
            let (k, _) = worst.expect("count >= 2");
            self.fields.remove(k);
            self.scratch.w.remove(k);
            self.stats.pruned += 1;
        }
    }

    /// §3.1.5 d-e: fields whose wMSE (eq. 19) lies more than `φ` standard deviations above
    /// the mean wMSE of all fields with started traces are re-initialised with
    /// `M = ε M_def`, `ε = 1 + |N(0,1)|` (centre kept, everything else reset, as for a new
    /// field; keeping the old `β, P` was tried and learned more slowly). The paper
    /// prints the two-sided `|wMSE - m| > φ std` but motivates the rule by "excessively
    /// large" errors; we test one-sided so an unusually good field is never reset. Only
    /// fields the current sample activated **above `w_gen`** are candidates (the threshold
    /// at which §3.1.3 counts a sample as covered by a field): a field that receives no
    /// data, or only data at its edge, keeps the statistics it had when it last passed the
    /// test. Re-testing it against a population that moved elsewhere (a shifted input
    /// distribution, §4.3: new, well-fitted fields lower the mean and spread of wMSE while
    /// the old field's own wMSE is unchanged) would re-initialise it from a sample at its
    /// edge, after which it holds only edge data and extrapolates them over the region it
    /// used to own. Measured: `rfwr-shift` ratio 1.28 → 0.81, cross mean 0.0262 → 0.0259
    /// (docs/rfwr.md).
    fn reinit_outliers(&mut self) {
        let penalty = self.params.penalty_term();
        let mature = self.min_samples;
        let (mut count, mut sum, mut sum2) = (0usize, 0.0, 0.0);
        for f in self.fields.iter().filter(|f| f.w_sum >= mature) {
            if let Some(v) = f.wmse(penalty) {
                count += 1;
                sum += v;
                sum2 += v * v;
            }
        }
        if count < 2 {
            return;
        }
        let mean = sum / count as f64;
        let var = (sum2 / count as f64 - mean * mean).max(0.0);
        let sd = var.sqrt();
        if sd.is_nan() || sd <= 0.0 {
            return;
        }
        let limit = mean + self.params.outlier_phi * sd;
        for k in 0..self.fields.len() {
            let covers = self.scratch.w.get(k).is_some_and(|w| *w > self.params.w_gen);
            let f = &self.fields[k];
            if covers && f.w_sum >= mature && f.wmse(penalty).is_some_and(|v| v > limit) {
                self.reinit_field(k);
            }
        }
    }

    pub(crate) fn reinit_field(&mut self, k: usize) {
        let z: f64 = self.rng.sample(StandardNormal);
        let eps = 1.0 + z.abs();
        let p = &self.params;
        self.fields[k].reset(&self.default_metric, eps, &self.ridge0, p.init_lambda, p.init_alpha);
        self.stats.reinitialised += 1;
    }

    /// Writes the prediction of eq. 4 for `x` into `y`: the activation-weighted mean of
    /// the local models of all fields activated above `cutoff`; `0` (in normalised output
    /// space, hence `0`) where no field is active.
    pub fn predict(&self, x: &[f64], y: &mut [f64]) -> Result<()> {
        self.predict_masked(x, y, Masked::None)
    }

    /// Like [`Rfwr::predict`], but the local models use only the slope coefficients of the
    /// inputs where `use_input` is `true` (activations still use every input). This is the
    /// paper's "Test1" of §4.2: predicting with `β_0` and the relevant inputs' coefficients.
    ///
    /// ```
    /// use lwl::rfwr::RfwrParams;
    /// // One wide field centred at the first sample, the origin.
    /// let mut model = RfwrParams::new(2, 1).init_d(0.01).update_d(false).build().unwrap();
    /// let mut y = [0.0];
    /// for i in 0..200 {
    ///     let (a, b) = ((i % 20) as f64 / 10.0 - 1.0, (i % 7) as f64 / 3.0 - 1.0);
    ///     let (a, b) = if i == 0 { (0.0, 0.0) } else { (a, b) };
    ///     model.update(&[a, b], &[1.0 + 3.0 * a + b], &mut y).unwrap();
    /// }
    /// model.predict(&[0.5, 0.5], &mut y).unwrap();
    /// assert!((y[0] - 3.0).abs() < 1e-3);
    /// model.predict_with_inputs(&[0.5, 0.5], &[false, true], &mut y).unwrap();
    /// assert!((y[0] - 1.5).abs() < 1e-3);
    /// ```
    pub fn predict_with_inputs(&self, x: &[f64], use_input: &[bool], y: &mut [f64]) -> Result<()> {
        self.predict_masked(x, y, Masked::Slopes(use_input))
    }

    /// The model restricted to the inputs where `use_input` is `true`: the activations and
    /// the local models both ignore the other inputs, as if every field saw them at its
    /// centre (the distance uses the kept inputs' block of `D`). With every input kept it
    /// is [`Rfwr::predict`]. One reading of §4.2's "Test1" (`lwl experiment
    /// rfwr-irrelevant` reports it beside [`Rfwr::predict_with_inputs`]'s).
    ///
    /// ```
    /// use lwl::rfwr::RfwrParams;
    /// let mut model = RfwrParams::new(2, 1).init_d(25.0).update_d(false).build().unwrap();
    /// let mut y = [0.0];
    /// model.update(&[0.0, 0.0], &[1.0], &mut y).unwrap();
    /// // Far along the second input: no field is active, unless that input is ignored.
    /// model.predict(&[0.0, 3.0], &mut y).unwrap();
    /// assert_eq!(y[0], 0.0);
    /// model.predict_on_inputs(&[0.0, 3.0], &[true, false], &mut y).unwrap();
    /// assert!((y[0] - 1.0).abs() < 1e-3); // the one field's fit (ridge-shrunk)
    /// ```
    pub fn predict_on_inputs(&self, x: &[f64], use_input: &[bool], y: &mut [f64]) -> Result<()> {
        self.predict_masked(x, y, Masked::Inputs(use_input))
    }

    /// Eq. 4 for `x` into `y` under `mask` (its slice checked here).
    fn predict_masked(&self, x: &[f64], y: &mut [f64], mask: Masked<'_>) -> Result<()> {
        let n = self.n_in();
        check_vector("x", x, n)?;
        if let Masked::Slopes(keep) | Masked::Inputs(keep) = mask {
            check_len("use_input", keep.len(), n)?;
        }
        check_len("y", y.len(), self.n_out())?;
        with_scratch(2 * n + self.n_out(), |buf| {
            let (xn, rest) = buf.split_at_mut(n);
            let (dx, y_all) = rest.split_at_mut(n);
            self.norm.input(x, xn);
            self.weighted_mean(xn, dx, y, y_all, mask);
        });
        for (j, v) in y.iter_mut().enumerate() {
            *v = self.norm.output_back(j, *v);
        }
        Ok(())
    }

    /// Normalised-space prediction into `y` (`y_all` is scratch of the same length).
    /// Returns (sum of the activations used, max activation, whether untrusted fields were
    /// used because no trusted field is active).
    fn weighted_mean(
        &self,
        xn: &[f64],
        dx: &mut [f64],
        y: &mut [f64],
        y_all: &mut [f64],
        mask: Masked<'_>,
    ) -> (f64, f64, bool) {
        let m = self.n_out();
        let q_limit = self.params.kernel.q_limit(self.params.cutoff);
        y.fill(0.0);
        y_all.fill(0.0);
        let (mut sum_t, mut sum_all, mut max_w) = (0.0, 0.0, 0.0f64);
        for field in &self.fields {
            let w = match mask {
                Masked::Inputs(keep) => self.activation_on(field, xn, dx, q_limit, keep),
                _ => self.activation(field, xn, dx, q_limit),
            };
            let Some(w) = w else { continue };
            max_w = max_w.max(w);
            sum_all += w;
            let trusted = self.is_trusted(field);
            if trusted {
                sum_t += w;
            }
            if let Masked::Slopes(keep) = mask {
                for (d, keep) in dx.iter_mut().zip(keep) {
                    if !keep {
                        *d = 0.0;
                    }
                }
            }
            for j in 0..m {
                let v = w * local_output(field, dx, j);
                y_all[j] += v;
                if trusted {
                    y[j] += v;
                }
            }
        }
        let use_all = sum_t <= 0.0;
        let sum_w = if use_all { sum_all } else { sum_t };
        if use_all {
            y.copy_from_slice(y_all);
        }
        if sum_w > 0.0 {
            for v in y.iter_mut() {
                *v /= sum_w;
            }
        }
        (sum_w, max_w, use_all)
    }

    /// A field votes in predictions once it has seen `2(n+1)` effective samples (enough to
    /// determine its `n+1` coefficients twice over); until then only if no trusted field
    /// is active.
    #[inline]
    pub fn is_trusted(&self, field: &Field) -> bool {
        field.n_data >= 2.0 * (self.n_in() + 1) as f64
    }

    /// Writes `dx = x - c` and returns the activation if it exceeds the cutoff.
    #[inline]
    fn activation(&self, field: &Field, xn: &[f64], dx: &mut [f64], q_limit: f64) -> Option<f64> {
        for i in 0..dx.len() {
            dx[i] = xn[i] - field.c[i];
        }
        self.weight_at(field, dx, q_limit)
    }

    /// [`Rfwr::activation`] with the inputs where `!keep` at the field's centre (`dx = 0`).
    #[inline]
    fn activation_on(
        &self,
        field: &Field,
        xn: &[f64],
        dx: &mut [f64],
        q_limit: f64,
        keep: &[bool],
    ) -> Option<f64> {
        for i in 0..dx.len() {
            dx[i] = if keep[i] { xn[i] - field.c[i] } else { 0.0 };
        }
        self.weight_at(field, dx, q_limit)
    }

    /// The activation at offset `dx` from the field's centre, if it exceeds the cutoff.
    #[inline]
    fn weight_at(&self, field: &Field, dx: &[f64], q_limit: f64) -> Option<f64> {
        let q = field.metric.quad_limited(dx, q_limit);
        if q > q_limit {
            return None;
        }
        let w = self.params.kernel.weight(q);
        (w > self.params.cutoff).then_some(w)
    }

    /// Prediction with confidence, slope, Jacobian and activations, in raw units.
    ///
    /// * `slope`: `Σ w_k b_k / Σ w_k` (the paper's gradient estimate, §3.3).
    /// * `jacobian`: the exact derivative of eq. 4,
    ///   `Σ_k (w_k b_k + ∂w_k/∂x (ŷ_k - ŷ)) / Σ_k w_k` with `∂w/∂x = 2K'(q) D (x - c)`.
    /// * `confidence_j = sqrt( Σ_k w_k [s²_kj (1 + x̃ᵀP_k x̃) + (ŷ_kj - ŷ_j)²] / Σ_k w_k )`,
    ///   where `s²_kj = E_kj / W_k` is field `k`'s weighted mean squared (pre-update, hence
    ///   leave-one-out-like) error on output `j`, `s²_kj x̃ᵀP_kx̃` the variance of its local
    ///   fit at `x`, and the second term the disagreement between fields. Fields whose
    ///   traces have not started contribute only the disagreement term.
    ///
    /// With no active field everything is zero.
    pub fn predict_full(&self, x: &[f64], out: &mut Prediction) -> Result<()> {
        let (n, m) = (self.n_in(), self.n_out());
        check_vector("x", x, n)?;
        check_len("prediction.y", out.y.len(), m)?;
        check_len("prediction.confidence", out.confidence.len(), m)?;
        check_len("prediction.slope", out.slope.len(), m * n)?;
        check_len("prediction.jacobian", out.jacobian.len(), m * n)?;
        with_scratch(3 * n + m, |buf| {
            let (xn, rest) = buf.split_at_mut(n);
            let (dx, rest) = rest.split_at_mut(n);
            let (ddx, y_all) = rest.split_at_mut(n);
            self.norm.input(x, xn);
            let (sum_w, max_w, use_all) =
                self.weighted_mean(xn, dx, &mut out.y, y_all, Masked::None);
            out.max_activation = max_w;
            out.sum_activation = sum_w;
            out.confidence.fill(0.0);
            out.slope.fill(0.0);
            out.jacobian.fill(0.0);
            if sum_w <= 0.0 {
                return;
            }
            let kernel = self.params.kernel;
            let q_limit = kernel.q_limit(self.params.cutoff);
            for field in &self.fields {
                let Some(w) = self.activation(field, xn, dx, q_limit) else { continue };
                if !use_all && !self.is_trusted(field) {
                    continue;
                }
                let q = field.metric.quad(dx);
                let k1 = kernel.dweight_dq(q, w);
                field.metric.d_times(dx, ddx);
                let xpx = quad_p(field, dx);
                for j in 0..m {
                    let yk = local_output(field, dx, j);
                    let diff = yk - out.y[j];
                    let noise = if field.traces_on && field.w_sum > 0.0 {
                        field.e_out[j] / field.w_sum
                    } else {
                        0.0
                    };
                    out.confidence[j] += w * (noise * (1.0 + xpx) + diff * diff);
                    for i in 0..n {
                        let b = field.beta[i * m + j];
                        out.slope[j * n + i] += w * b;
                        out.jacobian[j * n + i] += w * b + 2.0 * k1 * ddx[i] * diff;
                    }
                }
            }
        });
        if out.sum_activation > 0.0 {
            let inv = 1.0 / out.sum_activation;
            for j in 0..m {
                let so = self.norm.norm_out()[j];
                out.y[j] *= so;
                out.confidence[j] = (out.confidence[j] * inv).sqrt() * so;
                for i in 0..n {
                    let scale = inv * so / self.norm.norm_in()[i];
                    out.slope[j * n + i] *= scale;
                    out.jacobian[j * n + i] *= scale;
                }
            }
        }
        Ok(())
    }
}

/// `ŷ_kj = Σ_i dx_i β_ij + β_nj` without building `x̃`.
#[inline]
fn local_output(field: &Field, dx: &[f64], j: usize) -> f64 {
    let m = field.n_out();
    let n = dx.len();
    let mut v = field.beta[n * m + j];
    for i in 0..n {
        v += dx[i] * field.beta[i * m + j];
    }
    v
}

/// `x̃ᵀ P x̃` without building `x̃`.
fn quad_p(field: &Field, dx: &[f64]) -> f64 {
    let n = dx.len();
    let n1 = n + 1;
    let xt = |a: usize| if a == n { 1.0 } else { dx[a] };
    let mut s = 0.0;
    for a in 0..n1 {
        let row = &field.p[a * n1..(a + 1) * n1];
        let mut t = 0.0;
        for b in 0..n1 {
            t += row[b] * xt(b);
        }
        s += xt(a) * t;
    }
    s
}

/// Runs `f` with a thread-local buffer of at least `len` entries (allocated once per
/// thread), so `predict(&self)` needs no per-model scratch.
fn with_scratch<R>(len: usize, f: impl FnOnce(&mut [f64]) -> R) -> R {
    PREDICT_SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut buf) => {
            if buf.len() < len {
                buf.resize(len, 0.0);
            }
            f(&mut buf[..len])
        }
        Err(_) => f(&mut vec![0.0; len]),
    })
}

/// One field's learning step for a sample of activation `w` (all of §3.1.1-3.1.3).
/// Returns `false` if the RLS step was skipped for numerical reasons.
fn update_field(
    field: &mut Field,
    p: &RfwrParams,
    min_samples: f64,
    min_log_det: f64,
    q: f64,
    w: f64,
    s: &mut Scratch,
) -> bool {
    let lambda = field.lambda;
    let Some(info) = field.rls(&s.xt, &s.yn, w, lambda, &mut s.e_cv, &mut s.px, &mut s.u) else {
        return false;
    };
    field.n_data = lambda * field.n_data + w;
    // Appendix 8.1: the prior r² lost to forgetting is added back. `pending` is the
    // deficit `r² - (prior held in P⁻¹)`; forgetting scales the held prior by λ, so the
    // deficit becomes `λ·pending + (1-λ)r²` (eq. 24 when the increments are applied every
    // step; with accumulation a plain sum would over-compensate).
    for (pending, r) in field.ridge_pending.iter_mut().zip(&field.ridge) {
        *pending = lambda * *pending + (1.0 - lambda) * r * r;
    }
    // The traces start once the local model has seen `min_samples` effective samples (the
    // errors of a younger model would bias E/W upwards and push the field to grow), and
    // the metric moves once the traces themselves hold `min_samples` of weight.
    if !field.traces_on && field.n_data >= min_samples {
        field.traces_on = true;
    }
    if field.traces_on {
        field.update_w_e(w, lambda, &s.e_cv, info);
        if p.update_d && field.w_sum >= min_samples {
            let keep = 1.0 - info.h;
            for (r, e) in s.resid.iter_mut().zip(&s.e_cv) {
                *r = keep * e;
            }
            let sample = Sample { dx: &s.dx, q, w, u: &s.u, resid: &s.resid, info };
            metric_gradient(field, p.kernel, p.penalty_term(), &sample, p.meta, &mut s.grad);
            s.m_old.copy_from_slice(field.metric.m());
            let damping = if p.transient_damping { field.transient() } else { 1.0 };
            step_metric(field, &s.grad, p.meta.then_some(p.meta_rate), damping);
            if field.metric.log_det() < min_log_det {
                // Growth guard: the step would make det D smaller than det D_def / max_growth.
                field.metric.m_mut().copy_from_slice(&s.m_old);
                field.metric.refresh_d();
            }
        }
        field.update_h_r(w, lambda, &s.xt, &s.e_cv, info);
        if p.update_ridge {
            for i in 0..field.n1() {
                let g = ridge_gradient(field, i);
                if !g.is_finite() {
                    continue;
                }
                let r_old = field.ridge[i];
                let r_new = (r_old - p.ridge_rate * g).max(0.0);
                field.ridge_pending[i] += r_new * r_new - r_old * r_old;
                field.ridge[i] = r_new;
            }
        }
    }
    // Appendix 8.1 suggests accumulating the ridge increments until they exceed a chosen
    // threshold. An increment `δ` at entry `i` changes `P` by a relative amount of about
    // `δ·P_ii`, so it is applied once `|δ| ≥ 1 % of max(r_i², 1/P_ii)` (`1/P_ii ≥ r_i²` is
    // the information of direction `i` given the others). Relative to `r_i²` alone, tiny
    // priors under plenty of data (the default `r = 0.001`) cost an `O(n²)` rank-one update
    // of `P` every other sample for a change of `P` below 1e-6.
    let n1 = field.n1();
    for i in 0..n1 {
        let pending = field.ridge_pending[i];
        let r2 = field.ridge[i] * field.ridge[i];
        let scale = r2.max(1.0 / field.p[i * n1 + i]);
        if pending != 0.0 && pending.abs() >= 0.01 * scale {
            if field.add_ridge_point(i, pending, &mut s.px) {
                field.ridge_pending[i] = 0.0;
            } else if pending < 0.0 {
                // Removing that much prior would make P⁻¹ indefinite: drop the removal.
                field.ridge_pending[i] = 0.0;
            }
        }
    }
    field.lambda = p.tau_lambda * field.lambda + p.final_lambda * (1.0 - p.tau_lambda);
    true
}

impl Learner for Rfwr {
    fn n_in(&self) -> usize {
        self.params.n_in
    }

    fn n_out(&self) -> usize {
        self.params.n_out
    }

    fn learn(&mut self, x: &[f64], y: &[f64]) -> Result<()> {
        self.learn_sample(x, y)
    }

    fn predict(&self, x: &[f64], y: &mut [f64]) -> Result<()> {
        Rfwr::predict(self, x, y)
    }

    fn n_fields(&self) -> Vec<usize> {
        vec![self.fields.len()]
    }

    fn diagnostics(&self) -> Vec<(String, f64)> {
        let s = self.stats;
        vec![
            ("created".into(), s.created as f64),
            ("pruned".into(), s.pruned as f64),
            ("reinitialised".into(), s.reinitialised as f64),
            ("skipped_updates".into(), s.skipped as f64),
        ]
    }
}

/// Which parts of a prediction an input mask applies to.
#[derive(Clone, Copy)]
enum Masked<'a> {
    /// No mask: every input in the activations and the local models.
    None,
    /// The local models use only the kept inputs' slopes; the activations use every input.
    Slopes(&'a [bool]),
    /// Activations and local models both see only the kept inputs.
    Inputs(&'a [bool]),
}

#[cfg(test)]
impl Rfwr {
    /// Direct access to the fields, for tests that force a situation.
    pub(crate) fn fields_mut(&mut self) -> &mut Vec<Field> {
        &mut self.fields
    }

    /// Runs the outlier rule as if the last sample had activated the fields as in `active`.
    pub(crate) fn run_outlier_rule(&mut self, active: &[f64]) {
        self.ensure_scratch();
        self.scratch.w[..active.len()].copy_from_slice(active);
        self.reinit_outliers();
    }
}
