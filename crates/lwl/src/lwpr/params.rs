//! LWPR parameters: names and defaults of the reference LWPR library, in snake_case, checked
//! in one place ([`LwprParams::check`]).

use crate::error::{Error, Result};
use crate::kernel::Kernel;
use crate::learner::{ParamText, parse};
use crate::lwpr::Steps;
use crate::metric::Metric;
use serde::{Deserialize, Serialize};

/// The initial distance metric `init_d` of new receptive fields (in normalised input units).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum InitD {
    /// `d·I`.
    Spherical(f64),
    /// `diag(d_1, …, d_n)`.
    Diagonal(Vec<f64>),
    /// A full symmetric positive-definite `n×n` matrix, row-major.
    Full(Vec<f64>),
}

/// Parameters of an [`crate::Lwpr`] model.
///
/// | name | default | meaning |
/// |---|---|---|
/// | `init_d` | `25·I` | distance metric of a new field |
/// | `init_alpha` | 50 | learning rate of the metric update |
/// | `penalty` | 1e-6 | γ, penalty on `Σ D_ij²` (divided by `n_in`, Humanoids eq. 3) |
/// | `w_gen` | 0.1 | create a field when no field is activated more than this |
/// | `w_prune` | 1.0 | prune when two fields are activated more than this (1 = never) |
/// | `init_lambda` | 0.999 | initial forgetting factor of a field |
/// | `final_lambda` | 0.99999 | forgetting factor a field converges to |
/// | `tau_lambda` | 0.9999 | `λ ← τλ + (1 − τ)λ_final` per update of the field |
/// | `init_s2` | 1e-10 | initial value of the `SS` sums (keeps `β = SR/SS` finite) |
/// | `add_threshold` | 0.5 | add a projection when `MSE_r < add_threshold · MSE_(r−1)` |
/// | `meta` | false | second-order (IDBD) learning rates for the metric |
/// | `meta_rate` | 250 | IDBD meta learning rate θ |
/// | `diag_only` | true | learn a diagonal metric (`O(n)` per field) |
/// | `update_d` | true | learn the metric at all |
/// | `kernel` | gaussian | `gaussian` or `bisquare` |
/// | `cutoff` | 0.001 | fields activated at most this much are skipped in update and prediction |
/// | `max_projections` | `n_in` | most projections per field; 1 gives LWPR-1 |
/// | `direction_terms` | false | include Table 3's `T`/`C` terms (the cost's dependence on the projection directions) in the metric gradient |
/// | `steps` | reference | the metric-step rules ([`Steps`]): `reference` (the reference library's, unbounded, with its IDBD rate limit and pruning comparison), `guarded` (large steps refused; fewer fields, better on robot data in temporal order) or `bounded` (narrowing bounded; better on shuffled data) |
/// | `norm_in`, `norm_out` | 1 | inputs / outputs are divided by these before learning |
///
/// ```
/// use lwl::LwprParams;
/// let p = LwprParams::new(2, 1).init_d(50.0).w_gen(0.2);
/// assert!(p.check().is_ok());
/// assert!(LwprParams::new(2, 1).w_gen(1.5).check().is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LwprParams {
    /// Input dimension.
    pub n_in: usize,
    /// Output dimension (one independent set of fields per output).
    pub n_out: usize,
    /// Initial distance metric.
    pub init_d: InitD,
    /// Initial learning rate of `M`.
    pub init_alpha: f64,
    /// Penalty γ.
    pub penalty: f64,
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
    /// Initial `SS` sums.
    pub init_s2: f64,
    /// Projection-addition threshold.
    pub add_threshold: f64,
    /// IDBD learning rates.
    pub meta: bool,
    /// IDBD meta learning rate.
    pub meta_rate: f64,
    /// Diagonal metric only.
    pub diag_only: bool,
    /// Learn the metric.
    pub update_d: bool,
    /// Kernel.
    pub kernel: Kernel,
    /// Activation cutoff for update and prediction.
    pub cutoff: f64,
    /// Maximal projections per field.
    pub max_projections: usize,
    /// Include the `T`/`C` direction terms of Humanoids Table 3 in the metric gradient.
    pub direction_terms: bool,
    /// Together with `reference_steps`, the two flags that encode the `steps` rules
    /// ([`Steps`], set by [`LwprParams::steps`]): `bounded` is `bounded_steps` alone,
    /// `reference` is `reference_steps` (which wins), `guarded` neither. Two booleans keep
    /// the layout of saved models, and a file written before the flags existed loads with
    /// the rules it was trained with (`guarded`, the default then). With the guarded rules
    /// any step larger than `0.1·max|M|` is refused and halves the learning rate (a diagonal entry may also shrink by at most 30 % per
    /// step), the cost is `E/W` over the weight the leave-one-out statistics counted, which
    /// start after `n_in` samples. The bounded rules refuse only a step that shrinks `|M_kl|`
    /// by more than `0.1·max|M|` or grows it by more than `max(30 %, 0.1·max|M|)`, let the
    /// weight the statistics have not counted enter `W` up to 30 % of the weight they have,
    /// start the statistics after `0.1/(1 − λ)` samples, use `W^(n+1)` in the penalty and
    /// put no relative cap on the diagonal of a full `M`. That pressure narrows a field
    /// created wider than the data: with the reference's cross10d/20d settings
    /// (`init_d = 0.25`) the guarded rules keep one global field on 4 seeds of 5 (nMSE 1.0).
    /// It also grows 2-3× more fields elsewhere, and on arm7 in temporal order it is worse
    /// (README, LWPR figures).
    #[serde(default)]
    pub(crate) bounded_steps: bool,
    /// The reference library's metric-step rules, unbounded: every narrowing step is taken
    /// and the cost is `E/W^(n+1)`, otherwise as `bounded_steps`; with `meta` an IDBD log
    /// learning rate moves by at most 0.1 per update, and of two fields activated above
    /// `w_prune` the one with the larger `trace D` is pruned (after two rules of the
    /// library; docs/lwpr-rules.md says where its pruning differs; with the other rule sets
    /// `ln α` is not limited per step and the larger `det D` goes). The default rules. With
    /// the reference's settings they pass the issue's bar on cross2d/10d/20d, seeds 1-10;
    /// with `init_d = 0.5, init_alpha = 1000` they make arm7 fields narrow without end
    /// (605-4,357 fields per torque after 1 epoch).
    #[serde(default)]
    pub(crate) reference_steps: bool,
    /// Input divisors.
    pub norm_in: Vec<f64>,
    /// Output divisors.
    pub norm_out: Vec<f64>,
}

/// Every key [`LwprParams::set_text`] accepts.
pub const LWPR_KEYS: &[&str] = &[
    "init_d",
    "init_alpha",
    "penalty",
    "w_gen",
    "w_prune",
    "init_lambda",
    "final_lambda",
    "tau_lambda",
    "init_s2",
    "add_threshold",
    "meta",
    "meta_rate",
    "diag_only",
    "update_d",
    "kernel",
    "cutoff",
    "max_projections",
    "direction_terms",
    "steps",
    "norm_in",
    "norm_out",
];

macro_rules! setter {
    ($(#[$doc:meta] $name:ident : $t:ty),* $(,)?) => {
        $(#[$doc] #[must_use] pub fn $name(mut self, v: $t) -> Self { self.$name = v; self })*
    };
}

impl LwprParams {
    /// Defaults of the reference library for `n_in` inputs and `n_out` outputs.
    pub fn new(n_in: usize, n_out: usize) -> Self {
        LwprParams {
            n_in,
            n_out,
            init_d: InitD::Spherical(25.0),
            init_alpha: 50.0,
            penalty: 1e-6,
            w_gen: 0.1,
            w_prune: 1.0,
            init_lambda: 0.999,
            final_lambda: 0.99999,
            tau_lambda: 0.9999,
            init_s2: 1e-10,
            add_threshold: 0.5,
            meta: false,
            meta_rate: 250.0,
            diag_only: true,
            update_d: true,
            kernel: Kernel::Gaussian,
            cutoff: 0.001,
            max_projections: n_in,
            direction_terms: false,
            bounded_steps: false,
            reference_steps: true,
            norm_in: vec![1.0; n_in],
            norm_out: vec![1.0; n_out],
        }
    }

    /// `init_d = d·I`.
    #[must_use]
    pub fn init_d(mut self, d: f64) -> Self {
        self.init_d = InitD::Spherical(d);
        self
    }

    /// `init_d = diag(d)`.
    #[must_use]
    pub fn init_d_diagonal(mut self, d: Vec<f64>) -> Self {
        self.init_d = InitD::Diagonal(d);
        self
    }

    /// `init_d` = a full `n×n` matrix (row-major).
    #[must_use]
    pub fn init_d_full(mut self, d: Vec<f64>) -> Self {
        self.init_d = InitD::Full(d);
        self
    }

    setter! {
        /// Sets `init_alpha`.
        init_alpha: f64,
        /// Sets `penalty`.
        penalty: f64,
        /// Sets `w_gen`.
        w_gen: f64,
        /// Sets `w_prune`.
        w_prune: f64,
        /// Sets `init_lambda`.
        init_lambda: f64,
        /// Sets `final_lambda`.
        final_lambda: f64,
        /// Sets `tau_lambda`.
        tau_lambda: f64,
        /// Sets `init_s2`.
        init_s2: f64,
        /// Sets `add_threshold`.
        add_threshold: f64,
        /// Sets `meta`.
        meta: bool,
        /// Sets `meta_rate`.
        meta_rate: f64,
        /// Sets `diag_only`.
        diag_only: bool,
        /// Sets `update_d`.
        update_d: bool,
        /// Sets `kernel`.
        kernel: Kernel,
        /// Sets `cutoff`.
        cutoff: f64,
        /// Sets `max_projections` (1 = LWPR-1).
        max_projections: usize,
        /// Sets `direction_terms`.
        direction_terms: bool,
        /// Sets `norm_in`.
        norm_in: Vec<f64>,
        /// Sets `norm_out`.
        norm_out: Vec<f64>,
    }

    /// Sets the metric-step rules (`steps`).
    #[must_use]
    pub fn steps(mut self, steps: Steps) -> Self {
        self.set_steps(steps);
        self
    }

    fn set_steps(&mut self, steps: Steps) {
        self.bounded_steps = steps == Steps::Bounded;
        self.reference_steps = steps == Steps::Reference;
    }

    /// The metric-step rules (`steps`).
    pub fn step_rules(&self) -> Steps {
        Steps::of(self)
    }

    /// Checks every parameter; the one place where validity is decided.
    pub fn check(&self) -> Result<()> {
        let bad = |name: &str, v: &dyn std::fmt::Display, why: &str| {
            Err(Error::invalid_param(name, v, why))
        };
        if self.n_in == 0 {
            return bad("n_in", &self.n_in, "must be at least 1");
        }
        if self.n_out == 0 {
            return bad("n_out", &self.n_out, "must be at least 1");
        }
        self.initial_metric()?;
        let finite_pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 { Ok(()) } else { bad(name, &v, "must be finite and > 0") }
        };
        finite_pos("init_alpha", self.init_alpha)?;
        finite_pos("init_s2", self.init_s2)?;
        if !(self.penalty.is_finite() && self.penalty >= 0.0) {
            return bad("penalty", &self.penalty, "must be finite and >= 0");
        }
        if !(self.w_gen > 0.0 && self.w_gen < 1.0) {
            return bad("w_gen", &self.w_gen, "must be in (0, 1)");
        }
        if !(self.w_prune > self.w_gen && self.w_prune <= 1.0) {
            return bad("w_prune", &self.w_prune, "must be in (w_gen, 1]");
        }
        for (name, v) in [("init_lambda", self.init_lambda), ("final_lambda", self.final_lambda)] {
            if !(v > 0.0 && v <= 1.0) {
                return bad(name, &v, "must be in (0, 1]");
            }
        }
        if !(0.0..=1.0).contains(&self.tau_lambda) {
            return bad("tau_lambda", &self.tau_lambda, "must be in [0, 1]");
        }
        if !(self.add_threshold > 0.0 && self.add_threshold <= 1.0) {
            return bad("add_threshold", &self.add_threshold, "must be in (0, 1]");
        }
        if !(self.meta_rate.is_finite() && self.meta_rate >= 0.0) {
            return bad("meta_rate", &self.meta_rate, "must be finite and >= 0");
        }
        if !(self.cutoff >= 0.0 && self.cutoff < self.w_gen) {
            return bad("cutoff", &self.cutoff, "must be in [0, w_gen)");
        }
        if !(1..=self.n_in).contains(&self.max_projections) {
            return bad("max_projections", &self.max_projections, "must be in 1..=n_in");
        }
        if self.norm_in.len() != self.n_in {
            return Err(Error::DimensionMismatch {
                what: "norm_in",
                expected: self.n_in,
                got: self.norm_in.len(),
            });
        }
        if self.norm_out.len() != self.n_out {
            return Err(Error::DimensionMismatch {
                what: "norm_out",
                expected: self.n_out,
                got: self.norm_out.len(),
            });
        }
        crate::norm::Normalization::new(self.norm_in.clone(), self.norm_out.clone())?;
        Ok(())
    }

    /// The metric of a new field built from `init_d` (full unless `diag_only`).
    pub fn initial_metric(&self) -> Result<Metric> {
        let n = self.n_in;
        let m = match &self.init_d {
            InitD::Spherical(d) => Metric::diagonal(&vec![*d; n])?,
            InitD::Diagonal(d) => {
                if d.len() != n {
                    return Err(Error::DimensionMismatch {
                        what: "init_d",
                        expected: n,
                        got: d.len(),
                    });
                }
                Metric::diagonal(d)?
            }
            InitD::Full(d) => {
                if self.diag_only {
                    let diag: Vec<f64> = (0..n.min(d.len()))
                        .map(|i| d.get(i * n + i).copied().unwrap_or(f64::NAN))
                        .collect();
                    if d.len() != n * n {
                        return Err(Error::DimensionMismatch {
                            what: "init_d",
                            expected: n * n,
                            got: d.len(),
                        });
                    }
                    Metric::diagonal(&diag)?
                } else {
                    Metric::full(d, n)?
                }
            }
        };
        Ok(if self.diag_only { m } else { m.to_full() })
    }

    /// Validates and builds the model.
    pub fn build(self) -> Result<crate::Lwpr> {
        crate::Lwpr::new(self)
    }
}

impl ParamText for LwprParams {
    fn set_text(&mut self, key: &str, value: &str) -> Result<()> {
        let f = || parse::f64_value(key, value);
        let b = || parse::bool_value(key, value);
        match key {
            "init_d" => {
                let v = parse::f64_list(key, value)?;
                self.init_d = match v.len() {
                    1 => InitD::Spherical(v[0]),
                    n if n == self.n_in => InitD::Diagonal(v),
                    _ => InitD::Full(v),
                };
            }
            "init_alpha" => self.init_alpha = f()?,
            "penalty" => self.penalty = f()?,
            "w_gen" => self.w_gen = f()?,
            "w_prune" => self.w_prune = f()?,
            "init_lambda" => self.init_lambda = f()?,
            "final_lambda" => self.final_lambda = f()?,
            "tau_lambda" => self.tau_lambda = f()?,
            "init_s2" => self.init_s2 = f()?,
            "add_threshold" => self.add_threshold = f()?,
            "meta" => self.meta = b()?,
            "meta_rate" => self.meta_rate = f()?,
            "diag_only" => self.diag_only = b()?,
            "update_d" => self.update_d = b()?,
            "kernel" => {
                self.kernel = Kernel::parse(value).ok_or_else(|| {
                    Error::invalid_param(key, value, "expected gaussian or bisquare")
                })?
            }
            "cutoff" => self.cutoff = f()?,
            "max_projections" => self.max_projections = parse::usize_value(key, value)?,
            "direction_terms" => self.direction_terms = b()?,
            "steps" => {
                let steps = Steps::parse(value).ok_or_else(|| {
                    Error::invalid_param(key, value, "expected reference, guarded or bounded")
                })?;
                self.set_steps(steps);
            }
            "norm_in" => self.norm_in = broadcast(key, parse::f64_list(key, value)?, self.n_in)?,
            "norm_out" => self.norm_out = broadcast(key, parse::f64_list(key, value)?, self.n_out)?,
            _ => return Err(parse::unknown(key, LWPR_KEYS)),
        }
        Ok(())
    }

    fn keys(&self) -> &'static [&'static str] {
        LWPR_KEYS
    }
}

/// A list of one value stands for that value in every dimension.
pub(crate) fn broadcast(key: &str, v: Vec<f64>, n: usize) -> Result<Vec<f64>> {
    match v.len() {
        1 => Ok(vec![v[0]; n]),
        len if len == n => Ok(v),
        len => Err(Error::DimensionMismatch {
            what: if key == "norm_in" { "norm_in" } else { "norm_out" },
            expected: n,
            got: len,
        }),
    }
}
