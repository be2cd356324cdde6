//! Tests of RFWR against batch references, explicit refits and finite differences.

use super::batch::BatchProblem;
use super::field::Field;
use super::metric::{GradScratch, Sample, metric_gradient};
use crate::kernel::Kernel;
use crate::metric::Metric;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

fn data(n: usize, m: usize, rows: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut x = Vec::new();
    let mut y = Vec::new();
    for _ in 0..rows {
        let row: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        for j in 0..m {
            let v = crate::datasets::cross(row[0], row[1 % n]) * (j + 1) as f64
                + 0.1 * rng.random_range(-1.0..1.0);
            y.push(v);
        }
        x.extend(row);
    }
    (x, y)
}

/// Incremental pass with a fixed metric; returns the sum of per-sample gradients.
fn incremental_gradient_sum(
    metric: &Metric,
    x: &[f64],
    y: &[f64],
    n: usize,
    m: usize,
    penalty: f64,
    skip: usize,
) -> Vec<f64> {
    let c = vec![0.0; n];
    let ridge = vec![1e-3; n + 1];
    let mut f = Field::new(&c, metric.clone(), &ridge, m, 1.0, 1.0);
    let mut gs = GradScratch::new(n, metric.storage_len());
    let mut total = vec![0.0; metric.storage_len()];
    let (mut xt, mut e, mut px, mut u, mut resid) =
        (vec![0.0; n + 1], vec![0.0; m], vec![0.0; n + 1], vec![0.0; n + 1], vec![0.0; m]);
    for i in 0..y.len() / m {
        let xi = &x[i * n..(i + 1) * n];
        let yi = &y[i * m..(i + 1) * m];
        f.tilde(xi, &mut xt);
        let q = metric.quad(&xt[..n]);
        let w = Kernel::Gaussian.weight(q);
        let info = f.rls(&xt, yi, w, 1.0, &mut e, &mut px, &mut u).unwrap();
        if i < skip {
            continue;
        }
        f.update_w_e(w, 1.0, &e);
        for j in 0..m {
            resid[j] = (1.0 - info.h) * e[j];
        }
        if i > skip + 10 {
            let s = Sample { dx: &xt[..n], q, w, u: &u, resid: &resid, info };
            metric_gradient(&f, Kernel::Gaussian, penalty, &s, false, &mut gs);
            for (t, g) in total.iter_mut().zip(&gs.grad) {
                *t += g;
            }
        }
        f.update_h_r(w, 1.0, &xt, &e, info);
    }
    total
}

#[test]
fn explore_incremental_vs_batch() {
    let (n, m) = (2, 1);
    let (x, y) = data(n, m, 2000, 3);
    let metric = Metric::scaled_identity(n, 4.0, false).unwrap();
    let ridge = vec![1e-3; n + 1];
    let prob = BatchProblem {
        c: &[0.0, 0.0],
        metric: &metric,
        kernel: Kernel::Gaussian,
        ridge: &ridge,
        penalty: 1e-7,
        x: &x,
        y: &y,
        m,
    };
    let (gb, _) = prob.gradient().unwrap();
    for skip in [0, 10, 50, 200] {
        let gi = incremental_gradient_sum(&metric, &x, &y, n, m, 1e-7, skip);
        eprintln!("batch {gb:?}\nincremental {skip} {gi:?}");
    }
}

#[test]
fn explore_dj_dw_newest() {
    let (n, m) = (2, 1);
    let (x, y) = data(n, m, 400, 5);
    let metric = Metric::scaled_identity(n, 4.0, false).unwrap();
    let ridge = vec![1e-3; n + 1];
    let prob = BatchProblem { c: &[0.0, 0.0], metric: &metric, kernel: Kernel::Gaussian, ridge: &ridge, penalty: 0.0, x: &x, y: &y, m };
    let djdw = prob.dj_dw().unwrap();
    // stream all with traces from sample 0 (lambda 1)
    let c = vec![0.0; n];
    let mut f = Field::new(&c, metric.clone(), &ridge, m, 1.0, 1.0);
    let (mut xt, mut e, mut px, mut u, mut resid) =
        (vec![0.0; n + 1], vec![0.0; m], vec![0.0; n + 1], vec![0.0; n + 1], vec![0.0; m]);
    let rows = y.len();
    for i in 0..rows {
        f.tilde(&x[i * n..(i + 1) * n], &mut xt);
        let q = metric.quad(&xt[..n]);
        let w = Kernel::Gaussian.weight(q);
        let info = f.rls(&xt, &y[i..i + 1], w, 1.0, &mut e, &mut px, &mut u).unwrap();
        if i < 20 { continue; }
        f.update_w_e(w, 1.0, &e);
        resid[0] = (1.0 - info.h) * e[0];
        if i == rows - 1 {
            let s = Sample { dx: &xt[..n], q, w, u: &u, resid: &resid, info };
            let (g, _) = super::metric::weight_sensitivity(&f, &s);
            eprintln!("incremental g {g}  batch {}", djdw[rows - 1]);
        }
        f.update_h_r(w, 1.0, &xt, &e, info);
    }
}

#[test]
fn explore_model() {
    let mut bench = crate::datasets::CrossBenchmark::new(crate::datasets::CrossDim::D2, std::env::var("BS").ok().and_then(|v| v.parse().ok()).unwrap_or(1));
    let train = bench.training(500);
    let test = bench.test();
    let alpha: f64 = std::env::var("A").ok().and_then(|v| v.parse().ok()).unwrap_or(100.0);
    let ms: f64 = std::env::var("MS").ok().and_then(|v| v.parse().ok()).unwrap_or(0.0);
    let mut model = super::RfwrParams::new(2, 1).init_alpha(alpha).outlier_phi(std::env::var("PHI").ok().and_then(|v| v.parse().ok()).unwrap_or(1e9)).min_samples(ms)
        .meta(std::env::var("META").is_ok()).meta_rate(std::env::var("META").ok().and_then(|v| v.parse().ok()).unwrap_or(0.05))
        .penalty(std::env::var("PEN").ok().and_then(|v| v.parse().ok()).unwrap_or(1e-7))
        .build().unwrap();
    let mut yp = [0.0];
    let mut rng = Pcg64::seed_from_u64(9);
    for ep in 0..50 {
        for _ in 0..500 {
            let i = rng.random_range(0..500);
            model.update(train.xi(i), train.yi(i), &mut yp).unwrap();
            if ep < 3 && std::env::var("TRACE").is_ok() {
                let f = model.fields().iter().min_by(|a, b| a.metric.log_det().total_cmp(&b.metric.log_det())).unwrap();
                eprintln!("  ep {ep} K {} widest c {:.2?} D {:.1?} W {:.1} n {:.1} wmse {:.4?}", model.n_fields(), f.c, f.metric.d(), f.w_sum, f.n_data, f.wmse(1e-7));
            }
        }
        if ep % 10 == 9 || ep == 0 {
            let mut pred = vec![0.0; test.len()];
            for i in 0..test.len() { crate::Learner::predict(&model, test.xi(i), &mut pred[i..i+1]).unwrap(); }
            eprintln!("ep {ep} nmse {:.4} fields {}", crate::metrics::nmse(&pred, &test.y, 1)[0], model.n_fields());
        }
    }
    for f in model.fields() {
        eprintln!("c {:.2?} D {:.1?} W {:.1} wmse {:.4?} alpha {:.1?}", f.c, f.metric.d(), f.w_sum, f.wmse(1e-7), f.alpha);
    }
}

#[test]
fn explore_batch_optimum() {
    let mut bench = crate::datasets::CrossBenchmark::new(crate::datasets::CrossDim::D2, 1);
    let train = bench.training(500);
    let ridge = vec![1e-3; 3];
    for c in [[0.35, 0.02], [0.02, 0.30], [0.0, 0.0], [0.6, 0.6]] {
        let mut best = (f64::INFINITY, 0.0, 0.0);
        for d1 in [5.0, 10.0, 25.0, 50.0, 100.0, 200.0, 400.0, 800.0, 1600.0] {
            for d2 in [5.0, 10.0, 25.0, 50.0, 100.0, 200.0, 400.0, 800.0, 1600.0] {
                let metric = Metric::diagonal(&[d1, d2]).unwrap().to_full();
                let prob = BatchProblem { c: &c, metric: &metric, kernel: Kernel::Gaussian, ridge: &ridge, penalty: 1e-7, x: &train.x, y: &train.y, m: 1 };
                let j = prob.cost().unwrap();
                if j < best.0 { best = (j, d1, d2); }
            }
        }
        eprintln!("c {c:?} best J {:.4} at D = {} {}", best.0, best.1, best.2);
    }
}

#[test]
fn explore_mean_gradient() {
    let mut rng = Pcg64::seed_from_u64(11);
    let c = [0.35, 0.02];
    let rows = 40000;
    let mut x = Vec::new();
    let mut y = Vec::new();
    for _ in 0..rows {
        let a = rng.random_range(-1.0..1.0);
        let b = rng.random_range(-1.0..1.0);
        x.push(a); x.push(b);
        let e: f64 = rng.sample(rand_distr::StandardNormal);
        y.push(crate::datasets::cross(a, b) + 0.1 * e);
    }
    let dd: Vec<f64> = std::env::var("DD").unwrap_or("25,25".into()).split(',').map(|v| v.parse().unwrap()).collect();
    let metric = Metric::diagonal(&dd).unwrap().to_full();
    let ridge = vec![1e-3; 3];
    let prob = BatchProblem { c: &c, metric: &metric, kernel: Kernel::Gaussian, ridge: &ridge, penalty: 1e-7, x: &x[..8000], y: &y[..4000], m: 1 };
    eprintln!("batch J {}", prob.cost().unwrap());
    let (gb, _) = prob.gradient().unwrap();
    let fit = prob.fit(None).unwrap();
    eprintln!("batch grad {gb:?} W {}", fit.w_sum);
    for lam in [0.999, 0.9999] {
    let mut f = Field::new(&c, metric.clone(), &ridge, 1, lam, 1.0);
    let mut gs = GradScratch::new(2, 4);
    let (mut xt, mut e, mut px, mut u, mut resid) = (vec![0.0; 3], vec![0.0; 1], vec![0.0; 3], vec![0.0; 3], vec![0.0; 1]);
    let mut total = vec![0.0; 4];
    let mut sumsq = vec![0.0; 4];
    let mut cnt = 0.0;
    for i in 0..rows {
        f.tilde(&x[2 * i..2 * i + 2], &mut xt);
        let q = metric.quad(&xt[..2]);
        let w = Kernel::Gaussian.weight(q);
        if w < 0.001 { continue; }
        let info = f.rls(&xt, &y[i..i + 1], w, lam, &mut e, &mut px, &mut u).unwrap();
        if i < 2000 { continue; }
        f.update_w_e(w, lam, &e);
        resid[0] = (1.0 - info.h) * e[0];
        if i > 10000 {
            let s = Sample { dx: &xt[..2], q, w, u: &u, resid: &resid, info };
            metric_gradient(&f, Kernel::Gaussian, 1e-7, &s, false, &mut gs);
            for k in 0..4 { total[k] += gs.grad[k]; sumsq[k] += gs.grad[k] * gs.grad[k]; }
            cnt += 1.0;
        }
        f.update_h_r(w, lam, &xt, &e, info);
    }
    let mean: Vec<f64> = total.iter().map(|t| t / cnt).collect();
    let sd: Vec<f64> = sumsq.iter().zip(&mean).map(|(s, m)| (s / cnt - m * m).sqrt()).collect();
    eprintln!("lam {lam} mean incr {mean:?} sd {sd:?} n {cnt} W {}", f.w_sum);
    }
}
