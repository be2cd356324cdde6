//! The analytic derivatives LWPR relies on, against central finite differences.

use lwl::lwpr::Prediction;
use lwl::{Kernel, LwprParams, Metric};
use proptest::prelude::*;

/// A metric from unconstrained entries: diagonal entries of `M` kept away from zero.
fn metric_from(n: usize, diag: bool, raw: &[f64]) -> Metric {
    let mut m = Metric::scaled_identity(n, 1.0, diag).unwrap();
    for idx in 0..m.storage_len() {
        if !m.is_learned(idx) {
            continue;
        }
        let (k, l) = m.index_kl(idx);
        let v = raw[idx % raw.len()];
        m.m_mut()[idx] = if k == l { 0.5 + v.abs() } else { v };
    }
    m.refresh_d();
    m
}

fn perturbed(m: &Metric, idx: usize, h: f64) -> Metric {
    let mut p = m.clone();
    p.m_mut()[idx] += h;
    p.refresh_d();
    p
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn weight_and_penalty_derivatives_match_finite_differences(
        n in 1usize..5,
        diag in any::<bool>(),
        raw in prop::collection::vec(-1.0f64..1.0, 25),
        dx_raw in prop::collection::vec(-0.8f64..0.8, 5),
        bisquare in any::<bool>(),
    ) {
        let kernel = if bisquare { Kernel::BiSquare } else { Kernel::Gaussian };
        let m = metric_from(n, diag, &raw);
        let dx: Vec<f64> = dx_raw[..n].iter().map(|v| v * 0.5).collect();
        let q = m.quad(&dx);
        // Stay clear of the bisquare's support boundary, where it is not twice differentiable.
        prop_assume!(!bisquare || q < 3.5);
        let w = kernel.weight(q);
        let len = m.storage_len();
        let (mut mdx, mut dq, mut pen, mut pen2) = (vec![0.0; n], vec![0.0; len], vec![0.0; len], vec![0.0; len]);
        m.m_times(&dx, &mut mdx);
        m.dq_dm(&dx, &mdx, &mut dq);
        m.dsum_sq_dm(&mut pen);
        m.d2sum_sq_dm2(&mut pen2);
        let h = 1e-5;
        for idx in 0..len {
            if !m.is_learned(idx) {
                continue;
            }
            let (_, l) = m.index_kl(idx);
            let (mp, mn) = (perturbed(&m, idx, h), perturbed(&m, idx, -h));
            let (wp, wn) = (kernel.weight(mp.quad(&dx)), kernel.weight(mn.quad(&dx)));
            // dw/dM_kl = dw/dq · 2 dx_l (M dx)_k
            let dw = kernel.dweight_dq(q, w) * dq[idx];
            let fd = (wp - wn) / (2.0 * h);
            prop_assert!((fd - dw).abs() < 1e-6 * (1.0 + dw.abs()), "dw/dM[{idx}]: fd {fd} analytic {dw}");
            // d²w/dM_kl² = d²w/dq² (∂q/∂M)² + dw/dq · 2 dx_l² (used by IDBD)
            let d2w = kernel.d2weight_dq2(q, w) * dq[idx] * dq[idx] + kernel.dweight_dq(q, w) * 2.0 * dx[l] * dx[l];
            let fd2 = (wp - 2.0 * w + wn) / (h * h);
            prop_assert!((fd2 - d2w).abs() < 1e-3 * (1.0 + d2w.abs()), "d2w/dM2[{idx}]: fd {fd2} analytic {d2w}");
            // ∂ΣD²/∂M_kl and its second derivative (the penalty J2 up to γ/n)
            let (pp, pn) = (mp.sum_sq(), mn.sum_sq());
            let fdp = (pp - pn) / (2.0 * h);
            prop_assert!((fdp - pen[idx]).abs() < 1e-5 * (1.0 + pen[idx].abs()), "dJ2/dM[{idx}]: fd {fdp} analytic {}", pen[idx]);
            let fdp2 = (pp - 2.0 * m.sum_sq() + pn) / (h * h);
            prop_assert!((fdp2 - pen2[idx]).abs() < 1e-2 * (1.0 + pen2[idx].abs()), "d2J2/dM2[{idx}]: fd {fdp2} analytic {}", pen2[idx]);
        }
    }
}

fn trained(diag_only: bool, kernel: Kernel) -> lwl::Lwpr {
    // cutoff 0 keeps every field in the sum, so the prediction is smooth in x.
    let mut model = LwprParams::new(3, 2)
        .init_d(8.0)
        .diag_only(diag_only)
        .kernel(kernel)
        .cutoff(0.0)
        .norm_in(vec![1.0, 2.0, 0.5])
        .norm_out(vec![1.0, 3.0])
        .build()
        .unwrap();
    let mut s = 99u64;
    let mut rnd = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let mut yp = [0.0; 2];
    for _ in 0..3000 {
        let x = [rnd(), 2.0 * rnd(), 0.5 * rnd()];
        let y = [(2.0 * x[0]).sin() + x[1] * x[2], 3.0 * (x[0] * x[1]).cos()];
        model.update(&x, &y, &mut yp).unwrap();
    }
    model
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn prediction_jacobian_matches_finite_differences(
        x0 in -0.8f64..0.8, x1 in -1.6f64..1.6, x2 in -0.4f64..0.4, full in any::<bool>(),
    ) {
        for kernel in [Kernel::Gaussian] {
            let model = trained(!full, kernel);
            let x = [x0, x1, x2];
            let mut out = Prediction::new(3, 2);
            model.predict_detailed(&x, &mut out).unwrap();
            let h = 1e-6;
            for j in 0..3 {
                let (mut xp, mut xn) = (x, x);
                xp[j] += h;
                xn[j] -= h;
                let (mut yp, mut yn) = ([0.0; 2], [0.0; 2]);
                model.predict(&xp, &mut yp).unwrap();
                model.predict(&xn, &mut yn).unwrap();
                for i in 0..2 {
                    let fd = (yp[i] - yn[i]) / (2.0 * h);
                    let an = out.jacobian[i * 3 + j];
                    prop_assert!((fd - an).abs() < 1e-5 * (1.0 + fd.abs()), "dy{i}/dx{j}: fd {fd} analytic {an}");
                }
            }
        }
    }
}
