//! Tests of the batch oracle: its cost against explicit leave-one-out refits, its search
//! against brute-force grids, its refit against weighted ridge least squares.

use super::RfwrParams;
use super::batch::invert;
use super::oracle::{FieldCost, OracleOptions, batch_oracle, minimise_field};
use crate::kernel::Kernel;
use crate::metric::{Metric, Penalty};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

/// `rows` samples of the cross function in `n` dimensions (the extra inputs are noise
/// the output does not depend on).
fn cross_data(n: usize, rows: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for _ in 0..rows {
        let row: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        y.push(crate::datasets::cross(row[0], row[1]) + 0.1 * rng.random_range(-1.0..1.0));
        x.extend(row);
    }
    (x, y)
}

/// Weighted ridge least squares by the normal equations with the fake points `r_k e_k`
/// (prior `diag(r²)`), excluding row `skip`; returns `β`.
fn ridge_wls(rows: &[(Vec<f64>, f64, f64)], ridge: &[f64], skip: usize) -> Vec<f64> {
    let n1 = ridge.len();
    let mut a = vec![0.0; n1 * n1];
    let mut b = vec![0.0; n1];
    for k in 0..n1 {
        a[k * n1 + k] = ridge[k] * ridge[k];
    }
    for (i, (xt, y, w)) in rows.iter().enumerate() {
        if i == skip {
            continue;
        }
        for r in 0..n1 {
            b[r] += w * xt[r] * y;
            for s in 0..n1 {
                a[r * n1 + s] += w * xt[r] * xt[s];
            }
        }
    }
    let p = invert(&a, n1).unwrap();
    (0..n1).map(|r| (0..n1).map(|s| p[r * n1 + s] * b[s]).sum()).collect()
}

/// `(x̃, y, w)` of the rows activated above `cutoff` by a diagonal Gaussian field.
fn active(x: &[f64], y: &[f64], c: &[f64], d: &[f64], cutoff: f64) -> Vec<(Vec<f64>, f64, f64)> {
    let n = c.len();
    let mut out = Vec::new();
    for (row, yi) in x.chunks_exact(n).zip(y) {
        let mut xt: Vec<f64> = row.iter().zip(c).map(|(a, b)| a - b).collect();
        let q: f64 = xt.iter().zip(d).map(|(v, dd)| dd * v * v).sum();
        let w = (-0.5 * q).exp();
        if w > cutoff {
            xt.push(1.0);
            out.push((xt, *yi, w));
        }
    }
    out
}

/// Eq. 10 (explicit leave-one-out refits) plus the penalty of eq. 12, diagonal `D`.
fn explicit_cost(rows: &[(Vec<f64>, f64, f64)], ridge: &[f64], d: &[f64], gamma: f64) -> f64 {
    let (mut s, mut w_sum) = (0.0, 0.0);
    for (i, (xt, yi, w)) in rows.iter().enumerate() {
        let beta = ridge_wls(rows, ridge, i);
        let pred: f64 = xt.iter().zip(&beta).map(|(a, b)| a * b).sum();
        s += w * (yi - pred).powi(2);
        w_sum += w;
    }
    s / w_sum + gamma * d.iter().map(|v| v * v).sum::<f64>()
}

#[test]
fn oracle_cost_equals_explicit_leave_one_out_refits_over_the_active_rows() {
    let (x, y) = cross_data(2, 60, 3);
    let c = [0.2, -0.1];
    let ridge = [0.05, 0.1, 0.02];
    let (gamma, cutoff) = (1e-4, 0.05);
    for d in [[4.0, 9.0], [25.0, 2.0], [0.5, 60.0]] {
        let metric = Metric::diagonal(&d).unwrap();
        let fc = FieldCost::new(
            &c,
            &ridge,
            &x,
            &y,
            1,
            Kernel::Gaussian,
            Penalty::squares(gamma),
            cutoff,
        );
        let got = fc.cost(&metric);
        let rows = active(&x, &y, &c, &d, cutoff);
        let want = explicit_cost(&rows, &ridge, &d, gamma);
        assert!((got - want).abs() < 1e-10 * want, "{d:?}: {got} vs {want}");
        // The cutoff matters for these metrics: over all rows the cost is another number.
        let all = explicit_cost(&active(&x, &y, &c, &d, 0.0), &ridge, &d, gamma);
        assert!((all - want).abs() > 1e-6 * want, "{d:?}: cutoff had no effect");
    }
}

#[test]
fn oracle_search_reaches_the_brute_force_minimum() {
    // Two inputs: the oracle's full grid + coordinate search + Nelder-Mead against a fine
    // brute-force grid (ln step 0.05) over the same range.
    let (x, y) = cross_data(2, 300, 5);
    let ridge = [1e-3; 3];
    let opts = OracleOptions::default();
    for c in [[0.5, 0.0], [0.0, 0.6], [-0.7, -0.7]] {
        let fc =
            FieldCost::new(&c, &ridge, &x, &y, 1, Kernel::Gaussian, Penalty::squares(1e-7), 0.001);
        let start = vec![25f64.ln(); 2];
        let found = fc.cost(&minimise_field(&fc, &[start.clone(), start], &opts));
        let mut brute = f64::INFINITY;
        let steps = ((opts.log_d_hi - opts.log_d_lo) / 0.05).round() as usize;
        for a in 0..=steps {
            for b in 0..=steps {
                let t = [opts.log_d_lo + 0.05 * a as f64, opts.log_d_lo + 0.05 * b as f64];
                let m = Metric::diagonal(&[t[0].exp(), t[1].exp()]).unwrap();
                brute = brute.min(fc.cost(&m));
            }
        }
        assert!(found <= brute * (1.0 + 1e-6), "{c:?}: oracle {found} vs brute force {brute}");
    }
    // Three inputs (no full grid): coordinate search from D_def against a coarse 3-D grid.
    let (x, y) = cross_data(3, 300, 6);
    let ridge = [1e-3; 4];
    let c = [0.5, 0.0, 0.1];
    let fc = FieldCost::new(&c, &ridge, &x, &y, 1, Kernel::Gaussian, Penalty::squares(1e-7), 0.001);
    let found = fc.cost(&minimise_field(&fc, &[vec![25f64.ln(); 3]], &opts));
    let mut brute = f64::INFINITY;
    let grid: Vec<f64> = (0..=20).map(|k| opts.log_d_lo + 0.5 * k as f64).collect();
    for a in &grid {
        for b in &grid {
            for g in &grid {
                let m = Metric::diagonal(&[a.exp(), b.exp(), g.exp()]).unwrap();
                brute = brute.min(fc.cost(&m));
            }
        }
    }
    assert!(found <= brute * (1.0 + 1e-6), "3-D: oracle {found} vs grid {brute}");
}

#[test]
fn oracle_model_holds_the_batch_fit_of_each_field() {
    let (x, y) = cross_data(2, 400, 8);
    let mut model = RfwrParams::new(2, 1).init_d(25.0).diag_only(true).seed(2).build().unwrap();
    let mut y_pred = [0.0];
    for _ in 0..3 {
        for (row, yi) in x.chunks_exact(2).zip(&y) {
            model.update(row, &[*yi], &mut y_pred).unwrap();
        }
    }
    let oracle = batch_oracle(&model, &x, &y, &OracleOptions::default()).unwrap();
    assert_eq!(oracle.fields.len(), model.n_fields());
    let p = model.params();
    for ((field, info), trained) in
        oracle.model.fields().iter().zip(&oracle.fields).zip(model.fields())
    {
        // The trained metric is one point of the search space: the optimum is no worse.
        assert!(info.cost <= info.cost_model * (1.0 + 1e-9), "{info:?}");
        let d = [info.d[0], info.d[3]];
        assert_eq!(field.metric.d_at(0, 0), d[0]);
        assert_eq!(field.metric.d_at(1, 1), d[1]);
        assert_eq!(field.c, trained.c);
        // β is the weighted ridge least squares fit of the active rows; n_data is Σw.
        let rows = active(&x, &y, &field.c, &d, p.cutoff);
        assert_eq!(rows.len(), info.rows);
        let beta = ridge_wls(&rows, &field.ridge, usize::MAX);
        for (a, b) in field.beta.iter().zip(&beta) {
            assert!((a - b).abs() < 1e-8 * (1.0 + b.abs()), "{:?} vs {beta:?}", field.beta);
        }
        let w_sum: f64 = rows.iter().map(|r| r.2).sum();
        assert!((field.n_data - w_sum).abs() < 1e-9 * w_sum);
        let fc =
            FieldCost::new(&field.c, &field.ridge, &x, &y, 1, p.kernel, p.penalty_term(), p.cutoff);
        assert!((fc.cost(&field.metric) - info.cost).abs() < 1e-12 * info.cost);
    }
    // The data must match the model's dimensions.
    assert!(batch_oracle(&model, &x[..5], &y[..2], &OracleOptions::default()).is_err());
}

#[test]
fn eq_12_prefers_splitting_the_metric_between_an_input_and_its_noisy_copy() {
    // §4.2's copy of x1 (noise sd 0.05): the minimum of eq. 12 with the copy in the metric is
    // lower than the minimum without it (the copy's column dropped, i.e. D_copy = 0), and
    // the optimum keeps a large D along the copy. If the 5-D search missed its minimum, the
    // true one is lower still; the 4-D search also starts from the 5-D optimum with D_copy
    // moved onto x1.
    let mut rng = Pcg64::seed_from_u64(21);
    let noise = rand_distr::Normal::new(0.0, 0.05).unwrap();
    let (mut x5, mut x4, mut y) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..3000 {
        let (a, b) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        let row = [a, b, 0.1 + 0.03 * rng.random_range(-1.0..1.0), rng.random_range(-0.1..0.1)];
        x4.extend(row);
        x5.extend(row);
        x5.push(a + rng.sample(noise));
        y.push(crate::datasets::cross(a, b) + rng.sample(noise));
    }
    let opts = OracleOptions { step: 0.5, ..OracleOptions::default() };
    let c5 = [0.3, 0.0, 0.1, 0.0, 0.3];
    let fc5 = FieldCost::new(
        &c5,
        &[0.25; 6],
        &x5,
        &y,
        1,
        Kernel::Gaussian,
        Penalty::squares(1e-7),
        0.001,
    );
    let m5 = minimise_field(&fc5, &[vec![25f64.ln(); 5]], &opts);
    let (j5, d5) = (fc5.cost(&m5), m5.d().to_vec());
    let fc4 = FieldCost::new(
        &c5[..4],
        &[0.25; 5],
        &x4,
        &y,
        1,
        Kernel::Gaussian,
        Penalty::squares(1e-7),
        0.001,
    );
    let merged = vec![(d5[0] + d5[4]).ln(), d5[1].ln(), d5[2].ln(), d5[3].ln()];
    let m4 = minimise_field(&fc4, &[merged, vec![25f64.ln(); 4]], &opts);
    let j4 = fc4.cost(&m4);
    assert!(j5 < j4, "with the copy {j5} ({d5:?}), without {j4} ({:?})", m4.d());
    assert!(d5[4] > 10.0, "{d5:?}");
}
