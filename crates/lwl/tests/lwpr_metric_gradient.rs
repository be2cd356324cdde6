//! The stochastic distance-metric gradient of LWPR, summed over a pass through a data set,
//! against finite differences of the batch cost it approximates (Constructive paper eq. 15:
//! summing the stochastic derivative over the data gives the batch derivative).
//!
//! The batch cost of one field with two PLS projections, "treating all projections as
//! independent" (overview eq. 10): `J = (1/W) Σ_i Σ_r w_i e_r,i² / (1 − w_i s_r,i²/SS_r)²`,
//! with weighted means, `u_1 ∝ Σ w z res`, `p_r = Σ w z s / SS`, residualised inputs for `r = 2`.

use lwl::LwprParams;
use lwl::datasets::{CrossBenchmark, CrossDim, Dataset};

fn batch_cost(data: &Dataset, c: &[f64], m: &[f64]) -> f64 {
    let n = data.len();
    let w: Vec<f64> = (0..n)
        .map(|i| {
            let x = data.xi(i);
            let q: f64 = (0..2).map(|k| (m[k] * (x[k] - c[k])).powi(2)).sum();
            (-0.5 * q).exp()
        })
        .collect();
    let big_w: f64 = w.iter().sum();
    let mean = |f: &dyn Fn(usize) -> f64| (0..n).map(|i| w[i] * f(i)).sum::<f64>() / big_w;
    let xm = [mean(&|i| data.xi(i)[0]), mean(&|i| data.xi(i)[1])];
    let ym = mean(&|i| data.yi(i)[0]);
    let mut z: Vec<[f64; 2]> =
        (0..n).map(|i| [data.xi(i)[0] - xm[0], data.xi(i)[1] - xm[1]]).collect();
    let mut res: Vec<f64> = (0..n).map(|i| data.yi(i)[0] - ym).collect();
    let mut cost = 0.0;
    for _ in 0..2 {
        let mut u = [0.0; 2];
        for i in 0..n {
            u[0] += w[i] * z[i][0] * res[i];
            u[1] += w[i] * z[i][1] * res[i];
        }
        let norm = (u[0] * u[0] + u[1] * u[1]).sqrt();
        let s: Vec<f64> = z.iter().map(|zi| (zi[0] * u[0] + zi[1] * u[1]) / norm).collect();
        let ss: f64 = (0..n).map(|i| w[i] * s[i] * s[i]).sum();
        let beta = (0..n).map(|i| w[i] * s[i] * res[i]).sum::<f64>() / ss;
        let p = [
            (0..n).map(|i| w[i] * z[i][0] * s[i]).sum::<f64>() / ss,
            (0..n).map(|i| w[i] * z[i][1] * s[i]).sum::<f64>() / ss,
        ];
        for i in 0..n {
            res[i] -= beta * s[i];
            cost += w[i] * (res[i] / (1.0 - w[i] * s[i] * s[i] / ss)).powi(2);
            z[i][0] -= s[i] * p[0];
            z[i][1] -= s[i] * p[1];
        }
    }
    cost / big_w
}

/// Measured ratios (stochastic / batch) are 0.64-0.94: the stochastic derivative uses the
/// memory terms of earlier samples only and the transient scaling; sign and size agree.
#[test]
fn summed_stochastic_gradient_matches_the_batch_gradient() {
    for (seed, d0) in [(3u64, 0.25f64), (3, 5.0), (5, 2.0)] {
        let data = CrossBenchmark::new(CrossDim::D2, seed).training(4000);
        let c = data.xi(0).to_vec();
        let m0 = d0.sqrt();
        // Batch gradient by central differences.
        let h = 1e-5;
        let grad: Vec<f64> = (0..2)
            .map(|k| {
                let (mut mp, mut mn) = ([m0, m0], [m0, m0]);
                mp[k] += h;
                mn[k] -= h;
                (batch_cost(&data, &c, &mp) - batch_cost(&data, &c, &mn)) / (2.0 * h)
            })
            .collect();
        // One field (nothing else is ever created), no forgetting, a learning rate so small
        // that the metric barely moves: the change of M over a pass is −α Σ ∂J/∂M.
        let alpha = 1e-6;
        let mut model = LwprParams::new(2, 1)
            .init_d(d0)
            .init_alpha(alpha)
            .w_gen(1e-9)
            .cutoff(0.0)
            .init_lambda(1.0)
            .final_lambda(1.0)
            .build()
            .unwrap();
        let mut yp = [0.0];
        for i in 0..data.len() {
            model.update(data.xi(i), data.yi(i), &mut yp).unwrap();
        }
        assert_eq!(model.n_fields(), vec![1]);
        let before = model.fields(0).next().unwrap().metric().m().to_vec();
        for i in 0..data.len() {
            model.update(data.xi(i), data.yi(i), &mut yp).unwrap();
        }
        let after = model.fields(0).next().unwrap().metric().m().to_vec();
        for k in 0..2 {
            let summed = -(after[k] - before[k]) / alpha;
            let ratio = summed / grad[k];
            assert!(
                (0.5..1.5).contains(&ratio),
                "seed {seed}, D={d0}, M_{k}{k}: summed stochastic {summed:.3e} vs batch {:.3e}",
                grad[k]
            );
        }
    }
}
