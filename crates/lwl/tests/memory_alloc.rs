//! LWR and LWPLS predictions allocate nothing once their per-thread buffers have grown to
//! the largest neighbourhood seen (a counting allocator with per-thread counters proves
//! it), on the k-d tree and the brute-force path, for plain, full (slope) and
//! other-column queries. Storing samples may allocate.

use lwl::local_params::IndexMode;
use lwl::memory::Columns;
use lwl::{Learner, Lwpls, LwplsParams, Lwr, LwrParams};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;

mod counting;
use counting::counted;

/// Inputs uniform on [-1, 1]^d, two outputs.
fn data(n: usize, d: usize, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let xs: Vec<f64> = (0..n * d).map(|_| rng.random_range(-1.0..1.0)).collect();
    let ys = xs
        .chunks(d)
        .flat_map(|x| {
            let s: f64 = x.iter().sum();
            [s.sin(), x[0] * x[0]]
        })
        .collect();
    (xs, ys)
}

/// The queries each model answers: plain, with slope, brute force and an inverse model
/// (inputs 1.. and output 0 predict input 0), each once to warm up and once counted.
trait Queries {
    fn d(&self) -> usize;
    fn plain(&self, x: &[f64], y: &mut [f64]);
    fn full(&self, x: &[f64], y: &mut [f64], slope: &mut [f64]);
    fn brute(&self, x: &[f64], y: &mut [f64]);
    fn columns(&self, c: &Columns, x: &[f64], y: &mut [f64]);
}

macro_rules! queries {
    ($t:ty) => {
        impl Queries for $t {
            fn d(&self) -> usize {
                self.n_in()
            }
            fn plain(&self, x: &[f64], y: &mut [f64]) {
                self.predict(x, y).unwrap();
            }
            fn full(&self, x: &[f64], y: &mut [f64], slope: &mut [f64]) {
                self.predict_full(x, y, slope).unwrap();
            }
            fn brute(&self, x: &[f64], y: &mut [f64]) {
                self.predict_brute(x, y).unwrap();
            }
            fn columns(&self, c: &Columns, x: &[f64], y: &mut [f64]) {
                self.predict_columns(c, x, y).unwrap();
            }
        }
    };
}
queries!(Lwr);
queries!(Lwpls);

/// Output buffers and the inverse model's columns, made before counting starts.
struct Buffers {
    y: Vec<f64>,
    slope: Vec<f64>,
    inv_y: [f64; 1],
    inverse: Columns,
}

impl Buffers {
    fn new(d: usize) -> Buffers {
        let inverse = Columns::new((1..d + 1).collect(), vec![0], d + 2).unwrap();
        Buffers { y: vec![0.0; 2], slope: vec![0.0; 2 * d], inv_y: [0.0], inverse }
    }
}

fn run_queries(m: &dyn Queries, queries: &[f64], b: &mut Buffers) {
    for q in queries.chunks(m.d()) {
        m.plain(q, &mut b.y);
        m.full(q, &mut b.y, &mut b.slope);
        m.brute(q, &mut b.y);
        m.columns(&b.inverse, q, &mut b.inv_y);
    }
}

fn assert_allocation_free(name: &str, m: &dyn Queries, queries: &[f64]) {
    let mut b = Buffers::new(m.d());
    run_queries(m, queries, &mut b);
    let ((), allocations) = counted(|| run_queries(m, queries, &mut b));
    assert_eq!(allocations, 0, "{name}: {allocations} allocations after warm-up");
}

#[test]
fn predictions_allocate_nothing_after_warm_up() {
    for (d, n, h) in [(2, 3000, 200.0), (21, 1500, 2.0)] {
        let (xs, ys) = data(n, d, 3 + d as u64);
        let (queries, _) = data(40, d, 99);
        for index in [IndexMode::Tree, IndexMode::Brute] {
            let mut lwr = LwrParams::new(d, 2).h(h).loo(false).index(index).build().unwrap();
            lwr.add_batch(&xs, &ys).unwrap();
            lwr.finish_training().unwrap();
            assert_eq!(lwr.model().has_index(), index == IndexMode::Tree);
            assert_allocation_free(&format!("LWR {d}-D {index:?}"), &lwr, &queries);
            let mut lwpls = LwplsParams::new(d, 2).h(h).loo(false).index(index).build().unwrap();
            lwpls.add_batch(&xs, &ys).unwrap();
            lwpls.finish_training().unwrap();
            assert_allocation_free(&format!("LWPLS {d}-D {index:?}"), &lwpls, &queries);
        }
    }
}

/// The counter does count: a query on a fresh thread (cold buffers) allocates.
#[test]
fn the_counter_sees_cold_buffers() {
    let (xs, ys) = data(500, 2, 5);
    let mut m = LwplsParams::new(2, 2).h(20.0).loo(false).build().unwrap();
    m.add_batch(&xs, &ys).unwrap();
    m.finish_training().unwrap();
    let allocations = std::thread::scope(|s| {
        s.spawn(|| {
            let mut b = Buffers::new(2);
            counted(|| run_queries(&m, &[0.1, 0.2], &mut b)).1
        })
        .join()
        .unwrap()
    });
    assert!(allocations > 0);
}
