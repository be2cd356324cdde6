//! One LWPR receptive field: its kernel, and the incremental locally weighted PLS regression
//! of Humanoids Table 2 (normalised projections, forgetting factor λ).

use crate::metric::Metric;
use serde::{Deserialize, Serialize};
use std::mem::offset_of;

/// One projection direction of a field's local PLS model, with the memory terms of the
/// regression (Table 2) and of the leave-one-out statistics (Table 3).
///
/// `#[repr(C)]`: the scalars lie in declaration order, so that the lane update moves the
/// runs [`Projection::RUN_SS`], [`Projection::RUN_W_SUM`] and [`Projection::RUN_H`] as
/// whole vectors (the serialised form is the declaration order either way).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct Projection {
    /// `u_r` (unnormalised: `u ← λu + w z res`); the projection uses `u/‖u‖`.
    pub(crate) u: Vec<f64>,
    /// `‖u_r‖`, cached.
    pub(crate) u_norm: f64,
    /// `SZ_r`.
    pub(crate) sz: Vec<f64>,
    /// `p_r = SZ_r / SS_r`, the regression of the inputs on `s_r`.
    pub(crate) p: Vec<f64>,
    /// `SS_r`.
    pub(crate) ss: f64,
    /// `SR_r`.
    pub(crate) sr: f64,
    /// `β_r = SR_r / SS_r`.
    pub(crate) beta: f64,
    /// `MSE_r` trace: forgetting sum of `w res_(r+1)²`.
    pub(crate) sse: f64,
    /// Forgetting sum of weights since the projection exists.
    pub(crate) w_sum: f64,
    /// Forgetting count of updates since the projection exists.
    pub(crate) n_data: f64,
    /// Forgetting sum of weights since the leave-one-out statistics started.
    pub(crate) stat_w: f64,
    /// `E_r`: forgetting sum of `w e_cv²`.
    pub(crate) e: f64,
    /// `H_r`.
    pub(crate) h: f64,
    /// `R_r`.
    pub(crate) r: f64,
    /// `T_r` (length `n`).
    pub(crate) t: Vec<f64>,
    /// `C_r` (length `n`).
    pub(crate) c: Vec<f64>,
}

/// Whether the `f64` members at byte offsets `offsets` follow one another in memory.
const fn consecutive(offsets: &[usize]) -> bool {
    let mut i = 1;
    while i < offsets.len() {
        if offsets[i] != offsets[i - 1] + size_of::<f64>() {
            return false;
        }
        i += 1;
    }
    true
}

impl Projection {
    /// Byte offset of the run `ss, sr, beta, sse`.
    pub(crate) const RUN_SS: usize = offset_of!(Projection, ss);
    /// Byte offset of the run `w_sum, n_data, stat_w, e`.
    pub(crate) const RUN_W_SUM: usize = offset_of!(Projection, w_sum);
    /// Byte offset of the run `h, r`.
    pub(crate) const RUN_H: usize = offset_of!(Projection, h);
}

const _: () = {
    type P = Projection;
    assert!(consecutive(&[
        offset_of!(P, ss),
        offset_of!(P, sr),
        offset_of!(P, beta),
        offset_of!(P, sse),
        offset_of!(P, w_sum),
        offset_of!(P, n_data),
        offset_of!(P, stat_w),
        offset_of!(P, e),
        offset_of!(P, h),
        offset_of!(P, r),
    ]));
    assert!(consecutive(&[
        offset_of!(Field, lambda),
        offset_of!(Field, w_sum),
        offset_of!(Field, n_data)
    ]));
    assert!(consecutive(&[
        offset_of!(Field, beta0),
        offset_of!(Field, sum_e2),
        offset_of!(Field, sum_e_cv2)
    ]));
};

impl Field {
    /// Byte offset of the run `lambda, w_sum, n_data`.
    pub(crate) const RUN_LAMBDA: usize = offset_of!(Field, lambda);
    /// Byte offset of the run `beta0, sum_e2, sum_e_cv2`.
    pub(crate) const RUN_BETA0: usize = offset_of!(Field, beta0);
}

impl Projection {
    pub(crate) fn new(n: usize, init_s2: f64) -> Self {
        Projection {
            u: vec![0.0; n],
            u_norm: 0.0,
            sz: vec![0.0; n],
            p: vec![0.0; n],
            ss: init_s2,
            sr: 0.0,
            beta: 0.0,
            sse: 0.0,
            w_sum: 0.0,
            n_data: 0.0,
            stat_w: 0.0,
            e: 0.0,
            h: 0.0,
            r: 0.0,
            t: vec![0.0; n],
            c: vec![0.0; n],
        }
    }

    /// Weighted mean squared residual after this projection.
    pub(crate) fn mse(&self) -> f64 {
        if self.w_sum > 0.0 { self.sse / self.w_sum } else { 0.0 }
    }

    /// `s = z·u/‖u‖` (0 while `u` is still zero).
    #[inline]
    pub(crate) fn project(&self, z: &[f64]) -> f64 {
        if self.u_norm > 0.0 { dot(z, &self.u) / self.u_norm } else { 0.0 }
    }
}

/// A receptive field of one output dimension (normalised units throughout).
///
/// `#[repr(C)]` for the runs [`Field::RUN_LAMBDA`] and [`Field::RUN_BETA0`] (see
/// [`Projection`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct Field {
    /// Centre `c`.
    pub(crate) c: Vec<f64>,
    /// Distance metric `D = MᵀM`.
    pub(crate) metric: Metric,
    /// Learning rate of each stored entry of `M`.
    pub(crate) alpha: Vec<f64>,
    /// IDBD trace `h` of each stored entry of `M` (empty without `meta`).
    pub(crate) meta_h: Vec<f64>,
    /// Forgetting factor λ of this field.
    pub(crate) lambda: f64,
    /// `W`: forgetting sum of weights (for the means).
    pub(crate) w_sum: f64,
    /// Forgetting count of updates.
    pub(crate) n_data: f64,
    /// Weighted mean of the inputs, `x_0`.
    pub(crate) x0: Vec<f64>,
    /// Weighted mean of the output, `β_0`.
    pub(crate) beta0: f64,
    /// Forgetting sums of `w e²` and `w e_cv²` of the last projection (transient detection).
    pub(crate) sum_e2: f64,
    /// See `sum_e2`.
    pub(crate) sum_e_cv2: f64,
    /// The PLS projections.
    pub(crate) proj: Vec<Projection>,
    /// Whether the field has seen enough data to take part in predictions.
    pub(crate) trustworthy: bool,
}

/// Per-update intermediate values the distance-metric update needs (preallocated).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub(crate) struct Trace {
    /// `z_(r-1)` for each projection, `r × n`.
    pub z: Vec<f64>,
    /// `s_r`.
    pub s: Vec<f64>,
    /// `res_r` (residual before projection `r`); `res[R]` is the final residual.
    pub res: Vec<f64>,
    /// Working vector of length `n`.
    pub work: Vec<f64>,
}

impl Trace {
    pub fn new(n: usize, max_proj: usize) -> Self {
        Trace {
            z: vec![0.0; n * max_proj],
            s: vec![0.0; max_proj],
            res: vec![0.0; max_proj + 1],
            work: vec![0.0; n],
        }
    }
}

/// The input dimension of a hot loop: known at compile time for the small dimensions where
/// loop overhead would dominate (the loops then unroll and lose their bounds checks), or at
/// run time. One generic body serves both.
pub(crate) trait Dim: Copy {
    /// The dimension.
    fn n(self) -> usize;
}

/// A compile-time dimension.
#[derive(Clone, Copy)]
pub(crate) struct Fixed<const N: usize>;

impl<const N: usize> Dim for Fixed<N> {
    #[inline(always)]
    fn n(self) -> usize {
        N
    }
}

/// A run-time dimension.
#[derive(Clone, Copy)]
pub(crate) struct Dynamic(pub usize);

impl Dim for Dynamic {
    #[inline(always)]
    fn n(self) -> usize {
        self.0
    }
}

/// Runs `$body` with `$d` bound to the [`Dim`] for `$n` (fixed for 1-4).
macro_rules! with_dim {
    ($n:expr, $d:ident => $body:expr) => {
        match $n {
            1 => {
                let $d = $crate::lwpr::field::Fixed::<1>;
                $body
            }
            2 => {
                let $d = $crate::lwpr::field::Fixed::<2>;
                $body
            }
            3 => {
                let $d = $crate::lwpr::field::Fixed::<3>;
                $body
            }
            4 => {
                let $d = $crate::lwpr::field::Fixed::<4>;
                $body
            }
            n => {
                let $d = $crate::lwpr::field::Dynamic(n);
                $body
            }
        }
    };
}
pub(crate) use with_dim;

impl Field {
    /// A new field at `c` with metric `metric` and `n_proj` projections.
    pub(crate) fn new(
        c: &[f64],
        metric: Metric,
        n_proj: usize,
        init_alpha: f64,
        meta: bool,
        init_lambda: f64,
        init_s2: f64,
    ) -> Self {
        let n = c.len();
        let len = metric.storage_len();
        Field {
            c: c.to_vec(),
            alpha: (0..len).map(|i| if metric.is_learned(i) { init_alpha } else { 0.0 }).collect(),
            meta_h: if meta { vec![0.0; len] } else { Vec::new() },
            metric,
            lambda: init_lambda,
            w_sum: 0.0,
            n_data: 0.0,
            x0: vec![0.0; n],
            beta0: 0.0,
            sum_e2: 0.0,
            sum_e_cv2: 0.0,
            proj: (0..n_proj).map(|_| Projection::new(n, init_s2)).collect(),
            trustworthy: false,
        }
    }

    /// Number of projections.
    pub(crate) fn n_proj(&self) -> usize {
        self.proj.len()
    }

    /// Projections used for prediction: the newest only once it has seen more than
    /// `2·n_in` samples.
    #[inline]
    pub(crate) fn n_used(&self) -> usize {
        let r = self.proj.len();
        if r > 1 && self.proj[r - 1].n_data <= 2.0 * self.c.len() as f64 { r - 1 } else { r }
    }

    /// Updates the means and the PLS regression with sample `(x, y)` of weight `w`
    /// (Humanoids Table 2), recording in `trace` what the metric update needs (the input
    /// residuals `z` only when `keep_z`: only the direction terms use them).
    #[cfg(test)]
    pub(crate) fn update_regression(
        &mut self,
        x: &[f64],
        y: f64,
        w: f64,
        keep_z: bool,
        trace: &mut Trace,
    ) {
        with_dim!(self.c.len(), d => self.update_regression_in(d, x, y, w, keep_z, trace))
    }

    #[inline(always)]
    pub(crate) fn update_regression_in<D: Dim>(
        &mut self,
        d: D,
        x: &[f64],
        y: f64,
        w: f64,
        keep_z: bool,
        trace: &mut Trace,
    ) {
        // The `mul_add`s (one rounding for a product and a sum) are the pairs the lane kernel
        // fuses (`lane_update.rs`), so that both give the same bits; elsewhere there is none.
        let n = d.n();
        let x = &x[..n];
        let lam = self.lambda;
        let w_new = lam * self.w_sum + w;
        let keep = lam * self.w_sum / w_new;
        let take = w / w_new;
        let x0 = &mut self.x0[..n];
        let z = &mut trace.work[..n];
        for i in 0..n {
            x0[i] = take.mul_add(x[i], keep * x0[i]);
            z[i] = x[i] - x0[i];
        }
        self.beta0 = take.mul_add(y, keep * self.beta0);
        self.w_sum = w_new;
        self.n_data = lam * self.n_data + 1.0;

        let mut res = y - self.beta0;
        let n_proj = self.proj.len();
        // The trace's slots zipped with the projections: no index checks inside the loop.
        let (t_res, t_s) = (&mut trace.res[..n_proj + 1], &mut trace.s[..n_proj]);
        let (t_last, t_res) = t_res.split_last_mut().expect("n_proj + 1 ≥ 1 slots");
        let t_z = if keep_z { &mut trace.z[..n_proj * n] } else { &mut [] };
        let mut t_z = t_z.chunks_exact_mut(n.max(1));
        for ((pj, t_res), t_s) in self.proj.iter_mut().zip(t_res).zip(t_s) {
            // Plain indexed loops over equal-length slices: no bounds checks, no memcpy calls.
            let (u, sz, p) = (&mut pj.u[..n], &mut pj.sz[..n], &mut pj.p[..n]);
            *t_res = res;
            let wres = w * res;
            if let Some(t_z) = t_z.next() {
                t_z.copy_from_slice(z);
            }
            let (mut norm2, mut zu) = (0.0, 0.0);
            for i in 0..n {
                let ui = wres.mul_add(z[i], lam * u[i]);
                u[i] = ui;
                norm2 = ui.mul_add(ui, norm2);
                zu = z[i].mul_add(ui, zu);
            }
            pj.u_norm = norm2.sqrt();
            let s = if pj.u_norm > 0.0 { zu / pj.u_norm } else { 0.0 };
            let ws = w * s;
            pj.ss = ws.mul_add(s, lam * pj.ss);
            pj.sr = ws.mul_add(res, lam * pj.sr);
            let inv_ss = 1.0 / pj.ss;
            pj.beta = pj.sr * inv_ss;
            let res_next = (-s).mul_add(pj.beta, res);
            pj.sse = (w * res_next).mul_add(res_next, lam * pj.sse);
            for i in 0..n {
                let szi = ws.mul_add(z[i], lam * sz[i]);
                sz[i] = szi;
                p[i] = szi * inv_ss;
                z[i] = (-s).mul_add(p[i], z[i]);
            }
            pj.w_sum = lam * pj.w_sum + w;
            pj.n_data = lam * pj.n_data + 1.0;
            *t_s = s;
            res = res_next;
        }
        *t_last = res;
        self.trustworthy = self.n_data > 2.0 * n as f64;
    }

    /// The local model's prediction at `x` with the first `r_used` projections; `z` is a
    /// working vector of length `n`. Calls `each(r, s_r)` for every projection used.
    #[inline]
    pub(crate) fn predict_local(
        &self,
        x: &[f64],
        r_used: usize,
        z: &mut [f64],
        each: impl FnMut(usize, f64),
    ) -> f64 {
        with_dim!(self.c.len(), d => self.predict_local_in(d, x, r_used, z, each))
    }

    #[inline(always)]
    fn predict_local_in<D: Dim>(
        &self,
        d: D,
        x: &[f64],
        r_used: usize,
        z: &mut [f64],
        mut each: impl FnMut(usize, f64),
    ) -> f64 {
        let n = d.n();
        let (x, x0, z) = (&x[..n], &self.x0[..n], &mut z[..n]);
        for i in 0..n {
            z[i] = x[i] - x0[i];
        }
        let mut y = self.beta0;
        for (r, pj) in self.proj[..r_used].iter().enumerate() {
            let s = pj.project(z);
            y += pj.beta * s;
            each(r, s);
            if r + 1 < r_used {
                let p = &pj.p[..n];
                for i in 0..n {
                    z[i] -= s * p[i];
                }
            }
        }
        y
    }

    /// The gradient `b = dy/dx` of the local model (first `r_used` projections), written
    /// to `slope`.
    ///
    /// With `s_r = û_rᵀ z_(r−1)` and `z_r = (I − p_r û_rᵀ) z_(r−1)`, the gradient of
    /// `Σ_(j≥r) β_j s_j` with respect to `z_(r−1)` obeys, from the last projection back,
    /// `v_r = v_(r+1) + û_r (β_r − p_r·v_(r+1))` with `v_(R+1) = 0`, and `b = v_1`:
    /// `O(r n)` (the forward recursion over `ds_r/dx` is `O(r² n)`).
    pub(crate) fn local_slope(&self, r_used: usize, slope: &mut [f64]) {
        with_dim!(self.c.len(), d => self.local_slope_in(d, r_used, slope))
    }

    #[inline(always)]
    fn local_slope_in<D: Dim>(&self, d: D, r_used: usize, slope: &mut [f64]) {
        // Checked slices, no panics: this also runs on deserialised fields not yet checked
        // (see `OutputModel::refresh_block`), whose lengths may disagree.
        let n = d.n();
        let Some(v) = slope.get_mut(..n) else { return };
        v.fill(0.0);
        for pj in self.proj[..r_used.min(self.proj.len())].iter().rev() {
            let (Some(p), Some(u)) = (pj.p.get(..n), pj.u.get(..n)) else { return };
            let inv = if pj.u_norm > 0.0 { 1.0 / pj.u_norm } else { 0.0 };
            let mut pv = 0.0;
            for i in 0..n {
                pv += v[i] * p[i];
            }
            let coef = (pj.beta - pv) * inv;
            for i in 0..n {
                v[i] += u[i] * coef;
            }
        }
    }

    /// Adds a projection when the newest one still reduced the error by the ratio
    /// `add_threshold` and has seen almost as many samples (99 %) as the first; returns
    /// whether it did.
    #[inline]
    pub(crate) fn maybe_add_projection(
        &mut self,
        max_proj: usize,
        add_threshold: f64,
        init_s2: f64,
    ) -> bool {
        let r = self.proj.len();
        if r >= max_proj || r < 2 || !self.trustworthy {
            return false;
        }
        let (last, prev) = (&self.proj[r - 1], &self.proj[r - 2]);
        if last.n_data > 0.99 * self.proj[0].n_data && last.mse() < add_threshold * prev.mse() {
            self.proj.push(Projection::new(self.c.len(), init_s2));
            return true;
        }
        false
    }

    /// Moves λ toward `final_lambda`.
    #[inline]
    pub(crate) fn anneal_lambda(&mut self, tau: f64, final_lambda: f64) {
        self.lambda = tau * self.lambda + (1.0 - tau) * final_lambda;
    }
}

/// Dot product.
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len();
    let b = &b[..n];
    let mut s = 0.0;
    for i in 0..n {
        s += a[i] * b[i];
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_distr::StandardNormal;
    use rand_pcg::Pcg64;

    /// Ordinary least squares with intercept by the normal equations (Gaussian elimination
    /// with partial pivoting): an independent reference for the incremental PLS.
    fn ols(x: &[Vec<f64>], y: &[f64]) -> Vec<f64> {
        let p = x[0].len() + 1;
        let mut a = vec![vec![0.0; p + 1]; p];
        for (xi, yi) in x.iter().zip(y) {
            let row: Vec<f64> = xi.iter().copied().chain([1.0]).collect();
            for r in 0..p {
                for c in 0..p {
                    a[r][c] += row[r] * row[c];
                }
                a[r][p] += row[r] * yi;
            }
        }
        for c in 0..p {
            let piv = (c..p).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs())).unwrap();
            a.swap(c, piv);
            for r in 0..p {
                if r != c {
                    let f = a[r][c] / a[c][c];
                    for k in c..=p {
                        a[r][k] -= f * a[c][k];
                    }
                }
            }
        }
        (0..p).map(|r| a[r][p] / a[r][r]).collect()
    }

    fn field(n: usize, n_proj: usize) -> Field {
        let metric = Metric::diagonal(&vec![1.0; n]).unwrap();
        let mut f = Field::new(&vec![0.0; n], metric, n_proj, 1.0, false, 1.0, 1e-10);
        f.lambda = 1.0;
        f
    }

    /// Largest slope error of a full-rank incremental PLS (w = 1, λ = 1) against OLS on
    /// the first `count` samples of a correlated, non-spherical linear data set.
    fn pls_vs_ols_slope_error(count: usize) -> f64 {
        let n = 4;
        let mut rng = Pcg64::seed_from_u64(1);
        let coef = [1.5, -2.0, 0.7, 3.0];
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        for _ in 0..count {
            let mut x: Vec<f64> = (0..n).map(|_| rng.sample(StandardNormal)).collect();
            x[1] += 0.8 * x[0];
            x[3] = 0.5 * x[3] + 0.4 * x[2];
            x[0] += 0.2 * x[3];
            let noise: f64 = rng.sample(StandardNormal);
            ys.push(coef.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>() + 0.3 + 0.01 * noise);
            xs.push(x);
        }
        let mut f = field(n, n);
        let mut trace = Trace::new(n, n);
        for (x, y) in xs.iter().zip(&ys) {
            f.update_regression(x, *y, 1.0, false, &mut trace);
        }
        let beta = ols(&xs, &ys);
        let mut slope = vec![0.0; n];
        f.local_slope(n, &mut slope);
        // The local model's prediction at its input mean is β0; OLS's there is the same point.
        let at_mean: f64 = beta[..n].iter().zip(&f.x0).map(|(a, b)| a * b).sum::<f64>() + beta[n];
        assert!((f.beta0 - at_mean).abs() < 1e-2, "intercept {} vs {at_mean}", f.beta0);
        (0..n).map(|i| (slope[i] - beta[i]).abs()).fold(0.0, f64::max)
    }

    /// With `r = n` the projections span the input space and the regression converges to
    /// ordinary least squares. The incremental statistics mix samples projected on earlier
    /// estimates of the directions, an `O(1/√N)` transient with λ = 1 (λ < 1 forgets it),
    /// so the test checks the error against OLS and that it shrinks with the data.
    #[test]
    fn full_rank_pls_converges_to_ordinary_least_squares() {
        let early = pls_vs_ols_slope_error(5_000);
        let late = pls_vs_ols_slope_error(320_000);
        assert!(late < 0.02, "slope error against OLS after 320k samples: {late}");
        assert!(late < 0.5 * early, "no convergence: {early} -> {late}");
    }

    #[test]
    fn one_projection_finds_the_gradient_on_spherical_inputs() {
        let n = 6;
        let mut rng = Pcg64::seed_from_u64(2);
        let grad = [0.3, -1.2, 0.0, 0.8, 0.5, -0.1];
        let norm = grad.iter().map(|v| v * v).sum::<f64>().sqrt();
        let mut f = field(n, 1);
        let mut trace = Trace::new(n, 1);
        for _ in 0..100_000 {
            let x: Vec<f64> = (0..n).map(|_| rng.sample(StandardNormal)).collect();
            let noise: f64 = rng.sample(StandardNormal);
            let y = grad.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>() + 0.05 * noise;
            f.update_regression(&x, y, 1.0, false, &mut trace);
        }
        let u = &f.proj[0].u;
        let cos = dot(u, &grad) / (f.proj[0].u_norm * norm);
        assert!(cos > 0.999, "cos(u, gradient) = {cos}");
        let mut slope = vec![0.0; n];
        f.local_slope(1, &mut slope);
        for i in 0..n {
            assert!((slope[i] - grad[i]).abs() < 0.02, "{slope:?}");
        }
    }

    #[test]
    fn the_update_residual_is_the_updated_local_prediction() {
        let n = 3;
        let mut rng = Pcg64::seed_from_u64(3);
        let mut f = field(n, 2);
        let mut trace = Trace::new(n, 2);
        let mut z = vec![0.0; n];
        for _ in 0..200 {
            let x: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
            let y = x[0].sin() + x[1] * x[2];
            let w = rng.random_range(0.1..1.0);
            f.update_regression(&x, y, w, false, &mut trace);
            let pred = f.predict_local(&x, 2, &mut z, |_, _| {});
            assert!((y - trace.res[2] - pred).abs() < 1e-12);
        }
    }
}
