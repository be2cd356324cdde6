//! # lwl — locally weighted learning
//!
//! Nonparametric regression for real-time robot learning, after Schaal, Atkeson and
//! Vijayakumar: incremental LWPR (locally weighted projection regression) and the shared
//! pieces the other learners of the family build on.
//!
//! Memory-based learners keep every sample and fit at each query: [`Lwr`] (locally
//! weighted regression, eq. 2) and [`Lwpls`] (locally weighted PLS, eq. 4), over a
//! [`memory::Memory`] with an exact k-d tree ([`index`]) and leave-one-out bandwidth
//! selection ([`bandwidth`]); batch PLS / PCR / CPR live in [`projection`].
//!
#![warn(missing_docs)]

pub mod bandwidth;
pub mod datasets;
pub mod error;
pub mod index;
pub mod io;
pub mod kernel;
pub mod learner;
mod libm_exp;
pub(crate) mod linalg;
pub mod local_model;
pub mod local_params;
pub mod lwpls;
pub mod lwpr;
pub mod lwr;
pub mod memory;
mod memory_check;
pub mod metric;
pub mod metrics;
pub mod norm;
pub mod projection;
pub mod realtime;
pub mod rfwr;
pub mod sim;
mod simd;
pub mod table;
mod tri;

pub use error::{Error, Result};
pub use kernel::Kernel;
pub use learner::Learner;
pub use lwpls::{Lwpls, LwplsParams};
pub use lwpr::{Lwpr, LwprParams};
pub use lwr::{Lwr, LwrParams};
pub use metric::Metric;
pub use norm::Normalization;
pub use rfwr::{Rfwr, RfwrParams};
pub use table::Table;

/// The README's Rust examples, compiled and run as doc tests.
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
struct ReadmeDoctests;

/// The real-time guide's Rust examples, compiled and run as doc tests.
#[cfg(doctest)]
#[doc = include_str!("../../../docs/realtime.md")]
struct RealtimeDocDoctests;
