//! LWPR update and prediction cost at 2, 20 and 50 inputs (fixed seeds).
//!
//! 2 inputs: cross2d with the reference library's 2-D settings (diagonal metric).
//! 20 inputs: cross20d with a full metric and IDBD (the reference's 10-D/20-D settings but
//! `init_d` 10). 50 inputs: cross20d plus 30 irrelevant inputs, diagonal metric.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use lwl::datasets::{CrossBenchmark, CrossDim, Dataset};
use lwl::{Lwpr, LwprParams};
use rand::SeedableRng;
use rand_pcg::Pcg64;
use std::hint::black_box;

fn setup(n: usize) -> (Lwpr, Dataset, Dataset) {
    let (dim, extra) = match n {
        2 => (CrossDim::D2, 0),
        20 => (CrossDim::D20, 0),
        _ => (CrossDim::D20, n - 20),
    };
    let mut bench = CrossBenchmark::new(dim, 1);
    let mut rng = Pcg64::seed_from_u64(2);
    let warm = bench.training(20_000).with_noise_inputs(extra, 0.05, &mut rng);
    let pool = bench.training(5_000).with_noise_inputs(extra, 0.05, &mut rng);
    let test = bench.test().with_noise_inputs(extra, 0.05, &mut rng);
    let params = match n {
        2 => LwprParams::new(n, 1).init_d(50.0).init_alpha(250.0).w_gen(0.2),
        20 => LwprParams::new(n, 1)
            .init_d(10.0)
            .init_alpha(250.0)
            .w_gen(0.2)
            .diag_only(false)
            .meta(true)
            .w_prune(0.7),
        _ => {
            LwprParams::new(n, 1).init_d(10.0).init_alpha(250.0).w_gen(0.2).meta(true).w_prune(0.7)
        }
    };
    let mut model = params.build().unwrap();
    let mut yp = [0.0];
    for i in 0..warm.len() {
        model.update(warm.xi(i), warm.yi(i), &mut yp).unwrap();
    }
    (model, pool, test)
}

fn lwpr(c: &mut Criterion) {
    for n in [2, 20, 50] {
        let (model, pool, test) = setup(n);
        let mut group = c.benchmark_group(format!("lwpr_{n}d"));
        group.throughput(Throughput::Elements(1));
        group.sample_size(30);
        group.warm_up_time(std::time::Duration::from_millis(500));
        group.measurement_time(std::time::Duration::from_secs(2));
        let mut updating = model.clone();
        let mut i = 0;
        let mut yp = [0.0];
        group.bench_function(format!("update ({} fields)", model.n_fields()[0]), |b| {
            b.iter(|| {
                i = (i + 1) % pool.len();
                updating.update(black_box(pool.xi(i)), pool.yi(i), &mut yp).unwrap();
            })
        });
        let mut j = 0;
        let mut y = [0.0];
        group.bench_function("predict", |b| {
            b.iter(|| {
                j = (j + 1) % test.len();
                model.predict(black_box(test.xi(j)), &mut y).unwrap();
                y[0]
            })
        });
        group.finish();
    }
}

criterion_group!(benches, lwpr);
criterion_main!(benches);
