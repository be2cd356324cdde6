//! `exp` for the kernels' activations. On x86-64 glibc this is the C library's own exponential
//! routine called directly, past the wrapper that the `exp` symbol puts around it; elsewhere
//! it is `f64::exp`. Both run the same routine, so the bits are `f64::exp`'s.
//!
//! The wrapper only sets `errno` on overflow and underflow, which nothing here reads, but it
//! costs a second indirect call per `exp`. glibc exports the routine itself as `__exp_finite`
//! (version `GLIBC_2.15`): a compatibility symbol that new programs cannot link by name (since
//! glibc 2.31), kept for the programs that did; it is found here once at run time with
//! `dlvsym` in the already loaded `libm`. If it is missing, or differs from `f64::exp` on any
//! of a set of probe arguments, `f64::exp` serves. On the cross2d update the direct call saves
//! about 3 % of the time (`scripts/speed-ab.sh`, docs/lwpr-figures.md).

#![allow(unsafe_code)]

/// `e^x`, bit for bit `f64::exp(x)`.
#[cfg(all(target_arch = "x86_64", target_os = "linux", target_env = "gnu"))]
#[inline]
pub(crate) fn exp(x: f64) -> f64 {
    (glibc::EXP.get_or_init(glibc::resolve))(x)
}

/// `e^x`: `f64::exp(x)` (no C library routine to call directly on this platform).
#[cfg(not(all(target_arch = "x86_64", target_os = "linux", target_env = "gnu")))]
#[inline]
pub(crate) fn exp(x: f64) -> f64 {
    x.exp()
}

/// Arguments on which a candidate must agree with `f64::exp` bit for bit: activations'
/// exponents (0 down to `ln 0.001`, the default cutoff's), underflow to subnormals and to
/// zero, overflow, signed zeros, infinities and NaN.
#[cfg_attr(not(all(target_arch = "x86_64", target_os = "linux", target_env = "gnu")), cfg(test))]
const PROBES: [f64; 18] = [
    0.0,
    -0.0,
    -1e-300,
    5e-324,
    -0.125,
    -0.5,
    -1.0,
    -6.907_755_278_982_137,
    -20.0,
    -700.0,
    -745.0,
    -746.0,
    1.0,
    709.0,
    710.0,
    f64::NEG_INFINITY,
    f64::INFINITY,
    f64::NAN,
];

#[cfg(all(target_arch = "x86_64", target_os = "linux", target_env = "gnu"))]
mod glibc {
    use super::PROBES;
    use std::sync::OnceLock;

    /// The C signature of `exp`.
    pub(super) type ExpFn = extern "C" fn(f64) -> f64;

    /// `f64::exp` behind the C signature (the fallback).
    extern "C" fn std_exp(x: f64) -> f64 {
        x.exp()
    }

    pub(super) static EXP: OnceLock<ExpFn> = OnceLock::new();

    /// Whether [`super::exp`] calls the C library's routine directly (not the fallback).
    #[cfg(test)]
    pub(super) fn is_direct() -> bool {
        *EXP.get_or_init(resolve) as usize != std_exp as ExpFn as usize
    }

    /// The routine if it agrees with `f64::exp` on every probe, else the fallback.
    pub(super) fn resolve() -> ExpFn {
        if let Some(f) = routine() {
            // `black_box`: compared with the library at run time, not with a constant folded
            // by the compiler.
            let agrees =
                PROBES.iter().all(|&x| f(x).to_bits() == std::hint::black_box(x).exp().to_bits());
            if agrees {
                return f;
            }
        }
        std_exp
    }

    /// glibc's `__exp_finite@GLIBC_2.15` in the loaded `libm`, if there is one.
    pub(super) fn routine() -> Option<ExpFn> {
        // SAFETY: `RTLD_NOLOAD` only opens a library already loaded (`std` links `libm` for
        // `f64::exp`); the handle stays open, a reference count on a library that stays
        // loaded anyway. `__exp_finite` is `double __exp_finite(double)`, the C signature of
        // `ExpFn`.
        unsafe {
            let lib = libc::dlopen(c"libm.so.6".as_ptr(), libc::RTLD_NOW | libc::RTLD_NOLOAD);
            if lib.is_null() {
                return None;
            }
            let f = libc::dlvsym(lib, c"__exp_finite".as_ptr(), c"GLIBC_2.15".as_ptr());
            (!f.is_null()).then(|| std::mem::transmute::<*mut libc::c_void, ExpFn>(f))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// Against `f64::exp` (the reference: the routine behind the `exp` symbol), bit for bit,
    /// on the probes and on a million random arguments: half from −760 to 720 (through
    /// underflow and overflow), half from −20 to 0, where activations live.
    #[test]
    fn exp_is_f64_exp_bit_for_bit() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let wide: Vec<f64> = (0..500_000).map(|_| rng.random_range(-760.0..720.0)).collect();
        let narrow: Vec<f64> = (0..500_000).map(|_| rng.random_range(-20.0..0.0)).collect();
        for x in PROBES.into_iter().chain(wide).chain(narrow) {
            let want = std::hint::black_box(x).exp();
            assert_eq!(exp(x).to_bits(), want.to_bits(), "exp({x:e}) = {} not {want}", exp(x));
        }
    }

    /// On x86-64 glibc the direct routine is the one in use (else the speed-up is silently lost).
    #[cfg(all(target_arch = "x86_64", target_os = "linux", target_env = "gnu"))]
    #[test]
    fn glibc_runs_the_routine_without_its_wrapper() {
        assert!(glibc::routine().is_some(), "__exp_finite@GLIBC_2.15 not found in libm");
        assert!(glibc::is_direct(), "the routine disagreed with f64::exp on a probe");
    }
}
