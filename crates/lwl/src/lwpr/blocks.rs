//! The two inner loops of a lookup above 6 inputs, in hand-written AVX-512 and AVX kernels:
//! the squared distances of the 8 fields of a block of the blocked layout, and the dot
//! product of a field's cached linear form.
//!
//! Each kernel performs the IEEE operations of its scalar definition in the same order per
//! lane (no fused multiply-adds), so every CPU gets the same bits
//! (`tests::kernels_match_the_scalar_definitions_bit_for_bit`). Hand-written rather than
//! left to the auto-vectoriser because the compiled code depended on the caller: the same
//! loops ran vectorised inside one caller and half scalar inside another, and a closure
//! holding them was compiled for the baseline target only.

#![allow(unsafe_code)]

/// Fields per block of the blocked layout (one AVX-512 register of `f64`).
pub(crate) const LANES: usize = 8;

use crate::simd::Simd as Kernel;

/// `q` of the 8 fields of one block (`cb`, `db`: its `n × 8` centres and diagonal metrics,
/// dimension by dimension) at `x`, and the mask of the lanes below `q_lim`: each lane sums
/// `d_i (x_i − c_i)²` in dimension order, `q + (d·u)·u`. The block is abandoned once every
/// lane has reached `q_lim` after a multiple of 4 dimensions (the partial sums only grow),
/// so a lane below `q_lim` holds the full sum, bit for bit that of a per-field loop.
#[inline]
pub(crate) fn block_quads(x: &[f64], cb: &[f64], db: &[f64], q_lim: f64) -> ([f64; LANES], u32) {
    block_quads_with(Kernel::detect(), x, cb, db, q_lim)
}

/// [`block_quads`] with `kernel`, which the CPU must support (else the scalar definition).
#[inline(always)]
fn block_quads_with(
    kernel: Kernel,
    x: &[f64],
    cb: &[f64],
    db: &[f64],
    q_lim: f64,
) -> ([f64; LANES], u32) {
    let kernel = kernel.checked();
    let n = x.len().min(cb.len() / LANES).min(db.len() / LANES);
    let (x, cb, db) = (&x[..n], &cb[..n * LANES], &db[..n * LANES]);
    match kernel {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX-512F (checked by `Simd::checked`); lengths trimmed above.
        Kernel::Avx512 => unsafe { x86::block_quads_avx512(x, cb, db, q_lim) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX (checked by `Simd::checked`); lengths trimmed above.
        Kernel::Avx => unsafe { x86::block_quads_avx(x, cb, db, q_lim) },
        _ => block_quads_scalar(x, cb, db, q_lim),
    }
}

/// [`block_quads`] of two blocks at once (`b0`, `b1`: their `(centres, metrics)`), each with
/// the bits it has alone: two independent chains of additions keep the vector units busy
/// where one block's chain (an addition per dimension) would wait on its own latency.
#[inline]
pub(crate) fn block_quads2(
    x: &[f64],
    b0: (&[f64], &[f64]),
    b1: (&[f64], &[f64]),
    q_lim: f64,
) -> [([f64; LANES], u32); 2] {
    block_quads2_with(Kernel::detect(), x, b0, b1, q_lim)
}

/// [`block_quads2`] with `kernel` (see [`block_quads_with`]).
#[inline(always)]
fn block_quads2_with(
    kernel: Kernel,
    x: &[f64],
    b0: (&[f64], &[f64]),
    b1: (&[f64], &[f64]),
    q_lim: f64,
) -> [([f64; LANES], u32); 2] {
    let kernel = kernel.checked();
    let n = x.len().min(b0.0.len() / LANES).min(b0.1.len() / LANES);
    let n = n.min(b1.0.len() / LANES).min(b1.1.len() / LANES);
    let x = &x[..n];
    let (b0, b1) =
        ((&b0.0[..n * LANES], &b0.1[..n * LANES]), (&b1.0[..n * LANES], &b1.1[..n * LANES]));
    match kernel {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX-512F (checked by `Simd::checked`); lengths trimmed above.
        Kernel::Avx512 => unsafe { x86::block_quads2_avx512(x, b0, b1, q_lim) },
        _ => [
            block_quads_with(kernel, x, b0.0, b0.1, q_lim),
            block_quads_with(kernel, x, b1.0, b1.1, q_lim),
        ],
    }
}

/// Largest input dimension of the blocked full-metric layout (the kernel keeps the 8 lanes'
/// `x − c` of every dimension in registers or on the stack).
pub(crate) const FULL_MAX: usize = 64;

/// Entries of the packed upper triangle of an `n × n` matrix.
pub(crate) const fn tri_len(n: usize) -> usize {
    n * (n + 1) / 2
}

/// `q = |M (x − c)|²` of the 8 fields of one block with full metrics (`cb`: centres `[dim][lane]`,
/// `mb`: the upper triangles of their `M`, packed row by row, `[entry][lane]`) and the mask of
/// the lanes below `q_lim`. Per lane, exactly [`crate::metric::Metric::quad_between`]'s
/// arithmetic: `dx_j = x_j − c_j`, row `k`'s sum `Σ_{j≥k} M_kj dx_j` in column order from the
/// diagonal, `q += s_k²` in row order; the block is abandoned once every lane exceeds `q_lim`
/// after a multiple of 4 rows. `n ≤ FULL_MAX`.
#[inline]
pub(crate) fn block_full_quads(
    x: &[f64],
    cb: &[f64],
    mb: &[f64],
    q_lim: f64,
) -> ([f64; LANES], u32) {
    block_full_with(Kernel::detect(), x, cb, mb, q_lim)
}

/// [`block_full_quads`] with `kernel` (see [`block_quads_with`]).
#[inline(always)]
fn block_full_with(
    kernel: Kernel,
    x: &[f64],
    cb: &[f64],
    mb: &[f64],
    q_lim: f64,
) -> ([f64; LANES], u32) {
    let kernel = kernel.checked();
    let mut n = x.len().min(cb.len() / LANES).min(FULL_MAX);
    while tri_len(n) * LANES > mb.len() {
        n -= 1;
    }
    let (x, cb, mb) = (&x[..n], &cb[..n * LANES], &mb[..tri_len(n) * LANES]);
    match kernel {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX-512F (checked by `Simd::checked`); lengths trimmed above.
        Kernel::Avx512 => unsafe { x86::block_full_avx512(x, cb, mb, q_lim) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX (checked by `Simd::checked`); lengths trimmed above.
        Kernel::Avx => unsafe { x86::block_full_avx(x, cb, mb, q_lim) },
        _ => block_full_scalar(x, cb, mb, q_lim),
    }
}

/// Whether [`block_full_quads`] runs a vector kernel on this CPU (AVX-512 or AVX): without
/// one its scalar definition is slower than a per-field loop over the fields' own `M`, which
/// callers should then use (same bits).
#[inline]
pub(crate) fn full_kernel_available() -> bool {
    Kernel::detect() != Kernel::Scalar
}

/// The definition [`block_full_quads`]' kernel follows.
fn block_full_scalar(x: &[f64], cb: &[f64], mb: &[f64], q_lim: f64) -> ([f64; LANES], u32) {
    let n = x.len();
    let mut dx = [[0.0f64; LANES]; FULL_MAX];
    for j in 0..n {
        for l in 0..LANES {
            dx[j][l] = x[j] - cb[j * LANES + l];
        }
    }
    let mut q = [0.0f64; LANES];
    let mut e = 0;
    for k in 0..n {
        let mut s = [0.0f64; LANES];
        for dxj in &dx[k..n] {
            for l in 0..LANES {
                s[l] += mb[e * LANES + l] * dxj[l];
            }
            e += 1;
        }
        for l in 0..LANES {
            q[l] += s[l] * s[l];
        }
        if (k + 1) % 4 == 0 && q.iter().all(|&v| v > q_lim) {
            break;
        }
    }
    let mut m = 0u32;
    for (l, &ql) in q.iter().enumerate() {
        m |= u32::from(ql < q_lim) << l;
    }
    (q, m)
}

/// The definition [`block_quads`]' kernels follow.
fn block_quads_scalar(x: &[f64], cb: &[f64], db: &[f64], q_lim: f64) -> ([f64; LANES], u32) {
    let mut q = [0.0f64; LANES];
    for (i, ((&xt, c), d)) in
        x.iter().zip(cb.chunks_exact(LANES)).zip(db.chunks_exact(LANES)).enumerate()
    {
        for l in 0..LANES {
            let u = xt - c[l];
            q[l] += d[l] * u * u;
        }
        if (i + 1) % 4 == 0 && q.iter().all(|&v| v >= q_lim) {
            break;
        }
    }
    let mut m = 0u32;
    for (l, &ql) in q.iter().enumerate() {
        m |= u32::from(ql < q_lim) << l;
    }
    (q, m)
}

/// `a·b` over the shorter length with eight partial sums `s_j += a_i b_i` (`i ≡ j mod 8`)
/// reduced as `((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7))`.
#[inline]
pub(crate) fn dot8(a: &[f64], b: &[f64]) -> f64 {
    dot8_with(Kernel::detect(), a, b)
}

/// [`dot8`] with `kernel` (see [`block_quads_with`]).
#[inline(always)]
fn dot8_with(kernel: Kernel, a: &[f64], b: &[f64]) -> f64 {
    let kernel = kernel.checked();
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    match kernel {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX-512F (checked by `Simd::checked`); equal lengths.
        Kernel::Avx512 => unsafe { x86::dot8_avx512(a, b) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX (checked by `Simd::checked`); equal lengths.
        Kernel::Avx => unsafe { x86::dot8_avx(a, b) },
        _ => reduce8(&dot8_partials(a, b)),
    }
}

/// The eight partial sums of [`dot8`].
fn dot8_partials(a: &[f64], b: &[f64]) -> [f64; 8] {
    let mut acc = [0.0f64; 8];
    for (i, (&ai, &bi)) in a.iter().zip(b).enumerate() {
        acc[i % 8] += ai * bi;
    }
    acc
}

#[inline(always)]
fn reduce8(s: &[f64; 8]) -> f64 {
    ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]))
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{FULL_MAX, LANES, reduce8};
    use std::arch::x86_64::*;

    /// [`super::block_quads_scalar`], one register per block.
    ///
    /// # Safety
    /// The CPU supports AVX-512F; `cb.len() == db.len() == 8 · x.len()`.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn block_quads_avx512(
        x: &[f64],
        cb: &[f64],
        db: &[f64],
        q_lim: f64,
    ) -> ([f64; LANES], u32) {
        let lim = _mm512_set1_pd(q_lim);
        let mut q = _mm512_setzero_pd();
        for (i, &xt) in x.iter().enumerate() {
            // SAFETY: `8 i + 8 ≤ cb.len() = db.len()` (caller's contract).
            let (c, d) = unsafe {
                (
                    _mm512_loadu_pd(cb.as_ptr().add(i * LANES)),
                    _mm512_loadu_pd(db.as_ptr().add(i * LANES)),
                )
            };
            let u = _mm512_sub_pd(_mm512_set1_pd(xt), c);
            q = _mm512_add_pd(q, _mm512_mul_pd(_mm512_mul_pd(d, u), u));
            if (i + 1) % 4 == 0 && _mm512_cmp_pd_mask::<_CMP_LT_OQ>(q, lim) == 0 {
                // `!(v < lim)` for every lane: `v ≥ lim` (the sums are never NaN for
                // finite inputs; a NaN lane is not below `q_lim` either way).
                break;
            }
        }
        let m = u32::from(_mm512_cmp_pd_mask::<_CMP_LT_OQ>(q, lim));
        let mut out = [0.0f64; LANES];
        // SAFETY: `out` holds 8 `f64`.
        unsafe { _mm512_storeu_pd(out.as_mut_ptr(), q) };
        (out, m)
    }

    /// Two blocks of [`block_quads_avx512`] in one loop, abandoned once both are done (a
    /// block that is done keeps growing past `q_lim`, which changes nothing).
    ///
    /// # Safety
    /// The CPU supports AVX-512F; every slice of `b0`, `b1` has length `8 · x.len()`.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn block_quads2_avx512(
        x: &[f64],
        b0: (&[f64], &[f64]),
        b1: (&[f64], &[f64]),
        q_lim: f64,
    ) -> [([f64; LANES], u32); 2] {
        let lim = _mm512_set1_pd(q_lim);
        let (mut q0, mut q1) = (_mm512_setzero_pd(), _mm512_setzero_pd());
        for (i, &xt) in x.iter().enumerate() {
            let p = i * LANES;
            // SAFETY: `p + 8 ≤` every slice's length (caller's contract).
            let (c0, d0, c1, d1) = unsafe {
                (
                    _mm512_loadu_pd(b0.0.as_ptr().add(p)),
                    _mm512_loadu_pd(b0.1.as_ptr().add(p)),
                    _mm512_loadu_pd(b1.0.as_ptr().add(p)),
                    _mm512_loadu_pd(b1.1.as_ptr().add(p)),
                )
            };
            let xv = _mm512_set1_pd(xt);
            let (u0, u1) = (_mm512_sub_pd(xv, c0), _mm512_sub_pd(xv, c1));
            q0 = _mm512_add_pd(q0, _mm512_mul_pd(_mm512_mul_pd(d0, u0), u0));
            q1 = _mm512_add_pd(q1, _mm512_mul_pd(_mm512_mul_pd(d1, u1), u1));
            if (i + 1) % 4 == 0
                && (_mm512_cmp_pd_mask::<_CMP_LT_OQ>(q0, lim)
                    | _mm512_cmp_pd_mask::<_CMP_LT_OQ>(q1, lim))
                    == 0
            {
                break;
            }
        }
        let out = |q: __m512d| {
            let mut v = [0.0f64; LANES];
            // SAFETY: `v` holds 8 `f64`.
            unsafe { _mm512_storeu_pd(v.as_mut_ptr(), q) };
            (v, u32::from(_mm512_cmp_pd_mask::<_CMP_LT_OQ>(q, lim)))
        };
        [out(q0), out(q1)]
    }

    /// [`super::block_full_scalar`]: 8 lanes per register, four rows interleaved (four
    /// independent chains; each row's terms still added in column order).
    ///
    /// # Safety
    /// The CPU supports AVX-512F; `x.len() ≤ FULL_MAX`, `cb.len() == 8 n`, `mb.len() == 8
    /// n(n+1)/2`.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn block_full_avx512(
        x: &[f64],
        cb: &[f64],
        mb: &[f64],
        q_lim: f64,
    ) -> ([f64; LANES], u32) {
        let n = x.len();
        // Only the first `n` are written and read (no 4 KiB zeroing per block).
        let mut dxu = [std::mem::MaybeUninit::<__m512d>::uninit(); FULL_MAX];
        for (j, &xj) in x.iter().enumerate() {
            // SAFETY: `8 j + 8 ≤ cb.len()`.
            let c = unsafe { _mm512_loadu_pd(cb.as_ptr().add(j * LANES)) };
            dxu[j].write(_mm512_sub_pd(_mm512_set1_pd(xj), c));
        }
        // SAFETY: entries `0..n` were written just above.
        let dx: &[__m512d] = unsafe { std::slice::from_raw_parts(dxu.as_ptr().cast(), n) };
        let lim = _mm512_set1_pd(q_lim);
        let mp = mb.as_ptr();
        // SAFETY (every load below): entry `e < n(n+1)/2`, so `8 e + 8 ≤ mb.len()`.
        let m_at = |e: usize| unsafe { _mm512_loadu_pd(mp.add(e * LANES)) };
        let mut q = _mm512_setzero_pd();
        let mut k = 0;
        // Row `k` starts at packed entry `start(k)`; entry `(k, j)` is `start(k) + j − k`.
        let start = |k: usize| k * n - k * k.saturating_sub(1) / 2;
        while k + 4 <= n {
            let e = [start(k), start(k + 1), start(k + 2), start(k + 3)];
            let mut s = [_mm512_setzero_pd(); 4];
            // The first three columns hold the rows' diagonals (row `k + r` starts at `k + r`).
            for j in 0..3 {
                for r in 0..=j {
                    s[r] = _mm512_add_pd(s[r], _mm512_mul_pd(m_at(e[r] + j - r), dx[k + j]));
                }
            }
            for j in 3..n - k {
                for r in 0..4 {
                    s[r] = _mm512_add_pd(s[r], _mm512_mul_pd(m_at(e[r] + j - r), dx[k + j]));
                }
            }
            for sr in s {
                q = _mm512_add_pd(q, _mm512_mul_pd(sr, sr));
            }
            k += 4;
            if _mm512_cmp_pd_mask::<_CMP_LE_OQ>(q, lim) == 0 {
                // Every lane exceeds the limit (or is NaN): it is no lane's business any more.
                break;
            }
        }
        if _mm512_cmp_pd_mask::<_CMP_LE_OQ>(q, lim) != 0 {
            for k in k..n {
                let mut s = _mm512_setzero_pd();
                let e = start(k);
                for j in k..n {
                    s = _mm512_add_pd(s, _mm512_mul_pd(m_at(e + j - k), dx[j]));
                }
                q = _mm512_add_pd(q, _mm512_mul_pd(s, s));
            }
        }
        let mut out = [0.0f64; LANES];
        // SAFETY: `out` holds 8 `f64`.
        unsafe { _mm512_storeu_pd(out.as_mut_ptr(), q) };
        (out, u32::from(_mm512_cmp_pd_mask::<_CMP_LT_OQ>(q, lim)))
    }

    /// [`super::block_full_scalar`] in two registers per block (lanes 0-3 and 4-7), two rows
    /// interleaved.
    ///
    /// # Safety
    /// The CPU supports AVX; `x.len() ≤ FULL_MAX`, `cb.len() == 8 n`, `mb.len() == 8
    /// n(n+1)/2`.
    #[target_feature(enable = "avx")]
    pub(super) unsafe fn block_full_avx(
        x: &[f64],
        cb: &[f64],
        mb: &[f64],
        q_lim: f64,
    ) -> ([f64; LANES], u32) {
        let n = x.len();
        let mut dxu = [std::mem::MaybeUninit::<[__m256d; 2]>::uninit(); FULL_MAX];
        for (j, &xj) in x.iter().enumerate() {
            let xv = _mm256_set1_pd(xj);
            // SAFETY: `8 j + 8 ≤ cb.len()`.
            let (c0, c1) = unsafe {
                let p = cb.as_ptr().add(j * LANES);
                (_mm256_loadu_pd(p), _mm256_loadu_pd(p.add(4)))
            };
            dxu[j].write([_mm256_sub_pd(xv, c0), _mm256_sub_pd(xv, c1)]);
        }
        // SAFETY: entries `0..n` were written just above.
        let dx: &[[__m256d; 2]] = unsafe { std::slice::from_raw_parts(dxu.as_ptr().cast(), n) };
        let lim = _mm256_set1_pd(q_lim);
        let mp = mb.as_ptr();
        // SAFETY (every load below): entry `e < n(n+1)/2`, so `8 e + 8 ≤ mb.len()`.
        let m_at = |e: usize, h: usize| unsafe { _mm256_loadu_pd(mp.add(e * LANES + 4 * h)) };
        let start = |k: usize| k * n - k * k.saturating_sub(1) / 2;
        let below = |q: &[__m256d; 2]| {
            (_mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LE_OQ>(q[0], lim))
                | _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LE_OQ>(q[1], lim)))
                != 0
        };
        let (mut q0, mut q1) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        // `acc + m·d`, rounded twice (no fused multiply-add: the scalar definition's bits).
        let madd = |acc: __m256d, m: __m256d, d: __m256d| _mm256_add_pd(acc, _mm256_mul_pd(m, d));
        let mut k = 0;
        // Rows `k` and `k + 1` together, each summed from its diagonal in column order.
        while k + 2 <= n {
            let (e0, e1) = (start(k), start(k + 1));
            let d = dx[k];
            let (mut a0, mut a1) = (
                madd(_mm256_setzero_pd(), m_at(e0, 0), d[0]),
                madd(_mm256_setzero_pd(), m_at(e0, 1), d[1]),
            );
            let (mut b0, mut b1) = (_mm256_setzero_pd(), _mm256_setzero_pd());
            for j in 1..n - k {
                let d = dx[k + j];
                a0 = madd(a0, m_at(e0 + j, 0), d[0]);
                a1 = madd(a1, m_at(e0 + j, 1), d[1]);
                b0 = madd(b0, m_at(e1 + j - 1, 0), d[0]);
                b1 = madd(b1, m_at(e1 + j - 1, 1), d[1]);
            }
            q0 = _mm256_add_pd(q0, _mm256_mul_pd(a0, a0));
            q1 = _mm256_add_pd(q1, _mm256_mul_pd(a1, a1));
            q0 = _mm256_add_pd(q0, _mm256_mul_pd(b0, b0));
            q1 = _mm256_add_pd(q1, _mm256_mul_pd(b1, b1));
            k += 2;
            if k % 4 == 0 && !below(&[q0, q1]) {
                break;
            }
        }
        if k + 1 == n {
            let e = start(k);
            let d = dx[k];
            let (a0, a1) = (
                madd(_mm256_setzero_pd(), m_at(e, 0), d[0]),
                madd(_mm256_setzero_pd(), m_at(e, 1), d[1]),
            );
            q0 = _mm256_add_pd(q0, _mm256_mul_pd(a0, a0));
            q1 = _mm256_add_pd(q1, _mm256_mul_pd(a1, a1));
        }
        let q = [q0, q1];
        let mut out = [0.0f64; LANES];
        // SAFETY: `out` holds 8 `f64`.
        unsafe {
            _mm256_storeu_pd(out.as_mut_ptr(), q[0]);
            _mm256_storeu_pd(out.as_mut_ptr().add(4), q[1]);
        }
        let lt = |v: __m256d| _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(v, lim)) as u32;
        (out, lt(q[0]) | (lt(q[1]) << 4))
    }

    /// [`super::block_quads_scalar`], two registers per block.
    ///
    /// # Safety
    /// The CPU supports AVX; `cb.len() == db.len() == 8 · x.len()`.
    #[target_feature(enable = "avx")]
    pub(super) unsafe fn block_quads_avx(
        x: &[f64],
        cb: &[f64],
        db: &[f64],
        q_lim: f64,
    ) -> ([f64; LANES], u32) {
        let lim = _mm256_set1_pd(q_lim);
        let (mut lo, mut hi) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        let below = |lo: __m256d, hi: __m256d| {
            (_mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(lo, lim))
                | (_mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(hi, lim)) << 4))
                as u32
        };
        for (i, &xt) in x.iter().enumerate() {
            let p = i * LANES;
            // SAFETY: `p + 8 ≤ cb.len() = db.len()` (caller's contract).
            let (c0, c1, d0, d1) = unsafe {
                (
                    _mm256_loadu_pd(cb.as_ptr().add(p)),
                    _mm256_loadu_pd(cb.as_ptr().add(p + 4)),
                    _mm256_loadu_pd(db.as_ptr().add(p)),
                    _mm256_loadu_pd(db.as_ptr().add(p + 4)),
                )
            };
            let xv = _mm256_set1_pd(xt);
            let (u0, u1) = (_mm256_sub_pd(xv, c0), _mm256_sub_pd(xv, c1));
            lo = _mm256_add_pd(lo, _mm256_mul_pd(_mm256_mul_pd(d0, u0), u0));
            hi = _mm256_add_pd(hi, _mm256_mul_pd(_mm256_mul_pd(d1, u1), u1));
            if (i + 1) % 4 == 0 && below(lo, hi) == 0 {
                break;
            }
        }
        let m = below(lo, hi);
        let mut out = [0.0f64; LANES];
        // SAFETY: `out` holds 8 `f64`.
        unsafe {
            _mm256_storeu_pd(out.as_mut_ptr(), lo);
            _mm256_storeu_pd(out.as_mut_ptr().add(4), hi);
        }
        (out, m)
    }

    /// [`super::dot8`]: one register of partial sums; the tail is a masked add, so lanes
    /// past the end keep their sums exactly.
    ///
    /// # Safety
    /// The CPU supports AVX-512F; `a.len() == b.len()`.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn dot8_avx512(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len();
        let mut acc = _mm512_setzero_pd();
        let mut i = 0;
        while i + 8 <= n {
            // SAFETY: `i + 8 ≤ n` for both slices.
            let (va, vb) =
                unsafe { (_mm512_loadu_pd(a.as_ptr().add(i)), _mm512_loadu_pd(b.as_ptr().add(i))) };
            acc = _mm512_add_pd(acc, _mm512_mul_pd(va, vb));
            i += 8;
        }
        if i < n {
            let k: __mmask8 = (1u8 << (n - i)) - 1;
            // SAFETY: masked loads read only the `n − i` elements left.
            let (va, vb) = unsafe {
                (
                    _mm512_maskz_loadu_pd(k, a.as_ptr().add(i)),
                    _mm512_maskz_loadu_pd(k, b.as_ptr().add(i)),
                )
            };
            acc = _mm512_mask_add_pd(acc, k, acc, _mm512_mul_pd(va, vb));
        }
        let mut s = [0.0f64; 8];
        // SAFETY: `s` holds 8 `f64`.
        unsafe { _mm512_storeu_pd(s.as_mut_ptr(), acc) };
        reduce8(&s)
    }

    /// [`super::dot8`] in two registers (lanes 0-3 and 4-7); the tail blends the new sums in
    /// only where elements remain.
    ///
    /// # Safety
    /// The CPU supports AVX; `a.len() == b.len()`.
    #[target_feature(enable = "avx")]
    pub(super) unsafe fn dot8_avx(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len();
        let (mut lo, mut hi) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        let mut i = 0;
        while i + 8 <= n {
            // SAFETY: `i + 8 ≤ n` for both slices.
            let (a0, a1, b0, b1) = unsafe {
                (
                    _mm256_loadu_pd(a.as_ptr().add(i)),
                    _mm256_loadu_pd(a.as_ptr().add(i + 4)),
                    _mm256_loadu_pd(b.as_ptr().add(i)),
                    _mm256_loadu_pd(b.as_ptr().add(i + 4)),
                )
            };
            lo = _mm256_add_pd(lo, _mm256_mul_pd(a0, b0));
            hi = _mm256_add_pd(hi, _mm256_mul_pd(a1, b1));
            i += 8;
        }
        let mut s = [0.0f64; 8];
        // SAFETY: `s` holds 8 `f64`.
        unsafe {
            _mm256_storeu_pd(s.as_mut_ptr(), lo);
            _mm256_storeu_pd(s.as_mut_ptr().add(4), hi);
        }
        for (j, (&aj, &bj)) in a[i..].iter().zip(&b[i..]).enumerate() {
            s[j] += aj * bj;
        }
        reduce8(&s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rnd(state: &mut u64) -> f64 {
        *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    /// The full sum of lane `l` in dimension order: the definition of `q`.
    fn lane_sum(x: &[f64], cb: &[f64], db: &[f64], l: usize) -> f64 {
        let mut q = 0.0;
        for i in 0..x.len() {
            let u = x[i] - cb[i * LANES + l];
            q += db[i * LANES + l] * u * u;
        }
        q
    }

    /// Every kernel this CPU runs (AVX-512, AVX, scalar) returns the definition's bits:
    /// the mask of the lanes below the limit and their full sums, alone and in pairs, for
    /// 1-40 dimensions with limits that cut blocks off at every exit point; and dot products
    /// of every length 0-40 (tails of every size), the same bits for every kernel.
    #[test]
    fn kernels_match_the_scalar_definitions_bit_for_bit() {
        let kernels = Kernel::available();
        let mut s = 11u64;
        let (mut cut, mut kept) = (0, 0);
        for n in 1..=40usize {
            for trial in 0..50 {
                let x: Vec<f64> = (0..n).map(|_| 2.0 * rnd(&mut s)).collect();
                let block = |s: &mut u64, shift: f64| {
                    let cb: Vec<f64> = (0..n * LANES).map(|_| rnd(s) + shift).collect();
                    // Some lanes with zero metric (as padding lanes have) and a spread of widths.
                    let db: Vec<f64> = (0..n * LANES)
                        .map(|i| {
                            if i % LANES == 7 && trial % 3 == 0 {
                                0.0
                            } else {
                                10.0 * (rnd(s) + 1.0)
                            }
                        })
                        .collect();
                    (cb, db)
                };
                let (b0, b1) = (block(&mut s, 0.0), block(&mut s, 0.3));
                let q_lim = [0.5, 2.0, 8.0, 13.8, 40.0, f64::INFINITY][trial % 6];
                for &k in &kernels {
                    let alone = block_quads_with(k, &x, &b0.0, &b0.1, q_lim);
                    let pair = block_quads2_with(k, &x, (&b0.0, &b0.1), (&b1.0, &b1.1), q_lim);
                    for ((q, m), b) in [(alone, &b0), (pair[0], &b0), (pair[1], &b1)] {
                        for l in 0..LANES {
                            let full = lane_sum(&x, &b.0, &b.1, l);
                            assert_eq!(m & (1 << l) != 0, full < q_lim, "{k:?} n {n} lane {l}");
                            if full < q_lim {
                                assert_eq!(q[l].to_bits(), full.to_bits(), "{k:?} n {n} lane {l}");
                                kept += 1;
                            } else {
                                cut += 1;
                            }
                        }
                    }
                }
            }
        }
        assert!(cut > 1000 && kept > 1000, "{cut} {kept}");
        for n in 0..=40usize {
            let a: Vec<f64> = (0..n).map(|_| rnd(&mut s)).collect();
            let b: Vec<f64> = (0..n).map(|_| 3.0 * rnd(&mut s)).collect();
            let want = reduce8(&dot8_partials(&a, &b));
            for &k in &kernels {
                assert_eq!(dot8_with(k, &a, &b).to_bits(), want.to_bits(), "{k:?} dot n {n}");
            }
            let plain: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            assert!((want - plain).abs() <= 1e-14 * (1.0 + plain.abs()));
        }
    }

    /// The full-metric kernel returns, per lane, the bits of `Metric::quad_between` for
    /// that lane's field (every lane below the limit; the mask exactly those), on random
    /// upper-triangular `M` for 1-30 inputs and limits cutting blocks off at every exit.
    #[test]
    fn the_full_metric_kernel_matches_the_metric_bit_for_bit() {
        use crate::metric::Metric;
        let kernels = Kernel::available();
        let mut s = 3u64;
        let mut kept = 0;
        for n in 1..=30usize {
            for trial in 0..12 {
                let x: Vec<f64> = (0..n).map(|_| rnd(&mut s)).collect();
                let mut cb = vec![0.0; n * LANES];
                let mut mb = vec![0.0; tri_len(n) * LANES];
                let mut metrics = Vec::new();
                for l in 0..LANES {
                    let mut metric = Metric::scaled_identity(n, 1.0, false).expect("metric");
                    let mut e = 0;
                    for k in 0..n {
                        for j in k..n {
                            let v =
                                if j == k { 1.0 + rnd(&mut s).abs() } else { 0.5 * rnd(&mut s) };
                            let v = v * [0.3, 1.0, 3.0][(trial + l) % 3];
                            metric.m_mut()[k * n + j] = v;
                            mb[e * LANES + l] = v;
                            e += 1;
                        }
                    }
                    metric.refresh_d();
                    for j in 0..n {
                        cb[j * LANES + l] = x[j] + 0.4 * rnd(&mut s);
                    }
                    metrics.push(metric);
                }
                let q_lim = [0.5, 2.0, 13.8, 60.0][trial % 4];
                for &k in &kernels {
                    let (q, m) = block_full_with(k, &x, &cb, &mb, q_lim);
                    for (l, metric) in metrics.iter().enumerate() {
                        let c: Vec<f64> = (0..n).map(|j| cb[j * LANES + l]).collect();
                        let mut dx = vec![0.0; n];
                        let want = metric.quad_between(&x, &c, f64::INFINITY, &mut dx);
                        assert_eq!(m & (1 << l) != 0, want < q_lim, "{k:?} n {n} lane {l}");
                        if want < q_lim {
                            assert_eq!(q[l].to_bits(), want.to_bits(), "{k:?} n {n} lane {l}");
                            kept += 1;
                        }
                    }
                }
            }
        }
        assert!(kept > 500, "{kept}");
    }

    /// The CPU picks a vector kernel where it has one (so the test above compares one).
    #[test]
    #[cfg(target_arch = "x86_64")]
    fn a_vector_kernel_is_used_where_the_cpu_has_one() {
        if std::arch::is_x86_feature_detected!("avx") {
            assert_ne!(Kernel::detect(), Kernel::Scalar);
            assert!(Kernel::available().len() >= 2);
        }
    }
}
