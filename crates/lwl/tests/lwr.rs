//! LWR against independent references: a dense weighted least-squares solve of eq. 2,
//! explicit leave-one-out refits, and brute-force neighbour search.

use lwl::local_model::{FitContext, LocalFit, explicit_loo};
use lwl::local_params::IndexMode;
use lwl::lwr::{LwrFit, LwrParams};
use lwl::memory::Neighbour;
use lwl::{Error, Kernel, Learner, Lwr};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

mod common;
use common::{dense_eq2, random_data, two_pass_std};

fn trained(xs: &[f64], ys: &[f64], _dim: usize, params: LwrParams) -> Lwr {
    let mut m = params.build().unwrap();
    m.add_batch(xs, ys).unwrap();
    m.finish_training().unwrap();
    m
}

#[test]
fn lwr_equals_dense_weighted_least_squares_of_eq2() {
    for (dim, ridge) in [(1, 0.0), (3, 0.0), (3, 0.5), (6, 1e-3)] {
        let (xs, ys) = random_data(300, dim, 11 + dim as u64);
        let h = 3.0;
        let m =
            trained(&xs, &ys, dim, LwrParams::new(dim, 2).h(h).loo(false).cutoff(0.0).ridge(ridge));
        let mut rng = Pcg64::seed_from_u64(5);
        for _ in 0..20 {
            let q: Vec<f64> = (0..dim).map(|_| rng.random_range(-1.1..1.1)).collect();
            let (mut y, mut slope) = (vec![0.0; 2], vec![0.0; 2 * dim]);
            let info = m.predict_full(&q, &mut y, &mut slope).unwrap();
            assert_eq!(info.neighbours, 300);
            let sd: Vec<f64> = (0..dim).map(|j| two_pass_std(&xs, dim, j)).collect();
            let (b0, b) = dense_eq2(&xs, &ys, dim, 2, &q, h, ridge, &sd);
            for k in 0..2 {
                assert!((y[k] - b0[k]).abs() < 1e-9, "dim {dim}: {} vs {}", y[k], b0[k]);
            }
            for (s, r) in slope.iter().zip(&b) {
                assert!((s - r).abs() < 1e-7 * (1.0 + r.abs()), "slope {s} vs {r}");
            }
        }
    }
}

#[test]
fn closed_form_leave_one_out_equals_explicit_refits() {
    for (dim, h, kernel) in
        [(2, 30.0, Kernel::Gaussian), (2, 400.0, Kernel::Gaussian), (4, 8.0, Kernel::BiSquare)]
    {
        let (xs, ys) = random_data(250, dim, 3);
        let m = trained(&xs, &ys, dim, LwrParams::new(dim, 2).h(h).loo(false).kernel(kernel));
        let model = m.model();
        let cols = model.columns();
        let scale: Vec<f64> = cols.inputs().iter().map(|&c| model.column_scale(c)).collect();
        let ctx: FitContext<'_> = model.context(cols.inputs(), cols.outputs(), &scale, h);
        let mut nb: Vec<Neighbour> = Vec::new();
        let mut closed_used = 0;
        for i in 0..250 {
            let q: Vec<f64> = model.memory().row(i)[..dim].to_vec();
            model.neighbours(cols.inputs(), &scale, &q, h, &mut nb);
            let (mut a, mut b) = (vec![0.0; 2], vec![0.0; 2]);
            LwrFit.loo(&ctx, &nb, i, &q, &mut a);
            explicit_loo(&LwrFit, &ctx, &nb, i, &q, &mut b);
            for k in 0..2 {
                assert!((a[k] - b[k]).abs() < 1e-8 * (1.0 + b[k].abs()), "i {i}: {a:?} vs {b:?}");
            }
            closed_used += usize::from(nb.len() > 1);
        }
        assert!(closed_used > 100, "the closed form must actually be exercised");
    }
}

#[test]
fn leave_one_out_equals_a_dense_solve_without_the_sample() {
    // Independent of the LWR code: eq. 2 solved densely on the data without sample i,
    // with the metric (σ of all data, h) held fixed as eq. 3 prescribes. Cutoff 0, so
    // no neighbourhood boundary is involved.
    let dim = 2;
    let (xs, ys) = random_data(60, dim, 9);
    let h = 20.0;
    let full = trained(&xs, &ys, dim, LwrParams::new(dim, 2).h(h).loo(false).cutoff(0.0));
    let sd: Vec<f64> = (0..dim).map(|j| two_pass_std(&xs, dim, j)).collect();
    let model = full.model();
    let cols = model.columns();
    let scale: Vec<f64> = cols.inputs().iter().map(|&c| model.column_scale(c)).collect();
    let ctx = model.context(cols.inputs(), cols.outputs(), &scale, h);
    for i in [0, 17, 59] {
        let (mut rx, mut ry) = (xs.clone(), ys.clone());
        rx.drain(i * dim..(i + 1) * dim);
        ry.drain(i * 2..(i + 1) * 2);
        let q = &xs[i * dim..(i + 1) * dim];
        let (b0, _) = dense_eq2(&rx, &ry, dim, 2, q, h, 1.0, &sd);
        let mut nb = Vec::new();
        model.neighbours(cols.inputs(), &scale, q, h, &mut nb);
        let mut a = vec![0.0; 2];
        LwrFit.loo(&ctx, &nb, i, q, &mut a);
        for k in 0..2 {
            assert!((a[k] - b0[k]).abs() < 1e-9 * (1.0 + b0[k].abs()), "{a:?} vs {b0:?}");
        }
    }
}

#[test]
fn kd_tree_and_brute_force_predict_identically_in_1_to_8_dimensions() {
    for dim in 1..=8 {
        let (xs, ys) = random_data(2000, dim, 100 + dim as u64);
        let h = 4.0 * dim as f64;
        let m =
            trained(&xs, &ys, dim, LwrParams::new(dim, 2).h(h).loo(false).index(IndexMode::Tree));
        assert!(m.model().has_index(), "dim {dim}");
        let mut rng = Pcg64::seed_from_u64(dim as u64);
        for _ in 0..50 {
            let q: Vec<f64> = (0..dim).map(|_| rng.random_range(-1.0..1.0)).collect();
            let (mut a, mut b) = (vec![0.0; 2], vec![0.0; 2]);
            let ia = m.predict_full(&q, &mut a, &mut vec![0.0; 2 * dim]).unwrap();
            let ib = m.predict_brute(&q, &mut b).unwrap();
            assert_eq!(ia.neighbours, ib.neighbours);
            for k in 0..2 {
                assert!((a[k] - b[k]).abs() <= 1e-12 * (1.0 + b[k].abs()), "dim {dim}");
            }
        }
    }
}

#[test]
fn batch_prediction_equals_single_predictions() {
    let (xs, ys) = random_data(800, 2, 1);
    let m = trained(&xs, &ys, 2, LwrParams::new(2, 2).h(50.0).loo(false));
    let qs: Vec<f64> = xs[..200].iter().map(|v| v * 0.97).collect();
    let mut batch = vec![0.0; 200];
    m.predict_batch(&qs, &mut batch).unwrap();
    for i in 0..100 {
        let mut y = [0.0; 2];
        m.predict(&qs[2 * i..2 * i + 2], &mut y).unwrap();
        assert_eq!(&batch[2 * i..2 * i + 2], &y);
    }
}

#[test]
fn local_slope_of_linear_data_is_the_gradient() {
    let mut m = LwrParams::new(3, 1).h(2.0).loo(false).ridge(0.0).build().unwrap();
    let mut rng = Pcg64::seed_from_u64(2);
    for _ in 0..300 {
        let x: Vec<f64> = (0..3).map(|_| rng.random_range(-1.0..1.0)).collect();
        m.learn(&x, &[1.5 * x[0] - 2.0 * x[1] + 0.25 * x[2] + 3.0]).unwrap();
    }
    let (mut y, mut s) = ([0.0], [0.0; 3]);
    m.predict_full(&[0.2, -0.1, 0.4], &mut y, &mut s).unwrap();
    assert!((y[0] - (0.3 + 0.2 + 0.1 + 3.0)).abs() < 1e-10);
    for (a, b) in s.iter().zip([1.5, -2.0, 0.25]) {
        assert!((a - b).abs() < 1e-10);
    }
}

#[test]
fn rank_deficient_neighbourhood_stays_finite() {
    // All samples on a line in 3-D: XᵀWX is singular, the ridge keeps it finite.
    let mut m = LwrParams::new(3, 1).h(1.0).loo(false).build().unwrap();
    for i in 0..30 {
        let t = i as f64 / 30.0;
        m.learn(&[t, 2.0 * t, -t], &[t]).unwrap();
    }
    let mut y = [0.0];
    m.predict(&[0.5, 1.0, -0.5], &mut y).unwrap();
    assert!(y[0].is_finite() && (y[0] - 0.5).abs() < 0.05, "{y:?}");
    let mut one = LwrParams::new(2, 1).loo(false).build().unwrap();
    one.learn(&[1.0, 1.0], &[7.0]).unwrap();
    one.predict(&[1.1, 0.9], &mut y).unwrap();
    assert_eq!(y[0], 7.0);
}

#[test]
fn loo_selection_picks_the_minimum_of_its_curve_and_reports_it() {
    let (xs, ys) = random_data(400, 2, 4);
    let m = trained(&xs, &ys, 2, LwrParams::new(2, 2));
    let s = m.model().bandwidth_search().unwrap();
    let evaluated: Vec<(f64, f64)> =
        s.grid.iter().zip(&s.loo_nmse).filter_map(|(h, e)| e.map(|e| (*h, e))).collect();
    assert!(evaluated.len() >= 4);
    let min = evaluated.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    assert_eq!(s.best_loo_nmse, min);
    assert_eq!(m.model().h(), s.best_h);
    let d: std::collections::HashMap<_, _> = m.diagnostics().into_iter().collect();
    assert_eq!(d["h"], s.best_h);
    assert!(d["mean_effective_points"] > 1.0);
}

#[test]
fn bad_input_is_a_typed_error_and_changes_nothing() {
    let mut m = LwrParams::new(2, 1).loo(false).build().unwrap();
    let mut y = [0.0];
    assert!(matches!(m.predict(&[0.0, 0.0], &mut y), Err(Error::Empty(_))));
    assert!(matches!(m.finish_training(), Err(Error::Empty(_))));
    m.learn(&[0.0, 0.0], &[1.0]).unwrap();
    m.learn(&[1.0, 0.5], &[2.0]).unwrap();
    let before = m.clone();
    assert!(matches!(m.learn(&[f64::NAN, 0.0], &[1.0]), Err(Error::NonFinite { .. })));
    assert!(matches!(m.learn(&[0.0, 0.0], &[f64::INFINITY]), Err(Error::NonFinite { .. })));
    assert!(matches!(m.learn(&[0.0], &[1.0]), Err(Error::DimensionMismatch { .. })));
    assert!(matches!(
        m.add_batch(&[0.0, 0.0, 1.0, f64::NAN], &[1.0, 2.0]),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(m.predict(&[f64::NEG_INFINITY, 0.0], &mut y), Err(Error::NonFinite { .. })));
    assert!(matches!(m.predict(&[0.0, 0.0], &mut [0.0; 2]), Err(Error::DimensionMismatch { .. })));
    assert!(matches!(m.set_h(0.0), Err(Error::InvalidParam { .. })));
    assert!(matches!(m.set_h(f64::NAN), Err(Error::InvalidParam { .. })));
    assert_eq!(m, before);
    for bad in [
        LwrParams::new(2, 1).h(-1.0),
        LwrParams::new(2, 1).h_grid(vec![1.0, 0.0]),
        LwrParams::new(2, 1).cutoff(1.0),
        LwrParams::new(2, 1).ridge(-1.0),
        LwrParams::new(2, 1).norm_in(vec![1.0]),
    ] {
        assert!(matches!(bad.build(), Err(Error::InvalidParam { .. })));
    }
    let mut p = LwrParams::new(2, 1);
    assert!(matches!(
        lwl::learner::ParamText::set_text(&mut p, "nope", "1"),
        Err(Error::UnknownParam { .. })
    ));
}

#[test]
fn normalisation_does_not_change_lwr_predictions() {
    let (xs, ys) = random_data(300, 2, 8);
    let plain = trained(&xs, &ys, 2, LwrParams::new(2, 2).h(40.0).loo(false));
    let scaled = trained(
        &xs,
        &ys,
        2,
        LwrParams::new(2, 2).h(40.0).loo(false).norm_in(vec![0.5, 4.0]).norm_out(vec![2.0, 0.1]),
    );
    let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
    plain.predict(&[0.3, -0.2], &mut a).unwrap();
    scaled.predict(&[0.3, -0.2], &mut b).unwrap();
    for k in 0..2 {
        assert!((a[k] - b[k]).abs() < 1e-10);
    }
}

#[test]
fn models_are_send_and_sync() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<Lwr>();
    assert_send_sync::<lwl::memory::Memory>();
    assert_send_sync::<lwl::index::SpatialIndex>();
}

#[test]
fn leave_a_block_out_equals_a_dense_solve_without_the_block() {
    let dim = 2;
    let (xs, ys) = random_data(80, dim, 12);
    let h = 10.0;
    let m = trained(&xs, &ys, dim, LwrParams::new(dim, 2).h(h).loo(false).cutoff(0.0));
    let sd: Vec<f64> = (0..dim).map(|j| two_pass_std(&xs, dim, j)).collect();
    let model = m.model();
    let cols = model.columns();
    let scale: Vec<f64> = cols.inputs().iter().map(|&c| model.column_scale(c)).collect();
    let ctx = model.context(cols.inputs(), cols.outputs(), &scale, h);
    for (i, block) in [(0, 3), (40, 2), (79, 5)] {
        let keep: Vec<usize> = (0..80).filter(|&k| k + block < i || k > i + block).collect();
        let rx: Vec<f64> = keep.iter().flat_map(|&k| xs[k * dim..(k + 1) * dim].to_vec()).collect();
        let ry: Vec<f64> = keep.iter().flat_map(|&k| ys[k * 2..(k + 1) * 2].to_vec()).collect();
        let q = &xs[i * dim..(i + 1) * dim];
        let (b0, _) = dense_eq2(&rx, &ry, dim, 2, q, h, 1.0, &sd);
        let mut nb = Vec::new();
        model.neighbours(cols.inputs(), &scale, q, h, &mut nb);
        let mut a = vec![0.0; 2];
        lwl::local_model::block_out(&LwrFit, &ctx, &nb, i, block, q, &mut a);
        for k in 0..2 {
            assert!((a[k] - b0[k]).abs() < 1e-9 * (1.0 + b0[k].abs()), "{a:?} vs {b0:?}");
        }
    }
}

#[test]
fn leave_a_block_out_sees_through_duplicated_neighbours() {
    // Each sample is stored twice in a row, as a densely sampled trajectory would be:
    // plain leave-one-out is fooled by the copy and picks the narrowest kernel.
    let (xs, ys) = random_data(300, 1, 13);
    let (mut dx, mut dy) = (Vec::new(), Vec::new());
    for i in 0..300 {
        for _ in 0..2 {
            dx.push(xs[i]);
            dy.extend_from_slice(&ys[2 * i..2 * i + 2]);
        }
    }
    let grid = vec![1.0, 10.0, 100.0, 1e4, 1e6];
    let plain = trained(&dx, &dy, 1, LwrParams::new(1, 2).h_grid(grid.clone()).cv_folds(0));
    let block =
        trained(&dx, &dy, 1, LwrParams::new(1, 2).h_grid(grid.clone()).cv_folds(0).loo_block(1));
    let folds = trained(&dx, &dy, 1, LwrParams::new(1, 2).h_grid(grid));
    assert_eq!(plain.model().h(), 1e6);
    assert!(block.model().h() <= 100.0, "{}", block.model().h());
    // The default, blocked 10-fold cross-validation, is not fooled either.
    assert!(folds.model().h() <= 100.0, "{}", folds.model().h());
}

#[test]
fn one_memory_answers_forward_and_inverse_queries() {
    // Rows [x1, x2, y] with y = x1 + 2·x2 (+ a little curvature): the inverse model
    // (x1, y) → x2 is read from the same store.
    let mut m = LwrParams::new(2, 1).h(30.0).ridge(0.0).loo(false).build().unwrap();
    let mut rng = Pcg64::seed_from_u64(21);
    for _ in 0..3000 {
        let (a, b): (f64, f64) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        m.learn(&[a, b], &[a + 2.0 * b + 0.1 * a * a]).unwrap();
    }
    m.finish_training().unwrap();
    let inverse = lwl::memory::Columns::new(vec![0, 2], vec![1], 3).unwrap();
    for (a, b) in [(0.2, -0.3), (-0.5, 0.4), (0.0, 0.0)] {
        let y = a + 2.0 * b + 0.1 * a * a;
        let mut x2 = [0.0];
        let info = m.predict_columns(&inverse, &[a, y], &mut x2).unwrap();
        assert!(info.neighbours > 10);
        assert!((x2[0] - b).abs() < 2e-3, "{} vs {b}", x2[0]);
        let mut fwd = [0.0];
        m.predict(&[a, b], &mut fwd).unwrap();
        assert!((fwd[0] - y).abs() < 2e-3);
    }
    let mut out = [0.0];
    assert!(matches!(
        m.predict_columns(&inverse, &[0.0, f64::NAN], &mut out),
        Err(Error::NonFinite { .. })
    ));
    assert!(lwl::memory::Columns::new(vec![0, 3], vec![1], 3).is_err());
}

#[test]
fn descent_on_the_diagonal_metric_lowers_the_leave_one_out_error() {
    // y depends on x1 sharply and on x2 barely: the descent must narrow the kernel along
    // x1 relative to x2.
    let mut rng = Pcg64::seed_from_u64(31);
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for _ in 0..400 {
        let (a, b): (f64, f64) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
        xs.extend([a, b]);
        ys.push((4.0 * a).sin() + 0.2 * b + 0.05 * rng.random_range(-1.0..1.0));
    }
    let m = trained(&xs, &ys, 2, LwrParams::new(2, 1).loo_descent(8));
    let s = m.model().bandwidth_search().unwrap();
    let (f, e) = s.descent.clone().unwrap();
    assert!(e <= s.best_loo_nmse);
    assert!(f[0] > f[1], "{f:?}");
    let d: std::collections::HashMap<_, _> = m.diagnostics().into_iter().collect();
    assert_eq!(d["loo_nmse_after_descent"], e);
}
