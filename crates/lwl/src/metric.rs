//! The distance metric of a receptive field, `D = MᵀM` with `M` upper triangular.
//!
//! Learning happens on `M` (so `D` stays positive semi-definite); `D` is kept alongside and
//! refreshed after every change of `M`. A diagonal metric stores only the `n` diagonal
//! entries, so its quadratic form costs `O(n)` and never touches an `n×n` matrix.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// A distance metric, diagonal or full.
///
/// ```
/// use lwl::Metric;
/// let m = Metric::diagonal(&[4.0, 9.0]).unwrap();
/// assert_eq!(m.quad(&[1.0, 1.0]), 13.0);
/// let f = Metric::full(&[4.0, 1.0, 1.0, 9.0], 2).unwrap();
/// assert!((f.quad(&[1.0, 1.0]) - 15.0).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metric {
    n: usize,
    diag: bool,
    /// Diagonal: the `n` entries `M_ii`. Full: `n×n` row-major, zero below the diagonal.
    m: Vec<f64>,
    /// Diagonal: the `n` entries `D_ii = M_ii²`. Full: `n×n` row-major, symmetric.
    d: Vec<f64>,
}

/// A cost function's penalty on the metric, `γ P(D)`: the RFWR paper's `P = Σ_ij D_ij²`
/// (eq. 12), or with `trace` the trace `P = tr D = Σ_kl M_kl²`. For a diagonal metric the
/// trace costs the same however a given `Σ D_ii` is split between inputs, where eq. 12's sum
/// of squares is smallest at an equal split.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Penalty {
    /// `γ`.
    pub gamma: f64,
    /// Whether `P` is the trace (else eq. 12's sum of squares).
    pub trace: bool,
}

impl Penalty {
    /// Eq. 12's `γ Σ_ij D_ij²`.
    pub fn squares(gamma: f64) -> Self {
        Penalty { gamma, trace: false }
    }

    /// `P(D)` (without `γ`).
    pub fn p(&self, m: &Metric) -> f64 {
        if self.trace { m.trace() } else { m.sum_sq() }
    }

    /// The penalty term `γ P(D)`.
    pub fn value(&self, m: &Metric) -> f64 {
        self.gamma * self.p(m)
    }

    /// `∂P/∂M` (without `γ`) for the learned entries, in the layout of [`Metric::m`].
    pub fn dp_dm(&self, m: &Metric, out: &mut [f64]) {
        if self.trace { m.dtrace_dm(out) } else { m.dsum_sq_dm(out) }
    }

    /// `∂²P/∂M_kl²` (without `γ`) for the learned entries.
    pub fn d2p_dm2(&self, m: &Metric, out: &mut [f64]) {
        if self.trace { m.d2trace_dm2(out) } else { m.d2sum_sq_dm2(out) }
    }
}

impl Metric {
    /// A diagonal metric from the diagonal of `D` (all entries must be positive and finite).
    pub fn diagonal(d_diag: &[f64]) -> Result<Metric> {
        if d_diag.is_empty() {
            return Err(Error::invalid_param("init_d", "[]", "needs at least one entry"));
        }
        if let Some(v) = d_diag.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
            return Err(Error::invalid_param(
                "init_d",
                v,
                "diagonal entries must be finite and > 0",
            ));
        }
        Ok(Metric {
            n: d_diag.len(),
            diag: true,
            m: d_diag.iter().map(|v| v.sqrt()).collect(),
            d: d_diag.to_vec(),
        })
    }

    /// A full metric from a symmetric positive-definite `n×n` matrix `D` (row-major);
    /// `M` is its Cholesky factor.
    pub fn full(d: &[f64], n: usize) -> Result<Metric> {
        if n == 0 || d.len() != n * n {
            return Err(Error::DimensionMismatch { what: "init_d", expected: n * n, got: d.len() });
        }
        if let Some(v) = d.iter().find(|v| !v.is_finite()) {
            return Err(Error::invalid_param("init_d", v, "entries must be finite"));
        }
        for i in 0..n {
            for j in 0..i {
                let (a, b) = (d[i * n + j], d[j * n + i]);
                if (a - b).abs() > 1e-12 * (1.0 + a.abs().max(b.abs())) {
                    return Err(Error::invalid_param("init_d", a, "matrix must be symmetric"));
                }
            }
        }
        let m = cholesky_upper(d, n)
            .ok_or_else(|| Error::invalid_param("init_d", "matrix", "must be positive definite"))?;
        let mut metric = Metric { n, diag: false, m, d: vec![0.0; n * n] };
        metric.refresh_d();
        Ok(metric)
    }

    /// `d0·I`, diagonal or full.
    pub fn scaled_identity(n: usize, d0: f64, diag: bool) -> Result<Metric> {
        let dd = vec![d0; n];
        let m = Metric::diagonal(&dd)?;
        Ok(if diag { m } else { m.to_full() })
    }

    /// The same metric in full storage.
    pub fn to_full(&self) -> Metric {
        if !self.diag {
            return self.clone();
        }
        let n = self.n;
        let mut m = vec![0.0; n * n];
        for i in 0..n {
            m[i * n + i] = self.m[i];
        }
        let mut out = Metric { n, diag: false, m, d: vec![0.0; n * n] };
        out.refresh_d();
        out
    }

    /// Input dimension.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Whether only the diagonal is stored and learned.
    pub fn is_diagonal(&self) -> bool {
        self.diag
    }

    /// The stored entries of `M` (see the struct docs for the layout).
    pub fn m(&self) -> &[f64] {
        &self.m
    }

    /// The stored entries of `D` (see the struct docs for the layout).
    pub fn d(&self) -> &[f64] {
        &self.d
    }

    /// Mutable access to `M`; call [`Metric::refresh_d`] afterwards.
    pub fn m_mut(&mut self) -> &mut [f64] {
        &mut self.m
    }

    /// Both stored matrices at once (for learners that read `D` while changing `M`); call
    /// [`Metric::refresh_d`] after changing `M`.
    pub fn m_and_d_mut(&mut self) -> (&mut [f64], &[f64]) {
        (&mut self.m, &self.d)
    }

    /// The `n` entries `M_ii` and `D_ii` of a diagonal metric, both writable: a learner that
    /// changes `M_ii` sets `D_ii = M_ii²` itself (what [`Metric::refresh_d`] computes) in the
    /// same pass. Empty slices for a full metric.
    #[inline]
    pub(crate) fn diagonal_mut(&mut self) -> (&mut [f64], &mut [f64]) {
        if self.diag { (&mut self.m, &mut self.d) } else { (&mut [], &mut []) }
    }

    /// `D_ij` for any `i, j`.
    #[inline]
    pub fn d_at(&self, i: usize, j: usize) -> f64 {
        if self.diag { if i == j { self.d[i] } else { 0.0 } } else { self.d[i * self.n + j] }
    }

    /// Recomputes `D = MᵀM` after `M` changed.
    pub fn refresh_d(&mut self) {
        let n = self.n;
        if self.diag {
            for (d, m) in self.d.iter_mut().zip(&self.m) {
                *d = m * m;
            }
            return;
        }
        crate::tri::gram_upper_tri(&self.m, n, &mut self.d);
    }

    /// `out[k·n + l] = (M D)_kl` for `l ≥ k` (entries below the diagonal are overwritten
    /// with meaningless values). `4 M D` is the gradient of the penalty `Σ_ij D_ij²` with
    /// respect to `M`. Full metrics only.
    pub fn md_upper(&self, out: &mut [f64]) {
        let n = self.n;
        debug_assert!(!self.diag);
        crate::tri::tri_times_sym_upper(&self.m, &self.d, n, out);
    }

    /// The quadratic form `dxᵀ D dx`.
    #[inline]
    pub fn quad(&self, dx: &[f64]) -> f64 {
        self.quad_limited(dx, f64::INFINITY)
    }

    /// The quadratic form `dxᵀ D dx`, or any value `> limit` as soon as the partial sum
    /// proves it exceeds `limit` (the sum of squares of `M dx` only grows).
    #[inline]
    pub fn quad_limited(&self, dx: &[f64], limit: f64) -> f64 {
        debug_assert_eq!(dx.len(), self.n);
        if self.diag {
            let mut q = 0.0;
            for (d, x) in self.d.iter().zip(dx) {
                q += d * x * x;
            }
            return q;
        }
        let n = self.n;
        let mut q = 0.0;
        let mut k = 0;
        // Four rows at a time (four independent sums in flight), each summed exactly as
        // `row_dot` does; testing the limit after every fourth row returns another value
        // above it, which is all the contract promises.
        while k + 4 <= n {
            for s in row_dots4(&self.m, dx, n, k) {
                q += s * s;
            }
            if q > limit {
                return q;
            }
            k += 4;
        }
        for k in k..n {
            let s = row_dot(&self.m, dx, n, k);
            q += s * s;
            if q > limit {
                return q;
            }
        }
        q
    }

    /// `dx = x − c` and the quadratic form `dxᵀ D dx`, fused in one pass for a diagonal
    /// metric; like [`Metric::quad_limited`], the result may stop early above `limit`
    /// (and `dx` is then only partly written).
    #[inline]
    pub fn quad_between(&self, x: &[f64], c: &[f64], limit: f64, dx: &mut [f64]) -> f64 {
        let n = self.n;
        let (x, c, dx) = (&x[..n], &c[..n], &mut dx[..n]);
        if self.diag {
            let d = &self.d[..n];
            let mut q = 0.0;
            for i in 0..n {
                let t = x[i] - c[i];
                dx[i] = t;
                q += d[i] * t * t;
            }
            return q;
        }
        for i in 0..n {
            dx[i] = x[i] - c[i];
        }
        self.quad_limited(dx, limit)
    }

    /// `out = M dx` (length `n`).
    pub fn m_times(&self, dx: &[f64], out: &mut [f64]) {
        let n = self.n;
        if self.diag {
            for i in 0..n {
                out[i] = self.m[i] * dx[i];
            }
            return;
        }
        let mut k = 0;
        while k + 4 <= n {
            out[k..k + 4].copy_from_slice(&row_dots4(&self.m, dx, n, k));
            k += 4;
        }
        for k in k..n {
            out[k] = row_dot(&self.m, dx, n, k);
        }
    }

    /// `out = D v` (length `n`).
    pub fn d_times(&self, v: &[f64], out: &mut [f64]) {
        let n = self.n;
        if self.diag {
            for i in 0..n {
                out[i] = self.d[i] * v[i];
            }
            return;
        }
        for i in 0..n {
            let row = &self.d[i * n..i * n + n];
            out[i] = row.iter().zip(v).map(|(a, b)| a * b).sum();
        }
    }

    /// `ln det D = 2 Σ ln |M_ii|` (exact, because `M` is triangular).
    pub fn log_det(&self) -> f64 {
        let n = self.n;
        (0..n)
            .map(|i| if self.diag { self.m[i] } else { self.m[i * n + i] })
            .map(|v| 2.0 * v.abs().ln())
            .sum()
    }

    /// `tr D = Σ_kl M_kl²`.
    pub fn trace(&self) -> f64 {
        let n = self.n;
        if self.diag { self.d.iter().sum() } else { (0..n).map(|i| self.d[i * n + i]).sum() }
    }

    /// `∂(tr D)/∂M_kl = 2 M_kl` for the learned entries, in the layout of [`Metric::m`].
    pub fn dtrace_dm(&self, out: &mut [f64]) {
        self.for_stored(out, |m| 2.0 * m);
    }

    /// `∂²(tr D)/∂M_kl² = 2` for the learned entries.
    pub fn d2trace_dm2(&self, out: &mut [f64]) {
        self.for_stored(out, |_| 2.0);
    }

    /// `out[idx] = f(M[idx])` for the learned entries, 0 for the others.
    fn for_stored(&self, out: &mut [f64], f: impl Fn(f64) -> f64) {
        for (idx, (o, &m)) in out.iter_mut().zip(&self.m).enumerate() {
            *o = if self.is_learned(idx) { f(m) } else { 0.0 };
        }
    }

    /// `Σ_ij D_ij²`, the penalty of the cost functions.
    pub fn sum_sq(&self) -> f64 {
        self.d.iter().map(|v| v * v).sum()
    }

    /// `∂(Σ_ij D_ij²)/∂M_kl = 4 (M D)_kl` for the learned entries (diagonal, or `k ≤ l`),
    /// written into `out` in the layout of [`Metric::m`].
    pub fn dsum_sq_dm(&self, out: &mut [f64]) {
        let n = self.n;
        if self.diag {
            for i in 0..n {
                out[i] = 4.0 * self.m[i] * self.d[i];
            }
            return;
        }
        for k in 0..n {
            for l in 0..n {
                out[k * n + l] = if l < k {
                    0.0
                } else {
                    // D is symmetric: row l of D is its column l, contiguous in memory.
                    let (m_row, d_row) =
                        (&self.m[k * n + k..(k + 1) * n], &self.d[l * n + k..(l + 1) * n]);
                    4.0 * m_row.iter().zip(d_row).map(|(a, b)| a * b).sum::<f64>()
                };
            }
        }
    }

    /// `∂²(Σ_ij D_ij²)/∂M_kl² = 4 (D_ll + Σ_j M_kj² + M_kl²)` for the learned entries.
    pub fn d2sum_sq_dm2(&self, out: &mut [f64]) {
        let n = self.n;
        if self.diag {
            for i in 0..n {
                out[i] = 12.0 * self.d[i];
            }
            return;
        }
        for k in 0..n {
            let row_sq: f64 = (k..n).map(|j| self.m[k * n + j].powi(2)).sum();
            for l in 0..n {
                out[k * n + l] = if l < k {
                    0.0
                } else {
                    4.0 * (self.d[l * n + l] + row_sq + self.m[k * n + l].powi(2))
                };
            }
        }
    }

    /// `∂q/∂M_kl` for `q = dxᵀ D dx`: `2 dx_l (M dx)_k`, given `mdx = M dx`.
    #[inline]
    pub fn dq_dm(&self, dx: &[f64], mdx: &[f64], out: &mut [f64]) {
        let n = self.n;
        if self.diag {
            for i in 0..n {
                out[i] = 2.0 * dx[i] * mdx[i];
            }
            return;
        }
        for k in 0..n {
            for l in 0..n {
                out[k * n + l] = if l < k { 0.0 } else { 2.0 * dx[l] * mdx[k] };
            }
        }
    }

    /// Number of stored entries of `M` (and of the gradient buffers).
    pub fn storage_len(&self) -> usize {
        self.m.len()
    }

    /// Whether stored index `idx` is a learned entry (diagonal, or upper triangle).
    #[inline]
    pub fn is_learned(&self, idx: usize) -> bool {
        self.diag || idx % self.n >= idx / self.n
    }

    /// `(k, l)` of stored index `idx`.
    #[inline]
    pub fn index_kl(&self, idx: usize) -> (usize, usize) {
        if self.diag { (idx, idx) } else { (idx / self.n, idx % self.n) }
    }

    /// Largest `|M_kl|` (NaN entries are skipped; 0 if there is no other).
    ///
    /// ```
    /// use lwl::Metric;
    /// let m = Metric::full(&[4.0, 0.0, 0.0, 9.0], 2).unwrap();
    /// assert_eq!(m.max_abs_m(), 3.0);
    /// ```
    pub fn max_abs_m(&self) -> f64 {
        max_abs(&self.m)
    }
}

/// Largest `|v_i|`, NaN entries skipped, 0 if there is none: [`Metric::max_abs_m`].
///
/// A maximum is exact, so any grouping gives the sequential fold's value: eight running
/// maxima (one AVX-512 or two AVX2 registers; the fold is one long dependency chain, n²
/// steps per full-metric update). `v > a` skips a NaN `v` as `max` does (`a` is never NaN)
/// and compiles to one `maxpd`.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl+avx2", "x86_64+avx2", "x86_64+avx"))]
fn max_abs(v: &[f64]) -> f64 {
    let chunks = v.chunks_exact(8);
    let rest = chunks.remainder();
    let mut acc = [0.0f64; 8];
    for c in chunks {
        for i in 0..8 {
            let v = c[i].abs();
            acc[i] = if v > acc[i] { v } else { acc[i] };
        }
    }
    let m = acc.iter().fold(0.0f64, |a, &b| a.max(b));
    rest.iter().fold(m, |a, b| a.max(b.abs()))
}

/// `(M dx)_k = Σ_(l ≥ k) M_kl dx_l` of an upper-triangular row-major `M`, summed in
/// ascending `l` (the one definition of this sum: the distance to a field and the metric
/// gradient must agree on it bit for bit).
#[inline]
pub(crate) fn row_dot(m: &[f64], dx: &[f64], n: usize, k: usize) -> f64 {
    let mut s = 0.0;
    for (a, x) in m[k * n + k..k * n + n].iter().zip(&dx[k..n]) {
        s += a * x;
    }
    s
}

/// `[row_dot(k + r)]` for `r` in `0..4`, the four sums interleaved (four independent
/// dependency chains instead of one): the same terms added in the same order per row.
#[inline]
fn row_dots4(m: &[f64], dx: &[f64], n: usize, k: usize) -> [f64; 4] {
    let len = n - k;
    let rows: [&[f64]; 4] = std::array::from_fn(|r| &m[(k + r) * n + k..][..len]);
    let x = &dx[k..][..len];
    let mut s = [0.0; 4];
    // Row `k + r` starts at its diagonal, column `k + r` (entry `r` of these slices).
    for j in 0..3 {
        for r in 0..=j {
            s[r] += rows[r][j] * x[j];
        }
    }
    for j in 3..len {
        for r in 0..4 {
            s[r] += rows[r][j] * x[j];
        }
    }
    s
}

/// Upper-triangular `M` with `MᵀM = D`, or `None` when `D` is not positive definite.
fn cholesky_upper(d: &[f64], n: usize) -> Option<Vec<f64>> {
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        for j in i..n {
            let mut s = d[i * n + j];
            for k in 0..i {
                s -= m[k * n + i] * m[k * n + j];
            }
            if i == j {
                if s.is_nan() || s <= 0.0 {
                    return None;
                }
                m[i * n + i] = s.sqrt();
            } else {
                m[i * n + j] = s / m[i * n + i];
            }
        }
    }
    Some(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_full(n: usize, seed: u64) -> Metric {
        let mut s = seed;
        let mut next = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let mut metric = Metric::scaled_identity(n, 1.0, false).unwrap();
        for k in 0..n {
            for l in k..n {
                metric.m_mut()[k * n + l] = if k == l { 1.0 + next() } else { next() };
            }
        }
        metric.refresh_d();
        metric
    }

    #[test]
    fn max_abs_m_is_the_sequential_fold() {
        for (n, seed) in [(1, 1), (2, 2), (3, 3), (5, 4), (7, 5), (20, 6)] {
            let mut m = random_full(n, seed);
            let fold = |m: &Metric| m.m().iter().fold(0.0, |a: f64, b| a.max(b.abs()));
            assert_eq!(m.max_abs_m().to_bits(), fold(&m).to_bits(), "n = {n}");
            // NaN entries are skipped by the fold, whatever their position.
            for k in 0..n.min(3) {
                m.m_mut()[k * n + n - 1] = f64::NAN;
                assert_eq!(m.max_abs_m().to_bits(), fold(&m).to_bits(), "n = {n}, NaN {k}");
            }
        }
        let mut all_nan = Metric::scaled_identity(2, 1.0, false).unwrap();
        all_nan.m_mut().fill(f64::NAN);
        assert_eq!(all_nan.max_abs_m(), 0.0);
    }

    #[test]
    fn cholesky_round_trip() {
        let a = random_full(4, 3);
        let b = Metric::full(a.d(), 4).unwrap();
        for (x, y) in a.m().iter().zip(b.m()) {
            assert!((x.abs() - y.abs()).abs() < 1e-10);
        }
    }

    #[test]
    fn row_products_are_the_textbook_sums_bit_for_bit() {
        for n in 1..=21 {
            let m = random_full(n, 100 + n as u64);
            let dx: Vec<f64> = (0..n).map(|i| ((i * 7919) % 13) as f64 / 3.0 - 2.0).collect();
            let (mut want_mdx, mut want_q) = (vec![0.0; n], 0.0);
            for k in 0..n {
                let mut s = 0.0;
                for l in k..n {
                    s += m.m()[k * n + l] * dx[l];
                }
                want_mdx[k] = s;
                want_q += s * s;
            }
            let mut mdx = vec![0.0; n];
            m.m_times(&dx, &mut mdx);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&mdx), bits(&want_mdx), "n = {n}");
            assert_eq!(m.quad(&dx).to_bits(), want_q.to_bits(), "n = {n}");
        }
    }

    #[test]
    fn quad_limited_never_understates() {
        let m = random_full(5, 9);
        let dx = [0.3, -1.0, 0.5, 2.0, -0.1];
        let q = m.quad(&dx);
        assert!(m.quad_limited(&dx, q / 2.0) > q / 2.0);
        assert_eq!(m.quad_limited(&dx, f64::INFINITY), q);
        let mut mdx = [0.0; 5];
        m.m_times(&dx, &mut mdx);
        assert!((mdx.iter().map(|v| v * v).sum::<f64>() - q).abs() < 1e-12);
    }

    #[test]
    fn gradients_match_finite_differences() {
        for (diag, trace) in [(true, false), (false, false), (true, true), (false, true)] {
            let pen = Penalty { gamma: 1.0, trace };
            let n = 3;
            let base =
                if diag { Metric::diagonal(&[1.5, 0.7, 2.2]).unwrap() } else { random_full(n, 5) };
            let dx = [0.4, -0.3, 0.8];
            let len = base.storage_len();
            let (mut g_pen, mut h_pen, mut g_q, mut mdx) =
                (vec![0.0; len], vec![0.0; len], vec![0.0; len], [0.0; 3]);
            pen.dp_dm(&base, &mut g_pen);
            pen.d2p_dm2(&base, &mut h_pen);
            base.m_times(&dx, &mut mdx);
            base.dq_dm(&dx, &mdx, &mut g_q);
            for idx in 0..len {
                if !base.is_learned(idx) {
                    continue;
                }
                let h = 1e-5;
                let eval = |delta: f64| {
                    let mut m = base.clone();
                    m.m_mut()[idx] += delta;
                    m.refresh_d();
                    (pen.p(&m), m.quad(&dx))
                };
                let (p1, q1) = eval(h);
                let (p0, q0) = eval(-h);
                let (pc, _) = eval(0.0);
                assert!(
                    ((p1 - p0) / (2.0 * h) - g_pen[idx]).abs() < 1e-5 * (1.0 + g_pen[idx].abs())
                );
                assert!(((q1 - q0) / (2.0 * h) - g_q[idx]).abs() < 1e-6);
                let fd2 = (p1 - 2.0 * pc + p0) / (h * h);
                assert!(
                    (fd2 - h_pen[idx]).abs() < 1e-3 * (1.0 + h_pen[idx].abs()),
                    "{fd2} {}",
                    h_pen[idx]
                );
            }
        }
    }

    #[test]
    fn log_det_matches_product() {
        let m = Metric::diagonal(&[2.0, 3.0]).unwrap();
        assert!((m.log_det() - 6f64.ln()).abs() < 1e-12);
        assert!((m.to_full().log_det() - 6f64.ln()).abs() < 1e-12);
    }

    #[test]
    fn rejects_bad_matrices() {
        assert!(Metric::diagonal(&[1.0, 0.0]).is_err());
        assert!(Metric::full(&[1.0, 2.0, 2.0, 1.0], 2).is_err());
        assert!(Metric::full(&[1.0, 0.5, 0.0, 1.0], 2).is_err());
        assert!(Metric::full(&[1.0, f64::NAN, f64::NAN, 1.0], 2).is_err());
    }
}
