//! Locally Weighted Projection Regression (Humanoids paper Tables 2-3, LWPR paper §3).

mod field;
mod metric;
mod model;
mod neighbours;
mod cursor;
#[cfg(test)]
mod neighbour_tests;
mod output;
mod params;

pub use cursor::Cursor;
pub use model::{FieldView, Lwpr, Prediction};
pub use output::OutputModel;
pub use params::{InitD, LWPR_KEYS, LwprParams};
