//! `madrc-core`: the modified Active Disturbance Rejection Controller of the paper
//! "Trajectory Tracking Control Applied to an Electro-Hydraulic Actuator With Uncertain
//! Parameters", for plants `y^(n) = f(t) + b u` of any order whose control gain b is known only
//! by its sign and a lower bound.
//!
//! `no_std`, no allocation, generic over `f32` and `f64`. The order is a const generic
//! (`Madrc<T, N, N + 1>`); gains are runtime values.
//!
//! ```
//! use madrc_core::{Discretization, Limits, MadrcConfig, MadrcState, ObserverGains};
//! let design = MadrcConfig::<3, 4> {
//!     gamma: 15.0,                 // rad/s: (s + 15)^3 = s^3 + 45 s^2 + 675 s + 3375
//!     k0: 2.7,                     // |beta|
//!     b_sign: 1.0,                 // sign(b)
//!     observer: ObserverGains::Bandwidth { w0: 100.0 },
//!     limits: Limits::symmetric(10.0),
//!     discretization: Discretization::ZeroOrderHold,
//! }
//! .try_build::<f32>(1e-3)          // Ts = 1 ms
//! .unwrap();
//! let mut state = MadrcState::default();
//! let out = design.step(&mut state, 0.001, 0.0); // y = 1 mm, y* = 0
//! assert!(out.u.is_finite());
//! ```
#![cfg_attr(not(test), no_std)]
#![warn(missing_docs)]
// Index loops mirror the matrix equations they implement (row i, column j).
#![allow(clippy::needless_range_loop)]
// Units are written in square brackets, as in `[V]` or `[m/s]`; they are not links.
#![allow(rustdoc::broken_intra_doc_links)]

pub mod any;
pub mod baseline;
pub mod design;
pub mod error;
pub mod lanes;
pub mod linalg;
pub mod madrc;

pub use any::{AnyMadrc, AnyMadrcLanes, AnyMadrcState, ConfigSource, StepReport};
pub use design::Discretization;
pub use error::DesignError;
pub use lanes::{MadrcLanes, MadrcLanesOutput};
pub use madrc::{
    Eso, FilterQ0, Limits, Madrc, Madrc1, Madrc2, Madrc3, MadrcConfig, MadrcOutput, MadrcState,
    ObserverGains,
};
