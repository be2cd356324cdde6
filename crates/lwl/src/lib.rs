//! # lwl — locally weighted learning
//!
//! Nonparametric regression for real-time robot learning, after Schaal, Atkeson and
//! Vijayakumar: incremental LWPR (locally weighted projection regression) and the shared
//! pieces the other learners of the family build on.
//!
#![warn(missing_docs)]

pub mod datasets;
pub mod error;
pub mod kernel;
pub mod learner;
pub mod lwpr;
pub mod metric;
pub mod metrics;
pub mod norm;
pub mod realtime;
pub mod sim;
pub mod table;

pub use error::{Error, Result};
pub use kernel::Kernel;
pub use learner::Learner;
pub use lwpr::{Lwpr, LwprParams};
pub use metric::Metric;
pub use norm::Normalization;
pub use table::Table;

/// The README's Rust examples, compiled and run as doc tests.
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
struct ReadmeDoctests;

/// The real-time guide's Rust examples, compiled and run as doc tests.
#[cfg(doctest)]
#[doc = include_str!("../../../docs/realtime.md")]
struct RealtimeDocDoctests;
