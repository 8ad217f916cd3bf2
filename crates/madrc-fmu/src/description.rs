//! The variables of each FMU kind and their `modelDescription.xml` (FMI 2.0, co-simulation).

use madrc::controller::{AnyMadrc, Observer};
use madrc::scenario::Model;

/// Which FMU.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// The scenario's modified ADRC: inputs y, y_ref; outputs u, z, z_hat, omega_hat.
    Controller,
    /// The scenario's plant (eq. 1 EHA or eq. 3 constant-b plant): input u; outputs y and the
    /// state.
    Plant,
}

impl Kind {
    /// The name in `resources/kind`.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Controller => "controller",
            Kind::Plant => "plant",
        }
    }

    /// From `resources/kind`.
    pub fn parse(s: &str) -> Option<Kind> {
        match s.trim() {
            "controller" => Some(Kind::Controller),
            "plant" => Some(Kind::Plant),
            _ => None,
        }
    }

    /// The FMU's model identifier (the binary's file name without `.so`).
    pub fn model_identifier(self) -> &'static str {
        match self {
            Kind::Controller => "madrc_controller",
            Kind::Plant => "madrc_plant",
        }
    }
}

/// FMI causality of a variable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Causality {
    /// Set by the master before each step.
    Input,
    /// Read by the master.
    Output,
    /// Set before initialisation (tunable before `fmi2ExitInitializationMode`).
    Parameter,
}

/// One Real variable.
#[derive(Clone, Debug, PartialEq)]
pub struct Var {
    /// Name.
    pub name: String,
    /// Value reference (the index into the instance's values).
    pub vr: u32,
    /// Causality.
    pub causality: Causality,
    /// SI unit, as in `UnitDefinitions`.
    pub unit: &'static str,
    /// Start value.
    pub start: f64,
    /// What it is.
    pub description: String,
}

/// Value references of the controller FMU.
pub mod controller_vr {
    /// Measured output y [m] (input).
    pub const Y: u32 = 0;
    /// Reference y* [m] (input).
    pub const Y_REF: u32 = 1;
    /// Valve command u [V] (output).
    pub const U: u32 = 2;
    /// New output z (eq. 7) [V] (output).
    pub const Z: u32 = 3;
    /// ESO estimate of z [V] (output).
    pub const Z_HAT: u32 = 4;
    /// Estimated total disturbance (eq. 14) [V/s^n] (output).
    pub const OMEGA_HAT: u32 = 5;
    /// Filter pole gamma [rad/s] (parameter).
    pub const GAMMA: u32 = 6;
    /// Output gain K0 (parameter).
    pub const K0: u32 = 7;
    /// sign(b) (parameter).
    pub const B_SIGN: u32 = 8;
    /// Sample time Ts [s] (parameter).
    pub const TS: u32 = 9;
    /// Lowest command [V] (parameter; -1e300 for none).
    pub const U_MIN: u32 = 10;
    /// Highest command [V] (parameter; 1e300 for none).
    pub const U_MAX: u32 = 11;
    /// Rate limit [V/s] (parameter; 1e300 for none).
    pub const RATE_MAX: u32 = 12;
    /// The first ESO gain L1; L(i+1) is `L1 + i` (parameters).
    pub const L1: u32 = 13;
}

/// Value references of the plant FMU.
pub mod plant_vr {
    /// Valve command u [V] (input).
    pub const U: u32 = 0;
    /// Position y [m] (output).
    pub const Y: u32 = 1;
    /// Sample interval of the integration, Ts [s] (parameter).
    pub const TS: u32 = 2;
    /// The state `x_i = y^(i)`: `X0 + i` (outputs).
    pub const X0: u32 = 3;
}

/// Limits written as finite numbers (XML and FMI masters prefer them); 1e300 means none.
pub const NO_LIMIT: f64 = 1e300;

fn finite(x: f64) -> f64 {
    if x.is_finite() {
        x
    } else {
        x.signum() * NO_LIMIT
    }
}

fn var(name: &str, vr: u32, causality: Causality, unit: &'static str, start: f64, d: &str) -> Var {
    Var {
        name: name.into(),
        vr,
        causality,
        unit,
        start,
        description: d.into(),
    }
}

fn state_unit(i: usize) -> &'static str {
    match i {
        0 => "m",
        1 => "m/s",
        2 => "m/s2",
        _ => "1",
    }
}

/// The variables of `kind` for the built scenario `model`, in value-reference order (a value
/// reference is the variable's index, which the instance relies on; a test checks it).
pub fn variables(kind: Kind, model: &Model) -> Vec<Var> {
    use controller_vr as cv;
    use plant_vr as pv;
    use Causality::*;
    match kind {
        Kind::Controller => {
            let c = &model.controller;
            let gains = match &c.observer {
                Observer::Explicit(l) => l.clone(),
                Observer::Bandwidth(_) => AnyMadrc::<f64>::build(c, model.settings.ts)
                    .map(|d| d.observer_gains())
                    .unwrap_or_default(),
            };
            let mut v = vec![
                var("y", cv::Y, Input, "m", 0.0, "measured output y(t_k)"),
                var("y_ref", cv::Y_REF, Input, "m", 0.0, "reference y*(t_k)"),
                var(
                    "u",
                    cv::U,
                    Output,
                    "V",
                    0.0,
                    "valve command u(k), held over [t_k, t_k + Ts)",
                ),
                var(
                    "z",
                    cv::Z,
                    Output,
                    "V",
                    0.0,
                    "new output z = beta e + u_f (eq. 7)",
                ),
                var(
                    "z_hat",
                    cv::Z_HAT,
                    Output,
                    "V",
                    0.0,
                    "ESO estimate of z (eq. 18)",
                ),
                var(
                    "omega_hat",
                    cv::OMEGA_HAT,
                    Output,
                    "1",
                    0.0,
                    "estimated total disturbance (eq. 14) [V/s^n]",
                ),
                var(
                    "gamma",
                    cv::GAMMA,
                    Parameter,
                    "rad/s",
                    c.gamma,
                    "filter pole gamma (eq. 10)",
                ),
                var(
                    "k0",
                    cv::K0,
                    Parameter,
                    "1",
                    c.k0,
                    "output gain magnitude K0 (eq. 31)",
                ),
                var(
                    "b_sign",
                    cv::B_SIGN,
                    Parameter,
                    "1",
                    c.b_sign,
                    "sign of the control gain b, 1 or -1",
                ),
                var(
                    "ts",
                    cv::TS,
                    Parameter,
                    "s",
                    model.settings.ts,
                    "sample time Ts",
                ),
                var(
                    "u_min",
                    cv::U_MIN,
                    Parameter,
                    "V",
                    finite(c.limits.u_min),
                    "lowest command (-1e300: none)",
                ),
                var(
                    "u_max",
                    cv::U_MAX,
                    Parameter,
                    "V",
                    finite(c.limits.u_max),
                    "highest command (1e300: none)",
                ),
                var(
                    "rate_max",
                    cv::RATE_MAX,
                    Parameter,
                    "V/s",
                    finite(c.limits.rate_max),
                    "largest |u_dot| (1e300: none)",
                ),
            ];
            for (i, l) in gains.iter().enumerate() {
                v.push(var(
                    &format!("L{}", i + 1),
                    cv::L1 + i as u32,
                    Parameter,
                    "1",
                    *l,
                    &format!("ESO gain L{} [1/s^{}] (eq. 18)", i + 1, i + 1),
                ));
            }
            v
        }
        Kind::Plant => {
            let n = model.plant.a().len();
            let mut v = vec![
                var(
                    "u",
                    pv::U,
                    Input,
                    "V",
                    0.0,
                    "valve command, held over each step",
                ),
                var("y", pv::Y, Output, "m", model.x0[0], "position y"),
                var(
                    "ts",
                    pv::TS,
                    Parameter,
                    "s",
                    model.settings.ts,
                    "sample interval of the integration (RK4 substeps per Ts as in the scenario)",
                ),
            ];
            for i in 0..n {
                v.push(var(
                    &format!("x{i}"),
                    pv::X0 + i as u32,
                    Output,
                    state_unit(i),
                    model.x0[i],
                    &format!("state y^({i})"),
                ));
            }
            v
        }
    }
}

/// A GUID for the scenario and kind: FNV-1a over both, written as a UUID. (Six lines by hand:
/// the GUID only has to change when the FMU does; no cryptographic strength is needed.)
pub fn guid(kind: Kind, scenario_toml: &str) -> String {
    let mut h: u128 = 0x6c62_272e_07bb_0142_62b8_2175_6295_c58d;
    for b in kind.name().bytes().chain(scenario_toml.bytes()) {
        h ^= b as u128;
        h = h.wrapping_mul(0x0000_0000_0100_0000_0000_0000_0000_013B);
    }
    let x = format!("{h:032x}");
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &x[0..8],
        &x[8..12],
        &x[12..16],
        &x[16..20],
        &x[20..32]
    )
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// What the FMU's description says of its timing.
pub fn timing(kind: Kind) -> &'static str {
    match kind {
        Kind::Controller => "madrc modified ADRC (sampled). doStep from t_k computes u(k) from the inputs y, y_ref set at t_k (as madrc's controller does at sample k) and holds it as its output; a communication step of m Ts runs m samples on the same inputs. Steps that are not a multiple of Ts are refused with fmi2Error. Parameters are tunable until fmi2ExitInitializationMode.",
        Kind::Plant => "madrc plant. doStep from t_k integrates over [t_k, t_k + h) with the input u held, by the scenario's integrator (RK4 with its substeps per Ts, or Dormand-Prince), as madrc simulate does; h must be a multiple of Ts.",
    }
}

/// `modelDescription.xml` of `kind` for the scenario `name` built as `model`.
pub fn model_description(kind: Kind, name: &str, model: &Model, guid: &str) -> String {
    let vars = variables(kind, model);
    let mut x = String::new();
    x += "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
    x += &format!(
        "<fmiModelDescription fmiVersion=\"2.0\" modelName=\"{}\" guid=\"{guid}\" description=\"{}\" generationTool=\"madrc {}\" variableNamingConvention=\"flat\" numberOfEventIndicators=\"0\">\n",
        escape(&format!("madrc {} ({name})", kind.name())),
        escape(timing(kind)),
        env!("CARGO_PKG_VERSION"),
    );
    x += &format!(
        "  <CoSimulation modelIdentifier=\"{}\" canHandleVariableCommunicationStepSize=\"true\" canInterpolateInputs=\"false\" maxOutputDerivativeOrder=\"0\" canRunAsynchronuously=\"false\" canBeInstantiatedOnlyOncePerProcess=\"false\" canNotUseMemoryManagementFunctions=\"true\" canGetAndSetFMUstate=\"false\" canSerializeFMUstate=\"false\" providesDirectionalDerivative=\"false\"/>\n",
        kind.model_identifier()
    );
    let mut units: Vec<&str> = vars.iter().map(|v| v.unit).filter(|u| *u != "1").collect();
    units.sort();
    units.dedup();
    x += "  <UnitDefinitions>\n";
    for u in &units {
        // The SI base-unit exponents of each unit used.
        let (m, s, kg, a, rad) = match *u {
            "m" => (1, 0, 0, 0, 0),
            "m/s" => (1, -1, 0, 0, 0),
            "m/s2" => (1, -2, 0, 0, 0),
            "s" => (0, 1, 0, 0, 0),
            "V" => (2, -3, 1, -1, 0),
            "V/s" => (2, -4, 1, -1, 0),
            "rad/s" => (0, -1, 0, 0, 1),
            _ => (0, 0, 0, 0, 0),
        };
        let mut attrs = String::new();
        for (k, e) in [("m", m), ("s", s), ("kg", kg), ("A", a), ("rad", rad)] {
            if e != 0 {
                attrs += &format!(" {k}=\"{e}\"");
            }
        }
        x += &format!("    <Unit name=\"{u}\"><BaseUnit{attrs}/></Unit>\n");
    }
    x += "  </UnitDefinitions>\n";
    x += "  <DefaultExperiment startTime=\"0.0\" ";
    x += &format!(
        "stopTime=\"{}\" stepSize=\"{}\"/>\n",
        model.settings.duration, model.settings.ts
    );
    x += "  <ModelVariables>\n";
    for v in &vars {
        let (causality, variability, initial) = match v.causality {
            Causality::Input => ("input", "continuous", None),
            Causality::Output if kind == Kind::Controller => ("output", "discrete", Some("exact")),
            Causality::Output => ("output", "continuous", Some("exact")),
            Causality::Parameter => ("parameter", "fixed", Some("exact")),
        };
        x += &format!(
            "    <ScalarVariable name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{causality}\" variability=\"{variability}\"{}>\n",
            escape(&v.name),
            v.vr,
            escape(&v.description),
            initial.map_or(String::new(), |i| format!(" initial=\"{i}\"")),
        );
        let unit = if v.unit == "1" {
            String::new()
        } else {
            format!(" unit=\"{}\"", v.unit)
        };
        x += &format!("      <Real{unit} start=\"{:e}\"/>\n", v.start);
        x += "    </ScalarVariable>\n";
    }
    x += "  </ModelVariables>\n";
    x += "  <ModelStructure>\n    <Outputs>\n";
    for (i, v) in vars.iter().enumerate() {
        if v.causality == Causality::Output {
            x += &format!("      <Unknown index=\"{}\"/>\n", i + 1);
        }
    }
    x += "    </Outputs>\n  </ModelStructure>\n</fmiModelDescription>\n";
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Value references are the variables' indices, for both kinds and every order.
    #[test]
    fn value_references_are_indices() {
        for n in [1usize, 3, 8] {
            let mut s = madrc::scenario::Scenario::paper();
            s.plant.eha = None;
            s.plant.dead_zone = None;
            s.plant.b_law = None;
            s.plant.order = n;
            s.plant.a = Some(vec![1.0; n]);
            s.plant.b = Some(1.0);
            s.plant.initial_state = None;
            s.controller.observer_gains = None;
            s.controller.w0 = Some(50.0);
            let m = s.build().expect("valid");
            for kind in [Kind::Controller, Kind::Plant] {
                let v = variables(kind, &m);
                assert!(
                    v.iter().enumerate().all(|(i, x)| x.vr as usize == i),
                    "{kind:?} {n}"
                );
            }
            assert_eq!(
                variables(Kind::Controller, &m).len(),
                controller_vr::L1 as usize + n + 1
            );
            assert_eq!(variables(Kind::Plant, &m).len(), plant_vr::X0 as usize + n);
        }
    }
}
