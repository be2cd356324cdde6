//! The library's one error type.

use std::fmt;

/// Everything that can go wrong in `lwl`. Every fallible call returns this; a call that
/// returns an error leaves the model it was called on exactly as it was.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A parameter has a value outside its valid range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParam {
        /// The parameter's documented name.
        name: String,
        /// The offending value, as text.
        value: String,
        /// What the value must satisfy.
        reason: String,
    },
    /// A parameter key that the learner does not know.
    #[error("unknown parameter `{name}`; valid keys: {valid}")]
    UnknownParam {
        /// The key that was given.
        name: String,
        /// The valid keys, comma separated.
        valid: String,
    },
    /// A vector or matrix has the wrong length.
    #[error("{what}: expected length {expected}, got {got}")]
    DimensionMismatch {
        /// Which argument.
        what: &'static str,
        /// The length the model needs.
        expected: usize,
        /// The length that was given.
        got: usize,
    },
    /// An input contains NaN or an infinity.
    #[error("{what}[{index}] is not finite ({value})")]
    NonFinite {
        /// Which argument.
        what: &'static str,
        /// Position of the first non-finite element.
        index: usize,
        /// The value found there.
        value: f64,
    },
    /// A built-in benchmark name that does not exist.
    #[error("unknown dataset `{0}` (known: cross2d, cross10d, cross20d)")]
    UnknownDataset(String),
    /// A call needs data that is not there (an empty memory, an empty data set).
    #[error("{0}")]
    Empty(String),
    /// A data file could not be read or is malformed.
    #[error("{path}: line {line}, column {column}: {reason}")]
    DataFile {
        /// The file.
        path: String,
        /// 1-based line number (the header is line 1); 0 when the file as a whole is at fault.
        line: usize,
        /// Column name or number; empty when not applicable.
        column: String,
        /// What is wrong.
        reason: String,
    },
    /// An operating-system I/O error.
    #[error("{path}: {reason}")]
    Io {
        /// The file.
        path: String,
        /// The system's message.
        reason: String,
    },
    /// A model file is malformed, inconsistent or of an unknown kind or version.
    #[error("malformed model file: {reason}")]
    Format {
        /// What is wrong, naming the offending part of the file.
        reason: String,
    },
    /// A numerical problem that could not be regularised away.
    #[error("numerical failure: {0}")]
    Numerical(String),
}

/// Shorthand for `std::result::Result<T, lwl::Error>`.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// An [`Error::InvalidParam`] from anything printable.
    pub fn invalid_param(name: &str, value: impl fmt::Display, reason: impl Into<String>) -> Self {
        Error::InvalidParam {
            name: name.to_owned(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

/// Checks that `v` has length `expected` and holds only finite numbers.
///
/// ```
/// use lwl::error::check_vector;
/// assert!(check_vector("x", &[1.0, 2.0], 2).is_ok());
/// assert!(check_vector("x", &[1.0, f64::NAN], 2).is_err());
/// assert!(check_vector("x", &[1.0], 2).is_err());
/// ```
pub fn check_vector(what: &'static str, v: &[f64], expected: usize) -> Result<()> {
    if v.len() != expected {
        return Err(Error::DimensionMismatch { what, expected, got: v.len() });
    }
    check_finite(what, v)
}

/// Checks that every element of `v` is finite.
pub fn check_finite(what: &'static str, v: &[f64]) -> Result<()> {
    match v.iter().position(|a| !a.is_finite()) {
        Some(index) => Err(Error::NonFinite { what, index, value: v[index] }),
        None => Ok(()),
    }
}

/// Checks that an output buffer has the right length.
pub fn check_len(what: &'static str, len: usize, expected: usize) -> Result<()> {
    if len != expected {
        Err(Error::DimensionMismatch { what, expected, got: len })
    } else {
        Ok(())
    }
}
