//! Tests of RFWR against batch references, explicit refits and finite differences.

use super::batch::{BatchProblem, invert};
use super::field::Field;
use super::metric::{GradScratch, Sample, metric_gradient, step_metric, weight_sensitivity};
use super::{Prediction, Rfwr, RfwrParams};
use crate::error::Error;
use crate::kernel::Kernel;
use crate::learner::ParamText;
use crate::metric::{Metric, Penalty};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

/// Random rows: `x ~ U(-1,1)^n`, `y_j = (j+1)·cross(x1, x2) + noise`.
fn data(n: usize, m: usize, rows: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let (mut x, mut y) = (Vec::new(), Vec::new());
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

fn tilde(x: &[f64], c: &[f64]) -> Vec<f64> {
    let mut t: Vec<f64> = x.iter().zip(c).map(|(a, b)| a - b).collect();
    t.push(1.0);
    t
}

/// Weighted least squares on explicitly listed rows: `β = (XᵀWX)⁻¹XᵀWY`.
fn wls(rows: &[(Vec<f64>, Vec<f64>, f64)], n1: usize, m: usize) -> Vec<f64> {
    let mut a = vec![0.0; n1 * n1];
    let mut b = vec![0.0; n1 * m];
    for (xt, y, w) in rows {
        for r in 0..n1 {
            for s in 0..n1 {
                a[r * n1 + s] += w * xt[r] * xt[s];
            }
            for j in 0..m {
                b[r * m + j] += w * xt[r] * y[j];
            }
        }
    }
    let p = invert(&a, n1).unwrap();
    let mut beta = vec![0.0; n1 * m];
    for r in 0..n1 {
        for j in 0..m {
            beta[r * m + j] = (0..n1).map(|s| p[r * n1 + s] * b[s * m + j]).sum();
        }
    }
    beta
}

struct Buffers {
    xt: Vec<f64>,
    e: Vec<f64>,
    px: Vec<f64>,
    u: Vec<f64>,
    resid: Vec<f64>,
}

fn buffers(n: usize, m: usize) -> Buffers {
    Buffers {
        xt: vec![0.0; n + 1],
        e: vec![0.0; m],
        px: vec![0.0; n + 1],
        u: vec![0.0; n + 1],
        resid: vec![0.0; m],
    }
}

#[test]
fn rls_with_unit_weights_equals_batch_least_squares() {
    let (n, m) = (3, 2);
    let (x, y) = data(n, m, 200, 1);
    let c = [0.1, -0.2, 0.05];
    let ridge = vec![3e-4; n + 1];
    let metric = Metric::scaled_identity(n, 1.0, false).unwrap();
    let mut f = Field::new(&c, metric, &ridge, m, 1.0, 1.0);
    let mut b = buffers(n, m);
    let mut rows = Vec::new();
    for i in 0..200 {
        f.tilde(&x[i * n..(i + 1) * n], &mut b.xt);
        f.rls(&b.xt, &y[i * m..(i + 1) * m], 1.0, 1.0, &mut b.e, &mut b.px, &mut b.u).unwrap();
        rows.push((b.xt.clone(), y[i * m..(i + 1) * m].to_vec(), 1.0));
    }
    let mut with_prior = rows.clone();
    for i in 0..=n {
        let mut xr = vec![0.0; n + 1];
        xr[i] = ridge[i];
        with_prior.push((xr, vec![0.0; m], 1.0));
    }
    // The prior P = I/r² with r = 3e-4 is the only difference to eq. 7 and is below 1e-9;
    // against the regression that includes it, only rounding remains.
    let rp = wls(&with_prior, n + 1, m);
    for (a, r) in f.beta.iter().zip(&rp) {
        assert!((a - r).abs() < 3e-10, "{a} vs {r}");
    }
    let reference = wls(&rows, n + 1, m);
    for (a, r) in f.beta.iter().zip(&reference) {
        assert!((a - r).abs() < 1e-9, "{a} vs {r}");
    }
}

#[test]
fn rls_with_weights_and_ridge_equals_regression_with_fake_points() {
    let (n, m) = (2, 2);
    let (x, y) = data(n, m, 40, 2);
    let c = [0.3, -0.1];
    let ridge = [0.5, 0.3, 0.7];
    let mut rng = Pcg64::seed_from_u64(3);
    let metric = Metric::scaled_identity(n, 1.0, true).unwrap();
    let mut f = Field::new(&c, metric, &ridge, m, 1.0, 1.0);
    let mut b = buffers(n, m);
    let mut rows = Vec::new();
    for i in 0..40 {
        let w: f64 = rng.random_range(0.05..1.0);
        f.tilde(&x[i * n..(i + 1) * n], &mut b.xt);
        f.rls(&b.xt, &y[i * m..(i + 1) * m], w, 1.0, &mut b.e, &mut b.px, &mut b.u).unwrap();
        rows.push((b.xt.clone(), y[i * m..(i + 1) * m].to_vec(), w));
    }
    // §3.1.3: each r_i is a fake point r_i·e_i with output 0.
    for (i, r) in ridge.iter().enumerate() {
        let mut xr = vec![0.0; n + 1];
        xr[i] = *r;
        rows.push((xr, vec![0.0; m], 1.0));
    }
    let reference = wls(&rows, n + 1, m);
    for (a, r) in f.beta.iter().zip(&reference) {
        assert!((a - r).abs() < 1e-10, "{a} vs {r}");
    }
    // Adding prior δ on entry 1 equals refitting with r_1² + δ.
    f.add_ridge_point(1, 0.2, &mut b.px);
    let k = rows.len() - 2;
    rows[k].0[1] = (0.3f64 * 0.3 + 0.2).sqrt();
    let reference = wls(&rows, n + 1, m);
    for (a, r) in f.beta.iter().zip(&reference) {
        assert!((a - r).abs() < 1e-10, "{a} vs {r}");
    }
}

#[test]
fn forgetting_keeps_the_ridge_prior() {
    // One wide field with a fixed metric and constant λ: P⁻¹ must equal the forgotten data
    // plus diag(r²), within the accumulation of appendix 8.1 (at most 1 % of
    // max(r_i², 1/P_ii) pending).
    let lambda = 0.98;
    let params = RfwrParams::new(2, 1)
        .init_d(1e-4)
        .w_gen(0.002)
        .update_d(false)
        .init_lambda(lambda)
        .final_lambda(lambda)
        .init_ridge(0.4)
        .bias_ridge(0.2);
    let mut model = params.build().unwrap();
    let (x, y) = data(2, 1, 300, 4);
    let mut yp = [0.0];
    let mut a = [0.0; 9];
    for i in 0..300 {
        model.update(&x[2 * i..2 * i + 2], &y[i..i + 1], &mut yp).unwrap();
        let f = &model.fields()[0];
        let xt = tilde(&x[2 * i..2 * i + 2], &f.c);
        let (w, l) = if i == 0 {
            (1.0, 1.0)
        } else {
            (Kernel::Gaussian.weight(f.metric.quad(&xt[..2])), lambda)
        };
        for r in 0..3 {
            for s in 0..3 {
                a[r * 3 + s] = l * a[r * 3 + s] + w * xt[r] * xt[s];
            }
        }
    }
    assert_eq!(model.n_fields(), 1);
    let p = &model.fields()[0].p;
    let inv = invert(p, 3).unwrap();
    let r2: [f64; 3] = [0.16, 0.16, 0.04];
    for r in 0..3 {
        for s in 0..3 {
            let prior = inv[r * 3 + s] - a[r * 3 + s];
            if r == s {
                let lag = 0.0101 * r2[r].max(1.0 / p[r * 3 + r]);
                assert!(prior > r2[r] - lag && prior < 1.0001 * r2[r], "{r}: {prior}");
            } else {
                assert!(prior.abs() < 1e-6, "{r},{s}: {prior}");
            }
        }
    }
}

#[test]
fn closed_form_leave_one_out_equals_refits() {
    for (n, m, diag) in [(2, 1, true), (2, 2, false), (3, 2, false)] {
        let (x, y) = data(n, m, 25, 5 + n as u64);
        let c = vec![0.1; n];
        let metric = Metric::scaled_identity(n, 2.0, diag).unwrap();
        let ridge = vec![0.05; n + 1];
        let prob = BatchProblem {
            c: &c,
            metric: &metric,
            kernel: Kernel::Gaussian,
            ridge: &ridge,
            penalty: Penalty::squares(0.0),
            x: &x,
            y: &y,
            m,
        };
        let closed = prob.loo_cost().unwrap();
        let refits = prob.loo_cost_by_refits().unwrap();
        assert!((closed - refits).abs() < 1e-10 * (1.0 + refits), "{closed} vs {refits}");
    }
}

fn random_upper(n: usize, seed: u64) -> Metric {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut metric = Metric::scaled_identity(n, 1.0, false).unwrap();
    for k in 0..n {
        for l in k..n {
            metric.m_mut()[k * n + l] =
                if k == l { rng.random_range(1.0..2.5) } else { rng.random_range(-0.5..0.5) };
        }
    }
    metric.refresh_d();
    metric
}

#[test]
fn batch_gradients_match_finite_differences() {
    for (n, m, diag, kernel, trace) in [
        (2, 1, false, Kernel::Gaussian, false),
        (3, 2, false, Kernel::Gaussian, false),
        (2, 2, true, Kernel::Gaussian, false),
        (2, 1, false, Kernel::BiSquare, false),
        (3, 2, false, Kernel::Gaussian, true),
        (2, 2, true, Kernel::Gaussian, true),
    ] {
        // A penalty large enough to matter in the gradient (`γ tr D` is smaller than ΣD²).
        let penalty = Penalty { gamma: if trace { 1e-2 } else { 1e-3 }, trace };
        let (x, y) = data(n, m, 30, 11 + n as u64);
        let c = vec![0.05; n];
        let base = if diag { Metric::diagonal(&vec![1.7; n]).unwrap() } else { random_upper(n, 3) };
        let ridge: Vec<f64> = (0..=n).map(|i| 0.2 + 0.1 * i as f64).collect();
        let cost = |metric: &Metric, ridge: &[f64]| {
            BatchProblem { c: &c, metric, kernel, ridge, penalty, x: &x, y: &y, m }.cost().unwrap()
        };
        let prob =
            BatchProblem { c: &c, metric: &base, kernel, ridge: &ridge, penalty, x: &x, y: &y, m };
        let (g_m, g_r) = prob.gradient().unwrap();
        let h = 1e-6;
        for idx in 0..base.storage_len() {
            if !base.is_learned(idx) {
                continue;
            }
            let shifted = |d: f64| {
                let mut mm = base.clone();
                mm.m_mut()[idx] += d;
                mm.refresh_d();
                cost(&mm, &ridge)
            };
            let fd = (shifted(h) - shifted(-h)) / (2.0 * h);
            assert!(
                (fd - g_m[idx]).abs() < 1e-6 * (1.0 + fd.abs()),
                "M[{idx}]: {fd} vs {}",
                g_m[idx]
            );
        }
        for i in 0..=n {
            let shifted = |d: f64| {
                let mut r = ridge.clone();
                r[i] += d;
                cost(&base, &r)
            };
            let fd = (shifted(h) - shifted(-h)) / (2.0 * h);
            assert!((fd - g_r[i]).abs() < 1e-6 * (1.0 + fd.abs()), "r[{i}]: {fd} vs {}", g_r[i]);
        }
    }
}

/// A field with `warm` samples of history (traces on), and the sample that follows.
fn warm_field(
    n: usize,
    m: usize,
    metric: Metric,
    warm: usize,
    seed: u64,
) -> (Field, Vec<f64>, Vec<f64>) {
    let (x, y) = data(n, m, warm + 1, seed);
    let c = vec![0.1; n];
    let mut f = Field::new(&c, metric, &vec![0.01; n + 1], m, 1.0, 1.0);
    f.traces_on = true;
    let mut b = buffers(n, m);
    let lambda = 0.995;
    for i in 0..warm {
        f.tilde(&x[i * n..(i + 1) * n], &mut b.xt);
        let w = Kernel::Gaussian.weight(f.metric.quad(&b.xt[..n]));
        let info =
            f.rls(&b.xt, &y[i * m..(i + 1) * m], w, lambda, &mut b.e, &mut b.px, &mut b.u).unwrap();
        f.update_w_e(w, lambda, &b.e, info);
        f.update_h_r(w, lambda, &b.xt, &b.e, info);
    }
    (f, x[warm * n..].to_vec(), y[warm * m..].to_vec())
}

/// The per-sample derivatives (eq. 17 and our exact eq. 27) for `x, y` given the field's
/// state before the sample; `metric` replaces the field's metric.
fn sample_derivatives(
    field: &Field,
    metric: &Metric,
    x: &[f64],
    y: &[f64],
    kernel: Kernel,
    penalty: Penalty,
) -> (Vec<f64>, Vec<f64>, f64, f64) {
    let (n, m) = (x.len(), y.len());
    let mut f = field.clone();
    f.metric = metric.clone();
    let mut b = buffers(n, m);
    f.tilde(x, &mut b.xt);
    let q = f.metric.quad(&b.xt[..n]);
    let w = kernel.weight(q);
    let info = f.rls(&b.xt, y, w, 0.995, &mut b.e, &mut b.px, &mut b.u).unwrap();
    f.update_w_e(w, 0.995, &b.e, info);
    for j in 0..m {
        b.resid[j] = (1.0 - info.h) * b.e[j];
    }
    let s = Sample { dx: &b.xt[..n], q, w, u: &b.u, resid: &b.resid, info };
    let mut gs = GradScratch::new(n, metric.storage_len());
    metric_gradient(&f, kernel, penalty, &s, true, &mut gs);
    let (g, _) = weight_sensitivity(&f, &s);
    (gs.grad, gs.grad2, w, g)
}

#[test]
fn sample_gradient_pieces_match_finite_differences() {
    for (diag, kernel, trace) in [
        (false, Kernel::Gaussian, false),
        (true, Kernel::Gaussian, false),
        (false, Kernel::BiSquare, false),
        (false, Kernel::Gaussian, true),
        (true, Kernel::Gaussian, true),
    ] {
        let n = 3;
        let metric =
            if diag { Metric::diagonal(&[0.8, 1.2, 0.5]).unwrap() } else { random_upper(n, 8) };
        let metric = if kernel == Kernel::BiSquare {
            let mut m = metric.clone();
            for v in m.m_mut() {
                *v *= 0.5;
            }
            m.refresh_d();
            m
        } else {
            metric
        };
        let (field, x, y) = warm_field(n, 2, metric.clone(), 80, 21);
        let penalty = Penalty { gamma: 1e-3, trace };
        let (grad, grad2, _, g) = sample_derivatives(&field, &metric, &x, &y, kernel, penalty);
        let h = 1e-5;
        let xt = tilde(&x, &field.c);
        for idx in 0..metric.storage_len() {
            if !metric.is_learned(idx) {
                continue;
            }
            let at = |d: f64| {
                let mut mm = metric.clone();
                mm.m_mut()[idx] += d;
                mm.refresh_d();
                mm
            };
            let (mp, mn) = (at(h), at(-h));
            // ∂J/∂M = ∂w/∂M · g + (w/W) γ ∂ΣD²/∂M, with ∂w/∂M and ∂ΣD²/∂M by differences
            // (W is the trace after the sample).
            let wq = |mm: &Metric| kernel.weight(mm.quad(&xt[..n]));
            let dw = (wq(&mp) - wq(&mn)) / (2.0 * h);
            let dpen = (penalty.p(&mp) - penalty.p(&mn)) / (2.0 * h);
            let w = wq(&metric);
            let w_sum = 0.995 * field.w_sum + w;
            let expected = dw * g + w / w_sum * penalty.gamma * dpen;
            assert!((expected - grad[idx]).abs() < 1e-6 * (1.0 + expected.abs()), "grad {idx}");
            // ∂²J/∂M_kl²: differences of the whole per-sample gradient.
            let gp = sample_derivatives(&field, &mp, &x, &y, kernel, penalty).0[idx];
            let gn = sample_derivatives(&field, &mn, &x, &y, kernel, penalty).0[idx];
            let fd2 = (gp - gn) / (2.0 * h);
            assert!(
                (fd2 - grad2[idx]).abs() < 1e-4 * (1.0 + fd2.abs()),
                "{diag} {kernel:?} trace {trace} grad2 {idx}: {fd2} vs {}",
                grad2[idx]
            );
        }
    }
}

#[test]
fn weight_sensitivity_derivative_matches_finite_differences() {
    let n = 2;
    let metric = random_upper(n, 4);
    let (field, x, y) = warm_field(n, 2, metric, 60, 9);
    let at = |w: f64| {
        let mut f = field.clone();
        let mut b = buffers(n, 2);
        f.tilde(&x, &mut b.xt);
        let info = f.rls(&b.xt, &y, w, 0.995, &mut b.e, &mut b.px, &mut b.u).unwrap();
        f.update_w_e(w, 0.995, &b.e, info);
        for j in 0..2 {
            b.resid[j] = (1.0 - info.h) * b.e[j];
        }
        let s = Sample { dx: &b.xt[..n], q: 0.0, w, u: &b.u, resid: &b.resid, info };
        weight_sensitivity(&f, &s)
    };
    for w in [0.05, 0.3, 0.9] {
        let h = 1e-6;
        let fd = (at(w + h).0 - at(w - h).0) / (2.0 * h);
        let (_, g1) = at(w);
        assert!((fd - g1).abs() < 1e-5 * (1.0 + fd.abs()), "{w}: {fd} vs {g1}");
    }
}

#[test]
fn incremental_gradient_points_where_the_batch_gradient_points() {
    // A fixed field at a ridge of the cross function: the average of eq. 17 over a long
    // stream has the direction of the exact gradient of eq. 12 on a large batch.
    let mut rng = Pcg64::seed_from_u64(11);
    let c = [0.35, 0.02];
    let rows = 30000;
    let (mut x, mut y) = (Vec::new(), Vec::new());
    let noise = rand_distr::Normal::new(0.0, 0.1).unwrap();
    for _ in 0..rows {
        let (a, b) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        x.extend([a, b]);
        y.push(crate::datasets::cross(a, b) + rng.sample(noise));
    }
    let metric = Metric::scaled_identity(2, 25.0, false).unwrap();
    let ridge = vec![1e-3; 3];
    let prob = BatchProblem {
        c: &c,
        metric: &metric,
        kernel: Kernel::Gaussian,
        ridge: &ridge,
        penalty: Penalty::squares(1e-7),
        x: &x[..8000],
        y: &y[..4000],
        m: 1,
    };
    let (batch, _) = prob.gradient().unwrap();
    let lambda = 0.999;
    let mut f = Field::new(&c, metric.clone(), &ridge, 1, lambda, 1.0);
    let mut b = buffers(2, 1);
    let mut gs = GradScratch::new(2, 4);
    let mut mean = [0.0; 4];
    for i in 0..rows {
        f.tilde(&x[2 * i..2 * i + 2], &mut b.xt);
        let q = metric.quad(&b.xt[..2]);
        let w = Kernel::Gaussian.weight(q);
        if w < 0.001 {
            continue;
        }
        let info = f.rls(&b.xt, &y[i..i + 1], w, lambda, &mut b.e, &mut b.px, &mut b.u).unwrap();
        f.update_w_e(w, lambda, &b.e, info);
        if i < 2000 {
            continue;
        }
        b.resid[0] = (1.0 - info.h) * b.e[0];
        let s = Sample { dx: &b.xt[..2], q, w, u: &b.u, resid: &b.resid, info };
        metric_gradient(&f, Kernel::Gaussian, Penalty::squares(1e-7), &s, false, &mut gs);
        for k in 0..4 {
            mean[k] += gs.grad[k];
        }
        f.update_h_r(w, lambda, &b.xt, &b.e, info);
    }
    let dot: f64 = mean.iter().zip(&batch).map(|(a, b)| a * b).sum();
    let na: f64 = mean.iter().map(|a| a * a).sum::<f64>().sqrt();
    let nb: f64 = batch.iter().map(|a| a * a).sum::<f64>().sqrt();
    assert!(dot / (na * nb) > 0.9, "cosine {} ({mean:?} vs {batch:?})", dot / (na * nb));
}

#[test]
fn idbd_raises_the_rate_of_a_consistent_gradient_and_lowers_an_alternating_one() {
    let metric = Metric::diagonal(&[4.0]).unwrap();
    let mut f = Field::new(&[0.0], metric, &[0.01, 0.01], 1, 1.0, 1e-3);
    let mut gs = GradScratch::new(1, 1);
    gs.grad[0] = 0.1;
    gs.grad2[0] = 0.0;
    let b0 = f.meta_b[0];
    for _ in 0..20 {
        step_metric(&mut f, &gs, Some(1.0), 1.0);
    }
    assert!(f.meta_b[0] > b0 && f.metric.m()[0] < 2.0);
    let b1 = f.meta_b[0];
    for k in 0..20 {
        gs.grad[0] = if k % 2 == 0 { 0.1 } else { -0.1 };
        step_metric(&mut f, &gs, Some(1.0), 1.0);
    }
    assert!(f.meta_b[0] < b1);
}

#[test]
fn transient_damping_is_small_while_young_and_tends_to_one() {
    // `e_fit / E` is the traces' average of `(1-h)²`: the leverage `h` of a field that has
    // seen a handful of samples is large, so its steps are damped; it fades as data come.
    let metric = Metric::scaled_identity(2, 4.0, false).unwrap();
    let at = |warm| warm_field(2, 1, metric.clone(), warm, 3).0;
    let (young, mature) = (at(6), at(3000));
    for f in [&young, &mature] {
        assert!(f.e_fit > 0.0 && f.e_fit <= f.e_sum(), "{} vs {}", f.e_fit, f.e_sum());
    }
    assert!(young.transient() < 0.1, "{}", young.transient());
    // Mature, with λ = 0.995 (memory 1/(1-λ) = 200 samples): the leverages of a least
    // squares fit sum to its n+1 = 3 parameters, so (1-h)² averages about (1 - 3/200)² and
    // the damping is about (1 - 3/200)⁸ = 0.886.
    let expected = (1.0f64 - 3.0 / 200.0).powi(8);
    assert!((mature.transient() - expected).abs() < 0.02, "{} vs {expected}", mature.transient());
    // Without traces (E = 0) nothing is damped.
    let fresh = Field::new(&[0.0, 0.0], metric.clone(), &[0.01; 3], 1, 1.0, 1.0);
    assert_eq!(fresh.transient(), 1.0);
}

#[test]
fn a_damped_step_is_the_damping_times_the_step() {
    for meta in [None, Some(10.0)] {
        let mut f = Field::new(&[0.0, 0.0], random_upper(2, 5), &[0.01; 3], 1, 1.0, 0.01);
        let mut gs = GradScratch::new(2, 4);
        gs.grad.copy_from_slice(&[0.3, -0.2, 0.0, 0.1]);
        gs.grad2.copy_from_slice(&[0.5, 0.2, 0.0, 0.4]);
        let m0 = f.metric.m().to_vec();
        let (mut full, mut damped) = (f.clone(), f.clone());
        step_metric(&mut full, &gs, meta, 1.0);
        step_metric(&mut damped, &gs, meta, 0.25);
        let mut scaled = gs.clone();
        scaled.grad.iter_mut().chain(scaled.grad2.iter_mut()).for_each(|g| *g *= 0.25);
        step_metric(&mut f, &scaled, meta, 1.0);
        assert_eq!(damped, f, "damping is the derivatives scaled ({meta:?})");
        for i in [0, 1, 3] {
            let (a, b) = (full.metric.m()[i] - m0[i], damped.metric.m()[i] - m0[i]);
            assert!(a != 0.0, "entry {i} moved");
            if meta.is_none() {
                assert!((b - 0.25 * a).abs() <= 1e-12 * a.abs(), "entry {i}: {b} vs {a}");
            }
        }
    }
}

#[test]
fn transient_damping_changes_learning_and_can_be_switched_off() {
    let (x, y) = data(2, 1, 300, 21);
    let run = |damping: bool| {
        let mut model = RfwrParams::new(2, 1).transient_damping(damping).build().unwrap();
        let mut yp = [0.0];
        for _ in 0..3 {
            for i in 0..300 {
                model.update(&x[2 * i..2 * i + 2], &y[i..i + 1], &mut yp).unwrap();
            }
        }
        model
    };
    let (on, off) = (run(true), run(false));
    assert!(RfwrParams::new(2, 1).transient_damping);
    assert_ne!(on.fields(), off.fields());
    // The trace is kept either way (so the switch can be flipped on a trained model).
    assert!(off.fields().iter().any(|f| f.e_fit > 0.0));
}

#[test]
fn outlier_rule_reinitialises_active_outliers_only() {
    let mut model = RfwrParams::new(2, 1).seed(7).build().unwrap();
    let metric = Metric::scaled_identity(2, 25.0, false).unwrap();
    for k in 0..12 {
        let c = [k as f64 * 0.1, 0.0];
        let mut f = Field::new(&c, metric.clone(), &[1e-3; 3], 1, 0.995, 1000.0);
        f.traces_on = true;
        f.n_data = 100.0;
        f.w_sum = 50.0;
        f.e_out[0] = 0.5 + 0.01 * k as f64;
        f.beta[2] = 1.0;
        model.fields_mut().push(f);
    }
    model.fields_mut()[3].e_out[0] = 40.0;
    let mut active = vec![0.0; 12];
    active[3] = 0.5;
    model.run_outlier_rule(&active);
    assert_eq!(model.stats().reinitialised, 1);
    let f = &model.fields()[3];
    assert_eq!(f.c, vec![3.0 * 0.1, 0.0]);
    assert!(!f.traces_on && f.w_sum == 0.0 && f.beta[2] == 0.0);
    let eps = f.metric.m()[0] / 5.0;
    assert!(eps >= 1.0 && (f.metric.d()[0] - 25.0 * eps * eps).abs() < 1e-9);
    assert_eq!(f.metric.d()[1], 0.0);
    // An outlier that the sample did not activate is left alone...
    model.fields_mut()[8].e_out[0] = 40.0;
    active[3] = 0.0;
    active[5] = 0.5;
    model.run_outlier_rule(&active);
    assert_eq!(model.stats().reinitialised, 1);
    assert_eq!(model.fields()[8].e_out[0], 40.0);
    // ... and so is an unusually good field.
    model.fields_mut()[8].e_out[0] = 0.5;
    model.fields_mut()[5].e_out[0] = -30.0;
    model.run_outlier_rule(&active);
    assert_eq!(model.stats().reinitialised, 1);
    // The same field, when bad and active, is reset.
    model.fields_mut()[5].e_out[0] = 40.0;
    model.run_outlier_rule(&active);
    assert_eq!(model.stats().reinitialised, 2);
}

#[test]
fn outlier_rule_ignores_samples_at_the_edge_of_a_field() {
    // A field activated at or below w_gen (0.1 by default) does not count the sample as
    // its own (§3.1.3), so the sample cannot re-initialise it; just above w_gen it can.
    let mut model = RfwrParams::new(2, 1).seed(3).build().unwrap();
    let w_gen = model.params().w_gen;
    let metric = Metric::scaled_identity(2, 25.0, false).unwrap();
    for k in 0..12 {
        let mut f =
            Field::new(&[k as f64 * 0.1, 0.0], metric.clone(), &[1e-3; 3], 1, 0.995, 1000.0);
        f.traces_on = true;
        f.n_data = 100.0;
        f.w_sum = 50.0;
        f.e_out[0] = 0.5 + 0.01 * k as f64;
        model.fields_mut().push(f);
    }
    model.fields_mut()[4].e_out[0] = 40.0;
    let mut active = vec![0.0; 12];
    for w in [1e-3, 0.05, w_gen] {
        active[4] = w;
        let before = model.clone();
        model.run_outlier_rule(&active);
        assert_eq!(model, before, "activation {w}");
    }
    active[4] = w_gen * 1.01;
    model.run_outlier_rule(&active);
    assert_eq!(model.stats().reinitialised, 1);
    assert_eq!(model.fields()[4].e_out[0], 0.0);
}

#[test]
fn pruning_removes_the_field_with_the_larger_determinant() {
    let mut model = RfwrParams::new(2, 1).update_d(false).build().unwrap();
    let mut yp = [0.0];
    model.update(&[0.0, 0.0], &[1.0], &mut yp).unwrap();
    let narrow = Metric::scaled_identity(2, 36.0, false).unwrap();
    model.fields_mut().push(Field::new(&[0.01, 0.0], narrow, &[1e-3; 3], 1, 0.995, 1.0));
    model.update(&[0.005, 0.0], &[1.0], &mut yp).unwrap();
    assert_eq!(model.n_fields(), 1);
    assert_eq!(model.stats().pruned, 1);
    assert_eq!(model.fields()[0].metric.d()[0], 25.0);
}

fn cross_model(seed: u64, epochs: usize) -> Rfwr {
    let mut bench = crate::datasets::CrossBenchmark::new(crate::datasets::CrossDim::D2, 1);
    let train = bench.training(200);
    let mut model = RfwrParams::new(2, 1).seed(seed).build().unwrap();
    let mut yp = [0.0];
    for _ in 0..epochs {
        for i in 0..train.len() {
            model.update(train.xi(i), train.yi(i), &mut yp).unwrap();
        }
    }
    model
}

#[test]
fn same_seed_same_model_and_serde_round_trip() {
    let a = cross_model(3, 5);
    let b = cross_model(3, 5);
    assert_eq!(a, b);
    let text = serde_json::to_string(&a).unwrap();
    let back: Rfwr = serde_json::from_str(&text).unwrap();
    assert_eq!(a, back);
    let (mut y1, mut y2) = ([0.0], [0.0]);
    a.predict(&[0.3, -0.2], &mut y1).unwrap();
    back.predict(&[0.3, -0.2], &mut y2).unwrap();
    assert_eq!(y1, y2);
    let mut c = back.clone();
    let mut d = a.clone();
    let (mut p1, mut p2) = ([0.0], [0.0]);
    c.update(&[0.1, 0.1], &[0.5], &mut p1).unwrap();
    d.update(&[0.1, 0.1], &[0.5], &mut p2).unwrap();
    assert_eq!(c, d);
}

/// Eq. 4 evaluated from the public field views, with the inputs where `!keep` left out of
/// the local models and, if `in_activations`, out of the distances too (at each field's
/// centre); trusted fields only, unless none is active.
fn eq4_masked(model: &Rfwr, x: &[f64], keep: &[bool], in_activations: bool) -> Vec<f64> {
    let (n, m) = (model.n_in(), model.n_out());
    let (mut trusted, mut all) = ((0.0, vec![0.0; m]), (0.0, vec![0.0; m]));
    for f in model.fields() {
        let dx: Vec<f64> = (0..n).map(|i| x[i] - f.c[i]).collect();
        let dq: Vec<f64> =
            (0..n).map(|i| if in_activations && !keep[i] { 0.0 } else { dx[i] }).collect();
        let mut q = 0.0;
        for i in 0..n {
            for j in 0..n {
                q += dq[i] * f.metric.d_at(i, j) * dq[j];
            }
        }
        let w = (-0.5 * q).exp();
        if w <= model.params().cutoff {
            continue;
        }
        let sums = if model.is_trusted(f) { vec![&mut trusted, &mut all] } else { vec![&mut all] };
        for (sw, sy) in sums {
            *sw += w;
            for (j, v) in sy.iter_mut().enumerate() {
                let slopes: f64 =
                    (0..n).filter(|&i| keep[i]).map(|i| f.beta[i * m + j] * dx[i]).sum();
                *v += w * (f.beta[n * m + j] + slopes);
            }
        }
    }
    let (sw, sy) = if trusted.0 > 0.0 { trusted } else { all };
    sy.iter().map(|v| if sw > 0.0 { v / sw } else { 0.0 }).collect()
}

#[test]
fn masked_predictions_are_eq4_on_the_kept_inputs() {
    // A full metric couples the inputs, so leaving one out of the distance is not the same
    // as leaving out its diagonal entry.
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let mut model = RfwrParams::new(3, 2).init_d(8.0).seed(2).build().unwrap();
    let mut yp = [0.0; 2];
    for _ in 0..3000 {
        let x: Vec<f64> = (0..3).map(|_| rng.random_range(-1.0..1.0)).collect();
        let y = [x[0] * x[1] + x[2], (2.0 * x[0]).sin() - x[2] * x[2]];
        model.update(&x, &y, &mut yp).unwrap();
    }
    assert!(model.fields().iter().any(|f| f.metric.d_at(0, 2).abs() > 1e-3), "coupled metric");
    let masks = [[true, true, true], [true, false, true], [false, true, false]];
    let mut differ = 0;
    for _ in 0..50 {
        let x: Vec<f64> = (0..3).map(|_| rng.random_range(-1.2..1.2)).collect();
        for keep in &masks {
            let (mut slopes, mut inputs) = ([0.0; 2], [0.0; 2]);
            model.predict_with_inputs(&x, keep, &mut slopes).unwrap();
            model.predict_on_inputs(&x, keep, &mut inputs).unwrap();
            for (got, want) in [
                (slopes, eq4_masked(&model, &x, keep, false)),
                (inputs, eq4_masked(&model, &x, keep, true)),
            ] {
                for j in 0..2 {
                    assert!(
                        (got[j] - want[j]).abs() <= 1e-12 * (1.0 + want[j].abs()),
                        "{got:?} {want:?}"
                    );
                }
            }
            if keep.iter().all(|k| *k) {
                let mut full = [0.0; 2];
                model.predict(&x, &mut full).unwrap();
                assert_eq!(full, inputs);
                assert_eq!(full, slopes);
            } else if slopes != inputs {
                differ += 1;
            }
        }
    }
    assert!(differ > 50, "the two masks differ on most points ({differ} of 100)");
    // Bad input: typed errors.
    let mut y = [0.0; 2];
    assert!(model.predict_on_inputs(&[0.0, 0.0, f64::NAN], &[true; 3], &mut y).is_err());
    assert!(model.predict_on_inputs(&[0.0; 3], &[true; 2], &mut y).is_err());
    assert!(model.predict_on_inputs(&[0.0; 3], &[true; 3], &mut [0.0]).is_err());
}

#[test]
fn update_reports_the_prediction_made_before_learning() {
    let mut model = cross_model(1, 2);
    let mut before = [0.0];
    model.predict(&[0.2, 0.4], &mut before).unwrap();
    let mut reported = [0.0];
    model.update(&[0.2, 0.4], &[3.0], &mut reported).unwrap();
    assert!((before[0] - reported[0]).abs() < 1e-12);
}

#[test]
fn bad_input_is_rejected_and_leaves_the_model_unchanged() {
    let mut model = cross_model(1, 1);
    let before = model.clone();
    let mut yp = [0.0];
    assert!(matches!(
        model.update(&[f64::NAN, 0.0], &[1.0], &mut yp),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        model.update(&[0.0, 0.0], &[f64::INFINITY], &mut yp),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(model.update(&[0.0], &[1.0], &mut yp), Err(Error::DimensionMismatch { .. })));
    assert!(matches!(
        model.update(&[0.0, 0.0], &[1.0, 2.0], &mut yp),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        model.update(&[0.0, 0.0], &[1.0], &mut []),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(model.predict(&[0.0, f64::NEG_INFINITY], &mut yp).is_err());
    let mut p = Prediction::new(2, 2);
    assert!(model.predict_full(&[0.0, 0.0], &mut p).is_err());
    assert!(crate::Learner::learn(&mut model, &[0.0, f64::NAN], &[1.0]).is_err());
    assert_eq!(model, before);
}

#[test]
fn parameters_are_validated_in_one_place() {
    let bad = [
        RfwrParams::new(0, 1),
        RfwrParams::new(2, 0),
        RfwrParams::new(2, 1).init_d(-1.0),
        RfwrParams::new(2, 1).init_d_values(vec![1.0, 2.0, 3.0]),
        RfwrParams::new(2, 1).w_gen(0.0),
        RfwrParams::new(2, 1).w_prune(0.05),
        RfwrParams::new(2, 1).init_lambda(1.5),
        RfwrParams::new(2, 1).init_alpha(f64::NAN),
        RfwrParams::new(2, 1).penalty(-1.0),
        RfwrParams::new(2, 1).init_ridge(0.0),
        RfwrParams::new(2, 1).cutoff(0.5),
        RfwrParams::new(2, 1).norm_in(vec![1.0, 0.0]),
        RfwrParams::new(2, 1).outlier_phi(0.0),
    ];
    for p in bad {
        assert!(matches!(p.build(), Err(Error::InvalidParam { .. })), "{p:?}");
    }
    let mut p = RfwrParams::new(2, 1);
    p.set_text("init_d", "4,9").unwrap();
    p.set_text("kernel", "bisquare").unwrap();
    p.set_text("diag_only", "true").unwrap();
    p.set_text("norm_in", "2,3").unwrap();
    assert!(p.build().is_ok());
    assert!(matches!(p.set_text("nope", "1"), Err(Error::UnknownParam { .. })));
    assert!(matches!(p.set_text("w_gen", "abc"), Err(Error::InvalidParam { .. })));
    for key in p.keys() {
        let value = match *key {
            "kernel" => "gaussian",
            "diag_only" | "meta" | "update_d" | "update_ridge" | "transient_damping"
            | "trace_penalty" => "false",
            "seed" => "3",
            _ => "0.5",
        };
        p.set_text(key, value).unwrap();
    }
}

#[test]
fn vector_outputs_share_one_field_set() {
    // Proportional outputs give proportional predictions: every output column sees the
    // same activations, P and metric.
    let (x, y1) = data(2, 1, 400, 13);
    let mut model = RfwrParams::new(2, 2).build().unwrap();
    let mut yp = [0.0; 2];
    for _ in 0..3 {
        for i in 0..400 {
            model.update(&x[2 * i..2 * i + 2], &[y1[i], -2.0 * y1[i]], &mut yp).unwrap();
        }
    }
    for q in [[0.1, 0.2], [-0.5, 0.7]] {
        let mut y = [0.0; 2];
        model.predict(&q, &mut y).unwrap();
        assert!((y[1] + 2.0 * y[0]).abs() < 1e-9 * (1.0 + y[0].abs()), "{y:?}");
    }
    assert_eq!(crate::Learner::n_fields(&model), vec![model.n_fields()]);
}

#[test]
fn normalisation_is_equivalent_to_scaling_the_data() {
    let (x, y) = data(2, 1, 300, 17);
    let mut plain = RfwrParams::new(2, 1).build().unwrap();
    let mut scaled =
        RfwrParams::new(2, 1).norm_in(vec![2.0, 0.5]).norm_out(vec![4.0]).build().unwrap();
    let mut yp = [0.0];
    for i in 0..300 {
        plain.update(&x[2 * i..2 * i + 2], &y[i..i + 1], &mut yp).unwrap();
        let xs = [2.0 * x[2 * i], 0.5 * x[2 * i + 1]];
        scaled.update(&xs, &[4.0 * y[i]], &mut yp).unwrap();
    }
    let (mut a, mut b) = ([0.0], [0.0]);
    plain.predict(&[0.3, -0.4], &mut a).unwrap();
    scaled.predict(&[0.6, -0.2], &mut b).unwrap();
    assert!((4.0 * a[0] - b[0]).abs() < 1e-9, "{a:?} {b:?}");
}

#[test]
fn jacobian_slope_and_confidence() {
    let model = cross_model(2, 10);
    let mut p = Prediction::new(2, 1);
    for q in [[0.1, 0.05], [-0.6, 0.3], [0.8, -0.9]] {
        model.predict_full(&q, &mut p).unwrap();
        let mut y = [0.0];
        model.predict(&q, &mut y).unwrap();
        assert!((y[0] - p.y[0]).abs() < 1e-12);
        assert!(p.confidence[0] > 0.0 && p.max_activation > 0.0);
        let h = 1e-6;
        for i in 0..2 {
            let (mut a, mut b) = (q, q);
            a[i] += h;
            b[i] -= h;
            let (mut ya, mut yb) = ([0.0], [0.0]);
            model.predict(&a, &mut ya).unwrap();
            model.predict(&b, &mut yb).unwrap();
            let fd = (ya[0] - yb[0]) / (2.0 * h);
            assert!(
                (fd - p.jacobian[i]).abs() < 1e-5 * (1.0 + fd.abs()),
                "{i}: {fd} vs {}",
                p.jacobian[i]
            );
        }
    }
    // Far outside every field: no activation, prediction 0.
    model.predict_full(&[50.0, 50.0], &mut p).unwrap();
    assert_eq!((p.y[0], p.max_activation, p.confidence[0]), (0.0, 0.0, 0.0));
}

#[test]
fn learns_the_cross_function() {
    let mut bench = crate::datasets::CrossBenchmark::new(crate::datasets::CrossDim::D2, 1);
    let train = bench.training(500);
    let test = bench.test();
    let mut model = RfwrParams::new(2, 1).seed(1).build().unwrap();
    let mut yp = [0.0];
    let mut rng = Pcg64::seed_from_u64(5);
    for _ in 0..20 {
        for _ in 0..500 {
            let i = rng.random_range(0..500);
            model.update(train.xi(i), train.yi(i), &mut yp).unwrap();
        }
    }
    let mut pred = vec![0.0; test.len()];
    for i in 0..test.len() {
        model.predict(test.xi(i), &mut pred[i..i + 1]).unwrap();
    }
    let nmse = crate::metrics::nmse(&pred, &test.y, 1)[0];
    assert!(nmse < 0.1, "nMSE {nmse}");
    assert!(model.n_fields() > 10);
}

#[test]
fn models_are_send_and_sync() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<Rfwr>();
    assert_send_sync::<RfwrParams>();
    assert_send_sync::<Prediction>();
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn rls_equals_ridge_regression_for_random_weights(seed in 0u64..1000, n in 1usize..4, m in 1usize..3) {
        let (x, y) = data(n, m, 12, seed);
        let mut rng = Pcg64::seed_from_u64(seed ^ 77);
        let c: Vec<f64> = (0..n).map(|_| rng.random_range(-0.5..0.5)).collect();
        let ridge: Vec<f64> = (0..=n).map(|_| rng.random_range(0.1..1.0)).collect();
        let mut f = Field::new(&c, Metric::scaled_identity(n, 1.0, false).unwrap(), &ridge, m, 1.0, 1.0);
        let mut b = buffers(n, m);
        let mut rows = Vec::new();
        for i in 0..12 {
            let w: f64 = rng.random_range(0.01..1.0);
            f.tilde(&x[i * n..(i + 1) * n], &mut b.xt);
            f.rls(&b.xt, &y[i * m..(i + 1) * m], w, 1.0, &mut b.e, &mut b.px, &mut b.u).unwrap();
            rows.push((b.xt.clone(), y[i * m..(i + 1) * m].to_vec(), w));
        }
        for (i, r) in ridge.iter().enumerate() {
            let mut xr = vec![0.0; n + 1];
            xr[i] = *r;
            rows.push((xr, vec![0.0; m], 1.0));
        }
        let reference = wls(&rows, n + 1, m);
        for (a, r) in f.beta.iter().zip(&reference) {
            prop_assert!((a - r).abs() < 1e-9 * (1.0 + r.abs()));
        }
    }

    #[test]
    fn loo_closed_form_equals_refits_for_random_metrics(seed in 0u64..1000, d0 in 0.5f64..10.0) {
        let (x, y) = data(2, 1, 14, seed);
        let metric = random_upper(2, seed);
        let mut metric = metric;
        for v in metric.m_mut() {
            *v *= d0.sqrt();
        }
        metric.refresh_d();
        let ridge = [0.1, 0.1, 0.1];
        let prob = BatchProblem {
            c: &[0.0, 0.0], metric: &metric, kernel: Kernel::Gaussian, ridge: &ridge,
            penalty: Penalty::squares(0.0), x: &x, y: &y, m: 1,
        };
        let closed = prob.loo_cost().unwrap();
        let refits = prob.loo_cost_by_refits().unwrap();
        prop_assert!((closed - refits).abs() < 1e-9 * (1.0 + refits));
    }
}

#[test]
fn growth_guard_bounds_the_field_size() {
    let mut bench = crate::datasets::CrossBenchmark::new(crate::datasets::CrossDim::D2, 2);
    let train = bench.training(300);
    let floor = Metric::scaled_identity(2, 25.0, false).unwrap().log_det() - 2f64.ln();
    let mut model = RfwrParams::new(2, 1).max_growth(2.0).build().unwrap();
    let mut yp = [0.0];
    for _ in 0..10 {
        for i in 0..train.len() {
            model.update(train.xi(i), train.yi(i), &mut yp).unwrap();
            for f in model.fields() {
                assert!(f.metric.log_det() >= floor - 1e-9);
            }
        }
    }
    assert!(RfwrParams::new(2, 1).max_growth(0.5).build().is_err());
}

/// Streams `rows` samples `y = 0.5 + x1 + N(0, 0.01)` with an irrelevant second input
/// `U(-0.1, 0.1)` through one field (fixed metric, `λ = 1`, ridge 0.3 on the inputs); the
/// traces start after `skip` samples. Returns the field, the data and the ridge.
fn ridge_stream(rows: usize, seed: u64, skip: usize) -> (Field, Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let noise = rand_distr::Normal::new(0.0, 0.1).unwrap();
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for _ in 0..rows {
        let (a, b) = (rng.random_range(-1.0..1.0), rng.random_range(-0.1..0.1));
        x.extend([a, b]);
        y.push(0.5 + a + rng.sample(noise));
    }
    let ridge = vec![0.3, 0.3, 1e-3];
    let metric = Metric::diagonal(&[2.0, 2.0]).unwrap();
    let mut f = Field::new(&[0.0, 0.0], metric, &ridge, 1, 1.0, 1.0);
    f.traces_on = true;
    let mut b = buffers(2, 1);
    for i in 0..rows {
        f.tilde(&x[2 * i..2 * i + 2], &mut b.xt);
        let w = Kernel::Gaussian.weight(f.metric.quad(&b.xt[..2]));
        let info = f.rls(&b.xt, &y[i..i + 1], w, 1.0, &mut b.e, &mut b.px, &mut b.u).unwrap();
        if i >= skip {
            f.update_w_e(w, 1.0, &b.e, info);
            f.update_h_r(w, 1.0, &b.xt, &b.e, info);
        }
    }
    (f, x, y, ridge)
}

#[test]
fn incremental_ridge_gradient_agrees_with_the_batch_gradient_once_the_model_is_determined() {
    // Eq. 21 with the traces of a long stream against the exact batch derivative of
    // eq. 12 on the same data. Traces that include the first samples (β still ≈ 0, so
    // e_cv ≈ y is correlated with x̃) carry a bias that no later sample removes; started
    // after n + 1 samples (the model's rule) the irrelevant input's derivative agrees.
    let batch_of = |f: &Field, x: &[f64], y: &[f64], ridge: &[f64]| {
        let prob = BatchProblem {
            c: &f.c,
            metric: &f.metric,
            kernel: Kernel::Gaussian,
            ridge,
            penalty: Penalty::squares(0.0),
            x,
            y,
            m: 1,
        };
        prob.gradient().unwrap().1
    };
    let (f, x, y, ridge) = ridge_stream(20000, 5, 0);
    let batch = batch_of(&f, &x, &y, &ridge);
    let early = super::metric::ridge_gradient(&f, 0);
    assert!(early.abs() > 1e4 * batch[0].abs(), "{early} vs {}", batch[0]);
    let (f, x, y, ridge) = ridge_stream(20000, 5, 3);
    let batch = batch_of(&f, &x, &y, &ridge);
    let late = super::metric::ridge_gradient(&f, 1);
    assert!(late * batch[1] > 0.0 && (late / batch[1] - 1.0).abs() < 0.5, "{late} vs {}", batch[1]);
    assert!(super::metric::ridge_gradient(&f, 0).abs() < 1e-3 * early.abs());
}

#[test]
fn paper_default_metric_sits_between_two_basins_on_the_narrow_ridge() {
    // Why the outlier re-initialisation matters (docs/rfwr.md): for a field centred on the
    // narrow ridge of the cross function, the batch cost of eq. 12 along D_22 (D_11 = 25)
    // is higher at the paper's D_def = 25 than both at a much wider field (the "global
    // regression" basin the paper warns about) and at the narrow optimum across the ridge.
    let mut rng = Pcg64::seed_from_u64(9);
    let noise = rand_distr::Normal::new(0.0, 0.1).unwrap();
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for _ in 0..4000 {
        let (a, b) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        x.extend([a, b]);
        y.push(crate::datasets::cross(a, b) + rng.sample(noise));
    }
    let cost = |d22: f64| {
        let metric = Metric::diagonal(&[25.0, d22]).unwrap();
        let prob = BatchProblem {
            c: &[0.5, 0.0],
            metric: &metric,
            kernel: Kernel::Gaussian,
            ridge: &[1e-3; 3],
            penalty: Penalty::squares(1e-7),
            x: &x,
            y: &y,
            m: 1,
        };
        prob.cost().unwrap()
    };
    let (wide, default, narrow) = (cost(1.0), cost(25.0), cost(316.0));
    assert!(default > 1.2 * wide && default > 1.8 * narrow, "{wide} {default} {narrow}");
}
