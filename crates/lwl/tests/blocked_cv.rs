//! Blocked k-fold cross-validation of the bandwidth (`cv_folds`, the default) against
//! independent references: a dense solve of eq. 2 (LWR) and a batch weighted PLS from
//! `lwl::projection` (LWPLS) on the samples outside the left-out segment, with the metric
//! of all the data held fixed.

use lwl::bandwidth::loo_predictions;
use lwl::local_model::{fold_of, fold_range};
use lwl::lwpls::LwplsParams;
use lwl::lwr::{LwrFit, LwrParams};
use lwl::projection::{Method, Stop, fit_ridge};
use lwl::{Learner, Lwpls, Lwr};

mod common;
use common::{dense_eq2, random_data, two_pass_std};

#[test]
fn folds_are_contiguous_segments_that_partition_the_record() {
    for n in [1, 2, 7, 10, 45, 1000] {
        for k in [2, 3, 10, 13] {
            let mut next = 0;
            for f in 0..k {
                let r = fold_range(n, k, f);
                let len = r.clone().count();
                assert!(len.abs_diff(n / k) <= 1, "n {n} k {k} fold {f}: {len}");
                for i in r {
                    assert_eq!(i, next, "contiguous, in order");
                    assert_eq!(fold_of(n, k, i), f);
                    next += 1;
                }
            }
            assert_eq!(next, n, "n {n} k {k}: every sample in exactly one fold");
        }
    }
}

/// `(rows outside fold of i, their targets)`.
fn outside_fold(xs: &[f64], ys: &[f64], dim: usize, k: usize, i: usize) -> (Vec<f64>, Vec<f64>) {
    let n = xs.len() / dim;
    let left_out = fold_range(n, k, fold_of(n, k, i));
    let keep: Vec<usize> = (0..n).filter(|j| !left_out.contains(j)).collect();
    let rx = keep.iter().flat_map(|&j| xs[j * dim..(j + 1) * dim].to_vec()).collect();
    let ry = keep.iter().flat_map(|&j| ys[j * 2..(j + 1) * 2].to_vec()).collect();
    (rx, ry)
}

/// nMSE averaged over the two outputs.
fn nmse2(pred: &[f64], ys: &[f64]) -> f64 {
    (0..2)
        .map(|o| {
            let t: Vec<f64> = ys.iter().skip(o).step_by(2).copied().collect();
            let m = t.iter().sum::<f64>() / t.len() as f64;
            let sse: f64 =
                t.iter().zip(pred.iter().skip(o).step_by(2)).map(|(a, b)| (a - b).powi(2)).sum();
            sse / t.iter().map(|a| (a - m).powi(2)).sum::<f64>()
        })
        .sum::<f64>()
        / 2.0
}

#[test]
fn lwr_fold_predictions_and_curve_equal_dense_solves_without_the_fold() {
    let (dim, n, k) = (2, 90, 4);
    let (xs, ys) = random_data(n, dim, 41);
    let sd: Vec<f64> = (0..dim).map(|j| two_pass_std(&xs, dim, j)).collect();
    let grid = vec![3.0, 20.0, 100.0];
    let params = LwrParams::new(dim, 2).cutoff(0.0).cv_folds(k).loo_points(0).h_grid(grid.clone());
    let mut m: Lwr = params.build().unwrap();
    m.add_batch(&xs, &ys).unwrap();
    m.finish_training().unwrap();
    let search = m.model().bandwidth_search().unwrap().clone();
    let points: Vec<usize> = (0..n).collect();
    for (g, &h) in grid.iter().enumerate() {
        let got = loo_predictions(m.model(), &LwrFit, &points, h);
        let mut reference = Vec::new();
        for i in 0..n {
            let (rx, ry) = outside_fold(&xs, &ys, dim, k, i);
            let (b0, _) = dense_eq2(&rx, &ry, dim, 2, &xs[i * dim..(i + 1) * dim], h, 1.0, &sd);
            for o in 0..2 {
                let a = got[i].0[o];
                assert!(
                    (a - b0[o]).abs() < 1e-9 * (1.0 + b0[o].abs()),
                    "h {h}, i {i}: {a} vs {}",
                    b0[o]
                );
            }
            reference.extend(b0);
        }
        let e = search.loo_nmse[g].expect("evaluated");
        let want = nmse2(&reference, &ys);
        assert!((e - want).abs() < 1e-9 * want, "h {h}: curve {e} vs refits {want}");
    }
    let best = (0..grid.len())
        .min_by(|&a, &b| search.loo_nmse[a].unwrap().total_cmp(&search.loo_nmse[b].unwrap()))
        .unwrap();
    assert_eq!(m.model().h(), grid[best]);
}

#[test]
fn lwpls_fold_predictions_equal_batch_weighted_pls_without_the_fold() {
    let (dim, n, k, h) = (3, 80, 5, 4.0);
    let (xs, ys) = random_data(n, dim, 43);
    let sd: Vec<f64> = (0..dim).map(|j| two_pass_std(&xs, dim, j)).collect();
    let mut m: Lwpls =
        LwplsParams::new(dim, 2).h(h).cutoff(0.0).cv_folds(k).loo(false).build().unwrap();
    m.add_batch(&xs, &ys).unwrap();
    m.finish_training().unwrap();
    let fit = lwl::lwpls::LwplsFit { phi: 0.5, n_projections: 0 };
    let points: Vec<usize> = (0..n).step_by(3).collect();
    let got = loo_predictions(m.model(), &fit, &points, h);
    for (p, &i) in points.iter().enumerate() {
        let (rx, ry) = outside_fold(&xs, &ys, dim, k, i);
        let q = &xs[i * dim..(i + 1) * dim];
        let z: Vec<f64> = rx
            .chunks(dim)
            .flat_map(|x| (0..dim).map(|j| x[j] / sd[j]).collect::<Vec<_>>())
            .collect();
        let w: Vec<f64> = rx
            .chunks(dim)
            .map(|x| {
                (-0.5 * h * (0..dim).map(|j| ((x[j] - q[j]) / sd[j]).powi(2)).sum::<f64>()).exp()
            })
            .collect();
        let zq: Vec<f64> = (0..dim).map(|j| q[j] / sd[j]).collect();
        for o in 0..2 {
            let y: Vec<f64> = ry.iter().skip(o).step_by(2).copied().collect();
            let stop = Stop::Ratio { phi: 0.5, max: dim };
            let pls = fit_ridge(Method::Pls, &z, dim, &y, Some(&w), stop, 0.0, 1.0 / h).unwrap();
            let want = pls.predict(&zq);
            let a = got[p].0[o];
            assert!((a - want).abs() < 1e-9 * (1.0 + want.abs()), "i {i}: {a} vs {want}");
        }
    }
}
