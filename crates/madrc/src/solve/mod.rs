//! Simulation: integration over a hold interval ([`integrate`]), the sampled-data loop ([`sim`]),
//! its metrics ([`metrics`]), and the plants that step themselves: the valve-cylinder under a stiff
//! solver ([`stiff`]) and FMUs loaded at run time ([`fmu_plant`]).

pub mod fmu_plant;
pub mod integrate;
pub mod metrics;
pub mod sim;
pub mod stiff;
