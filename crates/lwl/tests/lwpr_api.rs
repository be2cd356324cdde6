//! LWPR through its public API: validation, determinism, learning, thread safety.

use lwl::datasets::{CrossBenchmark, CrossDim};
use lwl::learner::ParamText;
use lwl::lwpr::Prediction;
use lwl::{Error, Lwpr, LwprParams};

fn cross_model(seed: u64, epochs: usize) -> (Lwpr, lwl::datasets::Dataset) {
    let mut bench = CrossBenchmark::new(CrossDim::D2, seed);
    let train = bench.training(500);
    let test = bench.test();
    let mut model =
        LwprParams::new(2, 1).init_d(50.0).init_alpha(250.0).w_gen(0.2).build().unwrap();
    let mut yp = [0.0];
    for e in 0..epochs {
        for i in 0..train.len() {
            let k = (i * 7919 + e * 104_729) % train.len();
            model.update(train.xi(k), train.yi(k), &mut yp).unwrap();
        }
    }
    (model, test)
}

fn nmse(model: &Lwpr, test: &lwl::datasets::Dataset) -> f64 {
    let mut pred = vec![0.0; test.len()];
    for i in 0..test.len() {
        model.predict(test.xi(i), &mut pred[i..i + 1]).unwrap();
    }
    lwl::metrics::nmse(&pred, &test.y, 1)[0]
}

#[test]
fn learns_the_cross_function() {
    let (model, test) = cross_model(1, 20);
    let e = nmse(&model, &test);
    assert!(e < 0.05, "nMSE after 20 epochs: {e}");
    assert!(model.n_fields()[0] > 10);
}

#[test]
fn same_seed_same_model_bit_for_bit() {
    let (a, _) = cross_model(3, 2);
    let (b, _) = cross_model(3, 2);
    assert_eq!(a, b);
}

#[test]
fn identical_outputs_grow_identical_fields() {
    let mut bench = CrossBenchmark::new(CrossDim::D2, 4);
    let train = bench.training(1000);
    let mut model = LwprParams::new(2, 2).init_d(50.0).build().unwrap();
    let mut yp = [0.0; 2];
    for i in 0..train.len() {
        let y = train.yi(i)[0];
        model.update(train.xi(i), &[y, y], &mut yp).unwrap();
        assert_eq!(yp[0].to_bits(), yp[1].to_bits());
    }
    let a: Vec<_> = model.fields(0).map(|f| (f.center().to_vec(), f.metric().clone())).collect();
    let b: Vec<_> = model.fields(1).map(|f| (f.center().to_vec(), f.metric().clone())).collect();
    assert_eq!(a, b);
}

#[test]
fn bad_input_is_rejected_and_leaves_the_model_unchanged() {
    let (mut model, _) = cross_model(5, 1);
    let before = model.clone();
    let mut yp = [0.0];
    for (x, y) in [
        (vec![f64::NAN, 0.0], vec![0.0]),
        (vec![0.0, f64::INFINITY], vec![0.0]),
        (vec![0.0, 0.0], vec![f64::NAN]),
        (vec![0.0, 0.0], vec![f64::NEG_INFINITY]),
        (vec![0.0], vec![0.0]),
        (vec![0.0, 0.0, 0.0], vec![0.0]),
        (vec![0.0, 0.0], vec![0.0, 1.0]),
    ] {
        let err = model.update(&x, &y, &mut yp).unwrap_err();
        assert!(matches!(err, Error::NonFinite { .. } | Error::DimensionMismatch { .. }), "{err}");
        assert_eq!(model, before);
    }
    assert!(matches!(
        model.update(&[0.0, 0.0], &[0.0], &mut []),
        Err(Error::DimensionMismatch { .. })
    ));
    let mut y = [0.0];
    assert!(model.predict(&[f64::NAN, 0.0], &mut y).is_err());
    assert!(model.predict(&[0.0], &mut y).is_err());
    assert!(model.predict(&[0.0, 0.0], &mut [0.0, 0.0]).is_err());
    assert_eq!(model, before);
}

#[test]
fn every_invalid_parameter_is_rejected() {
    let base = || LwprParams::new(3, 1);
    let cases: Vec<(&str, LwprParams)> = vec![
        ("init_d", base().init_d(0.0)),
        ("init_d", base().init_d(f64::NAN)),
        ("init_d", base().init_d_diagonal(vec![1.0, 2.0])),
        (
            "init_d",
            base().diag_only(false).init_d_full(vec![1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0]),
        ),
        ("init_alpha", base().init_alpha(0.0)),
        ("penalty", base().penalty(-1.0)),
        ("w_gen", base().w_gen(0.0)),
        ("w_gen", base().w_gen(1.0)),
        ("w_prune", base().w_prune(0.05)),
        ("w_prune", base().w_prune(1.5)),
        ("init_lambda", base().init_lambda(0.0)),
        ("final_lambda", base().final_lambda(1.1)),
        ("tau_lambda", base().tau_lambda(-0.1)),
        ("init_s2", base().init_s2(0.0)),
        ("add_threshold", base().add_threshold(0.0)),
        ("meta_rate", base().meta_rate(-1.0)),
        ("cutoff", base().cutoff(0.5)),
        ("max_projections", base().max_projections(0)),
        ("max_projections", base().max_projections(4)),
        ("norm_in", base().norm_in(vec![1.0, 0.0, 1.0])),
        ("norm_out", base().norm_out(vec![1.0, 1.0])),
        ("n_in", LwprParams::new(0, 1)),
        ("n_out", LwprParams::new(1, 0)),
    ];
    for (name, p) in cases {
        let err = p.clone().build().unwrap_err();
        let text = err.to_string();
        assert!(text.contains(name), "{name}: {text}");
    }
}

#[test]
fn parameters_are_settable_by_name() {
    let mut p = LwprParams::new(2, 1);
    p.set_text("init_d", "50").unwrap();
    p.set_text("w_gen", "0.2").unwrap();
    p.set_text("diag_only", "false").unwrap();
    p.set_text("kernel", "bisquare").unwrap();
    p.set_text("norm_in", "2").unwrap();
    assert_eq!(p.norm_in, vec![2.0, 2.0]);
    assert!(p.clone().build().is_ok());
    let err = p.set_text("init_D", "1").unwrap_err();
    assert!(matches!(err, Error::UnknownParam { .. }));
    assert!(err.to_string().contains("w_prune"), "lists valid keys: {err}");
    assert!(p.set_text("w_gen", "abc").is_err());
    assert!(p.set_text("norm_in", "1,2,3").is_err());
}

#[test]
fn predict_mutates_nothing_and_the_model_is_send_and_sync() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<Lwpr>();
    let (model, test) = cross_model(6, 3);
    let before = model.clone();
    let mut out = Prediction::new(2, 1);
    let mut y = [0.0];
    for i in 0..200 {
        model.predict(test.xi(i), &mut y).unwrap();
        model.predict_detailed(test.xi(i), &mut out).unwrap();
        assert_eq!(out.y[0].to_bits(), y[0].to_bits());
    }
    assert_eq!(model, before);
    // Concurrent predictions from several threads agree with the serial ones.
    let serial: Vec<f64> = (0..400)
        .map(|i| {
            let mut y = [0.0];
            model.predict(test.xi(i), &mut y).unwrap();
            y[0]
        })
        .collect();
    std::thread::scope(|s| {
        for t in 0..4 {
            let (model, test, serial) = (&model, &test, &serial);
            s.spawn(move || {
                for i in (t..400).step_by(4) {
                    let mut y = [0.0];
                    model.predict(test.xi(i), &mut y).unwrap();
                    assert_eq!(y[0].to_bits(), serial[i].to_bits());
                }
            });
        }
    });
}

#[test]
fn no_active_field_predicts_zero() {
    let (model, _) = cross_model(7, 1);
    let mut y = [1.0];
    model.predict(&[50.0, -50.0], &mut y).unwrap();
    assert_eq!(y[0], 0.0);
    let mut out = Prediction::new(2, 1);
    model.predict_detailed(&[50.0, -50.0], &mut out).unwrap();
    assert_eq!((out.y[0], out.conf[0], out.max_activation[0]), (0.0, 0.0, 0.0));
}

#[test]
fn lwpr_1_keeps_one_projection_and_projections_grow_when_they_help() {
    let mut bench = CrossBenchmark::new(CrossDim::D10, 8);
    let train = bench.training(3000);
    let mut one = LwprParams::new(10, 1).init_d(50.0).max_projections(1).build().unwrap();
    let mut yp = [0.0];
    for i in 0..train.len() {
        one.update(train.xi(i), train.yi(i), &mut yp).unwrap();
    }
    assert!(one.fields(0).all(|f| f.n_projections() == 1));
    // A linear function of 5 correlated inputs needs more than the initial 2 projections.
    let mut model = LwprParams::new(5, 1).init_d(0.01).update_d(false).build().unwrap();
    let mut s = 12345u64;
    let mut rnd = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for _ in 0..20000 {
        let e: Vec<f64> = (0..5).map(|_| rnd()).collect();
        let x = [e[0], e[0] + 0.3 * e[1], e[2] - 0.5 * e[0], e[3] + e[2], 0.2 * e[4] + e[1]];
        let y = x[0] - 2.0 * x[1] + 3.0 * x[2] + 0.5 * x[3] - x[4];
        model.update(&x, &[y], &mut yp).unwrap();
    }
    assert!(model.mean_projections() > 2.0, "{}", model.mean_projections());
}

#[test]
fn serde_round_trip_predicts_and_learns_identically() {
    let (mut model, test) = cross_model(9, 2);
    let text = serde_json::to_string(&model).unwrap();
    let mut back: Lwpr = serde_json::from_str(&text).unwrap();
    assert_eq!(back, model);
    let mut bench = CrossBenchmark::new(CrossDim::D2, 10);
    let more = bench.training(500);
    let (mut ya, mut yb) = ([0.0], [0.0]);
    for i in 0..more.len() {
        model.update(more.xi(i), more.yi(i), &mut ya).unwrap();
        back.update(more.xi(i), more.yi(i), &mut yb).unwrap();
        assert_eq!(ya[0].to_bits(), yb[0].to_bits());
    }
    assert_eq!(back, model);
    for i in 0..100 {
        let (mut a, mut b) = ([0.0], [0.0]);
        model.predict(test.xi(i), &mut a).unwrap();
        back.predict(test.xi(i), &mut b).unwrap();
        assert_eq!(a[0].to_bits(), b[0].to_bits());
    }
}
