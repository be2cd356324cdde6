//! `lwl experiment projection-mc`: the Monte-Carlo comparison of PLS, PCR, CPR1 and CPR2
//! of the LWPR paper, §2.4 (Figure 2).
//!
//! Each run draws a linear problem: 1000 training and 2000 test points with 5 inputs
//! `N(0, 1)`, random coefficients `N(0, 1)`, Gaussian output noise with
//! `σ_noise = σ_y·√(1/r² − 1)` (the footnote; on training and test targets, so the best
//! reachable nMSE is `1 − r²`). The inputs get 5 constant (zero) dimensions, a random
//! 10×10 rotation and a random stretch `U(0.2, 2)` per dimension; with irrelevant inputs,
//! 5 more dimensions of noise `N(0, σ²)`, `σ ~ U(0.2, 2)` per dimension, are appended.
//! The paper does not give the stretch and noise ranges; these are our choice, with the
//! irrelevant inputs in the same variance range as the relevant ones. Every method fits
//! 5 projections (CPR exponent p = 4); projection `k` does not depend on later ones, so
//! the nMSE with the first `k = 1..5` projections is that of a `k`-projection fit.

use crate::experiment::ExperimentArgs;
use anyhow::Result;
use lwl::datasets::random_rotation;
use lwl::projection::{Method, Stop, fit};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;
use serde::Serialize;

const N_TRAIN: usize = 1000;
const N_TEST: usize = 2000;
const K_MAX: usize = 5;

/// Mean and standard deviation of the test nMSE per number of projections.
#[derive(Debug, Clone, Serialize)]
pub struct MethodResult {
    pub method: &'static str,
    /// Index `k−1` holds the result with `k` projections.
    pub nmse_mean: Vec<f64>,
    pub nmse_sd: Vec<f64>,
}

/// One of the four test conditions.
#[derive(Debug, Clone, Serialize)]
pub struct Condition {
    pub r2: f64,
    pub irrelevant: bool,
    /// The best reachable nMSE, `1 − r²`.
    pub optimum: f64,
    pub methods: Vec<MethodResult>,
}

/// What `--json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub experiment: &'static str,
    pub seed: u64,
    pub runs: usize,
    pub n_train: usize,
    pub n_test: usize,
    pub conditions: Vec<Condition>,
}

struct Problem {
    n: usize,
    x: Vec<f64>,
    y: Vec<f64>,
}

fn normal(rng: &mut Pcg64) -> f64 {
    rng.sample(StandardNormal)
}

/// Training and test data of one run.
fn problem(r2: f64, irrelevant: bool, rng: &mut Pcg64) -> (Problem, Problem) {
    let beta: Vec<f64> = (0..5).map(|_| normal(rng)).collect();
    let rot = random_rotation(10, rng);
    let stretch: Vec<f64> = (0..10).map(|_| rng.random_range(0.2..2.0)).collect();
    let noise_sd: Vec<f64> = (0..5).map(|_| rng.random_range(0.2..2.0)).collect();
    let n = if irrelevant { 15 } else { 10 };
    let make = |rows: usize, rng: &mut Pcg64| {
        let mut x = Vec::with_capacity(rows * n);
        let mut y = Vec::with_capacity(rows);
        for _ in 0..rows {
            let z: Vec<f64> = (0..5).map(|_| normal(rng)).collect();
            y.push(z.iter().zip(&beta).map(|(a, b)| a * b).sum());
            // R [z; 0]: only the first five columns of R matter.
            for i in 0..10 {
                x.push(stretch[i] * (0..5).map(|j| rot[i * 10 + j] * z[j]).sum::<f64>());
            }
            if irrelevant {
                for s in &noise_sd {
                    x.push(s * normal(rng));
                }
            }
        }
        Problem { n, x, y }
    };
    let mut train = make(N_TRAIN, rng);
    let mut test = make(N_TEST, rng);
    let mean = train.y.iter().sum::<f64>() / N_TRAIN as f64;
    let sd_y = (train.y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / N_TRAIN as f64).sqrt();
    let sd_noise = sd_y * (1.0 / r2 - 1.0).sqrt();
    for v in train.y.iter_mut().chain(test.y.iter_mut()) {
        *v += sd_noise * normal(rng);
    }
    (train, test)
}

fn nmse_per_k(method: Method, train: &Problem, test: &Problem) -> Result<Vec<f64>> {
    let m = fit(method, &train.x, train.n, &train.y, None, Stop::Fixed(K_MAX), 4.0)?;
    let mean = test.y.iter().sum::<f64>() / test.y.len() as f64;
    let var = test.y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / test.y.len() as f64;
    Ok((1..=K_MAX)
        .map(|k| {
            let mse = (0..test.y.len())
                .map(|i| {
                    (m.predict_k(&test.x[i * test.n..(i + 1) * test.n], k) - test.y[i]).powi(2)
                })
                .sum::<f64>()
                / test.y.len() as f64;
            mse / var
        })
        .collect())
}

/// Runs the experiment.
pub fn compute(seed: u64, runs: usize) -> Result<Report> {
    let mut conditions = Vec::new();
    for (ci, (r2, irrelevant)) in
        [(0.99, false), (0.99, true), (0.9, false), (0.9, true)].into_iter().enumerate()
    {
        // results[method][k] over runs
        let mut all = vec![vec![Vec::<f64>::new(); K_MAX]; Method::ALL.len()];
        for run in 0..runs {
            let mut rng = Pcg64::seed_from_u64(seed ^ ((ci as u64) << 40) ^ (run as u64 + 1));
            let (train, test) = problem(r2, irrelevant, &mut rng);
            for (mi, &method) in Method::ALL.iter().enumerate() {
                for (k, e) in nmse_per_k(method, &train, &test)?.into_iter().enumerate() {
                    all[mi][k].push(e);
                }
            }
        }
        let methods = Method::ALL
            .iter()
            .zip(&all)
            .map(|(m, per_k)| {
                let stats: Vec<(f64, f64)> = per_k.iter().map(|v| mean_sd(v)).collect();
                MethodResult {
                    method: m.name(),
                    nmse_mean: stats.iter().map(|s| s.0).collect(),
                    nmse_sd: stats.iter().map(|s| s.1).collect(),
                }
            })
            .collect();
        conditions.push(Condition { r2, irrelevant, optimum: 1.0 - r2, methods });
    }
    Ok(Report {
        experiment: "projection-mc",
        seed,
        runs,
        n_train: N_TRAIN,
        n_test: N_TEST,
        conditions,
    })
}

fn mean_sd(v: &[f64]) -> (f64, f64) {
    let n = v.len().max(1) as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, var.sqrt())
}

/// `lwl experiment projection-mc`.
pub fn run(args: &ExperimentArgs) -> Result<()> {
    let report = compute(args.seed, args.runs.max(1))?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    println!(
        "projection-mc: {} runs, seed {}, {} train / {} test, test nMSE mean ± sd",
        report.runs, report.seed, N_TRAIN, N_TEST
    );
    for c in &report.conditions {
        println!(
            "\nr² = {}, {} irrelevant inputs (optimum {:.3})",
            c.r2,
            if c.irrelevant { "with" } else { "without" },
            c.optimum
        );
        println!("  {:<5} {}", "k", (1..=K_MAX).map(|k| format!("{k:>17}")).collect::<String>());
        for m in &c.methods {
            let cells: String = m
                .nmse_mean
                .iter()
                .zip(&m.nmse_sd)
                .map(|(a, s)| format!("{:>17}", format!("{a:.4} ± {s:.4}")))
                .collect();
            println!("  {:<5} {cells}", m.method);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn few_runs_show_figure_2s_ordering() {
        let r = compute(3, 6).unwrap();
        assert_eq!(r.conditions.len(), 4);
        for c in &r.conditions {
            let get = |name: &str| c.methods.iter().find(|m| m.method == name).unwrap();
            let (pls, pcr) = (get("PLS"), get("PCR"));
            // One projection: PCR far behind PLS.
            assert!(pcr.nmse_mean[0] > 2.0 * pls.nmse_mean[0], "{c:?}");
            // Five projections span the relevant subspace: PLS is near the optimum.
            assert!(pls.nmse_mean[4] < c.optimum * 1.3 + 0.005, "{c:?}");
            if c.irrelevant {
                assert!(pcr.nmse_mean[4] > 3.0 * pls.nmse_mean[4], "{c:?}");
            }
        }
    }
}
