//! The sample store of the memory-based learners (LWR, LWPLS): every sample is kept, and
//! a query finds the samples whose kernel weight exceeds a cutoff.
//!
//! A stored row is `[x; y]`. A query names which stored columns it reads as inputs and
//! which it predicts ([`Columns`]), so one memory serves a forward model `x → y` and an
//! inverse model (e.g. `(x₁, y) → x₂`) alike.
//!
//! Distances are measured under a diagonal metric: with per-column scales `s_j`, the
//! *base distance* of stored row `r` from query `q` is
//! `q₀ = Σ_j ((r_{c_j} − q_j)·s_j)²` over the input columns `c_j`; a learner with
//! `D = h·diag(s²)` has `(x−q)ᵀD(x−q) = h·q₀`. Neighbour search returns every row with
//! `q₀ < radius₀`, computed by the one function [`Memory::base_distance`], so the brute
//! force scan and the spatial index ([`crate::index::SpatialIndex`]) return exactly the
//! same rows in the same (storage) order.

use crate::error::{Error, Result, check_vector};

/// A growable store of samples `(x, y)`.
///
/// ```
/// use lwl::memory::Memory;
/// let mut m = Memory::new(2, 1);
/// m.add(&[0.0, 1.0], &[3.0]).unwrap();
/// m.add_batch(&[1.0, 1.0, 2.0, 0.0], &[4.0, 5.0]).unwrap();
/// assert_eq!(m.len(), 3);
/// assert_eq!(m.row(2), &[2.0, 0.0, 5.0]);
/// assert!(m.add(&[f64::NAN, 0.0], &[1.0]).is_err());
/// assert_eq!(m.len(), 3);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Memory {
    n_in: usize,
    n_out: usize,
    rows: Vec<f64>,
    // Running mean and sum of squared deviations per column (Welford), so scales and the
    // fallback output mean are O(1) at any time.
    mean: Vec<f64>,
    m2: Vec<f64>,
}

/// One neighbour of a query: storage index and base distance `q₀`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Row index in the memory.
    pub index: usize,
    /// Base distance `q₀` (multiply by `h` for the kernel's `q`).
    pub q0: f64,
}

/// Which stored columns a query reads (`inputs`) and which it predicts (`outputs`).
///
/// ```
/// use lwl::memory::Columns;
/// // Memory rows [x1, x2, y]: forward x → y and inverse (x1, y) → x2.
/// let fwd = Columns::forward(2, 1);
/// assert_eq!((fwd.inputs(), fwd.outputs()), (&[0, 1][..], &[2][..]));
/// let inv = Columns::new(vec![0, 2], vec![1], 3).unwrap();
/// assert!(Columns::new(vec![0, 1], vec![1], 3).is_err());
/// # let _ = inv;
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Columns {
    inputs: Vec<usize>,
    outputs: Vec<usize>,
}

impl Columns {
    /// Inputs `0..n_in`, outputs `n_in..n_in+n_out`: the forward model.
    pub fn forward(n_in: usize, n_out: usize) -> Columns {
        Columns { inputs: (0..n_in).collect(), outputs: (n_in..n_in + n_out).collect() }
    }

    /// Any selection of distinct columns of a memory with `n_cols` columns; inputs and
    /// outputs must not overlap and neither may be empty.
    pub fn new(inputs: Vec<usize>, outputs: Vec<usize>, n_cols: usize) -> Result<Columns> {
        let all: Vec<usize> = inputs.iter().chain(&outputs).copied().collect();
        let text = || format!("inputs {inputs:?}, outputs {outputs:?}");
        if inputs.is_empty() || outputs.is_empty() {
            return Err(Error::invalid_param(
                "columns",
                text(),
                "need at least one input and output",
            ));
        }
        if let Some(c) = all.iter().find(|&&c| c >= n_cols) {
            return Err(Error::invalid_param(
                "columns",
                text(),
                format!("column {c} does not exist (memory has {n_cols})"),
            ));
        }
        let mut sorted = all.clone();
        sorted.sort_unstable();
        sorted.dedup();
        if sorted.len() != all.len() {
            return Err(Error::invalid_param("columns", text(), "columns must be distinct"));
        }
        Ok(Columns { inputs, outputs })
    }

    /// The input columns.
    pub fn inputs(&self) -> &[usize] {
        &self.inputs
    }

    /// The output columns.
    pub fn outputs(&self) -> &[usize] {
        &self.outputs
    }
}

impl Memory {
    /// An empty memory for samples with `n_in` inputs and `n_out` outputs.
    pub fn new(n_in: usize, n_out: usize) -> Memory {
        let c = n_in + n_out;
        Memory { n_in, n_out, rows: Vec::new(), mean: vec![0.0; c], m2: vec![0.0; c] }
    }

    /// Input dimension of [`Memory::add`].
    pub fn n_in(&self) -> usize {
        self.n_in
    }

    /// Output dimension of [`Memory::add`].
    pub fn n_out(&self) -> usize {
        self.n_out
    }

    /// Columns per stored row (`n_in + n_out`).
    pub fn n_cols(&self) -> usize {
        self.n_in + self.n_out
    }

    /// Number of stored samples.
    pub fn len(&self) -> usize {
        self.rows.len() / self.n_cols().max(1)
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Stored row `i` (`[x; y]`).
    #[inline]
    pub fn row(&self, i: usize) -> &[f64] {
        let c = self.n_cols();
        &self.rows[i * c..(i + 1) * c]
    }

    /// All rows, row-major.
    pub fn rows(&self) -> &[f64] {
        &self.rows
    }

    /// Stores one sample. On error nothing is stored.
    pub fn add(&mut self, x: &[f64], y: &[f64]) -> Result<()> {
        check_vector("x", x, self.n_in)?;
        check_vector("y", y, self.n_out)?;
        self.push_unchecked(x, y);
        Ok(())
    }

    /// Stores many samples (row-major `xs` with `n_in` columns, `ys` with `n_out`). Every
    /// value is checked first; on error nothing is stored.
    pub fn add_batch(&mut self, xs: &[f64], ys: &[f64]) -> Result<()> {
        let n = if self.n_in > 0 { xs.len() / self.n_in } else { ys.len() / self.n_out.max(1) };
        if xs.len() != n * self.n_in {
            return Err(Error::DimensionMismatch {
                what: "xs",
                expected: n * self.n_in,
                got: xs.len(),
            });
        }
        check_vector("ys", ys, n * self.n_out)?;
        crate::error::check_finite("xs", xs)?;
        for i in 0..n {
            self.push_unchecked(
                &xs[i * self.n_in..(i + 1) * self.n_in],
                &ys[i * self.n_out..(i + 1) * self.n_out],
            );
        }
        Ok(())
    }

    /// A memory holding `rows` (row-major `[x; y]`), as a loaded file gives them. The
    /// running statistics are recomputed by replaying the rows in storage order, which
    /// gives bit for bit what storing them one by one gave. Errors on a ragged or
    /// non-finite array.
    pub(crate) fn from_rows(n_in: usize, n_out: usize, rows: Vec<f64>) -> Result<Memory> {
        let mut m = Memory::new(n_in, n_out);
        let c = m.n_cols();
        if c == 0 || !rows.len().is_multiple_of(c) {
            return Err(Error::Format {
                reason: format!("{} stored values are not rows of {c} columns", rows.len()),
            });
        }
        if let Some(i) = rows.iter().position(|v| !v.is_finite()) {
            return Err(Error::Format {
                reason: format!("stored sample {}, column {} is not finite", i / c, i % c),
            });
        }
        m.rows = rows;
        for r in 0..m.len() {
            let n = (r + 1) as f64;
            for j in 0..c {
                let v = m.rows[r * c + j];
                let d = v - m.mean[j];
                m.mean[j] += d / n;
                m.m2[j] += d * (v - m.mean[j]);
            }
        }
        Ok(m)
    }

    fn push_unchecked(&mut self, x: &[f64], y: &[f64]) {
        self.rows.extend_from_slice(x);
        self.rows.extend_from_slice(y);
        let n = self.len() as f64;
        for (j, &v) in x.iter().chain(y).enumerate() {
            let d = v - self.mean[j];
            self.mean[j] += d / n;
            self.m2[j] += d * (v - self.mean[j]);
        }
    }

    /// Mean of stored column `c` (0 when empty).
    pub fn column_mean(&self, c: usize) -> f64 {
        self.mean[c]
    }

    /// Population standard deviation of stored column `c` (1 when it is zero or the
    /// memory is empty, so it can always divide).
    pub fn column_std(&self, c: usize) -> f64 {
        let n = self.len();
        if n == 0 {
            return 1.0;
        }
        let s = (self.m2[c].max(0.0) / n as f64).sqrt();
        if s > 0.0 && s.is_finite() { s } else { 1.0 }
    }

    /// Base distance `q₀ = Σ_j ((row_i[c_j] − query_j)·scale_j)²`: the single definition
    /// every neighbour search uses.
    #[inline]
    pub fn base_distance(&self, i: usize, inputs: &[usize], scale: &[f64], query: &[f64]) -> f64 {
        let row = self.row(i);
        let mut q0 = 0.0;
        for ((&c, &s), &q) in inputs.iter().zip(scale).zip(query) {
            let d = (row[c] - q) * s;
            q0 += d * d;
        }
        q0
    }

    /// Brute force: appends every row in `range` with `q₀ < radius0` to `out`, in storage
    /// order.
    pub fn scan(
        &self,
        range: std::ops::Range<usize>,
        inputs: &[usize],
        scale: &[f64],
        query: &[f64],
        radius0: f64,
        out: &mut Vec<Neighbour>,
    ) {
        let c = self.n_cols();
        let start = range.start;
        let rows = &self.rows[range.start * c..range.end * c];
        let n = inputs.len();
        // The forward columns 0..n are contiguous: a gather-free loop the compiler can
        // unroll. Same arithmetic in the same order as `base_distance`.
        if inputs.iter().enumerate().all(|(j, &col)| col == j) {
            for (k, row) in rows.chunks_exact(c).enumerate() {
                let mut q0 = 0.0;
                for ((&x, &s), &q) in row[..n].iter().zip(scale).zip(query) {
                    let d = (x - q) * s;
                    q0 += d * d;
                }
                if q0 < radius0 {
                    out.push(Neighbour { index: start + k, q0 });
                }
            }
            return;
        }
        for i in range {
            let q0 = self.base_distance(i, inputs, scale, query);
            if q0 < radius0 {
                out.push(Neighbour { index: i, q0 });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn running_statistics_match_two_pass() {
        let mut m = Memory::new(1, 1);
        let xs = [1.0, 4.0, -2.0, 7.5, 3.25];
        for &x in &xs {
            m.add(&[x], &[2.0 * x]).unwrap();
        }
        let mean = xs.iter().sum::<f64>() / 5.0;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 5.0).sqrt();
        assert!((m.column_mean(0) - mean).abs() < 1e-14);
        assert!((m.column_std(0) - sd).abs() < 1e-14);
        assert!((m.column_std(1) - 2.0 * sd).abs() < 1e-13);
    }

    #[test]
    fn bad_batch_stores_nothing() {
        let mut m = Memory::new(2, 1);
        m.add(&[0.0, 0.0], &[0.0]).unwrap();
        let before = m.clone();
        assert!(matches!(
            m.add_batch(&[1.0, 2.0, 3.0, f64::INFINITY], &[1.0, 2.0]),
            Err(Error::NonFinite { .. })
        ));
        assert!(matches!(
            m.add_batch(&[1.0, 2.0, 3.0], &[1.0, 2.0]),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(matches!(m.add(&[1.0], &[1.0]), Err(Error::DimensionMismatch { .. })));
        assert_eq!(m, before);
    }
}
