//! The AVX kernel of `lanes`: 4 entries of a row of `M` per register.

#![allow(unsafe_code)]

use super::{
    LOG_ALPHA_MAX, LOG_ALPHA_MIN, Rows, TAYLOR_LIMIT, Window, redo_slow, row_terms, windows,
};
use crate::lwpr::metric::{GradientTerms, StepRule};
use std::arch::x86_64::*;

/// Entries per chunk: one AVX register of `f64`.
pub(super) const LANES: usize = 4;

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
const ONE_LANE: [[f64; LANES]; LANES] =
    [[-0.0, 0.0, 0.0, 0.0], [0.0, -0.0, 0.0, 0.0], [0.0, 0.0, -0.0, 0.0], [0.0, 0.0, 0.0, -0.0]];

/// `FIRST_LANES[s]`: the sign bit set in lanes `0..s`.
const FIRST_LANES: [[f64; LANES]; LANES] =
    [[0.0, 0.0, 0.0, 0.0], [-0.0, 0.0, 0.0, 0.0], [-0.0, -0.0, 0.0, 0.0], [-0.0, -0.0, -0.0, 0.0]];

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
    r.check(m, alpha, meta_h, LANES);
    // Every chunk below reads and writes `[k·n + l, k·n + l + 4)` and `[l, l + 4)` with
    // `k < n` and `l + 4 ≤ n`: within the lengths just checked.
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
    let (unbounded, growth_rate) = (rule.max_growth == f64::INFINITY, splat(rule.max_growth));
    for k in 0..n {
        let row0 = k * n;
        let (row_sq, diag_limit) = row_terms(m, n, k, rule);
        let (mdx_k, row_sq) = (splat(r.mdx[k]), splat(row_sq));
        for w in windows(n, k, LANES) {
            let Window { l, skip, first } = w;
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
            // `m == 0`: −|step|; else `step·signum(m)`, a sign flip, and NaN for a NaN `m`
            // (never refused). Refused: shrinking |m| beyond `limit` or growing it beyond
            // `StepRule::growth_limit` (`max(rate·|m|, max_step)`, ∞ when unbounded).
            let flipped = _mm256_xor_pd(step, _mm256_and_pd(mkl, sign));
            let at_zero = _mm256_cmp_pd::<_CMP_EQ_OQ>(mkl, zero);
            let shrink = _mm256_blendv_pd(flipped, _mm256_or_pd(abs_step, sign), at_zero);
            let growth = if rule.symmetric {
                limit
            } else if unbounded {
                inf
            } else {
                _mm256_max_pd(_mm256_mul_pd(growth_rate, _mm256_andnot_pd(sign, mkl)), max_step)
            };
            let too_far = _mm256_or_pd(
                _mm256_cmp_pd::<_CMP_GT_OQ>(shrink, limit),
                _mm256_cmp_pd::<_CMP_GT_OQ>(_mm256_xor_pd(shrink, sign), growth),
            );
            let refused = _mm256_and_pd(too_far, _mm256_cmp_pd::<_CMP_ORD_Q>(mkl, mkl));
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
                let chunk = (k, n, w, diag_limit);
                redo_slow(rule, chunk, &gs, &g2s, redo as u32, m, alpha, meta_h);
            }
        }
    }
}
