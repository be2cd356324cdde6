//! Locally Weighted Projection Regression (Humanoids paper Tables 2-3, LWPR paper §3).

pub(crate) mod check;
mod field;
mod metric;
mod model;
mod output;
mod params;

pub use model::{FieldView, Lwpr, Prediction};
pub use output::OutputModel;
pub use params::{InitD, LWPR_KEYS, LwprParams};
