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

impl DesignError {
    /// The parameter's name as in the configuration.
    pub fn param(&self) -> &'static str {
        match *self {
            DesignError::NonPositive { param, .. }
            | DesignError::NonFinite { param, .. }
            | DesignError::OutOfRange { param, .. } => param,
        }
    }

    /// The offending value.
    pub fn value(&self) -> f64 {
        match *self {
            DesignError::NonPositive { value, .. }
            | DesignError::NonFinite { value, .. }
            | DesignError::OutOfRange { value, .. } => value,
        }
    }

    /// What is allowed, in words.
    pub fn allowed(&self) -> &'static str {
        match *self {
            DesignError::NonPositive { .. } => "finite and > 0",
            DesignError::NonFinite { .. } => "a finite number",
            DesignError::OutOfRange { allowed, .. } => allowed,
        }
    }
}

/// An `f64` as a person reads it: shortest round-trip digits, in exponent form outside
/// [1e-4, 1e16) so that `1e-300` is not written with 300 digits.
pub struct Shown(pub f64);

impl fmt::Display for Shown {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let x = self.0;
        if x == 0.0 || !x.is_finite() || (1e-4..1e16).contains(&x.abs()) {
            write!(f, "{x}")
        } else {
            write!(f, "{x:e}")
        }
    }
}

impl fmt::Display for DesignError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "`{}` = {}: allowed {}",
            self.param(),
            Shown(self.value()),
            self.allowed()
        )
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
