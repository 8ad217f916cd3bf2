//! What is controlled and what drives it: the plants of eq. (1) and eq. (3) ([`plant`]), the
//! valve-controlled cylinder ([`valve_cylinder`]), references y*(t) ([`reference`]), disturbance
//! and fault signals ([`signal`]), and uncertain parameters ([`uncertainty`]).

pub mod plant;
pub mod reference;
pub mod signal;
pub mod uncertainty;
pub mod valve_cylinder;
