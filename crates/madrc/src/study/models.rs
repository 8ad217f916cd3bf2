//! Reference models with known answers, shared by the tests and the benchmarks.

use crate::control::controller::ControllerSpec;
use crate::model::plant::{EhaPhysical, GainLaw, NthOrderPlant};
use crate::scenario::Scenario;

/// The paper's controller (gamma = 15, K0 = 2.7, published L, ZOH, +-10 V).
pub fn paper_controller() -> ControllerSpec {
    Scenario::paper()
        .build()
        .expect("the paper scenario is valid")
        .controller
}

/// The paper's plant made linear: a = [28, 16838, 93.73] from the default physical set, constant
/// b = b(0, v) (about 99.9 m/(s^3 V)), no dead-zone. The closed loop is then exactly linear.
pub fn linear_paper_plant() -> NthOrderPlant {
    let p = EhaPhysical::default();
    NthOrderPlant::new(&p.coefficients(), GainLaw::Constant(p.gain_at_rest()))
}
