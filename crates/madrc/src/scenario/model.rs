//! What a built scenario does: run it, and give its parameter box and physical sets.

use super::*;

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
                let (lo, hi) = crate::solve::metrics::extent(corners.iter().map(f));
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

    /// Runs with the controller in arithmetic `T` (the modified ADRC; another family runs in
    /// f64).
    pub fn run_as<T: num_traits::Float + Send + Sync>(
        &self,
        sink: impl FnMut(&Sample),
    ) -> Result<Outcome, SimError> {
        if self.design.is_some() {
            let ctrl = self.built().map_err(SimError::Design)?;
            return self.simulate(&ctrl, &self.settings, sink);
        }
        let ctrl = AnyMadrc::<T>::build(&self.controller, self.settings.ts)
            .map_err(|e| SimError::Design(e.to_string()))?;
        self.simulate(&ctrl, &self.settings, sink)
    }

    /// The scenario's controller, of its family, built at its sample time (f64).
    pub fn built(&self) -> Result<crate::control::family::Built, String> {
        match &self.design {
            Some(d) => d.build_with(&self.controller, self.plant.b_nominal(), self.settings.ts),
            None => AnyMadrc::<f64>::build(&self.controller, self.settings.ts)
                .map(crate::control::family::Built::Madrc)
                .map_err(|e| e.to_string()),
        }
    }

    /// The scenario's family.
    pub fn family(&self) -> Family {
        self.design.as_ref().map_or(Family::Madrc, |d| d.family)
    }

    /// The modified ADRC's specification, for a command (named by `what`) that needs one: an
    /// error naming the missing fields when the scenario's family is another and it gives no
    /// modified ADRC's gains.
    pub fn madrc(&self, what: &str) -> Result<&ControllerSpec, String> {
        if self.controller.gamma.is_finite() {
            return Ok(&self.controller);
        }
        Err(format!(
            "controller.family = \"{}\": {what} needs the modified ADRC; give its gains in [controller] too (gamma, k0, b_sign and w0) or use family = \"madrc\"",
            self.family().name()
        ))
    }

    /// Runs `ctrl` on the scenario's simulated plant (its FMU, its valve-cylinder, its plant with a
    /// parameter jump, or its eq. (1) / (3) plant) under `settings`.
    pub fn simulate<C: crate::control::controller::Controller>(
        &self,
        ctrl: &C,
        settings: &Settings,
        sink: impl FnMut(&Sample),
    ) -> Result<Outcome, SimError> {
        self.simulate_in(ctrl, settings, None, sink)
    }

    /// [`Model::run`] that ends with [`SimError::Stopped`] at the first sample interval after
    /// `stop` is set by another thread (the tuning server's cancel on a client that left, or
    /// its wall-clock limit). Until then the samples are those of [`Model::run`], bit for bit.
    ///
    /// ```
    /// use std::sync::atomic::AtomicBool;
    /// let m = madrc::scenario::Scenario::paper().build().unwrap();
    /// let stop = AtomicBool::new(true);
    /// let r = m.run_stoppable(&stop, |_| {});
    /// assert!(matches!(r, Err(madrc::solve::sim::SimError::Stopped { time }) if time == 0.0));
    /// ```
    pub fn run_stoppable(
        &self,
        stop: &std::sync::atomic::AtomicBool,
        sink: impl FnMut(&Sample),
    ) -> Result<Outcome, SimError> {
        if self.design.is_some() {
            let ctrl = self.built().map_err(SimError::Design)?;
            return self.simulate_in(&ctrl, &self.settings, Some(stop), sink);
        }
        macro_rules! as_t {
            ($t:ty) => {{
                let ctrl = AnyMadrc::<$t>::build(&self.controller, self.settings.ts)
                    .map_err(|e| SimError::Design(e.to_string()))?;
                self.simulate_in(&ctrl, &self.settings, Some(stop), sink)
            }};
        }
        match self.precision {
            Precision::F64 => as_t!(f64),
            Precision::F32 => as_t!(f32),
        }
    }

    fn simulate_in<C: crate::control::controller::Controller>(
        &self,
        ctrl: &C,
        settings: &Settings,
        stop: Option<&std::sync::atomic::AtomicBool>,
        sink: impl FnMut(&Sample),
    ) -> Result<Outcome, SimError> {
        if let Some(v) = &self.valve {
            return crate::solve::stiff::with_stepper(&v.plant, v.stiff, v.x0, |st| {
                self.stepped(st, ctrl, settings, stop, sink)
            })?;
        }
        if let Some(fmu) = &self.plant_fmu {
            return fmu
                .with_instance(|inst| self.stepped(inst, ctrl, settings, stop, sink))
                .map_err(|e| SimError::Plant(e.to_string()))?;
        }
        if let Some((after, time)) = &self.plant_after {
            let sw = SwitchedPlant {
                before: &self.plant,
                after,
                time: *time,
            };
            let mut st = sim::Integrated::new(&sw, settings.method, &self.x0);
            return self.stepped(&mut st, ctrl, settings, stop, sink);
        }
        let mut st = sim::Integrated::new(&self.plant, settings.method, &self.x0);
        self.stepped(&mut st, ctrl, settings, stop, sink)
    }

    /// [`sim::simulate_stepped`] on `st`, under [`sim::Stoppable`] when a stop flag is given (the
    /// check is compiled only into the runs that ask for it).
    fn stepped<C: crate::control::controller::Controller, S: sim::Stepper + ?Sized>(
        &self,
        st: &mut S,
        ctrl: &C,
        settings: &Settings,
        stop: Option<&std::sync::atomic::AtomicBool>,
        sink: impl FnMut(&Sample),
    ) -> Result<Outcome, SimError> {
        match stop {
            Some(stop) => sim::simulate_stepped(
                &mut sim::Stoppable { inner: st, stop },
                ctrl,
                &self.reference,
                settings,
                sink,
            ),
            None => sim::simulate_stepped(st, ctrl, &self.reference, settings, sink),
        }
    }
}

impl Model {
    /// Largest |y*(t)| of the reference over the run [m] (sampled at every controller sample).
    pub fn reference_amplitude(&self) -> f64 {
        let mut buf = [0.0];
        (0..=self.settings.steps())
            .map(|k| {
                self.reference
                    .derivatives(k as f64 * self.settings.ts, &mut buf);
                buf[0].abs()
            })
            .fold(0.0, f64::max)
    }

    /// With `[plant.valve_cylinder]`: its reduction to eq. (1) at the operating point, the
    /// assumptions judged for this scenario's reference.
    pub fn reduction(&self) -> Option<crate::model::valve_cylinder::Reduction> {
        let v = self.valve.as_ref()?;
        Some(v.plant.reduce(self.reference_amplitude()))
    }
}

impl Scenario {
    /// With `[plant.valve_cylinder]`, the same scenario on the plant's eq. (1) reduction
    /// ([`crate::model::valve_cylinder::ValveCylinder::reduce`]): `[plant.eha]` with the valve-flow law and
    /// `[plant.dead_zone]` in its place, RK4 to the same position tolerance, and the valve-cylinder's
    /// uncertainty dropped. `None` for any other plant.
    pub fn reduced(&self) -> Option<Scenario> {
        let vc = self.plant.valve_cylinder?;
        let r = crate::model::valve_cylinder::ValveCylinder::new(vc).reduce(0.0);
        let mut s = self.clone();
        s.plant.valve_cylinder = None;
        s.plant.eha = Some(r.eha);
        s.plant.b_law = Some(GainLawName::ValveFlow);
        s.plant.dead_zone = Some(r.dead_zone);
        s.simulation.integrator = IntegratorName::Rk4;
        s.simulation.tolerance = Some(
            self.simulation
                .tolerance
                .unwrap_or(crate::solve::stiff::DEFAULT_TOLERANCE),
        );
        if let Some(u) = s.uncertainty.as_mut() {
            u.valve_cylinder.clear();
        }
        Some(s)
    }
}
