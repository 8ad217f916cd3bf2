//! Controllers: the modified ADRC at a run-time order ([`controller`]), the families it is compared
//! with ([`family`]: LADRC and PID), and the closed loop as an exact linear system ([`linear`]).

pub mod controller;
pub mod family;
pub mod linear;
