//! A field created far wider than the data must narrow and make room for others: the
//! reference library's cross10d settings (`init_d = 0.25`, one field covers the whole input
//! plane at activation > 0.37 > `w_gen`). With `steps = bounded` (the uncounted weight of
//! the cost capped at 30 %, narrowing steps bounded at 30 %, see `lwpr/metric.rs`) the
//! field narrows within a few hundred samples and 26-34 fields cover the plane after 5,000
//! (nMSE 0.15-0.28, seeds 1-5); with the default reference rules more fields grow sooner
//! (nMSE < 0.1). With the guarded rules (`W` = the weight the statistics counted, every
//! step larger than `0.1·max|M|` refused both ways) seeds 1 and 2 keep one global field for
//! good (nMSE 1.0), which the last test pins.

use lwl::LwprParams;
use lwl::datasets::{CrossBenchmark, CrossDim};
use lwl::lwpr::Steps;
use lwl::metrics::nmse;

/// nMSE and field count after 5,000 samples of cross10d with the reference's settings.
fn wide_start(seed: u64, steps: Steps) -> (f64, usize) {
    let mut bench = CrossBenchmark::new(CrossDim::D10, seed);
    let train = bench.training(5000);
    let test = bench.test();
    let mut model = LwprParams::new(10, 1)
        .init_d(0.25)
        .init_alpha(250.0)
        .w_gen(0.2)
        .diag_only(false)
        .meta(true)
        .meta_rate(250.0)
        .w_prune(0.7)
        .steps(steps)
        .build()
        .unwrap();
    let mut yp = [0.0];
    for i in 0..train.len() {
        model.update(train.xi(i), train.yi(i), &mut yp).unwrap();
    }
    let mut pred = vec![0.0; test.len()];
    for i in 0..test.len() {
        model.predict(test.xi(i), &mut pred[i..i + 1]).unwrap();
    }
    let err = nmse(&pred, &(0..test.len()).map(|i| test.yi(i)[0]).collect::<Vec<_>>(), 1)[0];
    (err, model.n_fields()[0])
}

#[test]
fn with_bounded_steps_a_field_created_wider_than_the_data_narrows_on_cross10d() {
    for seed in 1..=5u64 {
        let (err, fields) = wide_start(seed, Steps::Bounded);
        assert!(fields >= 20, "seed {seed}: {fields} fields");
        assert!(err < 0.4, "seed {seed}: nMSE {err}");
    }
}

#[test]
fn with_the_default_reference_rules_a_wide_field_narrows_on_cross10d() {
    for seed in 1..=5u64 {
        let (err, fields) = wide_start(seed, Steps::Reference);
        assert!(fields >= 20, "seed {seed}: {fields} fields");
        assert!(err < 0.1, "seed {seed}: nMSE {err}");
    }
}

#[test]
fn with_the_guarded_rules_the_wide_field_stays_on_seeds_1_and_2() {
    for seed in [1u64, 2] {
        let (err, fields) = wide_start(seed, Steps::Guarded);
        assert_eq!(fields, 1, "seed {seed}: nMSE {err}");
    }
}
