//! The IDBD steps of a full metric's learned entries, [`LANES`] entries at a time.
//!
//! [`full_steps`](super::full_steps) calls [`StepRule::step`] once per entry `k ≤ l`
//! (`n(n+1)/2` of them per active field): the inner loop of a full-metric update. Here each
//! entry's gradient, curvature, candidate learning rate (cubic Taylor factor), clamps, step,
//! refusal test and trace are computed for a fixed-width chunk of entries with selects in
//! place of branches, so the compiler vectorises the chunk. Entries outside the common case
//! — `|Δ| ≥ 0.05` (where `StepRule::step` takes the exponential) and non-finite gradients,
//! which make `Δ` non-finite — are flagged and redone by `StepRule::step` from their
//! untouched state, so that function stays the one definition of the rule.
//!
//! The result is bit for bit that of `full_steps::<true>`: the same IEEE operations in the
//! same order per entry (Rust never fuses a multiply and an add on its own), whatever the
//! vector width `multiversion` picks (`tests::lanes_match_the_scalar_rule_bit_for_bit`).
//! A change to `StepRule::step` must be mirrored in [`lane_steps`]; that test catches a
//! divergence.

use super::{Field, GradientTerms, LOG_ALPHA_MAX, LOG_ALPHA_MIN, MetricScratch, StepRule};
use multiversion::multiversion;

/// Entries per chunk: one AVX2 register of `f64`.
const LANES: usize = 4;

/// `|Δ|` below which `StepRule::step` uses the cubic Taylor series of `exp(Δ)`.
const TAYLOR_LIMIT: f64 = 0.05;

/// The per-entry inputs of `W` consecutive entries of row `k` (entries `l = k + j`).
#[derive(Clone, Copy)]
struct Chunk<const W: usize> {
    /// `dx_l`.
    dx: [f64; W],
    /// `M_kl`.
    m: [f64; W],
    /// `(M D)_kl`, zero without penalty.
    pen: [f64; W],
    /// `D_ll`.
    d_ll: [f64; W],
    /// Step limit (`StepRule::diagonal_limit` on the diagonal unless one-sided).
    limit: [f64; W],
    alpha: [f64; W],
    h: [f64; W],
}

/// What [`lane_steps`] computed for a chunk.
struct Steps<const W: usize> {
    g: [f64; W],
    g2: [f64; W],
    /// `M_kl` after the step.
    m: [f64; W],
    alpha: [f64; W],
    h: [f64; W],
    /// Redo with `StepRule::step` (the other results of this lane are not used).
    slow: [bool; W],
}

/// The constants of one row `k`: `(M dx)_k` and `‖m_k‖²` (row `k` of `M`).
#[derive(Clone, Copy)]
struct Row {
    mdx_k: f64,
    row_sq: f64,
}

/// `StepRule::step` with IDBD for every lane of a chunk, the exponential branch replaced
/// by a flag.
#[inline(always)]
fn lane_steps<const W: usize>(
    t: &GradientTerms,
    rule: &StepRule,
    row: Row,
    c: &Chunk<W>,
) -> Steps<W> {
    let (alpha_min, alpha_max) = (LOG_ALPHA_MIN.exp(), LOG_ALPHA_MAX.exp());
    let mut s = Steps {
        g: [0.0; W],
        g2: [0.0; W],
        m: [0.0; W],
        alpha: [0.0; W],
        h: [0.0; W],
        slow: [false; W],
    };
    for i in 0..W {
        // The gradient and curvature of `full_steps::<true>`, term for term.
        let (dxl, mkl) = (c.dx[i], c.m[i]);
        let dq = 2.0 * dxl * row.mdx_k;
        let dw = t.dw_dq * dq;
        let g = t.transient * (t.dj_dw * dw + t.pen_scale * 4.0 * c.pen[i]);
        let d2w = t.d2w_dq2 * dq * dq + t.dw_dq * 2.0 * dxl * dxl;
        let pen2 = 4.0 * (c.d_ll[i] + row.row_sq + mkl * mkl);
        let g2 = t.transient * (t.dj_dw * d2w + t.d2j_dw2 * dw * dw + t.pen_scale * pen2);
        // `StepRule::step` with `h`: the Taylor factor always, `exp` left to the slow path.
        let delta = -rule.meta_rate * g * c.h[i];
        let factor = 1.0 + delta * (1.0 + delta * (0.5 + delta / 6.0));
        let alpha = (c.alpha[i] * factor).clamp(alpha_min, alpha_max);
        let step = alpha * g;
        let shrink = if !rule.one_sided {
            step.abs()
        } else if mkl == 0.0 {
            -step.abs()
        } else {
            step * mkl.signum()
        };
        let refused = shrink > c.limit[i];
        let decay = if g2.is_finite() { (1.0 - alpha * g2).max(0.0) } else { 0.0 };
        s.g[i] = g;
        s.g2[i] = g2;
        s.alpha[i] = if refused { alpha * 0.5 } else { alpha };
        s.h[i] = if refused { c.h[i] } else { c.h[i] * decay - step };
        s.m[i] = mkl - if refused { 0.0 } else { step };
        // Also true for a non-finite `g` (then `Δ` is ±∞ or NaN).
        s.slow[i] = !(delta.abs() < TAYLOR_LIMIT);
    }
    s
}

/// `full_steps::<true>` computed chunk by chunk, each step applied to `M` at once (the
/// gradients need `M` before this step only through `buf.pen`, `buf.mdx`, `D` and the row's
/// `‖m_k‖²`, all computed before its entries change). The caller refreshes `D`.
pub(super) fn full_steps_meta(
    f: &mut Field,
    dx: &[f64],
    t: &GradientTerms,
    rule: &StepRule,
    buf: &mut MetricScratch,
) {
    let n = f.c.len();
    let (m, d) = f.metric.m_and_d_mut();
    for l in 0..n {
        buf.d_ll[l] = d[l * n + l];
    }
    let rows = Rows { n, dx, mdx: &buf.mdx, pen: &buf.pen, d_ll: &buf.d_ll };
    step_rows(&rows, t, rule, m, &mut f.alpha, &mut f.meta_h);
}

/// The read-only inputs of [`step_rows`].
struct Rows<'a> {
    n: usize,
    dx: &'a [f64],
    mdx: &'a [f64],
    pen: &'a [f64],
    d_ll: &'a [f64],
}

/// The row slices of one row `k` of every per-entry array, from its diagonal entry on.
struct RowSlices<'a> {
    dx: &'a [f64],
    pen: &'a [f64],
    d_ll: &'a [f64],
    m: &'a mut [f64],
    alpha: &'a mut [f64],
    h: &'a mut [f64],
}

#[multiversion(targets("x86_64+avx2", "x86_64+avx"))]
fn step_rows<'a>(
    r: &Rows<'a>,
    t: &GradientTerms,
    rule: &StepRule,
    m: &mut [f64],
    alpha: &mut [f64],
    meta_h: &mut [f64],
) {
    let n = r.n;
    for k in 0..n {
        let (start, end) = (k * n + k, (k + 1) * n);
        let mut s = RowSlices {
            dx: &r.dx[k..n],
            pen: &r.pen[start..end],
            d_ll: &r.d_ll[k..n],
            m: &mut m[start..end],
            alpha: &mut alpha[start..end],
            h: &mut meta_h[start..end],
        };
        let row = Row { mdx_k: r.mdx[k], row_sq: s.m.iter().map(|v| v * v).sum() };
        let len = n - k;
        let mut j = 0;
        while j + LANES <= len {
            chunk_at::<LANES>(&mut s, j, t, rule, row);
            j += LANES;
        }
        // The rest one entry at a time: a variable-length chunk would cost a `memcpy` call
        // per array.
        while j < len {
            chunk_at::<1>(&mut s, j, t, rule, row);
            j += 1;
        }
    }
}

/// Entries `j..j + W` of a row.
#[inline(always)]
fn chunk_at<const W: usize>(
    s: &mut RowSlices<'_>,
    j: usize,
    t: &GradientTerms,
    rule: &StepRule,
    row: Row,
) {
    let window = j..j + W;
    let arr = |v: &[f64]| -> [f64; W] { v[window.clone()].try_into().expect("W entries") };
    let mut c = Chunk {
        dx: arr(s.dx),
        m: arr(s.m),
        pen: arr(s.pen),
        d_ll: arr(s.d_ll),
        limit: [rule.max_step; W],
        alpha: arr(s.alpha),
        h: arr(s.h),
    };
    if j == 0 && !rule.one_sided {
        c.limit[0] = rule.diagonal_limit(c.m[0]);
    }
    let out = lane_steps(t, rule, row, &c);
    s.m[window.clone()].copy_from_slice(&out.m);
    s.alpha[window.clone()].copy_from_slice(&out.alpha);
    s.h[window.clone()].copy_from_slice(&out.h);
    if out.slow.iter().any(|&v| v) {
        for i in 0..W {
            if out.slow[i] {
                // From the entry's state before this step.
                let (e, h) = (j + i, &mut s.h[j + i]);
                *h = c.h[i];
                s.alpha[e] = c.alpha[i];
                let step =
                    rule.step(out.g[i], out.g2[i], c.limit[i], c.m[i], &mut s.alpha[e], Some(h));
                s.m[e] = c.m[i] - step;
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
