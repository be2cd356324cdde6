//! The `O(n³)` products of a full metric's upper-triangular `M` (row-major, `n × n`, zeros
//! below the diagonal): `D = MᵀM` and the upper triangle of `M D`.
//!
//! Tight kernels written by hand: they run once per active field and update and are most
//! of the cost of a full-metric update. Each output row is produced four columns at a time
//! with the four partial sums held in registers (one load per multiply-add instead of a
//! load and a store), and every sum runs in ascending order of its index, exactly as a
//! plain dot product would, so the results do not depend on the blocking.
//!
//! A row starts at the multiple of four at or below its first needed column. The extra
//! leading entries are still exact: every term they add beyond their own sum is a product
//! with a zero of `M` below its diagonal.
//!
//! Both products are compiled for AVX2/AVX as well and picked at run time (`multiversion`):
//! wider registers, same operations in the same order (Rust never fuses a multiply and an
//! add into an FMA on its own), so the same bits on every machine.

use multiversion::multiversion;

/// `out[c] = Σ_j a(j) · b[(j0 + j)·n + c]` for `c ∈ c0..n`, `j ∈ 0..count`, summed in
/// ascending `j`; `a(j) = a[a0 + j·a_stride]`. Columns go in blocks of 8, then 4, then 1.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // one kernel serving two products with different strides
fn combine_rows(
    a: &[f64],
    a0: usize,
    a_stride: usize,
    count: usize,
    b: &[f64],
    j0: usize,
    n: usize,
    c0: usize,
    out: &mut [f64],
) {
    if count == 0 {
        out[c0..n].fill(0.0);
        return;
    }
    // Every index `block` reads is below these bounds, checked once here.
    assert!(a0 + (count - 1) * a_stride < a.len());
    assert!((j0 + count) * n <= b.len());
    let out = &mut out[..n];
    let mut c = c0;
    while c + 8 <= n {
        out[c..c + 8].copy_from_slice(&block::<8>(a, a0, a_stride, count, b, j0, n, c));
        c += 8;
    }
    if c + 4 <= n {
        out[c..c + 4].copy_from_slice(&block::<4>(a, a0, a_stride, count, b, j0, n, c));
        c += 4;
    }
    while c < n {
        out[c] = block::<1>(a, a0, a_stride, count, b, j0, n, c)[0];
        c += 1;
    }
}

/// Columns `c..c + B` of [`combine_rows`], with the `B` partial sums in registers.
#[inline(always)]
#[allow(unsafe_code, clippy::too_many_arguments)]
fn block<const B: usize>(
    a: &[f64],
    a0: usize,
    a_stride: usize,
    count: usize,
    b: &[f64],
    j0: usize,
    n: usize,
    c: usize,
) -> [f64; B] {
    debug_assert!(count > 0 && c + B <= n);
    debug_assert!(a0 + (count - 1) * a_stride < a.len() && (j0 + count) * n <= b.len());
    let (ap, bp) = (a.as_ptr(), b.as_ptr());
    let mut acc = [0.0; B];
    for j in 0..count {
        // SAFETY: a0 + j·a_stride ≤ a0 + (count − 1)·a_stride < a.len(), asserted by the
        // caller (`combine_rows`), the only one.
        let aj = unsafe { *ap.add(a0 + j * a_stride) };
        // SAFETY: (j0 + j)·n + c + B ≤ (j0 + count − 1)·n + n ≤ b.len() since c + B ≤ n
        // (the caller's loop bounds) and the caller's assertion; f64 has no invalid values
        // and `[f64; B]` the alignment of f64.
        let row = unsafe { &*bp.add((j0 + j) * n + c).cast::<[f64; B]>() };
        for t in 0..B {
            acc[t] += aj * row[t];
        }
    }
    acc
}

/// `d = MᵀM` (all `n × n` entries). `D_il = Σ_{k ≤ i} M_ki M_kl`, in ascending `k`.
#[multiversion(targets("x86_64+avx2", "x86_64+avx"))]
pub(crate) fn gram_upper_tri(m: &[f64], n: usize, d: &mut [f64]) {
    let (m, d) = (&m[..n * n], &mut d[..n * n]);
    for i in 0..n {
        let c0 = i - i % 4;
        combine_rows(m, i, n, i + 1, m, 0, n, c0, &mut d[i * n..(i + 1) * n]);
    }
    for i in 0..n {
        for c in 0..i - i % 4 {
            d[i * n + c] = d[c * n + i];
        }
    }
}

/// `out[k·n + l] = (M D)_kl = Σ_{j ≥ k} M_kj D_jl` for `l ≥ k`, in ascending `j` (`D`
/// symmetric). Entries of `out` below the diagonal are overwritten with meaningless values.
#[multiversion(targets("x86_64+avx2", "x86_64+avx"))]
pub(crate) fn tri_times_sym_upper(m: &[f64], d: &[f64], n: usize, out: &mut [f64]) {
    let (m, d, out) = (&m[..n * n], &d[..n * n], &mut out[..n * n]);
    for k in 0..n {
        let c0 = k - k % 4;
        combine_rows(m, k * n + k, 1, n - k, d, k, n, c0, &mut out[k * n..(k + 1) * n]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    fn random_upper(n: usize, rng: &mut Pcg64) -> Vec<f64> {
        let mut m = vec![0.0; n * n];
        for k in 0..n {
            for l in k..n {
                m[k * n + l] = rng.random_range(-2.0..2.0);
            }
        }
        m
    }

    /// The textbook triple loops, summed in the same order.
    fn naive_gram(m: &[f64], n: usize) -> Vec<f64> {
        let mut d = vec![0.0; n * n];
        for i in 0..n {
            for l in 0..n {
                let mut s = 0.0;
                for k in 0..=i.min(l) {
                    s += m[k * n + i] * m[k * n + l];
                }
                d[i * n + l] = s;
            }
        }
        d
    }

    #[test]
    fn gram_and_product_equal_the_textbook_loops_bit_for_bit() {
        let mut rng = Pcg64::seed_from_u64(7);
        for n in 1..=23 {
            let m = random_upper(n, &mut rng);
            let mut d = vec![f64::NAN; n * n];
            gram_upper_tri(&m, n, &mut d);
            assert_eq!(d, naive_gram(&m, n), "n = {n}");
            let mut md = vec![f64::NAN; n * n];
            tri_times_sym_upper(&m, &d, n, &mut md);
            for k in 0..n {
                for l in k..n {
                    let mut s = 0.0;
                    for j in k..n {
                        s += m[k * n + j] * d[j * n + l];
                    }
                    assert_eq!(md[k * n + l], s, "n = {n}, ({k}, {l})");
                }
            }
        }
    }
}
