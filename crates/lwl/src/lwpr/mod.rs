//! Locally Weighted Projection Regression (Humanoids paper Tables 2-3, LWPR paper §3).

mod blocks;
pub(crate) mod check;
mod cursor;
mod field;
mod metric;
mod model;
#[cfg(test)]
mod neighbour_tests;
mod neighbours;
mod output;
mod params;
mod small_blocks;

pub use cursor::Cursor;
pub use metric::Steps;
pub use model::{FieldView, Lwpr, Prediction};
pub use output::OutputModel;
pub use params::{InitD, LWPR_KEYS, LwprParams};
