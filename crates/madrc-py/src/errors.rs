//! The exceptions of the Python package, and the guard that keeps Rust panics from crossing
//! into Python as anything but an [`InternalError`].

use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::panic::{catch_unwind, AssertUnwindSafe};

pyo3::create_exception!(
    _madrc,
    ScenarioError,
    PyValueError,
    "A scenario or controller field is invalid: the message names the field, its value and what \
     is allowed (the same message as the command line's)."
);
pyo3::create_exception!(
    _madrc,
    SimulationError,
    PyRuntimeError,
    "A simulation stopped early (diverged, or the integrator could not proceed). Attributes: \
     `time` [s] when it stopped, `state` (the plant state then), `partial` (what was simulated \
     up to then, as a dict of numpy arrays, or None)."
);
pyo3::create_exception!(
    _madrc,
    InternalError,
    PyRuntimeError,
    "A bug in madrc (a Rust panic, caught at the boundary). Please report it with the input."
);

thread_local! {
    /// This thread runs inside [`guard`]: a panic here becomes an exception, so the panic hook
    /// stays silent (no message or backtrace on stderr besides the exception).
    static GUARDED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Installs a panic hook that is silent inside [`guard`] and defers to the previous hook
/// elsewhere (other threads, other Rust extensions in the process).
pub fn install_panic_hook() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if !GUARDED.with(|g| g.get()) {
            previous(info)
        }
    }));
}

/// Marks the current thread as guarded for the duration of `f` (worker threads whose panics
/// are caught and raised as [`InternalError`]).
pub fn guarded<T>(f: impl FnOnce() -> T) -> T {
    let outer = GUARDED.with(|g| g.replace(true));
    let r = f();
    GUARDED.with(|g| g.set(outer));
    r
}

/// Runs `f`, turning a panic into [`InternalError`] (PyO3 would raise `PanicException`, a
/// `BaseException` that `except Exception` does not catch).
pub fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    let outer = GUARDED.with(|g| g.replace(true));
    let r = catch_unwind(AssertUnwindSafe(f));
    GUARDED.with(|g| g.set(outer));
    match r {
        Ok(r) => r,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(InternalError::new_err(format!(
                "internal error in madrc (please report it): {what}"
            )))
        }
    }
}

/// A [`ScenarioError`] with `message`.
pub fn scenario_error(message: impl std::fmt::Display) -> PyErr {
    ScenarioError::new_err(message.to_string())
}
