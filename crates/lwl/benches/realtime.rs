//! Real-time paths: exhaustive against neighbour-confined lookups and updates with 21
//! inputs and 7 outputs on a smooth synthetic trajectory (arm7-like: joint angles,
//! velocities and accelerations of 7 sinusoidal joints, torques a smooth function of them),
//! the cost of publishing a snapshot (a clone) and of a reader's load + lookup.

use criterion::{Criterion, criterion_group, criterion_main};
use lwl::lwpr::Cursor;
use lwl::realtime::Publisher;
use lwl::{Lwpr, LwprParams};
use std::hint::black_box;
use std::time::Duration;

fn sample(t: f64) -> ([f64; 21], [f64; 7]) {
    let mut x = [0.0; 21];
    let mut y = [0.0; 7];
    for j in 0..7 {
        let w = 0.7 + 0.31 * j as f64;
        let ph = 0.9 * j as f64;
        x[j] = (w * t + ph).sin();
        x[7 + j] = w * (w * t + ph).cos();
        x[14 + j] = -w * w * (w * t + ph).sin();
    }
    for j in 0..7 {
        y[j] = x[14 + j] + 2.0 * x[j].cos() + 0.3 * x[7 + (j + 1) % 7] * x[7 + j];
    }
    (x, y)
}

fn trained() -> Lwpr {
    let mut m = LwprParams::new(21, 7).init_d(2.0).init_alpha(10.0).w_gen(0.2).build().unwrap();
    let mut cur = Cursor::new(7);
    let mut yp = [0.0; 7];
    for i in 0..8000 {
        let (x, y) = sample(i as f64 * 0.01);
        m.update_with(&x, &y, &mut cur, &mut yp).unwrap();
    }
    m
}

fn bench(c: &mut Criterion) {
    let model = trained();
    let queries: Vec<[f64; 21]> = (0..1000).map(|i| sample(80.0 + i as f64 * 0.001).0).collect();
    let mut g = c.benchmark_group("realtime_21in_7out");
    g.sample_size(20).measurement_time(Duration::from_secs(3));
    g.bench_function("lookup_exhaustive", |b| {
        let mut y = [0.0; 7];
        let mut i = 0;
        b.iter(|| {
            model.predict(&queries[i % 1000], &mut y).unwrap();
            i += 1;
            black_box(y[0])
        })
    });
    g.bench_function("lookup_neighbours", |b| {
        let (mut y, mut cur) = ([0.0; 7], Cursor::new(7));
        let mut i = 0;
        b.iter(|| {
            model.predict_with(&queries[i % 1000], &mut cur, &mut y).unwrap();
            i += 1;
            black_box(y[0])
        })
    });
    for confined in [false, true] {
        let name = if confined { "update_neighbours" } else { "update_exhaustive" };
        g.bench_function(name, |b| {
            let mut m = model.clone();
            if !confined {
                m.disable_neighbours();
            }
            let (mut yp, mut cur) = ([0.0; 7], Cursor::new(7));
            let mut i = 0u64;
            b.iter(|| {
                let (x, y) = sample(80.0 + i as f64 * 0.01);
                i += 1;
                if confined {
                    m.update_with(&x, &y, &mut cur, &mut yp).unwrap();
                } else {
                    m.update(&x, &y, &mut yp).unwrap();
                }
                black_box(yp[0])
            })
        });
    }
    g.bench_function("publish_clone", |b| b.iter(|| black_box(model.clone())));
    g.bench_function("reader_load_and_lookup", |b| {
        let publisher = Publisher::new(model.clone(), 0, Duration::from_secs(3600));
        let reader = publisher.reader();
        let (mut y, mut cur) = ([0.0; 7], Cursor::new(7));
        let mut i = 0;
        b.iter(|| {
            let snap = reader.snapshot();
            snap.model.predict_with(&queries[i % 1000], &mut cur, &mut y).unwrap();
            i += 1;
            black_box(y[0])
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
