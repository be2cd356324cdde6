//! `update`, `predict` and `predict_with` allocate nothing after warm-up, except when an
//! update creates a field or a projection (a counting allocator proves it).

use lwl::LwprParams;
use lwl::datasets::{CrossBenchmark, CrossDim};
use lwl::lwpr::Prediction;

mod counting;
use counting::counted;

fn structure(m: &lwl::Lwpr) -> (Vec<usize>, usize) {
    let proj = (0..m.n_out()).map(|j| m.fields(j).map(|f| f.n_projections()).sum::<usize>()).sum();
    (m.n_fields(), proj)
}

#[test]
fn update_and_predict_allocate_nothing_after_warm_up() {
    for (dim, diag, meta) in [(CrossDim::D2, true, false), (CrossDim::D10, false, true)] {
        let mut bench = CrossBenchmark::new(dim, 1);
        let n = dim.n_in();
        let train = bench.training(20_000);
        let test = bench.test();
        let mut model = LwprParams::new(n, 1)
            .init_d(50.0)
            .w_gen(0.2)
            .diag_only(diag)
            .meta(meta)
            .build()
            .unwrap();
        let mut yp = [0.0];
        for i in 0..15_000 {
            model.update(train.xi(i), train.yi(i), &mut yp).unwrap();
        }
        let mut out = Prediction::new(n, 1);
        let mut y = [0.0];
        model.predict(test.xi(0), &mut y).unwrap(); // per-thread scratch grows here, once
        // An update may allocate only when it creates a field or a projection.
        let mut creating_updates = 0;
        for i in 15_000..20_000 {
            let before = structure(&model);
            let (_, allocations) =
                counted(|| model.update(train.xi(i), train.yi(i), &mut yp).unwrap());
            if structure(&model) != before {
                creating_updates += 1;
            } else {
                assert_eq!(
                    allocations, 0,
                    "{dim:?}: update {i} allocated {allocations} times without creating anything"
                );
            }
        }
        assert!(
            creating_updates < 500,
            "{dim:?}: the model kept growing ({creating_updates} creating updates)"
        );
        let (_, allocations) = counted(|| {
            for i in 0..test.len() {
                model.predict(test.xi(i), &mut y).unwrap();
                model.predict_detailed(test.xi(i), &mut out).unwrap();
            }
        });
        assert_eq!(allocations, 0, "{dim:?}: {allocations} allocations in predict after warm-up");
    }
}

/// `predict_with` allocates nothing either (the cursor is the caller's). `update_with` may
/// also allocate when it re-certifies a field's neighbours (see `Lwpr::enable_neighbours`).
#[test]
fn predict_with_allocates_nothing() {
    let mut bench = CrossBenchmark::new(CrossDim::D2, 2);
    let train = bench.training(5_000);
    let test = bench.test();
    // Narrow fields, so that neighbourhoods hold well under half of the fields (larger ones
    // fall back to the exhaustive scan) and the lookups along the grid stay confined.
    let mut model = LwprParams::new(2, 1).init_d(800.0).w_gen(0.2).build().unwrap();
    let mut cur = lwl::lwpr::Cursor::new(1);
    let mut yp = [0.0];
    for i in 0..train.len() {
        model.update_with(train.xi(i), train.yi(i), &mut cur, &mut yp).unwrap();
    }
    let mut y = [0.0];
    let mut cur = lwl::lwpr::Cursor::new(1);
    model.predict_with(test.xi(0), &mut cur, &mut y).unwrap();
    let (_, allocations) = counted(|| {
        for i in 0..test.len() {
            model.predict_with(test.xi(i), &mut cur, &mut y).unwrap();
        }
    });
    assert_eq!(allocations, 0);
    let (c, e) = (cur.confined(), cur.exhaustive());
    assert!(c > e, "the test grid is scanned in order: {c} confined, {e} exhaustive");
}
