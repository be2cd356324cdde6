//! Batch projection regression (LWPR paper, Table 1): PLS, PCR and the two covariant
//! projection regressions CPR1 and CPR2, optionally with sample weights (which is how
//! LWPLS, eq. 4 of the overview paper, uses PLS).
//!
//! All four fit a linear model as a sum of univariate regressions along projections
//! `u_i`: with `Z₀ = X − x̄` and `res₀ = y − ȳ` (weighted means; Table 1 assumes mean-zero
//! data), for `i = 1..k`
//!
//! * PLS: `u = Zᵀ W res`;
//! * PCR: `u` = leading eigenvector of `Zᵀ W Z`;
//! * CPR: `u` = leading eigenvector of `Z_tᵀ W Z_t`, where `Z_t` scales row `k` of `Z` by
//!   `T_kk`. Table 1 writes `X_res T` but defines `T_kk` per *sample*, so `T` must act on
//!   the rows. CPR2: `T_kk = ‖z_k‖⁻¹ (|res_k|/‖z_k‖)^p`. CPR1: `T_kk = (|res_k|/‖z_k‖)^p`
//!   applied to the *sphered* data `z_k ⊘ σ` (σ = per-input standard deviation of `Z`; a
//!   scalar σ, as the formula's notation suggests, would not change the eigenvector, so
//!   the per-input reading is the one that "spheres the input data"); its direction is
//!   mapped back to input space, `u = v ⊘ σ`;
//!
//! then `s = Z u`, `β = sᵀW res / sᵀW s`, `p = Zᵀ W s / sᵀW s`, `res ← res − sβ`,
//! `Z ← Z − s pᵀ`. A query is projected the same way (eq. 4d). Directions are stored with
//! unit length (predictions do not depend on it).
//!
//! Stopping: a fixed count, or eq. 5 — a projection after the first is kept only while it
//! lowers the weighted squared residual by the ratio `φ` (`res_i²/res_{i−1}² < φ`); the
//! first is always kept. Projections also stop when `Z` has no variance left.

use crate::error::{Error, Result, check_finite, check_len};
use crate::linalg::leading_eigenvector;

/// How a projection direction is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Partial least squares: the direction of maximal correlation with the residual.
    Pls,
    /// Principal component regression: the leading principal component of the inputs.
    Pcr,
    /// Covariant projection regression, weighting scheme 1 (sphered, slope-weighted).
    Cpr1,
    /// Covariant projection regression, weighting scheme 2 (unit sphere, slope-weighted).
    Cpr2,
}

impl Method {
    /// All four, in Table 1's order.
    pub const ALL: [Method; 4] = [Method::Pls, Method::Pcr, Method::Cpr1, Method::Cpr2];

    /// Short name.
    pub fn name(self) -> &'static str {
        match self {
            Method::Pls => "PLS",
            Method::Pcr => "PCR",
            Method::Cpr1 => "CPR1",
            Method::Cpr2 => "CPR2",
        }
    }
}

/// When to stop adding projections.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stop {
    /// Exactly this many (fewer if the inputs run out of variance).
    Fixed(usize),
    /// Eq. 5 with ratio `phi`, at most `max` projections.
    Ratio {
        /// The ratio `φ ∈ (0, 1]`.
        phi: f64,
        /// Upper bound on the count.
        max: usize,
    },
}

/// A fitted projection regression.
///
/// ```
/// use lwl::projection::{fit, Method, Stop};
/// // y = 2·x₁ − x₂ on four samples.
/// let x = [1.0, 0.0, 0.0, 1.0, 1.0, 1.0, -1.0, 2.0];
/// let y = [2.0, -1.0, 1.0, -4.0];
/// let m = fit(Method::Pls, &x, 2, &y, None, Stop::Fixed(2), 4.0).unwrap();
/// assert!((m.predict(&[3.0, 1.0]) - 5.0).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ProjectionModel {
    n: usize,
    x_mean: Vec<f64>,
    y_mean: f64,
    u: Vec<f64>,
    p: Vec<f64>,
    beta: Vec<f64>,
    sse: Vec<f64>,
}

/// Reusable buffers of a fit: [`fit_into`] with the same workspace and model allocates
/// only while its buffers grow to the largest problem seen (LWPLS fits one model per query).
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    w: Vec<f64>,
    z: Vec<f64>,
    res: Vec<f64>,
    u: Vec<f64>,
    s: Vec<f64>,
    m: Vec<f64>,
    p: Vec<f64>,
    sigma: Vec<f64>,
}

/// Fits `method` to row-major `x` (`n` columns) and `y`, with optional non-negative
/// sample `weights`; `power` is the CPR exponent `p` (4 in the paper).
pub fn fit(
    method: Method,
    x: &[f64],
    n: usize,
    y: &[f64],
    weights: Option<&[f64]>,
    stop: Stop,
    power: f64,
) -> Result<ProjectionModel> {
    fit_ridge(method, x, n, y, weights, stop, power, 0.0)
}

/// [`fit`] with each univariate regression shrunk by a ridge: `β = sᵀW res / (sᵀW s + ridge)`
/// (directions are unit vectors, so `ridge` penalises the slope `β` along each one).
pub fn fit_ridge(
    method: Method,
    x: &[f64],
    n: usize,
    y: &[f64],
    weights: Option<&[f64]>,
    stop: Stop,
    power: f64,
    ridge: f64,
) -> Result<ProjectionModel> {
    let mut model = ProjectionModel::default();
    fit_into(&mut model, &mut Workspace::default(), method, x, n, y, weights, stop, power, ridge)?;
    Ok(model)
}

/// [`fit_ridge`] into an existing `model`, with the buffers of `ws`: the same result, bit
/// for bit, without allocating once the buffers are large enough. On error (checked before
/// anything is written) `model` is unchanged.
///
/// ```
/// use lwl::projection::{fit_into, fit_ridge, Method, ProjectionModel, Stop, Workspace};
/// let x = [1.0, 0.0, 0.0, 1.0, 1.0, 1.0, -1.0, 2.0];
/// let y = [2.0, -1.0, 1.0, -4.0];
/// let (mut m, mut ws) = (ProjectionModel::default(), Workspace::default());
/// fit_into(&mut m, &mut ws, Method::Pls, &x, 2, &y, None, Stop::Fixed(1), 4.0, 0.1).unwrap();
/// assert_eq!(m, fit_ridge(Method::Pls, &x, 2, &y, None, Stop::Fixed(1), 4.0, 0.1).unwrap());
/// ```
pub fn fit_into(
    model: &mut ProjectionModel,
    ws: &mut Workspace,
    method: Method,
    x: &[f64],
    n: usize,
    y: &[f64],
    weights: Option<&[f64]>,
    stop: Stop,
    power: f64,
    ridge: f64,
) -> Result<()> {
    let rows = y.len();
    if rows == 0 || n == 0 {
        return Err(Error::Empty("projection regression needs samples and inputs".into()));
    }
    check_len("x", x.len(), rows * n)?;
    check_finite("x", x)?;
    check_finite("y", y)?;
    if let Some(w) = weights {
        check_len("weights", w.len(), rows)?;
        check_finite("weights", w)?;
        if let Some(v) = w.iter().find(|v| **v < 0.0) {
            return Err(Error::invalid_param("weights", v, "must be >= 0"));
        }
    }
    if !(ridge.is_finite() && ridge >= 0.0) {
        return Err(Error::invalid_param("ridge", ridge, "must be finite and >= 0"));
    }
    if !(power.is_finite() && power >= 0.0) {
        return Err(Error::invalid_param("power", power, "must be finite and >= 0"));
    }
    let (max, phi) = match stop {
        Stop::Fixed(k) => (k, None),
        Stop::Ratio { phi, max } => {
            if !(phi > 0.0 && phi <= 1.0) {
                return Err(Error::invalid_param("phi", phi, "must be in (0, 1]"));
            }
            (max, Some(phi))
        }
    };
    let sw: f64 = weights.map_or(rows as f64, |w| w.iter().sum());
    if !(sw > 0.0) {
        return Err(Error::Empty("all sample weights are zero".into()));
    }
    let Workspace { w, z, res, u, s, m, p, sigma } = ws;
    w.clear();
    match weights {
        Some(v) => w.extend_from_slice(v),
        None => w.resize(rows, 1.0),
    }
    let w = &w[..];
    model.n = n;
    model.x_mean.clear();
    model.x_mean.resize(n, 0.0);
    let mut y_mean = 0.0;
    for k in 0..rows {
        for j in 0..n {
            model.x_mean[j] += w[k] * x[k * n + j];
        }
        y_mean += w[k] * y[k];
    }
    model.x_mean.iter_mut().for_each(|v| *v /= sw);
    y_mean /= sw;
    model.y_mean = y_mean;
    // Row by row (no per-element division: this runs once per output per LWPLS query).
    z.clear();
    for row in x.chunks_exact(n) {
        z.extend(row.iter().zip(&model.x_mean).map(|(v, m)| v - m));
    }
    res.clear();
    res.extend(y.iter().map(|v| v - y_mean));
    let wss = |r: &[f64]| (0..rows).map(|k| w[k] * r[k] * r[k]).sum::<f64>();
    let mut total_var = 0.0;
    for (zk, &wk) in z.chunks_exact(n).zip(w) {
        for v in zk {
            total_var += wk * v * v;
        }
    }
    model.u.clear();
    model.p.clear();
    model.beta.clear();
    model.sse.clear();
    model.sse.push(wss(res));
    u.clear();
    u.resize(n, 0.0);
    s.clear();
    s.resize(rows, 0.0);
    m.clear();
    m.resize(n * n, 0.0);
    p.clear();
    p.resize(n, 0.0);
    for i in 0..max.min(n) {
        direction(method, z, n, res, w, power, u, m, sigma);
        let norm = u.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm > 0.0) {
            break;
        }
        u.iter_mut().for_each(|v| *v /= norm);
        for k in 0..rows {
            s[k] = (0..n).map(|j| z[k * n + j] * u[j]).sum();
        }
        let sws = wss(s);
        if !(sws > 1e-14 * total_var) {
            break;
        }
        let beta = (0..rows).map(|k| w[k] * s[k] * res[k]).sum::<f64>() / (sws + ridge);
        let sse_new: f64 = (0..rows).map(|k| w[k] * (res[k] - s[k] * beta).powi(2)).sum();
        let sse_old = *model.sse.last().unwrap_or(&0.0);
        if let Some(phi) = phi
            && i > 0
            && !(sse_new < phi * sse_old)
        {
            break;
        }
        p.iter_mut().for_each(|v| *v = 0.0);
        for k in 0..rows {
            for j in 0..n {
                p[j] += w[k] * s[k] * z[k * n + j];
            }
        }
        p.iter_mut().for_each(|v| *v /= sws);
        for k in 0..rows {
            res[k] -= s[k] * beta;
            for j in 0..n {
                z[k * n + j] -= s[k] * p[j];
            }
        }
        model.u.extend_from_slice(u);
        model.p.extend_from_slice(p);
        model.beta.push(beta);
        model.sse.push(sse_new);
        if sse_new == 0.0 {
            break;
        }
    }
    Ok(())
}

/// The unnormalised direction of the next projection into `u`.
fn direction(
    method: Method,
    z: &[f64],
    n: usize,
    res: &[f64],
    w: &[f64],
    power: f64,
    u: &mut [f64],
    m: &mut [f64],
    sigma: &mut Vec<f64>,
) {
    let rows = res.len();
    if method == Method::Pls {
        u.iter_mut().for_each(|v| *v = 0.0);
        for k in 0..rows {
            for j in 0..n {
                u[j] += w[k] * z[k * n + j] * res[k];
            }
        }
        return;
    }
    // CPR1 spheres by the per-input standard deviation of Z.
    sigma.clear();
    if method == Method::Cpr1 {
        let sw: f64 = w.iter().sum();
        sigma.extend((0..n).map(|j| {
            let v = (0..rows).map(|k| w[k] * z[k * n + j].powi(2)).sum::<f64>() / sw;
            if v > 0.0 { v.sqrt() } else { 1.0 }
        }));
    } else {
        sigma.resize(n, 1.0);
    }
    m.iter_mut().for_each(|v| *v = 0.0);
    for k in 0..rows {
        let zk = &z[k * n..(k + 1) * n];
        let norm = zk.iter().map(|v| v * v).sum::<f64>().sqrt();
        let t = match method {
            Method::Pcr => 1.0,
            _ if norm == 0.0 => 0.0,
            Method::Cpr1 => (res[k].abs() / norm).powf(power),
            _ => (res[k].abs() / norm).powf(power) / norm,
        };
        let f = w[k] * t * t;
        if f == 0.0 || !f.is_finite() {
            continue;
        }
        for a in 0..n {
            let za = zk[a] / sigma[a];
            for b in 0..=a {
                m[a * n + b] += f * za * zk[b] / sigma[b];
            }
        }
    }
    for a in 0..n {
        for b in 0..a {
            m[b * n + a] = m[a * n + b];
        }
    }
    leading_eigenvector(m, n, u);
    for (v, s) in u.iter_mut().zip(sigma.iter()) {
        *v /= s;
    }
}

impl ProjectionModel {
    /// Input dimension.
    pub fn n_in(&self) -> usize {
        self.n
    }

    /// Number of projections fitted.
    pub fn n_projections(&self) -> usize {
        self.beta.len()
    }

    /// Unit direction `u_i` of projection `i`.
    pub fn direction(&self, i: usize) -> &[f64] {
        &self.u[i * self.n..(i + 1) * self.n]
    }

    /// Regression coefficients `β_i`.
    pub fn beta(&self) -> &[f64] {
        &self.beta
    }

    /// Weighted squared residuals after `0, 1, …, r` projections.
    pub fn residual_sse(&self) -> &[f64] {
        &self.sse
    }

    /// Prediction with all projections (eq. 4d).
    pub fn predict(&self, x: &[f64]) -> f64 {
        self.predict_k(x, self.n_projections())
    }

    /// Prediction with the first `k` projections (each projection depends only on the
    /// ones before it, so this equals a fit with `k` projections).
    pub fn predict_k(&self, x: &[f64], k: usize) -> f64 {
        let mut z: [f64; 64] = [0.0; 64];
        let mut heap;
        let z: &mut [f64] = if self.n <= 64 {
            &mut z[..self.n]
        } else {
            heap = vec![0.0; self.n];
            &mut heap
        };
        for (zj, xj) in z.iter_mut().zip(x) {
            *zj = *xj;
        }
        self.predict_in_place(z, k)
    }

    /// Prediction with the first `k` projections from `z`, which holds the query on entry
    /// and is used as scratch (no allocation for any input dimension).
    pub fn predict_in_place(&self, z: &mut [f64], k: usize) -> f64 {
        for (zj, mj) in z.iter_mut().zip(&self.x_mean) {
            *zj -= mj;
        }
        let mut y = self.y_mean;
        for i in 0..k.min(self.n_projections()) {
            let u = self.direction(i);
            let s: f64 = z.iter().zip(u).map(|(a, b)| a * b).sum();
            y += s * self.beta[i];
            for (zj, pj) in z.iter_mut().zip(&self.p[i * self.n..(i + 1) * self.n]) {
                *zj -= s * pj;
            }
        }
        y
    }

    /// The slope of the (affine) prediction, `∂ŷ/∂x`.
    pub fn slope(&self) -> Vec<f64> {
        let mut g = vec![0.0; self.n];
        self.slope_into(&mut g);
        g
    }

    /// [`ProjectionModel::slope`] into `g` (length `n_in`), without allocating: with
    /// `s_i = u_iᵀz_i`, `z_{i+1} = z_i − s_i p_i` and `ŷ = ȳ + Σ β_i s_i`, the gradient
    /// with respect to `z_i` obeys `a_i = β_i u_i + a_{i+1} − u_i (p_iᵀ a_{i+1})`,
    /// `a_k = 0`, and the slope is `a_0` (reverse accumulation through the deflations).
    pub fn slope_into(&self, g: &mut [f64]) {
        let n = self.n;
        g.iter_mut().for_each(|v| *v = 0.0);
        for i in (0..self.n_projections()).rev() {
            let (u, p) = (self.direction(i), &self.p[i * n..(i + 1) * n]);
            let pa: f64 = p.iter().zip(g.iter()).map(|(a, b)| a * b).sum();
            for (gj, uj) in g.iter_mut().zip(u) {
                *gj += (self.beta[i] - pa) * uj;
            }
        }
    }
}
