//! Evaluation metrics.

/// Normalised mean squared error per output: test MSE divided by the population variance
/// of the test targets. `pred` and `target` are row-major with `n_out` columns. An output
/// whose targets are constant gets its plain MSE.
///
/// ```
/// let t = [0.0, 1.0, 2.0, 3.0];
/// let nmse = lwl::metrics::nmse(&t, &t, 1);
/// assert_eq!(nmse, vec![0.0]);
/// let mean = [1.5; 4];
/// assert!((lwl::metrics::nmse(&mean, &t, 1)[0] - 1.0).abs() < 1e-12);
/// ```
pub fn nmse(pred: &[f64], target: &[f64], n_out: usize) -> Vec<f64> {
    assert_eq!(pred.len(), target.len(), "nmse: prediction and target lengths differ");
    let rows = target.len() / n_out.max(1);
    (0..n_out)
        .map(|j| {
            let mean = (0..rows).map(|i| target[i * n_out + j]).sum::<f64>() / rows as f64;
            let var = (0..rows).map(|i| (target[i * n_out + j] - mean).powi(2)).sum::<f64>()
                / rows as f64;
            let mse = (0..rows)
                .map(|i| (pred[i * n_out + j] - target[i * n_out + j]).powi(2))
                .sum::<f64>()
                / rows as f64;
            if var > 0.0 { mse / var } else { mse }
        })
        .collect()
}

/// Arithmetic mean (0 for an empty slice).
pub fn mean(v: &[f64]) -> f64 {
    if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 }
}

/// Median (the upper one of an even count; NaN for an empty slice), NaNs ordered last.
pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s.get(s.len() / 2).copied().unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::median;

    #[test]
    fn median_is_the_middle_of_the_sorted_values() {
        // By counting: the median has at most half the values below it and above it.
        let v = [3.0, -1.0, 7.5, 2.0, 2.0, 10.0, 0.5];
        let m = median(&v);
        assert_eq!(m, 2.0);
        assert!(v.iter().filter(|&&x| x < m).count() <= v.len() / 2);
        assert!(v.iter().filter(|&&x| x > m).count() <= v.len() / 2);
        assert_eq!(median(&[4.0, 1.0]), 4.0);
        assert!(median(&[]).is_nan());
    }
}
