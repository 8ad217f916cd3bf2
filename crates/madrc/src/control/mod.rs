//! Controllers: the modified ADRC at a run-time order ([`controller`]), the families it is compared
//! with ([`family`]: LADRC and PID), the closed loop as an exact linear system ([`linear`]), and a
//! recorded command played open loop ([`played`]).

pub mod controller;
pub mod family;
pub mod linear;
pub mod played;
