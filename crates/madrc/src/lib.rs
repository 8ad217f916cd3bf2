//! `madrc`: design, simulation and plotting for the modified ADRC of electro-hydraulic actuators
//! and n-th order plants with uncertain parameters and uncertain control gain.
//!
//! The controller itself lives in the `no_std` crate [`madrc_core`]; this crate adds the plants
//! (eq. 1 and eq. 3), references, a sampled-data simulator, metrics, scenario files and plots.
//!
//! The folders are the layers. Imports run one way, from the top of this list to the bottom (a
//! module uses only modules listed below it, and within a folder only the modules before it in
//! `tests/layers.rs`, which checks it):
//!
//! | folder | holds |
//! |---|---|
//! | [`io`] | what the commands write: output files, figures, `analyze` reports, artifacts |
//! | [`study`] | what the commands compute: compare, tune, Monte Carlo, sweeps, certify, design |
//! | [`scenario`] | the scenario file: schema, validation, the built-in scenarios, building a model |
//! | [`certify`] | proofs: robust stability over a box, by interval arithmetic |
//! | [`analysis`] | the paper's formulas, the real loop's poles and margins, robust checks |
//! | [`solve`] | integration, the sampled-data loop, metrics, plants that step themselves |
//! | [`control`] | the modified ADRC at run-time order, LADRC and PID, the exact linear loop |
//! | [`model`] | plants (eq. 1, eq. 3, the valve-cylinder), references, signals, uncertainty |
//! | [`base`] | grids, eigenvalues, numbers for people |
#![warn(missing_docs)]
// Index loops mirror the matrix equations they implement (row i, column j).
#![allow(clippy::needless_range_loop)]
// Units are written in square brackets, as in `[V]` or `[m/s]`; they are not links.
#![allow(rustdoc::broken_intra_doc_links)]

pub mod analysis;
pub mod base;
pub mod certify;
pub mod control;
pub mod io;
pub mod model;
pub mod scenario;
pub mod solve;
pub mod study;

pub use madrc_core as core;
