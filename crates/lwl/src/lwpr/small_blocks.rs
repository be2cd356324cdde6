//! The exhaustive screening of diagonal metrics below 7 inputs: the fields' centres and
//! diagonal metrics copied into blocks of [`SMALL_LANES`] fields, dimension by dimension
//! (`[block][dim][lane]`), so that one pass computes the squared distances of 4 fields per
//! vector operation, with the input dimension fixed at compile time.
//!
//! Each lane sums `d_i (x_i − c_i)²` in dimension order from 0, the operations (and so the
//! bits) of a per-field loop, in an AVX kernel (one register per dimension; left to the
//! auto-vectoriser, the 2-input loop came out mostly scalar and cost more than the per-field
//! loop) or, without AVX, in plain code. Padding lanes hold the metric `+∞`: their `q` is
//! `+∞` or NaN, never below the limit, so no mask is needed for them.

#![allow(unsafe_code)]

use crate::simd::Simd;

/// Fields per block.
pub(crate) const SMALL_LANES: usize = 4;

/// Where a scan's active fields go.
enum Sink<'a, F> {
    /// `visit(k, q)` for each, `k` ascending.
    Visit(F),
    /// Appended to the list (on the AVX kernel without a branch per block).
    Collect(&'a mut Vec<(usize, f64)>),
}

/// The blocked copies of the centres and diagonal metrics of one output's fields.
#[derive(Debug, Clone, PartialEq, Default)]
pub(crate) struct SmallBlocks {
    c: Vec<f64>,
    d: Vec<f64>,
}

impl SmallBlocks {
    /// Writes field `k`'s centre and metric diagonal (`n` each; a short slice from
    /// unchecked deserialised data writes what it has), adding a block when `k` opens one.
    pub(crate) fn set(&mut self, n: usize, k: usize, c: &[f64], d: &[f64]) {
        let need = (k / SMALL_LANES + 1) * n * SMALL_LANES;
        if self.c.len() < need {
            self.c.resize(need, 0.0);
            self.d.resize(need, f64::INFINITY);
        }
        let (base, lane) = ((k / SMALL_LANES) * n * SMALL_LANES, k % SMALL_LANES);
        for (i, (&ci, &di)) in c.iter().zip(d).take(n).enumerate() {
            self.c[base + i * SMALL_LANES + lane] = ci;
            self.d[base + i * SMALL_LANES + lane] = di;
        }
    }

    /// Writes field `k`'s metric diagonal `d` (of length `n`, which the caller may know at
    /// compile time).
    #[inline(always)]
    pub(crate) fn set_d(&mut self, n: usize, k: usize, d: &[f64]) {
        let (base, lane) = ((k / SMALL_LANES) * n * SMALL_LANES, k % SMALL_LANES);
        let block = &mut self.d[base..base + n * SMALL_LANES];
        for i in 0..n {
            block[i * SMALL_LANES + lane] = d[i];
        }
    }

    /// Rebuilds the blocks from the row-major `centers` and `diags` of `nf` fields.
    pub(crate) fn rebuild(&mut self, n: usize, nf: usize, centers: &[f64], diags: &[f64]) {
        self.c.clear();
        self.d.clear();
        for k in 0..nf {
            let (c, d) = (centers.get(k * n..(k + 1) * n), diags.get(k * n..(k + 1) * n));
            self.set(n, k, c.unwrap_or(&[]), d.unwrap_or(&[]));
        }
    }

    /// Calls `visit(k, q)`, `k` ascending, for every field whose `q` at `x` (of length `n`,
    /// 1-6) is below `q_lim`.
    #[inline(always)]
    pub(crate) fn scan(&self, n: usize, x: &[f64], q_lim: f64, visit: impl FnMut(usize, f64)) {
        self.run(n, x, q_lim, Sink::Visit(visit));
    }

    /// Appends to `out`, `k` ascending, `(k, q)` for every field whose `q` at `x` (of
    /// length `n`, 1-6) is below `q_lim`: what [`SmallBlocks::scan`] visits.
    #[inline(always)]
    pub(crate) fn collect(&self, n: usize, x: &[f64], q_lim: f64, out: &mut Vec<(usize, f64)>) {
        self.run(n, x, q_lim, Sink::<fn(usize, f64)>::Collect(out));
    }

    #[inline(always)]
    fn run<F: FnMut(usize, f64)>(&self, n: usize, x: &[f64], q_lim: f64, sink: Sink<'_, F>) {
        match n {
            1 => self.run_fixed::<1, F>(x, q_lim, sink),
            2 => self.run_fixed::<2, F>(x, q_lim, sink),
            3 => self.run_fixed::<3, F>(x, q_lim, sink),
            4 => self.run_fixed::<4, F>(x, q_lim, sink),
            5 => self.run_fixed::<5, F>(x, q_lim, sink),
            6 => self.run_fixed::<6, F>(x, q_lim, sink),
            // Callers scan here only below `BLOCKED_FROM` (7) inputs.
            _ => debug_assert!(false, "small blocks hold 1-6 inputs, not {n}"),
        }
    }

    #[inline(always)]
    fn run_fixed<const N: usize, F: FnMut(usize, f64)>(
        &self,
        x: &[f64],
        q_lim: f64,
        sink: Sink<'_, F>,
    ) {
        let x: [f64; N] = std::array::from_fn(|i| x[i]);
        let n_blocks = (self.c.len() / (N * SMALL_LANES)).min(self.d.len() / (N * SMALL_LANES));
        #[cfg(target_arch = "x86_64")]
        if Simd::detect() != Simd::Scalar {
            // SAFETY: the CPU has AVX (`Simd::detect`); `n_blocks` blocks of `N × 4` fit in
            // `c` and `d`.
            unsafe {
                match sink {
                    Sink::Visit(visit) => {
                        scan_avx::<N>(&self.c, &self.d, n_blocks, &x, q_lim, visit)
                    }
                    Sink::Collect(out) => {
                        collect_avx::<N>(&self.c, &self.d, n_blocks, &x, q_lim, out)
                    }
                }
            }
            return;
        }
        match sink {
            Sink::Visit(visit) => self.scan_plain::<N>(&x, q_lim, visit),
            Sink::Collect(out) => self.scan_plain::<N>(&x, q_lim, |k, q| out.push((k, q))),
        }
    }

    /// The plain-code definition of the scan.
    #[inline(always)]
    fn scan_plain<const N: usize>(
        &self,
        x: &[f64; N],
        q_lim: f64,
        mut visit: impl FnMut(usize, f64),
    ) {
        const L: usize = SMALL_LANES;
        let blocks = self.c.chunks_exact(N * L).zip(self.d.chunks_exact(N * L));
        for (b, (c, d)) in blocks.enumerate() {
            let mut q = [0.0f64; L];
            for i in 0..N {
                for l in 0..L {
                    let t = x[i] - c[i * L + l];
                    q[l] += d[i * L + l] * t * t;
                }
            }
            let mut m = 0u32;
            for l in 0..L {
                m |= u32::from(q[l] < q_lim) << l;
            }
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                visit(b * L + l, q[l]);
            }
        }
    }
}

/// The squared distances of every block of 4 fields, one AVX register of 4 lanes per
/// dimension (the operations of [`SmallBlocks::scan_plain`]): `emit(b, q, m)` for every
/// block `b`, with its four `q` and the mask `m` of the lanes below `q_lim`.
///
/// # Safety
/// The CPU supports AVX; `c` and `d` hold at least `n_blocks · N · 4` values.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
unsafe fn blocks_avx<const N: usize>(
    c: &[f64],
    d: &[f64],
    n_blocks: usize,
    x: &[f64; N],
    q_lim: f64,
    mut emit: impl FnMut(usize, &[f64; SMALL_LANES], u32),
) {
    use std::arch::x86_64::*;
    const L: usize = SMALL_LANES;
    let lim = _mm256_set1_pd(q_lim);
    let xv: [__m256d; N] = std::array::from_fn(|i| _mm256_set1_pd(x[i]));
    for b in 0..n_blocks {
        let mut q = _mm256_setzero_pd();
        for (i, &xi) in xv.iter().enumerate() {
            let p = (b * N + i) * L;
            // SAFETY: `p + 4 ≤ n_blocks · N · 4 ≤ c.len(), d.len()` (caller's contract).
            let (cv, dv) =
                unsafe { (_mm256_loadu_pd(c.as_ptr().add(p)), _mm256_loadu_pd(d.as_ptr().add(p))) };
            let t = _mm256_sub_pd(xi, cv);
            q = _mm256_add_pd(q, _mm256_mul_pd(_mm256_mul_pd(dv, t), t));
        }
        let m = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(q, lim)) as u32;
        let mut qs = [0.0f64; L];
        // SAFETY: `qs` holds 4 `f64`.
        unsafe { _mm256_storeu_pd(qs.as_mut_ptr(), q) };
        emit(b, &qs, m);
    }
}

/// Blocks per mask word of [`scan_avx`]: 16 blocks of 4 fields fill a `u64`.
const CHUNK_BLOCKS: usize = 64 / SMALL_LANES;

/// [`SmallBlocks::scan`] on the AVX kernel, 16 blocks at a time: the kernel stores every
/// block's four `q` into a stack buffer and packs its mask into one `u64`, then the set bits
/// are visited in ascending order. No branch depends on a single block's mask.
///
/// # Safety
/// As [`blocks_avx`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
unsafe fn scan_avx<const N: usize>(
    c: &[f64],
    d: &[f64],
    n_blocks: usize,
    x: &[f64; N],
    q_lim: f64,
    mut visit: impl FnMut(usize, f64),
) {
    const L: usize = SMALL_LANES;
    let mut qs = [0.0f64; CHUNK_BLOCKS * L];
    let mut b0 = 0;
    while b0 < n_blocks {
        let nb = (n_blocks - b0).min(CHUNK_BLOCKS);
        let mut mask = 0u64;
        let emit = |b: usize, q: &[f64; L], m: u32| {
            qs[b * L..(b + 1) * L].copy_from_slice(q);
            mask |= u64::from(m) << (b * L);
        };
        let span = b0 * N * L..(b0 + nb) * N * L;
        // SAFETY: the caller's contract; the chunk's `nb` blocks lie in `span`.
        unsafe { blocks_avx::<N>(&c[span.clone()], &d[span], nb, x, q_lim, emit) };
        while mask != 0 {
            let l = mask.trailing_zeros() as usize;
            mask &= mask - 1;
            visit(b0 * L + l, qs[l]);
        }
        b0 += nb;
    }
}

/// [`SmallBlocks::collect`] on the AVX kernel: [`scan_avx`] writing each active field into
/// the spare capacity of `out` (only the active fields are written; writing all four lanes
/// of every block cost about twice the distances themselves).
///
/// # Safety
/// As [`blocks_avx`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn collect_avx<const N: usize>(
    c: &[f64],
    d: &[f64],
    n_blocks: usize,
    x: &[f64; N],
    q_lim: f64,
    out: &mut Vec<(usize, f64)>,
) {
    out.reserve(n_blocks * SMALL_LANES);
    let start = out.len();
    let spare = out.spare_capacity_mut();
    let mut j = 0;
    let keep = |k: usize, q: f64| {
        // `j` counts the fields kept so far, fewer than the `4·n_blocks` reserved.
        spare[j].write((k, q));
        j += 1;
    };
    // SAFETY: the caller's contract.
    unsafe { scan_avx::<N>(c, d, n_blocks, x, q_lim, keep) };
    // SAFETY: the first `j` entries of the spare capacity were written.
    unsafe { out.set_len(start + j) };
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fields `(k, q bits)` the plain-code scan visits.
    fn plain<const N: usize>(b: &SmallBlocks, x: &[f64], q_lim: f64) -> Vec<(usize, u64)> {
        let x: [f64; N] = std::array::from_fn(|i| x[i]);
        let mut found = Vec::new();
        b.scan_plain::<N>(&x, q_lim, |k, q| found.push((k, q.to_bits())));
        found
    }

    /// The scan finds, for every dimension 1-6, exactly the fields whose per-field
    /// `Σ_i d_i (x_i − c_i)²` (in dimension order) is below the limit, with that `q` bit for
    /// bit, in ascending order — on the kernel this CPU runs and in plain code — and skips the
    /// padding lanes; so it does after a rebuild.
    #[test]
    fn the_blocked_scan_equals_a_per_field_loop_bit_for_bit() {
        let mut state = 11u64;
        let mut rnd = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for n in 1..=6 {
            // 70 and 130 fields: more than one 16-block chunk of the AVX scan.
            for nf in [1usize, 3, 4, 5, 13, 70, 130] {
                let centers: Vec<f64> = (0..nf * n).map(|_| 2.0 * rnd() - 1.0).collect();
                let diags: Vec<f64> = (0..nf * n).map(|_| 5.0 * rnd()).collect();
                let mut blocks = SmallBlocks::default();
                for k in 0..nf {
                    blocks.set(n, k, &centers[k * n..(k + 1) * n], &diags[k * n..(k + 1) * n]);
                }
                let mut rebuilt = SmallBlocks::default();
                rebuilt.rebuild(n, nf, &centers, &diags);
                assert_eq!(blocks, rebuilt);
                for _ in 0..50 {
                    let x: Vec<f64> = (0..n).map(|_| 2.0 * rnd() - 1.0).collect();
                    let q_lim = 4.0 * rnd();
                    let expected: Vec<(usize, u64)> = (0..nf)
                        .filter_map(|k| {
                            let mut q = 0.0;
                            for i in 0..n {
                                let t = x[i] - centers[k * n + i];
                                q += diags[k * n + i] * t * t;
                            }
                            (q < q_lim).then_some((k, q.to_bits()))
                        })
                        .collect();
                    let mut found = Vec::new();
                    blocks.scan(n, &x, q_lim, |k, q| found.push((k, q.to_bits())));
                    assert_eq!(found, expected, "n {n}, {nf} fields");
                    let mut collected = vec![(usize::MAX, 0.0)]; // appended after what is there
                    blocks.collect(n, &x, q_lim, &mut collected);
                    let collected: Vec<(usize, u64)> =
                        collected[1..].iter().map(|&(k, q)| (k, q.to_bits())).collect();
                    assert_eq!(collected, expected, "collect, n {n}, {nf} fields");
                    let plain = match n {
                        1 => plain::<1>(&blocks, &x, q_lim),
                        2 => plain::<2>(&blocks, &x, q_lim),
                        3 => plain::<3>(&blocks, &x, q_lim),
                        4 => plain::<4>(&blocks, &x, q_lim),
                        5 => plain::<5>(&blocks, &x, q_lim),
                        _ => plain::<6>(&blocks, &x, q_lim),
                    };
                    assert_eq!(plain, expected, "plain, n {n}, {nf} fields");
                }
            }
        }
    }
}
