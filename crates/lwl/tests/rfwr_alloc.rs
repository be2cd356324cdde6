//! `Rfwr::update` and the predictions allocate nothing once the fields exist.

use lwl::rfwr::{Prediction, RfwrParams};

mod counting;
use counting::counted;

#[test]
fn hot_paths_do_not_allocate_after_warm_up() {
    for (meta, ridge) in [(false, false), (true, true)] {
        let mut model = RfwrParams::new(2, 2).meta(meta).update_ridge(ridge).build().unwrap();
        let points: Vec<[f64; 2]> = (0..400)
            .map(|i| [((i * 37) % 100) as f64 / 50.0 - 1.0, ((i * 11) % 97) as f64 / 48.5 - 1.0])
            .collect();
        let mut yp = [0.0; 2];
        for _ in 0..3 {
            for p in &points {
                model.update(p, &[p[0] * p[1], p[0]], &mut yp).unwrap();
            }
        }
        let mut pred = Prediction::new(2, 2);
        let mut y = [0.0; 2];
        model.predict(&points[0], &mut y).unwrap();
        model.predict_full(&points[0], &mut pred).unwrap();
        // Creating a field allocates its state; nothing else may. Fields are still created
        // now and then (after pruning), so only windows without a creation are checked.
        let mut checked = 0;
        for _ in 0..20 {
            let created = model.stats().created;
            let ((), allocations) = counted(|| {
                for p in &points {
                    model.update(p, &[p[0] * p[1], p[0]], &mut yp).unwrap();
                    model.predict(p, &mut y).unwrap();
                    model.predict_full(p, &mut pred).unwrap();
                }
            });
            if model.stats().created == created {
                assert_eq!(allocations, 0, "{allocations} allocations");
                checked += 1;
            }
        }
        assert!(checked >= 5, "only {checked} windows without field creation");
    }
}
