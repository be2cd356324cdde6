use lwl::LwprParams;
use lwl::datasets::{CrossBenchmark, CrossDim};
fn main() {
    let mut b = CrossBenchmark::new(CrossDim::D2, 1);
    let train = b.training(20000);
    let mut m = LwprParams::new(2, 1)
        .init_d(0.25)
        .init_alpha(250.0)
        .w_gen(0.2)
        .meta(true)
        .diag_only(false)
        .w_prune(0.7)
        .build()
        .unwrap();
    let mut yp = [0.0];
    for k in 0..20000 {
        m.update(train.xi(k), train.yi(k), &mut yp).unwrap();
        if k % 2000 == 0 || k < 20 {
            for f in m.fields(0).take(2) {
                println!(
                    "{k} a={:?} D={:?} n={:.1} W={:.1}",
                    f.learning_rates(),
                    f.metric().d(),
                    f.n_data(),
                    f.sum_weights()
                );
            }
        }
    }
}
