//! FMI 2.0 co-simulation FMUs of madrc's controller and plant, so that a controller proven in
//! madrc runs in Simulink, OpenModelica, Dymola or any FMI master, and madrc's plant beside a
//! controller written elsewhere.
//!
//! One shared library serves both kinds: built as `libmadrc_fmu.so` (cdylib), it exports the
//! FMI 2.0 co-simulation functions; `madrc fmu` packages it as
//! `binaries/linux64/<modelIdentifier>.so` beside `modelDescription.xml` and
//! `resources/scenario.toml` + `resources/kind` (what the instance reads when it is created).
//!
//! - [`description`]: the variables (value references, units, causality) and the
//!   `modelDescription.xml` of each kind, and the GUID;
//! - [`package`]: the zip laid out as the standard says;
//! - [`ssp`]: the loop (reference, controller, plant) as an SSP 1.0 file;
//! - [`instance`]: one FMU instance in safe Rust (parameters, inputs, outputs, `doStep`);
//! - `fmi2`: the exported C functions, each a thin translation to [`instance`] under a panic
//!   guard.
//!
//! Timing (documented in each FMU's description and docs/FMI.md): both kinds count the sample
//! instants t_k = t_start + k Ts from the start time (a time within 1e-4 Ts of t_k is t_k) and
//! accept a `doStep` of any length. The controller's outputs at an instant are those of the
//! inputs set then (direct feedthrough, declared in `ModelStructure`); its `doStep` commits the
//! samples it crosses and holds u. The plant integrates its step with u held, its intervals
//! ending at the instants, and its outputs depend on no input. A master that reads y, sets it
//! into the controller, reads u and sets it into the plant before stepping both reproduces
//! `madrc simulate`.
//!
//! Supported: FMI 2.0 co-simulation, Real variables, any communication step. Not supported:
//! FMI 3.0, model exchange, get/set/serialize FMU state, directional derivatives, input
//! derivatives, asynchronous steps.
#![warn(missing_docs)]
// Units are written in square brackets, as in `[V]` or `[m/s]`; they are not links.
#![allow(rustdoc::broken_intra_doc_links)]

pub mod description;
mod fmi2;
mod fmi3;
mod guard;
pub mod instance;
pub mod package;
pub mod ssp;
pub mod xml;
