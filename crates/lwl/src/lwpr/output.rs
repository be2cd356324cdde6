//! The receptive fields of one output dimension, with contiguous copies of their centres
//! and diagonal metrics so that finding the active fields is one tight pass over memory.

use super::blocks::{
    FULL_MAX, LANES, block_full_quads, block_quads, block_quads2, dot8, full_kernel_available,
    tri_len,
};
use super::field::{Dim, Field, with_dim};
use super::metric::lane_update::{self, BATCH, Batch, update_batch};
use super::model::UpdateScratch;
use super::neighbours::Neighbours;
use super::params::LwprParams;
use super::small_blocks::SmallBlocks;
use crate::metric::Metric;
use multiversion::multiversion;
use serde::{Deserialize, Serialize};
use std::hint::select_unpredictable;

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
    /// Above [`BLOCKED_FROM`] inputs, the centres and diagonal metrics again, in blocks of
    /// [`LANES`] fields laid out dimension by dimension (`[block][dim][lane]`, the last block
    /// padded): the exhaustive screening then advances `LANES` fields per vector operation.
    block_c: Vec<f64>,
    /// See `block_c`.
    block_d: Vec<f64>,
    /// With full metrics (and `n ≤ FULL_MAX`), the upper triangles of the fields' `M`,
    /// packed row by row, in the same blocks (`[block][entry][lane]`): the screening then
    /// computes the quadratic forms of 8 fields per vector operation. Empty otherwise.
    block_m: Vec<f64>,
    /// Above [`BLOCKED_FROM`] inputs, each field's local model as one linear function
    /// `[a, b]` (stride `n + 1`): `b = Σ_r β_r ds_r/dx` ([`Field::local_slope`]) and `a = β_0
    /// − b·x_0` — the PLS prediction `β_0 + Σ_r β_r s_r` is linear in `x − x_0`, so a
    /// prediction needs one dot product instead of `r` projections and deflations. Derived
    /// from the fields (not serialised), refreshed whenever a field changes.
    lin: Vec<f64>,
    /// Below [`BLOCKED_FROM`] inputs, the centres and diagonal metrics in blocks of 4 fields
    /// for the exhaustive screening of diagonal metrics (see `small_blocks.rs`).
    small: SmallBlocks,
    /// Neighbour lists (disabled unless [`OutputModel::enable_neighbours`] was called; not
    /// serialised).
    pub(crate) nb: Neighbours,
}

/// Neighbours of an inactive hint tried as the anchor before falling back to the full scan.
const ANCHOR_TRIES: usize = 8;

/// Input dimension from which the exhaustive diagonal screening runs over blocks of fields
/// (below it the blocks of 4 fields of `small_blocks.rs`, with the dimension fixed).
const BLOCKED_FROM: usize = 7;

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
            block_c: Vec::new(),
            block_d: Vec::new(),
            block_m: Vec::new(),
            lin: Vec::new(),
            small: SmallBlocks::default(),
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
        let k = self.fields.len() - 1;
        if self.n >= BLOCKED_FROM {
            if k.is_multiple_of(LANES) {
                let len = self.block_c.len() + self.n * LANES;
                self.block_c.resize(len, 0.0);
                self.block_d.resize(len, 0.0);
                if self.full_blocks() {
                    self.block_m.resize(self.block_m.len() + tri_len(self.n) * LANES, 0.0);
                }
            }
            self.refresh_block(k);
            self.lin.resize(self.lin.len() + self.n + 1, 0.0);
            self.refresh_lin(k);
        } else {
            // Unchecked deserialised fields may be short: `set` writes what there is.
            let (n, rows) = (self.n, k * self.n..(k + 1) * self.n);
            let c = self.centers.get(rows.clone()).unwrap_or(&[]);
            self.small.set(n, k, c, self.diags.get(rows).unwrap_or(&[]));
        }
        self.nb.on_push(self.n, &self.centers, &self.diags);
    }

    /// Copies field `k`'s centre and diagonal metric into its lane of the blocked layout.
    ///
    /// This and `refresh_lin` also run on deserialised fields before the model check has
    /// seen them: on inconsistent lengths they write what fits and never panic (the check
    /// then rejects the model).
    fn refresh_block(&mut self, k: usize) {
        write_lane(&mut self.block_c, &self.centers, self.n, k);
        self.refresh_block_d(k);
        self.refresh_block_m(k);
    }

    /// Whether this output keeps the blocked full-metric layout (`block_m`): full metrics
    /// (decided by the first field) with `BLOCKED_FROM ≤ n ≤ FULL_MAX`.
    fn full_blocks(&self) -> bool {
        (BLOCKED_FROM..=FULL_MAX).contains(&self.n)
            && self.fields.first().is_some_and(|f| !f.metric.is_diagonal())
    }

    /// Copies the upper triangle of field `k`'s `M` into its lane of `block_m` (full
    /// metrics only; writes what fits).
    fn refresh_block_m(&mut self, k: usize) {
        let n = self.n;
        let (Some(f), true) = (self.fields.get(k), self.full_blocks()) else {
            return;
        };
        let (base, lane) = ((k / LANES) * tri_len(n) * LANES, k % LANES);
        let m = f.metric.m();
        let mut e = 0;
        for r in 0..n {
            for c in r..n {
                if let (Some(dst), Some(&v)) =
                    (self.block_m.get_mut(base + e * LANES + lane), m.get(r * n + c))
                {
                    *dst = v;
                }
                e += 1;
            }
        }
    }

    /// Copies field `k`'s diagonal metric into its lane of the blocked layout (the centre
    /// never changes).
    fn refresh_block_d(&mut self, k: usize) {
        write_lane(&mut self.block_d, &self.diags, self.n, k);
    }

    /// Recomputes the linear form `[a, b]` of field `k`: `b` its slope, `a = β_0 − b·x_0`.
    fn refresh_lin(&mut self, k: usize) {
        let n = self.n;
        let f = &self.fields[k];
        let lin = &mut self.lin[k * (n + 1)..(k + 1) * (n + 1)];
        let (a, b) = lin.split_first_mut().expect("stride ≥ 1");
        f.local_slope(f.n_used(), b);
        *a = f.beta0 - f.x0.get(..n).map_or(0.0, |x0| dot8(b, x0));
    }

    /// The local model of field `k` at normalised `x` (`z`: scratch of length `n`), the one
    /// definition of a field's prediction in `predict`, `predict_with` and
    /// `predict_detailed` (so that they agree bit for bit): above [`BLOCKED_FROM`] inputs
    /// the cached `a + b·x` (`a = β_0 − b·x_0`: half the bytes of `β_0 + b·(x − x_0)` and no
    /// subtraction; in normalised units the rounding of the folded constant, `ε·|b·x_0|`,
    /// is far below the model's error), else the projections themselves, which cost less
    /// than keeping `b` current on every update.
    #[inline(always)]
    pub(crate) fn local_value(&self, k: usize, x: &[f64], z: &mut [f64]) -> f64 {
        let n = self.n;
        if n < BLOCKED_FROM {
            let f = &self.fields[k];
            return f.predict_local(x, f.n_used(), z, |_, _| {});
        }
        let lin = &self.lin[k * (n + 1)..(k + 1) * (n + 1)];
        lin[0] + dot8(&lin[1..], x)
    }

    /// `b = dy/dx` of field `k`'s local model (normalised units) into `slope`: the cached
    /// one where [`OutputModel::local_value`] uses it.
    pub(crate) fn local_gradient(&self, k: usize, slope: &mut [f64]) {
        let n = self.n;
        if n < BLOCKED_FROM {
            let f = &self.fields[k];
            f.local_slope(f.n_used(), slope);
        } else {
            slope[..n].copy_from_slice(&self.lin[k * (n + 1) + 1..(k + 1) * (n + 1)]);
        }
    }

    fn remove(&mut self, k: usize) {
        let n = self.n;
        self.fields.remove(k);
        self.centers.drain(k * n..(k + 1) * n);
        self.diags.drain(k * n..(k + 1) * n);
        self.trusted.remove(k);
        if n < BLOCKED_FROM {
            self.small.rebuild(n, self.fields.len(), &self.centers, &self.diags);
        }
        if n >= BLOCKED_FROM {
            self.lin.drain(k * (n + 1)..(k + 1) * (n + 1));
            // Every later field moves down one lane (pruning is rare; this is O(fields · n)).
            let len = self.fields.len().div_ceil(LANES) * n * LANES;
            self.block_c.truncate(len);
            self.block_d.truncate(len);
            if self.block_m.is_empty() || !self.full_blocks() {
                self.block_m.clear();
            } else {
                self.block_m.truncate(self.fields.len().div_ceil(LANES) * tri_len(n) * LANES);
            }
            for j in k..self.fields.len() {
                self.refresh_block(j);
            }
            let last = self.fields.len();
            if !last.is_multiple_of(LANES) {
                let (base, lane) = ((last / LANES) * n * LANES, last % LANES);
                for i in 0..n {
                    self.block_c[base + i * LANES + lane] = 0.0;
                    self.block_d[base + i * LANES + lane] = 0.0;
                }
                let base = (last / LANES) * tri_len(n) * LANES;
                for e in 0..tri_len(n) {
                    if let Some(v) = self.block_m.get_mut(base + e * LANES + lane) {
                        *v = 0.0;
                    }
                }
            }
        }
        self.nb.on_remove(n, k);
    }

    /// `q` of field `k` at `x` from the screening arrays, with the arithmetic (and so the
    /// rounding) of the diagonal scan; like it, it may stop early once `q ≥ q_lim` (the
    /// partial sums only grow), so a result below `q_lim` is bit for bit the scan's.
    #[inline(always)]
    fn quad_at(&self, k: usize, x: &[f64], q_lim: f64) -> f64 {
        let n = self.n;
        let (c, d) = (&self.centers[k * n..(k + 1) * n], &self.diags[k * n..(k + 1) * n]);
        diag_quad(&x[..n], c, d, q_lim)
    }

    /// Whether a search from `hint` can be confined to a neighbourhood at all (diagonal
    /// metrics, a valid hint, neighbour lists certified for `q_lim`); if not, every search
    /// is exhaustive.
    #[inline(always)]
    fn may_confine(&self, diag: bool, q_lim: f64, hint: usize) -> bool {
        diag && hint < self.fields.len() && self.nb.q_limit() == Some(q_lim)
    }

    /// An active field at `x` whose neighbourhood holds every active field: the hint itself
    /// if active, else the first active one of its first `ANCHOR_TRIES` neighbours; `None` when the hint cannot certify
    /// completeness (no lists, stale lists, bad hint, or neither it nor a neighbour active).
    #[inline(always)]
    fn anchor(&self, diag: bool, x: &[f64], q_lim: f64, hint: usize) -> Option<usize> {
        if !self.may_confine(diag, q_lim, hint) {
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
    #[inline(always)]
    fn scan_hinted(
        &self,
        diag: bool,
        x: &[f64],
        q_lim: f64,
        dx: &mut [f64],
        hint: usize,
        mut visit: impl FnMut(usize, f64),
    ) -> bool {
        if diag && self.n >= BLOCKED_FROM {
            let (blocks, confined) = self.hinted_blocks(x, q_lim, hint);
            self.scan_blocks(blocks, x, q_lim, visit);
            return confined;
        }
        let Some(v) = self.anchor(diag, x, q_lim, hint) else {
            self.scan(diag, x, q_lim, dx, visit);
            return false;
        };
        // A neighbourhood of half the fields or more is scanned faster exhaustively (the same
        // fields, order and `q`): contiguous memory and no indirection.
        if 2 * self.nb.list(v).len() >= self.fields.len() {
            self.scan(diag, x, q_lim, dx, visit);
            return false;
        }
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

    /// The blocks of the blocked layout (diagonal metrics, `n ≥ BLOCKED_FROM`) a search
    /// from `hint` visits, in ascending order, and whether they are confined to a
    /// neighbourhood: every block holding the anchor or a neighbour of it — by completeness
    /// all active lanes of those blocks are in the neighbourhood, so visiting every active
    /// lane gives the neighbourhood's active set with the `q` of the exhaustive scan — or,
    /// without an anchor or for a neighbourhood of half the fields or more (scanned faster
    /// exhaustively: contiguous memory, no indirection), all blocks.
    #[inline(always)]
    fn hinted_blocks(&self, x: &[f64], q_lim: f64, hint: usize) -> (BlockSeq<'_>, bool) {
        let all = BlockSeq::All(0..self.fields.len().div_ceil(LANES));
        match self.anchor(true, x, q_lim, hint) {
            Some(v) if 2 * self.nb.list(v).len() < self.fields.len() => (
                BlockSeq::Near {
                    list: self.nb.list(v).iter(),
                    vb: v / LANES,
                    last: None,
                    pending: None,
                },
                true,
            ),
            _ => (all, false),
        }
    }

    /// Visits the active lanes of `blocks` in order (two blocks per kernel call).
    #[inline(always)]
    fn scan_blocks(
        &self,
        mut blocks: BlockSeq<'_>,
        x: &[f64],
        q_lim: f64,
        mut visit: impl FnMut(usize, f64),
    ) {
        let stride = self.n * LANES;
        let slices = |b: usize| {
            (
                &self.block_c[b * stride..(b + 1) * stride],
                &self.block_d[b * stride..(b + 1) * stride],
            )
        };
        let nf = self.fields.len();
        let mut lanes = |b: usize, (q, m): ([f64; LANES], u32)| {
            // Padding lanes (`k ≥ nf`) are never visited.
            let mut m = m & ((1u32 << nf.saturating_sub(b * LANES).min(LANES)) - 1);
            while m != 0 {
                let l = m.trailing_zeros() as usize;
                m &= m - 1;
                visit(b * LANES + l, q[l]);
            }
        };
        let x = &x[..self.n];
        while let Some(b0) = blocks.next() {
            if let Some(b1) = blocks.next() {
                let [r0, r1] = block_quads2(x, slices(b0), slices(b1), q_lim);
                lanes(b0, r0);
                lanes(b1, r1);
            } else {
                let (c, d) = slices(b0);
                lanes(b0, block_quads(x, c, d, q_lim));
            }
        }
    }

    /// Calls `visit(k, q)` for every field `k` whose squared distance `q` to normalised `x`
    /// is below `q_lim`.
    #[inline(always)]
    fn scan(
        &self,
        diag: bool,
        x: &[f64],
        q_lim: f64,
        dx: &mut [f64],
        visit: impl FnMut(usize, f64),
    ) {
        if diag && self.n >= BLOCKED_FROM {
            self.scan_blocks(BlockSeq::All(0..self.fields.len().div_ceil(LANES)), x, q_lim, visit);
        } else if diag {
            self.small.scan(self.n, x, q_lim, visit);
        } else if self.full_blocks() && full_kernel_available() {
            let mut visit = visit;
            let (n, nf) = (self.n, self.fields.len());
            let (cs, ms) = (n * LANES, tri_len(n) * LANES);
            let blocks = self.block_c.chunks_exact(cs).zip(self.block_m.chunks_exact(ms));
            for (b, (cb, mb)) in blocks.enumerate() {
                let (q, m) = block_full_quads(&x[..n], cb, mb, q_lim);
                let mut m = m & ((1u32 << nf.saturating_sub(b * LANES).min(LANES)) - 1);
                while m != 0 {
                    let l = m.trailing_zeros() as usize;
                    m &= m - 1;
                    visit(b * LANES + l, q[l]);
                }
            }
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
        blend_in(self, xn, p, z, hint)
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
        // Compiled for each input dimension 1-4 (see `with_dim!`): the per-field regression
        // and metric updates are then inlined here with loops of fixed length.
        with_dim!(self.n, d => self.update_in(d, yn, p, init_metric, s, hint))
    }

    #[inline(always)]
    fn update_in<D: Dim>(
        &mut self,
        d: D,
        yn: f64,
        p: &LwprParams,
        init_metric: &Metric,
        s: &mut UpdateScratch,
        hint: &mut usize,
    ) -> (f64, bool) {
        let q_lim = s.q_limit(p);
        let mut top = TopTwo::default();
        let (mut sw, mut swy) = (0.0, 0.0);
        let n = d.n();
        let diag = p.diag_only;
        // Find the active fields first (one tight pass over the screening arrays), then
        // update them; `active` keeps its capacity across calls.
        s.active.clear();
        let active = &mut s.active;
        let confined = if diag && n < BLOCKED_FROM && !self.may_confine(diag, q_lim, *hint) {
            // The exhaustive scan of `scan_hinted`, compacting the active fields without a
            // branch per block (the same fields, order and `q`); it picks its own kernel, so
            // it is called from here, without the dispatch of `collect_active`.
            self.small.collect(n, &s.xn, q_lim, active);
            false
        } else {
            collect_active(self, diag, &s.xn, q_lim, &mut s.dx, *hint, active)
        };
        let batched = lane_update::applies(p, n);
        let mut batch = Batch::default();
        for j in 0..s.active.len() {
            let (k, q) = s.active[j];
            let w = p.kernel.weight(q);
            if w <= p.cutoff {
                continue;
            }
            top.offer(w, k);
            if batched {
                // Fields join a batch in order; one that cannot ends it first, so that the
                // bookkeeping below still runs in field order.
                let f = &self.fields[k];
                let r = f.proj.len();
                let fits = f.metric.is_diagonal() && (1..=n).contains(&r);
                if !fits || !batch.fits(r) {
                    self.flush_batch(d, &mut batch, yn, p, s, (&mut sw, &mut swy));
                }
                if fits {
                    batch.push(k, q, w, r);
                    if batch.len == BATCH {
                        self.flush_batch(d, &mut batch, yn, p, s, (&mut sw, &mut swy));
                    }
                    continue;
                }
            }
            if let Some(fit) = update_field(self, d, k, q, w, yn, p, s) {
                sw += w;
                swy += w * fit;
            }
        }
        self.flush_batch(d, &mut batch, yn, p, s, (&mut sw, &mut swy));
        let TopTwo { best: (best_w, best_i), second: (second_w, second_i) } = top;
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
            f.update_regression_in(d, &s.xn, yn, 1.0, false, &mut s.trace);
            f.anneal_lambda(p.tau_lambda, p.final_lambda);
            self.push(f);
            *hint = self.fields.len() - 1;
        } else if second_w > p.w_prune {
            let (a, b) = (best_i, second_i);
            let steps = super::metric::Steps::of(p);
            let victim = if steps.prune_first(&self.fields[a].metric, &self.fields[b].metric) {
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

    /// Updates the fields of `batch` at once (`lane_update.rs`), then, field by field in
    /// order, the blend sums `(Σw, Σwy)`, projections and screening copies, as
    /// [`update_field`] would; empties the batch.
    #[inline(always)]
    fn flush_batch<D: Dim>(
        &mut self,
        d: D,
        batch: &mut Batch,
        yn: f64,
        p: &LwprParams,
        s: &mut UpdateScratch,
        (sw, swy): (&mut f64, &mut f64),
    ) {
        if batch.len == 0 {
            return;
        }
        // Read in place: a copy would load the batch in wide pieces, each over several of
        // the pushes' narrow stores, which the CPU cannot forward to a wider load (it then
        // waits until they reach the cache).
        let b: &Batch = batch;
        let mut fit = [0.0; BATCH];
        // A lone field runs in the kernel too, beside three padding lanes: more instructions
        // than the per-field code (cross2d: about 1,500 against 900), and on a Zen 4 no more
        // time (`scripts/speed-ab.sh`, 61 pairs: 0.985 on 500×20, 0.990 on the stream).
        if !update_batch(&mut self.fields, b, d.n(), &s.xn, yn, p, &mut fit) {
            // No kernel (1-n projections with n ≤ 4, AVX and FMA).
            for l in 0..b.len {
                if let Some(fit) = update_field(self, d, b.k[l], b.q[l], b.w[l], yn, p, s) {
                    *sw += b.w[l];
                    *swy += b.w[l] * fit;
                }
            }
            batch.len = 0;
            return;
        }
        for l in 0..b.len {
            let (k, w) = (b.k[l], b.w[l]);
            let f = &mut self.fields[k];
            if f.trustworthy {
                *sw += w;
                *swy += w * fit[l];
            }
            f.maybe_add_projection(p.max_projections, p.add_threshold, p.init_s2);
            self.field_changed(d, true, k);
        }
        batch.len = 0;
    }

    /// Refreshes what is derived from field `k` after its update: trust flag, screening
    /// copies, neighbour lists, linear form.
    #[inline(always)]
    fn field_changed<D: Dim>(&mut self, d: D, diag: bool, k: usize) {
        let n = d.n();
        let f = &self.fields[k];
        self.trusted[k] = f.trustworthy;
        if diag {
            // Of length `n` fixed at compile time for 1-4 inputs: moves, no memcpy call.
            self.diags[k * n..(k + 1) * n].copy_from_slice(&f.metric.d()[..n]);
            self.nb.on_metric(n, k, &self.centers, &self.diags);
            if n >= BLOCKED_FROM {
                self.refresh_block_d(k);
            } else {
                self.small.set_d(n, k, &f.metric.d()[..n]);
            }
        } else if n >= BLOCKED_FROM {
            self.refresh_block_m(k);
        }
        if n >= BLOCKED_FROM {
            self.refresh_lin(k);
        }
    }
}

/// The two largest activations of an update with their fields: `best` the first field
/// offered with the largest, `second` the first of the others with the largest (0 and
/// `usize::MAX` before any).
#[derive(Debug, Clone, Copy, PartialEq)]
struct TopTwo {
    best: (f64, usize),
    second: (f64, usize),
}

impl Default for TopTwo {
    fn default() -> Self {
        TopTwo { best: (0.0, usize::MAX), second: (0.0, usize::MAX) }
    }
}

impl TopTwo {
    /// Offers field `k` activated at `w`, by selects: which field wins is data, not a
    /// pattern, and a branch on it would wait for `exp` and then often be mispredicted
    /// (as branches this cost 8-13 % of a cross2d update, docs/lwpr-figures.md).
    #[inline(always)]
    fn offer(&mut self, w: f64, k: usize) {
        let (above_best, above_second) = (w > self.best.0, w > self.second.0);
        let runner = select_unpredictable(above_best, self.best, (w, k));
        self.second = select_unpredictable(above_second, runner, self.second);
        self.best = select_unpredictable(above_best, (w, k), self.best);
    }
}

/// Copies row `k` of the row-major `rows` (`n` per field) into lane `k` of the blocked
/// layout `blocks`; a short row (unchecked deserialised data) writes what it has.
fn write_lane(blocks: &mut [f64], rows: &[f64], n: usize, k: usize) {
    let (base, lane) = ((k / LANES) * n * LANES, k % LANES);
    let src = rows.get(k * n..(k + 1) * n).unwrap_or(&[]);
    for (l, &v) in blocks[base..base + n * LANES].chunks_exact_mut(LANES).zip(src) {
        l[lane] = v;
    }
}

/// One active field's update by the per-field code: regression, metric, projections,
/// λ; returns the prediction `y − res` of the updated field if it is trustworthy.
///
/// Compiled for FMA as well and picked at run time: the per-field code's `f64::mul_add`s
/// (the lane kernel's fused pairs) are then one instruction each instead of a call, with the
/// same bits.
#[multiversion(targets("x86_64+avx2+fma"))]
#[allow(clippy::too_many_arguments)] // the dimension besides the update's inputs
fn update_field<D: Dim>(
    out: &mut OutputModel,
    d: D,
    k: usize,
    q: f64,
    w: f64,
    yn: f64,
    p: &LwprParams,
    s: &mut UpdateScratch,
) -> Option<f64> {
    let n = d.n();
    let f = &mut out.fields[k];
    let (dx, xn, c) = (&mut s.dx[..n], &s.xn[..n], &f.c[..n]);
    for i in 0..n {
        dx[i] = xn[i] - c[i];
    }
    f.update_regression_in(d, &s.xn, yn, w, p.direction_terms, &mut s.trace);
    let fit = f.trustworthy.then(|| yn - s.trace.res[f.n_used()]);
    f.update_metric_in(d, w, q, &s.dx, p, &s.trace, &mut s.metric);
    f.maybe_add_projection(p.max_projections, p.add_threshold, p.init_s2);
    f.anneal_lambda(p.tau_lambda, p.final_lambda);
    out.field_changed(d, p.diag_only, k);
    fit
}

/// The body of [`OutputModel::blend_with`], compiled for AVX-512, AVX2 and AVX as well and picked at
/// run time: the screening and the local models then run in wider registers with the same
/// operations in the same order (no fused multiply-adds), so the same bits on every machine.
#[multiversion(targets("x86_64+avx512f+avx512vl+avx2", "x86_64+avx2", "x86_64+avx"))]
fn blend_in(
    out: &OutputModel,
    xn: &[f64],
    p: &LwprParams,
    z: &mut [f64],
    hint: &mut usize,
) -> (f64, f64, bool) {
    let q_lim = p.kernel.q_limit(p.cutoff);
    let mut acc = Blend { sw: 0.0, swy: 0.0, best_q: f64::INFINITY, best_k: *hint };
    // `z` holds two working vectors; the second is the distance scratch of full metrics.
    let (zs, dxs) = z.split_at_mut(out.n);
    let confined =
        out.scan_hinted(p.diag_only, xn, q_lim, dxs, *hint, |k, q| acc.add(out, p, k, q, xn, zs));
    *hint = acc.best_k;
    (acc.sw, acc.swy, confined)
}

/// The running blend of [`blend_in`]: `Σ w`, `Σ w y` over the trustworthy fields above the
/// cutoff, and the most activated field seen.
struct Blend {
    sw: f64,
    swy: f64,
    best_q: f64,
    best_k: usize,
}

impl Blend {
    /// Adds field `k` at squared distance `q` from `xn`.
    #[inline(always)]
    fn add(
        &mut self,
        out: &OutputModel,
        p: &LwprParams,
        k: usize,
        q: f64,
        xn: &[f64],
        z: &mut [f64],
    ) {
        if q < self.best_q {
            (self.best_q, self.best_k) = (q, k);
        }
        if !out.trusted[k] {
            return;
        }
        let w = p.kernel.weight(q);
        if w <= p.cutoff {
            return;
        }
        self.sw += w;
        self.swy += w * out.local_value(k, xn, z);
    }
}

#[cfg(test)]
impl OutputModel {
    /// Gives field `k` (diagonal, fewer than [`BLOCKED_FROM`] inputs) metric `m`, with the
    /// screening copies.
    pub(crate) fn set_metric(&mut self, k: usize, m: Metric) {
        let n = self.n;
        self.diags[k * n..(k + 1) * n].copy_from_slice(m.d());
        self.small.set_d(n, k, m.d());
        self.fields[k].metric = m;
    }

    /// Whether every derived array (screening copies, blocked layout, linear forms) equals
    /// the one rebuilt from scratch from the fields, bit for bit.
    pub(crate) fn derived_consistent(&self) -> bool {
        let fresh = OutputModel::from_fields(self.n, self.fields.clone());
        let b = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        b(&self.centers) == b(&fresh.centers)
            && b(&self.diags) == b(&fresh.diags)
            && b(&self.block_c) == b(&fresh.block_c)
            && b(&self.block_d) == b(&fresh.block_d)
            && b(&self.block_m) == b(&fresh.block_m)
            && b(&self.lin) == b(&fresh.lin)
            && self.small == fresh.small
            && self.trusted == fresh.trusted
    }
}

/// The active fields `(k, q)` at `x` into `active` (see `OutputModel::scan_hinted`), compiled
/// for AVX-512, AVX2 and AVX as well, like [`blend_in`].
#[multiversion(targets("x86_64+avx512f+avx512vl+avx2", "x86_64+avx2", "x86_64+avx"))]
fn collect_active(
    out: &OutputModel,
    diag: bool,
    x: &[f64],
    q_lim: f64,
    dx: &mut [f64],
    hint: usize,
    active: &mut Vec<(usize, f64)>,
) -> bool {
    out.scan_hinted(diag, x, q_lim, dx, hint, |k, q| active.push((k, q)))
}

/// The blocks a blocked scan visits, in ascending order (see `OutputModel::hinted_blocks`).
enum BlockSeq<'a> {
    /// Every block.
    All(std::ops::Range<usize>),
    /// The blocks of the neighbours in `list` (ascending field indices) and of the anchor's
    /// block `vb`, merged in where it belongs; `last`: the block yielded last, `pending`: a
    /// neighbour's block held back while `vb` went first.
    Near { list: std::slice::Iter<'a, u32>, vb: usize, last: Option<usize>, pending: Option<usize> },
}

impl Iterator for BlockSeq<'_> {
    type Item = usize;

    #[inline(always)]
    fn next(&mut self) -> Option<usize> {
        let (list, vb, last, pending) = match self {
            BlockSeq::All(r) => return r.next(),
            BlockSeq::Near { list, vb, last, pending } => (list, *vb, last, pending),
        };
        loop {
            let before_vb = last.is_none_or(|l| l < vb);
            let Some(b) = pending.take().or_else(|| list.next().map(|&j| j as usize / LANES))
            else {
                // The anchor's block comes last if no neighbour lies beyond it.
                return before_vb.then(|| {
                    *last = Some(vb);
                    vb
                });
            };
            if before_vb && vb < b {
                *pending = Some(b);
                *last = Some(vb);
                return Some(vb);
            }
            if *last != Some(b) {
                *last = Some(b);
                return Some(b);
            }
        }
    }
}

/// `Σ_i d_i (x_i − c_i)²` in dimension order, or any value `≥ q_lim` once a partial sum
/// after a multiple of 8 dimensions reaches it (the partial sums only grow). The one
/// definition of `q` for diagonal metrics above 6 inputs (the block kernels of
/// `blocks.rs` sum each lane the same way), so the exhaustive scan and the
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

    /// The cached linear form of every field equals the projection-by-projection PLS
    /// prediction, and the blocked screening finds exactly the fields a per-field quadratic
    /// form finds, with its `q` bit for bit, while fields are created, updated and pruned
    /// (7 and 9 inputs, diagonal and full metrics).
    #[test]
    fn linear_forms_and_blocked_screening_match_the_fields_they_are_derived_from() {
        for (n, diag) in [(7usize, true), (9, true), (7, false), (9, false)] {
            // The guarded rules: these settings then prune fields and grow projections,
            // which the derived data must follow (the reference rules prune none here).
            let p = LwprParams::new(n, 1)
                .init_d(3.0)
                .w_gen(0.3)
                .w_prune(0.6)
                .max_projections(4)
                .diag_only(diag)
                .steps(crate::lwpr::Steps::Guarded);
            let mut s = scratch(&p);
            let mut out = OutputModel::new(n);
            let mut state = 7u64;
            let mut rnd = || {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
            };
            let (mut removed, mut projections) = (0, 0);
            for step in 0..3000 {
                let x: Vec<f64> = (0..n).map(|_| rnd()).collect();
                let y = x.iter().enumerate().map(|(i, v)| (i as f64 + 1.0) * v).sum::<f64>().sin();
                let before = out.fields.len();
                learn(&mut out, &p, &mut s, &x, y);
                removed += usize::from(out.fields.len() < before);
                if step % 100 == 0 {
                    assert!(out.derived_consistent(), "n {n} step {step}");
                }
                let q: Vec<f64> = (0..n).map(|_| 1.2 * rnd()).collect();
                let mut z = vec![0.0; n];
                for (k, f) in out.fields.iter().enumerate() {
                    let r = f.n_used();
                    projections = projections.max(r);
                    let reference = f.predict_local(&q, r, &mut z, |_, _| {});
                    let cached = out.local_value(k, &q, &mut z);
                    assert!(
                        (cached - reference).abs() <= 1e-12 * (1.0 + reference.abs()),
                        "{cached} {reference}"
                    );
                }
                let q_lim = p.kernel.q_limit(p.cutoff);
                let mut found = Vec::new();
                out.scan(diag, &q, q_lim, &mut z, |k, qk| found.push((k, qk)));
                let brute: Vec<usize> = (0..out.fields.len())
                    .filter(|&k| {
                        out.fields[k].metric.quad_between(
                            &q,
                            &out.fields[k].c,
                            f64::INFINITY,
                            &mut z,
                        ) < q_lim
                    })
                    .collect();
                assert_eq!(
                    found.iter().map(|v| v.0).collect::<Vec<_>>(),
                    brute,
                    "n {n} step {step}"
                );
                for (k, qk) in found {
                    let exact = out.fields[k].metric.quad_between(
                        &q,
                        &out.fields[k].c,
                        f64::INFINITY,
                        &mut z,
                    );
                    assert_eq!(qk.to_bits(), exact.to_bits(), "n {n} diag {diag}");
                }
            }
            assert!(out.derived_consistent());
            assert!(
                removed > 0 && out.fields.len() > 8 && projections >= 3,
                "{removed} {} {projections}",
                out.fields.len()
            );
        }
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
        out.set_metric(0, Metric::diagonal(&[2.0]).unwrap());
        learn(&mut out, &p, &mut s, &[1.27], 0.0);
        assert_eq!(out.fields.len(), 2);
        assert_eq!(out.fields[1].metric.d(), &[2.0]);
        // Far from both (activation < 0.1·w_gen): init_d.
        learn(&mut out, &p, &mut s, &[10.0], 0.0);
        assert_eq!(out.fields.len(), 3);
        assert_eq!(out.fields[2].metric.d(), &[1.0]);
        assert_eq!(out.centers, vec![0.0, 1.27, 10.0]);
    }

    /// The update compiled for a fixed dimension (1-4 inputs, `with_dim!`) learns bit for
    /// bit what the one with the run-time dimension learns: diagonal and full metrics, with
    /// and without IDBD (and the direction terms), fields created, updated and pruned.
    #[test]
    fn fixed_dimension_updates_equal_the_run_time_dimension_ones() {
        use super::super::field::Dynamic;
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        for n in 1..=4 {
            for (diag, meta) in [(true, false), (true, true), (false, true)] {
                let p = LwprParams::new(n, 1)
                    .init_d(50.0)
                    .init_alpha(100.0)
                    .w_gen(0.3)
                    .w_prune(0.7)
                    .diag_only(diag)
                    .meta(meta)
                    .direction_terms(meta);
                let init = p.initial_metric().unwrap();
                let (mut fixed, mut dynamic) = (OutputModel::new(n), OutputModel::new(n));
                let (mut s1, mut s2) = (scratch(&p), scratch(&p));
                for _ in 0..1500 {
                    let x: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
                    let y = (6.0 * x[0]).sin() + x.iter().sum::<f64>();
                    s1.xn.copy_from_slice(&x);
                    s2.xn.copy_from_slice(&x);
                    let a = fixed.update(y, &p, &init, &mut s1, &mut { NO_HINT }).0;
                    let b =
                        dynamic.update_in(Dynamic(n), y, &p, &init, &mut s2, &mut { NO_HINT }).0;
                    assert_eq!(a.to_bits(), b.to_bits(), "n = {n}, diag {diag}, meta {meta}");
                }
                let bits = |o: &OutputModel| serde_json::to_string(&o.fields).unwrap();
                assert_eq!(bits(&fixed), bits(&dynamic), "n = {n}, diag {diag}, meta {meta}");
                assert!(fixed.fields.len() > 1, "n = {n}: {} fields", fixed.fields.len());
                assert!(fixed.derived_consistent());
            }
        }
    }

    /// The batched update (`lane_update.rs`, 4 fields per AVX lane set) learns bit for bit
    /// what the per-field code learns: 1-4 inputs, both kernels, one and two outputs, with
    /// fields created and pruned, steps refused (α halved), projections added (batches of
    /// mixed projection counts split) and partial batches; predictions and the serialised
    /// models compared exactly after every sample.
    #[test]
    fn lane_batches_learn_the_per_field_bits() {
        use super::super::metric::lane_update::tests::{LANES_RUN, PER_FIELD_ONLY};
        use crate::Kernel;
        use rand::{RngExt, SeedableRng};
        if !lane_update::applies(&LwprParams::new(2, 1), 2) {
            eprintln!("no AVX: the batched update does not run on this CPU");
            return;
        }
        let mut rng = rand_pcg::Pcg64::seed_from_u64(11);
        // Shortest round-trip decimals: equal strings, equal bits.
        let json = |o: &OutputModel| serde_json::to_string(o).unwrap();
        let mut coverage = Vec::new();
        for n in 1..=4 {
            let (mut created, mut pruned, mut refused, mut max_proj) = (0, 0, 0, 0);
            // Wiggly data: fields created, pruned, projections added; a smooth function and
            // wide fields: large widening steps are refused.
            for (kernel, init_d, alpha, smooth) in [
                (Kernel::Gaussian, 30.0, 2000.0, false),
                (Kernel::BiSquare, 30.0, 2000.0, false),
                (Kernel::Gaussian, 5.0, 1e6, true),
            ] {
                let p = LwprParams::new(n, 1)
                    .init_d(init_d)
                    .init_alpha(alpha)
                    .w_gen(0.3)
                    .w_prune(0.6)
                    .kernel(kernel);
                assert!(lane_update::applies(&p, n));
                let init = p.initial_metric().unwrap();
                let (mut lanes, mut fields) = (OutputModel::new(n), OutputModel::new(n));
                let (mut s1, mut s2) = (scratch(&p), scratch(&p));
                LANES_RUN.set(0);
                for step in 0..3000 {
                    let x: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
                    let y = if smooth {
                        0.5 * x.iter().sum::<f64>() + 0.01 * rng.random_range(-1.0..1.0)
                    } else {
                        (5.0 * x[0]).sin() * x.iter().sum::<f64>().cos()
                            + 0.1 * rng.random_range(-1.0..1.0)
                    };
                    s1.xn.copy_from_slice(&x);
                    s2.xn.copy_from_slice(&x);
                    let before = fields.fields.len();
                    PER_FIELD_ONLY.set(false);
                    let a = lanes.update(y, &p, &init, &mut s1, &mut { NO_HINT }).0;
                    PER_FIELD_ONLY.set(true);
                    let b = fields.update(y, &p, &init, &mut s2, &mut { NO_HINT }).0;
                    PER_FIELD_ONLY.set(false);
                    assert_eq!(a.to_bits(), b.to_bits(), "n {n} {kernel:?} step {step}");
                    created += usize::from(fields.fields.len() > before);
                    pruned += usize::from(fields.fields.len() < before);
                    // A refused step halves α (fixed otherwise without IDBD).
                    refused +=
                        fields.fields.iter().flat_map(|f| &f.alpha).filter(|&&a| a < alpha).count();
                    max_proj =
                        fields.fields.iter().map(|f| f.n_proj()).max().unwrap().max(max_proj);
                    if step % 50 == 0 {
                        assert_eq!(json(&lanes), json(&fields), "n {n} {kernel:?} step {step}");
                    }
                }
                assert_eq!(json(&lanes), json(&fields), "n {n} {kernel:?}");
                assert!(lanes.derived_consistent());
                assert!(LANES_RUN.get() > 1000, "n {n} {kernel:?}: {} in lanes", LANES_RUN.get());
            }
            eprintln!(
                "n {n}: created {created}, pruned {pruned}, refused {refused}, projections {max_proj}"
            );
            coverage.push(created > 5 && pruned > 0 && refused > 0 && (n < 3 || max_proj > 2));
        }
        assert!(coverage.iter().all(|&c| c), "{coverage:?}");
        // Two outputs through the public API.
        let p = LwprParams::new(2, 2).init_d(50.0).init_alpha(250.0).w_gen(0.2).w_prune(0.7);
        let (mut lanes, mut fields) = (p.clone().build().unwrap(), p.build().unwrap());
        let (mut ya, mut yb) = ([0.0; 2], [0.0; 2]);
        for _ in 0..3000 {
            let x: [f64; 2] = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            let y = [(4.0 * x[0]).sin() + x[1], (x[0] * x[1] * 8.0).exp().min(3.0)];
            PER_FIELD_ONLY.set(false);
            lanes.update(&x, &y, &mut ya).unwrap();
            PER_FIELD_ONLY.set(true);
            fields.update(&x, &y, &mut yb).unwrap();
            PER_FIELD_ONLY.set(false);
            assert_eq!(ya.map(f64::to_bits), yb.map(f64::to_bits));
        }
        assert_eq!(serde_json::to_string(&lanes).unwrap(), serde_json::to_string(&fields).unwrap());
    }

    /// `TopTwo` keeps, of any sequence of activations with ties, the first largest and the
    /// first largest of the rest, as a sort of the offers by (activation descending, order
    /// ascending) gives them.
    #[test]
    fn the_top_two_are_the_first_two_of_a_stable_descending_sort() {
        let mut state = 5u64;
        let mut rnd = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            state >> 33
        };
        for len in 0..12 {
            for _ in 0..200 {
                // Few distinct values, so that ties are common.
                let w: Vec<f64> = (0..len).map(|_| (1 + rnd() % 4) as f64 / 4.0).collect();
                let mut top = TopTwo::default();
                for (k, &wk) in w.iter().enumerate() {
                    top.offer(wk, k);
                }
                let mut order: Vec<usize> = (0..len).collect();
                order.sort_by(|&a, &b| w[b].total_cmp(&w[a])); // stable: ties keep their order
                let pick = |i: usize| order.get(i).map_or((0.0, usize::MAX), |&k| (w[k], k));
                assert_eq!(top, TopTwo { best: pick(0), second: pick(1) }, "{w:?}");
            }
        }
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
        out.set_metric(1, Metric::diagonal(&[1.01]).unwrap());
        let kept_center = out.fields[0].c.clone();
        learn(&mut out, &p, &mut s, &[1.0], 0.0);
        assert_eq!(out.fields.len(), 1);
        assert_eq!(out.fields[0].c, kept_center);
        assert_eq!(out.centers, kept_center);
        assert_eq!(out.diags, vec![1.0]);
    }
}
