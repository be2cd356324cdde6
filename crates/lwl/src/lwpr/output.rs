//! The receptive fields of one output dimension, with contiguous copies of their centres
//! and diagonal metrics so that finding the active fields is one tight pass over memory.

use super::field::Field;
use super::model::UpdateScratch;
use super::neighbours::Neighbours;
use super::params::LwprParams;
use crate::metric::Metric;
use serde::{Deserialize, Serialize};

/// The receptive fields of one output dimension.
///
/// Besides the fields themselves it keeps, row by row, each field's centre, the diagonal of
/// its metric (diagonal metrics only) and whether it is trustworthy: the screening loops of
/// `update` and `predict` read only these arrays until a field is known to be active.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputModel {
    pub(crate) fields: Vec<Field>,
    pub(crate) n: usize,
    pub(crate) centers: Vec<f64>,
    pub(crate) diags: Vec<f64>,
    trusted: Vec<bool>,
    /// Neighbour lists (disabled unless [`OutputModel::enable_neighbours`] was called; not
    /// serialised).
    pub(crate) nb: Neighbours,
}

/// Neighbours of an inactive hint tried as the anchor before falling back to the full scan.
const ANCHOR_TRIES: usize = 8;

/// No hint: the exhaustive scan.
pub(crate) const NO_HINT: usize = usize::MAX;

#[derive(Serialize)]
struct FieldsRef<'a> {
    fields: &'a [Field],
}

#[derive(Deserialize)]
struct FieldsOwned {
    fields: Vec<Field>,
}

impl Serialize for OutputModel {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        FieldsRef { fields: &self.fields }.serialize(s)
    }
}

impl<'de> Deserialize<'de> for OutputModel {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let owned = FieldsOwned::deserialize(d)?;
        let n = owned.fields.first().map_or(0, |f| f.c.len());
        Ok(OutputModel::from_fields(n, owned.fields))
    }
}

impl OutputModel {
    /// No fields yet, for `n` inputs.
    pub(crate) fn new(n: usize) -> Self {
        OutputModel {
            fields: Vec::new(),
            n,
            centers: Vec::new(),
            diags: Vec::new(),
            trusted: Vec::new(),
            nb: Neighbours::default(),
        }
    }

    /// Builds the neighbour lists for cutoff radius `q_lim` (diagonal metrics only: with a
    /// full metric the lists stay disabled and hinted calls scan exhaustively).
    pub(crate) fn enable_neighbours(&mut self, diag: bool, q_lim: f64) {
        if diag {
            self.nb.build(self.n, &self.centers, &self.diags, q_lim);
        } else {
            self.nb.clear();
        }
    }

    /// Wraps existing fields (all with `n` inputs), building the screening copies.
    pub(crate) fn from_fields(n: usize, fields: Vec<Field>) -> Self {
        let mut out = OutputModel::new(n);
        for f in fields {
            out.push(f);
        }
        out
    }

    /// Sets the input dimension of an empty model (a deserialised empty output has none).
    pub(crate) fn set_dim(&mut self, n: usize) {
        if self.fields.is_empty() {
            self.n = n;
        }
    }

    fn push(&mut self, f: Field) {
        self.centers.extend_from_slice(&f.c);
        if f.metric.is_diagonal() {
            self.diags.extend_from_slice(f.metric.d());
        } else {
            self.diags.extend(std::iter::repeat_n(0.0, self.n));
        }
        self.trusted.push(f.trustworthy);
        self.fields.push(f);
        self.nb.on_push(self.n, &self.centers, &self.diags);
    }

    fn remove(&mut self, k: usize) {
        let n = self.n;
        self.fields.remove(k);
        self.centers.drain(k * n..(k + 1) * n);
        self.diags.drain(k * n..(k + 1) * n);
        self.trusted.remove(k);
        self.nb.on_remove(n, k);
    }

    /// `q` of field `k` at `x` from the screening arrays, with the arithmetic (and so the
    /// rounding) of the diagonal scan; like it, it may stop early once `q ≥ q_lim` (the
    /// partial sums only grow), so a result below `q_lim` is bit for bit the scan's.
    #[inline]
    fn quad_at(&self, k: usize, x: &[f64], q_lim: f64) -> f64 {
        let n = self.n;
        let (c, d) = (&self.centers[k * n..(k + 1) * n], &self.diags[k * n..(k + 1) * n]);
        diag_quad(&x[..n], c, d, q_lim)
    }

    /// An active field at `x` whose neighbourhood holds every active field: the hint itself
    /// if active, else the first active one of its first `ANCHOR_TRIES` neighbours; `None` when the hint cannot certify
    /// completeness (no lists, stale lists, bad hint, or neither it nor a neighbour active).
    #[inline]
    fn anchor(&self, diag: bool, x: &[f64], q_lim: f64, hint: usize) -> Option<usize> {
        if !diag || hint >= self.fields.len() || self.nb.q_limit() != Some(q_lim) {
            return None;
        }
        if self.quad_at(hint, x, q_lim) < q_lim {
            return Some(hint);
        }
        // A few neighbours only: when the query jumped away, the exhaustive scan is cheaper
        // than walking a long list first (any active anchor is as good as another).
        let list = self.nb.list(hint);
        list[..list.len().min(ANCHOR_TRIES)]
            .iter()
            .map(|&j| j as usize)
            .find(|&j| self.quad_at(j, x, q_lim) < q_lim)
    }

    /// Like [`OutputModel::scan`], confined to the neighbourhood of the hint when it can
    /// certify completeness. Visits the same fields in the same (ascending) order with the
    /// same `q` as the exhaustive scan (see `neighbours.rs` for the proof). Returns whether
    /// the scan was confined.
    #[inline]
    fn scan_hinted(
        &self,
        diag: bool,
        x: &[f64],
        q_lim: f64,
        dx: &mut [f64],
        hint: usize,
        mut visit: impl FnMut(usize, f64),
    ) -> bool {
        let Some(v) = self.anchor(diag, x, q_lim, hint) else {
            self.scan(diag, x, q_lim, dx, visit);
            return false;
        };
        let mut check = |k: usize| {
            let q = self.quad_at(k, x, q_lim);
            if q < q_lim {
                visit(k, q);
            }
        };
        let mut v_done = false;
        for &j in self.nb.list(v) {
            let j = j as usize;
            if !v_done && v < j {
                check(v);
                v_done = true;
            }
            check(j);
        }
        if !v_done {
            check(v);
        }
        true
    }

    /// Calls `visit(k, q)` for every field `k` whose squared distance `q` to normalised `x`
    /// is below `q_lim`.
    #[inline]
    fn scan(
        &self,
        diag: bool,
        x: &[f64],
        q_lim: f64,
        dx: &mut [f64],
        visit: impl FnMut(usize, f64),
    ) {
        if diag {
            scan_diagonal(self.n, x, &self.centers, &self.diags, q_lim, visit);
        } else {
            let mut visit = visit;
            for (k, f) in self.fields.iter().enumerate() {
                let q = f.metric.quad_between(x, &f.c, q_lim, dx);
                if q < q_lim {
                    visit(k, q);
                }
            }
        }
    }

    /// `(Σ w_k, Σ w_k y_k)` over the trustworthy fields activated above the cutoff; `z` is
    /// scratch of length `2n`.
    #[inline]
    pub(crate) fn blend(&self, xn: &[f64], p: &LwprParams, z: &mut [f64]) -> (f64, f64) {
        let mut hint = NO_HINT;
        let (sw, swy, _) = self.blend_with(xn, p, z, &mut hint);
        (sw, swy)
    }

    /// [`OutputModel::blend`] starting from field `hint` (see `scan_hinted`); sets `hint` to
    /// the most activated field (unchanged if none is active) and returns whether the scan
    /// was confined to a neighbourhood.
    #[inline]
    pub(crate) fn blend_with(
        &self,
        xn: &[f64],
        p: &LwprParams,
        z: &mut [f64],
        hint: &mut usize,
    ) -> (f64, f64, bool) {
        let q_lim = p.kernel.q_limit(p.cutoff);
        let (mut sw, mut swy) = (0.0, 0.0);
        let (mut best_q, mut best_k) = (f64::INFINITY, *hint);
        // `z` holds two working vectors: the projection residual and the distance scratch.
        let (zs, dxs) = z.split_at_mut(self.n);
        let confined = self.scan_hinted(p.diag_only, xn, q_lim, dxs, *hint, |k, q| {
            if q < best_q {
                (best_q, best_k) = (q, k);
            }
            if !self.trusted[k] {
                return;
            }
            let w = p.kernel.weight(q);
            if w <= p.cutoff {
                return;
            }
            let f = &self.fields[k];
            sw += w;
            swy += w * f.predict_local(xn, f.n_used(), zs, |_, _| {});
        });
        *hint = best_k;
        (sw, swy, confined)
    }

    /// Learns normalised sample `(s.xn, yn)`. Returns the prediction for `x` of the fields as
    /// updated by this sample (the trustworthy ones activated above the cutoff), which the
    /// regression update yields for free: `y − res` after the projections a field predicts with.
    ///
    /// `hint` (or [`NO_HINT`]) is the field to start the search of the active fields from
    /// (see `scan_hinted`); it is set to the most activated field after the update (the new
    /// field if one was created), with indices as they are after any pruning. The second
    /// value returned tells whether the search was confined to a neighbourhood.
    pub(crate) fn update(
        &mut self,
        yn: f64,
        p: &LwprParams,
        init_metric: &Metric,
        s: &mut UpdateScratch,
        hint: &mut usize,
    ) -> (f64, bool) {
        let q_lim = p.kernel.q_limit(p.cutoff);
        let (mut best_w, mut best_i, mut second_w, mut second_i) =
            (0.0f64, usize::MAX, 0.0f64, usize::MAX);
        let (mut sw, mut swy) = (0.0, 0.0);
        let n = self.n;
        let diag = p.diag_only;
        // Find the active fields first (one tight pass over the screening arrays), then
        // update them; `active` keeps its capacity across calls.
        s.active.clear();
        let active = &mut s.active;
        let confined =
            self.scan_hinted(diag, &s.xn, q_lim, &mut s.dx, *hint, |k, q| active.push((k, q)));
        for &(k, q) in s.active.iter() {
            let w = p.kernel.weight(q);
            if w <= p.cutoff {
                continue;
            }
            if w > best_w {
                (second_w, second_i) = (best_w, best_i);
                (best_w, best_i) = (w, k);
            } else if w > second_w {
                (second_w, second_i) = (w, k);
            }
            let f = &mut self.fields[k];
            for i in 0..n {
                s.dx[i] = s.xn[i] - f.c[i];
            }
            f.update_regression(&s.xn, yn, w, p.direction_terms, &mut s.trace);
            if f.trustworthy {
                sw += w;
                swy += w * (yn - s.trace.res[f.n_used()]);
            }
            f.update_metric(w, q, &s.dx, p, &s.trace, &mut s.metric);
            f.maybe_add_projection(p.max_projections, p.add_threshold, p.init_s2);
            f.anneal_lambda(p.tau_lambda, p.final_lambda);
            self.trusted[k] = f.trustworthy;
            if diag {
                self.diags[k * n..(k + 1) * n].copy_from_slice(f.metric.d());
                self.nb.on_metric(n, k, &self.centers, &self.diags);
            }
        }
        *hint = best_i;
        if best_w <= p.w_gen {
            let metric = if best_i != usize::MAX && best_w > 0.1 * p.w_gen {
                self.fields[best_i].metric.clone()
            } else {
                init_metric.clone()
            };
            let n_proj = p.max_projections.min(2);
            let mut f =
                Field::new(&s.xn, metric, n_proj, p.init_alpha, p.meta, p.init_lambda, p.init_s2);
            f.update_regression(&s.xn, yn, 1.0, false, &mut s.trace);
            f.anneal_lambda(p.tau_lambda, p.final_lambda);
            self.push(f);
            *hint = self.fields.len() - 1;
        } else if second_w > p.w_prune {
            let (a, b) = (best_i, second_i);
            let victim = if self.fields[a].metric.log_det() >= self.fields[b].metric.log_det() {
                a
            } else {
                b
            };
            self.remove(victim);
            let keep = if victim == a { b } else { a };
            *hint = if keep > victim { keep - 1 } else { keep };
        }
        (if sw > 0.0 { swy / sw } else { 0.0 }, confined)
    }
}

/// The screening pass over diagonal metrics, unrolled for the small input dimensions where
/// loop overhead would dominate (this loop is most of the cost of a prediction).
#[inline]
fn scan_diagonal(
    n: usize,
    x: &[f64],
    centers: &[f64],
    diags: &[f64],
    q_lim: f64,
    visit: impl FnMut(usize, f64),
) {
    match n {
        1 => scan_fixed::<1>(x, centers, diags, q_lim, visit),
        2 => scan_fixed::<2>(x, centers, diags, q_lim, visit),
        3 => scan_fixed::<3>(x, centers, diags, q_lim, visit),
        4 => scan_fixed::<4>(x, centers, diags, q_lim, visit),
        5 => scan_fixed::<5>(x, centers, diags, q_lim, visit),
        6 => scan_fixed::<6>(x, centers, diags, q_lim, visit),
        _ => scan_any(n, x, centers, diags, q_lim, visit),
    }
}

#[inline(always)]
fn scan_fixed<const N: usize>(
    x: &[f64],
    centers: &[f64],
    diags: &[f64],
    q_lim: f64,
    mut visit: impl FnMut(usize, f64),
) {
    let x: [f64; N] = std::array::from_fn(|i| x[i]);
    for (k, (c, d)) in centers.chunks_exact(N).zip(diags.chunks_exact(N)).enumerate() {
        let mut q = 0.0;
        for i in 0..N {
            let t = x[i] - c[i];
            q += d[i] * t * t;
        }
        if q < q_lim {
            visit(k, q);
        }
    }
}

#[inline(always)]
fn scan_any(
    n: usize,
    x: &[f64],
    centers: &[f64],
    diags: &[f64],
    q_lim: f64,
    mut visit: impl FnMut(usize, f64),
) {
    let x = &x[..n];
    for (k, (c, d)) in centers.chunks_exact(n).zip(diags.chunks_exact(n)).enumerate() {
        let q = diag_quad(x, c, d, q_lim);
        if q < q_lim {
            visit(k, q);
        }
    }
}

/// `Σ_i d_i (x_i − c_i)²` in dimension order, or any value `≥ q_lim` once a partial sum
/// after a multiple of 8 dimensions reaches it (the partial sums only grow). The one
/// definition of `q` for diagonal metrics above 6 inputs, so the exhaustive scan and the
/// neighbour-confined path (`quad_at`) agree bit for bit. Full blocks of 8 are fixed-size
/// arrays (unrolled, no per-element bounds checks): this is most of a lookup's cost.
#[inline(always)]
fn diag_quad(x: &[f64], c: &[f64], d: &[f64], q_lim: f64) -> f64 {
    let n = x.len().min(c.len()).min(d.len());
    let mut q = 0.0;
    let mut i = 0;
    while i + 8 <= n {
        let xa: &[f64; 8] = x[i..i + 8].try_into().expect("8 elements");
        let ca: &[f64; 8] = c[i..i + 8].try_into().expect("8 elements");
        let da: &[f64; 8] = d[i..i + 8].try_into().expect("8 elements");
        for t in 0..8 {
            let u = xa[t] - ca[t];
            q += da[t] * u * u;
        }
        i += 8;
        if q >= q_lim {
            return q;
        }
    }
    for t in i..n {
        let u = x[t] - c[t];
        q += d[t] * u * u;
    }
    q
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lwpr::model::UpdateScratch;

    fn scratch(p: &LwprParams) -> UpdateScratch {
        UpdateScratch::new(p, p.initial_metric().unwrap().storage_len())
    }

    fn learn(out: &mut OutputModel, p: &LwprParams, s: &mut UpdateScratch, x: &[f64], y: f64) {
        s.xn.copy_from_slice(x);
        out.update(y, p, &p.initial_metric().unwrap(), s, &mut { NO_HINT });
    }

    #[test]
    fn a_new_field_copies_the_metric_of_a_nearby_field_else_starts_from_init_d() {
        let p = LwprParams::new(1, 1).init_d(1.0).w_gen(0.5).update_d(false);
        let mut s = scratch(&p);
        let mut out = OutputModel::new(1);
        learn(&mut out, &p, &mut s, &[0.0], 0.0);
        // Give the first field a metric of its own, then create a second one nearby
        // (activation 0.2 > 0.1·w_gen): it copies that metric.
        out.fields[0].metric = Metric::diagonal(&[2.0]).unwrap();
        out.diags[0] = 2.0;
        learn(&mut out, &p, &mut s, &[1.27], 0.0);
        assert_eq!(out.fields.len(), 2);
        assert_eq!(out.fields[1].metric.d(), &[2.0]);
        // Far from both (activation < 0.1·w_gen): init_d.
        learn(&mut out, &p, &mut s, &[10.0], 0.0);
        assert_eq!(out.fields.len(), 3);
        assert_eq!(out.fields[2].metric.d(), &[1.0]);
        assert_eq!(out.centers, vec![0.0, 1.27, 10.0]);
    }

    #[test]
    fn of_two_fields_activated_above_w_prune_the_smaller_one_goes() {
        let p = LwprParams::new(1, 1).init_d(1.0).w_gen(0.2).w_prune(0.6).update_d(false);
        let mut s = scratch(&p);
        let mut out = OutputModel::new(1);
        learn(&mut out, &p, &mut s, &[0.0], 0.0);
        learn(&mut out, &p, &mut s, &[2.0], 0.0);
        assert_eq!(out.fields.len(), 2);
        // Field 1 becomes the smaller (larger det D), yet both stay activated above 0.6 at x = 1.
        out.fields[1].metric = Metric::diagonal(&[1.01]).unwrap();
        out.diags[1] = 1.01;
        let kept_center = out.fields[0].c.clone();
        learn(&mut out, &p, &mut s, &[1.0], 0.0);
        assert_eq!(out.fields.len(), 1);
        assert_eq!(out.fields[0].c, kept_center);
        assert_eq!(out.centers, kept_center);
        assert_eq!(out.diags, vec![1.0]);
    }
}
