//! One FMU instance in safe Rust: its values by value reference, its phase, its clock and
//! `doStep`. The exported C functions (`fmi2`) only translate to these methods.
//!
//! Sampling (both kinds): the sample instants are `t_k = t_start + k Ts`, counted from the start
//! time of `fmi2SetupExperiment`; a master's time within [`SNAP`] Ts of an instant is that
//! instant, so a clock that accumulates rounding still lands on it. A `doStep` of any length is
//! accepted.

use crate::description::{controller_vr as cv, plant_vr as pv, variables, Causality, Kind, Var};
use crate::description::{valve_outputs, SNAP};
use madrc::control::controller::{Controller, Observer, StepReport};
use madrc::control::family::{Built, BuiltState, Design, Family};
use madrc::model::plant::{Plant, MAX_ORDER};
use madrc::model::valve_cylinder::DIM;
use madrc::scenario::{Model, Precision, Scenario};
use madrc::solve::integrate::Integrator;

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
    if kind == Kind::Controller && model.family().is_madrc() {
        model.madrc("the controller FMU")?;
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

/// The controller while stepping: its design, its state after the committed samples, the
/// index of the next sample to commit and the report of the last committed one.
struct Sampled {
    ctrl: Built,
    state: BuiltState,
    next: u64,
    held: Option<StepReport<f64>>,
    /// The report of sample `next` on the inputs set now, computed when an output is read at
    /// that instant (direct feedthrough); cleared when an input changes or time advances.
    preview: Option<StepReport<f64>>,
}

/// The plant's state: eq. (1) / (3) under the scenario's integrator, or the valve-cylinder's
/// raw state under the stiff integrator (rebuilt each `doStep`, since its solver borrows the
/// problem it was built from).
// One per instance, stepped in place: kept inline, not boxed.
#[allow(clippy::large_enum_variant)]
enum PlantState {
    Ode {
        x: [f64; MAX_ORDER],
        integrator: Integrator,
    },
    Valve {
        x: [f64; DIM],
    },
}

/// An FMU instance.
pub struct Instance {
    /// Which FMU.
    pub kind: Kind,
    model: Model,
    vars: Vec<Var>,
    values: Vec<f64>,
    phase: Phase,
    /// Start time [s] (`fmi2SetupExperiment`) and the time reached [s].
    start: f64,
    now: f64,
    controller: Option<Sampled>,
    plant: PlantState,
    /// Value references of y_ref and its derivatives (the controller's reference inputs).
    reference: Vec<usize>,
    /// Value reference of `ts` (every kind has it), read at every step.
    ts_vr: usize,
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
        let reference = vars
            .iter()
            .filter(|v| v.name == "y_ref" || v.name.starts_with("y_ref_d"))
            .map(|v| v.vr as usize)
            .collect();
        let ts_vr = vars
            .iter()
            .position(|v| v.name == "ts")
            .ok_or("internal: an FMU without `ts`")?;
        let mut inst = Instance {
            kind,
            model,
            vars,
            values,
            phase: Phase::Instantiated,
            start: 0.0,
            now: 0.0,
            controller: None,
            plant: PlantState::Valve { x: [0.0; DIM] },
            reference,
            ts_vr,
        };
        inst.reset();
        Ok(inst)
    }

    /// Back to the state after instantiation: start values, no controller state, t = 0.
    pub fn reset(&mut self) {
        for (v, var) in self.values.iter_mut().zip(&self.vars) {
            *v = var.start;
        }
        self.plant = match &self.model.valve {
            Some(vm) => PlantState::Valve { x: vm.x0 },
            None => {
                let mut x = [0.0; MAX_ORDER];
                x[..self.model.x0.len()].copy_from_slice(&self.model.x0);
                PlantState::Ode {
                    x,
                    integrator: Integrator::new(self.model.settings.method),
                }
            }
        };
        self.controller = None;
        (self.start, self.now) = (0.0, 0.0);
        self.phase = Phase::Instantiated;
    }

    /// The time reached [s]: the start time, then the end of the last `doStep`.
    pub fn time(&self) -> f64 {
        self.now
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// `fmi2SetupExperiment`: the start time [s], from which the sample instants are counted.
    pub fn setup_experiment(&mut self, start: f64) -> Result<(), String> {
        if self.phase != Phase::Instantiated {
            return Err(format!("fmi2SetupExperiment in phase {:?}", self.phase));
        }
        if !start.is_finite() {
            return Err(format!("startTime = {start}: a finite number"));
        }
        (self.start, self.now) = (start, start);
        Ok(())
    }

    fn var(&self, vr: u32) -> Result<&Var, String> {
        self.vars.get(vr as usize).ok_or_else(|| {
            format!(
                "value reference {vr}: this FMU has 0 ..= {}",
                self.vars.len() - 1
            )
        })
    }

    fn value(&self, name: &str) -> f64 {
        self.vars
            .iter()
            .position(|v| v.name == name)
            .map_or(f64::NAN, |i| self.values[i])
    }

    /// The value of `vr`. A controller output read at a sample instant not yet committed is
    /// that sample's, of the inputs set now (direct feedthrough).
    pub fn get_real(&mut self, vr: u32) -> Result<f64, String> {
        let var = self.var(vr)?;
        if self.kind == Kind::Controller
            && var.causality == Causality::Output
            && self.phase == Phase::Stepping
        {
            self.preview();
        }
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
        if var.causality == Causality::Input && self.values[vr as usize] != value {
            if let Some(s) = &mut self.controller {
                s.preview = None;
            }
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

    /// The controller the parameters describe (an invalid one is refused, naming it).
    fn build_controller(&self) -> Result<Built, String> {
        let ts = self.value("ts");
        let mut spec = self.model.controller.clone();
        spec.limits.u_min = unlimited(self.value("u_min"));
        spec.limits.u_max = unlimited(self.value("u_max"));
        spec.limits.rate_max = unlimited(self.value("rate_max"));
        let design = match self.model.family() {
            Family::Madrc => {
                spec.gamma = self.value("gamma");
                spec.k0 = self.value("k0");
                spec.b_sign = self.value("b_sign");
                let n = spec.order;
                spec.observer =
                    Observer::Explicit((1..=n + 1).map(|i| self.value(&format!("L{i}"))).collect());
                return madrc::control::controller::AnyMadrc::build(&spec, ts)
                    .map(Built::Madrc)
                    .map_err(|e| format!("parameters: {e}"));
            }
            Family::Ladrc => {
                let b0 = self.value("b0");
                if b0 == 0.0 {
                    return Err("parameters: `b0` = 0: non-zero (its sign is b's)".into());
                }
                (
                    Design {
                        family: Family::Ladrc,
                        gains: vec![self.value("wc"), self.value("wo"), b0.abs()],
                    },
                    b0.signum(),
                )
            }
            Family::Pid => (
                Design {
                    family: Family::Pid,
                    gains: ["kp", "ki", "kd", "n"].map(|g| self.value(g)).to_vec(),
                },
                1.0,
            ),
        };
        design
            .0
            .build_with(&spec, design.1, ts)
            .map_err(|e| format!("parameters: {e}"))
    }

    /// `fmi2ExitInitializationMode`: the controller is built from the parameters.
    pub fn exit_initialization(&mut self) -> Result<(), String> {
        if self.phase != Phase::Initializing {
            return Err(format!(
                "fmi2ExitInitializationMode in phase {:?}",
                self.phase
            ));
        }
        let ts = self.ts();
        if !(ts.is_finite() && ts > 0.0) {
            return Err(format!("parameters: `ts` = {ts}: finite and > 0"));
        }
        if self.kind == Kind::Reference {
            self.show_reference(self.now);
        }
        if self.kind == Kind::Controller {
            let ctrl = self.build_controller()?;
            let state = ctrl.new_state();
            self.controller = Some(Sampled {
                ctrl,
                state,
                next: 0,
                held: None,
                preview: None,
            });
        }
        self.phase = Phase::Stepping;
        Ok(())
    }

    /// `fmi2Terminate`.
    pub fn terminate(&mut self) {
        self.phase = Phase::Terminated;
    }

    fn ts(&self) -> f64 {
        self.values[self.ts_vr]
    }

    /// Time `t` [s] in samples from the start, snapped to a whole number within [`SNAP`].
    fn samples_at(&self, t: f64) -> f64 {
        let k = (t - self.start) / self.ts();
        if (k - k.round()).abs() <= SNAP {
            k.round()
        } else {
            k
        }
    }

    /// The time of sample `k` [s], formed as `madrc simulate` forms it (k Ts from the start).
    fn instant(&self, k: f64) -> f64 {
        self.start + k * self.ts()
    }

    /// `fmi2DoStep` from `t` [s] over `h >= 0` [s].
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), String> {
        if self.phase != Phase::Stepping {
            return Err(format!(
                "fmi2DoStep in phase {:?}: call fmi2EnterInitializationMode and fmi2ExitInitializationMode first",
                self.phase
            ));
        }
        if !(t.is_finite() && h.is_finite() && h >= 0.0) {
            return Err(format!(
                "fmi2DoStep(t = {t} s, h = {h} s): allowed finite t and h >= 0"
            ));
        }
        let r = match self.kind {
            Kind::Controller => {
                self.step_controller(t + h);
                Ok(())
            }
            Kind::Plant => self.step_plant(t, t + h),
            Kind::Reference => {
                self.show_reference(t + h);
                Ok(())
            }
        };
        self.now = t + h;
        if r.is_err() {
            self.phase = Phase::Failed;
        }
        r
    }

    /// Commits the samples before `end` (on the inputs set now) and holds the last one's u.
    fn step_controller(&mut self, end: f64) {
        let last = self.samples_at(end);
        let (y, r, m) = (
            self.values[cv::Y as usize],
            self.reference_now(),
            self.reference.len(),
        );
        let s = self
            .controller
            .as_mut()
            .expect("the controller is built when initialisation ends");
        while (s.next as f64) < last {
            s.held = Some(s.ctrl.step(&mut s.state, y, &r[..m]));
            s.next += 1;
        }
        s.preview = None;
        if let Some(o) = s.held {
            self.show(&o);
        }
    }

    /// The reference FMU's outputs at `t` [s] (at the sample instant when `t` is one, formed as
    /// `madrc simulate` forms it).
    fn show_reference(&mut self, t: f64) {
        let k = self.samples_at(t);
        let t = if k.fract() == 0.0 { self.instant(k) } else { t };
        let n = self.vars.len() - 1;
        let mut r = vec![0.0; n];
        self.model.reference.derivatives(t, &mut r);
        self.values[1..].copy_from_slice(&r);
    }

    /// y* and its derivatives as set now [m, m/s, ..], in the first `self.reference.len()`
    /// entries (at most the order + 1; no allocation per sample).
    fn reference_now(&self) -> [f64; MAX_ORDER + 1] {
        let mut r = [0.0; MAX_ORDER + 1];
        for (o, &i) in r.iter_mut().zip(&self.reference) {
            *o = self.values[i];
        }
        r
    }

    /// At a sample instant not yet committed, that sample's outputs of the current inputs.
    fn preview(&mut self) {
        let at = self.samples_at(self.now);
        let (y, r, m) = (
            self.values[cv::Y as usize],
            self.reference_now(),
            self.reference.len(),
        );
        let Some(s) = self.controller.as_mut() else {
            return;
        };
        if s.next as f64 != at {
            return;
        }
        let o = *s.preview.get_or_insert_with(|| {
            let mut st = s.state.clone();
            s.ctrl.step(&mut st, y, &r[..m])
        });
        self.show(&o);
    }

    fn show(&mut self, o: &StepReport<f64>) {
        self.values[cv::U as usize] = o.u;
        if self.model.family().is_madrc() {
            self.values[cv::Z as usize] = o.z;
            self.values[cv::Z_HAT as usize] = o.z_hat;
            self.values[cv::OMEGA_HAT as usize] = o.omega_hat;
        }
    }

    /// The intervals of `[t0, t1]`, cut at the sample instants strictly inside, with ends at
    /// sample instants formed as `k Ts`.
    fn intervals(&self, t0: f64, t1: f64) -> Vec<(f64, f64)> {
        let (k0, k1) = (self.samples_at(t0), self.samples_at(t1));
        let at = |k: f64, t: f64| if k.fract() == 0.0 { self.instant(k) } else { t };
        let mut cuts = vec![at(k0, t0)];
        let mut k = k0.floor() + 1.0;
        while k < k1 {
            cuts.push(self.instant(k));
            k += 1.0;
        }
        cuts.push(at(k1, t1));
        cuts.windows(2)
            .map(|w| (w[0], w[1]))
            .filter(|(a, b)| b > a)
            .collect()
    }

    fn step_plant(&mut self, t0: f64, t1: f64) -> Result<(), String> {
        let u = self.values[pv::U as usize];
        let pieces = self.intervals(t0, t1);
        let bound = self.model.settings.divergence_bound;
        let diverged = |e: madrc::solve::sim::SimError| e.to_string();
        let state = match &mut self.plant {
            PlantState::Ode { x, integrator } => {
                let n = self.model.x0.len();
                for &(a, b) in &pieces {
                    integrator
                        .advance(&self.model.plant, a, b, &mut x[..n], u)
                        .map_err(|e| format!("integration failed at t = {a} s: {e:?}"))?;
                    if let Some(e) =
                        madrc::solve::sim::check_state(&self.model.plant, &x[..n], b, bound)
                    {
                        return Err(diverged(e));
                    }
                }
                let mut s = *x;
                s[0] = self.model.plant.output(&x[..n]);
                s
            }
            PlantState::Valve { x } => {
                let vm = self
                    .model
                    .valve
                    .as_ref()
                    .expect("a valve state for a valve plant");
                let Some(&(first, _)) = pieces.first() else {
                    return Ok(());
                };
                let (raw, s) =
                    madrc::solve::stiff::with_run(&vm.plant, vm.stiff, first, *x, |run| {
                        for &(a, b) in &pieces {
                            run.advance(a, b, u)?;
                            if let Some(e) = run.check(b, bound) {
                                return Err(e);
                            }
                        }
                        Ok((run.raw(), run.state()))
                    })
                    .and_then(|r| r)
                    .map_err(diverged)?;
                *x = raw;
                s
            }
        };
        self.values[pv::Y as usize] = state[0];
        match &self.plant {
            PlantState::Valve { .. } => {
                for (j, (_, _, i)) in valve_outputs(&self.model).iter().enumerate() {
                    self.values[pv::X0 as usize + j] = state[*i];
                }
            }
            PlantState::Ode { x, .. } => {
                let n = self.model.x0.len();
                self.values[pv::X0 as usize..pv::X0 as usize + n].copy_from_slice(&x[..n]);
            }
        }
        Ok(())
    }
}
