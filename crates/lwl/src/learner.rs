//! The interface every learner offers, so tools (the `lwl` command, the Python package) can
//! drive any of them the same way.

use crate::error::Result;

/// A regression model that learns from one sample at a time and predicts vectors.
///
/// Incremental learners (LWPR, RFWR) learn in `learn`; memory-based learners store the
/// sample. `predict` never mutates the model, so a model can be shared between threads.
pub trait Learner: Send + Sync {
    /// Input dimension.
    fn n_in(&self) -> usize;
    /// Output dimension.
    fn n_out(&self) -> usize;
    /// Incorporates one sample. On error the model is unchanged.
    fn learn(&mut self, x: &[f64], y: &[f64]) -> Result<()>;
    /// Writes the prediction for `x` into `y` (length `n_out`).
    fn predict(&self, x: &[f64], y: &mut [f64]) -> Result<()>;
    /// Called once after a training run (memory-based learners select bandwidths here).
    fn finish_training(&mut self) -> Result<()> {
        Ok(())
    }
    /// Number of receptive fields (local models) per output; empty if not applicable.
    fn n_fields(&self) -> Vec<usize> {
        Vec::new()
    }
    /// Mean number of projections per local model, where that means something.
    fn mean_projections(&self) -> Option<f64> {
        None
    }
    /// Learner-specific figures for reports (e.g. the selected bandwidth `h`).
    fn diagnostics(&self) -> Vec<(String, f64)> {
        Vec::new()
    }
}

/// Setting parameters by their documented names from text, as `lwl eval --set key=value`
/// and the Python keyword arguments do.
pub trait ParamText {
    /// Sets parameter `key` from its text form. An unknown key gives
    /// [`crate::Error::UnknownParam`] listing the valid keys; a value that does not parse
    /// gives [`crate::Error::InvalidParam`]. Range checks happen when the model is built.
    fn set_text(&mut self, key: &str, value: &str) -> Result<()>;
    /// Every key `set_text` accepts.
    fn keys(&self) -> &'static [&'static str];
}

/// Parsing helpers for [`ParamText`] implementations.
pub mod parse {
    use crate::error::{Error, Result};

    /// A float.
    pub fn f64_value(key: &str, value: &str) -> Result<f64> {
        value
            .trim()
            .parse::<f64>()
            .map_err(|_| Error::invalid_param(key, value, "expected a number"))
    }

    /// A non-negative integer.
    pub fn usize_value(key: &str, value: &str) -> Result<usize> {
        value
            .trim()
            .parse::<usize>()
            .map_err(|_| Error::invalid_param(key, value, "expected a non-negative integer"))
    }

    /// `true/false/1/0/yes/no/on/off`.
    pub fn bool_value(key: &str, value: &str) -> Result<bool> {
        match value.trim().to_ascii_lowercase().as_str() {
            "1" | "true" | "yes" | "on" => Ok(true),
            "0" | "false" | "no" | "off" => Ok(false),
            _ => Err(Error::invalid_param(key, value, "expected true or false")),
        }
    }

    /// A comma-separated list of floats (a single number is a list of one).
    pub fn f64_list(key: &str, value: &str) -> Result<Vec<f64>> {
        value.split(',').map(|v| f64_value(key, v)).collect()
    }

    /// The unknown-key error listing `keys`.
    pub fn unknown(key: &str, keys: &[&str]) -> Error {
        Error::UnknownParam { name: key.to_owned(), valid: keys.join(", ") }
    }
}
