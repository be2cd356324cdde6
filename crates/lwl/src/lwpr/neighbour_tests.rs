//! Neighbour-confined lookups and updates against the exhaustive ones, bit for bit.

use super::{Cursor, Lwpr, LwprParams, Steps};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn target(x: &[f64], j: usize) -> f64 {
    let s: f64 = x.iter().enumerate().map(|(i, v)| ((i + j + 1) as f64 * v).sin()).sum();
    s + 0.3 * x[0] * x[0]
}

fn lists_consistent(m: &Lwpr) -> bool {
    m.outputs
        .iter()
        .all(|o| o.nb.is_consistent(o.n, &o.centers, &o.diags) && o.derived_consistent())
}

struct Counts {
    created: usize,
    pruned: usize,
    confined: u64,
    /// Confined calls with 7 or more inputs (the blocked screening layout).
    confined_blocked: u64,
    exhaustive: u64,
    recertified: u64,
}

/// Runs one random model and stream through the exhaustive and the hinted paths.
fn run_case(seed: u64, counts: &mut Counts) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let n = [1usize, 2, 3, 4, 5, 7, 9, 21][rng.random_range(0..8)];
    let n_out = rng.random_range(1..4);
    let p = LwprParams::new(n, n_out)
        .init_d(rng.random_range(0.5..30.0))
        .init_alpha(rng.random_range(1.0..200.0))
        .w_gen(rng.random_range(0.05..0.5))
        .w_prune(rng.random_range(0.5..1.0))
        .cutoff([0.001, 0.01, 0.05][rng.random_range(0..3)])
        .max_projections(n.min(3))
        .meta(rng.random_range(0..4) == 0)
        .steps([Steps::Guarded, Steps::Bounded, Steps::Reference][rng.random_range(0..3)]);
    let mut exhaustive = p.clone().build().unwrap();
    exhaustive.enable_neighbours();
    let mut plain = p.build().unwrap();
    let mut hinted = exhaustive.clone();
    let mut cur = Cursor::new(n_out);
    let mut pcur = Cursor::new(n_out);
    let mut x: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
    let (mut ya, mut yb, mut yc) = (vec![0.0; n_out], vec![0.0; n_out], vec![0.0; n_out]);
    let steps = if n > 10 { 250 } else { 600 };
    for step in 0..steps {
        // A trajectory with occasional jumps (the hint is then useless, forcing a fallback).
        if rng.random_range(0..20) == 0 {
            x.iter_mut().for_each(|v| *v = rng.random_range(-1.5..1.5));
        } else {
            let h = rng.random_range(0.01..0.3);
            x.iter_mut().for_each(|v| *v = (*v + h * rng.random_range(-1.0..1.0)).clamp(-1.5, 1.5));
        }
        let y: Vec<f64> =
            (0..n_out).map(|j| target(&x, j) + 0.05 * rng.random_range(-1.0..1.0)).collect();
        let before: Vec<usize> = exhaustive.n_fields();
        exhaustive.update(&x, &y, &mut ya).unwrap();
        hinted.update_with(&x, &y, &mut cur, &mut yb).unwrap();
        plain.update(&x, &y, &mut yc).unwrap();
        assert_eq!(bits(&ya), bits(&yb), "seed {seed} step {step}: update predictions");
        assert_eq!(bits(&ya), bits(&yc), "seed {seed} step {step}: lists changed the update");
        assert!(exhaustive == hinted, "seed {seed} step {step}: models differ");
        for (o, q) in exhaustive.outputs.iter().zip(&plain.outputs) {
            assert!(o.fields == q.fields, "seed {seed} step {step}: fields differ from plain");
        }
        for (b, a) in before.iter().zip(exhaustive.n_fields()) {
            if a > *b {
                counts.created += 1;
            }
            if a < *b {
                counts.pruned += 1;
            }
        }
        // Lookups along the path and at random points, with a cursor of their own.
        let mut q = x.clone();
        if step % 3 == 0 {
            q.iter_mut().for_each(|v| *v = rng.random_range(-2.0..2.0));
        } else {
            q.iter_mut().for_each(|v| *v += 0.05 * rng.random_range(-1.0..1.0));
        }
        exhaustive.predict(&q, &mut ya).unwrap();
        hinted.predict_with(&q, &mut pcur, &mut yb).unwrap();
        assert_eq!(bits(&ya), bits(&yb), "seed {seed} step {step}: lookups differ");
        if step % 50 == 0 {
            assert!(lists_consistent(&hinted), "seed {seed} step {step}: lists inconsistent");
        }
    }
    assert!(lists_consistent(&hinted), "seed {seed}: lists inconsistent at the end");
    counts.confined += cur.confined() + pcur.confined();
    if n >= 7 {
        counts.confined_blocked += cur.confined() + pcur.confined();
    }
    counts.exhaustive += cur.exhaustive() + pcur.exhaustive();
    counts.recertified += hinted.outputs.iter().map(|o| o.nb.recertified).sum::<u64>();
}

#[test]
fn hinted_paths_equal_the_exhaustive_ones_bit_for_bit_on_random_models_and_streams() {
    let mut counts = Counts {
        created: 0,
        pruned: 0,
        confined: 0,
        confined_blocked: 0,
        exhaustive: 0,
        recertified: 0,
    };
    for seed in 0..60 {
        run_case(seed, &mut counts);
    }
    eprintln!(
        "created {} pruned {} confined {} ({} blocked) exhaustive {} recertified {}",
        counts.created,
        counts.pruned,
        counts.confined,
        counts.confined_blocked,
        counts.exhaustive,
        counts.recertified
    );
    // The cases exercised what they are meant to.
    assert!(counts.created > 500, "{}", counts.created);
    assert!(counts.pruned > 20, "{}", counts.pruned);
    // Neighbourhoods of half the fields or more fall back to the exhaustive scan, so both
    // paths run often.
    assert!(counts.confined > 20_000, "{}", counts.confined);
    assert!(counts.confined_blocked > 2_000, "{}", counts.confined_blocked);
    assert!(counts.exhaustive > 100);
    assert!(counts.recertified > 10, "{}", counts.recertified);
}

#[test]
fn lists_built_late_equal_lists_kept_from_the_start_up_to_floors() {
    // Building on a trained model gives a consistent relation, and stale or foreign cursors
    // stay exact.
    let p = LwprParams::new(2, 1).init_d(200.0).w_prune(0.7);
    let mut m = p.clone().build().unwrap();
    let mut rng = Pcg64::seed_from_u64(9);
    let mut yp = [0.0];
    for _ in 0..2000 {
        let x = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
        m.update(&x, &[target(&x, 0)], &mut yp).unwrap();
    }
    assert!(!m.neighbours_enabled());
    m.enable_neighbours();
    assert!(m.neighbours_enabled() && lists_consistent(&m));
    assert!(m.mean_neighbours() < m.n_fields()[0] as f64 - 1.0, "the lists prune nothing");
    let mut cur = Cursor::new(1);
    for k in 0..200 {
        // Garbage hints: out of range, and arbitrary fields.
        cur.hints[0] = if k % 2 == 0 { usize::MAX - k } else { k % m.n_fields()[0] };
        let x = [rng.random_range(-1.2..1.2), rng.random_range(-1.2..1.2)];
        let (mut a, mut b) = ([0.0], [0.0]);
        m.predict(&x, &mut a).unwrap();
        m.predict_with(&x, &mut cur, &mut b).unwrap();
        assert_eq!(a[0].to_bits(), b[0].to_bits());
    }
}

#[test]
fn bad_input_leaves_model_and_cursor_unchanged() {
    let mut m = LwprParams::new(2, 1).build().unwrap();
    let mut cur = Cursor::new(1);
    let mut yp = [0.0];
    m.update_with(&[0.1, 0.2], &[1.0], &mut cur, &mut yp).unwrap();
    let (m0, c0) = (m.clone(), cur.clone());
    assert!(m.update_with(&[f64::NAN, 0.2], &[1.0], &mut cur, &mut yp).is_err());
    assert!(m.update_with(&[0.1], &[1.0], &mut cur, &mut yp).is_err());
    assert!(m.update_with(&[0.1, 0.2], &[1.0], &mut cur, &mut []).is_err());
    assert!(m.predict_with(&[0.1, f64::INFINITY], &mut cur, &mut yp).is_err());
    assert!(m == m0 && cur == c0);
}
