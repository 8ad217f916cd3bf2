//! The scenario file's sections exactly as written (serde): names, defaults and units.

use super::*;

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

pub(super) fn one() -> f64 {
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
    /// `[uncertainty.fmu]`: Real parameters of the plant FMU by name (needs `[plant.fmu]`),
    /// drawn per run and set as start values (their units are the FMU's).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub fmu: std::collections::BTreeMap<String, Interval>,
    /// `[uncertainty.valve_cylinder]`: parameters of `[plant.valve_cylinder]` by field name
    /// (SI, as there), drawn per run.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub valve_cylinder: std::collections::BTreeMap<String, Interval>,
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
    /// The simulated plant given as an FMI 2.0 co-simulation FMU instead of eq. (1) / (3); `a`
    /// and `b` (or `[plant.eha]`) stay the nominal model the controller's analysis reads.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fmu: Option<FmuSection>,
    /// The simulated plant is the valve-controlled cylinder of these physical parameters
    /// (every field optional, defaults in `docs/VALVE-CYLINDER.md`); the controller's analysis
    /// and design read its eq. (1) reduction at the operating point. Needs `order = 3` and
    /// `[simulation] integrator = "esdirk34"`; not with `a`, `b`, `eha`, `dead_zone` (the
    /// overlap is the valve's own), `disturbance` (the load force is) or `fmu`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub valve_cylinder: Option<crate::model::valve_cylinder::ValveCylinderParams>,
}

/// `[plant.fmu]`: a plant FMU and the names of its variables.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FmuSection {
    /// The FMU file, relative to the scenario file.
    pub path: String,
    /// The Real input that receives the valve command u [V] (default `"u"`).
    #[serde(default = "default_fmu_input")]
    pub input: String,
    /// The Real output that is the position y [m] (default `"y"`).
    #[serde(default = "default_fmu_output")]
    pub output: String,
    /// Real variables recorded as the state `[y, y', ..]` (optional).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub state: Vec<String>,
    /// Start values of Real parameters or inputs, by name, set before initialisation.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub start: std::collections::BTreeMap<String, f64>,
    /// Wall-clock limit of one FMI call (a step, the initialisation) [s], default 60: an FMU
    /// that does not return within it ends the process with exit 1, naming the call and the
    /// time (FMI 2.0 gives no way to interrupt a call). 0.001 to 86400.
    #[serde(default = "default_step_timeout")]
    pub step_timeout: f64,
}

/// Default of `[plant.fmu] step_timeout` [s].
pub const DEFAULT_STEP_TIMEOUT: f64 = 60.0;

fn default_step_timeout() -> f64 {
    DEFAULT_STEP_TIMEOUT
}

fn default_fmu_input() -> String {
    "u".into()
}

fn default_fmu_output() -> String {
    "y".into()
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

/// `[controller]`: the controller family (by default the modified ADRC of section 4), its gains
/// and its limits.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSection {
    /// Controller family: `"madrc"` (the default: the paper's modified ADRC, fields `gamma` to
    /// `observer_gains`), `"ladrc"` (`wc`, `wo`, `b0`) or `"pid"` (`kp`, `ki`, `kd`, `n`). The
    /// limits and `discretization` apply to each.
    #[serde(default, skip_serializing_if = "Family::is_madrc")]
    pub family: Family,
    /// Filter pole gamma [rad/s]: `(s + gamma)^n` gives alpha (eq. 10). Modified ADRC.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gamma: Option<f64>,
    /// Output gain magnitude K0 > 0; `beta = K0 sign(b)` (eq. 31). Modified ADRC.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k0: Option<f64>,
    /// sign(b): 1 or -1 (Assumption 3). Modified ADRC.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b_sign: Option<f64>,
    /// ESO bandwidth w0 [rad/s]: gains placed at `(s + w0)^(n+1)` for A_m as in eq. (17).
    /// Exactly one of `w0` and `observer_gains`. Modified ADRC.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub w0: Option<f64>,
    /// ESO gains `[L1, .., L(n+1)]` used verbatim. Modified ADRC.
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
    /// PID proportional gain Kp [V/m], > 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kp: Option<f64>,
    /// PID integral gain Ki [V/(m s)], >= 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ki: Option<f64>,
    /// PID derivative gain Kd [V s/m], >= 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kd: Option<f64>,
    /// PID derivative filter N [-], > 0: `Tf = Kd / (Kp N)` (absent: 10).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub n: Option<f64>,
    /// LADRC controller bandwidth w_c [rad/s], > 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wc: Option<f64>,
    /// LADRC observer bandwidth w_o [rad/s], > 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wo: Option<f64>,
    /// LADRC input gain b0 [m/(s^n V)], nonzero, of the sign of b.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b0: Option<f64>,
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
            gamma: Some(round(a.gamma)),
            k0: Some(round(a.k0)),
            b_sign: Some(a.beta.signum()),
            w0: Some(round(a.w0)),
            ..Default::default()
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
    /// `"rk4"` (fixed step, default), `"exponential"` (ETD2RK, for the valve-flow EHA of
    /// eq. (1)), `"exponential3"` (ETD3RK, the same of third order), `"dopri5"` (adaptive) or
    /// `"esdirk34"` (stiff, for `[plant.valve_cylinder]`).
    #[serde(default)]
    pub integrator: IntegratorName,
    /// RK4 (or exponential) steps per sample (default 10), when no `tolerance` is given.
    #[serde(default = "default_substeps")]
    pub substeps: usize,
    /// Position accuracy of the whole run [m] (RK4, exponential and ESDIRK34): for RK4 and the
    /// exponential integrator the substeps are chosen to meet it (a step-doubling estimate on
    /// at most every 64th interval) instead of fixed, and summary.json reports the estimated
    /// global error; for ESDIRK34 it sets the per-state error tolerances
    /// (`stiff::StiffSettings::for_position`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tolerance: Option<f64>,
    /// With `tolerance` (RK4 and the exponential integrators): the accuracy asked is
    /// `max(tolerance, relative_tolerance e_rms)`, `e_rms` the RMS tracking error so far, so
    /// that a loop tracking badly or in a limit cycle (whose position drifts in phase by every
    /// error left) has its metrics kept to this share of their size instead of its position to
    /// `tolerance` at any cost [-] (default 1e-6, the six significant digits `madrc simulate`
    /// prints; 0 for `tolerance` alone).
    #[serde(
        default = "default_relative_tolerance",
        skip_serializing_if = "is_default_relative_tolerance"
    )]
    pub relative_tolerance: f64,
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

pub(super) fn default_substeps() -> usize {
    10
}
pub(super) fn default_relative_tolerance() -> f64 {
    1e-6
}
fn is_default_relative_tolerance(x: &f64) -> bool {
    *x == default_relative_tolerance()
}
pub(super) fn default_rtol() -> f64 {
    1e-8
}
pub(super) fn default_atol() -> f64 {
    1e-12
}
pub(super) fn default_bound() -> f64 {
    1.0
}

/// Integrator name in a scenario.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IntegratorName {
    /// Fixed-step RK4.
    #[default]
    Rk4,
    /// The exponential integrator ETD2RK, exact for the linear part of eq. (1) with the command
    /// held, for the valve-flow EHA (`integrate::Method::Etd2`); a plant of another form (a
    /// disturbance, a constant gain, another order, a parameter jump) is integrated by RK4, and
    /// summary.json names the kernel that ran.
    Exponential,
    /// The exponential integrator ETD3RK (`integrate::Method::Etd3`): as `Exponential`, third
    /// order in the valve-flow root, three square roots a step against two. To 1e-12 m where
    /// ETD2RK needs four substeps; the Monte Carlo's lanes hide its longer chain.
    Exponential3,
    /// Adaptive Dormand-Prince 5(4).
    Dopri5,
    /// diffsol's L-stable ESDIRK34 with error control, for the stiff `[plant.valve_cylinder]`
    /// (to `tolerance`, default 1e-8 m).
    Esdirk34,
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
