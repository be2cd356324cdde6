//! Query speed of LWR over the memory: k-d tree versus brute force, one thread versus a
//! parallel batch, for several memory sizes and input dimensions.
//!
//! `nice -n 19 cargo run --release -p lwl --example memory_speed [-- --quick] [-- --dims 2,5,8,21]`
//!
//! Batch prediction runs on a rayon pool of exactly 2 threads (`--threads T` to change),
//! single-thread columns on the calling thread. The header prints the load average, since
//! on a shared machine the timings are only as good as the idle cores.
//!
//! Data: inputs uniform on `[-1, 1]^d`, `y = sin(Σ x)`; queries are fresh uniform points.
//! For each `(d, N)`, `h` is set so that a query has about 50 neighbours above the cutoff
//! (so the local fits cost the same and the neighbour search is what differs). Prints the
//! median over 3 repeats of µs per prediction.

use lwl::local_params::IndexMode;
use lwl::{Learner, Lwr, LwrParams};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use std::time::Instant;

fn model(d: usize, n: usize, h: f64, index: IndexMode, rng: &mut Pcg64) -> Lwr {
    let mut m = LwrParams::new(d, 1).h(h).loo(false).index(index).build().expect("valid");
    let mut xs = Vec::with_capacity(n * d);
    let mut ys = Vec::with_capacity(n);
    for _ in 0..n {
        let x: Vec<f64> = (0..d).map(|_| rng.random_range(-1.0..1.0)).collect();
        ys.push(x.iter().sum::<f64>().sin());
        xs.extend(x);
    }
    m.add_batch(&xs, &ys).expect("finite");
    m.finish_training().expect("non-empty");
    m
}

/// `h` giving about `target` neighbours per query (bisection on log h).
fn calibrate(m: &mut Lwr, queries: &[f64], d: usize, target: f64) -> f64 {
    let (mut lo, mut hi) = (-12.0f64, 16.0f64);
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        m.set_h(mid.exp2()).expect("positive");
        let mut total = 0usize;
        let mut y = [0.0];
        for q in queries.chunks(d).take(50) {
            total += m.predict_brute(q, &mut y).expect("ok").neighbours;
        }
        if (total as f64 / 50.0) > target { lo = mid } else { hi = mid }
    }
    (0.5 * (lo + hi)).exp2()
}

fn time_single(m: &Lwr, queries: &[f64], d: usize, brute: bool) -> f64 {
    let mut y = [0.0];
    let reps: Vec<f64> = (0..3)
        .map(|_| {
            let t = Instant::now();
            for q in queries.chunks(d) {
                if brute {
                    m.predict_brute(q, &mut y).expect("ok");
                } else {
                    m.predict(q, &mut y).expect("ok");
                }
            }
            t.elapsed().as_secs_f64() * 1e6 / (queries.len() / d) as f64
        })
        .collect();
    lwl::metrics::median(&reps)
}

fn time_batch(m: &Lwr, queries: &[f64], d: usize) -> f64 {
    let mut ys = vec![0.0; queries.len() / d];
    let reps: Vec<f64> = (0..3)
        .map(|_| {
            let t = Instant::now();
            m.predict_batch(queries, &mut ys).expect("ok");
            t.elapsed().as_secs_f64() * 1e6 / ys.len() as f64
        })
        .collect();
    lwl::metrics::median(&reps)
}

/// The value after `--name`, if given.
fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1).cloned())
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let sizes: &[usize] = if quick { &[500, 20_000] } else { &[500, 20_000, 45_000] };
    let dims: Vec<usize> = arg("--dims")
        .map(|s| s.split(',').map(|d| d.trim().parse().expect("--dims: integers")).collect())
        .unwrap_or_else(|| vec![2, 21]);
    let threads: usize = arg("--threads").map_or(2, |t| t.parse().expect("--threads: integer"));
    rayon::ThreadPoolBuilder::new().num_threads(threads).build_global().expect("first pool");
    let command: Vec<String> = std::env::args().skip(1).collect();
    println!("cargo run --release -p lwl --example memory_speed -- {}", command.join(" "));
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "load average at start: {} (on {} cores)",
        load.split_whitespace().take(3).collect::<Vec<_>>().join(" "),
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    println!(
        "{:>3} {:>6} {:>9} {:>6} | {:>10} {:>10} | {:>10} {:>10}   (µs/prediction, median of 3; {} threads)",
        "d",
        "N",
        "h",
        "nbrs",
        "tree 1thr",
        "brute 1thr",
        "tree batch",
        "brute batch",
        rayon::current_num_threads()
    );
    for &d in &dims {
        for &n in sizes {
            let mut rng = Pcg64::seed_from_u64(42 + d as u64);
            let n_q = if d > 8 { 300 } else { 2000 };
            let queries: Vec<f64> = (0..n_q * d).map(|_| rng.random_range(-1.0..1.0)).collect();
            let mut tree = model(d, n, 1.0, IndexMode::Tree, &mut rng);
            let h = calibrate(&mut tree, &queries, d, 50.0);
            tree.set_h(h).expect("positive");
            let mut y = [0.0];
            let nbrs: usize = queries
                .chunks(d)
                .take(50)
                .map(|q| tree.predict_brute(q, &mut y).expect("ok").neighbours)
                .sum();
            let t1 = time_single(&tree, &queries, d, false);
            let b1 = time_single(&tree, &queries, d, true);
            let tb = time_batch(&tree, &queries, d);
            // Same memory without an index: rebuild with IndexMode::Brute.
            let brute = {
                let mut m = LwrParams::new(d, 1)
                    .h(h)
                    .loo(false)
                    .index(IndexMode::Brute)
                    .build()
                    .expect("valid");
                let mem = tree.model().memory();
                for i in 0..mem.len() {
                    let r = mem.row(i);
                    m.learn(&r[..d], &r[d..]).expect("finite");
                }
                m.finish_training().expect("non-empty");
                m
            };
            let bb = time_batch(&brute, &queries, d);
            println!(
                "{d:>3} {n:>6} {h:>9.3} {:>6.1} | {t1:>10.2} {b1:>10.2} | {tb:>10.2} {bb:>10.2}",
                nbrs as f64 / 50.0
            );
        }
    }
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "load average at end: {}",
        load.split_whitespace().take(3).collect::<Vec<_>>().join(" ")
    );
}
