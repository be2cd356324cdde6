//! Moving the state of a batch's fields into [`FieldLanes`] and back as whole vectors.
//!
//! A run of `G ≤ 4` consecutive `f64` of four fields (one vector entry range, or the
//! scalars that `#[repr(C)]` keeps consecutive in [`Field`] and [`Projection`]) is loaded
//! transposed to one register per member holding its four lanes
//! ([`crate::tri::load_columns`]); the stores transpose back. The addresses
//! are found, and the vector lengths checked, once per batch ([`Addr::of`]).
//!
//! Padding lanes (from `b.len` on) read lane 0's field. Their results are stored to it
//! too, before lane 0's own, which overwrite them: the stores need no test of the lane
//! count.

use std::arch::x86_64::*;
use std::marker::PhantomData;
use std::ptr;

use super::super::super::field::{Field, Projection};
use super::{BATCH, Batch, FieldLanes, L};
use crate::tri::{load_columns, store_columns};

/// One address per lane.
type Ptrs<T = f64> = [*mut T; BATCH];

/// The addresses of the state of a batch's fields (`N` inputs, `R` projections), lane by
/// lane, padding lanes with lane 0's.
///
/// Invariant: every pointer is valid for reads and writes for `'a` (the fields and
/// projections whole, `N` values of `M` and `D`), the fields' `c`, `x0` and `α` and the
/// projections' `u`, `SZ` and `p` have at least `N` entries, and the batch's fields are
/// distinct; nothing else reaches them meanwhile (`Addr` holds the fields' borrow).
pub(super) struct Addr<'a, const N: usize, const R: usize> {
    f: Ptrs<Field>,
    m: Ptrs,
    d: Ptrs,
    pj: [Ptrs<Projection>; R],
    _fields: PhantomData<&'a mut [Field]>,
}

/// The data of vector `v` of each lane's `T`.
///
/// # Safety
/// Each pointer of `base` is valid for reads and writes, and no reference to its `T` lives.
#[inline(always)]
unsafe fn data<T>(base: &Ptrs<T>, v: impl Fn(&mut T) -> &mut Vec<f64>) -> Ptrs {
    // SAFETY: the caller's guarantee; the reference ends here.
    base.map(|b| unsafe { v(&mut *b) }.as_mut_ptr())
}

/// The first `N` entries of `v` (checked).
#[inline(always)]
fn slot<const N: usize>(v: &mut [f64]) -> *mut f64 {
    v[..N].as_mut_ptr()
}

/// The run at byte offset `off` of each lane's `T`.
#[inline(always)]
fn run_at<T>(base: &Ptrs<T>, off: usize) -> Ptrs {
    // `wrapping_byte_add` for a safe function: `off` is a member's offset, in bounds.
    base.map(|b| b.wrapping_byte_add(off).cast::<f64>())
}

impl<'a, const N: usize, const R: usize> Addr<'a, N, R> {
    /// The addresses of the fields `b.k[..b.len]` of `fields` (distinct, as a batch's are).
    ///
    /// # Panics
    /// If `b` is empty or lists a field out of range, or a field has fewer than `R`
    /// projections, a vector fewer than `N` entries or a full metric.
    #[inline(always)]
    pub(super) fn of(fields: &'a mut [Field], b: &Batch) -> Self {
        assert!((1..=BATCH).contains(&b.len), "batch of 1 to {BATCH} fields");
        let count = fields.len();
        let base = fields.as_mut_ptr();
        let null = ptr::null_mut::<f64>();
        let mut a = Addr {
            f: [null.cast(); BATCH],
            m: [null; BATCH],
            d: [null; BATCH],
            pj: [[null.cast(); BATCH]; R],
            _fields: PhantomData,
        };
        for l in 0..b.len {
            let k = b.k[l];
            assert!(k < count, "field {k} of {count}");
            // SAFETY: `k < fields.len()`, and this reference is the only one to field `k`
            // while it lives (the batch's indices are distinct; `fields` is borrowed).
            let f = unsafe { &mut *base.add(k) };
            assert!(f.c.len().min(f.x0.len()).min(f.alpha.len()) >= N, "field vectors");
            let (m, d) = f.metric.diagonal_mut();
            (a.m[l], a.d[l]) = (slot::<N>(m), slot::<N>(d));
            for (r, pj) in f.proj[..R].iter_mut().enumerate() {
                assert!(pj.u.len().min(pj.sz.len()).min(pj.p.len()) >= N, "projection vectors");
                a.pj[r][l] = ptr::from_mut(pj);
            }
            // Last: no reborrow of the field follows.
            a.f[l] = ptr::from_mut(f);
        }
        for l in b.len..BATCH {
            (a.f[l], a.m[l], a.d[l]) = (a.f[0], a.m[0], a.d[0]);
            for r in 0..R {
                a.pj[r][l] = a.pj[r][0];
            }
        }
        a
    }

    /// Loads the fields' state into `st` (all but `u_norm` and `p`, which the update does
    /// not read: `β` comes along with its run): [`Addr::gather_field`], each projection's
    /// [`Addr::gather_projection`], each projection's [`Addr::gather_statistics`], then
    /// [`Addr::gather_metric`]. The update calls them in this order, one by one, each just
    /// before it needs its values, so that loaded values do not wait in registers.
    #[cfg(test)]
    #[target_feature(enable = "avx")]
    pub(super) fn gather(&self, st: &mut FieldLanes) {
        self.gather_field(st);
        for r in 0..R {
            self.gather_projection(st, r);
        }
        for r in 0..R {
            self.gather_statistics(st, r);
        }
        self.gather_metric(st);
    }

    /// Stores the state of the first `len` lanes of `st` to their fields: the pieces the
    /// update stores as soon as their values are final, in its order.
    #[cfg(test)]
    #[target_feature(enable = "avx")]
    pub(super) fn scatter(&mut self, st: &FieldLanes, len: usize) {
        self.store_centre(st);
        self.store_weights(st, len);
        for r in 0..R {
            self.store_projection(st, r);
        }
        for r in 0..R {
            self.store_statistics(st, r);
        }
        self.store_errors(st);
        self.store_metric(st);
    }

    // SAFETY (every `unsafe` block of the pieces below): the addresses are readable and
    // writable for their runs (invariant), and padding lanes' stores precede lane 0's
    // (`store`). A piece stores only members that no later piece loads, so the update may
    // run them interleaved.

    /// `λ`, the weight sums, `β_0`, the error sums and `x_0`.
    #[target_feature(enable = "avx")]
    #[inline]
    pub(super) fn gather_field(&self, st: &mut FieldLanes) {
        let v = unsafe { load::<3>(run_at(&self.f, Field::RUN_LAMBDA)) };
        put_run([&mut st.lambda, &mut st.w_sum, &mut st.n_data], v);
        let v = unsafe { load::<3>(run_at(&self.f, Field::RUN_BETA0)) };
        put_run([&mut st.beta0, &mut st.sum_e2, &mut st.sum_e_cv2], v);
        put_n::<N>(&mut st.x0, unsafe { load::<N>(data(&self.f, |f| &mut f.x0)) });
    }

    /// Projection `r`'s regression state (`u`, `SZ`, `SS`, `SR`, `β`, `SSE`, its weight
    /// sums and the first two leave-one-out statistics, which share their run).
    #[target_feature(enable = "avx")]
    #[inline]
    pub(super) fn gather_projection(&self, st: &mut FieldLanes, r: usize) {
        let (pl, pj) = (&mut st.proj[r], &self.pj[r]);
        put_n::<N>(&mut pl.u, unsafe { load::<N>(data(pj, |p| &mut p.u)) });
        put_n::<N>(&mut pl.sz, unsafe { load::<N>(data(pj, |p| &mut p.sz)) });
        let v = unsafe { load::<4>(run_at(pj, Projection::RUN_SS)) };
        put_run([&mut pl.ss, &mut pl.sr, &mut pl.beta, &mut pl.sse], v);
        let v = unsafe { load::<4>(run_at(pj, Projection::RUN_W_SUM)) };
        put_run([&mut pl.w_sum, &mut pl.n_data, &mut pl.stat_w, &mut pl.e], v);
    }

    /// Projection `r`'s last two leave-one-out statistics.
    #[target_feature(enable = "avx")]
    #[inline]
    pub(super) fn gather_statistics(&self, st: &mut FieldLanes, r: usize) {
        let v = unsafe { load::<2>(run_at(&self.pj[r], Projection::RUN_H)) };
        put_run([&mut st.proj[r].h, &mut st.proj[r].r], v);
    }

    /// The centres, `M`, `D` and the learning rates.
    #[target_feature(enable = "avx")]
    #[inline]
    pub(super) fn gather_metric(&self, st: &mut FieldLanes) {
        put_n::<N>(&mut st.c, unsafe { load::<N>(data(&self.f, |f| &mut f.c)) });
        put_n::<N>(&mut st.m, unsafe { load::<N>(self.m) });
        put_n::<N>(&mut st.d, unsafe { load::<N>(self.d) });
        put_n::<N>(&mut st.alpha, unsafe { load::<N>(data(&self.f, |f| &mut f.alpha)) });
    }

    /// `x_0`.
    #[target_feature(enable = "avx")]
    #[inline]
    pub(super) fn store_centre(&mut self, st: &FieldLanes) {
        unsafe { store::<N>(data(&self.f, |f| &mut f.x0), get_n(&st.x0), ALL) };
    }

    /// Projection `r`'s regression state but its weight sums.
    #[target_feature(enable = "avx")]
    #[inline]
    pub(super) fn store_projection(&mut self, st: &FieldLanes, r: usize) {
        let (pl, pj) = (&st.proj[r], &self.pj[r]);
        let z = _mm256_setzero_pd();
        unsafe {
            store::<N>(data(pj, |p| &mut p.u), get_n(&pl.u), ALL);
            store::<N>(data(pj, |p| &mut p.sz), get_n(&pl.sz), ALL);
            store::<N>(data(pj, |p| &mut p.p), get_n(&pl.p), ALL);
            let u_norm = std::mem::offset_of!(Projection, u_norm);
            store::<1>(run_at(pj, u_norm), [get(&pl.u_norm), z, z, z], ALL);
            let v = [get(&pl.ss), get(&pl.sr), get(&pl.beta), get(&pl.sse)];
            store::<4>(run_at(pj, Projection::RUN_SS), v, ALL);
        }
    }

    /// Projection `r`'s weight sums and leave-one-out statistics.
    #[target_feature(enable = "avx")]
    #[inline]
    pub(super) fn store_statistics(&mut self, st: &FieldLanes, r: usize) {
        let (pl, pj) = (&st.proj[r], &self.pj[r]);
        let z = _mm256_setzero_pd();
        unsafe {
            let v = [get(&pl.w_sum), get(&pl.n_data), get(&pl.next.stat_w), get(&pl.next.e)];
            store::<4>(run_at(pj, Projection::RUN_W_SUM), v, ALL);
            let v = [get(&pl.next.h), get(&pl.next.r), z, z];
            store::<2>(run_at(pj, Projection::RUN_H), v, ALL);
        }
    }

    /// `β_0` and the error sums.
    #[target_feature(enable = "avx")]
    #[inline]
    pub(super) fn store_errors(&mut self, st: &FieldLanes) {
        let z = _mm256_setzero_pd();
        let v = [get(&st.beta0), get(&st.next_sum_e2), get(&st.next_sum_e_cv2), z];
        unsafe { store::<3>(run_at(&self.f, Field::RUN_BETA0), v, ALL) };
    }

    /// `M`, `D` and `α` (a lane that took no metric step holds its field's, unchanged).
    #[target_feature(enable = "avx")]
    #[inline]
    pub(super) fn store_metric(&mut self, st: &FieldLanes) {
        unsafe {
            store::<N>(self.m, get_n(&st.m), ALL);
            store::<N>(self.d, get_n(&st.d), ALL);
            store::<N>(data(&self.f, |f| &mut f.alpha), get_n(&st.next_alpha), ALL);
        }
    }

    /// `λ`, the weight sums and the trust flags of the first `len` lanes.
    #[target_feature(enable = "avx")]
    #[inline]
    pub(super) fn store_weights(&mut self, st: &FieldLanes, len: usize) {
        let z = _mm256_setzero_pd();
        let v = [get(&st.lambda), get(&st.w_sum), get(&st.n_data), z];
        unsafe { store::<3>(run_at(&self.f, Field::RUN_LAMBDA), v, ALL) };
        // A vector test, not `st.n_data[l]`: an access to `st` at a run-time offset would keep
        // the compiler from holding the lanes in registers.
        let two_n = _mm256_set1_pd(2.0 * N as f64);
        let trusted = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(get(&st.n_data), two_n));
        for l in 0..len {
            // SAFETY: lane `l`'s field is writable (invariant).
            unsafe { (*self.f[l]).trustworthy = trusted >> l & 1 == 1 };
        }
    }
}

/// Every lane stored.
const ALL: [bool; BATCH] = [true; BATCH];

/// The four lanes of `v` to `dst`.
#[target_feature(enable = "avx")]
#[inline]
pub(super) fn put(dst: &mut L, v: __m256d) {
    // SAFETY: `dst` holds 4 values.
    unsafe { _mm256_storeu_pd(dst.as_mut_ptr(), v) }
}

/// The four lanes of `src` as a register.
#[target_feature(enable = "avx")]
#[inline]
pub(super) fn get(src: &L) -> __m256d {
    // SAFETY: `src` holds 4 values.
    unsafe { _mm256_loadu_pd(src.as_ptr()) }
}

/// The four lanes of `src` as a register, each read by itself: `src` was just written
/// value by value, and one wide load over several stores waits for them to reach the cache.
#[target_feature(enable = "avx")]
#[inline]
pub(super) fn get_scalars(src: &L) -> __m256d {
    // Volatile, so that the compiler does not merge the four reads into one wide load.
    // SAFETY: each pointer is to a value of `src`.
    let v = src.each_ref().map(|x| unsafe { ptr::read_volatile(x) });
    _mm256_set_pd(v[3], v[2], v[1], v[0])
}

/// The first `G` registers of `v` (a run's members) to `G` lane arrays.
#[target_feature(enable = "avx")]
#[inline]
fn put_run<const G: usize>(dst: [&mut L; G], v: [__m256d; 4]) {
    for (d, v) in dst.into_iter().zip(v) {
        put(d, v);
    }
}

/// The first `N` registers of `v` to the first `N` lane arrays of `dst`.
#[target_feature(enable = "avx")]
#[inline]
fn put_n<const N: usize>(dst: &mut [L; 4], v: [__m256d; 4]) {
    for (d, v) in dst[..N].iter_mut().zip(v) {
        put(d, v);
    }
}

/// The four lane arrays of `src` as registers (the unused ones are dead loads).
#[target_feature(enable = "avx")]
#[inline]
fn get_n(src: &[L; 4]) -> [__m256d; 4] {
    [get(&src[0]), get(&src[1]), get(&src[2]), get(&src[3])]
}

/// The run of `G` values at each lane's address, member `g` in register `g` (lane `l`
/// from address `l`); registers from `G` on are meaningless.
///
/// # Safety
/// Each address is readable for `G` values.
#[target_feature(enable = "avx")]
#[inline]
unsafe fn load<const G: usize>(src: Ptrs) -> [__m256d; 4] {
    // SAFETY: `G` values are readable at each address (the caller's guarantee).
    unsafe { load_columns::<G>(src.map(|p| p.cast_const())) }
}

/// Stores member `g` of each lane from register `g` of `cols` (lane `l` to address `l`)
/// for the first `G` members, where `keep[l]`: lanes 3, 2, 1, then 0, so that lane 0's
/// values are the last written to its address (padding lanes share it).
///
/// # Safety
/// Each kept lane's address is writable for `G` values.
#[target_feature(enable = "avx")]
#[inline]
unsafe fn store<const G: usize>(dst: Ptrs, cols: [__m256d; 4], keep: [bool; BATCH]) {
    // SAFETY: `G` values are writable at each kept address (the caller's guarantee).
    unsafe { store_columns::<G>(dst, cols, keep) }
}

#[cfg(test)]
mod tests {
    use super::super::{Batch, FieldLanes, L, MAX_N};
    use super::*;
    use crate::metric::Metric;
    use rand::{Rng, RngExt, SeedableRng};
    use rand_pcg::Pcg64;

    fn lanes(rng: &mut impl Rng) -> L {
        std::array::from_fn(|_| rng.random_range(-1.0..1.0))
    }

    fn vecs(rng: &mut impl Rng) -> [L; MAX_N] {
        std::array::from_fn(|_| lanes(rng))
    }

    /// Lanes of random values throughout (padding lanes included).
    fn random_lanes(rng: &mut impl Rng) -> Box<FieldLanes> {
        let mut st = Box::new(FieldLanes::ZERO);
        st.next_alpha = vecs(rng);
        (st.c, st.x0, st.m, st.d, st.alpha) =
            (vecs(rng), vecs(rng), vecs(rng), vecs(rng), vecs(rng));
        (st.lambda, st.w_sum, st.n_data) = (lanes(rng), lanes(rng), lanes(rng));
        (st.beta0, st.sum_e2, st.sum_e_cv2) = (lanes(rng), lanes(rng), lanes(rng));
        (st.next_sum_e2, st.next_sum_e_cv2) = (lanes(rng), lanes(rng));
        for pl in &mut st.proj {
            (pl.u, pl.sz, pl.p) = (vecs(rng), vecs(rng), vecs(rng));
            (pl.u_norm, pl.ss, pl.sr, pl.beta) = (lanes(rng), lanes(rng), lanes(rng), lanes(rng));
            (pl.sse, pl.w_sum, pl.n_data) = (lanes(rng), lanes(rng), lanes(rng));
            (pl.stat_w, pl.e, pl.h, pl.r) = (lanes(rng), lanes(rng), lanes(rng), lanes(rng));
            let n = &mut pl.next;
            (n.stat_w, n.e, n.h, n.r) = (lanes(rng), lanes(rng), lanes(rng), lanes(rng));
        }
        st
    }

    /// A field with `n` inputs and `r` projections of random values throughout.
    fn random_field(rng: &mut impl Rng, n: usize, r: usize) -> Field {
        let mut v =
            |k: usize| -> Vec<f64> { (0..k).map(|_| rng.random_range(-1.0..1.0)).collect() };
        let mut f =
            Field::new(&v(n), Metric::diagonal(&vec![1.0; n]).unwrap(), r, 1.0, false, 1.0, 1.0);
        (f.alpha, f.x0) = (v(n), v(n));
        let (m, d) = f.metric.diagonal_mut();
        m.copy_from_slice(&v(n));
        d.copy_from_slice(&v(n));
        let s = v(6);
        (f.lambda, f.w_sum, f.n_data, f.beta0, f.sum_e2, f.sum_e_cv2) =
            (s[0], s[1], s[2], s[3], s[4], s[5]);
        for pj in &mut f.proj {
            (pj.u, pj.sz, pj.p, pj.t, pj.c) = (v(n), v(n), v(n), v(n), v(n));
            let s = v(11);
            (pj.u_norm, pj.ss, pj.sr, pj.beta, pj.sse, pj.w_sum) =
                (s[0], s[1], s[2], s[3], s[4], s[5]);
            (pj.n_data, pj.stat_w, pj.e, pj.h, pj.r) = (s[6], s[7], s[8], s[9], s[10]);
        }
        f.trustworthy = rng.random();
        f
    }

    /// Lane `l`'s values that the update reads, as bits.
    fn read_bits<const N: usize, const R: usize>(st: &FieldLanes, l: usize) -> Vec<u64> {
        let mut out = Vec::new();
        for a in [&st.c, &st.x0, &st.m, &st.d, &st.alpha] {
            out.extend(a[..N].iter().map(|v| v[l].to_bits()));
        }
        for v in [st.lambda, st.w_sum, st.n_data, st.beta0, st.sum_e2, st.sum_e_cv2] {
            out.push(v[l].to_bits());
        }
        for pl in &st.proj[..R] {
            for a in [&pl.u, &pl.sz] {
                out.extend(a[..N].iter().map(|v| v[l].to_bits()));
            }
            for v in [pl.ss, pl.sr, pl.sse, pl.w_sum, pl.n_data, pl.stat_w, pl.e, pl.h, pl.r] {
                out.push(v[l].to_bits());
            }
        }
        out
    }

    /// Gathers and scatters `len` of six random fields with the tiles and value by value
    /// (`FieldLanes::load`, `store`), and compares the lanes and the fields bit for bit
    /// (the fields by their shortest round-trip decimals).
    fn check<const N: usize, const R: usize>(rng: &mut Pcg64, len: usize) {
        let fields: Vec<Field> = (0..6).map(|_| random_field(rng, N, R)).collect();
        let mut order: Vec<usize> = (0..6).collect();
        for i in 0..len {
            order.swap(i, rng.random_range(i..6));
        }
        let mut b = Batch::default();
        for &k in &order[..len] {
            b.push(k, 0.5, 0.5, R);
        }
        let case = format!("n {N} r {R} len {len}");

        let seed = rng.random();
        let (mut tiled, mut scalar) = (
            random_lanes(&mut Pcg64::seed_from_u64(seed)),
            random_lanes(&mut Pcg64::seed_from_u64(seed)),
        );
        let mut copy = fields.clone();
        let at = Addr::<N, R>::of(&mut copy, &b);
        // SAFETY: the caller checked AVX.
        unsafe { at.gather(&mut tiled) };
        for l in 0..len {
            scalar.load::<N, R>(l, &fields[b.k[l]]);
        }
        for l in 0..BATCH {
            // Padding lanes hold lane 0's field.
            let want = read_bits::<N, R>(&scalar, if l < len { l } else { 0 });
            assert_eq!(read_bits::<N, R>(&tiled, l), want, "gather {case} lane {l}");
        }

        let seed = rng.random();
        let st = random_lanes(&mut Pcg64::seed_from_u64(seed));
        let (mut tiled, mut scalar) = (fields.clone(), fields.clone());
        let mut at = Addr::<N, R>::of(&mut tiled, &b);
        // SAFETY: as above.
        unsafe { at.scatter(&st, len) };
        for l in 0..len {
            st.store::<N, R>(l, &mut scalar[b.k[l]]);
        }
        let json = |f: &[Field]| serde_json::to_string(f).unwrap();
        assert_eq!(json(&tiled), json(&scalar), "scatter {case}");
        assert_ne!(json(&tiled), json(&fields), "scatter {case} changed nothing");
    }

    #[test]
    fn tiles_move_the_value_by_value_bits() {
        if !std::arch::is_x86_feature_detected!("avx") {
            eprintln!("no AVX: the tiles do not run on this CPU");
            return;
        }
        let mut rng = Pcg64::seed_from_u64(5);
        for _ in 0..20 {
            for len in 1..=BATCH {
                check::<1, 1>(&mut rng, len);
                check::<2, 1>(&mut rng, len);
                check::<2, 2>(&mut rng, len);
                check::<3, 1>(&mut rng, len);
                check::<3, 2>(&mut rng, len);
                check::<3, 3>(&mut rng, len);
                check::<4, 1>(&mut rng, len);
                check::<4, 2>(&mut rng, len);
                check::<4, 3>(&mut rng, len);
                check::<4, 4>(&mut rng, len);
            }
        }
    }
}
