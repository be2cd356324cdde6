//! Batch prediction of LWR and LWPLS runs in parallel over queries and gives, bit for bit,
//! what one `predict` call per query gives (each query's arithmetic does not depend on
//! the thread it runs on).

use lwl::local_params::IndexMode;
use lwl::{Error, Learner, LwplsParams, LwrParams};

mod common;
use common::random_data;

fn check(
    name: &str,
    m: &dyn Learner,
    batch: impl Fn(&[f64], &mut [f64]) -> lwl::Result<()> + Sync,
) {
    let d = m.n_in();
    let (qs, _) = random_data(300, d, 77);
    let mut ys = vec![0.0; 600];
    // More threads than cores, so that queries are certainly split between threads.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(4).build().unwrap();
    pool.install(|| batch(&qs, &mut ys)).unwrap();
    let mut single = vec![0.0; 600];
    for (q, y) in qs.chunks(d).zip(single.chunks_mut(2)) {
        m.predict(q, y).unwrap();
    }
    let same = ys.iter().zip(&single).all(|(a, b)| a.to_bits() == b.to_bits());
    assert!(same, "{name}: batch differs from single predictions");
    // Bad input: a typed error and the outputs untouched.
    let before = ys.clone();
    let mut bad = qs.clone();
    bad[5] = f64::NAN;
    assert!(matches!(batch(&bad, &mut ys), Err(Error::NonFinite { .. })), "{name}");
    assert!(matches!(batch(&qs[..7], &mut ys), Err(Error::DimensionMismatch { .. })), "{name}");
    assert_eq!(ys, before, "{name}");
}

#[test]
fn batch_equals_single_predictions_bit_for_bit() {
    for (d, h, index) in
        [(2, 100.0, IndexMode::Tree), (2, 100.0, IndexMode::Brute), (8, 3.0, IndexMode::Auto)]
    {
        let (xs, ys) = random_data(1500, d, 5);
        let mut lwr = LwrParams::new(d, 2).h(h).loo(false).index(index).build().unwrap();
        lwr.add_batch(&xs, &ys).unwrap();
        lwr.finish_training().unwrap();
        check(&format!("LWR {d}-D {index:?}"), &lwr, |q, y| lwr.predict_batch(q, y));
        let mut lwpls = LwplsParams::new(d, 2).h(h).loo(false).index(index).build().unwrap();
        lwpls.add_batch(&xs, &ys).unwrap();
        lwpls.finish_training().unwrap();
        check(&format!("LWPLS {d}-D {index:?}"), &lwpls, |q, y| lwpls.predict_batch(q, y));
    }
}
