//! One FMU instance in safe Rust: its values by value reference, its phase, and `doStep`.
//! The exported C functions (`fmi2`) only translate to these methods.

use crate::description::{controller_vr as cv, plant_vr as pv, variables, Causality, Kind, Var};
use madrc::controller::{AnyMadrc, AnyMadrcState, Observer};
use madrc::integrate::Integrator;
use madrc::plant::{Plant, MAX_ORDER};
use madrc::scenario::{Model, Precision, Scenario};

/// Where the instance is in the FMI 2.0 co-simulation state machine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// After `fmi2Instantiate` (or `fmi2Reset`): parameters may be set.
    Instantiated,
    /// Between `fmi2EnterInitializationMode` and `fmi2ExitInitializationMode`.
    Initializing,
    /// Stepping.
    Stepping,
    /// After `fmi2Terminate`.
    Terminated,
    /// A step failed: only reset and free are allowed.
    Failed,
}

/// Why a scenario cannot be an FMU of `kind`, if it cannot.
pub fn check_supported(kind: Kind, model: &Model, scenario: &Scenario) -> Result<(), String> {
    if kind == Kind::Controller {
        model.madrc("the controller FMU (it runs the modified ADRC)")?;
    }
    if kind == Kind::Plant && model.valve.is_some() {
        return Err("[plant.valve_cylinder]: the plant FMU runs eq. (1) only; export the controller, or the eq. (1) reduction (`madrc scenario reduce` prints it as a scenario)".into());
    }
    if model.precision == Precision::F32 {
        return Err(
            "simulation.precision = \"f32\": the FMUs run the controller in f64 only".into(),
        );
    }
    if model.plant_fmu.is_some() {
        return Err("[plant.fmu]: the scenario's plant is already an FMU; export the controller from a scenario with a built-in plant".into());
    }
    if scenario.faults.is_some() {
        return Err("[faults]: faults are injected by the master around an FMU, not inside it; remove the section".into());
    }
    Ok(())
}

/// An FMU instance.
pub struct Instance {
    /// Which FMU.
    pub kind: Kind,
    model: Model,
    vars: Vec<Var>,
    values: Vec<f64>,
    phase: Phase,
    controller: Option<(AnyMadrc<f64>, AnyMadrcState<f64>)>,
    x: [f64; MAX_ORDER],
    integrator: Integrator,
}

fn unlimited(x: f64) -> f64 {
    if x.abs() >= crate::description::NO_LIMIT {
        x.signum() * f64::INFINITY
    } else {
        x
    }
}

impl Instance {
    /// An instance of `kind` for the scenario TOML of the FMU's resources.
    pub fn new(kind: Kind, scenario_toml: &str) -> Result<Self, String> {
        let scenario = Scenario::from_toml(scenario_toml, "resources/scenario.toml")
            .map_err(|e| e.to_string())?;
        let model = scenario
            .build()
            .map_err(|e| format!("resources/scenario.toml: {e}"))?;
        check_supported(kind, &model, &scenario)?;
        let vars = variables(kind, &model);
        let values = vars.iter().map(|v| v.start).collect();
        let mut inst = Instance {
            kind,
            integrator: Integrator::new(model.settings.method),
            model,
            vars,
            values,
            phase: Phase::Instantiated,
            controller: None,
            x: [0.0; MAX_ORDER],
        };
        inst.reset();
        Ok(inst)
    }

    /// Back to the state after instantiation: start values, no controller state.
    pub fn reset(&mut self) {
        for (v, var) in self.values.iter_mut().zip(&self.vars) {
            *v = var.start;
        }
        let n = self.model.x0.len();
        self.x = [0.0; MAX_ORDER];
        self.x[..n].copy_from_slice(&self.model.x0);
        self.integrator = Integrator::new(self.model.settings.method);
        self.controller = None;
        self.phase = Phase::Instantiated;
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    fn var(&self, vr: u32) -> Result<&Var, String> {
        self.vars.get(vr as usize).ok_or_else(|| {
            format!(
                "value reference {vr}: this FMU has 0 ..= {}",
                self.vars.len() - 1
            )
        })
    }

    /// The value of `vr`.
    pub fn get_real(&self, vr: u32) -> Result<f64, String> {
        self.var(vr)?;
        Ok(self.values[vr as usize])
    }

    /// Sets `vr`: inputs at any time, parameters before the end of initialisation.
    pub fn set_real(&mut self, vr: u32, value: f64) -> Result<(), String> {
        let var = self.var(vr)?;
        match var.causality {
            Causality::Output => {
                return Err(format!("`{}` is an output: it cannot be set", var.name));
            }
            Causality::Parameter
                if !matches!(self.phase, Phase::Instantiated | Phase::Initializing) =>
            {
                return Err(format!(
                    "`{}` is a parameter: it can be set only before fmi2ExitInitializationMode",
                    var.name
                ));
            }
            _ => {}
        }
        if !value.is_finite() {
            return Err(format!("`{}` = {value}: a finite number", var.name));
        }
        self.values[vr as usize] = value;
        Ok(())
    }

    /// `fmi2EnterInitializationMode`.
    pub fn enter_initialization(&mut self) -> Result<(), String> {
        if self.phase != Phase::Instantiated {
            return Err(format!(
                "fmi2EnterInitializationMode in phase {:?}",
                self.phase
            ));
        }
        self.phase = Phase::Initializing;
        Ok(())
    }

    /// `fmi2ExitInitializationMode`: the controller is built from the parameters (an invalid
    /// one is refused, naming it).
    pub fn exit_initialization(&mut self) -> Result<(), String> {
        if self.phase != Phase::Initializing {
            return Err(format!(
                "fmi2ExitInitializationMode in phase {:?}",
                self.phase
            ));
        }
        if self.kind == Kind::Controller {
            let v = &self.values;
            let mut spec = self.model.controller.clone();
            spec.gamma = v[cv::GAMMA as usize];
            spec.k0 = v[cv::K0 as usize];
            spec.b_sign = v[cv::B_SIGN as usize];
            spec.limits.u_min = unlimited(v[cv::U_MIN as usize]);
            spec.limits.u_max = unlimited(v[cv::U_MAX as usize]);
            spec.limits.rate_max = unlimited(v[cv::RATE_MAX as usize]);
            spec.observer = Observer::Explicit(v[cv::L1 as usize..].to_vec());
            let ts = v[cv::TS as usize];
            let c = AnyMadrc::<f64>::build(&spec, ts).map_err(|e| format!("parameters: {e}"))?;
            let s = c.new_state();
            self.controller = Some((c, s));
        } else {
            let ts = self.values[pv::TS as usize];
            if ts.is_nan() || ts <= 0.0 {
                return Err(format!("`ts` = {ts}: finite and > 0"));
            }
        }
        self.phase = Phase::Stepping;
        Ok(())
    }

    /// `fmi2Terminate`.
    pub fn terminate(&mut self) {
        self.phase = Phase::Terminated;
    }

    fn ts(&self) -> f64 {
        match self.kind {
            Kind::Controller => self.values[cv::TS as usize],
            Kind::Plant => self.values[pv::TS as usize],
        }
    }

    /// `fmi2DoStep` from `t` [s] over `h` [s], a multiple of Ts.
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), String> {
        if self.phase != Phase::Stepping {
            return Err(format!(
                "fmi2DoStep in phase {:?}: call fmi2EnterInitializationMode and fmi2ExitInitializationMode first",
                self.phase
            ));
        }
        let ts = self.ts();
        let m = (h / ts).round();
        if !(m >= 1.0 && (h - m * ts).abs() <= 1e-9 * h.max(ts)) {
            return Err(format!(
                "communication step h = {h} s at t = {t} s: allowed a multiple of Ts = {ts} s"
            ));
        }
        let r = match self.kind {
            Kind::Controller => {
                self.step_controller(m as u64);
                Ok(())
            }
            Kind::Plant => self.step_plant(t, ts, m as u64),
        };
        if r.is_err() {
            self.phase = Phase::Failed;
        }
        r
    }

    fn step_controller(&mut self, m: u64) {
        let (y, r) = (self.values[cv::Y as usize], self.values[cv::Y_REF as usize]);
        let (c, s) = self
            .controller
            .as_mut()
            .expect("the controller is built when initialisation ends");
        let mut o = None;
        for _ in 0..m {
            o = Some(c.step(s, y, r));
        }
        if let Some(o) = o {
            self.values[cv::U as usize] = o.u;
            self.values[cv::Z as usize] = o.z;
            self.values[cv::Z_HAT as usize] = o.z_hat;
            self.values[cv::OMEGA_HAT as usize] = o.omega_hat;
        }
    }

    fn step_plant(&mut self, t: f64, ts: f64, m: u64) -> Result<(), String> {
        let n = self.model.x0.len();
        let u = self.values[pv::U as usize];
        // Sample instants as madrc simulate forms them (k Ts), so that the held intervals match
        // to the last bit whatever rounding the master's time has.
        let k0 = (t / ts).round() as u64;
        for j in 0..m {
            let (t0, t1) = ((k0 + j) as f64 * ts, (k0 + j + 1) as f64 * ts);
            self.integrator
                .advance(&self.model.plant, t0, t1, &mut self.x[..n], u)
                .map_err(|e| format!("integration failed at t = {t0} s: {e:?}"))?;
            if let Some(i) = self.x[..n].iter().position(|v| !v.is_finite()) {
                return Err(format!(
                    "diverged at t = {t1} s: plant state x{i} is not finite"
                ));
            }
            let y = self.model.plant.output(&self.x[..n]);
            if y.abs() > self.model.settings.divergence_bound {
                return Err(format!(
                    "diverged at t = {t1} s: |y| = {:e} m exceeds divergence_bound = {:e} m",
                    y.abs(),
                    self.model.settings.divergence_bound
                ));
            }
        }
        self.values[pv::Y as usize] = self.model.plant.output(&self.x[..n]);
        for i in 0..n {
            self.values[(pv::X0 as usize) + i] = self.x[i];
        }
        Ok(())
    }
}
