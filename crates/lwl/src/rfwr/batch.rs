//! Batch references for one receptive field: the weighted (ridge) regression of eq. 7, the
//! penalised leave-one-out cost of eqs. 11-12 and its exact gradients with respect to `M`
//! and `r`. The incremental learner approximates these; the tests check the incremental
//! pieces against them and these against explicit refits and finite differences.
//!
//! With `A = Σ_i w_i x̃_i x̃_iᵀ + diag(r²)`, `P = A⁻¹`, `β = P Σ_i w_i x̃_i y_iᵀ`,
//! `e_i = y_i - βᵀx̃_i`, `h_i = w_i x̃_iᵀPx̃_i`, `ε_i = e_i/(1-h_i)`:
//!
//! `J = (1/W) Σ_i w_i ‖ε_i‖² + γ Σ D_kl²`, and, with `H = Σ_i w_i x̃_i ε_iᵀ/(1-h_i)`,
//! `R = Σ_i w_i² ‖ε_i‖² x̃_i x̃_iᵀ/(1-h_i)`,
//!
//! `∂J/∂w_j = (1/W)[-J1 + ‖ε_j‖²(1 + 2h_j/(1-h_j)) - 2(P x̃_j e_jᵀ)⊗H - 2(P x̃_j x̃_jᵀ P)⊗R]`,
//! `∂J/∂(r_i²) = (1/W)[2 (P e_i β_iᵀ)⊗H - 2 (P e_i e_iᵀ P)⊗R]`.
//!
//! Eq. 17 is the incremental form of the first line (with `e_cv ≈ ε`, `h² ≈ 0`), eq. 21 of
//! the second.

use crate::error::{Error, Result};
use crate::kernel::Kernel;
use crate::metric::{Metric, Penalty};

/// One field's batch problem: centre, metric, kernel, ridge, penalty and data.
#[derive(Debug, Clone)]
pub struct BatchProblem<'a> {
    /// Centre `c`.
    pub c: &'a [f64],
    /// Metric `D = MᵀM`.
    pub metric: &'a Metric,
    /// Kernel.
    pub kernel: Kernel,
    /// Ridge `r` for the `n + 1` entries of `x̃` (constant last).
    pub ridge: &'a [f64],
    /// Penalty `γ P(D)`.
    pub penalty: Penalty,
    /// Inputs, row-major with `n` columns.
    pub x: &'a [f64],
    /// Outputs, row-major with `m` columns.
    pub y: &'a [f64],
    /// Number of outputs.
    pub m: usize,
}

/// The weighted ridge regression of a [`BatchProblem`].
#[derive(Debug, Clone)]
pub struct BatchFit {
    /// Weight of every sample.
    pub w: Vec<f64>,
    /// `P = A⁻¹`, `(n+1)²` row-major.
    pub p: Vec<f64>,
    /// `β`, `(n+1) × m` row-major.
    pub beta: Vec<f64>,
    /// Residuals `e_i` of the full fit, row-major.
    pub e: Vec<f64>,
    /// Leverages `h_i`.
    pub h: Vec<f64>,
    /// `W = Σ w_i`.
    pub w_sum: f64,
}

impl BatchProblem<'_> {
    fn n(&self) -> usize {
        self.c.len()
    }

    fn rows(&self) -> usize {
        self.y.len() / self.m
    }

    fn tilde(&self, i: usize, out: &mut [f64]) {
        let n = self.n();
        for k in 0..n {
            out[k] = self.x[i * n + k] - self.c[k];
        }
        out[n] = 1.0;
    }

    /// Solves eq. 7 with the ridge prior, optionally leaving sample `skip` out.
    pub fn fit(&self, skip: Option<usize>) -> Result<BatchFit> {
        let n1 = self.n() + 1;
        let m = self.m;
        let rows = self.rows();
        let mut a = vec![0.0; n1 * n1];
        let mut b = vec![0.0; n1 * m];
        for i in 0..n1 {
            a[i * n1 + i] = self.ridge[i] * self.ridge[i];
        }
        let mut xt = vec![0.0; n1];
        let mut w = vec![0.0; rows];
        for i in 0..rows {
            self.tilde(i, &mut xt);
            w[i] = self.kernel.weight(self.metric.quad(&xt[..n1 - 1]));
            if skip == Some(i) {
                continue;
            }
            for r in 0..n1 {
                for s in 0..n1 {
                    a[r * n1 + s] += w[i] * xt[r] * xt[s];
                }
                for j in 0..m {
                    b[r * m + j] += w[i] * xt[r] * self.y[i * m + j];
                }
            }
        }
        let p = invert(&a, n1)?;
        let mut beta = vec![0.0; n1 * m];
        for r in 0..n1 {
            for j in 0..m {
                beta[r * m + j] = (0..n1).map(|s| p[r * n1 + s] * b[s * m + j]).sum();
            }
        }
        let mut e = vec![0.0; rows * m];
        let mut h = vec![0.0; rows];
        for i in 0..rows {
            self.tilde(i, &mut xt);
            for j in 0..m {
                let pred: f64 = (0..n1).map(|r| xt[r] * beta[r * m + j]).sum();
                e[i * m + j] = self.y[i * m + j] - pred;
            }
            h[i] = w[i] * quad(&p, &xt, &xt, n1);
        }
        let w_sum = w.iter().sum();
        Ok(BatchFit { w, p, beta, e, h, w_sum })
    }

    /// `J1 = (1/W) Σ w_i ‖e_i‖²/(1-h_i)²`, the closed form of eq. 11.
    pub fn loo_cost(&self) -> Result<f64> {
        let f = self.fit(None)?;
        let m = self.m;
        let mut s = 0.0;
        for i in 0..self.rows() {
            let e2: f64 = f.e[i * m..(i + 1) * m].iter().map(|v| v * v).sum();
            s += f.w[i] * e2 / (1.0 - f.h[i]).powi(2);
        }
        Ok(s / f.w_sum)
    }

    /// `(1/W) Σ w_i ‖y_i - ŷ_{i,-i}‖²` by refitting without each sample (eq. 10).
    pub fn loo_cost_by_refits(&self) -> Result<f64> {
        let n1 = self.n() + 1;
        let m = self.m;
        let mut xt = vec![0.0; n1];
        let (mut s, mut w_sum) = (0.0, 0.0);
        for i in 0..self.rows() {
            let f = self.fit(Some(i))?;
            self.tilde(i, &mut xt);
            for j in 0..m {
                let pred: f64 = (0..n1).map(|r| xt[r] * f.beta[r * m + j]).sum();
                s += f.w[i] * (self.y[i * m + j] - pred).powi(2);
            }
            w_sum += f.w[i];
        }
        Ok(s / w_sum)
    }

    /// The penalised cost of eq. 12.
    pub fn cost(&self) -> Result<f64> {
        Ok(self.loo_cost()? + self.penalty.value(self.metric))
    }

    /// The traces `H` and `R` of the module docs for the full fit.
    fn traces(&self, f: &BatchFit) -> (Vec<f64>, Vec<f64>) {
        let n1 = self.n() + 1;
        let m = self.m;
        let mut hh = vec![0.0; n1 * m];
        let mut rr = vec![0.0; n1 * n1];
        let mut xt = vec![0.0; n1];
        for i in 0..self.rows() {
            self.tilde(i, &mut xt);
            let inv = 1.0 / (1.0 - f.h[i]);
            let eps2: f64 = f.e[i * m..(i + 1) * m].iter().map(|v| (v * inv).powi(2)).sum();
            for r in 0..n1 {
                for j in 0..m {
                    hh[r * m + j] += f.w[i] * xt[r] * f.e[i * m + j] * inv * inv;
                }
                for s in 0..n1 {
                    rr[r * n1 + s] += f.w[i] * f.w[i] * eps2 * xt[r] * xt[s] * inv;
                }
            }
        }
        (hh, rr)
    }

    /// `∂J/∂w_j` for every sample, exact (see the module docs).
    pub fn dj_dw(&self) -> Result<Vec<f64>> {
        let n1 = self.n() + 1;
        let m = self.m;
        let f = self.fit(None)?;
        let j1 = self.loo_cost()?;
        let (hh, rr) = self.traces(&f);
        let mut xt = vec![0.0; n1];
        let mut u = vec![0.0; n1];
        let mut out = vec![0.0; self.rows()];
        for i in 0..self.rows() {
            self.tilde(i, &mut xt);
            for r in 0..n1 {
                u[r] = (0..n1).map(|s| f.p[r * n1 + s] * xt[s]).sum();
            }
            let inv = 1.0 / (1.0 - f.h[i]);
            let eps2: f64 = f.e[i * m..(i + 1) * m].iter().map(|v| (v * inv).powi(2)).sum();
            let a: f64 = (0..n1)
                .map(|r| u[r] * (0..m).map(|j| hh[r * m + j] * f.e[i * m + j]).sum::<f64>())
                .sum();
            let b = quad(&rr, &u, &u, n1);
            out[i] = (-j1 + eps2 * (1.0 + 2.0 * f.h[i] * inv) - 2.0 * a - 2.0 * b) / f.w_sum;
        }
        Ok(out)
    }

    /// `(∂J/∂M, ∂J/∂r)`, exact (see the module docs); `∂J/∂M` in the metric's storage layout.
    pub fn gradient(&self) -> Result<(Vec<f64>, Vec<f64>)> {
        let n = self.n();
        let n1 = n + 1;
        let m = self.m;
        let f = self.fit(None)?;
        let dj_dw = self.dj_dw()?;
        let (hh, rr) = self.traces(&f);
        let len = self.metric.storage_len();
        let mut g_m = vec![0.0; len];
        let mut mdx = vec![0.0; n];
        let mut dq = vec![0.0; len];
        let mut xt = vec![0.0; n1];
        for i in 0..self.rows() {
            self.tilde(i, &mut xt);
            let q = self.metric.quad(&xt[..n]);
            let k1 = self.kernel.dweight_dq(q, f.w[i]);
            self.metric.m_times(&xt[..n], &mut mdx);
            self.metric.dq_dm(&xt[..n], &mdx, &mut dq);
            for idx in 0..len {
                if self.metric.is_learned(idx) {
                    g_m[idx] += dj_dw[i] * k1 * dq[idx];
                }
            }
        }
        let mut pen = vec![0.0; len];
        self.penalty.dp_dm(self.metric, &mut pen);
        for idx in 0..len {
            if self.metric.is_learned(idx) {
                g_m[idx] += self.penalty.gamma * pen[idx];
            }
        }
        let mut g_r = vec![0.0; n1];
        let mut col = vec![0.0; n1];
        for i in 0..n1 {
            for a in 0..n1 {
                col[a] = f.p[a * n1 + i];
            }
            let hb: f64 = (0..n1)
                .map(|a| col[a] * (0..m).map(|j| hh[a * m + j] * f.beta[i * m + j]).sum::<f64>())
                .sum();
            let rp = quad(&rr, &col, &col, n1);
            g_r[i] = 2.0 * self.ridge[i] * (2.0 * hb - 2.0 * rp) / f.w_sum;
        }
        Ok((g_m, g_r))
    }
}

fn quad(a: &[f64], u: &[f64], v: &[f64], n: usize) -> f64 {
    (0..n).map(|r| u[r] * (0..n).map(|s| a[r * n + s] * v[s]).sum::<f64>()).sum()
}

/// Inverse of a small non-singular matrix by Gauss-Jordan elimination with partial pivoting.
pub fn invert(a: &[f64], n: usize) -> Result<Vec<f64>> {
    let mut m = a.to_vec();
    let mut inv = vec![0.0; n * n];
    for i in 0..n {
        inv[i * n + i] = 1.0;
    }
    for col in 0..n {
        let piv = (col..n)
            .max_by(|&i, &j| m[i * n + col].abs().total_cmp(&m[j * n + col].abs()))
            .expect("non-empty");
        if m[piv * n + col].is_nan() || m[piv * n + col].abs() <= 1e-300 {
            return Err(Error::Numerical("singular matrix in batch fit".into()));
        }
        for k in 0..n {
            m.swap(col * n + k, piv * n + k);
            inv.swap(col * n + k, piv * n + k);
        }
        let d = 1.0 / m[col * n + col];
        for k in 0..n {
            m[col * n + k] *= d;
            inv[col * n + k] *= d;
        }
        for r in 0..n {
            if r != col {
                let f = m[r * n + col];
                if f != 0.0 {
                    for k in 0..n {
                        m[r * n + k] -= f * m[col * n + k];
                        inv[r * n + k] -= f * inv[col * n + k];
                    }
                }
            }
        }
    }
    Ok(inv)
}
