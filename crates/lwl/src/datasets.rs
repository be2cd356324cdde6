//! Seeded benchmark data sets: the 'cross' function of the papers in 2-D, 10-D (rotated)
//! and 20-D (rotated plus 10 irrelevant noise inputs), exactly as `data/cross.md` specifies.

use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal, StandardNormal};
use rand_pcg::Pcg64;

/// Row-major samples: `x` has `n_in` columns, `y` has `n_out` columns.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Dataset {
    /// Input dimension.
    pub n_in: usize,
    /// Output dimension.
    pub n_out: usize,
    /// Inputs, row-major.
    pub x: Vec<f64>,
    /// Targets, row-major.
    pub y: Vec<f64>,
}

impl Dataset {
    /// An empty data set of the given shape.
    pub fn new(n_in: usize, n_out: usize) -> Self {
        Dataset { n_in, n_out, x: Vec::new(), y: Vec::new() }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.y.len().checked_div(self.n_out).unwrap_or(0)
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Input row `i`.
    pub fn xi(&self, i: usize) -> &[f64] {
        &self.x[i * self.n_in..(i + 1) * self.n_in]
    }

    /// Target row `i`.
    pub fn yi(&self, i: usize) -> &[f64] {
        &self.y[i * self.n_out..(i + 1) * self.n_out]
    }

    /// Appends one sample.
    pub fn push(&mut self, x: &[f64], y: &[f64]) {
        self.x.extend_from_slice(x);
        self.y.extend_from_slice(y);
    }

    /// A copy with `k` extra inputs of independent `N(0, sd²)` noise appended to each row.
    pub fn with_noise_inputs(&self, k: usize, sd: f64, rng: &mut Pcg64) -> Dataset {
        let mut out = Dataset::new(self.n_in + k, self.n_out);
        out.x.reserve(self.len() * (self.n_in + k));
        for i in 0..self.len() {
            out.x.extend_from_slice(self.xi(i));
            for _ in 0..k {
                let e: f64 = rng.sample(StandardNormal);
                out.x.push(sd * e);
            }
        }
        out.y = self.y.clone();
        out
    }
}

/// The generator of the irrelevant `N(0, 0.05²)` inputs that `lwl eval --irrelevant K`
/// appends for seed `seed` (to the test set first, then to the training set).
pub fn irrelevant_input_rng(seed: u64) -> Pcg64 {
    Pcg64::seed_from_u64(seed ^ 0x1E1E_0000)
}

/// A cross benchmark instance with `irrelevant` extra noise inputs: the one source of the
/// data `lwl eval --dataset` learns from, `lwl dataset` writes and the Python
/// `lwl.cross_data` returns. Draw the test set before the fixed training set, as they do
/// (both consume the irrelevant-input stream).
///
/// ```
/// use lwl::datasets::{CrossData, CrossDim};
/// let mut d = CrossData::new(CrossDim::D2, 1, 3);
/// let test = d.test();
/// let train = d.fixed(500);
/// assert_eq!((train.n_in, test.len(), train.len()), (5, 1681, 500));
/// ```
#[derive(Debug, Clone)]
pub struct CrossData {
    bench: CrossBenchmark,
    irrelevant: usize,
    noise_rng: Pcg64,
}

impl CrossData {
    /// The instance of the benchmark named `name` (`cross2d`, `cross10d`, `cross20d`);
    /// [`Error::UnknownDataset`](crate::Error::UnknownDataset) for any other name.
    pub fn named(name: &str, seed: u64, irrelevant: usize) -> crate::Result<CrossData> {
        let dim = CrossDim::parse(name).ok_or_else(|| crate::Error::UnknownDataset(name.into()))?;
        Ok(CrossData::new(dim, seed, irrelevant))
    }

    /// The instance of `dim` for `seed`.
    pub fn new(dim: CrossDim, seed: u64, irrelevant: usize) -> CrossData {
        CrossData {
            bench: CrossBenchmark::new(dim, seed),
            irrelevant,
            noise_rng: irrelevant_input_rng(seed),
        }
    }

    /// The benchmark, for drawing a stream of fresh training points after the test set.
    pub fn into_bench(self) -> CrossBenchmark {
        self.bench
    }

    /// The test set (the noiseless grid) with the irrelevant inputs appended.
    pub fn test(&mut self) -> Dataset {
        self.bench.test().with_noise_inputs(
            self.irrelevant,
            CROSS_IRRELEVANT_SD,
            &mut self.noise_rng,
        )
    }

    /// A fixed training set of `points` samples with the irrelevant inputs appended.
    pub fn fixed(&mut self, points: usize) -> Dataset {
        self.bench.training(points).with_noise_inputs(
            self.irrelevant,
            CROSS_IRRELEVANT_SD,
            &mut self.noise_rng,
        )
    }
}

/// The cross function `max(exp(-10 x1²), exp(-50 x2²), 1.25 exp(-5 (x1² + x2²)))`.
///
/// ```
/// assert_eq!(lwl::datasets::cross(0.0, 0.0), 1.25);
/// ```
pub fn cross(x1: f64, x2: f64) -> f64 {
    let a = (-10.0 * x1 * x1).exp();
    let b = (-50.0 * x2 * x2).exp();
    let c = 1.25 * (-5.0 * (x1 * x1 + x2 * x2)).exp();
    a.max(b).max(c)
}

/// Which variant of the cross benchmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CrossDim {
    /// `(x1, x2)`.
    D2,
    /// `R [x1, x2, 0 × 8]` with one random rotation `R`.
    D10,
    /// The 10-D inputs followed by 10 fresh `N(0, 0.05²)` noise inputs.
    D20,
}

impl CrossDim {
    /// Input dimension of the variant.
    pub fn n_in(self) -> usize {
        match self {
            CrossDim::D2 => 2,
            CrossDim::D10 => 10,
            CrossDim::D20 => 20,
        }
    }

    /// Parses `cross2d`, `cross10d` or `cross20d`.
    pub fn parse(name: &str) -> Option<CrossDim> {
        match name {
            "cross2d" => Some(CrossDim::D2),
            "cross10d" => Some(CrossDim::D10),
            "cross20d" => Some(CrossDim::D20),
            _ => None,
        }
    }
}

/// One instance of the cross benchmark: its rotation (10-D, 20-D) and its random streams.
/// The same seed gives the same rotation, training points and test noise.
///
/// ```
/// use lwl::datasets::{CrossBenchmark, CrossDim};
/// let mut b = CrossBenchmark::new(CrossDim::D2, 1);
/// let train = b.training(500);
/// let test = b.test();
/// assert_eq!((train.len(), test.len()), (500, 1681));
/// ```
#[derive(Debug, Clone)]
pub struct CrossBenchmark {
    dim: CrossDim,
    rotation: Vec<f64>,
    train_rng: Pcg64,
    irrelevant_rng: Pcg64,
    test_rng: Pcg64,
}

/// Standard deviation of the training-target noise (variance 0.01).
pub const CROSS_NOISE_SD: f64 = 0.1;
/// Standard deviation of the irrelevant inputs of cross 20-D.
pub const CROSS_IRRELEVANT_SD: f64 = 0.05;

impl CrossBenchmark {
    /// A new instance from `seed`. Separate streams are derived for the rotation, the
    /// training data, the irrelevant training inputs and the test inputs, so the 2-D, 10-D
    /// and 20-D variants of one seed share the same `(x1, x2, y)` training sequence.
    pub fn new(dim: CrossDim, seed: u64) -> Self {
        let mut rot_rng = Pcg64::seed_from_u64(seed ^ 0x5157_0000_0000_0001);
        let rotation = match dim {
            CrossDim::D2 => Vec::new(),
            _ => random_rotation(10, &mut rot_rng),
        };
        CrossBenchmark {
            dim,
            rotation,
            train_rng: Pcg64::seed_from_u64(seed ^ 0x5157_0000_0000_0002),
            irrelevant_rng: Pcg64::seed_from_u64(seed ^ 0x5157_0000_0000_0004),
            test_rng: Pcg64::seed_from_u64(seed ^ 0x5157_0000_0000_0003),
        }
    }

    /// The variant.
    pub fn dim(&self) -> CrossDim {
        self.dim
    }

    /// The 10×10 rotation (row-major; empty for 2-D).
    pub fn rotation(&self) -> &[f64] {
        &self.rotation
    }

    /// `n` fresh training points: `x ~ U([-1,1]²)` mapped to the variant, `y = f + N(0, 0.01)`.
    pub fn training(&mut self, n: usize) -> Dataset {
        let mut out = Dataset::new(self.dim.n_in(), 1);
        let noise = Normal::new(0.0, CROSS_NOISE_SD).expect("valid normal");
        let mut row = vec![0.0; self.dim.n_in()];
        for _ in 0..n {
            let x1 = self.train_rng.random_range(-1.0..=1.0);
            let x2 = self.train_rng.random_range(-1.0..=1.0);
            let y = cross(x1, x2) + noise.sample(&mut self.train_rng);
            Self::embed(self.dim, &self.rotation, x1, x2, &mut self.irrelevant_rng, &mut row);
            out.push(&row, &[y]);
        }
        out
    }

    /// The noiseless 41×41 grid on `[-1, 1]²`, mapped to the variant; for 20-D the last 10
    /// inputs are fresh noise draws (the noisy-test variant of the specification).
    pub fn test(&mut self) -> Dataset {
        let mut out = Dataset::new(self.dim.n_in(), 1);
        let mut row = vec![0.0; self.dim.n_in()];
        for i in 0..41 {
            for j in 0..41 {
                let x1 = -1.0 + 0.05 * i as f64;
                let x2 = -1.0 + 0.05 * j as f64;
                Self::embed(self.dim, &self.rotation, x1, x2, &mut self.test_rng, &mut row);
                out.push(&row, &[cross(x1, x2)]);
            }
        }
        out
    }

    fn embed(dim: CrossDim, rot: &[f64], x1: f64, x2: f64, rng: &mut Pcg64, row: &mut [f64]) {
        match dim {
            CrossDim::D2 => {
                row[0] = x1;
                row[1] = x2;
            }
            CrossDim::D10 | CrossDim::D20 => {
                // R z with z = [x1, x2, 0, ...]: only the first two columns of R matter.
                for i in 0..10 {
                    row[i] = rot[i * 10] * x1 + rot[i * 10 + 1] * x2;
                }
                if dim == CrossDim::D20 {
                    for v in &mut row[10..20] {
                        let e: f64 = rng.sample(StandardNormal);
                        *v = CROSS_IRRELEVANT_SD * e;
                    }
                }
            }
        }
    }
}

/// A random `n×n` rotation (row-major) drawn as `data/cross.md` specifies: `G = QU` for
/// Gaussian `G`, `R = Q diag(sign(diag U))`, first column negated if `det R < 0`.
///
/// The QR factor with a positive diagonal of `U` is unique, so `Q diag(sign(diag U))` is
/// exactly what Gram-Schmidt orthogonalisation of the columns of `G` yields; it is computed
/// that way (modified Gram-Schmidt, re-orthogonalised once for accuracy).
pub fn random_rotation(n: usize, rng: &mut Pcg64) -> Vec<f64> {
    let mut g: Vec<f64> = (0..n * n).map(|_| rng.sample(StandardNormal)).collect();
    // Column j of G is g[i*n + j].
    for j in 0..n {
        for _pass in 0..2 {
            for k in 0..j {
                let dot: f64 = (0..n).map(|i| g[i * n + j] * g[i * n + k]).sum();
                for i in 0..n {
                    g[i * n + j] -= dot * g[i * n + k];
                }
            }
        }
        let norm = (0..n).map(|i| g[i * n + j].powi(2)).sum::<f64>().sqrt();
        for i in 0..n {
            g[i * n + j] /= norm;
        }
    }
    if determinant(&g, n) < 0.0 {
        for i in 0..n {
            g[i * n] = -g[i * n];
        }
    }
    g
}

/// Determinant by Gaussian elimination with partial pivoting.
pub fn determinant(a: &[f64], n: usize) -> f64 {
    let mut m = a.to_vec();
    let mut det = 1.0;
    for c in 0..n {
        let p =
            (c..n).max_by(|&i, &j| m[i * n + c].abs().total_cmp(&m[j * n + c].abs())).unwrap_or(c);
        if m[p * n + c] == 0.0 {
            return 0.0;
        }
        if p != c {
            for k in 0..n {
                m.swap(p * n + k, c * n + k);
            }
            det = -det;
        }
        det *= m[c * n + c];
        for r in c + 1..n {
            let f = m[r * n + c] / m[c * n + c];
            for k in c..n {
                m[r * n + k] -= f * m[c * n + k];
            }
        }
    }
    det
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_statistics_match_the_specification() {
        let test = CrossBenchmark::new(CrossDim::D2, 0).test();
        let n = test.len() as f64;
        let mean = test.y.iter().sum::<f64>() / n;
        let var = test.y.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        assert!((mean - 0.380580).abs() < 5e-6, "{mean}");
        assert!((var - 0.142092).abs() < 5e-6, "{var}");
    }

    #[test]
    fn rotation_is_orthonormal_with_positive_determinant() {
        let mut rng = Pcg64::seed_from_u64(3);
        let r = random_rotation(10, &mut rng);
        for a in 0..10 {
            for b in 0..10 {
                let dot: f64 = (0..10).map(|i| r[i * 10 + a] * r[i * 10 + b]).sum();
                assert!((dot - if a == b { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        assert!((determinant(&r, 10) - 1.0).abs() < 1e-10);
    }

    #[test]
    fn rotated_inputs_keep_the_plane_norm() {
        let mut b = CrossBenchmark::new(CrossDim::D20, 7);
        let d = b.training(50);
        let d2 = CrossBenchmark::new(CrossDim::D2, 7).training(50);
        for i in 0..50 {
            let n10: f64 = d.xi(i)[..10].iter().map(|v| v * v).sum();
            let n2: f64 = d2.xi(i).iter().map(|v| v * v).sum();
            assert!((n10 - n2).abs() < 1e-12);
            assert_eq!(d.yi(i), d2.yi(i));
        }
    }

    #[test]
    fn same_seed_same_data() {
        let a = CrossBenchmark::new(CrossDim::D10, 5).training(10);
        let b = CrossBenchmark::new(CrossDim::D10, 5).training(10);
        assert_eq!(a, b);
    }
}
