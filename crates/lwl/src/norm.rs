//! Input and output normalisation: learners divide inputs by `norm_in` and outputs by
//! `norm_out` before learning, and multiply predictions back.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Per-dimension divisors for inputs and outputs (all finite and positive).
///
/// ```
/// use lwl::Normalization;
/// let n = Normalization::new(vec![2.0, 4.0], vec![10.0]).unwrap();
/// let mut xs = [0.0; 2];
/// n.input(&[1.0, 1.0], &mut xs);
/// assert_eq!(xs, [0.5, 0.25]);
/// assert_eq!(n.output_back(0, 0.5), 5.0);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    norm_in: Vec<f64>,
    norm_out: Vec<f64>,
}

impl Normalization {
    /// Divisors for inputs and outputs; each must be finite and positive.
    pub fn new(norm_in: Vec<f64>, norm_out: Vec<f64>) -> Result<Self> {
        check_divisors("norm_in", &norm_in)?;
        check_divisors("norm_out", &norm_out)?;
        Ok(Normalization { norm_in, norm_out })
    }

    /// No scaling.
    pub fn identity(n_in: usize, n_out: usize) -> Self {
        Normalization { norm_in: vec![1.0; n_in], norm_out: vec![1.0; n_out] }
    }

    /// Divisors equal to the standard deviations of row-major data (a constant column gets 1).
    pub fn from_std(x: &[f64], n_in: usize, y: &[f64], n_out: usize) -> Self {
        Normalization { norm_in: column_std(x, n_in), norm_out: column_std(y, n_out) }
    }

    /// Input divisors.
    pub fn norm_in(&self) -> &[f64] {
        &self.norm_in
    }

    /// Output divisors.
    pub fn norm_out(&self) -> &[f64] {
        &self.norm_out
    }

    /// `out = x / norm_in`.
    #[inline]
    pub fn input(&self, x: &[f64], out: &mut [f64]) {
        for ((o, a), s) in out.iter_mut().zip(x).zip(&self.norm_in) {
            *o = a / s;
        }
    }

    /// Normalised output `y_j / norm_out_j`.
    #[inline]
    pub fn output(&self, j: usize, y: f64) -> f64 {
        y / self.norm_out[j]
    }

    /// Back from normalised output space: `y_j · norm_out_j`.
    #[inline]
    pub fn output_back(&self, j: usize, y: f64) -> f64 {
        y * self.norm_out[j]
    }
}

/// Population standard deviation of each column of row-major data; 1 where it is zero or
/// the data are empty.
pub fn column_std(data: &[f64], cols: usize) -> Vec<f64> {
    let rows = data.len().checked_div(cols).unwrap_or(0);
    (0..cols)
        .map(|j| {
            if rows == 0 {
                return 1.0;
            }
            let mean = (0..rows).map(|i| data[i * cols + j]).sum::<f64>() / rows as f64;
            let var =
                (0..rows).map(|i| (data[i * cols + j] - mean).powi(2)).sum::<f64>() / rows as f64;
            let s = var.sqrt();
            if s > 0.0 && s.is_finite() { s } else { 1.0 }
        })
        .collect()
}

fn check_divisors(name: &str, v: &[f64]) -> Result<()> {
    match v.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
        Some(s) => Err(Error::invalid_param(name, s, "every entry must be finite and > 0")),
        None => Ok(()),
    }
}
