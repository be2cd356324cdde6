//! Batch PLS / PCR / CPR against ordinary least squares and the properties the LWPR
//! paper states; LWPLS against LWR.

use lwl::projection::{Method, Stop, fit};
use lwl::{Error, Learner, LwplsParams, LwrParams};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;

fn gaussian(rng: &mut Pcg64) -> f64 {
    rng.sample(StandardNormal)
}

/// Ordinary least squares with intercept by normal equations and Gauss-Jordan elimination.
fn ols(x: &[f64], n: usize, y: &[f64]) -> Vec<f64> {
    let rows = y.len();
    let p = n + 1;
    let mut a = vec![0.0; p * (p + 1)];
    for k in 0..rows {
        let mut r: Vec<f64> = x[k * n..(k + 1) * n].to_vec();
        r.push(1.0);
        for u in 0..p {
            for v in 0..p {
                a[u * (p + 1) + v] += r[u] * r[v];
            }
            a[u * (p + 1) + p] += r[u] * y[k];
        }
    }
    let w = p + 1;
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
    (0..p).map(|u| a[u * w + p] / a[u * w + u]).collect()
}

fn correlated_data(rows: usize, n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mix: Vec<f64> = (0..n * n).map(|_| gaussian(&mut rng)).collect();
    let mut x = Vec::new();
    let mut y = Vec::new();
    for _ in 0..rows {
        let z: Vec<f64> = (0..n).map(|_| gaussian(&mut rng)).collect();
        let xr: Vec<f64> = (0..n).map(|i| (0..n).map(|j| mix[i * n + j] * z[j]).sum()).collect();
        y.push(
            xr.iter().enumerate().map(|(j, v)| (j as f64 - 1.5) * v).sum::<f64>()
                + 0.3 * gaussian(&mut rng)
                + 2.0,
        );
        x.extend(xr);
    }
    (x, y)
}

#[test]
fn full_rank_pls_pcr_cpr_equal_ordinary_least_squares() {
    let n = 5;
    let (x, y) = correlated_data(200, n, 1);
    let beta = ols(&x, n, &y);
    let mut rng = Pcg64::seed_from_u64(2);
    for method in Method::ALL {
        let m = fit(method, &x, n, &y, None, Stop::Fixed(n), 4.0).unwrap();
        assert_eq!(m.n_projections(), n, "{method:?}");
        for _ in 0..10 {
            let q: Vec<f64> = (0..n).map(|_| gaussian(&mut rng)).collect();
            let want: f64 = (0..n).map(|j| beta[j] * q[j]).sum::<f64>() + beta[n];
            let got = m.predict(&q);
            assert!((got - want).abs() < 1e-8 * (1.0 + want.abs()), "{method:?}: {got} vs {want}");
        }
    }
}

#[test]
fn weighted_full_rank_pls_equals_weighted_least_squares() {
    // Integer weights are replicated samples: weighted PLS = OLS on the replicated data.
    let n = 3;
    let (x, y) = correlated_data(40, n, 3);
    let w: Vec<f64> = (0..40).map(|k| (k % 3) as f64).collect();
    let (mut xr, mut yr) = (Vec::new(), Vec::new());
    for k in 0..40 {
        for _ in 0..(k % 3) {
            xr.extend_from_slice(&x[k * n..(k + 1) * n]);
            yr.push(y[k]);
        }
    }
    let beta = ols(&xr, n, &yr);
    let m = fit(Method::Pls, &x, n, &y, Some(&w), Stop::Fixed(n), 4.0).unwrap();
    let q = [0.3, -1.0, 0.7];
    let want: f64 = (0..n).map(|j| beta[j] * q[j]).sum::<f64>() + beta[n];
    assert!((m.predict(&q) - want).abs() < 1e-9);
}

fn spherical_linear(
    rows: usize,
    n: usize,
    grad: &[f64],
    noise: f64,
    seed: u64,
) -> (Vec<f64>, Vec<f64>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let mut x = Vec::new();
    let mut y = Vec::new();
    for _ in 0..rows {
        let z: Vec<f64> = (0..n).map(|_| gaussian(&mut rng)).collect();
        y.push(z.iter().zip(grad).map(|(a, b)| a * b).sum::<f64>() + noise * gaussian(&mut rng));
        x.extend(z);
    }
    (x, y)
}

#[test]
fn one_projection_recovers_the_gradient_on_spherical_inputs() {
    let n = 6;
    let grad = [1.0, -2.0, 0.5, 0.0, 3.0, -1.0];
    let gn = grad.iter().map(|g| g * g).sum::<f64>().sqrt();
    let (x, y) = spherical_linear(20_000, n, &grad, 0.1, 4);
    for method in [Method::Pls, Method::Cpr1, Method::Cpr2] {
        let m = fit(method, &x, n, &y, None, Stop::Fixed(1), 4.0).unwrap();
        let u = m.direction(0);
        let cos: f64 = u.iter().zip(&grad).map(|(a, b)| a * b).sum::<f64>() / gn;
        assert!(cos.abs() > 0.995, "{method:?}: cos {cos}");
    }
    // PCR's first direction is a principal axis of an isotropic cloud: unrelated to y.
    let pcr = fit(Method::Pcr, &x, n, &y, None, Stop::Fixed(1), 4.0).unwrap();
    let cos: f64 = pcr.direction(0).iter().zip(&grad).map(|(a, b)| a * b).sum::<f64>() / gn;
    assert!(cos.abs() < 0.9, "PCR cos {cos}");
}

#[test]
fn pcr_ignores_the_output_and_pays_for_a_high_variance_irrelevant_input() {
    // x₁ relevant (sd 1), x₂ irrelevant with sd 5. PLS and CPR still pick up some of x₂
    // through its chance correlation with y (about 5/√2000 in direction), PCR all of it.
    let mut rng = Pcg64::seed_from_u64(5);
    let (mut x, mut y, mut y2) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..2000 {
        let a = gaussian(&mut rng);
        let b = 5.0 * gaussian(&mut rng);
        x.extend([a, b]);
        y.push(2.0 * a + 0.1 * gaussian(&mut rng));
        y2.push(-7.0 * a + gaussian(&mut rng));
    }
    let pcr = fit(Method::Pcr, &x, 2, &y, None, Stop::Fixed(1), 4.0).unwrap();
    let pcr2 = fit(Method::Pcr, &x, 2, &y2, None, Stop::Fixed(1), 4.0).unwrap();
    // Same direction whatever the output.
    assert_eq!(pcr.direction(0), pcr2.direction(0));
    assert!(pcr.direction(0)[1].abs() > 0.99, "PCR follows the variance: {:?}", pcr.direction(0));
    let nmse = |m: &lwl::projection::ProjectionModel| {
        let var = y.iter().map(|v| v * v).sum::<f64>() / y.len() as f64;
        (0..y.len()).map(|k| (m.predict(&x[2 * k..2 * k + 2]) - y[k]).powi(2)).sum::<f64>()
            / y.len() as f64
            / var
    };
    let pls = fit(Method::Pls, &x, 2, &y, None, Stop::Fixed(1), 4.0).unwrap();
    let cpr = fit(Method::Cpr2, &x, 2, &y, None, Stop::Fixed(1), 4.0).unwrap();
    assert!(nmse(&pcr) > 0.9, "PCR {}", nmse(&pcr));
    assert!(nmse(&pls) < 0.3, "PLS {}", nmse(&pls));
    assert!(nmse(&cpr) < 0.3, "CPR2 {}", nmse(&cpr));
}

#[test]
fn ratio_stop_rule_follows_eq5() {
    let n = 4;
    let (x, y) = correlated_data(300, n, 6);
    for phi in [0.05, 0.5, 0.99] {
        let m = fit(Method::Pls, &x, n, &y, None, Stop::Ratio { phi, max: n }, 4.0).unwrap();
        let sse = m.residual_sse();
        let r = m.n_projections();
        assert!(r >= 1);
        for i in 2..=r {
            assert!(sse[i] < phi * sse[i - 1], "kept projection {i} must satisfy eq. 5");
        }
        if r < n {
            // The next projection (from a fixed-count fit) would have failed the ratio.
            let full = fit(Method::Pls, &x, n, &y, None, Stop::Fixed(r + 1), 4.0).unwrap();
            let s = full.residual_sse();
            assert!(!(s[r + 1] < phi * s[r]));
        }
    }
}

#[test]
fn projection_bad_input_is_a_typed_error() {
    let x = [1.0, 2.0, 3.0, 4.0];
    assert!(matches!(
        fit(Method::Pls, &x, 2, &[1.0], None, Stop::Fixed(1), 4.0),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        fit(Method::Pls, &x, 2, &[1.0, f64::NAN], None, Stop::Fixed(1), 4.0),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        fit(Method::Pls, &x, 2, &[1.0, 2.0], Some(&[1.0, -1.0]), Stop::Fixed(1), 4.0),
        Err(Error::InvalidParam { .. })
    ));
    assert!(matches!(
        fit(Method::Pls, &x, 2, &[1.0, 2.0], None, Stop::Ratio { phi: 0.0, max: 2 }, 4.0),
        Err(Error::InvalidParam { .. })
    ));
}

fn cross_like(n: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for _ in 0..n {
        let a: f64 = rng.random_range(-1.0..1.0);
        let b: f64 = rng.random_range(-1.0..1.0);
        let c: f64 = rng.random_range(-1.0..1.0);
        x.extend([a, b, c]);
        y.push(lwl::datasets::cross(a, b) + 0.3 * c);
        y.push(a * b);
    }
    (x, y)
}

#[test]
fn lwpls_with_all_projections_equals_lwr_without_ridge() {
    let (x, y) = cross_like(400, 7);
    let mut pls =
        LwplsParams::new(3, 2).h(6.0).loo(false).ridge(0.0).n_projections(3).build().unwrap();
    let mut lwr = LwrParams::new(3, 2).h(6.0).loo(false).ridge(0.0).build().unwrap();
    pls.add_batch(&x, &y).unwrap();
    lwr.add_batch(&x, &y).unwrap();
    pls.finish_training().unwrap();
    lwr.finish_training().unwrap();
    let mut rng = Pcg64::seed_from_u64(8);
    for _ in 0..30 {
        let q: Vec<f64> = (0..3).map(|_| rng.random_range(-0.9..0.9)).collect();
        let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
        let (mut sa, mut sb) = ([0.0; 6], [0.0; 6]);
        pls.predict_full(&q, &mut a, &mut sa).unwrap();
        lwr.predict_full(&q, &mut b, &mut sb).unwrap();
        for k in 0..2 {
            assert!((a[k] - b[k]).abs() < 1e-8, "{a:?} vs {b:?}");
        }
        for (s, t) in sa.iter().zip(&sb) {
            assert!((s - t).abs() < 1e-6 * (1.0 + t.abs()), "slope {s} vs {t}");
        }
    }
}

#[test]
fn lwpls_tree_equals_brute_force_and_selects_h() {
    let (x, y) = cross_like(1500, 9);
    let mut m = LwplsParams::new(3, 2).build().unwrap();
    m.add_batch(&x, &y).unwrap();
    m.finish_training().unwrap();
    assert!(m.model().has_index());
    let s = m.model().bandwidth_search().unwrap();
    assert_eq!(m.model().h(), s.best_h);
    assert!(m.mean_projections().unwrap() >= 1.0);
    let mut rng = Pcg64::seed_from_u64(10);
    for _ in 0..40 {
        let q: Vec<f64> = (0..3).map(|_| rng.random_range(-1.0..1.0)).collect();
        let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
        m.predict(&q, &mut a).unwrap();
        m.predict_brute(&q, &mut b).unwrap();
        for k in 0..2 {
            assert!((a[k] - b[k]).abs() <= 1e-12 * (1.0 + b[k].abs()));
        }
    }
}

#[test]
fn lwpls_bad_input_changes_nothing() {
    let mut m = LwplsParams::new(2, 1).loo(false).build().unwrap();
    let mut y = [0.0];
    assert!(matches!(m.predict(&[0.0, 0.0], &mut y), Err(Error::Empty(_))));
    m.learn(&[0.0, 0.0], &[1.0]).unwrap();
    let before = m.clone();
    assert!(m.learn(&[0.0, f64::NAN], &[1.0]).is_err());
    assert!(m.learn(&[0.0, 0.0, 0.0], &[1.0]).is_err());
    assert!(m.set_h(-2.0).is_err());
    assert_eq!(m, before);
    assert!(LwplsParams::new(2, 1).phi(0.0).build().is_err());
    assert!(LwplsParams::new(2, 1).n_projections(3).build().is_err());
    let mut p = LwplsParams::new(2, 1);
    assert!(matches!(
        lwl::learner::ParamText::set_text(&mut p, "init_d", "1"),
        Err(Error::UnknownParam { .. })
    ));
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<lwl::Lwpls>();
}

#[test]
fn projection_ridge_shrinks_each_univariate_regression() {
    // One input: s = ±(x − x̄), so β = Σ s·res / (Σ s² + ridge) in closed form.
    let x = [0.0, 1.0, 2.0, 4.0];
    let y = [1.0, 2.0, 2.5, 5.0];
    let (xm, ym) = (7.0 / 4.0, 10.5 / 4.0);
    let sxy: f64 = x.iter().zip(&y).map(|(a, b)| (a - xm) * (b - ym)).sum();
    let sxx: f64 = x.iter().map(|a| (a - xm).powi(2)).sum();
    for ridge in [0.0, 0.5, 10.0] {
        let m =
            lwl::projection::fit_ridge(Method::Pls, &x, 1, &y, None, Stop::Fixed(1), 4.0, ridge)
                .unwrap();
        let slope = sxy / (sxx + ridge);
        assert!((m.predict(&[3.0]) - (ym + slope * (3.0 - xm))).abs() < 1e-12);
    }
}

#[test]
fn reverse_accumulated_slope_equals_differences_of_predictions() {
    // The prediction is affine in x, so unit steps give the slope up to rounding; the
    // reverse accumulation through the deflations must agree for every method and count.
    let (x, y) = correlated_data(200, 5, 17);
    for method in Method::ALL {
        for k in 1..=5 {
            let m = fit(method, &x, 5, &y, None, Stop::Fixed(k), 4.0).unwrap();
            let base = [0.3, -0.2, 0.1, 0.5, -0.4];
            let y0 = m.predict(&base);
            let g = m.slope();
            for j in 0..5 {
                let mut xj = base;
                xj[j] += 1.0;
                let d = m.predict(&xj) - y0;
                assert!((g[j] - d).abs() < 1e-10 * (1.0 + d.abs()), "{method:?} k {k}: {g:?}");
            }
        }
    }
}

#[test]
fn fit_into_reuses_its_buffers_and_matches_fit() {
    use lwl::projection::{ProjectionModel, Workspace, fit_into};
    let (x, y) = correlated_data(150, 4, 19);
    let w: Vec<f64> = (0..150).map(|i| 0.1 + (i % 7) as f64).collect();
    let (mut m, mut ws) = (ProjectionModel::default(), Workspace::default());
    // A larger problem first, so the second fit runs in buffers that are too big.
    let (xb, yb) = correlated_data(400, 4, 23);
    fit_into(&mut m, &mut ws, Method::Cpr1, &xb, 4, &yb, None, Stop::Fixed(4), 4.0, 0.0).unwrap();
    for method in Method::ALL {
        let stop = Stop::Ratio { phi: 0.5, max: 4 };
        fit_into(&mut m, &mut ws, method, &x, 4, &y, Some(&w), stop, 4.0, 0.3).unwrap();
        let want = lwl::projection::fit_ridge(method, &x, 4, &y, Some(&w), stop, 4.0, 0.3).unwrap();
        assert_eq!(m, want, "{method:?}");
    }
    let before = m.clone();
    let bad =
        fit_into(&mut m, &mut ws, Method::Pls, &x[..7], 4, &y, None, Stop::Fixed(1), 4.0, 0.0);
    assert!(matches!(bad, Err(Error::DimensionMismatch { .. })));
    assert_eq!(m, before);
}
