//! RFWR meta parameters: a plain struct with builder methods, checked in one place.

use super::Rfwr;
use crate::error::{Error, Result};
use crate::kernel::Kernel;
use crate::learner::{ParamText, parse};
use crate::metric::Metric;
use crate::norm::Normalization;
use serde::{Deserialize, Serialize};

/// Parameters of [`Rfwr`]. Defaults follow the Constructive-learning paper's cross
/// experiment (§4.1: `M_def = 5I`, i.e. `D = 25I`, `γ = 1e-7`, `w_gen = 0.1`,
/// `w_prune = 0.9`) and the forgetting schedule of the LWPR reference library.
///
/// | key | default | meaning |
/// |---|---|---|
/// | `init_d` | 25 | initial `D_def`: one value (`d·I`), `n` values (diagonal) or `n²` (full, row-major) |
/// | `init_alpha` | 1000 | learning rate of `M` (initial rate when `meta` is on) |
/// | `penalty` | 1e-7 | `γ` of eq. 12 |
/// | `trace_penalty` | false | penalise `γ tr D` instead of eq. 12's `γ Σ_ij D_ij²` ([`crate::metric::Penalty`]; not the paper's) |
/// | `w_gen` | 0.1 | create a field when no activation exceeds this |
/// | `w_prune` | 0.9 | prune when two activations exceed this |
/// | `init_lambda`, `final_lambda`, `tau_lambda` | 0.995, 0.99999, 0.9999 | forgetting schedule `λ ← τλ + λ_f(1-τ)` |
/// | `diag_only` | false | learn only the diagonal of `M` |
/// | `meta`, `meta_rate` | false, 1000 | IDBD second-order learning rates (§3.2) and its `θ` |
/// | `init_ridge` | 0.001 | ridge `r_i` of the inputs: one value or `n` values (`P_ii = 1/r_i²`) |
/// | `bias_ridge` | 0.001 | ridge of the constant term |
/// | `ridge_rate` | 1e-3 | `α_r` of eq. 18 |
/// | `update_d`, `update_ridge` | true, false | which gradients run |
/// | `outlier_phi` | 2.576 | `φ` of the wMSE outlier test |
/// | `min_samples` | 0 | effective samples before the traces start, and trace weight `W` before `M` moves (0: `n+1`) |
/// | `max_growth` | 10 | growth guard: a step of `M` that would make `det D < det D_def / max_growth` is undone |
/// | `transient_damping` | true | scale each step of `M` by `(e_fit/E)⁴ ≤ 1` while the field's statistics are young |
/// | `kernel` | gaussian | `gaussian` or `bisquare` |
/// | `cutoff` | 0.001 | activations at or below this neither learn nor predict |
/// | `norm_in`, `norm_out` | 1 | input / output divisors (one value or one per dimension) |
/// | `seed` | 0 | seed of the model's random generator (outlier re-initialisation) |
///
/// ```
/// use lwl::rfwr::RfwrParams;
/// let model = RfwrParams::new(2, 1).init_d(25.0).penalty(1e-7).build().unwrap();
/// assert_eq!(model.n_fields(), 0);
/// assert!(RfwrParams::new(2, 1).w_gen(1.5).build().is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RfwrParams {
    /// Input dimension.
    pub n_in: usize,
    /// Output dimension.
    pub n_out: usize,
    /// Initial distance metric `D_def` (see the table).
    pub init_d: Vec<f64>,
    /// Learning rate of `M`.
    pub init_alpha: f64,
    /// Penalty `γ`.
    pub penalty: f64,
    /// Penalise `γ tr D` instead of eq. 12's `γ Σ_ij D_ij²`. Absent in files of format
    /// version 3 and earlier, which then read `false`.
    #[serde(default)]
    pub trace_penalty: bool,
    /// Creation threshold.
    pub w_gen: f64,
    /// Pruning threshold.
    pub w_prune: f64,
    /// Initial forgetting factor.
    pub init_lambda: f64,
    /// Final forgetting factor.
    pub final_lambda: f64,
    /// Annealing rate of the forgetting factor.
    pub tau_lambda: f64,
    /// Diagonal `M` only.
    pub diag_only: bool,
    /// IDBD learning rates for `M`.
    pub meta: bool,
    /// IDBD meta learning rate `θ`.
    pub meta_rate: f64,
    /// Initial ridge of the inputs (one or `n_in` values).
    pub init_ridge: Vec<f64>,
    /// Initial ridge of the constant term.
    pub bias_ridge: f64,
    /// Ridge learning rate `α_r`.
    pub ridge_rate: f64,
    /// Learn `M`.
    pub update_d: bool,
    /// Learn the ridge parameters.
    pub update_ridge: bool,
    /// Outlier threshold `φ`.
    pub outlier_phi: f64,
    /// Effective samples before traces start (0: `n+1`).
    pub min_samples: f64,
    /// Largest allowed `det(D_def)/det(D)` (growth guard; infinity disables it).
    pub max_growth: f64,
    /// Transient damping of the metric steps ([`crate::rfwr::Field::transient`]). Absent in
    /// files of format version 2 and earlier, which then read `false`: such a model goes on
    /// learning as the build that wrote it did.
    #[serde(default)]
    pub transient_damping: bool,
    /// Kernel.
    pub kernel: Kernel,
    /// Activation cutoff.
    pub cutoff: f64,
    /// Input divisors (one or `n_in` values).
    pub norm_in: Vec<f64>,
    /// Output divisors (one or `n_out` values).
    pub norm_out: Vec<f64>,
    /// Seed of the model's generator.
    pub seed: u64,
}

const KEYS: &[&str] = &[
    "init_d",
    "init_alpha",
    "penalty",
    "trace_penalty",
    "w_gen",
    "w_prune",
    "init_lambda",
    "final_lambda",
    "tau_lambda",
    "diag_only",
    "meta",
    "meta_rate",
    "init_ridge",
    "bias_ridge",
    "ridge_rate",
    "update_d",
    "update_ridge",
    "outlier_phi",
    "min_samples",
    "max_growth",
    "transient_damping",
    "kernel",
    "cutoff",
    "norm_in",
    "norm_out",
    "seed",
];

macro_rules! setter {
    ($(#[$doc:meta] $name:ident: $t:ty),* $(,)?) => {
        $(#[$doc] pub fn $name(mut self, v: $t) -> Self { self.$name = v; self })*
    };
}

impl RfwrParams {
    /// Defaults for `n_in` inputs and `n_out` outputs.
    pub fn new(n_in: usize, n_out: usize) -> Self {
        RfwrParams {
            n_in,
            n_out,
            init_d: vec![25.0],
            init_alpha: 1000.0,
            penalty: 1e-7,
            trace_penalty: false,
            w_gen: 0.1,
            w_prune: 0.9,
            init_lambda: 0.995,
            final_lambda: 0.99999,
            tau_lambda: 0.9999,
            diag_only: false,
            meta: false,
            meta_rate: 1000.0,
            init_ridge: vec![0.001],
            bias_ridge: 0.001,
            ridge_rate: 1e-3,
            update_d: true,
            update_ridge: false,
            outlier_phi: 2.576,
            min_samples: 0.0,
            max_growth: 10.0,
            transient_damping: true,
            kernel: Kernel::Gaussian,
            cutoff: 0.001,
            norm_in: vec![1.0],
            norm_out: vec![1.0],
            seed: 0,
        }
    }

    /// `D_def = d·I`.
    pub fn init_d(mut self, d: f64) -> Self {
        self.init_d = vec![d];
        self
    }

    /// `D_def` from one, `n_in` (diagonal) or `n_in²` (full, row-major) values.
    pub fn init_d_values(mut self, d: Vec<f64>) -> Self {
        self.init_d = d;
        self
    }

    /// The same initial ridge `r` for every input.
    pub fn init_ridge(mut self, r: f64) -> Self {
        self.init_ridge = vec![r];
        self
    }

    /// Input divisors.
    pub fn norm_in(mut self, v: Vec<f64>) -> Self {
        self.norm_in = v;
        self
    }

    /// Output divisors.
    pub fn norm_out(mut self, v: Vec<f64>) -> Self {
        self.norm_out = v;
        self
    }

    setter! {
        /// Learning rate of `M`.
        init_alpha: f64,
        /// Penalty `γ`.
        penalty: f64,
        /// Creation threshold.
        w_gen: f64,
        /// Pruning threshold.
        w_prune: f64,
        /// Initial forgetting factor.
        init_lambda: f64,
        /// Final forgetting factor.
        final_lambda: f64,
        /// Annealing rate of the forgetting factor.
        tau_lambda: f64,
        /// Diagonal `M` only.
        diag_only: bool,
        /// IDBD learning rates.
        meta: bool,
        /// IDBD meta rate `θ`.
        meta_rate: f64,
        /// Ridge of the constant term.
        bias_ridge: f64,
        /// Ridge learning rate.
        ridge_rate: f64,
        /// Learn `M`.
        update_d: bool,
        /// Learn the ridge parameters.
        update_ridge: bool,
        /// Outlier threshold `φ`.
        outlier_phi: f64,
        /// Effective samples before traces start (0: `n+1`).
        min_samples: f64,
        /// Largest allowed `det(D_def)/det(D)`.
        max_growth: f64,
        /// Transient damping of the metric steps.
        transient_damping: bool,
        /// Penalise `γ tr D` instead of eq. 12's `γ Σ_ij D_ij²`.
        trace_penalty: bool,
        /// Kernel.
        kernel: Kernel,
        /// Activation cutoff.
        cutoff: f64,
        /// Seed of the model's generator.
        seed: u64,
    }

    /// Validates every parameter; the one place where ranges are checked.
    pub fn check(&self) -> Result<()> {
        if self.n_in == 0 {
            return Err(Error::invalid_param("n_in", self.n_in, "must be at least 1"));
        }
        if self.n_out == 0 {
            return Err(Error::invalid_param("n_out", self.n_out, "must be at least 1"));
        }
        self.default_metric()?;
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::invalid_param(name, v, "must be finite and > 0"))
            }
        };
        let non_negative = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(Error::invalid_param(name, v, "must be finite and >= 0"))
            }
        };
        let unit = |name: &str, v: f64, lo_open: bool| {
            let ok = v.is_finite() && v <= 1.0 && if lo_open { v > 0.0 } else { v >= 0.0 };
            if ok { Ok(()) } else { Err(Error::invalid_param(name, v, "must lie in (0, 1]")) }
        };
        positive("init_alpha", self.init_alpha)?;
        non_negative("penalty", self.penalty)?;
        unit("w_gen", self.w_gen, true)?;
        unit("w_prune", self.w_prune, true)?;
        if self.w_prune <= self.w_gen {
            return Err(Error::invalid_param("w_prune", self.w_prune, "must exceed w_gen"));
        }
        unit("init_lambda", self.init_lambda, true)?;
        unit("final_lambda", self.final_lambda, true)?;
        unit("tau_lambda", self.tau_lambda, false)?;
        positive("meta_rate", self.meta_rate)?;
        self.ridge_inputs()?;
        non_negative("bias_ridge", self.bias_ridge)?;
        non_negative("ridge_rate", self.ridge_rate)?;
        positive("outlier_phi", self.outlier_phi)?;
        non_negative("min_samples", self.min_samples)?;
        if self.max_growth.is_nan() || self.max_growth < 1.0 {
            return Err(Error::invalid_param("max_growth", self.max_growth, "must be >= 1"));
        }
        if !(self.cutoff.is_finite() && (0.0..1.0).contains(&self.cutoff)) {
            return Err(Error::invalid_param("cutoff", self.cutoff, "must lie in [0, 1)"));
        }
        if self.cutoff >= self.w_gen {
            return Err(Error::invalid_param("cutoff", self.cutoff, "must be below w_gen"));
        }
        self.normalization()?;
        Ok(())
    }

    /// Checks and builds an empty model.
    pub fn build(&self) -> Result<Rfwr> {
        self.check()?;
        Ok(Rfwr::from_checked(self.clone()))
    }

    pub(crate) fn default_metric(&self) -> Result<Metric> {
        let n = self.n_in;
        let d = &self.init_d;
        let metric = match d.len() {
            1 => Metric::scaled_identity(n, d[0], self.diag_only)?,
            len if len == n => {
                let m = Metric::diagonal(d)?;
                if self.diag_only { m } else { m.to_full() }
            }
            len if len == n * n && !self.diag_only => Metric::full(d, n)?,
            len => {
                return Err(Error::invalid_param(
                    "init_d",
                    format!("{len} values"),
                    format!("give 1, {n} or (without diag_only) {} values", n * n),
                ));
            }
        };
        Ok(metric)
    }

    /// Ridge of every entry of `x̃` (inputs then the constant term).
    pub(crate) fn ridge_inputs(&self) -> Result<Vec<f64>> {
        let n = self.n_in;
        let r = &self.init_ridge;
        let mut out = match r.len() {
            1 => vec![r[0]; n],
            len if len == n => r.clone(),
            len => {
                return Err(Error::invalid_param(
                    "init_ridge",
                    format!("{len} values"),
                    format!("give 1 or {n} values"),
                ));
            }
        };
        if let Some(v) = out.iter().find(|v| !(v.is_finite() && **v >= 0.0)) {
            return Err(Error::invalid_param("init_ridge", v, "must be finite and >= 0"));
        }
        out.push(self.bias_ridge);
        if out.contains(&0.0) {
            // The prior P_ii = 1/r_i² must be finite.
            return Err(Error::invalid_param("init_ridge", 0, "ridge values must be > 0"));
        }
        Ok(out)
    }

    pub(crate) fn normalization(&self) -> Result<Normalization> {
        let expand = |name: &str, v: &[f64], n: usize| -> Result<Vec<f64>> {
            match v.len() {
                1 => Ok(vec![v[0]; n]),
                len if len == n => Ok(v.to_vec()),
                len => Err(Error::invalid_param(
                    name,
                    format!("{len} values"),
                    format!("give 1 or {n} values"),
                )),
            }
        };
        Normalization::new(
            expand("norm_in", &self.norm_in, self.n_in)?,
            expand("norm_out", &self.norm_out, self.n_out)?,
        )
    }

    /// The metric penalty of the cost (eq. 12, or the trace with `trace_penalty`).
    pub(crate) fn penalty_term(&self) -> crate::metric::Penalty {
        crate::metric::Penalty { gamma: self.penalty, trace: self.trace_penalty }
    }

    /// Effective samples before traces and metric learning start.
    pub(crate) fn min_samples_value(&self) -> f64 {
        if self.min_samples > 0.0 { self.min_samples } else { (self.n_in + 1) as f64 }
    }
}

impl ParamText for RfwrParams {
    fn set_text(&mut self, key: &str, value: &str) -> Result<()> {
        use parse::{bool_value, f64_list, f64_value};
        match key {
            "init_d" => self.init_d = f64_list(key, value)?,
            "init_alpha" => self.init_alpha = f64_value(key, value)?,
            "penalty" => self.penalty = f64_value(key, value)?,
            "trace_penalty" => self.trace_penalty = bool_value(key, value)?,
            "w_gen" => self.w_gen = f64_value(key, value)?,
            "w_prune" => self.w_prune = f64_value(key, value)?,
            "init_lambda" => self.init_lambda = f64_value(key, value)?,
            "final_lambda" => self.final_lambda = f64_value(key, value)?,
            "tau_lambda" => self.tau_lambda = f64_value(key, value)?,
            "diag_only" => self.diag_only = bool_value(key, value)?,
            "meta" => self.meta = bool_value(key, value)?,
            "meta_rate" => self.meta_rate = f64_value(key, value)?,
            "init_ridge" => self.init_ridge = f64_list(key, value)?,
            "bias_ridge" => self.bias_ridge = f64_value(key, value)?,
            "ridge_rate" => self.ridge_rate = f64_value(key, value)?,
            "update_d" => self.update_d = bool_value(key, value)?,
            "update_ridge" => self.update_ridge = bool_value(key, value)?,
            "outlier_phi" => self.outlier_phi = f64_value(key, value)?,
            "min_samples" => self.min_samples = f64_value(key, value)?,
            "max_growth" => self.max_growth = f64_value(key, value)?,
            "transient_damping" => self.transient_damping = bool_value(key, value)?,
            "kernel" => {
                self.kernel = Kernel::parse(value).ok_or_else(|| {
                    Error::invalid_param(key, value, "expected gaussian or bisquare")
                })?
            }
            "cutoff" => self.cutoff = f64_value(key, value)?,
            "norm_in" => self.norm_in = f64_list(key, value)?,
            "norm_out" => self.norm_out = f64_list(key, value)?,
            "seed" => self.seed = parse::usize_value(key, value)? as u64,
            _ => return Err(parse::unknown(key, KEYS)),
        }
        Ok(())
    }

    fn keys(&self) -> &'static [&'static str] {
        KEYS
    }
}
