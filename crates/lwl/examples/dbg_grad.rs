use lwl::LwprParams;
use lwl::datasets::{CrossBenchmark, CrossDim};
// Batch LOO cost of a weighted linear fit around c with diagonal metric d.
fn batch_cost(x: &[f64], y: &[f64], c: &[f64], d: &[f64]) -> f64 {
    let n = y.len();
    let mut a = [[0.0f64; 3]; 3];
    let mut b = [0.0f64; 3];
    let mut ws = vec![0.0; n];
    for i in 0..n {
        let dx = [x[2 * i] - c[0], x[2 * i + 1] - c[1], 1.0];
        let q = d[0] * dx[0] * dx[0] + d[1] * dx[1] * dx[1];
        let w = (-0.5 * q).exp();
        ws[i] = w;
        for r in 0..3 {
            b[r] += w * dx[r] * y[i];
            for s in 0..3 {
                a[r][s] += w * dx[r] * dx[s];
            }
        }
    }
    // invert 3x3
    let det = a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
        - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
    let mut inv = [[0.0; 3]; 3];
    for r in 0..3 {
        for s in 0..3 {
            let (r1, r2) = ((s + 1) % 3, (s + 2) % 3);
            let (c1, c2) = ((r + 1) % 3, (r + 2) % 3);
            inv[r][s] = (a[r1][c1] * a[r2][c2] - a[r1][c2] * a[r2][c1]) / det;
        }
    }
    let beta: Vec<f64> = (0..3).map(|r| (0..3).map(|s| inv[r][s] * b[s]).sum()).collect();
    let (mut j, mut wsum) = (0.0, 0.0);
    for i in 0..n {
        let dx = [x[2 * i] - c[0], x[2 * i + 1] - c[1], 1.0];
        let e = y[i] - (0..3).map(|r| beta[r] * dx[r]).sum::<f64>();
        let h: f64 = ws[i]
            * (0..3).map(|r| (0..3).map(|s| dx[r] * inv[r][s] * dx[s]).sum::<f64>()).sum::<f64>();
        j += ws[i] * (e / (1.0 - h)).powi(2);
        wsum += ws[i];
    }
    j / wsum
}
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let d0: f64 = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(0.25);
    let mut b = CrossBenchmark::new(CrossDim::D2, 3);
    let data = b.training(4000);
    let c = data.xi(0).to_vec();
    let d = [d0, d0];
    let m = d0.sqrt();
    for k in 0..2 {
        let h = 1e-5;
        let mut mp = [m, m];
        mp[k] += h;
        let mut mn = [m, m];
        mn[k] -= h;
        let jp = batch_cost(&data.x, &data.y, &c, &[mp[0] * mp[0], mp[1] * mp[1]]);
        let jn = batch_cost(&data.x, &data.y, &c, &[mn[0] * mn[0], mn[1] * mn[1]]);
        println!(
            "batch dJ/dm{k} = {:.6e}  (J = {:.5})",
            (jp - jn) / (2.0 * h),
            batch_cost(&data.x, &data.y, &c, &d)
        );
    }
    let alpha = 1e-4;
    let mut model = LwprParams::new(2, 1)
        .init_d(d0)
        .init_alpha(alpha)
        .w_gen(1e-6)
        .cutoff(0.0)
        .init_lambda(1.0)
        .final_lambda(1.0)
        .build()
        .unwrap();
    let mut yp = [0.0];
    // First sample creates the field at c.
    for pass in 0..2 {
        let m_before: Vec<f64> =
            model.fields(0).next().map(|f| f.metric().m().to_vec()).unwrap_or(vec![m, m]);
        for i in 0..data.len() {
            model.update(data.xi(i), data.yi(i), &mut yp).unwrap();
        }
        let f = model.fields(0).next().unwrap();
        let dm: Vec<f64> =
            f.metric().m().iter().zip(&m_before).map(|(a, b)| (a - b) / alpha).collect();
        println!("pass {pass}: fields {:?} -sum(g)/... = dm/alpha = {:?}", model.n_fields(), dm);
    }
}
