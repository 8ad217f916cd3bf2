//! The controller families in one place: the paper's modified ADRC, linear ADRC and PID, each a
//! [`Design`] (the family and its gains) built into one [`Controller`] ([`Built`]). A scenario's
//! `[controller] family`, `compare`'s candidates and the tuner's members are all built here.

use crate::compare;
use crate::controller::{
    AnyLadrc, AnyLadrcState, AnyMadrc, AnyMadrcState, Controller, ControllerSpec, Observer,
    PidController, StepReport,
};
use crate::scenario::Model;
use madrc_core::baseline::{LadrcConfig, PidConfig, PidState};
use serde::{Deserialize, Serialize};

/// A controller family; in a scenario `[controller] family = "madrc" | "ladrc" | "pid"`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// The paper's modified ADRC.
    #[default]
    Madrc,
    /// Linear ADRC with reference feed-forward.
    Ladrc,
    /// PID with a filtered derivative.
    Pid,
}

impl Family {
    /// The three families, in table order.
    pub const ALL: [Family; 3] = [Family::Madrc, Family::Ladrc, Family::Pid];

    /// True for the modified ADRC (the default).
    pub fn is_madrc(&self) -> bool {
        *self == Family::Madrc
    }

    /// The name a scenario gives it (`[controller] family`).
    pub fn name(self) -> &'static str {
        match self {
            Family::Madrc => "madrc",
            Family::Ladrc => "ladrc",
            Family::Pid => "pid",
        }
    }

    /// Row label.
    pub fn label(self) -> &'static str {
        match self {
            Family::Madrc => "modified ADRC",
            Family::Ladrc => "LADRC",
            Family::Pid => "PID",
        }
    }

    /// The tuned gains' names with units, in [`Design::gains`] order.
    pub fn gain_names(self) -> &'static [&'static str] {
        match self {
            Family::Madrc => &["gamma [rad/s]", "k0 [1]", "w0 [rad/s]"],
            Family::Ladrc => &["w_c [rad/s]", "w_o [rad/s]", "|b0| [m/(s^n V)]"],
            Family::Pid => &["kp [V/m]", "ki [V/(m s)]", "kd [V s/m]", "N [1]"],
        }
    }
}

/// One member of a family: its positive gains in [`Family::gain_names`] order.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Design {
    /// Family.
    pub family: Family,
    /// Gains, SI units as named by [`Family::gain_names`].
    pub gains: Vec<f64>,
}

/// A built design of any family: one [`Controller`] the simulator and the linear analysis run.
#[derive(Clone, Debug)]
// One value per design, stepped in the simulation's inner loop: kept inline, not boxed.
#[allow(clippy::large_enum_variant)]
pub enum Built {
    /// Modified ADRC.
    Madrc(AnyMadrc<f64>),
    /// Linear ADRC.
    Ladrc(AnyLadrc),
    /// PID.
    Pid(PidController),
}

/// State of a [`Built`] controller.
#[derive(Clone, Debug)]
pub enum BuiltState {
    /// Modified ADRC.
    Madrc(AnyMadrcState<f64>),
    /// Linear ADRC.
    Ladrc(AnyLadrcState),
    /// PID.
    Pid((PidState<f64>, f64)),
}

impl Controller for Built {
    type State = BuiltState;
    fn new_state(&self) -> BuiltState {
        match self {
            Built::Madrc(c) => BuiltState::Madrc(Controller::new_state(c)),
            Built::Ladrc(c) => BuiltState::Ladrc(c.new_state()),
            Built::Pid(c) => BuiltState::Pid(c.new_state()),
        }
    }
    fn reference_order(&self) -> usize {
        match self {
            Built::Madrc(c) => c.reference_order(),
            Built::Ladrc(c) => c.reference_order(),
            Built::Pid(c) => c.reference_order(),
        }
    }
    #[inline]
    fn step(&self, state: &mut BuiltState, y: f64, r: &[f64]) -> StepReport<f64> {
        match (self, state) {
            (Built::Madrc(c), BuiltState::Madrc(s)) => Controller::step(c, s, y, r),
            (Built::Ladrc(c), BuiltState::Ladrc(s)) => c.step(s, y, r),
            (Built::Pid(c), BuiltState::Pid(s)) => c.step(s, y, r),
            _ => panic!("controller state of another family than its design"),
        }
    }
    fn state_vector(&self, state: &BuiltState) -> Vec<f64> {
        match (self, state) {
            (Built::Madrc(c), BuiltState::Madrc(s)) => c.state_vector(s),
            (Built::Ladrc(c), BuiltState::Ladrc(s)) => c.state_vector(s),
            (Built::Pid(c), BuiltState::Pid(s)) => c.state_vector(s),
            _ => panic!("controller state of another family than its design"),
        }
    }
    fn set_state_vector(&self, state: &mut BuiltState, v: &[f64]) {
        match (self, state) {
            (Built::Madrc(c), BuiltState::Madrc(s)) => c.set_state_vector(s, v),
            (Built::Ladrc(c), BuiltState::Ladrc(s)) => c.set_state_vector(s, v),
            (Built::Pid(c), BuiltState::Pid(s)) => c.set_state_vector(s, v),
            _ => panic!("controller state of another family than its design"),
        }
    }
}

/// A PID start where Ziegler-Nichols has no ultimate point (orders 1 and 2): the ideal PID's
/// closed loop with the plant's a and b placed at (s + gamma)^3 (order 2: `b Kd = 3 g - a1`,
/// `b Kp = 3 g^2 - a0`, `b Ki = g^3`; order 1: a PI at (s + g)^2 with a small Kd), N = 10.
fn pid_pole_placement(model: &Model) -> Result<Vec<f64>, String> {
    let (a, b) = (model.plant.a(), model.plant.b_nominal().abs());
    let g = model.controller.gamma;
    let v = match a.len() {
        1 => {
            let kp = (2.0 * g - a[0]) / b;
            vec![kp, g * g / b, 0.01 * kp / g, 10.0]
        }
        2 => vec![
            (3.0 * g * g - a[0]) / b,
            g * g * g / b,
            (3.0 * g - a[1]) / b,
            10.0,
        ],
        n => {
            return Err(format!(
                "PID: no Ziegler-Nichols ultimate point for this order-{n} plant (no -180 deg phase crossing), \
                 and pole placement is for orders 1 and 2"
            ))
        }
    };
    if v.iter().all(|x| x.is_finite() && *x > 0.0) {
        Ok(v)
    } else {
        Err(format!(
            "PID: pole placement at -gamma = -{g} rad/s needs positive gains; got {v:?} (raise gamma)"
        ))
    }
}

impl Design {
    /// The untuned member of `family` for the scenario: the scenario's own modified ADRC (w0 from
    /// its first observer gain, `L1 = (n + 1) w0`), and LADRC and PID by [`crate::compare`]'s
    /// rules (LADRC with b0 = b nominal; PID by Ziegler-Nichols, or by pole placement at -gamma
    /// for plants of order 1 and 2, which have no ultimate point).
    pub fn untuned(model: &Model, family: Family) -> Result<Design, String> {
        let spec = &model.controller;
        let n = spec.order as f64;
        let gains = match family {
            Family::Madrc => {
                let w0 = match &spec.observer {
                    Observer::Bandwidth(w0) => *w0,
                    Observer::Explicit(l) => l[0] / (n + 1.0),
                };
                vec![spec.gamma, spec.k0, w0]
            }
            Family::Ladrc => {
                let c = compare::ladrc_config(model, 1.0);
                vec![c.w_c, c.w_o, c.b0.abs()]
            }
            Family::Pid => match compare::pid_config(model) {
                Ok(c) => vec![c.kp, c.ki, c.kd, c.kd / (c.kp * c.tf)],
                Err(_) => pid_pole_placement(model)?,
            },
        };
        Ok(Design { family, gains })
    }

    /// The modified ADRC's specification (only for [`Family::Madrc`]).
    pub fn madrc_spec(&self, model: &Model) -> ControllerSpec {
        let mut spec = model.controller.clone();
        spec.gamma = self.gains[0];
        spec.k0 = self.gains[1];
        spec.observer = Observer::Bandwidth(self.gains[2]);
        spec
    }

    /// The LADRC configuration (only for [`Family::Ladrc`]); b0 takes the sign of b.
    pub fn ladrc_config(&self, model: &Model) -> LadrcConfig {
        LadrcConfig {
            b0: self.gains[2] * model.plant.b_nominal().signum(),
            w_c: self.gains[0],
            w_o: self.gains[1],
            feedforward: true,
            limits: model.controller.limits,
        }
    }

    /// The PID configuration (only for [`Family::Pid`]): derivative filter `Tf = Td / N`
    /// (1 s, unused, without a derivative), back-calculation with the tracking time
    /// `Tt = sqrt(Ti Td)` (Astrom and Hagglund), `Tt = Ti` for a PI, none without an integrator.
    pub fn pid_config(&self, model: &Model) -> PidConfig {
        let (kp, ki, kd, nf) = (self.gains[0], self.gains[1], self.gains[2], self.gains[3]);
        let (ti, td) = (kp / ki, kd / kp);
        let tt = if td > 0.0 { (ti * td).sqrt() } else { ti };
        PidConfig {
            kp,
            ki,
            kd,
            tf: if td > 0.0 { td / nf } else { 1.0 },
            kb: if tt.is_finite() && tt > 0.0 {
                1.0 / tt
            } else {
                0.0
            },
            limits: model.controller.limits,
        }
    }

    /// Discretises the design at the scenario's sample time.
    pub fn build(&self, model: &Model) -> Result<Built, String> {
        let ts = model.settings.ts;
        match self.family {
            Family::Madrc => AnyMadrc::build(&self.madrc_spec(model), ts).map(Built::Madrc),
            Family::Ladrc => AnyLadrc::build(model.controller.order, &self.ladrc_config(model), ts)
                .map(Built::Ladrc),
            Family::Pid => PidController::build(&self.pid_config(model), ts)
                .map(Built::Pid)
                .map_err(Into::into),
        }
        .map_err(|e| e.to_string())
    }
}
