//! What the commands compute from a scenario: `compare` ([`compare`]), `compare --tune` ([`tune`]),
//! `montecarlo` ([`montecarlo`]), `sweep` ([`sweep`]), `certify` ([`certification`]), `design`
//! ([`design`]), `identify` ([`identify`]), and the reference models with known answers that tests and benches share
//! ([`models`]).

pub mod certification;
pub mod compare;
pub mod design;
pub mod identify;
pub mod models;
pub mod montecarlo;
pub mod sweep;
pub mod tune;
