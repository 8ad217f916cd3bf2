//! Scenario files: one TOML document describing plant, controller, reference, limits, noise and
//! simulation settings. Unknown fields are rejected. [`Scenario::paper`] is the project's paper
//! scenario, exactly.
//!
//! Two stages, as the user wrote it ([`Scenario`], serde) and validated and built ([`Model`]).

use crate::uncertainty::{Distribution, Interval, ParameterBox, PlantPoint};
use crate::controller::{AnyMadrc, ControllerSpec, Observer, SpecError};
use crate::integrate::Method;
use crate::plant::{DeadZone, EhaPhysical, GainLaw, NthOrderPlant, SwitchedPlant, MAX_ORDER};
use crate::reference::Reference;
use crate::signal::Signal;
use crate::sim::{self, Faults, Measurement, Outcome, Sample, Settings, SimError};
use madrc_core::{Discretization, Limits};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A scenario exactly as written in its TOML file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// The plant.
    pub plant: PlantSection,
    /// The modified ADRC.
    pub controller: ControllerSection,
    /// The reference trajectory y*(t).
    pub reference: Reference,
    /// Sampling, integration and stopping.
    pub simulation: SimulationSection,
    /// Sensor noise and quantisation.
    #[serde(default)]
    pub measurement: MeasurementSection,
    /// Uncertain quantities: intervals for robust analysis, distributions for Monte Carlo.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<UncertaintySection>,
    /// Faults injected into the loop.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub faults: Option<FaultsSection>,
}

/// `[faults]`: sensor and valve faults and plant parameter jumps. All optional.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultsSection {
    /// Measurement delay [samples] (0 ..= 1000).
    #[serde(default)]
    pub delay_samples: usize,
    /// Probability that a sample is lost (the last value held), in [0, 1).
    #[serde(default)]
    pub drop_probability: f64,
    /// Every sample in `[start, end)` [s] is lost.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub drop_interval: Option<[f64; 2]>,
    /// Sensor bias [m].
    #[serde(default)]
    pub sensor_bias: f64,
    /// Time the bias appears [s].
    #[serde(default)]
    pub sensor_bias_time: f64,
    /// The valve holds its command over `[start, end)` [s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub valve_stuck: Option<[f64; 2]>,
    /// The valve is forced to `value` [V] over `[start, end)` [s].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub valve_forced: Option<ValveForced>,
    /// A jump of the plant parameters at `time`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parameter_step: Option<ParameterStep>,
}

/// A forced (saturated) valve episode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValveForced {
    /// Start [s].
    pub start: f64,
    /// End [s].
    pub end: f64,
    /// Valve command during the episode [V].
    pub value: f64,
}

/// A step in b and/or the a_i at `time`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParameterStep {
    /// Time of the jump [s].
    pub time: f64,
    /// b is multiplied by this (> 0) [-].
    #[serde(default = "one")]
    pub b_factor: f64,
    /// Each a_i is multiplied by its factor (n entries) [-].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a_factor: Option<Vec<f64>>,
}

fn one() -> f64 {
    1.0
}

/// `[uncertainty]`: each entry an interval `{ lo, hi, distribution }` (distribution `"uniform"`,
/// `"log_uniform"` or `"normal"`, used by Monte Carlo; analysis uses the ends). Absent entries are
/// certain (nominal).
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UncertaintySection {
    /// Intervals of a0 .. a(n-1) (eq. 1 convention), one per coefficient.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a: Option<Vec<Interval>>,
    /// Interval of b [m/(s^3 V)]; for a valve-flow EHA it scales the valve gain so b(0, v) is the sample.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b: Option<Interval>,
    /// Dead-zone left breakpoint [V].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dead_zone_left: Option<Interval>,
    /// Dead-zone right breakpoint [V].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dead_zone_right: Option<Interval>,
    /// Dead-zone slopes, both with one draw [-].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dead_zone_slope: Option<Interval>,
    /// Dead-zone left slope ml alone [-] (not with `dead_zone_slope`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dead_zone_slope_left: Option<Interval>,
    /// Dead-zone right slope mr alone [-] (not with `dead_zone_slope`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dead_zone_slope_right: Option<Interval>,
    /// Factor on every disturbance term [-].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub disturbance_scale: Option<Interval>,
    /// Measurement noise standard deviation [m].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_std: Option<Interval>,
    /// Initial position y(0) [m].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_position: Option<Interval>,
    /// The whole initial state `[y, y', .., y^(n-1)]` [m, m/s, ..], one interval per component
    /// (not with `initial_position`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_state: Option<Vec<Interval>>,
    /// `[uncertainty.eha]`: the physical EHA parameters, from which a and b(Y, v) follow per run
    /// (needs `[plant.eha]`; not with `a` or `b`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eha: Option<EhaUncertainty>,
}

/// `[uncertainty.eha]`: intervals of the physical parameters (SI, as in `[plant.eha]`); absent
/// ones stay nominal.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EhaUncertainty {
    /// Effective bulk modulus be [Pa].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bulk_modulus: Option<Interval>,
    /// Total actuator volume Vt [m^3].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub volume: Option<Interval>,
    /// Total leakage coefficient Ctl [m^3/(s Pa)].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leakage: Option<Interval>,
    /// Load mass m [kg].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass: Option<Interval>,
    /// Load spring k [N/m].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spring: Option<Interval>,
    /// Load damper c [N s/m].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damper: Option<Interval>,
    /// Piston area A [m^2].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub area: Option<Interval>,
    /// Supply pressure Ps [Pa].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub supply_pressure: Option<Interval>,
    /// Valve flow gain Kv [m^3/(s V sqrt(Pa))].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub valve_gain: Option<Interval>,
}

impl EhaUncertainty {
    /// `(name, interval)` in the order of [`EhaPhysical`]'s fields.
    pub fn fields(&self) -> [(&'static str, Option<&Interval>); 9] {
        let ivs = [
            &self.bulk_modulus,
            &self.volume,
            &self.leakage,
            &self.mass,
            &self.spring,
            &self.damper,
            &self.area,
            &self.supply_pressure,
            &self.valve_gain,
        ];
        std::array::from_fn(|k| (EhaPhysical::FIELDS[k].0, ivs[k].as_ref()))
    }

    /// A physical set from `nominal` with the parameter of each given interval replaced by
    /// `pick(name, interval)`.
    pub fn apply(
        &self,
        nominal: &EhaPhysical,
        mut pick: impl FnMut(&'static str, &Interval) -> f64,
    ) -> EhaPhysical {
        let mut p = *nominal;
        for (name, iv) in self.fields() {
            if let Some(iv) = iv {
                let x = pick(name, iv);
                if let Some(slot) = p.field_mut(name) {
                    *slot = x;
                }
            }
        }
        p
    }
}

/// `[plant]`: either `a` and `b` given directly, or an `[plant.eha]` table of physical parameters
/// from which a = [a0, a1, a2] and b(Y, v) follow (the project's EHA model).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    /// Order n of the plant (1 ..= 8); 3 for the EHA.
    pub order: usize,
    /// `[a0, .., a(n-1)]` of eq. (1): `y^(n) = -a0 y - .. - a(n-1) y^(n-1) + g + b DZ(u)` [1/s^(n-i)].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a: Option<Vec<f64>>,
    /// Constant control gain b [units of y^(n) per V; m/(s^3 V) for the EHA].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b: Option<f64>,
    /// `"valve_flow"` (b(Y, v) from the orifice law, default with `eha`) or `"constant"`
    /// (b = b(0, v) with `eha`, or `b`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b_law: Option<GainLawName>,
    /// Initial plant state `[y, y', .., y^(n-1)]` [m, m/s, ..]; zero when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial_state: Option<Vec<f64>>,
    /// Dead-zone between command and valve.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dead_zone: Option<DeadZone>,
    /// Physical EHA parameters (SI).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eha: Option<EhaPhysical>,
    /// Disturbance g(t) of eq. (3), the sum of these terms [units of y^(n)].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub disturbance: Vec<Signal>,
}

/// Name of a gain law in a scenario.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GainLawName {
    /// b constant.
    Constant,
    /// b(Y, v) from the valve-flow law.
    ValveFlow,
}

/// `[controller]`: the modified ADRC (section 4) and its limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSection {
    /// Filter pole gamma [rad/s]: `(s + gamma)^n` gives alpha (eq. 10).
    pub gamma: f64,
    /// Output gain magnitude K0 > 0; `beta = K0 sign(b)` (eq. 31).
    pub k0: f64,
    /// sign(b): 1 or -1 (Assumption 3).
    pub b_sign: f64,
    /// ESO bandwidth w0 [rad/s]: gains placed at `(s + w0)^(n+1)` for A_m as in eq. (17).
    /// Exactly one of `w0` and `observer_gains`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub w0: Option<f64>,
    /// ESO gains `[L1, .., L(n+1)]` used verbatim.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observer_gains: Option<Vec<f64>>,
    /// `"zoh"` (exact zero-order hold, default) or `"euler"` (forward Euler).
    #[serde(default)]
    pub discretization: DiscretizationName,
    /// Upper command limit [V] (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub u_max: Option<f64>,
    /// Lower command limit [V] (absent: `-u_max`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub u_min: Option<f64>,
    /// Rate limit on |u_dot| [V/s] (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_max: Option<f64>,
}

impl ControllerSection {
    /// Algorithm 1's design as a `[controller]` section that a scenario accepts (gains placed by
    /// the rule at its w0). Was `Algorithm1::controller_section` (analysis no longer reads the file
    /// format).
    pub fn from_algorithm1(a: &crate::analysis::paper::Algorithm1) -> Self {
        // 12 significant digits: K0 = l0 a_M / b_m computed as 37400.00000000001 is written
        // as 37400.0 (far below any design tolerance).
        let round = |x: f64| -> f64 { format!("{x:.11e}").parse().unwrap_or(x) };
        ControllerSection {
            gamma: round(a.gamma),
            k0: round(a.k0),
            b_sign: a.beta.signum(),
            w0: Some(round(a.w0)),
            observer_gains: None,
            discretization: Default::default(),
            u_max: None,
            u_min: None,
            rate_max: None,
        }
    }
}

/// Name of a discretisation in a scenario.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DiscretizationName {
    /// Exact zero-order hold.
    #[default]
    Zoh,
    /// Forward Euler.
    Euler,
}

/// `[simulation]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSection {
    /// Sample time Ts [s].
    pub ts: f64,
    /// Duration [s].
    pub duration: f64,
    /// `"rk4"` (fixed step, default) or `"dopri5"` (adaptive).
    #[serde(default)]
    pub integrator: IntegratorName,
    /// RK4 steps per sample (default 10).
    #[serde(default = "default_substeps")]
    pub substeps: usize,
    /// Dopri5 relative tolerance (default 1e-8).
    #[serde(default = "default_rtol")]
    pub rtol: f64,
    /// Dopri5 absolute tolerance (default 1e-12) [state units].
    #[serde(default = "default_atol")]
    pub atol: f64,
    /// The run stops as diverged when |y| exceeds this [m] (default 1).
    #[serde(default = "default_bound")]
    pub divergence_bound: f64,
    /// Arithmetic of the controller: `"f64"` (default) or `"f32"`.
    #[serde(default)]
    pub precision: Precision,
}

fn default_substeps() -> usize {
    10
}
fn default_rtol() -> f64 {
    1e-8
}
fn default_atol() -> f64 {
    1e-12
}
fn default_bound() -> f64 {
    1.0
}

/// Integrator name in a scenario.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntegratorName {
    /// Fixed-step RK4.
    #[default]
    Rk4,
    /// Adaptive Dormand-Prince 5(4).
    Dopri5,
}

/// Controller arithmetic.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    /// Double precision.
    #[default]
    F64,
    /// Single precision (as on a microcontroller FPU).
    F32,
}

/// `[measurement]`.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasurementSection {
    /// Standard deviation of Gaussian noise on y [m].
    #[serde(default)]
    pub noise_std: f64,
    /// Sensor quantisation step [m] (0 = none).
    #[serde(default)]
    pub quantization: f64,
    /// Noise seed.
    #[serde(default)]
    pub seed: u64,
}

/// A field that failed validation: its dotted path, its value and what is allowed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("field `{field}` = {value}: {allowed}")]
pub struct FieldError {
    /// Dotted path, e.g. `controller.w0`.
    pub field: String,
    /// The value as written.
    pub value: String,
    /// What is allowed.
    pub allowed: String,
}

fn invalid(
    field: impl Into<String>,
    value: impl std::fmt::Display,
    allowed: impl Into<String>,
) -> FieldError {
    // A number is shown with its shortest round-trip digits, in exponent form when plain
    // notation would be long (1e-300, 1e102).
    let value = value.to_string();
    let value = match value.parse::<f64>() {
        Ok(x) if value.len() > 17 => madrc_core::error::Shown(x).to_string(),
        _ => value,
    };
    FieldError {
        field: field.into(),
        value,
        allowed: allowed.into(),
    }
}

/// Loading a scenario file failed.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{path}: cannot read: {cause}")]
    Io {
        /// File.
        path: String,
        /// Cause (shown in the message, not chained again).
        cause: std::io::Error,
    },
    /// Malformed TOML, an unknown field or a wrong type (the message has line and column).
    #[error("{path}: {message}")]
    Parse {
        /// File.
        path: String,
        /// Parser's message.
        message: String,
    },
    /// A value out of range.
    #[error("{path}: {error}")]
    Invalid {
        /// File.
        path: String,
        /// The field.
        error: FieldError,
    },
}

/// A validated scenario, ready to run.
#[derive(Clone, Debug)]
pub struct Model {
    /// Plant.
    pub plant: NthOrderPlant,
    /// Controller configuration.
    pub controller: ControllerSpec,
    /// Reference.
    pub reference: Reference,
    /// Simulation settings.
    pub settings: Settings,
    /// Initial plant state.
    pub x0: Vec<f64>,
    /// Controller arithmetic.
    pub precision: Precision,
    /// The plant after a parameter jump, and the jump time [s].
    pub plant_after: Option<(NthOrderPlant, f64)>,
    /// The physical parameters the plant was derived from, when `[plant.eha]` gave them.
    pub physical: Option<EhaPhysical>,
}

impl Scenario {
    /// The paper scenario: the EHA with the default physical set and the +-0.05 V dead-zone, the
    /// paper's gains (gamma = 15, K0 = 2.7, published L), Ts = 1 ms with ZOH, RK4 with 10 substeps,
    /// eq. (57) for 60 s from rest. The +-10 V valve limit is set; it is never reached.
    pub fn paper() -> Self {
        Scenario {
            plant: PlantSection {
                order: 3,
                a: None,
                b: None,
                b_law: Some(GainLawName::ValveFlow),
                initial_state: Some(vec![0.0; 3]),
                dead_zone: Some(DeadZone::paper()),
                eha: Some(EhaPhysical::default()),
                disturbance: Vec::new(),
            },
            controller: ControllerSection {
                gamma: 15.0,
                k0: 2.7,
                b_sign: 1.0,
                w0: None,
                observer_gains: Some(vec![400.0, 6.0e4, 4.0e6, 1.0e8]),
                discretization: DiscretizationName::Zoh,
                u_max: Some(10.0),
                u_min: Some(-10.0),
                rate_max: None,
            },
            reference: Reference::paper(),
            simulation: SimulationSection {
                ts: 1e-3,
                duration: 60.0,
                integrator: IntegratorName::Rk4,
                substeps: 10,
                rtol: default_rtol(),
                atol: default_atol(),
                divergence_bound: default_bound(),
                precision: Precision::F64,
            },
            measurement: MeasurementSection::default(),
            uncertainty: None,
            faults: None,
        }
    }

    /// The paper scenario with `[uncertainty]`: each a_i within +-20 % and b in [50, 200]
    /// (log-uniform), as used for robust analysis and Monte Carlo.
    pub fn paper_uncertain() -> Self {
        let mut s = Self::paper();
        let a = EhaPhysical::default().coefficients();
        s.uncertainty = Some(UncertaintySection {
            a: Some(
                a.iter()
                    .map(|&x| Interval {
                        lo: 0.8 * x,
                        hi: 1.2 * x,
                        distribution: Distribution::Uniform,
                    })
                    .collect(),
            ),
            b: Some(Interval {
                lo: 50.0,
                hi: 200.0,
                distribution: Distribution::LogUniform,
            }),
            ..UncertaintySection::default()
        });
        s
    }

    /// Parses TOML text; `path` only names the source in errors.
    pub fn from_toml(text: &str, path: &str) -> Result<Self, ScenarioError> {
        toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: path.to_string(),
            message: e.to_string().trim_end().to_string(),
        })
    }

    /// Reads, parses and validates a scenario file.
    pub fn load(path: &Path) -> Result<(Self, Model), ScenarioError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|cause| ScenarioError::Io {
            path: p.clone(),
            cause,
        })?;
        let s = Self::from_toml(&text, &p)?;
        let m = s
            .build()
            .map_err(|error| ScenarioError::Invalid { path: p, error })?;
        Ok((s, m))
    }

    /// The scenario as TOML that [`Scenario::from_toml`] accepts unchanged.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a scenario always serialises to TOML")
    }

    /// Validates every field and builds the plant, controller and settings.
    pub fn build(&self) -> Result<Model, FieldError> {
        let p = &self.plant;
        let n = p.order;
        if !(1..=MAX_ORDER).contains(&n) {
            return Err(invalid(
                "plant.order",
                n,
                format!("an integer in 1 ..= {MAX_ORDER}"),
            ));
        }
        let plant = if let Some(eha) = &p.eha {
            if n != 3 {
                return Err(invalid("plant.order", n, "3 when [plant.eha] is given"));
            }
            if p.a.is_some() {
                return Err(invalid(
                    "plant.a",
                    "[..]",
                    "absent when [plant.eha] is given (a follows from it)",
                ));
            }
            if let Some(b) = p.b {
                return Err(invalid(
                    "plant.b",
                    b,
                    "absent when [plant.eha] is given (b follows from it)",
                ));
            }
            for ((name, _), v) in EhaPhysical::FIELDS.iter().zip(eha.values()) {
                if !(v.is_finite() && v > 0.0) {
                    return Err(invalid(format!("plant.eha.{name}"), v, "finite and > 0"));
                }
            }
            match p.b_law.unwrap_or(GainLawName::ValveFlow) {
                GainLawName::ValveFlow => NthOrderPlant::eha(*eha),
                GainLawName::Constant => {
                    NthOrderPlant::new(&eha.coefficients(), GainLaw::Constant(eha.gain_at_rest()))
                }
            }
        } else {
            let a = p.a.as_ref().ok_or_else(|| {
                invalid(
                    "plant.a",
                    "(missing)",
                    "a list of n numbers, or a [plant.eha] table",
                )
            })?;
            if a.len() != n {
                return Err(invalid(
                    "plant.a",
                    format!("{a:?}"),
                    format!("exactly plant.order = {n} numbers"),
                ));
            }
            if let Some(i) = a.iter().position(|v| !v.is_finite()) {
                return Err(invalid(format!("plant.a[{i}]"), a[i], "a finite number"));
            }
            let b = p.b.ok_or_else(|| {
                invalid(
                    "plant.b",
                    "(missing)",
                    "a finite non-zero number, or a [plant.eha] table",
                )
            })?;
            if !b.is_finite() || b == 0.0 {
                return Err(invalid("plant.b", b, "a finite non-zero number"));
            }
            if p.b_law == Some(GainLawName::ValveFlow) {
                return Err(invalid(
                    "plant.b_law",
                    "valve_flow",
                    "\"constant\" unless [plant.eha] is given",
                ));
            }
            NthOrderPlant::new(a, GainLaw::Constant(b))
        };
        let mut plant = plant;
        if let Some(dz) = p.dead_zone {
            for (name, v) in [("left", dz.left), ("right", dz.right)] {
                if !v.is_finite() {
                    return Err(invalid(
                        format!("plant.dead_zone.{name}"),
                        v,
                        "a finite number [V]",
                    ));
                }
            }
            if dz.left > dz.right {
                return Err(invalid(
                    "plant.dead_zone.left",
                    dz.left,
                    format!("<= plant.dead_zone.right = {}", dz.right),
                ));
            }
            for (name, v) in [
                ("slope_left", dz.slope_left),
                ("slope_right", dz.slope_right),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(invalid(
                        format!("plant.dead_zone.{name}"),
                        v,
                        "finite and > 0",
                    ));
                }
            }
            plant = plant.with_dead_zone(dz);
        }
        for (i, term) in p.disturbance.iter().enumerate() {
            for (name, v) in term.fields() {
                if !v.is_finite() {
                    return Err(invalid(
                        format!("plant.disturbance[{i}].{name}"),
                        v,
                        "a finite number",
                    ));
                }
            }
        }
        plant = plant.with_disturbance(p.disturbance.clone());
        let x0 = match &p.initial_state {
            None => vec![0.0; n],
            Some(x) if x.len() != n => {
                return Err(invalid(
                    "plant.initial_state",
                    format!("{x:?}"),
                    format!("exactly plant.order = {n} numbers"),
                ))
            }
            Some(x) => {
                if let Some(i) = x.iter().position(|v| !v.is_finite()) {
                    return Err(invalid(
                        format!("plant.initial_state[{i}]"),
                        x[i],
                        "a finite number",
                    ));
                }
                x.clone()
            }
        };

        let c = &self.controller;
        positive("controller.gamma", c.gamma)?;
        positive("controller.k0", c.k0)?;
        if c.b_sign != 1.0 && c.b_sign != -1.0 {
            return Err(invalid("controller.b_sign", c.b_sign, "1 or -1"));
        }
        let observer = match (&c.w0, &c.observer_gains) {
            (Some(w0), None) => {
                positive("controller.w0", *w0)?;
                Observer::Bandwidth(*w0)
            }
            (None, Some(l)) => {
                if l.len() != n + 1 {
                    return Err(invalid(
                        "controller.observer_gains",
                        format!("{l:?}"),
                        format!("exactly n + 1 = {} numbers", n + 1),
                    ));
                }
                if let Some(i) = l.iter().position(|v| !v.is_finite()) {
                    return Err(invalid(
                        format!("controller.observer_gains[{i}]"),
                        l[i],
                        "a finite number",
                    ));
                }
                Observer::Explicit(l.clone())
            }
            (Some(_), Some(_)) => {
                return Err(invalid(
                    "controller.w0",
                    "(given)",
                    "absent when controller.observer_gains is given",
                ))
            }
            (None, None) => {
                return Err(invalid(
                    "controller.w0",
                    "(missing)",
                    "w0 [rad/s] or observer_gains is required",
                ))
            }
        };
        let u_max = c.u_max.unwrap_or(f64::INFINITY);
        let u_min = c.u_min.unwrap_or(-u_max);
        if u_max.is_nan() || u_max <= 0.0 && c.u_min.is_none() {
            return Err(invalid("controller.u_max", u_max, "> 0 (inf allowed)"));
        }
        // u starts at 0 (eq. 21 integrates u_dot from rest): 0 must be a command the valve
        // may hold.
        if u_max < 0.0 {
            return Err(invalid(
                "controller.u_max",
                u_max,
                ">= 0 (u starts at 0, which must lie in [u_min, u_max])",
            ));
        }
        if u_min > 0.0 {
            return Err(invalid(
                "controller.u_min",
                u_min,
                "<= 0 (u starts at 0, which must lie in [u_min, u_max])",
            ));
        }
        if u_min.is_nan() || u_min >= u_max {
            return Err(invalid(
                "controller.u_min",
                u_min,
                format!("< controller.u_max = {u_max}"),
            ));
        }
        let rate_max = c.rate_max.unwrap_or(f64::INFINITY);
        if rate_max.is_nan() || rate_max <= 0.0 {
            return Err(invalid(
                "controller.rate_max",
                rate_max,
                "> 0 [V/s] (inf allowed)",
            ));
        }
        let spec = ControllerSpec {
            order: n,
            gamma: c.gamma,
            k0: c.k0,
            b_sign: c.b_sign,
            observer,
            limits: Limits {
                u_min,
                u_max,
                rate_max,
            },
            discretization: match c.discretization {
                DiscretizationName::Zoh => Discretization::ZeroOrderHold,
                DiscretizationName::Euler => Discretization::ForwardEuler,
            },
        };

        validate_reference(&self.reference)?;

        let s = &self.simulation;
        positive("simulation.ts", s.ts)?;
        positive("simulation.duration", s.duration)?;
        if s.duration < s.ts {
            return Err(invalid(
                "simulation.duration",
                s.duration,
                format!(">= simulation.ts = {}", s.ts),
            ));
        }
        if s.duration / s.ts > 1.0e9 {
            return Err(invalid(
                "simulation.duration",
                s.duration,
                "at most 1e9 samples (duration / ts)",
            ));
        }
        positive("simulation.divergence_bound", s.divergence_bound)?;
        let method = match s.integrator {
            IntegratorName::Rk4 => {
                if !(1..=10_000).contains(&s.substeps) {
                    return Err(invalid(
                        "simulation.substeps",
                        s.substeps,
                        "an integer in 1 ..= 10000",
                    ));
                }
                Method::Rk4 {
                    substeps: s.substeps,
                }
            }
            IntegratorName::Dopri5 => {
                if !(s.rtol.is_finite() && s.rtol >= 1e-14 && s.rtol < 1.0) {
                    return Err(invalid("simulation.rtol", s.rtol, "in [1e-14, 1)"));
                }
                positive("simulation.atol", s.atol)?;
                Method::Dopri5 {
                    rtol: s.rtol,
                    atol: s.atol,
                }
            }
        };
        let m = &self.measurement;
        if !(m.noise_std.is_finite() && m.noise_std >= 0.0) {
            return Err(invalid(
                "measurement.noise_std",
                m.noise_std,
                "finite and >= 0 [m]",
            ));
        }
        if m.seed > i64::MAX as u64 {
            return Err(invalid(
                "measurement.seed",
                m.seed,
                "0 ..= 9223372036854775807 (a TOML integer)",
            ));
        }
        if !(m.quantization.is_finite() && m.quantization >= 0.0) {
            return Err(invalid(
                "measurement.quantization",
                m.quantization,
                "finite and >= 0 [m]",
            ));
        }
        let (faults, plant_after) = match &self.faults {
            None => (Faults::default(), None),
            Some(f) => build_faults(f, &plant)?,
        };
        let settings = Settings {
            ts: s.ts,
            duration: s.duration,
            method,
            divergence_bound: s.divergence_bound,
            measurement: Measurement {
                noise_std: m.noise_std,
                quantization: m.quantization,
                seed: m.seed,
            },
            faults,
        };
        if let Some(u) = &self.uncertainty {
            validate_uncertainty(u, n, self.plant.eha.is_some())?;
        }
        // Any remaining design failure (e.g. a discretisation overflowing, or coefficients beyond
        // the range of f32 when that is the precision) names its parameter.
        let refused = |e: SpecError| match e {
            SpecError::Design(d) => invalid(
                format!("controller.{}", d.param()),
                madrc_core::error::Shown(d.value()),
                d.allowed(),
            ),
            other => invalid("controller", other, "a buildable design"),
        };
        AnyMadrc::<f64>::build(&spec, s.ts).map_err(refused)?;
        if s.precision == Precision::F32 {
            AnyMadrc::<f32>::build(&spec, s.ts).map_err(|e| {
                let mut f = refused(e);
                // The design as a whole does not fit f32: no single field is at fault.
                f.field = "controller".into();
                f.allowed = "a design whose discrete coefficients fit in f32 (simulation.precision = \"f32\")".into();
                f
            })?;
        }
        Ok(Model {
            plant,
            controller: spec,
            reference: self.reference.clone(),
            settings,
            x0,
            precision: s.precision,
            plant_after,
            physical: self.plant.eha,
        })
    }
}

fn time_window(field: &str, w: [f64; 2]) -> Result<(f64, f64), FieldError> {
    if !(w[0].is_finite() && w[1].is_finite() && w[0] >= 0.0 && w[0] <= w[1]) {
        return Err(invalid(
            field,
            format!("{w:?}"),
            "[start, end] [s] with 0 <= start <= end, finite",
        ));
    }
    Ok((w[0], w[1]))
}

fn build_faults(
    f: &FaultsSection,
    plant: &NthOrderPlant,
) -> Result<(Faults, Option<(NthOrderPlant, f64)>), FieldError> {
    if f.delay_samples > crate::sim::MAX_DELAY {
        return Err(invalid(
            "faults.delay_samples",
            f.delay_samples,
            format!("0 ..= {}", crate::sim::MAX_DELAY),
        ));
    }
    if !(0.0..1.0).contains(&f.drop_probability) {
        return Err(invalid(
            "faults.drop_probability",
            f.drop_probability,
            "in [0, 1)",
        ));
    }
    if !f.sensor_bias.is_finite() {
        return Err(invalid(
            "faults.sensor_bias",
            f.sensor_bias,
            "a finite number [m]",
        ));
    }
    if !(f.sensor_bias_time.is_finite() && f.sensor_bias_time >= 0.0) {
        return Err(invalid(
            "faults.sensor_bias_time",
            f.sensor_bias_time,
            "finite and >= 0 [s]",
        ));
    }
    let drop_interval = f
        .drop_interval
        .map(|w| time_window("faults.drop_interval", w))
        .transpose()?;
    let valve_stuck = f
        .valve_stuck
        .map(|w| time_window("faults.valve_stuck", w))
        .transpose()?;
    let valve_forced = match f.valve_forced {
        None => None,
        Some(v) => {
            let (a, b) = time_window("faults.valve_forced.start", [v.start, v.end])?;
            if !v.value.is_finite() {
                return Err(invalid(
                    "faults.valve_forced.value",
                    v.value,
                    "a finite number [V]",
                ));
            }
            Some((a, b, v.value))
        }
    };
    let after = match &f.parameter_step {
        None => None,
        Some(p) => {
            if !(p.time.is_finite() && p.time >= 0.0) {
                return Err(invalid(
                    "faults.parameter_step.time",
                    p.time,
                    "finite and >= 0 [s]",
                ));
            }
            if !(p.b_factor.is_finite() && p.b_factor > 0.0) {
                return Err(invalid(
                    "faults.parameter_step.b_factor",
                    p.b_factor,
                    "finite and > 0",
                ));
            }
            let mut a = plant.a().to_vec();
            if let Some(fa) = &p.a_factor {
                if fa.len() != a.len() {
                    return Err(invalid(
                        "faults.parameter_step.a_factor",
                        format!("{fa:?}"),
                        format!("exactly plant.order = {} numbers", a.len()),
                    ));
                }
                for (i, (ai, fi)) in a.iter_mut().zip(fa).enumerate() {
                    if !fi.is_finite() {
                        return Err(invalid(
                            format!("faults.parameter_step.a_factor[{i}]"),
                            fi,
                            "a finite number",
                        ));
                    }
                    *ai *= fi;
                }
            }
            let b = plant.b_nominal() * p.b_factor;
            Some((plant.with_a(&a).with_b(b), p.time))
        }
    };
    Ok((
        Faults {
            delay_samples: f.delay_samples,
            drop_probability: f.drop_probability,
            drop_interval,
            sensor_bias: f.sensor_bias,
            sensor_bias_time: f.sensor_bias_time,
            valve_stuck,
            valve_forced,
        },
        after,
    ))
}

fn validate_interval(field: &str, i: &Interval) -> Result<(), FieldError> {
    for (end, v) in [("lo", i.lo), ("hi", i.hi)] {
        if !v.is_finite() {
            return Err(invalid(format!("{field}.{end}"), v, "a finite number"));
        }
    }
    if i.lo > i.hi {
        return Err(invalid(
            format!("{field}.lo"),
            i.lo,
            format!("<= {field}.hi = {}", i.hi),
        ));
    }
    if i.distribution == Distribution::LogUniform && i.lo <= 0.0 {
        return Err(invalid(
            format!("{field}.lo"),
            i.lo,
            "> 0 for a log_uniform distribution",
        ));
    }
    Ok(())
}

fn validate_uncertainty(
    u: &UncertaintySection,
    n: usize,
    physical: bool,
) -> Result<(), FieldError> {
    let one_of = |a: (&str, bool), b: (&str, bool)| {
        if a.1 && b.1 {
            Err(invalid(
                a.0,
                format!("given with {}", b.0),
                format!("one of {} and {}", a.0, b.0),
            ))
        } else {
            Ok(())
        }
    };
    one_of(
        ("uncertainty.dead_zone_slope", u.dead_zone_slope.is_some()),
        (
            "uncertainty.dead_zone_slope_left/right",
            u.dead_zone_slope_left.is_some() || u.dead_zone_slope_right.is_some(),
        ),
    )?;
    one_of(
        ("uncertainty.initial_position", u.initial_position.is_some()),
        ("uncertainty.initial_state", u.initial_state.is_some()),
    )?;
    // One interval per plant coefficient or state component.
    let per_component = |field: &str, ivs: &Option<Vec<Interval>>| {
        let Some(ivs) = ivs else { return Ok(()) };
        if ivs.len() != n {
            return Err(invalid(
                field,
                format!("{} intervals", ivs.len()),
                format!("exactly plant.order = {n}"),
            ));
        }
        for (i, iv) in ivs.iter().enumerate() {
            validate_interval(&format!("{field}[{i}]"), iv)?;
        }
        Ok(())
    };
    per_component("uncertainty.initial_state", &u.initial_state)?;
    per_component("uncertainty.a", &u.a)?;
    if let Some(e) = &u.eha {
        if !physical {
            return Err(invalid(
                "uncertainty.eha",
                "given",
                "only with a [plant.eha] table of physical parameters",
            ));
        }
        one_of(
            ("uncertainty.eha", true),
            (
                "uncertainty.a or uncertainty.b",
                u.a.is_some() || u.b.is_some(),
            ),
        )?;
        for (name, iv) in e.fields() {
            let Some(iv) = iv else { continue };
            let field = format!("uncertainty.eha.{name}");
            validate_interval(&field, iv)?;
            // As for [plant.eha]: every parameter is positive.
            if iv.lo <= 0.0 {
                return Err(invalid(format!("{field}.lo"), iv.lo, "> 0"));
            }
        }
    }
    let named = [
        ("uncertainty.b", &u.b),
        ("uncertainty.dead_zone_left", &u.dead_zone_left),
        ("uncertainty.dead_zone_right", &u.dead_zone_right),
        ("uncertainty.dead_zone_slope", &u.dead_zone_slope),
        ("uncertainty.dead_zone_slope_left", &u.dead_zone_slope_left),
        (
            "uncertainty.dead_zone_slope_right",
            &u.dead_zone_slope_right,
        ),
        ("uncertainty.disturbance_scale", &u.disturbance_scale),
        ("uncertainty.noise_std", &u.noise_std),
        ("uncertainty.initial_position", &u.initial_position),
    ];
    for (f, iv) in named {
        if let Some(iv) = iv {
            validate_interval(f, iv)?;
        }
    }
    if let Some(b) = &u.b {
        if b.lo <= 0.0 {
            return Err(invalid(
                "uncertainty.b.lo",
                b.lo,
                "> 0 (the sign of b is known: give |b|)",
            ));
        }
    }
    for (f, iv) in [
        ("uncertainty.dead_zone_slope", &u.dead_zone_slope),
        ("uncertainty.dead_zone_slope_left", &u.dead_zone_slope_left),
        (
            "uncertainty.dead_zone_slope_right",
            &u.dead_zone_slope_right,
        ),
        ("uncertainty.noise_std", &u.noise_std),
    ] {
        if let Some(iv) = iv {
            let slope = f.contains("slope");
            if iv.lo < 0.0 || (slope && iv.lo == 0.0) {
                return Err(invalid(
                    format!("{f}.lo"),
                    iv.lo,
                    if slope { "> 0" } else { ">= 0" },
                ));
            }
        }
    }
    Ok(())
}

fn positive(field: &str, v: f64) -> Result<(), FieldError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(invalid(field, v, "finite and > 0"))
    }
}

fn validate_reference(r: &Reference) -> Result<(), FieldError> {
    if let Reference::Polynomial { coefficients } = r {
        if coefficients.is_empty() {
            return Err(invalid(
                "reference.coefficients",
                "[]",
                "at least one number",
            ));
        }
    }
    if let Reference::SmoothStep { duration, .. } = r {
        positive("reference.duration", *duration)?;
    }
    for (name, v) in r.fields() {
        if !v.is_finite() {
            return Err(invalid(format!("reference.{name}"), v, "a finite number"));
        }
    }
    Ok(())
}

impl Model {
    /// The linearised plant's parameter box: the scenario's intervals for a and b, or points at
    /// the nominal values. With `[uncertainty.eha]`, the smallest box holding a and b(0, v) of
    /// every physical set in the given intervals: each a_i and b is monotone in every (positive)
    /// parameter, so its extremes lie at corners of the physical box, which
    /// [`Model::physical_points`] with two values per parameter enumerates.
    /// The box is then a superset of the reachable (correlated) set: stability over it suffices.
    pub fn parameter_box(&self, uncertainty: Option<&UncertaintySection>) -> ParameterBox {
        // g = 2: the corners alone.
        if let Some(corners) = self.physical_points(uncertainty, 2) {
            let hull = |f: &dyn Fn(&PlantPoint) -> f64| {
                let (lo, hi) = crate::metrics::extent(corners.iter().map(f));
                Interval {
                    lo,
                    hi,
                    distribution: Distribution::Uniform,
                }
            };
            return ParameterBox {
                a: (0..3).map(|i| hull(&|p| p.a[i])).collect(),
                b: hull(&|p| p.b),
            };
        }
        let a_nom = self.plant.a();
        let a = match uncertainty.and_then(|u| u.a.clone()) {
            Some(a) => a,
            None => a_nom.iter().map(|&x| Interval::point(x)).collect(),
        };
        // `[uncertainty] b` is an interval of |b| (the sign is known); the box holds signed b.
        let b_nom = self.plant.b_nominal();
        let b = match uncertainty.and_then(|u| u.b) {
            Some(iv) if b_nom < 0.0 => Interval {
                lo: -iv.hi,
                hi: -iv.lo,
                distribution: iv.distribution,
            },
            Some(iv) => iv,
            None => Interval::point(b_nom),
        };
        ParameterBox { a, b }
    }

    /// With `[uncertainty.eha]`, the physical parameter sets at the corners of its intervals and
    /// on a grid of `g` values per uncertain parameter (g the largest with g^k <= `max_points`,
    /// k parameters, at least 2), each mapped to its a and b(0, v); `None` without it.
    pub fn physical_points(
        &self,
        uncertainty: Option<&UncertaintySection>,
        max_points: usize,
    ) -> Option<Vec<PlantPoint>> {
        let e = uncertainty?.eha.as_ref()?;
        let nominal = self.physical?;
        let k = e.fields().iter().filter(|(_, iv)| iv.is_some()).count() as u32;
        let mut g = 2usize;
        // With no parameter given (k = 0) the one point is the nominal set.
        while k > 0 && (g + 1).checked_pow(k).is_some_and(|t| t <= max_points) {
            g += 1;
        }
        let total = g.pow(k);
        Some(
            (0..total)
                .map(|idx| {
                    let mut r = idx;
                    let p = e.apply(&nominal, |_, iv| {
                        let i = r % g;
                        r /= g;
                        // The ends exactly, whatever the distribution's spacing.
                        match i {
                            0 => iv.lo,
                            i if i == g - 1 => iv.hi,
                            i => iv.at(i as f64 / (g - 1) as f64),
                        }
                    });
                    // |b|, as in the boxes of a and b.
                    PlantPoint {
                        a: p.coefficients().to_vec(),
                        b: p.gain_at_rest(),
                    }
                })
                .collect(),
        )
    }

    /// Runs the scenario in its precision, calling `sink` with every sample.
    pub fn run(&self, sink: impl FnMut(&Sample)) -> Result<Outcome, SimError> {
        match self.precision {
            Precision::F64 => self.run_as::<f64>(sink),
            Precision::F32 => self.run_as::<f32>(sink),
        }
    }

    /// Runs with the controller in arithmetic `T`.
    pub fn run_as<T: num_traits::Float + Send + Sync>(
        &self,
        sink: impl FnMut(&Sample),
    ) -> Result<Outcome, SimError> {
        let ctrl = AnyMadrc::<T>::build(&self.controller, self.settings.ts)
            .map_err(|e| SimError::Design(e.to_string()))?;
        if let Some((after, time)) = &self.plant_after {
            let sw = SwitchedPlant {
                before: &self.plant,
                after,
                time: *time,
            };
            return sim::simulate(&sw, &ctrl, &self.reference, &self.settings, &self.x0, sink);
        }
        sim::simulate(
            &self.plant,
            &ctrl,
            &self.reference,
            &self.settings,
            &self.x0,
            sink,
        )
    }
}
