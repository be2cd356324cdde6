//! The machine's own latency tail: a fixed arithmetic workload (no allocation, no memory
//! beyond 16 KiB) timed 200,000 times on the current thread, with the same `Instant`
//! timing as `lwl bench realtime`. Whatever tail this shows, no call of that duration can
//! beat on this machine.
//!
//! `taskset -c 1 cargo run --release -p lwl --example jitter -- [--reps 10]`
//! (`--reps 10` ≈ 11 µs per call on the project machine, `--reps 20` ≈ 23 µs).

use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let reps: usize = args
        .iter()
        .position(|a| a == "--reps")
        .and_then(|i| args.get(i + 1))
        .map_or(10, |v| v.parse().expect("--reps: an integer"));
    let v: Vec<f64> = (0..2048).map(|i| i as f64 * 1e-3).collect();
    let mut lat = Vec::with_capacity(200_000);
    let mut acc = 0.0;
    for _ in 0..200_000 {
        let t = Instant::now();
        for r in 0..reps {
            for x in &v {
                acc += x * r as f64;
            }
        }
        lat.push(t.elapsed().as_secs_f64() * 1e6);
        std::hint::black_box(acc);
    }
    lat.sort_by(f64::total_cmp);
    let p = |q: f64| lat[((lat.len() - 1) as f64 * q) as usize];
    println!(
        "reps {reps}: p50 {:.2} µs, p99 {:.2}, p99.9 {:.2}, max {:.2}",
        p(0.5),
        p(0.99),
        p(0.999),
        lat[lat.len() - 1]
    );
}
