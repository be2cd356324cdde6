//! Receptive Field Weighted Regression (RFWR), after Schaal & Atkeson, *Constructive
//! Incremental Learning From Only Local Information* (1998).
//!
//! Each receptive field holds a centre `c`, a distance metric `D = MᵀM` (`M` upper
//! triangular, or diagonal), and a full local linear model `β` of size `(n+1) × m` that
//! serves all outputs at once. `β` is learned by recursive least squares with forgetting
//! and ridge priors ([`field`]); `M` and the ridge parameters by the stochastic gradient of
//! the penalised leave-one-out cost, optionally with IDBD learning rates ([`metric`]);
//! fields are created, pruned and re-initialised as in §3.1.3-3.1.5 ([`Rfwr`]).
//! [`batch`] holds the batch references the incremental pieces are tested against;
//! [`oracle`] re-fits a trained model's fields to the batch optimum of eq. 12.
//!
//! ```
//! use lwl::rfwr::{Prediction, RfwrParams};
//! let mut model = RfwrParams::new(2, 1).build().unwrap();
//! let mut y_pred = [0.0];
//! for i in 0..3000 {
//!     let (a, b) = (((i * 7919) % 1000) as f64 / 500.0 - 1.0, ((i * 104729) % 997) as f64 / 498.5 - 1.0);
//!     model.update(&[a, b], &[a + 2.0 * b], &mut y_pred).unwrap();
//! }
//! let mut p = Prediction::new(2, 1);
//! model.predict_full(&[0.2, 0.1], &mut p).unwrap();
//! assert!((p.y[0] - 0.4).abs() < 0.02);
//! assert!((p.jacobian[1] - 2.0).abs() < 0.1);
//! ```

pub mod batch;
mod check;
pub mod field;
pub mod metric;
mod minimise;
mod model;
pub mod oracle;
mod params;

pub use field::Field;
pub use model::{Prediction, Rfwr, RfwrStats};
pub use params::RfwrParams;

#[cfg(test)]
mod oracle_tests;
#[cfg(test)]
mod tests;
