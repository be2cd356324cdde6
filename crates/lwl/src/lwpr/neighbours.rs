//! Neighbour lists of the receptive fields of one output (Humanoids paper §4.2), defined so
//! that a lookup confined to the neighbourhood of one active field is *exactly* the
//! exhaustive lookup.
//!
//! # The relation, and why confined lookups are exact
//!
//! Let `r = q_limit(cutoff)`; field `k` is active at `x` when `q_k(x) = (x−c_k)ᵀD_k(x−c_k) < r`,
//! i.e. when `x` lies in its *cutoff ellipsoid* `E_k`. Every field active at `x` contains `x`,
//! so any two active fields have intersecting cutoff ellipsoids. Hence if the relation
//! "`i ~ j` unless `E_i ∩ E_j = ∅` is certain" is kept complete, then for any field `v`
//! active at `x`, **every** field active at `x` is `v` or a neighbour of `v`, and scanning
//! `{v} ∪ N(v)` in ascending index order visits exactly the fields, in exactly the order,
//! of the exhaustive scan: sums, maxima, creation and pruning come out bit for bit the same.
//!
//! The paper's relation (the other field activated above `w_gen` at the point closest to
//! both, `x* = (D_i + D_j)⁻¹(D_i c_i + D_j c_j)`, checked lazily one pair per update) cannot
//! give this guarantee: `w_gen > cutoff`, so two fields can both be active somewhere without
//! being paper-neighbours, and a pair not yet checked is simply missing. We keep the paper's
//! point as the first certificate tried (see [`certainly_disjoint`], `t = ½`) but decide on
//! the cutoff itself and keep the relation complete at all times:
//!
//! * **Certificate of disjointness** (Lagrangian weak duality): for any `t ∈ [0, 1]`,
//!   `g(t) = min_x (1−t) q_i(x) + t q_j(x) ≤ min_x max(q_i(x), q_j(x))`, so `g(t) > r` proves
//!   the ellipsoids disjoint. For diagonal metrics `g(t) = Σ_l t(1−t) a_l b_l Δ_l² /
//!   ((1−t) a_l + t b_l)` (`a = D_i`, `b = D_j`, `Δ = c_i − c_j`), concave in `t`; we try
//!   `t = ½` (the paper's closest point, for which `g = ½ q_i(x*) + ½ q_j(x*)`) and then a
//!   golden-section search. Failing to certify only costs speed (a superfluous
//!   neighbour), never exactness.
//! * **Metrics move** with every update. Each field records a *floor* `D̃_k = D_k / WIDEN`
//!   (its ellipsoid widened by `√WIDEN`) and pairs are certified with the floors. While
//!   `D_k ≥ D̃_k` elementwise the current ellipsoid lies inside the recorded one, so the
//!   recorded relation stays a superset of the true one. When an update pushes some
//!   `D_k,l` below its floor, field `k` re-records its floor and is re-certified against
//!   every other field (`O(K n)`, rare: `D` must shrink by the factor `WIDEN`).
//! * **Creation** certifies the new field against all others; **pruning** (`Vec::remove`)
//!   drops the field from every list and shifts the indices above it down by one.
//! * Rounding: disjointness is declared only when `g(t) > r (1 + 1e-8)`; the relative error
//!   of the computed `q` and `g` is a few `n ε`, far below that margin.
//!
//! Only diagonal metrics are covered; with full metrics the hinted paths fall back to the
//! exhaustive scan (still exact).

/// How much a field's metric may shrink (elementwise factor) before its neighbour list is
/// recomputed: the floors are `D / WIDEN`.
pub(crate) const WIDEN: f64 = 1.5;

/// Golden-section iterations of the disjointness certificate.
const GOLDEN_STEPS: usize = 20;

/// Neighbour lists of the fields of one output (see the module documentation).
#[derive(Debug, Clone, PartialEq, Default)]
pub(crate) struct Neighbours {
    /// `q_limit(cutoff)` the relation was certified for; `None` while disabled.
    r: Option<f64>,
    /// Floors `D̃_k`, row-major `K × n`.
    floors: Vec<f64>,
    /// Sorted neighbour indices of each field (never itself).
    lists: Vec<Vec<u32>>,
    /// How many times a field was re-certified because its metric shrank below its floor.
    pub(crate) recertified: u64,
}

impl Neighbours {
    /// The `q_limit` the lists hold for, if enabled.
    pub(crate) fn q_limit(&self) -> Option<f64> {
        self.r
    }

    /// Sorted neighbours of field `k`.
    #[inline]
    pub(crate) fn list(&self, k: usize) -> &[u32] {
        &self.lists[k]
    }

    /// Disables and forgets the lists.
    pub(crate) fn clear(&mut self) {
        *self = Neighbours::default();
    }

    /// Builds the complete relation for the fields in the screening arrays.
    pub(crate) fn build(&mut self, n: usize, centers: &[f64], diags: &[f64], r: f64) {
        self.clear();
        self.r = Some(r);
        let k_count = centers.len().checked_div(n).unwrap_or(0);
        for k in 0..k_count {
            self.floors.extend(diags[k * n..(k + 1) * n].iter().map(|d| d / WIDEN));
            self.lists.push(Vec::new());
        }
        for i in 0..k_count {
            for j in i + 1..k_count {
                if !self.disjoint(n, centers, i, j) {
                    self.lists[i].push(j as u32);
                    self.lists[j].push(i as u32);
                }
            }
        }
    }

    fn disjoint(&self, n: usize, centers: &[f64], i: usize, j: usize) -> bool {
        certainly_disjoint(
            &centers[i * n..(i + 1) * n],
            &self.floors[i * n..(i + 1) * n],
            &centers[j * n..(j + 1) * n],
            &self.floors[j * n..(j + 1) * n],
            self.r.unwrap_or(f64::INFINITY),
        )
    }

    /// A field was appended (it is the last one).
    pub(crate) fn on_push(&mut self, n: usize, centers: &[f64], diags: &[f64]) {
        if self.r.is_none() {
            return;
        }
        let k = self.lists.len();
        self.floors.extend(diags[k * n..(k + 1) * n].iter().map(|d| d / WIDEN));
        let mut list = Vec::new();
        for j in 0..k {
            if !self.disjoint(n, centers, k, j) {
                list.push(j as u32);
                // `k` is the largest index: appending keeps `lists[j]` sorted.
                self.lists[j].push(k as u32);
            }
        }
        self.lists.push(list);
    }

    /// Field `k` was removed with `Vec::remove`: indices above it shift down.
    pub(crate) fn on_remove(&mut self, n: usize, k: usize) {
        if self.r.is_none() {
            return;
        }
        self.lists.remove(k);
        self.floors.drain(k * n..(k + 1) * n);
        let k = k as u32;
        for list in &mut self.lists {
            list.retain(|&j| j != k);
            for j in list.iter_mut() {
                if *j > k {
                    *j -= 1;
                }
            }
        }
    }

    /// Field `k`'s diagonal metric changed: re-certify it if it shrank below its floor.
    #[inline]
    pub(crate) fn on_metric(&mut self, n: usize, k: usize, centers: &[f64], diags: &[f64]) {
        if self.r.is_none() {
            return;
        }
        let d = &diags[k * n..(k + 1) * n];
        let floor = &self.floors[k * n..(k + 1) * n];
        if d.iter().zip(floor).all(|(d, f)| d >= f) {
            return;
        }
        self.recertify(n, k, centers, diags);
    }

    #[cold]
    fn recertify(&mut self, n: usize, k: usize, centers: &[f64], diags: &[f64]) {
        self.recertified += 1;
        for l in 0..n {
            self.floors[k * n + l] = diags[k * n + l] / WIDEN;
        }
        let ku = k as u32;
        let old = std::mem::take(&mut self.lists[k]);
        let mut list = Vec::with_capacity(old.len());
        // Walk the old (sorted) list alongside `j` so that other fields' lists are touched
        // only where the relation changes.
        let mut old_at = 0;
        for j in 0..self.lists.len() {
            if j == k {
                continue;
            }
            let was = old_at < old.len() && old[old_at] as usize == j;
            if was {
                old_at += 1;
            }
            let linked = !self.disjoint(n, centers, k, j);
            if linked != was {
                let other = &mut self.lists[j];
                match other.binary_search(&ku) {
                    Err(pos) if linked => other.insert(pos, ku),
                    Ok(pos) if !linked => {
                        other.remove(pos);
                    }
                    _ => {}
                }
            }
            if linked {
                list.push(j as u32);
            }
        }
        self.lists[k] = list;
    }

    /// Checks the invariant against a brute-force recomputation (for tests).
    #[cfg(test)]
    pub(crate) fn is_consistent(&self, n: usize, centers: &[f64], diags: &[f64]) -> bool {
        let k_count = self.lists.len();
        if self.floors.len() != k_count * n || centers.len() != k_count * n {
            return false;
        }
        for k in 0..k_count {
            for l in 0..n {
                if diags[k * n + l] < self.floors[k * n + l] {
                    return false;
                }
            }
            let want: Vec<u32> = (0..k_count)
                .filter(|&j| j != k && !self.disjoint(n, centers, k, j))
                .map(|j| j as u32)
                .collect();
            if self.lists[k] != want {
                return false;
            }
        }
        true
    }
}

/// `g(t) = min_x (1−t) q_a(x) + t q_b(x)` for diagonal metrics `a`, `b` and centres `ca`,
/// `cb`, and its derivative `g'(t)`.
#[inline]
fn dual(t: f64, ca: &[f64], a: &[f64], cb: &[f64], b: &[f64]) -> (f64, f64) {
    let s = 1.0 - t;
    let (mut g, mut dg) = (0.0, 0.0);
    for l in 0..ca.len() {
        let delta = ca[l] - cb[l];
        let k = a[l] * b[l] * delta * delta;
        let den = s * a[l] + t * b[l];
        g += k * t * s / den;
        // d/dt [t s / (s a + t b)] = ((s − t)(s a + t b) − t s (b − a)) / (s a + t b)².
        dg += k * ((s - t) * den - t * s * (b[l] - a[l])) / (den * den);
    }
    (g, dg)
}

/// Whether the ellipsoids `{x : (x−ca)ᵀ diag(a) (x−ca) < r}` and `{x : (x−cb)ᵀ diag(b) (x−cb)
/// < r}` are certainly disjoint (a `false` may be a missed certificate; a `true` is proved
/// by weak duality, see the module documentation).
///
/// The search stops early both ways: on a certificate `g(t) > r`, and when the tangents of
/// the concave `g` already bound its maximum over `[0, 1]` below `r` (no certificate exists).
pub(crate) fn certainly_disjoint(ca: &[f64], a: &[f64], cb: &[f64], b: &[f64], r: f64) -> bool {
    let thr = r * (1.0 + 1e-8);
    if !thr.is_finite() {
        return false;
    }
    let mut upper = f64::INFINITY;
    let probe = |t: f64, upper: &mut f64| -> Option<bool> {
        let (g, dg) = dual(t, ca, a, cb, b);
        if g > thr {
            return Some(true);
        }
        // Concavity: g(t') ≤ g(t) + g'(t)(t' − t) on [0, 1].
        *upper = upper.min(g + (dg * (0.0 - t)).max(dg * (1.0 - t)));
        if *upper <= thr { Some(false) } else { None }
    };
    if let Some(v) = probe(0.5, &mut upper) {
        return v;
    }
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let mut t1 = hi - phi * (hi - lo);
    let mut t2 = lo + phi * (hi - lo);
    let mut g1 = dual(t1, ca, a, cb, b).0;
    let mut g2 = dual(t2, ca, a, cb, b).0;
    for _ in 0..GOLDEN_STEPS {
        if g1 > thr || g2 > thr {
            return true;
        }
        if g1 < g2 {
            lo = t1;
            t1 = t2;
            g1 = g2;
            t2 = lo + phi * (hi - lo);
            if let Some(v) = probe(t2, &mut upper) {
                return v;
            }
            g2 = dual(t2, ca, a, cb, b).0;
        } else {
            hi = t2;
            t2 = t1;
            g2 = g1;
            t1 = hi - phi * (hi - lo);
            if let Some(v) = probe(t1, &mut upper) {
                return v;
            }
            g1 = dual(t1, ca, a, cb, b).0;
        }
    }
    g1 > thr || g2 > thr
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    /// Brute force: sample the segment-free sufficient condition "some point is inside both"
    /// by minimising max(q_a, q_b) over a dense 2-D grid.
    fn grid_min_max(ca: &[f64], a: &[f64], cb: &[f64], b: &[f64]) -> f64 {
        let mut best = f64::INFINITY;
        let steps = 400;
        for i in 0..=steps {
            for j in 0..=steps {
                let x =
                    [-4.0 + 8.0 * i as f64 / steps as f64, -4.0 + 8.0 * j as f64 / steps as f64];
                let qa: f64 = (0..2).map(|l| a[l] * (x[l] - ca[l]).powi(2)).sum();
                let qb: f64 = (0..2).map(|l| b[l] * (x[l] - cb[l]).powi(2)).sum();
                best = best.min(qa.max(qb));
            }
        }
        best
    }

    #[test]
    fn certificate_is_sound_and_nearly_tight_against_a_grid_search() {
        let mut rng = Pcg64::seed_from_u64(3);
        let mut certified = 0;
        for _ in 0..200 {
            let ca = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)];
            let cb = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)];
            let a = [rng.random_range(0.5..20.0), rng.random_range(0.5..20.0)];
            let b = [rng.random_range(0.5..20.0), rng.random_range(0.5..20.0)];
            let r = 2.0;
            let truth = grid_min_max(&ca, &a, &cb, &b);
            if certainly_disjoint(&ca, &a, &cb, &b, r) {
                certified += 1;
                // Sound: no grid point lies in both.
                assert!(truth > r, "certified disjoint but min max q = {truth}");
            } else {
                // Nearly tight: the grid finds a point in both (slightly widened).
                assert!(truth < r * 1.05, "missed certificate: min max q = {truth}");
            }
        }
        assert!(certified > 20 && certified < 180, "{certified}");
    }

    #[test]
    fn the_derivative_of_the_dual_matches_finite_differences() {
        let (ca, cb, a, b) = ([0.3, -1.0, 2.0], [1.2, 0.5, -0.3], [2.0, 5.0, 0.1], [7.0, 1.0, 3.0]);
        for &t in &[0.1, 0.5, 0.83] {
            let h = 1e-6;
            let fd =
                (dual(t + h, &ca, &a, &cb, &b).0 - dual(t - h, &ca, &a, &cb, &b).0) / (2.0 * h);
            let d = dual(t, &ca, &a, &cb, &b).1;
            assert!((fd - d).abs() < 1e-6 * (1.0 + d.abs()), "{fd} vs {d}");
        }
    }

    #[test]
    fn the_papers_closest_point_value_is_the_dual_at_one_half() {
        let (ca, cb, a, b) = ([0.3, -1.0], [1.2, 0.5], [2.0, 5.0], [7.0, 1.0]);
        // x* = (A + B)^-1 (A ca + B cb), elementwise.
        let xs: Vec<f64> = (0..2).map(|l| (a[l] * ca[l] + b[l] * cb[l]) / (a[l] + b[l])).collect();
        let qa: f64 = (0..2).map(|l| a[l] * (xs[l] - ca[l]).powi(2)).sum();
        let qb: f64 = (0..2).map(|l| b[l] * (xs[l] - cb[l]).powi(2)).sum();
        let g = dual(0.5, &ca, &a, &cb, &b).0;
        assert!((g - 0.5 * (qa + qb)).abs() < 1e-12 * (1.0 + g));
    }
}
