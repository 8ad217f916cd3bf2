//! Errors raised while a controller is designed. Small and `Copy`, each naming its parameter.

use core::fmt;

/// Why a controller configuration could not be built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DesignError {
    /// The parameter must be strictly positive (and finite).
    NonPositive {
        /// Parameter name as in the configuration (`"gamma"`, `"w0"`, `"ts"`, ...).
        param: &'static str,
        /// Offending value.
        value: f64,
    },
    /// The parameter must be a finite number.
    NonFinite {
        /// Parameter name.
        param: &'static str,
        /// Offending value.
        value: f64,
    },
    /// The parameter lies outside its documented range.
    OutOfRange {
        /// Parameter name.
        param: &'static str,
        /// Offending value.
        value: f64,
        /// What is allowed, in words.
        allowed: &'static str,
    },
}

impl fmt::Display for DesignError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            DesignError::NonPositive { param, value } => {
                write!(f, "`{param}` = {value}: must be finite and > 0")
            }
            DesignError::NonFinite { param, value } => {
                write!(f, "`{param}` = {value}: must be a finite number")
            }
            DesignError::OutOfRange {
                param,
                value,
                allowed,
            } => write!(f, "`{param}` = {value}: allowed {allowed}"),
        }
    }
}

/// `Ok(x)` when `x` is finite and `> 0`.
pub(crate) fn positive(param: &'static str, value: f64) -> Result<f64, DesignError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(DesignError::NonPositive { param, value })
    }
}

/// `Ok(x)` when `x` is finite.
pub(crate) fn finite(param: &'static str, value: f64) -> Result<f64, DesignError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(DesignError::NonFinite { param, value })
    }
}

impl core::error::Error for DesignError {}
