//! What the commands write: all-or-nothing output files, CSV and Figure 6 ([`output`]), figures
//! ([`plot`]), the `analyze` reports ([`report`], [`family_report`]), the controller as C for
//! firmware ([`codegen`]), and every command's files for every front end ([`artifacts`]).

pub mod artifacts;
pub mod codegen;
pub mod family_report;
pub mod output;
pub mod plot;
pub mod report;
