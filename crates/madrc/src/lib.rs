//! `madrc`: design, simulation and plotting for the modified ADRC of electro-hydraulic actuators
//! and n-th order plants with uncertain parameters and uncertain control gain.
//!
//! The controller itself lives in the `no_std` crate [`madrc_core`]; this crate adds the plants
//! (eq. 1 and eq. 3), references, a sampled-data simulator, metrics, scenario files and plots.
#![warn(missing_docs)]
// Index loops mirror the matrix equations they implement (row i, column j).
#![allow(clippy::needless_range_loop)]
// Units are written in square brackets, as in `[V]` or `[m/s]`; they are not links.
#![allow(rustdoc::broken_intra_doc_links)]

pub mod analysis;
pub mod compare;
pub mod controller;
pub mod human;
pub mod integrate;
pub mod linear;
pub mod metrics;
pub mod models;
pub mod montecarlo;
pub mod output;
pub mod plant;
pub mod plot;
pub mod reference;
pub mod scenario;
pub mod signal;
pub mod sim;
pub mod spectrum;
pub mod sweep;

pub use madrc_core as core;
