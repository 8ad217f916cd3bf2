//! The Python package `madrc`'s native module `madrc._madrc`: a thin translation of the `madrc`
//! library (scenarios, the controller, the commands) into Python objects and numpy arrays.
//! The Python layer (`python/madrc/`) adds the classes users see; this module only translates.
//!
//! No Rust panic crosses into Python as a panic: every entry point runs under
//! `errors::guard`, which raises `madrc.InternalError` instead.

use pyo3::prelude::*;

mod commands;
mod controller;
mod errors;
mod scenario;

#[pymodule]
fn _madrc(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    errors::install_panic_hook();
    m.add("ScenarioError", py.get_type::<errors::ScenarioError>())?;
    m.add("SimulationError", py.get_type::<errors::SimulationError>())?;
    m.add("InternalError", py.get_type::<errors::InternalError>())?;
    m.add_class::<scenario::RawScenario>()?;
    m.add_class::<controller::Controller>()?;
    m.add_function(wrap_pyfunction!(commands::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(commands::analyze, m)?)?;
    m.add_function(wrap_pyfunction!(commands::design, m)?)?;
    m.add_function(wrap_pyfunction!(commands::compare, m)?)?;
    m.add_function(wrap_pyfunction!(commands::compare_tuned, m)?)?;
    m.add_function(wrap_pyfunction!(commands::montecarlo, m)?)?;
    m.add_function(wrap_pyfunction!(commands::sweep, m)?)?;
    m.add_function(wrap_pyfunction!(commands::percentiles, m)?)?;
    m.add_function(wrap_pyfunction!(commands::_panic_for_test, m)?)?;
    m.add_function(wrap_pyfunction!(commands::_remove_extracted_fmus, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
