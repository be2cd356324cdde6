//! The AVX kernel of `lanes`: 4 entries of a row of `M` per register.

#![allow(unsafe_code)]

use super::{
    LOG_ALPHA_MAX, LOG_ALPHA_MIN, Rows, TAYLOR_LIMIT, Window, diagonal_limit, redo_slow, row_scalar,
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
/// chunks of 4 entries, lanes outside the row's entries (or already done) masked. `M dx`
/// and the rows' `‖m_k‖²` are computed here, four rows at a time ([`row_block`]); `r.mdx`
/// is not read.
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
    let (dx2_p, dxx_p) = (r.dx2.as_ptr(), r.dxx.as_ptr());
    let (d_ll_p, pen_p) = (r.d_ll.as_ptr(), r.pen.as_ptr());
    let splat = _mm256_set1_pd;
    // Scalar sub-expressions of the gradient, computed as `full_steps` groups them.
    let ps4 = splat(t.pen_scale * 4.0);
    let (transient, dj_dw, d2j_dw2) = (splat(t.transient), splat(t.dj_dw), splat(t.d2j_dw2));
    let (dw_dq, d2w_dq2, pen_scale) = (splat(t.dw_dq), splat(t.d2w_dq2), splat(t.pen_scale));
    let neg_rate = splat(-rule.meta_rate);
    let (alpha_min, alpha_max) = (splat(LOG_ALPHA_MIN.exp()), splat(LOG_ALPHA_MAX.exp()));
    let (zero, one, four) = (splat(0.0), splat(1.0), splat(4.0));
    let (half, six, taylor) = (splat(0.5), splat(6.0), splat(TAYLOR_LIMIT));
    let sign = splat(-0.0);
    let inf = splat(f64::INFINITY);
    let max_step = splat(rule.max_step);
    let (unbounded, growth_rate) = (rule.max_growth == f64::INFINITY, splat(rule.max_growth));
    // `(M dx)_k` and `‖m_k‖²` of the rows `k..k + 4` of the current block, from `M` before
    // their steps (rows are stepped in order, each changing only itself).
    let (mut block_mdx, mut block_sq) = ([0.0; LANES], [0.0; LANES]);
    for k in 0..n {
        let row0 = k * n;
        if k % LANES == 0 {
            if k + LANES <= n {
                // SAFETY: AVX is enabled here; rows k..k + 4 ≤ n and the lengths checked.
                let (v, sq) = unsafe { row_block(m, r.dx, n, k) };
                store!(block_mdx.as_mut_ptr(), 0, v);
                store!(block_sq.as_mut_ptr(), 0, sq);
            } else {
                for i in k..n {
                    (block_mdx[i - k], block_sq[i - k]) = row_scalar(m, r.dx, n, i);
                }
            }
        }
        let diag_limit = diagonal_limit(m, n, k, rule);
        let (mdx_k, row_sq) = (splat(block_mdx[k % LANES]), splat(block_sq[k % LANES]));
        // One chunk of the row, `$w` (a `Window`); the middle chunks' constant `skip = 0`
        // and `first = false` fold their masks away.
        macro_rules! chunk {
            ($w:expr) => {{
                let w: Window = $w;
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
                let (mkl, pen) = (load!(m_p, at), load!(pen_p, at));
                let (d_ll, a0, h0) = (load!(d_ll_p, l), load!(alpha_p, at), load!(h_p, at));
                // The gradient and curvature of `full_steps::<true>`, term for term.
                let dq = _mm256_mul_pd(load!(dx2_p, l), mdx_k);
                let dw = _mm256_mul_pd(dw_dq, dq);
                let g = _mm256_mul_pd(
                    transient,
                    _mm256_add_pd(_mm256_mul_pd(dj_dw, dw), _mm256_mul_pd(ps4, pen)),
                );
                let d2w =
                    _mm256_add_pd(_mm256_mul_pd(_mm256_mul_pd(d2w_dq2, dq), dq), load!(dxx_p, l));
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
            }};
        }
        // The chunks of `windows(n, k, LANES)`: the first (with the diagonal), the full
        // ones, and the last one when it overlaps its predecessor.
        let chunks = (n - k).div_ceil(LANES);
        let start = if LANES * chunks <= n { n - LANES * chunks } else { k };
        chunk!(Window { l: start, skip: k - start, first: true });
        let mut l = start + LANES;
        while l + LANES <= n {
            chunk!(Window { l, skip: 0, first: false });
            l += LANES;
        }
        if l < n {
            chunk!(Window { l: n - LANES, skip: l + LANES - n, first: false });
        }
    }
}

/// `[(M dx)_(k+i)]` and `[‖m_(k+i)‖²]` (row `k + i` of `M` from its diagonal) for `i` in
/// `0..4`, one lane per row (`k + 4 ≤ n`): the rows are read in 4 × 4 tiles, transposed in
/// registers, so that each step adds one column's terms to all four rows. Each lane adds its
/// row's terms in ascending column order, as `Metric::m_times` (`row_dot`) and the scalar
/// `‖m_k‖²` ([`row_scalar`]) do, so the bits are theirs: the lanes of columns left of a
/// row's diagonal add `+0` (masked) to a sum that is still `+0`, which leaves it as it is
/// (`tests::row_blocks_equal_the_row_sums_bit_for_bit`).
///
/// # Safety
/// The CPU must support AVX.
#[target_feature(enable = "avx")]
#[inline]
pub(super) unsafe fn row_block(m: &[f64], dx: &[f64], n: usize, k: usize) -> (__m256d, __m256d) {
    assert!(k + LANES <= n && m.len() >= n * n && dx.len() >= n);
    let (p, x_p) = (m.as_ptr(), dx.as_ptr());
    let (mut mdx, mut sq) = (_mm256_setzero_pd(), _mm256_setzero_pd());
    // Adds the columns `jj..jj + 4` of the four rows, column `jj + t`'s terms masked by
    // `keep[t]`. A masked `+0` leaves the sums as they are: they start at `+0` and a sum of
    // finite or infinite terms rounded to nearest is never `−0` unless both addends are.
    macro_rules! tile {
        ($jj:expr, $keep:expr) => {{
            let (jj, keep): (usize, Option<[__m256d; LANES]>) = ($jj, $keep);
            // SAFETY: rows `k..k + 4` and columns `jj..jj + 4` lie below `n` (asserted here and
            // by the callers' `jj + 4 ≤ n`), so every 4-entry load is within `m[..n·n]` and
            // every `dx[jj + t]` within `dx[..n]`.
            let cols = unsafe { crate::tri::load_tile_transposed(p, n, k, jj) };
            for t in 0..LANES {
                // SAFETY: see above.
                let x = unsafe { _mm256_broadcast_sd(&*x_p.add(jj + t)) };
                let (mut prod, mut square) =
                    (_mm256_mul_pd(cols[t], x), _mm256_mul_pd(cols[t], cols[t]));
                if let Some(keep) = keep {
                    prod = _mm256_and_pd(prod, keep[t]);
                    square = _mm256_and_pd(square, keep[t]);
                }
                mdx = _mm256_add_pd(mdx, prod);
                sq = _mm256_add_pd(sq, square);
            }
        }};
    }
    // Lane `i` holds row `k + i`, whose entries start at column `k + i`.
    let ones = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
    let [r0, r1, r2] = ROW_LANES;
    // SAFETY: 4-entry arrays.
    let rows = unsafe {
        [_mm256_loadu_pd(r0.as_ptr()), _mm256_loadu_pd(r1.as_ptr()), _mm256_loadu_pd(r2.as_ptr())]
    };
    tile!(k, Some([rows[0], rows[1], rows[2], ones]));
    let mut j = k + LANES;
    while j + LANES <= n {
        tile!(j, None);
        j += LANES;
    }
    if j < n {
        // The row's last columns, `j..n`: the tile ending at column `n`, its columns left
        // of `j` (already added) masked.
        let jj = n - LANES;
        let zero = _mm256_setzero_pd();
        let column = [0, 1, 2, 3].map(|t| if jj + t >= j { ones } else { zero });
        tile!(jj, Some(column));
    }
    (mdx, sq)
}

/// `ROW_LANES[t]`: all bits set in the lanes `0..=t` (the rows of a block whose entries
/// have begun at column `k + t`).
const ROW_LANES: [[f64; LANES]; LANES - 1] = {
    let all = f64::from_bits(u64::MAX);
    [[all, 0.0, 0.0, 0.0], [all, all, 0.0, 0.0], [all, all, all, 0.0]]
};

/// [`row_block`]'s lanes as arrays (for the tests).
///
/// # Safety
/// The CPU must support AVX.
#[cfg(test)]
#[target_feature(enable = "avx")]
pub(super) unsafe fn row_block_values(
    m: &[f64],
    dx: &[f64],
    n: usize,
    k: usize,
) -> ([f64; LANES], [f64; LANES]) {
    let (mut v, mut sq) = ([0.0; LANES], [0.0; LANES]);
    // SAFETY: AVX is enabled here (the caller's contract).
    let (a, b) = unsafe { row_block(m, dx, n, k) };
    store!(v.as_mut_ptr(), 0, a);
    store!(sq.as_mut_ptr(), 0, b);
    (v, sq)
}
