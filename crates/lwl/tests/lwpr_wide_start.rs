//! A field created far wider than the data must narrow and make room for others: the
//! reference library's cross10d settings (`init_d = 0.25`, one field covers the whole input
//! plane at activation > 0.37 > `w_gen`) grow dozens of fields within a few thousand
//! samples with `reference_steps` (see `lwpr/metric.rs`); without them seeds 1 and 2 keep
//! one global field for good (nMSE 1.0).

use lwl::LwprParams;
use lwl::datasets::{CrossBenchmark, CrossDim};
use lwl::metrics::nmse;

#[test]
fn a_field_created_wider_than_the_data_narrows_on_cross10d() {
    for seed in 1..=5u64 {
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
            .reference_steps(true)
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
        let fields = model.n_fields()[0];
        assert!(fields >= 20, "seed {seed}: {fields} fields");
        assert!(err < 0.1, "seed {seed}: nMSE {err}");
    }
}
