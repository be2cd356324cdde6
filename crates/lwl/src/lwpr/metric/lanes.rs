//! The IDBD steps of a full metric's learned entries, four at a time with AVX.
//!
//! [`full_steps`](super::full_steps) calls [`StepRule::step`] once per entry `k ≤ l`
//! (`n(n+1)/2` of them per active field): the inner loop of a full-metric update. Here each
//! entry's gradient, curvature, candidate learning rate (cubic Taylor factor), clamps, step,
//! refusal test and trace are computed for four consecutive entries of a row of `M` in
//! AVX registers, with masks and blends in place of branches ([`avx::step_rows`]). Entries
//! outside the common case — `|Δ| ≥ 0.05` (where `StepRule::step` takes the exponential) and
//! non-finite gradients, which make `Δ` non-finite — are flagged, left untouched, and redone
//! by `StepRule::step`, so that function stays the one definition of the rule. Without AVX,
//! or below 4 inputs, `full_steps::<true>` itself runs.
//!
//! The result is bit for bit that of `full_steps::<true>`: the same IEEE operations in the
//! same order per entry, with the same NaN behaviour of every comparison, clamp and `max`
//! (`tests::lanes_match_the_scalar_rule_bit_for_bit`, on random fields with refusals, large
//! `Δ`, zero entries and non-finite gradients). A change to `StepRule::step` must be
//! mirrored in [`avx::step_rows`]; that test catches a divergence.
//!
//! Hand-written intrinsics rather than code left to the auto-vectoriser: rows of `M` are
//! short (`n − k` entries), so a vectorised loop runs mostly in its scalar remainder, and
//! a chunk of fixed-size arrays was compiled with most of its values spilled to the stack
//! (about 57 instructions per entry against about 16 here).

use super::{Field, GradientTerms, LOG_ALPHA_MAX, LOG_ALPHA_MIN, MetricScratch, StepRule};

/// `|Δ|` below which `StepRule::step` uses the cubic Taylor series of `exp(Δ)`.
const TAYLOR_LIMIT: f64 = 0.05;

/// Entries per chunk: one AVX register of `f64`.
const LANES: usize = 4;

/// `full_steps::<true>`, each step applied to `M` at once (the gradients need `M` before
/// this step only through `buf.pen`, `buf.mdx`, `D` and the row's `‖m_k‖²`, all computed
/// before its entries change). The caller refreshes `D`.
pub(super) fn full_steps_meta(
    f: &mut Field,
    dx: &[f64],
    t: &GradientTerms,
    rule: &StepRule,
    buf: &mut MetricScratch,
) {
    let n = f.c.len();
    #[cfg(target_arch = "x86_64")]
    if n >= LANES && std::arch::is_x86_feature_detected!("avx") {
        let (m, d) = f.metric.m_and_d_mut();
        for l in 0..n {
            buf.d_ll[l] = d[l * n + l];
        }
        let rows = Rows { n, dx, mdx: &buf.mdx, pen: &buf.pen, d_ll: &buf.d_ll };
        // SAFETY: AVX is available (checked just above).
        #[allow(unsafe_code)]
        unsafe {
            avx::step_rows(&rows, t, rule, m, &mut f.alpha, &mut f.meta_h)
        };
        return;
    }
    super::full_steps::<true>(f, dx, t, rule, buf);
    let m = f.metric.m_mut();
    for k in 0..n {
        for l in k..n {
            m[k * n + l] -= buf.dq[k * n + l];
        }
    }
}

/// The read-only inputs of the row loop, row-major `n × n` or length `n` (`dx`, `mdx`,
/// `d_ll`).
struct Rows<'a> {
    n: usize,
    dx: &'a [f64],
    mdx: &'a [f64],
    pen: &'a [f64],
    d_ll: &'a [f64],
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
mod avx {
    use super::{LANES, LOG_ALPHA_MAX, LOG_ALPHA_MIN, Rows, TAYLOR_LIMIT};
    use crate::lwpr::metric::{GradientTerms, StepRule};
    use std::arch::x86_64::*;

    /// Loads `p[i..i + 4]`.
    macro_rules! load {
        ($p:expr, $i:expr) => {
            // SAFETY: every caller's `i + 4` is within the slice behind `p` (lengths
            // asserted on entry to `step_rows`); unaligned loads are allowed.
            unsafe { _mm256_loadu_pd($p.add($i)) }
        };
    }

    /// Stores 4 values to `p[i..i + 4]`.
    macro_rules! store {
        ($p:expr, $i:expr, $v:expr) => {
            // SAFETY: as for `load!`, and `p` comes from a `&mut` slice.
            unsafe { _mm256_storeu_pd($p.add($i), $v) }
        };
    }

    /// `ONE_LANE[i]`: the sign bit set in lane `i` only (a `blendv` / `movemask` mask).
    const ONE_LANE: [[f64; LANES]; LANES] = [
        [-0.0, 0.0, 0.0, 0.0],
        [0.0, -0.0, 0.0, 0.0],
        [0.0, 0.0, -0.0, 0.0],
        [0.0, 0.0, 0.0, -0.0],
    ];

    /// `FIRST_LANES[s]`: the sign bit set in lanes `0..s`.
    const FIRST_LANES: [[f64; LANES]; LANES] = [
        [0.0, 0.0, 0.0, 0.0],
        [-0.0, 0.0, 0.0, 0.0],
        [-0.0, -0.0, 0.0, 0.0],
        [-0.0, -0.0, -0.0, 0.0],
    ];

    /// `full_steps::<true>` with each step applied to `M`, for `n ≥ 4`: every row in
    /// chunks of 4 entries, lanes outside the row's entries (or already done) masked.
    ///
    /// # Safety
    /// The CPU must support AVX.
    #[target_feature(enable = "avx")]
    pub(super) unsafe fn step_rows(
        r: &Rows<'_>,
        t: &GradientTerms,
        rule: &StepRule,
        m: &mut [f64],
        alpha: &mut [f64],
        meta_h: &mut [f64],
    ) {
        let n = r.n;
        assert!(n >= LANES);
        assert!(r.dx.len() >= n && r.d_ll.len() >= n && r.mdx.len() >= n);
        assert!(r.pen.len() >= n * n && m.len() >= n * n);
        assert!(alpha.len() >= n * n && meta_h.len() >= n * n);
        // Every chunk below reads and writes `[k·n + l, k·n + l + 4)` and `[l, l + 4)` with
        // `k < n` and `l + 4 ≤ n`: within the lengths just asserted.
        let (dx_p, d_ll_p, pen_p) = (r.dx.as_ptr(), r.d_ll.as_ptr(), r.pen.as_ptr());
        let splat = _mm256_set1_pd;
        // Scalar sub-expressions of the gradient, computed as `full_steps` groups them.
        let ps4 = splat(t.pen_scale * 4.0);
        let dw2 = splat(t.dw_dq * 2.0);
        let (transient, dj_dw, d2j_dw2) = (splat(t.transient), splat(t.dj_dw), splat(t.d2j_dw2));
        let (dw_dq, d2w_dq2, pen_scale) = (splat(t.dw_dq), splat(t.d2w_dq2), splat(t.pen_scale));
        let neg_rate = splat(-rule.meta_rate);
        let (alpha_min, alpha_max) = (splat(LOG_ALPHA_MIN.exp()), splat(LOG_ALPHA_MAX.exp()));
        let (zero, one, two, four) = (splat(0.0), splat(1.0), splat(2.0), splat(4.0));
        let (half, six, taylor) = (splat(0.5), splat(6.0), splat(TAYLOR_LIMIT));
        let sign = splat(-0.0);
        let inf = splat(f64::INFINITY);
        let max_step = splat(rule.max_step);
        for k in 0..n {
            let row0 = k * n;
            let row_sq: f64 = m[row0 + k..row0 + n].iter().map(|v| v * v).sum();
            let (mdx_k, row_sq) = (splat(r.mdx[k]), splat(row_sq));
            // With `one_sided` no relative cap on the diagonal (see `full_steps`).
            let diag_limit =
                if rule.one_sided { rule.max_step } else { rule.diagonal_limit(m[row0 + k]) };
            // Chunks end at column `n` when the row's first one, reaching left of the
            // diagonal into entries no chunk of this row touches, starts at a column ≥ 0
            // (always for `n` a multiple of 4): no two chunks overlap, so no load waits for
            // the store of a partly overlapping chunk. Else chunks start at the diagonal
            // and the last one is the row's last 4 columns.
            let chunks = (n - k).div_ceil(LANES);
            let aligned = LANES * chunks <= n;
            let mut l0 = if aligned { n - LANES * chunks } else { k };
            let mut first = true;
            loop {
                // Lanes `0..skip` of this chunk are left as they are (below the diagonal or
                // done by the previous chunk).
                let (l, skip) = if aligned {
                    (l0, if first { k - l0 } else { 0 })
                } else if l0 + LANES <= n {
                    (l0, 0)
                } else {
                    (n - LANES, l0 + LANES - n)
                };
                let at = row0 + l;
                // The diagonal entry, in the row's first chunk, has its own limit.
                let limit = if first {
                    let lane = ONE_LANE[k - l].as_ptr();
                    _mm256_blendv_pd(max_step, splat(diag_limit), load!(lane, 0))
                } else {
                    max_step
                };
                let (m_p, alpha_p, h_p) = (m.as_mut_ptr(), alpha.as_mut_ptr(), meta_h.as_mut_ptr());
                let (dxl, mkl, pen) = (load!(dx_p, l), load!(m_p, at), load!(pen_p, at));
                let (d_ll, a0, h0) = (load!(d_ll_p, l), load!(alpha_p, at), load!(h_p, at));
                // The gradient and curvature of `full_steps::<true>`, term for term.
                let dq = _mm256_mul_pd(_mm256_mul_pd(two, dxl), mdx_k);
                let dw = _mm256_mul_pd(dw_dq, dq);
                let g = _mm256_mul_pd(
                    transient,
                    _mm256_add_pd(_mm256_mul_pd(dj_dw, dw), _mm256_mul_pd(ps4, pen)),
                );
                let d2w = _mm256_add_pd(
                    _mm256_mul_pd(_mm256_mul_pd(d2w_dq2, dq), dq),
                    _mm256_mul_pd(_mm256_mul_pd(dw2, dxl), dxl),
                );
                let pen2 = _mm256_mul_pd(
                    four,
                    _mm256_add_pd(_mm256_add_pd(d_ll, row_sq), _mm256_mul_pd(mkl, mkl)),
                );
                let g2 = _mm256_mul_pd(
                    transient,
                    _mm256_add_pd(
                        _mm256_add_pd(
                            _mm256_mul_pd(dj_dw, d2w),
                            _mm256_mul_pd(_mm256_mul_pd(d2j_dw2, dw), dw),
                        ),
                        _mm256_mul_pd(pen_scale, pen2),
                    ),
                );
                // `StepRule::step` with `h`: ln α ← ln α − θ g h by the Taylor factor.
                let delta = _mm256_mul_pd(_mm256_mul_pd(neg_rate, g), h0);
                let poly = _mm256_add_pd(half, _mm256_div_pd(delta, six));
                let poly = _mm256_add_pd(one, _mm256_mul_pd(delta, poly));
                let factor = _mm256_add_pd(one, _mm256_mul_pd(delta, poly));
                // `f64::clamp`: `if x < min { min }`, then `if x > max { max }` (NaN stays).
                let a = _mm256_mul_pd(a0, factor);
                let a = _mm256_blendv_pd(a, alpha_min, _mm256_cmp_pd::<_CMP_LT_OQ>(a, alpha_min));
                let a = _mm256_blendv_pd(a, alpha_max, _mm256_cmp_pd::<_CMP_GT_OQ>(a, alpha_max));
                let step = _mm256_mul_pd(a, g);
                let abs_step = _mm256_andnot_pd(sign, step);
                let refused = if rule.one_sided {
                    // `m == 0`: −|step|; else `step·signum(m)`, a sign flip, and NaN for a NaN
                    // `m` (never refused).
                    let flipped = _mm256_xor_pd(step, _mm256_and_pd(mkl, sign));
                    let at_zero = _mm256_cmp_pd::<_CMP_EQ_OQ>(mkl, zero);
                    let shrink = _mm256_blendv_pd(flipped, _mm256_or_pd(abs_step, sign), at_zero);
                    _mm256_and_pd(
                        _mm256_cmp_pd::<_CMP_GT_OQ>(shrink, limit),
                        _mm256_cmp_pd::<_CMP_ORD_Q>(mkl, mkl),
                    )
                } else {
                    _mm256_cmp_pd::<_CMP_GT_OQ>(abs_step, limit)
                };
                // decay = g2 finite ? (1 − α g2).max(0) : 0; `max` maps NaN to 0 as well.
                let x = _mm256_sub_pd(one, _mm256_mul_pd(a, g2));
                let x = _mm256_and_pd(x, _mm256_cmp_pd::<_CMP_GT_OQ>(x, zero));
                let finite = _mm256_cmp_pd::<_CMP_LT_OQ>(_mm256_andnot_pd(sign, g2), inf);
                let decay = _mm256_and_pd(x, finite);
                let new_alpha = _mm256_blendv_pd(a, _mm256_mul_pd(a, half), refused);
                let new_h =
                    _mm256_blendv_pd(_mm256_sub_pd(_mm256_mul_pd(h0, decay), step), h0, refused);
                let new_m = _mm256_sub_pd(mkl, _mm256_andnot_pd(refused, step));
                // Slow: !(|Δ| < 0.05), true for NaN; kept, like the skipped lanes.
                let slow = _mm256_cmp_pd::<_CMP_NLT_UQ>(_mm256_andnot_pd(sign, delta), taylor);
                let skipped = load!(FIRST_LANES[skip].as_ptr(), 0);
                let keep = _mm256_or_pd(slow, skipped);
                store!(m_p, at, _mm256_blendv_pd(new_m, mkl, keep));
                store!(alpha_p, at, _mm256_blendv_pd(new_alpha, a0, keep));
                store!(h_p, at, _mm256_blendv_pd(new_h, h0, keep));
                let redo = _mm256_movemask_pd(_mm256_andnot_pd(skipped, slow));
                if redo != 0 {
                    let (mut gs, mut g2s) = ([0.0; LANES], [0.0; LANES]);
                    store!(gs.as_mut_ptr(), 0, g);
                    store!(g2s.as_mut_ptr(), 0, g2);
                    for i in (0..LANES).filter(|i| redo & (1 << i) != 0) {
                        let (e, lim) =
                            (at + i, if l + i == k { diag_limit } else { rule.max_step });
                        let h = Some(&mut meta_h[e]);
                        m[e] -= rule.step(gs[i], g2s[i], lim, m[e], &mut alpha[e], h);
                    }
                }
                if l + LANES >= n {
                    break;
                }
                (l0, first) = (l0 + LANES, false);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::full_steps;
    use super::*;
    use crate::metric::Metric;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    /// `±10^e` with `e` uniform in `lo..hi`.
    fn log_uniform(rng: &mut Pcg64, lo: f64, hi: f64) -> f64 {
        let v = 10f64.powf(rng.random_range(lo..hi));
        if rng.random::<bool>() { v } else { -v }
    }

    /// With probability `p` one of `specials`, else `log_uniform(lo, hi)`.
    fn special_or(rng: &mut Pcg64, p: f64, specials: &[f64], lo: f64, hi: f64) -> f64 {
        if rng.random::<f64>() < p {
            specials[rng.random_range(0..specials.len())]
        } else {
            log_uniform(rng, lo, hi)
        }
    }

    fn random_field(rng: &mut Pcg64, n: usize) -> Field {
        let metric = Metric::scaled_identity(n, 1.0, false).unwrap();
        let mut f = Field::new(&vec![0.0; n], metric, 2, 250.0, true, 0.999, 1e-10);
        let m = f.metric.m_mut();
        for k in 0..n {
            for l in k..n {
                m[k * n + l] = special_or(rng, 0.1, &[0.0, -0.0], -3.0, 1.0);
            }
        }
        f.metric.refresh_d();
        for k in 0..n {
            for l in k..n {
                f.alpha[k * n + l] = log_uniform(rng, -4.0, 4.0).abs();
                f.meta_h[k * n + l] = special_or(rng, 0.1, &[0.0], -8.0, 1.0);
            }
        }
        f
    }

    fn random_terms(rng: &mut Pcg64) -> GradientTerms {
        let specials = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
        GradientTerms {
            transient: rng.random_range(0.0..1.0),
            dj_dw: special_or(rng, 0.03, &specials, -6.0, 2.0),
            d2j_dw2: special_or(rng, 0.03, &specials, -6.0, 2.0),
            dw_dq: -rng.random_range(0.0..1.0),
            d2w_dq2: rng.random_range(0.0..1.0),
            pen_scale: if rng.random::<bool>() { 0.0 } else { log_uniform(rng, -8.0, -2.0).abs() },
        }
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn lanes_match_the_scalar_rule_bit_for_bit() {
        let mut rng = Pcg64::seed_from_u64(7);
        let (mut untouched, mut refused, mut refused_large, mut taken, mut taken_large) =
            (0usize, 0, 0, 0, 0);
        for trial in 0..3000 {
            let n = [1, 2, 3, 4, 5, 7, 8, 9, 13, 20][trial % 10];
            let f0 = random_field(&mut rng, n);
            let dx: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let t = random_terms(&mut rng);
            let rule = StepRule {
                meta: true,
                meta_rate: [0.0, 1.0, 250.0, 1e4][rng.random_range(0..4)],
                max_step: log_uniform(&mut rng, -4.0, 0.0).abs(),
                one_sided: rng.random::<bool>(),
            };
            let mut buf = MetricScratch::new(n, n * n);
            f0.metric.m_times(&dx, &mut buf.mdx);
            if t.pen_scale != 0.0 {
                f0.metric.md_upper(&mut buf.pen);
            }
            let mut buf_ref = buf.clone();
            let (mut fast, mut reference) = (f0.clone(), f0.clone());
            full_steps_meta(&mut fast, &dx, &t, &rule, &mut buf);
            full_steps::<true>(&mut reference, &dx, &t, &rule, &mut buf_ref);
            // The reference leaves the steps to its caller.
            let m_ref = reference.metric.m_mut();
            for k in 0..n {
                for l in k..n {
                    m_ref[k * n + l] -= buf_ref.dq[k * n + l];
                }
            }
            assert_eq!(bits(fast.metric.m()), bits(reference.metric.m()), "M, trial {trial}");
            assert_eq!(bits(&fast.alpha), bits(&reference.alpha), "alpha, trial {trial}");
            assert_eq!(bits(&fast.meta_h), bits(&reference.meta_h), "h, trial {trial}");
            // The cases covered, told apart by the reference's results: a refused step
            // halves α and keeps h; a non-finite gradient changes nothing; outside the
            // Taylor range the factor exp(Δ) leaves [0.95, 1.052].
            for k in 0..n {
                for l in k..n {
                    let e = k * n + l;
                    let (a0, a1) = (f0.alpha[e], reference.alpha[e]);
                    let same_h = f0.meta_h[e].to_bits() == reference.meta_h[e].to_bits();
                    let step = buf_ref.dq[e];
                    if step == 0.0 && same_h && a0 == a1 {
                        untouched += 1;
                        continue;
                    }
                    let is_refused = step == 0.0 && same_h;
                    let ratio = if is_refused { 2.0 * a1 / a0 } else { a1 / a0 };
                    let large = !(0.95..=1.052).contains(&ratio);
                    match (is_refused, large) {
                        (true, false) => refused += 1,
                        (true, true) => refused_large += 1,
                        (false, false) => taken += 1,
                        (false, true) => taken_large += 1,
                    }
                }
            }
        }
        let counts = [untouched, refused, refused_large, taken, taken_large];
        assert!(
            counts.iter().all(|&c| c > 500),
            "untouched, refused (small, large Δ), taken (small, large Δ): {counts:?}"
        );
    }
}
