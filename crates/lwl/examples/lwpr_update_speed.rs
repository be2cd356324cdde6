//! Cost of an LWPR update on cross2d (the reference library's 2-D settings), and a
//! fingerprint of the learned models to check that a faster build learns the same bits.
//!
//! `nice -n 19 cargo run --release -p lwl --example lwpr_update_speed [-- --reps 5] [-- --check]`
//!
//! Timing: 500 points × 20 epochs (in order) and a 100,000-point stream, seed 1,
//! `init_d = 50, init_alpha = 250, w_gen = 0.2`; the median over `--reps` runs of the
//! training-loop mean µs per update. `--check` prints, for several rule sets on 2 and
//! 10 inputs, a hash of the serialised model and of its test-set predictions (equal
//! hashes: equal models bit for bit). `--only 500|stream` times one protocol (for callgrind).

use lwl::datasets::{CrossBenchmark, CrossDim, Dataset};
use lwl::lwpr::Steps;
use lwl::{Lwpr, LwprParams};
use std::hint::black_box;
use std::time::Instant;

fn ref2() -> LwprParams {
    LwprParams::new(2, 1).init_d(50.0).init_alpha(250.0).w_gen(0.2)
}

fn train(params: &LwprParams, data: &Dataset, epochs: usize) -> (Lwpr, f64) {
    let mut m = params.clone().build().expect("valid parameters");
    let mut yp = [0.0];
    let t = Instant::now();
    for _ in 0..epochs {
        for i in 0..data.len() {
            m.update(data.xi(i), data.yi(i), &mut yp).expect("finite sample");
        }
    }
    let us = t.elapsed().as_secs_f64() * 1e6 / (epochs * data.len()) as f64;
    (black_box(m), us)
}

/// FNV-1a over bytes.
fn fnv(bytes: impl IntoIterator<Item = u8>) -> u64 {
    bytes.into_iter().fold(0xcbf29ce484222325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100000001b3))
}

fn fingerprint(name: &str, params: LwprParams, dim: CrossDim, points: usize, epochs: usize) {
    let mut bench = CrossBenchmark::new(dim, 1);
    let data = bench.training(points);
    let test = bench.test();
    let (m, _) = train(&params, &data, epochs);
    let json = serde_json::to_string(&m).expect("serialisable");
    let mut y = [0.0];
    let mut preds = Vec::new();
    for i in 0..test.len() {
        m.predict(test.xi(i), &mut y).expect("finite");
        preds.extend(y[0].to_bits().to_le_bytes());
    }
    println!(
        "{name}: fields {:?} model {:016x} predictions {:016x}",
        m.n_fields(),
        fnv(json.into_bytes()),
        fnv(preds)
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let opt = |k: &str| args.iter().position(|a| a == k).and_then(|i| args.get(i + 1)).cloned();
    if args.iter().any(|a| a == "--check") {
        let full = |p: LwprParams| p.diag_only(false).meta(true);
        fingerprint("2d ref 500x20", ref2(), CrossDim::D2, 500, 20);
        fingerprint("2d ref stream", ref2(), CrossDim::D2, 100_000, 1);
        fingerprint("2d ref meta", ref2().meta(true), CrossDim::D2, 500, 20);
        fingerprint("2d ref full", full(ref2()), CrossDim::D2, 500, 20);
        fingerprint("2d guarded", ref2().steps(Steps::Guarded), CrossDim::D2, 500, 20);
        fingerprint("2d bounded", ref2().steps(Steps::Bounded), CrossDim::D2, 500, 20);
        fingerprint("2d direction terms", ref2().direction_terms(true), CrossDim::D2, 500, 20);
        let ref10 = || {
            let p = LwprParams::new(10, 1).init_d(0.25).init_alpha(250.0).w_gen(0.2);
            full(p).meta_rate(250.0).w_prune(0.7)
        };
        fingerprint("10d ref", ref10(), CrossDim::D10, 20_000, 1);
        fingerprint("10d diag", ref10().diag_only(true), CrossDim::D10, 20_000, 1);
        return;
    }
    let reps: usize = opt("--reps").map_or(5, |v| v.parse().expect("a count"));
    let only = opt("--only");
    let mut bench = CrossBenchmark::new(CrossDim::D2, 1);
    let d500 = bench.training(500);
    let mut bench = CrossBenchmark::new(CrossDim::D2, 1);
    let stream = bench.training(100_000);
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for _ in 0..reps {
        if only.as_deref() != Some("stream") {
            a.push(train(&ref2(), &d500, 20).1);
        }
        if only.as_deref() != Some("500") {
            b.push(train(&ref2(), &stream, 1).1);
        }
    }
    if !a.is_empty() {
        println!("cross2d 500x20: {:.3} us/update (median of {reps})", lwl::metrics::median(&a));
    }
    if !b.is_empty() {
        println!(
            "cross2d stream 100k: {:.3} us/update (median of {reps})",
            lwl::metrics::median(&b)
        );
    }
}
