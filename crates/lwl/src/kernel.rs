//! Weighting kernels: activation of a receptive field as a function of the squared
//! Mahalanobis distance `q = (x - c)ᵀ D (x - c)`.

use serde::{Deserialize, Serialize};

/// The shape of a receptive field's activation.
///
/// * `Gaussian`: `w = exp(-q / 2)` (eq. 1 of the papers), never exactly zero.
/// * `BiSquare`: `w = (1 - q / 4)²` for `q < 4`, else exactly `0`: the field has compact
///   support and is cut off at Mahalanobis distance 2 (`q = 4`).
///
/// ```
/// use lwl::Kernel;
/// assert_eq!(Kernel::Gaussian.weight(0.0), 1.0);
/// assert!((Kernel::Gaussian.weight(2.0) - (-1.0f64).exp()).abs() < 1e-15);
/// assert_eq!(Kernel::BiSquare.weight(4.0), 0.0);
/// assert_eq!(Kernel::BiSquare.weight(2.0), 0.25);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kernel {
    /// `exp(-q/2)`.
    #[default]
    Gaussian,
    /// `(1 - q/4)²` inside `q < 4`, zero outside.
    BiSquare,
}

impl Kernel {
    /// Activation for squared distance `q ≥ 0`.
    #[inline]
    pub fn weight(self, q: f64) -> f64 {
        match self {
            // `f64::exp`'s bits, without the C library's `errno` wrapper.
            Kernel::Gaussian => crate::libm_exp::exp(-0.5 * q),
            Kernel::BiSquare => {
                let t = 1.0 - 0.25 * q;
                if t > 0.0 { t * t } else { 0.0 }
            }
        }
    }

    /// `dw/dq` given `q` and `w = weight(q)`.
    #[inline]
    pub fn dweight_dq(self, q: f64, w: f64) -> f64 {
        match self {
            Kernel::Gaussian => -0.5 * w,
            Kernel::BiSquare => {
                let t = 1.0 - 0.25 * q;
                if t > 0.0 { -0.5 * t } else { 0.0 }
            }
        }
    }

    /// `d²w/dq²` given `q` and `w = weight(q)`.
    #[inline]
    pub fn d2weight_dq2(self, q: f64, w: f64) -> f64 {
        match self {
            Kernel::Gaussian => 0.25 * w,
            Kernel::BiSquare => {
                if q < 4.0 {
                    0.125
                } else {
                    0.0
                }
            }
        }
    }

    /// The squared distance beyond which the activation is at most `w_min`: fields farther
    /// than this can be skipped without computing the kernel.
    ///
    /// ```
    /// use lwl::Kernel;
    /// let q = Kernel::Gaussian.q_limit(0.001);
    /// assert!((Kernel::Gaussian.weight(q) - 0.001).abs() < 1e-15);
    /// ```
    pub fn q_limit(self, w_min: f64) -> f64 {
        if w_min <= 0.0 {
            return f64::INFINITY;
        }
        match self {
            Kernel::Gaussian => -2.0 * w_min.ln(),
            Kernel::BiSquare => 4.0 * (1.0 - w_min.min(1.0).sqrt()),
        }
    }

    /// Parses `gaussian` or `bisquare`.
    pub fn parse(s: &str) -> Option<Kernel> {
        match s.to_ascii_lowercase().as_str() {
            "gaussian" => Some(Kernel::Gaussian),
            "bisquare" => Some(Kernel::BiSquare),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_finite_differences() {
        for k in [Kernel::Gaussian, Kernel::BiSquare] {
            for &q in &[0.1, 0.7, 1.9, 3.2] {
                let h = 1e-6;
                let fd = (k.weight(q + h) - k.weight(q - h)) / (2.0 * h);
                assert!((fd - k.dweight_dq(q, k.weight(q))).abs() < 1e-8, "{k:?} {q}");
                let fd2 = (k.dweight_dq(q + h, k.weight(q + h))
                    - k.dweight_dq(q - h, k.weight(q - h)))
                    / (2.0 * h);
                assert!((fd2 - k.d2weight_dq2(q, k.weight(q))).abs() < 1e-6, "{k:?} {q}");
            }
        }
    }

    #[test]
    fn q_limit_inverts_weight() {
        for k in [Kernel::Gaussian, Kernel::BiSquare] {
            for &w in &[0.001, 0.1, 0.7] {
                assert!((k.weight(k.q_limit(w)) - w).abs() < 1e-12);
            }
        }
    }
}
