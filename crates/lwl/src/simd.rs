//! Which vector instruction set a hand-written kernel may use on this CPU: one detection for
//! every kernel family (the lookup kernels of `lwpr/blocks.rs`, the IDBD steps of
//! `lwpr/metric/lanes.rs`).

/// The kernels a CPU can run, fastest first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Simd {
    /// 512-bit registers (AVX-512F).
    Avx512,
    /// 256-bit registers (AVX).
    Avx,
    /// The plain-code definitions.
    Scalar,
}

impl Simd {
    /// The widest set this CPU has (`std` caches the detection).
    #[inline(always)]
    pub(crate) fn detect() -> Simd {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Simd::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx") {
                return Simd::Avx;
            }
        }
        Simd::Scalar
    }

    /// `self` if the CPU runs it, else `Scalar` (a no-op for `detect()`'s pick: callers that
    /// dispatch on it keep their `unsafe` calls sound for any value).
    #[inline(always)]
    pub(crate) fn checked(self) -> Simd {
        #[cfg(target_arch = "x86_64")]
        {
            let ok = match self {
                Simd::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
                Simd::Avx => std::arch::is_x86_feature_detected!("avx"),
                Simd::Scalar => true,
            };
            if ok {
                return self;
            }
        }
        Simd::Scalar
    }

    /// Every set this CPU runs (for tests that compare each kernel with its definition).
    #[cfg(test)]
    pub(crate) fn available() -> Vec<Simd> {
        [Simd::Avx512, Simd::Avx, Simd::Scalar].into_iter().filter(|k| k.checked() == *k).collect()
    }
}
