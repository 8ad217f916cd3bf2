//! The variables of each FMU kind and their `modelDescription.xml` (FMI 2.0, co-simulation).

use madrc::control::controller::{AnyMadrc, Observer};
use madrc::control::family::Family;
use madrc::scenario::Model;

/// Which FMU.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// The scenario's modified ADRC: inputs y, y_ref; outputs u, z, z_hat, omega_hat.
    Controller,
    /// The scenario's plant (eq. 1 EHA or eq. 3 constant-b plant, or the valve-cylinder): input
    /// u; outputs y and the state.
    Plant,
    /// The scenario's reference: outputs y* and the derivatives the controller reads; no input
    /// (the loop's source in an SSP, `madrc fmu --ssp`).
    Reference,
}

impl Kind {
    /// The name in `resources/kind`.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Controller => "controller",
            Kind::Plant => "plant",
            Kind::Reference => "reference",
        }
    }

    /// From `resources/kind`.
    pub fn parse(s: &str) -> Option<Kind> {
        match s.trim() {
            "controller" => Some(Kind::Controller),
            "plant" => Some(Kind::Plant),
            "reference" => Some(Kind::Reference),
            _ => None,
        }
    }

    /// The FMU's model identifier (the binary's file name without `.so`).
    pub fn model_identifier(self) -> &'static str {
        match self {
            Kind::Controller => "madrc_controller",
            Kind::Plant => "madrc_plant",
            Kind::Reference => "madrc_reference",
        }
    }
}

/// The FMI version of an FMU.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FmiVersion {
    /// FMI 2.0 co-simulation.
    V2,
    /// FMI 3.0 co-simulation.
    V3,
}

impl FmiVersion {
    /// `2` or `3` (as `madrc fmu --fmi` takes it).
    pub fn parse(s: &str) -> Option<FmiVersion> {
        match s.trim() {
            "2" | "2.0" => Some(FmiVersion::V2),
            "3" | "3.0" => Some(FmiVersion::V3),
            _ => None,
        }
    }

    /// `2.0` or `3.0`.
    pub fn name(self) -> &'static str {
        match self {
            FmiVersion::V2 => "2.0",
            FmiVersion::V3 => "3.0",
        }
    }

    /// The binaries folder of this platform (x86-64 Linux).
    pub fn platform(self) -> &'static str {
        match self {
            FmiVersion::V2 => "linux64",
            FmiVersion::V3 => "x86_64-linux",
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

/// A unit: its name in `UnitDefinitions` and its SI base-unit exponents `[m, s, kg, A, rad]`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Unit {
    /// Name, Modelica style (`m/s2`, `V/(m.s)`); `1` for a dimensionless number.
    pub name: String,
    /// Exponents of m, s, kg, A, rad.
    pub base: [i32; 5],
}

impl Unit {
    fn new(name: impl Into<String>, base: [i32; 5]) -> Self {
        Unit {
            name: name.into(),
            base,
        }
    }

    /// Dimensionless.
    pub fn one() -> Self {
        Unit::new("1", [0; 5])
    }

    fn power(base: &str, i: usize) -> String {
        match i {
            0 => String::new(),
            1 => format!("/{base}"),
            _ => format!("/{base}{i}"),
        }
    }

    /// m/s^i: the unit of y^(i).
    pub fn metre_per_second(i: usize) -> Self {
        Unit::new(
            format!("m{}", Unit::power("s", i)),
            [1, -(i as i32), 0, 0, 0],
        )
    }

    /// V/s^i.
    pub fn volt_per_second(i: usize) -> Self {
        Unit::new(
            format!("V{}", Unit::power("s", i)),
            [2, -3 - i as i32, 1, -1, 0],
        )
    }

    /// 1/s^i.
    pub fn per_second(i: usize) -> Self {
        Unit::new(
            format!("1{}", Unit::power("s", i)),
            [0, -(i as i32), 0, 0, 0],
        )
    }

    /// Pa.
    pub fn pascal() -> Self {
        Unit::new("Pa", [-1, -2, 1, 0, 0])
    }

    /// s.
    pub fn second() -> Self {
        Unit::new("s", [0, 1, 0, 0, 0])
    }

    /// rad/s.
    pub fn radian_per_second() -> Self {
        Unit::new("rad/s", [0, -1, 0, 0, 1])
    }

    /// The PID gains' units: V/m (`kp`), V/(m s) (`ki`), V s/m (`kd`).
    pub fn pid_gain(which: usize) -> Self {
        match which {
            0 => Unit::new("V/m", [1, -3, 1, -1, 0]),
            1 => Unit::new("V/(m.s)", [1, -4, 1, -1, 0]),
            _ => Unit::new("V.s/m", [1, -2, 1, -1, 0]),
        }
    }

    /// m/(s^n V): the unit of an n-th order plant's control gain b.
    pub fn control_gain(n: usize) -> Self {
        Unit::new(format!("m/(s{n}.V)"), [-1, 3 - n as i32, -1, 1, 0])
    }

    fn of(name: &str) -> Self {
        match name {
            "m/s" => Unit::metre_per_second(1),
            "Pa" => Unit::pascal(),
            "m" => Unit::metre_per_second(0),
            _ => Unit::one(),
        }
    }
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
    /// SI unit.
    pub unit: Unit,
    /// Start value (unused for an output the FMU calculates from its inputs).
    pub start: f64,
    /// What it is.
    pub description: String,
}

/// Value references common to the controller FMUs of every family.
pub mod controller_vr {
    /// Measured output y [m] (input).
    pub const Y: u32 = 0;
    /// Reference y* [m] (input).
    pub const Y_REF: u32 = 1;
    /// Valve command u [V] (output).
    pub const U: u32 = 2;
    /// New output z (eq. 7) [V] (output; modified ADRC only).
    pub const Z: u32 = 3;
    /// ESO estimate of z [V] (output; modified ADRC only).
    pub const Z_HAT: u32 = 4;
    /// Estimated total disturbance (eq. 14) [V/s^n] (output; modified ADRC only).
    pub const OMEGA_HAT: u32 = 5;
}

/// Value references of the plant FMU.
pub mod plant_vr {
    /// Valve command u [V] (input).
    pub const U: u32 = 0;
    /// Position y [m] (output).
    pub const Y: u32 = 1;
    /// Sample interval of the integration, Ts [s] (parameter).
    pub const TS: u32 = 2;
    /// The first state output: `x_i = y^(i)` at `X0 + i` for eq. (1); the valve-cylinder's `v`,
    /// `p1`, `p2`, `x_v` (and `p_s`) from here.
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

pub(crate) fn var(name: &str, causality: Causality, unit: Unit, start: f64, d: &str) -> Var {
    Var {
        name: name.into(),
        vr: 0,
        causality,
        unit,
        start,
        description: d.into(),
    }
}

/// The valve-cylinder plant FMU's outputs after y: `trajectory.csv`'s plant columns, as
/// (name, unit, index into [`madrc::solve::sim::Stepper::state`]).
pub fn valve_outputs(model: &Model) -> &'static [madrc::io::output::PlantColumn] {
    madrc::io::output::plant_columns(model)
}

/// The parameters (name, unit, start, description) of the scenario's controller family, after
/// `ts` and the limits.
fn family_parameters(model: &Model) -> Vec<(String, Unit, f64, String)> {
    let n = model.controller.order;
    let design = || {
        model
            .design
            .as_ref()
            .expect("a scenario of another family than the modified ADRC has a design")
    };
    match model.family() {
        Family::Madrc => {
            let c = &model.controller;
            let gains = match &c.observer {
                Observer::Explicit(l) => l.clone(),
                Observer::Bandwidth(_) => AnyMadrc::<f64>::build(c, model.settings.ts)
                    .map(|d| d.observer_gains().to_vec())
                    .unwrap_or_default(),
            };
            let mut p = vec![
                (
                    "gamma".into(),
                    Unit::radian_per_second(),
                    c.gamma,
                    "filter pole gamma (eq. 10)".into(),
                ),
                (
                    "k0".into(),
                    Unit::one(),
                    c.k0,
                    "output gain magnitude K0 (eq. 31)".into(),
                ),
                (
                    "b_sign".into(),
                    Unit::one(),
                    c.b_sign,
                    "sign of the control gain b, 1 or -1".into(),
                ),
            ];
            for (i, l) in gains.iter().enumerate() {
                p.push((
                    format!("L{}", i + 1),
                    Unit::per_second(i + 1),
                    *l,
                    format!("ESO gain L{} (eq. 18)", i + 1),
                ));
            }
            p
        }
        Family::Ladrc => {
            let d = design();
            vec![
                (
                    "wc".into(),
                    Unit::radian_per_second(),
                    d.gains[0],
                    "controller bandwidth w_c".into(),
                ),
                (
                    "wo".into(),
                    Unit::radian_per_second(),
                    d.gains[1],
                    "observer bandwidth w_o".into(),
                ),
                (
                    "b0".into(),
                    Unit::control_gain(n),
                    d.gains[2] * model.plant.b_nominal().signum(),
                    "control gain estimate b0 (its sign is the plant's)".into(),
                ),
            ]
        }
        Family::Pid => {
            let d = design();
            vec![
                (
                    "kp".into(),
                    Unit::pid_gain(0),
                    d.gains[0],
                    "proportional gain".into(),
                ),
                (
                    "ki".into(),
                    Unit::pid_gain(1),
                    d.gains[1],
                    "integral gain".into(),
                ),
                (
                    "kd".into(),
                    Unit::pid_gain(2),
                    d.gains[2],
                    "derivative gain".into(),
                ),
                (
                    "n".into(),
                    Unit::one(),
                    d.gains[3],
                    "derivative filter N (Tf = kd / (kp N))".into(),
                ),
            ]
        }
    }
}

/// How many derivatives of the reference the scenario's controller reads (LADRC's feed-forward
/// reads n; the modified ADRC and PID none).
pub fn reference_order(model: &Model) -> usize {
    use madrc::control::controller::Controller;
    model.built().map_or(0, |c| c.reference_order())
}

/// The variables of `kind` for the built scenario `model`, in value-reference order (a value
/// reference is the variable's index, which the instance relies on; a test checks it).
pub fn variables(kind: Kind, model: &Model) -> Vec<Var> {
    use Causality::*;
    let mut v = match kind {
        Kind::Controller => {
            let c = &model.controller;
            let n = c.order;
            let mut v = vec![
                var(
                    "y",
                    Input,
                    Unit::metre_per_second(0),
                    0.0,
                    "measured output y(t_k)",
                ),
                var(
                    "y_ref",
                    Input,
                    Unit::metre_per_second(0),
                    0.0,
                    "reference y*(t_k)",
                ),
                var(
                    "u",
                    Output,
                    Unit::volt_per_second(0),
                    0.0,
                    "valve command u(k) of the inputs at t_k, held over [t_k, t_k + Ts)",
                ),
            ];
            if model.family().is_madrc() {
                v.push(var(
                    "z",
                    Output,
                    Unit::volt_per_second(0),
                    0.0,
                    "new output z = beta e + u_f (eq. 7)",
                ));
                v.push(var(
                    "z_hat",
                    Output,
                    Unit::volt_per_second(0),
                    0.0,
                    "ESO estimate of z (eq. 18)",
                ));
                v.push(var(
                    "omega_hat",
                    Output,
                    Unit::volt_per_second(n),
                    0.0,
                    "estimated total disturbance (eq. 14)",
                ));
            }
            v.push(var(
                "ts",
                Parameter,
                Unit::second(),
                model.settings.ts,
                "sample time Ts",
            ));
            v.push(var(
                "u_min",
                Parameter,
                Unit::volt_per_second(0),
                finite(c.limits.u_min),
                "lowest command (-1e300: none)",
            ));
            v.push(var(
                "u_max",
                Parameter,
                Unit::volt_per_second(0),
                finite(c.limits.u_max),
                "highest command (1e300: none)",
            ));
            v.push(var(
                "rate_max",
                Parameter,
                Unit::volt_per_second(1),
                finite(c.limits.rate_max),
                "largest |u_dot| (1e300: none)",
            ));
            for (name, unit, start, d) in family_parameters(model) {
                v.push(var(&name, Parameter, unit, start, &d));
            }
            for i in 1..=reference_order(model) {
                v.push(var(
                    &format!("y_ref_d{i}"),
                    Input,
                    Unit::metre_per_second(i),
                    0.0,
                    &format!("derivative {i} of the reference y*(t_k), for the reference feed-forward (0 when not connected)"),
                ));
            }
            v
        }
        Kind::Reference => {
            let mut r = vec![0.0; reference_order(model) + 1];
            model.reference.derivatives(0.0, &mut r);
            let mut v = vec![var(
                "ts",
                Parameter,
                Unit::second(),
                model.settings.ts,
                "sample interval: a time within 1e-4 Ts of k Ts is k Ts",
            )];
            for (i, r0) in r.iter().enumerate() {
                let (name, d) = match i {
                    0 => ("y_ref".to_string(), "reference y*(t)".to_string()),
                    _ => (format!("y_ref_d{i}"), format!("derivative {i} of y*(t)")),
                };
                v.push(var(&name, Output, Unit::metre_per_second(i), *r0, &d));
            }
            v
        }
        Kind::Plant => {
            let mut v = vec![
                var(
                    "u",
                    Input,
                    Unit::volt_per_second(0),
                    0.0,
                    "valve command, held over each step",
                ),
                var(
                    "y",
                    Output,
                    Unit::metre_per_second(0),
                    model.x0[0],
                    "position y",
                ),
                var(
                    "ts",
                    Parameter,
                    Unit::second(),
                    model.settings.ts,
                    "sample interval: the integration's intervals end at the instants k Ts",
                ),
            ];
            match &model.valve {
                Some(vm) => {
                    let s = madrc::solve::stiff::reported_state(&vm.plant, 0.0, &vm.x0, 0.0);
                    for (name, unit, i) in valve_outputs(model) {
                        v.push(var(
                            name,
                            Output,
                            Unit::of(unit),
                            s[*i],
                            &format!("valve-cylinder state {name} [{unit}]"),
                        ));
                    }
                }
                None => {
                    for i in 0..model.plant.a().len() {
                        v.push(var(
                            &format!("x{i}"),
                            Output,
                            Unit::metre_per_second(i),
                            model.x0[i],
                            &format!("state y^({i})"),
                        ));
                    }
                }
            }
            v
        }
    };
    for (i, x) in v.iter_mut().enumerate() {
        x.vr = i as u32;
    }
    v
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

/// How close to a sample instant k Ts a master's time must be to be that instant, in units of
/// Ts: a master that adds its step to its clock drifts (OMSimulator reaches 59.99999999995 s after
/// 60 000 steps of 1 ms, 5e-8 Ts), and this absorbs such drift over long runs.
pub const SNAP: f64 = 1e-4;

/// What the FMU's description says of its timing.
pub fn timing(kind: Kind) -> &'static str {
    match kind {
        Kind::Controller => "madrc controller (sampled at the instants t_k = t_start + k Ts; a master time within 1e-4 Ts of t_k is t_k). Direct feedthrough: at a sample instant, u (and z, z_hat, omega_hat) read after the inputs y, y_ref are set is u(k) of those inputs; between instants it is held. fmi2DoStep over [t, t + h) of any length commits the samples t_k in [t, t + h) (those after t on the inputs last set) and holds u. So a master that sets y(t_k), y_ref(t_k), reads u and sets it into the plant at each communication point runs madrc's sampled loop. Parameters are tunable until fmi2ExitInitializationMode.",
        Kind::Reference => "madrc reference: y*(t) and the derivatives the controller reads, exact (as madrc simulate forms them) at the time reached by fmi2DoStep; no inputs.",
        Kind::Plant => "madrc plant. fmi2DoStep over [t, t + h) of any length integrates with the input u held, ending its intervals at the sample instants t_k = t_start + k Ts it crosses (a time within 1e-4 Ts of t_k is t_k) by the scenario's integrator, as madrc simulate does. Its outputs depend on no input (no direct feedthrough).",
    }
}

/// The model's name: `madrc_<kind>_<stem>`, the stem being the scenario's file stem (`paper` for
/// `scenarios/paper.toml`) as an identifier (other characters become `_`), so that no path
/// reaches the description and tools that need identifiers (OMSimulator) accept it.
pub fn model_name(kind: Kind, name: &str) -> String {
    format!("madrc_{}_{}", kind.name(), ident_stem(name))
}

/// The file stem of `name` as an identifier: letters, digits and `_`.
pub fn ident_stem(name: &str) -> String {
    let stem = std::path::Path::new(name)
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("scenario");
    stem.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect()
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
            let c = variables(Kind::Controller, &m);
            assert_eq!(c[controller_vr::U as usize].name, "u");
            assert_eq!(c[controller_vr::OMEGA_HAT as usize].name, "omega_hat");
            assert_eq!(
                c.last().map(|v| v.name.clone()),
                Some(format!("L{}", n + 1))
            );
            assert_eq!(variables(Kind::Plant, &m).len(), plant_vr::X0 as usize + n);
        }
    }
}
