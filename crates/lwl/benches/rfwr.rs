//! RFWR update and prediction cost: the 2-D cross and a 10-input, 3-output problem.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use lwl::datasets::cross;
use lwl::rfwr::{Prediction, Rfwr, RfwrParams};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use std::hint::black_box;

/// Samples of a smooth function of the first two inputs, spread over `n_in` inputs.
fn samples(n_in: usize, n_out: usize, count: usize, seed: u64) -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut rng = Pcg64::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let x: Vec<f64> = (0..n_in).map(|_| rng.random_range(-1.0..1.0)).collect();
            let base = cross(x[0], x[1 % n_in]);
            let y: Vec<f64> =
                (0..n_out).map(|j| base * (j + 1) as f64 + 0.1 * x[n_in - 1]).collect();
            (x, y)
        })
        .collect()
}

fn trained(n_in: usize, n_out: usize, data: &[(Vec<f64>, Vec<f64>)], epochs: usize) -> Rfwr {
    let init_d = if n_in > 2 { 0.5 } else { 25.0 };
    let mut model = RfwrParams::new(n_in, n_out).init_d(init_d).seed(1).build().unwrap();
    let mut yp = vec![0.0; n_out];
    for _ in 0..epochs {
        for (x, y) in data {
            model.update(x, y, &mut yp).unwrap();
        }
    }
    model
}

fn bench_case(c: &mut Criterion, name: &str, n_in: usize, n_out: usize, epochs: usize) {
    let data = samples(n_in, n_out, 500, 7);
    let model = trained(n_in, n_out, &data, epochs);
    let mut group = c.benchmark_group(format!("rfwr_{name}"));
    group.throughput(Throughput::Elements(data.len() as u64));
    group.bench_function(format!("update ({} fields)", model.n_fields()), |b| {
        let mut m = model.clone();
        let mut yp = vec![0.0; n_out];
        b.iter(|| {
            for (x, y) in &data {
                m.update(black_box(x), black_box(y), &mut yp).unwrap();
            }
        })
    });
    group.bench_function("predict", |b| {
        let mut y = vec![0.0; n_out];
        b.iter(|| {
            for (x, _) in &data {
                model.predict(black_box(x), &mut y).unwrap();
            }
        })
    });
    group.bench_function("predict_full", |b| {
        let mut p = Prediction::new(n_in, n_out);
        b.iter(|| {
            for (x, _) in &data {
                model.predict_full(black_box(x), &mut p).unwrap();
            }
        })
    });
    group.finish();
}

fn benches(c: &mut Criterion) {
    bench_case(c, "cross2d", 2, 1, 50);
    bench_case(c, "10in_3out", 10, 3, 10);
}

criterion_group!(rfwr, benches);
criterion_main!(rfwr);
