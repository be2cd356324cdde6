//! The IDBD steps of a full metric's learned entries, 8 or 4 at a time (AVX-512, AVX).
//!
//! [`full_steps`](super::full_steps) calls [`StepRule::step`] once per entry `k ≤ l`
//! (`n(n+1)/2` of them per active field): the inner loop of a full-metric update. Here each
//! entry's gradient, curvature, candidate learning rate (cubic Taylor factor), clamps, step,
//! refusal test and trace are computed for consecutive entries of a row of `M` in vector
//! registers, with masks and blends in place of branches (`avx512::step_rows`,
//! `avx::step_rows`). Entries outside the common case — `|Δ| ≥ 0.05` (where
//! `StepRule::step` takes the exponential) and non-finite gradients, which make `Δ`
//! non-finite — are flagged, left untouched, and redone by `StepRule::step`
//! ([`redo_slow`]), so that function stays the one definition of the rule. Without AVX,
//! or below 4 inputs, `full_steps::<true>` itself runs.
//!
//! The result is bit for bit that of `full_steps::<true>`: the same IEEE operations in the
//! same order per entry, with the same NaN behaviour of every comparison, clamp and `max`
//! (`tests::lanes_match_the_scalar_rule_bit_for_bit`, both kernels, on random fields with
//! refusals, large `Δ`, zero entries and non-finite gradients). A change to
//! `StepRule::step` must be mirrored in both kernels; that test catches a divergence.
//!
//! Hand-written intrinsics rather than code left to the auto-vectoriser: rows of `M` are
//! short (`n − k` entries), so a vectorised loop runs mostly in its scalar remainder, and
//! a chunk of fixed-size arrays was compiled with most of its values spilled to the stack
//! (about 57 instructions per entry against about 16 with AVX).

use super::{Field, GradientTerms, LOG_ALPHA_MAX, LOG_ALPHA_MIN, MetricScratch, StepRule};

#[cfg(target_arch = "x86_64")]
mod avx;
#[cfg(target_arch = "x86_64")]
mod avx512;

/// `|Δ|` below which `StepRule::step` uses the cubic Taylor series of `exp(Δ)`.
const TAYLOR_LIMIT: f64 = 0.05;

use crate::simd::Simd as Kernel;

/// The fastest kernel for `n` inputs on this CPU: a row shorter than a register's lanes
/// runs on a narrower kernel.
fn best(n: usize) -> Kernel {
    #[cfg(test)]
    if tests::SCALAR_ONLY.get() {
        return Kernel::Scalar;
    }
    fit(Kernel::detect(), n)
}

/// `kernel`, or the next narrower one (which a CPU running `kernel` also runs) when `n` is
/// below its lanes.
fn fit(kernel: Kernel, n: usize) -> Kernel {
    #[cfg(target_arch = "x86_64")]
    match kernel {
        Kernel::Avx512 if n >= avx512::LANES => return Kernel::Avx512,
        Kernel::Avx512 | Kernel::Avx if n >= avx::LANES => return Kernel::Avx,
        _ => {}
    }
    let _ = (kernel, n);
    Kernel::Scalar
}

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
    let kernel = best(f.c.len());
    full_steps_with(kernel, f, dx, t, rule, buf);
}

/// [`full_steps_meta`] with the given kernel, which the CPU must support.
fn full_steps_with(
    kernel: Kernel,
    f: &mut Field,
    dx: &[f64],
    t: &GradientTerms,
    rule: &StepRule,
    buf: &mut MetricScratch,
) {
    let n = f.c.len();
    if kernel == Kernel::Scalar {
        f.metric.m_times(dx, &mut buf.mdx);
        super::full_steps::<true>(f, dx, t, rule, buf);
        super::apply_steps(f, &buf.dq);
        return;
    }
    #[cfg(target_arch = "x86_64")]
    {
        if kernel == Kernel::Avx512 {
            // The AVX kernel computes `M dx` itself.
            f.metric.m_times(dx, &mut buf.mdx);
        }
        let (m, d) = f.metric.m_and_d_mut();
        for l in 0..n {
            buf.d_ll[l] = d[l * n + l];
        }
        // The gradient's factors of column `l` alone, as `full_steps` groups them:
        // `2 dx_l` of `∂q/∂M_kl = 2 dx_l (M dx)_k` and `dw_dq·2·dx_l·dx_l` of `d2w`.
        for l in 0..n {
            buf.dx2[l] = 2.0 * dx[l];
            buf.dxx[l] = t.dw_dq * 2.0 * dx[l] * dx[l];
        }
        let (dx2, dxx) = (&buf.dx2[..], &buf.dxx[..]);
        let rows = Rows { n, dx, dx2, dxx, mdx: &buf.mdx, pen: &buf.pen, d_ll: &buf.d_ll };
        let (alpha, meta_h) = (&mut f.alpha, &mut f.meta_h);
        // SAFETY: `best` picked the kernel after detecting the CPU feature it
        // needs (the tests call only detected kernels too).
        #[allow(unsafe_code)]
        unsafe {
            match kernel {
                Kernel::Avx512 => avx512::step_rows(&rows, t, rule, m, alpha, meta_h),
                _ => avx::step_rows(&rows, t, rule, m, alpha, meta_h),
            }
        }
    }
}

/// The read-only inputs of the row loop, row-major `n × n` or length `n` (`dx`, `dx2`,
/// `dxx`, `mdx`, `d_ll`; `mdx = M dx` only for the AVX-512 kernel, the AVX kernel computes
/// it).
struct Rows<'a> {
    n: usize,
    dx: &'a [f64],
    /// `2 dx_l` (read by the AVX kernel).
    dx2: &'a [f64],
    /// `dw_dq·2·dx_l·dx_l` (read by the AVX kernel).
    dxx: &'a [f64],
    mdx: &'a [f64],
    pen: &'a [f64],
    d_ll: &'a [f64],
}

impl Rows<'_> {
    /// Panics unless every array holds an `n × n` (or `n`) matrix.
    fn check(&self, m: &[f64], alpha: &[f64], meta_h: &[f64], lanes: usize) {
        let n = self.n;
        assert!(n >= lanes);
        assert!(self.dx.len() >= n && self.d_ll.len() >= n && self.mdx.len() >= n);
        assert!(self.dx2.len() >= n && self.dxx.len() >= n);
        assert!(self.pen.len() >= n * n && m.len() >= n * n);
        assert!(alpha.len() >= n * n && meta_h.len() >= n * n);
    }
}

/// `(‖m_k‖², limit of the diagonal entry)` of row `k` (before its step).
#[inline(always)]
fn row_terms(m: &[f64], n: usize, k: usize, rule: &StepRule) -> (f64, f64) {
    let row_sq = m[k * n + k..k * n + n].iter().map(|v| v * v).sum();
    (row_sq, diagonal_limit(m, n, k, rule))
}

/// The step limit of the diagonal entry of row `k` (before its step).
#[inline(always)]
fn diagonal_limit(m: &[f64], n: usize, k: usize, rule: &StepRule) -> f64 {
    // The relative cap on the diagonal of a full `M` only with the guarded rules (see
    // `full_steps`).
    if rule.symmetric { rule.diagonal_limit(m[k * n + k]) } else { rule.max_step }
}

/// `((M dx)_k, ‖m_k‖²)` of row `k` (before its step), by their scalar definitions
/// (`Metric::m_times`, `full_steps`).
#[inline(always)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
fn row_scalar(m: &[f64], dx: &[f64], n: usize, k: usize) -> (f64, f64) {
    let row_sq = m[k * n + k..k * n + n].iter().map(|v| v * v).sum();
    (crate::metric::row_dot(m, dx, n, k), row_sq)
}

/// One chunk of `lanes` entries `(k, l..l + lanes)`; its lanes `0..skip` are left as they
/// are (below the diagonal, or done by the previous chunk); `first` holds the diagonal.
#[derive(Clone, Copy)]
struct Window {
    l: usize,
    skip: usize,
    first: bool,
}

/// The chunks of row `k` (`n ≥ lanes`). They end at column `n` when the row's first one,
/// reaching left of the diagonal into entries no chunk of this row touches, starts at a
/// column ≥ 0 (always for `n` a multiple of `lanes`): no two chunks overlap, so no load
/// waits for the store of a partly overlapping chunk. Else they start at the diagonal and
/// the last one is the row's last `lanes` columns.
#[inline(always)]
fn windows(n: usize, k: usize, lanes: usize) -> impl Iterator<Item = Window> {
    let chunks = (n - k).div_ceil(lanes);
    let aligned = lanes * chunks <= n;
    let start = if aligned { n - lanes * chunks } else { k };
    (0..chunks).map(move |c| {
        let (l0, first) = (start + c * lanes, c == 0);
        if aligned {
            Window { l: l0, skip: if first { k - l0 } else { 0 }, first }
        } else if l0 + lanes <= n {
            Window { l: l0, skip: 0, first }
        } else {
            Window { l: n - lanes, skip: l0 + lanes - n, first }
        }
    })
}

/// The lanes of chunk `w` of row `k` flagged in `mask` (their state untouched by the
/// kernel), by `StepRule::step`; `g`, `g2` are the chunk's gradients.
#[cold]
#[allow(clippy::too_many_arguments)] // the chunk's identity and the field's three arrays
fn redo_slow(
    rule: &StepRule,
    (k, n, w, diag_limit): (usize, usize, Window, f64),
    g: &[f64],
    g2: &[f64],
    mask: u32,
    m: &mut [f64],
    alpha: &mut [f64],
    meta_h: &mut [f64],
) {
    for i in (0..g.len()).filter(|i| mask & (1 << i) != 0) {
        let e = k * n + w.l + i;
        let limit = if w.l + i == k { diag_limit } else { rule.max_step };
        let h = Some(&mut meta_h[e]);
        m[e] -= rule.step(g[i], g2[i], limit, m[e], &mut alpha[e], h);
    }
}

#[cfg(test)]
mod tests {
    use super::super::full_steps;
    use super::*;
    use crate::metric::Metric;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;
    use std::cell::Cell;

    thread_local! {
        /// Makes `best` pick the scalar reference on this thread.
        pub(super) static SCALAR_ONLY: Cell<bool> = const { Cell::new(false) };
    }

    /// Whole models: an LWPR with full metrics and IDBD trained on the same samples through
    /// the vector kernels and through the scalar reference ends up identical.
    #[test]
    fn a_model_trained_with_the_kernels_equals_one_trained_with_the_scalar_rule() {
        use crate::lwpr::Steps;
        for (n, steps) in
            [(9, Steps::Reference), (9, Steps::Bounded), (9, Steps::Guarded), (5, Steps::Reference)]
        {
            let params = crate::LwprParams::new(n, 1)
                .init_d(0.5)
                .init_alpha(250.0)
                .w_gen(0.2)
                .diag_only(false)
                .meta(true)
                .meta_rate(250.0)
                .steps(steps);
            let train = |scalar: bool| {
                SCALAR_ONLY.set(scalar);
                let mut model = params.clone().build().unwrap();
                let mut rng = Pcg64::seed_from_u64(3);
                let mut yp = [0.0];
                for _ in 0..1500 {
                    let x: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
                    let y = (2.0 * x[0]).sin() * x[1] + 0.3 * x[2] * x[2];
                    model.update(&x, &[y], &mut yp).unwrap();
                }
                SCALAR_ONLY.set(false);
                model
            };
            let (fast, scalar) = (train(false), train(true));
            assert!(fast.n_fields()[0] > 1, "n = {n}: the metric must have moved fields");
            assert!(fast == scalar, "n = {n}, {steps:?}");
        }
    }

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

    /// The kernels this CPU supports at `n` inputs.
    fn kernels(n: usize) -> Vec<Kernel> {
        Kernel::available().into_iter().filter(|&k| fit(k, n) == k).collect()
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    /// The AVX kernel's `M dx` and `‖m_k‖²`, four rows at a time from transposed tiles,
    /// equal the scalar row sums bit for bit at every size and block, whatever lies below
    /// the diagonal (which neither reads).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn row_blocks_equal_the_row_sums_bit_for_bit() {
        if !Kernel::available().contains(&Kernel::Avx) {
            return;
        }
        let mut rng = Pcg64::seed_from_u64(11);
        let mut blocks = 0;
        for n in 4..=23 {
            for _ in 0..20 {
                let mut m = vec![0.0; n * n];
                for k in 0..n {
                    for l in 0..n {
                        m[k * n + l] = if l >= k {
                            special_or(&mut rng, 0.1, &[0.0, -0.0], -3.0, 1.0)
                        } else {
                            special_or(&mut rng, 0.3, &[f64::NAN], -1.0, 3.0)
                        };
                    }
                }
                let dx: Vec<f64> =
                    (0..n).map(|_| special_or(&mut rng, 0.1, &[0.0, -0.0], -2.0, 1.0)).collect();
                for k in (0..n).step_by(4).filter(|k| k + 4 <= n) {
                    // SAFETY: AVX is available (checked above).
                    #[allow(unsafe_code)]
                    let (v, sq) = unsafe { avx::row_block_values(&m, &dx, n, k) };
                    for i in 0..4 {
                        let (want_v, want_sq) = row_scalar(&m, &dx, n, k + i);
                        assert_eq!(v[i].to_bits(), want_v.to_bits(), "M dx, n {n}, row {}", k + i);
                        assert_eq!(
                            sq[i].to_bits(),
                            want_sq.to_bits(),
                            "‖m‖², n {n}, row {}",
                            k + i
                        );
                    }
                    blocks += 1;
                }
            }
        }
        assert!(blocks > 1000, "{blocks} blocks");
    }

    #[test]
    fn lanes_match_the_scalar_rule_bit_for_bit() {
        let mut rng = Pcg64::seed_from_u64(7);
        let (mut untouched, mut refused, mut refused_large, mut taken, mut taken_large) =
            (0usize, 0, 0, 0, 0);
        let mut runs = [0usize; 3];
        for trial in 0..3000 {
            let n = [1, 2, 3, 4, 5, 7, 8, 9, 13, 20][trial % 10];
            let f0 = random_field(&mut rng, n);
            let dx: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let t = random_terms(&mut rng);
            let rule = StepRule {
                meta: true,
                meta_rate: [0.0, 1.0, 250.0, 1e4][rng.random_range(0..4)],
                max_step: log_uniform(&mut rng, -4.0, 0.0).abs(),
                // The bounded rules' 0.3, a tight bound, none (the reference rules), or the
                // guarded rules (growth limited like a decrease).
                max_growth: [0.3, 0.05, f64::INFINITY, 0.3][rng.random_range(0..4)],
                symmetric: rng.random_range(0..4) == 0,
                // The reference rules' limit on Δ ln α, or none.
                max_log_step: [0.1, 20.0][rng.random_range(0..2)],
            };
            let mut buf = MetricScratch::new(n, n * n);
            f0.metric.m_times(&dx, &mut buf.mdx);
            if t.pen_scale != 0.0 {
                f0.metric.md_upper(&mut buf.pen);
            }
            let mut buf_ref = buf.clone();
            let mut reference = f0.clone();
            full_steps::<true>(&mut reference, &dx, &t, &rule, &mut buf_ref);
            // The reference leaves the steps to its caller.
            let m_ref = reference.metric.m_mut();
            for k in 0..n {
                for l in k..n {
                    m_ref[k * n + l] -= buf_ref.dq[k * n + l];
                }
            }
            // Every kernel this CPU runs at this `n` (the fastest is what `update` uses).
            for kernel in kernels(n) {
                let mut fast = f0.clone();
                full_steps_with(kernel, &mut fast, &dx, &t, &rule, &mut buf.clone());
                let what = format!("{kernel:?}, trial {trial}");
                assert_eq!(bits(fast.metric.m()), bits(reference.metric.m()), "M, {what}");
                assert_eq!(bits(&fast.alpha), bits(&reference.alpha), "alpha, {what}");
                assert_eq!(bits(&fast.meta_h), bits(&reference.meta_h), "h, {what}");
                runs[kernel as usize] += 1;
            }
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
        // Each kernel the CPU has ran on most trials.
        for kernel in kernels(20) {
            assert!(runs[kernel as usize] > 1000, "{kernel:?} ran {} times", runs[kernel as usize]);
        }
        let counts = [untouched, refused, refused_large, taken, taken_large];
        assert!(
            counts.iter().all(|&c| c > 500),
            "untouched, refused (small, large Δ), taken (small, large Δ): {counts:?}"
        );
    }
}
