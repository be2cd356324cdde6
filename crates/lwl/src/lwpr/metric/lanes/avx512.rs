//! The AVX-512 kernel of `lanes`: 8 entries of a row of `M` per register, the blends and
//! lane selections on mask registers. The same operations, term for term, as the AVX
//! kernel (`avx.rs`).

#![allow(unsafe_code)]
// The AVX-512 intrinsics are stable since Rust 1.89, the workspace's `rust-version`.

use super::{LOG_ALPHA_MAX, LOG_ALPHA_MIN, Rows, TAYLOR_LIMIT, redo_slow, row_terms, windows};
use crate::lwpr::metric::{GradientTerms, StepRule};
use std::arch::x86_64::*;

/// Entries per chunk: one AVX-512 register of `f64`.
pub(super) const LANES: usize = 8;

/// Loads `p[i..i + 8]`.
macro_rules! load {
    ($p:expr, $i:expr) => {
        // SAFETY: every caller's `i + 8` is within the slice behind `p` (lengths checked on
        // entry to `step_rows`); unaligned loads are allowed.
        unsafe { _mm512_loadu_pd($p.add($i)) }
    };
}

/// Stores 8 values to `p[i..i + 8]`.
macro_rules! store {
    ($p:expr, $i:expr, $v:expr) => {
        // SAFETY: as for `load!`, and `p` comes from a `&mut` slice.
        unsafe { _mm512_storeu_pd($p.add($i), $v) }
    };
}

/// The bitwise `op` (`_mm512_{and,or,xor}_si512`) of two `f64` vectors.
macro_rules! bits {
    ($op:ident, $a:expr, $b:expr) => {
        _mm512_castsi512_pd($op(_mm512_castpd_si512($a), _mm512_castpd_si512($b)))
    };
}

/// `full_steps::<true>` with each step applied to `M`, for `n ≥ 8`: every row in
/// chunks of 8 entries, lanes outside the row's entries (or already done) masked.
///
/// # Safety
/// The CPU must support AVX-512F.
#[target_feature(enable = "avx512f")]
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
    // Every chunk below reads and writes `[k·n + l, k·n + l + 8)` and `[l, l + 8)` with
    // `k < n` and `l + 8 ≤ n`: within the lengths just checked.
    let (dx_p, d_ll_p, pen_p) = (r.dx.as_ptr(), r.d_ll.as_ptr(), r.pen.as_ptr());
    let splat = _mm512_set1_pd;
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
            let at = row0 + w.l;
            // The diagonal entry, in the row's first chunk, has its own limit.
            let limit = if w.first {
                _mm512_mask_blend_pd(1 << (k - w.l), max_step, splat(diag_limit))
            } else {
                max_step
            };
            let (m_p, alpha_p, h_p) = (m.as_mut_ptr(), alpha.as_mut_ptr(), meta_h.as_mut_ptr());
            let (dxl, mkl, pen) = (load!(dx_p, w.l), load!(m_p, at), load!(pen_p, at));
            let (d_ll, a0, h0) = (load!(d_ll_p, w.l), load!(alpha_p, at), load!(h_p, at));
            // The gradient and curvature of `full_steps::<true>`, term for term.
            let dq = _mm512_mul_pd(_mm512_mul_pd(two, dxl), mdx_k);
            let dw = _mm512_mul_pd(dw_dq, dq);
            let g = _mm512_mul_pd(
                transient,
                _mm512_add_pd(_mm512_mul_pd(dj_dw, dw), _mm512_mul_pd(ps4, pen)),
            );
            let d2w = _mm512_add_pd(
                _mm512_mul_pd(_mm512_mul_pd(d2w_dq2, dq), dq),
                _mm512_mul_pd(_mm512_mul_pd(dw2, dxl), dxl),
            );
            let pen2 = _mm512_mul_pd(
                four,
                _mm512_add_pd(_mm512_add_pd(d_ll, row_sq), _mm512_mul_pd(mkl, mkl)),
            );
            let g2 = _mm512_mul_pd(
                transient,
                _mm512_add_pd(
                    _mm512_add_pd(
                        _mm512_mul_pd(dj_dw, d2w),
                        _mm512_mul_pd(_mm512_mul_pd(d2j_dw2, dw), dw),
                    ),
                    _mm512_mul_pd(pen_scale, pen2),
                ),
            );
            // `StepRule::step` with `h`: ln α ← ln α − θ g h by the Taylor factor.
            let delta = _mm512_mul_pd(_mm512_mul_pd(neg_rate, g), h0);
            let poly = _mm512_add_pd(half, _mm512_div_pd(delta, six));
            let poly = _mm512_add_pd(one, _mm512_mul_pd(delta, poly));
            let factor = _mm512_add_pd(one, _mm512_mul_pd(delta, poly));
            // `f64::clamp`: `if x < min { min }`, then `if x > max { max }` (NaN stays).
            let a = _mm512_mul_pd(a0, factor);
            let a =
                _mm512_mask_blend_pd(_mm512_cmp_pd_mask::<_CMP_LT_OQ>(a, alpha_min), a, alpha_min);
            let a =
                _mm512_mask_blend_pd(_mm512_cmp_pd_mask::<_CMP_GT_OQ>(a, alpha_max), a, alpha_max);
            let step = _mm512_mul_pd(a, g);
            let abs_step = _mm512_abs_pd(step);
            // `m == 0`: −|step|; else `step·signum(m)`, a sign flip, and NaN for a NaN `m`
            // (never refused). Refused: shrinking |m| beyond `limit` or growing it beyond
            // `StepRule::growth_limit` (`max(rate·|m|, max_step)`, ∞ when unbounded).
            let flipped = bits!(_mm512_xor_si512, step, bits!(_mm512_and_si512, mkl, sign));
            let at_zero = _mm512_cmp_pd_mask::<_CMP_EQ_OQ>(mkl, zero);
            let neg_abs = bits!(_mm512_or_si512, abs_step, sign);
            let shrink = _mm512_mask_blend_pd(at_zero, flipped, neg_abs);
            let growth = if rule.symmetric {
                limit
            } else if unbounded {
                inf
            } else {
                _mm512_max_pd(_mm512_mul_pd(growth_rate, _mm512_abs_pd(mkl)), max_step)
            };
            let grown = bits!(_mm512_xor_si512, shrink, sign);
            let refused = (_mm512_cmp_pd_mask::<_CMP_GT_OQ>(shrink, limit)
                | _mm512_cmp_pd_mask::<_CMP_GT_OQ>(grown, growth))
                & _mm512_cmp_pd_mask::<_CMP_ORD_Q>(mkl, mkl);
            // decay = g2 finite ? (1 − α g2).max(0) : 0; `max` maps NaN to 0 as well.
            let x = _mm512_sub_pd(one, _mm512_mul_pd(a, g2));
            let positive = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(x, zero);
            let finite = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(_mm512_abs_pd(g2), inf);
            let decay = _mm512_maskz_mov_pd(positive & finite, x);
            let new_alpha = _mm512_mask_blend_pd(refused, a, _mm512_mul_pd(a, half));
            let new_h =
                _mm512_mask_blend_pd(refused, _mm512_sub_pd(_mm512_mul_pd(h0, decay), step), h0);
            let new_m = _mm512_sub_pd(mkl, _mm512_maskz_mov_pd(!refused, step));
            // Slow: !(|Δ| < 0.05), true for NaN; kept, like the skipped lanes.
            let slow = _mm512_cmp_pd_mask::<_CMP_NLT_UQ>(_mm512_abs_pd(delta), taylor);
            let skipped = ((1u32 << w.skip) - 1) as __mmask8;
            let keep = slow | skipped;
            store!(m_p, at, _mm512_mask_blend_pd(keep, new_m, mkl));
            store!(alpha_p, at, _mm512_mask_blend_pd(keep, new_alpha, a0));
            store!(h_p, at, _mm512_mask_blend_pd(keep, new_h, h0));
            let redo = slow & !skipped;
            if redo != 0 {
                let (mut gs, mut g2s) = ([0.0; LANES], [0.0; LANES]);
                store!(gs.as_mut_ptr(), 0, g);
                store!(g2s.as_mut_ptr(), 0, g2);
                let chunk = (k, n, w, diag_limit);
                redo_slow(rule, chunk, &gs, &g2s, u32::from(redo), m, alpha, meta_h);
            }
        }
    }
}
