//! Parameters shared by the memory-based learners (LWR and LWPLS).

use crate::error::{Error, Result};
use crate::kernel::Kernel;
use crate::learner::parse;
use serde::{Deserialize, Serialize};

/// How neighbours are found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum IndexMode {
    /// A k-d tree when the input dimension is at most 8 (where it wins), else brute force.
    #[default]
    Auto,
    /// A k-d tree whenever the dimension allows (up to [`crate::index::MAX_TREE_DIM`]).
    Tree,
    /// Always scan every stored sample.
    Brute,
}

impl IndexMode {
    /// Parses `auto`, `tree` or `brute`.
    pub fn parse(s: &str) -> Option<IndexMode> {
        match s.to_ascii_lowercase().as_str() {
            "auto" => Some(IndexMode::Auto),
            "tree" | "kdtree" => Some(IndexMode::Tree),
            "brute" => Some(IndexMode::Brute),
            _ => None,
        }
    }

    /// Whether a tree is used for input dimension `n`.
    pub fn uses_tree(self, n: usize) -> bool {
        match self {
            IndexMode::Auto => n <= 8,
            IndexMode::Tree => n <= crate::index::MAX_TREE_DIM,
            IndexMode::Brute => false,
        }
    }
}

/// Default of [`LocalParams::cv_folds`].
pub const DEFAULT_CV_FOLDS: usize = 10;

/// The default bandwidth grid: `h = 2^(k/2)` for `k = −10..=24` (1/32 … 4096), i.e. kernel
/// widths from 5.7 down to 1/64 input standard deviations in steps of √2. The wide end
/// matters for data that fill their space thinly (arm7: 21 inputs, blocked
/// cross-validation picks h ≈ 0.1-0.25).
pub fn default_h_grid() -> Vec<f64> {
    (-10..=24).map(|k| 2f64.powf(k as f64 / 2.0)).collect()
}

/// Parameters of a memory-based learner, with the names `--set` and Python use.
///
/// | key | default | meaning |
/// |---|---|---|
/// | `h` | 1 | metric scale: `D = h·diag(1/σ²)`; used as is when `loo = false` |
/// | `kernel` | `gaussian` | `gaussian` (`exp(−q/2)`) or `bisquare` |
/// | `cutoff` | 1e-4 | samples with weight ≤ cutoff are ignored (0: use all) |
/// | `ridge` | 1 | ridge on the local slopes, as a virtual weight (LWR only) |
/// | `h_grid` | `2^(k/2)`, k = −10..24 | candidate `h` of the cross-validation search |
/// | `loo` | true | select `h` by cross-validation (`cv_folds`) in `finish_training` |
/// | `loo_points` | 2000 | leave-one-out residuals at a seeded subset this large (0: all) |
/// | `cv_folds` | 10 | blocked cross-validation: cut the stored record into this many contiguous segments (storage order) and predict each residual from the other segments; 0 or 1: leave-one-out |
/// | `loo_block` | 0 | with `cv_folds` ≤ 1: also leave out the samples stored within ± this many positions |
/// | `loo_descent` | 0 | steps of gradient descent on every diagonal coefficient of `D` after the `h` search |
/// | `index` | `auto` | `auto`, `tree` or `brute` |
/// | `seed` | 0 | seed of the leave-one-out subset |
/// | `norm_in`, `norm_out` | 1 | divisors of inputs and outputs (comma lists) |
///
/// ```
/// use lwl::local_params::LocalParams;
/// use lwl::learner::ParamText;
/// let mut p = LocalParams::new(2, 1).h(50.0).loo(false);
/// p.set_text("cutoff", "0.001").unwrap();
/// assert!(p.check().is_ok());
/// assert!(LocalParams::new(2, 1).h(-1.0).check().is_err());
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LocalParams {
    /// Input dimension.
    pub n_in: usize,
    /// Output dimension.
    pub n_out: usize,
    /// Metric scale `h` of `D = h·diag(1/σ²)`.
    pub h: f64,
    /// Weighting kernel.
    pub kernel: Kernel,
    /// Weight cutoff.
    pub cutoff: f64,
    /// Ridge on the local slopes (a virtual weight; see [`crate::lwr`]).
    pub ridge: f64,
    /// Candidates of the leave-one-out search.
    pub h_grid: Vec<f64>,
    /// Whether `finish_training` selects `h` by leave-one-out.
    pub loo: bool,
    /// Size of the leave-one-out subset (0: every stored sample).
    pub loo_points: usize,
    /// Blocked cross-validation folds: the stored record, in storage order, is cut into
    /// this many contiguous segments, and each residual of the search is predicted from the
    /// samples outside its own segment. On data recorded along a trajectory this is the
    /// cross-validation that generalises to a new trajectory; on samples in random order
    /// it is plain k-fold cross-validation. 0 or 1: leave-one-out (with `loo_block`).
    #[serde(default)]
    pub cv_folds: usize,
    /// With `cv_folds` ≤ 1: half-width of the block of storage positions left out with
    /// each sample (0: plain leave-one-out). Samples recorded in temporal order have near-copies next to them,
    /// which makes plain leave-one-out choose far too narrow kernels.
    pub loo_block: usize,
    /// Steps of leave-one-out gradient descent on all diagonal coefficients of `D`
    /// (0: only the `h` search).
    pub loo_descent: usize,
    /// Neighbour search.
    pub index: IndexMode,
    /// Seed of the leave-one-out subset.
    pub seed: u64,
    /// Input divisors.
    pub norm_in: Vec<f64>,
    /// Output divisors.
    pub norm_out: Vec<f64>,
}

const KEYS: &[&str] = &[
    "h",
    "kernel",
    "cutoff",
    "ridge",
    "h_grid",
    "loo",
    "loo_points",
    "cv_folds",
    "loo_block",
    "loo_descent",
    "index",
    "seed",
    "norm_in",
    "norm_out",
];

impl LocalParams {
    /// Defaults for `n_in` inputs and `n_out` outputs.
    pub fn new(n_in: usize, n_out: usize) -> Self {
        LocalParams {
            n_in,
            n_out,
            h: 1.0,
            kernel: Kernel::Gaussian,
            cutoff: 1e-4,
            ridge: 1.0,
            h_grid: default_h_grid(),
            loo: true,
            loo_points: 2000,
            cv_folds: DEFAULT_CV_FOLDS,
            loo_block: 0,
            loo_descent: 0,
            index: IndexMode::Auto,
            seed: 0,
            norm_in: vec![1.0; n_in],
            norm_out: vec![1.0; n_out],
        }
    }

    /// Sets `h`.
    pub fn h(mut self, h: f64) -> Self {
        self.h = h;
        self
    }
    /// Sets the kernel.
    pub fn kernel(mut self, k: Kernel) -> Self {
        self.kernel = k;
        self
    }
    /// Sets the weight cutoff.
    pub fn cutoff(mut self, c: f64) -> Self {
        self.cutoff = c;
        self
    }
    /// Sets the ridge.
    pub fn ridge(mut self, r: f64) -> Self {
        self.ridge = r;
        self
    }
    /// Sets the leave-one-out grid.
    pub fn h_grid(mut self, g: Vec<f64>) -> Self {
        self.h_grid = g;
        self
    }
    /// Turns the leave-one-out search on or off.
    pub fn loo(mut self, on: bool) -> Self {
        self.loo = on;
        self
    }
    /// Sets the leave-one-out subset size (0: all samples).
    pub fn loo_points(mut self, n: usize) -> Self {
        self.loo_points = n;
        self
    }
    /// Sets the number of contiguous cross-validation folds (0 or 1: leave-one-out).
    pub fn cv_folds(mut self, k: usize) -> Self {
        self.cv_folds = k;
        self
    }
    /// Sets the half-width of the left-out block (0: leave one out).
    pub fn loo_block(mut self, n: usize) -> Self {
        self.loo_block = n;
        self
    }
    /// Sets the number of descent steps on the diagonal of `D` (0: none).
    pub fn loo_descent(mut self, n: usize) -> Self {
        self.loo_descent = n;
        self
    }
    /// Sets the neighbour search.
    pub fn index(mut self, m: IndexMode) -> Self {
        self.index = m;
        self
    }
    /// Sets the seed.
    pub fn seed(mut self, s: u64) -> Self {
        self.seed = s;
        self
    }
    /// Sets the input divisors.
    pub fn norm_in(mut self, v: Vec<f64>) -> Self {
        self.norm_in = v;
        self
    }
    /// Sets the output divisors.
    pub fn norm_out(mut self, v: Vec<f64>) -> Self {
        self.norm_out = v;
        self
    }

    /// Every range check, in one place.
    pub fn check(&self) -> Result<()> {
        if self.n_in == 0 || self.n_out == 0 {
            return Err(Error::invalid_param(
                "n_in/n_out",
                format!("{}/{}", self.n_in, self.n_out),
                "need at least one input and one output",
            ));
        }
        if !(self.h.is_finite() && self.h > 0.0) {
            return Err(Error::invalid_param("h", self.h, "must be finite and > 0"));
        }
        if !(self.cutoff.is_finite() && (0.0..1.0).contains(&self.cutoff)) {
            return Err(Error::invalid_param("cutoff", self.cutoff, "must be in [0, 1)"));
        }
        if !(self.ridge.is_finite() && self.ridge >= 0.0) {
            return Err(Error::invalid_param("ridge", self.ridge, "must be finite and >= 0"));
        }
        if self.h_grid.is_empty() {
            return Err(Error::invalid_param("h_grid", "[]", "needs at least one value"));
        }
        if let Some(h) = self.h_grid.iter().find(|h| !(h.is_finite() && **h > 0.0)) {
            return Err(Error::invalid_param("h_grid", h, "every value must be finite and > 0"));
        }
        for (name, v, n) in
            [("norm_in", &self.norm_in, self.n_in), ("norm_out", &self.norm_out, self.n_out)]
        {
            if v.len() != n {
                return Err(Error::invalid_param(
                    name,
                    format!("{} values", v.len()),
                    format!("needs {n} values"),
                ));
            }
            if let Some(s) = v.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
                return Err(Error::invalid_param(name, s, "every entry must be finite and > 0"));
            }
        }
        Ok(())
    }

    /// Sets `key` from text (see the table above).
    pub fn set_text(&mut self, key: &str, value: &str) -> Result<()> {
        match key {
            "h" => self.h = parse::f64_value(key, value)?,
            "kernel" => {
                self.kernel = Kernel::parse(value).ok_or_else(|| {
                    Error::invalid_param(key, value, "expected gaussian or bisquare")
                })?
            }
            "cutoff" => self.cutoff = parse::f64_value(key, value)?,
            "ridge" => self.ridge = parse::f64_value(key, value)?,
            "h_grid" => self.h_grid = parse::f64_list(key, value)?,
            "loo" => self.loo = parse::bool_value(key, value)?,
            "loo_points" => self.loo_points = parse::usize_value(key, value)?,
            "cv_folds" => self.cv_folds = parse::usize_value(key, value)?,
            "loo_block" => self.loo_block = parse::usize_value(key, value)?,
            "loo_descent" => self.loo_descent = parse::usize_value(key, value)?,
            "index" => {
                self.index = IndexMode::parse(value).ok_or_else(|| {
                    Error::invalid_param(key, value, "expected auto, tree or brute")
                })?
            }
            "seed" => {
                self.seed = value
                    .trim()
                    .parse()
                    .map_err(|_| Error::invalid_param(key, value, "expected an integer"))?
            }
            "norm_in" => self.norm_in = parse::f64_list(key, value)?,
            "norm_out" => self.norm_out = parse::f64_list(key, value)?,
            _ => return Err(parse::unknown(key, KEYS)),
        }
        Ok(())
    }

    /// The keys [`LocalParams::set_text`] accepts.
    pub fn keys() -> &'static [&'static str] {
        KEYS
    }
}
