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
//! - [`instance`]: one FMU instance in safe Rust (parameters, inputs, outputs, `doStep`);
//! - `fmi2`: the exported C functions, each a thin translation to [`instance`] under a panic
//!   guard.
//!
//! Timing (documented in each FMU's description): the controller's `doStep` from t_k computes
//! u(k) from the inputs set at t_k, as madrc's controller does at sample k, and holds it as its
//! output; the plant's `doStep` from t_k integrates over [t_k, t_k + h) with its input held, as
//! `madrc simulate` does. A master that sets y(t_k) and y*(t_k), steps the controller, reads u,
//! then steps the plant reproduces `madrc simulate`.
//!
//! Supported: FMI 2.0 co-simulation, Real variables, fixed communication steps that are
//! multiples of Ts. Not supported: FMI 3.0, model exchange, get/set/serialize FMU state,
//! directional derivatives, input derivatives, asynchronous steps.
#![warn(missing_docs)]
// Units are written in square brackets, as in `[V]` or `[m/s]`; they are not links.
#![allow(rustdoc::broken_intra_doc_links)]

pub mod description;
mod fmi2;
pub mod instance;
pub mod package;
