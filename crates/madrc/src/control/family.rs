//! The controller families in one place: the paper's modified ADRC, linear ADRC and PID, each a
//! [`Design`] (the family and its gains) built into one [`Controller`] ([`Built`]). A scenario's
//! `[controller] family`, `compare`'s candidates and the tuner's members are all built here.

use crate::control::controller::{
    AnyLadrc, AnyLadrcState, AnyMadrc, AnyMadrcState, Controller, ControllerSpec, Observer,
    PidController, StepReport,
};
use madrc_core::baseline::{LadrcConfig, PidConfig, PidState};
use madrc_core::Limits;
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

impl Design {
    /// The LADRC of `cfg` as a design: `[w_c, w_o, |b0|]` (b0's sign is b's when built).
    pub fn of_ladrc(cfg: &LadrcConfig) -> Self {
        Design {
            family: Family::Ladrc,
            gains: vec![cfg.w_c, cfg.w_o, cfg.b0.abs()],
        }
    }

    /// The PID of `cfg` as a design: `[Kp, Ki, Kd, N]` with `N = Kd / (Kp Tf)`.
    pub fn of_pid(cfg: &PidConfig) -> Self {
        Design {
            family: Family::Pid,
            gains: vec![cfg.kp, cfg.ki, cfg.kd, cfg.kd / (cfg.kp * cfg.tf)],
        }
    }

    /// The modified ADRC's specification (only for [`Family::Madrc`]): `base` (a scenario's,
    /// for its order, limits and discretisation) with this design's gamma, K0 and w0.
    pub fn madrc_spec_from(&self, base: &ControllerSpec) -> ControllerSpec {
        let mut spec = base.clone();
        spec.gamma = self.gains[0];
        spec.k0 = self.gains[1];
        spec.observer = Observer::Bandwidth(self.gains[2]);
        spec
    }

    /// The LADRC configuration (only for [`Family::Ladrc`]); b0 takes the sign `b_sign` of b.
    pub fn ladrc_config_for(&self, b_sign: f64, limits: Limits) -> LadrcConfig {
        LadrcConfig {
            b0: self.gains[2] * b_sign.signum(),
            w_c: self.gains[0],
            w_o: self.gains[1],
            feedforward: true,
            limits,
        }
    }

    /// The PID configuration (only for [`Family::Pid`]): derivative filter `Tf = Td / N`
    /// (1 s, unused, without a derivative), back-calculation with the tracking time
    /// `Tt = sqrt(Ti Td)` (Astrom and Hagglund), `Tt = Ti` for a PI, none without an integrator.
    pub fn pid_config_for(&self, limits: Limits) -> PidConfig {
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
            limits,
        }
    }

    /// Discretises the design at `ts` [s]: `base` gives the order, limits and discretisation
    /// (and the modified ADRC's other settings), `b_sign` the sign of the plant's b.
    pub fn build_with(&self, base: &ControllerSpec, b_sign: f64, ts: f64) -> Result<Built, String> {
        match self.family {
            Family::Madrc => AnyMadrc::build(&self.madrc_spec_from(base), ts).map(Built::Madrc),
            Family::Ladrc => {
                AnyLadrc::build(base.order, &self.ladrc_config_for(b_sign, base.limits), ts)
                    .map(Built::Ladrc)
            }
            Family::Pid => PidController::build(&self.pid_config_for(base.limits), ts)
                .map(Built::Pid)
                .map_err(Into::into),
        }
        .map_err(|e| e.to_string())
    }
}
