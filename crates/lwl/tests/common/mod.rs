//! Independent references shared by the memory-based learners' tests.
#![allow(dead_code)]

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

/// `n` samples with inputs uniform on [-1, 1]^dim and two outputs (one noisy).
pub fn random_data(n: usize, dim: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for _ in 0..n {
        let x: Vec<f64> = (0..dim).map(|_| rng.random_range(-1.0..1.0)).collect();
        let s: f64 = x.iter().enumerate().map(|(j, v)| (j as f64 + 1.0) * v).sum();
        ys.push(s.sin() + 0.1 * rng.random_range(-1.0..1.0));
        ys.push(x[0] * x[0] - 0.5);
        xs.extend(x);
    }
    (xs, ys)
}

pub fn two_pass_std(xs: &[f64], dim: usize, j: usize) -> f64 {
    let n = xs.len() / dim;
    let m = (0..n).map(|i| xs[i * dim + j]).sum::<f64>() / n as f64;
    ((0..n).map(|i| (xs[i * dim + j] - m).powi(2)).sum::<f64>() / n as f64).sqrt()
}

/// Solves eq. 2 literally: `β = (XᵀWX + Λ)⁻¹XᵀWy` with rows `[(x − x_q)ᵀ, 1]`, by
/// Gaussian elimination with partial pivoting; returns (intercepts, slopes).
pub fn dense_eq2(
    xs: &[f64],
    ys: &[f64],
    dim: usize,
    m: usize,
    q: &[f64],
    h: f64,
    ridge: f64,
    sd: &[f64],
) -> (Vec<f64>, Vec<f64>) {
    let n = xs.len() / dim;
    let p = dim + 1;
    let mut a = vec![0.0; p * (p + m)];
    for i in 0..n {
        let x = &xs[i * dim..(i + 1) * dim];
        let qd: f64 = (0..dim).map(|j| h * ((x[j] - q[j]) / sd[j]).powi(2)).sum();
        let w = (-0.5 * qd).exp();
        let mut r: Vec<f64> = (0..dim).map(|j| x[j] - q[j]).collect();
        r.push(1.0);
        for u in 0..p {
            for v in 0..p {
                a[u * (p + m) + v] += w * r[u] * r[v];
            }
            for k in 0..m {
                a[u * (p + m) + p + k] += w * r[u] * ys[i * m + k];
            }
        }
    }
    for j in 0..dim {
        a[j * (p + m) + j] += ridge * sd[j] * sd[j] / h;
    }
    let w = p + m;
    for c in 0..p {
        let piv =
            (c..p).max_by(|&i, &j| a[i * w + c].abs().total_cmp(&a[j * w + c].abs())).unwrap();
        for k in 0..w {
            a.swap(c * w + k, piv * w + k);
        }
        for r in 0..p {
            if r != c {
                let f = a[r * w + c] / a[c * w + c];
                for k in 0..w {
                    a[r * w + k] -= f * a[c * w + k];
                }
            }
        }
    }
    let sol = |u: usize, k: usize| a[u * w + p + k] / a[u * w + u];
    let intercept = (0..m).map(|k| sol(dim, k)).collect();
    let slopes =
        (0..m).flat_map(|k| (0..dim).map(move |j| (k, j))).map(|(k, j)| sol(j, k)).collect();
    (intercept, slopes)
}
