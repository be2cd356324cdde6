//! LWR query cost: k-d tree versus brute-force neighbour search, 2-D and 21-D, 20,000
//! stored samples, about 50 neighbours per query. `cargo bench -p lwl --bench memory`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use lwl::local_params::IndexMode;
use lwl::{Learner, Lwr, LwrParams};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use std::hint::black_box;

fn model(d: usize, n: usize, h: f64, index: IndexMode) -> Lwr {
    let mut rng = Pcg64::seed_from_u64(7);
    let mut m = LwrParams::new(d, 1).h(h).loo(false).index(index).build().expect("valid");
    for _ in 0..n {
        let x: Vec<f64> = (0..d).map(|_| rng.random_range(-1.0..1.0)).collect();
        m.learn(&x, &[x.iter().sum::<f64>().sin()]).expect("finite");
    }
    m.finish_training().expect("non-empty");
    m
}

fn bench(c: &mut Criterion) {
    // h values giving about 50 neighbours at N = 20,000 (from the memory_speed example).
    for (d, h) in [(2usize, 1200.0), (21, 0.9)] {
        let n = 20_000;
        let mut rng = Pcg64::seed_from_u64(11);
        let queries: Vec<f64> = (0..64 * d).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut g = c.benchmark_group(format!("lwr_query_{d}d_{n}"));
        g.throughput(Throughput::Elements(64));
        g.sample_size(10);
        for (name, mode) in [("tree", IndexMode::Tree), ("brute", IndexMode::Brute)] {
            let m = model(d, n, h, mode);
            g.bench_function(name, |b| {
                let mut y = [0.0];
                b.iter(|| {
                    for q in queries.chunks(d) {
                        m.predict(black_box(q), &mut y).expect("ok");
                    }
                    y[0]
                })
            });
            let mut ys = vec![0.0; 64];
            g.bench_function(format!("{name}_batch"), |b| {
                b.iter(|| m.predict_batch(black_box(&queries), &mut ys).expect("ok"))
            });
        }
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
