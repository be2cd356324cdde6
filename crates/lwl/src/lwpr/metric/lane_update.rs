//! The whole update of up to [`BATCH`] active fields at once, one field per vector lane:
//! the regression of Humanoids Table 2 ([`Field::update_regression_in`]), the
//! leave-one-out statistics and the diagonal metric step of Table 3
//! ([`Field::update_metric_in`]) and the annealing of λ, for the common configuration —
//! diagonal metrics, the reference rules, no IDBD, no direction terms, 1-4 inputs, every
//! field of a batch with the same number of projections (at most `n`).
//!
//! The fields' updates for one sample touch only their own state, so they can run side by
//! side; the bookkeeping that crosses fields (blend, best activations, screening copies)
//! stays with the caller, in field order. Each lane runs the operations of the per-field
//! code in the same order (Rust never fuses a multiply and an add on its own: both sides
//! fuse the same pairs, the per-field code with `f64::mul_add`, here with `fmadd`/`fnmadd`;
//! the vector division and square root are the exact IEEE ones), with both sides of every
//! branch computed and one kept, so the lanes give the per-field code's bits
//! (`lane_batches_learn_the_per_field_bits` in `output.rs`). A change to those functions
//! must be mirrored here; that test catches a divergence.
//!
//! The lane state is arrays of `[f64; BATCH]` (one per scalar, one per vector entry), moved
//! between the fields and the lanes as whole vectors (`tiles.rs`) and read and written by
//! the kernel, written on AVX registers, only as whole vectors at constant offsets: the
//! compiler then holds it in registers (and its spill slots) from the gather to the scatter.
//! Written as loops over the lanes instead, left for the compiler to vectorise, each phase
//! stored its results to the lane arrays and the next reloaded them (5 % more instructions
//! and 3-6 % more time per cross2d update).

#![allow(unsafe_code)]

#[cfg(target_arch = "x86_64")]
mod tiles;

use super::super::field::Field;
#[cfg(test)]
use super::super::field::Projection;
use super::super::params::LwprParams;
use super::Steps;

/// Fields per batch (one per lane of a 256-bit register).
pub(crate) const BATCH: usize = 4;

type L = [f64; BATCH];

const Z: L = [0.0; BATCH];

/// Whether the batched update applies to every field of an output with `n` inputs under
/// `p` (besides that, each field must have a diagonal metric and 1 to `n` projections).
pub(crate) fn applies(p: &LwprParams, n: usize) -> bool {
    (1..=4).contains(&n)
        && p.diag_only
        && p.update_d
        && !p.meta
        && !p.direction_terms
        && Steps::of(p) == Steps::Reference
        && avx_available()
}

/// Whether this CPU runs the kernel: it needs AVX and FMA (tests can force the per-field
/// code).
fn avx_available() -> bool {
    #[cfg(test)]
    if tests::PER_FIELD_ONLY.get() {
        return false;
    }
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// Up to [`BATCH`] active fields of one sample: their indices, squared distances and
/// activations, and their (common) number of projections. Emptied by setting `len` to 0:
/// entries from `len` on are left from earlier batches (the kernel computes its padding
/// lanes on lane 0's field and discards them, whatever their weight).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Batch {
    pub(crate) k: [usize; BATCH],
    pub(crate) q: L,
    pub(crate) w: L,
    pub(crate) len: usize,
    pub(crate) r: usize,
}

impl Batch {
    /// Whether a field with `r` projections can join (the count of those already in).
    #[inline(always)]
    pub(crate) fn fits(&self, r: usize) -> bool {
        self.len == 0 || self.r == r
    }

    #[inline(always)]
    pub(crate) fn push(&mut self, k: usize, q: f64, w: f64, r: usize) {
        debug_assert!(self.len < BATCH, "a full batch is flushed before the next push");
        // The remainder is `len` itself and spares the three bounds checks.
        let l = self.len % BATCH;
        (self.k[l], self.q[l], self.w[l], self.r) = (k, q, w, r);
        self.len += 1;
    }
}

/// Largest input dimension (and number of projections) of a batch.
const MAX_N: usize = 4;

/// What a projection's leave-one-out statistics become: the new values, or the gathered
/// ones where the lane skips the statistics. Kept apart from the gathered values: a select
/// stored back over one of its own operands compiles to a masked store, which
/// first-generation Zen runs several times slower than a plain one (measured on this
/// project's machine); stored elsewhere it is a blend and a plain store.
#[derive(Clone, Copy)]
struct LooLanes {
    stat_w: L,
    e: L,
    h: L,
    r: L,
}

impl LooLanes {
    const ZERO: Self = LooLanes { stat_w: Z, e: Z, h: Z, r: Z };
}

/// One projection's state, lane by lane (the first `n` entries of each vector used).
#[derive(Clone, Copy)]
struct ProjLanes {
    u: [L; MAX_N],
    sz: [L; MAX_N],
    p: [L; MAX_N],
    u_norm: L,
    ss: L,
    sr: L,
    beta: L,
    sse: L,
    w_sum: L,
    n_data: L,
    stat_w: L,
    e: L,
    h: L,
    r: L,
    /// The statistics after the update (the scatter stores these, not `stat_w` to `r`).
    next: LooLanes,
}

impl ProjLanes {
    const ZERO: Self = ProjLanes {
        u: [Z; MAX_N],
        sz: [Z; MAX_N],
        p: [Z; MAX_N],
        u_norm: Z,
        ss: Z,
        sr: Z,
        beta: Z,
        sse: Z,
        w_sum: Z,
        n_data: Z,
        stat_w: Z,
        e: Z,
        h: Z,
        r: Z,
        next: LooLanes::ZERO,
    };

    #[cfg(test)]
    fn load<const N: usize>(&mut self, l: usize, pj: &Projection) {
        // `u_norm`, `p` and `β` are not read: the update recomputes them before any use.
        let (u, sz) = (&pj.u[..N], &pj.sz[..N]);
        for i in 0..N {
            (self.u[i][l], self.sz[i][l]) = (u[i], sz[i]);
        }
        self.ss[l] = pj.ss;
        self.sr[l] = pj.sr;
        self.sse[l] = pj.sse;
        self.w_sum[l] = pj.w_sum;
        self.n_data[l] = pj.n_data;
        self.stat_w[l] = pj.stat_w;
        self.e[l] = pj.e;
        self.h[l] = pj.h;
        self.r[l] = pj.r;
    }

    #[cfg(test)]
    fn store<const N: usize>(&self, l: usize, pj: &mut Projection) {
        let (u, sz, p) = (&mut pj.u[..N], &mut pj.sz[..N], &mut pj.p[..N]);
        for i in 0..N {
            (u[i], sz[i], p[i]) = (self.u[i][l], self.sz[i][l], self.p[i][l]);
        }
        pj.u_norm = self.u_norm[l];
        pj.ss = self.ss[l];
        pj.sr = self.sr[l];
        pj.beta = self.beta[l];
        pj.sse = self.sse[l];
        pj.w_sum = self.w_sum[l];
        pj.n_data = self.n_data[l];
        pj.stat_w = self.next.stat_w[l];
        pj.e = self.next.e[l];
        pj.h = self.next.h[l];
        pj.r = self.next.r[l];
    }
}

/// A field's state, lane by lane (the first `n` entries of each vector and the first `r`
/// projections used); padding lanes hold lane 0's field. A local of [`update_avx`], so that
/// the compiler knows that the fields' raw addresses do not reach it (as a heap block kept
/// between updates it cost 4 % more time per cross2d update) and drops what the batch does
/// not use.
pub(crate) struct FieldLanes {
    c: [L; MAX_N],
    x0: [L; MAX_N],
    m: [L; MAX_N],
    d: [L; MAX_N],
    alpha: [L; MAX_N],
    /// `alpha` after the step (as [`LooLanes`]: the step may keep a lane's rate).
    next_alpha: [L; MAX_N],
    lambda: L,
    w_sum: L,
    n_data: L,
    beta0: L,
    sum_e2: L,
    sum_e_cv2: L,
    /// `sum_e2` and `sum_e_cv2` after the update (as [`LooLanes`]).
    next_sum_e2: L,
    next_sum_e_cv2: L,
    proj: [ProjLanes; MAX_N],
}

impl FieldLanes {
    const ZERO: Self = FieldLanes {
        c: [Z; MAX_N],
        x0: [Z; MAX_N],
        m: [Z; MAX_N],
        d: [Z; MAX_N],
        alpha: [Z; MAX_N],
        next_alpha: [Z; MAX_N],
        lambda: Z,
        w_sum: Z,
        n_data: Z,
        beta0: Z,
        sum_e2: Z,
        sum_e_cv2: Z,
        next_sum_e2: Z,
        next_sum_e_cv2: Z,
        proj: [ProjLanes::ZERO; MAX_N],
    };

    /// Lane `l` from `f`, value by value (the oracle of `tiles.rs`).
    #[cfg(test)]
    fn load<const N: usize, const R: usize>(&mut self, l: usize, f: &Field) {
        let (c, x0, alpha) = (&f.c[..N], &f.x0[..N], &f.alpha[..N]);
        let (m, d) = (&f.metric.m()[..N], &f.metric.d()[..N]);
        for i in 0..N {
            (self.c[i][l], self.x0[i][l]) = (c[i], x0[i]);
            (self.m[i][l], self.d[i][l], self.alpha[i][l]) = (m[i], d[i], alpha[i]);
        }
        self.lambda[l] = f.lambda;
        self.w_sum[l] = f.w_sum;
        self.n_data[l] = f.n_data;
        self.beta0[l] = f.beta0;
        self.sum_e2[l] = f.sum_e2;
        self.sum_e_cv2[l] = f.sum_e_cv2;
        for (pl, pj) in self.proj.iter_mut().zip(&f.proj[..R]) {
            pl.load::<N>(l, pj);
        }
    }

    /// Lane `l` to `f`, value by value (the oracle of `tiles.rs`).
    #[cfg(test)]
    fn store<const N: usize, const R: usize>(&self, l: usize, f: &mut Field) {
        let x0 = &mut f.x0[..N];
        for i in 0..N {
            x0[i] = self.x0[i][l];
        }
        let (m, d) = f.metric.diagonal_mut();
        let (m, d, alpha) = (&mut m[..N], &mut d[..N], &mut f.alpha[..N]);
        for i in 0..N {
            (m[i], d[i], alpha[i]) = (self.m[i][l], self.d[i][l], self.next_alpha[i][l]);
        }
        f.lambda = self.lambda[l];
        f.w_sum = self.w_sum[l];
        f.n_data = self.n_data[l];
        f.beta0 = self.beta0[l];
        f.sum_e2 = self.next_sum_e2[l];
        f.sum_e_cv2 = self.next_sum_e_cv2[l];
        f.trustworthy = self.n_data[l] > 2.0 * N as f64;
        for (pl, pj) in self.proj.iter().zip(&mut f.proj[..R]) {
            pl.store::<N>(l, pj);
        }
    }
}

/// Updates the fields of `b` (diagonal metrics, `b.r` projections each, `n` inputs) with
/// sample `(x, y)` as [`Field::update_regression_in`], [`Field::update_metric_in`] and
/// [`Field::anneal_lambda`] would one after the other, and writes to `fit` per lane the
/// prediction `y − res` of the updated field with the projections it predicts with; false
/// (nothing changed) without AVX and FMA or outside `1 ≤ b.r ≤ n ≤ 4`.
#[inline(always)]
pub(crate) fn update_batch(
    fields: &mut [Field],
    b: &Batch,
    n: usize,
    x: &[f64],
    y: f64,
    p: &LwprParams,
    fit: &mut L,
) -> bool {
    if !avx_available() {
        return false;
    }
    #[cfg(test)]
    tests::LANES_RUN.set(tests::LANES_RUN.get() + b.len);
    #[cfg(target_arch = "x86_64")]
    {
        macro_rules! run {
            ($n:literal, $r:literal) => {
                // SAFETY: the CPU supports AVX and FMA (checked above).
                {
                    unsafe { update_avx::<$n, $r>(fields, b, x, y, p, fit) };
                    true
                }
            };
        }
        match (n, b.r) {
            (1, 1) => run!(1, 1),
            (2, 1) => run!(2, 1),
            (2, 2) => run!(2, 2),
            (3, 1) => run!(3, 1),
            (3, 2) => run!(3, 2),
            (3, 3) => run!(3, 3),
            (4, 1) => run!(4, 1),
            (4, 2) => run!(4, 2),
            (4, 3) => run!(4, 3),
            (4, 4) => run!(4, 4),
            _ => false,
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (fields, b, n, x, y, p, fit);
        false
    }
}

/// [`update_lanes`] compiled for AVX and FMA.
///
/// # Safety
/// The CPU supports AVX and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx,fma")]
unsafe fn update_avx<const N: usize, const R: usize>(
    fields: &mut [Field],
    b: &Batch,
    x: &[f64],
    y: f64,
    p: &LwprParams,
    fit: &mut L,
) {
    let mut lanes = FieldLanes::ZERO;
    let st = &mut lanes;
    let mut at = tiles::Addr::<N, R>::of(fields, b);
    let v = update_lanes::<N, R>(&mut at, st, b, x, y, p);
    tiles::put(fit, v);
}

/// Runs `$body` for `$r` = 0, 1, … below the constant `$n` (at most [`MAX_N`]), unrolled
/// in the source: the lane state is then indexed at constant offsets from the start, which
/// lets the compiler keep it in registers (a loop too long to be unrolled by the compiler
/// would index it at a run-time offset and keep it in memory).
macro_rules! unrolled {
    ($n:expr, |$r:ident| $body:block) => {{
        const _: () = assert!(MAX_N == 4);
        if 0 < $n {
            let $r = 0;
            $body
        }
        if 1 < $n {
            let $r = 1;
            $body
        }
        if 2 < $n {
            let $r = 2;
            $body
        }
        if 3 < $n {
            let $r = 3;
            $body
        }
    }};
}

/// The body of [`update_batch`] for `N` inputs and `R` projections, in `st`. Lanes from
/// `b.len` on are padding (computed on lane 0's field, discarded).
///
/// Written on whole registers, one lane per field, each operation the per-field code's
/// (same operands, same order; both sides of a branch computed and one selected). `st` is
/// read and written only as whole vectors at constant offsets, so that the compiler keeps
/// the lane state in registers from the gather to the scatter instead of storing and
/// reloading it between phases.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx,fma")]
#[inline]
fn update_lanes<const N: usize, const R: usize>(
    at: &mut tiles::Addr<'_, N, R>,
    st: &mut FieldLanes,
    b: &Batch,
    x: &[f64],
    y: f64,
    p: &LwprParams,
) -> std::arch::x86_64::__m256d {
    use super::{LOO_START_FRACTION, MAX_LEVERAGE, MAX_RELATIVE_DIAGONAL_STEP};
    use crate::kernel::Kernel;
    use std::arch::x86_64::{
        __m256d, _CMP_EQ_OQ, _CMP_GE_OQ, _CMP_GT_OQ, _CMP_LE_OQ, _CMP_LT_OQ, _CMP_NLE_UQ,
        _CMP_ORD_Q, _mm256_add_pd as add, _mm256_and_pd as and, _mm256_andnot_pd as andnot,
        _mm256_blendv_pd as blend, _mm256_cmp_pd as cmp, _mm256_div_pd as div,
        _mm256_fmadd_pd as fma, _mm256_fnmadd_pd as fnma, _mm256_max_pd as max,
        _mm256_min_pd as min, _mm256_mul_pd as mul, _mm256_or_pd as or, _mm256_set1_pd as splat,
        _mm256_sqrt_pd as sqrt, _mm256_sub_pd as sub, _mm256_xor_pd as xor,
    };
    use tiles::{get, put};
    // `blend(a, b, m)`: `b` where `m`, else `a` (`if m { b } else { a }`).
    let x: &[f64; N] = x[..N].try_into().expect("N inputs");
    let xv: [__m256d; N] = std::array::from_fn(|i| splat(x[i]));
    let (zero, one, two, sign) = (splat(0.0), splat(1.0), splat(2.0), splat(-0.0));
    let (yv, n_f) = (splat(y), splat(N as f64));
    let two_n = mul(two, n_f);
    let w = tiles::get_scalars(&b.w);
    at.gather_field(st);
    let lam = get(&st.lambda);

    // Regression (Table 2), as `Field::update_regression_in`.
    let mut res_at = [zero; R]; // res_r before projection r
    let mut s_at = [zero; R];
    let mut inv_ss_at = [zero; R]; // 1/SS_r after the update, for the statistics below
    let old_w = mul(lam, get(&st.w_sum));
    let w_new = add(old_w, w);
    let keep = div(old_w, w_new);
    let take = div(w, w_new);
    let mut z = [zero; N];
    for i in 0..N {
        let x0 = fma(take, xv[i], mul(keep, get(&st.x0[i])));
        put(&mut st.x0[i], x0);
        z[i] = sub(xv[i], x0);
    }
    at.store_centre(st);
    let beta0 = fma(take, yv, mul(keep, get(&st.beta0)));
    put(&mut st.beta0, beta0);
    put(&mut st.w_sum, w_new);
    let n_data = add(mul(lam, get(&st.n_data)), one);
    put(&mut st.n_data, n_data);
    // `Field::anneal_lambda` (the update goes on with the old λ).
    let (tau, fin) = (p.tau_lambda, p.final_lambda);
    put(&mut st.lambda, add(mul(splat(tau), lam), splat((1.0 - tau) * fin)));
    at.store_weights(st, b.len);
    let mut res = sub(yv, beta0);
    let mut proj_n_data = [zero; R];
    unrolled!(R, |r| {
        at.gather_projection(st, r);
        let pj = &mut st.proj[r];
        res_at[r] = res;
        let wres = mul(w, res);
        let (mut norm2, mut zu) = (zero, zero);
        for i in 0..N {
            let ui = fma(wres, z[i], mul(lam, get(&pj.u[i])));
            put(&mut pj.u[i], ui);
            norm2 = fma(ui, ui, norm2);
            zu = fma(z[i], ui, zu);
        }
        let u_norm = sqrt(norm2);
        put(&mut pj.u_norm, u_norm);
        let s = and(div(zu, u_norm), cmp::<_CMP_GT_OQ>(u_norm, zero));
        let ws = mul(w, s);
        let ss = fma(ws, s, mul(lam, get(&pj.ss)));
        put(&mut pj.ss, ss);
        let sr = fma(ws, res, mul(lam, get(&pj.sr)));
        put(&mut pj.sr, sr);
        let inv_ss = div(one, ss);
        inv_ss_at[r] = inv_ss;
        let beta = mul(sr, inv_ss);
        put(&mut pj.beta, beta);
        let res_next = fnma(s, beta, res);
        let sse = fma(mul(w, res_next), res_next, mul(lam, get(&pj.sse)));
        put(&mut pj.sse, sse);
        for i in 0..N {
            let szi = fma(ws, z[i], mul(lam, get(&pj.sz[i])));
            put(&mut pj.sz[i], szi);
            let pi = mul(szi, inv_ss);
            put(&mut pj.p[i], pi);
            z[i] = fnma(s, pi, z[i]);
        }
        let w_sum = add(mul(lam, get(&pj.w_sum)), w);
        put(&mut pj.w_sum, w_sum);
        proj_n_data[r] = add(mul(lam, get(&pj.n_data)), one);
        put(&mut pj.n_data, proj_n_data[r]);
        s_at[r] = s;
        res = res_next;
        at.store_projection(st, r);
    });
    let res_last = res;
    // `Field::n_used`: the newest projection only once it has seen more than 2n samples.
    let res_used = if R > 1 {
        blend(res, res_at[R - 1], cmp::<_CMP_LE_OQ>(proj_n_data[R - 1], two_n))
    } else {
        res
    };
    let fit = sub(yv, res_used);

    // Leave-one-out statistics (Table 3), as `Field::loo_statistics` with the reference
    // rules, no IDBD and no direction terms: a skipped projection keeps its statistics.
    // `loo_start`: `(LOO_START_FRACTION / (1 − λ)).max(n)` for λ < 1, else `n`.
    let start = max(div(splat(LOO_START_FRACTION), sub(one, lam)), n_f);
    let start = blend(n_f, start, cmp::<_CMP_LT_OQ>(lam, one));
    let field_w = w_new;
    let inv_w = div(one, field_w);
    let max_leverage = splat(MAX_LEVERAGE);
    let mut dj_acc = zero;
    let mut any = zero; // all bits set in a lane with a projection not skipped
    let mut stat_w0 = zero;
    unrolled!(R, |r| {
        at.gather_statistics(st, r);
        let pj = &mut st.proj[r];
        let s = s_at[r];
        let e = if r + 1 < R { res_at[r + 1] } else { res_last };
        let p_inv = inv_ss_at[r]; // `1.0 / pj.ss`, computed by the regression
        let ps = mul(p_inv, s);
        let lev = mul(w, mul(ps, s));
        let skip =
            or(cmp::<_CMP_LE_OQ>(proj_n_data[r], start), cmp::<_CMP_GE_OQ>(lev, max_leverage));
        let one_minus = sub(one, lev);
        let e_cv = div(e, one_minus);
        let (stat_w_old, e_old) = (get(&pj.stat_w), get(&pj.e));
        let (h_old, r_old) = (get(&pj.h), get(&pj.r));
        let w_e_cv = mul(w, e_cv);
        let stat_w = add(mul(lam, stat_w_old), w);
        let e_new = fma(w_e_cv, e_cv, mul(lam, e_old));
        let h_new = add(mul(lam, h_old), div(mul(w_e_cv, s), one_minus));
        let wws = mul(mul(mul(w, w), s), s);
        let r_new = add(mul(lam, r_old), div(mul(mul(wws, e_cv), e_cv), one_minus));
        let next_stat_w = blend(stat_w, stat_w_old, skip);
        put(&mut pj.next.stat_w, next_stat_w);
        put(&mut pj.next.e, blend(e_new, e_old, skip));
        put(&mut pj.next.h, blend(h_new, h_old, skip));
        put(&mut pj.next.r, blend(r_new, r_old, skip));
        if r == 0 {
            stat_w0 = next_stat_w;
        }
        if r + 1 == R {
            let (e2_old, e_cv2_old) = (get(&st.sum_e2), get(&st.sum_e_cv2));
            let sum_e2 = fma(mul(w, e), e, mul(lam, e2_old));
            let sum_e_cv2 = fma(w_e_cv, e_cv, mul(lam, e_cv2_old));
            put(&mut st.next_sum_e2, blend(sum_e2, e2_old, skip));
            put(&mut st.next_sum_e_cv2, blend(sum_e_cv2, e_cv2_old, skip));
        }
        let two_ps = mul(two, ps);
        let inner = sub(mul(e_cv, e_cv), mul(mul(two_ps, e), h_old));
        let inner = sub(sub(inner, mul(mul(two_ps, ps), r_old)), mul(e_new, inv_w));
        let dj = mul(inv_w, inner);
        dj_acc = blend(add(dj_acc, dj), dj_acc, skip);
        any = or(any, andnot(skip, cmp::<_CMP_EQ_OQ>(zero, zero)));
        at.store_statistics(st, r);
    });
    at.store_errors(st);

    // The metric step, as the diagonal branch of `Field::update_metric_in` with the
    // reference rules (`StepRule::step` without IDBD and with unbounded growth: a non-finite
    // gradient takes no step; a step shrinking |M_ii| by more than its limit is refused and
    // halves α). Computed in every lane; a lane that takes no step keeps its field's `M`,
    // `D` and `α`.
    // `Kernel::dweight_dq`.
    let dw_dq = match p.kernel {
        Kernel::Gaussian => mul(splat(-0.5), w),
        Kernel::BiSquare => {
            let t = sub(one, mul(splat(0.25), tiles::get_scalars(&b.q)));
            and(mul(splat(-0.5), t), cmp::<_CMP_GT_OQ>(t, zero))
        }
    };
    // The negated tests of the per-field code (the same outcome for NaN).
    let go = and(
        and(any, cmp::<_CMP_NLE_UQ>(get(&st.n_data), two_n)),
        cmp::<_CMP_NLE_UQ>(stat_w0, zero),
    );
    let t = div(get(&st.next_sum_e2), add(get(&st.next_sum_e_cv2), splat(1e-10)));
    let t2 = mul(t, t); // `powi(4)` is two squarings
    let transient = min(mul(t2, t2), one); // `f64::min`: 1 for NaN
    let pen_scale = div(mul(div(w, field_w), splat(p.penalty)), n_f);
    let pen4 = mul(pen_scale, splat(4.0));
    at.gather_metric(st);
    let m: [__m256d; N] = std::array::from_fn(|i| get(&st.m[i]));
    // `max_abs`: a fold of `f64::max` from 0 (which skips NaN, as `max(x, acc)` does).
    let max_step = mul(splat(0.1), m.iter().fold(zero, |acc, &mi| max(andnot(sign, mi), acc)));
    let (inf, half, rel) = (splat(f64::INFINITY), splat(0.5), splat(MAX_RELATIVE_DIAGONAL_STEP));
    for i in 0..N {
        let mi = m[i];
        let dx = sub(xv[i], get(&st.c[i]));
        let dq = mul(mul(mul(two, mi), dx), dx);
        let dw = mul(dw_dq, dq);
        let g = mul(transient, fma(dj_acc, dw, mul(mul(mul(pen4, mi), mi), mi)));
        // `diagonal_limit`: `max_step.min(0.3·|m|)`, `f64::min` skipping a NaN `0.3·|m|`.
        let limit = min(mul(rel, andnot(sign, mi)), max_step);
        let alpha = get(&st.alpha[i]);
        let step = mul(alpha, g);
        // `m == 0`: −|step|; else `step·signum(m)` (a sign flip; NaN for a NaN `m`, which is
        // never refused).
        let flipped = xor(step, and(mi, sign));
        let shrink = blend(flipped, or(step, sign), cmp::<_CMP_EQ_OQ>(mi, zero));
        let refused = and(cmp::<_CMP_GT_OQ>(shrink, limit), cmp::<_CMP_ORD_Q>(mi, mi));
        let finite = cmp::<_CMP_LT_OQ>(andnot(sign, g), inf);
        let taken = andnot(refused, finite);
        let m_new = sub(mi, and(taken, step));
        let alpha_new = blend(alpha, mul(alpha, half), and(refused, finite));
        // A lane that takes no step stores its field's `M`, `D` and `α` back as they were.
        let d_old = get(&st.d[i]);
        put(&mut st.m[i], blend(mi, m_new, go));
        put(&mut st.d[i], blend(d_old, mul(m_new, m_new), go));
        put(&mut st.next_alpha[i], blend(alpha, alpha_new, go));
    }

    at.store_metric(st);
    fit
}

#[cfg(test)]
pub(crate) mod tests {
    use std::cell::Cell;

    thread_local! {
        /// Forces the per-field update (the oracle of the batched one) on this thread.
        pub(crate) static PER_FIELD_ONLY: Cell<bool> = const { Cell::new(false) };
        /// Fields updated in lanes on this thread.
        pub(crate) static LANES_RUN: Cell<usize> = const { Cell::new(0) };
    }
}
