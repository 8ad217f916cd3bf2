//! Validation and building of a whole scenario: every field checked, then the plant, controller,
//! settings and faults built.

use super::validate::*;
use super::*;

impl Scenario {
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
        let valve_params = match &p.valve_cylinder {
            None => None,
            Some(vc) => Some(build_valve(p, vc)?),
        };
        let (plant, x0) = self.build_plant(n, valve_params.as_ref())?;

        let spec = self.controller.spec_for(n, plant.b_nominal())?;
        let design = self.controller.design(plant.b_nominal())?;

        validate_reference(&self.reference)?;

        let s = &self.simulation;
        let (method, valve_tolerance) = self.build_simulation(valve_params.is_some())?;
        let measurement = self.build_measurement()?;
        let (faults, plant_after) = match &self.faults {
            None => (Faults::default(), None),
            Some(f) => build_faults(f, &plant)?,
        };
        let settings = Settings {
            ts: s.ts,
            duration: s.duration,
            method,
            divergence_bound: s.divergence_bound,
            measurement,
            faults,
        };
        if let Some(u) = &self.uncertainty {
            validate_uncertainty(u, n, self.plant.eha.is_some())?;
        }
        self.check_controller_builds(&spec, design.is_some())?;
        let plant_fmu = self.build_fmu(plant_after.is_some())?;
        let valve =
            self.build_valve_model(valve_params, plant_after.is_some(), &x0, valve_tolerance)?;
        let model = Model {
            valve,
            plant_fmu,
            plant,
            controller: spec,
            design,
            reference: self.reference.clone(),
            settings,
            x0,
            precision: s.precision,
            plant_after,
            physical: self.plant.eha,
        };
        if let Some(d) = &model.design {
            d.build_with(
                &model.controller,
                model.plant.b_nominal(),
                model.settings.ts,
            )
            .map_err(|e| invalid("controller", e, "a buildable design"))?;
        }
        Ok(model)
    }

    /// `[plant]`: the plant of eq. (1) or (3) (or the valve-cylinder's reduction) with its
    /// dead-zone and disturbance, and the initial state x0.
    fn build_plant(
        &self,
        n: usize,
        valve_params: Option<&crate::model::valve_cylinder::ValveCylinderParams>,
    ) -> Result<(NthOrderPlant, Vec<f64>), FieldError> {
        let p = &self.plant;
        let plant = if let Some(r) = valve_params {
            let red = crate::model::valve_cylinder::ValveCylinder::new(*r).reduce(0.0);
            NthOrderPlant::eha(red.eha).with_dead_zone(red.dead_zone)
        } else if let Some(eha) = &p.eha {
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
                // A free mass (no spring), no leakage or no damper is a plant too (the spring-free
                // case is the valve-cylinder's reduction); the rest must be positive.
                let may_be_zero = matches!(*name, "spring" | "leakage" | "damper");
                if !(v.is_finite() && (v > 0.0 || (may_be_zero && v == 0.0))) {
                    let allowed = if may_be_zero {
                        "finite and >= 0"
                    } else {
                        "finite and > 0"
                    };
                    return Err(invalid(format!("plant.eha.{name}"), v, allowed));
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
        if let (Some(dz), None) = (p.dead_zone, &valve_params) {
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
        Ok((plant, x0))
    }

    /// `[simulation]`: the sample time and duration, and the integrator with its accuracy; with the
    /// valve-cylinder, the stiff solver's position tolerance [m].
    fn build_simulation(&self, valve: bool) -> Result<(Method, f64), FieldError> {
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
            // Blame the field that is out of its usual range: a sample time below 1 us, or else
            // the duration.
            if s.ts < 1e-6 {
                return Err(invalid(
                    "simulation.ts",
                    s.ts,
                    format!(
                        "at least simulation.duration / 1e9 = {:e} s (at most 1e9 samples)",
                        s.duration / 1e9
                    ),
                ));
            }
            return Err(invalid(
                "simulation.duration",
                s.duration,
                "at most 1e9 samples (duration / ts)",
            ));
        }
        positive("simulation.divergence_bound", s.divergence_bound)?;
        let method = match s.integrator {
            IntegratorName::Rk4 | IntegratorName::Exponential | IntegratorName::Exponential3 => {
                if !(1..=10_000).contains(&s.substeps) {
                    return Err(invalid(
                        "simulation.substeps",
                        s.substeps,
                        "an integer in 1 ..= 10000",
                    ));
                }
                let name = s.integrator;
                match s.tolerance {
                    None if name == IntegratorName::Exponential => Method::Etd2 {
                        substeps: s.substeps,
                    },
                    None if name == IntegratorName::Exponential3 => Method::Etd3 {
                        substeps: s.substeps,
                    },
                    None => Method::Rk4 {
                        substeps: s.substeps,
                    },
                    Some(tol) => {
                        if !(tol.is_finite() && (1e-15..1.0).contains(&tol)) {
                            return Err(invalid(
                                "simulation.tolerance",
                                tol,
                                "a position accuracy in [1e-15, 1) [m] (below, rounding dominates)",
                            ));
                        }
                        let relative = s.relative_tolerance;
                        if !(relative.is_finite() && (0.0..=0.1).contains(&relative)) {
                            return Err(invalid(
                                "simulation.relative_tolerance",
                                relative,
                                "a share of the RMS tracking error in [0, 0.1] [-] (0: tolerance alone)",
                            ));
                        }
                        let intervals = (s.duration / s.ts).round() as u64;
                        match name {
                            IntegratorName::Exponential => Method::Etd2Tolerance {
                                tolerance: tol,
                                relative,
                                intervals,
                            },
                            IntegratorName::Exponential3 => Method::Etd3Tolerance {
                                tolerance: tol,
                                relative,
                                intervals,
                            },
                            _ => Method::Rk4Tolerance {
                                tolerance: tol,
                                relative,
                                intervals,
                            },
                        }
                    }
                }
            }
            IntegratorName::Esdirk34 => {
                if !valve {
                    return Err(invalid(
                        "simulation.integrator",
                        "\"esdirk34\"",
                        "\"rk4\" or \"dopri5\" unless [plant.valve_cylinder] is given",
                    ));
                }
                // The valve-cylinder's stepper integrates it; this is for its eq. (1) reduction
                // (the tuner's and the b sweep's plant), to the same position accuracy.
                Method::Rk4Tolerance {
                    tolerance: s
                        .tolerance
                        .unwrap_or(crate::solve::stiff::DEFAULT_TOLERANCE)
                        .clamp(1e-15, 0.5),
                    relative: s.relative_tolerance.clamp(0.0, 0.1),
                    intervals: (s.duration / s.ts).round() as u64,
                }
            }
            IntegratorName::Dopri5 => {
                if let Some(tol) = s.tolerance {
                    return Err(invalid(
                        "simulation.tolerance",
                        tol,
                        "absent with integrator = \"dopri5\" (its accuracy is rtol and atol)",
                    ));
                }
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
        if valve && s.integrator != IntegratorName::Esdirk34 {
            return Err(invalid(
                "simulation.integrator",
                format!("{:?}", s.integrator).to_lowercase(),
                "\"esdirk34\" with [plant.valve_cylinder] (its pressure dynamics are stiff)",
            ));
        }
        let valve_tolerance = s
            .tolerance
            .unwrap_or(crate::solve::stiff::DEFAULT_TOLERANCE);
        if valve && !(valve_tolerance.is_finite() && (1e-12..1e-3).contains(&valve_tolerance)) {
            return Err(invalid(
                "simulation.tolerance",
                valve_tolerance,
                "a position accuracy in [1e-12, 1e-3) [m] with [plant.valve_cylinder]",
            ));
        }
        Ok((method, valve_tolerance))
    }

    /// `[measurement]`: sensor noise, quantisation and the noise seed.
    fn build_measurement(&self) -> Result<Measurement, FieldError> {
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
        Ok(Measurement {
            noise_std: m.noise_std,
            quantization: m.quantization,
            seed: m.seed,
        })
    }

    /// `[controller]`: the modified ADRC builds at Ts (in f32 too when that is the precision), and a
    /// design of another family runs in f64.
    fn check_controller_builds(
        &self,
        spec: &ControllerSpec,
        other_family: bool,
    ) -> Result<(), FieldError> {
        let s = &self.simulation;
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
        let has_madrc = self.controller.family.is_madrc() || self.controller.has_madrc_gains();
        if has_madrc {
            AnyMadrc::<f64>::build(spec, s.ts).map_err(refused)?;
        }
        if other_family && s.precision == Precision::F32 {
            return Err(invalid(
                "simulation.precision",
                "\"f32\"",
                format!(
                    "\"f64\" with controller.family = \"{}\" (f32 is the modified ADRC's)",
                    self.controller.family.name()
                ),
            ));
        }
        if has_madrc && s.precision == Precision::F32 {
            AnyMadrc::<f32>::build(spec, s.ts).map_err(|e| {
                let mut f = refused(e);
                // The design as a whole does not fit f32: no single field is at fault.
                f.field = "controller".into();
                f.allowed = "a design whose discrete coefficients fit in f32 (simulation.precision = \"f32\")".into();
                f
            })?;
        }
        Ok(())
    }

    /// `[plant.fmu]` and `[uncertainty.fmu]`: the plant FMU, checked, and the parameters sampled in it.
    fn build_fmu(
        &self,
        parameter_step: bool,
    ) -> Result<Option<crate::solve::fmu_plant::FmuPlantSpec>, FieldError> {
        let plant_fmu = match &self.plant.fmu {
            None => None,
            Some(f) => {
                if parameter_step {
                    return Err(invalid(
                        "faults.parameter_step",
                        "(given)",
                        "absent with [plant.fmu] (the FMU's parameters are its own)",
                    ));
                }
                let spec = crate::solve::fmu_plant::FmuPlantSpec {
                    path: f.path.clone().into(),
                    input: f.input.clone(),
                    output: f.output.clone(),
                    state: f.state.clone(),
                    start: f.start.iter().map(|(k, v)| (k.clone(), *v)).collect(),
                    step_timeout: f.step_timeout,
                };
                if !(f.step_timeout.is_finite() && (1e-3..=86_400.0).contains(&f.step_timeout)) {
                    return Err(invalid(
                        "plant.fmu.step_timeout",
                        f.step_timeout,
                        "0.001 to 86400 s",
                    ));
                }
                if let Some((k, v)) = spec.start.iter().find(|(_, v)| !v.is_finite()) {
                    return Err(invalid(
                        format!("plant.fmu.start.{k}"),
                        v,
                        "a finite number",
                    ));
                }
                spec.check().map_err(|e| {
                    invalid(
                        "plant.fmu",
                        format!("\"{}\"", f.path),
                        format!("an FMI 2.0 co-simulation plant FMU: {}", e.message),
                    )
                })?;
                Some(spec)
            }
        };
        if let Some(u) = &self.uncertainty {
            if !u.fmu.is_empty() {
                let Some(spec) = &plant_fmu else {
                    return Err(invalid(
                        "uncertainty.fmu",
                        "(given)",
                        "only with [plant.fmu] (parameters of the plant FMU)",
                    ));
                };
                let mut starts = Vec::new();
                for (name, iv) in &u.fmu {
                    validate_interval(&format!("uncertainty.fmu.{name}"), iv)?;
                    starts.push((name.clone(), iv.lo));
                }
                spec.with_starts(&starts).check().map_err(|e| {
                    invalid(
                        "uncertainty.fmu",
                        "(the names given)",
                        format!("parameters of the plant FMU: {}", e.message),
                    )
                })?;
            }
        }
        Ok(plant_fmu)
    }

    /// `[plant.valve_cylinder]` and `[uncertainty.valve_cylinder]`: the valve-cylinder at rest at y0,
    /// and intervals whose ends keep its parameters valid.
    fn build_valve_model(
        &self,
        valve_params: Option<crate::model::valve_cylinder::ValveCylinderParams>,
        parameter_step: bool,
        x0: &[f64],
        valve_tolerance: f64,
    ) -> Result<Option<ValveModel>, FieldError> {
        let valve = match valve_params {
            None => None,
            Some(params) => {
                if parameter_step {
                    return Err(invalid(
                        "faults.parameter_step",
                        "(given)",
                        "absent with [plant.valve_cylinder] (sweep or sample its parameters instead)",
                    ));
                }
                if x0[1..].iter().any(|v| *v != 0.0) {
                    return Err(invalid(
                        "plant.initial_state",
                        format!("{x0:?}"),
                        "[y0, 0, 0] with [plant.valve_cylinder] (it starts at rest at y0)",
                    ));
                }
                let (lo, hi) = (
                    -params.operating_position,
                    params.stroke - params.operating_position,
                );
                if !(lo..=hi).contains(&x0[0]) {
                    return Err(invalid(
                        "plant.initial_state[0]",
                        x0[0],
                        format!("in [{lo}, {hi}] m (the stroke, about the operating position)"),
                    ));
                }
                Some(ValveModel::new(params, x0[0], valve_tolerance))
            }
        };
        if let Some(u) = &self.uncertainty {
            if !u.valve_cylinder.is_empty() {
                let Some(vm) = &valve else {
                    return Err(invalid(
                        "uncertainty.valve_cylinder",
                        "(given)",
                        "only with [plant.valve_cylinder]",
                    ));
                };
                for (name, iv) in &u.valve_cylinder {
                    let field = format!("uncertainty.valve_cylinder.{name}");
                    validate_interval(&field, iv)?;
                    for end in [iv.lo, iv.hi] {
                        let mut q = vm.plant.params;
                        let Some(f) = q.field_mut(name) else {
                            return Err(invalid(
                                field,
                                "(given)",
                                format!(
                                    "a field of [plant.valve_cylinder]: {}",
                                    crate::model::valve_cylinder::ValveCylinderParams::FIELDS
                                        .iter()
                                        .map(|f| f.0)
                                        .collect::<Vec<_>>()
                                        .join(", ")
                                ),
                            ));
                        };
                        *f = end;
                        if let Some((what, v, allowed)) = q.check() {
                            return Err(invalid(
                                field,
                                end,
                                format!("an interval whose ends keep plant.valve_cylinder valid (there, {what} = {v}: {allowed})"),
                            ));
                        }
                    }
                }
            }
        }
        Ok(valve)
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
    if f.delay_samples > crate::solve::sim::MAX_DELAY {
        return Err(invalid(
            "faults.delay_samples",
            f.delay_samples,
            format!("0 ..= {}", crate::solve::sim::MAX_DELAY),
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

/// Checks `[plant.valve_cylinder]` and what may not come with it.
fn build_valve(
    p: &PlantSection,
    vc: &crate::model::valve_cylinder::ValveCylinderParams,
) -> Result<crate::model::valve_cylinder::ValveCylinderParams, FieldError> {
    if p.order != 3 {
        return Err(invalid(
            "plant.order",
            p.order,
            "3 when [plant.valve_cylinder] is given (its reduction is eq. 1)",
        ));
    }
    let absent = [
        ("plant.a", p.a.is_some()),
        ("plant.b", p.b.is_some()),
        ("plant.b_law", p.b_law.is_some()),
        ("plant.eha", p.eha.is_some()),
        ("plant.dead_zone", p.dead_zone.is_some()),
        ("plant.disturbance", !p.disturbance.is_empty()),
        ("plant.fmu", p.fmu.is_some()),
    ];
    if let Some((name, _)) = absent.iter().find(|(_, given)| *given) {
        return Err(invalid(
            *name,
            "(given)",
            "absent when [plant.valve_cylinder] is given (the valve-cylinder's own parameters, and its reduction, take its place)",
        ));
    }
    if let Some((name, v, allowed)) = vc.check() {
        return Err(invalid(format!("plant.valve_cylinder.{name}"), v, allowed));
    }
    Ok(*vc)
}
