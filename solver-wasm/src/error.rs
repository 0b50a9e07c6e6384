//! Errors of the solver's public API.

use std::fmt;

/// Why a solver call could not produce a result.
#[derive(Debug, Clone, PartialEq)]
pub enum SolveError {
    /// The frame buffer does not match its declared size or format.
    InvalidFrame(String),
    /// The camera intrinsics are unusable.
    InvalidIntrinsics(String),
    /// Another input (query pixel, options, track data) is out of range.
    InvalidInput(String),
}

impl fmt::Display for SolveError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SolveError::InvalidFrame(m) => write!(f, "invalid frame: {m}"),
            SolveError::InvalidIntrinsics(m) => write!(f, "invalid intrinsics: {m}"),
            SolveError::InvalidInput(m) => write!(f, "invalid input: {m}"),
        }
    }
}

impl std::error::Error for SolveError {}
