//! `madrc`: design, simulation and plotting for the modified ADRC of electro-hydraulic actuators
//! and n-th order plants with uncertain parameters and uncertain control gain.
//!
//! The controller itself lives in the `no_std` crate [`madrc_core`]; this crate adds the plants
//! (eq. 1 and eq. 3), references, a sampled-data simulator, metrics, scenario files and plots.
//!
//! Imports run one way, from the top of this list to the bottom (a module uses only modules of
//! lower layers; `tests/layers.rs` checks it):
//!
//! | layer | modules |
//! |---|---|
//! | files and design | [`artifacts`] (what each command writes), [`design`] (`madrc design`) |
//! | tuning | [`tune`] (every family tuned alike: `madrc compare --tune`) |
//! | commands | [`report`] (`madrc analyze`), [`family_report`] (`analyze` of LADRC and PID), [`certification`] (`madrc certify`), [`compare`], [`montecarlo`], [`sweep`], [`models`], [`output`] |
//! | file format and figures | [`scenario`], [`plot`] |
//! | proofs | [`certify`] (robust stability over a box, by interval arithmetic) |
//! | analysis | [`analysis`] (the paper's formulas, the real loop's poles, robust checks) |
//! | exact linear loops | [`linear`] |
//! | plants that step themselves | [`fmu_plant`] (FMUs loaded at run time), [`stiff`] (the valve-cylinder under diffsol) |
//! | simulation, controller families | [`sim`], [`family`] (the modified ADRC, LADRC and PID as one [`family::Design`]) |
//! | controllers, integrators, the valve-cylinder | [`controller`], [`integrate`], [`valve_cylinder`] |
//! | plants and metrics | [`plant`], [`metrics`] |
//! | foundations | [`uncertainty`], [`numeric`], [`spectrum`], [`signal`], [`reference`], [`human`] |
#![warn(missing_docs)]
// Index loops mirror the matrix equations they implement (row i, column j).
#![allow(clippy::needless_range_loop)]
// Units are written in square brackets, as in `[V]` or `[m/s]`; they are not links.
#![allow(rustdoc::broken_intra_doc_links)]

pub mod analysis;
pub mod artifacts;
pub mod certification;
pub mod certify;
pub mod compare;
pub mod controller;
pub mod design;
pub mod family;
pub mod family_report;
pub mod fmu_plant;
pub mod human;
pub mod integrate;
pub mod linear;
pub mod metrics;
pub mod models;
pub mod montecarlo;
pub mod numeric;
pub mod output;
pub mod plant;
pub mod plot;
pub mod reference;
pub mod report;
pub mod scenario;
pub mod signal;
pub mod sim;
pub mod spectrum;
pub mod stiff;
pub mod sweep;
pub mod tune;
pub mod uncertainty;
pub mod valve_cylinder;

pub use madrc_core as core;
