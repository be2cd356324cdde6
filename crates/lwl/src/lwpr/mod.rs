//! Locally Weighted Projection Regression (Humanoids paper Tables 2-3, LWPR paper §3).

pub(crate) mod check;
mod field;
mod metric;
mod model;
mod params;

pub use model::{FieldView, Lwpr, OutputModel, Prediction};
pub use params::{InitD, LWPR_KEYS, LwprParams};
